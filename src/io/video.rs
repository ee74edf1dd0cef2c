//! X-ray frames from a video file (AVI, MP4, MOV, MKV), probed by the system `ffprobe` and
//! decoded by the system `ffmpeg`, both run as child processes found on PATH (nothing is
//! linked or downloaded; without them the error says how to install FFmpeg).
//!
//! Frame numbering: frame `k` of the view is the `k`-th frame of the first video stream in
//! presentation order, counted from 0. At open, `ffprobe` lists every packet of that stream
//! (timestamps and flags; packets the demuxer marks discarded, as MP4 edit lists do, left
//! out), so the frame count is counted, not estimated from the container's duration, and
//! frame `k`'s presentation time `t_k` is the `k`-th smallest timestamp (pts, else dts).
//!
//! Random access to frame `k`: `ffmpeg -copyts -noaccurate_seek -ss S` seeks to the keyframe
//! at or before `S`, the earlier of the decode and presentation times of the last keyframe
//! shown at or before `t_k` (so that the demuxer, whichever of the two it seeks by, starts
//! at or before that keyframe, and frame `k` decodes whatever the GOP: a plain accurate seek
//! lands one frame late on MP4s with open-GOP B-frames, tested), then the filter
//! `select=gte(t, (t_{k-1} + t_k) / 2)` keeps the frames from `k` on by their own
//! timestamps, kept as in the file (`-copyts`). `-ss` counts from the container's start time,
//! which is subtracted. A palettised (`pal8`) stream, whose palette may travel with its first
//! packet only, is never seeked: it is decoded from its start through the same filter. A
//! request decodes a run of consecutive frames in one `ffmpeg` call
//! ([`FrameSource::load_run`]; tracking reads frames in order); a run that comes back short
//! is an error, never fewer frames passed on.
//!
//! Pixels: ffmpeg converts to grey, `gray16le` (`max_value` 65535) when the stream's pixel
//! format has more than 8 bits in a component (as `ffprobe -show_pixel_formats` lists them;
//! 10- or 12-bit streams are scaled to 16 bits by ffmpeg), else `gray` (`max_value` 255).
//! Colour streams become their luma. The frame rate recorded is the stream's average rate
//! (else its base rate).

use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use serde::Deserialize;

use crate::error::LoadError;
use crate::model::{FrameSource, XrayFrame};

/// Turns one frame's raw bytes into grey values.
type Decode = fn(&[u8]) -> Vec<f32>;

/// The file name extensions (any case) read as videos.
pub const VIDEO_EXTENSIONS: [&str; 4] = ["avi", "mp4", "mov", "mkv"];

/// Whether `path` ends in one of [`VIDEO_EXTENSIONS`].
pub fn is_video_name(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| VIDEO_EXTENSIONS.iter().any(|v| e.eq_ignore_ascii_case(v)))
}

/// The largest frame accepted (pixels): 16384 x 8192, 256 MiB per 16-bit frame.
const MAX_FRAME_PIXELS: u64 = 1 << 27;

/// The FFmpeg programs to run.
#[derive(Debug, Clone, PartialEq)]
pub struct Ffmpeg {
    ffmpeg: OsString,
    ffprobe: OsString,
}

impl Ffmpeg {
    /// `ffmpeg` and `ffprobe`, looked up on PATH.
    pub fn on_path() -> Self {
        Self::with_programs("ffmpeg", "ffprobe")
    }

    /// The given programs (names looked up on PATH, or paths).
    pub fn with_programs(ffmpeg: impl Into<OsString>, ffprobe: impl Into<OsString>) -> Self {
        Self {
            ffmpeg: ffmpeg.into(),
            ffprobe: ffprobe.into(),
        }
    }

