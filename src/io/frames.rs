//! Opens the frames of one view from a path: a folder of TIFF/PNG files, a multi-frame DICOM
//! file, a video (through ffmpeg) or a Phantom `.cine`; and the checks every study loader makes on its views together: at least
//! [`MIN_VIEWS`] of them, and frames that pair up (same count, numbers stepping alike).

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::LoadError;
use crate::io::cine::{CineFrames, is_cine_name};
use crate::io::dicom_frames::DicomFrames;
use crate::io::image_sequence::ImageFolder;
use crate::io::video::{VideoFrames, is_video_name};
use crate::model::xray::DEFAULT_CACHE_FRAMES;
use crate::model::{FrameSource, View, XraySequence};

/// Opens `path` as an X-ray sequence with the default frame cache
/// ([`DEFAULT_CACHE_FRAMES`]): a folder becomes an [`ImageFolder`], a `.cine` a
/// [`CineFrames`], an `.avi`/`.mp4`/`.mov`/`.mkv` a [`VideoFrames`] (decoded by ffmpeg), a
/// file with the DICOM preamble (`DICM` at byte 128) or a `.dcm` extension a [`DicomFrames`].
/// Anything else is an error naming the path.
pub fn open_frames(path: &Path) -> Result<XraySequence, LoadError> {
    let metadata = std::fs::metadata(path).map_err(|e| LoadError::read(path, e))?;
    let source: Box<dyn FrameSource> = if metadata.is_dir() {
        Box::new(ImageFolder::open(path)?)
    } else if is_cine_name(path) {
        Box::new(CineFrames::open(path)?)
    } else if is_video_name(path) {
        Box::new(VideoFrames::open(path)?)
    } else if has_dcm_extension(path) || has_dicom_preamble(path)? {
        Box::new(DicomFrames::open(path)?)
    } else {
        return Err(LoadError::format(
            path,
            "X-ray frames must be a folder of TIFF/PNG images, a multi-frame DICOM file, a \
             video (.avi, .mp4, .mov, .mkv) or a Phantom .cine",
        ));
    };
    Ok(XraySequence::new(source, DEFAULT_CACHE_FRAMES))
}

/// The fewest views a study may have: one view cannot place a bone in depth; two (biplane)
/// or more (multi-plane, as Autoscoper allows) calibrated views can be tracked.
pub const MIN_VIEWS: usize = 2;

/// Refuses a study file `file` whose views (named `names`) are fewer than [`MIN_VIEWS`].
pub fn check_view_count<S: AsRef<str>>(file: &Path, names: &[S]) -> Result<(), LoadError> {
    if names.len() >= MIN_VIEWS {
        return Ok(());
    }
    let views = match names {
        [] => "no views".to_string(),
        [one] => format!("one view ({})", one.as_ref()),
        _ => format!("{} views", names.len()),
    };
    Err(LoadError::format(
        file,
        format!(
            "the study has {views}: tracking needs {MIN_VIEWS} or more calibrated views \
             (biplane or multi-plane), one view cannot place a bone in depth"
        ),
    ))
}

/// One view's frames as [`check_views_pair`] sees them.
pub struct ViewFrames<'a> {
    /// The view's name.
    pub name: &'a str,
    /// Its image folder or multi-frame file.
    pub path: &'a Path,
    /// Its frames.
    pub frames: &'a XraySequence,
}

impl<'a> ViewFrames<'a> {
    /// The frames of `views`, read from `folders` (one per view, in the same order).
    pub fn of(views: &'a [View], folders: &'a [PathBuf]) -> Vec<Self> {
        views
            .iter()
            .zip(folders)
            .map(|(v, path)| Self {
                name: &v.name,
                path,
                frames: &v.images,
            })
            .collect()
    }
}

