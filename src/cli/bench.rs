//! `biplane bench drr`: the DRR benchmark on the demo phantom's radius (both views), on the
//! CPU and, when wgpu finds an adapter, the GPU; printed as a table or JSON.

use std::fmt::Write as _;

use crate::drr::bench::BenchResult;
use crate::track::drr_bench::bench_drr;

use super::bench_args::{BenchCommand, BenchDrr};
use super::{accuracy, calibrate, capture, init, print_json, scan};
use crate::phantom::cache::cached_demo;
use crate::phantom::{DemoOptions, DemoSize, Trial};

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
        BenchCommand::Accuracy(args) => accuracy::run(args),
        BenchCommand::Calibrate(args) => calibrate::run_bench(args),
        BenchCommand::Init(args) => init::run_bench(args),
    }
}

/// Runs `biplane bench drr` (on the cached demo without `--study`) and prints the table.
fn run_drr(args: BenchDrr) -> anyhow::Result<()> {
    let study = match args.study {
        Some(s) => s,
        None => cached_demo(
            &DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1),
            &mut |msg, f| eprintln!("{:3.0}% {msg}", f * 100.0),
        )?,
    };
    let bench = bench_drr(
        &study,
        &args.bone,
        args.backend,
        &Default::default(),
        &mut |done, total| eprint!("\rtiming DRRs: {done} of {total} configurations"),
    )?;
    eprintln!();
    if args.json {
        print_json(&bench)
    } else {
        println!("{}: {} ({})", study.display(), args.bone, bench.posed);
        print!("{}", format_bench(&bench.result, &bench.gpu));
        Ok(())
    }
}
