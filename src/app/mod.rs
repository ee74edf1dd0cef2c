//! The desktop app (egui/eframe, wgpu): two X-ray views with DRR overlays and an alignment
//! gizmo, the bones and pose panels, tracking in a worker thread, a timeline and kinematics
//! plots. [`BiplaneApp`] holds the runtime resources (threads, textures) around the pure
//! [`state::AppState`]; its [`BiplaneApp::show`] draws one frame into any [`egui::Ui`], so the
//! tests drive the real app with egui_kittest and `main.rs` only opens the window.
//!
//! The UI thread never waits: loading a study (and generating the demo), decoding X-ray
//! frames ([`frame_loader`]), rendering overlays, refining a frame and tracking all run on
//! their own threads and report over channels that the UI drains under a time budget each
//! frame.
//!
//! The File menu opens studies and project files (`biplane-project/1`, reopened where they
//! were saved), assembles a new study from its parts ([`new_study`]), saves the project (and
//! autosaves it while there are unsaved changes; a newer autosave is offered back at open),
//! asks before unsaved work is dropped (closing the window, opening another study), and
//! exports pose CSVs, Autoscoper `.tra` files and the views as PNG ([`files`]).

pub mod bones_panel;
pub mod comparison;
pub mod files;
pub mod filters_panel;
pub mod frame_loader;
pub mod gizmo;
pub mod landmarks_panel;
mod loader;
pub mod new_study;
pub mod overlay;
pub mod plots;
pub mod pose_panel;
pub mod state;
pub mod timeline;
pub mod undo;
pub mod worker;
pub mod xray_view;

use std::collections::{BTreeMap, VecDeque};
use std::hash::{DefaultHasher, Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

use egui::{Color32, Pos2, Rect, TextureHandle, TextureOptions, pos2};
use glam::{DVec2, DVec3};

use crate::drr::{Backend, BoneModel, DrrImage, DrrRenderer, create_renderer};
use crate::io::open::{Opened, open_path};
use crate::io::pose_csv::{read_pose_csv, write_pose_csv};
use crate::io::project_file::{PROJECT_FORMAT, Project, read_project, write_project};
use crate::kinematics::LandmarkSet;
use crate::model::{Pose, Ray, Study};
use crate::phantom::{DemoSize, Trial};
use crate::track::preprocess::PreprocessOptions;
use crate::track::{FrameStatus, RegistrationSettings, TrackEvent, TrackJob, bone_models};

use gizmo::{Gizmo, Handle};
use loader::Loading;
use overlay::{Look, OverlayItem, OverlayMode, OverlayRenderer, OverlayRequest, colourise};
use pose_panel::{NUDGE_KEYS, NudgeSteps, PoseAction};
use state::{AppState, FramePose, moved};
use worker::{TrackWorker, WorkerCommand, WorkerInputs};
use xray_view::{GIZMO_SCREEN_PX, OverlayQuad, ViewOutput, XrayView};

/// Time the UI spends per frame taking worker events (the rest waits for the next frame).
const EVENT_BUDGET: Duration = Duration::from_millis(4);

/// How long unsaved changes wait before they are autosaved.
const AUTOSAVE_EVERY: Duration = Duration::from_secs(120);

/// UI frame durations kept for [`BiplaneApp::frame_stats`].
const FRAME_TIMES_KEPT: usize = 10_000;

/// The keyboard shortcuts, as listed in the side panel.
const KEY_HELP: &[&str] = &[
    "Q/A W/S E/D: move the bone +-X, Y, Z (mm)",
    "Shift + those: rotate about X, Y, Z (deg)",
    "Ctrl+Z / Ctrl+Shift+Z: undo / redo",
    "Left / Right: previous / next frame",
    "Space: play / pause   N: next suspect",
    "K: set / clear keyframe   R: refine this frame",
    "Ctrl+S: save the project",
];

/// What a file dialog is asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Dialog {
    /// A study or project file to open.
    Open,
    /// Where to write the pose CSV.
    ExportCsv,
    /// Where to save the project.
    SaveProject,
    /// Where to write the `.tra` of this bone.
    ExportTra(String),
    /// Where to write the views as PNG.
    ExportPng,
    /// Where to write the plotted kinematics CSV.
    ExportKinematics,
    /// A pose CSV to load as comparison poses.
    LoadComparison,
}

/// An action that would drop unsaved work, waiting for the user's answer.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Pending {
    /// Close the window.
    Close,
    /// Open this file, or ask for one (`None`).
    Open(Option<PathBuf>),
}

/// What the app opens at start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StudySource {
    /// The small demo study from the cache, generated there on first use.
    Demo,
    /// A study file (`study.json`, Autoscoper `.cfg`).
    Path(PathBuf),
    /// Nothing: an empty window with the File menu.
    Empty,
}

/// An error shown in the window until dismissed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AppError {
    /// What failed ("Could not open the study").
    pub title: String,
    /// The file concerned, when there is one.
    pub file: Option<PathBuf>,
    /// Why, in the loader's words.
    pub reason: String,
}

/// Which bones a tracking run covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackScope {
    /// The selected bone only.
    Selected,
    /// Every bone that is not locked.
    AllUnlocked,
}

/// Settings of the window that are not about the study.
#[derive(Debug, Clone, PartialEq)]
pub struct UiSettings {
    /// How overlays are drawn.
    pub mode: OverlayMode,
    /// Overlay opacity in [0, 1].
    pub opacity: f32,
    /// Keyboard nudge steps.
    pub steps: NudgeSteps,
    /// Views one above the other instead of side by side.
    pub stacked: bool,
    /// Share of the room given to the first view (dragged on the bar between the views).
    pub split: f32,
    /// Whether the plots panel is shown.
    pub show_plots: bool,
    /// Whether the views follow the frame being tracked.
    pub follow: bool,
    /// Which bones the track buttons cover.
    pub scope: TrackScope,
}

impl Default for UiSettings {
    fn default() -> Self {
        Self {
            mode: OverlayMode::Edges,
            opacity: 0.9,
            steps: NudgeSteps::default(),
            stacked: false,
            split: 0.5,
            show_plots: true,
            follow: true,
            scope: TrackScope::AllUnlocked,
        }
    }
}

/// UI frame durations measured by [`BiplaneApp::show`] (ms).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameStats {
    /// Frames measured.
    pub frames: usize,
    /// Mean duration (ms).
    pub mean_ms: f64,
    /// Longest duration (ms).
    pub max_ms: f64,
}

/// A study loaded off the UI thread, ready to become a [`Session`].
struct Loaded {
    path: PathBuf,
    study: Arc<Study>,
    models: Arc<BTreeMap<String, BoneModel>>,
    renderer: Arc<dyn DrrRenderer>,
    start_poses: BTreeMap<String, Pose>,
    start_note: String,
    landmarks: Option<LandmarkSet>,
    /// The project file that was opened, with its contents.
    project: Option<(PathBuf, Project)>,
    /// Where the landmarks came from (see [`landmarks_panel::study_landmarks`]).
    landmarks_note: String,
    /// The study's landmark file, if it names one.
    landmark_file: Option<PathBuf>,
}

/// A tracking or refinement run in progress.
struct Run {
    refine: bool,
    total: usize,
    done: usize,
    started: Instant,
    current: Option<(String, usize, f64)>,
}

/// A gizmo drag in progress: everything is relative to its start.
struct Drag {
    bone: usize,
    view: usize,
    handle: Handle,
    from_px: DVec2,
    gizmo: Gizmo,
    start_pose: Pose,
}

