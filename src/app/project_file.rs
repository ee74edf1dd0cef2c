//! The app's project file (`"format": "biplane-project/1"`, JSON): everything needed to reopen
//! a session where it was (Autoscoper keeps these in separate files, #289, #210): the study
//! file (a path relative to the project file), the tracking results per bone and frame
//! (pose, cost, evaluations, time, status), the keyframes, the pre-processing settings, the
//! display settings of each view and bone, the current frame, the selected bone, the
//! landmarks and whether the smoothed trajectory is shown. Poses are stored as 16 row-major matrix entries (as in the pose CSV), never as
//! Euler angles, and every f64 is written in its shortest round-trip form and parsed exactly
//! (`serde_json`'s `float_roundtrip`), so a save and reload returns the same doubles. Unknown
//! keys, another format version and non-finite numbers are refused with an error naming the
//! file; writes are atomic ([`crate::io::atomic`]). Also the Autoscoper `.tra` export of a bone's
//! poses through [`crate::io::tra`], in Autoscoper's volume frame of the bone.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::overlay::OverlayMode;
use crate::error::LoadError;
use crate::io::atomic::write_atomic;
use crate::io::autoscoper_frame::VolumeFrame;
use crate::io::paths::{folder_of, normalised, relative_to};
use crate::io::tra::write_tra;
use crate::kinematics::LandmarkSet;
use crate::model::Pose;
use crate::track::preprocess::PreprocessOptions;
use crate::track::uncertainty::Uncertainty;
use crate::track::{Doubt, FrameResult, FrameStatus};

/// The value of the `format` key this version reads and writes.
pub const PROJECT_FORMAT: &str = "biplane-project/1";

/// Display settings of one view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewDisplay {
    /// Window width, in the X-ray's stored values (> 0).
    pub window: f64,
    /// Window centre (level), in the X-ray's stored values.
    pub level: f64,
    /// How the DRRs are drawn.
    pub overlay: OverlayMode,
    /// Opacity of the overlay, 0 (hidden) to 1.
    pub opacity: f64,
}

/// How the views share the window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewLayout {
    /// Views one above the other instead of side by side.
    pub stacked: bool,
    /// Share of the views' width (side by side) or height (stacked) given to the first view,
    /// 0.1 to 0.9.
    pub split: f64,
}

impl Default for ViewLayout {
    fn default() -> Self {
        Self {
            stacked: false,
            split: 0.5,
        }
    }
}

/// Display settings of one bone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoneDisplay {
    /// Whether its DRR and gizmo are shown.
    pub visible: bool,
    /// Overlay colour, sRGB 0-255.
    pub colour_rgb: [u8; 3],
    /// Locked bones ignore pose edits.
    pub locked: bool,
}

/// A project in memory. Poses are CT -> lab (mm), as everywhere.
#[derive(Debug, Clone, PartialEq)]
pub struct Project {
    /// The study file (as the app opens it: absolute, or relative to the working folder).
    /// Stored relative to the project file's folder.
    pub study: PathBuf,
    /// Tracking results per bone, in frame order, one per frame.
    pub tracking: BTreeMap<String, Vec<FrameResult>>,
    /// User-set poses per bone and frame (as [`crate::track::TrackJob::keyframes`]).
    pub keyframes: BTreeMap<String, BTreeMap<usize, Pose>>,
    /// X-ray pre-processing settings.
    pub preprocess: PreprocessOptions,
    /// Display settings per view name.
    pub views: BTreeMap<String, ViewDisplay>,
    /// How the views share the window (projects older than this field: side by side, halves).
    pub layout: ViewLayout,
    /// Display settings per bone name.
    pub bones: BTreeMap<String, BoneDisplay>,
    /// The frame shown (0-based).
    pub current_frame: usize,
    /// The bone selected, if any.
    pub selected_bone: Option<String>,
    /// Landmarks of the study's bones (CT frame), if any were picked or suggested.
    pub landmarks: Option<LandmarkSet>,
    /// A pose CSV shown beside the study's poses (RSA output, truth), if one was loaded.
    /// Stored relative to the project file's folder.
    pub comparison_poses: Option<PathBuf>,
    /// Whether the views and plots show the smoothed trajectory (the Tracking panel's toggle;
    /// the raw poses are what is stored either way).
    pub show_smoothed: bool,
}

