//! The menus, file dialogs, modals and the error panel: File and View menus, the dialog thread
//! and what its answer does, the unsaved-changes and autosave-recovery questions.

use std::path::Path;
use std::sync::mpsc;

use egui::Color32;

use super::overlay::OverlayMode;
use super::project_file::read_project;
use super::{AppError, BiplaneApp, Dialog, Pending};

impl BiplaneApp {
    pub(super) fn poll_dialog(&mut self) {
        let Some((kind, rx)) = &self.dialog else {
            return;
        };
        let kind = kind.clone();
        match rx.try_recv() {
            Ok(Some(path)) => {
                self.dialog = None;
                match kind {
                    Dialog::Open => self.open(&path),
                    Dialog::ExportCsv => {
                        self.export_pose_csv(&path);
                    }
                    Dialog::ExportSmoothedCsv => {
                        self.export_smoothed_pose_csv(&path);
                    }
                    Dialog::SaveProject => {
                        if self.save_project(&path)
                            && let Some(p) = self.after_save.take()
                        {
                            self.perform(p);
                        }
                    }
                    Dialog::ExportTra(bone) => {
                        self.export_tra(&bone, &path);
                    }
                    Dialog::ExportPng => {
                        self.export_views_png(&path);
                    }
                    Dialog::ExportKinematics => {
                        self.export_kinematics_csv(&path);
                    }
                    Dialog::LoadComparison => {
                        self.load_comparison(&path);
                    }
                    Dialog::ImportTra => {
                        self.import_tra(&path);
                    }
                }
            }
            Ok(None) | Err(mpsc::TryRecvError::Disconnected) => {
                self.dialog = None;
                self.after_save = None;
            }
            Err(mpsc::TryRecvError::Empty) => {}
        }
    }

    /// Shows a file dialog on its own thread (it blocks until the user answers).
    pub(super) fn ask_file(&mut self, kind: Dialog) {
        if self.dialog.is_some() {
            return;
        }
        let (tx, rx) = mpsc::channel();
        let ctx = self.ctx.clone();
        let start_dir = self.session.as_ref().and_then(|s| {
            s.project_path
                .as_deref()
                .unwrap_or(&s.path)
                .parent()
                .map(Path::to_path_buf)
        });
        let for_thread = kind.clone();
        let spawned = std::thread::Builder::new()
            .name("biplane-dialog".into())
            .spawn(move || {
                let mut d = rfd::FileDialog::new();
                if let Some(dir) = start_dir {
                    d = d.set_directory(dir);
                }
                let save = |d: rfd::FileDialog, what: &str, ext: &str, name: &str| {
                    d.add_filter(what, &[ext]).set_file_name(name).save_file()
                };
                let path = match for_thread {
                    Dialog::Open => d
                        .add_filter("study or project", &["json", "cfg"])
                        .pick_file(),
                    Dialog::ExportCsv => save(d, "pose CSV", "csv", "poses.csv"),
                    Dialog::ExportSmoothedCsv => save(d, "pose CSV", "csv", "poses.smoothed.csv"),
                    Dialog::SaveProject => save(d, "project", "json", "project.biplane.json"),
                    Dialog::ExportTra(bone) => {
                        save(d, "Autoscoper .tra", "tra", &format!("{bone}.tra"))
                    }
                    Dialog::ExportPng => save(d, "PNG image", "png", "views.png"),
                    Dialog::ExportKinematics => save(d, "kinematics CSV", "csv", "kinematics.csv"),
                    Dialog::LoadComparison => d.add_filter("pose CSV", &["csv"]).pick_file(),
                    Dialog::ImportTra => d.add_filter("Autoscoper .tra", &["tra"]).pick_file(),
                };
                let _ = tx.send(path);
                ctx.request_repaint();
            });
        if spawned.is_ok() {
            self.dialog = Some((kind, rx));
        }
    }

