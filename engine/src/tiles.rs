//! Tiles: one image rendered in parts, by several processes or machines, and put back
//! together into exactly the pixels one process makes.
//!
//! A tile is a band of rows ([`TileSpec::window`]: tile `I` of `N` covers rows
//! `⌊(I−1)·H/N⌋ .. ⌊I·H/N⌋`). The pipeline renders a [`PixelRect`] of a frame
//! ([`crate::FrameRequest::window`]); renderers that can draw a sub-rectangle with the same
//! per-pixel values as the whole image say so ([`crate::Renderer::renders_windows`]), and
//! every other stage is rendered whole and cropped, so a tile is always correct.
//!
//! A rendered tile is kept as a **tile file** (`.grtile`, written atomically) whose float
//! data is the renderer's own, bit for bit, so that [`merge_tiles`] makes the same image,
//! and [`crate::Image::write`] the same bytes, as a single process. The format, version 1:
//!
//! ```text
//! grsh-tile 1\n
//! output turn-0001.png\n        the image's file name (no folders), for a check
//! image 640 480\n               the whole image's width and height
//! window 0 120 640 120\n        x y width height of this tile's pixels
//! tile 2 4\n                    which tile of how many
//! frame 1\n                     the frame number
//! samples 64\n                  samples per pixel
//! transfer srgb\n               how 8-bit files encode values: linear or srgb
//! exposure 0\n                  stops (Rust's shortest exact f32 text)
//! end\n
//! width · height × (r, g, b, depth) as little-endian f32, rows top first
//! ```
//!
//! Lines may come in any order between the first and `end`; unknown keys are an error, so
//! that a newer format is never misread. A tile of an image `out/turn-0001.png` is named
//! `out/turn-0001.png.tile-2-of-4.grtile` ([`tile_path`]): the merged image goes where
//! the tiles are.

use std::io::Read;
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::error::{EngineError, Result};
use crate::image::{Image, Transfer, WriteOptions};
use crate::output::write_atomically;
use crate::pipeline::OutputSettings;

/// A rectangle of pixels: `x`, `y` the top-left corner (row 0 is the top).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    pub x: u32,
    pub y: u32,
    pub width: u32,
    pub height: u32,
}

impl PixelRect {
    /// The whole of a `width` × `height` image.
    pub fn whole(width: u32, height: u32) -> PixelRect {
        PixelRect { x: 0, y: 0, width, height }
    }

    /// Whether the rectangle holds pixel (`x`, `y`).
    #[inline]
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x && y >= self.y && x - self.x < self.width && y - self.y < self.height
    }

    /// Whether it meets the rectangle of `w` × `h` pixels whose corner is (`x`, `y`).
    #[inline]
    pub fn meets(&self, x: u32, y: u32, w: u32, h: u32) -> bool {
        x < self.x + self.width && self.x < x + w && y < self.y + self.height && self.y < y + h
    }

    /// Whether it lies inside a `width` × `height` image and holds a pixel.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.width > 0
            && self.height > 0
            && u64::from(self.x) + u64::from(self.width) <= u64::from(width)
            && u64::from(self.y) + u64::from(self.height) <= u64::from(height)
    }
}

/// Tile `index` (from 1) of `count`: what `--tile I/N` names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileSpec {
    pub index: u32,
    pub count: u32,
}

impl TileSpec {
    /// Parses `I/N` with 1 ≤ I ≤ N.
    pub fn parse(s: &str) -> std::result::Result<TileSpec, String> {
        let (i, n) = s.split_once('/').ok_or_else(|| format!("`{s}` is not I/N (tile I of N, e.g. 2/4)"))?;
        let index: u32 = i.trim().parse().map_err(|_| format!("tile `{i}` is not a whole number"))?;
        let count: u32 = n.trim().parse().map_err(|_| format!("tile count `{n}` is not a whole number"))?;
        if count == 0 {
            return Err("the tile count must be at least 1".into());
        }
        if index == 0 || index > count {
            return Err(format!("tile {index} of {count} does not exist: tiles are numbered 1 to {count}"));
        }
        Ok(TileSpec { index, count })
    }

