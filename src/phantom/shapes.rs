//! The continuous shapes of the phantom, in the anatomical frame A of a right arm in the
//! anatomical position (elbow extended, forearm supinated): x to the patient's left (medial),
//! y posterior, z superior (DICOM LPS axes), origin at the centre of the elbow's flexion axis,
//! millimetres. Each bone is a blend of primitives sized like an adult's; the landmarks that
//! break rotational symmetry (tuberosity, crests, styloids, olecranon, coronoid, condyles) are
//! there on purpose, so that rotation about a long axis shows in a projection.
//!
//! Every shape is built through a [`Proportions`], which maps the standard phantom's points
//! and sizes to those of a varied one ([`AnatomyVariation`]). It moves primitives' points and
//! scales their radii, never warps space, so each shape keeps its exact or 1-Lipschitz
//! distance ([`super::sdf`]). The standard proportions are the identity, bit for bit.

use glam::DVec3;

use super::sdf::Shape;
use super::variant::{AnatomyVariation, Variant};

fn v(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

/// The standard capitellum's centre (A, mm) and radius: the ball the radial head turns on.
const CAPITELLUM: (DVec3, f64) = (DVec3::new(-13.0, -3.0, 0.0), 10.0);

/// The standard radial head's centre (A, mm): the top of its dish, on the forearm axis (a
/// varied phantom's: [`Proportions::radial_head_centre`]).
pub const RADIAL_HEAD_CENTRE: DVec3 = DVec3::new(-13.0, -1.0, -17.0);

/// The standard ulnar head's centre (A, mm): the distal end of the forearm (pronation) axis
/// (a varied phantom's: [`Proportions::ulnar_head_centre`]).
pub const ULNAR_HEAD_CENTRE: DVec3 = DVec3::new(6.0, 1.0, -236.0);

/// The span of the standard phantom's z (A, mm) holding the elbow joint (the humerus's
/// condyles and fossae, the olecranon, coronoid and radial head). It scales as a whole, by
/// the width factor along z too, so that the joint's surfaces keep fitting; the bones'
/// lengths beyond it scale by the length factor.
pub const JOINT_Z_MM: [f64; 2] = [-40.0, 20.0];

/// The span of the standard phantom's z (A, mm) over which the forearm's shafts bow: from
/// below the joint to the ulnar head, zero at both ends.
const BOW_Z_MM: [f64; 2] = [JOINT_Z_MM[0], ULNAR_HEAD_CENTRE.z];

/// The soft tissue's standard thickness (mm) outside the bones at each of the envelope's
/// stations (upper arm, elbow, proximal forearm, distal forearm, wrist): what
/// [`AnatomyVariation::soft_tissue_scale`] scales.
const TISSUE_MM: [f64; 5] = [28.0, 8.0, 14.0, 10.0, 5.0];

/// How a varied phantom's proportions map the standard phantom's A-frame points (mm) and sizes
/// (radii, blend radii, cortical thicknesses) to its own. Widths (x, y) scale by the width
/// factor about the forearm-elbow origin; z scales by the width factor inside
/// [`JOINT_Z_MM`] and by the length factor beyond it; the forearm's shafts bow laterally
/// (-x) by `shaft_bow_mm * sin(pi s)`, `s` running 0 -> 1 down the bowing span. The
/// standard ones ([`Variant::nominal`]) map everything to itself exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proportions {
    variation: AnatomyVariation,
    /// Whether `variation` is the standard one: then every map is the identity.
    standard: bool,
}

impl Proportions {
    /// The proportions of `variation`.
    pub fn new(variation: &AnatomyVariation) -> Self {
        Self {
            variation: *variation,
            standard: *variation == Variant::nominal().anatomy,
        }
    }

    /// Where the standard phantom's A-frame point `p` (mm) lies in this one.
    pub fn point(&self, p: DVec3) -> DVec3 {
        if self.standard {
            return p;
        }
        let w = self.variation.width_scale;
        DVec3::new(w * p.x - self.bow(p.z), w * p.y, self.z(p.z))
    }

    /// The z (A, mm) of the standard phantom's `z` in this one (continuous, piecewise linear).
    pub fn z(&self, z: f64) -> f64 {
        if self.standard {
            return z;
        }
        let (l, w) = (self.variation.length_scale, self.variation.width_scale);
        let [lo, hi] = JOINT_Z_MM;
        l * z + (w - l) * z.clamp(lo, hi)
    }

