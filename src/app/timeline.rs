//! The timeline: a scrubber over all frames with the frame number and time, play/pause at the
//! acquisition rate, step buttons, "next suspect" navigation, and markers per frame, the worst
//! of its bones': failed (red, tall), suspect (orange, tall), keyframe (yellow diamond), and
//! tracked (short) coloured by how certain the tracker was: green while every standard
//! deviation of every tracked bone is below half its suspect limit, shading to orange as the
//! largest share of its limit nears 1 ([`certainty_colour`]), grey where no bone's
//! uncertainty was estimated (older projects, estimates turned off).

use egui::{Color32, Pos2, Rect, Sense, Stroke, pos2, vec2};

use crate::track::FrameStatus;

use super::review::{SdLimits, certainty_colour};
use super::state::AppState;

/// Marker colours (tracked frames: [`certainty_colour`]).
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

/// What a frame's marker shows, in order of increasing concern (the derived order ranks
/// them: a larger share of the limit ranks above a smaller one, any share above none).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
enum Marker {
    /// Tracked, with the largest share of its suspect limit of any bone's deviation (`None`:
    /// no bone's was estimated).
    Tracked(Option<f64>),
    /// A keyframe.
    Keyframe,
    /// Suspect.
    Suspect,
    /// Failed.
    Failed,
}

impl Marker {
    fn colour(self) -> Color32 {
        match self {
            Self::Tracked(ratio) => certainty_colour(ratio),
            Self::Keyframe => KEYFRAME,
            Self::Suspect => SUSPECT,
            Self::Failed => FAILED,
        }
    }
}

/// The worst status any bone has in `frame` (failed over suspect over keyframe over tracked);
/// a tracked frame carries the least certain bone's share of its limit.
fn frame_marker(state: &AppState, frame: usize, limits: SdLimits) -> Option<Marker> {
    let mut worst: Option<Marker> = None;
    for b in &state.bones {
        let Some(p) = b.poses[frame] else {
            continue;
        };
        let marker = match p.status {
            Some(FrameStatus::Failed) => Marker::Failed,
            Some(FrameStatus::Suspect) => Marker::Suspect,
            Some(FrameStatus::Keyframe) => Marker::Keyframe,
            Some(FrameStatus::Converged) => {
                Marker::Tracked(p.uncertainty.and_then(|u| limits.ratio(&u)))
            }
            None => continue,
        };
        // `None < Some(_)`: an estimated bone's share wins over a bone without one.
        if worst.is_none_or(|w| marker > w) {
            worst = Some(marker);
        }
    }
    worst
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
    /// dislocation / subluxation episode) as red bands; tracked frames are shaded by their
    /// deviations against `limits`.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        state: &mut AppState,
        events: &[(usize, usize)],
        limits: SdLimits,
    ) {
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
            let swatch = |ui: &mut egui::Ui, c: Color32| {
                let (r, _) = ui.allocate_exact_size(vec2(10.0, 10.0), Sense::hover());
                ui.painter().rect_filled(r, 2.0, c);
            };
            for ratio in [0.5, 0.75, 1.0] {
                swatch(ui, certainty_colour(Some(ratio)));
            }
            ui.label("tracked: SD below 1/2 .. at the limit")
                .on_hover_text(format!(
                    "the largest standard deviation of the frame's tracked bones as a share of \
                 the suspect limit ({} deg, {} mm); grey: no estimate",
                    limits.deg, limits.mm
                ));
            for (c, what) in [
                (KEYFRAME, "keyframe"),
                (SUSPECT, "suspect"),
                (FAILED, "failed"),
            ] {
                swatch(ui, c);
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
            let Some(marker) = frame_marker(state, f, limits) else {
                continue;
            };
            let c = marker.colour();
            let x = x_of(f);
            if marker == Marker::Keyframe {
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
                let tall = !matches!(marker, Marker::Tracked(_));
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

    #[test]
    fn a_frame_shows_its_worst_bone_and_the_least_certain_tracked_one() {
        use crate::track::FrameResult;
        let bones = [
            ("a".into(), glam::DVec3::ZERO),
            ("b".into(), glam::DVec3::ZERO),
        ];
        let mut s = AppState::new("t", 4, 10.0, &bones);
        let result = |frame, status, sd: Option<f64>| {
            FrameResult::fixture(frame, status, sd.map(|v| [v; 6]))
        };
        let limits = SdLimits { deg: 2.0, mm: 2.0 };
        s.apply_result(0, &result(0, FrameStatus::Converged, Some(0.4)));
        s.apply_result(1, &result(0, FrameStatus::Converged, Some(1.6)));
        s.apply_result(0, &result(1, FrameStatus::Converged, None));
        s.apply_result(1, &result(1, FrameStatus::Converged, Some(0.4)));
        s.apply_result(0, &result(2, FrameStatus::Converged, None));
        s.apply_result(0, &result(3, FrameStatus::Converged, Some(0.4)));
        s.apply_result(1, &result(3, FrameStatus::Suspect, Some(3.0)));
        let marker = |f| frame_marker(&s, f, limits);
        assert_eq!(marker(0), Some(Marker::Tracked(Some(0.8))));
        assert_eq!(marker(1), Some(Marker::Tracked(Some(0.2))));
        assert_eq!(marker(2), Some(Marker::Tracked(None)));
        assert_eq!(marker(3), Some(Marker::Suspect));
        assert_eq!(marker(2).map(Marker::colour), Some(certainty_colour(None)));
    }
}
