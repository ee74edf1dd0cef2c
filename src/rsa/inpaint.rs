//! Removing beads so that the 2D-3D registration sees bone only.
//!
//! - X-ray frames ([`inpaint_frame`]): the pixels within a radius of each bead are replaced by
//!   the harmonic fill of their surroundings (Laplace's equation with the ring of pixels
//!   around the hole as boundary, solved by successive over-relaxation). A harmonic function
//!   reproduces any linear ramp exactly and continues the local gradients smoothly into the
//!   hole, so a bead on a cortical edge leaves a blurred edge, not a flat grey disc.
//! - CT ([`inpaint_ct`]): the voxels within a bead's radius plus a margin (its blur and
//!   bloom) take the median of the voxels just outside that ball that carry the same label
//!   (bone voxels the bone's median, the rest the median of the tissue around), so that the
//!   half-sunk bead becomes bone where it was inside the bone and soft tissue elsewhere.

use glam::{DVec2, DVec3};

use super::ct_beads::{CtBead, ball_box};
use crate::model::{BoneLabels, Volume};

/// Successive over-relaxation factor of the harmonic fill (1 < w < 2; 1.8 suits holes of a
/// few pixels).
const SOR: f32 = 1.8;

/// The radius (px) to inpaint around a bead `diameter_px` across: 1.5 times its radius plus
/// 1.5 px, for the detector blur (whose tail otherwise leaves a faint grey disc, as seen on the
/// wrist trial) and the sub-pixel uncertainty of the centre.
pub fn inpaint_radius_px(diameter_px: f64) -> f64 {
    0.75 * diameter_px + 1.5
}

/// Replaces the pixels of `image` (row-major `u + width * v`, any units) within `radius_px`
/// of each of `beads` (pixel coordinates, centres at integers) by the harmonic fill of the
/// pixels around them. Beads near or past the border are filled from the neighbours that
/// exist. Does nothing when `image.len() != width * height` or the radius is not positive.
pub fn inpaint_frame(
    image: &mut [f32],
    width: usize,
    height: usize,
    beads: &[DVec2],
    radius_px: f64,
) {
    if image.len() != width * height
        || radius_px.is_nan()
        || radius_px <= 0.0
        || width == 0
        || height == 0
    {
        return;
    }
    let mut hole = vec![false; image.len()];
    let mut pixels: Vec<usize> = Vec::new();
    for c in beads.iter().filter(|c| c.is_finite()) {
        let lo_u = (c.x - radius_px).floor().max(0.0) as usize;
        let lo_v = (c.y - radius_px).floor().max(0.0) as usize;
        let hi_u = ((c.x + radius_px).ceil().max(0.0) as usize).min(width - 1);
        let hi_v = ((c.y + radius_px).ceil().max(0.0) as usize).min(height - 1);
        for v in lo_v..=hi_v {
            for u in lo_u..=hi_u {
                let i = u + width * v;
                if !hole[i] && (DVec2::new(u as f64, v as f64) - *c).length() <= radius_px {
                    hole[i] = true;
                    pixels.push(i);
                }
            }
        }
    }
    if pixels.len() == image.len() {
        return;
    }
    let neighbours = |i: usize| {
        let (u, v) = (i % width, i / width);
        [
            (u > 0).then(|| i - 1),
            (u + 1 < width).then(|| i + 1),
            (v > 0).then(|| i - width),
            (v + 1 < height).then(|| i + width),
        ]
        .into_iter()
        .flatten()
    };
    // Start from the mean of the hole's outer ring so that the iterations only shape it.
    let ring: Vec<f32> = pixels
        .iter()
        .flat_map(|&i| neighbours(i))
        .filter(|&j| !hole[j])
        .map(|j| image[j])
        .collect();
    let start = ring.iter().sum::<f32>() / ring.len().max(1) as f32;
    for &i in &pixels {
        image[i] = start;
    }
    let scale = ring
        .iter()
        .fold(0.0f32, |m, x| m.max(x.abs()))
        .max(f32::MIN_POSITIVE);
    for _ in 0..2000 {
        let mut change = 0.0f32;
        for &i in &pixels {
            let (sum, n) = neighbours(i).fold((0.0f32, 0), |(s, n), j| (s + image[j], n + 1));
            let next = image[i] + SOR * (sum / n as f32 - image[i]);
            change = change.max((next - image[i]).abs());
            image[i] = next;
        }
        if change < 1e-6 * scale {
            break;
        }
    }
}

/// How far beyond a bead's measured radius (mm) the CT is replaced, in units of the largest
/// voxel size: the scanner's blur and metal bloom reach that far.
const CT_MARGIN_VOXELS: f64 = 2.0;