    /// The rows of a `width` × `height` image this tile covers, or why it has none.
    pub fn window(&self, width: u32, height: u32) -> Result<PixelRect> {
        if self.count > height {
            return Err(EngineError::InvalidScene(format!(
                "{} tiles of rows cannot split an image {height} pixels high; use at most {height} tiles",
                self.count
            )));
        }
        let edge = |k: u32| (u64::from(k) * u64::from(height) / u64::from(self.count)) as u32;
        let (y0, y1) = (edge(self.index - 1), edge(self.index));
        Ok(PixelRect { x: 0, y: y0, width, height: y1 - y0 })
    }
}

impl std::fmt::Display for TileSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Image {
    /// The pixels of `rect` as an image of their own; `rect` must fit.
    pub fn crop(&self, rect: PixelRect) -> Result<Image> {
        if !rect.fits(self.width, self.height) {
            return Err(EngineError::InvalidScene(format!(
                "the window {rect:?} does not fit a {}x{} image",
                self.width, self.height
            )));
        }
        if rect == PixelRect::whole(self.width, self.height) {
            return Ok(self.clone());
        }
        let mut out = Image::try_new(rect.width, rect.height)?;
        for row in 0..rect.height {
            let from = self.index(rect.x, rect.y + row);
            let to = out.index(0, row);
            let n = rect.width as usize;
            out.colour[to..to + n].copy_from_slice(&self.colour[from..from + n]);
            out.depth[to..to + n].copy_from_slice(&self.depth[from..from + n]);
        }
        Ok(out)
    }

    /// Copies `part` into this image with its corner at (`x`, `y`); it must fit.
    pub fn paste(&mut self, part: &Image, x: u32, y: u32) -> Result<()> {
        let rect = PixelRect { x, y, width: part.width, height: part.height };
        if !rect.fits(self.width, self.height) {
            return Err(EngineError::InvalidScene(format!(
                "a {}x{} part at ({x}, {y}) does not fit a {}x{} image",
                part.width, part.height, self.width, self.height
            )));
        }
        for row in 0..part.height {
            let to = self.index(x, y + row);
            let from = part.index(0, row);
            let n = part.width as usize;
            self.colour[to..to + n].copy_from_slice(&part.colour[from..from + n]);
            self.depth[to..to + n].copy_from_slice(&part.depth[from..from + n]);
        }
        Ok(())
    }
}

/// The suffix every tile file's name ends in.
pub const TILE_EXTENSION: &str = "grtile";

/// Where tile `tile` of the image `output` is kept: beside it, `NAME.tile-I-of-N.grtile`.
pub fn tile_path(output: &Path, tile: TileSpec) -> PathBuf {
    let mut name = output.as_os_str().to_os_string();
    name.push(format!(".tile-{}-of-{}.{TILE_EXTENSION}", tile.index, tile.count));
    PathBuf::from(name)
}

/// The image a tile file's name belongs to, and which tile it says it is, or `None` for
/// a name that is not a tile's.
pub fn output_of_tile(path: &Path) -> Option<(PathBuf, TileSpec)> {
    let s = path.to_str()?;
    let stem = s.strip_suffix(&format!(".{TILE_EXTENSION}"))?;
    let (output, spec) = stem.rsplit_once(".tile-")?;
    let (i, n) = spec.split_once("-of-")?;
    let tile = TileSpec { index: i.parse().ok()?, count: n.parse().ok()? };
    (tile.index >= 1 && tile.index <= tile.count && !output.is_empty()).then(|| (PathBuf::from(output), tile))
}

/// One rendered tile: where it goes and its pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Tile {
    /// The image's file name (no folders).
    pub output_name: String,
    pub image_width: u32,
    pub image_height: u32,
    pub window: PixelRect,
    pub tile: TileSpec,
    pub frame: i64,
    pub samples: u32,
    pub output: OutputSettings,
    /// `window.width` × `window.height` pixels.
    pub pixels: Image,
}

const MAGIC: &str = "grsh-tile 1";
/// Header lines are short; a file whose header runs past this is not a tile.
const MAX_HEADER: usize = 64 * 1024;

