//! The `fechner` command line: `build`, `serve`, `decide`, `fidelity`, `learn`,
//! `figures`. Each subcommand has an arguments struct that yields its
//! settings; this file parses them and calls the library. Errors go to
//! stderr, with every cause, and exit status 2 (input) or 1 (anything else).

use clap::{Args, Parser, Subcommand};
use fechner::decision::{decide, AtState, DecisionView};
use fechner::library::{is_safetensors, Library};
use fechner::maths::discount::{Discount, Order};
use fechner::maths::policy::PolicySpec;
use fechner::maths::InputError;
use fechner::offline::build::{build, BuildOptions, DEFAULT_GAMMAS, DEFAULT_HORIZON};
use fechner::offline::fidelity::{fidelity, markdown, FidelityOptions};
use fechner::offline::learn::{learn_from_mdp, learn_from_transitions, LearnError, LearnOptions};
use fechner::server::REFERENCE_ID;
use std::error::Error;
use std::fmt;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Decisions under any temporal discount, from policy libraries evaluated
/// over a spectrum of discount factors.
#[derive(Parser)]
#[command(name = "fechner", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build a policy library from an MDP file (gridworld or general form).
    Build(BuildArgs),
    /// Serve libraries over HTTP/JSON.
    Serve(fechner::server::ServeArgs),
    /// Print the decision for one state and discount spec (offline).
    Decide(DecideArgs),
    /// Measure a Laplace-only library against the exact one on an MDP
    /// (markdown table on stdout).
    Fidelity(FidelityArgs),
    /// Learn a Laplace-only library by TD(0) over the whole γ grid at once,
    /// from episodes sampled on the MDP or from logged transitions; or, with
    /// --library, apply logged transitions to a library as `serve --learn` does.
    Learn(LearnArgs),
    /// Redraw the paper's figures 1–6 and S1 from this crate's own maths, as
    /// SVG files in OUTDIR.
    Figures {
        /// Where to write fig1.svg … fig6.svg and figS1.svg (created if missing).
        outdir: PathBuf,
    },
}

/// `fechner build`.
#[derive(Args)]
struct BuildArgs {
    /// The MDP file (JSON).
    mdp: PathBuf,
    /// Where to write the library (`.json`, or `.safetensors`).
    #[arg(short, long)]
    output: PathBuf,
    /// Policies: goals | optimal:γ,… | explicit [default: the file's own
    /// policies where it has them, else goals for a gridworld].
    #[arg(long)]
    policies: Option<String>,
    /// Number of discount factors; σ = −ln γ is log-spaced over [1/(4H), 4].
    #[arg(long, default_value_t = DEFAULT_GAMMAS)]
    gammas: usize,
    /// Timeline horizon H: exact timelines hold τ = 1..H.
    #[arg(long, default_value_t = DEFAULT_HORIZON)]
    horizon: usize,
    /// The library's default Post order k (1..1000 or exact).
    #[arg(long, default_value = "30")]
    k: String,
    /// Write a Laplace-only library (values, no exact timelines).
    #[arg(long)]
    no_timelines: bool,
}

impl BuildArgs {
    /// The build settings these arguments give.
    fn options(&self) -> Result<BuildOptions, Failure> {
        Ok(BuildOptions {
            policies: policy_spec(self.policies.as_deref())?,
            gammas: self.gammas,
            horizon: self.horizon,
            k: order_flag(&self.k)?,
            timelines: !self.no_timelines,
        })
    }
}

/// `fechner decide`.
#[derive(Args)]
struct DecideArgs {
    /// The library file, or `fig5` for the built-in reference library.
    library: PathBuf,
    /// The state: a label, else an index.
    state: String,
    /// The discount spec, JSON, e.g. '{"kind":"horizon","steps":20}'.
    #[arg(long)]
    discount: String,
    /// Post order k (1..1000 or exact) [default: the library's].
    #[arg(long)]
    k: Option<String>,
}

