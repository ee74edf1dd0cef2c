//! The phantom as a whole: the three bones with their cortical shells, the soft-tissue
//! envelope, the eight steel beads seated on landmarks of the radius and ulna, the materials'
//! CT numbers, and where the anatomical frame A of [`super::shapes`] sits in the CT frame.
//! Like the Kyoto Kagaku arm phantom the bones are one bone-like material (~350 HU) in a
//! polyurethane-like soft tissue (~0 HU), and the beads are 1.5 mm stainless-steel balls.

use glam::DVec3;

use super::sdf::Shape;
use super::shapes::{self, Proportions};
use super::variant::{AnatomyVariation, Variant};

/// CT number of the cortical bone material (HU at the CT's effective energy).
pub const HU_CORTICAL: f64 = 350.0;
/// Volume fraction of bone material in cancellous bone; the rest is soft-tissue-like marrow,
/// so cancellous bone reads `HU_CORTICAL * CANCELLOUS_BONE_FRACTION` (~175 HU).
pub const CANCELLOUS_BONE_FRACTION: f64 = 0.5;
/// CT number of the soft tissue (HU).
pub const HU_SOFT: f64 = 0.0;
/// CT number of air (HU).
pub const HU_AIR: f64 = -1000.0;
/// CT number of stainless steel before partial-volume averaging (HU; an extended-range
/// scanner, so a bead's centre voxel is far above any bone).
pub const HU_STEEL: f64 = 30_000.0;
/// Radius of a steel bead (mm): 1.5 mm balls.
pub const BEAD_RADIUS_MM: f64 = 0.75;

/// Label values of the bones in the label volume (0 is background).
pub const LABEL_HUMERUS: u16 = 1;
/// See [`LABEL_HUMERUS`].
pub const LABEL_RADIUS: u16 = 2;
/// See [`LABEL_HUMERUS`].
pub const LABEL_ULNA: u16 = 3;

/// Which of the three bones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BoneId {
    /// The distal humerus.
    Humerus,
    /// The radius.
    Radius,
    /// The ulna.
    Ulna,
}

impl BoneId {
    /// All bones, in label order.
    pub const ALL: [BoneId; 3] = [BoneId::Humerus, BoneId::Radius, BoneId::Ulna];

    /// The bone's name as used in `study.json`, `truth.csv` and the bead CSVs.
    pub fn name(self) -> &'static str {
        match self {
            BoneId::Humerus => "humerus",
            BoneId::Radius => "radius",
            BoneId::Ulna => "ulna",
        }
    }

    /// Position in [`BoneId::ALL`] (and in [`Phantom::bones`]).
    pub fn index(self) -> usize {
        self.label() as usize - 1
    }

    /// The bone's value in the label volume.
    pub fn label(self) -> u16 {
        match self {
            BoneId::Humerus => LABEL_HUMERUS,
            BoneId::Radius => LABEL_RADIUS,
            BoneId::Ulna => LABEL_ULNA,
        }
    }
}

/// How thick the cortex is along a bone: `end_mm` at the two ends of the segment
/// `proximal -> distal` (A frame, mm), thickening to `mid_mm` in the middle of the shaft.
#[derive(Debug, Clone, Copy)]
pub struct Cortex {
    /// Proximal end of the bone's axis (A, mm).
    pub proximal: DVec3,
    /// Distal end of the bone's axis (A, mm).
    pub distal: DVec3,
    /// Cortical thickness at the ends (mm): thin shells over the epiphyses.
    pub end_mm: f64,
    /// Cortical thickness at mid-shaft (mm).
    pub mid_mm: f64,
}

impl Cortex {
    /// Cortical thickness (mm) at the A-frame point `p`.
    pub fn thickness(&self, p: DVec3) -> f64 {
        let axis = self.distal - self.proximal;
        let s = ((p - self.proximal).dot(axis) / axis.length_squared()).clamp(0.0, 1.0);
        let bump = (std::f64::consts::PI * s).sin().powi(2);
        self.end_mm + (self.mid_mm - self.end_mm) * bump
    }
}

