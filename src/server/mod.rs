//! The HTTP/JSON decision service (contract §7).

/// Flags of `fechner serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {}

/// Runs `fechner serve`.
pub fn serve_command(_args: ServeArgs) -> std::process::ExitCode {
    std::process::ExitCode::from(1)
}
