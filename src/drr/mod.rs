//! Digitally reconstructed radiographs (DRRs): the renderer trait, the request and result
//! types, the ray geometry every backend shares, and backend selection.
//!
//! A DRR pixel is the line integral of attenuation (per mm, times mm: dimensionless) along the
//! ray from the X-ray source ([`Camera::center`]) through that pixel's centre ([`Camera::ray`]),
//! for a bone model ([`BoneModel`]) placed in the lab by a [`Pose`] (`x_L = R x_C + t`). The
//! detector distance does not enter.
//!
//! Resolution levels: level `l` decimates the image by `f = 2^l`; pixel `(p, q)` of level `l`
//! stands for the `f x f` block of full-resolution pixels starting at `(f p, f q)` and is
//! rendered as one ray through the block centre `(f p + (f - 1) / 2, f q + (f - 1) / 2)`. A
//! region of interest ([`Roi`]) is given in pixels of its level, so it lines up with a pyramid
//! built by averaging `2 x 2` blocks of the X-ray image.
//!
//! Backends: [`CpuRenderer`] (rayon) and [`GpuRenderer`] (wgpu compute) implement
//! [`DrrRenderer`] with the same semantics: the ray clipped to the sub-volume box in voxel index
//! space, sampled once per voxel plane it crosses along its dominant axis (Joseph's method,
//! [`SamplePlan`]), bilinearly in the plane; the trilinear interpolant is clamped to the edge
//! voxels inside the sub-volume's voxel extent and zero outside it.

pub mod bench;
pub mod bone_model;
pub mod checked;
pub mod cpu;
mod footprint;
#[cfg_attr(not(feature = "gpu"), path = "gpu_absent.rs")]
pub mod gpu;
pub mod march;
mod occupancy;
mod sampler;
#[cfg(test)]
mod siddon;
#[cfg(test)]
mod tests;

pub use bone_model::{BoneModel, BoneModelOptions, DisplacedTissue};
pub use checked::{Agreement, CheckedRenderer, compare_renderers};
pub use cpu::CpuRenderer;
pub use gpu::GpuRenderer;

use glam::{DMat3, DVec2, DVec3};

use crate::model::{Camera, Pose};

/// The deepest resolution level accepted (decimation `2^12 = 4096`).
pub const MAX_LEVEL: u32 = 12;

/// The most pixels one batch may hold (all requests together): 2^30 f32 values, 4 GiB.
pub const MAX_BATCH_PIXELS: u64 = 1 << 30;

/// What can go wrong building a bone model or rendering DRRs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DrrError {
    /// The label volume does not lie on the CT grid.
    #[error("the bone labels are not on the CT grid (dims or affine differ)")]
    GridMismatch,
    /// No voxel carries the requested label.
    #[error("no voxel carries bone label {label}")]
    LabelNotFound {
        /// The label asked for.
        label: u16,
    },
    /// A bone volume with no voxel of positive value.
    #[error("the bone volume has no voxel with a positive value")]
    EmptyVolume,
    /// A bone model option or scale factor that cannot be used.
    #[error("bad bone model option: {0}")]
    BadOption(String),
    /// A request that cannot be rendered (ROI outside its image, level too deep, ...).
    #[error("DRR request {index}: {reason}")]
    BadRequest {
        /// Index of the request in the batch.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// A batch larger than [`MAX_BATCH_PIXELS`] or than the GPU can hold.
    #[error("DRR batch too large: {0}")]
    TooLarge(String),
    /// No GPU adapter was found (or only a software one where a real one was required).
    #[error("no usable GPU: {0}")]
    NoGpu(String),
    /// The GPU could not be opened or reported an error while rendering.
    #[error("GPU error: {0}")]
    Gpu(String),
}

/// A rectangle of pixels in the image of one resolution level: columns `x0 .. x0 + width`,
/// rows `y0 .. y0 + height` (pixel centres at integers, u right, v down).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Roi {
    /// First column (level pixels).
    pub x0: u32,
    /// First row (level pixels).
    pub y0: u32,
    /// Number of columns.
    pub width: u32,
    /// Number of rows.
    pub height: u32,
}

