//! The `fechner` command line: `build`, `serve`, `decide`, `fidelity`, `learn`,
//! `figures`. It parses flags and
//! calls the library; errors go to stderr with exit status 2 (input) or 1
//! (anything else).

use clap::{Parser, Subcommand};
use fechner::build::{build, BuildOptions, DEFAULT_GAMMAS, DEFAULT_HORIZON};
use fechner::library::Library;
use fechner::maths::discount::{Discount, Order};
use fechner::maths::policy::PolicySpec;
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
    Build {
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
    },
    /// Serve libraries over HTTP/JSON.
    Serve(fechner::server::ServeArgs),
    /// Print the decision for one state and discount spec (offline).
    Decide {
        /// The library file.
        library: PathBuf,
        /// The state: a label, else an index.
        state: String,
        /// The discount spec, JSON, e.g. '{"kind":"horizon","steps":20}'.
        #[arg(long)]
        discount: String,
        /// Post order k (1..1000 or exact) [default: the library's].
        #[arg(long)]
        k: Option<String>,
    },
    /// Measure a Laplace-only library against the exact one on an MDP
    /// (markdown table on stdout).
    Fidelity {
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
    },
    /// Learn a Laplace-only library by TD(0) over the whole γ grid at once,
    /// from episodes sampled on the MDP or from logged transitions.
    Learn {
        /// The MDP file (JSON): states, actions, policies, and the model
        /// episodes are sampled on.
        mdp: PathBuf,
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
        /// Learn from logged transitions (JSON lines {"s","a","r","s2","done"}) instead.
        #[arg(long, requires = "policy")]
        transitions: Option<PathBuf>,
        /// The policy the logged transitions follow.
        #[arg(long)]
        policy: Option<String>,
    },
    /// Redraw the paper's figures 1–6 and S1 from this crate's own maths, as
    /// SVG files in OUTDIR.
    Figures {
        /// Where to write fig1.svg … fig6.svg and figS1.svg (created if missing).
        outdir: PathBuf,
    },
}

/// A failure and its exit status.
enum Failure {
    /// Bad input: exit status 2.
    Input(String),
    /// Anything else: exit status 1.
    Other(String),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Build {
            mdp,
            output,
            policies,
            gammas,
            horizon,
            k,
            no_timelines,
        } => run_build(
            &mdp,
            &output,
            policies.as_deref(),
            gammas,
            horizon,
            &k,
            no_timelines,
        ),
        Command::Serve(args) => return fechner::server::serve_command(args),
        Command::Decide {
            library,
            state,
            discount,
            k,
        } => run_decide(&library, &state, &discount, k.as_deref()),
        Command::Fidelity {
            mdp,
            gammas,
            horizon,
            seed,
        } => run_fidelity(&mdp, gammas, horizon, seed),
        Command::Learn {
            mdp,
            output,
            policies,
            episodes,
            seed,
            gammas,
            horizon,
            transitions,
            policy,
        } => run_learn(
            &mdp,
            &output,
            policies.as_deref(),
            fechner::learn::LearnOptions {
                episodes,
                seed,
                gammas,
                horizon,
                ..Default::default()
            },
            transitions.as_deref().zip(policy.as_deref()),
        ),
        Command::Figures { outdir } => fechner::figures::write_all(&outdir)
            .map(|paths| paths.iter().for_each(|p| println!("{}", p.display())))
            .map_err(|e| Failure::Other(format!("{}: {e}", outdir.display()))),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(msg)) => {
            eprintln!("fechner: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Other(msg)) => {
            eprintln!("fechner: {msg}");
            ExitCode::from(1)
        }
    }
}

fn read_json(path: &Path) -> Result<serde_json::Value, Failure> {
    let text = std::fs::read(path)
        .map_err(|e| Failure::Input(format!("{}: cannot read: {e}", path.display())))?;
    serde_json::from_slice(&text)
        .map_err(|e| Failure::Input(format!("{}: not valid JSON: {e}", path.display())))
}

/// Writes `library` to `output`, in the encoding its extension names.
fn write_library(library: &Library, output: &Path) -> Result<(), Failure> {
    let file = std::fs::File::create(output)
        .map_err(|e| Failure::Other(format!("{}: cannot create: {e}", output.display())))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    library
        .write_for_path(output, &mut w)
        .and_then(|()| std::io::Write::flush(&mut w))
        .map_err(|e| Failure::Other(format!("{}: cannot write: {e}", output.display())))
}

