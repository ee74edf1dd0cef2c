//! The DRR benchmark on a bone of any study (`biplane bench drr`): [`crate::drr::bench::run`]
//! on the bone's model, posed by the demo truth at frame 0 when the study has one, else with
//! its centroid where the first two views' central rays meet, seen by the study's cameras, on
//! the CPU, the GPU or both. In `track` because the bone models of a study are made here
//! ([`bone_models`]), and `drr` may not import `track`.

use std::path::Path;

use serde::Serialize;

use crate::drr::bench::{self as drr_bench, BenchConfig, BenchResult};
use crate::drr::{Backend, BoneModelOptions, CpuRenderer, DrrRenderer, GpuRenderer};
use crate::io::open::open_study;
use crate::io::pose_csv::read_pose_csv;
use crate::io::study_file::truth_path;
use crate::model::Pose;
use crate::track::init::region::central_rays_meet;
use crate::track::{TrackError, bone_models};

/// A DRR benchmark of a study's bone.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyDrrBench {
    /// The timings.
    #[serde(flatten)]
    pub result: BenchResult,
    /// The GPU adapter's name, or why none was used.
    pub gpu: String,
    /// Where the bone was posed: `demo truth at frame 0` or `centroid at the isocentre`.
    pub posed: String,
}

/// Runs the benchmark on bone `bone` of the study at `study_path` with the renderers
/// `backend` names (`Auto`: the CPU, and the GPU when wgpu finds an adapter; `Gpu` fails
/// without one); `progress` gets the rows done and the rows in all.
pub fn bench_drr(
    study_path: &Path,
    bone: &str,
    backend: Backend,
    config: &BenchConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<StudyDrrBench, TrackError> {
    let study = open_study(study_path)?;
    let models = bone_models(&study, &[bone.to_string()], &BoneModelOptions::default())?;
    let model = &models[bone];
    let truth_file = truth_path(study_path);
    let truth = if truth_file.is_file() {
        read_pose_csv(&truth_file)?.pose(bone, 0).map(|r| r.pose)
    } else {
        None
    };
    let cameras: Vec<_> = study.views.iter().map(|v| v.camera).collect();
    let (pose, posed) = match truth {
        Some(pose) => (pose, "demo truth at frame 0"),
        None => {
            let [a, b] = [cameras.first(), cameras.get(1)];
            let centre = a.zip(b).and_then(|(a, b)| central_rays_meet(a, b));
            let centre = centre.ok_or_else(|| {
                TrackError::Setup(format!(
                    "{}: needs two views whose central rays cross to place the bone",
                    study_path.display()
                ))
            })?;
            (
                Pose::from_translation(centre - model.centroid_ct()),
                "centroid at the isocentre",
            )
        }
    };
    let cpu = CpuRenderer::new();
    let gpu = match backend {
        Backend::Cpu => Err("--backend cpu".to_string()),
        Backend::Auto | Backend::Gpu => GpuRenderer::new(true).map_err(|e| e.to_string()),
    };
    let (renderers, gpu_name): (Vec<&dyn DrrRenderer>, String) = match (&gpu, backend) {
        (Ok(g), Backend::Gpu) => (vec![g], g.adapter_name()),
        (Ok(g), _) => (vec![&cpu, g], g.adapter_name()),
        (Err(e), Backend::Gpu) => {
            return Err(TrackError::Setup(format!(
                "--backend gpu: no GPU adapter ({e})"
            )));
        }
        (Err(e), _) => (vec![&cpu], format!("none ({e})")),
    };
    Ok(StudyDrrBench {
        result: drr_bench::run(model, pose, &cameras, &renderers, config, progress)?,
        gpu: gpu_name,
        posed: posed.into(),
    })
}
