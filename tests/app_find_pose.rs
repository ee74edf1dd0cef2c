//! The app's Find pose section driven through egui_kittest on the small phantom-rotation demo
//! (256 px views): the ulna moved off its pose, clicked at its projected centre in both
//! views, found by the worker with a light search (the other bones modelled at their poses); the candidate list shows, hovering a row
//! previews it, Escape closes the list without a change, a click on the best row takes it as
//! one undoable edit that lands closer to the demo truth than the start; Find all bones
//! searches the unlocked bones largest first, each taken on its own; and a search cancelled
//! mid-way leaves the pose as it was. Writes `screenshots/app-find-pose.png` (the
//! list open, the best candidate previewed) and `screenshots/app-find-pose-warning.png` (a
//! warning under the bone's candidates) when wgpu can render.

use std::time::{Duration, Instant};

use biplane::app::StudySource;
use biplane::io::pose_csv::read_pose_csv;
use biplane::model::Pose;
use biplane::phantom::Trial;
use biplane::track::init::InitOptions;
use egui::{Key, Modifiers};
use egui_kittest::kittest::Queryable;
use glam::DVec2;

mod app_common;

use app_common::{
    AppHarness, DemoCopy, app, app_mut, open_app, screenshot, small_demo, wait_until,
};

/// The demo opened with the ulna selected.
fn open_with_ulna() -> (DemoCopy, AppHarness, usize) {
    let demo = small_demo(Trial::PhantomRotation);
    let mut h = open_app(StudySource::Path(demo.study.clone()));
    h.get_all_by_label("ulna")
        .next()
        .expect("the ulna row")
        .click();
    h.step();
    let state = app(&h).state().expect("a study is open");
    let ulna = state.bone_index("ulna").expect("the demo has an ulna");
    assert_eq!(state.selected, Some(ulna));
    (demo, h, ulna)
}

fn pose_of(h: &AppHarness, bone: usize) -> Pose {
    let s = app(h).state().expect("a study is open");
    s.pose_at(bone, s.current_frame)
        .expect("the bone has a pose")
}

/// A click (press and release without moving) at `pos`.
fn click_at(h: &mut AppHarness, pos: egui::Pos2) {
    h.hover_at(pos);
    h.step();
    h.drag_at(pos);
    h.drop_at(pos);
    h.step();
    h.step();
}

/// The lightest search that still finds the bone (the synthetic tests' `quick`).
fn light_search() -> InitOptions {
    InitOptions {
        directions: 80,
        rolls: 8,
        screen: 16,
        refine: 4,
        candidates: 2,
        ..InitOptions::default()
    }
}

