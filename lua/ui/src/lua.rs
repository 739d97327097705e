//! The `ui` Lua module: `ui.window` and its methods, `ui.image`, `ui.arcball`,
//! `ui.has_display`. Lua functions become [`Callback`]s that run on the UI thread.

use std::path::Path;
use std::rc::Rc;
use std::sync::Arc;

use grsh_engine::Image;
use grsh_gr::{LuaFrame, LuaImage};
use mlua::{Function, Lua, Table, UserData, UserDataMethods, Value};

use crate::{arcball, Arg, Callback, Dialog, DialogKind, FrameRequest, RenderFn, Slider, UiWindow};

fn lua_callback(lua: &Lua, f: Function) -> Callback {
    let weak = lua.weak();
    Rc::new(move |arg| {
        let r = match arg {
            Arg::None => f.call::<()>(()),
            Arg::Colour([r, g, b]) => f.call::<()>((r, g, b)),
            Arg::Drag { dx, dy, x, y, w, h } => f.call::<()>((dx, dy, x, y, w, h)),
            Arg::Text(t) => f.call::<()>(t),
            Arg::Image(image, output) => f.call::<()>(LuaImage(image, output)),
            Arg::Values(values) => {
                // A fresh table per call; `values` keeps slider order for the Rust side.
                let Some(lua) = weak.try_upgrade() else { return Ok(()) };
                lua.create_table().and_then(|t| {
                    for (k, v) in values {
                        t.set(k, v)?;
                    }
                    f.call::<()>(t)
                })
            }
        };
        r.map_err(|e| e.to_string())
    })
}

fn image_arg(v: &Value) -> mlua::Result<LuaImage> {
    match v {
        Value::UserData(ud) if ud.is::<LuaImage>() => Ok(ud.borrow::<LuaImage>()?.clone()),
        _ => Err(mlua::Error::runtime("expected an image (from ui.image or frame:render)")),
    }
}

impl UserData for UiWindow {
    fn add_methods<M: UserDataMethods<Self>>(methods: &mut M) {
        methods.add_method("menu", |lua, this, (title, items): (String, Table)| {
            let mut list = Vec::new();
            for item in items.sequence_values::<Table>() {
                let item = item?;
                let label: String = item.get(1)?;
                let f: Function = item.get(2)?;
                list.push((label, lua_callback(lua, f)));
            }
            let mut m = this.0.borrow_mut();
            match m.menus.iter_mut().find(|(t, _)| *t == title) {
                Some((_, existing)) => existing.extend(list),
                None => m.menus.push((title, list)),
            }
            Ok(())
        });
        methods.add_method("button", |lua, this, (label, f): (String, Function)| {
            this.0.borrow_mut().buttons.push((label, lua_callback(lua, f)));
            Ok(())
        });
        methods.add_method("status", |_, this, text: Option<String>| {
            let mut m = this.0.borrow_mut();
            if let Some(t) = text {
                m.status = t;
            }
            Ok(m.status.clone())
        });
        methods.add_method("show", |lua, this, (v, on_done): (Value, Option<Function>)| {
            let on_done = on_done.map(|f| lua_callback(lua, f));
            match &v {
                Value::Function(f) => {
                    let f = f.clone();
                    let render: RenderFn = Rc::new(move |w, h| {
                        let v: Value = f.call((w, h)).map_err(|e| e.to_string())?;
                        image_arg(&v).map(|i| (i.0, i.1)).map_err(|e| e.to_string())
                    });
                    let mut m = this.0.borrow_mut();
                    m.render = Some(render);
                    m.frame = None;
                    m.cancel_frames = true;
                    m.render_generation += 1;
                }
                Value::UserData(ud) if ud.is::<LuaFrame>() => {
                    let frame = ud.borrow::<LuaFrame>()?.0.clone();
                    let mut m = this.0.borrow_mut();
                    m.render = None;
                    m.frame = Some(FrameRequest { frame, on_done });
                    m.render_generation += 1;
                }
                other => {
                    let img = image_arg(other)?;
                    let mut m = this.0.borrow_mut();
                    m.render = None;
                    m.frame = None;
                    m.cancel_frames = true;
                    m.epoch += 1;
                    m.set_image(img.0, img.1);
                }
            }
            Ok(())
        });
        methods.add_method("image", |_, this, ()| {
            let m = this.0.borrow();
            Ok(m.image.clone().map(|i| LuaImage(i, m.image_output)))
        });
        methods.add_method("on_drag", |lua, this, f: Function| {
            this.0.borrow_mut().on_drag = Some(lua_callback(lua, f));
            Ok(())
        });
        methods.add_method("on_drag_end", |lua, this, f: Function| {
            this.0.borrow_mut().on_drag_end = Some(lua_callback(lua, f));
            Ok(())
        });
        methods.add_method("later", |lua, this, f: Function| {
            this.0.borrow_mut().later.push(lua_callback(lua, f));
            Ok(())
        });
        methods.add_method("colour_dialog", |lua, this, spec: Table| {
            let title: String = spec.get::<Option<String>>("title")?.unwrap_or_else(|| "Colour".into());
            let c: Option<Table> = spec.get("colour")?;
            let rgb = match c {
                Some(c) => [c.get(1)?, c.get(2)?, c.get(3)?],
                None => [1.0, 1.0, 1.0],
            };
            let f: Function = spec.get("on_change")?;
            let on_release = spec.get::<Option<Function>>("on_release")?.map(|f| lua_callback(lua, f));
            let kind = DialogKind::Colour {
                hsva: egui::ecolor::Hsva::from_rgb(rgb),
                reported: rgb,
                on_release,
                unsettled: false,
            };
            open_dialog(this, title, kind, lua_callback(lua, f));
            Ok(())
        });
        methods.add_method("slider_dialog", |lua, this, spec: Table| {
            let title: String = spec.get::<Option<String>>("title")?.unwrap_or_else(|| "Parameters".into());
            let mut sliders = Vec::new();
            for s in spec.get::<Table>("sliders")?.sequence_values::<Table>() {
                let s = s?;
                let label: String = s.get(1)?;
                let min: f64 = s.get(2)?;
                let max: f64 = s.get(3)?;
                if !(min.is_finite() && max.is_finite() && min < max) {
                    return Err(mlua::Error::runtime(format!(
                        "win:slider_dialog: slider `{label}` needs finite min < max, got {min} and {max}"
                    )));
                }
                let value = s.get::<Option<f64>>(4)?.unwrap_or(min).clamp(min, max);
                sliders.push(Slider { label, min, max, value, reported: value });
            }
            let f: Function = spec.get("on_change")?;
            open_dialog(this, title, DialogKind::Sliders(sliders), lua_callback(lua, f));
            Ok(())
        });
        methods.add_method("prompt", |lua, this, spec: Table| {
            let title: String = spec.get::<Option<String>>("title")?.unwrap_or_else(|| "grsh".into());
            let label: String = spec.get::<Option<String>>("label")?.unwrap_or_default();
            let text: String = spec.get::<Option<String>>("text")?.unwrap_or_default();
            let button: String = spec.get::<Option<String>>("button")?.unwrap_or_else(|| "OK".into());
            let f: Function = spec.get("on_ok")?;
            open_dialog(this, title, DialogKind::Prompt { label, text, button }, lua_callback(lua, f));
            Ok(())
        });
        methods.add_method("save", |lua, this, path: String| {
            let (img, output) = {
                let m = this.0.borrow();
                (m.image.clone(), m.image_output)
            };
            match img {
                Some(i) => i
                    .write(Path::new(&path), &grsh_gr::frame_write_options(lua, &output))
                    .map_err(|e| mlua::Error::runtime(format!("win:save: {e}"))),
                None => Err(mlua::Error::runtime("win:save: the window shows no image yet")),
            }
        });
        methods.add_method("quit", |_, this, ()| {
            this.0.borrow_mut().quit = true;
            Ok(())
        });
        methods.add_method("run", |_, this, ()| this.run().map_err(mlua::Error::runtime));
    }
}

