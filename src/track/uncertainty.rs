//! How sure a registered pose is, per degree of freedom: the standard deviation of the three
//! rotations about the bone's principal axes (long axis first, deg) and the three
//! translations of its centroid along them (mm), from the curvature of the cost at the pose.
//!
//! Method (`docs/UNCERTAINTY.md`): the cost of each view is sampled on a finite-difference
//! stencil around the pose at the registration's finest level (the long-axis polish's), 43
//! poses rendered as one batch, steps that move the bone's voxels by [`STEP_MM`] RMS. Each
//! view's cost `c = 1 - similarity` is read as a scaled negative log-likelihood: for a
//! normalised correlation over `N` pixels, `1 - rho` is the residual's mean square over
//! twice the image variance, so `N c / (2 c0)` is the Gaussian log-likelihood of the
//! residual whose variance the cost at the pose `c0` estimates. Pixels are not independent
//! (gradients, blur, interpolation), so `N` counts [`PIXELS_PER_SAMPLE`] pixels as one sample,
//! a constant calibrated on the tuning variants. The information matrix is the sum over views
//! of each Hessian times `N / (PIXELS_PER_SAMPLE c0)`; its inverse is the covariance of the
//! error the image noise explains. To each standard deviation the model's own error (that no
//! image signal removes) is added in quadrature: [`MODEL_FLOOR_DEG`] per rotation and
//! [`MODEL_FLOOR_MM`] per translation.
//! Directions the cost does not curve upwards in (not a minimum there) get the search box's
//! width as their standard deviation.

use glam::{DMat3, DVec3};
use nalgebra::{Matrix6, SymmetricEigen};
use serde::{Deserialize, Serialize};

use crate::drr::{BoneModel, DrrRenderer};
use crate::model::Pose;
use crate::model::fit::PrincipalAxes;
use crate::optim::PoseParameters;

use super::TrackError;
use super::objective::{Objective, ViewFrame};
use super::register::RegistrationSettings;

/// The pose CSV columns of [`Uncertainty::sd`], in its order.
pub const SD_COLUMNS: [&str; 6] = [
    "sd_r1_deg",
    "sd_r2_deg",
    "sd_r3_deg",
    "sd_t1_mm",
    "sd_t2_mm",
    "sd_t3_mm",
];

/// Poses rendered per estimate (the centre, two per axis, two per pair of axes).
pub const STENCIL_POSES: usize = 43;

/// RMS voxel displacement (mm) of one finite-difference step of each degree of freedom.
pub const STEP_MM: f64 = 0.5;

/// Pixels of a view's region of interest that count as one independent sample of the
/// residual (see the module documentation; chosen on tuning variants 1-4 in
/// `docs/UNCERTAINTY.md`).
pub const PIXELS_PER_SAMPLE: f64 = 8.0;

/// The standard deviation (deg) of each rotation's error that the image noise does not
/// explain (the model's mismatch with the images: calibration, the other bones, the CT),
/// added in quadrature (chosen with [`PIXELS_PER_SAMPLE`]).
pub const MODEL_FLOOR_DEG: f64 = 0.2;

/// The same for each translation (mm).
pub const MODEL_FLOOR_MM: f64 = 0.25;

/// The model floor of degree of freedom `i` ([`SD_COLUMNS`] order): [`MODEL_FLOOR_DEG`] for
/// the three rotations, [`MODEL_FLOOR_MM`] for the three translations.
pub fn model_floor(i: usize) -> f64 {
    if i < 3 {
        MODEL_FLOOR_DEG
    } else {
        MODEL_FLOOR_MM
    }
}

/// The cost at the pose below which it is taken as this floor (a perfect match would
/// otherwise claim infinite certainty).
const MIN_COST: f64 = 1e-3;

/// Smallest radius of gyration (mm) a rotation step is based on, as the bone-scaled search
/// units do ([`PoseParameters::bone_scaled`]).
const MIN_GYRATION_MM: f64 = 10.0;

