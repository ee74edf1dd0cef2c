//! The window's panels around the X-ray views: timeline, plots, the side panel, the Review
//! panel (once frames are tracked), the views themselves (labelled when they show the smoothed
//! trajectory), the clicks on them (a landmark pick,
//! the Find pose clicks) and the gizmo drags on them that become pose edits.

use egui::{Color32, Pos2};

use super::gizmo::{Gizmo, Handle};
use super::keys::KEY_HELP;
use super::overlay::OverlayMode;
use super::pose_panel::PoseAction;
use super::state::moved;
use super::xray_view::{GIZMO_SCREEN_PX, OverlayQuad, ViewOutput};
use super::{
    BiplaneApp, Drag, Session, UiSettings, bones_panel, filters_panel, frame_loader,
    image_to_screen, pose_panel, xray_view,
};

impl BiplaneApp {
    /// Where on screen (points) a point on `handle` of the selected bone's gizmo in view
    /// `view` was drawn last frame: the middle of an arrow, a point of a ring, the centre.
    pub fn handle_screen_pos(&self, view: usize, handle: Handle) -> Option<Pos2> {
        let s = self.session.as_ref()?;
        let (rect, zoom, centre) = (*s.view_layout.get(view)?)?;
        let g = s.gizmo(view, zoom)?;
        let px = match handle {
            Handle::Plane | Handle::Pivot => g.centre_px,
            Handle::Axis(a) => (g.centre_px + g.arrows[a]?) / 2.0,
            Handle::Ring(a) => *g.rings[a].get(g.rings[a].len() / 8)?,
        };
        Some(image_to_screen(rect, zoom, centre, px))
    }

    /// Plots the selected bone relative to the bone called `name` (`None`: the lab).
    pub fn set_plot_reference(&mut self, name: Option<&str>) {
        if let Some(s) = &mut self.session {
            s.plots
                .set_reference(name.and_then(|n| s.state.bone_index(n)));
        }
    }

    /// The kinematics report plotted (selected bone relative to the reference bone), once the
    /// plots have been drawn with a reference bone.
    pub fn kinematics_report(&self) -> Option<&crate::kinematics::report::KinematicsReport> {
        self.session.as_ref()?.plots.report()
    }
}