#[test]
fn find_pose_from_clicks_lists_candidates_previews_and_takes_the_best_as_one_edit() {
    let (demo, mut h, ulna) = open_with_ulna();
    let truth = read_pose_csv(&demo.study.with_file_name("truth.csv")).unwrap();
    let t = truth.pose("ulna", 0).unwrap().pose;
    let c = app(&h).state().unwrap().bones[ulna].centroid_ct;
    let off = |p: &Pose| {
        (
            t.rotation_angle_to_deg(p),
            (t.apply(c) - p.apply(c)).length(),
        )
    };
    // The start: the ulna 8 degrees and 6 mm off its true pose, an edit of its own.
    {
        let s = app_mut(&mut h).state_mut().unwrap();
        let start = biplane::app::state::moved(&t, c, &[8.0, 0.0, 0.0, 4.0, -3.0, 3.0]);
        assert!(s.edit_pose(ulna, start, false));
        s.undo.close();
    }
    h.step();
    let start = pose_of(&h, ulna);
    let (start_deg, start_mm) = off(&start);
    app_mut(&mut h).find_pose_panel_mut().unwrap().options = light_search();

    // Click mode: one click per view, 3 px off the true centroid's projection.
    h.get_by_label("click the bone").click();
    h.step();
    h.get_by_label_contains("click the bone's centre in");
    let centre = t.apply(c);
    let views: Vec<_> = app(&h)
        .study()
        .unwrap()
        .views
        .iter()
        .map(|v| v.camera.project(centre).unwrap() + DVec2::new(3.0, -2.0))
        .collect();
    for (v, px) in views.iter().enumerate() {
        let at = app(&h)
            .view_screen_pos(v, *px)
            .expect("the view is on screen");
        click_at(&mut h, at);
    }
    let panel = app(&h).find_pose_panel().unwrap();
    assert!(!panel.clicking, "both views clicked ends the click mode");
    for (v, px) in views.iter().enumerate() {
        let got = panel.clicks[v].expect("a click in each view");
        assert!((got - *px).length() < 1.0, "view {v}: {got} vs {px}");
    }

    let started = Instant::now();
    h.get_by_label("Find pose").click();
    h.step();
    assert!(app(&h).is_tracking(), "the search runs on the worker");
    assert!(app(&h).find_pose_panel().unwrap().is_searching());
    wait_until(&mut h, Duration::from_secs(600), "the search", |a| {
        !a.is_tracking()
    });
    let seconds = started.elapsed().as_secs_f64();
    assert!(app(&h).errors().is_empty(), "{:?}", app(&h).errors());
    let panel = app(&h).find_pose_panel().unwrap();
    let list = panel.list.clone().unwrap_or_else(|| {
        panic!("no candidates: {}", panel.message);
    });
    assert_eq!(list.frame, 0);
    assert_eq!(list.bones.len(), 1);
    assert_eq!(list.bones[0].bone, ulna);
    let candidates = &list.bones[0].found.candidates;
    assert!(!candidates.is_empty());
    assert!(candidates.windows(2).all(|w| w[0].cost <= w[1].cost));
    for (k, cand) in candidates.iter().enumerate() {
        let (deg, mm) = off(&cand.pose);
        println!(
            "candidate {}: cost {:.4}, {deg:.2} deg, {mm:.2} mm from the truth",
            k + 1,
            cand.cost
        );
    }
    println!(
        "search {seconds:.1} s in the app ({:.1} s in the worker); margin {:?}, ambiguous {}",
        list.bones[0].found.seconds,
        list.bones[0].found.margin,
        list.bones[0].found.ambiguous()
    );
    assert_eq!(pose_of(&h, ulna), start, "the search alone changes nothing");
    // Found beside the radius at its pose, the ulna is not turned end to end against it.
    assert!(
        list.bones[0].warnings.is_empty(),
        "{:?}",
        list.bones[0].warnings
    );

    // Hovering the best row previews it in the overlays.
    let best = candidates[0].pose;
    h.get_by_label_contains("1.  cost").hover();
    h.step();
    assert_eq!(
        app(&h).find_pose_panel().unwrap().preview(0),
        Some((ulna, best))
    );
    wait_until(
        &mut h,
        Duration::from_secs(60),
        "the preview overlays",
        |a| a.overlay_level() == Some(0),
    );
    h.get_by_label_contains("1.  cost").hover();
    h.step();
    h.step();
    screenshot(&mut h, "app-find-pose.png");

    // Escape closes the list and leaves the pose alone.
    h.key_press(Key::Escape);
    h.step();
    assert!(app(&h).find_pose_panel().unwrap().list.is_none());
    assert_eq!(pose_of(&h, ulna), start);
    // A warning the worker attaches to a bone's candidates is shown under its name.
    let mut warned = list.clone();
    warned.bones[0].warnings = vec!["radius and ulna lie side by side: turned end to end?".into()];
    app_mut(&mut h).find_pose_panel_mut().unwrap().list = Some(warned);
    h.step();
    h.get_by_label_contains("turned end to end?");
    screenshot(&mut h, "app-find-pose-warning.png");
    app_mut(&mut h).find_pose_panel_mut().unwrap().list = Some(list.clone());
    h.step();

    // A click on the best row takes it: one edit, closer to the truth than the start.
    h.get_by_label_contains("1.  cost").click();
    h.step();
    let taken = pose_of(&h, ulna);
    assert_eq!(taken, best);
    assert!(app(&h).find_pose_panel().unwrap().list.is_none());
    let (deg, mm) = off(&taken);
    println!(
        "start {start_deg:.2} deg, {start_mm:.2} mm from the truth; taken {deg:.2} deg, \
         {mm:.2} mm"
    );
    // Measured: 0.08 deg / 0.12 mm (the end-to-end twins 174-175 deg off cost 0.14 more).
    assert!(
        deg < start_deg && mm < start_mm && deg < 1.0 && mm < 1.0,
        "taken {deg:.2} deg / {mm:.2} mm, start {start_deg:.2} / {start_mm:.2}"
    );
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.step();
    assert_eq!(pose_of(&h, ulna), start, "one undo restores the start");
}

