//! The cost function of one demo frame cut along each degree of freedom through the true
//! pose (`biplane bench scan`): rotations about the bone's principal axes through its centroid
//! (long axis first) and translations along them. For each it prints how much the cost rises
//! one step away in each view, and where a parabola fitted to the cut puts the minimum, so a
//! weakly seen or biased degree of freedom shows before any optimiser runs. A registration
//! started at the truth (all six DOFs free, the tracking settings) then shows where the cost's
//! own minimum near the truth lies: a cut can look unbiased while the minimum lies along a
//! valley that mixes several DOFs, and a minimum that scores better than the truth is the
//! cost's bias, not the search's.

use std::path::Path;

use glam::DVec3;

use crate::drr::DrrRenderer;
use crate::optim::{PoseParameters, parabola_vertex};
use crate::track::motion::{motion_between, motion_size};
use crate::track::{Objective, RegistrationSettings, TrackError, register};

use super::study::voxel_axes_frame;
use super::truth_frame::{DemoFrame, Pyramid, TruthFrame};

/// Steps on each side of the truth along every cut.
const STEPS: i32 = 3;

/// What to scan.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanConfig {
    /// The bone and frame scanned, and what is modelled with it.
    pub demo: DemoFrame,
    /// Step along each cut (deg for rotations, mm for translations).
    pub step: f64,
    /// Pyramid level scored (0 = full resolution); `None` for the settings' finest level.
    pub level: Option<u32>,
    /// Start of the registration: the truth turned by this much about the long axis (deg),
    /// as a tracked frame starts from a prediction that is off by its error.
    pub start_turn_deg: f64,
}

/// One cut through the truth.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScanRow {
    /// Degree of freedom: `rot_long`, `rot_mid`, `rot_short` (deg) about the bone's principal
    /// axes by decreasing extent, `tr_long`, `tr_mid`, `tr_short` (mm) along them.
    pub dof: String,
    /// Cost at the truth.
    pub cost_at_truth: f64,
    /// Mean cost rise one step either side of the truth, per view (view order of the study).
    pub rise_per_view: Vec<f64>,
    /// The same summed over views.
    pub rise: f64,
    /// Minimum of the parabola fitted to the cut, as an offset from the truth (deg or mm);
    /// `None` when the cut does not curve upwards.
    pub minimum_at: Option<f64>,
}

/// Where a registration started at (or turned about the long axis from) the truth ends,
/// scored on the scan's objective.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NearestMinimum {
    /// The start's turn about the long axis from the truth (deg, signed as `rot_long`).
    pub start_turn_deg: f64,
    /// Rotation from the truth (deg).
    pub rotation_deg: f64,
    /// Its component about the long axis (deg, signed as `rot_long`).
    pub long_axis_deg: f64,
    /// Displacement of the centroid from the truth (mm).
    pub translation_mm: f64,
    /// Cost at the truth.
    pub cost_at_truth: f64,
    /// Cost at the registered pose (below the truth's: the cost is biased there).
    pub cost_at_minimum: f64,
    /// Evaluations the registration took.
    pub evaluations: usize,
}

/// The cuts through the truth and the minimum near it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Scan {
    /// One cut per degree of freedom.
    pub cuts: Vec<ScanRow>,
    /// Where a registration from the truth ends.
    pub minimum: NearestMinimum,
}

/// Scans the cost through the true pose of `config.demo`'s bone at its frame.
pub fn run_scan(
    study_path: &Path,
    config: &ScanConfig,
    settings: &RegistrationSettings,
    renderer: &dyn DrrRenderer,
) -> Result<Scan, TrackError> {
    let setup = TruthFrame::load(
        study_path,
        &config.demo,
        settings,
        renderer,
        Pyramid::Registration,
    )?;
    let model = setup.model();
    let frame = voxel_axes_frame(&config.demo.bone, model, Vec::new())?;
    // Principal axes by decreasing variance (see `principal_axes_frame`), in the lab.
    let axes =
        [frame.axes.y_axis, frame.axes.z_axis, frame.axes.x_axis].map(|a| setup.truth.rotation * a);
    let level = config
        .level
        .or_else(|| settings.levels.iter().copied().min())
        .unwrap_or(0);
    let others = setup.others();
    let views = setup.views(&others);
    let params = PoseParameters::new(setup.truth, setup.pivot_ct);
    let mut objective = Objective::new(
        model,
        renderer,
        &views,
        params,
        level,
        settings.similarity,
        settings.roi_margin_px,
    )?;
    let n_views = objective.view_count();
    let offsets: Vec<f64> = (-STEPS..=STEPS)
        .map(|k| f64::from(k) * config.step)
        .collect();
    let names = ["long", "mid", "short"];
    let mut rows = Vec::new();
    for (kind, rotation) in [("rot", true), ("tr", false)] {
        for (axis, name) in axes.iter().zip(names) {
            let poses: Vec<_> = offsets
                .iter()
                .map(|&x| params.pose(&parameters(*axis * x, rotation)))
                .collect();
            let s = objective.similarities(&poses)?;
            let cost = |i: usize, v: usize| 1.0 - s[i * n_views + v];
            let total = |i: usize| (0..n_views).map(|v| cost(i, v)).sum::<f64>();
            let mid = STEPS as usize;
            let rise_per_view: Vec<f64> = (0..n_views)
                .map(|v| 0.5 * (cost(mid - 1, v) + cost(mid + 1, v)) - cost(mid, v))
                .collect();
            let costs: Vec<f64> = (0..offsets.len()).map(total).collect();
            rows.push(ScanRow {
                dof: format!("{kind}_{name}"),
                cost_at_truth: costs[mid],
                rise: rise_per_view.iter().sum(),
                rise_per_view,
                minimum_at: parabola_vertex(&offsets, &costs),
            });
        }
    }
    let start = params.pose(&parameters(axes[0] * config.start_turn_deg, true));
    let found = register(model, renderer, &views, start, settings, None, &mut |_| {})?;
    // Its parameters: the rotation vector (deg, lab) and shift from the truth.
    let offset = params.parameters(&found.pose);
    let costs = objective.costs(&[vec![0.0; 6], offset.to_vec()])?;
    let motion = motion_between(&setup.truth, &found.pose);
    let (rotation_deg, translation_mm) = motion_size(&motion, setup.truth.apply(setup.pivot_ct));
    Ok(Scan {
        cuts: rows,
        minimum: NearestMinimum {
            start_turn_deg: config.start_turn_deg,
            rotation_deg,
            long_axis_deg: DVec3::new(offset[0], offset[1], offset[2]).dot(axes[0]),
            translation_mm,
            cost_at_truth: costs[0],
            cost_at_minimum: costs[1],
            evaluations: found.evaluations,
        },
    })
}

/// The parameter vector of a rotation vector (deg) or a translation (mm) in the lab.
fn parameters(v: DVec3, rotation: bool) -> Vec<f64> {
    let zero = DVec3::ZERO;
    let (r, t) = if rotation { (v, zero) } else { (zero, v) };
    vec![r.x, r.y, r.z, t.x, t.y, t.z]
}
