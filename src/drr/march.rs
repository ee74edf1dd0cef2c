//! The CPU renderer's rays through a model whose faces are clear ([`Occupancy::faces_clear`]:
//! bone models cut out with a margin), marched plane by plane, with no ray parameter, brick
//! walk or clamp (~530 instructions of set-up per ray on the demo, against ~1000 before).
//!
//! Along its dominant axis `d` a ray from `o` crosses the voxel planes `m` at in-plane
//! positions `u(m) = o_u + s_u (m - o_d)` (and `v` alike), `s_u = D_u / D_d` for any multiple
//! `D` of its direction, so neither the direction's length nor the ray parameter is needed; the weight
//! of each sample is the ray length per plane, `|c| / |D_d|` for the camera-frame direction `c`
//! that `D` is the image of. `D` is linear along an image row, so it is stepped from the
//! row's first pixel. The planes sampled are those on the ray's side of the source whose
//! positions lie in the box of the occupied bricks (outside it every sample is exactly zero,
//! and it keeps half a voxel inside the outer voxel centres, so no sample needs a clamp) and
//! in the boxes of the slabs of bricks across the long axis that the ray passes there
//! ([`Occupancy::slabs`]: two thirds of the planes in the first box are empty for the demo
//! bones).
//! These are Joseph's samples of [`super::SamplePlan`] in voxel-plane order; the clipped end
//! slabs, within a voxel of a face, are zero for these models and not taken. The sum differs
//! from the general path's only by rounding (the positions are found another way).

use std::ops::Range;

use glam::DVec3;

use super::RayGrid;
use super::occupancy::Occupancy;
use super::sampler::Planes;

/// Renders the pixels `span` of ROI row `b` of `grid` into `row` (the others are left as
/// they are); `planes[a]` samples the planes normal to axis `a` of the model that
/// `occupancy` is of (nothing to do where no brick is occupied).
pub(super) fn render_row(
    planes: &[Planes<'_>; 3],
    occupancy: &Occupancy,
    grid: &RayGrid,
    b: u32,
    span: Range<u32>,
    row: &mut [f32],
) {
    let cam_row = grid.cam_0 + grid.cam_b * f64::from(b);
    let (dir_row, dir_step) = (grid.to_index * cam_row, grid.to_index * grid.cam_a);
    let Some((lo, hi)) = occupancy.bounds() else {
        return;
    };
    let (lo, hi) = (lo.to_array(), hi.to_array());
    let origin = grid.origin.to_array();
    let slabs = occupancy.slabs();
    let (long, slab_edge) = occupancy.slab_axis();
    for a in span {
        let af = f64::from(a);
        let cam = cam_row + grid.cam_a * af;
        let dir = (dir_row + dir_step * af).to_array();
        let axis = DVec3::from_array(dir).abs().max_position();
        let p = &planes[axis];
        let (u_axis, v_axis) = (p.u_axis, p.v_axis);
        let inv = 1.0 / dir[axis];
        let slope = dir.map(|d| d * inv);
        // Per in-plane axis: the planes per unit of that coordinate (`1 / slope`, infinite for
        // a ray parallel to the axis's faces) and the plane where the coordinate is zero.
        let across = [u_axis, v_axis].map(|c| {
            let per_unit = dir[axis] / dir[c];
            (c, per_unit, origin[axis] - origin[c] * per_unit)
        });
        let clip = |planes, lo: &[f64; 3], hi: &[f64; 3]| {
            clip_planes(planes, (lo, hi), axis, &origin, &across)
        };
        // The planes on the ray's side of the source, in the box of the occupied bricks ...
        let ahead = if inv > 0.0 {
            (origin[axis], f64::INFINITY)
        } else {
            (f64::NEG_INFINITY, origin[axis])
        };
        let (mut m0, mut m1) = clip(ahead, &lo, &hi);
        // ... and in the boxes of the slabs across the long axis that the ray passes there.
        if m0 <= m1 && long != axis {
            let w = |m: f64| origin[long] + slope[long] * (m - origin[axis]);
            let slab = |w: f64| (w.max(0.0) as usize / slab_edge).min(slabs.len() - 1);
            let (w0, w1) = (w(m0), w(m1));
            let (slab_lo, slab_hi) = slabs[slab(w0.min(w1))..=slab(w0.max(w1))]
                .iter()
                .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), b| {
                    (lo.min(b.0), hi.max(b.1))
                });
            (m0, m1) = clip((m0, m1), &slab_lo.to_array(), &slab_hi.to_array());
        }
        let (first, last) = (-super::floor(-m0), super::floor(m1));
        row[a as usize] = if first > last {
            0.0
        } else {
            let offset = first - origin[axis];
            let (u0, v0) = (
                origin[u_axis] + slope[u_axis] * offset,
                origin[v_axis] + slope[v_axis] * offset,
            );
            let (du, dv) = (slope[u_axis], slope[v_axis]);
            let count = (last - first) as u32 + 1;
            let sum = p.sum_inside(first as usize, count, (u0, v0), (du, dv));
            sum * (cam.length() * inv.abs()) as f32
        };
    }
}

