//! A simulated robot microcontroller on a pseudo-terminal, speaking the serial protocol.
//!
//! [`SimRobot::spawn`] creates a pty pair and a stable symlink to its slave side
//! (`/tmp/convoy-sim-<pid>-<n>/robot-<id>`); the server opens that path exactly like a real
//! device. The robot's task owns the pty master: it decodes host frames, applies the
//! [`WATCHDOG_TIMEOUT`] (no valid command for 500 ms → wheels stop), answers every valid frame
//! with a status frame, and publishes the wheel speeds it applies for the simulated world
//! ([`SimRobot::wheel_command`] / [`SimRobot::subscribe`]).
//!
//! With a [`LinkKey`] ([`SimRobot::spawn_with_key`]) it accepts only authenticated frames
//! whose tag verifies and whose counter is above every counter it accepted before (a replayed
//! frame is refused, counted as malformed, and answered with a status so that a restarted host
//! learns where to continue), and signs its statuses.
//!
//! Fault hooks: [`SimRobot::cut`] closes the pty and removes the symlink (the port vanishes:
//! the host's reads and writes fail and reopening fails); [`SimRobot::restore`] creates a new
//! pty behind the same symlink path (the port returns); [`SimRobot::inject_garbage`] writes raw
//! bytes to the host.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{mpsc, oneshot, watch};
use tokio_serial::SerialStream;
use tokio_util::sync::CancellationToken;

use crate::link::protocol::{
    self, Decoder, Frame, LinkKey, MAX_AUTH_FRAME_LEN, Message, RobotStatus, Seal,
    WATCHDOG_TIMEOUT, WatchdogState, WireWheelSpeeds,
};

/// The wheel speeds a simulated robot applies, read by the world each physics step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WheelCommand {
    /// Left wheel speed ω_l in rad/s (as quantised on the wire).
    pub left: f64,
    /// Right wheel speed ω_r in rad/s.
    pub right: f64,
    /// The watchdog stopped the wheels (no valid command for 500 ms), or no command ever came.
    pub watchdog: WatchdogState,
}

impl WheelCommand {
    /// The command for stopped wheels with the watchdog tripped (power-up state).
    fn stopped() -> Self {
        Self {
            left: 0.0,
            right: 0.0,
            watchdog: WatchdogState::Tripped,
        }
    }
}

/// Counters of a simulated robot's receiver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SimRobotCounters {
    /// Valid command frames received.
    pub commands: u64,
    /// Valid heartbeat frames received.
    pub heartbeats: u64,
    /// Malformed frames dropped (replayed authenticated frames included).
    pub malformed: u64,
    /// Authenticated frames refused because their counter was not above the last accepted.
    pub replays_refused: u64,
    /// Times the watchdog stopped the wheels.
    pub watchdog_trips: u64,
    /// Status frames written to the host.
    pub statuses_sent: u64,
    /// Status frames dropped because the host side did not drain the pty.
    pub statuses_dropped: u64,
    /// Times the link was cut.
    pub cuts: u64,
}

