//! Frames of the wrist's bones when there are no landmarks: the principal axes of the radius,
//! the ulna and the third metacarpal (from their labelled voxels or their own volumes, as an
//! Autoscoper trial gives them), oriented from the bones' layout: +Y along each long axis
//! proximally (from the third metacarpal towards the radius), +Z the minor axis nearer the
//! subject's right (lateral, from the ulna to the radius, for a right arm), +X = Y x Z
//! (palmar in the anatomical position). These are the principal-axes fallback frames, so
//! labelled ([`super::FrameDefinition::PrincipalAxes`]); the Wu et al. 2005 wrist frames
//! they stand in for are described in `docs/KINEMATICS.md`.

use std::collections::BTreeMap;

use glam::DVec3;

use super::KinematicsError;
use super::landmarks::{LandmarkSet, Side};
use super::suggest::BoneVoxels;
use crate::model::fit::{PrincipalAxes, principal_axes};
use crate::model::{BoneData, BoneRole, Study};

/// The CT points (mm) of `bone`: its labelled voxels, or the voxels of its own volume with a
/// positive value.
fn bone_points(study: &Study, bone: &str) -> Result<Vec<DVec3>, KinematicsError> {
    let empty = || KinematicsError::EmptyBone {
        bone: bone.to_string(),
    };
    match study.bone(bone).map(|b| &b.data) {
        Some(BoneData::Label(_)) => match (&study.labels, &study.ct) {
            (Some(labels), Some(ct)) => Ok(BoneVoxels::from_labels(labels, ct, bone)?.points),
            _ => Err(empty()),
        },
        Some(BoneData::Volume(v)) => {
            let [nx, ny, _] = v.dims;
            Ok(v.data
                .iter()
                .enumerate()
                .filter(|&(_, &value)| value > 0.0)
                .map(|(n, _)| {
                    v.ct_point(DVec3::new(
                        (n % nx) as f64,
                        ((n / nx) % ny) as f64,
                        (n / (nx * ny)) as f64,
                    ))
                })
                .collect())
        }
        None => Err(empty()),
    }
}

/// Whether `study`'s bones, with roles `roles` (else each name's guess), include a radius
/// and a third metacarpal: the bones [`suggest_wrist`] needs.
pub fn has_wrist(study: &Study, roles: &BTreeMap<String, BoneRole>) -> bool {
    let set = LandmarkSet {
        roles: roles.clone(),
        ..LandmarkSet::default()
    };
    let has = |role| {
        study
            .bones
            .iter()
            .any(|b| set.role_of(&b.name) == Some(role))
    };
    has(BoneRole::Radius) && has(BoneRole::ThirdMetacarpal)
}

