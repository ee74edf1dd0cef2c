//! Anatomical landmarks: named points of a bone in the CT frame (mm), each saying where it
//! came from (picked by the user, suggested from the bone's shape, or a principal-axes
//! stand-in), gathered in a [`LandmarkSet`] that serialises to JSON so the study or project
//! file can store it. The names follow Wu et al. 2005 (ISB, upper extremity).

use std::collections::BTreeMap;
use std::path::Path;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::KinematicsError;
use crate::error::LoadError;
use crate::model::BoneRole;
use crate::model::fit::PrincipalAxes;

/// Bone name of the humerus in the demo study (the role is what picks a frame: see
/// [`LandmarkSet::role_of`]).
pub const HUMERUS: &str = "humerus";
/// Bone name of the radius in the demo study.
pub const RADIUS: &str = "radius";
/// Bone name of the ulna in the demo study.
pub const ULNA: &str = "ulna";

/// Humerus: glenohumeral rotation centre (ISB "GH").
pub const GH: &str = "GH";
/// Humerus: most caudal point on the lateral epicondyle (ISB "EL").
pub const EL: &str = "EL";
/// Humerus: most caudal point on the medial epicondyle (ISB "EM").
pub const EM: &str = "EM";
/// Humerus: centre of the sphere fitted to the capitellum's articular surface.
pub const CAPITELLUM_CENTRE: &str = "capitellum_centre";
/// Radius: most caudal-lateral point on the radial styloid (ISB "RS").
pub const RS: &str = "RS";
/// Radius: centre of the sphere fitted to the radial head's articular surface.
pub const RADIAL_HEAD_CENTRE: &str = "radial_head_centre";
/// Ulna: most caudal-medial point on the ulnar styloid (ISB "US").
pub const US: &str = "US";

/// Where a landmark's position came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkSource {
    /// Placed (or confirmed) by the user.
    Picked,
    /// Suggested from the bone's shape (extreme points, sphere fits); awaiting confirmation.
    Suggested,
    /// A stand-in taken from the bone's principal axes because the feature is not in the CT
    /// (e.g. the glenohumeral centre of a distal humerus); frames using it say so.
    PrincipalAxes,
}

impl std::fmt::Display for LandmarkSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Picked => "picked",
            Self::Suggested => "suggested",
            Self::PrincipalAxes => "principal-axes stand-in",
        })
    }
}

/// Which arm. The anatomical frames are right-handed with +X anterior, +Y proximal and +Z
/// to the subject's right (ISB): lateral for a right arm, medial for a left arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// A right arm (the default).
    #[default]
    Right,
    /// A left arm.
    Left,
}

impl Side {
    /// The subject's right, given the bone's lateral direction.
    pub fn right_from_lateral(self, lateral: DVec3) -> DVec3 {
        match self {
            Side::Right => lateral,
            Side::Left => -lateral,
        }
    }
}

/// One named point of one bone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Landmark {
    /// The bone it belongs to (moves with it).
    pub bone: String,
    /// Its name (e.g. [`RS`], [`RADIAL_HEAD_CENTRE`]).
    pub name: String,
    /// Position in the CT frame (mm).
    pub position_mm: DVec3,
    /// Where the position came from.
    pub source: LandmarkSource,
    /// How a suggestion was made (method, fit radius and residual), for the user confirming.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<String>,
}

/// The landmarks of a study, with the arm side and the principal axes of each bone (the
/// fallback when landmarks are missing).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LandmarkSet {
    /// Which arm.
    #[serde(default)]
    pub side: Side,
    /// The landmarks; at most one per (bone, name).
    #[serde(default)]
    pub landmarks: Vec<Landmark>,
    /// Principal axes per bone name, oriented as by [`PrincipalAxes::oriented`] (CT frame).
    #[serde(default)]
    pub principal_axes: BTreeMap<String, PrincipalAxes>,
    /// Bone roles (bone name -> role), which pick each bone's ISB frame: the study's, and in
    /// a project file the roles the user set in the app. A bone missing here has the role its
    /// name suggests ([`BoneRole::guess`]); where a study file gives roles, they win.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub roles: BTreeMap<String, BoneRole>,
}

impl LandmarkSet {
    /// The role of `bone`: the study's ([`Self::roles`]), else its name's guess.
    pub fn role_of(&self, bone: &str) -> Option<BoneRole> {
        self.roles
            .get(bone)
            .copied()
            .or_else(|| BoneRole::guess(bone))
    }

