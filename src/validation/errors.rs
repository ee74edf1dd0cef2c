//! Pose errors of one pose set `A` against a reference set `B`, bone by bone and frame by
//! frame: the difference pose of A relative to B measured at the bone's centroid in a
//! bone-fixed frame (CT axes, or the bone's anatomical frame), and its six anatomical DOF
//! (Cardan angles of the ISB joint coordinate system: varus-valgus about X, internal-external
//! rotation about Y, flexion-extension about Z; the centroid offset along X anterior, Y
//! proximal, Z to the right) plus the totals (rotation angle of `R_a^T R_b`, centroid
//! distance). Degrees and millimetres.

use glam::{DMat3, DQuat, DVec3};
use serde::Serialize;

use crate::io::pose_csv::PoseTable;
use crate::kinematics::{AnatomicalFrame, FrameDefinition, cardan_zxy};
use crate::model::Pose;

/// The difference between pose `a` and reference pose `b` of one bone in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseDifference {
    /// Frame index.
    pub frame: usize,
    /// Rotation angle of `R_a^T R_b` (deg, 0..180).
    pub angle_deg: f64,
    /// Distance between the bone centroid placed by `a` and by `b` (mm).
    pub distance_mm: f64,
    /// The rotation of `a` relative to `b`, `axes^T R_b^T R_a axes`: expressed in the
    /// bone-fixed axes the difference was taken in.
    pub rotation: DMat3,
    /// The centroid offset `axes^T R_b^T (a(c) - b(c))` along those axes (mm).
    pub offset_mm: DVec3,
}

impl PoseDifference {
    /// The difference of `a` from `b` at the CT point `centroid_ct` (mm), in the bone-fixed
    /// `axes` (columns = unit axes in the CT frame; the identity gives the CT axes).
    pub fn between(frame: usize, a: &Pose, b: &Pose, centroid_ct: DVec3, axes: DMat3) -> Self {
        let offset_lab = a.apply(centroid_ct) - b.apply(centroid_ct);
        Self {
            frame,
            angle_deg: b.rotation_angle_to_deg(a),
            distance_mm: offset_lab.length(),
            rotation: axes.transpose() * b.rotation.transpose() * a.rotation * axes,
            offset_mm: axes.transpose() * (b.rotation.transpose() * offset_lab),
        }
    }

    /// The rotation as a rotation vector (deg) along the axes it is expressed in.
    pub fn rotation_vector_deg(&self) -> DVec3 {
        let (axis, theta) = DQuat::from_mat3(&self.rotation).normalize().to_axis_angle();
        axis * theta.to_degrees()
    }

    /// The eight anatomical rows ([`ANATOMICAL_ROWS`]) of a difference taken in an
    /// anatomical frame: Cardan Z-X-Y angles (varus-valgus, internal-external, flexion-
    /// extension; deg), the offset (anterior-posterior, proximal-distal, medial-lateral; mm),
    /// then the total angle (deg) and distance (mm).
    pub fn anatomical(&self) -> [f64; 8] {
        let j = cardan_zxy(&self.rotation);
        let t = self.offset_mm;
        [
            j.varus_deg,
            j.rotation_deg,
            j.flexion_deg,
            self.angle_deg,
            t.x,
            t.y,
            t.z,
            self.distance_mm,
        ]
    }
}

/// Whether a row of the accuracy table is a rotation (deg) or a translation (mm).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// Degrees.
    Rotation,
    /// Millimetres.
    Translation,
}

impl Quantity {
    /// The unit's symbol.
    pub fn unit(self) -> &'static str {
        match self {
            Self::Rotation => "deg",
            Self::Translation => "mm",
        }
    }
}

/// One row of the accuracy table (Table 1 of the reference study).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Row {
    /// Key in JSON (with its unit).
    pub key: &'static str,
    /// Label in the Markdown table.
    pub label: &'static str,
    /// Rotation or translation.
    pub quantity: Quantity,
}

