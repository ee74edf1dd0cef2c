//! RSA input from marker tracks made elsewhere: XMALab's 2D points export
//! ([`crate::io::xmalab_points`]) or its 3D points export ([`crate::io::xmalab_points3d`]).
//! The markers are already paired between the views and labelled over time, so only which
//! marker is which layout bead remains to be found.
//!
//! Each marker has a lab position per frame: from 2D points, triangulated where it is seen
//! in both views (kept when its rays pass within the stereo tolerance); from 3D points, the
//! position XMALab wrote. In every frame each bone's layout is matched by rigidity
//! ([`match_layout`]) to the markers with a position that may belong to it (those assigned to
//! the bone, or, for a bone without assigned markers, every unassigned one). Every match is a
//! vote for a (bead, marker) pair; the pairs with the most votes are kept, each bead and
//! marker used once, and that one assignment holds for the whole sequence
//! ([`assign_beads`]). From 2D points, the beads' pixel tracks are then the markers'
//! ([`BeadTracks`]), fitted as detected beads are ([`super::pose::fit_tracks`]); from 3D
//! points, the beads' lab positions are the markers' ([`LabTracks`]), fitted by Horn's method
//! directly ([`fit_lab_tracks`], the same per-bone fit without the triangulation).

use std::collections::BTreeMap;
use std::ops::Range;

use glam::DVec3;

use super::RsaError;
use super::correspond::{match_layout, triangulate};
use super::pose::{BeadTracks, BoneLayout, RsaPose, RsaSettings, fit_bone};
use crate::io::xmalab_points::MarkerTracks;
use crate::io::xmalab_points3d::MarkerPoints3d;
use crate::model::Camera;

/// Per bone, per bead: the name of the marker that is that bead, if any.
pub type BeadMarkers = Vec<Vec<Option<String>>>;

/// Per bone, per bead: the index of the marker that is that bead, if any.
type BeadIndices = Vec<Vec<Option<usize>>>;

