//! The camera fit: a normalised direct linear transform (Hartley: points centred and scaled
//! before the 11-parameter DLT is solved by SVD), decomposed into our pinhole camera by
//! [`decompose_projection`], then refined by Levenberg-Marquardt on the reprojection error over
//! the 10 parameters of a camera without skew (focal lengths, principal point, rotation,
//! translation: an X-ray detector has square-cornered pixels, and Autoscoper's MayaCam 2.0
//! carries no skew).
//!
//! Outliers: the robust sigma is `1.4826 * median |residual component|` over the u and v
//! components of the points in the fit (the MAD estimate of a click's per-axis error); a point
//! whose 2D residual exceeds `max(outlier_sigmas * sigma, outlier_floor_px)` is flagged. With
//! [`CalibrateSettings::drop_outliers`] (the default) the flagged points are left out and the
//! camera refitted, until the flags stop changing (at most [`MAX_ROUNDS`] fits); their
//! residuals are still reported against the final camera.

use glam::{DMat3, DQuat, DVec2, DVec3};
use nalgebra::{DMatrix, SMatrix, SVector};
use serde::Serialize;

use super::{CalibrateError, PointPair};
use crate::io::calibration::projection::decompose_projection;
use crate::model::Camera;

/// Fewest marker pairs a DLT can be fitted to (11 unknowns, 2 equations a point).
pub const MIN_POINTS: usize = 6;
/// Most fits of the outlier loop.
pub const MAX_ROUNDS: usize = 5;
/// Markers whose extent across their flattest direction is below this fraction of their
/// largest extent count as coplanar (a DLT needs markers at different depths).
const COPLANAR_RATIO: f64 = 1e-3;
/// The DLT's solution is not unique when the second-smallest singular value is below this
/// fraction of the largest.
const NULL_SPACE_RATIO: f64 = 1e-9;

/// How [`calibrate`] treats outliers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CalibrateSettings {
    /// A point is an outlier when its residual exceeds this many robust sigmas.
    pub outlier_sigmas: f64,
    /// ... and this many pixels (a click within it of the fit is never an outlier).
    pub outlier_floor_px: f64,
    /// Leave outliers out and refit (else only flag them).
    pub drop_outliers: bool,
}

impl Default for CalibrateSettings {
    fn default() -> Self {
        Self {
            outlier_sigmas: 4.0,
            outlier_floor_px: 1.0,
            drop_outliers: true,
        }
    }
}

/// One marker's reprojection through the fitted camera.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointResidual {
    /// The marker.
    pub name: String,
    /// Its clicked pixel `(u, v)`.
    pub observed_px: [f64; 2],
    /// Where the camera projects its lab position.
    pub predicted_px: [f64; 2],
    /// The distance between the two (px).
    pub residual_px: f64,
    /// Flagged as an outlier (left out of the fit when outliers are dropped).
    pub outlier: bool,
}

/// A fitted camera and how well it explains the clicks.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The refined camera (no skew).
    pub camera: Camera,
    /// The camera of the normalised linear DLT alone (skew as found), before refinement.
    pub linear: Camera,
    /// Per point, in the input order.
    pub residuals: Vec<PointResidual>,
    /// RMS of the 2D residuals of the points in the fit (px).
    pub rms_px: f64,
    /// The robust per-axis sigma of the final fit (px).
    pub robust_sigma_px: f64,
    /// Residuals above this are outliers (px).
    pub outlier_threshold_px: f64,
    /// Points in the final fit.
    pub used: usize,
}

impl Calibration {
    /// The number of points flagged as outliers.
    pub fn outliers(&self) -> usize {
        self.residuals.iter().filter(|r| r.outlier).count()
    }
}

