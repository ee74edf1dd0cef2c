//! No DICOM patient tag value reaches any output. The small demo's CT is rewritten as a DICOM
//! CT series and its first frames as two multi-frame XA files, all carrying patient, institution,
//! physician and accession tags with unique marker values; `new-study`, `info --json`, `track`,
//! `drr` and the app's exports then run on them, and every file they write and everything
//! they print is searched for the markers. `new-study` also shows the names it took from file
//! and folder names, so the user can change them.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use biplane::app::{BiplaneApp, StudySource};
use biplane::io::frames::open_frames;
use biplane::io::study_file::load_study;
use biplane::io::volume::load_volume;
use biplane::model::{Camera, Volume};
use biplane::phantom::{DemoOptions, DemoSize, Trial, write_demo};
use dicom_core::{DataElement, PrimitiveValue, Tag, VR};
use dicom_dictionary_std::{tags, uids};
use dicom_object::{FileMetaTableBuilder, InMemDicomObject};
use glam::DVec4;

/// The identifying tags written into every DICOM file, each with a marker value no output may
/// contain.
const PATIENT_TAGS: [(Tag, VR, &str); 6] = [
    (tags::PATIENT_NAME, VR::PN, "ZQXNAME^MARKERPERSON"),
    (tags::PATIENT_ID, VR::LO, "ZQXID4471"),
    (tags::PATIENT_BIRTH_DATE, VR::DA, "18770413"),
    (tags::INSTITUTION_NAME, VR::LO, "ZQXINSTITUTE"),
    (tags::REFERRING_PHYSICIAN_NAME, VR::PN, "ZQXDOCTOR^REFERRER"),
    (tags::ACCESSION_NUMBER, VR::SH, "ZQXACC9917"),
];

/// The marker strings searched for (each part of a person name on its own too).
fn markers() -> Vec<&'static str> {
    PATIENT_TAGS
        .iter()
        .flat_map(|(_, _, v)| std::iter::once(*v).chain(v.split('^')))
        .collect()
}

/// A data set with the patient tags and `class` / `instance` as its SOP class and instance.
fn tagged(class: &str, instance: &str, modality: &str) -> InMemDicomObject {
    let mut obj = InMemDicomObject::new_empty();
    obj.put_str(tags::SOP_CLASS_UID, VR::UI, class);
    obj.put_str(tags::SOP_INSTANCE_UID, VR::UI, instance);
    obj.put_str(tags::MODALITY, VR::CS, modality);
    for (tag, vr, value) in PATIENT_TAGS {
        obj.put_str(tag, vr, value);
    }
    obj
}

/// Puts the unsigned short elements `values`.
fn put_us(obj: &mut InMemDicomObject, values: &[(Tag, u16)]) {
    for &(tag, v) in values {
        obj.put_element(DataElement::new(tag, VR::US, PrimitiveValue::from(v)));
    }
}

/// Writes `obj` to `path` as explicit VR little endian.
fn save(obj: InMemDicomObject, path: &Path, class: &str, instance: &str) {
    let meta = FileMetaTableBuilder::new()
        .media_storage_sop_class_uid(class)
        .media_storage_sop_instance_uid(instance)
        .transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN);
    obj.with_meta(meta).unwrap().write_to_file(path).unwrap();
}

/// DICOM decimal strings of `v`.
fn ds(v: &[f64]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join("\\")
}

