//! `biplane bench drr`: the DRR benchmark on the demo phantom's radius (both views), on the
//! CPU and, when wgpu finds an adapter, the GPU; printed as a table or JSON.

use std::fmt::Write as _;
use std::path::Path;

use crate::drr::bench::{self as drr_bench, BenchConfig, BenchResult};
use crate::drr::{BoneModelOptions, CpuRenderer, DrrRenderer, GpuRenderer};
use crate::io::pose_csv::read_pose_csv;
use crate::io::study_file::{load_study, truth_path};
use crate::track::{TrackError, bone_models};

use super::args::{BenchCommand, BenchDrr};
use super::{capture, print_json, scan};
use crate::phantom::cache::cached_demo;
use crate::phantom::{DemoSize, Trial};

/// Runs the benchmark on bone `bone` of the study at `study_path`, posed by the study's
/// `truth.csv` at frame 0. Returns the result and the GPU adapter's name (or why none).
pub fn bench_drr(
    study_path: &Path,
    bone: &str,
    config: &BenchConfig,
) -> Result<(BenchResult, String), TrackError> {
    let study = load_study(study_path)?;
    let models = bone_models(&study, &[bone.to_string()], &BoneModelOptions::default())?;
    let model = &models[bone];
    let truth_file = truth_path(study_path);
    let truth = read_pose_csv(&truth_file)?;
    let pose = truth
        .pose(bone, 0)
        .ok_or_else(|| {
            TrackError::Setup(format!(
                "{} has no pose of {bone} at frame 0",
                truth_file.display()
            ))
        })?
        .pose;
    let cameras: Vec<_> = study.views.iter().map(|v| v.camera).collect();
    let cpu = CpuRenderer::new();
    let gpu = GpuRenderer::new(true);
    let (renderers, gpu_name): (Vec<&dyn DrrRenderer>, String) = match &gpu {
        Ok(g) => (vec![&cpu, g], g.adapter_name()),
        Err(e) => (vec![&cpu], format!("none ({e})")),
    };
    Ok((
        drr_bench::run(model, pose, &cameras, &renderers, config)?,
        gpu_name,
    ))
}

/// The benchmark as a text table.
pub fn format_bench(result: &BenchResult, gpu: &str) -> String {
    let mut out = format!(
        "CPU: {} threads; GPU adapter: {gpu}\n",
        rayon::current_num_threads()
    );
    let _ = writeln!(
        out,
        "{:<8} {:>9} {:>6} {:>11} {:>12} {:>14}",
        "backend", "ROI", "batch", "ms/DRR", "rays/s", "samples/s"
    );
    for r in &result.rows {
        let _ = writeln!(
            out,
            "{:<8} {:>9} {:>6} {:>11.3} {:>12.3e} {:>14.3e}",
            r.backend.split([' ', ':']).next().unwrap_or(&r.backend),
            format!("{}x{}", r.width, r.height),
            r.batch,
            r.ms_per_drr,
            r.rays_per_s,
            r.samples_per_s
        );
    }
    if let Some(d) = result.gpu_vs_cpu_max_rel_diff {
        let _ = writeln!(out, "GPU vs CPU max relative difference: {d:.2e}");
    }
    let _ = writeln!(out, "memcpy bandwidth: {:.1} GB/s", result.memcpy_gb_per_s);
    out
}

/// Runs `biplane bench`: the benchmark `what` names.
pub fn run(what: BenchCommand) -> anyhow::Result<()> {
    match what {
        BenchCommand::Drr(args) => run_drr(args),
        BenchCommand::Capture(args) => capture::run(args),
        BenchCommand::Scan(args) => scan::run(args),
    }
}

/// Runs `biplane bench drr` (on the cached demo without `--study`) and prints the table.
fn run_drr(args: BenchDrr) -> anyhow::Result<()> {
    let study = match args.study {
        Some(s) => s,
        None => cached_demo(Trial::PhantomRotation, DemoSize::Small, &mut |msg, f| {
            eprintln!("{:3.0}% {msg}", f * 100.0)
        })?,
    };
    let (result, gpu) = bench_drr(&study, &args.bone, &Default::default())?;
    if args.json {
        print_json(&result)
    } else {
        print!("{}", format_bench(&result, &gpu));
        Ok(())
    }
}
