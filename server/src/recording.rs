//! Recorded run signals (t and per robot x, y, θ, v, ω, e_x, e_y, e_θ, ω_l, ω_r) and CSV.
//!
//! Independent of how the run was produced: the experiments fill it from the simulator and
//! the server's run recordings from the control loop.
//!
//! The CSV is one header line (`t`, then `LABEL_SIGNAL` per robot and signal) and one line per
//! row: `t` with 4 decimals, every signal with 6, `\n` line ends, no quoting (labels are plain
//! identifiers). Stored runs and the dashboard's reader (`web/src/csv.ts`) rely on that layout.
//! Writing and reading both go through one serde row type, [`CsvRow`], with the `csv` crate.

use serde::{Deserialize, Serialize, Serializer};
use std::borrow::Cow;
use std::io::Write;

/// One robot's signals at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotSample {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading θ, radians.
    pub theta: f64,
    /// Linear velocity v, m/s.
    pub v: f64,
    /// Angular velocity ω, rad/s.
    pub omega: f64,
    /// Error e_x, metres.
    pub e_x: f64,
    /// Error e_y, metres.
    pub e_y: f64,
    /// Error e_θ, radians.
    pub e_theta: f64,
    /// Left wheel speed ω_l, rad/s.
    pub wheel_left: f64,
    /// Right wheel speed ω_r, rad/s.
    pub wheel_right: f64,
}

/// The names of [`RobotSample`]'s signals, in CSV column order.
pub const SIGNALS: [&str; 10] = [
    "x", "y", "theta", "v", "omega", "e_x", "e_y", "e_theta", "w_l", "w_r",
];

impl RobotSample {
    /// The signals in [`SIGNALS`] order.
    pub fn values(&self) -> [f64; 10] {
        [
            self.x,
            self.y,
            self.theta,
            self.v,
            self.omega,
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
    /// The CSV writer failed (I/O underneath, or a row it could not serialise).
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

/// One CSV line of a [`Recording`]: the time, then each robot's signals in [`SIGNALS`] order.
///
/// The one row type of both [`Recording::write_csv_from`] and [`Recording::read_csv`]. Written
/// without headers (the header names depend on the labels, so it is written as its own record):
/// serialising flattens `robots` into 10 fields per robot; deserialising reads the fields back
/// in [`RobotSample`]'s field order, which is [`SIGNALS`] order (checked by the round-trip
/// tests).
#[derive(Debug, Serialize, Deserialize)]
struct CsvRow<'a> {
    /// Sample time, seconds.
    #[serde(serialize_with = "serialize_time")]
    t: f64,
    /// One sample per robot, in label order.
    #[serde(serialize_with = "serialize_signals")]
    robots: Cow<'a, [RobotSample]>,
}

/// A number written with `D` decimals (the fixed layout of the recorded CSV).
struct Fixed<const D: usize>(f64);

impl<const D: usize> Serialize for Fixed<D> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(&format_args!("{:.*}", D, self.0))
    }
}

/// Writes the time with 4 decimals.
fn serialize_time<S: Serializer>(t: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    Fixed::<4>(*t).serialize(serializer)
}

/// Writes every robot's signals, in [`SIGNALS`] order, with 6 decimals.
fn serialize_signals<S: Serializer>(
    robots: &[RobotSample],
    serializer: S,
) -> Result<S::Ok, S::Error> {
    serializer.collect_seq(robots.iter().flat_map(RobotSample::values).map(Fixed::<6>))
}