impl Roi {
    /// The whole image of `camera` at resolution `level`.
    pub fn full(camera: &Camera, level: u32) -> Self {
        let (width, height) = level_dims(camera, level);
        Self {
            x0: 0,
            y0: 0,
            width,
            height,
        }
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// Size `(width, height)` in pixels of the image of `camera` at resolution `level`
/// (`ceil(W / 2^level)`, `ceil(H / 2^level)`).
pub fn level_dims(camera: &Camera, level: u32) -> (u32, u32) {
    let f = 1u32 << level.min(MAX_LEVEL);
    (camera.width.div_ceil(f), camera.height.div_ceil(f))
}

/// The default region of interest: the bounding box of the 8 corners of the bone's sub-volume
/// placed by `pose` and projected by `camera`, grown by `margin_px` full-resolution pixels on
/// each side, converted to pixels of `level` and clipped to that level's image. `None` when the
/// box falls entirely outside the image. When a corner lies behind the source the projection
/// is unbounded, and the whole image is returned.
pub fn default_roi(
    model: &BoneModel,
    pose: &Pose,
    camera: &Camera,
    level: u32,
    margin_px: f64,
) -> Option<Roi> {
    let level = level.min(MAX_LEVEL);
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for corner in model.corners_ct() {
        match camera.project(pose.apply(corner)) {
            Some(uv) => {
                lo = lo.min(uv);
                hi = hi.max(uv);
            }
            None => return Some(Roi::full(camera, level)),
        }
    }
    let f = f64::from(1u32 << level);
    let (w, h) = level_dims(camera, level);
    // A level pixel p covers full-resolution coordinates [f p - 0.5, f p + f - 0.5).
    let to_level = |x: f64| ((x + 0.5) / f).floor();
    let clip = |a: f64, b: f64, n: u32| -> Option<(u32, u32)> {
        let (a, b) = (to_level(a).max(0.0), to_level(b).min(f64::from(n) - 1.0));
        (a <= b).then_some((a as u32, b as u32))
    };
    let (x0, x1) = clip(lo.x - margin_px, hi.x + margin_px, w)?;
    let (y0, y1) = clip(lo.y - margin_px, hi.y + margin_px, h)?;
    Some(Roi {
        x0,
        y0,
        width: x1 - x0 + 1,
        height: y1 - y0 + 1,
    })
}

/// One DRR to render: the bone placed by `pose` (CT -> lab), seen by `camera`, over `roi` of
/// resolution `level`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrrRequest {
    /// CT -> lab transform of the bone (mm).
    pub pose: Pose,
    /// The view.
    pub camera: Camera,
    /// Pixels to render, in pixels of `level`.
    pub roi: Roi,
    /// Resolution level: decimation factor `2^level` (0 = full resolution).
    pub level: u32,
}

impl DrrRequest {
    /// A request over the default ROI ([`default_roi`]); `None` when the bone's box does not
    /// project into the image.
    pub fn with_default_roi(
        model: &BoneModel,
        pose: Pose,
        camera: Camera,
        level: u32,
        margin_px: f64,
    ) -> Option<Self> {
        default_roi(model, &pose, &camera, level, margin_px).map(|roi| Self {
            pose,
            camera,
            roi,
            level,
        })
    }
}

/// One rendered DRR: line integrals (dimensionless), row-major over `roi`.
#[derive(Debug, Clone, PartialEq)]
pub struct DrrImage {
    /// The pixels it covers (pixels of `level`).
    pub roi: Roi,
    /// Its resolution level.
    pub level: u32,
    /// `roi.width * roi.height` values, row-major.
    pub values: Vec<f32>,
}

impl DrrImage {
    /// Value at ROI-relative column `x`, row `y` (panics outside the ROI, like slice indexing).
    pub fn at(&self, x: u32, y: u32) -> f32 {
        self.values[y as usize * self.roi.width as usize + x as usize]
    }
}

/// The DRRs of one batch in one buffer: image `i` is `values[offsets[i] .. offsets[i + 1]]`,
/// row-major over `rois[i]` (ROI-major, row-major inside). Reuse one across calls to
/// [`DrrRenderer::render_into`] to avoid reallocating.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DrrBatch {
    /// Line integrals (dimensionless) of all images, one after the other.
    pub values: Vec<f32>,
    /// Start of each image in `values`, plus the total length at the end.
    pub offsets: Vec<usize>,
    /// The ROI of each image.
    pub rois: Vec<Roi>,
}

impl DrrBatch {
    /// Number of images.
    pub fn len(&self) -> usize {
        self.rois.len()
    }

    /// Whether the batch holds no image.
    pub fn is_empty(&self) -> bool {
        self.rois.is_empty()
    }

