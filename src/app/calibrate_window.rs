//! The "Calibrate a view" window (File > Calibrate a view from an object...): pick an object
//! file (`name,x_mm,y_mm,z_mm`) and a calibration image (PNG, TIFF), click the markers on the
//! image in the listed order (each click snaps to a bead that [`detect_beads`] found within a
//! few pixels), skip the unseen ones, undo; from six clicks on the camera is fitted and every
//! marker's projection drawn, and a click near a projection assigns that marker. The camera is
//! saved as MayaCam 2.0 (`.txt`) or study.json's inline camera (`.json`) by
//! [`save_camera`]. The click state lives in [`super::calibration_clicks`]; loading runs on its
//! own thread.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, TryRecvError};

use egui::{Color32, ColorImage, Pos2, Rect, Sense, Stroke, TextureHandle, TextureOptions, pos2};
use glam::{DVec2, DVec3};

use super::calibration_clicks::{BEAD_SNAP_PX, CalibrationClicks};
use crate::calibrate::points::parse_object;
use crate::calibrate::{CameraFileFormat, save_camera};
use crate::io::image_sequence::decode_image_file;
use crate::model::XrayFrame;
use crate::rsa::detect::{DetectSettings, detect_beads};

/// Largest side of the image on screen (points).
const IMAGE_SIDE: f32 = 620.0;

const RED: Color32 = Color32::from_rgb(255, 110, 110);
const GREEN: Color32 = Color32::from_rgb(120, 230, 120);
const YELLOW: Color32 = Color32::from_rgb(255, 235, 60);
const CYAN: Color32 = Color32::from_rgb(0, 200, 255);
const MAGENTA: Color32 = Color32::from_rgb(255, 60, 220);

/// Which path a file dialog is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pick {
    Object,
    Image,
    Save,
}

/// What the loading thread sends back.
struct Loaded {
    markers: Vec<(String, DVec3)>,
    image: ColorImage,
    size: (u32, u32),
    beads: Vec<DVec2>,
}

/// The Calibrate window.
pub struct CalibrateWindow {
    open: bool,
    ctx: egui::Context,
    object: String,
    image: String,
    save_path: String,
    bead_diameter_px: f64,
    picker: Option<(Pick, Receiver<Option<PathBuf>>)>,
    loading: Option<Receiver<Result<Loaded, String>>>,
    clicks: Option<CalibrationClicks>,
    texture: Option<TextureHandle>,
    /// The image's screen rectangle in the last frame.
    image_rect: Option<Rect>,
    error: Option<String>,
    saved: Option<PathBuf>,
}

impl CalibrateWindow {
    /// A closed window that wakes `ctx` when loading finishes.
    pub fn new(ctx: &egui::Context) -> Self {
        Self {
            open: false,
            ctx: ctx.clone(),
            object: String::new(),
            image: String::new(),
            save_path: String::new(),
            bead_diameter_px: 8.0,
            picker: None,
            loading: None,
            clicks: None,
            texture: None,
            image_rect: None,
            error: None,
            saved: None,
        }
    }

    /// Shows the window.
    pub fn open(&mut self) {
        self.open = true;
    }

    /// Whether the window is on screen.
    pub fn is_open(&self) -> bool {
        self.open
    }

    /// Sets the object file (what its "choose..." button asks for).
    pub fn set_object(&mut self, path: &Path) {
        self.object = path.display().to_string();
    }

    /// Sets the calibration image.
    pub fn set_image(&mut self, path: &Path) {
        self.image = path.display().to_string();
    }

    /// Sets where Save writes the camera (`.json`: inline, else MayaCam 2.0).
    pub fn set_save_path(&mut self, path: &Path) {
        self.save_path = path.display().to_string();
    }

