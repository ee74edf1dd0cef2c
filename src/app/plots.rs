//! Kinematics plots (egui_plot): the six DOF of the selected bone over time (rotations about
//! and translations along its anatomical axes, relative to a chosen reference bone or to the
//! lab) and the registration cost per frame, with a cursor at the current frame; a click on a
//! plot jumps to that frame. Angles are the ISB Cardan Z-X-Y sequence of
//! [`crate::kinematics::cardan_zxy`] (degrees), translations the moving frame's origin (mm).
//!
//! With a reference bone chosen, a fourth plot follows a point of the moving bone (the radial
//! head centre for the radius, else the moving frame's origin) in the reference frame, X/Y/Z
//! over time, and the dislocation / subluxation events of that point are drawn on every plot
//! with a "next event" jump; these come from [`crate::cli::kinematics::kinematics`], the same
//! report (and CSV layout) as `biplane kinematics`.
//!
//! Anatomical frames come from the study's landmarks (ISB, or principal axes where landmarks
//! are missing, see [`crate::kinematics::anatomical_frame`]); a study without labelled CT gets
//! CT axes at the bone centroid, and the plot says so.

use egui::Color32;
use egui_plot::{Legend, Line, Plot, PlotPoint, PlotPoints, Points, VLine};
use glam::{DMat3, DVec3};

use crate::cli::kinematics::{KinematicsOptions, KinematicsReport, Pair, kinematics};
use crate::kinematics::{
    AnatomicalFrame, FrameSource, LandmarkSet, anatomical_frame, cardan_zxy, relative_motion,
};
use crate::model::Study;
use crate::track::FrameStatus;

use super::state::AppState;

/// Colours of the three components (X/Y/Z, or flexion/varus/rotation).
const COMPONENT_COLOURS: [Color32; 3] = [
    Color32::from_rgb(235, 90, 80),
    Color32::from_rgb(80, 200, 100),
    Color32::from_rgb(90, 150, 255),
];

/// The six DOF of one bone over time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DofSeries {
    /// What is plotted, e.g. "radius relative to humerus (ISB frames)".
    pub title: String,
    /// Time of each sample (s).
    pub times_s: Vec<f64>,
    /// Flexion (about Z), varus (about the floating X), rotation (about Y), degrees.
    pub angles_deg: [Vec<f64>; 3],
    /// Origin X, Y, Z (mm) in the reference frame.
    pub origin_mm: [Vec<f64>; 3],
    /// `(time s, cost)` of every tracked frame with a cost.
    pub cost: Vec<[f64; 2]>,
}

/// The anatomical frame of bone `name` with centroid `centroid_ct`.
pub fn bone_frame(
    landmarks: Option<&LandmarkSet>,
    name: &str,
    centroid_ct: DVec3,
) -> AnatomicalFrame {
    landmarks
        .and_then(|set| anatomical_frame(set, name).ok())
        .unwrap_or_else(|| AnatomicalFrame {
            bone: name.to_string(),
            origin: centroid_ct,
            axes: DMat3::IDENTITY,
            source: FrameSource::PrincipalAxes {
                missing: vec!["CT axes at the centroid (no landmarks)".into()],
            },
        })
}

fn frame_kind(f: &AnatomicalFrame) -> &'static str {
    match &f.source {
        FrameSource::Isb => "ISB frame",
        FrameSource::IsbWithStandIns { .. } => "ISB frame with stand-ins",
        FrameSource::PrincipalAxes { missing }
            if missing.iter().any(|m| m.starts_with("CT axes")) =>
        {
            "CT axes at centroid"
        }
        FrameSource::PrincipalAxes { .. } => "principal axes",
    }
}

/// The series of bone `bone` relative to bone `reference` (`None`: the lab), over the frames
/// where the bones have poses of their own. `None` when the bone has no pose at all.
pub fn dof_series(
    state: &AppState,
    landmarks: Option<&LandmarkSet>,
    bone: usize,
    reference: Option<usize>,
) -> Option<DofSeries> {
    let b = state.bones.get(bone)?;
    let moving = bone_frame(landmarks, &b.name, b.centroid_ct);
    let table = state.pose_table();
    let mut s = DofSeries::default();
    let push = |s: &mut DofSeries, t: f64, r: &DMat3, o: DVec3| {
        let a = cardan_zxy(r);
        s.times_s.push(t);
        for (k, v) in [a.flexion_deg, a.varus_deg, a.rotation_deg]
            .into_iter()
            .enumerate()
        {
            s.angles_deg[k].push(v);
        }
        for k in 0..3 {
            s.origin_mm[k].push(o[k]);
        }
    };
    match reference.and_then(|r| state.bones.get(r)) {
        Some(rb) => {
            let reference = bone_frame(landmarks, &rb.name, rb.centroid_ct);
            let motion = relative_motion(&table, &reference, &moving).ok()?;
            for (t, p) in motion.times_s.iter().zip(&motion.poses) {
                push(&mut s, *t, &p.rotation, p.translation);
            }
            s.title = format!(
                "{} relative to {} ({}, {})",
                b.name,
                rb.name,
                frame_kind(&moving),
                frame_kind(&reference)
            );
        }
        None => {
            for (f, p) in b.poses.iter().enumerate() {
                if let Some(p) = p {
                    let a = moving.in_lab(&p.pose);
                    push(&mut s, state.time_s(f), &a.rotation, a.translation);
                }
            }
            if s.times_s.is_empty() {
                return None;
            }
            s.title = format!("{} in the lab ({})", b.name, frame_kind(&moving));
        }
    }
    s.cost = b
        .poses
        .iter()
        .enumerate()
        .filter_map(|(f, p)| {
            let p = p.as_ref()?;
            (p.status != Some(FrameStatus::Keyframe)).then_some(())?;
            p.cost.map(|c| [state.time_s(f), c])
        })
        .collect();
    Some(s)
}

