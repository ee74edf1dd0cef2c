//! The timeline: a scrubber over all frames with the frame number and time, play/pause at the
//! acquisition rate, step buttons, "next suspect" navigation, and markers per frame: tracked
//! (green), keyframe (yellow diamond), suspect (orange), failed (red).

use egui::{Color32, Pos2, Rect, Sense, Stroke, pos2, vec2};

use crate::track::FrameStatus;

use super::state::AppState;

/// Marker colours.
const TRACKED: Color32 = Color32::from_rgb(60, 170, 90);
const KEYFRAME: Color32 = Color32::from_rgb(250, 215, 60);
const SUSPECT: Color32 = Color32::from_rgb(245, 150, 40);
const FAILED: Color32 = Color32::from_rgb(230, 60, 60);

/// Playback state.
#[derive(Debug, Default)]
pub struct Timeline {
    /// Whether frames advance by themselves.
    pub playing: bool,
    /// Time accumulated towards the next frame (s).
    carry_s: f64,
}

/// The worst status any bone has in `frame` (failed over suspect over keyframe over tracked).
fn frame_marker(state: &AppState, frame: usize) -> Option<Color32> {
    let mut best: Option<(u8, Color32)> = None;
    for b in &state.bones {
        let rank = match b.poses[frame].and_then(|p| p.status) {
            Some(FrameStatus::Failed) => (4, FAILED),
            Some(FrameStatus::Suspect) => (3, SUSPECT),
            Some(FrameStatus::Keyframe) => (2, KEYFRAME),
            Some(FrameStatus::Converged) => (1, TRACKED),
            None => continue,
        };
        if best.is_none_or(|(r, _)| rank.0 > r) {
            best = Some(rank);
        }
    }
    best.map(|(_, c)| c)
}

impl Timeline {
    /// Advances playback by the frame time `dt_s` (s); returns whether the frame changed.
    pub fn advance(&mut self, state: &mut AppState, dt_s: f64) -> bool {
        if !self.playing || state.frame_count == 0 {
            return false;
        }
        self.carry_s += dt_s;
        let period = 1.0 / state.frame_rate_hz.max(1e-3);
        let mut changed = false;
        while self.carry_s >= period {
            self.carry_s -= period;
            let next = (state.current_frame + 1) % state.frame_count;
            state.set_frame(next);
            changed = true;
        }
        changed
    }

    /// Shows the controls and the scrubber, with `events` (first and last frame of each
    /// dislocation / subluxation episode) as red bands.
    pub fn show(&mut self, ui: &mut egui::Ui, state: &mut AppState, events: &[(usize, usize)]) {
        let n = state.frame_count;
        ui.horizontal(|ui| {
            if ui.button("|<").on_hover_text("first frame").clicked() {
                state.set_frame(0);
            }
            if ui
                .button("<")
                .on_hover_text("previous frame (Left)")
                .clicked()
            {
                state.set_frame(state.current_frame.saturating_sub(1));
            }
            let play = if self.playing { "pause" } else { "play" };
            if ui
                .button(play)
                .on_hover_text("play at the acquisition rate (Space)")
                .clicked()
            {
                self.playing = !self.playing;
            }
            if ui.button(">").on_hover_text("next frame (Right)").clicked() {
                state.set_frame(state.current_frame + 1);
            }
            if ui.button(">|").on_hover_text("last frame").clicked() {
                state.set_frame(n.saturating_sub(1));
            }
            ui.separator();
            ui.monospace(format!(
                "frame {:>4} / {}   t = {:.3} s   ({:.1} frames/s)",
                state.current_frame,
                n.saturating_sub(1),
                state.time_s(state.current_frame),
                state.frame_rate_hz
            ));
            ui.separator();
            let next = state.next_suspect();
            if ui
                .add_enabled(next.is_some(), egui::Button::new("next suspect"))
                .on_hover_text("jump to the next suspect or failed frame (N)")
                .clicked()
                && let Some(f) = next
            {
                state.set_frame(f);
            }
            ui.separator();
            for (c, what) in [
                (TRACKED, "tracked"),
                (KEYFRAME, "keyframe"),
                (SUSPECT, "suspect"),
                (FAILED, "failed"),
            ] {
                let (r, _) = ui.allocate_exact_size(vec2(10.0, 10.0), Sense::hover());
                ui.painter().rect_filled(r, 2.0, c);
                ui.label(what);
            }
        });
        let (rect, response) =
            ui.allocate_exact_size(vec2(ui.available_width(), 26.0), Sense::click_and_drag());
        if n == 0 {
            return;
        }
        let x_of = |f: usize| rect.left() + (f as f32 + 0.5) * rect.width() / n as f32;
        if let Some(p) = response.interact_pointer_pos()
            && (response.clicked() || response.dragged())
        {
            let f = ((p.x - rect.left()) / rect.width() * n as f32)
                .floor()
                .max(0.0) as usize;
            state.set_frame(f);
        }
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 3.0, Color32::from_gray(35));
        let w = (rect.width() / n as f32).max(1.0);
        for &(a, b) in events {
            painter.rect_filled(
                Rect::from_min_max(
                    pos2(x_of(a) - w / 2.0, rect.top()),
                    pos2(x_of(b) + w / 2.0, rect.bottom()),
                ),
                0.0,
                Color32::from_rgba_unmultiplied(230, 70, 70, 70),
            );
        }
        for f in 0..n {
            let Some(c) = frame_marker(state, f) else {
                continue;
            };
            let x = x_of(f);
            if c == KEYFRAME {
                let centre = pos2(x, rect.center().y);
                let d = 6.0;
                let diamond = vec![
                    centre + vec2(0.0, -d),
                    centre + vec2(d, 0.0),
                    centre + vec2(0.0, d),
                    centre + vec2(-d, 0.0),
                ];
                painter.add(egui::Shape::convex_polygon(
                    diamond,
                    c,
                    Stroke::new(1.0, Color32::BLACK),
                ));
            } else {
                let tall = c != TRACKED;
                let top = if tall {
                    rect.top() + 2.0
                } else {
                    rect.bottom() - 8.0
                };
                painter.rect_filled(
                    Rect::from_min_max(
                        pos2(x - w / 2.0, top),
                        pos2(x + w / 2.0, rect.bottom() - 2.0),
                    ),
                    0.0,
                    c,
                );
            }
        }
        let x = x_of(state.current_frame);
        painter.line_segment(
            [Pos2::new(x, rect.top()), Pos2::new(x, rect.bottom())],
            Stroke::new(2.5, Color32::WHITE),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn playback_advances_at_the_acquisition_rate_and_wraps() {
        let mut s = AppState::new("t", 4, 10.0, &[]);
        let mut t = Timeline::default();
        assert!(!t.advance(&mut s, 1.0), "paused");
        t.playing = true;
        assert!(!t.advance(&mut s, 0.05));
        assert!(t.advance(&mut s, 0.06));
        assert_eq!(s.current_frame, 1);
        t.advance(&mut s, 0.3);
        assert_eq!(s.current_frame, 0, "wrapped after frame 3");
    }
}
