//! A view's frames from a video (AVI, MP4, MOV, MKV through the system ffmpeg) or a Phantom
//! `.cine`: frame `k` of a generated file is exactly frame `k` as written, in any access order
//! and through the bounded cache; `new-study`, `study.json` and `info` take them. The videos
//! are made by ffmpeg in the test (each test is skipped with the reason printed when ffmpeg
//! is absent; `.ci/run` installs it); the `.cine` files by `cine_writer`, which follows the
//! format's documentation.

#![allow(clippy::unwrap_used)]

mod cine_writer;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use biplane::io::frames::open_frames;
use biplane::io::info::info;
use biplane::io::nifti::{NiftiDataType, write_nifti};
use biplane::io::study_assembly::{StudyParts, ViewParts, choose_frame_rate, new_study};
use biplane::io::study_file::load_study;
use biplane::io::video::VideoFrames;
use biplane::model::{FrameSource, Volume, XraySequence};
use cine_writer::{CineSpec, cine_bytes, write_cine};
use glam::DVec3;

/// Whether ffmpeg and ffprobe run; prints why the calling test is skipped when not.
fn have_ffmpeg() -> bool {
    let runs = |p: &str| {
        Command::new(p)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let ok = runs("ffmpeg") && runs("ffprobe");
    if !ok {
        println!("skipped: ffmpeg/ffprobe not found on PATH (.ci/run installs the ffmpeg package)");
    }
    ok
}

/// Encodes `frames` (`w x h`, row-major, 8-bit values when `sixteen` is false) at 25 fps into
/// `dir/name` with the ffmpeg output options `codec`.
fn encode(
    dir: &Path,
    name: &str,
    (w, h): (u32, u32),
    frames: &[Vec<u16>],
    sixteen: bool,
    codec: &[&str],
) -> PathBuf {
    let raw = dir.join(format!("{name}.raw"));
    let bytes: Vec<u8> = frames
        .iter()
        .flatten()
        .flat_map(|&v| {
            if sixteen {
                v.to_le_bytes().to_vec()
            } else {
                vec![v as u8]
            }
        })
        .collect();
    std::fs::write(&raw, bytes).unwrap();
    let out = dir.join(name);
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt"])
        .arg(if sixteen { "gray16le" } else { "gray" })
        .args(["-s", &format!("{w}x{h}"), "-r", "25", "-i"])
        .arg(&raw)
        .args(codec)
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success(), "ffmpeg could not write {name}");
    out
}

/// Frame `k` of the exact tests: every pixel differs, and from every other frame's.
fn pattern(k: usize, (w, h): (u32, u32), sixteen: bool) -> Vec<u16> {
    (0..w * h)
        .map(|i| {
            let (u, v) = (i % w, i / w);
            if sixteen {
                ((k as u32 * 1000 + u * 7 + v * 131) % 65536) as u16
            } else {
                ((k as u32 * 20 + u + v * 3) % 256) as u16
            }
        })
        .collect()
}

/// The order frames are read in: jumps both ways, repeats, both ends.
const ORDER: [usize; 9] = [7, 0, 11, 3, 3, 10, 1, 2, 6];

