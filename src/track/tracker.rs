//! Frame-by-frame tracking of several bones: each frame's views are loaded and pre-processed
//! once, every bone starts from its last good pose, its constant-velocity prediction, or the
//! better scoring of the two (`RegistrationSettings::start`; the first frame from its start
//! pose / keyframe),
//! later views are compensated for the bone's motion during their exposure delay (by default
//! the velocity each candidate implies since the bone's last good frame:
//! `RegistrationSettings::lag_from`; in the first frame, since the bone's result in the
//! neighbouring frame from a silent run over the two), and every result gets a status. A suspect or failed
//! frame is retried once with a wide search from the last good pose, kept when it scores
//! lower than the first result at the tracking's polish level. Bones are searched in
//! the job's order, each with the others in the background (at their result in this frame
//! when already registered, else at their prediction); once all have a result, the earlier
//! ones are polished about their long axis again with the later ones at their results, and
//! the frame's results are reported together.
//!
//! The "suspect" rule: a frame is suspect when its cost exceeds `1.5 x` the median of the last
//! eight costs plus 0.02 (the optimiser fell into another basin: the match got visibly worse),
//! or when it moved more than `4 x` the median recent step plus 2 deg / 2 mm away from its
//! starting prediction (a jump no smooth motion explains), or when the final search about the
//! bone's long axis found no floor within its reach (`Registration::axis_unresolved`: the
//! turn about its own axis, the one the cost barely sees, is not pinned down), or, once every
//! bone of the frame has its result, when the standard deviation of one of its degrees of
//! freedom ([`super::uncertainty`]) exceeds `RegistrationSettings::suspect_sd_deg` /
//! `suspect_sd_mm`; the rule that fired is kept as the result's [`Doubt`]. It is failed
//! when its cost exceeds [`FAIL_COST_PER_VIEW`] per view (no real match) or the bone left
//! every view.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use glam::DVec3;

use crate::drr::BoneModel;
use crate::model::Pose;

use super::context::{TrackContext, load_frame};
use super::first_frame::first_frame_motion;
use super::motion::{fraction_of_motion, motion_between, motion_size};
use super::objective::{ExposureLag, costs_on_first_roi};
use super::prediction::{Prediction, candidate_lags, expected, extrapolates, last_good};
use super::preprocess::Preprocessed;
use super::register::{
    FrameStart, LevelShape, Registration, RegistrationSettings, polish_long_axis, register_warm,
};
use super::uncertainty::{STENCIL_POSES, estimate_uncertainty};
use super::{Doubt, FrameResult, FrameStatus, TrackError, TrackEvent, TrackJob, ViewFrame};

/// Cost per view above which a frame counts as failed: similarity below 0.1, i.e. no match at
/// all. (On the demo phantom a one-bone DRR reaches only 0.3-0.45 gradient correlation at the
/// true pose, because the ROI also holds other bones and the skin, and 0.04-0.3 at 5 deg / 5 mm
/// off; a tighter limit would fail good frames.)
pub const FAIL_COST_PER_VIEW: f64 = 0.9;

/// Runs `job`, sending events to `on_event` as it goes, and returns every result
/// (bone, result) in the order produced: a frame's results together once all its bones are
/// done. A raised `cancel` ends the run within one generation; the frame in progress (its
/// bones done so far included) is then dropped.
pub fn track(
    ctx: &TrackContext<'_>,
    job: &TrackJob,
    cancel: &AtomicBool,
    on_event: &mut dyn FnMut(TrackEvent),
) -> Result<Vec<(String, FrameResult)>, TrackError> {
    let seeds = first_frame_motion(ctx, job, cancel)?;
    track_from(ctx, job, &seeds, cancel, on_event)
}