/// The open study with its threads and caches.
struct Session {
    path: PathBuf,
    study: Arc<Study>,
    renderer_name: String,
    start_note: String,
    landmarks: Option<LandmarkSet>,
    state: AppState,
    views: Vec<XrayView>,
    overlay: OverlayRenderer,
    overlay_sent: Option<u64>,
    drrs: Vec<(usize, usize, DrrImage)>,
    drr_level: u32,
    textures: Vec<(usize, OverlayQuad, TextureHandle)>,
    textures_key: Option<u64>,
    worker: TrackWorker,
    run: Option<Run>,
    last_run: String,
    drag: Option<Drag>,
    timeline: timeline::Timeline,
    plots: plots::Plots,
    range: (usize, usize),
    /// Screen rectangle and mapping of each view from the last frame (for tests and hit
    /// checks): widget rect, zoom, image point at its centre.
    view_layout: Vec<Option<(Rect, f32, egui::Vec2)>>,
    /// The project file this session was opened from or last saved to.
    project_path: Option<PathBuf>,
    /// Pre-processing settings, kept from the project file (the app does not edit them).
    preprocess: PreprocessOptions,
    /// [`Session::dirty_key`] when last saved (or opened).
    saved_key: u64,
    /// [`Session::dirty_key`] and time of the last autosave.
    autosaved: (u64, Instant),
    /// Where the landmarks came from, for the plots and the Landmarks panel.
    landmarks_note: String,
    /// The Landmarks panel (names, two-view pick in progress, landmark file).
    landmarks_panel: landmarks_panel::LandmarksPanel,
    /// Gizmo pivots moved off the centroid, per bone index (CT mm, so they move with it).
    pivots: BTreeMap<usize, DVec3>,
    /// Decodes the X-ray frames off the UI thread.
    frames: frame_loader::FrameLoader,
}

/// The biplane desktop app.
pub struct BiplaneApp {
    ctx: egui::Context,
    session: Option<Session>,
    loading: Option<Loading<Loaded>>,
    errors: Vec<AppError>,
    /// Window settings.
    pub settings: UiSettings,
    dialog: Option<(Dialog, Receiver<Option<PathBuf>>)>,
    /// An action waiting for the "unsaved changes" answer.
    confirm: Option<Pending>,
    /// An action to take once the project is saved (Save As chosen in that question).
    after_save: Option<Pending>,
    /// The user agreed to close without saving.
    close_confirmed: bool,
    /// The window title last sent.
    title: String,
    frame_ms: VecDeque<f64>,
    /// The "New study" window.
    new_study: new_study::NewStudyDialog,
    /// An autosave newer than the opened project, offered for recovery.
    recover: Option<PathBuf>,
}

impl BiplaneApp {
    /// The app, starting to load `source` in the background.
    pub fn new(ctx: &egui::Context, source: StudySource) -> Self {
        let mut app = Self {
            ctx: ctx.clone(),
            session: None,
            loading: None,
            errors: Vec::new(),
            settings: UiSettings::default(),
            dialog: None,
            confirm: None,
            after_save: None,
            close_confirmed: false,
            title: String::new(),
            frame_ms: VecDeque::new(),
            new_study: new_study::NewStudyDialog::new(ctx),
            recover: None,
        };
        match source {
            StudySource::Demo => app.start_loading(None),
            StudySource::Path(p) => app.start_loading(Some(p)),
            StudySource::Empty => {}
        }
        app
    }

    /// Opens the study at `path` (in the background; the current one stays until it is ready).
    pub fn open(&mut self, path: &Path) {
        self.start_loading(Some(path.to_path_buf()));
    }

    /// The "New study" window (File > New study...).
    pub fn new_study_dialog(&mut self) -> &mut new_study::NewStudyDialog {
        &mut self.new_study
    }

    /// Whether a study is being loaded.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    /// The open study's state.
    pub fn state(&self) -> Option<&AppState> {
        self.session.as_ref().map(|s| &s.state)
    }

    /// The open study's state, for edits.
    pub fn state_mut(&mut self) -> Option<&mut AppState> {
        self.session.as_mut().map(|s| &mut s.state)
    }

    /// The errors on screen.
    pub fn errors(&self) -> &[AppError] {
        &self.errors
    }

    /// The pre-processing options of the open study (its X-ray filters included).
    pub fn preprocess(&self) -> Option<&PreprocessOptions> {
        self.session.as_ref().map(|s| &s.preprocess)
    }

    /// Whether a tracking or refinement run is in progress.
    pub fn is_tracking(&self) -> bool {
        self.session.as_ref().is_some_and(|s| s.worker.is_busy())
    }

    /// The resolution level of the overlays on screen (0 = full), if any are shown.
    pub fn overlay_level(&self) -> Option<u32> {
        self.session
            .as_ref()
            .filter(|s| !s.drrs.is_empty())
            .map(|s| s.drr_level)
    }

    /// UI frame durations so far, and forgets them.
    pub fn frame_stats(&mut self) -> FrameStats {
        let n = self.frame_ms.len();
        let stats = FrameStats {
            frames: n,
            mean_ms: self.frame_ms.iter().sum::<f64>() / n.max(1) as f64,
            max_ms: self.frame_ms.iter().copied().fold(0.0, f64::max),
        };
        self.frame_ms.clear();
        stats
    }

    /// Where on screen (points) a point on `handle` of the selected bone's gizmo in view
    /// `view` was drawn last frame: the middle of an arrow, a point of a ring, the centre.
    pub fn handle_screen_pos(&self, view: usize, handle: Handle) -> Option<Pos2> {
        let s = self.session.as_ref()?;
        let (rect, zoom, centre) = (*s.view_layout.get(view)?)?;
        let g = s.gizmo(view, zoom)?;
        let px = match handle {
            Handle::Plane | Handle::Pivot => g.centre_px,
            Handle::Axis(a) => (g.centre_px + g.arrows[a]?) / 2.0,
            Handle::Ring(a) => *g.rings[a].get(g.rings[a].len() / 8)?,
        };
        Some(image_to_screen(rect, zoom, centre, px))
    }

    /// Starts tracking `scope` from frame `from` to frame `to` (inclusive; backwards when
    /// `to < from`), from the poses shown in `from`. Returns whether it started.
    pub fn start_tracking(&mut self, scope: TrackScope, from: usize, to: usize) -> bool {
        self.session
            .as_mut()
            .is_some_and(|s| s.track(scope, from, to))
    }

    /// Refines the selected bone in the current frame from its current pose. Returns whether
    /// it started.
    pub fn refine_current(&mut self) -> bool {
        self.session.as_mut().is_some_and(Session::refine)
    }

    /// Asks the run in progress to stop.
    pub fn cancel_tracking(&mut self) {
        if let Some(s) = &self.session {
            s.worker.cancel();
        }
    }

    /// Writes the poses of every bone (own entries only, with cost and status) to `path` as a
    /// pose CSV; errors are also shown in the window.
    pub fn export_pose_csv(&mut self, path: &Path) -> bool {
        let Some(s) = &self.session else {
            return false;
        };
        match write_pose_csv(path, &s.state.pose_table()) {
            Ok(()) => true,
            Err(e) => {
                self.errors.push(AppError {
                    title: "Could not export the poses".into(),
                    file: Some(path.to_path_buf()),
                    reason: e.to_string(),
                });
                false
            }
        }
    }

    fn start_loading(&mut self, path: Option<PathBuf>) {
        let what = path
            .as_ref()
            .map_or("the demo study".to_string(), |p| p.display().to_string());
        self.start_job(what, move |progress| load(path.as_deref(), progress));
    }

    /// Runs `job` on the loader thread, the study it gives to be opened when it is ready.
    fn start_job(
        &mut self,
        what: String,
        job: impl FnOnce(&mut dyn FnMut(&str, f32)) -> Result<Loaded, AppError> + Send + 'static,
    ) {
        match Loading::spawn(what, self.ctx.clone(), job) {
            Ok(l) => self.loading = Some(l),
            Err(e) => self.errors.push(e),
        }
    }

    fn poll_loading(&mut self) {
        let Some(done) = self.loading.as_mut().and_then(Loading::poll) else {
            return;
        };
        self.loading = None;
        match done {
            Ok(mut loaded) => {
                let project = loaded.project.take();
                let mut s = Session::new(loaded, &self.ctx);
                if let Some((path, p)) = project {
                    s.apply_project(path, &p, &mut self.settings);
                    self.errors.extend(comparison::restore(&mut s.state, &p));
                }
                s.saved_key = s.dirty_key(&self.settings);
                s.autosaved = (s.saved_key, Instant::now());
                self.recover = files::pending_autosave(s.project_path.as_deref(), &s.path);
                self.session = Some(s);
            }
            Err(e) => self.errors.push(e),
        }
    }

