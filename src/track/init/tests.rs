//! The first-pose search on the synthetic scene of the registration tests (an asymmetric bone
//! in two perpendicular 256 px views): from nothing, and from clicks.

use glam::DVec2;

use super::*;
use crate::drr::CpuRenderer;
use crate::track::simultaneous_views;
use crate::track::tests::{bone, both_xrays, cameras, truth, two_levels};

/// Rotation (deg) and centroid distance (mm) of `pose` from the scene's truth.
fn error(model: &BoneModel, pose: &Pose) -> (f64, f64) {
    let (t, c) = (truth(), model.centroid_ct());
    (
        t.rotation_angle_to_deg(pose),
        (t.apply(c) - pose.apply(c)).length(),
    )
}

/// A lighter search than the defaults, for test time: fewer directions and candidates, no
/// restarts in the final registrations.
fn quick() -> InitOptions {
    InitOptions {
        directions: 80,
        cone_directions: 12,
        rolls: 8,
        screen: 16,
        refine: 4,
        candidates: 2,
        final_restarts: 0,
        ..InitOptions::default()
    }
}

fn search(clicks: &Clicks) -> Result<Option<Found>, TrackError> {
    search_with(clicks, &quick())
}

fn search_with(clicks: &Clicks, options: &InitOptions) -> Result<Option<Found>, TrackError> {
    let model = bone();
    let cams = cameras();
    let images = both_xrays(&model, &truth(), &cams);
    let views = simultaneous_views(cams.iter(), &images);
    let mut stages = Vec::new();
    let found = find_pose(
        &model,
        &CpuRenderer::new(),
        &views,
        &two_levels(),
        options,
        clicks,
        None,
        &mut |stage, f| stages.push((stage.to_string(), f)),
    );
    if let Ok(Some(_)) = &found {
        assert!(stages.windows(2).all(|w| w[0].1 <= w[1].1), "{stages:?}");
        assert_eq!(stages.last().map(|s| s.1), Some(1.0));
    }
    found
}

#[test]
fn the_search_finds_the_pose_from_nothing() {
    let model = bone();
    let found = search_with(&Clicks::default(), &InitOptions::default())
        .unwrap()
        .unwrap();
    let (deg, mm) = error(&model, &found.candidates[0].pose);
    assert!(deg < 0.5 && mm < 0.5, "{deg:.3} deg {mm:.3} mm: {found:?}");
    assert!(found.poses_scored > 100_000, "{}", found.poses_scored);
    // Candidates are distinct and sorted by cost.
    for w in found.candidates.windows(2) {
        assert!(w[0].cost <= w[1].cost);
        assert!(apart(
            &w[0].pose,
            &w[1].pose,
            model.centroid_ct(),
            DISTINCT_DEG,
            DISTINCT_MM
        ));
    }
}

#[test]
fn a_click_in_each_view_finds_the_pose_within_its_ball() {
    let model = bone();
    let cams = cameras();
    let centre = truth().apply(model.centroid_ct());
    // The clicks 6 px off the projected centroid.
    let clicks = Clicks {
        per_view: cams
            .iter()
            .map(|c| vec![c.project(centre).unwrap() + DVec2::new(6.0, -4.0)])
            .collect(),
    };
    let found = search(&clicks).unwrap().unwrap();
    let (deg, mm) = error(&model, &found.candidates[0].pose);
    assert!(deg < 0.5 && mm < 0.5, "{deg:.3} deg {mm:.3} mm: {found:?}");
    // Two clicks per view along the long axis.
    let axis = truth().apply_vector(model.principal_axes().unwrap().axes[0]);
    let ends = [centre - 20.0 * axis, centre + 25.0 * axis];
    let clicks = Clicks {
        per_view: cams
            .iter()
            .map(|c| ends.iter().map(|e| c.project(*e).unwrap()).collect())
            .collect(),
    };
    let found = search(&clicks).unwrap().unwrap();
    let (deg, mm) = error(&model, &found.candidates[0].pose);
    assert!(deg < 0.5 && mm < 0.5, "{deg:.3} deg {mm:.3} mm: {found:?}");
}

#[test]
fn clicks_that_do_not_pair_up_are_refused() {
    let one = |uv: [f64; 2]| vec![DVec2::from(uv)];
    for per_view in [
        vec![one([100.0, 100.0]), vec![]],
        vec![one([100.0, 100.0]), vec![DVec2::ZERO; 3]],
    ] {
        let err = search(&Clicks { per_view }).unwrap_err().to_string();
        assert!(err.contains("clicks per view"), "{err}");
    }
    // Rays through opposite corners of the two images do not meet.
    let per_view = vec![one([0.0, 0.0]), one([255.0, 255.0])];
    let err = search(&Clicks { per_view }).unwrap_err().to_string();
    assert!(
        err.contains("apart") || err.contains("do not meet"),
        "{err}"
    );
}

#[test]
fn a_raised_cancel_ends_the_search_without_a_result() {
    let model = bone();
    let cams = cameras();
    let images = both_xrays(&model, &truth(), &cams);
    let views = simultaneous_views(cams.iter(), &images);
    let cancel = AtomicBool::new(true);
    let found = find_pose(
        &model,
        &CpuRenderer::new(),
        &views,
        &two_levels(),
        &quick(),
        &Clicks::default(),
        Some(&cancel),
        &mut |_, _| {},
    )
    .unwrap();
    assert!(found.is_none());
}

#[test]
fn the_search_level_leaves_about_64_px() {
    assert_eq!(search_level(1024, 1024, 48), 4);
    assert_eq!(search_level(1760, 1760, 48), 5);
    assert_eq!(search_level(256, 256, 48), 2);
    assert_eq!(search_level(40, 40, 48), 0);
    // Finer on request, never coarser than the frames are loaded for.
    assert_eq!(search_level(1760, 1760, 110), 4);
    assert_eq!(search_level(1760, 1760, 8), 5);
}
