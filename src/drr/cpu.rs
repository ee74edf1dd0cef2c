//! [`CpuRenderer`]: the DRR line integrals on the CPU, one rayon job per batch parallel over
//! (request, row) pairs.
//!
//! Models whose faces are clear (bone models cut out with their margin, which keeps every voxel
//! within two of a face zero) take the plane march of [`super::march`]: per ray a short set-up
//! in f64, then one bilinear sample per voxel plane in the occupied boxes, no clamp, the
//! in-plane positions stepped in fixed point.
//! The others, per ray: set up in f64 (direction, slab clip in voxel index space,
//! [`SamplePlan`]), then an f32 loop of bilinear samples, one per voxel plane crossed along the
//! ray's dominant axis (Joseph's method; trilinear at the two clipped ends). The in-plane
//! position is computed as `start + k * step` rather than accumulated, so rounding does not
//! drift along long rays. Empty space is skipped ([`Occupancy`]): the ray is clipped to the
//! box of the occupied bricks and walks through them, taking the samples of each run of
//! occupied bricks of one kind in one loop (the clipped end slabs too), and without the clamp
//! to the edge voxels in bricks away from the faces. The skipped samples are exactly zero and
//! the others are taken in the same order at the same positions, so that sum is bit-identical
//! to sampling everything.
//! On both paths the rays outside the footprint ([`Footprint`]: per ROI row, the rays that
//! can take a non-zero sample) are not set up at all. No allocation per ray or row.

use glam::DVec3;
use rayon::prelude::*;

use super::footprint::Footprint;
use super::occupancy::{Brick, Occupancy};
use super::{
    BoneModel, DrrBatch, DrrError, DrrRenderer, DrrRequest, IndexRay, RayGrid, SamplePlan,
    clip_to_slabs, validate,
};

/// The CPU backend; runs on rayon's global thread pool.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuRenderer;

impl CpuRenderer {
    /// A CPU renderer (rayon's global pool; set `RAYON_NUM_THREADS` to limit it).
    pub fn new() -> Self {
        Self
    }
}

impl DrrRenderer for CpuRenderer {
    fn description(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }

    fn render_into(
        &self,
        model: &BoneModel,
        requests: &[DrrRequest],
        out: &mut DrrBatch,
    ) -> Result<(), DrrError> {
        render_batch(model, model.occupancy(), requests, out)
    }
}

/// Renders `requests` of `model` into `out`, skipping the space `occupancy` marks empty.
pub(super) fn render_batch(
    model: &BoneModel,
    occupancy: &Occupancy,
    requests: &[DrrRequest],
    out: &mut DrrBatch,
) -> Result<(), DrrError> {
    validate(requests)?;
    out.reset_for(requests);
    let grids: Vec<RayGrid> = requests.iter().map(|r| RayGrid::new(model, r)).collect();
    let footprints: Vec<Option<Footprint>> = grids
        .par_iter()
        .zip(requests)
        .map(|(g, r)| Footprint::new(g, occupancy.slabs(), r.roi.width, r.roi.height))
        .collect();
    let sampler = Sampler::new(model);
    // One work item per (request, row): rows are long enough to amortise the scheduling,
    // and many enough to balance rows that miss the bone against rows that cross it.
    type Row<'a> = (&'a RayGrid, Option<&'a Footprint>, u32, &'a mut [f32]);
    let mut rows: Vec<Row<'_>> = Vec::new();
    let mut rest = out.values.as_mut_slice();
    for ((grid, footprint), request) in grids.iter().zip(&footprints).zip(requests) {
        let (image, tail) = rest.split_at_mut(request.roi.pixel_count());
        rest = tail;
        if request.roi.width > 0 {
            let width = request.roi.width as usize;
            rows.extend(
                image
                    .chunks_mut(width)
                    .enumerate()
                    .map(|(b, row)| (grid, footprint.as_ref(), b as u32, row)),
            );
        }
    }
    let empty = occupancy.bounds().is_none();
    // Models with clear faces take the plane march (`march`), the others the brick walk.
    let march = occupancy
        .faces_clear()
        .then(|| [0, 1, 2].map(|a| sampler.planes(a)));
    rows.into_par_iter().for_each(|(grid, footprint, b, row)| {
        // Outside the footprint every ray misses the occupied bricks: exactly zero.
        let width = row.len() as u32;
        let span = match footprint {
            _ if empty => 0..0,
            Some(f) => f.columns(b),
            None => 0..width,
        };
        row.fill(0.0);
        if let Some(planes) = &march {
            super::march::render_row(planes, occupancy, grid, b, span, row);
            return;
        }
        for a in span {
            let ray = IndexRay::new(grid.origin, grid.direction(a, b));
            row[a as usize] = render_ray(&sampler, occupancy, &ray);
        }
    });
    Ok(())
}

