//! The alignment gizmo as pure geometry: handles of a bone placed by a pose, projected through
//! one view's camera into image pixels (u right, v down), the hit test of a pointer against
//! them, and the pose change a drag from one pixel to another means. Drawing lives in the view
//! widget; nothing here knows about egui, so the math is unit-tested.
//!
//! Handles, all centred on the pivot (a point fixed to the bone, by default its centroid) in
//! the lab: three arrows along the lab X/Y/Z axes (translation along that axis), a disc at the
//! centre (translation in the plane through the pivot facing the camera; with Shift it moves
//! the pivot instead) and three rings about the lab axes through the pivot (rotation about the
//! pivot, which stays where it is in the lab). A drag gives a
//! [`PoseParameters`](crate::optim::PoseParameters) delta relative to the pose at the start of
//! the drag: rotation vector (deg) about the *centroid*, translation (mm), lab axes, so the
//! app applies every drag the same way; a rotation about another pivot comes as that rotation
//! about the centroid plus the translation that brings the pivot back. Arrows that point
//! nearly at the camera and rings seen nearly edge-on are left out: they cannot be dragged
//! meaningfully in that view (the other view has them).

use glam::{DVec2, DVec3};

use crate::model::{Camera, Pose};

/// Lab axes in handle order.
const AXES: [DVec3; 3] = [DVec3::X, DVec3::Y, DVec3::Z];

/// Points per ring polyline.
const RING_POINTS: usize = 72;

/// Rings have this radius, as a fraction of the arrow length.
const RING_FRACTION: f64 = 0.75;

/// An arrow shorter than this fraction of the full length on screen is left out.
const MIN_ARROW_FRACTION: f64 = 0.3;

/// A ring whose plane makes a smaller cosine than this with the line of sight is left out.
const MIN_RING_COSINE: f64 = 0.25;

/// Radius of the centre disc as a fraction of the arrow length.
const DISC_FRACTION: f64 = 0.14;

/// One grabbable part of the gizmo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Handle {
    /// Translation along lab axis 0, 1 or 2 (X, Y, Z).
    Axis(usize),
    /// Translation in the plane through the pivot perpendicular to the camera axis.
    Plane,
    /// Rotation about lab axis 0, 1 or 2 through the pivot.
    Ring(usize),
    /// The pivot itself, moved in the plane through it perpendicular to the camera axis (the
    /// centre disc dragged with Shift); the pose does not change.
    Pivot,
}

/// The gizmo of one bone in one view, in image pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Gizmo {
    /// The camera it is drawn through.
    pub camera: Camera,
    /// The pivot in the lab (mm): the centre of every handle.
    pub centre_lab: DVec3,
    /// Its projection (px).
    pub centre_px: DVec2,
    /// The bone centroid in the lab (mm), the centre of the deltas' rotations.
    pub centroid_lab: DVec3,
    /// Arrow length (mm) giving the requested on-screen size at the pivot's depth.
    pub length_mm: f64,
    /// Arrow tips (px) per lab axis; `None` for arrows left out.
    pub arrows: [Option<DVec2>; 3],
    /// Ring polylines (px, closed) per lab axis; empty for rings left out.
    pub rings: [Vec<DVec2>; 3],
    /// Radius of the centre disc (px).
    pub disc_px: f64,
}

