//! Real-time scheduling of the control thread (issue 8, load): under CPU contention (a busy
//! host, hundreds of WebSocket clients) a normally scheduled thread wakes late, and the tick
//! period's tail grows by tens of milliseconds. `SCHED_FIFO` lets the control thread preempt
//! ordinary threads the moment its timer fires. It sleeps between ticks, so it cannot starve
//! the host. Needs `CAP_SYS_NICE` (or an `RLIMIT_RTPRIO`); without it the loop runs with
//! normal scheduling and a warning is logged.

/// Highest `SCHED_FIFO` priority on Linux.
pub const MAX_PRIORITY: u8 = 99;

/// Errors promoting the thread.
#[derive(Debug, thiserror::Error)]
pub enum RealtimeError {
    /// The priority is outside 1..=99.
    #[error("real-time priority {0} must be in 1..={MAX_PRIORITY}")]
    Priority(u8),
    /// The kernel refused (usually: no CAP_SYS_NICE).
    #[error("cannot switch the control thread to SCHED_FIFO: {0}")]
    Refused(std::io::Error),
}

/// Switches the calling thread to `SCHED_FIFO` at `priority` (1..=99).
pub fn promote_current_thread(priority: u8) -> Result<(), RealtimeError> {
    if !(1..=MAX_PRIORITY).contains(&priority) {
        return Err(RealtimeError::Priority(priority));
    }
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: `pthread_self()` is the calling thread's valid handle and `param` is a valid,
    // initialised `sched_param` that outlives the call; the call has no other preconditions.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(RealtimeError::Refused(std::io::Error::from_raw_os_error(
            rc,
        )))
    }
}

/// [`promote_current_thread`] for the control loop: `0` keeps normal scheduling; a refusal
/// is logged, not fatal (the loop still runs, with more jitter).
pub fn promote_control_thread(priority: u8) {
    if priority == 0 {
        return;
    }
    if let Err(e) = promote_current_thread(priority) {
        tracing::warn!("{e}; the control loop runs with normal scheduling");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_priorities_are_rejected() {
        assert!(matches!(
            promote_current_thread(0),
            Err(RealtimeError::Priority(0))
        ));
        assert!(matches!(
            promote_current_thread(100),
            Err(RealtimeError::Priority(100))
        ));
    }
}