/// Spoils one field of a `.cine` header.
type SpoilCine = fn(&mut CineSpec);
#[test]
fn lossless_videos_give_frame_k_exactly_in_any_order() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let size = (24, 16);
    let cases: [(&str, bool, &[&str]); 4] = [
        ("ffv1_16.avi", true, &["-c:v", "ffv1"]),
        ("ffv1_16_long_gop.mkv", true, &["-c:v", "ffv1", "-g", "100"]),
        (
            "raw_8.avi",
            false,
            &["-c:v", "rawvideo", "-pix_fmt", "gray"],
        ),
        ("png_8.mov", false, &["-c:v", "png"]),
    ];
    for (name, sixteen, codec) in cases {
        let frames: Vec<Vec<u16>> = (0..12).map(|k| pattern(k, size, sixteen)).collect();
        let path = encode(dir.path(), name, size, &frames, sixteen, codec);
        let seq = open_frames(&path).unwrap();
        assert_eq!((seq.len(), seq.size()), (12, size), "{name}");
        assert_eq!(seq.frame_rate_hz(), Some(25.0), "{name}");
        // A cache of 4 frames: runs of 2, most reads decode again.
        let seq = XraySequence::new(Box::new(VideoFrames::open(&path).unwrap()), 4);
        for k in ORDER {
            let f = seq.frame(k).unwrap();
            let expected: Vec<f32> = frames[k].iter().map(|&v| f32::from(v)).collect();
            assert_eq!(f.max_value, if sixteen { 65535.0 } else { 255.0 }, "{name}");
            assert!(
                f.data == expected,
                "{name}: frame {k} is not the frame written"
            );
        }
        let err = seq.frame(12).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains("12 frames"), "{err}");
    }
}

/// Every frame of `path` as ffmpeg decodes it from the start, 8-bit grey.
fn decode_all(path: &Path) -> Vec<u8> {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args([
            "-vsync",
            "passthrough",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "gray",
            "-",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    out.stdout
}

/// A palettised (`pal8`) MOV carries its palette in its first packet only: its frames are
/// decoded from the start, never seeked, and frame `k` is the `k`-th frame ffmpeg decodes
/// from the start (the palette rounds some greys, so the values written are not compared).
#[test]
fn palettised_video_frames_match_a_decode_from_the_start() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let size = (24, 16);
    let frames: Vec<Vec<u16>> = (0..12).map(|k| pattern(k, size, false)).collect();
    let codec = ["-c:v", "rawvideo", "-pix_fmt", "gray"];
    let path = encode(dir.path(), "pal8.mov", size, &frames, false, &codec);
    let all = decode_all(&path);
    let px = (size.0 * size.1) as usize;
    assert_eq!(all.len(), 12 * px);
    let seq = XraySequence::new(Box::new(VideoFrames::open(&path).unwrap()), 4);
    for k in ORDER {
        let expected: Vec<f32> = all[k * px..(k + 1) * px]
            .iter()
            .map(|&v| f32::from(v))
            .collect();
        assert!(seq.frame(k).unwrap().data == expected, "frame {k}");
    }
    // The frames differ from each other, so a frame found at the wrong index would show.
    assert_ne!(all[..px], all[px..2 * px]);
}

/// Frame `k` of the lossy test: `k` in binary as five vertical stripes (bright = 1).
fn stripes(k: usize, (w, h): (u32, u32)) -> Vec<u16> {
    (0..w * h)
        .map(|i| {
            if (k >> ((i % w) / 12)) & 1 == 1 {
                220
            } else {
                30
            }
        })
        .collect()
}

#[test]
fn lossy_mp4_with_b_frames_gives_the_right_frame_index() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let size = (64, 48);
    let frames: Vec<Vec<u16>> = (0..20).map(|k| stripes(k, size)).collect();
    let codec = ["-c:v", "mpeg4", "-bf", "2", "-g", "6", "-q:v", "3"];
    let path = encode(dir.path(), "lossy.mp4", size, &frames, false, &codec);
    let seq = XraySequence::new(Box::new(VideoFrames::open(&path).unwrap()), 6);
    assert_eq!(seq.len(), 20);
    for k in [19, 0, 13, 5, 6, 7, 12, 1, 18] {
        let f = seq.frame(k).unwrap();
        let read: usize = (0..5)
            .filter(|b| {
                let (u0, u1) = (b * 12 + 3, b * 12 + 9);
                let sum: f32 = (0..48)
                    .flat_map(|v| (u0..u1).map(move |u| u + 64 * v))
                    .map(|i| f.data[i])
                    .sum();
                sum / (48 * 6) as f32 > 125.0
            })
            .map(|b| 1 << b)
            .sum();
        assert_eq!(read, k, "frame {k} decoded as frame {read}");
    }
}