/// Fits the camera of an image `width` x `height` px to `pairs` (see the module doc).
pub fn calibrate(
    pairs: &[PointPair],
    width: u32,
    height: u32,
    settings: &CalibrateSettings,
) -> Result<Calibration, CalibrateError> {
    if pairs.len() < MIN_POINTS {
        return Err(CalibrateError::TooFew { found: pairs.len() });
    }
    check_spread(pairs)?;
    let linear = linear_camera(pairs, width, height)?;
    let mut inlier = vec![true; pairs.len()];
    let mut camera = linear;
    for round in 1..=MAX_ROUNDS {
        let used = chosen(pairs, &inlier);
        camera = refine(&camera, &used)?;
        let (_, threshold) = outlier_threshold(&camera, &used, settings);
        let flags: Vec<bool> = pairs
            .iter()
            .map(|p| residual(&camera, p) <= threshold)
            .collect();
        let kept = flags.iter().filter(|f| **f).count();
        if !settings.drop_outliers || flags == inlier || kept < MIN_POINTS || round == MAX_ROUNDS {
            break;
        }
        inlier = flags;
    }
    let used = chosen(pairs, &inlier);
    let (sigma, threshold) = outlier_threshold(&camera, &used, settings);
    let residuals: Vec<PointResidual> = pairs
        .iter()
        .map(|p| {
            let predicted = camera.project(p.lab);
            let d = residual(&camera, p);
            PointResidual {
                name: p.name.clone(),
                observed_px: p.pixel.to_array(),
                predicted_px: predicted.map_or([f64::NAN; 2], |q| q.to_array()),
                residual_px: d,
                outlier: d > threshold,
            }
        })
        .collect();
    let rms_px = rms(used.iter().map(|p| residual(&camera, p)));
    Ok(Calibration {
        camera,
        linear,
        residuals,
        rms_px,
        robust_sigma_px: sigma,
        outlier_threshold_px: threshold,
        used: used.len(),
    })
}

/// The pairs whose flag is set.
fn chosen<'a>(pairs: &'a [PointPair], flags: &[bool]) -> Vec<&'a PointPair> {
    pairs
        .iter()
        .zip(flags)
        .filter(|p| *p.1)
        .map(|p| p.0)
        .collect()
}

/// Root mean square of `values`.
pub fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    (sum / n.max(1) as f64).sqrt()
}

/// The robust per-axis sigma of `used` through `camera` and the outlier threshold it gives.
fn outlier_threshold(
    camera: &Camera,
    used: &[&PointPair],
    settings: &CalibrateSettings,
) -> (f64, f64) {
    let mut components: Vec<f64> = used
        .iter()
        .flat_map(|p| {
            let d = camera
                .project(p.lab)
                .map_or(DVec2::splat(f64::INFINITY), |q| q - p.pixel);
            [d.x.abs(), d.y.abs()]
        })
        .collect();
    components.sort_by(f64::total_cmp);
    let sigma = 1.4826 * components[components.len() / 2];
    (
        sigma,
        (settings.outlier_sigmas * sigma).max(settings.outlier_floor_px),
    )
}

/// The 2D reprojection distance of `p` (infinite behind the source).
fn residual(camera: &Camera, p: &PointPair) -> f64 {
    camera
        .project(p.lab)
        .map_or(f64::INFINITY, |q| (q - p.pixel).length())
}

/// Refuses markers in one plane (or on one line), or clicks all at one pixel.
fn check_spread(pairs: &[PointPair]) -> Result<(), CalibrateError> {
    let extents = |points: &[DVec3]| -> [f64; 3] {
        let c = points.iter().sum::<DVec3>() / points.len() as f64;
        let mut cov = DMat3::ZERO;
        for p in points {
            let d = *p - c;
            cov += DMat3::from_cols(d * d.x, d * d.y, d * d.z);
        }
        let m = nalgebra::Matrix3::from_fn(|i, j| cov.col(j)[i] / points.len() as f64);
        let mut e: Vec<f64> = m
            .symmetric_eigenvalues()
            .iter()
            .map(|v| v.max(0.0).sqrt())
            .collect();
        e.sort_by(f64::total_cmp);
        [e[0], e[1], e[2]]
    };
    let labs: Vec<DVec3> = pairs.iter().map(|p| p.lab).collect();
    let [thin, _, wide] = extents(&labs);
    if wide == 0.0 {
        return Err(CalibrateError::Degenerate(
            "all markers are at one lab position".into(),
        ));
    }
    if thin < COPLANAR_RATIO * wide {
        return Err(CalibrateError::Degenerate(format!(
            "the markers lie in one plane or on one line (spread {thin:.3e} mm across it against {wide:.1} mm along it, RMS); a calibration object needs markers at different depths"
        )));
    }
    let pixels: Vec<DVec3> = pairs.iter().map(|p| p.pixel.extend(0.0)).collect();
    let [_, narrow, broad] = extents(&pixels);
    if narrow < COPLANAR_RATIO * broad.max(1e-300) {
        return Err(CalibrateError::Degenerate(
            "the clicked pixels lie on one line or at one point".into(),
        ));
    }
    Ok(())
}

