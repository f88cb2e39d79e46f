//! Real-time scheduling for the two threads on the control path: the control loop and the
//! camera capture thread ask the OS for a fixed-priority (`SCHED_FIFO`) slot so that HTTP,
//! WebSocket and build work on a busy machine cannot delay a tick or a frame's poses.
//! Without the privilege (not root, no `CAP_SYS_NICE`) they run at normal priority and the
//! server says so once.

/// The `SCHED_FIFO` priority the control thread asks for (1–99; low, above normal threads).
pub const CONTROL_PRIORITY: i32 = 20;

/// The `SCHED_FIFO` priority the capture thread asks for: below the control thread (a tick
/// pre-empts detection), above every normal thread. Detection and the simulated camera's
/// rendering take ≈ 1 ms of each 33 ms frame.
pub const CAPTURE_PRIORITY: i32 = 10;

/// Gives the calling thread `SCHED_FIFO` at `priority`; an error when not permitted.
pub fn raise_current_thread(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `pthread_self` is always valid for the calling thread and `param` is a fully
    // initialised `sched_param` that outlives the call.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::from_raw_os_error(rc))
    }
}

/// Spawns a thread named `name` that first asks for `SCHED_FIFO` at `priority` (if any),
/// then runs `body`. Returns the thread and whether the priority was granted (known before
/// this returns, so the caller can warn once).
pub fn spawn(
    name: &str,
    priority: Option<i32>,
    body: impl FnOnce() + Send + 'static,
) -> std::io::Result<(std::thread::JoinHandle<()>, bool)> {
    let (granted_tx, granted_rx) = std::sync::mpsc::channel();
    let thread = std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            let _ = granted_tx.send(priority.is_some_and(|p| raise_current_thread(p).is_ok()));
            body();
        })?;
    let granted = granted_rx.recv().unwrap_or(false);
    Ok((thread, granted))
}