/// Replaces the metal of each of `beads` in `ct`: every voxel within the bead's radius plus
/// two voxels takes the median of the voxels in the 2 mm shell outside that ball that share its
/// label in `labels` (when given and on the same grid), else the median of the whole shell.
/// Shell voxels above the lowest bead peak's half are left out, so that neighbouring metal is
/// not copied in.
pub fn inpaint_ct(ct: &mut Volume, labels: Option<&BoneLabels>, beads: &[CtBead]) {
    let labels = labels.filter(|l| l.matches_grid(ct));
    let margin = CT_MARGIN_VOXELS * ct.spacing.max_element();
    let metal = beads.iter().map(|b| b.peak).fold(f32::INFINITY, f32::min) / 2.0;
    for bead in beads {
        let r_in = bead.radius_mm + margin;
        let r_out = r_in + 2.0_f64.max(ct.spacing.max_element());
        let Some([bx, by, bz]) = ball_box(ct, bead.centre_ct, r_out) else {
            continue;
        };
        let label_at = |n: usize| labels.map_or(0, |l| l.data[n]);
        let mut hole: Vec<(usize, u16)> = Vec::new();
        let mut shell: Vec<(u16, f32)> = Vec::new();
        for k in bz.0..=bz.1 {
            for j in by.0..=by.1 {
                for i in bx.0..=bx.1 {
                    let p = ct.ct_point(DVec3::new(i as f64, j as f64, k as f64));
                    let r = (p - bead.centre_ct).length();
                    let n = ct.index(i, j, k);
                    if r <= r_in {
                        hole.push((n, label_at(n)));
                    } else if r <= r_out && ct.data[n] < metal {
                        shell.push((label_at(n), ct.data[n]));
                    }
                }
            }
        }
        let all = median(shell.iter().map(|s| s.1).collect());
        let Some(all) = all else { continue };
        let mut by_label: std::collections::BTreeMap<u16, f32> = Default::default();
        for &(n, l) in &hole {
            let value = *by_label.entry(l).or_insert_with(|| {
                median(shell.iter().filter(|s| s.0 == l).map(|s| s.1).collect()).unwrap_or(all)
            });
            ct.data[n] = value;
        }
    }
}

/// The median (upper middle) of `values`; `None` when empty.
fn median(mut values: Vec<f32>) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    Some(*values.select_nth_unstable_by(mid, f32::total_cmp).1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rsa::ct_beads::{CtBeadSettings, find_ct_beads};

    #[test]
    fn a_ramp_with_an_edge_is_continued_into_the_hole() {
        let (w, h) = (40usize, 30usize);
        // A linear ramp plus a dark bead: after the fill the ramp is back, to the pixel.
        let ramp = |u: usize, v: usize| 1000.0 + 7.0 * u as f32 - 3.0 * v as f32;
        let mut img: Vec<f32> = (0..w * h).map(|i| ramp(i % w, i / w)).collect();
        let bead = DVec2::new(17.4, 12.8);
        for (i, p) in img.iter_mut().enumerate() {
            if (DVec2::new((i % w) as f64, (i / w) as f64) - bead).length() < 3.0 {
                *p *= 0.3;
            }
        }
        inpaint_frame(&mut img, w, h, &[bead], inpaint_radius_px(6.0));
        let worst = (0..w * h)
            .map(|i| (img[i] - ramp(i % w, i / w)).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 0.05, "ramp restored to {worst}");
        // A bead on a vertical edge: the fill is not flat; it keeps a left-right gradient.
        let edge = |u: usize| if u < 20 { 2000.0 } else { 1000.0 };
        let mut img: Vec<f32> = (0..w * h).map(|i| edge(i % w)).collect();
        let bead = DVec2::new(20.0, 15.0);
        inpaint_frame(&mut img, w, h, &[bead], 4.5);
        let (left, right) = (img[16 + w * 15], img[23 + w * 15]);
        assert!(left > right + 400.0, "left {left} right {right}");
        assert!(left <= 2000.0 && right >= 1000.0);
    }

    #[test]
    fn inpainting_ignores_bad_input_and_the_border() {
        let mut img = vec![5.0f32; 100];
        inpaint_frame(&mut img, 10, 9, &[DVec2::new(5.0, 5.0)], 3.0);
        inpaint_frame(&mut img, 10, 10, &[DVec2::new(5.0, 5.0)], f64::NAN);
        assert!(img.iter().all(|&x| x == 5.0));
        inpaint_frame(
            &mut img,
            10,
            10,
            &[DVec2::new(0.0, 9.0), DVec2::new(f64::NAN, 1.0)],
            2.0,
        );
        assert!(img.iter().all(|&x| (x - 5.0).abs() < 1e-4));
    }

    #[test]
    fn ct_beads_become_bone_and_soft_tissue() {
        let (mut ct, labels, truth) = crate::rsa::ct_beads::tests::phantom();
        let beads = find_ct_beads(&ct, Some(&labels), &CtBeadSettings::default());
        assert_eq!(beads.len(), 2);
        inpaint_ct(&mut ct, Some(&labels), &beads);
        assert!(find_ct_beads(&ct, Some(&labels), &CtBeadSettings::default()).is_empty());
        for t in truth {
            let ijk = ct.voxel_index(t).round();
            let (i, j, k) = (ijk.x as usize, ijk.y as usize, ijk.z as usize);
            // Inside the bone slab (x < 16 mm) bone, outside soft tissue.
            for di in [-2i64, 2] {
                let ii = (i as i64 + di) as usize;
                let x = ct.ct_point(DVec3::new(ii as f64, j as f64, k as f64)).x;
                let expect = if x < 16.0 { 400.0 } else { 0.0 };
                let got = ct.get(ii, j, k);
                assert!(
                    (got - expect).abs() < 30.0,
                    "at x = {x}: {got}, want {expect}"
                );
            }
        }
    }
}