/// The plots panel's settings and its cache (recomputed when the poses change).
pub struct Plots {
    /// Reference bone (`None`: the lab).
    pub reference: Option<usize>,
    /// Whether curves show the change from their first sample (absolute lab angles and
    /// positions sit far from zero and would flatten every curve).
    pub from_first: bool,
    cache: Option<(CacheKey, Option<DofSeries>)>,
    report: Option<(CacheKey, Result<KinematicsReport, String>)>,
}

impl Default for Plots {
    fn default() -> Self {
        Self {
            reference: None,
            from_first: true,
            cache: None,
            report: None,
        }
    }
}

/// What the cached series depends on: state revision, bone, reference bone.
type CacheKey = (u64, usize, Option<usize>);

/// One curve: legend name, colour, `(time s, value)` points.
type Curve = (&'static str, Color32, Vec<[f64; 2]>);

/// What the plots share: size, linked time axis, cursor and event starts (s).
struct PlotFrame {
    height: f32,
    width: f32,
    link: egui::Id,
    t_max: f64,
    now: f64,
    events: Vec<f64>,
}

impl PlotFrame {
    /// One plot of `curves` over the whole trial with the current-frame cursor; returns the
    /// plot coordinate clicked, if any.
    fn show(
        &self,
        ui: &mut egui::Ui,
        id: &str,
        y_label: &str,
        curves: &[Curve],
    ) -> Option<PlotPoint> {
        let legend = curves.len() > 1;
        let mut plot = Plot::new(id)
            .height(self.height)
            .width(self.width)
            .link_axis(self.link, [true, false])
            .link_cursor(self.link, [true, false])
            .include_x(0.0)
            .include_x(self.t_max)
            .x_axis_label("time (s)")
            .y_axis_label(y_label)
            .allow_scroll(false);
        if legend {
            plot = plot.legend(Legend::default());
        }
        plot.show(ui, |p| {
            for (name, colour, points) in curves {
                p.add(
                    Line::new(*name, PlotPoints::from(points.clone()))
                        .color(*colour)
                        .width(1.5),
                );
                // Markers too: a single tracked frame draws no line.
                p.add(
                    Points::new(*name, PlotPoints::from(points.clone()))
                        .color(*colour)
                        .radius(2.0),
                );
            }
            for &t in &self.events {
                p.add(
                    VLine::new("", t)
                        .color(Color32::from_rgb(230, 70, 70))
                        .width(1.5),
                );
            }
            p.add(
                VLine::new("", self.now)
                    .color(Color32::from_gray(200))
                    .width(1.0),
            );
            p.response()
                .clicked()
                .then(|| p.pointer_coordinate())
                .flatten()
        })
        .inner
    }
}

/// The `biplane kinematics` report of bone `bone` relative to bone `reference` from the poses
/// of `state`, or why there is none (no landmarks, no poses of one of the bones).
pub fn pair_report(
    study: &Study,
    landmarks: Option<&LandmarkSet>,
    state: &AppState,
    bone: usize,
    reference: usize,
) -> Result<KinematicsReport, String> {
    let landmarks = landmarks.ok_or("no landmarks: the point path needs anatomical frames")?;
    let name = |i: usize| {
        state
            .bones
            .get(i)
            .map(|b| b.name.clone())
            .ok_or("no such bone")
    };
    let options = KinematicsOptions {
        pair: Pair {
            moving: name(bone)?,
            reference: name(reference)?,
        },
        ..KinematicsOptions::default()
    };
    kinematics(
        study,
        landmarks,
        &state.pose_table(),
        std::path::Path::new("the poses on screen"),
        &options,
    )
    .map_err(|e| e.to_string())
}

impl Plots {
    /// The kinematics report plotted (selected bone relative to the reference bone), if any.
    pub fn report(&self) -> Option<&KinematicsReport> {
        self.report.as_ref()?.1.as_ref().ok()
    }

    /// The first and last frame of each event of the point plotted.
    pub fn event_frames(&self) -> Vec<(usize, usize)> {
        let Some(r) = self.report() else {
            return Vec::new();
        };
        let frame = |i: usize| r.rows.get(i).map(|row| row.frame);
        r.events
            .iter()
            .filter_map(|e| Some((frame(e.start_index)?, frame(e.end_index)?)))
            .collect()
    }

    /// The first frame of the next event after `frame` (wrapping around), if there are any.
    pub fn next_event(&self, frame: usize) -> Option<usize> {
        let starts: Vec<usize> = self.event_frames().into_iter().map(|(a, _)| a).collect();
        starts
            .iter()
            .copied()
            .find(|&f| f > frame)
            .or_else(|| starts.first().copied())
    }

    /// Shows the plots of the selected bone of `study`; returns a frame to jump to when a plot
    /// was clicked or "next event" pressed.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        study: &Study,
        state: &AppState,
        landmarks: Option<&LandmarkSet>,
    ) -> Option<usize> {
        let Some(bone) = state.selected else {
            ui.label("Select a bone to plot its motion.");
            return None;
        };
        ui.horizontal(|ui| {
            ui.label("relative to");
            let name = |r: Option<usize>| {
                r.and_then(|i| state.bones.get(i))
                    .map_or("lab", |b| b.name.as_str())
                    .to_string()
            };
            egui::ComboBox::from_id_salt("plot-reference")
                .selected_text(name(self.reference))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut self.reference, None, "lab");
                    for (i, b) in state.bones.iter().enumerate() {
                        if i != bone {
                            ui.selectable_value(&mut self.reference, Some(i), &b.name);
                        }
                    }
                });
        });
        if self.reference == Some(bone) {
            self.reference = None;
        }
        let key = (state.revision, bone, self.reference);
        if self.cache.as_ref().is_none_or(|(k, _)| *k != key) {
            self.cache = Some((key, dof_series(state, landmarks, bone, self.reference)));
        }
        if self.report.as_ref().is_none_or(|(k, _)| *k != key) {
            self.report = self
                .reference
                .map(|r| (key, pair_report(study, landmarks, state, bone, r)));
        }
        let Some((_, Some(series))) = &self.cache else {
            ui.label("No poses to plot yet: set a pose or track some frames.");
            return None;
        };
        let mut jump = None;
        let next = self.next_event(state.current_frame);
        ui.horizontal(|ui| {
            ui.label(&series.title);
            ui.checkbox(&mut self.from_first, "change from the first sample");
            match self.report.as_ref().map(|(_, r)| r) {
                Some(Ok(r)) => {
                    ui.separator();
                    ui.label(format!("point {}: {} events", r.point, r.events.len()));
                    if ui
                        .add_enabled(!r.events.is_empty(), egui::Button::new("next event"))
                        .clicked()
                    {
                        jump = next;
                    }
                }
                Some(Err(e)) => {
                    ui.separator();
                    ui.weak(format!("no point path: {e}"));
                }
                None => {}
            }
        });
        let report = self.report();
        let now = state.time_s(state.current_frame);
        let t_max = state.time_s(state.frame_count.saturating_sub(1)).max(1e-3);
        let link = ui.scope_id().with("plots-x");
        // Exactly the room left: a plot smaller than its resizable panel would shrink the panel
        // frame after frame.
        let height = ui.available_height().max(60.0);
        let plots = if report.is_some() { 4.0 } else { 3.0 };
        let width = ((ui.available_width() - (plots - 1.0) * ui.spacing().item_spacing.x) / plots)
            .max(80.0);
        let names = [
            ["flexion (Z)", "varus (X)", "rotation (Y)"],
            ["X", "Y", "Z"],
        ];
        let units = ["angle (deg)", "origin (mm)"];
        let from_first = self.from_first;
        let curves = |values: &[Vec<f64>; 3], names: [&'static str; 3]| -> Vec<Curve> {
            (0..3)
                .map(|k| {
                    let base = if from_first {
                        values[k].first().copied().unwrap_or(0.0)
                    } else {
                        0.0
                    };
                    let points = series
                        .times_s
                        .iter()
                        .zip(&values[k])
                        .map(|(t, v)| [*t, v - base])
                        .collect();
                    (names[k], COMPONENT_COLOURS[k], points)
                })
                .collect()
        };
        let frame = PlotFrame {
            height,
            width,
            link,
            t_max,
            now,
            events: report.map_or(Vec::new(), |r| r.events.iter().map(|e| e.start_s).collect()),
        };
        let mut clicked = None;
        ui.horizontal(|ui| {
            clicked = clicked.or(frame.show(
                ui,
                "angles",
                units[0],
                &curves(&series.angles_deg, names[0]),
            ));
            clicked = clicked.or(frame.show(
                ui,
                "origin",
                units[1],
                &curves(&series.origin_mm, names[1]),
            ));
            let cost = vec![("cost", Color32::from_rgb(230, 160, 40), series.cost.clone())];
            clicked = clicked.or(frame.show(ui, "cost", "cost", &cost));
            if let Some(r) = report {
                // The report's rows are the frames of the relative motion, as the series'.
                let point: [Vec<f64>; 3] =
                    std::array::from_fn(|k| r.rows.iter().map(|row| row.point_mm[k]).collect());
                clicked =
                    clicked.or(frame.show(ui, "point", "point (mm)", &curves(&point, names[1])));
            }
        });
        jump.or(clicked.map(|pt| (pt.x.max(0.0) * state.frame_rate_hz).round() as usize))
    }
}
