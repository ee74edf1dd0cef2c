//! Whether a pose file's per-DOF standard deviations ([`crate::track::uncertainty`]) tell the
//! truth: the errors against a reference, expressed in the same axes (rotations about the
//! bone's principal axes, long axis first, and the centroid's offset along them), set against
//! the predicted deviations. Coverage is the fraction of DOF errors within 1 and 2 predicted
//! SD (0.68 and 0.95 for a calibrated Gaussian), `spearman` the rank correlation over frames
//! between the predicted and the actual long-axis error, `z_68` the 68th percentile of
//! `|error| / sd` (the factor by which the deviations would have to grow for a 68% coverage).

use glam::DMat3;
use serde::Serialize;

use crate::io::pose_csv::PoseTable;
use crate::model::fit::PrincipalAxes;
use crate::track::Uncertainty;
use crate::track::uncertainty::{SD_COLUMNS, deg_per_mm_rms};

use super::errors::differences;

/// How well the predicted deviations of one bone match its errors.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UncertaintyCheck {
    /// Frames with both a prediction and a reference.
    pub frames: usize,
    /// Fraction of the DOF errors (six per frame) within one predicted SD.
    pub coverage_1sd: f64,
    /// Fraction within two predicted SD.
    pub coverage_2sd: f64,
    /// Per DOF ([`SD_COLUMNS`] order), the fraction within one predicted SD.
    pub coverage_1sd_per_dof: [f64; 6],
    /// Spearman rank correlation over frames of the predicted long-axis SD with the actual
    /// long-axis error's magnitude; `None` with fewer than three frames.
    pub spearman: Option<f64>,
    /// 68th percentile of `|error| / sd` over all DOF errors.
    pub z_68: f64,
    /// Median predicted SD per DOF (deg, deg, deg, mm, mm, mm).
    pub median_sd: [f64; 6],
    /// Per principal axis, the turn (deg) that moves the bone's voxels by 1 mm RMS.
    pub deg_per_mm_rms: [f64; 3],
    /// Per frame, the errors and the predicted SDs.
    pub per_frame: Vec<FrameCheck>,
}

/// One frame's errors and predicted standard deviations, in [`SD_COLUMNS`] order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameCheck {
    /// The frame.
    pub frame: usize,
    /// Signed errors (deg, deg, deg, mm, mm, mm).
    pub error: [f64; 6],
    /// Predicted standard deviations.
    pub sd: [f64; 6],
}

/// The check of `bone`'s deviations in `poses` against `reference`; `axes` are the bone's
/// principal axes (CT), their centroid the point the offsets are measured at. `None` when no
/// frame of `poses` carries all six [`SD_COLUMNS`] and a reference pose.
pub fn check_uncertainty(
    poses: &PoseTable,
    reference: &PoseTable,
    bone: &str,
    axes: &PrincipalAxes,
) -> Option<UncertaintyCheck> {
    let basis = DMat3::from_cols(axes.axes[0], axes.axes[1], axes.axes[2]);
    let predicted = poses.frames_of(bone);
    let mut z = Vec::new();
    let mut per_dof: [Vec<f64>; 6] = Default::default();
    let mut sds: [Vec<f64>; 6] = Default::default();
    let mut long_axis = Vec::new();
    let mut per_frame = Vec::new();
    for d in differences(poses, reference, bone, axes.centroid, basis) {
        let Some(u) = predicted
            .get(&d.frame)
            .and_then(|r| Uncertainty::from_fields(SD_COLUMNS.iter().map(|c| poses.extra(r, c))))
        else {
            continue;
        };
        let rv = d.rotation_vector_deg();
        let error = [
            rv.x,
            rv.y,
            rv.z,
            d.offset_mm.x,
            d.offset_mm.y,
            d.offset_mm.z,
        ];
        for i in 0..6 {
            let ratio = error[i].abs() / u.sd[i];
            z.push(ratio);
            per_dof[i].push(ratio);
            sds[i].push(u.sd[i]);
        }
        long_axis.push((u.sd[0], error[0].abs()));
        per_frame.push(FrameCheck {
            frame: d.frame,
            error,
            sd: u.sd,
        });
    }
    if long_axis.is_empty() {
        return None;
    }
    let within = |v: &[f64], k: f64| v.iter().filter(|&&r| r <= k).count() as f64 / v.len() as f64;
    Some(UncertaintyCheck {
        frames: long_axis.len(),
        coverage_1sd: within(&z, 1.0),
        coverage_2sd: within(&z, 2.0),
        coverage_1sd_per_dof: std::array::from_fn(|i| within(&per_dof[i], 1.0)),
        spearman: spearman(&long_axis),
        z_68: quantile(z, 0.68),
        median_sd: std::array::from_fn(|i| quantile(sds[i].clone(), 0.5)),
        deg_per_mm_rms: deg_per_mm_rms(axes),
        per_frame,
    })
}

