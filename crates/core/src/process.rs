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

/// Completes on Ctrl-C or SIGTERM.
pub async fn shutdown_signal() {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .expect("SIGTERM handler");
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}
