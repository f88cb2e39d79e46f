//! Where the fleet reads the time: the system's monotonic clock in the server, or a simulated
//! clock that a lockstep simulation ([`crate::soak`]) advances one control step at a time, so
//! watchdogs, pose ages and formation timings run on simulated seconds, as fast as the CPU
//! allows.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A monotonic clock.
pub trait Clock: Send + Sync {
    /// The current instant.
    fn now(&self) -> Instant;
}

/// The operating system's monotonic clock ([`Instant::now`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Instant {
        Instant::now()
    }
}

/// A simulated clock: starts at the instant it was made and moves only when advanced.
#[derive(Debug)]
pub struct SimClock {
    origin: Instant,
    elapsed_ns: AtomicU64,
}

impl Default for SimClock {
    fn default() -> Self {
        Self::new()
    }
}

impl SimClock {
    /// A clock at zero simulated seconds.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
            elapsed_ns: AtomicU64::new(0),
        }
    }

    /// Moves the clock forward by `step`.
    pub fn advance(&self, step: Duration) {
        let ns = u64::try_from(step.as_nanos()).unwrap_or(u64::MAX);
        self.elapsed_ns.fetch_add(ns, Ordering::Relaxed);
    }

    /// Simulated time since the clock was made.
    pub fn elapsed(&self) -> Duration {
        Duration::from_nanos(self.elapsed_ns.load(Ordering::Relaxed))
    }
}

impl Clock for SimClock {
    fn now(&self) -> Instant {
        self.origin + self.elapsed()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_simulated_clock_moves_only_when_advanced() {
        let clock = SimClock::new();
        let t0 = clock.now();
        std::thread::sleep(Duration::from_millis(5));
        assert_eq!(clock.now(), t0, "wall time does not move it");
        clock.advance(Duration::from_millis(20));
        clock.advance(Duration::from_millis(30));
        assert_eq!(clock.now() - t0, Duration::from_millis(50));
        assert_eq!(clock.elapsed(), Duration::from_millis(50));
    }
}