impl Project {
    /// An empty project of the study at `study`.
    pub fn new(study: PathBuf) -> Self {
        Self {
            study,
            tracking: BTreeMap::new(),
            keyframes: BTreeMap::new(),
            preprocess: PreprocessOptions::default(),
            views: BTreeMap::new(),
            layout: ViewLayout::default(),
            bones: BTreeMap::new(),
            current_frame: 0,
            selected_bone: None,
            landmarks: None,
            comparison_poses: None,
            show_smoothed: false,
        }
    }

    /// The pose of `bone` in each of `frames` frames for export: the keyframe where the user
    /// set one, else the tracked pose unless that frame failed, else `None` (untracked).
    pub fn export_poses(&self, bone: &str, frames: usize) -> Vec<Option<Pose>> {
        let mut poses = vec![None; frames];
        for r in self.tracking.get(bone).into_iter().flatten() {
            if r.status != FrameStatus::Failed
                && let Some(p) = poses.get_mut(r.frame)
            {
                *p = Some(r.pose);
            }
        }
        for (&f, pose) in self.keyframes.get(bone).into_iter().flatten() {
            if let Some(p) = poses.get_mut(f) {
                *p = Some(*pose);
            }
        }
        poses
    }

    /// Writes [`Project::export_poses`] of `bone` as an Autoscoper `.tra` file at `path`,
    /// each pose moved into `frame`, Autoscoper's frame of the bone (atomically; NaN rows for
    /// untracked frames).
    pub fn export_tra(
        &self,
        bone: &str,
        frames: usize,
        frame: &VolumeFrame,
        path: &Path,
    ) -> Result<(), LoadError> {
        let poses: Vec<Option<Pose>> = self
            .export_poses(bone, frames)
            .iter()
            .map(|p| p.map(|p| frame.to_autoscoper(&p)))
            .collect();
        write_tra(path, &poses)
    }
}

/// One tracked frame as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FrameEntry {
    frame: usize,
    /// Row-major 4x4 CT -> lab (mm).
    pose: [f64; 16],
    /// `null` when the cost is not finite (a failed frame's NaN).
    cost: Option<f64>,
    evaluations: usize,
    ms: f64,
    status: FrameStatus,
    /// Why the tracker doubted it ([`Doubt`]'s text); absent in older projects.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
    /// Standard deviations of the six DOF ([`Uncertainty::sd`]); absent in older projects.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sd: Option<[f64; 6]>,
}

/// One keyframe as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct KeyframeEntry {
    frame: usize,
    /// Row-major 4x4 CT -> lab (mm).
    pose: [f64; 16],
}

/// The file's top level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProjectFile {
    format: String,
    study: PathBuf,
    #[serde(default)]
    tracking: BTreeMap<String, Vec<FrameEntry>>,
    #[serde(default)]
    keyframes: BTreeMap<String, Vec<KeyframeEntry>>,
    #[serde(default)]
    preprocess: PreprocessOptions,
    #[serde(default)]
    views: BTreeMap<String, ViewDisplay>,
    #[serde(default)]
    layout: ViewLayout,
    #[serde(default)]
    bones: BTreeMap<String, BoneDisplay>,
    #[serde(default)]
    current_frame: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    selected_bone: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    landmarks: Option<LandmarkSet>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    comparison_poses: Option<PathBuf>,
    #[serde(default)]
    show_smoothed: bool,
}

/// A stored pose, or an error naming the file, bone and frame.
fn pose_of(
    path: &Path,
    what: &str,
    bone: &str,
    frame: usize,
    m: &[f64; 16],
) -> Result<Pose, LoadError> {
    Pose::from_row_major(m)
        .map_err(|e| LoadError::format(path, format!("{what} of {bone} frame {frame}: {e}")))
}

/// Fails with a message naming `what` unless `v` is finite.
fn finite(path: &Path, what: impl FnOnce() -> String, v: f64) -> Result<(), LoadError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(LoadError::format(
            path,
            format!("{} is not finite ({v})", what()),
        ))
    }
}

