//! The footprint of a bone model in a request's ROI: per ROI row, the columns whose rays can
//! take a non-zero sample, so the CPU renderer spends nothing on the rays that cannot (most of
//! a ROI, and most of the rays inside the box of the occupied bricks: a long bone lies across
//! the image).
//!
//! Built from boxes outside which every sample is zero (one per slab of bricks): per box and
//! row, the row's chord through the convex hull of the box's 8 projected corners, and per row
//! the span of those chords. Exact, not a heuristic: the hull is exactly the set of pixels
//! whose rays meet the box, and the half-pixel margin is many orders of magnitude above the
//! rounding of this test and of the renderer's f32 sample positions, so every ray with a
//! non-zero sample is inside its row's span.

use std::ops::Range;

use glam::{DMat3, DVec2, DVec3};

use super::{RayGrid, floor};

/// Extra columns (pixels) on each side of a row's chord, against rounding.
const MARGIN_PX: f64 = 0.5;

/// Per ROI row of one request, the columns whose rays can reach the boxes it was built from.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Footprint {
    /// One span per ROI row (empty where no ray of the row reaches a box).
    spans: Vec<Range<u32>>,
}

impl Footprint {
    /// The footprint of `boxes` (`[lo, hi]` each, voxel index space; empty ones, `lo > hi`,
    /// left out) in a ROI of `width` x `height` seen through `grid`; `None` when a corner is
    /// not in front of the source (the source inside or beside a box), where any ray may
    /// reach it.
    pub fn new(grid: &RayGrid, boxes: &[(DVec3, DVec3)], width: u32, height: u32) -> Option<Self> {
        // Index-space direction v = to_index (cam_a a + cam_b b + cam_0) lambda, so
        // (a, b, 1) lambda = (to_index [cam_a cam_b cam_0])^-1 v.
        let forward = grid.to_index * DMat3::from_cols(grid.cam_a, grid.cam_b, grid.cam_0);
        let det = forward.determinant();
        if !det.is_finite() || det.abs() < 1e-300 {
            return None;
        }
        let back = forward.inverse();
        let mut spans = vec![0..0; height as usize];
        for &(lo, hi) in boxes.iter().filter(|(lo, hi)| lo.cmple(*hi).all()) {
            let hull = Hull::new(&back, grid.origin, lo, hi)?;
            let (top, bottom) = hull.rows();
            let (top, bottom) = (top.max(-1.0), bottom.min(f64::from(height) + 1.0));
            let first = (-floor(MARGIN_PX - top)).max(0.0);
            let last = floor(bottom + MARGIN_PX).min(f64::from(height) - 1.0);
            if first > last {
                continue;
            }
            for b in first as u32..=last as u32 {
                // Rows within the margin above or below the hull take its chord at the
                // nearest row coordinate it has.
                let columns = hull.columns(f64::from(b).clamp(top, bottom), width);
                let span = &mut spans[b as usize];
                if span.start >= span.end {
                    *span = columns;
                } else if columns.start < columns.end {
                    *span = span.start.min(columns.start)..span.end.max(columns.end);
                }
            }
        }
        Some(Self { spans })
    }

    /// The columns of ROI row `b` whose rays can reach a box.
    pub fn columns(&self, b: u32) -> Range<u32> {
        self.spans[b as usize].clone()
    }
}

/// One box's corners projected to ROI pixel coordinates (column, row).
struct Hull {
    corners: [DVec2; 8],
}

impl Hull {
    /// The projection of box `[lo, hi]` through `back` (index-space direction to homogeneous
    /// pixel coordinates) from `origin`; `None` when a corner is not in front of the source.
    fn new(back: &DMat3, origin: DVec3, lo: DVec3, hi: DVec3) -> Option<Self> {
        let mut corners = [DVec2::ZERO; 8];
        for (c, corner) in corners.iter_mut().enumerate() {
            let pick = |a: usize| if c >> a & 1 == 0 { lo[a] } else { hi[a] };
            let h = *back * (DVec3::new(pick(0), pick(1), pick(2)) - origin);
            if !h.is_finite() || h.z <= 1e-9 * h.length() {
                return None;
            }
            *corner = DVec2::new(h.x / h.z, h.y / h.z);
        }
        Some(Self { corners })
    }

