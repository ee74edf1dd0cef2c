//! Kinematics plots (egui_plot) of the selected bone, drawn from the series of
//! [`super::series`] (computed off the UI thread by [`super::series_job`]; the last finished
//! ones stay on screen, marked "updating...", while newer ones are computed): a choice of
//! reference bone (or the lab), by default the ISB joint of the bone (radius and ulna relative
//! to the humerus: flexion-extension, varus-valgus and internal-external rotation, with the
//! forearm's pronation-supination of the radius relative to the ulna beside them), the moving
//! frame's origin, the registration cost, and the path of a chosen point (a landmark of the
//! bone, the frame origin, or typed CT coordinates) in the reference frame. A click on a plot
//! jumps to that frame.
//!
//! With a reference bone and landmarks for both bones the curves are the rows of
//! [`crate::kinematics::report::kinematics`] (the CSV the File menu exports), its dislocation /
//! subluxation events drawn on every plot with a "next event" jump. A smoothing cutoff (Hz,
//! 0 = raw) adds the zero-lag low-pass copy while the raw curve stays, faint, behind it. The
//! "multiple CT" toggle overlays [`crate::kinematics::multict_report::multict`]'s screw interpolation
//! between key frames (dashed) on the point path, with its largest deviation and the events
//! each method finds. Comparison poses (RSA, truth; [`super::comparison`]) are drawn as a
//! second, dashed curve per DOF.
//!
//! When the tracker estimated the selected bone's uncertainty, a fifth plot shows its six
//! standard deviations over the frames ([`sd_curves`]): rotations about the bone's own
//! principal axes (`sd_r1` about the long axis; solid) and translations along them (`sd_t*`;
//! dashed), each as a share of its suspect limit (1 = the limit, drawn grey). They are the
//! deviations of the bone's pose in those axes, not of the joint angles or the lab
//! coordinates plotted beside them, so no band is drawn on those.

use std::sync::Arc;

use egui::Color32;
use egui_plot::{Legend, Line, LineStyle, Plot, PlotPoint, PlotPoints, Points, VLine};

use crate::io::pose_csv::PoseTable;
use crate::kinematics::multict_report::MultiCtReport;
use crate::kinematics::report::{KinematicsReport, ORIGIN_POINT};
use crate::kinematics::{Event, LandmarkSet};
use crate::model::Study;
use crate::track::uncertainty::dof_label;

use super::BiplaneApp;
use super::review::SdLimits;
use super::series::{
    CurveOptions, DofSeries, Inputs, Kinematics, PointChoice, default_reference, pair_report,
};
use super::series_job::{self, Computed, Request, SeriesJob};
use super::smoothed::Smoothed;
use super::state::{AppState, Comparison, FramePose, difference_text};

/// Colours of the three components (X/Y/Z, or flexion/varus/rotation).
const COMPONENT_COLOURS: [Color32; 3] = [
    Color32::from_rgb(235, 90, 80),
    Color32::from_rgb(80, 200, 100),
    Color32::from_rgb(90, 150, 255),
];

/// Colour of the pronation-supination curve.
const PRONATION_COLOUR: Color32 = Color32::from_rgb(220, 120, 230);

/// Colour of the tracked path's event markers and of the multiple-CT path's.
const EVENT_COLOURS: [Color32; 2] = [
    Color32::from_rgb(230, 70, 70),
    Color32::from_rgb(240, 200, 60),
];

/// The plots panel's settings and its cache.
pub struct Plots {
    /// Reference bone chosen by the user (`Some(None)`: the lab); `None`: the default of the
    /// selected bone ([`default_reference`]).
    chosen_reference: Option<Option<usize>>,
    /// Whether curves show the change from their first sample (absolute lab angles and
    /// positions sit far from zero and would flatten every curve).
    pub from_first: bool,
    /// Point and smoothing.
    pub curves: CurveOptions,
    /// Whether the multiple-CT interpolation is drawn on the point path.
    pub multict: bool,
    /// The multiple-CT key frames as typed (empty: first, 1/4, 1/2, 3/4, last).
    pub key_frames: String,
    /// The newest series finished, with their key.
    computed: Option<(u64, Computed)>,
    /// The key of the newest series asked of the job.
    pending: Option<u64>,
    /// The job computing the series, started with the first plot shown.
    job: Option<SeriesJob>,
}

