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
    let Some((mut q, floor)) = first_variances(geometry, &pieces, order) else {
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
    let mut noise = [[1.0; 3]; 2];
    for round in 0..=VARIANCE_ROUNDS {
        for (state, segment) in states.iter_mut().zip(&pieces) {
            state.converge(geometry, segment, order, &q, &noise)?;
        }
        if round < VARIANCE_ROUNDS {
            let fit_noise = noise_scale == NoiseScale::Fitted;
            (q, noise) = reml_variances(
                geometry,
                &pieces,
                &states,
                (order, fit_noise),
                (q, noise),
                floor,
                ceiling,
            );
        }
    }
    summary.process_sd = Some(std::array::from_fn(|i| q[i / 3][i % 3].sqrt()));
    summary.noise_sd_factor = std::array::from_fn(|i| noise[i / 3][i % 3].sqrt());
    let mut out = BTreeMap::new();
    let mut chi2 = [0.0; 2];
    let mut expected = [0.0; 2];
    for (state, segment) in states.iter().zip(&pieces) {
        let fit = state.finish(geometry, segment, order, &q, &noise)?;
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

    /// Gauss-Newton passes, the motion weights reweighted after each, until both settle.
    fn converge(
        &mut self,
        geometry: &BoneGeometry,
        segment: &Segment,
        order: usize,
        q: &[[f64; 3]; 2],
        noise: &[[f64; 3]; 2],
    ) -> Result<(), NotPositiveDefinite> {
        for _ in 0..MAX_ITERATIONS {
            self.iterations += 1;
            let mut corrections = [Vec::new(), Vec::new()];
            for (g, x) in corrections.iter_mut().enumerate() {
                let system = assemble(
                    geometry,
                    segment,
                    &self.poses,
                    &self.weights,
                    order,
                    (q, noise),
                    g,
                );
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
            let weights = cauchy_weights(geometry, &self.poses, order, q);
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

    /// `-2 ln` of the restricted likelihood of group `g`'s measurements under `q` and the
    /// factors `noise` on the measured variances (up to a constant), the trajectory
    /// re-optimised in the linearisation at the current one: the penalised residual sum at
    /// its minimum, `+ ln det` of the normal matrix, `- ln det` of the motion terms' and the
    /// measurements' precisions (of the latter only the factors' part, the rest is constant).
    pub(super) fn restricted_deviance(
        &self,
        geometry: &BoneGeometry,
        segment: &Segment,
        order: usize,
        q: &[[f64; 3]; 2],
        noise: &[[f64; 3]; 2],
        g: usize,
    ) -> f64 {
        let system = assemble(
            geometry,
            segment,
            &self.poses,
            &self.weights,
            order,
            (q, noise),
            g,
        );
        let Ok(factor) = system.matrix.cholesky() else {
            return f64::INFINITY;
        };
        let mut x = system.rhs.clone();
        factor.solve(&mut x);
        let explained: f64 = system.rhs.iter().zip(&x).map(|(b, v)| b * v).sum();
        let prior: f64 = self
            .weights
            .iter()
            .map(|w| (0..3).map(|i| (q[g][i] / w[g][i]).ln()).sum::<f64>())
            .sum();
        let measured = segment
            .observations
            .iter()
            .filter(|o| matches!(o, Observation::Measured { .. }))
            .count() as f64;
        let noise_det = measured * noise[g].iter().map(|s| s.ln()).sum::<f64>();
        system.residual - explained + factor.log_det() + prior + noise_det
    }

    /// The posterior at the converged trajectory: standard deviations, consistency and the
    /// relaxed motion terms.
    fn finish(
        &self,
        geometry: &BoneGeometry,
        segment: &Segment,
        order: usize,
        q: &[[f64; 3]; 2],
        noise: &[[f64; 3]; 2],
    ) -> Result<SegmentFit, NotPositiveDefinite> {
        let mut covariances = [Vec::new(), Vec::new()];
        for (g, c) in covariances.iter_mut().enumerate() {
            let system = assemble(
                geometry,
                segment,
                &self.poses,
                &self.weights,
                order,
                (q, noise),
                g,
            );
            *c = system.matrix.cholesky()?.inverse_diagonal_blocks();
        }
        let mut chi2 = [0.0; 2];
        let mut expected_chi2 = [0.0; 2];
        for (k, observation) in segment.observations.iter().enumerate() {
            if let Observation::Measured { pose, sd } = observation {
                let residual = geometry.step(pose, &self.poses[k]);
                let axes = geometry.lab_axes(pose);
                for g in 0..2 {
                    let w = information(axes, sd, &noise[g], g);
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
    (q, noise): (&[[f64; 3]; 2], &[[f64; 3]; 2]),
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
                let w = information(geometry.lab_axes(pose), sd, &noise[g], g);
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
        let diag = DVec3::from_array(std::array::from_fn(|i| weights[k][g][i] / q[g][i]));
        let v = axes * DMat3::from_diagonal(diag) * axes.transpose();
        residual += d[g].dot(v * d[g]);
        for i in 0..=order {
            if !free[k + i] {
                continue;
            }
            subtract(k + i, v * d[g] * c[i]);
            for j in 0..=i {
                if free[k + j] {
                    matrix.add_block(k + i, k + j, v * (c[i] * c[j]));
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::ChaCha8Rng;
    use rand_chacha::rand_core::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn geometry() -> BoneGeometry {
        BoneGeometry {
            centroid_ct: DVec3::new(10.0, -4.0, 50.0),
            axes_ct: DMat3::from_axis_angle(DVec3::new(0.3, 1.0, 0.2).normalize(), 0.4),
        }
    }

    /// A smooth motion: a turn about a lab axis near the long axis swinging +-30 degrees,
    /// the centroid swinging 5 mm; plus a 15 mm shift over two frames at `jump` (if any).
    fn truth(k: usize, jump: Option<usize>) -> Pose {
        let g = geometry();
        let t = k as f64;
        let turn = DVec3::new(1.0, 0.1, 0.05).normalize()
            * 30.0
            * (std::f64::consts::TAU * t / 60.0).sin();
        let mut shift = DVec3::new(5.0 * (std::f64::consts::TAU * t / 80.0).sin(), 0.0, 1.0);
        if let Some(j) = jump {
            shift.y += 15.0 * ((t - j as f64 + 1.0) / 2.0).clamp(0.0, 1.0);
        }
        g.moved(&Pose::IDENTITY, turn, shift)
    }

    /// `truth` measured with Gaussian noise of `sd` along the principal axes.
    fn measured(truth: &Pose, sd: [f64; 6], rng: &mut ChaCha8Rng) -> Pose {
        let g = geometry();
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut e = [0.0; 6];
        for (v, s) in e.iter_mut().zip(sd) {
            *v = unit.sample(rng) * s;
        }
        let axes = g.lab_axes(truth);
        g.moved(
            truth,
            axes * DVec3::new(e[0], e[1], e[2]),
            axes * DVec3::new(e[3], e[4], e[5]),
        )
    }

    fn errors(a: &Pose, b: &Pose) -> (f64, f64) {
        let [r, t] = geometry().step(a, b);
        (r.length(), t.length())
    }

    fn mean(v: impl Iterator<Item = f64>) -> f64 {
        let v: Vec<f64> = v.collect();
        v.iter().sum::<f64>() / v.len() as f64
    }

    #[test]
    fn noise_is_reduced_and_the_posterior_sd_says_by_how_much() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let sd = [0.6, 0.1, 0.1, 0.1, 0.3, 0.1];
        let frames: BTreeMap<usize, Observation> = (0..200)
            .map(|k| {
                let pose = measured(&truth(k, None), sd, &mut rng);
                (k, Observation::Measured { pose, sd })
            })
            .collect();
        for model in [MotionModel::Velocity, MotionModel::Acceleration] {
            let out = smooth_bone(&frames, &geometry(), model, NoiseScale::Given).unwrap();
            assert_eq!(out.summary.smoothed, 200);
            let raw =
                mean((0..200).map(|k| errors(&frames[&k].pose().unwrap(), &truth(k, None)).0));
            let smooth = mean((0..200).map(|k| errors(&out.frames[&k].pose, &truth(k, None)).0));
            assert!(smooth < 0.7 * raw, "{model:?}: rotation {raw} -> {smooth}");
            let raw_t =
                mean((0..200).map(|k| errors(&frames[&k].pose().unwrap(), &truth(k, None)).1));
            let smooth_t = mean((0..200).map(|k| errors(&out.frames[&k].pose, &truth(k, None)).1));
            assert!(
                smooth_t < 0.7 * raw_t,
                "{model:?}: translation {raw_t} -> {smooth_t}"
            );
            // The posterior SD of the long-axis turn matches the error it has (RMS over
            // the frames, within 30%), and is below the measured SD.
            let axis_error: Vec<f64> = (0..200)
                .map(|k| {
                    let p = out.frames[&k].pose;
                    let [r, _] = geometry().step(&truth(k, None), &p);
                    geometry().lab_axes(&p).col(0).dot(r)
                })
                .collect();
            let rms = (axis_error.iter().map(|e| e * e).sum::<f64>() / 200.0).sqrt();
            let posterior = mean(out.frames.values().map(|f| f.sd[0]));
            assert!(posterior < sd[0], "{posterior}");
            assert!(
                (rms / posterior - 1.0).abs() < 0.3,
                "{model:?}: error RMS {rms}, posterior SD {posterior}"
            );
            let c = out.summary.consistency;
            assert!(
                c[0] > 0.7 && c[0] < 1.4 && c[1] > 0.7 && c[1] < 1.4,
                "{c:?}"
            );
        }
    }

    #[test]
    fn fitted_noise_finds_standard_deviations_given_four_times_too_wide() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let sd = [0.6, 0.1, 0.1, 0.1, 0.3, 0.1];
        let given: [f64; 6] = std::array::from_fn(|i| 4.0 * sd[i]);
        let frames: BTreeMap<usize, Observation> = (0..200)
            .map(|k| {
                let pose = measured(&truth(k, None), sd, &mut rng);
                (k, Observation::Measured { pose, sd: given })
            })
            .collect();
        let rotation_mae = |out: &SmoothedBone| {
            mean((0..200).map(|k| errors(&out.frames[&k].pose, &truth(k, None)).0))
        };
        let model = MotionModel::Velocity;
        let as_given = smooth_bone(&frames, &geometry(), model, NoiseScale::Given).unwrap();
        assert_eq!(as_given.summary.noise_sd_factor, [1.0; 6]);
        let fitted = smooth_bone(&frames, &geometry(), model, NoiseScale::Fitted).unwrap();
        // Each axis's factor near the true 1/4 (within 30%), the consistency then near 1.
        for (i, f) in fitted.summary.noise_sd_factor.iter().enumerate() {
            assert!((f * 4.0 - 1.0).abs() < 0.3, "axis {i}: factor {f}");
        }
        let c = fitted.summary.consistency;
        assert!(c.iter().all(|c| *c > 0.7 && *c < 1.4), "{c:?}");
        assert!(
            as_given.summary.consistency[0] < 0.3,
            "{:?}",
            as_given.summary
        );
        // Too wide SDs over-smooth the swing a little; the fitted ones do not.
        let (given_mae, fitted_mae) = (rotation_mae(&as_given), rotation_mae(&fitted));
        assert!(
            fitted_mae < given_mae,
            "rotation MAE given {given_mae}, fitted {fitted_mae}"
        );
        // The posterior SD of the long-axis turn matches its error (RMS, within 30%) with the
        // fitted factors; with the given SDs it is more than twice too wide.
        let long_axis_rms = |out: &SmoothedBone| {
            let squares = (0..200).map(|k| {
                let p = out.frames[&k].pose;
                let [r, _] = geometry().step(&truth(k, None), &p);
                geometry().lab_axes(&p).col(0).dot(r).powi(2)
            });
            mean(squares).sqrt()
        };
        let posterior = |out: &SmoothedBone| mean(out.frames.values().map(|f| f.sd[0]));
        let ratio = posterior(&fitted) / long_axis_rms(&fitted);
        assert!(
            (ratio - 1.0).abs() < 0.3,
            "fitted: posterior / error {ratio}"
        );
        let ratio = posterior(&as_given) / long_axis_rms(&as_given);
        assert!(ratio > 2.0, "given: posterior / error {ratio}");
    }

    #[test]
    fn a_sure_fast_jump_is_kept_and_an_unsure_frame_follows_the_motion() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let sd = [0.3, 0.1, 0.1, 0.1, 0.1, 0.1];
        let jump = 40;
        let mut frames: BTreeMap<usize, Observation> = (0..90)
            .map(|k| {
                let pose = measured(&truth(k, Some(jump)), sd, &mut rng);
                (k, Observation::Measured { pose, sd })
            })
            .collect();
        // Frame 70: the images are unsure (SD 20 times larger) and the pose is 4 mm off.
        let unsure = [0.3, 0.1, 0.1, 2.0, 2.0, 2.0];
        let off =
            Pose::from_translation(DVec3::new(0.0, 0.0, 4.0)).then_after(&truth(70, Some(jump)));
        frames.insert(
            70,
            Observation::Measured {
                pose: off,
                sd: unsure,
            },
        );
        let out = smooth_bone(
            &frames,
            &geometry(),
            MotionModel::Velocity,
            NoiseScale::Given,
        )
        .unwrap();
        // Around the jump the smoothed poses are as close to the truth as the measured ones
        // (the mean over the frames, within 0.05 mm), none more than 3 SDs off, and the
        // jump keeps its full height: nothing is rounded off.
        let around = jump - 3..=jump + 3;
        let raw = mean(
            around
                .clone()
                .map(|k| errors(&frames[&k].pose().unwrap(), &truth(k, Some(jump))).1),
        );
        let smooth = mean(
            around
                .clone()
                .map(|k| errors(&out.frames[&k].pose, &truth(k, Some(jump))).1),
        );
        assert!(smooth < raw + 0.05, "{raw} -> {smooth} mm");
        for k in around {
            let e = errors(&out.frames[&k].pose, &truth(k, Some(jump))).1;
            assert!(e < 0.3, "frame {k}: {e} mm");
        }
        let c = geometry().centroid_ct;
        let height =
            |p: &BTreeMap<usize, Pose>| (p[&(jump + 1)].apply(c) - p[&(jump - 1)].apply(c)).y;
        let smoothed: BTreeMap<usize, Pose> =
            out.frames.iter().map(|(k, f)| (*k, f.pose)).collect();
        let truths: BTreeMap<usize, Pose> = (0..90).map(|k| (k, truth(k, Some(jump)))).collect();
        assert!(
            (height(&smoothed) - height(&truths)).abs() < 0.3,
            "{}",
            height(&smoothed)
        );
        assert!(
            out.summary
                .relaxed_frames
                .iter()
                .any(|f| (jump - 1..=jump + 1).contains(f)),
            "{:?}",
            out.summary.relaxed_frames
        );
        let at_70 = errors(&out.frames[&70].pose, &truth(70, Some(jump))).1;
        assert!(at_70 < 0.5, "the unsure frame ends {at_70} mm off");
    }

    #[test]
    fn failed_frames_are_filled_and_keyframes_kept() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let sd = [0.2, 0.1, 0.1, 0.1, 0.1, 0.1];
        let mut frames: BTreeMap<usize, Observation> = (0..60)
            .map(|k| {
                let pose = measured(&truth(k, None), sd, &mut rng);
                (k, Observation::Measured { pose, sd })
            })
            .collect();
        frames.insert(30, Observation::Missing);
        frames.insert(31, Observation::Missing);
        frames.remove(&32);
        let key = measured(&truth(20, None), [1.0; 6], &mut rng);
        frames.insert(20, Observation::Fixed(key));
        for model in [MotionModel::Velocity, MotionModel::Acceleration] {
            let out = smooth_bone(&frames, &geometry(), model, NoiseScale::Given).unwrap();
            assert_eq!(out.frames[&20].pose, key, "the keyframe is kept as it is");
            assert_eq!(out.frames[&20].sd, [0.0; 6]);
            assert_eq!((out.summary.filled, out.summary.fixed), (2, 1));
            assert_eq!(out.summary.smoothed, 59, "frame 32 is not in the file");
            for k in 30..=32 {
                let (deg, mm) = errors(&out.frames[&k].pose, &truth(k, None));
                assert!(
                    deg < 0.5 && mm < 0.3,
                    "{model:?} frame {k}: {deg} deg {mm} mm"
                );
                // Nothing was measured there: the posterior is wider than a neighbour's.
                assert!(out.frames[&k].sd[0] > out.frames[&28].sd[0]);
            }
        }
    }

    #[test]
    fn too_few_poses_leave_the_bone_as_it_is() {
        let sd = [0.2; 6];
        let frames: BTreeMap<usize, Observation> = (0..2)
            .map(|k| {
                (
                    k,
                    Observation::Measured {
                        pose: truth(k, None),
                        sd,
                    },
                )
            })
            .collect();
        let out = smooth_bone(
            &frames,
            &geometry(),
            MotionModel::Velocity,
            NoiseScale::Given,
        )
        .unwrap();
        assert!(out.frames.is_empty() && out.summary.process_sd.is_none());
    }
}
