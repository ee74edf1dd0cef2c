//! The pose CSV: one row per frame and bone, header
//! `frame,time_s,bone,m00,m01,...,m33` (the 4x4 CT -> lab matrix row-major, mm), optional
//! extra columns after those (`cost`, `status`, ...). Numbers are written in Rust's shortest
//! round-trip form, so write -> read returns the same doubles.

use std::path::Path;

use crate::error::LoadError;
use crate::model::Pose;

/// The fixed leading columns of a pose CSV.
pub const POSE_COLUMNS: [&str; 19] = [
    "frame", "time_s", "bone", "m00", "m01", "m02", "m03", "m10", "m11", "m12", "m13", "m20",
    "m21", "m22", "m23", "m30", "m31", "m32", "m33",
];

/// One row: the pose of `bone` in `frame`, exposed at `time_s` (s).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseRecord {
    /// 0-based frame index.
    pub frame: usize,
    /// Time of the frame (s, study clock).
    pub time_s: f64,
    /// Bone name.
    pub bone: String,
    /// CT -> lab pose (mm).
    pub pose: Pose,
    /// Values of the extra columns, in the order of [`PoseTable::extra_columns`].
    pub extra: Vec<String>,
}

/// The content of a pose CSV.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseTable {
    /// Names of the columns after `m33`.
    pub extra_columns: Vec<String>,
    /// The rows, in file order.
    pub rows: Vec<PoseRecord>,
}

impl PoseTable {
    /// The pose of `bone` in `frame`, if present (the last such row wins).
    pub fn pose(&self, bone: &str, frame: usize) -> Option<&PoseRecord> {
        self.rows
            .iter()
            .rev()
            .find(|r| r.frame == frame && r.bone == bone)
    }

    /// The bone names in order of first appearance.
    pub fn bones(&self) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for r in &self.rows {
            if !names.contains(&r.bone) {
                names.push(r.bone.clone());
            }
        }
        names
    }

    /// The value of extra column `column` in `record`, if the table has that column.
    pub fn extra<'a>(&self, record: &'a PoseRecord, column: &str) -> Option<&'a str> {
        let i = self.extra_columns.iter().position(|c| c == column)?;
        record.extra.get(i).map(String::as_str)
    }
}

/// Reads a pose CSV. Errors name the file and the line: a wrong header, a missing or
/// non-numeric value, NaN in a matrix, a matrix that is not rigid.
pub fn read_pose_csv(path: &Path) -> Result<PoseTable, LoadError> {
    let bytes = std::fs::read(path).map_err(|e| LoadError::read(path, e))?;
    parse_pose_csv(path, &bytes)
}

/// Parses pose CSV content (`path` is used in messages only).
pub fn parse_pose_csv(path: &Path, bytes: &[u8]) -> Result<PoseTable, LoadError> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let header = reader
        .headers()
        .map_err(|e| LoadError::format(path, format!("cannot read the header: {e}")))?
        .clone();
    let names: Vec<&str> = header.iter().collect();
    if names.len() < POSE_COLUMNS.len() || names[..POSE_COLUMNS.len()] != POSE_COLUMNS {
        return Err(LoadError::format(
            path,
            format!(
                "header must start with {}; found {}",
                POSE_COLUMNS.join(","),
                names.join(",")
            ),
        ));
    }
    let extra_columns: Vec<String> = names[POSE_COLUMNS.len()..]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut rows = Vec::new();
    for (n, record) in reader.records().enumerate() {
        let line = n + 2;
        let record = record.map_err(|e| LoadError::format(path, format!("line {line}: {e}")))?;
        let bad = |what: String| LoadError::format(path, format!("line {line}: {what}"));
        let field = |i: usize| record.get(i).unwrap_or("");
        let frame = field(0).parse::<usize>().map_err(|_| {
            bad(format!(
                "frame {:?} is not a non-negative integer",
                field(0)
            ))
        })?;
        let number = |i: usize| {
            field(i).parse::<f64>().map_err(|_| {
                bad(format!(
                    "{} {:?} is not a number",
                    POSE_COLUMNS[i],
                    field(i)
                ))
            })
        };
        let time_s = number(1)?;
        let bone = field(2).to_string();
        if bone.is_empty() {
            return Err(bad("empty bone name".into()));
        }
        let mut m = [0.0; 16];
        for (k, v) in m.iter_mut().enumerate() {
            *v = number(3 + k)?;
        }
        let pose = Pose::from_row_major(&m).map_err(|e| bad(format!("pose of {bone}: {e}")))?;
        let extra = (POSE_COLUMNS.len()..names.len())
            .map(|i| field(i).to_string())
            .collect();
        rows.push(PoseRecord {
            frame,
            time_s,
            bone,
            pose,
            extra,
        });
    }
    Ok(PoseTable {
        extra_columns,
        rows,
    })
}

/// Formats `table` as pose CSV text.
pub fn format_pose_csv(table: &PoseTable) -> String {
    let mut out = POSE_COLUMNS.join(",");
    for c in &table.extra_columns {
        out.push(',');
        out.push_str(&csv_field(c));
    }
    out.push('\n');
    for r in &table.rows {
        out.push_str(&format_row(r));
    }
    out
}

