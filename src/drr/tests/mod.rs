//! Tests of the DRR module: bone model construction, ray geometry, the CPU renderer against
//! analytic line integrals and the Siddon reference, the GPU renderer against the CPU, ROIs and
//! batching. Volumes are small and oblique (rotated, anisotropic grids) so the index-space
//! transforms are exercised, not just the axis-aligned special case. This file holds the
//! helpers the test files share: a deterministic generator, cameras, oblique grids, the
//! Gaussian-blob model with its exact line integrals, and the shared GPU renderer.

mod batching;
mod bench;
mod bone_model;
mod checked;
mod geometry;
#[cfg(feature = "gpu")]
mod gpu;
mod integrals;
mod skipping;

use std::collections::BTreeMap;
use std::sync::OnceLock;

use glam::{DMat3, DMat4, DVec2, DVec3};

use super::bone_model::hu_to_mu;
use super::occupancy::Occupancy;
use super::*;
use crate::model::{BoneLabels, Volume};

/// Deterministic xorshift generator, so failures reproduce.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn unit(&mut self) -> DVec3 {
        DVec3::new(
            self.range(-1.0, 1.0),
            self.range(-1.0, 1.0),
            self.range(-1.0, 1.0),
        )
        .normalize()
    }
    fn rotation(&mut self, max_rad: f64) -> DMat3 {
        let axis = self.unit();
        DMat3::from_axis_angle(axis, self.range(-max_rad, max_rad))
    }
}

/// A pinhole camera at `from` looking at `target` (lab mm), square image of `size` pixels,
/// focal length `f` pixels, principal point at the image centre.
fn look_at(target: DVec3, from: DVec3, f: f64, size: u32) -> Camera {
    let forward = target - from;
    let across = if forward.normalize().x.abs() < 0.9 {
        DVec3::X
    } else {
        DVec3::Y
    };
    Camera::aimed(from, forward, across, f, size).unwrap()
}

/// An oblique index -> CT affine: `spacing`, then `rotation`, voxel (0,0,0) at `origin`.
fn oblique(rotation: DMat3, spacing: DVec3, origin: DVec3) -> DMat4 {
    DMat4::from_translation(origin) * DMat4::from_mat3(rotation) * DMat4::from_scale(spacing)
}

/// The ray through level pixel `(p, q)` of `camera` (pixel centre convention of the module).
fn level_ray(camera: &Camera, level: u32, p: u32, q: u32) -> crate::model::Ray {
    let f = f64::from(1u32 << level);
    let half = (f - 1.0) / 2.0;
    camera.ray(DVec2::new(f * f64::from(p) + half, f * f64::from(q) + half))
}

fn rel_l2(a: &[f32], b: &[f64]) -> f64 {
    let num: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - y).powi(2))
        .sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

fn max_abs(v: &[f32]) -> f32 {
    v.iter().fold(0.0f32, |m, x| m.max(x.abs()))
}

/// The GPU renderer on any adapter, shared by the tests; `None` (with the reason printed)
/// only when wgpu finds no adapter at all.
fn gpu() -> Option<&'static GpuRenderer> {
    static GPU: OnceLock<Option<GpuRenderer>> = OnceLock::new();
    GPU.get_or_init(|| match GpuRenderer::new(true) {
        Ok(g) => Some(g),
        Err(DrrError::NoGpu(reason)) => {
            println!("skipping GPU checks: {reason}");
            None
        }
        Err(e) => panic!("a GPU adapter exists but cannot be used: {e}"),
    })
    .as_ref()
}

// ---- a labelled CT ----------------------------------------------------------------------

/// A 20 x 16 x 12 CT (HU 0 = soft tissue) on an oblique anisotropic grid with bone label 3
/// (HU 1000) in the index box (5..=9, 4..=7, 3..=6) and label 5 in one other voxel.
fn labelled_ct() -> (Volume, BoneLabels) {
    let dims = [20, 16, 12];
    let affine = oblique(
        DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.4),
        DVec3::new(0.5, 0.8, 1.0),
        DVec3::new(-10.0, 5.0, 30.0),
    );
    let n = dims[0] * dims[1] * dims[2];
    let mut hu = vec![0.0f32; n];
    let mut labels = vec![0u16; n];
    for k in 3..=6 {
        for j in 4..=7 {
            for i in 5..=9 {
                let idx = i + 20 * (j + 16 * k);
                hu[idx] = 1000.0;
                labels[idx] = 3;
            }
        }
    }
    labels[15 + 20 * (10 + 16 * 8)] = 5;
    let ct = Volume::from_affine(dims, affine, hu).unwrap();
    let labels = BoneLabels {
        dims,
        index_to_ct: affine,
        data: labels,
        bones: BTreeMap::from([("radius".into(), 3), ("ulna".into(), 5)]),
    };
    (ct, labels)
}

