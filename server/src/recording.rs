//! Recorded run signals (t and per robot x, y, θ, v, ω, the command after the safety stage,
//! e_x, e_y, e_θ, ω_l, ω_r) and CSV.
//!
//! Independent of how the run was produced: the experiments fill it from the simulator and
//! the server's run recordings from the control loop.
//!
//! The CSV is one header line (`t [s]`, then `LABEL_SIGNAL [UNIT]` per robot and signal, in
//! [`SIGNALS`] order) and one line per row, each value with the decimals of its [`Signal`]
//! (`t` to the millisecond), `\n` line ends, no quoting (labels are plain identifiers). Stored
//! runs and the dashboard's reader (`web/src/csv.ts`) rely on that layout.
//! Writing and reading both go through one serde row type, [`CsvRow`], with the `csv` crate;
//! [`Recording::read_csv`] finds the columns by name and hands the row type the fields in
//! its order, so it also reads the layout written before units and the command after the
//! safety stage were recorded (plain names, 10 signals; the missing ones read as NaN).

use serde::{Deserialize, Serialize, Serializer};
use std::borrow::Cow;
use std::io::Write;

/// One robot's signals at one instant. Its fields are in [`SIGNALS`] order (the CSV row
/// type reads them in that order).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
pub struct RobotSample {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading θ, radians.
    pub theta: f64,
    /// Linear velocity v the controller commanded, m/s.
    pub v: f64,
    /// Angular velocity ω the controller commanded, rad/s.
    pub omega: f64,
    /// Linear velocity after the safety stage (filter and guard), m/s: what the wheels were
    /// sent, before saturation. Equal to `v` where no safety stage runs (the experiments).
    pub v_safe: f64,
    /// Angular velocity after the safety stage, rad/s (as [`RobotSample::v_safe`]).
    pub omega_safe: f64,
    /// Error e_x, metres.
    pub e_x: f64,
    /// Error e_y, metres.
    pub e_y: f64,
    /// Error e_θ, radians.
    pub e_theta: f64,
    /// Left wheel speed ω_l sent, rad/s (after the safety stage and saturation).
    pub wheel_left: f64,
    /// Right wheel speed ω_r sent, rad/s (after the safety stage and saturation).
    pub wheel_right: f64,
}

/// One recorded signal: its CSV name, its unit and the decimals it is written with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signal {
    /// Column name after the robot's label (`r1_` + name).
    pub name: &'static str,
    /// Unit, written in the header as `r1_x [m]`.
    pub unit: &'static str,
    /// Decimals written.
    pub decimals: usize,
    /// Whether recordings written before it existed lack it (it then reads as NaN).
    pub optional: bool,
}

const fn signal(name: &'static str, unit: &'static str, decimals: usize) -> Signal {
    Signal {
        name,
        unit,
        decimals,
        optional: false,
    }
}

/// The recorded signals of [`RobotSample`], in CSV column order. Positions and errors are
/// written to 0.1 mm and angles to 0.1 mrad: below the camera's noise (about 2 mm), but a
/// step of 20 ms at 0.2 m/s is only 4 mm, and a speed differenced from the positions needs
/// the digit. Speeds to 0.1 mm/s and 0.1 mrad/s, wheel speeds to 1 mrad/s (0.04 mm/s at
/// the rim).
pub const SIGNALS: [Signal; 12] = [
    signal("x", "m", 4),
    signal("y", "m", 4),
    signal("theta", "rad", 4),
    signal("v", "m/s", 4),
    signal("omega", "rad/s", 4),
    Signal {
        optional: true,
        ..signal("v_safe", "m/s", 4)
    },
    Signal {
        optional: true,
        ..signal("omega_safe", "rad/s", 4)
    },
    signal("e_x", "m", 4),
    signal("e_y", "m", 4),
    signal("e_theta", "rad", 4),
    signal("w_l", "rad/s", 3),
    signal("w_r", "rad/s", 3),
];

