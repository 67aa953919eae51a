//! The service's settings: [`ServeArgs`] (flags and environment, for
//! `fechner serve`) yields a [`Config`]; every default is written once, here.

use crate::learning::estimate::{Settings, DEFAULT_POOL_WEIGHT, DEFAULT_PRIOR_WEIGHT};
use crate::learning::transition::{BatchLimits, DEFAULT_MAX_BATCH};
use crate::learning::{
    LearnSettings, LogTarget, DEFAULT_PUBLISH_EVERY, DEFAULT_PUBLISH_INTERVAL_SECS,
    DEFAULT_SNAPSHOT_EVERY,
};
use crate::library::Reading;
use std::path::PathBuf;
use std::time::Duration;

/// Default library directory (`--policies`).
pub const DEFAULT_POLICIES_DIR: &str = "./policies";
/// Default address (`--addr`).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";
/// Default most live episodes (`--max-episodes`).
pub const DEFAULT_MAX_EPISODES: usize = 100_000;
/// Default seconds an episode may sit unused (`--episode-idle-timeout`).
pub const DEFAULT_EPISODE_IDLE_SECS: u64 = 600;
/// Default most cached weight vectors (`--weight-cache-entries`).
pub const DEFAULT_WEIGHT_CACHE_ENTRIES: usize = 4096;
/// Default seconds a request may take (`--request-timeout`).
pub const DEFAULT_REQUEST_TIMEOUT_SECS: u64 = 10;
/// Default largest body in bytes (`--body-limit`).
pub const DEFAULT_BODY_LIMIT: usize = 1 << 20;
/// Default largest decide/batch body in bytes (`--batch-body-limit`).
pub const DEFAULT_BATCH_BODY_LIMIT: usize = 16 << 20;
/// Requests in flight past which the service answers 503 (`--max-concurrent-requests`).
pub const DEFAULT_MAX_CONCURRENT_REQUESTS: usize = 1024;
/// Default seconds of the shutdown drain (`--shutdown-grace`).
pub const DEFAULT_SHUTDOWN_GRACE_SECS: u64 = 10;
/// Default data directory of learning (`--data-dir`).
pub const DEFAULT_DATA_DIR: &str = "./fechner-data";
/// Default largest transitions body in bytes (`--learn-body-limit`).
pub const DEFAULT_LEARN_BODY_LIMIT: usize = 4 << 20;

/// Settings of learning while serving (`--learn`).
#[derive(Debug, Clone)]
pub struct LearnConfig {
    /// The bearer token of the transitions route.
    pub token: String,
    /// Largest transitions body, in bytes.
    pub body_limit: usize,
    /// The log, the estimators, the versions.
    pub settings: LearnSettings,
}

/// Settings of the service.
#[derive(Debug, Clone)]
pub struct Config {
    /// The library directory, re-read on reload.
    pub policies_dir: PathBuf,
    /// The admin token; `None` disables the admin routes (404).
    pub admin_token: Option<String>,
    /// Most live episodes; more are refused with 503.
    pub max_episodes: usize,
    /// An episode not stepped for this long is dropped.
    pub episode_idle_timeout: Duration,
    /// Most weight vectors cached.
    pub weight_cache_entries: usize,
    /// Longest a request may take before it is answered with 503.
    pub request_timeout: Duration,
    /// Largest body, in bytes, of every route but the batch one.
    pub body_limit: usize,
    /// Largest body, in bytes, of `decide/batch`.
    pub batch_body_limit: usize,
    /// Most requests answered at once on the `/v1` and `/admin` routes; past
    /// it a request is refused at once with 503 and `Retry-After`. At least 1.
    pub max_concurrent_requests: usize,
    /// Origins a browser page may call the API from (CORS); empty: none
    /// (no CORS headers, OPTIONS is 405). `*` allows any origin.
    pub cors_origins: Vec<String>,
    /// Learning while serving; `None` (the default) leaves the transitions
    /// route answering 404.
    pub learn: Option<LearnConfig>,
    /// How safetensors library files are read: large ones mapped (the
    /// default) or every one copied.
    pub reading: Reading,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            policies_dir: PathBuf::from(DEFAULT_POLICIES_DIR),
            admin_token: None,
            max_episodes: DEFAULT_MAX_EPISODES,
            episode_idle_timeout: Duration::from_secs(DEFAULT_EPISODE_IDLE_SECS),
            weight_cache_entries: DEFAULT_WEIGHT_CACHE_ENTRIES,
            request_timeout: Duration::from_secs(DEFAULT_REQUEST_TIMEOUT_SECS),
            body_limit: DEFAULT_BODY_LIMIT,
            batch_body_limit: DEFAULT_BATCH_BODY_LIMIT,
            max_concurrent_requests: DEFAULT_MAX_CONCURRENT_REQUESTS,
            cors_origins: Vec::new(),
            learn: None,
            reading: Reading::MapLarge,
        }
    }
}

