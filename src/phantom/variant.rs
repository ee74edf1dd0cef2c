//! [`Variant`]: a seeded variation of the demo study, so that the benchmark cannot be
//! memorised. Variant 0 is the standard demo (every factor nominal, bit for bit today's
//! study); variant N > 0 draws each factor from its own stream of seed N. What each factor
//! means and why its range is plausible is in `docs/DEMO_VARIANTS.md`; the true values are
//! written beside the study in `variant.json` (like `truth.csv`, never read by tracking).
//!
//! The factors fall in four groups, each applied by the module that owns it:
//! anatomy ([`super::anatomy`]), C-arm geometry ([`super::carm`]), calibration error (the
//! cameras written to `study.json`, [`CalibrationError::written_camera`]) and acquisition
//! (LAT delay, noise, scatter, pincushion: [`super::carm`] and [`super::xray_sim`]).

use glam::{DMat3, DVec2, DVec3};
use serde::Serialize;

use super::motion::LAT_DELAY_S;
use super::rng::Rng;
use crate::model::{Camera, GeometryError};

/// The stream key (per variant number) of the variants' generator.
const VARIANT_STREAM: u64 = 0x0076_6172_6961_6e74;

/// One seeded variation of the demo: anatomy, geometry, calibration error and acquisition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Variant {
    /// Its number: 0 is the standard demo.
    pub number: u32,
    /// The phantom's shape.
    pub anatomy: AnatomyVariation,
    /// The C-arm's geometry, per view (AP, LAT).
    pub geometry: GeometryVariation,
    /// How far the cameras written to `study.json` are from the simulated ones.
    pub calibration: CalibrationError,
    /// Timing and image-chain factors.
    pub acquisition: AcquisitionVariation,
}

/// Scales and offsets of the phantom's shape; 1 and 0 are the standard phantom.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AnatomyVariation {
    /// Factor on every bone's length (along the A frame's z, proximal-distal).
    pub length_scale: f64,
    /// Factor on every bone's width (the A frame's x and y).
    pub width_scale: f64,
    /// Extra bow of the radius's and ulna's shafts at mid-shaft (mm, lateral; signed).
    pub shaft_bow_mm: f64,
    /// Factor on the cortical thickness.
    pub cortex_scale: f64,
    /// Factor on the radial head's radius.
    pub radial_head_scale: f64,
    /// Factor on the radial head's ellipticity (the ratio of its width along the A frame's x
    /// to that along y; the standard head's is 1 / 0.9).
    pub radial_head_ellipticity: f64,
    /// Factor on the soft tissue's thickness around the bones.
    pub soft_tissue_scale: f64,
}

/// The C-arm's geometry; per-view arrays are `[AP, LAT]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GeometryVariation {
    /// Angle between the two beams (degrees; the standard demo's are 90 apart, give or
    /// take its installation tilts). The LAT view turns about the lab's x axis.
    pub view_angle_deg: f64,
    /// Factor on each view's source-to-isocentre distance.
    pub source_to_isocentre_scale: [f64; 2],
    /// Factor on each view's source-to-detector distance.
    pub source_to_detector_scale: [f64; 2],
    /// Factor on each view's field of view (the detector's width in mm).
    pub field_scale: [f64; 2],
    /// Each view's image height over its width (1 is square).
    pub aspect: [f64; 2],
    /// Each view's extra principal point offset, as a fraction of the image width and height.
    pub principal_offset: [DVec2; 2],
    /// Factor on the image width in pixels (the size's own width times this, rounded).
    pub image_scale: f64,
}

/// The error a real calibration leaves: the cameras in `study.json` are the simulated ones
/// with their source moved, turned about the source and their principal point shifted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CalibrationError {
    /// Each view's source displacement (lab, mm).
    pub source_mm: [DVec3; 2],
    /// Each view's rotation error about its source: unit axis (lab) and angle (degrees).
    pub rotation: [(DVec3, f64); 2],
    /// Each view's principal point error (px).
    pub principal_px: [DVec2; 2],
}

/// Timing and image-chain factors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AcquisitionVariation {
    /// The LAT view's true exposure delay after the AP one (s).
    pub lat_delay_s: f64,
    /// The LAT delay written to `study.json` (s): the true one plus a timing error.
    pub lat_delay_written_s: f64,
    /// Factor on the detected quanta per pixel (below 1: noisier images).
    pub quanta_scale: f64,
    /// Factor on the scatter fraction.
    pub scatter_scale: f64,
    /// Image-intensifier pincushion distortion left uncorrected: the radial displacement
    /// (px of a 1024 px wide image) at half the image width; 0 for none.
    pub pincushion_px: f64,
}