/// A table of samples: one row per instant, one [`RobotSample`] per robot.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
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

    /// Writes the table as CSV: `t` then `LABEL_SIGNAL` columns per robot.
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
            header.push("t".to_string());
            for label in &self.labels {
                header.extend(SIGNALS.iter().map(|s| format!("{label}_{s}")));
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

    /// Reads a table back from CSV as [`Recording::write_csv`] writes it. Blank lines are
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
        let n = SIGNALS.len();
        let width = header.len();
        if header.get(0) != Some("t") || !(width - 1).is_multiple_of(n) {
            return Err(RecordingError::BadCsv {
                line: 1,
                message: "header is not t then 10 columns per robot".into(),
            });
        }
        let labels = header
            .iter()
            .skip(1)
            .step_by(n)
            .map(|column| column.trim_end_matches("_x").to_string())
            .collect();
        let mut recording = Self::new(labels);
        for record in records {
            let record = record.map_err(|e| csv_line_error(&e, text))?;
            let bad = |message: String| RecordingError::BadCsv {
                line: line_of(text, record.position()),
                message,
            };
            if record.len() != width {
                return Err(bad(format!("{} values, header has {width}", record.len())));
            }
            let row: CsvRow = record.deserialize(None).map_err(|e| bad(field_error(&e)))?;
            recording
                .push(row.t, &row.robots)
                .map_err(|e| bad(e.to_string()))?;
        }
        Ok(recording)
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

/// What is wrong with a row's field, without the record position (the line is reported
/// separately).
fn field_error(error: &csv::Error) -> String {
    match error.kind() {
        csv::ErrorKind::Deserialize { err, .. } => match err.field() {
            Some(field) => format!("column {}: {}", field + 1, err.kind()),
            None => err.kind().to_string(),
        },
        _ => error.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_has_a_column_per_robot_signal_and_a_row_per_sample() {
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
        assert_eq!(header[1], "r1_x");
        assert_eq!(header[20], "r2_w_r");
        let row: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(row[1], 1.5);
        assert_eq!(row[10], -2.0);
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
            e_x: 2.0,
            e_y: 0.0,
            e_theta: -1.0,
            wheel_left: 6.0,
            wheel_right: -6.0,
        };
        r.push(0.0, &[s]).unwrap();
        r.push(0.02, &[RobotSample::default()]).unwrap();
        let mut buf = Vec::new();
        r.write_csv(&mut buf).unwrap();
        assert_eq!(
            String::from_utf8(buf).unwrap(),
            "t,r7_x,r7_y,r7_theta,r7_v,r7_omega,r7_e_x,r7_e_y,r7_e_theta,r7_w_l,r7_w_r\n\
             0.0000,1.500000,-0.250000,3.141593,0.123457,-0.000000,2.000000,0.000000,-1.000000,\
             6.000000,-6.000000\n\
             0.0200,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,\
             0.000000,0.000000\n"
        );
    }

    /// Writing then reading gives the same labels, times and samples (values chosen to be
    /// exact at the written precision: 4 decimals for t, 6 for the signals).
    #[test]
    fn csv_round_trips_to_the_same_samples() {
        let mut r = Recording::new(vec!["r1".into(), "r2".into(), "r3".into()]);
        for k in 0..50 {
            let row: Vec<RobotSample> = (0..3)
                .map(|robot| {
                    let base = f64::from(k * 3 + robot) * 0.015625;
                    RobotSample {
                        x: base,
                        y: -base,
                        theta: base * 3.0,
                        v: 0.5 - base,
                        omega: base * 2.0,
                        e_x: base - 1.0,
                        e_y: 0.125,
                        e_theta: -0.0625,
                        wheel_left: base * 4.0,
                        wheel_right: -base * 4.0,
                    }
                })
                .collect();
            r.push(f64::from(k) * 0.0625, &row).unwrap();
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
        let header = "t,r1_x,r1_y,r1_theta,r1_v,r1_omega,r1_e_x,r1_e_y,r1_e_theta,r1_w_l,r1_w_r";
        let good = "0.0,1,2,3,4,5,6,7,8,9,10";
        let err = Recording::read_csv(&format!("{header}\n{good}\n\n1.0,1,2,3,4,x,6,7,8,9,10\n"))
            .unwrap_err();
        assert!(
            matches!(&err, RecordingError::BadCsv { line: 4, message } if message.contains("column 6")),
            "{err}"
        );
        let err = Recording::read_csv(&format!("{header}\n{good}\n1.0,1,2\n")).unwrap_err();
        assert!(
            matches!(&err, RecordingError::BadCsv { line: 3, message } if message == "3 values, header has 11"),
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
