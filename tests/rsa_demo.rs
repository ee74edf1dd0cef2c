//! RSA on the small demo `phantom-rotation` (eight steel beads, four on the radius and four on
//! the ulna, exact in the simulator): beads found in the CT against `beads_ct.csv`, beads
//! triangulated against `beads_truth.csv`, RSA poses against `truth.csv` through `biplane
//! validate`'s own measure, and the removal of the beads from the CT and the frames. Prints
//! the tables with `--nocapture`.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::collections::BTreeMap;
use std::path::Path;

use biplane::io::pose_csv::read_pose_csv;
use biplane::io::study_file::load_study;
use biplane::phantom::cache::cached_demo;
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use biplane::rsa::run::{RsaArgs, run_rsa};
use biplane::rsa::study::layouts_from_ct;
use biplane::rsa::{
    CtBeadSettings, DetectSettings, RsaStatus, detect_beads, find_ct_beads, inpaint_ct,
    inpaint_frame, inpaint_radius_px,
};
use biplane::validation::ct_axes::validate;
use glam::{DVec2, DVec3};

/// Rows of a demo bead CSV as string fields (header dropped).
fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    r.records()
        .map(|rec| rec.unwrap().iter().map(String::from).collect())
        .collect()
}

fn xyz(row: &[String], from: usize) -> DVec3 {
    DVec3::new(
        row[from].parse().unwrap(),
        row[from + 1].parse().unwrap(),
        row[from + 2].parse().unwrap(),
    )
}

