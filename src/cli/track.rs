//! `biplane register` (one bone, one frame) and `biplane track` (bones over a frame range,
//! written row by row to a pose CSV, resumable). Start poses come from `--init` (a pose CSV
//! holding the start frame, `truth`, or a seeded perturbation of either), else, for demo
//! studies, from `truth.csv` beside the study.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use glam::DVec3;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, UnitSphere};

use super::open::open_study;
use crate::drr::DrrRenderer;
use crate::io::pose_csv::{PoseCsvAppender, PoseRecord, PoseTable, read_pose_csv};
use crate::model::Pose;
use crate::track::preprocess::PreprocessOptions;
use crate::track::tracker::load_frame;
use crate::track::{
    FrameStatus, RegistrationSettings, TrackContext, TrackError, TrackEvent, TrackJob, bone_models,
    register, simultaneous_views, track,
};

/// Where a registration starts.
#[derive(Debug, Clone, PartialEq)]
pub enum Init {
    /// The pose of the bone in a pose CSV at the frame.
    Csv(PathBuf),
    /// The demo truth (`truth.csv` beside the study).
    Truth,
    /// A pose moved by a random rotation of `deg` degrees about a random axis through the
    /// centroid and a random translation of `mm` millimetres (seeded): the pose of the bone in
    /// the CSV `around` at the frame, else the demo truth.
    Perturb {
        /// Rotation angle (deg).
        deg: f64,
        /// Translation length (mm).
        mm: f64,
        /// Pose CSV holding the pose to perturb; `None` for the demo truth.
        around: Option<PathBuf>,
    },
}

impl Init {
    /// The pose CSV this start reads: the `--init` CSV, the one a perturbation moves, else
    /// `truth.csv` beside the study at `study_path`.
    pub fn table_path(&self, study_path: &Path) -> PathBuf {
        match self {
            Self::Csv(p)
            | Self::Perturb {
                around: Some(p), ..
            } => p.clone(),
            Self::Truth | Self::Perturb { around: None, .. } => truth_path(study_path),
        }
    }

    /// The start pose of `bone` at `frame` from `table` (read from [`Init::table_path`],
    /// named `path` in errors); `centroid_ct` (CT mm) is the pivot of a perturbation drawn
    /// from `seed`.
    pub fn start_pose(
        &self,
        table: &PoseTable,
        path: &Path,
        bone: &str,
        frame: usize,
        centroid_ct: DVec3,
        seed: u64,
    ) -> Result<Pose, TrackError> {
        let base = pose_from(table, path, bone, frame)?;
        Ok(match self {
            Self::Perturb { deg, mm, .. } => perturb(&base, centroid_ct, *deg, *mm, seed),
            Self::Csv(_) | Self::Truth => base,
        })
    }

    /// Parses `truth`, `perturb:DEG,MM`, `perturb:DEG,MM@CSV` or a CSV path.
    pub fn parse(text: &str) -> Result<Self, String> {
        if text == "truth" {
            return Ok(Self::Truth);
        }
        if let Some(rest) = text.strip_prefix("perturb:") {
            let (rest, around) = match rest.split_once('@') {
                Some((r, csv)) => (r, Some(PathBuf::from(csv))),
                None => (rest, None),
            };
            let (a, b) = rest
                .split_once(',')
                .ok_or("expected perturb:DEG,MM[@CSV]")?;
            let num = |s: &str| {
                s.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("{s:?} is not a number"))
            };
            return Ok(Self::Perturb {
                deg: num(a)?,
                mm: num(b)?,
                around,
            });
        }
        Ok(Self::Csv(PathBuf::from(text)))
    }
}

/// `truth.csv` beside the study.
pub fn truth_path(study: &Path) -> PathBuf {
    study.with_file_name("truth.csv")
}

/// The pose of `bone` at `frame` in `table` (read from `path`), or an error naming both.
pub(crate) fn pose_from(
    table: &PoseTable,
    path: &Path,
    bone: &str,
    frame: usize,
) -> Result<Pose, TrackError> {
    table.pose(bone, frame).map(|r| r.pose).ok_or_else(|| {
        TrackError::Setup(format!(
            "{} has no pose of {bone} at frame {frame}",
            path.display()
        ))
    })
}

