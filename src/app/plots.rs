//! Kinematics plots (egui_plot) of the selected bone, computed by the kinematics module the
//! way `biplane kinematics` computes them: a choice of reference bone (or the lab), by default
//! the ISB joint of the bone (radius and ulna relative to the humerus: flexion-extension,
//! varus-valgus and internal-external rotation, with the forearm's pronation-supination of
//! the radius relative to the ulna beside them), the moving frame's origin, the registration
//! cost, and the path of a chosen point (a landmark of the bone, the frame origin, or typed CT
//! coordinates) in the reference frame. A click on a plot jumps to that frame.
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
//! The title says where the frames come from: ISB frames from the study's landmark file or
//! from landmarks suggested from the CT labels, principal axes where landmarks are missing,
//! or CT axes at the centroid when there are no landmarks at all.

use std::hash::{DefaultHasher, Hash, Hasher};

use egui::Color32;
use egui_plot::{Legend, Line, LineStyle, Plot, PlotPoint, PlotPoints, Points, VLine};
use glam::{DMat3, DVec3};

use crate::io::pose_csv::PoseTable;
use crate::kinematics::landmarks::{HUMERUS, RADIUS, ULNA};
use crate::kinematics::multict_report::{MultiCtOptions, MultiCtReport, multict};
use crate::kinematics::report::{
    KinematicsOptions, KinematicsReport, KinematicsRow, ORIGIN_POINT, Pair, kinematics, unwrap_deg,
};
use crate::kinematics::{
    AnatomicalFrame, Butterworth2, Event, FrameSource, Landmark, LandmarkSet, LandmarkSource,
    anatomical_frame, cardan_zxy, relative_motion,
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

/// Colour of the pronation-supination curve.
const PRONATION_COLOUR: Color32 = Color32::from_rgb(220, 120, 230);

/// Colour of the tracked path's event markers and of the multiple-CT path's.
const EVENT_COLOURS: [Color32; 2] = [
    Color32::from_rgb(230, 70, 70),
    Color32::from_rgb(240, 200, 60),
];

/// The landmark name under which typed CT coordinates are handed to the kinematics code.
pub const TYPED_POINT: &str = "typed point";

/// The point followed in the point-path plot.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum PointChoice {
    /// `biplane kinematics`' default: the radial head centre for the radius, else the moving
    /// frame's origin.
    #[default]
    Default,
    /// A landmark of the moving bone, or [`ORIGIN_POINT`].
    Named(String),
    /// A point typed in CT coordinates of the moving bone (mm).
    Typed([f64; 3]),
}

/// The six DOF (and the point path) of one bone over time, from one set of poses.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DofSeries {
    /// What is plotted, e.g. "radius relative to humerus (ISB frame, ISB frame)".
    pub title: String,
    /// Names of the three angles (ISB JCS order: about Z, floating X, Y).
    pub angle_names: [&'static str; 3],
    /// Time of each sample (s).
    pub times_s: Vec<f64>,
    /// The three JCS angles (degrees), in the order of `angle_names`.
    pub angles_deg: [Vec<f64>; 3],
    /// Moving frame origin X, Y, Z (mm) in the reference frame.
    pub origin_mm: [Vec<f64>; 3],
    /// The followed point X, Y, Z (mm) in the reference frame, with a reference bone.
    pub point_mm: Option<[Vec<f64>; 3]>,
    /// `(time s, degrees)` of the radius's pronation (+) relative to the ulna, where both are
    /// posed (empty when not plotted).
    pub pronation_deg: Vec<[f64; 2]>,
}

/// The kinematics of one set of poses: raw, smoothed and, with landmarks for a pair, the
/// `biplane kinematics` report they came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    /// Raw values.
    pub raw: DofSeries,
    /// Low-pass copy, when a cutoff is set.
    pub smoothed: Option<DofSeries>,
    /// The report (pair with landmarks only).
    pub report: Option<KinematicsReport>,
}

/// The anatomical frame of bone `name` with centroid `centroid_ct`: from the landmarks (ISB,
/// else principal axes), else CT axes at the centroid.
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