    /// Runs `program` with `args` on `video` and returns its output when it succeeds; errors
    /// name `video`: the program missing (with how to install FFmpeg), or its failure with
    /// what it printed on stderr.
    fn run(&self, program: &OsStr, args: &[OsString], video: &Path) -> Result<Output, LoadError> {
        let name = program.to_string_lossy();
        let output = Command::new(program)
            .args(args)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::NotFound => LoadError::format(
                    video,
                    format!(
                        "reading a video needs FFmpeg, but `{name}` was not found on PATH: \
                         install FFmpeg (Debian/Ubuntu: `sudo apt install ffmpeg`; macOS: \
                         `brew install ffmpeg`; Windows: a build from ffmpeg.org with its \
                         bin folder on PATH), or give the frames as an image folder"
                    ),
                ),
                _ => LoadError::format(video, format!("cannot run `{name}`: {e}")),
            })?;
        if !output.status.success() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            return Err(LoadError::format(
                video,
                format!(
                    "`{name}` cannot decode it ({}): {}",
                    output.status,
                    stderr.trim()
                ),
            ));
        }
        Ok(output)
    }
}

/// The grey format ffmpeg hands the frames out in.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Grey {
    /// `gray`: one byte per pixel.
    Eight,
    /// `gray16le`: two bytes per pixel, little endian.
    Sixteen,
}

impl Grey {
    fn pix_fmt(self) -> &'static str {
        match self {
            Self::Eight => "gray",
            Self::Sixteen => "gray16le",
        }
    }
    fn bytes(self) -> usize {
        match self {
            Self::Eight => 1,
            Self::Sixteen => 2,
        }
    }
}

/// A video file as a [`FrameSource`].
#[derive(Debug, Clone)]
pub struct VideoFrames {
    path: PathBuf,
    tools: Ffmpeg,
    size: (u32, u32),
    /// Presentation time of each frame (s, the file's timeline), rising.
    times: Vec<f64>,
    /// Per keyframe, its presentation time and the earlier of that and its decode time (s),
    /// in presentation order; empty when the stream is not to be seeked (`pal8`).
    keyframes: Vec<(f64, f64)>,
    /// The container's start time (s), from which `-ss` counts.
    start_s: f64,
    grey: Grey,
    rate: Option<f64>,
}

impl VideoFrames {
    /// Probes `path` with `ffprobe` on PATH (see [`VideoFrames::open_with`]).
    pub fn open(path: &Path) -> Result<Self, LoadError> {
        Self::open_with(path, &Ffmpeg::on_path())
    }

    /// Probes `path` with `tools`: its first video stream's size, pixel format, rate and
    /// every packet's timestamp. Errors name the file: FFmpeg missing, no video stream, no
    /// frames, a packet without a timestamp, two frames at one time, an unusable size.
    pub fn open_with(path: &Path, tools: &Ffmpeg) -> Result<Self, LoadError> {
        let args: Vec<OsString> = [
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=width,height,pix_fmt,avg_frame_rate,r_frame_rate,time_base\
             :packet=pts,dts,flags:format=start_time",
            "-of",
            "json",
        ]
        .into_iter()
        .map(OsString::from)
        .chain([input_url(path)])
        .collect();
        let output = tools.run(&tools.ffprobe, &args, path)?;
        let probe: Probe = serde_json::from_slice(&output.stdout)
            .map_err(|e| LoadError::format(path, format!("unreadable ffprobe report: {e}")))?;
        let stream = probe
            .streams
            .first()
            .ok_or_else(|| LoadError::format(path, "holds no video stream"))?;
        let size = match (stream.width, stream.height) {
            (Some(w), Some(h))
                if w > 0 && h > 0 && u64::from(w) * u64::from(h) <= MAX_FRAME_PIXELS =>
            {
                (w, h)
            }
            (w, h) => {
                return Err(LoadError::format(
                    path,
                    format!("unusable video frame size {w:?} x {h:?}"),
                ));
            }
        };
        let time_base = stream
            .time_base
            .as_deref()
            .and_then(ratio)
            .ok_or_else(|| LoadError::format(path, "the video stream has no time base"))?;
        let start_s = probe
            .format
            .and_then(|f| f.start_time)
            .and_then(|s| s.parse::<f64>().ok())
            .filter(|s| s.is_finite())
            .unwrap_or(0.0);
        let (times, mut keyframes) = frame_times(path, &probe.packets, time_base)?;
        let pix_fmt = stream.pix_fmt.as_deref().unwrap_or_default();
        if pix_fmt == "pal8" {
            keyframes.clear();
        }
        let grey = if component_bits(path, tools, pix_fmt)? > 8 {
            Grey::Sixteen
        } else {
            Grey::Eight
        };
        let rate = [&stream.avg_frame_rate, &stream.r_frame_rate]
            .into_iter()
            .find_map(|r| r.as_deref().and_then(ratio));
        Ok(Self {
            path: path.to_path_buf(),
            tools: tools.clone(),
            size,
            times,
            keyframes,
            start_s,
            grey,
            rate,
        })
    }