    /// Starts reading the object and the image (and finding its beads) on its own thread.
    pub fn load(&mut self) {
        let (object, image) = (PathBuf::from(&self.object), PathBuf::from(&self.image));
        let diameter = self.bead_diameter_px;
        let (tx, rx) = mpsc::channel();
        let ctx = self.ctx.clone();
        self.error = None;
        let spawned = std::thread::Builder::new()
            .name("biplane-calibrate-load".into())
            .spawn(move || {
                let _ = tx.send(load(&object, &image, diameter));
                ctx.request_repaint();
            });
        match spawned {
            Ok(_) => self.loading = Some(rx),
            Err(e) => self.error = Some(format!("cannot start loading: {e}")),
        }
    }

    /// Whether the files are being read.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    /// The markers, clicks and fit, once loaded.
    pub fn clicks(&self) -> Option<&CalibrationClicks> {
        self.clicks.as_ref()
    }

    /// The error or message shown, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Where the camera was last saved.
    pub fn saved(&self) -> Option<&Path> {
        self.saved.as_deref()
    }

    /// Screen position of image pixel `px` in the last frame (where a click records it).
    pub fn image_to_screen(&self, px: DVec2) -> Option<Pos2> {
        let (rect, (w, h)) = (self.image_rect?, self.clicks.as_ref()?.size());
        Some(pos2(
            rect.left() + (px.x / f64::from(w)) as f32 * rect.width(),
            rect.top() + (px.y / f64::from(h)) as f32 * rect.height(),
        ))
    }

    /// Image pixel under screen position `pos` in the last frame.
    fn screen_to_image(&self, pos: Pos2) -> Option<DVec2> {
        let (rect, (w, h)) = (self.image_rect?, self.clicks.as_ref()?.size());
        Some(DVec2::new(
            f64::from((pos.x - rect.left()) / rect.width()) * f64::from(w),
            f64::from((pos.y - rect.top()) / rect.height()) * f64::from(h),
        ))
    }

    /// Saves the fitted camera to the save path; the outcome is shown in the window.
    pub fn save(&mut self) {
        let path = PathBuf::from(self.save_path.trim());
        let fitted = self.clicks.as_ref().and_then(|c| match c.fit() {
            Some(Ok(f)) => Some(f.camera),
            _ => None,
        });
        let result = match (fitted, path.as_os_str().is_empty()) {
            (None, _) => Err("no fitted camera to save (click at least six markers)".to_string()),
            (_, true) => Err("choose where to save the camera first".to_string()),
            (Some(cam), false) => save_camera(&path, &cam, CameraFileFormat::for_path(&path))
                .map_err(|e| format!("could not save {}: {e}", path.display())),
        };
        match result {
            Ok(()) => {
                self.error = None;
                self.saved = Some(path);
            }
            Err(e) => {
                self.error = Some(e);
                self.saved = None;
            }
        }
    }

    /// Opens a file dialog for `pick` on its own thread.
    fn pick(&mut self, pick: Pick) {
        if self.picker.is_some() {
            return;
        }
        let (tx, rx) = mpsc::channel();
        let ctx = self.ctx.clone();
        let spawned = std::thread::Builder::new()
            .name("biplane-dialog".into())
            .spawn(move || {
                let d = rfd::FileDialog::new();
                let path = match pick {
                    Pick::Object => d.add_filter("object", &["csv", "txt"]).pick_file(),
                    Pick::Image => d.add_filter("image", &["png", "tif", "tiff"]).pick_file(),
                    Pick::Save => d
                        .add_filter("MayaCam 2.0", &["txt"])
                        .add_filter("inline camera", &["json"])
                        .set_file_name("camera.txt")
                        .save_file(),
                };
                let _ = tx.send(path);
                ctx.request_repaint();
            });
        if spawned.is_ok() {
            self.picker = Some((pick, rx));
        }
    }

