//! The plots' series computed off the UI thread: a request is a snapshot of the poses (and,
//! with the smoothed trajectory on, its smoothed table) and the plot settings, keyed by a hash
//! of what the series depend on; one [`NewestJob`] thread computes only the newest request
//! waiting and sends the result back, so a gizmo drag never waits for the kinematics of every
//! frame.

use std::hash::{DefaultHasher, Hash, Hasher};
use std::sync::Arc;

use crate::io::pose_csv::PoseTable;
use crate::kinematics::LandmarkSet;
use crate::kinematics::multict_report::MultiCtReport;
use crate::model::Study;
use crate::track::FrameStatus;

use super::newest_job::NewestJob;
use super::series::{
    CurveOptions, Inputs, Kinematics, kinematics_of, pair_multict, parse_key_frames,
};
use super::state::{AppState, Comparison};

/// Everything the plots draw, recomputed when poses or settings change.
pub struct Computed {
    /// The study's own poses (the smoothed trajectory when it is shown), and why the pair
    /// has no point path (when it has none).
    pub tracked: Result<(Kinematics, Option<String>), String>,
    /// The raw poses' kinematics when `tracked` is of the smoothed trajectory (drawn faint
    /// behind it); `None` otherwise or when they cannot be computed.
    pub raw_trajectory: Option<Kinematics>,
    /// The comparison poses, when loaded.
    pub comparison: Option<Result<Kinematics, String>>,
    /// The multiple-CT method on the point path, when its toggle is on.
    pub multict: Option<Result<MultiCtReport, String>>,
    /// `(time s, cost)` of every tracked (not hand-set) frame with a cost.
    pub cost: Vec<[f64; 2]>,
}

/// The key of the series of `inputs` with the multiple-CT key frames `multict` (`None`: the
/// toggle is off), the comparison poses and whether the smoothed trajectory is plotted: a
/// hash of the pose revision, the bones, the settings, the comparison file and the landmarks
/// (so edits in the landmarks panel recompute the plots).
pub fn key(
    inputs: &Inputs,
    multict: Option<&String>,
    comparison: Option<&Comparison>,
    smoothed: bool,
) -> u64 {
    let mut h = DefaultHasher::new();
    (
        inputs.state.revision,
        smoothed,
        inputs.bone,
        inputs.reference,
        format!("{:?}", inputs.options),
        multict,
        comparison.map(|c| &c.path),
    )
        .hash(&mut h);
    for l in inputs.landmarks.map_or(&[][..], |s| &s.landmarks[..]) {
        (&l.bone, &l.name, l.position_mm.to_array().map(f64::to_bits)).hash(&mut h);
    }
    h.finish()
}

/// What one computation is made from, owned so that it can cross to the job's thread.
pub struct Request {
    /// The study (frame rate, source path for messages).
    pub study: Arc<Study>,
    /// The bones and their poses ([`AppState::poses_snapshot`]).
    pub state: AppState,
    /// The study's landmarks, if any.
    pub landmarks: Option<LandmarkSet>,
    /// Moving bone index.
    pub bone: usize,
    /// Reference bone index (`None`: the lab).
    pub reference: Option<usize>,
    /// Point and smoothing.
    pub curves: CurveOptions,
    /// The multiple-CT key frames as typed, when its toggle is on.
    pub multict: Option<String>,
    /// The comparison poses, when loaded.
    pub comparison: Option<PoseTable>,
    /// The smoothed trajectory's table, when it is shown in place of the raw poses.
    pub smoothed: Option<PoseTable>,
}

impl Request {
    /// The series of this request.
    pub fn compute(&self) -> Computed {
        let inputs = Inputs {
            study: &self.study,
            state: &self.state,
            landmarks: self.landmarks.as_ref(),
            bone: self.bone,
            reference: self.reference,
            options: &self.curves,
        };
        let inputs = &inputs;
        let raw = inputs.state.pose_table();
        let table = self.smoothed.as_ref().unwrap_or(&raw);
        let multict = self
            .multict
            .as_ref()
            .map(|keys| parse_key_frames(keys).and_then(|k| pair_multict(inputs, table, k)));
        let comparison = self
            .comparison
            .as_ref()
            .map(|c| kinematics_of(inputs, c).map(|(k, _)| k));
        let cost = inputs.state.bones[inputs.bone]
            .poses
            .iter()
            .enumerate()
            .filter_map(|(f, p)| {
                let p = p.as_ref()?;
                (p.status != Some(FrameStatus::Keyframe)).then_some(())?;
                p.cost.map(|c| [inputs.state.time_s(f), c])
            })
            .collect();
        Computed {
            tracked: kinematics_of(inputs, table),
            raw_trajectory: self
                .smoothed
                .as_ref()
                .and_then(|_| kinematics_of(inputs, &raw).ok())
                .map(|(k, _)| k),
            comparison,
            multict,
            cost,
        }
    }
}

/// The thread that computes the plots' series, newest request first.
pub type SeriesJob = NewestJob<Request, Computed>;

/// Starts the plots' [`SeriesJob`]; `wake` is called after each result (a repaint request).
pub fn spawn(wake: impl Fn() + Send + 'static) -> std::io::Result<SeriesJob> {
    NewestJob::spawn("plots", |r: Request| r.compute(), wake)
}
