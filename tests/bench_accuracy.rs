//! `biplane bench accuracy` run as a user would, on the small demo's variants 0 and 1 (four
//! frames of the radius, the demos generated into a cache folder of its own): the JSON holds
//! a row per variant with finite, small errors and its true factors, and a summary whose
//! median and worst are those of the rows; with `--smooth --keep-poses` each row also has
//! the smoothed poses' errors and their SDs' coverage, the summary their spread, and both
//! pose CSVs are kept; a bad `--variants` is refused by name.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::process::{Command, Output};

/// Runs the built `biplane bench accuracy` with `args`, its demos cached in `cache`.
fn bench(cache: &std::path::Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_biplane"))
        .args(["bench", "accuracy"])
        .args(args)
        .env("BIPLANE_CACHE_DIR", cache)
        .output()
        .unwrap()
}

#[test]
fn accuracy_on_two_small_variants_gives_rows_and_their_summary() {
    let cache = tempfile::tempdir().unwrap();
    let kept = cache.path().join("kept");
    let out = bench(
        cache.path(),
        &[
            "--smooth",
            "--keep-poses",
            kept.to_str().unwrap(),
            "--size",
            "small",
            "--trial",
            "phantom-rotation",
            "--variants",
            "0,1",
            "--frames",
            "0..3",
            "--bones",
            "radius",
            "--backend",
            "cpu",
            "--json",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // A progress line per variant.
    assert!(
        stderr.contains("[1/2] phantom-rotation variant 0: radius"),
        "{stderr}"
    );
    assert!(
        stderr.contains("[2/2] phantom-rotation variant 1: radius"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{report:#}");
    let mut deg = Vec::new();
    let mut smoothed_deg = Vec::new();
    for (row, variant) in rows.iter().zip([0, 1]) {
        assert_eq!(row["variant"], variant);
        assert_eq!(row["bone"], "radius");
        assert_eq!(row["trial"], "phantom-rotation");
        assert_eq!(row["frames"], 4);
        assert_eq!(row["factors"]["number"], variant);
        let (r, t) = (
            row["rotation_mae_deg"].as_f64().unwrap(),
            row["translation_mae_mm"].as_f64().unwrap(),
        );
        assert!(r.is_finite() && r < 2.0, "rotation MAE {r} deg: {row:#}");
        assert!(t.is_finite() && t < 2.0, "translation MAE {t} mm: {row:#}");
        let worst = row["worst_rotation"]["error"].as_f64().unwrap();
        assert!(worst >= r, "worst {worst} below the MAE {r}");
        assert!(row["worst_rotation"]["frame"].as_u64().unwrap() <= 3);
        assert!(row["seconds_per_bone_frame"].as_f64().unwrap() > 0.0);
        let smoothed = row["smoothed"]["rotation_mae_deg"].as_f64().unwrap();
        assert!(
            smoothed.is_finite() && smoothed < 2.0,
            "smoothed rotation MAE {smoothed} deg: {row:#}"
        );
        smoothed_deg.push(smoothed);
        // The smoothed rows' SDs are checked against the truth like the tracked ones.
        let covered = &row["smoothed_uncertainty"];
        assert_eq!(covered["frames"], 4, "{row:#}");
        let within = covered["coverage_2sd"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&within), "{row:#}");
        deg.push(r);
        // Both pose CSVs are kept, with a row per frame; the smoothed poses differ from the
        // tracked ones.
        let name = format!("phantom-rotation-variant{variant}");
        let raw = std::fs::read_to_string(kept.join(format!("{name}.csv"))).unwrap();
        let smooth = std::fs::read_to_string(kept.join(format!("{name}.smoothed.csv"))).unwrap();
        assert_eq!(raw.lines().count(), 5, "{raw}");
        assert_eq!(smooth.lines().count(), 5, "{smooth}");
        assert_ne!(raw, smooth);
    }
    // Variant 1's factors are not the standard demo's.
    assert_ne!(rows[1]["factors"]["anatomy"], rows[0]["factors"]["anatomy"]);
    let summary = report["summary"].as_array().unwrap();
    assert_eq!(summary.len(), 1);
    let spread = &summary[0]["rotation_mae_deg"];
    // Of two variants the (upper) median is the worst.
    assert_eq!(spread["median"].as_f64().unwrap(), deg[0].max(deg[1]));
    assert_eq!(spread["worst"].as_f64().unwrap(), deg[0].max(deg[1]));
    let worst_variant = if deg[1] > deg[0] { 1 } else { 0 };
    assert_eq!(spread["worst_variant"], worst_variant);
    assert_eq!(summary[0]["variants"], 2);
    assert_eq!(
        summary[0]["smoothed"][0]["median"].as_f64().unwrap(),
        smoothed_deg[0].max(smoothed_deg[1])
    );
    assert_eq!(report["options"]["variants"], serde_json::json!([0, 1]));
    assert_eq!(report["options"]["size"], "small");
}

#[test]
fn a_bad_variant_list_is_refused_by_name() {
    let cache = tempfile::tempdir().unwrap();
    for (variants, problem) in [
        ("1..x", "\"x\" is not a whole number"),
        ("4..2", "backwards"),
    ] {
        let out = bench(cache.path(), &["--size", "small", "--variants", variants]);
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("--variants") && stderr.contains(problem),
            "{variants}: {stderr}"
        );
    }
    // Nothing was generated for a refused run.
    assert_eq!(std::fs::read_dir(cache.path()).unwrap().count(), 0);
}
