//! RSA on the real Autoscoper wrist trial: the six radius beads found automatically in both
//! radiographs of frames 0002 and 0099 (against the hand-picked pixels of
//! `calibration_real_data.rs`), triangulated, identified between the frames by rigidity alone,
//! and the radius's motion between the frames by Horn's method. Also the before/after
//! screenshots of inpainting them. Skips without the shared data. Tables with `--nocapture`.

mod common;

use biplane::io::autoscoper::load_autoscoper_cfg;
use biplane::io::tiff_stack::load_tiff_stack;
use biplane::rsa::study::{bead_diameters_px, observe_frames, study_cameras};
use biplane::rsa::{
    CtBeadSettings, DetectSettings, detect_beads, find_ct_beads, horn_fit, inpaint_frame,
    inpaint_radius_px, match_layout, stereo_candidates, triangulate,
};
use glam::{DVec2, DVec3};

/// The hand-picked, centroid-refined bead pixels of `docs/CALIBRATION.md`: per bead, camera 1
/// then camera 2 `(u, v)`; index i is the same bead in both frames.
const HAND: [[[f64; 4]; 6]; 2] = [
    [
        [859.62, 1293.83, 799.48, 1338.94],
        [882.06, 1320.11, 780.10, 1363.47],
        [839.77, 1322.18, 801.69, 1368.15],
        [837.23, 1347.04, 799.41, 1393.46],
        [867.83, 1350.36, 787.06, 1395.69],
        [855.05, 1372.99, 792.03, 1420.27],
    ],
    [
        [778.74, 1318.70, 895.55, 1380.99],
        [804.75, 1339.93, 877.28, 1400.81],
        [764.18, 1349.74, 891.99, 1412.15],
        [765.55, 1374.17, 887.77, 1437.13],
        [795.74, 1371.85, 879.00, 1434.27],
        [787.61, 1396.73, 880.27, 1460.24],
    ],
];

const FRAMES: [&str; 2] = ["0002", "0099"];

