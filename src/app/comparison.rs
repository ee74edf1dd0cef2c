//! Comparison poses in the app: a second pose CSV (the output of `biplane rsa`, a truth CSV,
//! another tracking run) loaded with File > Load comparison poses..., kept in
//! [`AppState::comparison`] and in the project file (its path). The plots draw its kinematics
//! as dashed curves ([`super::plots`]), the X-ray views mark each bone's comparison pose
//! (the centroid and its CT axes, 20 mm long) in a second colour, and the per-frame
//! difference of the selected bone (rotation angle in degrees, centroid displacement in mm)
//! is read out beside the plots.

use std::path::{Path, PathBuf};

use egui::{Color32, Stroke};
use glam::DVec3;

use crate::error::LoadError;
use crate::io::pose_csv::{PoseTable, read_pose_csv};
use crate::io::project_file::Project;
use crate::model::{Camera, Pose};

use super::state::AppState;
use super::{AppError, BiplaneApp, Session, image_to_screen};

/// Colour of the comparison markers in the X-ray views.
pub const COMPARISON_COLOUR: Color32 = Color32::from_rgb(255, 80, 255);

/// Length of the CT axes drawn at a comparison pose (mm).
const AXIS_MM: f64 = 20.0;

/// A loaded set of comparison poses (CT -> lab, mm).
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The pose CSV it was read from.
    pub path: PathBuf,
    /// Its rows (extra columns such as `fre_mm`, `beads`, `status` kept).
    pub table: PoseTable,
}

impl Comparison {
    /// Reads the pose CSV at `path`; errors name the file.
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let table = read_pose_csv(path)?;
        if table.rows.is_empty() {
            return Err(LoadError::format(path, "the pose CSV has no rows"));
        }
        Ok(Self {
            path: path.to_path_buf(),
            table,
        })
    }

    /// The comparison pose of `bone` in `frame`, if the CSV has one.
    pub fn pose(&self, bone: &str, frame: usize) -> Option<Pose> {
        self.table.pose(bone, frame).map(|r| r.pose)
    }
}

/// The difference between poses `a` and `b` of a bone with centroid `centroid_ct`: the angle
/// of the rotation between them (degrees) and how far the centroid lies apart (lab mm).
pub fn pose_difference(a: &Pose, b: &Pose, centroid_ct: DVec3) -> (f64, f64) {
    (
        a.rotation_angle_to_deg(b),
        (a.apply(centroid_ct) - b.apply(centroid_ct)).length(),
    )
}

/// The difference (degrees, mm; see [`pose_difference`]) between the pose shown of bone
/// `bone` in `frame` and its comparison pose, when both exist.
pub fn difference_at(
    state: &AppState,
    comparison: &Comparison,
    bone: usize,
    frame: usize,
) -> Option<(f64, f64)> {
    let b = state.bones.get(bone)?;
    let shown = state.pose_at(bone, frame)?;
    let other = comparison.pose(&b.name, frame)?;
    Some(pose_difference(&shown, &other, b.centroid_ct))
}

/// The readout of [`difference_at`]: "radius vs comparison: 0.12 deg, 0.34 mm", or a note
/// that the frame has no comparison pose.
pub fn difference_text(
    state: &AppState,
    comparison: &Comparison,
    bone: usize,
    frame: usize,
) -> Option<String> {
    let name = &state.bones.get(bone)?.name;
    Some(match difference_at(state, comparison, bone, frame) {
        Some((deg, mm)) => format!("{name} vs comparison: {deg:.2} deg, {mm:.2} mm"),
        None => format!("{name}: no comparison pose in frame {frame}"),
    })
}

/// Restores the comparison named by `project` into `state` (nothing when it names none); an
/// unreadable file becomes an error for the window.
pub fn restore(state: &mut AppState, project: &Project) -> Option<AppError> {
    let path = project.comparison_poses.as_deref()?;
    match Comparison::load(path) {
        Ok(c) => {
            state.comparison = Some(c);
            None
        }
        Err(e) => Some(AppError {
            title: "Could not load the comparison poses".into(),
            file: Some(path.to_path_buf()),
            reason: e.to_string(),
        }),
    }
}

