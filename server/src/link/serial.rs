//! The serial transport: one tokio task per robot that owns its port.
//!
//! The control loop hands commands to [`LinkHandle::send`], which only replaces the latest
//! value in a `watch` channel: it never waits on the port. The task writes each new command
//! once (a stale command is never re-sent: the robot's watchdog must see silence when the
//! control loop stops), sends a heartbeat after [`LinkConfig::heartbeat_period`] without a
//! write, reads the robot's status frames, and publishes a [`LinkStatus`] snapshot. When the
//! port cannot be opened, hangs up (EOF / EIO) or a write fails, the robot is
//! [`LinkState::Offline`] and the task retries every [`LinkConfig::retry_period`] until the path
//! opens again.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::sync::{broadcast, watch};
use tokio_serial::{SerialPortBuilderExt, SerialStream};
use tokio_util::sync::CancellationToken;

use super::protocol::{
    self, DEFAULT_BAUD, Decoder, Frame, HEARTBEAT_PERIOD, LinkKey, MAX_AUTH_FRAME_LEN, Message,
    RobotStatus, Seal, WireWheelSpeeds,
};

/// How to reach one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// The robot this link serves (for logs and the status snapshot).
    pub robot_id: u32,
    /// Serial device path (`/dev/rfcomm0`, `/dev/ttyUSB0`, or a simulated robot's pty symlink).
    pub path: PathBuf,
    /// Baud rate (the thesis robots: 115200).
    pub baud: u32,
    /// Send a heartbeat when nothing was written for this long (default 200 ms: ≥ 5 Hz).
    pub heartbeat_period: Duration,
    /// Retry opening the port this often while it is missing (default 200 ms).
    pub retry_period: Duration,
    /// Give up on one frame write after this long (default 20 ms, one control period); the
    /// frame is dropped and counted, and after [`MAX_CONSECUTIVE_WRITE_TIMEOUTS`] in a row the
    /// port is treated as hung up.
    pub write_timeout: Duration,
    /// The robot's link key: `Some` authenticates every frame (protocol version 2) and drops
    /// status frames whose tag does not verify.
    pub key: Option<LinkKey>,
}

/// Consecutive write timeouts after which the port is considered gone.
pub const MAX_CONSECUTIVE_WRITE_TIMEOUTS: u32 = 5;

impl LinkConfig {
    /// A configuration with the default rates.
    pub fn new(robot_id: u32, path: impl Into<PathBuf>, baud: u32) -> Self {
        Self {
            robot_id,
            path: path.into(),
            baud,
            heartbeat_period: HEARTBEAT_PERIOD,
            retry_period: Duration::from_millis(200),
            write_timeout: Duration::from_millis(20),
            key: None,
        }
    }

    /// The same link, authenticated with `key` (or not, with `None`).
    pub fn with_key(mut self, key: Option<LinkKey>) -> Self {
        self.key = key;
        self
    }

    /// A configuration at the default baud rate (115200).
    pub fn with_default_baud(robot_id: u32, path: impl Into<PathBuf>) -> Self {
        Self::new(robot_id, path, DEFAULT_BAUD)
    }
}

/// Whether the port is open.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LinkState {
    /// The port is open; commands are being written.
    Online,
    /// The port is missing or hung up; the task retries opening it.
    Offline,
}

/// A snapshot of one link's state and counters (all counters since the task started).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkStatus {
    /// The robot served.
    pub robot_id: u32,
    /// Port open or not.
    pub state: LinkState,
    /// Command frames written completely.
    pub commands_sent: u64,
    /// Heartbeat frames written completely.
    pub heartbeats_sent: u64,
    /// Valid status frames (acknowledgements) received from the robot.
    pub acks_received: u64,
    /// Malformed frames received and dropped.
    pub malformed: u64,
    /// Bytes discarded with malformed frames.
    pub discarded_bytes: u64,
    /// Times the port came back after having been online.
    pub reconnects: u64,
    /// Writes that failed with an I/O error (each one takes the link offline).
    pub write_errors: u64,
    /// Frames dropped because a write timed out.
    pub write_timeouts: u64,
    /// When the last valid status frame arrived.
    pub last_ack_at: Option<Instant>,
    /// The last status the robot reported.
    pub last_robot_status: Option<RobotStatus>,
    /// Time from writing a frame to receiving the status that acknowledges it.
    pub last_round_trip: Option<Duration>,
    /// The last error seen (open failure, hang-up...), for operators.
    pub last_error: Option<String>,
}

