//! Peak resident memory of loading a large volume (issue 27, item 13): float64 NIfTI (`.nii`
//! and `.nii.gz`) and MetaImage (`MET_DOUBLE` `.mhd` + raw, `MET_SHORT` `.mha`) volumes of
//! 512 x 512 x 480 voxels (503 MB as f32) are written to a temp folder and each is loaded by
//! `load_volume` in a child process (this test binary again, running [`load_volume_child`])
//! under `/usr/bin/time -v`, whose "Maximum resident set size" must stay below 1.5 times the
//! f32 size plus 300 MB. Ignored (it writes ~3 GB and takes a minute):
//! `cargo test --release --test volume_memory -- --ignored --nocapture`.

#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::process::Command;

use biplane::io::nifti::{NiftiDataType, write_nifti};
use biplane::io::volume::load_volume;
use biplane::model::Volume;
use flate2::Compression;
use flate2::write::GzEncoder;
use glam::DVec3;

/// The grid of every test volume.
const DIMS: [usize; 3] = [512, 512, 480];

/// The environment variable that turns [`load_volume_child`] into the loader run.
const CHILD_ENV: &str = "BIPLANE_MEMORY_TEST_VOLUME";

/// Voxel `n`'s value: integers in -1000..2000, so that every type holds them exactly.
fn value(n: usize) -> f64 {
    (n % 3001) as f64 - 1000.0
}

/// Writes the voxel values, converted by `encode`, to `out` in 1 MiB pieces.
fn write_voxels<const N: usize>(out: &mut impl Write, encode: fn(f64) -> [u8; N]) {
    let count = DIMS.iter().product::<usize>();
    let mut buf = Vec::with_capacity(1 << 20);
    for n in 0..count {
        buf.extend_from_slice(&encode(value(n)));
        if buf.len() >= 1 << 20 {
            out.write_all(&buf).unwrap();
            buf.clear();
        }
    }
    out.write_all(&buf).unwrap();
}

/// The 352 header bytes of a float64 NIfTI of [`DIMS`]: those `write_nifti` writes for a
/// one-voxel float32 volume, with the dims, datatype (64) and bitpix (64) patched.
fn nifti_f64_header() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let tiny = dir.path().join("tiny.nii");
    let one = Volume::axis_aligned([1, 1, 1], DVec3::ONE, DVec3::ZERO, vec![0.0]).unwrap();
    write_nifti(&tiny, &one, NiftiDataType::F32).unwrap();
    let mut header = std::fs::read(&tiny).unwrap();
    header.truncate(352);
    for (a, d) in DIMS.iter().enumerate() {
        let offset = 42 + 2 * a;
        header[offset..offset + 2].copy_from_slice(&(*d as i16).to_le_bytes());
    }
    header[70..72].copy_from_slice(&64i16.to_le_bytes());
    header[72..74].copy_from_slice(&64i16.to_le_bytes());
    header
}

/// Writes a float64 NIfTI, gzipped when `gz`.
fn write_nifti_f64(path: &Path, header: &[u8], gz: bool) {
    let file = BufWriter::new(File::create(path).unwrap());
    let mut out: Box<dyn Write> = if gz {
        Box::new(GzEncoder::new(file, Compression::fast()))
    } else {
        Box::new(file)
    };
    out.write_all(header).unwrap();
    write_voxels(&mut out, f64::to_le_bytes);
    out.flush().unwrap();
}

/// The MetaImage header text of a [`DIMS`] volume of `element` stored in `data_file`.
fn meta_header(element: &str, data_file: &str) -> String {
    let [x, y, z] = DIMS;
    format!(
        "ObjectType = Image\nNDims = 3\nDimSize = {x} {y} {z}\nElementType = {element}\n\
         ElementDataFile = {data_file}\n"
    )
}

/// Writes a `MET_DOUBLE` `.mhd` with its data in `vol.raw` beside it.
fn write_mhd_f64(path: &Path) {
    std::fs::write(path, meta_header("MET_DOUBLE", "vol.raw")).unwrap();
    let raw = path.with_file_name("vol.raw");
    let mut out = BufWriter::new(File::create(raw).unwrap());
    write_voxels(&mut out, f64::to_le_bytes);
    out.flush().unwrap();
}

/// Writes a `MET_SHORT` `.mha` with the data inline.
fn write_mha_i16(path: &Path) {
    let mut out = BufWriter::new(File::create(path).unwrap());
    out.write_all(meta_header("MET_SHORT", "LOCAL").as_bytes())
        .unwrap();
    write_voxels(&mut out, |v| (v as i16).to_le_bytes());
    out.flush().unwrap();
}

/// Writes one test volume to the path given.
type Writer<'a> = Box<dyn Fn(&Path) + 'a>;

/// Loads `path` in a child process under `/usr/bin/time -v`; its peak resident set in bytes.
fn child_peak_rss(path: &Path) -> u64 {
    let exe = std::env::current_exe().unwrap();
    let output = Command::new("/usr/bin/time")
        .arg("-v")
        .arg(exe)
        .args(["--exact", "load_volume_child", "--ignored", "--nocapture"])
        .env(CHILD_ENV, path)
        .output()
        .expect("/usr/bin/time runs (apt-get install time)");
    let stderr = String::from_utf8_lossy(&output.stderr);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("loaded"), "{stdout}");
    let kb = stderr
        .lines()
        .find_map(|l| l.trim().strip_prefix("Maximum resident set size (kbytes):"))
        .and_then(|v| v.trim().parse::<u64>().ok())
        .unwrap_or_else(|| panic!("no peak RSS in {stderr}"));
    kb * 1024
}

/// The loader run of [`peak_memory_of_large_volumes`]; does nothing unless [`CHILD_ENV`]
/// names a volume.
#[test]
#[ignore = "run by peak_memory_of_large_volumes in a child process"]
fn load_volume_child() {
    if let Some(path) = std::env::var_os(CHILD_ENV) {
        let volume = load_volume(Path::new(&path), None).unwrap();
        assert_eq!(volume.dims, DIMS);
        assert_eq!(volume.data[3002], value(3002) as f32);
        println!("loaded {} voxels", volume.data.len());
    }
}

#[test]
#[ignore = "writes ~3 GB of volumes; a minute"]
fn peak_memory_of_large_volumes() {
    let dir = tempfile::tempdir().unwrap();
    let f32_bytes = (DIMS.iter().product::<usize>() * 4) as f64;
    let limit = 1.5 * f32_bytes + 300e6;
    let header = nifti_f64_header();
    let cases: [(&str, Writer); 4] = [
        ("f64.nii", Box::new(|p| write_nifti_f64(p, &header, false))),
        (
            "f64.nii.gz",
            Box::new(|p| write_nifti_f64(p, &header, true)),
        ),
        ("f64.mhd", Box::new(write_mhd_f64)),
        ("i16.mha", Box::new(write_mha_i16)),
    ];
    let mut peaks = Vec::new();
    for (name, write) in cases {
        let path = dir.path().join(name);
        write(&path);
        let peak = child_peak_rss(&path) as f64;
        println!(
            "{name}: peak RSS {:.0} MB = {:.2} x the f32 size ({:.0} MB); limit {:.0} MB",
            peak / 1e6,
            peak / f32_bytes,
            f32_bytes / 1e6,
            limit / 1e6
        );
        peaks.push((name, peak));
        for entry in std::fs::read_dir(dir.path()).unwrap() {
            std::fs::remove_file(entry.unwrap().path()).unwrap();
        }
    }
    for (name, peak) in peaks {
        assert!(peak < limit, "{name}: {peak} bytes");
    }
}
