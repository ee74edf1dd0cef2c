//! NIfTI-1 volumes (`.nii`, `.nii.gz`), the header read with the `nifti` crate: sform (else
//! qform, else pixdim) converted from NIfTI's RAS+ world to DICOM LPS (negate x and y),
//! scl_slope/inter applied. The voxel data are converted to f32 here, in bounded chunks
//! ([`super::raw_voxels`]), after `datatype` and `bitpix` are checked against each other.
//! Also a writer for int16/uint8/float32 volumes (used by the demo phantom).
//!
//! Convention produced by [`load_nifti`]: voxel `(i, j, k)` is NIfTI voxel `(i, j, k)` (i
//! fastest, as stored); its centre is at `diag(-1, -1, 1) * A * (i, j, k, 1)` LPS mm, where `A`
//! is, in order of preference, the sform (`sform_code > 0`), the qform (`qform_code > 0`,
//! quaternion with `qfac = pixdim[0]`, only -1 meaning a left-handed grid) or NIfTI's
//! "method 1" `diag(pixdim[1..4])` with the origin at voxel (0,0,0). Spatial units other than
//! mm (metres, microns) are scaled to mm; "unknown" units are taken as mm. Values are
//! `stored * scl_slope + scl_inter`, except that a zero or non-finite slope means the stored
//! values as they are (the NIfTI-1 rule). Gzip is recognised by its magic bytes, whatever the
//! name. Not supported (a clear error): `.hdr`/`.img` pairs, NIfTI-2, more than three
//! dimensions unless the extra ones are 1, RGB, complex and 128-bit data, a `bitpix` that
//! disagrees with the `datatype`.
//!
//! [`write_nifti`] writes the inverse: `sform = qform = diag(-1, -1, 1) * index_to_ct`, both
//! with code 1 (NIFTI_XFORM_SCANNER_ANAT: the CT frame is the scanner's patient frame),
//! `pixdim[1..4]` = the spacing, `xyzt_units` = mm, `scl_slope = 1`, `scl_inter = 0`. The qform
//! is the nearest rotation times the spacing, so it is exact only for affines without shear
//! (readers prefer the sform, which is exact to f32). The 348-byte header is written here
//! rather than with the crate's `WriterOptions`: that writer opens and writes the final path
//! itself (no temp file, no fsync, so not atomic), needs an `ndarray` array, and its
//! qform setter sits behind a feature (`nalgebra_affine`) this crate does not enable. Files
//! written here are read back by the crate in the tests.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;

use flate2::Compression;
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;
use glam::{DMat3, DMat4, DQuat, DVec3, DVec4};
use nifti::header::MAGIC_CODE_NIP1;
use nifti::{Endianness, NiftiHeader, NiftiType};

use super::raw_voxels::{Scalar, read_voxels};
use crate::error::LoadError;
use crate::model::Volume;
use crate::model::volume::checked_voxel_count;

/// Stored data type for [`write_nifti`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NiftiDataType {
    /// Signed 16-bit (CT in HU).
    I16,
    /// Unsigned 8-bit (labels).
    U8,
    /// 32-bit float.
    F32,
}

impl NiftiDataType {
    /// NIfTI-1 `datatype` code and `bitpix`.
    fn code_and_bits(self) -> (i16, i16) {
        match self {
            Self::U8 => (2, 8),
            Self::I16 => (4, 16),
            Self::F32 => (16, 32),
        }
    }
}

/// RAS <-> LPS: negate x and y (its own inverse).
const RAS_LPS: DMat4 = DMat4::from_cols(
    DVec4::new(-1.0, 0.0, 0.0, 0.0),
    DVec4::new(0.0, -1.0, 0.0, 0.0),
    DVec4::Z,
    DVec4::W,
);

/// Size of the NIfTI-1 header in bytes.
const HEADER_BYTES: usize = 348;

/// Offset of the voxel data in files written here: header plus the 4-byte extension flag.
const VOX_OFFSET: usize = 352;

