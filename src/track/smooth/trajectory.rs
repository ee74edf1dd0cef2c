//! One bone's trajectory as the smoother sees it: per frame a measured pose with the standard
//! deviations of its six degrees of freedom, a pose held fixed, or nothing; the pieces it is
//! cut into where nothing is known for too long; and the tangent-space arithmetic the
//! smoother works in (rotation vectors about the bone centroid in the lab, deg, and centroid
//! shifts, mm: [`PoseParameters`]).

use std::collections::BTreeMap;

use glam::{DMat3, DVec3};

use crate::model::Pose;
use crate::optim::PoseParameters;

/// The longest run of frames without a measured or fixed pose that the motion model fills
/// (frames); a longer one cuts the trajectory in two, each smoothed on its own and the frames
/// in between left as they are. At 12.5 frames/s that is 0.8 s of constant velocity.
pub const MAX_GAP_FRAMES: usize = 10;

/// What is known of a bone in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Observation {
    /// A registered pose and the standard deviations of its six degrees of freedom: turns
    /// about the bone's principal axes (long axis first, deg), then shifts of its centroid
    /// along them (mm), the axes placed by the pose.
    Measured {
        /// The pose (CT -> lab, mm).
        pose: Pose,
        /// The standard deviations (deg, deg, deg, mm, mm, mm), all positive.
        sd: [f64; 6],
    },
    /// A pose the smoother must keep as it is (a keyframe the user set).
    Fixed(Pose),
    /// No usable pose (a failed frame): the motion model fills it.
    Missing,
}

impl Observation {
    /// The pose, for a measured or fixed frame.
    pub fn pose(&self) -> Option<Pose> {
        match self {
            Self::Measured { pose, .. } | Self::Fixed(pose) => Some(*pose),
            Self::Missing => None,
        }
    }
}

/// The bone's shape as the smoother needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoneGeometry {
    /// The centroid (CT mm): the pivot of the rotations and the point whose shifts are the
    /// translations.
    pub centroid_ct: DVec3,
    /// The principal axes (CT frame, columns, long axis first) the standard deviations are
    /// given along.
    pub axes_ct: DMat3,
}

impl BoneGeometry {
    /// The principal axes placed in the lab by `pose` (columns).
    pub fn lab_axes(&self, pose: &Pose) -> DMat3 {
        pose.rotation * self.axes_ct
    }

    /// The small motion from `from` to `to`: the rotation vector (deg, lab, about the
    /// centroid) and the centroid's shift (mm, lab).
    pub fn step(&self, from: &Pose, to: &Pose) -> [DVec3; 2] {
        let p = PoseParameters::new(*from, self.centroid_ct).parameters(to);
        [DVec3::new(p[0], p[1], p[2]), DVec3::new(p[3], p[4], p[5])]
    }

    /// `pose` moved by the rotation vector `rotation` (deg, lab, about the centroid) and the
    /// centroid shift `shift` (mm, lab).
    pub fn moved(&self, pose: &Pose, rotation: DVec3, shift: DVec3) -> Pose {
        PoseParameters::new(*pose, self.centroid_ct).pose(&[
            rotation.x, rotation.y, rotation.z, shift.x, shift.y, shift.z,
        ])
    }
}

/// A run of consecutive frames, `first..first + observations.len()`, that begins and ends
/// with a measured or fixed pose and has no gap longer than [`MAX_GAP_FRAMES`].
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Its first frame.
    pub first: usize,
    /// One per frame (frames the file does not hold are [`Observation::Missing`]).
    pub observations: Vec<Observation>,
}

/// The segments of a trajectory given by frame.
pub fn segments(frames: &BTreeMap<usize, Observation>) -> Vec<Segment> {
    let anchors: Vec<usize> = frames
        .iter()
        .filter(|(_, o)| o.pose().is_some())
        .map(|(&f, _)| f)
        .collect();
    let mut out = Vec::new();
    let mut start = 0;
    for i in 0..anchors.len() {
        let ends = i + 1 == anchors.len() || anchors[i + 1] - anchors[i] > MAX_GAP_FRAMES + 1;
        if ends {
            let (first, last) = (anchors[start], anchors[i]);
            out.push(Segment {
                first,
                observations: (first..=last)
                    .map(|f| frames.get(&f).copied().unwrap_or(Observation::Missing))
                    .collect(),
            });
            start = i + 1;
        }
    }
    out
}

/// The coefficients of the `order`-th difference, `sum_j c_j x_{k+j}`: `[1, -2, 1]` for
/// order 2, `[-1, 3, -3, 1]` for order 3.
pub fn difference_coefficients(order: usize) -> Vec<f64> {
    let mut c = vec![1.0];
    for _ in 0..order {
        let mut next = vec![0.0; c.len() + 1];
        for (j, v) in c.iter().enumerate() {
            next[j] -= v;
            next[j + 1] += v;
        }
        c = next;
    }
    c
}