    /// The `-ss` value (s from the container's start) that starts decoding at or before the
    /// last keyframe shown at or before frame `index`; `None` to decode from the start.
    fn seek_before(&self, index: usize) -> Option<f64> {
        let t = self.times[index];
        let (_, start) = self.keyframes.iter().rev().find(|(pts, _)| *pts <= t)?;
        Some(start - self.start_s).filter(|s| *s > 0.0)
    }

    /// Decodes frames `first..first + count` (all within the video) in one `ffmpeg` call.
    fn decode_run(&self, first: usize, count: usize) -> Result<Vec<XrayFrame>, LoadError> {
        let mut args: Vec<OsString> = ["-v", "error", "-nostdin", "-copyts", "-noaccurate_seek"]
            .map(OsString::from)
            .into();
        if let Some(seek) = self.seek_before(first) {
            args.extend(["-ss".into(), format!("{seek:.9}").into()]);
        }
        args.extend([
            "-i".into(),
            input_url(&self.path),
            "-map".into(),
            "0:v:0".into(),
        ]);
        if first > 0 {
            let from = (self.times[first - 1] + self.times[first]) / 2.0;
            args.extend(["-vf".into(), format!("select=gte(t\\,{from:.9})").into()]);
        }
        let count_text = count.to_string();
        args.extend(
            [
                "-frames:v",
                &count_text,
                "-vsync",
                "passthrough",
                "-f",
                "rawvideo",
                "-pix_fmt",
                self.grey.pix_fmt(),
                "-",
            ]
            .map(OsString::from),
        );
        let output = self.tools.run(&self.tools.ffmpeg, &args, &self.path)?;
        let (w, h) = self.size;
        let frame_bytes = w as usize * h as usize * self.grey.bytes();
        let bytes = output.stdout;
        if bytes.len() != count * frame_bytes {
            return Err(LoadError::format(
                &self.path,
                format!(
                    "ffmpeg gave {} bytes for frames {}..={} where {count} frames of {w}x{h} \
                     {} need {}: the file lists more frames than it decodes (damaged?)",
                    bytes.len(),
                    first + 1,
                    first + count,
                    self.grey.pix_fmt(),
                    count * frame_bytes
                ),
            ));
        }
        let (max_value, data): (f32, Decode) = match self.grey {
            Grey::Eight => (255.0, |b| b.iter().map(|&v| f32::from(v)).collect()),
            Grey::Sixteen => (65535.0, |b| {
                b.chunks_exact(2)
                    .map(|p| f32::from(u16::from_le_bytes([p[0], p[1]])))
                    .collect()
            }),
        };
        Ok(bytes
            .chunks_exact(frame_bytes)
            .map(|b| XrayFrame {
                width: w,
                height: h,
                max_value,
                data: data(b),
            })
            .collect())
    }
}

