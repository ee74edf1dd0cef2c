//! Sampling a bone model's attenuation for the CPU renderer: trilinear, clamped to the edge
//! voxels ([`Sampler`]), and bilinear on the voxel planes normal to one axis ([`Planes`]),
//! which both the brick walk of [`super::cpu`] and the plane march of [`super::march`] sum.

use glam::DVec3;

use super::BoneModel;

/// Trilinear sampling of the model's attenuation, clamped to the edge voxels.
pub(super) struct Sampler<'a> {
    data: &'a [f32],
    /// Upper corner of the volume's box in index coordinates, `dims - 0.5` (the lower is
    /// -0.5): what [`super::clip_to_box`] clips to.
    pub(super) box_hi: DVec3,
    /// Offset of one voxel along x, y and z in `data`.
    strides: [usize; 3],
    /// Largest index coordinate, `dims - 1`, as f32.
    hi: [f32; 3],
    /// Largest lower corner of a trilinear cell, `dims - 2`.
    cell_max: [usize; 3],
}

impl<'a> Sampler<'a> {
    /// A sampler over `model`'s volume (its dims are at least 2 per axis by construction).
    pub(super) fn new(model: &'a BoneModel) -> Self {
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
    pub(super) fn sample(&self, x: f32, y: f32, z: f32) -> f32 {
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
    pub(super) fn planes(&self, axis: usize) -> Planes<'a> {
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
    pub(super) fn sample(&self, m: i64, u: f32, v: f32) -> f32 {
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
    /// every axis ([`super::occupancy::Brick::Interior`]), where the clamps would change nothing.
    #[inline(always)]
    pub(super) fn sample_inside(&self, m: usize, u: f32, v: f32) -> f32 {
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