impl LinkStatus {
    /// A fresh, offline snapshot.
    fn new(robot_id: u32) -> Self {
        Self {
            robot_id,
            state: LinkState::Offline,
            commands_sent: 0,
            heartbeats_sent: 0,
            acks_received: 0,
            malformed: 0,
            discarded_bytes: 0,
            reconnects: 0,
            write_errors: 0,
            write_timeouts: 0,
            last_ack_at: None,
            last_robot_status: None,
            last_round_trip: None,
            last_error: None,
        }
    }

    /// Age of the last acknowledgement at `now` (`None` if none was ever received).
    pub fn last_ack_age(&self, now: Instant) -> Option<Duration> {
        self.last_ack_at.map(|at| now.saturating_duration_since(at))
    }

    /// The port is open and the robot acknowledged a frame within `max_ack_age`.
    pub fn is_alive(&self, now: Instant, max_ack_age: Duration) -> bool {
        self.state == LinkState::Online
            && self.last_ack_age(now).is_some_and(|age| age <= max_ack_age)
    }
}

/// When one command frame was handed to the control loop and when its last byte was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteRecord {
    /// The robot served.
    pub robot_id: u32,
    /// Sequence number of the frame.
    pub seq: u16,
    /// The control tick that produced the command (as given to [`LinkHandle::send`]).
    pub tick: Instant,
    /// When the write of the frame's last byte to the port returned.
    pub written: Instant,
}

impl WriteRecord {
    /// Tick → last byte written latency.
    pub fn latency(&self) -> Duration {
        self.written.saturating_duration_since(self.tick)
    }
}

/// The latest command waiting to be written.
#[derive(Debug, Clone, Copy)]
struct PendingCommand {
    /// Quantised wheel speeds.
    speeds: WireWheelSpeeds,
    /// The control tick that produced it.
    tick: Instant,
}

/// Shared sides of the channels between handles and the task.
#[derive(Debug)]
struct Shared {
    /// Latest command (the task reads it when it changes).
    commands: watch::Sender<Option<PendingCommand>>,
    /// Write records for latency measurement.
    writes: broadcast::Sender<WriteRecord>,
}

/// The control loop's side of one robot link. Cheap to clone; the task stops (after commanding
/// the robot to stop) when the cancellation token fires or every handle is dropped.
#[derive(Debug, Clone)]
pub struct LinkHandle {
    /// Channels shared with the task.
    shared: Arc<Shared>,
    /// Status snapshots published by the task.
    status: watch::Receiver<LinkStatus>,
}

/// Capacity of the write-record channel (a slow subscriber loses the oldest records).
const WRITE_RECORD_CAPACITY: usize = 4096;

impl LinkHandle {
    /// Hands the latest wheel speeds (rad/s) to the link; never waits. A command not yet written
    /// when the next one arrives is replaced (only the latest matters). `tick` is the control
    /// tick's start, used for the tick → write latency record. Speeds are quantised to
    /// 0.001 rad/s and saturated at ±32.767 rad/s; a NaN speed is sent as 0.
    pub fn send(&self, left_rad_s: f64, right_rad_s: f64, tick: Instant) {
        self.shared.commands.send_replace(Some(PendingCommand {
            speeds: WireWheelSpeeds::from_rad_s(left_rad_s, right_rad_s),
            tick,
        }));
    }

    /// The current status snapshot.
    pub fn state(&self) -> LinkStatus {
        self.status.borrow().clone()
    }

    /// A receiver of status snapshots (changes whenever a counter or the state changes).
    pub fn subscribe_status(&self) -> watch::Receiver<LinkStatus> {
        self.status.clone()
    }

    /// A receiver of a [`WriteRecord`] per command written (for latency benchmarks).
    pub fn subscribe_writes(&self) -> broadcast::Receiver<WriteRecord> {
        self.shared.writes.subscribe()
    }

    /// Waits until the link task has ended (after cancellation).
    pub async fn stopped(&self) {
        let mut status = self.status.clone();
        while status.changed().await.is_ok() {}
    }
}

/// Spawns the link task for one robot on the current tokio runtime (like `tokio::spawn`, it
/// must be called from within a runtime). The task stops when `cancel` fires or every
/// [`LinkHandle`] clone is dropped; either way it first commands the robot to stop.
pub fn spawn_link(cfg: LinkConfig, cancel: CancellationToken) -> LinkHandle {
    let (commands, commands_rx) = watch::channel(None);
    let (writes, _) = broadcast::channel(WRITE_RECORD_CAPACITY);
    let (status_tx, status) = watch::channel(LinkStatus::new(cfg.robot_id));
    let shared = Arc::new(Shared { commands, writes });
    // A robot with a key has accepted no counter before 1; an open link starts at seq 0.
    let counter = u32::from(cfg.key.is_some());
    let task = LinkTask {
        cfg,
        cancel,
        commands: commands_rx,
        writes: shared.writes.clone(),
        status: status_tx,
        counter,
        sent: [None; SENT_RING],
    };
    tokio::spawn(task.run());
    LinkHandle { shared, status }
}

