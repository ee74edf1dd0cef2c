//! Horn's closed-form absolute orientation with unit quaternions (Horn 1987, JOSA A 4:629):
//! the rigid transform that best maps one set of corresponding points onto another in the
//! least-squares sense, and its fiducial registration error (FRE).

use glam::{DMat3, DQuat, DVec3};
use nalgebra::{Matrix3, Matrix4, SymmetricEigen};

use crate::model::Pose;

/// Relative size of the second principal spread of the source points below which they count
/// as collinear (the rotation about their line would be undetermined).
const COLLINEAR_RATIO: f64 = 1e-6;

/// Why a rigid fit could not be made.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq, Eq)]
pub enum FitError {
    /// Fewer than three point pairs.
    #[error("a rigid fit needs at least 3 point pairs, got {0}")]
    TooFewPoints(usize),
    /// The two point lists differ in length.
    #[error("{from} source points but {to} target points")]
    CountMismatch {
        /// Source points.
        from: usize,
        /// Target points.
        to: usize,
    },
    /// All points lie on one line: the rotation about it is undetermined.
    #[error("the points are collinear: the rotation about their line is undetermined")]
    Collinear,
    /// A coordinate is NaN or infinite.
    #[error("a point is not finite")]
    NotFinite,
}

/// A rigid fit `to_i ~ pose.apply(from_i)` and how well it fits.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidFit {
    /// The transform from the `from` frame to the `to` frame (mm), e.g. CT -> lab.
    pub pose: Pose,
    /// Distance (mm) between `pose.apply(from_i)` and `to_i`, per point.
    pub residuals_mm: Vec<f64>,
    /// Fiducial registration error: root mean square of the residuals (mm).
    pub fre_mm: f64,
}

