//! Bead detection in one X-ray frame: small dark round blobs of a known diameter, found with
//! sub-pixel centres and a confidence each.
//!
//! Method, in the line-integral domain `p = -ln I` (a bead adds the same amount to `p` whether
//! it lies over bone or soft tissue, so its contrast does not depend on what it overlaps):
//! 1. white top-hat `T = p - opening(p)` with a square twice the bead's diameter: blobs that
//!    fit in the square remain, steps such as cortical edges and the field-of-view border do
//!    not (an opening preserves a step);
//! 2. `T` smoothed by a Gaussian matched to the bead (sigma = radius / sqrt 2), Hessian by
//!    central differences; the blob response is the smaller of the two curvatures, so a ridge
//!    (a thin dark line: one curvature near zero) scores nothing while a round blob scores high;
//! 3. local maxima of the response, non-maximum suppression over one bead diameter, and a
//!    contrast-to-noise threshold: the contrast is the smoothed top-hat at the peak less its
//!    median on a ring around the bead (the top-hat of noise sits above zero), the noise the
//!    scaled median absolute deviation of the smoothed top-hat over the image (noise and
//!    texture alike, so a textured image needs a stronger blob);
//! 4. sub-pixel centre: the centroid of `T` less its local ring median in a disc slightly larger
//!    than the bead, re-centred three times.

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::model::Camera;

/// One detected bead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeadDetection {
    /// Sub-pixel centre `(u, v)` (px; pixel centres at integers, u right, v down).
    pub centre: DVec2,
    /// Depth of the blob in the line-integral domain `-ln I` (dimensionless), smoothed at the
    /// bead's scale, above its surroundings.
    pub contrast: f64,
    /// Contrast divided by the spread (scaled median absolute deviation) of the smoothed
    /// top-hat over the image.
    pub snr: f64,
    /// Ratio of the smaller to the larger curvature at the centre, 0 (a line) to 1 (round).
    pub roundness: f64,
    /// `roundness * snr / (snr + 100)`, in [0, 1): how sure the detector is (a metal bead
    /// typically stands hundreds of noise levels above its surroundings, texture tens).
    pub confidence: f64,
}

/// What to look for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectSettings {
    /// Expected bead diameter in the image (px), e.g. from [`bead_diameter_px`].
    pub diameter_px: f64,
    /// Smallest contrast-to-noise ratio kept.
    pub min_snr: f64,
    /// Smallest roundness kept (0..1).
    pub min_roundness: f64,
    /// At most this many detections are returned, the highest contrast-to-noise first (the
    /// stereo and layout matching cost grows with the square of this).
    pub max_detections: usize,
}

impl DetectSettings {
    /// Defaults for beads `diameter_px` pixels across.
    pub fn for_diameter(diameter_px: f64) -> Self {
        Self {
            diameter_px,
            min_snr: 8.0,
            min_roundness: 0.35,
            max_detections: 64,
        }
    }
}

/// Diameter (px) in the image of `camera` of a ball `diameter_mm` across centred at the lab
/// point `at_lab` (mm): the focal length over the depth. `None` behind the source.
pub fn bead_diameter_px(camera: &Camera, diameter_mm: f64, at_lab: DVec3) -> Option<f64> {
    let depth = camera.to_camera(at_lab).z;
    (depth > 1e-9).then(|| diameter_mm * camera.focal_px().element_sum() / 2.0 / depth)
}

