//! The smoother of one bone: the most probable trajectory given its measured poses (each with
//! its covariance) and a motion model (constant velocity or constant acceleration), as a
//! penalised least squares in the tangent space, solved by Gauss-Newton with the motion terms
//! reweighted (Cauchy) so that a jump the images agree on is not rounded off. The process
//! variances are estimated from the data: a robust first guess from the measured differences,
//! then the restricted maximum likelihood (REML) of the whole trajectory. Rotations and
//! translations are two separate banded systems (`docs/SMOOTHING.md`).

use std::collections::BTreeMap;

use glam::{DMat3, DVec3};
use serde::Serialize;

use super::banded::{BandedMatrix, NotPositiveDefinite};
use super::process::first_variances;
use super::reml::reml_variances;
use super::trajectory::{
    BoneGeometry, Observation, Segment, difference_coefficients, differences, initial_poses,
    segments,
};
use crate::model::Pose;

/// The Cauchy weight's scale, in process standard deviations: a motion residual this many
/// times the process SD counts half. 2.385 is the textbook value that keeps 95% of the
/// efficiency of least squares when the residuals are Gaussian; it is not tuned on the demo.
pub const CAUCHY_SCALE: f64 = 2.385;

/// A motion term whose weight ends below this is reported as relaxed (an event kept).
pub const RELAXED_WEIGHT: f64 = 0.5;

/// Gauss-Newton / reweighting passes at most per round.
const MAX_ITERATIONS: usize = 100;

/// The passes stop when no correction exceeds this (deg or mm) and no weight moves more
/// than [`WEIGHT_TOLERANCE`].
const STEP_TOLERANCE: f64 = 1e-7;
const WEIGHT_TOLERANCE: f64 = 1e-5;

/// Rounds of: the trajectory converged at the process variances, then the variances
/// re-estimated by REML at that trajectory and its weights.
const VARIANCE_ROUNDS: usize = 4;

/// The REML search reaches this many times above the larger of the robust first guess and
/// the floor.
const SEARCH_CEILING: f64 = 1e4;

/// The motion model the trajectory is held to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum MotionModel {
    /// Constant velocity: the second differences are small.
    Velocity,
    /// Constant acceleration: the third differences are small (the default since session
    /// 33: with fitted noise it was better than velocity on the tuning variants and the
    /// standard demo, `docs/SMOOTHING.md` § Measured (session 33)).
    #[default]
    Acceleration,
}

impl MotionModel {
    /// The order of the penalised difference.
    pub fn order(self) -> usize {
        match self {
            Self::Velocity => 2,
            Self::Acceleration => 3,
        }
    }
}

/// Whether the measured standard deviations are taken as they are or rescaled from the data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum NoiseScale {
    /// As given: the tracker's standard deviations are the measurement noise.
    Given,
    /// Each principal axis's standard deviations times a factor of the bone's own, chosen
    /// with the process variances by REML: the given ones set how sure each frame is
    /// against the others, the trajectory's scatter how sure they all are (the default).
    #[default]
    Fitted,
}

/// The variances a smoothing round works with, per group (rotations, translations) and
/// principal axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Variances {
    /// The motion model's process variances (per frame^order).
    pub process: [[f64; 3]; 2],
    /// The factors on the measured variances (1: the standard deviations as given).
    pub noise: [[f64; 3]; 2],
}

/// A frame of the smoothed trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothedFrame {
    /// The smoothed pose (CT -> lab, mm).
    pub pose: Pose,
    /// Its posterior standard deviations, as the measured ones (turns about the principal
    /// axes at this pose, deg; centroid shifts along them, mm); zeros for a fixed frame.
    pub sd: [f64; 6],
}

