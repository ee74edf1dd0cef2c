//! Commands print no errors that are not errors: on a machine without a display session
//! (`XDG_RUNTIME_DIR` unset) `demo`, `info` and `drr` print no `error:` line; `--backend cpu`
//! never opens the GPU (the Vulkan loader, asked to log everything, stays silent), and
//! `--backend auto` says in one line which renderer it chose.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::path::Path;
use std::process::{Command, Output};

/// Runs the built `biplane` with `args` without `XDG_RUNTIME_DIR` (and any display), with
/// `env` added; fails unless it succeeds. Gives its stderr.
fn run_headless(args: &[&str], env: &[(&str, &str)]) -> String {
    let out: Output = Command::new(env!("CARGO_BIN_EXE_biplane"))
        .args(args)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("DISPLAY")
        .envs(env.iter().copied())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "biplane {args:?} failed: {stderr}");
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.trim_start().to_ascii_lowercase().starts_with("error"))
        .collect();
    assert!(
        errors.is_empty(),
        "biplane {args:?} printed errors: {errors:?}"
    );
    stderr
}

/// The lines of `stderr` that say which DRR renderer was chosen.
fn renderer_lines(stderr: &str) -> Vec<&str> {
    stderr
        .lines()
        .filter(|l| l.starts_with("DRR renderer:"))
        .collect()
}

#[test]
fn commands_without_a_display_print_no_false_errors() {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo");
    let demo_s = demo.to_str().unwrap();
    run_headless(&["demo", "--out", demo_s], &[]);
    let study = demo.join("study.json");
    let study_s = study.to_str().unwrap();
    run_headless(&["info", study_s], &[]);
    run_headless(&["info", study_s, "--json"], &[]);
    let png = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let drr = |backend: &str, out: &str, env: &[(&str, &str)]| {
        let args = [
            "drr",
            study_s,
            "--bone",
            "radius",
            "--view",
            "AP",
            "--backend",
            backend,
            "--out",
            out,
        ];
        run_headless(&args, env)
    };

    // The CPU backend opens no graphics API: with the Vulkan loader logging everything, a
    // Vulkan instance would fill stderr.
    let cpu = drr("cpu", &png("cpu.png"), &[("VK_LOADER_DEBUG", "all")]);
    assert!(
        !cpu.to_ascii_lowercase().contains("loader"),
        "--backend cpu opened Vulkan: {cpu}"
    );
    assert!(renderer_lines(&cpu).is_empty(), "{cpu}");

    let auto = drr("auto", &png("auto.png"), &[]);
    let lines = renderer_lines(&auto);
    assert_eq!(lines.len(), 1, "one line naming the renderer: {auto}");
    println!("{}", lines[0]);
    assert!(Path::new(&png("auto.png")).is_file());
}
