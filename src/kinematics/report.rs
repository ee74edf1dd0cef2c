//! The kinematics report of a bone pair, shared by `biplane kinematics` and the app's plots:
//! per frame the joint angles (ISB JCS), the moving frame's origin and a chosen point in the
//! reference bone's anatomical frame, the forearm's pronation when radius and ulna are both
//! tracked, the point's dislocation events, an optional smoothed copy, and the report's CSV.
//! Also the pieces the multiple-CT report shares: landmarks of a study, pair parsing, the
//! motion of a pair and its point.

use std::path::Path;

use glam::DVec3;
use serde::Serialize;

use super::landmarks::{HUMERUS, RADIAL_HEAD_CENTRE, RADIUS, ULNA};
use super::smoothing::Butterworth2;
use super::wrist::{has_wrist, suggest_wrist};
use super::{
    AnatomicalFrame, Event, EventRule, FrameDefinition, KinematicsError, LandmarkSet,
    LandmarkSource, RelativeMotion, Side, anatomical_frame, cardan_zxy, find_events,
    relative_motion, suggest_arm,
};
use crate::error::LoadError;
use crate::io::atomic::write_atomic;
use crate::io::bone_roles::given_roles;
use crate::io::pose_csv::PoseTable;
use crate::model::{BoneRole, Study};

/// A moving bone and the reference bone it is measured in, written `moving:reference`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Pair {
    /// The bone whose motion is reported.
    pub moving: String,
    /// The bone whose anatomical frame it is reported in.
    pub reference: String,
}

impl Default for Pair {
    /// `radius:humerus`, the pair of the reference study's Fig. 4.
    fn default() -> Self {
        Self {
            moving: RADIUS.into(),
            reference: HUMERUS.into(),
        }
    }
}

impl Pair {
    /// The pair `text` names in `study` (`moving:reference`, each side a bone of the study or
    /// a role that one of its bones has, given or guessed as `set` knows them: `radius:humerus`
    /// finds `rad_dcm_cropped` on an Autoscoper trial), or without `text` the pair its roles
    /// suggest: the radius in the humerus's frame, else the third metacarpal in the radius's
    /// (the wrist). Errors list the study's bones.
    pub fn for_study(text: Option<&str>, study: &Study, set: &LandmarkSet) -> Result<Self, String> {
        let bones: Vec<&str> = study.bones.iter().map(|b| b.name.as_str()).collect();
        let listed = || format!("the study's bones: {}", bones.join(", "));
        let with_role =
            |role: BoneRole| bones.iter().copied().find(|b| set.role_of(b) == Some(role));
        let Some(text) = text else {
            let suggested = [
                (BoneRole::Radius, BoneRole::Humerus),
                (BoneRole::ThirdMetacarpal, BoneRole::Radius),
            ]
            .into_iter()
            .find_map(|(m, r)| Some((with_role(m)?, with_role(r)?)));
            return match suggested {
                Some((m, r)) => Self::parse(&format!("{m}:{r}")),
                None => Err(format!(
                    "no radius with a humerus or third metacarpal to pair: give --pair \
                     MOVING:REFERENCE ({})",
                    listed()
                )),
            };
        };
        let pair = Self::parse(text)?;
        let bone = |side: &str| {
            if bones.contains(&side) {
                return Ok(side.to_string());
            }
            side.parse::<BoneRole>()
                .ok()
                .and_then(with_role)
                .map(str::to_string)
                .ok_or_else(|| format!("--pair {text:?}: no bone or role {side:?} ({})", listed()))
        };
        Self::parse(&format!(
            "{}:{}",
            bone(&pair.moving)?,
            bone(&pair.reference)?
        ))
    }

    /// Parses `moving:reference` (two different, non-empty bone names).
    pub fn parse(text: &str) -> Result<Self, String> {
        match text.split_once(':') {
            Some((m, r)) if !m.is_empty() && !r.is_empty() && m != r => Ok(Self {
                moving: m.to_string(),
                reference: r.to_string(),
            }),
            _ => Err(format!(
                "{text:?} is not a pair of two different bones written moving:reference"
            )),
        }
    }
}

/// The name `--point` takes for the moving frame's origin.
pub const ORIGIN_POINT: &str = "origin";

