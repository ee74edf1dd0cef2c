//! MetaImage volumes (`.mha` with inline data, `.mhd` with a separate raw file; optional zlib
//! compression). ITK's MetaImage world frame is LPS, so the affine is taken as stored
//! (Offset, TransformMatrix / Direction, ElementSpacing).
//!
//! Convention produced: voxel `(i, j, k)` is the stored voxel (i fastest); its centre is at
//! `Offset + D * diag(ElementSpacing) * (i, j, k)` LPS mm, where column `a` of `D` is the `a`-th
//! triple of `TransformMatrix` (synonyms `Rotation`, `Orientation`). That is ITK's reading:
//! `MetaImageIO::ReadImageInformation` calls `SetDirection(a, TransformMatrix[3a .. 3a+3])`,
//! i.e. the nine numbers are the direction matrix in column-major order, one index axis
//! after the other. `Position` and `Origin` are synonyms of `Offset`; `AnatomicalOrientation`
//! is informative only (ITK ignores it too) and is not read. Missing `ElementSpacing` falls
//! back to `ElementSize`, then to 1 mm. Values are the stored values, unscaled.
//!
//! Supported: `NDims = 3`, one channel, `MET_UCHAR/CHAR/USHORT/SHORT/UINT/INT/FLOAT/DOUBLE`,
//! either byte order (`BinaryDataByteOrderMSB` / `ElementByteOrderMSB`), `CompressedData`
//! (zlib), `ElementDataFile = LOCAL` (data right after that line) or one file name (relative
//! to the header's folder) with optional `HeaderSize` (bytes to skip; -1: the data is the end
//! of the file). Not supported (a clear error): `LIST` and file-name patterns.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use flate2::read::ZlibDecoder;
use glam::{DMat3, DMat4, DVec3};

use super::raw_voxels::{Scalar, read_voxels};
use crate::error::LoadError;
use crate::model::Volume;
use crate::model::volume::checked_voxel_count;

/// A header line longer than this is not text: the file is not a MetaImage.
const MAX_LINE_BYTES: usize = 64 * 1024;

/// A header with more lines than this before `ElementDataFile` is not a MetaImage.
const MAX_HEADER_LINES: usize = 1000;

/// Loads a MetaImage `.mha` / `.mhd` volume (LPS mm).
pub fn load_metaimage(path: &Path) -> Result<Volume, LoadError> {
    let mut reader = BufReader::new(File::open(path).map_err(|e| LoadError::read(path, e))?);
    let header = read_header(path, &mut reader)?;
    let count = checked_voxel_count(header.dims).map_err(|e| LoadError::volume_size(path, e))?;
    let affine = DMat4::from_mat3_translation(
        header.direction * DMat3::from_diagonal(header.spacing),
        header.offset,
    );
    if !affine.is_finite() || affine.determinant().abs() < 1e-12 {
        return Err(LoadError::format(
            path,
            "TransformMatrix and ElementSpacing give a singular grid",
        ));
    }
    let data = match &header.data_file {
        DataFile::Local => read_data(path, reader, count, &header)?,
        DataFile::Named(name) => {
            let data_path = path.parent().unwrap_or(Path::new("")).join(name);
            let file = open_data_file(path, &data_path, count, &header)?;
            read_data(&data_path, BufReader::new(file), count, &header)?
        }
    };
    Volume::from_affine(header.dims, affine, data).map_err(|e| LoadError::volume_size(path, e))
}

/// Opens the separate data file `data_path` of header file `path`, positioned at the first
/// voxel (after `HeaderSize` bytes, or `count` voxels before the end for `HeaderSize = -1`).
fn open_data_file(
    path: &Path,
    data_path: &Path,
    count: usize,
    header: &Header,
) -> Result<File, LoadError> {
    let mut file = File::open(data_path).map_err(|e| LoadError::read(data_path, e))?;
    let raw_len = count.saturating_mul(header.element.bytes());
    let seek = match header.header_size {
        // -1 means the data are the last bytes of the file (only without compression).
        -1 if !header.compressed => SeekFrom::End(-(raw_len as i64)),
        skip if skip >= 0 => SeekFrom::Start(skip as u64),
        other => {
            return Err(LoadError::format(path, format!("bad HeaderSize {other}")));
        }
    };
    file.seek(seek)
        .map_err(|_| LoadError::format(data_path, "file is shorter than the header declares"))?;
    Ok(file)
}

/// Where the voxel data are.
#[derive(Debug, PartialEq)]
enum DataFile {
    /// Right after the header, in the same file.
    Local,
    /// In this file, relative to the header's folder.
    Named(String),
}

