//! The Landmarks panel of the selected bone: the study's landmarks (CT mm) with where each
//! came from, a Confirm button on those suggested from the bone's shape
//! ([`crate::kinematics::suggest`]), and a new landmark picked by clicking the same feature in
//! the first (AP) and then the second (LAT) view at the current frame. The two pixel rays are
//! triangulated (midpoint of closest approach, [`crate::rsa::correspond::triangulate`]) and
//! the lab point taken into CT coordinates by the bone's current pose. Every change is saved
//! at once, atomically, to the study's landmark file (the `landmarks` field of `study.json`,
//! `docs/STUDY_FORMAT.md`); a study without one gets `landmarks.json` beside it, named in its
//! `study.json`.
//!
//! Also here: where the app's landmarks come from at load (the study's file, else suggested
//! from the CT labels, else none and the plots fall back to principal or CT axes), and the
//! landmark markers drawn in the X-ray views.

use std::path::{Path, PathBuf};

use egui::{Color32, Stroke};
use glam::{DVec2, DVec3};

use crate::error::LoadError;
use crate::kinematics::landmarks::{read_landmarks, write_landmarks};
use crate::kinematics::{Landmark, LandmarkSet, LandmarkSource, Side};
use crate::model::{Camera, Pose, Study};
use crate::rsa::correspond::triangulate;

use super::{BiplaneApp, Session, image_to_screen};

/// File name of a landmark file the app creates beside a study that names none.
pub const LANDMARK_FILE: &str = "landmarks.json";

/// Colours of picked and suggested landmark markers in the views.
const MARKER_COLOURS: [Color32; 2] = [
    Color32::from_rgb(255, 230, 80),
    Color32::from_rgb(255, 150, 60),
];

/// The landmarks of `study` and a note on where they came from: its landmark file, completed
/// by the suggestions from the CT labels for landmarks (and principal axes) the file lacks;
/// else the suggestions alone; else none.
pub fn study_landmarks(study: &Study) -> (Option<LandmarkSet>, String) {
    let suggested = crate::kinematics::report::study_landmarks(study, Side::Right);
    let Some(file) = &study.landmarks else {
        return match suggested {
            Ok(set) => (Some(set), "suggested from the CT labels".into()),
            Err(e) => (None, format!("none ({e})")),
        };
    };
    match (read_landmarks(file), suggested) {
        (Ok(mut set), Ok(s)) => {
            for l in s.landmarks {
                if set.get(&l.bone, &l.name).is_none() {
                    set.insert(l);
                }
            }
            for (bone, axes) in s.principal_axes {
                set.principal_axes.entry(bone).or_insert(axes);
            }
            (Some(set), format!("from {}", file.display()))
        }
        (Ok(set), Err(_)) => (Some(set), format!("from {}", file.display())),
        (Err(e), Ok(s)) => (Some(s), format!("suggested ({e})")),
        (Err(e), Err(_)) => (None, format!("none ({e})")),
    }
}

/// The CT point (mm) of a feature clicked at pixel `px[0]` of `cams[0]` and `px[1]` of
/// `cams[1]` on a bone at CT -> lab pose `pose`, with the distance between the two rays
/// (mm, 0 for a perfect pair). `None` when the rays are parallel or meet behind a source.
pub fn ct_point_from_clicks(
    cams: [&Camera; 2],
    pose: &Pose,
    px: [DVec2; 2],
) -> Option<(DVec3, f64)> {
    let (lab, ray_mm) = triangulate(cams, px[0], px[1])?;
    Some((pose.inverse().apply(lab), ray_mm))
}

/// Writes `set` to the landmark file of the study at `study_path`: `file` when the study names
/// one, else [`LANDMARK_FILE`] beside it, which is then named in the study's JSON (other
/// fields kept as they are). Returns the file written.
pub fn save_study_landmarks(
    study_path: &Path,
    file: Option<&Path>,
    set: &LandmarkSet,
) -> Result<PathBuf, LoadError> {
    if let Some(f) = file {
        write_landmarks(f, set)?;
        return Ok(f.to_path_buf());
    }
    let is_json = study_path.extension().is_some_and(|e| e == "json");
    if !is_json {
        return Err(LoadError::format(
            study_path,
            "only a study.json can name a landmark file; save the project instead",
        ));
    }
    let text = std::fs::read_to_string(study_path).map_err(|e| LoadError::read(study_path, e))?;
    let mut json: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| LoadError::format(study_path, format!("not JSON: {e}")))?;
    let Some(fields) = json.as_object_mut() else {
        return Err(LoadError::format(study_path, "not a JSON object"));
    };
    let target = study_path.with_file_name(LANDMARK_FILE);
    write_landmarks(&target, set)?;
    fields.insert("landmarks".into(), LANDMARK_FILE.into());
    let text = serde_json::to_string_pretty(&json)
        .map_err(|e| LoadError::format(study_path, format!("cannot serialise: {e}")))?;
    crate::io::atomic::write_atomic(study_path, text.as_bytes())?;
    Ok(target)
}

