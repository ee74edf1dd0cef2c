//! `biplane bench capture`: the capture range of single-frame registration on a demo study
//! ([`crate::validation::capture`]), printed as a table or JSON.

use std::fmt::Write as _;

use super::bench_args::Capture;
use super::print_report;
use crate::validation::capture::{CaptureConfig, CaptureRow, run_capture};

/// The capture curve as a text table.
pub fn format_capture(rows: &[CaptureRow]) -> String {
    let mut out = format!(
        "{:>10} {:>7} {:>9} {:>11} {:>10} {:>9} {:>8}\n",
        "start off", "trials", "captured", "median deg", "median mm", "s/trial", "evals"
    );
    for r in rows {
        let _ = writeln!(
            out,
            "{:>5.1} deg/mm {:>3} {:>8.0}% {:>11.3} {:>10.3} {:>9.2} {:>8.0}",
            r.size,
            r.trials,
            100.0 * r.captured as f64 / r.trials.max(1) as f64,
            r.median_deg,
            r.median_mm,
            r.seconds,
            r.evaluations
        );
    }
    for r in rows.iter().filter(|r| !r.missed.is_empty()) {
        let list: Vec<String> = r
            .missed
            .iter()
            .map(|m| format!("seed {} ({:.2} deg, {:.2} mm)", m.seed, m.deg, m.mm))
            .collect();
        let _ = writeln!(out, "missed at {:.1} deg/mm: {}", r.size, list.join(", "));
    }
    out
}

/// Runs `biplane bench capture`: trial counts on stderr, the table (or JSON) on stdout.
pub fn run(args: Capture) -> anyhow::Result<()> {
    let (renderer, settings, demo) = args.demo.setup()?;
    let config = CaptureConfig {
        demo,
        sizes: args.sizes,
        seeds: if args.seeds.is_empty() {
            (1..=args.trials).collect()
        } else {
            args.seeds
        },
    };
    let rows = run_capture(
        &args.demo.study,
        &config,
        &settings,
        renderer.as_ref(),
        &mut |done, total| eprint!("\rtrial {done}/{total}"),
    )?;
    eprintln!();
    print_report(&rows, args.demo.json, |r| format_capture(r))
}
