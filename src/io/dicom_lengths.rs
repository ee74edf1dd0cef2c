//! A check of a DICOM Part 10 file before dicom-object parses it: every element's declared
//! value length must fit in what is left of the file (and, for binary numbers, be a whole
//! number of values). dicom-object allocates and zero-fills
//! each value's declared length before reading it, so one corrupt length field (up to 4 GiB)
//! would otherwise commit gigabytes of memory for a file of a few kB.
//!
//! The walk reads element headers only (seeking over values): the file meta group in
//! explicit VR little endian, then the data set in its transfer syntax (explicit or implicit
//! VR little endian, explicit VR big endian). Sequences and items are stepped into, so their
//! elements are checked too; encapsulated pixel fragments are skipped like values. It stops,
//! leaving the rest to the parser, where it cannot follow the encoding: a deflated data set,
//! an undefined length outside a sequence or pixel data (an undefined-length UN, which holds
//! implicit VR elements, included), a file without the `DICM` marker.
//! In implicit VR a sequence of defined length is skipped as one value (its VR is unknown).

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use crate::error::LoadError;

/// Value length meaning "undefined, ended by a delimiter".
const UNDEFINED: u32 = u32::MAX;

/// VRs whose explicit header has a 16-bit length (PS3.5 7.1.2); every other VR, unknown
/// ones included (as dicom-parser reads them), has two reserved bytes and a 32-bit length.
const SHORT_VRS: [&[u8; 2]; 21] = [
    b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FL", b"FD", b"IS", b"LO", b"LT", b"PN",
    b"SH", b"SL", b"SS", b"ST", b"TM", b"UI", b"UL", b"US",
];

/// How the element headers being walked are encoded.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Encoding {
    explicit_vr: bool,
    big_endian: bool,
}

/// One element header as read.
struct Header {
    group: u16,
    element: u16,
    vr: [u8; 2],
    length: u32,
    /// Bytes of the header itself.
    size: u64,
}

/// Errors, naming `path`, when an element declares more value bytes than the file has left.
pub(crate) fn check_value_lengths(path: &Path) -> Result<(), LoadError> {
    let file = File::open(path).map_err(|e| LoadError::read(path, e))?;
    let file_len = file.metadata().map_err(|e| LoadError::read(path, e))?.len();
    let mut reader = BufReader::new(file);
    let mut head = Vec::with_capacity(132);
    (&mut reader)
        .take(132)
        .read_to_end(&mut head)
        .map_err(|e| LoadError::read(path, e))?;
    let start = if head.get(128..132) == Some(b"DICM") {
        132
    } else if head.starts_with(b"DICM") {
        4
    } else {
        return Ok(());
    };
    Walk {
        path,
        reader,
        file_len,
        pos: start,
    }
    .run()
}

/// The state of one walk over a file.
struct Walk<'a> {
    path: &'a Path,
    reader: BufReader<File>,
    file_len: u64,
    /// Offset of the next element header.
    pos: u64,
}

