//! The app's data, free of any widget: the bones of the open study with their display settings
//! and their pose in every frame (with how each pose came about), the selection, the current
//! frame, the undo history and the comparison poses. Everything the panels show is read from
//! here and every pose edit goes through here, so the tests can check edits and undo without a
//! window. The other app modules import this one; it imports none of them but the generic
//! [`UndoStack`].
//!
//! Poses are CT -> lab (`x_L = R x_C + t`, mm). A frame without an entry of its own shows the
//! pose of the nearest earlier frame that has one (else the nearest later one): a bone placed in
//! frame 0 stays visible while the user scrubs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::error::LoadError;
use crate::io::pose_csv::{PoseRecord, PoseTable, read_pose_csv};
use crate::io::xmalab::read_xmalab_transforms;
use crate::model::{BoneRole, Pose, RoleAssignment};
use crate::optim::PoseParameters;
use crate::track::uncertainty::{SD_COLUMNS, Uncertainty};
use crate::track::{Doubt, FrameResult, FrameStatus};

use super::smoothed::Smoothed;
use super::undo::{Edit, UndoStack};

/// Bone colours in order of appearance: distinct on a grey radiograph and for the common forms
/// of colour blindness (Okabe-Ito orange, sky blue, bluish green, yellow, vermillion, purple).
pub const PALETTE: [[u8; 3]; 6] = [
    [230, 159, 0],
    [86, 180, 233],
    [0, 158, 115],
    [240, 228, 66],
    [213, 94, 0],
    [204, 121, 167],
];

/// A bone's pose in one frame and where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePose {
    /// CT -> lab pose (mm).
    pub pose: Pose,
    /// The tracker's verdict, or `Keyframe` when the user fixed it; `None` for a pose set by
    /// hand (or loaded as a start pose) that is not a keyframe.
    pub status: Option<FrameStatus>,
    /// Registration cost (sum over views of `1 - similarity`), when the tracker made it.
    pub cost: Option<f64>,
    /// Why the tracker judged it suspect or failed, when it said.
    pub doubt: Option<Doubt>,
    /// Standard deviations of its six degrees of freedom, when the tracker estimated them.
    pub uncertainty: Option<Uncertainty>,
}

impl FramePose {
    /// A pose set by hand: no status, no cost, no doubt, no uncertainty.
    pub fn edited(pose: Pose) -> Self {
        Self {
            pose,
            status: None,
            cost: None,
            doubt: None,
            uncertainty: None,
        }
    }

    /// A pose set by hand with `status` (a keyframe) and nothing else.
    pub fn with_status(pose: Pose, status: Option<FrameStatus>) -> Self {
        Self {
            status,
            ..Self::edited(pose)
        }
    }

    /// The tracker's result as an entry (a non-finite cost as none).
    pub fn of_result(result: &FrameResult) -> Self {
        Self {
            pose: result.pose,
            status: Some(result.status),
            cost: result.cost.is_finite().then_some(result.cost),
            doubt: result.doubt,
            uncertainty: result.uncertainty,
        }
    }
}

/// One change of one bone's entry in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEdit {
    /// Index of the bone in [`AppState::bones`].
    pub bone: usize,
    /// Frame index.
    pub frame: usize,
    /// The entry before the edit (`None`: the frame had no entry of its own).
    pub before: Option<FramePose>,
    /// The entry after the edit.
    pub after: Option<FramePose>,
}

impl Edit for PoseEdit {
    /// A later step of a gesture on the same bone and frame replaces the `after`.
    fn merge(&mut self, later: &Self) -> bool {
        let same = self.bone == later.bone && self.frame == later.frame;
        if same {
            self.after = later.after;
        }
        same
    }
}

/// A loaded set of comparison poses (CT -> lab, mm): a second pose CSV (the output of
/// `biplane rsa`, a truth CSV, another tracking run) drawn beside the study's own poses.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The pose CSV it was read from.
    pub path: PathBuf,
    /// Its rows (extra columns such as `fre_mm`, `beads`, `status` kept).
    pub table: PoseTable,
}

