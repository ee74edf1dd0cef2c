//! XMALab's exported 2D marker tracks (its File > Export 2D Points), read as a per-frame,
//! per-marker, per-camera table of pixels in biplane's convention (`docs/XMALAB.md`).
//!
//! Read from XMALab's source (`XROMMPackages/xmalab`): `Trial::save2dPoints`
//! (`src/core/Trial.cpp`) writes one row per frame of the trial (every frame, first frame
//! first, no frame column), per marker and camera two values `x,y` (12 significant digits),
//! `NaN,NaN` where the marker has no 2D position in that camera; with an optional header
//! `{marker}_cam{n}_X,{marker}_cam{n}_Y` (marker by marker, cameras 1, 2, ... within each;
//! `{marker}` the description, else `marker{NNN}`), optional leading offset columns (a `0`
//! per camera in each row; in the header `cam{j}_offset` per camera, 0-based, glued to the
//! first marker's name without a comma), all markers in one file or one file per marker named
//! `Marker{NNN}_{description}_points2d.csv`, and the coordinates optionally 1-based (`x + 1`,
//! `y + 1`) and optionally with y counted up (`height - y - 1`, applied before the + 1).
//! XMALab's own pixels are OpenCV's, as biplane's [`crate::model::Camera`]: pixel centres at
//! integers, x right, y down. `Trial::load2dPoints` reads the same layout back; like it, a
//! pair with `NaN` in either value is a missing point.
//!
//! The file does not say which options were chosen: the caller gives [`XmaPixels`] (XMALab's
//! defaults: 0-based, y down) and the number of cameras. Distorted (the default) and
//! undistorted exports look alike; biplane's cameras have no lens distortion, so the points
//! must be in the pixels of the images the study's calibration describes.

use std::path::{Path, PathBuf};

use glam::DVec2;

use crate::error::LoadError;

/// Files larger than this (bytes) are refused: a 2D points file of 100 markers, 2 cameras and
/// 100 000 frames is about 0.6 GB.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

/// Rows with more columns than this are refused (1000 markers in 4 cameras).
pub const MAX_COLUMNS: usize = 8192;

/// How XMALab's 2D export wrote the pixels: its `Export2DCount1` and `Export2DYUp` options.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct XmaPixels {
    /// Coordinates count from 1 (`Export2DCount1`); XMALab's default counts from 0.
    pub one_based: bool,
    /// y counts up from the bottom row (`Export2DYUp`: `height - y - 1`); the default is down.
    pub y_up: bool,
}

impl XmaPixels {
    /// The biplane pixel (centres at integers, y down) of XMALab's `(x, y)` in an image
    /// `height` pixels high.
    pub fn to_biplane(self, x: f64, y: f64, height: u32) -> DVec2 {
        let shift = if self.one_based { 1.0 } else { 0.0 };
        let (x, y) = (x - shift, y - shift);
        let y = if self.y_up {
            f64::from(height) - 1.0 - y
        } else {
            y
        };
        DVec2::new(x, y)
    }

    /// XMALab's `(x, y)` of the biplane pixel `p` (the inverse of [`Self::to_biplane`]).
    pub fn from_biplane(self, p: DVec2, height: u32) -> (f64, f64) {
        let y = if self.y_up {
            f64::from(height) - 1.0 - p.y
        } else {
            p.y
        };
        let shift = if self.one_based { 1.0 } else { 0.0 };
        (p.x + shift, y + shift)
    }
}

/// Tracked 2D markers: names and, per frame, per marker, per camera, the pixel (biplane's
/// convention) or `None` where XMALab wrote `NaN`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerTracks {
    /// Marker names, in the file's order.
    pub markers: Vec<String>,
    /// Cameras per marker.
    pub cameras: usize,
    /// `points[frame][marker][camera]`, frames 0-based from the file's first row.
    pub points: Vec<Vec<Vec<Option<DVec2>>>>,
}

impl MarkerTracks {
    /// Frames (rows) in the table.
    pub fn frames(&self) -> usize {
        self.points.len()
    }

    /// The pixel of `marker` (index) in `camera` in `frame`, `None` when missing or outside.
    pub fn point(&self, frame: usize, marker: usize, camera: usize) -> Option<DVec2> {
        *self.points.get(frame)?.get(marker)?.get(camera)?
    }

