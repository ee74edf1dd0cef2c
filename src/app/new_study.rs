//! The "New study" window (File > New study...): the user picks the parts of a study (a CT or
//! bone volumes, an optional label volume with bone names (typed, or from a name table:
//! ITK-SNAP label descriptions or a `value,name` CSV; a Slicer `.seg.nrrd` names its own), the AP and LAT image folders (or
//! videos, `.cine` files, multi-frame DICOMs) and calibrations, the frame rate, which the rate a
//! video or `.cine` records fills in when its check comes back) with file pickers or by
//! dropping files onto the fields. Each part is checked on a thread of its own as soon as it is
//! picked (dims, frame count, image size against the calibration) and the result shown beside
//! it, naming the file and the reason when it does not fit. "Create" assembles and writes
//! `study.json` through [`crate::io::study_assembly`] (also on a thread) and hands its path
//! back for the app to open. The UI thread never loads anything itself.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, TryRecvError};

use egui::{Color32, Rect};

use crate::io::label_names::load_label_names;
use crate::io::study_assembly::{
    DEFAULT_FRAME_RATE_HZ, StudyParts, ViewParts, check_calibration, check_images, check_labels,
    check_volume, create_study, parse_bone_labels,
};
use crate::io::volume::load_volume;

/// One part of the study the user picks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StudyPart {
    /// The CT (file or DICOM folder).
    Ct,
    /// The label volume.
    Labels,
    /// The name table of a label volume (ITK-SNAP label descriptions, or a `value,name` CSV).
    LabelNames,
    /// One more bone volume (appended).
    BoneVolume,
    /// Images of view 0 (AP) or 1 (LAT).
    Images(usize),
    /// Calibration of view 0 (AP) or 1 (LAT).
    Calibration(usize),
}

impl StudyPart {
    /// The field's label, also what the tests find it by.
    pub fn label(self) -> &'static str {
        match self {
            Self::Ct => "CT",
            Self::Labels => "Label volume",
            Self::LabelNames => "Label name table",
            Self::BoneVolume => "Bone volumes",
            Self::Images(0) => "AP images",
            Self::Images(_) => "LAT images",
            Self::Calibration(0) => "AP calibration",
            Self::Calibration(_) => "LAT calibration",
        }
    }

    /// The picker buttons of the part: label, and whether it picks a folder.
    fn pickers(self) -> &'static [(&'static str, bool)] {
        match self {
            Self::Ct | Self::Labels | Self::BoneVolume => {
                &[("file...", false), ("DICOM folder...", true)]
            }
            Self::Images(_) => &[
                ("folder...", true),
                ("video, .cine or DICOM file...", false),
            ],
            Self::Calibration(_) | Self::LabelNames => &[("file...", false)],
        }
    }
}

/// The outcome of checking one part.
enum Check {
    /// Nothing picked.
    Empty,
    /// Being checked on a thread.
    Running(Receiver<Result<Checked, String>>),
    /// Fits: what it holds.
    Ok(Checked),
    /// Does not fit: the error (file and reason).
    Bad(String),
}

/// What a part holds, once checked.
#[derive(Debug, Clone)]
struct Checked {
    text: String,
    /// Frame size of an image part (px).
    size: Option<(u32, u32)>,
    /// The frame rate an image part's file records (1/s).
    rate: Option<f64>,
}

/// A picked part and its check.
struct Field {
    path: Option<PathBuf>,
    check: Check,
}

impl Field {
    const fn empty() -> Self {
        Self {
            path: None,
            check: Check::Empty,
        }
    }

    /// Takes a finished check's result.
    fn poll(&mut self) {
        if let Check::Running(rx) = &self.check {
            self.check = match rx.try_recv() {
                Ok(Ok(c)) => Check::Ok(c),
                Ok(Err(e)) => Check::Bad(e),
                Err(TryRecvError::Empty) => return,
                Err(TryRecvError::Disconnected) => Check::Bad("the check stopped".into()),
            };
        }
    }

    fn size(&self) -> Option<(u32, u32)> {
        match &self.check {
            Check::Ok(c) => c.size,
            _ => None,
        }
    }
}

/// The "New study" window.
pub struct NewStudyDialog {
    open: bool,
    ctx: egui::Context,
    name: String,
    frame_rate_hz: f64,
    spacing_mm: [f64; 3],
    bone_names: String,
    ct: Field,
    labels: Field,
    label_names: Field,
    bone_volumes: Vec<Field>,
    images: [Field; 2],
    calibrations: [Field; 2],
    lat_offset_s: f64,
    output: String,
    picker: Option<(Option<StudyPart>, Receiver<Option<PathBuf>>)>,
    creating: Option<Receiver<Result<PathBuf, String>>>,
    create_error: Option<String>,
}

