//! `biplane batch`: the trials of a [`Manifest`] run `jobs` at a time, each job in a rayon
//! thread pool of its own share of the cores, each trial a resumed [`run_track`]: a trial
//! whose pose CSV holds every bone-frame of its range already is skipped, a half-done one
//! continues; a trial without `init` on a study without demo truth first finds its start
//! poses ([`default_start`]). One trial's error is that trial's result and never stops the others. Library
//! only: the caller prints.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use super::batch_manifest::{BatchTrial, JsonSource, Manifest, preprocess_from_json};
use super::init::run::{InitJob, default_start};
use super::run::{
    Init, TRACK_COLUMNS, TrackArgs, chosen_bones, known_results, needs_start, run_track,
    settings_for_study,
};
use super::{FrameStatus, TrackError};
use crate::drr::DrrRenderer;
use crate::error::LoadError;
use crate::io::open::open_study;
use crate::io::pose_csv::read_existing;
use crate::model::Study;

/// Which trials run, how many at a time, and each job's threads.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchPlan {
    /// The indices of the trials to run, in the manifest's order.
    pub trials: Vec<usize>,
    /// Rayon threads of each job (as many entries as jobs run at once).
    pub threads: Vec<usize>,
    /// The cores the jobs share.
    pub cores: usize,
}

impl BatchPlan {
    /// `jobs` at a time (at most one per trial) on `cores`, over every trial of `manifest`,
    /// or only trial `only`; an error when `only` is not one of its trials.
    pub fn new(
        manifest: &Manifest,
        jobs: usize,
        only: Option<usize>,
        cores: usize,
    ) -> Result<Self, TrackError> {
        let count = manifest.trials.len();
        let trials = match only {
            Some(k) if k >= count => {
                return Err(TrackError::Setup(format!(
                    "trial {k} asked for: {} has {count} (trials[0] to trials[{}])",
                    manifest.path.display(),
                    count.saturating_sub(1)
                )));
            }
            Some(k) => vec![k],
            None => (0..count).collect(),
        };
        let jobs = jobs.clamp(1, trials.len().max(1));
        Ok(Self {
            threads: job_threads(cores, jobs),
            trials,
            cores,
        })
    }
}

/// Threads for each of `jobs` jobs on `cores` cores: the cores split as evenly as they go
/// (the first `cores % jobs` jobs one more), at least one each.
pub fn job_threads(cores: usize, jobs: usize) -> Vec<usize> {
    let jobs = jobs.max(1);
    (0..jobs)
        .map(|k| (cores / jobs + usize::from(k < cores % jobs)).max(1))
        .collect()
}

/// How a trial ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialState {
    /// Tracked to the end of its range in this run (resumed when its CSV held some rows).
    Tracked,
    /// Its CSV held every bone-frame of its range already: skipped.
    Finished,
    /// Stopped by the cancel flag after a frame; its rows so far are on disk.
    Cancelled,
    /// Not started: the cancel flag was set first.
    NotStarted,
    /// It could not be set up or run (missing study, bad settings, unreadable CSV, ...).
    Error(String),
}

/// What one trial did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrialReport {
    /// Its index in the manifest (`trials[index]`).
    pub index: usize,
    /// Its pose CSV.
    pub out: PathBuf,
    /// How it ended.
    pub state: TrialState,
    /// Bone-frames of its range in its CSV now (earlier runs' rows included).
    pub bone_frames: usize,
    /// Bone-frames its range has; `None` when it failed before that was known.
    pub expected: Option<usize>,
    /// Of `bone_frames`, those tracked in this run.
    pub new: usize,
    /// Of `bone_frames`, those with status suspect.
    pub suspect: usize,
    /// Of `bone_frames`, those with status failed.
    pub failed: usize,
    /// Wall time of the trial in this run (s), set-up included.
    pub seconds: f64,
    /// Rayon threads it ran on.
    pub threads: usize,
    /// What the resume found and did (one line each).
    pub notes: Vec<String>,
}

