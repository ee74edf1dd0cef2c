//! RSA poses of whole sequences: beads identified per frame (stereo match of the CT layout,
//! else projection of the previous frame's pose), each view's bead pixels brought to the first
//! view's exposure time, triangulated, and Horn's method from CT to lab per bone and frame,
//! with its fiducial registration error and a status.
//!
//! Why the time step: a biplane C-arm that fires its views one after the other (the reference's
//! LAT 40 ms after AP) sees a moving bead at two places, so its two rays do not meet. Each
//! bead's pixel track in a later view is interpolated (quadratic, through the three nearest
//! frames in which it was seen) to the first view's exposure time before triangulation.

use glam::{DVec2, DVec3};

use super::correspond::{assign_by_projection, match_layout, stereo_candidates, triangulate};
use super::detect::BeadDetection;
use super::horn::horn_fit;
use crate::model::{Camera, Pose};

/// The beads of one bone in its CT frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BoneLayout {
    /// Bone name (as in the study).
    pub bone: String,
    /// Bead centres in the CT frame (mm).
    pub beads_ct: Vec<DVec3>,
}

/// What one frame of a biplane sequence shows.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameObservation {
    /// Exposure time of each view (s, study clock).
    pub time_s: [f64; 2],
    /// Detections in each view.
    pub detections: [Vec<BeadDetection>; 2],
}

/// Tolerances of the RSA solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RsaSettings {
    /// Rays of one bead in the two views must pass within this (mm) to be paired before the
    /// time alignment (generous: a moving bead seen 40 ms apart does not triangulate exactly).
    pub stereo_tolerance_mm: f64,
    /// Distances between triangulated beads must equal the CT layout's within this (mm).
    pub layout_tolerance_mm: f64,
    /// A bead predicted from the previous frame takes a detection within this (px).
    pub gate_px: f64,
    /// After time alignment, a bead whose rays miss by more (mm) is dropped as a mismatch.
    pub max_ray_distance_mm: f64,
    /// Frames whose FRE exceeds this (mm) are flagged.
    pub fre_limit_mm: f64,
}

impl Default for RsaSettings {
    /// 3 mm, 2 mm, 8 px, 1 mm, 0.3 mm.
    fn default() -> Self {
        Self {
            stereo_tolerance_mm: 3.0,
            layout_tolerance_mm: 2.0,
            gate_px: 8.0,
            max_ray_distance_mm: 1.0,
            fre_limit_mm: 0.3,
        }
    }
}

/// How trustworthy one RSA pose is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RsaStatus {
    /// Every bead of the layout found, FRE within the limit.
    Ok,
    /// At least three but not all beads found.
    MissingBeads,
    /// The FRE exceeds the limit.
    HighFre,
    /// Fewer than three beads (or collinear ones): no pose.
    Failed,
}

impl RsaStatus {
    /// The name written in the pose CSV's `status` column.
    pub fn as_str(self) -> &'static str {
        match self {
            RsaStatus::Ok => "ok",
            RsaStatus::MissingBeads => "missing_beads",
            RsaStatus::HighFre => "high_fre",
            RsaStatus::Failed => "failed",
        }
    }
}

/// The RSA result of one bone in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RsaPose {
    /// 0-based frame index.
    pub frame: usize,
    /// Time the pose holds for: the first view's exposure time (s).
    pub time_s: f64,
    /// Bone name.
    pub bone: String,
    /// CT -> lab pose (mm); `None` when [`RsaStatus::Failed`].
    pub pose: Option<Pose>,
    /// Fiducial registration error (RMS, mm); NaN without a pose.
    pub fre_mm: f64,
    /// Beads used.
    pub beads: usize,
    /// Beads in the layout.
    pub expected: usize,
    /// Largest ray distance of the beads used (mm, after time alignment); NaN without beads.
    pub max_ray_distance_mm: f64,
    /// Triangulated lab position (mm) of each layout bead, `None` where not found.
    pub beads_lab: Vec<Option<DVec3>>,
    /// Verdict.
    pub status: RsaStatus,
    /// Why the status is not [`RsaStatus::Ok`] (beads found and lost, or the FRE).
    pub reason: Option<String>,
}

/// Per bone, per bead, per frame, per view: the index of the detection that is that bead.
type Identities = Vec<Vec<Vec<[Option<usize>; 2]>>>;

