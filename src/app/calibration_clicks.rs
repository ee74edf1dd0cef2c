//! The state of the Calibrate window without its widgets: the object's markers in order, the
//! pixel clicked for each (snapped to a detected bead within [`BEAD_SNAP_PX`]), skipped
//! markers, undo, and the camera fitted by [`crate::calibrate::calibrate`] once
//! [`MIN_POINTS`] markers are clicked. With a fit, a click within [`PROJECTION_SNAP_PX`] of an
//! unclicked marker's projection assigns that marker instead of the next in order.

use glam::{DVec2, DVec3};

use crate::calibrate::{CalibrateSettings, Calibration, MIN_POINTS, PointPair, calibrate};

/// A click within this distance (px) of a detected bead takes the bead's centre.
pub const BEAD_SNAP_PX: f64 = 4.0;

/// With a fit, a click within this distance (px) of an unclicked marker's projection assigns
/// that marker.
pub const PROJECTION_SNAP_PX: f64 = 12.0;

/// What one step did, for undo.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    Clicked(usize),
    Skipped(usize),
}

/// The markers, their clicks and the fit.
#[derive(Debug, Clone)]
pub struct CalibrationClicks {
    names: Vec<String>,
    lab: Vec<DVec3>,
    size: (u32, u32),
    beads: Vec<DVec2>,
    clicks: Vec<Option<DVec2>>,
    skipped: Vec<bool>,
    history: Vec<Step>,
    settings: CalibrateSettings,
    fit: Option<Result<Calibration, String>>,
}

impl CalibrationClicks {
    /// No clicks yet on an image `size` (px) with `beads` detected in it, for the object's
    /// markers `(name, lab mm)` in order.
    pub fn new(markers: Vec<(String, DVec3)>, size: (u32, u32), beads: Vec<DVec2>) -> Self {
        let n = markers.len();
        let (names, lab) = markers.into_iter().unzip();
        Self {
            names,
            lab,
            size,
            beads,
            clicks: vec![None; n],
            skipped: vec![false; n],
            history: Vec::new(),
            settings: CalibrateSettings::default(),
            fit: None,
        }
    }

    /// The markers' names in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The image size (px).
    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// The detected beads' centres (px).
    pub fn beads(&self) -> &[DVec2] {
        &self.beads
    }

    /// Marker `i`'s clicked pixel.
    pub fn click_of(&self, i: usize) -> Option<DVec2> {
        self.clicks.get(i).copied().flatten()
    }

    /// Whether marker `i` was skipped.
    pub fn is_skipped(&self, i: usize) -> bool {
        self.skipped.get(i).copied().unwrap_or(false)
    }

    /// How many markers are clicked.
    pub fn clicked(&self) -> usize {
        self.clicks.iter().flatten().count()
    }

    /// The next marker to click: the first neither clicked nor skipped.
    pub fn next_marker(&self) -> Option<usize> {
        (0..self.names.len()).find(|&i| self.clicks[i].is_none() && !self.skipped[i])
    }

    /// The fit, or why there is none, once [`MIN_POINTS`] markers are clicked.
    pub fn fit(&self) -> Option<&Result<Calibration, String>> {
        self.fit.as_ref()
    }

    /// The fitted camera's projection of every marker (none without a fit or behind it).
    pub fn projections(&self) -> Vec<Option<DVec2>> {
        match &self.fit {
            Some(Ok(f)) => self.lab.iter().map(|x| f.camera.project(*x)).collect(),
            _ => vec![None; self.lab.len()],
        }
    }

    /// The clicked markers as pairs for the fit, in the object's order.
    pub fn pairs(&self) -> Vec<PointPair> {
        (0..self.names.len())
            .filter_map(|i| {
                self.clicks[i].map(|pixel| PointPair {
                    name: self.names[i].clone(),
                    lab: self.lab[i],
                    pixel,
                })
            })
            .collect()
    }

    /// `px` moved onto the nearest detected bead within [`BEAD_SNAP_PX`], if any.
    pub fn snap_to_bead(&self, px: DVec2) -> DVec2 {
        self.beads
            .iter()
            .map(|b| (b.distance(px), *b))
            .filter(|(d, _)| *d <= BEAD_SNAP_PX)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or(px, |(_, b)| b)
    }

