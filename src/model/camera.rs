//! [`Camera`]: the pinhole model of one X-ray view in OpenCV convention,
//! `s [u v 1]^T = K [R | t] x_L`, with u the column (right), v the row (down) and pixel centres
//! at integer coordinates; the X-ray source is the camera centre `-R^T t`. Also [`Ray`], the
//! line from the source through a pixel, and the closest approach of two rays.

use glam::{DMat3, DVec2, DVec3};

use super::GeometryError;
use super::pose::check_rotation;

/// A calibrated X-ray view: intrinsics `k` (pixels), extrinsics `r`, `t` (lab -> camera, mm)
/// and the image size in pixels. Build it with [`Camera::new`], which validates it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Intrinsic matrix: focal lengths `fx`, `fy` and principal point `cx`, `cy` in pixels.
    pub k: DMat3,
    /// Rotation lab -> camera.
    pub r: DMat3,
    /// Translation lab -> camera (mm): `x_cam = r x_L + t`.
    pub t: DVec3,
    /// Image width in pixels (columns, u).
    pub width: u32,
    /// Image height in pixels (rows, v).
    pub height: u32,
}

/// A ray in the lab frame: `origin + s * direction` for `s >= 0` (mm, unit direction).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Start point in lab mm (the X-ray source for camera rays).
    pub origin: DVec3,
    /// Unit direction in lab axes.
    pub direction: DVec3,
}

impl Ray {
    /// The point at distance `s` (mm) along the ray.
    pub fn at(&self, s: f64) -> DVec3 {
        self.origin + self.direction * s
    }

    /// Closest approach of two rays (as infinite lines): the midpoint of the shortest segment
    /// between them and its length (mm). `None` when the rays are parallel.
    pub fn closest_approach(&self, other: &Ray) -> Option<(DVec3, f64)> {
        let w0 = self.origin - other.origin;
        let b = self.direction.dot(other.direction);
        let d = self.direction.dot(w0);
        let e = other.direction.dot(w0);
        let denom = 1.0 - b * b;
        if denom.abs() < 1e-12 {
            return None;
        }
        let s = (b * e - d) / denom;
        let u = (e - b * d) / denom;
        let p = self.at(s);
        let q = other.at(u);
        Some(((p + q) / 2.0, (p - q).length()))
    }
}

impl Camera {
    /// A camera from its parts, checking that all numbers are finite, `K` is invertible with
    /// positive focal lengths, `R` is a proper rotation and the image size is non-zero.
    pub fn new(
        k: DMat3,
        r: DMat3,
        t: DVec3,
        width: u32,
        height: u32,
    ) -> Result<Self, GeometryError> {
        if !k.is_finite() {
            return Err(GeometryError::NotFinite {
                what: "camera matrix K",
            });
        }
        let det = k.determinant();
        if det.abs() < 1e-9 {
            return Err(GeometryError::Singular {
                what: "camera matrix K",
                det,
            });
        }
        check_rotation(&r, "camera rotation R")?;
        if !t.is_finite() {
            return Err(GeometryError::NotFinite {
                what: "camera translation t",
            });
        }
        if width == 0 || height == 0 || width > 65_536 || height > 65_536 {
            return Err(GeometryError::BadImageSize { width, height });
        }
        Ok(Self {
            k,
            r,
            t,
            width,
            height,
        })
    }

    /// A square `size_px` image seen from `source` (lab mm) along `forward`: square pixels of
    /// focal length `focal_px`, the principal point at the image centre, the image u axis
    /// along `across x forward` (normalised; `across` must not be parallel to `forward`) and
    /// v along `forward x u`. The test scenes and the DRR benchmark are built with it.
    pub fn aimed(
        source: DVec3,
        forward: DVec3,
        across: DVec3,
        focal_px: f64,
        size_px: u32,
    ) -> Result<Self, GeometryError> {
        let z = forward.normalize();
        let x = across.cross(z).normalize();
        let y = z.cross(x);
        let r = DMat3::from_cols(x, y, z).transpose();
        let c = (f64::from(size_px) - 1.0) / 2.0;
        let k = DMat3::from_cols(
            DVec3::new(focal_px, 0.0, 0.0),
            DVec3::new(0.0, focal_px, 0.0),
            DVec3::new(c, c, 1.0),
        );
        Self::new(k, r, -(r * source), size_px, size_px)
    }

    /// Focal lengths `(fx, fy)` in pixels.
    pub fn focal_px(&self) -> DVec2 {
        DVec2::new(self.k.x_axis.x, self.k.y_axis.y)
    }

    /// Principal point `(cx, cy)` in pixels.
    pub fn principal_point(&self) -> DVec2 {
        DVec2::new(self.k.z_axis.x, self.k.z_axis.y)
    }

    /// The X-ray source (camera centre) in lab mm: `-R^T t`.
    pub fn center(&self) -> DVec3 {
        -(self.r.transpose() * self.t)
    }

    /// The viewing direction (camera +z axis) in lab axes.
    pub fn axis(&self) -> DVec3 {
        self.r.row(2)
    }

    /// Transforms a lab point (mm) into camera coordinates (mm, +z in front of the source).
    pub fn to_camera(&self, x_lab: DVec3) -> DVec3 {
        self.r * x_lab + self.t
    }