/// The landmarks of `study` suggested from its bones, found by role (the study file's roles,
/// else each name's guess; kept in the set's [`LandmarkSet::roles`]): for a radius with a
/// third metacarpal, the wrist's principal axes ([`suggest_wrist`]); else the arm's landmarks
/// from the CT and bone labels ([`super::suggest`]). Errors name the study file.
pub fn study_landmarks(study: &Study, side: Side) -> Result<LandmarkSet, LoadError> {
    let path = study.source.clone().unwrap_or_default();
    let roles = given_roles(study)?;
    if has_wrist(study, &roles) {
        return suggest_wrist(study, &roles, side)
            .map_err(|e| LoadError::format(path, format!("cannot fit the wrist's axes: {e}")));
    }
    let (Some(ct), Some(labels)) = (&study.ct, &study.labels) else {
        return Err(LoadError::format(
            path,
            "landmark suggestions need a CT with bone labels; give a landmark file instead",
        ));
    };
    suggest_arm(labels, ct, side, &roles)
        .map_err(|e| LoadError::format(path, format!("cannot suggest landmarks: {e}")))
}

/// A pair's motion with its frames and the point followed.
#[derive(Debug, Clone)]
pub struct PairMotion {
    /// Reference bone's anatomical frame.
    pub reference_frame: AnatomicalFrame,
    /// Moving bone's anatomical frame.
    pub moving_frame: AnatomicalFrame,
    /// Moving frame relative to reference frame, per frame with both poses.
    pub motion: RelativeMotion,
    /// The point's name ([`ORIGIN_POINT`] or a landmark of the moving bone).
    pub point: String,
    /// Where the landmark came from (`None` for the origin).
    pub point_source: Option<LandmarkSource>,
    /// The point in the moving anatomical frame (mm).
    pub point_local_mm: DVec3,
}

/// The motion of `pair` from `poses`: frames from `landmarks`, and the point `point` (a
/// landmark of the moving bone, or [`ORIGIN_POINT`]; by default the radial head centre for
/// the radius, else the origin).
pub fn pair_motion(
    landmarks: &LandmarkSet,
    poses: &PoseTable,
    pair: &Pair,
    point: Option<&str>,
) -> Result<PairMotion, KinematicsError> {
    for bone in [&pair.moving, &pair.reference] {
        if !poses.rows.iter().any(|r| &r.bone == bone) {
            return Err(KinematicsError::NoPoses {
                bone: bone.clone(),
                bones: poses.bones(),
            });
        }
    }
    let reference_frame = anatomical_frame(landmarks, &pair.reference)?;
    let moving_frame = anatomical_frame(landmarks, &pair.moving)?;
    let motion = relative_motion(poses, &reference_frame, &moving_frame)?;
    let default_point =
        if pair.moving == RADIUS && landmarks.get(RADIUS, RADIAL_HEAD_CENTRE).is_some() {
            RADIAL_HEAD_CENTRE
        } else {
            ORIGIN_POINT
        };
    let name = point.unwrap_or(default_point);
    let (point_source, point_local_mm) = if name == ORIGIN_POINT {
        (None, DVec3::ZERO)
    } else {
        let l = landmarks.require(&pair.moving, name)?;
        (Some(l.source), moving_frame.local(l.position_mm))
    };
    Ok(PairMotion {
        reference_frame,
        moving_frame,
        motion,
        point: name.to_string(),
        point_source,
        point_local_mm,
    })
}

/// Options of a kinematics report (`biplane kinematics`, the app's plots).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct KinematicsOptions {
    /// The pair (default `radius:humerus`).
    pub pair: Pair,
    /// The point followed (`--point`); `None` for the default of [`pair_motion`].
    pub point: Option<String>,
    /// Low-pass cutoff (Hz) of the smoothed copy (`--smooth`); raw values are always kept.
    pub smooth_hz: Option<f64>,
    /// Whether the poses given were smoothed over time first (`--smooth-poses`, the
    /// trajectory smoother of `biplane smooth`); only reported.
    pub poses_smoothed: bool,
    /// The rule for the point's events.
    pub events: EventRule,
}

