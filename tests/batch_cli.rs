//! `biplane batch` run as a user would, on a three-frame small demo: two trials tracked two
//! at a time while a third (a missing study) fails by name without stopping them, the exit
//! status non-zero; run again, the finished trial is skipped untouched and a half-written one
//! resumed; a malformed manifest is refused naming the file, the trial and the field; the
//! Slurm array script (`scripts/slurm/track_array.sh`) runs the trial its task id names and
//! skips it when requeued. An ignored test measures `--jobs 1` against `--jobs 2`.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::time::Instant;

use biplane::io::pose_csv::read_pose_csv;
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};

/// Writes the small demo of `trial` (seed `seed`, its first `frames` frames) into `dir`
/// and returns its study file.
fn demo(dir: &Path, trial: Trial, seed: u64, frames: usize) -> PathBuf {
    let options = DemoOptions::new(trial, DemoSize::Small, seed).first_frames(frames);
    write_demo(dir, &options, &mut |_, _| {})
        .unwrap()
        .study_file
}

/// The study of a two-frame small demo shared by the tests of this file (written once per
/// test run into Cargo's scratch folder for integration tests).
fn shared_demo() -> &'static Path {
    static STUDY: OnceLock<PathBuf> = OnceLock::new();
    STUDY.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("batch_cli_demo");
        demo(&dir, Trial::PhantomRotation, 1, 2)
    })
}

/// Registration settings that make a tracked frame take about a second on the small demo
/// (one coarse pyramid level, a loose tolerance); what they track is not looked at here.
const FAST: &str = r#"{"levels": [3], "tol_fun": 1.0}"#;

/// Runs the built `biplane` with `args` in the folder `cwd`, on two rayon threads.
fn biplane(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_biplane"))
        .current_dir(cwd)
        .env("RAYON_NUM_THREADS", "2")
        .args(args)
        .output()
        .unwrap()
}

/// Stdout and stderr of `o`.
fn texts(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The line of the summary table of trial `k`.
fn table_row(stdout: &str, k: usize) -> &str {
    let name = format!("trials[{k}] ");
    stdout
        .lines()
        .find(|l| l.starts_with(&name))
        .unwrap_or_else(|| panic!("no row of trials[{k}] in\n{stdout}"))
}

/// The (frame, bone) rows of a pose CSV.
fn rows(csv: &Path) -> Vec<(usize, String)> {
    read_pose_csv(csv)
        .unwrap()
        .rows
        .into_iter()
        .map(|r| (r.frame, r.bone))
        .collect()
}

#[test]
fn trials_run_two_at_a_time_a_bad_one_fails_by_name_and_a_rerun_skips_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let lab = dir.path().join("lab");
    std::fs::create_dir_all(&lab).unwrap();
    std::fs::write(lab.join("fast.json"), FAST).unwrap();
    let study = shared_demo().display().to_string();
    let manifest = lab.join("batch.json");
    std::fs::write(
        &manifest,
        format!(
            r#"{{"trials": [
            {{"study": "{study}", "bones": ["radius"], "to": 1, "settings": {FAST},
             "out": "out/radius.csv"}},
            {{"study": "{study}", "bones": ["ulna"], "from": 0, "to": 1,
             "settings": "fast.json", "out": "out/ulna.csv"}},
            {{"study": "missing/study.json", "bones": ["radius"], "out": "out/missing.csv"}}
        ]}}"#
        ),
    )
    .unwrap();
    let m = manifest.to_str().unwrap();
    // Run from another folder: the manifest's paths are relative to the manifest.
    let args = ["batch", m, "--jobs", "2", "--backend", "cpu"];
    let first = biplane(dir.path(), &args);
    let (stdout, stderr) = texts(&first);
    assert!(!first.status.success(), "{stdout}\n{stderr}");
    assert!(
        stderr.contains("3 trial(s), 2 at a time on 2 cores (threads per job: 1, 1)"),
        "{stderr}"
    );
    assert!(
        stderr.contains("trials[2] (out/missing.csv): FAILED")
            && stderr.contains(&format!(
                "{}: cannot read",
                lab.join("missing/study.json").display()
            )),
        "{stderr}"
    );
    assert!(
        stderr.contains("1 of 3 trials failed: trials[2] (out/missing.csv)"),
        "{stderr}"
    );
    let out = lab.join("out");
    assert_eq!(
        rows(&out.join("radius.csv")),
        [(0, "radius".into()), (1, "radius".into())]
    );
    assert_eq!(
        rows(&out.join("ulna.csv")),
        [(0, "ulna".into()), (1, "ulna".into())]
    );
    assert!(!out.join("missing.csv").exists());
    for k in [0, 1] {
        let row = table_row(&stdout, k);
        assert!(row.contains(" tracked ") && row.contains(" 2/2 "), "{row}");
    }
    let row = table_row(&stdout, 2);
    assert!(row.contains(" error ") && row.contains(" 0/? "), "{row}");
    assert!(
        stdout.contains("total: 3 trial(s), 1 failed; 4 bone-frames"),
        "{stdout}"
    );

    // The ulna's run stopped while writing its frame 1: that line cut short.
    let radius_before = std::fs::read(out.join("radius.csv")).unwrap();
    let ulna = std::fs::read_to_string(out.join("ulna.csv")).unwrap();
    let lines: Vec<&str> = ulna.lines().collect();
    assert_eq!(lines.len(), 3, "{ulna}");
    let cut = format!(
        "{}\n{}\n{}",
        lines[0],
        lines[1],
        &lines[2][..lines[2].len() / 2]
    );
    std::fs::write(out.join("ulna.csv"), &cut).unwrap();

    let second = biplane(dir.path(), &args);
    let (stdout, stderr) = texts(&second);
    assert!(!second.status.success(), "{stdout}\n{stderr}");
    let row = table_row(&stdout, 0);
    assert!(
        row.contains(" finished earlier ") && row.contains(" 2/2      0 "),
        "{row}"
    );
    assert_eq!(
        std::fs::read(out.join("radius.csv")).unwrap(),
        radius_before
    );
    let row = table_row(&stdout, 1);
    assert!(
        row.contains(" tracked ") && row.contains(" 2/2      1 "),
        "{row}"
    );
    assert!(stderr.contains("line 3 was cut short"), "{stderr}");
    let ulna = std::fs::read_to_string(out.join("ulna.csv")).unwrap();
    assert!(
        ulna.starts_with(&format!("{}\n{}\n", lines[0], lines[1])),
        "{ulna}"
    );
    assert_eq!(
        rows(&out.join("ulna.csv")),
        [(0, "ulna".into()), (1, "ulna".into())]
    );
    assert!(
        stderr.contains("trials[2] (out/missing.csv): FAILED"),
        "{stderr}"
    );

    // Only the finished trial: nothing fails.
    let only = biplane(
        dir.path(),
        &["batch", m, "--trial", "0", "--backend", "cpu"],
    );
    let (stdout, stderr) = texts(&only);
    assert!(only.status.success(), "{stdout}\n{stderr}");
    assert!(
        table_row(&stdout, 0).contains(" finished earlier "),
        "{stdout}"
    );
    assert!(!stdout.contains("trials[1]"), "{stdout}");
}