/// Writes the CT `ct` (HU, integers) as one DICOM slice per k into `dir`, on the same grid.
fn write_ct_series(ct: &Volume, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let a = ct.index_to_ct;
    let (col_i, col_j, col_k) = (
        a.x_axis.truncate(),
        a.y_axis.truncate(),
        a.z_axis.truncate(),
    );
    let (row, col) = (col_i.normalize(), col_j.normalize());
    assert!(
        row.cross(col).dot(col_k) > 0.0,
        "slices must follow the normal"
    );
    let [nx, ny, nz] = ct.dims;
    for k in 0..nz {
        let instance = format!("2.25.7001.{k}");
        let mut obj = tagged(uids::CT_IMAGE_STORAGE, &instance, "CT");
        let ipp = a * DVec4::new(0.0, 0.0, k as f64, 1.0);
        obj.put_str(tags::SERIES_INSTANCE_UID, VR::UI, "2.25.7001");
        obj.put_str(
            tags::IMAGE_POSITION_PATIENT,
            VR::DS,
            ds(&ipp.truncate().to_array()),
        );
        let iop = [row.to_array(), col.to_array()].concat();
        obj.put_str(tags::IMAGE_ORIENTATION_PATIENT, VR::DS, ds(&iop));
        obj.put_str(
            tags::PIXEL_SPACING,
            VR::DS,
            ds(&[col_j.length(), col_i.length()]),
        );
        obj.put_str(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2");
        obj.put_str(tags::RESCALE_SLOPE, VR::DS, "1");
        obj.put_str(tags::RESCALE_INTERCEPT, VR::DS, "0");
        put_us(
            &mut obj,
            &[
                (tags::ROWS, ny as u16),
                (tags::COLUMNS, nx as u16),
                (tags::SAMPLES_PER_PIXEL, 1),
                (tags::BITS_ALLOCATED, 16),
                (tags::BITS_STORED, 16),
                (tags::HIGH_BIT, 15),
                (tags::PIXEL_REPRESENTATION, 1),
            ],
        );
        let slice = &ct.data[k * nx * ny..(k + 1) * nx * ny];
        let bytes: Vec<u8> = slice
            .iter()
            .flat_map(|&v| (v as i16).to_le_bytes())
            .collect();
        obj.put_element(DataElement::new(
            tags::PIXEL_DATA,
            VR::OW,
            PrimitiveValue::from(bytes),
        ));
        save(
            obj,
            &dir.join(format!("slice{k:04}.dcm")),
            uids::CT_IMAGE_STORAGE,
            &instance,
        );
    }
}

/// Writes the first `frames` frames of the 16-bit image folder `images` as one multi-frame XA.
fn write_xa(images: &Path, frames: usize, path: &Path) {
    let seq = open_frames(images).unwrap();
    let (w, h) = seq.size();
    let instance = format!("2.25.7002.{}", path.file_stem().unwrap().len());
    let mut obj = tagged(uids::X_RAY_ANGIOGRAPHIC_IMAGE_STORAGE, &instance, "XA");
    obj.put_str(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2");
    obj.put_str(tags::NUMBER_OF_FRAMES, VR::IS, frames.to_string());
    put_us(
        &mut obj,
        &[
            (tags::ROWS, h as u16),
            (tags::COLUMNS, w as u16),
            (tags::SAMPLES_PER_PIXEL, 1),
            (tags::BITS_ALLOCATED, 16),
            (tags::BITS_STORED, 16),
            (tags::HIGH_BIT, 15),
            (tags::PIXEL_REPRESENTATION, 0),
        ],
    );
    let words: Vec<u16> = (0..frames)
        .flat_map(|k| {
            seq.frame(k)
                .unwrap()
                .data
                .iter()
                .map(|&v| v as u16)
                .collect::<Vec<_>>()
        })
        .collect();
    obj.put_element(DataElement::new(
        tags::PIXEL_DATA,
        VR::OW,
        PrimitiveValue::U16(words.into()),
    ));
    save(obj, path, uids::X_RAY_ANGIOGRAPHIC_IMAGE_STORAGE, &instance);
}

/// Writes `camera` as a 3x4 projection matrix file `K [R | t]`.
fn write_projection(camera: &Camera, path: &Path) {
    let m = camera.k * camera.r;
    let p4 = camera.k * camera.t;
    let rows: Vec<String> = (0..3)
        .map(|r| {
            let row = m.row(r);
            format!("{} {} {} {}", row.x, row.y, row.z, p4[r])
        })
        .collect();
    std::fs::write(path, rows.join("\n") + "\n").unwrap();
}

/// The inputs: the demo (for its truth and labels) and the DICOM files made from it.
struct Inputs {
    _dir: tempfile::TempDir,
    demo: PathBuf,
    ct: PathBuf,
    bones: String,
    ap: [PathBuf; 2],
    lat: [PathBuf; 2],
}

/// Writes the small demo and its DICOM copies (3 frames per view).
fn inputs() -> Inputs {
    let dir = tempfile::tempdir().unwrap();
    let demo = dir.path().join("demo");
    write_demo(
        &demo,
        &DemoOptions::new(Trial::PhantomRotation, DemoSize::Small, 1),
        &mut |_, _| {},
    )
    .unwrap();
    let study = load_study(&demo.join("study.json")).unwrap();
    let ct = dir.path().join("ct_series");
    write_ct_series(&load_volume(&demo.join("ct.nii.gz"), None).unwrap(), &ct);
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(demo.join("study.json")).unwrap()).unwrap();
    let bones = file["labels"]["bones"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(name, label)| format!("{name}={label}"))
        .collect::<Vec<_>>()
        .join(",");
    let view = |n: usize, folder: &str| {
        let xa = dir.path().join(format!("{folder}.dcm"));
        write_xa(&demo.join(folder), 3, &xa);
        let cal = dir.path().join(format!("{folder}_projection.txt"));
        write_projection(&study.views[n].camera, &cal);
        [xa, cal]
    };
    let (ap, lat) = (view(0, "ap"), view(1, "lat"));
    Inputs {
        demo,
        ct,
        bones,
        ap,
        lat,
        _dir: dir,
    }
}

/// Everything the commands printed, for the marker search.
#[derive(Default)]
struct Printed(String);

impl Printed {
    /// Runs the built `biplane` with `args` (CPU renderer where it takes one); fails unless it
    /// succeeds; gives its stdout.
    fn run(&mut self, args: &[&str]) -> String {
        let out = Command::new(env!("CARGO_BIN_EXE_biplane"))
            .args(args)
            .output()
            .unwrap();
        let (stdout, stderr) = (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        );
        assert!(out.status.success(), "biplane {args:?}: {stderr}");
        self.0 += &format!("{stdout}\n{stderr}\n");
        stdout
    }
}

/// The paths of all files under `dir`.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        if path.is_dir() {
            files.extend(files_under(&path));
        } else {
            files.push(path);
        }
    }
    files
}