#[test]
fn wrist_radius_beads_are_found_triangulated_and_give_the_motion() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let root = data.join("autoscoper-wrist");
    let study = load_autoscoper_cfg(&root.join("wrist.cfg")).unwrap();
    let cams = study_cameras(&study).unwrap();
    // The sample's beads are ~1 mm balls.
    let d = bead_diameters_px(cams, 1.0).unwrap();
    println!(
        "bead diameter at the beams' crossing: {:.2} / {:.2} px",
        d[0], d[1]
    );
    let frames = observe_frames(&study, 0..2, d, &mut |_, _| {}).unwrap();

    // Each hand-picked bead has a detection within 1 px in each view; those triangulate.
    println!(
        "| frame | bead | camera 1 auto (u, v) | off px | camera 2 auto (u, v) | off px | ray distance mm |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    let mut beads_lab = [[DVec3::ZERO; 6]; 2];
    let mut auto_px = [[[DVec2::ZERO; 2]; 6]; 2];
    for (f, obs) in frames.iter().enumerate() {
        println!(
            "frame {}: {} / {} detections",
            FRAMES[f],
            obs.detections[0].len(),
            obs.detections[1].len()
        );
        for (i, hand) in HAND[f].iter().enumerate() {
            let mut found = [DVec2::ZERO; 2];
            let mut off = [0.0; 2];
            for v in 0..2 {
                let want = DVec2::new(hand[2 * v], hand[2 * v + 1]);
                let best = obs.detections[v]
                    .iter()
                    .min_by(|a, b| {
                        (a.centre - want)
                            .length()
                            .total_cmp(&(b.centre - want).length())
                    })
                    .unwrap();
                found[v] = best.centre;
                off[v] = (best.centre - want).length();
            }
            let (x, ray) = triangulate(cams, found[0], found[1]).unwrap();
            println!(
                "| {} | {} | ({:.2}, {:.2}) | {:.2} | ({:.2}, {:.2}) | {:.2} | {ray:.3} |",
                FRAMES[f],
                i + 1,
                found[0].x,
                found[0].y,
                off[0],
                found[1].x,
                found[1].y,
                off[1],
            );
            assert!(
                off[0] < 1.0 && off[1] < 1.0,
                "frame {} bead {}: {off:?} px",
                FRAMES[f],
                i + 1
            );
            assert!(
                ray < 0.5,
                "frame {} bead {}: rays {ray:.3} mm apart",
                FRAMES[f],
                i + 1
            );
            beads_lab[f][i] = x;
            auto_px[f][i] = found;
        }
    }

    // Without the hand-picked list: every stereo pair within 0.5 mm in each frame, and the
    // largest set that moves rigidly (distances kept within 0.25 mm; the radius's change by
    // at most 0.12 mm) from frame 0002 to 0099.
    let points: Vec<Vec<DVec3>> = frames
        .iter()
        .map(|o| {
            stereo_candidates(cams, [&o.detections[0], &o.detections[1]], 0.5)
                .iter()
                .map(|s| s.lab)
                .collect()
        })
        .collect();
    println!(
        "stereo candidates within 0.5 mm: {} and {}",
        points[0].len(),
        points[1].len()
    );
    let m = match_layout(&points[0], &points[1], 0.25).expect("a rigid set");
    println!(
        "largest rigid set between the frames: {} beads, FRE {:.3} mm",
        m.matched(),
        m.fit.fre_mm
    );
    for (i, (before, after)) in beads_lab[0].iter().zip(&beads_lab[1]).enumerate() {
        let a = points[0]
            .iter()
            .position(|p| (*p - *before).length() < 0.3)
            .expect("the bead is a stereo candidate in 0002");
        let b = m.assignment[a].expect("the bead is in the rigid set");
        assert!(
            (points[1][b] - *after).length() < 0.3,
            "bead {} paired wrongly",
            i + 1
        );
    }

    // The radius's motion 0002 -> 0099 from its six beads.
    let fit = horn_fit(&beads_lab[0], &beads_lab[1]).unwrap();
    let (axis, angle) = glam::DQuat::from_mat3(&fit.pose.rotation).to_axis_angle();
    let centroid = beads_lab[0].iter().sum::<DVec3>() / 6.0;
    let moved = fit.pose.apply(centroid) - centroid;
    println!(
        "radius 0002 -> 0099: rotation {:.2} deg about ({:.3}, {:.3}, {:.3}), bead centroid moved ({:.2}, {:.2}, {:.2}) mm = {:.2} mm, FRE {:.3} mm, residuals {:?} mm",
        angle.to_degrees(),
        axis.x,
        axis.y,
        axis.z,
        moved.x,
        moved.y,
        moved.z,
        moved.length(),
        fit.fre_mm,
        fit.residuals_mm
            .iter()
            .map(|r| (r * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>()
    );
    println!("motion matrix (lab mm):");
    for row in fit.pose.to_row_major().chunks(4) {
        println!(
            "  {:>10.6} {:>10.6} {:>10.6} {:>10.3}",
            row[0], row[1], row[2], row[3]
        );
    }
    assert!(fit.fre_mm < 0.2, "FRE {}", fit.fre_mm);
    assert!(moved.length() > 10.0);

    write_inpaint_screenshots(&study, &auto_px[0], d[0]);
}

/// Crops camera 1 of frame 0002 around the six radius beads, before and after inpainting
/// them, 4x enlarged, into `screenshots/rsa-inpaint-{before,after}.png`; checks that the
/// beads are no longer detected after.
fn write_inpaint_screenshots(study: &biplane::model::Study, beads: &[[DVec2; 2]; 6], d: f64) {
    let frame = study.views[0]
        .images
        .frame(0)
        .expect("camera 1 frame 0002 loads");
    let (w, h) = (frame.width as usize, frame.height as usize);
    let centres: Vec<DVec2> = beads.iter().map(|b| b[0]).collect();
    let mut after = frame.data.clone();
    inpaint_frame(&mut after, w, h, &centres, inpaint_radius_px(d));
    let settings = DetectSettings::for_diameter(d);
    let strength = |img: &[f32]| -> f64 {
        let found = detect_beads(img, w, h, &settings);
        centres
            .iter()
            .map(|c| {
                found
                    .iter()
                    .filter(|f| (f.centre - *c).length() < d)
                    .map(|f| f.contrast)
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max)
    };
    let (before_c, after_c) = (strength(&frame.data), strength(&after));
    println!(
        "strongest blob at a bead: contrast {before_c:.3} before, {after_c:.3} after inpainting"
    );
    assert!(after_c < 0.25 * before_c);
    let lo = centres
        .iter()
        .fold(DVec2::splat(f64::INFINITY), |m, c| m.min(*c))
        - 24.0;
    let hi = centres
        .iter()
        .fold(DVec2::splat(f64::NEG_INFINITY), |m, c| m.max(*c))
        + 24.0;
    let (u0, v0) = (lo.x.max(0.0) as usize, lo.y.max(0.0) as usize);
    let (u1, v1) = ((hi.x as usize).min(w - 1), (hi.y as usize).min(h - 1));
    let crop = |img: &[f32]| -> Vec<f32> {
        (v0..=v1)
            .flat_map(|v| (u0..=u1).map(move |u| img[u + w * v]))
            .collect()
    };
    let before = crop(&frame.data);
    let (min, max) = before
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
    let scale = 4;
    let (cw, ch) = (u1 - u0 + 1, v1 - v0 + 1);
    for (name, img) in [("before", before.clone()), ("after", crop(&after))] {
        let mut out = image::GrayImage::new((cw * scale) as u32, (ch * scale) as u32);
        for (x, y, p) in out.enumerate_pixels_mut() {
            let value = img[x as usize / scale + cw * (y as usize / scale)];
            let g = ((value - min) / (max - min).max(1e-6) * 255.0).clamp(0.0, 255.0);
            *p = image::Luma([g as u8]);
        }
        let path = format!(
            "{}/screenshots/rsa-inpaint-{name}.png",
            env!("CARGO_MANIFEST_DIR")
        );
        out.save(&path).expect("the screenshot is written");
        println!("wrote {path}");
    }
}

#[test]
fn wrist_ct_volumes_do_not_resolve_the_beads() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let path = data.join("autoscoper-wrist/Models/rad_dcm_cropped.tif");
    let ct = load_tiff_stack(&path, DVec3::new(0.39625, 0.39625, 0.625), [false; 3]).unwrap();
    let max = ct.value_range().unwrap().1;
    let saturated = ct.data.iter().filter(|&&v| v >= max).count();
    let settings = CtBeadSettings {
        threshold: max - 1.0,
        max_diameter_mm: 2.0,
    };
    let compact = find_ct_beads(&ct, None, &settings);
    println!(
        "radius model: values up to {max}, {saturated} voxels saturated; {} compact saturated clusters up to 2 mm",
        compact.len()
    );
    // The 12-bit model clips cortical bone at the same value as metal, so bright voxels do
    // not single out the beads: RSA on this trial uses the frame-to-frame motion instead.
    assert_eq!(max, 4095.0);
    assert!(saturated > 100);
}