impl Tile {
    /// Writes the tile file atomically (never over one of `protect`).
    pub fn write(&self, path: &Path, protect: &[PathBuf]) -> Result<()> {
        let transfer = match self.output.transfer {
            Transfer::Linear => "linear",
            Transfer::Srgb => "srgb",
        };
        let w = self.window;
        let header = format!(
            "{MAGIC}\noutput {}\nimage {} {}\nwindow {} {} {} {}\ntile {} {}\nframe {}\nsamples {}\ntransfer {transfer}\nexposure {}\nend\n",
            self.output_name,
            self.image_width,
            self.image_height,
            w.x,
            w.y,
            w.width,
            w.height,
            self.tile.index,
            self.tile.count,
            self.frame,
            self.samples,
            self.output.exposure,
        );
        write_atomically(path, protect, |out| {
            out.write_all(header.as_bytes())?;
            let mut buf = Vec::with_capacity(self.pixels.colour.len() * 16);
            for (c, d) in self.pixels.colour.iter().zip(&self.pixels.depth) {
                for v in [c.x, c.y, c.z, *d] {
                    buf.extend_from_slice(&v.to_le_bytes());
                }
            }
            out.write_all(&buf)
        })
    }

    /// Reads a tile file, checking everything it says; errors name the file and what is wrong.
    pub fn read(path: &Path) -> Result<Tile> {
        let bad = |m: String| EngineError::InvalidScene(format!("{}: {m}", path.display()));
        let mut file = std::fs::File::open(path).map_err(|source| EngineError::Io { path: path.into(), source })?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(|source| EngineError::Io { path: path.into(), source })?;
        let end = find(&bytes[..bytes.len().min(MAX_HEADER)], b"\nend\n")
            .ok_or_else(|| bad("not a grsh tile file (no header ending in `end`)".into()))?;
        let header = std::str::from_utf8(&bytes[..end]).map_err(|_| bad("the header is not text".into()))?;
        let mut lines = header.lines();
        if lines.next() != Some(MAGIC) {
            return Err(bad(format!("not a grsh tile file: it does not start with `{MAGIC}`")));
        }
        let mut fields: Vec<(&str, &str)> = Vec::new();
        for line in lines {
            let (k, v) = line.split_once(' ').unwrap_or((line, ""));
            if fields.iter().any(|(f, _)| *f == k) {
                return Err(bad(format!("the header says `{k}` twice")));
            }
            fields.push((k, v));
        }
        let get = |k: &str| {
            fields.iter().find(|(f, _)| *f == k).map(|(_, v)| *v).ok_or_else(|| bad(format!("the header has no `{k}`")))
        };
        for (k, _) in &fields {
            if !["output", "image", "window", "tile", "frame", "samples", "transfer", "exposure"].contains(k) {
                return Err(bad(format!("unknown header line `{k}` (a newer grsh's tile?)")));
            }
        }
        let numbers = |k: &str, n: usize| -> Result<Vec<u32>> {
            let v: Vec<u32> = get(k)?
                .split(' ')
                .map(|t| t.parse::<u32>())
                .collect::<std::result::Result<_, _>>()
                .map_err(|_| bad(format!("`{k}` is not {n} whole numbers")))?;
            if v.len() != n {
                return Err(bad(format!("`{k}` is not {n} whole numbers")));
            }
            Ok(v)
        };
        let image = numbers("image", 2)?;
        let window = numbers("window", 4)?;
        let tile = numbers("tile", 2)?;
        let window = PixelRect { x: window[0], y: window[1], width: window[2], height: window[3] };
        if !window.fits(image[0], image[1]) {
            return Err(bad(format!("its window {window:?} does not fit the {}x{} image", image[0], image[1])));
        }
        let tile = TileSpec::parse(&format!("{}/{}", tile[0], tile[1])).map_err(bad)?;
        let frame: i64 = get("frame")?.parse().map_err(|_| bad("`frame` is not a whole number".into()))?;
        let samples: u32 = get("samples")?.parse().map_err(|_| bad("`samples` is not a whole number".into()))?;
        let transfer = match get("transfer")? {
            "linear" => Transfer::Linear,
            "srgb" => Transfer::Srgb,
            other => return Err(bad(format!("`transfer` is `{other}`, not linear or srgb"))),
        };
        let exposure: f32 = get("exposure")?.parse().map_err(|_| bad("`exposure` is not a number".into()))?;
        let output_name = get("output")?.to_string();
        let data = &bytes[end + "\nend\n".len()..];
        let n = window.width as usize * window.height as usize;
        if data.len() != n * 16 {
            return Err(bad(format!(
                "it holds {} bytes of pixels where a {}x{} window has {} (a file cut short?)",
                data.len(),
                window.width,
                window.height,
                n * 16
            )));
        }
        let mut pixels = Image::try_new(window.width, window.height)?;
        for (i, px) in data.chunks_exact(16).enumerate() {
            let f = |k: usize| f32::from_le_bytes([px[4 * k], px[4 * k + 1], px[4 * k + 2], px[4 * k + 3]]);
            pixels.colour[i] = Vec3::new(f(0), f(1), f(2));
            pixels.depth[i] = f(3);
        }
        Ok(Tile {
            output_name,
            image_width: image[0],
            image_height: image[1],
            window,
            tile,
            frame,
            samples,
            output: OutputSettings { transfer, exposure },
            pixels,
        })
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Puts the tiles of one image together: they must be tiles 1 to N of the same N, of the
/// same image size, frame, samples and output settings, and cover every pixel once.
/// Returns the image and how to write it.
pub fn merge_tiles(tiles: &[(PathBuf, Tile)]) -> Result<(Image, WriteOptions)> {
    let bad = |m: String| EngineError::InvalidScene(m);
    let Some((first_path, first)) = tiles.first() else {
        return Err(bad("no tiles to merge".into()));
    };
    let count = first.tile.count;
    let mut seen: Vec<Option<&Path>> = vec![None; count as usize];
    for (path, t) in tiles {
        let differs = |what: &str, a: String, b: String| {
            bad(format!(
                "{} and {} belong to different renders: {what} {a} against {b}",
                first_path.display(),
                path.display()
            ))
        };
        if t.tile.count != count {
            return Err(differs("tile count", count.to_string(), t.tile.count.to_string()));
        }
        if (t.image_width, t.image_height) != (first.image_width, first.image_height) {
            return Err(differs(
                "image size",
                format!("{}x{}", first.image_width, first.image_height),
                format!("{}x{}", t.image_width, t.image_height),
            ));
        }
        if t.frame != first.frame {
            return Err(differs("frame", first.frame.to_string(), t.frame.to_string()));
        }
        if t.samples != first.samples {
            return Err(differs("samples per pixel", first.samples.to_string(), t.samples.to_string()));
        }
        if t.output != first.output {
            return Err(differs("output settings", format!("{:?}", first.output), format!("{:?}", t.output)));
        }
        if t.output_name != first.output_name {
            return Err(differs("image name", first.output_name.clone(), t.output_name.clone()));
        }
        if let Some(other) = seen[t.tile.index as usize - 1].replace(path) {
            return Err(bad(format!(
                "{} and {} are both tile {} of {count}",
                other.display(),
                path.display(),
                t.tile.index
            )));
        }
    }
    let missing: Vec<String> =
        seen.iter().enumerate().filter(|(_, s)| s.is_none()).map(|(i, _)| (i + 1).to_string()).collect();
    if !missing.is_empty() {
        return Err(bad(format!(
            "{}: tile{} {} of {count} {} missing",
            first.output_name,
            if missing.len() == 1 { "" } else { "s" },
            missing.join(", "),
            if missing.len() == 1 { "is" } else { "are" }
        )));
    }
    let mut image = Image::try_new(first.image_width, first.image_height)?;
    let mut covered = vec![0u8; image.colour.len()];
    for (path, t) in tiles {
        image.paste(&t.pixels, t.window.x, t.window.y)?;
        for y in t.window.y..t.window.y + t.window.height {
            for x in t.window.x..t.window.x + t.window.width {
                let i = image.index(x, y);
                covered[i] += 1;
                if covered[i] > 1 {
                    return Err(bad(format!("{} overlaps another tile at pixel ({x}, {y})", path.display())));
                }
            }
        }
    }
    if let Some(i) = covered.iter().position(|&c| c == 0) {
        let (x, y) = (i as u32 % image.width, i as u32 / image.width);
        return Err(bad(format!("the tiles of {} leave pixel ({x}, {y}) uncovered", first.output_name)));
    }
    let options =
        WriteOptions { transfer: first.output.transfer, exposure: first.output.exposure, protect: Vec::new() };
    Ok((image, options))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_cover_the_image_once() {
        for h in [1u32, 7, 64, 100, 1080] {
            for n in 1..=h.min(9) {
                let mut next = 0;
                for i in 1..=n {
                    let w = TileSpec { index: i, count: n }.window(5, h).unwrap();
                    assert_eq!(w.y, next);
                    assert!(w.height >= 1);
                    next = w.y + w.height;
                }
                assert_eq!(next, h);
            }
        }
        assert!(TileSpec { index: 1, count: 5 }.window(8, 4).is_err());
    }

    #[test]
    fn specs_parse_and_refuse() {
        assert_eq!(TileSpec::parse("2/4").unwrap(), TileSpec { index: 2, count: 4 });
        assert!(TileSpec::parse("0/4").unwrap_err().contains("numbered 1 to 4"));
        assert!(TileSpec::parse("5/4").is_err());
        assert!(TileSpec::parse("1/0").is_err());
        assert!(TileSpec::parse("x").is_err());
    }

    #[test]
    fn tile_names_go_both_ways() {
        let t = TileSpec { index: 3, count: 12 };
        let p = tile_path(Path::new("out/turn-0001.png"), t);
        assert_eq!(p, Path::new("out/turn-0001.png.tile-3-of-12.grtile"));
        assert_eq!(output_of_tile(&p), Some((PathBuf::from("out/turn-0001.png"), t)));
        assert_eq!(output_of_tile(Path::new("a.png")), None);
    }

    #[test]
    fn files_keep_every_bit_and_merge() {
        let dir = std::env::temp_dir().join(format!("grsh-tiles-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut whole = Image::try_new(5, 7).unwrap();
        for (i, c) in whole.colour.iter_mut().enumerate() {
            *c = Vec3::new(i as f32 * 0.1, f32::from_bits(0x3f80_0001), -0.0);
        }
        whole.depth[3] = 2.5;
        let output = OutputSettings { transfer: Transfer::Srgb, exposure: 0.1 };
        let mut tiles = Vec::new();
        for i in 1..=3 {
            let tile = TileSpec { index: i, count: 3 };
            let window = tile.window(5, 7).unwrap();
            let t = Tile {
                output_name: "a.png".into(),
                image_width: 5,
                image_height: 7,
                window,
                tile,
                frame: 4,
                samples: 9,
                output,
                pixels: whole.crop(window).unwrap(),
            };
            let p = tile_path(&dir.join("a.png"), tile);
            t.write(&p, &[]).unwrap();
            let back = Tile::read(&p).unwrap();
            assert_eq!(back, t);
            tiles.push((p, back));
        }
        let (merged, opts) = merge_tiles(&tiles).unwrap();
        assert_eq!(
            merged.colour.iter().map(|c| c.to_array().map(f32::to_bits)).collect::<Vec<_>>(),
            whole.colour.iter().map(|c| c.to_array().map(f32::to_bits)).collect::<Vec<_>>()
        );
        assert_eq!(opts.exposure, 0.1);
        let e = merge_tiles(&tiles[..2]).unwrap_err();
        assert!(e.to_string().contains("tile 3 of 3 is missing"), "{e}");
        std::fs::write(&tiles[0].0, b"grsh-tile 1\nimage 1 1\nend\n").unwrap();
        assert!(Tile::read(&tiles[0].0).unwrap_err().to_string().contains("no `"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