/// `fechner fidelity`.
#[derive(Args)]
struct FidelityArgs {
    /// The MDP file (JSON).
    mdp: PathBuf,
    /// Number of discount factors.
    #[arg(long, default_value_t = DEFAULT_GAMMAS)]
    gammas: usize,
    /// Timeline horizon H.
    #[arg(long, default_value_t = DEFAULT_HORIZON)]
    horizon: usize,
    /// Seed of the sample noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl FidelityArgs {
    /// The measurement settings these arguments give.
    fn options(&self) -> FidelityOptions {
        FidelityOptions {
            gammas: self.gammas,
            horizon: self.horizon,
            seed: self.seed,
            ..FidelityOptions::default()
        }
    }
}

/// `fechner learn`.
#[derive(Args)]
struct LearnArgs {
    /// The MDP file (JSON): states, actions, policies, and the model
    /// episodes are sampled on.
    #[arg(required_unless_present = "library")]
    mdp: Option<PathBuf>,
    /// Instead of an MDP: a library to which --transitions are applied with
    /// the estimators of `serve --learn` (its model's counts, or TD over its
    /// values); writes the library the server publishes after them.
    #[arg(long, conflicts_with_all = ["mdp", "policy", "episodes", "policies"], requires = "transitions")]
    library: Option<PathBuf>,
    /// With --library: the weight of the shipped library (as `serve --prior-weight`).
    #[arg(long, default_value_t = fechner::learning::estimate::DEFAULT_PRIOR_WEIGHT)]
    prior_weight: f64,
    /// With --library: the pooling weight (as `serve --pool-weight`).
    #[arg(long, default_value_t = fechner::learning::estimate::DEFAULT_POOL_WEIGHT)]
    pool_weight: f64,
    /// Where to write the library (`.json` or `.safetensors`).
    #[arg(short, long)]
    output: PathBuf,
    /// Policies: goals | optimal:γ,… | explicit.
    #[arg(long)]
    policies: Option<String>,
    /// Episodes per policy.
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Seed of the sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Number of discount factors.
    #[arg(long, default_value_t = DEFAULT_GAMMAS)]
    gammas: usize,
    /// Timeline range H of the library.
    #[arg(long, default_value_t = DEFAULT_HORIZON)]
    horizon: usize,
    /// Learn from logged transitions instead: JSON lines
    /// {"s","a","r","s2","done","prob"?}; with "prob" (the behaviour
    /// policy's probability of "a") on every line, off-policy. With
    /// --policy (the policy they follow), or with --library.
    #[arg(long)]
    transitions: Option<PathBuf>,
    /// The policy whose values the logged transitions are learnt for.
    #[arg(long, requires = "transitions")]
    policy: Option<String>,
}

impl LearnArgs {
    /// The learning settings these arguments give.
    fn options(&self) -> Result<LearnOptions, Failure> {
        Ok(LearnOptions {
            policies: policy_spec(self.policies.as_deref())?,
            episodes: self.episodes,
            seed: self.seed,
            gammas: self.gammas,
            horizon: self.horizon,
            ..LearnOptions::default()
        })
    }
}

/// A failure: what was being done, its cause chain, and the exit status.
#[derive(Debug)]
struct Failure {
    input: bool,
    message: String,
    source: Option<Box<dyn Error + Send + Sync>>,
}

impl Failure {
    /// Bad input (exit status 2).
    fn input(message: impl Into<String>) -> Failure {
        Failure {
            input: true,
            message: message.into(),
            source: None,
        }
    }

    /// Anything else (exit status 1), caused by `source`.
    fn other(message: impl Into<String>, source: impl Error + Send + Sync + 'static) -> Failure {
        Failure {
            input: false,
            message: message.into(),
            source: Some(Box::new(source)),
        }
    }

