//! CT from a folder of single-frame DICOM slices (dicom-rs): slices sorted along the slice
//! normal by Image Position (Patient), Rescale Slope/Intercept applied (values in HU),
//! orientation from Image Orientation (Patient); produces the DICOM LPS frame in mm.
//!
//! Convention produced: voxel `(i, j, k)` is column `i`, row `j` of the `k`-th slice in
//! ascending order of `IPP . n`, where `n = row cosine x column cosine` (the first three and
//! last three numbers of Image Orientation (Patient)). The affine's columns are
//! `row cosine * column spacing` (PixelSpacing\[1\]), `column cosine * row spacing`
//! (PixelSpacing\[0\]) and `(IPP_last - IPP_first) / (slices - 1)`; its translation is the IPP of
//! the first slice, i.e. the centre of its first transmitted pixel. Taking the slice step from
//! the positions themselves keeps a gantry-tilted series (slices shifted in-plane) exact: the
//! affine is then sheared rather than wrong.
//!
//! Which files are read: every regular file directly in the folder (no recursion) that carries
//! the DICOM Part 10 marker `DICM` at byte 128. Other files (notes, thumbnails, files without
//! a preamble) are skipped silently, and so is a `DICOMDIR` (Media Storage Directory Storage),
//! which indexes a series but holds no slice. A file that has the marker but cannot be parsed
//! or decoded is an error naming it: it is most likely a slice that was cut short; so is a
//! `.dcm` file without the marker (cut short or overwritten at the start), which would
//! otherwise leave its slice out unsaid.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use dicom_dictionary_std::{tags, uids};
use dicom_object::mem::InMemElement;
use dicom_object::{DefaultDicomObject, OpenFileOptions, Tag};
use dicom_pixeldata::PixelDecoder;
use glam::{DMat4, DVec3};
use rayon::prelude::*;

use super::dicom_lengths::check_value_lengths;
use crate::error::LoadError;
use crate::io::frames::has_dcm_extension;
use crate::model::Volume;
use crate::model::volume::checked_voxel_count;

/// Image Orientation (Patient) cosines of two slices closer than this are the same orientation.
const ORIENTATION_TOLERANCE: f64 = 1e-4;

/// Two slices whose positions along the normal differ by less than this (mm) are duplicates.
const DUPLICATE_TOLERANCE_MM: f64 = 1e-3;

/// A gap larger than this multiple of the median slice step means slices are missing.
const MISSING_SLICE_FACTOR: f64 = 1.5;

/// A step further than this fraction from the median (and not a missing slice) is uneven.
const UNEVEN_TOLERANCE: f64 = 0.05;

/// Loads the DICOM CT series in folder `dir` (every readable DICOM file in it that belongs to
/// the one series present). Errors for missing, duplicated or unevenly spaced slices, mixed
/// series, mixed slice sizes and unreadable files, naming the file.
///
/// The result's values are HU (stored value times Rescale Slope plus Rescale Intercept) and
/// its affine maps voxel index to DICOM LPS mm (see the module documentation for the axes).
pub fn load_dicom_series(dir: &Path) -> Result<Volume, LoadError> {
    let mut slices = read_headers(dir)?;
    let Some((reference, rest)) = slices.split_first() else {
        return Err(LoadError::format(
            dir,
            "no DICOM files (with the DICM marker) in folder",
        ));
    };
    for s in rest {
        check_consistent(reference, s)?;
    }
    if rest.is_empty() {
        return Err(LoadError::format(
            &reference.path,
            "the series has a single slice; a CT volume needs at least two",
        ));
    }
    let normal = slice_normal(reference)?;
    slices.sort_by(|a, b| a.ipp.dot(normal).total_cmp(&b.ipp.dot(normal)));
    check_spacing(&slices, normal)?;

    let (first, last) = (&slices[0], &slices[slices.len() - 1]);
    let (rows, cols) = (usize::from(first.rows), usize::from(first.cols));
    let dims = [cols, rows, slices.len()];
    checked_voxel_count(dims).map_err(|e| LoadError::volume_size(dir, e))?;
    let step = (last.ipp - first.ipp) / (slices.len() - 1) as f64;
    let affine = DMat4::from_cols(
        (first.row_cos * first.pixel_spacing[1]).extend(0.0),
        (first.col_cos * first.pixel_spacing[0]).extend(0.0),
        step.extend(0.0),
        first.ipp.extend(1.0),
    );

    let mut data = vec![0f32; cols * rows * slices.len()];
    data.par_chunks_mut(cols * rows)
        .zip(&slices)
        .try_for_each(|(out, slice)| decode_slice(slice, out))?;
    Volume::from_affine(dims, affine, data).map_err(|e| LoadError::volume_size(dir, e))
}