impl Gizmo {
    /// The gizmo of a bone with centroid `centroid_ct` and pivot `pivot_ct` (CT mm; the
    /// centroid for the default pivot) placed by `pose`, seen by `camera`, with arrows
    /// `size_px` image pixels long. `None` when the pivot is behind the source.
    pub fn new(
        camera: &Camera,
        pose: &Pose,
        centroid_ct: DVec3,
        pivot_ct: DVec3,
        size_px: f64,
    ) -> Option<Self> {
        let centre_lab = pose.apply(pivot_ct);
        let centre_px = camera.project(centre_lab)?;
        let depth = camera.to_camera(centre_lab).z;
        let length_mm = size_px * depth / camera.focal_px().x;
        let sight = (centre_lab - camera.center()).normalize();
        let arrows = AXES.map(|a| {
            let tip = camera.project(centre_lab + a * length_mm)?;
            ((tip - centre_px).length() >= MIN_ARROW_FRACTION * size_px).then_some(tip)
        });
        let rings = AXES.map(|a| {
            if a.dot(sight).abs() < MIN_RING_COSINE {
                return Vec::new();
            }
            let (u, w) = a.any_orthonormal_pair();
            let radius = RING_FRACTION * length_mm;
            (0..RING_POINTS)
                .filter_map(|i| {
                    let phi = i as f64 / RING_POINTS as f64 * std::f64::consts::TAU;
                    camera.project(centre_lab + (u * phi.cos() + w * phi.sin()) * radius)
                })
                .collect()
        });
        Some(Self {
            camera: *camera,
            centre_lab,
            centre_px,
            centroid_lab: pose.apply(centroid_ct),
            length_mm,
            arrows,
            rings,
            disc_px: DISC_FRACTION * size_px,
        })
    }

    /// The handle under pixel `p` within `tolerance_px`: the centre disc first, then the
    /// nearest arrow or ring.
    pub fn hit(&self, p: DVec2, tolerance_px: f64) -> Option<Handle> {
        if (p - self.centre_px).length() <= self.disc_px + tolerance_px * 0.5 {
            return Some(Handle::Plane);
        }
        let mut best: Option<(f64, Handle)> = None;
        let mut consider = |d: f64, h: Handle| {
            if d <= tolerance_px && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, h));
            }
        };
        for (i, tip) in self.arrows.iter().enumerate() {
            if let Some(tip) = tip {
                consider(segment_distance(p, self.centre_px, *tip), Handle::Axis(i));
            }
        }
        for (i, ring) in self.rings.iter().enumerate() {
            let closed = ring.iter().zip(ring.iter().cycle().skip(1));
            let d = closed
                .map(|(a, b)| segment_distance(p, *a, *b))
                .fold(f64::INFINITY, f64::min);
            consider(d, Handle::Ring(i));
        }
        best.map(|(_, h)| h)
    }

    /// The pose change (rotation vector deg about the centroid, translation mm; lab axes) of
    /// dragging `handle` from pixel `from` to pixel `to`. `None` when the drag cannot be
    /// interpreted (a ray parallel to the handle's plane) or moves no pose ([`Handle::Pivot`]).
    pub fn drag_delta(&self, handle: Handle, from: DVec2, to: DVec2) -> Option<[f64; 6]> {
        match handle {
            Handle::Pivot => None,
            Handle::Axis(a) => {
                // Pixels per mm along the axis at the centroid (a 1 mm step: the projection is
                // near-linear over a drag).
                let per_mm = self.camera.project(self.centre_lab + AXES[a])? - self.centre_px;
                let n2 = per_mm.length_squared();
                if n2 < 1e-12 {
                    return None;
                }
                let mm = (to - from).dot(per_mm) / n2;
                let t = AXES[a] * mm;
                Some([0.0, 0.0, 0.0, t.x, t.y, t.z])
            }
            Handle::Plane => {
                let normal = self.camera.axis();
                let t = self.on_plane(to, normal)? - self.on_plane(from, normal)?;
                Some([0.0, 0.0, 0.0, t.x, t.y, t.z])
            }
            Handle::Ring(a) => {
                let axis = AXES[a];
                let v0 = self.on_plane(from, axis)? - self.centre_lab;
                let v1 = self.on_plane(to, axis)? - self.centre_lab;
                let angle = axis.dot(v0.cross(v1)).atan2(v0.dot(v1));
                let r = axis * angle.to_degrees();
                // The same rotation about the centroid moves the pivot p to
                // R (p - c) + c; this shift brings it back.
                let (c, p) = (self.centroid_lab, self.centre_lab);
                let t = p - (glam::DMat3::from_axis_angle(axis, angle) * (p - c) + c);
                Some([r.x, r.y, r.z, t.x, t.y, t.z])
            }
        }
    }

    /// Where the pivot (lab mm) goes when the centre disc is dragged with Shift from pixel
    /// `from` to pixel `to`: along the plane through it facing the camera.
    pub fn moved_pivot(&self, from: DVec2, to: DVec2) -> Option<DVec3> {
        let normal = self.camera.axis();
        Some(self.centre_lab + self.on_plane(to, normal)? - self.on_plane(from, normal)?)
    }

    /// Where the ray through pixel `p` meets the plane through the pivot with `normal`.
    fn on_plane(&self, p: DVec2, normal: DVec3) -> Option<DVec3> {
        let ray = self.camera.ray(p);
        let denom = ray.direction.dot(normal);
        if denom.abs() < 1e-6 {
            return None;
        }
        let s = (self.centre_lab - ray.origin).dot(normal) / denom;
        (s > 0.0).then(|| ray.at(s))
    }
}

