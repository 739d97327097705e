//! Images with colour and depth, and their files.
//!
//! [`Image::write`] picks the format by the file's extension, in any case, through the
//! `image` crate:
//!
//! | extension | contents |
//! | --- | --- |
//! | `.png` | 8-bit RGB |
//! | `.jpg`, `.jpeg` | 8-bit RGB, quality 92 |
//! | `.exr` | OpenEXR, 32-bit float RGBA, linear, alpha 1 |
//! | `.hdr` | Radiance RGBE, linear |
//!
//! Anything else, or no extension, is an error listing these. [`WriteOptions`] says how:
//! every format gets its values times `2^exposure`; the 8-bit ones then go through the
//! [`Transfer`] (`Linear`, the default, clamps and rounds the values as they are, as grsh
//! always has; `Srgb` applies the sRGB curve), while EXR and HDR stay linear. Files are
//! written by [`crate::output::write_atomically`]: a temporary file renamed into place,
//! never over a directory, device, FIFO or socket, a read-only file or a protected input
//! (see that module for the rules). [`Image::read`] reads any of the four back.

use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::error::{EngineError, Result};
use crate::output::write_atomically;

/// The largest image grsh allocates: 2^28 pixels (16384 × 16384) is already 4 GiB of
/// colour and depth. Past this a typo is far likelier than a wish.
pub const MAX_PIXELS: u64 = 1 << 28;

/// Linear colour in `[0, 1]` (clamped on output) and a depth per pixel. Row 0 is the top.
/// Depth is the distance along the primary ray's unit direction to the first surface,
/// `f32::INFINITY` for background.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub colour: Vec<Vec3>,
    pub depth: Vec<f32>,
}

impl Image {
    /// Allocates a black image with infinite depth, or says why it cannot.
    pub fn try_new(width: u32, height: u32) -> Result<Image> {
        let too_large =
            |reason: String| EngineError::ImageTooLarge { width: width as u64, height: height as u64, reason };
        if width == 0 || height == 0 {
            return Err(too_large("width and height must be at least 1".into()));
        }
        let pixels = width as u64 * height as u64;
        if pixels > MAX_PIXELS {
            return Err(too_large(format!("the limit is {MAX_PIXELS} pixels (16384 x 16384)")));
        }
        let n = pixels as usize;
        let mut colour = Vec::new();
        let mut depth = Vec::new();
        colour.try_reserve_exact(n).map_err(|e| too_large(format!("out of memory: {e}")))?;
        depth.try_reserve_exact(n).map_err(|e| too_large(format!("out of memory: {e}")))?;
        colour.resize(n, Vec3::ZERO);
        depth.resize(n, f32::INFINITY);
        Ok(Image { width, height, colour, depth })
    }

    #[inline]
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    pub fn pixel(&self, x: u32, y: u32) -> Vec3 {
        self.colour[self.index(x, y)]
    }

    /// 8-bit RGB, row 0 first, each channel clamped to [0, 1] and rounded.
    ///
    /// This and [`Image::to_rgb8_with`] stay on the calling thread on purpose: the window
    /// converts each frame on its UI thread while a progressive render holds the thread
    /// pool, and a conversion split over the pool waited behind the render's work, which
    /// froze the window for a whole pass (tests/face_path_ui.rs caught it).
    pub fn to_rgb8(&self) -> Vec<u8> {
        // Written into a slice sized up front rather than pushed: the loop then has no
        // capacity checks (`grsh bench face`: 2.7-3.8 -> 1.8-2.1 ms for a 760 x 565 frame).
        let mut out = vec![0u8; self.colour.len() * 3];
        for (o, c) in out.chunks_exact_mut(3).zip(&self.colour) {
            o[0] = to_u8(c.x);
            o[1] = to_u8(c.y);
            o[2] = to_u8(c.z);
        }
        out
    }

    /// 8-bit RGB, row 0 first, as [`Image::write`] puts it in a PNG or JPEG: each channel
    /// times `2^exposure`, through the transfer function, clamped to [0, 1] and rounded.
    /// With [`WriteOptions::default`] this is [`Image::to_rgb8`].
    pub fn to_rgb8_with(&self, options: &WriteOptions) -> Vec<u8> {
        let gain = exposure_gain(options.exposure);
        if gain == 1.0 && options.transfer == Transfer::Linear {
            return self.to_rgb8();
        }
        let mut out = vec![0u8; self.colour.len() * 3];
        let code = |v: f32| {
            let v = v * gain;
            match options.transfer {
                Transfer::Linear => to_u8(v),
                Transfer::Srgb => srgb_u8(v),
            }
        };
        for (o, c) in out.chunks_exact_mut(3).zip(&self.colour) {
            o[0] = code(c.x);
            o[1] = code(c.y);
            o[2] = code(c.z);
        }
        out
    }