/// The `order`-th differences of a trajectory of poses (one per frame, lab tangent space:
/// `[rotation deg, shift mm]`), taken as the `(order - 1)`-th differences of its frame to
/// frame steps, so that a large but steady motion has none.
pub fn differences(geometry: &BoneGeometry, poses: &[Pose], order: usize) -> Vec<[DVec3; 2]> {
    let steps: Vec<[DVec3; 2]> = poses
        .windows(2)
        .map(|w| geometry.step(&w[0], &w[1]))
        .collect();
    let c = difference_coefficients(order - 1);
    steps
        .windows(order)
        .map(|w| {
            let mut sum = [DVec3::ZERO; 2];
            for (s, cj) in w.iter().zip(&c) {
                sum[0] += s[0] * *cj;
                sum[1] += s[1] * *cj;
            }
            sum
        })
        .collect()
}

/// A first guess of every frame of `segment`: the known poses, and between two of them the
/// fraction of the motion from one to the other that the frame's place calls for.
pub fn initial_poses(geometry: &BoneGeometry, segment: &Segment) -> Vec<Pose> {
    let known: Vec<(usize, Pose)> = segment
        .observations
        .iter()
        .enumerate()
        .filter_map(|(k, o)| o.pose().map(|p| (k, p)))
        .collect();
    let mut out = Vec::with_capacity(segment.observations.len());
    for pair in known.windows(2) {
        let ((a, pa), (b, pb)) = (pair[0], pair[1]);
        let [rot, shift] = geometry.step(&pa, &pb);
        out.push(pa);
        for k in a + 1..b {
            let s = (k - a) as f64 / (b - a) as f64;
            out.push(geometry.moved(&pa, rot * s, shift * s));
        }
    }
    if let Some(&(_, last)) = known.last() {
        out.push(last);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> BoneGeometry {
        BoneGeometry {
            centroid_ct: DVec3::new(5.0, -3.0, 40.0),
            axes_ct: DMat3::IDENTITY,
        }
    }

    fn pose(k: f64) -> Pose {
        Pose::rotation_about(
            DVec3::new(1.0, 0.2, 0.1),
            0.03 * k,
            DVec3::new(0.0, 0.0, 10.0),
        )
        .then_after(&Pose::from_translation(DVec3::new(k, 0.5 * k, 0.0)))
    }

    #[test]
    fn a_steady_motion_has_no_second_difference() {
        let g = geometry();
        // Steady: the same turn about the moving centroid and the same shift of it each
        // frame, 4 degrees and 3 mm.
        let (turn, shift) = (DVec3::new(4.0, 0.5, -1.0), DVec3::new(3.0, 0.2, -0.4));
        let mut poses = vec![pose(0.0)];
        for _ in 0..5 {
            let next = g.moved(poses.last().unwrap(), turn, shift);
            poses.push(next);
        }
        for d in differences(&g, &poses, 2) {
            assert!(d[0].length() < 1e-9 && d[1].length() < 1e-9, "{d:?}");
        }
        assert_eq!(difference_coefficients(2), [1.0, -2.0, 1.0]);
        assert_eq!(difference_coefficients(3), [-1.0, 3.0, -3.0, 1.0]);
    }

    #[test]
    fn long_gaps_cut_segments_and_short_ones_are_filled() {
        let mut frames = BTreeMap::new();
        for f in [0, 1, 2, 5, 6] {
            frames.insert(f, Observation::Fixed(pose(f as f64)));
        }
        frames.insert(3, Observation::Missing);
        let far = 6 + MAX_GAP_FRAMES + 2;
        frames.insert(far, Observation::Fixed(pose(far as f64)));
        frames.insert(far + 1, Observation::Missing);
        let s = segments(&frames);
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].first, s[0].observations.len()), (0, 7));
        assert_eq!(
            s[0].observations[4],
            Observation::Missing,
            "frame 4 is not in the file"
        );
        assert_eq!((s[1].first, s[1].observations.len()), (far, 1));
        let guess = initial_poses(&geometry(), &s[0]);
        assert_eq!(guess.len(), 7);
        // Frame 3 lies a third of the way from frame 2 to frame 5 of a steady-ish motion.
        let c = geometry().centroid_ct;
        let want = (pose(2.0).apply(c) * 2.0 + pose(5.0).apply(c)) / 3.0;
        assert!((guess[3].apply(c) - want).length() < 1e-9);
    }
}
