//! `biplane init` on a study file: the poses of the asked bones in one frame found by
//! [`super::find_pose`], the largest bone first and each one found modelled in the DRRs of the
//! next (so a found humerus is not read as mismatch by the radius), written as a pose CSV that
//! `track --init` takes, with each bone's candidates, margin and timings for the report. The
//! per-bone loop ([`FrameSearch::bones`]) is shared with the app's worker, which searches the
//! frame with the app's models and the other bones at their current poses. [`default_start`]
//! is what `track`, `register` and `batch` start from without an `--init`.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::AtomicBool;

use glam::DVec2;
use serde::Serialize;

use super::side_by_side::{EndToEnd, end_to_end_pairs};
use super::{
    Clicks, Found, InitOptions, MIN_SEARCH_PX, StageError, find_pose, search_level, stage_errors,
};
use crate::drr::{BoneModel, DrrRenderer};
use crate::io::open::open_study;
use crate::io::pose_csv::{PoseRecord, PoseTable, read_pose_csv, write_pose_csv};
use crate::io::study_file::truth_path;
use crate::model::{Camera, Pose, Study};
use crate::track::context::load_frame;
use crate::track::preprocess::{PreprocessOptions, Preprocessed};
use crate::track::run::{Init, chosen_bones};
use crate::track::{
    ExposureLag, RegistrationSettings, TrackContext, TrackError, ViewFrame, bone_models,
};

/// One candidate pose as reported.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CandidateReport {
    /// The pose, 4x4 row-major.
    pub pose: [f64; 16],
    /// Its cost after the full registration.
    pub cost: f64,
    /// Seconds of its full registration.
    pub seconds: f64,
    /// Rotation (deg) and centroid distance (mm) from the demo truth, when there is one.
    pub error: Option<[f64; 2]>,
}

/// What the search found for one bone.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoneReport {
    /// The bone.
    pub bone: String,
    /// `automatic`, `centre clicks` or `axis clicks`.
    pub mode: String,
    /// Distinct candidates, best first; the first is the pose written.
    pub candidates: Vec<CandidateReport>,
    /// Cost of the second candidate less the best's (`None` with one candidate).
    pub margin: Option<f64>,
    /// Whether the margin is under [`super::AMBIGUOUS_MARGIN`].
    pub ambiguous: bool,
    /// Seconds for this bone.
    pub seconds: f64,
    /// Seconds of the exhaustive search and of the short refinements.
    pub stage_seconds: [f64; 2],
    /// Orientations times positions scored by the exhaustive search.
    pub poses_scored: usize,
    /// With a known pose (the truth): how near each stage came to it (empty without one).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub truth_stages: Vec<StageError>,
}

/// What `biplane init` found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InitReport {
    /// The frame searched.
    pub frame: usize,
    /// Per bone, in the order searched (largest first).
    pub bones: Vec<BoneReport>,
    /// Whether a cancel request ended it (the bones searched so far are reported).
    pub cancelled: bool,
    /// Side-by-side bones whose best poses put their long axes far apart: one is likely
    /// turned end to end ([`end_to_end_pairs`]).
    pub end_to_end: Vec<EndToEnd>,
    /// The best pose of each bone, with its cost: what `out` gets (empty when cancelled).
    #[serde(skip)]
    pub poses: PoseTable,
}

/// `clicks` (view name, full-resolution px) as [`Clicks`] in the study's view order; errors on
/// an unknown view name.
pub fn clicks_by_view(study: &Study, clicks: &[(String, DVec2)]) -> Result<Clicks, TrackError> {
    let mut per_view = vec![Vec::new(); study.views.len()];
    for (name, uv) in clicks {
        let Some(i) = study
            .views
            .iter()
            .position(|v| v.name.eq_ignore_ascii_case(name))
        else {
            let known: Vec<&str> = study.views.iter().map(|v| v.name.as_str()).collect();
            return Err(TrackError::Setup(format!(
                "--click names view {name:?}; the study's views are {}",
                known.join(", ")
            )));
        };
        per_view[i].push(*uv);
    }
    Ok(Clicks { per_view })
}

