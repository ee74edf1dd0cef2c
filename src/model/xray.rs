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

/// Where the frames of a view come from: a folder of image files, a multi-frame DICOM, or
/// frames made in memory. Implementations decode one frame per call and hold no pixels.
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
    /// A human-readable name of frame `index` (its file, or file and frame number).
    fn describe(&self, index: usize) -> String;
    /// The number each frame carries in its file name, in frame order, when the frames are a
    /// numbered sequence (every name holds a number, rising from frame to frame); `None`
    /// otherwise, and for sources without file names.
    fn frame_numbers(&self) -> Option<Vec<u64>> {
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
        let frame = self.source.load(index)?;
        let (w, h) = self.size();
        if (frame.width, frame.height) != (w, h) {
            return Err(LoadError::format(
                self.describe(index),
                format!(
                    "frame is {}x{} but the sequence's frames are {w}x{h}",
                    frame.width, frame.height
                ),
            ));
        }
        let frame = Arc::new(frame);
        if let Ok(mut cache) = self.cache.lock() {
            cache.put(index, Arc::clone(&frame));
        }
        Ok(frame)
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
}
