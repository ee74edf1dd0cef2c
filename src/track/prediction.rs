//! Where a tracked bone is expected in a frame: its constant-velocity prediction from its good
//! results (or its start pose), and per view the motion from the frame's reference time to
//! that view's exposure, fixed from the known velocity or implied by each candidate pose
//! from the bone's last good result (`RegistrationSettings::lag_from`).

use glam::DVec3;

use crate::model::{Pose, Study};

use super::context::TrackContext;
use super::motion::{exposure_fractions, exposure_lags, fraction_of_motion, velocity_between};
use super::objective::ExposureLag;
use super::register::{FrameStart, LagSource, RegistrationSettings};
use super::{FrameResult, FrameStatus};

/// Where a bone is expected in a frame, from its history (constant velocity) or its start.
pub(super) struct Prediction {
    /// Expected pose at the frame's reference time.
    pub(super) pose: Pose,
    /// Forward-time motion per frame from the last two good results, when known.
    pub(super) velocity: Option<Pose>,
    /// Whether there is no history yet (the first frame of the run).
    pub(super) first: bool,
}

impl Prediction {
    /// The prediction for `frame` from `history` (its good results) or `start`; `None` when
    /// there is neither. Without `extrapolate` the pose is the last good one.
    pub(super) fn new(
        history: &[FrameResult],
        start: Option<Pose>,
        frame: usize,
        pivot_ct: DVec3,
        extrapolate: bool,
    ) -> Option<Self> {
        let good: Vec<&FrameResult> = history
            .iter()
            .filter(|r| r.status != FrameStatus::Failed)
            .collect();
        let velocity = match good.as_slice() {
            [.., a, b] if a.frame != b.frame => Some(velocity_between(
                &a.pose,
                &b.pose,
                b.frame as f64 - a.frame as f64,
                pivot_ct,
            )),
            _ => None,
        };
        match good.last() {
            Some(last) => {
                let steps = frame as f64 - last.frame as f64;
                let pose = velocity.filter(|_| extrapolate).map_or(last.pose, |v| {
                    fraction_of_motion(&v, steps, last.pose.apply(pivot_ct)).then_after(&last.pose)
                });
                Some(Self {
                    pose,
                    velocity,
                    first: false,
                })
            }
            None => start.map(|pose| Self {
                pose,
                velocity: None,
                first: true,
            }),
        }
    }

    /// Per view of `study`, the bone's motion from the frame's reference time to that view's
    /// exposure (identity without a known velocity).
    pub(super) fn lags(&self, study: &Study, pivot_ct: DVec3) -> Vec<ExposureLag> {
        match &self.velocity {
            Some(v) => exposure_lags(study, v, self.pose.apply(pivot_ct))
                .into_iter()
                .map(ExposureLag::Fixed)
                .collect(),
            None => vec![ExposureLag::Fixed(Pose::IDENTITY); study.views.len()],
        }
    }
}

/// Per view of `study`, the exposure lag of a bone in `frame` that the candidate poses imply
/// ([`ExposureLag::Implied`]) from its last good result `previous`, when `settings` ask for
/// it and there is one; else `fallback`'s.
pub(super) fn candidate_lags(
    settings: &RegistrationSettings,
    study: &Study,
    previous: Option<&FrameResult>,
    frame: usize,
    pivot_ct: DVec3,
    fallback: impl FnOnce() -> Vec<ExposureLag>,
) -> Vec<ExposureLag> {
    match previous {
        Some(p) if settings.lag_from == LagSource::Candidate && p.frame != frame => {
            exposure_fractions(study)
                .into_iter()
                .map(|fraction| ExposureLag::Implied {
                    previous: p.pose,
                    frames: frame as f64 - p.frame as f64,
                    fraction,
                    pivot_ct,
                })
                .collect()
        }
        _ => fallback(),
    }
}

/// The last result of `history` that is not a failure.
pub(super) fn last_good(history: &[FrameResult]) -> Option<&FrameResult> {
    history
        .iter()
        .rev()
        .find(|r| r.status != FrameStatus::Failed)
}

/// Where a bone whose centroid is `pivot_ct` is expected in `frame`, from `history` (its
/// results before this frame) or `start`, and per view its exposure lag there; `None` without
/// either.
pub(super) fn expected(
    ctx: &TrackContext<'_>,
    history: &[FrameResult],
    seed: Option<&FrameResult>,
    start: Option<Pose>,
    frame: usize,
    pivot_ct: DVec3,
) -> Option<(Prediction, Vec<ExposureLag>)> {
    let predicted = Prediction::new(history, start, frame, pivot_ct, extrapolates(ctx.settings))?;
    let lags = candidate_lags(
        ctx.settings,
        ctx.study,
        last_good(history).or(seed),
        frame,
        pivot_ct,
        || predicted.lags(ctx.study, pivot_ct),
    );
    Some((predicted, lags))
}

/// Whether predictions extrapolate the velocity outright.
pub(super) fn extrapolates(settings: &RegistrationSettings) -> bool {
    settings.start == FrameStart::Extrapolate
}