fn run_build(
    mdp_path: &Path,
    output: &Path,
    policies: Option<&str>,
    gammas: usize,
    horizon: usize,
    k: &str,
    no_timelines: bool,
) -> Result<(), Failure> {
    let started = Instant::now();
    // Progress is printed once a build has run this long (1 s; tests lower it).
    let quiet_for = std::env::var("FECHNER_PROGRESS_AFTER_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .map_or(Duration::from_secs(1), Duration::from_millis);
    let input = |e: fechner::maths::InputError| Failure::Input(e.to_string());
    let opts = BuildOptions {
        policies: policies.map(PolicySpec::parse).transpose().map_err(input)?,
        gammas,
        horizon,
        k: Order::parse(k).map_err(|e| Failure::Input(format!("--k: {}", e.message)))?,
        timelines: !no_timelines,
    };
    let doc = read_json(mdp_path)?;
    let stem = mdp_path
        .file_stem()
        .map(|s| s.to_string_lossy().trim_end_matches(".mdp").to_string())
        .unwrap_or_default();
    let progress = |done: usize, total: usize| {
        let elapsed = started.elapsed();
        if elapsed >= quiet_for {
            eprintln!(
                "fechner: evaluated {done}/{total} policies ({:.1} s)",
                elapsed.as_secs_f64()
            );
        }
    };
    let library = build(&doc, &stem, &opts, &progress)
        .map_err(|e| Failure::Input(format!("{}: {e}", mdp_path.display())))?;
    write_library(&library, output)?;
    if started.elapsed() >= quiet_for {
        eprintln!(
            "fechner: wrote {} ({} policies, {} states) in {:.1} s",
            output.display(),
            library.policies.len(),
            library.n_states(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

fn run_decide(library: &Path, state: &str, discount: &str, k: Option<&str>) -> Result<(), Failure> {
    let lib = Library::load(library).map_err(|e| Failure::Input(e.to_string()))?;
    let spec: serde_json::Value = serde_json::from_str(discount)
        .map_err(|e| Failure::Input(format!("--discount: not valid JSON: {e}")))?;
    let discount =
        Discount::from_json(&spec, "--discount").map_err(|e| Failure::Input(e.to_string()))?;
    let k = match k {
        Some(text) => {
            Order::parse(text).map_err(|e| Failure::Input(format!("--k: {}", e.message)))?
        }
        None => lib.default_k,
    };
    let s = lib.resolve_state_text(state).ok_or_else(|| {
        Failure::Input(format!(
            "unknown state {state:?}: give a label such as {:?} or an index below {}",
            lib.states[0],
            lib.n_states()
        ))
    })?;
    let weights = lib
        .weights(&discount, k)
        .map_err(|e| Failure::Input(e.to_string()))?;
    let decision = lib.decide(s, k, &weights, None);
    println!("{}", lib.decision_json(&decision));
    Ok(())
}

fn run_fidelity(mdp: &Path, gammas: usize, horizon: usize, seed: u64) -> Result<(), Failure> {
    let doc = read_json(mdp)?;
    let opts = fechner::fidelity::FidelityOptions {
        gammas,
        horizon,
        seed,
        ..Default::default()
    };
    let stem = mdp
        .file_stem()
        .map(|s| s.to_string_lossy().trim_end_matches(".mdp").to_string())
        .unwrap_or_default();
    let report = fechner::fidelity::fidelity(&doc, &stem, &opts)
        .map_err(|e| Failure::Input(format!("{}: {e}", mdp.display())))?;
    print!("{}", fechner::fidelity::markdown(&report));
    Ok(())
}

fn run_learn(
    mdp: &Path,
    output: &Path,
    policies: Option<&str>,
    mut opts: fechner::learn::LearnOptions,
    transitions: Option<(&Path, &str)>,
) -> Result<(), Failure> {
    let input = |e: fechner::maths::InputError| Failure::Input(e.to_string());
    opts.policies = policies.map(PolicySpec::parse).transpose().map_err(input)?;
    let doc = read_json(mdp)?;
    let stem = mdp
        .file_stem()
        .map(|s| s.to_string_lossy().trim_end_matches(".mdp").to_string())
        .unwrap_or_default();
    let library = match transitions {
        None => fechner::learn::learn_from_mdp(&doc, &stem, &opts)
            .map_err(|e| Failure::Input(format!("{}: {e}", mdp.display())))?,
        Some((path, policy)) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| Failure::Input(format!("{}: cannot read: {e}", path.display())))?;
            fechner::learn::learn_from_transitions(&doc, &stem, &opts, policy, &text)
                .map_err(|e| Failure::Input(format!("{}: {e}", path.display())))?
        }
    };
    write_library(&library, output)
}
