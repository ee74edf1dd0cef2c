//! RSA from XMALab 2D marker tracks (`biplane rsa --points-2d`) on the small demo
//! `phantom-rotation` (first 8 frames): the simulator's true bead positions, projected with
//! the study's cameras, are written as XMALab's `Trial::save2dPoints` writes them (12
//! significant digits, `NaN` where a bead is outside the image), in its default layout (one
//! file, header, 0-based, y down) and in its per-marker layout with the 1-based and y-up
//! options; the RSA poses must match `truth.csv`. The same beads' true lab positions are also
//! written as XMALab's `Trial::save3dPoints` writes them (`biplane rsa --points-3d`), with
//! the markers renamed and shuffled. Prints the errors with `--nocapture`.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use biplane::io::study_file::load_study;
use biplane::io::xmalab_points::XmaPixels;
use biplane::model::Study;
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use biplane::rsa::RsaStatus;
use biplane::rsa::run::{Points2dInput, Points3dInput, RsaArgs, RsaInput, RsaReport, run_rsa_from};
use biplane::validation::ct_axes::validate;
use glam::{DVec2, DVec3};

const FRAMES: usize = 8;

/// Rows of a demo CSV as string fields (header dropped).
fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    r.records()
        .map(|rec| rec.unwrap().iter().map(String::from).collect())
        .collect()
}

/// The demo's beads: `(name, bone)` in `beads_ct.csv` order, and per frame, per bead, per
/// view the true pixel (`None` outside the image, where XMALab could not track it), and the
/// true lab position at the AP exposure time where it is in both images (where XMALab could
/// reconstruct it).
struct Truth {
    beads: Vec<(String, String)>,
    pixels: Vec<Vec<[Option<DVec2>; 2]>>,
    lab: Vec<Vec<Option<DVec3>>>,
}

fn truth(dir: &Path, study: &Study) -> Truth {
    let beads: Vec<(String, String)> = csv_rows(&dir.join("beads_ct.csv"))
        .into_iter()
        .map(|r| (r[0].clone(), r[1].clone()))
        .collect();
    let mut pixels = vec![vec![[None; 2]; beads.len()]; FRAMES];
    let mut ap = vec![vec![DVec3::ZERO; beads.len()]; FRAMES];
    for r in csv_rows(&dir.join("beads_truth.csv")) {
        let frame: usize = r[0].parse().unwrap();
        if frame >= FRAMES {
            continue;
        }
        let v = study.views.iter().position(|v| v.name == r[1]).unwrap();
        let b = beads.iter().position(|(name, _)| *name == r[2]).unwrap();
        let x = DVec3::new(
            r[3].parse().unwrap(),
            r[4].parse().unwrap(),
            r[5].parse().unwrap(),
        );
        let cam = &study.views[v].camera;
        pixels[frame][b][v] = cam.project(x).filter(|p| cam.contains(*p));
        if v == 0 {
            ap[frame][b] = x;
        }
    }
    let lab = ap
        .iter()
        .zip(&pixels)
        .map(|(xs, px)| {
            xs.iter()
                .zip(px)
                .map(|(x, p)| p.iter().all(Option::is_some).then_some(*x))
                .collect()
        })
        .collect();
    Truth { beads, pixels, lab }
}

/// A value as XMALab's stream writes it at precision 12 (`%.12g`).
fn g12(v: f64) -> String {
    let rounded: f64 = format!("{v:.11e}").parse().unwrap();
    rounded.to_string()
}

/// XMALab's `x,y` cells of a biplane pixel, as `save2dPoints` converts them: y inverted as
/// `height - y - 1` when `y_up`, then 1 added to both when `one_based`.
fn cells(p: Option<DVec2>, height: u32, one_based: bool, y_up: bool) -> String {
    let Some(p) = p else {
        return "NaN,NaN".into();
    };
    let mut y = p.y;
    if y_up {
        y = f64::from(height) - y - 1.0;
    }
    let shift = if one_based { 1.0 } else { 0.0 };
    format!("{},{}", g12(p.x + shift), g12(y + shift))
}