fn frame_kind(f: &FrameSource) -> &'static str {
    match f {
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

/// The reference bone plotted by default for `bone`: the humerus for the radius and the ulna
/// (the elbow's JCS; the reference study's Fig. 4 pair), else the lab.
pub fn default_reference(state: &AppState, bone: usize) -> Option<usize> {
    let name = &state.bones.get(bone)?.name;
    if name == RADIUS || name == ULNA {
        state.bone_index(HUMERUS)
    } else {
        None
    }
}

/// Names of the three JCS angles of `moving` relative to `reference` (`None`: the lab).
pub fn angle_names(moving: &str, reference: Option<&str>) -> [&'static str; 3] {
    match reference {
        Some(r) if moving == RADIUS && r == ULNA => {
            ["flexion (Z)", "abduction (X)", "pronation-supination (Y)"]
        }
        Some(_) => [
            "flexion-extension (Z)",
            "varus-valgus (X)",
            "int-ext rotation (Y)",
        ],
        None => ["about Z", "about X", "about Y"],
    }
}

/// Settings of the curves: the point followed and the smoothing cutoff (Hz, 0 = raw).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CurveOptions {
    /// The point followed.
    pub point: PointChoice,
    /// Low-pass cutoff (Hz); 0 for none.
    pub smooth_hz: f64,
}

/// What the kinematics of one pose set are computed from.
pub struct Inputs<'a> {
    /// The study (frame rate, source path for messages).
    pub study: &'a Study,
    /// Bone names, centroids and frame rate.
    pub state: &'a AppState,
    /// The study's landmarks, if any.
    pub landmarks: Option<&'a LandmarkSet>,
    /// Moving bone index.
    pub bone: usize,
    /// Reference bone index (`None`: the lab).
    pub reference: Option<usize>,
    /// Point and smoothing.
    pub options: &'a CurveOptions,
}

impl Inputs<'_> {
    fn name(&self, i: usize) -> Result<String, String> {
        self.state
            .bones
            .get(i)
            .map(|b| b.name.clone())
            .ok_or_else(|| format!("no bone {i}"))
    }

    /// The landmark set the kinematics code sees and the point name to ask for: a typed point
    /// becomes a landmark of the moving bone called [`TYPED_POINT`].
    fn landmarks_and_point(&self) -> Result<(LandmarkSet, Option<String>), String> {
        let mut set = self
            .landmarks
            .cloned()
            .ok_or("no landmarks: the point path needs anatomical frames")?;
        let point = match &self.options.point {
            PointChoice::Default => None,
            PointChoice::Named(n) => Some(n.clone()),
            PointChoice::Typed(p) => {
                set.insert(Landmark {
                    bone: self.name(self.bone)?,
                    name: TYPED_POINT.into(),
                    position_mm: DVec3::from_array(*p),
                    source: LandmarkSource::Picked,
                    method: Some("typed CT coordinates".into()),
                });
                Some(TYPED_POINT.into())
            }
        };
        Ok((set, point))
    }

    fn pair(&self, reference: usize) -> Result<Pair, String> {
        Ok(Pair {
            moving: self.name(self.bone)?,
            reference: self.name(reference)?,
        })
    }

    fn filter(&self) -> Result<Option<Butterworth2>, String> {
        (self.options.smooth_hz > 0.0)
            .then(|| Butterworth2::low_pass(self.options.smooth_hz, self.state.frame_rate_hz))
            .transpose()
            .map_err(|e| e.to_string())
    }
}

/// The `biplane kinematics` report of the pair of `inputs` from `table`, or why there is none
/// (no reference bone, no landmarks, no poses of one of the bones).
pub fn pair_report(inputs: &Inputs, table: &PoseTable) -> Result<KinematicsReport, String> {
    let reference = inputs.reference.ok_or("no reference bone")?;
    let (set, point) = inputs.landmarks_and_point()?;
    let smooth_hz = (inputs.options.smooth_hz > 0.0).then_some(inputs.options.smooth_hz);
    let options = KinematicsOptions {
        pair: inputs.pair(reference)?,
        point,
        smooth_hz,
        ..KinematicsOptions::default()
    };
    kinematics(inputs.study, &set, table, &options).map_err(|e| e.to_string())
}

