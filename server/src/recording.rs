//! Recorded run signals (t and per robot x, y, θ, v, ω, e_x, e_y, e_θ, ω_l, ω_r) and CSV.
//!
//! Independent of how the run was produced: the experiments fill it from the simulator and
//! the server's run recordings from the control loop.

use serde::{Deserialize, Serialize};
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
    pub fn write_csv(&self, mut out: impl Write) -> Result<(), RecordingError> {
        let mut header = String::from("t");
        for label in &self.labels {
            for s in SIGNALS {
                header.push(',');
                header.push_str(label);
                header.push('_');
                header.push_str(s);
            }
        }
        writeln!(out, "{header}")?;
        for k in 0..self.t.len() {
            let mut line = format!("{:.4}", self.t[k]);
            for s in self.row(k).unwrap_or(&[]) {
                for v in s.values() {
                    line.push(',');
                    line.push_str(&format!("{v:.6}"));
                }
            }
            writeln!(out, "{line}")?;
        }
        Ok(())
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