/// Loads a NIfTI-1 volume; the result's affine maps voxel index to LPS mm.
pub fn load_nifti(path: &Path) -> Result<Volume, LoadError> {
    let mut source = open_maybe_gzipped(path)?;
    let header = NiftiHeader::from_reader(&mut source)
        .map_err(|e| LoadError::format(path, format!("bad NIfTI header: {e}")))?;
    if header.magic != *MAGIC_CODE_NIP1 {
        return Err(LoadError::format(
            path,
            "not a single-file NIfTI-1 (.hdr/.img pairs are not supported; convert to .nii)",
        ));
    }
    let dims = spatial_dims(path, &header)?;
    let count = checked_voxel_count(dims).map_err(|e| LoadError::volume_size(path, e))?;
    let scalar = scalar_type(path, &header)?;
    let affine = RAS_LPS * ras_affine(path, &header)?;
    skip_extensions(path, &mut source, header.vox_offset)?;
    let big_endian = header.endianness == Endianness::Big;
    let mut data = read_voxels(path, source, count, scalar, big_endian)?;
    rescale(&mut data, header.scl_slope, header.scl_inter);
    Volume::from_affine(dims, affine, data).map_err(|e| LoadError::volume_size(path, e))
}

/// The file's bytes, inflated when they start with the gzip magic (whatever the name).
fn open_maybe_gzipped(path: &Path) -> Result<Box<dyn Read>, LoadError> {
    let mut reader = BufReader::new(File::open(path).map_err(|e| LoadError::read(path, e))?);
    let gzipped = reader
        .fill_buf()
        .map_err(|e| LoadError::read(path, e))?
        .starts_with(&[0x1f, 0x8b]);
    Ok(if gzipped {
        Box::new(GzDecoder::new(reader))
    } else {
        Box::new(reader)
    })
}

/// Skips the extensions between the header and the voxel data at `vox_offset`.
fn skip_extensions(path: &Path, source: &mut impl Read, vox_offset: f32) -> Result<(), LoadError> {
    let skip = (vox_offset as u64)
        .checked_sub(HEADER_BYTES as u64)
        .ok_or_else(|| LoadError::format(path, format!("bad vox_offset {vox_offset}")))?;
    let skipped = std::io::copy(&mut source.take(skip), &mut std::io::sink())
        .map_err(|e| LoadError::format(path, format!("bad NIfTI extensions: {e}")))?;
    if skipped != skip {
        return Err(LoadError::format(path, "file ends before its voxel data"));
    }
    Ok(())
}

/// The stored scalar type of `header`, checked against its `bitpix`; complex, RGB(A),
/// 128-bit and unknown datatypes are errors.
fn scalar_type(path: &Path, header: &NiftiHeader) -> Result<Scalar, LoadError> {
    let code = header.datatype;
    let kind = header
        .data_type()
        .map_err(|_| LoadError::format(path, format!("unknown NIfTI datatype code {code}")))?;
    let scalar = match kind {
        NiftiType::Uint8 => Scalar::U8,
        NiftiType::Int8 => Scalar::I8,
        NiftiType::Uint16 => Scalar::U16,
        NiftiType::Int16 => Scalar::I16,
        NiftiType::Uint32 => Scalar::U32,
        NiftiType::Int32 => Scalar::I32,
        NiftiType::Uint64 => Scalar::U64,
        NiftiType::Int64 => Scalar::I64,
        NiftiType::Float32 => Scalar::F32,
        NiftiType::Float64 => Scalar::F64,
        other => {
            return Err(LoadError::format(
                path,
                format!(
                    "NIfTI datatype {code} ({other:?}) is not supported: only scalar integer \
                     and float32/float64 volumes (no complex, RGB or 128-bit data)"
                ),
            ));
        }
    };
    let bits = 8 * scalar.bytes();
    if usize::try_from(header.bitpix) != Ok(bits) {
        return Err(LoadError::format(
            path,
            format!(
                "bitpix is {} but datatype {code} ({kind:?}) has {bits} bits per voxel",
                header.bitpix
            ),
        ));
    }
    Ok(scalar)
}

/// Applies `scl_slope` and `scl_inter` in place (in f32, as the `nifti` crate does), unless
/// the slope is zero or not finite, which means the stored values as they are (the NIfTI-1
/// rule; a non-finite intercept counts as 0).
fn rescale(data: &mut [f32], slope: f32, inter: f32) {
    if slope == 0.0 || !slope.is_finite() {
        return;
    }
    let inter = if inter.is_finite() { inter } else { 0.0 };
    data.iter_mut().for_each(|v| *v = *v * slope + inter);
}

