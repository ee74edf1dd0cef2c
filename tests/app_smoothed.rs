//! The app's smoothed trajectory toggle driven through egui_kittest on the small
//! phantom-rotation demo: eight frames of the radius given to the app as tracker results (the
//! demo truth off by a zigzag, with standard deviations, one frame much less sure), the toggle
//! switched on in the Tracking panel; the views then show, frame by frame, exactly the poses
//! `smooth_table` gives for the app's pose table, the raw table stays as it was, the smoothed
//! pose CSV exports, switching back to raw shows the raw poses exactly, a hand-set frame makes
//! the smoother refuse with its reason shown (no panic, the raw shown), and making it a
//! keyframe recomputes the trajectory with that frame held; the comparison readout measures
//! the smoothed pose, pose edits wait for the raw trajectory, and the toggle is saved in the
//! project. Writes
//! `screenshots/app-smoothed.png` (smoothed, the raw curves faint behind) when wgpu can
//! render.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use biplane::app::StudySource;
use biplane::app::state::moved;
use biplane::io::pose_csv::{PoseTable, read_pose_csv};
use biplane::model::Pose;
use biplane::phantom::Trial;
use biplane::track::smooth::file::bone_geometry;
use biplane::track::smooth::{SmoothOptions, smooth_table};
use biplane::track::uncertainty::Uncertainty;
use biplane::track::{FrameResult, FrameStatus};
use egui::accesskit::Role;
use egui_kittest::kittest::Queryable;

mod app_common;

use app_common::{
    AppHarness, app, app_mut, open_app, screenshot, small_demo, wait_for_plots, wait_until,
};

/// The frames of the radius given as tracked.
const FRAMES: usize = 8;

/// What `smooth_table` makes of `table` for the radius.
fn expected(h: &AppHarness, table: &PoseTable) -> PoseTable {
    let study = app(h).study().expect("a study is open");
    let geometry = bone_geometry(study, &["radius".to_string()]).expect("the radius's geometry");
    smooth_table(table, &geometry, &SmoothOptions::default())
        .expect("the smoother takes the table")
        .0
}

/// Steps until the smoothed copy of the poses as they are now is made (or refused); returns
/// how long that took (s).
fn wait_for_smoothing(h: &mut AppHarness) -> f64 {
    let started = Instant::now();
    h.step();
    wait_until(h, Duration::from_secs(60), "the smoothing", |a| {
        !a.is_smoothing()
    });
    started.elapsed().as_secs_f64()
}

/// The angle (deg) and centroid distance (mm) between two poses of a bone.
fn apart(a: &Pose, b: &Pose, c: glam::DVec3) -> (f64, f64) {
    (
        a.rotation_angle_to_deg(b),
        (a.apply(c) - b.apply(c)).length(),
    )
}

