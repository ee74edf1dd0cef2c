//! X-ray frames from a Vision Research Phantom `.cine` file (high-speed cameras), read
//! directly: uncompressed greyscale at 8 or 16 bits per pixel. JPEG cines, raw (Bayer
//! colour) cines, colour (24/48-bit) images and packed 10/12-bit pixels are refused with an
//! error naming the file and what it holds.
//!
//! The fields read, after Vision Research's "Cine File Format" description (all
//! little-endian, offsets in bytes; the layout FFmpeg's cine demuxer reads too):
//!
//! - CINEFILEHEADER at 0: `Type` u16 at 0 (`"CI"`), `Headersize` u16 at 2 (>= 44),
//!   `Compression` u16 at 4 (0 grey or colour, 1 JPEG, 2 raw Bayer), `Version` u16 at 6 (1),
//!   `FirstImageNo` i32 at 16 (the first image saved, numbered from the trigger),
//!   `ImageCount` u32 at 20, `OffImageHeader` u32 at 24, `OffSetup` u32 at 28,
//!   `OffImageOffsets` u32 at 32.
//! - BITMAPINFOHEADER at `OffImageHeader`: `biWidth` i32 at 4, `biHeight` i32 at 8,
//!   `biBitCount` u16 at 14 (8, 16; 24 and 48 are colour), `biCompression` u32 at 16 (0
//!   uncompressed; 256 and 1024 are packed 10- and 12-bit).
//! - SETUP at `OffSetup`: `Mark` u16 at 140 (`"ST"`), `Length` u16 at 142, `bFlipV` bool32 at
//!   760, `FrameRate` u32 at 768 (frames per second), `RealBPP` u32 at 896 (bits in use of a
//!   16-bit pixel: `max_value` is `2^RealBPP - 1`, 65535 when RealBPP is not 9 to 16).
//! - The image offsets table at `OffImageOffsets`: `ImageCount` u64 file offsets, one per
//!   image, each pointing at the image's annotation block: `AnnotationSize` u32 at 0 (the
//!   whole block, >= 8) and `ImageSize` u32 in the block's last 4 bytes; the pixels follow the
//!   block, `biWidth * biHeight` samples row by row without padding, 16-bit ones
//!   little-endian, the rows bottom-up (as in a Windows DIB) unless `bFlipV` is set.
//!
//! Numbering: frame `k` of the view is image `FirstImageNo + k`, which [`FrameSource::describe`]
//! names; the frame rate is SETUP's `FrameRate`. Each frame is read on its own with one seek.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::error::LoadError;
use crate::model::{FrameSource, XrayFrame};

/// Whether `path` ends in `.cine` (any case).
pub fn is_cine_name(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("cine"))
}

/// The end of the SETUP fields read (RealBPP's last byte).
const SETUP_READ: usize = 900;

/// A `.cine` file as a [`FrameSource`].
#[derive(Debug, Clone)]
pub struct CineFrames {
    path: PathBuf,
    size: (u32, u32),
    first_image: i32,
    /// File offset of each image's annotation block.
    offsets: Vec<u64>,
    /// Bytes per pixel: 1 or 2.
    bytes: usize,
    max_value: f32,
    bottom_up: bool,
    rate: Option<f64>,
}