    /// The values of image `i` (row-major over `rois[i]`); panics if `i >= len()`.
    pub fn image(&self, i: usize) -> &[f32] {
        &self.values[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Sizes the buffer for `requests` (after [`validate`]), keeping its allocation.
    fn reset_for(&mut self, requests: &[DrrRequest]) {
        self.rois.clear();
        self.rois.extend(requests.iter().map(|r| r.roi));
        self.offsets.clear();
        self.offsets.push(0);
        let mut total = 0;
        for r in requests {
            total += r.roi.pixel_count();
            self.offsets.push(total);
        }
        self.values.clear();
        self.values.resize(total, 0.0);
    }
}

/// A DRR backend. Both backends give the same line integrals up to float rounding; one call
/// renders a whole batch (e.g. a CMA-ES population for both views) as one parallel job.
pub trait DrrRenderer: Send + Sync {
    /// A short description of the backend for logs (e.g. "cpu (2 threads)").
    fn description(&self) -> String;

    /// Renders `requests` of `model` into `out`, which is resized to hold them.
    fn render_into(
        &self,
        model: &BoneModel,
        requests: &[DrrRequest],
        out: &mut DrrBatch,
    ) -> Result<(), DrrError>;

    /// Renders `requests` into a new batch.
    fn render(&self, model: &BoneModel, requests: &[DrrRequest]) -> Result<DrrBatch, DrrError> {
        let mut out = DrrBatch::default();
        self.render_into(model, requests, &mut out)?;
        Ok(out)
    }

    /// Renders one full-resolution DRR over `roi`, or over [`default_roi`] (no margin) when
    /// `roi` is `None`; a bone outside the image gives an empty image.
    fn render_one(
        &self,
        model: &BoneModel,
        pose: &Pose,
        camera: &Camera,
        roi: Option<Roi>,
    ) -> Result<DrrImage, DrrError> {
        let roi = roi.or_else(|| default_roi(model, pose, camera, 0, 0.0));
        let Some(roi) = roi else {
            return Ok(DrrImage {
                roi: Roi {
                    x0: 0,
                    y0: 0,
                    width: 0,
                    height: 0,
                },
                level: 0,
                values: Vec::new(),
            });
        };
        let request = DrrRequest {
            pose: *pose,
            camera: *camera,
            roi,
            level: 0,
        };
        let batch = self.render(model, &[request])?;
        Ok(DrrImage {
            roi,
            level: 0,
            values: batch.values,
        })
    }
}

/// Which renderer to use.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
pub enum Backend {
    /// The GPU when a real (not CPU-emulated) adapter exists, else the CPU.
    #[default]
    Auto,
    /// The CPU renderer (rayon).
    Cpu,
    /// The GPU renderer on whatever adapter wgpu finds, software ones (llvmpipe) included.
    Gpu,
}

/// Creates the renderer `backend` asks for. `Cpu` never touches the GPU. `Auto` never fails:
/// a real GPU is used behind a [`CheckedRenderer`] (its DRRs must agree with the CPU's), and
/// without one (or when it cannot be opened) the CPU renders; it says on stderr, in one line,
/// which renderer it chose and why. `Gpu` fails with [`DrrError::NoGpu`] when wgpu finds no
/// adapter at all.
pub fn create_renderer(backend: Backend) -> Result<Box<dyn DrrRenderer>, DrrError> {
    match backend {
        Backend::Cpu => Ok(Box::new(CpuRenderer::new())),
        Backend::Gpu => Ok(Box::new(GpuRenderer::new(true)?)),
        Backend::Auto => {
            let (renderer, why) = auto_renderer();
            eprintln!("DRR renderer: {} ({why})", renderer.description());
            Ok(renderer)
        }
    }
}

/// The renderer [`Backend::Auto`] chooses, and why.
fn auto_renderer() -> (Box<dyn DrrRenderer>, String) {
    match GpuRenderer::new(false) {
        Ok(gpu) => (
            Box::new(CheckedRenderer::new(
                Box::new(gpu),
                Box::new(CpuRenderer::new()),
            )),
            "a real GPU; each bone's first DRRs are compared with the CPU renderer's".into(),
        ),
        Err(e) => (Box::new(CpuRenderer::new()), e.to_string()),
    }
}

/// Checks every request of a batch (level, ROI inside its image, finite pose) and the batch
/// size; every backend calls it first, so all reject the same input the same way.
pub(crate) fn validate(requests: &[DrrRequest]) -> Result<(), DrrError> {
    let mut total = 0u64;
    for (index, r) in requests.iter().enumerate() {
        let bad = |reason: String| DrrError::BadRequest { index, reason };
        if r.level > MAX_LEVEL {
            return Err(bad(format!("level {} beyond {MAX_LEVEL}", r.level)));
        }
        let (w, h) = level_dims(&r.camera, r.level);
        let roi = r.roi;
        if u64::from(roi.x0) + u64::from(roi.width) > u64::from(w)
            || u64::from(roi.y0) + u64::from(roi.height) > u64::from(h)
        {
            return Err(bad(format!(
                "ROI {roi:?} exceeds the {w}x{h} image of level {}",
                r.level
            )));
        }
        if !r.pose.rotation.is_finite() || !r.pose.translation.is_finite() {
            return Err(bad("pose is not finite".into()));
        }
        total += roi.pixel_count() as u64;
    }
    if total > MAX_BATCH_PIXELS {
        return Err(DrrError::TooLarge(format!(
            "{total} pixels, limit {MAX_BATCH_PIXELS}"
        )));
    }
    Ok(())
}

/// The rays of one request in the bone's voxel index space: for ROI pixel `(a, b)` the
/// camera-frame direction is `cam = cam_a a + cam_b b + cam_0` (unnormalised, mm-like) and the
/// index-space displacement per mm of ray is `to_index * cam / |cam|`, from `origin`. Rotations
/// keep lengths, so `|cam|` is also the lab length of the direction.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RayGrid {
    /// The X-ray source in voxel index coordinates.
    pub origin: DVec3,
    /// Camera-frame direction step per ROI column.
    pub cam_a: DVec3,
    /// Camera-frame direction step per ROI row.
    pub cam_b: DVec3,
    /// Camera-frame direction of ROI pixel (0, 0).
    pub cam_0: DVec3,
    /// Camera frame -> voxel index directions: `A^-1 R_pose^T R_cam^T`.
    pub to_index: DMat3,
}

impl RayGrid {
    /// The ray grid of `request` for `model`.
    pub fn new(model: &BoneModel, request: &DrrRequest) -> Self {
        let cam = &request.camera;
        let f = f64::from(1u32 << request.level);
        let k_inv = cam.k.inverse();
        let half = (f - 1.0) / 2.0;
        let first = DVec3::new(
            f * f64::from(request.roi.x0) + half,
            f * f64::from(request.roi.y0) + half,
            1.0,
        );
        let index_from_ct = model.index_from_ct();
        let pose_inv = request.pose.inverse();
        Self {
            origin: index_from_ct.transform_point3(pose_inv.apply(cam.center())),
            cam_a: k_inv * DVec3::new(f, 0.0, 0.0),
            cam_b: k_inv * DVec3::new(0.0, f, 0.0),
            cam_0: k_inv * first,
            to_index: DMat3::from_mat4(index_from_ct)
                * request.pose.rotation.transpose()
                * cam.r.transpose(),
        }
    }

