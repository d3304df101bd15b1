//! The log: `tracing` events to stderr, never a panic.
//!
//! A broken stderr (a closed pipe, `2>/dev/full`) must not take the run down: the
//! subscriber's own "unable to write" report is switched off (it is an `eprintln!`,
//! which panics on the same broken stderr), and the writer swallows write errors, so a
//! log line that cannot be written is dropped and the run goes on, with its summary
//! written and its exit code as the contract says.

use std::io::{self, Write};

use tracing_subscriber::fmt::MakeWriter;

/// Stderr whose write errors are ignored: a failed write reports the whole buffer as
/// written, so nothing retries it or reports it.
#[derive(Debug, Clone, Copy, Default)]
pub struct LossyStderr;

impl Write for LossyStderr {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        // around a progress bar on screen, never into it
        crate::progress::suspend(|| {
            let _ = io::stderr().write_all(buf);
        });
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        let _ = io::stderr().flush();
        Ok(())
    }
}

impl<'a> MakeWriter<'a> for LossyStderr {
    type Writer = LossyStderr;

    fn make_writer(&'a self) -> Self::Writer {
        LossyStderr
    }
}

/// Install the subscriber: `RUST_LOG` or `warn`, to [`LossyStderr`], coloured only when
/// stderr is a terminal and `NO_COLOR` is unset.
pub fn init() {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(LossyStderr)
        // colour only for a person at a terminal: no escape codes in a file or a pipe
        .with_ansi(
            std::io::IsTerminal::is_terminal(&std::io::stderr())
                && std::env::var_os("NO_COLOR").is_none(),
        )
        .log_internal_errors(false)
        .try_init();
}