/// What the smoother did to one bone.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoneSummary {
    /// Frames of the file given a smoothed pose (measured and filled).
    pub smoothed: usize,
    /// Measured frames.
    pub measured: usize,
    /// Frames of the file without a usable pose that the motion filled.
    pub filled: usize,
    /// Frames held fixed (keyframes).
    pub fixed: usize,
    /// The process standard deviations per frame^order along the principal axes: turns
    /// (deg) then shifts (mm); `None` when no run of consecutive poses was long enough to
    /// estimate them (the bone is then left as measured).
    pub process_sd: Option<[f64; 6]>,
    /// Frames whose motion term ended relaxed (weight below [`RELAXED_WEIGHT`] on some
    /// axis): where the smoother let the images have a fast event. The frame named is the
    /// middle one of the difference.
    pub relaxed_frames: Vec<usize>,
    /// The factors the measured standard deviations were multiplied by, along the principal
    /// axes: turns then shifts (all 1 with [`NoiseScale::Given`]).
    pub noise_sd_factor: [f64; 6],
    /// Measurement consistency of rotations and translations: the measured poses' residuals
    /// against the smoothed ones weighted by their inverse covariances, over what the model
    /// expects of them (1 when the standard deviations and the process variance are right;
    /// above 1 the given standard deviations are too small).
    pub consistency: [f64; 2],
    /// The largest change to a measured pose: rotation (deg) and centroid shift (mm).
    pub largest_change: [f64; 2],
    /// Gauss-Newton / reweighting passes in all, over the rounds, of the longest segment.
    pub iterations: usize,
}

/// A bone's smoothed frames (every frame of each segment, in the file or not) and the
/// summary.
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothedBone {
    /// By frame.
    pub frames: BTreeMap<usize, SmoothedFrame>,
    /// What was done.
    pub summary: BoneSummary,
}

/// Smooths the trajectory `frames` of a bone with `geometry` under `model`, its measured
/// standard deviations taken as `noise` says.
pub fn smooth_bone(
    frames: &BTreeMap<usize, Observation>,
    geometry: &BoneGeometry,
    model: MotionModel,
    noise_scale: NoiseScale,
) -> Result<SmoothedBone, NotPositiveDefinite> {
    let order = model.order();
    // The motion terms leave polynomials of degree order - 1 free: a segment with fewer
    // known poses than that cannot pin them and is left as it is.
    let pieces: Vec<Segment> = segments(frames)
        .into_iter()
        .filter(|s| {
            let known = s.observations.iter().filter(|o| o.pose().is_some()).count();
            s.observations.len() <= order || known >= order
        })
        .collect();
    let count = |f: fn(&Observation) -> bool| frames.values().filter(|o| f(o)).count();
    let mut summary = BoneSummary {
        smoothed: 0,
        measured: count(|o| matches!(o, Observation::Measured { .. })),
        filled: 0,
        fixed: count(|o| matches!(o, Observation::Fixed(_))),
        process_sd: None,
        noise_sd_factor: [1.0; 6],
        relaxed_frames: Vec::new(),
        consistency: [f64::NAN; 2],
        largest_change: [0.0; 2],
        iterations: 0,
    };
    let Some((q, floor)) = first_variances(geometry, &pieces, order) else {
        return Ok(SmoothedBone {
            frames: BTreeMap::new(),
            summary,
        });
    };
    let ceiling: [[f64; 3]; 2] =
        std::array::from_fn(|g| std::array::from_fn(|i| q[g][i].max(floor[g][i]) * SEARCH_CEILING));
    let mut states: Vec<SegmentState> = pieces
        .iter()
        .map(|s| SegmentState::new(geometry, s, order))
        .collect();
    let mut v = Variances {
        process: q,
        noise: [[1.0; 3]; 2],
    };
    let fit_noise = noise_scale == NoiseScale::Fitted;
    for round in 0..=VARIANCE_ROUNDS {
        for (state, segment) in states.iter_mut().zip(&pieces) {
            state.converge(geometry, segment, order, &v)?;
        }
        if round < VARIANCE_ROUNDS {
            v = reml_variances(
                geometry,
                &pieces,
                &states,
                (order, fit_noise),
                v,
                (floor, ceiling),
            );
        }
    }
    let sd_of = |x: [[f64; 3]; 2]| std::array::from_fn(|i| x[i / 3][i % 3].sqrt());
    summary.process_sd = Some(sd_of(v.process));
    summary.noise_sd_factor = sd_of(v.noise);
    let mut out = BTreeMap::new();
    let mut chi2 = [0.0; 2];
    let mut expected = [0.0; 2];
    for (state, segment) in states.iter().zip(&pieces) {
        let fit = state.finish(geometry, segment, order, &v)?;
        summary.iterations = summary.iterations.max(state.iterations);
        for (k, frame) in fit.frames.iter().enumerate() {
            let f = segment.first + k;
            let observation = segment.observations[k];
            if let Observation::Measured { pose, .. } = observation {
                let [r, t] = geometry.step(&pose, &frame.pose);
                summary.largest_change[0] = summary.largest_change[0].max(r.length());
                summary.largest_change[1] = summary.largest_change[1].max(t.length());
            }
            if observation == Observation::Missing && frames.contains_key(&f) {
                summary.filled += 1;
            }
            out.insert(f, *frame);
        }
        for g in 0..2 {
            chi2[g] += fit.chi2[g];
            expected[g] += fit.expected_chi2[g];
        }
        summary
            .relaxed_frames
            .extend(fit.relaxed.iter().map(|k| segment.first + k));
    }
    summary.smoothed = out.keys().filter(|f| frames.contains_key(f)).count();
    summary.consistency = std::array::from_fn(|g| chi2[g] / expected[g]);
    Ok(SmoothedBone {
        frames: out,
        summary,
    })
}

