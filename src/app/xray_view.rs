//! One X-ray view widget: the current frame as a texture with window/level (sliders and auto),
//! pan (drag on the background, or with the middle/right button anywhere) and zoom (wheel,
//! about the pointer), double-click to fit, the pixel and value under the pointer, the bones'
//! DRR overlays and the gizmo of the selected bone. It reports pointer presses and drags on
//! gizmo handles; the app turns them into pose edits.
//!
//! Image coordinates are the camera's pixels: u right, v down, pixel centres at integers, so
//! the image covers `[-0.5, W - 0.5] x [-0.5, H - 0.5]`.
//!
//! The UI thread stays quick on large frames (1760 px): the auto window is taken once per
//! frame shown, not at every repaint, and the texture is made at about the screen's
//! resolution (blocks of image pixels averaged, never coarser than a screen pixel), so a
//! frame zoomed out to fit is windowed and uploaded at a fraction of its pixels.

use egui::{
    Color32, ColorImage, Pos2, Rect, Sense, Stroke, TextureHandle, TextureId, TextureOptions, Vec2,
    pos2, vec2,
};
use glam::DVec2;

use crate::model::XrayFrame;

use super::gizmo::{Gizmo, Handle};

/// Arrow length of the gizmo on screen (points): big enough to grab.
pub const GIZMO_SCREEN_PX: f64 = 90.0;

/// Distance (points) within which a handle counts as hit.
pub const HANDLE_TOLERANCE_PX: f64 = 9.0;

/// Thickness (points) of the draggable bar between the first view and the others.
pub const SPLIT_BAR_PX: f32 = 8.0;

/// The smallest and largest share of the room the first view can be dragged to.
pub const SPLIT_RANGE: std::ops::RangeInclusive<f32> = 0.1..=0.9;

/// Gizmo colours of the lab X, Y and Z axes.
const AXIS_COLOURS: [Color32; 3] = [
    Color32::from_rgb(235, 64, 52),
    Color32::from_rgb(60, 200, 75),
    Color32::from_rgb(70, 130, 255),
];

/// Colour of the handle under the pointer or being dragged.
const HOT: Color32 = Color32::from_rgb(255, 235, 60);

/// A DRR overlay to draw: texture and the image-coordinate rectangle it covers.
#[derive(Debug, Clone, Copy)]
pub struct OverlayQuad {
    /// The texture.
    pub texture: TextureId,
    /// Where it goes (image px).
    pub rect: Rect,
}

/// What the user did in a view this frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ViewOutput {
    /// Pointer position in image px while over the image.
    pub pointer_px: Option<DVec2>,
    /// A drag began on a gizmo handle, pressed at this image pixel.
    pub grabbed: Option<(Handle, DVec2)>,
    /// The pointer position (image px) during a gizmo drag.
    pub drag_px: Option<DVec2>,
    /// The gizmo drag ended.
    pub released: bool,
}

/// Display state of one view.
pub struct XrayView {
    /// View name (shown in the header).
    pub name: String,
    /// Screen points per image pixel; `None` until the first fit.
    zoom: Option<f32>,
    /// Image coordinates at the centre of the widget.
    centre: Vec2,
    /// Display window `[low, high]` in the frame's stored units.
    pub window: [f32; 2],
    /// Whether the window follows each frame's percentiles.
    pub auto_window: bool,
    /// The texture of frame `.0` under window `.1` with blocks of `.2` x `.2` pixels per texel.
    texture: Option<(usize, [f32; 2], usize, TextureHandle)>,
    /// The frame index and the window [`auto_window`] gave it, while the window is automatic.
    auto_for: Option<(usize, [f32; 2])>,
    /// Whether a gizmo drag started in this view is in progress.
    dragging_gizmo: bool,
    /// Where the image was drawn last: widget rect, zoom, image point at its centre.
    layout: Option<(Rect, f32, Vec2)>,
}

