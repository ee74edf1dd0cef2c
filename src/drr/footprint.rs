//! The footprint of a box in a request's ROI: per ROI row, the columns whose rays can reach the
//! box (the row's chord through the convex hull of the 8 projected corners), so the CPU
//! renderer spends nothing on the rays that miss the bone's occupied bricks (most of a ROI).
//!
//! Exact, not a heuristic: the hull is exactly the set of pixels whose rays meet the box, and
//! the half-pixel margin is many orders of magnitude above the rounding of this test and of
//! the renderer's own slab clip, so every ray that the clip would find is inside its row's span.

use std::ops::Range;

use glam::{DMat3, DVec2, DVec3};

use super::RayGrid;

/// Extra columns (pixels) on each side of a row's chord, against rounding.
const MARGIN_PX: f64 = 0.5;

/// The box's corners projected to ROI pixel coordinates (column, row) of one request.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Footprint {
    corners: [DVec2; 8],
}

impl Footprint {
    /// The footprint of the box `[lo, hi]` (voxel index space) seen through `grid`; `None`
    /// when a corner is not in front of the source (the source inside or beside the box), where
    /// any ray may reach it.
    pub fn new(grid: &RayGrid, lo: DVec3, hi: DVec3) -> Option<Self> {
        // Index-space direction v = to_index (cam_a a + cam_b b + cam_0) lambda, so
        // (a, b, 1) lambda = (to_index [cam_a cam_b cam_0])^-1 v.
        let forward = grid.to_index * DMat3::from_cols(grid.cam_a, grid.cam_b, grid.cam_0);
        let det = forward.determinant();
        if !det.is_finite() || det.abs() < 1e-300 {
            return None;
        }
        let back = forward.inverse();
        let mut corners = [DVec2::ZERO; 8];
        for (c, corner) in corners.iter_mut().enumerate() {
            let pick = |a: usize| if c >> a & 1 == 0 { lo[a] } else { hi[a] };
            let h = back * (DVec3::new(pick(0), pick(1), pick(2)) - grid.origin);
            if !h.is_finite() || h.z <= 1e-9 * h.length() {
                return None;
            }
            *corner = DVec2::new(h.x / h.z, h.y / h.z);
        }
        Some(Self { corners })
    }

    /// The columns of ROI row `b` (of `width`) whose rays can reach the box.
    pub fn columns(&self, b: u32, width: u32) -> Range<u32> {
        let y = f64::from(b);
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        // The hull's edges are among the segments between corners, and every such segment
        // lies in the hull: the row's chord spans their crossings.
        for (n, p) in self.corners.iter().enumerate() {
            for q in &self.corners[n + 1..] {
                if (p.y - y) * (q.y - y) > 0.0 {
                    continue;
                }
                let xs = if p.y == q.y {
                    [p.x, q.x]
                } else {
                    let x = p.x + (y - p.y) * (q.x - p.x) / (q.y - p.y);
                    [x, x]
                };
                lo = lo.min(xs[0].min(xs[1]));
                hi = hi.max(xs[0].max(xs[1]));
            }
        }
        if lo > hi {
            return 0..0;
        }
        let first = (lo - MARGIN_PX).ceil().clamp(0.0, f64::from(width)) as u32;
        let end = ((hi + MARGIN_PX).floor() + 1.0).clamp(0.0, f64::from(width)) as u32;
        first..end.max(first)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drr::{DrrRequest, Roi, bench};
    use crate::model::Pose;

    #[test]
    fn the_columns_of_a_row_are_those_whose_rays_hit_the_box() {
        let model = bench::synthetic_radius().unwrap();
        let centre = model.centroid_ct();
        let cameras = bench::biplane_cameras(centre).unwrap();
        let (lo, hi) = (DVec3::new(10.0, -0.5, 30.0), DVec3::new(40.0, 35.0, 200.0));
        for (n, camera) in cameras.iter().enumerate() {
            let pose = Pose::rotation_about(DVec3::new(1.0, 2.0, 0.5), 0.2 * n as f64, centre);
            let request = DrrRequest {
                pose,
                camera: *camera,
                roi: Roi {
                    x0: 400,
                    y0: 300,
                    width: 200,
                    height: 300,
                },
                level: 0,
            };
            let grid = RayGrid::new(&model, &request);
            let footprint = Footprint::new(&grid, lo, hi).unwrap();
            let mut hits = 0;
            for b in 0..300 {
                let span = footprint.columns(b, 200);
                for a in 0..200 {
                    let hit = super::super::clip_to_slabs(
                        &super::super::IndexRay::new(grid.origin, grid.direction(a, b)),
                        lo,
                        hi,
                    )
                    .is_some();
                    // Every hit is inside the span; misses inside it are only at its edges.
                    assert!(!hit || span.contains(&a), "row {b} column {a}: {span:?}");
                    if !hit && span.contains(&a) {
                        assert!(a <= span.start + 1 || a + 2 >= span.end, "{b} {a} {span:?}");
                    }
                    hits += u32::from(hit);
                }
            }
            assert!(hits > 1000 && hits < 50_000, "{hits}");
        }
        // The source inside the box: no footprint.
        let inside = RayGrid {
            origin: DVec3::splat(20.0),
            ..RayGrid::new(
                &model,
                &DrrRequest::with_default_roi(&model, Pose::IDENTITY, cameras[0], 0, 0.0).unwrap(),
            )
        };
        assert!(Footprint::new(&inside, lo, hi).is_none());
    }
}