    fn poll_dialog(&mut self) {
        let Some((kind, rx)) = &self.dialog else {
            return;
        };
        let kind = kind.clone();
        match rx.try_recv() {
            Ok(Some(path)) => {
                self.dialog = None;
                match kind {
                    Dialog::Open => self.open(&path),
                    Dialog::ExportCsv => {
                        self.export_pose_csv(&path);
                    }
                    Dialog::SaveProject => {
                        if self.save_project(&path)
                            && let Some(p) = self.after_save.take()
                        {
                            self.perform(p);
                        }
                    }
                    Dialog::ExportTra(bone) => {
                        self.export_tra(&bone, &path);
                    }
                    Dialog::ExportPng => {
                        self.export_views_png(&path);
                    }
                    Dialog::ExportKinematics => {
                        self.export_kinematics_csv(&path);
                    }
                    Dialog::LoadComparison => {
                        self.load_comparison(&path);
                    }
                }
            }
            Ok(None) | Err(mpsc::TryRecvError::Disconnected) => {
                self.dialog = None;
                self.after_save = None;
            }
            Err(mpsc::TryRecvError::Empty) => {}
        }
    }

    /// Shows a file dialog on its own thread (it blocks until the user answers).
    fn ask_file(&mut self, kind: Dialog) {
        if self.dialog.is_some() {
            return;
        }
        let (tx, rx) = mpsc::channel();
        let ctx = self.ctx.clone();
        let start_dir = self.session.as_ref().and_then(|s| {
            s.project_path
                .as_deref()
                .unwrap_or(&s.path)
                .parent()
                .map(Path::to_path_buf)
        });
        let for_thread = kind.clone();
        let spawned = std::thread::Builder::new()
            .name("biplane-dialog".into())
            .spawn(move || {
                let mut d = rfd::FileDialog::new();
                if let Some(dir) = start_dir {
                    d = d.set_directory(dir);
                }
                let save = |d: rfd::FileDialog, what: &str, ext: &str, name: &str| {
                    d.add_filter(what, &[ext]).set_file_name(name).save_file()
                };
                let path = match for_thread {
                    Dialog::Open => d
                        .add_filter("study or project", &["json", "cfg"])
                        .pick_file(),
                    Dialog::ExportCsv => save(d, "pose CSV", "csv", "poses.csv"),
                    Dialog::SaveProject => save(d, "project", "json", "project.biplane.json"),
                    Dialog::ExportTra(bone) => {
                        save(d, "Autoscoper .tra", "tra", &format!("{bone}.tra"))
                    }
                    Dialog::ExportPng => save(d, "PNG image", "png", "views.png"),
                    Dialog::ExportKinematics => save(d, "kinematics CSV", "csv", "kinematics.csv"),
                    Dialog::LoadComparison => d.add_filter("pose CSV", &["csv"]).pick_file(),
                };
                let _ = tx.send(path);
                ctx.request_repaint();
            });
        if spawned.is_ok() {
            self.dialog = Some((kind, rx));
        }
    }