    /// The lateral bow (mm, towards -x) at the standard phantom's `z`.
    fn bow(&self, z: f64) -> f64 {
        let [top, bottom] = BOW_Z_MM;
        let s = ((z - top) / (bottom - top)).clamp(0.0, 1.0);
        self.variation.shaft_bow_mm * (std::f64::consts::PI * s).sin()
    }

    /// A size (mm: a radius across the bone, a blend radius) of the standard phantom in this one.
    pub fn size(&self, mm: f64) -> f64 {
        mm * self.variation.width_scale
    }

    /// A cortical thickness (mm) of the standard phantom in this one.
    pub fn cortex(&self, mm: f64) -> f64 {
        mm * self.variation.cortex_scale
    }

    /// A radius (mm) of the standard radial head (or of the notch it spins in) in this one.
    fn head(&self, mm: f64) -> f64 {
        self.size(mm) * self.variation.radial_head_scale
    }

    /// A soft-tissue radius `mm` of the standard envelope, `tissue_mm` of it outside the
    /// bones, in this one: the bones' part scales with the width, the tissue's with the
    /// soft-tissue factor too.
    fn tissue(&self, mm: f64, tissue_mm: f64) -> f64 {
        self.size(mm + (self.variation.soft_tissue_scale - 1.0) * tissue_mm)
    }

    /// The capitellum's centre (A, mm) and radius.
    pub fn capitellum(&self) -> (DVec3, f64) {
        let (c, r) = CAPITELLUM;
        (self.point(c), self.size(r))
    }

    /// The radial head's centre (A, mm): the top of its dish, on the forearm axis.
    pub fn radial_head_centre(&self) -> DVec3 {
        self.point(RADIAL_HEAD_CENTRE)
    }

    /// The ulnar head's centre (A, mm): the distal end of the forearm (pronation) axis.
    pub fn ulnar_head_centre(&self) -> DVec3 {
        self.point(ULNAR_HEAD_CENTRE)
    }

    fn cone(&self, a: DVec3, ra: f64, b: DVec3, rb: f64) -> Shape {
        Shape::RoundCone {
            a: self.point(a),
            b: self.point(b),
            ra: self.size(ra),
            rb: self.size(rb),
        }
    }

    fn ball(&self, c: DVec3, r: f64) -> Shape {
        Shape::Sphere {
            c: self.point(c),
            r: self.size(r),
        }
    }

    fn union(&self, parts: Vec<Shape>, k: f64) -> Shape {
        Shape::Union(parts, self.size(k))
    }

    fn subtract(&self, base: Shape, cut: Shape, k: f64) -> Shape {
        Shape::Subtract {
            base: Box::new(base),
            cut: Box::new(cut),
            k: self.size(k),
        }
    }

    /// `inner` (already varied) squeezed by `scale` about the standard point `centre`.
    fn scaled(&self, inner: Shape, centre: DVec3, scale: DVec3) -> Shape {
        Shape::Scaled {
            inner: Box::new(inner),
            centre: self.point(centre),
            scale,
        }
    }

    /// The half-space below the standard phantom's `z`.
    fn below(&self, z: f64) -> Shape {
        Shape::HalfSpace {
            n: DVec3::Z,
            offset: self.z(z),
        }
    }

    /// The half-space above the standard phantom's `z`.
    fn above(&self, z: f64) -> Shape {
        Shape::HalfSpace {
            n: -DVec3::Z,
            offset: -self.z(z),
        }
    }

    /// A border (crest) along the shaft segment from `a` to `b` (each a point and the
    /// shaft's radius there): a thin round cone of radius `ridge` standing `rise` mm proud
    /// of the shaft in the transverse direction `toward` (A frame, x-y plane). Blended into
    /// the shaft, three of them turn its round section into the rounded triangle of a real
    /// forearm bone, whose corners show where the bone has turned about its own axis.
    fn border(
        &self,
        (a, ra): (DVec3, f64),
        (b, rb): (DVec3, f64),
        toward: [f64; 2],
        rise: f64,
        ridge: f64,
    ) -> Shape {
        let dir = DVec3::new(toward[0], toward[1], 0.0).normalize();
        self.cone(
            a + dir * (ra + rise - ridge),
            ridge,
            b + dir * (rb + rise - ridge),
            ridge,
        )
    }
}

/// The point `s` of the way from `a` to `b`, with the radius interpolated likewise.
fn along(a: DVec3, ra: f64, b: DVec3, rb: f64, s: f64) -> (DVec3, f64) {
    (a.lerp(b, s), ra + (rb - ra) * s)
}

