//! DRR overlays: a background thread renders the DRR of every visible bone in every view at
//! its current pose (GPU renderer when there is a real GPU, CPU otherwise, chosen by
//! [`crate::drr::create_renderer`]), newest request first, and the conversion of a DRR into a
//! coloured, translucent image in one of four modes. While the user drags, the app asks for a
//! coarser resolution level so the overlay keeps up; when idle, for full resolution. The
//! session's side: sending requests when what is shown changed, taking results, and turning
//! them into textures.

use std::collections::BTreeMap;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::JoinHandle;

use egui::{Color32, ColorImage, Rect, TextureOptions, pos2};
use serde::{Deserialize, Serialize};

use crate::drr::{BoneModel, DrrImage, DrrRenderer, DrrRequest};
use crate::metric::sobel;
use crate::model::{Pose, Study, XrayFrame};

use super::xray_view::OverlayQuad;
use super::{AppError, Session, UiSettings};

/// ROI margin around a bone's projected box (full-resolution px): room for the edge filter.
const ROI_MARGIN_PX: f64 = 4.0;

/// Side of a checkerboard tile (full-resolution px).
const CHECKER_PX: u32 = 16;

/// How a bone's DRR is drawn over the X-ray (as the app starts: edges), as shown and as a
/// project file stores it (snake case: `"blend"`, `"edges"`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OverlayMode {
    /// The DRR in the bone's colour, more opaque where the bone is thicker.
    Blend,
    /// The DRR's edges (gradient magnitude) in the bone's colour: the outline to align.
    #[default]
    Edges,
    /// Where the DRR and the X-ray's line integrals differ (each scaled to its own range):
    /// the bone's colour where the DRR has more bone, white where the X-ray has.
    Difference,
    /// Alternate tiles of the DRR (shown as an X-ray, bone dark) and the X-ray.
    Checkerboard,
}

impl OverlayMode {
    /// Every mode, in menu order.
    pub const ALL: [Self; 4] = [
        Self::Blend,
        Self::Edges,
        Self::Difference,
        Self::Checkerboard,
    ];

    /// Its name in the UI.
    pub fn label(self) -> &'static str {
        match self {
            Self::Blend => "blend",
            Self::Edges => "edges",
            Self::Difference => "difference",
            Self::Checkerboard => "checkerboard",
        }
    }
}

/// One DRR to render.
#[derive(Debug, Clone, PartialEq)]
pub struct OverlayItem {
    /// Bone index (app state order).
    pub bone: usize,
    /// Bone name (model key).
    pub bone_name: String,
    /// View index (study order).
    pub view: usize,
    /// CT -> lab pose (mm).
    pub pose: Pose,
}

/// A set of DRRs wanted together, tagged so the answer can be matched to the question.
#[derive(Debug, Clone, PartialEq)]
pub struct OverlayRequest {
    /// Caller's tag (changes whenever poses, frame or level change).
    pub tag: u64,
    /// Resolution level (0 = full resolution).
    pub level: u32,
    /// What to render.
    pub items: Vec<OverlayItem>,
}

/// The answer to an [`OverlayRequest`].
#[derive(Debug, Clone)]
pub struct OverlayResult {
    /// The request's tag.
    pub tag: u64,
    /// Its level.
    pub level: u32,
    /// `(bone, view, drr)` for each item that projects into its view.
    pub images: Vec<(usize, usize, DrrImage)>,
    /// The first rendering error, if any.
    pub error: Option<String>,
}

/// The overlay rendering thread.
pub struct OverlayRenderer {
    requests: Option<Sender<OverlayRequest>>,
    results: Receiver<OverlayResult>,
    thread: Option<JoinHandle<()>>,
}

impl OverlayRenderer {
    /// Starts the thread; `wake` is called after each result (to request a repaint).
    pub fn spawn(
        study: Arc<Study>,
        models: Arc<BTreeMap<String, BoneModel>>,
        renderer: Arc<dyn DrrRenderer>,
        wake: impl Fn() + Send + 'static,
    ) -> Self {
        let (req_tx, req_rx) = mpsc::channel::<OverlayRequest>();
        let (res_tx, res_rx) = mpsc::channel::<OverlayResult>();
        let thread = std::thread::Builder::new()
            .name("biplane-overlay".into())
            .spawn(move || {
                while let Ok(mut request) = req_rx.recv() {
                    // Only the newest request matters: skip those that queued up meanwhile.
                    while let Ok(newer) = req_rx.try_recv() {
                        request = newer;
                    }
                    let result = render(&study, &models, renderer.as_ref(), &request);
                    if res_tx.send(result).is_err() {
                        break;
                    }
                    wake();
                }
            })
            .ok();
        Self {
            requests: Some(req_tx),
            results: res_rx,
            thread,
        }
    }