/// Errors of the simulated robot.
#[derive(Debug, thiserror::Error)]
pub enum SimRobotError {
    /// Creating the pty pair failed.
    #[error("cannot create a pseudo-terminal: {0}")]
    Pty(#[from] tokio_serial::Error),
    /// Creating the directory or symlink failed.
    #[error("cannot create the port symlink {path}: {source}")]
    Symlink {
        /// The symlink path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The pty slave has no name.
    #[error("the pseudo-terminal slave has no path")]
    NoSlavePath,
    /// The robot's task has stopped.
    #[error("the simulated robot has stopped")]
    Stopped,
    /// Writing to the pty failed.
    #[error("writing to the pty: {0}")]
    Write(std::io::Error),
    /// The link is cut, so nothing can be injected.
    #[error("the link is cut")]
    Cut,
    /// [`SimRobot::spawn`] was called outside a tokio runtime.
    #[error("a simulated robot must be spawned inside a tokio runtime")]
    NoRuntime,
}

/// Requests to the robot's task.
enum Control {
    /// Close the pty and remove the symlink.
    Cut(oneshot::Sender<Result<(), SimRobotError>>),
    /// Create a new pty behind the symlink.
    Restore(oneshot::Sender<Result<(), SimRobotError>>),
    /// Write raw bytes to the host.
    Garbage(Vec<u8>, oneshot::Sender<Result<(), SimRobotError>>),
}

/// A simulated robot on a pseudo-terminal. Dropping it stops its task and removes its
/// directory.
#[derive(Debug)]
pub struct SimRobot {
    /// Robot id.
    id: u32,
    /// The stable port path (a symlink to the current pty slave).
    port_path: PathBuf,
    /// The directory holding the symlink (removed on drop).
    dir: PathBuf,
    /// Published wheel speeds.
    wheels: watch::Receiver<WheelCommand>,
    /// Published counters.
    counters: watch::Receiver<SimRobotCounters>,
    /// Requests to the task.
    control: mpsc::Sender<Control>,
    /// Stops the task.
    cancel: CancellationToken,
}

/// Distinguishes the directories of robots spawned by one process.
static NEXT_DIR: AtomicU64 = AtomicU64::new(0);

/// An open pty: the master the robot speaks on, and the slave descriptor the robot keeps open
/// so the master does not read EIO while no host has the port open.
struct Pty {
    /// The master side.
    master: SerialStream,
    /// The slave side, held open and never read.
    _slave: SerialStream,
}

/// Creates a pty pair and points `link` at its slave (atomically replacing any old link).
fn open_pty(link: &Path) -> Result<Pty, SimRobotError> {
    let (master, mut slave) = SerialStream::pair()?;
    slave.set_exclusive(false)?;
    let slave_path = tokio_serial::SerialPort::name(&slave).ok_or(SimRobotError::NoSlavePath)?;
    let tmp = link.with_extension("new");
    let symlink_error = |source| SimRobotError::Symlink {
        path: link.to_path_buf(),
        source,
    };
    match std::fs::remove_file(&tmp) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(symlink_error(e)),
    }
    std::os::unix::fs::symlink(&slave_path, &tmp).map_err(symlink_error)?;
    std::fs::rename(&tmp, link).map_err(symlink_error)?;
    Ok(Pty {
        master,
        _slave: slave,
    })
}

impl SimRobot {
    /// Creates the pty and symlink and spawns the robot's task on the current tokio runtime
    /// (an unauthenticated link).
    pub fn spawn(id: u32) -> Result<SimRobot, SimRobotError> {
        Self::spawn_with_key(id, None)
    }

    /// Like [`SimRobot::spawn`]; with `Some(key)` the robot accepts only frames authenticated
    /// with `key` and never a counter twice.
    pub fn spawn_with_key(id: u32, key: Option<LinkKey>) -> Result<SimRobot, SimRobotError> {
        let runtime =
            tokio::runtime::Handle::try_current().map_err(|_| SimRobotError::NoRuntime)?;
        let n = NEXT_DIR.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("convoy-sim-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|source| SimRobotError::Symlink {
            path: dir.clone(),
            source,
        })?;
        let port_path = dir.join(format!("robot-{id}"));
        let pty = match open_pty(&port_path) {
            Ok(pty) => pty,
            Err(error) => {
                let _ = std::fs::remove_dir_all(&dir);
                return Err(error);
            }
        };
        let (wheels_tx, wheels) = watch::channel(WheelCommand::stopped());
        let (counters_tx, counters) = watch::channel(SimRobotCounters::default());
        let (control, control_rx) = mpsc::channel(8);
        let cancel = CancellationToken::new();
        let task = RobotTask {
            port_path: port_path.clone(),
            pty: Some(pty),
            wheels: wheels_tx,
            counters: counters_tx,
            control: control_rx,
            cancel: cancel.clone(),
            decoder: Decoder::with_key(key.clone()),
            key,
            last_counter: 0,
            replays_refused: 0,
            last_ack_seq: 0,
            frames_ok: 0,
            seq: 0,
            applied: WireWheelSpeeds::default(),
            watchdog: WatchdogState::Tripped,
            last_command: None,
        };
        runtime.spawn(task.run());
        Ok(SimRobot {
            id,
            port_path,
            dir,
            wheels,
            counters,
            control,
            cancel,
        })
    }

