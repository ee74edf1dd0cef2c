//! Voxelisation of the continuous phantom: the CT (HU, partial-volume averaged by
//! supersampling, mildly blurred, noisy, with metal bloom around the beads) and its label
//! volume, and the finer grids the X-ray simulator films (bone material density per bone,
//! soft-tissue signed distance). Work is cut into tiles; a tile that one distance sample
//! shows to be wholly outside, wholly cortex or wholly cancellous is filled without
//! sampling its voxels (the distance functions are 1-Lipschitz, see [`super::sdf`]).

use glam::DVec3;
use rayon::prelude::*;

use super::anatomy::{
    BEAD_RADIUS_MM, BoneSpec, CANCELLOUS_BONE_FRACTION, Cortex, HU_AIR, HU_CORTICAL, HU_SOFT,
    HU_STEEL, Phantom,
};
use super::rng::Rng;
use super::sdf::Shape;
use crate::metric::blur::gaussian_blur;
use crate::model::Volume;
use crate::model::volume::VolumeSizeError;

/// Side of the square tiles (voxels) in which each slice is classified before sampling.
const TILE: usize = 8;
/// Sub-samples per axis for the steel fraction of a voxel near a bead.
const STEEL_SUB: usize = 5;

/// A regular axis-aligned grid in the CT frame: voxel `(i, j, k)` has its centre at
/// `origin + (i, j, k) * spacing` (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Voxels along x, y, z.
    pub dims: [usize; 3],
    /// Voxel size (mm).
    pub spacing: DVec3,
    /// CT position (mm) of the centre of voxel (0, 0, 0).
    pub origin: DVec3,
}

impl Grid {
    /// The grid of voxel size `spacing` (mm) whose voxels cover the CT box `[lo, hi]` (mm).
    pub fn covering(lo: DVec3, hi: DVec3, spacing: DVec3) -> Self {
        let n = ((hi - lo) / spacing).ceil().max(DVec3::ONE);
        let dims = [n.x as usize, n.y as usize, n.z as usize];
        // Centre the grid on the box so the margin is the same on both sides.
        let extent = n * spacing;
        let origin = (lo + hi) * 0.5 - extent * 0.5 + spacing * 0.5;
        Self {
            dims,
            spacing,
            origin,
        }
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// Whether the grid has no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// CT position (mm) of the centre of voxel `(i, j, k)`.
    pub fn point(&self, i: usize, j: usize, k: usize) -> DVec3 {
        self.origin + DVec3::new(i as f64, j as f64, k as f64) * self.spacing
    }
}

/// A bone's material density on a fine grid: the volume fraction of bone material in each
/// voxel times 255 (cortex 255, cancellous about 128, outside 0), with a coarse map of the
/// cells where it is not zero so that rays skip the empty parts of the bone's box.
#[derive(Debug, Clone)]
pub struct DensityGrid {
    /// The grid (CT frame).
    pub grid: Grid,
    /// One value per voxel, x fastest.
    pub data: Vec<u8>,
    /// Cells of [`OCCUPANCY_CELL`] voxels per axis, x fastest: whether trilinear samples
    /// anywhere in the cell can be non-zero.
    occupancy: Vec<bool>,
    cells: [usize; 3],
}

/// Side (voxels) of the cells of [`DensityGrid`]'s occupancy map.
pub const OCCUPANCY_CELL: usize = 4;

impl DensityGrid {
    /// A density grid and its occupancy map.
    pub fn new(grid: Grid, data: Vec<u8>) -> Self {
        let cells = grid.dims.map(|n| n.div_ceil(OCCUPANCY_CELL));
        let mut occupancy = vec![false; cells.iter().product()];
        let [nx, ny, _] = grid.dims;
        for (n, _) in data.iter().enumerate().filter(|(_, v)| **v > 0) {
            let ijk = [n % nx, (n / nx) % ny, n / (nx * ny)];
            // A voxel feeds trilinear samples up to one voxel below it on each axis, which
            // may lie in the cell before.
            let lo = ijk.map(|i| i.saturating_sub(1) / OCCUPANCY_CELL);
            let hi = ijk.map(|i| i / OCCUPANCY_CELL);
            for k in lo[2]..=hi[2] {
                for j in lo[1]..=hi[1] {
                    for i in lo[0]..=hi[0] {
                        occupancy[i + cells[0] * (j + cells[1] * k)] = true;
                    }
                }
            }
        }
        Self {
            grid,
            data,
            occupancy,
            cells,
        }
    }

