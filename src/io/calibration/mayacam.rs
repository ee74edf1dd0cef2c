//! Autoscoper's MayaCam camera files, as its `Camera::loadMayaCam1` / `loadMayaCam2` read them
//! and XMALab writes them.
//!
//! **MayaCam 2.0** (text, labelled blocks separated by blank lines): `image size` (one line
//! `width,height`; Autoscoper's documentation says "height,width", but its loader pairs the
//! first number with `cx` and XMALab writes the width first), `camera matrix` (3 lines of 3),
//! `rotation` (3 lines of 3), `translation` (3 lines of 1) and optionally XMALab's
//! `undistortion` (accepted only when all zero). The numbers are OpenCV's own `K`, `R` and `t`
//! (lab -> camera, u right, v down) and become the [`Camera`] unchanged; Autoscoper flips them
//! into its OpenGL camera (`R` rows 2 and 3 negated, `cy -> (H - 1) - cy`) and back, which is
//! the same camera. Verified on real beads, see `docs/CALIBRATION.md`.
//!
//! **MayaCam 1.0** (CSV, 5 lines of 3): camera centre (lab mm); rotations `rx, ry, rz` about
//! the camera's own axes in degrees, applied z, then y, then x (Maya camera -> lab
//! `M = Rz Ry Rx`, Maya camera looking down -z with y up); image plane position (ignored, as
//! Autoscoper recomputes it); `u0, v0, z` (1-based principal point with v0 counted from the
//! bottom, `z = -focal` in pixels); `scale, width, height` (scale ignored; a zero size means
//! the given image size, else Autoscoper's default 1024). Conversion:
//! `R = diag(1, -1, -1) M^T`, `t = -R c`, `fx = fy = -z`, `cx = u0 - 1`, `cy = height - v0`.

use std::path::Path;

use glam::{DMat3, DVec3};

use super::{numeric_table, parse_numbers};
use crate::error::LoadError;
use crate::model::Camera;

/// The label of MayaCam 2.0's first block, which also identifies the format.
pub(super) const IMAGE_SIZE: &str = "image size";
const CAMERA_MATRIX: &str = "camera matrix";
const ROTATION: &str = "rotation";
const TRANSLATION: &str = "translation";
const UNDISTORTION: &str = "undistortion";
const LABELS: [&str; 5] = [
    IMAGE_SIZE,
    CAMERA_MATRIX,
    ROTATION,
    TRANSLATION,
    UNDISTORTION,
];

/// Autoscoper's image size for MayaCam 1.0 files that give none.
const DEFAULT_SIZE: u32 = 1024;

/// One labelled block: the label's line number and the numeric lines below it.
struct Block {
    label: &'static str,
    line: usize,
    rows: Vec<(usize, Vec<f64>)>,
}

/// Splits MayaCam 2.0 text into its labelled blocks.
fn blocks(path: &Path, text: &str) -> Result<Vec<Block>, LoadError> {
    let mut blocks: Vec<Block> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let (n, line) = (i + 1, line.trim());
        if line.is_empty() {
            continue;
        }
        if let Some(label) = LABELS.iter().find(|l| line.eq_ignore_ascii_case(l)) {
            if blocks.iter().any(|b| b.label == *label) {
                return Err(LoadError::format(
                    path,
                    format!("line {n}: second '{label}' block"),
                ));
            }
            blocks.push(Block {
                label,
                line: n,
                rows: Vec::new(),
            });
            continue;
        }
        let numbers = parse_numbers(path, n, line)?;
        match blocks.last_mut() {
            Some(block) => block.rows.push((n, numbers)),
            None => {
                return Err(LoadError::format(
                    path,
                    format!("line {n}: numbers before any block label"),
                ));
            }
        }
    }
    Ok(blocks)
}

/// The `rows x cols` numbers of block `label`, checked for shape.
fn block<const R: usize, const C: usize>(
    path: &Path,
    blocks: &[Block],
    label: &str,
) -> Result<[[f64; C]; R], LoadError> {
    let block = blocks
        .iter()
        .find(|b| b.label == label)
        .ok_or_else(|| LoadError::format(path, format!("missing block '{label}'")))?;
    if block.rows.len() != R {
        return Err(LoadError::format(
            path,
            format!(
                "block '{label}' (line {}): expected {R} lines of {C} numbers, found {} lines",
                block.line,
                block.rows.len()
            ),
        ));
    }
    let mut out = [[0.0; C]; R];
    for (row, (n, numbers)) in out.iter_mut().zip(&block.rows) {
        *row = <[f64; C]>::try_from(numbers.as_slice()).map_err(|_| {
            LoadError::format(
                path,
                format!(
                    "block '{label}', line {n}: expected {C} numbers, found {}",
                    numbers.len()
                ),
            )
        })?;
    }
    Ok(out)
}