impl Walk<'_> {
    /// Walks the meta group, then the data set.
    fn run(mut self) -> Result<(), LoadError> {
        let meta = Encoding {
            explicit_vr: true,
            big_endian: false,
        };
        let mut syntax = String::new();
        while let Some(h) = self.header(meta)? {
            if h.group != 0x0002 {
                break;
            }
            if (h.group, h.element) == (0x0002, 0x0010) && h.length <= 64 {
                syntax = self.value_text(h.length)?;
            }
            self.skip_value(&h)?;
        }
        let Some(encoding) = data_set_encoding(&syntax) else {
            return Ok(());
        };
        self.data_set(encoding)
    }

    /// Walks the data set's elements from `pos` to the end of the file.
    fn data_set(&mut self, encoding: Encoding) -> Result<(), LoadError> {
        let mut in_pixel_fragments = false;
        while let Some(h) = self.header(encoding)? {
            let tag = (h.group, h.element);
            match tag {
                // Item: step into its elements, or skip a pixel fragment.
                (0xFFFE, 0xE000) if in_pixel_fragments && h.length != UNDEFINED => {
                    self.skip_value(&h)?;
                }
                (0xFFFE, 0xE0DD) => {
                    in_pixel_fragments = false;
                    self.pos += h.size;
                }
                (0xFFFE, _) => self.pos += h.size,
                _ if h.length == UNDEFINED => {
                    // An undefined-length UN holds implicit VR elements: not followed.
                    let sequence = h.vr == *b"SQ" || !encoding.explicit_vr;
                    if tag == (0x7FE0, 0x0010) {
                        in_pixel_fragments = true;
                    } else if !sequence {
                        return Ok(());
                    }
                    self.pos += h.size;
                }
                _ if h.vr == *b"SQ" => self.pos += h.size,
                _ => self.skip_value(&h)?,
            }
        }
        Ok(())
    }

    /// The element header at `pos`, or `None` at the end of the file (or a partial header,
    /// left to the parser).
    fn header(&mut self, encoding: Encoding) -> Result<Option<Header>, LoadError> {
        let mut b = [0u8; 12];
        let have = self.file_len.saturating_sub(self.pos).min(12) as usize;
        if have < 8 {
            return Ok(None);
        }
        self.reader
            .seek(SeekFrom::Start(self.pos))
            .and_then(|_| self.reader.read_exact(&mut b[..have]))
            .map_err(|e| LoadError::read(self.path, e))?;
        let u16_at = |o: usize| {
            let v = [b[o], b[o + 1]];
            if encoding.big_endian {
                u16::from_be_bytes(v)
            } else {
                u16::from_le_bytes(v)
            }
        };
        let u32_at = |o: usize| {
            let v = [b[o], b[o + 1], b[o + 2], b[o + 3]];
            if encoding.big_endian {
                u32::from_be_bytes(v)
            } else {
                u32::from_le_bytes(v)
            }
        };
        let (group, element) = (u16_at(0), u16_at(2));
        let has_vr = group != 0xFFFE && encoding.explicit_vr;
        let vr = if has_vr { [b[4], b[5]] } else { *b"  " };
        let (length, size) = if !has_vr {
            (u32_at(4), 8)
        } else if SHORT_VRS.contains(&&vr) {
            (u32::from(u16_at(6)), 8)
        } else if have < 12 {
            return Ok(None);
        } else {
            (u32_at(8), 12)
        };
        Ok(Some(Header {
            group,
            element,
            vr,
            length,
            size,
        }))
    }

    /// Moves past the value of `h`, which must fit in the file.
    fn skip_value(&mut self, h: &Header) -> Result<(), LoadError> {
        let left = self.file_len.saturating_sub(self.pos + h.size);
        let unit = value_size(h.vr);
        if !h.length.is_multiple_of(unit) {
            return Err(LoadError::format(
                self.path,
                format!(
                    "corrupt DICOM file: element ({:04X},{:04X}) at byte {} has {} value bytes, \
                     not a whole number of {unit}-byte values",
                    h.group, h.element, self.pos, h.length
                ),
            ));
        }
        if h.length == UNDEFINED || u64::from(h.length) > left {
            return Err(LoadError::format(
                self.path,
                format!(
                    "corrupt DICOM file: element ({:04X},{:04X}) at byte {} declares {} value \
                     bytes, but only {left} follow",
                    h.group, h.element, self.pos, h.length
                ),
            ));
        }
        self.pos += h.size + u64::from(h.length);
        Ok(())
    }

    /// The text of the `length`-byte value after the header at `pos` (12 or 8 bytes: the meta
    /// group's short VRs have 8-byte headers).
    fn value_text(&mut self, length: u32) -> Result<String, LoadError> {
        let mut value = vec![0u8; length as usize];
        self.reader
            .seek(SeekFrom::Start(self.pos + 8))
            .and_then(|_| self.reader.read_exact(&mut value))
            .map_err(|e| LoadError::read(self.path, e))?;
        Ok(String::from_utf8_lossy(&value)
            .trim_end_matches(['\0', ' '])
            .to_string())
    }
}

/// Bytes per value of the binary numeric VRs (1 for the others, and where the VR is not
/// known): dicom-parser reads whole values only, so a length that is not a multiple of this
/// leaves its stream out of step with the file, reading later lengths from the wrong bytes.
fn value_size(vr: [u8; 2]) -> u32 {
    match &vr {
        b"US" | b"SS" | b"OW" => 2,
        b"UL" | b"SL" | b"FL" | b"AT" | b"OF" | b"OL" => 4,
        b"FD" | b"OD" | b"SV" | b"UV" | b"OV" => 8,
        _ => 1,
    }
}

/// The encoding of the data set of transfer syntax `uid`; `None` where the walk cannot
/// follow it (deflated data sets).
fn data_set_encoding(uid: &str) -> Option<Encoding> {
    match uid {
        "1.2.840.10008.1.2.1.99" => None,
        "1.2.840.10008.1.2" => Some(Encoding {
            explicit_vr: false,
            big_endian: false,
        }),
        "1.2.840.10008.1.2.2" => Some(Encoding {
            explicit_vr: true,
            big_endian: true,
        }),
        _ => Some(Encoding {
            explicit_vr: true,
            big_endian: false,
        }),
    }
}

#[cfg(test)]
mod tests {
    use dicom_core::value::DataSetSequence;
    use dicom_core::{DataElement, PrimitiveValue, VR};
    use dicom_dictionary_std::{tags, uids};
    use dicom_object::{FileMetaTableBuilder, InMemDicomObject};

