//! Animations and tiles as scripts see them: `gr.frame_number()` and `gr.frame_range()`,
//! frame patterns in output names (`turn-%04d.png`), and the tile of every image a
//! `--tile I/N` run writes instead of the image.
//!
//! A run renders one frame per fresh session (the shell makes a new Lua state for every
//! frame), so a script is a function of its frame number and nothing carries over from
//! one frame to the next: frame 17 rendered alone is frame 17 of the whole run.

use std::path::{Path, PathBuf};

use grsh_engine::tiles::{tile_path, Tile};
use grsh_engine::{FramePlan, Image, PixelRect, TileSpec};
use mlua::{Lua, Table};

use crate::args::located;
use crate::session::State;

/// The frame a session renders, and the run's range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameInfo {
    pub number: i64,
    pub first: i64,
    pub last: i64,
}

impl Default for FrameInfo {
    /// A run without `--frames` renders frame 1 of 1.
    fn default() -> Self {
        FrameInfo { number: 1, first: 1, last: 1 }
    }
}

impl FrameInfo {
    /// Whether the run renders more than one frame (so every output name needs a pattern).
    pub fn several(&self) -> bool {
        self.first != self.last
    }
}

/// Adds `gr.frame_number` and `gr.frame_range` to the `gr` table.
pub(crate) fn register(lua: &Lua, gr: &Table) -> mlua::Result<()> {
    gr.set("frame_number", lua.create_function(|lua, ()| Ok(frame_info(lua).number))?)?;
    gr.set(
        "frame_range",
        lua.create_function(|lua, ()| {
            let f = frame_info(lua);
            Ok((f.first, f.last))
        })?,
    )?;
    Ok(())
}

fn frame_info(lua: &Lua) -> FrameInfo {
    lua.app_data_ref::<State>().map(|st| st.options.frame).unwrap_or_default()
}

fn tile_of(lua: &Lua) -> Option<TileSpec> {
    lua.app_data_ref::<State>().and_then(|st| st.options.tile)
}

/// `name` with every frame pattern replaced by `frame`: `%d`, `%Nd` (padded with spaces,
/// as printf does) and `%0Nd` (with zeros), N at most 2 digits; `%%` is one `%`; any other
/// `%` stays as it is. Also says whether it held a pattern.
pub fn expand_frame_pattern(name: &str, frame: i64) -> (String, bool) {
    let mut out = String::with_capacity(name.len() + 8);
    let mut found = false;
    let mut rest = name;
    while let Some(i) = rest.find('%') {
        out.push_str(&rest[..i]);
        let after = &rest[i + 1..];
        if let Some(r) = after.strip_prefix('%') {
            out.push('%');
            rest = r;
            continue;
        }
        let zero = after.starts_with('0');
        let digits_from = usize::from(zero);
        let digits: String = after[digits_from..].chars().take_while(char::is_ascii_digit).take(2).collect();
        let spec_end = digits_from + digits.len();
        if after[spec_end..].starts_with('d') {
            let width: usize = digits.parse().unwrap_or(0);
            if zero {
                out.push_str(&format!("{frame:0width$}"));
            } else {
                out.push_str(&format!("{frame:width$}"));
            }
            found = true;
            rest = &after[spec_end + 1..];
        } else {
            out.push('%');
            rest = after;
        }
    }
    out.push_str(rest);
    (out, found)
}

/// The file `gr.render`/`gr.preview` asked for, with this frame's number in its pattern.
/// Several frames and no pattern would write every frame over the last: an error.
pub(crate) fn output_name(lua: &Lua, fname: &str, asked: &str) -> mlua::Result<String> {
    let frame = frame_info(lua);
    let (name, patterned) = expand_frame_pattern(asked, frame.number);
    if frame.several() && !patterned {
        return Err(located(
            lua,
            format!(
                "{fname}: the file name '{asked}' has no frame pattern, but frames {} to {} are rendered and \
                 each would overwrite the last; put the frame number in it, e.g. '{}'",
                frame.first,
                frame.last,
                suggest_pattern(asked)
            ),
        ));
    }
    Ok(name)
}

/// `name` with `-%04d` before its extension.
fn suggest_pattern(name: &str) -> String {
    match name.rfind('.') {
        Some(dot) if dot > 0 && !name[dot..].contains('/') => format!("{}-%04d{}", &name[..dot], &name[dot..]),
        _ => format!("{name}-%04d"),
    }
}

/// The pixels this run renders of a `width` × `height` image: its tile, or all.
pub(crate) fn window(lua: &Lua, width: u32, height: u32) -> grsh_engine::Result<Option<PixelRect>> {
    tile_of(lua).map(|t| t.window(width, height)).transpose()
}

/// Writes what a render made, encoded as `output` says (the rendered frame's): the image itself, or (with `--tile`) its tile file beside
/// where the image goes. Returns the file written.
// The frame's own output settings travel beside its plan: they depend on what it drew.
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_output(
    lua: &Lua,
    path: &Path,
    image: &Image,
    plan: &FramePlan,
    output: &grsh_engine::OutputSettings,
    width: u32,
    height: u32,
    window: Option<PixelRect>,
) -> grsh_engine::Result<PathBuf> {
    let options = crate::gr::frame_write_options(lua, output);
    let (Some(tile), Some(window)) = (tile_of(lua), window) else {
        image.write(path, &options)?;
        return Ok(path.to_path_buf());
    };
    // The format is checked now, not when the tiles are merged on another machine.
    grsh_engine::image::ImageFormat::from_path(path)
        .map_err(|message| grsh_engine::EngineError::ImageWrite { path: path.to_path_buf(), message })?;
    let output_name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let file = tile_path(path, tile);
    Tile {
        output_name,
        image_width: width,
        image_height: height,
        window,
        tile,
        frame: frame_info(lua).number,
        samples: plan.options.samples_per_pixel,
        output: *output,
        pixels: image.clone(),
    }
    .write(&file, &options.protect)?;
    Ok(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_expand_like_printf() {
        assert_eq!(expand_frame_pattern("turn-%04d.png", 7), ("turn-0007.png".into(), true));
        assert_eq!(expand_frame_pattern("f%d.png", 120), ("f120.png".into(), true));
        assert_eq!(expand_frame_pattern("f%3d.png", 5), ("f  5.png".into(), true));
        assert_eq!(expand_frame_pattern("50%%-%02d.exr", 3), ("50%-03.exr".into(), true));
        assert_eq!(expand_frame_pattern("50%.png", 3), ("50%.png".into(), false));
        assert_eq!(expand_frame_pattern("plain.png", 3), ("plain.png".into(), false));
        assert_eq!(expand_frame_pattern("a%", 3), ("a%".into(), false));
        assert_eq!(suggest_pattern("out/turn.png"), "out/turn-%04d.png");
    }
}