    /// Bad input caused by `source`.
    fn input_from(
        message: impl Into<String>,
        source: impl Error + Send + Sync + 'static,
    ) -> Failure {
        Failure {
            input: true,
            ..Failure::other(message, source)
        }
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl Error for Failure {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        self.source.as_deref().map(|e| e as &(dyn Error + 'static))
    }
}

/// `e` and each of its causes, joined by `: ` (the whole chain, on one line).
fn chain(e: &dyn Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Build(args) => run_build(&args),
        Command::Serve(args) => return fechner::server::serve_command(args),
        Command::Decide(args) => run_decide(&args),
        Command::Fidelity(args) => run_fidelity(&args),
        Command::Learn(args) => run_learn(&args),
        Command::Figures { outdir } => fechner::figures::write_all(&outdir)
            .map(|paths| paths.iter().for_each(|p| println!("{}", p.display())))
            .map_err(|e| Failure::other(outdir.display().to_string(), e)),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("fechner: {}", chain(&f));
            ExitCode::from(if f.input { 2 } else { 1 })
        }
    }
}

/// `--policies`, parsed.
fn policy_spec(text: Option<&str>) -> Result<Option<PolicySpec>, Failure> {
    text.map(PolicySpec::parse)
        .transpose()
        .map_err(|e| Failure::input(e.to_string()))
}

/// `--k`, parsed.
fn order_flag(text: &str) -> Result<Order, Failure> {
    Order::parse(text).map_err(|e| Failure::input(format!("--k: {}", e.message)))
}

/// A file name's stem without `.mdp`: the name of what is built from it.
fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().trim_end_matches(".mdp").to_string())
        .unwrap_or_default()
}

fn read_json(path: &Path) -> Result<serde_json::Value, Failure> {
    let text = std::fs::read(path)
        .map_err(|e| Failure::input_from(format!("{}: cannot read", path.display()), e))?;
    serde_json::from_slice(&text)
        .map_err(|e| Failure::input_from(format!("{}: not valid JSON", path.display()), e))
}

/// An MDP-file problem, naming the file.
fn in_file(path: &Path) -> impl Fn(InputError) -> Failure + '_ {
    move |e| Failure::input(format!("{}: {e}", path.display()))
}

/// A learning problem, naming what is at fault: the MDP file, the flag (its
/// path says which), or the log of transitions.
fn learn_failure<'a>(mdp: &'a Path, log: Option<&'a Path>) -> impl Fn(LearnError) -> Failure + 'a {
    move |e| match (e, log) {
        (LearnError::Mdp(e), _) => in_file(mdp)(e),
        (LearnError::Log(e), Some(log)) => in_file(log)(e),
        (LearnError::Option(e) | LearnError::Log(e), _) => Failure::input(e.to_string()),
    }
}

/// Checks that `output` names an encoding: `.json` or `.safetensors`.
fn check_output(output: &Path) -> Result<(), Failure> {
    let json = output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if json || is_safetensors(output) {
        Ok(())
    } else {
        Err(Failure::input(format!(
            "{}: -o must end in .json or .safetensors (the encoding is chosen by the extension)",
            output.display()
        )))
    }
}

/// Writes `library` to `output`, in the encoding its extension names.
fn write_library(library: &Library, output: &Path) -> Result<(), Failure> {
    library
        .save(output)
        .map_err(|e| Failure::other(format!("{}: cannot create or write", output.display()), e))
}