/// Checks the view settings that their types cannot hold back: a positive finite window,
/// a finite level, an opacity in [0, 1].
fn check_views(path: &Path, views: &BTreeMap<String, ViewDisplay>) -> Result<(), LoadError> {
    for (name, v) in views {
        finite(path, || format!("view {name}: level"), v.level)?;
        if !(v.window.is_finite() && v.window > 0.0) {
            return Err(LoadError::format(
                path,
                format!("view {name}: window must be positive, found {}", v.window),
            ));
        }
        if !(0.0..=1.0).contains(&v.opacity) {
            return Err(LoadError::format(
                path,
                format!(
                    "view {name}: opacity must lie in [0, 1], found {}",
                    v.opacity
                ),
            ));
        }
    }
    Ok(())
}

/// Parses project JSON `text` read from `path` (named in errors; relative paths inside are
/// resolved against its folder).
pub fn parse_project(path: &Path, text: &str) -> Result<Project, LoadError> {
    let file: ProjectFile = serde_json::from_str(text)
        .map_err(|e| LoadError::format(path, format!("not a valid biplane project file: {e}")))?;
    if file.format != PROJECT_FORMAT {
        return Err(LoadError::format(
            path,
            format!(
                "format is {:?}; this version reads {PROJECT_FORMAT:?}",
                file.format
            ),
        ));
    }
    let mut tracking = BTreeMap::new();
    for (bone, entries) in file.tracking {
        let mut results = Vec::with_capacity(entries.len());
        for e in entries {
            if results
                .last()
                .is_some_and(|r: &FrameResult| r.frame >= e.frame)
            {
                return Err(LoadError::format(
                    path,
                    format!(
                        "tracking of {bone}: frame {} is out of order or repeated",
                        e.frame
                    ),
                ));
            }
            results.push(FrameResult {
                frame: e.frame,
                pose: pose_of(path, "tracked pose", &bone, e.frame, &e.pose)?,
                cost: e.cost.unwrap_or(f64::NAN),
                evaluations: e.evaluations,
                ms: e.ms,
                status: e.status,
                doubt: e.reason.as_deref().and_then(Doubt::parse),
                uncertainty: e.sd.map(|sd| Uncertainty { sd }),
            });
        }
        tracking.insert(bone, results);
    }
    let mut keyframes = BTreeMap::new();
    for (bone, entries) in file.keyframes {
        let mut poses = BTreeMap::new();
        for e in entries {
            let pose = pose_of(path, "keyframe", &bone, e.frame, &e.pose)?;
            if poses.insert(e.frame, pose).is_some() {
                return Err(LoadError::format(
                    path,
                    format!("keyframes of {bone}: frame {} is given twice", e.frame),
                ));
            }
        }
        keyframes.insert(bone, poses);
    }
    check_views(path, &file.views)?;
    if let Some(problem) = file.preprocess.filters.problem() {
        return Err(LoadError::format(path, format!("preprocess.{problem}")));
    }
    if !(0.1..=0.9).contains(&file.layout.split) {
        return Err(LoadError::format(
            path,
            format!(
                "layout.split must be between 0.1 and 0.9, found {}",
                file.layout.split
            ),
        ));
    }
    Ok(Project {
        study: normalised(&folder_of(path).join(&file.study)),
        tracking,
        keyframes,
        preprocess: file.preprocess,
        views: file.views,
        layout: file.layout,
        bones: file.bones,
        current_frame: file.current_frame,
        selected_bone: file.selected_bone,
        landmarks: file.landmarks,
        comparison_poses: file
            .comparison_poses
            .map(|p| normalised(&folder_of(path).join(p))),
        show_smoothed: file.show_smoothed,
    })
}

/// Reads the project file at `path`; its study path comes back resolved against the project
/// file's folder (absolute, `.` and `..` removed).
pub fn read_project(path: &Path) -> Result<Project, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::read(path, e))?;
    parse_project(path, &text)
}

