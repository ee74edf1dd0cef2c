//! RSA input from 2D marker tracks made elsewhere (XMALab's 2D points export,
//! [`crate::io::xmalab_points`]): the markers are already paired between the views and
//! labelled over time, so only which marker is which layout bead remains to be found.
//!
//! Each marker seen in both views of a frame is triangulated (kept when its rays pass within
//! the stereo tolerance); in every frame each bone's layout is matched by rigidity
//! ([`match_layout`]) to the triangulated markers that may belong to it (those assigned to the
//! bone, or, for a bone without assigned markers, every unassigned one). Every match is a vote
//! for a (bead, marker) pair; the pairs with the most votes are kept, each bead and marker
//! used once, and that one assignment holds for the whole sequence. The beads' pixel tracks
//! are then the markers' ([`BeadTracks`]), fitted as detected beads are
//! ([`super::pose::fit_tracks`]).

use std::collections::BTreeMap;
use std::ops::Range;

use glam::DVec3;

use super::RsaError;
use super::correspond::{match_layout, triangulate};
use super::pose::{BeadTracks, BoneLayout, RsaSettings};
use crate::io::xmalab_points::MarkerTracks;
use crate::model::Camera;

/// Per bone, per bead: the name of the marker that is that bead, if any.
pub type BeadMarkers = Vec<Vec<Option<String>>>;

