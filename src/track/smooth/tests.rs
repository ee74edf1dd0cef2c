//! Tests of the smoother of one bone ([`super::solve`]): noise reduced with posterior SDs
//! that match the errors, standard deviations given too wide found by the fitted noise, a
//! sure jump kept while an unsure frame follows the motion, failed frames filled and
//! keyframes held, too few poses left alone; the standard deviations the table gets
//! ([`super::written_sd`]).

use std::collections::BTreeMap;

use glam::{DMat3, DVec3};

use super::solve::{MotionModel, NoiseScale, SmoothedBone, smooth_bone};
use super::trajectory::{BoneGeometry, Observation};
use crate::model::Pose;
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
    let turn =
        DVec3::new(1.0, 0.1, 0.05).normalize() * 30.0 * (std::f64::consts::TAU * t / 60.0).sin();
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

/// The smoothed trajectory of `frames` (on [`geometry`]).
fn smoothed(
    frames: &BTreeMap<usize, Observation>,
    model: MotionModel,
    noise: NoiseScale,
) -> SmoothedBone {
    smooth_bone(frames, &geometry(), model, noise).unwrap()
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
        let out = smoothed(&frames, model, NoiseScale::Given);
        assert_eq!(out.summary.smoothed, 200);
        let raw = mean((0..200).map(|k| errors(&frames[&k].pose().unwrap(), &truth(k, None)).0));
        let smooth = mean((0..200).map(|k| errors(&out.frames[&k].pose, &truth(k, None)).0));
        assert!(smooth < 0.7 * raw, "{model:?}: rotation {raw} -> {smooth}");
        let raw_t = mean((0..200).map(|k| errors(&frames[&k].pose().unwrap(), &truth(k, None)).1));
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
    let as_given = smoothed(&frames, model, NoiseScale::Given);
    assert_eq!(as_given.summary.noise_sd_factor, [1.0; 6]);
    let fitted = smoothed(&frames, model, NoiseScale::Fitted);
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
    let off = Pose::from_translation(DVec3::new(0.0, 0.0, 4.0)).then_after(&truth(70, Some(jump)));
    frames.insert(
        70,
        Observation::Measured {
            pose: off,
            sd: unsure,
        },
    );
    let out = smoothed(&frames, MotionModel::Velocity, NoiseScale::Given);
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
    let height = |p: &BTreeMap<usize, Pose>| (p[&(jump + 1)].apply(c) - p[&(jump - 1)].apply(c)).y;
    let smoothed: BTreeMap<usize, Pose> = out.frames.iter().map(|(k, f)| (*k, f.pose)).collect();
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
        let out = smoothed(&frames, model, NoiseScale::Given);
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
    let out = smoothed(&frames, MotionModel::Velocity, NoiseScale::Given);
    assert!(out.frames.is_empty() && out.summary.process_sd.is_none());
}

#[test]
fn the_written_sd_keeps_the_error_frames_share() {
    use super::written_sd;
    use crate::track::uncertainty::{MODEL_FLOOR_DEG, MODEL_FLOOR_MM};
    let posterior = [0.15, 0.0, 0.05, 0.2, 0.0, 0.1];
    // A frame measured with SDs wider than the floor: the floor comes back in quadrature.
    let wide = written_sd(&posterior, Some(&[1.0; 6]));
    for i in 0..6 {
        let floor = if i < 3 {
            MODEL_FLOOR_DEG
        } else {
            MODEL_FLOOR_MM
        };
        let expected = (posterior[i] * posterior[i] + floor * floor).sqrt();
        assert!((wide[i] - expected).abs() < 1e-12, "{i}: {wide:?}");
    }
    // Measured more narrowly than the floor: no more than the measured SD is shared.
    let narrow = written_sd(&posterior, Some(&[0.05; 6]));
    assert!((narrow[1] - 0.05).abs() < 1e-12, "{narrow:?}");
    assert!(
        (narrow[0] - 0.15f64.hypot(0.05)).abs() < 1e-12,
        "{narrow:?}"
    );
    // A filled frame (nothing measured) shares the floor.
    assert_eq!(written_sd(&[0.0; 6], None)[4], MODEL_FLOOR_MM);
}