/// The line integral along `ray`.
#[inline]
fn render_ray(sampler: &Sampler<'_>, occupancy: &Occupancy, ray: &IndexRay) -> f32 {
    // Outside the box of the occupied bricks every sample is zero; most rays that miss the
    // bone miss that box, so it is tested first.
    let Some((ta, tb)) = occupancy.clip(ray) else {
        return 0.0;
    };
    let Some((t0, t1)) = clip_to_slabs(ray, DVec3::splat(-0.5), sampler.box_hi) else {
        return 0.0;
    };
    let (ta, tb) = (ta.max(t0), tb.min(t1));
    if tb <= ta {
        return 0.0;
    }
    // The plan is that of the whole box, so the samples stay where they were without skipping.
    let plan = SamplePlan::new(ray, t0, t1);
    let at = |t: f64| ray.at(t).as_vec3().to_array();
    // The clipped end slabs lie within a voxel of a face, often in empty bricks there.
    let end_sample = |t: f64| {
        if !(ta..=tb).contains(&t) {
            return 0.0;
        }
        let p = ray.at(t);
        if occupancy.brick_at(p) == Brick::Empty {
            return 0.0;
        }
        let [x, y, z] = p.as_vec3().to_array();
        sampler.sample(x, y, z)
    };
    let head = end_sample(plan.head.0);
    let tail = end_sample(plan.tail.0);
    let mut sum = 0.0f32;
    if plan.interior > 0 {
        let planes = sampler.planes(plan.axis);
        let start = at(plan.interior_t);
        let step = (ray.dir * plan.h).as_vec3().to_array();
        let (u0, v0, du, dv) = (
            start[planes.u_axis],
            start[planes.v_axis],
            step[planes.u_axis],
            step[planes.v_axis],
        );
        let count = f64::from(plan.interior);
        let inv_h = 1.0 / plan.h;
        // The number of interior samples before ray parameter `t` (a ceiling without the libm
        // call that `f64::ceil` is on x86-64 without SSE4.1).
        let before = |t: f64| {
            let x = ((t - plan.interior_t) * inv_h).clamp(0.0, count);
            let n = x as u32;
            n + u32::from(f64::from(n) < x)
        };
        // Samples `k..end` of the whole slabs in order: each one's voxel plane and position in
        // that plane. The plane and the sample number as f32 are stepped, not converted per
        // sample; the steps are exact (whole numbers far below 2^24), so each position is
        // still `start + k * step`.
        let positions = |k: u32, end: u32| {
            let mut m = plan.first_plane + plan.plane_step * i64::from(k);
            let mut kf = k as f32;
            (k..end).map(move |_| {
                let at = (m, u0 + du * kf, v0 + dv * kf);
                m += plan.plane_step;
                kf += 1.0;
                at
            })
        };
        occupancy.walk_runs(ray, ta, tb, |entry, exit, brick| {
            let k = before(entry);
            let end = before(exit).max(k);
            sum = match brick {
                Brick::Empty => sum,
                Brick::Border => {
                    positions(k, end).fold(sum, |sum, (m, u, v)| sum + planes.sample(m, u, v))
                }
                Brick::Interior => positions(k, end).fold(sum, |sum, (m, u, v)| {
                    sum + planes.sample_inside(m as usize, u, v)
                }),
            };
        });
    }
    head * plan.head.1 as f32 + tail * plan.tail.1 as f32 + sum * plan.h as f32
}

