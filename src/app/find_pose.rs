//! The Find pose section: the first pose of the selected bone (or of every unlocked bone,
//! largest first, each one found modelled in the search of the next) in the current frame,
//! found by the worker ([`crate::track::init::run::FrameSearch`], `docs/INIT.md`) without a
//! start pose; optionally from one click per view at the bone's centre (a click mode like the
//! landmark pick's, the clicks drawn as markers until cleared). While it runs: a progress bar
//! and a Cancel button. Then each bone's distinct candidates, best first, with their costs and
//! an "ambiguous" warning when the two best are too close in cost: hovering a row previews its
//! pose in the overlays of every view, a click takes it as the bone's pose in that frame (one
//! undoable edit), Escape or Close dismisses the list and leaves the poses as they are.

use std::time::Instant;

use egui::{Color32, Stroke};
use glam::DVec2;

use crate::model::Pose;
use crate::track::init::{Clicks, Found, InitOptions};

use super::state::AppState;
use super::worker::{FindPoseJob, WorkerCommand};
use super::{BiplaneApp, RunKind, Session, image_to_screen};

/// Colour of the click markers and of the click-mode prompt.
const CLICK_COLOUR: Color32 = Color32::from_rgb(255, 90, 220);

/// Colour of the ambiguity warning.
const WARNING: Color32 = Color32::from_rgb(255, 200, 90);

/// The views whose clicks the search reads (the first two).
const CLICKED_VIEWS: usize = 2;

/// One bone's candidates.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundBone {
    /// The bone's index in [`AppState::bones`].
    pub bone: usize,
    /// Its name.
    pub name: String,
    /// The search's result: distinct candidates, best first, and their margin.
    pub found: Found,
    /// The candidate taken as the bone's pose, once one is.
    pub taken: Option<usize>,
    /// Warnings on the best candidate against the bones placed before it (one of two
    /// side-by-side bones turned end to end).
    pub warnings: Vec<String>,
}

/// The candidates of a search, until dismissed.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundList {
    /// The frame searched.
    pub frame: usize,
    /// The bones, in the order found.
    pub bones: Vec<FoundBone>,
}

/// The Find pose section's state.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FindPosePanel {
    /// Whether clicks in the views place the bone's centre.
    pub clicking: bool,
    /// The click in each of the first two views (full-resolution px).
    pub clicks: [Option<DVec2>; CLICKED_VIEWS],
    /// The bone and frame the clicks were made for (they are dropped when either changes).
    clicks_for: Option<(usize, usize)>,
    /// The search options.
    pub options: InitOptions,
    /// Whether the other bones are modelled at their current poses.
    pub model_others: bool,
    /// The search in progress: bone, stage and the fraction of it done.
    progress: Option<(String, String, f32)>,
    /// Bones searched by the run in progress.
    searching: usize,
    /// The candidates found, until dismissed.
    pub list: Option<FoundList>,
    /// The row under the pointer: index in [`FoundList::bones`], candidate.
    hovered: Option<(usize, usize)>,
    /// The outcome of the last search (its error, when it failed).
    pub message: String,
}

impl FindPosePanel {
    /// The section as it starts: no clicks, the default search, other bones modelled.
    pub fn new() -> Self {
        Self {
            model_others: true,
            ..Self::default()
        }
    }

    /// The clicks as the search takes them, for `views` views: each view's click, or none in
    /// any view when not every one of the first two has its click.
    pub fn search_clicks(&self, views: usize) -> Clicks {
        let mut per_view = vec![Vec::new(); views];
        if self.clicks.iter().all(Option::is_some) {
            for (v, px) in self.clicks.iter().enumerate().take(views) {
                per_view[v].extend(*px);
            }
        }
        Clicks { per_view }
    }

    /// Whether some but not all of the first two views have their click.
    fn clicks_incomplete(&self) -> bool {
        let n = self.clicks.iter().flatten().count();
        n > 0 && n < CLICKED_VIEWS
    }

    /// Whether any view has a click.
    fn has_clicks(&self) -> bool {
        self.clicks.iter().any(Option::is_some)
    }

    /// Drops the clicks.
    fn clear_clicks(&mut self) {
        self.clicks = [None; CLICKED_VIEWS];
        self.clicks_for = None;
    }

    /// A click at image pixel `px` of view `view` while clicking, for `bone` in `frame`: the
    /// view's click (replacing an earlier one); clicking ends once both views have theirs.
    fn click(&mut self, view: usize, px: DVec2, bone: usize, frame: usize) {
        if !self.clicking || view >= CLICKED_VIEWS {
            return;
        }
        self.clicks[view] = Some(px);
        self.clicks_for = Some((bone, frame));
        if self.clicks.iter().all(Option::is_some) {
            self.clicking = false;
        }
    }

