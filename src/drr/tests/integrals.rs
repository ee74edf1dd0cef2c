//! Tests of the CPU renderer (and Siddon) against exact line integrals: smooth blobs, binning
//! along the rays, uniform boxes and a bright voxel.

use super::*;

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
