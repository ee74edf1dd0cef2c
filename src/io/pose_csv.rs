//! The pose CSV: one row per frame and bone, header
//! `frame,time_s,bone,m00,m01,...,m33` (the 4x4 CT -> lab matrix row-major, mm), optional
//! extra columns after those (`cost`, `status`, ...). Numbers are written in Rust's shortest
//! round-trip form, so write -> read returns the same doubles.

use std::collections::{BTreeMap, HashMap};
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
    /// The pose of `bone` in `frame`, if present (a file read by [`read_pose_csv`] holds at
    /// most one; in a table built otherwise the last such row wins). A linear search: for
    /// many look-ups use [`Self::frames_of`].
    pub fn pose(&self, bone: &str, frame: usize) -> Option<&PoseRecord> {
        self.rows
            .iter()
            .rev()
            .find(|r| r.frame == frame && r.bone == bone)
    }

    /// The rows of `bone` by frame (the last row wins where a frame repeats).
    pub fn frames_of(&self, bone: &str) -> BTreeMap<usize, &PoseRecord> {
        self.rows
            .iter()
            .filter(|r| r.bone == bone)
            .map(|r| (r.frame, r))
            .collect()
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
/// non-numeric value, NaN in a matrix, a matrix that is not rigid, a second row of a bone in a
/// frame (naming both lines).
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
    let mut first_line: HashMap<(String, usize), usize> = HashMap::new();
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
        if let Some(first) = first_line.insert((bone.clone(), frame), line) {
            return Err(bad(format!(
                "a second pose of {bone} at frame {frame} (the first is on line {first})"
            )));
        }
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

/// A pose CSV that is already there, read so that rows can be appended to it (a resumed
/// run): its rows, and where its last complete line ends.
#[derive(Debug, Clone, PartialEq)]
pub struct ExistingPoses {
    /// The rows of its complete lines.
    pub table: PoseTable,
    /// The line number of a last line that was cut short (no newline at its end: the writer
    /// was stopped mid-row), which appending drops.
    pub cut_line: Option<usize>,
    /// Bytes up to the end of the last complete line.
    complete_len: u64,
}

/// Reads the pose CSV at `path` for appending rows with `extra_columns`: its header must
/// name those columns, every complete line must be a valid row, and a last line without its
/// newline (a row cut short) is left out and reported in [`ExistingPoses::cut_line`]. An
/// empty file reads as no rows. Nothing is changed on disk.
pub fn read_existing(path: &Path, extra_columns: &[&str]) -> Result<ExistingPoses, LoadError> {
    let bytes = std::fs::read(path).map_err(|e| LoadError::read(path, e))?;
    let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let lines_before = bytes[..complete].iter().filter(|&&b| b == b'\n').count();
    let cut_line = (complete < bytes.len()).then_some(lines_before + 1);
    let expected: Vec<String> = extra_columns.iter().map(|s| s.to_string()).collect();
    let table = if complete == 0 {
        PoseTable {
            extra_columns: expected.clone(),
            rows: Vec::new(),
        }
    } else {
        parse_pose_csv(path, &bytes[..complete])?
    };
    if table.extra_columns != expected {
        return Err(LoadError::format(
            path,
            format!(
                "cannot append: its extra columns are {:?}, expected {expected:?}",
                table.extra_columns
            ),
        ));
    }
    Ok(ExistingPoses {
        table,
        cut_line,
        complete_len: complete as u64,
    })
}

/// Appends pose rows to a CSV, each batch (one frame's rows) with one write and one sync
/// before the call returns, so a crash or a cancel loses at most the frames not yet given
/// and never leaves part of a frame (tracking writes each frame's rows through this as soon
/// as the frame is done).
pub struct PoseCsvAppender {
    path: std::path::PathBuf,
    file: std::fs::File,
}

impl PoseCsvAppender {
    /// Starts a new file with the header and `extra_columns`, replacing any file there
    /// (atomically: the old one stays whole until the header is on disk).
    pub fn create(path: &Path, extra_columns: &[&str]) -> Result<Self, LoadError> {
        let empty = PoseTable {
            extra_columns: extra_columns.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        };
        write_pose_csv(path, &empty)?;
        Self::open_append(path)
    }

    /// Continues the file `existing` was read from ([`read_existing`]): a cut-short last line
    /// is removed first (a file that held no complete line gets its header anew).
    pub fn append_to(path: &Path, existing: &ExistingPoses) -> Result<Self, LoadError> {
        if existing.complete_len == 0 {
            let columns: Vec<&str> = existing
                .table
                .extra_columns
                .iter()
                .map(String::as_str)
                .collect();
            return Self::create(path, &columns);
        }
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| LoadError::read(path, e))?;
        let write_error = |source| LoadError::Write {
            path: path.to_path_buf(),
            source,
        };
        if existing.cut_line.is_some() {
            file.set_len(existing.complete_len).map_err(write_error)?;
            file.sync_all().map_err(write_error)?;
        }
        drop(file);
        Self::open_append(path)
    }

    fn open_append(path: &Path) -> Result<Self, LoadError> {
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| LoadError::read(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Appends `records` with one write and syncs them to disk.
    pub fn append(&mut self, records: &[PoseRecord]) -> Result<(), LoadError> {
        use std::io::Write as _;
        let write_error = |source| LoadError::Write {
            path: self.path.clone(),
            source,
        };
        let text: String = records.iter().map(format_row).collect();
        self.file.write_all(text.as_bytes()).map_err(write_error)?;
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
        let mut w = PoseCsvAppender::create(&path, &["cost", "status"]).unwrap();
        w.append(&t.rows[..2]).unwrap();
        drop(w);
        let existing = read_existing(&path, &["cost", "status"]).unwrap();
        assert_eq!(existing.table.rows, t.rows[..2]);
        assert_eq!(existing.cut_line, None);
        let mut w = PoseCsvAppender::append_to(&path, &existing).unwrap();
        w.append(&t.rows[2..3]).unwrap();
        assert_eq!(read_pose_csv(&path).unwrap().rows, t.rows[..3]);
        let err = read_existing(&path, &["cost"]).unwrap_err().to_string();
        assert!(err.contains("cannot append"), "{err}");
    }

    #[test]
    fn a_row_cut_short_is_dropped_not_glued_to_the_next() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("poses.csv");
        let t = table();
        let whole = format_pose_csv(&PoseTable {
            rows: t.rows[..3].to_vec(),
            ..t.clone()
        });
        // The writer was stopped in the middle of the third row (line 4).
        let cut = &whole[..whole.len() - 20];
        std::fs::write(&path, cut).unwrap();
        let existing = read_existing(&path, &["cost", "status"]).unwrap();
        assert_eq!(existing.cut_line, Some(4));
        assert_eq!(existing.table.rows, t.rows[..2]);
        // Nothing changes on disk until appending starts.
        assert_eq!(std::fs::read_to_string(&path).unwrap(), cut);
        let mut w = PoseCsvAppender::append_to(&path, &existing).unwrap();
        w.append(&t.rows[2..4]).unwrap();
        assert_eq!(read_pose_csv(&path).unwrap().rows, t.rows[..4]);
        // A file cut inside its header starts again with the header.
        std::fs::write(&path, "frame,time_s,bo").unwrap();
        let existing = read_existing(&path, &["cost", "status"]).unwrap();
        assert!(existing.table.rows.is_empty());
        PoseCsvAppender::append_to(&path, &existing)
            .unwrap()
            .append(&t.rows[..1])
            .unwrap();
        assert_eq!(read_pose_csv(&path).unwrap().rows, t.rows[..1]);
        // A complete but short last row is refused with its line number.
        let short = format!("{}0,0,radius,1,0\n", &whole);
        std::fs::write(&path, short).unwrap();
        let err = read_existing(&path, &["cost", "status"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 5"), "{err}");
    }

    #[test]
    fn a_second_pose_of_a_bone_in_a_frame_names_both_lines() {
        let t = table();
        let mut text = format_pose_csv(&t);
        text.push_str(&format_row(&t.rows[1]));
        let err = parse_pose_csv(Path::new("p.csv"), text.as_bytes())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("p.csv")
                && err.contains("line 7")
                && err.contains("line 3")
                && err.contains("frame 1"),
            "{err}"
        );
    }

    #[test]
    fn frames_of_indexes_one_bone() {
        let t = table();
        let radius = t.frames_of("radius");
        assert_eq!(radius.keys().copied().collect::<Vec<_>>(), [0, 2, 4]);
        assert_eq!(radius[&2], t.pose("radius", 2).unwrap());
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