impl FrameSource for VideoFrames {
    fn len(&self) -> usize {
        self.times.len()
    }
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn load(&self, index: usize) -> Result<XrayFrame, LoadError> {
        self.load_run(index, 1)?
            .into_iter()
            .next()
            .ok_or_else(|| LoadError::format(&self.path, "ffmpeg decoded no frame"))
    }
    /// Decodes frame `first` and up to `most - 1` after it in one `ffmpeg` call; an index out
    /// of range is an error naming the file.
    fn load_run(&self, first: usize, most: usize) -> Result<Vec<XrayFrame>, LoadError> {
        if first >= self.len() {
            return Err(LoadError::format(
                &self.path,
                format!(
                    "frame {first} requested but the video has {} frames",
                    self.len()
                ),
            ));
        }
        self.decode_run(first, most.clamp(1, self.len() - first))
    }
    fn describe(&self, index: usize) -> String {
        format!("{} (frame {})", self.path.display(), index + 1)
    }
    fn frame_rate_hz(&self) -> Option<f64> {
        self.rate
    }
}

/// The argument naming `path` to ffmpeg: `file:` and the path, so that no name is taken for
/// an option, a protocol or standard input.
fn input_url(path: &Path) -> OsString {
    let mut url = OsString::from("file:");
    url.push(path.as_os_str());
    url
}

/// `"num/den"` as a positive finite number; `None` for `0/0`, `N/A` and the like.
fn ratio(text: &str) -> Option<f64> {
    let (n, d) = text.split_once('/')?;
    let r = n.trim().parse::<f64>().ok()? / d.trim().parse::<f64>().ok()?;
    (r.is_finite() && r > 0.0).then_some(r)
}

/// The presentation times (s) of the frames, rising, and per keyframe its presentation time
/// and the earlier of that and its decode time (s), in presentation order, from the packets
/// (discarded ones left out); errors name `path`.
type FrameTimes = (Vec<f64>, Vec<(f64, f64)>);

fn frame_times(
    path: &Path,
    packets: &[ProbePacket],
    time_base: f64,
) -> Result<FrameTimes, LoadError> {
    let mut stamps = Vec::with_capacity(packets.len());
    let mut keyframes = Vec::new();
    for (i, p) in packets.iter().enumerate() {
        let flags = p.flags.as_deref().unwrap_or_default();
        if flags.contains('D') {
            continue;
        }
        let ts = p.pts.or(p.dts).ok_or_else(|| {
            LoadError::format(
                path,
                format!(
                    "video packet {} has no timestamp, so frames cannot be found by time",
                    i + 1
                ),
            )
        })?;
        stamps.push(ts);
        if flags.contains('K') {
            keyframes.push((ts, p.dts.map_or(ts, |d| d.min(ts))));
        }
    }
    if stamps.is_empty() {
        return Err(LoadError::format(path, "the video stream holds no frames"));
    }
    stamps.sort_unstable();
    if let Some(w) = stamps.windows(2).find(|w| w[0] == w[1]) {
        return Err(LoadError::format(
            path,
            format!(
                "two video frames have the same timestamp {}, so they cannot be told apart",
                w[0]
            ),
        ));
    }
    keyframes.sort_unstable();
    let seconds = |t: i64| t as f64 * time_base;
    Ok((
        stamps.into_iter().map(seconds).collect(),
        keyframes
            .into_iter()
            .map(|(p, s)| (seconds(p), seconds(s)))
            .collect(),
    ))
}

/// The most bits any component of the pixel format `pix_fmt` holds, from `ffprobe
/// -show_pixel_formats`; errors name `path` when ffprobe does not know the format.
fn component_bits(path: &Path, tools: &Ffmpeg, pix_fmt: &str) -> Result<u32, LoadError> {
    let args = ["-v", "error", "-show_pixel_formats", "-of", "json"].map(OsString::from);
    let output = tools.run(&tools.ffprobe, &args, path)?;
    let table: PixelFormats = serde_json::from_slice(&output.stdout)
        .map_err(|e| LoadError::format(path, format!("unreadable ffprobe pixel formats: {e}")))?;
    table
        .pixel_formats
        .iter()
        .find(|f| f.name == pix_fmt)
        .map(|f| f.components.iter().map(|c| c.bit_depth).max().unwrap_or(8))
        .ok_or_else(|| {
            LoadError::format(
                path,
                format!("the video's pixel format {pix_fmt:?} is unknown to ffprobe"),
            )
        })
}

