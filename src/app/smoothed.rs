//! The app's "trajectory: raw / smoothed (SD-weighted)" toggle: with it on, the tracked bones'
//! poses are smoothed by the uncertainty-weighted smoother of `biplane smooth`
//! ([`crate::track::smooth::smooth_table`] on the app's pose table, the bones' geometry from
//! [`crate::track::smooth::file::bone_geometry`]) on a [`NewestJob`] thread, and the X-ray
//! overlays and the plots show the smoothed trajectory (the raw one faint behind it in the
//! plots). The raw poses are never touched: the smoothed ones are a copy keyed by the pose
//! revision they came from, so switching off shows the raw again exactly and any edit or newly
//! tracked frame makes the copy stale until it is recomputed (meanwhile the raw is shown).
//!
//! The bones smoothed are those with at least one frame whose standard deviations the tracker
//! estimated; the others are shown raw. A hand-set frame (no standard deviations, not a
//! keyframe) of a smoothed bone is a measurement the smoother cannot weigh: the smoother
//! refuses the table and its reason is shown in the Tracking panel.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::io::pose_csv::{PoseRecord, PoseTable};
use crate::model::{Pose, Study};
use crate::track::smooth::file::bone_geometry;
use crate::track::smooth::{BoneGeometry, SmoothError, SmoothOptions, smooth_table};
use crate::track::uncertainty::{SD_COLUMNS, Uncertainty};

use super::newest_job::NewestJob;
use super::state::{AppState, FramePose, shown_entry};

/// The smoothed copy of the poses of one revision.
#[derive(Debug, Clone, PartialEq)]
pub struct Smoothed {
    /// The smoothed pose table, in the layout of [`AppState::pose_table`] (what "Export
    /// smoothed pose CSV" writes).
    pub table: PoseTable,
    /// The bones smoothed, in study order.
    pub bones: Vec<String>,
    /// Per bone (study order), per frame: the raw entry with the smoothed pose and the
    /// smoothed standard deviations (the raw entry itself for a bone not smoothed).
    poses: Vec<Vec<Option<FramePose>>>,
}

impl Smoothed {
    /// The entry of bone `bone` shown in `frame` (its own, else the nearest earlier, else
    /// the nearest later, as for the raw poses).
    pub fn shown(&self, bone: usize, frame: usize) -> Option<&FramePose> {
        shown_entry(self.poses.get(bone)?, frame)
    }

    /// The entries of bone `bone`, one per frame.
    pub fn entries(&self, bone: usize) -> &[Option<FramePose>] {
        self.poses.get(bone).map_or(&[], Vec::as_slice)
    }
}

/// What the thread smooths: the study (for the bones' geometry) and a snapshot of the poses.
struct Request {
    study: Arc<Study>,
    state: AppState,
}

/// The toggle, the newest smoothed copy and the thread that makes it.
#[derive(Default)]
pub struct SmoothedTrajectory {
    /// Whether the views and plots show the smoothed trajectory.
    pub on: bool,
    /// The newest result, with the pose revision it was made from.
    result: Option<(u64, Result<Smoothed, String>)>,
    /// The revision last asked of the thread.
    pending: Option<u64>,
    /// The thread, started when the toggle is first switched on.
    job: Option<NewestJob<Request, Result<Smoothed, String>>>,
}

impl SmoothedTrajectory {
    /// Takes the newest result and, while on, asks for the smoothing of `state`'s poses when
    /// the result is not of their revision.
    pub fn update(&mut self, ctx: &egui::Context, study: &Arc<Study>, state: &AppState) {
        if let Some(done) = self.job.as_ref().and_then(NewestJob::latest) {
            self.result = Some(done);
        }
        let revision = state.revision;
        let shown = self.result.as_ref().map(|(r, _)| *r);
        if !self.on || shown == Some(revision) || self.pending == Some(revision) {
            return;
        }
        let request = Request {
            study: Arc::clone(study),
            state: state.poses_snapshot(),
        };
        if self.job.is_none() {
            let ctx = ctx.clone();
            let mut geometry = BTreeMap::new();
            self.job = NewestJob::spawn(
                "smoother",
                move |r: Request| smooth_state(&r.study, &r.state, &mut geometry),
                move || ctx.request_repaint(),
            )
            .ok();
        }
        match &self.job {
            Some(job) => {
                job.request(revision, request);
                self.pending = Some(revision);
            }
            // Without a thread (the system refused one) the smoothing runs here.
            None => {
                let result = smooth_state(study, &request.state, &mut BTreeMap::new());
                self.result = Some((revision, result));
            }
        }
    }

    /// The smoothed copy shown with poses of `revision`: the toggle on and its result of that
    /// revision and without error.
    pub fn current(&self, revision: u64) -> Option<&Smoothed> {
        match &self.result {
            Some((r, Ok(s))) if self.on && *r == revision => Some(s),
            _ => None,
        }
    }

    /// Whether the toggle is on and the copy of `revision` is not there yet.
    pub fn is_working(&self, revision: u64) -> bool {
        self.on && self.result.as_ref().is_none_or(|(r, _)| *r != revision)
    }

