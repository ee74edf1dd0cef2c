//! Tracking output integrity on the small demo: `biplane track --resume` continues each bone
//! after its own last row (a frame whose second bone is missing, a CSV holding only another
//! bone, a backward run), a failed last row is no start, nothing on disk changes before every
//! input is checked, a run whose every bone-frame failed exits non-zero, and a campaign of
//! SIGKILLs at seeded random moments always leaves a readable CSV whose earlier rows are
//! unchanged and which resumes to every (frame, bone) exactly once. Runs start from rows of
//! the truth already in the CSV where they can, so that they skip the first frames' wide
//! search and take seconds.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use biplane::drr::CpuRenderer;
use biplane::io::pose_csv::{PoseRecord, PoseTable, parse_pose_csv, read_pose_csv, write_pose_csv};
use biplane::model::Pose;
use biplane::phantom::rng::Rng;
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use biplane::track::run::{Init, TRACK_COLUMNS, TrackArgs, TrackSummary, run_track};
use biplane::track::{RegistrationSettings, TrackError};
use glam::DVec3;

/// The small phantom-rotation demo, written once per test process.
fn study() -> &'static Path {
    static STUDY: OnceLock<PathBuf> = OnceLock::new();
    STUDY.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("track_integrity_demo");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        write_demo(
            &dir,
            &DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1),
            &mut |_, _| {},
        )
        .unwrap()
        .study_file
    })
}

fn truth() -> PoseTable {
    read_pose_csv(&study().with_file_name("truth.csv")).unwrap()
}

/// The truth of `bones` in `frames` as tracked rows (status converged).
fn truth_rows(frames: &[usize], bones: &[&str]) -> PoseTable {
    let truth = truth();
    let rows = frames
        .iter()
        .flat_map(|&f| bones.iter().map(move |&b| (f, b)))
        .map(|(f, b)| PoseRecord {
            // cost, status, evaluations, ms; no reason, no standard deviations.
            extra: TRACK_COLUMNS
                .iter()
                .zip(
                    ["0.5", "converged", "100", "10.0"]
                        .into_iter()
                        .chain(std::iter::repeat("")),
                )
                .map(|(_, v)| v.to_string())
                .collect(),
            ..truth.pose(b, f).unwrap().clone()
        })
        .collect();
    PoseTable {
        extra_columns: TRACK_COLUMNS.map(String::from).to_vec(),
        rows,
    }
}

fn args(out: &Path, bones: &[&str], from: usize, to: usize) -> TrackArgs {
    TrackArgs {
        study: study().to_path_buf(),
        bones: bones.iter().map(|b| b.to_string()).collect(),
        from,
        to: Some(to),
        init: Init::Truth,
        seed: 1,
        out: out.to_path_buf(),
        resume: true,
        force: false,
        preprocess: Default::default(),
    }
}

fn settings() -> RegistrationSettings {
    RegistrationSettings {
        restarts: 0,
        ..RegistrationSettings::for_image_width(256)
    }
}

/// Runs `args` with `settings`, cancelled from the start when `cancel`; returns the summary
/// (or error) and the notes.
fn run_with(
    args: &TrackArgs,
    settings: &RegistrationSettings,
    cancel: bool,
) -> (Result<TrackSummary, TrackError>, Vec<String>) {
    let mut notes = Vec::new();
    let r = run_track(
        args,
        settings,
        &CpuRenderer::new(),
        &AtomicBool::new(cancel),
        &mut |_| {},
        &mut |n| notes.push(n.to_string()),
    );
    (r, notes)
}

fn run(args: &TrackArgs) -> (Result<TrackSummary, TrackError>, Vec<String>) {
    run_with(args, &settings(), false)
}

/// The (frame, bone) pairs of pose CSV text `bytes` (none when empty), checking that it
/// reads and that none repeats.
fn pairs_in(bytes: &[u8]) -> BTreeSet<(usize, String)> {
    if bytes.is_empty() {
        return BTreeSet::new();
    }
    let table = parse_pose_csv(Path::new("poses.csv"), bytes).unwrap();
    let set: BTreeSet<_> = table
        .rows
        .iter()
        .map(|r| (r.frame, r.bone.clone()))
        .collect();
    assert_eq!(set.len(), table.rows.len(), "a (frame, bone) repeats");
    set
}

fn pairs(path: &Path) -> BTreeSet<(usize, String)> {
    pairs_in(&std::fs::read(path).unwrap())
}

fn all_pairs(frames: impl Iterator<Item = usize>, bones: &[&str]) -> BTreeSet<(usize, String)> {
    frames
        .flat_map(|f| bones.iter().map(move |b| (f, b.to_string())))
        .collect()
}