/// Where a two-view pick stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    /// Waiting for the click in the first view.
    First,
    /// Clicked at this pixel in the first view with this bone selected at this frame;
    /// waiting for the second view's click on the same bone and frame.
    Second {
        px: DVec2,
        bone: usize,
        frame: usize,
    },
}

/// The panel's state.
#[derive(Debug, Clone, Default)]
pub struct LandmarksPanel {
    /// Name for the next picked landmark.
    pub name: String,
    stage: Option<Stage>,
    /// The last outcome (placed, saved, failed), shown under the list.
    pub message: String,
    /// The study's landmark file once known (named by the study, or written by the panel).
    pub file: Option<PathBuf>,
}

impl LandmarksPanel {
    /// The panel for a study whose landmark file is `file`.
    pub fn new(file: Option<PathBuf>) -> Self {
        Self {
            file,
            ..Self::default()
        }
    }

    /// Whether a pick is waiting for clicks in the views.
    pub fn is_picking(&self) -> bool {
        self.stage.is_some()
    }
}

impl BiplaneApp {
    /// The open study's landmarks (CT mm), as the plots use them.
    pub fn landmarks(&self) -> Option<&LandmarkSet> {
        self.session.as_ref()?.landmarks.as_ref()
    }

    /// The open study.
    pub fn study(&self) -> Option<&Study> {
        self.session.as_ref().map(|s| s.study.as_ref())
    }

    /// The Landmarks panel's state (name of the next pick, last message, landmark file).
    pub fn landmarks_panel(&self) -> Option<&LandmarksPanel> {
        self.session.as_ref().map(|s| &s.landmarks_panel)
    }

    /// Where on screen (points) image pixel `px` of view `view` was drawn last frame.
    pub fn view_screen_pos(&self, view: usize, px: DVec2) -> Option<egui::Pos2> {
        let (rect, zoom, centre) = (*self.session.as_ref()?.view_layout.get(view)?)?;
        Some(image_to_screen(rect, zoom, centre, px))
    }
}

impl Session {
    /// Saves the landmarks to the study's landmark file, noting the outcome in the panel.
    fn save_landmarks(&mut self) {
        let Some(set) = &self.landmarks else {
            return;
        };
        let panel = &mut self.landmarks_panel;
        match save_study_landmarks(&self.path, panel.file.as_deref(), set) {
            Ok(p) => {
                panel.message = format!("{}; saved to {}", panel.message, p.display());
                panel.file = Some(p);
            }
            Err(e) => panel.message = format!("{}; not saved: {e}", panel.message),
        }
    }

    /// The Landmarks panel of the selected bone.
    pub(super) fn landmarks_ui(&mut self, ui: &mut egui::Ui) {
        let Some(bone) = self.state.selected.and_then(|b| self.state.bones.get(b)) else {
            ui.label("Select a bone.");
            return;
        };
        let bone = bone.name.clone();
        ui.weak(format!("landmarks {}", self.landmarks_note));
        let mut confirm = None;
        let mut remove = None;
        let set = self.landmarks.get_or_insert_with(LandmarkSet::default);
        egui::Grid::new("landmarks-grid")
            .striped(true)
            .show(ui, |ui| {
                for l in set.landmarks.iter().filter(|l| l.bone == bone) {
                    ui.label(&l.name);
                    let p = l.position_mm;
                    ui.monospace(format!("{:.1} {:.1} {:.1}", p.x, p.y, p.z))
                        .on_hover_text(l.method.as_deref().unwrap_or("CT mm"));
                    match l.source {
                        LandmarkSource::Suggested => {
                            if ui.button("Confirm").clicked() {
                                confirm = Some(l.name.clone());
                            }
                        }
                        LandmarkSource::Picked => {
                            ui.label("picked");
                        }
                        LandmarkSource::PrincipalAxes => {
                            ui.weak("axes stand-in");
                        }
                    }
                    if ui.small_button("x").on_hover_text("remove").clicked() {
                        remove = Some(l.name.clone());
                    }
                    ui.end_row();
                }
            });
        if let Some(name) = confirm {
            set.confirm(&bone, &name);
            self.landmarks_panel.message = format!("confirmed {name}");
            self.save_landmarks();
        }
        if let Some(name) = remove {
            let set = self.landmarks.get_or_insert_with(LandmarkSet::default);
            set.landmarks
                .retain(|l| !(l.bone == bone && l.name == name));
            self.landmarks_panel.message = format!("removed {name}");
            self.save_landmarks();
        }
        let views: Vec<String> = self.study.views.iter().map(|v| v.name.clone()).collect();
        let posed = self
            .state
            .selected
            .and_then(|b| self.state.pose_at(b, self.state.current_frame))
            .is_some();
        let panel = &mut self.landmarks_panel;
        ui.horizontal(|ui| {
            ui.add(
                egui::TextEdit::singleline(&mut panel.name)
                    .hint_text("new landmark name")
                    .desired_width(120.0),
            );
            let can_pick = views.len() >= 2 && posed && !panel.name.trim().is_empty();
            match panel.stage {
                None => {
                    if ui
                        .add_enabled(can_pick, egui::Button::new("Pick in views"))
                        .on_hover_text("click the feature in the first view, then the second")
                        .clicked()
                    {
                        panel.stage = Some(Stage::First);
                    }
                }
                Some(_) => {
                    if ui.button("cancel pick").clicked() {
                        panel.stage = None;
                    }
                }
            }
        });
        match (panel.stage, views.as_slice()) {
            (Some(Stage::First), [a, ..]) => {
                ui.colored_label(MARKER_COLOURS[0], format!("click the feature in {a}"));
            }
            (Some(Stage::Second { .. }), [_, b, ..]) => {
                ui.colored_label(MARKER_COLOURS[0], format!("now click it in {b}"));
            }
            _ => {}
        }
        if !panel.message.is_empty() {
            ui.label(&panel.message);
        }
    }