    /// Why the copy of `revision` could not be made, when it could not.
    pub fn error(&self, revision: u64) -> Option<&str> {
        match &self.result {
            Some((r, Err(e))) if self.on && *r == revision => Some(e),
            _ => None,
        }
    }

    /// The pose of bone `bone` shown in `frame`: the smoothed one when [`Self::current`],
    /// else the raw one.
    pub fn pose_at(&self, state: &AppState, bone: usize, frame: usize) -> Option<Pose> {
        match self.current(state.revision) {
            Some(s) => s.shown(bone, frame).map(|p| p.pose),
            None => state.pose_at(bone, frame),
        }
    }

    /// The toggle and its state, for the Tracking panel.
    pub fn ui(&mut self, ui: &mut egui::Ui, revision: u64) {
        ui.horizontal(|ui| {
            ui.label("trajectory:");
            ui.radio_value(&mut self.on, false, "raw");
            ui.radio_value(&mut self.on, true, "smoothed (SD-weighted)")
                .on_hover_text(
                    "the tracked bones' poses smoothed by biplane smooth's uncertainty-weighted \
                     smoother (docs/SMOOTHING.md), shown in the views and plots; the raw poses \
                     stay as they are",
                );
        });
        if !self.on {
            return;
        }
        if let Some(e) = self.error(revision) {
            ui.colored_label(egui::Color32::LIGHT_RED, format!("cannot smooth: {e}"));
        } else if let Some(s) = self.current(revision) {
            ui.label(format!(
                "showing the smoothed trajectory of {}; the raw poses stay",
                s.bones.join(", ")
            ));
        } else {
            ui.weak("smoothing... (the raw poses are shown meanwhile)");
        }
    }
}

/// The smoothed copy of `state`'s poses (see the module doc), the bones' geometry taken from
/// `geometry` or built from `study`'s bone models and kept there.
fn smooth_state(
    study: &Study,
    state: &AppState,
    geometry: &mut BTreeMap<String, BoneGeometry>,
) -> Result<Smoothed, String> {
    let bones: Vec<String> = state
        .bones
        .iter()
        .filter(|b| b.poses.iter().flatten().any(|p| p.uncertainty.is_some()))
        .map(|b| b.name.clone())
        .collect();
    if bones.is_empty() {
        return Err("no tracked frame has standard deviations yet: track some frames".into());
    }
    let missing: Vec<String> = bones
        .iter()
        .filter(|b| !geometry.contains_key(*b))
        .cloned()
        .collect();
    if !missing.is_empty() {
        geometry.extend(bone_geometry(study, &missing).map_err(|e| e.to_string())?);
    }
    let chosen: BTreeMap<String, BoneGeometry> = bones
        .iter()
        .filter_map(|b| Some((b.clone(), *geometry.get(b)?)))
        .collect();
    let (table, _) = smooth_table(&state.pose_table(), &chosen, &SmoothOptions::default())
        .map_err(|e| match e {
            SmoothError::MissingSd { bone, frame } => format!(
                "{bone} in frame {frame} was set by hand and has no standard deviations: \
                     make it a keyframe (held as it is) or track it"
            ),
            other => other.to_string(),
        })?;
    let rows: BTreeMap<(&str, usize), &PoseRecord> = table
        .rows
        .iter()
        .map(|r| ((r.bone.as_str(), r.frame), r))
        .collect();
    let poses = state
        .bones
        .iter()
        .map(|b| {
            let smoothed = bones.contains(&b.name);
            b.poses
                .iter()
                .enumerate()
                .map(|(frame, raw)| {
                    let raw = (*raw)?;
                    let row = rows.get(&(b.name.as_str(), frame)).filter(|_| smoothed);
                    Some(match row {
                        Some(r) => FramePose {
                            pose: r.pose,
                            uncertainty: Uncertainty::from_fields(
                                SD_COLUMNS.iter().map(|c| table.extra(r, c)),
                            )
                            .or(raw.uncertainty),
                            ..raw
                        },
                        None => raw,
                    })
                })
                .collect()
        })
        .collect();
    Ok(Smoothed {
        table,
        bones,
        poses,
    })
}

impl super::BiplaneApp {
    /// The smoothed trajectory shown (the toggle on and its copy of the poses as they are
    /// now made), if any.
    pub fn smoothed_trajectory(&self) -> Option<&Smoothed> {
        let s = self.session.as_ref()?;
        s.smoothed.current(s.state.revision)
    }

    /// Whether the smoothed trajectory is on but its copy of the poses as they are now is
    /// not made yet.
    pub fn is_smoothing(&self) -> bool {
        self.session
            .as_ref()
            .is_some_and(|s| s.smoothed.is_working(s.state.revision))
    }

    /// Why the smoothed trajectory of the poses as they are now could not be made.
    pub fn smoothing_error(&self) -> Option<&str> {
        let s = self.session.as_ref()?;
        s.smoothed.error(s.state.revision)
    }

    /// The pose of bone `bone` the views show in `frame`: the smoothed one while the
    /// smoothed trajectory is shown, else the raw one.
    pub fn shown_pose(&self, bone: usize, frame: usize) -> Option<Pose> {
        let s = self.session.as_ref()?;
        s.smoothed.pose_at(&s.state, bone, frame)
    }
}