/// The bead tracks of `layouts` over the study frames `frames` from the marker table
/// `table` (row `f` = study frame `f`; frames past its end have no points), with the views'
/// exposure times `time_s` (one per frame of `frames`). `marker_bone` assigns markers to
/// bones (module notes); every marker and bone it names must exist. Also returns, per bone
/// and bead, the marker given to it.
pub fn tracks_from_markers(
    cams: [&Camera; 2],
    table: &MarkerTracks,
    frames: Range<usize>,
    time_s: Vec<[f64; 2]>,
    layouts: &[BoneLayout],
    marker_bone: &BTreeMap<String, String>,
    settings: &RsaSettings,
) -> Result<(BeadTracks, BeadMarkers), RsaError> {
    if table.cameras != 2 {
        return Err(RsaError::Setup(format!(
            "RSA needs the markers in 2 views; the points have {}",
            table.cameras
        )));
    }
    let mut assigned: Vec<Option<usize>> = vec![None; table.markers.len()];
    for (marker, bone) in marker_bone {
        let m = table.marker(marker).ok_or_else(|| {
            RsaError::Setup(format!(
                "marker {marker:?} is not in the 2D points (they have {})",
                table.markers.join(", ")
            ))
        })?;
        let b = layouts
            .iter()
            .position(|l| l.bone == *bone)
            .ok_or_else(|| {
                RsaError::Setup(format!(
                    "bone {bone:?} (for marker {marker:?}) is not among the bones solved"
                ))
            })?;
        assigned[m] = Some(b);
    }
    // The markers each bone may take.
    let candidates: Vec<Vec<usize>> = (0..layouts.len())
        .map(|b| {
            let own: Vec<usize> = (0..table.markers.len())
                .filter(|m| assigned[*m] == Some(b))
                .collect();
            if own.is_empty() {
                (0..table.markers.len())
                    .filter(|m| assigned[*m].is_none())
                    .collect()
            } else {
                own
            }
        })
        .collect();
    // votes[b][bead][marker]: frames in which the match put that marker on that bead.
    let mut votes: Vec<Vec<Vec<usize>>> = layouts
        .iter()
        .map(|l| vec![vec![0; table.markers.len()]; l.beads_ct.len()])
        .collect();
    for f in frames.clone() {
        let lab: Vec<Option<DVec3>> = (0..table.markers.len())
            .map(|m| {
                let (a, b) = (table.point(f, m, 0)?, table.point(f, m, 1)?);
                let (x, d) = triangulate(cams, a, b)?;
                (d <= settings.stereo_tolerance_mm).then_some(x)
            })
            .collect();
        for (b, layout) in layouts.iter().enumerate() {
            let (markers, points): (Vec<usize>, Vec<DVec3>) = candidates[b]
                .iter()
                .filter_map(|&m| lab[m].map(|x| (m, x)))
                .unzip();
            let Some(found) = match_layout(&layout.beads_ct, &points, settings.layout_tolerance_mm)
            else {
                continue;
            };
            for (bead, p) in found.assignment.iter().enumerate() {
                if let Some(p) = p {
                    votes[b][bead][markers[*p]] += 1;
                }
            }
        }
    }
    // The most voted pairs first, each bead and marker once.
    let mut pairs: Vec<(usize, usize, usize, usize)> = Vec::new();
    for (b, beads) in votes.iter().enumerate() {
        for (bead, markers) in beads.iter().enumerate() {
            for (m, &n) in markers.iter().enumerate() {
                if n > 0 {
                    pairs.push((n, b, bead, m));
                }
            }
        }
    }
    pairs.sort_by(|x, y| y.0.cmp(&x.0).then((x.1, x.2, x.3).cmp(&(y.1, y.2, y.3))));
    let mut bead_marker: Vec<Vec<Option<usize>>> = layouts
        .iter()
        .map(|l| vec![None; l.beads_ct.len()])
        .collect();
    let mut used = vec![false; table.markers.len()];
    for (_, b, bead, m) in pairs {
        if bead_marker[b][bead].is_none() && !used[m] {
            bead_marker[b][bead] = Some(m);
            used[m] = true;
        }
    }
    let pixels = bead_marker
        .iter()
        .map(|beads| {
            beads
                .iter()
                .map(|m| {
                    frames
                        .clone()
                        .map(|f| [0, 1].map(|c| m.and_then(|m| table.point(f, m, c))))
                        .collect()
                })
                .collect()
        })
        .collect();
    let names = bead_marker
        .iter()
        .map(|beads| {
            beads
                .iter()
                .map(|m| m.map(|m| table.markers[m].clone()))
                .collect()
        })
        .collect();
    Ok((BeadTracks { time_s, pixels }, names))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Pose;
    use crate::rsa::RsaStatus;
    use crate::rsa::pose::fit_tracks;
    use crate::rsa::pose::tests::{cams, layout};
    use glam::{DMat3, DVec2};

    /// Pose's four-bead radius and a three-bead ulna.
    fn layouts() -> Vec<BoneLayout> {
        vec![
            layout(),
            BoneLayout {
                bone: "ulna".into(),
                beads_ct: vec![
                    DVec3::new(40.0, 30.0, 0.0),
                    DVec3::new(60.0, 42.0, 5.0),
                    DVec3::new(48.0, 20.0, 18.0),
                ],
            },
        ]
    }

    fn pose(f: usize) -> Pose {
        Pose::new(
            DMat3::from_rotation_z(0.05 * f as f64) * DMat3::from_rotation_x(0.3),
            DVec3::new(2.0 * f as f64, -3.0, 4.0),
        )
        .unwrap()
    }

    /// Markers listed in a shuffled order (ulna first, radius reversed), 5 simultaneous
    /// frames, radius bead 1 hidden in view 0 of frame 2.
    fn table() -> (MarkerTracks, Vec<(usize, usize)>) {
        let cams = cams();
        let order = vec![(1, 2), (1, 0), (1, 1), (0, 3), (0, 2), (0, 1), (0, 0)];
        let points = (0..5)
            .map(|f| {
                order
                    .iter()
                    .map(|&(b, bead)| {
                        let x = pose(f).apply(layouts()[b].beads_ct[bead]);
                        (0..2)
                            .map(|c| {
                                let hidden = f == 2 && c == 0 && (b, bead) == (0, 1);
                                (!hidden).then(|| cams[c].project(x).unwrap())
                            })
                            .collect::<Vec<Option<DVec2>>>()
                    })
                    .collect()
            })
            .collect();
        let markers = (0..order.len()).map(|m| format!("m{m}")).collect();
        (
            MarkerTracks {
                markers,
                cameras: 2,
                points,
            },
            order,
        )
    }

    #[test]
    fn markers_are_matched_to_beads_and_fitted() {
        let cams = cams();
        let (table, order) = table();
        let settings = RsaSettings::default();
        let times = (0..5).map(|f| [f as f64 * 0.1; 2]).collect();
        let (tracks, names) = tracks_from_markers(
            [&cams[0], &cams[1]],
            &table,
            0..5,
            times,
            &layouts(),
            &BTreeMap::new(),
            &settings,
        )
        .unwrap();
        for (m, &(b, bead)) in order.iter().enumerate() {
            assert_eq!(names[b][bead].as_deref(), Some(format!("m{m}").as_str()));
        }
        let out = fit_tracks([&cams[0], &cams[1]], &tracks, &layouts(), &settings);
        assert_eq!(out.len(), 10);
        for r in &out {
            let truth = pose(r.frame);
            assert!(r.pose.unwrap().rotation_angle_to_deg(&truth) < 1e-6);
            if r.frame == 2 && r.bone == "radius" {
                assert_eq!((r.beads, r.status), (3, RsaStatus::MissingBeads));
                let reason = r.reason.as_deref().unwrap();
                assert!(reason.contains("1 seen in one view only"), "{reason}");
            } else {
                assert_eq!(r.status, RsaStatus::Ok, "{r:?}");
            }
        }
    }

    #[test]
    fn an_assignment_limits_the_candidates_and_unknown_names_are_refused() {
        let cams = cams();
        let (table, _) = table();
        let settings = RsaSettings::default();
        // The three ulna markers given to the radius: its four-bead layout cannot match them.
        let wrong: BTreeMap<String, String> = ["m0", "m1", "m2"]
            .iter()
            .map(|m| (m.to_string(), "radius".to_string()))
            .collect();
        let times: Vec<[f64; 2]> = (0..5).map(|f| [f as f64 * 0.1; 2]).collect();
        let (tracks, names) = tracks_from_markers(
            [&cams[0], &cams[1]],
            &table,
            0..5,
            times.clone(),
            &layouts(),
            &wrong,
            &settings,
        )
        .unwrap();
        assert!(names[0].iter().all(Option::is_none), "{names:?}");
        let out = fit_tracks([&cams[0], &cams[1]], &tracks, &layouts(), &settings);
        let radius = out.iter().find(|r| r.bone == "radius").unwrap();
        assert_eq!(radius.status, RsaStatus::Failed);
        assert!(
            radius.reason.as_deref().unwrap().contains("0 of 4 beads"),
            "{radius:?}"
        );
        let unknown: BTreeMap<String, String> = [("tip".to_string(), "radius".to_string())].into();
        let err = tracks_from_markers(
            [&cams[0], &cams[1]],
            &table,
            0..5,
            times,
            &layouts(),
            &unknown,
            &settings,
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("\"tip\"") && err.contains("m0"), "{err}");
    }
}