    /// A click at image pixel `px` of view `view` while picking: the first view's click is
    /// kept, the second's completes the landmark of the selected bone at the current frame.
    pub(super) fn landmark_click(&mut self, view: usize, px: DVec2) {
        let (Some(bone), frame) = (self.state.selected, self.state.current_frame) else {
            return;
        };
        let panel = &mut self.landmarks_panel;
        match (panel.stage, view) {
            (Some(Stage::First), 0) => panel.stage = Some(Stage::Second { px, bone, frame }),
            (
                Some(Stage::Second {
                    px: first,
                    bone: b,
                    frame: f,
                }),
                1,
            ) => {
                panel.stage = None;
                if (b, f) == (bone, frame) {
                    self.place_landmark([first, px]);
                } else {
                    panel.message =
                        "the bone or frame changed between the clicks; pick again".into();
                }
            }
            _ => {}
        }
    }

    /// Triangulates the clicks `px` (first view, second view) into a landmark of the selected
    /// bone named as in the panel, and saves it.
    fn place_landmark(&mut self, px: [DVec2; 2]) {
        let frame = self.state.current_frame;
        let (Some(bone), [a, b, ..]) = (self.state.selected, self.study.views.as_slice()) else {
            return;
        };
        let Some(pose) = self.state.pose_at(bone, frame) else {
            self.landmarks_panel.message = "the bone has no pose in this frame".into();
            return;
        };
        let Some((ct, ray_mm)) = ct_point_from_clicks([&a.camera, &b.camera], &pose, px) else {
            self.landmarks_panel.message =
                "the two rays do not meet in front of both sources".into();
            return;
        };
        let name = self.landmarks_panel.name.trim().to_string();
        let bone_name = self.state.bones[bone].name.clone();
        self.landmarks
            .get_or_insert_with(LandmarkSet::default)
            .insert(Landmark {
                bone: bone_name.clone(),
                name: name.clone(),
                position_mm: ct,
                source: LandmarkSource::Picked,
                method: Some(format!(
                    "two-view pick at frame {frame}, rays {ray_mm:.2} mm apart"
                )),
            });
        self.landmarks_panel.message = format!(
            "placed {name} of {bone_name} at {:.1} {:.1} {:.1} CT mm (rays {ray_mm:.2} mm apart)",
            ct.x, ct.y, ct.z
        );
        self.save_landmarks();
    }

