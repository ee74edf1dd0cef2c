//! The implanted beads of the Autoscoper wrist trial, shared by `rsa_wrist.rs` and
//! `wrist_register.rs`: found in both radiographs of frames 0002 and 0099, triangulated,
//! grouped into per-bone clusters, told apart by which bone model they lie in at the radius
//! start pose, identified between the frames by rigidity, and each cluster's motion
//! 0002 -> 0099 by Horn's method (lab frame, mm).

use std::path::Path;

use biplane::io::pose_csv::read_pose_csv;
use biplane::model::{BoneData, Pose, Study, Volume};
use biplane::rsa::stereo_candidates;
use biplane::rsa::study::{bead_diameters_px, observe_frames, study_cameras};
use biplane::rsa::{FrameObservation, RigidFit, StereoPoint, horn_fit, match_layout};
use glam::DVec3;

/// The radius model's name in `wrist.cfg`.
pub const RADIUS: &str = "rad_dcm_cropped";

/// Rays of a bead in the two views must pass within this (mm) to pair them.
const MAX_RAY_MM: f64 = 0.5;
/// Beads of one bone lie within this (mm) of their neighbours (single-link clusters); the
/// bones' clusters lie centimetres apart.
const LINK_MM: f64 = 8.0;
/// How far (mm) from a bone model's surface the depth is searched.
pub const REACH_MM: f64 = 8.0;

/// The radius start pose of frame 0002 (`assets/wrist/radius_start.csv`).
pub fn radius_start() -> Pose {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/wrist/radius_start.csv"
    ));
    read_pose_csv(path)
        .expect("the start pose reads")
        .pose(RADIUS, 0)
        .expect("the start pose has the radius at frame 0")
        .pose
}

/// The CT volume of bone `name` of the trial.
pub fn bone_volume<'a>(study: &'a Study, name: &str) -> &'a Volume {
    study
        .bones
        .iter()
        .find_map(|b| match &b.data {
            BoneData::Volume(v) if b.name == name => Some(v),
            _ => None,
        })
        .expect("the trial has the bone's volume")
}

/// Signed distance (mm) from the CT point `x_ct` to the surface of the bone voxels of `v`
/// (non-zero: the models' soft tissue is zeroed): negative inside. Searched up to
/// [`REACH_MM`]; farther surfaces give `REACH_MM` (outside) or `-REACH_MM` (inside).
pub fn bone_depth_mm(v: &Volume, x_ct: DVec3) -> f64 {
    bone_surface(v, x_ct).0
}

/// [`bone_depth_mm`] and the nearest voxel centre across the surface (CT mm; `x_ct` itself
/// when none is within reach).
pub fn bone_surface(v: &Volume, x_ct: DVec3) -> (f64, DVec3) {
    let ijk = v.voxel_index(x_ct).round();
    let bone = |i: i64, j: i64, k: i64| -> bool {
        let within = [i, j, k]
            .iter()
            .zip(v.dims)
            .all(|(&x, n)| (0..n as i64).contains(&x));
        within && v.get(i as usize, j as usize, k as usize) > 0.0
    };
    let (ci, cj, ck) = (ijk.x as i64, ijk.y as i64, ijk.z as i64);
    let inside = bone(ci, cj, ck);
    let r = (REACH_MM / v.spacing).ceil();
    let (ri, rj, rk) = (r.x as i64, r.y as i64, r.z as i64);
    let (mut best, mut at) = (REACH_MM, x_ct);
    for k in ck - rk..=ck + rk {
        for j in cj - rj..=cj + rj {
            for i in ci - ri..=ci + ri {
                if bone(i, j, k) != inside {
                    let p = v.ct_point(DVec3::new(i as f64, j as f64, k as f64));
                    let d = (p - x_ct).length();
                    if d < best {
                        (best, at) = (d, p);
                    }
                }
            }
        }
    }
    (if inside { -best } else { best }, at)
}

/// The beads of one bone in both frames.
pub struct BeadSet {
    /// Per frame (0002, 0099), the triangulated beads (lab mm); index i is the same bead.
    pub lab: [Vec<DVec3>; 2],
    /// Per frame, each bead's ray distance (mm).
    pub ray_mm: [Vec<f64>; 2],
    /// Per bead, its signed depth (mm) in the radius model at the start pose (frame 0002).
    pub radius_depth_mm: Vec<f64>,
    /// The motion 0002 -> 0099 (lab -> lab) with its FRE.
    pub motion: RigidFit,
}

