//! Relative kinematics: the pose of one bone's anatomical frame in another's, frame by frame
//! ([`RelativeMotion`]), joint angles by the ISB joint coordinate system (Cardan Z-X-Y of the
//! moving frame relative to the reference frame: flexion about the reference's Z, the
//! floating axis, axial rotation about the moving bone's Y), the translation of the moving
//! frame's origin, and the path of a chosen point in the reference frame (+X anterior, +Y
//! proximal, +Z to the right).

use std::collections::BTreeMap;

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use super::KinematicsError;
use super::frames::AnatomicalFrame;
use crate::io::pose_csv::PoseTable;
use crate::model::Pose;

/// Joint angles (degrees) of a moving segment relative to a reference segment, ISB JCS:
/// `R_rel = Rz(flexion) Rx(varus) Ry(rotation)` with `R_rel` the moving frame's axes in the
/// reference frame. Signs for a right arm: flexion +, varus + (the distal end of the moving
/// bone towards the midline; the normal carrying angle reads negative), internal rotation +
/// (for radius relative to ulna: pronation +). For a left arm varus and rotation change sign.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointAngles {
    /// Rotation about the reference's Z axis (e1), degrees.
    pub flexion_deg: f64,
    /// Rotation about the floating axis e2 = e3 x e1, degrees.
    pub varus_deg: f64,
    /// Rotation about the moving bone's Y axis (e3), degrees.
    pub rotation_deg: f64,
}

/// The Cardan Z-X-Y angles of the rotation `r` (see [`JointAngles`]). Unique for a varus
/// angle strictly inside (-90, 90) degrees; at +-90 (gimbal lock, never reached by a joint)
/// the rotation is all given to flexion.
pub fn cardan_zxy(r: &DMat3) -> JointAngles {
    // R = Rz(a) Rx(b) Ry(g): R21 = sin b, R01 = -sin a cos b, R11 = cos a cos b,
    // R20 = -cos b sin g, R22 = cos b cos g (row, column).
    let (r01, r11) = (r.y_axis.x, r.y_axis.y);
    let (r20, r21, r22) = (r.x_axis.z, r.y_axis.z, r.z_axis.z);
    let b = r21.clamp(-1.0, 1.0).asin();
    let (a, g) = if (r01.abs() + r11.abs()) < 1e-12 {
        // Gimbal lock: only a + g (or a - g) is defined; report it as flexion.
        (r.x_axis.y.atan2(r.x_axis.x), 0.0)
    } else {
        ((-r01).atan2(r11), (-r20).atan2(r22))
    };
    JointAngles {
        flexion_deg: a.to_degrees(),
        varus_deg: b.to_degrees(),
        rotation_deg: g.to_degrees(),
    }
}

/// The rotation `Rz(flexion) Rx(varus) Ry(rotation)` of `angles` (inverse of [`cardan_zxy`]).
pub fn rotation_from_cardan_zxy(angles: &JointAngles) -> DMat3 {
    DMat3::from_rotation_z(angles.flexion_deg.to_radians())
        * DMat3::from_rotation_x(angles.varus_deg.to_radians())
        * DMat3::from_rotation_y(angles.rotation_deg.to_radians())
}

/// The motion of a moving bone's anatomical frame in a reference bone's anatomical frame,
/// over the frames where both bones have a pose (frames where either is missing are left
/// out; `frames` says which remain).
#[derive(Debug, Clone, PartialEq)]
pub struct RelativeMotion {
    /// Reference bone name.
    pub reference: String,
    /// Moving bone name.
    pub moving: String,
    /// Frame index of each sample, increasing.
    pub frames: Vec<usize>,
    /// Time of each sample (s, from the moving bone's pose rows).
    pub times_s: Vec<f64>,
    /// Moving anatomical frame -> reference anatomical frame (mm), per sample.
    pub poses: Vec<Pose>,
}

/// The poses of `bone` by frame (the last row of a frame wins, as in [`PoseTable::pose`]).
fn poses_by_frame(table: &PoseTable, bone: &str) -> BTreeMap<usize, (f64, Pose)> {
    table
        .rows
        .iter()
        .filter(|r| r.bone == bone)
        .map(|r| (r.frame, (r.time_s, r.pose)))
        .collect()
}

/// The motion of `moving` relative to `reference` from their CT -> lab poses in `table`:
/// per frame `(P_ref A_ref)^-1 (P_mov A_mov)` with `A` each frame's A -> CT transform.
pub fn relative_motion(
    table: &PoseTable,
    reference: &AnatomicalFrame,
    moving: &AnatomicalFrame,
) -> Result<RelativeMotion, KinematicsError> {
    let refs = poses_by_frame(table, &reference.bone);
    let movs = poses_by_frame(table, &moving.bone);
    let mut motion = RelativeMotion {
        reference: reference.bone.clone(),
        moving: moving.bone.clone(),
        frames: Vec::new(),
        times_s: Vec::new(),
        poses: Vec::new(),
    };
    for (&frame, (time_s, p_mov)) in &movs {
        let Some((_, p_ref)) = refs.get(&frame) else {
            continue;
        };
        let lab_ref = reference.in_lab(p_ref);
        motion.frames.push(frame);
        motion.times_s.push(*time_s);
        motion
            .poses
            .push(lab_ref.inverse().then_after(&moving.in_lab(p_mov)));
    }
    if motion.frames.is_empty() {
        return Err(KinematicsError::degenerate(
            format!("motion of {} relative to {}", moving.bone, reference.bone),
            "no frame has poses of both bones",
        ));
    }
    Ok(motion)
}