impl Config {
    /// The body limit of the route serving `path`.
    pub fn body_limit_for(&self, path: &str) -> usize {
        if path.ends_with("/decide/batch") {
            self.batch_body_limit
        } else if path.ends_with("/transitions") {
            self.learn
                .as_ref()
                .map_or(self.body_limit, |l| l.body_limit)
        } else {
            self.body_limit
        }
    }
}

/// How `fechner serve` writes its log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// `fechner serve`: settings from flags or the environment.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// Directory of library files (*.json, *.safetensors; id = file stem); the built-in reference library if it does not exist.
    #[arg(long, env = "FECHNER_POLICIES", default_value = DEFAULT_POLICIES_DIR)]
    pub policies: PathBuf,
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, env = "FECHNER_ADDR", default_value = DEFAULT_ADDR)]
    pub addr: String,
    /// Bearer token for POST /admin/reload; the admin routes answer 404 without one.
    #[arg(long, env = "FECHNER_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// Copy every safetensors library into memory instead of mapping files of 64 MiB or more (for files rewritten in place while served).
    #[arg(long, env = "FECHNER_COPY_LIBRARIES")]
    pub copy_libraries: bool,
    /// Log format; the level follows RUST_LOG (default info).
    #[arg(long, env = "FECHNER_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Most live episodes; more are refused with 503.
    #[arg(long, env = "FECHNER_MAX_EPISODES", default_value_t = DEFAULT_MAX_EPISODES)]
    pub max_episodes: usize,
    /// Seconds an episode may sit unused before it is dropped.
    #[arg(long, env = "FECHNER_EPISODE_IDLE_TIMEOUT", default_value_t = DEFAULT_EPISODE_IDLE_SECS)]
    pub episode_idle_timeout: u64,
    /// Most weight vectors (one per library, spec and k) kept in the cache.
    #[arg(long, env = "FECHNER_WEIGHT_CACHE_ENTRIES", default_value_t = DEFAULT_WEIGHT_CACHE_ENTRIES)]
    pub weight_cache_entries: usize,
    /// Seconds a request may take before it is answered with 503.
    #[arg(long, env = "FECHNER_REQUEST_TIMEOUT", default_value_t = DEFAULT_REQUEST_TIMEOUT_SECS)]
    pub request_timeout: u64,
    /// Largest request body in bytes (every route but decide/batch).
    #[arg(long, env = "FECHNER_BODY_LIMIT", default_value_t = DEFAULT_BODY_LIMIT)]
    pub body_limit: usize,
    /// Largest decide/batch request body in bytes.
    #[arg(long, env = "FECHNER_BATCH_BODY_LIMIT", default_value_t = DEFAULT_BATCH_BODY_LIMIT)]
    pub batch_body_limit: usize,
    /// Most requests in flight on the /v1 and /admin routes (at least 1); past it 503 with Retry-After.
    #[arg(
        long,
        env = "FECHNER_MAX_CONCURRENT_REQUESTS",
        default_value_t = DEFAULT_MAX_CONCURRENT_REQUESTS,
        value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..)
    )]
    pub max_concurrent_requests: usize,
    /// Let browser pages from this origin call the API (CORS; e.g. http://localhost:8888 for a notebook); comma-separated for several, * for any. Off by default.
    #[arg(long, env = "FECHNER_CORS_ORIGIN", value_delimiter = ',')]
    pub cors_origin: Vec<String>,
    /// Seconds requests in flight may take to finish after SIGTERM or Ctrl-C; then the process exits anyway.
    #[arg(long, env = "FECHNER_SHUTDOWN_GRACE", default_value_t = DEFAULT_SHUTDOWN_GRACE_SECS)]
    pub shutdown_grace: u64,
    /// Learn while serving: take transitions at POST /v1/libraries/{id}/transitions (needs --learn-token).
    #[arg(long, env = "FECHNER_LEARN")]
    pub learn: bool,
    /// Bearer token of the transitions route (compared in constant time).
    #[arg(long, env = "FECHNER_LEARN_TOKEN", hide_env_values = true)]
    pub learn_token: Option<String>,
    /// Where learning keeps its snapshots and the embedded log.
    #[arg(long, env = "FECHNER_DATA_DIR", default_value = DEFAULT_DATA_DIR)]
    pub data_dir: PathBuf,
    /// The transition log: embedded (redb in --data-dir) or nats://HOST:PORT (a JetStream stream several replicas share).
    #[arg(long = "log", env = "FECHNER_LOG", default_value = "embedded", value_parser = LogTarget::parse)]
    pub log: LogTarget,
    /// Publish a new version after every this many transitions (0: never by count).
    #[arg(long, env = "FECHNER_PUBLISH_EVERY", default_value_t = DEFAULT_PUBLISH_EVERY)]
    pub publish_every: u64,
    /// Seconds after which transitions not yet published are published (through a marker in the log; 0: never by time).
    #[arg(long, env = "FECHNER_PUBLISH_INTERVAL", default_value_t = DEFAULT_PUBLISH_INTERVAL_SECS)]
    pub publish_interval: u64,
    /// Write a snapshot at a version once this many transitions were applied since the last one.
    #[arg(long, env = "FECHNER_SNAPSHOT_EVERY", default_value_t = DEFAULT_SNAPSHOT_EVERY)]
    pub snapshot_every: u64,
    /// Weight of the shipped library: pseudo-counts per state and action of its model, or updates per state of its values.
    #[arg(long, env = "FECHNER_PRIOR_WEIGHT", default_value_t = DEFAULT_PRIOR_WEIGHT)]
    pub prior_weight: f64,
    /// For a gridworld model: the weight of the estimate pooled over all cells as the prior of each state and action (0: none).
    #[arg(long, env = "FECHNER_POOL_WEIGHT", default_value_t = DEFAULT_POOL_WEIGHT)]
    pub pool_weight: f64,
    /// Largest transitions request body in bytes.
    #[arg(long, env = "FECHNER_LEARN_BODY_LIMIT", default_value_t = DEFAULT_LEARN_BODY_LIMIT)]
    pub learn_body_limit: usize,
    /// Most transitions in one request.
    #[arg(long, env = "FECHNER_LEARN_BATCH_LIMIT", default_value_t = DEFAULT_MAX_BATCH)]
    pub learn_batch_limit: usize,
    /// Refuse rewards outside this range: B (for [-B, B]) or LO,HI.
    #[arg(long, env = "FECHNER_REWARD_BOUND", value_parser = parse_reward_bound, allow_hyphen_values = true)]
    pub reward_bound: Option<(f64, f64)>,
}

