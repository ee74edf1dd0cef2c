//! Image filters the user can tune, applied alike to each view's X-ray crop and to every DRR
//! scored against it (so the similarity compares like with like): Gaussian smoothing, the
//! Sobel gradient magnitude (an edge image) and local contrast normalisation, in that order.
//! They are set in [`super::preprocess::PreprocessOptions::filters`], stored with the
//! project. Masked: the X-ray crop's mask decides which pixels take part; pixels outside it
//! contribute nothing and are set to zero in both images, so the rim of the field of view
//! looks the same in both.

use serde::{Deserialize, Serialize};

use crate::metric::blur::gaussian_blur;
use crate::metric::{erode_3x3, sobel};

/// The filters; all off by default.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImageFilters {
    /// Gaussian smoothing against noise: its standard deviation in full-resolution pixels
    /// (halved at each pyramid level); 0 turns it off.
    pub smooth_sigma_px: f64,
    /// Replace each image by its Sobel gradient magnitude (bone edges bright, flat regions
    /// dark), after the smoothing.
    pub edges: bool,
    /// Local contrast normalisation: each pixel minus the local mean, over the local standard
    /// deviation, both Gaussian-weighted with this standard deviation (full-resolution px,
    /// halved at each level); 0 turns it off. Evens out faint and strong bone edges.
    pub local_contrast_px: f64,
}

impl ImageFilters {
    /// Whether every filter is off.
    pub fn is_off(&self) -> bool {
        self.smooth_sigma_px == 0.0 && !self.edges && self.local_contrast_px == 0.0
    }

    /// Why these filters are unusable, if they are (a width that is negative or not finite).
    pub fn problem(&self) -> Option<String> {
        [
            ("smooth_sigma_px", self.smooth_sigma_px),
            ("local_contrast_px", self.local_contrast_px),
        ]
        .into_iter()
        .find(|(_, v)| !(v.is_finite() && *v >= 0.0))
        .map(|(name, v)| format!("filters.{name} must be a finite width >= 0, not {v}"))
    }

    /// The filters for crops of `width` x `height` px at pyramid `level` with the usable
    /// pixels `mask`; `None` when all are off.
    pub fn for_crop(
        &self,
        mask: &[bool],
        width: usize,
        height: usize,
        level: u32,
    ) -> Option<CropFilters> {
        if self.is_off() {
            return None;
        }
        let scale = 0.5f64.powi(level as i32);
        let inside = mask.to_vec();
        let smooth = (self.smooth_sigma_px > 0.0)
            .then(|| MaskedBlur::new(&inside, width, height, self.smooth_sigma_px * scale));
        // After the Sobel filter only pixels whose 3x3 support is usable count.
        let after_edges = if self.edges {
            erode_3x3(&inside, width, height)
        } else {
            inside.clone()
        };
        let contrast = (self.local_contrast_px > 0.0)
            .then(|| MaskedBlur::new(&after_edges, width, height, self.local_contrast_px * scale));
        Some(CropFilters {
            width,
            height,
            mask: inside,
            smooth,
            edges: self.edges.then_some(after_edges),
            contrast,
        })
    }
}

/// [`ImageFilters`] made ready for one crop: the mask and the blurred mask weights.
#[derive(Debug, Clone)]
pub struct CropFilters {
    width: usize,
    height: usize,
    mask: Vec<bool>,
    smooth: Option<MaskedBlur>,
    /// The pixels that keep their edge value (the mask eroded by the Sobel support).
    edges: Option<Vec<bool>>,
    contrast: Option<MaskedBlur>,
}

