//! Empty-space skipping: a coarse grid of voxel bricks saying where a bone model's trilinear
//! samples can be non-zero, its bounding box, one box per slab of bricks across the long axis
//! (the footprint's and the plane march's, `march.rs`), and the walk of a ray through the
//! bricks (Amanatides-Woo 3D DDA) that the CPU renderer uses for models whose faces are not
//! clear.
//!
//! Brick `b` (per axis) holds the sample positions `x` in voxel index space with
//! `floor(x / BRICK) = b`, the first and last bricks extended to the sub-volume's faces. It is
//! occupied when any voxel in `[b BRICK - 1, (b + 1) BRICK + 1]` (per axis) is non-zero: one
//! voxel more on each side than a trilinear sample inside the brick reads. That margin absorbs
//! the difference between the f64 ray setup that decides the brick and the f32 position that is
//! sampled, and the clamping at the faces, so a sample outside the occupied bricks is exactly
//! zero and skipping it leaves the f32 sum bit-identical.

use glam::DVec3;

use super::{IndexRay, clip_to_slabs};

/// Brick edge (voxels): about 8 samples (one per voxel plane) per brick crossed, which keeps
/// the walk's cost per brick small against the samples it saves (tracking the demo is 15 %
/// faster than with bricks of 4).
const BRICK: usize = 8;

/// What a ray sampling inside a brick has to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Brick {
    /// Every sample in it is exactly zero: skip it.
    Empty,
    /// Occupied, near a face of the sub-volume: samples need the clamp to the edge voxels.
    Border,
    /// Occupied, and the clamp cannot change a sample in it: at least one voxel inside every
    /// face.
    Interior,
}

/// The brick grid of one bone model.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Occupancy {
    /// Bricks per axis, `ceil(dims / BRICK)`.
    counts: [usize; 3],
    /// One entry per brick, x fastest.
    bricks: Vec<Brick>,
    /// Box `[lo, hi]` (voxel index coordinates) holding every occupied brick's positions;
    /// `None` when no brick is occupied.
    bounds: Option<(DVec3, DVec3)>,
    /// The axis with the most bricks (a bone's long axis, mostly).
    long: usize,
    /// Per slab of bricks across `long`, a box (as `bounds`) outside which every sample of the
    /// slab's positions is exactly zero (an empty box, `lo > hi`, where all are): the slab's
    /// positions along `long`, across it just beyond the non-zero voxels. Far less empty
    /// space than `bounds` where a bone lies askew, and less than its bricks.
    slabs: Vec<(DVec3, DVec3)>,
    /// Every voxel within two of a face of the sub-volume is zero, so a trilinear sample
    /// within one voxel of a face (the clipped end slabs of every ray) is exactly zero.
    faces_clear: bool,
}

