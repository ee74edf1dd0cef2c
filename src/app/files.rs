//! What the app writes: the project file (through [`super::project_file`]) built from and
//! restored into the [`AppState`], saved and autosaved (where autosaves go, and whether one is
//! waiting to be recovered), the import of Autoscoper `.tra` poses, and the exports: pose
//! CSV (raw, and the smoothed trajectory's), Autoscoper `.tra`, the plotted
//! kinematics CSV and the PNG of the views as shown (the X-ray under its window with the
//! coloured overlays composited over it).
//!
//! The app keeps one entry per bone and frame ([`FramePose`]); the project file keeps tracker
//! results and keyframes. Every own entry is stored as a tracking result (a hand-set pose as
//! status `keyframe` with no cost, as the tracker reports poses it did not estimate) and the
//! keyframes again under `keyframes`; on reopening, a `keyframe` result that is not among the
//! keyframes becomes a hand-set pose again. Evaluations and times are not kept by the app and
//! are stored as 0.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui::{Color32, ColorImage};

use crate::drr::DrrImage;
use crate::io::autoscoper_poses::import_tra;
use crate::io::autoscoper_volume::bone_frame;
use crate::io::pose_csv::write_pose_csv;
use crate::track::{FrameResult, FrameStatus};

use super::overlay::OverlayMode;
use super::project_file::{BoneDisplay, Project, ViewDisplay, write_project};
use super::state::{AppState, FramePose};
use super::{AppError, BiplaneApp, Dialog, Session, UiSettings, xray_view};

/// How long unsaved changes wait before they are autosaved.
const AUTOSAVE_EVERY: Duration = Duration::from_secs(120);

/// A view's display window `[low, high]` (stored X-ray units) as the project's
/// window width and level, with the overlay look shared by all views.
pub fn view_display(window: [f32; 2], mode: OverlayMode, opacity: f32) -> ViewDisplay {
    let [lo, hi] = window.map(f64::from);
    ViewDisplay {
        window: (hi - lo).max(f64::MIN_POSITIVE),
        level: 0.5 * (lo + hi),
        overlay: mode,
        opacity: f64::from(opacity).clamp(0.0, 1.0),
    }
}

/// The window `[low, high]` of a stored view display.
pub fn window_of(d: &ViewDisplay) -> [f32; 2] {
    [
        (d.level - 0.5 * d.window) as f32,
        (d.level + 0.5 * d.window) as f32,
    ]
}

/// Fills `project`'s tracking, keyframes, bone displays, current frame and selection from
/// `state` (see the module doc for how entries are stored).
pub fn store_state(state: &AppState, project: &mut Project) {
    for b in &state.bones {
        let mut results = Vec::new();
        let mut keys = BTreeMap::new();
        for (frame, p) in b.poses.iter().enumerate() {
            let Some(p) = p else { continue };
            if p.status == Some(FrameStatus::Keyframe) {
                keys.insert(frame, p.pose);
            }
            results.push(FrameResult {
                frame,
                pose: p.pose,
                cost: p.cost.unwrap_or(f64::NAN),
                evaluations: 0,
                ms: 0.0,
                status: p.status.unwrap_or(FrameStatus::Keyframe),
                doubt: p.doubt,
                uncertainty: p.uncertainty,
            });
        }
        if !results.is_empty() {
            project.tracking.insert(b.name.clone(), results);
        }
        if !keys.is_empty() {
            project.keyframes.insert(b.name.clone(), keys);
        }
        project.bones.insert(
            b.name.clone(),
            BoneDisplay {
                visible: b.visible,
                colour_rgb: b.colour,
                locked: b.locked,
            },
        );
    }
    project.current_frame = state.current_frame;
    project.selected_bone = state
        .selected
        .and_then(|i| state.bones.get(i))
        .map(|b| b.name.clone());
}

