//! The Review list: every bone-frame the tracker registered, least certain first, so the user
//! checks the frames that most need it. Failed frames come first, then suspect ones, then the
//! converged ones by their largest standard deviation relative to the tracker's suspect limits
//! (`RegistrationSettings::suspect_sd_deg` / `suspect_sd_mm`; `docs/UNCERTAINTY.md`), frames
//! without an estimate (older projects, `settings.uncertainty = false`) last. Keyframes and
//! hand-set poses are the user's own and are not listed.
//!
//! The list logic ([`review_items`], [`step`]) reads only [`AppState`]; [`ReviewPanel`] draws
//! the list in the window's Review panel (shown once there is something to list; View >
//! review list hides it): rows that go to their bone and frame when clicked. It caches the
//! list per pose revision. Keys `]` / `[` step to the next / previous item ([`super::keys`]).

use std::cmp::Ordering;

use egui::Color32;

use crate::track::uncertainty::{Uncertainty, dof_label, dof_unit};
use crate::track::{Doubt, FrameStatus};

use super::state::AppState;

/// The standard deviations above which the tracker calls a frame suspect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SdLimits {
    /// Rotations (deg).
    pub deg: f64,
    /// Translations (mm).
    pub mm: f64,
}

impl Default for SdLimits {
    /// The tracker's defaults: 1 deg, 1 mm.
    fn default() -> Self {
        Self { deg: 1.0, mm: 1.0 }
    }
}

impl SdLimits {
    /// The limit of degree of freedom `dof` (0-2 rotations, 3-5 translations).
    pub fn of(&self, dof: usize) -> f64 {
        if dof < 3 { self.deg } else { self.mm }
    }

    /// The degree of freedom whose deviation is the largest share of its limit, with that
    /// share (1 = at the limit); `None` when a deviation or limit is not a positive number.
    pub fn worst(&self, u: &Uncertainty) -> Option<(usize, f64)> {
        let mut worst: Option<(usize, f64)> = None;
        for (dof, sd) in u.sd.iter().enumerate() {
            let ratio = sd / self.of(dof);
            if !ratio.is_finite() || ratio < 0.0 {
                return None;
            }
            if worst.is_none_or(|(_, r)| ratio > r) {
                worst = Some((dof, ratio));
            }
        }
        worst
    }

    /// The largest share of its limit of any deviation of `u` (see [`Self::worst`]).
    pub fn ratio(&self, u: &Uncertainty) -> Option<f64> {
        self.worst(u).map(|(_, r)| r)
    }
}

/// One listed bone-frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReviewItem {
    /// Index of the bone in [`AppState::bones`].
    pub bone: usize,
    /// Frame index.
    pub frame: usize,
    /// The tracker's verdict (converged, suspect or failed).
    pub status: FrameStatus,
    /// The tracker's reason, for suspect and failed frames.
    pub doubt: Option<Doubt>,
    /// The degree of freedom least certain relative to its limit, its deviation (deg or mm)
    /// and that share of the limit; `None` without an estimate.
    pub worst: Option<(usize, f64, f64)>,
}

impl ReviewItem {
    /// Why it is listed where it is: the tracker's reason when it gave one, else the largest
    /// deviation with its degree of freedom (`sd_r1 0.42 deg`), else "no estimate".
    pub fn reason(&self) -> String {
        match (self.doubt, self.worst) {
            (Some(d), _) => d.to_string(),
            (None, Some((dof, sd, _))) => format!("{} {sd:.2} {}", dof_label(dof), dof_unit(dof)),
            (None, None) => "no estimate".into(),
        }
    }

    /// Failed before suspect before converged, then the larger share of the limit first
    /// (none last), then frame and bone order.
    fn order(&self, other: &Self) -> Ordering {
        let rank = |s: FrameStatus| match s {
            FrameStatus::Failed => 0,
            FrameStatus::Suspect => 1,
            _ => 2,
        };
        let share = |i: &Self| i.worst.map_or(f64::NEG_INFINITY, |(_, _, r)| r);
        rank(self.status)
            .cmp(&rank(other.status))
            .then_with(|| share(other).total_cmp(&share(self)))
            .then_with(|| (self.frame, self.bone).cmp(&(other.frame, other.bone)))
    }
}

