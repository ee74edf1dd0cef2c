//! The X-ray filter controls ([`ImageFilters`]: smoothing, edges, local contrast), which the
//! registration applies to the X-ray and to every DRR alike; saved with the project. Changed
//! values take effect from the next tracking run or refinement.

use crate::track::filters::ImageFilters;

/// Shows the controls for `filters`, greyed out while `busy` (a run uses the values it
/// started with).
pub fn show(ui: &mut egui::Ui, filters: &mut ImageFilters, busy: bool) {
    ui.add_enabled_ui(!busy, |ui| {
        ui.horizontal(|ui| {
            ui.label("smooth σ");
            ui.add(
                egui::DragValue::new(&mut filters.smooth_sigma_px)
                    .range(0.0..=20.0)
                    .speed(0.1)
                    .suffix(" px"),
            )
            .on_hover_text("Gaussian smoothing against noise (full-resolution px; 0 = off)");
        });
        ui.checkbox(&mut filters.edges, "edges (Sobel magnitude)")
            .on_hover_text("compare edge images instead of line integrals");
        ui.horizontal(|ui| {
            ui.label("local contrast");
            ui.add(
                egui::DragValue::new(&mut filters.local_contrast_px)
                    .range(0.0..=100.0)
                    .speed(0.5)
                    .suffix(" px"),
            )
            .on_hover_text(
                "normalise contrast over this window (full-resolution px; 0 = off): faint \
                 edges count as much as strong ones",
            );
        });
        if ui
            .add_enabled(!filters.is_off(), egui::Button::new("all off"))
            .clicked()
        {
            *filters = ImageFilters::default();
        }
    });
}