    /// Whether a trilinear sample at index-space point `p` (inside the grid) can be
    /// non-zero.
    #[inline]
    pub fn occupied(&self, p: glam::Vec3) -> bool {
        let c = |a: usize| ((p[a].max(0.0) as usize) / OCCUPANCY_CELL).min(self.cells[a] - 1);
        self.occupancy[c(0) + self.cells[0] * (c(1) + self.cells[1] * c(2))]
    }
}

/// The soft-tissue envelope's signed distance (mm, negative inside) sampled on a grid; values
/// far from the skin are only bounds of the right sign.
#[derive(Debug, Clone)]
pub struct DistanceGrid {
    /// The grid (CT frame).
    pub grid: Grid,
    /// One value per voxel, x fastest.
    pub data: Vec<f32>,
}

/// The CT of the phantom and its bone labels, on one grid.
#[derive(Debug, Clone)]
pub struct CtVolumes {
    /// CT numbers (HU), already rounded and clamped to what int16 NIfTI holds.
    pub ct: Volume,
    /// Bone labels (as f32 label values: 0 background, then [`BoneId::label`]).
    ///
    /// [`BoneId::label`]: super::anatomy::BoneId::label
    pub labels: Volume,
}

/// Where a ball lies with respect to a layered solid.
enum Zone {
    Outside,
    Cortex,
    Cancellous,
    Mixed,
}

/// The zone of the ball of radius `r` (mm) about `p` (A frame): one distance sample decides.
fn zone(shape: &Shape, cortex: Option<&Cortex>, p: DVec3, r: f64) -> Zone {
    let d = shape.distance(p);
    if d > r {
        return Zone::Outside;
    }
    if d >= -r {
        return Zone::Mixed;
    }
    // The cortex thickness itself varies slowly along the bone; 5 % keeps the bound safe.
    match cortex.map(|c| d + c.thickness(p)) {
        None => Zone::Cortex,
        Some(inner) if inner > r * 1.05 => Zone::Cortex,
        Some(inner) if inner < -r * 1.05 => Zone::Cancellous,
        Some(_) => Zone::Mixed,
    }
}

/// Linear partial-volume ramp across a surface for a sample spacing `h`: 1 inside, 0
/// outside, 0.5 on the surface.
fn ramp(d: f64, h: f64) -> f64 {
    (0.5 - d / h).clamp(0.0, 1.0)
}

/// Offsets (mm) of `sub` sub-samples per axis spread evenly over a voxel of size `size`.
fn sub_offsets(size: DVec3, sub: [usize; 3]) -> Vec<DVec3> {
    let axis = |a: usize| -> Vec<f64> {
        (0..sub[a])
            .map(|s| ((s as f64 + 0.5) / sub[a] as f64 - 0.5) * size[a])
            .collect()
    };
    let (xs, ys, zs) = (axis(0), axis(1), axis(2));
    let mut out = Vec::with_capacity(xs.len() * ys.len() * zs.len());
    for z in &zs {
        for y in &ys {
            for x in &xs {
                out.push(DVec3::new(*x, *y, *z));
            }
        }
    }
    out
}

/// How a voxel is sampled: its size and the sub-sample offsets with their ramp width.
struct Sampler {
    half_diag: f64,
    offsets: Vec<DVec3>,
    ramp_mm: f64,
}

impl Sampler {
    fn new(size: DVec3, sub: [usize; 3]) -> Self {
        let sub_size = size / DVec3::new(sub[0] as f64, sub[1] as f64, sub[2] as f64);
        Self {
            half_diag: size.length() * 0.5,
            offsets: sub_offsets(size, sub),
            ramp_mm: sub_size.max_element(),
        }
    }

