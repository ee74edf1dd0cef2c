//! The simulated biplane C-arm: two nearly perpendicular views like the reference system,
//! AP (378 mm field of view) from above and LAT (292 mm) from the side, source-to-detector
//! 1100 and 1200 mm, each with a circular image-intensifier field, an anode heel direction and
//! a little of the misalignment a real installation has (tilts of about a degree, principal
//! points a few pixels off centre). Cameras are OpenCV pinholes (see [`Camera`]).
//!
//! A [`Variant`]'s geometry changes the angle between the beams (the LAT view turned about
//! the lab's x axis, along which the forearm lies, so that both views still look through the
//! isocentre), each view's source-to-isocentre and source-to-detector distances, field of
//! view, image width and aspect, principal point, and the image intensifier's pincushion
//! distortion (rendered by [`super::xray_sim`], never written to the pinhole cameras).

use glam::{DMat3, DQuat, DVec2, DVec3};

use super::variant::Variant;
use crate::model::{Camera, GeometryError};

/// Least distance (mm) between the isocentre and the detector: the arm and its soft tissue
/// must fit between them. A variant's source-to-isocentre distance is clamped to leave it.
const MIN_ISOCENTRE_TO_DETECTOR_MM: f64 = 250.0;

/// Image width (px) the principal point offsets and the pincushion are given for.
const REFERENCE_WIDTH_PX: f64 = 1024.0;

/// One view of the C-arm.
#[derive(Debug, Clone)]
pub struct CArmView {
    /// View name in `study.json` ("AP", "LAT") and folder name in lower case.
    pub name: &'static str,
    /// The calibrated camera (lab frame, mm; pixels).
    pub camera: Camera,
    /// Exposure delay of this view after the AP exposure of the same frame (s).
    pub time_offset_s: f64,
    /// Centre of the circular field of view (px): the image centre.
    pub fov_centre: DVec2,
    /// Radius of the circular field of view (px).
    pub fov_radius_px: f64,
    /// Unit image direction along which the anode heel effect lowers the intensity.
    pub heel_direction: DVec2,
    /// Detector pixel size (mm) at the image plane (pixels are square).
    pub pixel_mm: f64,
    /// Pincushion distortion left uncorrected: the outward displacement (px of this image) of
    /// what is seen half the image width from [`CArmView::fov_centre`]; 0 for none. See
    /// [`CArmView::undistorted`].
    pub pincushion_px: f64,
}

impl CArmView {
    /// The pinhole position of what the image intensifier shows at pixel position `px`.
    /// Pincushion distortion moves every point radially outward from the field's centre `c`
    /// by `pincushion_px * (r / (width / 2))^3`, `r` the distance from `c` at which it is
    /// seen; so the point seen at `px` is that far closer to `c`. Without distortion `px`
    /// itself.
    pub fn undistorted(&self, px: DVec2) -> DVec2 {
        if self.pincushion_px == 0.0 {
            return px;
        }
        let half_width = 0.5 * f64::from(self.camera.width);
        let d = px - self.fov_centre;
        let r = d.length() / half_width;
        px - d * (self.pincushion_px * r * r / half_width)
    }
}

/// Geometry of one view before it becomes a camera.
struct ViewSpec {
    name: &'static str,
    /// Detector width (mm).
    fov_mm: f64,
    source_to_detector_mm: f64,
    source_to_isocentre_mm: f64,
    /// Image height over width.
    aspect: f64,
    /// Nominal lab -> camera rotation (rows: image u, image v, beam direction).
    nominal: DMat3,
    /// Small installation tilt: axis (lab) and angle (degrees) about the isocentre.
    tilt: (DVec3, f64),
    /// Principal point offset from the image centre, in pixels of a 1024 px wide image.
    principal_offset_px: DVec2,
    /// Further principal point offset as a fraction of the image width and height.
    principal_offset: DVec2,
    heel_direction: DVec2,
}

/// The standard views.
fn nominal_specs() -> [ViewSpec; 2] {
    [
        ViewSpec {
            name: "AP",
            fov_mm: 378.0,
            source_to_detector_mm: 1100.0,
            source_to_isocentre_mm: 760.0,
            aspect: 1.0,
            // Beam down (-z); u along +x, v along -y.
            nominal: DMat3::from_cols(
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, -1.0, 0.0),
                DVec3::new(0.0, 0.0, -1.0),
            )
            .transpose(),
            tilt: (DVec3::new(0.3, 1.0, 0.0), 1.2),
            principal_offset_px: DVec2::new(2.5, -3.0),
            principal_offset: DVec2::ZERO,
            heel_direction: DVec2::Y,
        },
        ViewSpec {
            name: "LAT",
            fov_mm: 292.0,
            source_to_detector_mm: 1200.0,
            source_to_isocentre_mm: 840.0,
            aspect: 1.0,
            // Beam along +y; u along +x, v along -z.
            nominal: DMat3::from_cols(
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, 0.0, -1.0),
                DVec3::new(0.0, 1.0, 0.0),
            )
            .transpose(),
            tilt: (DVec3::new(0.0, 0.4, 1.0), -0.9),
            principal_offset_px: DVec2::new(-1.8, 2.2),
            principal_offset: DVec2::ZERO,
            heel_direction: DVec2::X,
        },
    ]
}