    /// Projects a lab point (mm) to pixel coordinates `(u, v)`; `None` for points at or behind
    /// the source plane.
    pub fn project(&self, x_lab: DVec3) -> Option<DVec2> {
        let c = self.to_camera(x_lab);
        if c.z <= 1e-9 {
            return None;
        }
        let h = self.k * c;
        Some(DVec2::new(h.x / h.z, h.y / h.z))
    }

    /// The ray from the source through pixel `(u, v)` (pixel centres at integers).
    pub fn ray(&self, pixel: DVec2) -> Ray {
        let d_cam = self.k.inverse() * pixel.extend(1.0);
        Ray {
            origin: self.center(),
            direction: (self.r.transpose() * d_cam).normalize(),
        }
    }

    /// The 3x4 projection matrix `P = K [R | t]`, as three rows.
    pub fn projection_matrix(&self) -> [[f64; 4]; 3] {
        let kr = self.k * self.r;
        let kt = self.k * self.t;
        [0, 1, 2].map(|i| {
            let row = kr.row(i);
            [row.x, row.y, row.z, kt[i]]
        })
    }

    /// Whether pixel `(u, v)` lies inside the image (pixel centres 0..width-1, 0..height-1,
    /// each pixel extending half a pixel around its centre).
    pub fn contains(&self, pixel: DVec2) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x < f64::from(self.width) - 0.5
            && pixel.y < f64::from(self.height) - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        let k = DMat3::from_cols(
            DVec3::new(3200.0, 0.0, 0.0),
            DVec3::new(0.0, 3100.0, 0.0),
            DVec3::new(510.0, 500.0, 1.0),
        );
        let r = DMat3::from_axis_angle(DVec3::new(0.2, 1.0, 0.1).normalize(), 0.9);
        Camera::new(k, r, DVec3::new(5.0, -7.0, 1000.0), 1024, 1024).unwrap()
    }

    #[test]
    fn ray_through_projection_hits_the_point() {
        let cam = camera();
        let x = DVec3::new(20.0, -30.0, 40.0);
        let px = cam.project(x).unwrap();
        let ray = cam.ray(px);
        let s = (x - ray.origin).dot(ray.direction);
        assert!((ray.at(s) - x).length() < 1e-9);
    }

    #[test]
    fn an_aimed_camera_sees_along_its_forward_axis_from_its_source() {
        let source = DVec3::new(10.0, -900.0, 30.0);
        let forward = DVec3::new(0.1, 1.0, -0.05);
        let cam = Camera::aimed(source, forward, DVec3::Z, 1500.0, 256).unwrap();
        assert!((cam.center() - source).length() < 1e-9);
        assert!((cam.axis() - forward.normalize()).length() < 1e-12);
        let centre = cam.project(source + forward * 3.0).unwrap();
        assert!((centre - DVec2::splat(127.5)).length() < 1e-9, "{centre}");
        assert_eq!(cam.focal_px(), DVec2::splat(1500.0));
        assert!(Camera::aimed(source, DVec3::Z, DVec3::Z, 1500.0, 256).is_err());
    }

    #[test]
    fn principal_point_ray_is_the_axis() {
        let cam = camera();
        let ray = cam.ray(cam.principal_point());
        assert!((ray.direction - cam.axis()).length() < 1e-12);
        assert!((cam.to_camera(cam.center())).length() < 1e-9);
    }

    #[test]
    fn projection_matrix_matches_project() {
        let cam = camera();
        let p = cam.projection_matrix();
        let x = DVec3::new(-11.0, 17.0, 3.0);
        let h: Vec<f64> = p
            .iter()
            .map(|row| row[0] * x.x + row[1] * x.y + row[2] * x.z + row[3])
            .collect();
        let uv = cam.project(x).unwrap();
        assert!((h[0] / h[2] - uv.x).abs() < 1e-9 && (h[1] / h[2] - uv.y).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_parts() {
        let c = camera();
        assert!(matches!(
            Camera::new(DMat3::ZERO, c.r, c.t, 10, 10),
            Err(GeometryError::Singular { .. })
        ));
        let mut k = c.k;
        k.x_axis.x = f64::NAN;
        assert!(matches!(
            Camera::new(k, c.r, c.t, 10, 10),
            Err(GeometryError::NotFinite { .. })
        ));
        assert!(matches!(
            Camera::new(c.k, -c.r, c.t, 10, 10),
            Err(GeometryError::NotRotation { .. })
        ));
        assert!(Camera::new(c.k, c.r, c.t, 0, 10).is_err());
    }

    #[test]
    fn closest_approach_of_crossing_rays() {
        let a = Ray {
            origin: DVec3::new(-100.0, 0.0, 0.0),
            direction: DVec3::X,
        };
        let b = Ray {
            origin: DVec3::new(0.0, -100.0, 2.0),
            direction: DVec3::Y,
        };
        let (mid, dist) = a.closest_approach(&b).unwrap();
        assert!((mid - DVec3::new(0.0, 0.0, 1.0)).length() < 1e-12);
        assert!((dist - 2.0).abs() < 1e-12);
    }
}
