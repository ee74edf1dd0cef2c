//! The continuous shapes of the phantom, in the anatomical frame A of a right arm in the
//! anatomical position (elbow extended, forearm supinated): x to the patient's left (medial),
//! y posterior, z superior (DICOM LPS axes), origin at the centre of the elbow's flexion axis,
//! millimetres. Each bone is a blend of primitives sized like an adult's; the landmarks that
//! break rotational symmetry (tuberosity, crests, styloids, olecranon, coronoid, condyles) are
//! there on purpose, so that rotation about a long axis shows in a projection.

use glam::DVec3;

use super::sdf::Shape;

fn v(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

fn cone(a: DVec3, ra: f64, b: DVec3, rb: f64) -> Shape {
    Shape::RoundCone { a, b, ra, rb }
}

fn ball(c: DVec3, r: f64) -> Shape {
    Shape::Sphere { c, r }
}

/// A border (crest) along the shaft segment from `a` (radius `ra`) to `b` (radius `rb`): a
/// thin round cone of radius `ridge` standing `rise` mm proud of the shaft in the transverse
/// direction `toward` (A frame, x-y plane). Blended into the shaft, three of them turn its
/// round section into the rounded triangle of a real forearm bone, whose corners show where
/// the bone has turned about its own axis.
fn border(a: DVec3, ra: f64, b: DVec3, rb: f64, toward: [f64; 2], rise: f64, ridge: f64) -> Shape {
    let dir = DVec3::new(toward[0], toward[1], 0.0).normalize();
    cone(
        a + dir * (ra + rise - ridge),
        ridge,
        b + dir * (rb + rise - ridge),
        ridge,
    )
}

/// The point `s` of the way from `a` to `b`, with the radius interpolated likewise.
fn along(a: DVec3, ra: f64, b: DVec3, rb: f64, s: f64) -> (DVec3, f64) {
    (a.lerp(b, s), ra + (rb - ra) * s)
}

/// Centre (A, mm) and radius of the capitellum, the ball the radial head turns on.
pub const CAPITELLUM: (DVec3, f64) = (DVec3::new(-13.0, -3.0, 0.0), 10.0);

/// Centre (A, mm) of the top of the radial head's dish (on the forearm axis).
pub const RADIAL_HEAD_CENTRE: DVec3 = DVec3::new(-13.0, -1.0, -17.0);

/// Centre (A, mm) of the ulnar head, the distal end of the forearm (pronation) axis.
pub const ULNAR_HEAD_CENTRE: DVec3 = DVec3::new(6.0, 1.0, -236.0);

/// The distal humerus: shaft (cut flat 125 mm above the joint), the flared epicondyles (medial
/// one larger), olecranon and coronoid fossae, the ball of the capitellum laterally and the
/// spool of the trochlea medially.
pub fn humerus() -> Shape {
    let shaft = Shape::Union(
        vec![
            cone(v(0.0, 1.0, 135.0), 10.0, v(0.5, 2.0, 45.0), 11.0),
            // The lateral and medial supracondylar ridges fan out to the epicondyles.
            cone(v(0.5, 2.0, 45.0), 9.0, v(-25.0, 3.0, 9.0), 5.5),
            cone(v(0.5, 2.0, 45.0), 9.0, v(28.0, 4.0, 8.0), 7.0),
            cone(v(-25.0, 3.0, 9.0), 6.0, v(28.0, 4.0, 8.0), 7.5),
        ],
        6.0,
    );
    let (cap_c, cap_r) = CAPITELLUM;
    let trochlea = Shape::Subtract {
        base: Box::new(cone(v(0.0, -0.5, 0.5), 10.0, v(18.0, 0.5, 0.0), 12.0)),
        cut: Box::new(Shape::Torus {
            c: v(9.0, 0.0, 0.0),
            axis: DVec3::X,
            major: 13.0,
            minor: 3.2,
        }),
        k: 1.5,
    };
    let condyles = Shape::Union(vec![ball(cap_c, cap_r), trochlea], 2.0);
    let body = Shape::Union(vec![shaft, condyles], 4.0);
    let fossae = Shape::Union(
        vec![
            ball(v(8.0, 16.5, 11.0), 9.5),  // olecranon fossa, posterior
            ball(v(5.0, -11.0, 17.0), 4.5), // coronoid fossa, anterior
        ],
        0.0,
    );
    // Cut flat where the phantom's humerus ends, well inside the soft tissue.
    Shape::Intersect(vec![
        Shape::Subtract {
            base: Box::new(body),
            cut: Box::new(fossae),
            k: 2.0,
        },
        Shape::HalfSpace {
            n: DVec3::Z,
            offset: 125.0,
        },
    ])
}

/// The radius: an oval, dished radial head on the forearm axis, neck, the bicipital tuberosity
/// standing out anteromedially below the neck, a shaft bowed laterally whose section is a
/// rounded triangle (a sharp interosseous border facing the ulna, anterior and posterior
/// borders), and the distal flare with the radial styloid.
pub fn radius() -> Shape {
    let c = RADIAL_HEAD_CENTRE;
    let head = Shape::Subtract {
        // Wider side to side than front to back (about 21 x 19 mm), like a real radial head.
        base: Box::new(Shape::Scaled {
            inner: Box::new(Shape::Cylinder {
                a: v(c.x, c.y, -11.5),
                b: v(c.x, c.y, -23.0),
                r: 10.5,
            }),
            centre: c,
            scale: v(1.0, 0.9, 1.0),
        }),
        // The dish that fits the capitellum (cartilage gap included).
        cut: Box::new(ball(CAPITELLUM.0, CAPITELLUM.1 + 3.0)),
        k: 1.0,
    };
    // The shaft's axis: neck, then bowing laterally down to the distal flare.
    let (p1, p2, p3, p4) = (
        v(-12.0, -1.0, -38.0),
        v(-18.5, -1.5, -100.0),
        v(-21.5, -1.0, -165.0),
        v(-20.0, 0.0, -215.0),
    );
    let (r1, r2, r3, r4) = (6.3, 6.5, 7.5, 10.0);
    let (q1, s1) = along(p1, r1, p2, r2, 0.3);
    let (q2, s2) = along(p3, r3, p4, r4, 0.4);
    let (q3, s3) = along(p1, r1, p2, r2, 0.5);
    let (q4, s4) = along(p3, r3, p4, r4, 0.3);
    let shaft = Shape::Union(
        vec![
            cone(v(c.x, c.y, -22.0), 7.0, p1, r1),
            cone(p1, r1, p2, r2),
            cone(p2, r2, p3, r3),
            cone(p3, r3, p4, r4),
            // Interosseous border, sharp and facing the ulna (medial, +x).
            border(q1, s1, q2, s2, [1.0, 0.27], 2.8, 1.0),
            // Anterior and posterior borders, lower, laterally round the shaft.
            border(q3, s3, q4, s4, [-0.45, -0.9], 1.2, 1.0),
            border(q3, s3, q4, s4, [-0.45, 0.9], 1.2, 1.0),
        ],
        3.0,
    );
    // The bicipital tuberosity: an oval boss about 17 mm long standing 4 mm proud of the
    // shaft anteromedially (biceps insertion).
    let tuberosity = cone(v(-9.0, -5.8, -34.0), 4.5, v(-10.3, -5.6, -51.0), 3.8);
    let distal = Shape::Union(
        vec![
            Shape::Scaled {
                inner: Box::new(cone(
                    v(-20.0, 0.0, -215.0),
                    10.0,
                    v(-19.0, 0.0, -240.0),
                    13.0,
                )),
                centre: v(-19.5, 0.0, -230.0),
                scale: v(1.0, 0.72, 1.0),
            },
            cone(v(-27.0, 0.5, -236.0), 5.0, v(-31.0, 1.0, -252.0), 2.2), // styloid
            // Lister's tubercle on the dorsal (posterior) face.
            ball(v(-20.0, 8.0, -236.0), 3.0),
        ],
        3.0,
    );
    Shape::Union(vec![head, shaft, tuberosity, distal], 3.0)
}

/// The ulna: olecranon behind the trochlea, coronoid process in front, the trochlear and
/// radial notches carved out, a tapering shaft with a sharp interosseous crest facing the
/// radius, the distal head and the ulnar styloid (posteromedial).
pub fn ulna() -> Shape {
    let proximal = Shape::Union(
        vec![
            cone(v(9.0, 16.0, 10.0), 7.5, v(10.0, 11.0, -20.0), 10.0), // olecranon
            cone(v(9.5, 1.0, -24.0), 7.5, v(8.5, -12.0, -11.0), 4.0),  // coronoid
            cone(v(10.0, 7.0, -22.0), 10.0, v(8.0, 3.0, -80.0), 7.0),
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
    let (e1, f1) = along(u0, w0, u1, w1, 0.65);
    let (e2, f2) = along(u2, w2, u3, w3, 0.5);
    let shaft = Shape::Union(
        vec![
            cone(u1, w1, u2, w2),
            cone(u2, w2, u3, w3),
            // Interosseous crest, sharp and facing the radius.
            border(e1, f1, e2, f2, [-1.0, -0.27], 2.5, 1.0),
        ],
        3.0,
    );
    let distal = Shape::Union(
        vec![
            ball(ULNAR_HEAD_CENTRE, 7.5),
            cone(v(9.0, 5.0, -238.0), 3.5, v(10.0, 6.5, -251.0), 1.8), // styloid
        ],
        2.5,
    );
    let body = Shape::Union(vec![proximal, shaft, distal], 4.0);
    let notches = Shape::Union(
        vec![
            // Trochlear notch: the trochlea plus its cartilage.
            Shape::Cylinder {
                a: v(-1.0, 0.0, 0.0),
                b: v(21.0, 0.0, 0.0),
                r: 13.5,
            },
            // Radial notch: room for the radial head to spin.
            Shape::Cylinder {
                a: v(RADIAL_HEAD_CENTRE.x, RADIAL_HEAD_CENTRE.y, -9.0),
                b: v(RADIAL_HEAD_CENTRE.x, RADIAL_HEAD_CENTRE.y, -26.0),
                r: 12.5,
            },
        ],
        0.0,
    );
    Shape::Subtract {
        base: Box::new(body),
        cut: Box::new(notches),
        k: 2.0,
    }
}

/// The soft-tissue envelope: distal upper arm, elbow and forearm down to the wrist, flattened
/// front to back, cut flat at both ends like the phantom's.
pub fn envelope() -> Shape {
    let limb = Shape::Union(
        vec![
            cone(v(2.0, 5.0, 135.0), 44.0, v(2.0, 3.0, 0.0), 42.0),
            cone(v(2.0, 3.0, 0.0), 42.0, v(-4.0, 1.0, -80.0), 38.0),
            cone(v(-4.0, 1.0, -80.0), 38.0, v(-6.0, 0.5, -170.0), 32.0),
            cone(v(-6.0, 0.5, -170.0), 32.0, v(-7.0, 0.5, -255.0), 30.0),
        ],
        10.0,
    );
    Shape::Intersect(vec![
        Shape::Scaled {
            inner: Box::new(limb),
            centre: v(0.0, 2.0, 0.0),
            scale: v(1.0, 0.8, 1.0),
        },
        Shape::HalfSpace {
            n: DVec3::Z,
            offset: 135.0,
        },
        Shape::HalfSpace {
            n: -DVec3::Z,
            offset: 265.0,
        },
    ])
}
