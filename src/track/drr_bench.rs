//! The DRR benchmark on a bone of a study (`biplane bench drr`): [`crate::drr::bench::run`]
//! on the bone's model at its frame-0 truth pose, seen by the study's cameras, on the CPU and,
//! when wgpu finds an adapter, the GPU. In `track` because the bone models of a study are made
//! here ([`bone_models`]), and `drr` may not import `track`.

use std::path::Path;

use crate::drr::bench::{self as drr_bench, BenchConfig, BenchResult};
use crate::drr::{BoneModelOptions, CpuRenderer, DrrRenderer, GpuRenderer};
use crate::io::pose_csv::read_pose_csv;
use crate::io::study_file::{load_study, truth_path};
use crate::track::{TrackError, bone_models};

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