/// Standard deviations of a registered pose's six degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    /// Rotations about the bone's principal axes (long axis first, deg), then translations of
    /// its centroid along them (mm), as [`SD_COLUMNS`] names them.
    pub sd: [f64; 6],
}

impl Uncertainty {
    /// The degree of freedom whose standard deviation exceeds its limit the most (rotations
    /// against `max_deg`, translations against `max_mm`), with that deviation; `None` when
    /// all are within their limits.
    pub fn exceeding(&self, max_deg: f64, max_mm: f64) -> Option<(usize, f64)> {
        (0..6)
            .map(|i| (i, self.sd[i] / if i < 3 { max_deg } else { max_mm }))
            .filter(|&(_, ratio)| ratio > 1.0)
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| (i, self.sd[i]))
    }

    /// The values as pose CSV fields (shortest round-trip form).
    pub fn csv_fields(&self) -> Vec<String> {
        self.sd.iter().map(f64::to_string).collect()
    }

    /// Parses [`SD_COLUMNS`] fields; `None` unless all six are numbers.
    pub fn from_fields<'a>(fields: impl IntoIterator<Item = Option<&'a str>>) -> Option<Self> {
        let mut sd = [0.0; 6];
        let mut n = 0;
        for (slot, field) in sd.iter_mut().zip(fields) {
            *slot = field?.trim().parse().ok()?;
            n += 1;
        }
        (n == 6).then_some(Self { sd })
    }
}

/// The name of degree of freedom `i` (0-5) in [`SD_COLUMNS`] without its unit, e.g. `sd_r1`.
pub fn dof_label(i: usize) -> &'static str {
    ["sd_r1", "sd_r2", "sd_r3", "sd_t1", "sd_t2", "sd_t3"][i.min(5)]
}

/// The unit of degree of freedom `i`.
pub fn dof_unit(i: usize) -> &'static str {
    if i < 3 { "deg" } else { "mm" }
}

/// What [`estimate_uncertainty`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The standard deviations.
    pub uncertainty: Uncertainty,
    /// Whether the cost curves upwards in every direction at the pose (a minimum); when not,
    /// the directions it does not hold got the search box's width.
    pub minimum: bool,
}