    /// Writes the image to `path` in the format its extension names (see [`ImageFormat`]),
    /// through [`write_atomically`]: a temporary file renamed into place, never over a
    /// non-regular file, a read-only file or one of `options.protect`. An unknown or
    /// missing extension is an error listing the supported ones, and writes nothing.
    pub fn write(&self, path: &Path, options: &WriteOptions) -> Result<()> {
        let err = |message: String| EngineError::ImageWrite { path: path.to_path_buf(), message };
        let format = ImageFormat::from_path(path).map_err(err)?;
        let bytes = self.encode(format, options).map_err(err)?;
        write_atomically(path, &options.protect, |w| w.write_all(&bytes)).map_err(|e| match e {
            EngineError::FileWrite { path, message } => EngineError::ImageWrite { path, message },
            other => other,
        })
    }

    /// The bytes of the image as a `format` file (what [`Image::write`] writes).
    pub fn encode(&self, format: ImageFormat, options: &WriteOptions) -> Result<Vec<u8>, String> {
        use image::codecs::{
            hdr::HdrEncoder,
            jpeg::JpegEncoder,
            openexr::OpenExrEncoder,
            png::{CompressionType, FilterType, PngEncoder},
        };
        use image::{ExtendedColorType, ImageEncoder};
        let (w, h) = (self.width, self.height);
        let mut out = Vec::new();
        let gain = exposure_gain(options.exposure);
        match format {
            ImageFormat::Png => {
                // Fast compression: a 512² render encodes in a few milliseconds, not tens.
                let enc = PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive);
                enc.write_image(&self.to_rgb8_with(options), w, h, ExtendedColorType::Rgb8)
            }
            ImageFormat::Jpeg => JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY).write_image(
                &self.to_rgb8_with(options),
                w,
                h,
                ExtendedColorType::Rgb8,
            ),
            ImageFormat::Exr => {
                let mut px = Vec::with_capacity(self.colour.len() * 16);
                for c in &self.colour {
                    for v in [c.x * gain, c.y * gain, c.z * gain, 1.0] {
                        px.extend_from_slice(&v.to_ne_bytes());
                    }
                }
                OpenExrEncoder::new(std::io::Cursor::new(&mut out)).write_image(&px, w, h, ExtendedColorType::Rgba32F)
            }
            ImageFormat::Hdr => {
                // RGBE holds no negative numbers, infinities or NaN.
                let rgbe = |v: f32| if v.is_finite() && v > 0.0 { v } else { 0.0 };
                let px: Vec<image::Rgb<f32>> = self
                    .colour
                    .iter()
                    .map(|c| image::Rgb([rgbe(c.x * gain), rgbe(c.y * gain), rgbe(c.z * gain)]))
                    .collect();
                HdrEncoder::new(&mut out).encode(&px, w as usize, h as usize)
            }
        }
        .map_err(|e| format!("cannot encode the {}: {e}", format.name()))?;
        Ok(out)
    }

    /// Reads an image file (for tests and tools): EXR and HDR as their linear floats, PNG
    /// and JPEG as their 8-bit (or 16-bit) values over 255 (65535), with no transfer
    /// function undone. Alpha is dropped; depth is infinite.
    pub fn read(path: &Path) -> Result<Image> {
        let io_err = |source: std::io::Error| EngineError::Io { path: path.to_path_buf(), source };
        let bad = |e: image::ImageError| io_err(std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()));
        let decoded = image::ImageReader::open(path)
            .map_err(io_err)?
            .with_guessed_format()
            .map_err(io_err)?
            .decode()
            .map_err(bad)?;
        let mut img = Image::try_new(decoded.width(), decoded.height())?;
        let float = matches!(decoded.color(), image::ColorType::Rgb32F | image::ColorType::Rgba32F);
        let wide = matches!(
            decoded.color(),
            image::ColorType::L16 | image::ColorType::La16 | image::ColorType::Rgb16 | image::ColorType::Rgba16
        );
        if float {
            for (c, p) in img.colour.iter_mut().zip(decoded.to_rgb32f().pixels()) {
                *c = Vec3::from_array(p.0);
            }
        } else if wide {
            for (c, p) in img.colour.iter_mut().zip(decoded.to_rgb16().pixels()) {
                *c = Vec3::from_array(p.0.map(|v| v as f32 / 65535.0));
            }
        } else {
            for (c, p) in img.colour.iter_mut().zip(decoded.to_rgb8().pixels()) {
                *c = Vec3::from_array(p.0.map(|v| v as f32 / 255.0));
            }
        }
        Ok(img)
    }
}

