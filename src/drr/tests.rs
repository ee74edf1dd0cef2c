//! Tests of the DRR module: bone model construction, ray geometry, the CPU renderer against
//! analytic line integrals and the Siddon reference, the GPU renderer against the CPU, ROIs and
//! batching. Volumes are small and oblique (rotated, anisotropic grids) so the index-space
//! transforms are exercised, not just the axis-aligned special case.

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

// ---- bone model -------------------------------------------------------------------------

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

/// The value of `model` at the voxel of index `(i, j, k)` of the CT it was cut from.
fn at_ct(model: &BoneModel, ct: &Volume, i: usize, j: usize, k: usize) -> f32 {
    let p = model
        .index_from_ct()
        .transform_point3(ct.ct_point(DVec3::new(i as f64, j as f64, k as f64)))
        .round();
    assert!(
        p.cmpge(DVec3::ZERO).all(),
        "CT voxel ({i}, {j}, {k}) outside the model"
    );
    model.volume().get(p.x as usize, p.y as usize, p.z as usize)
}

#[test]
fn hu_converts_to_attenuation_per_mm() {
    assert_eq!(hu_to_mu(0.0), 0.02);
    assert_eq!(hu_to_mu(-1000.0), 0.0);
    assert_eq!(hu_to_mu(-3000.0), 0.0);
    assert!((hu_to_mu(1000.0) - 0.04).abs() < 1e-8);
}

#[test]
fn crops_the_labelled_voxels_plus_margin_on_the_ct_grid() {
    let (ct, labels) = labelled_ct();
    let options = BoneModelOptions {
        margin_mm: 1.0,
        ..Default::default()
    };
    let m = BoneModel::from_labels(&ct, &labels, 3, &options).unwrap();
    // Margin in voxels: ceil(1 / 0.5) = 2, ceil(1 / 0.8) = 2, ceil(1 / 1) = 1, each raised to
    // the fewest a crop has (5, so the faces stay clear).
    assert_eq!(m.volume().dims, [5 + 10, 4 + 10, 4 + 10]);
    let corner = m.volume().ct_point(DVec3::ZERO);
    assert!((corner - ct.ct_point(DVec3::new(0.0, -1.0, -2.0))).length() < 1e-9);
    assert!((m.centroid_ct() - ct.ct_point(DVec3::new(7.0, 5.5, 4.5))).length() < 1e-9);
    assert!((at_ct(&m, &ct, 5, 4, 3) - 0.04).abs() < 1e-8);
    assert_eq!(
        at_ct(&m, &ct, 3, 2, 2),
        0.0,
        "soft tissue dropped by default"
    );
    assert_eq!(m.volume().get(0, 0, 0), 0.0, "outside the CT");

    let kept = BoneModel::from_labels(
        &ct,
        &labels,
        3,
        &BoneModelOptions {
            margin_mm: 1.0,
            keep_soft_tissue: true,
            bone_boost: 2.0,
            ..BoneModelOptions::default()
        },
    )
    .unwrap();
    assert!(
        (at_ct(&kept, &ct, 3, 2, 2) - 0.02).abs() < 1e-8,
        "soft tissue kept"
    );
    assert!(
        (at_ct(&kept, &ct, 5, 4, 3) - 0.08).abs() < 1e-8,
        "bone boosted"
    );
    assert_ne!(kept.id(), m.id());
    // The bounding box holds every corner.
    let [lo, hi] = m.bbox_ct();
    for c in m.corners_ct() {
        assert!(c.cmpge(lo - 1e-9).all() && c.cmple(hi + 1e-9).all());
    }
}

