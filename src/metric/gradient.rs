//! Sobel image gradients (3x3, unnormalised), zero on the one-pixel border.

/// Horizontal (`gx`, +u) and vertical (`gy`, +v) gradients of an image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Gradients {
    /// d/du.
    pub gx: Vec<f32>,
    /// d/dv.
    pub gy: Vec<f32>,
}

impl Gradients {
    /// The gradient magnitude `sqrt(gx^2 + gy^2)` of every pixel (zero on the border); the
    /// app's edge overlay draws it.
    pub fn magnitude(&self) -> Vec<f32> {
        self.gx
            .iter()
            .zip(&self.gy)
            .map(|(gx, gy)| (gx * gx + gy * gy).sqrt())
            .collect()
    }
}

/// Sobel gradients of the `w` x `h` image `img`.
pub fn sobel(img: &[f32], w: usize, h: usize) -> Gradients {
    let mut gx = vec![0.0f32; w * h];
    let mut gy = vec![0.0f32; w * h];
    for v in 1..h.saturating_sub(1) {
        let (up, mid, down) = (
            &img[(v - 1) * w..v * w],
            &img[v * w..(v + 1) * w],
            &img[(v + 1) * w..(v + 2) * w],
        );
        for u in 1..w - 1 {
            gx[u + w * v] = (up[u + 1] - up[u - 1])
                + 2.0 * (mid[u + 1] - mid[u - 1])
                + (down[u + 1] - down[u - 1]);
            gy[u + w * v] =
                (down[u - 1] + 2.0 * down[u] + down[u + 1]) - (up[u - 1] + 2.0 * up[u] + up[u + 1]);
        }
    }
    Gradients { gx, gy }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_has_constant_gradient() {
        let (w, h) = (6, 5);
        let img: Vec<f32> = (0..w * h)
            .map(|i| (i % w) as f32 * 2.0 + (i / w) as f32)
            .collect();
        let g = sobel(&img, w, h);
        assert_eq!(g.gx[2 + w * 2], 16.0); // 8 * 2 per pixel
        assert_eq!(g.gy[2 + w * 2], 8.0);
        assert_eq!(g.gx[0], 0.0);
        let m = g.magnitude();
        assert_eq!(m[2 + w * 2], (16.0f32 * 16.0 + 8.0 * 8.0).sqrt());
        assert_eq!(m[0], 0.0);
    }
}
