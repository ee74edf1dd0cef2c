//! [`XraySequence`]: the frames of one X-ray view, decoded on demand through a [`FrameSource`]
//! and kept in a bounded LRU cache, so a 1000-frame 1024² sequence never sits in memory whole.

use std::num::NonZeroUsize;
use std::sync::{Arc, Mutex};

use lru::LruCache;

use crate::error::LoadError;

/// One decoded X-ray frame: transmitted intensity as stored (bone dark), row-major,
/// `data[u + width * v]`.
#[derive(Debug, Clone, PartialEq)]
pub struct XrayFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The largest value the encoding can hold (255 for 8-bit, 65535 for 16-bit, 4095 for
    /// 12-bit DICOM): the scale of `data`.
    pub max_value: f32,
    /// Pixel values in the stored scale.
    pub data: Vec<f32>,
}

/// Where the frames of a view come from: a folder of image files, a multi-frame DICOM, a video
/// (through ffmpeg), a Phantom `.cine`, or frames made in memory. Implementations decode on
/// request and hold no pixels.
pub trait FrameSource: Send + Sync {
    /// Number of frames.
    fn len(&self) -> usize;
    /// Whether there are no frames.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Size `(width, height)` every frame must have (read from the first frame).
    fn size(&self) -> (u32, u32);
    /// Decodes frame `index` (0-based, `< len()`).
    fn load(&self, index: usize) -> Result<XrayFrame, LoadError>;
    /// Decodes frame `first` and, where decoding several in one go is cheaper (a video
    /// decoder started once for a run of frames), up to `most - 1` frames after it, in order.
    /// The result starts with frame `first` and holds at least that frame.
    fn load_run(&self, first: usize, most: usize) -> Result<Vec<XrayFrame>, LoadError> {
        let _ = most;
        self.load(first).map(|f| vec![f])
    }
    /// A human-readable name of frame `index` (its file, or file and frame number).
    fn describe(&self, index: usize) -> String;
    /// The number each frame carries in its file name, in frame order, when the frames are a
    /// numbered sequence (every name holds a number, rising from frame to frame); `None`
    /// otherwise, and for sources without file names.
    fn frame_numbers(&self) -> Option<Vec<u64>> {
        None
    }
    /// The frame rate the file records (frames per second), when it records one (videos,
    /// `.cine`); `None` for image folders and frames without one.
    fn frame_rate_hz(&self) -> Option<f64> {
        None
    }
}

/// Frames decoded once and kept in memory (the source for tests and generated data).
pub struct InMemoryFrames(pub Vec<XrayFrame>);

impl FrameSource for InMemoryFrames {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn size(&self) -> (u32, u32) {
        self.0.first().map_or((0, 0), |f| (f.width, f.height))
    }
    fn load(&self, index: usize) -> Result<XrayFrame, LoadError> {
        self.0
            .get(index)
            .cloned()
            .ok_or_else(|| LoadError::format(self.describe(index), "no such frame"))
    }
    fn describe(&self, index: usize) -> String {
        format!("in-memory frame {index}")
    }
}

/// Default number of decoded frames an [`XraySequence`] keeps (16 frames of 1024² f32 = 64 MiB).
pub const DEFAULT_CACHE_FRAMES: usize = 16;

/// The frames of one view with a bounded cache of decoded frames. Thread-safe: the UI and a
/// tracking worker may read the same sequence.
pub struct XraySequence {
    source: Box<dyn FrameSource>,
    cache: Mutex<LruCache<usize, Arc<XrayFrame>>>,
}

impl std::fmt::Debug for XraySequence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (w, h) = self.size();
        write!(f, "XraySequence({} frames of {w}x{h})", self.len())
    }
}

impl XraySequence {
    /// A sequence over `source` keeping at most `cache_frames` decoded frames (at least 1).
    pub fn new(source: Box<dyn FrameSource>, cache_frames: usize) -> Self {
        let cap = NonZeroUsize::new(cache_frames.max(1)).unwrap_or(NonZeroUsize::MIN);
        Self {
            source,
            cache: Mutex::new(LruCache::new(cap)),
        }
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.source.len()
    }

    /// Whether the sequence has no frames.
    pub fn is_empty(&self) -> bool {
        self.source.is_empty()
    }

    /// Frame size `(width, height)` in pixels.
    pub fn size(&self) -> (u32, u32) {
        self.source.size()
    }

    /// Name of frame `index` for messages.
    pub fn describe(&self, index: usize) -> String {
        self.source.describe(index)
    }

    /// The frames' numbers from their file names (see [`FrameSource::frame_numbers`]).
    pub fn frame_numbers(&self) -> Option<Vec<u64>> {
        self.source.frame_numbers()
    }