    /// The index of the marker called `name`.
    pub fn marker(&self, name: &str) -> Option<usize> {
        self.markers.iter().position(|m| m == name)
    }
}

/// The cells of a line, trimmed (XMALab's older exports put spaces around commas).
pub(crate) fn cells(line: &str) -> Vec<&str> {
    line.split(',').map(str::trim).collect()
}

/// A cell as a coordinate: `Some(value)`, `None` for XMALab's `NaN`, or an error text.
pub(crate) fn coordinate(cell: &str) -> Result<Option<f64>, String> {
    if cell.contains("NaN") || cell.eq_ignore_ascii_case("nan") {
        return Ok(None);
    }
    match cell.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(Some(v)),
        _ => Err(format!("{cell:?} is not a number")),
    }
}

/// Whether `cell` reads as a value row's cell (a number or `NaN`).
pub(crate) fn is_value(cell: &str) -> bool {
    coordinate(cell).is_ok()
}

/// Strips XMALab's glued `cam{j}_offset` header prefixes from `cell`; returns the rest and
/// how many there were.
fn strip_offsets(mut cell: &str) -> (&str, usize) {
    let mut count = 0;
    while let Some(rest) = cell.strip_prefix("cam") {
        let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
        match rest[digits..].strip_prefix("_offset") {
            Some(after) if digits > 0 => {
                cell = after;
                count += 1;
            }
            _ => break,
        }
    }
    (cell, count)
}

/// The marker names of a header (offset prefixes already stripped from the first cell):
/// `{marker}_cam{n}_X,{marker}_cam{n}_Y` for cameras 1..=`cameras` of each marker in turn.
fn header_markers(header: &[&str], cameras: usize) -> Result<Vec<String>, String> {
    // Cameras per marker, as the first marker's columns say.
    let name_of = |cell: &str, axis: &str| -> Option<(String, usize)> {
        let stem = cell.strip_suffix(axis)?;
        let at = stem.rfind("_cam")?;
        let n: usize = stem[at + 4..].parse().ok()?;
        Some((stem[..at].to_string(), n))
    };
    let first = header
        .first()
        .and_then(|c| name_of(c, "_X"))
        .ok_or_else(|| {
            format!(
                "header cell {:?} is not a {{marker}}_cam1_X column",
                header.first().copied().unwrap_or("")
            )
        })?
        .0;
    let found = header
        .chunks(2)
        .take_while(|pair| {
            pair.first().and_then(|c| name_of(c, "_X")).map(|n| n.0) == Some(first.clone())
        })
        .count();
    if found != cameras {
        return Err(format!(
            "marker {first:?} has {found} camera(s) in the header, the study has {cameras} views"
        ));
    }
    if !header.len().is_multiple_of(2 * cameras) {
        return Err(format!(
            "{} point columns, not 2 per camera ({cameras}) per marker",
            header.len()
        ));
    }
    let mut names = Vec::new();
    for (m, block) in header.chunks(2 * cameras).enumerate() {
        let mut name = None;
        for (c, pair) in block.chunks(2).enumerate() {
            for (cell, axis) in pair.iter().zip(["_X", "_Y"]) {
                let expected = c + 1;
                match name_of(cell, axis) {
                    Some((n, cam)) if cam == expected && name.as_ref().is_none_or(|k| *k == n) => {
                        name = Some(n);
                    }
                    _ => {
                        return Err(format!(
                            "header cell {:?} (marker {}, camera {expected}) is not {{marker}}_cam{expected}{axis}",
                            cell,
                            m + 1
                        ));
                    }
                }
            }
        }
        names.push(name.unwrap_or_default());
    }
    Ok(names)
}

/// The text of `path` (a `what` file), refused past [`MAX_FILE_BYTES`].
pub(crate) fn read_capped(path: &Path, what: &str) -> Result<String, LoadError> {
    let size = std::fs::metadata(path)
        .map_err(|e| LoadError::read(path, e))?
        .len();
    if size > MAX_FILE_BYTES {
        return Err(LoadError::format(
            path,
            format!("{size} bytes, more than the {MAX_FILE_BYTES} a {what} file may have"),
        ));
    }
    std::fs::read_to_string(path).map_err(|e| LoadError::read(path, e))
}