/// Fails if `bytes` (from `what`) holds a marker.
fn assert_clean(bytes: &[u8], what: &str) {
    for m in markers() {
        let found = bytes.windows(m.len()).any(|w| w == m.as_bytes());
        assert!(!found, "{what} holds the DICOM tag value {m:?}");
    }
}

/// Opens `study` in the app (no window) and writes its exports into `out`; gives how many
/// were written.
fn app_exports(study: &Path, out: &Path) -> usize {
    let mut h = egui_kittest::Harness::builder().build_ui_state(
        |ui, app: &mut Option<BiplaneApp>| {
            if let Some(app) = app {
                app.show(ui);
            }
        },
        None,
    );
    let ctx = h.ctx.clone();
    *h.state_mut() = Some(BiplaneApp::new(
        &ctx,
        StudySource::Path(study.to_path_buf()),
    ));
    let start = Instant::now();
    while h.state().as_ref().is_some_and(BiplaneApp::is_loading) {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the app never loaded"
        );
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    h.step();
    let app = h.state_mut().as_mut().unwrap();
    assert!(app.errors().is_empty(), "{:?}", app.errors());
    [
        app.export_pose_csv(&out.join("app_poses.csv")),
        app.save_project(&out.join("app.biplane.json")),
        app.export_tra("radius", &out.join("app_radius.tra")),
        app.export_kinematics_csv(&out.join("app_kinematics.csv")),
        app.export_views_png(&out.join("app_views.png")),
    ]
    .into_iter()
    .filter(|&written| written)
    .count()
}

#[test]
fn no_patient_tag_value_reaches_any_output() {
    let inp = inputs();
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let study = out.join("study.json");
    let mut printed = Printed::default();

    let report = printed.run(&[
        "new-study",
        "--ct",
        &s(&inp.ct),
        "--labels",
        &s(&inp.demo.join("labels.nii.gz")),
        "--bones",
        &inp.bones,
        "--ap",
        &s(&inp.ap[0]),
        "--ap-calib",
        &s(&inp.ap[1]),
        "--lat",
        &s(&inp.lat[0]),
        "--lat-calib",
        &s(&inp.lat[1]),
        "--out",
        &s(&study),
    ]);
    assert!(report.contains("study \"study\""), "{report}");
    assert!(
        report.contains("named after files or folders: \"study\""),
        "{report}"
    );
    // A CT without labels is one bone named after its folder: shown, to be renamed.
    let single = out.join("single.json");
    let report = printed.run(&[
        "new-study",
        "--ct",
        &s(&inp.ct),
        "--ap",
        &s(&inp.ap[0]),
        "--ap-calib",
        &s(&inp.ap[1]),
        "--lat",
        &s(&inp.lat[0]),
        "--lat-calib",
        &s(&inp.lat[1]),
        "--name",
        "one bone",
        "--out",
        &s(&single),
    ]);
    assert!(
        report.contains("named after files or folders: \"ct_series\""),
        "{report}"
    );

    for path in [&study, &inp.ct, &inp.ap[0]] {
        printed.run(&["info", &s(path), "--json"]);
    }
    let poses = out.join("poses.csv");
    let truth = inp.demo.join("truth.csv");
    printed.run(&[
        "track",
        &s(&study),
        "--bones",
        "radius",
        "--from",
        "0",
        "--to",
        "1",
        "--init",
        &s(&truth),
        "--out",
        &s(&poses),
        "--backend",
        "cpu",
    ]);
    printed.run(&[
        "drr",
        &s(&study),
        "--bone",
        "radius",
        "--view",
        "AP",
        "--pose",
        &s(&poses),
        "--out",
        &s(&out.join("drr.png")),
        "--backend",
        "cpu",
    ]);
    let exports = app_exports(&study, out);
    assert!(exports >= 3, "only {exports} app exports were written");

    assert_clean(printed.0.as_bytes(), "the commands' output");
    let files = files_under(out);
    assert!(files.len() >= 8, "{files:?}");
    for f in files {
        assert_clean(&std::fs::read(&f).unwrap(), &f.display().to_string());
    }
}