/// The three spatial dims; errors when a fourth or later dimension is not 1.
fn spatial_dims(path: &Path, header: &NiftiHeader) -> Result<[usize; 3], LoadError> {
    let rank = usize::from(header.dim[0]);
    if !(1..=7).contains(&rank) {
        return Err(LoadError::format(path, format!("bad dim[0] = {rank}")));
    }
    let dim = |a: usize| if a <= rank { header.dim[a] } else { 1 };
    if let Some(a) = (4..=rank).find(|&a| dim(a) != 1) {
        return Err(LoadError::format(
            path,
            format!(
                "{rank}-dimensional image (dim[{a}] = {}); only 3D volumes are supported",
                dim(a)
            ),
        ));
    }
    Ok([1, 2, 3].map(|a| usize::from(dim(a))))
}

/// The header's voxel -> RAS mm affine (sform, else qform, else pixdim), checked invertible.
fn ras_affine(path: &Path, h: &NiftiHeader) -> Result<DMat4, LoadError> {
    let pixdim = DVec3::new(h.pixdim[1].into(), h.pixdim[2].into(), h.pixdim[3].into());
    let affine = if h.sform_code > 0 {
        let row = |r: [f32; 4]| DVec4::from_array(r.map(f64::from));
        DMat4::from_cols(row(h.srow_x), row(h.srow_y), row(h.srow_z), DVec4::W).transpose()
    } else if h.qform_code > 0 {
        let (b, c, d) = (
            f64::from(h.quatern_b),
            f64::from(h.quatern_c),
            f64::from(h.quatern_d),
        );
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let rotation = DMat3::from_quat(DQuat::from_xyzw(b, c, d, a).normalize());
        let qfac = if h.pixdim[0] == -1.0 { -1.0 } else { 1.0 };
        let scale = pixdim.abs() * DVec3::new(1.0, 1.0, qfac);
        let offset = DVec3::new(h.quatern_x.into(), h.quatern_y.into(), h.quatern_z.into());
        DMat4::from_mat3_translation(rotation * DMat3::from_diagonal(scale), offset)
    } else {
        DMat4::from_scale(pixdim.abs())
    };
    // xyzt_units bits 0-2: 1 metre, 2 mm, 3 micron, 0 unknown (taken as mm).
    let to_mm = match h.xyzt_units & 0o7 {
        1 => 1000.0,
        3 => 1e-3,
        _ => 1.0,
    };
    let affine = DMat4::from_scale(DVec3::splat(to_mm)) * affine;
    let det = affine.determinant();
    if !affine.is_finite() || det.abs() < 1e-12 {
        return Err(LoadError::format(
            path,
            format!("voxel-to-world affine is singular or not finite: {affine}"),
        ));
    }
    Ok(affine)
}

/// Writes `volume` as NIfTI-1 (gzip-compressed when the name ends in `.gz`), with its LPS
/// affine converted to an RAS sform (and matching qform); values rounded and clamped for
/// integer types. The write is atomic.
///
/// NaN voxels become 0 in integer files. See the module documentation for the header fields.
pub fn write_nifti(
    path: &Path,
    volume: &Volume,
    data_type: NiftiDataType,
) -> Result<(), LoadError> {
    let dims = volume
        .dims
        .map(|d| i16::try_from(d).ok().filter(|&d| d > 0));
    let [Some(nx), Some(ny), Some(nz)] = dims else {
        return Err(LoadError::format(
            path,
            format!(
                "dims {:?} do not fit NIfTI-1 (1 to 32767 voxels per axis)",
                volume.dims
            ),
        ));
    };
    let ras = RAS_LPS * volume.index_to_ct;
    let mut bytes = nifti_header(ras, volume.spacing, [nx, ny, nz], data_type);
    let (_, bitpix) = data_type.code_and_bits();
    bytes.reserve(volume.data.len() * (bitpix as usize / 8));
    for &v in &volume.data {
        // `as` from f32 saturates and maps NaN to 0, which is the documented clamping.
        match data_type {
            NiftiDataType::U8 => bytes.push(v.round() as u8),
            NiftiDataType::I16 => bytes.extend_from_slice(&(v.round() as i16).to_le_bytes()),
            NiftiDataType::F32 => bytes.extend_from_slice(&v.to_le_bytes()),
        }
    }
    let gz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    if gz {
        let mut encoder = GzEncoder::new(Vec::new(), Compression::default());
        encoder.write_all(&bytes).map_err(write_error(path))?;
        bytes = encoder.finish().map_err(write_error(path))?;
    }
    super::atomic::write_atomic(path, &bytes)
}

