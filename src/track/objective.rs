//! The registration objective: a batch of candidate parameter vectors becomes a batch of poses,
//! all their DRRs (every candidate, every view) are rendered in one renderer call, and each is
//! scored against its view's pre-processed X-ray over a region of interest fixed for the whole
//! optimisation (so every candidate is judged on the same pixels), after the frame's filters
//! have been applied to both. Cost = sum over views of `1 - similarity`.

use glam::DVec3;

use crate::drr::{BoneModel, DrrBatch, DrrRenderer, DrrRequest, Roi, default_roi};
use crate::metric::{MaskedImage, PreparedFixed, Similarity};
use crate::model::{Camera, Pose};
use crate::optim::PoseParameters;

use super::TrackError;
use super::filters::CropFilters;
use super::motion::{fraction_of_motion, velocity_between};
use super::preprocess::Preprocessed;

/// One view's data for a frame: its camera, its pre-processed X-ray, and the bone's motion
/// between the frame's reference time and this view's exposure.
#[derive(Debug, Clone, Copy)]
pub struct ViewFrame<'a> {
    /// The view's calibration.
    pub camera: &'a Camera,
    /// The frame in the line-integral domain, with its pyramid.
    pub image: &'a Preprocessed,
    /// The bone's motion from the reference time to this view's exposure.
    pub lag: ExposureLag,
    /// Other bones in the view with their poses as this view sees them: their DRRs are added
    /// to every candidate's, so overlapping bones are modelled instead of read as mismatch.
    pub others: &'a [(&'a BoneModel, Pose)],
}

/// How a view exposed after the frame's reference time sees the bone: the lab-frame motion
/// in between, applied to each candidate pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExposureLag {
    /// A known motion: the view sees the bone at `lag * pose`. Identity when the views are
    /// simultaneous or no motion is known.
    Fixed(Pose),
    /// The motion the candidate itself implies: the bone keeps the velocity it had from
    /// `previous` (its pose `frames` frame periods before this frame; negative when tracking
    /// backwards) to the candidate pose, for `fraction` of a frame period. A lag taken from
    /// older frames is stale when the bone accelerates, and its error feeds back: a turn
    /// misjudged in frame n-1 tilts the velocity, hence the later view's pose, in frame n.
    /// Here the lag agrees with the pose being tried.
    Implied {
        /// The bone's pose in the earlier frame (CT -> lab).
        previous: Pose,
        /// Frame periods from that frame to this one.
        frames: f64,
        /// Frame periods from the reference time to this view's exposure.
        fraction: f64,
        /// The bone's centroid (CT mm), the pivot of the motion.
        pivot_ct: DVec3,
    },
}

impl ExposureLag {
    /// The pose this view sees when the bone is at `pose` at the reference time.
    pub fn seen(&self, pose: &Pose) -> Pose {
        match *self {
            Self::Fixed(lag) => lag.then_after(pose),
            Self::Implied {
                previous,
                frames,
                fraction,
                pivot_ct,
            } => {
                let velocity = velocity_between(&previous, pose, frames, pivot_ct);
                fraction_of_motion(&velocity, fraction, pose.apply(pivot_ct)).then_after(pose)
            }
        }
    }
}

/// Views of one frame that see the bone at the same pose (no exposure delay): `cameras[i]`
/// with `images[i]`, no other bones modelled.
pub fn simultaneous_views<'a>(
    cameras: impl IntoIterator<Item = &'a Camera>,
    images: &'a [Preprocessed],
) -> Vec<ViewFrame<'a>> {
    cameras
        .into_iter()
        .zip(images)
        .map(|(camera, image)| ViewFrame {
            camera,
            image,
            lag: ExposureLag::Fixed(Pose::IDENTITY),
            others: &[],
        })
        .collect()
}

/// The cost of each of `poses` at pyramid `level`, all scored on the region of interest at
/// the first: costs of searches that ended at different levels or from different starts are
/// compared only so.
pub fn costs_on_first_roi(
    model: &BoneModel,
    renderer: &dyn DrrRenderer,
    views: &[ViewFrame<'_>],
    poses: &[Pose],
    level: u32,
    similarity: Similarity,
    margin_px: f64,
) -> Result<Vec<f64>, TrackError> {
    let Some(first) = poses.first() else {
        return Ok(Vec::new());
    };
    let params = PoseParameters::new(*first, model.centroid_ct());
    Objective::new(model, renderer, views, params, level, similarity, margin_px)?.pose_costs(poses)
}

/// A view as the objective uses it: camera, ROI, the X-ray crop prepared for scoring and the
/// model its DRRs are rendered from.
struct ScoredView<'a> {
    /// The bone, binned along its rays in this view where they run along a voxel axis
    /// ([`BoneModel::along_rays`]).
    model: &'a BoneModel,
    camera: Camera,
    lag: ExposureLag,
    roi: Roi,
    /// Pixels of the ROI inside the image's mask (those scored).
    pixels: usize,
    fixed: PreparedFixed,
    /// The other bones' DRR over the ROI, when there are any.
    background: Option<Vec<f32>>,
    /// The filters of the frame ([`super::filters`]), applied to the X-ray crop (`fixed`)
    /// and to every DRR before it is scored; `None` when they are off.
    filters: Option<CropFilters>,
}

/// Scores candidate poses of one bone in one frame at one resolution level.
pub struct Objective<'a> {
    renderer: &'a dyn DrrRenderer,
    params: PoseParameters,
    level: u32,
    similarity: Similarity,
    views: Vec<ScoredView<'a>>,
    /// One batch per view (each view renders its own model).
    batches: Vec<DrrBatch>,
    requests: Vec<DrrRequest>,
    scratch: Vec<f32>,
}

