//! The capture range of single-frame registration, or of the first-pose search, on a demo study
//! (`biplane bench capture`). How each trial starts ([`CaptureStart`]):
//! - `perturb`: for each perturbation size, seeded starts are drawn around the true pose (a
//!   random rotation of that many degrees about the centroid plus a random translation of that
//!   many mm) and the frame is registered with the first-frame (wide) settings;
//! - `automatic`: the first-pose search ([`crate::track::init::find_pose`]) from nothing, one
//!   search per seed (the size is not used);
//! - `assisted`: the same search from one click per view at the bone's projected true
//!   centroid moved by that many px (of a 1024 px wide view) in a seeded direction.
//!
//! A trial counts as captured when it ends within 0.5 deg and 0.5 mm of the truth. What it
//! takes from the truth, where a tracker has only its own estimates: the LAT view's delay of
//! the bone (its motion over one frame from the neighbouring truth, [`super::truth_frame`]; a
//! tracker predicts it from its own tracked poses) and, when modelled, the other bones' poses
//! and delays (at the truth, or each registered alone from it,
//! [`super::truth_frame::OtherBones`]; a tracker models them at its results for them, with
//! their errors); otherwise they are left out of the DRRs. So the figure measures the
//! optimiser's (or the search's) reach and the cost function, not the lag model nor the errors
//! of the other bones.

use std::path::Path;
use std::time::Instant;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

use crate::drr::DrrRenderer;
use crate::track::init::{Clicks, InitOptions, find_pose};
use crate::track::motion::{motion_between, motion_size};
use crate::track::run::perturb;
use crate::track::tracker::median;
use crate::track::{RegistrationSettings, TrackError, register};

use super::init_bench::clicks_near;
use super::truth_frame::{DemoFrame, Pyramid, TruthFrame};

/// Error below which a trial counts as captured (deg and mm alike).
pub const CAPTURE_TOLERANCE: f64 = 0.5;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureConfig {
    /// The bone and frame to register, and what is modelled with it.
    pub demo: DemoFrame,
    /// How each trial starts.
    pub start: CaptureStart,
    /// Perturbation sizes (each is degrees and mm at once), or click offsets (px of a 1024
    /// px wide view) for [`CaptureStart::Assisted`]; [`CaptureStart::Automatic`] runs its
    /// seeds once per size.
    pub sizes: Vec<f64>,
    /// The seeds of the trials run at each size (one trial per seed: its start and search).
    pub seeds: Vec<u64>,
}

/// How a capture trial starts.
#[derive(Debug, Clone, PartialEq)]
pub enum CaptureStart {
    /// From the truth moved by the size (deg and mm), registered with the wide settings.
    Perturb,
    /// The first-pose search from nothing, with these options (their seed replaced by the
    /// trial's).
    Automatic(InitOptions),
    /// The first-pose search from one click per view at the projected true centroid moved by
    /// the size (px of a 1024 px wide view), with these options (seed as above).
    Assisted(InitOptions),
}

/// The outcome of one perturbation size.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CaptureRow {
    /// Perturbation (deg and mm).
    pub size: f64,
    /// Trials run.
    pub trials: usize,
    /// Trials that ended within [`CAPTURE_TOLERANCE`] of the truth.
    pub captured: usize,
    /// Median final rotation error (deg).
    pub median_deg: f64,
    /// Median final translation error at the centroid (mm).
    pub median_mm: f64,
    /// Mean wall time per trial (s).
    pub seconds: f64,
    /// Mean objective evaluations per trial (`None` for the searches, which do not count
    /// them).
    pub evaluations: Option<f64>,
    /// The trials that were not captured, worst first.
    pub missed: Vec<MissedTrial>,
}

/// A trial that did not end within [`CAPTURE_TOLERANCE`] (a NaN error counts as missed): the
/// seed of its start and search, and its final errors.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MissedTrial {
    /// Seed of the start and the search.
    pub seed: u64,
    /// Final rotation error (deg).
    pub deg: f64,
    /// Final translation error at the centroid (mm).
    pub mm: f64,
    /// Why the search refused the trial's start (its clicks), when it did (the errors are
    /// then NaN).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
}