/// Every layout bead's pixel in both views, frame by frame, and the views' exposure times:
/// what the fit needs, however the beads were found (detected and identified here, or tracked
/// and labelled elsewhere, [`super::points`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BeadTracks {
    /// Exposure time (s, study clock) of view 0 and view 1, per frame.
    pub time_s: Vec<[f64; 2]>,
    /// Per bone (in the order of the layouts), per bead, per frame: its pixel (pixel centres
    /// at integers, u right, v down) in view 0 and view 1, `None` where it was not seen.
    pub pixels: Vec<Vec<Vec<[Option<DVec2>; 2]>>>,
}

/// RSA of every bone of `layouts` in every frame of `frames`, seen by `cams` (view 0 and 1):
/// the beads identified ([`identify_tracks`]), then fitted ([`fit_tracks`]). Results are
/// ordered by frame, then bone as in `layouts`.
pub fn solve_rsa(
    cams: [&Camera; 2],
    frames: &[FrameObservation],
    layouts: &[BoneLayout],
    settings: &RsaSettings,
) -> Vec<RsaPose> {
    let tracks = identify_tracks(cams, frames, layouts, settings);
    fit_tracks(cams, &tracks, layouts, settings)
}

/// Which detection of `frames` is which layout bead (module notes), as pixel tracks.
pub fn identify_tracks(
    cams: [&Camera; 2],
    frames: &[FrameObservation],
    layouts: &[BoneLayout],
    settings: &RsaSettings,
) -> BeadTracks {
    let ids = identify(cams, frames, layouts, settings);
    let pixels = ids
        .iter()
        .map(|bone| {
            bone.iter()
                .map(|bead| {
                    bead.iter()
                        .zip(frames)
                        .map(|(pair, frame)| {
                            [0, 1].map(|v| {
                                let d = pair[v]?;
                                frame.detections[v].get(d).map(|d| d.centre)
                            })
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    BeadTracks {
        time_s: frames.iter().map(|f| f.time_s).collect(),
        pixels,
    }
}

/// Per frame of `tracks` and bone of `layouts`: each bead's pixels brought to view 0's
/// exposure time, triangulated with `cams`, and Horn's fit CT -> lab over the beads whose rays
/// meet within the limit, with its FRE, status and (when not [`RsaStatus::Ok`]) the reason.
/// Results are ordered by frame, then bone as in `layouts`.
pub fn fit_tracks(
    cams: [&Camera; 2],
    tracks: &BeadTracks,
    layouts: &[BoneLayout],
    settings: &RsaSettings,
) -> Vec<RsaPose> {
    let mut out = Vec::new();
    for (f, time_s) in tracks.time_s.iter().enumerate() {
        for (b, layout) in layouts.iter().enumerate() {
            let bone_tracks = tracks.pixels.get(b).map_or(&[][..], Vec::as_slice);
            let mut beads_lab = vec![None; layout.beads_ct.len()];
            let mut worst_ray = f64::NAN;
            // Beads seen in one view only, in neither, and whose rays missed each other.
            let mut lost = [0usize; 3];
            for (bead, slot) in beads_lab.iter_mut().enumerate() {
                let track = bone_tracks.get(bead).map_or(&[][..], Vec::as_slice);
                let px = [0, 1].map(|v| aligned_pixel(&tracks.time_s, track, f, v, time_s[0]));
                let (a, c) = match px {
                    [Some(a), Some(c)] => (a, c),
                    [None, None] => {
                        lost[1] += 1;
                        continue;
                    }
                    _ => {
                        lost[0] += 1;
                        continue;
                    }
                };
                match triangulate(cams, a, c) {
                    Some((x, d)) if d <= settings.max_ray_distance_mm => {
                        *slot = Some(x);
                        worst_ray = if worst_ray.is_nan() {
                            d
                        } else {
                            worst_ray.max(d)
                        };
                    }
                    _ => lost[2] += 1,
                }
            }
            let found = beads_lab.iter().flatten().count();
            let found = format!(
                "{found} of {} beads triangulated{}",
                layout.beads_ct.len(),
                lost_text(lost, settings.max_ray_distance_mm)
            );
            out.push(fit_bone(
                (f, time_s[0]),
                layout,
                beads_lab,
                worst_ray,
                &found,
                settings,
            ));
        }
    }
    out
}

/// Horn's fit CT -> lab of `layout` over the beads with a lab position in `beads_lab`, in
/// frame `frame.0` at time `frame.1` (s), with its FRE and status; `found` says how many
/// beads were found (and why others were not) for the reason, `max_ray_mm` is the largest ray
/// distance of the beads (NaN without rays). Shared by [`fit_tracks`] and the fit of 3D
/// marker points ([`super::points::fit_lab_tracks`]).
pub(crate) fn fit_bone(
    frame: (usize, f64),
    layout: &BoneLayout,
    beads_lab: Vec<Option<DVec3>>,
    max_ray_mm: f64,
    found: &str,
    settings: &RsaSettings,
) -> RsaPose {
    let (from, to): (Vec<DVec3>, Vec<DVec3>) = layout
        .beads_ct
        .iter()
        .zip(&beads_lab)
        .filter_map(|(c, l)| l.map(|l| (*c, l)))
        .unzip();
    let fit = horn_fit(&from, &to);
    let (status, reason) = match &fit {
        Err(_) if from.len() < 3 => (RsaStatus::Failed, Some(format!("{found}, 3 needed"))),
        Err(e) => (RsaStatus::Failed, Some(format!("{found}: {e}"))),
        Ok(fit) if fit.fre_mm > settings.fre_limit_mm => (
            RsaStatus::HighFre,
            Some(format!(
                "FRE {:.3} mm above {} mm",
                fit.fre_mm, settings.fre_limit_mm
            )),
        ),
        Ok(_) if from.len() < layout.beads_ct.len() => {
            (RsaStatus::MissingBeads, Some(found.to_string()))
        }
        Ok(_) => (RsaStatus::Ok, None),
    };
    let fit = fit.ok();
    RsaPose {
        frame: frame.0,
        time_s: frame.1,
        bone: layout.bone.clone(),
        pose: fit.as_ref().map(|f| f.pose),
        fre_mm: fit.as_ref().map_or(f64::NAN, |f| f.fre_mm),
        beads: from.len(),
        expected: layout.beads_ct.len(),
        max_ray_distance_mm: max_ray_mm,
        beads_lab,
        status,
        reason,
    }
}

/// `" (1 seen in one view only, 2 in neither, ...)"` for the counts of [`fit_tracks`], or
/// nothing when none was lost.
fn lost_text(lost: [usize; 3], max_ray_mm: f64) -> String {
    let parts: Vec<String> = [
        (lost[0], "seen in one view only".to_string()),
        (lost[1], "seen in neither view".to_string()),
        (lost[2], format!("rays more than {max_ray_mm} mm apart")),
    ]
    .into_iter()
    .filter(|(n, _)| *n > 0)
    .map(|(n, what)| format!("{n} {what}"))
    .collect();
    if parts.is_empty() {
        String::new()
    } else {
        format!(" ({})", parts.join(", "))
    }
}

/// Which detection is which bead, frame by frame. With a pose from the previous frame(s), the
/// layout is projected (constant-velocity prediction) into each view and each bead takes the
/// nearest detection, kept when its two rays pass within the stereo tolerance; with fewer than
/// three beads kept that way, or in the first frame, the layout is matched to the stereo
/// candidates by rigidity instead. A frame identified by rigidity alone, or not at all, is
/// then tracked again backwards, from the pose of the frame(s) after it, and takes that
/// identity when it keeps at least as many beads: rigidity alone is the weaker evidence (three beads in the
/// field can fit a ghost pair of rays: the small demo's ulna in frame 0 was 5.5 deg / 7.3 mm
/// off with an FRE of 0.09 mm), and it is what the first frame of a sequence rests on.
fn identify(
    cams: [&Camera; 2],
    frames: &[FrameObservation],
    layouts: &[BoneLayout],
    settings: &RsaSettings,
) -> Identities {
    let mut ids: Identities = layouts
        .iter()
        .map(|l| vec![vec![[None; 2]; frames.len()]; l.beads_ct.len()])
        .collect();
    // Per bone and frame, the pose its identified beads gave and how they were identified.
    let mut found: Vec<Vec<Option<(Pose, Identified)>>> =
        vec![vec![None; frames.len()]; layouts.len()];
    for (f, frame) in frames.iter().enumerate() {
        let mut stereo = None;
        for (b, layout) in layouts.iter().enumerate() {
            let tracked = predict(&found[b], f, Pass::Forward)
                .and_then(|pose| track(cams, frame, layout, &pose, settings))
                .map(|t| (t, Identified::Tracked));
            let got = tracked.or_else(|| {
                let stereo = stereo.get_or_insert_with(|| {
                    stereo_candidates(
                        cams,
                        [&frame.detections[0], &frame.detections[1]],
                        settings.stereo_tolerance_mm,
                    )
                });
                let points: Vec<DVec3> = stereo.iter().map(|s| s.lab).collect();
                let m = match_layout(&layout.beads_ct, &points, settings.layout_tolerance_mm)?;
                let pairs = m
                    .assignment
                    .iter()
                    .map(|a| a.map(|a| stereo[a].detections))
                    .collect();
                Some(((pairs, m.fit.pose), Identified::Rigidity))
            });
            if let Some(((pairs, pose), how)) = got {
                set_pairs(&mut ids[b], f, pairs);
                found[b][f] = Some((pose, how));
            }
        }
    }
    for f in (0..frames.len()).rev() {
        for (b, layout) in layouts.iter().enumerate() {
            if matches!(found[b][f], Some((_, Identified::Tracked))) {
                continue;
            }
            let Some((pairs, pose)) = predict(&found[b], f, Pass::Backward)
                .and_then(|pose| track(cams, &frames[f], layout, &pose, settings))
            else {
                continue;
            };
            let kept = ids[b].iter().filter(|bead| bead[f][0].is_some()).count();
            if pairs.iter().flatten().count() >= kept {
                set_pairs(&mut ids[b], f, pairs);
                found[b][f] = Some((pose, Identified::Tracked));
            }
        }
    }
    ids
}

/// How a bone's beads in one frame were identified.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Identified {
    /// From the pose predicted by a neighbouring frame.
    Tracked,
    /// By matching the layout's rigid shape to the stereo candidates.
    Rigidity,
}

/// The direction in which [`identify`] goes through the frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pass {
    Forward,
    Backward,
}

/// Each bead's detection pair in frame `f` (`None`: not identified there).
fn set_pairs(bone: &mut [Vec<[Option<usize>; 2]>], f: usize, pairs: Vec<Option<[usize; 2]>>) {
    for (bead, pair) in bone.iter_mut().zip(pairs) {
        bead[f] = pair.map_or([None; 2], |p: [usize; 2]| p.map(Some));
    }
}

/// The pose expected in frame `f` from the bone's identified poses in the frames before it
/// (forward) or after it (backward): constant velocity from the two nearest when they are
/// the two frames next to `f`, else the nearest one.
fn predict(found: &[Option<(Pose, Identified)>], f: usize, pass: Pass) -> Option<Pose> {
    let pose = |g: Option<usize>| g.and_then(|g| found.get(g)?.map(|(p, _)| p));
    let (step1, step2) = match pass {
        Pass::Forward => (f.checked_sub(1), f.checked_sub(2)),
        Pass::Backward => (Some(f + 1), Some(f + 2)),
    };
    if let (Some(p1), Some(p2)) = (pose(step1), pose(step2)) {
        return Some(p1.then_after(&p2.inverse()).then_after(&p1));
    }
    let nearest = match pass {
        Pass::Forward => found[..f].iter().rev().flatten().next(),
        Pass::Backward => found.get(f + 1..)?.iter().flatten().next(),
    };
    nearest.map(|(p, _)| *p)
}

/// Per layout bead, the detection pair in `frame` nearest to the projection of `pose`, for the
/// beads whose two rays then pass within the stereo tolerance, and the rigid fit to their
/// triangulated points; `None` with fewer than three such beads.
fn track(
    cams: [&Camera; 2],
    frame: &FrameObservation,
    layout: &BoneLayout,
    pose: &Pose,
    settings: &RsaSettings,
) -> Option<(Vec<Option<[usize; 2]>>, Pose)> {
    let predicted: Vec<DVec3> = layout.beads_ct.iter().map(|c| pose.apply(*c)).collect();
    let got = [0, 1]
        .map(|v| assign_by_projection(cams[v], &frame.detections[v], &predicted, settings.gate_px));
    let mut from = Vec::new();
    let mut to = Vec::new();
    let pairs: Vec<Option<[usize; 2]>> = (0..predicted.len())
        .map(|bead| {
            let (a, b) = (got[0][bead]?, got[1][bead]?);
            let (x, d) = triangulate(
                cams,
                frame.detections[0][a].centre,
                frame.detections[1][b].centre,
            )?;
            (d <= settings.stereo_tolerance_mm).then(|| {
                from.push(layout.beads_ct[bead]);
                to.push(x);
                [a, b]
            })
        })
        .collect();
    let fit = horn_fit(&from, &to).ok()?;
    Some((pairs, fit.pose))
}

/// The pixel of one bead in view `v` at time `t` (s): its pixel in frame `f` when that view
/// was exposed at `t`, else the quadratic (or, with two, linear) interpolation in time through
/// the nearest frames (at most two frames away) in which the bead was seen. `times` holds each
/// frame's exposure times, `track` the bead's pixels per frame.
fn aligned_pixel(
    times: &[[f64; 2]],
    track: &[[Option<DVec2>; 2]],
    f: usize,
    v: usize,
    t: f64,
) -> Option<DVec2> {
    let sample = |g: usize| -> Option<(f64, DVec2)> {
        let p = track.get(g)?[v]?;
        Some((times.get(g)?[v], p))
    };
    if (times.get(f)?[v] - t).abs() < 1e-9 {
        return sample(f).map(|(_, p)| p);
    }
    let mut near: Vec<(f64, DVec2)> = (f.saturating_sub(2)..=f + 2).filter_map(sample).collect();
    near.sort_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()));
    near.truncate(3);
    if near.len() < 2 {
        return None;
    }
    // Lagrange interpolation through the samples.
    let mut p = DVec2::ZERO;
    for (i, (ti, pi)) in near.iter().enumerate() {
        let mut w = 1.0;
        for (j, (tj, _)) in near.iter().enumerate() {
            if i != j {
                w *= (t - tj) / (ti - tj);
            }
        }
        p += w * *pi;
    }
    p.is_finite().then_some(p)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use glam::DMat3;

    /// Two 1024 px cameras at right angles, 900 mm from the origin (shared with
    /// [`crate::rsa::points`]'s tests).
    pub(crate) fn cams() -> [Camera; 2] {
        let k = DMat3::from_cols(
            DVec3::new(3000.0, 0.0, 0.0),
            DVec3::new(0.0, 3000.0, 0.0),
            DVec3::new(512.0, 512.0, 1.0),
        );
        [
            Camera::new(k, DMat3::IDENTITY, DVec3::new(0.0, 0.0, 900.0), 1024, 1024).unwrap(),
            Camera::new(
                k,
                DMat3::from_rotation_y(std::f64::consts::FRAC_PI_2),
                DVec3::new(0.0, 0.0, 900.0),
                1024,
                1024,
            )
            .unwrap(),
        ]
    }

    pub(crate) fn layout() -> BoneLayout {
        BoneLayout {
            bone: "radius".into(),
            beads_ct: vec![
                DVec3::new(10.0, 0.0, 0.0),
                DVec3::new(-30.0, 8.0, 2.0),
                DVec3::new(0.0, 25.0, -6.0),
                DVec3::new(12.0, -9.0, 20.0),
            ],
        }
    }

    /// The bone at time `t` (s): turning at 30 deg/s about lab z and sliding along x.
    fn pose_at(t: f64) -> Pose {
        let r = DMat3::from_rotation_z((30.0 * t).to_radians()) * DMat3::from_rotation_x(0.3);
        Pose::new(r, DVec3::new(5.0 + 20.0 * t, -3.0, 4.0)).unwrap()
    }

    /// Exact detections of the layout at each view's exposure time (view 1 is `delay` s
    /// later), with bead `hide` hidden in view 1 of frame 2.
    fn observe(delay: f64, hide: Option<usize>) -> Vec<FrameObservation> {
        let cams = cams();
        (0..6)
            .map(|f| {
                let t0 = f as f64 / 12.5;
                let time_s = [t0, t0 + delay];
                let detections = [0, 1].map(|v| {
                    let pose = pose_at(time_s[v]);
                    layout()
                        .beads_ct
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| !(v == 1 && f == 2 && hide == Some(*i)))
                        .map(|(_, c)| BeadDetection {
                            centre: cams[v].project(pose.apply(*c)).unwrap(),
                            contrast: 1.0,
                            snr: 40.0,
                            roundness: 1.0,
                            confidence: 1.0,
                        })
                        .collect()
                });
                FrameObservation { time_s, detections }
            })
            .collect()
    }

    #[test]
    fn simultaneous_views_give_exact_poses() {
        let cams = cams();
        let frames = observe(0.0, Some(3));
        let out = solve_rsa(
            [&cams[0], &cams[1]],
            &frames,
            &[layout()],
            &RsaSettings::default(),
        );
        assert_eq!(out.len(), 6);
        for r in &out {
            let truth = pose_at(r.time_s);
            let pose = r.pose.unwrap();
            assert!(
                pose.rotation_angle_to_deg(&truth) < 1e-6,
                "frame {}",
                r.frame
            );
            assert!(r.fre_mm < 1e-6);
            if r.frame == 2 {
                assert_eq!((r.beads, r.status), (3, RsaStatus::MissingBeads));
            } else {
                assert_eq!((r.beads, r.status), (4, RsaStatus::Ok));
            }
        }
    }

    #[test]
    fn a_delayed_view_is_aligned_in_time() {
        let cams = cams();
        let frames = observe(0.04, None);
        let settings = RsaSettings::default();
        let out = solve_rsa([&cams[0], &cams[1]], &frames, &[layout()], &settings);
        // Without alignment the rays of a bead 30 mm from the axis miss by ~0.6 mm.
        let unaligned: Vec<f64> = (0..4)
            .map(|i| {
                let f = &frames[3];
                triangulate(
                    [&cams[0], &cams[1]],
                    f.detections[0][i].centre,
                    f.detections[1][i].centre,
                )
                .unwrap()
                .1
            })
            .collect();
        let worst_unaligned = unaligned.iter().copied().fold(0.0, f64::max);
        println!("ray distance without alignment: {worst_unaligned:.3} mm");
        assert!(worst_unaligned > 0.3);
        for r in &out {
            let truth = pose_at(r.time_s);
            let pose = r.pose.unwrap();
            let centroid = layout().beads_ct.iter().sum::<DVec3>() / 4.0;
            let err = (pose.apply(centroid) - truth.apply(centroid)).length();
            println!(
                "frame {}: rays {:.4} mm, FRE {:.4} mm, centroid error {err:.4} mm",
                r.frame, r.max_ray_distance_mm, r.fre_mm
            );
            assert_eq!(r.status, RsaStatus::Ok);
            assert!(r.max_ray_distance_mm < 0.05 && err < 0.05);
        }
    }

    #[test]
    fn the_prediction_extrapolates_both_ways_from_the_two_nearest_frames() {
        // A screw motion about lab z: the same rigid step from each frame to the next.
        let at = |f: usize| {
            let turn = DMat3::from_rotation_z(0.05 * f as f64);
            let t = turn * DVec3::new(5.0, -3.0, 4.0) + DVec3::new(0.0, 0.0, 2.0 * f as f64);
            Pose::new(turn * DMat3::from_rotation_x(0.3), t).unwrap()
        };
        let mut found: Vec<Option<(Pose, Identified)>> = vec![None; 6];
        for f in [1, 2, 4, 5] {
            found[f] = Some((at(f), Identified::Tracked));
        }
        // Frame 3 from 1 and 2 forwards, from 4 and 5 backwards: constant velocity in the
        // pose, exact for this steady screw motion.
        for pass in [Pass::Forward, Pass::Backward] {
            let p = predict(&found, 3, pass).unwrap();
            assert!(p.rotation_angle_to_deg(&at(3)) < 1e-9, "{pass:?}");
            assert!((p.apply(DVec3::ZERO) - at(3).apply(DVec3::ZERO)).length() < 1e-9);
        }
        // Frame 0 backwards from 1 and 2; forwards it has nothing before it.
        assert!(
            predict(&found, 0, Pass::Backward)
                .unwrap()
                .rotation_angle_to_deg(&at(0))
                < 1e-9
        );
        assert!(predict(&found, 0, Pass::Forward).is_none());
        // With one neighbour missing, the nearest pose is taken as it is.
        found[2] = None;
        assert_eq!(predict(&found, 3, Pass::Forward).unwrap(), at(1));
        assert_eq!(predict(&found, 5, Pass::Backward), None);
    }
}
