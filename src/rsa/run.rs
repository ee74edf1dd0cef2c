//! Radiostereometric analysis of a study file, what `biplane rsa` runs. Bone layouts come
//! from the beads in the CT (or a bead CSV); beads are detected in every frame of both views,
//! matched, triangulated and fitted per bone and frame (see [`crate::rsa`]). Writes a pose CSV with the extra columns `fre_mm`, `beads`, `status`
//! and `max_ray_mm`; frames where a bone has fewer than three beads get no row.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use crate::io::open::{Opened, open_path};
use crate::io::pose_csv::{PoseRecord, PoseTable, write_pose_csv};

use super::study::{
    bead_diameters_px, layouts_from_ct, observe_frames, read_layout_csv, study_cameras,
};
use super::{CtBeadSettings, RsaError, RsaPose, RsaSettings, RsaStatus, solve_rsa};

/// The extra columns of the RSA pose CSV, after the matrix.
pub const RSA_COLUMNS: [&str; 4] = ["fre_mm", "beads", "status", "max_ray_mm"];

/// What `biplane rsa` was asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct RsaArgs {
    /// The study (`study.json` or Autoscoper `.cfg`).
    pub study: PathBuf,
    /// Bones to solve.
    pub bones: Vec<String>,
    /// Output pose CSV.
    pub out: PathBuf,
    /// Bead diameter (mm).
    pub bead_mm: f64,
    /// Bead CSV (`bead,bone,x_mm,y_mm,z_mm`, CT frame) instead of finding the beads in the CT.
    pub beads_ct: Option<PathBuf>,
    /// Frames `from..=to` (default all).
    pub from: usize,
    /// Last frame (inclusive).
    pub to: Option<usize>,
}

/// Per-bone summary of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoneSummary {
    /// Beads in the layout.
    pub layout_beads: usize,
    /// Frames with a pose.
    pub posed: usize,
    /// Frames flagged (missing beads or high FRE).
    pub flagged: usize,
    /// Frames without a pose.
    pub failed: usize,
    /// Mean FRE over the posed frames (mm).
    pub mean_fre_mm: f64,
    /// Largest ray distance of any bead used (mm).
    pub max_ray_mm: f64,
}

/// What `biplane rsa` did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RsaReport {
    /// The pose CSV written.
    pub out: PathBuf,
    /// Frames processed.
    pub frames: usize,
    /// Bead diameter in each view (px).
    pub bead_px: [f64; 2],
    /// Per bone.
    pub bones: BTreeMap<String, BoneSummary>,
    /// Wall time (s).
    pub seconds: f64,
}

/// Runs RSA as `args` says, writes the pose CSV and returns the report and every per-frame
/// result. `progress` gets a line of text now and then.
pub fn run_rsa(
    args: &RsaArgs,
    progress: &mut dyn FnMut(&str),
) -> Result<(RsaReport, Vec<RsaPose>), RsaError> {
    let start = Instant::now();
    if !(args.bead_mm.is_finite() && args.bead_mm > 0.0) {
        return Err(RsaError::Setup(format!(
            "bead diameter {} mm is not positive",
            args.bead_mm
        )));
    }
    let Opened::Study(study) = open_path(&args.study)? else {
        return Err(RsaError::Setup(format!(
            "{} is not a study (study.json or .cfg)",
            args.study.display()
        )));
    };
    let cams = study_cameras(&study)?;
    let layouts = match &args.beads_ct {
        Some(path) => read_layout_csv(path, &args.bones)?,
        None => {
            progress("finding the beads in the CT");
            let (layouts, all) = layouts_from_ct(&study, &args.bones, &CtBeadSettings::default())?;
            progress(&format!("{} beads in the CT", all.len()));
            layouts
        }
    };
    for l in &layouts {
        progress(&format!("{}: {} beads", l.bone, l.beads_ct.len()));
    }
    let count = study.frame_count();
    let last = args
        .to
        .unwrap_or(count.saturating_sub(1))
        .min(count.saturating_sub(1));
    if count == 0 || args.from > last {
        return Err(RsaError::Setup(format!(
            "frames {}..={last} are not in the study ({count} frames)",
            args.from
        )));
    }
    let bead_px = bead_diameters_px(cams, args.bead_mm)?;
    progress(&format!(
        "bead {:.2} / {:.2} px across in the two views",
        bead_px[0], bead_px[1]
    ));
    let frames = observe_frames(&study, args.from..last + 1, bead_px, &mut |done, total| {
        progress(&format!("detected beads in frame {done} of {total}"))
    })?;
    let mut results = solve_rsa(cams, &frames, &layouts, &RsaSettings::default());
    for r in &mut results {
        r.frame += args.from;
    }
    let table = PoseTable {
        extra_columns: RSA_COLUMNS.iter().map(|c| c.to_string()).collect(),
        rows: results
            .iter()
            .filter_map(|r| {
                Some(PoseRecord {
                    frame: r.frame,
                    time_s: r.time_s,
                    bone: r.bone.clone(),
                    pose: r.pose?,
                    extra: vec![
                        format!("{:.4}", r.fre_mm),
                        r.beads.to_string(),
                        r.status.as_str().to_string(),
                        format!("{:.4}", r.max_ray_distance_mm),
                    ],
                })
            })
            .collect(),
    };
    write_pose_csv(&args.out, &table)?;
    let bones = layouts
        .iter()
        .map(|l| {
            (
                l.bone.clone(),
                summarise(&results, &l.bone, l.beads_ct.len()),
            )
        })
        .collect();
    let report = RsaReport {
        out: args.out.clone(),
        frames: frames.len(),
        bead_px,
        bones,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok((report, results))
}

/// The summary of `bone` over `results`.
fn summarise(results: &[RsaPose], bone: &str, layout_beads: usize) -> BoneSummary {
    let mine: Vec<&RsaPose> = results.iter().filter(|r| r.bone == bone).collect();
    let posed: Vec<&&RsaPose> = mine.iter().filter(|r| r.pose.is_some()).collect();
    BoneSummary {
        layout_beads,
        posed: posed.len(),
        flagged: mine
            .iter()
            .filter(|r| matches!(r.status, RsaStatus::MissingBeads | RsaStatus::HighFre))
            .count(),
        failed: mine
            .iter()
            .filter(|r| r.status == RsaStatus::Failed)
            .count(),
        mean_fre_mm: posed.iter().map(|r| r.fre_mm).sum::<f64>() / posed.len().max(1) as f64,
        max_ray_mm: posed
            .iter()
            .map(|r| r.max_ray_distance_mm)
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max),
    }
}