impl TrialReport {
    /// Why the trial counts as failed, if it does: an error, or every bone-frame of its
    /// range in its CSV failed (as `track` fails when all of its bone-frames fail).
    pub fn failure(&self) -> Option<String> {
        match &self.state {
            TrialState::Error(e) => Some(e.clone()),
            _ if self.bone_frames > 0 && self.failed == self.bone_frames => Some(format!(
                "every one of its {} bone-frames failed",
                self.bone_frames
            )),
            _ => None,
        }
    }
}

/// What a batch did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BatchReport {
    /// One report per trial of the plan, in the manifest's order.
    pub trials: Vec<TrialReport>,
    /// Wall time of the whole batch (s).
    pub seconds: f64,
}

impl BatchReport {
    /// The trials that failed ([`TrialReport::failure`]).
    pub fn failures(&self) -> Vec<&TrialReport> {
        self.trials
            .iter()
            .filter(|t| t.failure().is_some())
            .collect()
    }

    /// Bone-frames tracked in this run, over all trials.
    pub fn new_bone_frames(&self) -> usize {
        self.trials.iter().map(|t| t.new).sum()
    }
}

/// Runs the trials of `plan`, `plan.threads.len()` at a time, job `k` in a rayon pool of
/// `plan.threads[k]` threads, all rendering with `renderer`; `progress` hears each trial's
/// report as it ends. `cancel` stops the running trials after their current frame and
/// starts no more. An error only when a thread pool cannot be started.
pub fn run_batch(
    manifest: &Manifest,
    plan: &BatchPlan,
    renderer: &dyn DrrRenderer,
    cancel: &AtomicBool,
    progress: &mut (dyn FnMut(&TrialReport) + Send),
) -> Result<BatchReport, TrackError> {
    let pools = plan
        .threads
        .iter()
        .map(|&n| rayon::ThreadPoolBuilder::new().num_threads(n).build())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| TrackError::Setup(format!("cannot start a thread pool: {e}")))?;
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let reports = Mutex::new(Vec::with_capacity(plan.trials.len()));
    let progress = Mutex::new(progress);
    std::thread::scope(|scope| {
        let (next, reports, progress) = (&next, &reports, &progress);
        for (pool, &threads) in pools.iter().zip(&plan.threads) {
            scope.spawn(move || {
                while let Some(&index) = plan.trials.get(next.fetch_add(1, Ordering::Relaxed)) {
                    let trial = &manifest.trials[index];
                    let report = if cancel.load(Ordering::Relaxed) {
                        not_started(index, trial, threads)
                    } else {
                        pool.install(|| run_trial(index, trial, threads, renderer, cancel))
                    };
                    if let Ok(mut p) = progress.lock() {
                        p(&report);
                    }
                    if let Ok(mut r) = reports.lock() {
                        r.push(report);
                    }
                }
            });
        }
    });
    let mut trials = reports.into_inner().unwrap_or_else(|e| e.into_inner());
    trials.sort_by_key(|t| t.index);
    Ok(BatchReport {
        trials,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The report of a trial the cancel flag kept from starting.
fn not_started(index: usize, trial: &BatchTrial, threads: usize) -> TrialReport {
    TrialReport {
        index,
        out: trial.out.clone(),
        state: TrialState::NotStarted,
        bone_frames: 0,
        expected: None,
        new: 0,
        suspect: 0,
        failed: 0,
        seconds: 0.0,
        threads,
        notes: Vec::new(),
    }
}

/// Runs trial `index` (on the current rayon pool of `threads` threads); an error or a panic
/// becomes its report.
fn run_trial(
    index: usize,
    trial: &BatchTrial,
    threads: usize,
    renderer: &dyn DrrRenderer,
    cancel: &AtomicBool,
) -> TrialReport {
    let started = Instant::now();
    let mut report = not_started(index, trial, threads);
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        track_trial(trial, renderer, cancel, &mut report)
    }));
    report.state = match outcome {
        Ok(Ok(state)) => state,
        Ok(Err(e)) => TrialState::Error(e.to_string()),
        Err(panic) => TrialState::Error(format!("panicked: {}", panic_text(panic.as_ref()))),
    };
    report.seconds = started.elapsed().as_secs_f64();
    report
}