/// Every bone-frame with a tracker verdict of its own (not keyframes, not hand-set poses),
/// least certain first (see the module documentation).
pub fn review_items(state: &AppState, limits: SdLimits) -> Vec<ReviewItem> {
    let mut items: Vec<ReviewItem> = state
        .bones
        .iter()
        .enumerate()
        .flat_map(|(bone, b)| {
            b.poses.iter().enumerate().filter_map(move |(frame, p)| {
                let p = (*p)?;
                let status = p.status.filter(|s| *s != FrameStatus::Keyframe)?;
                let worst = p.uncertainty.and_then(|u| {
                    let (dof, ratio) = limits.worst(&u)?;
                    Some((dof, u.sd[dof], ratio))
                });
                Some(ReviewItem {
                    bone,
                    frame,
                    status,
                    doubt: p.doubt,
                    worst,
                })
            })
        })
        .collect();
    items.sort_by(ReviewItem::order);
    items
}

/// The item after (`forward`) or before the one of bone `bone` in frame `frame`, wrapping
/// around; the first (or last) when that one is not listed; `None` for an empty list.
pub fn step(
    items: &[ReviewItem],
    bone: Option<usize>,
    frame: usize,
    forward: bool,
) -> Option<ReviewItem> {
    let n = items.len();
    if n == 0 {
        return None;
    }
    let at = items
        .iter()
        .position(|i| Some(i.bone) == bone && i.frame == frame);
    let next = match (at, forward) {
        (Some(k), true) => (k + 1) % n,
        (Some(k), false) => (k + n - 1) % n,
        (None, true) => 0,
        (None, false) => n - 1,
    };
    Some(items[next])
}

/// Shows bone `item.bone` in frame `item.frame`: selects the bone and moves there.
pub fn go_to(state: &mut AppState, item: &ReviewItem) {
    if item.bone < state.bones.len() {
        state.selected = Some(item.bone);
    }
    state.set_frame(item.frame);
}

/// The Review section: its list, computed again when the poses change.
#[derive(Debug, Default)]
pub struct ReviewPanel {
    /// The list with the pose revision and limits it was made from.
    cached: Option<(u64, SdLimits, Vec<ReviewItem>)>,
}

impl ReviewPanel {
    /// The list for `state` as it is now.
    pub fn items(&mut self, state: &AppState, limits: SdLimits) -> &[ReviewItem] {
        let fresh = self
            .cached
            .as_ref()
            .is_some_and(|(rev, l, _)| *rev == state.revision && *l == limits);
        if !fresh {
            self.cached = Some((state.revision, limits, review_items(state, limits)));
        }
        self.cached.as_ref().map_or(&[], |(_, _, items)| items)
    }

    /// Steps to the next (`forward`) or previous item from the selected bone's current frame
    /// (see [`step`]); returns whether there was one.
    pub fn step(&mut self, state: &mut AppState, limits: SdLimits, forward: bool) -> bool {
        let next = step(
            self.items(state, limits),
            state.selected,
            state.current_frame,
            forward,
        );
        next.inspect(|i| go_to(state, i)).is_some()
    }

