//! Registration and tracking of a study file, what `biplane register` and `biplane track`
//! run: one bone in one frame, or bones over a frame range written frame by frame to a pose
//! CSV (a resumed run continues each bone after its own last row, with its motion history).
//! Start poses come from an [`Init`] (a pose CSV holding the start frame, Autoscoper `.tra`
//! files, `truth`, or a seeded perturbation of a CSV or the truth), else, for demo studies, from `truth.csv` beside the study.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use glam::DVec3;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, UnitSphere};

use super::context::load_frame;
use super::preprocess::PreprocessOptions;
use super::uncertainty::{SD_COLUMNS, Uncertainty, estimate_uncertainty};
use super::{
    Doubt, FrameResult, FrameStatus, RegistrationSettings, TrackContext, TrackError, TrackEvent,
    TrackJob, bone_models, register, simultaneous_views, track,
};
use crate::drr::{BoneModel, DrrRenderer};
use crate::io::autoscoper_poses::tra_pose_table;
use crate::io::open::open_study;
use crate::io::pose_csv::{PoseCsvAppender, PoseRecord, PoseTable, read_existing, read_pose_csv};
use crate::io::study_file::truth_path;
use crate::model::{Pose, Study};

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
    /// The pose of the bone at the frame in Autoscoper `.tra` files, one per bone (named
    /// `BONE.tra` or `TRIAL_BONE.tra`), moved from Autoscoper's volume frame to the CT frame.
    Tra(Vec<PathBuf>),
    /// The poses of a table already in memory (the ones the automatic search found).
    Found(PoseTable),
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
            Self::Tra(files) => files.first().cloned().unwrap_or_default(),
            Self::Found(_) => PathBuf::from("(the poses biplane init found)"),
        }
    }

    /// The poses this start reads from `path` ([`Init::table_path`]): the pose CSV, or the
    /// `.tra` files moved into the CT frames of `study`'s bones.
    pub fn read_table(&self, path: &Path, study: &Study) -> Result<PoseTable, TrackError> {
        Ok(match self {
            Self::Tra(files) => tra_pose_table(study, files)?,
            Self::Found(table) => table.clone(),
            _ => read_pose_csv(path)?,
        })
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
            Self::Csv(_) | Self::Truth | Self::Tra(_) | Self::Found(_) => base,
        })
    }

    /// Parses `truth`, `perturb:DEG,MM`, `perturb:DEG,MM@CSV`, `.tra` paths (comma
    /// separated) or a CSV path.
    pub fn parse(text: &str) -> Result<Self, String> {
        if text == "truth" {
            return Ok(Self::Truth);
        }
        let is_tra = |p: &str| p.to_ascii_lowercase().ends_with(".tra");
        if text.split(',').all(is_tra) {
            return Ok(Self::Tra(text.split(',').map(PathBuf::from).collect()));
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
    /// Standard deviation of each degree of freedom by its pose CSV column name
    /// ([`SD_COLUMNS`]), when estimated.
    pub uncertainty: Option<BTreeMap<String, f64>>,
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
    if let Some(problem) = study_settings_problem(&study, settings) {
        return Err(TrackError::Setup(format!(
            "registration settings: {problem}"
        )));
    }
    let models = bone_models(
        &study,
        &[bone.to_string()],
        &preprocess.bone_model_options(),
    )?;
    let model = &models[bone];
    let init_path = init.table_path(study_path);
    let init_table = init.read_table(&init_path, &study)?;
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
    let uncertainty = if settings.uncertainty {
        estimate_uncertainty(model, renderer, &views, reg.pose, &wide)?.map(|e| e.uncertainty)
    } else {
        None
    };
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
        uncertainty: uncertainty.map(|u| {
            SD_COLUMNS
                .iter()
                .zip(u.sd)
                .map(|(c, v)| (c.to_string(), v))
                .collect()
        }),
    })
}

/// What `biplane track` should do.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackArgs {
    /// Study file.
    pub study: PathBuf,
    /// Bones (empty: every bone of the study).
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
    /// Replace a non-empty `out` (without it, and without `resume`, such a file is refused).
    pub force: bool,
    /// X-ray pre-processing; its `inpaint_beads` also decides whether the bone models lose
    /// their beads.
    pub preprocess: PreprocessOptions,
}

/// Summary of a tracking run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrackSummary {
    /// The bones tracked (`TrackArgs::bones`, or every bone of the study when it is empty).
    pub bones: Vec<String>,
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