    /// Closes the candidate list without changing any pose.
    pub fn dismiss(&mut self) {
        self.list = None;
        self.hovered = None;
    }

    /// The pose previewed in `frame`: the hovered candidate's, with its bone.
    pub fn preview(&self, frame: usize) -> Option<(usize, Pose)> {
        let list = self.list.as_ref().filter(|l| l.frame == frame)?;
        let (b, k) = self.hovered?;
        let bone = list.bones.get(b)?;
        Some((bone.bone, bone.found.candidates.get(k)?.pose))
    }

    /// Whether a search is running.
    pub fn is_searching(&self) -> bool {
        self.progress.is_some()
    }

    /// A search of `bones` bones started.
    fn started(&mut self, bones: usize) {
        self.dismiss();
        self.message.clear();
        self.searching = bones;
        self.progress = Some((String::new(), "starting".into(), 0.0));
    }

    /// The worker's progress of the bone `bone`.
    pub(super) fn searching(&mut self, bone: String, stage: String, fraction: f32) {
        self.progress = Some((bone, stage, fraction));
    }

    /// The worker found the candidates of `bone` in `frame`.
    pub(super) fn found(
        &mut self,
        state: &AppState,
        bone: &str,
        frame: usize,
        found: Found,
        warnings: Vec<String>,
    ) {
        let Some(index) = state.bone_index(bone) else {
            return;
        };
        let list = self.list.get_or_insert_with(|| FoundList {
            frame,
            bones: Vec::new(),
        });
        list.bones.push(FoundBone {
            bone: index,
            name: bone.to_string(),
            found,
            taken: None,
            warnings,
        });
    }

    /// The search ended (`started` when it began).
    pub(super) fn finished(&mut self, started: Instant, cancelled: bool, error: Option<String>) {
        self.progress = None;
        let found = self.list.as_ref().map_or(0, |l| l.bones.len());
        let seconds = started.elapsed().as_secs_f64();
        self.message = match (error, cancelled) {
            (Some(e), _) => format!("the search stopped: {e}"),
            (None, true) => format!("cancelled after {seconds:.1} s ({found} bones found)"),
            (None, false) => format!(
                "{found} of {} bones found in {seconds:.1} s",
                self.searching
            ),
        };
    }
}

impl BiplaneApp {
    /// The Find pose section's state (clicks, options, candidates).
    pub fn find_pose_panel(&self) -> Option<&FindPosePanel> {
        self.session.as_ref().map(|s| &s.find)
    }

    /// The Find pose section's state, to change its clicks and options.
    pub fn find_pose_panel_mut(&mut self) -> Option<&mut FindPosePanel> {
        self.session.as_mut().map(|s| &mut s.find)
    }
}

impl Session {
    /// Starts the search of the selected bone (`all`: every unlocked bone) in the current
    /// frame. Returns whether it started.
    pub(super) fn find_pose(&mut self, all: bool) -> bool {
        let frame = self.state.current_frame;
        let bones: Vec<usize> = if all {
            (0..self.state.bones.len())
                .filter(|&b| !self.state.bones[b].locked)
                .collect()
        } else {
            self.state
                .selected
                .filter(|&b| !self.state.bones[b].locked)
                .into_iter()
                .collect()
        };
        if bones.is_empty() || (all && self.find.has_clicks()) {
            return false;
        }
        let fixed = if self.find.model_others {
            (0..self.state.bones.len())
                .filter(|b| !bones.contains(b))
                .filter_map(|b| {
                    Some((
                        self.state.bones[b].name.clone(),
                        self.state.pose_at(b, frame)?,
                    ))
                })
                .collect()
        } else {
            Vec::new()
        };
        let job = FindPoseJob {
            bones: bones
                .iter()
                .map(|&b| self.state.bones[b].name.clone())
                .collect(),
            frame,
            fixed,
            clicks: self.find.search_clicks(self.study.views.len()),
            options: self.find.options.clone(),
        };
        let count = job.bones.len();
        let started = self.start_run(WorkerCommand::FindPose(job), RunKind::FindPose);
        if started {
            self.find.started(count);
        }
        started
    }

    /// Takes candidate `k` of the list's bone `b` as that bone's pose in the list's frame (one
    /// undoable edit); the list closes once every bone in it has its pose taken.
    pub(super) fn take_candidate(&mut self, b: usize, k: usize) {
        let Some(list) = &mut self.find.list else {
            return;
        };
        let Some(entry) = list.bones.get_mut(b) else {
            return;
        };
        let Some(pose) = entry.found.candidates.get(k).map(|c| c.pose) else {
            return;
        };
        self.state.set_frame(list.frame);
        self.state.undo.close();
        if self.state.edit_pose(entry.bone, pose, false) {
            entry.taken = Some(k);
        }
        if list.bones.iter().all(|e| e.taken.is_some()) {
            self.find.dismiss();
        }
    }

