//! The serial wire protocol between the host and a robot's microcontroller (pure: no I/O).
//!
//! The byte-level specification, rates and the watchdog are in `api-spec/serial-protocol.md`;
//! this module is its reference implementation, used by both the host link
//! ([`crate::link::serial`]) and the simulated robot ([`crate::sim::robot`]).
//!
//! A frame on the wire is `0x00 ‖ COBS(body) ‖ 0x00`, where
//! `body = version ‖ kind ‖ seq (u16 LE) ‖ payload ‖ crc16 (u16 LE)` and the CRC is
//! CRC-16/CCITT-FALSE over `version ‖ kind ‖ seq ‖ payload`. COBS removes every zero byte from
//! the body, so `0x00` only ever delimits frames: a receiver resynchronises on the next zero
//! after any garbage, and the leading delimiter guarantees that a valid frame following garbage
//! is recovered.
//!
//! The CRC and the COBS transform come from the `crc` and `cobs` crates; this module adds the
//! frame layout, the message codecs and the bounded incremental receiver.
//!
//! With a per-robot [`LinkKey`], frames are *authenticated* (protocol version 2): the sequence
//! number grows to a 32-bit replay counter and every body carries a 4-byte SipHash-2-4 tag
//! ([`encode_authenticated_into`], [`Decoder::with_key`]); a keyed receiver drops every frame
//! whose tag does not verify, and the robot refuses counters it has already seen.

use std::time::Duration;

/// Protocol version carried in every frame; a receiver drops frames of any other version.
pub const PROTOCOL_VERSION: u8 = 1;

/// The frame delimiter byte (COBS guarantees it never occurs inside a frame).
pub const DELIMITER: u8 = 0x00;

/// Largest body (version, kind, seq, payload, CRC) any frame of this version carries.
pub const MAX_BODY_LEN: usize = 4 + MAX_PAYLOAD_LEN + 2;

/// Largest payload of this version (the status payload).
pub const MAX_PAYLOAD_LEN: usize = 11;

/// Largest COBS-encoded body; a receiver discards longer runs between delimiters.
pub const MAX_ENCODED_LEN: usize = MAX_BODY_LEN + MAX_BODY_LEN / 254 + 1;

/// Largest complete frame on the wire, delimiters included.
pub const MAX_FRAME_LEN: usize = MAX_ENCODED_LEN + 2;

/// Rate at which the host sends wheel-speed commands: the control rate (50 Hz).
pub const COMMAND_PERIOD: Duration = Duration::from_millis(20);

/// Longest silence the host allows itself: when no command was sent for this long it sends a
/// heartbeat, so an idle link still carries ≥ 5 frames per second.
pub const HEARTBEAT_PERIOD: Duration = Duration::from_millis(200);

/// A robot sets both wheel speeds to zero when no valid [`Message::Command`] arrived for this
/// long (heartbeats keep the link alive but do not feed this watchdog).
pub const WATCHDOG_TIMEOUT: Duration = Duration::from_millis(500);

/// Protocol version of authenticated frames (a link with a [`LinkKey`]).
pub const AUTH_PROTOCOL_VERSION: u8 = 2;

/// Length of the truncated SipHash-2-4 tag of an authenticated frame.
pub const TAG_LEN: usize = 4;

/// Largest authenticated body: version, kind, 32-bit counter, payload (the status plus the
/// acknowledged counter's high half), tag, CRC.
pub const MAX_AUTH_BODY_LEN: usize = 6 + MAX_PAYLOAD_LEN + 2 + TAG_LEN + 2;

/// Largest COBS-encoded authenticated body; a keyed receiver discards longer runs.
pub const MAX_AUTH_ENCODED_LEN: usize = MAX_AUTH_BODY_LEN + MAX_AUTH_BODY_LEN / 254 + 1;

/// Largest complete authenticated frame on the wire, delimiters included.
pub const MAX_AUTH_FRAME_LEN: usize = MAX_AUTH_ENCODED_LEN + 2;

/// The link speed of the thesis robots (Bluetooth serial on an ATmega328).
pub const DEFAULT_BAUD: u32 = 115_200;

/// Wire code of [`Message::Command`].
const KIND_COMMAND: u8 = 0x01;
/// Wire code of [`Message::Heartbeat`].
const KIND_HEARTBEAT: u8 = 0x02;
/// Wire code of [`Message::Status`].
const KIND_STATUS: u8 = 0x81;

/// Wheel speeds on the wire: signed milli-radians per second (±32.767 rad/s, 0.001 rad/s steps).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WireWheelSpeeds {
    /// Left wheel speed ω_l in mrad/s.
    pub left_mrad_s: i16,
    /// Right wheel speed ω_r in mrad/s.
    pub right_mrad_s: i16,
}

impl WireWheelSpeeds {
    /// Quantises wheel speeds in rad/s to the wire unit, saturating at ±32.767 rad/s.
    /// A non-finite speed becomes 0 (stop) rather than an arbitrary value.
    pub fn from_rad_s(left: f64, right: f64) -> Self {
        Self {
            left_mrad_s: rad_s_to_mrad_s(left),
            right_mrad_s: rad_s_to_mrad_s(right),
        }
    }

    /// The left wheel speed in rad/s.
    pub fn left_rad_s(self) -> f64 {
        f64::from(self.left_mrad_s) / 1000.0
    }

    /// The right wheel speed in rad/s.
    pub fn right_rad_s(self) -> f64 {
        f64::from(self.right_mrad_s) / 1000.0
    }
}

