//! A test generator of Phantom `.cine` files, written field by field after Vision Research's
//! "Cine File Format" description (the layout `src/io/cine.rs` documents): the 44-byte
//! CINEFILEHEADER, a 40-byte BITMAPINFOHEADER, a SETUP block of the 5692 bytes FFmpeg's cine
//! demuxer requires (zero but for the fields set), the table of image offsets, then each
//! image's annotation block (size, 8 bytes of annotation, image size) and its pixels.

#![allow(dead_code)] // each test binary uses part of it

use std::path::Path;

/// What the generated file says about itself.
#[derive(Debug, Clone)]
pub struct CineSpec {
    pub width: u32,
    pub height: u32,
    /// `biBitCount`: 8 or 16 for grey (24 or 48 for colour, to test refusals).
    pub bits: u16,
    /// SETUP's `RealBPP`.
    pub real_bpp: u32,
    /// CINEFILEHEADER's `Compression`: 0 grey, 1 JPEG, 2 raw Bayer.
    pub compression: u16,
    /// BITMAPINFOHEADER's `biCompression`: 0, or 256 / 1024 for packed 10 / 12-bit.
    pub bi_compression: u32,
    /// `FirstImageNo`.
    pub first_image: i32,
    /// SETUP's `FrameRate`.
    pub frame_rate: u32,
    /// SETUP's `bFlipV`: the rows stored top-down instead of bottom-up.
    pub flip_v: bool,
}

impl CineSpec {
    /// A 16-bit grey cine of `width x height` with 12 bits in use, at 1000 frames per second,
    /// first image -5, rows bottom-up.
    pub fn grey16(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            bits: 16,
            real_bpp: 12,
            compression: 0,
            bi_compression: 0,
            first_image: -5,
            frame_rate: 1000,
            flip_v: false,
        }
    }
}

const HEADER: usize = 44;
const BITMAP: usize = 40;
const SETUP: usize = 0x163C;
const ANNOTATION: u32 = 16;

/// The bytes of a cine holding `frames` (each row-major from the top row, `width * height`
/// values, stored as `bits / 8` little-endian bytes per pixel).
pub fn cine_bytes(spec: &CineSpec, frames: &[Vec<u16>]) -> Vec<u8> {
    let bytes_per_pixel = usize::from(spec.bits / 8);
    let (w, h) = (spec.width as usize, spec.height as usize);
    let image_bytes = w * h * bytes_per_pixel;
    let off_bitmap = HEADER;
    let off_setup = off_bitmap + BITMAP;
    let off_offsets = off_setup + SETUP;
    let first_image_at = off_offsets + 8 * frames.len();

    let mut out = Vec::new();
    // CINEFILEHEADER
    out.extend(b"CI");
    out.extend((HEADER as u16).to_le_bytes());
    out.extend(spec.compression.to_le_bytes());
    out.extend(1u16.to_le_bytes()); // Version
    out.extend(spec.first_image.to_le_bytes()); // FirstMovieImage
    out.extend((frames.len() as u32).to_le_bytes()); // TotalImageCount
    out.extend(spec.first_image.to_le_bytes()); // FirstImageNo
    out.extend((frames.len() as u32).to_le_bytes()); // ImageCount
    out.extend((off_bitmap as u32).to_le_bytes());
    out.extend((off_setup as u32).to_le_bytes());
    out.extend((off_offsets as u32).to_le_bytes());
    out.extend([0u8; 8]); // TriggerTime
    assert_eq!(out.len(), HEADER);
    // BITMAPINFOHEADER
    out.extend((BITMAP as u32).to_le_bytes());
    out.extend((spec.width as i32).to_le_bytes());
    out.extend((spec.height as i32).to_le_bytes());
    out.extend(1u16.to_le_bytes()); // biPlanes
    out.extend(spec.bits.to_le_bytes());
    out.extend(spec.bi_compression.to_le_bytes());
    out.extend((image_bytes as u32).to_le_bytes()); // biSizeImage
    out.extend([0u8; 12]); // pels per metre, colours used
    out.extend((1u32 << spec.real_bpp.min(31)).to_le_bytes()); // biClrImportant: MaxPix + 1
    assert_eq!(out.len(), off_setup);
    // SETUP
    let mut setup = vec![0u8; SETUP];
    setup[140..142].copy_from_slice(b"ST");
    setup[142..144].copy_from_slice(&(SETUP as u16).to_le_bytes());
    setup[760..764].copy_from_slice(&u32::from(spec.flip_v).to_le_bytes());
    setup[768..772].copy_from_slice(&spec.frame_rate.to_le_bytes());
    setup[896..900].copy_from_slice(&spec.real_bpp.to_le_bytes());
    out.extend(setup);
    // Image offsets
    let stride = ANNOTATION as usize + image_bytes;
    for k in 0..frames.len() {
        out.extend(((first_image_at + k * stride) as u64).to_le_bytes());
    }
    // Images: annotation block, then the rows (bottom-up unless flipped)
    for frame in frames {
        assert_eq!(frame.len(), w * h);
        out.extend(ANNOTATION.to_le_bytes());
        out.extend([0xA5u8; ANNOTATION as usize - 8]);
        out.extend((image_bytes as u32).to_le_bytes());
        let rows: Vec<&[u16]> = if spec.flip_v {
            frame.chunks(w).collect()
        } else {
            frame.chunks(w).rev().collect()
        };
        for &v in rows.into_iter().flatten() {
            if bytes_per_pixel == 1 {
                out.push(v as u8);
            } else {
                out.extend(v.to_le_bytes());
            }
        }
    }
    out
}

/// Writes [`cine_bytes`] to `path`.
pub fn write_cine(path: &Path, spec: &CineSpec, frames: &[Vec<u16>]) {
    std::fs::write(path, cine_bytes(spec, frames)).expect("write the test cine");
}