    /// Index-space displacement per mm along the ray of ROI pixel `(a, b)`.
    pub fn direction(&self, a: u32, b: u32) -> DVec3 {
        let cam = self.cam_a * f64::from(a) + self.cam_b * f64::from(b) + self.cam_0;
        self.to_index * (cam / cam.length())
    }
}

/// A ray `origin + t dir` in voxel index space (`t >= 0` in mm, `dir` the index-space
/// displacement per mm), with the reciprocals of `dir` that its slab clips and brick walk
/// share.
#[derive(Debug, Clone, Copy)]
pub(crate) struct IndexRay {
    pub origin: DVec3,
    pub dir: DVec3,
    /// `1 / dir` per axis (infinite where `dir` is zero).
    pub inv: DVec3,
}

impl IndexRay {
    /// The ray from `origin` along `dir` (not zero).
    #[inline]
    pub fn new(origin: DVec3, dir: DVec3) -> Self {
        Self {
            origin,
            dir,
            inv: dir.recip(),
        }
    }

    /// The point at ray parameter `t`.
    #[inline]
    pub fn at(&self, t: f64) -> DVec3 {
        self.origin + self.dir * t
    }
}

/// Clips `ray` to the box `[-0.5, dims - 0.5]` of voxel index space (the voxels' extent) by
/// the slab method; `None` when it misses.
#[inline]
pub(crate) fn clip_to_box(ray: &IndexRay, dims: [usize; 3]) -> Option<(f64, f64)> {
    let hi = DVec3::from_array(dims.map(|d| d as f64 - 0.5));
    clip_to_slabs(ray, DVec3::splat(-0.5), hi)
}

/// Clips `ray` to the box `[lo, hi]` (voxel index space) by the slab method; `None` when it
/// misses.
#[inline]
pub(crate) fn clip_to_slabs(ray: &IndexRay, lo: DVec3, hi: DVec3) -> Option<(f64, f64)> {
    let (origin, dir) = (ray.origin, ray.dir);
    let mut t0 = 0.0f64;
    let mut t1 = f64::INFINITY;
    for a in 0..3 {
        if dir[a].abs() < 1e-12 {
            // Parallel to this slab: inside it for all t, or never.
            if origin[a] < lo[a] || origin[a] > hi[a] {
                return None;
            }
            continue;
        }
        let inv = ray.inv[a];
        let (ta, tb) = ((lo[a] - origin[a]) * inv, (hi[a] - origin[a]) * inv);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t1 > t0).then_some((t0, t1))
}

/// Where a clipped ray is sampled (Joseph 1982). The ray's *dominant axis* is the voxel index
/// axis it advances fastest along; the ray is cut into slabs of that axis, one voxel thick
/// (`h = 1 / |dir_d|` mm of ray each), with boundaries at the half-integer index coordinates,
/// so each whole slab's midpoint lies on a plane of voxel centres. There the trilinear sample
/// is a bilinear one in the plane: four voxel reads instead of eight, one sample per voxel
/// plane crossed instead of one per half voxel. The slab grid is fixed to the voxels, so the
/// sample positions do not move with the entry and exit points and a small change of pose
/// moves them smoothly. The first and last slabs are clipped to `[t0, t1]` and sampled
/// (trilinearly) at their own midpoints with their own lengths as weights; the others with
/// weight `h`. The weights add up to `t1 - t0`: exact for a constant profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SamplePlan {
    /// Ray parameter (mm) and weight (mm) of the first, clipped slab.
    pub head: (f64, f64),
    /// Ray parameter and weight of the last, clipped slab (weight 0 when the ray spans one
    /// slab only).
    pub tail: (f64, f64),
    /// Ray parameter of the first whole slab's midpoint.
    pub interior_t: f64,
    /// Number of whole slabs between head and tail.
    pub interior: u32,
    /// Slab length along the ray (mm).
    pub h: f64,
    /// The dominant axis (0, 1, 2 = x, y, z of voxel index space).
    pub axis: usize,
    /// Index (along `axis`) of the voxel plane through the first whole slab's midpoint.
    pub first_plane: i64,
    /// +1 or -1: how the plane index changes from one whole slab to the next.
    pub plane_step: i64,
}