/// What [`run_init`] searches.
pub struct InitJob<'a> {
    /// The bones (empty: all), searched largest first.
    pub bones: &'a [String],
    /// The frame.
    pub frame: usize,
    /// Clicks by view name (one bone only).
    pub clicks: &'a [(String, DVec2)],
    /// Search options.
    pub options: InitOptions,
    /// The study's registration settings.
    pub settings: &'a RegistrationSettings,
    /// X-ray pre-processing.
    pub preprocess: PreprocessOptions,
}

impl<'a> InitJob<'a> {
    /// The search of `bones` at `frame` from nothing (no clicks) with the default options: what
    /// `track`, `register` and `batch` run without an `--init`.
    pub fn automatic(
        bones: &'a [String],
        frame: usize,
        settings: &'a RegistrationSettings,
        preprocess: PreprocessOptions,
    ) -> Self {
        Self {
            bones,
            frame,
            clicks: &[],
            options: InitOptions::default(),
            settings,
            preprocess,
        }
    }
}

/// Runs `job` on the study at `study_path` and writes the best pose of each bone to `out`
/// (atomically, after every bone is found; nothing is written when cancelled). The
/// candidates and the stages are judged against the poses of `truth` (default: the demo's
/// `truth.csv` beside the study, when there is one), for the report only.
pub fn run_init(
    study_path: &Path,
    job: &InitJob<'_>,
    renderer: &dyn DrrRenderer,
    out: Option<&Path>,
    truth: Option<&Path>,
    cancel: Option<&AtomicBool>,
    progress: &mut dyn FnMut(&str, &str, f32),
) -> Result<InitReport, TrackError> {
    let study = open_study(study_path)?;
    if job.frame >= study.frame_count() {
        return Err(TrackError::Setup(format!(
            "frame {} is past the study's last frame ({})",
            job.frame,
            study.frame_count().saturating_sub(1)
        )));
    }
    let mut bones = chosen_bones(&study, job.bones)?;
    if !job.clicks.is_empty() && bones.len() != 1 {
        return Err(TrackError::Setup(
            "--click places one bone: give exactly one --bone with clicks".into(),
        ));
    }
    let clicks = clicks_by_view(&study, job.clicks)?;
    let models = bone_models(&study, &bones, &job.preprocess.bone_model_options())?;
    largest_first(&mut bones, &models);
    let images = load_search_frame(
        &study,
        &models,
        renderer,
        job.settings,
        job.preprocess,
        job.frame,
    )?;
    let truth = match truth {
        Some(path) => Some(read_pose_csv(path)?),
        None => read_pose_csv(&truth_path(study_path)).ok(),
    };
    let search = FrameSearch {
        cameras: study.views.iter().map(|v| &v.camera).collect(),
        images: &images,
        renderer,
        settings: job.settings,
        options: &job.options,
        clicks: &clicks,
        cancel,
    };
    let order: Vec<(&str, &BoneModel)> = bones.iter().map(|b| (b.as_str(), &models[b])).collect();
    let mut reports = Vec::new();
    let mut rows = Vec::new();
    let finished = search.bones(&order, &[], progress, &mut |bone, model, result| {
        let truth_pose = truth
            .as_ref()
            .and_then(|t| t.pose(bone, job.frame))
            .map(|r| r.pose);
        let c = model.centroid_ct();
        let error = |p: &Pose| {
            truth_pose.map(|t| {
                [
                    t.rotation_angle_to_deg(p),
                    (t.apply(c) - p.apply(c)).length(),
                ]
            })
        };
        reports.push(BoneReport {
            bone: bone.to_string(),
            mode: mode_name(&clicks).into(),
            candidates: result
                .candidates
                .iter()
                .map(|k| CandidateReport {
                    pose: k.pose.to_row_major(),
                    cost: k.cost,
                    seconds: k.seconds,
                    error: error(&k.pose),
                })
                .collect(),
            margin: result.margin,
            ambiguous: result.ambiguous(),
            seconds: result.seconds,
            stage_seconds: result.stage_seconds,
            poses_scored: result.poses_scored,
            truth_stages: truth_pose.map_or_else(Vec::new, |t| stage_errors(result, &t, c)),
        });
        rows.push(PoseRecord {
            frame: job.frame,
            time_s: study.frame_time_s(0, job.frame),
            bone: bone.to_string(),
            pose: result.candidates[0].pose,
            extra: vec![format!("{:.6}", result.candidates[0].cost)],
        });
    })?;
    if !finished {
        return Ok(InitReport {
            frame: job.frame,
            bones: reports,
            cancelled: true,
            end_to_end: Vec::new(),
            poses: PoseTable::default(),
        });
    }
    let found: Vec<(&str, &BoneModel, Pose)> = rows
        .iter()
        .map(|r| (r.bone.as_str(), &models[&r.bone], r.pose))
        .collect();
    let end_to_end = end_to_end_pairs(&found);
    let poses = PoseTable {
        extra_columns: vec!["cost".into()],
        rows,
    };
    if let Some(out) = out {
        write_pose_csv(out, &poses)?;
    }
    Ok(InitReport {
        frame: job.frame,
        bones: reports,
        cancelled: false,
        end_to_end,
        poses,
    })
}