    fn poll(&mut self, ctx: &egui::Context) {
        let picked = self
            .picker
            .as_ref()
            .and_then(|(pick, rx)| match rx.try_recv() {
                Ok(p) => Some((*pick, p)),
                Err(TryRecvError::Disconnected) => Some((*pick, None)),
                Err(TryRecvError::Empty) => None,
            });
        if let Some((pick, path)) = picked {
            self.picker = None;
            match (pick, path) {
                (Pick::Object, Some(p)) => self.set_object(&p),
                (Pick::Image, Some(p)) => self.set_image(&p),
                (Pick::Save, Some(p)) => {
                    self.set_save_path(&p);
                    self.save();
                }
                (_, None) => {}
            }
        }
        let done = self.loading.as_ref().and_then(|rx| match rx.try_recv() {
            Ok(r) => Some(r),
            Err(TryRecvError::Disconnected) => Some(Err("the loading thread stopped".into())),
            Err(TryRecvError::Empty) => None,
        });
        if let Some(r) = done {
            self.loading = None;
            match r {
                Ok(l) => {
                    self.texture = Some(ctx.load_texture(
                        "calibration-image",
                        l.image,
                        TextureOptions::LINEAR,
                    ));
                    self.clicks = Some(CalibrationClicks::new(l.markers, l.size, l.beads));
                    self.saved = None;
                }
                Err(e) => self.error = Some(e),
            }
        }
    }

    /// Draws the window when open.
    pub fn show(&mut self, ctx: &egui::Context) {
        self.poll(ctx);
        if !self.open {
            return;
        }
        let mut open = self.open;
        egui::Window::new("Calibrate a view")
            .open(&mut open)
            .default_pos([60.0, 60.0])
            .default_width(980.0)
            .collapsible(false)
            .show(ctx, |ui| self.contents(ui));
        self.open = open;
    }