/// What the bead search found.
pub struct WristBeads {
    /// Detections per frame and view.
    pub frames: Vec<FrameObservation>,
    /// Per frame, every stereo pair within the ray distance (true beads and ghost pairings).
    pub stereo: [Vec<StereoPoint>; 2],
    /// The bead diameters (px) looked for in views 0 and 1.
    pub diameters_px: [f64; 2],
    /// The cluster inside or nearest the radius model.
    pub radius: BeadSet,
    /// The other cluster beside the radius shaft: the ulna's.
    pub ulna: BeadSet,
}

/// Single-link clusters of `points` (links up to [`LINK_MM`]), as index lists.
fn clusters(points: &[DVec3]) -> Vec<Vec<usize>> {
    let mut label: Vec<Option<usize>> = vec![None; points.len()];
    let mut out: Vec<Vec<usize>> = Vec::new();
    for seed in 0..points.len() {
        if label[seed].is_some() {
            continue;
        }
        let id = out.len();
        label[seed] = Some(id);
        let mut members = vec![seed];
        let mut next = 0;
        while next < members.len() {
            let p = points[members[next]];
            next += 1;
            for (q, l) in label.iter_mut().enumerate() {
                if l.is_none() && (points[q] - p).length() <= LINK_MM {
                    *l = Some(id);
                    members.push(q);
                }
            }
        }
        out.push(members);
    }
    out
}

/// Finds the beads of `study` (the wrist trial) and each forearm bone's motion 0002 -> 0099.
///
/// Clusters of at least four beads in 0002 whose radius-CT `z` lies along the radius model (not
/// beyond its ends: those are carpal or hand beads) belong to the radius or the ulna; the one
/// whose farthest bead is nearest the radius bone at the start pose is the radius's. Each is
/// found in 0099 by rigidity (distances kept within 0.25 mm).
pub fn wrist_beads(study: &Study) -> WristBeads {
    let cams = study_cameras(study).expect("two views");
    // The sample's beads are ~1 mm balls.
    let diameters_px = bead_diameters_px(cams, 1.0).expect("the beams cross");
    let frames = observe_frames(study, 0..2, diameters_px, &mut |_, _| {}).expect("frames load");
    // Every pair within reach: where two beads lie on nearly one epipolar line (the lines are
    // nearly image rows here) both pairings pass, and only rigidity between the frames tells
    // the true one from the ghost.
    let stereo = [0, 1].map(|f| {
        let d = &frames[f].detections;
        stereo_candidates(cams, [&d[0], &d[1]], MAX_RAY_MM)
    });
    let volume = bone_volume(study, RADIUS);
    let start = radius_start();
    let to_ct = start.inverse();
    let [lo, hi] = volume.bbox_ct();
    let lab0: Vec<DVec3> = stereo[0].iter().map(|s| s.lab).collect();
    let lab1: Vec<DVec3> = stereo[1].iter().map(|s| s.lab).collect();
    let mut forearm: Vec<(f64, Vec<usize>)> = clusters(&lab0)
        .into_iter()
        .filter(|c| c.len() >= 4)
        .filter(|c| {
            c.iter()
                .all(|&i| (lo.z..=hi.z).contains(&to_ct.apply(lab0[i]).z))
        })
        .map(|c| {
            let worst = c
                .iter()
                .map(|&i| bone_depth_mm(volume, to_ct.apply(lab0[i])))
                .fold(f64::NEG_INFINITY, f64::max);
            (worst, c)
        })
        .collect();
    forearm.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(
        forearm.len(),
        2,
        "two bead clusters beside the radius shaft (radius, ulna)"
    );
    let set = |members: &[usize]| -> BeadSet {
        let layout: Vec<DVec3> = members.iter().map(|&i| lab0[i]).collect();
        let m = match_layout(&layout, &lab1, 0.25).expect("the cluster is found in 0099");
        let (mut before, mut after, mut rays, mut depth) =
            (vec![], vec![], [vec![], vec![]], vec![]);
        for (k, a) in m.assignment.iter().enumerate() {
            let Some(a) = *a else { continue };
            let i = members[k];
            before.push(lab0[i]);
            after.push(lab1[a]);
            rays[0].push(stereo[0][i].ray_distance_mm);
            rays[1].push(stereo[1][a].ray_distance_mm);
            depth.push(bone_depth_mm(volume, to_ct.apply(lab0[i])));
        }
        let motion = horn_fit(&before, &after).expect("three or more beads");
        BeadSet {
            lab: [before, after],
            ray_mm: rays,
            radius_depth_mm: depth,
            motion,
        }
    };
    let radius = set(&forearm[0].1);
    let ulna = set(&forearm[1].1);
    WristBeads {
        frames,
        stereo,
        diameters_px,
        radius,
        ulna,
    }
}
