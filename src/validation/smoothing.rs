//! Before and after smoothing: the accuracy of the raw and the smoothed poses of each bone
//! against a truth (`biplane smooth --truth`), with the errors of `biplane validate` (per
//! frame the rotation angle of `R_a^T R_b`, deg, and the distance between the centroids
//! each places, mm), over every frame both hold or over a range of frames.

use std::collections::BTreeMap;

use glam::{DMat3, DVec3};
use serde::Serialize;

use super::errors::differences;
use crate::io::pose_csv::PoseTable;

/// One bone's errors against the truth, before and after.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BeforeAfter {
    /// The bone.
    pub bone: String,
    /// Frames compared (in the range, in the truth and in both pose tables).
    pub frames: usize,
    /// Raw poses: rotation MAE (deg) and translation MAE (mm).
    pub raw_mae: [f64; 2],
    /// Smoothed poses: the same.
    pub smoothed_mae: [f64; 2],
    /// Raw poses: the largest rotation (deg) and translation (mm) error.
    pub raw_worst: [f64; 2],
    /// Smoothed poses: the same.
    pub smoothed_worst: [f64; 2],
}

/// Per bone of `centroids` (CT mm), the errors of `raw` and `smoothed` against `truth` over
/// the frames in `frames` (inclusive; `None`: all) that all three hold.
pub fn before_after(
    raw: &PoseTable,
    smoothed: &PoseTable,
    truth: &PoseTable,
    centroids: &BTreeMap<String, DVec3>,
    frames: Option<(usize, usize)>,
) -> Vec<BeforeAfter> {
    let in_range = |f: usize| frames.is_none_or(|(a, b)| (a..=b).contains(&f));
    centroids
        .iter()
        .filter_map(|(bone, &centroid)| {
            let errors = |table: &PoseTable| -> BTreeMap<usize, [f64; 2]> {
                differences(table, truth, bone, centroid, DMat3::IDENTITY)
                    .into_iter()
                    .filter(|d| in_range(d.frame))
                    .map(|d| (d.frame, [d.angle_deg, d.distance_mm]))
                    .collect()
            };
            let (before, after) = (errors(raw), errors(smoothed));
            let common: Vec<usize> = before
                .keys()
                .filter(|f| after.contains_key(f))
                .copied()
                .collect();
            if common.is_empty() {
                return None;
            }
            let summary = |e: &BTreeMap<usize, [f64; 2]>| {
                let mut mae = [0.0; 2];
                let mut worst = [0.0f64; 2];
                for f in &common {
                    for i in 0..2 {
                        mae[i] += e[f][i] / common.len() as f64;
                        worst[i] = worst[i].max(e[f][i]);
                    }
                }
                (mae, worst)
            };
            let ((raw_mae, raw_worst), (smoothed_mae, smoothed_worst)) =
                (summary(&before), summary(&after));
            Some(BeforeAfter {
                bone: bone.clone(),
                frames: common.len(),
                raw_mae,
                smoothed_mae,
                raw_worst,
                smoothed_worst,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::pose_csv::PoseRecord;
    use crate::model::Pose;

    fn table(offset_mm: impl Fn(usize) -> f64) -> PoseTable {
        PoseTable {
            extra_columns: Vec::new(),
            rows: (0..6)
                .map(|f| PoseRecord {
                    frame: f,
                    time_s: 0.0,
                    bone: "radius".into(),
                    pose: Pose::from_translation(DVec3::new(offset_mm(f), 0.0, 0.0)),
                    extra: Vec::new(),
                })
                .collect(),
        }
    }

    #[test]
    fn compares_both_tables_over_the_range() {
        let truth = table(|_| 0.0);
        let raw = table(|f| f as f64);
        let smoothed = table(|f| 0.5 * f as f64);
        let centroids = BTreeMap::from([("radius".to_string(), DVec3::ZERO)]);
        let all = before_after(&raw, &smoothed, &truth, &centroids, None);
        assert_eq!(all[0].frames, 6);
        assert!((all[0].raw_mae[1] - 2.5).abs() < 1e-12);
        assert!((all[0].smoothed_mae[1] - 1.25).abs() < 1e-12);
        assert_eq!(all[0].raw_worst[1], 5.0);
        let some = before_after(&raw, &smoothed, &truth, &centroids, Some((2, 3)));
        assert_eq!(some[0].frames, 2);
        assert!((some[0].raw_mae[1] - 2.5).abs() < 1e-12);
        assert_eq!(some[0].raw_mae[0], 0.0);
    }
}