/// The views of `variant`: the standard ones with its distances, fields, aspects and
/// principal point offsets, and the LAT beam turned about the lab's x axis to
/// [`GeometryVariation::view_angle_deg`] from the AP beam (before the installation tilts).
/// The source-to-isocentre distance is clamped to leave [`MIN_ISOCENTRE_TO_DETECTOR_MM`].
///
/// [`GeometryVariation::view_angle_deg`]: super::variant::GeometryVariation::view_angle_deg
fn specs(variant: &Variant) -> [ViewSpec; 2] {
    let g = &variant.geometry;
    let mut specs = nominal_specs();
    for (i, s) in specs.iter_mut().enumerate() {
        s.fov_mm *= g.field_scale[i];
        s.source_to_detector_mm *= g.source_to_detector_scale[i];
        s.source_to_isocentre_mm = (s.source_to_isocentre_mm * g.source_to_isocentre_scale[i])
            .min(s.source_to_detector_mm - MIN_ISOCENTRE_TO_DETECTOR_MM);
        s.aspect = g.aspect[i];
        s.principal_offset = g.principal_offset[i];
    }
    // The standard 90 degrees leaves the LAT rotation as it is, bit for bit.
    if g.view_angle_deg != 90.0 {
        // Turning the LAT beam (+y) by phi about +x gives (0, cos phi, sin phi), at
        // acos(-sin phi) = 90 + phi degrees from the AP beam (-z).
        let turn = DMat3::from_axis_angle(DVec3::X, (g.view_angle_deg - 90.0).to_radians());
        specs[1].nominal *= turn.transpose();
    }
    specs
}

/// The two views (AP, LAT) of `variant` for images `size_px` pixels wide before the
/// variant's image scale (see [`CArmView`]); the field of view in mm does not depend on the
/// size, so a small image has larger pixels. Pixels are square: a view's height is its
/// width times its aspect, rounded. The LAT view exposes `variant`'s true LAT delay after
/// the AP one.
pub fn biplane_views(size_px: u32, variant: &Variant) -> Result<[CArmView; 2], GeometryError> {
    let width = image_width(size_px, variant);
    let pincushion = variant.acquisition.pincushion_px;
    let [ap, lat] = specs(variant);
    Ok([
        view(&ap, width, pincushion, 0.0)?,
        view(&lat, width, pincushion, variant.acquisition.lat_delay_s)?,
    ])
}

/// The width (px) of both views' images at `size_px` under `variant`'s image scale.
fn image_width(size_px: u32, variant: &Variant) -> u32 {
    (f64::from(size_px) * variant.geometry.image_scale)
        .round()
        .max(1.0) as u32
}