#[test]
fn displaced_tissue_leaves_the_excess_and_takes_in_the_rim() {
    let (mut ct, mut labels) = labelled_ct();
    let at = |i: usize, j: usize, k: usize| i + 20 * (j + 16 * k);
    ct.data[at(10, 5, 4)] = 500.0; // rim: half bone
    ct.data[at(4, 5, 4)] = 500.0; // rim, but touching another bone too
    labels.data[at(3, 5, 4)] = 5;
    ct.data[at(7, 8, 4)] = -50.0; // rim, below the displaced tissue
    ct.data[at(11, 5, 4)] = 500.0; // two voxels away: not rim
    let options = BoneModelOptions {
        margin_mm: 1.0,
        displaced: DisplacedTissue::Hu(0.0),
        ..Default::default()
    };
    let m = BoneModel::from_labels(&ct, &labels, 3, &options).unwrap();
    let v = |i: usize, j: usize, k: usize| at_ct(&m, &ct, i, j, k);
    assert!(
        (v(7, 5, 4) - 0.02).abs() < 1e-8,
        "bone: 0.04 - 0.02 of tissue"
    );
    assert!((v(10, 5, 4) - 0.01).abs() < 1e-8, "rim: its excess");
    assert_eq!(v(4, 5, 4), 0.0, "a rim voxel shared with another bone");
    assert_eq!(v(7, 8, 4), 0.0, "no negative excess");
    assert_eq!(v(11, 5, 4), 0.0, "beyond the rim");
    // The centroid is still that of the labelled voxels.
    assert!((m.centroid_ct() - ct.ct_point(DVec3::new(7.0, 5.5, 4.5))).length() < 1e-9);
    let plain = BoneModel::from_labels(
        &ct,
        &labels,
        3,
        &BoneModelOptions {
            margin_mm: 1.0,
            ..Default::default()
        },
    )
    .unwrap();
    let p = |i: usize, j: usize, k: usize| at_ct(&plain, &ct, i, j, k);
    assert!((p(7, 5, 4) - 0.04).abs() < 1e-8);
    assert_eq!(p(10, 5, 4), 0.0, "without it the rim is left out");
    // Auto: the rim (the shell one voxel around the bone) at 500 HU, one plane of soft tissue
    // at 40 HU beyond it, air in the rest of the margin: the median must skip both the rim
    // and the air to find 40.
    for k in 0..12 {
        for j in 0..16 {
            for i in 0..20 {
                let n = at(i, j, k);
                if labels.data[n] != 0 {
                    continue;
                }
                let shell = (4..=10).contains(&i) && (3..=8).contains(&j) && (2..=7).contains(&k);
                ct.data[n] = match (shell, i) {
                    (true, _) => 500.0,
                    (false, 11) => 40.0,
                    _ => -1000.0,
                };
            }
        }
    }
    let auto = BoneModel::from_labels(
        &ct,
        &labels,
        3,
        &BoneModelOptions {
            margin_mm: 1.0,
            displaced: DisplacedTissue::Auto,
            ..Default::default()
        },
    )
    .unwrap();
    let a = |i: usize, j: usize, k: usize| at_ct(&auto, &ct, i, j, k);
    let tissue = hu_to_mu(40.0);
    assert!(
        (a(7, 5, 4) - (0.04 - tissue)).abs() < 1e-7,
        "{}",
        a(7, 5, 4)
    );
    assert!(
        (a(10, 5, 4) - (0.03 - tissue)).abs() < 1e-7,
        "{}",
        a(10, 5, 4)
    );
    // Kept soft tissue is the displaced tissue: nothing subtracted.
    let kept = BoneModel::from_labels(
        &ct,
        &labels,
        3,
        &BoneModelOptions {
            margin_mm: 1.0,
            displaced: DisplacedTissue::Auto,
            keep_soft_tissue: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!((at_ct(&kept, &ct, 7, 5, 4) - 0.04).abs() < 1e-7);
}

#[test]
fn a_crop_reaching_past_the_ct_reads_zero_there() {
    let (ct, mut labels) = labelled_ct();
    labels.data[0] = 9; // voxel (0, 0, 0), at the CT corner
    let options = BoneModelOptions {
        margin_mm: 1.0,
        keep_soft_tissue: true,
        ..Default::default()
    };
    let m = BoneModel::from_labels(&ct, &labels, 9, &options).unwrap();
    assert_eq!(m.volume().dims, [11, 11, 11]);
    assert_eq!(m.volume().get(0, 0, 0), 0.0, "outside the CT");
    assert!(
        (at_ct(&m, &ct, 0, 0, 0) - 0.02).abs() < 1e-8,
        "the labelled voxel"
    );
    assert!(
        (at_ct(&m, &ct, 1, 1, 1) - 0.02).abs() < 1e-8,
        "CT soft tissue kept"
    );
    assert!((m.centroid_ct() - ct.ct_point(DVec3::ZERO)).length() < 1e-9);
}

#[test]
fn raw_bone_volumes_are_scaled_to_attenuation() {
    let mut data = vec![0.0f32; 8 * 8 * 8];
    data[3 + 8 * (4 + 8 * 5)] = 1000.0;
    data[4 + 8 * (4 + 8 * 5)] = -50.0; // negative raw values read as no attenuation
    let v = Volume::axis_aligned([8, 8, 8], DVec3::splat(0.5), DVec3::ZERO, data).unwrap();
    let m = BoneModel::from_raw_volume(&v, 5e-5, &BoneModelOptions::default()).unwrap();
    assert_eq!(m.volume().dims, [11, 11, 11]); // 1 voxel + 5 (2 mm raised to 5) on each side
    assert!((m.volume().get(5, 5, 5) - 0.05).abs() < 1e-8);
    assert_eq!(m.volume().get(6, 5, 5), 0.0);
    assert!((m.centroid_ct() - DVec3::new(1.5, 2.0, 2.5)).length() < 1e-9);
}

#[test]
fn bad_bone_input_is_an_error_not_a_panic() {
    let (ct, labels) = labelled_ct();
    let opts = BoneModelOptions::default();
    assert_eq!(
        BoneModel::from_labels(&ct, &labels, 42, &opts),
        Err(DrrError::LabelNotFound { label: 42 })
    );
    let mut shifted = labels.clone();
    shifted.index_to_ct = DMat4::IDENTITY;
    assert_eq!(
        BoneModel::from_labels(&ct, &shifted, 3, &opts),
        Err(DrrError::GridMismatch)
    );
    let negative = BoneModelOptions {
        margin_mm: -1.0,
        ..opts
    };
    assert!(matches!(
        BoneModel::from_labels(&ct, &labels, 3, &negative),
        Err(DrrError::BadOption(_))
    ));
    let zeros = Volume::axis_aligned([4, 4, 4], DVec3::ONE, DVec3::ZERO, vec![0.0; 64]).unwrap();
    assert_eq!(
        BoneModel::from_raw_volume(&zeros, 1.0, &opts),
        Err(DrrError::EmptyVolume)
    );
    assert!(matches!(
        BoneModel::from_raw_volume(&zeros, f32::NAN, &opts),
        Err(DrrError::BadOption(_))
    ));
    let flat = Volume::axis_aligned([4, 4, 1], DVec3::ONE, DVec3::ZERO, vec![1.0; 16]).unwrap();
    assert!(matches!(
        BoneModel::from_attenuation(flat),
        Err(DrrError::BadOption(_))
    ));
}

// ---- geometry and ROI -------------------------------------------------------------------

#[test]
fn ray_grid_follows_the_camera_rays_at_every_level() {
    let mut rng = Rng(7);
    let (ct, labels) = labelled_ct();
    let model = BoneModel::from_labels(&ct, &labels, 3, &BoneModelOptions::default()).unwrap();
    let pose = Pose::new(rng.rotation(3.0), DVec3::new(3.0, -4.0, 5.0)).unwrap();
    let camera = look_at(DVec3::ZERO, DVec3::new(100.0, -900.0, 200.0), 2000.0, 300);
    let to_index = model.index_from_ct();
    for level in 0..3 {
        let request = DrrRequest {
            pose,
            camera,
            roi: Roi {
                x0: 3,
                y0: 5,
                width: 10,
                height: 10,
            },
            level,
        };
        let grid = RayGrid::new(&model, &request);
        for (a, b) in [(0, 0), (9, 0), (4, 7)] {
            let ray = level_ray(&camera, level, 3 + a, 5 + b);
            let inv = pose.inverse();
            let origin = to_index.transform_point3(inv.apply(ray.origin));
            let dir = to_index.transform_vector3(inv.apply_vector(ray.direction));
            assert!((grid.origin - origin).length() < 1e-9);
            assert!((grid.direction(a, b) - dir).length() < 1e-12);
        }
    }
}

#[test]
fn default_roi_is_the_projected_box_clipped_to_the_image() {
    let (ct, labels) = labelled_ct();
    let model = BoneModel::from_labels(&ct, &labels, 3, &BoneModelOptions::default()).unwrap();
    let centroid = model.centroid_ct();
    let camera = look_at(
        centroid,
        centroid - DVec3::new(0.0, 0.0, 800.0),
        4000.0,
        256,
    );
    let projected = |pose: &Pose| {
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        for c in model.corners_ct() {
            let uv = camera.project(pose.apply(c)).unwrap();
            lo = lo.min(uv);
            hi = hi.max(uv);
        }
        (lo, hi)
    };
    let margin = 3.0;
    // Centred: the box plus margin, nothing clipped.
    let (lo, hi) = projected(&Pose::IDENTITY);
    let roi = default_roi(&model, &Pose::IDENTITY, &camera, 0, margin).unwrap();
    assert_eq!(roi.x0, (lo.x - margin + 0.5).floor() as u32);
    assert_eq!(roi.y0, (lo.y - margin + 0.5).floor() as u32);
    assert_eq!(roi.x0 + roi.width - 1, (hi.x + margin + 0.5).floor() as u32);
    assert_eq!(
        roi.y0 + roi.height - 1,
        (hi.y + margin + 0.5).floor() as u32
    );
    // Level 1 holds the same box in half-resolution pixels.
    let roi1 = default_roi(&model, &Pose::IDENTITY, &camera, 1, margin).unwrap();
    assert_eq!(roi1.x0, ((lo.x - margin + 0.5) / 2.0).floor() as u32);
    assert_eq!(
        roi1.x0 + roi1.width - 1,
        ((hi.x + margin + 0.5) / 2.0).floor() as u32
    );
    // Shifted so that the box straddles the left edge: clipped at column 0.
    // Lab mm per pixel at the bone, along the camera's u axis.
    let u_axis = camera.r.row(0) * (800.0 / 4000.0);
    let mid_u = (lo.x + hi.x) / 2.0;
    let shift = Pose::from_translation(u_axis * -mid_u);
    let (lo2, hi2) = projected(&shift);
    assert!(lo2.x < 0.0 && hi2.x > 0.0);
    let clipped = default_roi(&model, &shift, &camera, 0, margin).unwrap();
    assert_eq!(clipped.x0, 0);
    assert_eq!(clipped.width - 1, (hi2.x + margin + 0.5).floor() as u32);
    assert_eq!(clipped.y0, roi.y0);
    // Past the right edge: clipped there.
    let right = Pose::from_translation(u_axis * (256.0 - mid_u));
    let r = default_roi(&model, &right, &camera, 0, margin).unwrap();
    assert_eq!(r.x0 + r.width, 256);
    // Entirely outside: no ROI; straddling the source plane: the whole image.
    let away = Pose::from_translation(DVec3::new(500.0, 0.0, 0.0));
    assert_eq!(default_roi(&model, &away, &camera, 0, margin), None);
    let behind = Pose::from_translation(DVec3::new(0.0, 0.0, -800.0));
    assert_eq!(
        default_roi(&model, &behind, &camera, 2, margin),
        Some(Roi::full(&camera, 2))
    );
    assert_eq!(Roi::full(&camera, 2).width, 64);
}

#[test]
fn requests_outside_their_image_are_refused() {
    let model = blob_model(&mut Rng(1)).0;
    let camera = look_at(DVec3::ZERO, DVec3::new(0.0, 0.0, -800.0), 1000.0, 100);
    let mut request = DrrRequest {
        pose: Pose::IDENTITY,
        camera,
        roi: Roi {
            x0: 40,
            y0: 0,
            width: 11,
            height: 5,
        },
        level: 1,
    };
    let cpu = CpuRenderer::new();
    assert!(matches!(
        cpu.render(&model, &[request]),
        Err(DrrError::BadRequest { index: 0, .. })
    ));
    request.roi.width = 10;
    assert!(cpu.render(&model, &[request]).is_ok());
    request.level = MAX_LEVEL + 1;
    assert!(matches!(
        cpu.render(&model, &[request, request]),
        Err(DrrError::BadRequest { index: 0, .. })
    ));
    // An empty ROI is a valid, empty image.
    request.level = 0;
    request.roi.width = 0;
    let batch = cpu.render(&model, &[request]).unwrap();
    assert_eq!((batch.len(), batch.image(0).len()), (1, 0));
    if let Some(gpu) = gpu() {
        assert_eq!(gpu.render(&model, &[request]).unwrap(), batch);
    }
}

// ---- line integrals ---------------------------------------------------------------------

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

/// Why three comparisons: trilinear sampling and Siddon's piecewise-constant voxels are
/// different discretisations, so neither is "the truth" for the other on an arbitrary volume.
/// On a smooth volume sampled finely (sigma / spacing >= 5) both converge to the line integral
/// of the underlying function, which Gaussian blobs give in closed form. Each renderer is held
/// to 1 % of that truth, and the two to 1 % of each other.
#[test]
fn cpu_and_siddon_match_analytic_integrals_of_a_smooth_volume() {
    let mut rng = Rng(0x5eed);
    let (model, blobs) = blob_model(&mut rng);
    let requests = blob_requests(&mut rng, &model, 3);
    let batch = CpuRenderer::new().render(&model, &requests).unwrap();
    for (n, r) in requests.iter().enumerate() {
        let truth = blob_image(&blobs, r);
        let cpu = batch.image(n);
        let exact = siddon::render(&model, r);
        let exact64: Vec<f64> = exact.iter().map(|&v| f64::from(v)).collect();
        let (e_cpu, e_siddon, e_both) = (
            rel_l2(cpu, &truth),
            rel_l2(&exact, &truth),
            rel_l2(cpu, &exact64),
        );
        println!(
            "pose {n}: rel L2 cpu-analytic {e_cpu:.2e}, siddon-analytic {e_siddon:.2e}, cpu-siddon {e_both:.2e}"
        );
        assert!(e_cpu < 0.01 && e_siddon < 0.01 && e_both < 0.01);
        // The ROI holds the whole projection: its border is (nearly) empty.
        assert!(cpu[0] < 1e-3 * max_abs(cpu));
    }
}

/// Binning a model along its rays ([`BoneModel::binned_along`]) keeps the line integrals:
/// to f32 rounding for a ray along the binned axis (a uniform box seen along each axis), and
/// as well as the model itself on the smooth blobs seen at random poses where
/// [`BoneModel::along_rays`] picks it. The copy is made once and keeps the centroid, the
/// principal axes and the total attenuation.
#[test]
fn binning_along_the_rays_keeps_the_line_integrals() {
    let mu = 0.03f32;
    let dims = [10usize, 12, 14];
    let spacing = DVec3::new(0.5, 0.6, 0.7);
    let origin = -(DVec3::new(9.0, 11.0, 13.0) * spacing) / 2.0;
    let uniform = Volume::axis_aligned(dims, spacing, origin, vec![mu; 10 * 12 * 14]).unwrap();
    let uniform = BoneModel::from_attenuation(uniform).unwrap();
    let centre = Roi {
        x0: 32,
        y0: 32,
        width: 1,
        height: 1,
    };
    let sources = [DVec3::X * -900.0, DVec3::Y * 900.0, DVec3::Z * -900.0];
    for (axis, from) in sources.into_iter().enumerate() {
        let request = DrrRequest {
            pose: Pose::IDENTITY,
            camera: look_at(DVec3::ZERO, from, 2000.0, 65),
            roi: centre,
            level: 0,
        };
        let value = |m: &BoneModel| f64::from(CpuRenderer.render(m, &[request]).unwrap().values[0]);
        let length = f64::from(mu) * dims[axis] as f64 * spacing[axis];
        let (plain, binned) = (value(&uniform), value(uniform.binned_along(axis)));
        assert!(
            (plain - length).abs() < 1e-5 * length && (binned - length).abs() < 1e-5 * length,
            "axis {axis}: {plain} and binned {binned} against {length}"
        );
    }
    let mut rng = Rng(0xb1);
    let (model, blobs) = blob_model(&mut rng);
    let requests = blob_requests(&mut rng, &model, 4);
    let total = |m: &BoneModel| {
        let v = m.volume();
        v.data.iter().map(|&x| f64::from(x)).sum::<f64>() * v.spacing.element_product()
    };
    for axis in 0..3 {
        let binned = model.binned_along(axis);
        assert!(std::ptr::eq(binned, model.binned_along(axis)));
        assert_eq!(binned.centroid_ct(), model.centroid_ct());
        assert_eq!(binned.principal_axes(), model.principal_axes());
        assert!((total(binned) - total(&model)).abs() < 1e-5 * total(&model));
    }
    // Where the model binned along the rays is picked, it is as close to the truth as the
    // model itself (to half its error again, and within 1 %).
    let plain = CpuRenderer.render(&model, &requests).unwrap();
    let mut binned_count = 0;
    for (n, r) in requests.iter().enumerate() {
        let along = model.along_rays(&r.camera, &r.pose);
        let binned = CpuRenderer.render(along, &[*r]).unwrap();
        let truth = blob_image(&blobs, r);
        let (e, e0) = (
            rel_l2(&binned.values, &truth),
            rel_l2(plain.image(n), &truth),
        );
        binned_count += usize::from(!std::ptr::eq(along, &model));
        assert!(
            e < 0.01 && e <= 1.5 * e0,
            "pose {n}: {e} against {e0} unbinned"
        );
    }
    assert!(
        binned_count > 0,
        "no request had its rays along a voxel axis"
    );
}

#[test]
fn a_uniform_box_seen_along_an_axis_gives_mu_times_length() {
    let mu = 0.03f32;
    // A volume that is uniform throughout: every sample is mu.
    let dims = [10, 12, 14];
    let spacing = DVec3::new(0.5, 0.6, 0.7);
    let full = Volume::axis_aligned(dims, spacing, DVec3::ZERO, vec![mu; 10 * 12 * 14]).unwrap();
    let full = BoneModel::from_attenuation(full).unwrap();
    // A uniform 8-voxel cube of 0.5 mm inside zeros: seen along an axis, the rays take one
    // sample per voxel plane, each weighted by one voxel's length.
    let mut data = vec![0.0f32; 16 * 16 * 16];
    for k in 4..12 {
        for j in 4..12 {
            for i in 4..12 {
                data[i + 16 * (j + 16 * k)] = 1000.0;
            }
        }
    }
    let raw = Volume::axis_aligned([16; 3], DVec3::splat(0.5), DVec3::ZERO, data).unwrap();
    let cube = BoneModel::from_raw_volume(&raw, mu / 1000.0, &BoneModelOptions::default()).unwrap();

    // Cameras whose principal ray runs exactly along lab +z and along lab +x through `c`.
    let camera = |rows: [DVec3; 3], c: DVec3| {
        let r = DMat3::from_cols(rows[0], rows[1], rows[2]).transpose();
        let k = DMat3::from_cols(
            DVec3::new(2000.0, 0.0, 0.0),
            DVec3::new(0.0, 2000.0, 0.0),
            DVec3::new(31.0, 31.0, 1.0),
        );
        Camera::new(k, r, -(r * (c - rows[2] * 1000.0)), 64, 64).unwrap()
    };
    let along_z = [DVec3::X, DVec3::Y, DVec3::Z];
    let along_x = [DVec3::Y, DVec3::Z, DVec3::X];
    let centre_pixel = Roi {
        x0: 31,
        y0: 31,
        width: 1,
        height: 1,
    };
    let mut renderers: Vec<&dyn DrrRenderer> = vec![&CpuRenderer];
    if let Some(g) = gpu() {
        renderers.push(g);
    }
    for renderer in renderers {
        let render = |model: &BoneModel, rows, pose: Pose| {
            let c = pose.apply(model.centroid_ct());
            let request = DrrRequest {
                pose,
                camera: camera(rows, c),
                roi: centre_pixel,
                level: 0,
            };
            f64::from(renderer.render(model, &[request]).unwrap().values[0])
        };
        let mu = f64::from(mu);
        let z = render(&full, along_z, Pose::IDENTITY);
        // f32 precision: a sum of up to 40 samples.
        assert!((z - mu * 14.0 * 0.7).abs() < 1e-5 * z, "{z}");
        let x = render(&full, along_x, Pose::IDENTITY);
        assert!((x - mu * 10.0 * 0.5).abs() < 1e-5 * x, "{x}");
        // Turned by 90 degrees about z, the CT's y axis lies along lab x.
        let turned = Pose::rotation_about(DVec3::Z, std::f64::consts::FRAC_PI_2, DVec3::ZERO);
        let y = render(&full, along_x, turned);
        assert!((y - mu * 12.0 * 0.6).abs() < 1e-5 * y, "{y}");
        let cube_z = render(
            &cube,
            along_z,
            Pose::from_translation(DVec3::new(5.0, -3.0, 2.0)),
        );
        assert!((cube_z - mu * 4.0).abs() < 1e-5 * cube_z, "{cube_z}");
        let cube_x = render(&cube, along_x, Pose::IDENTITY);
        assert!((cube_x - mu * 4.0).abs() < 1e-5 * cube_x, "{cube_x}");
    }
}

#[test]
fn a_bright_voxel_projects_where_the_camera_puts_its_centre() {
    let mut rng = Rng(99);
    for case in 0..6 {
        let mut data = vec![0.0f32; 15 * 15 * 15];
        data[7 + 15 * (7 + 15 * 7)] = 1.0;
        let spacing = DVec3::new(
            rng.range(0.6, 1.0),
            rng.range(0.6, 1.0),
            rng.range(0.6, 1.0),
        );
        let affine = oblique(rng.rotation(3.0), spacing, DVec3::new(1.0, 2.0, 3.0));
        let model =
            BoneModel::from_attenuation(Volume::from_affine([15; 3], affine, data).unwrap())
                .unwrap();
        let pose = Pose::new(
            rng.rotation(3.0),
            DVec3::new(
                rng.range(-20.0, 20.0),
                rng.range(-20.0, 20.0),
                rng.range(-20.0, 20.0),
            ),
        )
        .unwrap();
        let centre_lab = pose.apply(model.volume().ct_point(DVec3::splat(7.0)));
        let mut camera = look_at(DVec3::ZERO, DVec3::new(30.0, 40.0, -900.0), 1500.0, 256);
        // Put the projected centre a quarter pixel off a pixel centre (alternating sides), so
        // a half-pixel error in the pixel convention moves the peak to a neighbour.
        let uv = camera.project(centre_lab).unwrap();
        let off = if case % 2 == 0 { 0.25 } else { -0.25 };
        camera.k.z_axis.x += uv.x.round() + off - uv.x;
        camera.k.z_axis.y += uv.y.round() - off - uv.y;
        let uv = camera.project(centre_lab).unwrap();
        let mut renderers: Vec<&dyn DrrRenderer> = vec![&CpuRenderer];
        if let Some(g) = gpu() {
            renderers.push(g);
        }
        for renderer in renderers {
            for level in [0u32, 1] {
                let request =
                    DrrRequest::with_default_roi(&model, pose, camera, level, 2.0).unwrap();
                let image = renderer.render(&model, &[request]).unwrap();
                let values = image.image(0);
                let best = (0..values.len())
                    .max_by(|&a, &b| values[a].total_cmp(&values[b]))
                    .unwrap();
                let w = request.roi.width as usize;
                let f = f64::from(1u32 << level);
                let peak = DVec2::new(
                    f * f64::from(request.roi.x0 + (best % w) as u32) + (f - 1.0) / 2.0,
                    f * f64::from(request.roi.y0 + (best / w) as u32) + (f - 1.0) / 2.0,
                );
                let err = (peak - uv).abs() / f;
                assert!(
                    err.max_element() <= 0.5,
                    "case {case} level {level} {}: peak {peak} vs projection {uv}",
                    renderer.description()
                );
            }
        }
    }
}

// ---- empty-space skipping ---------------------------------------------------------------

/// Skipping is exact, not approximate: on hard-edged sparse volumes (boxes and single voxels,
/// some on the faces and corners, where the clamp and the brick margins matter) on oblique
/// grids, the CPU renderer gives the same bits as with nothing skipped and every sample clamped
/// (the brick walk), or where the faces are clear (the plane march, which finds the same
/// samples another way) the same values up to the rounding of the sums.
#[test]
fn skipping_empty_space_changes_no_bit() {
    let mut rng = Rng(0xb1c);
    // Cases 4 and 5 keep every voxel within two of a face zero (as bone models cut out with a
    // margin do), where the renderer skips the clipped end slabs without looking.
    for case in 0..6usize {
        let clear = case >= 4;
        let dims = [23 + case, 17, 30 - 2 * case];
        let mut data = vec![0.0f32; dims.iter().product()];
        let mut set =
            |ijk: [usize; 3], v: f32| data[ijk[0] + dims[0] * (ijk[1] + dims[1] * ijk[2])] = v;
        let (first, end) = if clear {
            (2, [0, 1, 2].map(|a| dims[a] - 2))
        } else {
            (0, dims)
        };
        for _ in 0..3 {
            let lo: [usize; 3] =
                std::array::from_fn(|a| rng.range(first as f64, dims[a] as f64 * 0.8) as usize);
            let size: [usize; 3] = std::array::from_fn(|_| 1 + rng.range(0.0, 5.0) as usize);
            let v = rng.range(0.01, 0.05) as f32;
            for k in lo[2]..(lo[2] + size[2]).min(end[2]) {
                for j in lo[1]..(lo[1] + size[1]).min(end[1]) {
                    for i in lo[0]..(lo[0] + size[0]).min(end[0]) {
                        set([i, j, k], v);
                    }
                }
            }
        }
        // A corner voxel, a voxel on the far faces (or as near them as may be) and one in
        // the middle.
        let near = if clear { 2 } else { 0 };
        set([near, near, near], 0.04);
        set([dims[0] - 1 - near, 3, dims[2] - 1 - near], 0.03);
        set([dims[0] / 2, dims[1] / 2, dims[2] / 2], 0.02);
        let spacing = DVec3::new(
            rng.range(0.4, 1.0),
            rng.range(0.4, 1.0),
            rng.range(0.4, 1.0),
        );
        let affine = oblique(rng.rotation(3.0), spacing, DVec3::new(1.0, -2.0, 0.5));
        let volume = Volume::from_affine(dims, affine, data).unwrap();
        let model = BoneModel::from_attenuation(volume).unwrap();
        assert!(model.occupancy().empty_fraction() > 0.2, "case {case}");
        assert_eq!(model.occupancy().faces_clear(), clear, "case {case}");
        let centre = model
            .volume()
            .ct_point(DVec3::from_array(dims.map(|d| d as f64 / 2.0)));
        let cameras = [
            look_at(centre, centre + DVec3::new(40.0, -700.0, 60.0), 3000.0, 256),
            look_at(
                centre,
                centre + DVec3::new(-700.0, 30.0, -50.0),
                2800.0,
                200,
            ),
        ];
        let requests: Vec<DrrRequest> = (0..6)
            .map(|n| {
                let angle = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
                let pose = Pose::rotation_about(rng.unit(), angle, centre);
                DrrRequest::with_default_roi(&model, pose, cameras[n % 2], (n % 2) as u32, 3.0)
                    .unwrap()
            })
            .collect();
        let skipped = CpuRenderer.render(&model, &requests).unwrap();
        let mut dense = DrrBatch::default();
        cpu::render_batch(&model, &Occupancy::dense(dims), &requests, &mut dense).unwrap();
        assert!(max_abs(&dense.values) > 0.0);
        if clear {
            // The plane march finds the same samples another way: equal up to rounding.
            let scale = max_abs(&dense.values);
            let worst = skipped
                .values
                .iter()
                .zip(&dense.values)
                .map(|(a, b)| (a - b).abs() / scale)
                .fold(0.0f32, f32::max);
            // One voxel's sample left out or taken twice would be ~1e-2 of it.
            assert!(worst < 1e-5, "case {case}: {worst:e} of the largest pixel");
        } else {
            let differ = skipped
                .values
                .iter()
                .zip(&dense.values)
                .position(|(a, b)| a.to_bits() != b.to_bits());
            assert_eq!(differ, None, "case {case}: first differing pixel");
        }
    }
}

// ---- batching and the GPU ---------------------------------------------------------------

#[test]
fn a_batch_equals_its_requests_rendered_one_at_a_time() {
    let mut rng = Rng(3);
    let (model, _) = blob_model(&mut rng);
    let mut requests = blob_requests(&mut rng, &model, 7);
    requests[2].level = 0;
    requests[2].roi = default_roi(&model, &requests[2].pose, &requests[2].camera, 0, 0.0).unwrap();
    let mut renderers: Vec<&dyn DrrRenderer> = vec![&CpuRenderer];
    if let Some(g) = gpu() {
        renderers.push(g);
    }
    for renderer in renderers {
        let batch = renderer.render(&model, &requests).unwrap();
        assert_eq!(batch.len(), requests.len());
        for (n, r) in requests.iter().enumerate() {
            let one = renderer.render(&model, std::slice::from_ref(r)).unwrap();
            assert_eq!(one.image(0), batch.image(n), "{}", renderer.description());
            assert_eq!(batch.rois[n], r.roi);
        }
        // Reusing the batch buffer for a smaller batch gives the same images.
        let mut reused = batch.clone();
        renderer
            .render_into(&model, &requests[3..5], &mut reused)
            .unwrap();
        assert_eq!(reused.image(0), batch.image(3));
        assert_eq!(reused.image(1), batch.image(4));
        let single = renderer
            .render_one(&model, &requests[2].pose, &requests[2].camera, None)
            .unwrap();
        assert_eq!(single.values, batch.image(2));
        assert_eq!(
            single.at(1, 2),
            batch.image(2)[2 * single.roi.width as usize + 1]
        );
    }
}

#[test]
fn gpu_matches_cpu() {
    let Some(gpu) = gpu() else {
        return;
    };
    let mut rng = Rng(11);
    let (model, _) = blob_model(&mut rng);
    let requests = blob_requests(&mut rng, &model, 6);
    let cpu = CpuRenderer::new().render(&model, &requests).unwrap();
    let on_gpu = gpu.render(&model, &requests).unwrap();
    assert_eq!(on_gpu.offsets, cpu.offsets);
    let scale = max_abs(&cpu.values);
    let worst = cpu
        .values
        .iter()
        .zip(&on_gpu.values)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    println!(
        "{}: max |gpu - cpu| = {:.2e} of the image maximum",
        gpu.description(),
        worst / scale
    );
    assert!(worst < 1e-3 * scale);
    // A second model on the same renderer uses its own volume, not the cached one.
    let (other, _) = blob_model(&mut rng);
    let a = CpuRenderer::new().render(&other, &requests[..2]).unwrap();
    let b = gpu.render(&other, &requests[..2]).unwrap();
    let worst = a
        .values
        .iter()
        .zip(&b.values)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(worst < 1e-3 * max_abs(&a.values));
    // A hard-edged bone (cortex next to empty space), where sampling differences show most.
    let radius = bench::synthetic_radius().unwrap();
    let centre = radius.centroid_ct();
    let cameras = bench::biplane_cameras(centre).unwrap();
    let requests: Vec<DrrRequest> = (0..4)
        .map(|n| {
            let pose = Pose::rotation_about(rng.unit(), rng.range(-0.2, 0.2), centre);
            DrrRequest::with_default_roi(&radius, pose, cameras[n % 2], 2, 4.0).unwrap()
        })
        .collect();
    let a = CpuRenderer::new().render(&radius, &requests).unwrap();
    let b = gpu.render(&radius, &requests).unwrap();
    let worst = a
        .values
        .iter()
        .zip(&b.values)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    println!(
        "hard-edged bone: max |gpu - cpu| = {:.2e} of the image maximum",
        worst / max_abs(&a.values)
    );
    assert!(worst < 1e-3 * max_abs(&a.values));
}

#[test]
fn auto_backend_always_gives_a_renderer() {
    let auto = create_renderer(Backend::Auto).unwrap();
    let cpu = create_renderer(Backend::Cpu).unwrap();
    assert!(cpu.description().starts_with("cpu"));
    let model = blob_model(&mut Rng(5)).0;
    let camera = look_at(DVec3::ZERO, DVec3::new(0.0, 0.0, -800.0), 1000.0, 64);
    let a = auto
        .render_one(&model, &Pose::IDENTITY, &camera, None)
        .unwrap();
    let b = cpu
        .render_one(&model, &Pose::IDENTITY, &camera, None)
        .unwrap();
    assert_eq!(a.roi, b.roi);
    assert!(max_abs(&a.values) > 0.0);
}

#[test]
fn bench_runs_on_a_small_configuration() {
    let model = bench::synthetic_radius().unwrap();
    let cameras = bench::biplane_cameras(model.centroid_ct()).unwrap();
    let config = bench::BenchConfig {
        roi_sizes: vec![32],
        batches: vec![2],
        min_time_s: 0.0,
    };
    let cpu = CpuRenderer::new();
    let result = bench::run(&model, Pose::IDENTITY, &cameras, &[&cpu, &cpu], &config).unwrap();
    assert_eq!(result.rows.len(), 2);
    assert_eq!((result.rows[0].width, result.rows[0].batch), (32, 2));
    assert!(result.rows[0].samples_per_s > result.rows[0].rays_per_s);
    assert_eq!(result.gpu_vs_cpu_max_rel_diff, Some(0.0));
    assert!(result.memcpy_gb_per_s > 0.0);
    let json = serde_json::to_string(&result).unwrap();
    assert!(json.contains("\"ms_per_drr\""));
}

/// The full benchmark: `cargo test --release --lib drr::tests::bench_report -- --ignored
/// --nocapture`.
#[test]
#[ignore = "benchmark, takes minutes with a software GPU"]
fn bench_report() {
    let cpu = CpuRenderer::new();
    let mut renderers: Vec<&dyn DrrRenderer> = vec![&cpu];
    if let Some(g) = gpu() {
        renderers.push(g);
    }
    print_bench(&renderers);
}

/// The benchmark of the CPU renderer alone (no software GPU, so it takes seconds):
/// `cargo test --release --lib drr::tests::bench_cpu_report -- --ignored --nocapture`.
#[test]
#[ignore = "benchmark"]
fn bench_cpu_report() {
    print_bench(&[&CpuRenderer::new()]);
}

/// Runs the default benchmark plus a CMA-ES generation on `renderers` and prints the table.
fn print_bench(renderers: &[&dyn DrrRenderer]) {
    let model = bench::synthetic_radius().unwrap();
    let cameras = bench::biplane_cameras(model.centroid_ct()).unwrap();
    let mut result = bench::run(
        &model,
        Pose::IDENTITY,
        &cameras,
        renderers,
        &bench::BenchConfig::default(),
    )
    .unwrap();
    // A CMA-ES generation: 64 poses x 2 views at 256².
    let generation = bench::BenchConfig {
        roi_sizes: vec![256],
        batches: vec![128],
        min_time_s: 1.0,
    };
    let extra = bench::run(&model, Pose::IDENTITY, &cameras, renderers, &generation).unwrap();
    result.rows.extend(extra.rows);
    for r in &result.rows {
        println!(
            "{:40} {:5}x{:<5} batch {:4}: {:9.3} ms/DRR {:10.3e} rays/s {:10.3e} samples/s",
            r.backend, r.width, r.height, r.batch, r.ms_per_drr, r.rays_per_s, r.samples_per_s
        );
    }
    println!(
        "max rel diff {:?}, memcpy {:.1} GB/s",
        result.gpu_vs_cpu_max_rel_diff, result.memcpy_gb_per_s
    );
    println!("{}", serde_json::to_string(&result).unwrap());
}

// ---- the GPU check against the CPU ------------------------------------------------------

/// A renderer that renders wrongly: the CPU's DRRs times `gain`, or a GPU error.
struct WrongRenderer {
    gain: Option<f32>,
}

impl DrrRenderer for WrongRenderer {
    fn description(&self) -> String {
        "wrong renderer".into()
    }

    fn render_into(
        &self,
        model: &BoneModel,
        requests: &[DrrRequest],
        out: &mut DrrBatch,
    ) -> Result<(), DrrError> {
        let gain = self.gain.ok_or(DrrError::Gpu("device lost".into()))?;
        CpuRenderer::new().render_into(model, requests, out)?;
        out.values.iter_mut().for_each(|v| *v *= gain);
        Ok(())
    }
}

/// A checked `candidate` renders `requests` of the blob model; gives the DRRs and the reason
/// of the fallback, if any.
fn render_checked(candidate: Box<dyn DrrRenderer>) -> (DrrBatch, DrrBatch, Option<String>) {
    let mut rng = Rng(17);
    let (model, _) = blob_model(&mut rng);
    let requests = blob_requests(&mut rng, &model, 4);
    let checked = CheckedRenderer::new(candidate, Box::new(CpuRenderer::new()));
    let out = checked.render(&model, &requests).unwrap();
    let cpu = CpuRenderer::new().render(&model, &requests).unwrap();
    (out, cpu, checked.fallback_reason())
}

#[test]
fn the_gpu_agrees_with_the_cpu_by_the_library_comparison() {
    let Some(gpu) = gpu() else {
        return;
    };
    let mut rng = Rng(13);
    let (model, _) = blob_model(&mut rng);
    let requests = blob_requests(&mut rng, &model, 4);
    let a = compare_renderers(gpu, &CpuRenderer::new(), &model, &requests).unwrap();
    println!(
        "{}: {:.2e} relative to the CPU",
        gpu.description(),
        a.relative()
    );
    assert!(a.is_conclusive());
    assert!(a.relative() < checked::AGREEMENT_TOLERANCE, "{a:?}");
}

#[test]
fn a_checked_gpu_keeps_rendering_on_the_gpu() {
    if gpu().is_none() {
        return;
    }
    let candidate = Box::new(GpuRenderer::new(true).unwrap());
    let (out, cpu, fallback) = render_checked(candidate);
    assert_eq!(fallback, None);
    assert_eq!(out.offsets, cpu.offsets);
    let worst = out
        .values
        .iter()
        .zip(&cpu.values)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    assert!(worst < 1e-3 * max_abs(&cpu.values));
}

#[test]
fn a_renderer_that_renders_wrongly_falls_back_to_the_cpu() {
    let (out, cpu, fallback) = render_checked(Box::new(WrongRenderer { gain: Some(1.01) }));
    let reason = fallback.expect("a fallback");
    assert!(reason.contains("disagrees with the CPU"), "{reason}");
    assert_eq!(out, cpu);
    // An exact candidate is kept.
    let (_, _, fallback) = render_checked(Box::new(CpuRenderer::new()));
    assert_eq!(fallback, None);
}

#[test]
fn a_failing_gpu_falls_back_to_the_cpu() {
    let (out, cpu, fallback) = render_checked(Box::new(WrongRenderer { gain: None }));
    assert!(fallback.expect("a fallback").contains("device lost"));
    assert_eq!(out, cpu);
}

#[test]
fn adapters_short_of_the_shaders_limits_are_refused() {
    let full = wgpu::DownlevelCapabilities::default();
    assert_eq!(gpu::check_limits(&wgpu::Limits::default(), &full), Ok(()));
    let no_compute = gpu::check_limits(&wgpu::Limits::downlevel_webgl2_defaults(), &full);
    assert!(
        no_compute.is_err_and(|e| e.contains("max_compute_workgroup_size_x is 0")),
        "a limit of 0 workgroup invocations must be named"
    );
    let small = wgpu::Limits {
        max_storage_buffer_binding_size: 1024,
        ..wgpu::Limits::default()
    };
    let e = gpu::check_limits(&small, &full).unwrap_err();
    assert!(e.contains("max_storage_buffer_binding_size is 1024"), "{e}");
    let gl = wgpu::DownlevelCapabilities {
        flags: wgpu::DownlevelFlags::empty(),
        ..full
    };
    let e = gpu::check_limits(&wgpu::Limits::default(), &gl).unwrap_err();
    assert!(e.contains("compute shaders"), "{e}");
}
