//! `biplane bench init`: the first-pose search ([`crate::track::init`]) followed by the normal
//! registration, judged on the demo's truth. For each trial, seeded random frames; for each
//! frame and bone, the search from nothing (`automatic`) and, `assisted`, from one click per
//! view at the bone's projected centroid moved by a seeded random offset, each bone searched
//! alone (no other bone modelled); then, per mode, the tracker's first frame from the found
//! poses (every bone registered with the others modelled at theirs, as `track --init` starts).
//! A bone-frame succeeds when that registration ends within 0.5 deg / 0.5 mm of the truth; the
//! search's own error is reported beside it.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use glam::{DVec2, DVec3};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, Uniform};
use serde::Serialize;

use crate::drr::BoneModel;
use crate::io::open::open_study;
use crate::io::pose_csv::read_pose_csv;
use crate::io::study_file::truth_path;
use crate::model::{Camera, Pose};
use crate::phantom::cache::cached_demo;
use crate::phantom::{DemoOptions, DemoSize, Trial};
use crate::track::context::load_frame;
use crate::track::init::run::frame_loading;
use crate::track::init::side_by_side::end_to_end_pairs;
use crate::track::init::{Clicks, InitOptions, StageError, find_pose, stage_errors};
use crate::track::preprocess::PreprocessOptions;
use crate::track::run::settings_for_study;
use crate::track::tracker::median;
use crate::track::{TrackContext, TrackError, TrackJob, bone_models, simultaneous_views, track};

/// The demo seed the benchmark films.
const DEMO_SEED: u64 = 1;
/// Success: within this of the truth (deg) and [`SUCCESS_MM`].
pub const SUCCESS_DEG: f64 = 0.5;
/// See [`SUCCESS_DEG`] (mm at the centroid).
pub const SUCCESS_MM: f64 = 0.5;

/// What to run.
#[derive(Debug, Clone)]
pub struct InitBenchConfig {
    /// Trials.
    pub trials: Vec<Trial>,
    /// Demo size.
    pub size: DemoSize,
    /// Random frames per trial.
    pub frames: usize,
    /// Bones (empty: every bone of the demo).
    pub bones: Vec<String>,
    /// Run the search from nothing.
    pub automatic: bool,
    /// Run it from clicks.
    pub assisted: bool,
    /// How far the clicks are off the projected centroid (px of a 1024 px wide image,
    /// scaled with the view's width).
    pub click_px: f64,
    /// Seed of the frames, the clicks and the search.
    pub seed: u64,
    /// Search options (`seed` is replaced by the benchmark's).
    pub options: InitOptions,
    /// Settings overrides (JSON), as `--settings`.
    pub settings: Option<String>,
}

/// One search.
#[derive(Debug, Clone, Serialize)]
pub struct InitTrial {
    /// Trial name.
    pub trial: String,
    /// Frame.
    pub frame: usize,
    /// Bone.
    pub bone: String,
    /// `automatic` or `assisted`.
    pub mode: String,
    /// Error of the search's best pose (deg, mm).
    pub search_error: [f64; 2],
    /// Error after the normal registration from it (deg, mm): the tracker's first frame,
    /// every searched bone of the frame from its best pose, the others modelled.
    pub error: [f64; 2],
    /// Whether [`Self::error`] is within the success bounds.
    pub success: bool,
    /// Seconds of the search.
    pub seconds: f64,
    /// Seconds of the frame's registration after the search (its wall time, the first
    /// frame's run over its neighbour included), shared equally by the frame's bones.
    pub register_seconds: f64,
    /// Margin between the two best distinct candidates.
    pub margin: Option<f64>,
    /// Whether it was reported ambiguous.
    pub ambiguous: bool,
    /// Whether its best pose and that of a bone beside it in the CT put their long axes far
    /// apart, reported as likely turned end to end ([`end_to_end_pairs`]).
    pub end_to_end: bool,
    /// How near each stage of the search came to the truth ([`stage_errors`]).
    pub stages: Vec<StageError>,
    /// Why the search refused to start, when it did (the errors are then NaN).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
}