/// What one slice's header says about its place in the volume.
#[derive(Debug)]
struct SliceHeader {
    path: PathBuf,
    series_uid: String,
    rows: u16,
    cols: u16,
    /// Image Position (Patient): LPS mm of the centre of the first transmitted pixel.
    ipp: DVec3,
    /// Direction (LPS) in which the column index grows, along a row.
    row_cos: DVec3,
    /// Direction (LPS) in which the row index grows, down a column.
    col_cos: DVec3,
    /// Pixel Spacing as stored: \[between rows, between columns\] in mm.
    pixel_spacing: [f64; 2],
}

/// Reads the headers (everything before Pixel Data) of the DICOM files in `dir`, in name order.
fn read_headers(dir: &Path) -> Result<Vec<SliceHeader>, LoadError> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| LoadError::read(dir, e))? {
        let path = entry.map_err(|e| LoadError::read(dir, e))?.path();
        if path.is_file() {
            files.push(path);
        }
    }
    files.sort();
    let mut slices = Vec::new();
    for path in files {
        if !has_dicm_marker(&path)? {
            if has_dcm_extension(&path) {
                return Err(LoadError::format(
                    &path,
                    "not a DICOM Part 10 file (no DICM marker at byte 128): truncated or corrupt?",
                ));
            }
            continue;
        }
        check_value_lengths(&path)?;
        let obj = OpenFileOptions::new()
            .read_until(tags::PIXEL_DATA)
            .open_file(&path)
            .map_err(|e| LoadError::format(&path, format!("unreadable DICOM file: {e}")))?;
        let class = obj.meta().media_storage_sop_class_uid();
        if class.trim_end_matches('\0') == uids::MEDIA_STORAGE_DIRECTORY_STORAGE {
            continue;
        }
        slices.push(slice_header(&path, &obj)?);
    }
    Ok(slices)
}

/// Whether `path` has the DICOM Part 10 marker `DICM` after its 128-byte preamble.
fn has_dicm_marker(path: &Path) -> Result<bool, LoadError> {
    let mut head = [0u8; 132];
    let mut file = File::open(path).map_err(|e| LoadError::read(path, e))?;
    match file.read_exact(&mut head) {
        Ok(()) => Ok(&head[128..] == b"DICM"),
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Ok(false),
        Err(e) => Err(LoadError::read(path, e)),
    }
}

/// Extracts the geometry of one slice, refusing multi-frame or colour images.
fn slice_header(path: &Path, obj: &DefaultDicomObject) -> Result<SliceHeader, LoadError> {
    let element = |tag: Tag, name: &str| -> Result<&InMemElement, LoadError> {
        obj.element(tag)
            .map_err(|_| LoadError::format(path, format!("missing {name}")))
    };
    let floats = |tag: Tag, name: &str, n: usize| -> Result<Vec<f64>, LoadError> {
        let v = element(tag, name)?
            .to_multi_float64()
            .map_err(|e| LoadError::format(path, format!("bad {name}: {e}")))?;
        if v.len() != n || v.iter().any(|x| !x.is_finite()) {
            return Err(LoadError::format(
                path,
                format!("{name} must be {n} finite numbers, found {v:?}"),
            ));
        }
        Ok(v)
    };
    let uint = |tag: Tag, name: &str| -> Result<u16, LoadError> {
        element(tag, name)?
            .to_int::<u16>()
            .map_err(|e| LoadError::format(path, format!("bad {name}: {e}")))
    };
    let frames = match obj.element_opt(tags::NUMBER_OF_FRAMES) {
        Ok(Some(e)) => e.to_int::<u32>().unwrap_or(1),
        _ => 1,
    };
    if frames != 1 {
        return Err(LoadError::format(
            path,
            format!("multi-frame image ({frames} frames) in a slice series"),
        ));
    }
    let samples = match obj.element_opt(tags::SAMPLES_PER_PIXEL) {
        Ok(Some(e)) => e.to_int::<u16>().unwrap_or(1),
        _ => 1,
    };
    if samples != 1 {
        return Err(LoadError::format(
            path,
            format!("{samples} samples per pixel; a CT slice is greyscale"),
        ));
    }
    let series_uid = match obj.element_opt(tags::SERIES_INSTANCE_UID) {
        Ok(Some(e)) => e
            .to_str()
            .map(|s| s.trim_end_matches(['\0', ' ']).to_string())
            .unwrap_or_default(),
        _ => String::new(),
    };
    let ipp = floats(tags::IMAGE_POSITION_PATIENT, "Image Position (Patient)", 3)?;
    let iop = floats(
        tags::IMAGE_ORIENTATION_PATIENT,
        "Image Orientation (Patient)",
        6,
    )?;
    let spacing = floats(tags::PIXEL_SPACING, "Pixel Spacing", 2)?;
    if spacing.iter().any(|&s| s <= 0.0) {
        return Err(LoadError::format(
            path,
            format!("Pixel Spacing must be positive, found {spacing:?}"),
        ));
    }
    Ok(SliceHeader {
        path: path.to_path_buf(),
        series_uid,
        rows: uint(tags::ROWS, "Rows")?,
        cols: uint(tags::COLUMNS, "Columns")?,
        ipp: DVec3::new(ipp[0], ipp[1], ipp[2]),
        row_cos: DVec3::new(iop[0], iop[1], iop[2]),
        col_cos: DVec3::new(iop[3], iop[4], iop[5]),
        pixel_spacing: [spacing[0], spacing[1]],
    })
}