/// The extra columns `biplane track` writes after the pose: the cost, the status and why
/// (`reason`: a [`Doubt`], empty when converged), the evaluations and milliseconds spent,
/// and the standard deviation of each degree of freedom ([`SD_COLUMNS`]; empty when not
/// estimated).
pub const TRACK_COLUMNS: [&str; 11] = [
    "cost",
    "status",
    "evaluations",
    "ms",
    "reason",
    SD_COLUMNS[0],
    SD_COLUMNS[1],
    SD_COLUMNS[2],
    SD_COLUMNS[3],
    SD_COLUMNS[4],
    SD_COLUMNS[5],
];

/// The extra columns of track's pose CSVs before the reason and the uncertainty were added
/// (such files are resumed in their own layout).
const TRACK_COLUMNS_BEFORE_UNCERTAINTY: [&str; 4] = ["cost", "status", "evaluations", "ms"];

/// The values of `result` for the extra columns `columns` (a name `biplane track` does not
/// write gets an empty field).
fn track_fields(result: &FrameResult, columns: &[String]) -> Vec<String> {
    columns
        .iter()
        .map(|c| match c.as_str() {
            "cost" => result.cost.to_string(),
            "status" => result.status.as_str().to_string(),
            "evaluations" => result.evaluations.to_string(),
            "ms" => format!("{:.1}", result.ms),
            "reason" => result.doubt.map_or_else(String::new, |d| d.to_string()),
            other => SD_COLUMNS
                .iter()
                .position(|s| *s == other)
                .zip(result.uncertainty)
                .map_or_else(String::new, |(i, u)| u.sd[i].to_string()),
        })
        .collect()
}