/// Distance (px) from `p` to the segment `a`-`b`.
pub fn segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let s = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * s)).length()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::state::moved;
    use crate::phantom::carm::biplane_views;

    fn setup() -> (Camera, Pose, DVec3) {
        let [ap, _] = biplane_views(256, &crate::phantom::Variant::nominal()).unwrap();
        let centroid = DVec3::new(5.0, -3.0, 20.0);
        let pose = Pose::from_translation(DVec3::new(-5.0, 3.0, -20.0));
        (ap.camera, pose, centroid)
    }

    #[test]
    fn arrows_have_the_requested_size_and_are_hit_along_their_length() {
        let (camera, pose, c) = setup();
        let g = Gizmo::new(&camera, &pose, c, c, 40.0).unwrap();
        let shown: Vec<usize> = (0..3).filter(|&i| g.arrows[i].is_some()).collect();
        assert_eq!(
            shown.len(),
            2,
            "one lab axis points along the AP beam: {g:?}"
        );
        for i in shown {
            let tip = g.arrows[i].unwrap();
            assert!(((tip - g.centre_px).length() - 40.0).abs() < 2.0);
            let mid = (tip + g.centre_px) / 2.0 + DVec2::new(1.0, 1.0);
            assert_eq!(g.hit(mid, 5.0), Some(Handle::Axis(i)));
        }
        assert_eq!(
            g.hit(g.centre_px + DVec2::new(2.0, 0.0), 5.0),
            Some(Handle::Plane)
        );
        assert_eq!(g.hit(g.centre_px + DVec2::new(200.0, 0.0), 5.0), None);
        assert!(g.rings.iter().filter(|r| !r.is_empty()).count() >= 1);
    }

    #[test]
    fn dragging_an_arrow_moves_the_centroid_along_its_axis_under_the_pointer() {
        let (camera, pose, c) = setup();
        let g = Gizmo::new(&camera, &pose, c, c, 40.0).unwrap();
        let a = (0..3).find(|&i| g.arrows[i].is_some()).unwrap();
        let dir = (g.arrows[a].unwrap() - g.centre_px).normalize();
        let d = g
            .drag_delta(Handle::Axis(a), g.centre_px, g.centre_px + dir * 10.0)
            .unwrap();
        let moved_pose = moved(&pose, c, &d);
        let centre = moved_pose.apply(c);
        let off_axis = (centre - g.centre_lab) - AXES[a] * (centre - g.centre_lab).dot(AXES[a]);
        assert!(off_axis.length() < 1e-9);
        let px = camera.project(centre).unwrap();
        assert!(
            (px - (g.centre_px + dir * 10.0)).length() < 0.2,
            "{px} vs {}",
            g.centre_px + dir * 10.0
        );
    }

    #[test]
    fn a_plane_drag_keeps_the_centroid_under_the_pointer_at_its_depth() {
        let (camera, pose, c) = setup();
        let g = Gizmo::new(&camera, &pose, c, c, 40.0).unwrap();
        let to = g.centre_px + DVec2::new(17.0, -9.0);
        let d = g.drag_delta(Handle::Plane, g.centre_px, to).unwrap();
        let centre = moved(&pose, c, &d).apply(c);
        assert!((camera.project(centre).unwrap() - to).length() < 1e-6);
        assert!((camera.to_camera(centre).z - camera.to_camera(g.centre_lab).z).abs() < 1e-6);
    }

    #[test]
    fn a_ring_drag_through_a_quarter_turn_rotates_ninety_degrees_about_its_axis() {
        let (camera, pose, c) = setup();
        let g = Gizmo::new(&camera, &pose, c, c, 40.0).unwrap();
        let a = (0..3).find(|&i| !g.rings[i].is_empty()).unwrap();
        let ring = &g.rings[a];
        let (from, to) = (ring[0], ring[RING_POINTS / 4]);
        assert_eq!(g.hit(from, 3.0), Some(Handle::Ring(a)));
        let d = g.drag_delta(Handle::Ring(a), from, to).unwrap();
        let r = DVec3::new(d[0], d[1], d[2]);
        assert!((r.length() - 90.0).abs() < 1e-6, "{d:?}");
        assert!((r.normalize().dot(AXES[a]).abs() - 1.0).abs() < 1e-9);
        // The rotated ring point lands where the pointer went.
        let p0 = g.on_plane(from, AXES[a]).unwrap();
        let rotated = moved(&pose, c, &d).apply(pose.inverse().apply(p0));
        assert!((camera.project(rotated).unwrap() - to).length() < 1e-6);
        assert_eq!(d[3..], [0.0; 3]);
    }

    #[test]
    fn a_ring_drag_about_a_moved_pivot_keeps_the_pivot_fixed_in_the_lab() {
        let (camera, pose, c) = setup();
        let pivot_ct = c + DVec3::new(12.0, -7.0, 30.0);
        let g = Gizmo::new(&camera, &pose, c, pivot_ct, 40.0).unwrap();
        assert!((g.centre_lab - pose.apply(pivot_ct)).length() < 1e-12);
        let a = (0..3).find(|&i| !g.rings[i].is_empty()).unwrap();
        let ring = &g.rings[a];
        let (from, to) = (ring[3], ring[3 + RING_POINTS / 6]);
        let d = g.drag_delta(Handle::Ring(a), from, to).unwrap();
        let r = DVec3::new(d[0], d[1], d[2]);
        assert!((r.length() - 60.0).abs() < 1e-6, "{d:?}");
        assert!(
            DVec3::new(d[3], d[4], d[5]).length() > 1.0,
            "the shift is not trivial"
        );
        let after = moved(&pose, c, &d);
        assert!(
            (after.apply(pivot_ct) - g.centre_lab).length() < 1e-9,
            "the pivot stays put"
        );
        // The centroid swings around the pivot at a fixed distance.
        let swung = after.apply(c);
        assert!(
            ((swung - g.centre_lab).length() - (g.centroid_lab - g.centre_lab).length()).abs()
                < 1e-9
        );
        assert!((swung - g.centroid_lab).length() > 1.0);
        // And the grabbed ring point follows the pointer.
        let p0 = g.on_plane(from, AXES[a]).unwrap();
        let rotated = after.apply(pose.inverse().apply(p0));
        assert!((camera.project(rotated).unwrap() - to).length() < 1e-6);
    }

    #[test]
    fn a_shift_drag_of_the_disc_moves_the_pivot_under_the_pointer_at_its_depth() {
        let (camera, pose, c) = setup();
        let g = Gizmo::new(&camera, &pose, c, c, 40.0).unwrap();
        let to = g.centre_px + DVec2::new(-11.0, 6.0);
        assert_eq!(g.drag_delta(Handle::Pivot, g.centre_px, to), None);
        let p = g.moved_pivot(g.centre_px, to).unwrap();
        assert!((camera.project(p).unwrap() - to).length() < 1e-6);
        assert!((camera.to_camera(p).z - camera.to_camera(g.centre_lab).z).abs() < 1e-6);
    }
}