/// Checks that frame `k` of every view of the study file `file` is the same instant: when the
/// views are numbered image sequences their numbers must step alike from each view's first
/// (a number missing from some views only is an error naming it; a gap every view shares is
/// fine), and every view must have the same number of frames. Errors name `file`, the views
/// and their folders.
pub fn check_views_pair(file: &Path, views: &[ViewFrames<'_>]) -> Result<(), LoadError> {
    let Some((first, rest)) = views.split_first() else {
        return Ok(());
    };
    for view in rest {
        check_numbers_pair(file, first, view)?;
        let (a, b) = (first.frames.len(), view.frames.len());
        if a != b {
            return Err(LoadError::format(
                file,
                format!(
                    "view {} ({}) has {b} frames but view {} ({}) has {a}: every view must \
                     have the same number of frames",
                    view.name,
                    view.path.display(),
                    first.name,
                    first.path.display()
                ),
            ));
        }
    }
    Ok(())
}

/// The numbered-sequence part of [`check_views_pair`] for views `a` and `b`.
fn check_numbers_pair(
    file: &Path,
    a: &ViewFrames<'_>,
    b: &ViewFrames<'_>,
) -> Result<(), LoadError> {
    let (Some(na), Some(nb)) = (a.frames.frame_numbers(), b.frames.frame_numbers()) else {
        return Ok(());
    };
    let step = |n: &[u64], i: usize| n[i] - n[0];
    let Some(i) = (1..na.len().min(nb.len())).find(|&i| step(&na, i) != step(&nb, i)) else {
        return Ok(());
    };
    // The view whose numbers jumped further lacks the other's next number.
    let (gap, numbers, full, missing_step) = if step(&nb, i) > step(&na, i) {
        (b, &nb, a, step(&na, i))
    } else {
        (a, &na, b, step(&nb, i))
    };
    Err(LoadError::format(
        file,
        format!(
            "view {} ({}) has no frame numbered {}: {} is followed by {}, while view {} has \
             {}; the views' frames would not pair up (add the frame, or leave it out of every \
             view)",
            gap.name,
            gap.path.display(),
            numbers[0] + missing_step,
            gap.frames.describe(i - 1),
            gap.frames.describe(i),
            full.name,
            full.frames.describe(i)
        ),
    ))
}

/// Whether `path` ends in `.dcm` (any case).
pub(crate) fn has_dcm_extension(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("dcm"))
}

/// Whether the file starts with the 128-byte DICOM preamble and the `DICM` magic (Part 10
/// files often have no extension at all).
fn has_dicom_preamble(path: &Path) -> Result<bool, LoadError> {
    let mut head = Vec::with_capacity(132);
    std::fs::File::open(path)
        .and_then(|f| f.take(132).read_to_end(&mut head))
        .map_err(|e| LoadError::read(path, e))?;
    Ok(head.get(128..132) == Some(b"DICM".as_slice()))
}