impl Occupancy {
    /// The occupancy of a `dims` volume (at least 1 voxel per axis) holding `data` (x fastest).
    pub fn new(dims: [usize; 3], data: &[f32]) -> Self {
        let counts = dims.map(|d| d.div_ceil(BRICK));
        let mut occupied = vec![false; counts.iter().product()];
        // The bricks whose dilated voxel range `[b BRICK - 1, (b + 1) BRICK + 1]` holds voxel `i`.
        let range =
            |i: usize, count: usize| i.saturating_sub(2) / BRICK..=((i + 1) / BRICK).min(count - 1);
        // Whether every non-zero voxel lies at least two from each face.
        let near_face = |i: usize, a: usize| i < 2 || i + 2 >= dims[a];
        let mut faces_clear = true;
        // Per brick slab across the axis with the most bricks (a bone's long axis, mostly),
        // the voxel index box of the non-zero voxels that its samples can read (those in the
        // slab's dilated range along that axis).
        let long = (0..3).max_by_key(|&a| counts[a]).unwrap_or(2);
        let mut slab_lo = vec![[usize::MAX; 3]; counts[long]];
        let mut slab_hi = vec![[0usize; 3]; counts[long]];
        for (n, _) in data.iter().enumerate().filter(|(_, v)| **v != 0.0) {
            let ijk = [
                n % dims[0],
                (n / dims[0]) % dims[1],
                n / (dims[0] * dims[1]),
            ];
            faces_clear &= !(0..3).any(|a| near_face(ijk[a], a));
            for b in range(ijk[long], counts[long]) {
                for a in 0..3 {
                    slab_lo[b][a] = slab_lo[b][a].min(ijk[a]);
                    slab_hi[b][a] = slab_hi[b][a].max(ijk[a]);
                }
            }
            for bz in range(ijk[2], counts[2]) {
                for by in range(ijk[1], counts[1]) {
                    for bx in range(ijk[0], counts[0]) {
                        occupied[bx + counts[0] * (by + counts[1] * bz)] = true;
                    }
                }
            }
        }
        // A brick whose positions stay in [1, dims - 2] (plus rounding) never reaches the clamp.
        let inside = |b: usize, a: usize| b >= 1 && (b + 1) * BRICK + 2 <= dims[a];
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        let mut bricks = Vec::with_capacity(occupied.len());
        for (n, &occ) in occupied.iter().enumerate() {
            let b = [
                n % counts[0],
                (n / counts[0]) % counts[1],
                n / (counts[0] * counts[1]),
            ];
            bricks.push(if !occ {
                Brick::Empty
            } else if (0..3).all(|a| inside(b[a], a)) {
                Brick::Interior
            } else {
                Brick::Border
            });
            if occ {
                for a in 0..3 {
                    lo[a] = lo[a].min(b[a]);
                    hi[a] = hi[a].max(b[a]);
                }
            }
        }
        // The box (index coordinates) of the sample positions of bricks `lo..=hi`.
        let span_box = |lo: [usize; 3], hi: [usize; 3]| {
            let face = |a: usize, b: usize, low: bool| match (low, b) {
                (true, 0) => -0.5,
                (true, b) => (b * BRICK) as f64,
                (false, b) if b + 1 == counts[a] => dims[a] as f64 - 0.5,
                (false, b) => ((b + 1) * BRICK) as f64,
            };
            (
                DVec3::from_array(std::array::from_fn(|a| face(a, lo[a], true))),
                DVec3::from_array(std::array::from_fn(|a| face(a, hi[a], false))),
            )
        };
        // With clear faces every sample within one voxel of a face is zero, so the box can
        // stop half a voxel inside the outer voxel centres, where no sample is clamped.
        let bounds = (lo[0] != usize::MAX)
            .then(|| span_box(lo, hi))
            .map(|(lo, hi)| {
                if faces_clear {
                    (
                        lo.max(DVec3::splat(0.5)),
                        hi.min(DVec3::from_array(dims.map(|d| d as f64 - 1.5))),
                    )
                } else {
                    (lo, hi)
                }
            })
            .filter(|(lo, hi)| lo.cmple(*hi).all());
        // A trilinear sample is non-zero only within one voxel of a non-zero voxel (per axis):
        // the slab's box is its positions along the long axis and, across it, the voxels'
        // box grown by one voxel and a rounding margin (the f32 positions sampled are within
        // far less of the f64 rays the footprint is found for).
        let slabs = (0..counts[long])
            .map(|b| {
                if slab_lo[b][0] == usize::MAX {
                    return (DVec3::INFINITY, DVec3::NEG_INFINITY);
                }
                let (mut lo, mut hi) = span_box([b; 3], [b; 3]);
                for a in (0..3).filter(|&a| a != long) {
                    lo[a] = (slab_lo[b][a] as f64 - 1.001).max(-0.5);
                    hi[a] = (slab_hi[b][a] as f64 + 1.001).min(dims[a] as f64 - 0.5);
                }
                (lo, hi)
            })
            .collect();
        Self {
            counts,
            bricks,
            bounds,
            long,
            slabs,
            faces_clear,
        }
    }