/// One data line (with its newline) of a pose CSV, for writers that append row by row.
pub fn format_row(r: &PoseRecord) -> String {
    let mut line = format!("{},{},{}", r.frame, r.time_s, csv_field(&r.bone));
    for v in r.pose.to_row_major() {
        line.push(',');
        line.push_str(&v.to_string());
    }
    for e in &r.extra {
        line.push(',');
        line.push_str(&csv_field(e));
    }
    line.push('\n');
    line
}

/// Quotes a field when it holds a comma, quote or newline.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Writes `table` atomically to `path`.
pub fn write_pose_csv(path: &Path, table: &PoseTable) -> Result<(), LoadError> {
    super::atomic::write_atomic(path, format_pose_csv(table).as_bytes())
}

/// Appends pose rows to a CSV one at a time, each flushed to disk before the call returns, so
/// a crash or a cancel loses at most the rows not yet given (tracking writes each frame's rows
/// through this as soon as the frame is done).
pub struct PoseCsvAppender {
    path: std::path::PathBuf,
    file: std::fs::File,
}

impl PoseCsvAppender {
    /// Starts a new file with the header and `extra_columns` (replacing any file there), or,
    /// with `resume`, opens an existing file for appending after checking that its header
    /// matches; returns the appender and the rows already present.
    pub fn open(
        path: &Path,
        extra_columns: &[&str],
        resume: bool,
    ) -> Result<(Self, PoseTable), LoadError> {
        let expected: Vec<String> = extra_columns.iter().map(|s| s.to_string()).collect();
        let existing = if resume && path.is_file() {
            let table = read_pose_csv(path)?;
            if table.extra_columns != expected {
                return Err(LoadError::format(
                    path,
                    format!(
                        "cannot resume: its extra columns are {:?}, expected {expected:?}",
                        table.extra_columns
                    ),
                ));
            }
            table
        } else {
            let empty = PoseTable {
                extra_columns: expected,
                rows: Vec::new(),
            };
            write_pose_csv(path, &empty)?;
            empty
        };
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| LoadError::read(path, e))?;
        Ok((
            Self {
                path: path.to_path_buf(),
                file,
            },
            existing,
        ))
    }

    /// Appends one row and syncs it to disk.
    pub fn append(&mut self, record: &PoseRecord) -> Result<(), LoadError> {
        use std::io::Write as _;
        let write_error = |source| LoadError::Write {
            path: self.path.clone(),
            source,
        };
        self.file
            .write_all(format_row(record).as_bytes())
            .map_err(write_error)?;
        self.file.sync_data().map_err(write_error)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, DVec3};

    fn table() -> PoseTable {
        let rows = (0..5)
            .map(|f| {
                let r = DMat3::from_axis_angle(
                    DVec3::new(1.0, 2.0, 3.0).normalize(),
                    0.1 * f as f64 + 0.3,
                );
                PoseRecord {
                    frame: f,
                    time_s: f as f64 / 12.5,
                    bone: if f % 2 == 0 { "radius" } else { "ulna, left" }.to_string(),
                    pose: Pose::new(r, DVec3::new(1.0 / 3.0, -2.0e-7 * f as f64, 987.654_321))
                        .unwrap(),
                    extra: vec![format!("{}", 0.1 + f as f64), "converged".into()],
                }
            })
            .collect();
        PoseTable {
            extra_columns: vec!["cost".into(), "status".into()],
            rows,
        }
    }

    #[test]
    fn round_trip_is_lossless() {
        let t = table();
        let text = format_pose_csv(&t);
        assert!(text.starts_with("frame,time_s,bone,m00,"));
        let back = parse_pose_csv(Path::new("mem.csv"), text.as_bytes()).unwrap();
        assert_eq!(back, t);
        assert_eq!(back.bones(), vec!["radius", "ulna, left"]);
        let r = back.pose("radius", 2).unwrap();
        assert_eq!(back.extra(r, "status"), Some("converged"));
    }

    #[test]
    fn appender_writes_rows_and_resumes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("poses.csv");
        let t = table();
        let (mut w, existing) = PoseCsvAppender::open(&path, &["cost", "status"], false).unwrap();
        assert!(existing.rows.is_empty());
        w.append(&t.rows[0]).unwrap();
        w.append(&t.rows[1]).unwrap();
        drop(w);
        let (mut w, existing) = PoseCsvAppender::open(&path, &["cost", "status"], true).unwrap();
        assert_eq!(existing.rows, t.rows[..2]);
        w.append(&t.rows[2]).unwrap();
        assert_eq!(read_pose_csv(&path).unwrap().rows, t.rows[..3]);
        let err = PoseCsvAppender::open(&path, &["cost"], true)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("cannot resume"), "{err}");
    }

    #[test]
    fn bad_rows_name_the_line() {
        let t = table();
        let text = format_pose_csv(&t).replacen("987.654321", "NaN", 1);
        let err = parse_pose_csv(Path::new("p.csv"), text.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(err.contains("p.csv") && err.contains("line 2"), "{err}");
        let err = parse_pose_csv(Path::new("p.csv"), b"frame,bone\n1,radius\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("header must start with"), "{err}");
        let short = format!("{}\n0,0,radius,1,0\n", POSE_COLUMNS.join(","));
        assert!(parse_pose_csv(Path::new("p.csv"), short.as_bytes()).is_err());
    }
}
