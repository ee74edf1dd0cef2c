//! Undo and redo of edits, whatever they edit: the app keeps every change of a bone's pose in a
//! frame (gizmo drag, key nudge, numeric entry, keyframe set or clear, refinement accepted) as
//! one [`super::state::PoseEdit`] that remembers the entry before and after, so undo restores
//! the earlier entry exactly (bit for bit, not by applying an inverse motion). A continuous
//! gesture (one gizmo drag, one drag of a number) is merged into a single edit ([`Edit::merge`]).

/// The most edits kept; older ones are forgotten first.
pub const UNDO_LIMIT: usize = 500;

/// An edit the stack can hold.
pub trait Edit: Clone {
    /// Merges `later`, the next step of the same gesture, into `self` (keeping the first
    /// `before`) when both edit the same thing; returns whether it did.
    fn merge(&mut self, later: &Self) -> bool;
}

/// The undo and redo stacks.
#[derive(Debug)]
pub struct UndoStack<E> {
    done: Vec<E>,
    undone: Vec<E>,
    /// Whether the newest edit is a gesture still in progress (later pushes that
    /// [`Edit::merge`] accepts merge into it).
    open: bool,
}

impl<E> Default for UndoStack<E> {
    fn default() -> Self {
        Self {
            done: Vec::new(),
            undone: Vec::new(),
            open: false,
        }
    }
}

impl<E: Edit> UndoStack<E> {
    /// Records `edit`. With `continuing` set and an open gesture that `edit` merges into (see
    /// [`Edit::merge`]), it is merged; otherwise it is a new entry, open when `continuing`. Any
    /// redo history is dropped.
    pub fn push(&mut self, edit: E, continuing: bool) {
        self.undone.clear();
        if continuing
            && self.open
            && let Some(top) = self.done.last_mut()
            && top.merge(&edit)
        {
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
    pub fn undo(&mut self) -> Option<E> {
        self.open = false;
        let edit = self.done.pop()?;
        self.undone.push(edit.clone());
        Some(edit)
    }

    /// Takes the newest undone edit for redoing (its `after` is to be restored).
    pub fn redo(&mut self) -> Option<E> {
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
    use crate::app::state::{FramePose, PoseEdit};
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