impl XrayView {
    /// A view called `name`, fitted on first display, window automatic.
    pub fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            zoom: None,
            centre: Vec2::ZERO,
            window: [0.0, 1.0],
            auto_window: true,
            texture: None,
            auto_for: None,
            dragging_gizmo: false,
            layout: None,
        }
    }

    /// The current zoom (screen points per image pixel), 1 before the first display.
    pub fn zoom(&self) -> f32 {
        self.zoom.unwrap_or(1.0)
    }

    /// Where the image was drawn last frame: widget rect (points), zoom (points per pixel) and
    /// the image point (px) at the rect's centre.
    pub fn layout(&self) -> Option<(Rect, f32, Vec2)> {
        self.layout
    }

    /// Fits the frame into the widget on the next display.
    pub fn fit(&mut self) {
        self.zoom = None;
    }

    /// Shows the header (name, window/level) and the image with `overlays` and `gizmo`
    /// (`hot` is the handle to highlight) for frame number `index`.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        frame: &XrayFrame,
        index: usize,
        overlays: &[OverlayQuad],
        gizmo: Option<&Gizmo>,
        hot: Option<Handle>,
    ) -> ViewOutput {
        if !self.auto_window {
            self.auto_for = None;
        } else if self.auto_for != Some((index, self.window)) {
            self.window = auto_window(frame);
            self.auto_for = Some((index, self.window));
        }
        self.header(ui, frame);
        let size =
            ui.available_size() - vec2(0.0, ui.text_style_height(&egui::TextStyle::Body) + 4.0);
        let (rect, response) =
            ui.allocate_exact_size(size.max(vec2(64.0, 64.0)), Sense::click_and_drag());
        let image_size = vec2(frame.width as f32, frame.height as f32);
        let zoom = *self.zoom.get_or_insert_with(|| {
            self.centre = image_size / 2.0 - vec2(0.5, 0.5);
            (rect.width() / image_size.x).min(rect.height() / image_size.y)
        });
        let centre = self.centre;
        self.layout = Some((rect, zoom, centre));
        let to_screen = |p: Vec2| rect.center() + (p - centre) * zoom;
        let to_image = |p: Pos2| (p - rect.center()) / zoom + centre;
        let mut out = ViewOutput::default();
        let hover = response.hover_pos();
        if let Some(p) = hover {
            let uv = to_image(p);
            out.pointer_px = Some(DVec2::new(f64::from(uv.x), f64::from(uv.y)));
            let (scroll, pinch) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            let factor = (scroll / 200.0).exp() * pinch;
            if (factor - 1.0).abs() > 1e-4 {
                // Zoom about the pointer: the image point under it stays put.
                let new_zoom = (zoom * factor).clamp(0.05, 64.0);
                self.centre = uv - (p - rect.center()) / new_zoom;
                self.zoom = Some(new_zoom);
            }
        }
        if response.double_clicked() {
            self.fit();
        }
        self.interact(ui, &response, gizmo, zoom, &to_image, &mut out);

        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, Color32::from_gray(8));
        let step = texel_step(zoom * ui.ctx().pixels_per_point());
        let (texture, covered) = self.texture(ui.ctx(), frame, index, step);
        let image_rect = Rect::from_min_max(
            to_screen(vec2(-0.5, -0.5)),
            to_screen(covered - vec2(0.5, 0.5)),
        );
        let uv = Rect::from_min_max(pos2(0.0, 0.0), pos2(1.0, 1.0));
        painter.image(texture, image_rect, uv, Color32::WHITE);
        for q in overlays {
            let r = Rect::from_min_max(
                to_screen(q.rect.min.to_vec2()),
                to_screen(q.rect.max.to_vec2()),
            );
            painter.image(q.texture, r, uv, Color32::WHITE);
        }
        if let Some(g) = gizmo {
            let hover_handle = out
                .pointer_px
                .and_then(|p| g.hit(p, HANDLE_TOLERANCE_PX / f64::from(zoom)));
            draw_gizmo(&painter, g, hot.or(hover_handle), &|p| {
                to_screen(vec2(p.x as f32, p.y as f32))
            });
        }
        ui.label(pointer_text(frame, out.pointer_px, zoom));
        out
    }

    /// The header: name, window/level sliders, auto and fit.
    fn header(&mut self, ui: &mut egui::Ui, frame: &XrayFrame) {
        ui.horizontal(|ui| {
            ui.strong(&self.name);
            let max = frame.max_value.max(1.0);
            let [mut lo, mut hi] = self.window;
            let w = ui.add(
                egui::Slider::new(&mut lo, 0.0..=max)
                    .text("low")
                    .show_value(false),
            );
            let h = ui.add(
                egui::Slider::new(&mut hi, 0.0..=max)
                    .text("high")
                    .show_value(false),
            );
            if w.changed() || h.changed() {
                self.auto_window = false;
                self.window = [lo.min(hi - 1e-3), hi.max(lo + 1e-3)];
            }
            ui.checkbox(&mut self.auto_window, "auto")
                .on_hover_text("window/level from each frame's 0.5 % and 99.5 % percentiles");
            if ui
                .button("fit")
                .on_hover_text("fit the frame (or double-click it)")
                .clicked()
            {
                self.fit();
            }
        });
    }

    /// Pointer handling: gizmo drags and panning.
    fn interact(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        gizmo: Option<&Gizmo>,
        zoom: f32,
        to_image: &dyn Fn(Pos2) -> Vec2,
        out: &mut ViewOutput,
    ) {
        let as_px = |v: Vec2| DVec2::new(f64::from(v.x), f64::from(v.y));
        if response.drag_started_by(egui::PointerButton::Primary) {
            let origin = ui
                .input(|i| i.pointer.press_origin())
                .or(response.interact_pointer_pos());
            if let (Some(g), Some(o)) = (gizmo, origin) {
                let px = as_px(to_image(o));
                if let Some(h) = g.hit(px, HANDLE_TOLERANCE_PX / f64::from(zoom)) {
                    // Shift on the centre disc moves the pivot rather than the bone.
                    let h = match h {
                        Handle::Plane if ui.input(|i| i.modifiers.shift) => Handle::Pivot,
                        h => h,
                    };
                    out.grabbed = Some((h, px));
                    self.dragging_gizmo = true;
                }
            }
        }
        if self.dragging_gizmo {
            if let Some(p) = response.interact_pointer_pos() {
                out.drag_px = Some(as_px(to_image(p)));
            }
            if response.drag_stopped() || !response.dragged() {
                self.dragging_gizmo = false;
                out.released = true;
            }
        } else if response.dragged() {
            self.centre -= response.drag_delta() / zoom;
        }
    }

    /// The frame's texture under the current window with `step` x `step` pixels a texel, made
    /// anew when frame, window or step change, and the image size (px) it covers (whole
    /// blocks: a little more than the frame where its size is not a multiple of `step`).
    fn texture(
        &mut self,
        ctx: &egui::Context,
        frame: &XrayFrame,
        index: usize,
        step: usize,
    ) -> (TextureId, Vec2) {
        let window = self.window;
        let covered = |t: &TextureHandle| {
            let [w, h] = t.size();
            vec2((w * step) as f32, (h * step) as f32)
        };
        match &self.texture {
            Some((i, w, s, t)) if *i == index && *w == window && *s == step => (t.id(), covered(t)),
            _ => {
                let image = windowed_binned(frame, window, step);
                let handle = match self.texture.take() {
                    Some((_, _, _, mut t)) => {
                        t.set(image, TextureOptions::LINEAR);
                        t
                    }
                    None => ctx.load_texture(
                        format!("xray-{}", self.name),
                        image,
                        TextureOptions::LINEAR,
                    ),
                };
                let out = (handle.id(), covered(&handle));
                self.texture = Some((index, window, step, handle));
                out
            }
        }
    }
}