    /// The panel's contents: a hint, then one row per item (bone, frame, status, reason), the
    /// row of the selected bone's current frame highlighted; a click on a row goes there.
    pub fn show(&mut self, ui: &mut egui::Ui, state: &mut AppState, limits: SdLimits) {
        let items = self.items(state, limits).to_vec();
        let flagged = items
            .iter()
            .filter(|i| i.status != FrameStatus::Converged)
            .count();
        ui.weak(format!(
            "{} tracked bone-frames, {flagged} suspect or failed; least certain first \
             (SD limits {} deg, {} mm). ] / [: next / previous",
            items.len(),
            limits.deg,
            limits.mm
        ));
        let row_height =
            ui.text_style_height(&egui::TextStyle::Monospace) + 2.0 * ui.spacing().button_padding.y;
        let name = |i: &ReviewItem| state.bones.get(i.bone).map_or("?", |b| b.name.as_str());
        let widths = Columns {
            bone: items
                .iter()
                .map(|i| name(i).chars().count())
                .max()
                .unwrap_or(0),
            frame: items
                .iter()
                .map(|i| i.frame.to_string().len())
                .max()
                .unwrap_or(0),
            status: items
                .iter()
                .map(|i| i.status.as_str().len())
                .max()
                .unwrap_or(0),
        };
        let mut chosen = None;
        egui::ScrollArea::vertical()
            .id_salt("review-list")
            .auto_shrink([false, false])
            .show_rows(ui, row_height, items.len(), |ui, rows| {
                for item in &items[rows] {
                    let text = egui::RichText::new(widths.row(name(item), item))
                        .monospace()
                        .color(status_colour(item));
                    let here =
                        state.selected == Some(item.bone) && state.current_frame == item.frame;
                    // One line per row (cut short in a narrow panel): the rows' height is fixed.
                    if ui
                        .add(egui::Button::selectable(here, text).truncate())
                        .on_hover_text(item.reason())
                        .clicked()
                    {
                        chosen = Some(*item);
                    }
                }
            });
        if let Some(item) = chosen {
            go_to(state, &item);
        }
    }
}

/// The widths (characters) of a row's columns: the widest bone name, frame number and
/// status listed.
struct Columns {
    bone: usize,
    frame: usize,
    status: usize,
}

impl Columns {
    /// A row's text: bone, frame, status and reason in columns.
    fn row(&self, bone: &str, item: &ReviewItem) -> String {
        format!(
            "{bone:<bw$} {:>fw$} {:<sw$} {}",
            item.frame,
            item.status.as_str(),
            item.reason(),
            bw = self.bone,
            fw = self.frame,
            sw = self.status,
        )
    }
}

/// A row's text colour: red for failed, orange for suspect, and for converged frames the
/// timeline's certainty shade ([`certainty_colour`]).
fn status_colour(item: &ReviewItem) -> Color32 {
    match item.status {
        FrameStatus::Failed => Color32::from_rgb(240, 90, 90),
        FrameStatus::Suspect => Color32::from_rgb(245, 160, 60),
        _ => certainty_colour(item.worst.map(|(_, _, r)| r)),
    }
}