    use super::*;

    /// A small data set with a sequence of one item (holding a string), Rows and 6 pixel
    /// bytes.
    fn object() -> InMemDicomObject {
        let mut item = InMemDicomObject::new_empty();
        item.put_str(tags::CODE_VALUE, VR::SH, "T-D1213");
        let mut obj = InMemDicomObject::new_empty();
        obj.put_str(tags::SOP_CLASS_UID, VR::UI, uids::CT_IMAGE_STORAGE);
        obj.put_str(tags::SOP_INSTANCE_UID, VR::UI, "2.25.5");
        obj.put_element(DataElement::new(
            tags::ANATOMIC_REGION_SEQUENCE,
            VR::SQ,
            DataSetSequence::from(vec![item]),
        ));
        obj.put_str(tags::MODALITY, VR::CS, "CT");
        obj.put_element(DataElement::new(
            tags::ROWS,
            VR::US,
            PrimitiveValue::from(2u16),
        ));
        obj.put_element(DataElement::new(
            tags::PIXEL_DATA,
            VR::OB,
            PrimitiveValue::from(vec![1u8, 2, 3, 4, 5, 6]),
        ));
        obj
    }

    /// Writes [`object`] in transfer syntax `ts`; the file's bytes.
    fn write(path: &Path, ts: &str) -> Vec<u8> {
        let meta = FileMetaTableBuilder::new()
            .media_storage_sop_class_uid(uids::CT_IMAGE_STORAGE)
            .media_storage_sop_instance_uid("2.25.5")
            .transfer_syntax(ts);
        object()
            .with_meta(meta)
            .unwrap()
            .write_to_file(path)
            .unwrap();
        std::fs::read(path).unwrap()
    }

    /// The offset of the first occurrence of `needle` in `bytes`.
    fn find(bytes: &[u8], needle: &[u8]) -> usize {
        bytes
            .windows(needle.len())
            .position(|w| w == needle)
            .unwrap()
    }

    #[test]
    fn valid_files_pass_in_both_little_endian_syntaxes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.dcm");
        for ts in [
            uids::EXPLICIT_VR_LITTLE_ENDIAN,
            uids::IMPLICIT_VR_LITTLE_ENDIAN,
        ] {
            write(&path, ts);
            check_value_lengths(&path).unwrap();
        }
        // Not a Part 10 file: left to the parser.
        std::fs::write(&path, b"not dicom").unwrap();
        check_value_lengths(&path).unwrap();
    }

    #[test]
    fn a_length_beyond_the_end_of_the_file_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.dcm");
        // Explicit VR: Modality (0008,0060) "CS", 16-bit length; the code value inside the
        // sequence item (0008,0100) "SH"; implicit VR: the pixel data's 32-bit length.
        let cases: [(&str, &[u8], usize, &[u8]); 3] = [
            (
                uids::EXPLICIT_VR_LITTLE_ENDIAN,
                b"\x08\x00\x60\x00CS",
                6,
                &[0xf0, 0xff],
            ),
            (
                uids::EXPLICIT_VR_LITTLE_ENDIAN,
                b"\x08\x00\x00\x01SH",
                6,
                &[0xf0, 0xff],
            ),
            (
                uids::IMPLICIT_VR_LITTLE_ENDIAN,
                b"\xe0\x7f\x10\x00",
                4,
                &[0, 0, 0, 0x7f],
            ),
        ];
        for (ts, tag, offset, length) in cases {
            let mut bytes = write(&path, ts);
            let at = find(&bytes, tag) + offset;
            bytes[at..at + length.len()].copy_from_slice(length);
            std::fs::write(&path, &bytes).unwrap();
            let err = check_value_lengths(&path).unwrap_err();
            let LoadError::Format {
                path: named,
                reason,
            } = &err
            else {
                panic!("{err:?}");
            };
            assert_eq!(named, &path);
            assert!(reason.contains("declares"), "{reason}");
        }
    }

    #[test]
    fn a_partial_binary_value_is_an_error() {
        // Rows (0028,0010) "US" with 3 value bytes: dicom-parser would read one value and go
        // on one byte out of step with the file.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.dcm");
        let mut bytes = write(&path, uids::EXPLICIT_VR_LITTLE_ENDIAN);
        let at = find(&bytes, b"\x28\x00\x10\x00US") + 6;
        bytes[at..at + 2].copy_from_slice(&3u16.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let reason = check_value_lengths(&path).unwrap_err().to_string();
        assert!(
            reason.contains("ct.dcm") && reason.contains("2-byte values"),
            "{reason}"
        );
    }
}
