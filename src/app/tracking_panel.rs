//! Worker runs: starting tracking and refinement runs on the worker, taking its events into
//! the state (a pose search's to the Find pose section, [`super::find_pose`]), and the
//! Tracking panel (scope, track buttons, range, the raw / smoothed trajectory toggle of
//! [`super::smoothed`], progress, cancel).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use crate::model::Pose;
use crate::track::{TrackEvent, TrackJob};

use super::state::FramePose;
use super::worker::{WorkerCommand, WorkerEvent};
use super::{AppError, BiplaneApp, Run, RunKind, Session, TrackScope, UiSettings};

/// Time the UI spends per frame taking worker events (the rest waits for the next frame).
const EVENT_BUDGET: Duration = Duration::from_millis(4);

impl BiplaneApp {
    /// Starts tracking `scope` from frame `from` to frame `to` (inclusive; backwards when
    /// `to < from`), from the poses shown in `from`. Returns whether it started.
    pub fn start_tracking(&mut self, scope: TrackScope, from: usize, to: usize) -> bool {
        self.session
            .as_mut()
            .is_some_and(|s| s.track(scope, from, to))
    }

    /// Refines the selected bone in the current frame from its current pose. Returns whether
    /// it started.
    pub fn refine_current(&mut self) -> bool {
        self.session.as_mut().is_some_and(Session::refine)
    }

    /// Whether a tracking, refinement or pose search run is in progress.
    pub fn is_tracking(&self) -> bool {
        self.session.as_ref().is_some_and(|s| s.worker.is_busy())
    }
}

impl Session {
    pub(super) fn start_run(&mut self, command: WorkerCommand, kind: RunKind) -> bool {
        let started = self.worker.start(command, self.preprocess);
        if started {
            self.run = Some(Run {
                kind,
                total: 0,
                done: 0,
                started: Instant::now(),
                current: None,
            });
        }
        started
    }

    /// Tracks `scope` from `from` to `to` (see [`BiplaneApp::start_tracking`]).
    fn track(&mut self, scope: TrackScope, from: usize, to: usize) -> bool {
        let n = self.state.frame_count.saturating_sub(1);
        let (from, to) = (from.min(n), to.min(n));
        let candidates: Vec<usize> = match scope {
            TrackScope::Selected => self.state.selected.into_iter().collect(),
            TrackScope::AllUnlocked => (0..self.state.bones.len()).collect(),
        };
        let start_poses: BTreeMap<String, Pose> = candidates
            .into_iter()
            .filter(|&b| !self.state.bones[b].locked)
            .filter_map(|b| {
                Some((
                    self.state.bones[b].name.clone(),
                    self.state.pose_at(b, from)?,
                ))
            })
            .collect();
        if start_poses.is_empty() {
            return false;
        }
        let job = TrackJob {
            bones: start_poses.keys().cloned().collect(),
            from,
            to,
            start_poses,
            keyframes: self.state.keyframes(),
            done: BTreeMap::new(),
        };
        self.start_run(WorkerCommand::Track(job), RunKind::Track)
    }

    /// Refines the selected bone in the current frame (see [`BiplaneApp::refine_current`]).
    pub(super) fn refine(&mut self) -> bool {
        let Some(bone) = self.state.selected.filter(|&b| !self.state.bones[b].locked) else {
            return false;
        };
        let frame = self.state.current_frame;
        let Some(start) = self.state.pose_at(bone, frame) else {
            return false;
        };
        let bone = self.state.bones[bone].name.clone();
        self.start_run(
            WorkerCommand::Refine { bone, frame, start },
            RunKind::Refine,
        )
    }

