//! The results a tracker produces and the typed messages between a tracking worker thread and
//! its caller (the app or the CLI): what to track, progress, one result per bone-frame, the end.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::model::Pose;

use super::uncertainty::{Uncertainty, dof_label, dof_unit};

/// How a frame's pose came about and whether to trust it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStatus {
    /// The optimiser converged and nothing looks wrong.
    Converged,
    /// Converged, but the cost or the motion jumped far beyond the recent trend: review it.
    Suspect,
    /// Set by the user; the tracker keeps it and may re-anchor on it.
    Keyframe,
    /// No usable result (the bone left the view, the cost is hopeless, an error occurred).
    Failed,
}

impl FrameStatus {
    /// The word used in pose CSV `status` columns.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::Suspect => "suspect",
            Self::Keyframe => "keyframe",
            Self::Failed => "failed",
        }
    }

    /// Parses [`FrameStatus::as_str`] output.
    pub fn parse(s: &str) -> Option<Self> {
        [Self::Converged, Self::Suspect, Self::Keyframe, Self::Failed]
            .into_iter()
            .find(|f| f.as_str() == s)
    }
}

/// Why a frame is suspect or failed: the rule of the tracker that judged it so, with the
/// numbers it judged ([`Doubt::parse`] reads back what `Display` writes, as in a pose CSV's
/// `reason` column).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Doubt {
    /// The cost rose far above the recent frames' (`cost` against their median `typical`).
    CostJump {
        /// The frame's cost.
        cost: f64,
        /// Median cost of the recent frames.
        typical: f64,
    },
    /// The pose ended far from where the motion so far predicted it.
    MotionJump {
        /// Rotation away from the prediction (deg).
        deg: f64,
        /// Centroid shift away from the prediction (mm).
        mm: f64,
    },
    /// The final search about the long axis found no floor within its reach.
    AxisUnresolved,
    /// The cost does not curve upwards in every direction at the pose (no minimum there on
    /// the uncertainty's stencil), so the standard deviations are the search box's.
    NoMinimum,
    /// Degree of freedom `dof` (an index into [`super::uncertainty::SD_COLUMNS`]) has a
    /// standard deviation `sd` above the tracker's limit.
    Uncertain {
        /// Index of the degree of freedom.
        dof: usize,
        /// Its standard deviation (deg or mm).
        sd: f64,
    },
    /// The cost is above the failure limit: no match.
    NoMatch {
        /// The frame's cost (NaN when it had none).
        cost: f64,
    },
    /// The bone projects into none of the views.
    OutOfView,
}

impl std::fmt::Display for Doubt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::CostJump { cost, typical } => write!(f, "cost {cost:.4} recent {typical:.4}"),
            Self::MotionJump { deg, mm } => write!(f, "jump {deg:.2} deg {mm:.2} mm"),
            Self::AxisUnresolved => write!(f, "long axis unresolved"),
            Self::NoMinimum => write!(f, "no cost minimum"),
            Self::Uncertain { dof, sd } => {
                write!(f, "{} {sd:.2} {}", dof_label(dof), dof_unit(dof))
            }
            Self::NoMatch { cost } => write!(f, "no match cost {cost:.4}"),
            Self::OutOfView => write!(f, "out of view"),
        }
    }
}

impl Doubt {
    /// Parses what [`Display`](std::fmt::Display) writes; `None` for other text.
    pub fn parse(text: &str) -> Option<Self> {
        let words: Vec<&str> = text.split_whitespace().collect();
        let num = |i: usize| words.get(i).and_then(|w| w.parse::<f64>().ok());
        match words.as_slice() {
            ["cost", _, "recent", _] => Some(Self::CostJump {
                cost: num(1)?,
                typical: num(3)?,
            }),
            ["jump", _, "deg", _, "mm"] => Some(Self::MotionJump {
                deg: num(1)?,
                mm: num(3)?,
            }),
            ["long", "axis", "unresolved"] => Some(Self::AxisUnresolved),
            ["no", "cost", "minimum"] => Some(Self::NoMinimum),
            ["no", "match", "cost", _] => Some(Self::NoMatch { cost: num(3)? }),
            ["out", "of", "view"] => Some(Self::OutOfView),
            [label, _, unit] => {
                let dof = (0..6).find(|&i| dof_label(i) == *label && dof_unit(i) == *unit)?;
                Some(Self::Uncertain { dof, sd: num(1)? })
            }
            _ => None,
        }
    }
}

/// The outcome of registering one bone in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameResult {
    /// 0-based frame index.
    pub frame: usize,
    /// CT -> lab pose found.
    pub pose: Pose,
    /// Final cost of the frame's search: sum over views of `1 - similarity` (0 is a perfect
    /// match), the other bones of the run at their results or, for those searched later in
    /// the frame, their predictions (the second long-axis polish of the earlier bones leaves
    /// it, so that frames compare alike), at the tracking's polish level (a first frame's or
    /// a retry's wide search, which ends at full resolution, is scored again there).
    pub cost: f64,
    /// Objective evaluations (DRR pairs rendered).
    pub evaluations: usize,
    /// Wall time spent on this bone-frame (ms).
    pub ms: f64,
    /// Trust in the result.
    pub status: FrameStatus,
    /// Why it is suspect or failed, when the tracker said.
    pub doubt: Option<Doubt>,
    /// Standard deviation of each degree of freedom, when estimated.
    pub uncertainty: Option<Uncertainty>,
}