    /// An occupancy that skips nothing and clamps every sample: the renderer without empty
    /// space skipping, the reference the skipping is checked against.
    #[cfg(test)]
    pub fn dense(dims: [usize; 3]) -> Self {
        let counts = dims.map(|d| d.div_ceil(BRICK));
        let hi = DVec3::from_array(dims.map(|d| d as f64 - 0.5));
        Self {
            counts,
            bricks: vec![Brick::Border; counts.iter().product()],
            bounds: Some((DVec3::splat(-0.5), hi)),
            long: 0,
            slabs: vec![(DVec3::splat(-0.5), hi); counts[0]],
            faces_clear: false,
        }
    }

    /// Fraction of bricks that are empty.
    #[cfg(test)]
    pub fn empty_fraction(&self) -> f64 {
        let empty = self.bricks.iter().filter(|&&b| b == Brick::Empty).count();
        empty as f64 / self.bricks.len() as f64
    }

    /// The box `[lo, hi]` (voxel index coordinates) holding every occupied brick's sample
    /// positions that can be non-zero: within half a voxel of the outer voxel centres where the
    /// faces are clear; `None` when all are empty.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        self.bounds
    }

    /// Per slab of bricks across [`Occupancy::long`], the box outside which its samples are
    /// zero (`lo > hi` where all are; see `slabs`).
    pub fn slabs(&self) -> &[(DVec3, DVec3)] {
        &self.slabs
    }

    /// The axis the slabs of [`Occupancy::slabs`] are cut across, and their edge (voxels).
    pub fn slab_axis(&self) -> (usize, usize) {
        (self.long, BRICK)
    }

    /// Whether every sample within one voxel of a face of the sub-volume is exactly zero.
    #[inline]
    pub fn faces_clear(&self) -> bool {
        self.faces_clear
    }

    /// The part `[ta, tb]` of `ray` that lies in the box of the occupied bricks; `None` when
    /// it misses.
    #[inline]
    pub fn clip(&self, ray: &IndexRay) -> Option<(f64, f64)> {
        let (lo, hi) = self.bounds?;
        clip_to_slabs(ray, lo, hi)
    }

    /// The brick holding sample position `p` (voxel index coordinates; positions past the
    /// faces belong to the first and last bricks).
    #[inline]
    pub fn brick_at(&self, p: DVec3) -> Brick {
        // Spelled out: `[0, 1, 2].map(..)` is left as a call to `try_map` (5 % of tracking).
        self.brick([
            self.cell_along(0, p.x),
            self.cell_along(1, p.y),
            self.cell_along(2, p.z),
        ])
    }

    /// The brick index along axis `a` holding index coordinate `x` (clamped to the bricks).
    #[inline]
    fn cell_along(&self, a: usize, x: f64) -> usize {
        // `floor(x / BRICK)` clamped below at 0: the cast truncates, which is the floor for
        // x >= 0, and saturates x < 0 (and NaN) to 0. Dividing by a power of two is exact.
        ((x * (1.0 / BRICK as f64)) as usize).min(self.counts[a] - 1)
    }

    /// The brick at brick indices `cell`.
    #[inline]
    fn brick(&self, cell: [usize; 3]) -> Brick {
        self.bricks[cell[0] + self.counts[0] * (cell[1] + self.counts[1] * cell[2])]
    }

    /// Walks `ray` through the bricks from `ta` to `tb` (a part of [`Occupancy::clip`] inside
    /// the sub-volume's box), calling `visit(t_exit, brick)` for each brick in order, where
    /// `t_exit` is where the ray leaves it (`tb` for the last).
    #[inline]
    pub fn walk(&self, ray: &IndexRay, ta: f64, tb: f64, mut visit: impl FnMut(f64, Brick)) {
        let size = BRICK as f64;
        let entry = ray.at(ta);
        let mut cell = [0usize; 3];
        // The ray parameter of the next brick boundary per axis, and its step from one
        // boundary to the next; none past the first and last bricks (they extend to the
        // faces), so `last` is the brick where an axis stops.
        let mut t_next = [f64::INFINITY; 3];
        let mut t_delta = [0.0f64; 3];
        let mut last = [0usize; 3];
        for a in 0..3 {
            let (o, d, inv) = (ray.origin[a], ray.dir[a], ray.inv[a]);
            cell[a] = self.cell_along(a, entry[a]);
            last[a] = cell[a];
            if d > 1e-12 {
                last[a] = self.counts[a] - 1;
                t_delta[a] = size * inv;
                if cell[a] < last[a] {
                    t_next[a] = ((cell[a] + 1) as f64 * size - o) * inv;
                }
            } else if d < -1e-12 {
                last[a] = 0;
                t_delta[a] = -size * inv;
                if cell[a] > 0 {
                    t_next[a] = (cell[a] as f64 * size - o) * inv;
                }
            }
        }
        // Each step moves one axis one brick towards its last, so this ends after at most the
        // sum of the brick counts.
        loop {
            let a = if t_next[0] <= t_next[1] && t_next[0] <= t_next[2] {
                0
            } else if t_next[1] <= t_next[2] {
                1
            } else {
                2
            };
            let brick = self.brick(cell);
            if t_next[a] >= tb {
                visit(tb, brick);
                return;
            }
            visit(t_next[a], brick);
            cell[a] = if ray.dir[a] > 0.0 {
                cell[a] + 1
            } else {
                cell[a] - 1
            };
            t_next[a] = if cell[a] == last[a] {
                f64::INFINITY
            } else {
                t_next[a] + t_delta[a]
            };
        }
    }

    /// Walks `ray` like [`Occupancy::walk`], calling `visit(t_entry, t_exit, brick)` once for
    /// each run of consecutive bricks of one kind, other than [`Brick::Empty`]: the samples of
    /// a run are taken alike, so they need not be split brick by brick, and empty runs need no
    /// call at all.
    #[inline]
    pub fn walk_runs(
        &self,
        ray: &IndexRay,
        ta: f64,
        tb: f64,
        mut visit: impl FnMut(f64, f64, Brick),
    ) {
        let (mut run_entry, mut run) = (ta, Brick::Empty);
        let mut entry = ta;
        self.walk(ray, ta, tb, |exit, brick| {
            if brick != run {
                if run != Brick::Empty {
                    visit(run_entry, entry, run);
                }
                (run_entry, run) = (entry, brick);
            }
            entry = exit;
        });
        if run != Brick::Empty {
            visit(run_entry, tb, run);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sparse volume of 3 x 3 x 2 bricks (the first two axes' last bricks partial) with
    /// non-zero voxels at faces, edges and inside.
    fn sparse() -> ([usize; 3], Vec<f32>) {
        const B: usize = BRICK;
        let dims = [3 * B + 1, 3 * B, 2 * B + 2];
        let mut data = vec![0.0f32; dims.iter().product()];
        for (i, j, k) in [
            (0, 0, 0),
            (3 * B, B, B),
            (B, 3 * B - 1, 1),
            (1, 1, 2 * B + 1),
            (B + 2, B + 2, B + 2),
            (2 * B + 2, B + 2, B + 2),
        ] {
            data[i + dims[0] * (j + dims[1] * k)] = 1.0;
        }
        (dims, data)
    }

    #[test]
    fn a_brick_is_occupied_iff_a_voxel_of_its_dilated_range_is_non_zero() {
        let (dims, data) = sparse();
        let occ = Occupancy::new(dims, &data);
        let counts = dims.map(|d| d.div_ceil(BRICK));
        assert_eq!(occ.counts, counts);
        for (n, &brick) in occ.bricks.iter().enumerate() {
            let b = [
                n % counts[0],
                (n / counts[0]) % counts[1],
                n / (counts[0] * counts[1]),
            ];
            let ranges = std::array::from_fn::<_, 3, _>(|a| {
                let lo = (b[a] * BRICK).saturating_sub(1);
                lo..=((b[a] + 1) * BRICK + 1).min(dims[a] - 1)
            });
            let any = data.iter().enumerate().any(|(m, &v)| {
                let ijk = [
                    m % dims[0],
                    (m / dims[0]) % dims[1],
                    m / (dims[0] * dims[1]),
                ];
                v != 0.0 && (0..3).all(|a| ranges[a].contains(&ijk[a]))
            });
            assert_eq!(brick != Brick::Empty, any, "brick {b:?}");
        }
        // Brick (1, 1, 1) keeps two voxels from every face; brick (2, 1, 1) reaches the far x
        // face, so it needs the clamp.
        let at = |b: [usize; 3]| occ.bricks[b[0] + counts[0] * (b[1] + counts[1] * b[2])];
        assert_eq!(at([1, 1, 1]), Brick::Interior);
        assert_eq!(at([2, 1, 1]), Brick::Border);
        let (lo, hi) = occ.bounds.unwrap();
        assert_eq!(lo, DVec3::splat(-0.5));
        assert_eq!(hi, DVec3::from_array(dims.map(|d| d as f64 - 0.5)));
        let none = Occupancy::new(dims, &vec![0.0; data.len()]);
        assert!(none.bounds.is_none());
        assert_eq!(none.clip(&IndexRay::new(DVec3::ZERO, DVec3::X)), None);
    }

    #[test]
    fn with_clear_faces_the_box_keeps_half_a_voxel_inside_the_outer_voxel_centres() {
        const B: usize = BRICK;
        let dims = [3 * B + 1, 3 * B, 2 * B + 2];
        let mut data = vec![0.0f32; dims.iter().product()];
        // Non-zero voxels two from the faces, in the first and last bricks.
        for (i, j, k) in [(2, 2, 2), (3 * B - 2, 3 * B - 3, 2 * B - 1), (B, B, B)] {
            data[i + dims[0] * (j + dims[1] * k)] = 1.0;
        }
        let occ = Occupancy::new(dims, &data);
        assert!(occ.faces_clear);
        assert!(occ.bricks.contains(&Brick::Empty));
        let (lo, hi) = occ.bounds.unwrap();
        assert_eq!(lo, DVec3::splat(0.5));
        assert_eq!(hi, DVec3::from_array(dims.map(|d| d as f64 - 1.5)));
        // One voxel nearer a face: the faces are not clear, the box reaches the faces.
        data[1 + dims[0] * (2 + dims[1] * 2)] = 1.0;
        let near = Occupancy::new(dims, &data);
        assert!(!near.faces_clear);
        assert_eq!(near.bounds.unwrap().0, DVec3::splat(-0.5));
    }

    #[test]
    fn the_runs_join_the_walk_s_bricks_of_one_kind_and_leave_out_the_empty_ones() {
        let (dims, data) = sparse();
        let occ = Occupancy::new(dims, &data);
        let origin = DVec3::new(-5.0, 2.5, 1.5);
        let dir = DVec3::new(1.0, 0.45, 0.5).normalize();
        let ray = IndexRay::new(origin, dir);
        let (t0, t1) = occ.clip(&ray).unwrap();
        let mut bricks = Vec::new();
        let mut entry = t0;
        occ.walk(&ray, t0, t1, |exit, brick| {
            bricks.push((entry, exit, brick));
            entry = exit;
        });
        let mut runs = Vec::new();
        occ.walk_runs(&ray, t0, t1, |entry, exit, brick| {
            runs.push((entry, exit, brick))
        });
        // The walk's non-empty bricks, joined where one follows another of the same kind.
        let mut joined: Vec<(f64, f64, Brick)> = Vec::new();
        for &(a, b, kind) in bricks.iter().filter(|b| b.2 != Brick::Empty) {
            match joined.last_mut() {
                Some(last) if last.1 == a && last.2 == kind => last.1 = b,
                _ => joined.push((a, b, kind)),
            }
        }
        assert_eq!(runs, joined);
        let kinds = |k: Brick| bricks.iter().filter(|b| b.2 == k).count();
        assert!(kinds(Brick::Empty) > 0 && kinds(Brick::Border) > 0 && kinds(Brick::Interior) > 0);
        assert!(runs.len() < bricks.len());
    }

    #[test]
    fn the_slab_boxes_hold_every_position_where_a_sample_can_be_non_zero() {
        const B: usize = BRICK;
        let (dims, data) = sparse();
        let occ = Occupancy::new(dims, &data);
        // Every position within one voxel of a non-zero voxel (where a sample can be
        // non-zero) lies in the box of the slab holding it along the long axis (x here).
        let near = [-0.999, 0.0, 0.999];
        for (n, _) in data.iter().enumerate().filter(|(_, v)| **v != 0.0) {
            let v = [
                n % dims[0],
                (n / dims[0]) % dims[1],
                n / (dims[0] * dims[1]),
            ];
            for d in near
                .iter()
                .flat_map(|x| near.iter().flat_map(move |y| near.map(|z| [*x, *y, z])))
            {
                let p = DVec3::from_array(std::array::from_fn(|a| {
                    (v[a] as f64 + d[a]).clamp(-0.5, dims[a] as f64 - 0.5)
                }));
                let slab = occ.cell_along(0, p.x);
                let (lo, hi) = occ.slabs[slab];
                assert!(
                    p.cmpge(lo).all() && p.cmple(hi).all(),
                    "{p} outside {lo} {hi}"
                );
            }
        }
        // Tighter than the bricks: slab x = 1 reads the voxels with x in 7..=17, (B, 3B - 1, 1)
        // and (B + 2, B + 2, B + 2), so its box spans y 10..=23 and z 1..=10 grown by a
        // voxel (to the face at y), x its positions.
        assert_eq!(occ.slabs.len(), 4);
        assert_eq!(occ.slab_axis(), (0, BRICK));
        let x1 = (
            DVec3::new(BRICK as f64, (B + 2) as f64 - 1.001, 1.0 - 1.001),
            DVec3::new(
                2.0 * BRICK as f64,
                dims[1] as f64 - 0.5,
                (B + 2) as f64 + 1.001,
            ),
        );
        assert_eq!(occ.slabs[1], x1);
    }

    #[test]
    fn the_walk_visits_the_bricks_along_the_ray_in_order() {
        let dims = [30, 21, 17];
        let occ = Occupancy::dense(dims);
        let origin = DVec3::new(-20.0, 3.3, 40.0);
        let dir = DVec3::new(1.3, 0.37, -1.1).normalize();
        let ray = IndexRay::new(origin, dir);
        let (t0, t1) = occ.clip(&ray).unwrap();
        let mut visits = Vec::new();
        occ.walk(&ray, t0, t1, |t, _| visits.push(t));
        assert_eq!(*visits.last().unwrap(), t1);
        let mut t = t0;
        let mut seen = Vec::new();
        for &exit in &visits {
            assert!(exit > t, "exits increase: {exit} after {t}");
            // Consecutive intervals lie in face-adjacent bricks: no brick is jumped over.
            let mid = origin + dir * ((t + exit) / 2.0);
            seen.push(
                mid.to_array()
                    .map(|x| (x / BRICK as f64).floor().max(0.0) as usize),
            );
            t = exit;
        }
        for (a, b) in seen.iter().zip(&seen[1..]) {
            let moved: usize = (0..3).map(|i| a[i].abs_diff(b[i])).sum();
            assert_eq!(moved, 1, "one brick at a time: {a:?} -> {b:?}");
        }
        assert!(visits.len() >= 3);
    }
}
