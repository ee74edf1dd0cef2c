//! Dislocation and subluxation episodes: stretches where a point's speed (mm/s, in a
//! reference bone's frame) is far above its running level. The rule, with hysteresis and a
//! minimum duration, is documented at [`EventRule`] and in `docs/KINEMATICS.md`.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::KinematicsError;

/// When a point's motion counts as an event. With `v(t)` the point's speed (central
/// differences) and `m(t)` the median speed over the `window_s` centred on `t`, an episode
/// starts where `v > k * m + floor_mm_s`, and extends both ways while
/// `v > release * (k * m + floor_mm_s)` (hysteresis); episodes shorter than `min_duration_s`
/// are dropped (a single outlier frame gives two one-sample bumps under central differences).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EventRule {
    /// Multiple of the running median speed to exceed.
    pub k: f64,
    /// Speed added to the threshold (mm/s), so that a point at rest does not fire on noise.
    pub floor_mm_s: f64,
    /// Width of the running-median window (s); several times an event's length, so the
    /// median stays at the background level during one.
    pub window_s: f64,
    /// Fraction of the entry threshold below which an episode ends, in (0, 1].
    pub release: f64,
    /// Shortest episode kept (s, from its first to its last sample above the release level).
    pub min_duration_s: f64,
}

impl Default for EventRule {
    /// `k = 4`, `floor = 20 mm/s`, a 2 s window, release at half the entry threshold,
    /// episodes of at least 0.05 s (two samples at 12.5 frames/s; a lone sample has none).
    fn default() -> Self {
        Self {
            k: 4.0,
            floor_mm_s: 20.0,
            window_s: 2.0,
            release: 0.5,
            min_duration_s: 0.05,
        }
    }
}

impl EventRule {
    fn check(&self) -> Result<(), KinematicsError> {
        let bad = |what, why: &str| Err(KinematicsError::bad_parameter(what, why));
        if !(self.k.is_finite() && self.k > 0.0) {
            return bad("event k", "must be positive");
        }
        if !(self.floor_mm_s.is_finite() && self.floor_mm_s >= 0.0) {
            return bad("event floor", "must be non-negative");
        }
        if !(self.window_s.is_finite() && self.window_s > 0.0) {
            return bad("event window", "must be positive");
        }
        if !(self.release > 0.0 && self.release <= 1.0) {
            return bad("event release", "must lie in (0, 1]");
        }
        if !(self.min_duration_s.is_finite() && self.min_duration_s >= 0.0) {
            return bad("event minimum duration", "must be non-negative");
        }
        Ok(())
    }
}

/// One episode of fast motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Index of the first sample above the release level.
    pub start_index: usize,
    /// Index of the last sample above the release level.
    pub end_index: usize,
    /// Time of the first sample (s); the motion starts within one sample of it.
    pub start_s: f64,
    /// Time of the last sample (s).
    pub end_s: f64,
    /// Time of the fastest sample (s).
    pub peak_s: f64,
    /// The largest speed (mm/s).
    pub peak_speed_mm_s: f64,
    /// Net displacement over the episode (mm): from the sample before its first to the sample
    /// after its last, which central differences span.
    pub displacement_mm: f64,
}

/// The speed (mm/s) of a point sampled at `times_s` (strictly increasing): central
/// differences inside, one-sided at the ends.
pub fn point_speeds(times_s: &[f64], points: &[DVec3]) -> Result<Vec<f64>, KinematicsError> {
    if times_s.len() != points.len() {
        return Err(KinematicsError::bad_parameter(
            "point path",
            format!("{} times for {} points", times_s.len(), points.len()),
        ));
    }
    if times_s.iter().any(|t| !t.is_finite()) || times_s.windows(2).any(|w| w[1] <= w[0]) {
        return Err(KinematicsError::bad_parameter(
            "point path",
            "times must be finite and increase strictly",
        ));
    }
    let n = points.len();
    Ok((0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            if a == b {
                0.0
            } else {
                (points[b] - points[a]).length() / (times_s[b] - times_s[a])
            }
        })
        .collect())
}