#[test]
fn each_bone_resumes_after_its_own_last_row() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    let bones = ["radius", "ulna"];
    // Killed between the radius and the ulna row of frame 2.
    let mut cut = truth_rows(&[0, 1], &bones);
    cut.rows.extend(truth_rows(&[2], &["radius"]).rows);
    write_pose_csv(&out, &cut).unwrap();
    let (summary, notes) = run(&args(&out, &bones, 0, 3));
    assert_eq!(summary.unwrap().done, 3, "ulna 2, radius 3, ulna 3");
    assert_eq!(pairs(&out), all_pairs(0..=3, &bones));
    assert_eq!(
        read_pose_csv(&out).unwrap().rows[..5],
        cut.rows[..],
        "old rows kept"
    );
    assert!(
        notes
            .iter()
            .any(|n| n.contains("ulna: 2 of 4 frames") && n.contains("continues at frame 2")),
        "{notes:?}"
    );
    // All there: nothing to do, said so.
    let (summary, notes) = run(&args(&out, &bones, 0, 3));
    assert_eq!(summary.unwrap().done, 0);
    assert!(
        notes.iter().any(|n| n.contains("nothing to do")),
        "{notes:?}"
    );
}

#[test]
fn a_csv_of_another_bone_leaves_the_bones_to_track_from_their_start() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    write_pose_csv(&out, &truth_rows(&[0], &["humerus"])).unwrap();
    // One bone-frame with the first-frame search (the only one in this file).
    run(&args(&out, &["radius"], 0, 0)).0.unwrap();
    let mut expected = all_pairs(0..=0, &["radius"]);
    expected.insert((0, "humerus".into()));
    assert_eq!(pairs(&out), expected);
}

#[test]
fn a_backward_run_resumes_backwards() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("back.csv");
    write_pose_csv(&out, &truth_rows(&[6], &["radius"])).unwrap();
    let (summary, _) = run(&args(&out, &["radius"], 6, 4));
    assert_eq!(summary.unwrap().done, 2);
    assert_eq!(pairs(&out), all_pairs(4..=6, &["radius"]));
}

#[test]
fn a_failed_last_row_is_no_start_pose() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    // Frame 2 failed 50 mm away from the bone; frame 3 is still to do.
    let mut rows = truth_rows(&[0, 1, 2], &["radius"]);
    rows.rows[2].extra[1] = "failed".into();
    rows.rows[2].pose =
        Pose::from_translation(DVec3::new(50.0, 0.0, 0.0)).then_after(&rows.rows[2].pose);
    write_pose_csv(&out, &rows).unwrap();
    let (summary, notes) = run(&args(&out, &["radius"], 0, 3));
    assert_eq!(summary.unwrap().done, 1);
    assert!(
        notes
            .iter()
            .any(|n| n.contains("last good pose, at frame 1")),
        "{notes:?}"
    );
    let found = read_pose_csv(&out).unwrap().pose("radius", 3).unwrap().pose;
    let t = truth().pose("radius", 3).unwrap().pose;
    let c = DVec3::ZERO;
    let mm = (t.apply(c) - found.apply(c)).length();
    assert!(
        mm < 5.0,
        "frame 3 is {mm} mm off: it started from the failed pose"
    );
}