    /// The frame rate the file records (see [`FrameSource::frame_rate_hz`]).
    pub fn frame_rate_hz(&self) -> Option<f64> {
        self.source.frame_rate_hz()
    }

    /// Number of frames currently decoded in the cache.
    pub fn cached_frames(&self) -> usize {
        self.cache.lock().map_or(0, |c| c.len())
    }

    /// Frame `index`, decoded on first use. Errors name the frame's file: an index out of
    /// range, a decoding failure, or a frame whose size differs from the sequence's.
    pub fn frame(&self, index: usize) -> Result<Arc<XrayFrame>, LoadError> {
        if index >= self.len() {
            return Err(LoadError::format(
                self.describe(index.min(self.len().saturating_sub(1))),
                format!(
                    "frame {index} requested but the sequence has {} frames",
                    self.len()
                ),
            ));
        }
        if let Some(frame) = self
            .cache
            .lock()
            .ok()
            .and_then(|mut c| c.get(&index).cloned())
        {
            return Ok(frame);
        }
        // A run fills at most half the cache, so it never evicts the frames just before it.
        let most = self.cache.lock().map_or(1, |c| c.cap().get() / 2).max(1);
        let run = self.source.load_run(index, most)?;
        let (w, h) = self.size();
        let mut first = None;
        for (k, frame) in run.into_iter().enumerate().take(most) {
            if (frame.width, frame.height) != (w, h) {
                return Err(LoadError::format(
                    self.describe(index + k),
                    format!(
                        "frame is {}x{} but the sequence's frames are {w}x{h}",
                        frame.width, frame.height
                    ),
                ));
            }
            let frame = Arc::new(frame);
            if let Ok(mut cache) = self.cache.lock() {
                cache.put(index + k, Arc::clone(&frame));
            }
            first.get_or_insert(frame);
        }
        first.ok_or_else(|| LoadError::format(self.describe(index), "the frame decoded to nothing"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: u32, h: u32, value: f32) -> XrayFrame {
        XrayFrame {
            width: w,
            height: h,
            max_value: 255.0,
            data: vec![value; (w * h) as usize],
        }
    }

    #[test]
    fn cache_is_bounded_and_sizes_are_checked() {
        let frames = (0..10)
            .map(|i| frame(4, 3, i as f32))
            .chain([frame(5, 3, 0.0)]);
        let seq = XraySequence::new(Box::new(InMemoryFrames(frames.collect())), 3);
        assert_eq!(seq.len(), 11);
        for i in 0..10 {
            assert_eq!(seq.frame(i).unwrap().data[0], i as f32);
        }
        assert_eq!(seq.cached_frames(), 3);
        let err = seq.frame(10).unwrap_err().to_string();
        assert!(err.contains("5x3") && err.contains("4x3"), "{err}");
        assert!(seq.frame(11).is_err());
    }

    /// Frames `0..n` of value `k`, decoded in runs of up to `most` frames; counts the runs.
    struct Runs {
        n: usize,
        runs: Arc<std::sync::atomic::AtomicUsize>,
    }

    impl FrameSource for Runs {
        fn len(&self) -> usize {
            self.n
        }
        fn size(&self) -> (u32, u32) {
            (2, 1)
        }
        fn load(&self, index: usize) -> Result<XrayFrame, LoadError> {
            Ok(frame(2, 1, index as f32))
        }
        fn load_run(&self, first: usize, most: usize) -> Result<Vec<XrayFrame>, LoadError> {
            self.runs.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            (first..self.n.min(first + most))
                .map(|i| self.load(i))
                .collect()
        }
        fn describe(&self, index: usize) -> String {
            format!("run frame {index}")
        }
    }

    #[test]
    fn runs_fill_half_the_cache_and_are_served_from_it() {
        let runs = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let source = Runs {
            n: 10,
            runs: Arc::clone(&runs),
        };
        let seq = XraySequence::new(Box::new(source), 8);
        for i in 0..10 {
            assert_eq!(seq.frame(i).unwrap().data[0], i as f32);
        }
        // Runs of 4 (half of 8): frames 0-3, 4-7, 8-9; the last evicted frames 0 and 1.
        let count = || runs.load(std::sync::atomic::Ordering::Relaxed);
        assert_eq!((count(), seq.cached_frames()), (3, 8));
        assert_eq!(seq.frame(3).unwrap().data[0], 3.0);
        assert_eq!(seq.frame(9).unwrap().data[0], 9.0);
        assert_eq!(count(), 3);
        assert_eq!(seq.frame(0).unwrap().data[0], 0.0);
        assert_eq!(count(), 4);
    }
}
