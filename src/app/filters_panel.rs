//! The X-ray filter controls ([`ImageFilters`]: smoothing, edges, local contrast), which the
//! registration applies to the X-ray and to every DRR alike; saved with the project. Changed
//! values take effect from the next tracking run or refinement.

use crate::track::filters::ImageFilters;

/// Shows the controls for `filters`, greyed out while `busy` (a run uses the values it
/// started with).
pub fn show(ui: &mut egui::Ui, filters: &mut ImageFilters, busy: bool) {
    ui.add_enabled_ui(!busy, |ui| {
        width_row(
            ui,
            "smooth σ",
            &mut filters.smooth_sigma_px,
            20.0,
            "Gaussian smoothing against noise (full-resolution px; 0 = off)",
        );
        ui.checkbox(&mut filters.edges, "edges (Sobel magnitude)")
            .on_hover_text("compare edge images instead of line integrals");
        width_row(
            ui,
            "local contrast",
            &mut filters.local_contrast_px,
            100.0,
            "normalise contrast over this window (full-resolution px; 0 = off): faint edges \
             count as much as strong ones",
        );
        if ui
            .add_enabled(!filters.is_off(), egui::Button::new("all off"))
            .clicked()
        {
            *filters = ImageFilters::default();
        }
    });
}

/// A labelled filter width in full-resolution px, from 0 (off) to `max`.
fn width_row(ui: &mut egui::Ui, label: &str, value: &mut f64, max: f64, hover: &str) {
    ui.horizontal(|ui| {
        ui.label(label);
        ui.add(
            egui::DragValue::new(value)
                .range(0.0..=max)
                .speed(max / 200.0)
                .suffix(" px"),
        )
        .on_hover_text(hover);
    });
}