/// One bone of the phantom.
#[derive(Debug, Clone)]
pub struct BoneSpec {
    /// Which bone.
    pub id: BoneId,
    /// Its outer surface (A frame, mm).
    pub shape: Shape,
    /// Its cortical shell.
    pub cortex: Cortex,
    /// A box holding the bone (A frame, mm), to skip its distance function far away.
    pub bounds: [DVec3; 2],
}

impl BoneSpec {
    fn new(id: BoneId, shape: Shape, cortex: Cortex) -> Self {
        let bounds = shape.bounds();
        Self {
            id,
            shape,
            cortex,
            bounds,
        }
    }

    /// Whether the ball of radius `r` (mm) about `p` (A frame) surely misses the bone.
    pub fn far_from(&self, p: DVec3, r: f64) -> bool {
        let [lo, hi] = self.bounds;
        (p + r).cmplt(lo).any() || (p - r).cmpgt(hi).any()
    }
}

/// A steel bead rigidly fixed to a bone.
#[derive(Debug, Clone)]
pub struct Bead {
    /// Name (e.g. `radius_styloid`).
    pub name: String,
    /// The bone it is glued to.
    pub bone: BoneId,
    /// Centre in the CT frame (mm).
    pub centre_ct: DVec3,
}

/// The whole phantom, ready to voxelise and to film.
#[derive(Debug, Clone)]
pub struct Phantom {
    /// The bones, in label order ([`BoneId::ALL`]).
    pub bones: [BoneSpec; 3],
    /// The soft-tissue envelope (A frame, mm).
    pub envelope: Shape,
    /// The eight beads.
    pub beads: Vec<Bead>,
    /// Where the A-frame origin lies in the CT frame (mm): `x_CT = x_A + a_to_ct`. The CT is
    /// not centred on the elbow, as a real scan would not be.
    pub a_to_ct: DVec3,
    /// The proportions it was built with (the standard ones for [`Phantom::new`]).
    pub proportions: Proportions,
}

/// Landmarks (A frame, mm) near which the beads are glued, four per forearm bone and not on
/// one line; each bead is then moved onto the bone surface, half sunk in like the phantom's.
const BEAD_LANDMARKS: [(&str, BoneId, [f64; 3]); 8] = [
    ("radius_head", BoneId::Radius, [-25.0, -1.0, -17.0]),
    ("radius_tuberosity", BoneId::Radius, [-6.0, -10.0, -42.0]),
    ("radius_shaft", BoneId::Radius, [-19.0, 7.0, -125.0]),
    ("radius_styloid", BoneId::Radius, [-33.0, 1.0, -248.0]),
    ("ulna_olecranon", BoneId::Ulna, [9.0, 25.0, 12.0]),
    ("ulna_coronoid", BoneId::Ulna, [8.5, -17.0, -13.0]),
    ("ulna_shaft", BoneId::Ulna, [14.0, 2.0, -120.0]),
    ("ulna_styloid", BoneId::Ulna, [12.0, 8.0, -252.0]),
];

impl Phantom {
    /// The standard phantom (a right arm; deterministic, no parameters).
    pub fn new() -> Self {
        Self::varied(&Variant::nominal().anatomy)
    }

