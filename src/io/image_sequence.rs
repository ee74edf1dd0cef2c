//! X-ray frames from a folder of image files (TIFF 8/16-bit with LZW/PackBits/Deflate/none,
//! PNG 8/16-bit), one frame per file, in natural name order; decoded lazily. Also the 16-bit
//! PNG writer the demo and the `drr` command use.
//!
//! Pixel conventions, decided here once for every image file:
//! - Values stay in the file's stored scale: 8-bit files give 0..=255 (`max_value` 255),
//!   16-bit files 0..=65535 (`max_value` 65535), whatever range the detector really used.
//! - TIFF "min-is-white" (`PhotometricInterpretation` 0) greys are inverted so that, as on
//!   every other file, a high value means bright (much transmitted light, bone dark). The
//!   `tiff` crate does that inversion while decoding; a test pins it.
//! - Colour (RGB, RGBA, palette PNG) and grey+alpha files are accepted and reduced to their
//!   luminance (Rec. 709 weights, alpha ignored): videos exported from X-ray systems often
//!   store grey as R = G = B, where that reduction is exact.
//! - Float and signed-integer samples are rejected: they have no "largest value" to scale by.

use std::cmp::Ordering;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageBuffer, ImageDecoder, ImageFormat, ImageReader, Luma};
use tiff::ColorType as TiffColor;
use tiff::decoder::{Decoder as TiffDecoder, DecodingResult};
use tiff::tags::Tag as TiffTag;

use crate::error::LoadError;
use crate::io::atomic::write_atomic_with;
use crate::model::{FrameSource, XrayFrame};

/// The image files of one folder as a [`FrameSource`].
#[derive(Debug, Clone)]
pub struct ImageFolder {
    dir: PathBuf,
    files: Vec<PathBuf>,
    size: (u32, u32),
    /// Bits per sample of the first file (8 or 16); every frame must match.
    bit_depth: u32,
}

impl ImageFolder {
    /// Lists the `.tif`/`.tiff`/`.png` files of `dir` (extension case-insensitive; hidden
    /// files, other files and sub-folders skipped) in natural name order, so `frame2` comes
    /// before `frame10` and Autoscoper's `name.0002.tif` before `name.0099.tif`. Only the
    /// first file's header is read: it fixes the frame size (pixels) and bit depth that every
    /// other frame must have, checked when that frame is loaded. Errors when the folder is
    /// missing, has no images, or the first image's header is unreadable.
    pub fn open(dir: &Path) -> Result<Self, LoadError> {
        Self::from_files(dir, list_images(dir)?)
    }

    /// The folder `dir` whose images are `files` (as [`list_images`] gives them); errors when
    /// there are none or the first image's header is unreadable.
    pub fn from_files(dir: &Path, files: Vec<PathBuf>) -> Result<Self, LoadError> {
        let first = files.first().ok_or_else(|| {
            LoadError::format(dir, "the folder holds no .tif, .tiff or .png image")
        })?;
        let header = read_header(first)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            size: (header.width, header.height),
            bit_depth: header.bit_depth,
            files,
        })
    }

    /// The files, in frame order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }
}

impl FrameSource for ImageFolder {
    fn len(&self) -> usize {
        self.files.len()
    }
    fn size(&self) -> (u32, u32) {
        self.size
    }
    /// Decodes file `index`; errors when `index` is out of range, the file is unreadable, or
    /// its bit depth differs from the first file's (sizes are checked by
    /// [`crate::model::XraySequence::frame`]).
    fn load(&self, index: usize) -> Result<XrayFrame, LoadError> {
        let path = self.files.get(index).ok_or_else(|| {
            LoadError::format(
                &self.dir,
                format!(
                    "frame {index} requested but the folder has {} images",
                    self.files.len()
                ),
            )
        })?;
        let frame = decode_image_file(path)?;
        if frame.max_value != max_value(self.bit_depth) {
            return Err(LoadError::format(
                path,
                format!(
                    "frame has max value {} but the first frame {} is {}-bit (max value {}); \
                     all frames of a view must have the same bit depth",
                    frame.max_value,
                    self.describe(0),
                    self.bit_depth,
                    max_value(self.bit_depth)
                ),
            ));
        }
        Ok(frame)
    }
    fn describe(&self, index: usize) -> String {
        self.files
            .get(index)
            .map_or_else(|| format!("frame {index}"), |p| p.display().to_string())
    }
    fn frame_numbers(&self) -> Option<Vec<u64>> {
        let numbers: Vec<u64> = self
            .files
            .iter()
            .map(|p| name_number(p))
            .collect::<Option<_>>()?;
        numbers.windows(2).all(|w| w[0] < w[1]).then_some(numbers)
    }
}