/// Replaces every pose of `state` by those of `project` and applies its bone displays,
/// current frame and selection; bones and frames the study does not have are ignored. The
/// undo history is cleared: its edits refer to the poses that were replaced.
pub fn restore_state(project: &Project, state: &mut AppState) {
    for i in 0..state.bones.len() {
        for f in 0..state.frame_count {
            state.restore(i, f, None);
        }
    }
    for (name, results) in &project.tracking {
        let Some(i) = state.bone_index(name) else {
            continue;
        };
        let keys = project.keyframes.get(name);
        for r in results {
            let keyframe = keys.is_some_and(|k| k.contains_key(&r.frame));
            let status = match r.status {
                FrameStatus::Keyframe if !keyframe => None,
                s => Some(s),
            };
            let entry = FramePose {
                status,
                ..FramePose::of_result(r)
            };
            state.restore(i, r.frame, Some(entry));
        }
    }
    for (name, keys) in &project.keyframes {
        let Some(i) = state.bone_index(name) else {
            continue;
        };
        for (&f, pose) in keys {
            let cost = state.bones[i]
                .poses
                .get(f)
                .copied()
                .flatten()
                .and_then(|p| p.cost);
            let entry = FramePose {
                cost,
                ..FramePose::with_status(*pose, Some(FrameStatus::Keyframe))
            };
            state.restore(i, f, Some(entry));
        }
    }
    for (name, d) in &project.bones {
        if let Some(i) = state.bone_index(name) {
            let b = &mut state.bones[i];
            (b.visible, b.colour, b.locked) = (d.visible, d.colour_rgb, d.locked);
        }
    }
    state.set_frame(project.current_frame);
    state.selected = project
        .selected_bone
        .as_deref()
        .and_then(|n| state.bone_index(n));
    state.undo.clear();
}

/// Where autosaves of a session go: `<project>.autosave` beside the project file, else
/// `<study file name>.biplane-project.autosave` beside the study.
pub fn autosave_path(project: Option<&Path>, study: &Path) -> PathBuf {
    let mut name = match project {
        Some(p) => p.as_os_str().to_owned(),
        None => {
            let mut s = study.as_os_str().to_owned();
            s.push(".biplane-project");
            s
        }
    };
    name.push(".autosave");
    PathBuf::from(name)
}

/// The autosave of a session (see [`autosave_path`]) when there is one newer than the file it
/// was made from (the project, else the study): work that was never saved, to offer back.
pub fn pending_autosave(project: Option<&Path>, study: &Path) -> Option<PathBuf> {
    let autosave = autosave_path(project, study);
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let saved = modified(project.unwrap_or(study));
    match (modified(&autosave), saved) {
        (Some(a), Some(s)) if a > s => Some(autosave),
        (Some(_), None) => Some(autosave),
        _ => None,
    }
}

/// `overlay` (premultiplied alpha, one texel per pixel of `drr`'s level) composited over
/// `base` (the full-resolution view) with the "over" operator, where `drr`'s ROI covers it.
pub fn composite(base: &mut ColorImage, drr: &DrrImage, overlay: &ColorImage) {
    let f = 1usize << drr.level;
    let (x0, y0) = (drr.roi.x0 as usize, drr.roi.y0 as usize);
    let [w, h] = overlay.size;
    let [bw, bh] = base.size;
    // Level pixel p covers the full-resolution pixels f p .. f p + f - 1.
    for v in (f * y0)..(f * (y0 + h)).min(bh) {
        for u in (f * x0)..(f * (x0 + w)).min(bw) {
            let src = overlay.pixels[(v / f - y0) * w + (u / f - x0)];
            let dst = &mut base.pixels[v * bw + u];
            let keep = 255 - u16::from(src.a());
            let mix = |s: u8, d: u8| s.saturating_add((u16::from(d) * keep / 255) as u8);
            *dst = Color32::from_rgb(
                mix(src.r(), dst.r()),
                mix(src.g(), dst.g()),
                mix(src.b(), dst.b()),
            );
        }
    }
}

/// `views` side by side (top-aligned, black where a view is shorter) as an RGB PNG at `path`.
pub fn write_png(path: &Path, views: &[ColorImage]) -> Result<(), String> {
    let width: usize = views.iter().map(|v| v.size[0]).sum();
    let height = views.iter().map(|v| v.size[1]).max().unwrap_or(0);
    let mut out = image::RgbImage::new(width as u32, height as u32);
    let mut x0 = 0;
    for v in views {
        for (i, p) in v.pixels.iter().enumerate() {
            let (x, y) = (x0 + i % v.size[0], i / v.size[0]);
            out.put_pixel(x as u32, y as u32, image::Rgb([p.r(), p.g(), p.b()]));
        }
        x0 += v.size[0];
    }
    let mut bytes = Vec::new();
    out.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| e.to_string())?;
    crate::io::atomic::write_atomic(path, &bytes).map_err(|e| e.to_string())
}

