//! The exact ray tracer (Siddon 1985) used as the test reference: the volume read as
//! piecewise constant (each voxel fills its cell, index `v - 0.5 .. v + 0.5`), the line integral
//! is the sum over the cells a ray crosses of segment length (mm) times voxel value. Computed in
//! f64 from the same ray geometry as the renderers ([`RayGrid`], [`clip_to_box`]), so a
//! disagreement points at the sampling, not at the geometry. Test-only: it is slow by design.

use super::{BoneModel, DrrRequest, IndexRay, RayGrid, clip_to_box};

/// The exact line integrals of `request` (row-major over its ROI).
pub fn render(model: &BoneModel, request: &DrrRequest) -> Vec<f32> {
    let grid = RayGrid::new(model, request);
    let mut out = Vec::with_capacity(request.roi.pixel_count());
    for b in 0..request.roi.height {
        for a in 0..request.roi.width {
            out.push(integral(model, grid.origin, grid.direction(a, b)) as f32);
        }
    }
    out
}

/// Line integral of the piecewise-constant volume along `origin + t dir` (index space, `t` in
/// mm): the clipped range is cut at every cell boundary (index `m + 0.5`) the ray crosses, and
/// each piece contributes its length times the value of the cell holding its midpoint.
fn integral(model: &BoneModel, origin: glam::DVec3, dir: glam::DVec3) -> f64 {
    let volume = model.volume();
    let dims = volume.dims;
    let Some((t0, t1)) = clip_to_box(&IndexRay::new(origin, dir), dims) else {
        return 0.0;
    };
    let mut cuts = vec![t0, t1];
    for a in 0..3 {
        if dir[a].abs() < 1e-12 {
            continue;
        }
        for m in 0..dims[a].saturating_sub(1) {
            let t = (m as f64 + 0.5 - origin[a]) / dir[a];
            if t > t0 && t < t1 {
                cuts.push(t);
            }
        }
    }
    cuts.sort_by(f64::total_cmp);
    cuts.windows(2)
        .map(|w| {
            let mid = origin + dir * (0.5 * (w[0] + w[1]));
            let cell: [usize; 3] = std::array::from_fn(|a| {
                ((mid[a] + 0.5).floor().max(0.0) as usize).min(dims[a] - 1)
            });
            (w[1] - w[0]) * f64::from(volume.get(cell[0], cell[1], cell[2]))
        })
        .sum()
}