impl Variant {
    /// The standard demo: every factor nominal.
    pub fn nominal() -> Self {
        Self {
            number: 0,
            anatomy: AnatomyVariation {
                length_scale: 1.0,
                width_scale: 1.0,
                shaft_bow_mm: 0.0,
                cortex_scale: 1.0,
                radial_head_scale: 1.0,
                radial_head_ellipticity: 1.0,
                soft_tissue_scale: 1.0,
            },
            geometry: GeometryVariation {
                view_angle_deg: 90.0,
                source_to_isocentre_scale: [1.0; 2],
                source_to_detector_scale: [1.0; 2],
                field_scale: [1.0; 2],
                aspect: [1.0; 2],
                principal_offset: [DVec2::ZERO; 2],
                image_scale: 1.0,
            },
            calibration: CalibrationError {
                source_mm: [DVec3::ZERO; 2],
                rotation: [(DVec3::Z, 0.0); 2],
                principal_px: [DVec2::ZERO; 2],
            },
            acquisition: AcquisitionVariation {
                lat_delay_s: LAT_DELAY_S,
                lat_delay_written_s: LAT_DELAY_S,
                quanta_scale: 1.0,
                scatter_scale: 1.0,
                pincushion_px: 0.0,
            },
        }
    }

    /// Variant `number`: 0 is [`Variant::nominal`]; any other draws every factor from the
    /// ranges of `docs/DEMO_VARIANTS.md` with a generator of its own.
    pub fn new(number: u32) -> Self {
        if number == 0 {
            return Self::nominal();
        }
        let mut rng = Rng::derive(VARIANT_STREAM, u64::from(number));
        let anatomy = AnatomyVariation {
            length_scale: rng.range(0.85, 1.15),
            width_scale: rng.range(0.85, 1.15),
            shaft_bow_mm: rng.range(-3.0, 3.0),
            cortex_scale: rng.range(0.7, 1.3),
            radial_head_scale: rng.range(0.9, 1.1),
            radial_head_ellipticity: rng.range(1.0, 1.12),
            soft_tissue_scale: rng.range(0.8, 1.3),
        };
        let mut per_view = |lo: f64, hi: f64| [rng.range(lo, hi), rng.range(lo, hi)];
        let source_to_detector_scale = per_view(0.8, 1.2);
        // A lab sets the source distance so that the joint fills the field about as in the
        // standard demo: the magnification changes by at most -13 % / +15 %.
        let magnification = per_view(0.87, 1.15);
        let source_to_isocentre_scale =
            [0, 1].map(|i| (source_to_detector_scale[i] / magnification[i]).clamp(0.8, 1.2));
        let field_scale = per_view(0.85, 1.15);
        let square = rng.uniform() < 0.5;
        let aspect = if square {
            [1.0; 2]
        } else {
            [rng.range(0.75, 1.0), rng.range(0.75, 1.0)]
        };
        let mut in_disc = |radius: f64| {
            let angle = rng.range(0.0, std::f64::consts::TAU);
            let r = radius * rng.uniform().sqrt();
            DVec2::new(angle.cos(), angle.sin()) * r
        };
        let principal_offset = [in_disc(0.1), in_disc(0.1)];
        let geometry = GeometryVariation {
            view_angle_deg: rng.range(60.0, 110.0),
            source_to_isocentre_scale,
            source_to_detector_scale,
            field_scale,
            aspect,
            principal_offset,
            image_scale: [0.75, 1.0, 1.25][(rng.next_u64() % 3) as usize],
        };
        let mut direction = || {
            let v = DVec3::new(rng.normal(), rng.normal(), rng.normal());
            v.try_normalize().unwrap_or(DVec3::Z)
        };
        let source_dirs = [direction(), direction()];
        let axes = [direction(), direction()];
        let calibration = CalibrationError {
            source_mm: [
                source_dirs[0] * rng.range(0.3, 1.0),
                source_dirs[1] * rng.range(0.3, 1.0),
            ],
            rotation: [
                (axes[0], rng.range(0.1, 0.3)),
                (axes[1], rng.range(0.1, 0.3)),
            ],
            principal_px: [
                DVec2::new(rng.normal(), rng.normal()) * 0.35,
                DVec2::new(rng.normal(), rng.normal()) * 0.35,
            ],
        };
        let lat_delay_s = rng.range(0.0, 0.06);
        let timing_error_s = rng.range(2e-3, 5e-3) * if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        let pincushion = rng.uniform() < 0.4;
        let acquisition = AcquisitionVariation {
            lat_delay_s,
            lat_delay_written_s: (lat_delay_s + timing_error_s).max(0.0),
            quanta_scale: (rng.range(0.5f64.ln(), 2.0f64.ln())).exp(),
            scatter_scale: rng.range(0.5, 2.0),
            pincushion_px: if pincushion { rng.range(1.0, 4.0) } else { 0.0 },
        };
        Self {
            number,
            anatomy,
            geometry,
            calibration,
            acquisition,
        }
    }

