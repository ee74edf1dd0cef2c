//! X-ray frames decoded off the UI thread: a loader thread decodes the current frame of every
//! view first, then its neighbours (prefetch, so stepping and playing rarely wait), and hands
//! them to the UI, which shows the last frame it has of a view until the wanted one is ready.
//!
//! The decoded frames are the [`XraySequence`](crate::model::XraySequence)'s own cached `Arc`s,
//! so keeping them here costs no second copy. The UI sends only the latest wish; the thread
//! drops a stale wish list between two decodes, so a fast scrub never queues work.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};

use crate::model::{Study, XrayFrame};

/// Frames on each side of the current one decoded ahead.
pub const PREFETCH: usize = 2;

/// What a view can show of the frame wanted.
#[derive(Debug, Clone)]
pub enum Shown {
    /// The frame wanted, decoded.
    Ready(Arc<XrayFrame>),
    /// Not decoded yet: the last frame shown in this view (its index), for the meantime.
    Stale(usize, Arc<XrayFrame>),
    /// Not decoded yet and nothing shown before.
    Pending,
    /// Decoding failed: the error, naming the file.
    Failed(String),
}

/// One decoded frame (or its error) from the loader thread.
type Decoded = (usize, usize, Result<Arc<XrayFrame>, String>);

/// The UI side of the loader.
pub struct FrameLoader {
    wishes: Sender<Vec<(usize, usize)>>,
    decoded: Receiver<Decoded>,
    views: usize,
    frames: usize,
    ready: BTreeMap<(usize, usize), Arc<XrayFrame>>,
    failed: BTreeMap<(usize, usize), String>,
    asked: Vec<(usize, usize)>,
    shown: Vec<Option<(usize, Arc<XrayFrame>)>>,
}

impl FrameLoader {
    /// Starts the loader thread for the views of `study`; `wake` is called after each frame
    /// decoded (to repaint the UI).
    pub fn spawn(study: Arc<Study>, wake: impl Fn() + Send + 'static) -> Self {
        let (wish_tx, wish_rx) = mpsc::channel::<Vec<(usize, usize)>>();
        let (done_tx, done_rx) = mpsc::channel();
        let views = study.views.len();
        let frames = study.frame_count();
        // If the thread cannot start, wishes go unanswered and the views say so (Pending).
        let _ = std::thread::Builder::new()
            .name("biplane-frames".into())
            .spawn(move || {
                let mut list: Vec<(usize, usize)> = Vec::new();
                loop {
                    if list.is_empty() {
                        match wish_rx.recv() {
                            Ok(l) => list = l,
                            Err(_) => return,
                        }
                    }
                    // Only the newest wish counts.
                    loop {
                        match wish_rx.try_recv() {
                            Ok(l) => list = l,
                            Err(TryRecvError::Empty) => break,
                            Err(TryRecvError::Disconnected) => return,
                        }
                    }
                    let (v, f) = list.remove(0);
                    let result = study.views[v].images.frame(f).map_err(|e| e.to_string());
                    if done_tx.send((v, f, result)).is_err() {
                        return;
                    }
                    wake();
                }
            });
        Self {
            wishes: wish_tx,
            decoded: done_rx,
            views,
            frames,
            ready: BTreeMap::new(),
            failed: BTreeMap::new(),
            asked: Vec::new(),
            shown: vec![None; views],
        }
    }

    /// Takes the frames decoded since the last call, forgets those far from `current` and asks
    /// for `current` and its neighbours that are not on hand. Call once per UI frame.
    pub fn update(&mut self, current: usize) {
        for (v, f, r) in self.decoded.try_iter() {
            match r {
                Ok(frame) => {
                    self.ready.insert((v, f), frame);
                }
                Err(e) => {
                    self.failed.insert((v, f), e);
                }
            }
        }
        let near = |f: usize| f.abs_diff(current) <= PREFETCH + 1;
        self.ready.retain(|&(_, f), _| near(f));
        let wanted: Vec<(usize, usize)> = wish_order(current, self.frames)
            .flat_map(|f| (0..self.views).map(move |v| (v, f)))
            .filter(|k| !self.ready.contains_key(k) && !self.failed.contains_key(k))
            .collect();
        if !wanted.is_empty() && wanted != self.asked {
            let _ = self.wishes.send(wanted.clone());
        }
        self.asked = wanted;
    }

