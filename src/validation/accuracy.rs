//! Tracking accuracy over the demo's variants, what `biplane bench accuracy` runs: for each
//! trial and [`Variant`], the cached demo study (filmed only as far as the last frame asked
//! for), the bones tracked together over the frames as `biplane track` does from a start
//! 2 deg / 2 mm off the truth at the first frame (`--init perturb:2,2`), and the result
//! judged against `truth.csv` by [`super::ct_axes::validate`] (the errors of `biplane
//! validate`: per frame the rotation angle of `R_a^T R_b` and the distance between the bone
//! centroids placed by each pose). Then per trial and bone, the median and the worst over the
//! variants. With `smooth`, each variant's poses also go through the trajectory smoother
//! (`biplane smooth`'s defaults) and are judged again. Degrees and millimetres; the tracking
//! time excludes the demo's generation.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Serialize, Serializer};

use crate::drr::DrrRenderer;
use crate::io::atomic::write_atomic;
use crate::io::open::open_study;
use crate::io::study_file::truth_path;
use crate::phantom::cache::cached_demo;
use crate::phantom::variant::Factor;
use crate::phantom::{DemoOptions, DemoSize, Trial, Variant};
use crate::track::preprocess::PreprocessOptions;
use crate::track::run::{Init, TrackArgs, run_track, settings_for_study};
use crate::track::smooth::SmoothOptions;
use crate::track::smooth::file::smooth_file;
use crate::track::tracker::median;
use crate::track::{FrameStatus, RegistrationSettings, TrackError, TrackEvent};

use super::ct_axes::{CtAxesAccuracy, validate};
use super::uncertainty::UncertaintyCheck;

/// Rotation of the start pose away from the truth at the first frame (deg).
pub const START_OFFSET_DEG: f64 = 2.0;
/// Translation of the start pose away from the truth at the first frame (mm).
pub const START_OFFSET_MM: f64 = 2.0;
/// Seed of the demos' noise and motion profile (that of the standard demo).
pub const DEMO_SEED: u64 = 1;

/// What to measure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccuracyConfig {
    /// The trials, each run on every variant.
    #[serde(serialize_with = "trial_names")]
    pub trials: Vec<Trial>,
    /// The variant numbers (0 is the standard demo).
    pub variants: Vec<u32>,
    /// Vary only this factor group of each variant, the others nominal (one step of a
    /// one-factor-at-a-time sweep); `None` varies them all.
    pub only: Option<Factor>,
    /// First and last frame tracked (inclusive); `None` for every frame of each trial at
    /// `size`.
    pub frames: Option<(usize, usize)>,
    /// The demos' size.
    #[serde(serialize_with = "size_name")]
    pub size: DemoSize,
    /// The bones, tracked together; bone `k` starts from a perturbation of seed `seed + k`.
    pub bones: Vec<String>,
    /// Seed of the start perturbations.
    pub seed: u64,
    /// A JSON object of registration settings replacing those fields of the defaults for
    /// each study's image width; `None` for the defaults.
    pub settings: Option<String>,
    /// X-ray pre-processing.
    pub preprocess: PreprocessOptions,
    /// Also smooth each variant's tracked poses (`biplane smooth`'s defaults) and judge
    /// the smoothed ones.
    pub smooth: bool,
    /// A folder to keep each variant's pose CSVs in (`{trial}-variant{N}.csv`, and
    /// `{trial}-variant{N}.smoothed.csv` with `smooth`); `None` keeps none.
    pub keep_poses: Option<PathBuf>,
}

/// Serialises trials by their names.
fn trial_names<S: Serializer>(trials: &[Trial], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(trials.iter().map(|t| t.name()))
}

/// Serialises a demo size by its name.
fn size_name<S: Serializer>(size: &DemoSize, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(size.name())
}

/// A frame's error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameError {
    /// The frame.
    pub frame: usize,
    /// Its error (deg or mm).
    pub error: f64,
}

/// A bone's errors against the truth over the frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseErrors {
    /// Mean rotation error (deg).
    pub rotation_mae_deg: f64,
    /// Mean translation error of the centroid (mm).
    pub translation_mae_mm: f64,
    /// The frame of the largest rotation error (deg).
    pub worst_rotation: FrameError,
    /// The frame of the largest translation error (mm).
    pub worst_translation: FrameError,
}

