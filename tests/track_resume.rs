//! `biplane track` as a library call on the small demo: a cancel after the first bone-frame
//! leaves exactly that row on disk, and `--resume` continues from it without redoing it; a
//! perturbed start (`--init perturb:DEG,MM`) is the truth moved by exactly that much.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::sync::atomic::{AtomicBool, Ordering};

use biplane::drr::CpuRenderer;
use biplane::io::pose_csv::read_pose_csv;
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use biplane::track::run::{Init, TrackArgs, run_track};
use biplane::track::{RegistrationSettings, TrackEvent};
use glam::DVec3;

#[test]
fn cancel_keeps_finished_frames_and_resume_continues() {
    let dir = tempfile::tempdir().unwrap();
    let summary = write_demo(
        dir.path(),
        &DemoOptions::new(Trial::PlriDislocation, DemoSize::Small, 1),
        &mut |_, _| {},
    )
    .unwrap();
    let out = dir.path().join("poses.csv");
    let args = TrackArgs {
        study: summary.study_file.clone(),
        bones: vec!["ulna".into()],
        from: 0,
        to: Some(2),
        init: Init::Truth,
        seed: 1,
        out: out.clone(),
        resume: false,
        force: false,
        preprocess: Default::default(),
    };
    let settings = RegistrationSettings {
        restarts: 0,
        ..RegistrationSettings::for_image_width(256)
    };
    let cancel = AtomicBool::new(false);
    let first = run_track(
        &args,
        &settings,
        &CpuRenderer::new(),
        &cancel,
        &mut |e| {
            if matches!(e, TrackEvent::FrameDone { .. }) {
                cancel.store(true, Ordering::Relaxed);
            }
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(first.cancelled);
    assert_eq!(first.done, 1);
    let rows = read_pose_csv(&out).unwrap().rows;
    assert_eq!(rows.iter().map(|r| r.frame).collect::<Vec<_>>(), [0]);

    let resumed = TrackArgs {
        resume: true,
        ..args
    };
    let mut frames = Vec::new();
    let second = run_track(
        &resumed,
        &settings,
        &CpuRenderer::new(),
        &AtomicBool::new(false),
        &mut |e| {
            if let TrackEvent::FrameDone { result, .. } = e {
                frames.push(result.frame);
            }
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(!second.cancelled);
    assert_eq!(frames, [1, 2]);
    let table = read_pose_csv(&out).unwrap();
    assert_eq!(
        table.rows.iter().map(|r| r.frame).collect::<Vec<_>>(),
        [0, 1, 2]
    );
    assert_eq!(table.extra_columns, biplane::track::run::TRACK_COLUMNS);
    let truth = read_pose_csv(&dir.path().join("truth.csv")).unwrap();
    let study = biplane::io::study_file::load_study(&summary.study_file).unwrap();
    let centroid = biplane::track::bone_models(
        &study,
        &["ulna".to_string()],
        &biplane::drr::BoneModelOptions::default(),
    )
    .unwrap()["ulna"]
        .centroid_ct();
    for r in &table.rows {
        let t = truth.pose("ulna", r.frame).unwrap().pose;
        let deg = t.rotation_angle_to_deg(&r.pose);
        let mm = (t.apply(centroid) - r.pose.apply(centroid)).length();
        println!("frame {}: {deg:.2} deg, {mm:.2} mm from the truth", r.frame);
        // Measured on the small PLRI demo (seed 1), the ulna alone, the same in repeated
        // runs: 1.66, 1.53, 1.26 deg and 0.29, 0.29, 0.33 mm at the centroid over frames
        // 0-2.
        assert!(deg < 2.5, "frame {}: {deg} deg from the truth", r.frame);
        assert!(mm < 0.8, "frame {}: {mm} mm from the truth", r.frame);
        assert_ne!(table.extra(r, "status"), Some("failed"));
    }
    // A perturbed start (`--init perturb:2,2`): the truth turned by exactly 2 deg about the
    // pivot and shifted 2 mm, the same for the same seed, another for another seed.
    let init = Init::parse("perturb:2,2").unwrap();
    let pivot = DVec3::new(5.0, -3.0, 40.0);
    let t0 = truth.pose("ulna", 0).unwrap().pose;
    let init_path = init.table_path(&summary.study_file);
    let init_table = read_pose_csv(&init_path).unwrap();
    let start = |seed| {
        init.start_pose(&init_table, &init_path, "ulna", 0, pivot, seed)
            .unwrap()
    };
    let a = start(7);
    assert!((t0.rotation_angle_to_deg(&a) - 2.0).abs() < 1e-9);
    assert!(((a.apply(pivot) - t0.apply(pivot)).length() - 2.0).abs() < 1e-9);
    assert_eq!(a, start(7));
    assert_ne!(a, start(8));
    let missing = init.start_pose(&init_table, &init_path, "ulna", 999, pivot, 7);
    assert!(missing.unwrap_err().to_string().contains("frame 999"));
}