/// The distal humerus: shaft (cut flat 125 mm above the joint), the flared epicondyles (medial
/// one larger), olecranon and coronoid fossae, the ball of the capitellum laterally and the
/// spool of the trochlea medially.
pub fn humerus(m: &Proportions) -> Shape {
    let shaft = m.union(
        vec![
            m.cone(v(0.0, 1.0, 135.0), 10.0, v(0.5, 2.0, 45.0), 11.0),
            // The lateral and medial supracondylar ridges fan out to the epicondyles.
            m.cone(v(0.5, 2.0, 45.0), 9.0, v(-25.0, 3.0, 9.0), 5.5),
            m.cone(v(0.5, 2.0, 45.0), 9.0, v(28.0, 4.0, 8.0), 7.0),
            m.cone(v(-25.0, 3.0, 9.0), 6.0, v(28.0, 4.0, 8.0), 7.5),
        ],
        6.0,
    );
    let (cap_c, cap_r) = CAPITELLUM;
    let trochlea = m.subtract(
        m.cone(v(0.0, -0.5, 0.5), 10.0, v(18.0, 0.5, 0.0), 12.0),
        Shape::Torus {
            c: m.point(v(9.0, 0.0, 0.0)),
            axis: DVec3::X,
            major: m.size(13.0),
            minor: m.size(3.2),
        },
        1.5,
    );
    let condyles = m.union(vec![m.ball(cap_c, cap_r), trochlea], 2.0);
    let body = m.union(vec![shaft, condyles], 4.0);
    let fossae = m.union(
        vec![
            m.ball(v(8.0, 16.5, 11.0), 9.5),  // olecranon fossa, posterior
            m.ball(v(5.0, -11.0, 17.0), 4.5), // coronoid fossa, anterior
        ],
        0.0,
    );
    // Cut flat where the phantom's humerus ends, well inside the soft tissue.
    Shape::Intersect(vec![m.subtract(body, fossae, 2.0), m.below(125.0)])
}

/// The radius: an oval, dished radial head on the forearm axis, neck, the bicipital tuberosity
/// standing out anteromedially below the neck, a shaft bowed laterally whose section is a
/// rounded triangle (a sharp interosseous border facing the ulna, anterior and posterior
/// borders), and the distal flare with the radial styloid.
pub fn radius(m: &Proportions) -> Shape {
    let c = RADIAL_HEAD_CENTRE;
    let head = m.subtract(
        // Wider side to side than front to back (about 21 x 19 mm), like a real radial head;
        // the variation's ellipticity multiplies that ratio.
        m.scaled(
            Shape::Cylinder {
                a: m.point(v(c.x, c.y, -11.5)),
                b: m.point(v(c.x, c.y, -23.0)),
                r: m.head(10.5),
            },
            c,
            v(1.0, 0.9 / m.variation.radial_head_ellipticity, 1.0),
        ),
        // The dish that fits the capitellum (cartilage gap included).
        m.ball(CAPITELLUM.0, CAPITELLUM.1 + 3.0),
        1.0,
    );
    // The shaft's axis: neck, then bowing laterally down to the distal flare.
    let (p1, p2, p3, p4) = (
        v(-12.0, -1.0, -38.0),
        v(-18.5, -1.5, -100.0),
        v(-21.5, -1.0, -165.0),
        v(-20.0, 0.0, -215.0),
    );
    let (r1, r2, r3, r4) = (6.3, 6.5, 7.5, 10.0);
    let q1 = along(p1, r1, p2, r2, 0.3);
    let q2 = along(p3, r3, p4, r4, 0.4);
    let q3 = along(p1, r1, p2, r2, 0.5);
    let q4 = along(p3, r3, p4, r4, 0.3);
    let shaft = m.union(
        vec![
            m.cone(v(c.x, c.y, -22.0), 7.0, p1, r1),
            m.cone(p1, r1, p2, r2),
            m.cone(p2, r2, p3, r3),
            m.cone(p3, r3, p4, r4),
            // Interosseous border, sharp and facing the ulna (medial, +x).
            m.border(q1, q2, [1.0, 0.27], 2.8, 1.0),
            // Anterior and posterior borders, lower, laterally round the shaft.
            m.border(q3, q4, [-0.45, -0.9], 1.2, 1.0),
            m.border(q3, q4, [-0.45, 0.9], 1.2, 1.0),
        ],
        3.0,
    );
    // The bicipital tuberosity: an oval boss about 17 mm long standing 4 mm proud of the
    // shaft anteromedially (biceps insertion).
    let tuberosity = m.cone(v(-9.0, -5.8, -34.0), 4.5, v(-10.3, -5.6, -51.0), 3.8);
    let distal = m.union(
        vec![
            m.scaled(
                m.cone(v(-20.0, 0.0, -215.0), 10.0, v(-19.0, 0.0, -240.0), 13.0),
                v(-19.5, 0.0, -230.0),
                v(1.0, 0.72, 1.0),
            ),
            m.cone(v(-27.0, 0.5, -236.0), 5.0, v(-31.0, 1.0, -252.0), 2.2), // styloid
            // Lister's tubercle on the dorsal (posterior) face.
            m.ball(v(-20.0, 8.0, -236.0), 3.0),
        ],
        3.0,
    );
    m.union(vec![head, shaft, tuberosity, distal], 3.0)
}

