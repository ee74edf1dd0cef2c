//! XMALab's exported 3D marker positions (its File > Export 3D Points), read as a per-frame,
//! per-marker table of lab points (`docs/XMALAB.md`, "XMALab 3D points as RSA input").
//!
//! Read from XMALab's source (`XROMMPackages/xmalab`): `Trial::save3dPoints`
//! (`src/core/Trial.cpp`) writes, comma separated at 12 significant digits, one row per frame
//! and per marker three values `x,y,z`, `NaN,NaN,NaN` where the marker's 3D status is not
//! above 0 (not reconstructed, or lost). Options (`MainWindow::save3DPoints`,
//! `src/ui/MainWindow.cpp`, from the `Export3D*` settings): a header `{marker}_X,{marker}_Y,
//! {marker}_Z` per marker (`{marker}` the description, else `marker{NNN}`, 1-based); a first
//! column `Frame` with XMALab's 1-based frame number, and then only the frames of a chosen
//! range (otherwise every frame, first first, and no frame column); all markers in one file
//! or one file per marker named `Marker{NNN}_{description}_points3d.csv`; low-pass filtered
//! points, which add `_{cutoff}Hz` to every marker name and file name. Older versions wrote
//! ` , ` between cells and 6 significant digits (the stream's default), without the frame
//! column or filter.
//!
//! The points are in the world frame of XMALab's camera calibration, in its units (mm for a
//! calibration cube measured in mm). Nothing in the file says which calibration that was.

use std::path::{Path, PathBuf};

use glam::DVec3;

use super::xmalab_points::{
    MarkerTable, check_width, column_coordinate, default_names, filter_suffix, join_marker_files,
    line_error, read_capped, some_markers, split_rows, whole_markers,
};
use crate::error::LoadError;

/// Marker positions per frame: names and, per row, per marker, the lab point or `None` where
/// XMALab wrote `NaN`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerPoints3d {
    /// Marker names, in the file's order (a filter suffix `_{cutoff}Hz` removed).
    pub markers: Vec<String>,
    /// The frame (0-based: XMALab's frame number - 1) of the first row; 0 without a frame
    /// column.
    pub first_frame: usize,
    /// The cut-off (Hz) of XMALab's low-pass filter when the names say it filtered.
    pub filter_hz: Option<f64>,
    /// `points[row][marker]`, row 0 being frame [`Self::first_frame`].
    pub points: Vec<Vec<Option<DVec3>>>,
}

impl MarkerPoints3d {
    /// Rows (consecutive frames) in the table.
    pub fn frames(&self) -> usize {
        self.points.len()
    }

    /// One past the last frame (0-based) with a row.
    pub fn end_frame(&self) -> usize {
        self.first_frame + self.frames()
    }

    /// The position of `marker` (index) in `frame` (0-based, study numbering), `None` when
    /// missing or outside the rows.
    pub fn point(&self, frame: usize, marker: usize) -> Option<DVec3> {
        let row = frame.checked_sub(self.first_frame)?;
        *self.points.get(row)?.get(marker)?
    }

    /// The index of the marker called `name`.
    pub fn marker(&self, name: &str) -> Option<usize> {
        self.markers.iter().position(|m| m == name)
    }
}

impl MarkerTable for MarkerPoints3d {
    fn names(&self) -> &[String] {
        &self.markers
    }

    fn frame_span(&self) -> (usize, usize) {
        (self.first_frame, self.frames())
    }

    fn append(&mut self, other: Self) {
        self.markers.extend(other.markers);
        for (row, more) in self.points.iter_mut().zip(other.points) {
            row.extend(more);
        }
    }
}