/// Detects beads in `image` (transmitted intensity, beads dark, row-major `u + width * v`,
/// any positive scale). Returns the detections sorted by decreasing contrast-to-noise ratio. An image whose
/// size disagrees with `width * height`, or too small for one bead, gives no detections.
pub fn detect_beads(
    image: &[f32],
    width: usize,
    height: usize,
    settings: &DetectSettings,
) -> Vec<BeadDetection> {
    let d = settings.diameter_px;
    let half = (d.ceil() as usize).max(1);
    if image.len() != width * height
        || !d.is_finite()
        || d <= 0.0
        || width.min(height) < 4 * half + 3
    {
        return Vec::new();
    }
    let (p, black) = line_integrals(image);
    let tophat = white_tophat(&p, width, height, half);
    let sigma = (d / (2.0 * std::f64::consts::SQRT_2)).max(0.5);
    let smooth = gaussian_smooth(&tophat, width, height, sigma);
    let noise = spread(&smooth, &p, black);
    let (response, roundness) = blob_response(&smooth, width, height);
    let border = 2 * half + 1;
    let mut peaks: Vec<(usize, usize)> = (border..height - border)
        .into_par_iter()
        .flat_map_iter(|v| {
            let (response, roundness) = (&response, &roundness);
            (border..width - border).filter_map(move |u| {
                let i = u + width * v;
                let r = response[i];
                let is_peak = r > 0.0
                    && roundness[i] >= settings.min_roundness as f32
                    && neighbours(u, v).all(|(a, b)| {
                        let j = a + width * b;
                        // Ties go to the earlier pixel, so a flat top yields one peak.
                        response[j] < r || (response[j] == r && j > i)
                    });
                is_peak.then_some((u, v))
            })
        })
        .collect();
    peaks.sort_by(|a, b| {
        let (ra, rb) = (response[a.0 + width * a.1], response[b.0 + width * b.1]);
        rb.total_cmp(&ra)
    });
    let mut kept: Vec<BeadDetection> = Vec::new();
    for (u, v) in peaks {
        let seed = DVec2::new(u as f64, v as f64);
        let i = u + width * v;
        // The ring's median of the smoothed top-hat is not negative, so the contrast is at
        // most the peak's value: a peak too weak for the threshold even so is passed over
        // before its centre and rings are measured (most local maxima are noise).
        if f64::from(smooth[i]) / noise < settings.min_snr
            || kept.iter().any(|k| (k.centre - seed).length() < d)
        {
            continue;
        }
        let Some(centre) = centroid(&tophat, width, height, seed, d) else {
            continue;
        };
        let Some(ring) = ring_median(&smooth, width, height, seed, d) else {
            continue;
        };
        // A blob in a black surround is the edge of the field of view, not a bead.
        if ring_median(&p, width, height, seed, d).is_none_or(|m| m >= f64::from(black) - 1e-6) {
            continue;
        }
        let contrast = f64::from(smooth[i]) - ring;
        let snr = contrast / noise;
        if snr < settings.min_snr {
            continue;
        }
        let round = f64::from(roundness[i]);
        kept.push(BeadDetection {
            centre,
            contrast,
            snr,
            roundness: round,
            confidence: round * snr / (snr + 100.0),
        });
    }
    kept.sort_by(|a, b| b.snr.total_cmp(&a.snr));
    kept.truncate(settings.max_detections);
    kept
}

/// The eight neighbours of `(u, v)` (the caller keeps `(u, v)` off the border).
fn neighbours(u: usize, v: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..9)
        .filter(|&n| n != 4)
        .map(move |n| (u + n % 3 - 1, v + n / 3 - 1))
}

/// Fraction of the brightest pixel below which intensities are floored before the logarithm:
/// near-black pixels (outside the field of view, collimated corners) carry quantisation noise
/// that the logarithm would blow up into strong false blobs.
const BLACK_FRACTION: f32 = 0.02;

/// `-ln I`, with intensities floored at [`BLACK_FRACTION`] of the brightest pixel; also the
/// value such floored ("black") pixels get.
fn line_integrals(image: &[f32]) -> (Vec<f32>, f32) {
    let max = image.iter().copied().fold(0.0f32, f32::max);
    let floor = (max * BLACK_FRACTION).max(f32::MIN_POSITIVE);
    let p = image.par_iter().map(|&i| -(i.max(floor)).ln()).collect();
    (p, -floor.ln())
}