impl CropFilters {
    /// Filters `values` (one crop, row-major) in place.
    pub fn apply(&self, values: &mut [f32]) {
        debug_assert_eq!(values.len(), self.width * self.height);
        for (v, &m) in values.iter_mut().zip(&self.mask) {
            if !m {
                *v = 0.0;
            }
        }
        if let Some(blur) = &self.smooth {
            let smoothed = blur.mean(values);
            values.copy_from_slice(&smoothed);
        }
        if let Some(keep) = &self.edges {
            let g = sobel(values, self.width, self.height);
            for (((v, x), y), &k) in values.iter_mut().zip(&g.gx).zip(&g.gy).zip(keep) {
                *v = if k { x.hypot(*y) } else { 0.0 };
            }
        }
        if let Some(blur) = &self.contrast {
            let mean = blur.mean(values);
            let centred: Vec<f32> = values.iter().zip(&mean).map(|(v, m)| v - m).collect();
            let squares: Vec<f32> = centred.iter().map(|c| c * c).collect();
            let variance = blur.mean(&squares);
            // A floor for flat regions (a DRR is zero off the bone): a thousandth of the
            // crop's mean local variance, so noise there is not blown up to unit contrast.
            let used: Vec<f32> = variance
                .iter()
                .zip(&blur.mask)
                .filter(|(_, m)| **m)
                .map(|(v, _)| *v)
                .collect();
            let floor = 1e-3 * used.iter().sum::<f32>() / used.len().max(1) as f32 + 1e-20;
            for ((v, c), (s, &m)) in values
                .iter_mut()
                .zip(&centred)
                .zip(variance.iter().zip(&blur.mask))
            {
                *v = if m { c / (s + floor).sqrt() } else { 0.0 };
            }
        }
    }
}

/// Gaussian-weighted means over the pixels of a mask (normalised convolution); also the
/// pre-processing's background estimate.
#[derive(Debug, Clone)]
pub(super) struct MaskedBlur {
    width: usize,
    height: usize,
    sigma_px: f64,
    mask: Vec<bool>,
    /// The blurred mask: the weight each pixel's mean is divided by.
    weight: Vec<f32>,
}

impl MaskedBlur {
    /// The blur of `width` x `height` images over `mask` with standard deviation `sigma_px`.
    pub(super) fn new(mask: &[bool], width: usize, height: usize, sigma_px: f64) -> Self {
        let mut weight: Vec<f32> = mask.iter().map(|&m| f32::from(u8::from(m))).collect();
        gaussian_blur(&mut weight, [width, height, 1], [sigma_px, sigma_px, 0.0]);
        Self {
            width,
            height,
            sigma_px,
            mask: mask.to_vec(),
            weight,
        }
    }