/// The marker names of a header's point cells (the `Frame` cell already taken off):
/// `{marker}_X,{marker}_Y,{marker}_Z` for each marker in turn.
fn header_markers(header: &[&str]) -> Result<Vec<String>, String> {
    if header.is_empty() || !header.len().is_multiple_of(3) {
        return Err(format!(
            "{} point columns in the header, not 3 (X, Y, Z) per marker",
            header.len()
        ));
    }
    let mut names = Vec::new();
    for (m, triple) in header.chunks(3).enumerate() {
        let mut name: Option<&str> = None;
        for (cell, axis) in triple.iter().zip(["_X", "_Y", "_Z"]) {
            match cell.strip_suffix(axis) {
                Some(n) if !n.is_empty() && name.is_none_or(|k| k == n) => name = Some(n),
                _ => {
                    let expected = name.map_or_else(|| "{marker}".to_string(), String::from);
                    return Err(format!(
                        "header cell {cell:?} (marker {}) is not {expected}{axis}",
                        m + 1
                    ));
                }
            }
        }
        names.push(name.unwrap_or_default().to_string());
    }
    Ok(names)
}

/// The filter cut-off every name ends with (`_{cutoff}Hz`), and the names without it; the
/// names unchanged and `None` when they do not all end with the same one.
fn strip_filter(names: Vec<String>) -> (Vec<String>, Option<f64>) {
    let cut = |n: &str| -> Option<(usize, f64)> {
        let at = n.rfind('_')?;
        Some((at, filter_suffix(&n[at..])?))
    };
    let found: Vec<Option<(usize, f64)>> = names.iter().map(|n| cut(n)).collect();
    let Some(Some((_, hz))) = found.first().copied() else {
        return (names, None);
    };
    if found
        .iter()
        .any(|f| f.is_none_or(|(at, h)| at == 0 || h != hz))
    {
        return (names, None);
    }
    let stripped = names
        .iter()
        .zip(&found)
        .map(|(n, f)| n[..f.map_or(n.len(), |f| f.0)].to_string())
        .collect();
    (stripped, Some(hz))
}

/// Reads one XMALab 3D points file (any layout of the module notes).
pub fn read_xmalab_points3d(path: &Path) -> Result<MarkerPoints3d, LoadError> {
    let text = read_capped(path, "3D points")?;
    let bad = |n: usize, what: String| line_error(path, n, what);
    let (header, rows) = split_rows(path, &text)?;
    let mut names: Option<Vec<String>> = None;
    let mut frame_column: Option<bool> = None;
    let mut header_cells: Vec<&str> = Vec::new();
    if let Some((n, row)) = header {
        // A header starts with `Frame` or a name.
        let framed = row[0].eq_ignore_ascii_case("frame");
        let points = if framed { &row[1..] } else { &row[..] };
        names = Some(header_markers(points).map_err(|e| bad(n, e))?);
        frame_column = Some(framed);
        header_cells = points.to_vec();
    }
    let mut points = Vec::new();
    let mut width = None;
    let mut first_frame = None;
    for row in rows {
        let (n, row) = row?;
        // Without a header, a frame column shows as one cell more than 3 per marker.
        let framed = *frame_column.get_or_insert(row.len() % 3 == 1);
        let skip = usize::from(framed);
        let by = if header_cells.is_empty() {
            "the file's first row has"
        } else {
            "the header gives"
        };
        let header_width = names.as_ref().map(|m| skip + 3 * m.len());
        check_width(row.len(), &mut width, header_width, by).map_err(|e| bad(n, e))?;
        let markers = whole_markers(row.len(), skip, 3, || {
            format!(
                "not 3 (x, y, z) per marker{}",
                if framed { " after the frame" } else { "" }
            )
        })
        .map_err(|e| bad(n, e))?;
        if framed {
            let number: usize = row[0].parse().ok().filter(|&f| f >= 1).ok_or_else(|| {
                bad(
                    n,
                    format!("frame {:?} is not a frame number (1, 2, ...)", row[0]),
                )
            })?;
            let first = *first_frame.get_or_insert(number - 1);
            let wanted = first + points.len() + 1;
            if number != wanted {
                return Err(bad(
                    n,
                    format!(
                        "frame {number} where frame {wanted} was due (XMALab writes consecutive frames)"
                    ),
                ));
            }
        }
        names.get_or_insert_with(|| default_names(path, "_points3d", markers));
        let values = &row[skip..];
        let mut frame = Vec::with_capacity(markers);
        for m in 0..markers {
            let mut xyz = [None; 3];
            for (k, slot) in xyz.iter_mut().enumerate() {
                *slot = column_coordinate(values, 3 * m + k, &header_cells, skip)
                    .map_err(|e| bad(n, e))?;
            }
            frame.push(match xyz {
                [Some(x), Some(y), Some(z)] => Some(DVec3::new(x, y, z)),
                _ => None,
            });
        }
        points.push(frame);
    }
    let markers = some_markers(path, names)?;
    if points.is_empty() {
        return Err(LoadError::format(
            path,
            "no rows of points after the header",
        ));
    }
    // A filtered export names its filter in the header, or (headerless) in the file name.
    let (markers, mut filter_hz) = strip_filter(markers);
    if filter_hz.is_none() && header_cells.is_empty() {
        filter_hz = path.file_stem().and_then(|s| {
            let s = s.to_string_lossy();
            let at = s.rfind('_')?;
            s[..at]
                .ends_with("_points3d")
                .then(|| filter_suffix(&s[at..]))
                .flatten()
        });
    }
    Ok(MarkerPoints3d {
        markers,
        first_frame: first_frame.unwrap_or(0),
        filter_hz,
        points,
    })
}

