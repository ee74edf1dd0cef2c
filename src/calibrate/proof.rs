//! The synthetic proof of [`super::calibrate`] (`biplane bench calibrate`): the full demo's AP
//! and LAT cameras (1024 px, [`biplane_views`] of the nominal variant, built without filming a
//! demo) see a calibration object of 4 x 4 x 4 markers 50 mm apart, filling a 150 mm cube
//! about the isocentre (the lab origin). Each draw perturbs every click by seeded Gaussian
//! noise of `noise_px` per axis (so the 2D click error has an RMS of `noise_px * sqrt 2`),
//! fits the camera and measures it against the truth: the RMS reprojection error of held-out
//! noise-free markers (64 drawn uniformly in the same cube, the same in every draw), the
//! distance of the fitted source from the true one and its component along the true viewing
//! axis (the depth, the weakly seen direction), and the residual RMS of the fit (2D distance
//! per point). Per view, the median and the 90th percentile (nearest rank) over the draws.

use glam::{DVec2, DVec3};
use serde::Serialize;

use super::fit::rms;
use super::{CalibrateError, CalibrateSettings, PointPair, calibrate};
use crate::phantom::carm::biplane_views;
use crate::phantom::rng::Rng;
use crate::phantom::{DemoSize, Variant};

/// The goals: held-out RMS (px), source error (mm), residual RMS (px).
pub const GOALS: ProofGoals = ProofGoals {
    held_out_rms_px: 0.3,
    source_error_mm: 3.0,
    residual_rms_px: 0.8,
};

/// Goal values of [`GOALS`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProofGoals {
    /// Held-out markers' RMS reprojection error (px).
    pub held_out_rms_px: f64,
    /// Fitted source's distance from the true one (mm).
    pub source_error_mm: f64,
    /// The fit's residual RMS (px).
    pub residual_rms_px: f64,
}

/// What the proof runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProofSettings {
    /// Noise draws per view.
    pub draws: usize,
    /// Click noise, standard deviation per axis (px).
    pub noise_px: f64,
    /// Markers per side of the object's grid.
    pub markers_per_side: usize,
    /// The cube's edge (mm).
    pub cube_mm: f64,
    /// Held-out markers.
    pub held_out: usize,
    /// Seed of the noise (draw d of view v uses stream `2 d + v`).
    pub seed: u64,
}

impl Default for ProofSettings {
    fn default() -> Self {
        Self {
            draws: 30,
            noise_px: 0.5,
            markers_per_side: 4,
            cube_mm: 150.0,
            held_out: 64,
            seed: 22,
        }
    }
}

/// One draw's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DrawResult {
    /// Held-out markers' RMS reprojection error (px).
    pub held_out_rms_px: f64,
    /// Fitted source's distance from the true one (mm).
    pub source_error_mm: f64,
    /// Its component along the true viewing axis (mm, signed: + towards the detector).
    pub source_depth_mm: f64,
    /// The fit's residual RMS (px).
    pub residual_rms_px: f64,
    /// Markers flagged as outliers.
    pub outliers: usize,
}

/// Median and 90th percentile of one figure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Median (nearest rank).
    pub median: f64,
    /// 90th percentile (nearest rank).
    pub p90: f64,
}

impl Spread {
    /// Of `values` (non-empty).
    fn of(mut values: Vec<f64>) -> Self {
        values.sort_by(f64::total_cmp);
        let rank =
            |p: f64| values[((p * values.len() as f64).ceil() as usize).clamp(1, values.len()) - 1];
        Self {
            median: rank(0.5),
            p90: rank(0.9),
        }
    }
}

/// One view's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ViewProof {
    /// "AP" or "LAT".
    pub view: String,
    /// Markers of the object inside the image (the others cannot be clicked).
    pub markers: usize,
    /// The true source (lab mm).
    pub true_source_mm: [f64; 3],
    /// Held-out markers' RMS (px) over the draws.
    pub held_out_rms_px: Spread,
    /// Source error (mm).
    pub source_error_mm: Spread,
    /// |depth component| of the source error (mm).
    pub source_depth_mm: Spread,
    /// Residual RMS (px).
    pub residual_rms_px: Spread,
    /// Draws with at least one marker flagged.
    pub draws_with_outliers: usize,
    /// Whether the medians meet [`GOALS`].
    pub goals_met_median: bool,
    /// Whether the 90th percentiles meet [`GOALS`].
    pub goals_met_p90: bool,
    /// Every draw.
    pub draws: Vec<DrawResult>,
}

/// The whole proof.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProofReport {
    /// What ran.
    pub settings: ProofSettings,
    /// The goals.
    pub goals: ProofGoals,
    /// Per view.
    pub views: Vec<ViewProof>,
}