#[cfg(all(test, feature = "gui"))]
impl FrameResult {
    /// The app's unit tests' result: `frame` at the identity pose, cost 0.5, one evaluation, no
    /// doubt, the given standard deviations.
    pub(crate) fn fixture(frame: usize, status: FrameStatus, sd: Option<[f64; 6]>) -> Self {
        Self {
            frame,
            pose: Pose::IDENTITY,
            cost: 0.5,
            evaluations: 1,
            ms: 1.0,
            status,
            doubt: None,
            uncertainty: sd.map(|sd| Uncertainty { sd }),
        }
    }
}

/// What a tracking run should do.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackJob {
    /// Bones to track, in this order each frame.
    pub bones: Vec<String>,
    /// First frame (its pose comes from `start_poses` or `keyframes`).
    pub from: usize,
    /// Last frame, inclusive; smaller than `from` to track backwards.
    pub to: usize,
    /// Pose of each bone at `from`.
    pub start_poses: BTreeMap<String, Pose>,
    /// User-set poses per bone and frame: kept as they are and used to re-anchor.
    pub keyframes: BTreeMap<String, BTreeMap<usize, Pose>>,
    /// Results already known per bone and frame (the rows of an interrupted run being
    /// resumed): not searched or reported again, they enter the bone's motion history as
    /// they are (a failed one stays failed, so the next frame starts from the last good
    /// pose), and a frame all of whose bones are known is skipped.
    pub done: BTreeMap<String, BTreeMap<usize, FrameResult>>,
}

impl TrackJob {
    /// The frames of the run in the order it goes through them.
    pub fn frames(&self) -> Vec<usize> {
        if self.to >= self.from {
            (self.from..=self.to).collect()
        } else {
            (self.to..=self.from).rev().collect()
        }
    }

    /// The known result of `bone` in `frame` ([`Self::done`]), if any.
    pub fn known(&self, bone: &str, frame: usize) -> Option<&FrameResult> {
        self.done.get(bone).and_then(|d| d.get(&frame))
    }

    /// The keyframe pose of `bone` in `frame` ([`Self::keyframes`]), if any.
    pub fn keyframe(&self, bone: &str, frame: usize) -> Option<&Pose> {
        self.keyframes.get(bone).and_then(|k| k.get(&frame))
    }

    /// Whether `bone` is registered in `frame`: neither known nor a keyframe there.
    pub fn searches(&self, bone: &str, frame: usize) -> bool {
        self.known(bone, frame).is_none() && self.keyframe(bone, frame).is_none()
    }

    /// How many bones of `frame` are still to be done (not [`Self::known`]).
    pub fn bones_to_do(&self, frame: usize) -> usize {
        self.bones
            .iter()
            .filter(|b| self.known(b, frame).is_none())
            .count()
    }
}

/// Progress and results from a tracking worker.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackEvent {
    /// The run began: this many bone-frames are to be done.
    Started {
        /// Bone-frames to do.
        total: usize,
    },
    /// A generation of the optimiser finished (for progress bars and live views).
    Generation {
        /// Bone being registered.
        bone: String,
        /// Frame being registered.
        frame: usize,
        /// Best cost so far in this bone-frame.
        best_cost: f64,
    },
    /// A bone-frame is done.
    FrameDone {
        /// Its bone.
        bone: String,
        /// Its result.
        result: FrameResult,
    },
    /// The run ended (all done, cancelled, or stopped by an error).
    Finished {
        /// Whether it was cancelled.
        cancelled: bool,
        /// The error that stopped it, if any.
        error: Option<String>,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_doubt_reads_back_what_it_writes() {
        let all = [
            Doubt::CostJump {
                cost: 0.93,
                typical: 0.61,
            },
            Doubt::MotionJump { deg: 5.2, mm: 1.1 },
            Doubt::AxisUnresolved,
            Doubt::NoMinimum,
            Doubt::Uncertain { dof: 0, sd: 1.7 },
            Doubt::Uncertain { dof: 4, sd: 1.25 },
            Doubt::NoMatch { cost: 1.5 },
            Doubt::OutOfView,
        ];
        for d in all {
            let text = d.to_string();
            assert_eq!(Doubt::parse(&text), Some(d), "{text}");
        }
        assert_eq!(Doubt::NoMinimum.to_string(), "no cost minimum");
        assert_eq!(Doubt::parse("sd_r1 1.70 mm"), None, "a rotation in mm");
        assert_eq!(Doubt::parse("whatever"), None);
    }
}
