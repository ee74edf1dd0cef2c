//! Comparison poses in the app: a second pose CSV (the output of `biplane rsa`, a truth CSV,
//! another tracking run, or XMALab's rigid-body transformations; [`Comparison`]) loaded with File > Load comparison poses..., kept in
//! [`AppState::comparison`] and in the project file (its path). The plots draw its kinematics
//! as dashed curves ([`super::plots`]), the X-ray views mark each bone's comparison pose
//! (the centroid and its CT axes, 20 mm long) in a second colour, and the per-frame
//! difference of the selected bone (rotation angle in degrees, centroid displacement in mm;
//! [`difference_at`]) is read out beside the plots.

use std::path::Path;

use egui::{Color32, Stroke};
use glam::DVec3;

use crate::model::{Camera, Pose};

use super::project_file::Project;
use super::state::{AppState, Comparison, difference_at};
use super::{AppError, BiplaneApp, Session, image_to_screen};

/// Colour of the comparison markers in the X-ray views.
pub const COMPARISON_COLOUR: Color32 = Color32::from_rgb(255, 80, 255);

/// Length of the CT axes drawn at a comparison pose (mm).
const AXIS_MM: f64 = 20.0;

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

    /// The difference (degrees, mm) between the selected bone's pose shown (smoothed while
    /// the smoothed trajectory is shown) and its comparison pose in the current frame (see
    /// [`difference_at`]).
    pub fn comparison_difference(&self) -> Option<(f64, f64)> {
        let s = self.session.as_ref()?;
        let state = &s.state;
        difference_at(
            state,
            s.smoothed.current(state.revision),
            state.comparison.as_ref()?,
            state.selected?,
            state.current_frame,
        )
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