/// One frame of `biplane kinematics` (angles in degrees, lengths in mm, reference frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KinematicsRow {
    /// Frame index.
    pub frame: usize,
    /// Time (s).
    pub time_s: f64,
    /// Flexion (+) / extension about the reference Z (degrees).
    pub flexion_deg: f64,
    /// Varus (+) / valgus about the floating axis (degrees, right arm).
    pub varus_deg: f64,
    /// Internal (+) / external rotation about the moving Y (degrees, right arm).
    pub rotation_deg: f64,
    /// Moving frame origin in the reference frame (mm).
    pub origin_mm: [f64; 3],
    /// The point in the reference frame (mm).
    pub point_mm: [f64; 3],
    /// Pronation (+) / supination of the radius relative to the ulna (degrees), when both
    /// are tracked in this frame.
    pub pronation_deg: Option<f64>,
}

impl KinematicsRow {
    /// The row's values after `frame` and `time_s`, in CSV column order (NaN for a missing
    /// pronation).
    pub fn values(&self) -> [f64; 10] {
        let [ox, oy, oz] = self.origin_mm;
        let [px, py, pz] = self.point_mm;
        [
            self.flexion_deg,
            self.varus_deg,
            self.rotation_deg,
            ox,
            oy,
            oz,
            px,
            py,
            pz,
            self.pronation_deg.unwrap_or(f64::NAN),
        ]
    }

    fn with_values(&self, v: [f64; 10]) -> Self {
        Self {
            flexion_deg: v[0],
            varus_deg: v[1],
            rotation_deg: v[2],
            origin_mm: [v[3], v[4], v[5]],
            point_mm: [v[6], v[7], v[8]],
            pronation_deg: self.pronation_deg.map(|_| v[9]),
            ..*self
        }
    }
}

/// Column names of a [`KinematicsRow`]'s values (see [`KinematicsRow::values`]).
pub const VALUE_COLUMNS: [&str; 10] = [
    "flexion_deg",
    "varus_deg",
    "rotation_deg",
    "origin_x_mm",
    "origin_y_mm",
    "origin_z_mm",
    "point_x_mm",
    "point_y_mm",
    "point_z_mm",
    "pronation_deg",
];

/// A kinematics report (`biplane kinematics --json` prints all but the rows, which go to the
/// CSV).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KinematicsReport {
    /// The pair.
    pub pair: Pair,
    /// The point followed.
    pub point: String,
    /// Where the point's landmark came from (absent for the origin).
    pub point_source: Option<LandmarkSource>,
    /// How the reference frame was defined.
    pub reference_frame: FrameDefinition,
    /// How the moving frame was defined.
    pub moving_frame: FrameDefinition,
    /// Frames with poses of both bones.
    pub frames: usize,
    /// Cutoff of the smoothed columns (Hz), if any.
    pub smooth_hz: Option<f64>,
    /// Whether the poses were smoothed over time first (`--smooth-poses`).
    pub poses_smoothed: bool,
    /// The point's dislocation / subluxation episodes (from the raw path).
    pub events: Vec<Event>,
    /// Raw values per frame.
    #[serde(skip)]
    pub rows: Vec<KinematicsRow>,
    /// Smoothed values per frame (same frames), when `smooth_hz` is set.
    #[serde(skip)]
    pub smoothed: Option<Vec<KinematicsRow>>,
}

/// Angles made continuous across the +-180 degree seam, so a low-pass does not smear a wrap.
pub fn unwrap_deg(v: &mut [f64]) {
    for i in 1..v.len() {
        let jump = v[i] - v[i - 1];
        v[i] -= 360.0 * (jump / 360.0).round();
    }
}

/// The smoothed copy of `rows` (each column filtered on its own, samples taken as evenly
/// spaced at `rate_hz`; angle columns unwrapped first).
fn smooth_rows(rows: &[KinematicsRow], filter: &Butterworth2) -> Vec<KinematicsRow> {
    let mut columns: Vec<Vec<f64>> = (0..VALUE_COLUMNS.len())
        .map(|k| rows.iter().map(|r| r.values()[k]).collect())
        .collect();
    for (k, col) in columns.iter_mut().enumerate() {
        if VALUE_COLUMNS[k].ends_with("_deg") {
            unwrap_deg(col);
        }
        // A missing pronation (NaN) would spread through the filter; leave that column raw.
        if col.iter().all(|v| v.is_finite()) {
            *col = filter.filtfilt(col);
        }
    }
    rows.iter()
        .enumerate()
        .map(|(i, r)| r.with_values(std::array::from_fn(|k| columns[k][i])))
        .collect()
}