/// The error for line `n` (0-based) of `path`: `line {n + 1}: {what}`.
pub(crate) fn line_error(path: &Path, n: usize, what: String) -> LoadError {
    LoadError::format(path, format!("line {}: {what}", n + 1))
}

/// The cells of line `n` (0-based) of `path`, refused past [`MAX_COLUMNS`].
fn row_cells<'a>(path: &Path, n: usize, line: &'a str) -> Result<Vec<&'a str>, LoadError> {
    let row = cells(line);
    if row.len() > MAX_COLUMNS {
        return Err(line_error(
            path,
            n,
            format!("{} columns, more than {MAX_COLUMNS}", row.len()),
        ));
    }
    Ok(row)
}

/// A row of a file: its line number (0-based) and its cells.
pub(crate) type Row<'a> = (usize, Vec<&'a str>);

/// A file's header row (its line number, 0-based, and cells), if it has one, and its value
/// rows: the non-empty lines of `text` (the text of `path`) as cells, each refused past
/// [`MAX_COLUMNS`]. A header starts with a name, a value row with a number or NaN
/// ([`is_value`]).
pub(crate) fn split_rows<'a>(
    path: &'a Path,
    text: &'a str,
) -> Result<
    (
        Option<Row<'a>>,
        impl Iterator<Item = Result<Row<'a>, LoadError>> + 'a,
    ),
    LoadError,
> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .peekable();
    let mut header = None;
    if let Some(&(n, first)) = lines.peek() {
        let row = row_cells(path, n, first)?;
        if !is_value(row[0]) {
            header = Some((n, row));
            lines.next();
        }
    }
    let rows = lines.map(move |(n, line)| Ok((n, row_cells(path, n, line)?)));
    Ok((header, rows))
}

/// Checks that a value row of `len` cells is as wide as the file's first value row (or, when
/// `header_width` is given, as the header says), fixing `width` on the first row; `by` says
/// what fixed it (`the file's first row has`, `the header gives`).
pub(crate) fn check_width(
    len: usize,
    width: &mut Option<usize>,
    header_width: Option<usize>,
    by: &str,
) -> Result<(), String> {
    let expected = *width.get_or_insert(header_width.unwrap_or(len));
    if len != expected {
        return Err(format!("{len} columns, {by} {expected}"));
    }
    Ok(())
}

/// The markers in a value row of `len` cells: `skip` leading cells, then `per_marker` cells
/// per marker; an error (`{len} columns, ` and what `uneven` says) when they are not whole
/// markers.
pub(crate) fn whole_markers(
    len: usize,
    skip: usize,
    per_marker: usize,
    uneven: impl FnOnce() -> String,
) -> Result<usize, String> {
    if len <= skip || !(len - skip).is_multiple_of(per_marker) {
        return Err(format!("{len} columns, {}", uneven()));
    }
    Ok((len - skip) / per_marker)
}

/// The names of a headerless file's `markers` markers: for a lone marker, the name in a file
/// name of XMALab's one file per marker (`kind` as for [`marker_from_file_name`]), else
/// `marker001`, `marker002`, ...
pub(crate) fn default_names(path: &Path, kind: &str, markers: usize) -> Vec<String> {
    match marker_from_file_name(path, kind) {
        Some(name) if markers == 1 => vec![name],
        _ => (1..=markers).map(|m| format!("marker{m:03}")).collect(),
    }
}

/// The coordinate in point cell `at` of `values` (a value row after its `skip` leading
/// cells); an error naming the column by its `header` cell, else by number.
pub(crate) fn column_coordinate(
    values: &[&str],
    at: usize,
    header: &[&str],
    skip: usize,
) -> Result<Option<f64>, String> {
    coordinate(values[at]).map_err(|e| {
        let column = header
            .get(at)
            .map_or_else(|| format!("column {}", skip + at + 1), |h| h.to_string());
        format!("{column}: {e}")
    })
}