#[test]
fn nothing_is_touched_before_every_input_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    write_pose_csv(&out, &truth_rows(&[0, 1], &["radius"])).unwrap();
    let before = std::fs::read(&out).unwrap();
    let refused = |a: &TrackArgs, s: &RegistrationSettings, what: &str| {
        let err = run_with(a, s, false).0.unwrap_err().to_string();
        assert!(err.contains(what), "expected {what:?} in {err:?}");
        assert_eq!(
            std::fs::read(&out).unwrap(),
            before,
            "{what}: the CSV changed"
        );
    };
    let good = args(&out, &["radius"], 0, 1);
    for resume in [true, false] {
        let base = TrackArgs {
            resume,
            force: !resume,
            ..good.clone()
        };
        let with = |bones: &[&str], from: usize, to: usize, init: Init| TrackArgs {
            bones: bones.iter().map(|b| b.to_string()).collect(),
            from,
            to: Some(to),
            init,
            ..base.clone()
        };
        refused(&with(&["femur"], 0, 1, Init::Truth), &settings(), "femur");
        refused(&with(&["radius"], 0, 999, Init::Truth), &settings(), "999");
        let missing = Init::Csv(dir.path().join("missing.csv"));
        refused(
            &with(&["radius"], 2, 2, missing),
            &settings(),
            "missing.csv",
        );
        let bad = RegistrationSettings::from_json_over(r#"{"levels":[13]}"#, &settings()).unwrap();
        refused(&base, &bad, "level 13");
        let bad = RegistrationSettings::from_json_over(r#"{"sigma":-1}"#, &settings()).unwrap();
        refused(&base, &bad, "sigma");
    }
    let replace = TrackArgs {
        resume: false,
        ..good
    };
    refused(&replace, &settings(), "--force");
    // With --force it starts anew (cancelled at once: the header alone).
    let forced = TrackArgs {
        force: true,
        ..replace
    };
    assert_eq!(run_with(&forced, &settings(), true).0.unwrap().done, 0);
    assert!(pairs(&out).is_empty());
}

/// `biplane track` of `bones` over frames `0..=last` into `out`, resumed, on the CPU.
fn track_command(out: &Path, bones: &[&str], last: usize) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_biplane"));
    cmd.arg("track")
        .arg(study())
        .args(["--bones", &bones.join(",")])
        .args(["--from", "0", "--to", &last.to_string()])
        .arg("--out")
        .arg(out)
        .args([
            "--resume",
            "--backend",
            "cpu",
            "--settings",
            r#"{"restarts":0}"#,
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    cmd
}

/// The bytes of `path` up to its last newline (what a kill cannot take back).
fn complete_lines(path: &Path) -> Vec<u8> {
    let bytes = std::fs::read(path).unwrap_or_default();
    let end = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    bytes[..end].to_vec()
}

#[test]
fn killed_runs_resume_to_a_complete_unique_table() {
    const BONES: [&str; 3] = ["radius", "ulna", "humerus"];
    const LAST: usize = 9;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    // Frame 0 from the truth, so that every run does ordinary frames only.
    let seed = truth_rows(&[0], &BONES);
    write_pose_csv(&out, &seed).unwrap();
    let everything = all_pairs(0..=LAST, &BONES);
    // How long one whole run takes here (shared machines vary): kills are drawn within half
    // of it, so that some land before the first row and most after some rows.
    let started = Instant::now();
    assert!(
        track_command(&out, &BONES, LAST)
            .status()
            .unwrap()
            .success()
    );
    let whole = started.elapsed().as_secs_f64();
    assert_eq!(pairs(&out), everything);
    write_pose_csv(&out, &seed).unwrap();
    let mut rng = Rng::new(27);
    let (mut kills, mut completed, mut mid_frame, mut progressed) = (0, 0, 0, 0);
    while kills < 20 && started.elapsed().as_secs_f64() < 600.0 + 20.0 * whole {
        let before = complete_lines(&out);
        let mut child = track_command(&out, &BONES, LAST).spawn().unwrap();
        std::thread::sleep(Duration::from_secs_f64(rng.range(0.0, whole / 2.0)));
        let finished = child.try_wait().unwrap().is_some();
        if !finished {
            child.kill().unwrap();
            kills += 1;
        }
        let status = child.wait().unwrap();
        let after = std::fs::read(&out).unwrap();
        assert!(
            after.starts_with(&before),
            "kill {kills}: earlier rows changed"
        );
        let got = pairs_in(&complete_lines(&out));
        progressed += usize::from(!finished && got.len() > pairs_in(&before).len());
        // A frame's rows go out in one write: a frame is all there or not at all.
        let frames: BTreeSet<usize> = got.iter().map(|(f, _)| *f).collect();
        for f in frames {
            mid_frame += usize::from(got.iter().filter(|(g, _)| *g == f).count() != 3);
        }
        if finished {
            assert!(status.success());
            assert_eq!(got, everything);
            completed += 1;
            write_pose_csv(&out, &seed).unwrap();
        }
    }
    assert!(kills >= 20, "only {kills} kills in the time allowed");
    assert!(
        progressed >= 5,
        "only {progressed} runs wrote rows before their kill"
    );
    assert_eq!(mid_frame, 0, "a frame was left with only some of its bones");
    assert!(
        track_command(&out, &BONES, LAST)
            .status()
            .unwrap()
            .success()
    );
    assert_eq!(pairs_in(&complete_lines(&out)), everything);
    println!(
        "{kills} kills ({progressed} runs wrote rows first), {completed} runs ended before \
         their kill, {:.0} s (one whole run {whole:.1} s)",
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn a_run_whose_every_frame_failed_exits_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    // Start poses 2 m away: the bone is outside every view.
    let mut away = truth_rows(&[0], &["radius"]);
    away.rows[0].pose =
        Pose::from_translation(DVec3::new(2000.0, 0.0, 0.0)).then_after(&away.rows[0].pose);
    let init = dir.path().join("away.csv");
    write_pose_csv(&init, &away).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_biplane"))
        .arg("track")
        .arg(study())
        .args([
            "--bones",
            "radius",
            "--to",
            "1",
            "--backend",
            "cpu",
            "--init",
        ])
        .arg(&init)
        .arg("--out")
        .arg(dir.path().join("poses.csv"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "exit 0 although every frame failed: {stderr}"
    );
    assert!(
        stderr.contains("every one of the 2 bone-frames failed"),
        "{stderr}"
    );
}
