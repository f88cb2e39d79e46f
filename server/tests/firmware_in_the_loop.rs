//! Firmware in the loop: the robot firmware (`firmware/convoy_robot`, built with Debian's AVR
//! toolchain) runs on simavr's ATmega328P with its UART on a pseudo-terminal, and Convoy's own
//! serial link ([`convoy::link::spawn_link`]) drives it exactly as it drives a robot.
//!
//! The harness (`firmware/sim/convoy_simavr.c`) simulates the two motors and encoders on the
//! firmware's pins and reports, in simulated time, the bytes the host wrote and each change
//! of the signed PWM duty per wheel. Timings are asserted in simulated time; wall-clock waits
//! are generous because a loaded machine slows the simulation below real time. A missing
//! toolchain fails these tests (it never skips them): `make deps` installs it.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use convoy::link::protocol::{self, Decoder, Frame, LinkKey, Message, Seal, WireWheelSpeeds};
use convoy::link::{LinkConfig, LinkHandle, LinkState, WatchdogState, spawn_link};
use tokio_util::sync::CancellationToken;

/// Wheel speed at full duty of the harness's motors (`MOTOR_SPEED_AT_FULL_DUTY`), rad/s.
const MOTOR_SPEED_AT_FULL_DUTY: f64 = 11.0;

/// The link key of the authenticated firmware build these tests use.
const TEST_KEY: &str = "8f1e2d3c4b5a69788796a5b4c3d2e1f0";

/// The built firmware (open and authenticated) and harness.
struct Build {
    elf: PathBuf,
    keyed_elf: PathBuf,
    harness: PathBuf,
}

/// Runs `make -C firmware` with `args`; the error says what to install.
fn make(dir: &Path, args: &[&str]) -> Result<(), String> {
    let output = Command::new("make")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .map_err(|e| format!("cannot run make: {e}"))?;
    if output.status.success() {
        return Ok(());
    }
    Err(format!(
        "building the firmware failed (the AVR toolchain and simavr are required: \
         `make deps` installs gcc-avr avr-libc arduino-core-avr arduino-mk simavr \
         libsimavr-dev):\n{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    ))
}

/// Builds the firmware (open and with [`TEST_KEY`]) and the harness once per test binary.
fn build() -> &'static Build {
    static BUILD: OnceLock<Result<Build, String>> = OnceLock::new();
    let result = BUILD.get_or_init(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../firmware");
        make(&dir, &[])?;
        make(&dir, &["firmware", &format!("LINK_KEY={TEST_KEY}")])?;
        Ok(Build {
            elf: dir.join("convoy_robot/build-uno/convoy_robot.elf"),
            keyed_elf: dir.join("convoy_robot/build-uno-keyed/convoy_robot.elf"),
            harness: dir.join("build/convoy-simavr"),
        })
    });
    match result {
        Ok(build) => build,
        Err(message) => panic!("{message}"),
    }
}

/// One harness event, at simulated time `t_us`.
#[derive(Debug, Clone, PartialEq)]
enum Event {
    /// Bytes the host wrote, as they entered the UART.
    Rx { t_us: u64, bytes: Vec<u8> },
    /// The signed PWM duty per wheel changed.
    Pwm { t_us: u64, left: i32, right: i32 },
}

/// A running firmware simulation.
struct Robot {
    child: Child,
    events: Arc<Mutex<Vec<Event>>>,
    port: PathBuf,
    _dir: tempfile::TempDir,
}

impl Robot {
    /// Starts the harness on the open firmware and waits for its pty.
    fn start() -> Robot {
        Self::start_elf(&build().elf)
    }

