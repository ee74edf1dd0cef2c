//! Anatomical coordinate systems of the humerus, ulna and radius after the ISB recommendation
//! (Wu et al. 2005, J Biomech 38:981), built from landmarks in the CT frame; when a bone's
//! landmarks are missing, its principal axes, labelled as such. Each frame is fixed to its
//! bone as defined at the CT (the static reference position), so landmarks of one bone (the
//! epicondyles) may help define another's (ulna, radius), as ISB does in the neutral posture.
//! Definitions, with their deviations, are in `docs/KINEMATICS.md`.

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use super::KinematicsError;
use super::landmarks::{EL, EM, GH, LandmarkSet, LandmarkSource, RS, US};
use crate::model::BoneRole;
use crate::model::Pose;
use crate::model::fit::PrincipalAxes;

/// How an anatomical frame was defined.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FrameDefinition {
    /// The ISB definition, from picked or suggested landmarks.
    Isb,
    /// The ISB definition, where some landmarks are principal-axes stand-ins (listed); for
    /// the humerus the origin then moves from GH to the epicondyles' midpoint.
    IsbWithStandIns {
        /// Names of the stand-in landmarks.
        stand_ins: Vec<String>,
    },
    /// The bone's principal axes (no ISB definition for this bone, or landmarks missing):
    /// origin at the voxel centroid, +Y the long axis proximally, +Z the minor axis nearer
    /// the subject's right, +X = Y x Z.
    PrincipalAxes {
        /// The landmarks whose absence forced the fallback (empty for bones without an ISB
        /// definition).
        missing: Vec<String>,
    },
}

impl std::fmt::Display for FrameDefinition {
    /// `ISB`, `ISB with stand-ins for A, B`, `principal axes` or `principal axes (missing: A)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Isb => write!(f, "ISB"),
            Self::IsbWithStandIns { stand_ins } => {
                write!(f, "ISB with stand-ins for {}", stand_ins.join(", "))
            }
            Self::PrincipalAxes { missing } if missing.is_empty() => write!(f, "principal axes"),
            Self::PrincipalAxes { missing } => {
                write!(f, "principal axes (missing: {})", missing.join(", "))
            }
        }
    }
}

/// An anatomical frame A of one bone: `x_CT = axes * x_A + origin`, with the columns of
/// `axes` the unit X (anterior), Y (proximal) and Z (to the subject's right) axes in the CT
/// frame, origin in CT mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnatomicalFrame {
    /// The bone.
    pub bone: String,
    /// Origin (CT mm).
    pub origin: DVec3,
    /// Axes X, Y, Z as columns (CT frame), right-handed orthonormal.
    pub axes: DMat3,
    /// How it was defined.
    pub source: FrameDefinition,
}

impl AnatomicalFrame {
    /// The frame as a pose A -> CT (mm).
    pub fn to_ct(&self) -> Pose {
        Pose {
            rotation: self.axes,
            translation: self.origin,
        }
    }

    /// The frame in the lab when the bone has CT -> lab pose `pose`: a pose A -> lab (mm).
    pub fn in_lab(&self, pose: &Pose) -> Pose {
        pose.then_after(&self.to_ct())
    }

    /// Coordinates in this frame (mm) of the CT point `x_ct` of the same bone.
    pub fn local(&self, x_ct: DVec3) -> DVec3 {
        self.axes.transpose() * (x_ct - self.origin)
    }
}

/// ISB axes from a proximal direction `y` and a vector `right` in the frame's YZ plane
/// pointing to the subject's right: Y = y, X = Y x right (normal to the plane, anterior),
/// Z = X x Y.
fn isb_axes(what: &str, y: DVec3, right: DVec3) -> Result<DMat3, KinematicsError> {
    let x = y.cross(right);
    // Relative test: the sine of the angle between y and right must not vanish.
    let scale = y.length() * right.length();
    if !(scale > 0.0 && x.length() > 1e-9 * scale) {
        return Err(KinematicsError::degenerate(
            format!("{what} frame"),
            "its landmarks are coincident or collinear",
        ));
    }
    let y = y.normalize();
    let x = x.normalize();
    Ok(DMat3::from_cols(x, y, x.cross(y)))
}

/// Landmark positions looked up for one frame, remembering principal-axes stand-ins.
struct Lookup<'a> {
    set: &'a LandmarkSet,
    stand_ins: Vec<String>,
}

impl Lookup<'_> {
    fn get(&mut self, bone: &str, name: &str) -> Result<DVec3, KinematicsError> {
        let l = self.set.require(bone, name)?;
        if l.source == LandmarkSource::PrincipalAxes {
            self.stand_ins.push(name.to_string());
        }
        Ok(l.position_mm)
    }

    fn source(self) -> FrameDefinition {
        if self.stand_ins.is_empty() {
            FrameDefinition::Isb
        } else {
            FrameDefinition::IsbWithStandIns {
                stand_ins: self.stand_ins,
            }
        }
    }
}

