//! `biplane calibrate --object OBJ.csv --points VIEW.csv (--image FRAME | --size WxH) --out
//! cam.txt`: one view's camera from a calibration object ([`crate::calibrate`]), its per-point
//! residuals, outliers, RMS and source printed as text or JSON; and `biplane bench calibrate`,
//! the synthetic proof ([`crate::calibrate::proof`]) as a table.

use std::fmt::Write as _;

use anyhow::bail;

use super::args::Calibrate;
use super::bench_args::BenchCalibrate;
use super::print_report;
use crate::calibrate::proof::{ProofReport, ProofSettings, Spread, run_proof};
use crate::calibrate::{
    CalibrateJob, CalibrateSettings, CalibrationReport, CameraFileFormat, image_size,
    run_calibration,
};

/// The report as text: the residual table (outliers marked), the RMS, the camera.
pub fn format_calibration(r: &CalibrationReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<16} {:>10} {:>10} {:>10} {:>10} {:>9}",
        "marker", "u", "v", "fit u", "fit v", "resid px"
    );
    for p in &r.residuals {
        let _ = writeln!(
            out,
            "{:<16} {:>10.2} {:>10.2} {:>10.2} {:>10.2} {:>9.3}{}",
            p.name,
            p.observed_px[0],
            p.observed_px[1],
            p.predicted_px[0],
            p.predicted_px[1],
            p.residual_px,
            if p.outlier { "  OUTLIER" } else { "" }
        );
    }
    let s = r.source_mm;
    let _ = writeln!(
        out,
        "rms {:.3} px over {} points; robust sigma {:.3} px, outlier above {:.3} px: {} flagged ({})",
        r.rms_px,
        r.used,
        r.robust_sigma_px,
        r.outlier_threshold_px,
        r.outliers,
        if r.outliers_dropped {
            "left out of the fit"
        } else {
            "kept in the fit"
        }
    );
    let _ = writeln!(
        out,
        "source ({:.2}, {:.2}, {:.2}) mm, axis ({:.4}, {:.4}, {:.4}), focal ({:.1}, {:.1}) px, principal point ({:.1}, {:.1}) px, {}x{} px",
        s[0],
        s[1],
        s[2],
        r.axis[0],
        r.axis[1],
        r.axis[2],
        r.focal_px[0],
        r.focal_px[1],
        r.principal_point_px[0],
        r.principal_point_px[1],
        r.image_size[0],
        r.image_size[1]
    );
    if let Some(path) = &r.saved {
        let _ = writeln!(out, "saved {}", path.display());
    }
    out
}

/// Runs `biplane calibrate`.
pub fn run(args: Calibrate) -> anyhow::Result<()> {
    let image_size = match (&args.image, args.size) {
        (Some(image), None) => image_size(image)?,
        (None, Some(size)) => size,
        (Some(image), Some(size)) => {
            let found = image_size(image)?;
            if found != size {
                bail!(
                    "--size {}x{} disagrees with {} ({}x{})",
                    size.0,
                    size.1,
                    image.display(),
                    found.0,
                    found.1
                );
            }
            size
        }
        (None, None) => bail!("give the image size: --image FRAME or --size WxH"),
    };
    let format = match (args.format, &args.out) {
        (Some(f), _) => f,
        (None, Some(out)) => CameraFileFormat::for_path(out),
        (None, None) => CameraFileFormat::Mayacam2,
    };
    let job = CalibrateJob {
        object: args.object,
        view: args.points,
        image_size,
        out: args.out,
        format,
        allow_unseen: args.allow_unseen,
        settings: CalibrateSettings {
            drop_outliers: !args.keep_outliers,
            ..Default::default()
        },
    };
    let report = run_calibration(&job)?;
    print_report(&report, args.json, format_calibration)
}

/// The proof as a table: per view, median / 90th percentile of each figure.
pub fn format_proof(r: &ProofReport) -> String {
    let s = &r.settings;
    let mut out = format!(
        "{} draws per view, click noise {} px per axis (2D RMS {:.3} px), {}^3 markers in a {} mm cube, {} held out\n",
        s.draws,
        s.noise_px,
        s.noise_px * std::f64::consts::SQRT_2,
        s.markers_per_side,
        s.cube_mm,
        s.held_out
    );
    let _ = writeln!(
        out,
        "{:<5} {:>7} {:>18} {:>18} {:>18} {:>18} {:>9}",
        "view",
        "markers",
        "held-out RMS px",
        "source err mm",
        "  depth part mm",
        "residual RMS px",
        "goals"
    );
    let met = |ok: bool| if ok { "met" } else { "NOT" };
    let cell = |x: &Spread| format!("{:.3} / {:.3}", x.median, x.p90);
    for v in &r.views {
        let _ = writeln!(
            out,
            "{:<5} {:>7} {:>18} {:>18} {:>18} {:>18} {:>13}",
            v.view,
            v.markers,
            cell(&v.held_out_rms_px),
            cell(&v.source_error_mm),
            cell(&v.source_depth_mm),
            cell(&v.residual_rms_px),
            format!("{} / {}", met(v.goals_met_median), met(v.goals_met_p90))
        );
    }
    let g = &r.goals;
    let _ = writeln!(
        out,
        "cells: median / 90th percentile (nearest rank); goals, all three on the median / on the 90th percentile: held-out < {} px, source < {} mm, residual < {} px",
        g.held_out_rms_px, g.source_error_mm, g.residual_rms_px
    );
    out
}

/// Runs `biplane bench calibrate`.
pub fn run_bench(args: BenchCalibrate) -> anyhow::Result<()> {
    if args.draws == 0 || !(args.noise_px.is_finite() && args.noise_px >= 0.0) {
        bail!("--draws must be at least 1 and --noise-px a number >= 0");
    }
    let report = run_proof(&ProofSettings {
        draws: args.draws,
        noise_px: args.noise_px,
        seed: args.seed,
        ..Default::default()
    })?;
    print_report(&report, args.json, format_proof)
}
