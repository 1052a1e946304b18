//! Ctrl-C and SIGTERM: the first raises the run's stop request (the run stops before its next
//! tool call or motion, writes its report and scene graph, and exits 130 or 143); a second one
//! ends the process at once with the same status.

use anyhow::Context;
use graspgraph_providers::Stop;
use signal_hook::consts::{SIGINT, SIGTERM};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The exit status of a run interrupted by Ctrl-C (128 + SIGINT, as shells report it).
pub const EXIT_INTERRUPTED_BY_CTRL_C: u8 = 130;
/// The exit status of a run interrupted by SIGTERM (128 + SIGTERM).
pub const EXIT_INTERRUPTED_BY_SIGTERM: u8 = 143;

/// The signal handlers of one command and what they raise.
pub struct Interruption {
    stop: Stop,
    /// The exit status of the last signal seen; 0 before any.
    status: Arc<AtomicUsize>,
}

impl Interruption {
    /// Handles Ctrl-C and SIGTERM from now on.
    ///
    /// # Errors
    /// When a handler cannot be installed.
    pub fn install() -> anyhow::Result<Self> {
        let stop = Stop::new();
        let status = Arc::new(AtomicUsize::new(0));
        for (signal, exit) in [
            (SIGINT, EXIT_INTERRUPTED_BY_CTRL_C),
            (SIGTERM, EXIT_INTERRUPTED_BY_SIGTERM),
        ] {
            // Handlers run in the order installed: the exit looks at the flag before this
            // signal sets it, so only a second signal exits at once.
            signal_hook::flag::register_conditional_shutdown(signal, i32::from(exit), stop.flag())
                .and_then(|_| {
                    signal_hook::flag::register_usize(
                        signal,
                        Arc::clone(&status),
                        usize::from(exit),
                    )
                })
                .and_then(|_| signal_hook::flag::register(signal, stop.flag()))
                .context("cannot install the Ctrl-C/SIGTERM handlers")?;
        }
        Ok(Self { stop, status })
    }

    /// The run's stop request.
    pub fn stop(&self) -> &Stop {
        &self.stop
    }

    /// The exit status of an interrupted run: 130 after Ctrl-C, 143 after SIGTERM.
    pub fn exit_code(&self) -> ExitCode {
        match self.status.load(Ordering::SeqCst) {
            143 => ExitCode::from(EXIT_INTERRUPTED_BY_SIGTERM),
            _ => ExitCode::from(EXIT_INTERRUPTED_BY_CTRL_C),
        }
    }
}