/// The last run of digits in a file name before its extension (`lat_0012.png` -> 12,
/// `cam01_UND.0099.tif` -> 99); `None` without one.
fn name_number(path: &Path) -> Option<u64> {
    let stem = path.file_stem()?.to_str()?;
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end]
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .len();
    stem[start..end].parse().ok()
}

/// The `.tif`/`.tiff`/`.png` files of `dir` (extension case-insensitive; hidden files, other
/// files and sub-folders skipped) in natural name order (see [`ImageFolder::open`]); errors
/// when the folder cannot be read.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>, LoadError> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| LoadError::read(dir, e))? {
        let path = entry.map_err(|e| LoadError::read(dir, e))?.path();
        if is_image_name(&path) && path.is_file() {
            files.push(path);
        }
    }
    files.sort_by(|a, b| {
        let (a, b) = (file_name(a), file_name(b));
        // The plain comparison only separates names natural order calls equal
        // ("f01" / "f1"), so the order never depends on the listing's order.
        natural_cmp(&a, &b).then_with(|| a.cmp(&b))
    });
    Ok(files)
}

/// Decodes one TIFF (first page) or PNG file into a frame in its stored scale (see the
/// module doc for the conventions on bit depth, min-is-white and colour). The format is
/// recognised by the file's signature, not its extension.
pub fn decode_image_file(path: &Path) -> Result<XrayFrame, LoadError> {
    let image = match sniff(path)? {
        Kind::Tiff => decode_tiff(path)?,
        Kind::Png => {
            let reader = ImageReader::with_format(open_buffered(path)?, ImageFormat::Png);
            reader.decode().map_err(|e| png_error(path, e))?
        }
    };
    let (width, height) = (image.width(), image.height());
    let (max_value, data): (f32, Vec<f32>) = match image {
        DynamicImage::ImageLuma8(b) => (255.0, b.into_raw().into_iter().map(f32::from).collect()),
        DynamicImage::ImageLuma16(b) => {
            (65535.0, b.into_raw().into_iter().map(f32::from).collect())
        }
        DynamicImage::ImageLumaA8(_) | DynamicImage::ImageRgb8(_) | DynamicImage::ImageRgba8(_) => {
            let luma = image.to_luma8().into_raw();
            (255.0, luma.into_iter().map(f32::from).collect())
        }
        DynamicImage::ImageLumaA16(_)
        | DynamicImage::ImageRgb16(_)
        | DynamicImage::ImageRgba16(_) => {
            let luma = image.to_luma16().into_raw();
            (65535.0, luma.into_iter().map(f32::from).collect())
        }
        other => {
            return Err(LoadError::format(
                path,
                format!("unsupported pixel type {:?}", other.color()),
            ));
        }
    };
    Ok(XrayFrame {
        width,
        height,
        max_value,
        data,
    })
}

/// Writes a 16-bit greyscale PNG (`data[u + width * v]`, values as stored) atomically
/// through [`crate::io::atomic::write_atomic_with`]. Errors when `data` does not hold
/// `width * height` values or the file cannot be written.
pub fn write_png16(path: &Path, width: u32, height: u32, data: &[u16]) -> Result<(), LoadError> {
    let image =
        ImageBuffer::<Luma<u16>, &[u16]>::from_raw(width, height, data).ok_or_else(|| {
            LoadError::format(
                path,
                format!(
                    "cannot write a {width}x{height} image from {} values",
                    data.len()
                ),
            )
        })?;
    write_atomic_with(path, |w| {
        image
            .write_with_encoder(image::codecs::png::PngEncoder::new(w))
            .map_err(std::io::Error::other)
    })
}

/// The image formats this module reads.
enum Kind {
    Tiff,
    Png,
}

/// What a file's header says about its pixels.
struct Header {
    width: u32,
    height: u32,
    /// Bits per sample: 8 or 16.
    bit_depth: u32,
}

