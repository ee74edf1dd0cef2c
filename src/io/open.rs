//! Opens whatever path the user names on the command line: a study file, an Autoscoper trial,
//! a volume, an image folder, a video or a `.cine`, recognised by its name and content.

use std::path::Path;

use super::{autoscoper, cine, frames, image_sequence, study_file, video, volume};
use crate::error::LoadError;
use crate::model::xray::DEFAULT_CACHE_FRAMES;
use crate::model::{Study, Volume, XraySequence};

/// What a path turned out to be.
#[derive(Debug)]
pub enum Opened {
    /// A `study.json` or Autoscoper `.cfg`.
    Study(Box<Study>),
    /// A CT or bone volume (file or DICOM folder).
    Volume(Volume),
    /// A folder of X-ray images, a multi-frame DICOM, a video or a `.cine`.
    Frames(XraySequence),
}

/// Loads the study at `path`: an Autoscoper trial when the name ends in `.cfg` (any case),
/// else a `study.json`, so that every subcommand taking a study also takes a trial.
pub fn open_study(path: &Path) -> Result<Study, LoadError> {
    let cfg = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("cfg"));
    if cfg {
        autoscoper::load_autoscoper_cfg(path)
    } else {
        study_file::load_study(path)
    }
}

/// Opens `path`: `.json` -> study, `.cfg` -> Autoscoper trial, a folder with TIFF/PNG files ->
/// image sequence (a first image that does not read is that image's error), another folder ->
/// DICOM series, a video or `.cine` -> its frames, `.dcm` -> multi-frame X-ray if it has more
/// than one frame else a volume, other files -> volume by extension.
pub fn open_path(path: &Path) -> Result<Opened, LoadError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if name.ends_with(".json") || name.ends_with(".cfg") {
        return open_study(path).map(|s| Opened::Study(Box::new(s)));
    }
    if path.is_dir() {
        let images = image_sequence::list_images(path)?;
        if images.is_empty() {
            return volume::load_volume(path, None).map(Opened::Volume);
        }
        let folder = image_sequence::ImageFolder::from_files(path, images)?;
        return Ok(Opened::Frames(XraySequence::new(
            Box::new(folder),
            DEFAULT_CACHE_FRAMES,
        )));
    }
    if video::is_video_name(path) || cine::is_cine_name(path) {
        return frames::open_frames(path).map(Opened::Frames);
    }
    if name.ends_with(".dcm") {
        let seq = frames::open_frames(path)?;
        if seq.len() > 1 {
            return Ok(Opened::Frames(seq));
        }
    }
    volume::load_volume(path, None).map(Opened::Volume)
}
