//! Correspondence: which detection in each view is which bead.
//!
//! - [`stereo_candidates`]: every pair of detections (one per view) whose rays pass within a
//!   tolerance of each other (the epipolar constraint, measured in mm at the bead as the
//!   length of the rays' common perpendicular, [`crate::model::Ray::closest_approach`]),
//!   triangulated at the midpoint of closest approach.
//! - [`match_layout`]: the known bead layout of a bone (CT positions) matched to those 3D
//!   candidates by rigidity: hypotheses from triples of candidates whose three distances equal
//!   those of a triple of layout beads, each scored by how many layout beads then land on a
//!   candidate; missing or occluded beads simply stay unassigned.
//! - [`assign_by_projection`]: the previous frame's pose projects the layout into a view and each
//!   bead takes the nearest free detection within a gate (used when the stereo match fails).

use glam::{DVec2, DVec3};

use super::detect::BeadDetection;
use super::horn::{RigidFit, horn_fit};
use crate::model::Camera;

/// A bead seen in both views: the triangulated lab point and the detections it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoPoint {
    /// Midpoint of the rays' closest approach (lab mm).
    pub lab: DVec3,
    /// Length of the rays' common perpendicular (mm): 0 for a perfect match.
    pub ray_distance_mm: f64,
    /// Index of the detection in view 0 and in view 1.
    pub detections: [usize; 2],
}

/// The triangulated point of pixel `a` in `cams[0]` and pixel `b` in `cams[1]` and the ray
/// distance (mm); `None` when the rays are parallel or the point lies behind a source.
pub fn triangulate(cams: [&Camera; 2], a: DVec2, b: DVec2) -> Option<(DVec3, f64)> {
    let (x, d) = cams[0].ray(a).closest_approach(&cams[1].ray(b))?;
    let in_front = cams.iter().all(|c| c.to_camera(x).z > 0.0);
    in_front.then_some((x, d))
}

/// Every pair of detections (view 0, view 1) whose rays pass within `max_ray_distance_mm`,
/// triangulated; sorted by ray distance.
pub fn stereo_candidates(
    cams: [&Camera; 2],
    detections: [&[BeadDetection]; 2],
    max_ray_distance_mm: f64,
) -> Vec<StereoPoint> {
    let mut out = Vec::new();
    for (i, a) in detections[0].iter().enumerate() {
        for (j, b) in detections[1].iter().enumerate() {
            if let Some((lab, d)) = triangulate(cams, a.centre, b.centre)
                && d <= max_ray_distance_mm
            {
                out.push(StereoPoint {
                    lab,
                    ray_distance_mm: d,
                    detections: [i, j],
                });
            }
        }
    }
    out.sort_by(|a, b| a.ray_distance_mm.total_cmp(&b.ray_distance_mm));
    out
}

/// A layout matched to a point set.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutMatch {
    /// Per layout point, the index of its point, or `None` when it is missing.
    pub assignment: Vec<Option<usize>>,
    /// The rigid fit layout -> points over the assigned pairs.
    pub fit: RigidFit,
}

impl LayoutMatch {
    /// Number of assigned layout points.
    pub fn matched(&self) -> usize {
        self.assignment.iter().flatten().count()
    }
}