/// Tracks the bones, appending each frame's results to `out` as soon as they are known
/// (one write and one sync per frame); `progress` gets every event (the terminal progress
/// bar, or a test), `notes` what a resume found and did. Everything is checked before `out`
/// is touched: the bones, the frame range, the settings, the start poses, and that a
/// non-empty `out` is only resumed or, with `force`, replaced.
pub fn run_track(
    args: &TrackArgs,
    settings: &RegistrationSettings,
    renderer: &dyn DrrRenderer,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&TrackEvent),
    notes: &mut dyn FnMut(&str),
) -> Result<TrackSummary, TrackError> {
    let study = open_study(&args.study)?;
    let to = checked_range(&study, args.from, args.to)?;
    let bones = chosen_bones(&study, &args.bones)?;
    if let Some(problem) = study_settings_problem(&study, settings) {
        return Err(TrackError::Setup(format!(
            "registration settings: {problem}"
        )));
    }
    let models = bone_models(&study, &bones, &args.preprocess.bone_model_options())?;
    let existing = if args.resume && args.out.is_file() {
        Some(read_existing(&args.out, &TRACK_COLUMNS).or_else(|e| {
            read_existing(&args.out, &TRACK_COLUMNS_BEFORE_UNCERTAINTY).map_err(|_| e)
        })?)
    } else {
        refuse_to_replace(&args.out, args.force)?;
        None
    };
    let done = match &existing {
        Some(e) => known_results(&e.table, &args.out, &bones, args.from, to)?,
        None => BTreeMap::new(),
    };
    let start_poses = start_poses(args, &bones, &study, &models, &done)?;
    let job = TrackJob {
        bones: bones.clone(),
        from: args.from,
        to,
        start_poses,
        keyframes: BTreeMap::new(),
        done,
    };
    let frames = job.frames();
    let remaining: BTreeMap<usize, usize> = frames
        .iter()
        .map(|&f| (f, job.bones_to_do(f)))
        .filter(|&(_, n)| n > 0)
        .collect();
    if let Some(e) = &existing {
        for line in resume_notes(&job, &frames, &args.out) {
            notes(&line);
        }
        if e.table.extra_columns.len() < TRACK_COLUMNS.len() {
            notes(&format!(
                "{}: written before the reason and uncertainty columns: the resumed rows \
                 keep its columns, without them",
                args.out.display()
            ));
        }
    }
    if remaining.is_empty() {
        notes(&format!(
            "{}: every bone-frame of frames {}..={} is there already: nothing to do",
            args.out.display(),
            args.from,
            to
        ));
        return Ok(TrackSummary {
            bones,
            done: 0,
            suspect: 0,
            failed: 0,
            seconds_per_bone_frame: 0.0,
            cancelled: false,
        });
    }
    let mut writer = match &existing {
        Some(e) => {
            if let Some(line) = e.cut_line {
                notes(&format!(
                    "{}: line {line} was cut short (the run stopped while writing it): \
                     dropped it, its frame is tracked again",
                    args.out.display()
                ));
            }
            PoseCsvAppender::append_to(&args.out, e)?
        }
        None => PoseCsvAppender::create(&args.out, &TRACK_COLUMNS)?,
    };
    let ctx = TrackContext::new(&study, &models, renderer, settings, args.preprocess);
    let started = Instant::now();
    let mut summary = TrackSummary {
        bones: bones.clone(),
        done: 0,
        suspect: 0,
        failed: 0,
        seconds_per_bone_frame: 0.0,
        cancelled: false,
    };
    let columns = existing.as_ref().map_or_else(
        || TRACK_COLUMNS.iter().map(|c| c.to_string()).collect(),
        |e| e.table.extra_columns.clone(),
    );
    let mut write_error = None;
    let mut pending: Vec<PoseRecord> = Vec::new();
    track(&ctx, &job, cancel, &mut |event| {
        if let TrackEvent::FrameDone { bone, result } = &event {
            pending.push(PoseRecord {
                frame: result.frame,
                time_s: study.frame_time_s(0, result.frame),
                bone: bone.clone(),
                pose: result.pose,
                extra: track_fields(result, &columns),
            });
            // The frame's rows go out together once all its bones are done.
            if remaining.get(&result.frame) == Some(&pending.len()) {
                if let Err(e) = writer.append(&pending) {
                    write_error.get_or_insert(e);
                }
                pending.clear();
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

/// The last frame of a run over `from..=to` (`to` defaulting to the study's last frame),
/// or an error when either lies outside the study.
fn checked_range(study: &Study, from: usize, to: Option<usize>) -> Result<usize, TrackError> {
    let count = study.frame_count();
    let to = to.unwrap_or(count.saturating_sub(1));
    if from >= count || to >= count {
        return Err(TrackError::Setup(format!(
            "frames {from}..={to} asked for, the study has {count} (0..={})",
            count.saturating_sub(1)
        )));
    }
    Ok(to)
}

/// The bones a run works on: `asked`, or every bone of the study when it is empty; errors on
/// an unknown name (listing the study's bones) and on a bone given twice.
pub fn chosen_bones(study: &Study, asked: &[String]) -> Result<Vec<String>, TrackError> {
    if asked.is_empty() {
        return Ok(study.bones.iter().map(|b| b.name.clone()).collect());
    }
    for (k, name) in asked.iter().enumerate() {
        if study.bone(name).is_none() {
            let known: Vec<&str> = study.bones.iter().map(|b| b.name.as_str()).collect();
            return Err(TrackError::Setup(format!(
                "the study has no bone {name:?} (it has {})",
                known.join(", ")
            )));
        }
        if asked[..k].contains(name) {
            return Err(TrackError::Setup(format!("bone {name:?} is given twice")));
        }
    }
    Ok(asked.to_vec())
}

/// What is wrong with `settings` for the study's smallest view, if anything.
pub fn study_settings_problem(study: &Study, settings: &RegistrationSettings) -> Option<String> {
    let width = study.views.iter().map(|v| v.camera.width).min()?;
    let height = study.views.iter().map(|v| v.camera.height).min()?;
    settings.problem(width, height)
}

/// The registration settings of a run on `study`: the defaults for its first view's image
/// width ([`RegistrationSettings::for_image_width`]; 1024 px without views) with the fields
/// of the JSON object `overrides` replaced. What `--settings` and a batch trial's `settings`
/// mean.
pub fn settings_for_study(
    study: &Study,
    overrides: Option<&str>,
) -> Result<RegistrationSettings, serde_json::Error> {
    let width = study.views.first().map_or(1024, |v| v.camera.width);
    let defaults = RegistrationSettings::for_image_width(width);
    match overrides {
        None => Ok(defaults),
        Some(json) => RegistrationSettings::from_json_over(json, &defaults),
    }
}

/// An error when `out` exists and is not empty, unless `force`.
fn refuse_to_replace(out: &Path, force: bool) -> Result<(), TrackError> {
    let holds_data = std::fs::metadata(out).is_ok_and(|m| m.len() > 0);
    if holds_data && !force {
        return Err(TrackError::Setup(format!(
            "{} exists already: pass --resume to continue it or --force to replace it",
            out.display()
        )));
    }
    Ok(())
}

/// The results in `table` (read from `path`) of `bones` in the frames between `from` and
/// `to`, per bone and frame.
pub(crate) fn known_results(
    table: &PoseTable,
    path: &Path,
    bones: &[String],
    from: usize,
    to: usize,
) -> Result<BTreeMap<String, BTreeMap<usize, FrameResult>>, TrackError> {
    let (lo, hi) = (from.min(to), from.max(to));
    let mut done: BTreeMap<String, BTreeMap<usize, FrameResult>> = BTreeMap::new();
    for r in &table.rows {
        if !bones.contains(&r.bone) || r.frame < lo || r.frame > hi {
            continue;
        }
        let bad = |what: &str, value: Option<&str>| {
            TrackError::Setup(format!(
                "{}: the row of {} at frame {} has {what} {:?}",
                path.display(),
                r.bone,
                r.frame,
                value.unwrap_or("")
            ))
        };
        let column = |name: &str| table.extra(r, name);
        let cost = column("cost").and_then(|v| v.parse::<f64>().ok());
        let status = column("status").and_then(FrameStatus::parse);
        let evaluations = column("evaluations").and_then(|v| v.parse::<usize>().ok());
        let ms = column("ms").and_then(|v| v.parse::<f64>().ok());
        let result = FrameResult {
            frame: r.frame,
            pose: r.pose,
            cost: cost.ok_or_else(|| bad("cost", column("cost")))?,
            evaluations: evaluations.ok_or_else(|| bad("evaluations", column("evaluations")))?,
            ms: ms.ok_or_else(|| bad("ms", column("ms")))?,
            status: status.ok_or_else(|| bad("status", column("status")))?,
            doubt: column("reason").and_then(Doubt::parse),
            uncertainty: Uncertainty::from_fields(SD_COLUMNS.iter().map(|c| column(c))),
        };
        done.entry(r.bone.clone())
            .or_default()
            .insert(r.frame, result);
    }
    Ok(done)
}

/// Whether `bone` needs a start pose at frame `from`: `done` (the results already on disk)
/// has none for it there, or a failed one.
pub(crate) fn needs_start(
    done: &BTreeMap<String, BTreeMap<usize, FrameResult>>,
    bone: &str,
    from: usize,
) -> bool {
    done.get(bone)
        .and_then(|d| d.get(&from))
        .is_none_or(|r| r.status == FrameStatus::Failed)
}

/// The start pose at `args.from` of each of `bones` whose result there is not known and good
/// (from `args.init`); the others start from their known results.
fn start_poses(
    args: &TrackArgs,
    bones: &[String],
    study: &Study,
    models: &BTreeMap<String, BoneModel>,
    done: &BTreeMap<String, BTreeMap<usize, FrameResult>>,
) -> Result<BTreeMap<String, Pose>, TrackError> {
    let needs_init = |bone: &str| needs_start(done, bone, args.from);
    if !bones.iter().any(|b| needs_init(b)) {
        return Ok(BTreeMap::new());
    }
    let init_path = args.init.table_path(&args.study);
    let init_table = args.init.read_table(&init_path, study)?;
    let mut poses = BTreeMap::new();
    for (k, bone) in bones.iter().enumerate() {
        if !needs_init(bone) {
            continue;
        }
        let pose = args.init.start_pose(
            &init_table,
            &init_path,
            bone,
            args.from,
            models[bone].centroid_ct(),
            args.seed.wrapping_add(k as u64),
        )?;
        poses.insert(bone.clone(), pose);
    }
    Ok(poses)
}

/// One line per bone of a resumed `job` (rows read from `out`): how many of its frames are
/// there, and which pose its next frame starts from.
fn resume_notes(job: &TrackJob, frames: &[usize], out: &Path) -> Vec<String> {
    let mut lines = Vec::new();
    for bone in &job.bones {
        let Some(done) = job.done.get(bone).filter(|d| !d.is_empty()) else {
            lines.push(format!(
                "{bone}: no rows in {} yet: starts at frame {}",
                out.display(),
                job.from
            ));
            continue;
        };
        let Some(next) = frames.iter().position(|f| !done.contains_key(f)) else {
            lines.push(format!("{bone}: all {} frames there", frames.len()));
            continue;
        };
        let last_good = frames[..next]
            .iter()
            .rev()
            .find(|f| done[f].status != FrameStatus::Failed);
        let from = match last_good {
            Some(f) if next > 0 && *f == frames[next - 1] => format!("its pose at frame {f}"),
            Some(f) => format!("its last good pose, at frame {f} (the frames after it failed)"),
            None => "the start pose (no good frame yet)".into(),
        };
        lines.push(format!(
            "{bone}: {} of {} frames in {}; continues at frame {} from {from}",
            done.len(),
            frames.len(),
            out.display(),
            frames[next]
        ));
    }
    lines
}