    /// Which marker a click at `px` is for: with a fit, the unclicked marker whose projection
    /// is nearest within [`PROJECTION_SNAP_PX`]; else the next in order.
    pub fn target_of(&self, px: DVec2) -> Option<usize> {
        let near = self
            .projections()
            .iter()
            .enumerate()
            .filter(|(i, _)| self.clicks[*i].is_none())
            .filter_map(|(i, p)| p.map(|p| (i, p.distance(px))))
            .filter(|(_, d)| *d <= PROJECTION_SNAP_PX)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i);
        near.or_else(|| self.next_marker())
    }

    /// Records a click at image pixel `px` (snapped to a bead) for [`Self::target_of`] and
    /// refits. Returns the marker it went to (none when every marker is done or `px` is off
    /// the image).
    pub fn click(&mut self, px: DVec2) -> Option<usize> {
        let (w, h) = self.size;
        if !(px.x >= 0.0 && px.y >= 0.0 && px.x <= f64::from(w) && px.y <= f64::from(h)) {
            return None;
        }
        let i = self.target_of(px)?;
        self.clicks[i] = Some(self.snap_to_bead(px));
        self.skipped[i] = false;
        self.history.push(Step::Clicked(i));
        self.refit();
        Some(i)
    }

    /// Skips the next marker (not seen in this view).
    pub fn skip(&mut self) {
        if let Some(i) = self.next_marker() {
            self.skipped[i] = true;
            self.history.push(Step::Skipped(i));
        }
    }

    /// Undoes the last click or skip.
    pub fn undo(&mut self) {
        match self.history.pop() {
            Some(Step::Clicked(i)) => {
                self.clicks[i] = None;
                self.refit();
            }
            Some(Step::Skipped(i)) => self.skipped[i] = false,
            None => {}
        }
    }

    /// Fits the camera to the clicks (none below [`MIN_POINTS`]; an error as text).
    fn refit(&mut self) {
        let pairs = self.pairs();
        self.fit = (pairs.len() >= MIN_POINTS).then(|| {
            calibrate(&pairs, self.size.0, self.size.1, &self.settings).map_err(|e| e.to_string())
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Camera;

    fn truth() -> Camera {
        let forward = DVec3::new(0.2, 1.0, -0.3).normalize();
        Camera::aimed(-forward * 800.0, forward, DVec3::Z, 1400.0, 512).unwrap()
    }

    fn cube() -> Vec<(String, DVec3)> {
        (0..27)
            .map(|m| {
                let x = DVec3::new((m % 3) as f64, (m / 3 % 3) as f64, (m / 9) as f64) * 60.0;
                (format!("m{m}"), x - 60.0)
            })
            .collect()
    }

    #[test]
    fn clicks_become_pairs_in_order_and_undo_takes_them_back() {
        let cam = truth();
        let markers = cube();
        let mut c = CalibrationClicks::new(markers.clone(), (512, 512), Vec::new());
        assert_eq!(c.next_marker(), Some(0));
        let p0 = cam.project(markers[0].1).unwrap();
        assert_eq!(c.click(p0), Some(0));
        c.skip();
        assert!(c.is_skipped(1));
        assert_eq!(c.next_marker(), Some(2));
        let p2 = cam.project(markers[2].1).unwrap();
        assert_eq!(c.click(p2), Some(2));
        let pairs = c.pairs();
        assert_eq!(pairs.len(), 2);
        assert_eq!((pairs[0].name.as_str(), pairs[0].pixel), ("m0", p0));
        assert_eq!((pairs[1].name.as_str(), pairs[1].lab), ("m2", markers[2].1));
        assert!(c.fit().is_none());
        c.undo();
        assert_eq!(c.click_of(2), None);
        c.undo();
        assert!(!c.is_skipped(1));
        assert_eq!(c.next_marker(), Some(1));
        assert_eq!(c.click(DVec2::new(-5.0, 10.0)), None, "off the image");
    }

    #[test]
    fn a_click_snaps_to_a_bead_within_reach_only() {
        let bead = DVec2::new(100.0, 200.0);
        let mut c = CalibrationClicks::new(cube(), (512, 512), vec![bead]);
        assert_eq!(c.snap_to_bead(bead + DVec2::new(2.0, -2.0)), bead);
        let far = bead + DVec2::new(6.0, 0.0);
        assert_eq!(c.snap_to_bead(far), far);
        c.click(bead + DVec2::new(1.0, 1.0));
        assert_eq!(c.click_of(0), Some(bead));
    }

    #[test]
    fn six_clicks_fit_and_a_click_near_a_projection_assigns_that_marker() {
        let cam = truth();
        let markers = cube();
        let mut c = CalibrationClicks::new(markers.clone(), (512, 512), Vec::new());
        // Six markers not in one plane.
        for i in [0, 2, 8, 13, 20, 26] {
            let px = cam.project(markers[i].1).unwrap();
            // Without a fit, every click goes to the next marker in order: assign them by
            // skipping up to `i`.
            while c.next_marker() != Some(i) {
                c.skip();
            }
            assert_eq!(c.click(px), Some(i));
        }
        let fit = c.fit().unwrap().as_ref().unwrap();
        assert!(fit.rms_px < 1e-6, "{}", fit.rms_px);
        assert!(fit.camera.center().distance(cam.center()) < 1e-3);
        let projections = c.projections();
        let p17 = cam.project(markers[17].1).unwrap();
        assert!(projections[17].unwrap().distance(p17) < 1e-6);
        // Every other marker was skipped on the way: a click 3 px off marker 17's projection
        // still assigns 17.
        assert_eq!(c.next_marker(), None);
        assert_eq!(c.click(p17 + DVec2::new(3.0, 0.0)), Some(17));
        c.undo();
        assert_eq!(c.click_of(17), None);
        assert!(c.fit().is_some());
    }

    #[test]
    fn a_degenerate_fit_is_text_not_a_panic() {
        // Six markers on one line.
        let markers: Vec<(String, DVec3)> = (0..6)
            .map(|i| (format!("p{i}"), DVec3::new(i as f64 * 10.0, 0.0, 0.0)))
            .collect();
        let cam = truth();
        let mut c = CalibrationClicks::new(markers.clone(), (512, 512), Vec::new());
        for (_, x) in &markers {
            c.click(cam.project(*x).unwrap());
        }
        assert!(matches!(c.fit(), Some(Err(_))), "{:?}", c.fit());
    }
}
