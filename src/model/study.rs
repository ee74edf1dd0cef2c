//! [`Study`]: everything one biplane trial is made of, in one set of coordinates: the CT (or
//! one sub-volume per bone), bone labels, and the views (camera, time offset, frames).

use std::path::PathBuf;

use super::{BoneLabels, Camera, Volume, XraySequence};

/// Where a bone's voxels come from.
#[derive(Debug, Clone, PartialEq)]
pub enum BoneData {
    /// The voxels of the study CT that carry this label in [`Study::labels`].
    Label(u16),
    /// A volume of its own (e.g. an Autoscoper cropped bone model), in the CT frame.
    Volume(Volume),
}

/// One bone to track.
#[derive(Debug, Clone, PartialEq)]
pub struct Bone {
    /// Name, unique in the study (e.g. "radius").
    pub name: String,
    /// Its voxels.
    pub data: BoneData,
}

/// One X-ray view.
#[derive(Debug)]
pub struct View {
    /// Name, unique in the study (e.g. "AP", "LAT", "cam01").
    pub name: String,
    /// Its calibration in the lab frame.
    pub camera: Camera,
    /// Exposure time of frame 0 relative to the study clock (s); frame `n` is exposed at
    /// `n / frame_rate_hz + time_offset_s`.
    pub time_offset_s: f64,
    /// The frames.
    pub images: XraySequence,
}

/// A loaded biplane study.
#[derive(Debug)]
pub struct Study {
    /// Display name.
    pub name: String,
    /// Acquisition rate of each view (frames per second).
    pub frame_rate_hz: f64,
    /// The CT, when the study has one (a study made of per-bone volumes may not).
    pub ct: Option<Volume>,
    /// Bone labels on the CT grid, when the bones are given as labels.
    pub labels: Option<BoneLabels>,
    /// The bones.
    pub bones: Vec<Bone>,
    /// The views: two for a biplane study, more for a multi-plane one (the loaders refuse
    /// fewer than two).
    pub views: Vec<View>,
    /// The file the study was read from, if any.
    pub source: Option<PathBuf>,
    /// The study's landmark file (absolute), when its study file names one.
    pub landmarks: Option<PathBuf>,
}

impl Study {
    /// Number of frames every view has. The loaders refuse views with different counts
    /// ([`crate::io::frames::check_views_pair`]); for a study built in memory that breaks
    /// this, the smallest view's count.
    pub fn frame_count(&self) -> usize {
        self.views.iter().map(|v| v.images.len()).min().unwrap_or(0)
    }

    /// Exposure time (s) of frame `frame` in view `view`.
    pub fn frame_time_s(&self, view: usize, frame: usize) -> f64 {
        frame as f64 / self.frame_rate_hz + self.views.get(view).map_or(0.0, |v| v.time_offset_s)
    }

    /// The bone called `name`.
    pub fn bone(&self, name: &str) -> Option<&Bone> {
        self.bones.iter().find(|b| b.name == name)
    }

    /// The view called `name` (case-insensitive).
    pub fn view(&self, name: &str) -> Option<&View> {
        self.views
            .iter()
            .find(|v| v.name.eq_ignore_ascii_case(name))
    }
}
