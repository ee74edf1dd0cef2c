//! The keyboard shortcuts: what each key does to the session, and their help text.

use crate::track::FrameStatus;

use super::pose_panel::NUDGE_KEYS;
use super::{Session, UiSettings};

/// The keyboard shortcuts, as listed in the side panel.
pub(super) const KEY_HELP: &[&str] = &[
    "Q/A W/S E/D: move the bone +-X, Y, Z (mm)",
    "Shift + those: rotate about X, Y, Z (deg)",
    "Ctrl+Z / Ctrl+Shift+Z: undo / redo",
    "Left / Right: previous / next frame",
    "Space: play / pause   N: next suspect",
    "K: set / clear keyframe   R: refine this frame",
    "] / [: next / previous item of the Review list",
    "Ctrl+S: save the project",
];

impl Session {
    /// Keyboard shortcuts (only when no text field has the keyboard).
    pub(super) fn keys(&mut self, ui: &egui::Ui, settings: &UiSettings) {
        use egui::{Key, Modifiers};
        let shift_cmd = Modifiers::COMMAND | Modifiers::SHIFT;
        let pressed = |m: Modifiers, k: Key| ui.input_mut(|i| i.consume_key(m, k));
        if pressed(shift_cmd, Key::Z) || pressed(Modifiers::COMMAND, Key::Y) {
            self.state.redo();
        } else if pressed(Modifiers::COMMAND, Key::Z) {
            self.state.undo();
        }
        if pressed(Modifiers::NONE, Key::ArrowLeft) {
            self.state
                .set_frame(self.state.current_frame.saturating_sub(1));
        }
        if pressed(Modifiers::NONE, Key::ArrowRight) {
            self.state.set_frame(self.state.current_frame + 1);
        }
        if pressed(Modifiers::NONE, Key::Space) {
            self.timeline.playing = !self.timeline.playing;
        }
        if pressed(Modifiers::NONE, Key::N)
            && let Some(f) = self.state.next_suspect()
        {
            self.state.set_frame(f);
        }
        for (key, forward) in [(Key::CloseBracket, true), (Key::OpenBracket, false)] {
            if pressed(Modifiers::NONE, key) {
                self.review.step(&mut self.state, self.sd_limits, forward);
            }
        }
        // The pose edits below wait while the views show the smoothed trajectory.
        if self.smoothed.on {
            return;
        }
        if pressed(Modifiers::NONE, Key::K)
            && let Some(b) = self.state.selected
        {
            let is_key = self.state.bones[b].poses[self.state.current_frame]
                .is_some_and(|p| p.status == Some(FrameStatus::Keyframe));
            self.state.set_keyframe(b, !is_key);
        }
        if pressed(Modifiers::NONE, Key::R) && !self.worker.is_busy() {
            self.refine();
        }
        let steps = settings.steps;
        for (k, (plus, minus)) in NUDGE_KEYS.into_iter().enumerate() {
            for (key, sign) in [(plus, 1.0), (minus, -1.0)] {
                // Shift first: a plain-key check would also match the shifted press.
                let (dof, step) = if pressed(Modifiers::SHIFT, key) {
                    (k, steps.deg)
                } else if pressed(Modifiers::NONE, key) {
                    (k + 3, steps.mm)
                } else {
                    continue;
                };
                let mut delta = [0.0; 6];
                delta[dof] = sign * step;
                self.state.nudge_selected(&delta);
            }
        }
    }
}
