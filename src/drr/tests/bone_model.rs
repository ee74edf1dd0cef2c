//! Tests of bone model construction: HU to attenuation, the crop on the CT grid, displaced
//! tissue, crops past the CT, raw bone volumes and bad input.

use super::*;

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