    /// Fractions of the voxel about `p` (A frame) inside the solid (`region`) and inside
    /// its core (cancellous part; 0 without a cortex).
    fn fractions(&self, shape: &Shape, cortex: Option<&Cortex>, p: DVec3) -> (f64, f64) {
        match zone(shape, cortex, p, self.half_diag + self.ramp_mm * 0.5) {
            Zone::Outside => (0.0, 0.0),
            Zone::Cortex => (1.0, 0.0),
            Zone::Cancellous => (1.0, 1.0),
            Zone::Mixed => {
                let (mut region, mut core) = (0.0, 0.0);
                for o in &self.offsets {
                    let q = p + *o;
                    let d = shape.distance(q);
                    region += ramp(d, self.ramp_mm);
                    if let Some(c) = cortex {
                        core += ramp(d + c.thickness(q), self.ramp_mm);
                    }
                }
                let n = self.offsets.len() as f64;
                (region / n, core / n)
            }
        }
    }
}

/// Bone material fraction of a bone voxel from its region and core fractions.
fn bone_material(region: f64, core: f64) -> f64 {
    region - (1.0 - CANCELLOUS_BONE_FRACTION) * core
}

/// Fraction of the voxel of size `size` about `p` taken by the beads centred at `beads`
/// (same frame, mm).
fn steel_fraction(beads: &[DVec3], p: DVec3, size: DVec3, offsets: &[DVec3]) -> f64 {
    let reach = BEAD_RADIUS_MM + size.length() * 0.5;
    let h = size.max_element() / STEEL_SUB as f64;
    beads
        .iter()
        .filter(|c| (p - **c).length() < reach)
        .map(|c| {
            offsets
                .iter()
                .map(|o| ramp((p + *o - *c).length() - BEAD_RADIUS_MM, h))
                .sum::<f64>()
                / offsets.len() as f64
        })
        .sum::<f64>()
        .min(1.0)
}

/// One tile of a slice: its voxel ranges along x (`i0..i1`) and y (`j0..j1`).
struct Tile {
    i0: usize,
    i1: usize,
    j0: usize,
    j1: usize,
}

/// The tiles of one slice of a grid of `dims` voxels.
fn tiles(dims: [usize; 3]) -> Vec<Tile> {
    let mut out = Vec::new();
    for j0 in (0..dims[1]).step_by(TILE) {
        for i0 in (0..dims[0]).step_by(TILE) {
            out.push(Tile {
                i0,
                i1: (i0 + TILE).min(dims[0]),
                j0,
                j1: (j0 + TILE).min(dims[1]),
            });
        }
    }
    out
}

/// Centre (CT) and half-diagonal (mm) of a tile of slice `k`.
fn tile_ball(grid: &Grid, t: &Tile, k: usize) -> (DVec3, f64) {
    let lo = grid.point(t.i0, t.j0, k);
    let hi = grid.point(t.i1 - 1, t.j1 - 1, k);
    let r = ((hi - lo) + grid.spacing).length() * 0.5;
    ((lo + hi) * 0.5, r)
}

/// Fills `out` (one slice, x fastest) tile by tile: `uniform(tile_centre_a, radius)` may
/// return a value for the whole tile, else `voxel(p_a)` is called for each voxel centre.
fn fill_slice<T: Copy>(
    grid: &Grid,
    a_to_ct: DVec3,
    k: usize,
    out: &mut [T],
    uniform: impl Fn(DVec3, f64) -> Option<T>,
    voxel: impl Fn(DVec3) -> T,
) {
    let nx = grid.dims[0];
    for t in tiles(grid.dims) {
        let (c, r) = tile_ball(grid, &t, k);
        let whole = uniform(c - a_to_ct, r);
        for j in t.j0..t.j1 {
            for i in t.i0..t.i1 {
                out[i + nx * j] = match whole {
                    Some(v) => v,
                    None => voxel(grid.point(i, j, k) - a_to_ct),
                };
            }
        }
    }
}

/// Runs `slice(k, out)` over all z slices of `grid` in parallel, reporting the fraction done
/// after each batch of slices.
fn for_slices<T: Send + Copy + Default>(
    grid: &Grid,
    progress: &mut dyn FnMut(f32),
    slice: impl Fn(usize, &mut [T]) + Sync,
) -> Vec<T> {
    let plane = grid.dims[0] * grid.dims[1];
    let nz = grid.dims[2];
    let mut data = vec![T::default(); grid.len()];
    let batch = 16;
    for (b, chunk) in data.chunks_mut(plane * batch).enumerate() {
        chunk
            .par_chunks_mut(plane)
            .enumerate()
            .for_each(|(n, out)| slice(b * batch + n, out));
        progress(((b + 1) * batch).min(nz) as f32 / nz as f32);
    }
    data
}

/// Sub-samples per axis of a CT voxel: about 0.35 mm apart, so thin cortex is averaged, not
/// missed.
fn ct_subsamples(spacing: DVec3) -> [usize; 3] {
    let s = (spacing / 0.35).ceil();
    [s.x as usize, s.y as usize, s.z as usize].map(|n| n.max(1))
}

/// Region and core fractions of each bone over a tile (A frame): `None` when any bone is
/// mixed there.
fn bones_uniform(bones: &[BoneSpec; 3], c: DVec3, r: f64) -> Option<[(f64, f64); 3]> {
    let mut out = [(0.0, 0.0); 3];
    for (o, b) in out.iter_mut().zip(bones) {
        if b.far_from(c, r) {
            continue;
        }
        *o = match zone(&b.shape, Some(&b.cortex), c, r) {
            Zone::Outside => (0.0, 0.0),
            Zone::Cortex => (1.0, 0.0),
            Zone::Cancellous => (1.0, 1.0),
            Zone::Mixed => return None,
        };
    }
    Some(out)
}

/// CT value and label of one voxel from its material fractions.
fn ct_voxel(envelope: f64, bones: &[(f64, f64); 3], steel: f64) -> (f32, f32) {
    let mut label = 0;
    let mut best = 0.5;
    let mut bone = 0.0;
    for (n, &(region, core)) in bones.iter().enumerate() {
        bone += bone_material(region, core);
        if region >= best {
            best = region;
            label = n + 1;
        }
    }
    // Steel displaces whatever it sits in; bone material cannot exceed the voxel.
    let bone = (bone * (1.0 - steel)).min(1.0);
    let soft = (envelope - bone - steel).max(0.0);
    let air = 1.0 - envelope.max(bone + steel).min(1.0);
    let hu = air * HU_AIR + soft * HU_SOFT + bone * HU_CORTICAL + steel * HU_STEEL;
    (hu as f32, label as f32)
}

/// Parameters of the CT's imperfections.
#[derive(Debug, Clone, Copy)]
pub struct CtNoise {
    /// Gaussian blur standard deviation (mm) in-plane and along z.
    pub blur_mm: [f64; 2],
    /// Standard deviation of the additive noise (HU).
    pub noise_hu: f64,
    /// Peak (HU) and width (mm, standard deviation) of the bloom around each bead.
    pub bloom: (f64, f64),
}

impl Default for CtNoise {
    fn default() -> Self {
        Self {
            blur_mm: [0.3, 0.45],
            noise_hu: 10.0,
            bloom: (1500.0, 1.1),
        }
    }
}

/// Voxelises the phantom into a CT of voxel size `spacing` (mm) and its labels. The grid
/// covers the soft tissue with a 4 mm air margin. `progress` gets the fraction done.
pub fn voxelize_ct(
    phantom: &Phantom,
    spacing: DVec3,
    noise: &CtNoise,
    seed: u64,
    progress: &mut dyn FnMut(f32),
) -> Result<CtVolumes, VolumeSizeError> {
    let [lo, hi] = phantom.envelope.bounds();
    let grid = Grid::covering(
        lo + phantom.a_to_ct - 4.0,
        hi + phantom.a_to_ct + 4.0,
        spacing,
    );
    crate::model::volume::checked_voxel_count(grid.dims)?;
    let sampler = Sampler::new(spacing, ct_subsamples(spacing));
    let steel_offsets = sub_offsets(spacing, [STEEL_SUB; 3]);
    let beads_a: Vec<DVec3> = phantom
        .beads
        .iter()
        .map(|b| b.centre_ct - phantom.a_to_ct)
        .collect();
    let bones = &phantom.bones;
    let voxels: Vec<(f32, f32)> = for_slices(&grid, progress, |k, out| {
        fill_slice(
            &grid,
            phantom.a_to_ct,
            k,
            out,
            |c, r| {
                let near_bead = beads_a.iter().any(|b| (c - *b).length() < r + 2.0);
                let env = match zone(&phantom.envelope, None, c, r) {
                    Zone::Outside => 0.0,
                    Zone::Mixed => return None,
                    _ => 1.0,
                };
                let b = bones_uniform(bones, c, r)?;
                (!near_bead).then(|| ct_voxel(env, &b, 0.0))
            },
            |p| {
                let (env, _) = sampler.fractions(&phantom.envelope, None, p);
                let b = bones.each_ref().map(|b| {
                    if b.far_from(p, sampler.half_diag) {
                        (0.0, 0.0)
                    } else {
                        sampler.fractions(&b.shape, Some(&b.cortex), p)
                    }
                });
                ct_voxel(
                    env,
                    &b,
                    steel_fraction(&beads_a, p, spacing, &steel_offsets),
                )
            },
        )
    });
    let mut hu: Vec<f32> = voxels.iter().map(|v| v.0).collect();
    let labels: Vec<f32> = voxels.iter().map(|v| v.1).collect();
    drop(voxels);
    let sigma_vox = |mm: f64, s: f64| mm / s;
    gaussian_blur(
        &mut hu,
        grid.dims,
        [
            sigma_vox(noise.blur_mm[0], spacing.x),
            sigma_vox(noise.blur_mm[0], spacing.y),
            sigma_vox(noise.blur_mm[1], spacing.z),
        ],
    );
    add_bloom(&mut hu, &grid, phantom, noise.bloom);
    let plane = grid.dims[0] * grid.dims[1];
    hu.par_chunks_mut(plane).enumerate().for_each(|(k, s)| {
        let mut rng = Rng::derive(seed, k as u64);
        for v in s {
            let noisy = f64::from(*v) + noise.noise_hu * rng.normal();
            *v = noisy.round().clamp(-1024.0, 32767.0) as f32;
        }
    });
    let ct = Volume::axis_aligned(grid.dims, spacing, grid.origin, hu)?;
    let labels = Volume::axis_aligned(grid.dims, spacing, grid.origin, labels)?;
    Ok(CtVolumes { ct, labels })
}

/// Adds the scanner's metal bloom: a Gaussian halo of `(peak HU, sigma mm)` about each bead.
fn add_bloom(hu: &mut [f32], grid: &Grid, phantom: &Phantom, (peak, sigma): (f64, f64)) {
    let reach = 4.0 * sigma;
    let [nx, ny, nz] = grid.dims;
    for bead in &phantom.beads {
        let lo = ((bead.centre_ct - reach - grid.origin) / grid.spacing).floor();
        let hi = ((bead.centre_ct + reach - grid.origin) / grid.spacing).ceil();
        let range = |a: usize, n: usize| {
            let l = lo[a].max(0.0) as usize;
            let h = (hi[a].max(0.0) as usize).min(n.saturating_sub(1));
            l..=h
        };
        for k in range(2, nz) {
            for j in range(1, ny) {
                for i in range(0, nx) {
                    let r2 = (grid.point(i, j, k) - bead.centre_ct).length_squared();
                    hu[i + nx * (j + ny * k)] +=
                        (peak * (-r2 / (2.0 * sigma * sigma)).exp()) as f32;
                }
            }
        }
    }
}

/// The bone material density of `bone` on a grid of voxel size `spacing_mm` (CT frame)
/// covering the bone with a one-voxel margin; the bone's own beads are carved out.
pub fn bone_density_grid(phantom: &Phantom, bone: &BoneSpec, spacing_mm: f64) -> DensityGrid {
    let spacing = DVec3::splat(spacing_mm);
    let [lo, hi] = bone.shape.bounds();
    let grid = Grid::covering(
        lo + phantom.a_to_ct - spacing_mm,
        hi + phantom.a_to_ct + spacing_mm,
        spacing,
    );
    let sampler = Sampler::new(spacing, [1, 1, 1]);
    let steel_offsets = sub_offsets(spacing, [STEEL_SUB; 3]);
    let beads_a: Vec<DVec3> = phantom
        .beads
        .iter()
        .filter(|b| b.bone == bone.id)
        .map(|b| b.centre_ct - phantom.a_to_ct)
        .collect();
    let encode = |material: f64| (material * 255.0).round().clamp(0.0, 255.0) as u8;
    let data = for_slices(&grid, &mut |_| {}, |k, out| {
        fill_slice(
            &grid,
            phantom.a_to_ct,
            k,
            out,
            |c, r| {
                if beads_a.iter().any(|b| (c - *b).length() < r + 2.0) {
                    return None;
                }
                match zone(&bone.shape, Some(&bone.cortex), c, r) {
                    Zone::Outside => Some(0),
                    Zone::Cortex => Some(255),
                    Zone::Cancellous => Some(encode(CANCELLOUS_BONE_FRACTION)),
                    Zone::Mixed => None,
                }
            },
            |p| {
                let (region, core) = sampler.fractions(&bone.shape, Some(&bone.cortex), p);
                let steel = steel_fraction(&beads_a, p, spacing, &steel_offsets);
                encode(bone_material(region, core) * (1.0 - steel))
            },
        )
    });
    DensityGrid::new(grid, data)
}

/// The envelope's signed distance on a grid of voxel size `spacing_mm` (CT frame) with a
/// two-voxel margin. Tiles far from the skin store a bound of the right sign; samples either
/// side of the skin are exact, which is all the simulator's crossing search needs.
pub fn envelope_distance_grid(phantom: &Phantom, spacing_mm: f64) -> DistanceGrid {
    let spacing = DVec3::splat(spacing_mm);
    let [lo, hi] = phantom.envelope.bounds();
    let margin = 2.0 * spacing_mm;
    let grid = Grid::covering(
        lo + phantom.a_to_ct - margin,
        hi + phantom.a_to_ct + margin,
        spacing,
    );
    let env = &phantom.envelope;
    let data = for_slices(&grid, &mut |_| {}, |k, out| {
        fill_slice(
            &grid,
            phantom.a_to_ct,
            k,
            out,
            |c, r| {
                let d = env.distance(c);
                (d.abs() > r + spacing_mm).then(|| (d - d.signum() * r) as f32)
            },
            |p| env.distance(p) as f32,
        )
    });
    DistanceGrid { grid, data }
}

#[cfg(test)]
mod tests {
    use std::sync::OnceLock;