impl NewStudyDialog {
    /// A closed dialog that wakes `ctx` when a check finishes.
    pub fn new(ctx: &egui::Context) -> Self {
        Self {
            open: false,
            ctx: ctx.clone(),
            name: String::new(),
            frame_rate_hz: DEFAULT_FRAME_RATE_HZ,
            spacing_mm: [1.0; 3],
            bone_names: String::new(),
            ct: Field::empty(),
            labels: Field::empty(),
            label_names: Field::empty(),
            bone_volumes: Vec::new(),
            images: [Field::empty(), Field::empty()],
            calibrations: [Field::empty(), Field::empty()],
            lat_offset_s: 0.0,
            output: String::new(),
            picker: None,
            creating: None,
            create_error: None,
        }
    }

    /// Shows the window.
    pub fn open(&mut self) {
        self.open = true;
    }

    /// Whether the window is on screen (drops then go to its fields).
    pub fn is_open(&self) -> bool {
        self.open
    }

    /// Sets the study file to write (what the "choose..." button asks for).
    pub fn set_output(&mut self, path: &Path) {
        self.output = path.display().to_string();
    }

    /// Sets the bone names of the labels (`name=label, ...`).
    pub fn set_bone_names(&mut self, text: &str) {
        self.bone_names = text.to_string();
        self.recheck(StudyPart::Labels);
    }

    /// Picks `path` for `part` (as a picker or a drop does) and checks it.
    pub fn set_part(&mut self, part: StudyPart, path: &Path) {
        let field = match part {
            StudyPart::BoneVolume => {
                self.bone_volumes.push(Field::empty());
                self.bone_volumes.last_mut()
            }
            p => self.field_mut(p),
        };
        if let Some(f) = field {
            f.path = Some(path.to_path_buf());
            self.recheck(part);
        }
    }

    /// Whether every picked part has been checked and fits.
    pub fn all_checked(&self) -> bool {
        let mut fields = [&self.ct, &self.labels, &self.label_names]
            .into_iter()
            .chain(&self.bone_volumes)
            .chain(&self.images)
            .chain(&self.calibrations);
        fields.all(|f| match f.check {
            Check::Empty => f.path.is_none(),
            Check::Ok(_) => true,
            Check::Running(_) | Check::Bad(_) => false,
        })
    }

    /// The error of the last "Create", if it failed.
    pub fn create_error(&self) -> Option<&str> {
        self.create_error.as_deref()
    }

    /// The field of `part` (the newest bone volume for [`StudyPart::BoneVolume`]).
    fn field_mut(&mut self, part: StudyPart) -> Option<&mut Field> {
        match part {
            StudyPart::Ct => Some(&mut self.ct),
            StudyPart::Labels => Some(&mut self.labels),
            StudyPart::LabelNames => Some(&mut self.label_names),
            StudyPart::Images(v) => self.images.get_mut(v),
            StudyPart::Calibration(v) => self.calibrations.get_mut(v),
            StudyPart::BoneVolume => self.bone_volumes.last_mut(),
        }
    }