/// Decimals of the time column (milliseconds).
pub const TIME_DECIMALS: usize = 3;

impl RobotSample {
    /// The signals in [`SIGNALS`] order.
    pub fn values(&self) -> [f64; 12] {
        [
            self.x,
            self.y,
            self.theta,
            self.v,
            self.omega,
            self.v_safe,
            self.omega_safe,
            self.e_x,
            self.e_y,
            self.e_theta,
            self.wheel_left,
            self.wheel_right,
        ]
    }
}

/// Errors recording or writing.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A sample row with the wrong number of robots.
    #[error("sample has {got} robots, the recording has {expected}")]
    WrongWidth {
        /// Robots in the recording.
        expected: usize,
        /// Robots in the sample.
        got: usize,
    },
    /// Time going backwards or not finite.
    #[error("sample time {t} s is not after the previous one ({previous} s)")]
    NonMonotonicTime {
        /// The rejected time.
        t: f64,
        /// The last recorded time.
        previous: f64,
    },
    /// Writing failed.
    #[error("writing the recording: {0}")]
    Io(#[from] std::io::Error),
    /// The CSV writer failed (I/O underneath).
    #[error("writing the recording as CSV: {0}")]
    Csv(#[from] csv::Error),
    /// The text to read has no header line.
    #[error("the CSV has no header line")]
    NoHeader,
    /// A line of the CSV to read is not a valid header or row.
    #[error("CSV line {line}: {message}")]
    BadCsv {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// `value` with `decimals` decimals; a value that rounds to zero is written `0.000…`, not
/// `-0.000…`.
struct Fixed(f64, usize);

impl Serialize for Fixed {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let Self(value, decimals) = *self;
        let text = format!("{value:.decimals$}");
        match text.strip_prefix('-') {
            Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => {
                serializer.serialize_str(rest)
            }
            _ => serializer.serialize_str(&text),
        }
    }
}

/// One CSV line of a [`Recording`]: the time, then each robot's signals in [`SIGNALS`] order.
///
/// The one row type of both [`Recording::write_csv_from`] and [`Recording::read_csv`]. Written
/// without headers (the header names depend on the labels, so it is written as its own
/// record): serialising flattens `robots` into [`SIGNALS`]`.len()` fields per robot, each with
/// its decimals; deserialising reads the fields back in [`RobotSample`]'s field order, which
/// is [`SIGNALS`] order (checked by the round-trip tests).
#[derive(Debug, Serialize, Deserialize)]
struct CsvRow<'a> {
    /// Sample time, seconds.
    #[serde(serialize_with = "serialize_time")]
    t: f64,
    /// One sample per robot, in label order.
    #[serde(serialize_with = "serialize_signals")]
    robots: Cow<'a, [RobotSample]>,
}

/// Writes the time with [`TIME_DECIMALS`] decimals.
fn serialize_time<S: Serializer>(t: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    Fixed(*t, TIME_DECIMALS).serialize(serializer)
}

/// Writes every robot's signals, in [`SIGNALS`] order, each with its decimals.
fn serialize_signals<S: Serializer>(
    robots: &[RobotSample],
    serializer: S,
) -> Result<S::Ok, S::Error> {
    serializer.collect_seq(robots.iter().flat_map(|r| {
        SIGNALS
            .iter()
            .zip(r.values())
            .map(|(s, v)| Fixed(v, s.decimals))
    }))
}

/// A column name without its unit: `r1_x [m]` → `r1_x`.
fn column_name(header: &str) -> &str {
    let header = header.trim();
    match header.rfind(" [") {
        Some(at) if header.ends_with(']') => header[..at].trim_end(),
        _ => header,
    }
}

/// A table of samples: one row per instant, one [`RobotSample`] per robot.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recording {
    labels: Vec<String>,
    t: Vec<f64>,
    /// Row-major: `samples[row * robots + robot]`.
    samples: Vec<RobotSample>,
}