/// Which marker of `names` is each bead of each layout (module notes), over the study frames
/// `frames`; `lab(f)` gives every marker's lab position in frame `f` (`None` where it has
/// none). `marker_bone` assigns markers to bones; every marker and bone it names must exist
/// (`what` names the input for the error).
pub fn assign_beads(
    names: &[String],
    frames: Range<usize>,
    mut lab: impl FnMut(usize) -> Vec<Option<DVec3>>,
    layouts: &[BoneLayout],
    marker_bone: &BTreeMap<String, String>,
    what: &str,
    settings: &RsaSettings,
) -> Result<BeadIndices, RsaError> {
    let mut assigned: Vec<Option<usize>> = vec![None; names.len()];
    for (marker, bone) in marker_bone {
        let m = names.iter().position(|n| n == marker).ok_or_else(|| {
            RsaError::Setup(format!(
                "marker {marker:?} is not in the {what} (they have {})",
                names.join(", ")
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
            let own: Vec<usize> = (0..names.len())
                .filter(|m| assigned[*m] == Some(b))
                .collect();
            if own.is_empty() {
                (0..names.len())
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
        .map(|l| vec![vec![0; names.len()]; l.beads_ct.len()])
        .collect();
    for f in frames {
        let lab = lab(f);
        for (b, layout) in layouts.iter().enumerate() {
            let (markers, points): (Vec<usize>, Vec<DVec3>) = candidates[b]
                .iter()
                .filter_map(|&m| lab.get(m).copied().flatten().map(|x| (m, x)))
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
    let mut bead_marker: BeadIndices = layouts
        .iter()
        .map(|l| vec![None; l.beads_ct.len()])
        .collect();
    let mut used = vec![false; names.len()];
    for (_, b, bead, m) in pairs {
        if bead_marker[b][bead].is_none() && !used[m] {
            bead_marker[b][bead] = Some(m);
            used[m] = true;
        }
    }
    Ok(bead_marker)
}

/// The names of the markers of `bead_marker`.
fn bead_names(bead_marker: &BeadIndices, names: &[String]) -> BeadMarkers {
    bead_marker
        .iter()
        .map(|beads| beads.iter().map(|m| m.map(|m| names[m].clone())).collect())
        .collect()
}

/// Per bone, per bead of `bead_marker`, per frame of `frames`: `track(marker, frame)`, the
/// bead's marker index being `None` for a bead without one.
fn bead_frames<T>(
    bead_marker: &BeadIndices,
    frames: Range<usize>,
    track: impl Fn(Option<usize>, usize) -> T,
) -> Vec<Vec<Vec<T>>> {
    bead_marker
        .iter()
        .map(|beads| {
            beads
                .iter()
                .map(|&m| frames.clone().map(|f| track(m, f)).collect())
                .collect()
        })
        .collect()
}

/// The bead tracks of `layouts` over the study frames `frames` from the 2D marker table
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
    let lab = |f: usize| -> Vec<Option<DVec3>> {
        (0..table.markers.len())
            .map(|m| {
                let (a, b) = (table.point(f, m, 0)?, table.point(f, m, 1)?);
                let (x, d) = triangulate(cams, a, b)?;
                (d <= settings.stereo_tolerance_mm).then_some(x)
            })
            .collect()
    };
    let bead_marker = assign_beads(
        &table.markers,
        frames.clone(),
        lab,
        layouts,
        marker_bone,
        "2D points",
        settings,
    )?;
    let pixels = bead_frames(&bead_marker, frames, |m, f| {
        [0, 1].map(|c| m.and_then(|m| table.point(f, m, c)))
    });
    let names = bead_names(&bead_marker, &table.markers);
    Ok((BeadTracks { time_s, pixels }, names))
}

/// Every layout bead's lab position frame by frame, and the times the poses hold for: what
/// [`fit_lab_tracks`] needs (from XMALab's 3D points).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LabTracks {
    /// Time (s, study clock) of each frame: view 0's exposure time.
    pub time_s: Vec<f64>,
    /// Per bone (in the order of the layouts), per bead, per frame: its lab position (mm),
    /// `None` where it has none.
    pub lab: Vec<Vec<Vec<Option<DVec3>>>>,
    /// Per bone, per bead: whether a marker is that bead.
    pub has_marker: Vec<Vec<bool>>,
}

/// The beads' lab tracks of `layouts` over the study frames `frames` from the 3D marker
/// table `table` (frames without a row have no points), with each frame's time `time_s` (one
/// per frame of `frames`). `marker_bone` assigns markers to bones as for 2D points
/// ([`tracks_from_markers`]). Also returns, per bone and bead, the marker given to it.
pub fn lab_tracks_from_markers(
    table: &MarkerPoints3d,
    frames: Range<usize>,
    time_s: Vec<f64>,
    layouts: &[BoneLayout],
    marker_bone: &BTreeMap<String, String>,
    settings: &RsaSettings,
) -> Result<(LabTracks, BeadMarkers), RsaError> {
    let bead_marker = assign_beads(
        &table.markers,
        frames.clone(),
        |f| {
            (0..table.markers.len())
                .map(|m| table.point(f, m))
                .collect()
        },
        layouts,
        marker_bone,
        "3D points",
        settings,
    )?;
    let lab = bead_frames(&bead_marker, frames, |m, f| {
        m.and_then(|m| table.point(f, m))
    });
    let has_marker = bead_marker
        .iter()
        .map(|beads| beads.iter().map(Option::is_some).collect())
        .collect();
    let names = bead_names(&bead_marker, &table.markers);
    Ok((
        LabTracks {
            time_s,
            lab,
            has_marker,
        },
        names,
    ))
}

/// Per frame of `tracks` and bone of `layouts`: Horn's fit CT -> lab over the beads with a
/// lab position, with its FRE, status and reason, as [`super::pose::fit_tracks`] fits
/// triangulated beads (no rays here: `max_ray_distance_mm` is NaN). Results are ordered by
/// frame, then bone as in `layouts`.
pub fn fit_lab_tracks(
    tracks: &LabTracks,
    layouts: &[BoneLayout],
    settings: &RsaSettings,
) -> Vec<RsaPose> {
    let mut out = Vec::new();
    for (f, &time_s) in tracks.time_s.iter().enumerate() {
        for (b, layout) in layouts.iter().enumerate() {
            let beads_lab: Vec<Option<DVec3>> = (0..layout.beads_ct.len())
                .map(|bead| *tracks.lab.get(b)?.get(bead)?.get(f)?)
                .collect();
            let marked = |bead: usize| {
                tracks
                    .has_marker
                    .get(b)
                    .and_then(|m| m.get(bead))
                    .copied()
                    .unwrap_or(false)
            };
            let missing = (0..beads_lab.len()).filter(|&i| beads_lab[i].is_none());
            let nan = missing.clone().filter(|&i| marked(i)).count();
            let unmarked = missing.filter(|&i| !marked(i)).count();
            let lost: Vec<String> = [(nan, "NaN or without a row"), (unmarked, "with no marker")]
                .into_iter()
                .filter(|(n, _)| *n > 0)
                .map(|(n, what)| format!("{n} {what}"))
                .collect();
            let found = format!(
                "{} of {} beads in the 3D points{}",
                beads_lab.iter().flatten().count(),
                layout.beads_ct.len(),
                if lost.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", lost.join(", "))
                }
            );
            out.push(fit_bone(
                (f, time_s),
                layout,
                beads_lab,
                f64::NAN,
                &found,
                settings,
            ));
        }
    }
    out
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

    /// The markers of [`table`] as 3D points (their true lab positions), starting at frame
    /// 1, radius bead 1 `NaN` in frame 2.
    fn table3d() -> MarkerPoints3d {
        let (_, order) = table();
        let points = (1..5)
            .map(|f| {
                order
                    .iter()
                    .map(|&(b, bead)| {
                        let hidden = f == 2 && (b, bead) == (0, 1);
                        (!hidden).then(|| pose(f).apply(layouts()[b].beads_ct[bead]))
                    })
                    .collect()
            })
            .collect();
        MarkerPoints3d {
            markers: (0..order.len()).map(|m| format!("m{m}")).collect(),
            first_frame: 1,
            filter_hz: None,
            points,
        }
    }

    #[test]
    fn markers_3d_are_matched_to_beads_and_fitted() {
        let (_, order) = table();
        let table = table3d();
        let settings = RsaSettings::default();
        let times = (0..5).map(|f| f as f64 * 0.1).collect();
        // One ulna marker assigned, the rest free: the radius takes the unassigned ones.
        let marker_bone: BTreeMap<String, String> = [("m0".to_string(), "ulna".to_string())].into();
        let (tracks, names) =
            lab_tracks_from_markers(&table, 0..5, times, &layouts(), &marker_bone, &settings)
                .unwrap();
        for (m, &(b, bead)) in order.iter().enumerate() {
            if b == 0 {
                assert_eq!(names[b][bead].as_deref(), Some(format!("m{m}").as_str()));
            }
        }
        // The ulna has only m0: one bead, never posed; the radius every frame with a row.
        assert_eq!(names[1].iter().flatten().count(), 0, "{names:?}");
        let out = fit_lab_tracks(&tracks, &layouts(), &settings);
        assert_eq!(out.len(), 10);
        for r in &out {
            let reason = r.reason.as_deref().unwrap_or("");
            if r.bone == "ulna" || r.frame == 0 {
                assert_eq!(r.status, RsaStatus::Failed, "{r:?}");
                assert!(reason.contains("3 needed"), "{reason}");
                continue;
            }
            assert!(r.pose.unwrap().rotation_angle_to_deg(&pose(r.frame)) < 1e-6);
            assert!(r.max_ray_distance_mm.is_nan());
            if r.frame == 2 {
                assert_eq!((r.beads, r.status), (3, RsaStatus::MissingBeads));
                assert!(
                    reason.contains("3 of 4 beads in the 3D points (1 NaN or without a row)"),
                    "{reason}"
                );
            } else {
                assert_eq!(r.status, RsaStatus::Ok, "{r:?}");
            }
        }
        // Without assignments both bones are found; a marker not in the points is refused.
        let times: Vec<f64> = (0..5).map(|f| f as f64 * 0.1).collect();
        let (tracks, names) = lab_tracks_from_markers(
            &table,
            0..5,
            times.clone(),
            &layouts(),
            &BTreeMap::new(),
            &settings,
        )
        .unwrap();
        for (m, &(b, bead)) in order.iter().enumerate() {
            assert_eq!(names[b][bead].as_deref(), Some(format!("m{m}").as_str()));
        }
        let ulna = fit_lab_tracks(&tracks, &layouts(), &settings);
        assert!(
            ulna.iter()
                .filter(|r| r.frame > 0)
                .all(|r| r.pose.is_some())
        );
        let unknown: BTreeMap<String, String> = [("tip".to_string(), "radius".to_string())].into();
        let err = lab_tracks_from_markers(&table, 0..5, times, &layouts(), &unknown, &settings)
            .unwrap_err()
            .to_string();
        assert!(err.contains("\"tip\" is not in the 3D points"), "{err}");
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