fn run_build(args: &BuildArgs) -> Result<(), Failure> {
    let started = Instant::now();
    // Progress is printed once a build has run this long (1 s; tests lower it).
    let quiet_for = std::env::var("FECHNER_PROGRESS_AFTER_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .map_or(Duration::from_secs(1), Duration::from_millis);
    let opts = args.options()?;
    check_output(&args.output)?;
    let doc = read_json(&args.mdp)?;
    let progress = |done: usize, total: usize| {
        let elapsed = started.elapsed();
        if elapsed >= quiet_for {
            eprintln!(
                "fechner: evaluated {done}/{total} policies ({:.1} s)",
                elapsed.as_secs_f64()
            );
        }
    };
    let library = build(&doc, &stem(&args.mdp), &opts, &progress).map_err(in_file(&args.mdp))?;
    write_library(&library, &args.output)?;
    if started.elapsed() >= quiet_for {
        eprintln!(
            "fechner: wrote {} ({} policies, {} states) in {:.1} s",
            args.output.display(),
            library.policies().len(),
            library.n_states(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The library a `decide` names: a file, or the built-in one by its id.
fn decide_library(path: &Path) -> Result<Library, Failure> {
    if !path.exists() && path.as_os_str() == REFERENCE_ID {
        return Ok(Library::reference());
    }
    Library::load(path).map_err(|e| Failure::input(e.to_string()))
}

fn run_decide(args: &DecideArgs) -> Result<(), Failure> {
    let lib = decide_library(&args.library)?;
    let spec: serde_json::Value = serde_json::from_str(&args.discount)
        .map_err(|e| Failure::input_from("--discount: not valid JSON", e))?;
    let discount =
        Discount::from_json(&spec, "--discount").map_err(|e| Failure::input(e.to_string()))?;
    let k = match &args.k {
        Some(text) => order_flag(text)?,
        None => lib.default_k(),
    };
    let s = lib.resolve_state_text(&args.state).ok_or_else(|| {
        Failure::input(format!(
            "unknown state {:?}: {}",
            args.state,
            lib.state_hint()
        ))
    })?;
    let weights = lib
        .weights(&discount, k)
        .map_err(|e| Failure::input(e.to_string()))?;
    let at = AtState::new(&lib, s);
    let mut out = Vec::with_capacity(512);
    // A library as loaded from its file is version 0, as the service says.
    DecisionView::new(&at, &decide(&at, k, &weights, None), None)
        .with_version(0)
        .write_json(&mut out);
    println!("{}", String::from_utf8_lossy(&out));
    Ok(())
}

fn run_fidelity(args: &FidelityArgs) -> Result<(), Failure> {
    let doc = read_json(&args.mdp)?;
    let report = fidelity(&doc, &stem(&args.mdp), &args.options()).map_err(in_file(&args.mdp))?;
    print!("{}", markdown(&report));
    Ok(())
}

/// `fechner learn --library LIB --transitions LOG`: the estimators of
/// learning while serving, offline.
fn run_learn_library(args: &LearnArgs, lib_path: &Path, log: &Path) -> Result<(), Failure> {
    use fechner::learning::estimate::{Base, Settings};
    use fechner::learning::transition::{parse_batch, BatchError, BatchLimits};
    check_output(&args.output)?;
    let lib = Library::load(lib_path).map_err(|e| Failure::input(e.to_string()))?;
    let text = std::fs::read_to_string(log)
        .map_err(|e| Failure::input_from(format!("{}: cannot read", log.display()), e))?;
    let base = Base::new(
        std::sync::Arc::new(lib),
        Settings {
            prior_weight: args.prior_weight,
            pool_weight: args.pool_weight,
        },
    )
    .map_err(|e| Failure::input(format!("{}: {e}", lib_path.display())))?;
    let mut estimate = base.fresh();
    let limits = BatchLimits {
        max_items: 1,
        reward_bound: None,
    };
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let batch = format!("{{\"transitions\":[{line}]}}");
        let parsed = parse_batch(batch.as_bytes(), base.library(), &limits).map_err(|e| {
            let what = match e {
                BatchError::Syntax(m) => format!("not valid JSON: {m}"),
                BatchError::Invalid(e) => e.to_string().replacen("transitions[0].", "", 1),
            };
            Failure::input(format!("{}: line {}: {what}", log.display(), i + 1))
        })?;
        for t in &parsed {
            base.apply(&mut estimate, t);
        }
    }
    let library = base
        .publish(&estimate)
        .map_err(|e| Failure::input(format!("{}: {e}", lib_path.display())))?;
    write_library(&library, &args.output)
}

fn run_learn(args: &LearnArgs) -> Result<(), Failure> {
    if let (Some(lib), Some(log)) = (&args.library, &args.transitions) {
        return run_learn_library(args, lib, log);
    }
    let opts = args.options()?;
    check_output(&args.output)?;
    let Some(mdp) = &args.mdp else {
        return Err(Failure::input("give an MDP file, or --library"));
    };
    let doc = read_json(mdp)?;
    let name = stem(mdp);
    let library = match (&args.transitions, &args.policy) {
        (Some(path), Some(policy)) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| Failure::input_from(format!("{}: cannot read", path.display()), e))?;
            learn_from_transitions(&doc, &name, &opts, policy, &text)
                .map_err(learn_failure(mdp, Some(path)))?
        }
        (Some(_), None) => {
            return Err(Failure::input(
                "--transitions needs --policy (the policy they follow), or --library",
            ))
        }
        _ => learn_from_mdp(&doc, &name, &opts).map_err(learn_failure(mdp, None))?,
    };
    write_library(&library, &args.output)
}