    /// The File menu: open, save, export, quit.
    fn file_menu(&mut self, ui: &mut egui::Ui) {
        if ui.button("Open study or project...").clicked() {
            self.ask_before(Pending::Open(None));
            ui.close();
        }
        if ui.button("New study from parts...").clicked() {
            self.new_study.open();
            ui.close();
        }
        let has_study = self.session.is_some();
        if ui
            .add_enabled(has_study, egui::Button::new("Save project"))
            .clicked()
        {
            self.save();
            ui.close();
        }
        if ui
            .add_enabled(has_study, egui::Button::new("Save project as..."))
            .clicked()
        {
            self.ask_file(Dialog::SaveProject);
            ui.close();
        }
        if ui
            .add_enabled(has_study, egui::Button::new("Load comparison poses..."))
            .on_hover_text("a pose CSV (biplane rsa output, truth) drawn beside the poses")
            .clicked()
        {
            self.ask_file(Dialog::LoadComparison);
            ui.close();
        }
        ui.separator();
        if ui
            .add_enabled(has_study, egui::Button::new("Export pose CSV..."))
            .clicked()
        {
            self.ask_file(Dialog::ExportCsv);
            ui.close();
        }
        let selected = self.session.as_ref().and_then(|s| {
            let b = s.state.bones.get(s.state.selected?)?;
            Some(b.name.clone())
        });
        if let Some(bone) = selected
            && ui.button(format!("Export {bone} as .tra...")).clicked()
        {
            self.ask_file(Dialog::ExportTra(bone));
            ui.close();
        }
        if ui
            .add_enabled(has_study, egui::Button::new("Export views as PNG..."))
            .clicked()
        {
            self.ask_file(Dialog::ExportPng);
            ui.close();
        }
        if ui
            .add_enabled(
                self.kinematics_report().is_some(),
                egui::Button::new("Export plotted kinematics CSV..."),
            )
            .clicked()
        {
            self.ask_file(Dialog::ExportKinematics);
            ui.close();
        }
        ui.separator();
        if ui.button("Quit").clicked() {
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    /// Whether the open study has changes (poses, bone or overlay settings) not yet saved.
    pub fn is_dirty(&self) -> bool {
        self.session
            .as_ref()
            .is_some_and(|s| s.dirty_key(&self.settings) != s.saved_key)
    }

    /// The project file of the open study, once opened from or saved to one.
    pub fn project_path(&self) -> Option<&Path> {
        self.session.as_ref()?.project_path.as_deref()
    }

    /// The open study as a project (what [`BiplaneApp::save_project`] writes).
    pub fn project(&self) -> Option<Project> {
        Some(self.session.as_ref()?.project(&self.settings))
    }

    /// Saves the project to `path` (atomically) and makes it the session's project file;
    /// errors are shown in the window. Returns whether it was written.
    pub fn save_project(&mut self, path: &Path) -> bool {
        let Some(s) = &mut self.session else {
            return false;
        };
        match write_project(path, &s.project(&self.settings)) {
            Ok(()) => {
                s.project_path = Some(path.to_path_buf());
                s.saved_key = s.dirty_key(&self.settings);
                true
            }
            Err(e) => self.fail("Could not save the project", path, e.to_string()),
        }
    }

    /// Writes the poses of `bone` (keyframes, else tracked unless failed) in every frame to
    /// `path` as an Autoscoper `.tra`; errors are shown in the window.
    pub fn export_tra(&mut self, bone: &str, path: &Path) -> bool {
        let Some(s) = &self.session else {
            return false;
        };
        let result = s
            .project(&self.settings)
            .export_tra(bone, s.state.frame_count, path);
        match result {
            Ok(()) => true,
            Err(e) => self.fail("Could not export the .tra", path, e.to_string()),
        }
    }

    /// Writes the views as shown (X-ray under each view's window, overlays composited), side
    /// by side, to `path` as PNG; errors are shown in the window.
    pub fn export_views_png(&mut self, path: &Path) -> bool {
        let Some(s) = &self.session else {
            return false;
        };
        match files::write_png(path, &s.view_images(&self.settings)) {
            Ok(()) => true,
            Err(e) => self.fail("Could not export the views", path, e),
        }
    }

    /// Plots the selected bone relative to the bone called `name` (`None`: the lab).
    pub fn set_plot_reference(&mut self, name: Option<&str>) {
        if let Some(s) = &mut self.session {
            s.plots
                .set_reference(name.and_then(|n| s.state.bone_index(n)));
        }
    }

    /// The kinematics report plotted (selected bone relative to the reference bone), once the
    /// plots have been drawn with a reference bone.
    pub fn kinematics_report(&self) -> Option<&crate::kinematics::report::KinematicsReport> {
        self.session.as_ref()?.plots.report()
    }

    /// Writes the plotted kinematics ([`BiplaneApp::kinematics_report`]) to `path` in the
    /// `biplane kinematics` CSV layout; errors are shown in the window.
    pub fn export_kinematics_csv(&mut self, path: &Path) -> bool {
        let Some(report) = self.kinematics_report() else {
            let reason = "choose a reference bone in the plots first".to_string();
            return self.fail("No kinematics to export", path, reason);
        };
        match crate::kinematics::report::write_kinematics_csv(path, report) {
            Ok(()) => true,
            Err(e) => self.fail("Could not export the kinematics", path, e.to_string()),
        }
    }

    /// Opens `path` like a drop on the window: first asks what to do with unsaved changes.
    pub fn open_asking(&mut self, path: &Path) {
        self.ask_before(Pending::Open(Some(path.to_path_buf())));
    }

    /// The autosave offered for recovery ("Recover" / "Discard" on screen), if any.
    pub fn offered_autosave(&self) -> Option<&Path> {
        self.recover.as_deref()
    }

    /// Whether the "unsaved changes" question is on screen.
    pub fn is_asking(&self) -> bool {
        self.confirm.is_some()
    }

    /// Shows an error about `path`; returns `false` for the caller to pass on.
    fn fail(&mut self, title: &str, path: &Path, reason: String) -> bool {
        self.errors.push(AppError {
            title: title.into(),
            file: Some(path.to_path_buf()),
            reason,
        });
        false
    }

    /// Saves to the project file, or asks where when there is none yet.
    fn save(&mut self) {
        match self.project_path().map(Path::to_path_buf) {
            Some(p) => {
                self.save_project(&p);
            }
            None => self.ask_file(Dialog::SaveProject),
        }
    }

    /// Does `action` now, or asks first when it would drop unsaved changes.
    fn ask_before(&mut self, action: Pending) {
        if self.is_dirty() {
            self.confirm = Some(action);
        } else {
            self.perform(action);
        }
    }

    fn perform(&mut self, action: Pending) {
        match action {
            Pending::Close => {
                self.close_confirmed = true;
                self.ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            Pending::Open(Some(p)) => self.open(&p),
            Pending::Open(None) => self.ask_file(Dialog::Open),
        }
    }

    /// The "unsaved changes" question: save (then go on), discard (go on) or cancel.
    fn confirm_modal(&mut self, ctx: &egui::Context) {
        let Some(action) = self.confirm.clone() else {
            return;
        };
        let what = match action {
            Pending::Close => "closing",
            Pending::Open(_) => "opening another study",
        };
        let mut choice = None;
        let r = egui::Modal::new(egui::Id::unique("unsaved-changes")).show(ctx, |ui| {
            ui.heading("Unsaved changes");
            ui.label(format!("Save the project before {what}?"));
            ui.horizontal(|ui| {
                for (i, label) in ["Save", "Discard", "Cancel"].into_iter().enumerate() {
                    if ui.button(label).clicked() {
                        choice = Some(i);
                    }
                }
            });
        });
        if choice.is_none() && r.should_close() {
            choice = Some(2);
        }
        let Some(choice) = choice else {
            return;
        };
        self.confirm = None;
        match choice {
            0 => match self.project_path().map(Path::to_path_buf) {
                Some(p) => {
                    if self.save_project(&p) {
                        self.perform(action);
                    }
                }
                None => {
                    self.after_save = Some(action);
                    self.ask_file(Dialog::SaveProject);
                }
            },
            1 => self.perform(action),
            _ => {}
        }
    }

    /// The autosave question: recover its work into the session (as unsaved changes, the
    /// project file stays the one opened) or discard it (the autosave is deleted).
    fn recover_modal(&mut self, ctx: &egui::Context) {
        let Some(path) = self.recover.clone() else {
            return;
        };
        let mut choice = None;
        // Escape or a click outside does not answer: the question stays until one is chosen.
        let _ = egui::Modal::new(egui::Id::unique("recover-autosave")).show(ctx, |ui| {
            ui.heading("Recover unsaved work?");
            ui.label(format!("{} is newer than the last save.", path.display()));
            ui.horizontal(|ui| {
                if ui.button("Recover").clicked() {
                    choice = Some(true);
                }
                if ui.button("Discard").clicked() {
                    choice = Some(false);
                }
            });
        });
        let Some(recover) = choice else {
            return;
        };
        self.recover = None;
        if !recover {
            if let Err(e) = std::fs::remove_file(&path) {
                self.fail("Could not delete the autosave", &path, e.to_string());
            }
            return;
        }
        match read_project(&path) {
            Ok(p) => {
                if let Some(s) = &mut self.session {
                    let keep = s.project_path.clone();
                    s.apply_project(path, &p, &mut self.settings);
                    s.project_path = keep;
                }
            }
            Err(e) => {
                self.fail("Could not recover the autosave", &path, e.to_string());
            }
        }
    }

    /// Autosaves beside the project (or the study) when changes have waited long enough.
    fn autosave(&mut self) {
        let Some(s) = &mut self.session else {
            return;
        };
        let key = s.dirty_key(&self.settings);
        if key == s.saved_key || key == s.autosaved.0 || s.autosaved.1.elapsed() < AUTOSAVE_EVERY {
            return;
        }
        s.autosaved = (key, Instant::now());
        let path = files::autosave_path(s.project_path.as_deref(), &s.path);
        if let Err(e) = write_project(&path, &s.project(&self.settings)) {
            self.fail("Could not autosave", &path, e.to_string());
        }
    }

    /// Keeps the window title on the study, the project file and a `*` for unsaved changes.
    fn update_title(&mut self, ctx: &egui::Context) {
        let title = match &self.session {
            Some(s) => format!(
                "{}{} - biplane",
                s.project_path
                    .as_deref()
                    .and_then(Path::file_name)
                    .map_or(s.state.study_name.clone(), |n| n.to_string_lossy().into()),
                if self.is_dirty() { " *" } else { "" }
            ),
            None => "biplane".into(),
        };
        if title != self.title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title = title;
        }
    }

    fn view_menu(&mut self, ui: &mut egui::Ui) {
        ui.label("overlay");
        for m in OverlayMode::ALL {
            ui.radio_value(&mut self.settings.mode, m, m.label());
        }
        ui.add(egui::Slider::new(&mut self.settings.opacity, 0.0..=1.0).text("opacity"));
        ui.separator();
        ui.checkbox(&mut self.settings.stacked, "views stacked");
        ui.checkbox(&mut self.settings.show_plots, "plots");
        ui.checkbox(&mut self.settings.follow, "follow the tracked frame");
    }

    /// Draws one frame of the app into `ui` (the whole window).
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let started = Instant::now();
        self.poll_loading();
        self.poll_dialog();
        let dropped: Vec<PathBuf> = ui.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        });
        if let Some(p) = dropped.into_iter().next()
            && !self.new_study.is_open()
        {
            self.open_asking(&p);
        }
        if ui.input(|i| i.viewport().close_requested()) && !self.close_confirmed && self.is_dirty()
        {
            ui.ctx()
                .send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.confirm = Some(Pending::Close);
        }
        if ui.input_mut(|i| i.consume_key(egui::Modifiers::COMMAND, egui::Key::S)) {
            self.save();
        }
        let dt = f64::from(ui.input(|i| i.stable_dt)).min(0.25);
        if let Some(s) = &mut self.session {
            s.take_events(&mut self.errors, self.settings.follow);
            if s.timeline.advance(&mut s.state, dt) {
                ui.ctx().request_repaint();
            }
            s.take_overlays(&mut self.errors);
        }

        egui::Panel::top("menu").show(ui, |ui| {
            egui::MenuBar::new().ui(ui, |ui| {
                ui.menu_button("File", |ui| self.file_menu(ui));
                ui.menu_button("View", |ui| self.view_menu(ui));
                if let Some(s) = &self.session {
                    ui.separator();
                    ui.label(format!("{}  ·  {}", s.state.study_name, s.path.display()));
                    if let Some(p) = &s.project_path {
                        ui.separator();
                        ui.label(format!("project {}", p.display()));
                    }
                    if s.dirty_key(&self.settings) != s.saved_key {
                        ui.colored_label(Color32::from_rgb(255, 200, 90), "unsaved changes");
                    }
                    ui.separator();
                    ui.weak(format!("DRR: {}", s.renderer_name));
                }
            });
        });
        self.error_panel(ui);
        if let Some(s) = &mut self.session {
            if !ui.ctx().egui_wants_keyboard_input() {
                s.keys(ui, &self.settings);
            }
            s.panels(ui, &mut self.settings);
        } else {
            egui::CentralPanel::default().show(ui, |ui| {
                ui.centered_and_justified(|ui| {
                    ui.label("File > Open study... or drop a study.json / Autoscoper .cfg here");
                });
            });
        }
        if let Some(l) = &self.loading {
            egui::Window::new("Loading")
                .collapsible(false)
                .resizable(false)
                .anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0])
                .show(ui.ctx(), |ui| {
                    ui.label(format!("Opening {}", l.what));
                    ui.add(
                        egui::ProgressBar::new(l.fraction)
                            .text(&l.message)
                            .desired_width(360.0),
                    );
                });
        }
        if let Some(s) = &mut self.session {
            s.request_overlays(self.settings.mode);
            s.update_textures(ui.ctx(), &self.settings);
        }
        if let Some(p) = self.new_study.show(ui.ctx()) {
            self.open_asking(&p);
        }
        self.recover_modal(ui.ctx());
        self.confirm_modal(ui.ctx());
        self.autosave();
        self.update_title(ui.ctx());
        if self.loading.is_some() || self.session.as_ref().is_some_and(|s| s.timeline.playing) {
            ui.ctx().request_repaint_after(Duration::from_millis(15));
        }
        if self.frame_ms.len() >= FRAME_TIMES_KEPT {
            self.frame_ms.pop_front();
        }
        self.frame_ms
            .push_back(started.elapsed().as_secs_f64() * 1e3);
    }

    fn error_panel(&mut self, ui: &mut egui::Ui) {
        if self.errors.is_empty() {
            return;
        }
        let frame = egui::Frame::new()
            .fill(Color32::from_rgb(90, 20, 20))
            .inner_margin(6.0);
        let mut dismiss = None;
        egui::Panel::top("errors").frame(frame).show(ui, |ui| {
            for (i, e) in self.errors.iter().enumerate() {
                ui.horizontal(|ui| {
                    if ui.button("x").on_hover_text("dismiss").clicked() {
                        dismiss = Some(i);
                    }
                    ui.colored_label(
                        Color32::from_rgb(255, 200, 200),
                        egui::RichText::new(&e.title).strong(),
                    );
                    if let Some(f) = &e.file {
                        ui.monospace(f.display().to_string());
                    }
                    ui.label(&e.reason);
                });
            }
        });
        if let Some(i) = dismiss {
            self.errors.remove(i);
        }
    }
}