/// A segment's trajectory and motion weights as the passes leave them.
pub(super) struct SegmentState {
    poses: Vec<Pose>,
    /// Per motion term, group and axis, its Cauchy weight.
    weights: Vec<[[f64; 3]; 2]>,
    iterations: usize,
}

/// The posterior of a converged segment.
struct SegmentFit {
    frames: Vec<SmoothedFrame>,
    /// Per group, the weighted squared measurement residuals and what the model expects.
    chi2: [f64; 2],
    expected_chi2: [f64; 2],
    /// Middle frames (segment index) of relaxed motion terms.
    relaxed: Vec<usize>,
}

impl SegmentState {
    fn new(geometry: &BoneGeometry, segment: &Segment, order: usize) -> Self {
        Self {
            poses: initial_poses(geometry, segment),
            weights: vec![[[1.0; 3]; 2]; segment.observations.len().saturating_sub(order)],
            iterations: 0,
        }
    }

    /// The normal equations of group `g` at the current trajectory and weights.
    fn system(
        &self,
        geometry: &BoneGeometry,
        segment: &Segment,
        order: usize,
        v: &Variances,
        g: usize,
    ) -> NormalEquations {
        assemble(geometry, segment, &self.poses, &self.weights, order, v, g)
    }

    /// Gauss-Newton passes, the motion weights reweighted after each, until both settle.
    fn converge(
        &mut self,
        geometry: &BoneGeometry,
        segment: &Segment,
        order: usize,
        v: &Variances,
    ) -> Result<(), NotPositiveDefinite> {
        for _ in 0..MAX_ITERATIONS {
            self.iterations += 1;
            let mut corrections = [Vec::new(), Vec::new()];
            for (g, x) in corrections.iter_mut().enumerate() {
                let system = self.system(geometry, segment, order, v, g);
                *x = system.rhs;
                system.matrix.cholesky()?.solve(x);
            }
            let largest = corrections
                .iter()
                .flatten()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            for (k, pose) in self.poses.iter_mut().enumerate() {
                if matches!(segment.observations[k], Observation::Fixed(_)) {
                    continue;
                }
                let at = |g: usize| {
                    let x = &corrections[g];
                    DVec3::new(x[3 * k], x[3 * k + 1], x[3 * k + 2])
                };
                *pose = geometry.moved(pose, at(0), at(1));
            }
            let weights = cauchy_weights(geometry, &self.poses, order, &v.process);
            let moved = self
                .weights
                .iter()
                .flatten()
                .flatten()
                .zip(weights.iter().flatten().flatten())
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            self.weights = weights;
            if largest < STEP_TOLERANCE && moved < WEIGHT_TOLERANCE {
                break;
            }
        }
        Ok(())
    }

