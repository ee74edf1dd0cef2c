//! X-ray frames from one multi-frame DICOM file (XA / RF / secondary capture), decoded one
//! frame at a time with dicom-pixeldata.
//!
//! Conventions: values stay in the stored scale, `0..=2^BitsStored - 1` (`max_value`), with
//! the bits above `HighBit` (old overlay bits) masked off and no Modality LUT applied;
//! MONOCHROME1 frames are inverted (`max - v`) so that, as for MONOCHROME2 and the image
//! files, a high value means bright (bone dark). Only greyscale, unsigned, 8- or 16-bit
//! allocated pixels are accepted; colour and signed data are refused with an error.
//!
//! Cost: [`DicomFrames`] holds no pixels. For the usual native (uncompressed, little-endian)
//! files whose PixelData ends the file, [`FrameSource::load`] reads just that frame's bytes
//! from their place in the file (measured: 4.6 ms for a 1024² 16-bit frame of a 100-frame
//! file, against 420 ms for parsing the whole 200 MB file). Otherwise (compressed transfer syntaxes, elements after the
//! pixels) it parses the whole file again, as dicom-object reads whole files, and
//! dicom-pixeldata decodes only the requested frame; [`crate::model::XraySequence`]'s cache
//! keeps the frames in use.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use dicom_dictionary_std::{tags, uids};
use dicom_object::{DefaultDicomObject, OpenFileOptions};
use dicom_pixeldata::{
    DecodedPixelData, PhotometricInterpretation, PixelDecoder, PixelRepresentation,
};

use super::dicom_lengths::check_value_lengths;
use crate::error::LoadError;
use crate::model::{FrameSource, XrayFrame};

/// A multi-frame DICOM file as a [`FrameSource`].
#[derive(Debug, Clone)]
pub struct DicomFrames {
    path: PathBuf,
    frames: usize,
    size: (u32, u32),
    layout: Layout,
    /// Byte offset of frame 0 in the file when the pixels can be read in place.
    native_offset: Option<u64>,
}

impl DicomFrames {
    /// Reads `path` and checks it: NumberOfFrames (1 when absent), Rows, Columns, bits,
    /// PhotometricInterpretation (MONOCHROME1/2), and for native (uncompressed) transfer
    /// syntaxes that PixelData holds exactly all frames. The first frame is decoded as a
    /// test; no pixels are kept. Errors name the file and the problem.
    pub fn open(path: &Path) -> Result<Self, LoadError> {
        let obj = read_object(path)?;
        let frames = match obj.element_opt(tags::NUMBER_OF_FRAMES) {
            Ok(Some(e)) => e
                .to_int::<u32>()
                .map_err(|e| LoadError::format(path, format!("unreadable NumberOfFrames: {e}")))?,
            _ => 1,
        };
        if frames == 0 {
            return Err(LoadError::format(path, "NumberOfFrames is 0"));
        }
        let first = decode(&obj, path, 0)?;
        let layout = Layout::of(&first, path)?;
        let size = (first.columns(), first.rows());
        let pixel_data = obj
            .element(tags::PIXEL_DATA)
            .map_err(|e| LoadError::format(path, format!("no PixelData: {e}")))?;
        // Encapsulated (compressed) pixel data has no fixed length to check; its codec
        // reports broken frames when they are decoded.
        let mut native_offset = None;
        if let Some(native) = pixel_data.value().primitive() {
            let need = frames as u64 * layout.frame_bytes(size) as u64;
            let have = native.calculate_byte_len() as u64;
            // DICOM pads odd-length values with one byte.
            if have != need + need % 2 {
                return Err(LoadError::format(
                    path,
                    format!(
                        "PixelData holds {have} bytes but {frames} frames of {}x{} at {} \
                         bits allocated need {need}",
                        size.0,
                        size.1,
                        8 * layout.bytes_per_sample
                    ),
                ));
            }
            native_offset = locate_native_pixels(&obj, path, have)?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            frames: frames as usize,
            size,
            layout,
            native_offset,
        })
    }
}