    /// Starts the harness on `elf` and waits for its pty.
    fn start_elf(elf: &Path) -> Robot {
        let build = build();
        let dir = tempfile::tempdir().unwrap();
        let port = dir.path().join("robot");
        let mut child = Command::new(&build.harness)
            .arg(elf)
            .arg(&port)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start the simavr harness");
        let stdout = child.stdout.take().unwrap();
        let events = Arc::new(Mutex::new(Vec::new()));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        {
            let events = events.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines() {
                    let Ok(line) = line else { break };
                    let fields: Vec<&str> = line.split_whitespace().collect();
                    match fields.as_slice() {
                        ["ready", _] => {
                            let _ = ready_tx.send(());
                        }
                        ["rx", t, hex] => events.lock().unwrap().push(Event::Rx {
                            t_us: t.parse().unwrap(),
                            bytes: (0..hex.len())
                                .step_by(2)
                                .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
                                .collect(),
                        }),
                        ["pwm", t, l, r] => events.lock().unwrap().push(Event::Pwm {
                            t_us: t.parse().unwrap(),
                            left: l.parse().unwrap(),
                            right: r.parse().unwrap(),
                        }),
                        _ => {}
                    }
                }
            });
        }
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("the harness reports its pty");
        Robot {
            child,
            events,
            port,
            _dir: dir,
        }
    }

    fn events(&self) -> Vec<Event> {
        self.events.lock().unwrap().clone()
    }

    /// The latest PWM duty per wheel (zero before the first change).
    fn duty(&self) -> (i32, i32) {
        self.events()
            .iter()
            .rev()
            .find_map(|e| match e {
                Event::Pwm { left, right, .. } => Some((*left, *right)),
                Event::Rx { .. } => None,
            })
            .unwrap_or((0, 0))
    }

    /// The latest simulated time the harness reported.
    fn now_us(&self) -> u64 {
        self.events()
            .iter()
            .map(|e| match e {
                Event::Rx { t_us, .. } | Event::Pwm { t_us, .. } => *t_us,
            })
            .max()
            .unwrap_or(0)
    }

    /// Simulated times at which host Command frames were completed, with their speeds.
    fn commands(&self) -> Vec<(u64, WireWheelSpeeds)> {
        let mut decoder = Decoder::new();
        let mut commands = Vec::new();
        for event in self.events() {
            if let Event::Rx { t_us, bytes } = event {
                for frame in decoder.push_frames(&bytes) {
                    if let Message::Command(speeds) = frame.message {
                        commands.push((t_us, speeds));
                    }
                }
            }
        }
        commands
    }

    /// Writes raw bytes to the robot's port through a second descriptor, as anyone with
    /// access to the port could.
    fn inject(&self, bytes: &[u8]) {
        let mut port = std::fs::OpenOptions::new()
            .write(true)
            .open(&self.port)
            .unwrap();
        port.write_all(bytes).unwrap();
    }
}

impl Drop for Robot {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The harness paces simulated time to the wall clock; tests run one at a time so that two
/// simulations do not compete for the CPU.
async fn serial() -> tokio::sync::MutexGuard<'static, ()> {
    static LOCK: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    LOCK.lock().await
}

/// Frames `body` as on the wire (delimiters and COBS; the body holds no zero byte).
fn cobs_frame(body: &[u8]) -> Vec<u8> {
    assert!(!body.contains(&0) && body.len() < 254);
    let mut wire = vec![0, u8::try_from(body.len() + 1).unwrap()];
    wire.extend_from_slice(body);
    wire.push(0);
    wire
}

/// Polls `condition` every 10 ms until it holds or `timeout` passes.
async fn eventually(timeout: Duration, mut condition: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if condition() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    condition()
}

/// Connects Convoy's serial link to the simulated robot and waits for its first status.
async fn connect(robot: &Robot) -> (LinkHandle, CancellationToken) {
    connect_with(robot, None).await
}

/// Like [`connect`], authenticated with `key`.
async fn connect_with(robot: &Robot, key: Option<LinkKey>) -> (LinkHandle, CancellationToken) {
    let cancel = CancellationToken::new();
    let link = spawn_link(
        LinkConfig::with_default_baud(1, &robot.port).with_key(key),
        cancel.clone(),
    );
    assert!(
        eventually(Duration::from_secs(5), || link.state().acks_received > 0).await,
        "no status from the firmware: {:?}",
        link.state()
    );
    (link, cancel)
}

/// The duty the harness's motor needs to turn at `speed` rad/s.
fn expected_duty(speed: f64) -> f64 {
    speed / MOTOR_SPEED_AT_FULL_DUTY * 255.0
}

