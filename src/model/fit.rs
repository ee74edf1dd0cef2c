//! Geometric fits on point clouds (CT mm): principal axes (PCA of the points' covariance) and
//! least-squares spheres (an algebraic fit refined by Gauss-Newton on the geometric distance).
//! The bone model's principal axes, the optimiser's rotation units and the landmark
//! suggestions of [`crate::kinematics::suggest`] are built from these.

use glam::DVec3;
use nalgebra::{Matrix3, Matrix4, SymmetricEigen, Vector4};
use serde::{Deserialize, Serialize};

/// Why a fit cannot be made to a point cloud.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PointCloudError {
    /// The fit needs more points than it was given.
    #[error("{what} needs at least {needed} points, got {count}")]
    TooFewPoints {
        /// What was being computed.
        what: &'static str,
        /// Points available.
        count: usize,
        /// Points needed.
        needed: usize,
    },
    /// The points do not determine the fit (all on a plane, no real sphere, no convergence).
    #[error("{what} is degenerate: {why}")]
    Degenerate {
        /// What was being fitted.
        what: &'static str,
        /// Why it failed.
        why: &'static str,
    },
}

impl PointCloudError {
    /// A [`PointCloudError::Degenerate`] for `what` with the reason `why`.
    fn degenerate(what: &'static str, why: &'static str) -> Self {
        Self::Degenerate { what, why }
    }

    /// `Ok` when `points` holds the four points both fits need at the least, else a
    /// [`PointCloudError::TooFewPoints`] for `what`.
    fn at_least_four(points: &[DVec3], what: &'static str) -> Result<(), Self> {
        if points.len() < 4 {
            return Err(Self::TooFewPoints {
                what,
                count: points.len(),
                needed: 4,
            });
        }
        Ok(())
    }
}

/// Principal axes of a point cloud (CT frame, mm).
///
/// Raw fits ([`principal_axes`]) hold the eigenvectors of the covariance sorted by decreasing
/// variance, each signed so that its largest-magnitude component is positive and `axes[2] =
/// axes[0] x axes[1]` (right-handed, deterministic). [`PrincipalAxes::oriented`] re-signs and
/// reorders them anatomically; see there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PrincipalAxes {
    /// Mean of the points (CT mm).
    pub centroid: DVec3,
    /// Unit axes (CT frame), right-handed.
    pub axes: [DVec3; 3],
    /// Variance of the points along each axis (mm^2), in the order of `axes`.
    pub variances_mm2: [f64; 3],
}

impl PrincipalAxes {
    /// The axes in anatomical order: `axes[0]` the long axis (largest variance) pointing to
    /// the side of `proximal`; `axes[1]` whichever of the two minor axes is more parallel to
    /// `right`, pointing to its side; `axes[2] = axes[0] x axes[1]`. With `proximal` the
    /// bone's proximal direction and `right` the subject's right, these are the Y, Z and X
    /// axes of the principal-axes fallback frame (see `docs/KINEMATICS.md`).
    pub fn oriented(&self, proximal: DVec3, right: DVec3) -> Self {
        let long = signed_toward(self.axes[0], proximal);
        let (minor, other) = if self.axes[1].dot(right).abs() >= self.axes[2].dot(right).abs() {
            (1, 2)
        } else {
            (2, 1)
        };
        let side = signed_toward(self.axes[minor], right);
        Self {
            centroid: self.centroid,
            axes: [long, side, long.cross(side)],
            variances_mm2: [
                self.variances_mm2[0],
                self.variances_mm2[minor],
                self.variances_mm2[other],
            ],
        }
    }

    /// Signed distance of `p` from the centroid along axis `k` (mm).
    pub fn coordinate(&self, p: DVec3, k: usize) -> f64 {
        (p - self.centroid).dot(self.axes[k])
    }
}

/// `v` or `-v`, whichever has a non-negative dot product with `toward`.
fn signed_toward(v: DVec3, toward: DVec3) -> DVec3 {
    if v.dot(toward) < 0.0 { -v } else { v }
}

/// Principal axes of `points` (CT mm): centroid, covariance eigenvectors sorted by decreasing
/// variance, signed as described at [`PrincipalAxes`]. Needs at least 4 points.
pub fn principal_axes(points: &[DVec3]) -> Result<PrincipalAxes, PointCloudError> {
    PointCloudError::at_least_four(points, "principal axes")?;
    let n = points.len() as f64;
    let centroid = points.iter().copied().sum::<DVec3>() / n;
    let mut cov = Matrix3::<f64>::zeros();
    for p in points {
        let d = *p - centroid;
        let d = nalgebra::Vector3::new(d.x, d.y, d.z);
        cov += d * d.transpose();
    }
    cov /= n;
    let eigen = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let axis = |k: usize| {
        let c = eigen.eigenvectors.column(order[k]);
        let v = DVec3::new(c[0], c[1], c[2]).normalize();
        // Deterministic sign: the largest-magnitude component positive.
        let big = v.abs().max_element();
        if v.to_array()
            .iter()
            .find(|c| c.abs() == big)
            .is_some_and(|&c| c < 0.0)
        {
            -v
        } else {
            v
        }
    };
    let (a0, a1) = (axis(0), axis(1));
    Ok(PrincipalAxes {
        centroid,
        axes: [a0, a1, a0.cross(a1)],
        variances_mm2: order.map(|k| eigen.eigenvalues[k].max(0.0)),
    })
}

/// A sphere fitted to points (CT mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sphere {
    /// Centre (CT mm).
    pub centre: DVec3,
    /// Radius (mm).
    pub radius_mm: f64,
    /// Root-mean-square distance of the points from the sphere (mm).
    pub rms_mm: f64,
}