impl FrameSource for DicomFrames {
    fn len(&self) -> usize {
        self.frames
    }
    fn size(&self) -> (u32, u32) {
        self.size
    }
    /// Reads and decodes frame `index` only (0-based); an index out of range is an error.
    fn load(&self, index: usize) -> Result<XrayFrame, LoadError> {
        let frame = u32::try_from(index)
            .ok()
            .filter(|_| index < self.frames)
            .ok_or_else(|| {
                LoadError::format(
                    &self.path,
                    format!(
                        "frame {index} requested but the file has {} frames",
                        self.frames
                    ),
                )
            })?;
        let frame_bytes = self.layout.frame_bytes(self.size);
        let read = |e| LoadError::read(&self.path, e);
        match self.native_offset {
            Some(offset) => {
                let mut bytes = vec![0u8; frame_bytes];
                let mut file = File::open(&self.path).map_err(read)?;
                file.seek(SeekFrom::Start(offset + (index * frame_bytes) as u64))
                    .map_err(read)?;
                file.read_exact(&mut bytes).map_err(read)?;
                // Native transfer syntaxes we read in place are little endian.
                Ok(self.layout.frame(&bytes, self.size, u16::from_le_bytes))
            }
            None => {
                let obj = read_object(&self.path)?;
                let decoded = decode(&obj, &self.path, frame)?;
                let bytes = decoded
                    .frame_data(0)
                    .ok()
                    .filter(|b| b.len() == frame_bytes)
                    .ok_or_else(|| {
                        LoadError::format(
                            &self.path,
                            format!("frame {} decoded to the wrong number of bytes", index + 1),
                        )
                    })?;
                // dicom-pixeldata hands out samples in the machine's byte order.
                Ok(self.layout.frame(bytes, self.size, u16::from_ne_bytes))
            }
        }
    }
    fn describe(&self, index: usize) -> String {
        format!("{} (frame {})", self.path.display(), index + 1)
    }
}

/// How the stored samples of every frame of one file become [`XrayFrame`] values.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layout {
    /// 1 or 2 (BitsAllocated 8 or 16).
    bytes_per_sample: usize,
    /// HighBit + 1 - BitsStored: where the stored bits start.
    shift: u32,
    /// 2^BitsStored - 1.
    max: u32,
    /// MONOCHROME1: high stored values are dark.
    invert: bool,
}

impl Layout {
    /// Checks that `decoded` is a frame we can use and reads its layout.
    fn of(decoded: &DecodedPixelData<'_>, path: &Path) -> Result<Self, LoadError> {
        let unsupported = |what: String| Err(LoadError::format(path, what));
        if decoded.samples_per_pixel() != 1 {
            return unsupported(format!(
                "{} samples per pixel; only greyscale X-ray frames are read",
                decoded.samples_per_pixel()
            ));
        }
        let invert = match decoded.photometric_interpretation() {
            PhotometricInterpretation::Monochrome1 => true,
            PhotometricInterpretation::Monochrome2 => false,
            other => {
                return unsupported(format!(
                    "PhotometricInterpretation {other}; only MONOCHROME1/2 are read"
                ));
            }
        };
        if decoded.pixel_representation() != PixelRepresentation::Unsigned {
            return unsupported("signed pixel data; only unsigned X-ray frames are read".into());
        }
        let (allocated, stored, high) = (
            decoded.bits_allocated(),
            decoded.bits_stored(),
            decoded.high_bit(),
        );
        if !matches!(allocated, 8 | 16) || stored == 0 || high >= allocated || high + 1 < stored {
            return unsupported(format!(
                "BitsAllocated {allocated}, BitsStored {stored}, HighBit {high}; 8 or 16 bits \
                 allocated holding the stored bits below HighBit are read"
            ));
        }
        Ok(Self {
            bytes_per_sample: usize::from(allocated / 8),
            shift: u32::from(high + 1 - stored),
            max: (1u32 << stored) - 1,
            invert,
        })
    }

    /// Bytes of one frame of `(width, height)` pixels.
    fn frame_bytes(&self, (w, h): (u32, u32)) -> usize {
        w as usize * h as usize * self.bytes_per_sample
    }

    /// Converts one frame's raw samples (`frame_bytes` long; 16-bit samples in the order
    /// `read_u16` decodes) to the stored scale: the stored bits, inverted for MONOCHROME1.
    fn frame(&self, bytes: &[u8], (w, h): (u32, u32), read_u16: fn([u8; 2]) -> u16) -> XrayFrame {
        let value = |raw: u32| {
            let v = (raw >> self.shift) & self.max;
            (if self.invert { self.max - v } else { v }) as f32
        };
        let data = if self.bytes_per_sample == 1 {
            bytes.iter().map(|&b| value(u32::from(b))).collect()
        } else {
            bytes
                .chunks_exact(2)
                .map(|p| value(u32::from(read_u16([p[0], p[1]]))))
                .collect()
        };
        XrayFrame {
            width: w,
            height: h,
            max_value: self.max as f32,
            data,
        }
    }
}

/// Parses the whole file (file meta and data set) once its value lengths are checked. A
/// missing file is a read error, anything else that fails a format error.
fn read_object(path: &Path) -> Result<DefaultDicomObject, LoadError> {
    check_value_lengths(path)?;
    OpenFileOptions::new()
        .open_file(path)
        .map_err(|e| LoadError::format(path, format!("not a readable DICOM file: {e}")))
}

