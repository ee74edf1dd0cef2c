//! Undo and redo of pose edits: every change of a bone's pose in a frame (gizmo drag, key
//! nudge, numeric entry, keyframe set or clear, refinement accepted) is one [`PoseEdit`] that
//! remembers the entry before and after, so undo restores the earlier entry exactly (bit for
//! bit, not by applying an inverse motion). A continuous gesture (one gizmo drag, one drag of a
//! number) is merged into a single edit.

use super::state::FramePose;

/// The most edits kept; older ones are forgotten first.
pub const UNDO_LIMIT: usize = 500;

/// One change of one bone's entry in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseEdit {
    /// Index of the bone in [`super::state::AppState::bones`].
    pub bone: usize,
    /// Frame index.
    pub frame: usize,
    /// The entry before the edit (`None`: the frame had no entry of its own).
    pub before: Option<FramePose>,
    /// The entry after the edit.
    pub after: Option<FramePose>,
}

/// The undo and redo stacks.
#[derive(Debug, Default)]
pub struct UndoStack {
    done: Vec<PoseEdit>,
    undone: Vec<PoseEdit>,
    /// Whether the newest edit is a gesture still in progress (later pushes of the same bone
    /// and frame merge into it).
    open: bool,
}

impl UndoStack {
    /// Records `edit`. With `continuing` set and an open gesture on the same bone and frame,
    /// the edit is merged into it (keeping the first `before`); otherwise it is a new entry,
    /// open when `continuing`. Any redo history is dropped.
    pub fn push(&mut self, edit: PoseEdit, continuing: bool) {
        self.undone.clear();
        if continuing
            && self.open
            && let Some(top) = self.done.last_mut()
            && top.bone == edit.bone
            && top.frame == edit.frame
        {
            top.after = edit.after;
            return;
        }
        self.done.push(edit);
        if self.done.len() > UNDO_LIMIT {
            self.done.remove(0);
        }
        self.open = continuing;
    }

    /// Ends the gesture in progress, so the next push starts a new edit.
    pub fn close(&mut self) {
        self.open = false;
    }

    /// Takes the newest edit for undoing (its `before` is to be restored).
    pub fn undo(&mut self) -> Option<PoseEdit> {
        self.open = false;
        let edit = self.done.pop()?;
        self.undone.push(edit.clone());
        Some(edit)
    }

    /// Takes the newest undone edit for redoing (its `after` is to be restored).
    pub fn redo(&mut self) -> Option<PoseEdit> {
        self.open = false;
        let edit = self.undone.pop()?;
        self.done.push(edit.clone());
        Some(edit)
    }

    /// Whether there is something to undo.
    pub fn can_undo(&self) -> bool {
        !self.done.is_empty()
    }

    /// Whether there is something to redo.
    pub fn can_redo(&self) -> bool {
        !self.undone.is_empty()
    }

    /// Forgets everything (a new study was opened).
    pub fn clear(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Pose;
    use glam::DVec3;

    fn entry(x: f64) -> Option<FramePose> {
        Some(FramePose::edited(Pose::from_translation(DVec3::new(
            x, 0.0, 0.0,
        ))))
    }

    fn edit(frame: usize, before: f64, after: f64) -> PoseEdit {
        PoseEdit {
            bone: 0,
            frame,
            before: entry(before),
            after: entry(after),
        }
    }

    #[test]
    fn a_gesture_merges_and_keeps_its_first_before() {
        let mut u = UndoStack::default();
        u.push(edit(3, 0.0, 1.0), true);
        u.push(edit(3, 1.0, 2.0), true);
        u.close();
        u.push(edit(3, 2.0, 3.0), true);
        let last = u.undo().unwrap();
        assert_eq!((last.before, last.after), (entry(2.0), entry(3.0)));
        let first = u.undo().unwrap();
        assert_eq!((first.before, first.after), (entry(0.0), entry(2.0)));
        assert!(!u.can_undo());
        assert_eq!(u.redo().unwrap().after, entry(2.0));
    }

    #[test]
    fn another_frame_or_a_single_step_does_not_merge_and_push_drops_redo() {
        let mut u = UndoStack::default();
        u.push(edit(1, 0.0, 1.0), true);
        u.push(edit(2, 0.0, 1.0), true);
        u.push(edit(2, 1.0, 5.0), false);
        u.push(edit(2, 5.0, 6.0), false);
        assert_eq!(u.done.len(), 4);
        u.undo();
        assert!(u.can_redo());
        u.push(edit(2, 5.0, 7.0), false);
        assert!(!u.can_redo());
    }
}
