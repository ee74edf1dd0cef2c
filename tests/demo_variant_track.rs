//! A varied demo goes through the whole pipeline: variant 8 (images 256 x 243 and 256 x 212
//! px, principal points 5-10 % of the image off centre, beams 74 degrees apart) is filmed
//! for one frame and `biplane track` registers the radius from the truth to within 3 degrees
//! and a millimetre: tracked alone, with the ulna that overlaps it unmodelled, it turns about
//! its long axis by about 2.5 degrees (0.4 degrees with `--bones radius,ulna`, which takes
//! twice as long). The study's cameras are replaced by the simulator's true ones (and the
//! true LAT delay), so that what is tested is the handling of the geometry, not the
//! variant's deliberate calibration error.

#![allow(clippy::unwrap_used)] // a test: failures panic on purpose

use std::path::Path;
use std::process::Command;

use biplane::io::pose_csv::read_pose_csv;
use biplane::io::study_file::{CameraEntry, parse_study_file, write_study_file};
use biplane::phantom::carm::biplane_views;
use biplane::phantom::{DemoOptions, DemoSize, Trial, Variant, write_demo};
use glam::DVec3;

/// The variant: non-square, off-centre and 74 degrees between the beams.
const VARIANT: u32 = 8;

/// Mean CT position (mm) of the radius's beads, a point in the bone.
fn radius_point(dir: &Path) -> DVec3 {
    let text = std::fs::read_to_string(dir.join("beads_ct.csv")).unwrap();
    let points: Vec<DVec3> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[1] == "radius")
        .map(|f| {
            DVec3::new(
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
                f[4].parse().unwrap(),
            )
        })
        .collect();
    points.iter().sum::<DVec3>() / points.len() as f64
}

#[test]
fn a_non_square_off_centre_74_degree_variant_tracks_the_radius() {
    let variant = Variant::new(VARIANT);
    let g = variant.geometry;
    assert!((g.view_angle_deg - 74.0).abs() < 1.0 && g.aspect.iter().all(|a| *a < 0.96));
    assert!(g.principal_offset.iter().all(|o| o.length() > 0.05));
    let dir = tempfile::tempdir().unwrap();
    let options = DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1)
        .variant(VARIANT)
        .first_frames(1);
    let summary = write_demo(dir.path(), &options, &mut |_, _| {}).unwrap();
    assert_eq!(summary.image_px, [(256, 243), (256, 212)]);
    assert_eq!(
        summary.image_size_text(),
        "256 x 243 px (AP), 256 x 212 px (LAT)"
    );

    let study_path = summary.study_file;
    let text = std::fs::read_to_string(&study_path).unwrap();
    let mut file = parse_study_file(&study_path, &text).unwrap();
    let views = biplane_views(DemoSize::Small.image_px(), &variant).unwrap();
    for (entry, view) in file.views.iter_mut().zip(&views) {
        entry.camera = CameraEntry::inline(&view.camera);
        entry.time_offset_s = view.time_offset_s;
    }
    write_study_file(&study_path, &file).unwrap();

    let out = dir.path().join("p.csv");
    let status = Command::new(env!("CARGO_BIN_EXE_biplane"))
        .args(["track", study_path.to_str().unwrap(), "--bones", "radius"])
        .args(["--from", "0", "--to", "0", "--backend", "cpu", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let tracked = read_pose_csv(&out).unwrap();
    let truth = read_pose_csv(&dir.path().join("truth.csv")).unwrap();
    let point = radius_point(dir.path());
    let a = tracked.pose("radius", 0).unwrap().pose;
    let b = truth.pose("radius", 0).unwrap().pose;
    let turn = (a.rotation.transpose() * b.rotation).to_cols_array();
    let cos = ((turn[0] + turn[4] + turn[8] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let deg = cos.acos().to_degrees();
    let mm = (a.apply(point) - b.apply(point)).length();
    assert!(deg < 3.0 && mm < 1.0, "{deg} deg, {mm} mm");
}