/// The `q` quantile (0-1) of `v` by nearest rank; NaN when empty.
fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[k - 1]
}

/// Spearman's rank correlation of the pairs (Pearson's of their ranks, ties sharing their
/// mean rank); `None` with fewer than three pairs or when either side is constant.
pub fn spearman(pairs: &[(f64, f64)]) -> Option<f64> {
    if pairs.len() < 3 {
        return None;
    }
    let a = ranks(pairs.iter().map(|p| p.0).collect());
    let b = ranks(pairs.iter().map(|p| p.1).collect());
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(&b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    (saa > 0.0 && sbb > 0.0).then(|| sab / (saa * sbb).sqrt())
}

/// The 1-based ranks of `v`, tied values sharing their mean rank.
fn ranks(v: Vec<f64>) -> Vec<f64> {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
    let mut out = vec![0.0; v.len()];
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && v[order[end]] == v[order[start]] {
            end += 1;
        }
        let mean = (start + end + 1) as f64 / 2.0;
        for &i in &order[start..end] {
            out[i] = mean;
        }
        start = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use glam::DVec3;

    use super::*;
    use crate::io::pose_csv::PoseRecord;
    use crate::model::Pose;

    #[test]
    fn spearman_ranks_with_ties() {
        let up = [(1.0, 10.0), (2.0, 20.0), (3.0, 25.0), (4.0, 100.0)];
        assert!((spearman(&up).unwrap() - 1.0).abs() < 1e-12);
        let down: Vec<(f64, f64)> = up.iter().map(|&(a, b)| (a, -b)).collect();
        assert!((spearman(&down).unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(ranks(vec![3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
        assert_eq!(spearman(&[(1.0, 1.0), (1.0, 2.0), (1.0, 3.0)]), None);
        assert_eq!(spearman(&[(1.0, 1.0), (2.0, 2.0)]), None);
    }

    /// Errors of known size along the long axis against deviations of known size: the
    /// coverage counts which fall within one and two deviations.
    #[test]
    fn coverage_counts_errors_within_the_predicted_deviations() {
        let axes = PrincipalAxes {
            centroid: DVec3::new(0.0, 0.0, 10.0),
            axes: [DVec3::Z, DVec3::X, DVec3::Y],
            variances_mm2: [400.0, 25.0, 25.0],
        };
        let mut columns: Vec<String> = SD_COLUMNS.iter().map(|c| c.to_string()).collect();
        columns.insert(0, "cost".into());
        let row = |frame: usize, pose: Pose, sd: [f64; 6]| PoseRecord {
            frame,
            time_s: 0.0,
            bone: "b".into(),
            pose,
            extra: std::iter::once("0.5".to_string())
                .chain(sd.iter().map(f64::to_string))
                .collect(),
        };
        // Frame k turned (k + 1) * 0.5 deg about the long axis (CT z through the centroid),
        // shifted 0.1 mm along x; every predicted SD 1 deg / 1 mm.
        let mut poses = PoseTable {
            extra_columns: columns.clone(),
            rows: Vec::new(),
        };
        let mut truth = PoseTable {
            extra_columns: Vec::new(),
            rows: Vec::new(),
        };
        for k in 0..4 {
            let turn = Pose::rotation_about(
                DVec3::Z,
                ((k + 1) as f64 * 0.5f64).to_radians(),
                axes.centroid,
            );
            let moved = Pose::from_translation(DVec3::new(0.1, 0.0, 0.0)).then_after(&turn);
            poses
                .rows
                .push(row(k, moved, [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]));
            truth.rows.push(PoseRecord {
                extra: Vec::new(),
                ..row(k, Pose::IDENTITY, [0.0; 6])
            });
        }
        let c = check_uncertainty(&poses, &truth, "b", &axes).unwrap();
        assert_eq!(c.frames, 4);
        // Long-axis errors 0.5, 1.0, 1.5, 2.0 deg: two within 1 SD, four within 2; the other
        // five DOF errors (0 or 0.1) all within.
        assert!((c.coverage_1sd_per_dof[0] - 0.5).abs() < 1e-9, "{c:?}");
        assert!((c.coverage_1sd - 22.0 / 24.0).abs() < 1e-9, "{c:?}");
        assert!((c.coverage_2sd - 1.0).abs() < 1e-9, "{c:?}");
        assert_eq!(c.median_sd, [1.0; 6]);
        // All SDs equal: no rank correlation can be measured.
        assert_eq!(c.spearman, None);
        // Without the SD columns there is nothing to check.
        let bare = PoseTable {
            extra_columns: Vec::new(),
            rows: truth.rows.clone(),
        };
        assert_eq!(check_uncertainty(&bare, &truth, "b", &axes), None);
    }
}
