//! The multiple-CT report of a bone pair, shared by `biplane multict` and the app's plots:
//! the simulated multiple-CT method (screw interpolation between key frames) against the
//! tracked motion. Per frame the tracked and the interpolated point (reference bone's frame)
//! and their deviation, the events each path shows, and the report's CSV.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::multict::MultiCtSample;
use super::report::{Pair, pair_motion};
use super::{
    Event, EventRule, KinematicsError, LandmarkSet, default_key_frames, find_events,
    simulate_multict,
};
use crate::error::LoadError;
use crate::io::atomic::write_atomic;
use crate::io::pose_csv::PoseTable;

/// Options of a multiple-CT report (`biplane multict`, the app's plots).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MultiCtOptions {
    /// The pair (default `radius:humerus`).
    pub pair: Pair,
    /// The point followed (`--point`); `None` for the default of [`pair_motion`].
    pub point: Option<String>,
    /// Key frames (`--frames`, frame indices); `None` for first, 1/4, 1/2, 3/4, last.
    pub key_frames: Option<Vec<usize>>,
    /// The rule for events on both paths.
    pub events: EventRule,
}

/// A multiple-CT report (`biplane multict --json` prints all but the samples, which go to the
/// CSV).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MultiCtReport {
    /// The pair.
    pub pair: Pair,
    /// The point followed.
    pub point: String,
    /// The key frames used.
    pub key_frames: Vec<usize>,
    /// Largest deviation of the interpolated from the tracked point (mm).
    pub max_deviation_mm: f64,
    /// Time of the largest deviation (s).
    pub max_deviation_s: f64,
    /// Events on the tracked path.
    pub events_tracked: Vec<Event>,
    /// Events on the interpolated path.
    pub events_multict: Vec<Event>,
    /// Per frame.
    #[serde(skip)]
    pub samples: Vec<MultiCtSample>,
}

/// The multiple-CT report of `poses` with `landmarks`.
pub fn multict(
    landmarks: &LandmarkSet,
    poses: &PoseTable,
    options: &MultiCtOptions,
) -> Result<MultiCtReport, KinematicsError> {
    let pm = pair_motion(landmarks, poses, &options.pair, options.point.as_deref())?;
    let m = &pm.motion;
    let keys = match &options.key_frames {
        Some(k) => k.clone(),
        None => default_key_frames(m.len())
            .into_iter()
            .map(|i| m.frames[i])
            .collect(),
    };
    let result = simulate_multict(m, &keys, pm.point_local_mm)?;
    let tracked: Vec<_> = result.samples.iter().map(|s| s.tracked_mm).collect();
    let interpolated: Vec<_> = result.samples.iter().map(|s| s.interpolated_mm).collect();
    let worst = result
        .samples
        .iter()
        .max_by(|a, b| a.deviation_mm.total_cmp(&b.deviation_mm));
    Ok(MultiCtReport {
        pair: options.pair.clone(),
        point: pm.point,
        key_frames: result.key_frames,
        max_deviation_mm: result.max_deviation_mm,
        max_deviation_s: worst.map_or(0.0, |s| s.time_s),
        events_tracked: find_events(&m.times_s, &tracked, &options.events)?,
        events_multict: find_events(&m.times_s, &interpolated, &options.events)?,
        samples: result.samples,
    })
}

/// The CSV of a report: `frame,time_s,tracked_{x,y,z}_mm,multict_{x,y,z}_mm,deviation_mm,
/// key` (`key` is 1 on key frames).
pub fn format_multict_csv(report: &MultiCtReport) -> String {
    let mut out = String::from(
        "frame,time_s,tracked_x_mm,tracked_y_mm,tracked_z_mm,multict_x_mm,multict_y_mm,\
         multict_z_mm,deviation_mm,key\n",
    );
    for s in &report.samples {
        let [tx, ty, tz] = s.tracked_mm.to_array();
        let [ix, iy, iz] = s.interpolated_mm.to_array();
        let key = u8::from(report.key_frames.contains(&s.frame));
        let _ = writeln!(
            out,
            "{},{},{tx},{ty},{tz},{ix},{iy},{iz},{},{key}",
            s.frame, s.time_s, s.deviation_mm
        );
    }
    out
}

/// Writes [`format_multict_csv`] to `path`, atomically.
pub fn write_multict_csv(path: &Path, report: &MultiCtReport) -> Result<(), LoadError> {
    write_atomic(path, format_multict_csv(report).as_bytes())
}