/// Converts rad/s to saturated mrad/s; NaN maps to 0.
fn rad_s_to_mrad_s(speed: f64) -> i16 {
    if !speed.is_finite() {
        return if speed.is_nan() {
            0
        } else if speed > 0.0 {
            i16::MAX
        } else {
            i16::MIN
        };
    }
    // `as` saturates float-to-int conversions, which is the behaviour we want.
    (speed * 1000.0).round() as i16
}

/// Why the robot's wheels are in their current state (reported in [`RobotStatus`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WatchdogState {
    /// Valid commands arrive; the wheels follow the last one.
    #[default]
    Running,
    /// No valid command for [`WATCHDOG_TIMEOUT`]: the wheels are stopped.
    Tripped,
}

/// The robot's report, sent in reply to every valid frame it receives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RobotStatus {
    /// Sequence number of the last valid host frame received (the acknowledgement).
    pub ack_seq: u16,
    /// Watchdog state.
    pub watchdog: WatchdogState,
    /// Wheel speeds the robot is applying now (zero while the watchdog is tripped).
    pub applied: WireWheelSpeeds,
    /// Valid host frames received since power-up (wrapping).
    pub frames_ok: u16,
    /// Malformed host frames dropped since power-up (wrapping).
    pub frames_malformed: u16,
}

/// A protocol message, independent of framing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// Host → robot: set the wheel speeds (feeds the robot's watchdog).
    Command(WireWheelSpeeds),
    /// Host → robot: keep-alive when there is no command to send (does not feed the watchdog).
    Heartbeat,
    /// Robot → host: acknowledgement and state.
    Status(RobotStatus),
}

/// A decoded frame: the sender's sequence number and the message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    /// The sender's frame counter (wrapping, one per frame sent in that direction).
    pub seq: u16,
    /// The message carried.
    pub message: Message,
}

/// Why a received frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// More bytes between delimiters than any valid frame has.
    #[error("frame longer than {MAX_ENCODED_LEN} bytes")]
    TooLong,
    /// The COBS encoding is inconsistent (a code byte points past the end).
    #[error("invalid COBS encoding")]
    BadCobs,
    /// The body is shorter than version, kind, seq and CRC.
    #[error("frame too short ({0} bytes)")]
    TooShort(usize),
    /// The CRC does not match the body.
    #[error("CRC mismatch")]
    BadCrc,
    /// A protocol version this implementation does not speak.
    #[error("unsupported protocol version {0}")]
    BadVersion(u8),
    /// An unknown message kind.
    #[error("unknown message kind 0x{0:02x}")]
    UnknownKind(u8),
    /// An authenticated frame whose tag does not verify under the link's key (forged, or
    /// sent with another key).
    #[error("authentication tag mismatch")]
    BadTag,
    /// The payload length does not fit the message kind.
    #[error("payload of {len} bytes for message kind 0x{kind:02x}")]
    BadLength {
        /// Message kind.
        kind: u8,
        /// Payload length received.
        len: usize,
    },
}