/// Trilinear sampling of the model's attenuation, clamped to the edge voxels.
struct Sampler<'a> {
    data: &'a [f32],
    /// Upper corner of the volume's box in index coordinates, `dims - 0.5` (the lower is
    /// -0.5): what [`super::clip_to_box`] clips to.
    box_hi: DVec3,
    /// Offset of one voxel along x, y and z in `data`.
    strides: [usize; 3],
    /// Largest index coordinate, `dims - 1`, as f32.
    hi: [f32; 3],
    /// Largest lower corner of a trilinear cell, `dims - 2`.
    cell_max: [usize; 3],
}

impl<'a> Sampler<'a> {
    /// A sampler over `model`'s volume (its dims are at least 2 per axis by construction).
    fn new(model: &'a BoneModel) -> Self {
        let v = model.volume();
        Self {
            data: &v.data,
            box_hi: DVec3::from_array(v.dims.map(|d| d as f64 - 0.5)),
            strides: [1, v.dims[0], v.dims[0] * v.dims[1]],
            hi: v.dims.map(|d| (d - 1) as f32),
            cell_max: v.dims.map(|d| d - 2),
        }
    }

    /// The trilinear value at index coordinates `(x, y, z)`. Clamping the position to
    /// `[0, dims - 1]` is the same as clamping to the edge voxels in the half-voxel border.
    #[inline(always)]
    fn sample(&self, x: f32, y: f32, z: f32) -> f32 {
        let x = x.max(0.0).min(self.hi[0]);
        let y = y.max(0.0).min(self.hi[1]);
        let z = z.max(0.0).min(self.hi[2]);
        let (i, j, k) = (
            (x as usize).min(self.cell_max[0]),
            (y as usize).min(self.cell_max[1]),
            (z as usize).min(self.cell_max[2]),
        );
        let (fx, fy, fz) = (x - i as f32, y - j as f32, z - k as f32);
        let [_, nx, nxy] = self.strides;
        // One slice of the 2x2x2 cell; the index arithmetic keeps every read inside it.
        let c = &self.data[i + nx * j + nxy * k..][..nxy + nx + 2];
        let c00 = lerp(c[0], c[1], fx);
        let c10 = lerp(c[nx], c[nx + 1], fx);
        let c01 = lerp(c[nxy], c[nxy + 1], fx);
        let c11 = lerp(c[nxy + nx], c[nxy + nx + 1], fx);
        lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz)
    }

    /// The bilinear sampler on the voxel planes normal to `axis`.
    fn planes(&self, axis: usize) -> Planes<'a> {
        let (u, v) = match axis {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        Planes {
            data: self.data,
            plane_stride: self.strides[axis],
            last_plane: self.cell_max[axis] as i64 + 1,
            u_axis: u,
            v_axis: v,
            u_stride: self.strides[u],
            v_stride: self.strides[v],
            hi: [self.hi[u], self.hi[v]],
            cell_max: [self.cell_max[u], self.cell_max[v]],
        }
    }
}

/// Bilinear sampling in the voxel planes normal to one axis (the trilinear interpolant where
/// that index coordinate is an integer), clamped to the edge voxels. The in-plane axes are `u`
/// and `v`, `u` the one with the shorter stride.
pub(super) struct Planes<'a> {
    data: &'a [f32],
    /// Offset of one plane in `data`.
    plane_stride: usize,
    /// Index of the last plane.
    last_plane: i64,
    pub(super) u_axis: usize,
    pub(super) v_axis: usize,
    u_stride: usize,
    v_stride: usize,
    /// Largest in-plane index coordinates.
    hi: [f32; 2],
    /// Largest lower corner of an in-plane cell.
    cell_max: [usize; 2],
}

