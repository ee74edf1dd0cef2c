//! `biplane bench capture`: the capture range of single-frame registration, or of the
//! first-pose search, on a demo study ([`crate::validation::capture`]), printed as a table or
//! JSON.

use std::fmt::Write as _;

use super::bench_args::{Capture, CaptureInit};
use super::init::parse_options;
use super::print_report;
use crate::validation::capture::{CaptureConfig, CaptureRow, CaptureStart, run_capture};

/// The capture curve as a text table (`start` says what the sizes are).
pub fn format_capture(rows: &[CaptureRow], start: &CaptureStart) -> String {
    let unit = match start {
        CaptureStart::Perturb => "deg/mm",
        CaptureStart::Assisted(_) => "px off",
        CaptureStart::Automatic(_) => "",
    };
    let mut out = format!(
        "{:>13} {:>6} {:>9} {:>11} {:>10} {:>9} {:>8}\n",
        "start", "trials", "captured", "median deg", "median mm", "s/trial", "evals"
    );
    for r in rows {
        let label = match start {
            CaptureStart::Automatic(_) => "automatic".to_string(),
            _ => format!("{:.1} {unit}", r.size),
        };
        let _ = writeln!(
            out,
            "{label:>13} {:>6} {:>8.0}% {:>11.3} {:>10.3} {:>9.2} {:>8}",
            r.trials,
            100.0 * r.captured as f64 / r.trials.max(1) as f64,
            r.median_deg,
            r.median_mm,
            r.seconds,
            r.evaluations
                .map_or_else(|| "-".to_string(), |e| format!("{e:.0}"))
        );
    }
    for r in rows.iter().filter(|r| !r.missed.is_empty()) {
        let list: Vec<String> = r
            .missed
            .iter()
            .map(|m| match &m.refused {
                Some(why) => format!("seed {} (refused: {why})", m.seed),
                None => format!("seed {} ({:.2} deg, {:.2} mm)", m.seed, m.deg, m.mm),
            })
            .collect();
        let at = match start {
            CaptureStart::Automatic(_) => String::new(),
            _ => format!(" at {:.1} {unit}", r.size),
        };
        let _ = writeln!(out, "missed{at}: {}", list.join(", "));
    }
    out
}

/// Runs `biplane bench capture`: trial counts on stderr, the table (or JSON) on stdout.
pub fn run(args: Capture) -> anyhow::Result<()> {
    let (renderer, settings, demo) = args.demo.setup()?;
    let options = || parse_options(args.options.as_deref());
    let (start, default_sizes) = match args.init {
        CaptureInit::Perturb => (CaptureStart::Perturb, vec![2.0, 4.0, 6.0, 8.0, 10.0]),
        CaptureInit::Assisted => (
            CaptureStart::Assisted(options()?),
            vec![0.0, 15.0, 30.0, 60.0],
        ),
        CaptureInit::Auto => (CaptureStart::Automatic(options()?), vec![0.0]),
    };
    if args.init == CaptureInit::Perturb && args.options.is_some() {
        anyhow::bail!("--options sets the first-pose search: give it with --init auto or assisted");
    }
    if args.init == CaptureInit::Auto && !args.sizes.is_empty() {
        anyhow::bail!("--sizes: the search from nothing (--init auto) has no size");
    }
    let config = CaptureConfig {
        demo,
        start,
        sizes: if args.sizes.is_empty() {
            default_sizes
        } else {
            args.sizes
        },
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
    print_report(&rows, args.demo.json, |r| format_capture(r, &config.start))
}
