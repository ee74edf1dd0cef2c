//! The DRR of a study's bones at their recorded poses in one frame and view (`biplane drr`):
//! written as a 16-bit PNG, or its edges drawn over the X-ray frame as an 8-bit RGB PNG. In
//! `track` because the bone models of a study are made here ([`bone_models`]), and `drr` may
//! not import `track`.

use std::path::{Path, PathBuf};

use glam::DMat3;

use crate::drr::{BoneModelOptions, DrrRenderer, Roi};
use crate::error::LoadError;
use crate::io::open::open_study;
use crate::io::pose_csv::{PoseTable, read_pose_csv};
use crate::metric::sobel;
use crate::model::{Camera, Study};
use crate::track::{TrackError, bone_models};

/// What to render.
#[derive(Debug, Clone, PartialEq)]
pub struct DrrArgs {
    /// The study file.
    pub study: PathBuf,
    /// Bone name, or "all".
    pub bone: String,
    /// Frame index.
    pub frame: usize,
    /// View name.
    pub view: String,
    /// Pose CSV; `None` takes `poses.csv` beside the study, else its `truth.csv`.
    pub poses: Option<PathBuf>,
    /// Output size `(width, height)`; `None` for the view's own.
    pub size: Option<(u32, u32)>,
    /// Draw the DRR's edges over the X-ray frame instead of writing the DRR.
    pub overlay: bool,
    /// Output PNG.
    pub out: PathBuf,
}

/// The pose file used when none is named: `poses.csv` beside the study, else `truth.csv`.
pub fn default_pose_file(study: &Path) -> Option<PathBuf> {
    ["poses.csv", "truth.csv"]
        .into_iter()
        .map(|n| study.with_file_name(n))
        .find(|p| p.is_file())
}

/// Renders and writes the image; returns the largest line integral rendered.
pub fn run_drr(args: &DrrArgs, renderer: &dyn DrrRenderer) -> Result<f32, TrackError> {
    let study = open_study(&args.study)?;
    let pose_path = match &args.poses {
        Some(p) => p.clone(),
        None => default_pose_file(&args.study).ok_or_else(|| {
            TrackError::Setup(format!(
                "no --pose given and neither poses.csv nor truth.csv beside {}",
                args.study.display()
            ))
        })?,
    };
    let poses = read_pose_csv(&pose_path)?;
    let view = study
        .view(&args.view)
        .ok_or_else(|| TrackError::Setup(format!("the study has no view {:?}", args.view)))?;
    let camera = match args.size {
        Some((w, h)) => resized(&view.camera, w, h)?,
        None => view.camera,
    };
    let bones = bone_names(&study, &args.bone)?;
    let image = render_bones(
        &study, &poses, &pose_path, &bones, args.frame, &camera, renderer,
    )?;
    let max = image.iter().copied().fold(0.0f32, f32::max);
    if args.overlay {
        let frame = view.images.frame(args.frame)?;
        if (camera.width, camera.height) != (frame.width, frame.height) {
            return Err(TrackError::Setup(
                "--overlay draws at the frame's own size; drop --size".into(),
            ));
        }
        write_overlay(&args.out, &frame.data, &image, camera.width, camera.height)?;
    } else {
        let scale = if max > 0.0 { 65535.0 / max } else { 0.0 };
        let px: Vec<u16> = image.iter().map(|v| (v * scale).round() as u16).collect();
        crate::io::image_sequence::write_png16(&args.out, camera.width, camera.height, &px)?;
    }
    Ok(max)
}

fn bone_names(study: &Study, bone: &str) -> Result<Vec<String>, TrackError> {
    if bone == "all" {
        return Ok(study.bones.iter().map(|b| b.name.clone()).collect());
    }
    study
        .bone(bone)
        .map(|b| vec![b.name.clone()])
        .ok_or_else(|| TrackError::Setup(format!("the study has no bone {bone:?}")))
}