    /// Draws the selected bone's landmarks at its current pose in view `view`, and while
    /// picking the first click (first view) or its ray (second view).
    pub(super) fn draw_landmarks(&self, ui: &egui::Ui, view: usize) {
        let Some(Some((rect, zoom, centre))) = self.view_layout.get(view) else {
            return;
        };
        let Some(camera) = self.study.views.get(view).map(|v| &v.camera) else {
            return;
        };
        let to_screen = |p: DVec2| image_to_screen(*rect, *zoom, *centre, p);
        let painter = ui.painter().with_clip_rect(*rect);
        let frame = self.state.current_frame;
        if let (Some(bone), Some(set)) = (self.state.selected, &self.landmarks)
            && let Some(pose) = self.state.pose_at(bone, frame)
        {
            let name = &self.state.bones[bone].name;
            for l in set.landmarks.iter().filter(|l| &l.bone == name) {
                let Some(px) = camera.project(pose.apply(l.position_mm)) else {
                    continue;
                };
                let colour = MARKER_COLOURS[usize::from(l.source != LandmarkSource::Picked)];
                let at = to_screen(px);
                painter.circle_stroke(at, 3.0, Stroke::new(1.5, colour));
                painter.text(
                    at + egui::vec2(5.0, -5.0),
                    egui::Align2::LEFT_BOTTOM,
                    &l.name,
                    egui::FontId::proportional(11.0),
                    colour,
                );
            }
        }
        let Some(Stage::Second { px: first, .. }) = self.landmarks_panel.stage else {
            return;
        };
        let stroke = Stroke::new(1.5, MARKER_COLOURS[0]);
        match view {
            0 => {
                let at = to_screen(first);
                painter.line_segment(
                    [at - egui::vec2(6.0, 0.0), at + egui::vec2(6.0, 0.0)],
                    stroke,
                );
                painter.line_segment(
                    [at - egui::vec2(0.0, 6.0), at + egui::vec2(0.0, 6.0)],
                    stroke,
                );
            }
            1 => {
                // The first click's ray seen from the second view: the feature lies on it.
                let Some(first_camera) = self.study.views.first().map(|v| &v.camera) else {
                    return;
                };
                let ray = first_camera.ray(first);
                let points: Vec<egui::Pos2> = (0..=300)
                    .filter_map(|i| camera.project(ray.at(f64::from(i) * 10.0)))
                    .map(to_screen)
                    .collect();
                painter.add(egui::Shape::line(points, stroke));
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, DVec3};

    /// Two pinholes 90 degrees apart looking at the origin from 1000 mm.
    fn cameras() -> [Camera; 2] {
        // Camera 0 looks along +Y (source at -Y), camera 1 along -X (source at +X).
        let cam =
            |source: DVec3| Camera::aimed(source, -source, DVec3::NEG_Z, 2000.0, 256).unwrap();
        [
            cam(DVec3::new(0.0, -1000.0, 0.0)),
            cam(DVec3::new(1000.0, 0.0, 0.0)),
        ]
    }

    #[test]
    fn clicks_on_a_projected_ct_point_triangulate_back_to_it() {
        let cams = cameras();
        let pose = Pose::new(
            DMat3::from_rotation_z(0.4) * DMat3::from_rotation_x(-0.2),
            DVec3::new(-30.0, 12.0, 40.0),
        )
        .unwrap();
        let x_ct = DVec3::new(20.0, -15.0, -35.0);
        let px = cams
            .each_ref()
            .map(|c| c.project(pose.apply(x_ct)).unwrap());
        let (back, ray_mm) = ct_point_from_clicks([&cams[0], &cams[1]], &pose, px).unwrap();
        assert!((back - x_ct).length() < 1e-9, "{back} vs {x_ct}");
        assert!(ray_mm < 1e-9, "{ray_mm}");
        // A click one pixel off in the second view: the rays miss by about a pixel's
        // footprint (1000 mm / 2000 px = 0.5 mm) and the point moves by about half that.
        let off = [px[0], px[1] + DVec2::new(0.0, 1.0)];
        let (moved, ray_mm) = ct_point_from_clicks([&cams[0], &cams[1]], &pose, off).unwrap();
        assert!(ray_mm > 0.2 && ray_mm < 0.8, "{ray_mm}");
        assert!((moved - x_ct).length() < 0.6, "{moved}");
    }

    #[test]
    fn saving_names_a_new_landmark_file_in_study_json() {
        let dir = tempfile::tempdir().unwrap();
        let study = dir.path().join("study.json");
        std::fs::write(&study, r#"{"name": "s", "frame_rate_hz": 12.5}"#).unwrap();
        let mut set = LandmarkSet::default();
        set.pick("radius", "RS", DVec3::new(1.0, 2.0, 3.0));
        let written = save_study_landmarks(&study, None, &set).unwrap();
        assert_eq!(written, dir.path().join(LANDMARK_FILE));
        assert_eq!(read_landmarks(&written).unwrap(), set);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&study).unwrap()).unwrap();
        assert_eq!(json["landmarks"], LANDMARK_FILE);
        assert_eq!(json["frame_rate_hz"], 12.5, "other fields kept");
        let cfg = dir.path().join("trial.cfg");
        assert!(save_study_landmarks(&cfg, None, &set).is_err());
    }
}
