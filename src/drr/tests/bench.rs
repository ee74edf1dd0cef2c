//! Tests of the DRR benchmark: a small configuration, and the full reports (ignored).

use super::*;
use crate::drr::bench;

/// The bench on the synthetic radius with one 32 px ROI and batches of 2, over `renderers`.
fn small_bench(renderers: &[&dyn DrrRenderer]) -> bench::BenchResult {
    let model = bench::synthetic_radius().unwrap();
    let cameras = bench::biplane_cameras(model.centroid_ct()).unwrap();
    let config = bench::BenchConfig {
        roi_sizes: vec![32],
        batches: vec![2],
        min_time_s: 0.0,
    };
    bench::run(
        &model,
        Pose::IDENTITY,
        &cameras,
        renderers,
        &config,
        &mut |_, _| {},
    )
    .unwrap()
}

#[test]
fn bench_runs_on_a_small_configuration() {
    let cpu = CpuRenderer::new();
    let result = small_bench(&[&cpu]);
    assert_eq!(result.rows.len(), 1);
    assert_eq!((result.rows[0].width, result.rows[0].batch), (32, 2));
    assert!(result.rows[0].samples_per_s > result.rows[0].rays_per_s);
    assert_eq!(
        result.gpu_vs_cpu_max_rel_diff, None,
        "one renderer, nothing to compare"
    );
    assert!(result.memcpy_gb_per_s > 0.0);
    let json = serde_json::to_string(&result).unwrap();
    assert!(json.contains("\"ms_per_drr\""));
}

/// The agreement figure measures a known difference: the CPU's DRRs against the same DRRs
/// 1% brighter differ by 1% of the image maximum, at its brightest pixel. (A check of the
/// comparison's arithmetic, not of any GPU: that is the next test.)
#[test]
fn bench_agreement_measures_a_known_difference() {
    let cpu = CpuRenderer::new();
    let brighter = checked::WrongRenderer { gain: Some(1.01) };
    let result = small_bench(&[&cpu, &brighter]);
    assert_eq!(result.rows.len(), 2);
    let d = result
        .gpu_vs_cpu_max_rel_diff
        .expect("two renderers compared");
    assert!((d - 0.01).abs() < 1e-5, "{d}");
}

/// The bench's GPU against the CPU on the small configuration; skipped with the reason
/// without a wgpu adapter.
#[test]
fn bench_compares_the_gpu_with_the_cpu() {
    let Some(g) = gpu() else {
        println!("skipping the bench's GPU vs CPU comparison: no wgpu adapter");
        return;
    };
    let cpu = CpuRenderer::new();
    let result = small_bench(&[&cpu, g]);
    assert_eq!(result.rows.len(), 2);
    let d = result
        .gpu_vs_cpu_max_rel_diff
        .expect("two renderers compared");
    println!(
        "{}: bench GPU vs CPU max relative difference {d:.2e}",
        g.description()
    );
    // Measured 5.5e-5 on llvmpipe (the GPU samples with a manual trilinear in f32, as the
    // CPU does, so only rounding differs). The bound is the checked renderer's tolerance,
    // not a multiple of the llvmpipe figure: real GPUs round differently (fused
    // multiply-adds) and were not measured here, while a sampling error shows as 1e-2 or more.
    assert!(d < crate::drr::checked::AGREEMENT_TOLERANCE, "{d}");
}

/// The full benchmark: `cargo test --release --lib drr::tests::bench::bench_report -- --ignored
/// --nocapture`.
#[test]
#[ignore = "benchmark, takes minutes with a software GPU"]
fn bench_report() {
    let cpu = CpuRenderer::new();
    let mut renderers: Vec<&dyn DrrRenderer> = vec![&cpu];
    if let Some(g) = gpu() {
        renderers.push(g);
    }
    print_bench(&renderers);
}

/// The benchmark of the CPU renderer alone (no software GPU, so it takes seconds):
/// `cargo test --release --lib drr::tests::bench::bench_cpu_report -- --ignored --nocapture`.
#[test]
#[ignore = "benchmark"]
fn bench_cpu_report() {
    print_bench(&[&CpuRenderer::new()]);
}

/// Runs the default benchmark plus a CMA-ES generation on `renderers` and prints the table.
fn print_bench(renderers: &[&dyn DrrRenderer]) {
    let model = bench::synthetic_radius().unwrap();
    let cameras = bench::biplane_cameras(model.centroid_ct()).unwrap();
    let mut result = bench::run(
        &model,
        Pose::IDENTITY,
        &cameras,
        renderers,
        &bench::BenchConfig::default(),
        &mut |_, _| {},
    )
    .unwrap();
    // A CMA-ES generation: 64 poses x 2 views at 256².
    let generation = bench::BenchConfig {
        roi_sizes: vec![256],
        batches: vec![128],
        min_time_s: 1.0,
    };
    let extra = bench::run(
        &model,
        Pose::IDENTITY,
        &cameras,
        renderers,
        &generation,
        &mut |_, _| {},
    )
    .unwrap();
    result.rows.extend(extra.rows);
    for r in &result.rows {
        println!(
            "{:40} {:5}x{:<5} batch {:4}: {:9.3} ms/DRR {:10.3e} rays/s {:10.3e} samples/s",
            r.backend, r.width, r.height, r.batch, r.ms_per_drr, r.rays_per_s, r.samples_per_s
        );
    }
    println!(
        "max rel diff {:?}, memcpy {:.1} GB/s",
        result.gpu_vs_cpu_max_rel_diff, result.memcpy_gb_per_s
    );
    println!("{}", serde_json::to_string(&result).unwrap());
}