/// Tracks `trial` as `biplane track --resume` would, filling in `report`'s counts and
/// notes; a trial whose CSV is complete already is left as it is.
fn track_trial(
    trial: &BatchTrial,
    renderer: &dyn DrrRenderer,
    cancel: &AtomicBool,
    report: &mut TrialReport,
) -> Result<TrialState, TrackError> {
    let preprocess = match &trial.preprocess {
        None => Default::default(),
        Some(source) => {
            let (text, name) = json_text(source)?;
            preprocess_from_json(&text).map_err(|e| TrackError::Setup(format!("{name}: {e}")))?
        }
    };
    // The study is opened here only when its bones, frame count or image width is needed.
    let mut study = None;
    let bones = if trial.bones.is_empty() {
        chosen_bones(opened(&mut study, &trial.study)?, &[])?
    } else {
        trial.bones.clone()
    };
    let to = match trial.to {
        Some(to) => to,
        None => opened(&mut study, &trial.study)?
            .frame_count()
            .saturating_sub(1),
    };
    report.expected = Some(bones.len() * (trial.from.abs_diff(to) + 1));
    let mut args = TrackArgs {
        study: trial.study.clone(),
        bones,
        from: trial.from,
        to: trial.to,
        // Without an `init` the truth stands in until the search below replaces it; it is
        // read only by a bone whose start frame is not in the CSV, and then the search ran.
        init: trial.init.clone().unwrap_or(Init::Truth),
        seed: trial.seed,
        out: trial.out.clone(),
        resume: true,
        force: false,
        preprocess,
    };
    let start_known = count_rows_on_disk(&args, to, report)?;
    if Some(report.bone_frames) == report.expected {
        return Ok(TrialState::Finished);
    }
    let study = opened(&mut study, &trial.study)?;
    let overrides = trial.settings.as_ref().map(json_text).transpose()?;
    let settings = settings_for_study(study, overrides.as_ref().map(|(text, _)| text.as_str()))
        .map_err(|e| {
            let name = overrides
                .as_ref()
                .map_or("settings", |(_, name)| name.as_str());
            TrackError::Setup(format!("{name}: not valid registration settings: {e}"))
        })?;
    if let Some(folder) = trial.out.parent().filter(|f| !f.as_os_str().is_empty()) {
        std::fs::create_dir_all(folder).map_err(|source| LoadError::Write {
            path: folder.to_path_buf(),
            source,
        })?;
    }
    if trial.init.is_none() && !start_known {
        let job = InitJob::automatic(&args.bones, trial.from, &settings, preprocess);
        let found = default_start(
            &trial.study,
            &job,
            renderer,
            Some(&trial.out),
            Some(cancel),
            &mut |note| report.notes.push(note.to_string()),
            &mut |_, _, _| {},
        )?;
        match found {
            Some(init) => args.init = init,
            None => return Ok(TrialState::Cancelled),
        }
    }
    let summary = run_track(
        &args,
        &settings,
        renderer,
        cancel,
        &mut |_| {},
        &mut |note| report.notes.push(note.to_string()),
    )?;
    report.bone_frames += summary.done;
    report.new = summary.done;
    report.suspect += summary.suspect;
    report.failed += summary.failed;
    Ok(if summary.cancelled {
        TrialState::Cancelled
    } else {
        TrialState::Tracked
    })
}

/// The study in `slot`, opened from `path` the first time.
fn opened<'a>(slot: &'a mut Option<Study>, path: &Path) -> Result<&'a Study, TrackError> {
    if slot.is_none() {
        *slot = Some(open_study(path)?);
    }
    Ok(slot.as_ref().expect("just filled"))
}