    /// The phantom with `variation`'s proportions ([`Proportions`]; nominal: [`Phantom::new`]).
    pub fn varied(variation: &AnatomyVariation) -> Self {
        let m = Proportions::new(variation);
        let cortex = |proximal, distal, end_mm, mid_mm| Cortex {
            proximal: m.point(proximal),
            distal: m.point(distal),
            end_mm: m.cortex(end_mm),
            mid_mm: m.cortex(mid_mm),
        };
        let bones = [
            BoneSpec::new(
                BoneId::Humerus,
                shapes::humerus(&m),
                cortex(
                    DVec3::new(0.0, 1.0, 125.0),
                    DVec3::new(0.0, 0.0, -10.0),
                    1.2,
                    3.2,
                ),
            ),
            BoneSpec::new(
                BoneId::Radius,
                shapes::radius(&m),
                cortex(
                    shapes::RADIAL_HEAD_CENTRE,
                    DVec3::new(-20.0, 0.0, -250.0),
                    1.0,
                    2.6,
                ),
            ),
            BoneSpec::new(
                BoneId::Ulna,
                shapes::ulna(&m),
                cortex(
                    DVec3::new(9.0, 12.0, 15.0),
                    shapes::ULNAR_HEAD_CENTRE,
                    1.0,
                    2.6,
                ),
            ),
        ];
        let a_to_ct = DVec3::new(18.5, 142.0, -655.0);
        let beads = BEAD_LANDMARKS
            .iter()
            .map(|&(name, bone, p)| {
                let spec = &bones[bone.index()];
                let near = m.point(DVec3::from_array(p));
                Bead {
                    name: name.to_string(),
                    bone,
                    centre_ct: spec.shape.project_to_surface(near) + a_to_ct,
                }
            })
            .collect();
        Self {
            bones,
            envelope: shapes::envelope(&m),
            beads,
            a_to_ct,
            proportions: m,
        }
    }

    /// The spec of bone `id`.
    pub fn bone(&self, id: BoneId) -> &BoneSpec {
        &self.bones[id.index()]
    }

    /// The forearm (pronation-supination) axis in the CT frame: a point on it (the radial
    /// head centre, mm) and its unit direction pointing proximally (from the ulnar head).
    pub fn forearm_axis_ct(&self) -> (DVec3, DVec3) {
        let head = self.proportions.radial_head_centre();
        let dir = (head - self.proportions.ulnar_head_centre()).normalize();
        let head = head + self.a_to_ct;
        (head, dir)
    }

    /// The ulnar head centre in the CT frame (mm), the distal end of the forearm axis.
    pub fn ulnar_head_ct(&self) -> DVec3 {
        self.proportions.ulnar_head_centre() + self.a_to_ct
    }
}

impl Default for Phantom {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phantom::sdf::Shape;

    /// A regular lattice of points (mm) over `[lo, hi]` with `step` spacing.
    fn lattice(lo: DVec3, hi: DVec3, step: f64) -> impl Iterator<Item = DVec3> {
        let n = ((hi - lo) / step).ceil().as_uvec3();
        (0..n.z).flat_map(move |k| {
            (0..n.y).flat_map(move |j| {
                (0..n.x).map(move |i| lo + DVec3::new(i as f64, j as f64, k as f64) * step)
            })
        })
    }

    /// Asserts that `p`'s bones (sampled on a lattice of `step` mm) keep 0.5 mm apart and
    /// 2 mm inside the skin.
    fn assert_apart_and_inside(p: &Phantom, step: f64, what: &str) {
        for (n, a) in p.bones.iter().enumerate() {
            let [lo, hi] = a.shape.bounds();
            let mut inside = 0;
            for x in lattice(lo, hi, step) {
                if a.shape.distance(x) < 0.0 {
                    inside += 1;
                    assert!(
                        p.envelope.distance(x) < -2.0,
                        "{what}: {:?} at {x} near the skin",
                        a.id
                    );
                    for b in &p.bones[n + 1..] {
                        assert!(
                            b.shape.distance(x) > 0.5,
                            "{what}: {:?} meets {:?} at {x}",
                            a.id,
                            b.id
                        );
                    }
                }
            }
            let volume = f64::from(inside) * step.powi(3);
            assert!(
                volume > 10_000.0,
                "{what}: {:?} has only {volume} mm^3",
                a.id
            );
        }
    }