/// The rows in the order of [`PoseDifference::anatomical`]: for a right arm varus,
/// internal rotation, flexion, anterior, proximal and lateral are positive (ISB signs).
pub const ANATOMICAL_ROWS: [Row; 8] = [
    Row {
        key: "varus_valgus_deg",
        label: "Varus-valgus",
        quantity: Quantity::Rotation,
    },
    Row {
        key: "internal_external_deg",
        label: "Internal-external rotation",
        quantity: Quantity::Rotation,
    },
    Row {
        key: "flexion_extension_deg",
        label: "Flexion-extension",
        quantity: Quantity::Rotation,
    },
    Row {
        key: "total_rotation_deg",
        label: "Total rotation",
        quantity: Quantity::Rotation,
    },
    Row {
        key: "anterior_posterior_mm",
        label: "Anterior-posterior",
        quantity: Quantity::Translation,
    },
    Row {
        key: "proximal_distal_mm",
        label: "Proximal-distal",
        quantity: Quantity::Translation,
    },
    Row {
        key: "medial_lateral_mm",
        label: "Medial-lateral",
        quantity: Quantity::Translation,
    },
    Row {
        key: "total_translation_mm",
        label: "Total translation",
        quantity: Quantity::Translation,
    },
];

/// Differences of bone `bone` between `a` and the reference `b`, one per frame that both
/// hold, in frame order of `a`, at `centroid_ct` in `axes` (see [`PoseDifference::between`]).
pub fn differences(
    a: &PoseTable,
    b: &PoseTable,
    bone: &str,
    centroid_ct: DVec3,
    axes: DMat3,
) -> Vec<PoseDifference> {
    let reference = b.frames_of(bone);
    a.rows
        .iter()
        .filter(|r| r.bone == bone)
        .filter_map(|ra| {
            let rb = reference.get(&ra.frame)?;
            Some(PoseDifference::between(
                ra.frame,
                &ra.pose,
                &rb.pose,
                centroid_ct,
                axes,
            ))
        })
        .collect()
}

/// The bones of `a` that `b` holds too, in `a`'s order.
pub fn common_bones(a: &PoseTable, b: &PoseTable) -> Vec<String> {
    let in_b = b.bones();
    a.bones().into_iter().filter(|n| in_b.contains(n)).collect()
}

/// The frame a bone's errors are expressed in: its anatomical frame's axes and where they
/// came from, and the centroid (CT mm) the translations are measured at.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoneFrame {
    /// The anatomical frame (its origin is reported but not used: translations are of the
    /// centroid, see `docs/VALIDATION.md`).
    pub frame: AnatomicalFrame,
    /// The bone's voxel centroid (CT mm).
    pub centroid_ct: DVec3,
}

