//! The two CSV files of a calibration: the object's markers in the lab frame
//! (`name,x_mm,y_mm,z_mm`) and their clicked pixels in one view (`name,u,v`, OpenCV pixels: u
//! the column to the right, v the row down, pixel centres at integers), paired by name.
//!
//! Both files: one marker a line, fields separated by commas, blank lines and lines starting
//! with `#` skipped, the header line as shown first (optional; a first line whose values are
//! not numbers must be that header). Every problem names the file and the line.

use std::collections::HashMap;
use std::path::Path;

use glam::{DVec2, DVec3};

use super::CalibrateError;
use crate::error::LoadError;

/// The header of an object file.
pub const OBJECT_HEADER: [&str; 4] = ["name", "x_mm", "y_mm", "z_mm"];
/// The header of a view (clicks) file.
pub const VIEW_HEADER: [&str; 3] = ["name", "u", "v"];

/// One marker seen in one view: its lab position and its pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct PointPair {
    /// The marker's name (as in both files).
    pub name: String,
    /// Lab position (mm).
    pub lab: DVec3,
    /// Pixel `(u, v)`.
    pub pixel: DVec2,
}

/// One named row of numbers and its 1-based line.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedRow<const N: usize> {
    /// The name (first field).
    pub name: String,
    /// The numbers after it.
    pub values: [f64; N],
    /// Its line in the file (1-based).
    pub line: usize,
}

/// Parses a file of named rows of `N` numbers whose header is `header` (`N + 1` column
/// names); names must be unique and non-empty, numbers finite.
fn parse_named_rows<const N: usize>(
    path: &Path,
    text: &str,
    header: &[&str],
) -> Result<Vec<NamedRow<N>>, LoadError> {
    let mut rows: Vec<NamedRow<N>> = Vec::new();
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut first = true;
    for (i, line) in text.lines().enumerate() {
        let (n, line) = (i + 1, line.trim().trim_start_matches('\u{feff}'));
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let numbers: Option<Vec<f64>> = fields
            .iter()
            .skip(1)
            .map(|f| f.parse::<f64>().ok())
            .collect();
        let is_first = std::mem::take(&mut first);
        if is_first && numbers.is_none() {
            let matches = fields.len() == header.len()
                && fields
                    .iter()
                    .zip(header)
                    .all(|(f, h)| f.eq_ignore_ascii_case(h));
            if matches {
                continue;
            }
            return Err(LoadError::format(
                path,
                format!(
                    "line {n}: expected the header '{}' or a marker, found '{line}'",
                    header.join(",")
                ),
            ));
        }
        if fields.len() != N + 1 {
            return Err(LoadError::format(
                path,
                format!(
                    "line {n}: expected {} fields ({}), found {}",
                    N + 1,
                    header.join(","),
                    fields.len()
                ),
            ));
        }
        let name = fields[0];
        if name.is_empty() {
            return Err(LoadError::format(
                path,
                format!("line {n}: the marker has no name"),
            ));
        }
        let mut values = [0.0; N];
        for ((v, field), column) in values.iter_mut().zip(&fields[1..]).zip(&header[1..]) {
            *v = match field.parse::<f64>() {
                Ok(x) if x.is_finite() => x,
                Ok(_) => {
                    return Err(LoadError::format(
                        path,
                        format!("line {n}: {column} {field} is not a finite number"),
                    ));
                }
                Err(_) => {
                    return Err(LoadError::format(
                        path,
                        format!("line {n}: {column} '{field}' is not a number"),
                    ));
                }
            };
        }
        if let Some(earlier) = seen.insert(name.to_owned(), n) {
            return Err(LoadError::format(
                path,
                format!("line {n}: marker '{name}' is named again (first on line {earlier})"),
            ));
        }
        rows.push(NamedRow {
            name: name.to_owned(),
            values,
            line: n,
        });
    }
    Ok(rows)
}

/// Parses an object file's text (`name,x_mm,y_mm,z_mm`); `path` is for messages.
pub fn parse_object(path: &Path, text: &str) -> Result<Vec<NamedRow<3>>, LoadError> {
    parse_named_rows(path, text, &OBJECT_HEADER)
}

/// Parses a view file's text (`name,u,v`); `path` is for messages.
pub fn parse_view(path: &Path, text: &str) -> Result<Vec<NamedRow<2>>, LoadError> {
    parse_named_rows(path, text, &VIEW_HEADER)
}