    /// The File menu: open, save, export, quit.
    pub(super) fn file_menu(&mut self, ui: &mut egui::Ui) {
        if ui.button("Open study or project...").clicked() {
            self.ask_before(Pending::Open(None));
            ui.close();
        }
        if ui.button("New study from parts...").clicked() {
            self.new_study.open();
            ui.close();
        }
        if ui.button("Calibrate a view from an object...").clicked() {
            self.calibrate.open();
            ui.close();
        }
        let has_study = self.session.is_some();
        if ui
            .add_enabled(has_study, egui::Button::new("Save project"))
            .clicked()
        {
            self.save();
            ui.close();
        }
        if ui
            .add_enabled(has_study, egui::Button::new("Save project as..."))
            .clicked()
        {
            self.ask_file(Dialog::SaveProject);
            ui.close();
        }
        if ui
            .add_enabled(has_study, egui::Button::new("Load comparison poses..."))
            .on_hover_text("a pose CSV (biplane rsa output, truth) drawn beside the poses")
            .clicked()
        {
            self.ask_file(Dialog::LoadComparison);
            ui.close();
        }
        if ui
            .add_enabled(has_study, egui::Button::new("Import poses (.tra)..."))
            .on_hover_text(
                "an Autoscoper .tra named BONE.tra or TRIAL_BONE.tra: its poses become hand \
                 edits of that bone (undoable, one step per frame)",
            )
            .clicked()
        {
            self.ask_file(Dialog::ImportTra);
            ui.close();
        }
        ui.separator();
        if ui
            .add_enabled(has_study, egui::Button::new("Export pose CSV..."))
            .clicked()
        {
            self.ask_file(Dialog::ExportCsv);
            ui.close();
        }
        if ui
            .add_enabled(
                self.smoothed_trajectory().is_some(),
                egui::Button::new("Export smoothed pose CSV..."),
            )
            .on_hover_text(
                "the smoothed trajectory (Tracking: trajectory smoothed) with its \
                 standard deviations; Export pose CSV writes the raw poses",
            )
            .clicked()
        {
            self.ask_file(Dialog::ExportSmoothedCsv);
            ui.close();
        }
        let selected = self.session.as_ref().and_then(|s| {
            let b = s.state.bones.get(s.state.selected?)?;
            Some(b.name.clone())
        });
        if let Some(bone) = selected
            && ui.button(format!("Export {bone} as .tra...")).clicked()
        {
            self.ask_file(Dialog::ExportTra(bone));
            ui.close();
        }
        if ui
            .add_enabled(has_study, egui::Button::new("Export views as PNG..."))
            .clicked()
        {
            self.ask_file(Dialog::ExportPng);
            ui.close();
        }
        if ui
            .add_enabled(
                self.kinematics_report().is_some(),
                egui::Button::new("Export plotted kinematics CSV..."),
            )
            .clicked()
        {
            self.ask_file(Dialog::ExportKinematics);
            ui.close();
        }
        ui.separator();
        if ui.button("Quit").clicked() {
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    pub(super) fn view_menu(&mut self, ui: &mut egui::Ui) {
        ui.label("overlay");
        for m in OverlayMode::ALL {
            ui.radio_value(&mut self.settings.mode, m, m.label());
        }
        ui.add(egui::Slider::new(&mut self.settings.opacity, 0.0..=1.0).text("opacity"));
        ui.separator();
        ui.checkbox(&mut self.settings.stacked, "views stacked");
        ui.checkbox(&mut self.settings.show_plots, "plots");
        ui.checkbox(&mut self.settings.show_review, "review list");
        ui.checkbox(&mut self.settings.follow, "follow the tracked frame");
    }

    /// Opens `path` like a drop on the window: first asks what to do with unsaved changes.
    pub fn open_asking(&mut self, path: &Path) {
        self.ask_before(Pending::Open(Some(path.to_path_buf())));
    }

    /// The autosave offered for recovery ("Recover" / "Discard" on screen), if any.
    pub fn offered_autosave(&self) -> Option<&Path> {
        self.recover.as_deref()
    }

    /// Whether the "unsaved changes" question is on screen.
    pub fn is_asking(&self) -> bool {
        self.confirm.is_some()
    }

    /// Shows an error about `path`; returns `false` for the caller to pass on.
    pub(super) fn fail(&mut self, title: &str, path: &Path, reason: String) -> bool {
        self.errors.push(AppError {
            title: title.into(),
            file: Some(path.to_path_buf()),
            reason,
        });
        false
    }

    /// Does `action` now, or asks first when it would drop unsaved changes.
    fn ask_before(&mut self, action: Pending) {
        if self.is_dirty() {
            self.confirm = Some(action);
        } else {
            self.perform(action);
        }
    }

    fn perform(&mut self, action: Pending) {
        match action {
            Pending::Close => {
                self.close_confirmed = true;
                self.ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            Pending::Open(Some(p)) => self.open(&p),
            Pending::Open(None) => self.ask_file(Dialog::Open),
        }
    }

    /// The "unsaved changes" question: save (then go on), discard (go on) or cancel.
    pub(super) fn confirm_modal(&mut self, ctx: &egui::Context) {
        let Some(action) = self.confirm.clone() else {
            return;
        };
        let what = match action {
            Pending::Close => "closing",
            Pending::Open(_) => "opening another study",
        };
        let mut choice = None;
        let r = egui::Modal::new(egui::Id::unique("unsaved-changes")).show(ctx, |ui| {
            ui.heading("Unsaved changes");
            ui.label(format!("Save the project before {what}?"));
            ui.horizontal(|ui| {
                for (i, label) in ["Save", "Discard", "Cancel"].into_iter().enumerate() {
                    if ui.button(label).clicked() {
                        choice = Some(i);
                    }
                }
            });
        });
        if choice.is_none() && r.should_close() {
            choice = Some(2);
        }
        let Some(choice) = choice else {
            return;
        };
        self.confirm = None;
        match choice {
            0 => match self.project_path().map(Path::to_path_buf) {
                Some(p) => {
                    if self.save_project(&p) {
                        self.perform(action);
                    }
                }
                None => {
                    self.after_save = Some(action);
                    self.ask_file(Dialog::SaveProject);
                }
            },
            1 => self.perform(action),
            _ => {}
        }
    }

    /// The autosave question: recover its work into the session (as unsaved changes, the
    /// project file stays the one opened) or discard it (the autosave is deleted).
    pub(super) fn recover_modal(&mut self, ctx: &egui::Context) {
        let Some(path) = self.recover.clone() else {
            return;
        };
        let mut choice = None;
        // Escape or a click outside does not answer: the question stays until one is chosen.
        let _ = egui::Modal::new(egui::Id::unique("recover-autosave")).show(ctx, |ui| {
            ui.heading("Recover unsaved work?");
            ui.label(format!("{} is newer than the last save.", path.display()));
            ui.horizontal(|ui| {
                if ui.button("Recover").clicked() {
                    choice = Some(true);
                }
                if ui.button("Discard").clicked() {
                    choice = Some(false);
                }
            });
        });
        let Some(recover) = choice else {
            return;
        };
        self.recover = None;
        if !recover {
            if let Err(e) = std::fs::remove_file(&path) {
                self.fail("Could not delete the autosave", &path, e.to_string());
            }
            return;
        }
        match read_project(&path) {
            Ok(p) => {
                if let Some(s) = &mut self.session {
                    let keep = s.project_path.clone();
                    s.apply_project(path, &p, &mut self.settings);
                    s.project_path = keep;
                }
            }
            Err(e) => {
                self.fail("Could not recover the autosave", &path, e.to_string());
            }
        }
    }

    pub(super) fn error_panel(&mut self, ui: &mut egui::Ui) {
        if self.errors.is_empty() {
            return;
        }
        let frame = egui::Frame::new()
            .fill(Color32::from_rgb(90, 20, 20))
            .inner_margin(6.0);
        let mut dismiss = None;
        egui::Panel::top("errors").frame(frame).show(ui, |ui| {
            for (i, e) in self.errors.iter().enumerate() {
                ui.horizontal(|ui| {
                    if ui.button("x").on_hover_text("dismiss").clicked() {
                        dismiss = Some(i);
                    }
                    ui.colored_label(
                        Color32::from_rgb(255, 200, 200),
                        egui::RichText::new(&e.title).strong(),
                    );
                    if let Some(f) = &e.file {
                        ui.monospace(f.display().to_string());
                    }
                    ui.label(&e.reason);
                });
            }
        });
        if let Some(i) = dismiss {
            self.errors.remove(i);
        }
    }
}