/// The marker names a file gave, refused when there are none.
pub(crate) fn some_markers(
    path: &Path,
    names: Option<Vec<String>>,
) -> Result<Vec<String>, LoadError> {
    let markers = names.unwrap_or_default();
    if markers.is_empty() {
        return Err(LoadError::format(path, "no marker columns"));
    }
    Ok(markers)
}

/// The cut-off of XMALab's filter suffix `_{frequency}Hz` (what its 3D export appends to
/// marker names and file names of filtered points), `None` when `s` is not one.
pub(crate) fn filter_suffix(s: &str) -> Option<f64> {
    let hz: f64 = s.strip_prefix('_')?.strip_suffix("Hz")?.parse().ok()?;
    (hz.is_finite() && hz > 0.0).then_some(hz)
}

/// A table of markers read from one file: what [`join_marker_files`] needs to put the
/// tables of several files (XMALab's one file per marker) side by side.
pub(crate) trait MarkerTable: Sized {
    /// The markers' names, in the file's order.
    fn names(&self) -> &[String];
    /// The frames the rows are: first (0-based) and count.
    fn frame_span(&self) -> (usize, usize);
    /// Appends `other`'s markers (same frames, new names) to every row.
    fn append(&mut self, other: Self);
}

/// Reads every file of `paths` with `read` and joins their markers, in order: all must cover
/// the same frames and have distinct marker names. `what` names the kind of file.
pub(crate) fn join_marker_files<T: MarkerTable>(
    paths: &[PathBuf],
    what: &str,
    mut read: impl FnMut(&Path) -> Result<T, LoadError>,
) -> Result<T, LoadError> {
    let mut all: Option<T> = None;
    for path in paths {
        let next = read(path)?;
        let Some(table) = all.as_mut() else {
            all = Some(next);
            continue;
        };
        let (span, first) = (next.frame_span(), table.frame_span());
        if span != first {
            let show = |(from, n): (usize, usize)| {
                if from == 0 {
                    format!("{n} frames")
                } else {
                    format!("{n} frames from frame {}", from + 1)
                }
            };
            return Err(LoadError::format(
                path,
                format!(
                    "{}, but {} has {}",
                    show(span),
                    paths[0].display(),
                    show(first)
                ),
            ));
        }
        if let Some(twice) = next.names().iter().find(|m| table.names().contains(m)) {
            return Err(LoadError::format(
                path,
                format!("marker {twice:?} is also in an earlier file"),
            ));
        }
        table.append(next);
    }
    all.ok_or_else(|| LoadError::format(PathBuf::new(), format!("no {what} file given")))
}

/// The marker name of a file written one marker per file, the file stem ending in `kind`
/// (`Marker002_tip_points2d.csv` -> `tip` for `_points2d`; `Marker002__points2d.csv` ->
/// `marker002`, as XMALab names undescribed markers). The 3D export may add a filter
/// suffix after `kind` (`_points3d_10Hz`); it is dropped.
pub(crate) fn marker_from_file_name(path: &Path, kind: &str) -> Option<String> {
    let stem = path.file_stem()?.to_string_lossy().into_owned();
    let rest = stem.strip_prefix("Marker")?;
    let number = rest
        .get(..3)
        .filter(|n| n.bytes().all(|b| b.is_ascii_digit()))?;
    let rest = rest.get(3..)?.strip_prefix('_')?;
    let name = match rest.rfind(kind) {
        Some(at)
            if rest[at + kind.len()..].is_empty()
                || filter_suffix(&rest[at + kind.len()..]).is_some() =>
        {
            &rest[..at]
        }
        _ => return None,
    };
    Some(if name.is_empty() {
        format!("marker{number}")
    } else {
        name.to_string()
    })
}

