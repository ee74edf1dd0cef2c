//! Beads in the CT: bright metal spheres found as connected components of voxels far above
//! bone, each given a sub-voxel centre and assigned to the bone whose label surrounds it.
//!
//! Centre: the centroid of `value - background` (negative parts dropped) over the component's
//! bounding box grown by two voxels, the background being the 90th percentile of that box's
//! outer shell: the brightest tissue beside the bead (bone, when the bead sits on it), so that
//! the bone on one side does not pull the centroid its way. Rim voxels below the threshold
//! still count, which is what makes the centre sub-voxel when the bead is only one or two
//! voxels across. Components wider than
//! [`CtBeadSettings::max_diameter_mm`] (implants, saturated cortex) are not beads.

use std::collections::BTreeMap;

use glam::DVec3;

use crate::model::{BoneLabels, Volume};

/// One bead found in the CT.
#[derive(Debug, Clone, PartialEq)]
pub struct CtBead {
    /// Sub-voxel centre in the CT frame (mm).
    pub centre_ct: DVec3,
    /// The bone it sits on (label name), when labels were given and one surrounds it.
    pub bone: Option<String>,
    /// Voxels above the threshold.
    pub voxels: usize,
    /// The largest CT value in the bead (the volume's units, HU for a CT).
    pub peak: f32,
    /// Radius of the bright region (mm): `sqrt(5/3)` times the weighted RMS distance from the
    /// centre (exact for a uniform ball; blur and partial volume make it a little larger).
    pub radius_mm: f64,
}

/// How to recognise beads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CtBeadSettings {
    /// Voxels above this value (the volume's units; HU for a CT) are metal.
    pub threshold: f32,
    /// Components whose bounding box is wider than this (mm) along any axis are rejected.
    pub max_diameter_mm: f64,
}

impl Default for CtBeadSettings {
    /// 2500 HU (well above cortical bone) and 4 mm (a 1.5 mm bead with blur and bloom).
    fn default() -> Self {
        Self {
            threshold: 2500.0,
            max_diameter_mm: 4.0,
        }
    }
}

/// Finds the beads in `ct` (CT frame, mm), assigning each to the most frequent non-zero label
/// within 2 mm of its surface when `labels` (on the same grid) are given. Sorted by position
/// in the volume (slice, row, column of the first voxel found).
pub fn find_ct_beads(
    ct: &Volume,
    labels: Option<&BoneLabels>,
    settings: &CtBeadSettings,
) -> Vec<CtBead> {
    let [nx, ny, _] = ct.dims;
    let labels = labels.filter(|l| l.matches_grid(ct));
    let names: BTreeMap<u16, &str> = labels
        .map(|l| l.bones.iter().map(|(n, &v)| (v, n.as_str())).collect())
        .unwrap_or_default();
    let mut seen = vec![false; ct.data.len()];
    let mut beads = Vec::new();
    for start in 0..ct.data.len() {
        if seen[start] || ct.data[start] <= settings.threshold {
            continue;
        }
        let component = flood(ct, &mut seen, start, settings.threshold);
        let ijk = |n: usize| [n % nx, (n / nx) % ny, n / (nx * ny)];
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        for &n in &component {
            let c = ijk(n);
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
        }
        let too_wide =
            (0..3).any(|a| (hi[a] - lo[a] + 1) as f64 * ct.spacing[a] > settings.max_diameter_mm);
        if too_wide {
            continue;
        }
        let grow = |a: usize| (lo[a].saturating_sub(2), (hi[a] + 2).min(ct.dims[a] - 1));
        let (bx, by, bz) = (grow(0), grow(1), grow(2));
        let window = || {
            (bz.0..=bz.1).flat_map(move |k| {
                (by.0..=by.1).flat_map(move |j| (bx.0..=bx.1).map(move |i| (i, j, k)))
            })
        };
        let mut shell: Vec<f32> = window()
            .filter(|&(i, j, k)| {
                i == bx.0 || i == bx.1 || j == by.0 || j == by.1 || k == bz.0 || k == bz.1
            })
            .map(|(i, j, k)| ct.get(i, j, k))
            .collect();
        let rank = shell.len() * 9 / 10;
        let background = *shell.select_nth_unstable_by(rank, f32::total_cmp).1;
        let point =
            |i: usize, j: usize, k: usize| ct.ct_point(DVec3::new(i as f64, j as f64, k as f64));
        let (mut sum, mut weight) = (DVec3::ZERO, 0.0);
        for (i, j, k) in window() {
            let w = f64::from((ct.get(i, j, k) - background).max(0.0));
            sum += w * point(i, j, k);
            weight += w;
        }
        if weight <= 0.0 {
            continue;
        }
        let centre = sum / weight;
        let spread = window()
            .map(|(i, j, k)| {
                let w = f64::from((ct.get(i, j, k) - background).max(0.0));
                w * (point(i, j, k) - centre).length_squared()
            })
            .sum::<f64>()
            / weight;
        let radius_mm = (5.0 / 3.0 * spread).sqrt();
        let bone = labels.and_then(|l| {
            surrounding_label(l, ct, centre, radius_mm + 2.0)
                .and_then(|v| names.get(&v).map(|s| s.to_string()))
        });
        beads.push(CtBead {
            centre_ct: centre,
            bone,
            voxels: component.len(),
            peak: component
                .iter()
                .map(|&n| ct.data[n])
                .fold(f32::MIN, f32::max),
            radius_mm,
        });
    }
    beads
}