    /// The robot's id.
    pub fn id(&self) -> u32 {
        self.id
    }

    /// The stable serial port path to open (a symlink to the current pty slave).
    pub fn port_path(&self) -> &Path {
        &self.port_path
    }

    /// The wheel speeds the robot applies now.
    pub fn wheel_command(&self) -> WheelCommand {
        *self.wheels.borrow()
    }

    /// A receiver of the applied wheel speeds (changes on every command and watchdog trip).
    pub fn subscribe(&self) -> watch::Receiver<WheelCommand> {
        self.wheels.clone()
    }

    /// The receiver's counters.
    pub fn counters(&self) -> SimRobotCounters {
        *self.counters.borrow()
    }

    /// Sends a request to the task and waits for its answer.
    async fn request(
        &self,
        make: impl FnOnce(oneshot::Sender<Result<(), SimRobotError>>) -> Control,
    ) -> Result<(), SimRobotError> {
        let (tx, rx) = oneshot::channel();
        self.control
            .send(make(tx))
            .await
            .map_err(|_| SimRobotError::Stopped)?;
        rx.await.map_err(|_| SimRobotError::Stopped)?
    }

    /// Cuts the link: closes the pty (the host sees a hang-up) and removes the symlink (the
    /// host cannot reopen). The wheels keep their command until the watchdog stops them, as on
    /// a real robot that lost its radio. Cutting a cut link does nothing.
    pub async fn cut(&self) -> Result<(), SimRobotError> {
        self.request(Control::Cut).await
    }

    /// Restores the link: a new pty behind the same symlink path. Restoring a live link does
    /// nothing.
    pub async fn restore(&self) -> Result<(), SimRobotError> {
        self.request(Control::Restore).await
    }

    /// Writes raw bytes to the host, as line noise would.
    pub async fn inject_garbage(&self, bytes: Vec<u8>) -> Result<(), SimRobotError> {
        self.request(|tx| Control::Garbage(bytes, tx)).await
    }
}