impl PoseErrors {
    /// The errors `validate` found for a bone.
    fn of(a: &CtAxesAccuracy) -> Self {
        let frame_error = |(error, frame)| FrameError { frame, error };
        Self {
            rotation_mae_deg: a.rotation_mae_deg,
            translation_mae_mm: a.translation_mae_mm,
            worst_rotation: frame_error(a.worst_rotation),
            worst_translation: frame_error(a.worst_translation),
        }
    }
}

/// The accuracy of one bone tracked on one variant of one trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccuracyRow {
    /// The trial's name.
    pub trial: String,
    /// The variant's number.
    pub variant: u32,
    /// The bone.
    pub bone: String,
    /// Frames compared with the truth.
    pub frames: usize,
    /// The tracked poses' errors.
    #[serde(flatten)]
    pub errors: PoseErrors,
    /// The smoothed poses' errors, when the benchmark smoothed them.
    pub smoothed: Option<PoseErrors>,
    /// How well the smoothed rows' standard deviations cover their errors, when smoothed.
    pub smoothed_uncertainty: Option<UncertaintyCheck>,
    /// Frames the tracker marked suspect.
    pub suspect: usize,
    /// Frames the tracker marked failed.
    pub failed: usize,
    /// Wall time of the tracking run (all its bones) over its bone-frames (s); the demo's
    /// generation is not counted.
    pub seconds_per_bone_frame: f64,
    /// How well the tracker's per-DOF standard deviations cover the errors, when it
    /// estimated them.
    pub uncertainty: Option<UncertaintyCheck>,
    /// The variant's true factors.
    pub factors: Variant,
}

/// The median and the worst of a quantity over the variants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Median over the variants (the upper one of an even count, as the tracker's).
    pub median: f64,
    /// Largest value.
    pub worst: f64,
    /// The variant that has it.
    pub worst_variant: u32,
}

impl Spread {
    /// The spread of `(variant, value)` pairs (the first variant of the largest value is
    /// the worst); `None` when there are none.
    pub fn of(values: &[(u32, f64)]) -> Option<Self> {
        let (worst_variant, worst) = values
            .iter()
            .copied()
            .reduce(|w, v| if v.1 > w.1 { v } else { w })?;
        Some(Self {
            median: median(values.iter().map(|v| v.1).collect()),
            worst,
            worst_variant,
        })
    }
}

/// One trial and bone over the variants.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccuracySummary {
    /// The trial's name.
    pub trial: String,
    /// The bone.
    pub bone: String,
    /// Variants run.
    pub variants: usize,
    /// Rotation MAE (deg) over the variants.
    pub rotation_mae_deg: Spread,
    /// Translation MAE (mm) over the variants.
    pub translation_mae_mm: Spread,
    /// The smoothed poses' rotation and translation MAE over the variants, when every row
    /// has them.
    pub smoothed: Option<[Spread; 2]>,
    /// Suspect frames, all variants together.
    pub suspect: usize,
    /// Failed frames, all variants together.
    pub failed: usize,
}

/// The whole benchmark.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccuracyReport {
    /// What was asked for.
    pub options: AccuracyConfig,
    /// The renderer.
    pub renderer: String,
    /// Per trial, variant and bone, in that order.
    pub rows: Vec<AccuracyRow>,
    /// Per trial and bone.
    pub summary: Vec<AccuracySummary>,
    /// Whether the run was cancelled (the rows hold the variants finished before).
    pub cancelled: bool,
}

/// What [`run_accuracy`] reports as it goes.
#[derive(Debug, Clone, Copy)]
pub enum AccuracyProgress<'a> {
    /// A variant's demo is being read from the cache or generated.
    Demo {
        /// The trial.
        trial: Trial,
        /// The variant.
        variant: u32,
        /// What the generator is doing.
        message: &'a str,
        /// Its progress in [0, 1].
        fraction: f32,
    },
    /// An event of a variant's tracking run.
    Track {
        /// The trial.
        trial: Trial,
        /// The variant.
        variant: u32,
        /// The event.
        event: &'a TrackEvent,
    },
    /// A variant is done.
    Done {
        /// Variants done so far, of `total`.
        done: usize,
        /// Variants (over all trials).
        total: usize,
        /// Its rows.
        rows: &'a [AccuracyRow],
    },
}