/// Checks that slice `s` belongs to the same series and grid as `first`.
fn check_consistent(first: &SliceHeader, s: &SliceHeader) -> Result<(), LoadError> {
    let other = first.path.display();
    if s.series_uid != first.series_uid {
        return Err(LoadError::format(
            &s.path,
            format!(
                "Series Instance UID {:?} differs from {:?} of {other}: the folder mixes series; \
                 put one series per folder",
                s.series_uid, first.series_uid
            ),
        ));
    }
    if (s.rows, s.cols) != (first.rows, first.cols) {
        return Err(LoadError::format(
            &s.path,
            format!(
                "slice is {} x {} (rows x columns) but {other} is {} x {}",
                s.rows, s.cols, first.rows, first.cols
            ),
        ));
    }
    let same_orientation = s.row_cos.abs_diff_eq(first.row_cos, ORIENTATION_TOLERANCE)
        && s.col_cos.abs_diff_eq(first.col_cos, ORIENTATION_TOLERANCE);
    if !same_orientation {
        return Err(LoadError::format(
            &s.path,
            format!("Image Orientation (Patient) differs from that of {other}"),
        ));
    }
    let spacing_tol = 1e-4 * first.pixel_spacing[0].max(first.pixel_spacing[1]);
    if (s.pixel_spacing[0] - first.pixel_spacing[0]).abs() > spacing_tol
        || (s.pixel_spacing[1] - first.pixel_spacing[1]).abs() > spacing_tol
    {
        return Err(LoadError::format(
            &s.path,
            format!(
                "Pixel Spacing {:?} differs from {:?} of {other}",
                s.pixel_spacing, first.pixel_spacing
            ),
        ));
    }
    Ok(())
}

/// The unit slice normal `row cosine x column cosine`; errors unless the cosines are unit and
/// orthogonal (to 1e-3).
fn slice_normal(s: &SliceHeader) -> Result<DVec3, LoadError> {
    let unit = |v: DVec3| (v.length() - 1.0).abs() < 1e-3;
    if !unit(s.row_cos) || !unit(s.col_cos) || s.row_cos.dot(s.col_cos).abs() > 1e-3 {
        return Err(LoadError::format(
            &s.path,
            format!(
                "Image Orientation (Patient) {} {} is not two orthogonal unit vectors",
                s.row_cos, s.col_cos
            ),
        ));
    }
    Ok(s.row_cos.cross(s.col_cos).normalize())
}