    /// Checks `part` again, and the parts checked against it (labels against the CT and their
    /// name table, a calibration against its images).
    fn recheck(&mut self, part: StudyPart) {
        let spacing = Some(self.spacing_mm);
        let ct = self.ct.path.clone();
        let job: Box<dyn FnOnce() -> Result<Checked, String> + Send> = match part {
            StudyPart::Ct | StudyPart::BoneVolume => {
                let path = if part == StudyPart::Ct {
                    ct
                } else {
                    self.bone_volumes.last().and_then(|f| f.path.clone())
                };
                let Some(path) = path else { return };
                if part == StudyPart::Ct {
                    self.recheck(StudyPart::Labels);
                }
                Box::new(move || {
                    let s = check_volume(&path, spacing).map_err(|e| e.to_string())?;
                    Ok(Checked {
                        text: s.to_string(),
                        size: None,
                        rate: None,
                    })
                })
            }
            StudyPart::Labels => {
                let Some(path) = self.labels.path.clone() else {
                    return;
                };
                let names = parse_bone_labels(&self.bone_names);
                let table = self.label_names.path.clone();
                Box::new(move || {
                    let names = names.map_err(|e| format!("bone names: {e}"))?;
                    let ct = ct.ok_or("pick the CT these labels belong to")?;
                    let ct = load_volume(&ct, spacing.map(glam::DVec3::from_array))
                        .map_err(|e| e.to_string())?;
                    let bones = check_labels(&path, &ct, &names, table.as_deref())
                        .map_err(|e| e.to_string())?;
                    let list: Vec<String> =
                        bones.iter().map(|(n, l)| format!("{n} = {l}")).collect();
                    Ok(Checked {
                        text: format!("bones {}", list.join(", ")),
                        size: None,
                        rate: None,
                    })
                })
            }
            StudyPart::LabelNames => {
                let Some(path) = self.label_names.path.clone() else {
                    return;
                };
                // The labels' bones are named by the table: check them again with it.
                self.recheck(StudyPart::Labels);
                Box::new(move || {
                    let names = load_label_names(&path).map_err(|e| e.to_string())?;
                    let list: Vec<String> = names.iter().map(|(l, n)| format!("{l} {n}")).collect();
                    Ok(Checked {
                        text: format!("{} names: {}", names.len(), list.join(", ")),
                        size: None,
                        rate: None,
                    })
                })
            }
            StudyPart::Images(v) => {
                let Some(path) = self.images[v.min(1)].path.clone() else {
                    return;
                };
                Box::new(move || {
                    let s = check_images(&path).map_err(|e| e.to_string())?;
                    Ok(Checked {
                        text: s.to_string(),
                        size: Some(s.size),
                        rate: s.frame_rate_hz,
                    })
                })
            }
            StudyPart::Calibration(v) => {
                let Some(path) = self.calibrations[v.min(1)].path.clone() else {
                    return;
                };
                let size = self.images[v.min(1)].size();
                Box::new(move || {
                    let c = check_calibration(&path, size).map_err(|e| e.to_string())?;
                    let against = if size.is_some() {
                        "matches the images"
                    } else {
                        "images not checked yet"
                    };
                    Ok(Checked {
                        text: format!(
                            "camera for {}x{} px, source at {:.0} mm from the lab origin ({against})",
                            c.width,
                            c.height,
                            c.center().length()
                        ),
                        size: None,
                        rate: None,
                    })
                })
            }
        };
        let (tx, rx) = mpsc::channel();
        let ctx = self.ctx.clone();
        let spawned = std::thread::Builder::new()
            .name("biplane-check".into())
            .spawn(move || {
                let _ = tx.send(job());
                ctx.request_repaint();
            });
        if let Some(f) = self.field_mut(part) {
            f.check = match spawned {
                Ok(_) => Check::Running(rx),
                Err(e) => Check::Bad(format!("could not start the check: {e}")),
            };
        }
    }

    /// The parts as picked.
    fn parts(&self) -> Result<StudyParts, String> {
        let view = |v: usize, name: &str, offset: f64| -> Result<ViewParts, String> {
            let missing = |p: StudyPart| format!("pick the {}", p.label());
            Ok(ViewParts {
                name: name.to_string(),
                images: self.images[v]
                    .path
                    .clone()
                    .ok_or(missing(StudyPart::Images(v)))?,
                calibration: self.calibrations[v]
                    .path
                    .clone()
                    .ok_or(missing(StudyPart::Calibration(v)))?,
                time_offset_s: offset,
            })
        };
        Ok(StudyParts {
            name: self.name.clone(),
            frame_rate_hz: self.frame_rate_hz,
            ct: self.ct.path.clone(),
            spacing_mm: Some(self.spacing_mm),
            labels: self.labels.path.clone(),
            label_names: self.label_names.path.clone(),
            bone_labels: parse_bone_labels(&self.bone_names)
                .map_err(|e| format!("bone names: {e}"))?,
            bone_volumes: self
                .bone_volumes
                .iter()
                .filter_map(|f| f.path.clone())
                .collect(),
            views: vec![view(0, "AP", 0.0)?, view(1, "LAT", self.lat_offset_s)?],
            roles: Default::default(),
        })
    }

    /// Assembles and writes the study on a thread.
    fn create(&mut self) {
        let out = PathBuf::from(self.output.trim());
        let parts = match self.parts() {
            Ok(p) if !self.output.trim().is_empty() => p,
            Ok(_) => {
                self.create_error = Some("choose where to write the study file".into());
                return;
            }
            Err(e) => {
                self.create_error = Some(e);
                return;
            }
        };
        self.create_error = None;
        let (tx, rx) = mpsc::channel();
        let ctx = self.ctx.clone();
        let spawned = std::thread::Builder::new()
            .name("biplane-new-study".into())
            .spawn(move || {
                let r = create_study(&parts, &out)
                    .map(|_| out)
                    .map_err(|e| e.to_string());
                let _ = tx.send(r);
                ctx.request_repaint();
            });
        match spawned {
            Ok(_) => self.creating = Some(rx),
            Err(e) => self.create_error = Some(format!("could not start: {e}")),
        }
    }