/// The first and last frame `config` tracks of `trial`, or an error when they lie outside
/// the demo at `config.size`.
fn frame_range(config: &AccuracyConfig, trial: Trial) -> Result<(usize, usize), TrackError> {
    let count = config.size.frames(trial);
    let (from, to) = config.frames.unwrap_or((0, count.saturating_sub(1)));
    if from > to || to >= count {
        return Err(TrackError::Setup(format!(
            "frames {from}..{to} asked for: the {} demo of {} has frames 0..{}",
            config.size.name(),
            trial.name(),
            count.saturating_sub(1)
        )));
    }
    Ok((from, to))
}

/// The registration settings of `config` for the study at `study`.
fn settings_for(config: &AccuracyConfig, study: &Path) -> Result<RegistrationSettings, TrackError> {
    settings_for_study(&open_study(study)?, config.settings.as_deref())
        .map_err(|e| TrackError::Setup(format!("registration settings: {e}")))
}

/// Runs the benchmark of `config` on `renderer`; `cancel` stops it (the rows of the variants
/// finished are kept), `progress` hears what it does.
pub fn run_accuracy(
    config: &AccuracyConfig,
    renderer: &dyn DrrRenderer,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&AccuracyProgress),
) -> Result<AccuracyReport, TrackError> {
    if config.trials.is_empty() || config.variants.is_empty() || config.bones.is_empty() {
        return Err(TrackError::Setup(
            "give at least one trial, one variant and one bone".into(),
        ));
    }
    if let Some(keep) = &config.keep_poses {
        std::fs::create_dir_all(keep).map_err(|e| {
            TrackError::Setup(format!("cannot make the folder {}: {e}", keep.display()))
        })?;
    }
    let ranges = config
        .trials
        .iter()
        .map(|&t| frame_range(config, t))
        .collect::<Result<Vec<_>, _>>()?;
    let total = config.trials.len() * config.variants.len();
    let (mut rows, mut done) = (Vec::new(), 0);
    let mut cancelled = false;
    'trials: for (&trial, &(from, to)) in config.trials.iter().zip(&ranges) {
        for &variant in &config.variants {
            if cancel.load(Ordering::Relaxed) {
                cancelled = true;
                break 'trials;
            }
            let mut options = DemoOptions::new(trial, config.size, DEMO_SEED)
                .variant(variant)
                .first_frames(to + 1);
            if let Some(factor) = config.only {
                options = options.only(factor);
            }
            let study = cached_demo(&options, &mut |message, fraction| {
                progress(&AccuracyProgress::Demo {
                    trial,
                    variant,
                    message,
                    fraction,
                })
            })?;
            let factors = options.varied();
            let Some(new) = run_variant(
                config, trial, &factors, &study, from, to, renderer, cancel, progress,
            )?
            else {
                cancelled = true;
                break 'trials;
            };
            done += 1;
            progress(&AccuracyProgress::Done {
                done,
                total,
                rows: &new,
            });
            rows.extend(new);
        }
    }
    let summary = summarise(&rows);
    Ok(AccuracyReport {
        options: config.clone(),
        renderer: renderer.description(),
        rows,
        summary,
        cancelled,
    })
}