/// The bone with `role` in `set`, or a [`KinematicsError::MissingLandmark`] for the
/// landmark `name` it should carry.
fn bone_for<'a>(
    set: &'a LandmarkSet,
    role: BoneRole,
    name: &str,
) -> Result<&'a str, KinematicsError> {
    set.bone_with_role(role)
        .ok_or_else(|| KinematicsError::MissingLandmark {
            bone: role.to_string(),
            name: name.to_string(),
        })
}

/// The ISB frame of `bone` from `set`, chosen by the bone's role ([`LandmarkSet::role_of`];
/// the landmarks of other bones are looked up on the bones with those roles):
/// - humerus: origin GH; +Y from the EL-EM midpoint to GH; +X normal to the plane (GH, EL,
///   EM), anterior; +Z = X x Y (right);
/// - ulna: origin US; +Y from US to EM; +X normal to the plane (US, EM, EL), anterior;
/// - radius: origin RS; +Y from RS to EL; +X normal to the plane (RS, EL, US), anterior.
///
/// `Ok(None)` for other roles (and bones without one); an error names the first missing
/// landmark.
pub fn isb_frame(
    set: &LandmarkSet,
    bone: &str,
) -> Result<Option<AnatomicalFrame>, KinematicsError> {
    let mut at = Lookup {
        set,
        stand_ins: Vec::new(),
    };
    let side = set.side;
    let (origin, axes) = match set.role_of(bone) {
        Some(BoneRole::Humerus) => {
            let (gh, el, em) = (at.get(bone, GH)?, at.get(bone, EL)?, at.get(bone, EM)?);
            let mid = (el + em) * 0.5;
            let axes = isb_axes(bone, gh - mid, side.right_from_lateral(el - em))?;
            // GH is only a stand-in on a distal humerus: an origin there would be arbitrary.
            let origin = if at.stand_ins.is_empty() { gh } else { mid };
            (origin, axes)
        }
        Some(BoneRole::Ulna) => {
            let us = at.get(bone, US)?;
            let humerus = bone_for(set, BoneRole::Humerus, EL)?;
            let (el, em) = (at.get(humerus, EL)?, at.get(humerus, EM)?);
            (
                us,
                isb_axes(bone, em - us, side.right_from_lateral(el - em))?,
            )
        }
        Some(BoneRole::Radius) => {
            let rs = at.get(bone, RS)?;
            let ulna = bone_for(set, BoneRole::Ulna, US)?;
            let us = at.get(ulna, US)?;
            let humerus = bone_for(set, BoneRole::Humerus, EL)?;
            let el = at.get(humerus, EL)?;
            (
                rs,
                isb_axes(bone, el - rs, side.right_from_lateral(rs - us))?,
            )
        }
        _ => return Ok(None),
    };
    Ok(Some(AnatomicalFrame {
        bone: bone.to_string(),
        origin,
        axes,
        source: at.source(),
    }))
}

/// The principal-axes frame of `bone` from axes oriented by [`PrincipalAxes::oriented`]:
/// origin at the centroid, Y = `axes[0]`, Z = `axes[1]`, X = `axes[2]`.
pub fn principal_axes_frame(
    bone: &str,
    axes: &PrincipalAxes,
    missing: Vec<String>,
) -> AnatomicalFrame {
    AnatomicalFrame {
        bone: bone.to_string(),
        origin: axes.centroid,
        axes: DMat3::from_cols(axes.axes[2], axes.axes[0], axes.axes[1]),
        source: FrameDefinition::PrincipalAxes { missing },
    }
}

