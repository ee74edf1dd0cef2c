//! `biplane smooth STUDY --poses P.csv --out S.csv [--bones B] [--motion velocity|acceleration]
//! [--sd DEG,MM] [--truth T.csv [--frames A..B]] [--json]`: the uncertainty-weighted trajectory
//! smoother ([`crate::track::smooth`]) on a pose CSV, with a summary per bone as text or JSON,
//! and with `--truth` the raw and smoothed poses' errors against it
//! ([`crate::validation::smoothing`]).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use super::accuracy::parse_frames;
use super::args::Smooth;
use super::print_report;
use super::track::parse_bones;
use crate::io::pose_csv::read_pose_csv;
use crate::track::smooth::file::smooth_file;
use crate::track::smooth::{SmoothOptions, SmoothReport};
use crate::validation::smoothing::{BeforeAfter, before_after};

/// What `biplane smooth` prints: the smoother's report and, with `--truth`, the errors.
#[derive(Debug, Serialize)]
struct SmoothOutput {
    #[serde(flatten)]
    report: SmoothReport,
    #[serde(skip_serializing_if = "Option::is_none")]
    against_truth: Option<Vec<BeforeAfter>>,
}

/// Parses `--sd DEG,MM`: two positive numbers.
pub fn parse_sd(text: &str) -> Result<(f64, f64), String> {
    let bad = || format!("--sd {text:?}: expected DEG,MM, two positive numbers");
    let (a, b) = text.split_once(',').ok_or_else(bad)?;
    let deg: f64 = a.trim().parse().map_err(|_| bad())?;
    let mm: f64 = b.trim().parse().map_err(|_| bad())?;
    if !(deg > 0.0 && mm > 0.0 && deg.is_finite() && mm.is_finite()) {
        return Err(bad());
    }
    Ok((deg, mm))
}

/// Runs `biplane smooth`: writes the smoothed CSV and prints the summary.
pub fn run(args: Smooth) -> anyhow::Result<()> {
    let options = SmoothOptions {
        model: args.motion,
        noise: args.noise,
        fallback_sd: args
            .sd
            .as_deref()
            .map(parse_sd)
            .transpose()
            .map_err(anyhow::Error::msg)?,
    };
    let frames = parse_frames(args.frames.as_deref())?;
    let truth = args.truth.as_deref().map(read_pose_csv).transpose()?;
    let bones = args.bones.as_deref().map(parse_bones);
    let run = smooth_file(
        &args.study,
        &args.poses,
        &args.out,
        bones.as_deref(),
        &options,
    )?;
    let against_truth = truth.map(|truth| {
        let centroids: BTreeMap<String, _> = run
            .geometry
            .iter()
            .map(|(bone, g)| (bone.clone(), g.centroid_ct))
            .collect();
        before_after(&run.raw, &run.smoothed, &truth, &centroids, frames)
    });
    if !args.json {
        println!("{}", args.out.display());
    }
    let output = SmoothOutput {
        report: run.report,
        against_truth,
    };
    print_report(&output, args.json, |o| {
        let mut text = format_smooth(&o.report);
        if let Some(rows) = &o.against_truth {
            text.push_str(&format_before_after(rows));
        }
        text
    })
}

/// One block per bone: frames, the process SDs, the factors on the measured SDs, the relaxed
/// frames, the consistency and the largest change.
pub fn format_smooth(report: &SmoothReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "motion model: {:?}; measured SDs: {:?}",
        report.model, report.noise
    );
    for (bone, s) in &report.bones {
        let _ = writeln!(
            out,
            "{bone}: {} frames smoothed ({} measured, {} filled, {} keyframes held)",
            s.smoothed, s.measured, s.filled, s.fixed
        );
        let Some(q) = s.process_sd else {
            let _ = writeln!(out, "  left as measured: too few consecutive poses");
            continue;
        };
        let _ = writeln!(
            out,
            "  process SD per frame^n: turns {:.4} {:.4} {:.4} deg, shifts {:.4} {:.4} {:.4} mm",
            q[0], q[1], q[2], q[3], q[4], q[5]
        );
        let f = s.noise_sd_factor;
        let _ = writeln!(
            out,
            "  measured SDs times: turns {:.3} {:.3} {:.3}, shifts {:.3} {:.3} {:.3}",
            f[0], f[1], f[2], f[3], f[4], f[5]
        );
        let _ = writeln!(
            out,
            "  motion relaxed at frames {:?} (fast events kept)",
            s.relaxed_frames
        );
        let _ = writeln!(
            out,
            "  consistency (1 = the SDs fit): rotations {:.2}, translations {:.2}; largest \
             change {:.3} deg, {:.3} mm",
            s.consistency[0], s.consistency[1], s.largest_change[0], s.largest_change[1]
        );
    }
    out
}

/// The table of `--truth`: per bone the raw and smoothed MAE and worst frame.
fn format_before_after(rows: &[BeforeAfter]) -> String {
    let mut out = String::from(
        "against the truth: bone, frames, rotation MAE raw -> smoothed (deg), worst; \
         translation MAE (mm), worst\n",
    );
    for r in rows {
        let _ = writeln!(
            out,
            "  {:<8} {:4}  {:.3} -> {:.3} (worst {:.3} -> {:.3})  {:.3} -> {:.3} (worst {:.3} -> {:.3})",
            r.bone,
            r.frames,
            r.raw_mae[0],
            r.smoothed_mae[0],
            r.raw_worst[0],
            r.smoothed_worst[0],
            r.raw_mae[1],
            r.smoothed_mae[1],
            r.raw_worst[1],
            r.smoothed_worst[1]
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sd_needs_two_positive_numbers() {
        assert_eq!(parse_sd("0.3, 0.2"), Ok((0.3, 0.2)));
        for bad in ["0.3", "0,0.2", "a,1", "1,-1", "1,inf"] {
            assert!(parse_sd(bad).is_err(), "{bad}");
        }
    }
}
