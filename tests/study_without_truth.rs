//! What a new user meets on a study with no demo truth beside it (issue 29, item 4), tried on
//! the small demo with and without its `truth.csv`: `register` without `--init` starts at the
//! truth when there is one, else runs the automatic search of `biplane init` for the bone and
//! says so on stderr instead of failing on the missing file; `track --bones` names only the
//! study's bones (an unknown one is refused with the list, an empty list is refused); and the
//! DRR benchmark poses the bone by the truth, else at the isocentre; a batch trial without
//! `init` searches its start as `track` does, once.

#![allow(clippy::unwrap_used)] // a test: failures panic on purpose

use std::path::Path;
use std::process::{Command, Output};

use biplane::drr::Backend;
use biplane::drr::bench::BenchConfig;
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use biplane::track::drr_bench::bench_drr;

fn biplane(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_biplane"))
        .args(args)
        .output()
        .unwrap()
}

fn register_json(study: &Path) -> (serde_json::Value, String) {
    let o = biplane(&[
        "register",
        study.to_str().unwrap(),
        "--bone",
        "radius",
        "--backend",
        "cpu",
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{stderr}");
    (serde_json::from_slice(&o.stdout).unwrap(), stderr)
}

#[test]
fn without_a_truth_register_searches_bench_drr_places_the_bone_and_track_checks_its_bones() {
    let dir = tempfile::tempdir().unwrap();
    let options = DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1).first_frames(2);
    let study = write_demo(dir.path(), &options, &mut |_, _| {})
        .unwrap()
        .study_file;

    // With the demo truth: the start is the truth itself.
    let (report, stderr) = register_json(&study);
    assert_eq!(report["start_error"][0].as_f64(), Some(0.0), "{report}");
    assert!(!stderr.contains("no --init"), "{stderr}");

    // An unknown or empty bone list is refused before anything runs, naming the bones.
    let out = dir.path().join("p.csv");
    let track = |bones: &str| {
        biplane(&[
            "track",
            study.to_str().unwrap(),
            "--bones",
            bones,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let unknown = track("radius,scaphoid");
    assert!(!unknown.status.success());
    let says = String::from_utf8_lossy(&unknown.stderr);
    assert!(
        says.contains("scaphoid") && says.contains("humerus, radius, ulna"),
        "{says}"
    );
    let empty = track(" , ");
    assert!(!empty.status.success());
    assert!(String::from_utf8_lossy(&empty.stderr).contains("names no bone"));
    assert!(!out.exists(), "a refused run writes nothing");

    let tiny = BenchConfig {
        roi_sizes: vec![64],
        batches: vec![2],
        min_time_s: 0.0,
    };
    let mut calls = 0;
    let bench = |calls: &mut usize| {
        bench_drr(&study, "ulna", Backend::Cpu, &tiny, &mut |done, total| {
            assert_eq!(total, 1);
            *calls += done;
        })
        .unwrap()
    };
    let at_truth = bench(&mut calls);
    assert_eq!(at_truth.posed, "demo truth at frame 0");
    assert_eq!(at_truth.result.rows.len(), 1);
    assert!(at_truth.result.rows[0].ms_per_drr > 0.0);

    // Without it: the DRR benchmark places the bone itself ...
    std::fs::remove_file(dir.path().join("truth.csv")).unwrap();
    let placed = bench(&mut calls);
    assert_eq!(placed.posed, "centroid at the isocentre");
    assert!(
        placed.result.rows[0].samples_per_s > 0.0,
        "the bone is in view"
    );
    assert_eq!(calls, 2, "one progress call per configuration");

    // ... and the automatic search runs, says so, and its pose is registered.
    let (report, stderr) = register_json(&study);
    assert!(
        stderr.contains("no --init and no demo truth") && stderr.contains("radius: done"),
        "{stderr}"
    );
    assert!(report["start_error"].is_null() && report["error"].is_null());
    let pose: Vec<f64> = report["pose"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(pose.len(), 16);
    assert!(pose.iter().all(|v| v.is_finite()));
    assert!(report["cost"].as_f64().unwrap().is_finite());

    // A batch trial without `init` searches its start too, writes it beside its CSV and
    // tracks from it; run again, the finished trial is skipped without a new search.
    let manifest = dir.path().join("batch.json");
    std::fs::write(
        &manifest,
        r#"{"trials": [{"study": "study.json", "bones": ["ulna"], "to": 0, "out": "b/ulna.csv"}]}"#,
    )
    .unwrap();
    let batch = || {
        let o = biplane(&["batch", manifest.to_str().unwrap(), "--backend", "cpu"]);
        let stderr = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{stderr}");
        stderr
    };
    let first = batch();
    assert!(first.contains("no --init and no demo truth"), "{first}");
    let start = biplane::io::pose_csv::read_pose_csv(&dir.path().join("b/ulna.start.csv")).unwrap();
    let tracked = biplane::io::pose_csv::read_pose_csv(&dir.path().join("b/ulna.csv")).unwrap();
    assert!(start.pose("ulna", 0).is_some() && tracked.pose("ulna", 0).is_some());
    let again = batch();
    assert!(!again.contains("no --init"), "no second search: {again}");
}