    /// The smallest and largest row coordinate of the corners.
    fn rows(&self) -> (f64, f64) {
        self.corners
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.y), hi.max(p.y))
            })
    }

    /// The columns (of `width`) at row coordinate `y` whose rays can reach the box.
    fn columns(&self, y: f64, width: u32) -> Range<u32> {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        // The hull's edges are among the projected edges of the box (the outline of a convex
        // body's projection is made of its edges), and every one lies in the hull: the row's
        // chord spans their crossings. Edge: two corners that differ in one axis bit.
        for (c, p) in self.corners.iter().enumerate() {
            for bit in [1, 2, 4] {
                if c & bit != 0 {
                    continue;
                }
                let q = self.corners[c | bit];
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
        // Clamped near the ROI first, so the floors stay in their range however far out
        // the corners project.
        let (lo, hi) = (lo.max(-1.0), hi.min(f64::from(width) + 1.0));
        let first = (-floor(MARGIN_PX - lo)).clamp(0.0, f64::from(width)) as u32;
        let end = (floor(hi + MARGIN_PX) + 1.0).clamp(0.0, f64::from(width)) as u32;
        first..end.max(first)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drr::{DrrRequest, IndexRay, Roi, bench, clip_to_slabs};
    use crate::model::Pose;

    #[test]
    fn the_columns_of_a_row_are_those_whose_rays_hit_the_boxes() {
        let model = bench::synthetic_radius().unwrap();
        let centre = model.centroid_ct();
        let cameras = bench::biplane_cameras(centre).unwrap();
        let one = (DVec3::new(10.0, -0.5, 30.0), DVec3::new(40.0, 35.0, 200.0));
        let two = (DVec3::new(42.0, 38.0, 150.0), DVec3::new(60.0, 48.0, 158.0));
        let (width, height) = (200, 300);
        for (n, camera) in cameras.iter().enumerate() {
            let pose = Pose::rotation_about(DVec3::new(1.0, 2.0, 0.5), 0.2 * n as f64, centre);
            let request = DrrRequest {
                pose,
                camera: *camera,
                roi: Roi {
                    x0: 400,
                    y0: 300,
                    width,
                    height,
                },
                level: 0,
            };
            let grid = RayGrid::new(&model, &request);
            let hits = |(lo, hi): (DVec3, DVec3), a: u32, b: u32| {
                let ray = IndexRay::new(grid.origin, grid.direction(a, b));
                clip_to_slabs(&ray, lo, hi).is_some()
            };
            // One box: every hit is inside its row's span; misses inside it only at its edges.
            let footprint = Footprint::new(&grid, &[one], width, height).unwrap();
            let mut count = 0;
            for b in 0..height {
                let span = footprint.columns(b);
                for a in 0..width {
                    let hit = hits(one, a, b);
                    assert!(!hit || span.contains(&a), "row {b} column {a}: {span:?}");
                    if !hit && span.contains(&a) {
                        assert!(a <= span.start + 1 || a + 2 >= span.end, "{b} {a} {span:?}");
                    }
                    count += u32::from(hit);
                }
            }
            assert!(count > 1000 && count < 50_000, "{count}");
            // Two boxes: each row spans both boxes' chords, from the first hit to the last.
            let both = Footprint::new(&grid, &[one, two], width, height).unwrap();
            let alone = Footprint::new(&grid, &[two], width, height).unwrap();
            let mut widened = 0;
            for b in 0..height {
                let span = both.columns(b);
                let hit: Vec<u32> = (0..width)
                    .filter(|&a| hits(one, a, b) || hits(two, a, b))
                    .collect();
                assert!(hit.iter().all(|a| span.contains(a)), "row {b}: {span:?}");
                if let (Some(first), Some(last)) = (hit.first(), hit.last()) {
                    assert!(span.start + 2 >= *first && span.end <= last + 3, "row {b}");
                } else {
                    assert!(span.len() <= 2, "row {b}: {span:?} with no hit");
                }
                widened += u32::from(span != footprint.columns(b));
                let lone = alone.columns(b);
                assert!(lone.is_empty() || (span.start <= lone.start && lone.end <= span.end));
            }
            assert!(widened > 0, "the second box adds to some rows");
        }
        // The source inside a box: no footprint.
        let inside = RayGrid {
            origin: DVec3::splat(20.0),
            ..RayGrid::new(
                &model,
                &DrrRequest::with_default_roi(&model, Pose::IDENTITY, cameras[0], 0, 0.0).unwrap(),
            )
        };
        assert!(Footprint::new(&inside, &[two, one], width, height).is_none());
    }
}