impl Default for Plots {
    fn default() -> Self {
        Self {
            chosen_reference: None,
            from_first: true,
            curves: CurveOptions::default(),
            multict: false,
            key_frames: String::new(),
            computed: None,
            pending: None,
            job: None,
        }
    }
}

/// How a curve is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stroke {
    /// The main curve, with markers.
    Solid,
    /// The raw curve behind a smoothed one.
    Faint,
    /// A comparison or multiple-CT curve.
    Dashed,
}

/// One curve: legend name, colour, stroke, `(time s, value)` points.
struct Curve {
    name: String,
    colour: Color32,
    stroke: Stroke,
    points: Vec<[f64; 2]>,
}

/// What the plots share: size, linked time axis, cursor and event starts (s, with colour).
struct PlotFrame {
    height: f32,
    width: f32,
    link: egui::Id,
    t_max: f64,
    now: f64,
    events: Vec<(f64, Color32)>,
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
        if curves.len() > 1 {
            plot = plot.legend(
                Legend::default()
                    .text_style(egui::TextStyle::Small)
                    .background_alpha(0.4)
                    .follow_insertion_order(true),
            );
        }
        plot.show(ui, |p| {
            for c in curves {
                let points = || PlotPoints::from(c.points.clone());
                let line = Line::new(&c.name, points());
                p.add(match c.stroke {
                    Stroke::Solid => line.color(c.colour).width(1.5),
                    Stroke::Faint => line.color(c.colour.gamma_multiply(0.35)).width(1.0),
                    Stroke::Dashed => line
                        .color(c.colour)
                        .width(1.5)
                        .style(LineStyle::dashed_dense()),
                });
                if c.stroke == Stroke::Solid {
                    // Markers too: a single tracked frame draws no line.
                    p.add(Points::new(&c.name, points()).color(c.colour).radius(2.0));
                }
            }
            for &(t, colour) in &self.events {
                p.add(VLine::new("", t).color(colour).width(1.5));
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

/// The three curves of `values` (named `names`) over `times`, less the first sample when
/// `from_first`. Dashed curves share their solid twin's name and colour, so the legend shows
/// (and toggles) them as one entry; faint raw curves all go under "raw".
fn curves_of(
    times: &[f64],
    values: &[Vec<f64>; 3],
    names: [&str; 3],
    stroke: Stroke,
    from_first: bool,
) -> Vec<Curve> {
    (0..3)
        .map(|k| {
            let base = if from_first {
                values[k].first().copied().unwrap_or(0.0)
            } else {
                0.0
            };
            Curve {
                name: if stroke == Stroke::Faint {
                    "raw".into()
                } else {
                    names[k].to_string()
                },
                colour: COMPONENT_COLOURS[k],
                stroke,
                points: times
                    .iter()
                    .zip(&values[k])
                    .map(|(t, v)| [*t, v - base])
                    .collect(),
            }
        })
        .collect()
}

/// The six standard deviations in `entries` (one bone's, one per frame of `state`) over the
/// frames with an estimate of their own, each as a share of its limit in `limits` (rotations
/// solid, translations dashed, coloured by axis), and the limit as a grey line; empty when no
/// frame has an estimate.
fn sd_curves(state: &AppState, entries: &[Option<FramePose>], limits: SdLimits) -> Vec<Curve> {
    let estimates: Vec<(f64, [f64; 6])> = entries
        .iter()
        .enumerate()
        .filter_map(|(f, p)| Some((state.time_s(f), p.as_ref()?.uncertainty?.sd)))
        .collect();
    if estimates.is_empty() {
        return Vec::new();
    }
    let mut curves: Vec<Curve> = (0..6)
        .map(|dof| Curve {
            name: dof_label(dof).to_string(),
            colour: COMPONENT_COLOURS[dof % 3],
            stroke: if dof < 3 {
                Stroke::Solid
            } else {
                Stroke::Dashed
            },
            points: estimates
                .iter()
                .map(|(t, sd)| [*t, sd[dof] / limits.of(dof)])
                .collect(),
        })
        .collect();
    let t_end = state.time_s(state.frame_count.saturating_sub(1));
    curves.push(Curve {
        name: "suspect limit".into(),
        colour: Color32::from_gray(150),
        stroke: Stroke::Faint,
        points: vec![[0.0, 1.0], [t_end, 1.0]],
    });
    curves
}

/// The events on one line, each as [`Event`] prints itself, or "none".
fn events_text(events: &[Event]) -> String {
    if events.is_empty() {
        return "none".into();
    }
    let texts: Vec<String> = events.iter().map(Event::to_string).collect();
    texts.join("; ")
}

impl Plots {
    /// The reference bone plotted for `bone`: the user's choice, else [`default_reference`].
    pub fn reference(&self, state: &AppState, bone: usize) -> Option<usize> {
        self.chosen_reference
            .unwrap_or_else(|| default_reference(state, bone))
            .filter(|&r| r != bone)
    }

    /// Plots relative to bone `reference` (`None`: the lab) from now on.
    pub fn set_reference(&mut self, reference: Option<usize>) {
        self.chosen_reference = Some(reference);
    }

    fn tracked(&self) -> Option<&Kinematics> {
        let (_, c) = self.computed.as_ref()?;
        c.tracked.as_ref().ok().map(|(k, _)| k)
    }

    /// The kinematics report plotted (selected bone relative to the reference bone), if any.
    pub fn report(&self) -> Option<&KinematicsReport> {
        self.tracked()?.report.as_ref()
    }

    /// The kinematics report of the poses `table` (the poses as they are now, or their
    /// smoothed trajectory when it is shown) of the selected bone relative to the plotted
    /// reference, computed here and not taken from the plots, which may be a revision behind
    /// while the job works: what the File menu exports. `Ok(None)`: no bone selected or no
    /// reference bone.
    pub fn current_report(
        &self,
        study: &Study,
        state: &AppState,
        table: &PoseTable,
        landmarks: Option<&LandmarkSet>,
    ) -> Result<Option<KinematicsReport>, String> {
        let Some(bone) = state.selected.filter(|&b| b < state.bones.len()) else {
            return Ok(None);
        };
        let Some(reference) = self.reference(state, bone) else {
            return Ok(None);
        };
        let inputs = Inputs {
            study,
            state,
            landmarks,
            bone,
            reference: Some(reference),
            options: &self.curves,
        };
        pair_report(&inputs, table).map(Some)
    }

    /// The kinematics of the comparison poses plotted, if any.
    pub fn comparison_kinematics(&self) -> Option<&Kinematics> {
        self.computed.as_ref()?.1.comparison.as_ref()?.as_ref().ok()
    }

    /// The multiple-CT result drawn on the point path, if the toggle is on and it could be
    /// computed.
    pub fn multict_report(&self) -> Option<&MultiCtReport> {
        self.computed.as_ref()?.1.multict.as_ref()?.as_ref().ok()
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

    /// Takes the newest series finished by the job, and asks it for new ones when poses,
    /// landmarks, comparison or settings changed (the last finished ones stay on screen
    /// meanwhile).
    fn update(
        &mut self,
        ctx: &egui::Context,
        study: &Arc<Study>,
        inputs: &Inputs,
        comparison: Option<&Comparison>,
        smoothed: Option<&Smoothed>,
    ) {
        if let Some(done) = self.job.as_ref().and_then(SeriesJob::latest) {
            self.computed = Some(done);
        }
        let multict = self.multict.then_some(&self.key_frames);
        let key = series_job::key(inputs, multict, comparison, smoothed.is_some());
        let shown = self.computed.as_ref().map(|(k, _)| *k);
        if shown == Some(key) || self.pending == Some(key) {
            return;
        }
        let request = Request {
            study: Arc::clone(study),
            state: inputs.state.poses_snapshot(),
            landmarks: inputs.landmarks.cloned(),
            bone: inputs.bone,
            reference: inputs.reference,
            curves: inputs.options.clone(),
            multict: multict.cloned(),
            comparison: comparison.map(|c| c.table.clone()),
            smoothed: smoothed.map(|s| s.table.clone()),
        };
        if self.job.is_none() {
            let ctx = ctx.clone();
            // Without a thread (the system refused one) the series are computed here.
            self.job = series_job::spawn(move || ctx.request_repaint()).ok();
        }
        match &self.job {
            Some(job) => {
                job.request(key, request);
                self.pending = Some(key);
            }
            None => self.computed = Some((key, request.compute())),
        }
    }

    /// Whether newer series than those shown are being computed.
    pub fn is_updating(&self) -> bool {
        self.pending
            .is_some_and(|p| self.computed.as_ref().is_none_or(|(k, _)| *k != p))
    }

    /// The settings row: reference bone, point, smoothing, change from first.
    fn settings_row(
        &mut self,
        ui: &mut egui::Ui,
        state: &AppState,
        landmarks: Option<&LandmarkSet>,
        bone: usize,
    ) {
        let reference = self.reference(state, bone);
        let bone_name = |r: Option<usize>| {
            r.and_then(|i| state.bones.get(i))
                .map_or("lab", |b| b.name.as_str())
                .to_string()
        };
        ui.horizontal(|ui| {
            ui.label("relative to");
            let mut chosen = reference;
            egui::ComboBox::from_id_salt("plot-reference")
                .selected_text(bone_name(reference))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut chosen, None, "lab");
                    for (i, b) in state.bones.iter().enumerate() {
                        if i != bone {
                            ui.selectable_value(&mut chosen, Some(i), &b.name);
                        }
                    }
                });
            if chosen != reference {
                self.set_reference(chosen);
            }
            ui.separator();
            ui.label("point");
            let moving = &state.bones[bone].name;
            let shown = match &self.curves.point {
                PointChoice::Default => "default".to_string(),
                PointChoice::Named(n) => n.clone(),
                PointChoice::Typed(_) => "CT coordinates".to_string(),
            };
            let point = &mut self.curves.point;
            egui::ComboBox::from_id_salt("plot-point")
                .selected_text(shown)
                .show_ui(ui, |ui| {
                    ui.selectable_value(point, PointChoice::Default, "default");
                    let origin = PointChoice::Named(ORIGIN_POINT.into());
                    ui.selectable_value(point, origin, "frame origin");
                    for l in landmarks.map_or(&[][..], |s| &s.landmarks[..]) {
                        if &l.bone == moving {
                            let c = PointChoice::Named(l.name.clone());
                            ui.selectable_value(point, c, &l.name);
                        }
                    }
                    let centroid = state.bones[bone].centroid_ct.to_array();
                    if ui
                        .selectable_label(matches!(point, PointChoice::Typed(_)), "CT coordinates")
                        .clicked()
                        && !matches!(point, PointChoice::Typed(_))
                    {
                        *point = PointChoice::Typed(centroid);
                    }
                });
            if let PointChoice::Typed(p) = point {
                for (v, axis) in p.iter_mut().zip(["x", "y", "z"]) {
                    ui.add(
                        egui::DragValue::new(v)
                            .speed(0.5)
                            .prefix(format!("{axis} ")),
                    );
                }
                ui.label("CT mm");
            }
            ui.separator();
            ui.add(
                egui::DragValue::new(&mut self.curves.smooth_hz)
                    .range(0.0..=(state.frame_rate_hz / 2.0 - 0.01).max(0.0))
                    .speed(0.05)
                    .prefix("smooth ")
                    .suffix(" Hz"),
            )
            .on_hover_text("zero-lag Butterworth low-pass cutoff; 0 = raw (raw stays drawn)");
            ui.checkbox(&mut self.from_first, "change from the first sample");
        });
    }

    /// Shows the plots of the selected bone of `study`; returns a frame to jump to when a plot
    /// was clicked or "next event" pressed. `landmarks_note` says where the landmarks came
    /// from; `comparison` adds dashed curves and `difference` the per-frame readout; the
    /// standard deviations are plotted against `limits`. With `smoothed` (the smoothed
    /// trajectory shown) its curves are drawn with the raw ones faint behind them, and its
    /// standard deviations in place of the tracked ones.
    #[allow(clippy::too_many_arguments)]
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        study: &Arc<Study>,
        state: &AppState,
        landmarks: Option<&LandmarkSet>,
        landmarks_note: &str,
        comparison: Option<&Comparison>,
        limits: SdLimits,
        smoothed: Option<&Smoothed>,
    ) -> Option<usize> {
        let Some(bone) = state.selected.filter(|&b| b < state.bones.len()) else {
            ui.label("Select a bone to plot its motion.");
            return None;
        };
        self.settings_row(ui, state, landmarks, bone);
        let reference = self.reference(state, bone);
        let curves = self.curves.clone();
        let inputs = Inputs {
            study,
            state,
            landmarks,
            bone,
            reference,
            options: &curves,
        };
        self.update(ui.ctx(), study, &inputs, comparison, smoothed);
        let mut jump = None;
        let next = self.next_event(state.current_frame);
        let updating = self.is_updating();
        let Some((_, computed)) = &self.computed else {
            ui.label("computing the kinematics...");
            return None;
        };
        let (tracked, no_point) = match &computed.tracked {
            Ok((k, why)) => (k, why.clone()),
            Err(e) => {
                ui.label(e);
                return None;
            }
        };
        let mut multict_toggle = self.multict;
        let mut keys = self.key_frames.clone();
        ui.horizontal_wrapped(|ui| {
            ui.label(format!("{}; landmarks {landmarks_note}", tracked.raw.title));
            if computed.raw_trajectory.is_some() {
                ui.colored_label(
                    Color32::from_rgb(150, 230, 255),
                    "trajectory: smoothed (SD-weighted), raw faint",
                );
            }
            if updating {
                ui.weak("updating...");
            }
            match &tracked.report {
                Some(r) => {
                    ui.separator();
                    let n = r.events.len();
                    let s = if n == 1 { "" } else { "s" };
                    ui.label(format!("{n} event{s}: {}", events_text(&r.events)));
                    if ui
                        .add_enabled(!r.events.is_empty(), egui::Button::new("next event"))
                        .clicked()
                    {
                        jump = next;
                    }
                    ui.separator();
                    ui.checkbox(&mut multict_toggle, "multiple CT");
                    if multict_toggle {
                        ui.add(
                            egui::TextEdit::singleline(&mut keys)
                                .hint_text("first, 1/4, 1/2, 3/4, last")
                                .desired_width(110.0),
                        )
                        .on_hover_text("key frames, e.g. 0, 6, 12, 18, 24");
                    }
                    match &computed.multict {
                        Some(Ok(m)) => {
                            ui.label(format!(
                                "dashed: keys {:?}, max deviation {:.1} mm at {:.2} s; events {}",
                                m.key_frames,
                                m.max_deviation_mm,
                                m.max_deviation_s,
                                events_text(&m.events_multict)
                            ));
                        }
                        Some(Err(e)) => {
                            ui.colored_label(Color32::LIGHT_RED, format!("multiple CT: {e}"));
                        }
                        None => {}
                    }
                }
                None => {
                    if let Some(e) = &no_point {
                        ui.separator();
                        ui.weak(format!("no point path: {e}"));
                    }
                }
            }
            if let Some(c) = comparison {
                ui.separator();
                let name = c
                    .path
                    .file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().into());
                match &computed.comparison {
                    Some(Ok(_)) => ui.label(format!("dashed: comparison {name}")),
                    Some(Err(e)) => ui.weak(format!("{name}: {e}")),
                    None => ui.label(""),
                };
                if let Some(text) = difference_text(state, smoothed, c, bone, state.current_frame) {
                    ui.label(text);
                }
            }
        });
        if multict_toggle != self.multict || keys != self.key_frames {
            self.multict = multict_toggle;
            self.key_frames = keys;
            ui.ctx().request_repaint();
        }
        let now = state.time_s(state.current_frame);
        let t_max = state.time_s(state.frame_count.saturating_sub(1)).max(1e-3);
        let link = ui.scope_id().with("plots-x");
        let has_point = tracked.raw.point_mm.is_some();
        let sd = sd_curves(
            state,
            smoothed.map_or(&state.bones[bone].poses[..], |s| s.entries(bone)),
            limits,
        );
        // Exactly the room left: a plot smaller than its resizable panel would shrink the panel
        // frame after frame.
        let height = ui.available_height().max(60.0);
        let plots = 3.0 + f32::from(u8::from(has_point)) + f32::from(u8::from(!sd.is_empty()));
        let width = ((ui.available_width() - (plots - 1.0) * ui.spacing().item_spacing.x) / plots)
            .max(80.0);
        let from_first = self.from_first;
        let main = |s: &DofSeries,
                    pick: &dyn Fn(&DofSeries) -> Option<[Vec<f64>; 3]>,
                    names: [&str; 3]|
         -> Vec<Curve> {
            let Some(values) = pick(s) else {
                return Vec::new();
            };
            curves_of(&s.times_s, &values, names, Stroke::Solid, from_first)
        };
        // The curve shown: the low-pass copy (when a cutoff is set) of the trajectory shown
        // (the smoothed one when its toggle is on). Behind it, faint, the raw curve: the raw
        // trajectory's unfiltered one when the smoothed trajectory is shown, else the
        // unfiltered one of a low-passed curve.
        let solid = tracked.smoothed.as_ref().unwrap_or(&tracked.raw);
        let faint = match (&computed.raw_trajectory, &tracked.smoothed) {
            (Some(raw), _) => Some(&raw.raw),
            (None, Some(_)) => Some(&tracked.raw),
            (None, None) => None,
        };
        // Faint raw, shown, comparison (dashed) curves of one quantity.
        let layered =
            |pick: &dyn Fn(&DofSeries) -> Option<[Vec<f64>; 3]>, names: [&str; 3]| -> Vec<Curve> {
                let mut out = Vec::new();
                if let Some(f) = faint
                    && let Some(v) = pick(f)
                {
                    out.extend(curves_of(&f.times_s, &v, names, Stroke::Faint, from_first));
                }
                out.extend(main(solid, pick, names));
                if let Some(Ok(c)) = &computed.comparison {
                    let s = c.smoothed.as_ref().unwrap_or(&c.raw);
                    if let Some(v) = pick(s) {
                        out.extend(curves_of(&s.times_s, &v, names, Stroke::Dashed, from_first));
                    }
                }
                out
            };
        let mut angles = layered(&|s| Some(s.angles_deg.clone()), tracked.raw.angle_names);
        let shown = solid;
        if !shown.pronation_deg.is_empty() {
            let base = if from_first {
                shown.pronation_deg[0][1]
            } else {
                0.0
            };
            angles.push(Curve {
                name: "pronation-supination (radius/ulna)".into(),
                colour: PRONATION_COLOUR,
                stroke: Stroke::Solid,
                points: shown
                    .pronation_deg
                    .iter()
                    .map(|[t, v]| [*t, v - base])
                    .collect(),
            });
        }
        let xyz = ["X", "Y", "Z"];
        let origin = layered(&|s| Some(s.origin_mm.clone()), xyz);
        let mut point = layered(&|s| s.point_mm.clone(), xyz);
        let mut events: Vec<(f64, Color32)> = tracked.report.as_ref().map_or(Vec::new(), |r| {
            r.events
                .iter()
                .map(|e| (e.start_s, EVENT_COLOURS[0]))
                .collect()
        });
        if let Some(Ok(m)) = &computed.multict {
            let base = |k: usize| {
                if from_first {
                    m.samples.first().map_or(0.0, |s| s.tracked_mm[k])
                } else {
                    0.0
                }
            };
            for (k, name) in xyz.iter().enumerate() {
                point.push(Curve {
                    name: (*name).to_string(),
                    colour: COMPONENT_COLOURS[k],
                    stroke: Stroke::Dashed,
                    points: m
                        .samples
                        .iter()
                        .map(|s| [s.time_s, s.interpolated_mm[k] - base(k)])
                        .collect(),
                });
            }
            events.extend(
                m.events_multict
                    .iter()
                    .map(|e| (e.start_s, EVENT_COLOURS[1])),
            );
        }
        let frame = PlotFrame {
            height,
            width,
            link,
            t_max,
            now,
            events,
        };
        let cost = vec![Curve {
            name: "cost".into(),
            colour: Color32::from_rgb(230, 160, 40),
            stroke: Stroke::Solid,
            points: computed.cost.clone(),
        }];
        let mut clicked = None;
        ui.horizontal(|ui| {
            clicked = clicked.or(frame.show(ui, "angles", "angle (deg)", &angles));
            clicked = clicked.or(frame.show(ui, "origin", "origin (mm)", &origin));
            clicked = clicked.or(frame.show(ui, "cost", "cost", &cost));
            if has_point {
                clicked = clicked.or(frame.show(ui, "point", "point (mm)", &point));
            }
            if !sd.is_empty() {
                clicked = clicked.or(frame.show(ui, "uncertainty", "SD / limit", &sd));
            }
        });
        jump.or(clicked.map(|pt| (pt.x.max(0.0) * state.frame_rate_hz).round() as usize))
    }
}

impl BiplaneApp {
    /// The kinematics of the comparison poses as plotted, once the plots have been drawn.
    pub fn comparison_kinematics(&self) -> Option<&Kinematics> {
        self.session.as_ref()?.plots.comparison_kinematics()
    }

    /// The multiple-CT result on the point path, once drawn with the toggle on.
    pub fn multict_report(&self) -> Option<&MultiCtReport> {
        self.session.as_ref()?.plots.multict_report()
    }

    /// The plots' settings, for edits (point, smoothing, multiple CT).
    pub fn plots_mut(&mut self) -> Option<&mut Plots> {
        self.session.as_mut().map(|s| &mut s.plots)
    }

    /// Whether the plots are computing newer series than those shown.
    pub fn plots_updating(&self) -> bool {
        self.session.as_ref().is_some_and(|s| s.plots.is_updating())
    }
}