impl BiplaneApp {
    /// Writes the poses of every bone (own entries only, with cost and status) to `path` as a
    /// pose CSV; errors are also shown in the window.
    pub fn export_pose_csv(&mut self, path: &Path) -> bool {
        let Some(s) = &self.session else {
            return false;
        };
        match write_pose_csv(path, &s.state.pose_table()) {
            Ok(()) => true,
            Err(e) => {
                self.errors.push(AppError {
                    title: "Could not export the poses".into(),
                    file: Some(path.to_path_buf()),
                    reason: e.to_string(),
                });
                false
            }
        }
    }

    /// Writes the smoothed trajectory shown ([`super::smoothed`]: every bone's own entries,
    /// the tracked bones' smoothed with their standard deviations) to `path` as a
    /// pose CSV; errors (the toggle off, the copy not made) are also shown in the window.
    pub fn export_smoothed_pose_csv(&mut self, path: &Path) -> bool {
        let Some(table) = self.smoothed_trajectory().map(|s| s.table.clone()) else {
            let reason = "turn on the smoothed trajectory (Tracking panel) and let it finish";
            return self.fail("No smoothed trajectory to export", path, reason.into());
        };
        match write_pose_csv(path, &table) {
            Ok(()) => true,
            Err(e) => self.fail("Could not export the smoothed poses", path, e.to_string()),
        }
    }

    /// Saves the project to `path` (atomically) and makes it the session's project file;
    /// errors are shown in the window. Returns whether it was written.
    pub fn save_project(&mut self, path: &Path) -> bool {
        let Some(s) = &mut self.session else {
            return false;
        };
        match write_project(path, &s.project(&self.settings)) {
            Ok(()) => {
                s.project_path = Some(path.to_path_buf());
                s.saved_key = s.dirty_key(&self.settings);
                true
            }
            Err(e) => self.fail("Could not save the project", path, e.to_string()),
        }
    }

    /// Writes the poses of `bone` (keyframes, else tracked unless failed) in every frame to
    /// `path` as an Autoscoper `.tra`, in Autoscoper's frame of the bone's volume as
    /// `biplane export --format autoscoper-trial` writes it; errors are shown in the window.
    pub fn export_tra(&mut self, bone: &str, path: &Path) -> bool {
        let Some(s) = &self.session else {
            return false;
        };
        let frame = match s
            .study
            .bone(bone)
            .ok_or_else(|| format!("no bone {bone:?}"))
            .and_then(|b| bone_frame(&s.study, b))
        {
            Ok(f) => f,
            Err(e) => return self.fail("Could not export the .tra", path, e),
        };
        let result = s
            .project(&self.settings)
            .export_tra(bone, s.state.frame_count, &frame, path);
        match result {
            Ok(()) => true,
            Err(e) => self.fail("Could not export the .tra", path, e.to_string()),
        }
    }

    /// Reads an Autoscoper `.tra` (the bone its file name names, each pose moved from
    /// Autoscoper's volume frame into the bone's CT frame) and sets the bone's pose in every
    /// frame the file tracks as a hand edit, one undo step per frame; errors are shown in the
    /// window.
    pub fn import_tra(&mut self, path: &Path) -> bool {
        let Some(s) = &mut self.session else {
            return false;
        };
        let (bone, poses) = match import_tra(&s.study, path) {
            Ok(found) => found,
            Err(e) => return self.fail("Could not import the .tra", path, e.to_string()),
        };
        let Some(index) = s.state.bones.iter().position(|b| b.name == bone) else {
            return self.fail(
                "Could not import the .tra",
                path,
                format!("no bone {bone:?}"),
            );
        };
        for (frame, pose) in poses.into_iter().enumerate() {
            if let Some(pose) = pose {
                s.state
                    .edit(index, frame, Some(FramePose::edited(pose)), false);
            }
        }
        true
    }

