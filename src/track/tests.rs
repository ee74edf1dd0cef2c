//! Registration on a synthetic scene: an asymmetric bone, two perpendicular 256² views whose
//! "X-rays" are its DRRs at a known pose turned into transmitted intensity with a background.

use glam::{DMat3, DVec3};

use super::preprocess::{PreprocessOptions, Preprocessed};
use super::*;
use crate::drr::{BoneModel, CpuRenderer, DrrRenderer, Roi};
use crate::model::{Camera, Pose, Volume, XrayFrame};

/// A bent, flattened bar with a knob at one end and a ridge on one side (no symmetry).
pub(super) fn bone() -> BoneModel {
    let dims = [36usize, 28, 90];
    let mut data = vec![0.0f32; dims[0] * dims[1] * dims[2]];
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let z = k as f64;
                let cx = 18.0 + 6.0 * (z / 90.0 * 3.0).sin();
                let (x, y) = (i as f64 - cx, j as f64 - 14.0);
                let shaft = (x / 6.0).powi(2) + (y / 4.0).powi(2) < 1.0;
                let knob = (x + 2.0).powi(2) + (y - 3.0).powi(2) + (z - 80.0).powi(2) < 64.0;
                let ridge = x > 3.0 && x < 8.0 && y.abs() < 1.5 && (20.0..60.0).contains(&z);
                if shaft || knob || ridge {
                    data[i + dims[0] * (j + dims[1] * k)] = 0.03;
                }
            }
        }
    }
    let v = Volume::axis_aligned(dims, DVec3::ONE, DVec3::new(-18.0, -14.0, -45.0), data).unwrap();
    BoneModel::from_attenuation(v).unwrap()
}

/// A 256 px view of the origin from 900 mm along `forward`, focal length 1400 px.
fn camera(forward: DVec3) -> Camera {
    Camera::aimed(-forward.normalize() * 900.0, forward, DVec3::Z, 1400.0, 256).unwrap()
}

pub(super) fn cameras() -> [Camera; 2] {
    [camera(DVec3::Y), camera(DVec3::X)]
}

/// The X-ray frame of `model` at `pose`: `I = 3000 exp(-(p + 0.3))` (0.3 = soft tissue).
fn xray_frame(model: &BoneModel, pose: &Pose, camera: &Camera) -> XrayFrame {
    scene_frame(model, &[*pose], camera)
}

/// The X-ray frame of copies of `model` at `poses`, their line integrals added.
fn scene_frame(model: &BoneModel, poses: &[Pose], camera: &Camera) -> XrayFrame {
    let mut sum = vec![0.0f32; 256 * 256];
    for pose in poses {
        let drr = CpuRenderer::new()
            .render_one(model, pose, camera, Some(Roi::full(camera, 0)))
            .unwrap();
        sum.iter_mut().zip(&drr.values).for_each(|(s, p)| *s += p);
    }
    let data = sum.iter().map(|p| 3000.0 * (-(p + 0.3)).exp()).collect();
    XrayFrame {
        width: 256,
        height: 256,
        max_value: 4095.0,
        data,
    }
}

/// The pre-processed X-ray of `model` at `pose`.
fn xray(model: &BoneModel, pose: &Pose, camera: &Camera) -> Preprocessed {
    Preprocessed::new(
        &xray_frame(model, pose, camera),
        3,
        &PreprocessOptions::default(),
    )
}

/// The pre-processed X-rays of `model` at `pose` in both views.
pub(super) fn both_xrays(model: &BoneModel, pose: &Pose, cams: &[Camera; 2]) -> [Preprocessed; 2] {
    [xray(model, pose, &cams[0]), xray(model, pose, &cams[1])]
}

/// The pose with XYZ Euler angles `euler` (rad) and translation `t` (mm).
fn euler_pose(euler: [f64; 3], t: [f64; 3]) -> Pose {
    let [x, y, z] = euler;
    Pose::new(
        DMat3::from_euler(glam::EulerRot::XYZ, x, y, z),
        DVec3::from(t),
    )
    .unwrap()
}

pub(super) fn truth() -> Pose {
    euler_pose([0.3, -0.2, 0.5], [2.0, -3.0, 1.0])
}

/// A second bone, turned and shifted so that it crosses [`truth`]'s in both views.
fn crossing() -> Pose {
    euler_pose([-0.4, 0.3, 1.2], [-4.0, 5.0, 3.0])
}