#[test]
fn a_malformed_manifest_is_refused_naming_the_file_the_trial_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = dir.path().join("batch.json");
    let m = manifest.to_str().unwrap();
    let cases = [
        (
            r#"{"trials": [{"study": "s.json", "out": "a.csv"},
                           {"study": "s.json", "from": "a", "out": "b.csv"}]}"#,
            "trials[1].from: invalid type: string \"a\", expected usize",
        ),
        (
            r#"{"trials": [{"study": "s.json", "out": "a.csv", "bone": "radius"}]}"#,
            "trials[0].bone: unknown field",
        ),
        (
            r#"{"trials": [{"study": "s.json"}]}"#,
            "trials[0].out: missing",
        ),
        ("not json", "not valid JSON"),
    ];
    for (text, expected) in cases {
        std::fs::write(&manifest, text).unwrap();
        let o = biplane(dir.path(), &["batch", m]);
        let (_, stderr) = texts(&o);
        assert!(!o.status.success(), "{text}: {stderr}");
        assert!(
            stderr.contains(&format!("{m}: {expected}")),
            "{text}: {stderr}"
        );
    }
    std::fs::write(
        &manifest,
        r#"{"trials": [{"study": "s.json", "out": "a.csv"}]}"#,
    )
    .unwrap();
    let o = biplane(dir.path(), &["batch", m, "--trial", "1"]);
    let (_, stderr) = texts(&o);
    assert!(!o.status.success());
    assert!(
        stderr.contains(&format!(
            "trial 1 asked for: {m} has 1 (trials[0] to trials[0])"
        )),
        "{stderr}"
    );
    let o = biplane(dir.path(), &["batch", m, "--jobs", "0"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--jobs"));
}

#[test]
fn the_slurm_array_script_runs_its_tasks_trial_and_skips_it_when_requeued() {
    let dir = tempfile::tempdir().unwrap();
    let study = shared_demo().display().to_string();
    let manifest = dir.path().join("batch.json");
    std::fs::write(
        &manifest,
        format!(
            r#"{{"trials": [
            {{"study": "{study}", "bones": ["ulna"], "to": 0, "settings": {FAST},
             "out": "t0/poses.csv"}},
            {{"study": "{study}", "bones": ["radius"], "to": 0, "settings": {FAST},
             "out": "t1/poses.csv"}}
        ]}}"#
        ),
    )
    .unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/slurm/track_array.sh");
    // A fake Slurm environment: array task 1 of job 77 with one CPU.
    let task = |id: Option<&str>| {
        let mut cmd = Command::new("bash");
        cmd.arg(&script)
            .arg(&manifest)
            .current_dir(dir.path())
            .env("BIPLANE", env!("CARGO_BIN_EXE_biplane"))
            .env("SLURM_ARRAY_JOB_ID", "77")
            .env("SLURM_CPUS_PER_TASK", "1")
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("RAYON_NUM_THREADS");
        if let Some(id) = id {
            cmd.env("SLURM_ARRAY_TASK_ID", id);
        }
        cmd.output().unwrap()
    };
    let run = task(Some("1"));
    let (stdout, stderr) = texts(&run);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("task 77_1 on "), "{stderr}");
    assert!(
        stderr.contains("1 trial(s), 1 at a time on 1 cores"),
        "{stderr}"
    );
    assert!(table_row(&stdout, 1).contains(" tracked "), "{stdout}");
    let t1 = dir.path().join("t1/poses.csv");
    assert_eq!(rows(&t1), [(0, "radius".into())]);
    assert!(!dir.path().join("t0").exists());

    // Requeued after a preemption: the finished trial is skipped, its CSV untouched.
    let before = std::fs::read(&t1).unwrap();
    let again = task(Some("1"));
    let (stdout, stderr) = texts(&again);
    assert!(again.status.success(), "{stdout}\n{stderr}");
    assert!(
        table_row(&stdout, 1).contains(" finished earlier "),
        "{stdout}"
    );
    assert_eq!(std::fs::read(&t1).unwrap(), before);

    let outside = task(None);
    assert!(!outside.status.success());
    assert!(String::from_utf8_lossy(&outside.stderr).contains("SLURM_ARRAY_TASK_ID is not set"));
}