// ---- the blob model ---------------------------------------------------------------------

/// An isotropic Gaussian blob in CT mm: `amp * exp(-|x - c|^2 / (2 sigma^2))` per mm.
struct Blob {
    centre: DVec3,
    sigma: f64,
    amp: f64,
}

/// A smooth "random-looking" attenuation: five Gaussian blobs (sigma 3.5 to 5 mm) on an
/// oblique anisotropic grid of about 0.7 mm, with at least 4 sigma of empty grid around each.
fn blob_model(rng: &mut Rng) -> (BoneModel, Vec<Blob>) {
    let dims = [64usize, 60, 68];
    let spacing = DVec3::new(0.75, 0.8, 0.7);
    let rotation = rng.rotation(1.0);
    let half = DVec3::new(31.5, 29.5, 33.5) * spacing;
    let affine = oblique(rotation, spacing, -(rotation * half));
    let blobs: Vec<Blob> = (0..5)
        .map(|_| Blob {
            centre: DVec3::new(
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
            ),
            sigma: rng.range(3.5, 5.0),
            amp: rng.range(0.01, 0.05),
        })
        .collect();
    let mut data = vec![0.0f32; dims[0] * dims[1] * dims[2]];
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let x = affine.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                let v: f64 = blobs
                    .iter()
                    .map(|b| {
                        b.amp * (-(x - b.centre).length_squared() / (2.0 * b.sigma * b.sigma)).exp()
                    })
                    .sum();
                data[i + dims[0] * (j + dims[1] * k)] = v as f32;
            }
        }
    }
    let volume = Volume::from_affine(dims, affine, data).unwrap();
    (BoneModel::from_attenuation(volume).unwrap(), blobs)
}

/// The exact line integral of the blobs along the lab ray of level pixel `(p, q)`.
fn blob_integral(blobs: &[Blob], pose: &Pose, ray: crate::model::Ray) -> f64 {
    let inv = pose.inverse();
    let o = inv.apply(ray.origin);
    let d = inv.apply_vector(ray.direction);
    blobs
        .iter()
        .map(|b| {
            let w = b.centre - o;
            let dist2 = (w - d * w.dot(d)).length_squared();
            b.amp
                * b.sigma
                * (2.0 * std::f64::consts::PI).sqrt()
                * (-dist2 / (2.0 * b.sigma * b.sigma)).exp()
        })
        .sum()
}

/// The exact line integrals of the blobs over the ROI of `request` (row-major).
fn blob_image(blobs: &[Blob], request: &DrrRequest) -> Vec<f64> {
    let roi = request.roi;
    let mut out = Vec::with_capacity(roi.pixel_count());
    for q in roi.y0..roi.y0 + roi.height {
        for p in roi.x0..roi.x0 + roi.width {
            let ray = level_ray(&request.camera, request.level, p, q);
            out.push(blob_integral(blobs, &request.pose, ray));
        }
    }
    out
}

/// Requests for the blob model at random poses (random rotation, a few mm of shift) seen by
/// two cameras, over the default ROIs at level 1.
fn blob_requests(rng: &mut Rng, model: &BoneModel, count: usize) -> Vec<DrrRequest> {
    let cameras = [
        look_at(DVec3::ZERO, DVec3::new(50.0, -800.0, 100.0), 1600.0, 512),
        look_at(DVec3::ZERO, DVec3::new(-800.0, 60.0, -80.0), 1500.0, 480),
    ];
    (0..count)
        .map(|n| {
            let pose = Pose::new(
                rng.rotation(std::f64::consts::PI),
                DVec3::new(
                    rng.range(-5.0, 5.0),
                    rng.range(-5.0, 5.0),
                    rng.range(-5.0, 5.0),
                ),
            )
            .unwrap();
            DrrRequest::with_default_roi(model, pose, cameras[n % 2], 1, 2.0).unwrap()
        })
        .collect()
}