/// The view `s` at `width_px` with `pincushion_px` (px of a 1024 px wide image), exposing
/// `time_offset_s` after the AP view.
fn view(
    s: &ViewSpec,
    width_px: u32,
    pincushion_px: f64,
    time_offset_s: f64,
) -> Result<CArmView, GeometryError> {
    let n = f64::from(width_px);
    let height_px = (n * s.aspect).round().max(1.0) as u32;
    let size = DVec2::new(n, f64::from(height_px));
    let pixel_mm = s.fov_mm / n;
    let f = s.source_to_detector_mm / pixel_mm;
    let centre = (size - 1.0) / 2.0;
    // The isocentre (where the joint is placed) projects near the field's centre; a variant's
    // principal point offset moves the detector's foot point away from it, not the joint.
    let aim = centre + s.principal_offset_px * (n / REFERENCE_WIDTH_PX);
    let pp = aim + s.principal_offset * size;
    let k = DMat3::from_cols(
        DVec3::new(f, 0.0, 0.0),
        DVec3::new(0.0, f, 0.0),
        DVec3::new(pp.x, pp.y, 1.0),
    );
    let q = DMat3::from_axis_angle(s.tilt.0.normalize(), s.tilt.1.to_radians());
    let nominal = s.nominal * q.transpose();
    // The source sits on the (tilted) beam axis through the isocentre, the lab origin ...
    let beam = nominal.row(2);
    let source = -beam * s.source_to_isocentre_mm;
    // ... and, with the principal point off the aim, the camera turns about the source so
    // that the isocentre's ray meets the detector at the aim.
    let r = if s.principal_offset == DVec2::ZERO {
        nominal
    } else {
        let to_aim = DVec3::new((aim.x - pp.x) / f, (aim.y - pp.y) / f, 1.0).normalize();
        DMat3::from_quat(DQuat::from_rotation_arc(DVec3::Z, to_aim)) * nominal
    };
    let camera = Camera::new(k, r, -(r * source), width_px, height_px)?;
    Ok(CArmView {
        name: s.name,
        camera,
        time_offset_s,
        fov_centre: centre,
        fov_radius_px: 0.485 * size.min_element(),
        heel_direction: s.heel_direction,
        pixel_mm,
        pincushion_px: pincushion_px * (n / REFERENCE_WIDTH_PX),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_are_perpendicular_and_see_the_isocentre_near_the_centre() {
        for size in [256, 1024] {
            let [ap, lat] = biplane_views(size, &Variant::nominal()).unwrap();
            let cos = ap.camera.axis().dot(lat.camera.axis());
            assert!(cos.abs() < 0.05, "axes at {} deg", cos.acos().to_degrees());
            for v in [&ap, &lat] {
                let px = v.camera.project(DVec3::ZERO).unwrap();
                assert!(
                    (px - v.fov_centre).length() < 0.01 * f64::from(size),
                    "{px}"
                );
            }
            // Magnified field at the isocentre: 378 mm over 1100 / 760.
            let a = ap.camera.project(DVec3::new(-100.0, 0.0, 0.0)).unwrap();
            let b = ap.camera.project(DVec3::new(100.0, 0.0, 0.0)).unwrap();
            let expect = 200.0 * 1100.0 / 760.0 / ap.pixel_mm;
            assert!(((b - a).length() - expect).abs() < 0.01 * expect);
            assert!(a.x < b.x, "u runs along lab +x");
            assert!((ap.camera.center() - DVec3::new(0.0, 0.0, 760.0)).length() < 20.0);
            assert!((lat.camera.center() - DVec3::new(0.0, -840.0, 0.0)).length() < 20.0);
        }
    }

    #[test]
    fn variant_views_are_at_their_angle_with_room_for_the_arm_and_see_the_isocentre() {
        for n in 1..=20 {
            let variant = Variant::new(n);
            let g = variant.geometry;
            let [ap, lat] = biplane_views(256, &variant).unwrap();
            // The beams through the isocentre (the principal axes turn with the offsets).
            let angle = ap
                .camera
                .center()
                .angle_between(lat.camera.center())
                .to_degrees();
            // Within the installation tilts (1.2 and 0.9 degrees).
            assert!(
                (angle - g.view_angle_deg).abs() < 2.1,
                "{n}: {angle} vs {g:?}"
            );
            let width = (256.0 * g.image_scale).round() as u32;
            for (i, v) in [&ap, &lat].into_iter().enumerate() {
                let cam = &v.camera;
                assert_eq!(cam.width, width, "{n}");
                let height = (f64::from(width) * g.aspect[i]).round() as u32;
                assert_eq!(cam.height, height, "{n}");
                let pincushion = variant.acquisition.pincushion_px * f64::from(width) / 1024.0;
                assert_eq!(v.pincushion_px, pincushion, "{n}");
                // The joint at the isocentre is seen at the field's centre, give or take the
                // installation's few pixels, wherever the principal point is.
                let px = cam.project(DVec3::ZERO).unwrap();
                let off = (px - v.fov_centre).length();
                assert!(
                    off < 4.0 * f64::from(width) / 1024.0,
                    "{n} {}: isocentre at {px}",
                    v.name
                );
                let sid = cam.center().length();
                let sdd = cam.focal_px().x * v.pixel_mm;
                assert!(
                    sdd - sid >= MIN_ISOCENTRE_TO_DETECTOR_MM - 1e-9,
                    "{n}: {sid} {sdd}"
                );
                let field = f64::from(width) * v.pixel_mm;
                let nominal = [378.0, 292.0][i] * g.field_scale[i];
                assert!((field - nominal).abs() < 1e-9, "{n}: {field}");
                assert!(v.fov_radius_px <= 0.5 * f64::from(width.min(height)));
                let centre = (DVec2::new(f64::from(width), f64::from(height)) - 1.0) / 2.0;
                assert_eq!(v.fov_centre, centre);
                let offset = cam.principal_point() - centre;
                let expected =
                    g.principal_offset[i] * DVec2::new(f64::from(width), f64::from(height));
                assert!((offset - expected).length() < 4.0 * f64::from(width) / 1024.0);
            }
        }
    }

    #[test]
    fn pincushion_pulls_what_is_seen_towards_the_centre_by_the_cube_law() {
        let [mut ap, _] = biplane_views(512, &Variant::nominal()).unwrap();
        let edge = ap.fov_centre + DVec2::new(256.0, 0.0);
        assert_eq!(ap.undistorted(edge), edge);
        ap.pincushion_px = 3.0;
        let seen = ap.undistorted(edge);
        assert!(
            (seen - (edge - DVec2::new(3.0, 0.0))).length() < 1e-12,
            "{seen}"
        );
        let quarter = ap.fov_centre + DVec2::new(0.0, -128.0);
        let seen = ap.undistorted(quarter);
        assert!((seen - (quarter + DVec2::new(0.0, 3.0 / 8.0))).length() < 1e-12);
        assert_eq!(ap.undistorted(ap.fov_centre), ap.fov_centre);
    }
}
