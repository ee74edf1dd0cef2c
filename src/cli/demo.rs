//! `biplane demo`: writes a demo study (simulated arm phantom) to a folder.

use crate::phantom::variant::Factor;
use crate::phantom::{DemoOptions, DemoSize, Trial, write_demo};

use anyhow::Context as _;

use super::args::Demo;

/// Runs `biplane demo`: writes the demo study and prints where, its size and the time taken.
pub fn run(args: Demo) -> anyhow::Result<()> {
    let trial = Trial::from_name(&args.trial)
        .context("--trial must be phantom-rotation or plri-dislocation")?;
    let size = DemoSize::from_name(&args.size).context("--size must be small or full")?;
    let mut options = DemoOptions::new(trial, size, args.seed).variant(args.variant);
    if let Some(n) = args.frames {
        anyhow::ensure!(n > 0, "--frames must be at least 1");
        options = options.first_frames(n);
    }
    if let Some(name) = &args.only {
        options = options.only(parse_factor(name)?);
    }
    let mut last = -1.0f32;
    let s = write_demo(&args.out, &options, &mut |msg, fraction| {
        // Print at most every 5 % so that a 125-frame study does not flood the terminal.
        if fraction - last >= 0.05 || fraction >= 1.0 {
            eprintln!("{:3.0}% {msg}", fraction * 100.0);
            last = fraction;
        }
    })?;
    println!(
        "{} ({} frames of {}, {:.1} s)",
        s.study_file.display(),
        s.frames,
        s.image_size_text(),
        s.seconds
    );
    Ok(())
}

/// The factor group `--only NAME` names, or an error listing the names.
pub fn parse_factor(name: &str) -> anyhow::Result<Factor> {
    Factor::from_name(name).with_context(|| {
        format!(
            "--only {name}: not a factor group; use one of {}",
            Factor::ALL.map(Factor::name).join(", ")
        )
    })
}