/// The CRC of every frame: CRC-16/CCITT-FALSE, catalogued as CRC-16/IBM-3740 (poly 0x1021,
/// init 0xFFFF, no reflection, no final XOR), table-driven with the table built at compile time.
const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR); the check value
/// of `b"123456789"` is `0x29B1`.
pub fn crc16_ccitt(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

// The longest body must fit the encoded-length bound the decoder enforces.
const _: () = assert!(cobs::max_encoding_length(MAX_BODY_LEN) <= MAX_ENCODED_LEN);

/// Appends the COBS encoding of `data` to `out` (no delimiter). Does not allocate when `out`
/// already has room for the encoding.
fn cobs_encode(data: &[u8], out: &mut Vec<u8>) {
    let start = out.len();
    out.resize(start + cobs::max_encoding_length(data.len()), 0);
    // The slice is sized by `max_encoding_length`, so `encode` cannot run out of room.
    let written = cobs::encode(data, &mut out[start..]);
    out.truncate(start + written);
}

/// Decodes one COBS block (no delimiters) into `out`, returning the decoded length. A block
/// whose code bytes point past its end, or that decodes to more than `out` holds (longer than
/// any body), is [`FrameError::BadCobs`].
fn cobs_decode(data: &[u8], out: &mut [u8]) -> Result<usize, FrameError> {
    cobs::decode(data, out)
        .map(|report| report.frame_size())
        .map_err(|_| FrameError::BadCobs)
}

/// Encodes a frame, delimiters included, appending to `out`.
pub fn encode_into(frame: &Frame, out: &mut Vec<u8>) {
    let mut body = [0u8; MAX_BODY_LEN];
    body[0] = PROTOCOL_VERSION;
    body[2..4].copy_from_slice(&frame.seq.to_le_bytes());
    let (kind, payload_len) = put_payload(&frame.message, &mut body[4..]);
    body[1] = kind;
    let crc_at = 4 + payload_len;
    let crc = crc16_ccitt(&body[..crc_at]);
    body[crc_at..crc_at + 2].copy_from_slice(&crc.to_le_bytes());
    out.push(DELIMITER);
    cobs_encode(&body[..crc_at + 2], out);
    out.push(DELIMITER);
}

/// Encodes a frame into a new buffer, delimiters included.
pub fn encode(frame: &Frame) -> Vec<u8> {
    let mut out = Vec::with_capacity(MAX_FRAME_LEN);
    encode_into(frame, &mut out);
    out
}

/// Reads a little-endian u16 at `at` (the caller has checked the length).
fn u16_at(bytes: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([bytes[at], bytes[at + 1]])
}

/// Reads a little-endian i16 at `at` (the caller has checked the length).
fn i16_at(bytes: &[u8], at: usize) -> i16 {
    i16::from_le_bytes([bytes[at], bytes[at + 1]])
}

/// Parses a decoded body (version, kind, seq, payload, CRC) into a frame.
pub fn parse_body(body: &[u8]) -> Result<Frame, FrameError> {
    if body.len() < 6 {
        return Err(FrameError::TooShort(body.len()));
    }
    let crc_at = body.len() - 2;
    if crc16_ccitt(&body[..crc_at]) != u16_at(body, crc_at) {
        return Err(FrameError::BadCrc);
    }
    if body[0] != PROTOCOL_VERSION {
        return Err(FrameError::BadVersion(body[0]));
    }
    let seq = u16_at(body, 2);
    let message = parse_payload(body[1], &body[4..crc_at])?;
    Ok(Frame { seq, message })
}

/// Decodes the payload of a message `kind` (the version 1 layout).
fn parse_payload(kind: u8, payload: &[u8]) -> Result<Message, FrameError> {
    let expected_len = match kind {
        KIND_COMMAND => 4,
        KIND_HEARTBEAT => 0,
        KIND_STATUS => 11,
        other => return Err(FrameError::UnknownKind(other)),
    };
    if payload.len() != expected_len {
        return Err(FrameError::BadLength {
            kind,
            len: payload.len(),
        });
    }
    Ok(match kind {
        KIND_COMMAND => Message::Command(WireWheelSpeeds {
            left_mrad_s: i16_at(payload, 0),
            right_mrad_s: i16_at(payload, 2),
        }),
        KIND_HEARTBEAT => Message::Heartbeat,
        _ => Message::Status(RobotStatus {
            ack_seq: u16_at(payload, 0),
            watchdog: if payload[2] == 0 {
                WatchdogState::Running
            } else {
                WatchdogState::Tripped
            },
            applied: WireWheelSpeeds {
                left_mrad_s: i16_at(payload, 3),
                right_mrad_s: i16_at(payload, 5),
            },
            frames_ok: u16_at(payload, 7),
            frames_malformed: u16_at(payload, 9),
        }),
    })
}

/// A robot's link key: 128 bits shared by the server's config (`key`, 32 hex digits) and the
/// robot's firmware (`LINK_KEY` in `robot_config.h`). `Debug` never shows it.
#[derive(Clone, PartialEq, Eq)]
pub struct LinkKey([u8; 16]);

impl std::fmt::Debug for LinkKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LinkKey(..)")
    }
}

/// Why a key string was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a link key is 32 hexadecimal digits (128 bits)")]
pub struct BadLinkKey;

impl LinkKey {
    /// A key from its 16 bytes.
    pub fn new(bytes: [u8; 16]) -> Self {
        Self(bytes)
    }

    /// The key as 32 lowercase hexadecimal digits (the config's and firmware's notation).
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

impl std::str::FromStr for LinkKey {
    type Err = BadLinkKey;

    fn from_str(hex: &str) -> Result<Self, BadLinkKey> {
        let hex = hex.as_bytes();
        if hex.len() != 32 {
            return Err(BadLinkKey);
        }
        let mut key = [0u8; 16];
        for (byte, pair) in key.iter_mut().zip(hex.chunks(2)) {
            let digits = std::str::from_utf8(pair).map_err(|_| BadLinkKey)?;
            *byte = u8::from_str_radix(digits, 16).map_err(|_| BadLinkKey)?;
        }
        Ok(Self(key))
    }
}

/// SipHash-2-4 of `data` under `key` (Aumasson and Bernstein, 2012), the MAC of authenticated
/// frames; small enough for the robots' 8-bit microcontroller.
pub fn siphash24(key: &LinkKey, data: &[u8]) -> u64 {
    let k0 = u64::from_le_bytes(key.0[..8].try_into().unwrap_or_default());
    let k1 = u64::from_le_bytes(key.0[8..].try_into().unwrap_or_default());
    let mut v = [
        k0 ^ 0x736f_6d65_7073_6575,
        k1 ^ 0x646f_7261_6e64_6f6d,
        k0 ^ 0x6c79_6765_6e65_7261,
        k1 ^ 0x7465_6462_7974_6573,
    ];
    fn round(v: &mut [u64; 4]) {
        v[0] = v[0].wrapping_add(v[1]);
        v[1] = v[1].rotate_left(13) ^ v[0];
        v[0] = v[0].rotate_left(32);
        v[2] = v[2].wrapping_add(v[3]);
        v[3] = v[3].rotate_left(16) ^ v[2];
        v[0] = v[0].wrapping_add(v[3]);
        v[3] = v[3].rotate_left(21) ^ v[0];
        v[2] = v[2].wrapping_add(v[1]);
        v[1] = v[1].rotate_left(17) ^ v[2];
        v[2] = v[2].rotate_left(32);
    }
    let compress = |m: u64, v: &mut [u64; 4]| {
        v[3] ^= m;
        round(v);
        round(v);
        v[0] ^= m;
    };
    let mut blocks = data.chunks_exact(8);
    for block in &mut blocks {
        compress(
            u64::from_le_bytes(block.try_into().unwrap_or_default()),
            &mut v,
        );
    }
    let mut last = [0u8; 8];
    let rest = blocks.remainder();
    last[..rest.len()].copy_from_slice(rest);
    last[7] = data.len() as u8;
    compress(u64::from_le_bytes(last), &mut v);
    v[2] ^= 0xff;
    for _ in 0..4 {
        round(&mut v);
    }
    v[0] ^ v[1] ^ v[2] ^ v[3]
}

/// The tag of an authenticated body: the low [`TAG_LEN`] bytes (little-endian) of SipHash-2-4
/// over version, kind, counter and payload.
fn tag(key: &LinkKey, covered: &[u8]) -> [u8; TAG_LEN] {
    let mac = siphash24(key, covered).to_le_bytes();
    [mac[0], mac[1], mac[2], mac[3]]
}

/// The replay counter of an authenticated frame, and for a status the full counter it
/// acknowledges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Seal {
    /// The sender's 32-bit frame counter; its low half is the frame's `seq`.
    pub counter: u32,
    /// Status only: the highest host counter the robot accepted (its low half is the
    /// status's `ack_seq`); 0 in host frames.
    pub ack_counter: u32,
}

