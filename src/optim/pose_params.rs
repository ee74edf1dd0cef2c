//! The six registration parameters and the pose they stand for (DESIGN.md §4): a rotation
//! vector about the bone centroid and a translation in mm along lab axes, both relative to a
//! start pose. The rotation part is degrees about the lab axes, or, scaled to the bone
//! ([`PoseParameters::bone_scaled`]), rotations about the bone's principal axes in units
//! that move its voxels by 1 mm RMS each, so that a slender bone's turn about its own long
//! axis (a few degrees per mm) is searched on the same footing as the other five.

use glam::{DMat3, DVec3};

use crate::model::Pose;
use crate::model::fit::PrincipalAxes;

/// Maps parameter vectors `[r0, r1, r2, tx, ty, tz (mm)]` to poses near `start`; the rotation
/// vector (deg, lab) is `rotation_basis * [r0, r1, r2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseParameters {
    /// The pose at parameters zero (CT -> lab).
    pub start: Pose,
    /// The rotation pivot: the bone centroid in lab mm under `start`.
    pub pivot_lab: DVec3,
    /// Columns: the lab rotation vector (deg) of one unit of each rotation parameter.
    pub rotation_basis: DMat3,
}

/// Smallest radius of gyration (mm) a bone-scaled rotation unit is based on, so that a unit
/// never stands for more than about 6 degrees.
const MIN_GYRATION_MM: f64 = 10.0;

impl PoseParameters {
    /// Parameters around `start`, rotating in degrees about lab axes through the bone
    /// centroid `centroid_ct` (CT mm).
    pub fn new(start: Pose, centroid_ct: DVec3) -> Self {
        Self {
            start,
            pivot_lab: start.apply(centroid_ct),
            rotation_basis: DMat3::IDENTITY,
        }
    }

    /// Parameters around `start` rotating about the bone's principal axes `axes` (CT) through
    /// `centroid_ct`, one unit being the turn that moves the bone's voxels by 1 mm RMS
    /// (`1 / radius of gyration` radians about that axis, at most that of
    /// [`MIN_GYRATION_MM`]).
    pub fn bone_scaled(start: Pose, centroid_ct: DVec3, axes: &PrincipalAxes) -> Self {
        let v = axes.variances_mm2;
        let gyration = [v[1] + v[2], v[0] + v[2], v[0] + v[1]];
        let columns: [DVec3; 3] = std::array::from_fn(|i| {
            let radius = gyration[i].sqrt().max(MIN_GYRATION_MM);
            start.rotation * axes.axes[i] * (1.0 / radius).to_degrees()
        });
        Self {
            rotation_basis: DMat3::from_cols(columns[0], columns[1], columns[2]),
            ..Self::new(start, centroid_ct)
        }
    }

    /// The pose for parameter vector `p` (six values; missing ones count as zero).
    pub fn pose(&self, p: &[f64]) -> Pose {
        let get = |i: usize| p.get(i).copied().unwrap_or(0.0);
        let rotvec = self.rotation_basis
            * DVec3::new(get(0), get(1), get(2))
            * (std::f64::consts::PI / 180.0);
        let angle = rotvec.length();
        let rot = if angle > 0.0 {
            DMat3::from_axis_angle(rotvec / angle, angle)
        } else {
            DMat3::IDENTITY
        };
        let shift = DVec3::new(get(3), get(4), get(5));
        Pose {
            rotation: rot * self.start.rotation,
            translation: rot * (self.start.translation - self.pivot_lab) + self.pivot_lab + shift,
        }
    }

    /// The parameter vector of `pose` (inverse of [`PoseParameters::pose`]).
    pub fn parameters(&self, pose: &Pose) -> [f64; 6] {
        let rot = pose.rotation * self.start.rotation.transpose();
        let (axis, angle) = glam::DQuat::from_mat3(&rot).normalize().to_axis_angle();
        let rotvec = self.rotation_basis.inverse() * (axis * angle.to_degrees());
        let shift =
            pose.translation - (rot * (self.start.translation - self.pivot_lab) + self.pivot_lab);
        [rotvec.x, rotvec.y, rotvec.z, shift.x, shift.y, shift.z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_is_the_start_and_rotation_keeps_the_centroid() {
        let start = Pose::new(DMat3::from_rotation_z(0.3), DVec3::new(10.0, -5.0, 800.0)).unwrap();
        let centroid = DVec3::new(1.0, 2.0, 40.0);
        let pp = PoseParameters::new(start, centroid);
        assert_eq!(pp.pose(&[0.0; 6]), start);
        let p = pp.pose(&[5.0, -3.0, 2.0, 0.0, 0.0, 0.0]);
        assert!((p.apply(centroid) - start.apply(centroid)).length() < 1e-9);
        assert!((start.rotation_angle_to_deg(&p) - (25.0f64 + 9.0 + 4.0).sqrt()).abs() < 1e-9);
        let q = pp.pose(&[0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
        assert!(
            (q.apply(centroid) - start.apply(centroid) - DVec3::new(1.0, 2.0, 3.0)).length() < 1e-9
        );
    }

    #[test]
    fn bone_scaled_units_turn_about_the_principal_axes_by_a_millimetre_rms() {
        let start = Pose::new(DMat3::from_rotation_y(0.4), DVec3::new(1.0, 2.0, 3.0)).unwrap();
        let centroid = DVec3::new(5.0, -1.0, 2.0);
        // A rod along CT z: variances 400 along z, 25 across.
        let axes = PrincipalAxes {
            centroid,
            axes: [DVec3::Z, DVec3::X, DVec3::Y],
            variances_mm2: [400.0, 25.0, 25.0],
        };
        let pp = PoseParameters::bone_scaled(start, centroid, &axes);
        // One unit about the long axis: gyration sqrt(50) < 10 mm, so 1/10 rad.
        let p = pp.pose(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let turn = p.rotation * start.rotation.transpose();
        let (axis, angle) = glam::DQuat::from_mat3(&turn).to_axis_angle();
        assert!((angle - 0.1).abs() < 1e-9, "{angle}");
        assert!((axis - start.rotation * DVec3::Z).length() < 1e-9);
        // About a transverse axis: gyration sqrt(425) mm.
        let q = pp.pose(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(
            (start.rotation_angle_to_deg(&q) - (1.0 / 425f64.sqrt()).to_degrees()).abs() < 1e-9
        );
        assert!((q.apply(centroid) - start.apply(centroid)).length() < 1e-9);
        let x = [0.3, -2.0, 1.1, 0.5, 0.0, -1.0];
        let back = pp.parameters(&pp.pose(&x));
        for (a, b) in x.iter().zip(back) {
            assert!((a - b).abs() < 1e-9, "{x:?} vs {back:?}");
        }
    }

    #[test]
    fn parameters_invert_pose() {
        let start = Pose::new(DMat3::from_rotation_x(-0.7), DVec3::new(3.0, 4.0, 5.0)).unwrap();
        let pp = PoseParameters::new(start, DVec3::new(-2.0, 7.0, 1.0));
        let p = [4.0, -9.0, 1.5, 2.5, -0.5, 7.0];
        let back = pp.parameters(&pp.pose(&p));
        for (a, b) in p.iter().zip(back) {
            assert!((a - b).abs() < 1e-9, "{p:?} vs {back:?}");
        }
    }
}