    /// What view `view` can show of frame `frame` now (see [`Shown`]); a ready frame becomes
    /// the view's fallback for later frames.
    pub fn shown(&mut self, view: usize, frame: usize) -> Shown {
        if let Some(e) = self.failed.get(&(view, frame)) {
            return Shown::Failed(e.clone());
        }
        if let Some(f) = self.ready.get(&(view, frame)) {
            if let Some(slot) = self.shown.get_mut(view) {
                *slot = Some((frame, Arc::clone(f)));
            }
            return Shown::Ready(Arc::clone(f));
        }
        match self.shown.get(view).cloned().flatten() {
            Some((i, f)) => Shown::Stale(i, f),
            None => Shown::Pending,
        }
    }

    /// Frame `frame` of view `view` if decoded.
    pub fn ready(&self, view: usize, frame: usize) -> Option<Arc<XrayFrame>> {
        self.ready.get(&(view, frame)).cloned()
    }
}

/// `current`, then its neighbours alternately after and before it, up to [`PREFETCH`] away
/// and within `0..frames`.
fn wish_order(current: usize, frames: usize) -> impl Iterator<Item = usize> {
    let after = (1..=PREFETCH).map(move |d| current.checked_add(d));
    let before = (1..=PREFETCH).map(move |d| current.checked_sub(d));
    std::iter::once(Some(current))
        .chain(after.zip(before).flat_map(|(a, b)| [a, b]))
        .flatten()
        .filter(move |&f| f < frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::xray::InMemoryFrames;
    use crate::model::{Camera, View, XraySequence};
    use glam::{DMat3, DVec3};
    use std::time::{Duration, Instant};

    fn study(frames: usize) -> Arc<Study> {
        let frame = |i: usize| XrayFrame {
            width: 4,
            height: 2,
            max_value: 255.0,
            data: vec![i as f32; 8],
        };
        let k = DMat3::from_cols_array(&[100.0, 0.0, 0.0, 0.0, 100.0, 0.0, 2.0, 1.0, 1.0]);
        let camera = Camera::new(k, DMat3::IDENTITY, DVec3::new(0.0, 0.0, 500.0), 4, 2).unwrap();
        let view = |name: &str| View {
            name: name.into(),
            camera,
            time_offset_s: 0.0,
            images: XraySequence::new(
                Box::new(InMemoryFrames((0..frames).map(frame).collect())),
                4,
            ),
        };
        Arc::new(Study {
            name: "t".into(),
            frame_rate_hz: 10.0,
            ct: None,
            labels: None,
            bones: Vec::new(),
            views: vec![view("AP"), view("LAT")],
            source: None,
            landmarks: None,
        })
    }

    fn wait_ready(l: &mut FrameLoader, view: usize, frame: usize) -> Arc<XrayFrame> {
        let start = Instant::now();
        loop {
            l.update(frame);
            if let Shown::Ready(f) = l.shown(view, frame) {
                return f;
            }
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "frame never came"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    #[test]
    fn frames_come_from_the_thread_with_neighbours_and_the_last_one_meanwhile() {
        let mut l = FrameLoader::spawn(study(10), || {});
        assert!(matches!(l.shown(1, 3), Shown::Pending));
        assert_eq!(wait_ready(&mut l, 1, 3).data[0], 3.0);
        // The neighbours are prefetched without being shown.
        let start = Instant::now();
        while l.ready(0, 5).is_none() || l.ready(1, 1).is_none() {
            assert!(start.elapsed() < Duration::from_secs(10), "no prefetch");
            l.update(3);
            std::thread::sleep(Duration::from_millis(2));
        }
        // A frame far away is not on hand at once: the view keeps frame 3 meanwhile.
        match l.shown(1, 9) {
            Shown::Stale(3, f) => assert_eq!(f.data[0], 3.0),
            other => panic!("{other:?}"),
        }
        assert_eq!(wait_ready(&mut l, 1, 9).data[0], 9.0);
        assert!(
            l.ready(0, 5).is_none(),
            "frames far from the current one are dropped"
        );
        assert!(matches!(l.shown(0, 12), Shown::Stale(..) | Shown::Pending));
    }

    #[test]
    fn neighbours_alternate_and_stay_in_range() {
        assert_eq!(wish_order(0, 10).collect::<Vec<_>>(), [0, 1, 2]);
        assert_eq!(wish_order(5, 10).collect::<Vec<_>>(), [5, 6, 4, 7, 3]);
        assert_eq!(wish_order(9, 10).collect::<Vec<_>>(), [9, 8, 7]);
    }
}