    /// Per pixel of the mask, the Gaussian-weighted mean of `values` over the mask's pixels;
    /// zero elsewhere and where the mask's weight there is below 1e-3 (hardly any of its
    /// pixels within reach).
    pub(super) fn mean(&self, values: &[f32]) -> Vec<f32> {
        let mut sum: Vec<f32> = values
            .iter()
            .zip(&self.mask)
            .map(|(v, &m)| if m { *v } else { 0.0 })
            .collect();
        let sigma = [self.sigma_px, self.sigma_px, 0.0];
        gaussian_blur(&mut sum, [self.width, self.height, 1], sigma);
        sum.iter()
            .zip(&self.weight)
            .zip(&self.mask)
            .map(|((s, w), &m)| if m && *w > 1e-3 { s / w } else { 0.0 })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 40;
    const H: usize = 30;

    /// A mask with its left 5 columns out (a field-of-view rim).
    fn mask() -> Vec<bool> {
        (0..W * H).map(|i| i % W >= 5).collect()
    }

    /// A vertical step at column 20 (0 left, 1 right), 1000 in the masked-out columns.
    fn step() -> Vec<f32> {
        (0..W * H)
            .map(|i| match i % W {
                u if u < 5 => 1000.0,
                u if u < 20 => 0.0,
                _ => 1.0,
            })
            .collect()
    }

    fn at(v: &[f32], u: usize, y: usize) -> f32 {
        v[u + W * y]
    }

    #[test]
    fn off_filters_prepare_nothing_and_bad_widths_are_named() {
        assert!(ImageFilters::default().is_off());
        assert!(ImageFilters::default().for_crop(&mask(), W, H, 0).is_none());
        assert_eq!(ImageFilters::default().problem(), None);
        let bad = ImageFilters {
            smooth_sigma_px: f64::NAN,
            ..ImageFilters::default()
        };
        let problem = bad.problem().expect("a problem");
        assert!(problem.contains("smooth_sigma_px"), "{problem}");
        let negative = ImageFilters {
            local_contrast_px: -1.0,
            ..ImageFilters::default()
        };
        assert!(negative.problem().is_some());
        let json: ImageFilters = serde_json::from_str(r#"{"edges": true}"#).expect("json");
        assert!(json.edges && json.smooth_sigma_px == 0.0);
        assert!(serde_json::from_str::<ImageFilters>(r#"{"sharpen": 1}"#).is_err());
    }

    #[test]
    fn smoothing_blurs_the_step_inside_the_mask_and_nothing_leaks_in() {
        let filters = ImageFilters {
            smooth_sigma_px: 4.0,
            ..ImageFilters::default()
        };
        // At level 1 the width halves: a 2 px blur.
        for (level, spread) in [(0u32, 4.0f32), (1, 2.0)] {
            let crop = filters.for_crop(&mask(), W, H, level).expect("on");
            let mut v = step();
            crop.apply(&mut v);
            // The masked-out 1000s do not reach in: the flat part stays flat.
            assert!(at(&v, 5, 15).abs() < 1e-6, "{}", at(&v, 5, 15));
            assert!((at(&v, 39, 15) - 1.0).abs() < 1e-6);
            assert_eq!(at(&v, 2, 15), 0.0, "outside the mask: zero");
            // The step is spread: one sigma in, ~16 % / 84 %.
            let left = at(&v, (20.0 - spread) as usize, 15);
            let right = at(&v, (19.0 + spread) as usize, 15);
            assert!(left > 0.1 && left < 0.3, "level {level}: {left}");
            assert!(right > 0.7 && right < 0.9, "level {level}: {right}");
        }
    }

    #[test]
    fn edges_light_the_step_and_nothing_else() {
        let filters = ImageFilters {
            edges: true,
            ..ImageFilters::default()
        };
        let crop = filters.for_crop(&mask(), W, H, 0).expect("on");
        let mut v = step();
        crop.apply(&mut v);
        // Sobel across a unit step: 4 on the two columns beside it, 0 on flat ground and at
        // the rim of the mask (whose 3x3 support leaves the mask).
        assert_eq!(at(&v, 19, 15), 4.0);
        assert_eq!(at(&v, 20, 15), 4.0);
        assert_eq!(at(&v, 10, 15), 0.0);
        assert_eq!(at(&v, 5, 15), 0.0);
        assert_eq!(at(&v, 30, 0), 0.0, "image border");
    }

    #[test]
    fn local_contrast_ignores_gain_and_offset_and_evens_out_edges() {
        let filters = ImageFilters {
            local_contrast_px: 3.0,
            ..ImageFilters::default()
        };
        let crop = filters.for_crop(&mask(), W, H, 0).expect("on");
        let mut a = step();
        crop.apply(&mut a);
        // The same step at 50 times the contrast on a raised floor: the same image.
        let mut b: Vec<f32> = step().iter().map(|v| 7.0 + 50.0 * v).collect();
        crop.apply(&mut b);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-3 * (1.0 + x.abs()), "{x} vs {y}");
        }
        // The step is bright-dark around its edge, about zero far from it.
        assert!(at(&a, 21, 15) > 0.5 && at(&a, 18, 15) < -0.5);
        assert!(at(&a, 35, 15).abs() < 0.05 && at(&a, 8, 15).abs() < 0.05);
        // A faint step (a tenth) comes out as strong as the full one.
        let mut faint: Vec<f32> = step().iter().map(|v| 0.1 * v).collect();
        crop.apply(&mut faint);
        assert!((at(&faint, 21, 15) - at(&a, 21, 15)).abs() < 0.01);
    }
}