    use super::*;
    use crate::phantom::anatomy::BoneId;

    /// The phantom and its 1 mm CT, built once for all tests.
    fn ct() -> &'static (Phantom, CtVolumes) {
        static CT: OnceLock<(Phantom, CtVolumes)> = OnceLock::new();
        CT.get_or_init(|| {
            let p = Phantom::new();
            let ct =
                voxelize_ct(&p, DVec3::ONE, &CtNoise::default(), 3, &mut |_| {}).expect("CT fits");
            (p, ct)
        })
    }

    /// Monte-Carlo volume (mm^3) of a shape inside its bounds.
    fn monte_carlo_volume(shape: &Shape, samples: usize) -> f64 {
        let [lo, hi] = shape.bounds();
        let mut rng = Rng::new(11);
        let inside = (0..samples)
            .filter(|_| {
                let u = DVec3::new(rng.uniform(), rng.uniform(), rng.uniform());
                shape.distance(lo + (hi - lo) * u) < 0.0
            })
            .count();
        (hi - lo).element_product() * inside as f64 / samples as f64
    }

    #[test]
    fn labelled_volume_matches_the_analytic_volume() {
        let (p, ct) = ct();
        let voxel = ct.labels.spacing.element_product();
        for id in BoneId::ALL {
            let n = ct
                .labels
                .data
                .iter()
                .filter(|&&l| l == f32::from(id.label()))
                .count();
            let labelled = n as f64 * voxel;
            let exact = monte_carlo_volume(&p.bone(id).shape, 400_000);
            let err = (labelled - exact).abs() / exact;
            assert!(
                err < 0.03,
                "{id:?}: labels {labelled:.0} vs {exact:.0} mm^3"
            );
        }
    }