/// Writes `project` to `path` as pretty JSON, atomically, with the study path relative to
/// the project file's folder. A non-finite cost is stored as `null` and reads back as NaN.
/// Refuses, naming `path` and leaving any old file as it was, what [`read_project`] would
/// refuse: non-finite poses, times or settings (JSON has no NaN), bad view settings.
pub fn write_project(path: &Path, project: &Project) -> Result<(), LoadError> {
    check_views(path, &project.views)?;
    let matrix = |what: &str, bone: &str, frame: usize, p: &Pose| {
        let m = p.to_row_major();
        match m.iter().all(|v| v.is_finite()) {
            true => Ok(m),
            false => Err(LoadError::format(
                path,
                format!("{what} of {bone} frame {frame} is not finite"),
            )),
        }
    };
    let mut tracking = BTreeMap::new();
    for (bone, results) in &project.tracking {
        let entries = results
            .iter()
            .map(|r| {
                Ok(FrameEntry {
                    frame: r.frame,
                    pose: matrix("tracked pose", bone, r.frame, &r.pose)?,
                    cost: r.cost.is_finite().then_some(r.cost),
                    evaluations: r.evaluations,
                    ms: r.ms,
                    status: r.status,
                    reason: r.doubt.map(|d| d.to_string()),
                    sd: r.uncertainty.map(|u| u.sd),
                })
            })
            .collect::<Result<_, LoadError>>()?;
        tracking.insert(bone.clone(), entries);
    }
    let mut keyframes = BTreeMap::new();
    for (bone, poses) in &project.keyframes {
        let entries = poses
            .iter()
            .map(|(&frame, p)| {
                Ok(KeyframeEntry {
                    frame,
                    pose: matrix("keyframe", bone, frame, p)?,
                })
            })
            .collect::<Result<_, LoadError>>()?;
        keyframes.insert(bone.clone(), entries);
    }
    let file = ProjectFile {
        format: PROJECT_FORMAT.into(),
        study: relative_to(&project.study, &folder_of(path)),
        tracking,
        keyframes,
        preprocess: project.preprocess,
        views: project.views.clone(),
        layout: project.layout,
        bones: project.bones.clone(),
        current_frame: project.current_frame,
        selected_bone: project.selected_bone.clone(),
        landmarks: project.landmarks.clone(),
        comparison_poses: project
            .comparison_poses
            .as_ref()
            .map(|p| relative_to(p, &folder_of(path))),
        show_smoothed: project.show_smoothed,
    };
    let text = serde_json::to_string_pretty(&file)
        .map_err(|e| LoadError::format(path, format!("cannot serialise the project: {e}")))?;
    // serde_json writes a NaN or infinity as null, which no f64 field reads back: parse the
    // text first so that a saved project always reopens.
    parse_project(path, &text)
        .map_err(|e| LoadError::format(path, format!("not written, it would not reopen: {e}")))?;
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::tra::read_tra;
    use crate::kinematics::landmarks::{RADIUS, RS};
    use glam::{DMat3, DVec3};

    /// A pose with awkward doubles: irrational-looking angles, a subnormal, a huge value and
    /// a negative zero, so that any rounding on the way shows.
    fn pose(k: f64) -> Pose {
        let r = DMat3::from_euler(
            glam::EulerRot::ZXY,
            0.1 + 0.2 * k,
            -1.0 / 3.0,
            2.0f64.sqrt(),
        );
        Pose::new(r, DVec3::new(5e-324 * k, -123.456_789_012_345_67 - k, -0.0)).unwrap()
    }

    fn project(dir: &Path) -> Project {
        let mut p = Project::new(dir.join("study").join("study.json"));
        let result = |frame, status, cost| FrameResult {
            frame,
            pose: pose(frame as f64),
            cost,
            evaluations: 1234 + frame,
            ms: 1.0 / 7.0,
            status,
            doubt: (status == FrameStatus::Suspect).then_some(Doubt::CostJump {
                cost: 0.5,
                typical: 0.25,
            }),
            uncertainty: (frame > 0).then_some(Uncertainty {
                sd: [1.0 / 3.0, 0.1 + 0.2, 2.0, 5e-324, 1e-3, 0.7],
            }),
        };
        p.tracking.insert(
            RADIUS.into(),
            vec![
                result(0, FrameStatus::Keyframe, 0.0),
                result(1, FrameStatus::Converged, 0.30000000000000004),
                result(2, FrameStatus::Failed, f64::NAN),
                result(4, FrameStatus::Suspect, 1e300),
            ],
        );
        p.keyframes.insert(
            RADIUS.into(),
            BTreeMap::from([(0, pose(9.0)), (3, pose(8.0))]),
        );
        p.preprocess.fov_shrink = 0.1 + 0.2;
        p.views.insert(
            "AP".into(),
            ViewDisplay {
                window: 4095.5,
                level: -0.1,
                overlay: OverlayMode::Checkerboard,
                opacity: 0.7,
            },
        );
        p.bones.insert(
            RADIUS.into(),
            BoneDisplay {
                visible: false,
                colour_rgb: [255, 128, 0],
                locked: true,
            },
        );
        p.current_frame = 3;
        p.selected_bone = Some(RADIUS.into());
        let mut set = LandmarkSet::default();
        set.pick(RADIUS, RS, DVec3::new(1.0 / 3.0, -2.5e-10, 1e10));
        p.landmarks = Some(set);
        p.comparison_poses = Some(dir.join("rsa").join("rsa.csv"));
        p.layout = ViewLayout {
            stacked: true,
            split: 0.3,
        };
        p.show_smoothed = true;
        p
    }

    #[test]
    fn round_trip_is_exact_and_the_study_path_relative() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("projects").join("arm.biplane.json");
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let p = project(dir.path());
        write_project(&path, &p).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(r#""study": "../study/study.json""#), "{text}");
        assert!(text.contains(r#""cost": null"#), "NaN cost stored as null");
        assert!(
            text.contains(r#""comparison_poses": "../rsa/rsa.csv""#),
            "{text}"
        );
        let mut back = read_project(&path).unwrap();
        assert!(back.tracking[RADIUS][2].cost.is_nan());
        let bits = |q: &Project| {
            q.tracking[RADIUS][0]
                .pose
                .translation
                .to_array()
                .map(f64::to_bits)
        };
        assert_eq!(bits(&back), bits(&p), "subnormal and -0.0 kept bit for bit");
        // NaN != NaN: compare the rest with that one cost set equal.
        let mut p = p;
        p.tracking.get_mut(RADIUS).unwrap()[2].cost = 0.0;
        back.tracking.get_mut(RADIUS).unwrap()[2].cost = 0.0;
        assert_eq!(back, p);
    }

    #[test]
    fn relative_study_path_is_resolved_against_the_project_folder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a").join("p.json");
        let text = format!(r#"{{"format": "{PROJECT_FORMAT}", "study": "../b/./study.json"}}"#);
        let p = parse_project(&path, &text).unwrap();
        assert_eq!(
            p.study,
            normalised(&dir.path().join("b").join("study.json"))
        );
        assert!(p.study.is_absolute() && p.tracking.is_empty());
        // A tracked frame of a project older than the reason and sd fields.
        let text = format!(
            r#"{{"format": "{PROJECT_FORMAT}", "study": "s.json", "tracking": {{"radius": [
                {{"frame": 2, "pose": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1], "cost": 0.5,
                  "evaluations": 3, "ms": 1.0, "status": "suspect"}}]}}}}"#
        );
        let r = parse_project(&path, &text).unwrap().tracking["radius"][0];
        assert_eq!((r.frame, r.doubt, r.uncertainty), (2, None, None));
        assert_eq!(
            p.comparison_poses, None,
            "a project without comparison poses loads"
        );
        assert_eq!(p.preprocess, PreprocessOptions::default());
        // Projects written before the layout was stored open side by side, halves.
        assert_eq!(p.layout, ViewLayout::default());
        assert!(!p.show_smoothed, "older projects show the raw trajectory");
        // An absolute study path is kept as it is, and one on the same root comes back.
        assert_eq!(
            relative_to(Path::new("/x/y/s.json"), Path::new("/x/z")),
            Path::new("../y/s.json")
        );
    }

    /// The error of parsing `text` as `bad.json` in a temporary folder.
    fn error_of(text: &str) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.json");
        std::fs::write(&path, text).unwrap();
        let e = read_project(&path).unwrap_err().to_string();
        assert!(e.contains("bad.json"), "names the file: {e}");
        e
    }

    #[test]
    fn bad_files_are_refused_naming_the_file() {
        let ok =
            |rest: &str| format!(r#"{{"format": "{PROJECT_FORMAT}", "study": "s.json"{rest}}}"#);
        assert!(error_of("{").contains("not a valid biplane project file"));
        assert!(error_of(&ok(r#", "colour": 1"#)).contains("unknown field `colour`"));
        let e = error_of(r#"{"format": "biplane-project/2", "study": "s.json"}"#);
        assert!(
            e.contains("biplane-project/2") && e.contains(PROJECT_FORMAT),
            "{e}"
        );
        let nan_pose = r#", "keyframes": {"radius": [{"frame": 0, "pose": [NaN,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}]}"#;
        assert!(error_of(&ok(nan_pose)).contains("not a valid"));
        let sheared = r#", "keyframes": {"radius": [{"frame": 2, "pose": [1,0.5,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}]}"#;
        assert!(error_of(&ok(sheared)).contains("keyframe of radius frame 2"));
        let entry = r#"{"frame": 1, "pose": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1], "cost": 0.1, "evaluations": 5, "ms": 2.0, "status": "converged"}"#;
        let twice = format!(r#", "tracking": {{"ulna": [{entry}, {entry}]}}"#);
        assert!(error_of(&ok(&twice)).contains("out of order or repeated"));
        let view =
            r#", "views": {"AP": {"window": 0, "level": 1, "overlay": "edges", "opacity": 1}}"#;
        assert!(error_of(&ok(view)).contains("window must be positive"));
        let split = r#", "layout": {"split": 0.95}"#;
        assert!(error_of(&ok(split)).contains("layout.split"));
    }

    #[test]
    fn non_finite_values_are_not_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.json");
        let mut p = project(dir.path());
        write_project(&path, &p).unwrap();
        let before = std::fs::read(&path).unwrap();
        p.keyframes
            .get_mut(RADIUS)
            .unwrap()
            .get_mut(&3)
            .unwrap()
            .translation
            .x = f64::NAN;
        let e = write_project(&path, &p).unwrap_err().to_string();
        assert!(
            e.contains("p.json") && e.contains("keyframe of radius frame 3"),
            "{e}"
        );
        let mut p = project(dir.path());
        p.views.get_mut("AP").unwrap().level = f64::INFINITY;
        assert!(
            write_project(&path, &p)
                .unwrap_err()
                .to_string()
                .contains("level")
        );
        let mut p = project(dir.path());
        p.preprocess.filters.smooth_sigma_px = -2.0;
        let e = write_project(&path, &p).unwrap_err().to_string();
        assert!(e.contains("smooth_sigma_px"), "{e}");
        let mut p = project(dir.path());
        p.preprocess.i0_percentile = f64::NAN;
        let e = write_project(&path, &p).unwrap_err().to_string();
        assert!(e.contains("would not reopen"), "{e}");
        assert_eq!(
            std::fs::read(&path).unwrap(),
            before,
            "the old file is untouched"
        );
    }

    #[test]
    fn tra_export_prefers_keyframes_and_skips_failed_frames() {
        let dir = tempfile::tempdir().unwrap();
        let p = project(dir.path());
        let poses = p.export_poses(RADIUS, 6);
        assert_eq!(poses[0], Some(pose(9.0)), "keyframe over the tracked pose");
        assert_eq!(poses[1], Some(pose(1.0)));
        assert_eq!(poses[2], None, "failed");
        assert_eq!(poses[3], Some(pose(8.0)));
        assert_eq!(poses[4], Some(pose(4.0)));
        assert_eq!(poses[5], None, "untracked");
        assert_eq!(p.export_poses("ulna", 2), vec![None, None]);
        let tra = dir.path().join("radius.tra");
        let frame = VolumeFrame::of_grid([4, 4, 4], glam::DMat4::from_scale(DVec3::ONE)).unwrap();
        p.export_tra(RADIUS, 6, &frame, &tra).unwrap();
        let back = read_tra(&tra).unwrap();
        assert_eq!(back.len(), 6);
        assert_eq!(back[2], None);
        let (a, b) = (frame.to_biplane(&back[1].unwrap()), pose(1.0));
        assert!((a.translation - b.translation).length() < 1e-9);
    }
}