impl Comparison {
    /// Reads the pose CSV at `path`, or, when it is not one, an XMALab rigid-body
    /// transformation CSV (its bodies as bones); errors name the file (the pose CSV's error
    /// when neither reads).
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let table = match read_pose_csv(path) {
            Ok(table) => table,
            Err(csv) => read_xmalab_transforms(path).map_err(|_| csv)?,
        };
        if table.rows.is_empty() {
            return Err(LoadError::format(path, "the pose CSV has no rows"));
        }
        Ok(Self {
            path: path.to_path_buf(),
            table,
        })
    }

    /// The comparison pose of `bone` in `frame`, if the CSV has one.
    pub fn pose(&self, bone: &str, frame: usize) -> Option<Pose> {
        self.table.pose(bone, frame).map(|r| r.pose)
    }
}

/// The difference between poses `a` and `b` of a bone with centroid `centroid_ct`: the angle
/// of the rotation between them (degrees) and how far the centroid lies apart (lab mm).
pub fn pose_difference(a: &Pose, b: &Pose, centroid_ct: DVec3) -> (f64, f64) {
    (
        a.rotation_angle_to_deg(b),
        (a.apply(centroid_ct) - b.apply(centroid_ct)).length(),
    )
}

/// The difference (degrees, mm; see [`pose_difference`]) between the pose shown of bone
/// `bone` in `frame` (its smoothed one when `smoothed` is the trajectory shown) and its
/// comparison pose, when both exist.
pub fn difference_at(
    state: &AppState,
    smoothed: Option<&Smoothed>,
    comparison: &Comparison,
    bone: usize,
    frame: usize,
) -> Option<(f64, f64)> {
    let b = state.bones.get(bone)?;
    let shown = match smoothed {
        Some(s) => s.shown(bone, frame)?.pose,
        None => state.pose_at(bone, frame)?,
    };
    let other = comparison.pose(&b.name, frame)?;
    Some(pose_difference(&shown, &other, b.centroid_ct))
}

/// The readout of [`difference_at`]: "radius vs comparison: 0.12 deg, 0.34 mm" ("radius
/// (smoothed) vs ..." with `smoothed`), or a note that the frame has no comparison pose.
pub fn difference_text(
    state: &AppState,
    smoothed: Option<&Smoothed>,
    comparison: &Comparison,
    bone: usize,
    frame: usize,
) -> Option<String> {
    let name = &state.bones.get(bone)?.name;
    let which = if smoothed.is_some() {
        " (smoothed)"
    } else {
        ""
    };
    Some(
        match difference_at(state, smoothed, comparison, bone, frame) {
            Some((deg, mm)) => format!("{name}{which} vs comparison: {deg:.2} deg, {mm:.2} mm"),
            None => format!("{name}: no comparison pose in frame {frame}"),
        },
    )
}

/// The entry of a bone with entries `poses` (one per frame) shown in `frame`: its own, else
/// the nearest earlier, else the nearest later.
pub fn shown_entry(poses: &[Option<FramePose>], frame: usize) -> Option<&FramePose> {
    let frame = frame.min(poses.len().saturating_sub(1));
    poses
        .get(..=frame)
        .and_then(|p| p.iter().rev().flatten().next())
        .or_else(|| poses.get(frame..)?.iter().flatten().next())
}

/// One bone of the study with its display settings and poses.
#[derive(Debug, Clone)]
pub struct BoneState {
    /// Name, as in the study.
    pub name: String,
    /// Display colour (sRGB).
    pub colour: [u8; 3],
    /// Whether its DRR is drawn.
    pub visible: bool,
    /// Locked bones ignore edits and are not tracked.
    pub locked: bool,
    /// The bone centroid (CT mm): the rotation pivot of edits and of the numeric pose.
    pub centroid_ct: DVec3,
    /// Its anatomical role (which picks its frame and the default plots), if it has one.
    pub role: Option<RoleAssignment>,
    /// One entry per frame.
    pub poses: Vec<Option<FramePose>>,
}

impl BoneState {
    /// The entry shown in `frame` (see [`shown_entry`]).
    pub fn shown(&self, frame: usize) -> Option<&FramePose> {
        shown_entry(&self.poses, frame)
    }

    /// The frames that carry `status`.
    pub fn frames_with(&self, status: FrameStatus) -> impl Iterator<Item = usize> + '_ {
        self.poses
            .iter()
            .enumerate()
            .filter(move |(_, p)| p.is_some_and(|p| p.status == Some(status)))
            .map(|(f, _)| f)
    }
}

/// The absolute six-DOF view of a pose used for numeric entry, in the
/// [`PoseParameters`] convention with the identity as start: rotation vector (deg) of `R`
/// about the bone centroid and the centroid's displacement from its CT position (mm), all
/// along lab axes.
pub fn pose_to_dof(pose: &Pose, centroid_ct: DVec3) -> [f64; 6] {
    PoseParameters::new(Pose::IDENTITY, centroid_ct).parameters(pose)
}