    #[test]
    fn ct_numbers_are_those_of_the_materials() {
        let (p, ct) = ct();
        let at = |x_ct: DVec3| {
            let ijk = ct.ct.voxel_index(x_ct).round();
            ct.ct.get(ijk.x as usize, ijk.y as usize, ijk.z as usize)
        };
        let [lo, _] = ct.ct.bbox_ct();
        assert!((at(lo + 1.0) - HU_AIR as f32).abs() < 50.0, "air");
        // Deep in the forearm's soft tissue, between radius and ulna at mid-shaft.
        let soft = DVec3::new(-5.0, 0.0, -120.0) + p.a_to_ct;
        assert!(at(soft).abs() < 50.0, "soft tissue {}", at(soft));
        // The radial shaft's cortex, just under the surface.
        let shaft = p
            .bone(BoneId::Radius)
            .shape
            .project_to_surface(DVec3::new(-26.0, -1.5, -130.0))
            + DVec3::new(1.2, 0.0, 0.0)
            + p.a_to_ct;
        assert!(
            (at(shaft) - HU_CORTICAL as f32).abs() < 80.0,
            "cortex {}",
            at(shaft)
        );
        let max = ct.ct.value_range().expect("values").1;
        assert!(max > 5_000.0, "beads must stand out: max {max}");
    }

