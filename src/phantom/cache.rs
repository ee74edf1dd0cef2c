//! The cache of generated demo studies that the app and the benchmarks open by default.

use std::path::PathBuf;

use super::demo::mark_demo_folder;
use super::{DemoSize, Trial, write_demo};
use crate::error::LoadError;

/// The file written last into a cached demo folder: its presence means the folder is complete.
const COMPLETE_MARKER: &str = ".complete";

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