/// Reads one XMALab 2D points file (any layout of the module notes) with `heights.len()`
/// cameras, camera `c` being `heights[c]` pixels high, its pixels converted from `pixels` to
/// biplane's convention.
pub fn read_xmalab_points(
    path: &Path,
    heights: &[u32],
    pixels: XmaPixels,
) -> Result<MarkerTracks, LoadError> {
    let cameras = heights.len();
    if cameras == 0 {
        return Err(LoadError::format(path, "no cameras to read the points for"));
    }
    let text = read_capped(path, "2D points")?;
    let bad = |n: usize, what: String| line_error(path, n, what);
    let (header, rows) = split_rows(path, &text)?;
    let mut names: Option<Vec<String>> = None;
    let mut offsets: Option<usize> = None;
    let mut header_cells: Vec<&str> = Vec::new();
    if let Some((n, mut row)) = header {
        let (rest, k) = strip_offsets(row[0]);
        row[0] = rest;
        names = Some(header_markers(&row, cameras).map_err(|e| bad(n, e))?);
        offsets = Some(k);
        header_cells = row;
    }
    let mut points = Vec::new();
    let mut width = None;
    for row in rows {
        let (n, row) = row?;
        let skip = *offsets.get_or_insert_with(|| {
            // Without a header, a leading 0 per camera shows as `cameras` extra columns.
            if row.len() % (2 * cameras) == cameras && row.len() > cameras {
                cameras
            } else {
                0
            }
        });
        let header_width = names.as_ref().map(|m| skip + 2 * cameras * m.len());
        check_width(
            row.len(),
            &mut width,
            header_width,
            "the file's first row has",
        )
        .map_err(|e| bad(n, e))?;
        let markers = whole_markers(row.len(), skip, 2 * cameras, || {
            format!("not 2 per camera ({cameras}) per marker")
        })
        .map_err(|e| bad(n, e))?;
        names.get_or_insert_with(|| default_names(path, "_points2d", markers));
        let values = &row[skip..];
        let mut frame = Vec::with_capacity(markers);
        for m in 0..markers {
            let mut cams = Vec::with_capacity(cameras);
            for (c, &height) in heights.iter().enumerate() {
                let at = 2 * (m * cameras + c);
                let x =
                    column_coordinate(values, at, &header_cells, skip).map_err(|e| bad(n, e))?;
                let y = column_coordinate(values, at + 1, &header_cells, skip)
                    .map_err(|e| bad(n, e))?;
                cams.push(match (x, y) {
                    (Some(x), Some(y)) => Some(pixels.to_biplane(x, y, height)),
                    _ => None,
                });
            }
            frame.push(cams);
        }
        points.push(frame);
    }
    let markers = some_markers(path, names)?;
    Ok(MarkerTracks {
        markers,
        cameras,
        points,
    })
}

impl MarkerTable for MarkerTracks {
    fn names(&self) -> &[String] {
        &self.markers
    }

    fn frame_span(&self) -> (usize, usize) {
        (0, self.frames())
    }

    fn append(&mut self, other: Self) {
        self.markers.extend(other.markers);
        for (row, more) in self.points.iter_mut().zip(other.points) {
            row.extend(more);
        }
    }
}

