//! Helpers shared by the app's egui_kittest tests: private copies of the small demo studies
//! they open (written once per build into Cargo's scratch folder), a harness around the real
//! app, stepping until a condition holds, and screenshots into `screenshots/`.

#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use biplane::app::gizmo::Handle;
use biplane::app::{BiplaneApp, StudySource};
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use egui::{Pos2, vec2};
use egui_kittest::Harness;

/// The harness type of the app tests.
pub type AppHarness = Harness<'static, Option<BiplaneApp>>;

/// A private copy of a small demo study: the app autosaves a session's edits beside its
/// study, so a test that opened a shared demo would leave them for the next test, or the next
/// run, that opens it (a second `cargo test` in one target then opened the landmark test's
/// app offering to recover them). The copy's folder goes when it is dropped.
pub struct DemoCopy {
    /// The copy's study file.
    pub study: PathBuf,
    _folder: tempfile::TempDir,
}

/// A copy of the small demo of `trial` in a new temporary folder.
pub fn small_demo(trial: Trial) -> DemoCopy {
    let folder = tempfile::tempdir().expect("a temporary folder");
    let shared = shared_demo(trial);
    copy_dir(shared.parent().expect("the demo's folder"), folder.path());
    DemoCopy {
        study: folder
            .path()
            .join(shared.file_name().expect("the study's file name")),
        _folder: folder,
    }
}

/// The small demo of `trial`, written once per build into Cargo's scratch folder (a marker
/// file says it is complete, so an interrupted write is redone); tests open copies of it.
fn shared_demo(trial: Trial) -> PathBuf {
    static DEMOS: OnceLock<Mutex<Vec<(Trial, PathBuf)>>> = OnceLock::new();
    let demos = DEMOS.get_or_init(|| Mutex::new(Vec::new()));
    let mut demos = demos.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = demos.iter().find(|(t, _)| *t == trial) {
        return p.clone();
    }
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("app-demo-{}", trial.name()));
    let marker = dir.join(".complete");
    if !marker.is_file() {
        let summary = write_demo(
            &dir,
            &DemoOptions::new(trial, DemoSize::Small, 1),
            &mut |_, _| {},
        )
        .expect("write the demo");
        assert!(summary.study_file.is_file());
        std::fs::write(&marker, "complete\n").expect("write the marker");
    }
    let study = dir.join("study.json");
    demos.push((trial, study.clone()));
    study
}

/// Copies the folder `from` with everything in it to `to`.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create the copy's folder");
    for e in std::fs::read_dir(from).expect("list the demo folder") {
        let e = e.expect("a folder entry");
        let target = to.join(e.file_name());
        if e.file_type().expect("its type").is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).expect("copy a file");
        }
    }
}

/// A 1400 x 900 harness (rendered through wgpu) around the app opening `source`, stepped once.
pub fn harness(source: StudySource) -> AppHarness {
    let mut h = Harness::builder()
        .with_size(vec2(1400.0, 900.0))
        .wgpu()
        .build_ui_state(
            |ui, app: &mut Option<BiplaneApp>| {
                if let Some(app) = app {
                    app.show(ui);
                }
            },
            None,
        );
    let ctx = h.ctx.clone();
    *h.state_mut() = Some(BiplaneApp::new(&ctx, source));
    h.step();
    h
}

/// [`harness`] stepped until the study is loaded and the full-resolution overlays are on
/// screen, with no error shown.
pub fn open_app(source: StudySource) -> AppHarness {
    let mut h = harness(source);
    wait_until(
        &mut h,
        Duration::from_secs(120),
        "the study to load",
        |app| !app.is_loading() && app.overlay_level() == Some(0),
    );
    assert!(app(&h).errors().is_empty(), "{:?}", app(&h).errors());
    h
}

/// The app inside the harness.
pub fn app(h: &AppHarness) -> &BiplaneApp {
    h.state().as_ref().expect("the app exists")
}

/// The app inside the harness, mutably.
pub fn app_mut(h: &mut AppHarness) -> &mut BiplaneApp {
    h.state_mut().as_mut().expect("the app exists")
}

/// Steps the harness until `done` holds, failing after `timeout`.
pub fn wait_until(
    h: &mut AppHarness,
    timeout: Duration,
    what: &str,
    done: impl Fn(&mut BiplaneApp) -> bool,
) {
    let start = Instant::now();
    while !done(app_mut(h)) {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.step();
}

/// Steps the harness until the plots show the series of the poses and settings as they are
/// now (they are computed on their own thread; the first step asks for them).
pub fn wait_for_plots(h: &mut AppHarness) {
    h.step();
    wait_until(h, Duration::from_secs(120), "the plots", |app| {
        !app.plots_updating()
    });
}

/// Renders the window (without the pointer) into `screenshots/NAME`, or says why it cannot.
pub fn screenshot(h: &mut AppHarness, name: &str) {
    h.remove_cursor();
    h.step();
    match h.render() {
        Ok(image) => {
            let path = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("screenshots")
                .join(name);
            image.save(&path).expect("save the screenshot");
            println!("wrote {}", path.display());
        }
        Err(e) => println!("skipped screenshot {name}: no wgpu rendering ({e})"),
    }
}

/// Presses the pointer on the first arrow of the AP view's gizmo (hovered first, as a user
/// would) and returns where: the start of a gizmo drag.
pub fn grab_ap_arrow(h: &mut AppHarness) -> Pos2 {
    let handle = (0..3)
        .map(Handle::Axis)
        .find(|&a| app(h).handle_screen_pos(0, a).is_some())
        .expect("an arrow in the AP view");
    let from = app(h)
        .handle_screen_pos(0, handle)
        .expect("its screen position");
    h.hover_at(from);
    h.step();
    h.drag_at(from);
    h.step();
    from
}