/// The object's markers: a `n x n x n` grid filling the cube about the origin.
fn grid(n: usize, cube_mm: f64) -> Vec<DVec3> {
    let step = cube_mm / (n.max(2) - 1) as f64;
    let at = |i: usize| i as f64 * step - cube_mm / 2.0;
    (0..n * n * n)
        .map(|m| DVec3::new(at(m % n), at(m / n % n), at(m / (n * n))))
        .collect()
}

/// Runs the proof.
pub fn run_proof(settings: &ProofSettings) -> Result<ProofReport, CalibrateError> {
    let views = biplane_views(DemoSize::Full.image_px(), &Variant::nominal())?;
    let object = grid(settings.markers_per_side, settings.cube_mm);
    let mut rng = Rng::new(settings.seed ^ 0x5eed);
    let half = settings.cube_mm / 2.0;
    let held_out: Vec<DVec3> = (0..settings.held_out)
        .map(|_| {
            DVec3::new(
                rng.range(-half, half),
                rng.range(-half, half),
                rng.range(-half, half),
            )
        })
        .collect();
    let fit_settings = CalibrateSettings::default();
    let mut out = Vec::new();
    for (v, view) in views.iter().enumerate() {
        let truth = &view.camera;
        let visible: Vec<(usize, DVec2)> = object
            .iter()
            .enumerate()
            .filter_map(|(i, x)| {
                truth
                    .project(*x)
                    .filter(|p| truth.contains(*p))
                    .map(|p| (i, p))
            })
            .collect();
        let mut draws = Vec::with_capacity(settings.draws);
        for d in 0..settings.draws {
            let mut noise = Rng::derive(settings.seed, (2 * d + v) as u64);
            let pairs: Vec<PointPair> = visible
                .iter()
                .map(|&(i, p)| PointPair {
                    name: format!("m{i}"),
                    lab: object[i],
                    pixel: p + DVec2::new(noise.normal(), noise.normal()) * settings.noise_px,
                })
                .collect();
            let fit = calibrate(&pairs, truth.width, truth.height, &fit_settings)?;
            let cam = &fit.camera;
            let held_out_rms_px =
                rms(held_out
                    .iter()
                    .map(|x| match (cam.project(*x), truth.project(*x)) {
                        (Some(a), Some(b)) => (a - b).length(),
                        _ => f64::INFINITY,
                    }));
            let delta = cam.center() - truth.center();
            draws.push(DrawResult {
                held_out_rms_px,
                source_error_mm: delta.length(),
                source_depth_mm: delta.dot(truth.axis()),
                residual_rms_px: fit.rms_px,
                outliers: fit.outliers(),
            });
        }
        let spread = |f: fn(&DrawResult) -> f64| Spread::of(draws.iter().map(f).collect());
        let held_out_rms_px = spread(|d| d.held_out_rms_px);
        let source_error_mm = spread(|d| d.source_error_mm);
        let residual_rms_px = spread(|d| d.residual_rms_px);
        let meets = |at: fn(&Spread) -> f64| {
            at(&held_out_rms_px) < GOALS.held_out_rms_px
                && at(&source_error_mm) < GOALS.source_error_mm
                && at(&residual_rms_px) < GOALS.residual_rms_px
        };
        out.push(ViewProof {
            view: view.name.to_owned(),
            markers: visible.len(),
            true_source_mm: truth.center().to_array(),
            held_out_rms_px,
            source_error_mm,
            source_depth_mm: spread(|d| d.source_depth_mm.abs()),
            residual_rms_px,
            draws_with_outliers: draws.iter().filter(|d| d.outliers > 0).count(),
            goals_met_median: meets(|s| s.median),
            goals_met_p90: meets(|s| s.p90),
            draws,
        });
    }
    Ok(ProofReport {
        settings: *settings,
        goals: GOALS,
        views: out,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_fills_the_cube() {
        let g = grid(4, 150.0);
        assert_eq!(g.len(), 64);
        let max = g.iter().fold(DVec3::splat(f64::MIN), |m, p| m.max(*p));
        let min = g.iter().fold(DVec3::splat(f64::MAX), |m, p| m.min(*p));
        assert_eq!((max, min), (DVec3::splat(75.0), DVec3::splat(-75.0)));
    }

    #[test]
    fn a_few_draws_meet_the_goals() {
        let report = run_proof(&ProofSettings {
            draws: 5,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(report.views.len(), 2);
        for v in &report.views {
            assert_eq!(v.markers, 64, "{}: every marker is in the image", v.view);
            for d in &v.draws {
                assert!(
                    d.held_out_rms_px < GOALS.held_out_rms_px,
                    "{}: {d:?}",
                    v.view
                );
                assert!(
                    d.residual_rms_px < GOALS.residual_rms_px,
                    "{}: {d:?}",
                    v.view
                );
            }
            assert!(v.source_error_mm.median < GOALS.source_error_mm, "{v:?}");
            assert!(v.goals_met_median, "{v:?}");
        }
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let s = Spread::of((1..=30).map(f64::from).rev().collect());
        assert_eq!((s.median, s.p90), (15.0, 27.0));
    }
}
