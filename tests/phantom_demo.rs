//! The demo studies written by `biplane::phantom::demo::write_demo` (small size): they load
//! as ordinary studies, and their ground truth agrees with what is in the files — bead
//! centres in the CT, beads on dark blobs of the rendered frames, LAT poses 40 ms after AP.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use biplane::io::pose_csv::read_pose_csv;
use biplane::io::study_file::load_study;
use biplane::model::{Study, XrayFrame};
use biplane::phantom::anatomy::{BoneId, Phantom};
use biplane::phantom::demo::{DemoOptions, DemoSize, write_demo};
use biplane::phantom::motion::{LAT_DELAY_S, Motion, Part, Trial};
use glam::{DVec2, DVec3};

const SEED: u64 = 7;

/// A small demo of `trial`, written once per test binary into a temporary folder.
fn demo(trial: Trial) -> &'static Path {
    static DIRS: OnceLock<Vec<(Trial, tempfile::TempDir)>> = OnceLock::new();
    let dirs = DIRS.get_or_init(|| {
        Trial::ALL
            .iter()
            .map(|&t| {
                let dir = tempfile::tempdir().expect("temp dir");
                let start = std::time::Instant::now();
                let summary = write_demo(
                    dir.path(),
                    &DemoOptions::new(t, DemoSize::Small, SEED),
                    &mut |_, _| {},
                )
                .expect("demo written");
                println!(
                    "{}: {} frames, CT {:?}, {:.1} s ({:.1} s here)",
                    t.name(),
                    summary.frames,
                    summary.ct_dims,
                    summary.seconds,
                    start.elapsed().as_secs_f64()
                );
                (t, dir)
            })
            .collect()
    });
    dirs.iter()
        .find(|(t, _)| *t == trial)
        .map(|(_, d)| d.path())
        .expect("every trial is written")
}

/// Rows of a headed CSV as string fields.
fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).expect("csv opens");
    r.records()
        .map(|rec| rec.expect("csv row").iter().map(str::to_string).collect())
        .collect()
}

fn point(fields: &[String]) -> DVec3 {
    let n: Vec<f64> = fields.iter().map(|f| f.parse().expect("number")).collect();
    DVec3::new(n[0], n[1], n[2])
}

/// Bead name -> (bone, CT centre) from `beads_ct.csv`.
fn beads_ct(dir: &Path) -> Vec<(String, String, DVec3)> {
    csv_rows(&dir.join("beads_ct.csv"))
        .into_iter()
        .map(|r| (r[0].clone(), r[1].clone(), point(&r[2..5])))
        .collect()
}

/// (frame, view, bead, lab position) from `beads_truth.csv`.
fn beads_truth(dir: &Path) -> Vec<(usize, String, String, DVec3)> {
    csv_rows(&dir.join("beads_truth.csv"))
        .into_iter()
        .map(|r| {
            (
                r[0].parse().expect("frame"),
                r[1].clone(),
                r[2].clone(),
                point(&r[3..6]),
            )
        })
        .collect()
}

fn study(dir: &Path) -> Study {
    load_study(&dir.join("study.json")).expect("the demo study loads")
}

#[test]
fn demo_loads_as_a_study_with_its_files() {
    for trial in Trial::ALL {
        let dir = demo(trial);
        let s = study(dir);
        assert_eq!(s.views.len(), 2);
        assert_eq!(s.frame_count(), DemoSize::Small.frames(trial));
        assert_eq!(s.views[0].name, "AP");
        assert!((s.views[1].time_offset_s - LAT_DELAY_S).abs() < 1e-12);
        assert_eq!(s.views[0].images.size(), (256, 256));
        let names: Vec<&str> = s.bones.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(names, ["humerus", "radius", "ulna"]);
        let truth = read_pose_csv(&dir.join("truth.csv")).expect("truth.csv");
        assert_eq!(truth.rows.len(), 3 * s.frame_count());
        assert_eq!(truth.bones(), ["humerus", "radius", "ulna"]);
        let frame = s.views[0].images.frame(0).expect("frame 0");
        let max = frame.data.iter().copied().fold(0.0, f32::max);
        assert!(
            max <= 4095.0 && max > 3000.0,
            "12-bit values, open field bright: {max}"
        );
    }
}

#[test]
fn bead_centroids_in_the_written_ct_match_beads_ct_csv() {
    let dir = demo(Trial::PhantomRotation);
    let s = study(dir);
    let ct = s.ct.as_ref().expect("ct");
    let beads = beads_ct(dir);
    assert_eq!(beads.len(), 8);
    for (name, _, centre) in beads {
        let c = ct.voxel_index(centre).round();
        let (mut sum, mut w) = (DVec3::ZERO, 0.0);
        for dk in -3i32..=3 {
            for dj in -3i32..=3 {
                for di in -3i32..=3 {
                    let ijk = c + DVec3::new(f64::from(di), f64::from(dj), f64::from(dk));
                    let hu = f64::from(ct.get(ijk.x as usize, ijk.y as usize, ijk.z as usize));
                    let weight = (hu - 2000.0).max(0.0);
                    sum += ct.ct_point(ijk) * weight;
                    w += weight;
                }
            }
        }
        assert!(w > 0.0, "{name}: no bright blob");
        let err = (sum / w - centre).abs() / ct.spacing;
        assert!(err.max_element() < 0.2, "{name}: off by {err} voxels");
    }
}