/// Matches `layout` (e.g. a bone's beads in the CT, mm) to `points` (e.g. triangulated
/// candidates in the lab, mm) by rigidity. Every triple of layout points, widest first, is
/// tried against every triple of points with the same three pairwise distances (within
/// `tolerance_mm`); each hypothesis is fitted by Horn's method and scored by the number of
/// layout points landing within `tolerance_mm` of a distinct point (then by the FRE). The best
/// is refitted over all its pairs. `None` when fewer than three layout points can be matched.
pub fn match_layout(layout: &[DVec3], points: &[DVec3], tolerance_mm: f64) -> Option<LayoutMatch> {
    let n = layout.len();
    if n < 3 || points.len() < 3 {
        return None;
    }
    let dist = |a: DVec3, b: DVec3| (a - b).length();
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for p in 0..points.len() {
        for q in p + 1..points.len() {
            pairs.push((dist(points[p], points[q]), p, q));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut triples: Vec<(f64, [usize; 3])> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            for k in j + 1..n {
                let area = (layout[j] - layout[i])
                    .cross(layout[k] - layout[i])
                    .length()
                    / 2.0;
                let longest = dist(layout[i], layout[j])
                    .max(dist(layout[i], layout[k]))
                    .max(dist(layout[j], layout[k]));
                // A triangle whose height is below a few tolerances fixes no rotation.
                if 2.0 * area / longest > 4.0 * tolerance_mm {
                    triples.push((area, [i, j, k]));
                }
            }
        }
    }
    triples.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best: Option<(usize, f64, Vec<Option<usize>>)> = None;
    for (_, [i, j, k]) in triples {
        let (dij, dik, djk) = (
            dist(layout[i], layout[j]),
            dist(layout[i], layout[k]),
            dist(layout[j], layout[k]),
        );
        let from = pairs.partition_point(|p| p.0 < dij - tolerance_mm);
        for &(d, p, q) in &pairs[from..] {
            if d > dij + tolerance_mm {
                break;
            }
            for (a, b) in [(p, q), (q, p)] {
                for c in 0..points.len() {
                    if c == a
                        || c == b
                        || (dist(points[a], points[c]) - dik).abs() > tolerance_mm
                        || (dist(points[b], points[c]) - djk).abs() > tolerance_mm
                    {
                        continue;
                    }
                    let Ok(fit) = horn_fit(
                        &[layout[i], layout[j], layout[k]],
                        &[points[a], points[b], points[c]],
                    ) else {
                        continue;
                    };
                    let assignment = assign_nearest(layout, points, &fit, tolerance_mm);
                    let matched = assignment.iter().flatten().count();
                    let fre =
                        refit(layout, points, &assignment).map_or(f64::INFINITY, |f| f.fre_mm);
                    let better = best
                        .as_ref()
                        .is_none_or(|(m, e, _)| matched > *m || (matched == *m && fre < *e));
                    if better {
                        best = Some((matched, fre, assignment));
                    }
                }
            }
        }
        if best.as_ref().is_some_and(|(m, _, _)| *m == n) {
            break;
        }
    }
    let (_, _, assignment) = best?;
    // One more round from the fit over all pairs, which is better than the triple's.
    let fit = refit(layout, points, &assignment)?;
    let assignment = assign_nearest(layout, points, &fit, tolerance_mm);
    let fit = refit(layout, points, &assignment)?;
    Some(LayoutMatch { assignment, fit })
}

/// Horn's fit over the assigned pairs of `assignment`.
fn refit(layout: &[DVec3], points: &[DVec3], assignment: &[Option<usize>]) -> Option<RigidFit> {
    let (from, to): (Vec<DVec3>, Vec<DVec3>) = assignment
        .iter()
        .zip(layout)
        .filter_map(|(a, l)| a.map(|a| (*l, points[a])))
        .unzip();
    horn_fit(&from, &to).ok()
}

/// Each layout point moved by `fit` takes the nearest point within `tolerance_mm`, closest
/// pairs first, each point used once.
fn assign_nearest(
    layout: &[DVec3],
    points: &[DVec3],
    fit: &RigidFit,
    tolerance_mm: f64,
) -> Vec<Option<usize>> {
    let moved: Vec<DVec3> = layout.iter().map(|l| fit.pose.apply(*l)).collect();
    greedy_unique(&moved, points, |a, b| (*a - *b).length(), tolerance_mm)
}