/// Pairs the clicks of a view with the object's markers by name, in the view file's order.
/// A click naming no marker is an error; so is a marker left unclicked unless `allow_unseen`
/// (a marker outside the field of view).
pub fn pair_points(
    object_path: &Path,
    object: &[NamedRow<3>],
    view_path: &Path,
    view: &[NamedRow<2>],
    allow_unseen: bool,
) -> Result<Vec<PointPair>, CalibrateError> {
    let markers: HashMap<&str, &NamedRow<3>> =
        object.iter().map(|m| (m.name.as_str(), m)).collect();
    let unknown: Vec<String> = view
        .iter()
        .filter(|c| !markers.contains_key(c.name.as_str()))
        .map(|c| format!("'{}' (line {})", c.name, c.line))
        .collect();
    let names = |list: Vec<String>| list.join(", ");
    if !unknown.is_empty() {
        return Err(CalibrateError::Names(format!(
            "{} names markers that {} does not have: {}",
            view_path.display(),
            object_path.display(),
            names(unknown)
        )));
    }
    if !allow_unseen {
        let clicked: HashMap<&str, ()> = view.iter().map(|c| (c.name.as_str(), ())).collect();
        let unseen: Vec<String> = object
            .iter()
            .filter(|m| !clicked.contains_key(m.name.as_str()))
            .map(|m| format!("'{}' (line {})", m.name, m.line))
            .collect();
        if !unseen.is_empty() {
            return Err(CalibrateError::Names(format!(
                "{} has markers that {} does not click: {} (allow unseen markers to skip them)",
                object_path.display(),
                view_path.display(),
                names(unseen)
            )));
        }
    }
    Ok(view
        .iter()
        .map(|c| PointPair {
            name: c.name.clone(),
            lab: DVec3::from_array(markers[c.name.as_str()].values),
            pixel: DVec2::from_array(c.values),
        })
        .collect())
}

/// Reads both files and pairs them (see [`pair_points`]).
pub fn load_pairs(
    object_path: &Path,
    view_path: &Path,
    allow_unseen: bool,
) -> Result<Vec<PointPair>, CalibrateError> {
    let read = |p: &Path| std::fs::read_to_string(p).map_err(|e| LoadError::read(p, e));
    let object = parse_object(object_path, &read(object_path)?)?;
    let view = parse_view(view_path, &read(view_path)?)?;
    pair_points(object_path, &object, view_path, &view, allow_unseen)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object_err(text: &str) -> String {
        parse_object(Path::new("obj.csv"), text)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn reads_with_or_without_header_and_comments() {
        let text = "# cube\nname,x_mm,y_mm,z_mm\n\nA, 1, 2, 3\nB,4,5,-6.5e1\n";
        let rows = parse_object(Path::new("obj.csv"), text).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].values, [4.0, 5.0, -65.0]);
        assert_eq!(rows[1].line, 5);
        let rows = parse_view(Path::new("v.csv"), "A,10.5,20\n").unwrap();
        assert_eq!(rows[0].values, [10.5, 20.0]);
    }

    #[test]
    fn bad_lines_name_file_and_line() {
        let e = object_err("name,x,y,z\nA,1,2,3\n");
        assert!(e.contains("obj.csv: line 1: expected the header"), "{e}");
        let e = object_err("name,x_mm,y_mm,z_mm\nA,1,2\n");
        assert!(e.contains("line 2: expected 4 fields"), "{e}");
        let e = object_err("A,1,2,3\nB,1,two,3\n");
        assert!(e.contains("line 2: y_mm 'two' is not a number"), "{e}");
        let e = object_err("A,1,2,3\nB,1,NaN,3\n");
        assert!(e.contains("line 2: y_mm NaN is not a finite number"), "{e}");
        let e = object_err("A,1,2,3\n,1,2,3\n");
        assert!(e.contains("line 2: the marker has no name"), "{e}");
        let e = object_err("A,1,2,3\nB,1,2,3\nA,4,5,6\n");
        assert!(
            e.contains("line 3: marker 'A' is named again (first on line 1)"),
            "{e}"
        );
    }

    #[test]
    fn pairs_by_name_and_refuses_strangers() {
        let obj = parse_object(Path::new("o.csv"), "A,1,2,3\nB,4,5,6\nC,7,8,9\n").unwrap();
        let view = parse_view(Path::new("v.csv"), "C,1,1\nA,2,2\n").unwrap();
        let (o, v) = (Path::new("o.csv"), Path::new("v.csv"));
        let e = pair_points(o, &obj, v, &view, false).unwrap_err();
        assert!(e.to_string().contains("'B' (line 2)"), "{e}");
        let pairs = pair_points(o, &obj, v, &view, true).unwrap();
        assert_eq!(pairs[0].name, "C");
        assert_eq!(pairs[0].lab, DVec3::new(7.0, 8.0, 9.0));
        let view = parse_view(v, "D,1,1\n").unwrap();
        let e = pair_points(o, &obj, v, &view, true).unwrap_err();
        assert!(
            e.to_string()
                .contains("v.csv names markers that o.csv does not have: 'D' (line 1)"),
            "{e}"
        );
    }
}