/// Reads several XMALab 3D points files (e.g. one per marker) as one table: the markers of
/// every file, in order; all must cover the same frames and have distinct marker names.
pub fn read_xmalab_points3d_files(paths: &[PathBuf]) -> Result<MarkerPoints3d, LoadError> {
    join_marker_files(paths, "3D points", read_xmalab_points3d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::xmalab_points::MAX_COLUMNS;
    use crate::io::xmalab_points::tests::{assert_refused, write};

    #[test]
    fn one_file_with_header_and_nan_triples() {
        // XMALab's defaults: one file, header, no frame column, every frame.
        let dir = tempfile::tempdir().unwrap();
        let text = "tip_X,tip_Y,tip_Z,marker002_X,marker002_Y,marker002_Z\n\
            10.5,-20.25,300.123456789,NaN,NaN,NaN\n\
            NaN,NaN,NaN,1e-3,2,3\n";
        let path = write(dir.path(), "points3d.csv", text);
        let t = read_xmalab_points3d(&path).unwrap();
        assert_eq!(t.markers, ["tip", "marker002"]);
        assert_eq!((t.frames(), t.first_frame, t.filter_hz), (2, 0, None));
        assert_eq!(t.point(0, 0), Some(DVec3::new(10.5, -20.25, 300.123456789)));
        assert_eq!(t.point(0, 1), None);
        assert_eq!(t.point(1, 0), None);
        assert_eq!(t.point(1, 1), Some(DVec3::new(0.001, 2.0, 3.0)));
        assert_eq!(t.point(2, 1), None);
        assert_eq!(t.marker("marker002"), Some(1));
        // Older XMALab (`save3dPoints(outputfolder, onefile, headerRow)`): ` , ` between
        // cells and the stream's default 6 significant digits.
        let old = write(
            dir.path(),
            "old.csv",
            "tip_X , tip_Y , tip_Z\n123.457 , -0.001 , 45\nNaN , NaN , NaN\n",
        );
        let t = read_xmalab_points3d(&old).unwrap();
        assert_eq!(t.markers, ["tip"]);
        assert_eq!(t.point(0, 0), Some(DVec3::new(123.457, -0.001, 45.0)));
        assert_eq!((t.frames(), t.point(1, 0)), (2, None));
    }

    #[test]
    fn frame_column_subsequence_filter_suffix_and_per_marker_files() {
        let dir = tempfile::tempdir().unwrap();
        // Header, frame column (frames 4..=5 of XMALab, 1-based), filtered at 12.5 Hz.
        let a = write(
            dir.path(),
            "Marker001_bead_points3d_12.5Hz.csv",
            "Frame,bead_12.5Hz_X,bead_12.5Hz_Y,bead_12.5Hz_Z\n4,1,2,3\n5,NaN,NaN,NaN\n",
        );
        // Headerless, frame column, spaces round the commas, name from the file name.
        let b = write(
            dir.path(),
            "Marker002_tip_points3d_12.5Hz.csv",
            "4 , 7 , 8 , 9\n5 , 10 , 11 , 12\n",
        );
        // Headerless, undescribed marker.
        let c = write(
            dir.path(),
            "Marker003__points3d_12.5Hz.csv",
            "4,0,0,0\n5,1,1,1\n",
        );
        let t = read_xmalab_points3d_files(&[a.clone(), b, c]).unwrap();
        assert_eq!(t.markers, ["bead", "tip", "marker003"]);
        assert_eq!((t.first_frame, t.frames(), t.end_frame()), (3, 2, 5));
        assert_eq!(t.filter_hz, Some(12.5));
        assert_eq!(t.point(3, 0), Some(DVec3::new(1.0, 2.0, 3.0)));
        assert_eq!(t.point(4, 0), None);
        assert_eq!(t.point(4, 1), Some(DVec3::new(10.0, 11.0, 12.0)));
        assert_eq!(t.point(2, 1), None);
        assert_eq!(t.point(4, 2), Some(DVec3::ONE));
        // Headerless without a frame column, several markers: numbered names.
        let d = write(dir.path(), "plain.csv", "1,2,3,4,5,6\n");
        let t = read_xmalab_points3d(&d).unwrap();
        assert_eq!(t.markers, ["marker001", "marker002"]);
        assert_eq!(t.point(0, 1), Some(DVec3::new(4.0, 5.0, 6.0)));
        // Files over different frames, or with one marker twice, are not joined.
        let e = write(
            dir.path(),
            "other_frames.csv",
            "Frame,x_X,x_Y,x_Z\n1,1,2,3\n2,1,2,3\n",
        );
        let err = read_xmalab_points3d_files(&[a.clone(), e])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("other_frames.csv") && err.contains("from frame 4"),
            "{err}"
        );
        let err = read_xmalab_points3d_files(&[a.clone(), a])
            .unwrap_err()
            .to_string();
        assert!(err.contains("\"bead\" is also in an earlier file"), "{err}");
    }

    #[test]
    fn bad_files_are_refused_naming_file_line_and_problem() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            (
                "bad_axis.csv",
                "tip_X,tip_Y,tip_W\n1,2,3\n",
                vec!["line 1", "\"tip_W\"", "tip_Z"],
            ),
            (
                "mixed_names.csv",
                "tip_X,tip_Y,tap_Z\n1,2,3\n",
                vec!["line 1", "\"tap_Z\""],
            ),
            (
                "two_d.csv",
                "tip_cam1_X,tip_cam1_Y,tip_cam2_X,tip_cam2_Y\n1,2,3,4\n",
                vec!["line 1", "not 3 (X, Y, Z)"],
            ),
            (
                "bad_number.csv",
                "tip_X,tip_Y,tip_Z\n1,2,3\n1,x2,3\n",
                vec!["line 3", "tip_Y", "\"x2\" is not a number"],
            ),
            ("short_row.csv", "1,2,3\n1,2\n", vec!["line 2", "2 columns"]),
            (
                "long_header_row.csv",
                "tip_X,tip_Y,tip_Z\n1,2,3,4,5,6\n",
                vec!["line 2", "6 columns", "header gives 3"],
            ),
            (
                "odd.csv",
                "1,2,3,4,5\n",
                vec!["line 1", "not 3 (x, y, z) per marker"],
            ),
            ("infinite.csv", "1,2,inf\n", vec!["line 1", "\"inf\""]),
            (
                "bad_frame.csv",
                "Frame,a_X,a_Y,a_Z\n0,1,2,3\n",
                vec!["line 2", "frame \"0\""],
            ),
            (
                "gap.csv",
                "Frame,a_X,a_Y,a_Z\n1,1,2,3\n3,1,2,3\n",
                vec!["line 3", "frame 3 where frame 2"],
            ),
            ("empty.csv", "\n\n", vec!["no marker columns"]),
            ("header_only.csv", "a_X,a_Y,a_Z\n", vec!["no rows"]),
        ];
        assert_refused(dir.path(), &cases, MAX_COLUMNS + 2, read_xmalab_points3d);
        let err = read_xmalab_points3d(&dir.path().join("missing.csv"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing.csv"), "{err}");
    }
}