/// Decodes frame `frame` (0-based) with dicom-pixeldata.
fn decode<'a>(
    obj: &'a DefaultDicomObject,
    path: &Path,
    frame: u32,
) -> Result<DecodedPixelData<'a>, LoadError> {
    obj.decode_pixel_data_frame(frame)
        .map_err(|e| LoadError::format(path, format!("cannot decode frame {}: {e}", frame + 1)))
}

/// Where the `len` bytes of native PixelData start in the file, when they can be read in
/// place: a little-endian transfer syntax, PixelData the last element, so its value ends the
/// file. The element header just before that spot is checked byte for byte, so a file
/// laid out otherwise falls back to full parsing (`None`) instead of giving wrong pixels.
fn locate_native_pixels(
    obj: &DefaultDicomObject,
    path: &Path,
    len: u64,
) -> Result<Option<u64>, LoadError> {
    let header_len: u64 = match obj.meta().transfer_syntax().trim_end_matches('\0') {
        uids::EXPLICIT_VR_LITTLE_ENDIAN => 12,
        uids::IMPLICIT_VR_LITTLE_ENDIAN => 8,
        _ => return Ok(None),
    };
    if obj.iter().last().map(|e| e.header().tag) != Some(tags::PIXEL_DATA) {
        return Ok(None);
    }
    let read = |e| LoadError::read(path, e);
    let mut file = File::open(path).map_err(read)?;
    let file_len = file.metadata().map_err(read)?.len();
    let Some(start) = file_len.checked_sub(len + header_len) else {
        return Ok(None);
    };
    let mut header = vec![0u8; header_len as usize];
    file.seek(SeekFrom::Start(start)).map_err(read)?;
    file.read_exact(&mut header).map_err(read)?;
    // Tag (7FE0,0010) little endian, then for explicit VR "OB"/"OW" and two reserved zero
    // bytes, then the 32-bit value length.
    let tag_ok = header[..4] == [0xE0, 0x7F, 0x10, 0x00];
    let vr_ok = header_len == 8 || matches!(&header[4..8], b"OW\0\0" | b"OB\0\0");
    let len_ok = header[header.len() - 4..] == (len as u32).to_le_bytes();
    Ok((tag_ok && vr_ok && len_ok).then_some(start + header_len))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dicom_core::{DataElement, PrimitiveValue, VR, dicom_value};
    use dicom_dictionary_std::uids;
    use dicom_object::{FileMetaTableBuilder, InMemDicomObject};

    const W: u32 = 16;
    const H: u32 = 12;

    /// Stored 12-bit value of pixel `i` of frame `k` (before any inversion).
    fn value(k: u32, i: u32) -> u16 {
        ((i * 37 + k * 500) % 4096) as u16
    }

    /// A 3-frame 16x12 XA data set, 16 bits allocated and 12 stored, with a garbage bit
    /// above HighBit in pixel 0 of every frame; only `keep_words` samples of PixelData are
    /// kept when given.
    fn xa_object(photometric: &str, keep_words: Option<usize>) -> InMemDicomObject {
        let mut words: Vec<u16> = (0..3)
            .flat_map(|k| (0..W * H).map(move |i| value(k, i) | if i == 0 { 0x8000 } else { 0 }))
            .collect();
        if let Some(n) = keep_words {
            words.truncate(n);
        }
        InMemDicomObject::from_element_iter([
            DataElement::new(
                tags::SOP_CLASS_UID,
                VR::UI,
                PrimitiveValue::from(uids::X_RAY_ANGIOGRAPHIC_IMAGE_STORAGE),
            ),
            DataElement::new(
                tags::SOP_INSTANCE_UID,
                VR::UI,
                PrimitiveValue::from("2.25.1234"),
            ),
            DataElement::new(tags::MODALITY, VR::CS, PrimitiveValue::from("XA")),
            DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, dicom_value!(U16, [1])),
            DataElement::new(
                tags::PHOTOMETRIC_INTERPRETATION,
                VR::CS,
                PrimitiveValue::from(photometric),
            ),
            DataElement::new(tags::NUMBER_OF_FRAMES, VR::IS, PrimitiveValue::from("3")),
            DataElement::new(tags::ROWS, VR::US, dicom_value!(U16, [H as u16])),
            DataElement::new(tags::COLUMNS, VR::US, dicom_value!(U16, [W as u16])),
            DataElement::new(tags::BITS_ALLOCATED, VR::US, dicom_value!(U16, [16])),
            DataElement::new(tags::BITS_STORED, VR::US, dicom_value!(U16, [12])),
            DataElement::new(tags::HIGH_BIT, VR::US, dicom_value!(U16, [11])),
            DataElement::new(tags::PIXEL_REPRESENTATION, VR::US, dicom_value!(U16, [0])),
            DataElement::new(tags::PIXEL_DATA, VR::OW, PrimitiveValue::U16(words.into())),
        ])
    }

    fn save(obj: InMemDicomObject, path: &Path, ts: &str) {
        obj.with_meta(FileMetaTableBuilder::new().transfer_syntax(ts))
            .unwrap()
            .write_to_file(path)
            .unwrap();
    }

    /// Writes [`xa_object`] as explicit VR little endian.
    fn write_xa(path: &Path, photometric: &str, keep_words: Option<usize>) {
        save(
            xa_object(photometric, keep_words),
            path,
            uids::EXPLICIT_VR_LITTLE_ENDIAN,
        );
    }

    fn expected(k: u32) -> Vec<f32> {
        (0..W * H).map(|i| f32::from(value(k, i))).collect()
    }

    #[test]
    fn in_place_and_parsed_reading_agree() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            ("explicit", uids::EXPLICIT_VR_LITTLE_ENDIAN, false),
            ("implicit", uids::IMPLICIT_VR_LITTLE_ENDIAN, false),
            ("padded", uids::EXPLICIT_VR_LITTLE_ENDIAN, true),
        ];
        for (name, ts, padding) in cases {
            let mut obj = xa_object("MONOCHROME2", None);
            if padding {
                // An element after PixelData: the pixels no longer end the file.
                obj.put(DataElement::new(
                    tags::DATA_SET_TRAILING_PADDING,
                    VR::OB,
                    dicom_value!(U8, [0, 0, 0, 0]),
                ));
            }
            let path = dir.path().join(format!("{name}.dcm"));
            save(obj, &path, ts);
            let src = DicomFrames::open(&path).unwrap();
            assert_eq!(src.native_offset.is_some(), !padding, "{name}");
            for k in [2, 0, 1] {
                assert_eq!(
                    src.load(k as usize).unwrap().data,
                    expected(k),
                    "{name} {k}"
                );
            }
        }
    }

    #[test]
    fn multi_frame_xa_decodes_each_frame_in_stored_scale() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.dcm");
        write_xa(&path, "MONOCHROME2", None);
        let src = DicomFrames::open(&path).unwrap();
        assert_eq!((src.len(), src.size()), (3, (W, H)));
        for k in [2, 0, 1] {
            let f = src.load(k as usize).unwrap();
            assert_eq!((f.width, f.height, f.max_value), (W, H, 4095.0));
            assert_eq!(f.data, expected(k), "frame {k}");
        }
        assert!(src.describe(2).ends_with("run.dcm (frame 3)"));
    }

    #[test]
    fn monochrome1_is_inverted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mono1.dcm");
        write_xa(&path, "MONOCHROME1", None);
        let f = DicomFrames::open(&path).unwrap().load(1).unwrap();
        let want: Vec<f32> = (0..W * H)
            .map(|i| 4095.0 - f32::from(value(1, i)))
            .collect();
        assert_eq!(f.data, want);
    }

    #[test]
    fn short_truncated_and_foreign_files_and_bad_indices_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        // Valid DICOM whose PixelData holds 2.5 of the 3 frames.
        let short = dir.path().join("short.dcm");
        write_xa(&short, "MONOCHROME2", Some((W * H) as usize * 5 / 2));
        let err = DicomFrames::open(&short).unwrap_err().to_string();
        assert!(
            err.contains("short.dcm") && err.contains("PixelData holds 960"),
            "{err}"
        );

        // A file cut in the middle of its pixel data.
        let full = dir.path().join("full.dcm");
        write_xa(&full, "MONOCHROME2", None);
        let bytes = std::fs::read(&full).unwrap();
        let cut = dir.path().join("cut.dcm");
        std::fs::write(&cut, &bytes[..bytes.len() - 500]).unwrap();
        let err = DicomFrames::open(&cut).unwrap_err().to_string();
        assert!(err.contains("cut.dcm"), "{err}");

        let text = dir.path().join("notes.dcm");
        std::fs::write(&text, "this is not DICOM at all").unwrap();
        let err = DicomFrames::open(&text).unwrap_err().to_string();
        assert!(err.contains("notes.dcm") && err.contains("DICOM"), "{err}");

        let err = DicomFrames::open(&dir.path().join("missing.dcm")).unwrap_err();
        assert!(matches!(err, LoadError::Read { .. }), "{err:?}");

        let src = DicomFrames::open(&full).unwrap();
        for bad in [3, usize::MAX] {
            let err = src.load(bad).unwrap_err().to_string();
            assert!(
                err.contains("full.dcm") && err.contains("3 frames"),
                "{err}"
            );
        }
    }
}