#[test]
fn truth_poses_carry_the_ct_beads_to_their_lab_positions() {
    for trial in Trial::ALL {
        let dir = demo(trial);
        let truth = read_pose_csv(&dir.join("truth.csv")).expect("truth.csv");
        let ct = beads_ct(dir);
        for (frame, view, bead, lab) in beads_truth(dir) {
            if view != "AP" {
                continue;
            }
            let (_, bone, x_ct) = ct.iter().find(|b| b.0 == bead).expect("bead in beads_ct");
            let pose = truth.pose(bone, frame).expect("pose").pose;
            assert!(
                (pose.apply(*x_ct) - lab).length() < 1e-9,
                "{bead} frame {frame}"
            );
        }
    }
}

#[test]
fn lat_frames_are_posed_forty_ms_after_ap() {
    let trial = Trial::PlriDislocation;
    let dir = demo(trial);
    let phantom = Phantom::new();
    let motion = Motion::new(trial, &phantom, SEED);
    let truth = read_pose_csv(&dir.join("truth.csv")).expect("truth.csv");
    let mut largest = 0.0f64;
    for (frame, view, bead, lab) in beads_truth(dir) {
        let b = phantom.beads.iter().find(|b| b.name == bead).expect("bead");
        let t_ap = truth.pose(b.bone.name(), frame).expect("pose").time_s;
        let t = if view == "LAT" {
            t_ap + LAT_DELAY_S
        } else {
            t_ap
        };
        let expected = motion.pose(Part::Bone(b.bone), t).apply(b.centre_ct);
        assert!(
            (expected - lab).length() < 1e-9,
            "{view} {bead} frame {frame}"
        );
        if view == "LAT" {
            let at_ap = motion.pose(Part::Bone(b.bone), t_ap).apply(b.centre_ct);
            largest = largest.max((at_ap - lab).length());
        }
    }
    // The radius moves fast enough in 40 ms for the difference to matter.
    assert!(largest > 2.0, "largest LAT-AP bead shift {largest} mm");
}

/// Value at integer pixel `(u, v)`.
fn at(f: &XrayFrame, u: i64, v: i64) -> f32 {
    f.data[(u + i64::from(f.width) * v) as usize]
}

/// The darkest pixel within `r` px of `px`.
fn darkest_near(f: &XrayFrame, px: DVec2, r: i64) -> (DVec2, f32) {
    let (cu, cv) = (px.x.round() as i64, px.y.round() as i64);
    let mut best = (px, f32::INFINITY);
    for v in cv - r..=cv + r {
        for u in cu - r..=cu + r {
            if at(f, u, v) < best.1 {
                best = (DVec2::new(u as f64, v as f64), at(f, u, v));
            }
        }
    }
    best
}

/// Median of the pixels on a ring of radius 4-5 px about `px`.
fn ring_median(f: &XrayFrame, px: DVec2) -> f32 {
    let (cu, cv) = (px.x.round() as i64, px.y.round() as i64);
    let mut ring = Vec::new();
    for v in cv - 5..=cv + 5 {
        for u in cu - 5..=cu + 5 {
            let d2 = (u - cu).pow(2) + (v - cv).pow(2);
            if (16..=25).contains(&d2) {
                ring.push(at(f, u, v));
            }
        }
    }
    ring.sort_by(f32::total_cmp);
    ring[ring.len() / 2]
}

#[test]
fn projected_beads_land_on_dark_blobs() {
    for trial in Trial::ALL {
        let dir = demo(trial);
        let s = study(dir);
        let truth = beads_truth(dir);
        let (mut seen, mut hit) = (0, 0);
        for frame in (0..s.frame_count()).step_by(4) {
            for view in &s.views {
                let image = view.images.frame(frame).expect("frame");
                for (_, _, bead, lab) in truth
                    .iter()
                    .filter(|(f, v, _, _)| *f == frame && *v == view.name)
                {
                    let px = view.camera.project(*lab).expect("in front of the source");
                    let centre = DVec2::splat(127.5);
                    if (px - centre).length() > 0.45 * 256.0 {
                        continue; // outside the circular field of view
                    }
                    seen += 1;
                    let (min_at, min) = darkest_near(&image, px, 3);
                    let contrast = ring_median(&image, px) - min;
                    if (min_at - px).length() <= 1.5 && contrast > 0.04 * ring_median(&image, px) {
                        hit += 1;
                    } else {
                        println!(
                            "{} {} frame {frame} {bead}: min at {min_at} vs {px}, contrast {contrast}",
                            trial.name(),
                            view.name
                        );
                    }
                }
            }
        }
        assert!(seen > 40, "{}: only {seen} beads in view", trial.name());
        // Beads may hide behind each other or a dense bone edge now and then.
        assert!(
            hit * 100 >= seen * 95,
            "{}: {hit} of {seen} beads on dark blobs",
            trial.name()
        );
    }
}

