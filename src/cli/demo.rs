//! `biplane demo`: writes a demo study (simulated arm phantom) to a folder.

use crate::phantom::demo::run_demo;
use crate::phantom::{DemoSize, Trial};

use anyhow::Context as _;

use super::args::Demo;

/// Runs `biplane demo`: writes the demo study and prints where, its size and the time taken.
pub fn run(args: Demo) -> anyhow::Result<()> {
    let trial = Trial::from_name(&args.trial)
        .context("--trial must be phantom-rotation or plri-dislocation")?;
    let size = DemoSize::from_name(&args.size).context("--size must be small or full")?;
    let s = run_demo(&args.out, trial, size, args.seed)?;
    println!(
        "{} ({} frames of {} px, {:.1} s)",
        s.study_file.display(),
        s.frames,
        s.image_px,
        s.seconds
    );
    Ok(())
}