/// The ulna: olecranon behind the trochlea, coronoid process in front, the trochlear and
/// radial notches carved out, a tapering shaft with a sharp interosseous crest facing the
/// radius, the distal head and the ulnar styloid (posteromedial).
pub fn ulna(m: &Proportions) -> Shape {
    let proximal = m.union(
        vec![
            m.cone(v(9.0, 16.0, 10.0), 7.5, v(10.0, 11.0, -20.0), 10.0), // olecranon
            m.cone(v(9.5, 1.0, -24.0), 7.5, v(8.5, -12.0, -11.0), 4.0),  // coronoid
            m.cone(v(10.0, 7.0, -22.0), 10.0, v(8.0, 3.0, -80.0), 7.0),
        ],
        5.0,
    );
    let (u0, u1, u2, u3) = (
        v(10.0, 7.0, -22.0),
        v(8.0, 3.0, -80.0),
        v(5.5, 1.5, -160.0),
        v(5.0, 1.0, -226.0),
    );
    let (w0, w1, w2, w3) = (10.0, 7.0, 5.5, 5.5);
    let e1 = along(u0, w0, u1, w1, 0.65);
    let e2 = along(u2, w2, u3, w3, 0.5);
    let shaft = m.union(
        vec![
            m.cone(u1, w1, u2, w2),
            m.cone(u2, w2, u3, w3),
            // Interosseous crest, sharp and facing the radius.
            m.border(e1, e2, [-1.0, -0.27], 2.5, 1.0),
        ],
        3.0,
    );
    let distal = m.union(
        vec![
            m.ball(ULNAR_HEAD_CENTRE, 7.5),
            m.cone(v(9.0, 5.0, -238.0), 3.5, v(10.0, 6.5, -251.0), 1.8), // styloid
        ],
        2.5,
    );
    let body = m.union(vec![proximal, shaft, distal], 4.0);
    let notches = m.union(
        vec![
            // Trochlear notch: the trochlea plus its cartilage.
            Shape::Cylinder {
                a: m.point(v(-1.0, 0.0, 0.0)),
                b: m.point(v(21.0, 0.0, 0.0)),
                r: m.size(13.5),
            },
            // Radial notch: room for the radial head to spin.
            Shape::Cylinder {
                a: m.point(v(RADIAL_HEAD_CENTRE.x, RADIAL_HEAD_CENTRE.y, -9.0)),
                b: m.point(v(RADIAL_HEAD_CENTRE.x, RADIAL_HEAD_CENTRE.y, -26.0)),
                r: m.head(12.5),
            },
        ],
        0.0,
    );
    m.subtract(body, notches, 2.0)
}

/// The soft-tissue envelope: distal upper arm, elbow and forearm down to the wrist, flattened
/// front to back, cut flat at both ends like the phantom's. It follows the bones' proportions
/// (and bow), its tissue outside them scaled by the soft-tissue factor.
pub fn envelope(m: &Proportions) -> Shape {
    let stations = [
        (v(2.0, 5.0, 135.0), 44.0),
        (v(2.0, 3.0, 0.0), 42.0),
        (v(-4.0, 1.0, -80.0), 38.0),
        (v(-6.0, 0.5, -170.0), 32.0),
        (v(-7.0, 0.5, -255.0), 30.0),
    ];
    let radii: Vec<f64> = stations
        .iter()
        .zip(TISSUE_MM)
        .map(|(&(_, r), t)| m.tissue(r, t))
        .collect();
    let limb = m.union(
        (1..stations.len())
            .map(|i| Shape::RoundCone {
                a: m.point(stations[i - 1].0),
                b: m.point(stations[i].0),
                ra: radii[i - 1],
                rb: radii[i],
            })
            .collect(),
        10.0,
    );
    Shape::Intersect(vec![
        m.scaled(limb, v(0.0, 2.0, 0.0), v(1.0, 0.8, 1.0)),
        m.below(135.0),
        m.above(-265.0),
    ])
}
