//! `biplane demo`: writes a demo study (simulated arm phantom) to a folder, and the cache of
//! generated demo studies the app and the benchmarks open by default.

use std::path::{Path, PathBuf};

use crate::error::LoadError;
use crate::phantom::demo::mark_demo_folder;
use crate::phantom::{DemoSize, DemoSummary, Trial, write_demo};

/// The file written last into a cached demo folder: its presence means the folder is complete.
const COMPLETE_MARKER: &str = ".complete";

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

/// The folder that caches generated demo studies: `$BIPLANE_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/biplane`, else `~/.cache/biplane`, else the system temp folder.
pub fn cache_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("BIPLANE_CACHE_DIR") {
        return PathBuf::from(dir);
    }
    if let Some(dir) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(dir).join("biplane");
    }
    if let Some(home) = std::env::var_os("HOME") {
        return PathBuf::from(home).join(".cache").join("biplane");
    }
    std::env::temp_dir().join("biplane")
}

/// The study file of the cached demo (`trial`, `size`, seed 1), generating it first when the
/// cache does not hold a complete copy. `progress` gets a message and a fraction in [0, 1].
pub fn cached_demo(
    trial: Trial,
    size: DemoSize,
    progress: &mut dyn FnMut(&str, f32),
) -> Result<PathBuf, LoadError> {
    let dir = cache_dir().join(format!("demo-{}-{}-seed1", trial.name(), size.name()));
    let study = dir.join("study.json");
    if dir.join(COMPLETE_MARKER).is_file() && study.is_file() {
        return Ok(study);
    }
    // The folder is the cache's own: what an interrupted generation left there is replaced.
    mark_demo_folder(&dir)?;
    let summary = write_demo(&dir, trial, size, 1, progress)?;
    crate::io::atomic::write_atomic(&dir.join(COMPLETE_MARKER), b"complete\n")?;
    Ok(summary.study_file)
}
