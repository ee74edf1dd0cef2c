//! Pre-processing of X-ray frames before matching (DESIGN.md §3): the bright unattenuated
//! level `I0`, the log transform to line integrals `p = -ln(I / I0)` (bone bright, like a DRR),
//! the circular field-of-view and border masks, and the image pyramid (2x2 block means) whose
//! pixel grid matches the DRR resolution levels of `crate::drr`; and the filling of metal beads
//! detected in a frame.

use glam::DVec2;

use super::filters::{ImageFilters, MaskedBlur};
use crate::drr::{BoneModelOptions, DisplacedTissue};
use crate::model::XrayFrame;
use crate::rsa::{DetectSettings, detect_beads, inpaint_frame, inpaint_radius_px};

/// Settings of the pre-processing.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreprocessOptions {
    /// Percentile (0-100) of the pixels inside the field of view taken as `I0`.
    pub i0_percentile: f64,
    /// A pixel darker than this fraction of `I0` counts as outside the exposed field (the
    /// collimator shadow) when the circular field of view is estimated.
    pub fov_threshold: f64,
    /// The field-of-view circle is shrunk by this fraction of its radius (its rim is blurred).
    pub fov_shrink: f64,
    /// Pixels this close to the image border (full-resolution px) are masked out.
    pub border_px: u32,
    /// When the study's CT holds metal beads: detect them in each frame and fill them from
    /// their surroundings before matching (the bone models lose theirs too), so that the
    /// registration sees bone only, as in the reference protocol. Without beads in the CT
    /// nothing is filled (a noise-free or textured image could offer false detections).
    pub inpaint_beads: bool,
    /// Bead diameter (mm) looked for when `inpaint_beads` is on.
    pub bead_mm: f64,
    /// When positive: the standard deviation (full-resolution px) of a Gaussian background
    /// subtracted from the line integrals (masked, so the field-of-view rim does not leak in).
    /// It takes out what the bone DRRs do not model and that varies slowly across the
    /// image: soft-tissue thickness, scatter, the heel effect.
    pub background_sigma_px: f64,
    /// The soft tissue the bones displace: with one, the bone models carry only their
    /// attenuation in excess of it, with their partial-volume rim ([`DisplacedTissue`]).
    pub displaced: DisplacedTissue,
    /// Filters applied alike to the X-ray and the DRRs before they are compared (all off
    /// by default).
    pub filters: ImageFilters,
}

impl Default for PreprocessOptions {
    fn default() -> Self {
        Self {
            i0_percentile: 99.5,
            fov_threshold: 0.05,
            fov_shrink: 0.03,
            border_px: 4,
            inpaint_beads: true,
            bead_mm: 1.5,
            background_sigma_px: 0.0,
            displaced: DisplacedTissue::Auto,
            filters: ImageFilters::default(),
        }
    }
}

impl PreprocessOptions {
    /// The bone-model options that go with these: beads are taken out of the CT exactly when
    /// they are taken out of the frames.
    pub fn bone_model_options(&self) -> BoneModelOptions {
        BoneModelOptions {
            inpaint_beads: self.inpaint_beads,
            displaced: self.displaced,
            ..BoneModelOptions::default()
        }
    }
}

/// One level of a pre-processed frame: line integrals and the mask of usable pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    /// Width (px of this level).
    pub width: usize,
    /// Height (px of this level).
    pub height: usize,
    /// Line integrals `-ln(I / I0)`, row-major.
    pub values: Vec<f32>,
    /// Usable pixels (inside the field of view, away from the border).
    pub mask: Vec<bool>,
}

/// A frame in the line-integral domain at every resolution level (`levels[l]` is decimated by
/// `2^l`), with the estimated `I0` and field-of-view circle (full-resolution px).
#[derive(Debug, Clone, PartialEq)]
pub struct Preprocessed {
    /// Level 0 is full resolution.
    pub levels: Vec<Level>,
    /// The unattenuated intensity used (stored scale of the frame).
    pub i0: f32,
    /// Field-of-view circle `(cu, cv, radius)` in full-resolution px, after shrinking.
    pub fov: (f64, f64, f64),
    /// The filters every comparison with this frame applies to both images.
    pub filters: ImageFilters,
}

