//! Small-motion arithmetic for tracking: the lab-frame motion between two poses of a bone, a
//! fraction of such a motion about the bone's centroid (to place a view exposed later than the
//! reference view), and constant-velocity prediction.

use glam::{DMat3, DQuat, DVec3};

use crate::model::{Pose, Study};

/// The lab-frame motion `D` with `D * from = to`.
pub fn motion_between(from: &Pose, to: &Pose) -> Pose {
    to.then_after(&from.inverse())
}

/// The fraction `s` of motion `d` for a bone whose centroid is at `pivot` (lab mm): the
/// rotation angle scaled by `s` about the same axis through the pivot, and the pivot's
/// displacement scaled by `s`. `s = 1` gives `d` itself, `s = 0` the identity.
pub fn fraction_of_motion(d: &Pose, s: f64, pivot: DVec3) -> Pose {
    let (axis, angle) = DQuat::from_mat3(&d.rotation).normalize().to_axis_angle();
    let rotation = if angle.abs() > 1e-15 {
        DMat3::from_axis_angle(axis, angle * s)
    } else {
        DMat3::IDENTITY
    };
    let shift = (d.apply(pivot) - pivot) * s;
    Pose {
        rotation,
        translation: pivot - rotation * pivot + shift,
    }
}

/// Per view of `study`, the time from the first view's exposure to that view's, in frame
/// periods (0 for the first view; 0.5 for a view exposed half a frame later).
pub fn exposure_fractions(study: &Study) -> Vec<f64> {
    let t0 = study.views.first().map_or(0.0, |v| v.time_offset_s);
    study
        .views
        .iter()
        .map(|v| (v.time_offset_s - t0) * study.frame_rate_hz)
        .collect()
}

/// Per view of `study`, the motion of a bone moving by `velocity` per frame (centroid at
/// `pivot`, lab mm) between the first view's exposure and that view's.
pub fn exposure_lags(study: &Study, velocity: &Pose, pivot: DVec3) -> Vec<Pose> {
    exposure_fractions(study)
        .into_iter()
        .map(|f| fraction_of_motion(velocity, f, pivot))
        .collect()
}

/// The motion per frame (forward in time) of a bone that moved from `earlier` to `later`
/// over `frames` frame periods (negative when `earlier` is the later frame, as when tracking
/// backwards); `pivot_ct` is its centroid (CT mm).
pub fn velocity_between(earlier: &Pose, later: &Pose, frames: f64, pivot_ct: DVec3) -> Pose {
    fraction_of_motion(
        &motion_between(earlier, later),
        1.0 / frames,
        earlier.apply(pivot_ct),
    )
}

/// The size of a motion for a bone with centroid `pivot`: rotation angle (deg) and the pivot's
/// displacement (mm).
pub fn motion_size(d: &Pose, pivot: DVec3) -> (f64, f64) {
    (
        Pose::IDENTITY.rotation_angle_to_deg(d),
        (d.apply(pivot) - pivot).length(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractions_compose_and_keep_the_pivot_path() {
        let pivot = DVec3::new(10.0, 5.0, 800.0);
        let d = Pose::rotation_about(DVec3::new(0.2, 0.1, 1.0), 0.2, pivot)
            .then_after(&Pose::from_translation(DVec3::new(1.0, 2.0, -1.0)));
        let whole = fraction_of_motion(&d, 1.0, pivot);
        assert!(whole.rotation.abs_diff_eq(d.rotation, 1e-12));
        assert!((whole.apply(pivot) - d.apply(pivot)).length() < 1e-9);
        let half = fraction_of_motion(&d, 0.5, pivot);
        let twice = half.then_after(&half);
        assert!(twice.rotation.abs_diff_eq(d.rotation, 1e-12));
        let (deg, mm) = motion_size(&half, pivot);
        assert!((deg - 0.2f64.to_degrees() / 2.0).abs() < 1e-9);
        assert!((mm - (d.apply(pivot) - pivot).length() / 2.0).abs() < 1e-9);
        let a = Pose::from_translation(DVec3::X);
        let b = Pose::rotation_about(DVec3::Y, 0.3, DVec3::ZERO);
        assert!(
            motion_between(&a, &b)
                .then_after(&a)
                .matrix()
                .abs_diff_eq(b.matrix(), 1e-12)
        );
    }
}
