//! The wrist trial's beads through cameras refitted from them by `biplane::calibrate`: the
//! radius and ulna beads of frames 0002 and 0099 (found as `rsa_wrist.rs` finds them) are the
//! calibration object, their lab positions the ones triangulated through the shipped
//! cameras (the only lab positions the trial has: no independent calibration object exists,
//! so this checks that the fit reproduces cameras that triangulate as well, not the shipped
//! calibration's accuracy), their detected centres the clicks. Each view is refitted from
//! frame 0002's beads alone (0099 held out) and from both frames; then every bead is
//! triangulated again and its ray distance, and each bone's rigid fit 0002 -> 0099, compared
//! with the shipped cameras'. Skips without the shared data; the table with `--nocapture`.

mod common;
// Shared with `rsa_wrist.rs`, which reads the bead fields this test does not.
#[allow(dead_code)]
mod wrist_rsa;

use biplane::calibrate::{CalibrateSettings, PointPair, calibrate};
use biplane::io::autoscoper::load_autoscoper_cfg;
use biplane::model::Camera;
use biplane::rsa::study::study_cameras;
use biplane::rsa::{horn_fit, triangulate};
use glam::{DVec2, DVec3};
use wrist_rsa::{BeadSet, WristBeads, wrist_beads};

/// One bead in one frame: its bone, its lab position through the shipped cameras, its pixel in
/// each view.
struct Bead {
    bone: &'static str,
    lab: DVec3,
    pixels: [DVec2; 2],
}

/// The beads of `set` in frame `f` with their detections.
fn beads_of(beads: &WristBeads, set: &BeadSet, bone: &'static str, f: usize) -> Vec<Bead> {
    set.lab[f]
        .iter()
        .map(|x| {
            let s = beads.stereo[f]
                .iter()
                .find(|s| s.lab == *x)
                .expect("each bead is a stereo pair");
            let d = &beads.frames[f].detections;
            Bead {
                bone,
                lab: *x,
                pixels: [d[0][s.detections[0]].centre, d[1][s.detections[1]].centre],
            }
        })
        .collect()
}

/// Per bead of `frame`, its ray distance (mm) and lab position through `cams`.
fn retriangulate(cams: [&Camera; 2], frame: &[Bead]) -> Vec<(DVec3, f64)> {
    frame
        .iter()
        .map(|b| triangulate(cams, b.pixels[0], b.pixels[1]).expect("the rays meet in front"))
        .collect()
}

/// Figures of one camera pair.
struct Figures {
    mean_ray_mm: [f64; 2],
    max_ray_mm: [f64; 2],
    fre_mm: [f64; 2],
}

fn figures(cams: [&Camera; 2], frames: &[Vec<Bead>; 2]) -> Figures {
    let tri = [0, 1].map(|f| retriangulate(cams, &frames[f]));
    let ray = |f: usize| tri[f].iter().map(|t| t.1);
    let fre = ["radius", "ulna"].map(|bone| {
        let pick = |f: usize| -> Vec<DVec3> {
            frames[f]
                .iter()
                .zip(&tri[f])
                .filter(|(b, _)| b.bone == bone)
                .map(|(_, t)| t.0)
                .collect()
        };
        horn_fit(&pick(0), &pick(1))
            .expect("three or more beads")
            .fre_mm
    });
    Figures {
        mean_ray_mm: [0, 1].map(|f| ray(f).sum::<f64>() / tri[f].len() as f64),
        max_ray_mm: [0, 1].map(|f| ray(f).fold(0.0, f64::max)),
        fre_mm: fre,
    }
}

#[test]
fn refitted_cameras_triangulate_the_wrist_beads_as_well_as_the_shipped_ones() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let study = load_autoscoper_cfg(&data.join("autoscoper-wrist").join("wrist.cfg")).unwrap();
    let shipped = study_cameras(&study).unwrap();
    let beads = wrist_beads(&study);
    let frames = [0, 1].map(|f| {
        let mut all = beads_of(&beads, &beads.radius, "radius", f);
        all.extend(beads_of(&beads, &beads.ulna, "ulna", f));
        all
    });
    let extent = |b: &[&Bead]| {
        let lo = b.iter().fold(DVec3::splat(f64::MAX), |m, x| m.min(x.lab));
        let hi = b.iter().fold(DVec3::splat(f64::MIN), |m, x| m.max(x.lab));
        (hi - lo).to_array()
    };
    let first: Vec<&Bead> = frames[0].iter().collect();
    let all: Vec<&Bead> = frames.iter().flatten().collect();
    println!(
        "{} + {} beads; extent (x, y, z) 0002 {:.1?} mm, both frames {:.1?} mm",
        frames[0].len(),
        frames[1].len(),
        extent(&first),
        extent(&all)
    );

    let refit = |object: &[&Bead]| -> [Camera; 2] {
        [0, 1].map(|v| {
            let pairs: Vec<PointPair> = object
                .iter()
                .enumerate()
                .map(|(i, b)| PointPair {
                    name: format!("{}{i}", b.bone),
                    lab: b.lab,
                    pixel: b.pixels[v],
                })
                .collect();
            let c = shipped[v];
            let fit = calibrate(&pairs, c.width, c.height, &CalibrateSettings::default()).unwrap();
            println!(
                "  view {}: fitted to {} beads, rms {:.3} px, {} flagged; source {:.1} mm from the shipped one, focal {:.0} vs {:.0} px",
                v + 1,
                pairs.len(),
                fit.rms_px,
                fit.outliers(),
                (fit.camera.center() - c.center()).length(),
                fit.camera.focal_px().x,
                c.focal_px().x
            );
            fit.camera
        })
    };
    println!("refit from 0002:");
    let from_first = refit(&first);
    println!("refit from 0002 + 0099:");
    let from_both = refit(&all);

    let rows = [
        ("shipped", figures(shipped, &frames)),
        (
            "refit from 0002",
            figures([&from_first[0], &from_first[1]], &frames),
        ),
        (
            "refit from both",
            figures([&from_both[0], &from_both[1]], &frames),
        ),
    ];
    println!(
        "| cameras | mean ray mm 0002 | mean ray mm 0099 | max ray mm 0002 | max ray mm 0099 | radius FRE 0002->0099 mm | ulna FRE mm |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for (name, f) in &rows {
        println!(
            "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            f.mean_ray_mm[0],
            f.mean_ray_mm[1],
            f.max_ray_mm[0],
            f.max_ray_mm[1],
            f.fre_mm[0],
            f.fre_mm[1]
        );
    }
    // As well: every figure within 20 % (plus 0.02 mm) of the shipped cameras', the held-out
    // frame 0099 included.
    let shipped_f = &rows[0].1;
    for (name, f) in &rows[1..] {
        let pairs = [
            (f.mean_ray_mm, shipped_f.mean_ray_mm),
            (f.max_ray_mm, shipped_f.max_ray_mm),
            (f.fre_mm, shipped_f.fre_mm),
        ];
        for (got, want) in pairs {
            for k in 0..2 {
                assert!(
                    got[k] <= 1.2 * want[k] + 0.02,
                    "{name}: {} against the shipped {}",
                    got[k],
                    want[k]
                );
            }
        }
    }
}