/// The scalar type of a MetaImage `ElementType` name.
fn parse_element(name: &str) -> Option<Scalar> {
    Some(match name {
        "MET_UCHAR" => Scalar::U8,
        "MET_CHAR" => Scalar::I8,
        "MET_USHORT" => Scalar::U16,
        "MET_SHORT" => Scalar::I16,
        "MET_UINT" => Scalar::U32,
        "MET_INT" => Scalar::I32,
        "MET_FLOAT" => Scalar::F32,
        "MET_DOUBLE" => Scalar::F64,
        _ => return None,
    })
}

/// The header fields this loader uses.
#[derive(Debug)]
struct Header {
    dims: [usize; 3],
    element: Scalar,
    spacing: DVec3,
    offset: DVec3,
    /// Columns: the LPS directions of index axes i, j, k.
    direction: DMat3,
    msb: bool,
    compressed: bool,
    header_size: i64,
    data_file: DataFile,
}

/// Reads `Key = Value` lines up to and including `ElementDataFile`, leaving `reader` at the
/// first byte after that line (where inline data start).
fn read_header(path: &Path, reader: &mut impl BufRead) -> Result<Header, LoadError> {
    let bad = |reason: String| LoadError::format(path, reason);
    let mut fields: Vec<(String, String)> = Vec::new();
    let mut line = Vec::new();
    let data_file = loop {
        line.clear();
        let n = reader
            .take(MAX_LINE_BYTES as u64)
            .read_until(b'\n', &mut line)
            .map_err(|e| LoadError::read(path, e))?;
        if n == 0 {
            return Err(bad("header ends without ElementDataFile".into()));
        }
        if (n == MAX_LINE_BYTES && !line.ends_with(b"\n")) || fields.len() > MAX_HEADER_LINES {
            return Err(bad("not a MetaImage header (no ElementDataFile)".into()));
        }
        let text = std::str::from_utf8(&line)
            .map_err(|_| bad("not a MetaImage header (binary data before ElementDataFile)".into()))?
            .trim();
        if text.is_empty() {
            continue;
        }
        let Some((key, value)) = text.split_once('=') else {
            return Err(bad(format!("header line {text:?} is not `Key = Value`")));
        };
        let (key, value) = (key.trim(), value.trim());
        if key.eq_ignore_ascii_case("ElementDataFile") {
            break value.to_string();
        }
        fields.push((key.to_string(), value.to_string()));
    };
    let get = |names: &[&str]| {
        names.iter().find_map(|n| {
            fields
                .iter()
                .find(|(k, _)| k.eq_ignore_ascii_case(n))
                .map(|(_, v)| v.as_str())
        })
    };
    let numbers = |names: &[&str], n: usize| -> Result<Option<Vec<f64>>, LoadError> {
        let Some(text) = get(names) else {
            return Ok(None);
        };
        let values: Vec<f64> = text
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|_| bad(format!("{} = {text:?} is not numbers", names[0])))?;
        if values.len() != n || values.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!(
                "{} needs {n} finite numbers, found {text:?}",
                names[0]
            )));
        }
        Ok(Some(values))
    };
    let flag = |names: &[&str]| get(names).is_some_and(|v| v.eq_ignore_ascii_case("true"));

    if let Some(kind) = get(&["ObjectType"]).filter(|v| !v.eq_ignore_ascii_case("Image")) {
        return Err(bad(format!("ObjectType {kind} is not an Image")));
    }
    match get(&["NDims"]) {
        Some("3") => {}
        other => {
            return Err(bad(format!(
                "NDims is {other:?}; only 3D volumes are supported"
            )));
        }
    }
    if let Some(channels) = get(&["ElementNumberOfChannels"]).filter(|&c| c != "1") {
        return Err(bad(format!(
            "{channels} channels per voxel; only scalar volumes are supported"
        )));
    }
    let dims = numbers(&["DimSize"], 3)?.ok_or_else(|| bad("missing DimSize".into()))?;
    if dims
        .iter()
        .any(|&d| d < 1.0 || d.fract() != 0.0 || d > u32::MAX as f64)
    {
        return Err(bad(format!(
            "DimSize {dims:?} is not three positive integers"
        )));
    }
    let type_name = get(&["ElementType"]).ok_or_else(|| bad("missing ElementType".into()))?;
    let element = parse_element(type_name)
        .ok_or_else(|| bad(format!("ElementType {type_name} is not supported")))?;
    let spacing = numbers(&["ElementSpacing"], 3)?
        .or(numbers(&["ElementSize"], 3)?)
        .map_or(DVec3::ONE, |s| DVec3::new(s[0], s[1], s[2]));
    if !spacing.cmpgt(DVec3::ZERO).all() {
        return Err(bad(format!("ElementSpacing {spacing} must be positive")));
    }
    let offset = numbers(&["Offset", "Position", "Origin"], 3)?
        .map_or(DVec3::ZERO, |o| DVec3::new(o[0], o[1], o[2]));
    let direction = numbers(&["TransformMatrix", "Rotation", "Orientation"], 9)?
        .map_or(DMat3::IDENTITY, |m| DMat3::from_cols_slice(&m));
    let header_size = match get(&["HeaderSize"]) {
        None => 0,
        Some(text) => text
            .parse()
            .map_err(|_| bad(format!("HeaderSize {text:?} is not an integer")))?,
    };
    let data_file = if data_file.eq_ignore_ascii_case("LOCAL") {
        DataFile::Local
    } else if data_file.eq_ignore_ascii_case("LIST")
        || data_file.contains('%')
        || data_file.split_whitespace().count() > 1
    {
        return Err(bad(format!(
            "ElementDataFile {data_file:?}: slice lists and file patterns are not supported"
        )));
    } else {
        DataFile::Named(data_file)
    };
    Ok(Header {
        dims: [0, 1, 2].map(|a| dims[a] as usize),
        element,
        spacing,
        offset,
        direction,
        msb: flag(&["BinaryDataByteOrderMSB", "ElementByteOrderMSB"]),
        compressed: flag(&["CompressedData"]),
        header_size,
        data_file,
    })
}