impl<'a> Objective<'a> {
    /// The objective around `params.start` at pyramid `level`. The ROI of each view is the
    /// bone's projected box at the start pose grown by `margin_px` full-resolution pixels;
    /// views the bone does not project into are left out. Errors when no view remains or the
    /// image lacks the level.
    pub fn new(
        model: &'a BoneModel,
        renderer: &'a dyn DrrRenderer,
        views: &[ViewFrame<'_>],
        params: PoseParameters,
        level: u32,
        similarity: Similarity,
        margin_px: f64,
    ) -> Result<Self, TrackError> {
        let mut scored = Vec::new();
        for view in views {
            let Some(image) = view.image.levels.get(level as usize) else {
                return Err(TrackError::Setup(format!(
                    "the frame has {} pyramid levels, level {level} was asked for",
                    view.image.levels.len()
                )));
            };
            let seen = view.lag.seen(&params.start);
            let Some(roi) = default_roi(model, &seen, view.camera, level, margin_px) else {
                continue;
            };
            let (mut values, mask) = crop(image, roi);
            let pixels = mask.iter().filter(|m| **m).count();
            if pixels < 16 {
                continue;
            }
            let (width, height) = (roi.width as usize, roi.height as usize);
            let filters = view.image.filters.for_crop(&mask, width, height, level);
            if let Some(f) = &filters {
                f.apply(&mut values);
            }
            let fixed = PreparedFixed::new(MaskedImage {
                width,
                height,
                values: &values,
                mask: &mask,
            });
            let background = background(renderer, view, roi, level)?;
            scored.push(ScoredView {
                model: model.along_rays(view.camera, &seen),
                camera: *view.camera,
                lag: view.lag,
                roi,
                pixels,
                fixed,
                background,
                filters,
            });
        }
        if scored.is_empty() {
            return Err(TrackError::OutOfView);
        }
        Ok(Self {
            renderer,
            params,
            level,
            similarity,
            batches: vec![DrrBatch::default(); scored.len()],
            views: scored,
            requests: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// The parameterisation (poses relative to its start).
    pub fn params(&self) -> &PoseParameters {
        &self.params
    }

    /// Number of views that take part.
    pub fn view_count(&self) -> usize {
        self.views.len()
    }

    /// Per view that takes part, the pixels of its region of interest that are scored.
    pub fn pixel_counts(&self) -> Vec<usize> {
        self.views.iter().map(|v| v.pixels).collect()
    }

    /// Costs of a population of parameter vectors, rendered as one batch.
    pub fn costs(&mut self, population: &[Vec<f64>]) -> Result<Vec<f64>, TrackError> {
        let poses: Vec<Pose> = population.iter().map(|p| self.params.pose(p)).collect();
        self.pose_costs(&poses)
    }

    /// Costs of poses (sum over views of `1 - similarity`), rendered as one batch.
    pub fn pose_costs(&mut self, poses: &[Pose]) -> Result<Vec<f64>, TrackError> {
        let similarities = self.similarities(poses)?;
        Ok(similarities
            .chunks(self.views.len())
            .map(|s| s.iter().map(|v| 1.0 - v).sum())
            .collect())
    }

    /// Similarity per view (view-major inside each pose) of each pose.
    pub fn similarities(&mut self, poses: &[Pose]) -> Result<Vec<f64>, TrackError> {
        for (view, batch) in self.views.iter().zip(&mut self.batches) {
            self.requests.clear();
            self.requests.extend(poses.iter().map(|pose| DrrRequest {
                pose: view.lag.seen(pose),
                camera: view.camera,
                roi: view.roi,
                level: self.level,
            }));
            self.renderer
                .render_into(view.model, &self.requests, batch)?;
        }
        let mut out = Vec::with_capacity(poses.len() * self.views.len());
        for i in 0..poses.len() {
            for (view, batch) in self.views.iter().zip(&self.batches) {
                let image = batch.image(i);
                let moving = if view.background.is_none() && view.filters.is_none() {
                    image
                } else {
                    self.scratch.clear();
                    match &view.background {
                        Some(bg) => self
                            .scratch
                            .extend(image.iter().zip(bg).map(|(a, b)| a + b)),
                        None => self.scratch.extend_from_slice(image),
                    }
                    if let Some(f) = &view.filters {
                        f.apply(&mut self.scratch);
                    }
                    &self.scratch
                };
                out.push(view.fixed.score(moving, self.similarity));
            }
        }
        Ok(out)
    }
}

/// The summed DRR of `view`'s other bones over `roi`; `None` when it has none.
fn background(
    renderer: &dyn DrrRenderer,
    view: &ViewFrame<'_>,
    roi: Roi,
    level: u32,
) -> Result<Option<Vec<f32>>, TrackError> {
    let mut sum: Option<Vec<f32>> = None;
    for (model, pose) in view.others {
        let request = DrrRequest {
            pose: *pose,
            camera: *view.camera,
            roi,
            level,
        };
        let batch = renderer.render(model, &[request])?;
        match &mut sum {
            Some(s) => s.iter_mut().zip(&batch.values).for_each(|(a, b)| *a += b),
            None => sum = Some(batch.values),
        }
    }
    Ok(sum)
}

/// The values and mask of `roi` cut out of a pyramid level.
fn crop(image: &super::preprocess::Level, roi: Roi) -> (Vec<f32>, Vec<bool>) {
    let mut values = Vec::with_capacity(roi.pixel_count());
    let mut mask = Vec::with_capacity(roi.pixel_count());
    for y in roi.y0..roi.y0 + roi.height {
        let row = y as usize * image.width;
        let range = row + roi.x0 as usize..row + (roi.x0 + roi.width) as usize;
        values.extend_from_slice(&image.values[range.clone()]);
        mask.extend_from_slice(&image.mask[range]);
    }
    (values, mask)
}