/// Centroid and the scale that brings the mean distance from it to `target`.
fn normalisation<const D: usize>(points: &[[f64; D]], target: f64) -> ([f64; D], f64) {
    let n = points.len() as f64;
    let c: [f64; D] = std::array::from_fn(|k| points.iter().map(|p| p[k]).sum::<f64>() / n);
    let mean = points
        .iter()
        .map(|p| (0..D).map(|k| (p[k] - c[k]).powi(2)).sum::<f64>().sqrt())
        .sum::<f64>()
        / n;
    (c, target / mean)
}

/// The 3x4 projection matrix of the normalised DLT (Hartley & Zisserman, algorithm 7.1).
pub fn normalised_dlt(pairs: &[PointPair]) -> Result<[[f64; 4]; 3], CalibrateError> {
    let labs: Vec<[f64; 3]> = pairs.iter().map(|p| p.lab.to_array()).collect();
    let pixels: Vec<[f64; 2]> = pairs.iter().map(|p| p.pixel.to_array()).collect();
    let (c3, s3) = normalisation(&labs, 3f64.sqrt());
    let (c2, s2) = normalisation(&pixels, 2f64.sqrt());
    let mut a = DMatrix::<f64>::zeros(2 * pairs.len(), 12);
    for (i, (x, u)) in labs.iter().zip(&pixels).enumerate() {
        let xh = [
            (x[0] - c3[0]) * s3,
            (x[1] - c3[1]) * s3,
            (x[2] - c3[2]) * s3,
            1.0,
        ];
        let (un, vn) = ((u[0] - c2[0]) * s2, (u[1] - c2[1]) * s2);
        for k in 0..4 {
            a[(2 * i, k)] = xh[k];
            a[(2 * i, 8 + k)] = -un * xh[k];
            a[(2 * i + 1, 4 + k)] = xh[k];
            a[(2 * i + 1, 8 + k)] = -vn * xh[k];
        }
    }
    // The null vector of A: the eigenvector of A^T A with the smallest eigenvalue, from the
    // SVD of A itself (better conditioned than the normal matrix).
    let svd = a.svd(false, true);
    let v_t = svd.v_t.ok_or_else(|| {
        CalibrateError::Degenerate("the DLT's singular value decomposition failed".into())
    })?;
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
    let (smallest, second) = (order[0], order[1]);
    let largest = svd.singular_values[order[order.len() - 1]];
    if svd.singular_values[second] < NULL_SPACE_RATIO * largest {
        return Err(CalibrateError::Degenerate(
            "the markers do not fix the camera (the DLT has more than one solution)".into(),
        ));
    }
    let v = v_t.row(smallest);
    let pn: [[f64; 4]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| v[4 * r + c]));
    // Undo the normalisations: P = T2^-1 Pn T3.
    let t2_inv = |r: usize, row: [f64; 4], last: [f64; 4]| -> [f64; 4] {
        if r < 2 {
            std::array::from_fn(|k| row[k] / s2 + c2[r] * last[k])
        } else {
            row
        }
    };
    let mut p = [[0.0; 4]; 3];
    for r in 0..3 {
        let row = t2_inv(r, pn[r], pn[2]);
        for k in 0..3 {
            p[r][k] = row[k] * s3;
        }
        p[r][3] = row[3] - s3 * (0..3).map(|k| row[k] * c3[k]).sum::<f64>();
    }
    Ok(p)
}

/// The camera of the normalised DLT, with every marker in front of the source.
fn linear_camera(pairs: &[PointPair], width: u32, height: u32) -> Result<Camera, CalibrateError> {
    let p = normalised_dlt(pairs)?;
    let camera = decompose_projection(&p, width, height)?;
    if pairs.iter().any(|q| camera.to_camera(q.lab).z <= 0.0) {
        return Err(CalibrateError::Degenerate(
            "the linear fit puts markers behind the source; check the pairing and the pixel convention (u right, v down)".into(),
        ));
    }
    Ok(camera)
}

/// Camera parameters refined: `fx, fy, cx, cy`, a rotation vector applied before the base
/// rotation, `t`.
type Params = SVector<f64, 10>;