/// The pose of six DOF from [`pose_to_dof`].
pub fn dof_to_pose(dof: &[f64; 6], centroid_ct: DVec3) -> Pose {
    PoseParameters::new(Pose::IDENTITY, centroid_ct).pose(dof)
}

/// `pose` moved by `delta` (rotation vector deg about the bone centroid, then translation mm,
/// lab axes; the [`PoseParameters`] convention relative to `pose`).
pub fn moved(pose: &Pose, centroid_ct: DVec3, delta: &[f64; 6]) -> Pose {
    PoseParameters::new(*pose, centroid_ct).pose(delta)
}

/// Everything about the open study that the user edits or looks at.
#[derive(Debug, Default)]
pub struct AppState {
    /// Study display name.
    pub study_name: String,
    /// Frames per view.
    pub frame_count: usize,
    /// Acquisition rate (frames per second).
    pub frame_rate_hz: f64,
    /// The bones, in study order.
    pub bones: Vec<BoneState>,
    /// Index of the selected bone.
    pub selected: Option<usize>,
    /// The frame on screen.
    pub current_frame: usize,
    /// Pose edit history.
    pub undo: UndoStack<PoseEdit>,
    /// Increases with every change of any pose, so caches (plots, overlays) know when to
    /// recompute.
    pub revision: u64,
    /// Poses to compare with (RSA, truth), drawn beside the study's own.
    pub comparison: Option<Comparison>,
}

impl AppState {
    /// A state for `frame_count` frames at `frame_rate_hz` with bones `(name, centroid_ct)`,
    /// the first bone selected, coloured from [`PALETTE`], no poses.
    pub fn new(
        study_name: &str,
        frame_count: usize,
        frame_rate_hz: f64,
        bones: &[(String, DVec3)],
    ) -> Self {
        Self {
            study_name: study_name.to_string(),
            frame_count,
            frame_rate_hz,
            bones: bones
                .iter()
                .enumerate()
                .map(|(i, (name, centroid_ct))| BoneState {
                    name: name.clone(),
                    colour: PALETTE[i % PALETTE.len()],
                    visible: true,
                    locked: false,
                    centroid_ct: *centroid_ct,
                    role: None,
                    poses: vec![None; frame_count],
                })
                .collect(),
            selected: (!bones.is_empty()).then_some(0),
            ..Self::default()
        }
    }

    /// A copy of the study name, frame count and rate, bones, selection, current frame and
    /// revision, without the undo history and the comparison poses: what the plots' series are
    /// computed from on their own thread.
    pub fn poses_snapshot(&self) -> Self {
        Self {
            study_name: self.study_name.clone(),
            frame_count: self.frame_count,
            frame_rate_hz: self.frame_rate_hz,
            bones: self.bones.clone(),
            selected: self.selected,
            current_frame: self.current_frame,
            revision: self.revision,
            ..Self::default()
        }
    }

    /// The index of the first bone with `role`.
    pub fn bone_with_role(&self, role: BoneRole) -> Option<usize> {
        self.bones
            .iter()
            .position(|b| b.role.map(|a| a.role) == Some(role))
    }

    /// The role of bone `bone`, if it has one.
    pub fn role(&self, bone: usize) -> Option<BoneRole> {
        self.bones.get(bone)?.role.map(|a| a.role)
    }

    /// Every bone's role as the kinematics code takes them (bone name -> role).
    pub fn roles(&self) -> BTreeMap<String, BoneRole> {
        self.bones
            .iter()
            .filter_map(|b| Some((b.name.clone(), b.role?.role)))
            .collect()
    }

    /// Sets the role of bone `bone` as given by the user; a change counts as an edit (the
    /// plots recompute, the project is unsaved).
    pub fn set_role(&mut self, bone: usize, role: BoneRole) {
        if let Some(b) = self.bones.get_mut(bone) {
            b.role = Some(RoleAssignment {
                role,
                guessed: false,
            });
            self.revision += 1;
        }
    }

    /// The index of the bone called `name`.
    pub fn bone_index(&self, name: &str) -> Option<usize> {
        self.bones.iter().position(|b| b.name == name)
    }