#[test]
fn lat_image_shows_the_radius_at_its_own_exposure_time() {
    let trial = Trial::PlriDislocation;
    let dir = demo(trial);
    let s = study(dir);
    let phantom = Phantom::new();
    let motion = Motion::new(trial, &phantom, SEED);
    let lat = &s.views[1];
    let head = phantom
        .beads
        .iter()
        .find(|b| b.name == "radius_head")
        .expect("bead");
    // The frame where the head bead moves most between the AP and LAT exposures.
    let shift = |f: usize| {
        let t = f as f64 / s.frame_rate_hz;
        let p = |t: f64| {
            motion
                .pose(Part::Bone(BoneId::Radius), t)
                .apply(head.centre_ct)
        };
        let a = lat.camera.project(p(t)).expect("ap time");
        let b = lat.camera.project(p(t + LAT_DELAY_S)).expect("lat time");
        (a, b)
    };
    let frame = (0..s.frame_count())
        .max_by(|x, y| {
            let (a, b) = shift(*x);
            let (c, d) = shift(*y);
            (a - b).length().total_cmp(&(c - d).length())
        })
        .expect("frames");
    let (at_ap, at_lat) = shift(frame);
    assert!((at_ap - at_lat).length() > 2.0, "{at_ap} vs {at_lat}");
    let image = lat.images.frame(frame).expect("frame");
    let (_, dark_lat) = darkest_near(&image, at_lat, 1);
    let (_, dark_ap) = darkest_near(&image, at_ap, 1);
    assert!(
        dark_lat < dark_ap,
        "{dark_lat} at {at_lat} vs {dark_ap} at {at_ap}"
    );
}

/// Screenshots of the full-size demo (`cargo test --release --test phantom_demo -- --ignored`):
/// writes one AP and one LAT frame per trial and a CT slice into `screenshots/` and prints
/// how long each full study took.
#[test]
#[ignore = "writes full-size studies (minutes)"]
fn full_size_demo_and_screenshots() {
    let shots = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/screenshots"));
    std::fs::create_dir_all(&shots).expect("screenshots folder");
    for (trial, frame) in [(Trial::PhantomRotation, 30), (Trial::PlriDislocation, 20)] {
        let dir = tempfile::tempdir().expect("temp dir");
        let summary = write_demo(
            dir.path(),
            &DemoOptions::new(trial, DemoSize::Full, 1),
            &mut |_, _| {},
        )
        .expect("demo");
        println!(
            "{} full: {} frames of {}, CT {:?}: {:.1} s",
            trial.name(),
            summary.frames,
            summary.image_size_text(),
            summary.ct_dims,
            summary.seconds
        );
        let s = study(dir.path());
        for view in &s.views {
            let f = view.images.frame(frame).expect("frame");
            let name = format!("demo-{}-{}.png", trial.name(), view.name.to_lowercase());
            save_windowed_xray(&f, &shots.join(name));
        }
        if trial == Trial::PhantomRotation {
            save_ct_slice(&s, &shots.join("demo-ct-coronal.png"));
        }
    }
}

/// Writes an X-ray frame as 8-bit PNG on a log scale from its darkest in-field values (0.2
/// percentile) to 85 % of the open field, so that air is white, as a fluoroscope shows it.
fn save_windowed_xray(f: &XrayFrame, path: &Path) {
    let mut inside: Vec<f32> = f.data.iter().copied().filter(|v| *v > 100.0).collect();
    inside.sort_by(f32::total_cmp);
    let lo = inside[inside.len() / 500].max(1.0).ln();
    let hi = (0.85 * inside[inside.len() * 998 / 1000]).ln();
    let grey: Vec<u8> = f
        .data
        .iter()
        .map(|v| ((v.max(1.0).ln() - lo) / (hi - lo) * 255.0).clamp(0.0, 255.0) as u8)
        .collect();
    image::GrayImage::from_raw(f.width, f.height, grey)
        .expect("size")
        .save(path)
        .expect("png written");
}

/// Writes the coronal CT slice through the forearm (window -300..700 HU), z up.
fn save_ct_slice(s: &Study, path: &Path) {
    let ct = s.ct.as_ref().expect("ct");
    let phantom = Phantom::new();
    let (head, _) = phantom.forearm_axis_ct();
    let j = ct.voxel_index(head).y.round() as usize;
    let [nx, _, nz] = ct.dims;
    // Resample to square pixels of the in-plane spacing, superior at the top.
    let scale = ct.spacing.z / ct.spacing.x;
    let rows = (nz as f64 * scale) as usize;
    let grey: Vec<u8> = (0..rows)
        .flat_map(|r| {
            let k = ((rows - 1 - r) as f64 / scale) as usize;
            (0..nx).map(move |i| (i, k.min(nz - 1)))
        })
        .map(|(i, k)| ((ct.get(i, j, k) + 300.0) / 1000.0 * 255.0).clamp(0.0, 255.0) as u8)
        .collect();
    image::GrayImage::from_raw(nx as u32, rows as u32, grey)
        .expect("size")
        .save(path)
        .expect("png written");
}