/// Writes the payload of `message` at `at`, returning its length (the version 1 layout).
fn put_payload(message: &Message, at: &mut [u8]) -> (u8, usize) {
    match *message {
        Message::Command(speeds) => {
            at[0..2].copy_from_slice(&speeds.left_mrad_s.to_le_bytes());
            at[2..4].copy_from_slice(&speeds.right_mrad_s.to_le_bytes());
            (KIND_COMMAND, 4)
        }
        Message::Heartbeat => (KIND_HEARTBEAT, 0),
        Message::Status(status) => {
            at[0..2].copy_from_slice(&status.ack_seq.to_le_bytes());
            at[2] = match status.watchdog {
                WatchdogState::Running => 0,
                WatchdogState::Tripped => 1,
            };
            at[3..5].copy_from_slice(&status.applied.left_mrad_s.to_le_bytes());
            at[5..7].copy_from_slice(&status.applied.right_mrad_s.to_le_bytes());
            at[7..9].copy_from_slice(&status.frames_ok.to_le_bytes());
            at[9..11].copy_from_slice(&status.frames_malformed.to_le_bytes());
            (KIND_STATUS, 11)
        }
    }
}

/// Encodes an authenticated frame (version 2), delimiters included, appending to `out`:
/// `body = 0x02 ‖ kind ‖ counter (u32 LE) ‖ payload ‖ tag (4) ‖ crc16`, where a status's
/// payload ends with the high half of `seal.ack_counter`.
pub fn encode_authenticated_into(message: &Message, seal: Seal, key: &LinkKey, out: &mut Vec<u8>) {
    let mut body = [0u8; MAX_AUTH_BODY_LEN];
    body[0] = AUTH_PROTOCOL_VERSION;
    body[2..6].copy_from_slice(&seal.counter.to_le_bytes());
    let (kind, mut payload_len) = put_payload(message, &mut body[6..]);
    body[1] = kind;
    if kind == KIND_STATUS {
        let ack_hi = (seal.ack_counter >> 16) as u16;
        body[6 + payload_len..8 + payload_len].copy_from_slice(&ack_hi.to_le_bytes());
        payload_len += 2;
    }
    let tag_at = 6 + payload_len;
    let tag = tag(key, &body[..tag_at]);
    body[tag_at..tag_at + TAG_LEN].copy_from_slice(&tag);
    let crc_at = tag_at + TAG_LEN;
    let crc = crc16_ccitt(&body[..crc_at]);
    body[crc_at..crc_at + 2].copy_from_slice(&crc.to_le_bytes());
    out.push(DELIMITER);
    cobs_encode(&body[..crc_at + 2], out);
    out.push(DELIMITER);
}

/// Parses a decoded authenticated body (version 2) under `key`.
pub fn parse_authenticated_body(body: &[u8], key: &LinkKey) -> Result<(Frame, Seal), FrameError> {
    if body.len() < 6 + TAG_LEN + 2 {
        return Err(FrameError::TooShort(body.len()));
    }
    let crc_at = body.len() - 2;
    if crc16_ccitt(&body[..crc_at]) != u16_at(body, crc_at) {
        return Err(FrameError::BadCrc);
    }
    if body[0] != AUTH_PROTOCOL_VERSION {
        return Err(FrameError::BadVersion(body[0]));
    }
    let tag_at = crc_at - TAG_LEN;
    if tag(key, &body[..tag_at]) != body[tag_at..crc_at] {
        return Err(FrameError::BadTag);
    }
    let counter = u32::from_le_bytes([body[2], body[3], body[4], body[5]]);
    let kind = body[1];
    let mut payload = &body[6..tag_at];
    let mut ack_hi = 0u16;
    if kind == KIND_STATUS && payload.len() == 13 {
        ack_hi = u16_at(payload, 11);
        payload = &payload[..11];
    }
    let message = parse_payload(kind, payload)?;
    let ack_counter = match message {
        Message::Status(status) => (u32::from(ack_hi) << 16) | u32::from(status.ack_seq),
        _ => 0,
    };
    Ok((
        Frame {
            seq: counter as u16,
            message,
        },
        Seal {
            counter,
            ack_counter,
        },
    ))
}

