//! Bone-by-bone accuracy of one pose file against another in CT axes, what `biplane validate`
//! reports. Per frame: the rotation error (angle of `R_a^T R_b`, deg) and the
//! translation error (distance between the bone centroids placed by each pose, mm). Per DOF:
//! the rotation error as a rotation vector about the bone's CT axes (deg) and the centroid
//! offset along the same axes (mm), each as MAE +- SD and RMSE, in the layout of Table 1 of the
//! reference study. Centroids come from the study's bone models. The per-frame differences
//! are those of [`crate::validation::errors`], taken in CT axes here; `biplane compare`
//! takes them in the bones' anatomical frames.

use std::collections::BTreeMap;
use std::path::Path;

use glam::DMat3;
use serde::Serialize;

use crate::drr::BoneModelOptions;
use crate::io::open::open_study;
use crate::io::pose_csv::read_pose_csv;
use crate::track::{TrackError, bone_models};

use super::ErrorStats;
use super::errors::{PoseDifference, common_bones, differences};
use super::uncertainty::{UncertaintyCheck, check_uncertainty};

/// Accuracy of one bone, its errors taken in CT axes (`biplane compare` takes them in the
/// anatomical frames: [`crate::validation::report::BoneAccuracy`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CtAxesAccuracy {
    /// Frames present in both files.
    pub frames: usize,
    /// MAE of the rotation error angle (deg).
    pub rotation_mae_deg: f64,
    /// SD of the rotation error angle (deg).
    pub rotation_sd_deg: f64,
    /// RMSE of the rotation error angle (deg).
    pub rotation_rmse_deg: f64,
    /// MAE of the centroid distance (mm).
    pub translation_mae_mm: f64,
    /// SD of the centroid distance (mm).
    pub translation_sd_mm: f64,
    /// RMSE of the centroid distance (mm).
    pub translation_rmse_mm: f64,
    /// Per DOF: rotations about CT x, y, z (deg), then translations along them (mm).
    pub per_dof: BTreeMap<String, ErrorStats>,
    /// Largest rotation error (deg) and its frame.
    pub worst_rotation: (f64, usize),
    /// Largest translation error (mm) and its frame.
    pub worst_translation: (f64, usize),
    /// How well the poses' standard deviations (pose CSV `sd_*` columns) cover the errors,
    /// when the poses carry them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintyCheck>,
}

/// The accuracy of every bone the two files share (what `biplane validate` reports).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ValidateReport {
    /// Per bone.
    pub bones: BTreeMap<String, CtAxesAccuracy>,
}

/// The names of the six DOF rows, in order.
pub const DOF_NAMES: [&str; 6] = [
    "rot_x_deg",
    "rot_y_deg",
    "rot_z_deg",
    "trans_x_mm",
    "trans_y_mm",
    "trans_z_mm",
];

/// Compares `poses` with `truth`; centroids from the study at `study` (a `study.json` or an
/// Autoscoper `.cfg`; default: the `study.json` beside the truth file).
pub fn validate(
    poses: &Path,
    truth: &Path,
    study: Option<&Path>,
) -> Result<ValidateReport, TrackError> {
    let a = read_pose_csv(poses)?;
    let b = read_pose_csv(truth)?;
    let study_path = study.map_or_else(|| truth.with_file_name("study.json"), Path::to_path_buf);
    let study = open_study(&study_path)?;
    let names = common_bones(&a, &b);
    if names.is_empty() {
        return Err(TrackError::Setup(format!(
            "{} and {} have no bone in common",
            poses.display(),
            truth.display()
        )));
    }
    let models = bone_models(&study, &names, &BoneModelOptions::default())?;
    let mut bones = BTreeMap::new();
    for name in &names {
        let diffs = differences(&a, &b, name, models[name].centroid_ct(), DMat3::IDENTITY);
        let rot: Vec<f64> = diffs.iter().map(|d| d.angle_deg).collect();
        let trans: Vec<f64> = diffs.iter().map(|d| d.distance_mm).collect();
        let mut dof: [Vec<f64>; 6] = Default::default();
        for d in &diffs {
            let (rv, t) = (d.rotation_vector_deg(), d.offset_mm);
            for (k, v) in [rv.x, rv.y, rv.z, t.x, t.y, t.z].into_iter().enumerate() {
                dof[k].push(v);
            }
        }
        // The first frame of the largest error (0 when there is none).
        let worst = |f: fn(&PoseDifference) -> f64| {
            diffs.iter().fold(
                (0.0, 0),
                |w, d| if f(d) > w.0 { (f(d), d.frame) } else { w },
            )
        };
        let (worst_r, worst_t) = (worst(|d| d.angle_deg), worst(|d| d.distance_mm));
        let (r, t) = (ErrorStats::of(&rot), ErrorStats::of(&trans));
        bones.insert(
            name.clone(),
            CtAxesAccuracy {
                frames: rot.len(),
                rotation_mae_deg: r.mae,
                rotation_sd_deg: r.sd,
                rotation_rmse_deg: r.rmse,
                translation_mae_mm: t.mae,
                translation_sd_mm: t.sd,
                translation_rmse_mm: t.rmse,
                per_dof: DOF_NAMES
                    .iter()
                    .zip(&dof)
                    .map(|(n, v)| (n.to_string(), ErrorStats::of(v)))
                    .collect(),
                worst_rotation: worst_r,
                worst_translation: worst_t,
                uncertainty: models[name]
                    .principal_axes()
                    .and_then(|axes| check_uncertainty(&a, &b, name, axes)),
            },
        );
    }
    Ok(ValidateReport { bones })
}