    /// Queues `request` (superseding any not yet started).
    pub fn request(&self, request: OverlayRequest) {
        if let Some(tx) = &self.requests {
            let _ = tx.send(request);
        }
    }

    /// The newest finished result, if any arrived since the last call.
    pub fn latest(&self) -> Option<OverlayResult> {
        self.results.try_iter().last()
    }
}

impl Drop for OverlayRenderer {
    fn drop(&mut self) {
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Session {
    /// Sends an overlay request when frame, poses (a previewed Find pose candidate's and the
    /// smoothed trajectory's included), visibility or drag state changed: a coarse level while
    /// dragging (interactive), full resolution otherwise.
    pub(super) fn request_overlays(&mut self) {
        let width = self.study.views.first().map_or(256, |v| v.camera.width);
        let level = if self.drag.is_some() {
            1 + u32::from(width >= 1024)
        } else {
            0
        };
        let frame = self.state.current_frame;
        // A Find pose candidate under the pointer is drawn in place of its bone's pose.
        let preview = self.find.preview(frame);
        let smoothed = self.smoothed.current(self.state.revision);
        let mut items = Vec::new();
        for (i, b) in self.state.bones.iter().enumerate() {
            if !b.visible {
                continue;
            }
            let shown = match preview {
                Some((bone, pose)) if bone == i => Some(pose),
                // The smoothed trajectory, when shown, in place of the raw poses.
                _ => smoothed
                    .map_or_else(|| b.shown(frame), |s| s.shown(i, frame))
                    .map(|p| p.pose),
            };
            let Some(pose) = shown else {
                continue;
            };
            for view in 0..self.study.views.len() {
                items.push(OverlayItem {
                    bone: i,
                    bone_name: b.name.clone(),
                    view,
                    pose,
                });
            }
        }
        let mut h = DefaultHasher::new();
        (level, frame).hash(&mut h);
        for it in &items {
            (it.bone, it.view, it.pose.to_row_major().map(f64::to_bits)).hash(&mut h);
        }
        let tag = h.finish();
        if self.overlay_sent != Some(tag) {
            self.overlay_sent = Some(tag);
            self.overlay.request(OverlayRequest { tag, level, items });
        }
    }

    pub(super) fn take_overlays(&mut self, errors: &mut Vec<AppError>) {
        if let Some(r) = self.overlay.latest() {
            if let Some(e) = r.error
                && !errors.iter().any(|x| x.reason == e)
            {
                errors.push(AppError {
                    title: "Overlay rendering failed".into(),
                    file: None,
                    reason: e,
                });
            }
            self.drrs = r.images;
            self.drr_level = r.level;
            self.textures_key = None;
        }
    }

    /// Re-colours the overlay textures when the DRRs, the look or the bones' colours changed.
    pub(super) fn update_textures(&mut self, ctx: &egui::Context, settings: &UiSettings) {
        let mut h = DefaultHasher::new();
        (
            settings.mode,
            settings.opacity.to_bits(),
            self.state.current_frame,
        )
            .hash(&mut h);
        for b in &self.state.bones {
            (b.colour, b.visible).hash(&mut h);
        }
        // Difference and checkerboard need the X-ray, which may arrive after the DRRs.
        for v in 0..self.study.views.len() {
            self.frames
                .ready(v, self.state.current_frame)
                .is_some()
                .hash(&mut h);
        }
        let key = h.finish();
        if self.textures_key == Some(key) {
            return;
        }
        self.textures_key = Some(key);
        let mut textures = Vec::new();
        for (bone, view, drr, image) in self.coloured_overlays(settings) {
            let f = (1u32 << drr.level) as f32;
            let roi = drr.roi;
            // Level pixel p covers full-resolution [f p - 0.5, f (p + 1) - 0.5).
            let rect = Rect::from_min_max(
                pos2(f * roi.x0 as f32 - 0.5, f * roi.y0 as f32 - 0.5),
                pos2(
                    f * (roi.x0 + roi.width) as f32 - 0.5,
                    f * (roi.y0 + roi.height) as f32 - 0.5,
                ),
            );
            let handle =
                ctx.load_texture(format!("drr-{bone}-{view}"), image, TextureOptions::LINEAR);
            textures.push((
                view,
                OverlayQuad {
                    texture: handle.id(),
                    rect,
                },
                handle,
            ));
        }
        self.textures = textures;
    }

    /// The DRRs on hand of the visible bones, coloured by the look of `settings`:
    /// `(bone, view, drr, image)`.
    pub(super) fn coloured_overlays(
        &self,
        settings: &UiSettings,
    ) -> Vec<(usize, usize, &DrrImage, ColorImage)> {
        let needs_xray = matches!(
            settings.mode,
            OverlayMode::Difference | OverlayMode::Checkerboard
        );
        let mut out = Vec::new();
        for (bone, view, drr) in &self.drrs {
            let Some(b) = self.state.bones.get(*bone).filter(|b| b.visible) else {
                continue;
            };
            if drr.values.is_empty() {
                continue;
            }
            let xray = needs_xray
                .then(|| self.frames.ready(*view, self.state.current_frame))
                .flatten();
            let look = Look {
                mode: settings.mode,
                colour: b.colour,
                opacity: settings.opacity,
            };
            out.push((*bone, *view, drr, colourise(drr, &look, xray.as_deref())));
        }
        out
    }
}

/// Renders every item of `request`, one batch (all views) per bone.
fn render(
    study: &Study,
    models: &BTreeMap<String, BoneModel>,
    renderer: &dyn DrrRenderer,
    request: &OverlayRequest,
) -> OverlayResult {
    let mut result = OverlayResult {
        tag: request.tag,
        level: request.level,
        images: Vec::new(),
        error: None,
    };
    let mut by_bone: BTreeMap<&str, Vec<&OverlayItem>> = BTreeMap::new();
    for item in &request.items {
        by_bone.entry(&item.bone_name).or_default().push(item);
    }
    for (name, items) in by_bone {
        let Some(model) = models.get(name) else {
            continue;
        };
        let mut placed = Vec::new();
        let mut requests = Vec::new();
        for item in items {
            let Some(view) = study.views.get(item.view) else {
                continue;
            };
            if let Some(r) = DrrRequest::with_default_roi(
                model,
                item.pose,
                view.camera,
                request.level,
                ROI_MARGIN_PX,
            ) {
                placed.push(item);
                requests.push(r);
            }
        }
        match renderer.render(model, &requests) {
            Ok(batch) => {
                for (i, item) in placed.iter().enumerate() {
                    result.images.push((
                        item.bone,
                        item.view,
                        DrrImage {
                            roi: batch.rois[i],
                            level: request.level,
                            values: batch.image(i).to_vec(),
                        },
                    ));
                }
            }
            Err(e) => {
                result
                    .error
                    .get_or_insert_with(|| format!("DRR of {name}: {e}"));
            }
        }
    }
    result
}

/// How a DRR is to be coloured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    /// Mode.
    pub mode: OverlayMode,
    /// The bone's colour (sRGB).
    pub colour: [u8; 3],
    /// Overall opacity in [0, 1].
    pub opacity: f32,
}

/// The full-resolution X-ray pixel `(u, v)` at the centre of DRR pixel `(a, b)`.
fn xray_pixel(drr: &DrrImage, a: u32, b: u32) -> (u32, u32) {
    let f = 1u32 << drr.level;
    let c = |p: u32| f * p + (f - 1) / 2;
    (c(drr.roi.x0 + a), c(drr.roi.y0 + b))
}

/// The largest value of `values`, at least a tiny positive number (so division is safe).
fn peak(values: impl IntoIterator<Item = f32>) -> f32 {
    values.into_iter().fold(1e-12f32, f32::max)
}

/// The overlay image of `drr` (one texel per DRR pixel, premultiplied alpha as egui wants),
/// with `xray` the frame under it (needed by the difference and checkerboard modes; without it
/// they draw nothing).
pub fn colourise(drr: &DrrImage, look: &Look, xray: Option<&XrayFrame>) -> ColorImage {
    let (w, h) = (drr.roi.width as usize, drr.roi.height as usize);
    let [r, g, b] = look.colour;
    let tint = |alpha: f32| {
        Color32::from_rgba_unmultiplied(r, g, b, (alpha.clamp(0.0, 1.0) * 255.0) as u8)
    };
    let opacity = look.opacity.clamp(0.0, 1.0);
    let max = peak(drr.values.iter().copied());
    let pixels: Vec<Color32> = match look.mode {
        OverlayMode::Blend => drr
            .values
            .iter()
            .map(|&v| tint(opacity * (v / max).sqrt()))
            .collect(),
        OverlayMode::Edges => {
            let grad = sobel(&drr.values, w, h).magnitude();
            let gmax = peak(grad.iter().copied());
            // A soft threshold: faint texture inside the bone stays out, the outline is solid.
            grad.iter()
                .map(|&g| tint(opacity * ((g / gmax - 0.12) / 0.25)))
                .collect()
        }
        OverlayMode::Difference => {
            let Some(xray) = xray else {
                return ColorImage::filled([w, h], Color32::TRANSPARENT);
            };
            let line = line_integrals(drr, xray);
            let xmax = peak(line.iter().copied());
            drr.values
                .iter()
                .zip(&line)
                .map(|(&d, &p)| {
                    let diff = d / max - p / xmax;
                    if diff >= 0.0 {
                        tint(opacity * diff * 2.0)
                    } else {
                        let a = (opacity * -diff * 2.0).clamp(0.0, 1.0);
                        Color32::from_white_alpha((a * 255.0) as u8)
                    }
                })
                .collect()
        }
        OverlayMode::Checkerboard => {
            if xray.is_none() {
                return ColorImage::filled([w, h], Color32::TRANSPARENT);
            }
            let mut out = Vec::with_capacity(w * h);
            for y in 0..h as u32 {
                for x in 0..w as u32 {
                    let (u, v) = xray_pixel(drr, x, y);
                    let tile = (u / CHECKER_PX + v / CHECKER_PX).is_multiple_of(2);
                    let d = drr.values[y as usize * w + x as usize] / max;
                    out.push(if tile {
                        let grey = (255.0 * (1.0 - d).clamp(0.0, 1.0)) as u8;
                        Color32::from_rgba_unmultiplied(grey, grey, grey, (opacity * 255.0) as u8)
                    } else {
                        Color32::TRANSPARENT
                    });
                }
            }
            out
        }
    };
    ColorImage::new([w, h], pixels)
}

/// `-ln(I / I0)` of the X-ray under each DRR pixel, with `I0` the brightest pixel there.
fn line_integrals(drr: &DrrImage, xray: &XrayFrame) -> Vec<f32> {
    let (w, h) = (drr.roi.width, drr.roi.height);
    let mut raw = Vec::with_capacity((w * h) as usize);
    for b in 0..h {
        for a in 0..w {
            let (u, v) = xray_pixel(drr, a, b);
            let (u, v) = (u.min(xray.width - 1), v.min(xray.height - 1));
            raw.push(xray.data[(u + xray.width * v) as usize].max(1.0));
        }
    }
    let i0 = peak(raw.iter().copied());
    raw.iter().map(|&i| (i0 / i).ln()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drr::Roi;

    fn disc() -> DrrImage {
        let (w, h) = (32u32, 32u32);
        let values = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 - 15.5, (i / w) as f32 - 15.5);
                (100.0 - x * x - y * y).max(0.0).sqrt()
            })
            .collect();
        DrrImage {
            roi: Roi {
                x0: 10,
                y0: 20,
                width: w,
                height: h,
            },
            level: 0,
            values,
        }
    }

    #[test]
    fn edges_outline_the_bone_and_leave_its_inside_and_outside_clear() {
        let look = Look {
            mode: OverlayMode::Edges,
            colour: [255, 0, 0],
            opacity: 1.0,
        };
        let img = colourise(&disc(), &look, None);
        let alpha = |x: usize, y: usize| img.pixels[y * 32 + x].a();
        assert_eq!(alpha(15, 15), 0, "centre");
        assert_eq!(alpha(0, 0), 0, "corner");
        assert!(alpha(15 + 9, 15) > 200, "rim");
    }

    #[test]
    fn blend_follows_thickness_and_checkerboard_alternates_tiles() {
        let drr = disc();
        let blend = colourise(
            &drr,
            &Look {
                mode: OverlayMode::Blend,
                colour: [0, 255, 0],
                opacity: 0.5,
            },
            None,
        );
        assert!(blend.pixels[15 * 32 + 15].a() > 120 && blend.pixels[0].a() == 0);
        let xray = XrayFrame {
            width: 64,
            height: 64,
            max_value: 255.0,
            data: vec![200.0; 64 * 64],
        };
        let check = colourise(
            &drr,
            &Look {
                mode: OverlayMode::Checkerboard,
                colour: [0, 0, 0],
                opacity: 1.0,
            },
            Some(&xray),
        );
        // ROI starts at (10, 20): pixel (0, 0) is in tile (0, 1) (odd: X-ray), pixel (6, 0) in
        // tile (1, 1) (even: DRR).
        assert_eq!(check.pixels[0].a(), 0);
        assert_eq!(check.pixels[6].a(), 255);
    }
}
