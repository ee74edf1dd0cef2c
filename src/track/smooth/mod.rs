//! The uncertainty-weighted trajectory smoother (`biplane smooth`, `track --smooth`,
//! `kinematics --smooth-poses`; `docs/SMOOTHING.md`): each bone's tracked poses, weighted by
//! the standard deviations tracking wrote beside them ([`crate::track::uncertainty`]), are
//! pulled towards a constant-velocity (or constant-acceleration) motion where the images are
//! unsure and left where they are sure; a fast event the images agree on is kept. This file
//! reads a pose table into trajectories and writes the smoothed poses and their standard
//! deviations (the posterior's, with the error neighbouring frames share added back:
//! [`written_sd`]) in the same layout; [`solve`] does the smoothing, [`file`] the study and
//! the files around it.

pub mod banded;
pub mod file;
pub mod process;
pub mod reml;
pub mod solve;
pub mod trajectory;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;

use serde::Serialize;

pub use solve::{BoneSummary, MotionModel, NoiseScale, SmoothedBone, SmoothedFrame, smooth_bone};
pub use trajectory::{BoneGeometry, Observation};

use super::FrameStatus;
use super::uncertainty::{SD_COLUMNS, Uncertainty, model_floor};
use crate::io::pose_csv::{PoseRecord, PoseTable};

/// How to smooth.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SmoothOptions {
    /// The motion model.
    pub model: MotionModel,
    /// Whether the measured standard deviations are rescaled from the data.
    pub noise: NoiseScale,
    /// The standard deviations (deg for the three turns, mm for the three shifts) of the
    /// measured frames whose row has none; `None`: such a row is an error.
    pub fallback_sd: Option<(f64, f64)>,
}

/// A row the smoother cannot use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SmoothError {
    /// A measured row without standard deviations and no fallback given.
    #[error(
        "the row of {bone} at frame {frame} has no standard deviations ({}); track with this \
         build to get them, or give --sd DEG,MM to assume them",
        SD_COLUMNS.join(",")
    )]
    MissingSd {
        /// The bone.
        bone: String,
        /// The frame.
        frame: usize,
    },
    /// A standard deviation that is not a positive number.
    #[error("the row of {bone} at frame {frame} has {column} {value:?}: not a positive number")]
    BadSd {
        /// The bone.
        bone: String,
        /// The frame.
        frame: usize,
        /// The column.
        column: &'static str,
        /// Its text.
        value: String,
    },
    /// The normal equations could not be solved (a bug or a degenerate trajectory).
    #[error("cannot smooth {bone}: {source}")]
    Solve {
        /// The bone.
        bone: String,
        /// What failed.
        source: banded::NotPositiveDefinite,
    },
}

/// What `biplane smooth` did: the model and, per bone smoothed, its summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SmoothReport {
    /// The motion model.
    pub model: MotionModel,
    /// How the measured standard deviations were taken.
    pub noise: NoiseScale,
    /// Per bone.
    pub bones: BTreeMap<String, BoneSummary>,
}