/// What `ffprobe -of json` reports about the first video stream.
#[derive(Debug, Deserialize)]
struct Probe {
    #[serde(default)]
    streams: Vec<ProbeStream>,
    #[serde(default)]
    packets: Vec<ProbePacket>,
    format: Option<ProbeFormat>,
}

#[derive(Debug, Deserialize)]
struct ProbeStream {
    width: Option<u32>,
    height: Option<u32>,
    pix_fmt: Option<String>,
    avg_frame_rate: Option<String>,
    r_frame_rate: Option<String>,
    time_base: Option<String>,
}

#[derive(Debug, Deserialize)]
struct ProbePacket {
    pts: Option<i64>,
    dts: Option<i64>,
    flags: Option<String>,
}

#[derive(Debug, Deserialize)]
struct ProbeFormat {
    start_time: Option<String>,
}

#[derive(Debug, Deserialize)]
struct PixelFormats {
    pixel_formats: Vec<PixelFormat>,
}

#[derive(Debug, Deserialize)]
struct PixelFormat {
    name: String,
    #[serde(default)]
    components: Vec<PixelComponent>,
}

#[derive(Debug, Deserialize)]
struct PixelComponent {
    bit_depth: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_ffmpeg_says_how_to_install_it() {
        let tools = Ffmpeg::with_programs("no-such-ffmpeg-x", "no-such-ffprobe-x");
        let err = VideoFrames::open_with(Path::new("clip.avi"), &tools)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("clip.avi")
                && err.contains("no-such-ffprobe-x")
                && err.contains("not found on PATH")
                && err.contains("apt install ffmpeg"),
            "{err}"
        );
    }

    #[test]
    fn rates_and_frame_times() {
        assert_eq!(ratio("30000/1001"), Some(30000.0 / 1001.0));
        assert_eq!(ratio("0/0"), None);
        assert_eq!(ratio("N/A"), None);
        let packet = |pts: Option<i64>, flags: &str| ProbePacket {
            pts,
            dts: None,
            flags: Some(flags.into()),
        };
        let p = Path::new("v.mp4");
        // Decode order with B-frames; a discarded packet left out.
        let packets = [
            packet(Some(-1), "KD"),
            packet(Some(0), "K_"),
            packet(Some(3), "__"),
            packet(Some(1), "__"),
            packet(Some(2), "__"),
        ];
        let (times, keys) = frame_times(p, &packets, 0.5).unwrap();
        assert_eq!(times, [0.0, 0.5, 1.0, 1.5]);
        assert_eq!(keys, [(0.0, 0.0)]);
        // A keyframe decoded before it is shown starts the seek at its decode time.
        let mut late = packet(Some(4), "K_");
        late.dts = Some(2);
        let (_, keys) = frame_times(p, &[packet(Some(0), "K_"), late], 0.5).unwrap();
        assert_eq!(keys, [(0.0, 0.0), (2.0, 1.0)]);
        let err = frame_times(p, &[packet(Some(1), "K_"), packet(Some(1), "__")], 1.0)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("v.mp4") && err.contains("same timestamp"),
            "{err}"
        );
        let err = frame_times(p, &[packet(None, "K_")], 1.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("no timestamp"), "{err}");
        assert!(frame_times(p, &[], 1.0).is_err());
        assert!(is_video_name(Path::new("a/B.MOV")) && !is_video_name(Path::new("a.cine")));
    }
}
