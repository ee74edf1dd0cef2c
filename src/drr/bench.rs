//! The DRR benchmark behind `biplane bench drr`: renders batches of perturbed poses for
//! several ROI sizes on each given backend, and reports time per DRR, rays and trilinear
//! samples per second, the agreement between backends, and a rough memory bandwidth to put
//! the sample rate in context. Also a synthetic radius-like bone and a biplane pair of
//! cameras, so the benchmark runs without any data.

use std::time::Instant;

use glam::{DMat3, DVec3};

use super::{
    BoneModel, DrrError, DrrRenderer, DrrRequest, IndexRay, RayGrid, Roi, SamplePlan, clip_to_box,
};
use crate::model::{Camera, Pose, Volume};

/// One measured configuration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchRow {
    /// The renderer's description ([`DrrRenderer::description`]).
    pub backend: String,
    /// ROI width (pixels).
    pub width: u32,
    /// ROI height (pixels).
    pub height: u32,
    /// DRRs per render call (views alternate within the batch).
    pub batch: usize,
    /// Wall time per DRR (ms): the fastest batch call divided by the batch size (the fastest,
    /// as on a shared machine the slower calls measure the other load).
    pub ms_per_drr: f64,
    /// Rays (ROI pixels) per second.
    pub rays_per_s: f64,
    /// Trilinear samples per second (samples of rays that hit the bone's box).
    pub samples_per_s: f64,
}

/// The whole benchmark.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchResult {
    /// One row per (backend, ROI size, batch size).
    pub rows: Vec<BenchRow>,
    /// Largest `|other - first| / max|first|` over a 256² batch between the first renderer
    /// and any other (the GPU against the CPU when given in that order); `None` with one
    /// renderer.
    pub gpu_vs_cpu_max_rel_diff: Option<f64>,
    /// Rough memory bandwidth of this machine (GB/s, bytes read plus bytes written by a
    /// 256 MiB copy), to compare with the sample rate.
    pub memcpy_gb_per_s: f64,
}

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchConfig {
    /// ROI side lengths (pixels); the bone's projection is zoomed to fill each.
    pub roi_sizes: Vec<u32>,
    /// Batch sizes (DRRs per call).
    pub batches: Vec<usize>,
    /// Repeat each configuration until this much time (s) has passed (at least once), keeping
    /// the fastest call.
    pub min_time_s: f64,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            roi_sizes: vec![128, 256, 512, 1024],
            batches: vec![1, 16, 64],
            min_time_s: 0.3,
        }
    }
}

/// A radius-like bone as an attenuation model: a 0.5 mm grid of 60 x 60 x 400 voxels (30 x
/// 30 x 200 mm) holding a tube along CT z (cortex 0.05/mm, marrow 0.02/mm) whose outer radius
/// grows from 6 mm to 12 mm towards the distal end, centred in the grid.
pub fn synthetic_radius() -> Result<BoneModel, DrrError> {
    let dims = [60usize, 60, 400];
    let spacing = 0.5;
    let mut data = vec![0.0f32; dims[0] * dims[1] * dims[2]];
    for k in 0..dims[2] {
        let z = k as f64 / (dims[2] - 1) as f64;
        let outer = 6.0 + 6.0 * z * z;
        let inner = outer * 0.6;
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let x = (i as f64 - 29.5) * spacing;
                let y = (j as f64 - 29.5) * spacing;
                let r = (x * x + y * y).sqrt();
                data[i + dims[0] * (j + dims[1] * k)] = if r < inner {
                    0.02
                } else if r < outer {
                    0.05
                } else {
                    0.0
                };
            }
        }
    }
    let volume = Volume::axis_aligned(dims, DVec3::splat(spacing), DVec3::ZERO, data)
        .map_err(|e| DrrError::BadOption(e.to_string()))?;
    BoneModel::from_attenuation(volume)
}

/// Two cameras 90 degrees apart, both perpendicular to CT z and aimed at `target` (lab mm)
/// from 1000 mm, 3000 px focal length, 1024² images: a biplane setup for a bone along z at
/// the identity pose.
pub fn biplane_cameras(target: DVec3) -> Result<[Camera; 2], DrrError> {
    let make = |forward: DVec3| -> Result<Camera, DrrError> {
        let source = target - forward.normalize() * 1000.0;
        Camera::aimed(source, forward, DVec3::Z, 3000.0, 1024)
            .map_err(|e| DrrError::BadOption(format!("bench camera: {e}")))
    };
    Ok([make(DVec3::X)?, make(DVec3::new(0.3, 1.0, 0.0))?])
}