    /// Whether this is the standard demo.
    pub fn is_nominal(&self) -> bool {
        *self == Self::nominal()
    }

    /// This variant with only `factor` varied and every other factor nominal: one step of a
    /// one-factor-at-a-time sweep. Its number stays, so its study is still variant N's.
    pub fn only(&self, factor: Factor) -> Self {
        let nominal = Self::nominal();
        let mut out = Self {
            number: self.number,
            ..nominal.clone()
        };
        match factor {
            Factor::Anatomy => out.anatomy = self.anatomy,
            Factor::Geometry => out.geometry = self.geometry,
            Factor::Calibration => out.calibration = self.calibration,
            Factor::Timing => {
                out.acquisition.lat_delay_s = self.acquisition.lat_delay_s;
                out.acquisition.lat_delay_written_s = self.acquisition.lat_delay_written_s;
            }
            Factor::Noise => {
                out.acquisition.quanta_scale = self.acquisition.quanta_scale;
                out.acquisition.scatter_scale = self.acquisition.scatter_scale;
            }
            Factor::Pincushion => out.acquisition.pincushion_px = self.acquisition.pincushion_px,
        }
        out
    }
}

/// One group of a variant's factors, for one-factor-at-a-time sweeps ([`Variant::only`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Factor {
    /// Bone and soft-tissue proportions.
    Anatomy,
    /// The C-arm's geometry and image size.
    Geometry,
    /// The written cameras' calibration error.
    Calibration,
    /// The LAT delay and its written value.
    Timing,
    /// Quantum noise and scatter.
    Noise,
    /// Image-intensifier pincushion distortion.
    Pincushion,
}

impl Factor {
    /// Every factor group.
    pub const ALL: [Factor; 6] = [
        Factor::Anatomy,
        Factor::Geometry,
        Factor::Calibration,
        Factor::Timing,
        Factor::Noise,
        Factor::Pincushion,
    ];

    /// Its name on the command line (`anatomy`, `geometry`, `calibration`, `timing`, `noise`,
    /// `pincushion`).
    pub fn name(self) -> &'static str {
        match self {
            Factor::Anatomy => "anatomy",
            Factor::Geometry => "geometry",
            Factor::Calibration => "calibration",
            Factor::Timing => "timing",
            Factor::Noise => "noise",
            Factor::Pincushion => "pincushion",
        }
    }

    /// The factor called `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }
}