/// Median of `v` (which it reorders); `v` must not be empty.
fn median(v: &mut [f64]) -> f64 {
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

/// The episodes of `points` (mm, sampled at `times_s`) under `rule`, in time order.
pub fn find_events(
    times_s: &[f64],
    points: &[DVec3],
    rule: &EventRule,
) -> Result<Vec<Event>, KinematicsError> {
    rule.check()?;
    let speed = point_speeds(times_s, points)?;
    let n = speed.len();
    let half = rule.window_s * 0.5;
    let (mut lo, mut hi) = (0usize, 0usize);
    let entry: Vec<f64> = (0..n)
        .map(|i| {
            while times_s[i] - times_s[lo] > half {
                lo += 1;
            }
            while hi < n && times_s[hi] - times_s[i] <= half {
                hi += 1;
            }
            rule.k * median(&mut speed[lo..hi].to_vec()) + rule.floor_mm_s
        })
        .collect();
    let mut events = Vec::new();
    let mut i = 0;
    while i < n {
        if speed[i] <= rule.release * entry[i] {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && speed[i] > rule.release * entry[i] {
            i += 1;
        }
        let end = i - 1;
        let entered = (start..=end).any(|j| speed[j] > entry[j]);
        if !entered || times_s[end] - times_s[start] < rule.min_duration_s {
            continue;
        }
        let peak = (start..=end)
            .max_by(|&a, &b| speed[a].total_cmp(&speed[b]))
            .unwrap_or(start);
        let (before, after) = (start.saturating_sub(1), (end + 1).min(n - 1));
        events.push(Event {
            start_index: start,
            end_index: end,
            start_s: times_s[start],
            end_s: times_s[end],
            peak_s: times_s[peak],
            peak_speed_mm_s: speed[peak],
            displacement_mm: (points[after] - points[before]).length(),
        });
    }
    Ok(events)
}

/// An event as both front ends print it: start, end, peak speed and displacement.
impl std::fmt::Display for Event {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.2} .. {:.2} s: peak {:.0} mm/s at {:.2} s, displacement {:.1} mm",
            self.start_s, self.end_s, self.peak_speed_mm_s, self.peak_s, self.displacement_mm
        )
    }
}

/// One line per event ([`Event`]'s `Display`), or a line saying there is none.
pub fn format_events(events: &[Event]) -> String {
    if events.is_empty() {
        return "  no events\n".to_string();
    }
    events.iter().map(|e| format!("  event {e}\n")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 6 s at 50 Hz: slow circling (radius 5 mm, 0.25 Hz, ~8 mm/s) with deterministic
    /// +-0.1 mm jitter, a 15 mm jump along +X during [1.0, 1.2] s and, when `reduce`, the jump
    /// back during [3.0, 3.2] s.
    fn trajectory(reduce: bool) -> (Vec<f64>, Vec<DVec3>) {
        let fs = 50.0;
        let smoothstep = |t: f64, t0: f64| {
            let s = ((t - t0) / 0.2).clamp(0.0, 1.0);
            s * s * (3.0 - 2.0 * s)
        };
        let times: Vec<f64> = (0..300).map(|i| i as f64 / fs).collect();
        let pts = times
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let w = std::f64::consts::TAU * 0.25 * t;
                let jitter = 0.1 * ((i * 37 % 11) as f64 / 5.0 - 1.0);
                let jump =
                    15.0 * (smoothstep(t, 1.0) - if reduce { smoothstep(t, 3.0) } else { 0.0 });
                DVec3::new(jump + jitter, 5.0 * w.cos(), 5.0 * w.sin())
            })
            .collect();
        (times, pts)
    }

    #[test]
    fn finds_a_known_jump_of_15_mm_in_0_2_s() {
        let (t, p) = trajectory(false);
        let events = find_events(&t, &p, &EventRule::default()).unwrap();
        assert_eq!(events.len(), 1, "{events:?}");
        let e = events[0];
        assert!((0.96..=1.06).contains(&e.start_s), "{e:?}");
        assert!((1.14..=1.24).contains(&e.end_s), "{e:?}");
        assert!((e.displacement_mm - 15.0).abs() < 0.6, "{e:?}");
        // The smoothstep's peak speed is 1.5 * 15 mm / 0.2 s = 112.5 mm/s at 1.1 s.
        assert!((e.peak_speed_mm_s - 112.5).abs() < 5.0, "{e:?}");
        assert!((e.peak_s - 1.1).abs() < 0.03);
    }

    #[test]
    fn finds_dislocation_and_reduction_but_not_slow_motion_or_outliers() {
        let (t, mut p) = trajectory(true);
        let events = find_events(&t, &p, &EventRule::default()).unwrap();
        assert_eq!(events.len(), 2, "{events:?}");
        assert!(
            events[1].start_s > 2.9 && events[1].end_s < 3.3,
            "{events:?}"
        );
        // One frame off by 3 mm: two one-sample bumps, both shorter than 0.05 s.
        p[200].x += 3.0;
        assert_eq!(find_events(&t, &p, &EventRule::default()).unwrap().len(), 2);
        let (t, p) = trajectory(false);
        let slow: Vec<DVec3> = p.iter().map(|q| DVec3::new(0.0, q.y, q.z)).collect();
        assert!(
            find_events(&t, &slow, &EventRule::default())
                .unwrap()
                .is_empty()
        );
        let bad = EventRule {
            release: 1.5,
            ..EventRule::default()
        };
        assert!(find_events(&t, &slow, &bad).is_err());
        assert!(point_speeds(&[0.0, 0.0], &[DVec3::ZERO; 2]).is_err());
    }
}