/// Assigns each of `wanted` the closest of `available` within `gate` by `distance`, closest
/// pairs first, each available item used at most once.
fn greedy_unique<A, B>(
    wanted: &[A],
    available: &[B],
    distance: impl Fn(&A, &B) -> f64,
    gate: f64,
) -> Vec<Option<usize>> {
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (w, a) in wanted.iter().enumerate() {
        for (v, b) in available.iter().enumerate() {
            let d = distance(a, b);
            if d <= gate {
                pairs.push((d, w, v));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = vec![None; wanted.len()];
    let mut used = vec![false; available.len()];
    for (_, w, v) in pairs {
        if out[w].is_none() && !used[v] {
            out[w] = Some(v);
            used[v] = true;
        }
    }
    out
}

/// Projects the lab points `predicted` (mm) into `camera` and gives each the nearest free
/// detection within `gate_px` pixels (closest pairs first); `None` for beads outside the image
/// or without a detection near them.
pub fn assign_by_projection(
    camera: &Camera,
    detections: &[BeadDetection],
    predicted: &[DVec3],
    gate_px: f64,
) -> Vec<Option<usize>> {
    let projected: Vec<Option<DVec2>> = predicted
        .iter()
        .map(|p| camera.project(*p).filter(|px| camera.contains(*px)))
        .collect();
    greedy_unique(
        &projected,
        detections,
        |p, d| p.map_or(f64::INFINITY, |p| (p - d.centre).length()),
        gate_px,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Pose;
    use glam::DMat3;

    fn layout() -> Vec<DVec3> {
        vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(30.0, 2.0, -5.0),
            DVec3::new(12.0, 25.0, 3.0),
            DVec3::new(-8.0, 14.0, 20.0),
            DVec3::new(20.0, -15.0, 11.0),
        ]
    }

    fn pose() -> Pose {
        Pose::new(
            DMat3::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 1.1),
            DVec3::new(100.0, -50.0, 30.0),
        )
        .unwrap()
    }

    #[test]
    fn layout_found_among_distractors_with_a_bead_missing() {
        let truth = pose();
        let l = layout();
        // Bead 2 is occluded; six distractors, one of them close to where bead 2 would be
        // but not within the tolerance.
        let mut points: Vec<DVec3> = [0, 1, 3, 4].iter().map(|&i| truth.apply(l[i])).collect();
        points.extend([
            DVec3::new(90.0, -40.0, 40.0),
            DVec3::new(130.0, -60.0, 10.0),
            DVec3::new(110.0, -20.0, 50.0),
            DVec3::new(95.0, -70.0, 25.0),
            DVec3::new(140.0, -30.0, 35.0),
            truth.apply(l[2]) + DVec3::new(4.0, 0.0, 0.0),
        ]);
        // Shuffle by reversing so that indices are not in layout order.
        points.reverse();
        let m = match_layout(&l, &points, 1.0).unwrap();
        assert_eq!(m.matched(), 4);
        assert_eq!(m.assignment[2], None);
        for (i, a) in m.assignment.iter().enumerate() {
            if let Some(a) = a {
                assert!((points[*a] - truth.apply(l[i])).length() < 1e-9, "bead {i}");
            }
        }
        assert!(m.fit.pose.rotation_angle_to_deg(&truth) < 1e-6 && m.fit.fre_mm < 1e-6);
    }

    #[test]
    fn too_few_points_match_nothing() {
        let l = layout();
        let truth = pose();
        let points: Vec<DVec3> = l[..2].iter().map(|p| truth.apply(*p)).collect();
        assert!(match_layout(&l, &points, 1.0).is_none());
        assert!(match_layout(&l[..2], &points, 1.0).is_none());
    }

    #[test]
    fn stereo_pairs_follow_the_epipolar_constraint() {
        let k = DMat3::from_cols(
            DVec3::new(2000.0, 0.0, 0.0),
            DVec3::new(0.0, 2000.0, 0.0),
            DVec3::new(256.0, 256.0, 1.0),
        );
        // Two views at right angles, both 800 mm from the origin.
        let r0 = DMat3::IDENTITY;
        let r1 = DMat3::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let cams = [
            Camera::new(k, r0, DVec3::new(0.0, 0.0, 800.0), 512, 512).unwrap(),
            Camera::new(k, r1, DVec3::new(0.0, 0.0, 800.0), 512, 512).unwrap(),
        ];
        let beads = [DVec3::new(5.0, 3.0, -4.0), DVec3::new(-10.0, 12.0, 8.0)];
        let det = |c: &Camera| -> Vec<BeadDetection> {
            beads
                .iter()
                .map(|b| BeadDetection {
                    centre: c.project(*b).unwrap(),
                    contrast: 1.0,
                    snr: 50.0,
                    roundness: 1.0,
                    confidence: 1.0,
                })
                .collect()
        };
        let (d0, d1) = (det(&cams[0]), det(&cams[1]));
        let found = stereo_candidates([&cams[0], &cams[1]], [&d0, &d1], 0.5);
        assert_eq!(found.len(), 2, "{found:?}");
        for s in &found {
            assert_eq!(s.detections[0], s.detections[1]);
            assert!((s.lab - beads[s.detections[0]]).length() < 1e-9);
        }
        // From the poses, each bead finds its own detection.
        let got = assign_by_projection(&cams[1], &d1, &beads, 3.0);
        assert_eq!(got, vec![Some(0), Some(1)]);
        let moved = [beads[0] + DVec3::new(0.0, 10.0, 0.0), beads[1]];
        assert_eq!(
            assign_by_projection(&cams[1], &d1, &moved, 3.0),
            vec![None, Some(1)]
        );
    }
}