impl Preprocessed {
    /// Pre-processes `frame` into `levels` pyramid levels (at least 1).
    pub fn new(frame: &XrayFrame, levels: usize, options: &PreprocessOptions) -> Self {
        let (w, h) = (frame.width as usize, frame.height as usize);
        let peak = frame.data.iter().copied().fold(0.0f32, f32::max);
        let exposed: Vec<bool> = frame
            .data
            .iter()
            .map(|&v| v > options.fov_threshold as f32 * peak)
            .collect();
        let fov = fov_circle(&exposed, w, h, options.fov_shrink);
        let inside: Vec<f32> = frame
            .data
            .iter()
            .enumerate()
            .filter(|&(i, _)| in_circle(fov, i % w, i / w))
            .map(|(_, &v)| v)
            .collect();
        let i0 = percentile(&inside, options.i0_percentile).max(f32::MIN_POSITIVE);
        // The darkest useful value: one stored unit, so that -ln stays finite.
        let floor = (frame.max_value / 65535.0).max(1e-6);
        let values: Vec<f32> = frame
            .data
            .iter()
            .map(|&v| (-(v.max(floor) / i0).ln()).max(0.0))
            .collect();
        let b = options.border_px as usize;
        let mask: Vec<bool> = (0..w * h)
            .map(|i| {
                let (u, v) = (i % w, i / w);
                u >= b && v >= b && u + b < w && v + b < h && in_circle(fov, u, v)
            })
            .collect();
        let mut values = values;
        if options.background_sigma_px > 0.0 {
            subtract_background(&mut values, &mask, w, h, options.background_sigma_px);
        }
        let mut pyramid = vec![Level {
            width: w,
            height: h,
            values,
            mask,
        }];
        while pyramid.len() < levels.max(1) {
            let next = downsample(&pyramid[pyramid.len() - 1]);
            pyramid.push(next);
        }
        Self {
            levels: pyramid,
            i0,
            fov,
            filters: options.filters,
        }
    }
}

/// Fills the beads (`diameter_px` across, at most `count`) detected in `frame` from their
/// surroundings. Steel beads of one size stand out alike, hundreds of noise levels above
/// their surroundings, while bone texture reaches tens: a detection counts as a bead when it
/// is at least a third as strong as the strongest one (on the demo the sixth bead is at 0.6
/// of the first and the best non-bead at 0.2-0.3).
pub(super) fn remove_beads(frame: &mut XrayFrame, diameter_px: f64, count: usize) {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let found = detect_beads(
        &frame.data,
        w,
        h,
        &DetectSettings::for_diameter(diameter_px),
    );
    let strongest = found.first().map_or(0.0, |b| b.snr);
    let centres: Vec<DVec2> = found
        .iter()
        .take_while(|b| b.snr >= strongest / 3.0)
        .take(count)
        .map(|b| b.centre)
        .collect();
    inpaint_frame(
        &mut frame.data,
        w,
        h,
        &centres,
        inpaint_radius_px(diameter_px),
    );
}

/// Subtracts from `values` (w x h) its Gaussian-weighted local mean over the `mask`ed pixels
/// (normalised convolution), with standard deviation `sigma_px`; pixels outside the mask,
/// and those with hardly any masked pixels within reach, are left as they are.
fn subtract_background(values: &mut [f32], mask: &[bool], w: usize, h: usize, sigma_px: f64) {
    let background = MaskedBlur::new(mask, w, h, sigma_px).mean(values);
    for (v, b) in values.iter_mut().zip(background) {
        *v -= b;
    }
}

fn in_circle((cu, cv, r): (f64, f64, f64), u: usize, v: usize) -> bool {
    let (du, dv) = (u as f64 - cu, v as f64 - cv);
    du * du + dv * dv <= r * r
}

/// The exposed field as a circle: centre = centroid of the exposed pixels, radius from their
/// area (dark holes inside, such as beads, barely move either), shrunk by `shrink`. When the
/// whole image is exposed the circle encloses the image, so only the border mask remains.
fn fov_circle(exposed: &[bool], w: usize, h: usize, shrink: f64) -> (f64, f64, f64) {
    let (mut n, mut su, mut sv) = (0.0f64, 0.0f64, 0.0f64);
    for (i, _) in exposed.iter().enumerate().filter(|(_, e)| **e) {
        n += 1.0;
        su += (i % w) as f64;
        sv += (i / w) as f64;
    }
    if n < 1.0 {
        return (w as f64 / 2.0, h as f64 / 2.0, 0.0);
    }
    if n >= 0.98 * (w * h) as f64 {
        let half_diag = ((w * w + h * h) as f64).sqrt();
        return ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0, half_diag);
    }
    let r = (n / std::f64::consts::PI).sqrt();
    (su / n, sv / n, r * (1.0 - shrink))
}

/// The `p`-th percentile (0-100) of `values` (0 when empty).
fn percentile(values: &[f32], p: f64) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    let mut sorted = values.to_vec();
    let k = (((sorted.len() - 1) as f64) * p.clamp(0.0, 100.0) / 100.0).round() as usize;
    let (_, v, _) = sorted.select_nth_unstable_by(k, f32::total_cmp);
    *v
}