/// Frames remembered for round-trip measurement.
const SENT_RING: usize = 64;

/// How a session on an open port ended.
enum SessionEnd {
    /// Cancelled or every handle dropped: stop for good.
    Stop,
    /// The port hung up or failed: go offline and reconnect.
    HungUp(String),
}

/// The state owned by one link task.
struct LinkTask {
    /// Configuration.
    cfg: LinkConfig,
    /// Stops the task.
    cancel: CancellationToken,
    /// Latest command from the control loop.
    commands: watch::Receiver<Option<PendingCommand>>,
    /// Write records.
    writes: broadcast::Sender<WriteRecord>,
    /// Status snapshots.
    status: watch::Sender<LinkStatus>,
    /// Next frame counter: its low half is the frame's sequence number; authenticated frames
    /// carry all 32 bits, and it never goes back (a robot refuses counters it has seen).
    counter: u32,
    /// Recently written frames `(seq, written)` indexed by `seq % SENT_RING`.
    sent: [Option<(u16, Instant)>; SENT_RING],
}

/// Why a frame write did not complete.
enum WriteFailure {
    /// The write did not finish within the timeout.
    Timeout,
    /// The port reported an error (EIO after hang-up, ENXIO...).
    Io(std::io::Error),
}

impl LinkTask {
    /// Opens, serves, and reopens the port until cancelled.
    async fn run(mut self) {
        let mut was_online = false;
        loop {
            if self.cancel.is_cancelled() || self.commands.has_changed().is_err() {
                break;
            }
            match self.open() {
                Ok(mut port) => {
                    self.status.send_modify(|s| {
                        s.state = LinkState::Online;
                        if was_online {
                            s.reconnects += 1;
                        }
                    });
                    was_online = true;
                    tracing::info!(robot = self.cfg.robot_id, path = %self.cfg.path.display(), "link online");
                    match self.session(&mut port).await {
                        SessionEnd::Stop => break,
                        SessionEnd::HungUp(reason) => {
                            tracing::warn!(robot = self.cfg.robot_id, %reason, "link offline");
                            self.status.send_modify(|s| {
                                s.state = LinkState::Offline;
                                s.last_error = Some(reason);
                            });
                        }
                    }
                }
                Err(error) => {
                    let reason = format!("open {}: {error}", self.cfg.path.display());
                    self.status.send_if_modified(|s| {
                        let changed = s.last_error.as_deref() != Some(reason.as_str());
                        s.last_error = Some(reason);
                        changed
                    });
                }
            }
            tokio::select! {
                () = self.cancel.cancelled() => break,
                () = tokio::time::sleep(self.cfg.retry_period) => {}
            }
        }
        self.status.send_if_modified(|s| {
            let changed = s.state != LinkState::Offline;
            s.state = LinkState::Offline;
            changed
        });
    }

    /// Opens the port in shared mode (shared `flock`, no `TIOCEXCL`): an exclusive open would be
    /// refused while another descriptor of the same tty is open (the simulated robot keeps its
    /// slave descriptor open), and a stale exclusive lock must never block a reconnect.
    fn open(&self) -> Result<SerialStream, tokio_serial::Error> {
        tokio_serial::new(self.cfg.path.to_string_lossy(), self.cfg.baud)
            .exclusive(false)
            .open_native_async()
    }