pub(super) fn track_from(
    ctx: &TrackContext<'_>,
    job: &TrackJob,
    seeds: &BTreeMap<String, FrameResult>,
    cancel: &AtomicBool,
    on_event: &mut dyn FnMut(TrackEvent),
) -> Result<Vec<(String, FrameResult)>, TrackError> {
    let n_frames = ctx.study.frame_count();
    if job.from >= n_frames || job.to >= n_frames {
        return Err(TrackError::Setup(format!(
            "frames {}..={} asked for, the study has {n_frames}",
            job.from, job.to
        )));
    }
    for bone in &job.bones {
        if !ctx.models.contains_key(bone) {
            return Err(TrackError::Setup(format!("no model for bone {bone:?}")));
        }
        let has_start = job.start_poses.contains_key(bone)
            || job.keyframe(bone, job.from).is_some()
            || job
                .done
                .get(bone)
                .and_then(|d| d.get(&job.from))
                .is_some_and(|r| r.status != FrameStatus::Failed);
        if !has_start {
            return Err(TrackError::Setup(format!(
                "no start pose for bone {bone:?} at frame {}",
                job.from
            )));
        }
    }
    let run = Run { ctx, job, seeds };
    let frames = job.frames();
    let known = |bone: &str, frame: usize| job.known(bone, frame);
    let to_do = frames.iter().map(|&f| job.bones_to_do(f)).sum();
    on_event(TrackEvent::Started { total: to_do });
    let mut histories: BTreeMap<&str, Vec<FrameResult>> = BTreeMap::new();
    // Per bone, the search shapes of its last converged frame (for the warm start).
    let mut shapes: BTreeMap<&str, SearchShapes> = BTreeMap::new();
    let mut out = Vec::new();
    for &frame in &frames {
        if job.bones_to_do(frame) == 0 {
            for bone in &job.bones {
                if let Some(&r) = known(bone, frame) {
                    histories.entry(bone.as_str()).or_default().push(r);
                }
            }
            continue;
        }
        let images = load_frame(ctx, frame)?;
        let last_searched = job.bones.iter().rposition(|b| job.searches(b, frame));
        // The bones searched in this frame before the last one, in order: they are polished
        // again once all have their results.
        let mut early_bones = Vec::new();
        // All the bones searched in this frame that did not fail: their uncertainty is
        // estimated once every bone has its result.
        let mut searched_bones = Vec::new();
        for (bi, bone) in job.bones.iter().enumerate() {
            if cancel.load(Ordering::Relaxed) {
                on_event(TrackEvent::Finished {
                    cancelled: true,
                    error: None,
                });
                return Ok(out);
            }
            let model = &ctx.models[bone];
            let started = Instant::now();
            if let Some(&r) = known(bone, frame) {
                histories.entry(bone.as_str()).or_default().push(r);
                continue;
            }
            let keyframe = job.keyframe(bone, frame);
            let result = match keyframe {
                Some(pose) => FrameResult {
                    frame,
                    pose: *pose,
                    cost: f64::NAN,
                    evaluations: 0,
                    ms: 0.0,
                    status: FrameStatus::Keyframe,
                    doubt: None,
                    uncertainty: None,
                },
                None => {
                    let start = job.start_poses.get(bone).copied();
                    let mut on_gen = |best_cost: f64| {
                        on_event(TrackEvent::Generation {
                            bone: bone.clone(),
                            frame,
                            best_cost,
                        })
                    };
                    let others = run.other_bones(bone, frame, &histories);
                    let history = histories.entry(bone.as_str()).or_default();
                    let prior = shapes.get(bone.as_str()).map_or(&[][..], Vec::as_slice);
                    let r = track_one(
                        ctx,
                        model,
                        &images,
                        &others,
                        frame,
                        history,
                        seeds.get(bone),
                        start,
                        prior,
                        cancel,
                        &mut on_gen,
                    )?;
                    let Some((mut r, last_shapes)) = r else {
                        on_event(TrackEvent::Finished {
                            cancelled: true,
                            error: None,
                        });
                        return Ok(out);
                    };
                    r.ms = started.elapsed().as_secs_f64() * 1e3;
                    if r.status == FrameStatus::Converged {
                        shapes.insert(bone.as_str(), last_shapes);
                    }
                    if r.status != FrameStatus::Failed {
                        searched_bones.push(bone.as_str());
                        if Some(bi) != last_searched {
                            early_bones.push(bone.as_str());
                        }
                    }
                    r
                }
            };
            histories.entry(bone.as_str()).or_default().push(result);
        }
        for bone in early_bones {
            run.at_frame_end(bone, frame, &images, &mut histories, |views, result| {
                repolish(ctx, bone, views, result)
            })?;
        }
        if ctx.settings.uncertainty {
            for bone in searched_bones {
                run.at_frame_end(bone, frame, &images, &mut histories, |views, result| {
                    assess(ctx, bone, views, result)
                })?;
            }
        }
        for bone in job.bones.iter().filter(|b| known(b, frame).is_none()) {
            let Some(&result) = histories.get(bone.as_str()).and_then(|h| h.last()) else {
                continue;
            };
            out.push((bone.clone(), result));
            on_event(TrackEvent::FrameDone {
                bone: bone.clone(),
                result,
            });
        }
    }
    on_event(TrackEvent::Finished {
        cancelled: false,
        error: None,
    });
    Ok(out)
}