impl eframe::App for BiplaneApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

/// Screen position (points) of image pixel `px` in a view drawn in `rect` at `zoom` with image
/// point `centre` at its centre.
fn image_to_screen(rect: Rect, zoom: f32, centre: egui::Vec2, px: DVec2) -> Pos2 {
    rect.center() + (egui::vec2(px.x as f32, px.y as f32) - centre) * zoom
}

/// Loads a study (the demo when `path` is `None`): models, renderer, start poses, landmarks.
fn load(path: Option<&Path>, progress: &mut dyn FnMut(&str, f32)) -> Result<Loaded, AppError> {
    let fail = |title: &str, file: Option<&Path>, reason: String| AppError {
        title: title.into(),
        file: file.map(Path::to_path_buf),
        reason,
    };
    let (path, project) = match path {
        Some(p) if is_project_file(p) => {
            let project = read_project(p)
                .map_err(|e| fail("Could not open the project", Some(p), e.to_string()))?;
            (project.study.clone(), Some((p.to_path_buf(), project)))
        }
        Some(p) => (p.to_path_buf(), None),
        None => (
            crate::phantom::cache::cached_demo(
                Trial::PhantomRotation,
                DemoSize::Small,
                &mut |m, f| progress(&format!("generating the demo: {m}"), f * 0.8),
            )
            .map_err(|e| fail("Could not generate the demo study", None, e.to_string()))?,
            None,
        ),
    };
    progress("reading the study", 0.8);
    let study = match open_path(&path) {
        Ok(Opened::Study(s)) => *s,
        Ok(_) => {
            return Err(fail(
                "Not a study",
                Some(&path),
                "this is a volume or an image folder; open a study.json or an Autoscoper .cfg"
                    .into(),
            ));
        }
        Err(e) => return Err(fail("Could not open the study", Some(&path), e.to_string())),
    };
    if study.views.is_empty() || study.frame_count() == 0 {
        return Err(fail(
            "Could not open the study",
            Some(&path),
            "the study has no frames".into(),
        ));
    }
    progress("building bone models", 0.85);
    let names: Vec<String> = study.bones.iter().map(|b| b.name.clone()).collect();
    // The models go with the project's pre-processing: beads leave the CT exactly when the
    // tracker takes them out of the frames.
    let preprocess = project
        .as_ref()
        .map_or_else(PreprocessOptions::default, |(_, p)| p.preprocess);
    let models = bone_models(&study, &names, &preprocess.bone_model_options()).map_err(|e| {
        fail(
            "Could not build the bone models",
            Some(&path),
            e.to_string(),
        )
    })?;
    progress("opening the DRR renderer", 0.9);
    let renderer: Arc<dyn DrrRenderer> = Arc::from(
        create_renderer(Backend::Auto).map_err(|e| fail("No DRR renderer", None, e.to_string()))?,
    );
    let (start_poses, start_note) = start_poses(&path, &study, &models);
    progress("reading or suggesting landmarks", 0.95);
    let (landmarks, landmarks_note) = landmarks_panel::study_landmarks(&study);
    let landmark_file = study.landmarks.clone();
    Ok(Loaded {
        path,
        study: Arc::new(study),
        models: Arc::new(models),
        renderer,
        start_poses,
        start_note,
        landmarks,
        project,
        landmarks_note,
        landmark_file,
    })
}

/// Whether `path` holds a biplane project file (a JSON object whose `format` names one) rather
/// than a study; unreadable files are left to the study loader to report.
fn is_project_file(path: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(path) else {
        return false;
    };
    let family = PROJECT_FORMAT.split('/').next().unwrap_or(PROJECT_FORMAT);
    serde_json::from_str::<serde_json::Value>(&text).is_ok_and(|v| {
        v.get("format")
            .and_then(serde_json::Value::as_str)
            .is_some_and(|f| f.starts_with(family))
    })
}

/// Frame-0 poses: from `truth.csv` beside a demo study, else each bone's centroid at the point
/// nearest both beam axes (the isocentre) in its CT orientation, for the user to align.
fn start_poses(
    path: &Path,
    study: &Study,
    models: &BTreeMap<String, BoneModel>,
) -> (BTreeMap<String, Pose>, String) {
    let truth = crate::io::study_file::truth_path(path);
    if let Ok(table) = read_pose_csv(&truth) {
        let poses: BTreeMap<String, Pose> = models
            .keys()
            .filter_map(|b| Some((b.clone(), table.pose(b, 0)?.pose)))
            .collect();
        if poses.len() == models.len() {
            return (
                poses,
                format!("start poses: frame 0 of {}", truth.display()),
            );
        }
    }
    let axis = |i: usize| {
        study.views.get(i).map(|v| Ray {
            origin: v.camera.center(),
            direction: v.camera.axis(),
        })
    };
    let iso = match (axis(0), axis(1)) {
        (Some(a), Some(b)) => a.closest_approach(&b).map_or(DVec3::ZERO, |(p, _)| p),
        _ => DVec3::ZERO,
    };
    let poses = models
        .iter()
        .map(|(name, m)| (name.clone(), Pose::from_translation(iso - m.centroid_ct())))
        .collect();
    (
        poses,
        "start poses: bones at the isocentre; align them by hand".into(),
    )
}

impl Session {
    fn new(loaded: Loaded, ctx: &egui::Context) -> Self {
        let study = loaded.study;
        let bones: Vec<(String, DVec3)> = study
            .bones
            .iter()
            .filter_map(|b| Some((b.name.clone(), loaded.models.get(&b.name)?.centroid_ct())))
            .collect();
        let mut state = AppState::new(
            &study.name,
            study.frame_count(),
            study.frame_rate_hz,
            &bones,
        );
        for (name, pose) in &loaded.start_poses {
            if let Some(i) = state.bone_index(name) {
                state.set_initial_pose(i, 0, *pose);
            }
        }
        let wake = |ctx: &egui::Context| {
            let ctx = ctx.clone();
            move || ctx.request_repaint()
        };
        let overlay = OverlayRenderer::spawn(
            Arc::clone(&study),
            Arc::clone(&loaded.models),
            Arc::clone(&loaded.renderer),
            wake(ctx),
        );
        let width = study.views.first().map_or(1024, |v| v.camera.width);
        let worker = TrackWorker::spawn(
            WorkerInputs {
                study: Arc::clone(&study),
                models: Arc::clone(&loaded.models),
                renderer: Arc::clone(&loaded.renderer),
                settings: RegistrationSettings::for_image_width(width),
            },
            wake(ctx),
        );
        let n = state.frame_count;
        let frames = frame_loader::FrameLoader::spawn(Arc::clone(&study), wake(ctx));
        Self {
            path: loaded.path,
            views: study.views.iter().map(|v| XrayView::new(&v.name)).collect(),
            view_layout: vec![None; study.views.len()],
            renderer_name: loaded.renderer.description(),
            study,
            start_note: loaded.start_note,
            landmarks: loaded.landmarks,
            state,
            overlay,
            overlay_sent: None,
            drrs: Vec::new(),
            drr_level: 0,
            textures: Vec::new(),
            textures_key: None,
            worker,
            run: None,
            last_run: String::new(),
            drag: None,
            timeline: timeline::Timeline::default(),
            plots: plots::Plots::default(),
            range: (0, n.saturating_sub(1)),
            project_path: None,
            preprocess: PreprocessOptions::default(),
            saved_key: 0,
            autosaved: (0, Instant::now()),
            landmarks_note: loaded.landmarks_note,
            landmarks_panel: landmarks_panel::LandmarksPanel::new(loaded.landmark_file),
            pivots: BTreeMap::new(),
            frames,
        }
    }