    /// Serves an open port until it hangs up or the task is stopped.
    async fn session(&mut self, port: &mut SerialStream) -> SessionEnd {
        let mut decoder = Decoder::with_key(self.cfg.key.clone());
        let mut read_buf = [0u8; 256];
        let mut frame_buf = Vec::with_capacity(MAX_AUTH_FRAME_LEN);
        let mut timeouts_in_a_row = 0u32;
        // A command issued while offline is stale: the first command written is a new one.
        self.commands.borrow_and_update();
        // Announce ourselves right away so the robot's status tells us the link is alive.
        let heartbeat = tokio::time::sleep(Duration::ZERO);
        tokio::pin!(heartbeat);
        loop {
            let (message, tick) = tokio::select! {
                biased;
                () = self.cancel.cancelled() => {
                    self.stop_robot(port, &mut frame_buf).await;
                    return SessionEnd::Stop;
                }
                changed = self.commands.changed() => {
                    if changed.is_err() {
                        self.stop_robot(port, &mut frame_buf).await;
                        return SessionEnd::Stop;
                    }
                    let Some(command) = *self.commands.borrow_and_update() else { continue };
                    (Message::Command(command.speeds), Some(command.tick))
                }
                read = port.read(&mut read_buf) => {
                    match read {
                        Ok(0) => return SessionEnd::HungUp("port closed (EOF)".into()),
                        Ok(n) => self.on_bytes(&mut decoder, &read_buf[..n]),
                        Err(error) => return SessionEnd::HungUp(format!("read: {error}")),
                    }
                    continue;
                }
                () = &mut heartbeat => (Message::Heartbeat, None),
            };
            let seq = self.encode(message, &mut frame_buf);
            match write_frame(port, &frame_buf, self.cfg.write_timeout).await {
                Ok(written) => {
                    timeouts_in_a_row = 0;
                    self.sent[usize::from(seq) % SENT_RING] = Some((seq, written));
                    heartbeat
                        .as_mut()
                        .reset((written + self.cfg.heartbeat_period).into());
                    match tick {
                        Some(tick) => {
                            self.status.send_modify(|s| s.commands_sent += 1);
                            // No subscriber is fine: the record is simply not kept.
                            let _ = self.writes.send(WriteRecord {
                                robot_id: self.cfg.robot_id,
                                seq,
                                tick,
                                written,
                            });
                        }
                        None => self.status.send_modify(|s| s.heartbeats_sent += 1),
                    }
                }
                Err(WriteFailure::Timeout) => {
                    timeouts_in_a_row += 1;
                    self.status.send_modify(|s| s.write_timeouts += 1);
                    heartbeat
                        .as_mut()
                        .reset((Instant::now() + self.cfg.heartbeat_period).into());
                    if timeouts_in_a_row >= MAX_CONSECUTIVE_WRITE_TIMEOUTS {
                        return SessionEnd::HungUp(format!(
                            "{timeouts_in_a_row} consecutive write timeouts"
                        ));
                    }
                }
                Err(WriteFailure::Io(error)) => {
                    self.status.send_modify(|s| s.write_errors += 1);
                    return SessionEnd::HungUp(format!("write: {error}"));
                }
            }
        }
    }

    /// Best effort on shutdown: command zero wheel speeds so the robot stops now rather than
    /// after its watchdog timeout.
    async fn stop_robot(&mut self, port: &mut SerialStream, frame_buf: &mut Vec<u8>) {
        self.encode(Message::Command(WireWheelSpeeds::default()), frame_buf);
        if write_frame(port, frame_buf, self.cfg.write_timeout)
            .await
            .is_ok()
        {
            self.status.send_modify(|s| s.commands_sent += 1);
        }
    }

    /// Decodes received bytes and folds status frames and errors into the snapshot.
    fn on_bytes(&mut self, decoder: &mut Decoder, bytes: &[u8]) {
        let now = Instant::now();
        let mut acks = Vec::new();
        let mut acked_counter = 0u32;
        let before = decoder.counters();
        decoder.push_sealed(bytes, |result| {
            if let Ok((
                Frame {
                    message: Message::Status(status),
                    ..
                },
                seal,
            )) = result
            {
                acks.push(status);
                acked_counter = acked_counter.max(seal.ack_counter);
            }
        });
        if self.cfg.key.is_some() {
            // A robot refuses counters it has already accepted (and says which was the last):
            // after a restart of the host, continue above it.
            self.counter = self.counter.max(acked_counter.saturating_add(1));
        }
        let after = decoder.counters();
        let malformed = after.malformed - before.malformed;
        let discarded = after.discarded_bytes - before.discarded_bytes;
        let round_trip = acks.last().and_then(|status| {
            self.sent[usize::from(status.ack_seq) % SENT_RING]
                .filter(|(seq, _)| *seq == status.ack_seq)
                .map(|(_, written)| now.saturating_duration_since(written))
        });
        if malformed > 0 {
            tracing::debug!(
                robot = self.cfg.robot_id,
                malformed,
                "dropped malformed frames"
            );
        }
        self.status.send_if_modified(|s| {
            s.malformed += malformed;
            s.discarded_bytes += discarded;
            if let Some(last) = acks.last() {
                s.acks_received += acks.len() as u64;
                s.last_ack_at = Some(now);
                s.last_robot_status = Some(*last);
                if round_trip.is_some() {
                    s.last_round_trip = round_trip;
                }
            }
            malformed > 0 || !acks.is_empty()
        });
    }