/// `--reward-bound`: `B` for [−B, B], or `LO,HI`.
///
/// # Errors
/// Not numbers, not finite, or LO > HI.
pub fn parse_reward_bound(text: &str) -> Result<(f64, f64), String> {
    let number = |t: &str| -> Result<f64, String> {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{t:?} is not a finite number"))
    };
    let (lo, hi) = match text.split_once(',') {
        Some((lo, hi)) => (number(lo)?, number(hi)?),
        None => {
            let b = number(text)?;
            (-b.abs(), b.abs())
        }
    };
    if lo > hi {
        return Err(format!(
            "the range {lo},{hi} is empty: give LO,HI with LO <= HI"
        ));
    }
    Ok((lo, hi))
}

impl ServeArgs {
    /// The service settings these arguments give.
    pub fn config(&self) -> Config {
        Config {
            policies_dir: self.policies.clone(),
            admin_token: self.admin_token.clone().filter(|t| !t.is_empty()),
            max_episodes: self.max_episodes,
            episode_idle_timeout: Duration::from_secs(self.episode_idle_timeout),
            weight_cache_entries: self.weight_cache_entries,
            request_timeout: Duration::from_secs(self.request_timeout),
            body_limit: self.body_limit,
            batch_body_limit: self.batch_body_limit,
            max_concurrent_requests: self.max_concurrent_requests,
            cors_origins: self
                .cors_origin
                .iter()
                .map(|o| o.trim().trim_end_matches('/').to_string())
                .filter(|o| !o.is_empty())
                .collect(),
            learn: self.learn.then(|| LearnConfig {
                token: self.learn_token.clone().unwrap_or_default(),
                body_limit: self.learn_body_limit,
                settings: LearnSettings {
                    data_dir: self.data_dir.clone(),
                    log: self.log.clone(),
                    publish_every: self.publish_every,
                    publish_interval: Duration::from_secs(self.publish_interval),
                    snapshot_every: self.snapshot_every,
                    estimate: Settings {
                        prior_weight: self.prior_weight,
                        pool_weight: self.pool_weight,
                    },
                    limits: BatchLimits {
                        max_items: self.learn_batch_limit,
                        reward_bound: self.reward_bound,
                    },
                },
            }),
            reading: if self.copy_libraries {
                Reading::Copy
            } else {
                Reading::MapLarge
            },
        }
    }

    /// How long requests in flight may take to finish after a stop signal.
    pub fn shutdown_grace(&self) -> Duration {
        Duration::from_secs(self.shutdown_grace)
    }
}