impl Planes<'_> {
    /// The value on plane `m` at in-plane index coordinates `(u, v)`, clamped to the edge
    /// voxels (and `m` to the planes there are).
    #[inline(always)]
    fn sample(&self, m: i64, u: f32, v: f32) -> f32 {
        let m = m.clamp(0, self.last_plane) as usize;
        let u = u.max(0.0).min(self.hi[0]);
        let v = v.max(0.0).min(self.hi[1]);
        // Through i32, whose conversions to and from f32 are single instructions (those of
        // usize take a sign test each); the cell corners fit (volumes are far below 2^31).
        let (i, j) = (
            (u as i32).min(self.cell_max[0] as i32),
            (v as i32).min(self.cell_max[1] as i32),
        );
        self.cell(m, i as usize, j as usize, u - i as f32, v - j as f32)
    }

    /// [`Planes::sample`] for a position at least a rounding error inside `(0, dims - 2)` on
    /// every axis ([`Brick::Interior`]), where the clamps would change nothing.
    #[inline(always)]
    fn sample_inside(&self, m: usize, u: f32, v: f32) -> f32 {
        // Through i32: its conversions to and from f32 are shorter than those of usize.
        let (i, j) = (u as i32, v as i32);
        self.cell(m, i as usize, j as usize, u - i as f32, v - j as f32)
    }

    /// The sum of the bilinear samples over the `count` planes from `first` on (in
    /// increasing order), at the in-plane positions `start + k step` on the `k`-th: a ray's
    /// samples where every position is at least half a voxel inside the outer voxel centres
    /// (see [`super::march`]).
    ///
    /// The positions are stepped in fixed point, [`FIXED_BITS`] fraction bits in an `i64`:
    /// exact integer steps (no drift along the ray), the cell corner a shift and the fraction
    /// its low bits, where f32 positions need a saturating float-to-integer conversion per
    /// coordinate (48 instructions per sample instead of 56 on x86-64). The fraction keeps
    /// 24 bits (at the coordinates of a model, 64 and up, an f32 position resolves no finer
    /// than 2^-17).
    #[inline]
    pub(super) fn sum_inside(
        &self,
        first: usize,
        count: u32,
        (u0, v0): (f64, f64),
        (du, dv): (f64, f64),
    ) -> f32 {
        // Truncated (the positions are positive): `round` is a library call without SSE4.1.
        let fixed = |x: f64| (x * FIXED_ONE) as i64;
        let (mut u, mut v) = (fixed(u0), fixed(v0));
        let (du, dv) = (fixed(du), fixed(dv));
        let mut sum = 0.0f32;
        for m in first..first + count as usize {
            let (i, fu) = split_fixed(u);
            let (j, fv) = split_fixed(v);
            sum += self.cell(m, i, j, fu, fv);
            u += du;
            v += dv;
        }
        sum
    }

    /// Bilinear interpolation on plane `m` in the cell with lower corner `(i, j)` at
    /// fractions `(fu, fv)`.
    #[inline(always)]
    fn cell(&self, m: usize, i: usize, j: usize, fu: f32, fv: f32) -> f32 {
        let (su, sv) = (self.u_stride, self.v_stride);
        // One slice of the 2x2 cell; the index arithmetic keeps every read inside it.
        let c = &self.data[m * self.plane_stride + i * su + j * sv..][..su + sv + 1];
        lerp(lerp(c[0], c[su], fu), lerp(c[sv], c[su + sv], fu), fv)
    }
}

/// Fraction bits of the fixed-point positions of [`Planes::sum_inside`].
const FIXED_BITS: u32 = 32;
/// One voxel in those positions.
const FIXED_ONE: f64 = (1u64 << FIXED_BITS) as f64;

/// A non-negative fixed-point position split into its whole voxels and its fraction (the top
/// 24 of its fraction bits, exact in f32). A negative one gives an index far out of range.
#[inline(always)]
fn split_fixed(x: i64) -> (usize, f32) {
    let whole = (x >> FIXED_BITS) as usize;
    let fraction = ((x as u32) >> (FIXED_BITS - 24)) as i32 as f32 * (1.0 / (1u32 << 24) as f32);
    (whole, fraction)
}

/// `a + t (b - a)`. Plain multiply-add: `mul_add` is a libm call on targets without FMA.
#[inline(always)]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + t * (b - a)
}
