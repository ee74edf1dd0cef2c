//! The first-pose search's check across bones (`track::init::side_by_side`) on both small demo
//! trials: at the true poses of every frame (the forearm turning, the radial head
//! dislocating, the elbow bending) no pair is reported, and with the radius turned end to end
//! (the search's twin: half a turn about its second principal axis) the radius and the ulna
//! are, while the humerus, in line with the forearm but not beside it, never is.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use biplane::drr::BoneModel;
use biplane::io::pose_csv::read_pose_csv;
use biplane::io::study_file::load_study;
use biplane::model::Pose;
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use biplane::track::bone_models;
use biplane::track::init::side_by_side::end_to_end_pairs;
use biplane::track::preprocess::PreprocessOptions;

#[test]
fn only_a_forearm_bone_turned_end_to_end_is_reported() {
    for trial in [Trial::PhantomRotation, Trial::PlriDislocation] {
        let dir = tempfile::tempdir().unwrap();
        let demo = write_demo(
            dir.path(),
            &DemoOptions::new(trial, DemoSize::Small, 1),
            &mut |_, _| {},
        )
        .unwrap();
        let study = load_study(&demo.study_file).unwrap();
        let names: Vec<String> = study.bones.iter().map(|b| b.name.clone()).collect();
        assert_eq!(names.len(), 3, "{names:?}");
        let models = bone_models(
            &study,
            &names,
            &PreprocessOptions::default().bone_model_options(),
        )
        .unwrap();
        let truth = read_pose_csv(&dir.path().join("truth.csv")).unwrap();
        let flip = |model: &BoneModel| {
            let axes = model.principal_axes().unwrap();
            Pose::rotation_about(axes.axes[1], std::f64::consts::PI, model.centroid_ct())
        };
        for frame in 0..study.frame_count() {
            let at = |bone: &'static str, flipped: bool| {
                let pose = truth.pose(bone, frame).unwrap().pose;
                let model = &models[bone];
                let pose = if flipped {
                    pose.then_after(&flip(model))
                } else {
                    pose
                };
                (bone, model, pose)
            };
            let true_poses = [at("humerus", false), at("radius", false), at("ulna", false)];
            let none = end_to_end_pairs(&true_poses);
            assert!(none.is_empty(), "{trial:?} frame {frame}: {none:?}");
            let flipped = [at("humerus", false), at("radius", true), at("ulna", false)];
            let found = end_to_end_pairs(&flipped);
            assert_eq!(found.len(), 1, "{trial:?} frame {frame}: {found:?}");
            assert_eq!(found[0].bones, ["radius".to_string(), "ulna".to_string()]);
            assert!(found[0].found_deg > 150.0, "{:?}", found[0]);
            assert!(found[0].warning().contains("turned end to end"));
            // The humerus turned end to end is not beside the forearm's bones: not reported
            // (nor is it caught; the cost margin has to).
            let humerus = [at("humerus", true), at("radius", false), at("ulna", false)];
            assert!(end_to_end_pairs(&humerus).is_empty(), "{trial:?} {frame}");
        }
    }
}