/// Where `count` views go in `rect`: side by side (or `stacked`), the first taking `split` of
/// the room and the others sharing the rest, with the bar between the first and the second
/// (`None` for a single view).
pub fn split_rects(
    rect: Rect,
    count: usize,
    split: f32,
    stacked: bool,
) -> (Vec<Rect>, Option<Rect>) {
    let along = |r: Rect| if stacked { r.height() } else { r.width() };
    let cut = |r: Rect, from: f32, to: f32| {
        if stacked {
            Rect::from_x_y_ranges(r.x_range(), (r.top() + from)..=(r.top() + to))
        } else {
            Rect::from_x_y_ranges((r.left() + from)..=(r.left() + to), r.y_range())
        }
    };
    if count < 2 {
        return (vec![rect; count], None);
    }
    let room = (along(rect) - SPLIT_BAR_PX).max(0.0);
    let first = room * split.clamp(*SPLIT_RANGE.start(), *SPLIT_RANGE.end());
    let rest = (room - first) / (count - 1) as f32;
    let mut rects = vec![cut(rect, 0.0, first)];
    let bar = cut(rect, first, first + SPLIT_BAR_PX);
    let mut at = first + SPLIT_BAR_PX;
    for _ in 1..count {
        rects.push(cut(rect, at, at + rest));
        at += rest;
    }
    (rects, Some(bar))
}