    pub(super) fn take_events(&mut self, errors: &mut Vec<AppError>, follow: bool) {
        for event in self.worker.take_events(EVENT_BUDGET) {
            let Some(run) = &mut self.run else {
                continue;
            };
            let event = match event {
                WorkerEvent::Track(e) => e,
                WorkerEvent::Searching {
                    bone,
                    stage,
                    fraction,
                } => {
                    self.find.searching(bone, stage, fraction);
                    continue;
                }
                WorkerEvent::Found {
                    bone,
                    frame,
                    found,
                    warnings,
                } => {
                    run.done += 1;
                    self.find.found(&self.state, &bone, frame, found, warnings);
                    continue;
                }
            };
            match event {
                TrackEvent::Started { total } => run.total = total,
                TrackEvent::Generation {
                    bone,
                    frame,
                    best_cost,
                } => {
                    if follow {
                        self.state.set_frame(frame);
                    }
                    run.current = Some((bone, frame, best_cost));
                }
                TrackEvent::FrameDone { bone, result } => {
                    run.done += 1;
                    if let Some(i) = self.state.bone_index(&bone) {
                        if run.kind == RunKind::Refine {
                            // An accepted refinement is a pose edit like any other: undoable.
                            let entry = FramePose::of_result(&result);
                            self.state.edit(i, result.frame, Some(entry), false);
                        } else {
                            self.state.apply_result(i, &result);
                        }
                    }
                    if follow {
                        self.state.set_frame(result.frame);
                    }
                }
                TrackEvent::Finished { cancelled, error } => {
                    if run.kind == RunKind::FindPose {
                        self.find.finished(run.started, cancelled, error);
                        self.run = None;
                        continue;
                    }
                    let what = if run.kind == RunKind::Refine {
                        "refinement"
                    } else {
                        "tracking"
                    };
                    self.last_run = format!(
                        "{what} {}: {} of {} bone-frames in {:.1} s",
                        if cancelled { "cancelled" } else { "finished" },
                        run.done,
                        run.total,
                        run.started.elapsed().as_secs_f64()
                    );
                    if let Some(reason) = error {
                        errors.push(AppError {
                            title: format!("The {what} stopped"),
                            file: Some(self.path.clone()),
                            reason,
                        });
                    }
                    self.run = None;
                }
            }
        }
    }

    pub(super) fn tracking_panel(&mut self, ui: &mut egui::Ui, settings: &mut UiSettings) {
        ui.horizontal(|ui| {
            ui.radio_value(
                &mut settings.scope,
                TrackScope::AllUnlocked,
                "all unlocked bones",
            );
            ui.radio_value(&mut settings.scope, TrackScope::Selected, "selected");
        });
        let busy = self.worker.is_busy();
        let n = self.state.frame_count.saturating_sub(1);
        let now = self.state.current_frame;
        let mut job = None;
        ui.horizontal(|ui| {
            if ui
                .add_enabled(!busy, egui::Button::new("<< track back"))
                .on_hover_text("from this frame to frame 0")
                .clicked()
            {
                job = Some((now, 0));
            }
            if ui
                .add_enabled(!busy, egui::Button::new("track >>"))
                .on_hover_text("from this frame to the last")
                .clicked()
            {
                job = Some((now, n));
            }
        });
        ui.horizontal(|ui| {
            ui.label("range");
            ui.add(egui::DragValue::new(&mut self.range.0).range(0..=n));
            ui.label("to");
            ui.add(egui::DragValue::new(&mut self.range.1).range(0..=n));
            if ui
                .add_enabled(!busy, egui::Button::new("track range"))
                .clicked()
            {
                job = Some(self.range);
            }
        });
        if let Some((from, to)) = job {
            self.track(settings.scope, from, to);
        }
        self.smoothed.ui(ui, self.state.revision);
        if let Some(run) = self.run.as_ref().filter(|r| r.kind != RunKind::FindPose) {
            let elapsed = run.started.elapsed().as_secs_f64();
            let per = if run.done > 0 {
                elapsed / run.done as f64
            } else {
                f64::NAN
            };
            let eta = per * run.total.saturating_sub(run.done) as f64;
            let fraction = run.done as f32 / run.total.max(1) as f32;
            let text = if run.done > 0 {
                format!(
                    "{}/{}  {per:.2} s/frame  ETA {eta:.0} s",
                    run.done, run.total
                )
            } else {
                format!("{}/{}", run.done, run.total)
            };
            // The cancel button comes first in a row of its own with the bar, and the status
            // line below is always there: nothing moves the button while a run starts (a
            // click aimed at it as the first status line appeared used to miss).
            ui.horizontal(|ui| {
                if ui.button("cancel").clicked() {
                    self.worker.cancel();
                }
                ui.add(egui::ProgressBar::new(fraction).text(text));
            });
            match &run.current {
                Some((bone, frame, cost)) => {
                    ui.label(format!("{bone}, frame {frame}: best cost {cost:.3}"))
                }
                None => ui.weak("starting"),
            };
            ui.ctx().request_repaint_after(Duration::from_millis(100));
        } else if !self.last_run.is_empty() {
            ui.label(&self.last_run);
        }
    }
}
