//! The turn about a bone's long axis that a search leaves out: a tracked frame's first
//! pyramid level barely sees that turn, and with
//! [`super::RegistrationSettings::lock_long_axis_first_level`] its CMA-ES search keeps the
//! turn its start has, every candidate's rotation losing its component about the axis.

use glam::{DMat3, DVec3};

use crate::optim::PoseParameters;

/// The turn about the bone's long axis a search leaves out ([`super::RegistrationSettings::lock_long_axis_first_level`]): each
/// parameter vector's rotation loses its component about that axis.
pub(super) struct LongAxisLock {
    /// The long axis (unit, lab) and the parameters' rotation basis with its inverse;
    /// `None` when nothing is locked.
    axis: Option<(DVec3, DMat3, DMat3)>,
}

impl LongAxisLock {
    /// The lock of the turn about `axis_lab` (unit, lab; `None`: nothing locked) for a
    /// search with parameters `params`.
    pub(super) fn new(axis_lab: Option<DVec3>, params: &PoseParameters) -> Self {
        let basis = params.rotation_basis;
        Self {
            axis: axis_lab.map(|axis| (axis, basis, basis.inverse())),
        }
    }

    /// `p` without its turn about the locked axis.
    pub(super) fn apply(&self, p: &[f64]) -> Vec<f64> {
        let mut out = p.to_vec();
        if let Some((axis, basis, inverse)) = self.axis
            && out.len() >= 3
        {
            let turn = basis * DVec3::new(out[0], out[1], out[2]);
            let kept = inverse * (turn - axis * turn.dot(axis));
            out[..3].copy_from_slice(&kept.to_array());
        }
        out
    }

    /// [`Self::apply`] to every vector of `population`.
    pub(super) fn apply_all(&self, population: &[Vec<f64>]) -> Vec<Vec<f64>> {
        population.iter().map(|p| self.apply(p)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Pose;
    use crate::track::RegistrationSettings;

    #[test]
    fn a_locked_turn_loses_only_its_part_about_the_axis() {
        let axis = DVec3::new(0.3, 0.9, 0.1).normalize();
        let start = Pose::new(DMat3::from_rotation_y(0.4), DVec3::new(1.0, 2.0, 3.0)).unwrap();
        let mut params = PoseParameters::new(start, DVec3::new(5.0, -1.0, 2.0));
        let p = [2.0, -1.0, 3.0, 0.5, 0.2, -0.4];
        // Degrees about lab axes, and a skewed basis such as bone-scaled units give.
        for basis in [
            DMat3::IDENTITY,
            DMat3::from_cols(
                DVec3::new(4.0, 0.5, 0.0),
                DVec3::new(0.0, 0.3, 0.1),
                DVec3::new(0.2, 0.0, 0.25),
            ),
        ] {
            params.rotation_basis = basis;
            let q = LongAxisLock::new(Some(axis), &params).apply(&p);
            let turn = |v: &[f64]| basis * DVec3::new(v[0], v[1], v[2]);
            assert!(turn(&q).dot(axis).abs() < 1e-12, "{q:?}");
            let removed = turn(&p) - turn(&q);
            assert!(removed.cross(axis).length() < 1e-12, "{removed:?}");
            assert_eq!(q[3..], p[3..]);
            assert_eq!(LongAxisLock::new(None, &params).apply(&p), p.to_vec());
        }
    }

    #[test]
    fn first_frames_and_retries_search_the_long_axis_freely() {
        let locked = RegistrationSettings {
            lock_long_axis_first_level: true,
            ..RegistrationSettings::default()
        };
        assert!(!locked.wide().lock_long_axis_first_level);
        assert!(!locked.for_frame(0).lock_long_axis_first_level);
        assert!(locked.for_frame(1).lock_long_axis_first_level);
    }
}