/// The split bar `bar` between the views in `rect`: drawn, and dragged to a new split
/// (returned; `split` when not dragged). Double-click puts it back to halves.
pub fn split_bar(ui: &mut egui::Ui, rect: Rect, bar: Rect, split: f32, stacked: bool) -> f32 {
    let response = ui
        .interact(
            bar,
            ui.scope_id().with("view-split"),
            Sense::click_and_drag(),
        )
        .on_hover_text("drag to share the room between the views; double-click: halves");
    response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Splitter, true, "view split"));
    let hot = response.hovered() || response.dragged();
    if hot {
        ui.ctx().set_cursor_icon(if stacked {
            egui::CursorIcon::ResizeVertical
        } else {
            egui::CursorIcon::ResizeHorizontal
        });
    }
    let grey = if hot { 150 } else { 70 };
    ui.painter()
        .rect_filled(bar.shrink(1.0), 2.0, Color32::from_gray(grey));
    if response.double_clicked() {
        return 0.5;
    }
    match response
        .interact_pointer_pos()
        .filter(|_| response.dragged())
    {
        Some(p) => {
            let (from, length, at) = if stacked {
                (rect.top(), rect.height(), p.y)
            } else {
                (rect.left(), rect.width(), p.x)
            };
            let room = (length - SPLIT_BAR_PX).max(1.0);
            ((at - from - 0.5 * SPLIT_BAR_PX) / room)
                .clamp(*SPLIT_RANGE.start(), *SPLIT_RANGE.end())
        }
        None => split,
    }
}

/// The window `[low, high]` from the 0.5 % and 99.5 % percentiles of the frame's values.
pub fn auto_window(frame: &XrayFrame) -> [f32; 2] {
    let mut v: Vec<f32> = frame.data.iter().step_by(7).copied().collect();
    if v.is_empty() {
        return [0.0, frame.max_value.max(1.0)];
    }
    // Two selections instead of a sort: this runs on the UI thread at every new frame.
    let mut at = |q: f64| {
        let k = ((v.len() - 1) as f64 * q).round() as usize;
        *v.select_nth_unstable_by(k, f32::total_cmp).1
    };
    let (lo, hi) = (at(0.005), at(0.995));
    if hi > lo { [lo, hi] } else { [lo, lo + 1.0] }
}

/// The frame as a grey image under `window` (values below it black, above it white).
pub fn windowed(frame: &XrayFrame, window: [f32; 2]) -> ColorImage {
    windowed_binned(frame, window, 1)
}

/// Image pixels per texel side for `screen_px` screen pixels per image pixel: the most that
/// keeps a texel no bigger than a screen pixel (1 at or above full resolution).
fn texel_step(screen_px: f32) -> usize {
    if screen_px >= 1.0 || !screen_px.is_finite() || screen_px <= 0.0 {
        1
    } else {
        (1.0 / screen_px).floor() as usize
    }
}