    /// `-2 ln` of the restricted likelihood of group `g`'s measurements under `v` (the
    /// process variances and the factors on the measured variances; up to a constant), the
    /// trajectory re-optimised in the linearisation at the current one: the penalised
    /// residual sum at its minimum, `+ ln det` of the normal matrix, `- ln det` of the motion
    /// terms' and the measurements' precisions (of the latter only the factors' part, the
    /// rest is constant).
    pub(super) fn restricted_deviance(
        &self,
        geometry: &BoneGeometry,
        segment: &Segment,
        order: usize,
        v: &Variances,
        g: usize,
    ) -> f64 {
        let system = self.system(geometry, segment, order, v, g);
        let Ok(factor) = system.matrix.cholesky() else {
            return f64::INFINITY;
        };
        let mut x = system.rhs.clone();
        factor.solve(&mut x);
        let explained: f64 = system.rhs.iter().zip(&x).map(|(b, v)| b * v).sum();
        let prior: f64 = self
            .weights
            .iter()
            .map(|w| {
                (0..3)
                    .map(|i| (v.process[g][i] / w[g][i]).ln())
                    .sum::<f64>()
            })
            .sum();
        let measured = segment
            .observations
            .iter()
            .filter(|o| matches!(o, Observation::Measured { .. }))
            .count() as f64;
        let noise_det = measured * v.noise[g].iter().map(|s| s.ln()).sum::<f64>();
        system.residual - explained + factor.log_det() + prior + noise_det
    }

    /// The posterior at the converged trajectory: standard deviations, consistency and the
    /// relaxed motion terms.
    fn finish(
        &self,
        geometry: &BoneGeometry,
        segment: &Segment,
        order: usize,
        v: &Variances,
    ) -> Result<SegmentFit, NotPositiveDefinite> {
        let mut covariances = [Vec::new(), Vec::new()];
        for (g, c) in covariances.iter_mut().enumerate() {
            let system = self.system(geometry, segment, order, v, g);
            *c = system.matrix.cholesky()?.inverse_diagonal_blocks();
        }
        let mut chi2 = [0.0; 2];
        let mut expected_chi2 = [0.0; 2];
        for (k, observation) in segment.observations.iter().enumerate() {
            if let Observation::Measured { pose, sd } = observation {
                let residual = geometry.step(pose, &self.poses[k]);
                let axes = geometry.lab_axes(pose);
                for g in 0..2 {
                    let w = information(axes, sd, &v.noise[g], g);
                    chi2[g] += residual[g].dot(w * residual[g]);
                    let wp = w * covariances[g][k];
                    expected_chi2[g] += 3.0 - (wp.x_axis.x + wp.y_axis.y + wp.z_axis.z);
                }
            }
        }
        let frames = self
            .poses
            .iter()
            .enumerate()
            .map(|(k, pose)| {
                let axes = geometry.lab_axes(pose);
                let fixed = matches!(segment.observations[k], Observation::Fixed(_));
                let sd = std::array::from_fn(|i| {
                    let (g, b) = (i / 3, axes.col(i % 3));
                    if fixed {
                        0.0
                    } else {
                        b.dot(covariances[g][k] * b).max(0.0).sqrt()
                    }
                });
                SmoothedFrame { pose: *pose, sd }
            })
            .collect();
        let relaxed = self
            .weights
            .iter()
            .enumerate()
            .filter(|(_, w)| w.iter().flatten().any(|&v| v < RELAXED_WEIGHT))
            .map(|(k, _)| k + order / 2)
            .collect();
        Ok(SegmentFit {
            frames,
            chi2,
            expected_chi2,
            relaxed,
        })
    }
}

