//! `biplane demo`: writes a demo study (simulated arm phantom) to a folder.

use std::path::Path;

use crate::error::LoadError;
use crate::phantom::{DemoSize, DemoSummary, Trial, write_demo};

use anyhow::Context as _;

use super::args::Demo;

/// Writes the demo `trial` at `size` with `seed` into `out`, printing progress to stderr.
pub fn run_demo(
    out: &Path,
    trial: Trial,
    size: DemoSize,
    seed: u64,
) -> Result<DemoSummary, LoadError> {
    let mut last = -1.0f32;
    write_demo(out, trial, size, seed, &mut |msg, fraction| {
        // Print at most every 5 % so that a 125-frame study does not flood the terminal.
        if fraction - last >= 0.05 || fraction >= 1.0 {
            eprintln!("{:3.0}% {msg}", fraction * 100.0);
            last = fraction;
        }
    })
}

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
