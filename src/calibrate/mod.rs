//! Camera calibration from a calibration object: markers at known lab positions, clicked (or
//! detected) in one view's image, give that view's [`Camera`] by a normalised DLT refined on
//! the reprojection error ([`fit`]). The marker files ([`points`]), the report both front ends
//! show ([`CalibrationReport`]), the camera saved as MayaCam 2.0 or as study.json's inline
//! camera ([`save_camera`]), and the synthetic proof behind `biplane bench calibrate`
//! ([`proof`]). Conventions in `docs/CALIBRATION.md` ("Calibrating from an object").

pub mod fit;
pub mod points;
pub mod proof;

use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::{Deserialize, Serialize};

pub use fit::{CalibrateSettings, Calibration, MIN_POINTS, PointResidual, calibrate};
pub use points::{PointPair, load_pairs};

use crate::error::LoadError;
use crate::io::atomic::write_atomic;
use crate::io::calibration::mayacam::format_mayacam2;
use crate::io::frames::open_frames;
use crate::io::image_sequence::decode_image_file;
use crate::io::study_file::CameraEntry;
use crate::model::{Camera, GeometryError};

/// Why a calibration could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// A file could not be read or written, or a line of it is wrong.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The object and view files do not name the same markers.
    #[error("{0}")]
    Names(String),
    /// Fewer marker pairs than a DLT needs.
    #[error("a calibration needs at least {MIN_POINTS} markers seen in the view; {found} given")]
    TooFew {
        /// How many were given.
        found: usize,
    },
    /// Markers that cannot fix a camera (in one plane, behind the source, ...).
    #[error("cannot calibrate: {0}")]
    Degenerate(String),
    /// The fitted camera is not a usable pinhole.
    #[error("the fitted camera is unusable: {0}")]
    Geometry(#[from] GeometryError),
}

/// The file a calibration is saved as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum CameraFileFormat {
    /// Autoscoper / XMALab MayaCam 2.0 text.
    Mayacam2,
    /// study.json's inline camera object (`width`, `height`, `K`, `R`, `t`) as JSON.
    Inline,
}

impl CameraFileFormat {
    /// The format a path's extension suggests: `.json` inline, anything else MayaCam 2.0.
    pub fn for_path(path: &Path) -> Self {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("json") => Self::Inline,
            _ => Self::Mayacam2,
        }
    }
}

/// Writes `camera` to `path` in `format`, atomically.
pub fn save_camera(
    path: &Path,
    camera: &Camera,
    format: CameraFileFormat,
) -> Result<(), LoadError> {
    let text = match format {
        CameraFileFormat::Mayacam2 => format_mayacam2(camera),
        CameraFileFormat::Inline => {
            let json = serde_json::to_string_pretty(&CameraEntry::inline(camera)).map_err(|e| {
                LoadError::format(path, format!("cannot serialise the camera: {e}"))
            })?;
            json + "\n"
        }
    };
    write_atomic(path, text.as_bytes())
}

/// The size `(width, height)` of a calibration image: a TIFF or PNG file, a multi-frame
/// DICOM file (its frames) or a folder of images (its first).
pub fn image_size(path: &Path) -> Result<(u32, u32), LoadError> {
    if path.is_dir() {
        return Ok(open_frames(path)?.size());
    }
    match decode_image_file(path) {
        Ok(frame) => Ok((frame.width, frame.height)),
        Err(tiff_error) => open_frames(path).map(|s| s.size()).map_err(|_| tiff_error),
    }
}