/// The voxels above `threshold` 26-connected to `start` (linear indices), marking them seen.
fn flood(ct: &Volume, seen: &mut [bool], start: usize, threshold: f32) -> Vec<usize> {
    let [nx, ny, nz] = ct.dims;
    let mut stack = vec![start];
    let mut out = Vec::new();
    seen[start] = true;
    while let Some(n) = stack.pop() {
        out.push(n);
        let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
        for dk in -1i64..=1 {
            for dj in -1i64..=1 {
                for di in -1i64..=1 {
                    let (a, b, c) = (i as i64 + di, j as i64 + dj, k as i64 + dk);
                    if a < 0 || b < 0 || c < 0 || a >= nx as i64 || b >= ny as i64 || c >= nz as i64
                    {
                        continue;
                    }
                    let m = a as usize + nx * (b as usize + ny * c as usize);
                    if !seen[m] && ct.data[m] > threshold {
                        seen[m] = true;
                        stack.push(m);
                    }
                }
            }
        }
    }
    out
}

/// Voxel index ranges (inclusive, clamped to the grid) of the box around the ball of radius
/// `radius_mm` about `centre` (CT mm); `None` when the ball misses the grid.
pub(crate) fn ball_box(ct: &Volume, centre: DVec3, radius_mm: f64) -> Option<[(usize, usize); 3]> {
    let c = ct.voxel_index(centre);
    let mut out = [(0, 0); 3];
    for a in 0..3 {
        let r = radius_mm / ct.spacing[a];
        let (lo, hi) = ((c[a] - r).floor(), (c[a] + r).ceil());
        if hi < 0.0 || lo > (ct.dims[a] - 1) as f64 || !lo.is_finite() || !hi.is_finite() {
            return None;
        }
        out[a] = (lo.max(0.0) as usize, (hi as usize).min(ct.dims[a] - 1));
    }
    Some(out)
}

/// The most frequent non-zero label within `radius_mm` of `centre` (CT mm).
fn surrounding_label(
    labels: &BoneLabels,
    ct: &Volume,
    centre: DVec3,
    radius_mm: f64,
) -> Option<u16> {
    let [bx, by, bz] = ball_box(ct, centre, radius_mm)?;
    let mut counts: BTreeMap<u16, usize> = BTreeMap::new();
    for k in bz.0..=bz.1 {
        for j in by.0..=by.1 {
            for i in bx.0..=bx.1 {
                let p = ct.ct_point(DVec3::new(i as f64, j as f64, k as f64));
                let l = labels.data[ct.index(i, j, k)];
                if l != 0 && (p - centre).length() <= radius_mm {
                    *counts.entry(l).or_default() += 1;
                }
            }
        }
    }
    counts.into_iter().max_by_key(|&(_, n)| n).map(|(l, _)| l)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A 40 x 40 x 30 CT at 0.8 x 0.8 x 1 mm: soft tissue (0 HU), a bone slab (label 2,
    /// 400 HU) for x < 16 mm, one 1.5 mm steel ball half sunk into the slab's face and one in
    /// soft tissue; each voxel the mean of 6^3 sub-samples (partial volume), and a dense
    /// cortex-like plate 8 mm wide at 3000 HU that must not count as a bead.
    pub(crate) fn phantom() -> (Volume, BoneLabels, [DVec3; 2]) {
        let dims = [40, 40, 30];
        let spacing = DVec3::new(0.8, 0.8, 1.0);
        let beads = [DVec3::new(16.1, 12.3, 10.6), DVec3::new(24.45, 20.0, 14.2)];
        let mut data = vec![0.0f32; dims[0] * dims[1] * dims[2]];
        let mut labels = vec![0u16; data.len()];
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let c = DVec3::new(i as f64, j as f64, k as f64) * spacing;
                    let mut hu = 0.0;
                    for s in 0..216 {
                        let o = DVec3::new((s % 6) as f64, ((s / 6) % 6) as f64, (s / 36) as f64);
                        let p = c + ((o + 0.5) / 6.0 - 0.5) * spacing;
                        hu += if beads.iter().any(|b| (p - *b).length() < 0.75) {
                            20_000.0
                        } else if p.x < 16.0 {
                            400.0
                        } else {
                            0.0
                        };
                    }
                    let n = i + dims[0] * (j + dims[1] * k);
                    data[n] = hu / 216.0;
                    if c.x < 16.0 {
                        labels[n] = 2;
                    }
                    if c.x < 8.0 && (20.0..21.0).contains(&c.z) {
                        data[n] = 3000.0;
                    }
                }
            }
        }
        let ct = Volume::axis_aligned(dims, spacing, DVec3::ZERO, data).unwrap();
        let labels = BoneLabels {
            dims,
            index_to_ct: ct.index_to_ct,
            data: labels,
            bones: BTreeMap::from([("radius".to_string(), 2)]),
        };
        (ct, labels, beads)
    }

    #[test]
    fn finds_both_beads_sub_voxel_and_assigns_the_bone() {
        let (ct, labels, truth) = phantom();
        let found = find_ct_beads(&ct, Some(&labels), &CtBeadSettings::default());
        assert_eq!(found.len(), 2, "{found:?}");
        let on_bone = found
            .iter()
            .find(|b| (b.centre_ct - truth[0]).length() < 1.0)
            .unwrap();
        let free = found
            .iter()
            .find(|b| (b.centre_ct - truth[1]).length() < 1.0)
            .unwrap();
        for (b, t) in [(on_bone, truth[0]), (free, truth[1])] {
            let err = (b.centre_ct - t).length();
            println!(
                "bead at {t}: found {}, error {err:.3} mm, radius {:.2} mm",
                b.centre_ct, b.radius_mm
            );
            assert!(err < 0.1, "error {err:.3} mm");
            assert!(b.radius_mm > 0.5 && b.radius_mm < 1.5, "{}", b.radius_mm);
        }
        assert_eq!(on_bone.bone.as_deref(), Some("radius"));
        assert_eq!(free.bone, None);
    }
}