    /// A click at image pixel `px` of view `view` in click mode.
    pub(super) fn find_click(&mut self, view: usize, px: DVec2) {
        if let Some(bone) = self.state.selected {
            self.find.click(view, px, bone, self.state.current_frame);
        }
    }

    /// Escape closes the candidate list, or ends the click mode.
    pub(super) fn find_pose_keys(&mut self, ui: &egui::Ui) {
        let open = self.find.list.is_some() || self.find.clicking;
        if open && ui.input_mut(|i| i.consume_key(egui::Modifiers::NONE, egui::Key::Escape)) {
            if self.find.clicking {
                self.find.clicking = false;
            } else {
                self.find.dismiss();
            }
        }
    }

    /// The Find pose section of the side panel.
    pub(super) fn find_pose_ui(&mut self, ui: &mut egui::Ui) {
        let here = self.state.selected.map(|b| (b, self.state.current_frame));
        if self.find.clicks_for.is_some() && self.find.clicks_for != here {
            self.find.clear_clicks();
        }
        let busy = self.worker.is_busy();
        let selected = self.state.selected.filter(|&b| !self.state.bones[b].locked);
        let mut start = None;
        ui.horizontal(|ui| {
            let one = ui
                .add_enabled(
                    !busy && selected.is_some() && !self.find.clicks_incomplete(),
                    egui::Button::new("Find pose"),
                )
                .on_hover_text(
                    "search the selected bone's pose in this frame without a start pose \
                     (from the clicks, when the bone is clicked in both views)",
                )
                .on_disabled_hover_text("select an unlocked bone; click it in both views or none");
            if one.clicked() {
                start = Some(false);
            }
            let all = ui
                .add_enabled(
                    !busy && !self.find.has_clicks(),
                    egui::Button::new("Find all bones"),
                )
                .on_hover_text("every unlocked bone, largest first, each found one modelled next")
                .on_disabled_hover_text("clicks place one bone: clear them to find all");
            if all.clicked() {
                start = Some(true);
            }
        });
        if let Some(all) = start {
            self.find_pose(all);
        }
        self.click_row(ui, busy);
        ui.horizontal(|ui| {
            ui.label("candidates");
            ui.add(egui::DragValue::new(&mut self.find.options.candidates).range(1..=8))
                .on_hover_text(
                    "refined poses given the full registration, each with its twin turned end \
                     to end: up to twice as many distinct ones are listed",
                );
            ui.checkbox(&mut self.find.model_others, "model the other bones")
                .on_hover_text(
                    "add the other bones' DRRs at their current poses (turn off while they are \
                     not placed yet)",
                );
        });
        self.progress_row(ui);
        if !self.find.message.is_empty() {
            ui.label(&self.find.message);
        }
        self.candidate_list(ui);
    }

    /// The click mode's button, the clicks so far and their reset.
    fn click_row(&mut self, ui: &mut egui::Ui, busy: bool) {
        let names: Vec<&str> = self
            .study
            .views
            .iter()
            .take(CLICKED_VIEWS)
            .map(|v| v.name.as_str())
            .collect();
        let find = &mut self.find;
        ui.horizontal(|ui| {
            let label = if find.clicking {
                "stop clicking"
            } else {
                "click the bone"
            };
            if ui
                .add_enabled(
                    !busy && self.state.selected.is_some() && names.len() == CLICKED_VIEWS,
                    egui::Button::new(label),
                )
                .on_hover_text("click the bone's centre once in each view")
                .clicked()
            {
                find.clicking = !find.clicking;
            }
            if ui
                .add_enabled(find.has_clicks(), egui::Button::new("clear clicks"))
                .clicked()
            {
                find.clear_clicks();
                find.clicking = false;
            }
            for (name, click) in names.iter().zip(&find.clicks) {
                ui.label(format!(
                    "{name} {}",
                    if click.is_some() { "clicked" } else { "-" }
                ));
            }
        });
        if find.clicking
            && let Some(v) = find.clicks.iter().position(Option::is_none)
            && let Some(name) = names.get(v)
        {
            ui.colored_label(CLICK_COLOUR, format!("click the bone's centre in {name}"));
        }
    }

    /// The running search's progress bar and its Cancel button.
    fn progress_row(&mut self, ui: &mut egui::Ui) {
        let Some((bone, stage, fraction)) = &self.find.progress else {
            return;
        };
        let done = self.run.as_ref().map_or(0, |r| r.done);
        let total = self.find.searching.max(1);
        let overall = (done as f32 + fraction) / total as f32;
        let text = if bone.is_empty() {
            stage.clone()
        } else {
            format!("{bone}: {stage} ({}/{total})", done + 1)
        };
        ui.horizontal(|ui| {
            if ui.button("Cancel").clicked() {
                self.worker.cancel();
            }
            ui.add(egui::ProgressBar::new(overall.clamp(0.0, 1.0)).text(text));
        });
        ui.ctx()
            .request_repaint_after(std::time::Duration::from_millis(100));
    }