    /// Opens a file or folder picker for `part` (`None`: the output file) on its own thread.
    fn pick(&mut self, part: Option<StudyPart>, folder: bool) {
        if self.picker.is_some() {
            return;
        }
        let (tx, rx) = mpsc::channel();
        let ctx = self.ctx.clone();
        let spawned = std::thread::Builder::new()
            .name("biplane-dialog".into())
            .spawn(move || {
                let d = rfd::FileDialog::new();
                let path = match (part, folder) {
                    (None, _) => d
                        .add_filter("study", &["json"])
                        .set_file_name("study.json")
                        .save_file(),
                    (Some(_), true) => d.pick_folder(),
                    (Some(_), false) => d.pick_file(),
                };
                let _ = tx.send(path);
                ctx.request_repaint();
            });
        if spawned.is_ok() {
            self.picker = Some((part, rx));
        }
    }

    fn poll(&mut self) -> Option<PathBuf> {
        for f in [&mut self.ct, &mut self.labels, &mut self.label_names]
            .into_iter()
            .chain(&mut self.bone_volumes)
            .chain(&mut self.calibrations)
        {
            f.poll();
        }
        // A calibration is checked against the size of its images: again when they change.
        for v in 0..2 {
            let was_running = matches!(self.images[v].check, Check::Running(_));
            self.images[v].poll();
            if was_running && !matches!(self.images[v].check, Check::Running(_)) {
                self.recheck(StudyPart::Calibration(v));
                if let Check::Ok(Checked { rate: Some(r), .. }) = &self.images[v].check {
                    self.frame_rate_hz = *r;
                }
            }
        }
        let picked = self
            .picker
            .as_ref()
            .and_then(|(part, rx)| match rx.try_recv() {
                Ok(path) => Some((*part, path)),
                Err(TryRecvError::Disconnected) => Some((*part, None)),
                Err(TryRecvError::Empty) => None,
            });
        if let Some((part, path)) = picked {
            self.picker = None;
            match (part, path) {
                (Some(p), Some(path)) => self.set_part(p, &path),
                (None, Some(path)) => self.set_output(&path),
                (_, None) => {}
            }
        }
        if let Some(rx) = &self.creating {
            match rx.try_recv() {
                Ok(Ok(path)) => {
                    self.creating = None;
                    self.open = false;
                    return Some(path);
                }
                Ok(Err(e)) => {
                    self.creating = None;
                    self.create_error = Some(e);
                }
                Err(TryRecvError::Disconnected) => {
                    self.creating = None;
                    self.create_error = Some("the study writer stopped".into());
                }
                Err(TryRecvError::Empty) => {}
            }
        }
        None
    }

