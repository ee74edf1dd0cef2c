//! `biplane track`: tracks bones of a study frame by frame ([`crate::track::run::run_track`])
//! with a progress bar on stderr, and prints the summary; with `--smooth`, also the smoothed
//! poses ([`crate::track::smooth`]).

use std::path::Path;
use std::sync::atomic::AtomicBool;

use super::args::Track;
use super::init::default_start;
use super::progress::ProgressBar;
use super::smooth::format_smooth;
use crate::track::run::{Init, TrackArgs, run_track};
use crate::track::smooth::SmoothOptions;
use crate::track::smooth::file::{default_smoothed_path, smooth_file};

/// Parses a comma-separated bone list.
pub fn parse_bones(text: &str) -> Vec<String> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect()
}

/// Parses `--bones` of a command that defaults to every bone of the study: `None` or `all`
/// gives the empty list that means all of them; a list naming no bone is an error.
pub fn bone_selection(flag: &str, text: Option<&str>) -> anyhow::Result<Vec<String>> {
    match text.map(str::trim) {
        None | Some("all") => Ok(Vec::new()),
        Some(list) => {
            let bones = parse_bones(list);
            anyhow::ensure!(
                !bones.is_empty(),
                "{flag} {list:?}: names no bone (give NAME[,NAME...] or all)"
            );
            Ok(bones)
        }
    }
}

/// Runs `biplane track`: tracks with a progress bar on stderr, prints the summary, and fails
/// when every bone-frame failed.
pub fn run(args: Track) -> anyhow::Result<()> {
    let (renderer, settings, preprocess) = args.engine.setup(&args.study)?;
    let bones = bone_selection("--bones", args.bones.as_deref())?;
    let track_args = TrackArgs {
        study: args.study.clone(),
        bones: bones.clone(),
        from: args.from,
        to: args.to,
        init: match &args.init {
            Some(text) => Init::parse(text).map_err(anyhow::Error::msg)?,
            None => default_start(
                &args.study,
                &bones,
                args.from,
                &settings,
                preprocess,
                renderer.as_ref(),
                Some(&args.out),
            )?,
        },
        seed: args.seed,
        out: args.out.clone(),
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
    if let Some(path) = &args.smooth {
        smooth_tracked(&track_args, &summary.bones, path.as_deref())?;
    }
    if summary.done > 0 && summary.failed == summary.done {
        anyhow::bail!(
            "every one of the {} bone-frames failed: check the start poses (--init) \
             and --settings",
            summary.done
        );
    }
    Ok(())
}

/// `track --smooth`: smooths the tracked `bones` of `--out` into `path` (default
/// `P.smoothed.csv` beside it) and prints where and how.
fn smooth_tracked(
    track_args: &TrackArgs,
    bones: &[String],
    path: Option<&Path>,
) -> anyhow::Result<()> {
    let out = path.map_or_else(|| default_smoothed_path(&track_args.out), Path::to_path_buf);
    let report = smooth_file(
        &track_args.study,
        &track_args.out,
        &out,
        Some(bones),
        &SmoothOptions::default(),
    )?
    .report;
    println!("smoothed: {}", out.display());
    print!("{}", format_smooth(&report));
    Ok(())
}