/// The camera of `params` about `base` (skew zero), unchecked.
fn camera_of(params: &Params, base: DMat3, like: &Camera) -> Camera {
    let k = DMat3::from_cols(
        DVec3::new(params[0], 0.0, 0.0),
        DVec3::new(0.0, params[1], 0.0),
        DVec3::new(params[2], params[3], 1.0),
    );
    let w = DVec3::new(params[4], params[5], params[6]);
    let r = DMat3::from_quat(DQuat::from_scaled_axis(w)) * base;
    Camera {
        k,
        r,
        t: DVec3::new(params[7], params[8], params[9]),
        ..*like
    }
}

/// The residual vector (u, v per point) of `camera`; `None` when a point is behind it.
fn residuals(camera: &Camera, used: &[&PointPair]) -> Option<Vec<f64>> {
    let mut out = Vec::with_capacity(2 * used.len());
    for p in used {
        let q = camera.project(p.lab)? - p.pixel;
        out.extend([q.x, q.y]);
    }
    Some(out)
}

/// Levenberg-Marquardt on the reprojection error of `used` from `start` (its skew dropped),
/// with a central-difference Jacobian.
fn refine(start: &Camera, used: &[&PointPair]) -> Result<Camera, CalibrateError> {
    let f = start.focal_px();
    let c = start.principal_point();
    let mut base = start.r;
    let mut x = Params::from_column_slice(&[
        f.x, f.y, c.x, c.y, 0.0, 0.0, 0.0, start.t.x, start.t.y, start.t.z,
    ]);
    let cost = |x: &Params, base: DMat3| -> f64 {
        residuals(&camera_of(x, base, start), used)
            .map_or(f64::INFINITY, |r| r.iter().map(|v| v * v).sum())
    };
    let mut current = cost(&x, base);
    if !current.is_finite() {
        return Err(CalibrateError::Degenerate(
            "markers lie behind the source of the linear fit".into(),
        ));
    }
    let t_scale = start.t.length().max(1.0);
    let steps = [
        1e-6 * f.x,
        1e-6 * f.y,
        1e-4,
        1e-4,
        1e-7,
        1e-7,
        1e-7,
        1e-7 * t_scale,
        1e-7 * t_scale,
        1e-7 * t_scale,
    ];
    let mut lambda = 1e-3;
    for _ in 0..200 {
        let r0 = residuals(&camera_of(&x, base, start), used).unwrap_or_default();
        let mut jt_j = SMatrix::<f64, 10, 10>::zeros();
        let mut jt_r = Params::zeros();
        let mut columns: Vec<Vec<f64>> = Vec::with_capacity(10);
        for (j, h) in steps.iter().enumerate() {
            let (mut plus, mut minus) = (x, x);
            plus[j] += h;
            minus[j] -= h;
            let rp = residuals(&camera_of(&plus, base, start), used);
            let rm = residuals(&camera_of(&minus, base, start), used);
            let (Some(rp), Some(rm)) = (rp, rm) else {
                return Err(CalibrateError::Degenerate(
                    "the fit moved markers behind the source".into(),
                ));
            };
            columns.push(
                rp.iter()
                    .zip(&rm)
                    .map(|(a, b)| (a - b) / (2.0 * h))
                    .collect(),
            );
        }
        for a in 0..10 {
            jt_r[a] = columns[a].iter().zip(&r0).map(|(j, r)| j * r).sum();
            for b in a..10 {
                let v: f64 = columns[a].iter().zip(&columns[b]).map(|(p, q)| p * q).sum();
                jt_j[(a, b)] = v;
                jt_j[(b, a)] = v;
            }
        }
        let mut improved = false;
        while lambda < 1e12 {
            let mut m = jt_j;
            for d in 0..10 {
                m[(d, d)] += lambda * jt_j[(d, d)].max(1e-12);
            }
            let Some(step) = m.cholesky().map(|ch| ch.solve(&(-jt_r))) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = x + step;
            let next = cost(&candidate, base);
            if next < current {
                let converged = current - next <= 1e-14 * current.max(1e-300);
                x = candidate;
                current = next;
                lambda = (lambda * 0.3).max(1e-12);
                improved = !converged;
                break;
            }
            lambda *= 10.0;
        }
        // Fold the rotation increment into the base so the vector stays small.
        base = camera_of(&x, base, start).r;
        x[4] = 0.0;
        x[5] = 0.0;
        x[6] = 0.0;
        if !improved {
            break;
        }
    }
    let fitted = camera_of(&x, base, start);
    Ok(Camera::new(
        fitted.k,
        fitted.r,
        fitted.t,
        start.width,
        start.height,
    )?)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// An oblique camera 900 mm from the origin with unequal focal lengths, an off-centre
    /// principal point and no skew.
    pub(crate) fn oblique_camera() -> Camera {
        let forward = DVec3::new(0.4, -0.2, 1.0);
        let mut cam = Camera::aimed(
            -forward.normalize() * 900.0,
            forward,
            DVec3::Y,
            6100.0,
            1760,
        )
        .unwrap();
        cam.k.y_axis.y = 6150.0;
        cam.k.z_axis = DVec3::new(810.0, 870.0, 1.0);
        cam.height = 1600;
        cam
    }

    /// A 5x5x5 grid of markers 40 mm apart about the lab origin, seen by `camera`.
    fn grid(camera: &Camera) -> Vec<PointPair> {
        let mut out = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                for k in 0..5 {
                    let lab = DVec3::new(i as f64, j as f64, k as f64) * 40.0 - 80.0;
                    out.push(PointPair {
                        name: format!("m{i}{j}{k}"),
                        lab,
                        pixel: camera.project(lab).unwrap(),
                    });
                }
            }
        }
        out
    }

    #[test]
    fn exact_clicks_give_the_camera_back() {
        let truth = oblique_camera();
        let pairs = grid(&truth);
        let fit = calibrate(&pairs, truth.width, truth.height, &Default::default()).unwrap();
        assert!(fit.rms_px < 1e-6, "{}", fit.rms_px);
        assert!((fit.camera.center() - truth.center()).length() < 1e-4);
        assert!((fit.camera.focal_px() - truth.focal_px()).length() < 1e-3);
        assert!((fit.linear.center() - truth.center()).length() < 1e-4);
        assert_eq!(fit.outliers(), 0);
        assert_eq!(fit.used, pairs.len());
    }

    #[test]
    fn a_misclick_is_flagged_and_left_out() {
        let truth = oblique_camera();
        let mut pairs = grid(&truth);
        // Deterministic sub-pixel click errors, and one click 15 px off.
        for (i, p) in pairs.iter_mut().enumerate() {
            let a = i as f64 * 2.399;
            p.pixel += DVec2::new(a.cos(), a.sin()) * 0.3;
        }
        pairs[17].pixel += DVec2::new(12.0, -9.0);
        let fit = calibrate(&pairs, truth.width, truth.height, &Default::default()).unwrap();
        let flagged: Vec<&str> = fit
            .residuals
            .iter()
            .filter(|r| r.outlier)
            .map(|r| r.name.as_str())
            .collect();
        assert_eq!(flagged, [pairs[17].name.as_str()]);
        assert_eq!(fit.used, pairs.len() - 1);
        assert!(fit.residuals[17].residual_px > 14.0);
        assert!(fit.rms_px < 0.4, "{}", fit.rms_px);
        let kept = calibrate(
            &pairs,
            truth.width,
            truth.height,
            &CalibrateSettings {
                drop_outliers: false,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(kept.used, pairs.len());
        assert!(kept.rms_px > fit.rms_px);
    }

    #[test]
    fn refuses_too_few_and_coplanar_markers() {
        let truth = oblique_camera();
        let pairs = grid(&truth);
        assert!(matches!(
            calibrate(&pairs[..5], 10, 10, &Default::default()),
            Err(CalibrateError::TooFew { found: 5 })
        ));
        let flat: Vec<PointPair> = pairs.iter().filter(|p| p.lab.z == 0.0).cloned().collect();
        let e = calibrate(&flat, 1760, 1600, &Default::default()).unwrap_err();
        assert!(e.to_string().contains("one plane"), "{e}");
        let mut same = pairs.clone();
        for p in &mut same {
            p.pixel = DVec2::new(3.0, 4.0);
        }
        let e = calibrate(&same, 1760, 1600, &Default::default()).unwrap_err();
        assert!(e.to_string().contains("clicked pixels"), "{e}");
    }

    #[test]
    fn mirrored_clicks_are_refused() {
        // v counted up instead of down: no camera in front of the markers explains them.
        let truth = oblique_camera();
        let mut pairs = grid(&truth);
        for p in &mut pairs {
            p.pixel.y = 1599.0 - p.pixel.y;
        }
        let e = calibrate(&pairs, 1760, 1600, &Default::default()).unwrap_err();
        assert!(e.to_string().contains("behind the source"), "{e}");
    }
}
