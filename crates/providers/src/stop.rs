//! A run's stop request: Ctrl-C or SIGTERM raises it once, and every layer reads it before its
//! next step. A model call in flight ends at it within [`STOP_POLL`] instead of running on to
//! its deadline.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How often a waiting call looks at the stop request.
pub const STOP_POLL: Duration = Duration::from_millis(25);

/// A run's stop request, shared by everything the run started (clones share it).
#[derive(Debug, Clone, Default)]
pub struct Stop(Arc<AtomicBool>);

impl Stop {
    /// A stop request not raised yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Raises it: the run stops before its next step.
    pub fn raise(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether it was raised.
    pub fn is_raised(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    /// The flag itself, for a signal handler to set (`signal_hook::flag::register`).
    pub fn flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.0)
    }

    /// Sleeps `duration`, waking early when the stop is raised; returns whether it was.
    pub fn sleep(&self, duration: Duration) -> bool {
        let until = Instant::now() + duration;
        loop {
            if self.is_raised() {
                return true;
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            std::thread::sleep(left.min(STOP_POLL));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_raised_stop_cuts_a_sleep_short_and_is_seen_by_every_clone() {
        let stop = Stop::new();
        let other = stop.clone();
        assert!(!stop.sleep(Duration::from_millis(1)));
        let raiser = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            other.raise();
        });
        let started = Instant::now();
        assert!(stop.sleep(Duration::from_secs(30)));
        assert!(started.elapsed() < Duration::from_secs(5));
        raiser.join().expect("joins");
        assert!(stop.is_raised());
    }
}
