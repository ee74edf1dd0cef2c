//! Where a bone can be, for the first-pose search ([`super`]): a lattice of lab positions of its
//! centroid that every view sees (inside each view's field-of-view circle), around the point
//! nearest both views' central rays, or, with clicks, around the point the clicks triangulate.
//! Each position carries its projection in every view, so that one search over the lattice
//! is consistent with the epipolar geometry by construction.

use glam::{DVec2, DVec3};

use crate::model::Camera;

/// A view's camera and its usable field of view `(cu, cv, radius)` (full-resolution px).
#[derive(Debug, Clone, Copy)]
pub struct SeenBy<'a> {
    /// The view's calibration.
    pub camera: &'a Camera,
    /// Field-of-view circle ([`crate::track::preprocess::Preprocessed::fov`]).
    pub fov: (f64, f64, f64),
}

/// Candidate centroid positions with their projections.
#[derive(Debug, Clone, PartialEq)]
pub struct Lattice {
    /// Lab positions (mm).
    pub points: Vec<DVec3>,
    /// `projections[k][i]`: point `i` in view `k` (full-resolution px).
    pub projections: Vec<Vec<DVec2>>,
    /// The lattice step (mm).
    pub step_mm: f64,
    /// The point the lattice is centred on.
    pub centre: DVec3,
}

/// The lab point nearest the central rays (through the principal points) of the first two
/// views, `None` with fewer than two views or parallel rays.
pub fn isocentre(views: &[SeenBy<'_>]) -> Option<DVec3> {
    central_rays_meet(views.first()?.camera, views.get(1)?.camera)
}

/// The lab point nearest the central rays (through the principal points) of two cameras,
/// `None` when the rays are parallel.
pub fn central_rays_meet(a: &Camera, b: &Camera) -> Option<DVec3> {
    let ray = |c: &Camera| c.ray(c.principal_point());
    ray(a).closest_approach(&ray(b)).map(|(x, _)| x)
}

/// The size (mm) at the depth of `at` of one pixel of `camera` decimated by `factor`.
pub fn pixel_mm_at(camera: &Camera, at: DVec3, factor: f64) -> f64 {
    let depth = camera.to_camera(at).z.abs();
    let f = camera.focal_px();
    factor * depth / f.x.min(f.y)
}

/// The lattice of step `step_mm` over the ball of radius `radius_mm` around `centre`, keeping
/// the points that project inside every view's field of view (less `inset_px`).
pub fn lattice(
    views: &[SeenBy<'_>],
    centre: DVec3,
    radius_mm: f64,
    step_mm: f64,
    inset_px: f64,
) -> Lattice {
    let n = (radius_mm / step_mm).floor() as i64;
    let mut points = Vec::new();
    let mut projections = vec![Vec::new(); views.len()];
    let mut seen = Vec::with_capacity(views.len());
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                let d = DVec3::new(i as f64, j as f64, k as f64) * step_mm;
                if d.length() > radius_mm {
                    continue;
                }
                let p = centre + d;
                seen.clear();
                for v in views {
                    match v.camera.project(p) {
                        Some(uv) if inside(v.fov, uv, inset_px) => seen.push(uv),
                        _ => break,
                    }
                }
                if seen.len() == views.len() {
                    points.push(p);
                    for (list, uv) in projections.iter_mut().zip(&seen) {
                        list.push(*uv);
                    }
                }
            }
        }
    }
    Lattice {
        points,
        projections,
        step_mm,
        centre,
    }
}

/// The radius (mm) of the ball around `centre` that holds everything the views can share:
/// the smallest field-of-view radius over the views, at `centre`'s depth in each.
pub fn shared_radius_mm(views: &[SeenBy<'_>], centre: DVec3) -> f64 {
    views
        .iter()
        .map(|v| pixel_mm_at(v.camera, centre, v.fov.2))
        .fold(f64::INFINITY, f64::min)
}

/// Whether `uv` lies inside the circle `fov` shrunk by `inset_px`.
fn inside(fov: (f64, f64, f64), uv: DVec2, inset_px: f64) -> bool {
    (uv - DVec2::new(fov.0, fov.1)).length() <= fov.2 - inset_px
}

#[cfg(test)]
mod tests {
    use super::*;

    fn views() -> [Camera; 2] {
        [
            Camera::aimed(
                DVec3::new(0.0, -1000.0, 0.0),
                DVec3::Y,
                DVec3::Z,
                1500.0,
                512,
            )
            .unwrap(),
            Camera::aimed(
                DVec3::new(1000.0, 0.0, 0.0),
                -DVec3::X,
                DVec3::Z,
                1500.0,
                512,
            )
            .unwrap(),
        ]
    }

    #[test]
    fn every_point_of_the_lattice_is_seen_by_both_views() {
        let cams = views();
        let seen: Vec<SeenBy<'_>> = cams
            .iter()
            .map(|c| SeenBy {
                camera: c,
                fov: (255.5, 255.5, 200.0),
            })
            .collect();
        let iso = isocentre(&seen).unwrap();
        assert!(iso.length() < 1e-6, "{iso:?}");
        let radius = shared_radius_mm(&seen, iso);
        let grid = lattice(&seen, iso, radius, 5.0, 0.0);
        assert!(grid.points.len() > 1000, "{}", grid.points.len());
        for (k, cam) in cams.iter().enumerate() {
            for (p, uv) in grid.points.iter().zip(&grid.projections[k]) {
                assert!((cam.project(*p).unwrap() - *uv).length() < 1e-9);
                assert!((*uv - DVec2::splat(255.5)).length() <= 200.0);
            }
        }
        // A ball well inside the shared region keeps all its points.
        let small = lattice(&seen, iso, 20.0, 5.0, 0.0);
        let full = (-4..=4i32)
            .flat_map(|i| (-4..=4i32).flat_map(move |j| (-4..=4i32).map(move |k| (i, j, k))))
            .filter(|&(i, j, k)| f64::from(i * i + j * j + k * k).sqrt() * 5.0 <= 20.0)
            .count();
        assert_eq!(small.points.len(), full);
    }
}
