//! Opening a study off the UI thread: the loader job (a study, a project file or the demo),
//! the models, renderer, start poses and landmarks it yields, and the [`Session`] built from them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use glam::DVec3;

use crate::drr::{Backend, BoneModel, DrrRenderer, create_renderer};
use crate::io::bone_roles::study_roles;
use crate::io::open::{Opened, open_path};
use crate::io::pose_csv::read_pose_csv;
use crate::kinematics::LandmarkSet;
use crate::model::{Pose, Ray, RoleAssignment, Study};
use crate::phantom::{DemoOptions, DemoSize, Trial};
use crate::track::preprocess::PreprocessOptions;
use crate::track::{RegistrationSettings, bone_models};

use super::loader::Loading;
use super::overlay::OverlayRenderer;
use super::project_file::{PROJECT_FORMAT, Project, read_project};
use super::series::default_plotted_bone;
use super::state::AppState;
use super::worker::{TrackWorker, WorkerInputs};
use super::xray_view::XrayView;
use super::{
    AppError, BiplaneApp, Session, comparison, files, frame_loader, landmarks_panel, plots, review,
    timeline,
};

/// A study loaded off the UI thread, ready to become a [`Session`].
pub(super) struct Loaded {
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
    /// The bones' roles (given in the study file, else guessed from the names).
    roles: BTreeMap<String, RoleAssignment>,
}

impl BiplaneApp {
    pub(super) fn start_loading(&mut self, path: Option<PathBuf>) {
        let what = path
            .as_ref()
            .map_or("the demo study".to_string(), |p| p.display().to_string());
        self.start_job(what, move |progress| load(path.as_deref(), progress));
    }

    /// Runs `job` on the loader thread, the study it gives to be opened when it is ready.
    pub(super) fn start_job(
        &mut self,
        what: String,
        job: impl FnOnce(&mut dyn FnMut(&str, f32)) -> Result<Loaded, AppError> + Send + 'static,
    ) {
        match Loading::spawn(what, self.ctx.clone(), job) {
            Ok(l) => self.loading = Some(l),
            Err(e) => self.errors.push(e),
        }
    }

    pub(super) fn poll_loading(&mut self) {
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
                &DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1),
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
    let roles = study_roles(&study)
        .map_err(|e| fail("Could not read the bone roles", Some(&path), e.to_string()))?;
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
        roles,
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
        for b in &mut state.bones {
            b.role = loaded.roles.get(&b.name).copied();
        }
        // A wrist (radius and third metacarpal) plots the wrist's angles first.
        if let Some(i) = default_plotted_bone(&state) {
            state.selected = Some(i);
        }
        let mut landmarks = loaded.landmarks;
        if let Some(set) = &mut landmarks {
            set.roles = state.roles();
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
        let settings = RegistrationSettings::for_image_width(width);
        let sd_limits = review::SdLimits {
            deg: settings.suspect_sd_deg,
            mm: settings.suspect_sd_mm,
        };
        let worker = TrackWorker::spawn(
            WorkerInputs {
                study: Arc::clone(&study),
                models: Arc::clone(&loaded.models),
                renderer: Arc::clone(&loaded.renderer),
                settings,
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
            landmarks,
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
            review: review::ReviewPanel::default(),
            sd_limits,
            find: super::find_pose::FindPosePanel::new(),
            smoothed: super::smoothed::SmoothedTrajectory::default(),
        }
    }
}