impl CineFrames {
    /// Reads the headers and the image offsets table of `path` (no pixels) and checks them
    /// against each other and the file's length. Errors name the file and the problem.
    pub fn open(path: &Path) -> Result<Self, LoadError> {
        let mut file = File::open(path).map_err(|e| LoadError::read(path, e))?;
        let file_len = file.metadata().map_err(|e| LoadError::read(path, e))?.len();
        let bad = |what: String| LoadError::format(path, what);
        let header = read_at(&mut file, path, 0, 44, "the cine file header")?;
        if &header[0..2] != b"CI" {
            return Err(bad(
                "not a Phantom cine file (no \"CI\" at its start)".into()
            ));
        }
        if u16_at(&header, 2) < 44 {
            return Err(bad(format!(
                "cine header size {} (< 44)",
                u16_at(&header, 2)
            )));
        }
        match u16_at(&header, 4) {
            0 => {}
            1 => {
                return Err(bad(
                    "a JPEG-compressed cine: only uncompressed cines are read".into(),
                ));
            }
            2 => {
                return Err(bad(
                    "a raw colour (Bayer) cine: only greyscale cines are read; save it from \
                     the Phantom software as greyscale"
                        .into(),
                ));
            }
            c => return Err(bad(format!("unknown cine compression {c}"))),
        }
        if u16_at(&header, 6) != 1 {
            return Err(bad(format!(
                "cine version {} (only 1 is read)",
                u16_at(&header, 6)
            )));
        }
        let first_image = i32::from_le_bytes([header[16], header[17], header[18], header[19]]);
        let count = u32_at(&header, 20) as usize;
        let (off_image_header, off_setup, off_offsets) = (
            u32_at(&header, 24),
            u32_at(&header, 28),
            u32_at(&header, 32),
        );
        if count == 0 {
            return Err(bad("the cine holds no images (ImageCount 0)".into()));
        }

        let bitmap = read_at(
            &mut file,
            path,
            off_image_header.into(),
            40,
            "the BITMAPINFOHEADER",
        )?;
        let width = i32::from_le_bytes([bitmap[4], bitmap[5], bitmap[6], bitmap[7]]);
        let height = i32::from_le_bytes([bitmap[8], bitmap[9], bitmap[10], bitmap[11]]);
        let bits = u16_at(&bitmap, 14);
        let bytes = match bits {
            8 => 1,
            16 => 2,
            24 | 48 => {
                return Err(bad(format!(
                    "colour images ({bits} bits per pixel): only greyscale cines are read"
                )));
            }
            b => {
                return Err(bad(format!(
                    "unsupported {b} bits per pixel (8 or 16 are read)"
                )));
            }
        };
        match u32_at(&bitmap, 16) {
            0 => {}
            256 => {
                return Err(bad(
                    "packed 10-bit pixels: only 8- and 16-bit cines are read".into(),
                ));
            }
            1024 => {
                return Err(bad(
                    "packed 12-bit pixels: only 8- and 16-bit cines are read".into(),
                ));
            }
            c => return Err(bad(format!("unsupported bitmap compression {c}"))),
        }
        let (Ok(w), Ok(h)) = (u32::try_from(width), u32::try_from(height)) else {
            return Err(bad(format!("image size {width} x {height}")));
        };
        let frame_bytes = u64::from(w) * u64::from(h) * bytes as u64;
        if w == 0 || h == 0 || frame_bytes.saturating_mul(count as u64) > file_len {
            return Err(bad(format!(
                "{count} images of {w} x {h} at {bits} bits cannot fit in its {file_len} bytes"
            )));
        }

        let setup = read_at(
            &mut file,
            path,
            off_setup.into(),
            SETUP_READ,
            "the SETUP block",
        )?;
        if &setup[140..142] != b"ST" || usize::from(u16_at(&setup, 142)) < SETUP_READ {
            return Err(bad(format!(
                "no SETUP block of at least {SETUP_READ} bytes at offset {off_setup}"
            )));
        }
        let bottom_up = u32_at(&setup, 760) == 0;
        let rate = Some(f64::from(u32_at(&setup, 768))).filter(|r| *r > 0.0);
        let real_bpp = u32_at(&setup, 896);
        let max_value = match (bytes, real_bpp) {
            (1, _) => 255.0,
            (_, b @ 9..=16) => ((1u32 << b) - 1) as f32,
            _ => 65535.0,
        };

        let table_len = count as u64 * 8;
        if u64::from(off_offsets) + table_len > file_len {
            return Err(bad(format!(
                "the offsets table of {count} images at {off_offsets} runs past the end"
            )));
        }
        let table = read_at(
            &mut file,
            path,
            off_offsets.into(),
            table_len as usize,
            "the image offsets",
        )?;
        let offsets = table
            .chunks_exact(8)
            .map(|b| u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .collect();
        Ok(Self {
            path: path.to_path_buf(),
            size: (w, h),
            first_image,
            offsets,
            bytes,
            max_value,
            bottom_up,
            rate,
        })
    }
}

impl FrameSource for CineFrames {
    fn len(&self) -> usize {
        self.offsets.len()
    }
    fn size(&self) -> (u32, u32) {
        self.size
    }
    /// Reads image `index`: its annotation block, then its pixels; errors name the file and
    /// the image.
    fn load(&self, index: usize) -> Result<XrayFrame, LoadError> {
        let offset = *self.offsets.get(index).ok_or_else(|| {
            LoadError::format(
                &self.path,
                format!(
                    "frame {index} requested but the cine has {} images",
                    self.len()
                ),
            )
        })?;
        let bad = |what: String| LoadError::format(self.describe(index), what);
        let mut file = File::open(&self.path).map_err(|e| LoadError::read(&self.path, e))?;
        let what = "an image's annotation";
        let annotation = u32_at(&read_at(&mut file, &self.path, offset, 4, what)?, 0);
        if annotation < 8 {
            return Err(bad(format!("annotation size {annotation} (< 8)")));
        }
        let pixels_at = offset.saturating_add(u64::from(annotation));
        let image_size = u32_at(&read_at(&mut file, &self.path, pixels_at - 4, 4, what)?, 0);
        let (w, h) = (self.size.0 as usize, self.size.1 as usize);
        let need = w * h * self.bytes;
        if (image_size as usize) < need {
            return Err(bad(format!(
                "image size {image_size} bytes, but {w} x {h} pixels of {} bytes need {need}",
                self.bytes
            )));
        }
        let raw = read_at(&mut file, &self.path, pixels_at, need, "an image's pixels")?;
        let samples: Vec<f32> = match self.bytes {
            1 => raw.iter().map(|&v| f32::from(v)).collect(),
            _ => raw
                .chunks_exact(2)
                .map(|b| f32::from(u16::from_le_bytes([b[0], b[1]])))
                .collect(),
        };
        let data = if self.bottom_up {
            samples.chunks_exact(w).rev().flatten().copied().collect()
        } else {
            samples
        };
        Ok(XrayFrame {
            width: self.size.0,
            height: self.size.1,
            max_value: self.max_value,
            data,
        })
    }
    fn describe(&self, index: usize) -> String {
        format!(
            "{} (frame {}, image {})",
            self.path.display(),
            index + 1,
            i64::from(self.first_image) + index as i64
        )
    }
    fn frame_rate_hz(&self) -> Option<f64> {
        self.rate
    }
}

/// `len` bytes of `file` at `offset`; a short file is an error naming `what` was cut off.
fn read_at(
    file: &mut File,
    path: &Path,
    offset: u64,
    len: usize,
    what: &str,
) -> Result<Vec<u8>, LoadError> {
    let mut bytes = vec![0; len];
    file.seek(SeekFrom::Start(offset))
        .and_then(|_| file.read_exact(&mut bytes))
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => LoadError::format(
                path,
                format!("{what} at offset {offset} runs past the end of the file (truncated?)"),
            ),
            _ => LoadError::read(path, e),
        })?;
    Ok(bytes)
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