    /// A hash of what a save would store apart from the frame shown and the view windows
    /// (which follow every frame in auto mode): pose revisions, bone displays, selection, the
    /// overlay look and the X-ray filters.
    fn dirty_key(&self, settings: &UiSettings) -> u64 {
        let mut h = DefaultHasher::new();
        (
            self.state.revision,
            self.state.selected,
            settings.mode,
            settings.opacity.to_bits(),
            &self.project_path,
            self.state.comparison.as_ref().map(|c| &c.path),
        )
            .hash(&mut h);
        for b in &self.state.bones {
            (b.visible, b.colour, b.locked).hash(&mut h);
        }
        let f = &self.preprocess.filters;
        (
            f.smooth_sigma_px.to_bits(),
            f.edges,
            f.local_contrast_px.to_bits(),
        )
            .hash(&mut h);
        h.finish()
    }

    /// The session as a project file's contents.
    fn project(&self, settings: &UiSettings) -> Project {
        let mut p = Project::new(self.path.clone());
        p.preprocess = self.preprocess;
        p.landmarks = self.landmarks.clone();
        p.comparison_poses = self.state.comparison.as_ref().map(|c| c.path.clone());
        for v in &self.views {
            p.views.insert(
                v.name.clone(),
                files::view_display(v.window, settings.mode, settings.opacity),
            );
        }
        files::store_state(&self.state, &mut p);
        p.layout = crate::io::project_file::ViewLayout {
            stacked: settings.stacked,
            split: f64::from(settings.split),
        };
        p
    }

    /// Restores the poses, displays, frame and selection of `project` (read from `path`).
    fn apply_project(&mut self, path: PathBuf, project: &Project, settings: &mut UiSettings) {
        files::restore_state(project, &mut self.state);
        settings.stacked = project.layout.stacked;
        settings.split = project.layout.split as f32;
        for v in &mut self.views {
            if let Some(d) = project.views.get(&v.name) {
                v.window = files::window_of(d);
                v.auto_window = false;
                settings.mode = d.overlay.into();
                settings.opacity = d.opacity as f32;
            }
        }
        if project.landmarks.is_some() {
            self.landmarks.clone_from(&project.landmarks);
        }
        self.preprocess = project.preprocess;
        self.project_path = Some(path);
    }

    /// Each view as shown: the frame under its window with the overlays composited.
    fn view_images(&self, settings: &UiSettings) -> Vec<egui::ColorImage> {
        let overlays = self.coloured_overlays(settings);
        let frame = self.state.current_frame;
        (0..self.study.views.len())
            .filter_map(|v| {
                let xray = self.study.views[v].images.frame(frame).ok()?;
                let mut image = xray_view::windowed(&xray, self.views[v].window);
                for (_, view, drr, overlay) in &overlays {
                    if *view == v {
                        files::composite(&mut image, drr, overlay);
                    }
                }
                Some(image)
            })
            .collect()
    }

    fn start_run(&mut self, command: WorkerCommand, refine: bool) -> bool {
        let started = self.worker.start(command, self.preprocess);
        if started {
            self.run = Some(Run {
                refine,
                total: 0,
                done: 0,
                started: Instant::now(),
                current: None,
            });
        }
        started
    }

    /// Tracks `scope` from `from` to `to` (see [`BiplaneApp::start_tracking`]).
    fn track(&mut self, scope: TrackScope, from: usize, to: usize) -> bool {
        let n = self.state.frame_count.saturating_sub(1);
        let (from, to) = (from.min(n), to.min(n));
        let candidates: Vec<usize> = match scope {
            TrackScope::Selected => self.state.selected.into_iter().collect(),
            TrackScope::AllUnlocked => (0..self.state.bones.len()).collect(),
        };
        let start_poses: BTreeMap<String, Pose> = candidates
            .into_iter()
            .filter(|&b| !self.state.bones[b].locked)
            .filter_map(|b| {
                Some((
                    self.state.bones[b].name.clone(),
                    self.state.pose_at(b, from)?,
                ))
            })
            .collect();
        if start_poses.is_empty() {
            return false;
        }
        let job = TrackJob {
            bones: start_poses.keys().cloned().collect(),
            from,
            to,
            start_poses,
            keyframes: self.state.keyframes(),
            done: BTreeMap::new(),
        };
        self.start_run(WorkerCommand::Track(job), false)
    }

    /// Refines the selected bone in the current frame (see [`BiplaneApp::refine_current`]).
    fn refine(&mut self) -> bool {
        let Some(bone) = self.state.selected.filter(|&b| !self.state.bones[b].locked) else {
            return false;
        };
        let frame = self.state.current_frame;
        let Some(start) = self.state.pose_at(bone, frame) else {
            return false;
        };
        let bone = self.state.bones[bone].name.clone();
        self.start_run(WorkerCommand::Refine { bone, frame, start }, true)
    }

    /// The gizmo of the selected bone in view `view` at `zoom` (screen points per pixel).
    fn gizmo(&self, view: usize, zoom: f32) -> Option<Gizmo> {
        if let Some(d) = self
            .drag
            .as_ref()
            .filter(|d| d.view == view && d.handle != Handle::Pivot)
        {
            // The dragged view keeps its start gizmo so the drag maps consistently.
            return Some(d.gizmo.clone());
        }
        let bone = self.state.selected?;
        let b = &self.state.bones[bone];
        if b.locked {
            return None;
        }
        let pose = self.state.pose_at(bone, self.state.current_frame)?;
        let camera = &self.study.views.get(view)?.camera;
        let pivot = self.pivots.get(&bone).copied().unwrap_or(b.centroid_ct);
        Gizmo::new(
            camera,
            &pose,
            b.centroid_ct,
            pivot,
            GIZMO_SCREEN_PX / f64::from(zoom),
        )
    }

    fn take_events(&mut self, errors: &mut Vec<AppError>, follow: bool) {
        for event in self.worker.take_events(EVENT_BUDGET) {
            let Some(run) = &mut self.run else {
                continue;
            };
            match event {
                TrackEvent::Started { total } => run.total = total,
                TrackEvent::Generation {
                    bone,
                    frame,
                    best_cost,
                } => {
                    if follow {
                        self.state.set_frame(frame);
                    }
                    run.current = Some((bone, frame, best_cost));
                }
                TrackEvent::FrameDone { bone, result } => {
                    run.done += 1;
                    if let Some(i) = self.state.bone_index(&bone) {
                        if run.refine {
                            // An accepted refinement is a pose edit like any other: undoable.
                            let entry = FramePose {
                                pose: result.pose,
                                status: Some(result.status),
                                cost: Some(result.cost),
                            };
                            self.state.edit(i, result.frame, Some(entry), false);
                        } else {
                            self.state.apply_result(i, &result);
                        }
                    }
                    if follow {
                        self.state.set_frame(result.frame);
                    }
                }
                TrackEvent::Finished { cancelled, error } => {
                    let what = if run.refine { "refinement" } else { "tracking" };
                    self.last_run = format!(
                        "{what} {}: {} of {} bone-frames in {:.1} s",
                        if cancelled { "cancelled" } else { "finished" },
                        run.done,
                        run.total,
                        run.started.elapsed().as_secs_f64()
                    );
                    if let Some(reason) = error {
                        errors.push(AppError {
                            title: format!("The {what} stopped"),
                            file: Some(self.path.clone()),
                            reason,
                        });
                    }
                    self.run = None;
                }
            }
        }
    }

