//! Raw voxel data (one integer or float scalar per voxel, either byte order) converted to
//! f32 in bounded chunks, straight into the output: loading holds the f32 volume and one
//! [`CHUNK_BYTES`] buffer, never the raw bytes of the whole volume nor a decoded copy of them.
//! Shared by the NIfTI and MetaImage loaders.

use std::io::{ErrorKind, Read};
use std::path::Path;

use crate::error::LoadError;

/// Bytes read and converted at a time.
const CHUNK_BYTES: usize = 1 << 20;

/// A stored scalar type. 32- and 64-bit integers and doubles round to the nearest f32.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Scalar {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    U64,
    I64,
    F32,
    F64,
}

impl Scalar {
    /// Bytes per value.
    pub(crate) fn bytes(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 => 2,
            Self::U32 | Self::I32 | Self::F32 => 4,
            Self::U64 | Self::I64 | Self::F64 => 8,
        }
    }

    /// Appends the values of `raw` (a whole number of values) to `out`.
    fn decode(self, raw: &[u8], big_endian: bool, out: &mut Vec<f32>) {
        match self {
            Self::U8 => out.extend(raw.iter().map(|&b| f32::from(b))),
            Self::I8 => out.extend(raw.iter().map(|&b| f32::from(b as i8))),
            Self::U16 => each(raw, big_endian, out, |b| f32::from(u16::from_le_bytes(b))),
            Self::I16 => each(raw, big_endian, out, |b| f32::from(i16::from_le_bytes(b))),
            Self::U32 => each(raw, big_endian, out, |b| u32::from_le_bytes(b) as f32),
            Self::I32 => each(raw, big_endian, out, |b| i32::from_le_bytes(b) as f32),
            Self::U64 => each(raw, big_endian, out, |b| u64::from_le_bytes(b) as f32),
            Self::I64 => each(raw, big_endian, out, |b| i64::from_le_bytes(b) as f32),
            Self::F32 => each(raw, big_endian, out, f32::from_le_bytes),
            Self::F64 => each(raw, big_endian, out, |b| f64::from_le_bytes(b) as f32),
        }
    }
}

/// Appends `f` of each `N`-byte value of `raw` (bytes reversed first when `big_endian`, so
/// that `f` always sees little-endian bytes) to `out`.
fn each<const N: usize>(raw: &[u8], big_endian: bool, out: &mut Vec<f32>, f: fn([u8; N]) -> f32) {
    out.extend(raw.as_chunks::<N>().0.iter().map(|&bytes| {
        let mut bytes = bytes;
        if big_endian {
            bytes.reverse();
        }
        f(bytes)
    }));
}

/// Reads `count` values of type `scalar` from `reader` as f32. Errors name `path`: a
/// [`LoadError::Format`] when the data are shorter than declared or the (decompressing)
/// reader finds them corrupt, a [`LoadError::Read`] for other OS errors.
pub(crate) fn read_voxels(
    path: &Path,
    mut reader: impl Read,
    count: usize,
    scalar: Scalar,
    big_endian: bool,
) -> Result<Vec<f32>, LoadError> {
    let total = count.saturating_mul(scalar.bytes());
    let mut data = Vec::with_capacity(count);
    let mut buf = vec![0; total.min(CHUNK_BYTES)];
    let mut done = 0;
    while done < total {
        let want = (total - done).min(CHUNK_BYTES);
        let got = fill(&mut reader, &mut buf[..want]).map_err(|e| read_error(path, e))?;
        done += got;
        if got < want {
            return Err(LoadError::format(
                path,
                format!(
                    "voxel data is {done} bytes, the header declares {total} (truncated file?)"
                ),
            ));
        }
        scalar.decode(&buf[..want], big_endian, &mut data);
    }
    Ok(data)
}

/// Reads into all of `buf` unless the reader ends first; the number of bytes read.
fn fill(reader: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match reader.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// A decompressor's complaint is a corrupt file; anything else an OS error.
fn read_error(path: &Path, e: std::io::Error) -> LoadError {
    match e.kind() {
        ErrorKind::InvalidData | ErrorKind::InvalidInput | ErrorKind::UnexpectedEof => {
            LoadError::format(path, format!("corrupt compressed voxel data: {e}"))
        }
        _ => LoadError::read(path, e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_type_in_both_byte_orders_across_chunks() {
        let path = Path::new("v.raw");
        let cases: [(Scalar, Vec<u8>, f32); 10] = [
            (Scalar::U8, vec![200], 200.0),
            (Scalar::I8, vec![0xff], -1.0),
            (Scalar::U16, 60000u16.to_le_bytes().to_vec(), 60000.0),
            (Scalar::I16, (-300i16).to_le_bytes().to_vec(), -300.0),
            (Scalar::U32, 70000u32.to_le_bytes().to_vec(), 70000.0),
            (Scalar::I32, (-70000i32).to_le_bytes().to_vec(), -70000.0),
            (
                Scalar::U64,
                (1u64 << 40).to_le_bytes().to_vec(),
                2f32.powi(40),
            ),
            (Scalar::I64, (-5i64).to_le_bytes().to_vec(), -5.0),
            (Scalar::F32, 1.5f32.to_le_bytes().to_vec(), 1.5),
            (Scalar::F64, (-2.25f64).to_le_bytes().to_vec(), -2.25),
        ];
        // More values than one chunk holds, so that the chunk boundaries are crossed.
        let count = CHUNK_BYTES / 3 + 5;
        for (scalar, one, expect) in cases {
            assert_eq!(one.len(), scalar.bytes());
            let le = one.repeat(count);
            let data = read_voxels(path, le.as_slice(), count, scalar, false).unwrap();
            assert!(
                data.len() == count && data.iter().all(|&v| v == expect),
                "{scalar:?}"
            );
            let be: Vec<u8> = one.iter().rev().copied().collect::<Vec<_>>().repeat(count);
            let data = read_voxels(path, be.as_slice(), count, scalar, true).unwrap();
            assert!(data.iter().all(|&v| v == expect), "{scalar:?} big-endian");
        }
    }

    #[test]
    fn short_data_is_a_format_error_naming_the_file() {
        let raw = vec![0u8; 2 * CHUNK_BYTES + 3];
        let err = read_voxels(
            Path::new("v.raw"),
            raw.as_slice(),
            CHUNK_BYTES + 2,
            Scalar::I16,
            false,
        )
        .unwrap_err();
        let LoadError::Format { path, reason } = &err else {
            panic!("{err:?}");
        };
        assert_eq!(path, Path::new("v.raw"));
        assert!(
            reason.contains("truncated") && reason.contains(&(2 * CHUNK_BYTES + 3).to_string()),
            "{reason}"
        );
    }
}