    /// Writes the views as shown (X-ray under each view's window, overlays composited), side
    /// by side, to `path` as PNG; errors are shown in the window.
    pub fn export_views_png(&mut self, path: &Path) -> bool {
        let Some(s) = &self.session else {
            return false;
        };
        match write_png(path, &s.view_images(&self.settings)) {
            Ok(()) => true,
            Err(e) => self.fail("Could not export the views", path, e),
        }
    }

    /// Writes the kinematics of the poses as they are now (their smoothed trajectory when it
    /// is shown; the plotted pair and settings, [`super::plots::Plots::current_report`]) to
    /// `path` in the `biplane kinematics` CSV layout; errors are shown in the window.
    pub fn export_kinematics_csv(&mut self, path: &Path) -> bool {
        let Some(s) = &self.session else {
            return false;
        };
        let table = s
            .smoothed
            .current(s.state.revision)
            .map_or_else(|| s.state.pose_table(), |sm| sm.table.clone());
        let report = match s
            .plots
            .current_report(&s.study, &s.state, &table, s.landmarks.as_ref())
        {
            Ok(Some(report)) => report,
            Ok(None) => {
                let reason = "choose a reference bone in the plots first".to_string();
                return self.fail("No kinematics to export", path, reason);
            }
            Err(why) => return self.fail("No kinematics to export", path, why),
        };
        match crate::kinematics::report::write_kinematics_csv(path, &report) {
            Ok(()) => true,
            Err(e) => self.fail("Could not export the kinematics", path, e.to_string()),
        }
    }

    /// Saves to the project file, or asks where when there is none yet.
    pub(super) fn save(&mut self) {
        match self.project_path().map(Path::to_path_buf) {
            Some(p) => {
                self.save_project(&p);
            }
            None => self.ask_file(Dialog::SaveProject),
        }
    }

    /// Autosaves beside the project (or the study) when changes have waited long enough.
    pub(super) fn autosave(&mut self) {
        let Some(s) = &mut self.session else {
            return;
        };
        let key = s.dirty_key(&self.settings);
        if key == s.saved_key || key == s.autosaved.0 || s.autosaved.1.elapsed() < AUTOSAVE_EVERY {
            return;
        }
        s.autosaved = (key, Instant::now());
        let path = autosave_path(s.project_path.as_deref(), &s.path);
        if let Err(e) = write_project(&path, &s.project(&self.settings)) {
            self.fail("Could not autosave", &path, e.to_string());
        }
    }
}