/// The 352 bytes before the voxel data: the little-endian NIfTI-1 header for voxel -> RAS
/// affine `ras` and an empty extension flag.
fn nifti_header(ras: DMat4, spacing: DVec3, dims: [i16; 3], data_type: NiftiDataType) -> Vec<u8> {
    let (code, bitpix) = data_type.code_and_bits();
    let (quaternion, qfac) = qform_rotation(ras);
    let offset = ras.w_axis.truncate();

    let mut h = Vec::with_capacity(VOX_OFFSET);
    let i16s = |h: &mut Vec<u8>, v: &[i16]| v.iter().for_each(|x| h.extend(x.to_le_bytes()));
    let f32s = |h: &mut Vec<u8>, v: &[f32]| v.iter().for_each(|x| h.extend(x.to_le_bytes()));
    h.extend((HEADER_BYTES as i32).to_le_bytes()); // sizeof_hdr
    h.resize(38, 0); // data_type, db_name, extents, session_error: unused
    h.extend([b'r', 0]); // regular (ANALYZE habit), dim_info
    i16s(&mut h, &[3, dims[0], dims[1], dims[2], 1, 1, 1, 1]); // dim
    f32s(&mut h, &[0.0; 3]); // intent_p1..3
    i16s(&mut h, &[0, code, bitpix, 0]); // intent_code, datatype, bitpix, slice_start
    let s = spacing.as_vec3();
    f32s(&mut h, &[qfac, s.x, s.y, s.z, 0.0, 0.0, 0.0, 0.0]); // pixdim
    f32s(&mut h, &[VOX_OFFSET as f32, 1.0, 0.0]); // vox_offset, scl_slope, scl_inter
    i16s(&mut h, &[0]); // slice_end
    h.extend([0, 2]); // slice_code, xyzt_units = NIFTI_UNITS_MM
    f32s(&mut h, &[0.0; 4]); // cal_max, cal_min, slice_duration, toffset
    h.resize(148, 0); // glmax, glmin
    h.extend(b"biplane"); // descrip (80 bytes) ...
    h.resize(252, 0); // ... and aux_file (24 bytes)
    i16s(&mut h, &[1, 1]); // qform_code, sform_code = NIFTI_XFORM_SCANNER_ANAT
    let q = quaternion.as_quat();
    let o = offset.as_vec3();
    f32s(&mut h, &[q.x, q.y, q.z, o.x, o.y, o.z]); // quatern_b/c/d, qoffset_x/y/z
    for r in 0..3 {
        f32s(&mut h, &ras.row(r).as_vec4().to_array()); // srow_x, srow_y, srow_z
    }
    h.resize(344, 0); // intent_name
    h.extend(MAGIC_CODE_NIP1);
    h.extend([0u8; 4]); // extension flag: none
    debug_assert_eq!(h.len(), VOX_OFFSET);
    h
}

/// The qform rotation (with `a >= 0`) and qfac of affine `ras`: the nearest rotation to its
/// column directions, the third column flipped (qfac = -1) when the grid is left-handed.
fn qform_rotation(ras: DMat4) -> (DQuat, f32) {
    let m = DMat3::from_mat4(ras);
    let mut cols = [m.x_axis, m.y_axis, m.z_axis].map(|c| c.normalize_or_zero());
    let qfac = if m.determinant() < 0.0 { -1.0 } else { 1.0 };
    cols[2] *= qfac;
    let q = DQuat::from_mat3(&DMat3::from_cols(cols[0], cols[1], cols[2])).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    (q, qfac as f32)
}

