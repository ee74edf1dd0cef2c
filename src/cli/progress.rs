//! The terminal progress bar of `biplane track`.

use std::time::Instant;

use crate::track::TrackEvent;

/// A one-line terminal progress bar for tracking: bone-frames done, seconds per bone-frame, ETA.
#[derive(Default)]
pub struct ProgressBar {
    total: usize,
    done: usize,
    started: Option<Instant>,
}

impl ProgressBar {
    /// Redraws the bar for `event`.
    pub fn update(&mut self, event: &TrackEvent) {
        match event {
            TrackEvent::Started { total } => {
                self.total = *total;
                self.started = Some(Instant::now());
            }
            TrackEvent::FrameDone { bone, result } => {
                self.done += 1;
                let elapsed = self.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
                let per = elapsed / self.done as f64;
                let eta = per * (self.total.saturating_sub(self.done)) as f64;
                let width = 30;
                let filled = (self.done * width).checked_div(self.total).unwrap_or(width);
                eprint!(
                    "\r[{}{}] {}/{} {:.2} s/frame, ETA {:.0} s, {bone} frame {} cost {:.3} {}   ",
                    "#".repeat(filled),
                    "-".repeat(width - filled.min(width)),
                    self.done,
                    self.total,
                    per,
                    eta,
                    result.frame,
                    result.cost,
                    result.status.as_str()
                );
            }
            TrackEvent::Generation { .. } | TrackEvent::Finished { .. } => {}
        }
    }
}
