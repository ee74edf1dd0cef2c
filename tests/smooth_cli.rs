//! `biplane smooth` and `track --smooth` on the small plri-dislocation demo: the demo truth
//! measured with seeded noise of known standard deviations along each bone's principal axes
//! (a keyframe and a failed frame among them) is smoothed closer to the truth, the keyframe
//! is kept, the failed frame filled, the layout kept; rows without standard deviations, a
//! bad one and an output over the input are refused naming the file.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::path::{Path, PathBuf};
use std::process::Command;

use biplane::drr::BoneModelOptions;
use biplane::io::open::open_study;
use biplane::io::pose_csv::{PoseTable, read_pose_csv, write_pose_csv};
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use biplane::track::bone_models;
use biplane::track::uncertainty::SD_COLUMNS;
use biplane::validation::ct_axes::validate;
use glam::{DMat3, DVec3};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Standard deviations of the noise: the long-axis turn is the weak one, as in tracking.
const SD: [f64; 6] = [0.6, 0.1, 0.1, 0.1, 0.15, 0.1];
const KEYFRAME: usize = 5;
const FAILED: usize = 9;

fn biplane(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_biplane"))
        .args(args)
        .output()
        .unwrap()
}

/// The small demo's study and a noisy copy of its truth with the tracker's columns.
fn noisy_demo(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let options = DemoOptions {
        frames: Some(24),
        ..DemoOptions::new(Trial::PlriDislocation, DemoSize::Small, 1)
    };
    let summary = write_demo(dir, &options, &mut |_, _| {}).unwrap();
    let truth_path = dir.join("truth.csv");
    let truth = read_pose_csv(&truth_path).unwrap();
    let study = open_study(&summary.study_file).unwrap();
    let bones = vec!["radius".to_string(), "ulna".to_string()];
    let models = bone_models(&study, &bones, &BoneModelOptions::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let mut table = PoseTable {
        extra_columns: ["cost", "status", "evaluations", "ms", "reason"]
            .into_iter()
            .chain(SD_COLUMNS)
            .map(String::from)
            .collect(),
        rows: Vec::new(),
    };
    for r in truth.rows.iter().filter(|r| bones.contains(&r.bone)) {
        let model = &models[&r.bone];
        let a = model.principal_axes().unwrap();
        let axes = r.pose.rotation * DMat3::from_cols(a.axes[0], a.axes[1], a.axes[2]);
        let e: Vec<f64> = SD.iter().map(|s| s * unit.sample(&mut rng)).collect();
        let turn = axes * DVec3::new(e[0], e[1], e[2]);
        let shift = axes * DVec3::new(e[3], e[4], e[5]);
        let params = biplane::optim::PoseParameters::new(r.pose, model.centroid_ct());
        let mut row = r.clone();
        row.pose = params.pose(&[turn.x, turn.y, turn.z, shift.x, shift.y, shift.z]);
        let status = match r.frame {
            KEYFRAME => "keyframe",
            FAILED => "failed",
            _ => "converged",
        };
        let sd: Vec<String> = if status == "converged" {
            SD.iter().map(f64::to_string).collect()
        } else {
            vec![String::new(); 6]
        };
        row.extra = ["0.5", status, "100", "10", ""]
            .into_iter()
            .map(String::from)
            .chain(sd)
            .collect();
        if status == "failed" {
            // A failed frame's pose is whatever the search left: far off.
            row.pose = biplane::model::Pose::from_translation(DVec3::new(30.0, 0.0, 0.0))
                .then_after(&row.pose);
        }
        table.rows.push(row);
    }
    let poses = dir.join("noisy.csv");
    write_pose_csv(&poses, &table).unwrap();
    (summary.study_file, poses, truth_path)
}

fn mae(poses: &Path, truth: &Path, bone: &str) -> (f64, f64) {
    let report = validate(poses, truth, None).unwrap();
    let b = &report.bones[bone];
    (b.rotation_mae_deg, b.translation_mae_mm)
}

#[test]
fn smoothing_brings_noisy_poses_closer_and_keeps_keyframes() {
    let dir = tempfile::tempdir().unwrap();
    let (study, noisy, truth_path) = noisy_demo(dir.path());
    let out = dir.path().join("smooth.csv");
    let o = biplane(&[
        "smooth",
        study.to_str().unwrap(),
        "--poses",
        noisy.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let radius = &report["bones"]["radius"];
    assert_eq!(radius["filled"], 1, "{report}");
    assert_eq!(radius["fixed"], 1, "{report}");
    let input = read_pose_csv(&noisy).unwrap();
    let smoothed = read_pose_csv(&out).unwrap();
    assert_eq!(smoothed.extra_columns, input.extra_columns);
    assert_eq!(smoothed.rows.len(), input.rows.len());
    let truth = read_pose_csv(&truth_path).unwrap();
    for bone in ["radius", "ulna"] {
        // The keyframe is kept bit for bit, with its (empty) standard deviations.
        let key_in = input.pose(bone, KEYFRAME).unwrap();
        let key_out = smoothed.pose(bone, KEYFRAME).unwrap();
        assert_eq!(key_in, key_out);
        // The failed frame is filled from its neighbours, its status kept.
        let filled = smoothed.pose(bone, FAILED).unwrap();
        assert_eq!(smoothed.extra(filled, "status"), Some("failed"));
        let true_pose = truth.pose(bone, FAILED).unwrap().pose;
        let c = filled.pose.apply(DVec3::ZERO) - true_pose.apply(DVec3::ZERO);
        assert!(
            c.length() < 5.0,
            "{bone}: the filled frame is {} mm off",
            c.length()
        );
        let sd: f64 = smoothed
            .extra(filled, SD_COLUMNS[0])
            .unwrap()
            .parse()
            .unwrap();
        assert!(sd > 0.0 && sd.is_finite());
    }
    // Against the truth, the failed frame left out of both (its raw pose is 30 mm off).
    let drop_failed = |path: &Path, name: &str| {
        let mut t = read_pose_csv(path).unwrap();
        t.rows.retain(|r| r.frame != FAILED);
        let p = dir.path().join(name);
        write_pose_csv(&p, &t).unwrap();
        p
    };
    let raw = drop_failed(&noisy, "raw_ok.csv");
    let smooth = drop_failed(&out, "smooth_ok.csv");
    for bone in ["radius", "ulna"] {
        let (r0, t0) = mae(&raw, &truth_path, bone);
        let (r1, t1) = mae(&smooth, &truth_path, bone);
        assert!(r1 < 0.85 * r0, "{bone}: rotation MAE {r0} -> {r1}");
        assert!(t1 < t0, "{bone}: translation MAE {t0} -> {t1}");
    }
}

#[test]
fn rows_without_standard_deviations_need_sd_and_the_input_stays() {
    let dir = tempfile::tempdir().unwrap();
    let (study, noisy, _) = noisy_demo(dir.path());
    let mut table = read_pose_csv(&noisy).unwrap();
    let col = table
        .extra_columns
        .iter()
        .position(|c| c == SD_COLUMNS[2])
        .unwrap();
    let bare = dir.path().join("bare.csv");
    for r in &mut table.rows {
        for e in &mut r.extra[col - 2..] {
            e.clear();
        }
    }
    write_pose_csv(&bare, &table).unwrap();
    let out = dir.path().join("s.csv");
    let run = |poses: &Path, extra: &[&str]| {
        let mut args = vec![
            "smooth",
            study.to_str().unwrap(),
            "--poses",
            poses.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        biplane(&args)
    };
    let o = run(&bare, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("bare.csv") && err.contains("--sd"), "{err}");
    let o = run(&bare, &["--sd", "0.5,0.2", "--motion", "acceleration"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read_pose_csv(&out).unwrap().rows.len(), table.rows.len());
    // A negative standard deviation is named with its column.
    table.rows[0].extra[col] = "-1".into();
    write_pose_csv(&bare, &table).unwrap();
    let err = String::from_utf8_lossy(&run(&bare, &["--sd", "0.5,0.2"]).stderr).into_owned();
    assert!(
        err.contains("bare.csv") && err.contains(SD_COLUMNS[2]),
        "{err}"
    );
    // The raw poses are never overwritten.
    let before = std::fs::read(&noisy).unwrap();
    let o = biplane(&[
        "smooth",
        study.to_str().unwrap(),
        "--poses",
        noisy.to_str().unwrap(),
        "--out",
        noisy.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert_eq!(std::fs::read(&noisy).unwrap(), before);
}

#[test]
fn track_smooth_writes_the_smoothed_copy_beside_the_raw_poses() {
    let dir = tempfile::tempdir().unwrap();
    let (study, _, _) = noisy_demo(dir.path());
    let out = dir.path().join("p.csv");
    let o = biplane(&[
        "track",
        study.to_str().unwrap(),
        "--bones",
        "ulna",
        "--to",
        "3",
        "--backend",
        "cpu",
        "--settings",
        r#"{"restarts": 0}"#,
        "--out",
        out.to_str().unwrap(),
        "--smooth",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let raw = read_pose_csv(&out).unwrap();
    let smoothed = read_pose_csv(&dir.path().join("p.smoothed.csv")).unwrap();
    assert_eq!(raw.rows.len(), 4);
    assert_eq!(smoothed.rows.len(), 4);
    assert_eq!(smoothed.extra_columns, raw.extra_columns);
    assert!(String::from_utf8_lossy(&o.stdout).contains("p.smoothed.csv"));
}