/// Polishes `bone`'s result about its long axis again in `views`, as they are once every bone
/// of the frame has its result: it was searched while the bones after it were at their
/// predictions, and a neighbour's DRR off by its prediction error pulls hardest on the turn
/// the cost barely sees (full demo, frames 0-24 from the truth: radius 0.33 -> 0.24 deg). The
/// result is kept when this polish finds no floor or the bone is out of view. Its `cost`
/// stays the search's: with the beads left in, the costs polished with the neighbours at
/// their results lay so far below the next frame's search (neighbours predicted) that 5 of
/// 25 radius frames were judged suspect.
fn repolish(
    ctx: &TrackContext<'_>,
    bone: &str,
    views: &[ViewFrame<'_>],
    result: &mut FrameResult,
) -> Result<(), TrackError> {
    let model = &ctx.models[bone];
    match polish_long_axis(model, ctx.renderer, views, result.pose, ctx.settings) {
        Ok(Some(p)) if !p.unresolved => {
            // The cost stays the search's, so that the suspect rule compares each frame's
            // search with the earlier frames' searches alike.
            result.pose = p.pose;
            result.evaluations += p.evaluations;
            Ok(())
        }
        Ok(_) | Err(TrackError::OutOfView) => Ok(()),
        Err(e) => Err(e),
    }
}

/// Estimates the uncertainty of `bone`'s result in `views`, with every other bone at its
/// result ([`estimate_uncertainty`]), and judges a converged result suspect when the cost
/// holds no minimum there or a degree of freedom's standard deviation exceeds the settings'
/// limit.
fn assess(
    ctx: &TrackContext<'_>,
    bone: &str,
    views: &[ViewFrame<'_>],
    result: &mut FrameResult,
) -> Result<(), TrackError> {
    let settings = ctx.settings;
    let model = &ctx.models[bone];
    let estimate = match estimate_uncertainty(model, ctx.renderer, views, result.pose, settings) {
        Ok(u) => u,
        Err(TrackError::OutOfView) => None,
        Err(e) => return Err(e),
    };
    result.evaluations += usize::from(estimate.is_some()) * STENCIL_POSES;
    result.uncertainty = estimate.map(|e| e.uncertainty);
    let doubt = estimate.and_then(|e| {
        if !e.minimum {
            return Some(Doubt::NoMinimum);
        }
        let (dof, sd) = e
            .uncertainty
            .exceeding(settings.suspect_sd_deg, settings.suspect_sd_mm)?;
        Some(Doubt::Uncertain { dof, sd })
    });
    if let (FrameStatus::Converged, Some(doubt)) = (result.status, doubt) {
        result.status = FrameStatus::Suspect;
        result.doubt = Some(doubt);
    }
    Ok(())
}

/// What every step of one tracking run reads: the context, the job, and the first frame's
/// seeds (each searched bone's result in the neighbouring frame, [`first_frame_motion`]).
#[derive(Clone, Copy)]
struct Run<'r, 'm> {
    ctx: &'r TrackContext<'m>,
    job: &'r TrackJob,
    seeds: &'r BTreeMap<String, FrameResult>,
}

impl<'m> Run<'_, 'm> {
    /// Runs `step` on `bone`'s last result (that of `frame`) with the frame's views as that
    /// bone sees them once every bone has its result in the frame (its exposure lag from its
    /// history, the other bones at their results), adding the time it took to the result's.
    fn at_frame_end(
        &self,
        bone: &str,
        frame: usize,
        images: &[Preprocessed],
        histories: &mut BTreeMap<&str, Vec<FrameResult>>,
        step: impl FnOnce(&[ViewFrame<'_>], &mut FrameResult) -> Result<(), TrackError>,
    ) -> Result<(), TrackError> {
        let started = Instant::now();
        let others = self.other_bones(bone, frame, histories);
        let model = &self.ctx.models[bone];
        let Some(history) = histories.get_mut(bone) else {
            return Ok(());
        };
        let Some((result, before)) = history.split_last_mut() else {
            return Ok(());
        };
        let start = self.job.start_poses.get(bone).copied();
        let seed = self.seeds.get(bone);
        let Some((_, lags)) = expected(self.ctx, before, seed, start, frame, model.centroid_ct())
        else {
            return Ok(());
        };
        let views = views_of(self.ctx, images, lags, &others);
        step(&views, result)?;
        result.ms += started.elapsed().as_secs_f64() * 1e3;
        Ok(())
    }

    /// The other tracked bones as each view sees them while `bone` is registered in `frame`:
    /// at their result in this frame when already registered, else at their prediction, moved
    /// by their own exposure lag. Their DRRs become the fixed background of the objective, so
    /// that where bones overlap the candidate is judged against both.
    fn other_bones(
        &self,
        bone: &str,
        frame: usize,
        histories: &BTreeMap<&str, Vec<FrameResult>>,
    ) -> Vec<Vec<(&'m BoneModel, Pose)>> {
        let Run { ctx, job, seeds } = *self;
        let mut per_view = vec![Vec::new(); ctx.study.views.len()];
        for other in job.bones.iter().filter(|o| o.as_str() != bone) {
            let model = &ctx.models[other];
            let pivot = model.centroid_ct();
            let history = histories.get(other.as_str()).map_or(&[][..], Vec::as_slice);
            let done = history.last().filter(|r| r.frame == frame);
            let (pose, lags) = match done {
                Some(r) if r.status == FrameStatus::Failed => continue,
                Some(r) => {
                    // Its lag comes from its motion since its last good frame, else from the
                    // history before this frame.
                    let before = &history[..history.len() - 1];
                    let lags = candidate_lags(
                        ctx.settings,
                        ctx.study,
                        last_good(before).or(seeds.get(other)),
                        frame,
                        pivot,
                        || {
                            Prediction::new(before, Some(r.pose), frame, pivot, true).map_or_else(
                                || vec![ExposureLag::Fixed(Pose::IDENTITY); per_view.len()],
                                |p| Prediction { pose: r.pose, ..p }.lags(ctx.study, pivot),
                            )
                        },
                    );
                    (r.pose, lags)
                }
                None => {
                    let start = job
                        .keyframe(other, frame)
                        .or(job.start_poses.get(other))
                        .copied();
                    let Some(p) =
                        Prediction::new(history, start, frame, pivot, extrapolates(ctx.settings))
                    else {
                        continue;
                    };
                    // Before its first result, its motion comes from its seed, if any.
                    let lags = match seeds.get(other).filter(|_| history.is_empty()) {
                        Some(seed) => candidate_lags(
                            ctx.settings,
                            ctx.study,
                            Some(seed),
                            frame,
                            pivot,
                            || p.lags(ctx.study, pivot),
                        ),
                        None => p.lags(ctx.study, pivot),
                    };
                    (p.pose, lags)
                }
            };
            for (view, lag) in per_view.iter_mut().zip(lags) {
                view.push((model, lag.seen(&pose)));
            }
        }
        per_view
    }
}

/// The search distribution's shape at each pyramid level ([`Registration::shapes`]).
type SearchShapes = Vec<LevelShape>;

/// Registers one bone in one frame, with the search shapes it ended with; `None` when
/// cancelled. `others` holds, per view, the other bones' models and poses as that view sees
/// them; `prior` the search shapes of the bone's last converged frame (used when the
/// settings ask for a warm start).
#[allow(clippy::too_many_arguments)]
fn track_one(
    ctx: &TrackContext<'_>,
    model: &BoneModel,
    images: &[Preprocessed],
    others: &[Vec<(&BoneModel, Pose)>],
    frame: usize,
    history: &[FrameResult],
    seed: Option<&FrameResult>,
    start: Option<Pose>,
    prior: &[LevelShape],
    cancel: &AtomicBool,
    on_generation: &mut dyn FnMut(f64),
) -> Result<Option<(FrameResult, SearchShapes)>, TrackError> {
    let good: Vec<&FrameResult> = history
        .iter()
        .filter(|r| r.status != FrameStatus::Failed)
        .collect();
    let pivot_ct = model.centroid_ct();
    let Some((predicted, lags)) = expected(ctx, history, seed, start, frame, pivot_ct) else {
        return Err(TrackError::Setup(format!("no start pose at frame {frame}")));
    };
    let first = predicted.first;
    let views = views_of(ctx, images, lags, others);
    let settings = ctx.settings.for_frame(good.len());
    let prediction = match (ctx.settings.start, predicted.velocity) {
        (FrameStart::BetterOfBoth, Some(velocity)) if !first => {
            let last = predicted.pose;
            let steps = good.last().map_or(1.0, |r| frame as f64 - r.frame as f64);
            let ahead =
                fraction_of_motion(&velocity, steps, last.apply(pivot_ct)).then_after(&last);
            match better_start(model, ctx, &views, last, ahead) {
                Ok(pose) => pose,
                Err(TrackError::OutOfView) => return Ok(Some((failed(frame, last), Vec::new()))),
                Err(e) => return Err(e),
            }
        }
        _ => predicted.pose,
    };
    let attempt = |start: Pose,
                   s: &RegistrationSettings,
                   shapes: &[LevelShape],
                   on_gen: &mut dyn FnMut(f64)| {
        match register_warm(
            model,
            ctx.renderer,
            &views,
            start,
            s,
            shapes,
            Some(cancel),
            on_gen,
        ) {
            Ok(r) => Ok(Some(r)),
            Err(TrackError::OutOfView) => Ok(None),
            Err(e) => Err(e),
        }
    };
    let warm = if settings.warm_start && !first {
        prior
    } else {
        &[]
    };
    let Some(mut reg) = attempt(prediction, &settings, warm, on_generation)? else {
        return Ok(Some((failed(frame, prediction), Vec::new())));
    };
    if reg.cancelled {
        return Ok(None);
    }
    let level = ctx.settings.polish_level();
    if settings.polish_level() != level {
        // A first (or early) frame's search ends at full resolution: its cost is stored on
        // the scale of the other frames, which the suspect rule compares it with.
        match costs_at(model, ctx, &views, &[reg.pose], level) {
            Ok(c) => reg.cost = c[0],
            Err(TrackError::OutOfView) => {}
            Err(e) => return Err(e),
        }
    }
    let (mut status, mut doubt) = judge(&reg, &prediction, good.as_slice(), pivot_ct);
    if matches!(status, FrameStatus::Suspect | FrameStatus::Failed) && !first {
        let from = good.last().map_or(prediction, |r| r.pose);
        if let Some(retry) = attempt(from, &ctx.settings.wide(), &[], on_generation)? {
            if retry.cancelled {
                return Ok(None);
            }
            // The wide search ends at full resolution, where costs run higher than at the
            // tracking's own polish level: both results are scored at the latter, and the
            // retry's cost is kept on that scale, the one of the bone's other frames.
            let scored = match costs_at(model, ctx, &views, &[reg.pose, retry.pose], level) {
                Ok(c) => Some((c[0], c[1])),
                Err(TrackError::OutOfView) => None,
                Err(e) => return Err(e),
            };
            if let Some((first_cost, retry_cost)) = scored
                && retry_cost < first_cost
            {
                let evaluations = reg.evaluations + retry.evaluations + 2;
                reg = Registration {
                    cost: retry_cost,
                    evaluations,
                    ..retry
                };
                (status, doubt) = judge(&reg, &prediction, good.as_slice(), pivot_ct);
            }
        }
    }
    let result = FrameResult {
        frame,
        pose: reg.pose,
        cost: reg.cost,
        evaluations: reg.evaluations,
        ms: 0.0,
        status,
        doubt,
        uncertainty: None,
    };
    Ok(Some((result, reg.shapes)))
}

/// The views of a frame as one bone sees them: each camera and pre-processed image with the
/// bone's exposure lag and the other bones there.
fn views_of<'a>(
    ctx: &TrackContext<'a>,
    images: &'a [Preprocessed],
    lags: Vec<ExposureLag>,
    others: &'a [Vec<(&'a BoneModel, Pose)>],
) -> Vec<ViewFrame<'a>> {
    ctx.study
        .views
        .iter()
        .zip(images)
        .zip(lags)
        .zip(others)
        .map(|(((v, image), lag), others)| ViewFrame {
            camera: &v.camera,
            image,
            lag,
            others,
        })
        .collect()
}

