//! The cache of generated demo studies that the app and the benchmarks open by default.

use std::path::PathBuf;

use super::demo::mark_demo_folder;
use super::{DemoOptions, write_demo};
use crate::error::LoadError;

/// The file written last into a cached demo folder: its presence, holding
/// [`complete_text`], means the folder is complete and made by this generator.
const COMPLETE_MARKER: &str = ".complete";

/// The version of what [`write_demo`] writes: raise it whenever a demo's files change, so
/// that caches made by an older build are filmed again instead of served.
const GENERATOR_VERSION: u32 = 2;

/// What [`COMPLETE_MARKER`] holds.
fn complete_text() -> String {
    format!("complete, generator {GENERATOR_VERSION}\n")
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

/// The study file of the cached demo `options`, generating it first when the cache does not
/// hold a complete copy. `progress` gets a message and a fraction in [0, 1].
pub fn cached_demo(
    options: &DemoOptions,
    progress: &mut dyn FnMut(&str, f32),
) -> Result<PathBuf, LoadError> {
    let dir = cache_dir().join(cache_name(options));
    let study = dir.join("study.json");
    let marker = dir.join(COMPLETE_MARKER);
    let current = std::fs::read_to_string(&marker).is_ok_and(|text| text == complete_text());
    if current && study.is_file() {
        return Ok(study);
    }
    // The folder is the cache's own: what an interrupted generation left there is replaced.
    mark_demo_folder(&dir)?;
    let summary = write_demo(&dir, options, progress)?;
    crate::io::atomic::write_atomic(&marker, complete_text().as_bytes())?;
    Ok(summary.study_file)
}

/// The cache folder's name for `options`: the standard demo of seed 1 keeps the name it has
/// always had (`demo-phantom-rotation-small-seed1`); a variant or a shorter cut adds to it.
fn cache_name(options: &DemoOptions) -> String {
    let mut name = format!(
        "demo-{}-{}-seed{}",
        options.trial.name(),
        options.size.name(),
        options.seed
    );
    if options.variant != 0 {
        name.push_str(&format!("-variant{}", options.variant));
    }
    if let Some(factor) = options.only {
        name.push_str(&format!("-only-{}", factor.name()));
    }
    if options.frame_count() < options.size.frames(options.trial) {
        name.push_str(&format!("-frames{}", options.frame_count()));
    }
    name
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phantom::variant::Factor;
    use crate::phantom::{DemoSize, Trial};

    #[test]
    fn every_demo_has_its_own_cache_folder_and_the_standard_one_keeps_its_name() {
        let base = DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1);
        assert_eq!(cache_name(&base), "demo-phantom-rotation-small-seed1");
        let names = [
            cache_name(&base.variant(3)),
            cache_name(&base.first_frames(10)),
            cache_name(&base.variant(3).first_frames(10)),
            cache_name(&DemoOptions { seed: 2, ..base }),
            cache_name(&base.variant(3).only(Factor::Noise)),
        ];
        assert_eq!(
            names[2],
            "demo-phantom-rotation-small-seed1-variant3-frames10"
        );
        let mut unique = names.to_vec();
        unique.push(cache_name(&base));
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), 6);
        // Asking for more frames than the size has is the whole demo.
        assert_eq!(cache_name(&base.first_frames(1000)), cache_name(&base));
    }
}