impl BoneFrame {
    /// A short description of how the axes were defined, for the report.
    pub fn describe(&self) -> String {
        match &self.frame.source {
            FrameDefinition::Isb => "ISB".into(),
            FrameDefinition::IsbWithStandIns { stand_ins } => {
                format!("ISB, stand-ins for {}", stand_ins.join(", "))
            }
            FrameDefinition::PrincipalAxes { missing } if missing.is_empty() => {
                "principal axes".into()
            }
            FrameDefinition::PrincipalAxes { missing } => {
                format!("principal axes (missing {})", missing.join(", "))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::pose_csv::PoseRecord;

    /// An anatomical frame whose axes are a proper rotation of the CT axes: X anterior =
    /// CT -y, Y proximal = CT +z, Z right = CT -x (a right arm in an LPS CT).
    fn axes() -> DMat3 {
        DMat3::from_cols(-DVec3::Y, DVec3::Z, -DVec3::X)
    }

    #[test]
    fn small_rotation_about_the_flexion_axis_reads_as_flexion_only() {
        let c = DVec3::new(10.0, -20.0, 30.0);
        let b = Pose::new(DMat3::from_rotation_x(0.3), DVec3::new(5.0, 6.0, 7.0)).unwrap();
        // A: B followed by 2 degrees about the bone's own Z (CT -x) through its centroid,
        // then 0.5 mm along its own Y (CT +z).
        let local = Pose::from_translation(DVec3::Z * 0.5).then_after(&Pose::rotation_about(
            -DVec3::X,
            2f64.to_radians(),
            c,
        ));
        let a = b.then_after(&local);
        let d = PoseDifference::between(3, &a, &b, c, axes());
        let rows = d.anatomical();
        assert!((rows[2] - 2.0).abs() < 1e-9, "flexion {rows:?}");
        assert!(rows[0].abs() < 1e-9 && rows[1].abs() < 1e-9, "{rows:?}");
        assert!((rows[3] - 2.0).abs() < 1e-9, "total {rows:?}");
        assert!((rows[5] - 0.5).abs() < 1e-9, "proximal {rows:?}");
        assert!(rows[4].abs() < 1e-9 && rows[6].abs() < 1e-9, "{rows:?}");
        assert!((rows[7] - 0.5).abs() < 1e-9);
        // The same difference in CT axes is a rotation vector along -x.
        let ct = PoseDifference::between(3, &a, &b, c, DMat3::IDENTITY);
        assert!((ct.rotation_vector_deg() - DVec3::new(-2.0, 0.0, 0.0)).length() < 1e-9);
        assert!((ct.offset_mm - DVec3::new(0.0, 0.0, 0.5)).length() < 1e-9);
    }

    #[test]
    fn varus_and_axial_rotation_land_in_their_rows() {
        let c = DVec3::ZERO;
        let b = Pose::IDENTITY;
        // 1 degree about the anterior axis (CT -y): varus (+ for a right arm).
        let varus = Pose::rotation_about(-DVec3::Y, 1f64.to_radians(), c);
        let rows = PoseDifference::between(0, &varus, &b, c, axes()).anatomical();
        assert!((rows[0] - 1.0).abs() < 1e-9 && rows[1].abs() < 1e-9 && rows[2].abs() < 1e-9);
        // -1.5 degrees about the long axis (CT +z): external rotation.
        let axial = Pose::rotation_about(DVec3::Z, (-1.5f64).to_radians(), c);
        let rows = PoseDifference::between(0, &axial, &b, c, axes()).anatomical();
        assert!(
            (rows[1] + 1.5).abs() < 1e-9 && rows[0].abs() < 1e-9,
            "{rows:?}"
        );
        // A translation along CT -x is medial-lateral (+Z = right).
        let shift = Pose::from_translation(-DVec3::X * 0.7);
        let rows = PoseDifference::between(0, &shift, &b, c, axes()).anatomical();
        assert!((rows[6] - 0.7).abs() < 1e-12 && rows[3] == 0.0, "{rows:?}");
    }

    #[test]
    fn differences_pair_frames_held_by_both() {
        let rec = |frame, bone: &str, x: f64| PoseRecord {
            frame,
            time_s: frame as f64,
            bone: bone.into(),
            pose: Pose::from_translation(DVec3::X * x),
            extra: vec![],
        };
        let a = PoseTable {
            extra_columns: vec![],
            rows: vec![rec(0, "r", 1.0), rec(1, "r", 2.0), rec(2, "u", 0.0)],
        };
        let b = PoseTable {
            extra_columns: vec![],
            rows: vec![rec(1, "r", 0.0), rec(2, "r", 0.0), rec(7, "h", 0.0)],
        };
        let d = differences(&a, &b, "r", DVec3::ZERO, DMat3::IDENTITY);
        assert_eq!(d.len(), 1);
        assert_eq!((d[0].frame, d[0].distance_mm), (1, 2.0));
        assert_eq!(common_bones(&a, &b), ["r"]);
    }
}