    #[test]
    fn bead_centroids_in_the_ct_match_their_centres() {
        let (p, ct) = ct();
        let v = &ct.ct;
        for b in &p.beads {
            let c = v.voxel_index(b.centre_ct).round();
            let (mut sum, mut w) = (DVec3::ZERO, 0.0);
            for dk in -3i64..=3 {
                for dj in -3i64..=3 {
                    for di in -3i64..=3 {
                        let ijk = c + DVec3::new(di as f64, dj as f64, dk as f64);
                        let hu = f64::from(v.get(ijk.x as usize, ijk.y as usize, ijk.z as usize));
                        let weight = (hu - 2000.0).max(0.0);
                        sum += v.ct_point(ijk) * weight;
                        w += weight;
                    }
                }
            }
            let err = (sum / w - b.centre_ct) / v.spacing;
            assert!(err.abs().max_element() < 0.15, "{}: {err} voxels", b.name);
        }
    }

    #[test]
    fn fine_grids_hold_the_bones_and_the_skin() {
        let p = Phantom::new();
        let g = bone_density_grid(&p, p.bone(BoneId::Ulna), 0.5);
        let voxel = g.grid.spacing.element_product();
        let volume: f64 = g.data.iter().map(|&v| f64::from(v) / 255.0).sum::<f64>() * voxel;
        // Bone material: the shell in full, the cancellous core at half density.
        assert!(volume > 20_000.0 && volume < 43_000.0, "{volume}");
        assert!(g.data.contains(&255) && g.data.contains(&128));
        let e = envelope_distance_grid(&p, 2.0);
        let [nx, ny, nz] = e.grid.dims;
        let mid = e.data[nx / 2 + nx * (ny / 2 + ny * (nz / 2))];
        assert!(e.data[0] > 0.0 && mid < -5.0, "{} {mid}", e.data[0]);
        // Near the skin the stored values are the exact distances.
        let mut near = 0;
        for (n, &d) in e.data.iter().enumerate().step_by(7) {
            if d.abs() < 2.0 {
                let x = e.grid.point(n % nx, (n / nx) % ny, n / (nx * ny)) - p.a_to_ct;
                assert!((f64::from(d) - p.envelope.distance(x)).abs() < 1e-4);
                near += 1;
            }
        }
        assert!(near > 100, "{near}");
    }
}
