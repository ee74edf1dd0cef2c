//! Radiostereometric analysis of a study file, what `biplane rsa` runs. Bone layouts come
//! from the beads in the CT (or a bead CSV); the beads come from one of three sources
//! ([`RsaInput`]): detected in every frame of both views and identified, read from XMALab's
//! 2D marker tracks, or read from XMALab's 3D marker points. Pixels are then triangulated and
//! fitted per bone and frame by the same step ([`fit_tracks`], see [`crate::rsa`]); 3D points
//! go to the same per-bone fit without the triangulation ([`fit_lab_tracks`]). Writes a pose CSV with the
//! extra columns `fre_mm`, `beads`, `status` and `max_ray_mm`; frames where a bone has fewer
//! than three beads get no row (the report lists them with the reason).

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use crate::error::LoadError;
use crate::io::open::{Opened, open_path};
use crate::io::pose_csv::{PoseRecord, PoseTable, write_pose_csv};
use crate::io::xmalab_points::{XmaPixels, read_xmalab_points_files};
use crate::io::xmalab_points3d::read_xmalab_points3d_files;
use crate::model::Study;

use super::points::{BeadMarkers, fit_lab_tracks, lab_tracks_from_markers, tracks_from_markers};
use super::pose::BoneLayout;
use super::study::{
    bead_diameters_px, layouts_from_ct, observe_frames, read_layout_csv, study_cameras,
};
use super::{
    CtBeadSettings, RsaError, RsaPose, RsaSettings, RsaStatus, fit_tracks, identify_tracks,
};

/// The extra columns of the RSA pose CSV, after the matrix.
pub const RSA_COLUMNS: [&str; 4] = ["fre_mm", "beads", "status", "max_ray_mm"];

/// What `biplane rsa` was asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct RsaArgs {
    /// The study (`study.json` or Autoscoper `.cfg`).
    pub study: PathBuf,
    /// Bones to solve.
    pub bones: Vec<String>,
    /// Output pose CSV.
    pub out: PathBuf,
    /// Bead diameter (mm).
    pub bead_mm: f64,
    /// Bead CSV (`bead,bone,x_mm,y_mm,z_mm`, CT frame) instead of finding the beads in the CT.
    pub beads_ct: Option<PathBuf>,
    /// Frames `from..=to` (default all).
    pub from: usize,
    /// Last frame (inclusive).
    pub to: Option<usize>,
}

/// Where the beads' pixels come from.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum RsaInput {
    /// Detected in every frame of both views and identified by biplane.
    #[default]
    DetectBeads,
    /// Tracked and labelled markers from XMALab's 2D points export.
    Points2d(Points2dInput),
    /// Tracked and labelled markers' lab positions from XMALab's 3D points export.
    Points3d(Points3dInput),
}

/// XMALab 3D points as RSA input (`biplane rsa --points-3d`): in the world frame of XMALab's
/// calibration, which must be the study's cameras' (`docs/XMALAB.md`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Points3dInput {
    /// The files: one with every marker, or one per marker; row `f` is study frame `f`, or
    /// with XMALab's frame column, frame `N` is study frame `N - 1`.
    pub files: Vec<PathBuf>,
    /// Marker -> bone; markers not named may go to any bone without named markers.
    pub marker_bone: BTreeMap<String, String>,
}

/// XMALab 2D points as RSA input (`biplane rsa --points-2d`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Points2dInput {
    /// The files: one with every marker, or one per marker; row `f` is study frame `f`.
    pub files: Vec<PathBuf>,
    /// Marker -> bone; markers not named may go to any bone without named markers.
    pub marker_bone: BTreeMap<String, String>,
    /// How XMALab wrote the pixels (1-based, y up).
    pub pixels: XmaPixels,
}

/// A frame without a pose, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailedFrame {
    /// Frame (0-based, study numbering).
    pub frame: usize,
    /// Why no pose came.
    pub reason: String,
}

/// Per-bone summary of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoneSummary {
    /// Beads in the layout.
    pub layout_beads: usize,
    /// Frames with a pose.
    pub posed: usize,
    /// Frames flagged (missing beads or high FRE).
    pub flagged: usize,
    /// Frames without a pose.
    pub failed: usize,
    /// Mean FRE over the posed frames (mm).
    pub mean_fre_mm: f64,
    /// Largest ray distance of any bead used (mm).
    pub max_ray_mm: f64,
    /// The frames without a pose, with the reason.
    pub failures: Vec<FailedFrame>,
    /// With 2D or 3D points as input: per layout bead, the marker that is it (empty otherwise).
    pub markers: Vec<Option<String>>,
}

