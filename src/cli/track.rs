//! `biplane track`: tracks bones of a study frame by frame ([`crate::track::run::run_track`])
//! with a progress bar on stderr, and prints the summary.

use std::sync::atomic::AtomicBool;

use super::args::Track;
use super::progress::ProgressBar;
use crate::track::run::{Init, TrackArgs, run_track};

/// Parses a comma-separated bone list.
pub fn parse_bones(text: &str) -> Vec<String> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect()
}

/// Runs `biplane track`: tracks with a progress bar on stderr, prints the summary, and fails
/// when every bone-frame failed.
pub fn run(args: Track) -> anyhow::Result<()> {
    let (renderer, settings, preprocess) = args.engine.setup(&args.study)?;
    let track_args = TrackArgs {
        study: args.study,
        bones: parse_bones(&args.bones),
        from: args.from,
        to: args.to,
        init: Init::parse(&args.init).map_err(anyhow::Error::msg)?,
        seed: args.seed,
        out: args.out,
        resume: args.resume,
        force: args.force,
        preprocess,
    };
    let cancel = AtomicBool::new(false);
    let mut bar = ProgressBar::default();
    let summary = run_track(
        &track_args,
        &settings,
        renderer.as_ref(),
        &cancel,
        &mut |e| bar.update(e),
        &mut |note| eprintln!("{note}"),
    )?;
    eprintln!();
    println!(
        "{}: {} bone-frames ({} suspect, {} failed), {:.2} s per bone-frame on {}",
        track_args.out.display(),
        summary.done,
        summary.suspect,
        summary.failed,
        summary.seconds_per_bone_frame,
        renderer.description()
    );
    if summary.done > 0 && summary.failed == summary.done {
        anyhow::bail!(
            "every one of the {} bone-frames failed: check the start poses (--init) \
             and --settings",
            summary.done
        );
    }
    Ok(())
}
