//! A check of found poses across bones: two bones that lie side by side in the CT (the radius
//! and the ulna, the tibia and the fibula, neighbouring metacarpals) stay roughly parallel in
//! every posture, so found poses that put their long axes more than 90 degrees apart say that
//! one of them is turned end to end. At the search's coarse levels a long bone's two ends look
//! alike, and such a twin can win by a clear cost margin (full demo, seed 3, frame 77: the
//! radius 178.9 degrees off, not reported as ambiguous), so the margin alone does not catch it.

use glam::DVec3;
use serde::Serialize;

use crate::drr::BoneModel;
use crate::model::Pose;

/// Long axes within this (deg) in the CT, and centroids closer than half the shorter bone's
/// length, make two bones side by side. The forearm's bones are about 5 degrees apart in the
/// real wrist trial's CT (`docs/KINEMATICS.md`) and cross by 10-20 degrees in pronation.
pub const SIDE_BY_SIDE_DEG: f64 = 30.0;

/// Side-by-side bones whose found long axes are further apart than this (deg) are reported.
pub const END_TO_END_DEG: f64 = 90.0;

/// Two side-by-side bones whose found poses put their long axes far apart.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EndToEnd {
    /// The two bones.
    pub bones: [String; 2],
    /// The angle between their long axes in the CT (deg).
    pub ct_deg: f64,
    /// The angle between their long axes at the found poses (deg).
    pub found_deg: f64,
}

impl EndToEnd {
    /// The warning shown to the user.
    pub fn warning(&self) -> String {
        format!(
            "{} and {} lie side by side in the CT (long axes {:.0} deg apart) but the found \
             poses put their long axes {:.0} deg apart: one of them is likely turned end to \
             end; check them, or click the bones",
            self.bones[0], self.bones[1], self.ct_deg, self.found_deg
        )
    }
}

/// Every pair of `bones` (name, model, found pose CT -> lab) that lies side by side in the CT
/// and whose found long axes are more than [`END_TO_END_DEG`] apart. Bones without principal
/// axes are skipped.
pub fn end_to_end_pairs(bones: &[(&str, &BoneModel, Pose)]) -> Vec<EndToEnd> {
    let mut out = Vec::new();
    for (i, (a, model_a, pose_a)) in bones.iter().enumerate() {
        for (b, model_b, pose_b) in &bones[i + 1..] {
            let (Some(axis_a), Some(axis_b)) = (long_axis(model_a), long_axis(model_b)) else {
                continue;
            };
            // The principal axes' senses are arbitrary: take b's that points with a's.
            let (dir_a, dir_b) = (axis_a.0, axis_b.0 * axis_a.0.dot(axis_b.0).signum());
            let ct_deg = angle_deg(dir_a, dir_b);
            let apart = (model_a.centroid_ct() - model_b.centroid_ct()).length();
            if ct_deg > SIDE_BY_SIDE_DEG || apart > 0.5 * axis_a.1.min(axis_b.1) {
                continue;
            }
            let found_deg = angle_deg(pose_a.apply_vector(dir_a), pose_b.apply_vector(dir_b));
            if found_deg > END_TO_END_DEG {
                out.push(EndToEnd {
                    bones: [a.to_string(), b.to_string()],
                    ct_deg,
                    found_deg,
                });
            }
        }
    }
    out
}

/// The bone's long axis (unit, CT) and its length (mm: that of a uniform rod with the same
/// variance along the axis).
fn long_axis(model: &BoneModel) -> Option<(DVec3, f64)> {
    let axes = model.principal_axes()?;
    Some((axes.axes[0], (12.0 * axes.variances_mm2[0]).sqrt()))
}

/// The angle between two vectors (deg).
fn angle_deg(a: DVec3, b: DVec3) -> f64 {
    a.angle_between(b).to_degrees()
}
