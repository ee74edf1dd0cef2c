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
use super::sampler::Sampler;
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