/// `pose` moved by a seeded random rotation of `deg` about a random axis through `pivot_ct`
/// (CT mm) and a random translation of `mm`.
pub fn perturb(pose: &Pose, pivot_ct: DVec3, deg: f64, mm: f64, seed: u64) -> Pose {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let axis = DVec3::from_array(UnitSphere.sample(&mut rng));
    let dir = DVec3::from_array(UnitSphere.sample(&mut rng));
    let pivot = pose.apply(pivot_ct);
    let moved = Pose::rotation_about(axis, deg.to_radians(), pivot).then_after(pose);
    Pose::from_translation(dir * mm).then_after(&moved)
}

/// The result of `biplane register`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RegisterReport {
    /// Bone.
    pub bone: String,
    /// Frame.
    pub frame: usize,
    /// Found pose, 4x4 row-major.
    pub pose: [f64; 16],
    /// Final cost.
    pub cost: f64,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Wall time (s).
    pub seconds: f64,
    /// Start error against the demo truth (deg, mm at the centroid), when there is a truth.
    pub start_error: Option<[f64; 2]>,
    /// Final error against the demo truth (deg, mm at the centroid), when there is a truth.
    pub error: Option<[f64; 2]>,
}

/// Registers one bone in one frame (frames and bone models pre-processed by `preprocess`).
#[allow(clippy::too_many_arguments)]
pub fn run_register(
    study_path: &Path,
    bone: &str,
    frame: usize,
    init: &Init,
    seed: u64,
    settings: &RegistrationSettings,
    preprocess: PreprocessOptions,
    renderer: &dyn DrrRenderer,
) -> Result<RegisterReport, TrackError> {
    let study = open_study(study_path)?;
    let models = bone_models(
        &study,
        &[bone.to_string()],
        &preprocess.bone_model_options(),
    )?;
    let model = &models[bone];
    let init_path = init.table_path(study_path);
    let init_table = read_pose_csv(&init_path)?;
    // The demo truth, for the errors; it is often the start's own table.
    let truth_file = truth_path(study_path);
    let pose_in = |t: &PoseTable| t.pose(bone, frame).map(|r| r.pose);
    let truth = if init_path == truth_file {
        pose_in(&init_table)
    } else {
        read_pose_csv(&truth_file).ok().as_ref().and_then(pose_in)
    };
    let start = init.start_pose(
        &init_table,
        &init_path,
        bone,
        frame,
        model.centroid_ct(),
        seed,
    )?;
    let ctx = TrackContext::new(&study, &models, renderer, settings, preprocess);
    let images = load_frame(&ctx, frame)?;
    let views = simultaneous_views(study.views.iter().map(|v| &v.camera), &images);
    let started = Instant::now();
    let wide = RegistrationSettings {
        seed,
        ..settings.wide()
    };
    let reg = register(model, renderer, &views, start, &wide, None, &mut |_| {})?;
    let error_of = |p: &Pose| {
        truth.map(|t| {
            let c = model.centroid_ct();
            [
                t.rotation_angle_to_deg(p),
                (t.apply(c) - p.apply(c)).length(),
            ]
        })
    };
    Ok(RegisterReport {
        bone: bone.to_string(),
        frame,
        pose: reg.pose.to_row_major(),
        cost: reg.cost,
        evaluations: reg.evaluations,
        seconds: started.elapsed().as_secs_f64(),
        start_error: error_of(&start),
        error: error_of(&reg.pose),
    })
}

/// What `biplane track` should do.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackArgs {
    /// Study file.
    pub study: PathBuf,
    /// Bones.
    pub bones: Vec<String>,
    /// First frame.
    pub from: usize,
    /// Last frame (inclusive); `None` for the last frame of the study.
    pub to: Option<usize>,
    /// Start poses at `from` (see [`Init`]).
    pub init: Init,
    /// Seed of a perturbed start (`Init::Perturb`); bone `k` of `bones` draws from `seed + k`.
    pub seed: u64,
    /// Output pose CSV.
    pub out: PathBuf,
    /// Continue an interrupted run in `out`.
    pub resume: bool,
    /// X-ray pre-processing; its `inpaint_beads` also decides whether the bone models lose
    /// their beads.
    pub preprocess: PreprocessOptions,
}