impl Recording {
    /// An empty recording for robots with these labels (CSV column prefixes).
    pub fn new(labels: Vec<String>) -> Self {
        Self {
            labels,
            t: Vec::new(),
            samples: Vec::new(),
        }
    }

    /// The robots' labels.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// Number of robots.
    pub fn robots(&self) -> usize {
        self.labels.len()
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether no row has been recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Sample times, seconds.
    pub fn times(&self) -> &[f64] {
        &self.t
    }

    /// Appends a row at time `t` (strictly after the previous row).
    pub fn push(&mut self, t: f64, row: &[RobotSample]) -> Result<(), RecordingError> {
        if row.len() != self.labels.len() {
            return Err(RecordingError::WrongWidth {
                expected: self.labels.len(),
                got: row.len(),
            });
        }
        let previous = self.t.last().copied().unwrap_or(f64::NEG_INFINITY);
        if !(t.is_finite() && t > previous) {
            return Err(RecordingError::NonMonotonicTime { t, previous });
        }
        self.t.push(t);
        self.samples.extend_from_slice(row);
        Ok(())
    }

    /// The row at index `row`.
    pub fn row(&self, row: usize) -> Option<&[RobotSample]> {
        let n = self.labels.len();
        self.samples.get(row * n..(row + 1) * n)
    }

    /// One robot's samples over time.
    pub fn series(&self, robot: usize) -> impl Iterator<Item = (f64, &RobotSample)> + '_ {
        let n = self.labels.len();
        self.t
            .iter()
            .enumerate()
            .filter_map(move |(k, t)| self.samples.get(k * n + robot).map(|s| (*t, s)))
    }

    /// Writes the table as CSV: `t [s]` then `LABEL_SIGNAL [UNIT]` columns per robot.
    pub fn write_csv(&self, out: impl Write) -> Result<(), RecordingError> {
        self.write_csv_from(0, true, out)
    }

    /// Writes the rows from index `first_row` on as CSV, preceded by the header line when
    /// `with_header` (so chunks written one after the other concatenate to one table).
    pub fn write_csv_from(
        &self,
        first_row: usize,
        with_header: bool,
        out: impl Write,
    ) -> Result<(), RecordingError> {
        let mut writer = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(out);
        if with_header {
            let mut header = Vec::with_capacity(1 + self.labels.len() * SIGNALS.len());
            header.push("t [s]".to_string());
            for label in &self.labels {
                header.extend(
                    SIGNALS
                        .iter()
                        .map(|s| format!("{label}_{} [{}]", s.name, s.unit)),
                );
            }
            writer.write_record(&header)?;
        }
        for k in first_row..self.t.len() {
            writer.serialize(CsvRow {
                t: self.t[k],
                robots: Cow::Borrowed(self.row(k).unwrap_or(&[])),
            })?;
        }
        writer.flush()?;
        Ok(())
    }