/// `p - opening(p)` with a square of half-width `half` (px): erosion (minimum) then dilation
/// (maximum), each separable into a row pass and a column pass. Borders are clamped.
fn white_tophat(p: &[f32], width: usize, height: usize, half: usize) -> Vec<f32> {
    let eroded = separable(p, width, height, |line, out| {
        running(line, out, half, f32::INFINITY, f32::min)
    });
    let opened = separable(&eroded, width, height, |line, out| {
        running(line, out, half, f32::NEG_INFINITY, f32::max)
    });
    p.par_iter()
        .zip(&opened)
        .map(|(a, b)| (a - b).max(0.0))
        .collect()
}

/// The minimum or maximum (`pick`, with `identity` its neutral value: infinity for the
/// minimum) over the window `[i - half, i + half]` of each sample (clamped at the ends), in
/// three `pick`s per sample whatever the window (van Herk / Gil-Werman): within blocks of the
/// window's length, running values from each block's start (`ahead`) and from its end
/// (`behind`); a window spans at most two blocks, and its value is `behind` at its first
/// sample picked with `ahead` at its last.
fn running(
    line: &[f32],
    out: &mut [f32],
    half: usize,
    identity: f32,
    pick: impl Fn(f32, f32) -> f32,
) {
    let window = 2 * half + 1;
    // The line padded by `half` neutral samples each side, to whole blocks.
    let padded_len = (line.len() + 2 * half).div_ceil(window) * window;
    let mut padded = vec![identity; padded_len];
    padded[half..half + line.len()].copy_from_slice(line);
    let mut ahead = padded.clone();
    let mut behind = padded;
    for block in ahead.chunks_mut(window) {
        for k in 1..block.len() {
            block[k] = pick(block[k - 1], block[k]);
        }
    }
    for block in behind.chunks_mut(window) {
        for k in (0..block.len() - 1).rev() {
            block[k] = pick(block[k], block[k + 1]);
        }
    }
    // Output `i` is the window of padded samples `i ..= i + 2 half`.
    for (i, o) in out.iter_mut().enumerate() {
        *o = pick(behind[i], ahead[i + 2 * half]);
    }
}

/// Applies the 1-D filter `f` along every row, then along every column.
fn separable(
    data: &[f32],
    width: usize,
    height: usize,
    f: impl Fn(&[f32], &mut [f32]) + Sync,
) -> Vec<f32> {
    let mut rows = vec![0.0f32; data.len()];
    rows.par_chunks_mut(width)
        .zip(data.par_chunks(width))
        .for_each(|(out, line)| f(line, out));
    // Columns are filtered as rows of the transpose.
    let transposed = transpose(&rows, width, height);
    let mut cols = vec![0.0f32; data.len()];
    cols.par_chunks_mut(height)
        .zip(transposed.par_chunks(height))
        .for_each(|(out, line)| f(line, out));
    transpose(&cols, height, width)
}

/// The transpose of the row-major `width x height` image `data` (`height x width`), made in
/// strips of its rows in parallel: each strip reads a short run of every input row, so the
/// reads stay in cache where a plain column walk misses on every pixel.
fn transpose(data: &[f32], width: usize, height: usize) -> Vec<f32> {
    const STRIP: usize = 16;
    let mut out = vec![0.0f32; data.len()];
    out.par_chunks_mut(STRIP * height)
        .enumerate()
        .for_each(|(s, strip)| {
            let u0 = s * STRIP;
            for (v, line) in data.chunks_exact(width).enumerate() {
                for (k, &x) in line[u0..].iter().take(STRIP).enumerate() {
                    strip[v + height * k] = x;
                }
            }
        });
    out
}