    /// Encodes `message` as the next frame into `frame_buf` (authenticated with the link's
    /// key, if any) and returns its sequence number.
    fn encode(&mut self, message: Message, frame_buf: &mut Vec<u8>) -> u16 {
        let counter = self.counter;
        self.counter = self.counter.wrapping_add(1);
        let seq = counter as u16;
        frame_buf.clear();
        match &self.cfg.key {
            Some(key) => {
                let seal = Seal {
                    counter,
                    ack_counter: 0,
                };
                protocol::encode_authenticated_into(&message, seal, key, frame_buf);
            }
            None => protocol::encode_into(&Frame { seq, message }, frame_buf),
        }
        seq
    }
}

/// Writes one whole frame and flushes it; returns the instant the last byte was written.
async fn write_frame(
    port: &mut SerialStream,
    bytes: &[u8],
    timeout: Duration,
) -> Result<Instant, WriteFailure> {
    let write = async {
        port.write_all(bytes).await?;
        port.flush().await
    };
    match tokio::time::timeout(timeout, write).await {
        Ok(Ok(())) => Ok(Instant::now()),
        Ok(Err(error)) => Err(WriteFailure::Io(error)),
        Err(_) => Err(WriteFailure::Timeout),
    }
}

#[cfg(test)]
mod tests {
    //! Host link ↔ simulated robot over real pseudo-terminals.

    use super::*;
    use crate::link::protocol::WatchdogState;
    use crate::sim::robot::SimRobot;