/// Gauss-Newton iterations of the geometric refinement; it converges in a handful on the
/// caps an articular surface gives, the rest is a safety margin.
const SPHERE_ITERATIONS: usize = 50;

/// Least-squares sphere through `points` (CT mm): the algebraic fit `|p|^2 = 2 c.p + d`
/// (linear, on points centred first for conditioning) gives the start; Gauss-Newton on the
/// geometric residuals `|p - c| - r` refines it, so a partial cap (an articular surface) is
/// fitted without the algebraic fit's bias. Needs at least 4 points not on one plane.
pub fn fit_sphere(points: &[DVec3]) -> Result<Sphere, PointCloudError> {
    PointCloudError::at_least_four(points, "sphere fit")?;
    let mean = points.iter().copied().sum::<DVec3>() / points.len() as f64;
    // Algebraic fit on q = p - mean: |q|^2 = 2 c.q + d, unknowns (c, d).
    let mut ata = Matrix4::<f64>::zeros();
    let mut atb = Vector4::<f64>::zeros();
    for p in points {
        let q = *p - mean;
        let row = Vector4::new(2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 1.0);
        ata += row * row.transpose();
        atb += row * q.length_squared();
    }
    let sol = ata
        .lu()
        .solve(&atb)
        .ok_or_else(|| PointCloudError::degenerate("sphere fit", "the points lie on a plane"))?;
    let mut c = DVec3::new(sol[0], sol[1], sol[2]);
    let r2 = sol[3] + c.length_squared();
    if !(r2.is_finite() && r2 > 0.0) {
        return Err(PointCloudError::degenerate(
            "sphere fit",
            "no real sphere fits the points",
        ));
    }
    let mut r = r2.sqrt();
    for _ in 0..SPHERE_ITERATIONS {
        let mut jtj = Matrix4::<f64>::zeros();
        let mut jtr = Vector4::<f64>::zeros();
        for p in points {
            let d = (*p - mean) - c;
            let len = d.length();
            if len == 0.0 {
                continue;
            }
            let u = d / len;
            // Residual len - r; its gradient in (c, r) is (-u, -1).
            let j = Vector4::new(-u.x, -u.y, -u.z, -1.0);
            jtj += j * j.transpose();
            jtr += j * (len - r);
        }
        let Some(step) = jtj.lu().solve(&(-jtr)) else {
            break;
        };
        c += DVec3::new(step[0], step[1], step[2]);
        r += step[3];
        if step.norm() < 1e-10 {
            break;
        }
    }
    let ss: f64 = points
        .iter()
        .map(|p| ((*p - mean - c).length() - r).powi(2))
        .sum();
    let sphere = Sphere {
        centre: c + mean,
        radius_mm: r.abs(),
        rms_mm: (ss / points.len() as f64).sqrt(),
    };
    if !(sphere.centre.is_finite() && sphere.radius_mm.is_finite()) {
        return Err(PointCloudError::degenerate(
            "sphere fit",
            "did not converge",
        ));
    }
    Ok(sphere)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn principal_axes_of_a_box_of_points() {
        // A 40 x 10 x 4 lattice along a rotated frame: axes and variances are known.
        let r = glam::DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.8);
        let mut pts = Vec::new();
        for i in -20..=20 {
            for j in -5..=5 {
                for k in -2..=2 {
                    pts.push(r * DVec3::new(i as f64, j as f64, k as f64) + DVec3::splat(7.0));
                }
            }
        }
        let pa = principal_axes(&pts).unwrap();
        assert!((pa.centroid - DVec3::splat(7.0)).length() < 1e-9);
        assert!(pa.axes[0].dot(r.x_axis).abs() > 1.0 - 1e-9);
        assert!(pa.axes[1].dot(r.y_axis).abs() > 1.0 - 1e-9);
        assert!((pa.axes[0].cross(pa.axes[1]) - pa.axes[2]).length() < 1e-12);
        // Variance of -20..=20 is 20*21/3 = 140.
        assert!((pa.variances_mm2[0] - 140.0).abs() < 1e-6);
        let o = pa.oriented(-r.x_axis, r.z_axis);
        assert!(
            o.axes[0].dot(r.x_axis) < -1.0 + 1e-9,
            "long axis to proximal"
        );
        assert!(
            o.axes[1].dot(r.z_axis) > 1.0 - 1e-9,
            "minor axis nearest right"
        );
        assert_eq!(o.variances_mm2[1], pa.variances_mm2[2]);
        assert!(principal_axes(&pts[..3]).is_err());
    }

    #[test]
    fn sphere_fit_recovers_a_cap() {
        // A 60-degree cap of a sphere of radius 11 mm, with +-0.2 mm deterministic ripple.
        let centre = DVec3::new(-12.0, 30.0, 100.0);
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..40 {
                let polar = (i as f64 / 19.0) * 60f64.to_radians();
                let az = j as f64 / 40.0 * std::f64::consts::TAU;
                let ripple = 0.2 * ((i * 7 + j * 3) as f64).sin();
                let dir = DVec3::new(polar.sin() * az.cos(), polar.sin() * az.sin(), polar.cos());
                pts.push(centre + dir * (11.0 + ripple));
            }
        }
        let s = fit_sphere(&pts).unwrap();
        assert!((s.centre - centre).length() < 0.1, "{s:?}");
        assert!((s.radius_mm - 11.0).abs() < 0.1, "{s:?}");
        assert!(s.rms_mm < 0.2 && s.rms_mm > 0.05, "{s:?}");
        let flat: Vec<DVec3> = (0..10)
            .map(|i| DVec3::new(i as f64, (i * i) as f64, 0.0))
            .collect();
        assert!(fit_sphere(&flat).is_err());
    }
}