    /// Draws the window when open; files dropped on a field go to it. Returns the study file
    /// once written, for the app to open.
    pub fn show(&mut self, ctx: &egui::Context) -> Option<PathBuf> {
        let written = self.poll();
        if !self.open {
            return written;
        }
        let (dropped, pointer, hovering) = ctx.input(|i| {
            let dropped: Vec<PathBuf> = i
                .raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
                .collect();
            (
                dropped,
                i.pointer.latest_pos(),
                !i.raw.hovered_files.is_empty(),
            )
        });
        let mut rows: Vec<(StudyPart, Rect)> = Vec::new();
        let mut open = self.open;
        egui::Window::new("New study")
            .open(&mut open)
            .default_pos([40.0, 40.0])
            .default_width(640.0)
            .collapsible(false)
            .show(ctx, |ui| {
                ui.label("Pick each part or drop it onto its field; each is checked as it comes.");
                egui::Grid::new("new-study-general")
                    .num_columns(2)
                    .show(ui, |ui| {
                        ui.label("Name");
                        ui.text_edit_singleline(&mut self.name);
                        ui.end_row();
                        ui.label("Frame rate (1/s)");
                        ui.add(
                            egui::DragValue::new(&mut self.frame_rate_hz).range(0.1..=1_000_000.0),
                        );
                        ui.end_row();
                        ui.label("LAT time offset (s)");
                        ui.add(egui::DragValue::new(&mut self.lat_offset_s).speed(0.001));
                        ui.end_row();
                        ui.label("TIFF voxel size (mm)");
                        ui.horizontal(|ui| {
                            let mut changed = false;
                            for s in &mut self.spacing_mm {
                                changed |= ui
                                    .add(egui::DragValue::new(s).speed(0.01).range(1e-3..=100.0))
                                    .changed();
                            }
                            if changed {
                                self.recheck(StudyPart::Ct);
                            }
                        });
                        ui.end_row();
                    });
                ui.separator();
                for part in [StudyPart::Ct, StudyPart::Labels, StudyPart::LabelNames] {
                    rows.push((part, self.part_row(ui, part)));
                }
                ui.horizontal(|ui| {
                    ui.label("Bone names of the labels");
                    let r = ui.add(
                        egui::TextEdit::singleline(&mut self.bone_names)
                            .hint_text("radius=1, ulna=2 (blank: the table's or label N)"),
                    );
                    if r.lost_focus() {
                        self.recheck(StudyPart::Labels);
                    }
                });
                rows.push((
                    StudyPart::BoneVolume,
                    self.part_row(ui, StudyPart::BoneVolume),
                ));
                ui.separator();
                for v in 0..2 {
                    rows.push((
                        StudyPart::Images(v),
                        self.part_row(ui, StudyPart::Images(v)),
                    ));
                    rows.push((
                        StudyPart::Calibration(v),
                        self.part_row(ui, StudyPart::Calibration(v)),
                    ));
                }
                ui.separator();
                ui.horizontal(|ui| {
                    ui.label("Study file");
                    ui.add(
                        egui::TextEdit::singleline(&mut self.output)
                            .hint_text("where to write study.json")
                            .desired_width(380.0),
                    );
                    if ui.button("choose...").clicked() {
                        self.pick(None, false);
                    }
                });
                ui.horizontal(|ui| {
                    let ready = self.all_checked() && self.creating.is_none();
                    if ui
                        .add_enabled(ready, egui::Button::new("Create and open"))
                        .clicked()
                    {
                        self.create();
                    }
                    if self.creating.is_some() {
                        ui.spinner();
                        ui.label("checking all parts together and writing the study...");
                    }
                });
                if let Some(e) = &self.create_error {
                    ui.colored_label(Color32::from_rgb(255, 140, 140), e);
                }
                if hovering && let Some(p) = pointer {
                    for (_, r) in rows.iter().filter(|(_, r)| r.contains(p)) {
                        ui.painter().rect_stroke(
                            *r,
                            3.0,
                            egui::Stroke::new(2.0, Color32::from_rgb(255, 235, 60)),
                            egui::StrokeKind::Outside,
                        );
                    }
                }
            });
        self.open = open;
        if let Some(p) = pointer
            && let Some((part, _)) = rows.iter().find(|(_, r)| r.contains(p))
        {
            for path in &dropped {
                self.set_part(*part, path);
            }
        }
        written
    }

    /// One part's row: label, path, pickers, and the check's outcome. Returns its rect (the
    /// drop target).
    fn part_row(&mut self, ui: &mut egui::Ui, part: StudyPart) -> Rect {
        let r = ui.vertical(|ui| {
            ui.horizontal(|ui| {
                ui.strong(part.label());
                for &(text, folder) in part.pickers() {
                    if ui.small_button(text).clicked() {
                        self.pick(Some(part), folder);
                    }
                }
                if part == StudyPart::BoneVolume
                    && !self.bone_volumes.is_empty()
                    && ui.small_button("clear").clicked()
                {
                    self.bone_volumes.clear();
                }
            });
            let fields: Vec<&Field> = match part {
                StudyPart::BoneVolume => self.bone_volumes.iter().collect(),
                StudyPart::Ct => vec![&self.ct],
                StudyPart::Labels => vec![&self.labels],
                StudyPart::LabelNames => vec![&self.label_names],
                StudyPart::Images(v) => vec![&self.images[v]],
                StudyPart::Calibration(v) => vec![&self.calibrations[v]],
            };
            for f in fields {
                field_status(ui, f);
            }
            if part == StudyPart::BoneVolume && self.bone_volumes.is_empty() {
                ui.weak("none (a CT without labels is one bone)");
            }
        });
        r.response.rect
    }
}

/// A field's path and the outcome of its check.
fn field_status(ui: &mut egui::Ui, f: &Field) {
    ui.horizontal_wrapped(|ui| {
        match &f.path {
            Some(p) => ui.monospace(p.display().to_string()),
            None => ui.weak("not picked (drop a file here)"),
        };
        match &f.check {
            Check::Empty => {}
            Check::Running(_) => {
                ui.spinner();
            }
            Check::Ok(c) => {
                ui.colored_label(Color32::from_rgb(130, 220, 130), format!("ok: {}", c.text));
            }
            Check::Bad(e) => {
                ui.colored_label(Color32::from_rgb(255, 140, 140), e);
            }
        }
    });
}
