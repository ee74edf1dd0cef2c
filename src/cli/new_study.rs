//! `biplane new-study`: assembles a `study.json` from a CT (or bone volumes), optional labels,
//! two image folders and two calibrations through [`crate::io::study_assembly`], writes it and
//! reports what it holds.

use std::path::{Path, PathBuf};

use crate::error::LoadError;
use crate::io::study_assembly::{StudyParts, ViewParts, check_images, create_study};

use super::args::NewStudy;
use super::print_report;

/// What `biplane new-study` wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NewStudyReport {
    /// The study file written.
    pub study_file: PathBuf,
    /// The study's name.
    pub name: String,
    /// Bone names, in study order.
    pub bones: Vec<String>,
    /// The names (study, bones) taken from file or folder names, which may say more than the
    /// user wants published: they are shown so that they can be changed.
    pub names_from_paths: Vec<String>,
    /// Frames per view.
    pub frames: usize,
    /// Frame size `(width, height)` of each view (px).
    pub image_px: Vec<(u32, u32)>,
}

/// Builds the AP/LAT parts of a two-view study (`images` and `calibration` per view, in order).
pub fn biplane_views(ap: (&Path, &Path), lat: (&Path, &Path), lat_offset_s: f64) -> Vec<ViewParts> {
    [("AP", ap, 0.0), ("LAT", lat, lat_offset_s)]
        .into_iter()
        .map(|(name, (images, calibration), time_offset_s)| ViewParts {
            name: name.to_string(),
            images: images.to_path_buf(),
            calibration: calibration.to_path_buf(),
            time_offset_s,
        })
        .collect()
}

/// Assembles and writes the study at `out`; errors name the part that does not fit.
pub fn new_study(parts: &StudyParts, out: &Path) -> Result<NewStudyReport, LoadError> {
    let file = create_study(parts, out)?;
    let image_px = parts
        .views
        .iter()
        .map(|v| check_images(&v.images).map(|s| s.size))
        .collect::<Result<_, _>>()?;
    let frames = check_images(&parts.views[0].images)?.frames;
    let mut bones: Vec<String> = file
        .labels
        .iter()
        .flat_map(|l| l.bones.keys().cloned())
        .collect();
    bones.extend(file.bone_volumes.iter().map(|b| b.name.clone()));
    let from_out = out.file_stem().is_some_and(|s| *s == *file.name);
    let names_from_paths = from_out
        .then(|| file.name.clone())
        .into_iter()
        .chain(file.bone_volumes.iter().map(|b| b.name.clone()))
        .collect();
    Ok(NewStudyReport {
        study_file: out.to_path_buf(),
        name: file.name,
        bones,
        names_from_paths,
        frames,
        image_px,
    })
}

/// The report as text.
pub fn format_new_study(r: &NewStudyReport) -> String {
    let sizes: Vec<String> = r.image_px.iter().map(|(w, h)| format!("{w}x{h}")).collect();
    let mut text = format!(
        "{}: study {:?}; bones {}; {} frames per view of {} px\n",
        r.study_file.display(),
        r.name,
        r.bones.join(", "),
        r.frames,
        sizes.join(" and ")
    );
    if !r.names_from_paths.is_empty() {
        let names: Vec<String> = r
            .names_from_paths
            .iter()
            .map(|n| format!("{n:?}"))
            .collect();
        text.push_str(&format!(
            "named after files or folders: {} (rename the study with --name, a bone by \
             renaming its volume file, labelled bones with --bones)\n",
            names.join(", ")
        ));
    }
    text
}

/// Runs `biplane new-study`: writes the study and prints what it holds.
pub fn run(args: NewStudy) -> anyhow::Result<()> {
    let parts = StudyParts {
        name: args.name.unwrap_or_else(|| {
            args.out
                .file_stem()
                .map_or("new study".into(), |s| s.to_string_lossy().into_owned())
        }),
        frame_rate_hz: args.fps,
        ct: args.ct,
        spacing_mm: args.spacing,
        labels: args.labels,
        bone_labels: args.bones.unwrap_or_default(),
        bone_volumes: args.bone_volume,
        views: biplane_views(
            (&args.ap, &args.ap_calib),
            (&args.lat, &args.lat_calib),
            args.lat_offset,
        ),
    };
    let report = new_study(&parts, &args.out)?;
    print_report(&report, args.json, format_new_study)
}