/// The colour of a converged frame whose largest deviation is `ratio` of its limit: green up
/// to half the limit, shading to orange at the limit; grey without an estimate.
pub fn certainty_colour(ratio: Option<f64>) -> Color32 {
    const SURE: [f32; 3] = [60.0, 170.0, 90.0];
    const UNSURE: [f32; 3] = [235.0, 140.0, 40.0];
    let Some(r) = ratio else {
        return Color32::from_gray(150);
    };
    let t = ((r as f32 - 0.5) / 0.5).clamp(0.0, 1.0);
    let mix = |k: usize| (SURE[k] + (UNSURE[k] - SURE[k]) * t).round() as u8;
    Color32::from_rgb(mix(0), mix(1), mix(2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Pose;
    use crate::track::FrameResult;
    use glam::DVec3;

    fn result(frame: usize, status: FrameStatus, sd: Option<[f64; 6]>) -> FrameResult {
        FrameResult::fixture(frame, status, sd)
    }

    fn state() -> AppState {
        let bones = [("a".into(), DVec3::ZERO), ("b".into(), DVec3::ZERO)];
        let mut s = AppState::new("t", 8, 10.0, &bones);
        let small = [0.1, 0.2, 0.1, 0.1, 0.1, 0.1];
        s.apply_result(0, &result(0, FrameStatus::Converged, Some(small)));
        // Frame 1: the largest share is t2's 0.8 mm of a 1 mm limit (r1's 0.9 deg of 2 deg
        // is less).
        s.apply_result(
            0,
            &result(
                1,
                FrameStatus::Converged,
                Some([0.9, 0.1, 0.1, 0.1, 0.8, 0.1]),
            ),
        );
        s.apply_result(0, &result(2, FrameStatus::Converged, None));
        let mut suspect = result(
            3,
            FrameStatus::Suspect,
            Some([1.7, 0.1, 0.1, 0.1, 0.1, 0.1]),
        );
        suspect.doubt = Some(Doubt::Uncertain { dof: 0, sd: 1.7 });
        s.apply_result(1, &suspect);
        let mut failed = result(4, FrameStatus::Failed, None);
        failed.doubt = Some(Doubt::NoMatch { cost: 0.93 });
        s.apply_result(1, &failed);
        s.apply_result(1, &result(5, FrameStatus::Converged, Some(small)));
        s.set_frame(6);
        s.set_keyframe(1, true);
        s.set_initial_pose(0, 7, Pose::IDENTITY);
        s
    }

    const LIMITS: SdLimits = SdLimits { deg: 2.0, mm: 1.0 };

    #[test]
    fn failed_then_suspect_then_the_largest_share_of_the_limit_and_no_estimate_last() {
        let items = review_items(&state(), LIMITS);
        let order: Vec<(usize, usize)> = items.iter().map(|i| (i.bone, i.frame)).collect();
        // Frames 0 (a) and 5 (b) tie on 0.2 deg / 2 deg = 0.1 mm / 1 mm: frame order.
        assert_eq!(order, vec![(1, 4), (1, 3), (0, 1), (0, 0), (1, 5), (0, 2)]);
        assert_eq!(items[0].reason(), "no match cost 0.9300");
        assert_eq!(items[1].reason(), "sd_r1 1.70 deg");
        assert_eq!(items[2].worst, Some((4, 0.8, 0.8)));
        assert_eq!(items[2].reason(), "sd_t2 0.80 mm");
        assert_eq!(items[5].reason(), "no estimate");
        assert!(
            items
                .iter()
                .all(|i| i.frame != 6 && i.frame != 7 && i.status != FrameStatus::Keyframe),
            "keyframes and hand-set poses are not listed"
        );
    }

    #[test]
    fn steps_wrap_and_start_at_the_ends_off_the_list() {
        let items = review_items(&state(), LIMITS);
        let at = |i: Option<ReviewItem>| i.map(|i| (i.bone, i.frame));
        assert_eq!(at(step(&items, Some(0), 7, true)), Some((1, 4)));
        assert_eq!(at(step(&items, Some(0), 7, false)), Some((0, 2)));
        assert_eq!(at(step(&items, Some(1), 4, true)), Some((1, 3)));
        assert_eq!(at(step(&items, Some(1), 4, false)), Some((0, 2)));
        assert_eq!(at(step(&items, Some(0), 2, true)), Some((1, 4)));
        assert_eq!(step(&[], None, 0, true), None);
        let mut s = state();
        let mut panel = ReviewPanel::default();
        assert!(panel.step(&mut s, LIMITS, true));
        assert_eq!((s.selected, s.current_frame), (Some(1), 4));
        assert!(panel.step(&mut s, LIMITS, true));
        assert_eq!((s.selected, s.current_frame), (Some(1), 3));
        assert!(panel.step(&mut s, LIMITS, false));
        assert_eq!((s.selected, s.current_frame), (Some(1), 4));
    }

    #[test]
    fn the_list_follows_pose_changes_and_bad_estimates_count_as_none() {
        let mut s = state();
        let mut panel = ReviewPanel::default();
        assert_eq!(panel.items(&s, LIMITS).len(), 6);
        s.apply_result(
            0,
            &result(
                7,
                FrameStatus::Converged,
                Some([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]),
            ),
        );
        let items = panel.items(&s, LIMITS);
        assert_eq!(items.len(), 7);
        assert_eq!(items.last().map(|i| (i.frame, i.worst)), Some((7, None)));
    }

    #[test]
    fn certainty_shades_from_green_at_half_the_limit_to_orange_at_it() {
        assert_eq!(certainty_colour(Some(0.1)), certainty_colour(Some(0.5)));
        assert_eq!(certainty_colour(Some(1.0)), certainty_colour(Some(3.0)));
        assert_ne!(certainty_colour(Some(0.5)), certainty_colour(Some(0.75)));
        assert_ne!(certainty_colour(Some(0.75)), certainty_colour(Some(1.0)));
        assert_eq!(certainty_colour(None), Color32::from_gray(150));
    }
}
