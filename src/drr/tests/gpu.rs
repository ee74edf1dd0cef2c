//! Tests of the GPU renderer (feature `gpu`): it matches the CPU, agrees by the library
//! comparison, and adapters short of the shaders' limits are refused.

use super::*;
use crate::drr::{bench, checked, gpu};

#[test]
fn gpu_matches_cpu() {
    let Some(gpu) = gpu() else {
        return;
    };
    let mut rng = Rng(11);
    let (model, _) = blob_model(&mut rng);
    let requests = blob_requests(&mut rng, &model, 6);
    let cpu = CpuRenderer::new().render(&model, &requests).unwrap();
    let on_gpu = gpu.render(&model, &requests).unwrap();
    assert_eq!(on_gpu.offsets, cpu.offsets);
    let scale = max_abs(&cpu.values);
    let worst = cpu
        .values
        .iter()
        .zip(&on_gpu.values)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    println!(
        "{}: max |gpu - cpu| = {:.2e} of the image maximum",
        gpu.description(),
        worst / scale
    );
    assert!(worst < 1e-3 * scale);
    // A second model on the same renderer uses its own volume, not the cached one.
    let (other, _) = blob_model(&mut rng);
    let a = CpuRenderer::new().render(&other, &requests[..2]).unwrap();
    let b = gpu.render(&other, &requests[..2]).unwrap();
    let worst = a
        .values
        .iter()
        .zip(&b.values)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(worst < 1e-3 * max_abs(&a.values));
    // A hard-edged bone (cortex next to empty space), where sampling differences show most.
    let radius = bench::synthetic_radius().unwrap();
    let centre = radius.centroid_ct();
    let cameras = bench::biplane_cameras(centre).unwrap();
    let requests: Vec<DrrRequest> = (0..4)
        .map(|n| {
            let pose = Pose::rotation_about(rng.unit(), rng.range(-0.2, 0.2), centre);
            DrrRequest::with_default_roi(&radius, pose, cameras[n % 2], 2, 4.0).unwrap()
        })
        .collect();
    let a = CpuRenderer::new().render(&radius, &requests).unwrap();
    let b = gpu.render(&radius, &requests).unwrap();
    let worst = a
        .values
        .iter()
        .zip(&b.values)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    println!(
        "hard-edged bone: max |gpu - cpu| = {:.2e} of the image maximum",
        worst / max_abs(&a.values)
    );
    assert!(worst < 1e-3 * max_abs(&a.values));
}

#[test]
fn the_gpu_agrees_with_the_cpu_by_the_library_comparison() {
    let Some(gpu) = gpu() else {
        return;
    };
    let mut rng = Rng(13);
    let (model, _) = blob_model(&mut rng);
    let requests = blob_requests(&mut rng, &model, 4);
    let a = compare_renderers(gpu, &CpuRenderer::new(), &model, &requests).unwrap();
    println!(
        "{}: {:.2e} relative to the CPU",
        gpu.description(),
        a.relative()
    );
    assert!(a.is_conclusive());
    assert!(a.relative() < checked::AGREEMENT_TOLERANCE, "{a:?}");
}

#[test]
fn adapters_short_of_the_shaders_limits_are_refused() {
    let full = wgpu::DownlevelCapabilities::default();
    assert_eq!(gpu::check_limits(&wgpu::Limits::default(), &full), Ok(()));
    let no_compute = gpu::check_limits(&wgpu::Limits::downlevel_webgl2_defaults(), &full);
    assert!(
        no_compute.is_err_and(|e| e.contains("max_compute_workgroup_size_x is 0")),
        "a limit of 0 workgroup invocations must be named"
    );
    let small = wgpu::Limits {
        max_storage_buffer_binding_size: 1024,
        ..wgpu::Limits::default()
    };
    let e = gpu::check_limits(&small, &full).unwrap_err();
    assert!(e.contains("max_storage_buffer_binding_size is 1024"), "{e}");
    let gl = wgpu::DownlevelCapabilities {
        flags: wgpu::DownlevelFlags::empty(),
        ..full
    };
    let e = gpu::check_limits(&wgpu::Limits::default(), &gl).unwrap_err();
    assert!(e.contains("compute shaders"), "{e}");
}
