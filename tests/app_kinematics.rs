//! The app's kinematics parts driven through egui_kittest on the small demos: joint angles of
//! the radius relative to the humerus by default, the same numbers as `biplane kinematics`,
//! smoothing beside the raw curve, truth loaded as comparison poses (dashed curves, a
//! per-frame difference, kept in the project file); the simulated multiple-CT curve on the
//! `plri-dislocation` point path, which misses the dislocation; and a landmark picked by
//! clicking the same point in the AP and LAT views, triangulated into CT coordinates and
//! saved to the study's landmark file, with a suggested landmark confirmed. Screenshots go to
//! `screenshots/app-joint-angles.png` and `screenshots/app-multict.png`; without a wgpu
//! adapter they are skipped with the reason.

use std::path::Path;
use std::time::{Duration, Instant};

use biplane::app::series::PointChoice;
use biplane::app::{StudySource, TrackScope};
use biplane::io::pose_csv::read_pose_csv;
use biplane::kinematics::LandmarkSource;
use biplane::kinematics::landmarks::{RADIAL_HEAD_CENTRE, read_landmarks};
use biplane::kinematics::report::{KinematicsOptions, kinematics};
use biplane::model::Pose;
use biplane::phantom::cache::cached_demo;
use biplane::phantom::{DemoOptions, DemoSize, Trial};
use egui::{Event, PointerButton, Pos2, vec2};
use egui_kittest::kittest::Queryable;
use glam::DVec3;

mod app_common;

use app_common::{
    AppHarness, app, app_mut, grab_ap_arrow, screenshot, small_demo, wait_for_plots, wait_until,
};

/// The app opened on `study`, loaded and showing its full-resolution overlays.
fn open_app(study: &Path) -> AppHarness {
    app_common::open_app(StudySource::Path(study.to_path_buf()))
}

fn select(h: &mut AppHarness, name: &str) {
    h.get_all_by_label(name)
        .next()
        .unwrap_or_else(|| panic!("the {name} row"))
        .click();
    h.step();
    let s = app(h).state().expect("a study is open");
    assert_eq!(s.bones[s.selected.expect("a bone is selected")].name, name);
}

/// Sets every bone's pose in every frame from the demo's `truth.csv` (a perfect tracking).
fn pose_from_truth(h: &mut AppHarness, study: &Path) {
    let truth = read_pose_csv(&study.with_file_name("truth.csv")).expect("the demo's truth");
    let s = app_mut(h).state_mut().expect("a study is open");
    for r in &truth.rows {
        if let Some(b) = s.bone_index(&r.bone)
            && r.frame < s.frame_count
        {
            s.set_initial_pose(b, r.frame, r.pose);
        }
    }
    h.step();
    h.step();
}

