//! `biplane kinematics STUDY --poses P.csv [--pair radius:humerus] [--point NAME]
//! [--smooth HZ] [--smooth-poses] --out K.csv [--json]`: the kinematics report of a bone pair
//! ([`crate::kinematics::report`]) written as a CSV and summarised as text or JSON. Also what
//! `multict` shares: the study, poses and landmarks the two start from, and the file an error
//! of theirs names.

use std::fmt::Write as _;
use std::path::Path;

use super::args::{Kinematics, PairArgs};
use super::print_report;
use crate::error::LoadError;
use crate::io::bone_roles::given_roles;
use crate::io::open::open_study;
use crate::io::pose_csv::{PoseTable, read_pose_csv};
use crate::kinematics::landmarks::read_landmarks;
use crate::kinematics::report::{
    KinematicsOptions, KinematicsReport, Pair, VALUE_COLUMNS, kinematics, study_landmarks,
    write_kinematics_csv,
};
use crate::kinematics::{Butterworth2, KinematicsError, LandmarkSet, Side, format_events};
use crate::model::Study;
use crate::track::smooth::SmoothOptions;
use crate::track::smooth::file::smooth_poses;

/// Runs `biplane kinematics`: writes the CSV and prints the summary.
pub fn run(args: Kinematics) -> anyhow::Result<()> {
    let inputs = args.inputs;
    let (study, table, set) = pair_inputs(&inputs)?;
    let table = if args.smooth_poses {
        smooth_poses(
            &study,
            &table,
            &inputs.poses,
            None,
            &SmoothOptions::default(),
        )?
        .0
    } else {
        table
    };
    let options = KinematicsOptions {
        pair: Pair::for_study(inputs.pair.as_deref(), &study, &set).map_err(anyhow::Error::msg)?,
        point: inputs.point,
        smooth_hz: args.smooth,
        poses_smoothed: args.smooth_poses,
        events: Default::default(),
    };
    let report = kinematics(&study, &set, &table, &options).map_err(|e| {
        // The smoothing's sample rate is the study's frame rate; the rest comes from the poses.
        let smoothing = matches!(&e, KinematicsError::BadParameter { what, .. }
            if Butterworth2::PARAMETERS.contains(what));
        let file = if smoothing {
            study.source.clone().unwrap_or_default()
        } else {
            inputs.poses.clone()
        };
        in_file(&file)(e)
    })?;
    write_kinematics_csv(&inputs.out, &report)?;
    print_report(&report, inputs.json, format_kinematics)
}

/// The study, pose table and landmarks (`--landmarks`, else the study's landmark file, else
/// suggested from the CT labels) that `kinematics` and `multict` start from.
pub(crate) fn pair_inputs(args: &PairArgs) -> anyhow::Result<(Study, PoseTable, LandmarkSet)> {
    let study = open_study(&args.study)?;
    let table = read_pose_csv(&args.poses)?;
    let mut set = match args.landmarks.as_deref().or(study.landmarks.as_deref()) {
        Some(p) => read_landmarks(p)?,
        None => study_landmarks(&study, Side::Right)?,
    };
    set.roles.extend(given_roles(&study)?);
    Ok((study, table, set))
}

/// A report error as a [`LoadError`] naming `file`, the input it came from.
pub fn in_file(file: &Path) -> impl Fn(KinematicsError) -> LoadError + '_ {
    move |e| LoadError::format(file, e.to_string())
}

/// Human-readable summary of a report: pair, frames, point, ranges and events.
pub fn format_kinematics(report: &KinematicsReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} relative to {}: {} frames; anatomical frames: {} / {}",
        report.pair.moving,
        report.pair.reference,
        report.frames,
        report.moving_frame,
        report.reference_frame
    );
    for (k, name) in VALUE_COLUMNS[..3].iter().enumerate() {
        let (lo, hi) = report
            .rows
            .iter()
            .map(|r| r.values()[k])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        let _ = writeln!(out, "  {name:<13} {lo:8.2} .. {hi:8.2}");
    }
    let _ = match report.point_source {
        Some(source) => writeln!(out, "  point {} ({source})", report.point),
        None => writeln!(out, "  point {} (the moving frame's origin)", report.point),
    };
    if report.poses_smoothed {
        let _ = writeln!(out, "  from the smoothed poses (biplane smooth)");
    }
    out.push_str(&format_events(&report.events));
    out
}