/// Checks the sorted slices for duplicates, missing slices and uneven steps along `normal`.
fn check_spacing(slices: &[SliceHeader], normal: DVec3) -> Result<(), LoadError> {
    let steps: Vec<f64> = slices
        .windows(2)
        .map(|w| (w[1].ipp - w[0].ipp).dot(normal))
        .collect();
    for (w, &step) in slices.windows(2).zip(&steps) {
        if step < DUPLICATE_TOLERANCE_MM {
            return Err(LoadError::format(
                &w[1].path,
                format!(
                    "duplicated slice: same position {} as {}",
                    w[1].ipp,
                    w[0].path.display()
                ),
            ));
        }
    }
    let mut sorted = steps.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    for (w, &step) in slices.windows(2).zip(&steps) {
        if step > MISSING_SLICE_FACTOR * median {
            return Err(LoadError::format(
                &w[1].path,
                format!(
                    "missing slice: gap of {step:.3} mm after {} where the slice step is \
                     {median:.3} mm",
                    w[0].path.display()
                ),
            ));
        }
        if (step - median).abs() > UNEVEN_TOLERANCE * median {
            return Err(LoadError::format(
                &w[1].path,
                format!(
                    "uneven slice spacing: {step:.3} mm after {} where the slice step is \
                     {median:.3} mm",
                    w[0].path.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Decodes the pixels of one slice into `out` (row-major, HU after the modality rescale).
fn decode_slice(slice: &SliceHeader, out: &mut [f32]) -> Result<(), LoadError> {
    let path = &slice.path;
    let obj = dicom_object::open_file(path)
        .map_err(|e| LoadError::format(path, format!("unreadable DICOM file: {e}")))?;
    // dicom-pixeldata's default conversion applies the Modality LUT, i.e. Rescale Slope and
    // Intercept, so these values are HU for CT.
    let cannot = |e: &dyn std::fmt::Display| {
        LoadError::format(path, format!("cannot decode pixel data: {e}"))
    };
    let pixels = obj.decode_pixel_data().map_err(|e| cannot(&e))?;
    check_bits(path, pixels.bits_allocated(), pixels.bits_stored())?;
    let values: Vec<f32> = pixels.to_vec().map_err(|e| cannot(&e))?;
    if values.len() != out.len() {
        return Err(LoadError::format(
            path,
            format!(
                "pixel data holds {} values, expected {} x {}",
                values.len(),
                slice.rows,
                slice.cols
            ),
        ));
    }
    out.copy_from_slice(&values);
    Ok(())
}

/// Refuses bit depths other than 8 or 16 allocated bits holding 1 to that many stored bits
/// (dicom-pixeldata's rescale table has `2^BitsStored` entries and panics beyond 32).
fn check_bits(path: &Path, allocated: u16, stored: u16) -> Result<(), LoadError> {
    if matches!(allocated, 8 | 16) && (1..=allocated).contains(&stored) {
        return Ok(());
    }
    Err(LoadError::format(
        path,
        format!(
            "BitsAllocated {allocated}, BitsStored {stored}: CT slices of 8 or 16 bits \
             allocated holding 1 to that many stored bits are read"
        ),
    ))
}

#[cfg(test)]
mod tests {
    use dicom_core::{DataElement, PrimitiveValue, VR};
    use dicom_object::{FileMetaTableBuilder, InMemDicomObject};

    use super::*;

    /// Pixel Spacing of the synthetic slices: 0.5 mm between rows, 0.8 mm between columns.
    const SPACING: &str = "0.5\\0.8";
    /// Rows turned 30 degrees about z: row cosine (cos, sin, 0), column cosine (-sin, cos, 0).
    const IOP: [f64; 6] = [
        0.866_025_403_784_438_6,
        0.5,
        0.0,
        -0.5,
        0.866_025_403_784_438_6,
        0.0,
    ];

    /// One synthetic CT slice: 16-bit signed, slope 2, intercept -1024, explicit VR LE.
    struct Slice<'a> {
        series: &'a str,
        ipp: [f64; 3],
        rows: u16,
        cols: u16,
        stored: Vec<i16>,
    }

    impl Slice<'_> {
        fn new(z: f64, rows: u16, cols: u16) -> Self {
            let stored = (0..rows as usize * cols as usize)
                .map(|n| (n as i16) + (z * 10.0) as i16)
                .collect();
            Slice {
                series: "1.2.3.4",
                ipp: [-10.0, 20.0, z],
                rows,
                cols,
                stored,
            }
        }

        fn write(&self, path: &Path) {
            let ds = |v: &[f64]| {
                v.iter()
                    .map(|x| x.to_string())
                    .collect::<Vec<_>>()
                    .join("\\")
            };
            let instance = format!("{}.{}", self.series, path.file_name().unwrap().len());
            let mut obj = InMemDicomObject::new_empty();
            obj.put_str(tags::SOP_CLASS_UID, VR::UI, uids::CT_IMAGE_STORAGE);
            obj.put_str(tags::SOP_INSTANCE_UID, VR::UI, instance.clone());
            obj.put_str(tags::MODALITY, VR::CS, "CT");
            obj.put_str(tags::SERIES_INSTANCE_UID, VR::UI, self.series);
            obj.put_str(tags::IMAGE_POSITION_PATIENT, VR::DS, ds(&self.ipp));
            obj.put_str(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, ds(&IOP));
            obj.put_str(tags::PIXEL_SPACING, VR::DS, SPACING);
            obj.put_str(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2");
            obj.put_str(tags::RESCALE_SLOPE, VR::DS, "2");
            obj.put_str(tags::RESCALE_INTERCEPT, VR::DS, "-1024");
            for (tag, value) in [
                (tags::ROWS, self.rows),
                (tags::COLUMNS, self.cols),
                (tags::SAMPLES_PER_PIXEL, 1),
                (tags::BITS_ALLOCATED, 16),
                (tags::BITS_STORED, 16),
                (tags::HIGH_BIT, 15),
                (tags::PIXEL_REPRESENTATION, 1),
            ] {
                obj.put_element(DataElement::new(tag, VR::US, PrimitiveValue::from(value)));
            }
            let bytes: Vec<u8> = self.stored.iter().flat_map(|v| v.to_le_bytes()).collect();
            obj.put_element(DataElement::new(
                tags::PIXEL_DATA,
                VR::OW,
                PrimitiveValue::from(bytes),
            ));
            let meta = FileMetaTableBuilder::new()
                .media_storage_sop_class_uid(uids::CT_IMAGE_STORAGE)
                .media_storage_sop_instance_uid(instance)
                .transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN);
            obj.with_meta(meta).unwrap().write_to_file(path).unwrap();
        }
    }

    /// Writes `slices` as `slice<n>.dcm` into a new temp folder.
    fn series(slices: &[Slice]) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        for (n, s) in slices.iter().enumerate() {
            s.write(&dir.path().join(format!("slice{n}.dcm")));
        }
        dir
    }

    fn reason(e: LoadError) -> String {
        match e {
            LoadError::Format { path, reason } => format!("{}: {reason}", path.display()),
            other => panic!("expected a format error, got {other:?}"),
        }
    }

    #[test]
    fn known_geometry_gives_lps_affine_and_hu() {
        // Written out of order (z = 5, -1, 2) so that sorting along the normal is exercised.
        let dir = series(&[
            Slice::new(5.0, 3, 4),
            Slice::new(-1.0, 3, 4),
            Slice::new(2.0, 3, 4),
        ]);
        std::fs::write(dir.path().join("README.txt"), "not dicom").unwrap();
        let v = load_dicom_series(dir.path()).unwrap();
        assert_eq!(v.dims, [4, 3, 3]);
        // Column i: row cosine * column spacing (0.8); j: column cosine * row spacing (0.5);
        // k: 3 mm along z; origin: IPP of the lowest slice.
        let expect = DMat4::from_cols_array_2d(&[
            [0.8 * IOP[0], 0.8 * IOP[1], 0.0, 0.0],
            [0.5 * IOP[3], 0.5 * IOP[4], 0.0, 0.0],
            [0.0, 0.0, 3.0, 0.0],
            [-10.0, 20.0, -1.0, 1.0],
        ]);
        assert!(v.index_to_ct.abs_diff_eq(expect, 1e-9), "{}", v.index_to_ct);
        assert!(v.spacing.abs_diff_eq(DVec3::new(0.8, 0.5, 3.0), 1e-9));
        // Voxel (i=3, j=2) of slice k=0 (z=-1): stored 2*4+3 + (-10) = 1, HU = 2*1 - 1024.
        assert_eq!(v.get(3, 2, 0), -1022.0);
        // Slice k=2 is z=5: stored n + 50.
        assert_eq!(v.get(1, 0, 2), 2.0 * 51.0 - 1024.0);
    }

    #[test]
    fn missing_slice_and_uneven_spacing_are_reported() {
        let dir = series(&[
            Slice::new(0.0, 2, 2),
            Slice::new(1.0, 2, 2),
            Slice::new(2.0, 2, 2),
            Slice::new(4.0, 2, 2),
        ]);
        let msg = reason(load_dicom_series(dir.path()).unwrap_err());
        assert!(
            msg.contains("missing slice") && msg.contains("slice3.dcm"),
            "{msg}"
        );
    }

    #[test]
    fn duplicated_slice_is_reported() {
        let dir = series(&[
            Slice::new(0.0, 2, 2),
            Slice::new(1.0, 2, 2),
            Slice::new(1.0, 2, 2),
        ]);
        let msg = reason(load_dicom_series(dir.path()).unwrap_err());
        assert!(msg.contains("duplicated slice"), "{msg}");
    }

    #[test]
    fn mixed_sizes_and_series_are_reported() {
        let dir = series(&[Slice::new(0.0, 2, 2), Slice::new(1.0, 2, 3)]);
        let msg = reason(load_dicom_series(dir.path()).unwrap_err());
        assert!(msg.contains("slice1.dcm") && msg.contains("2 x 3"), "{msg}");

        let other = Slice {
            series: "9.9",
            ..Slice::new(1.0, 2, 2)
        };
        let dir = series(&[Slice::new(0.0, 2, 2), other]);
        let msg = reason(load_dicom_series(dir.path()).unwrap_err());
        assert!(msg.contains("mixes series"), "{msg}");
    }

    #[test]
    fn corrupt_file_and_empty_folder_are_reported() {
        let dir = series(&[Slice::new(0.0, 8, 8), Slice::new(1.0, 8, 8)]);
        let bad = dir.path().join("slice1.dcm");
        let bytes = std::fs::read(&bad).unwrap();
        std::fs::write(&bad, &bytes[..bytes.len() - 40]).unwrap();
        let msg = reason(load_dicom_series(dir.path()).unwrap_err());
        assert!(msg.contains("slice1.dcm"), "{msg}");

        let empty = tempfile::tempdir().unwrap();
        std::fs::write(empty.path().join("notes.txt"), "hello").unwrap();
        let msg = reason(load_dicom_series(empty.path()).unwrap_err());
        assert!(msg.contains("no DICOM files"), "{msg}");

        let missing = empty.path().join("nope");
        assert!(matches!(
            load_dicom_series(&missing),
            Err(LoadError::Read { .. })
        ));
    }

    #[test]
    fn a_dcm_file_cut_before_its_marker_is_reported_not_skipped() {
        let slices = [0.0, 1.0, 2.0].map(|z| Slice::new(z, 4, 4));
        let dir = series(&slices);
        let first = dir.path().join("slice0.dcm");
        let bytes = std::fs::read(&first).unwrap();
        std::fs::write(&first, &bytes[..100]).unwrap();
        let msg = reason(load_dicom_series(dir.path()).unwrap_err());
        assert!(msg.contains("slice0.dcm") && msg.contains("DICM"), "{msg}");
    }

    #[test]
    fn bits_stored_out_of_range_is_an_error_not_a_panic() {
        let dir = series(&[Slice::new(0.0, 8, 8), Slice::new(1.0, 8, 8)]);
        let bad = dir.path().join("slice1.dcm");
        let bytes = std::fs::read(&bad).unwrap();
        // BitsStored (0028,0101), VR US: its value follows the 8-byte header.
        let at = bytes
            .windows(6)
            .position(|w| w == b"\x28\x00\x01\x01US")
            .unwrap()
            + 8;
        for stored in [0u16, 40] {
            let mut patched = bytes.clone();
            patched[at..at + 2].copy_from_slice(&stored.to_le_bytes());
            std::fs::write(&bad, &patched).unwrap();
            let msg = reason(load_dicom_series(dir.path()).unwrap_err());
            assert!(
                msg.contains("slice1.dcm") && msg.contains(&format!("BitsStored {stored}")),
                "{msg}"
            );
        }
    }

    #[test]
    fn huge_series_is_refused_before_decoding() {
        // 65535 x 65535 pixels per slice claimed in the header, with only 8 bytes of pixels:
        // the size check must fire before any pixel is decoded or allocated.
        let huge = |z| Slice {
            stored: vec![0; 4],
            ..Slice::new(z, u16::MAX, u16::MAX)
        };
        let dir = series(&[huge(0.0), huge(1.0)]);
        assert!(matches!(
            load_dicom_series(dir.path()),
            Err(LoadError::VolumeSize { .. })
        ));
    }
}
