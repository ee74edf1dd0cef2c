//! The biplane X-ray simulator: renders one fluoroscopy frame of the phantom from its fine
//! grids (never from the CT) with a model deliberately unlike the registration's DRR:
//! polychromatic Beer-Lambert transmission (beam hardening) through soft tissue, bone
//! material and analytic steel balls, scatter as a blurred fraction of the primary, the anode
//! heel gradient, quantum noise, detector blur, image-intensifier vignetting, a circular field
//! of view and 12-bit quantisation. Bone is dark and air bright, as on a real fluoroscope.

use glam::{DMat3, DVec2, DVec3, Vec3};
use rayon::prelude::*;

use super::anatomy::BEAD_RADIUS_MM;
use super::carm::CArmView;
use super::rng::Rng;
use super::spectrum::Spectrum;
use super::variant::AcquisitionVariation;
use super::voxelize::{DensityGrid, DistanceGrid, Grid};
use crate::metric::blur::gaussian_blur;
use crate::model::{Pose, Ray};

/// Largest detector value (12-bit).
pub const MAX_DN: u16 = 4095;

/// What is in the beam for one exposure: the soft tissue and bones (each its grid and pose,
/// CT -> lab) and the beads' centres in the lab (mm).
#[derive(Debug, Clone)]
pub struct Scene<'a> {
    /// The soft-tissue envelope and its pose.
    pub envelope: (&'a DistanceGrid, Pose),
    /// The bones and their poses.
    pub bones: Vec<(&'a DensityGrid, Pose)>,
    /// Bead centres (lab, mm).
    pub beads_lab: Vec<DVec3>,
}

/// Detector and image-chain parameters.
#[derive(Debug, Clone)]
pub struct Detector {
    /// Rays per pixel along each image axis (their transmissions are averaged).
    pub supersample: usize,
    /// Sub-rays per axis for pixels whose ray passes near a steel bead.
    pub bead_supersample: usize,
    /// Detected quanta per pixel in the open field: sets the quantum noise.
    pub quanta_per_pixel: f64,
    /// Scatter reaching the detector as a fraction of the (blurred) primary.
    pub scatter_fraction: f64,
    /// Standard deviation of the scatter blur at the detector (mm).
    pub scatter_sigma_mm: f64,
    /// Standard deviation of the detector blur (px).
    pub blur_px: f64,
    /// Relative intensity change across the image along the heel direction.
    pub heel: f64,
    /// Relative intensity loss at the edge of the circular field (vignetting).
    pub vignetting: f64,
    /// Detector value of the unattenuated beam at the image centre.
    pub open_field_dn: f64,
    /// Detector value outside the circular field.
    pub outside_dn: f64,
}

impl Detector {
    /// Parameters for images `width_px` pixels wide over the same field (pixels are square,
    /// so the width alone sets a pixel's share of the field, whatever the height): the quanta
    /// per pixel grow with the pixel area, the blur is about 0.25 mm at the detector (at least
    /// 0.6 px, which also hides the aliasing of one ray per pixel in small images).
    pub fn for_width(width_px: u32) -> Self {
        let scale = 1024.0 / f64::from(width_px);
        Self {
            supersample: 1,
            bead_supersample: 4,
            quanta_per_pixel: 6000.0 * scale * scale,
            scatter_fraction: 0.12,
            scatter_sigma_mm: 25.0,
            blur_px: (0.7 / scale).max(0.6),
            heel: 0.10,
            vignetting: 0.12,
            open_field_dn: 3600.0,
            outside_dn: 40.0,
        }
    }
}

impl Detector {
    /// These parameters with `acquisition`'s noise and scatter: the quanta per pixel and the
    /// scatter fraction times its factors (1 leaves them as they are).
    pub fn varied(self, acquisition: &AcquisitionVariation) -> Self {
        Self {
            quanta_per_pixel: self.quanta_per_pixel * acquisition.quanta_scale,
            scatter_fraction: self.scatter_fraction * acquisition.scatter_scale,
            ..self
        }
    }
}

/// A ray in an axis-aligned grid's index space: `index(s) = origin + dir * s` for `s` in mm
/// along the lab ray.
struct GridRay {
    origin: Vec3,
    dir: Vec3,
}

/// Maps a lab ray into the index space of `grid` placed by `pose` (CT -> lab).
fn grid_ray(ray: &Ray, grid: &Grid, pose_inv: &Pose) -> GridRay {
    let o = (pose_inv.apply(ray.origin) - grid.origin) / grid.spacing;
    let d = pose_inv.apply_vector(ray.direction) / grid.spacing;
    GridRay {
        origin: o.as_vec3(),
        dir: d.as_vec3(),
    }
}

/// The range of `s` (mm) over which the index-space ray stays inside `[0, n - 1]` on every
/// axis; `None` when it misses the grid.
fn clip(r: &GridRay, dims: [usize; 3]) -> Option<(f32, f32)> {
    let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
    for (a, n) in dims.iter().enumerate() {
        let max = (n - 1) as f32;
        let (o, d) = (r.origin[a], r.dir[a]);
        if d.abs() < 1e-12 {
            if o < 0.0 || o > max {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((0.0 - o) / d, (max - o) / d);
        lo = lo.max(t0.min(t1));
        hi = hi.min(t0.max(t1));
    }
    (lo < hi).then_some((lo, hi))
}

/// Trilinear interpolation of `fetch` at index-space point `p` (inside `[0, n - 1]^3`).
#[inline]
fn trilinear(p: Vec3, dims: [usize; 3], fetch: impl Fn(usize) -> f32) -> f32 {
    let [nx, ny, nz] = dims;
    // Casting truncates towards zero, which is floor for the non-negative indices here.
    let i = (p.x.max(0.0) as usize).min(nx.saturating_sub(2));
    let j = (p.y.max(0.0) as usize).min(ny.saturating_sub(2));
    let k = (p.z.max(0.0) as usize).min(nz.saturating_sub(2));
    let (fx, fy, fz) = (p.x - i as f32, p.y - j as f32, p.z - k as f32);
    let base = i + nx * (j + ny * k);
    let (sx, sy) = (1, nx);
    let sz = nx * ny;
    let c00 = fetch(base) * (1.0 - fx) + fetch(base + sx) * fx;
    let c10 = fetch(base + sy) * (1.0 - fx) + fetch(base + sy + sx) * fx;
    let c01 = fetch(base + sz) * (1.0 - fx) + fetch(base + sz + sx) * fx;
    let c11 = fetch(base + sz + sy) * (1.0 - fx) + fetch(base + sz + sy + sx) * fx;
    let c0 = c00 * (1.0 - fy) + c10 * fy;
    let c1 = c01 * (1.0 - fy) + c11 * fy;
    c0 * (1.0 - fz) + c1 * fz
}

/// Path length (mm) of bone material along the ray through one bone's density grid.
fn bone_path(ray: &Ray, grid: &DensityGrid, pose_inv: &Pose) -> f64 {
    let r = grid_ray(ray, &grid.grid, pose_inv);
    let Some((s0, s1)) = clip(&r, grid.grid.dims) else {
        return 0.0;
    };
    let h = grid.grid.spacing.x as f32;
    let dims = grid.grid.dims;
    let mut sum = 0.0f32;
    let mut s = s0 + h * 0.5;
    while s < s1 {
        let p = r.origin + r.dir * s;
        if grid.occupied(p) {
            sum += trilinear(p, dims, |n| f32::from(grid.data[n]));
        }
        s += h;
    }
    f64::from(sum * h / 255.0)
}

/// Path length (mm) inside the soft-tissue envelope along the ray, by sphere tracing the
/// stored signed distance: far from the skin the distance itself is a safe step (shrunk by
/// 1/sqrt(3) because trilinear interpolation can steepen a 1-Lipschitz field that much); near
/// it, steps of one grid spacing with the crossing placed by linear interpolation.
fn envelope_path(ray: &Ray, grid: &DistanceGrid, pose_inv: &Pose) -> Option<f64> {
    let r = grid_ray(ray, &grid.grid, pose_inv);
    let (s0, s1) = clip(&r, grid.grid.dims)?;
    let h = grid.grid.spacing.x as f32;
    let dims = grid.grid.dims;
    let sample = |s: f32| trilinear(r.origin + r.dir * s, dims, |n| grid.data[n]);
    let mut inside = 0.0f32;
    let mut s = s0;
    let mut d0 = sample(s);
    while s < s1 {
        let step = (d0.abs() * 0.57).max(h).min(s1 - s);
        let d1 = sample(s + step);
        inside += match (d0 < 0.0, d1 < 0.0) {
            (true, true) => step,
            (false, false) => 0.0,
            (true, false) => step * d0 / (d0 - d1),
            (false, true) => step * d1 / (d1 - d0),
        };
        d0 = d1;
        s += step;
    }
    Some(f64::from(inside))
}

/// Chord (mm) of a bead of centre `c` cut by the ray.
fn bead_chord(ray: &Ray, c: DVec3) -> f64 {
    let w = c - ray.origin;
    let along = w.dot(ray.direction);
    let miss2 = w.length_squared() - along * along;
    let r2 = BEAD_RADIUS_MM * BEAD_RADIUS_MM;
    if miss2 < r2 {
        2.0 * (r2 - miss2).sqrt()
    } else {
        0.0
    }
}

/// The scene with its poses inverted and the camera's back-projection computed once per
/// exposure.
struct Prepared<'a> {
    view: &'a CArmView,
    envelope: (&'a DistanceGrid, Pose),
    bones: Vec<(&'a DensityGrid, Pose)>,
    beads: &'a [DVec3],
    source: DVec3,
    /// Pixel (u, v, 1) -> lab ray direction: `R^T K^-1`.
    back_project: DMat3,
    focal_px: f64,
}

impl<'a> Prepared<'a> {
    fn new(scene: &'a Scene<'a>, view: &'a CArmView) -> Self {
        let cam = &view.camera;
        Self {
            view,
            envelope: (scene.envelope.0, scene.envelope.1.inverse()),
            bones: scene.bones.iter().map(|(g, p)| (*g, p.inverse())).collect(),
            beads: &scene.beads_lab,
            source: cam.center(),
            back_project: cam.r.transpose() * cam.k.inverse(),
            focal_px: cam.focal_px().x,
        }
    }

    /// The ray from the source that the image intensifier shows at pixel position `px`: the
    /// pinhole ray ([`Camera::ray`]) through its undistorted position
    /// ([`CArmView::undistorted`]), so pincushion distortion moves bones and beads alike.
    ///
    /// [`Camera::ray`]: crate::model::Camera::ray
    fn ray(&self, px: DVec2) -> Ray {
        let px = self.view.undistorted(px);
        Ray {
            origin: self.source,
            direction: (self.back_project * px.extend(1.0)).normalize(),
        }
    }

    /// Primary transmission (0..1) through pixel position `px`.
    fn primary(&self, px: DVec2, det: &Detector, spectrum: &Spectrum) -> f64 {
        let ray = self.ray(px);
        let Some(envelope) = envelope_path(&ray, self.envelope.0, &self.envelope.1) else {
            return 1.0;
        };
        let bone: f64 = self
            .bones
            .iter()
            .map(|(g, inv)| bone_path(&ray, g, inv))
            .sum();
        // Beads: sub-rays over the pixel for any bead the central ray passes close to.
        let footprint = |c: DVec3| (c - ray.origin).length() / self.focal_px;
        let near = self.beads.iter().any(|c| {
            let w = *c - ray.origin;
            let along = w.dot(ray.direction);
            let miss = (w.length_squared() - along * along).max(0.0).sqrt();
            miss < BEAD_RADIUS_MM + footprint(*c)
        });
        let mut steel = Vec::new();
        if near {
            let n = det.bead_supersample;
            let pitch = 1.0 / (det.supersample * n) as f64;
            for a in 0..n {
                for b in 0..n {
                    let off = DVec2::new(a as f64 + 0.5, b as f64 + 0.5) * pitch
                        - DVec2::splat(0.5 / det.supersample as f64);
                    let sub = self.ray(px + off);
                    steel.push(self.beads.iter().map(|c| bead_chord(&sub, *c)).sum());
                }
            }
        }
        let mean_steel = steel.iter().sum::<f64>() / steel.len().max(1) as f64;
        let soft = (envelope - bone - mean_steel).max(0.0);
        spectrum.transmission(soft, bone, &steel)
    }
}

/// Renders one frame of `view` as 12-bit values in 16-bit words (`data[u + width * v]`).
/// `seed` fixes the noise; the result does not depend on the thread count.
pub fn render(
    view: &CArmView,
    scene: &Scene,
    det: &Detector,
    spectrum: &Spectrum,
    seed: u64,
) -> Vec<u16> {
    let (w, h) = (view.camera.width as usize, view.camera.height as usize);
    let prepared = Prepared::new(scene, view);
    let ss = det.supersample.max(1);
    let mut primary = vec![0.0f32; w * h];
    primary.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        for (u, out) in row.iter_mut().enumerate() {
            let mut sum = 0.0;
            for a in 0..ss {
                for b in 0..ss {
                    let off = (DVec2::new(a as f64, b as f64) + 0.5) / ss as f64 - 0.5;
                    let px = DVec2::new(u as f64, v as f64) + off;
                    sum += prepared.primary(px, det, spectrum);
                }
            }
            *out = (sum / (ss * ss) as f64) as f32;
        }
    });
    let scatter = blurred_downsampled(&primary, w, h, det.scatter_sigma_mm / view.pixel_mm);
    let mut signal: Vec<f32> = primary
        .iter()
        .zip(&scatter)
        .map(|(p, s)| p + det.scatter_fraction as f32 * s)
        .collect();
    add_quantum_noise(&mut signal, view, det, seed);
    gaussian_blur(&mut signal, [w, h, 1], [det.blur_px, det.blur_px, 0.0]);
    quantise(&signal, view, det)
}

/// The incident beam's relative intensity at pixel `(u, v)` from the anode heel effect.
fn heel_gain(view: &CArmView, det: &Detector, u: usize, v: usize) -> f64 {
    let p = DVec2::new(u as f64, v as f64) - view.fov_centre;
    1.0 + det.heel * p.dot(view.heel_direction) / (2.0 * view.fov_radius_px)
}

/// Multiplies in the heel gradient and draws the detected quanta (Gaussian approximation of
/// Poisson counts, which are in the hundreds or more everywhere in the field); the result is
/// back in units of the open-field signal.
fn add_quantum_noise(signal: &mut [f32], view: &CArmView, det: &Detector, seed: u64) {
    let w = view.camera.width as usize;
    signal.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        let mut rng = Rng::derive(seed, v as u64);
        for (u, s) in row.iter_mut().enumerate() {
            let quanta = f64::from(*s) * heel_gain(view, det, u, v) * det.quanta_per_pixel;
            let counted = (quanta + quanta.sqrt() * rng.normal()).max(0.0);
            *s = (counted / det.quanta_per_pixel) as f32;
        }
    });
}