/// Smooths the bones of `table` that `geometry` names (the others' rows are copied as they
/// are). Rows with status `failed` are not measurements (the motion fills them when a
/// measured frame lies on each side within [`trajectory::MAX_GAP_FRAMES`]), `keyframe` rows
/// are held as they are, every other row is a measurement with the standard deviations of
/// its [`SD_COLUMNS`] (or `options.fallback_sd`). The result has the same rows and columns
/// (the [`SD_COLUMNS`] added at the end when missing) with the smoothed poses and their
/// standard deviations ([`written_sd`]); keyframes and rows left out keep theirs.
pub fn smooth_table(
    table: &PoseTable,
    geometry: &BTreeMap<String, BoneGeometry>,
    options: &SmoothOptions,
) -> Result<(PoseTable, SmoothReport), SmoothError> {
    let mut smoothed = BTreeMap::new();
    let mut bones = BTreeMap::new();
    for (bone, g) in geometry {
        let rows = table.frames_of(bone);
        if rows.is_empty() {
            continue;
        }
        let mut frames = BTreeMap::new();
        for (&frame, record) in &rows {
            frames.insert(frame, observation(table, record, options)?);
        }
        let result = smooth_bone(&frames, g, options.model, options.noise).map_err(|source| {
            SmoothError::Solve {
                bone: bone.clone(),
                source,
            }
        })?;
        bones.insert(bone.clone(), result.summary);
        let written = result.frames.into_iter().map(|(frame, mut s)| {
            let measured = match frames.get(&frame) {
                Some(Observation::Measured { sd, .. }) => Some(sd),
                _ => None,
            };
            s.sd = written_sd(&s.sd, measured);
            (frame, s)
        });
        smoothed.insert(bone.clone(), written.collect::<BTreeMap<_, _>>());
    }
    let mut extra_columns = table.extra_columns.clone();
    for c in SD_COLUMNS {
        if !extra_columns.iter().any(|e| e == c) {
            extra_columns.push(c.to_string());
        }
    }
    let sd_index: Vec<usize> = SD_COLUMNS
        .iter()
        .map(|c| extra_columns.iter().position(|e| e == c).unwrap_or(0))
        .collect();
    let rows = table
        .rows
        .iter()
        .map(|r| {
            let mut row = r.clone();
            row.extra.resize(extra_columns.len(), String::new());
            let is_keyframe = table.extra(r, "status") == Some(FrameStatus::Keyframe.as_str());
            let frame = smoothed.get(&r.bone).and_then(|f| f.get(&r.frame));
            if let Some(s) = frame.filter(|_| !is_keyframe) {
                row.pose = s.pose;
                for (i, &column) in sd_index.iter().enumerate() {
                    row.extra[column] = s.sd[i].to_string();
                }
            }
            row
        })
        .collect();
    let report = SmoothReport {
        model: options.model,
        noise: options.noise,
        bones,
    };
    Ok((
        PoseTable {
            extra_columns,
            rows,
        },
        report,
    ))
}

/// The standard deviations written for a smoothed frame: the smoother's `posterior` and, in
/// quadrature, the part of the error that neighbouring frames share and so no smoothing
/// removes: the tracker's model floor ([`model_floor`]: 0.2 deg per turn, 0.25 mm per shift;
/// calibration, the other bones, the CT), at most the frame's `measured` SD. The
/// posterior alone assumes independent errors from frame to frame and is too narrow
/// (`docs/SMOOTHING.md` § The written standard deviations).
fn written_sd(posterior: &[f64; 6], measured: Option<&[f64; 6]>) -> [f64; 6] {
    std::array::from_fn(|i| {
        let floor = model_floor(i);
        let shared = measured.map_or(floor, |m| floor.min(m[i]));
        posterior[i].hypot(shared)
    })
}

/// What a row says of its bone in its frame.
fn observation(
    table: &PoseTable,
    record: &PoseRecord,
    options: &SmoothOptions,
) -> Result<Observation, SmoothError> {
    match table.extra(record, "status").and_then(FrameStatus::parse) {
        Some(FrameStatus::Failed) => return Ok(Observation::Missing),
        Some(FrameStatus::Keyframe) => return Ok(Observation::Fixed(record.pose)),
        _ => {}
    }
    let fields: Vec<Option<&str>> = SD_COLUMNS
        .iter()
        .map(|c| table.extra(record, c).filter(|v| !v.trim().is_empty()))
        .collect();
    let sd = if fields.iter().all(Option::is_none) {
        let (deg, mm) = options.fallback_sd.ok_or_else(|| SmoothError::MissingSd {
            bone: record.bone.clone(),
            frame: record.frame,
        })?;
        [deg, deg, deg, mm, mm, mm]
    } else {
        let parsed = Uncertainty::from_fields(fields.iter().copied()).map(|u| u.sd);
        let bad = |i: usize| SmoothError::BadSd {
            bone: record.bone.clone(),
            frame: record.frame,
            column: SD_COLUMNS[i],
            value: fields[i].unwrap_or("").to_string(),
        };
        // A value given but wrong names its column before a value left out does.
        let wrong = |v: &str| {
            !v.trim()
                .parse::<f64>()
                .is_ok_and(|x| x > 0.0 && x.is_finite())
        };
        let sd = parsed.ok_or_else(|| {
            let i = (0..6)
                .find(|&i| fields[i].is_some_and(wrong))
                .or_else(|| (0..6).find(|&i| fields[i].is_none()))
                .unwrap_or(0);
            bad(i)
        })?;
        if let Some(i) = (0..6).find(|&i| !(sd[i] > 0.0 && sd[i].is_finite())) {
            return Err(bad(i));
        }
        sd
    };
    Ok(Observation::Measured {
        pose: record.pose,
        sd,
    })
}