/// A pixel count written as a number: a whole number in 1..=65536.
fn pixels(path: &Path, what: &str, v: f64) -> Result<u32, LoadError> {
    if v.fract() == 0.0 && (1.0..=65_536.0).contains(&v) {
        // Exact: a whole number within u32 range.
        Ok(v as u32)
    } else {
        Err(LoadError::format(
            path,
            format!("{what} {v} is not a positive whole number of pixels"),
        ))
    }
}

/// Checks a size read from the file against the size of the images, when given.
fn check_size(path: &Path, file: (u32, u32), images: Option<(u32, u32)>) -> Result<(), LoadError> {
    match images {
        Some(images) if images != file => Err(LoadError::format(
            path,
            format!(
                "the calibration is for {}x{} images but the images are {}x{} (width x height)",
                file.0, file.1, images.0, images.1
            ),
        )),
        _ => Ok(()),
    }
}

/// A row-major 3x3 matrix as a [`DMat3`].
fn from_rows(rows: &[[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(rows).transpose()
}

/// Builds the camera and checks what [`Camera::new`] does not: positive focal lengths.
fn camera(
    path: &Path,
    k: DMat3,
    r: DMat3,
    t: DVec3,
    size: (u32, u32),
) -> Result<Camera, LoadError> {
    let cam = Camera::new(k, r, t, size.0, size.1).map_err(|e| LoadError::geometry(path, e))?;
    let f = cam.focal_px();
    if f.x <= 0.0 || f.y <= 0.0 {
        return Err(LoadError::format(
            path,
            format!("focal lengths {} and {} pixels must be positive", f.x, f.y),
        ));
    }
    Ok(cam)
}

/// `camera` as MayaCam 2.0 text, the layout [`parse_mayacam2`] reads and XMALab writes
/// (`image size` width first, then `camera matrix`, `rotation`, `translation`; OpenCV's own
/// `K`, `R`, `t`, a skew `K[0][1]` included as found). Numbers in Rust's shortest form that
/// reads back to the same `f64`.
pub fn format_mayacam2(camera: &Camera) -> String {
    let rows = |m: DMat3| -> String {
        (0..3)
            .map(|i| {
                let r = m.row(i);
                format!("{},{},{}\n", r.x, r.y, r.z)
            })
            .collect()
    };
    let t = camera.t;
    format!(
        "{IMAGE_SIZE}\n{},{}\n\n{CAMERA_MATRIX}\n{}\n{ROTATION}\n{}\n{TRANSLATION}\n{}\n{}\n{}\n",
        camera.width,
        camera.height,
        rows(camera.k),
        rows(camera.r),
        t.x,
        t.y,
        t.z
    )
}

/// Parses MayaCam 2.0 text; `image_size` `(width, height)`, when given, must match the file's.
pub(super) fn parse_mayacam2(
    path: &Path,
    text: &str,
    image_size: Option<(u32, u32)>,
) -> Result<Camera, LoadError> {
    let blocks = blocks(path, text)?;
    let [[w, h]] = block::<1, 2>(path, &blocks, IMAGE_SIZE)?;
    let size = (
        pixels(path, "image width", w)?,
        pixels(path, "image height", h)?,
    );
    check_size(path, size, image_size)?;
    let k = block::<3, 3>(path, &blocks, CAMERA_MATRIX)?;
    if k[1][0] != 0.0 || k[2][0] != 0.0 || k[2][1] != 0.0 || k[2][2] != 1.0 {
        return Err(LoadError::format(
            path,
            "the camera matrix must be upper triangular with last row 0,0,1",
        ));
    }
    let r = block::<3, 3>(path, &blocks, ROTATION)?;
    let [[tx], [ty], [tz]] = block::<3, 1>(path, &blocks, TRANSLATION)?;
    if let Some(b) = blocks.iter().find(|b| b.label == UNDISTORTION)
        && b.rows.iter().flat_map(|(_, r)| r).any(|&v| v != 0.0)
    {
        return Err(LoadError::format(
            path,
            format!(
                "line {}: lens distortion is not supported; undistort the images and drop the block",
                b.line
            ),
        ));
    }
    camera(
        path,
        from_rows(&k),
        from_rows(&r),
        DVec3::new(tx, ty, tz),
        size,
    )
}

/// Parses MayaCam 1.0 text; `image_size` `(width, height)`, when given, must match the file's
/// (and stands in for a zero size in the file).
pub(super) fn parse_mayacam1(
    path: &Path,
    text: &str,
    image_size: Option<(u32, u32)>,
) -> Result<Camera, LoadError> {
    let table = numeric_table(path, text)?;
    if table.len() != 5 {
        return Err(LoadError::format(
            path,
            format!(
                "MayaCam 1.0 needs 5 lines of 3 numbers, found {} lines",
                table.len()
            ),
        ));
    }
    let mut lines = [[0.0; 3]; 5];
    for (line, (n, numbers)) in lines.iter_mut().zip(&table) {
        *line = <[f64; 3]>::try_from(numbers.as_slice()).map_err(|_| {
            LoadError::format(
                path,
                format!("line {n}: expected 3 numbers, found {}", numbers.len()),
            )
        })?;
    }
    let [centre, [rx, ry, rz], _plane, [u0, v0, z], [_scale, w, h]] = lines;
    let size = if w == 0.0 && h == 0.0 {
        image_size.unwrap_or((DEFAULT_SIZE, DEFAULT_SIZE))
    } else {
        let size = (
            pixels(path, "image width", w)?,
            pixels(path, "image height", h)?,
        );
        check_size(path, size, image_size)?;
        size
    };
    // Maya camera -> lab: intrinsic rotations z, then y, then x (Autoscoper's from_xyzypr).
    let maya = DMat3::from_rotation_z(rz.to_radians())
        * DMat3::from_rotation_y(ry.to_radians())
        * DMat3::from_rotation_x(rx.to_radians());
    // The Maya camera's y is up and it looks down -z; OpenCV's y is down and it looks down +z.
    let r = DMat3::from_diagonal(DVec3::new(1.0, -1.0, -1.0)) * maya.transpose();
    let t = -(r * DVec3::from_array(centre));
    let f = -z;
    let k = DMat3::from_cols(
        DVec3::new(f, 0.0, 0.0),
        DVec3::new(0.0, f, 0.0),
        DVec3::new(u0 - 1.0, f64::from(size.1) - v0, 1.0),
    );
    camera(path, k, r, t, size)
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::io::calibration::projection::tests::{assert_same, camera as oblique_camera};

    /// XMALab's MayaCam 1.0 export (`Camera::getMayaCam`), for a camera with `fx = fy`.
    fn to_mayacam1(cam: &Camera) -> String {
        let flip = DMat3::from_diagonal(DVec3::new(-1.0, 1.0, -1.0));
        let m = (flip * cam.r).transpose();
        let centre = -(m * (flip * cam.t));
        let e = |r: usize, c: usize| m.col(c)[r];
        let rx = (-e(2, 1)).atan2(e(2, 2)).to_degrees();
        let ry = e(2, 0).atan2(e(2, 1).hypot(e(2, 2))).to_degrees();
        let rz = (-e(1, 0)).atan2(-e(0, 0)).to_degrees();
        let pp = cam.principal_point();
        let cy_up = f64::from(cam.height - 1) - pp.y;
        let f = cam.focal_px().x;
        format!(
            "{:.17e},{:.17e},{:.17e}\n{rx:.17e},{ry:.17e},{rz:.17e}\n0.1,0.2,-600\n{:.17e},{:.17e},{:.17e}\n0.1,{},{}\n",
            centre.x,
            centre.y,
            centre.z,
            pp.x + 1.0,
            cy_up + 1.0,
            -f,
            cam.width,
            cam.height
        )
    }

    #[test]
    fn xmalab_mayacam1_export_round_trips() {
        let mut cam = oblique_camera();
        cam.k.y_axis = DVec3::new(0.0, cam.k.x_axis.x, 0.0); // MayaCam 1.0 has one focal length, no skew
        let text = to_mayacam1(&cam);
        let loaded =
            parse_mayacam1(Path::new("c.csv"), &text, Some((cam.width, cam.height))).unwrap();
        assert_same(&loaded, &cam);
    }

    #[test]
    fn mayacam1_axes_by_hand() {
        // No rotation: the Maya camera at z = 1000 looks down -z at the origin, x right, y up.
        let text = "0,0,1000\n0,0,0\n0,0,-100\n513,513,-1000\n0.1,1024,1024\n";
        let cam = parse_mayacam1(Path::new("c.csv"), text, None).unwrap();
        assert!((cam.center() - DVec3::new(0.0, 0.0, 1000.0)).length() < 1e-12);
        assert!((cam.axis() - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-12);
        let at = |x: f64, y: f64| cam.project(DVec3::new(x, y, 0.0)).unwrap();
        assert!((at(0.0, 0.0) - DVec2::new(512.0, 511.0)).length() < 1e-9);
        // Lab +x is image right, lab +y (Maya up) is image up (smaller v); 1 mm = 1 px here.
        assert!((at(10.0, 20.0) - DVec2::new(522.0, 491.0)).length() < 1e-9);
        // Yaw 90 degrees turns the camera's right (x) axis onto lab +y.
        let text = "0,0,1000\n0,0,90\n0,0,-100\n513,513,-1000\n0.1,1024,1024\n";
        let cam = parse_mayacam1(Path::new("c.csv"), text, None).unwrap();
        assert!((cam.r.row(0) - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn mayacam1_documented_example() {
        // Autoscoper's camera-calibration.md example.
        let text = "-737.5,-514.9,94.3\n89.7,-2.0,-55.2\n3.9,4.1,-632.5\n840.2,839.2,-6325.8\n0.1,1760,1760\n";
        let cam = parse_mayacam1(Path::new("c.csv"), text, None).unwrap();
        assert!((cam.center() - DVec3::new(-737.5, -514.9, 94.3)).length() < 1e-9);
        assert!((cam.principal_point() - DVec2::new(839.2, 1760.0 - 839.2)).length() < 1e-9);
        assert!((cam.focal_px() - DVec2::splat(6325.8)).length() < 1e-9);
        // The camera looks roughly at the lab origin (~900 mm away), as the trial needs.
        let to_origin = (-cam.center()).normalize();
        assert!(
            cam.axis().dot(to_origin) > 0.99,
            "{}",
            cam.axis().dot(to_origin)
        );
    }

    #[test]
    fn mayacam1_zero_size_uses_images_or_default() {
        let text = "0,0,1000\n0,0,0\n0,0,-100\n513,513,-1000\n0.1,0,0\n";
        let cam = parse_mayacam1(Path::new("c.csv"), text, None).unwrap();
        assert_eq!((cam.width, cam.height), (1024, 1024));
        let cam = parse_mayacam1(Path::new("c.csv"), text, Some((800, 600))).unwrap();
        assert_eq!((cam.width, cam.height), (800, 600));
        assert!((cam.principal_point().y - (600.0 - 513.0)).abs() < 1e-12);
    }

    #[test]
    fn mayacam2_is_opencv_unchanged() {
        let cam = oblique_camera();
        let rows = |m: DMat3| -> String {
            (0..3)
                .map(|i| {
                    let r = m.row(i);
                    format!("{:.17e},{:.17e},{:.17e}\n", r.x, r.y, r.z)
                })
                .collect()
        };
        let mut k = cam.k;
        k.y_axis.x = 0.0; // MayaCam 2.0 files carry no skew in practice; keep the test honest
        let text = format!(
            "image size\n{},{}\n\ncamera matrix\n{}\nrotation\n{}\ntranslation\n{:.17e}\n{:.17e}\n{:.17e}\n\nundistortion\n0,0,0,0,0,0,0,0\n",
            cam.width,
            cam.height,
            rows(k),
            rows(cam.r),
            cam.t.x,
            cam.t.y,
            cam.t.z
        );
        let loaded = parse_mayacam2(Path::new("m.txt"), &text, None).unwrap();
        assert_same(&loaded, &Camera { k, ..cam });
        // Width first: a non-square size lands the right way round.
        assert_eq!((loaded.width, loaded.height), (1760, 1600));

        let distorted = text.replace("0,0,0,0,0,0,0,0", "0.1,0,0,0,0,0,0,0");
        let err = parse_mayacam2(Path::new("m.txt"), &distorted, None).unwrap_err();
        assert!(err.to_string().contains("lens distortion"), "{err}");
        let negative = text.replacen("camera matrix\n", "camera matrix\n-", 1);
        let err = parse_mayacam2(Path::new("m.txt"), &negative, None).unwrap_err();
        assert!(err.to_string().contains("must be positive"), "{err}");
    }

    #[test]
    fn written_mayacam2_reads_back_exactly() {
        let cam = oblique_camera();
        let text = format_mayacam2(&cam);
        assert!(
            text.starts_with("image size\n1760,1600\n\ncamera matrix\n"),
            "{text}"
        );
        let loaded = parse_mayacam2(Path::new("m.txt"), &text, Some((1760, 1600))).unwrap();
        assert_eq!(loaded, cam);
    }
}
