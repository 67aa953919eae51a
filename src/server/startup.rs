//! `fechner serve`: settings, logging, loading, binding, signals, and the
//! bounded drain at shutdown.

use super::app::run;
use super::cancel::Cancel;
use super::config::{LogFormat, ServeArgs};
use super::metrics::ReloadTrigger;
use super::registry::load_set_until;
use super::request_log;
use super::state::AppState;
use std::process::ExitCode;
use std::time::Duration;

fn init_tracing(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    // Colours only for a terminal: a file or a log collector gets plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    // A log line that cannot be written is dropped (and counted). With
    // internal errors logged, the subscriber reports the failure with
    // `eprintln!`, which panics when stderr itself is gone (a closed pipe):
    // every request, logging its line, would then fail.
    let layout = match format {
        LogFormat::Text => request_log::Layout::Text,
        LogFormat::Json => request_log::Layout::Json,
    };
    let sink = request_log::Sink::new(
        Box::new(std::io::stderr()),
        layout,
        request_log::BUFFER_BYTES,
    );
    request_log::install(sink.clone());
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .log_internal_errors(false)
        .with_writer(sink);
    // An error here means a subscriber is already installed; keep that one.
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}

/// Resolves on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {}
        () = term => {}
    }
    tracing::info!("shutting down");
}

/// Reloads the libraries on every SIGHUP.
#[cfg(unix)]
fn spawn_sighup_reload(state: AppState) {
    use tokio::signal::unix::{signal, SignalKind};
    let Ok(mut hup) = signal(SignalKind::hangup()) else {
        tracing::warn!("cannot listen for SIGHUP; reload with POST /admin/reload");
        return;
    };
    tokio::spawn(async move {
        while hup.recv().await.is_some() {
            // Logged and counted inside; the old set keeps serving on failure.
            let _ = state.reload_from(ReloadTrigger::Signal).await;
        }
    });
}

fn log_loaded(id: &str, lib: &crate::library::Library) {
    tracing::info!(
        library = id,
        name = %lib.name(),
        states = lib.n_states(),
        policies = lib.policies().len(),
        timelines = if lib.is_exact() { "exact" } else { "laplace" },
        "library loaded"
    );
}

async fn serve(args: ServeArgs) -> ExitCode {
    let config = args.config();
    let dir = config.policies_dir.clone();
    let reading = config.reading;
    let set =
        match tokio::task::spawn_blocking(move || load_set_until(&dir, reading, &Cancel::never()))
            .await
        {
            Ok(Ok(libs)) => libs,
            Ok(Err(e)) => {
                tracing::error!("{e}");
                return ExitCode::FAILURE;
            }
            Err(e) => {
                tracing::error!("loading the libraries failed: {e}");
                return ExitCode::FAILURE;
            }
        };
    if !config.policies_dir.exists() {
        tracing::info!(
            dir = %config.policies_dir.display(),
            "library directory not found: serving the built-in reference library"
        );
    }
    for (id, lib) in &set.tables {
        log_loaded(id, lib);
    }
    for (id, model) in &set.models {
        tracing::info!(
            id = %id,
            name = model.name(),
            rows = model.rows().len(),
            observation_size = model.observation_size(),
            gammas = model.grid().gammas().len(),
            max_k = model.grid().max_k(),
            "model library loaded"
        );
    }
    let learn = config.learn.clone();
    let state = AppState::from_set(set, config);
    if let Some(learn) = learn {
        if learn.token.is_empty() {
            tracing::error!(
                "--learn needs --learn-token (FECHNER_LEARN_TOKEN): transitions change every client's answers, so the route takes a bearer token"
            );
            return ExitCode::FAILURE;
        }
        start_learning(&state, learn.settings).await;
    }
    let listener = match tokio::net::TcpListener::bind(&args.addr).await {
        Ok(l) => l,
        Err(e) => {
            tracing::error!("cannot listen on {}: {e}", args.addr);
            return ExitCode::FAILURE;
        }
    };
    match listener.local_addr() {
        Ok(addr) => tracing::info!("listening on {addr}"),
        Err(_) => tracing::info!("listening on {}", args.addr),
    }
    #[cfg(unix)]
    spawn_sighup_reload(state.clone());
    match serve_until_stopped(listener, state, args.shutdown_grace()).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("serving failed: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Recovers every learning library from its log (before the server
/// listens, so that it answers from the version its log is at) and
/// attaches learning to `state`.
async fn start_learning(state: &AppState, settings: crate::learning::LearnSettings) {
    use crate::learning::runtime::Install;
    use std::sync::Arc;
    let libraries: Vec<(String, Arc<crate::library::Library>)> = state
        .registry()
        .libraries()
        .iter()
        .map(|l| (l.id().to_string(), Arc::new(l.lib().clone())))
        .collect();
    let weak = state.downgrade();
    let install: Install = Arc::new(move |p| weak.upgrade().is_some_and(|s| s.install_version(p)));
    let handle = tokio::runtime::Handle::current();
    let started = tokio::task::spawn_blocking(move || {
        crate::learning::Learning::start(settings, &libraries, install, &handle)
    })
    .await;
    match started {
        Ok(learning) => {
            if let Some(f) = learning.failure() {
                tracing::error!(
                    problem = %f,
                    "learning is unavailable: transitions are refused (503) until this is fixed and the server restarted"
                );
            }
            let learning = Arc::new(learning);
            learning.spawn_timers();
            state.set_learning(learning);
        }
        Err(e) => tracing::error!("starting learning failed: {e}"),
    }
}

/// [`run`] until SIGTERM or Ctrl-C, then at most `grace` more for the
/// requests in flight: a stuck client cannot hold the process up forever.
async fn serve_until_stopped(
    listener: tokio::net::TcpListener,
    state: AppState,
    grace: Duration,
) -> std::io::Result<()> {
    let (stopping_tx, stopping_rx) = tokio::sync::oneshot::channel::<()>();
    let signal = async move {
        shutdown_signal().await;
        let _ = stopping_tx.send(());
    };
    let deadline = async move {
        if stopping_rx.await.is_ok() {
            tokio::time::sleep(grace).await;
        } else {
            std::future::pending::<()>().await;
        }
    };
    tokio::select! {
        result = run(listener, state, signal) => result,
        () = deadline => {
            tracing::warn!(
                grace_seconds = grace.as_secs_f64(),
                "requests still in flight after the shutdown grace period; exiting anyway"
            );
            Ok(())
        }
    }
}

/// `fechner serve`: loads the libraries, listens, and serves until SIGTERM
/// or Ctrl-C. Exit status 0 after a clean shutdown, 1 when the libraries do
/// not load or the address cannot be bound.
pub fn serve_command(args: ServeArgs) -> ExitCode {
    init_tracing(args.log_format);
    match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => {
            let code = rt.block_on(serve(args));
            request_log::flush();
            // Blocking work abandoned after the grace period must not hold
            // the exit up.
            rt.shutdown_timeout(Duration::from_millis(100));
            code
        }
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            ExitCode::FAILURE
        }
    }
}
