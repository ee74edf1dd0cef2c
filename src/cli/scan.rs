//! `biplane bench scan`: the cost function of one demo frame cut along each degree of freedom
//! through the true pose ([`crate::validation::scan`]), printed as a table or JSON.

use std::fmt::Write as _;

use super::bench_args::Scan as ScanArgs;
use super::print_report;
use crate::validation::scan::{Scan, ScanConfig, run_scan};

/// The scan as a text table.
pub fn format_scan(scan: &Scan, step: f64) -> String {
    let rows = &scan.cuts;
    let views = rows.first().map_or(0, |r| r.rise_per_view.len());
    let mut out = format!("cost rise {step} deg or mm from the truth, and the fitted minimum\n");
    let _ = write!(out, "{:<10} {:>9}", "dof", "cost");
    for v in 0..views {
        let _ = write!(out, " {:>10}", format!("rise v{v}"));
    }
    let _ = writeln!(out, " {:>10} {:>10}", "rise", "min at");
    for r in rows {
        let _ = write!(out, "{:<10} {:>9.4}", r.dof, r.cost_at_truth);
        for v in &r.rise_per_view {
            let _ = write!(out, " {v:>10.5}");
        }
        let min = r
            .minimum_at
            .map_or_else(|| "none".to_string(), |m| format!("{m:+.3}"));
        let _ = writeln!(out, " {:>10.5} {min:>10}", r.rise);
    }
    let m = &scan.minimum;
    let start = if m.start_turn_deg == 0.0 {
        "the truth".to_string()
    } else {
        format!(
            "the truth turned {:+.3} deg about the long axis",
            m.start_turn_deg
        )
    };
    let _ = writeln!(
        out,
        "registered from {start} ({} evaluations): {:.3} deg ({:+.3} about the long axis), \
         {:.3} mm away; cost {:.5} there against {:.5} at the truth",
        m.evaluations,
        m.rotation_deg,
        m.long_axis_deg,
        m.translation_mm,
        m.cost_at_minimum,
        m.cost_at_truth
    );
    out
}

/// Runs `biplane bench scan`: prints the cuts and the nearest minimum.
pub fn run(args: ScanArgs) -> anyhow::Result<()> {
    let (renderer, settings, demo) = args.demo.setup()?;
    let config = ScanConfig {
        demo,
        step: args.step,
        level: args.level,
        start_turn_deg: args.start_turn,
    };
    let rows = run_scan(&args.demo.study, &config, &settings, renderer.as_ref())?;
    print_report(&rows, args.demo.json, |r| format_scan(r, args.step))
}