/// Tracks the bones of `config` over `from..=to` of the study at `study` (the variant
/// `factors` of `trial`) and compares them with its truth: one row per bone, `None` when
/// cancelled.
#[allow(clippy::too_many_arguments)]
fn run_variant(
    config: &AccuracyConfig,
    trial: Trial,
    factors: &Variant,
    study: &Path,
    from: usize,
    to: usize,
    renderer: &dyn DrrRenderer,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(&AccuracyProgress),
) -> Result<Option<Vec<AccuracyRow>>, TrackError> {
    let dir = tempfile::tempdir()
        .map_err(|e| TrackError::Setup(format!("cannot make a temporary folder: {e}")))?;
    let args = TrackArgs {
        study: study.to_path_buf(),
        bones: config.bones.clone(),
        from,
        to: Some(to),
        init: Init::Perturb {
            deg: START_OFFSET_DEG,
            mm: START_OFFSET_MM,
            around: None,
        },
        seed: config.seed,
        out: dir.path().join("poses.csv"),
        resume: false,
        force: false,
        preprocess: config.preprocess,
    };
    let settings = settings_for(config, study)?;
    // Suspect and failed frames per bone, in the order of `config.bones`.
    let mut statuses = vec![(0, 0); config.bones.len()];
    let summary = run_track(
        &args,
        &settings,
        renderer,
        cancel,
        &mut |event| {
            if let TrackEvent::FrameDone { bone, result } = event
                && let Some(k) = config.bones.iter().position(|b| b == bone)
            {
                statuses[k].0 += usize::from(result.status == FrameStatus::Suspect);
                statuses[k].1 += usize::from(result.status == FrameStatus::Failed);
            }
            progress(&AccuracyProgress::Track {
                trial,
                variant: factors.number,
                event,
            });
        },
        &mut |_| {},
    )?;
    if summary.cancelled {
        return Ok(None);
    }
    let truth = truth_path(study);
    let report = validate(&args.out, &truth, Some(study))?;
    let kept = |suffix: &str| {
        let name = format!("{}-variant{}{suffix}", trial.name(), factors.number);
        config.keep_poses.as_ref().map(|keep| keep.join(name))
    };
    let smoothed = if config.smooth {
        // Smoothing writes its file whole (atomically), so it goes where it is kept.
        let out = kept(".smoothed.csv").unwrap_or_else(|| dir.path().join("poses.smoothed.csv"));
        smooth_file(study, &args.out, &out, None, &SmoothOptions::default())?;
        Some(validate(&out, &truth, Some(study))?)
    } else {
        None
    };
    if let Some(to) = kept(".csv") {
        keep_copy(&args.out, &to)?;
    }
    let mut rows = Vec::new();
    for (bone, &(suspect, failed)) in config.bones.iter().zip(&statuses) {
        let no_truth = || TrackError::Setup(format!("{} has no truth of {bone}", truth.display()));
        let a = report.bones.get(bone).ok_or_else(no_truth)?;
        let smoothed_bone = smoothed
            .as_ref()
            .map(|r| r.bones.get(bone).ok_or_else(no_truth))
            .transpose()?;
        rows.push(AccuracyRow {
            trial: trial.name().into(),
            variant: factors.number,
            bone: bone.clone(),
            frames: a.frames,
            errors: PoseErrors::of(a),
            smoothed: smoothed_bone.map(PoseErrors::of),
            smoothed_uncertainty: smoothed_bone.and_then(|b| b.uncertainty.clone()),
            suspect,
            failed,
            seconds_per_bone_frame: summary.seconds_per_bone_frame,
            uncertainty: a.uncertainty.clone(),
            factors: factors.clone(),
        });
    }
    Ok(Some(rows))
}

/// Copies the pose CSV `from` to `to` (atomically), the error naming both.
fn keep_copy(from: &Path, to: &Path) -> Result<(), TrackError> {
    let bytes = std::fs::read(from).map_err(|e| {
        TrackError::Setup(format!("cannot read {} to keep it: {e}", from.display()))
    })?;
    Ok(write_atomic(to, &bytes)?)
}