/// The oriented principal axes of the radius, the third metacarpal and (when there is one)
/// the ulna of `study`, found by role (`roles`, else each bone name's guess), in a landmark
/// set without landmarks. Needs a radius and a third metacarpal; without an ulna the minor
/// axes keep their raw signs (the medio-lateral direction is then unknown).
pub fn suggest_wrist(
    study: &Study,
    roles: &BTreeMap<String, BoneRole>,
    side: Side,
) -> Result<LandmarkSet, KinematicsError> {
    let mut set = LandmarkSet {
        side,
        roles: roles.clone(),
        ..LandmarkSet::default()
    };
    let named = |role: BoneRole| {
        study
            .bones
            .iter()
            .find(|b| set.role_of(&b.name) == Some(role))
            .map(|b| b.name.clone())
    };
    let fit = |name: &str| -> Result<(String, PrincipalAxes), KinematicsError> {
        Ok((
            name.to_string(),
            principal_axes(&bone_points(study, name)?)?,
        ))
    };
    let missing = |role: BoneRole| KinematicsError::EmptyBone {
        bone: role.to_string(),
    };
    let radius = fit(&named(BoneRole::Radius).ok_or_else(|| missing(BoneRole::Radius))?)?;
    let mc3 =
        fit(&named(BoneRole::ThirdMetacarpal).ok_or_else(|| missing(BoneRole::ThirdMetacarpal))?)?;
    let ulna = named(BoneRole::Ulna).map(|n| fit(&n)).transpose()?;
    let proximal = radius.1.centroid - mc3.1.centroid;
    let lateral = ulna
        .as_ref()
        .map_or(DVec3::ZERO, |u| radius.1.centroid - u.1.centroid);
    let right = side.right_from_lateral(lateral);
    for (name, axes) in [Some(radius), Some(mc3), ulna].into_iter().flatten() {
        set.principal_axes
            .insert(name, axes.oriented(proximal, right));
    }
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{FrameDefinition, anatomical_frame};
    use crate::model::{Bone, Volume};

    /// A box of ones `len` long along CT z, `wide` along x and 4 voxels along y, at `origin`.
    fn rod(name: &str, origin: DVec3, len: usize, wide: usize) -> Bone {
        let dims = [wide, 4, len];
        let data = vec![1.0; wide * 4 * len];
        Bone {
            name: name.into(),
            data: BoneData::Volume(Volume::axis_aligned(dims, DVec3::ONE, origin, data).unwrap()),
        }
    }

    fn wrist_study() -> Study {
        // Right forearm along +z (proximal), the radius lateral (-x, the subject's right in
        // an LPS-like CT) of the ulna, the third metacarpal distal of both.
        Study {
            name: "wrist".into(),
            frame_rate_hz: 100.0,
            ct: None,
            labels: None,
            bones: vec![
                rod("rad_dcm_cropped", DVec3::new(-30.0, 0.0, 0.0), 40, 12),
                rod("uln_dcm_cropped", DVec3::new(10.0, 0.0, 0.0), 40, 8),
                rod("mc3_dcm_cropped", DVec3::new(-10.0, 0.0, -80.0), 30, 8),
            ],
            views: Vec::new(),
            source: None,
            landmarks: None,
        }
    }

    #[test]
    fn wrist_bones_get_oriented_principal_axes_frames_labelled_as_such() {
        let study = wrist_study();
        let roles = BTreeMap::new();
        assert!(has_wrist(&study, &roles));
        let set = suggest_wrist(&study, &roles, Side::Right).unwrap();
        for bone in ["rad_dcm_cropped", "uln_dcm_cropped", "mc3_dcm_cropped"] {
            let f = anatomical_frame(&set, bone).unwrap();
            assert!(
                matches!(f.source, FrameDefinition::PrincipalAxes { .. }),
                "{bone}: {:?}",
                f.source
            );
            assert!(
                (f.axes.y_axis - DVec3::Z).length() < 1e-9,
                "{bone} +Y proximal"
            );
            assert!((f.axes.determinant() - 1.0).abs() < 1e-9);
        }
        // The radius is 12 voxels wide along x: its minor axis nearest the right is x, signed
        // to the subject's right (-x), so +X = Y x Z points anteriorly (-y).
        let r = anatomical_frame(&set, "rad_dcm_cropped").unwrap();
        assert!((r.axes.z_axis + DVec3::X).length() < 1e-9, "{r:?}");
        assert!((r.axes.x_axis + DVec3::Y).length() < 1e-9, "{r:?}");
        assert_eq!(
            r.source,
            FrameDefinition::PrincipalAxes {
                missing: vec!["RS".into()]
            }
        );

        let mut no_mc3 = study;
        no_mc3.bones.pop();
        assert!(!has_wrist(&no_mc3, &roles));
        assert!(matches!(
            suggest_wrist(&no_mc3, &roles, Side::Right),
            Err(KinematicsError::EmptyBone { bone }) if bone == "third_metacarpal"
        ));
    }

    #[test]
    fn a_pair_is_found_by_role_and_defaults_to_the_wrist_without_a_humerus() {
        use crate::kinematics::report::Pair;
        let study = wrist_study();
        let set = LandmarkSet::default();
        let pair = |text| Pair::for_study(text, &study, &set).map(|p| (p.moving, p.reference));
        let names = |m: &str, r: &str| Ok((m.to_string(), r.to_string()));
        assert_eq!(pair(None), names("mc3_dcm_cropped", "rad_dcm_cropped"));
        assert_eq!(
            pair(Some("ulna:radius")),
            names("uln_dcm_cropped", "rad_dcm_cropped")
        );
        assert_eq!(
            pair(Some("uln_dcm_cropped:radius")),
            names("uln_dcm_cropped", "rad_dcm_cropped")
        );
        let unknown = pair(Some("scaphoid:radius")).unwrap_err();
        assert!(
            unknown.contains("scaphoid") && unknown.contains("mc3_dcm_cropped"),
            "{unknown}"
        );
        assert!(pair(Some("radius:radius")).is_err(), "the same bone twice");
        let mut forearm = study;
        forearm.bones.pop();
        let no_default = Pair::for_study(None, &forearm, &set).unwrap_err();
        assert!(no_default.contains("give --pair"), "{no_default}");
    }
}