/// The JPEG quality [`Image::write`] uses.
pub const JPEG_QUALITY: u8 = 92;

/// The file formats [`Image::write`] writes, chosen by the file's extension (any case).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// `.png`: 8-bit RGB, through [`WriteOptions::transfer`].
    Png,
    /// `.jpg`, `.jpeg`: 8-bit RGB at quality [`JPEG_QUALITY`], through the transfer.
    Jpeg,
    /// `.exr`: OpenEXR, 32-bit float RGBA, linear (alpha 1), times `2^exposure`.
    Exr,
    /// `.hdr`: Radiance RGBE, linear, times `2^exposure`.
    Hdr,
}

impl ImageFormat {
    /// The extensions grsh writes, as error messages list them.
    pub const SUPPORTED: &'static str = ".png, .jpg, .jpeg, .exr and .hdr";

    /// The format the extension of `path` names, or why there is none.
    pub fn from_path(path: &Path) -> Result<ImageFormat, String> {
        let Some(ext) = path.extension() else {
            return Err(format!(
                "the file name has no extension to choose the format by; grsh writes {}",
                Self::SUPPORTED
            ));
        };
        match ext.to_string_lossy().to_ascii_lowercase().as_str() {
            "png" => Ok(ImageFormat::Png),
            "jpg" | "jpeg" => Ok(ImageFormat::Jpeg),
            "exr" => Ok(ImageFormat::Exr),
            "hdr" => Ok(ImageFormat::Hdr),
            other => Err(format!("`.{other}` is not an image format grsh writes; use {}", Self::SUPPORTED)),
        }
    }

    fn name(self) -> &'static str {
        match self {
            ImageFormat::Png => "PNG",
            ImageFormat::Jpeg => "JPEG",
            ImageFormat::Exr => "OpenEXR image",
            ImageFormat::Hdr => "Radiance HDR image",
        }
    }
}

/// How 8-bit formats (PNG, JPEG) turn linear values into bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Transfer {
    /// The values as they are, clamped to [0, 1] and rounded: what grsh has always written.
    #[default]
    Linear,
    /// The sRGB transfer function (the piecewise OETF of IEC 61966-2-1).
    Srgb,
}

/// How [`Image::write`] writes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WriteOptions {
    /// The 8-bit encoding; EXR and HDR are always linear.
    pub transfer: Transfer,
    /// Stops: every format gets its values times `2^exposure` (0 leaves them alone).
    pub exposure: f32,
    /// Files never to overwrite (the running script, the assets it loaded); see
    /// [`write_atomically`].
    pub protect: Vec<PathBuf>,
}

fn exposure_gain(exposure: f32) -> f32 {
    if exposure == 0.0 {
        1.0
    } else {
        exposure.exp2()
    }
}