/// Reads the `count` voxels of `header` from `reader` (inflating zlib when compressed) as
/// f32; errors when there are fewer.
fn read_data(
    path: &Path,
    reader: impl Read,
    count: usize,
    header: &Header,
) -> Result<Vec<f32>, LoadError> {
    let (element, msb) = (header.element, header.msb);
    if header.compressed {
        read_voxels(path, ZlibDecoder::new(reader), count, element, msb)
    } else {
        read_voxels(path, reader, count, element, msb)
    }
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use flate2::Compression;
    use flate2::write::ZlibEncoder;

    use super::*;

    /// What the test writer puts in a file.
    struct Meta<'a> {
        /// Extra header lines (before ElementDataFile).
        keys: &'a str,
        /// Voxel bytes as they go to disk (before compression).
        raw: Vec<u8>,
        compressed: bool,
        /// `None`: inline `.mha`; `Some(name)`: `.mhd` beside a raw file of that name.
        raw_file: Option<&'a str>,
    }

    /// Writes `meta` into `dir` and returns the header's path.
    fn write(dir: &tempfile::TempDir, meta: &Meta) -> std::path::PathBuf {
        let data = if meta.compressed {
            let mut z = ZlibEncoder::new(Vec::new(), Compression::default());
            z.write_all(&meta.raw).unwrap();
            z.finish().unwrap()
        } else {
            meta.raw.clone()
        };
        let mut header = format!(
            "ObjectType = Image\nNDims = 3\n{}CompressedData = {}\n",
            meta.keys,
            if meta.compressed { "True" } else { "False" }
        );
        match meta.raw_file {
            None => {
                header.push_str("ElementDataFile = LOCAL\n");
                let mut bytes = header.into_bytes();
                bytes.extend(&data);
                let path = dir.path().join("vol.mha");
                std::fs::write(&path, bytes).unwrap();
                path
            }
            Some(name) => {
                header.push_str(&format!("ElementDataFile = {name}\n"));
                std::fs::write(dir.path().join(name), &data).unwrap();
                let path = dir.path().join("vol.mhd");
                std::fs::write(&path, header).unwrap();
                path
            }
        }
    }

    const GRID: &str = "DimSize = 3 2 2\nElementSpacing = 0.5 0.75 2\n\
                        Offset = 10 -20 30\nTransformMatrix = 0 1 0 -1 0 0 0 0 1\n";

    fn shorts(msb: bool) -> Vec<u8> {
        (0..12i16)
            .flat_map(|v| {
                let v = v * 100 - 300;
                if msb {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                }
            })
            .collect()
    }

    #[test]
    fn inline_grid_follows_itk_direction_columns() {
        let dir = tempfile::tempdir().unwrap();
        let keys = format!("{GRID}ElementType = MET_SHORT\n");
        let path = write(
            &dir,
            &Meta {
                keys: &keys,
                raw: shorts(false),
                compressed: false,
                raw_file: None,
            },
        );
        let v = load_metaimage(&path).unwrap();
        assert_eq!(v.dims, [3, 2, 2]);
        assert_eq!(v.spacing, DVec3::new(0.5, 0.75, 2.0));
        // Index axis i points along the first triple (0, 1, 0), j along (-1, 0, 0).
        let origin = DVec3::new(10.0, -20.0, 30.0);
        assert_eq!(v.ct_point(DVec3::X), origin + DVec3::new(0.0, 0.5, 0.0));
        assert_eq!(v.ct_point(DVec3::Y), origin + DVec3::new(-0.75, 0.0, 0.0));
        assert_eq!(v.ct_point(DVec3::Z), origin + DVec3::new(0.0, 0.0, 2.0));
        assert_eq!(v.get(2, 1, 1), 1100.0 - 300.0);
        assert_eq!(v.get(0, 0, 0), -300.0);
    }

    #[test]
    fn raw_file_compression_byte_order_and_types() {
        let dir = tempfile::tempdir().unwrap();
        let reference = {
            let keys = format!("{GRID}ElementType = MET_SHORT\n");
            let meta = Meta {
                keys: &keys,
                raw: shorts(false),
                compressed: false,
                raw_file: None,
            };
            load_metaimage(&write(&dir, &meta)).unwrap()
        };
        let keys = format!("{GRID}ElementType = MET_SHORT\nBinaryDataByteOrderMSB = True\n");
        for compressed in [false, true] {
            let meta = Meta {
                keys: &keys,
                raw: shorts(true),
                compressed,
                raw_file: Some("vol.zraw"),
            };
            let v = load_metaimage(&write(&dir, &meta)).unwrap();
            assert_eq!(v, reference, "compressed = {compressed}");
        }
        let types: [(&str, Vec<u8>, f32); 7] = [
            ("MET_UCHAR", vec![200], 200.0),
            ("MET_CHAR", vec![0xff], -1.0),
            ("MET_USHORT", 60000u16.to_le_bytes().to_vec(), 60000.0),
            ("MET_UINT", 70000u32.to_le_bytes().to_vec(), 70000.0),
            ("MET_INT", (-70000i32).to_le_bytes().to_vec(), -70000.0),
            ("MET_FLOAT", 1.5f32.to_le_bytes().to_vec(), 1.5),
            ("MET_DOUBLE", (-2.25f64).to_le_bytes().to_vec(), -2.25),
        ];
        for (name, one, expect) in types {
            let keys = format!("DimSize = 1 1 2\nElementType = {name}\n");
            let meta = Meta {
                keys: &keys,
                raw: [one.clone(), one].concat(),
                compressed: false,
                raw_file: None,
            };
            let v = load_metaimage(&write(&dir, &meta)).unwrap();
            assert_eq!(v.data, [expect, expect], "{name}");
            assert_eq!(v.index_to_ct, DMat4::IDENTITY, "defaults");
        }
    }

    #[test]
    fn bad_headers_and_data_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let reason = |keys: &str, raw: Vec<u8>, compressed: bool| {
            let meta = Meta {
                keys,
                raw,
                compressed,
                raw_file: None,
            };
            match load_metaimage(&write(&dir, &meta)) {
                Err(LoadError::Format { reason, .. }) => reason,
                other => panic!("expected a format error, got {other:?}"),
            }
        };
        let short = "DimSize = 3 2 2\nElementType = MET_SHORT\n";
        assert!(reason(short, vec![0; 23], false).contains("truncated"));
        let mut corrupt = {
            let mut z = ZlibEncoder::new(Vec::new(), Compression::default());
            z.write_all(&shorts(false)).unwrap();
            z.finish().unwrap()
        };
        corrupt[4..10].iter_mut().for_each(|b| *b ^= 0x5a);
        let path = dir.path().join("z.mha");
        let mut bytes =
            format!("NDims = 3\n{short}CompressedData = True\nElementDataFile = LOCAL\n")
                .into_bytes();
        bytes.extend(corrupt);
        std::fs::write(&path, bytes).unwrap();
        assert!(matches!(
            load_metaimage(&path),
            Err(LoadError::Format { .. })
        ));

        assert!(
            reason("DimSize = 3 2\nElementType = MET_SHORT\n", vec![], false).contains("DimSize")
        );
        assert!(
            reason(
                "DimSize = 1 1 1\nElementType = MET_LONG\n",
                vec![0; 8],
                false
            )
            .contains("MET_LONG")
        );

        // 2048 x 2048 x 1024 voxels (16 GiB as f32) and no data: refused before reading.
        let meta = Meta {
            keys: "DimSize = 2048 2048 1024\nElementType = MET_SHORT\n",
            raw: vec![],
            compressed: false,
            raw_file: None,
        };
        assert!(matches!(
            load_metaimage(&write(&dir, &meta)),
            Err(LoadError::VolumeSize { .. })
        ));

        let meta = Meta {
            keys: short,
            raw: vec![],
            compressed: false,
            raw_file: Some("gone.raw"),
        };
        let header = write(&dir, &meta);
        std::fs::remove_file(dir.path().join("gone.raw")).unwrap();
        assert!(
            matches!(load_metaimage(&header), Err(LoadError::Read { path, .. }) if path.ends_with("gone.raw"))
        );

        let binary = dir.path().join("binary.mha");
        std::fs::write(&binary, [0xffu8, 0xfe, 0, 1, 2, b'\n', 7]).unwrap();
        assert!(matches!(
            load_metaimage(&binary),
            Err(LoadError::Format { .. })
        ));
    }
}