/// The inverse covariance (lab) of a measurement with standard deviations `sd` (of group
/// `g`: 0 rotations, 1 translations), their variances times `noise`, along the lab axes
/// `axes`.
fn information(axes: DMat3, sd: &[f64; 6], noise: &[f64; 3], g: usize) -> DMat3 {
    let d = DVec3::new(
        1.0 / (noise[0] * sd[3 * g].powi(2)),
        1.0 / (noise[1] * sd[3 * g + 1].powi(2)),
        1.0 / (noise[2] * sd[3 * g + 2].powi(2)),
    );
    axes * DMat3::from_diagonal(d) * axes.transpose()
}

/// The Cauchy weight of each motion term and axis at the trajectory `poses`.
fn cauchy_weights(
    geometry: &BoneGeometry,
    poses: &[Pose],
    order: usize,
    q: &[[f64; 3]; 2],
) -> Vec<[[f64; 3]; 2]> {
    differences(geometry, poses, order)
        .iter()
        .enumerate()
        .map(|(k, d)| {
            let axes = geometry.lab_axes(&poses[k + order / 2]);
            std::array::from_fn(|g| {
                let along = axes.transpose() * d[g];
                std::array::from_fn(|i| {
                    let u = along[i] / (q[g][i].sqrt() * CAUCHY_SCALE);
                    1.0 / (1.0 + u * u)
                })
            })
        })
        .collect()
}

/// The Gauss-Newton normal equations of one group of a segment at a trajectory: `matrix x =
/// rhs` gives the corrections of every frame; `residual` is the weighted squared residual
/// sum at the trajectory itself.
struct NormalEquations {
    matrix: BandedMatrix,
    rhs: Vec<f64>,
    residual: f64,
}

/// The normal equations of group `g` (0 rotations, 1 translations): the measurements'
/// terms, the motion terms (their weights over the process variances, along the principal
/// axes of the difference's middle frame), fixed frames pinned.
fn assemble(
    geometry: &BoneGeometry,
    segment: &Segment,
    poses: &[Pose],
    weights: &[[[f64; 3]; 2]],
    order: usize,
    v: &Variances,
    g: usize,
) -> NormalEquations {
    let n = poses.len();
    let c = difference_coefficients(order);
    let free: Vec<bool> = segment
        .observations
        .iter()
        .map(|o| !matches!(o, Observation::Fixed(_)))
        .collect();
    let mut matrix = BandedMatrix::zeros(n, order);
    let mut rhs = vec![0.0; 3 * n];
    let mut residual = 0.0;
    let mut subtract = |k: usize, v: DVec3| {
        rhs[3 * k] -= v.x;
        rhs[3 * k + 1] -= v.y;
        rhs[3 * k + 2] -= v.z;
    };
    for (k, observation) in segment.observations.iter().enumerate() {
        match observation {
            Observation::Measured { pose, sd } => {
                // The measurement's residual is the pose's offset from it.
                let offset = geometry.step(pose, &poses[k])[g];
                let w = information(geometry.lab_axes(pose), sd, &v.noise[g], g);
                matrix.add_block(k, k, w);
                subtract(k, w * offset);
                residual += offset.dot(w * offset);
            }
            Observation::Fixed(_) => matrix.add_block(k, k, DMat3::IDENTITY),
            Observation::Missing => {}
        }
    }
    for (k, d) in differences(geometry, poses, order).iter().enumerate() {
        let axes = geometry.lab_axes(&poses[k + order / 2]);
        let diag = DVec3::from_array(std::array::from_fn(|i| weights[k][g][i] / v.process[g][i]));
        let motion = axes * DMat3::from_diagonal(diag) * axes.transpose();
        residual += d[g].dot(motion * d[g]);
        for i in 0..=order {
            if !free[k + i] {
                continue;
            }
            subtract(k + i, motion * d[g] * c[i]);
            for j in 0..=i {
                if free[k + j] {
                    matrix.add_block(k + i, k + j, motion * (c[i] * c[j]));
                }
            }
        }
    }
    NormalEquations {
        matrix,
        rhs,
        residual,
    }
}