/// One batch of `manifest` with `--jobs jobs`: wall seconds and bone-frames tracked.
fn timed_batch(cwd: &Path, manifest: &Path, jobs: usize) -> (f64, usize) {
    let started = Instant::now();
    let o = biplane(
        cwd,
        &[
            "batch",
            manifest.to_str().unwrap(),
            "--jobs",
            &jobs.to_string(),
            "--backend",
            "cpu",
        ],
    );
    let seconds = started.elapsed().as_secs_f64();
    let (stdout, stderr) = texts(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    let total = stdout.lines().find(|l| l.starts_with("total: ")).unwrap();
    let new = total
        .split("failed; ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    (seconds, new)
}

/// Throughput of four small demo trials (both bones, frames 0-3, from the truth, default
/// settings) with `--jobs 1`, then `--jobs 2`, on two rayon threads: prints wall seconds and
/// bone-frames/s, and the machine's load average around them.
/// `cargo test --release --test batch_cli -- --ignored --nocapture`
#[test]
#[ignore = "a measurement: about ten minutes on 2 cores"]
fn batch_throughput_jobs_1_against_2() {
    let dir = tempfile::tempdir().unwrap();
    let demos = [
        (Trial::PhantomRotation, 1),
        (Trial::PhantomRotation, 2),
        (Trial::PlriDislocation, 1),
        (Trial::PlriDislocation, 2),
    ];
    for (k, &(trial, seed)) in demos.iter().enumerate() {
        demo(&dir.path().join(format!("demo{k}")), trial, seed, 4);
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("cores: {cores}; load average before: {}", load_average());
    println!("| run | --jobs | wall s | bone-frames | bone-frames/s |");
    println!("| --- | --- | --- | --- | --- |");
    for (run, jobs) in [1, 2].into_iter().enumerate() {
        let entries: Vec<String> = (0..demos.len())
            .map(|k| {
                format!(r#"{{"study": "demo{k}/study.json", "to": 3, "out": "run{run}/t{k}.csv"}}"#)
            })
            .collect();
        let manifest = dir.path().join(format!("run{run}.json"));
        std::fs::write(
            &manifest,
            format!(r#"{{"trials": [{}]}}"#, entries.join(",")),
        )
        .unwrap();
        let (seconds, new) = timed_batch(dir.path(), &manifest, jobs);
        assert_eq!(new, 4 * 2 * 4);
        println!(
            "| {} | {jobs} | {seconds:.1} | {new} | {:.3} |",
            run + 1,
            new as f64 / seconds
        );
    }
    println!("load average after: {}", load_average());
}

/// The first three fields of /proc/loadavg (what else ran on the machine).
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split(' ').take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}