    /// Keyboard shortcuts (only when no text field has the keyboard).
    fn keys(&mut self, ui: &egui::Ui, settings: &UiSettings) {
        use egui::{Key, Modifiers};
        let shift_cmd = Modifiers::COMMAND | Modifiers::SHIFT;
        let pressed = |m: Modifiers, k: Key| ui.input_mut(|i| i.consume_key(m, k));
        if pressed(shift_cmd, Key::Z) || pressed(Modifiers::COMMAND, Key::Y) {
            self.state.redo();
        } else if pressed(Modifiers::COMMAND, Key::Z) {
            self.state.undo();
        }
        if pressed(Modifiers::NONE, Key::ArrowLeft) {
            self.state
                .set_frame(self.state.current_frame.saturating_sub(1));
        }
        if pressed(Modifiers::NONE, Key::ArrowRight) {
            self.state.set_frame(self.state.current_frame + 1);
        }
        if pressed(Modifiers::NONE, Key::Space) {
            self.timeline.playing = !self.timeline.playing;
        }
        if pressed(Modifiers::NONE, Key::N)
            && let Some(f) = self.state.next_suspect()
        {
            self.state.set_frame(f);
        }
        if pressed(Modifiers::NONE, Key::K)
            && let Some(b) = self.state.selected
        {
            let is_key = self.state.bones[b].poses[self.state.current_frame]
                .is_some_and(|p| p.status == Some(FrameStatus::Keyframe));
            self.state.set_keyframe(b, !is_key);
        }
        if pressed(Modifiers::NONE, Key::R) && !self.worker.is_busy() {
            self.refine();
        }
        let steps = settings.steps;
        for (k, (plus, minus)) in NUDGE_KEYS.into_iter().enumerate() {
            for (key, sign) in [(plus, 1.0), (minus, -1.0)] {
                // Shift first: a plain-key check would also match the shifted press.
                let (dof, step) = if pressed(Modifiers::SHIFT, key) {
                    (k, steps.deg)
                } else if pressed(Modifiers::NONE, key) {
                    (k + 3, steps.mm)
                } else {
                    continue;
                };
                let mut delta = [0.0; 6];
                delta[dof] = sign * step;
                self.state.nudge_selected(&delta);
            }
        }
    }

