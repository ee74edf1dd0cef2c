//! `biplane bench init` run as a user would, on the small phantom-rotation demo (one frame,
//! the radius and the ulna clicked, the demo generated into a cache folder of its own): every
//! search has its own error and the error after the registration that follows it, success is
//! judged on the latter, and the table's row holds what its one search measured.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::process::Command;

#[test]
fn bench_init_judges_each_bone_after_the_frames_registration() {
    let cache = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_biplane"))
        .args([
            "bench",
            "init",
            "--size",
            "small",
            "--trial",
            "phantom-rotation",
            "--frames",
            "1",
            "--bones",
            "radius,ulna",
            "--mode",
            "assisted",
            "--json",
        ])
        .env("BIPLANE_CACHE_DIR", cache.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("search") && stderr.contains("registered"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let trials = report["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 2, "{report:#}");
    let number = |v: &serde_json::Value| v.as_f64().unwrap();
    for t in trials {
        assert_eq!(t["mode"], "assisted");
        let error = [number(&t["error"][0]), number(&t["error"][1])];
        let search = [number(&t["search_error"][0]), number(&t["search_error"][1])];
        assert!(error.iter().chain(&search).all(|e| e.is_finite()), "{t}");
        assert!(number(&t["seconds"]) > 0.0 && number(&t["register_seconds"]) > 0.0);
        assert_eq!(
            t["success"].as_bool().unwrap(),
            error[0] <= 0.5 && error[1] <= 0.5,
            "{t}"
        );
    }
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{report:#}");
    for (row, t) in rows.iter().zip(trials) {
        assert_eq!(row["bone"], t["bone"]);
        assert_eq!(row["n"], 1);
        assert_eq!(row["median_error"], t["error"]);
        assert_eq!(row["median_search_error"], t["search_error"]);
        let success = if t["success"].as_bool().unwrap() {
            1.0
        } else {
            0.0
        };
        assert_eq!(number(&row["success"]), success);
        let seconds = number(&t["seconds"]) + number(&t["register_seconds"]);
        assert!(
            (number(&row["median_seconds"]) - seconds).abs() < 1e-9,
            "{row}"
        );
    }
}
