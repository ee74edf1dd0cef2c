//! End-to-end loading of whole studies: a `study.json` built here from small synthetic files
//! (NIfTI CT + labels, PNG frames, inline and MayaCam cameras), the real Autoscoper wrist
//! trial, and `biplane info --json` on both; plus the bad-study errors the CLI must report.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

mod common;

use std::path::Path;
use std::process::Command;

use biplane::io::image_sequence::write_png16;
use biplane::io::nifti::{NiftiDataType, write_nifti};
use biplane::io::study_file::load_study;
use biplane::model::{BoneData, Volume};
use glam::DVec3;

const MAYACAM: &str = "image size\n24,20\n\ncamera matrix\n100,0,11.5\n0,100,9.5\n0,0,1\n\n\
rotation\n0,0,-1\n0,1,0\n1,0,0\n\ntranslation\n0\n0\n500\n";

/// Writes a 10x8x6 CT with two labelled boxes, 3 frames per view of 24x20 px, and a study
/// file; returns the study path.
fn write_study(dir: &Path, lat_images: &str) -> std::path::PathBuf {
    let dims = [10, 8, 6];
    let n = dims[0] * dims[1] * dims[2];
    let mut hu = vec![-1000.0f32; n];
    let mut labels = vec![0.0f32; n];
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let idx = i + dims[0] * (j + dims[1] * k);
                if (1..=3).contains(&i) && (2..=5).contains(&j) && k >= 1 {
                    labels[idx] = 2.0;
                    hu[idx] = 300.0 + i as f32;
                } else if (6..=8).contains(&i) && j <= 2 && k <= 3 {
                    labels[idx] = 3.0;
                    hu[idx] = 500.0;
                }
            }
        }
    }
    let spacing = DVec3::new(0.5, 0.75, 1.25);
    let origin = DVec3::new(-10.0, 20.0, 5.0);
    let ct = Volume::axis_aligned(dims, spacing, origin, hu).unwrap();
    let lab = Volume::axis_aligned(dims, spacing, origin, labels).unwrap();
    write_nifti(&dir.join("ct.nii.gz"), &ct, NiftiDataType::I16).unwrap();
    write_nifti(&dir.join("labels.nii.gz"), &lab, NiftiDataType::U8).unwrap();
    for view in ["ap", "lat", "lat_small"] {
        std::fs::create_dir_all(dir.join(view)).unwrap();
        let (w, h) = if view == "lat_small" {
            (16, 20)
        } else {
            (24, 20)
        };
        for f in 0..3 {
            let px: Vec<u16> = (0..w * h).map(|i| (i * 37 + f * 1000) as u16).collect();
            write_png16(&dir.join(view).join(format!("f{f:03}.png")), w, h, &px).unwrap();
        }
    }
    std::fs::write(dir.join("lat_cam.txt"), MAYACAM).unwrap();
    let study = format!(
        r#"{{"format": "biplane-study/1", "name": "synthetic", "frame_rate_hz": 12.5,
        "ct": {{"path": "ct.nii.gz"}},
        "labels": {{"path": "labels.nii.gz", "bones": {{"radius": 2, "ulna": 3}}}},
        "views": [
          {{"name": "AP", "images": "ap/", "time_offset_s": 0.0,
            "camera": {{"width": 24, "height": 20,
                       "K": [[100,0,11.5],[0,100,9.5],[0,0,1]],
                       "R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0,0,500]}}}},
          {{"name": "LAT", "images": "{lat_images}", "time_offset_s": 0.04,
            "camera": {{"calibration": "lat_cam.txt", "format": "mayacam2"}}}}]}}"#
    );
    let path = dir.join("study.json");
    std::fs::write(&path, study).unwrap();
    path
}

fn biplane(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_biplane"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn synthetic_study_loads_with_labels_and_both_camera_kinds() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_study(dir.path(), "lat/");
    let study = load_study(&path).unwrap();
    assert_eq!(study.views.len(), 2);
    assert_eq!(study.frame_count(), 3);
    assert!((study.frame_time_s(1, 2) - (2.0 / 12.5 + 0.04)).abs() < 1e-12);
    let lat = study.view("lat").unwrap();
    assert!((lat.camera.center() - DVec3::new(-500.0, 0.0, 0.0)).length() < 1e-9);
    let names: Vec<&str> = study.bones.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["radius", "ulna"]);
    assert_eq!(study.bones[0].data, BoneData::Label(2));
    let ct = study.ct.as_ref().unwrap();
    assert_eq!(ct.dims, [10, 8, 6]);
    assert_eq!(ct.get(2, 3, 2), 302.0);
    let frame = lat.images.frame(1).unwrap();
    assert_eq!(
        (frame.width, frame.height, frame.max_value),
        (24, 20, 65535.0)
    );
    assert_eq!(frame.data[1], 1037.0);
}

