//! The simulated biplane C-arm: two nearly perpendicular views like the reference system,
//! AP (378 mm field of view) from above and LAT (292 mm) from the side, source-to-detector
//! 1100 and 1200 mm, each with a circular image-intensifier field, an anode heel direction and
//! a little of the misalignment a real installation has (tilts of about a degree, principal
//! points a few pixels off centre). Cameras are OpenCV pinholes (see [`Camera`]).

use glam::{DMat3, DVec2, DVec3};

use super::variant::Variant;
use crate::model::{Camera, GeometryError};

/// One view of the C-arm.
#[derive(Debug, Clone)]
pub struct CArmView {
    /// View name in `study.json` ("AP", "LAT") and folder name in lower case.
    pub name: &'static str,
    /// The calibrated camera (lab frame, mm; pixels).
    pub camera: Camera,
    /// Exposure delay of this view after the AP exposure of the same frame (s).
    pub time_offset_s: f64,
    /// Centre of the circular field of view (px).
    pub fov_centre: DVec2,
    /// Radius of the circular field of view (px).
    pub fov_radius_px: f64,
    /// Unit image direction along which the anode heel effect lowers the intensity.
    pub heel_direction: DVec2,
    /// Detector pixel size (mm) at the image plane.
    pub pixel_mm: f64,
}

/// Geometry of one view before it becomes a camera.
struct ViewSpec {
    name: &'static str,
    fov_mm: f64,
    source_to_detector_mm: f64,
    source_to_isocentre_mm: f64,
    /// Nominal lab -> camera rotation (rows: image u, image v, beam direction).
    nominal: DMat3,
    /// Small installation tilt: axis (lab) and angle (degrees) about the isocentre.
    tilt: (DVec3, f64),
    /// Principal point offset from the image centre, in pixels of a 1024 px image.
    principal_offset_px: DVec2,
    heel_direction: DVec2,
}

fn specs(_variant: &Variant) -> [ViewSpec; 2] {
    [
        ViewSpec {
            name: "AP",
            fov_mm: 378.0,
            source_to_detector_mm: 1100.0,
            source_to_isocentre_mm: 760.0,
            // Beam down (-z); u along +x, v along -y.
            nominal: DMat3::from_cols(
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, -1.0, 0.0),
                DVec3::new(0.0, 0.0, -1.0),
            )
            .transpose(),
            tilt: (DVec3::new(0.3, 1.0, 0.0), 1.2),
            principal_offset_px: DVec2::new(2.5, -3.0),
            heel_direction: DVec2::Y,
        },
        ViewSpec {
            name: "LAT",
            fov_mm: 292.0,
            source_to_detector_mm: 1200.0,
            source_to_isocentre_mm: 840.0,
            // Beam along +y; u along +x, v along -z.
            nominal: DMat3::from_cols(
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, 0.0, -1.0),
                DVec3::new(0.0, 1.0, 0.0),
            )
            .transpose(),
            tilt: (DVec3::new(0.0, 0.4, 1.0), -0.9),
            principal_offset_px: DVec2::new(-1.8, 2.2),
            heel_direction: DVec2::X,
        },
    ]
}

/// The two views (AP, LAT) of `variant` for images `size_px` pixels wide; the field of view
/// in mm does not depend on the size, so a small image has larger pixels. The LAT view
/// exposes `variant`'s true LAT delay after the AP one.
pub fn biplane_views(size_px: u32, variant: &Variant) -> Result<[CArmView; 2], GeometryError> {
    let [ap, lat] = specs(variant);
    Ok([
        view(&ap, size_px, 0.0)?,
        view(&lat, size_px, variant.acquisition.lat_delay_s)?,
    ])
}

/// The view `s` at `size_px`, exposing `time_offset_s` after the AP view.
fn view(s: &ViewSpec, size_px: u32, time_offset_s: f64) -> Result<CArmView, GeometryError> {
    let n = f64::from(size_px);
    let pixel_mm = s.fov_mm / n;
    let f = s.source_to_detector_mm / pixel_mm;
    let centre = DVec2::splat((n - 1.0) / 2.0);
    let pp = centre + s.principal_offset_px * (n / 1024.0);
    let k = DMat3::from_cols(
        DVec3::new(f, 0.0, 0.0),
        DVec3::new(0.0, f, 0.0),
        DVec3::new(pp.x, pp.y, 1.0),
    );
    let q = DMat3::from_axis_angle(s.tilt.0.normalize(), s.tilt.1.to_radians());
    let r = s.nominal * q.transpose();
    // The source sits on the (tilted) beam axis through the isocentre, the lab origin.
    let beam = r.row(2);
    let source = -beam * s.source_to_isocentre_mm;
    let camera = Camera::new(k, r, -(r * source), size_px, size_px)?;
    Ok(CArmView {
        name: s.name,
        camera,
        time_offset_s,
        fov_centre: centre,
        fov_radius_px: 0.485 * n,
        heel_direction: s.heel_direction,
        pixel_mm,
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
}
