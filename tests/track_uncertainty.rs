//! The per-DOF uncertainty as a user meets it: `biplane track` on the small demo (radius and
//! ulna, frames 0-5, from a start 2 deg / 2 mm off the truth) writes six standard deviations
//! on every row it registered, none below the model floor, and `biplane validate --json`
//! finds at least 80% of the errors within two of them. (The constants were chosen at the
//! full demo's 1024 px; at the small demo's 256 px the deviations are wider than the errors,
//! see `docs/UNCERTAINTY.md`, so this checks that they are not too small, the harmful side.)

#![allow(clippy::unwrap_used)] // a test: failures panic on purpose

use std::process::Command;

use biplane::io::pose_csv::read_pose_csv;
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use biplane::track::uncertainty::{MODEL_FLOOR_DEG, MODEL_FLOOR_MM, SD_COLUMNS};

#[test]
fn tracked_rows_carry_deviations_that_cover_their_errors() {
    let dir = tempfile::tempdir().unwrap();
    let options = DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1).first_frames(6);
    let study = write_demo(dir.path(), &options, &mut |_, _| {})
        .unwrap()
        .study_file;
    let out = dir.path().join("p.csv");
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_biplane"))
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let (study, out_text) = (study.to_str().unwrap(), out.to_str().unwrap());
    run(&[
        "track",
        study,
        "--bones",
        "radius,ulna",
        "--init",
        "perturb:2,2",
        "--to",
        "5",
        "--backend",
        "cpu",
        "--out",
        out_text,
    ]);
    let table = read_pose_csv(&out).unwrap();
    assert_eq!(table.rows.len(), 12);
    for r in &table.rows {
        if table.extra(r, "status") == Some("failed") {
            continue;
        }
        for (i, c) in SD_COLUMNS.iter().enumerate() {
            let sd: f64 = table.extra(r, c).unwrap().parse().unwrap();
            let floor = if i < 3 {
                MODEL_FLOOR_DEG
            } else {
                MODEL_FLOOR_MM
            };
            assert!(
                sd.is_finite() && sd >= floor - 1e-12,
                "{} frame {} {c} {sd}",
                r.bone,
                r.frame
            );
        }
    }
    let truth = dir.path().join("truth.csv");
    let json = run(&[
        "validate",
        "--poses",
        out_text,
        "--truth",
        truth.to_str().unwrap(),
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_str(&json).unwrap();
    for bone in ["radius", "ulna"] {
        let u = &report["bones"][bone]["uncertainty"];
        let coverage = u["coverage_2sd"].as_f64().unwrap();
        assert!(coverage >= 0.8, "{bone}: {u}");
        assert_eq!(u["frames"].as_u64(), Some(6), "{bone}");
    }
}
