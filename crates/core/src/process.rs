//! I/O: what every rovbridge executable does at its edges — logs to stderr (filter from
//! `RUST_LOG`, default `info`; colours only when stderr is a terminal) and stops on Ctrl-C or
//! SIGTERM.

use std::io::IsTerminal;

/// Sets up `tracing` to stderr, so stdout stays free for the machine-readable ready lines.
/// ANSI colours only on a terminal: a piped or redirected log stays plain text.
pub fn init_tracing() {
    tracing_subscriber::fmt()
        .with_ansi(std::io::stderr().is_terminal())
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        // A log line that cannot be written (a full disk, a closed pipe) is lost, not reported
        // with `eprintln!`, which panics when stderr fails: the log must never stop the vehicle.
        .log_internal_errors(false)
        .init();
}

/// Installs the SIGINT (Ctrl-C) and SIGTERM handlers at once, and returns a future that
/// completes on either. Call it before saying "ready": from then on either signal is a clean
/// stop, never the default action (which kills the process with no clean-up). Needs a tokio
/// runtime.
pub fn shutdown_signal() -> impl std::future::Future<Output = ()> + Send + 'static {
    use tokio::signal::unix::{signal, SignalKind};
    let mut interrupt = signal(SignalKind::interrupt()).expect("SIGINT handler");
    let mut terminate = signal(SignalKind::terminate()).expect("SIGTERM handler");
    async move {
        tokio::select! {
            _ = interrupt.recv() => {}
            _ = terminate.recv() => {}
        }
    }
}