/// Per trial and bone (in the order they first appear in `rows`), the spread over the
/// variants and the status counts.
pub fn summarise(rows: &[AccuracyRow]) -> Vec<AccuracySummary> {
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for r in rows {
        if !keys.contains(&(&r.trial, &r.bone)) {
            keys.push((&r.trial, &r.bone));
        }
    }
    keys.into_iter()
        .filter_map(|(trial, bone)| {
            let of: Vec<&AccuracyRow> = rows
                .iter()
                .filter(|r| r.trial == trial && r.bone == bone)
                .collect();
            let spread = |f: &dyn Fn(&AccuracyRow) -> Option<f64>| {
                let values = of
                    .iter()
                    .map(|r| f(r).map(|v| (r.variant, v)))
                    .collect::<Option<Vec<_>>>()?;
                Spread::of(&values)
            };
            let smoothed = spread(&|r| r.smoothed.map(|e| e.rotation_mae_deg))
                .zip(spread(&|r| r.smoothed.map(|e| e.translation_mae_mm)))
                .map(|(r, t)| [r, t]);
            Some(AccuracySummary {
                trial: trial.into(),
                bone: bone.into(),
                variants: of.len(),
                rotation_mae_deg: spread(&|r| Some(r.errors.rotation_mae_deg))?,
                translation_mae_mm: spread(&|r| Some(r.errors.translation_mae_mm))?,
                smoothed,
                suspect: of.iter().map(|r| r.suspect).sum(),
                failed: of.iter().map(|r| r.failed).sum(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(trial: &str, variant: u32, bone: &str, deg: f64, mm: f64) -> AccuracyRow {
        let worst = FrameError {
            frame: 0,
            error: 0.0,
        };
        AccuracyRow {
            trial: trial.into(),
            variant,
            bone: bone.into(),
            frames: 3,
            errors: PoseErrors {
                rotation_mae_deg: deg,
                translation_mae_mm: mm,
                worst_rotation: worst,
                worst_translation: worst,
            },
            smoothed: None,
            smoothed_uncertainty: None,
            suspect: 1,
            failed: usize::from(variant == 2),
            seconds_per_bone_frame: 0.5,
            uncertainty: None,
            factors: Variant::new(variant),
        }
    }

    #[test]
    fn spread_is_the_upper_median_and_the_first_largest_value() {
        let s = Spread::of(&[(1, 0.3), (2, 0.9), (3, 0.1), (4, 0.9)]).unwrap();
        assert_eq!((s.median, s.worst, s.worst_variant), (0.9, 0.9, 2));
        let odd = Spread::of(&[(1, 0.3), (2, 0.9), (3, 0.1)]).unwrap();
        assert_eq!((odd.median, odd.worst_variant), (0.3, 2));
        let one = Spread::of(&[(7, 0.25)]).unwrap();
        assert_eq!((one.median, one.worst, one.worst_variant), (0.25, 0.25, 7));
        assert_eq!(Spread::of(&[]), None);
    }

    #[test]
    fn summary_groups_rows_by_trial_and_bone_in_order() {
        let rows = [
            row("phantom-rotation", 1, "radius", 0.2, 0.1),
            row("phantom-rotation", 1, "ulna", 0.4, 0.3),
            row("phantom-rotation", 2, "radius", 0.6, 0.2),
            row("phantom-rotation", 2, "ulna", 0.1, 0.5),
            row("phantom-rotation", 3, "radius", 0.3, 0.7),
            row("plri-dislocation", 1, "radius", 1.0, 2.0),
        ];
        let s = summarise(&rows);
        let keys: Vec<(&str, &str, usize)> = s
            .iter()
            .map(|s| (s.trial.as_str(), s.bone.as_str(), s.variants))
            .collect();
        assert_eq!(
            keys,
            [
                ("phantom-rotation", "radius", 3),
                ("phantom-rotation", "ulna", 2),
                ("plri-dislocation", "radius", 1)
            ]
        );
        let radius = &s[0];
        assert_eq!(radius.rotation_mae_deg.median, 0.3);
        assert_eq!(
            (
                radius.rotation_mae_deg.worst,
                radius.rotation_mae_deg.worst_variant
            ),
            (0.6, 2)
        );
        assert_eq!(radius.translation_mae_mm.worst_variant, 3);
        assert_eq!((radius.suspect, radius.failed), (3, 1));
        assert_eq!(radius.smoothed, None);
    }

    #[test]
    fn the_smoothed_spread_needs_every_row_smoothed() {
        let smoothed = |mut r: AccuracyRow, deg: f64| {
            r.smoothed = Some(PoseErrors {
                rotation_mae_deg: deg,
                ..r.errors
            });
            r
        };
        let mut rows = vec![
            smoothed(row("phantom-rotation", 1, "radius", 0.5, 0.1), 0.2),
            smoothed(row("phantom-rotation", 2, "radius", 0.6, 0.3), 0.4),
            smoothed(row("phantom-rotation", 3, "radius", 0.7, 0.2), 0.3),
        ];
        let [r, t] = summarise(&rows)[0].smoothed.unwrap();
        assert_eq!((r.median, r.worst, r.worst_variant), (0.3, 0.4, 2));
        assert_eq!((t.median, t.worst_variant), (0.2, 2));
        rows[1].smoothed = None;
        assert_eq!(summarise(&rows)[0].smoothed, None);
    }

    #[test]
    fn frames_outside_the_demo_are_refused_with_its_range() {
        let config = AccuracyConfig {
            trials: vec![Trial::PhantomRotation],
            variants: vec![0],
            only: None,
            frames: Some((0, 25)),
            size: DemoSize::Small,
            bones: vec!["radius".into()],
            seed: 1,
            settings: None,
            preprocess: PreprocessOptions::default(),
            smooth: false,
            keep_poses: None,
        };
        let e = frame_range(&config, Trial::PhantomRotation).unwrap_err();
        assert!(e.to_string().contains("frames 0..24"), "{e}");
        let all = AccuracyConfig {
            frames: None,
            ..config.clone()
        };
        assert_eq!(frame_range(&all, Trial::PlriDislocation).unwrap(), (0, 24));
        let backwards = AccuracyConfig {
            frames: Some((5, 2)),
            ..config
        };
        assert!(frame_range(&backwards, Trial::PhantomRotation).is_err());
    }
}