    /// The pose of bone `bone` shown in `frame` (see [`BoneState::shown`]).
    pub fn pose_at(&self, bone: usize, frame: usize) -> Option<Pose> {
        self.bones.get(bone)?.shown(frame).map(|p| p.pose)
    }

    /// Time of `frame` (s) at the acquisition rate.
    pub fn time_s(&self, frame: usize) -> f64 {
        frame as f64 / self.frame_rate_hz.max(f64::MIN_POSITIVE)
    }

    /// Moves to `frame`, clamped to the study.
    pub fn set_frame(&mut self, frame: usize) {
        self.current_frame = frame.min(self.frame_count.saturating_sub(1));
    }

    /// Replaces the entry of `bone` in `frame` without recording it (loading, tracking).
    fn put(&mut self, bone: usize, frame: usize, entry: Option<FramePose>) {
        if let Some(slot) = self
            .bones
            .get_mut(bone)
            .and_then(|b| b.poses.get_mut(frame))
        {
            *slot = entry;
            self.revision += 1;
        }
    }

    /// Replaces the entry of `bone` in `frame` as loaded from a project (not an edit: not
    /// undoable); frames outside the study are ignored.
    pub fn restore(&mut self, bone: usize, frame: usize, entry: Option<FramePose>) {
        self.put(bone, frame, entry);
    }

    /// Sets a start pose (loaded, not an edit: not undoable, no status).
    pub fn set_initial_pose(&mut self, bone: usize, frame: usize, pose: Pose) {
        self.put(bone, frame, Some(FramePose::edited(pose)));
    }

    /// Replaces the entry of `bone` in `frame` by `after` and records the edit; `continuing`
    /// merges it into the gesture in progress (see [`UndoStack::push`]). Locked bones and
    /// frames outside the study are left alone; returns whether the edit was made.
    pub fn edit(
        &mut self,
        bone: usize,
        frame: usize,
        after: Option<FramePose>,
        continuing: bool,
    ) -> bool {
        let Some(b) = self.bones.get(bone) else {
            return false;
        };
        if b.locked || frame >= b.poses.len() {
            return false;
        }
        let before = b.poses[frame];
        if before == after {
            return false;
        }
        self.put(bone, frame, after);
        self.undo.push(
            PoseEdit {
                bone,
                frame,
                before,
                after,
            },
            continuing,
        );
        true
    }

    /// Sets the pose of `bone` in the current frame by hand, keeping a keyframe a keyframe.
    pub fn edit_pose(&mut self, bone: usize, pose: Pose, continuing: bool) -> bool {
        let frame = self.current_frame;
        let keyframe = self
            .bones
            .get(bone)
            .and_then(|b| b.poses.get(frame).copied().flatten())
            .is_some_and(|p| p.status == Some(FrameStatus::Keyframe));
        let entry = FramePose::with_status(pose, keyframe.then_some(FrameStatus::Keyframe));
        self.edit(bone, frame, Some(entry), continuing)
    }

    /// Moves the selected bone in the current frame by `delta` (see [`moved`]), starting from
    /// the pose it shows there.
    pub fn nudge_selected(&mut self, delta: &[f64; 6]) -> bool {
        let Some(bone) = self.selected else {
            return false;
        };
        let Some(pose) = self.pose_at(bone, self.current_frame) else {
            return false;
        };
        let centroid = self.bones[bone].centroid_ct;
        self.edit_pose(bone, moved(&pose, centroid, delta), false)
    }

    /// Makes the shown pose of `bone` in the current frame a keyframe (`true`) or turns the
    /// frame's keyframe back into a hand-set pose (`false`).
    pub fn set_keyframe(&mut self, bone: usize, keyframe: bool) -> bool {
        let frame = self.current_frame;
        let Some(pose) = self.pose_at(bone, frame) else {
            return false;
        };
        let own = self.bones[bone].poses.get(frame).copied().flatten();
        let entry = if keyframe {
            FramePose::with_status(pose, Some(FrameStatus::Keyframe))
        } else {
            match own {
                Some(p) if p.status == Some(FrameStatus::Keyframe) => FramePose::edited(p.pose),
                _ => return false,
            }
        };
        self.edit(bone, frame, Some(entry), false)
    }

    /// Undoes the newest edit; returns whether there was one.
    pub fn undo(&mut self) -> bool {
        let Some(e) = self.undo.undo() else {
            return false;
        };
        self.put(e.bone, e.frame, e.before);
        self.current_frame = e.frame;
        true
    }

