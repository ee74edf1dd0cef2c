//! The open session as a project file: what a save stores, restoring a project into the
//! session, the unsaved-changes key and the window title that shows it.

use std::collections::BTreeMap;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::path::{Path, PathBuf};

use super::files;
use super::project_file::{Project, ViewLayout};
use super::{BiplaneApp, Session, UiSettings};
use crate::kinematics::LandmarkSet;
use crate::model::BoneRole;

impl BiplaneApp {
    /// Whether the open study has changes (poses, bone or overlay settings) not yet saved.
    pub fn is_dirty(&self) -> bool {
        self.session
            .as_ref()
            .is_some_and(|s| s.dirty_key(&self.settings) != s.saved_key)
    }

    /// The project file of the open study, once opened from or saved to one.
    pub fn project_path(&self) -> Option<&Path> {
        self.session.as_ref()?.project_path.as_deref()
    }

    /// The open study as a project (what [`BiplaneApp::save_project`] writes).
    pub fn project(&self) -> Option<Project> {
        Some(self.session.as_ref()?.project(&self.settings))
    }

    /// Keeps the window title on the study, the project file and a `*` for unsaved changes.
    pub(super) fn update_title(&mut self, ctx: &egui::Context) {
        let title = match &self.session {
            Some(s) => format!(
                "{}{} - biplane",
                s.project_path
                    .as_deref()
                    .and_then(Path::file_name)
                    .map_or(s.state.study_name.clone(), |n| n.to_string_lossy().into()),
                if self.is_dirty() { " *" } else { "" }
            ),
            None => "biplane".into(),
        };
        if title != self.title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title = title;
        }
    }
}

impl Session {
    /// A hash of what a save would store apart from the frame shown and the view windows
    /// (which follow every frame in auto mode): pose revisions, bone displays, selection, the
    /// overlay look, the X-ray filters and the trajectory shown.
    pub(super) fn dirty_key(&self, settings: &UiSettings) -> u64 {
        let mut h = DefaultHasher::new();
        (
            self.state.revision,
            self.state.selected,
            settings.mode,
            settings.opacity.to_bits(),
            &self.project_path,
            self.state.comparison.as_ref().map(|c| &c.path),
            self.smoothed.on,
        )
            .hash(&mut h);
        for b in &self.state.bones {
            (b.visible, b.colour, b.locked).hash(&mut h);
        }
        let f = &self.preprocess.filters;
        (
            f.smooth_sigma_px.to_bits(),
            f.edges,
            f.local_contrast_px.to_bits(),
        )
            .hash(&mut h);
        h.finish()
    }

    /// Hands the bones' roles (after a change in the bones panel or a project) to the
    /// landmark set the kinematics use.
    pub(super) fn sync_roles(&mut self) {
        if let Some(set) = &mut self.landmarks {
            set.roles = self.state.roles();
        }
    }

    /// The session as a project file's contents.
    pub(super) fn project(&self, settings: &UiSettings) -> Project {
        let mut p = Project::new(self.path.clone());
        p.preprocess = self.preprocess;
        p.landmarks = self.landmarks.clone();
        // The roles the user set travel with the landmarks; guessed ones are guessed again.
        let given: BTreeMap<String, BoneRole> = self
            .state
            .bones
            .iter()
            .filter_map(|b| {
                b.role
                    .filter(|a| !a.guessed)
                    .map(|a| (b.name.clone(), a.role))
            })
            .collect();
        if let Some(set) = &mut p.landmarks {
            set.roles = given;
        } else if !given.is_empty() {
            p.landmarks = Some(LandmarkSet {
                roles: given,
                ..LandmarkSet::default()
            });
        }
        p.comparison_poses = self.state.comparison.as_ref().map(|c| c.path.clone());
        for v in &self.views {
            p.views.insert(
                v.name.clone(),
                files::view_display(v.window, settings.mode, settings.opacity),
            );
        }
        files::store_state(&self.state, &mut p);
        p.layout = ViewLayout {
            stacked: settings.stacked,
            split: f64::from(settings.split),
        };
        p.show_smoothed = self.smoothed.on;
        p
    }

    /// Restores the poses, displays, frame and selection of `project` (read from `path`).
    pub(super) fn apply_project(
        &mut self,
        path: PathBuf,
        project: &Project,
        settings: &mut UiSettings,
    ) {
        files::restore_state(project, &mut self.state);
        settings.stacked = project.layout.stacked;
        settings.split = project.layout.split as f32;
        for v in &mut self.views {
            if let Some(d) = project.views.get(&v.name) {
                v.window = files::window_of(d);
                v.auto_window = false;
                settings.mode = d.overlay;
                settings.opacity = d.opacity as f32;
            }
        }
        if let Some(set) = &project.landmarks {
            for (name, &role) in &set.roles {
                if let Some(i) = self.state.bone_index(name) {
                    self.state.set_role(i, role);
                }
            }
            // A set holding only roles keeps the study's own landmarks.
            let only_roles = set.landmarks.is_empty() && set.principal_axes.is_empty();
            if !only_roles {
                self.landmarks = Some(set.clone());
            }
        }
        self.sync_roles();
        self.preprocess = project.preprocess;
        self.smoothed.on = project.show_smoothed;
        self.project_path = Some(path);
    }
}