    /// Asserts that `p`'s eight beads sit on their bones, apart, four per forearm bone and not
    /// on one line.
    fn assert_beads_seated(p: &Phantom, what: &str) {
        assert_eq!(p.beads.len(), 8);
        for b in &p.beads {
            let d = p.bone(b.bone).shape.distance(b.centre_ct - p.a_to_ct);
            assert!(d.abs() < 1e-3, "{what}: {} is {d} mm off its bone", b.name);
        }
        for (i, a) in p.beads.iter().enumerate() {
            for b in &p.beads[i + 1..] {
                assert!((a.centre_ct - b.centre_ct).length() > 10.0, "{what}");
            }
        }
        // Four beads per bone, not collinear: the smallest singular direction spread is wide.
        for bone in [BoneId::Radius, BoneId::Ulna] {
            let pts: Vec<DVec3> = p
                .beads
                .iter()
                .filter(|b| b.bone == bone)
                .map(|b| b.centre_ct)
                .collect();
            assert_eq!(pts.len(), 4);
            let axis = (pts[3] - pts[0]).normalize();
            let off = pts
                .iter()
                .map(|q| (*q - pts[0]).reject_from(axis).length())
                .fold(0.0, f64::max);
            assert!(
                off > 8.0,
                "{what}: {bone:?} beads nearly collinear ({off} mm)"
            );
        }
    }

    #[test]
    fn bones_do_not_touch_and_sit_inside_the_soft_tissue() {
        assert_apart_and_inside(&Phantom::new(), 1.0, "standard");
    }

    #[test]
    fn beads_sit_on_their_bones_apart_from_each_other() {
        assert_beads_seated(&Phantom::new(), "standard");
    }

    /// The standard anatomy of variant `n` (1..=20) and its phantom.
    fn varied(n: u32) -> (AnatomyVariation, Phantom) {
        let a = Variant::new(n).anatomy;
        (a, Phantom::varied(&a))
    }

    #[test]
    fn varied_bones_do_not_touch_sit_inside_the_skin_and_carry_their_beads() {
        for n in 1..=20 {
            let (_, p) = varied(n);
            let what = format!("variant {n}");
            assert_apart_and_inside(&p, 1.5, &what);
            assert_beads_seated(&p, &what);
        }
    }