/// Per trial, bone and mode.
#[derive(Debug, Clone, Serialize)]
pub struct InitRow {
    /// Trial name.
    pub trial: String,
    /// Bone.
    pub bone: String,
    /// Mode.
    pub mode: String,
    /// Searches.
    pub n: usize,
    /// Share within the success bounds.
    pub success: f64,
    /// Median errors after the registration (deg, mm).
    pub median_error: [f64; 2],
    /// Median errors of the search's best poses (deg, mm).
    pub median_search_error: [f64; 2],
    /// Median seconds of the search and the bone's registration after it.
    pub median_seconds: f64,
    /// Failed searches reported ambiguous or end to end beside another bone, of the failed.
    pub failed_flagged: [usize; 2],
}

/// The benchmark's results.
#[derive(Debug, Clone, Serialize)]
pub struct InitBench {
    /// Every search.
    pub trials: Vec<InitTrial>,
    /// The summary.
    pub rows: Vec<InitRow>,
}

/// Runs the benchmark; `progress` gets a line per search.
pub fn run_init_bench(
    config: &InitBenchConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<InitBench, TrackError> {
    let mut trials = Vec::new();
    for &trial in &config.trials {
        let options = DemoOptions::new(trial, config.size, DEMO_SEED);
        let path = cached_demo(&options, &mut |m, f| {
            progress(&format!("{}: {m} {:.0}%", trial.name(), 100.0 * f))
        })?;
        let study = open_study(&path)?;
        let truth = read_pose_csv(&truth_path(&path))?;
        let bones = if config.bones.is_empty() {
            study.bones.iter().map(|b| b.name.clone()).collect()
        } else {
            config.bones.clone()
        };
        let settings = settings_for_study(&study, config.settings.as_deref())
            .map_err(|e| TrackError::Setup(format!("--settings: {e}")))?;
        let models = bone_models(
            &study,
            &bones,
            &PreprocessOptions::default().bone_model_options(),
        )?;
        let renderer = crate::drr::CpuRenderer::new();
        let load = frame_loading(&study, &settings);
        let ctx = TrackContext::new(
            &study,
            &models,
            &renderer,
            &load,
            PreprocessOptions::default(),
        );
        let true_pose = |bone: &str, frame: usize| {
            truth.pose(bone, frame).map(|r| r.pose).ok_or_else(|| {
                TrackError::Setup(format!("the demo truth has no {bone} at frame {frame}"))
            })
        };
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let frame_of = Uniform::new(0, study.frame_count().max(1))
            .map_err(|e| TrackError::Setup(format!("the demo's frames: {e}")))?;
        let frames: Vec<usize> = (0..config.frames)
            .map(|_| frame_of.sample(&mut rng))
            .collect();
        // The normal registration after the search: the tracker's first frame, every bone
        // from its found pose with the others modelled at theirs.
        let tracking = TrackContext::new(
            &study,
            &models,
            &renderer,
            &settings,
            PreprocessOptions::default(),
        );
        for frame in frames {
            let images = load_frame(&ctx, frame)?;
            let views = simultaneous_views(study.views.iter().map(|v| &v.camera), &images);
            let mut modes: Vec<&str> = Vec::new();
            if config.automatic {
                modes.push("automatic");
            }
            if config.assisted {
                modes.push("assisted");
            }
            let mut searched: Vec<(&str, BTreeMap<String, Pose>, Vec<InitTrial>)> = modes
                .iter()
                .map(|m| (*m, BTreeMap::new(), Vec::new()))
                .collect();
            for bone in &bones {
                let model = &models[bone];
                let t = true_pose(bone, frame)?;
                let c = model.centroid_ct();
                let centre = t.apply(c);
                for (mode, starts, found_trials) in &mut searched {
                    let clicks = if *mode == "assisted" {
                        clicks_near(
                            study.views.iter().map(|v| &v.camera),
                            centre,
                            config.click_px,
                            &mut rng,
                        )?
                    } else {
                        Clicks::default()
                    };
                    let options = InitOptions {
                        seed: config.seed,
                        ..config.options.clone()
                    };
                    let found = match find_pose(
                        model,
                        &renderer,
                        &views,
                        &settings,
                        &options,
                        &clicks,
                        None,
                        &mut |_, _| {},
                    ) {
                        Ok(found) => found
                            .ok_or_else(|| TrackError::Setup("the search was cancelled".into()))?,
                        // The search refused to start (e.g. the bone's clicked centre is seen
                        // by one view only): a failure of this bone-frame, with its reason;
                        // the frame's registration goes on without the bone.
                        Err(TrackError::Setup(why)) => {
                            progress(&format!(
                                "{} frame {frame} {bone} {mode}: refused: {why}",
                                trial.name()
                            ));
                            found_trials.push(InitTrial {
                                trial: trial.name().into(),
                                frame,
                                bone: bone.clone(),
                                mode: (*mode).into(),
                                search_error: [f64::NAN; 2],
                                error: [f64::NAN; 2],
                                success: false,
                                seconds: 0.0,
                                register_seconds: 0.0,
                                margin: None,
                                ambiguous: false,
                                end_to_end: false,
                                stages: Vec::new(),
                                refused: Some(why),
                            });
                            continue;
                        }
                        Err(e) => return Err(e),
                    };
                    let best = found
                        .candidates
                        .first()
                        .map(|k| k.pose)
                        .ok_or_else(|| TrackError::Setup("the search found nothing".into()))?;
                    starts.insert(bone.clone(), best);
                    found_trials.push(InitTrial {
                        trial: trial.name().into(),
                        frame,
                        bone: bone.clone(),
                        mode: (*mode).into(),
                        search_error: pose_error(&t, &best, c),
                        error: [f64::NAN; 2],
                        success: false,
                        seconds: found.seconds,
                        register_seconds: 0.0,
                        margin: found.margin,
                        ambiguous: found.ambiguous(),
                        end_to_end: false,
                        stages: stage_errors(&found, &t, c),
                        refused: None,
                    });
                }
            }
            for (mode, starts, mut found_trials) in searched {
                if starts.is_empty() {
                    trials.extend(found_trials);
                    continue;
                }
                let found: Vec<(&str, &BoneModel, Pose)> = starts
                    .iter()
                    .map(|(b, p)| (b.as_str(), &models[b], *p))
                    .collect();
                for pair in end_to_end_pairs(&found) {
                    for t in found_trials
                        .iter_mut()
                        .filter(|t| pair.bones.contains(&t.bone))
                    {
                        t.end_to_end = true;
                    }
                }
                let job = TrackJob {
                    bones: bones
                        .iter()
                        .filter(|b| starts.contains_key(*b))
                        .cloned()
                        .collect(),
                    from: frame,
                    to: frame,
                    start_poses: starts,
                    keyframes: BTreeMap::new(),
                    done: BTreeMap::new(),
                };
                let started = Instant::now();
                let results = track(&tracking, &job, &AtomicBool::new(false), &mut |_| {})?;
                // The whole registration's wall time (the first frame's silent run over its
                // neighbour included), shared equally by the frame's bones.
                let share = started.elapsed().as_secs_f64() / job.bones.len() as f64;
                for t in found_trials.iter_mut().filter(|t| t.refused.is_none()) {
                    let r = results
                        .iter()
                        .find(|(b, _)| *b == t.bone)
                        .map(|(_, r)| r)
                        .ok_or_else(|| {
                            TrackError::Setup(format!("the registration left out {}", t.bone))
                        })?;
                    let truth_pose = true_pose(&t.bone, frame)?;
                    t.error = pose_error(&truth_pose, &r.pose, models[&t.bone].centroid_ct());
                    t.success = t.error[0] <= SUCCESS_DEG && t.error[1] <= SUCCESS_MM;
                    t.register_seconds = share;
                    let trace: Vec<String> = t
                        .stages
                        .iter()
                        .map(|s| {
                            format!(
                                "{} #{} {:.1}/{:.1}",
                                s.stage, s.nearest_rank, s.nearest[0], s.nearest[1]
                            )
                        })
                        .collect();
                    progress(&format!(
                        "{} frame {frame} {} {mode}: search {:.2} deg {:.2} mm, {:.1} s{}; \
                         registered {:.2} deg {:.2} mm, {:.1} s (nearest the truth: {})",
                        t.trial,
                        t.bone,
                        t.search_error[0],
                        t.search_error[1],
                        t.seconds,
                        match (t.ambiguous, t.end_to_end) {
                            (true, true) => ", ambiguous, end to end beside another bone?",
                            (true, false) => ", ambiguous",
                            (false, true) => ", end to end beside another bone?",
                            (false, false) => "",
                        },
                        t.error[0],
                        t.error[1],
                        t.register_seconds,
                        trace.join(", ")
                    ));
                }
                trials.extend(found_trials);
            }
        }
    }
    let rows = summarise(&trials);
    Ok(InitBench { trials, rows })
}

/// One click per camera at `centre`'s projection moved `click_px` (px of a 1024 px wide image,
/// scaled with the camera's width) in a direction drawn from `rng` (a camera that cannot
/// project it gets none): the benchmarks' stand-in for a user's click on the bone.
pub fn clicks_near<'a>(
    cameras: impl Iterator<Item = &'a Camera>,
    centre: DVec3,
    click_px: f64,
    rng: &mut ChaCha8Rng,
) -> Result<Clicks, TrackError> {
    let turn = Uniform::new(0.0, std::f64::consts::TAU)
        .map_err(|e| TrackError::Setup(format!("click directions: {e}")))?;
    let per_view = cameras
        .map(|camera| {
            let angle: f64 = turn.sample(rng);
            let px = click_px * f64::from(camera.width) / 1024.0;
            let off = DVec2::new(angle.cos(), angle.sin()) * px;
            camera
                .project(centre)
                .map(|uv| uv + off)
                .into_iter()
                .collect()
        })
        .collect();
    Ok(Clicks { per_view })
}