impl Session {
    /// Each view as shown: the frame under its window with the overlays composited.
    fn view_images(&self, settings: &UiSettings) -> Vec<ColorImage> {
        let overlays = self.coloured_overlays(settings);
        let frame = self.state.current_frame;
        (0..self.study.views.len())
            .filter_map(|v| {
                let xray = self.study.views[v].images.frame(frame).ok()?;
                let mut image = xray_view::windowed(&xray, self.views[v].window);
                for (_, view, drr, overlay) in &overlays {
                    if *view == v {
                        composite(&mut image, drr, overlay);
                    }
                }
                Some(image)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drr::Roi;
    use crate::model::Pose;
    use crate::track::Doubt;
    use crate::track::uncertainty::Uncertainty;
    use glam::DVec3;

    #[test]
    fn state_round_trips_through_a_project_with_manual_poses_and_keyframes() {
        let mut s = AppState::new(
            "t",
            4,
            10.0,
            &[("a".into(), DVec3::ZERO), ("b".into(), DVec3::X)],
        );
        s.set_initial_pose(0, 0, Pose::from_translation(DVec3::new(1.0, 2.0, 3.0)));
        s.set_frame(2);
        assert!(s.set_keyframe(0, true));
        s.apply_result(
            1,
            &FrameResult {
                frame: 3,
                pose: Pose::IDENTITY,
                cost: 0.25,
                evaluations: 9,
                ms: 1.0,
                status: FrameStatus::Suspect,
                doubt: Some(Doubt::Uncertain { dof: 4, sd: 1.25 }),
                uncertainty: Some(Uncertainty {
                    sd: [0.5, 0.25, 0.125, 0.75, 1.25, 0.1],
                }),
            },
        );
        s.selected = Some(1);
        s.bones[1].visible = false;
        let mut p = Project::new(PathBuf::from("/x/study.json"));
        store_state(&s, &mut p);
        let mut back = AppState::new(
            "t",
            4,
            10.0,
            &[("a".into(), DVec3::ZERO), ("b".into(), DVec3::X)],
        );
        back.set_initial_pose(1, 1, Pose::IDENTITY);
        restore_state(&p, &mut back);
        for (x, y) in s.bones.iter().zip(&back.bones) {
            assert_eq!(x.poses, y.poses, "{}", x.name);
            assert_eq!(x.visible, y.visible);
        }
        assert_eq!((back.current_frame, back.selected), (2, Some(1)));
        assert!(
            back.bones[1].poses[3].unwrap().uncertainty.is_some(),
            "the tracker's uncertainty is kept"
        );
        assert_eq!(
            back.bones[0].poses[0].unwrap().status,
            None,
            "manual stays manual"
        );
    }

    #[test]
    fn windows_and_autosave_paths() {
        let d = view_display([100.0, 300.0], OverlayMode::Difference, 0.5);
        assert_eq!((d.window, d.level), (200.0, 200.0));
        assert_eq!(window_of(&d), [100.0, 300.0]);
        assert_eq!(
            autosave_path(Some(Path::new("/p/a.json")), Path::new("/s/study.json")),
            Path::new("/p/a.json.autosave")
        );
        assert_eq!(
            autosave_path(None, Path::new("/s/study.json")),
            Path::new("/s/study.json.biplane-project.autosave")
        );
    }

    #[test]
    fn an_autosave_is_offered_only_when_newer_than_the_project() {
        let dir = tempfile::tempdir().unwrap();
        let (study, project) = (dir.path().join("s.json"), dir.path().join("p.json"));
        std::fs::write(&study, "{}").unwrap();
        std::fs::write(&project, "{}").unwrap();
        assert_eq!(pending_autosave(Some(&project), &study), None);
        let autosave = autosave_path(Some(&project), &study);
        std::fs::write(&autosave, "{}").unwrap();
        let set_age = |p: &Path, seconds_ago: u64| {
            let t = std::time::SystemTime::now() - Duration::from_secs(seconds_ago);
            std::fs::File::options()
                .write(true)
                .open(p)
                .unwrap()
                .set_modified(t)
                .unwrap();
        };
        set_age(&project, 60);
        set_age(&autosave, 10);
        assert_eq!(
            pending_autosave(Some(&project), &study),
            Some(autosave.clone())
        );
        set_age(&autosave, 120);
        assert_eq!(
            pending_autosave(Some(&project), &study),
            None,
            "saved since"
        );
        // Without a project the study's own autosave counts.
        let study_autosave = autosave_path(None, &study);
        std::fs::write(&study_autosave, "{}").unwrap();
        set_age(&study, 60);
        assert_eq!(pending_autosave(None, &study), Some(study_autosave));
    }

    #[test]
    fn composite_covers_the_roi_at_its_level() {
        let mut base = ColorImage::filled([8, 8], Color32::from_gray(100));
        let drr = DrrImage {
            roi: Roi {
                x0: 1,
                y0: 2,
                width: 2,
                height: 1,
            },
            level: 1,
            values: vec![1.0, 1.0],
        };
        let red = ColorImage::filled([2, 1], Color32::from_rgba_premultiplied(255, 0, 0, 255));
        composite(&mut base, &drr, &red);
        // Level-1 pixels (1..3, 2) cover full-resolution u 2..6, v 4..6.
        assert_eq!(base.pixels[4 * 8 + 2], Color32::from_rgb(255, 0, 0));
        assert_eq!(base.pixels[5 * 8 + 5], Color32::from_rgb(255, 0, 0));
        assert_eq!(base.pixels[4 * 8 + 1], Color32::from_gray(100));
        assert_eq!(base.pixels[6 * 8 + 2], Color32::from_gray(100));
    }
}
