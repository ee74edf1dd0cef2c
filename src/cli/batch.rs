//! `biplane batch`: runs the tracking trials of a manifest several at a time
//! ([`crate::track::batch::run_batch`]), a line on stderr as each trial ends, then the
//! summary table on stdout; fails when any trial failed.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::AtomicBool;

use super::args::Batch;
use crate::drr::create_renderer;
use crate::io::paths::folder_of;
use crate::track::batch::{BatchPlan, BatchReport, TrialReport, TrialState, run_batch};
use crate::track::batch_manifest::Manifest;

/// Runs `biplane batch`.
pub fn run(args: Batch) -> anyhow::Result<()> {
    let manifest = Manifest::read(&args.manifest)?;
    let plan = BatchPlan::new(
        &manifest,
        args.jobs,
        args.trial,
        rayon::current_num_threads(),
    )?;
    let renderer = create_renderer(args.backend)?;
    let total = plan.trials.len();
    eprintln!(
        "{}: {total} trial(s), {} at a time on {} cores (threads per job: {})",
        manifest.path.display(),
        plan.threads.len(),
        plan.cores,
        plan.threads
            .iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    );
    let cancel = AtomicBool::new(false);
    let mut ended = 0;
    let report = run_batch(&manifest, &plan, renderer.as_ref(), &cancel, &mut |t| {
        ended += 1;
        eprintln!("[{ended}/{total}] {}", trial_line(&manifest.path, t));
        for note in &t.notes {
            eprintln!("    {note}");
        }
    })?;
    print!("{}", summary_table(&manifest.path, &report));
    let failures = report.failures();
    if !failures.is_empty() {
        let names: Vec<String> = failures
            .iter()
            .map(|t| trial_name(&manifest.path, t))
            .collect();
        anyhow::bail!(
            "{} of {total} trials failed: {}",
            failures.len(),
            names.join(", ")
        );
    }
    Ok(())
}

/// The trial's CSV, relative to the manifest's folder when inside it.
fn short_out(manifest: &Path, t: &TrialReport) -> String {
    let base = folder_of(manifest);
    t.out
        .strip_prefix(&base)
        .unwrap_or(&t.out)
        .display()
        .to_string()
}

/// `trials[k] (its CSV)`.
fn trial_name(manifest: &Path, t: &TrialReport) -> String {
    format!("trials[{}] ({})", t.index, short_out(manifest, t))
}

/// The status word of the table.
fn status(t: &TrialReport) -> &'static str {
    match (&t.state, t.failure()) {
        (TrialState::Error(_), _) => "error",
        (_, Some(_)) => "all failed",
        (TrialState::Tracked, None) => "tracked",
        (TrialState::Finished, None) => "finished earlier",
        (TrialState::Cancelled, None) => "cancelled",
        (TrialState::NotStarted, None) => "not started",
    }
}

/// `done/expected` bone-frames (`?` when the range is unknown).
fn bone_frames(t: &TrialReport) -> String {
    let expected = t.expected.map_or("?".into(), |n| n.to_string());
    format!("{}/{expected}", t.bone_frames)
}

/// The progress line of a trial that ended.
fn trial_line(manifest: &Path, t: &TrialReport) -> String {
    let name = trial_name(manifest, t);
    let counts = format!(
        "{} bone-frames ({} new, {} suspect, {} failed)",
        bone_frames(t),
        t.new,
        t.suspect,
        t.failed
    );
    match (&t.state, t.failure()) {
        (TrialState::Finished, None) => format!("{name}: finished earlier, skipped: {counts}"),
        (TrialState::NotStarted, _) => format!("{name}: not started"),
        (_, Some(why)) => format!("{name}: FAILED after {:.1} s: {why}", t.seconds),
        _ => format!(
            "{name}: {}: {counts} in {:.1} s on {} thread(s)",
            status(t),
            t.seconds,
            t.threads
        ),
    }
}

/// The table of every trial, the total, and each failed trial's reason.
fn summary_table(manifest: &Path, report: &BatchReport) -> String {
    let mut text = format!(
        "{:<12} {:<16} {:>11} {:>6} {:>7} {:>6} {:>8}  out\n",
        "trial", "status", "bone-frames", "new", "suspect", "failed", "seconds"
    );
    for t in &report.trials {
        let _ = writeln!(
            text,
            "{:<12} {:<16} {:>11} {:>6} {:>7} {:>6} {:>8.1}  {}",
            format!("trials[{}]", t.index),
            status(t),
            bone_frames(t),
            t.new,
            t.suspect,
            t.failed,
            t.seconds,
            short_out(manifest, t)
        );
    }
    let new = report.new_bone_frames();
    let _ = writeln!(
        text,
        "total: {} trial(s), {} failed; {new} bone-frames tracked in {:.1} s: {:.3} bone-frames/s",
        report.trials.len(),
        report.failures().len(),
        report.seconds,
        new as f64 / report.seconds.max(1e-9)
    );
    for t in report.failures() {
        if let Some(why) = t.failure() {
            let _ = writeln!(text, "{}: {why}", trial_name(manifest, t));
        }
    }
    text
}
