//! Tests of the ray geometry and the ROIs: the ray grid at every level, the default ROI and
//! requests outside their image.

use super::*;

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
