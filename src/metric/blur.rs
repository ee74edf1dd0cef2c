//! Separable Gaussian blurring of images and volumes (f32, `data[i + nx * (j + ny * k)]`),
//! used by the tracker's image filters ([`crate::track::filters`]) and by the phantom (the
//! CT's mild blur, the simulator's scatter and detector blur). Edges are clamped (the border
//! value repeats), so a flat field stays flat.

use rayon::prelude::*;

/// Normalised Gaussian taps for a standard deviation of `sigma_px` samples, out to three
/// sigma; a single tap (no blur) below 0.05 px.
pub fn gaussian_kernel(sigma_px: f64) -> Vec<f32> {
    if sigma_px < 0.05 {
        return vec![1.0];
    }
    let radius = (3.0 * sigma_px).ceil() as i64;
    let taps: Vec<f64> = (-radius..=radius)
        .map(|x| (-(x * x) as f64 / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let sum: f64 = taps.iter().sum();
    taps.iter().map(|t| (t / sum) as f32).collect()
}

/// Blurs `data` (grid `dims`) along each axis with a Gaussian of `sigma` samples per axis.
pub fn gaussian_blur(data: &mut [f32], dims: [usize; 3], sigma: [f64; 3]) {
    for (axis, s) in sigma.iter().enumerate() {
        let kernel = gaussian_kernel(*s);
        if kernel.len() > 1 && dims[axis] > 1 {
            blur_axis(data, dims, axis, &kernel);
        }
    }
}

/// Convolves every line along `axis` with the odd-length `kernel` (clamped edges).
fn blur_axis(data: &mut [f32], dims: [usize; 3], axis: usize, kernel: &[f32]) {
    let [nx, ny, _] = dims;
    let stride = [1, nx, nx * ny][axis];
    let n = dims[axis];
    let r = (kernel.len() / 2) as isize;
    // Lines along `axis` are independent; a z-slab (x/y blur) or an x-column group (z blur)
    // is handed to each worker with a private copy of its lines.
    let slab = if axis == 2 { nx } else { nx * ny };
    let convolve = |line: &[f32], out: &mut [f32]| {
        for (i, o) in out.iter_mut().enumerate() {
            *o = kernel
                .iter()
                .enumerate()
                .map(|(t, w)| {
                    let j = (i as isize + t as isize - r).clamp(0, n as isize - 1) as usize;
                    w * line[j]
                })
                .sum();
        }
    };
    if axis == 2 {
        let src = data.to_vec();
        let cols: Vec<Vec<f32>> = (0..slab * ny)
            .into_par_iter()
            .map(|c| {
                let line: Vec<f32> = (0..n).map(|k| src[c + k * stride]).collect();
                let mut out = vec![0.0; n];
                convolve(&line, &mut out);
                out
            })
            .collect();
        for (c, col) in cols.iter().enumerate() {
            for (k, v) in col.iter().enumerate() {
                data[c + k * stride] = *v;
            }
        }
    } else {
        data.par_chunks_mut(slab).for_each(|plane| {
            let lines = if axis == 0 { ny } else { nx };
            let (line_step, lines_stride) = if axis == 0 { (1, nx) } else { (nx, 1) };
            let mut line = vec![0.0; n];
            let mut out = vec![0.0; n];
            for l in 0..lines {
                let base = l * lines_stride;
                for (i, v) in line.iter_mut().enumerate() {
                    *v = plane[base + i * line_step];
                }
                convolve(&line, &mut out);
                for (i, v) in out.iter().enumerate() {
                    plane[base + i * line_step] = *v;
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_keeps_mass_and_flat_fields() {
        let dims = [9, 7, 5];
        let mut d = vec![0.0f32; 9 * 7 * 5];
        d[4 + 9 * (3 + 7 * 2)] = 1.0;
        gaussian_blur(&mut d, dims, [1.0, 0.8, 0.6]);
        let sum: f32 = d.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4, "{sum}");
        assert!(d[4 + 9 * (3 + 7 * 2)] < 0.3 && d[5 + 9 * (3 + 7 * 2)] > 0.01);
        let mut flat = vec![2.5f32; 9 * 7 * 5];
        gaussian_blur(&mut flat, dims, [2.0, 2.0, 2.0]);
        assert!(flat.iter().all(|v| (v - 2.5).abs() < 1e-5));
    }
}