#[test]
fn a_file_ffmpeg_cannot_decode_is_an_error_naming_it() {
    if !have_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("broken.mp4");
    std::fs::write(&path, b"\x00\x00\x00\x18ftypmp42 this is no video at all").unwrap();
    let err = open_frames(&path).unwrap_err().to_string();
    assert!(
        err.contains("broken.mp4") && err.contains("ffprobe"),
        "{err}"
    );
}

/// Frames of the `.cine` tests: 12-bit values, different everywhere.
fn cine_frames(n: usize, (w, h): (u32, u32), max: u32) -> Vec<Vec<u16>> {
    (0..n)
        .map(|k| {
            (0..w * h)
                .map(|i| ((k as u32 * 397 + i * 13) % (max + 1)) as u16)
                .collect()
        })
        .collect()
}

#[test]
fn cine_8_and_16_bit_frames_read_as_written() {
    let dir = tempfile::tempdir().unwrap();
    let size = (10, 6);
    let mut eight = CineSpec::grey16(size.0, size.1);
    (eight.bits, eight.real_bpp, eight.flip_v, eight.first_image) = (8, 8, true, 100);
    let cases = [
        ("grey16.cine", CineSpec::grey16(size.0, size.1), 4095),
        ("grey8_top_down.CINE", eight, 255),
    ];
    for (name, spec, max) in cases {
        let frames = cine_frames(7, size, max);
        let path = dir.path().join(name);
        write_cine(&path, &spec, &frames);
        let seq = open_frames(&path).unwrap();
        assert_eq!((seq.len(), seq.size()), (7, size), "{name}");
        assert_eq!(seq.frame_rate_hz(), Some(1000.0), "{name}");
        assert!(
            seq.describe(2)
                .contains(&format!("image {}", spec.first_image + 2)),
            "{}",
            seq.describe(2)
        );
        for k in [6, 0, 3] {
            let f = seq.frame(k).unwrap();
            assert_eq!(f.max_value, max as f32, "{name}");
            let expected: Vec<f32> = frames[k].iter().map(|&v| f32::from(v)).collect();
            assert!(
                f.data == expected,
                "{name}: frame {k} is not the frame written"
            );
        }
        // FFmpeg's own cine demuxer reads the generated file alike (rows, order, values; it
        // widens RealBPP bits to 16 by bit replication).
        if have_ffmpeg() {
            let theirs = VideoFrames::open(&path).unwrap();
            let (bpp, shift) = (spec.real_bpp, 16 - spec.real_bpp);
            let widen = |v: f32| {
                let v = v as u32;
                if spec.bits == 16 {
                    (v << shift) | (v >> (bpp - shift))
                } else {
                    v
                }
            };
            for k in [0, 5] {
                let (a, b) = (theirs.load(k).unwrap(), seq.frame(k).unwrap());
                let ours: Vec<f32> = b.data.iter().map(|&v| widen(v) as f32).collect();
                assert!(a.data == ours, "{name}: ffmpeg reads frame {k} otherwise");
            }
        }
    }
}

#[test]
fn unsupported_and_broken_cines_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let frames = cine_frames(2, (4, 2), 4095);
    let base = CineSpec::grey16(4, 2);
    let cases: [(&str, SpoilCine, &str); 5] = [
        ("jpeg.cine", |s| s.compression = 1, "JPEG"),
        ("bayer.cine", |s| s.compression = 2, "Bayer"),
        ("colour.cine", |s| s.bits = 48, "colour"),
        ("packed10.cine", |s| s.bi_compression = 256, "packed 10-bit"),
        (
            "packed12.cine",
            |s| s.bi_compression = 1024,
            "packed 12-bit",
        ),
    ];
    for (name, change, says) in cases {
        let mut spec = base.clone();
        change(&mut spec);
        let path = dir.path().join(name);
        write_cine(&path, &spec, &frames);
        let err = open_frames(&path).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains(says), "{err}");
    }
    let path = dir.path().join("cut.cine");
    let bytes = cine_bytes(&base, &frames);
    std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
    let seq = open_frames(&path).unwrap();
    assert!(seq.frame(0).is_ok());
    let err = seq.frame(1).unwrap_err().to_string();
    assert!(
        err.contains("cut.cine") && err.contains("past the end"),
        "{err}"
    );
    std::fs::write(&path, &bytes[..30]).unwrap();
    let err = open_frames(&path).unwrap_err().to_string();
    assert!(
        err.contains("cut.cine") && err.contains("truncated"),
        "{err}"
    );
}