/// Gaussian smoothing with standard deviation `sigma` (px), clamped borders.
fn gaussian_smooth(data: &[f32], width: usize, height: usize, sigma: f64) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil() as usize;
    let taps: Vec<f64> = (0..=2 * radius)
        .map(|k| {
            let x = k as f64 - radius as f64;
            (-x * x / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    let sum: f64 = taps.iter().sum();
    let taps: Vec<f32> = taps.iter().map(|t| (t / sum) as f32).collect();
    separable(data, width, height, |line, out| {
        let n = line.len();
        for (i, o) in out.iter_mut().enumerate() {
            *o = if i >= radius && i + radius < n {
                // Away from the ends: the window as it is (the same sum as the clamped one).
                taps.iter()
                    .zip(&line[i - radius..=i + radius])
                    .map(|(t, x)| t * x)
                    .sum()
            } else {
                taps.iter()
                    .enumerate()
                    .map(|(k, t)| t * line[(i + k).saturating_sub(radius).min(n - 1)])
                    .sum()
            };
        }
    })
}

/// The spread of `s` over the pixels that are not black in `p` (`p == black`: outside the
/// field of view): 1.4826 times the median absolute deviation (the standard deviation for
/// Gaussian values), from every 3rd pixel.
fn spread(s: &[f32], p: &[f32], black: f32) -> f64 {
    let mut values: Vec<f32> = s
        .iter()
        .zip(p)
        .step_by(3)
        .filter(|(_, p)| **p != black)
        .map(|(s, _)| *s)
        .collect();
    let Some(mid) = median(&mut values) else {
        return f64::MIN_POSITIVE;
    };
    let mut dev: Vec<f32> = values.iter().map(|v| (v - mid).abs()).collect();
    let mad = median(&mut dev).unwrap_or(0.0);
    (1.4826 * f64::from(mad)).max(f64::MIN_POSITIVE)
}

/// The median (upper middle) of `values`, reordering them; `None` when empty.
fn median(values: &mut [f32]) -> Option<f32> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    Some(*values.select_nth_unstable_by(mid, f32::total_cmp).1)
}

/// Inner and outer radius (px) of the ring around a bead `d` px across on which its
/// background is measured; the disc inside the inner radius holds the bead and its blur.
fn ring_radii(d: f64) -> (f64, f64) {
    let r_in = 0.5 * d + 1.5;
    (r_in, r_in + 1.5)
}

/// The pixels `(position, distance from centre, value)` of `t` in the square around `centre`
/// that holds the ring of [`ring_radii`]; `None` when that square leaves the image.
fn around(
    t: &[f32],
    width: usize,
    height: usize,
    centre: DVec2,
    d: f64,
) -> Option<Vec<(DVec2, f64, f64)>> {
    let r_out = ring_radii(d).1;
    let (lo_u, hi_u) = ((centre.x - r_out).floor(), (centre.x + r_out).ceil());
    let (lo_v, hi_v) = ((centre.y - r_out).floor(), (centre.y + r_out).ceil());
    if lo_u < 0.0 || lo_v < 0.0 || hi_u >= width as f64 || hi_v >= height as f64 {
        return None;
    }
    let mut out = Vec::new();
    for v in lo_v as usize..=hi_v as usize {
        for u in lo_u as usize..=hi_u as usize {
            let x = DVec2::new(u as f64, v as f64);
            out.push((x, (x - centre).length(), f64::from(t[u + width * v])));
        }
    }
    Some(out)
}

/// The median of `t` on the ring of [`ring_radii`] about `centre`.
fn ring_median(t: &[f32], width: usize, height: usize, centre: DVec2, d: f64) -> Option<f64> {
    let (r_in, r_out) = ring_radii(d);
    let mut ring: Vec<f32> = around(t, width, height, centre, d)?
        .into_iter()
        .filter(|(_, r, _)| *r > r_in && *r <= r_out)
        .map(|(_, _, t)| t as f32)
        .collect();
    median(&mut ring).map(f64::from)
}

/// Per pixel: the blob response `max(0, -lambda_max)` (the smaller curvature of a bright
/// blob; the Hessian's eigenvalues are both negative there) and the roundness
/// `lambda_max / lambda_min` (0 where not a blob).
fn blob_response(s: &[f32], width: usize, height: usize) -> (Vec<f32>, Vec<f32>) {
    let mut response = vec![0.0f32; s.len()];
    let mut roundness = vec![0.0f32; s.len()];
    response
        .par_chunks_mut(width)
        .zip(roundness.par_chunks_mut(width))
        .enumerate()
        .filter(|(v, _)| *v > 0 && *v + 1 < height)
        .for_each(|(v, (resp, round))| {
            let at = |u: usize, v: usize| s[u + width * v];
            for u in 1..width - 1 {
                let c = at(u, v);
                let dxx = at(u + 1, v) - 2.0 * c + at(u - 1, v);
                let dyy = at(u, v + 1) - 2.0 * c + at(u, v - 1);
                let dxy = (at(u + 1, v + 1) - at(u + 1, v - 1) - at(u - 1, v + 1)
                    + at(u - 1, v - 1))
                    / 4.0;
                let mean = (dxx + dyy) / 2.0;
                let dev = (((dxx - dyy) / 2.0).powi(2) + dxy * dxy).sqrt();
                let (l_max, l_min) = (mean + dev, mean - dev);
                if l_max < 0.0 {
                    resp[u] = -l_max;
                    round[u] = l_max / l_min;
                }
            }
        });
    (response, roundness)
}

/// The centroid of `T` less its local background (the median on the ring of [`ring_radii`])
/// inside the ring's inner disc about the current estimate, re-centred three times from
/// `seed`. `None` when the ring leaves the image, the disc holds no weight, or the centre
/// drifts further than one diameter from the seed.
fn centroid(t: &[f32], width: usize, height: usize, seed: DVec2, d: f64) -> Option<DVec2> {
    let r_in = ring_radii(d).0;
    let mut centre = seed;
    for _ in 0..3 {
        let background = ring_median(t, width, height, centre, d)?;
        let (mut sum, mut weight) = (DVec2::ZERO, 0.0);
        for (x, r, t) in around(t, width, height, centre, d)? {
            if r <= r_in {
                let w = (t - background).max(0.0);
                sum += w * x;
                weight += w;
            }
        }
        if weight <= 0.0 {
            return None;
        }
        centre = sum / weight;
    }
    ((centre - seed).length() <= d).then_some(centre)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 96 x 80 image: a bright field with a vertical step (a cortical edge: the right part
    /// transmits 40 %), a thin dark line, and dark discs of `diameter` px at `centres`, each
    /// pixel the mean of 8 x 8 sub-samples, with 0.5 % Gaussian noise.
    fn scene(centres: &[DVec2], diameter: f64) -> (Vec<f32>, usize, usize) {
        use rand_chacha::ChaCha8Rng;
        use rand_chacha::rand_core::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(1.0, 0.005).unwrap();
        let (w, h) = (96usize, 80usize);
        let mut img = vec![0.0f32; w * h];
        for v in 0..h {
            for u in 0..w {
                let mut sum = 0.0;
                for sv in 0..8 {
                    for su in 0..8 {
                        let x = DVec2::new(
                            u as f64 + (su as f64 + 0.5) / 8.0 - 0.5,
                            v as f64 + (sv as f64 + 0.5) / 8.0 - 0.5,
                        );
                        let mut p: f64 = if x.x > 48.3 { 0.9 } else { 0.0 };
                        if (x.y - 12.0).abs() < 0.8 && x.x > 5.0 && x.x < 90.0 {
                            p += 0.8;
                        }
                        if centres.iter().any(|c| (x - *c).length() < diameter / 2.0) {
                            p += 0.6;
                        }
                        sum += (-p).exp() * 3000.0;
                    }
                }
                img[u + w * v] = (sum / 64.0 * noise.sample(&mut rng)) as f32;
            }
        }
        (img, w, h)
    }

    #[test]
    fn finds_beads_with_sub_pixel_centres_and_ignores_edges_and_lines() {
        // One bead in the open, one across the step, one close to the dark line.
        let centres = [
            DVec2::new(24.3, 40.6),
            DVec2::new(48.7, 55.2),
            DVec2::new(70.45, 19.1),
        ];
        let (img, w, h) = scene(&centres, 6.0);
        let found = detect_beads(&img, w, h, &DetectSettings::for_diameter(6.0));
        assert_eq!(found.len(), 3, "{found:?}");
        for c in centres {
            let best = found
                .iter()
                .map(|f| (f.centre - c).length())
                .fold(f64::INFINITY, f64::min);
            assert!(best < 0.15, "bead {c}: nearest detection {best:.3} px away");
        }
        assert!(
            found
                .iter()
                .all(|f| f.roundness > 0.6 && f.confidence > 0.5)
        );
    }

    #[test]
    fn tiny_beads_of_1_5_px_are_found() {
        let centres = [DVec2::new(30.2, 30.7), DVec2::new(60.6, 50.4)];
        let (img, w, h) = scene(&centres, 1.6);
        let found = detect_beads(&img, w, h, &DetectSettings::for_diameter(1.6));
        assert_eq!(found.len(), 2, "{found:?}");
        for (f, c) in found.iter().zip([centres[0], centres[1]]) {
            let best = found
                .iter()
                .map(|f| (f.centre - c).length())
                .fold(f64::INFINITY, f64::min);
            assert!(best < 0.1, "bead {c}: {best:.3} px ({f:?})");
        }
    }

    #[test]
    fn bad_sizes_give_nothing() {
        let s = DetectSettings::for_diameter(6.0);
        assert!(detect_beads(&[1.0; 10], 5, 3, &s).is_empty());
        assert!(detect_beads(&[1.0; 100], 10, 10, &s).is_empty());
        let nan = DetectSettings::for_diameter(f64::NAN);
        assert!(detect_beads(&vec![1.0; 64 * 64], 64, 64, &nan).is_empty());
    }

    #[test]
    fn projected_size_follows_the_depth() {
        let cam = Camera::new(
            glam::DMat3::from_cols(
                DVec3::new(1000.0, 0.0, 0.0),
                DVec3::new(0.0, 1000.0, 0.0),
                DVec3::new(50.0, 50.0, 1.0),
            ),
            glam::DMat3::IDENTITY,
            DVec3::ZERO,
            100,
            100,
        )
        .unwrap();
        let d = bead_diameter_px(&cam, 1.5, DVec3::new(0.0, 0.0, 500.0)).unwrap();
        assert!((d - 3.0).abs() < 1e-12);
        assert!(bead_diameter_px(&cam, 1.5, DVec3::new(0.0, 0.0, -5.0)).is_none());
    }

    #[test]
    fn running_extremes_and_transpose_match_their_plain_definitions() {
        // Deterministic values with ties and both signs; lines shorter than the window too.
        let value = |k: usize| ((k * 7919) % 23) as f32 - 11.0;
        for n in [1, 2, 5, 13, 14, 40] {
            let line: Vec<f32> = (0..n).map(value).collect();
            for half in [1, 3, 6] {
                let mut fast = vec![0.0; n];
                running(&line, &mut fast, half, f32::INFINITY, f32::min);
                let mut fast_max = vec![0.0; n];
                running(&line, &mut fast_max, half, f32::NEG_INFINITY, f32::max);
                for i in 0..n {
                    let window = &line[i.saturating_sub(half)..=(i + half).min(n - 1)];
                    let lo = window.iter().copied().fold(f32::INFINITY, f32::min);
                    let hi = window.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    assert_eq!((fast[i], fast_max[i]), (lo, hi), "n {n} half {half} i {i}");
                }
            }
        }
        let (w, h) = (37, 5);
        let image: Vec<f32> = (0..w * h).map(value).collect();
        let t = transpose(&image, w, h);
        for v in 0..h {
            for u in 0..w {
                assert_eq!(t[v + h * u], image[u + w * v]);
            }
        }
    }
}