/// The header and rows of the markers `which` (bead indices), `hidden` (frame, bead, view)
/// written as `NaN`.
fn points_text(
    t: &Truth,
    study: &Study,
    which: &[usize],
    one_based: bool,
    y_up: bool,
    hidden: Option<(usize, usize, usize)>,
) -> String {
    let mut header = Vec::new();
    for &b in which {
        for c in 1..=2 {
            let name = &t.beads[b].0;
            header.push(format!("{name}_cam{c}_X,{name}_cam{c}_Y"));
        }
    }
    let mut out = header.join(",") + "\n";
    for (f, frame) in t.pixels.iter().enumerate() {
        let mut row = Vec::new();
        for &b in which {
            for (v, p) in frame[b].iter().enumerate() {
                let p = p.filter(|_| hidden != Some((f, b, v)));
                let height = study.views[v].camera.height;
                row.push(cells(p, height, one_based, y_up));
            }
        }
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

fn args(dir: &Path, out: &str) -> RsaArgs {
    RsaArgs {
        study: dir.join("study.json"),
        bones: vec!["radius".into(), "ulna".into()],
        out: dir.join(out),
        bead_mm: 1.5,
        beads_ct: Some(dir.join("beads_ct.csv")),
        from: 0,
        to: None,
    }
}

/// Error bounds against the truth: worst and mean rotation (deg), worst and mean
/// translation (mm).
struct Bounds {
    worst_deg: f64,
    mean_deg: f64,
    worst_mm: f64,
    mean_mm: f64,
}

/// From exact 2D pixels: 0.05 deg / 0.03 mm in every frame, 0.01 deg / 0.005 mm on average
/// (what is left is the time alignment of the LAT view, 40 ms later, and the radius's three
/// beads in the field, nearly in a line).
const PIXEL_BOUNDS: Bounds = Bounds {
    worst_deg: 0.05,
    mean_deg: 0.01,
    worst_mm: 0.03,
    mean_mm: 0.005,
};

/// Mean and worst errors per bone against the truth, printed; asserts every bone within
/// `bounds` in every frame it has a pose and on average.
fn check_against_truth(dir: &Path, out: &Path, report: &RsaReport, bounds: &Bounds) {
    print!("{}", biplane::cli::rsa::format_rsa(report));
    let v = validate(out, &dir.join("truth.csv"), Some(&dir.join("study.json"))).unwrap();
    for (bone, a) in &v.bones {
        println!(
            "{bone}: {} frames, rotation mean {:.3e} max {:.3e} deg, translation mean {:.3e} max {:.3e} mm",
            a.frames,
            a.rotation_mae_deg,
            a.worst_rotation.0,
            a.translation_mae_mm,
            a.worst_translation.0
        );
        assert_eq!(a.frames, report.bones[bone].posed, "{bone}");
        assert!(
            a.worst_rotation.0 < bounds.worst_deg,
            "{bone}: {} deg",
            a.worst_rotation.0
        );
        assert!(
            a.worst_translation.0 < bounds.worst_mm,
            "{bone}: {} mm",
            a.worst_translation.0
        );
        assert!(
            a.rotation_mae_deg < bounds.mean_deg,
            "{bone}: {} deg",
            a.rotation_mae_deg
        );
        assert!(
            a.translation_mae_mm < bounds.mean_mm,
            "{bone}: {} mm",
            a.translation_mae_mm
        );
    }
}

/// The small demo's first frames, written once per test into a temporary folder.
fn demo() -> (tempfile::TempDir, Study, Truth) {
    let dir = tempfile::tempdir().unwrap();
    write_demo(
        dir.path(),
        &DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1).first_frames(FRAMES),
        &mut |_, _| {},
    )
    .unwrap();
    let study = load_study(&dir.path().join("study.json")).unwrap();
    let t = truth(dir.path(), &study);
    (dir, study, t)
}

#[test]
fn rsa_from_xmalab_points_matches_the_truth() {
    let (dir, study, t) = demo();
    let dir = dir.path();
    let all: Vec<usize> = (0..t.beads.len()).collect();

    // XMALab's defaults: one file, header, 0-based, y down; no marker assignment.
    let file = dir.join("points.csv");
    std::fs::write(&file, points_text(&t, &study, &all, false, false, None)).unwrap();
    let input = RsaInput::Points2d(Points2dInput {
        files: vec![file],
        ..Points2dInput::default()
    });
    let a = args(dir, "rsa_points.csv");
    let (report, results) = run_rsa_from(&a, &input, &mut |_| {}).unwrap();
    assert_eq!(report.frames, FRAMES);
    check_against_truth(dir, &a.out, &report, &PIXEL_BOUNDS);
    // Every bone posed in every frame, each bead taken by its own marker.
    assert!(results.iter().all(|r| r.pose.is_some()), "{results:?}");
    for (bone, s) in &report.bones {
        let names: Vec<&String> = t
            .beads
            .iter()
            .filter(|(_, b)| b == bone)
            .map(|(n, _)| n)
            .collect();
        assert_eq!(s.markers.len(), names.len());
        let mut found = 0;
        for (m, name) in s.markers.iter().zip(&names) {
            if let Some(m) = m {
                assert_eq!(m, *name, "{bone}");
                found += 1;
            }
        }
        assert!(found >= 3, "{bone}: {:?}", s.markers);
    }
}

#[test]
fn rsa_from_per_marker_xmalab_files_with_a_marker_missing_in_one_camera() {
    let (dir, study, t) = demo();
    let dir = dir.path();
    // A radius bead in the field of both views in frame 3, hidden in camera 1 (view 0).
    let radius: Vec<usize> = (0..t.beads.len())
        .filter(|&b| t.beads[b].1 == "radius")
        .collect();
    let in_field = |f: usize| -> Vec<usize> {
        radius
            .iter()
            .copied()
            .filter(|&b| t.pixels[f][b].iter().all(Option::is_some))
            .collect()
    };
    let hide = in_field(3)[0];
    let hidden = Some((3, hide, 0));
    // One file per marker, named as XMALab names them, 1-based and y up.
    let files: Vec<PathBuf> = (0..t.beads.len())
        .map(|b| {
            let path = dir.join(format!("Marker{:03}_{}_points2d.csv", b + 1, t.beads[b].0));
            std::fs::write(&path, points_text(&t, &study, &[b], true, true, hidden)).unwrap();
            path
        })
        .collect();
    let marker_bone: BTreeMap<String, String> = t.beads.iter().cloned().collect();
    let input = RsaInput::Points2d(Points2dInput {
        files: files.clone(),
        marker_bone,
        pixels: XmaPixels {
            one_based: true,
            y_up: true,
        },
    });
    let a = args(dir, "rsa_per_marker.csv");
    let (report, results) = run_rsa_from(&a, &input, &mut |_| {}).unwrap();
    check_against_truth(dir, &a.out, &report, &PIXEL_BOUNDS);
    let frame3 = results
        .iter()
        .find(|r| r.frame == 3 && r.bone == "radius")
        .unwrap();
    let left = in_field(3).len() - 1;
    println!("radius frame 3: {:?} {:?}", frame3.status, frame3.reason);
    assert_eq!(frame3.beads, left);
    assert!(frame3.beads_lab.iter().flatten().count() == left);
    let reason = frame3.reason.as_deref().unwrap();
    assert!(reason.contains("1 seen in one view only"), "{reason}");
    if left < 3 {
        assert_eq!(frame3.status, RsaStatus::Failed);
        assert!(reason.contains("3 needed"), "{reason}");
        let failures = &report.bones["radius"].failures;
        assert_eq!(failures.len(), 1, "{failures:?}");
        assert_eq!(failures[0].frame, 3);
    } else {
        assert_eq!(frame3.status, RsaStatus::MissingBeads);
    }
    // The ulna is untouched.
    assert!(
        results
            .iter()
            .filter(|r| r.bone == "ulna")
            .all(|r| r.pose.is_some())
    );

    // The points of one camera only (XMALab's single-camera export) are refused, naming the
    // file.
    let one_cam = dir.join("cam1_only.csv");
    let text = points_text(&t, &study, &[0], false, false, None);
    let cam1: String = text
        .lines()
        .map(|l| l.split(',').take(2).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    std::fs::write(&one_cam, cam1).unwrap();
    let input = RsaInput::Points2d(Points2dInput {
        files: vec![one_cam],
        ..Points2dInput::default()
    });
    let err = run_rsa_from(&a, &input, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("cam1_only.csv") && err.contains("1 camera(s)"),
        "{err}"
    );
}

/// XMALab's `x,y,z` cells of a lab point as `save3dPoints` writes them, `NaN,NaN,NaN` for none.
fn cells3d(x: Option<DVec3>) -> String {
    x.map_or_else(
        || "NaN,NaN,NaN".into(),
        |x| format!("{},{},{}", g12(x.x), g12(x.y), g12(x.z)),
    )
}

/// A `save3dPoints` file of the markers `which` (bead index, marker name), optionally with
/// its `Frame` column and only the frames `frames`, `hidden` (frame, bead) written as `NaN`.
fn points3d_text(
    t: &Truth,
    which: &[(usize, String)],
    frame_column: bool,
    frames: std::ops::Range<usize>,
    hidden: Option<(usize, usize)>,
) -> String {
    let mut header: Vec<String> = which
        .iter()
        .map(|(_, name)| format!("{name}_X,{name}_Y,{name}_Z"))
        .collect();
    if frame_column {
        header.insert(0, "Frame".into());
    }
    let mut out = header.join(",") + "\n";
    for f in frames {
        let mut row: Vec<String> = which
            .iter()
            .map(|&(b, _)| cells3d(t.lab[f][b].filter(|_| hidden != Some((f, b)))))
            .collect();
        if frame_column {
            row.insert(0, (f + 1).to_string());
        }
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// Exact lab points at 12 significant digits: the rounding is below 1e-9 mm on coordinates
/// under 1000 mm, and Horn's fit over beads tens of mm apart keeps the pose within about
/// 1e-9 mm / 1e-9 rad (measured: 5e-11 mm). The rotation bound is set by the check's own
/// round-off: the angle comes from an arccos near 1, which resolves about 1e-6 deg
/// (measured: 1.2e-6 deg worst).
const LAB_BOUNDS: Bounds = Bounds {
    worst_deg: 1e-5,
    mean_deg: 1e-5,
    worst_mm: 1e-8,
    mean_mm: 1e-8,
};

#[test]
fn rsa_from_xmalab_3d_points_matches_the_truth() {
    let (dir, _study, t) = demo();
    let dir = dir.path();
    // Markers renamed and listed in a shuffled order: every third bead first, then the rest
    // backwards; XMALab's default layout (one file, header, no frame column).
    let n = t.beads.len();
    let mut order: Vec<usize> = (0..n).step_by(3).collect();
    order.extend((0..n).rev().filter(|b| b % 3 != 0));
    let which: Vec<(usize, String)> = order
        .iter()
        .enumerate()
        .map(|(k, &b)| (b, format!("pt{k:02}")))
        .collect();
    let file = dir.join("points3d.csv");
    std::fs::write(&file, points3d_text(&t, &which, false, 0..FRAMES, None)).unwrap();
    let input = RsaInput::Points3d(Points3dInput {
        files: vec![file],
        ..Points3dInput::default()
    });
    let a = args(dir, "rsa_points3d.csv");
    let (report, results) = run_rsa_from(&a, &input, &mut |_| {}).unwrap();
    assert_eq!(report.frames, FRAMES);
    check_against_truth(dir, &a.out, &report, &LAB_BOUNDS);
    assert!(results.iter().all(|r| r.pose.is_some()), "{results:?}");
    assert!(!report.rays && results.iter().all(|r| r.max_ray_distance_mm.is_nan()));
    let text = biplane::cli::rsa::format_rsa(&report);
    assert!(!text.contains("rays within"), "{text}");
    // Each bead taken by the marker renamed from it.
    for (bone, s) in &report.bones {
        let beads: Vec<usize> = (0..n).filter(|&b| t.beads[b].1 == *bone).collect();
        assert_eq!(s.markers.len(), beads.len());
        let mut found = 0;
        for (m, b) in s.markers.iter().zip(&beads) {
            if let Some(m) = m {
                let want = &which.iter().find(|(w, _)| w == b).unwrap().1;
                assert_eq!(m, want, "{bone}");
                found += 1;
            }
        }
        assert!(found >= 3, "{bone}: {:?}", s.markers);
    }

    // One file per marker with XMALab's Frame column over frames 3..=7 (XMALab's numbers),
    // the markers assigned to their bones, a radius marker NaN in study frame 4.
    let radius: Vec<usize> = (0..n).filter(|&b| t.beads[b].1 == "radius").collect();
    let in_field = |f: usize| -> Vec<usize> {
        radius
            .iter()
            .copied()
            .filter(|&b| t.lab[f][b].is_some())
            .collect()
    };
    let hide = in_field(4)[0];
    let files: Vec<PathBuf> = which
        .iter()
        .enumerate()
        .map(|(k, (b, name))| {
            let path = dir.join(format!("Marker{:03}_{name}_points3d.csv", k + 1));
            let marker = [(*b, name.clone())];
            let text = points3d_text(&t, &marker, true, 2..7, Some((4, hide)));
            std::fs::write(&path, text).unwrap();
            path
        })
        .collect();
    let marker_bone: BTreeMap<String, String> = which
        .iter()
        .map(|(b, name)| (name.clone(), t.beads[*b].1.clone()))
        .collect();
    let input = RsaInput::Points3d(Points3dInput { files, marker_bone });
    let a = RsaArgs {
        from: 2,
        to: Some(6),
        ..args(dir, "rsa_points3d_frames.csv")
    };
    let (report, results) = run_rsa_from(&a, &input, &mut |_| {}).unwrap();
    assert_eq!(report.frames, 5);
    check_against_truth(dir, &a.out, &report, &LAB_BOUNDS);
    let frame4 = results
        .iter()
        .find(|r| r.frame == 4 && r.bone == "radius")
        .unwrap();
    println!("radius frame 4: {:?} {:?}", frame4.status, frame4.reason);
    let left = in_field(4).len() - 1;
    assert_eq!(frame4.beads, left);
    let reason = frame4.reason.as_deref().unwrap();
    assert!(reason.contains("1 NaN or without a row"), "{reason}");
    if left < 3 {
        assert_eq!(frame4.status, RsaStatus::Failed);
    } else {
        assert_eq!(frame4.status, RsaStatus::MissingBeads);
    }
    assert!(results.iter().all(|r| (2..7).contains(&r.frame)));

    // Frames past the study's, and a 2D points file, are refused naming the file.
    let long = dir.join("long3d.csv");
    std::fs::write(
        &long,
        points3d_text(&t, &which[..1], true, 0..FRAMES, None) + &format!("{},1,2,3\n", FRAMES + 1),
    )
    .unwrap();
    let two_d = dir.join("points2d_as_3d.csv");
    // Three markers in two cameras: 12 columns, a multiple of 3, but not X, Y, Z.
    let header: Vec<String> = ["a", "b", "c"]
        .iter()
        .flat_map(|m| (1..=2).map(move |c| format!("{m}_cam{c}_X,{m}_cam{c}_Y")))
        .collect();
    let row = ["1"; 12].join(",");
    std::fs::write(&two_d, format!("{}\n{row}\n", header.join(","))).unwrap();
    for (file, wanted) in [
        (long, "more than the study's 8 frames"),
        (two_d, "\"a_cam2_X\" (marker 1) is not a_cam1_Z"),
    ] {
        let input = RsaInput::Points3d(Points3dInput {
            files: vec![file.clone()],
            ..Points3dInput::default()
        });
        let err = run_rsa_from(&args(dir, "refused.csv"), &input, &mut |_| {})
            .unwrap_err()
            .to_string();
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        assert!(err.contains(&name) && err.contains(wanted), "{err}");
    }
}