/// MayaCam 2.0 calibration text for `size` images.
fn mayacam(size: (u32, u32)) -> String {
    format!(
        "image size\n{},{}\n\ncamera matrix\n2000,0,{}\n0,2000,{}\n0,0,1\n\nrotation\n1,0,0\n0,1,0\n0,0,1\n\ntranslation\n0\n0\n1000\n",
        size.0,
        size.1,
        f64::from(size.0) / 2.0,
        f64::from(size.1) / 2.0
    )
}

#[test]
fn new_study_study_json_and_info_take_a_video_and_a_cine() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let size = (24, 16);
    let cine_path = d.join("lat.cine");
    let frames = cine_frames(12, size, 4095);
    write_cine(&cine_path, &CineSpec::grey16(size.0, size.1), &frames);
    let volume = Volume::axis_aligned([4, 4, 4], DVec3::ONE, DVec3::ZERO, vec![500.0; 64]).unwrap();
    write_nifti(&d.join("bone.nii"), &volume, NiftiDataType::I16).unwrap();
    for n in ["ap", "lat"] {
        std::fs::write(d.join(format!("{n}.txt")), mayacam(size)).unwrap();
    }
    // AP: a video when ffmpeg is there, else a second cine.
    let ap = if have_ffmpeg() {
        let video: Vec<Vec<u16>> = (0..12).map(|k| pattern(k, size, true)).collect();
        encode(d, "ap.avi", size, &video, true, &["-c:v", "ffv1"])
    } else {
        let ap = d.join("ap.cine");
        write_cine(&ap, &CineSpec::grey16(size.0, size.1), &frames);
        ap
    };
    let views = vec![
        ViewParts {
            name: "AP".into(),
            images: ap.clone(),
            calibration: d.join("ap.txt"),
            time_offset_s: 0.0,
        },
        ViewParts {
            name: "LAT".into(),
            images: cine_path.clone(),
            calibration: d.join("lat.txt"),
            time_offset_s: 0.0,
        },
    ];
    // The video records 25 fps and the cine 1000: with no rate given, that is an error.
    if ap.extension().is_some_and(|e| e == "avi") {
        let err = choose_frame_rate(None, &views).unwrap_err().to_string();
        assert!(
            err.contains("lat.cine") && err.contains("1000") && err.contains("ap.avi"),
            "{err}"
        );
    }
    assert_eq!(choose_frame_rate(Some(50.0), &views).unwrap(), 50.0);
    assert_eq!(choose_frame_rate(None, &views[1..]).unwrap(), 1000.0);
    let parts = StudyParts {
        name: "video study".into(),
        frame_rate_hz: 50.0,
        bone_volumes: vec![d.join("bone.nii")],
        views,
        ..StudyParts::default()
    };
    let out = d.join("study.json");
    let report = new_study(&parts, &out).unwrap();
    assert_eq!((report.frames, report.frame_rate_hz), (12, 50.0));
    let study = load_study(&out).unwrap();
    assert_eq!(study.frame_count(), 12);
    let lat = study.views[1].images.frame(4).unwrap();
    assert!(
        lat.data
            .iter()
            .zip(&frames[4])
            .all(|(&a, &b)| a == f32::from(b))
    );
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("\"lat.cine\""), "{text}");

    let report = info(&cine_path).unwrap();
    assert_eq!(report.kind, "frames");
    assert_eq!(
        (
            report.views[0].frames,
            report.views[0].recorded_frame_rate_hz
        ),
        (12, Some(1000.0))
    );
    let report = info(&ap).unwrap();
    assert_eq!(report.views[0].frames, 12);

    // The command line: `new-study --ap X.cine` without --fps takes the rate the files record.
    let second = d.join("lat2.cine");
    write_cine(&second, &CineSpec::grey16(size.0, size.1), &frames);
    let run = |args: &[&std::ffi::OsStr]| {
        let out = Command::new(env!("CARGO_BIN_EXE_biplane"))
            .args(args)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "{text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        text
    };
    let out = d.join("cli.json");
    let (bone, ap_cal, lat_cal) = (d.join("bone.nii"), d.join("ap.txt"), d.join("lat.txt"));
    let text = run(&[
        "new-study".as_ref(),
        "--bone-volume".as_ref(),
        bone.as_os_str(),
        "--ap".as_ref(),
        cine_path.as_os_str(),
        "--lat".as_ref(),
        second.as_os_str(),
        "--ap-calib".as_ref(),
        ap_cal.as_os_str(),
        "--lat-calib".as_ref(),
        lat_cal.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(
        text.contains("12 frames per view") && text.contains("at 1000 fps"),
        "{text}"
    );
    assert_eq!(load_study(&out).unwrap().frame_rate_hz, 1000.0);
    let text = run(&["info".as_ref(), cine_path.as_os_str()]);
    assert!(text.contains("12 frames recorded at 1000 fps"), "{text}");
}

/// Seconds per frame reading all of `seq` in order, and reading `picks` at random.
fn time_reads(seq: &XraySequence, picks: &[usize]) -> (f64, f64) {
    let start = Instant::now();
    for k in 0..seq.len() {
        seq.frame(k).unwrap();
    }
    let in_order = start.elapsed().as_secs_f64() / seq.len() as f64;
    let start = Instant::now();
    for &k in picks {
        seq.frame(k).unwrap();
    }
    (in_order, start.elapsed().as_secs_f64() / picks.len() as f64)
}

/// The decode time per frame of a 1024 x 1024 16-bit sequence, as ffv1 video (AVI) and as a
/// `.cine`, read in order through the default cache and at random (`--ignored --nocapture`).
#[test]
#[ignore = "a measurement: cargo test --release --test video_input -- --ignored --nocapture"]
fn decode_time_per_frame_1024_16_bit() {
    let dir = tempfile::tempdir().unwrap();
    let size = (1024, 1024);
    let n = 40;
    let frames: Vec<Vec<u16>> = (0..n).map(|k| pattern(k, size, true)).collect();
    let picks = [33, 2, 27, 14, 39, 8];
    let cine = dir.path().join("big.cine");
    write_cine(&cine, &CineSpec::grey16(size.0, size.1), &frames);
    let (ordered, random) = time_reads(&open_frames(&cine).unwrap(), &picks);
    println!(
        "cine 1024x1024 16-bit, {n} frames: {:.1} ms per frame in order, {:.1} ms at random",
        ordered * 1e3,
        random * 1e3
    );
    if !have_ffmpeg() {
        return;
    }
    for (name, codec) in [
        ("big_g1.avi", ["-c:v", "ffv1", "-g", "1"]),
        ("big_g50.avi", ["-c:v", "ffv1", "-g", "50"]),
    ] {
        let video = encode(dir.path(), name, size, &frames, true, &codec);
        let open = Instant::now();
        let seq = open_frames(&video).unwrap();
        let open = open.elapsed().as_secs_f64();
        let (ordered, random) = time_reads(&seq, &picks);
        println!(
            "ffv1 {name} 1024x1024 16-bit, {n} frames: open {:.0} ms, {:.1} ms per frame in \
             order (runs of {}), {:.1} ms at random",
            open * 1e3,
            ordered * 1e3,
            biplane::model::xray::DEFAULT_CACHE_FRAMES / 2,
            random * 1e3
        );
    }
}
