//! The first frame's motion in a study whose views are exposed at different times: a silent
//! run over the first frame and its neighbour gives each searched bone's result there, so the
//! first frame's later views are compensated for their delay as every other frame's are.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;

use super::context::TrackContext;
use super::motion::exposure_fractions;
use super::register::LagSource;
use super::tracker::track_from;
use super::{FrameResult, FrameStatus, TrackError, TrackJob};

/// For a job whose first frame searches bones in a study whose views are exposed at different
/// times, each such bone's result in the neighbouring frame (the next one the job tracks, else
/// the study's next or previous frame), from a silent run over the two frames: the first frame
/// then knows the bone's motion, so its later views are compensated for their delay as every
/// other frame's are (ExposureLag::Implied from the neighbour), instead of being read as if
/// exposed at once. On the full demo (LAT 40 ms late, the forearm turning) the first frame
/// registered from the truth without it ended 1.3-1.9 deg off (frames 23, 24, 110).
/// Empty when there is nothing to compensate or no neighbour.
pub(super) fn first_frame_motion(
    ctx: &TrackContext<'_>,
    job: &TrackJob,
    cancel: &AtomicBool,
) -> Result<BTreeMap<String, FrameResult>, TrackError> {
    let delayed = exposure_fractions(ctx.study).iter().any(|f| f.abs() > 1e-9);
    let searched: Vec<&String> = job
        .bones
        .iter()
        .filter(|b| job.searches(b, job.from))
        .collect();
    let Some(next) = neighbour(job, ctx.study.frame_count()).filter(|_| {
        delayed && !searched.is_empty() && ctx.settings.lag_from == LagSource::Candidate
    }) else {
        return Ok(BTreeMap::new());
    };
    let pair = TrackJob {
        to: next,
        ..job.clone()
    };
    let results = track_from(ctx, &pair, &BTreeMap::new(), cancel, &mut |_| {})?;
    Ok(results
        .into_iter()
        .filter(|(b, r)| {
            r.frame == next && r.status != FrameStatus::Failed && searched.contains(&b)
        })
        .collect())
}

/// The frame next to `job`'s first in the direction it tracks; for a one-frame job the
/// study's next frame, else its previous one (of `n_frames`).
fn neighbour(job: &TrackJob, n_frames: usize) -> Option<usize> {
    if job.to > job.from {
        Some(job.from + 1)
    } else if job.to < job.from || job.from + 1 >= n_frames {
        job.from.checked_sub(1)
    } else {
        Some(job.from + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(from: usize, to: usize) -> TrackJob {
        TrackJob {
            bones: vec!["radius".into()],
            from,
            to,
            start_poses: BTreeMap::new(),
            keyframes: BTreeMap::new(),
            done: BTreeMap::new(),
        }
    }

    #[test]
    fn the_neighbour_is_the_next_frame_tracked_else_the_studys_next_or_previous() {
        // Forwards and backwards: the next frame the job tracks.
        assert_eq!(neighbour(&job(3, 9), 10), Some(4));
        assert_eq!(neighbour(&job(3, 0), 10), Some(2));
        // One frame: the study's next, else (at its last frame) its previous one.
        assert_eq!(neighbour(&job(3, 3), 10), Some(4));
        assert_eq!(neighbour(&job(9, 9), 10), Some(8));
        // A one-frame study has none.
        assert_eq!(neighbour(&job(0, 0), 1), None);
    }
}