/// Reads several XMALab 2D points files (e.g. one per marker) as one table: the markers of
/// every file, in order; all must have the same frame count and distinct marker names.
pub fn read_xmalab_points_files(
    paths: &[PathBuf],
    heights: &[u32],
    pixels: XmaPixels,
) -> Result<MarkerTracks, LoadError> {
    join_marker_files(paths, "2D points", |path| {
        read_xmalab_points(path, heights, pixels)
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    const HEIGHTS: [u32; 2] = [512, 480];

    /// Writes `text` to the file `name` in `dir`; returns its path.
    pub(crate) fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    /// Writes each `(name, text, wanted)` of `cases` to `dir` and checks that `read` refuses
    /// it with an error naming the file and holding every text of `wanted`; then the same for
    /// `wide.csv`, one row of `columns` cells, refused as more than [`MAX_COLUMNS`].
    pub(crate) fn assert_refused<T: std::fmt::Debug>(
        dir: &Path,
        cases: &[(&str, &str, Vec<&str>)],
        columns: usize,
        read: impl Fn(&Path) -> Result<T, LoadError>,
    ) {
        let wide = format!("{}\n", vec!["1"; columns].join(","));
        let wide = [("wide.csv", wide.as_str(), vec!["more than"])];
        for (name, text, wanted) in cases.iter().chain(&wide) {
            let path = write(dir, name, text);
            let err = read(&path).unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
            for w in wanted {
                assert!(err.contains(w), "{name}: {err} lacks {w}");
            }
        }
    }

    #[test]
    fn one_file_with_header_and_nan_cells() {
        let dir = tempfile::tempdir().unwrap();
        let text = "tip_cam1_X,tip_cam1_Y,tip_cam2_X,tip_cam2_Y,marker002_cam1_X,marker002_cam1_Y,marker002_cam2_X,marker002_cam2_Y\n\
            10.5,20.25,30,40,NaN,NaN,1,2\n\
            NaN,NaN,NaN,NaN,5,6,7,8\n";
        let path = write(dir.path(), "points.csv", text);
        let t = read_xmalab_points(&path, &HEIGHTS, XmaPixels::default()).unwrap();
        assert_eq!(t.markers, ["tip", "marker002"]);
        assert_eq!((t.frames(), t.cameras), (2, 2));
        assert_eq!(t.point(0, 0, 0), Some(DVec2::new(10.5, 20.25)));
        assert_eq!(t.point(0, 0, 1), Some(DVec2::new(30.0, 40.0)));
        assert_eq!(t.point(0, 1, 0), None);
        assert_eq!(t.point(0, 1, 1), Some(DVec2::new(1.0, 2.0)));
        assert_eq!(t.point(1, 0, 0), None);
        assert_eq!(t.point(1, 1, 1), Some(DVec2::new(7.0, 8.0)));
    }

    #[test]
    fn one_based_y_up_offset_columns_and_per_marker_files() {
        let dir = tempfile::tempdir().unwrap();
        let pixels = XmaPixels {
            one_based: true,
            y_up: true,
        };
        // XMALab writes y as height - y - 1, then adds 1 to both.
        let truth = [DVec2::new(100.25, 7.5), DVec2::new(3.0, 470.0)];
        let (x0, y0) = pixels.from_biplane(truth[0], HEIGHTS[0]);
        let (x1, y1) = pixels.from_biplane(truth[1], HEIGHTS[1]);
        assert_eq!((x0, y0), (101.25, 512.0 - 7.5));
        let text = format!(
            "cam0_offsetcam1_offsetbead_cam1_X,bead_cam1_Y,bead_cam2_X,bead_cam2_Y\n0,0,{x0},{y0},{x1},{y1}\n"
        );
        let a = write(dir.path(), "Marker001_bead_points2d.csv", &text);
        // Headerless, offset columns, undescribed marker named after the file.
        let b = write(
            dir.path(),
            "Marker002__points2d.csv",
            &format!("0 , 0 , NaN , NaN , {x1} , {y1}\n"),
        );
        let t = read_xmalab_points_files(&[a, b], &HEIGHTS, pixels).unwrap();
        assert_eq!(t.markers, ["bead", "marker002"]);
        for (c, p) in truth.iter().enumerate() {
            let got = t.point(0, 0, c).unwrap();
            assert!((got - *p).length() < 1e-12, "{got} vs {p}");
        }
        assert_eq!(t.point(0, 1, 0), None);
        assert!((t.point(0, 1, 1).unwrap() - truth[1]).length() < 1e-12);
    }

    #[test]
    fn bad_files_are_refused_naming_file_line_and_problem() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            (
                "bad_header.csv",
                "tip_cam1_X,tip_cam1_Y,tip_cam2_X,tip_cam2_Z\n1,2,3,4\n",
                vec!["line 1", "tip_cam2_Z"],
            ),
            (
                "one_camera.csv",
                "tip_cam1_X,tip_cam1_Y\n1,2\n",
                vec!["1 camera(s)", "2 views"],
            ),
            (
                "bad_number.csv",
                "tip_cam1_X,tip_cam1_Y,tip_cam2_X,tip_cam2_Y\n1,2,3,4\n1,2,x3,4\n",
                vec!["line 3", "tip_cam2_X", "\"x3\" is not a number"],
            ),
            (
                "short_row.csv",
                "1,2,3,4\n1,2,3\n",
                vec!["line 2", "3 columns"],
            ),
            ("odd.csv", "1,2,3\n", vec!["line 1", "not 2 per camera"]),
            ("infinite.csv", "1,2,3,inf\n", vec!["line 1", "\"inf\""]),
        ];
        assert_refused(dir.path(), &cases, MAX_COLUMNS + 4, |path| {
            read_xmalab_points(path, &HEIGHTS, XmaPixels::default())
        });
    }
}