    /// The candidates of each bone found: hover previews, click takes.
    fn candidate_list(&mut self, ui: &mut egui::Ui) {
        self.find.hovered = None;
        let Some(list) = &self.find.list else {
            return;
        };
        let mut take = None;
        let mut hovered = None;
        let mut close = false;
        ui.separator();
        ui.horizontal(|ui| {
            ui.strong(format!("Candidates, frame {}", list.frame));
            if ui.button("Close").on_hover_text("Esc").clicked() {
                close = true;
            }
        });
        ui.weak("hover a row: preview it in the views; click: take it");
        for (b, entry) in list.bones.iter().enumerate() {
            let found = &entry.found;
            ui.label(format!(
                "{}: {} distinct in {:.1} s",
                entry.name,
                found.candidates.len(),
                found.seconds
            ));
            if found.ambiguous()
                && let Some(m) = found.margin
            {
                ui.colored_label(WARNING, format!("ambiguous: margin {m:.3}"))
                    .on_hover_text(
                        "the two best poses are closer in cost than two registrations of one \
                         pose can differ: look at both",
                    );
            }
            for warning in &entry.warnings {
                ui.colored_label(WARNING, warning);
            }
            for (k, c) in found.candidates.iter().enumerate() {
                let taken = entry.taken == Some(k);
                let text = format!(
                    "{}.  cost {:.4}{}",
                    k + 1,
                    c.cost,
                    if taken { "  (taken)" } else { "" }
                );
                let row = ui
                    .selectable_label(taken, text)
                    .on_hover_text("hover: preview in the views; click: take this pose");
                if row.hovered() {
                    hovered = Some((b, k));
                }
                if row.clicked() {
                    take = Some((b, k));
                }
            }
        }
        self.find.hovered = hovered;
        if close {
            self.find.dismiss();
        } else if let Some((b, k)) = take {
            self.take_candidate(b, k);
        }
    }

    /// Draws the click of view `view` as a marker, and names the candidate previewed.
    pub(super) fn draw_find_pose(&self, ui: &egui::Ui, view: usize) {
        let Some(Some((rect, zoom, centre))) = self.view_layout.get(view) else {
            return;
        };
        let painter = ui.painter().with_clip_rect(*rect);
        if let Some((b, k)) = self.find.hovered
            && let Some(entry) = self.find.list.as_ref().and_then(|l| l.bones.get(b))
        {
            painter.text(
                rect.left_bottom() + egui::vec2(8.0, -8.0),
                egui::Align2::LEFT_BOTTOM,
                format!("preview: {} candidate {}", entry.name, k + 1),
                egui::FontId::proportional(14.0),
                CLICK_COLOUR,
            );
        }
        let Some(Some(px)) = self.find.clicks.get(view) else {
            return;
        };
        let at = image_to_screen(*rect, *zoom, *centre, *px);
        let stroke = Stroke::new(2.0, CLICK_COLOUR);
        painter.circle_stroke(at, 7.0, stroke);
        for d in [egui::vec2(11.0, 0.0), egui::vec2(0.0, 11.0)] {
            painter.line_segment([at - d, at + d], stroke);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clicks_count_only_once_both_views_have_theirs_and_end_the_click_mode() {
        let mut panel = FindPosePanel::new();
        panel.clicking = true;
        panel.click(0, DVec2::new(10.0, 20.0), 1, 0);
        assert!(panel.clicking && panel.clicks_incomplete());
        assert!(panel.search_clicks(2).is_empty(), "one view is not enough");
        // A second click in the same view replaces the first.
        panel.click(0, DVec2::new(12.0, 21.0), 1, 0);
        panel.click(2, DVec2::new(1.0, 1.0), 1, 0);
        panel.click(1, DVec2::new(30.0, 40.0), 1, 0);
        assert!(!panel.clicking, "both views clicked");
        let clicks = panel.search_clicks(3);
        assert_eq!(
            clicks.per_view,
            vec![
                vec![DVec2::new(12.0, 21.0)],
                vec![DVec2::new(30.0, 40.0)],
                vec![]
            ]
        );
        // Outside the click mode, clicks are ignored.
        panel.click(0, DVec2::ZERO, 1, 0);
        assert_eq!(panel.clicks[0], Some(DVec2::new(12.0, 21.0)));
        panel.clear_clicks();
        assert!(!panel.has_clicks());
    }
}