/// The least-squares rigid transform taking `from[i]` onto `to[i]` (same units, mm) by Horn's
/// quaternion method: the rotation is the eigenvector of the largest eigenvalue of Horn's 4x4
/// matrix built from the cross-covariance of the centred points; the translation maps the
/// centroids onto each other. Needs at least three pairs not all on one line.
pub fn horn_fit(from: &[DVec3], to: &[DVec3]) -> Result<RigidFit, FitError> {
    if from.len() != to.len() {
        return Err(FitError::CountMismatch {
            from: from.len(),
            to: to.len(),
        });
    }
    if from.len() < 3 {
        return Err(FitError::TooFewPoints(from.len()));
    }
    if from.iter().chain(to).any(|p| !p.is_finite()) {
        return Err(FitError::NotFinite);
    }
    let n = from.len() as f64;
    let ca = from.iter().sum::<DVec3>() / n;
    let cb = to.iter().sum::<DVec3>() / n;
    let mut s = Matrix3::<f64>::zeros();
    let mut spread = Matrix3::<f64>::zeros();
    for (a, b) in from.iter().zip(to) {
        let (a, b) = (*a - ca, *b - cb);
        let (va, vb) = (
            nalgebra::Vector3::new(a.x, a.y, a.z),
            nalgebra::Vector3::new(b.x, b.y, b.z),
        );
        s += va * vb.transpose();
        spread += va * va.transpose();
    }
    let mut spreads = SymmetricEigen::new(spread).eigenvalues;
    spreads
        .as_mut_slice()
        .sort_by(|x, y| y.partial_cmp(x).unwrap_or(std::cmp::Ordering::Equal));
    if spreads[1] <= COLLINEAR_RATIO * COLLINEAR_RATIO * spreads[0].max(f64::MIN_POSITIVE) {
        return Err(FitError::Collinear);
    }
    let (sxx, sxy, sxz) = (s[(0, 0)], s[(0, 1)], s[(0, 2)]);
    let (syx, syy, syz) = (s[(1, 0)], s[(1, 1)], s[(1, 2)]);
    let (szx, szy, szz) = (s[(2, 0)], s[(2, 1)], s[(2, 2)]);
    #[rustfmt::skip]
    let horn = Matrix4::new(
        sxx + syy + szz, syz - szy,        szx - sxz,        sxy - syx,
        syz - szy,       sxx - syy - szz,  sxy + syx,        szx + sxz,
        szx - sxz,       sxy + syx,        -sxx + syy - szz, syz + szy,
        sxy - syx,       szx + sxz,        syz + szy,        -sxx - syy + szz,
    );
    let eigen = SymmetricEigen::new(horn);
    let best = eigen.eigenvalues.imax();
    let q = eigen.eigenvectors.column(best);
    // Horn's quaternion is (w, x, y, z).
    let rotation = DMat3::from_quat(DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize());
    let pose = Pose::new(rotation, cb - rotation * ca).map_err(|_| FitError::NotFinite)?;
    let residuals_mm: Vec<f64> = from
        .iter()
        .zip(to)
        .map(|(a, b)| (pose.apply(*a) - *b).length())
        .collect();
    let fre_mm = (residuals_mm.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    Ok(RigidFit {
        pose,
        residuals_mm,
        fre_mm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::ChaCha8Rng;
    use rand_chacha::rand_core::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn beads() -> Vec<DVec3> {
        vec![
            DVec3::new(-25.0, -1.0, -17.0),
            DVec3::new(-6.0, -10.0, -42.0),
            DVec3::new(-19.0, 7.0, -125.0),
            DVec3::new(-33.0, 1.0, -248.0),
            DVec3::new(9.0, 25.0, 12.0),
        ]
    }

    fn known() -> Pose {
        let r = DMat3::from_axis_angle(DVec3::new(0.3, -0.8, 0.5).normalize(), 2.4);
        Pose::new(r, DVec3::new(120.0, -40.5, 700.25)).unwrap()
    }

    #[test]
    fn recovers_an_exact_transform() {
        let truth = known();
        let from = beads();
        let to: Vec<DVec3> = from.iter().map(|p| truth.apply(*p)).collect();
        let fit = horn_fit(&from, &to).unwrap();
        // Matrices compared entry by entry: the angle's acos loses precision near 0.
        assert!(fit.pose.rotation.abs_diff_eq(truth.rotation, 1e-12));
        assert!((fit.pose.translation - truth.translation).length() < 1e-9);
        assert!(fit.fre_mm < 1e-9, "{}", fit.fre_mm);
        // Three points are enough.
        let fit3 = horn_fit(&from[..3], &to[..3]).unwrap();
        assert!(fit3.pose.rotation.abs_diff_eq(truth.rotation, 1e-12));
        assert!(fit3.fre_mm < 1e-9, "{}", fit3.fre_mm);
    }

    #[test]
    fn noise_gives_a_close_pose_and_the_fre_of_the_noise() {
        let truth = known();
        let from = beads();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let normal = Normal::new(0.0, 0.1).unwrap();
        let mut noise = || {
            DVec3::new(
                normal.sample(&mut rng),
                normal.sample(&mut rng),
                normal.sample(&mut rng),
            )
        };
        let to: Vec<DVec3> = from.iter().map(|p| truth.apply(*p) + noise()).collect();
        let fit = horn_fit(&from, &to).unwrap();
        println!(
            "noise 0.1 mm/axis: FRE {:.3} mm, rotation error {:.4} deg",
            fit.fre_mm,
            fit.pose.rotation_angle_to_deg(&truth)
        );
        // 0.1 mm per axis, 6 of 15 degrees of freedom fitted: FRE ~ 0.17 * sqrt(9/15).
        assert!(fit.fre_mm > 0.03 && fit.fre_mm < 0.25, "{}", fit.fre_mm);
        assert!(fit.pose.rotation_angle_to_deg(&truth) < 0.2);
        let centroid = from.iter().sum::<DVec3>() / from.len() as f64;
        let err = (fit.pose.apply(centroid) - truth.apply(centroid)).length();
        assert!(err < 0.2, "centroid off by {err} mm");
        // The least-squares property: the truth itself fits no better.
        let truth_rms = (from
            .iter()
            .zip(&to)
            .map(|(a, b)| (truth.apply(*a) - *b).length_squared())
            .sum::<f64>()
            / from.len() as f64)
            .sqrt();
        assert!(fit.fre_mm <= truth_rms + 1e-12);
    }

    #[test]
    fn refuses_too_few_collinear_or_mismatched_points() {
        let a = beads();
        assert_eq!(horn_fit(&a[..2], &a[..2]), Err(FitError::TooFewPoints(2)));
        assert!(matches!(
            horn_fit(&a, &a[..4]),
            Err(FitError::CountMismatch { from: 5, to: 4 })
        ));
        let line: Vec<DVec3> = (0..4).map(|i| DVec3::splat(i as f64)).collect();
        assert_eq!(horn_fit(&line, &line), Err(FitError::Collinear));
        let mut bad = a.clone();
        bad[1].y = f64::NAN;
        assert_eq!(horn_fit(&bad, &a), Err(FitError::NotFinite));
    }
}