/// Vignetting, the circular field and 12-bit quantisation.
fn quantise(signal: &[f32], view: &CArmView, det: &Detector) -> Vec<u16> {
    let w = view.camera.width as usize;
    signal
        .par_iter()
        .enumerate()
        .map(|(n, s)| {
            let p = DVec2::new((n % w) as f64, (n / w) as f64);
            let r = (p - view.fov_centre).length() / view.fov_radius_px;
            // A soft edge two pixels wide, as an image intensifier's.
            let edge = ((1.0 - r) * view.fov_radius_px / 2.0 + 0.5).clamp(0.0, 1.0);
            let inside = f64::from(*s) * det.open_field_dn * (1.0 - det.vignetting * r * r);
            let dn = edge * inside + (1.0 - edge) * det.outside_dn;
            dn.round().clamp(0.0, f64::from(MAX_DN)) as u16
        })
        .collect()
}

/// A wide Gaussian blur (sigma in pixels) computed on a coarser image and interpolated back:
/// scatter is smooth, so this is as good as blurring the full image and much cheaper.
fn blurred_downsampled(image: &[f32], w: usize, h: usize, sigma_px: f64) -> Vec<f32> {
    let q = (w / 128).max(1);
    let (cw, ch) = (w.div_ceil(q), h.div_ceil(q));
    let mut coarse = vec![0.0f32; cw * ch];
    let mut count = vec![0.0f32; cw * ch];
    for (n, v) in image.iter().enumerate() {
        let c = (n % w) / q + cw * ((n / w) / q);
        coarse[c] += v;
        count[c] += 1.0;
    }
    for (c, n) in coarse.iter_mut().zip(&count) {
        *c /= n.max(1.0);
    }
    let s = sigma_px / q as f64;
    gaussian_blur(&mut coarse, [cw, ch, 1], [s, s, 0.0]);
    let at = |x: usize, y: usize| coarse[x.min(cw - 1) + cw * y.min(ch - 1)];
    (0..w * h)
        .map(|n| {
            // Coarse cell centres sit at (c + 0.5) q - 0.5 in full pixels.
            let x = (((n % w) as f32 + 0.5) / q as f32 - 0.5).max(0.0);
            let y = (((n / w) as f32 + 0.5) / q as f32 - 0.5).max(0.0);
            let (x0, y0) = (x as usize, y as usize);
            let (fx, fy) = (x - x0 as f32, y - y0 as f32);
            let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
            let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
            top * (1.0 - fy) + bottom * fy
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::carm::biplane_views;
    use super::super::variant::Variant;
    use super::super::voxelize::Grid;
    use super::*;

    /// The centroid (px) of what is clearly darker (by 100) than the median within `r` px of
    /// `near` in `image`, weighted by how much darker: a bead on smooth tissue.
    fn dark_centroid(image: &[u16], w: usize, near: DVec2, r: f64) -> DVec2 {
        let window: Vec<(DVec2, f64)> = (0..image.len())
            .map(|n| {
                (
                    DVec2::new((n % w) as f64, (n / w) as f64),
                    f64::from(image[n]),
                )
            })
            .filter(|(p, _)| (*p - near).length() <= r)
            .collect();
        let mut values: Vec<f64> = window.iter().map(|(_, dn)| *dn).collect();
        values.sort_by(f64::total_cmp);
        let background = values[values.len() / 2] - 100.0;
        let (mut sum, mut weight) = (DVec2::ZERO, 0.0);
        for (p, dn) in window {
            let dark = (background - dn).max(0.0);
            sum += p * dark;
            weight += dark;
        }
        sum / weight
    }

    #[test]
    fn pincushion_moves_a_bead_radially_outward_by_the_modelled_amount() {
        let [mut ap, _] = biplane_views(256, &Variant::nominal()).unwrap();
        // A bead in a block of soft tissue, seen about 0.8 of the half width off centre.
        let bead = DVec3::new(100.0, 0.0, 0.0);
        let tissue = DistanceGrid {
            grid: Grid::covering(bead - 10.0, bead + 10.0, DVec3::splat(2.0)),
            data: vec![-10.0; 11 * 11 * 11],
        };
        let scene = Scene {
            envelope: (&tissue, Pose::IDENTITY),
            bones: Vec::new(),
            beads_lab: vec![bead],
        };
        let det = Detector {
            quanta_per_pixel: 1e12,
            ..Detector::for_width(256)
        };
        let spectrum = Spectrum::fluoroscopy();
        let pinhole = ap.camera.project(bead).unwrap();
        let seen = |view: &CArmView| {
            let image = render(view, &scene, &det, &spectrum, 1);
            dark_centroid(&image, 256, pinhole, 6.0)
        };
        let straight = seen(&ap);
        assert!(
            (straight - pinhole).length() < 0.2,
            "{straight} vs {pinhole}"
        );
        ap.pincushion_px = 8.0;
        let distorted = seen(&ap);
        // Where the model shows the pinhole point: r_seen - P (r_seen / half width)^3 = r.
        let (radial, half_width) = (pinhole - ap.fov_centre, 128.0);
        let mut r_seen = radial.length();
        for _ in 0..20 {
            r_seen = radial.length() + 8.0 * (r_seen / half_width).powi(3);
        }
        let expected = r_seen - radial.length();
        assert!(expected > 3.0, "{expected}");
        let shift = distorted - straight;
        let outward = shift.dot(radial.normalize());
        assert!(
            (outward - expected).abs() < 0.15 * expected,
            "{shift} vs {expected}"
        );
        assert!(shift.perp_dot(radial.normalize()).abs() < 0.2, "{shift}");
    }
}