impl Drop for SimRobot {
    fn drop(&mut self) {
        self.cancel.cancel();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The simulated microcontroller's state, owned by its task.
struct RobotTask {
    /// The symlink path.
    port_path: PathBuf,
    /// The pty, `None` while the link is cut.
    pty: Option<Pty>,
    /// Applied wheel speeds.
    wheels: watch::Sender<WheelCommand>,
    /// Counters.
    counters: watch::Sender<SimRobotCounters>,
    /// Requests.
    control: mpsc::Receiver<Control>,
    /// Stop.
    cancel: CancellationToken,
    /// Frame decoder (persists across cuts, like firmware state).
    decoder: Decoder,
    /// The link key, if the link is authenticated.
    key: Option<LinkKey>,
    /// Authenticated links: the highest host counter accepted (0 before the first).
    last_counter: u32,
    /// Authenticated frames refused as replays.
    replays_refused: u64,
    /// Sequence number of the last valid host frame.
    last_ack_seq: u16,
    /// Valid host frames (wrapping, as reported on the wire).
    frames_ok: u16,
    /// Next status sequence number.
    seq: u32,
    /// Wheel speeds applied.
    applied: WireWheelSpeeds,
    /// Watchdog state.
    watchdog: WatchdogState,
    /// When the last valid command arrived.
    last_command: Option<Instant>,
}

impl RobotTask {
    /// Serves the pty, the watchdog and fault requests until cancelled.
    async fn run(mut self) {
        let mut buf = [0u8; 256];
        loop {
            let deadline = self
                .last_command
                .filter(|_| self.watchdog == WatchdogState::Running)
                .map(|at| at + WATCHDOG_TIMEOUT);
            let watchdog = async {
                match deadline {
                    Some(at) => tokio::time::sleep_until(at.into()).await,
                    None => std::future::pending().await,
                }
            };
            let read = async {
                match self.pty.as_mut() {
                    Some(pty) => pty.master.read(&mut buf).await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                () = self.cancel.cancelled() => break,
                request = self.control.recv() => match request {
                    Some(request) => self.on_control(request).await,
                    None => break,
                },
                () = watchdog => self.trip_watchdog(),
                read = read => match read {
                    Ok(n) if n > 0 => {
                        let bytes = buf[..n].to_vec();
                        self.on_bytes(&bytes).await;
                    }
                    // The master only reads EOF/EIO if every slave descriptor closed, which
                    // cannot happen while we hold one; treat it as our pty breaking.
                    _ => self.pty = None,
                },
            }
        }
    }

    /// Stops the wheels because no valid command arrived for the watchdog timeout.
    fn trip_watchdog(&mut self) {
        self.watchdog = WatchdogState::Tripped;
        self.applied = WireWheelSpeeds::default();
        self.publish_wheels();
        self.counters.send_modify(|c| c.watchdog_trips += 1);
    }

    /// Publishes the applied wheel speeds.
    fn publish_wheels(&self) {
        self.wheels.send_replace(WheelCommand {
            left: self.applied.left_rad_s(),
            right: self.applied.right_rad_s(),
            watchdog: self.watchdog,
        });
    }

    /// Handles a fault request.
    async fn on_control(&mut self, request: Control) {
        match request {
            Control::Cut(reply) => {
                if self.pty.take().is_some() {
                    self.counters.send_modify(|c| c.cuts += 1);
                }
                let result = match std::fs::remove_file(&self.port_path) {
                    Ok(()) => Ok(()),
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
                    Err(source) => Err(SimRobotError::Symlink {
                        path: self.port_path.clone(),
                        source,
                    }),
                };
                let _ = reply.send(result);
            }
            Control::Restore(reply) => {
                let result = if self.pty.is_some() {
                    Ok(())
                } else {
                    open_pty(&self.port_path).map(|pty| self.pty = Some(pty))
                };
                let _ = reply.send(result);
            }
            Control::Garbage(bytes, reply) => {
                let result = match self.pty.as_mut() {
                    Some(pty) => pty
                        .master
                        .write_all(&bytes)
                        .await
                        .map_err(SimRobotError::Write),
                    None => Err(SimRobotError::Cut),
                };
                let _ = reply.send(result);
            }
        }
    }

    /// Decodes host bytes, applies commands and answers each valid frame with a status.
    async fn on_bytes(&mut self, bytes: &[u8]) {
        let mut frames = Vec::new();
        let mut malformed = 0u64;
        self.decoder.push_sealed(bytes, |result| match result {
            Ok(frame) => frames.push(frame),
            Err(_) => malformed += 1,
        });
        let mut commands = 0u64;
        let mut heartbeats = 0u64;
        let mut replays = 0u64;
        for (frame, seal) in &frames {
            if matches!(frame.message, Message::Status(_)) {
                // A status frame is robot → host only; a robot ignores it.
                continue;
            }
            if self.key.is_some() {
                if seal.counter <= self.last_counter {
                    replays += 1;
                    continue;
                }
                self.last_counter = seal.counter;
            }
            match frame.message {
                Message::Command(speeds) => {
                    commands += 1;
                    self.applied = speeds;
                    self.watchdog = WatchdogState::Running;
                    self.last_command = Some(Instant::now());
                }
                Message::Heartbeat => heartbeats += 1,
                Message::Status(_) => continue,
            }
            self.last_ack_seq = frame.seq;
            self.frames_ok = self.frames_ok.wrapping_add(1);
        }
        if commands > 0 {
            self.publish_wheels();
        }
        self.replays_refused += replays;
        self.counters.send_modify(|c| {
            c.commands += commands;
            c.heartbeats += heartbeats;
            c.malformed += malformed + replays;
            c.replays_refused += replays;
        });
        if commands + heartbeats + replays > 0 {
            self.send_status().await;
        }
    }

    /// Writes one status frame; drops it if the host is not draining the pty.
    async fn send_status(&mut self) {
        let Some(pty) = self.pty.as_mut() else { return };
        let status = RobotStatus {
            ack_seq: self.last_ack_seq,
            watchdog: self.watchdog,
            applied: self.applied,
            frames_ok: self.frames_ok,
            frames_malformed: (self.decoder.counters().malformed + self.replays_refused) as u16,
        };
        let mut out = Vec::with_capacity(MAX_AUTH_FRAME_LEN);
        let message = Message::Status(status);
        match &self.key {
            Some(key) => {
                let seal = Seal {
                    counter: self.seq,
                    ack_counter: self.last_counter,
                };
                protocol::encode_authenticated_into(&message, seal, key, &mut out);
            }
            None => protocol::encode_into(
                &Frame {
                    seq: self.seq as u16,
                    message,
                },
                &mut out,
            ),
        }
        self.seq = self.seq.wrapping_add(1);
        let write =
            tokio::time::timeout(protocol::COMMAND_PERIOD, pty.master.write_all(&out)).await;
        match write {
            Ok(Ok(())) => self.counters.send_modify(|c| c.statuses_sent += 1),
            _ => self.counters.send_modify(|c| c.statuses_dropped += 1),
        }
    }
}

#[cfg(test)]
mod tests {
    //! The simulated robot driven by a raw host that writes bytes to its port directly.

    use super::*;
    use std::time::Duration;
    use tokio_serial::SerialPortBuilderExt;

    async fn open_raw(robot: &SimRobot) -> SerialStream {
        tokio_serial::new(robot.port_path().to_string_lossy(), 115_200)
            .exclusive(false)
            .open_native_async()
            .unwrap()
    }

    fn command(seq: u16, left: f64, right: f64) -> Vec<u8> {
        protocol::encode(&Frame {
            seq,
            message: Message::Command(WireWheelSpeeds::from_rad_s(left, right)),
        })
    }

    /// Reads from `port` until a status frame arrives (or 1 s passes).
    async fn read_status(port: &mut SerialStream, decoder: &mut Decoder) -> Option<RobotStatus> {
        let mut buf = [0u8; 64];
        let deadline = tokio::time::Instant::now() + Duration::from_secs(1);
        loop {
            let n = tokio::time::timeout_at(deadline, port.read(&mut buf))
                .await
                .ok()?
                .ok()?;
            for frame in decoder.push_frames(&buf[..n]) {
                if let Message::Status(status) = frame.message {
                    return Some(status);
                }
            }
        }
    }

    #[test]
    fn spawning_outside_a_runtime_is_an_error() {
        assert!(matches!(SimRobot::spawn(6), Err(SimRobotError::NoRuntime)));
    }

    #[tokio::test]
    async fn powers_up_stopped_and_exposes_a_symlinked_port() {
        let robot = SimRobot::spawn(7).unwrap();
        assert!(robot.port_path().ends_with("robot-7"));
        let target = std::fs::read_link(robot.port_path()).unwrap();
        assert!(target.starts_with("/dev/pts/"), "{}", target.display());
        assert_eq!(robot.wheel_command(), WheelCommand::stopped());
        let dir = robot.port_path().parent().unwrap().to_path_buf();
        drop(robot);
        assert!(!dir.exists(), "the symlink directory is removed on drop");
    }

    #[tokio::test]
    async fn watchdog_stops_the_robot_after_500_ms_without_a_command() {
        let robot = SimRobot::spawn(8).unwrap();
        let mut port = open_raw(&robot).await;
        let mut decoder = Decoder::new();
        let mut wheels = robot.subscribe();
        port.write_all(&command(1, 2.5, -1.0)).await.unwrap();
        let status = read_status(&mut port, &mut decoder).await.unwrap();
        let commanded_at = Instant::now();
        assert_eq!(status.ack_seq, 1);
        assert_eq!(status.watchdog, WatchdogState::Running);
        assert_eq!(robot.wheel_command().left, 2.5);
        assert_eq!(robot.wheel_command().right, -1.0);
        // Heartbeats keep the link alive but do not feed the wheel watchdog.
        for seq in 2..6 {
            tokio::time::sleep(Duration::from_millis(100)).await;
            let heartbeat = protocol::encode(&Frame {
                seq,
                message: Message::Heartbeat,
            });
            port.write_all(&heartbeat).await.unwrap();
        }
        wheels.borrow_and_update();
        tokio::time::timeout(Duration::from_secs(1), async {
            while wheels.borrow_and_update().watchdog != WatchdogState::Tripped {
                wheels.changed().await.unwrap();
            }
        })
        .await
        .unwrap();
        let stopped_after = commanded_at.elapsed();
        assert!(
            stopped_after >= Duration::from_millis(480)
                && stopped_after <= Duration::from_millis(650),
            "stopped after {stopped_after:?}"
        );
        assert_eq!(robot.wheel_command().left, 0.0);
        assert_eq!(robot.wheel_command().right, 0.0);
        assert_eq!(robot.counters().watchdog_trips, 1);
        assert_eq!(robot.counters().heartbeats, 4);
        // The next status reports the trip.
        port.write_all(&protocol::encode(&Frame {
            seq: 9,
            message: Message::Heartbeat,
        }))
        .await
        .unwrap();
        let mut status = read_status(&mut port, &mut decoder).await.unwrap();
        while status.ack_seq != 9 {
            status = read_status(&mut port, &mut decoder).await.unwrap();
        }
        assert_eq!(status.watchdog, WatchdogState::Tripped);
        assert_eq!(status.applied, WireWheelSpeeds::default());
        // A new command restarts the wheels.
        port.write_all(&command(10, 1.0, 1.0)).await.unwrap();
        assert!(read_status(&mut port, &mut decoder).await.is_some());
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert_eq!(robot.wheel_command().watchdog, WatchdogState::Running);
        assert_eq!(robot.wheel_command().left, 1.0);
    }

    #[tokio::test]
    async fn host_garbage_is_counted_and_the_following_command_applied() {
        let robot = SimRobot::spawn(9).unwrap();
        let mut port = open_raw(&robot).await;
        let mut decoder = Decoder::new();
        let mut bytes = vec![0x41, 0x54, 0x2B, 0x0D, 0x0A]; // "AT+\r\n", modem noise
        let mut corrupted = command(1, 4.0, 4.0);
        corrupted[4] ^= 0x02; // seq byte 0x01 -> 0x03: CRC mismatch
        bytes.extend(corrupted);
        bytes.extend(command(2, -0.5, 0.5));
        port.write_all(&bytes).await.unwrap();
        let status = read_status(&mut port, &mut decoder).await.unwrap();
        assert_eq!(status.ack_seq, 2);
        assert_eq!(status.frames_ok, 1);
        assert_eq!(status.frames_malformed, 2);
        assert_eq!(robot.counters().malformed, 2);
        assert_eq!(robot.counters().commands, 1);
        assert_eq!(robot.wheel_command().left, -0.5);
        assert_eq!(robot.wheel_command().right, 0.5);
    }

    #[tokio::test]
    async fn cut_removes_the_port_and_restore_brings_it_back() {
        let robot = SimRobot::spawn(10).unwrap();
        let first_target = std::fs::read_link(robot.port_path()).unwrap();
        let mut port = open_raw(&robot).await;
        robot.cut().await.unwrap();
        assert!(!robot.port_path().exists());
        assert!(matches!(
            robot.inject_garbage(vec![1, 2, 3]).await,
            Err(SimRobotError::Cut)
        ));
        // The host's open descriptor is hung up: a read ends (EOF or EIO) instead of waiting.
        let mut buf = [0u8; 8];
        let read = tokio::time::timeout(Duration::from_secs(1), port.read(&mut buf))
            .await
            .expect("a hung-up port does not block");
        assert!(matches!(read, Ok(0) | Err(_)), "{read:?}");
        assert!(
            tokio_serial::new(robot.port_path().to_string_lossy(), 115_200)
                .exclusive(false)
                .open_native_async()
                .is_err()
        );
        robot.cut().await.unwrap(); // idempotent
        robot.restore().await.unwrap();
        robot.restore().await.unwrap(); // idempotent
        assert!(std::fs::read_link(robot.port_path()).is_ok());
        let mut port = open_raw(&robot).await;
        port.write_all(&command(1, 0.75, 0.75)).await.unwrap();
        let mut decoder = Decoder::new();
        let status = read_status(&mut port, &mut decoder).await.unwrap();
        assert_eq!(status.applied, WireWheelSpeeds::from_rad_s(0.75, 0.75));
        assert_eq!(robot.counters().cuts, 1);
        drop(first_target);
    }
}