    /// Redoes the newest undone edit; returns whether there was one.
    pub fn redo(&mut self) -> bool {
        let Some(e) = self.undo.redo() else {
            return false;
        };
        self.put(e.bone, e.frame, e.after);
        self.current_frame = e.frame;
        true
    }

    /// Stores a tracker result. Keyframes set by the user stay as they are.
    pub fn apply_result(&mut self, bone: usize, result: &FrameResult) {
        let own = self
            .bones
            .get(bone)
            .and_then(|b| b.poses.get(result.frame).copied().flatten());
        if own.is_some_and(|p| p.status == Some(FrameStatus::Keyframe)) {
            return;
        }
        self.put(bone, result.frame, Some(FramePose::of_result(result)));
    }

    /// The keyframes of every bone (frame -> pose), for a tracking job.
    pub fn keyframes(&self) -> BTreeMap<String, BTreeMap<usize, Pose>> {
        self.bones
            .iter()
            .map(|b| {
                let frames = b
                    .frames_with(FrameStatus::Keyframe)
                    .filter_map(|f| b.poses[f].map(|p| (f, p.pose)))
                    .collect();
                (b.name.clone(), frames)
            })
            .collect()
    }

    /// The next frame after the current one (wrapping around) where any bone is suspect or
    /// failed.
    pub fn next_suspect(&self) -> Option<usize> {
        let flagged = |f: usize| {
            self.bones.iter().any(|b| {
                b.poses[f].is_some_and(|p| {
                    matches!(p.status, Some(FrameStatus::Suspect | FrameStatus::Failed))
                })
            })
        };
        let n = self.frame_count;
        (1..=n)
            .map(|k| (self.current_frame + k) % n)
            .find(|&f| flagged(f))
    }