/// Runs the capture-range experiment; `progress` gets (trials done, trials in all).
pub fn run_capture(
    study_path: &Path,
    config: &CaptureConfig,
    settings: &RegistrationSettings,
    renderer: &dyn DrrRenderer,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<CaptureRow>, TrackError> {
    let pyramid = match config.start {
        CaptureStart::Perturb => Pyramid::Registration,
        _ => Pyramid::Search,
    };
    let setup = TruthFrame::load(study_path, &config.demo, settings, renderer, pyramid)?;
    let (model, truth_pose, pivot) = (setup.model(), setup.truth, setup.pivot_ct);
    let others = setup.others();
    let views = setup.views(&others);
    let total = config.sizes.len() * config.seeds.len();
    let mut rows = Vec::new();
    for (si, &size) in config.sizes.iter().enumerate() {
        let mut errors = Vec::new();
        let mut seconds = 0.0;
        let mut evaluations = 0;
        let mut refused: Vec<(u64, String)> = Vec::new();
        for (k, &seed) in config.seeds.iter().enumerate() {
            let started = Instant::now();
            let pose = match &config.start {
                CaptureStart::Perturb => {
                    let start = perturb(&truth_pose, pivot, size, size, seed);
                    let wide = RegistrationSettings {
                        seed,
                        ..settings.wide()
                    };
                    let reg = register(model, renderer, &views, start, &wide, None, &mut |_| {})?;
                    evaluations += reg.evaluations;
                    reg.pose
                }
                CaptureStart::Automatic(options) | CaptureStart::Assisted(options) => {
                    let clicks = match config.start {
                        CaptureStart::Assisted(_) => clicks_near(
                            views.iter().map(|v| v.camera),
                            truth_pose.apply(pivot),
                            size,
                            &mut ChaCha8Rng::seed_from_u64(seed),
                        )?,
                        _ => Clicks::default(),
                    };
                    let options = InitOptions {
                        seed,
                        ..options.clone()
                    };
                    let found = find_pose(
                        model,
                        renderer,
                        &views,
                        settings,
                        &options,
                        &clicks,
                        None,
                        &mut |_, _| {},
                    );
                    match found {
                        Ok(found) => found
                            .and_then(|f| f.candidates.first().map(|c| c.pose))
                            .ok_or_else(|| {
                                TrackError::Setup(
                                    "the search was cancelled or found nothing".into(),
                                )
                            })?,
                        // The search refused the trial's clicks (their rays miss each other by
                        // more than its click radius): a miss, with the reason shown.
                        Err(TrackError::Setup(why)) => {
                            refused.push((seed, why));
                            seconds += started.elapsed().as_secs_f64();
                            errors.push((f64::NAN, f64::NAN));
                            progress(si * config.seeds.len() + k + 1, total);
                            continue;
                        }
                        Err(e) => return Err(e),
                    }
                }
            };
            seconds += started.elapsed().as_secs_f64();
            errors.push(motion_size(
                &motion_between(&truth_pose, &pose),
                truth_pose.apply(pivot),
            ));
            progress(si * config.seeds.len() + k + 1, total);
        }
        let n = errors.len().max(1) as f64;
        let mut missed: Vec<MissedTrial> = errors
            .iter()
            .zip(&config.seeds)
            .filter(|((d, m), _)| !(*d < CAPTURE_TOLERANCE && *m < CAPTURE_TOLERANCE))
            .map(|(&(deg, mm), &seed)| MissedTrial {
                seed,
                deg,
                mm,
                refused: refused
                    .iter()
                    .find(|(s, _)| *s == seed)
                    .map(|(_, why)| why.clone()),
            })
            .collect();
        missed.sort_by(|a, b| (b.deg.max(b.mm)).total_cmp(&a.deg.max(a.mm)));
        rows.push(CaptureRow {
            size,
            trials: errors.len(),
            captured: errors.len() - missed.len(),
            median_deg: median(errors.iter().map(|e| e.0).collect()),
            median_mm: median(errors.iter().map(|e| e.1).collect()),
            seconds: seconds / n,
            evaluations: (config.start == CaptureStart::Perturb).then(|| evaluations as f64 / n),
            missed,
        });
    }
    Ok(rows)
}