/// The cost of each of `poses` at pyramid `level` with the tracking's similarity, all scored
/// on the ROI at the first ([`costs_on_first_roi`]).
fn costs_at(
    model: &BoneModel,
    ctx: &TrackContext<'_>,
    views: &[ViewFrame<'_>],
    poses: &[Pose],
    level: u32,
) -> Result<Vec<f64>, TrackError> {
    let settings = ctx.settings;
    costs_on_first_roi(
        model,
        ctx.renderer,
        views,
        poses,
        level,
        settings.similarity,
        settings.roi_margin_px,
    )
}

/// Of `last` and `ahead`, the pose with the lower cost at the coarsest level ([`costs_at`]).
fn better_start(
    model: &BoneModel,
    ctx: &TrackContext<'_>,
    views: &[ViewFrame<'_>],
    last: Pose,
    ahead: Pose,
) -> Result<Pose, TrackError> {
    let level = ctx.settings.levels.first().copied().unwrap_or(0);
    let c = costs_at(model, ctx, views, &[last, ahead], level)?;
    Ok(if c[1] < c[0] { ahead } else { last })
}

fn failed(frame: usize, pose: Pose) -> FrameResult {
    FrameResult {
        frame,
        pose,
        cost: f64::NAN,
        evaluations: 0,
        ms: 0.0,
        status: FrameStatus::Failed,
        doubt: Some(Doubt::OutOfView),
        uncertainty: None,
    }
}

/// The status of a result by the rule in the module documentation, and why when it is not
/// converged.
fn judge(
    reg: &Registration,
    prediction: &Pose,
    good: &[&FrameResult],
    pivot_ct: DVec3,
) -> (FrameStatus, Option<Doubt>) {
    let (pose, cost) = (&reg.pose, reg.cost);
    if cost.is_nan() || cost > FAIL_COST_PER_VIEW * reg.views as f64 {
        return (FrameStatus::Failed, Some(Doubt::NoMatch { cost }));
    }
    if reg.axis_unresolved {
        return (FrameStatus::Suspect, Some(Doubt::AxisUnresolved));
    }
    let recent = &good[good.len().saturating_sub(8)..];
    let costs: Vec<f64> = recent
        .iter()
        .map(|r| r.cost)
        .filter(|c| c.is_finite())
        .collect();
    let typical = median(costs.clone());
    if costs.len() >= 3 && cost > 1.5 * typical + 0.02 {
        return (
            FrameStatus::Suspect,
            Some(Doubt::CostJump { cost, typical }),
        );
    }
    let steps: Vec<(f64, f64)> = recent
        .windows(2)
        .map(|w| {
            motion_size(
                &motion_between(&w[0].pose, &w[1].pose),
                w[0].pose.apply(pivot_ct),
            )
        })
        .collect();
    if steps.len() >= 3 {
        let (deg, mm) = motion_size(
            &motion_between(prediction, pose),
            prediction.apply(pivot_ct),
        );
        let step_deg = median(steps.iter().map(|s| s.0).collect());
        let step_mm = median(steps.iter().map(|s| s.1).collect());
        if deg > 4.0 * step_deg + 2.0 || mm > 4.0 * step_mm + 2.0 {
            return (FrameStatus::Suspect, Some(Doubt::MotionJump { deg, mm }));
        }
    }
    (FrameStatus::Converged, None)
}

/// The median of `v` (the upper one for an even count); NaN when empty.
pub(crate) fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