/// Runs the benchmark of `model` at `pose` seen by `cameras` on each of `renderers`;
/// `progress` gets the rows done and the rows in all after each one.
pub fn run(
    model: &BoneModel,
    pose: Pose,
    cameras: &[Camera],
    renderers: &[&dyn DrrRenderer],
    config: &BenchConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<BenchResult, DrrError> {
    let total = config.roi_sizes.len() * config.batches.len() * renderers.len();
    let mut rows = Vec::new();
    for &size in &config.roi_sizes {
        let zoomed: Vec<Camera> = cameras
            .iter()
            .map(|c| zoom_to_fill(model, &pose, c, size))
            .collect::<Result<_, _>>()?;
        for &batch in &config.batches {
            let requests = perturbed_requests(model, pose, &zoomed, batch);
            let samples: u64 = requests.iter().map(|r| count_samples(model, r)).sum();
            let rays: u64 = requests.iter().map(|r| r.roi.pixel_count() as u64).sum();
            for renderer in renderers {
                // One untimed call: the GPU uploads the volume and sizes its buffers.
                let mut out = renderer.render(model, &requests)?;
                let started = Instant::now();
                let mut seconds = f64::INFINITY;
                while seconds.is_infinite() || started.elapsed().as_secs_f64() < config.min_time_s {
                    let call = Instant::now();
                    renderer.render_into(model, &requests, &mut out)?;
                    seconds = seconds.min(call.elapsed().as_secs_f64());
                }
                rows.push(BenchRow {
                    backend: renderer.description(),
                    width: size,
                    height: size,
                    batch,
                    ms_per_drr: seconds * 1e3 / batch.max(1) as f64,
                    rays_per_s: rays as f64 / seconds,
                    samples_per_s: samples as f64 / seconds,
                });
                progress(rows.len(), total);
            }
        }
    }
    let gpu_vs_cpu_max_rel_diff = match renderers {
        [first, others @ ..] if !others.is_empty() => {
            let zoomed: Vec<Camera> = cameras
                .iter()
                .map(|c| zoom_to_fill(model, &pose, c, 256))
                .collect::<Result<_, _>>()?;
            let requests = perturbed_requests(model, pose, &zoomed, 16);
            let reference = first.render(model, &requests)?;
            let scale = reference.values.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let mut worst = 0.0f64;
            for other in others {
                let b = other.render(model, &requests)?;
                for (x, y) in reference.values.iter().zip(&b.values) {
                    worst = worst.max(f64::from((x - y).abs() / scale.max(f32::MIN_POSITIVE)));
                }
            }
            Some(worst)
        }
        _ => None,
    };
    Ok(BenchResult {
        rows,
        gpu_vs_cpu_max_rel_diff,
        memcpy_gb_per_s: memcpy_bandwidth_gb_s(),
    })
}

/// `camera` zoomed about the bone's projection so that the projected box's longer side spans
/// `size` pixels, centred in a `size x size` image.
fn zoom_to_fill(
    model: &BoneModel,
    pose: &Pose,
    camera: &Camera,
    size: u32,
) -> Result<Camera, DrrError> {
    let mut lo = glam::DVec2::splat(f64::INFINITY);
    let mut hi = glam::DVec2::splat(f64::NEG_INFINITY);
    for corner in model.corners_ct() {
        let uv = camera.project(pose.apply(corner)).ok_or_else(|| {
            DrrError::BadOption("the bench bone lies behind a camera's source".into())
        })?;
        lo = lo.min(uv);
        hi = hi.max(uv);
    }
    let zoom = f64::from(size) / (hi - lo).max_element();
    let mid = (lo + hi) / 2.0;
    let centre = (f64::from(size) - 1.0) / 2.0;
    let z = DMat3::from_cols(
        DVec3::new(zoom, 0.0, 0.0),
        DVec3::new(0.0, zoom, 0.0),
        DVec3::new(centre - zoom * mid.x, centre - zoom * mid.y, 1.0),
    );
    Camera::new(z * camera.k, camera.r, camera.t, size, size)
        .map_err(|e| DrrError::BadOption(format!("zoomed bench camera: {e}")))
}

/// `count` requests over the full images of `cameras` (alternating), each with its own pose:
/// `pose` turned by up to 3 degrees about the centroid and shifted by up to 2 mm, as in a
/// CMA-ES population. Deterministic.
fn perturbed_requests(
    model: &BoneModel,
    pose: Pose,
    cameras: &[Camera],
    count: usize,
) -> Vec<DrrRequest> {
    let centre = pose.apply(model.centroid_ct());
    (0..count)
        .map(|n| {
            let x = n as f64;
            let wiggle = |phase: f64| (x * 1.618 + phase).sin();
            let axis = DVec3::new(wiggle(0.0), wiggle(1.0), wiggle(2.0)) + DVec3::splat(1e-3);
            let turn = Pose::rotation_about(axis, wiggle(3.0) * 3f64.to_radians(), centre);
            let shift =
                Pose::from_translation(DVec3::new(wiggle(4.0), wiggle(5.0), wiggle(6.0)) * 2.0);
            let camera = cameras[n % cameras.len()];
            DrrRequest {
                pose: shift.then_after(&turn.then_after(&pose)),
                camera,
                roi: Roi::full(&camera, 0),
                level: 0,
            }
        })
        .collect()
}

/// The number of samples `request` takes (the same plan as the renderers).
fn count_samples(model: &BoneModel, request: &DrrRequest) -> u64 {
    let grid = RayGrid::new(model, request);
    let dims = model.volume().dims;
    let mut total = 0u64;
    for b in 0..request.roi.height {
        for a in 0..request.roi.width {
            let ray = IndexRay::new(grid.origin, grid.direction(a, b));
            if let Some((t0, t1)) = clip_to_box(&ray, dims) {
                total += SamplePlan::new(&ray, t0, t1).samples();
            }
        }
    }
    total
}

/// Bytes read plus written per second (GB/s) by the fastest of three 256 MiB copies.
fn memcpy_bandwidth_gb_s() -> f64 {
    let n = 64 << 20;
    let src = vec![1.0f32; n];
    let mut dst = vec![0.0f32; n];
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let started = Instant::now();
        dst.copy_from_slice(&src);
        best = best.min(started.elapsed().as_secs_f64());
        std::hint::black_box(&mut dst);
    }
    2.0 * (n * 4) as f64 / best / 1e9
}