    /// Every bone's own entries as a pose table (frame order, bones in study order) with
    /// `cost`, `status`, `reason` and the [`SD_COLUMNS`] (empty when unknown; status `manual`
    /// for hand-set poses), as `biplane track` names them.
    pub fn pose_table(&self) -> PoseTable {
        let mut rows = Vec::new();
        for frame in 0..self.frame_count {
            for b in &self.bones {
                if let Some(p) = b.poses[frame] {
                    let mut extra = vec![
                        p.cost.map(|c| c.to_string()).unwrap_or_default(),
                        p.status.map_or("manual", FrameStatus::as_str).to_string(),
                        p.doubt.map(|d| d.to_string()).unwrap_or_default(),
                    ];
                    extra.extend(
                        p.uncertainty
                            .map_or_else(|| vec![String::new(); 6], |u| u.csv_fields()),
                    );
                    rows.push(PoseRecord {
                        frame,
                        time_s: self.time_s(frame),
                        bone: b.name.clone(),
                        pose: p.pose,
                        extra,
                    });
                }
            }
        }
        let mut extra_columns = vec!["cost".into(), "status".into(), "reason".into()];
        extra_columns.extend(SD_COLUMNS.iter().map(|c| c.to_string()));
        PoseTable {
            extra_columns,
            rows,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comparison_poses_load_from_an_xmalab_export() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("RigidBody001_radius_transformation.csv");
        let header: Vec<String> = ["R11", "R12", "R13", "01", "R21", "R22", "R23", "02"]
            .iter()
            .chain(&["R31", "R32", "R33", "03", "TX", "TY", "TZ", "1"])
            .map(|s| format!("radius_{s}"))
            .collect();
        let row = "1,0,0,0,0,1,0,0,0,0,1,0,10,20,30,1";
        std::fs::write(&path, format!("{}\n{row}\n", header.join(","))).unwrap();
        let c = Comparison::load(&path).unwrap();
        assert_eq!(
            c.pose("radius", 0).unwrap().translation,
            DVec3::new(10.0, 20.0, 30.0)
        );
        let junk = dir.path().join("junk.csv");
        std::fs::write(&junk, "a,b\n").unwrap();
        assert!(
            Comparison::load(&junk)
                .unwrap_err()
                .to_string()
                .contains("junk.csv")
        );
    }

    fn state() -> AppState {
        let mut s = AppState::new(
            "t",
            5,
            10.0,
            &[
                ("a".into(), DVec3::new(0.0, 0.0, 10.0)),
                ("b".into(), DVec3::ZERO),
            ],
        );
        s.set_initial_pose(0, 0, Pose::from_translation(DVec3::new(1.0, 2.0, 3.0)));
        s
    }

    #[test]
    fn a_frame_without_its_own_pose_shows_the_nearest_earlier_then_later() {
        let mut s = state();
        assert_eq!(s.pose_at(0, 4), s.pose_at(0, 0));
        s.set_initial_pose(0, 2, Pose::IDENTITY);
        assert_eq!(s.pose_at(0, 1), s.pose_at(0, 0));
        assert_eq!(s.pose_at(0, 3), Some(Pose::IDENTITY));
        s.set_initial_pose(1, 3, Pose::IDENTITY);
        assert_eq!(s.pose_at(1, 0), Some(Pose::IDENTITY));
        assert_eq!(s.pose_at(1, 9), Some(Pose::IDENTITY));
    }

    #[test]
    fn nudges_move_about_the_centroid_and_undo_restores_exactly() {
        let mut s = state();
        s.set_frame(2);
        let start = s.pose_at(0, 2).unwrap();
        let c = s.bones[0].centroid_ct;
        assert!(s.nudge_selected(&[0.0, 0.0, 7.0, 0.0, 0.0, 0.0]));
        let p = s.pose_at(0, 2).unwrap();
        assert!((p.apply(c) - start.apply(c)).length() < 1e-9);
        assert!((start.rotation_angle_to_deg(&p) - 7.0).abs() < 1e-9);
        assert!(s.nudge_selected(&[0.0, 0.0, 0.0, 0.5, 0.0, 0.0]));
        assert!(s.undo() && s.undo());
        assert_eq!(s.bones[0].poses[2], None);
        assert_eq!(s.pose_at(0, 2), Some(start));
        assert!(s.redo());
        assert_eq!(s.pose_at(0, 2), Some(p));
    }

    #[test]
    fn dof_round_trip_and_locked_bones_ignore_edits() {
        let s = state();
        let pose = moved(
            &s.pose_at(0, 0).unwrap(),
            s.bones[0].centroid_ct,
            &[3.0, -4.0, 5.0, 1.0, 2.0, 3.0],
        );
        let back = dof_to_pose(
            &pose_to_dof(&pose, s.bones[0].centroid_ct),
            s.bones[0].centroid_ct,
        );
        assert!(back.matrix().abs_diff_eq(pose.matrix(), 1e-9));
        let mut s = state();
        s.bones[0].locked = true;
        assert!(!s.nudge_selected(&[1.0; 6]));
        assert!(!s.undo.can_undo());
    }

    #[test]
    fn keyframes_survive_tracking_and_suspects_are_found_in_order() {
        let mut s = state();
        s.set_frame(1);
        assert!(s.set_keyframe(0, true));
        let result = |frame, status| FrameResult::fixture(frame, status, None);
        s.apply_result(0, &result(1, FrameStatus::Converged));
        s.apply_result(0, &result(3, FrameStatus::Suspect));
        s.apply_result(1, &result(0, FrameStatus::Failed));
        assert_eq!(
            s.bones[0].poses[1].unwrap().status,
            Some(FrameStatus::Keyframe)
        );
        assert_eq!(
            s.keyframes()["a"].keys().copied().collect::<Vec<_>>(),
            vec![1]
        );
        assert_eq!(s.next_suspect(), Some(3));
        s.set_frame(3);
        assert_eq!(s.next_suspect(), Some(0));
        let table = s.pose_table();
        assert_eq!(table.rows.len(), 4);
        assert_eq!(table.extra(&table.rows[0], "status"), Some("manual"));
        s.set_frame(1);
        assert!(s.set_keyframe(0, false));
        assert_eq!(s.bones[0].poses[1].unwrap().status, None);
    }

    #[test]
    fn difference_of_a_known_offset_and_turn() {
        let c = DVec3::new(10.0, 0.0, 0.0);
        let a = Pose::from_translation(DVec3::new(1.0, 2.0, 3.0));
        // 3 degrees about Z through the centroid's lab position, then 2 mm along Y.
        let b = Pose::from_translation(DVec3::new(0.0, 2.0, 0.0))
            .then_after(&Pose::rotation_about(
                DVec3::Z,
                3f64.to_radians(),
                a.apply(c),
            ))
            .then_after(&a);
        let (deg, mm) = pose_difference(&a, &b, c);
        assert!((deg - 3.0).abs() < 1e-9, "{deg}");
        assert!((mm - 2.0).abs() < 1e-9, "{mm}");
    }
}