/// The anatomical frame of `bone`: ISB ([`isb_frame`]) when its landmarks are all there,
/// else the principal-axes frame from `set.principal_axes`, labelled with what was missing.
/// Fails when neither is available.
pub fn anatomical_frame(set: &LandmarkSet, bone: &str) -> Result<AnatomicalFrame, KinematicsError> {
    let missing = match isb_frame(set, bone) {
        Ok(Some(frame)) => return Ok(frame),
        Ok(None) => Vec::new(),
        Err(KinematicsError::MissingLandmark { name, .. }) => vec![name],
        Err(e) => return Err(e),
    };
    match set.principal_axes.get(bone) {
        Some(axes) => Ok(principal_axes_frame(bone, axes, missing)),
        None => Err(match missing.first() {
            Some(name) => KinematicsError::MissingLandmark {
                bone: bone.to_string(),
                name: name.clone(),
            },
            None => KinematicsError::degenerate(
                format!("{bone} frame"),
                "the bone has neither landmarks nor principal axes",
            ),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::landmarks::{HUMERUS, RADIUS, Side, ULNA};

    /// Landmarks of a right arm in anatomical position in an LPS-like CT: +x left (medial),
    /// +y posterior, +z superior; so anterior = -y, proximal = +z, right = lateral = -x.
    fn arm() -> LandmarkSet {
        let mut set = LandmarkSet::default();
        set.pick(HUMERUS, GH, DVec3::new(0.0, 0.0, 300.0));
        set.pick(HUMERUS, EL, DVec3::new(-30.0, 0.0, 0.0));
        set.pick(HUMERUS, EM, DVec3::new(30.0, 0.0, 0.0));
        set.pick(RADIUS, RS, DVec3::new(-30.0, 0.0, -250.0));
        set.pick(ULNA, US, DVec3::new(20.0, 0.0, -250.0));
        set
    }

    #[test]
    fn isb_frames_of_a_right_arm_in_anatomical_position() {
        let set = arm();
        let (ant, prox, right) = (-DVec3::Y, DVec3::Z, -DVec3::X);
        let h = anatomical_frame(&set, HUMERUS).unwrap();
        assert_eq!(h.source, FrameDefinition::Isb);
        assert_eq!(h.origin, DVec3::new(0.0, 0.0, 300.0));
        assert!(
            h.axes
                .abs_diff_eq(DMat3::from_cols(ant, prox, right), 1e-12),
            "{h:?}"
        );
        let u = anatomical_frame(&set, ULNA).unwrap();
        assert_eq!(u.origin, DVec3::new(20.0, 0.0, -250.0));
        assert!((u.axes.x_axis - ant).length() < 1e-12);
        // Y from US (20, 0, -250) to EM (30, 0, 0): tilted medially by atan(10/250).
        let tilt = u.axes.y_axis.dot(DVec3::X).asin().to_degrees();
        assert!((tilt - (10.0f64 / 250.0).atan().to_degrees()).abs() < 1e-9);
        let r = anatomical_frame(&set, RADIUS).unwrap();
        assert!((r.axes.y_axis - prox).length() < 1e-12);
        assert!((r.axes.z_axis - right).length() < 1e-12);
        assert!((r.axes.determinant() - 1.0).abs() < 1e-12);
        // A point 10 mm anterior of RS reads (10, 0, 0) in the radius frame.
        assert!(
            (r.local(DVec3::new(-30.0, -10.0, -250.0)) - DVec3::new(10.0, 0.0, 0.0)).length()
                < 1e-12
        );
    }

    #[test]
    fn left_arm_keeps_x_anterior_and_z_right() {
        // Mirror image: lateral is now +x, which is the subject's left.
        let mut set = LandmarkSet {
            side: Side::Left,
            ..LandmarkSet::default()
        };
        set.pick(HUMERUS, GH, DVec3::new(0.0, 0.0, 300.0));
        set.pick(HUMERUS, EL, DVec3::new(30.0, 0.0, 0.0));
        set.pick(HUMERUS, EM, DVec3::new(-30.0, 0.0, 0.0));
        let h = anatomical_frame(&set, HUMERUS).unwrap();
        assert!((h.axes.x_axis + DVec3::Y).length() < 1e-12);
        assert!(
            (h.axes.z_axis + DVec3::X).length() < 1e-12,
            "Z to the subject's right"
        );
    }

    #[test]
    fn stand_ins_and_fallbacks_are_labelled() {
        let mut set = arm();
        let mut gh = set.get(HUMERUS, GH).unwrap().clone();
        gh.source = LandmarkSource::PrincipalAxes;
        set.insert(gh);
        let h = anatomical_frame(&set, HUMERUS).unwrap();
        assert_eq!(
            h.source,
            FrameDefinition::IsbWithStandIns {
                stand_ins: vec![GH.to_string()]
            }
        );
        assert_eq!(
            h.origin,
            DVec3::ZERO,
            "origin moves to the epicondyles' midpoint"
        );

        set.landmarks.retain(|l| l.name != RS);
        assert!(matches!(
            anatomical_frame(&set, RADIUS),
            Err(KinematicsError::MissingLandmark { .. })
        ));
        let pa = PrincipalAxes {
            centroid: DVec3::new(1.0, 2.0, 3.0),
            axes: [DVec3::Z, -DVec3::X, -DVec3::Y],
            variances_mm2: [900.0, 30.0, 20.0],
        };
        set.principal_axes.insert(RADIUS.into(), pa);
        let r = anatomical_frame(&set, RADIUS).unwrap();
        assert_eq!(
            r.source,
            FrameDefinition::PrincipalAxes {
                missing: vec![RS.to_string()]
            }
        );
        assert_eq!(r.axes, DMat3::from_cols(-DVec3::Y, DVec3::Z, -DVec3::X));

        set.pick(HUMERUS, EM, DVec3::new(-30.0, 0.0, 0.0)); // onto EL: degenerate
        assert!(matches!(
            anatomical_frame(&set, HUMERUS),
            Err(KinematicsError::Degenerate { .. })
        ));
    }
}