/// What a calibration found, as both front ends show it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationReport {
    /// Image size `(width, height)` (px).
    pub image_size: [u32; 2],
    /// The X-ray source (camera centre), lab mm.
    pub source_mm: [f64; 3],
    /// The viewing direction (unit, lab).
    pub axis: [f64; 3],
    /// Focal lengths `(fx, fy)` (px).
    pub focal_px: [f64; 2],
    /// Principal point `(cx, cy)` (px).
    pub principal_point_px: [f64; 2],
    /// Source distance of the linear DLT alone from the refined one (mm).
    pub linear_source_shift_mm: f64,
    /// RMS 2D residual of the points in the fit (px).
    pub rms_px: f64,
    /// Robust per-axis sigma (px).
    pub robust_sigma_px: f64,
    /// Outlier threshold (px).
    pub outlier_threshold_px: f64,
    /// Points in the fit.
    pub used: usize,
    /// Points flagged.
    pub outliers: usize,
    /// Whether flagged points were left out of the fit.
    pub outliers_dropped: bool,
    /// Per point.
    pub residuals: Vec<PointResidual>,
    /// The camera in study.json's inline form.
    pub camera: CameraEntry,
    /// Where it was saved, if it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub saved: Option<PathBuf>,
}

impl CalibrationReport {
    /// The report of `fit` made with `settings`.
    pub fn new(fit: &Calibration, settings: &CalibrateSettings) -> Self {
        let cam = &fit.camera;
        let source: DVec3 = cam.center();
        Self {
            image_size: [cam.width, cam.height],
            source_mm: source.to_array(),
            axis: cam.axis().to_array(),
            focal_px: cam.focal_px().to_array(),
            principal_point_px: cam.principal_point().to_array(),
            linear_source_shift_mm: (fit.linear.center() - source).length(),
            rms_px: fit.rms_px,
            robust_sigma_px: fit.robust_sigma_px,
            outlier_threshold_px: fit.outlier_threshold_px,
            used: fit.used,
            outliers: fit.outliers(),
            outliers_dropped: settings.drop_outliers,
            residuals: fit.residuals.clone(),
            camera: CameraEntry::inline(cam),
            saved: None,
        }
    }
}

/// The inputs of a calibration from files.
#[derive(Debug, Clone)]
pub struct CalibrateJob {
    /// `name,x_mm,y_mm,z_mm` of the object's markers.
    pub object: PathBuf,
    /// `name,u,v` of the clicks in the view.
    pub view: PathBuf,
    /// Image size `(width, height)`.
    pub image_size: (u32, u32),
    /// Where to save the camera (none: only report).
    pub out: Option<PathBuf>,
    /// Its format.
    pub format: CameraFileFormat,
    /// Allow markers of the object that the view does not click.
    pub allow_unseen: bool,
    /// Outlier handling.
    pub settings: CalibrateSettings,
}

/// Reads the files, fits the camera, saves it and reports.
pub fn run_calibration(job: &CalibrateJob) -> Result<CalibrationReport, CalibrateError> {
    let pairs = load_pairs(&job.object, &job.view, job.allow_unseen)?;
    let (w, h) = job.image_size;
    let fit = calibrate(&pairs, w, h, &job.settings)?;
    let mut report = CalibrationReport::new(&fit, &job.settings);
    if let Some(out) = &job.out {
        save_camera(out, &fit.camera, job.format)?;
        report.saved = Some(out.clone());
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::fit::tests::oblique_camera;
    use super::*;
    use crate::io::calibration::{CalibrationFormat, load_calibration};

    #[test]
    fn both_save_formats_load_back() {
        let cam = oblique_camera();
        let dir = tempfile::tempdir().unwrap();
        let txt = dir.path().join("cam.txt");
        assert_eq!(CameraFileFormat::for_path(&txt), CameraFileFormat::Mayacam2);
        save_camera(&txt, &cam, CameraFileFormat::Mayacam2).unwrap();
        let back = load_calibration(&txt, Some(CalibrationFormat::Mayacam2), None).unwrap();
        assert_eq!(back, cam);
        let json = dir.path().join("cam.JSON");
        assert_eq!(CameraFileFormat::for_path(&json), CameraFileFormat::Inline);
        save_camera(&json, &cam, CameraFileFormat::Inline).unwrap();
        let text = std::fs::read_to_string(&json).unwrap();
        let entry: CameraEntry = serde_json::from_str(&text).unwrap();
        assert_eq!(entry, CameraEntry::inline(&cam));
    }
}