/// The part of the planes `m0..=m1` (as numbers, not yet whole) of a ray along `axis` from
/// `origin` whose positions lie in the box `[lo, hi]`; `across` holds, per in-plane axis `c`,
/// the planes per unit of that coordinate and the plane where it is zero. Empty (`m0 > m1`)
/// when they miss it.
#[inline(always)]
fn clip_planes(
    (mut m0, mut m1): (f64, f64),
    (lo, hi): (&[f64; 3], &[f64; 3]),
    axis: usize,
    origin: &[f64; 3],
    across: &[(usize, f64, f64); 2],
) -> (f64, f64) {
    // Plain comparisons: every value here is a number (`f64::max` and `min` also test for NaN).
    let (max, min) = (
        |a: f64, b: f64| if a > b { a } else { b },
        |a: f64, b: f64| if a < b { a } else { b },
    );
    m0 = max(m0, lo[axis]);
    m1 = min(m1, hi[axis]);
    for &(c, per_unit, zero) in across {
        if per_unit.is_infinite() {
            // Parallel to the faces across `c`: inside them everywhere, or nowhere.
            if !(lo[c]..=hi[c]).contains(&origin[c]) {
                return (1.0, 0.0);
            }
        } else {
            let (ma, mb) = (zero + lo[c] * per_unit, zero + hi[c] * per_unit);
            let (near, far) = if ma < mb { (ma, mb) } else { (mb, ma) };
            m0 = max(m0, near);
            m1 = min(m1, far);
        }
    }
    (m0, m1)
}

#[cfg(test)]
mod tests {
    use super::clip_planes;

    const LO: [f64; 3] = [1.0, 2.0, 3.0];
    const HI: [f64; 3] = [9.0, 8.0, 7.0];

    /// A ray along z from `origin` with the given slopes of x and y per plane: what
    /// [`super::render_row`] hands [`clip_planes`].
    fn across(origin: [f64; 3], slope: [f64; 2]) -> [(usize, f64, f64); 2] {
        [0, 1].map(|c| {
            let per_unit = 1.0 / slope[c];
            (c, per_unit, origin[2] - origin[c] * per_unit)
        })
    }

    #[test]
    fn the_planes_kept_are_those_whose_positions_lie_in_the_box() {
        let origin = [0.0, 5.0, -10.0];
        let slope = [0.5, -0.25];
        let (m0, m1) = clip_planes(
            (origin[2], f64::INFINITY),
            (&LO, &HI),
            2,
            &origin,
            &across(origin, slope),
        );
        // z in [3, 7] and x = (m + 10) / 2 in [1, 9]: m in [3, 7]; y = 5 - (m + 10) / 4 in
        // [2, 8] for m <= 2: no plane is left.
        assert!(m0 > m1, "{m0} {m1}");
        let origin = [0.0, 10.0, -10.0];
        let (m0, m1) = clip_planes(
            (origin[2], f64::INFINITY),
            (&LO, &HI),
            2,
            &origin,
            &across(origin, slope),
        );
        // y = 10 - (m + 10) / 4 in [2, 8] for m in [-2, 22]: z's [3, 7] is left.
        assert_eq!((m0, m1), (3.0, 7.0));
        let at = |m: f64, c: usize| origin[c] + slope[c] * (m - origin[2]);
        for m in [m0, m1] {
            assert!((LO[0]..=HI[0]).contains(&at(m, 0)) && (LO[1]..=HI[1]).contains(&at(m, 1)));
        }
    }

    #[test]
    fn a_ray_parallel_to_faces_is_kept_between_them_or_dropped() {
        for (y, kept) in [(5.0, true), (1.0, false), (8.5, false)] {
            let origin = [4.0, y, -10.0];
            // No change of y along the ray (an infinite number of planes per unit of y).
            let (m0, m1) = clip_planes(
                (origin[2], f64::INFINITY),
                (&LO, &HI),
                2,
                &origin,
                &across(origin, [0.1, 0.0]),
            );
            assert_eq!(m0 <= m1, kept, "y {y}: {m0} {m1}");
        }
    }

    #[test]
    fn only_the_planes_ahead_of_the_source_are_kept() {
        // From inside the box, looking down z (planes of decreasing index).
        let origin = [5.0, 5.0, 5.5];
        let (m0, m1) = clip_planes(
            (f64::NEG_INFINITY, origin[2]),
            (&LO, &HI),
            2,
            &origin,
            &across(origin, [0.0, 0.0]),
        );
        assert_eq!((m0, m1), (3.0, 5.5));
    }
}
