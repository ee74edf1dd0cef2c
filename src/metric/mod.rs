//! Similarity between an X-ray frame (fixed, in the line-integral domain) and a DRR (moving),
//! masked to a region of interest: gradient correlation (Penney et al. 1998, the default),
//! normalised cross-correlation, gradient information (Pluim et al. 2000) and patch-wise
//! gradient NCC (as in xReg). All are in [-1, 1] (GI in [0, 1]); 1 is a perfect match. The
//! fixed image is prepared once per frame ([`PreparedFixed`]) so that scoring a whole CMA-ES
//! population touches only the DRRs. The image operations the scores and filters share live
//! here too: Sobel gradients and separable Gaussian blur ([`blur`]).

pub mod blur;
mod gradient;
mod ncc;

pub use gradient::{Gradients, sobel};
pub use ncc::masked_ncc;

use serde::{Deserialize, Serialize};

/// A similarity measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Similarity {
    /// Gradient correlation: mean of the NCCs of the x and y Sobel gradients.
    #[default]
    GradientCorrelation,
    /// Normalised cross-correlation of intensities.
    Ncc,
    /// Gradient information: angle-weighted minimum gradient magnitude, normalised.
    GradientInformation,
    /// Gradient correlation computed on square patches and averaged.
    PatchGradientNcc {
        /// Patch side in pixels (odd, >= 5).
        patch: u16,
    },
}

/// An image with its region of interest: row-major `values[u + width * v]`, and a mask of
/// the same size (true = pixel counts).
#[derive(Debug, Clone, Copy)]
pub struct MaskedImage<'a> {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Pixel values.
    pub values: &'a [f32],
    /// Which pixels count.
    pub mask: &'a [bool],
}

/// The fixed image of one view, with what every score needs precomputed.
#[derive(Debug, Clone)]
pub struct PreparedFixed {
    width: usize,
    height: usize,
    values: Vec<f32>,
    mask: Vec<bool>,
    gradients: Gradients,
    /// Mask restricted to pixels whose 3x3 Sobel support lies inside the image and the mask.
    gradient_mask: Vec<bool>,
}

impl PreparedFixed {
    /// Prepares `fixed` (values and mask must have `width * height` entries).
    pub fn new(fixed: MaskedImage<'_>) -> Self {
        let gradients = sobel(fixed.values, fixed.width, fixed.height);
        let gradient_mask = erode_3x3(fixed.mask, fixed.width, fixed.height);
        Self {
            width: fixed.width,
            height: fixed.height,
            values: fixed.values.to_vec(),
            mask: fixed.mask.to_vec(),
            gradients,
            gradient_mask,
        }
    }

    /// Image width (px).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height (px).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Similarity of `moving` (same size as the fixed image) under `measure`.
    pub fn score(&self, moving: &[f32], measure: Similarity) -> f64 {
        debug_assert_eq!(moving.len(), self.values.len());
        match measure {
            Similarity::Ncc => masked_ncc(&self.values, moving, &self.mask),
            Similarity::GradientCorrelation => {
                let g = sobel(moving, self.width, self.height);
                gradient_correlation(&self.gradients, &g, &self.gradient_mask)
            }
            Similarity::GradientInformation => {
                let g = sobel(moving, self.width, self.height);
                gradient_information(&self.gradients, &g, &self.gradient_mask)
            }
            Similarity::PatchGradientNcc { patch } => {
                let g = sobel(moving, self.width, self.height);
                self.patch_gradient_ncc(&g, usize::from(patch.max(5)))
            }
        }
    }

    /// Mean gradient correlation over non-overlapping `patch`-sized tiles that have at least
    /// half of their pixels inside the mask and some gradient in both images. Each tile's
    /// masked gradients are gathered into small buffers, so a score costs one pass over the
    /// image rather than one pass per tile.
    fn patch_gradient_ncc(&self, g: &Gradients, patch: usize) -> f64 {
        let (w, h) = (self.width, self.height);
        let mut sum = 0.0;
        let mut count = 0usize;
        let mut tile: [Vec<f32>; 4] = Default::default();
        for v0 in (0..h).step_by(patch) {
            for u0 in (0..w).step_by(patch) {
                tile.iter_mut().for_each(Vec::clear);
                for v in v0..(v0 + patch).min(h) {
                    for i in
                        (u0 + w * v..(u0 + patch).min(w) + w * v).filter(|&i| self.gradient_mask[i])
                    {
                        tile[0].push(self.gradients.gx[i]);
                        tile[1].push(g.gx[i]);
                        tile[2].push(self.gradients.gy[i]);
                        tile[3].push(g.gy[i]);
                    }
                }
                if tile[0].len() * 2 < patch * patch {
                    continue;
                }
                let all = vec![true; tile[0].len()];
                let gc = 0.5
                    * (masked_ncc(&tile[0], &tile[1], &all) + masked_ncc(&tile[2], &tile[3], &all));
                if gc != 0.0 {
                    sum += gc;
                    count += 1;
                }
            }
        }
        if count == 0 { 0.0 } else { sum / count as f64 }
    }
}