/// Opens a dialog, replacing an existing one with the same title (so the menu item that opens it
/// can be chosen again after the dialog was closed).
fn open_dialog(win: &UiWindow, title: String, kind: DialogKind, on_change: Callback) {
    let mut m = win.0.borrow_mut();
    m.dialogs.retain(|d| d.title != title);
    m.dialogs.push(Dialog { title, kind, on_change, open: true });
}

/// Creates the `ui` table (and sets it as the global `ui`).
pub fn register(lua: &Lua) -> mlua::Result<Table> {
    let ui = lua.create_table()?;
    ui.set(
        "window",
        lua.create_function(|_, spec: Option<Table>| {
            let (mut title, mut width, mut height, mut fps) = ("grsh".to_string(), 800u32, 600u32, false);
            if let Some(s) = spec {
                title = s.get::<Option<String>>("title")?.unwrap_or(title);
                width = s.get::<Option<u32>>("width")?.unwrap_or(width);
                height = s.get::<Option<u32>>("height")?.unwrap_or(height);
                fps = s.get::<Option<bool>>("fps")?.unwrap_or(false);
            }
            let win = UiWindow::new(&title, width, height);
            win.0.borrow_mut().report_fps = fps;
            Ok(win)
        })?,
    )?;
    ui.set(
        "image",
        lua.create_function(|_, (w, h, f): (u32, u32, Function)| {
            let mut img = Image::try_new(w, h).map_err(mlua::Error::external)?;
            for y in 0..h {
                for x in 0..w {
                    let (r, g, b): (f32, f32, f32) = f.call((x, y))?;
                    let i = img.index(x, y);
                    img.colour[i] = glam::Vec3::new(r, g, b);
                }
            }
            Ok(LuaImage(Arc::new(img), grsh_engine::OutputSettings::LINEAR))
        })?,
    )?;
    ui.set("arcball", lua.create_function(|_, spec: Option<Table>| arcball::new_from_lua(spec))?)?;
    ui.set(
        "has_display",
        lua.create_function(|_, ()| Ok(std::env::var_os("DISPLAY").is_some_and(|v| !v.is_empty())))?,
    )?;
    lua.globals().set("ui", ui.clone())?;
    Ok(ui)
}