/// The start of `track`, `register` and `batch` without an `--init`: the demo truth when
/// `truth.csv` lies beside the study at `study_path`, else the poses `job` finds (said in
/// `notes`, with each ambiguous bone), written to `OUT.start.csv` beside `track_out` when there
/// is one (so a later run can take them as `--init`). `None` when `cancel` ended the search.
pub fn default_start(
    study_path: &Path,
    job: &InitJob<'_>,
    renderer: &dyn DrrRenderer,
    track_out: Option<&Path>,
    cancel: Option<&AtomicBool>,
    notes: &mut dyn FnMut(&str),
    progress: &mut dyn FnMut(&str, &str, f32),
) -> Result<Option<Init>, TrackError> {
    if truth_path(study_path).is_file() {
        return Ok(Some(Init::Truth));
    }
    let start = track_out.map(|o| o.with_extension("start.csv"));
    notes(&format!(
        "no --init and no demo truth beside {}: finding the start poses at frame {} \
         (biplane init){}",
        study_path.display(),
        job.frame,
        start
            .as_ref()
            .map_or_else(String::new, |s| format!(", written to {}", s.display()))
    ));
    let report = run_init(
        study_path,
        job,
        renderer,
        start.as_deref(),
        None,
        cancel,
        progress,
    )?;
    if report.cancelled {
        return Ok(None);
    }
    for b in report.bones.iter().filter(|b| b.ambiguous) {
        notes(&format!(
            "warning: {}'s start pose is ambiguous (margin {:.4}): check it, or run biplane \
             init with clicks",
            b.bone,
            b.margin.unwrap_or(0.0)
        ));
    }
    for pair in &report.end_to_end {
        notes(&format!("warning: {}", pair.warning()));
    }
    Ok(Some(match start {
        Some(path) => Init::Csv(path),
        None => Init::Found(report.poses),
    }))
}

/// One frame to find bones in: its views (cameras in study order, with their pre-processed
/// images) and how to search.
pub struct FrameSearch<'a> {
    /// The views' cameras, in the study's view order.
    pub cameras: Vec<&'a Camera>,
    /// The frame's pre-processed images, one per camera (with the pyramid levels of
    /// [`frame_loading`]).
    pub images: &'a [Preprocessed],
    /// The DRR backend.
    pub renderer: &'a dyn DrrRenderer,
    /// The study's registration settings.
    pub settings: &'a RegistrationSettings,
    /// Search options.
    pub options: &'a InitOptions,
    /// Clicks on the bone (one bone only).
    pub clicks: &'a Clicks,
    /// Raised to stop the search.
    pub cancel: Option<&'a AtomicBool>,
}

