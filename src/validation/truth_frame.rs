//! One frame of a demo study set up for single-frame experiments (`bench capture`,
//! `bench scan`): the study, the bone's model, its true pose from `truth.csv`, the
//! pre-processed views (beads removed as tracking removes them), each view's lag, and
//! optionally the study's other bones ([`OtherBones`]): at their true poses and delays, or
//! where the study's cameras see them (each registered alone from its truth first), as
//! tracking models them at its own results for them.
//!
//! The LAT view of a moving demo trial sees the bone 40 ms after the AP view. A tracker knows
//! that motion from the neighbouring frames; here it is taken from the truth of the next frame
//! (the last frame uses the previous one), so that what is measured is the optimiser and the
//! cost function, not the lag model.

use std::collections::BTreeMap;
use std::path::Path;

use glam::DVec3;

use crate::drr::{BoneModel, DrrRenderer};
use crate::io::pose_csv::{PoseTable, read_pose_csv};
use crate::io::study_file::{load_study, truth_path};
use crate::model::{Pose, Study};
use crate::track::context::load_frame;
use crate::track::init::run::frame_loading;
use crate::track::motion::{exposure_lags, motion_between};
use crate::track::preprocess::{PreprocessOptions, Preprocessed};
use crate::track::run::pose_from;
use crate::track::{
    ExposureLag, RegistrationSettings, TrackContext, TrackError, ViewFrame, bone_models, register,
};

/// Where a single-frame experiment puts the study's other bones in the DRRs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OtherBones {
    /// Left out: the bone alone in the DRRs.
    #[default]
    Left,
    /// At their true poses and delays. Where the study's calibration is off (a demo
    /// variant's calibration error), that is not where its cameras see them, and a bone
    /// scored beside them is pulled by their mismatch: on the full demo, seed 3, variant 2
    /// (with the first, uncompensated calibration-error model), frame 0, the humerus's registration from its truth ends 1.4 deg / 3.2 mm away, the
    /// radius's cost at its truth is 1.355 with the others at the truth against 0.905 with
    /// them registered, and its registrations from the truth end 1.10 deg off (median of
    /// three starts) against 0.50 alone and 0.29 with the others registered.
    Truth,
    /// Each registered alone from its truth first (the given settings), then placed at the
    /// pose found with its true delay: where the cameras see it, as tracking models it at its
    /// own result.
    Registered,
}

/// How deep a single-frame experiment's pyramid of the frame goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pyramid {
    /// The registration settings' levels.
    Registration,
    /// Also as coarse as the first-pose search needs ([`frame_loading`]).
    Search,
}

/// Which demo frame a single-frame experiment runs on, and how it is modelled.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoFrame {
    /// Bone.
    pub bone: String,
    /// Frame.
    pub frame: usize,
    /// The study's other bones in every view, and where.
    pub others: OtherBones,
    /// X-ray pre-processing (and bead removal from the CT with it).
    pub preprocess: PreprocessOptions,
}

/// A demo frame of one bone, posed by the truth.
pub struct TruthFrame {
    /// The study.
    pub study: Study,
    /// The bone's name.
    pub bone: String,
    /// The bone's model, and the other bones' when asked for (keyed by name).
    pub models: BTreeMap<String, BoneModel>,
    /// The true pose at the frame (CT -> lab).
    pub truth: Pose,
    /// The bone's centroid (CT mm), the rotation pivot.
    pub pivot_ct: DVec3,
    /// The bone's motion over one frame period at this frame (lab), from the neighbouring truth.
    pub velocity: Pose,
    images: Vec<Preprocessed>,
    /// Per view, the other bones' poses (lag included) as that view sees them.
    other_poses: Vec<Vec<(String, Pose)>>,
}

