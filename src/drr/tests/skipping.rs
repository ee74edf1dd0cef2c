//! Tests of empty-space skipping: the same bits as with nothing skipped.

use super::*;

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