/// Counters kept by a [`Decoder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderCounters {
    /// Frames decoded and accepted.
    pub frames: u64,
    /// Non-empty runs between delimiters that were dropped (garbage, corruption, bad CRC...).
    pub malformed: u64,
    /// Bytes discarded as part of malformed runs.
    pub discarded_bytes: u64,
}

/// Incremental frame decoder: feed it bytes as they arrive, in any chunking; it yields every
/// valid frame, drops and counts everything else, and resynchronises on the next delimiter.
/// Memory is bounded by [`MAX_ENCODED_LEN`] ([`MAX_AUTH_ENCODED_LEN`] with a key) whatever
/// the input, and a decoder made by [`Decoder::new`] or [`Decoder::with_key`] never allocates
/// while decoding. A keyed decoder accepts only authenticated frames whose tag verifies.
#[derive(Debug, Default)]
pub struct Decoder {
    /// Bytes of the current run (since the last delimiter).
    pending: Vec<u8>,
    /// The current run already exceeded the longest frame; skip to the next delimiter.
    overflowed: bool,
    /// Length of the overflowed run so far.
    overflow_len: u64,
    /// Scratch buffer for the COBS-decoded body (a run of at most [`MAX_AUTH_ENCODED_LEN`]
    /// bytes decodes to at most [`MAX_AUTH_BODY_LEN`]).
    body: [u8; MAX_AUTH_BODY_LEN],
    /// The link key: `Some` accepts authenticated frames only.
    key: Option<LinkKey>,
    /// Counters.
    counters: DecoderCounters,
}

/// One decoder outcome: a valid frame, or a dropped run and why.
pub type DecodeResult = Result<Frame, FrameError>;

impl Decoder {
    /// A decoder of unauthenticated (version 1) frames with empty state and zero counters.
    pub fn new() -> Self {
        Self {
            pending: Vec::with_capacity(MAX_ENCODED_LEN),
            ..Self::default()
        }
    }

    /// A decoder of authenticated (version 2) frames under `key`; `None` is [`Decoder::new`].
    pub fn with_key(key: Option<LinkKey>) -> Self {
        let limit = if key.is_some() {
            MAX_AUTH_ENCODED_LEN
        } else {
            MAX_ENCODED_LEN
        };
        Self {
            pending: Vec::with_capacity(limit),
            key,
            ..Self::default()
        }
    }