#[test]
fn a_cancelled_search_stops_and_leaves_the_pose_as_it_was() {
    let (_demo, mut h, ulna) = open_with_ulna();
    let before = pose_of(&h, ulna);
    h.get_by_label("Find pose").click();
    h.step();
    assert!(app(&h).is_tracking());
    std::thread::sleep(Duration::from_millis(500));
    h.step();
    h.get_by_label("Cancel").click();
    h.step();
    let cancelled = Instant::now();
    wait_until(&mut h, Duration::from_secs(60), "the cancel", |a| {
        !a.is_tracking()
    });
    println!(
        "cancel took effect in {:.2} s",
        cancelled.elapsed().as_secs_f64()
    );
    let panel = app(&h).find_pose_panel().unwrap();
    assert!(
        panel.list.is_none(),
        "no candidates from a cancelled search"
    );
    assert!(panel.message.contains("cancelled"), "{}", panel.message);
    assert!(!panel.is_searching());
    assert_eq!(pose_of(&h, ulna), before);
    assert!(!app(&h).state().unwrap().undo.can_undo(), "no edit made");
}

#[test]
fn find_all_bones_searches_the_unlocked_bones_largest_first_and_each_is_taken_on_its_own() {
    let (_demo, mut h, ulna) = open_with_ulna();
    let s = app_mut(&mut h).state_mut().unwrap();
    let humerus = s.bone_index("humerus").unwrap();
    let radius = s.bone_index("radius").unwrap();
    s.bones[humerus].locked = true;
    app_mut(&mut h).find_pose_panel_mut().unwrap().options = light_search();
    h.step();
    let before = [pose_of(&h, ulna), pose_of(&h, radius)];
    h.get_by_label("Find all bones").click();
    h.step();
    assert!(app(&h).is_tracking());
    wait_until(&mut h, Duration::from_secs(600), "the search", |a| {
        !a.is_tracking()
    });
    let panel = app(&h).find_pose_panel().unwrap();
    println!("find all: {}", panel.message);
    let list = panel.list.clone().expect("candidates");
    let names: Vec<&str> = list.bones.iter().map(|b| b.name.as_str()).collect();
    // The ulna's box is the larger; the locked humerus is not searched (it is modelled).
    assert_eq!(names, ["ulna", "radius"]);
    // Each bone's best row is taken on its own; the list stays open until both are.
    let rows: Vec<_> = h.get_all_by_label_contains("1.  cost").collect();
    assert_eq!(rows.len(), 2);
    rows[0].click();
    h.step();
    assert_eq!(pose_of(&h, ulna), list.bones[0].found.candidates[0].pose);
    assert_eq!(pose_of(&h, radius), before[1]);
    assert!(app(&h).find_pose_panel().unwrap().list.is_some());
    h.get_all_by_label_contains("1.  cost")
        .nth(1)
        .expect("the radius's best row")
        .click();
    h.step();
    assert_eq!(pose_of(&h, radius), list.bones[1].found.candidates[0].pose);
    assert!(app(&h).find_pose_panel().unwrap().list.is_none());
    for _ in 0..2 {
        h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
        h.step();
    }
    assert_eq!([pose_of(&h, ulna), pose_of(&h, radius)], before);
}