/// The kinematics report of `poses` on a loaded study (its frame rate sets the smoothing's
/// sample rate) with `landmarks`. A cutoff the frame rate refuses is a
/// [`KinematicsError::BadParameter`] whose `what` is one of [`Butterworth2::PARAMETERS`].
pub fn kinematics(
    study: &Study,
    landmarks: &LandmarkSet,
    poses: &PoseTable,
    options: &KinematicsOptions,
) -> Result<KinematicsReport, KinematicsError> {
    let pm = pair_motion(landmarks, poses, &options.pair, options.point.as_deref())?;
    let filter = options
        .smooth_hz
        .map(|hz| Butterworth2::low_pass(hz, study.frame_rate_hz))
        .transpose()?;
    // Pronation needs both forearm bones; without their frames or poses it is left out.
    let forearm = match (
        anatomical_frame(landmarks, ULNA),
        anatomical_frame(landmarks, RADIUS),
    ) {
        (Ok(u), Ok(r)) => relative_motion(poses, &u, &r).ok(),
        _ => None,
    };
    let m = &pm.motion;
    let path = m.point_path(pm.point_local_mm);
    let rows: Vec<KinematicsRow> = m
        .angles()
        .iter()
        .zip(m.origins())
        .zip(&path)
        .enumerate()
        .map(|(i, ((a, o), p))| {
            let pronation_deg = forearm.as_ref().and_then(|f| {
                let j = f.frames.binary_search(&m.frames[i]).ok()?;
                Some(cardan_zxy(&f.poses[j].rotation).rotation_deg)
            });
            KinematicsRow {
                frame: m.frames[i],
                time_s: m.times_s[i],
                flexion_deg: a.flexion_deg,
                varus_deg: a.varus_deg,
                rotation_deg: a.rotation_deg,
                origin_mm: o.to_array(),
                point_mm: p.to_array(),
                pronation_deg,
            }
        })
        .collect();
    let events = find_events(&m.times_s, &path, &options.events)?;
    Ok(KinematicsReport {
        pair: options.pair.clone(),
        point: pm.point,
        point_source: pm.point_source,
        reference_frame: pm.reference_frame.source,
        moving_frame: pm.moving_frame.source,
        frames: rows.len(),
        smooth_hz: options.smooth_hz,
        poses_smoothed: options.poses_smoothed,
        events,
        smoothed: filter.map(|f| smooth_rows(&rows, &f)),
        rows,
    })
}

/// The CSV of a report: `frame,time_s`, the raw value columns (`flexion_deg`, `varus_deg`,
/// `rotation_deg`, `origin_{x,y,z}_mm`, `point_{x,y,z}_mm`, `pronation_deg`), then with
/// smoothing the same columns again suffixed `_smooth`. A missing pronation is an empty field.
pub fn format_kinematics_csv(report: &KinematicsReport) -> String {
    let mut header = vec!["frame".to_string(), "time_s".to_string()];
    header.extend(VALUE_COLUMNS.iter().map(|c| c.to_string()));
    if report.smoothed.is_some() {
        header.extend(VALUE_COLUMNS.iter().map(|c| format!("{c}_smooth")));
    }
    let mut out = header.join(",");
    out.push('\n');
    let field = |v: f64| {
        if v.is_finite() {
            v.to_string()
        } else {
            String::new()
        }
    };
    for (i, r) in report.rows.iter().enumerate() {
        let mut line = format!("{},{}", r.frame, r.time_s);
        let smooth = report.smoothed.as_ref().map(|s| s[i].values());
        for v in r.values().into_iter().chain(smooth.into_iter().flatten()) {
            line.push(',');
            line.push_str(&field(v));
        }
        out.push_str(&line);
        out.push('\n');
    }
    out
}

/// Writes [`format_kinematics_csv`] to `path`, atomically.
pub fn write_kinematics_csv(path: &Path, report: &KinematicsReport) -> Result<(), LoadError> {
    write_atomic(path, format_kinematics_csv(report).as_bytes())
}
