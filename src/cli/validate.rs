//! `biplane validate --poses A.csv --truth B.csv`: the bone-by-bone accuracy of one pose
//! file against another in CT axes ([`crate::validation::ct_axes`]), printed as a table or
//! JSON.

use std::fmt::Write as _;

use super::args::Validate;
use super::print_report;
use crate::validation::ct_axes::{DOF_NAMES, ValidateReport, validate};

/// The report as a table: per bone, one row per DOF and the totals, MAE +- SD and RMSE.
pub fn format_validate(report: &ValidateReport) -> String {
    let mut out = String::new();
    for (name, b) in &report.bones {
        let _ = writeln!(out, "{name} ({} frames)", b.frames);
        let _ = writeln!(out, "  {:<18} {:>18} {:>9}", "DOF", "MAE +- SD", "RMSE");
        for n in DOF_NAMES {
            let s = b.per_dof[n];
            let _ = writeln!(
                out,
                "  {n:<18} {:>8.3} +- {:<7.3} {:>9.3}",
                s.mae, s.sd, s.rmse
            );
        }
        let _ = writeln!(
            out,
            "  {:<18} {:>8.3} +- {:<7.3} {:>9.3}   worst {:.3} at frame {}",
            "rotation (deg)",
            b.rotation_mae_deg,
            b.rotation_sd_deg,
            b.rotation_rmse_deg,
            b.worst_rotation.0,
            b.worst_rotation.1
        );
        let _ = writeln!(
            out,
            "  {:<18} {:>8.3} +- {:<7.3} {:>9.3}   worst {:.3} at frame {}",
            "translation (mm)",
            b.translation_mae_mm,
            b.translation_sd_mm,
            b.translation_rmse_mm,
            b.worst_translation.0,
            b.worst_translation.1
        );
        if let Some(u) = &b.uncertainty {
            let spearman = u.spearman.map_or_else(|| "-".into(), |r| format!("{r:.2}"));
            let _ = writeln!(
                out,
                "  uncertainty ({} frames): {:.0}% of DOF errors within 1 SD, {:.0}% within 2 SD; \
                 long axis: spearman {spearman}, median SD {:.2} deg; 68% of errors within \
                 {:.2} SD",
                u.frames,
                100.0 * u.coverage_1sd,
                100.0 * u.coverage_2sd,
                u.median_sd[0],
                u.z_68
            );
        }
    }
    out
}

/// Runs `biplane validate`: prints the accuracy table.
pub fn run(args: Validate) -> anyhow::Result<()> {
    let report = validate(&args.poses, &args.truth, args.study.as_deref())?;
    print_report(&report, args.json, format_validate)
}