/// RSA of the demo study in `dir` (frames `0..=last`) against its truth, with the tables
/// printed; asserts mean errors below `max_deg` and `max_mm` per bone.
fn check_demo_rsa(dir: &Path, last: usize, exact_layout: bool, max_deg: f64, max_mm: f64) {
    let study_file = dir.join("study.json");
    let frames = last + 1;
    let bones = vec!["radius".to_string(), "ulna".to_string()];

    // Beads in the CT against the simulator's centres.
    let study = load_study(&study_file).unwrap();
    let (layouts, all) = layouts_from_ct(&study, &bones, &CtBeadSettings::default()).unwrap();
    let truth_ct = csv_rows(&dir.join("beads_ct.csv"));
    println!("| bead | bone | CT error mm | found on |");
    println!("| --- | --- | --- | --- |");
    let mut names: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for l in &layouts {
        for c in &l.beads_ct {
            let (row, err) = truth_ct
                .iter()
                .map(|r| (r, (xyz(r, 2) - *c).length()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            println!("| {} | {} | {err:.3} | {} |", row[0], row[1], l.bone);
            assert_eq!(row[1], l.bone, "bead {} assigned to the wrong bone", row[0]);
            assert!(err < 0.2, "bead {} found {err:.3} mm off", row[0]);
            names
                .entry(l.bone.clone())
                .or_default()
                .push(row[0].clone());
        }
        assert_eq!(l.beads_ct.len(), 4, "{}", l.bone);
    }
    assert_eq!(all.len(), 8);

    if exact_layout {
        // `--beads-ct` keeps the CSV's order of each bone's beads.
        names.clear();
        for row in &truth_ct {
            names
                .entry(row[1].clone())
                .or_default()
                .push(row[0].clone());
        }
    }

    // RSA from the CT's beads, as `biplane rsa` runs it.
    let out = dir.join("rsa.csv");
    let args = RsaArgs {
        study: study_file.clone(),
        bones: bones.clone(),
        out: out.clone(),
        bead_mm: 1.5,
        beads_ct: exact_layout.then(|| dir.join("beads_ct.csv")),
        from: 0,
        to: Some(last),
    };
    let (report, results) = run_rsa(&args, &mut |_| {}).unwrap();
    print!("{}", biplane::cli::rsa::format_rsa(&report));
    let table = read_pose_csv(&out).unwrap();
    assert_eq!(
        table.extra_columns,
        ["fre_mm", "beads", "status", "max_ray_mm"]
    );
    // The styloid beads lie outside the small demo's field, so each bone shows three beads;
    // one lost bead then leaves a frame without a pose.
    assert!(
        table.rows.len() + 2 >= 2 * frames,
        "{} of {} bone-frames posed",
        table.rows.len(),
        2 * frames
    );

    // Triangulated beads against the lab truth at the AP exposure.
    let truth_lab: BTreeMap<(usize, String), DVec3> = csv_rows(&dir.join("beads_truth.csv"))
        .iter()
        .filter(|r| r[1] == "AP")
        .map(|r| ((r[0].parse().unwrap(), r[2].clone()), xyz(r, 3)))
        .collect();
    let mut bead_errors = Vec::new();
    for r in &results {
        for (name, lab) in names[&r.bone].iter().zip(&r.beads_lab) {
            if let Some(lab) = lab {
                bead_errors.push((*lab - truth_lab[&(r.frame, name.clone())]).length());
            }
        }
    }
    let mean_bead = bead_errors.iter().sum::<f64>() / bead_errors.len() as f64;
    let max_bead = bead_errors.iter().copied().fold(0.0, f64::max);

    // Poses against the truth, measured as `biplane validate` measures the tracker.
    let v = validate(&out, &dir.join("truth.csv"), Some(&study_file)).unwrap();
    println!();
    println!(
        "| bone | frames | rotation MAE deg | rotation max deg | centroid MAE mm | centroid max mm | mean FRE mm | max ray mm |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for bone in &bones {
        let a = &v.bones[bone];
        let s = &report.bones[bone];
        println!(
            "| {bone} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |",
            a.frames,
            a.rotation_mae_deg,
            a.worst_rotation.0,
            a.translation_mae_mm,
            a.worst_translation.0,
            s.mean_fre_mm,
            s.max_ray_mm
        );
    }
    for bone in &bones {
        let a = &v.bones[bone];
        assert!(a.frames + 1 >= frames, "{bone}: {} frames", a.frames);
        assert!(
            a.rotation_mae_deg < max_deg,
            "{bone}: {} deg",
            a.rotation_mae_deg
        );
        assert!(
            a.translation_mae_mm < max_mm,
            "{bone}: {} mm",
            a.translation_mae_mm
        );
        assert!(
            report.bones[bone].max_ray_mm < 1.0,
            "{bone}: rays too far apart"
        );
    }
    println!(
        "triangulated beads vs truth: mean {mean_bead:.3} mm, max {max_bead:.3} mm over {} beads",
        bead_errors.len()
    );
    assert!(mean_bead < max_mm);
    // A bead paired with the wrong detection in one view (a ghost whose rays happen to meet)
    // lands millimetres off: the small demo's ulna in frame 0 did, 9.9 mm, before the
    // rigidity-matched frames were tracked again backwards.
    assert!(max_bead < 1.5, "a triangulated bead {max_bead:.3} mm off");
    let ok = results.iter().filter(|r| r.status == RsaStatus::Ok).count();
    println!(
        "{ok} of {} bone-frames with every bead and a low FRE",
        results.len()
    );
}

#[test]
fn rsa_of_the_small_demo_matches_the_truth() {
    // At 256 px a 1.5 mm bead is 1.5 px across and only three beads per bone are in the
    // field (the styloid beads lie outside it): a coarse check. The 0.1 deg / 0.1 mm target
    // is checked at full size by `rsa_of_the_full_demo_matches_the_truth`.
    let dir = tempfile::tempdir().unwrap();
    write_demo(
        dir.path(),
        &DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1),
        &mut |_, _| {},
    )
    .unwrap();
    check_demo_rsa(dir.path(), 24, false, 0.4, 0.35);
}

/// Full size (1024 px, 0.5 mm CT): minutes to generate the first time (cached in the temp
/// folder by `biplane::phantom::cache::cached_demo`), so run on request:
/// `cargo test --release --test rsa_demo -- --ignored --nocapture`.
#[test]
#[ignore]
fn rsa_of_the_full_demo_matches_the_truth() {
    let study = cached_demo(
        &DemoOptions::new(Trial::PhantomRotation, DemoSize::Full, 1),
        &mut |msg, f| eprintln!("{:3.0}% {msg}", f * 100.0),
    )
    .unwrap();
    // With the layout found in the CT (0.5 x 0.5 x 1.25 mm voxels) the radius's three beads in
    // the field, nearly in a line, turn the CT centres' ~0.07 mm errors into ~0.12 deg; with
    // the simulator's exact layout the X-ray side alone is measured.
    println!("layout from the CT:");
    check_demo_rsa(study.parent().unwrap(), 24, false, 0.15, 0.15);
    println!("exact layout (beads_ct.csv):");
    check_demo_rsa(study.parent().unwrap(), 24, true, 0.1, 0.1);
}

#[test]
fn beads_are_removed_from_the_demo_ct_and_frames() {
    let dir = tempfile::tempdir().unwrap();
    let demo = write_demo(
        dir.path(),
        &DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1),
        &mut |_, _| {},
    )
    .unwrap();
    let study = load_study(&demo.study_file).unwrap();
    let mut ct = study.ct.clone().unwrap();
    let beads = find_ct_beads(&ct, study.labels.as_ref(), &CtBeadSettings::default());
    assert_eq!(beads.len(), 8);
    inpaint_ct(&mut ct, study.labels.as_ref(), &beads);
    assert!(find_ct_beads(&ct, study.labels.as_ref(), &CtBeadSettings::default()).is_empty());
    // Around each former bead nothing is brighter than bone and its noise.
    let mut worst = f32::MIN;
    for b in &beads {
        let c = ct.voxel_index(b.centre_ct).round();
        for d in 0..27 {
            let o = DVec3::new(
                (d % 3) as f64 - 1.0,
                ((d / 3) % 3) as f64 - 1.0,
                (d / 9) as f64 - 1.0,
            );
            let ijk = c + o;
            worst = worst.max(ct.get(ijk.x as usize, ijk.y as usize, ijk.z as usize));
        }
    }
    println!("largest CT value next to a removed bead: {worst} HU");
    assert!(worst < 600.0, "{worst} HU");

    // Frames: after inpainting the detected beads, no bead is found there any more.
    let view = &study.views[0];
    let frame = view.images.frame(0).unwrap();
    let (w, h) = (frame.width as usize, frame.height as usize);
    let d = biplane::rsa::bead_diameter_px(&view.camera, 1.5, DVec3::ZERO).unwrap();
    let settings = DetectSettings::for_diameter(d);
    let before = detect_beads(&frame.data, w, h, &settings);
    // Steel beads stand out from the bone texture by their depth in -ln I (~0.2 against
    // ~0.05 at most here); six of the eight beads are in the small demo's field.
    let strong: Vec<DVec2> = before
        .iter()
        .filter(|b| b.contrast > 0.1)
        .map(|b| b.centre)
        .collect();
    assert_eq!(strong.len(), 6, "strong blobs in AP frame 0");
    let mut image = frame.data.clone();
    inpaint_frame(&mut image, w, h, &strong, inpaint_radius_px(d));
    let after = detect_beads(&image, w, h, &settings);
    let left = after
        .iter()
        .filter(|a| strong.iter().any(|s| (a.centre - *s).length() < d) && a.contrast > 0.05)
        .count();
    println!(
        "AP frame 0: {} strong beads before, {left} after inpainting",
        strong.len()
    );
    assert_eq!(left, 0);
}