/// The rotation angle (deg) between `truth` and `pose`, and the distance (mm) between where
/// they put the point `c` (CT mm).
fn pose_error(truth: &Pose, pose: &Pose, c: DVec3) -> [f64; 2] {
    [
        truth.rotation_angle_to_deg(pose),
        (truth.apply(c) - pose.apply(c)).length(),
    ]
}

/// Per trial, bone and mode (in order of first appearance).
fn summarise(trials: &[InitTrial]) -> Vec<InitRow> {
    let mut keys: Vec<(String, String, String)> = Vec::new();
    for t in trials {
        let key = (t.trial.clone(), t.bone.clone(), t.mode.clone());
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    keys.into_iter()
        .map(|(trial, bone, mode)| {
            let of: Vec<&InitTrial> = trials
                .iter()
                .filter(|t| t.trial == trial && t.bone == bone && t.mode == mode)
                .collect();
            let column = |f: &dyn Fn(&InitTrial) -> f64| median(of.iter().map(|t| f(t)).collect());
            let failed: Vec<&&InitTrial> = of.iter().filter(|t| !t.success).collect();
            InitRow {
                n: of.len(),
                success: of.iter().filter(|t| t.success).count() as f64 / of.len() as f64,
                median_error: [column(&|t| t.error[0]), column(&|t| t.error[1])],
                median_search_error: [
                    column(&|t| t.search_error[0]),
                    column(&|t| t.search_error[1]),
                ],
                median_seconds: column(&|t| t.seconds + t.register_seconds),
                failed_flagged: [
                    failed
                        .iter()
                        .filter(|t| t.ambiguous || t.end_to_end)
                        .count(),
                    failed.len(),
                ],
                trial,
                bone,
                mode,
            }
        })
        .collect()
}