/// Gradient correlation: `(NCC(gx_a, gx_b) + NCC(gy_a, gy_b)) / 2` over `mask`.
pub fn gradient_correlation(a: &Gradients, b: &Gradients, mask: &[bool]) -> f64 {
    0.5 * (masked_ncc(&a.gx, &b.gx, mask) + masked_ncc(&a.gy, &b.gy, mask))
}

/// Gradient information normalised to [0, 1] and invariant to the scale of either image:
/// gradients are divided by their mean magnitude over `mask`, then
/// `GI = mean over mask of w(theta) min(|ga|, |gb|)` with `w = (cos 2 theta + 1) / 2`.
pub fn gradient_information(a: &Gradients, b: &Gradients, mask: &[bool]) -> f64 {
    let magnitude = |g: &Gradients, i: usize| f64::from(g.gx[i]).hypot(f64::from(g.gy[i]));
    let inside = || (0..mask.len()).filter(|&i| mask[i]);
    let n = inside().count() as f64;
    let mean_a = inside().map(|i| magnitude(a, i)).sum::<f64>() / n;
    let mean_b = inside().map(|i| magnitude(b, i)).sum::<f64>() / n;
    if !(mean_a > 0.0 && mean_b > 0.0) {
        return 0.0;
    }
    let mut gi = 0.0f64;
    for i in inside() {
        let (na, nb) = (magnitude(a, i), magnitude(b, i));
        if na > 0.0 && nb > 0.0 {
            let dot =
                f64::from(a.gx[i]) * f64::from(b.gx[i]) + f64::from(a.gy[i]) * f64::from(b.gy[i]);
            let cos = dot / (na * nb);
            // (cos 2 theta + 1) / 2 = cos^2 theta: parallel and anti-parallel edges both count.
            gi += cos * cos * (na / mean_a).min(nb / mean_b);
        }
    }
    gi / n
}

/// The mask shrunk so that a pixel counts only when its 3x3 neighbourhood is inside the image
/// and the mask (Sobel gradients there see no border or masked-out pixel).
pub(crate) fn erode_3x3(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
    let mut out = vec![false; w * h];
    for v in 1..h.saturating_sub(1) {
        for u in 1..w.saturating_sub(1) {
            out[u + w * v] = (v - 1..=v + 1).all(|y| (u - 1..=u + 1).all(|x| mask[x + w * y]));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(w: usize, h: usize, cx: f32, cy: f32) -> Vec<f32> {
        (0..w * h)
            .map(|i| {
                let (u, v) = ((i % w) as f32, (i / w) as f32);
                let r2 = ((u - cx).powi(2) + 2.0 * (v - cy).powi(2)) / 30.0;
                (-r2).exp() + 0.3 * (-(u - 0.5 * cx).powi(2) / 50.0).exp()
            })
            .collect()
    }

    #[test]
    fn every_measure_peaks_at_the_match() {
        let (w, h) = (48, 40);
        let fixed = blob(w, h, 24.0, 20.0);
        let mask = vec![true; w * h];
        let prepared = PreparedFixed::new(MaskedImage {
            width: w,
            height: h,
            values: &fixed,
            mask: &mask,
        });
        let scaled: Vec<f32> = fixed.iter().map(|v| 3.0 * v + 1.0).collect();
        let shifted = blob(w, h, 27.0, 22.0);
        for m in [
            Similarity::GradientCorrelation,
            Similarity::Ncc,
            Similarity::GradientInformation,
            Similarity::PatchGradientNcc { patch: 9 },
        ] {
            let same = prepared.score(&scaled, m);
            let off = prepared.score(&shifted, m);
            assert!(same > 0.99, "{m:?}: {same}");
            assert!(off < same - 0.05, "{m:?}: shifted {off} vs {same}");
        }
    }

    #[test]
    fn masked_out_pixels_do_not_count() {
        let (w, h) = (32, 32);
        let fixed = blob(w, h, 16.0, 16.0);
        let mut moving = fixed.clone();
        let mut mask = vec![true; w * h];
        for v in 0..h {
            for u in 0..8 {
                moving[u + w * v] = ((u * 7 + v * 13) % 5) as f32;
                mask[u + w * v] = false;
            }
        }
        let prepared = PreparedFixed::new(MaskedImage {
            width: w,
            height: h,
            values: &fixed,
            mask: &mask,
        });
        assert!(prepared.score(&moving, Similarity::GradientCorrelation) > 0.999);
        assert!(prepared.score(&moving, Similarity::Ncc) > 0.999);
    }
}