/// Summary of a tracking run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrackSummary {
    /// Bone-frames done in this run.
    pub done: usize,
    /// Of which suspect.
    pub suspect: usize,
    /// Of which failed.
    pub failed: usize,
    /// Mean wall time per bone-frame (s).
    pub seconds_per_bone_frame: f64,
    /// Whether it was cancelled.
    pub cancelled: bool,
}

/// Tracks the bones, appending each result to `out` as soon as it is known; `progress` gets
/// every event (the terminal progress bar, or a test).
pub fn run_track(
    args: &TrackArgs,
    settings: &RegistrationSettings,
    renderer: &dyn DrrRenderer,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&TrackEvent),
) -> Result<TrackSummary, TrackError> {
    let study = open_study(&args.study)?;
    let last = study.frame_count().saturating_sub(1);
    let to = args.to.unwrap_or(last);
    let init_path = args.init.table_path(&args.study);
    let init_table = read_pose_csv(&init_path)?;
    let (mut writer, existing) = PoseCsvAppender::open(
        &args.out,
        &["cost", "status", "evaluations", "ms"],
        args.resume,
    )?;
    let models = bone_models(&study, &args.bones, &args.preprocess.bone_model_options())?;
    // Resume: each bone restarts after its last written frame, from that pose.
    let mut start_poses = BTreeMap::new();
    let mut from = args.from;
    for (k, bone) in args.bones.iter().enumerate() {
        let done = existing
            .rows
            .iter()
            .filter(|r| &r.bone == bone)
            .map(|r| r.frame)
            .max();
        match done {
            Some(f) if args.resume => {
                start_poses.insert(bone.clone(), pose_from(&existing, &args.out, bone, f)?);
                from = from.max(f);
            }
            _ => {
                let centroid = models[bone].centroid_ct();
                let seed = args.seed.wrapping_add(k as u64);
                let pose = args.init.start_pose(
                    &init_table,
                    &init_path,
                    bone,
                    args.from,
                    centroid,
                    seed,
                )?;
                start_poses.insert(bone.clone(), pose);
            }
        }
    }
    if args.resume && !existing.rows.is_empty() {
        from += 1;
        if from > to {
            return Ok(TrackSummary {
                done: 0,
                suspect: 0,
                failed: 0,
                seconds_per_bone_frame: 0.0,
                cancelled: false,
            });
        }
    }
    let job = TrackJob {
        bones: args.bones.clone(),
        from,
        to,
        start_poses,
        keyframes: BTreeMap::new(),
    };
    let ctx = TrackContext::new(&study, &models, renderer, settings, args.preprocess);
    let started = Instant::now();
    let mut summary = TrackSummary {
        done: 0,
        suspect: 0,
        failed: 0,
        seconds_per_bone_frame: 0.0,
        cancelled: false,
    };
    let mut write_error = None;
    track(&ctx, &job, cancel, &mut |event| {
        if let TrackEvent::FrameDone { bone, result } = &event {
            let record = PoseRecord {
                frame: result.frame,
                time_s: study.frame_time_s(0, result.frame),
                bone: bone.clone(),
                pose: result.pose,
                extra: vec![
                    result.cost.to_string(),
                    result.status.as_str().to_string(),
                    result.evaluations.to_string(),
                    format!("{:.1}", result.ms),
                ],
            };
            if let Err(e) = writer.append(&record) {
                write_error.get_or_insert(e);
            }
            summary.done += 1;
            summary.suspect += usize::from(result.status == FrameStatus::Suspect);
            summary.failed += usize::from(result.status == FrameStatus::Failed);
        }
        if let TrackEvent::Finished { cancelled, .. } = &event {
            summary.cancelled = *cancelled;
        }
        progress(&event);
    })?;
    if let Some(e) = write_error {
        return Err(e.into());
    }
    summary.seconds_per_bone_frame = started.elapsed().as_secs_f64() / summary.done.max(1) as f64;
    Ok(summary)
}

/// Parses a comma-separated bone list.
pub fn parse_bones(text: &str) -> Vec<String> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect()
}