/// [`windowed`] at `step` x `step` image pixels per texel: each texel the mean of its block
/// (the blocks of the last column and row hold what is left of the frame).
fn windowed_binned(frame: &XrayFrame, window: [f32; 2], step: usize) -> ColorImage {
    let [lo, hi] = window;
    let scale = 255.0 / (hi - lo).max(1e-6);
    let grey = |v: f32| Color32::from_gray(((v - lo) * scale).clamp(0.0, 255.0) as u8);
    let (w, h) = (frame.width as usize, frame.height as usize);
    if step <= 1 {
        return ColorImage::new([w, h], frame.data.iter().map(|&v| grey(v)).collect());
    }
    let (bw, bh) = (w.div_ceil(step), h.div_ceil(step));
    let mut pixels = Vec::with_capacity(bw * bh);
    let mut sums = vec![0.0f32; bw];
    for by in 0..bh {
        sums.fill(0.0);
        let rows = (by * step)..((by + 1) * step).min(h);
        let n_rows = rows.len();
        for row in rows.map(|y| &frame.data[y * w..(y + 1) * w]) {
            for (sum, block) in sums.iter_mut().zip(row.chunks(step)) {
                *sum += block.iter().sum::<f32>();
            }
        }
        for (bx, sum) in sums.iter().enumerate() {
            let n_cols = step.min(w - bx * step);
            pixels.push(grey(sum / (n_rows * n_cols) as f32));
        }
    }
    ColorImage::new([bw, bh], pixels)
}

/// "u 12.3 v 45.6 = 1234 (zoom 2.0x)" for the pixel under the pointer.
fn pointer_text(frame: &XrayFrame, p: Option<DVec2>, zoom: f32) -> String {
    let value = p.and_then(|p| {
        let (u, v) = (p.x.round(), p.y.round());
        let inside =
            u >= 0.0 && v >= 0.0 && u < f64::from(frame.width) && v < f64::from(frame.height);
        inside.then(|| frame.data[u as usize + frame.width as usize * v as usize])
    });
    match (p, value) {
        (Some(p), Some(v)) => format!("u {:.1}  v {:.1}  value {v:.0}   zoom {zoom:.2}x", p.x, p.y),
        (Some(p), None) => format!("u {:.1}  v {:.1}  (outside)   zoom {zoom:.2}x", p.x, p.y),
        _ => format!("zoom {zoom:.2}x   wheel: zoom, drag: pan, double-click: fit"),
    }
}