#[test]
fn info_json_lists_views_ct_and_bones_with_label_boxes() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_study(dir.path(), "lat/");
    let out = biplane(&["info", path.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let views = json["views"].as_array().unwrap();
    assert_eq!(views.len(), 2);
    assert_eq!(views[1]["name"], "LAT");
    assert_eq!(views[1]["frames"], 3);
    assert_eq!(
        views[0]["camera_center_mm"],
        serde_json::json!([0.0, 0.0, -500.0])
    );
    let volumes = json["volumes"].as_array().unwrap();
    let names: Vec<&str> = volumes
        .iter()
        .map(|v| v["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["ct", "radius", "ulna"]);
    assert_eq!(volumes[0]["dims"], serde_json::json!([10, 8, 6]));
    // radius: i 1..=3, j 2..=5, k 1..=5 -> box from the voxel edges.
    let bbox: Vec<Vec<f64>> = serde_json::from_value(volumes[1]["bbox_mm"].clone()).unwrap();
    let expect = [
        [-10.0 + 0.5 * 0.5, 20.0 + 1.5 * 0.75, 5.0 + 0.5 * 1.25],
        [-10.0 + 3.5 * 0.5, 20.0 + 5.5 * 0.75, 5.0 + 5.5 * 1.25],
    ];
    for (got, want) in bbox.iter().flatten().zip(expect.iter().flatten()) {
        assert!((got - want).abs() < 1e-4, "{bbox:?} vs {expect:?}");
    }
    assert_eq!(volumes[1]["dims"], serde_json::json!([3, 4, 5]));
    assert_eq!(volumes[2]["value_range"], serde_json::json!([500.0, 500.0]));
}

#[test]
fn bad_studies_fail_with_the_file_and_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    // Frames of the wrong size for the calibration.
    let path = write_study(dir.path(), "lat_small/");
    let out = biplane(&["info", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("lat_cam.txt") && err.contains("24"), "{err}");
    // A path that does not exist.
    let path = write_study(dir.path(), "missing/");
    let out = biplane(&["info", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("missing"), "{err}");
    // A label that does not occur.
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\"ulna\": 3", "\"ulna\": 9")
        .replace("missing/", "lat/");
    std::fs::write(&path, text).unwrap();
    let out = biplane(&["info", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("ulna") && err.contains('9'),
        "{err}"
    );
    // NaN in an inline camera.
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\"ulna\": 9", "\"ulna\": 3")
        .replace("[0,0,500]", "[0,0,NaN]");
    std::fs::write(&path, text).unwrap();
    let out = biplane(&["info", path.to_str().unwrap()]);
    assert!(!out.status.success(), "NaN is not JSON and must be refused");
    assert!(String::from_utf8_lossy(&out.stderr).contains("study.json"));
}

#[test]
fn autoscoper_wrist_trial_loads_as_a_study() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let cfg = data.join("autoscoper-wrist/wrist.cfg");
    let out = biplane(&["info", cfg.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let views = json["views"].as_array().unwrap();
    assert_eq!(views.len(), 2);
    for v in views {
        assert_eq!(
            (
                v["width"].as_u64(),
                v["height"].as_u64(),
                v["frames"].as_u64()
            ),
            (Some(1760), Some(1760), Some(2))
        );
    }
    let volumes = json["volumes"].as_array().unwrap();
    let dims: Vec<serde_json::Value> = volumes.iter().map(|v| v["dims"].clone()).collect();
    assert_eq!(
        dims,
        [
            serde_json::json!([68, 86, 128]),
            serde_json::json!([65, 45, 112]),
            serde_json::json!([60, 59, 116])
        ]
    );
    for v in volumes {
        assert_eq!(
            v["spacing_mm"],
            serde_json::json!([0.39625, 0.39625, 0.625])
        );
    }
}

#[test]
fn validate_takes_the_bone_centroids_from_an_autoscoper_trial() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let cfg = data.join("autoscoper-wrist/wrist.cfg");
    let poses = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/wrist/radius_poses.csv");
    // The same poses moved 1 mm along lab x (the 4th column of the matrix, m03).
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(poses).unwrap();
    let mut lines = text.lines();
    let mut moved = format!("{}\n", lines.next().unwrap());
    for line in lines {
        let mut fields: Vec<String> = line.split(',').map(str::to_owned).collect();
        fields[6] = (fields[6].parse::<f64>().unwrap() + 1.0).to_string();
        moved += &format!("{}\n", fields.join(","));
    }
    let moved_path = dir.path().join("moved.csv");
    std::fs::write(&moved_path, moved).unwrap();
    let validate = |a: &str| {
        let out = biplane(&[
            "validate",
            "--poses",
            a,
            "--truth",
            poses,
            "--study",
            cfg.to_str().unwrap(),
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        json["bones"]["rad_dcm_cropped"].clone()
    };
    let same = validate(poses);
    assert_eq!(same["frames"], 2);
    // (The angle of R^T R for R = R is the arc cosine of a rounded 1: ~1e-6 deg.)
    assert!(same["rotation_mae_deg"].as_f64().unwrap() < 1e-4);
    assert_eq!(same["translation_mae_mm"].as_f64(), Some(0.0));
    let shifted = validate(moved_path.to_str().unwrap());
    assert!((shifted["translation_mae_mm"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert!(shifted["rotation_mae_deg"].as_f64().unwrap() < 1e-4);
}

#[test]
fn settings_and_preprocessing_are_read_inline_or_from_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let study = write_study(dir.path(), "lat/");
    let study = study.to_str().unwrap();
    let register = |flag: &str, value: &str| {
        let out = biplane(&[
            "register", study, "--bone", "radius", "--frame", "0", flag, value,
        ]);
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // An inline object that is not valid settings is refused, quoting it.
    let err = register("--settings", r#"{"levels": "x"}"#);
    assert!(
        err.contains(r#"{"levels": "x"}"#) && err.contains("not valid"),
        "{err}"
    );
    let err = register("--preprocess", r#"{"bead_mm": true}"#);
    assert!(
        err.contains("bead_mm") && err.contains("not valid"),
        "{err}"
    );
    // Filters that parse but cannot be used are refused, naming the field.
    let err = register("--preprocess", r#"{"filters": {"smooth_sigma_px": -1}}"#);
    assert!(
        err.contains("filters.smooth_sigma_px") && err.contains("-1"),
        "{err}"
    );
    // A valid one is taken: the run goes on to fail for want of a start pose (no truth.csv).
    let err = register("--settings", r#"{"max_generations": 2}"#);
    assert!(!err.contains("not valid"), "{err}");
    // A file is read as before, and named when it is not valid.
    let file = dir.path().join("settings.json");
    std::fs::write(&file, r#"{"levels": "x"}"#).unwrap();
    let err = register("--settings", file.to_str().unwrap());
    assert!(
        err.contains("settings.json") && err.contains("not valid"),
        "{err}"
    );
}