/// Counts in `report` the rows of `args`'s bones over `args.from..=to` that its CSV holds
/// (read as a resume reads it: a last line cut short is not counted), with their suspect and
/// failed ones; none when the CSV does not exist or is empty. Whether every bone has a result
/// at `args.from` that did not fail (so its start pose is not read).
fn count_rows_on_disk(
    args: &TrackArgs,
    to: usize,
    report: &mut TrialReport,
) -> Result<bool, TrackError> {
    if !std::fs::metadata(&args.out).is_ok_and(|m| m.is_file() && m.len() > 0) {
        return Ok(false);
    }
    let existing = read_existing(&args.out, &TRACK_COLUMNS)?;
    let known = known_results(&existing.table, &args.out, &args.bones, args.from, to)?;
    for result in known.values().flat_map(|frames| frames.values()) {
        report.bone_frames += 1;
        report.suspect += usize::from(result.status == FrameStatus::Suspect);
        report.failed += usize::from(result.status == FrameStatus::Failed);
    }
    Ok(!args
        .bones
        .iter()
        .any(|bone| needs_start(&known, bone, args.from)))
}

/// The JSON text of `source` and the name its errors go by (the file, or "the inline
/// object").
fn json_text(source: &JsonSource) -> Result<(String, String), LoadError> {
    match source {
        JsonSource::Inline(text) => Ok((text.clone(), "the inline object".into())),
        JsonSource::File(path) => Ok((
            std::fs::read_to_string(path).map_err(|e| LoadError::read(path, e))?,
            path.display().to_string(),
        )),
    }
}

/// The message of a panic's payload.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> &str {
    payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)")
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    #[test]
    fn jobs_share_the_cores_evenly_and_get_at_least_one_thread() {
        assert_eq!(job_threads(2, 1), [2]);
        assert_eq!(job_threads(2, 2), [1, 1]);
        assert_eq!(job_threads(16, 3), [6, 5, 5]);
        assert_eq!(job_threads(2, 3), [1, 1, 1]);
        assert_eq!(job_threads(4, 0), [4]);
        for (cores, jobs) in [(7, 2), (16, 4), (5, 5)] {
            assert_eq!(job_threads(cores, jobs).iter().sum::<usize>(), cores);
        }
    }

    #[test]
    fn a_cancelled_batch_starts_no_trial_and_touches_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let manifest = Manifest::parse(
            &dir.path().join("m.json"),
            r#"{"trials": [{"study": "s", "out": "a.csv"}, {"study": "s", "out": "b.csv"}]}"#,
        )
        .unwrap();
        let plan = BatchPlan::new(&manifest, 2, None, 2).unwrap();
        let mut heard = Vec::new();
        let report = run_batch(
            &manifest,
            &plan,
            &crate::drr::CpuRenderer::new(),
            &AtomicBool::new(true),
            &mut |t| heard.push(t.index),
        )
        .unwrap();
        heard.sort_unstable();
        assert_eq!(heard, [0, 1]);
        let states: Vec<_> = report.trials.iter().map(|t| &t.state).collect();
        assert_eq!(states, [&TrialState::NotStarted, &TrialState::NotStarted]);
        assert!(report.failures().is_empty());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn a_plan_runs_every_trial_or_the_one_asked_for_and_no_more_jobs_than_trials() {
        let manifest = Manifest::parse(
            Path::new("m.json"),
            r#"{"trials": [{"study": "s", "out": "a"}, {"study": "s", "out": "b"}]}"#,
        )
        .unwrap();
        let all = BatchPlan::new(&manifest, 4, None, 8).unwrap();
        assert_eq!((all.trials, all.threads), (vec![0, 1], vec![4, 4]));
        let one = BatchPlan::new(&manifest, 2, Some(1), 8).unwrap();
        assert_eq!((one.trials, one.threads), (vec![1], vec![8]));
        let error = BatchPlan::new(&manifest, 1, Some(2), 8).unwrap_err();
        assert_eq!(
            error.to_string(),
            "trial 2 asked for: m.json has 2 (trials[0] to trials[1])"
        );
    }
}