/// `camera` with its image resized to `w x h` (K scaled; the same rays through the image).
fn resized(camera: &Camera, w: u32, h: u32) -> Result<Camera, TrackError> {
    let (sx, sy) = (
        f64::from(w) / f64::from(camera.width),
        f64::from(h) / f64::from(camera.height),
    );
    // Pixel centres at integers: u' + 0.5 = sx (u + 0.5).
    let scale = DMat3::from_cols(
        glam::DVec3::new(sx, 0.0, 0.0),
        glam::DVec3::new(0.0, sy, 0.0),
        glam::DVec3::new(0.5 * sx - 0.5, 0.5 * sy - 0.5, 1.0),
    );
    Camera::new(scale * camera.k, camera.r, camera.t, w, h)
        .map_err(|e| TrackError::Setup(format!("--size {w}x{h}: {e}")))
}

/// The summed full-image DRR of `bones` at their poses in `frame`.
fn render_bones(
    study: &Study,
    poses: &PoseTable,
    pose_path: &Path,
    bones: &[String],
    frame: usize,
    camera: &Camera,
    renderer: &dyn DrrRenderer,
) -> Result<Vec<f32>, TrackError> {
    let models = bone_models(study, bones, &BoneModelOptions::default())?;
    let mut image = vec![0.0f32; camera.width as usize * camera.height as usize];
    for name in bones {
        let record = poses.pose(name, frame).ok_or_else(|| {
            LoadError::format(pose_path, format!("no pose of {name} at frame {frame}"))
        })?;
        let drr = renderer.render_one(
            &models[name],
            &record.pose,
            camera,
            Some(Roi::full(camera, 0)),
        )?;
        for (a, b) in image.iter_mut().zip(&drr.values) {
            *a += b;
        }
    }
    Ok(image)
}

/// Writes [`overlay_rgb`] of the frame and the DRR as an 8-bit RGB PNG.
fn write_overlay(path: &Path, xray: &[f32], drr: &[f32], w: u32, h: u32) -> Result<(), LoadError> {
    let rgb = overlay_rgb(xray, drr, w, h);
    let mut bytes = Vec::new();
    image::write_buffer_with_format(
        &mut std::io::Cursor::new(&mut bytes),
        &rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| LoadError::format(path, format!("cannot encode the PNG: {e}")))?;
    crate::io::atomic::write_atomic(path, &bytes)
}

/// The X-ray frame `xray` (stored intensities, `w x h` row-major) in grey (log scale, windowed
/// to the 1st-99th percentiles of the exposed pixels) with the strongest edges of `drr` (same
/// grid; top 8% of its gradient magnitude where it is not zero) in yellow: RGB bytes,
/// row-major.
pub fn overlay_rgb(xray: &[f32], drr: &[f32], w: u32, h: u32) -> Vec<u8> {
    let g = sobel(drr, w as usize, h as usize);
    let magnitude: Vec<f32> = g.gx.iter().zip(&g.gy).map(|(x, y)| x.hypot(*y)).collect();
    let mut nonzero: Vec<f32> = magnitude.iter().copied().filter(|m| *m > 0.0).collect();
    nonzero.sort_by(f32::total_cmp);
    let threshold = nonzero
        .get(nonzero.len() * 92 / 100)
        .copied()
        .unwrap_or(f32::INFINITY);
    // Shown on a log scale (like the line integrals the DRR is matched to), so that soft
    // tissue and bone are told apart instead of both sinking below the bright air.
    let shown: Vec<f32> = xray.iter().map(|v| v.max(1.0).ln()).collect();
    let mut sorted: Vec<f32> = shown.iter().copied().filter(|v| *v > 0.0).collect();
    sorted.sort_by(f32::total_cmp);
    let at = |q: usize| sorted.get(sorted.len() * q / 100).copied().unwrap_or(0.0);
    let (lo, hi) = (at(1), at(99).max(at(1) + 1e-6));
    let mut rgb = Vec::with_capacity(xray.len() * 3);
    for (i, v) in shown.iter().enumerate() {
        if magnitude[i] >= threshold {
            rgb.extend_from_slice(&[255, 220, 0]);
        } else {
            let grey = ((v - lo) / (hi - lo) * 255.0).clamp(0.0, 255.0) as u8;
            rgb.extend_from_slice(&[grey, grey, grey]);
        }
    }
    rgb
}
