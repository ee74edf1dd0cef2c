//! The pose panel of the selected bone: its six DOF as numbers (rotation vector in degrees
//! about the bone centroid and the centroid's displacement in mm from its CT position, lab
//! axes; see [`super::state::pose_to_dof`]) to read or type, the nudge step sizes of the
//! keyboard, set/clear keyframe, refine, undo and redo; read-only while the views show the
//! smoothed trajectory.

use crate::track::FrameStatus;

use super::state::{AppState, dof_to_pose, pose_to_dof};

/// Step sizes of the keyboard nudges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NudgeSteps {
    /// Rotation step (deg).
    pub deg: f64,
    /// Translation step (mm).
    pub mm: f64,
}

impl Default for NudgeSteps {
    fn default() -> Self {
        Self { deg: 1.0, mm: 1.0 }
    }
}

/// The keys of the nudges: key `i` moves DOF `i % 3` (X, Y, Z); with Shift it rotates.
pub const NUDGE_KEYS: [(egui::Key, egui::Key); 3] = [
    (egui::Key::Q, egui::Key::A),
    (egui::Key::W, egui::Key::S),
    (egui::Key::E, egui::Key::D),
];

/// What the panel asks the app to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseAction {
    /// Run the registration from the current pose in this frame.
    Refine,
    /// Switch the views back to the raw trajectory (to edit it).
    ShowRaw,
}

/// Shows the panel; `busy` disables refine while the worker runs; with `smoothed_shown` (the
/// views show the smoothed trajectory) the raw pose is shown but not edited, and a button
/// switches back to the raw trajectory (the returned [`PoseAction::ShowRaw`]).
pub fn show(
    ui: &mut egui::Ui,
    state: &mut AppState,
    steps: &mut NudgeSteps,
    busy: bool,
    smoothed_shown: bool,
) -> Option<PoseAction> {
    let Some(bone) = state.selected else {
        ui.label("No bone selected.");
        return None;
    };
    let Some(pose) = state.pose_at(bone, state.current_frame) else {
        ui.label("This bone has no pose.");
        return None;
    };
    let centroid = state.bones[bone].centroid_ct;
    // A smoothed trajectory is a view of the raw poses: edits go to the raw poses, shown.
    let locked = state.bones[bone].locked || smoothed_shown;
    let mut action = None;
    if smoothed_shown {
        ui.horizontal_wrapped(|ui| {
            ui.label("raw pose; the views show the smoothed trajectory");
            if ui
                .button("show raw to edit")
                .on_hover_text("edits move the raw poses, which the views then show")
                .clicked()
            {
                action = Some(PoseAction::ShowRaw);
            }
        });
    }
    let mut dof = pose_to_dof(&pose, centroid);
    let mut changed = None;
    egui::Grid::new("dof").num_columns(4).show(ui, |ui| {
        ui.label("");
        for axis in ["X", "Y", "Z"] {
            ui.label(axis);
        }
        ui.end_row();
        for (row, (label, unit, speed)) in [("rotate", "°", 0.1), ("move", " mm", 0.1)]
            .into_iter()
            .enumerate()
        {
            ui.label(label);
            for k in 0..3 {
                // A fixed width: numbers of changing length must not resize the panel (and so
                // move the views under a drag).
                let r = ui
                    .add_enabled_ui(!locked, |ui| {
                        ui.add_sized(
                            [78.0, 20.0],
                            egui::DragValue::new(&mut dof[row * 3 + k])
                                .speed(speed)
                                .suffix(unit)
                                .fixed_decimals(2),
                        )
                    })
                    .inner;
                if r.changed() {
                    changed = Some(r.dragged());
                }
                if r.drag_stopped() || r.lost_focus() {
                    state.undo.close();
                }
            }
            ui.end_row();
        }
    });
    if let Some(continuing) = changed {
        state.edit_pose(bone, dof_to_pose(&dof, centroid), continuing);
    }
    ui.label("rotation vector about the centroid; centroid shift from CT; lab axes")
        .on_hover_text("the registration's parameter convention (optim::PoseParameters)");
    ui.horizontal(|ui| {
        ui.label("nudge");
        ui.add(
            egui::DragValue::new(&mut steps.deg)
                .speed(0.05)
                .range(0.01..=45.0)
                .suffix("°"),
        );
        ui.add(
            egui::DragValue::new(&mut steps.mm)
                .speed(0.05)
                .range(0.01..=50.0)
                .suffix(" mm"),
        );
    })
    .response
    .on_hover_text("Q/A, W/S, E/D: move +-X, Y, Z; with Shift: rotate");
    ui.horizontal(|ui| {
        let own = state.bones[bone]
            .poses
            .get(state.current_frame)
            .copied()
            .flatten();
        let is_key = own.is_some_and(|p| p.status == Some(FrameStatus::Keyframe));
        let label = if is_key {
            "clear keyframe"
        } else {
            "set keyframe"
        };
        if ui
            .add_enabled(!locked, egui::Button::new(label))
            .on_hover_text("K")
            .clicked()
        {
            state.set_keyframe(bone, !is_key);
        }
        if ui
            .add_enabled(!locked && !busy, egui::Button::new("refine this frame"))
            .on_hover_text("register the bone in this frame from its current pose (R)")
            .clicked()
        {
            action = Some(PoseAction::Refine);
        }
    });
    ui.horizontal(|ui| {
        if ui
            .add_enabled(state.undo.can_undo(), egui::Button::new("undo"))
            .on_hover_text("Ctrl+Z")
            .clicked()
        {
            state.undo();
        }
        if ui
            .add_enabled(state.undo.can_redo(), egui::Button::new("redo"))
            .on_hover_text("Ctrl+Shift+Z")
            .clicked()
        {
            state.redo();
        }
    });
    action
}