impl TruthFrame {
    /// Loads `demo`'s frame of its bone of the demo study at `study_path` with `truth.csv`
    /// beside it, pre-processed for `settings`' pyramid levels, and as deep as the first-pose
    /// search needs for [`Pyramid::Search`]; unless `demo.others` leaves them out, the
    /// study's other bones that the truth poses are modelled in every view (registered with
    /// `settings` for [`OtherBones::Registered`]); `demo.preprocess` as tracking takes it (its
    /// `inpaint_beads` applies to the CT too).
    pub fn load(
        study_path: &Path,
        demo: &DemoFrame,
        settings: &RegistrationSettings,
        renderer: &dyn DrrRenderer,
        pyramid: Pyramid,
    ) -> Result<Self, TrackError> {
        let (bone, frame, preprocess) = (demo.bone.as_str(), demo.frame, demo.preprocess);
        let study = load_study(study_path)?;
        let truth_file = truth_path(study_path);
        let table = read_pose_csv(&truth_file)?;
        let mut names = vec![bone.to_string()];
        if demo.others != OtherBones::Left {
            names.extend(
                study
                    .bones
                    .iter()
                    .map(|b| b.name.clone())
                    .filter(|n| n != bone && table.pose(n, frame).is_some()),
            );
        }
        let models = bone_models(&study, &names, &preprocess.bone_model_options())?;
        let (truth, velocity) = truth_and_velocity(&table, &truth_file, bone, frame)?;
        let images = {
            let loading = match pyramid {
                Pyramid::Search => frame_loading(&study, settings),
                Pyramid::Registration => settings.clone(),
            };
            let ctx = TrackContext::new(&study, &models, renderer, &loading, preprocess);
            load_frame(&ctx, frame)?
        };
        let mut other_poses = vec![Vec::new(); study.views.len()];
        for name in &names[1..] {
            let model = &models[name];
            let (true_pose, step) = truth_and_velocity(&table, &truth_file, name, frame)?;
            let lags = exposure_lags(&study, &step, true_pose.apply(model.centroid_ct()));
            let pose = match demo.others {
                OtherBones::Registered => {
                    let views = views_of(&study, &images, &lags, &[]);
                    register(
                        model,
                        renderer,
                        &views,
                        true_pose,
                        settings,
                        None,
                        &mut |_| {},
                    )?
                    .pose
                }
                OtherBones::Left | OtherBones::Truth => true_pose,
            };
            for (seen, lag) in other_poses.iter_mut().zip(lags) {
                seen.push((name.clone(), lag.then_after(&pose)));
            }
        }
        let pivot_ct = models[bone].centroid_ct();
        Ok(Self {
            study,
            bone: bone.to_string(),
            models,
            truth,
            pivot_ct,
            velocity,
            images,
            other_poses,
        })
    }

    /// The bone's model.
    pub fn model(&self) -> &BoneModel {
        &self.models[&self.bone]
    }

    /// Per view, the other bones' models with their poses as that view sees them; pass it to
    /// [`TruthFrame::views`].
    pub fn others(&self) -> Vec<Vec<(&BoneModel, Pose)>> {
        self.other_poses
            .iter()
            .map(|seen| seen.iter().map(|(n, p)| (&self.models[n], *p)).collect())
            .collect()
    }

    /// The frame's views, each with the share of the frame's motion that passes between the
    /// first view's exposure and its own, and the other bones of `others` (from
    /// [`TruthFrame::others`]; an empty slice models none).
    pub fn views<'a>(&'a self, others: &'a [Vec<(&'a BoneModel, Pose)>]) -> Vec<ViewFrame<'a>> {
        let lags = exposure_lags(&self.study, &self.velocity, self.truth.apply(self.pivot_ct));
        views_of(&self.study, &self.images, &lags, others)
    }
}

/// `study`'s views of one frame (`images`), each with its lag (`lags`, per view) and its
/// other bones (`others`, per view; missing views model none).
fn views_of<'a>(
    study: &'a Study,
    images: &'a [Preprocessed],
    lags: &[Pose],
    others: &'a [Vec<(&'a BoneModel, Pose)>],
) -> Vec<ViewFrame<'a>> {
    study
        .views
        .iter()
        .zip(images)
        .zip(lags)
        .enumerate()
        .map(|(i, ((v, image), lag))| ViewFrame {
            camera: &v.camera,
            image,
            lag: ExposureLag::Fixed(*lag),
            others: others.get(i).map_or(&[], Vec::as_slice),
        })
        .collect()
}

/// The true pose of `bone` at `frame` and its motion over one frame period, from the next
/// frame (the previous one at the end of the trial).
fn truth_and_velocity(
    table: &PoseTable,
    path: &Path,
    bone: &str,
    frame: usize,
) -> Result<(Pose, Pose), TrackError> {
    let pose_at = |f: usize| pose_from(table, path, bone, f);
    let truth = pose_at(frame)?;
    let velocity = match pose_at(frame + 1) {
        Ok(next) => motion_between(&truth, &next),
        Err(_) if frame > 0 => motion_between(&pose_at(frame - 1)?, &truth),
        Err(e) => return Err(e),
    };
    Ok((truth, velocity))
}