    fn panels(&mut self, ui: &mut egui::Ui, settings: &mut UiSettings) {
        egui::Panel::bottom("timeline").show(ui, |ui| {
            ui.add_space(2.0);
            let events = self.plots.event_frames();
            self.timeline.show(ui, &mut self.state, &events);
            ui.add_space(2.0);
        });
        if settings.show_plots {
            egui::Panel::bottom("plots")
                .resizable(true)
                .default_size(260.0)
                .show(ui, |ui| {
                    if let Some(f) = self.plots.show(
                        ui,
                        &self.study,
                        &self.state,
                        self.landmarks.as_ref(),
                        &self.landmarks_note,
                        self.state.comparison.as_ref(),
                    ) {
                        self.state.set_frame(f);
                    }
                });
        }
        egui::Panel::left("side")
            .resizable(true)
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui, settings));
            });
        egui::CentralPanel::default().show(ui, |ui| self.views(ui, settings));
    }

    fn side_panel(&mut self, ui: &mut egui::Ui, settings: &mut UiSettings) {
        egui::CollapsingHeader::new("Bones")
            .default_open(true)
            .show(ui, |ui| {
                bones_panel::show(ui, &mut self.state);
            });
        egui::CollapsingHeader::new("Pose")
            .default_open(true)
            .show(ui, |ui| {
                let busy = self.worker.is_busy();
                if pose_panel::show(ui, &mut self.state, &mut settings.steps, busy)
                    == Some(PoseAction::Refine)
                {
                    self.refine();
                }
                self.pivot_row(ui);
            });
        egui::CollapsingHeader::new("Landmarks")
            .default_open(false)
            .show(ui, |ui| self.landmarks_ui(ui));
        egui::CollapsingHeader::new("Tracking")
            .default_open(true)
            .show(ui, |ui| {
                self.tracking_panel(ui, settings);
            });
        egui::CollapsingHeader::new("X-ray filters")
            .default_open(false)
            .show(ui, |ui| {
                let busy = self.worker.is_busy();
                filters_panel::show(ui, &mut self.preprocess.filters, busy);
            });
        egui::CollapsingHeader::new("Overlay")
            .default_open(true)
            .show(ui, |ui| {
                ui.horizontal_wrapped(|ui| {
                    for m in OverlayMode::ALL {
                        ui.radio_value(&mut settings.mode, m, m.label());
                    }
                });
                ui.add(egui::Slider::new(&mut settings.opacity, 0.0..=1.0).text("opacity"));
            });
        egui::CollapsingHeader::new("Keys")
            .default_open(false)
            .show(ui, |ui| {
                for line in KEY_HELP {
                    ui.label(*line);
                }
            });
        ui.weak(&self.start_note);
    }

    /// The selected bone's gizmo pivot: where it is and a reset (Shift+drag the centre disc
    /// moves it).
    fn pivot_row(&mut self, ui: &mut egui::Ui) {
        let Some(bone) = self.state.selected else {
            return;
        };
        ui.horizontal(|ui| match self.pivots.get(&bone).copied() {
            Some(p) => {
                let off = p - self.state.bones[bone].centroid_ct;
                ui.label(format!(
                    "pivot {:+.1} {:+.1} {:+.1} mm from the centroid (CT)",
                    off.x, off.y, off.z
                ));
                if ui.button("reset pivot to centroid").clicked() {
                    self.pivots.remove(&bone);
                }
            }
            None => {
                ui.weak(
                    "rings turn about the centroid; Shift+drag the centre disc moves the pivot",
                );
            }
        });
    }

    fn tracking_panel(&mut self, ui: &mut egui::Ui, settings: &mut UiSettings) {
        ui.horizontal(|ui| {
            ui.radio_value(
                &mut settings.scope,
                TrackScope::AllUnlocked,
                "all unlocked bones",
            );
            ui.radio_value(&mut settings.scope, TrackScope::Selected, "selected");
        });
        let busy = self.worker.is_busy();
        let n = self.state.frame_count.saturating_sub(1);
        let now = self.state.current_frame;
        let mut job = None;
        ui.horizontal(|ui| {
            if ui
                .add_enabled(!busy, egui::Button::new("<< track back"))
                .on_hover_text("from this frame to frame 0")
                .clicked()
            {
                job = Some((now, 0));
            }
            if ui
                .add_enabled(!busy, egui::Button::new("track >>"))
                .on_hover_text("from this frame to the last")
                .clicked()
            {
                job = Some((now, n));
            }
        });
        ui.horizontal(|ui| {
            ui.label("range");
            ui.add(egui::DragValue::new(&mut self.range.0).range(0..=n));
            ui.label("to");
            ui.add(egui::DragValue::new(&mut self.range.1).range(0..=n));
            if ui
                .add_enabled(!busy, egui::Button::new("track range"))
                .clicked()
            {
                job = Some(self.range);
            }
        });
        if let Some((from, to)) = job {
            self.track(settings.scope, from, to);
        }
        if let Some(run) = &self.run {
            let elapsed = run.started.elapsed().as_secs_f64();
            let per = if run.done > 0 {
                elapsed / run.done as f64
            } else {
                f64::NAN
            };
            let eta = per * run.total.saturating_sub(run.done) as f64;
            let fraction = run.done as f32 / run.total.max(1) as f32;
            let text = if run.done > 0 {
                format!(
                    "{}/{}  {per:.2} s/frame  ETA {eta:.0} s",
                    run.done, run.total
                )
            } else {
                format!("{}/{}", run.done, run.total)
            };
            // The cancel button comes first in a row of its own with the bar, and the status
            // line below is always there: nothing moves the button while a run starts (a
            // click aimed at it as the first status line appeared used to miss).
            ui.horizontal(|ui| {
                if ui.button("cancel").clicked() {
                    self.worker.cancel();
                }
                ui.add(egui::ProgressBar::new(fraction).text(text));
            });
            match &run.current {
                Some((bone, frame, cost)) => {
                    ui.label(format!("{bone}, frame {frame}: best cost {cost:.3}"))
                }
                None => ui.weak("starting"),
            };
            ui.ctx().request_repaint_after(Duration::from_millis(100));
        } else if !self.last_run.is_empty() {
            ui.label(&self.last_run);
        }
    }

    fn views(&mut self, ui: &mut egui::Ui, settings: &mut UiSettings) {
        let count = self.study.views.len();
        let frame_index = self.state.current_frame;
        let mut outputs = vec![ViewOutput::default(); count];
        self.frames.update(frame_index);
        let mut show_view = |s: &mut Self, ui: &mut egui::Ui, v: usize| {
            // Decoding happens on the loader thread: meanwhile the last frame stays up.
            let (frame, shown_index) = match s.frames.shown(v, frame_index) {
                frame_loader::Shown::Ready(f) => (f, frame_index),
                frame_loader::Shown::Stale(i, f) => (f, i),
                frame_loader::Shown::Pending => {
                    ui.label(format!("decoding frame {frame_index}..."));
                    return;
                }
                frame_loader::Shown::Failed(e) => {
                    ui.colored_label(Color32::LIGHT_RED, e);
                    return;
                }
            };
            let zoom = s.views[v].zoom();
            let gizmo = s.gizmo(v, zoom);
            let hot = s.drag.as_ref().filter(|d| d.view == v).map(|d| d.handle);
            let quads: Vec<OverlayQuad> = s
                .textures
                .iter()
                .filter(|(view, _, _)| *view == v)
                .map(|(_, q, _)| *q)
                .collect();
            outputs[v] = s.views[v].show(ui, &frame, shown_index, &quads, gizmo.as_ref(), hot);
            s.view_layout[v] = s.views[v].layout();
            if shown_index != frame_index
                && let Some((rect, _, _)) = s.view_layout[v]
            {
                ui.painter().text(
                    rect.left_top() + egui::vec2(8.0, 8.0),
                    egui::Align2::LEFT_TOP,
                    format!("decoding frame {frame_index}... (showing {shown_index})"),
                    egui::FontId::proportional(14.0),
                    Color32::from_rgb(255, 220, 120),
                );
            }
        };
        let room = ui.available_rect_before_wrap();
        let (rects, bar) = xray_view::split_rects(room, count, settings.split, settings.stacked);
        if let Some(bar) = bar {
            settings.split = xray_view::split_bar(ui, room, bar, settings.split, settings.stacked);
        }
        for (v, r) in rects.into_iter().enumerate() {
            ui.scope_builder(egui::UiBuilder::new().max_rect(r), |ui| {
                show_view(self, ui, v)
            });
        }
        let clicked = ui.input(|i| i.pointer.primary_clicked());
        for (v, out) in outputs.into_iter().enumerate() {
            self.gizmo_drag(v, &out);
            self.draw_comparison(ui, v);
            self.draw_landmarks(ui, v);
            if clicked
                && self.landmarks_panel.is_picking()
                && let Some(px) = out.pointer_px
            {
                self.landmark_click(v, px);
            }
        }
    }

    /// Turns a view's gizmo interaction into pose edits (one undoable edit per drag).
    fn gizmo_drag(&mut self, view: usize, out: &ViewOutput) {
        if let Some((handle, from_px)) = out.grabbed
            && let Some(bone) = self.state.selected
            && let Some(start_pose) = self.state.pose_at(bone, self.state.current_frame)
            && let Some(gizmo) = self.gizmo(view, self.views[view].zoom())
        {
            self.state.undo.close();
            self.drag = Some(Drag {
                bone,
                view,
                handle,
                from_px,
                gizmo,
                start_pose,
            });
        }
        let Some(d) = self.drag.as_ref().filter(|d| d.view == view) else {
            return;
        };
        if d.handle == Handle::Pivot
            && let Some(to) = out.drag_px
            && let Some(p) = d.gizmo.moved_pivot(d.from_px, to)
        {
            self.pivots.insert(d.bone, d.start_pose.inverse().apply(p));
        } else if let Some(to) = out.drag_px
            && let Some(delta) = d.gizmo.drag_delta(d.handle, d.from_px, to)
        {
            let centroid = self.state.bones[d.bone].centroid_ct;
            let pose = moved(&d.start_pose, centroid, &delta);
            self.state.edit_pose(d.bone, pose, true);
        }
        if out.released {
            self.drag = None;
            self.state.undo.close();
        }
    }

    /// Sends an overlay request when frame, poses, visibility or drag state changed: a coarse
    /// level while dragging (interactive), full resolution otherwise.
    fn request_overlays(&mut self, _mode: OverlayMode) {
        let width = self.study.views.first().map_or(256, |v| v.camera.width);
        let level = if self.drag.is_some() {
            1 + u32::from(width >= 1024)
        } else {
            0
        };
        let frame = self.state.current_frame;
        let mut items = Vec::new();
        for (i, b) in self.state.bones.iter().enumerate() {
            if !b.visible {
                continue;
            }
            let Some(pose) = b.shown(frame).map(|p| p.pose) else {
                continue;
            };
            for view in 0..self.study.views.len() {
                items.push(OverlayItem {
                    bone: i,
                    bone_name: b.name.clone(),
                    view,
                    pose,
                });
            }
        }
        let mut h = DefaultHasher::new();
        (level, frame).hash(&mut h);
        for it in &items {
            (it.bone, it.view, it.pose.to_row_major().map(f64::to_bits)).hash(&mut h);
        }
        let tag = h.finish();
        if self.overlay_sent != Some(tag) {
            self.overlay_sent = Some(tag);
            self.overlay.request(OverlayRequest { tag, level, items });
        }
    }

    fn take_overlays(&mut self, errors: &mut Vec<AppError>) {
        if let Some(r) = self.overlay.latest() {
            if let Some(e) = r.error
                && !errors.iter().any(|x| x.reason == e)
            {
                errors.push(AppError {
                    title: "Overlay rendering failed".into(),
                    file: None,
                    reason: e,
                });
            }
            self.drrs = r.images;
            self.drr_level = r.level;
            self.textures_key = None;
        }
    }

    /// Re-colours the overlay textures when the DRRs, the look or the bones' colours changed.
    fn update_textures(&mut self, ctx: &egui::Context, settings: &UiSettings) {
        let mut h = DefaultHasher::new();
        (
            settings.mode,
            settings.opacity.to_bits(),
            self.state.current_frame,
        )
            .hash(&mut h);
        for b in &self.state.bones {
            (b.colour, b.visible).hash(&mut h);
        }
        // Difference and checkerboard need the X-ray, which may arrive after the DRRs.
        for v in 0..self.study.views.len() {
            self.frames
                .ready(v, self.state.current_frame)
                .is_some()
                .hash(&mut h);
        }
        let key = h.finish();
        if self.textures_key == Some(key) {
            return;
        }
        self.textures_key = Some(key);
        let mut textures = Vec::new();
        for (bone, view, drr, image) in self.coloured_overlays(settings) {
            let f = (1u32 << drr.level) as f32;
            let roi = drr.roi;
            // Level pixel p covers full-resolution [f p - 0.5, f (p + 1) - 0.5).
            let rect = Rect::from_min_max(
                pos2(f * roi.x0 as f32 - 0.5, f * roi.y0 as f32 - 0.5),
                pos2(
                    f * (roi.x0 + roi.width) as f32 - 0.5,
                    f * (roi.y0 + roi.height) as f32 - 0.5,
                ),
            );
            let handle =
                ctx.load_texture(format!("drr-{bone}-{view}"), image, TextureOptions::LINEAR);
            textures.push((
                view,
                OverlayQuad {
                    texture: handle.id(),
                    rect,
                },
                handle,
            ));
        }
        self.textures = textures;
    }

    /// The DRRs on hand of the visible bones, coloured by the look of `settings`:
    /// `(bone, view, drr, image)`.
    fn coloured_overlays(
        &self,
        settings: &UiSettings,
    ) -> Vec<(usize, usize, &DrrImage, egui::ColorImage)> {
        let needs_xray = matches!(
            settings.mode,
            OverlayMode::Difference | OverlayMode::Checkerboard
        );
        let mut out = Vec::new();
        for (bone, view, drr) in &self.drrs {
            let Some(b) = self.state.bones.get(*bone).filter(|b| b.visible) else {
                continue;
            };
            if drr.values.is_empty() {
                continue;
            }
            let xray = needs_xray
                .then(|| self.frames.ready(*view, self.state.current_frame))
                .flatten();
            let look = Look {
                mode: settings.mode,
                colour: b.colour,
                opacity: settings.opacity,
            };
            out.push((*bone, *view, drr, colourise(drr, &look, xray.as_deref())));
        }
        out
    }
}