/// Writes 4x2 16-bit PNG frames called `names` into `dir` (created), for loader tests.
#[cfg(test)]
pub(crate) fn write_test_frames(dir: &Path, names: &[&str]) {
    std::fs::create_dir_all(dir).unwrap();
    for name in names {
        crate::io::image_sequence::write_png16(&dir.join(name), 4, 2, &[100; 8]).unwrap();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::image_sequence::write_png16;

    #[test]
    fn one_view_is_refused_naming_the_file_and_the_view() {
        let err = check_view_count(Path::new("trial/study.json"), &["AP"])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("trial/study.json") && err.contains("one view (AP)"),
            "{err}"
        );
        assert!(err.contains("2 or more calibrated views"), "{err}");
        assert!(check_view_count(Path::new("s.json"), &["AP", "LAT", "OBL"]).is_ok());
    }

    #[test]
    fn frame_numbers_must_step_alike_in_every_view() {
        let dir = tempfile::tempdir().unwrap();
        let open = |name: &str, files: &[&str]| {
            let path = dir.path().join(name);
            write_test_frames(&path, files);
            (path.clone(), open_frames(&path).unwrap())
        };
        let ap = open("ap", &["ap_0001.png", "ap_0002.png", "ap_0003.png"]);
        // LAT lost 0002 but has one more at the end: the counts agree, the pairs do not.
        let lat = open("lat", &["lat_0001.png", "lat_0003.png", "lat_0004.png"]);
        // Numbers that start elsewhere but step alike pair up.
        let obl = open("obl", &["obl_0011.png", "obl_0012.png", "obl_0013.png"]);
        fn view<'a>(name: &'a str, (path, frames): &'a (PathBuf, XraySequence)) -> ViewFrames<'a> {
            ViewFrames { name, path, frames }
        }
        // The same gap in every view (as in the Autoscoper wrist sample's 0002, 0099) is fine.
        let cam1 = open("cam01", &["c1.0002.png", "c1.0099.png"]);
        let cam2 = open("cam02", &["c2.0002.png", "c2.0099.png"]);
        let study = Path::new("study.json");
        assert!(check_views_pair(study, &[view("AP", &ap), view("OBL", &obl)]).is_ok());
        assert!(check_views_pair(study, &[view("c1", &cam1), view("c2", &cam2)]).is_ok());
        for views in [
            [view("AP", &ap), view("LAT", &lat)],
            [view("LAT", &lat), view("AP", &ap)],
        ] {
            let err = check_views_pair(study, &views).unwrap_err().to_string();
            assert!(
                err.contains("study.json")
                    && err.contains("view LAT")
                    && err.contains("no frame numbered 2")
                    && err.contains("lat_0001.png is followed by")
                    && err.contains("lat_0003.png")
                    && err.contains("view AP has")
                    && err.contains("ap_0002.png"),
                "{err}"
            );
        }
    }

    #[test]
    fn views_with_different_frame_counts_are_refused_naming_both() {
        let dir = tempfile::tempdir().unwrap();
        let (ap, lat) = (dir.path().join("ap"), dir.path().join("lat"));
        write_test_frames(&ap, &["a1.png", "a2.png", "a3.png"]);
        write_test_frames(&lat, &["l1.png", "l2.png"]);
        let (ap_frames, lat_frames) = (open_frames(&ap).unwrap(), open_frames(&lat).unwrap());
        let views = [
            ViewFrames {
                name: "AP",
                path: &ap,
                frames: &ap_frames,
            },
            ViewFrames {
                name: "LAT",
                path: &lat,
                frames: &lat_frames,
            },
        ];
        let err = check_views_pair(Path::new("s.json"), &views)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("s.json")
                && err.contains("view LAT")
                && err.contains("has 2 frames")
                && err.contains("view AP")
                && err.contains("has 3"),
            "{err}"
        );
    }

    #[test]
    fn dispatches_folders_and_dicom_by_preamble() {
        let dir = tempfile::tempdir().unwrap();
        let frames = dir.path().join("cam01");
        std::fs::create_dir(&frames).unwrap();
        for i in 1..=3u16 {
            let path = frames.join(format!("f{i}.png"));
            write_png16(&path, 4, 2, &[i * 100; 8]).unwrap();
        }
        let seq = open_frames(&frames).unwrap();
        assert_eq!((seq.len(), seq.size()), (3, (4, 2)));
        assert_eq!(seq.frame(2).unwrap().data[0], 300.0);

        // A DICOM file without extension is recognised by its preamble; a non-DICOM `.dcm`
        // reaches the DICOM reader, whose error names it.
        let bare = dir.path().join("IM0001");
        write_minimal_dicom(&bare);
        let seq = open_frames(&bare).unwrap();
        assert_eq!((seq.len(), seq.size()), (1, (2, 1)));
        assert_eq!(seq.frame(0).unwrap().data, [10.0, 200.0]);
        let fake = dir.path().join("fake.DCM");
        std::fs::write(&fake, "no").unwrap();
        let err = open_frames(&fake).unwrap_err().to_string();
        assert!(err.contains("fake.DCM") && err.contains("DICOM"), "{err}");

        let other = dir.path().join("movie.webm");
        std::fs::write(&other, [0u8; 200]).unwrap();
        let err = open_frames(&other).unwrap_err().to_string();
        assert!(
            err.contains("movie.webm")
                && err.contains("folder of TIFF/PNG")
                && err.contains(".cine"),
            "{err}"
        );
        assert!(matches!(
            open_frames(&dir.path().join("nothing")),
            Err(LoadError::Read { .. })
        ));
    }

    /// Writes a single-frame 2x1 8-bit secondary-capture DICOM file (with preamble).
    fn write_minimal_dicom(path: &Path) {
        use dicom_core::{DataElement, PrimitiveValue, VR, dicom_value};
        use dicom_dictionary_std::{tags, uids};
        let obj = dicom_object::InMemDicomObject::from_element_iter([
            DataElement::new(
                tags::SOP_CLASS_UID,
                VR::UI,
                PrimitiveValue::from(uids::SECONDARY_CAPTURE_IMAGE_STORAGE),
            ),
            DataElement::new(
                tags::SOP_INSTANCE_UID,
                VR::UI,
                PrimitiveValue::from("2.25.7"),
            ),
            DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, dicom_value!(U16, [1])),
            DataElement::new(
                tags::PHOTOMETRIC_INTERPRETATION,
                VR::CS,
                PrimitiveValue::from("MONOCHROME2"),
            ),
            DataElement::new(tags::ROWS, VR::US, dicom_value!(U16, [1])),
            DataElement::new(tags::COLUMNS, VR::US, dicom_value!(U16, [2])),
            DataElement::new(tags::BITS_ALLOCATED, VR::US, dicom_value!(U16, [8])),
            DataElement::new(tags::BITS_STORED, VR::US, dicom_value!(U16, [8])),
            DataElement::new(tags::HIGH_BIT, VR::US, dicom_value!(U16, [7])),
            DataElement::new(tags::PIXEL_REPRESENTATION, VR::US, dicom_value!(U16, [0])),
            DataElement::new(tags::PIXEL_DATA, VR::OB, dicom_value!(U8, [10, 200])),
        ]);
        obj.with_meta(
            dicom_object::FileMetaTableBuilder::new()
                .transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN),
        )
        .unwrap()
        .write_to_file(path)
        .unwrap();
    }
}