    /// The longest run this decoder accepts between delimiters.
    fn limit(&self) -> usize {
        if self.key.is_some() {
            MAX_AUTH_ENCODED_LEN
        } else {
            MAX_ENCODED_LEN
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> DecoderCounters {
        self.counters
    }

    /// Feeds bytes; calls `on_result` for each frame completed by them (valid or dropped).
    pub fn push(&mut self, bytes: &[u8], mut on_result: impl FnMut(DecodeResult)) {
        self.push_sealed(bytes, |result| on_result(result.map(|(frame, _)| frame)));
    }

    /// Like [`Decoder::push`], with each valid frame's [`Seal`] (for an unauthenticated frame:
    /// its `seq` as the counter, and a status's `ack_seq` as the acknowledged counter).
    pub fn push_sealed(
        &mut self,
        bytes: &[u8],
        mut on_result: impl FnMut(Result<(Frame, Seal), FrameError>),
    ) {
        let limit = self.limit();
        for &byte in bytes {
            if byte != DELIMITER {
                if self.overflowed {
                    self.overflow_len += 1;
                } else if self.pending.len() == limit {
                    self.overflowed = true;
                    self.overflow_len = self.pending.len() as u64 + 1;
                    self.pending.clear();
                } else {
                    self.pending.push(byte);
                }
                continue;
            }
            if self.overflowed {
                self.overflowed = false;
                self.counters.malformed += 1;
                self.counters.discarded_bytes += self.overflow_len;
                self.overflow_len = 0;
                on_result(Err(FrameError::TooLong));
                continue;
            }
            if self.pending.is_empty() {
                // Back-to-back delimiters (inter-frame fill) carry nothing.
                continue;
            }
            let result = cobs_decode(&self.pending, &mut self.body).and_then(|len| {
                let body = &self.body[..len];
                match &self.key {
                    Some(key) => parse_authenticated_body(body, key),
                    None => parse_body(body).map(|frame| {
                        let ack_counter = match frame.message {
                            Message::Status(status) => u32::from(status.ack_seq),
                            _ => 0,
                        };
                        let counter = u32::from(frame.seq);
                        (
                            frame,
                            Seal {
                                counter,
                                ack_counter,
                            },
                        )
                    }),
                }
            });
            match result {
                Ok(_) => self.counters.frames += 1,
                Err(_) => {
                    self.counters.malformed += 1;
                    self.counters.discarded_bytes += self.pending.len() as u64;
                }
            }
            self.pending.clear();
            on_result(result);
        }
    }

    /// Feeds bytes and returns only the valid frames (dropped runs are still counted).
    pub fn push_frames(&mut self, bytes: &[u8]) -> Vec<Frame> {
        let mut frames = Vec::new();
        self.push(bytes, |result| {
            if let Ok(frame) = result {
                frames.push(frame);
            }
        });
        frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn to_hex(bytes: &[u8]) -> String {
        bytes
            .iter()
            .map(|b| format!("{b:02X}"))
            .collect::<Vec<_>>()
            .join(" ")
    }

    #[test]
    fn crc_matches_the_ccitt_false_check_value() {
        assert_eq!(crc16_ccitt(b"123456789"), 0x29B1);
    }

    /// The worked examples of `api-spec/serial-protocol.md`, byte for byte.
    #[test]
    fn encoding_matches_the_spec_examples() {
        let command = Frame {
            seq: 0x0102,
            message: Message::Command(WireWheelSpeeds::from_rad_s(1.5, -0.25)),
        };
        assert_eq!(
            to_hex(&encode(&command)),
            "00 0B 01 01 02 01 DC 05 06 FF 0A 57 00"
        );
        let stop = Frame {
            seq: 0,
            message: Message::Command(WireWheelSpeeds::default()),
        };
        assert_eq!(
            to_hex(&encode(&stop)),
            "00 03 01 01 01 01 01 01 01 03 8C CE 00"
        );
        let heartbeat = Frame {
            seq: 0x0103,
            message: Message::Heartbeat,
        };
        assert_eq!(to_hex(&encode(&heartbeat)), "00 07 01 02 03 01 66 D9 00");
        let status = Frame {
            seq: 7,
            message: Message::Status(RobotStatus {
                ack_seq: 0x0102,
                watchdog: WatchdogState::Running,
                applied: WireWheelSpeeds::from_rad_s(1.5, -0.25),
                frames_ok: 42,
                frames_malformed: 1,
            }),
        };
        assert_eq!(
            to_hex(&encode(&status)),
            "00 04 01 81 07 03 02 01 06 DC 05 06 FF 2A 02 01 03 B1 2C 00"
        );
    }

    /// The sizes `api-spec/serial-protocol.md` states.
    #[test]
    fn frame_sizes_match_the_spec() {
        assert_eq!(MAX_ENCODED_LEN, 18);
        let command = Message::Command(WireWheelSpeeds::from_rad_s(1.0, 1.0));
        let status = Message::Status(RobotStatus::default());
        for (message, wire_len) in [(command, 13), (Message::Heartbeat, 9), (status, 20)] {
            assert_eq!(encode(&Frame { seq: 0, message }).len(), wire_len);
        }
    }

    #[test]
    fn wheel_speeds_quantise_and_saturate() {
        let speeds = WireWheelSpeeds::from_rad_s(6.0, -6.0004);
        assert_eq!(speeds.left_mrad_s, 6000);
        assert_eq!(speeds.right_mrad_s, -6000);
        assert_eq!(
            WireWheelSpeeds::from_rad_s(100.0, -100.0).left_mrad_s,
            i16::MAX
        );
        assert_eq!(
            WireWheelSpeeds::from_rad_s(100.0, -100.0).right_mrad_s,
            i16::MIN
        );
        let bad = WireWheelSpeeds::from_rad_s(f64::NAN, f64::NEG_INFINITY);
        assert_eq!(bad.left_mrad_s, 0);
        assert_eq!(bad.right_mrad_s, i16::MIN);
    }

    #[test]
    fn corrupted_byte_is_counted_and_the_next_frame_recovered() {
        // seq 0x0101 and these speeds contain no zero byte, so byte 6 is payload, not COBS code.
        let first = Frame {
            seq: 0x0101,
            message: Message::Command(WireWheelSpeeds::from_rad_s(2.0, 3.0)),
        };
        let second = Frame {
            seq: 2,
            message: Message::Heartbeat,
        };
        let mut bytes = encode(&first);
        bytes[6] ^= 0x40; // flip a bit inside the payload
        bytes.extend(encode(&second));
        let mut decoder = Decoder::new();
        let mut results = Vec::new();
        decoder.push(&bytes, |r| results.push(r));
        assert_eq!(results, vec![Err(FrameError::BadCrc), Ok(second)]);
        assert_eq!(decoder.counters().malformed, 1);
        assert_eq!(decoder.counters().frames, 1);
    }

    #[test]
    fn overlong_run_is_dropped_with_bounded_memory() {
        let mut decoder = Decoder::new();
        let junk = vec![0x55u8; 10_000];
        let mut results = Vec::new();
        decoder.push(&junk, |r| results.push(r));
        assert!(results.is_empty());
        assert!(decoder.pending.capacity() <= 2 * MAX_ENCODED_LEN);
        let frame = Frame {
            seq: 9,
            message: Message::Heartbeat,
        };
        decoder.push(&encode(&frame), |r| results.push(r));
        assert_eq!(results, vec![Err(FrameError::TooLong), Ok(frame)]);
        assert_eq!(decoder.counters().discarded_bytes, 10_000);
    }

    #[test]
    fn wrong_version_and_unknown_kind_are_rejected() {
        // Hand-build bodies with a correct CRC but bad fields.
        for (body, expected) in [
            (vec![2u8, KIND_HEARTBEAT, 0, 0], FrameError::BadVersion(2)),
            (vec![1u8, 0x7E, 0, 0], FrameError::UnknownKind(0x7E)),
            (
                vec![1u8, KIND_COMMAND, 0, 0, 1],
                FrameError::BadLength {
                    kind: KIND_COMMAND,
                    len: 1,
                },
            ),
        ] {
            let mut full = body.clone();
            full.extend(crc16_ccitt(&body).to_le_bytes());
            let mut wire = vec![0];
            cobs_encode(&full, &mut wire);
            wire.push(0);
            let mut decoder = Decoder::new();
            let mut results = Vec::new();
            decoder.push(&wire, |r| results.push(r));
            assert_eq!(results, vec![Err(expected)]);
        }
    }

    /// SipHash-2-4's reference vectors (the paper's appendix A: key 00..0f, message 00..0e;
    /// and the empty message).
    #[test]
    fn siphash_matches_the_reference_vectors() {
        let key = LinkKey::new(std::array::from_fn(|i| i as u8));
        let message: Vec<u8> = (0..15).collect();
        assert_eq!(siphash24(&key, &message), 0xa129_ca61_49be_45e5);
        assert_eq!(siphash24(&key, &[]), 0x726f_db47_dd0e_0e31);
    }

    #[test]
    fn link_keys_parse_from_32_hex_digits_and_never_print() {
        let key: LinkKey = "000102030405060708090a0b0c0d0e0f".parse().unwrap();
        assert_eq!(key, LinkKey::new(std::array::from_fn(|i| i as u8)));
        assert_eq!(key.to_hex(), "000102030405060708090a0b0c0d0e0f");
        assert_eq!(format!("{key:?}"), "LinkKey(..)");
        for bad in [
            "",
            "0001",
            "zz0102030405060708090a0b0c0d0e0f",
            "é00102030405060708090a0b0c0d0e",
        ] {
            assert_eq!(bad.parse::<LinkKey>(), Err(BadLinkKey), "{bad}");
        }
    }

    /// The authenticated example of `api-spec/serial-protocol.md`, byte for byte.
    #[test]
    fn authenticated_encoding_matches_the_spec_example() {
        let key: LinkKey = "000102030405060708090a0b0c0d0e0f".parse().unwrap();
        let mut wire = Vec::new();
        let seal = Seal {
            counter: 0x0001_0102,
            ack_counter: 0,
        };
        let command = Message::Command(WireWheelSpeeds::from_rad_s(1.5, -0.25));
        encode_authenticated_into(&command, seal, &key, &mut wire);
        assert_eq!(
            to_hex(&wire),
            "00 06 02 01 02 01 01 0B DC 05 06 FF 79 0D A2 26 7D EE 00"
        );
        let mut decoder = Decoder::with_key(Some(key.clone()));
        let mut results = Vec::new();
        decoder.push_sealed(&wire, |r| results.push(r));
        assert_eq!(
            results,
            vec![Ok((
                Frame {
                    seq: 0x0102,
                    message: command
                },
                seal
            ))]
        );
    }

    #[test]
    fn authenticated_frames_round_trip_and_sizes_fit_the_bounds() {
        let key: LinkKey = "f0e1d2c3b4a5968778695a4b3c2d1e0f".parse().unwrap();
        let status = Message::Status(RobotStatus {
            ack_seq: 0xBEEF,
            watchdog: WatchdogState::Tripped,
            applied: WireWheelSpeeds::from_rad_s(-1.0, 2.0),
            frames_ok: 7,
            frames_malformed: 3,
        });
        let mut decoder = Decoder::with_key(Some(key.clone()));
        for (message, wire_len, seal) in [
            (
                Message::Command(WireWheelSpeeds::from_rad_s(1.0, 1.0)),
                19,
                Seal {
                    counter: 0xDEAD_0001,
                    ack_counter: 0,
                },
            ),
            (
                Message::Heartbeat,
                15,
                Seal {
                    counter: 5,
                    ack_counter: 0,
                },
            ),
            (
                status,
                28,
                Seal {
                    counter: 9,
                    ack_counter: 0x1234_BEEF,
                },
            ),
        ] {
            let mut wire = Vec::new();
            encode_authenticated_into(&message, seal, &key, &mut wire);
            assert_eq!(wire.len(), wire_len);
            assert!(wire.len() <= MAX_AUTH_FRAME_LEN);
            let mut got = Vec::new();
            decoder.push_sealed(&wire, |r| got.push(r));
            assert_eq!(
                got,
                vec![Ok((
                    Frame {
                        seq: seal.counter as u16,
                        message
                    },
                    seal
                ))]
            );
        }
        assert_eq!(MAX_AUTH_FRAME_LEN, 28);
    }

    #[test]
    fn forged_and_cross_version_frames_are_rejected() {
        let key: LinkKey = "000102030405060708090a0b0c0d0e0f".parse().unwrap();
        let other: LinkKey = "100102030405060708090a0b0c0d0e0f".parse().unwrap();
        let command = Message::Command(WireWheelSpeeds::from_rad_s(4.0, 4.0));
        let seal = Seal {
            counter: 77,
            ack_counter: 0,
        };
        // Signed with another key: the CRC is right, the tag is not.
        let mut forged = Vec::new();
        encode_authenticated_into(&command, seal, &other, &mut forged);
        let mut keyed = Decoder::with_key(Some(key.clone()));
        let mut results = Vec::new();
        keyed.push(&forged, |r| results.push(r));
        // An unauthenticated frame on a keyed link, an authenticated one on an open link.
        keyed.push(
            &encode(&Frame {
                seq: 77,
                message: command,
            }),
            |r| results.push(r),
        );
        let mut open = Decoder::new();
        let mut genuine = Vec::new();
        encode_authenticated_into(&command, seal, &key, &mut genuine);
        open.push(&genuine, |r| results.push(r));
        assert_eq!(
            results,
            vec![
                Err(FrameError::BadTag),
                // A version 1 command body (10 bytes) is shorter than any authenticated body.
                Err(FrameError::TooShort(10)),
                Err(FrameError::BadVersion(AUTH_PROTOCOL_VERSION)),
            ]
        );
        assert_eq!(keyed.counters().malformed, 2);
    }

    /// The bitwise CRC-16/CCITT-FALSE definition (the oracle for the table-driven crate).
    fn reference_crc(bytes: &[u8]) -> u16 {
        let mut crc: u16 = 0xFFFF;
        for &byte in bytes {
            crc ^= u16::from(byte) << 8;
            for _ in 0..8 {
                crc = if crc & 0x8000 != 0 {
                    (crc << 1) ^ 0x1021
                } else {
                    crc << 1
                };
            }
        }
        crc
    }

    /// The COBS decoding rule of the spec, step by step (the oracle for the crate): each code
    /// byte `c` is followed by `c - 1` data bytes and, unless `c` is `0xFF` or the block ends,
    /// stands for one zero; a code pointing past the end is an error.
    fn reference_cobs_decode(data: &[u8]) -> Option<Vec<u8>> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < data.len() {
            let code = usize::from(data[i]);
            if code == 0 || i + code > data.len() {
                return None;
            }
            out.extend_from_slice(&data[i + 1..i + code]);
            i += code;
            if code < 0xFF && i < data.len() {
                out.push(0);
            }
        }
        Some(out)
    }

    fn arb_speeds() -> impl Strategy<Value = WireWheelSpeeds> {
        (any::<i16>(), any::<i16>()).prop_map(|(l, r)| WireWheelSpeeds {
            left_mrad_s: l,
            right_mrad_s: r,
        })
    }

    fn arb_frame() -> impl Strategy<Value = Frame> {
        let message = prop_oneof![
            arb_speeds().prop_map(Message::Command),
            Just(Message::Heartbeat),
            (
                any::<u16>(),
                any::<bool>(),
                arb_speeds(),
                any::<u16>(),
                any::<u16>()
            )
                .prop_map(|(ack_seq, tripped, applied, ok, bad)| {
                    Message::Status(RobotStatus {
                        ack_seq,
                        watchdog: if tripped {
                            WatchdogState::Tripped
                        } else {
                            WatchdogState::Running
                        },
                        applied,
                        frames_ok: ok,
                        frames_malformed: bad,
                    })
                }),
        ];
        (any::<u16>(), message).prop_map(|(seq, message)| Frame { seq, message })
    }

    proptest! {
        #[test]
        fn encode_decode_round_trip(frames in proptest::collection::vec(arb_frame(), 1..20),
                                    chunk in 1usize..40) {
            let mut wire = Vec::new();
            for frame in &frames {
                encode_into(frame, &mut wire);
            }
            prop_assert!(frames.iter().all(|f| encode(f).len() <= MAX_FRAME_LEN));
            let mut decoder = Decoder::new();
            let mut decoded = Vec::new();
            for piece in wire.chunks(chunk) {
                decoded.extend(decoder.push_frames(piece));
            }
            prop_assert_eq!(&decoded, &frames);
            prop_assert_eq!(decoder.counters().malformed, 0);
        }

        #[test]
        fn garbage_never_panics_and_later_frames_are_recovered(
            garbage in proptest::collection::vec(any::<u8>(), 0..600),
            frames in proptest::collection::vec(arb_frame(), 1..8),
            chunk in 1usize..64,
        ) {
            let mut wire = garbage.clone();
            for frame in &frames {
                encode_into(frame, &mut wire);
            }
            let mut decoder = Decoder::new();
            let mut decoded = Vec::new();
            for piece in wire.chunks(chunk) {
                decoded.extend(decoder.push_frames(piece));
            }
            // Garbage may (with ~2^-16 odds per run) decode to a frame of its own, so check
            // that the valid frames are the tail of what was decoded.
            prop_assert!(decoded.len() >= frames.len());
            prop_assert_eq!(&decoded[decoded.len() - frames.len()..], &frames[..]);
            let garbage_runs = garbage.split(|&b| b == 0).filter(|run| !run.is_empty()).count();
            prop_assert!(decoder.counters().malformed as usize <= garbage_runs);
            prop_assert!(decoder.pending.len() <= MAX_ENCODED_LEN);
        }

        #[test]
        fn crc_matches_the_bitwise_definition(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
            prop_assert_eq!(crc16_ccitt(&bytes), reference_crc(&bytes));
        }

        #[test]
        fn cobs_round_trips_and_never_emits_a_delimiter(
            data in proptest::collection::vec(any::<u8>(), 0..600),
        ) {
            let mut encoded = Vec::new();
            cobs_encode(&data, &mut encoded);
            prop_assert!(!encoded.contains(&DELIMITER));
            prop_assert!(encoded.len() <= cobs::max_encoding_length(data.len()));
            prop_assert_eq!(reference_cobs_decode(&encoded), Some(data.clone()));
        }

        #[test]
        fn cobs_decoding_of_any_run_matches_the_reference(
            run in proptest::collection::vec(1u8..=255, 1..=MAX_ENCODED_LEN),
        ) {
            let mut body = [0u8; MAX_BODY_LEN];
            let decoded = cobs_decode(&run, &mut body).ok().map(|len| body[..len].to_vec());
            prop_assert_eq!(decoded, reference_cobs_decode(&run));
        }

        #[test]
        fn pure_garbage_never_panics(garbage in proptest::collection::vec(any::<u8>(), 0..2000)) {
            let mut decoder = Decoder::new();
            let mut results = 0usize;
            decoder.push(&garbage, |_| results += 1);
            let counters = decoder.counters();
            prop_assert_eq!((counters.frames + counters.malformed) as usize, results);
        }
    }
}