/// Draws the gizmo with `to_screen` mapping image px to screen points.
fn draw_gizmo(
    painter: &egui::Painter,
    g: &Gizmo,
    hot: Option<Handle>,
    to_screen: &dyn Fn(DVec2) -> Pos2,
) {
    let colour = |h: Handle, base: Color32| if hot == Some(h) { HOT } else { base };
    let centre = to_screen(g.centre_px);
    for (i, ring) in g.rings.iter().enumerate() {
        if ring.is_empty() {
            continue;
        }
        let mut points: Vec<Pos2> = ring.iter().map(|p| to_screen(*p)).collect();
        points.push(points[0]);
        let h = Handle::Ring(i);
        let width = if hot == Some(h) { 3.5 } else { 2.0 };
        painter.line(
            points,
            Stroke::new(width, colour(h, AXIS_COLOURS[i].gamma_multiply(0.85))),
        );
    }
    for (i, tip) in g.arrows.iter().enumerate() {
        if let Some(tip) = tip {
            let h = Handle::Axis(i);
            let width = if hot == Some(h) { 5.0 } else { 3.5 };
            // A dark outline under the arrow keeps it visible over bright and dark bone.
            let vec = to_screen(*tip) - centre;
            painter.arrow(
                centre,
                vec,
                Stroke::new(width + 2.0, Color32::from_black_alpha(160)),
            );
            painter.arrow(centre, vec, Stroke::new(width, colour(h, AXIS_COLOURS[i])));
            painter.text(
                to_screen(*tip) + vec.normalized() * 9.0,
                egui::Align2::CENTER_CENTER,
                ["X", "Y", "Z"][i],
                egui::FontId::proportional(13.0),
                colour(h, AXIS_COLOURS[i]),
            );
        }
    }
    let r = (g.disc_px as f32) * (to_screen(g.centre_px + DVec2::X) - centre).length();
    let disc = match hot {
        Some(Handle::Plane | Handle::Pivot) => HOT,
        _ => Color32::WHITE,
    };
    painter.circle_filled(centre, r, Color32::from_black_alpha(90));
    painter.circle_stroke(centre, r, Stroke::new(2.0, disc));
    // A moved pivot: mark the centroid too, so the user sees what the rings turn about.
    if (g.centre_lab - g.centroid_lab).length() > 1e-6
        && let Some(c) = g.camera.project(g.centroid_lab)
    {
        let c = to_screen(c);
        let s = Stroke::new(2.0, Color32::WHITE);
        painter.line_segment([c - vec2(5.0, 5.0), c + vec2(5.0, 5.0)], s);
        painter.line_segment([c - vec2(5.0, -5.0), c + vec2(5.0, -5.0)], s);
        painter.line_segment(
            [c, centre],
            Stroke::new(1.0, Color32::from_white_alpha(120)),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_window_takes_the_half_percent_tails() {
        let data: Vec<f32> = (0..7000).rev().map(|i| i as f32).collect();
        let frame = XrayFrame {
            width: 7000,
            height: 1,
            max_value: 65535.0,
            data,
        };
        let [lo, hi] = auto_window(&frame);
        // Every 7th value is sampled: 1000 values 6 .. 6999; the 0.5 % and 99.5 % of them.
        assert!(
            (lo - 41.0).abs() <= 7.0 && (hi - 6964.0).abs() <= 7.0,
            "{lo} {hi}"
        );
    }

    #[test]
    fn binned_texels_average_their_blocks_and_step_follows_the_zoom() {
        let frame = XrayFrame {
            width: 5,
            height: 3,
            max_value: 255.0,
            data: (0..15).map(|i| (i * 10) as f32).collect(),
        };
        let full = windowed(&frame, [0.0, 255.0]);
        assert_eq!(full.size, [5, 3]);
        assert_eq!(full.pixels[7], Color32::from_gray(70));
        let binned = windowed_binned(&frame, [0.0, 255.0], 2);
        assert_eq!(binned.size, [3, 2]);
        // Block (0, 0): 0, 10, 50, 60; the last column's: 40, 90; the last row's: 100, 110.
        assert_eq!(binned.pixels[0], Color32::from_gray(30));
        assert_eq!(binned.pixels[2], Color32::from_gray(65));
        assert_eq!(binned.pixels[3], Color32::from_gray(105));
        assert_eq!(texel_step(1.5), 1);
        assert_eq!(texel_step(0.5), 2);
        assert_eq!(texel_step(0.3), 3);
        assert_eq!(texel_step(0.0), 1);
    }

    #[test]
    fn split_rects_share_the_room_by_the_ratio_around_the_bar() {
        let room = Rect::from_min_size(pos2(10.0, 20.0), vec2(1008.0, 500.0));
        let (r, bar) = split_rects(room, 2, 0.25, false);
        let bar = bar.unwrap();
        assert_eq!(r[0].width(), 250.0);
        assert_eq!(
            (r[0].right(), bar.left(), bar.right()),
            (260.0, 260.0, 268.0)
        );
        assert_eq!((r[1].left(), r[1].right()), (268.0, 1018.0));
        assert_eq!(r[1].height(), 500.0);
        let (r, _) = split_rects(room, 2, 0.99, true);
        assert!((r[0].height() - 442.8).abs() < 1e-3, "clamped to the range");
        assert_eq!(r[1].bottom(), 520.0);
        let (r, bar) = split_rects(room, 1, 0.3, false);
        assert_eq!((r, bar), (vec![room], None));
    }
}