    /// The bone with `role`, among the bones the set knows (roles, landmarks, principal axes;
    /// the first by name when several have it).
    pub fn bone_with_role(&self, role: BoneRole) -> Option<&str> {
        let mut names: Vec<&str> = self
            .roles
            .keys()
            .chain(self.principal_axes.keys())
            .map(String::as_str)
            .chain(self.landmarks.iter().map(|l| l.bone.as_str()))
            .collect();
        names.sort_unstable();
        names.dedup();
        names.into_iter().find(|b| self.role_of(b) == Some(role))
    }

    /// The landmark `name` of `bone`, if present.
    pub fn get(&self, bone: &str, name: &str) -> Option<&Landmark> {
        self.landmarks
            .iter()
            .find(|l| l.bone == bone && l.name == name)
    }

    /// The landmark `name` of `bone`, or [`KinematicsError::MissingLandmark`].
    pub fn require(&self, bone: &str, name: &str) -> Result<&Landmark, KinematicsError> {
        self.get(bone, name)
            .ok_or_else(|| KinematicsError::MissingLandmark {
                bone: bone.to_string(),
                name: name.to_string(),
            })
    }

    /// Adds `landmark`, replacing any with the same bone and name.
    pub fn insert(&mut self, landmark: Landmark) {
        match self
            .landmarks
            .iter_mut()
            .find(|l| l.bone == landmark.bone && l.name == landmark.name)
        {
            Some(old) => *old = landmark,
            None => self.landmarks.push(landmark),
        }
    }

    /// Places landmark `name` of `bone` at `position_mm` (CT frame) as picked by the user.
    pub fn pick(&mut self, bone: &str, name: &str, position_mm: DVec3) {
        self.insert(Landmark {
            bone: bone.to_string(),
            name: name.to_string(),
            position_mm,
            source: LandmarkSource::Picked,
            method: None,
        });
    }

    /// Marks a suggested landmark as confirmed by the user (its source becomes
    /// [`LandmarkSource::Picked`]); returns whether it was found.
    pub fn confirm(&mut self, bone: &str, name: &str) -> bool {
        match self
            .landmarks
            .iter_mut()
            .find(|l| l.bone == bone && l.name == name)
        {
            Some(l) => {
                l.source = LandmarkSource::Picked;
                true
            }
            None => false,
        }
    }
}

/// Reads a landmark set from JSON (the form [`write_landmarks`] writes).
pub fn read_landmarks(path: &Path) -> Result<LandmarkSet, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::read(path, e))?;
    let set: LandmarkSet = serde_json::from_str(&text)
        .map_err(|e| LoadError::format(path, format!("not a landmark set: {e}")))?;
    if let Some(l) = set.landmarks.iter().find(|l| !l.position_mm.is_finite()) {
        return Err(LoadError::format(
            path,
            format!("landmark {} of {} is not finite", l.name, l.bone),
        ));
    }
    Ok(set)
}

/// Writes a landmark set as pretty JSON, atomically.
pub fn write_landmarks(path: &Path, set: &LandmarkSet) -> Result<(), LoadError> {
    let text = serde_json::to_string_pretty(set)
        .map_err(|e| LoadError::format(path, format!("cannot serialise the landmarks: {e}")))?;
    crate::io::atomic::write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insert_pick_confirm_and_json_round_trip() {
        let mut set = LandmarkSet::default();
        set.insert(Landmark {
            bone: RADIUS.into(),
            name: RS.into(),
            position_mm: DVec3::new(1.0, 2.0, 3.0),
            source: LandmarkSource::Suggested,
            method: Some("extreme point".into()),
        });
        set.pick(ULNA, US, DVec3::new(4.0, 5.0, 6.0));
        set.pick(RADIUS, RS, DVec3::new(1.5, 2.0, 3.0));
        assert_eq!(set.landmarks.len(), 2, "a pick replaces the suggestion");
        assert_eq!(set.get(RADIUS, RS).unwrap().source, LandmarkSource::Picked);
        assert!(!set.confirm(HUMERUS, EL));
        assert!(set.require(HUMERUS, EL).is_err());

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("landmarks.json");
        write_landmarks(&path, &set).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\"source\": \"picked\""), "{text}");
        assert_eq!(read_landmarks(&path).unwrap(), set);
        std::fs::write(&path, "{\"landmarks\": 3}").unwrap();
        let err = read_landmarks(&path).unwrap_err().to_string();
        assert!(err.contains("landmarks.json"), "{err}");
    }
}
