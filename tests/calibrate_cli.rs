//! `biplane calibrate` on small synthetic files: a 3 x 3 x 3 object seen by a known camera,
//! clicks off by a fixed sub-pixel pattern and one misclick. The JSON report gives the source
//! near the true one, flags the misclick, and the saved MayaCam 2.0 and inline cameras load
//! back to the fitted camera; the size comes from --image; bad inputs fail with messages that
//! name the file and the line.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::path::Path;
use std::process::{Command, Output};

use biplane::io::calibration::{CalibrationFormat, load_calibration};
use biplane::io::image_sequence::write_png16;
use biplane::io::study_file::CameraEntry;
use biplane::model::Camera;
use glam::{DVec2, DVec3};

const SIZE: u32 = 1024;

/// A camera 800 mm from the origin looking along an oblique axis.
fn truth() -> Camera {
    let forward = DVec3::new(0.2, 1.0, -0.3).normalize();
    Camera::aimed(-forward * 800.0, forward, DVec3::Z, 2800.0, SIZE).unwrap()
}

/// Writes the object and view files into `dir`: 27 markers 60 mm apart, marker `m13` clicked
/// 9 px off.
fn write_inputs(dir: &Path) {
    let cam = truth();
    let mut object = String::from("name,x_mm,y_mm,z_mm\n");
    let mut view = String::from("name,u,v\n");
    for m in 0..27 {
        let x = DVec3::new((m % 3) as f64, (m / 3 % 3) as f64, (m / 9) as f64) * 60.0 - 60.0;
        let a = m as f64 * 2.4;
        let mut px = cam.project(x).unwrap() + DVec2::new(a.cos(), a.sin()) * 0.3;
        if m == 13 {
            px += DVec2::new(6.0, 7.0);
        }
        object += &format!("m{m},{},{},{}\n", x.x, x.y, x.z);
        view += &format!("m{m},{},{}\n", px.x, px.y);
    }
    std::fs::write(dir.join("obj.csv"), object).unwrap();
    std::fs::write(dir.join("view.csv"), view).unwrap();
}

fn biplane(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_biplane"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn calibrates_reports_and_saves_both_forms() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path());
    let base = ["calibrate", "--object", "obj.csv", "--points", "view.csv"];
    let o = biplane(
        dir.path(),
        &[
            &base[..],
            &["--size", "1024x1024", "--out", "cam.txt", "--json"],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let source: Vec<f64> = report["source_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let source = DVec3::new(source[0], source[1], source[2]);
    let cam = truth();
    assert!(
        (source - cam.center()).length() < 5.0,
        "source {source} vs {}",
        cam.center()
    );
    let rms = report["rms_px"].as_f64().unwrap();
    assert!(rms < 0.4, "rms {rms}");
    let residuals = report["residuals"].as_array().unwrap();
    assert_eq!(residuals.len(), 27);
    let flagged: Vec<&str> = residuals
        .iter()
        .filter(|r| r["outlier"].as_bool().unwrap())
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(flagged, ["m13"]);
    assert_eq!(report["used"].as_u64(), Some(26));

    let saved = load_calibration(
        &dir.path().join("cam.txt"),
        Some(CalibrationFormat::Mayacam2),
        Some((SIZE, SIZE)),
    )
    .unwrap();
    assert!((saved.center() - source).length() < 1e-9);
    let inline: CameraEntry = serde_json::from_value(report["camera"].clone()).unwrap();
    assert_eq!(inline, CameraEntry::inline(&saved));

    // The text form, the size from an image, and the inline form chosen by the extension.
    write_png16(
        &dir.path().join("frame.png"),
        SIZE,
        SIZE,
        &vec![0; (SIZE * SIZE) as usize],
    )
    .unwrap();
    let o = biplane(
        dir.path(),
        &[&base[..], &["--image", "frame.png", "--out", "cam.json"]].concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("m13") && text.contains("OUTLIER"), "{text}");
    assert!(text.contains("1 flagged (left out of the fit)"), "{text}");
    let json = std::fs::read_to_string(dir.path().join("cam.json")).unwrap();
    let entry: CameraEntry = serde_json::from_str(&json).unwrap();
    assert_eq!(entry, CameraEntry::inline(&saved));
}

#[test]
fn bad_inputs_fail_with_clear_messages() {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path());
    let run = |args: &[&str]| {
        let o = biplane(dir.path(), args);
        assert!(!o.status.success(), "{args:?} succeeded");
        stderr(&o)
    };
    let base = ["calibrate", "--object", "obj.csv", "--points"];
    let e = run(&[&base[..], &["view.csv"]].concat());
    assert!(e.contains("--image FRAME or --size WxH"), "{e}");

    let view = std::fs::read_to_string(dir.path().join("view.csv")).unwrap();
    let short: String = view.lines().take(6).map(|l| format!("{l}\n")).collect();
    std::fs::write(dir.path().join("short.csv"), short).unwrap();
    let e = run(&[
        &base[..],
        &["short.csv", "--size", "1024x1024", "--allow-unseen"],
    ]
    .concat());
    assert!(
        e.contains("at least 6 markers") && e.contains("5 given"),
        "{e}"
    );
    let e = run(&[&base[..], &["short.csv", "--size", "1024x1024"]].concat());
    assert!(
        e.contains("short.csv does not click") && e.contains("'m5'"),
        "{e}"
    );

    std::fs::write(dir.path().join("bad.csv"), view.replacen("m2,", "m2,x", 1)).unwrap();
    let e = run(&[&base[..], &["bad.csv", "--size", "1024x1024"]].concat());
    assert!(e.contains("bad.csv: line 4: u 'x"), "{e}");
}