/// A primary click at `pos`.
fn click_at(h: &mut AppHarness, pos: Pos2) {
    h.hover_at(pos);
    h.step();
    for pressed in [true, false] {
        h.event(Event::PointerButton {
            pos,
            button: PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
    }
    h.step();
    h.step();
}

#[test]
fn joint_angles_by_default_with_truth_as_comparison_and_smoothing() {
    let demo = small_demo(Trial::PlriDislocation);
    let study = demo.study.clone();
    let mut h = open_app(&study);
    select(&mut h, "radius");
    // Poses of frames 0-11 from the truth, moved 1 mm (and 0 degrees) in frame 5 so that the
    // comparison readout has something to measure.
    let truth_path = study.with_file_name("truth.csv");
    let truth = read_pose_csv(&truth_path).unwrap();
    let s = app_mut(&mut h).state_mut().unwrap();
    let radius = s.bone_index("radius").unwrap();
    for r in truth.rows.iter().filter(|r| r.frame < 12) {
        let b = s.bone_index(&r.bone).unwrap();
        let pose = if b == radius && r.frame == 5 {
            Pose::from_translation(DVec3::new(0.0, 1.0, 0.0)).then_after(&r.pose)
        } else {
            r.pose
        };
        s.set_initial_pose(b, r.frame, pose);
    }
    h.step();
    h.step();

    wait_for_plots(&mut h);
    // By default the radius is plotted relative to the humerus, from the report that
    // `biplane kinematics` writes.
    let report = app(&h)
        .kinematics_report()
        .expect("the elbow's report")
        .clone();
    assert_eq!(report.pair.moving, "radius");
    assert_eq!(report.pair.reference, "humerus");
    assert_eq!(report.rows.len(), 12);
    assert_eq!(report.point, RADIAL_HEAD_CENTRE);
    assert!(
        report.rows.iter().all(|r| r.pronation_deg.is_some()),
        "pronation of the radius relative to the ulna beside the elbow angles"
    );
    let landmarks = app(&h).landmarks().expect("suggested landmarks").clone();
    let direct = kinematics(
        app(&h).study().unwrap(),
        &landmarks,
        &app(&h).state().unwrap().pose_table(),
        &KinematicsOptions::default(),
    )
    .unwrap();
    assert_eq!(
        direct.rows, report.rows,
        "the same numbers as biplane kinematics"
    );

    // Truth as comparison: dashed curves over all 25 frames, the readout of frame 5.
    assert!(app_mut(&mut h).load_comparison(&truth_path));
    app_mut(&mut h).state_mut().unwrap().set_frame(5);
    h.step();
    h.step();
    wait_for_plots(&mut h);
    let c = app(&h).comparison_kinematics().expect("comparison curves");
    let c_report = c.report.as_ref().expect("the comparison's report");
    assert_eq!(c_report.rows.len(), 25);
    for (a, b) in report.rows.iter().zip(&c_report.rows) {
        let off = if a.frame == 5 { 1.0 } else { 0.0 };
        let d = (DVec3::from_array(a.point_mm) - DVec3::from_array(b.point_mm)).length();
        assert!((d - off).abs() < 1e-6, "frame {}: {d}", a.frame);
    }
    let (deg, mm) = app(&h).comparison_difference().expect("a readout");
    assert!(deg.abs() < 1e-6 && (mm - 1.0).abs() < 1e-9, "{deg} {mm}");
    h.get_by_label_contains("radius vs comparison: 0.00 deg, 1.00 mm");
    let project = app(&h).project().unwrap();
    assert_eq!(
        project.comparison_poses.as_deref(),
        Some(truth_path.as_path())
    );

    // Smoothing: a low-pass copy beside the raw values, which stay.
    app_mut(&mut h).plots_mut().unwrap().curves.smooth_hz = 2.0;
    h.step();
    h.step();
    wait_for_plots(&mut h);
    let smoothed = app(&h).kinematics_report().unwrap().clone();
    assert_eq!(smoothed.rows, report.rows, "raw kept");
    let sm = smoothed.smoothed.as_ref().expect("smoothed rows");
    let bump = |rows: &[biplane::kinematics::report::KinematicsRow]| {
        (DVec3::from_array(rows[5].point_mm) - DVec3::from_array(rows[4].point_mm)).length()
    };
    assert!(
        bump(sm) < 0.5 * bump(&smoothed.rows),
        "the 1 mm bump is smoothed"
    );

    // A typed CT point: the radial head centre typed in gives the same path.
    let head = landmarks
        .get("radius", RADIAL_HEAD_CENTRE)
        .unwrap()
        .position_mm;
    app_mut(&mut h).plots_mut().unwrap().curves = biplane::app::series::CurveOptions {
        point: PointChoice::Typed(head.to_array()),
        smooth_hz: 0.0,
    };
    h.step();
    h.step();
    wait_for_plots(&mut h);
    let typed = app(&h).kinematics_report().unwrap().clone();
    assert_eq!(typed.point, biplane::app::series::TYPED_POINT);
    for (a, b) in typed.rows.iter().zip(&report.rows) {
        assert_eq!(a.point_mm, b.point_mm);
    }
    app_mut(&mut h).plots_mut().unwrap().curves = Default::default();

    // Track the radius over frames 0-4 from its frame-0 pose, in the worker (humerus and ulna
    // stay at the truth; about 13 s a bone-frame on two CPU cores): the dashed truth lies
    // beside the tracked joint angles.
    let s = app_mut(&mut h).state_mut().unwrap();
    for f in 1..12 {
        s.restore(radius, f, None);
    }
    h.step();
    assert!(app_mut(&mut h).start_tracking(TrackScope::Selected, 0, 4));
    let start = Instant::now();
    wait_until(&mut h, Duration::from_secs(600), "tracking", |a| {
        !a.is_tracking()
    });
    println!(
        "tracked the radius over 5 frames in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    h.step();
    wait_for_plots(&mut h);
    let tracked = app(&h).kinematics_report().unwrap().clone();
    let truth_rows = &app(&h)
        .comparison_kinematics()
        .and_then(|k| k.report.as_ref())
        .unwrap()
        .rows;
    let worst = |f: &dyn Fn(&biplane::kinematics::report::KinematicsRow) -> f64| {
        tracked
            .rows
            .iter()
            .map(|r| (f(r) - f(&truth_rows[r.frame])).abs())
            .fold(0.0, f64::max)
    };
    let errors = [
        worst(&|r| r.flexion_deg),
        worst(&|r| r.varus_deg),
        worst(&|r| r.rotation_deg),
    ];
    println!(
        "tracked vs truth, radius relative to humerus, frames 0-4: largest error flexion \
         {:.2}, varus {:.2}, rotation {:.2} deg",
        errors[0], errors[1], errors[2]
    );
    assert_eq!(tracked.rows.len(), 5);
    // Measured on the small PLRI demo (seed 1), the same in repeated runs: flexion 0.13 and
    // varus 0.08 deg at worst; the rotation about the radius's long axis, which its outline
    // shows least, 3.26 deg (frames 0-4: 3.26, 2.71, 2.31, 0.69, 2.08). The bounds are about
    // 3 times the well-seen angles and 1.5 times the long-axis rotation.
    assert!(errors[0] < 0.4, "flexion {errors:?}");
    assert!(errors[1] < 0.25, "varus {errors:?}");
    assert!(errors[2] < 5.0, "rotation {errors:?}");
    app_mut(&mut h).state_mut().unwrap().set_frame(4);
    h.step();
    screenshot(&mut h, "app-joint-angles.png");
}

/// Dragging an arrow of the gizmo on the full 125-frame demo (every bone posed from the truth,
/// the radius plotted relative to the humerus) with the plots shown, measuring the UI frame
/// time. The figures go to the output; only a loose sanity bound is asserted (shared machines
/// vary). The full demo takes minutes to generate the first time (then cached by
/// `cached_demo`), so run on request:
/// `xvfb-run -a cargo test --release --test app_kinematics -- --ignored --nocapture`.
#[test]
#[ignore = "generates the full demo (minutes) the first time"]
fn dragging_the_gizmo_on_the_full_demo_with_the_plots_shown() {
    let study = cached_demo(
        &DemoOptions::new(Trial::PhantomRotation, DemoSize::Full, 1),
        &mut |_, _| {},
    )
    .unwrap();
    let mut h = open_app(&study);
    pose_from_truth(&mut h, &study);
    select(&mut h, "radius");
    wait_for_plots(&mut h);
    assert_eq!(app(&h).state().unwrap().frame_count, 125);
    let rows = |h: &AppHarness| app(h).kinematics_report().map(|r| r.rows.len());
    assert_eq!(
        rows(&h),
        Some(125),
        "the radius relative to the humerus, every frame"
    );
    // What each drag step costs where the series are computed: the report of every frame.
    let landmarks = app(&h).landmarks().expect("suggested landmarks").clone();
    let table = app(&h).state().unwrap().pose_table();
    let start = Instant::now();
    let reps = 5;
    for _ in 0..reps {
        kinematics(
            app(&h).study().unwrap(),
            &landmarks,
            &table,
            &KinematicsOptions::default(),
        )
        .unwrap();
    }
    println!(
        "the kinematics report of the 125 frames: {:.1} ms",
        start.elapsed().as_secs_f64() * 1e3 / f64::from(reps)
    );
    let from = grab_ap_arrow(&mut h);
    let radius_pose = |h: &AppHarness| {
        let s = app(h).state().unwrap();
        s.pose_at(s.bone_index("radius").unwrap(), s.current_frame)
    };
    let before = radius_pose(&h);
    app_mut(&mut h).frame_stats();
    let steps = 60;
    for k in 1..=steps {
        h.hover_at(from + vec2(0.5 * k as f32, 0.3 * k as f32));
        h.step();
    }
    let stats = app_mut(&mut h).frame_stats();
    h.drop_at(from + vec2(0.5 * steps as f32, 0.3 * steps as f32));
    h.step();
    assert_ne!(radius_pose(&h), before, "the drag moved the radius");
    wait_for_plots(&mut h);
    assert_eq!(rows(&h), Some(125));
    println!(
        "gizmo drag, 125-frame demo, plots shown: UI frame time mean {:.1} ms, max {:.1} ms \
         over {} frames",
        stats.mean_ms, stats.max_ms, stats.frames
    );
    assert!(stats.frames >= steps);
    assert!(
        stats.mean_ms < 160.0 && stats.max_ms < 500.0,
        "{} ms mean, {} ms max",
        stats.mean_ms,
        stats.max_ms
    );
}

#[test]
fn the_multiple_ct_curve_misses_the_dislocation() {
    let demo = small_demo(Trial::PlriDislocation);
    let study = demo.study.clone();
    let mut h = open_app(&study);
    select(&mut h, "radius");
    pose_from_truth(&mut h, &study);
    wait_for_plots(&mut h);
    let report = app(&h).kinematics_report().expect("the point path").clone();
    assert_eq!(report.rows.len(), 25);
    assert_eq!(report.events.len(), 1, "{:?}", report.events);
    let e = report.events[0];
    assert!(e.start_s > 1.0 && e.start_s < 2.0, "{e:?}");
    assert!(e.displacement_mm > 10.0, "{e:?}");

    app_mut(&mut h).plots_mut().unwrap().multict = true;
    h.step();
    h.step();
    wait_for_plots(&mut h);
    let describe = |m: &biplane::kinematics::multict_report::MultiCtReport| {
        format!(
            "keys {:?}: max deviation {:.2} mm at {:.2} s; events tracked {:?}; multiple CT {:?}",
            m.key_frames, m.max_deviation_mm, m.max_deviation_s, m.events_tracked, m.events_multict
        )
    };
    // The default keys of the 2 s small demo lie 0.48 s apart, two of them just before and
    // after the dislocation: the interpolation follows it, slowly and smeared.
    let m = app(&h).multict_report().expect("the multiple-CT curve");
    println!("{}", describe(m));
    assert_eq!(
        m.key_frames,
        vec![0, 6, 12, 18, 24],
        "first, 1/4, 1/2, 3/4, last"
    );
    assert_eq!(m.events_tracked.len(), 1);
    assert!(m.max_deviation_mm > 3.0, "{}", describe(m));
    h.get_by_label_contains("max deviation");

    // Keys about a second apart, as the reference's five over its 4.8 s trial: the
    // dislocation falls between two of them and is missed.
    app_mut(&mut h).plots_mut().unwrap().key_frames = "0, 12, 24".into();
    h.step();
    h.step();
    wait_for_plots(&mut h);
    let m = app(&h).multict_report().unwrap();
    println!("{}", describe(m));
    assert_eq!(m.key_frames, vec![0, 12, 24]);
    assert!(m.max_deviation_mm > 9.5, "{}", describe(m));
    assert!(m.events_multict.is_empty(), "{}", describe(m));
    let worst = (m.max_deviation_s * 12.5).round() as usize;

    // A frame without poses is refused with a reason.
    app_mut(&mut h).plots_mut().unwrap().key_frames = "0, 99".into();
    h.step();
    h.step();
    wait_for_plots(&mut h);
    assert!(app(&h).multict_report().is_none());
    h.get_by_label_contains("frame 99");
    app_mut(&mut h).plots_mut().unwrap().key_frames = "0, 12, 24".into();
    app_mut(&mut h).state_mut().unwrap().set_frame(worst);
    h.step();
    screenshot(&mut h, "app-multict.png");
}

#[test]
fn a_landmark_clicked_in_both_views_is_triangulated_and_saved_to_the_study() {
    let demo = small_demo(Trial::PhantomRotation);
    let study = demo.study.clone();
    let mut h = open_app(&study);
    select(&mut h, "radius");
    h.get_by_label("Landmarks").click();
    h.step();
    // The target: 10 mm from the suggested radial head centre, seen at the frame-0 pose.
    let head = app(&h)
        .landmarks()
        .and_then(|s| s.get("radius", RADIAL_HEAD_CENTRE))
        .expect("a suggested radial head centre")
        .position_mm;
    let target = head + DVec3::new(0.0, 0.0, 10.0);
    let s = app(&h).state().unwrap();
    let pose = s.pose_at(s.selected.unwrap(), 0).unwrap();
    let px: Vec<_> = app(&h)
        .study()
        .unwrap()
        .views
        .iter()
        .map(|v| v.camera.project(pose.apply(target)).unwrap())
        .collect();

    h.get_by_role(egui::accesskit::Role::TextInput).click();
    h.step();
    h.get_by_role(egui::accesskit::Role::TextInput)
        .type_text("tip");
    h.step();
    assert_eq!(app(&h).landmarks_panel().unwrap().name, "tip");
    h.get_by_label("Pick in views").click();
    h.step();
    h.get_by_label_contains("click the feature in");
    for (v, p) in px.iter().enumerate() {
        let at = app(&h)
            .view_screen_pos(v, *p)
            .expect("the view is on screen");
        click_at(&mut h, at);
    }
    let set = app(&h).landmarks().unwrap();
    let picked = set.get("radius", "tip").expect("the picked landmark");
    assert_eq!(picked.source, LandmarkSource::Picked);
    let err = (picked.position_mm - target).length();
    assert!(
        err < 0.2,
        "triangulated {:?} vs {target} ({err} mm)",
        picked.position_mm
    );
    println!("two-view pick: {err:.3} mm from the target");

    // Saved beside the study and named in its study.json, which the loader then reads.
    let file = study.with_file_name("landmarks.json");
    let saved = read_landmarks(&file).unwrap();
    assert_eq!(saved.get("radius", "tip"), Some(picked));
    let opened = biplane::io::study_file::load_study(&study).unwrap();
    assert_eq!(opened.landmarks.as_deref(), Some(file.as_path()));
    h.get_by_label_contains("saved to");

    // A pick whose second click comes at another frame is refused: the bone moved.
    h.get_by_label("Pick in views").click();
    h.step();
    let at = app(&h).view_screen_pos(0, px[0]).expect("the AP view");
    click_at(&mut h, at);
    app_mut(&mut h).state_mut().expect("a study").set_frame(1);
    h.step();
    let at = app(&h).view_screen_pos(1, px[1]).expect("the LAT view");
    click_at(&mut h, at);
    h.get_by_label_contains("changed between the clicks");
    assert_eq!(
        app(&h).landmarks().and_then(|s| s.get("radius", "tip")),
        Some(
            &saved
                .get("radius", "tip")
                .cloned()
                .expect("still the first pick")
        )
    );

    // Confirming a suggestion makes it picked, in the file too.
    h.get_all_by_label("Confirm")
        .next()
        .expect("a suggestion")
        .click();
    h.step();
    let saved = read_landmarks(&file).unwrap();
    let picked_count = |set: &biplane::kinematics::LandmarkSet| {
        set.landmarks
            .iter()
            .filter(|l| l.bone == "radius" && l.source == LandmarkSource::Picked)
            .count()
    };
    assert_eq!(
        picked_count(&saved),
        2,
        "the pick and the confirmed suggestion"
    );
    assert_eq!(app(&h).landmarks().map(picked_count), Some(2));
}