/// The sRGB OETF of a linear value (no clamping: [`to_u8`] clamps).
#[inline]
pub fn srgb_oetf(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// `to_u8(srgb_oetf(v))`, exactly, without a `powf`. The function only rises with `v`,
/// so each 8-bit code has a first value (`Srgb8::first`). Values in [0, 1] are bucketed by
/// their top 16 bits: two codes' first values lie at least 1.5·10⁵ ulps apart and a bucket
/// is 2¹⁶ ulps wide, so a bucket holds at most one, and a value's code is its bucket's
/// starting code, plus one where it reaches the next code's first value. A path-traced
/// frame shown in a window is converted at every pass, on the UI thread: at 760 x 565 a
/// `powf` per channel took 23 ms, this 7 ms.
#[inline]
pub fn srgb_u8(v: f32) -> u8 {
    // NaN, zero and below take 0, as `to_u8` gives them.
    if v.is_nan() || v <= 0.0 {
        return 0;
    }
    if v >= 1.0 {
        return 255;
    }
    let table = Srgb8::get();
    let k = table.bucket[(v.to_bits() >> 16) as usize];
    k + u8::from(v >= table.first[usize::from(k) + 1])
}

/// The tables of [`srgb_u8`].
struct Srgb8 {
    /// `first[k]`: the smallest `v` with `to_u8(srgb_oetf(v)) >= k` (`first[0]` unused,
    /// `first[256]` infinite).
    first: [f32; 257],
    /// The code of the first value of each bucket of values in [0, 1): `v.to_bits() >> 16`.
    bucket: Vec<u8>,
}

impl Srgb8 {
    fn get() -> &'static Srgb8 {
        static TABLES: std::sync::OnceLock<Srgb8> = std::sync::OnceLock::new();
        TABLES.get_or_init(|| {
            let code = |bits: u32| to_u8(srgb_oetf(f32::from_bits(bits)));
            let mut first = [f32::INFINITY; 257];
            for (k, slot) in first.iter_mut().enumerate().take(256).skip(1) {
                // Non-negative floats order as their bit patterns do: bisect those in
                // [0, 1], where code(0) = 0 < k <= 255 = code(1).
                let (mut lo, mut hi) = (0u32, 1.0f32.to_bits());
                while hi - lo > 1 {
                    let mid = lo + (hi - lo) / 2;
                    if usize::from(code(mid)) >= k {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                *slot = f32::from_bits(hi);
            }
            let bucket = (0..=(1.0f32.to_bits() >> 16)).map(|b| code(b << 16)).collect();
            Srgb8 { first, bucket }
        })
    }
}

/// Converts a linear channel value to 8 bits, clamping to [0, 1]; NaN becomes 0.
#[inline]
pub fn to_u8(v: f32) -> u8 {
    if v >= 0.0 {
        (v.min(1.0) * 255.0 + 0.5) as u8
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_codes_from_the_thresholds_are_those_of_the_formula() {
        let exact = |v: f32| to_u8(srgb_oetf(v));
        let t = &Srgb8::get().first;
        // Around each code's first value, ulp by ulp, where a wrong threshold would show,
        // and at each bucket's edges.
        for &first in &t[1..256] {
            let b = i64::from(first.to_bits());
            for d in -64..=64 {
                let v = f32::from_bits((b + d).clamp(0, i64::from(u32::MAX)) as u32);
                assert_eq!(srgb_u8(v), exact(v), "v = {v:e} ({:#x})", v.to_bits());
            }
        }
        for b in 0..=(1.0f32.to_bits() >> 16) {
            for d in [0, 1, 0xffff] {
                let v = f32::from_bits((b << 16) + d);
                assert_eq!(srgb_u8(v), exact(v), "v = {v:e} ({:#x})", v.to_bits());
            }
        }
        // The gaps between codes' first values are at least a bucket wide.
        assert!(t[1..256].windows(2).all(|w| w[1].to_bits() - w[0].to_bits() > 1 << 16));
        // A sweep of [0, 1] in bit-pattern steps, and values outside it.
        for bits in (0..=1.0f32.to_bits()).step_by(251) {
            let v = f32::from_bits(bits);
            assert_eq!(srgb_u8(v), exact(v), "v = {v:e}");
        }
        for v in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, -1e-30, -1.0, 1.0, 1.5, 1e30] {
            assert_eq!(srgb_u8(v), exact(v), "v = {v}");
        }
        // And through the image: gain, transfer and channel order.
        let mut img = Image::try_new(2, 1).unwrap();
        img.colour = vec![Vec3::new(0.2, 0.5, 0.9), Vec3::new(-1.0, 0.003, 4.0)];
        let opts = WriteOptions { transfer: Transfer::Srgb, exposure: -1.0, ..Default::default() };
        let want: Vec<u8> = img.colour.iter().flat_map(|c| c.to_array()).map(|v| exact(v * 0.5)).collect();
        assert_eq!(img.to_rgb8_with(&opts), want);
        let linear: Vec<u8> = img.colour.iter().flat_map(|c| c.to_array()).map(to_u8).collect();
        assert_eq!(img.to_rgb8(), linear);
        assert_eq!(img.to_rgb8_with(&WriteOptions::default()), linear);
    }

    #[test]
    fn too_large_is_an_error_not_an_abort() {
        let e = Image::try_new(1 << 20, 1 << 20).unwrap_err();
        assert!(e.to_string().contains("too large"), "{e}");
        assert!(Image::try_new(0, 10).is_err());
    }

    #[test]
    fn missing_folder_is_reported_and_nothing_written() {
        let img = Image::try_new(2, 2).unwrap();
        let e = img.write(Path::new("/nonexistent-grsh-dir/x.png"), &WriteOptions::default()).unwrap_err();
        assert!(e.to_string().contains("cannot write image /nonexistent-grsh-dir/x.png"), "{e}");
        assert!(e.to_string().contains("does not exist"), "{e}");
    }

    #[test]
    fn clamps_and_rounds() {
        assert_eq!(to_u8(-1.0), 0);
        assert_eq!(to_u8(2.0), 255);
        assert_eq!(to_u8(f32::NAN), 0);
        assert_eq!(to_u8(0.5), 128);
    }

    /// A scratch folder, removed when dropped.
    struct Scratch(PathBuf);

    impl Scratch {
        fn new(tag: &str) -> Scratch {
            let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
            let d = std::env::temp_dir().join(format!("grsh-image-{tag}-{}-{nanos}", std::process::id()));
            std::fs::create_dir_all(&d).unwrap();
            Scratch(d)
        }
        fn names(&self) -> Vec<String> {
            let mut v: Vec<String> = std::fs::read_dir(&self.0)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A 7 × 5 image of smooth ramps, with values above 1 and exact zeros.
    fn ramps() -> Image {
        let mut img = Image::try_new(7, 5).unwrap();
        for y in 0..5 {
            for x in 0..7 {
                let i = img.index(x, y);
                img.colour[i] = Vec3::new(x as f32 / 6.0, y as f32 / 4.0 * 3.0, 0.1 + 0.013 * (x * y) as f32);
            }
        }
        img
    }

    #[test]
    fn png_round_trips_exactly_in_8_bits_as_to_rgb8_always_quantised() {
        let s = Scratch::new("png");
        let img = ramps();
        let path = s.0.join("out.PNG");
        img.write(&path, &WriteOptions::default()).unwrap();
        let back = image::open(&path).unwrap();
        let image::DynamicImage::ImageRgb8(rgb) = back else { panic!("not 8-bit RGB: {:?}", back.color()) };
        assert_eq!((rgb.width(), rgb.height()), (7, 5));
        assert_eq!(rgb.as_raw(), &img.to_rgb8());
        // The old quantisation, channel by channel: clamp, times 255, plus 0.5, truncate.
        let expect: Vec<u8> = img
            .colour
            .iter()
            .flat_map(|c| c.to_array())
            .map(|v| if v >= 0.0 { (v.min(1.0) * 255.0 + 0.5) as u8 } else { 0 })
            .collect();
        assert_eq!(rgb.as_raw(), &expect);
        let read = Image::read(&path).unwrap();
        assert_eq!(read.to_rgb8(), expect);
        assert_eq!(s.names(), ["out.PNG"]);
    }

    #[test]
    fn jpeg_round_trips_within_a_tolerance() {
        let s = Scratch::new("jpeg");
        let mut img = Image::try_new(32, 16).unwrap();
        for y in 0..16 {
            for x in 0..32 {
                let i = img.index(x, y);
                img.colour[i] = Vec3::new(x as f32 / 31.0, y as f32 / 15.0, 0.5);
            }
        }
        for name in ["out.jpg", "out.JPEG"] {
            let path = s.0.join(name);
            img.write(&path, &WriteOptions::default()).unwrap();
            assert_eq!(image::ImageFormat::from_path(&path).unwrap(), image::ImageFormat::Jpeg);
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(&bytes[..2], &[0xFF, 0xD8], "{name} is not JPEG data");
            let back = Image::read(&path).unwrap();
            assert_eq!((back.width, back.height), (32, 16));
            let worst =
                img.colour.iter().zip(&back.colour).map(|(a, b)| (*a - *b).abs().max_element()).fold(0.0, f32::max);
            assert!(worst < 12.0 / 255.0, "{name}: a channel is off by {}", worst * 255.0);
        }
    }

    #[test]
    fn exr_round_trips_bit_exactly_and_exposure_doubles_it() {
        let s = Scratch::new("exr");
        let img = ramps();
        let path = s.0.join("out.exr");
        img.write(&path, &WriteOptions::default()).unwrap();
        let back = image::open(&path).unwrap();
        let image::DynamicImage::ImageRgba32F(rgba) = back else { panic!("not float RGBA: {:?}", back.color()) };
        for (c, p) in img.colour.iter().zip(rgba.pixels()) {
            assert_eq!([c.x.to_bits(), c.y.to_bits(), c.z.to_bits(), 1f32.to_bits()], p.0.map(f32::to_bits));
        }
        assert_eq!(Image::read(&path).unwrap().colour, img.colour);

        // Exposure +1 doubles every value (exactly: a power of two); Srgb changes nothing.
        let doubled = s.0.join("doubled.Exr");
        img.write(&doubled, &WriteOptions { exposure: 1.0, transfer: Transfer::Srgb, ..Default::default() }).unwrap();
        let back = Image::read(&doubled).unwrap();
        for (a, b) in img.colour.iter().zip(&back.colour) {
            assert_eq!(*a * 2.0, *b);
        }
    }

    #[test]
    fn hdr_round_trips_within_rgbe_precision() {
        let s = Scratch::new("hdr");
        let mut img = ramps();
        img.colour[3] = Vec3::new(40.0, 0.002, 1.0);
        let path = s.0.join("out.hdr");
        img.write(&path, &WriteOptions::default()).unwrap();
        let back = image::open(&path).unwrap();
        assert_eq!(back.color(), image::ColorType::Rgb32F);
        let back = Image::read(&path).unwrap();
        for (a, b) in img.colour.iter().zip(&back.colour) {
            // RGBE: an 8-bit mantissa shared under the largest channel's exponent.
            let step = a.max_element() / 128.0;
            assert!((*a - *b).abs().max_element() <= step, "{a} came back as {b}");
        }
    }

    #[test]
    fn unknown_or_missing_extensions_list_the_supported_ones_and_write_nothing() {
        let s = Scratch::new("ext");
        let img = ramps();
        for name in ["out.tga", "out", "out.png.bak"] {
            let e = img.write(&s.0.join(name), &WriteOptions::default()).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
            assert!(e.contains(".png, .jpg, .jpeg, .exr and .hdr"), "{e}");
        }
        assert!(s.names().is_empty(), "{:?}", s.names());
    }

    #[test]
    fn srgb_maps_half_to_188_and_linear_keeps_128() {
        let mut img = Image::try_new(3, 1).unwrap();
        img.colour = vec![Vec3::splat(0.5), Vec3::new(0.0, 1.0, 0.001), Vec3::splat(0.25)];
        let srgb = WriteOptions { transfer: Transfer::Srgb, ..Default::default() };
        let bytes = img.to_rgb8_with(&srgb);
        assert_eq!(&bytes[..3], &[188, 188, 188]);
        assert_eq!(&bytes[3..6], &[0, 255, to_u8(0.012_92)]);
        assert_eq!(&img.to_rgb8_with(&WriteOptions::default())[..3], &[128, 128, 128]);
        // Exposure first, then the curve: 0.25 · 2 = 0.5.
        let brighter = WriteOptions { exposure: 1.0, ..srgb.clone() };
        assert_eq!(&img.to_rgb8_with(&brighter)[6..], &[188, 188, 188]);

        let s = Scratch::new("srgb");
        let path = s.0.join("srgb.png");
        img.write(&path, &srgb).unwrap();
        assert_eq!(&image::open(&path).unwrap().to_rgb8().as_raw()[..3], &[188, 188, 188]);
    }

    #[test]
    fn unreadable_files_are_clear_errors() {
        let s = Scratch::new("read");
        let e = Image::read(&s.0.join("missing.png")).unwrap_err().to_string();
        assert!(e.contains("cannot read") && e.contains("missing.png"), "{e}");
        let junk = s.0.join("junk.png");
        std::fs::write(&junk, b"not an image at all").unwrap();
        let e = Image::read(&junk).unwrap_err().to_string();
        assert!(e.contains("cannot read") && e.contains("junk.png"), "{e}");
    }

    #[test]
    fn image_writes_keep_the_old_file_when_refused() {
        let s = Scratch::new("protect");
        let script = s.0.join("scene.png");
        std::fs::write(&script, b"pretend script").unwrap();
        let options = WriteOptions { protect: vec![script.clone()], ..Default::default() };
        let e = ramps().write(&script, &options).unwrap_err().to_string();
        assert!(e.starts_with("cannot write image") && e.contains("inputs"), "{e}");
        assert_eq!(std::fs::read(&script).unwrap(), b"pretend script");
        assert_eq!(s.names(), ["scene.png"]);
    }
}