    /// Reads a table back from CSV as [`Recording::write_csv`] writes it, finding each
    /// column by its name (units in brackets are ignored; a column of an
    /// [optional](Signal::optional) signal may be missing and reads as NaN). Blank lines are
    /// skipped; a header with no row gives an empty recording. Robot labels are the header's
    /// `LABEL_x` column names without the `_x`.
    pub fn read_csv(text: &str) -> Result<Self, RecordingError> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .from_reader(text.as_bytes());
        let mut records = reader.records();
        let header = records.next().ok_or(RecordingError::NoHeader)?;
        let header = header.map_err(|e| csv_line_error(&e, text))?;
        let names: Vec<&str> = header.iter().map(column_name).collect();
        let bad_header = |message: String| RecordingError::BadCsv { line: 1, message };
        if names.first() != Some(&"t") {
            return Err(bad_header("the first column is not t".into()));
        }
        // A robot's label is its `LABEL_x` column's name without `_x`; `LABEL_e_x` is not one.
        let x_columns: Vec<&str> = names
            .iter()
            .skip(1)
            .filter_map(|n| n.strip_suffix("_x"))
            .filter(|label| !label.is_empty())
            .collect();
        let labels: Vec<String> = x_columns
            .iter()
            .filter(|c| {
                c.strip_suffix("_e")
                    .is_none_or(|robot| !x_columns.contains(&robot))
            })
            .map(|c| c.to_string())
            .collect();
        if labels.is_empty() && names.len() > 1 {
            return Err(bad_header("no robot's x column (LABEL_x)".into()));
        }
        // columns[robot][signal]: the index of that column, if there is one.
        let mut columns = Vec::with_capacity(labels.len());
        for label in &labels {
            let mut of_robot = [None; SIGNALS.len()];
            for (slot, s) in of_robot.iter_mut().zip(&SIGNALS) {
                let name = format!("{label}_{}", s.name);
                *slot = names.iter().position(|n| *n == name);
                if slot.is_none() && !s.optional {
                    return Err(bad_header(format!("no column {name}")));
                }
            }
            columns.push(of_robot);
        }
        // The row type's fields in its order: the column each comes from (None: NaN).
        let source: Vec<Option<usize>> = std::iter::once(Some(0))
            .chain(columns.iter().flatten().copied())
            .collect();
        let width = header.len();
        let mut recording = Self::new(labels);
        let mut ordered = csv::StringRecord::with_capacity(width * 8, source.len());
        for record in records {
            let record = record.map_err(|e| csv_line_error(&e, text))?;
            let bad = |message: String| RecordingError::BadCsv {
                line: line_of(text, record.position()),
                message,
            };
            if record.len() != width {
                return Err(bad(format!("{} values, header has {width}", record.len())));
            }
            ordered.clear();
            for column in &source {
                ordered.push_field(column.and_then(|c| record.get(c)).unwrap_or("NaN"));
            }
            let row: CsvRow = ordered
                .deserialize(None)
                .map_err(|e| bad(field_error(&e, &source)))?;
            recording
                .push(row.t, &row.robots)
                .map_err(|e| bad(e.to_string()))?;
        }
        Ok(recording)
    }
}

/// What is wrong with a row's field, at its column in the CSV (`source` maps the row type's
/// fields to columns), without the record position (the line is reported separately).
fn field_error(error: &csv::Error, source: &[Option<usize>]) -> String {
    match error.kind() {
        csv::ErrorKind::Deserialize { err, .. } => match err.field() {
            Some(field) => match source.get(field as usize).copied().flatten() {
                Some(column) => format!("column {}: {}", column + 1, err.kind()),
                None => err.kind().to_string(),
            },
            None => err.kind().to_string(),
        },
        _ => error.to_string(),
    }
}

/// The 1-based line of `text` a record starts on, or 0 when unknown. The reader's position
/// of a record is where it started reading, before the blank lines it skipped (and its line
/// count leaves them out), so the line is counted here from the first byte of the record.
fn line_of(text: &str, position: Option<&csv::Position>) -> usize {
    position.map_or(0, |p| {
        let bytes = text.as_bytes();
        let mut at = usize::try_from(p.byte())
            .unwrap_or(usize::MAX)
            .min(bytes.len());
        while matches!(bytes.get(at), Some(b'\n' | b'\r')) {
            at += 1;
        }
        1 + bytes[..at].iter().filter(|&&b| b == b'\n').count()
    })
}