/// Maps an OS error to a [`LoadError::Write`] for `path`.
fn write_error(path: &Path) -> impl Fn(std::io::Error) -> LoadError + '_ {
    |source| LoadError::Write {
        path: path.to_path_buf(),
        source,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 x 3 x 2 volume, rotated 30 degrees about z, spacing (0.5, 0.8, 2.5), values 0..24
    /// scaled so that they fit every data type.
    fn sample() -> Volume {
        let rotation = DMat3::from_rotation_z(30f64.to_radians());
        let spacing = DVec3::new(0.5, 0.8, 2.5);
        let affine = DMat4::from_mat3_translation(
            rotation * DMat3::from_diagonal(spacing),
            DVec3::new(-12.5, 40.25, -7.0),
        );
        let data = (0..24).map(|n| n as f32 * 10.0 - 50.0).collect();
        Volume::from_affine([4, 3, 2], affine, data).unwrap()
    }

    fn assert_same_grid(a: &Volume, b: &Volume) {
        assert_eq!(a.dims, b.dims);
        assert!(
            a.index_to_ct.abs_diff_eq(b.index_to_ct, 1e-5),
            "{} vs {}",
            a.index_to_ct,
            b.index_to_ct
        );
        assert!(a.spacing.abs_diff_eq(b.spacing, 1e-5));
    }

    /// Overwrites bytes at `offset` of the (uncompressed) file `path`.
    fn patch(path: &Path, offset: usize, new: &[u8]) {
        let mut bytes = std::fs::read(path).unwrap();
        bytes[offset..offset + new.len()].copy_from_slice(new);
        std::fs::write(path, bytes).unwrap();
    }

    #[test]
    fn round_trip_keeps_grid_and_values() {
        let dir = tempfile::tempdir().unwrap();
        let v = sample();
        for (name, ty) in [
            ("ct.nii", NiftiDataType::F32),
            ("ct.nii.gz", NiftiDataType::I16),
        ] {
            let path = dir.path().join(name);
            write_nifti(&path, &v, ty).unwrap();
            let back = load_nifti(&path).unwrap();
            assert_same_grid(&back, &v);
            assert_eq!(back.data, v.data, "{name}");
        }
        // Unsigned 8-bit clamps negative values to 0.
        let path = dir.path().join("labels.nii");
        write_nifti(&path, &v, NiftiDataType::U8).unwrap();
        let back = load_nifti(&path).unwrap();
        assert_eq!(&back.data[..7], &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 10.0]);
        // No temp file is left beside the outputs.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3);
    }

    #[test]
    fn the_crate_reads_our_header_and_ras_sform() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.nii");
        write_nifti(&path, &sample(), NiftiDataType::I16).unwrap();
        let h = NiftiHeader::from_file(&path).unwrap();
        assert_eq!((h.sform_code, h.qform_code, h.xyzt_units), (1, 1, 2));
        assert_eq!(&h.dim[..4], &[3, 4, 3, 2]);
        assert_eq!(&h.pixdim[1..4], &[0.5, 0.8, 2.5]);
        // LPS origin (-12.5, 40.25, -7) is RAS (12.5, -40.25, -7).
        assert_eq!(
            [h.srow_x[3], h.srow_y[3], h.srow_z[3]],
            [12.5, -40.25, -7.0]
        );
    }

    #[test]
    fn qform_and_pixdim_fallbacks() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.nii");
        // A left-handed grid (k axis mirrored) needs qfac = -1 in the qform.
        let mut v = sample();
        v.index_to_ct.z_axis = -v.index_to_ct.z_axis;
        write_nifti(&path, &v, NiftiDataType::F32).unwrap();
        patch(&path, 254, &0i16.to_le_bytes()); // sform_code = 0: the qform is used
        assert_same_grid(&load_nifti(&path).unwrap(), &v);

        patch(&path, 252, &0i16.to_le_bytes()); // qform_code = 0: pixdim only
        let back = load_nifti(&path).unwrap();
        let expect = DMat4::from_scale(DVec3::new(-0.5, -0.8, 2.5));
        assert!(
            back.index_to_ct.abs_diff_eq(expect, 1e-6),
            "{}",
            back.index_to_ct
        );
    }

    #[test]
    fn scl_slope_and_inter_are_applied() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.nii");
        write_nifti(&path, &sample(), NiftiDataType::I16).unwrap();
        patch(&path, 112, &2f32.to_le_bytes());
        patch(&path, 116, &(-1024f32).to_le_bytes());
        let back = load_nifti(&path).unwrap();
        assert_eq!(back.data[1], 2.0 * -40.0 - 1024.0);
        // A zero slope means the stored values, intercept ignored.
        patch(&path, 112, &0f32.to_le_bytes());
        assert_eq!(load_nifti(&path).unwrap().data[1], -40.0);
    }

    /// Patches `datatype` and `bitpix` of the file at `path`.
    fn patch_type(path: &Path, datatype: i16, bitpix: i16) {
        patch(path, 70, &datatype.to_le_bytes());
        patch(path, 72, &bitpix.to_le_bytes());
    }

    #[test]
    fn float64_and_every_integer_type_load() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.nii");
        let v = sample();
        write_nifti(&path, &v, NiftiDataType::F32).unwrap();
        let header = std::fs::read(&path).unwrap()[..VOX_OFFSET].to_vec();
        let with_data = |datatype: i16, bitpix: i16, data: Vec<u8>| {
            std::fs::write(&path, [header.clone(), data].concat()).unwrap();
            patch_type(&path, datatype, bitpix);
            load_nifti(&path).unwrap().data
        };
        let f64s = v
            .data
            .iter()
            .flat_map(|&x| f64::from(x).to_le_bytes())
            .collect();
        assert_eq!(with_data(64, 64, f64s), v.data);
        let i32s = v
            .data
            .iter()
            .flat_map(|&x| (x as i32).to_le_bytes())
            .collect();
        assert_eq!(with_data(8, 32, i32s), v.data);
        let i64s = v
            .data
            .iter()
            .flat_map(|&x| (x as i64).to_le_bytes())
            .collect();
        assert_eq!(with_data(1024, 64, i64s), v.data);
        let u16s = (0..24u16).flat_map(|x| (x * 1000).to_le_bytes()).collect();
        assert_eq!(with_data(512, 16, u16s)[23], 23000.0);
    }

    #[test]
    fn unsupported_or_inconsistent_datatypes_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.nii");
        let full = {
            write_nifti(&path, &sample(), NiftiDataType::F32).unwrap();
            // Room for 24 voxels of up to 16 bytes, so that no case fails on a short file.
            [std::fs::read(&path).unwrap(), vec![0; 24 * 12]].concat()
        };
        // (datatype, bitpix, what the message must say).
        let cases = [
            (16, 16, "bitpix is 16"),  // float32 declared 16 bits
            (4, 32, "bitpix is 32"),   // int16 declared 32 bits
            (2, 0, "bitpix is 0"),     // uint8 declared 0 bits
            (32, 64, "Complex64"),     // complex float32 pairs
            (1792, 128, "Complex128"), // complex float64 pairs
            (128, 24, "Rgb24"),        // RGB
            (2304, 32, "Rgba32"),      // RGBA
            (1536, 128, "Float128"),   // long double
            (1, 1, "unknown"),         // binary (1 bit per voxel)
            (7, 16, "unknown"),        // no such code
        ];
        for (datatype, bitpix, expect) in cases {
            std::fs::write(&path, &full).unwrap();
            patch_type(&path, datatype, bitpix);
            let err = load_nifti(&path).unwrap_err();
            let LoadError::Format {
                path: named,
                reason,
            } = &err
            else {
                panic!("datatype {datatype}: {err:?}");
            };
            assert_eq!(named, &path);
            assert!(reason.contains(expect), "datatype {datatype}: {reason}");
        }
    }

    #[test]
    fn bad_files_are_errors_not_panics() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ct.nii");
        write_nifti(&path, &sample(), NiftiDataType::F32).unwrap();
        let full = std::fs::read(&path).unwrap();

        std::fs::write(&path, &full[..full.len() - 10]).unwrap();
        assert!(matches!(load_nifti(&path), Err(LoadError::Format { .. })));
        std::fs::write(&path, &full[..200]).unwrap();
        assert!(matches!(load_nifti(&path), Err(LoadError::Format { .. })));

        // Four dimensions with dim[4] = 2.
        std::fs::write(&path, &full).unwrap();
        patch(&path, 40, &4i16.to_le_bytes());
        patch(&path, 48, &2i16.to_le_bytes());
        let Err(LoadError::Format { reason, .. }) = load_nifti(&path) else {
            panic!("4D accepted");
        };
        assert!(reason.contains("only 3D"), "{reason}");

        // A header claiming 2048 x 2048 x 1024 (16 GiB as f32) with no data behind it.
        let header = nifti_header(
            DMat4::IDENTITY,
            DVec3::ONE,
            [2048, 2048, 1024],
            NiftiDataType::I16,
        );
        std::fs::write(&path, header).unwrap();
        assert!(matches!(
            load_nifti(&path),
            Err(LoadError::VolumeSize { .. })
        ));

        // Corrupt gzip: flip bytes inside the deflate stream.
        let gz = dir.path().join("ct.nii.gz");
        write_nifti(&gz, &sample(), NiftiDataType::F32).unwrap();
        let mut bytes = std::fs::read(&gz).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid..mid + 8].iter_mut().for_each(|b| *b ^= 0xa5);
        std::fs::write(&gz, bytes).unwrap();
        assert!(matches!(load_nifti(&gz), Err(LoadError::Format { .. })));

        assert!(matches!(
            load_nifti(&dir.path().join("missing.nii")),
            Err(LoadError::Read { .. })
        ));
    }
}