    /// How far (mm) from `from` (inside `shape`) along the unit `dir` its surface lies.
    fn reach(shape: &Shape, from: DVec3, dir: DVec3) -> f64 {
        assert!(shape.distance(from) < 0.0, "{from} is outside");
        let (mut lo, mut hi) = (0.0, 0.0);
        while shape.distance(from + dir * hi) < 0.0 {
            lo = hi;
            hi += 0.25;
        }
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if shape.distance(from + dir * mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Sizes of a phantom (mm), measured on its shapes.
    #[derive(Debug)]
    struct Sizes {
        /// The radius's length, head rim to styloid tip, and the rim's z.
        radius: (f64, f64),
        /// The ulna's length (bounds along z) and its top's z.
        ulna: (f64, f64),
        /// The humerus's width (bounds along x).
        humerus_width: f64,
        /// The radial head's radius laterally and posteriorly.
        head: (f64, f64),
        /// The x of the radius's lateral surface at mid-shaft.
        shaft_x: f64,
        /// The soft tissue's thickness lateral to it.
        tissue: f64,
        /// The gaps of the radius to the capitellum and of the ulna to the trochlea.
        gaps: (f64, f64),
    }

    /// Standard z (A, mm) of the mid-shaft where [`Sizes`] measures the bow and the tissue.
    const MID_SHAFT_Z: f64 = -138.0;

    fn sizes(p: &Phantom) -> Sizes {
        let m = &p.proportions;
        let radius = &p.bone(BoneId::Radius).shape;
        let ulna = &p.bone(BoneId::Ulna).shape;
        let humerus = &p.bone(BoneId::Humerus).shape;
        let rim = m.point(DVec3::new(-21.0, -1.0, -17.0));
        let rim_z = rim.z + reach(radius, rim, DVec3::Z);
        let styloid = m.point(DVec3::new(-29.0, 0.75, -244.0));
        let tip_z = styloid.z - reach(radius, styloid, -DVec3::Z);
        let [ulo, uhi] = ulna.bounds();
        let [hlo, hhi] = humerus.bounds();
        let head = m.radial_head_centre();
        // The shaft's axis at mid-shaft, between its standard points at z -100 and -165.
        let t = (MID_SHAFT_Z + 100.0) / -65.0;
        let axis = DVec3::new(-18.5, -1.5, -100.0).lerp(DVec3::new(-21.5, -1.0, -165.0), t);
        let axis = m.point(axis);
        let lateral = axis - DVec3::X * reach(radius, axis, -DVec3::X);
        let (cap, cap_r) = m.capitellum();
        let trochlea = m.point(DVec3::new(9.0, 0.0, 0.0));
        let trochlea = trochlea - DVec3::Z * reach(humerus, trochlea, -DVec3::Z);
        Sizes {
            radius: (rim_z - tip_z, rim_z),
            ulna: (uhi.z - ulo.z, uhi.z),
            humerus_width: hhi.x - hlo.x,
            head: (
                reach(radius, head, -DVec3::X),
                reach(radius, head, DVec3::Y),
            ),
            shaft_x: lateral.x,
            tissue: reach(&p.envelope, lateral, -DVec3::X),
            gaps: (
                radius.distance(cap - DVec3::Z * cap_r),
                ulna.distance(trochlea),
            ),
        }
    }

    #[test]
    fn varied_sizes_change_by_the_drawn_factors() {
        let s = sizes(&Phantom::new());
        let standard = Phantom::new();
        // A length whose part above the joint span's bottom scales by the width factor.
        let expected = |(length, top): (f64, f64), a: &AnatomyVariation| {
            let joint = top.min(shapes::JOINT_Z_MM[1]) - shapes::JOINT_Z_MM[0];
            joint * a.width_scale + (length - joint) * a.length_scale
        };
        // The standard tissue lateral to the mid-shaft: between the envelope's stations at
        // z -80 (14 mm) and -170 (10 mm).
        let tissue = 14.0 - 4.0 * (MID_SHAFT_Z + 80.0) / -90.0;
        for n in 1..=20 {
            let (a, p) = varied(n);
            let got = sizes(&p);
            let (w, head) = (a.width_scale, a.radial_head_scale);
            let what = format!("variant {n}: {a:?}, {got:?}");
            // The bones' round tips (some 4 mm of them) scale with the width.
            let tips = 4.0 * (a.width_scale - a.length_scale).abs() + 0.1;
            assert!(
                (got.radius.0 - expected(s.radius, &a)).abs() < tips,
                "{what}"
            );
            assert!((got.ulna.0 - expected(s.ulna, &a)).abs() < tips, "{what}");
            assert!(
                (got.humerus_width / s.humerus_width - w).abs() < 1e-9,
                "{what}"
            );
            assert!((got.head.0 - s.head.0 * w * head).abs() < 0.05, "{what}");
            let posterior = s.head.1 * w * head / a.radial_head_ellipticity;
            assert!((got.head.1 - posterior).abs() < 0.15, "{what}");
            // Only the primitives' points bow, so at mid-shaft the bow is that interpolated
            // between the shaft's points at z -100 and -165 (sin(pi s) = 0.82 and 0.91).
            let bow = w * s.shaft_x - got.shaft_x;
            assert!((bow - 0.87 * a.shaft_bow_mm).abs() < 0.05, "{what}");
            // The skin bows less there (0.78 of it, between the envelope's stations at z -80
            // and -170), so the bow thins the tissue a little.
            let thicker = got.tissue / w - s.tissue + 0.1 * a.shaft_bow_mm / w;
            let drawn = (a.soft_tissue_scale - 1.0) * tissue;
            assert!((thicker - drawn).abs() < 0.1, "{what}");
            // The joint scales as a whole: its gaps by the width factor.
            assert!((got.gaps.0 / s.gaps.0 - w).abs() < 1e-9, "{what}");
            assert!((got.gaps.1 / s.gaps.1 - w).abs() < 1e-9, "{what}");
            for (b, sb) in p.bones.iter().zip(&standard.bones) {
                let scale = b.cortex.mid_mm / sb.cortex.mid_mm;
                assert!((scale - a.cortex_scale).abs() < 1e-12, "{what}");
            }
        }
    }
}