/// What `biplane rsa` did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RsaReport {
    /// The pose CSV written.
    pub out: PathBuf,
    /// Frames processed.
    pub frames: usize,
    /// Bead diameter in each view (px).
    pub bead_px: [f64; 2],
    /// Per bone.
    pub bones: BTreeMap<String, BoneSummary>,
    /// With 2D or 3D points as input: the markers given to no bead.
    pub unused_markers: Vec<String>,
    /// Whether the beads were triangulated from two rays (false from 3D points, whose
    /// `max_ray_mm` is NaN).
    pub rays: bool,
    /// Wall time (s).
    pub seconds: f64,
}

/// Runs RSA as `args` says on beads detected in the frames ([`run_rsa_from`] with
/// [`RsaInput::DetectBeads`]).
pub fn run_rsa(
    args: &RsaArgs,
    progress: &mut dyn FnMut(&str),
) -> Result<(RsaReport, Vec<RsaPose>), RsaError> {
    run_rsa_from(args, &RsaInput::DetectBeads, progress)
}

/// Runs RSA as `args` says with the beads' pixels from `input`, writes the pose CSV and
/// returns the report and every per-frame result. `progress` gets a line of text now and then.
pub fn run_rsa_from(
    args: &RsaArgs,
    input: &RsaInput,
    progress: &mut dyn FnMut(&str),
) -> Result<(RsaReport, Vec<RsaPose>), RsaError> {
    let start = Instant::now();
    if !(args.bead_mm.is_finite() && args.bead_mm > 0.0) {
        return Err(RsaError::Setup(format!(
            "bead diameter {} mm is not positive",
            args.bead_mm
        )));
    }
    let Opened::Study(study) = open_path(&args.study)? else {
        return Err(RsaError::Setup(format!(
            "{} is not a study (study.json or .cfg)",
            args.study.display()
        )));
    };
    let cams = study_cameras(&study)?;
    let layouts = match &args.beads_ct {
        Some(path) => read_layout_csv(path, &args.bones)?,
        None => {
            progress("finding the beads in the CT");
            let (layouts, all) = layouts_from_ct(&study, &args.bones, &CtBeadSettings::default())?;
            progress(&format!("{} beads in the CT", all.len()));
            layouts
        }
    };
    for l in &layouts {
        progress(&format!("{}: {} beads", l.bone, l.beads_ct.len()));
    }
    let count = study.frame_count();
    let last = args
        .to
        .unwrap_or(count.saturating_sub(1))
        .min(count.saturating_sub(1));
    if count == 0 || args.from > last {
        return Err(RsaError::Setup(format!(
            "frames {}..={last} are not in the study ({count} frames)",
            args.from
        )));
    }
    let bead_px = bead_diameters_px(cams, args.bead_mm)?;
    let settings = RsaSettings::default();
    let frames = args.from..last + 1;
    let frame_count = frames.len();
    let (mut results, markers) = solve_input(
        &study, frames, &layouts, input, bead_px, &settings, progress,
    )?;
    for r in &mut results {
        r.frame += args.from;
    }
    let table = PoseTable {
        extra_columns: RSA_COLUMNS.iter().map(|c| c.to_string()).collect(),
        rows: results
            .iter()
            .filter_map(|r| {
                Some(PoseRecord {
                    frame: r.frame,
                    time_s: r.time_s,
                    bone: r.bone.clone(),
                    pose: r.pose?,
                    extra: vec![
                        format!("{:.4}", r.fre_mm),
                        r.beads.to_string(),
                        r.status.as_str().to_string(),
                        format!("{:.4}", r.max_ray_distance_mm),
                    ],
                })
            })
            .collect(),
    };
    write_pose_csv(&args.out, &table)?;
    let bones = layouts
        .iter()
        .enumerate()
        .map(|(b, l)| {
            let mut summary = summarise(&results, &l.bone, l.beads_ct.len());
            summary.markers = markers.beads.get(b).cloned().unwrap_or_default();
            (l.bone.clone(), summary)
        })
        .collect();
    let report = RsaReport {
        out: args.out.clone(),
        frames: frame_count,
        bead_px,
        bones,
        unused_markers: markers.unused,
        rays: !matches!(input, RsaInput::Points3d(_)),
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok((report, results))
}

/// Which marker each bead took (per bone, per bead) and the markers left over.
#[derive(Default)]
struct MarkerUse {
    beads: BeadMarkers,
    unused: Vec<String>,
}

impl MarkerUse {
    /// How the markers called `names` were used: `beads`, and the markers of `names` that are
    /// no bead of `beads`.
    fn new(names: &[String], beads: BeadMarkers) -> Self {
        let unused = names
            .iter()
            .filter(|m| !beads.iter().flatten().any(|b| b.as_ref() == Some(*m)))
            .cloned()
            .collect();
        Self { beads, unused }
    }
}

/// The RSA results over `frames` (numbered from 0 at `frames.start`) from `input`: the beads
/// found, then fitted; the step of [`run_rsa_from`] between the layouts and the CSV.
fn solve_input(
    study: &Study,
    frames: Range<usize>,
    layouts: &[BoneLayout],
    input: &RsaInput,
    bead_px: [f64; 2],
    settings: &RsaSettings,
    progress: &mut dyn FnMut(&str),
) -> Result<(Vec<RsaPose>, MarkerUse), RsaError> {
    let cams = study_cameras(study)?;
    let count = study.frame_count();
    // Rows past the study's frames mean the points are not this study's.
    let check_rows = |files: &[PathBuf], end: usize, what: &str| -> Result<(), RsaError> {
        if end > count {
            let file = files.first().cloned().unwrap_or_default();
            return Err(LoadError::format(
                file,
                format!("{what} up to frame {end} (counting from 1), more than the study's {count} frames"),
            )
            .into());
        }
        Ok(())
    };
    match input {
        RsaInput::DetectBeads => {
            progress(&format!(
                "bead {:.2} / {:.2} px across in the two views",
                bead_px[0], bead_px[1]
            ));
            let observed = observe_frames(study, frames, bead_px, &mut |done, total| {
                progress(&format!("detected beads in frame {done} of {total}"))
            })?;
            let tracks = identify_tracks(cams, &observed, layouts, settings);
            Ok((
                fit_tracks(cams, &tracks, layouts, settings),
                MarkerUse::default(),
            ))
        }
        RsaInput::Points2d(points) => {
            let heights = [cams[0].height, cams[1].height];
            let table = read_xmalab_points_files(&points.files, &heights, points.pixels)?;
            check_rows(&points.files, table.frames(), "2D points")?;
            progress(&format!(
                "{} markers over {} frames from the 2D points",
                table.markers.len(),
                table.frames()
            ));
            let time_s = frames
                .clone()
                .map(|f| [study.frame_time_s(0, f), study.frame_time_s(1, f)])
                .collect();
            let (tracks, beads) = tracks_from_markers(
                cams,
                &table,
                frames,
                time_s,
                layouts,
                &points.marker_bone,
                settings,
            )?;
            Ok((
                fit_tracks(cams, &tracks, layouts, settings),
                MarkerUse::new(&table.markers, beads),
            ))
        }
        RsaInput::Points3d(points) => {
            let table = read_xmalab_points3d_files(&points.files)?;
            check_rows(&points.files, table.end_frame(), "3D points")?;
            progress(&format!(
                "{} markers over frames {}..={} from the 3D points{}",
                table.markers.len(),
                table.first_frame,
                table.end_frame() - 1,
                table.filter_hz.map_or(String::new(), |hz| format!(
                    " (filtered by XMALab at {hz} Hz)"
                ))
            ));
            let time_s = frames.clone().map(|f| study.frame_time_s(0, f)).collect();
            let (tracks, beads) = lab_tracks_from_markers(
                &table,
                frames,
                time_s,
                layouts,
                &points.marker_bone,
                settings,
            )?;
            Ok((
                fit_lab_tracks(&tracks, layouts, settings),
                MarkerUse::new(&table.markers, beads),
            ))
        }
    }
}

/// The summary of `bone` over `results`.
fn summarise(results: &[RsaPose], bone: &str, layout_beads: usize) -> BoneSummary {
    let mine: Vec<&RsaPose> = results.iter().filter(|r| r.bone == bone).collect();
    let posed: Vec<&&RsaPose> = mine.iter().filter(|r| r.pose.is_some()).collect();
    BoneSummary {
        layout_beads,
        posed: posed.len(),
        flagged: mine
            .iter()
            .filter(|r| matches!(r.status, RsaStatus::MissingBeads | RsaStatus::HighFre))
            .count(),
        failed: mine
            .iter()
            .filter(|r| r.status == RsaStatus::Failed)
            .count(),
        mean_fre_mm: posed.iter().map(|r| r.fre_mm).sum::<f64>() / posed.len().max(1) as f64,
        max_ray_mm: posed
            .iter()
            .map(|r| r.max_ray_distance_mm)
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max),
        failures: mine
            .iter()
            .filter(|r| r.pose.is_none())
            .map(|r| FailedFrame {
                frame: r.frame,
                reason: r.reason.clone().unwrap_or_default(),
            })
            .collect(),
        markers: Vec::new(),
    }
}