/// Sends `speeds` every 20 ms (the control rate) for `duration`.
async fn command_for(link: &LinkHandle, left: f64, right: f64, duration: Duration) {
    let mut interval = tokio::time::interval(protocol::COMMAND_PERIOD);
    let end = Instant::now() + duration;
    while Instant::now() < end {
        interval.tick().await;
        link.send(left, right, Instant::now());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn firmware_answers_heartbeats_and_reports_its_watchdog_tripped_before_any_command() {
    let _serial = serial().await;
    let robot = Robot::start();
    let (link, cancel) = connect(&robot).await;
    // Only heartbeats flow (≥ 5 Hz); each one is answered with a status.
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let state = link.state();
    assert_eq!(state.state, LinkState::Online);
    assert_eq!(state.commands_sent, 0);
    assert!(state.heartbeats_sent >= 5, "{state:?}");
    assert!(
        state.acks_received + 1 >= state.heartbeats_sent,
        "{state:?}"
    );
    assert_eq!(state.malformed, 0);
    let status = state.last_robot_status.unwrap();
    assert_eq!(status.watchdog, WatchdogState::Tripped);
    assert_eq!(status.applied, WireWheelSpeeds::default());
    assert_eq!(status.frames_malformed, 0);
    assert!(u64::from(status.frames_ok) + 1 >= state.heartbeats_sent);
    assert!(state.last_round_trip.unwrap() < Duration::from_millis(50));
    assert_eq!(robot.duty(), (0, 0));
    cancel.cancel();
    link.stopped().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn firmware_regulates_each_wheel_to_the_commanded_speed_and_stops_500_ms_after_the_last_command()
 {
    let _serial = serial().await;
    let robot = Robot::start();
    let (link, cancel) = connect(&robot).await;
    let (left, right) = (3.0, -2.0);
    command_for(&link, left, right, Duration::from_millis(2500)).await;
    // The status echoes the set-points and the watchdog is running.
    let status = link.state().last_robot_status.unwrap();
    assert_eq!(status.applied, WireWheelSpeeds::from_rad_s(left, right));
    assert_eq!(status.watchdog, WatchdogState::Running);

    // The PID settled on the duty the motors need (not the firmware's feed-forward guess):
    // each wheel's duty over the last second of commanding, per PID period.
    let last_command_us = robot.commands().last().unwrap().0;
    let duties: Vec<(i32, i32)> = {
        let events = robot.events();
        let mut duty = (0, 0);
        let mut samples = Vec::new();
        let mut t = last_command_us - 1_000_000;
        let mut i = 0;
        while t <= last_command_us {
            while let Some(event) = events.get(i) {
                match event {
                    Event::Pwm { t_us, .. } if *t_us > t => break,
                    Event::Pwm { left, right, .. } => duty = (*left, *right),
                    Event::Rx { .. } => {}
                }
                i += 1;
            }
            samples.push(duty);
            t += 10_000;
        }
        samples
    };
    let mean = |pick: fn(&(i32, i32)) -> i32| {
        duties.iter().map(|d| f64::from(pick(d))).sum::<f64>() / duties.len() as f64
    };
    let (want_left, want_right) = (expected_duty(left), expected_duty(right));
    let (mean_left, mean_right) = (mean(|d| d.0), mean(|d| d.1));
    assert!(
        (mean_left - want_left).abs() < 2.0 && (mean_right - want_right).abs() < 2.0,
        "mean duty {mean_left:.1} / {mean_right:.1}, want {want_left:.1} / {want_right:.1}"
    );
    for (l, r) in &duties {
        assert!(
            (f64::from(*l) - want_left).abs() <= 6.0 && (f64::from(*r) - want_right).abs() <= 6.0,
            "duty {l} / {r}, want {want_left:.1} / {want_right:.1}"
        );
    }

    // Only heartbeats now: the firmware's watchdog stops both motors 500–550 ms after the
    // last command (simulated time), and reports it.
    assert!(
        eventually(Duration::from_secs(4), || robot.duty() == (0, 0)).await,
        "motors still driven: {:?}",
        robot.duty()
    );
    let last_command_us = robot.commands().last().unwrap().0;
    let stopped_us = robot
        .events()
        .iter()
        .find_map(|e| match e {
            Event::Pwm {
                t_us,
                left: 0,
                right: 0,
            } if *t_us > last_command_us => Some(*t_us),
            _ => None,
        })
        .unwrap();
    let after_ms = (stopped_us - last_command_us) as f64 / 1000.0;
    eprintln!(
        "duty {mean_left:.1} / {mean_right:.1} (want {want_left:.1} / {want_right:.1}); \
         motors stopped {after_ms} ms after the last command"
    );
    assert!(
        (500.0..=551.0).contains(&after_ms),
        "motors stopped {after_ms} ms after the last command"
    );
    assert!(
        eventually(Duration::from_secs(1), || link
            .state()
            .last_robot_status
            .is_some_and(
                |s| s.watchdog == WatchdogState::Tripped && s.applied == WireWheelSpeeds::default()
            ))
        .await
    );
    assert!(link.state().heartbeats_sent > 0);
    assert!(robot.now_us() > stopped_us);
    cancel.cancel();
    link.stopped().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn firmware_rejects_and_counts_corrupted_frames_without_moving() {
    let _serial = serial().await;
    let robot = Robot::start();
    let (link, cancel) = connect(&robot).await;
    // A command whose payload was corrupted in transit (CRC no longer matches).
    let mut bad_crc = protocol::encode(&Frame {
        seq: 0x0101,
        message: Message::Command(WireWheelSpeeds::from_rad_s(5.0, 5.0)),
    });
    bad_crc[6] ^= 0x40;
    // A run longer than any frame; a well-formed body of an unknown protocol version.
    let overlong = [[0u8].as_slice(), &[0x55; 40], &[0]].concat();
    let version_2 = {
        let mut body = vec![2u8, 0x01, 0x02, 0x02, 0x88, 0x13, 0x88, 0x13];
        body.extend(protocol::crc16_ccitt(&body).to_le_bytes());
        cobs_frame(&body)
    };
    for bytes in [&bad_crc[..], &overlong, &version_2] {
        robot.inject(bytes);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(
        eventually(Duration::from_secs(2), || link
            .state()
            .last_robot_status
            .is_some_and(|s| s.frames_malformed == 3))
        .await,
        "{:?}",
        link.state().last_robot_status
    );
    let status = link.state().last_robot_status.unwrap();
    assert_eq!(status.watchdog, WatchdogState::Tripped);
    assert_eq!(status.applied, WireWheelSpeeds::default());
    assert_eq!(robot.duty(), (0, 0));
    assert!(
        robot
            .events()
            .iter()
            .all(|e| !matches!(e, Event::Pwm { left, right, .. } if *left != 0 || *right != 0)),
        "a corrupted frame moved a wheel"
    );
    // The link is unaffected: a valid command right after is applied.
    command_for(&link, 1.0, 1.0, Duration::from_millis(300)).await;
    assert!(
        eventually(Duration::from_secs(1), || robot.duty().0 > 0
            && robot.duty().1 > 0)
        .await
    );
    assert_eq!(link.state().malformed, 0);
    cancel.cancel();
    link.stopped().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn keyed_firmware_obeys_only_authenticated_fresh_frames() {
    let _serial = serial().await;
    let robot = Robot::start_elf(&build().keyed_elf);
    let key: LinkKey = TEST_KEY.parse().unwrap();
    // An open host gets no answer at all: its frames are not authenticated.
    {
        let cancel = CancellationToken::new();
        let open = spawn_link(
            LinkConfig::with_default_baud(1, &robot.port),
            cancel.clone(),
        );
        command_for(&open, 2.0, 2.0, Duration::from_millis(400)).await;
        assert_eq!(open.state().acks_received, 0, "{:?}", open.state());
        assert_eq!(robot.duty(), (0, 0));
        cancel.cancel();
        open.stopped().await;
    }
    // The keyed host: the firmware verifies its tags and signs its statuses.
    let (link, cancel) = connect_with(&robot, Some(key.clone())).await;
    command_for(&link, 2.0, -2.0, Duration::from_millis(600)).await;
    let (left, right) = robot.duty();
    assert!(left > 20 && right < -20, "duty {left} / {right}");
    let status = link.state().last_robot_status.unwrap();
    assert_eq!(status.applied, WireWheelSpeeds::from_rad_s(2.0, -2.0));
    assert!(
        eventually(Duration::from_secs(4), || robot.duty() == (0, 0)).await,
        "the watchdog stops the motors: duty {:?} at {} us, last command at {:?} us, {:?}",
        robot.duty(),
        robot.now_us(),
        robot.commands().last().map(|c| c.0),
        link.state()
    );
    let malformed_before = link.state().last_robot_status.unwrap().frames_malformed;

    // Forgeries from a second writer on the port: an open frame, a frame under a guessed key,
    // and a genuine frame replayed (a counter the robot already accepted).
    let forged = Message::Command(WireWheelSpeeds::from_rad_s(5.0, 5.0));
    let mut attack = protocol::encode(&Frame {
        seq: 0xFFFF,
        message: forged,
    });
    let guessed: LinkKey = "00000000000000000000000000000000".parse().unwrap();
    let fresh = Seal {
        counter: 0x7FFF_FFFF,
        ack_counter: 0,
    };
    protocol::encode_authenticated_into(&forged, fresh, &guessed, &mut attack);
    let replayed = Seal {
        counter: 2,
        ack_counter: 0,
    };
    protocol::encode_authenticated_into(&forged, replayed, &key, &mut attack);
    robot.inject(&attack);
    assert!(
        eventually(Duration::from_secs(2), || link
            .state()
            .last_robot_status
            .is_some_and(|s| s.frames_malformed == malformed_before + 3))
        .await,
        "{:?}",
        link.state().last_robot_status
    );
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(robot.duty(), (0, 0), "a forged frame moved the robot");
    let status = link.state().last_robot_status.unwrap();
    assert_eq!(status.watchdog, WatchdogState::Tripped);
    assert_eq!(status.frames_malformed, malformed_before + 3);
    assert_eq!(link.state().malformed, 0);
    // The genuine host still drives it.
    command_for(&link, 1.0, 1.0, Duration::from_millis(300)).await;
    assert!(
        robot.duty().0 > 0 && robot.duty().1 > 0,
        "{:?}",
        robot.duty()
    );
    cancel.cancel();
    link.stopped().await;
}