/// A reader error as [`RecordingError::BadCsv`], at the error's line when it knows it.
fn csv_line_error(error: &csv::Error, text: &str) -> RecordingError {
    RecordingError::BadCsv {
        line: line_of(text, error.position()),
        message: error.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sample whose signals, in [`SIGNALS`] order, are `base`, `base + 0.125`, …
    fn sample(base: f64) -> RobotSample {
        let v = |k: u32| base + f64::from(k) * 0.125;
        RobotSample {
            x: v(0),
            y: v(1),
            theta: v(2),
            v: v(3),
            omega: v(4),
            v_safe: v(5),
            omega_safe: v(6),
            e_x: v(7),
            e_y: v(8),
            e_theta: v(9),
            wheel_left: v(10),
            wheel_right: v(11),
        }
    }

    #[test]
    fn csv_has_a_column_per_robot_signal_with_its_unit_and_a_row_per_sample() {
        let mut r = Recording::new(vec!["r1".into(), "r2".into()]);
        let s = RobotSample {
            x: 1.5,
            wheel_right: -2.0,
            ..RobotSample::default()
        };
        r.push(0.0, &[s, s]).unwrap();
        r.push(0.1, &[s, RobotSample::default()]).unwrap();
        let mut buf = Vec::new();
        r.write_csv(&mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        let header: Vec<&str> = lines[0].split(',').collect();
        assert_eq!(header.len(), 1 + 2 * SIGNALS.len());
        assert_eq!(header[..2], ["t [s]", "r1_x [m]"]);
        assert_eq!(header[6..8], ["r1_v_safe [m/s]", "r1_omega_safe [rad/s]"]);
        assert_eq!(header[24], "r2_w_r [rad/s]");
        let row: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(row[1], 1.5);
        assert_eq!(row[12], -2.0);
        assert_eq!(r.series(1).nth(1).unwrap().1.x, 0.0);
    }

    /// The recorded layout byte for byte: stored runs and `web/src/csv.ts` read exactly this.
    #[test]
    fn csv_bytes_match_the_recorded_layout() {
        let mut r = Recording::new(vec!["r7".into()]);
        let s = RobotSample {
            x: 1.5,
            y: -0.25,
            theta: std::f64::consts::PI,
            v: 0.1234567,
            omega: -0.0000004,
            v_safe: 0.05,
            omega_safe: 0.0,
            e_x: 2.0,
            e_y: 0.0,
            e_theta: -1.0,
            wheel_left: 6.0,
            wheel_right: -5.99949,
        };
        r.push(0.0, &[s]).unwrap();
        r.push(0.0201, &[RobotSample::default()]).unwrap();
        let mut buf = Vec::new();
        r.write_csv(&mut buf).unwrap();
        assert_eq!(
            String::from_utf8(buf).unwrap(),
            "t [s],r7_x [m],r7_y [m],r7_theta [rad],r7_v [m/s],r7_omega [rad/s],\
             r7_v_safe [m/s],r7_omega_safe [rad/s],r7_e_x [m],r7_e_y [m],r7_e_theta [rad],\
             r7_w_l [rad/s],r7_w_r [rad/s]\n\
             0.000,1.5000,-0.2500,3.1416,0.1235,0.0000,0.0500,0.0000,2.0000,0.0000,-1.0000,\
             6.000,-5.999\n\
             0.020,0.0000,0.0000,0.0000,0.0000,0.0000,0.0000,0.0000,0.0000,0.0000,0.0000,\
             0.000,0.000\n"
        );
    }

    /// Writing then reading gives the same labels, times and samples (values chosen to be
    /// exact at the written precision: 3 decimals for t and the wheels, 4 for the rest).
    #[test]
    fn csv_round_trips_to_the_same_samples() {
        let mut r = Recording::new(vec!["r1".into(), "r2_R2".into(), "r3".into()]);
        for k in 0..50 {
            let row: Vec<RobotSample> = (0..3)
                .map(|robot| sample(f64::from(k * 3 + robot) * 0.125 - 2.0))
                .collect();
            r.push(f64::from(k) * 0.125, &row).unwrap();
        }
        let mut buf = Vec::new();
        r.write_csv(&mut buf).unwrap();
        let full = String::from_utf8(buf).unwrap();
        assert_eq!(Recording::read_csv(&full).unwrap(), r);

        // A chunk from a row on, without header, is exactly the rest of the full table.
        let mut tail = Vec::new();
        r.write_csv_from(20, false, &mut tail).unwrap();
        let rest: String = full.split_inclusive('\n').skip(1 + 20).collect();
        assert_eq!(String::from_utf8(tail).unwrap(), rest);
    }

    /// Runs stored before units and the command after the safety stage were recorded (plain
    /// names, 10 signals per robot) still read; the missing signals are NaN.
    #[test]
    fn csv_of_the_earlier_layout_reads_with_the_missing_signals_as_nan() {
        let text = "t,r1_x,r1_y,r1_theta,r1_v,r1_omega,r1_e_x,r1_e_y,r1_e_theta,r1_w_l,r1_w_r\n\
                    12.5000,1.500000,0.5,0,0.2,0.1,0.01,0.02,0.03,5.5,6.0\n";
        let r = Recording::read_csv(text).unwrap();
        assert_eq!(r.labels(), ["r1".to_string()]);
        assert_eq!(r.times(), [12.5]);
        let s = r.row(0).unwrap()[0];
        assert_eq!(
            (s.x, s.v, s.e_x, s.e_theta, s.wheel_right),
            (1.5, 0.2, 0.01, 0.03, 6.0)
        );
        assert!(s.v_safe.is_nan() && s.omega_safe.is_nan());
    }

    #[test]
    fn bad_csv_is_reported_with_its_line() {
        assert!(matches!(
            Recording::read_csv(""),
            Err(RecordingError::NoHeader)
        ));
        assert!(matches!(
            Recording::read_csv("t,a,b\n1,2,3\n"),
            Err(RecordingError::BadCsv { line: 1, .. })
        ));
        let err = Recording::read_csv("t,r1_x,r1_y\n1,2,3\n").unwrap_err();
        assert!(
            matches!(&err, RecordingError::BadCsv { line: 1, message } if message == "no column r1_theta"),
            "{err}"
        );
        let mut one = Recording::new(vec!["r1".into()]);
        one.push(0.0, &[sample(1.0)]).unwrap();
        let mut buf = Vec::new();
        one.write_csv(&mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let (header, good) = text.trim_end().split_once('\n').unwrap();
        let mut fields: Vec<&str> = good.split(',').collect();
        fields[0] = "1.0";
        fields[5] = "x";
        let bad_value = fields.join(",");
        let err = Recording::read_csv(&format!("{header}\n{good}\n\n{bad_value}\n")).unwrap_err();
        assert!(
            matches!(&err, RecordingError::BadCsv { line: 4, message } if message.contains("column 6")),
            "{err}"
        );
        let err = Recording::read_csv(&format!("{header}\n{good}\n1.0,1,2\n")).unwrap_err();
        assert!(
            matches!(&err, RecordingError::BadCsv { line: 3, message } if message == "3 values, header has 13"),
            "{err}"
        );
        let err = Recording::read_csv(&format!("{header}\n{good}\n{good}\n")).unwrap_err();
        assert!(
            matches!(&err, RecordingError::BadCsv { line: 3, message } if message.contains("not after")),
            "{err}"
        );
        let empty = Recording::read_csv(&format!("{header}\n")).unwrap();
        assert_eq!((empty.labels(), empty.len()), (&["r1".to_string()][..], 0));
    }

    #[test]
    fn bad_rows_are_rejected() {
        let mut r = Recording::new(vec!["r1".into()]);
        assert!(matches!(
            r.push(0.0, &[]),
            Err(RecordingError::WrongWidth {
                expected: 1,
                got: 0
            })
        ));
        r.push(1.0, &[RobotSample::default()]).unwrap();
        assert!(matches!(
            r.push(1.0, &[RobotSample::default()]),
            Err(RecordingError::NonMonotonicTime { .. })
        ));
    }
}