impl RelativeMotion {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Joint angles per sample (degrees, see [`JointAngles`]).
    pub fn angles(&self) -> Vec<JointAngles> {
        self.poses.iter().map(|p| cardan_zxy(&p.rotation)).collect()
    }

    /// The moving frame's origin in the reference frame per sample (mm).
    pub fn origins(&self) -> Vec<DVec3> {
        self.poses.iter().map(|p| p.translation).collect()
    }

    /// The path in the reference frame (mm) of the point at `local` in the moving frame.
    pub fn point_path(&self, local: DVec3) -> Vec<DVec3> {
        self.poses.iter().map(|p| p.apply(local)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::pose_csv::PoseRecord;
    use crate::kinematics::frames::FrameDefinition;

    fn angles(a: f64, b: f64, g: f64) -> JointAngles {
        JointAngles {
            flexion_deg: a,
            varus_deg: b,
            rotation_deg: g,
        }
    }

    #[test]
    fn cardan_round_trips_and_signs() {
        for (a, b, g) in [
            (90.0, -12.0, 35.0),
            (-10.0, 5.0, -80.0),
            (135.0, 20.0, 170.0),
            (0.0, 0.0, 0.0),
            (1e-3, -89.0, 45.0),
        ] {
            let r = rotation_from_cardan_zxy(&angles(a, b, g));
            let back = cardan_zxy(&r);
            assert!((back.flexion_deg - a).abs() < 1e-9, "{a} {b} {g}: {back:?}");
            assert!((back.varus_deg - b).abs() < 1e-9, "{a} {b} {g}: {back:?}");
            assert!(
                (back.rotation_deg - g).abs() < 1e-9,
                "{a} {b} {g}: {back:?}"
            );
        }
        // Flexion +: the moving +X (anterior) turns towards the reference +Y (proximal).
        let r = rotation_from_cardan_zxy(&angles(30.0, 0.0, 0.0));
        assert!(r.x_axis.y > 0.49);
        // Varus +: the moving -Y (its distal end) moves towards -Z (medial, right arm).
        let r = rotation_from_cardan_zxy(&angles(0.0, 10.0, 0.0));
        assert!((-r.y_axis).z < -0.17);
        // Rotation +: the moving +Z (lateral) turns towards +X (anterior): pronation.
        let r = rotation_from_cardan_zxy(&angles(0.0, 0.0, 20.0));
        assert!(r.z_axis.x > 0.34);
        // Gimbal lock: the whole rotation goes to flexion, and it still round-trips.
        let r = rotation_from_cardan_zxy(&angles(30.0, 90.0, 10.0));
        let back = cardan_zxy(&r);
        assert!(
            rotation_from_cardan_zxy(&back).abs_diff_eq(r, 1e-9),
            "{back:?}"
        );
    }

    fn frame(bone: &str, origin: DVec3, axes: DMat3) -> AnatomicalFrame {
        AnatomicalFrame {
            bone: bone.into(),
            origin,
            axes,
            source: FrameDefinition::Isb,
        }
    }

    #[test]
    fn relative_motion_recovers_a_known_joint_pose() {
        // Reference frame rotated in the CT, moving frame elsewhere; the bones then move in
        // the lab so that the moving frame sits at known JCS angles and origin.
        let ref_axes = DMat3::from_axis_angle(DVec3::new(1.0, 1.0, 0.0).normalize(), 0.4);
        let reference = frame("humerus", DVec3::new(5.0, -3.0, 20.0), ref_axes);
        let mov_axes = DMat3::from_axis_angle(DVec3::new(0.0, 1.0, 2.0).normalize(), -0.9);
        let moving = frame("ulna", DVec3::new(-8.0, 40.0, -200.0), mov_axes);
        let want = angles(75.0, -8.0, 20.0);
        let origin = DVec3::new(3.0, -250.0, 1.5);
        let mut table = PoseTable::default();
        for f in 0..3 {
            let p_ref = Pose::rotation_about(
                DVec3::new(0.2, -1.0, 0.3),
                0.3 * f as f64,
                DVec3::splat(9.0),
            );
            // Moving A -> lab = P_ref A_ref * T_rel, hence P_mov = that * A_mov^-1.
            let rel = Pose {
                rotation: rotation_from_cardan_zxy(&want),
                translation: origin,
            };
            let a_lab = reference.in_lab(&p_ref).then_after(&rel);
            let p_mov = a_lab.then_after(&moving.to_ct().inverse());
            for (bone, pose) in [("humerus", p_ref), ("ulna", p_mov)] {
                table.rows.push(PoseRecord {
                    frame: f,
                    time_s: f as f64 * 0.08,
                    bone: bone.into(),
                    pose,
                    extra: vec![],
                });
            }
        }
        // Frame 3 has only the ulna: left out.
        let mut lone = table.rows[1].clone();
        lone.frame = 3;
        table.rows.push(lone);
        let m = relative_motion(&table, &reference, &moving).unwrap();
        assert_eq!(m.frames, vec![0, 1, 2]);
        for (a, o) in m.angles().iter().zip(m.origins()) {
            assert!((a.flexion_deg - 75.0).abs() < 1e-9 && (a.varus_deg + 8.0).abs() < 1e-9);
            assert!((a.rotation_deg - 20.0).abs() < 1e-9, "{a:?}");
            assert!((o - origin).length() < 1e-9);
        }
        let path = m.point_path(DVec3::new(0.0, 10.0, 0.0));
        let expect = origin + rotation_from_cardan_zxy(&want) * DVec3::new(0.0, 10.0, 0.0);
        assert!((path[2] - expect).length() < 1e-9);
        let other = frame("radius", DVec3::ZERO, DMat3::IDENTITY);
        assert!(relative_motion(&table, &reference, &other).is_err());
    }
}