    /// Polls `condition` every 5 ms until it holds or `timeout` passes; returns whether it held.
    async fn eventually(timeout: Duration, mut condition: impl FnMut() -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if condition() {
                return true;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        condition()
    }

    fn connect(robot: &SimRobot) -> (LinkHandle, CancellationToken) {
        let cancel = CancellationToken::new();
        let link = spawn_link(
            LinkConfig::with_default_baud(robot.id(), robot.port_path()),
            cancel.clone(),
        );
        (link, cancel)
    }

    #[tokio::test]
    async fn commands_flow_host_to_sim_robot_and_are_acknowledged() {
        let robot = SimRobot::spawn(1).unwrap();
        let (link, cancel) = connect(&robot);
        let mut writes = link.subscribe_writes();
        assert!(
            eventually(Duration::from_secs(2), || link.state().state
                == LinkState::Online)
            .await
        );
        let tick = Instant::now();
        link.send(1.5, -0.25, tick);
        assert!(
            eventually(Duration::from_secs(1), || {
                let wheels = robot.wheel_command();
                wheels.left == 1.5 && wheels.right == -0.25
            })
            .await,
            "robot applies {:?}",
            robot.wheel_command()
        );
        assert_eq!(robot.wheel_command().watchdog, WatchdogState::Running);
        let record = writes.recv().await.unwrap();
        assert_eq!(record.robot_id, 1);
        assert_eq!(record.tick, tick);
        assert!(record.written >= tick);
        // The robot's status acknowledges the command's sequence number and echoes the speeds.
        assert!(
            eventually(Duration::from_secs(1), || {
                link.state().last_robot_status.is_some_and(|s| {
                    s.ack_seq == record.seq && s.applied == WireWheelSpeeds::from_rad_s(1.5, -0.25)
                })
            })
            .await,
            "status {:?}",
            link.state()
        );
        let status = link.state();
        assert!(status.commands_sent >= 1);
        assert!(status.acks_received >= 1);
        assert_eq!(status.malformed, 0);
        assert!(status.last_round_trip.is_some());
        assert!(status.is_alive(Instant::now(), Duration::from_millis(500)));
        cancel.cancel();
        link.stopped().await;
    }

    #[tokio::test]
    async fn idle_link_sends_heartbeats_at_5_hz_or_more() {
        let robot = SimRobot::spawn(2).unwrap();
        let (link, cancel) = connect(&robot);
        assert!(
            eventually(Duration::from_secs(2), || link.state().state
                == LinkState::Online)
            .await
        );
        let before = link.state().heartbeats_sent;
        tokio::time::sleep(Duration::from_millis(1100)).await;
        let after = link.state().heartbeats_sent;
        assert!(
            after - before >= 5,
            "{} heartbeats in 1.1 s",
            after - before
        );
        assert!(
            after - before <= 6,
            "{} heartbeats in 1.1 s",
            after - before
        );
        assert!(robot.counters().heartbeats >= after - 1);
        // Never commanded: the robot reports its watchdog tripped, which the host can see.
        let reported = link.state().last_robot_status.unwrap();
        assert_eq!(reported.watchdog, WatchdogState::Tripped);
        assert_eq!(reported.applied, WireWheelSpeeds::default());
        assert!(
            link.state()
                .is_alive(Instant::now(), Duration::from_millis(300))
        );
        cancel.cancel();
        link.stopped().await;
    }

    #[tokio::test]
    async fn garbage_on_the_port_is_counted_and_dropped() {
        let robot = SimRobot::spawn(3).unwrap();
        let (link, cancel) = connect(&robot);
        assert!(eventually(Duration::from_secs(2), || link.state().acks_received > 0).await);
        // Three runs of noise: one without delimiters, one overlong, one that merely looks framed.
        let mut garbage = vec![0x13, 0x37, 0xFF, 0x42];
        garbage.push(0);
        garbage.extend(std::iter::repeat_n(0xAA, 300));
        garbage.push(0);
        garbage.extend([0x05, 0x01, 0x81, 0x00, 0x00, 0x00]);
        robot.inject_garbage(garbage).await.unwrap();
        assert!(
            eventually(Duration::from_secs(1), || link.state().malformed == 3).await,
            "malformed = {}",
            link.state().malformed
        );
        // The link stays up and commands still flow afterwards.
        let acks = link.state().acks_received;
        link.send(-2.0, 2.0, Instant::now());
        assert!(
            eventually(Duration::from_secs(1), || robot.wheel_command().left
                == -2.0)
            .await
        );
        assert!(eventually(Duration::from_secs(1), || link.state().acks_received > acks).await);
        let status = link.state();
        assert_eq!(status.state, LinkState::Online);
        assert_eq!(status.reconnects, 0);
        assert_eq!(status.malformed, 3);
        assert!(status.discarded_bytes >= 300);
        cancel.cancel();
        link.stopped().await;
    }

    #[tokio::test]
    async fn unplug_goes_offline_and_replug_comes_back_online() {
        let robot = SimRobot::spawn(4).unwrap();
        let (link, cancel) = connect(&robot);
        assert!(
            eventually(Duration::from_secs(2), || link.state().state
                == LinkState::Online)
            .await
        );
        // A control loop at 50 Hz keeps commanding throughout, so the port vanishes mid-stream.
        let sender = {
            let link = link.clone();
            tokio::spawn(async move {
                let mut interval = tokio::time::interval(Duration::from_millis(20));
                let mut i = 0u32;
                loop {
                    interval.tick().await;
                    i += 1;
                    link.send(1.0, f64::from(i % 100) / 100.0, Instant::now());
                }
            })
        };
        assert!(eventually(Duration::from_secs(1), || robot.wheel_command().left == 1.0).await);

        robot.cut().await.unwrap();
        assert!(
            eventually(Duration::from_millis(500), || link.state().state
                == LinkState::Offline)
            .await
        );
        // While the path is missing, retries keep failing and the link stays offline.
        tokio::time::sleep(Duration::from_millis(600)).await;
        let offline = link.state();
        assert_eq!(offline.state, LinkState::Offline);
        assert!(offline.last_error.is_some());
        // The robot lost its radio: its watchdog stopped the wheels.
        assert_eq!(robot.wheel_command().watchdog, WatchdogState::Tripped);
        assert_eq!(robot.wheel_command().left, 0.0);

        robot.restore().await.unwrap();
        assert!(
            eventually(Duration::from_secs(1), || link.state().state
                == LinkState::Online)
            .await,
            "{:?}",
            link.state()
        );
        assert_eq!(link.state().reconnects, 1);
        assert!(
            eventually(Duration::from_secs(1), || {
                robot.wheel_command().watchdog == WatchdogState::Running
                    && robot.wheel_command().left == 1.0
            })
            .await
        );
        let acks = link.state().acks_received;
        assert!(
            eventually(Duration::from_secs(1), || link.state().acks_received
                > acks + 5)
            .await
        );
        sender.abort();
        cancel.cancel();
        link.stopped().await;
    }

    #[tokio::test]
    async fn cancelling_the_link_stops_the_robot_at_once() {
        let robot = SimRobot::spawn(5).unwrap();
        let (link, cancel) = connect(&robot);
        assert!(
            eventually(Duration::from_secs(2), || link.state().state
                == LinkState::Online)
            .await
        );
        link.send(3.0, 3.0, Instant::now());
        assert!(eventually(Duration::from_secs(1), || robot.wheel_command().left == 3.0).await);
        let cancelled_at = Instant::now();
        cancel.cancel();
        link.stopped().await;
        assert_eq!(link.state().state, LinkState::Offline);
        // Well before the 500 ms watchdog, the robot received an explicit zero command.
        assert!(
            eventually(Duration::from_millis(100), || {
                let wheels = robot.wheel_command();
                wheels.left == 0.0 && wheels.watchdog == WatchdogState::Running
            })
            .await
        );
        assert!(cancelled_at.elapsed() < Duration::from_millis(400));
    }

    #[tokio::test]
    async fn dropping_every_handle_stops_the_task_and_the_robot() {
        let robot = SimRobot::spawn(6).unwrap();
        let (link, _cancel) = connect(&robot);
        assert!(
            eventually(Duration::from_secs(2), || link.state().state
                == LinkState::Online)
            .await
        );
        link.send(2.0, 2.0, Instant::now());
        assert!(eventually(Duration::from_secs(1), || robot.wheel_command().left == 2.0).await);
        let mut status = link.subscribe_status();
        drop(link);
        tokio::time::timeout(Duration::from_secs(1), async {
            while status.changed().await.is_ok() {}
        })
        .await
        .expect("the link task ends when its handles are gone");
        assert_eq!(status.borrow().state, LinkState::Offline);
        assert!(
            eventually(Duration::from_millis(100), || robot.wheel_command().left
                == 0.0)
            .await
        );
    }

    fn test_key() -> LinkKey {
        "8f1e2d3c4b5a69788796a5b4c3d2e1f0".parse().unwrap()
    }

    /// Writes `bytes` to the robot's port through a second descriptor (anyone with access to
    /// the port can).
    fn inject(robot: &SimRobot, bytes: &[u8]) {
        use std::io::Write;
        let mut port = std::fs::OpenOptions::new()
            .write(true)
            .open(robot.port_path())
            .unwrap();
        port.write_all(bytes).unwrap();
    }

    #[tokio::test]
    async fn forged_and_replayed_frames_do_not_move_a_keyed_robot() {
        let robot = SimRobot::spawn_with_key(11, Some(test_key())).unwrap();
        let cancel = CancellationToken::new();
        let link = spawn_link(
            LinkConfig::with_default_baud(11, robot.port_path()).with_key(Some(test_key())),
            cancel.clone(),
        );
        assert!(eventually(Duration::from_secs(2), || link.state().acks_received > 0).await);
        link.send(1.0, 1.0, Instant::now());
        assert!(eventually(Duration::from_secs(1), || robot.wheel_command().left == 1.0).await);
        let mut wheels = robot.subscribe();
        wheels.borrow_and_update();
        let before = robot.counters();

        let forged = Message::Command(WireWheelSpeeds::from_rad_s(5.0, -5.0));
        let mut attack = Vec::new();
        // Without the key: a well-formed unauthenticated frame with a valid CRC...
        protocol::encode_into(
            &Frame {
                seq: 0xFFFF,
                message: forged,
            },
            &mut attack,
        );
        // ...an authenticated frame under a guessed key...
        let guessed: LinkKey = "00000000000000000000000000000000".parse().unwrap();
        let fresh = Seal {
            counter: 0x7FFF_FFFF,
            ack_counter: 0,
        };
        protocol::encode_authenticated_into(&forged, fresh, &guessed, &mut attack);
        // ...and a genuine frame replayed (an old counter recorded from the wire).
        let old = Seal {
            counter: 1,
            ack_counter: 0,
        };
        protocol::encode_authenticated_into(&forged, old, &test_key(), &mut attack);
        inject(&robot, &attack);

        assert!(
            eventually(Duration::from_secs(1), || robot.counters().malformed
                >= before.malformed + 3)
            .await,
            "{:?}",
            robot.counters()
        );
        let after = robot.counters();
        assert_eq!(after.malformed, before.malformed + 3);
        assert_eq!(after.replays_refused, before.replays_refused + 1);
        assert_eq!(after.commands, before.commands);
        // The wheels never took the forged speeds: they kept 1.0 until the watchdog.
        while wheels.has_changed().unwrap_or(false) {
            let seen = *wheels.borrow_and_update();
            assert_ne!(seen.left, 5.0, "a forged frame moved the robot");
        }
        assert_eq!(robot.wheel_command().left, 1.0);
        // The genuine host still drives it, and the robot's statuses verify on the host.
        link.send(-1.5, 1.5, Instant::now());
        assert!(
            eventually(Duration::from_secs(1), || robot.wheel_command().left
                == -1.5)
            .await
        );
        assert!(
            eventually(Duration::from_secs(1), || link
                .state()
                .last_robot_status
                .is_some_and(
                    |s| s.applied == WireWheelSpeeds::from_rad_s(-1.5, 1.5)
                ))
            .await
        );
        assert_eq!(link.state().malformed, 0);
        cancel.cancel();
        link.stopped().await;
    }

    #[tokio::test]
    async fn a_restarted_host_continues_above_the_robots_last_counter() {
        let robot = SimRobot::spawn_with_key(12, Some(test_key())).unwrap();
        let keyed =
            || LinkConfig::with_default_baud(12, robot.port_path()).with_key(Some(test_key()));
        let cancel = CancellationToken::new();
        let first = spawn_link(keyed(), cancel.clone());
        assert!(eventually(Duration::from_secs(2), || first.state().acks_received > 0).await);
        for i in 0..20 {
            first.send(f64::from(i) / 10.0, 0.5, Instant::now());
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        assert!(eventually(Duration::from_secs(1), || robot.wheel_command().left == 1.9).await);
        cancel.cancel();
        first.stopped().await;
        assert_eq!(robot.counters().replays_refused, 0);
        // Drain the status that answered the first host's last frame, so that the second host
        // learns the robot's counter from a refusal rather than from that leftover.
        {
            let mut port = tokio_serial::new(robot.port_path().to_string_lossy(), 115_200)
                .exclusive(false)
                .open_native_async()
                .unwrap();
            let mut buf = [0u8; 256];
            while let Ok(Ok(n)) =
                tokio::time::timeout(Duration::from_millis(100), port.read(&mut buf)).await
            {
                if n == 0 {
                    break;
                }
            }
        }

        // A new host process starts counting at 1 again: its first frame is refused as a replay
        // but answered, and the host continues above the robot's last counter.
        let cancel = CancellationToken::new();
        let second = spawn_link(keyed(), cancel.clone());
        assert!(eventually(Duration::from_secs(2), || second.state().acks_received > 0).await);
        assert!(
            eventually(Duration::from_secs(1), || robot.counters().replays_refused
                == 1)
            .await
        );
        second.send(0.25, 0.75, Instant::now());
        assert!(
            eventually(Duration::from_secs(1), || robot.wheel_command().left
                == 0.25)
            .await,
            "{:?} {:?}",
            robot.wheel_command(),
            robot.counters()
        );
        assert_eq!(robot.wheel_command().watchdog, WatchdogState::Running);
        cancel.cancel();
        second.stopped().await;
    }

    #[tokio::test]
    async fn an_open_host_cannot_drive_a_keyed_robot() {
        let robot = SimRobot::spawn_with_key(13, Some(test_key())).unwrap();
        let (link, cancel) = connect(&robot);
        link.send(2.0, 2.0, Instant::now());
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert_eq!(link.state().acks_received, 0);
        let wheels = robot.wheel_command();
        assert_eq!((wheels.left, wheels.right), (0.0, 0.0));
        assert_eq!(wheels.watchdog, WatchdogState::Tripped);
        assert!(robot.counters().malformed >= 2);
        cancel.cancel();
        link.stopped().await;
    }

    #[test]
    fn handles_are_shareable_across_tasks() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<LinkHandle>();
        assert_send_sync::<SimRobot>();
    }

    #[tokio::test]
    async fn a_path_that_is_not_a_tty_is_offline_with_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("not-a-tty");
        std::fs::write(&path, b"hello").unwrap();
        let cancel = CancellationToken::new();
        let link = spawn_link(LinkConfig::with_default_baud(8, &path), cancel.clone());
        assert!(eventually(Duration::from_secs(1), || link.state().last_error.is_some()).await);
        let status = link.state();
        assert_eq!(status.state, LinkState::Offline);
        assert!(status.last_error.unwrap().contains("not-a-tty"));
        cancel.cancel();
        link.stopped().await;
    }

    #[tokio::test]
    async fn missing_port_stays_offline_and_send_never_blocks() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no-such-port");
        let cancel = CancellationToken::new();
        let link = spawn_link(LinkConfig::with_default_baud(9, &path), cancel.clone());
        tokio::time::sleep(Duration::from_millis(450)).await;
        let status = link.state();
        assert_eq!(status.state, LinkState::Offline);
        assert!(
            status
                .last_error
                .as_deref()
                .unwrap_or("")
                .contains("no-such-port")
        );
        // Sending while offline never blocks or fails.
        for _ in 0..1000 {
            link.send(1.0, 1.0, Instant::now());
        }
        assert_eq!(link.state().commands_sent, 0);
        cancel.cancel();
        link.stopped().await;
    }
}