/// The largest value a sample of `bit_depth` bits holds.
fn max_value(bit_depth: u32) -> f32 {
    ((1u64 << bit_depth) - 1) as f32
}

/// Whether `path` has one of the image extensions (case-insensitive) and is not hidden
/// (macOS leaves `._name.tif` resource forks beside copied images).
fn is_image_name(path: &Path) -> bool {
    let hidden = file_name(path).starts_with('.');
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    !hidden && matches!(ext.as_deref(), Some("tif" | "tiff" | "png"))
}

/// The file name of `path` as text (lossy for non-UTF-8 names; used to sort and in messages).
fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Natural order: runs of ASCII digits compare by numeric value (any length, leading zeros
/// ignored), everything else character by character, ASCII case-insensitively.
fn natural_cmp(a: &str, b: &str) -> Ordering {
    let is_digit = |c: char| c.is_ascii_digit();
    let (mut a, mut b) = (a, b);
    loop {
        let (Some(x), Some(y)) = (a.chars().next(), b.chars().next()) else {
            return a.len().cmp(&b.len());
        };
        let ord = if is_digit(x) && is_digit(y) {
            let (na, ra) = a.split_at(a.find(|c| !is_digit(c)).unwrap_or(a.len()));
            let (nb, rb) = b.split_at(b.find(|c| !is_digit(c)).unwrap_or(b.len()));
            (a, b) = (ra, rb);
            let (na, nb) = (na.trim_start_matches('0'), nb.trim_start_matches('0'));
            // Without leading zeros the longer digit run is the larger number.
            na.len().cmp(&nb.len()).then_with(|| na.cmp(nb))
        } else {
            (a, b) = (&a[x.len_utf8()..], &b[y.len_utf8()..]);
            x.to_ascii_lowercase().cmp(&y.to_ascii_lowercase())
        };
        if ord != Ordering::Equal {
            return ord;
        }
    }
}

fn open_buffered(path: &Path) -> Result<BufReader<File>, LoadError> {
    File::open(path)
        .map(BufReader::new)
        .map_err(|e| LoadError::read(path, e))
}

/// Tells TIFF from PNG by the first bytes.
fn sniff(path: &Path) -> Result<Kind, LoadError> {
    let mut magic = Vec::with_capacity(8);
    open_buffered(path)?
        .take(8)
        .read_to_end(&mut magic)
        .map_err(|e| LoadError::read(path, e))?;
    match magic.as_slice() {
        [b'I', b'I', 42 | 43, 0, ..] | [b'M', b'M', 0, 42 | 43, ..] => Ok(Kind::Tiff),
        [0x89, b'P', b'N', b'G', ..] => Ok(Kind::Png),
        _ => Err(LoadError::format(
            path,
            "not a TIFF or PNG file (unknown signature)",
        )),
    }
}

/// Reads the size and bit depth from the header only, without decoding pixels.
fn read_header(path: &Path) -> Result<Header, LoadError> {
    match sniff(path)? {
        Kind::Tiff => {
            let mut decoder = open_tiff(path)?;
            let (width, height) = decoder.dimensions().map_err(|e| tiff_error(path, e))?;
            let color = decoder.colortype().map_err(|e| tiff_error(path, e))?;
            // SampleFormat 1 is unsigned integer, the default when the tag is missing.
            let formats = decoder
                .find_tag_unsigned_vec::<u16>(TiffTag::SampleFormat)
                .map_err(|e| tiff_error(path, e))?
                .unwrap_or_default();
            if formats.iter().any(|&f| f != 1) {
                return Err(LoadError::format(
                    path,
                    "TIFF samples are float or signed; only unsigned 8/16-bit images are read",
                ));
            }
            let bit_depth = tiff_bit_depth(color).ok_or_else(|| unsupported_tiff(path, color))?;
            Ok(Header {
                width,
                height,
                bit_depth,
            })
        }
        Kind::Png => {
            let reader = ImageReader::with_format(open_buffered(path)?, ImageFormat::Png);
            let decoder = reader.into_decoder().map_err(|e| png_error(path, e))?;
            let (width, height) = decoder.dimensions();
            let bit_depth = match decoder.color_type() {
                image::ColorType::L8
                | image::ColorType::La8
                | image::ColorType::Rgb8
                | image::ColorType::Rgba8 => 8,
                image::ColorType::L16
                | image::ColorType::La16
                | image::ColorType::Rgb16
                | image::ColorType::Rgba16 => 16,
                other => {
                    return Err(LoadError::format(
                        path,
                        format!("unsupported PNG pixel type {other:?}"),
                    ));
                }
            };
            Ok(Header {
                width,
                height,
                bit_depth,
            })
        }
    }
}

fn open_tiff(path: &Path) -> Result<TiffDecoder<BufReader<File>>, LoadError> {
    TiffDecoder::new(open_buffered(path)?).map_err(|e| tiff_error(path, e))
}

/// Bits per sample of the TIFF colour types we read (grey, grey+alpha, RGB, RGBA at 8 or
/// 16 bits), `None` for the rest.
fn tiff_bit_depth(color: TiffColor) -> Option<u32> {
    match color {
        TiffColor::Gray(b) | TiffColor::GrayA(b) | TiffColor::RGB(b) | TiffColor::RGBA(b)
            if b == 8 || b == 16 =>
        {
            Some(u32::from(b))
        }
        _ => None,
    }
}

fn unsupported_tiff(path: &Path, color: TiffColor) -> LoadError {
    LoadError::format(
        path,
        format!("unsupported TIFF pixel type {color:?}; grey or RGB(A) at 8 or 16 bits are read"),
    )
}

fn tiff_error(path: &Path, e: tiff::TiffError) -> LoadError {
    LoadError::format(
        path,
        format!("unreadable TIFF (truncated or corrupt?): {e}"),
    )
}

fn png_error(path: &Path, e: image::ImageError) -> LoadError {
    LoadError::format(path, format!("unreadable PNG (truncated or corrupt?): {e}"))
}

/// Decodes the first page of a TIFF into the matching [`DynamicImage`], so colour reduction
/// is shared with PNG.
fn decode_tiff(path: &Path) -> Result<DynamicImage, LoadError> {
    let mut decoder = open_tiff(path)?;
    let (w, h) = decoder.dimensions().map_err(|e| tiff_error(path, e))?;
    let color = decoder.colortype().map_err(|e| tiff_error(path, e))?;
    let pixels = decoder.read_image().map_err(|e| tiff_error(path, e))?;
    let image = match (color, pixels) {
        (TiffColor::Gray(8), DecodingResult::U8(v)) => {
            ImageBuffer::from_raw(w, h, v).map(DynamicImage::ImageLuma8)
        }
        (TiffColor::Gray(16), DecodingResult::U16(v)) => {
            ImageBuffer::from_raw(w, h, v).map(DynamicImage::ImageLuma16)
        }
        (TiffColor::GrayA(8), DecodingResult::U8(v)) => {
            ImageBuffer::from_raw(w, h, v).map(DynamicImage::ImageLumaA8)
        }
        (TiffColor::GrayA(16), DecodingResult::U16(v)) => {
            ImageBuffer::from_raw(w, h, v).map(DynamicImage::ImageLumaA16)
        }
        (TiffColor::RGB(8), DecodingResult::U8(v)) => {
            ImageBuffer::from_raw(w, h, v).map(DynamicImage::ImageRgb8)
        }
        (TiffColor::RGB(16), DecodingResult::U16(v)) => {
            ImageBuffer::from_raw(w, h, v).map(DynamicImage::ImageRgb16)
        }
        (TiffColor::RGBA(8), DecodingResult::U8(v)) => {
            ImageBuffer::from_raw(w, h, v).map(DynamicImage::ImageRgba8)
        }
        (TiffColor::RGBA(16), DecodingResult::U16(v)) => {
            ImageBuffer::from_raw(w, h, v).map(DynamicImage::ImageRgba16)
        }
        _ => return Err(unsupported_tiff(path, color)),
    };
    // A short buffer means the samples were stored plane by plane, of which the decoder
    // returns only the first.
    image.ok_or_else(|| {
        LoadError::format(
            path,
            "TIFF stores colour planes separately (PlanarConfiguration 2), which is not read",
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::XraySequence;
    use tiff::encoder::{Compression, TiffEncoder, colortype};

    /// A test image of `w x h` whose values vary with position and `seed`.
    fn ramp(w: u32, h: u32, seed: u32, max: u32) -> Vec<u32> {
        (0..w * h)
            .map(|i| (i * 7 + seed * 13) % (max + 1))
            .collect()
    }

    fn write_tiff8(path: &Path, w: u32, h: u32, data: &[u8], compression: Compression) {
        let mut enc = TiffEncoder::new(File::create(path).unwrap())
            .unwrap()
            .with_compression(compression);
        enc.write_image::<colortype::Gray8>(w, h, data).unwrap();
    }

    fn write_tiff16(path: &Path, w: u32, h: u32, data: &[u16], compression: Compression) {
        let mut enc = TiffEncoder::new(File::create(path).unwrap())
            .unwrap()
            .with_compression(compression);
        enc.write_image::<colortype::Gray16>(w, h, data).unwrap();
    }

    fn write_png8(path: &Path, w: u32, h: u32, data: Vec<u8>) {
        ImageBuffer::<Luma<u8>, _>::from_raw(w, h, data)
            .unwrap()
            .save(path)
            .unwrap();
    }

    fn as_f32<T: Into<f32> + Copy>(v: &[T]) -> Vec<f32> {
        v.iter().map(|&x| x.into()).collect()
    }

    #[test]
    fn tiff_8_and_16_bit_round_trip_with_every_compression() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (13, 7);
        let d8: Vec<u8> = ramp(w, h, 1, 255).into_iter().map(|v| v as u8).collect();
        let d16: Vec<u16> = ramp(w, h, 2, 65535)
            .into_iter()
            .map(|v| (v * 300 % 65536) as u16)
            .collect();
        let compressions = [
            ("none", Compression::Uncompressed),
            ("lzw", Compression::Lzw),
            ("packbits", Compression::Packbits),
            ("deflate", Compression::Deflate(Default::default())),
        ];
        for (name, c) in compressions {
            let p8 = dir.path().join(format!("{name}8.tif"));
            write_tiff8(&p8, w, h, &d8, c);
            let f = decode_image_file(&p8).unwrap();
            assert_eq!((f.width, f.height, f.max_value), (w, h, 255.0), "{name}");
            assert_eq!(f.data, as_f32(&d8), "{name}");

            let p16 = dir.path().join(format!("{name}16.tif"));
            write_tiff16(&p16, w, h, &d16, c);
            let f = decode_image_file(&p16).unwrap();
            assert_eq!((f.width, f.height, f.max_value), (w, h, 65535.0), "{name}");
            assert_eq!(f.data, as_f32(&d16), "{name}");
        }
    }

    /// 8-bit grey stored with `PhotometricInterpretation` = WhiteIsZero.
    struct MinIsWhite8;
    impl colortype::ColorType for MinIsWhite8 {
        type Inner = u8;
        const TIFF_VALUE: tiff::tags::PhotometricInterpretation =
            tiff::tags::PhotometricInterpretation::WhiteIsZero;
        const BITS_PER_SAMPLE: &'static [u16] = &[8];
        const SAMPLE_FORMAT: &'static [tiff::tags::SampleFormat] =
            &[tiff::tags::SampleFormat::Uint];
        fn horizontal_predict(row: &[u8], result: &mut Vec<u8>) {
            <colortype::Gray8 as colortype::ColorType>::horizontal_predict(row, result);
        }
    }

    #[test]
    fn min_is_white_tiff_is_inverted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("white.tif");
        let mut enc = TiffEncoder::new(File::create(&path).unwrap()).unwrap();
        enc.write_image::<MinIsWhite8>(3, 1, &[0, 100, 255])
            .unwrap();
        assert_eq!(decode_image_file(&path).unwrap().data, [255.0, 155.0, 0.0]);
    }

    #[test]
    fn rgb_tiff_and_png_become_luminance() {
        let dir = tempfile::tempdir().unwrap();
        // Grey stored as R = G = B must come out unchanged; pure red gets its Rec. 709 weight.
        let rgb = [40u8, 40, 40, 255, 0, 0];
        let tif = dir.path().join("rgb.tif");
        let mut enc = TiffEncoder::new(File::create(&tif).unwrap()).unwrap();
        enc.write_image::<colortype::RGB8>(2, 1, &rgb).unwrap();
        let png = dir.path().join("rgb.png");
        ImageBuffer::<image::Rgb<u8>, _>::from_raw(2, 1, rgb.to_vec())
            .unwrap()
            .save(&png)
            .unwrap();
        for path in [tif, png] {
            let f = decode_image_file(&path).unwrap();
            assert_eq!(f.max_value, 255.0);
            assert_eq!(f.data[0], 40.0, "{}", path.display());
            assert!((f.data[1] - 0.2126 * 255.0).abs() <= 1.0, "{}", f.data[1]);
        }
    }

    #[test]
    fn png16_round_trip_and_size_check() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("drr.png");
        let data: Vec<u16> = ramp(9, 4, 3, 65535)
            .into_iter()
            .map(|v| (v * 997 % 65536) as u16)
            .collect();
        write_png16(&path, 9, 4, &data).unwrap();
        let f = decode_image_file(&path).unwrap();
        assert_eq!((f.width, f.height, f.max_value), (9, 4, 65535.0));
        assert_eq!(f.data, as_f32(&data));
        let err = write_png16(&dir.path().join("bad.png"), 9, 5, &data).unwrap_err();
        assert!(err.to_string().contains("9x5"), "{err}");
        assert!(!dir.path().join("bad.png").exists());
    }

    #[test]
    fn png8_reads_as_8_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.PNG");
        write_png8(&path, 2, 2, vec![0, 1, 254, 255]);
        let f = decode_image_file(&path).unwrap();
        assert_eq!(
            (f.max_value, f.data.clone()),
            (255.0, vec![0.0, 1.0, 254.0, 255.0])
        );
    }

    #[test]
    fn natural_order() {
        let mut names = vec![
            "frame10.tif",
            "Frame2.tif",
            "frame1.tif",
            "x.0099.tif",
            "x.0002.tif",
            "x.0100.tif",
            "frame02.tif",
        ];
        names.sort_by(|a, b| natural_cmp(a, b).then_with(|| a.cmp(b)));
        assert_eq!(
            names,
            [
                "frame1.tif",
                "Frame2.tif",
                "frame02.tif",
                "frame10.tif",
                "x.0002.tif",
                "x.0099.tif",
                "x.0100.tif"
            ]
        );
        assert_eq!(natural_cmp("a", "ab"), Ordering::Less);
        assert_eq!(natural_cmp("a9", "a10b"), Ordering::Less);
    }

    #[test]
    fn folder_lists_images_in_natural_order_and_skips_others() {
        let dir = tempfile::tempdir().unwrap();
        for (i, name) in ["f10.tif", "f2.TIFF", "f1.png", "._f0.tif"]
            .iter()
            .enumerate()
        {
            let data: Vec<u8> = vec![i as u8 * 10; 6];
            if name.ends_with("png") {
                write_png8(&dir.path().join(name), 3, 2, data);
            } else {
                write_tiff8(&dir.path().join(name), 3, 2, &data, Compression::Lzw);
            }
        }
        std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
        std::fs::create_dir(dir.path().join("sub.tif")).unwrap();
        let folder = ImageFolder::open(dir.path()).unwrap();
        let names: Vec<String> = folder.files().iter().map(|p| file_name(p)).collect();
        assert_eq!(names, ["f1.png", "f2.TIFF", "f10.tif"]);
        assert_eq!(folder.size(), (3, 2));
        let seq = XraySequence::new(Box::new(folder), 2);
        // The first written file (index 0 in the loop) is f10.tif with value 0.
        let firsts: Vec<f32> = (0..3).map(|i| seq.frame(i).unwrap().data[0]).collect();
        assert_eq!(firsts, [20.0, 10.0, 0.0]);
    }

    #[test]
    fn mixed_sizes_are_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        write_tiff8(
            &dir.path().join("a1.tif"),
            4,
            3,
            &[0; 12],
            Compression::Packbits,
        );
        write_tiff8(
            &dir.path().join("a2.tif"),
            5,
            3,
            &[0; 15],
            Compression::Packbits,
        );
        let seq = XraySequence::new(Box::new(ImageFolder::open(dir.path()).unwrap()), 4);
        assert!(seq.frame(0).is_ok());
        let err = seq.frame(1).unwrap_err().to_string();
        assert!(
            err.contains("a2.tif") && err.contains("5x3") && err.contains("4x3"),
            "{err}"
        );
    }

    #[test]
    fn mixed_bit_depths_are_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        write_tiff8(
            &dir.path().join("b1.tif"),
            2,
            2,
            &[1; 4],
            Compression::Uncompressed,
        );
        write_tiff16(&dir.path().join("b2.tif"), 2, 2, &[1; 4], Compression::Lzw);
        let folder = ImageFolder::open(dir.path()).unwrap();
        assert!(folder.load(0).is_ok());
        let err = folder.load(1).unwrap_err().to_string();
        assert!(
            err.contains("b2.tif") && err.contains("65535") && err.contains("b1.tif is 8-bit"),
            "{err}"
        );
    }

    #[test]
    fn bad_index_missing_empty_and_corrupt_folders_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let err = ImageFolder::open(&dir.path().join("missing")).unwrap_err();
        assert!(matches!(err, LoadError::Read { .. }) && err.to_string().contains("missing"));

        std::fs::write(dir.path().join("readme.md"), "x").unwrap();
        let err = ImageFolder::open(dir.path()).unwrap_err().to_string();
        assert!(err.contains("no .tif"), "{err}");

        write_tiff16(&dir.path().join("c1.tif"), 8, 8, &[7; 64], Compression::Lzw);
        let folder = ImageFolder::open(dir.path()).unwrap();
        let err = folder.load(1).unwrap_err().to_string();
        assert!(err.contains("frame 1") && err.contains("1 images"), "{err}");

        // A truncated second file is found when it is loaded; a truncated first one at open.
        let bytes = std::fs::read(dir.path().join("c1.tif")).unwrap();
        std::fs::write(dir.path().join("c2.tif"), &bytes[..bytes.len() / 2]).unwrap();
        let folder = ImageFolder::open(dir.path()).unwrap();
        let err = folder.load(1).unwrap_err().to_string();
        assert!(err.contains("c2.tif") && err.contains("TIFF"), "{err}");
        std::fs::write(dir.path().join("c0.tif"), &bytes[..bytes.len() / 2]).unwrap();
        let err = ImageFolder::open(dir.path()).unwrap_err().to_string();
        assert!(err.contains("c0.tif"), "{err}");

        std::fs::write(dir.path().join("c00.png"), b"not really a png").unwrap();
        let err = ImageFolder::open(dir.path()).unwrap_err().to_string();
        assert!(
            err.contains("c00.png") && err.contains("signature"),
            "{err}"
        );
    }

    #[test]
    fn autoscoper_wrist_frames() {
        let Some(root) = shared_wrist() else {
            println!("skipped: no shared data (set BIPLANE_SHARED_DATA)");
            return;
        };
        for cam in ["cam01", "cam02"] {
            let dir = root.join(cam);
            let folder = ImageFolder::open(&dir).unwrap();
            assert_eq!(folder.len(), 2, "{cam}");
            assert_eq!(folder.size(), (1760, 1760), "{cam}");
            assert!(file_name(&folder.files()[0]).ends_with(".0002.tif"));
            assert!(file_name(&folder.files()[1]).ends_with(".0099.tif"));
            let compression = open_tiff(&folder.files()[0])
                .unwrap()
                .get_tag_unsigned::<u16>(TiffTag::Compression)
                .unwrap();
            assert_eq!(compression, 5, "{cam} is LZW");
            for i in 0..2 {
                let f = folder.load(i).unwrap();
                assert_eq!(f.max_value, 255.0);
                assert_eq!(f.data.len(), 1760 * 1760);
                let (lo, hi) = f
                    .data
                    .iter()
                    .fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
                assert!(
                    hi - lo > 50.0,
                    "{cam} frame {i} is nearly constant: {lo}..{hi}"
                );
            }
        }
    }

    /// The Autoscoper wrist data: `$BIPLANE_SHARED_DATA`, else `../shared/data` beside the
    /// crate, else `/work/shared/data`.
    fn shared_wrist() -> Option<PathBuf> {
        let candidates = [
            std::env::var_os("BIPLANE_SHARED_DATA").map(PathBuf::from),
            Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data")),
            Some(PathBuf::from("/work/shared/data")),
        ];
        candidates
            .into_iter()
            .flatten()
            .map(|p| p.join("autoscoper-wrist"))
            .find(|p| p.is_dir())
    }
}