impl FrameSearch<'_> {
    /// Finds `bones` in order (see [`largest_first`]), each one found modelled at its best pose
    /// in the DRRs of the next, beside the bones of `fixed` at their known poses. `progress`
    /// gets the bone, the stage and its fraction done; `found` each bone's result as it comes.
    /// Returns whether every bone was searched (`false`: cancelled).
    pub fn bones(
        &self,
        bones: &[(&str, &BoneModel)],
        fixed: &[(&BoneModel, Pose)],
        progress: &mut dyn FnMut(&str, &str, f32),
        found: &mut dyn FnMut(&str, &BoneModel, &Found),
    ) -> Result<bool, TrackError> {
        let mut others: Vec<(&BoneModel, Pose)> = fixed.to_vec();
        for &(bone, model) in bones {
            let views: Vec<ViewFrame<'_>> = self
                .cameras
                .iter()
                .zip(self.images)
                .map(|(camera, image)| ViewFrame {
                    camera,
                    image,
                    lag: ExposureLag::Fixed(Pose::IDENTITY),
                    others: &others,
                })
                .collect();
            let result = find_pose(
                model,
                self.renderer,
                &views,
                self.settings,
                self.options,
                self.clicks,
                self.cancel,
                &mut |stage, f| progress(bone, stage, f),
            )?;
            let Some(result) = result else {
                return Ok(false);
            };
            found(bone, model, &result);
            others.push((model, result.candidates[0].pose));
        }
        Ok(true)
    }
}

/// Sorts `bones` largest first (by the volume of each model's box), the order
/// [`FrameSearch::bones`] searches them in: a found large bone is then modelled in the DRRs of
/// the smaller ones.
pub fn largest_first(bones: &mut [String], models: &BTreeMap<String, BoneModel>) {
    bones.sort_by(|a, b| {
        let size = |n: &String| models.get(n).map_or(0.0, size_mm3);
        size(b).total_cmp(&size(a))
    });
}

/// The pre-processed views of `frame` with the pyramid levels the search and the
/// registration `settings` need ([`frame_loading`]), as [`load_frame`] makes them.
pub fn load_search_frame(
    study: &Study,
    models: &BTreeMap<String, BoneModel>,
    renderer: &dyn DrrRenderer,
    settings: &RegistrationSettings,
    preprocess: PreprocessOptions,
    frame: usize,
) -> Result<Vec<Preprocessed>, TrackError> {
    let loading = frame_loading(study, settings);
    load_frame(
        &TrackContext::new(study, models, renderer, &loading, preprocess),
        frame,
    )
}

/// `settings` with the one pyramid level that loading a frame for the search needs: the
/// deeper of the settings' deepest and [`search_level`] (for [`load_frame`]).
pub fn frame_loading(study: &Study, settings: &RegistrationSettings) -> RegistrationSettings {
    let width = study
        .views
        .iter()
        .map(|v| v.camera.width)
        .min()
        .unwrap_or(0);
    let height = study
        .views
        .iter()
        .map(|v| v.camera.height)
        .min()
        .unwrap_or(0);
    let deepest = settings
        .levels
        .iter()
        .copied()
        .chain([search_level(width, height, MIN_SEARCH_PX)])
        .max()
        .unwrap_or(0);
    RegistrationSettings {
        levels: vec![deepest],
        ..settings.clone()
    }
}

/// The search mode `clicks` ask for.
fn mode_name(clicks: &Clicks) -> &'static str {
    match clicks.per_view.first().map_or(0, Vec::len) {
        0 => "automatic",
        1 => "centre clicks",
        _ => "axis clicks",
    }
}

/// The volume (mm^3) of the bone's box, to search the largest bone first.
fn size_mm3(model: &BoneModel) -> f64 {
    let [lo, hi] = model.bbox_ct();
    let d = hi - lo;
    d.x * d.y * d.z
}