/// The uncertainty of `model` at `pose` in `views` (as the registration scored them, other
/// bones and exposure lags included), at `settings`' polish level; `None` when the bone has
/// no principal axes.
pub fn estimate_uncertainty(
    model: &BoneModel,
    renderer: &dyn DrrRenderer,
    views: &[ViewFrame<'_>],
    pose: Pose,
    settings: &RegistrationSettings,
) -> Result<Option<Estimate>, TrackError> {
    let Some(axes) = model.principal_axes() else {
        return Ok(None);
    };
    let frame = PrincipalFrame::new(pose, model.centroid_ct(), axes);
    let mut objective = Objective::new(
        model,
        renderer,
        views,
        frame.params,
        settings.polish_level(),
        settings.similarity,
        settings.roi_margin_px,
    )?;
    let stencil = stencil();
    let poses: Vec<Pose> = stencil.iter().map(|u| frame.pose(u)).collect();
    let similarities = objective.similarities(&poses)?;
    let n = objective.view_count();
    let pixels = objective.pixel_counts();
    let mut information = Matrix6::<f64>::zeros();
    for (v, &count) in pixels.iter().enumerate() {
        let costs: Vec<f64> = (0..stencil.len())
            .map(|k| 1.0 - similarities[k * n + v])
            .collect();
        let weight = count as f64 / PIXELS_PER_SAMPLE / costs[0].max(MIN_COST);
        information += hessian(&costs) * weight;
    }
    // In step units (each step STEP_MM of voxel motion): the search box's half-width bounds
    // the deviation of a direction the cost does not hold.
    let max_steps = settings.bound.max(STEP_MM) / STEP_MM;
    let (covariance, minimum) = inverse_within(&information, max_steps);
    let sd = std::array::from_fn(|i| {
        (covariance[(i, i)].max(0.0) * frame.steps[i].powi(2) + model_floor(i).powi(2)).sqrt()
    });
    Ok(Some(Estimate {
        uncertainty: Uncertainty { sd },
        minimum,
    }))
}

/// The degrees of freedom at a pose: turns about the bone's principal axes through its
/// centroid and shifts along them, each step moving the voxels by [`STEP_MM`] RMS.
struct PrincipalFrame {
    /// Rotations about the principal axes (deg), shifts along lab axes.
    params: PoseParameters,
    /// The principal axes in the lab (columns).
    axes_lab: DMat3,
    /// One step of each degree of freedom (deg, deg, deg, mm, mm, mm).
    steps: [f64; 6],
}

/// Per principal axis, the turn (deg) about it that moves the bone's voxels by 1 mm RMS
/// (`1 / radius of gyration` radians, the radius at least [`MIN_GYRATION_MM`]).
pub fn deg_per_mm_rms(axes: &PrincipalAxes) -> [f64; 3] {
    let v = axes.variances_mm2;
    let gyration = [v[1] + v[2], v[0] + v[2], v[0] + v[1]];
    gyration.map(|g| (1.0 / g.sqrt().max(MIN_GYRATION_MM)).to_degrees())
}

impl PrincipalFrame {
    fn new(pose: Pose, centroid_ct: DVec3, axes: &PrincipalAxes) -> Self {
        let axes_lab = DMat3::from_cols(
            pose.rotation * axes.axes[0],
            pose.rotation * axes.axes[1],
            pose.rotation * axes.axes[2],
        );
        let mut steps = [STEP_MM; 6];
        for (step, d) in steps.iter_mut().zip(deg_per_mm_rms(axes)) {
            *step = STEP_MM * d;
        }
        Self {
            params: PoseParameters {
                rotation_basis: axes_lab,
                ..PoseParameters::new(pose, centroid_ct)
            },
            axes_lab,
            steps,
        }
    }

    /// The pose `units` steps away along each degree of freedom.
    fn pose(&self, units: &[f64; 6]) -> Pose {
        let shift = self.axes_lab * DVec3::new(units[3], units[4], units[5]) * STEP_MM;
        self.params.pose(&[
            units[0] * self.steps[0],
            units[1] * self.steps[1],
            units[2] * self.steps[2],
            shift.x,
            shift.y,
            shift.z,
        ])
    }
}

/// The finite-difference stencil in step units: the centre, one step either way along each
/// axis, and one step along both of each pair of axes, forwards and backwards (43 poses).
fn stencil() -> Vec<[f64; 6]> {
    let unit = |i: usize, s: f64| {
        let mut u = [0.0; 6];
        u[i] = s;
        u
    };
    let mut points = vec![[0.0; 6]];
    for i in 0..6 {
        points.push(unit(i, 1.0));
        points.push(unit(i, -1.0));
    }
    for i in 0..6 {
        for j in i + 1..6 {
            for s in [1.0, -1.0] {
                let mut u = unit(i, s);
                u[j] = s;
                points.push(u);
            }
        }
    }
    points
}

/// The Hessian (step units) of the costs `f` sampled on [`stencil`]: second differences
/// along each axis, and along each pair from the sum of the forward and backward diagonal
/// steps.
fn hessian(f: &[f64]) -> Matrix6<f64> {
    let along = |i: usize, forward: bool| f[1 + 2 * i + usize::from(!forward)];
    let mut h = Matrix6::zeros();
    for i in 0..6 {
        h[(i, i)] = along(i, true) + along(i, false) - 2.0 * f[0];
    }
    let mut k = 13;
    for i in 0..6 {
        for j in i + 1..6 {
            let (plus, minus) = (f[k], f[k + 1]);
            k += 2;
            // f(+i+j) + f(-i-j) - 2 f0 = H_ii + H_jj + 2 H_ij.
            let hij = (plus + minus - 2.0 * f[0] - h[(i, i)] - h[(j, j)]) / 2.0;
            h[(i, j)] = hij;
            h[(j, i)] = hij;
        }
    }
    h
}

/// The inverse of the symmetric `information` with every eigenvalue raised to at least
/// `1 / max_sd^2` (a direction held less, or curving downwards, gets deviation `max_sd`).
fn inverse_within(information: &Matrix6<f64>, max_sd: f64) -> (Matrix6<f64>, bool) {
    let floor = 1.0 / (max_sd * max_sd);
    let eigen = SymmetricEigen::new(*information);
    let mut covariance = Matrix6::zeros();
    let mut held = true;
    for (k, &lambda) in eigen.eigenvalues.iter().enumerate() {
        let lambda = if lambda.is_finite() && lambda >= floor {
            lambda
        } else {
            held = false;
            floor
        };
        let v = eigen.eigenvectors.column(k);
        covariance += v * v.transpose() / lambda;
    }
    (covariance, held)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quadratic `0.5 x^T A x + 0.1` sampled on the stencil gives back `A`.
    #[test]
    fn the_stencil_recovers_a_quadratic() {
        let a = Matrix6::from_fn(|i, j| {
            if i == j {
                2.0 + i as f64
            } else {
                0.3 / (1.0 + (i + j) as f64)
            }
        });
        let f: Vec<f64> = stencil()
            .iter()
            .map(|u| {
                let x = nalgebra::Vector6::from_column_slice(u);
                0.5 * (x.transpose() * a * x)[(0, 0)] + 0.1
            })
            .collect();
        assert_eq!(f.len(), STENCIL_POSES);
        let h = hessian(&f);
        assert!((h - a).abs().max() < 1e-12, "{h}");
    }

    #[test]
    fn directions_the_cost_does_not_hold_get_the_bound() {
        let mut info = Matrix6::identity() * 4.0;
        info[(0, 0)] = -1.0;
        let (cov, held) = inverse_within(&info, 10.0);
        assert!((cov[(0, 0)] - 100.0).abs() < 1e-9);
        assert!((cov[(1, 1)] - 0.25).abs() < 1e-12);
        assert!(!held, "a direction curving downwards is no minimum");
        assert!(inverse_within(&(Matrix6::identity() * 4.0), 10.0).1);
    }

    #[test]
    fn exceeding_names_the_worst_ratio() {
        let u = Uncertainty {
            sd: [1.7, 0.2, 0.1, 0.5, 1.2, 0.1],
        };
        assert_eq!(u.exceeding(1.0, 1.0), Some((0, 1.7)));
        assert_eq!(u.exceeding(2.0, 1.0), Some((4, 1.2)));
        assert_eq!(u.exceeding(2.0, 2.0), None);
        let back = Uncertainty::from_fields(u.csv_fields().iter().map(|s| Some(s.as_str())));
        assert_eq!(back, Some(u));
        assert_eq!(Uncertainty::from_fields([Some("1"), None]), None);
    }

    #[test]
    fn a_step_moves_the_voxels_by_the_step_rms() {
        let axes = PrincipalAxes {
            centroid: DVec3::ZERO,
            axes: [DVec3::Z, DVec3::X, DVec3::Y],
            variances_mm2: [400.0, 25.0, 25.0],
        };
        let frame = PrincipalFrame::new(Pose::IDENTITY, DVec3::ZERO, &axes);
        // About the transverse x axis: the points spread 25 along y and 400 along z.
        let p = frame.pose(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        let moved = |q: DVec3| (p.apply(q) - q).length_squared();
        // RMS displacement of a rotation about x for variances (x 25, y 25, z 400).
        let rms = (frame.steps[1].to_radians().powi(2) * (25.0 + 400.0)).sqrt();
        assert!((rms - STEP_MM).abs() < 1e-9, "{rms}");
        assert!(moved(DVec3::new(0.0, 0.0, 20.0)) > 0.0);
        let t = frame.pose(&[0.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
        assert!((t.translation - DVec3::new(0.0, 2.0 * STEP_MM, 0.0)).length() < 1e-12);
    }
}