#[test]
fn the_smoothed_trajectory_is_shown_exported_and_switched_off_to_the_raw_exactly() {
    let demo = small_demo(Trial::PhantomRotation);
    let truth = read_pose_csv(&demo.study.with_file_name("truth.csv")).unwrap();
    let mut h = open_app(StudySource::Path(demo.study.clone()));
    let state = app(&h).state().unwrap();
    let radius = state.bone_index("radius").expect("the demo has a radius");
    let c = state.bones[radius].centroid_ct;
    // The tracker's results as the worker hands them over: a zigzag of 0.6 deg and 0.4 mm
    // about the truth, 0.3 deg / 0.2 mm sure, frame 4 off by 3 deg and 2 mm but 3 deg / 2 mm
    // unsure.
    {
        let s = app_mut(&mut h).state_mut().unwrap();
        for f in 0..FRAMES {
            let t = truth.pose("radius", f).unwrap().pose;
            let sign = if f % 2 == 0 { 1.0 } else { -1.0 };
            let (deg, mm, sd) = if f == 4 {
                (3.0, 2.0, [3.0, 3.0, 3.0, 2.0, 2.0, 2.0])
            } else {
                (0.6 * sign, 0.4 * sign, [0.3, 0.3, 0.3, 0.2, 0.2, 0.2])
            };
            s.apply_result(
                radius,
                &FrameResult {
                    frame: f,
                    pose: moved(&t, c, &[deg, 0.0, 0.0, mm, 0.0, 0.0]),
                    cost: 0.1,
                    evaluations: 1,
                    ms: 1.0,
                    status: FrameStatus::Converged,
                    doubt: None,
                    uncertainty: Some(Uncertainty { sd }),
                },
            );
        }
        s.selected = Some(radius);
        s.set_frame(4);
    }
    h.step();
    let raw = app(&h).state().unwrap().pose_table();
    let raw_poses: Vec<Pose> = (0..FRAMES)
        .map(|f| app(&h).shown_pose(radius, f).unwrap())
        .collect();
    assert!(app(&h).smoothed_trajectory().is_none(), "off at start");

    h.get_by_label("smoothed (SD-weighted)").click();
    let first = wait_for_smoothing(&mut h);
    println!("first smoothing (bone geometry included) shown after {first:.3} s");
    assert_eq!(app(&h).smoothing_error(), None);
    let want = expected(&h, &raw);
    let shown = app(&h)
        .smoothed_trajectory()
        .expect("the smoothed trajectory");
    assert_eq!(
        shown.bones,
        vec!["radius".to_string()],
        "only the tracked bone"
    );
    assert_eq!(shown.table, want);
    for f in 0..FRAMES {
        let got = app(&h).shown_pose(radius, f).unwrap();
        assert_eq!(got, want.pose("radius", f).unwrap().pose, "frame {f}");
    }
    let truth_4 = truth.pose("radius", 4).unwrap().pose;
    let (raw_deg, raw_mm) = apart(&raw_poses[4], &truth_4, c);
    let (deg, mm) = apart(&app(&h).shown_pose(radius, 4).unwrap(), &truth_4, c);
    println!(
        "frame 4 (unsure): raw {raw_deg:.2} deg, {raw_mm:.2} mm from the truth; smoothed \
         {deg:.2} deg, {mm:.2} mm"
    );
    assert!(
        deg < raw_deg / 2.0 && mm < raw_mm / 2.0,
        "the unsure frame follows its sure neighbours"
    );
    assert_eq!(
        app(&h).state().unwrap().pose_table(),
        raw,
        "the raw poses stay"
    );
    h.get_by_label("trajectory: smoothed (SD-weighted), raw faint");
    h.get_by_label_contains("showing the smoothed trajectory of radius");

    // The smoothed poses export; the raw export is still the raw table.
    let dir = tempfile::tempdir().unwrap();
    let (out, out_raw) = (dir.path().join("s.csv"), dir.path().join("raw.csv"));
    assert!(app_mut(&mut h).export_smoothed_pose_csv(&out));
    assert!(app_mut(&mut h).export_pose_csv(&out_raw));
    let back = read_pose_csv(&out).unwrap();
    for f in 0..FRAMES {
        let (a, b) = (
            back.pose("radius", f).unwrap(),
            want.pose("radius", f).unwrap(),
        );
        assert!(
            a.pose.matrix().abs_diff_eq(b.pose.matrix(), 1e-9),
            "frame {f}"
        );
        assert_eq!(a.extra, b.extra, "frame {f}: the posterior SDs");
    }
    let back_raw = read_pose_csv(&out_raw).unwrap();
    assert_eq!(back_raw.pose("radius", 4).unwrap().pose, raw_poses[4]);

    // The radius in the lab (the demo's humerus has a pose in frame 0 only), the Review
    // panel closed to give the views room.
    app_mut(&mut h).set_plot_reference(None);
    app_mut(&mut h).settings.show_review = false;
    wait_for_plots(&mut h);
    screenshot(&mut h, "app-smoothed.png");

    // Off: the raw poses exactly.
    h.get_by_role_and_label(Role::RadioButton, "raw").click();
    h.step();
    // The pose panel's smoothed-only row goes in the frame after the switch: let the layout
    // settle before the next click.
    h.step();
    assert!(app(&h).smoothed_trajectory().is_none());
    for (f, p) in raw_poses.iter().enumerate() {
        assert_eq!(app(&h).shown_pose(radius, f), Some(*p), "frame {f}");
    }

    // On again, then frame 4 set by hand: the smoother refuses and says why; the raw shows.
    h.get_by_label("smoothed (SD-weighted)").click();
    wait_for_smoothing(&mut h);
    assert!(app(&h).smoothed_trajectory().is_some());
    let by_hand = app(&h).state().unwrap().pose_at(radius, 3).unwrap();
    assert!(
        app_mut(&mut h)
            .state_mut()
            .unwrap()
            .edit_pose(radius, by_hand, false)
    );
    wait_for_smoothing(&mut h);
    let error = app(&h)
        .smoothing_error()
        .expect("a hand-set frame is refused");
    assert!(
        error.contains("frame 4") && error.contains("set by hand"),
        "{error}"
    );
    h.get_by_label_contains("cannot smooth: radius in frame 4");
    assert_eq!(app(&h).shown_pose(radius, 4), Some(by_hand));
    assert!(app(&h).errors().is_empty(), "{:?}", app(&h).errors());

    // Made a keyframe: recomputed, that frame held exactly, the others as smooth_table says.
    assert!(
        app_mut(&mut h)
            .state_mut()
            .unwrap()
            .set_keyframe(radius, true)
    );
    let again = wait_for_smoothing(&mut h);
    println!("recomputed after the keyframe in {again:.3} s");
    assert_eq!(app(&h).smoothing_error(), None);
    assert_eq!(app(&h).shown_pose(radius, 4), Some(by_hand));
    let want = expected(&h, &app(&h).state().unwrap().pose_table());
    let mut moved_by_key = BTreeMap::new();
    for (f, raw_pose) in raw_poses.iter().enumerate() {
        let got = app(&h).shown_pose(radius, f).unwrap();
        assert_eq!(got, want.pose("radius", f).unwrap().pose, "frame {f}");
        moved_by_key.insert(f, apart(&got, raw_pose, c));
    }
    println!("with frame 4 a keyframe, smoothed vs raw (deg, mm): {moved_by_key:?}");

    // The comparison readout measures the pose shown: the smoothed one, and says so.
    let truth_csv = demo.study.with_file_name("truth.csv");
    assert!(app_mut(&mut h).load_comparison(&truth_csv));
    app_mut(&mut h).state_mut().unwrap().set_frame(2);
    wait_for_plots(&mut h);
    let (deg, mm) = app(&h).comparison_difference().expect("a readout");
    let smoothed_2 = app(&h).shown_pose(radius, 2).unwrap();
    let truth_2 = truth.pose("radius", 2).unwrap().pose;
    let want_2 = apart(&smoothed_2, &truth_2, c);
    assert!(
        (deg - want_2.0).abs() < 1e-9 && (mm - want_2.1).abs() < 1e-9,
        "readout {deg} deg / {mm} mm, the smoothed pose is {want_2:?} from the truth"
    );
    let raw_2 = apart(&raw_poses[2], &truth_2, c);
    assert!((deg - raw_2.0).abs() > 1e-3, "not the raw pose's {raw_2:?}");
    h.get_by_label_contains("radius (smoothed) vs comparison");

    // The smoothed trajectory is a view: the gizmo and the nudge keys leave the poses alone
    // and the pose panel offers the raw trajectory to edit.
    let before = app(&h).state().unwrap().pose_table();
    h.key_press(egui::Key::Q);
    h.step();
    assert_eq!(
        app(&h).state().unwrap().pose_table(),
        before,
        "no nudge while smoothed"
    );

    // The toggle is stored in the project and comes back on reopening.
    let project = dir.path().join("smoothed.biplane.json");
    assert!(app_mut(&mut h).save_project(&project));
    let mut reopened = open_app(StudySource::Path(project.clone()));
    wait_for_smoothing(&mut reopened);
    assert!(
        app(&reopened).smoothed_trajectory().is_some(),
        "shown smoothed again after reopening"
    );

    h.get_by_label("show raw to edit").click();
    h.step();
    assert!(app(&h).smoothed_trajectory().is_none(), "raw shown");
    h.key_press(egui::Key::Q);
    h.step();
    assert_ne!(
        app(&h).state().unwrap().pose_table(),
        before,
        "the nudge moves the raw pose"
    );
    assert!(app_mut(&mut h).save_project(&project));
    let reopened = open_app(StudySource::Path(project));
    assert!(
        app(&reopened).smoothed_trajectory().is_none(),
        "and raw after saving with it off"
    );
}