/// The simulated multiple-CT method on the pair and point of `inputs` from `table`, with key
/// frames `keys` (`None`: first, 1/4, 1/2, 3/4, last).
pub fn pair_multict(
    inputs: &Inputs,
    table: &PoseTable,
    keys: Option<Vec<usize>>,
) -> Result<MultiCtReport, String> {
    let reference = inputs.reference.ok_or("no reference bone")?;
    let (set, point) = inputs.landmarks_and_point()?;
    let options = MultiCtOptions {
        pair: inputs.pair(reference)?,
        point,
        key_frames: keys,
        ..MultiCtOptions::default()
    };
    multict(&set, table, &options).map_err(|e| e.to_string())
}

/// The series of a report's rows (raw or smoothed); pronation only for a pair other than
/// radius:ulna (where it is the third angle already).
fn series_from_rows(rows: &[KinematicsRow], title: &str, names: [&'static str; 3]) -> DofSeries {
    let col = |f: &dyn Fn(&KinematicsRow) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let xyz = |f: &dyn Fn(&KinematicsRow) -> [f64; 3]| {
        std::array::from_fn(|k| rows.iter().map(|r| f(r)[k]).collect())
    };
    let forearm_itself = names[2].starts_with("pronation");
    DofSeries {
        title: title.to_string(),
        angle_names: names,
        times_s: col(&|r| r.time_s),
        angles_deg: [
            col(&|r| r.flexion_deg),
            col(&|r| r.varus_deg),
            col(&|r| r.rotation_deg),
        ],
        origin_mm: xyz(&|r| r.origin_mm),
        point_mm: Some(xyz(&|r| r.point_mm)),
        pronation_deg: if forearm_itself {
            Vec::new()
        } else {
            rows.iter()
                .filter_map(|r| Some([r.time_s, r.pronation_deg?]))
                .collect()
        },
    }
}

/// The series of bone `inputs.bone` relative to `inputs.reference` (`None`: the lab) from
/// `table` without the kinematics report: the frames of [`bone_frame`], no point path. `None`
/// when the bones have no poses in common.
pub fn dof_series(inputs: &Inputs, table: &PoseTable) -> Option<DofSeries> {
    let state = inputs.state;
    let b = state.bones.get(inputs.bone)?;
    let moving = bone_frame(inputs.landmarks, &b.name, b.centroid_ct);
    let reference = inputs.reference.and_then(|r| state.bones.get(r));
    let mut s = DofSeries {
        angle_names: angle_names(&b.name, reference.map(|r| r.name.as_str())),
        ..DofSeries::default()
    };
    let mut push = |t: f64, r: &DMat3, o: DVec3| {
        let a = cardan_zxy(r);
        s.times_s.push(t);
        for (k, v) in [a.flexion_deg, a.varus_deg, a.rotation_deg]
            .into_iter()
            .enumerate()
        {
            s.angles_deg[k].push(v);
            s.origin_mm[k].push(o[k]);
        }
    };
    let title = match reference {
        Some(rb) => {
            let reference = bone_frame(inputs.landmarks, &rb.name, rb.centroid_ct);
            let motion = relative_motion(table, &reference, &moving).ok()?;
            for (t, p) in motion.times_s.iter().zip(&motion.poses) {
                push(*t, &p.rotation, p.translation);
            }
            format!(
                "{} relative to {} ({}, {})",
                b.name,
                rb.name,
                frame_kind(&moving.source),
                frame_kind(&reference.source)
            )
        }
        None => {
            for r in table.rows.iter().filter(|r| r.bone == b.name) {
                let a = moving.in_lab(&r.pose);
                push(r.time_s, &a.rotation, a.translation);
            }
            format!("{} in the lab ({})", b.name, frame_kind(&moving.source))
        }
    };
    s.title = title;
    (!s.times_s.is_empty()).then_some(s)
}

/// `series` low-passed column by column by `filter` (angles unwrapped first, as
/// `biplane kinematics --smooth` does).
fn low_passed(series: &DofSeries, filter: &Butterworth2) -> DofSeries {
    let smooth = |v: &[f64], angle: bool| {
        let mut v = v.to_vec();
        if angle {
            unwrap_deg(&mut v);
        }
        filter.filtfilt(&v)
    };
    DofSeries {
        angles_deg: std::array::from_fn(|k| smooth(&series.angles_deg[k], true)),
        origin_mm: std::array::from_fn(|k| smooth(&series.origin_mm[k], false)),
        point_mm: series
            .point_mm
            .as_ref()
            .map(|p| std::array::from_fn(|k| smooth(&p[k], false))),
        ..series.clone()
    }
}

/// The kinematics of `table` for `inputs`: the report's rows where the pair has landmarks,
/// else [`dof_series`]; `Err` says why nothing can be plotted. The second value says why a
/// pair has no point path (when it has none).
pub fn kinematics_of(
    inputs: &Inputs,
    table: &PoseTable,
) -> Result<(Kinematics, Option<String>), String> {
    let filter = inputs.filter()?;
    let moving = inputs.name(inputs.bone)?;
    let reference = inputs.reference.map(|r| inputs.name(r)).transpose()?;
    let names = angle_names(&moving, reference.as_deref());
    let report = inputs.reference.map(|_| pair_report(inputs, table));
    match report {
        Some(Ok(r)) => {
            let title = format!(
                "{moving} relative to {} ({}, {}), point {}",
                r.pair.reference,
                frame_kind(&r.moving_frame),
                frame_kind(&r.reference_frame),
                r.point
            );
            let raw = series_from_rows(&r.rows, &title, names);
            let smoothed = r
                .smoothed
                .as_ref()
                .map(|rows| series_from_rows(rows, &title, names));
            Ok((
                Kinematics {
                    raw,
                    smoothed,
                    report: Some(r),
                },
                None,
            ))
        }
        other => {
            let why = other.and_then(Result::err);
            let raw = dof_series(inputs, table)
                .ok_or("no poses to plot yet: set a pose or track some frames")?;
            let smoothed = filter.map(|f| low_passed(&raw, &f));
            Ok((
                Kinematics {
                    raw,
                    smoothed,
                    report: None,
                },
                why,
            ))
        }
    }
}

/// Parses a key-frame list such as `0, 6, 12` (empty: `None`, the default keys).
pub fn parse_key_frames(text: &str) -> Result<Option<Vec<usize>>, String> {
    let text = text.trim();
    if text.is_empty() {
        return Ok(None);
    }
    text.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| format!("{s:?} is not a frame number"))
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

/// Everything the plots draw, recomputed when poses or settings change.
struct Computed {
    tracked: Result<(Kinematics, Option<String>), String>,
    comparison: Option<Result<Kinematics, String>>,
    multict: Option<Result<MultiCtReport, String>>,
    /// `(time s, cost)` of every tracked (not hand-set) frame with a cost.
    cost: Vec<[f64; 2]>,
}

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
    computed: Option<(u64, Computed)>,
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

/// A hash of what the kinematics depend on in a landmark set (so edits in the landmarks
/// panel recompute the plots).
fn hash_landmarks(set: Option<&LandmarkSet>, h: &mut DefaultHasher) {
    for l in set.map_or(&[][..], |s| &s.landmarks[..]) {
        (&l.bone, &l.name, l.position_mm.to_array().map(f64::to_bits)).hash(h);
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

/// One line per event: start .. end and displacement.
fn events_text(events: &[Event]) -> String {
    if events.is_empty() {
        return "none".into();
    }
    events
        .iter()
        .map(|e| {
            format!(
                "{:.2}-{:.2} s {:.1} mm",
                e.start_s, e.end_s, e.displacement_mm
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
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

    /// Recomputes the curves when poses, landmarks, comparison or settings changed.
    fn update(&mut self, inputs: &Inputs, comparison: Option<&super::comparison::Comparison>) {
        let mut h = DefaultHasher::new();
        (
            inputs.state.revision,
            inputs.bone,
            inputs.reference,
            format!("{:?}", self.curves),
            self.multict.then_some(&self.key_frames),
            comparison.map(|c| &c.path),
        )
            .hash(&mut h);
        hash_landmarks(inputs.landmarks, &mut h);
        let key = h.finish();
        if self.computed.as_ref().is_some_and(|(k, _)| *k == key) {
            return;
        }
        let table = inputs.state.pose_table();
        let multict = self.multict.then(|| {
            parse_key_frames(&self.key_frames).and_then(|k| pair_multict(inputs, &table, k))
        });
        let comparison = comparison.map(|c| kinematics_of(inputs, &c.table).map(|(k, _)| k));
        let cost = inputs.state.bones[inputs.bone]
            .poses
            .iter()
            .enumerate()
            .filter_map(|(f, p)| {
                let p = p.as_ref()?;
                (p.status != Some(FrameStatus::Keyframe)).then_some(())?;
                p.cost.map(|c| [inputs.state.time_s(f), c])
            })
            .collect();
        let computed = Computed {
            tracked: kinematics_of(inputs, &table),
            comparison,
            multict,
            cost,
        };
        self.computed = Some((key, computed));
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
    /// from; `comparison` adds dashed curves and `difference` the per-frame readout.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        study: &Study,
        state: &AppState,
        landmarks: Option<&LandmarkSet>,
        landmarks_note: &str,
        comparison: Option<&super::comparison::Comparison>,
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
        self.update(&inputs, comparison);
        let mut jump = None;
        let next = self.next_event(state.current_frame);
        let Some((_, computed)) = &self.computed else {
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
                if let Some(text) =
                    super::comparison::difference_text(state, c, bone, state.current_frame)
                {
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
        // Exactly the room left: a plot smaller than its resizable panel would shrink the panel
        // frame after frame.
        let height = ui.available_height().max(60.0);
        let plots = if has_point { 4.0 } else { 3.0 };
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
        // Raw (faint when smoothed), smoothed, comparison (dashed) curves of one quantity.
        let layered =
            |pick: &dyn Fn(&DofSeries) -> Option<[Vec<f64>; 3]>, names: [&str; 3]| -> Vec<Curve> {
                let mut out = Vec::new();
                match &tracked.smoothed {
                    Some(sm) => {
                        if let Some(v) = pick(&tracked.raw) {
                            out.extend(curves_of(
                                &tracked.raw.times_s,
                                &v,
                                names,
                                Stroke::Faint,
                                from_first,
                            ));
                        }
                        out.extend(main(sm, pick, names));
                    }
                    None => out.extend(main(&tracked.raw, pick, names)),
                }
                if let Some(Ok(c)) = &computed.comparison {
                    let s = c.smoothed.as_ref().unwrap_or(&c.raw);
                    if let Some(v) = pick(s) {
                        out.extend(curves_of(&s.times_s, &v, names, Stroke::Dashed, from_first));
                    }
                }
                out
            };
        let mut angles = layered(&|s| Some(s.angles_deg.clone()), tracked.raw.angle_names);
        let shown = tracked.smoothed.as_ref().unwrap_or(&tracked.raw);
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
        });
        jump.or(clicked.map(|pt| (pt.x.max(0.0) * state.frame_rate_hz).round() as usize))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_frame_lists_parse_and_reject_garbage() {
        assert_eq!(parse_key_frames("  "), Ok(None));
        assert_eq!(parse_key_frames("0, 6 12,18"), Ok(Some(vec![0, 6, 12, 18])));
        assert!(parse_key_frames("0, x").unwrap_err().contains("\"x\""));
    }

    #[test]
    fn angle_names_follow_the_pair() {
        assert_eq!(
            angle_names(RADIUS, Some(ULNA))[2],
            "pronation-supination (Y)"
        );
        assert_eq!(angle_names(ULNA, Some(HUMERUS))[0], "flexion-extension (Z)");
        assert_eq!(angle_names(HUMERUS, None)[1], "about X");
    }
}