    fn contents(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label("Object file      ");
            ui.add(
                egui::TextEdit::singleline(&mut self.object)
                    .hint_text("name,x_mm,y_mm,z_mm")
                    .desired_width(520.0),
            );
            if ui.button("choose...").clicked() {
                self.pick(Pick::Object);
            }
        });
        ui.horizontal(|ui| {
            ui.label("Calibration image");
            ui.add(
                egui::TextEdit::singleline(&mut self.image)
                    .hint_text("PNG or TIFF frame")
                    .desired_width(520.0),
            );
            if ui.button("choose...").clicked() {
                self.pick(Pick::Image);
            }
        });
        ui.horizontal(|ui| {
            ui.label("Bead diameter (px)");
            ui.add(
                egui::DragValue::new(&mut self.bead_diameter_px)
                    .range(2.0..=100.0)
                    .speed(0.1),
            );
            let ready = !self.object.trim().is_empty()
                && !self.image.trim().is_empty()
                && self.loading.is_none();
            if ui.add_enabled(ready, egui::Button::new("Load")).clicked() {
                self.load();
            }
            if self.loading.is_some() {
                ui.spinner();
                ui.label("reading the files and finding the beads...");
            }
        });
        if let Some(e) = &self.error {
            ui.colored_label(RED, e);
        }
        if self.clicks.is_none() {
            self.image_rect = None;
            return;
        }
        ui.separator();
        ui.horizontal_top(|ui| {
            self.image_panel(ui);
            ui.vertical(|ui| self.side_panel(ui));
        });
    }

    /// The image with the clicks, beads and projections; a click records the next marker.
    fn image_panel(&mut self, ui: &mut egui::Ui) {
        let (Some(tex), Some(c)) = (&self.texture, &self.clicks) else {
            return;
        };
        let (w, h) = c.size();
        let scale = IMAGE_SIDE / (w.max(h).max(1) as f32);
        let size = egui::vec2(w as f32 * scale, h as f32 * scale);
        let response = ui.add(egui::Image::new((tex.id(), size)).sense(Sense::click()));
        let rect = response.rect;
        self.image_rect = Some(rect);
        if response.clicked()
            && let Some(pos) = response.interact_pointer_pos()
            && let Some(px) = self.screen_to_image(pos)
            && let Some(c) = &mut self.clicks
        {
            c.click(px);
        }
        let Some(c) = &self.clicks else {
            return;
        };
        let to_screen = |p: DVec2| {
            pos2(
                rect.left() + (p.x / f64::from(w)) as f32 * rect.width(),
                rect.top() + (p.y / f64::from(h)) as f32 * rect.height(),
            )
        };
        let painter = ui.painter_at(rect);
        for b in c.beads() {
            painter.circle_stroke(
                to_screen(*b),
                5.0,
                Stroke::new(1.0, CYAN.gamma_multiply(0.6)),
            );
        }
        for (i, p) in c.projections().iter().enumerate() {
            if let Some(p) = p {
                let s = to_screen(*p);
                let d = 4.0;
                let stroke = Stroke::new(1.5, MAGENTA);
                painter.line_segment([s - egui::vec2(d, d), s + egui::vec2(d, d)], stroke);
                painter.line_segment([s - egui::vec2(d, -d), s + egui::vec2(d, -d)], stroke);
                if c.click_of(i).is_none() {
                    painter.text(
                        s + egui::vec2(5.0, -5.0),
                        egui::Align2::LEFT_BOTTOM,
                        &c.names()[i],
                        egui::FontId::proportional(11.0),
                        MAGENTA,
                    );
                }
            }
        }
        let outliers = outlier_flags(c);
        for (i, outlier) in outliers.iter().enumerate() {
            if let Some(px) = c.click_of(i) {
                let colour = if *outlier { RED } else { GREEN };
                painter.circle_filled(to_screen(px), 3.0, colour);
            }
        }
    }

    /// The markers in order (the next highlighted), residuals, fit and save.
    fn side_panel(&mut self, ui: &mut egui::Ui) {
        let Some(c) = &mut self.clicks else {
            return;
        };
        ui.label(format!(
            "Click each marker on the image in order; a click within {BEAD_SNAP_PX:.0} px of a \
             detected bead (cyan ring, {} found) takes its centre.",
            c.beads().len()
        ));
        ui.label("From six clicks on, the fit's projection of every marker is a magenta cross; a click near \
             one assigns that marker.",
        );
        match c.next_marker() {
            Some(i) => ui.colored_label(YELLOW, format!("Next: {}", c.names()[i])),
            None => ui.label("Every marker is clicked or skipped."),
        };
        ui.horizontal(|ui| {
            if ui.button("Undo last click").clicked() {
                c.undo();
            }
            if ui
                .add_enabled(c.next_marker().is_some(), egui::Button::new("Skip marker"))
                .clicked()
            {
                c.skip();
            }
        });
        let residuals: Vec<Option<(f64, bool)>> = {
            let fit = c.fit().and_then(|f| f.as_ref().ok());
            (0..c.names().len())
                .map(|i| {
                    let name = &c.names()[i];
                    fit.and_then(|f| f.residuals.iter().find(|r| &r.name == name))
                        .map(|r| (r.residual_px, r.outlier))
                })
                .collect()
        };
        let next = c.next_marker();
        egui::ScrollArea::vertical()
            .max_height(360.0)
            .show(ui, |ui| {
                egui::Grid::new("calibrate-markers")
                    .num_columns(3)
                    .striped(true)
                    .show(ui, |ui| {
                        for (i, name) in c.names().iter().enumerate() {
                            if Some(i) == next {
                                ui.colored_label(YELLOW, format!("> {name}  (next)"));
                            } else {
                                ui.label(name);
                            }
                            match (c.click_of(i), c.is_skipped(i)) {
                                (Some(p), _) => ui.monospace(format!("{:.1}, {:.1}", p.x, p.y)),
                                (None, true) => ui.weak("skipped"),
                                (None, false) => ui.weak("-"),
                            };
                            match residuals[i] {
                                Some((r, true)) => {
                                    ui.colored_label(RED, format!("{r:.2} px outlier"))
                                }
                                Some((r, false)) => ui.label(format!("{r:.2} px")),
                                None => ui.label(""),
                            };
                            ui.end_row();
                        }
                    });
            });
        ui.separator();
        match c.fit() {
            None => {
                ui.label(format!("{} clicked; the fit needs six.", c.clicked()));
            }
            Some(Err(e)) => {
                ui.colored_label(RED, format!("cannot fit: {e}"));
            }
            Some(Ok(f)) => {
                let s = f.camera.center();
                ui.label(format!(
                    "RMS {:.2} px over {} markers, {} outlier(s)",
                    f.rms_px,
                    f.used,
                    f.outliers()
                ));
                ui.label(format!("source at ({:.1}, {:.1}, {:.1}) mm", s.x, s.y, s.z));
            }
        }
        ui.horizontal(|ui| {
            ui.label("Save as");
            ui.add(
                egui::TextEdit::singleline(&mut self.save_path)
                    .hint_text("camera.txt (MayaCam 2.0) or .json (inline)")
                    .desired_width(220.0),
            );
        });
        let fitted = matches!(c.fit(), Some(Ok(_)));
        let (mut save, mut save_as) = (false, false);
        ui.horizontal(|ui| {
            save = ui.add_enabled(fitted, egui::Button::new("Save")).clicked();
            save_as = ui
                .add_enabled(fitted, egui::Button::new("Save as..."))
                .clicked();
        });
        if save {
            self.save();
        }
        if save_as {
            self.pick(Pick::Save);
        }
        if let Some(p) = &self.saved {
            ui.colored_label(GREEN, format!("saved {}", p.display()));
        }
    }
}