/// Image pixels of the comparison marker of a bone at `pose` with centroid `centroid_ct` in
/// `camera`: the centroid and the ends of its CT X, Y, Z axes ([`AXIS_MM`] long).
pub fn marker_px(camera: &Camera, pose: &Pose, centroid_ct: DVec3) -> Option<[glam::DVec2; 4]> {
    let at = |d: DVec3| camera.project(pose.apply(centroid_ct + d * AXIS_MM));
    Some([
        at(DVec3::ZERO)?,
        at(DVec3::X)?,
        at(DVec3::Y)?,
        at(DVec3::Z)?,
    ])
}

impl BiplaneApp {
    /// Loads the pose CSV at `path` as the comparison poses (replacing any); errors are shown
    /// in the window. Returns whether it loaded.
    pub fn load_comparison(&mut self, path: &Path) -> bool {
        let Some(s) = &mut self.session else {
            return false;
        };
        match Comparison::load(path) {
            Ok(c) => {
                s.state.comparison = Some(c);
                true
            }
            Err(e) => self.fail("Could not load the comparison poses", path, e.to_string()),
        }
    }

    /// The difference (degrees, mm) between the selected bone's pose and its comparison pose
    /// in the current frame (see [`difference_at`]).
    pub fn comparison_difference(&self) -> Option<(f64, f64)> {
        let s = self.session.as_ref()?;
        let state = &s.state;
        difference_at(
            state,
            state.comparison.as_ref()?,
            state.selected?,
            state.current_frame,
        )
    }

    /// The kinematics of the comparison poses as plotted, once the plots have been drawn.
    pub fn comparison_kinematics(&self) -> Option<&super::plots::Kinematics> {
        self.session.as_ref()?.plots.comparison_kinematics()
    }

    /// The multiple-CT result on the point path, once drawn with the toggle on.
    pub fn multict_report(&self) -> Option<&crate::kinematics::multict_report::MultiCtReport> {
        self.session.as_ref()?.plots.multict_report()
    }

    /// The plots' settings, for edits (point, smoothing, multiple CT).
    pub fn plots_mut(&mut self) -> Option<&mut super::plots::Plots> {
        self.session.as_mut().map(|s| &mut s.plots)
    }
}

impl Session {
    /// Draws each visible bone's comparison marker in view `view` (shown last in `ui`).
    pub(super) fn draw_comparison(&self, ui: &egui::Ui, view: usize) {
        let (Some(c), Some(Some((rect, zoom, centre)))) =
            (&self.state.comparison, self.view_layout.get(view))
        else {
            return;
        };
        let Some(camera) = self.study.views.get(view).map(|v| &v.camera) else {
            return;
        };
        let painter = ui.painter().with_clip_rect(*rect);
        let frame = self.state.current_frame;
        for b in self.state.bones.iter().filter(|b| b.visible) {
            let Some(pose) = c.pose(&b.name, frame) else {
                continue;
            };
            let Some(px) = marker_px(camera, &pose, b.centroid_ct) else {
                continue;
            };
            let [o, x, y, z] = px.map(|p| image_to_screen(*rect, *zoom, *centre, p));
            let stroke = Stroke::new(1.5, COMPARISON_COLOUR);
            for end in [x, y, z] {
                painter.line_segment([o, end], stroke);
            }
            painter.circle_stroke(o, 5.0, stroke);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn difference_of_a_known_offset_and_turn() {
        let c = DVec3::new(10.0, 0.0, 0.0);
        let a = Pose::from_translation(DVec3::new(1.0, 2.0, 3.0));
        // 3 degrees about Z through the centroid's lab position, then 2 mm along Y.
        let b = Pose::from_translation(DVec3::new(0.0, 2.0, 0.0))
            .then_after(&Pose::rotation_about(
                DVec3::Z,
                3f64.to_radians(),
                a.apply(c),
            ))
            .then_after(&a);
        let (deg, mm) = pose_difference(&a, &b, c);
        assert!((deg - 3.0).abs() < 1e-9, "{deg}");
        assert!((mm - 2.0).abs() < 1e-9, "{mm}");
    }
}