/// The next pyramid level: 2x2 block means (edge blocks use the pixels they have); a pixel is
/// usable when all its source pixels are.
fn downsample(level: &Level) -> Level {
    let (w, h) = (level.width.div_ceil(2), level.height.div_ceil(2));
    let mut values = vec![0.0f32; w * h];
    let mut mask = vec![false; w * h];
    for q in 0..h {
        for p in 0..w {
            let (mut sum, mut count, mut ok) = (0.0f32, 0.0f32, true);
            for v in 2 * q..(2 * q + 2).min(level.height) {
                for u in 2 * p..(2 * p + 2).min(level.width) {
                    let i = u + level.width * v;
                    sum += level.values[i];
                    count += 1.0;
                    ok &= level.mask[i];
                }
            }
            values[p + w * q] = sum / count;
            mask[p + w * q] = ok;
        }
    }
    Level {
        width: w,
        height: h,
        values,
        mask,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_displaced_tissue_reads_from_json() {
        let read = |json: &str| {
            serde_json::from_str::<PreprocessOptions>(json)
                .expect("options")
                .displaced
        };
        assert_eq!(read("{}"), DisplacedTissue::Auto);
        assert_eq!(read(r#"{"displaced": "none"}"#), DisplacedTissue::None);
        assert_eq!(
            read(r#"{"displaced": {"hu": 40}}"#),
            DisplacedTissue::Hu(40.0)
        );
        assert!(serde_json::from_str::<PreprocessOptions>(r#"{"displaced": "air"}"#).is_err());
    }

    /// A 64x48 frame: dark outside a circle of radius 20 around (32, 24), I0 = 1000 inside,
    /// with a "bone" square transmitting 25%.
    fn frame() -> XrayFrame {
        let (w, h) = (64u32, 48u32);
        let data = (0..w * h)
            .map(|i| {
                let (u, v) = ((i % w) as f64, (i / w) as f64);
                if (u - 32.0).powi(2) + (v - 24.0).powi(2) > 400.0 {
                    0.0
                } else if (28.0..36.0).contains(&u) && (20.0..28.0).contains(&v) {
                    250.0
                } else {
                    1000.0
                }
            })
            .collect();
        XrayFrame {
            width: w,
            height: h,
            max_value: 4095.0,
            data,
        }
    }

    #[test]
    fn log_transform_fov_and_pyramid() {
        let pre = Preprocessed::new(&frame(), 3, &PreprocessOptions::default());
        assert_eq!(pre.i0, 1000.0);
        let (cu, cv, r) = pre.fov;
        assert!(
            (cu - 32.0).abs() < 0.5 && (cv - 24.0).abs() < 0.5,
            "{:?}",
            pre.fov
        );
        assert!((r - 20.0 * 0.97).abs() < 1.0, "{r}");
        let l0 = &pre.levels[0];
        let at = |u: usize, v: usize| l0.values[u + 64 * v];
        assert!((at(30, 22) - 4.0f32.ln()).abs() < 1e-6, "bone: -ln(0.25)");
        assert_eq!(at(20, 24), 0.0);
        assert!(!l0.mask[0] && l0.mask[32 + 64 * 24] && !l0.mask[32 + 64 * 2]);
        assert!(at(0, 0).is_finite());
        assert_eq!((pre.levels[2].width, pre.levels[2].height), (16, 12));
        let l1 = &pre.levels[1];
        assert!((l1.values[15 + 32 * 11] - 4.0f32.ln()).abs() < 1e-6);
    }

    #[test]
    fn fully_exposed_frames_keep_only_the_border_mask() {
        let mut f = frame();
        f.data.iter_mut().for_each(|v| *v = v.max(500.0));
        let pre = Preprocessed::new(&f, 1, &PreprocessOptions::default());
        let l0 = &pre.levels[0];
        assert!(l0.mask[4 + 64 * 4] && !l0.mask[3 + 64 * 10] && l0.mask[59 + 64 * 43]);
    }

    #[test]
    fn background_subtraction_removes_a_slow_ramp_and_keeps_the_bone_edge() {
        // The frame of `frame()` behind a soft-tissue ramp: transmission falls 30 % across.
        let mut f = frame();
        for (i, v) in f.data.iter_mut().enumerate() {
            *v *= (-0.3 * (i % 64) as f64 as f32 / 64.0).exp();
        }
        let plain = Preprocessed::new(&f, 1, &PreprocessOptions::default());
        let options = PreprocessOptions {
            background_sigma_px: 8.0,
            ..PreprocessOptions::default()
        };
        let flat = Preprocessed::new(&f, 1, &options);
        let (p, q) = (&plain.levels[0].values, &flat.levels[0].values);
        let at = |x: &Vec<f32>, u: usize, v: usize| x[u + 64 * v];
        // Soft tissue only, left and right of the bone: the ramp is gone after subtraction.
        let ramp = at(p, 44, 24) - at(p, 18, 24);
        let left = at(q, 44, 24) - at(q, 18, 24);
        assert!(ramp > 0.1, "{ramp}");
        assert!(left.abs() < 0.25 * ramp, "{left} vs {ramp}");
        // The bone's edge step survives: at least 80 % of it.
        let edge = |x: &Vec<f32>| at(x, 29, 24) - at(x, 26, 24);
        assert!(edge(q) > 0.8 * edge(p), "{} vs {}", edge(q), edge(p));
        // Outside the field of view nothing changes.
        assert_eq!(at(q, 0, 0), at(p, 0, 0));
    }
}