/// Whether each marker's click is an outlier of the current fit.
fn outlier_flags(c: &CalibrationClicks) -> Vec<bool> {
    let fit = c.fit().and_then(|f| f.as_ref().ok());
    c.names()
        .iter()
        .map(|name| {
            fit.and_then(|f| f.residuals.iter().find(|r| &r.name == name))
                .is_some_and(|r| r.outlier)
        })
        .collect()
}

/// Reads the object and the image, and finds the image's beads.
fn load(object: &Path, image: &Path, bead_diameter_px: f64) -> Result<Loaded, String> {
    let text = std::fs::read_to_string(object)
        .map_err(|e| format!("could not read {}: {e}", object.display()))?;
    let rows = parse_object(object, &text).map_err(|e| e.to_string())?;
    if rows.is_empty() {
        return Err(format!("{} names no markers", object.display()));
    }
    let markers = rows
        .into_iter()
        .map(|r| (r.name, DVec3::from_array(r.values)))
        .collect();
    let frame = decode_image_file(image).map_err(|e| e.to_string())?;
    let beads = beads_of(&frame, bead_diameter_px);
    Ok(Loaded {
        markers,
        image: grey_image(&frame),
        size: (frame.width, frame.height),
        beads,
    })
}

/// The dark beads [`detect_beads`] finds in `frame`.
fn beads_of(frame: &XrayFrame, diameter_px: f64) -> Vec<DVec2> {
    let positive: Vec<f32> = frame.data.iter().map(|v| v.max(0.0) + 1.0).collect();
    let mut settings = DetectSettings::for_diameter(diameter_px);
    settings.max_detections = 512;
    detect_beads(
        &positive,
        frame.width as usize,
        frame.height as usize,
        &settings,
    )
    .into_iter()
    .map(|b| b.centre)
    .collect()
}

/// `frame` stretched from its darkest to its brightest pixel, as a grey texture.
fn grey_image(frame: &XrayFrame) -> ColorImage {
    let (lo, hi) = frame
        .data
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        });
    let span = (hi - lo).max(f32::EPSILON);
    let pixels = frame
        .data
        .iter()
        .map(|v| Color32::from_gray((((v - lo) / span) * 255.0).clamp(0.0, 255.0) as u8))
        .collect();
    ColorImage::new([frame.width as usize, frame.height as usize], pixels)
}
