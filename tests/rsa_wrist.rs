//! RSA on the real Autoscoper wrist trial: the beads found automatically in both radiographs
//! of frames 0002 and 0099, triangulated, assigned to the radius or the ulna by the radius
//! model at its start pose, identified between the frames by rigidity alone, and each bone's
//! motion between the frames by Horn's method (`wrist_rsa`). The six hand-picked beads of
//! `docs/CALIBRATION.md` turn out to be the ulna's. Also the before/after screenshots of
//! inpainting those. Skips without the shared data. Tables with `--nocapture`.

mod common;
mod wrist_rsa;

use biplane::io::autoscoper::load_autoscoper_cfg;
use biplane::io::tiff_stack::load_tiff_stack;
use biplane::rsa::study::study_cameras;
use biplane::rsa::{
    CtBeadSettings, DetectSettings, detect_beads, find_ct_beads, inpaint_frame, inpaint_radius_px,
    triangulate,
};
use glam::{DVec2, DVec3};
use wrist_rsa::{REACH_MM, wrist_beads};

/// The hand-picked, centroid-refined bead pixels of `docs/CALIBRATION.md` (called radius beads
/// there; they are the ulna's): per bead, camera 1 then camera 2 `(u, v)`; index i is the same
/// bead in both frames.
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
fn wrist_beads_are_found_assigned_to_their_bones_and_give_the_radius_motion() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let root = data.join("autoscoper-wrist");
    let study = load_autoscoper_cfg(&root.join("wrist.cfg")).unwrap();
    let cams = study_cameras(&study).unwrap();
    let beads = wrist_beads(&study);
    let d = beads.diameters_px;
    println!(
        "bead diameter at the beams' crossing: {:.2} / {:.2} px",
        d[0], d[1]
    );
    for (f, obs) in beads.frames.iter().enumerate() {
        println!(
            "frame {}: {} / {} detections, {} stereo pairs within 0.5 mm (with ghosts)",
            FRAMES[f],
            obs.detections[0].len(),
            obs.detections[1].len(),
            beads.stereo[f].len()
        );
    }

    // The hand-picked beads of docs/CALIBRATION.md: each has a detection within 1 px in each
    // view, and they are the cluster that lies outside the radius model: the ulna's.
    let mut auto_px = [[[DVec2::ZERO; 2]; 6]; 2];
    for (f, obs) in beads.frames.iter().enumerate() {
        for (i, hand) in HAND[f].iter().enumerate() {
            for v in 0..2 {
                let want = DVec2::new(hand[2 * v], hand[2 * v + 1]);
                let best = obs.detections[v]
                    .iter()
                    .map(|b| b.centre)
                    .min_by(|a, b| (*a - want).length().total_cmp(&(*b - want).length()))
                    .unwrap();
                let off = (best - want).length();
                assert!(off < 1.0, "frame {} bead {}: {off} px", FRAMES[f], i + 1);
                auto_px[f][i][v] = best;
            }
            let (x, _) = triangulate(cams, auto_px[f][i][0], auto_px[f][i][1]).unwrap();
            let nearest = beads.ulna.lab[f]
                .iter()
                .map(|b| (*b - x).length())
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 0.3,
                "hand-picked bead {} of {} is not an ulna bead ({nearest} mm)",
                i + 1,
                FRAMES[f]
            );
        }
    }

    let cams_of = |x: DVec3| cams.map(|c| c.project(x).unwrap());
    println!(
        "| bone | frame | bead | lab (mm) | camera 1 (u, v) | camera 2 (u, v) | ray distance mm | depth in radius model at start pose mm |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for (name, set) in [("radius", &beads.radius), ("ulna", &beads.ulna)] {
        for (f, frame) in FRAMES.iter().enumerate() {
            for (i, x) in set.lab[f].iter().enumerate() {
                let [a, b] = cams_of(*x);
                let depth = if f == 0 {
                    format!("{:.1}", set.radius_depth_mm[i])
                } else {
                    "-".into()
                };
                println!(
                    "| {name} | {frame} | {} | ({:.1}, {:.1}, {:.1}) | ({:.1}, {:.1}) | ({:.1}, {:.1}) | {:.3} | {depth} |",
                    i + 1,
                    x.x,
                    x.y,
                    x.z,
                    a.x,
                    a.y,
                    b.x,
                    b.y,
                    set.ray_mm[f][i]
                );
            }
        }
        let fit = &set.motion;
        let (axis, angle) = glam::DQuat::from_mat3(&fit.pose.rotation).to_axis_angle();
        let centroid = set.lab[0].iter().sum::<DVec3>() / set.lab[0].len() as f64;
        let moved = fit.pose.apply(centroid) - centroid;
        let worst_ray = set.ray_mm.iter().flatten().fold(0.0f64, |m, r| m.max(*r));
        println!(
            "{name} 0002 -> 0099 from {} beads: rotation {:.2} deg about ({:.3}, {:.3}, {:.3}), bead centroid moved ({:.2}, {:.2}, {:.2}) mm = {:.2} mm, FRE {:.3} mm, worst ray distance {worst_ray:.3} mm",
            set.lab[0].len(),
            angle.to_degrees(),
            axis.x,
            axis.y,
            axis.z,
            moved.x,
            moved.y,
            moved.z,
            moved.length(),
            fit.fre_mm,
        );
        println!("motion matrix (lab mm):");
        for row in fit.pose.to_row_major().chunks(4) {
            println!(
                "  {:>10.6} {:>10.6} {:>10.6} {:>10.3}",
                row[0], row[1], row[2], row[3]
            );
        }
        assert_eq!(set.lab[0].len(), 6, "{name}: six beads in both frames");
        assert!(worst_ray < 0.5, "{name}: rays {worst_ray} mm apart");
        assert!(fit.fre_mm < 0.2, "{name}: FRE {}", fit.fre_mm);
        assert!(moved.length() > 10.0, "{name} moved {moved}");
    }
    // The radius cluster lies in or beside the radius model (the start pose is a few mm off),
    // the ulna cluster beyond the search reach of it, across the interosseous gap.
    let worst = |s: &[f64]| s.iter().fold(f64::NEG_INFINITY, |m, d| m.max(*d));
    let nearest = |s: &[f64]| s.iter().fold(f64::INFINITY, |m, d| m.min(*d));
    assert!(worst(&beads.radius.radius_depth_mm) < REACH_MM);
    assert!(nearest(&beads.ulna.radius_depth_mm) >= REACH_MM);
    let gap = (beads.radius.lab[0].iter().sum::<DVec3>() - beads.ulna.lab[0].iter().sum::<DVec3>())
        .length()
        / 6.0;
    println!(
        "radius and ulna bead centroids {gap:.1} mm apart; the start pose puts the radius beads {:.1} to {:.1} mm from the radius model's surface",
        nearest(&beads.radius.radius_depth_mm),
        worst(&beads.radius.radius_depth_mm)
    );

    write_inpaint_screenshots(&study, &auto_px[0], d[0]);
}

/// Crops camera 1 of frame 0002 around the six hand-picked (ulna) beads, before and after inpainting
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