impl SamplePlan {
    /// The plan for `ray` clipped to `[t0, t1]` (`t0 < t1`).
    #[inline]
    pub fn new(ray: &IndexRay, t0: f64, t1: f64) -> Self {
        let axis = ray.dir.abs().max_position();
        // The ray along `axis`, read once (a runtime index into a vector is a branch each).
        let (origin, dir, inv) = match axis {
            0 => (ray.origin.x, ray.dir.x, ray.inv.x),
            1 => (ray.origin.y, ray.dir.y, ray.inv.y),
            _ => (ray.origin.z, ray.dir.z, ray.inv.z),
        };
        let h = inv.abs();
        // Slab boundaries: where the index coordinate along `axis` is m + 0.5.
        let phase = (0.5 - origin) * inv;
        let m0 = floor((t0 - phase) * dir.abs());
        let m1 = (-floor(-(t1 - phase) * dir.abs())).max(m0 + 1.0);
        let plane_step = if dir > 0.0 { 1 } else { -1 };
        let plane_at = |t: f64| floor(origin + dir * t + 0.5) as i64;
        if m1 - m0 <= 1.0 {
            return Self {
                head: ((t0 + t1) / 2.0, t1 - t0),
                tail: (t1, 0.0),
                interior_t: t1,
                interior: 0,
                h,
                axis,
                first_plane: plane_at(t1),
                plane_step,
            };
        }
        let (b0, b1) = (phase + (m0 + 1.0) * h, phase + (m1 - 1.0) * h);
        let interior_t = b0 + 0.5 * h;
        Self {
            head: ((t0 + b0) / 2.0, b0 - t0),
            tail: ((b1 + t1) / 2.0, t1 - b1),
            interior_t,
            interior: (m1 - m0 - 2.0) as u32,
            h,
            axis,
            first_plane: plane_at(interior_t),
            plane_step,
        }
    }

    /// Number of samples the plan takes.
    pub fn samples(&self) -> u64 {
        u64::from(self.interior) + if self.tail.1 > 0.0 { 2 } else { 1 }
    }
}

/// `x.floor()` for `|x| < 2^63` without the libm call that `f64::floor` is on x86-64 without
/// SSE4.1 (the renderers' per-ray set-up calls it several times).
#[inline(always)]
pub(crate) fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x { t - 1.0 } else { t }
}