/// A study of `views` at 12.5 frames/s without a CT.
fn study_of(name: &str, views: Vec<crate::model::View>) -> crate::model::Study {
    crate::model::Study {
        name: name.into(),
        frame_rate_hz: 12.5,
        ct: None,
        labels: None,
        bones: Vec::new(),
        views,
        source: None,
        landmarks: None,
    }
}

/// The gradient-correlation cost of `model` at parameters `point` of `params` in `views`, at
/// full resolution.
fn full_resolution_cost(
    model: &BoneModel,
    renderer: &CpuRenderer,
    views: &[ViewFrame<'_>],
    params: crate::optim::PoseParameters,
    point: &[f64],
) -> f64 {
    let similarity = crate::metric::Similarity::GradientCorrelation;
    let mut objective =
        Objective::new(model, renderer, views, params, 0, similarity, 24.0).unwrap();
    objective.costs(&[point.to_vec()]).unwrap()[0]
}

/// Start parameters of the registration tests: 3, -2, 2.5 deg and 2, -2.5, 1.5 mm off.
const START_OFFSETS: [f64; 6] = [3.0, -2.0, 2.5, 2.0, -2.5, 1.5];

/// Registers [`bone`] in `images` (seen by [`cameras`]) from [`START_OFFSETS`] off `truth`
/// with `settings`, counting generations; returns the registration, its rotation error
/// (deg) and its centroid's error (mm).
fn register_from_the_start_offsets(
    images: &[Preprocessed; 2],
    truth: Pose,
    settings: &RegistrationSettings,
    generations: &mut usize,
) -> (Registration, f64, f64) {
    let (model, cams) = (bone(), cameras());
    let views = simultaneous_views(&cams, images);
    let params = crate::optim::PoseParameters::new(truth, model.centroid_ct());
    let start = params.pose(&START_OFFSETS);
    let reg = register(
        &model,
        &CpuRenderer::new(),
        &views,
        start,
        settings,
        None,
        &mut |_| *generations += 1,
    )
    .unwrap();
    let c = model.centroid_ct();
    let (deg, mm) = (
        reg.pose.rotation_angle_to_deg(&truth),
        (reg.pose.apply(c) - truth.apply(c)).length(),
    );
    (reg, deg, mm)
}

/// Levels 1 and 0: in 256 px images the finest level must be full resolution to see the
/// long-axis rotation.
pub(super) fn two_levels() -> RegistrationSettings {
    RegistrationSettings {
        levels: vec![1, 0],
        ..Default::default()
    }
}

#[test]
fn registration_recovers_a_perturbed_pose() {
    let truth = truth();
    let images = both_xrays(&bone(), &truth, &cameras());
    let settings = two_levels();
    let mut generations = 0;
    let (reg, rot_err, trans_err) =
        register_from_the_start_offsets(&images, truth, &settings, &mut generations);
    assert!(
        rot_err < 0.3 && trans_err < 0.3,
        "error {rot_err:.3} deg, {trans_err:.3} mm, {reg:?}"
    );
    assert!(reg.cost < 0.1, "{reg:?}");
    assert_eq!(reg.views, 2);
    assert!(generations > 5 && reg.evaluations >= generations * 9);
    // One search shape per level, each a 6 x 6 covariance of trace 6, for the next frame.
    let levels: Vec<u32> = reg.shapes.iter().map(|s| s.level).collect();
    assert_eq!(levels, settings.levels);
    for LevelShape { shape, .. } in &reg.shapes {
        let trace: f64 = (0..6).map(|i| shape[7 * i]).sum();
        assert!(shape.len() == 36 && (trace - 6.0).abs() < 1e-9, "{shape:?}");
    }
}

#[test]
fn registration_with_the_filters_on_recovers_a_perturbed_pose() {
    let model = bone();
    let cams = cameras();
    let truth = truth();
    let options = PreprocessOptions {
        filters: filters::ImageFilters {
            smooth_sigma_px: 1.5,
            edges: true,
            local_contrast_px: 6.0,
        },
        ..PreprocessOptions::default()
    };
    let filtered = cams.map(|c| Preprocessed::new(&xray_frame(&model, &truth, &c), 3, &options));
    let plain = both_xrays(&model, &truth, &cams);
    // The filters are in effect: the same start scores otherwise than without them.
    let params = crate::optim::PoseParameters::new(truth, model.centroid_ct());
    let cost_at_start = |images: &[Preprocessed; 2]| {
        let views = simultaneous_views(&cams, images);
        full_resolution_cost(&model, &CpuRenderer::new(), &views, params, &START_OFFSETS)
    };
    let (with, without) = (cost_at_start(&filtered), cost_at_start(&plain));
    assert!((with - without).abs() > 0.01, "{with} vs {without}");
    let (reg, rot_err, trans_err) =
        register_from_the_start_offsets(&filtered, truth, &two_levels(), &mut 0);
    assert!(
        rot_err < 0.3 && trans_err < 0.3,
        "error {rot_err:.3} deg, {trans_err:.3} mm, {reg:?}"
    );
}

#[test]
fn cancel_returns_within_a_generation() {
    let model = bone();
    let cams = cameras();
    let images = both_xrays(&model, &truth(), &cams);
    let views = simultaneous_views(&cams, &images);
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let mut calls = 0;
    let reg = register(
        &model,
        &CpuRenderer::new(),
        &views,
        truth(),
        &RegistrationSettings::default(),
        Some(&cancel),
        &mut |_| {
            calls += 1;
            if calls == 2 {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        },
    )
    .unwrap();
    assert!(reg.cancelled);
    assert_eq!(calls, 2);
}

#[test]
fn a_bone_outside_both_views_is_an_error() {
    let model = bone();
    let cams = cameras();
    let images = both_xrays(&model, &truth(), &cams);
    let views = simultaneous_views(&cams, &images);
    let far = Pose::from_translation(DVec3::new(500.0, 500.0, 0.0));
    let err = register(
        &model,
        &CpuRenderer::new(),
        &views,
        far,
        &RegistrationSettings::default(),
        None,
        &mut |_| {},
    );
    assert!(matches!(err, Err(TrackError::OutOfView)), "{err:?}");
}

/// The bone at time `t` (s): turning at 12.5 deg/s about a tilted axis through its centroid
/// and drifting at 6.25 mm/s, i.e. 1 deg and 0.5 mm per frame at 12.5 frames/s.
fn moving(model: &BoneModel, t: f64) -> Pose {
    let c = truth().apply(model.centroid_ct());
    let turn = Pose::rotation_about(DVec3::new(0.3, 0.2, 1.0), (12.5 * t).to_radians(), c);
    Pose::from_translation(DVec3::new(6.25, -3.0, 2.0).normalize() * 6.25 * t)
        .then_after(&turn)
        .then_after(&truth())
}

#[test]
fn tracker_follows_motion_with_a_delayed_lat_view() {
    use std::collections::BTreeMap;

    let model = bone();
    let views = moving_views(&model, cameras().into_iter().zip([0.0, 0.04]));
    let study = study_of("moving", views);
    let models = BTreeMap::from([("bone".to_string(), model.clone())]);
    for lag_from in [LagSource::History, LagSource::Candidate] {
        let settings = RegistrationSettings {
            levels: vec![1, 0],
            lag_from,
            ..Default::default()
        };
        track_the_moving_bone(&study, &models, &settings);
    }
}

/// Three calibrated views (multi-plane) are tracked like two: the third, oblique and exposed
/// between the others, takes part in every frame.
#[test]
fn tracker_follows_motion_in_three_views() {
    use std::collections::BTreeMap;

    let model = bone();
    let [ap, lat] = cameras();
    let oblique = camera(DVec3::new(1.0, 1.0, 0.3));
    let views = moving_views(&model, [(ap, 0.0), (lat, 0.04), (oblique, 0.02)]);
    let study = study_of("three views", views);
    let models = BTreeMap::from([("bone".to_string(), model)]);
    track_the_moving_bone(&study, &models, &two_levels());
}

/// Runs `job` on `ctx` to its end (never cancelled) and returns its results; the bone and
/// frame of every `FrameDone` event go to `done` in the order they came.
fn track_to_the_end(
    ctx: &TrackContext<'_>,
    job: &TrackJob,
    done: &mut Vec<(String, usize)>,
) -> Vec<(String, FrameResult)> {
    track(
        ctx,
        job,
        &std::sync::atomic::AtomicBool::new(false),
        &mut |e| {
            if let TrackEvent::FrameDone { bone, result } = e {
                done.push((bone, result.frame));
            }
        },
    )
    .unwrap()
}

/// Views of `model` over frames 0-3 (12.5 Hz) of [`moving`], one per camera, each exposed
/// `offset` s after the frame's time.
fn moving_views(
    model: &BoneModel,
    cameras: impl IntoIterator<Item = (Camera, f64)>,
) -> Vec<crate::model::View> {
    cameras
        .into_iter()
        .enumerate()
        .map(|(i, (camera, offset))| {
            let frames = (0..4)
                .map(|f| xray_frame(model, &moving(model, f as f64 / 12.5 + offset), &camera))
                .collect();
            crate::model::View {
                name: format!("view{i}"),
                camera,
                time_offset_s: offset,
                images: crate::model::XraySequence::new(
                    Box::new(crate::model::xray::InMemoryFrames(frames)),
                    4,
                ),
            }
        })
        .collect()
}

/// Tracks `moving` over frames 0-3 of `study` from its true pose and checks every frame.
fn track_the_moving_bone(
    study: &crate::model::Study,
    models: &std::collections::BTreeMap<String, BoneModel>,
    settings: &RegistrationSettings,
) {
    use std::collections::BTreeMap;
    let model = &models["bone"];
    let rate = study.frame_rate_hz;
    let renderer = CpuRenderer::new();
    let ctx = TrackContext::new(
        study,
        models,
        &renderer,
        settings,
        PreprocessOptions::default(),
    );
    let start = moving(model, 0.0);
    let job = TrackJob {
        bones: vec!["bone".into()],
        from: 0,
        to: 3,
        start_poses: BTreeMap::from([("bone".to_string(), start)]),
        keyframes: BTreeMap::from([("bone".to_string(), BTreeMap::from([(0, start)]))]),
        done: BTreeMap::new(),
    };
    let mut done = Vec::new();
    let results = track_to_the_end(&ctx, &job, &mut done);
    let frames: Vec<usize> = done.iter().map(|(_, f)| *f).collect();
    assert_eq!(frames, [0, 1, 2, 3]);
    assert_eq!(results[0].1.status, FrameStatus::Keyframe);
    let c = model.centroid_ct();
    for (_, r) in &results[1..] {
        let want = moving(model, r.frame as f64 / rate);
        let deg = want.rotation_angle_to_deg(&r.pose);
        let mm = (want.apply(c) - r.pose.apply(c)).length();
        // With the lag from the history, frame 1 has no velocity yet, so its LAT view (half a
        // frame later) is not compensated; from frame 2 on it is (0.41, 0.14, 0.27 deg when
        // written). The lag each candidate implies compensates every frame (0.01-0.08 deg).
        let limit = match settings.lag_from {
            LagSource::History if r.frame == 1 => 0.6,
            LagSource::History => 0.3,
            LagSource::Candidate => 0.15,
        };
        println!(
            "{:?} frame {}: {deg:.3} deg, {mm:.3} mm",
            settings.lag_from, r.frame
        );
        assert!(
            deg < limit && mm < limit,
            "{:?} frame {}: {deg:.3} deg, {mm:.3} mm, {r:?}",
            settings.lag_from,
            r.frame
        );
        assert_eq!(r.status, FrameStatus::Converged, "{r:?}");
    }
}

/// A bone still over frames 0-3 that jumps 8 mm and 6 deg at frame 4, beyond the reach of a
/// narrow search (a 3 deg / 3 mm box): the frame is suspect, its wide retry from the last good
/// pose finds the jump and is kept, though it ends at full resolution and the tracking's polish
/// runs one level coarser (the two costs are compared, and the kept one stored, at the
/// latter), and frame 5 follows.
#[test]
fn a_jump_beyond_the_search_is_found_by_the_wide_retry_and_flagged() {
    use std::collections::BTreeMap;

    let model = bone();
    let c = model.centroid_ct();
    let still = truth();
    let turn = Pose::rotation_about(DVec3::new(0.2, 1.0, 0.3), 6f64.to_radians(), still.apply(c));
    let jumped = Pose::from_translation(DVec3::new(5.0, -4.0, 4.8))
        .then_after(&turn)
        .then_after(&still);
    let pose_at = |f: usize| if f < 4 { still } else { jumped };
    let views = cameras()
        .into_iter()
        .enumerate()
        .map(|(i, camera)| crate::model::View {
            name: format!("view{i}"),
            camera,
            time_offset_s: 0.0,
            images: crate::model::XraySequence::new(
                Box::new(crate::model::xray::InMemoryFrames(
                    (0..6)
                        .map(|f| xray_frame(&model, &pose_at(f), &camera))
                        .collect(),
                )),
                6,
            ),
        })
        .collect();
    let study = study_of("jump", views);
    let models = BTreeMap::from([("bone".to_string(), model.clone())]);
    let settings = RegistrationSettings {
        levels: vec![2, 1],
        axis_polish_level: Some(1),
        sigma: 1.0,
        bound: 3.0,
        ..Default::default()
    };
    let wide = settings.wide();
    assert!(wide.polish_level() < settings.polish_level() && wide.bound > 8.0);
    let renderer = CpuRenderer::new();
    let ctx = TrackContext::new(
        &study,
        &models,
        &renderer,
        &settings,
        PreprocessOptions::default(),
    );
    let job = TrackJob {
        bones: vec!["bone".into()],
        from: 0,
        to: 5,
        start_poses: BTreeMap::from([("bone".to_string(), still)]),
        keyframes: BTreeMap::from([("bone".to_string(), BTreeMap::from([(0, still)]))]),
        done: BTreeMap::new(),
    };
    let results = track_to_the_end(&ctx, &job, &mut Vec::new());
    for (_, r) in &results[1..] {
        let want = pose_at(r.frame);
        let (deg, mm) = (
            want.rotation_angle_to_deg(&r.pose),
            (want.apply(c) - r.pose.apply(c)).length(),
        );
        println!(
            "frame {}: {deg:.3} deg, {mm:.3} mm, cost {:.4}, {:?} {:?}",
            r.frame, r.cost, r.status, r.doubt
        );
        assert!(
            deg < 0.5 && mm < 0.5,
            "frame {}: {deg:.3} deg, {mm:.3} mm",
            r.frame
        );
        let jump = r.frame == 4;
        assert_eq!(r.status == FrameStatus::Suspect, jump, "{r:?}");
        if jump {
            assert!(matches!(r.doubt, Some(Doubt::MotionJump { .. })), "{r:?}");
        }
    }
    // The retry's cost is kept on the scale of the other frames (the tracking's polish
    // level): full resolution scores this scene's jumped pose three times higher.
    let cost = |f: usize| results.iter().find(|(_, r)| r.frame == f).unwrap().1.cost;
    assert!(
        cost(4) < 2.0 * cost(3).max(cost(5)),
        "frame 4 cost {} against {} and {}",
        cost(4),
        cost(3),
        cost(5)
    );
}

/// The lag a candidate implies: the bone keeps the velocity from its earlier pose to the
/// candidate, forwards or backwards in time, and the first view sees the candidate itself.
#[test]
fn the_implied_lag_carries_the_candidates_own_velocity() {
    let model = bone();
    let c = model.centroid_ct();
    let at = |t: f64| moving(&model, t / 12.5);
    let implied = |previous: f64, fraction: f64| ExposureLag::Implied {
        previous: at(previous),
        frames: 2.0 - previous,
        fraction,
        pivot_ct: c,
    };
    // Frame 2 with the previous pose at frame 1 (or 3, tracking backwards): half a frame
    // later the bone is near its pose at frame 2.5 (the motion is a steady screw).
    for previous in [1.0, 3.0] {
        let seen = implied(previous, 0.5).seen(&at(2.0));
        let want = at(2.5);
        assert!(want.rotation_angle_to_deg(&seen) < 0.05, "{previous}");
        assert!(
            (want.apply(c) - seen.apply(c)).length() < 0.05,
            "{previous}"
        );
        let first = implied(previous, 0.0).seen(&at(2.0));
        assert!(first.matrix().abs_diff_eq(at(2.0).matrix(), 1e-9));
    }
    // A candidate that has not moved implies no lag.
    let still = ExposureLag::Implied {
        previous: at(2.0),
        frames: 1.0,
        fraction: 0.5,
        pivot_ct: c,
    }
    .seen(&at(2.0));
    assert!(still.matrix().abs_diff_eq(at(2.0).matrix(), 1e-9));
}

/// Two overlapping bones in the X-rays: scored alone, the first bone's DRR explains only part
/// of the image; with the second bone's DRR as the background the truth matches almost
/// exactly, and still better than a pose 1 mm away.
#[test]
fn other_bones_in_the_background_explain_the_overlap() {
    let model = bone();
    let cams = cameras();
    let a = truth();
    let b = crossing();
    let images: Vec<Preprocessed> = cams
        .iter()
        .map(|cam| Preprocessed::new(&scene_frame(&model, &[a, b], cam), 1, &Default::default()))
        .collect();
    let others = [(&model, b)];
    let renderer = CpuRenderer::new();
    let cost_at = |with_others: bool, pose: Pose| {
        let views: Vec<ViewFrame<'_>> = cams
            .iter()
            .zip(&images)
            .map(|(camera, image)| ViewFrame {
                camera,
                image,
                lag: ExposureLag::Fixed(Pose::IDENTITY),
                others: if with_others { &others[..] } else { &[] },
            })
            .collect();
        let params = crate::optim::PoseParameters::new(a, model.centroid_ct());
        full_resolution_cost(&model, &renderer, &views, params, &params.parameters(&pose))
    };
    let alone = cost_at(false, a);
    let modelled = cost_at(true, a);
    let off = cost_at(
        true,
        Pose::from_translation(DVec3::new(1.0, 0.0, 0.0)).then_after(&a),
    );
    assert!(modelled < 0.05, "cost with the other bone {modelled}");
    assert!(
        alone > modelled + 0.1,
        "alone {alone} vs modelled {modelled}"
    );
    assert!(off > modelled + 0.02, "1 mm off {off} vs truth {modelled}");
}

#[test]
fn an_earlier_bone_is_polished_again_once_the_later_ones_have_their_results() {
    use crate::model::xray::InMemoryFrames;
    use crate::model::{View, XraySequence};
    use std::collections::BTreeMap;

    let model = bone();
    let cams = cameras();
    let a = truth();
    // Bone b turns and shifts between the frames; a stays.
    let b0 = crossing();
    let c = b0.apply(model.centroid_ct());
    let b1 = Pose::from_translation(DVec3::new(0.8, -0.5, 0.6))
        .then_after(&Pose::rotation_about(
            DVec3::new(0.2, 1.0, 0.3),
            2f64.to_radians(),
            c,
        ))
        .then_after(&b0);
    let views = cams
        .iter()
        .enumerate()
        .map(|(i, camera)| View {
            name: format!("view{i}"),
            camera: *camera,
            time_offset_s: 0.0,
            images: XraySequence::new(
                Box::new(InMemoryFrames(vec![
                    scene_frame(&model, &[a, b0], camera),
                    scene_frame(&model, &[a, b1], camera),
                ])),
                2,
            ),
        })
        .collect();
    let study = study_of("two bones", views);
    let models = BTreeMap::from([("a".to_string(), model.clone()), ("b".to_string(), model)]);
    let settings = RegistrationSettings {
        levels: vec![1, 0],
        ..Default::default()
    };
    let renderer = CpuRenderer::new();
    let ctx = TrackContext::new(&study, &models, &renderer, &settings, Default::default());
    let starts = BTreeMap::from([("a".to_string(), a), ("b".to_string(), b0)]);
    let job = TrackJob {
        bones: vec!["a".into(), "b".into()],
        from: 0,
        to: 1,
        start_poses: starts.clone(),
        keyframes: starts
            .into_iter()
            .map(|(k, p)| (k, BTreeMap::from([(0, p)])))
            .collect(),
        done: BTreeMap::new(),
    };
    let mut done = Vec::new();
    let results = track_to_the_end(&ctx, &job, &mut done);
    // Each frame's results are reported once all its bones are done.
    let order: Vec<(&str, usize)> = done.iter().map(|(b, f)| (b.as_str(), *f)).collect();
    assert_eq!(order, [("a", 0), ("b", 0), ("a", 1), ("b", 1)]);
    let centroid = models["a"].centroid_ct();
    for ((bone, r), want) in results[2..].iter().zip([a, b1]) {
        let deg = want.rotation_angle_to_deg(&r.pose);
        let mm = (want.apply(centroid) - r.pose.apply(centroid)).length();
        println!(
            "{bone}: {deg:.3} deg, {mm:.3} mm, {} evaluations",
            r.evaluations
        );
        // Without the second polish a ends 0.23 deg off (b at its old pose in the background);
        // with it 0.14 deg, 0.03 mm (0.1 deg rendered without binning along the rays: the
        // X-rays here are DRRs of the unbinned model, an exact match binning gives up).
        assert!(deg < 0.15 && mm < 0.1, "{bone}: {deg:.3} deg, {mm:.3} mm");
    }
}

/// The bar at the truth, its cameras, its long axis in the lab and the pose parameters about
/// the truth (for starts turned about that axis).
fn bar_and_long_axis() -> (
    BoneModel,
    [Camera; 2],
    Pose,
    DVec3,
    crate::optim::PoseParameters,
) {
    let model = bone();
    let axes = *model.principal_axes().expect("the bar has principal axes");
    let truth = truth();
    let long_axis = truth.rotation * axes.axes[0];
    let params = crate::optim::PoseParameters::new(truth, model.centroid_ct());
    (model, cameras(), truth, long_axis, params)
}

#[test]
fn the_long_axis_polish_finds_a_turn_the_search_left() {
    let (model, cams, truth, long_axis, params) = bar_and_long_axis();
    let images = both_xrays(&model, &truth, &cams);
    let views = simultaneous_views(&cams, &images);
    let turned = |deg: f64| {
        let r = long_axis * deg;
        params.pose(&[r.x, r.y, r.z, 0.0, 0.0, 0.0])
    };
    // A CMA-ES that barely moves (one generation of tiny steps): what is put right is the
    // polish's doing.
    let settings = RegistrationSettings {
        levels: vec![0],
        sigma: 0.01,
        max_generations: 1,
        ..Default::default()
    };
    let renderer = CpuRenderer::new();
    let run = |start: Pose, settings: &RegistrationSettings| {
        register(
            &model,
            &renderer,
            &views,
            start,
            settings,
            None,
            &mut |_| {},
        )
        .unwrap()
    };
    // 4 deg off: inside the first grid.
    let polished = run(turned(4.0), &settings);
    let err = polished.pose.rotation_angle_to_deg(&truth);
    assert!(err < 0.5, "polished: {err:.2} deg, {polished:?}");
    assert!(!polished.axis_unresolved);
    let unpolished = run(
        turned(4.0),
        &RegistrationSettings {
            axis_polish_deg: 0.0,
            ..settings.clone()
        },
    );
    let err0 = unpolished.pose.rotation_angle_to_deg(&truth);
    assert!(err0 > 3.0, "without the polish: {err0:.2} deg");
    assert!(polished.cost < unpolished.cost);
    assert!(polished.evaluations <= unpolished.evaluations + 12);
    // 11 deg off: past the first grid's end, found by extending it.
    let far = run(turned(-11.0), &settings);
    let err = far.pose.rotation_angle_to_deg(&truth);
    assert!(err < 0.5 && !far.axis_unresolved, "{err:.2} deg, {far:?}");
    // 40 deg off: beyond every extension, and said so.
    let lost = run(turned(40.0), &settings);
    assert!(lost.axis_unresolved, "{lost:?}");
}

#[test]
fn the_settle_search_places_the_other_parameters_for_the_polished_turn() {
    let (model, cams, truth, long_axis, params) = bar_and_long_axis();
    let images = both_xrays(&model, &truth, &cams);
    let views = simultaneous_views(&cams, &images);
    // 4 deg off about the long axis, for the polish, and 1 mm off across it, which the
    // polish cannot put right.
    let r = long_axis * 4.0;
    let start = params.pose(&[r.x, r.y, r.z, 0.6, -0.5, 0.6]);
    // A CMA-ES that stops after its first generation: what is put right is the polish's
    // and the settle search's doing.
    let settings = RegistrationSettings {
        levels: vec![0],
        sigma: 1.0,
        max_generations: 1,
        ..Default::default()
    };
    let renderer = CpuRenderer::new();
    let c = model.centroid_ct();
    let run = |settle_generations: usize| {
        let settings = RegistrationSettings {
            settle_generations,
            ..settings.clone()
        };
        let reg = register(
            &model,
            &renderer,
            &views,
            start,
            &settings,
            None,
            &mut |_| {},
        );
        let reg = reg.unwrap();
        let deg = reg.pose.rotation_angle_to_deg(&truth);
        let mm = (reg.pose.apply(c) - truth.apply(c)).length();
        (reg, deg, mm)
    };
    let (polished, _, mm0) = run(0);
    assert!(mm0 > 0.5, "without the settle: {mm0:.2} mm, {polished:?}");
    let (settled, deg, mm) = run(40);
    assert!(
        deg < 0.3 && mm < 0.2,
        "{deg:.2} deg, {mm:.2} mm, {settled:?}"
    );
    assert!(settled.cost < polished.cost);
    assert!(settled.evaluations > polished.evaluations + 100);
    let levels: Vec<u32> = settled.shapes.iter().map(|s| s.level).collect();
    assert_eq!(levels, [0, 0], "the search's shape, then the settle's");
}

#[test]
fn a_settings_file_overrides_only_the_fields_it_names() {
    let base = RegistrationSettings::for_image_width(1024);
    let read = |json: &str| RegistrationSettings::from_json_over(json, &base);
    let polish = read(r#"{"axis_polish_level": 0}"#).unwrap();
    assert_eq!(polish.axis_polish_level, Some(0));
    assert_eq!(
        RegistrationSettings {
            axis_polish_level: base.axis_polish_level,
            ..polish
        },
        base
    );
    assert_eq!(read("{}").unwrap(), base);
    assert_ne!(base, RegistrationSettings::default());
    assert!(
        read(r#"{"levels": [1], "max_generations": 7}"#)
            .is_ok_and(|s| s.levels == [1] && s.max_generations == 7 && s.sigma == base.sigma)
    );
    assert!(read(r#"{"generations": 7}"#).is_err(), "unknown field");
    assert!(read("[1, 2]").is_err(), "not an object");
    assert!(read(r#"{"sigma": "wide"}"#).is_err(), "wrong type");
}

#[test]
fn the_defaults_search_two_levels_the_finer_at_least_256_px_across() {
    let settings = RegistrationSettings::for_image_width(1024);
    assert_eq!(settings.levels, [3, 2]);
    assert_eq!(RegistrationSettings::for_image_width(200).levels, [1, 0]);
    let wide = settings.wide();
    assert_eq!(
        wide.levels, settings.levels,
        "first frames search the same levels"
    );
    assert!(wide.restarts >= 8 && wide.sigma >= 5.0 && wide.bound >= 25.0);
    assert_eq!(
        wide.polish_level(),
        0,
        "first frames polish at full resolution"
    );
    assert_eq!(RegistrationSettings::default().settle_generations, 0);
    assert!(
        settings.settle_generations > 0 && wide.settle_generations > settings.settle_generations
    );
}

#[test]
fn the_first_frames_after_a_start_can_be_polished_at_full_resolution() {
    let settings = RegistrationSettings {
        early_full_resolution_frames: 2,
        ..RegistrationSettings::for_image_width(1024)
    };
    assert_eq!(settings.polish_level(), 1);
    assert_eq!(settings.for_frame(0), settings.wide());
    for results in [1, 2] {
        let early = settings.for_frame(results);
        assert_eq!(early.polish_level(), 0, "{results}");
        assert_eq!(
            RegistrationSettings {
                axis_polish_level: settings.axis_polish_level,
                ..early
            },
            settings,
            "only the polish level changes"
        );
    }
    assert_eq!(settings.for_frame(3), settings);
    let default = RegistrationSettings::for_image_width(1024);
    assert_eq!(default.for_frame(3).polish_level(), 0, "three by default");
    assert_eq!(default.for_frame(4), default);
    let off = RegistrationSettings::default();
    assert_eq!(off.for_frame(1), off, "off in the plain defaults");
}

#[test]
fn settings_problems_are_named() {
    let ok = RegistrationSettings::for_image_width(1024);
    assert_eq!(ok.problem(1024, 1024), None);
    assert_eq!(ok.wide().problem(1024, 1024), None);
    let with = |json: &str| {
        RegistrationSettings::from_json_over(json, &ok)
            .unwrap()
            .problem(1024, 768)
            .unwrap_or_default()
    };
    assert!(with(r#"{"levels":[13]}"#).contains("level 13"));
    assert!(
        with(r#"{"levels":[6]}"#).contains("level 6"),
        "768 px >> 6 = 12 px"
    );
    assert_eq!(with(r#"{"levels":[5]}"#), "");
    assert!(with(r#"{"levels":[]}"#).contains("empty"));
    assert!(with(r#"{"sigma":0}"#).contains("sigma"));
    assert!(with(r#"{"tol_x":-1}"#).contains("tol_x"));
    assert!(with(r#"{"levels":[2,1],"axis_polish_level":3}"#).contains("axis_polish_level"));
    assert!(with(r#"{"population":1}"#).contains("population"));
    assert!(with(r#"{"max_generations":0}"#).contains("max_generations"));
}