impl Session {
    pub(super) fn panels(&mut self, ui: &mut egui::Ui, settings: &mut UiSettings) {
        self.find_pose_keys(ui);
        egui::Panel::bottom("timeline").show(ui, |ui| {
            ui.add_space(2.0);
            let events = self.plots.event_frames();
            self.timeline
                .show(ui, &mut self.state, &events, self.sd_limits);
            ui.add_space(2.0);
        });
        self.smoothed.update(ui.ctx(), &self.study, &self.state);
        if settings.show_plots {
            egui::Panel::bottom("plots")
                .resizable(true)
                .default_size(260.0)
                .show(ui, |ui| {
                    if let Some(f) = self.plots.show(
                        ui,
                        &self.study,
                        &self.state,
                        self.landmarks.as_ref(),
                        &self.landmarks_note,
                        self.state.comparison.as_ref(),
                        self.sd_limits,
                        self.smoothed.current(self.state.revision),
                    ) {
                        self.state.set_frame(f);
                    }
                });
        }
        egui::Panel::left("side")
            .resizable(true)
            .default_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui, settings));
            });
        if settings.show_review && !self.review.items(&self.state, self.sd_limits).is_empty() {
            egui::Panel::right("review")
                .resizable(true)
                .default_size(360.0)
                .show(ui, |ui| {
                    ui.heading("Review");
                    self.review.show(ui, &mut self.state, self.sd_limits);
                });
        }
        egui::CentralPanel::default().show(ui, |ui| self.views(ui, settings));
    }

    fn side_panel(&mut self, ui: &mut egui::Ui, settings: &mut UiSettings) {
        egui::CollapsingHeader::new("Bones")
            .default_open(true)
            .show(ui, |ui| {
                if bones_panel::show(ui, &mut self.state).is_some() {
                    self.sync_roles();
                }
            });
        egui::CollapsingHeader::new("Pose")
            .default_open(true)
            .show(ui, |ui| {
                let busy = self.worker.is_busy();
                let smoothed = self.smoothed.on;
                match pose_panel::show(ui, &mut self.state, &mut settings.steps, busy, smoothed) {
                    Some(PoseAction::Refine) => {
                        self.refine();
                    }
                    Some(PoseAction::ShowRaw) => self.smoothed.on = false,
                    None => {}
                }
                self.pivot_row(ui);
            });
        egui::CollapsingHeader::new("First pose search")
            .default_open(true)
            .show(ui, |ui| self.find_pose_ui(ui));
        egui::CollapsingHeader::new("Landmarks")
            .default_open(false)
            .show(ui, |ui| self.landmarks_ui(ui));
        egui::CollapsingHeader::new("Tracking")
            .default_open(true)
            .show(ui, |ui| {
                self.tracking_panel(ui, settings);
            });
        egui::CollapsingHeader::new("X-ray filters")
            .default_open(false)
            .show(ui, |ui| {
                let busy = self.worker.is_busy();
                filters_panel::show(ui, &mut self.preprocess.filters, busy);
            });
        egui::CollapsingHeader::new("Overlay")
            .default_open(true)
            .show(ui, |ui| {
                ui.horizontal_wrapped(|ui| {
                    for m in OverlayMode::ALL {
                        ui.radio_value(&mut settings.mode, m, m.label());
                    }
                });
                ui.add(egui::Slider::new(&mut settings.opacity, 0.0..=1.0).text("opacity"));
            });
        egui::CollapsingHeader::new("Keys")
            .default_open(false)
            .show(ui, |ui| {
                for line in KEY_HELP {
                    ui.label(*line);
                }
            });
        ui.weak(&self.start_note);
    }

    /// The selected bone's gizmo pivot: where it is and a reset (Shift+drag the centre disc
    /// moves it).
    fn pivot_row(&mut self, ui: &mut egui::Ui) {
        let Some(bone) = self.state.selected else {
            return;
        };
        ui.horizontal(|ui| match self.pivots.get(&bone).copied() {
            Some(p) => {
                let off = p - self.state.bones[bone].centroid_ct;
                ui.label(format!(
                    "pivot {:+.1} {:+.1} {:+.1} mm from the centroid (CT)",
                    off.x, off.y, off.z
                ));
                if ui.button("reset pivot to centroid").clicked() {
                    self.pivots.remove(&bone);
                }
            }
            None => {
                ui.weak(
                    "rings turn about the centroid; Shift+drag the centre disc moves the pivot",
                );
            }
        });
    }

    fn views(&mut self, ui: &mut egui::Ui, settings: &mut UiSettings) {
        let count = self.study.views.len();
        let frame_index = self.state.current_frame;
        let mut outputs = vec![ViewOutput::default(); count];
        self.frames.update(frame_index);
        let mut show_view = |s: &mut Self, ui: &mut egui::Ui, v: usize| {
            // Decoding happens on the loader thread: meanwhile the last frame stays up.
            let (frame, shown_index) = match s.frames.shown(v, frame_index) {
                frame_loader::Shown::Ready(f) => (f, frame_index),
                frame_loader::Shown::Stale(i, f) => (f, i),
                frame_loader::Shown::Pending => {
                    ui.label(format!("decoding frame {frame_index}..."));
                    return;
                }
                frame_loader::Shown::Failed(e) => {
                    ui.colored_label(Color32::LIGHT_RED, e);
                    return;
                }
            };
            let zoom = s.views[v].zoom();
            let gizmo = s.gizmo(v, zoom);
            let hot = s.drag.as_ref().filter(|d| d.view == v).map(|d| d.handle);
            let quads: Vec<OverlayQuad> = s
                .textures
                .iter()
                .filter(|(view, _, _)| *view == v)
                .map(|(_, q, _)| *q)
                .collect();
            outputs[v] = s.views[v].show(ui, &frame, shown_index, &quads, gizmo.as_ref(), hot);
            s.view_layout[v] = s.views[v].layout();
            let Some((rect, _, _)) = s.view_layout[v] else {
                return;
            };
            let mut notes = Vec::new();
            if shown_index != frame_index {
                let text = format!("decoding frame {frame_index}... (showing {shown_index})");
                notes.push((text, Color32::from_rgb(255, 220, 120)));
            }
            if s.smoothed.current(s.state.revision).is_some() {
                let text = "trajectory: smoothed (SD-weighted)".to_string();
                notes.push((text, Color32::from_rgb(150, 230, 255)));
            }
            for (k, (text, colour)) in notes.into_iter().enumerate() {
                ui.painter().text(
                    rect.left_top() + egui::vec2(8.0, 8.0 + 20.0 * k as f32),
                    egui::Align2::LEFT_TOP,
                    text,
                    egui::FontId::proportional(14.0),
                    colour,
                );
            }
        };
        let room = ui.available_rect_before_wrap();
        let (rects, bar) = xray_view::split_rects(room, count, settings.split, settings.stacked);
        if let Some(bar) = bar {
            settings.split = xray_view::split_bar(ui, room, bar, settings.split, settings.stacked);
        }
        for (v, r) in rects.into_iter().enumerate() {
            ui.scope_builder(egui::UiBuilder::new().max_rect(r), |ui| {
                show_view(self, ui, v)
            });
        }
        let clicked = ui.input(|i| i.pointer.primary_clicked());
        for (v, out) in outputs.into_iter().enumerate() {
            self.gizmo_drag(v, &out);
            self.draw_comparison(ui, v);
            self.draw_landmarks(ui, v);
            self.draw_find_pose(ui, v);
            if clicked && let Some(px) = out.pointer_px {
                if self.landmarks_panel.is_picking() {
                    self.landmark_click(v, px);
                } else {
                    self.find_click(v, px);
                }
            }
        }
    }

    /// The gizmo of the selected bone in view `view` at `zoom` (screen points per pixel).
    fn gizmo(&self, view: usize, zoom: f32) -> Option<Gizmo> {
        if let Some(d) = self
            .drag
            .as_ref()
            .filter(|d| d.view == view && d.handle != Handle::Pivot)
        {
            // The dragged view keeps its start gizmo so the drag maps consistently.
            return Some(d.gizmo.clone());
        }
        let bone = self.state.selected?;
        let b = &self.state.bones[bone];
        // No gizmo on a locked bone, nor on the smoothed trajectory (a view of the raw poses).
        if b.locked || self.smoothed.on {
            return None;
        }
        let pose = self.state.pose_at(bone, self.state.current_frame)?;
        let camera = &self.study.views.get(view)?.camera;
        let pivot = self.pivots.get(&bone).copied().unwrap_or(b.centroid_ct);
        Gizmo::new(
            camera,
            &pose,
            b.centroid_ct,
            pivot,
            GIZMO_SCREEN_PX / f64::from(zoom),
        )
    }

    /// Turns a view's gizmo interaction into pose edits (one undoable edit per drag).
    fn gizmo_drag(&mut self, view: usize, out: &ViewOutput) {
        if let Some((handle, from_px)) = out.grabbed
            && let Some(bone) = self.state.selected
            && let Some(start_pose) = self.state.pose_at(bone, self.state.current_frame)
            && let Some(gizmo) = self.gizmo(view, self.views[view].zoom())
        {
            self.state.undo.close();
            self.drag = Some(Drag {
                bone,
                view,
                handle,
                from_px,
                gizmo,
                start_pose,
            });
        }
        let Some(d) = self.drag.as_ref().filter(|d| d.view == view) else {
            return;
        };
        if d.handle == Handle::Pivot
            && let Some(to) = out.drag_px
            && let Some(p) = d.gizmo.moved_pivot(d.from_px, to)
        {
            self.pivots.insert(d.bone, d.start_pose.inverse().apply(p));
        } else if let Some(to) = out.drag_px
            && let Some(delta) = d.gizmo.drag_delta(d.handle, d.from_px, to)
        {
            let centroid = self.state.bones[d.bone].centroid_ct;
            let pose = moved(&d.start_pose, centroid, &delta);
            self.state.edit_pose(d.bone, pose, true);
        }
        if out.released {
            self.drag = None;
            self.state.undo.close();
        }
    }
}
