//! `biplane multict STUDY --poses P.csv [--pair radius:humerus] [--point NAME] [--frames
//! 0,15,30,45,59] --out M.csv [--json]`: the simulated multiple-CT method on a tracked trial
//! ([`crate::kinematics::multict_report`]), written as a CSV and summarised as text or JSON;
//! `--json` gives `max_deviation_mm`, `events_tracked` and `events_multict` (each event with
//! `start_s`, `end_s`, `displacement_mm`, ...).

use super::args::Multict;
use super::kinematics::{in_file, pair_inputs};
use super::print_report;
use crate::kinematics::format_events;
use crate::kinematics::multict_report::{
    MultiCtOptions, MultiCtReport, multict, write_multict_csv,
};
use crate::kinematics::report::Pair;

/// Runs `biplane multict`: writes the CSV and prints the summary.
pub fn run(args: Multict) -> anyhow::Result<()> {
    let inputs = args.inputs;
    let (study, table, set) = pair_inputs(&inputs)?;
    let options = MultiCtOptions {
        pair: Pair::for_study(inputs.pair.as_deref(), &study, &set).map_err(anyhow::Error::msg)?,
        point: inputs.point,
        key_frames: args.frames,
        events: Default::default(),
    };
    let report = multict(&set, &table, &options).map_err(in_file(&inputs.poses))?;
    write_multict_csv(&inputs.out, &report)?;
    print_report(&report, inputs.json, format_multict)
}

/// Human-readable summary: key frames, the largest deviation and each method's events.
pub fn format_multict(report: &MultiCtReport) -> String {
    let mut out = format!(
        "{} relative to {}, point {}: key frames {:?}; largest deviation {:.1} mm at {:.2} s\n",
        report.pair.moving,
        report.pair.reference,
        report.point,
        report.key_frames,
        report.max_deviation_mm,
        report.max_deviation_s
    );
    out.push_str("tracked:\n");
    out.push_str(&format_events(&report.events_tracked));
    out.push_str("multiple CT:\n");
    out.push_str(&format_events(&report.events_multict));
    out
}
