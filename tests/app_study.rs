//! The desktop app's study handling driven through egui_kittest: File > New study assembles
//! the small demo's parts (dropped onto the fields) into a `study.json` that opens, and shows
//! a calibration that does not fit its images with the file and the reason; closing the window
//! with unsaved work asks Save / Discard / Cancel; an autosave newer than the project is
//! offered at open to recover or discard. Screenshots go to `screenshots/app-*.png` when wgpu
//! can render (llvmpipe on CI).

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use biplane::app::StudySource;
use biplane::app::files::autosave_path;
use biplane::app::gizmo::Handle;
use biplane::app::new_study::StudyPart;
use biplane::app::project_file::{read_project, write_project};
use biplane::io::study_file::{CameraEntry, parse_study_file};
use biplane::model::{BoneRole, Pose};
use biplane::phantom::Trial;
use egui::{Key, Modifiers, Pos2, ViewportCommand, ViewportEvent, ViewportId, vec2};
use egui_kittest::kittest::Queryable;

mod app_common;

use app_common::{AppHarness, DemoCopy, app, app_mut, harness, screenshot, small_demo, wait_until};

/// A private copy of the small phantom-rotation demo.
fn demo_copy() -> DemoCopy {
    small_demo(Trial::PhantomRotation)
}

/// A file dropped from the desktop.
#[derive(Debug)]
struct Dropped(PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

/// Drops `path` onto the field labelled `label`, as a drag from the file manager would.
fn drop_on(h: &mut AppHarness, label: &str, path: &Path) {
    let at = h.get_by_label(label).rect().center();
    h.hover_at(at);
    h.step();
    h.input_mut()
        .dropped_files
        .push(Arc::new(Dropped(path.to_path_buf())));
    h.step();
}

/// The demo's inline cameras written as 3x4 projection matrices `K [R | t]` (a calibration
/// format the study assembly reads), one file per view.
fn projection_files(study: &Path, dir: &Path) -> Vec<PathBuf> {
    let text = std::fs::read_to_string(study).expect("read the demo study");
    let file = parse_study_file(study, &text).expect("parse the demo study");
    file.views
        .iter()
        .map(|v| {
            let CameraEntry::Inline { k, r, t, .. } = &v.camera else {
                panic!("the demo's cameras are inline");
            };
            let rt: Vec<[f64; 4]> = (0..3).map(|i| [r[i][0], r[i][1], r[i][2], t[i]]).collect();
            let rows: Vec<String> = (0..3)
                .map(|i| {
                    (0..4)
                        .map(|j| (0..3).map(|m| k[i][m] * rt[m][j]).sum::<f64>())
                        .map(|x| format!("{x:.17e}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                })
                .collect();
            let path = dir.join(format!("{}_projection.txt", v.name.to_lowercase()));
            std::fs::write(&path, rows.join("\n") + "\n").expect("write a calibration");
            path
        })
        .collect()
}

#[test]
fn the_new_study_window_assembles_the_demo_parts_into_a_study_that_opens() {
    let copy = demo_copy();
    let demo = copy.study.clone();
    let demo_dir = demo.parent().unwrap();
    let scratch = tempfile::tempdir().unwrap();
    let calibrations = projection_files(&demo, scratch.path());
    let mut h = harness(StudySource::Empty);

    h.get_by_label("File").click();
    // The menu is laid out invisibly in its first frame.
    h.step();
    h.step();
    h.get_by_label("New study from parts...").click();
    h.step();
    h.step();
    assert!(app_mut(&mut h).new_study_dialog().is_open());

    // A calibration for other images than the AP ones is flagged with the file and reason.
    let wrong = scratch.path().join("wrong_size.txt");
    std::fs::write(
        &wrong,
        "image size\n1760,1760\n\ncamera matrix\n6000,0,880\n0,6000,880\n0,0,1\n\n\
         rotation\n1,0,0\n0,1,0\n0,0,1\n\ntranslation\n0\n0\n900\n",
    )
    .unwrap();
    drop_on(&mut h, StudyPart::Images(0).label(), &demo_dir.join("ap"));
    drop_on(&mut h, StudyPart::Calibration(0).label(), &wrong);
    // The images and the calibration are checked on their own threads: wait for both.
    let start = Instant::now();
    let full = "wrong_size.txt: the calibration is for 1760x1760 images but the images are 256x256";
    while h.query_all_by_label_contains(full).next().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no error naming the calibration file and both sizes"
        );
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!app_mut(&mut h).new_study_dialog().all_checked());

    // The right parts, each dropped onto its field.
    drop_on(&mut h, StudyPart::Ct.label(), &demo_dir.join("ct.nii.gz"));
    drop_on(
        &mut h,
        StudyPart::Labels.label(),
        &demo_dir.join("labels.nii.gz"),
    );
    drop_on(&mut h, StudyPart::Images(1).label(), &demo_dir.join("lat"));
    drop_on(&mut h, StudyPart::Calibration(0).label(), &calibrations[0]);
    drop_on(&mut h, StudyPart::Calibration(1).label(), &calibrations[1]);
    // The labels named by a name table (a `value,name` CSV, as a lab keeps one beside an
    // ITK-SNAP or NIfTI label map), one of them renamed by the typed names.
    let table = scratch.path().join("names.csv");
    std::fs::write(&table, "value,name\n1,humerus\n2,radius\n3,ulna_bone\n").unwrap();
    drop_on(&mut h, StudyPart::LabelNames.label(), &table);
    let out = scratch.path().join("assembled").join("study.json");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    {
        let d = app_mut(&mut h).new_study_dialog();
        d.set_bone_names("ulna=3");
        d.set_output(&out);
    }
    wait_until(&mut h, Duration::from_secs(60), "every part checked", |a| {
        a.new_study_dialog().all_checked()
    });
    for ok in [
        "ok: 25 frames of 256 x 256 px",
        "ok: 3 names: 1 humerus, 2 radius, 3 ulna_bone",
        "ok: bones humerus = 1, radius = 2, ulna = 3",
    ] {
        assert!(
            h.query_all_by_label_contains(ok).next().is_some(),
            "{ok} not shown"
        );
    }
    screenshot(&mut h, "app-new-study.png");

    h.get_by_label("Create and open").click();
    wait_until(
        &mut h,
        Duration::from_secs(120),
        "the new study to open",
        |a| !a.is_loading() && a.state().is_some(),
    );
    assert!(app(&h).errors().is_empty(), "{:?}", app(&h).errors());
    assert!(out.is_file());
    let state = app(&h).state().unwrap();
    let names: Vec<&str> = state.bones.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["humerus", "radius", "ulna"]);
    assert_eq!(state.frame_count, 25);
    assert!(!app_mut(&mut h).new_study_dialog().is_open());
}

/// A harness with the app on `source`, stepped until the study is open.
fn open_study(source: StudySource) -> AppHarness {
    let mut h = harness(source);
    wait_until(&mut h, Duration::from_secs(120), "the study to open", |a| {
        !a.is_loading() && a.state().is_some()
    });
    assert!(app(&h).errors().is_empty(), "{:?}", app(&h).errors());
    h
}

fn selected_pose(h: &AppHarness) -> Pose {
    let s = app(h).state().expect("a study is open");
    s.pose_at(s.selected.expect("a bone is selected"), s.current_frame)
        .expect("the bone has a pose")
}

/// Nudges the selected bone +1 mm along X (the Q key) and returns its new pose.
fn nudge(h: &mut AppHarness) -> Pose {
    let before = selected_pose(h);
    h.key_press(Key::Q);
    h.step();
    let after = selected_pose(h);
    assert_ne!(before, after, "the nudge moved the bone");
    after
}

/// The window manager's close button.
fn request_close(h: &mut AppHarness) {
    h.input_mut()
        .viewports
        .entry(ViewportId::ROOT)
        .or_default()
        .events
        .push(ViewportEvent::Close);
    h.step();
    // A new modal is laid out invisibly in its first frame.
    h.step();
}

fn sent(h: &AppHarness, command: &ViewportCommand) -> bool {
    h.output()
        .viewport_output
        .get(&ViewportId::ROOT)
        .is_some_and(|o| o.commands.contains(command))
}

#[test]
fn closing_with_unsaved_changes_asks_save_discard_or_cancel() {
    let demo = demo_copy();
    let mut h = open_study(StudySource::Path(demo.study.clone()));
    request_close(&mut h);
    assert!(!app(&h).is_asking(), "nothing to save: no question");

    let edited = nudge(&mut h);
    request_close(&mut h);
    assert!(app(&h).is_asking());
    h.get_by_label("Cancel").click();
    h.step();
    assert!(!app(&h).is_asking() && app(&h).is_dirty());
    assert_eq!(selected_pose(&h), edited, "cancel keeps the work");

    request_close(&mut h);
    h.get_by_label("Discard").click();
    h.step();
    assert!(sent(&h, &ViewportCommand::Close), "discard closes");
    assert!(!app(&h).is_asking());

    // Save writes the project first, then closes.
    let mut h = open_study(StudySource::Path(demo.study.clone()));
    let dir = tempfile::tempdir().unwrap();
    let project = dir.path().join("arm.biplane.json");
    nudge(&mut h);
    assert!(app_mut(&mut h).save_project(&project));
    let edited = nudge(&mut h);
    request_close(&mut h);
    assert!(app(&h).is_asking());
    h.get_by_label("Save").click();
    h.step();
    assert!(sent(&h, &ViewportCommand::Close), "save, then close");
    assert!(!app(&h).is_dirty());
    let saved = read_project(&project).unwrap();
    assert!(
        saved.tracking.values().flatten().any(|r| r.pose == edited),
        "the last edit is in the saved project"
    );
}

#[test]
fn a_newer_autosave_is_offered_at_open_to_recover_or_discard() {
    let dir = tempfile::tempdir().unwrap();
    let project = dir.path().join("arm.biplane.json");
    let demo = demo_copy();
    let mut h = open_study(StudySource::Path(demo.study.clone()));
    let saved = nudge(&mut h);
    assert!(app_mut(&mut h).save_project(&project));
    let unsaved = nudge(&mut h);
    // What the autosave timer would have written, a minute after the last save.
    let autosave = autosave_path(Some(&project), &demo.study);
    write_project(&autosave, &app(&h).project().unwrap()).unwrap();
    let a_minute_ago = SystemTime::now() - Duration::from_secs(60);
    std::fs::File::options()
        .write(true)
        .open(&project)
        .unwrap()
        .set_modified(a_minute_ago)
        .unwrap();
    drop(h);

    let mut h = open_study(StudySource::Path(project.clone()));
    assert_eq!(app(&h).offered_autosave(), Some(autosave.as_path()));
    h.step();
    screenshot(&mut h, "app-recover.png");
    h.get_by_label("Recover").click();
    h.step();
    assert_eq!(app(&h).offered_autosave(), None);
    assert_eq!(selected_pose(&h), unsaved, "the autosaved edit is back");
    assert!(app(&h).is_dirty(), "recovered work is not saved yet");
    assert_eq!(app(&h).project_path(), Some(project.as_path()));
    drop(h);

    let mut h = open_study(StudySource::Path(project.clone()));
    assert!(
        app(&h).offered_autosave().is_some(),
        "still newer: offered again"
    );
    h.step();
    h.get_by_label("Discard").click();
    h.step();
    assert_eq!(selected_pose(&h), saved, "the saved project as it was");
    assert!(!autosave.exists(), "a discarded autosave is deleted");
    assert!(!app(&h).is_dirty());
    drop(h);
    let h = open_study(StudySource::Path(project));
    assert_eq!(app(&h).offered_autosave(), None);
}

#[test]
fn the_real_wrist_trial_opens_with_both_views_decoded() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let cfg = data.join("autoscoper-wrist").join("wrist.cfg");
    if !cfg.is_file() {
        println!("skipped: {} not found", cfg.display());
        return;
    }
    let mut h = open_study(StudySource::Path(cfg));
    let state = app(&h).state().unwrap();
    assert_eq!((state.frame_count, state.bones.len()), (2, 3));
    // Roles guessed from the file names; the plots start on the wrist (third metacarpal
    // relative to the radius).
    let roles: Vec<String> = state
        .bones
        .iter()
        .map(|b| b.role.map_or("none".into(), |a| a.to_string()))
        .collect();
    assert_eq!(
        roles,
        [
            "radius (guessed)",
            "ulna (guessed)",
            "third_metacarpal (guessed)"
        ]
    );
    let selected = state.selected.unwrap();
    assert_eq!(state.bones[selected].name, "mc3_dcm_cropped");
    assert_eq!(
        biplane::app::series::default_reference(state, selected),
        state.bone_index("rad_dcm_cropped")
    );
    // The views decode on the loader thread and the overlays render on theirs: wait for
    // both, without blocking the UI.
    wait_until(
        &mut h,
        Duration::from_secs(300),
        "the wrist overlays",
        |a| a.overlay_level() == Some(0),
    );
    h.step();
    screenshot(&mut h, "app-wrist.png");

    // Stepping to the other frame (1760 x 1760 px, prefetched while frame 0 was shown):
    // the UI thread only windows it into a texture.
    app_mut(&mut h).frame_stats();
    app_mut(&mut h).state_mut().unwrap().set_frame(1);
    for _ in 0..20 {
        h.step();
        std::thread::sleep(Duration::from_millis(5));
    }
    let stats = app_mut(&mut h).frame_stats();
    println!(
        "wrist, frame 0 -> 1: UI frame time mean {:.1} ms, max {:.1} ms over {} frames",
        stats.mean_ms, stats.max_ms, stats.frames
    );
    assert!(stats.frames >= 20);
}

#[test]
fn a_role_set_in_the_app_is_saved_with_the_project_and_restored() {
    let demo = demo_copy();
    let mut h = open_study(StudySource::Path(demo.study.clone()));
    let state = app(&h).state().unwrap();
    let ulna = state.bone_index("ulna").unwrap();
    let role = |h: &AppHarness| {
        app(h).state().unwrap().bones[ulna]
            .role
            .unwrap()
            .to_string()
    };
    assert_eq!(role(&h), "ulna (guessed)");
    assert_eq!(
        biplane::app::bones_panel::role_text(app(&h).state().unwrap(), ulna),
        "ulna (guessed)",
        "what the bones panel's role box shows"
    );
    app_mut(&mut h)
        .state_mut()
        .unwrap()
        .set_role(ulna, BoneRole::Ulna);
    h.step();
    assert!(app(&h).is_dirty(), "a role set is an unsaved change");
    let dir = tempfile::tempdir().unwrap();
    let project = dir.path().join("arm.biplane.json");
    assert!(app_mut(&mut h).save_project(&project));
    let saved = read_project(&project).unwrap();
    let roles = &saved.landmarks.as_ref().unwrap().roles;
    assert_eq!(roles.len(), 1, "only the role the user set: {roles:?}");
    assert_eq!(roles["ulna"], BoneRole::Ulna);
    drop(h);
    let h = open_study(StudySource::Path(project));
    assert_eq!(role(&h), "ulna", "given, no longer guessed");
    assert!(!app(&h).is_dirty());
}

#[test]
fn dragging_the_bar_between_the_views_resizes_them_and_the_project_keeps_it() {
    let demo = demo_copy();
    let mut h = open_study(StudySource::Path(demo.study.clone()));
    assert_eq!(app(&h).settings.split, 0.5);
    let bar = h.get_by_label("view split").rect().center();
    h.drag_at(bar);
    h.step();
    for dx in [-40.0, -120.0, -200.0] {
        h.hover_at(bar + vec2(dx, 0.0));
        h.step();
    }
    h.drop_at(bar + vec2(-200.0, 0.0));
    h.step();
    let split = app(&h).settings.split;
    assert!((0.1..0.4).contains(&split), "{split}");
    let moved = h.get_by_label("view split").rect().center();
    assert!(
        (moved.x - (bar.x - 200.0)).abs() < 2.0,
        "{moved:?} vs {bar:?}"
    );

    let dir = tempfile::tempdir().unwrap();
    let project = dir.path().join("p.biplane.json");
    app_mut(&mut h).settings.stacked = true;
    assert!(app_mut(&mut h).save_project(&project));
    let layout = read_project(&project).unwrap().layout;
    assert!(layout.stacked && (layout.split - f64::from(split)).abs() < 1e-6);
    drop(h);
    let h = open_study(StudySource::Path(project));
    assert!(app(&h).settings.stacked);
    assert_eq!(app(&h).settings.split, split);
}

/// Drags with the primary button from `from` to `to` in small steps.
fn drag(h: &mut AppHarness, from: Pos2, to: Pos2) {
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
    for k in 1..=8 {
        h.hover_at(from + (to - from) * (k as f32 / 8.0));
        h.step();
    }
    h.drop_at(to);
    h.step();
    h.step();
}

/// The gizmo's centre on screen in the AP view once the layout has settled: the plots and
/// the frames arrive from their threads, and the views move when the panels around them change
/// (a drag measured before that lands elsewhere; seen once in three runs of the binary).
fn settled_centre(h: &mut AppHarness) -> Pos2 {
    wait_until(
        h,
        Duration::from_secs(60),
        "the plots to be computed",
        |a| !a.plots_updating(),
    );
    let mut last = app(h)
        .handle_screen_pos(0, Handle::Plane)
        .expect("the gizmo in the AP view");
    let mut still = 0;
    for _ in 0..500 {
        std::thread::sleep(Duration::from_millis(20));
        h.step();
        let now = app(h)
            .handle_screen_pos(0, Handle::Plane)
            .expect("the gizmo in the AP view");
        still = if now == last { still + 1 } else { 0 };
        last = now;
        if still >= 20 {
            break;
        }
    }
    last
}

#[test]
fn shift_dragging_the_disc_moves_the_pivot_and_the_rings_turn_about_it() {
    let demo = demo_copy();
    let mut h = open_study(StudySource::Path(demo.study.clone()));
    let start = selected_pose(&h);
    let centre = settled_centre(&mut h);

    // Shift+drag the centre disc: the pivot moves, the bone does not.
    h.input_mut()
        .events
        .push(egui::Event::ModifiersChanged(Modifiers::SHIFT));
    let target = centre + vec2(-30.0, 20.0);
    drag(&mut h, centre, target);
    h.input_mut()
        .events
        .push(egui::Event::ModifiersChanged(Modifiers::NONE));
    h.step();
    assert_eq!(selected_pose(&h), start, "moving the pivot moves no bone");
    let pivot = app(&h).handle_screen_pos(0, Handle::Pivot).unwrap();
    assert!((pivot - target).length() < 1.0, "{pivot:?} vs {target:?}");
    assert!(h.query_by_label("reset pivot to centroid").is_some());

    // A ring drag turns the bone about the pivot: the pivot stays where it is on screen.
    let ring = (0..3)
        .map(Handle::Ring)
        .find(|&r| app(&h).handle_screen_pos(0, r).is_some())
        .expect("a ring in the AP view");
    let on_ring = app(&h).handle_screen_pos(0, ring).unwrap();
    let pivot_lat = app(&h).handle_screen_pos(1, Handle::Pivot).unwrap();
    drag(&mut h, on_ring, on_ring + vec2(25.0, 35.0));
    let turned = selected_pose(&h);
    assert!(
        start.rotation_angle_to_deg(&turned) > 5.0,
        "the ring turned the bone"
    );
    let after = app(&h).handle_screen_pos(0, Handle::Pivot).unwrap();
    assert!((after - pivot).length() < 0.05, "{after:?} vs {pivot:?}");
    // It is fixed in the lab, not just along the AP line of sight: the LAT view agrees.
    let after_lat = app(&h).handle_screen_pos(1, Handle::Pivot).unwrap();
    assert!(
        (after_lat - pivot_lat).length() < 0.05,
        "{after_lat:?} vs {pivot_lat:?}"
    );

    h.get_by_label("reset pivot to centroid").click();
    h.step();
    h.step();
    assert!(h.query_by_label("reset pivot to centroid").is_none());
}
