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
//! were saved), assembles a new study from its parts ([`new_study`]), calibrates a view's
//! camera from a calibration object ([`calibrate_window`], its state in
//! [`calibration_clicks`]), saves the project (and autosaves it while there are unsaved
//! changes; a newer autosave is offered back at open), asks before unsaved work is dropped
//! (closing the window, opening another study), and exports pose CSVs, Autoscoper `.tra`
//! files and the views as PNG ([`files`]).
//!
//! This file holds the app's types and one frame's order ([`BiplaneApp::show`]); the
//! `impl` blocks of [`BiplaneApp`] and the open session are split by job: `loading` (a study
//! off the UI thread, start poses), `session` (the project mapping, unsaved changes),
//! `menus` (menus, file dialogs, modals, errors), [`files`] (save, autosave, exports),
//! `tracking_panel`, `views` (panels, views, gizmo drags), [`overlay`] (overlay requests and
//! textures) and `keys`. The Review panel ([`review`]) lists the tracked bone-frames least
//! certain first; the Find pose section ([`find_pose`]) searches a bone's first pose; the
//! trajectory toggle ([`smoothed`]) shows the tracked bones smoothed by their standard
//! deviations.

pub mod bones_panel;
pub mod calibrate_window;
pub mod calibration_clicks;
pub mod comparison;
pub mod files;
pub mod filters_panel;
pub mod find_pose;
pub mod frame_loader;
pub mod gizmo;
mod keys;
pub mod landmarks_panel;
mod loader;
mod loading;
mod menus;
pub mod new_study;
mod newest_job;
pub mod overlay;
pub mod plots;
pub mod pose_panel;
pub mod project_file;
pub mod review;
pub mod series;
mod series_job;
mod session;
pub mod smoothed;
pub mod state;
pub mod timeline;
mod tracking_panel;
pub mod undo;
mod views;
pub mod worker;
pub mod xray_view;

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use egui::{Color32, Pos2, Rect, TextureHandle};
use glam::{DVec2, DVec3};

use crate::drr::DrrImage;
use crate::kinematics::LandmarkSet;
use crate::model::{Pose, Study};
use crate::track::preprocess::PreprocessOptions;

use gizmo::{Gizmo, Handle};
use loader::Loading;
use loading::Loaded;
use overlay::{OverlayMode, OverlayRenderer};
use pose_panel::NudgeSteps;
use state::AppState;
use worker::TrackWorker;
use xray_view::{OverlayQuad, XrayView};

/// UI frame durations kept for [`BiplaneApp::frame_stats`].
const FRAME_TIMES_KEPT: usize = 10_000;

/// What a file dialog is asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Dialog {
    /// A study or project file to open.
    Open,
    /// Where to write the pose CSV.
    ExportCsv,
    /// Where to write the smoothed trajectory's pose CSV.
    ExportSmoothedCsv,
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
    /// An Autoscoper `.tra` to import as the poses of its bone.
    ImportTra,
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
    /// Whether the Review panel is shown (when there are tracked frames to list).
    pub show_review: bool,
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
            show_review: true,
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

/// What a worker run does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RunKind {
    /// Tracking over frames.
    Track,
    /// Refining one frame.
    Refine,
    /// Finding first poses ([`find_pose`]).
    FindPose,
}

/// A tracking, refinement or pose search run in progress.
struct Run {
    kind: RunKind,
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
    /// The Review section's list.
    review: review::ReviewPanel,
    /// The standard deviations above which the tracker calls a frame suspect (its settings').
    sd_limits: review::SdLimits,
    /// The Find pose section (clicks, search progress, candidates).
    find: find_pose::FindPosePanel,
    /// The smoothed trajectory toggle and its copy of the poses.
    smoothed: smoothed::SmoothedTrajectory,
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
    /// The "Calibrate a view" window.
    calibrate: calibrate_window::CalibrateWindow,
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
            calibrate: calibrate_window::CalibrateWindow::new(ctx),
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

    /// The "Calibrate a view" window (File > Calibrate a view from an object...).
    pub fn calibrate_window(&mut self) -> &mut calibrate_window::CalibrateWindow {
        &mut self.calibrate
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
            s.request_overlays();
            s.update_textures(ui.ctx(), &self.settings);
        }
        if let Some(p) = self.new_study.show(ui.ctx()) {
            self.open_asking(&p);
        }
        self.calibrate.show(ui.ctx());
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
