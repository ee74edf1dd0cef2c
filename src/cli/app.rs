//! `biplane app [STUDY]` (and `biplane` alone): opens the desktop app on a study, by default
//! the small demo; a build without the `gui` feature says how to get the app instead.

use std::path::PathBuf;

#[cfg(feature = "gui")]
use crate::app::{BiplaneApp, StudySource};

/// Opens the app window on `study` (default: the demo) and runs it until it is closed.
#[cfg(feature = "gui")]
pub fn run(study: Option<PathBuf>) -> anyhow::Result<()> {
    let source = study.map_or(StudySource::Demo, StudySource::Path);
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size([1500.0, 950.0])
            .with_title("biplane"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "biplane",
        options,
        Box::new(move |cc| Ok(Box::new(BiplaneApp::new(&cc.egui_ctx, source)))),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the app window: {e}"))
}

/// Refuses: this build has no desktop app.
#[cfg(not(feature = "gui"))]
pub fn run(_study: Option<PathBuf>) -> anyhow::Result<()> {
    anyhow::bail!(
        "this biplane was built without the desktop app (feature `gui`); rebuild it with \
         `cargo build --release` (default features) to open the app"
    )
}