impl CalibrationError {
    /// The camera of view `index` (0 AP, 1 LAT) as a calibration with an object centred on
    /// `object_lab` (lab, mm) reports it: `truth`'s source moved by
    /// [`CalibrationError::source_mm`] and its rotation turned about the source by
    /// [`CalibrationError::rotation`], with the principal point then moved so that
    /// `object_lab` projects where it truly does (a calibration fits the projections of its
    /// object, and a turn about the source is nearly the same as a principal point shift),
    /// plus [`CalibrationError::principal_px`]. What is left is what a real calibration
    /// leaves: a fraction of a pixel over the object, more away from it. No error gives
    /// `truth` back exactly.
    pub fn written_camera(
        &self,
        index: usize,
        truth: &Camera,
        object_lab: DVec3,
    ) -> Result<Camera, GeometryError> {
        let (axis, angle_deg) = self.rotation[index];
        let pp = self.principal_px[index];
        if angle_deg == 0.0 && self.source_mm[index] == DVec3::ZERO && pp == DVec2::ZERO {
            return Ok(*truth);
        }
        let source = truth.center() + self.source_mm[index];
        let r = truth.r * DMat3::from_axis_angle(axis, angle_deg.to_radians());
        let moved = Camera::new(truth.k, r, -(r * source), truth.width, truth.height)?;
        let not_seen = || GeometryError::NotFinite {
            what: "the calibration object's projection",
        };
        let want = truth.project(object_lab).ok_or_else(not_seen)?;
        let got = moved.project(object_lab).ok_or_else(not_seen)?;
        let shift = want - got + pp;
        let mut k = truth.k;
        k.z_axis.x += shift.x;
        k.z_axis.y += shift.y;
        Camera::new(k, r, moved.t, truth.width, truth.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variant_zero_is_nominal_and_others_are_seeded_and_differ() {
        assert!(Variant::new(0).is_nominal());
        assert_eq!(Variant::new(7), Variant::new(7));
        assert_ne!(Variant::new(7), Variant::new(8));
        assert!(!Variant::new(1).is_nominal());
    }

    #[test]
    fn one_factor_at_a_time_keeps_that_factor_and_nothing_else() {
        let v = Variant::new(5);
        for f in Factor::ALL {
            assert_eq!(Factor::from_name(f.name()), Some(f));
            let only = v.only(f);
            assert_eq!(only.number, 5);
            assert_eq!(only.anatomy == v.anatomy, f == Factor::Anatomy);
            assert_eq!(only.geometry == v.geometry, f == Factor::Geometry);
            assert_eq!(only.calibration == v.calibration, f == Factor::Calibration);
            let q = only.acquisition;
            assert_eq!(
                q.lat_delay_s == v.acquisition.lat_delay_s,
                f == Factor::Timing
            );
            assert_eq!(
                q.quanta_scale == v.acquisition.quanta_scale,
                f == Factor::Noise
            );
            let nominal = Variant::nominal();
            assert_eq!(
                q.pincushion_px == nominal.acquisition.pincushion_px,
                f != Factor::Pincushion || v.acquisition.pincushion_px == 0.0
            );
        }
    }

    #[test]
    fn every_factor_stays_in_its_documented_range() {
        for n in 1..=200 {
            let v = Variant::new(n);
            let a = v.anatomy;
            for s in [a.length_scale, a.width_scale] {
                assert!((0.85..=1.15).contains(&s), "{n}: {s}");
            }
            assert!(a.shaft_bow_mm.abs() <= 3.0 && (0.7..=1.3).contains(&a.cortex_scale));
            let g = v.geometry;
            assert!((60.0..=110.0).contains(&g.view_angle_deg), "{n}");
            for i in 0..2 {
                assert!((0.8..=1.2).contains(&g.source_to_isocentre_scale[i]));
                assert!((0.8..=1.2).contains(&g.source_to_detector_scale[i]));
                assert!(g.principal_offset[i].length() <= 0.1);
                let c = v.calibration;
                let source = c.source_mm[i].length();
                assert!((0.3..=1.0).contains(&source), "{n}: {source}");
                assert!((0.1..=0.3).contains(&c.rotation[i].1));
                assert!((c.rotation[i].0.length() - 1.0).abs() < 1e-12);
            }
            let q = v.acquisition;
            assert!((0.0..0.06).contains(&q.lat_delay_s));
            let timing = (q.lat_delay_written_s - q.lat_delay_s).abs();
            assert!(timing <= 5e-3 + 1e-12, "{n}: {timing}");
            assert!((0.5..=2.0).contains(&q.quanta_scale));
        }
    }

    #[test]
    fn the_written_camera_is_off_by_the_drawn_error_and_exact_without_one() {
        // A view like the demo's AP: 760 mm above the isocentre, 2980 px focal length.
        let truth = Camera::aimed(
            DVec3::new(0.0, 0.0, 760.0),
            -DVec3::Z,
            DVec3::Y,
            2980.0,
            1024,
        )
        .unwrap();
        let none = Variant::nominal().calibration;
        assert_eq!(none.written_camera(0, &truth, DVec3::ZERO).unwrap(), truth);
        for n in 1..=20 {
            let c = Variant::new(n).calibration;
            let written = c.written_camera(1, &truth, DVec3::ZERO).unwrap();
            let moved = (written.center() - truth.center()).length();
            assert!((moved - c.source_mm[1].length()).abs() < 1e-9, "{moved}");
            let turned = written.axis().angle_between(truth.axis()).to_degrees();
            assert!(turned <= c.rotation[1].1 + 1e-9, "{turned}");
            // The object's centre is off by the principal point error alone ...
            let px = |cam: &Camera, x: DVec3| cam.project(x).unwrap();
            let centre = px(&written, DVec3::ZERO) - px(&truth, DVec3::ZERO);
            assert!(
                (centre - c.principal_px[1]).length() < 1e-6,
                "{n}: {centre}"
            );
            // ... and a 150 mm cube about it within a pixel or two, as after a calibration.
            let mut worst: f64 = 0.0;
            for corner in 0..8 {
                let s = |bit: i32| if corner & bit == 0 { -75.0 } else { 75.0 };
                let x = DVec3::new(s(1), s(2), s(4));
                worst = worst.max((px(&written, x) - px(&truth, x)).length());
            }
            assert!(worst < 2.0 && worst > 0.05, "{n}: {worst} px");
        }
    }
}
