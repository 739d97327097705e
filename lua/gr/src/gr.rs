//! The `gr` module: the CS488 A4 commands and one constructor per registered primitive
//! factory. Node methods are in `node.rs`, `gr.mesh` in `mesh.rs`, and what only hair
//! takes in `hair.rs`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::glam::Vec3;
use grsh_engine::primitives::{MeshPrimitive, SpherePrimitive};
use grsh_engine::{
    Camera, FlatScene, FrameSettings, Material, NodeId, NodeKind, ParamArg, ParamKind, ParamSet, ParamValue,
    PointLight, Primitive, PrimitiveFactory, Registry, Returns,
};
use mlua::{Lua, MultiValue, Table, UserData, Value};

use crate::args::{as_number, caller_location, describe, located, triple, Args};
use crate::era::Era;
use crate::field::{planes_constant, LuaField};
use crate::frame::{Frame, FrameMode, LuaFrame, View};
use crate::node::node_arg;
use crate::progress::TerminalProgress;
use crate::session::{RenderRecord, SessionOptions, State};

// Nodes live in `node.rs`; the rest of the crate names them through this module.
pub use crate::node::NodeRef;

/// A material value.
#[derive(Clone, Copy, Debug)]
pub struct LuaMaterial(pub Material);

/// A light value.
#[derive(Clone, Copy, Debug)]
pub struct LuaLight(pub PointLight);

impl UserData for LuaMaterial {}
impl UserData for LuaLight {}

pub(crate) fn state(lua: &Lua) -> mlua::Result<mlua::AppDataRefMut<'_, State>> {
    lua.app_data_mut::<State>().ok_or_else(|| mlua::Error::RuntimeError("grsh: session state is missing".into()))
}

/// The files this session's script has read so far (the script itself, the modules it
/// `require`d, its OBJ meshes): what every output it writes must not overwrite. Empty
/// for a Lua state without a session.
pub fn inputs(lua: &Lua) -> Vec<PathBuf> {
    lua.app_data_ref::<State>().map(|st| st.inputs.clone()).unwrap_or_default()
}

/// How `image:save` and windows write images when nothing says otherwise: linear, no
/// exposure, never over an input.
pub fn image_options(lua: &Lua) -> grsh_engine::image::WriteOptions {
    grsh_engine::image::WriteOptions { protect: inputs(lua), ..Default::default() }
}

/// How a frame planned as `plan` is written: its transfer and exposure, never over an
/// input.
pub fn frame_write_options(lua: &Lua, output: &grsh_engine::OutputSettings) -> grsh_engine::image::WriteOptions {
    grsh_engine::image::WriteOptions { transfer: output.transfer, exposure: output.exposure, protect: inputs(lua) }
}

/// Puts the `gr` module in the Lua state: the built-in functions, one constructor per
/// primitive factory that plugins registered, and errors with suggestions for the rest.
pub fn register(lua: &Lua) -> mlua::Result<()> {
    let gr = lua.create_table()?;
    add_scene_functions(lua, &gr)?;
    add_shading_functions(lua, &gr)?;
    add_render_functions(lua, &gr)?;
    crate::curves::register(lua, &gr)?;
    crate::animation::register(lua, &gr)?;
    add_plugin_primitives(lua, &gr)?;
    suggest_for_unknown_names(lua, &gr)?;
    lua.globals().set("gr", gr.clone())?;
    // `require('gr')` works too, as in scripts written for other shells.
    let loaded: Table = lua.globals().get::<Table>("package")?.get("loaded")?;
    loaded.set("gr", gr)?;
    record_required_files(lua)?;

    install_era_aliases(lua)
}

/// The names `gr` holds so far.
fn names_of(gr: &Table) -> Vec<String> {
    gr.pairs::<String, Value>().filter_map(|kv| kv.ok().map(|(k, _)| k)).collect()
}

/// The scene graph's nodes: `gr.node`, `gr.joint` and the built-in primitives.
fn add_scene_functions(lua: &Lua, gr: &Table) -> mlua::Result<()> {
    gr.set(
        "node",
        lua.create_function(|lua, a: MultiValue| {
            let a = Args::exact(lua, "gr.node", &["name"], a)?;
            new_node(lua, a.string(0)?, NodeKind::Transform)
        })?,
    )?;
    gr.set(
        "joint",
        lua.create_function(|lua, a: MultiValue| {
            let a = Args::exact(lua, "gr.joint", &["name", "x range {min, init, max}", "y range {min, init, max}"], a)?;
            let name = a.string(0)?;
            let x = a.triple(1)?.to_array();
            let y = a.triple(2)?.to_array();
            new_node(lua, name, NodeKind::Joint { x, y })
        })?,
    )?;
    gr.set(
        "sphere",
        lua.create_function(|lua, a: MultiValue| {
            let a = Args::exact(lua, "gr.sphere", &["name"], a)?;
            geometry_node(
                lua,
                a.string(0)?,
                shared_unit(&UNIT_SPHERE, || Arc::new(SpherePrimitive::new(Vec3::ZERO, 1.0))),
            )
        })?,
    )?;
    gr.set(
        "cube",
        lua.create_function(|lua, a: MultiValue| {
            let a = Args::exact(lua, "gr.cube", &["name"], a)?;
            geometry_node(
                lua,
                a.string(0)?,
                shared_unit(&UNIT_CUBE, || Arc::new(MeshPrimitive::cuboid(Vec3::ZERO, 1.0))),
            )
        })?,
    )?;
    gr.set(
        "nh_sphere",
        lua.create_function(|lua, a: MultiValue| {
            let a = Args::exact(lua, "gr.nh_sphere", &["name", "centre {x, y, z}", "radius"], a)?;
            let (name, c, r) = (a.string(0)?, a.triple(1)?, a.number(2)?);
            if r <= 0.0 {
                return Err(a.bad(2, "a positive number"));
            }
            geometry_node(lua, name, Arc::new(SpherePrimitive::new(c.as_vec3(), r as f32)))
        })?,
    )?;
    gr.set(
        "nh_box",
        lua.create_function(|lua, a: MultiValue| {
            let a = Args::exact(lua, "gr.nh_box", &["name", "corner {x, y, z}", "size"], a)?;
            let (name, c, r) = (a.string(0)?, a.triple(1)?, a.number(2)?);
            if r <= 0.0 {
                return Err(a.bad(2, "a positive number"));
            }
            geometry_node(lua, name, Arc::new(MeshPrimitive::cuboid(c.as_vec3(), r as f32)))
        })?,
    )?;
    gr.set("mesh", lua.create_function(crate::mesh::mesh)?)
}

/// Materials and lights: `gr.material`, `gr.hair_material`, `gr.light`.
fn add_shading_functions(lua: &Lua, gr: &Table) -> mlua::Result<()> {
    gr.set(
        "material",
        lua.create_function(|lua, a: MultiValue| {
            let a = Args::exact(lua, "gr.material", &["kd {r, g, b}", "ks {r, g, b}", "shininess"], a)?;
            let (kd, ks, p) = (a.triple(0)?, a.triple(1)?, a.number(2)?);
            if p < 0.0 {
                return Err(a.bad(2, "a number of at least 0"));
            }
            Ok(LuaMaterial(Material::phong(kd.as_vec3(), ks.as_vec3(), p as f32)))
        })?,
    )?;
    gr.set("hair_material", lua.create_function(crate::hair::hair_material)?)?;
    gr.set(
        "light",
        lua.create_function(|lua, a: MultiValue| {
            let a =
                Args::exact(lua, "gr.light", &["position {x, y, z}", "colour {r, g, b}", "falloff {c0, c1, c2}"], a)?;
            let (p, c, f) = (a.triple(0)?, a.triple(1)?, a.triple(2)?);
            if f.min_element() < 0.0 || f.max_element() <= 0.0 {
                return Err(a.bad(2, "three non-negative numbers, not all zero"));
            }
            Ok(LuaLight(PointLight { position: p, colour: c.as_vec3(), falloff: f.as_vec3().to_array() }))
        })?,
    )
}

/// Images and frames: `gr.render`, `gr.preview`, `gr.frame`.
fn add_render_functions(lua: &Lua, gr: &Table) -> mlua::Result<()> {
    gr.set("render", lua.create_function(|lua, a: MultiValue| render(lua, "gr.render", a, None))?)?;
    gr.set(
        "preview",
        lua.create_function(|lua, a: MultiValue| render_with(lua, "gr.preview", a, None, FrameMode::Preview))?,
    )?;
    gr.set("frame", lua.create_function(frame)?)
}

/// One constructor per primitive factory that plugins registered, refusing one that would
/// hide a built-in function (every name `gr` holds before plugins are asked).
fn add_plugin_primitives(lua: &Lua, gr: &Table) -> mlua::Result<()> {
    let builtins = names_of(gr);
    let factories: Vec<Arc<dyn PrimitiveFactory>> =
        state(lua)?.registry.primitive_factories().map(|(f, _)| f.clone()).collect();
    for f in factories {
        let name = f.type_name().to_string();
        if builtins.contains(&name) {
            return Err(mlua::Error::RuntimeError(format!(
                "a plugin registers a primitive named `{name}`, which would hide the built-in gr.{name}"
            )));
        }
        let func = lua.create_function(move |lua, a: MultiValue| plugin_primitive(lua, f.as_ref(), a))?;
        gr.set(name, func)?;
    }
    Ok(())
}

/// Unknown names are errors that suggest the nearest ones among all that `gr` holds.
fn suggest_for_unknown_names(lua: &Lua, gr: &Table) -> mlua::Result<()> {
    let names = names_of(gr);
    let meta = lua.create_table()?;
    meta.set(
        "__index",
        lua.create_function(move |lua, (_t, key): (Table, Value)| -> mlua::Result<Value> {
            let key = match key {
                Value::String(s) => s.to_string_lossy(),
                other => describe(&other),
            };
            Err(located(lua, format!("gr.{key} does not exist{}", suggest(&key, &names))))
        })?,
    )?;
    gr.set_metatable(Some(meta))
}

/// Wraps `require` so that the files it loads join the session's inputs (Lua 5.4's
/// `require` returns the file it loaded as its second value). In Lua, so that errors
/// and their positions stay `require`'s own.
fn record_required_files(lua: &Lua) -> mlua::Result<()> {
    let record = lua.create_function(|lua, file: String| {
        state(lua)?.inputs.push(PathBuf::from(file));
        Ok(())
    })?;
    lua.load(
        "local require, record = require, ...\n\
         _G.require = function(name)\n\
           local module, file = require(name)\n\
           if type(file) == 'string' and file ~= ':preload:' then record(file) end\n\
           return module, file\n\
         end",
    )
    .set_name("=[grsh require]")
    .call::<()>(record)
}

/// "; did you mean gr.x or gr.y?" for names close to `key`.
pub(crate) fn suggest(key: &str, names: &[String]) -> String {
    let mut scored: Vec<(f64, &String)> =
        names.iter().map(|n| (strsim::jaro_winkler(key, n), n)).filter(|(s, _)| *s > 0.7).collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let near: Vec<String> = scored.iter().take(3).map(|(_, n)| format!("gr.{n}")).collect();
    if near.is_empty() {
        let mut all: Vec<&String> = names.iter().collect();
        all.sort();
        format!("; the gr functions are: {}", all.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(", "))
    } else {
        format!("; did you mean {}?", near.join(" or "))
    }
}

/// Lua 5.1 names the old scripts use, made to work on Lua 5.4, each noting era evidence.
fn install_era_aliases(lua: &Lua) -> mlua::Result<()> {
    let globals = lua.globals();
    let table: Table = globals.get("table")?;
    let string: Table = globals.get("string")?;
    let unpack: mlua::Function = table.get("unpack")?;
    let gmatch: mlua::Function = string.get("gmatch")?;

    let u = unpack.clone();
    globals.set(
        "unpack",
        lua.create_function(move |lua, a: MultiValue| {
            note(lua, Era::Legacy, "a call of the global `unpack`")?;
            u.call::<MultiValue>(a)
        })?,
    )?;
    let u = unpack;
    table.set(
        "unpack",
        lua.create_function(move |lua, a: MultiValue| {
            note(lua, Era::Modern, "a call of `table.unpack`")?;
            u.call::<MultiValue>(a)
        })?,
    )?;
    string.set(
        "gfind",
        lua.create_function(move |lua, a: MultiValue| {
            note(lua, Era::Legacy, "a call of `string.gfind`")?;
            gmatch.call::<MultiValue>(a)
        })?,
    )?;
    Ok(())
}

pub(crate) fn note(lua: &Lua, era: Era, what: &str) -> mlua::Result<()> {
    let loc = caller_location(lua);
    state(lua)?.era.note(era, || format!("{what} at {loc}"));
    Ok(())
}

fn new_node(lua: &Lua, name: String, kind: NodeKind) -> mlua::Result<NodeRef> {
    Ok(NodeRef(state(lua)?.graph.add(name, kind)))
}

/// The unit sphere and the unit cube every `gr.sphere` and `gr.cube` node shares. The
/// flattened scene keys prototypes by primitive, so a scene of 100,000 spheres is one
/// Embree prototype and 100,000 instances instead of 100,000 prototypes (585 MB, and a
/// million of them ran Embree out of memory).
static UNIT_SPHERE: std::sync::OnceLock<Arc<dyn Primitive>> = std::sync::OnceLock::new();
static UNIT_CUBE: std::sync::OnceLock<Arc<dyn Primitive>> = std::sync::OnceLock::new();

fn shared_unit(cell: &std::sync::OnceLock<Arc<dyn Primitive>>, make: fn() -> Arc<dyn Primitive>) -> Arc<dyn Primitive> {
    cell.get_or_init(make).clone()
}

pub(crate) fn geometry_node(lua: &Lua, name: String, primitive: Arc<dyn Primitive>) -> mlua::Result<NodeRef> {
    new_node(lua, name, NodeKind::Geometry { primitive, material: None })
}

/// `gr.<plugin type>(name, {key = value, ...})`.
fn plugin_primitive(lua: &Lua, f: &dyn PrimitiveFactory, a: MultiValue) -> mlua::Result<NodeRef> {
    let fname = format!("gr.{}", f.type_name());
    let a = Args::between(lua, &fname, &["name", "parameters {key = value, ...}"], 1, a)?;
    let name = a.string(0)?;
    let mut given = Vec::new();
    match a.value(1) {
        Value::Nil => {}
        Value::Table(t) => {
            for pair in t.pairs::<Value, Value>() {
                let (k, v) = pair?;
                let Value::String(k) = k else {
                    return Err(a.bad(1, &format!("a table with string keys (found key {})", describe(&k))));
                };
                let key = k.to_string_lossy();
                let kind = f.params().iter().find(|s| s.name == key).map(|s| s.kind);
                let value = match kind {
                    // Unknown keys go through as-is so that the check lists the valid ones.
                    None => ParamArg::Value(ParamValue::Bool(false)),
                    Some(kind) => param_arg(lua, kind, &v).map_err(|what| {
                        located(lua, format!("{fname}: parameter `{key}` must be {what}, got {}", describe(&v)))
                    })?,
                };
                given.push((key, value));
            }
        }
        _ => return Err(a.bad(1, "a table of parameters")),
    }
    let params = ParamSet::check(f.params(), given).map_err(|e| located(lua, format!("{fname}: {e}")))?;
    let registry = state(lua)?.registry.clone();
    let ctx = grsh_engine::PrimitiveContext { registry: &registry };
    let prim = f.create(&params, &ctx).map_err(|e| located(lua, format!("{fname}: {e}")))?;
    geometry_node(lua, name, prim)
}

/// Converts one parameter-table entry: field parameters take a Lua function, the name of
/// a global function (as the seed passed Tcl procedure names), or a constant.
pub(crate) fn param_arg(lua: &Lua, kind: ParamKind, v: &Value) -> Result<ParamArg, String> {
    if kind == ParamKind::Modifiers {
        return crate::hair::modifier_list(lua, v).map(ParamArg::Modifiers);
    }
    let ParamKind::Field(returns) = kind else { return param_value(kind, v).map(ParamArg::Value) };
    let function = |f: mlua::Function, label| ParamArg::Function(std::rc::Rc::new(LuaField::new(lua, f, label)));
    match (returns, v) {
        (_, Value::Function(f)) => Ok(function(f.clone(), None)),
        (_, Value::String(s)) => {
            let name = s.to_string_lossy();
            match lua.globals().get::<Value>(name.as_str()).unwrap_or(Value::Nil) {
                Value::Function(f) => Ok(function(f, Some(name))),
                other => Err(format!("{kind} (`{name}` names no global function: it is {})", describe(&other))),
            }
        }
        (Returns::Number, _) => {
            param_value(ParamKind::Number, v).map(ParamArg::Value).map_err(|w| match as_number(v) {
                Some(_) => format!("{kind} ({w})"),
                None => kind.to_string(),
            })
        }
        (Returns::Vector, _) => triple(v).map(|t| ParamArg::Value(ParamValue::Vector(t))).map_err(|w| match v {
            Value::Table(_) => format!("{kind} ({w})"),
            _ => kind.to_string(),
        }),
        (Returns::Planes, _) => {
            planes_constant(v).map(|p| ParamArg::Value(ParamValue::Planes(p))).map_err(|w| format!("{kind} ({w})"))
        }
    }
}

fn param_value(kind: ParamKind, v: &Value) -> Result<ParamValue, String> {
    match (kind, v) {
        (ParamKind::Number, _) => match as_number(v) {
            Some(x) => crate::args::representable(x).map(ParamValue::Number),
            None => Err(kind.to_string()),
        },
        (ParamKind::Count, _) => match as_number(v) {
            Some(x) if x >= 1.0 && x.fract() == 0.0 => Ok(ParamValue::Count(x as u64)),
            _ => Err(kind.to_string()),
        },
        (ParamKind::Bool, Value::Boolean(b)) => Ok(ParamValue::Bool(*b)),
        (ParamKind::Text, Value::String(s)) => Ok(ParamValue::Text(s.to_string_lossy())),
        (ParamKind::Vector, _) => triple(v).map(ParamValue::Vector),
        (ParamKind::Field(_), _) => Err(kind.to_string()),
        _ => Err(kind.to_string()),
    }
}

/// `gr.render(root, file, w, h, eye, view, up, fov, ambient, lights)`; `node:render`
/// passes its node as `root`.
pub(crate) fn render(lua: &Lua, fname: &str, a: MultiValue, root: Option<NodeId>) -> mlua::Result<()> {
    render_with(lua, fname, a, root, FrameMode::RayTrace)
}

/// How the camera and light arguments of `gr.render`, `gr.preview` and `gr.frame` are named
/// in messages, in order.
const VIEW_NAMES: [&str; 6] =
    ["eye {x, y, z}", "view {x, y, z}", "up {x, y, z}", "fov (degrees)", "ambient {r, g, b}", "lights {light, ...}"];

/// The camera and lights of `gr.render`'s arguments from index `o` on:
/// eye, view, up, fov, ambient, lights.
fn view_args(lua: &Lua, fname: &str, a: &Args<'_>, o: usize) -> mlua::Result<(Camera, Vec3, Vec<PointLight>)> {
    let camera =
        Camera { eye: a.triple(o)?, view: a.triple(o + 1)?, up: a.triple(o + 2)?, fov_y_degrees: a.number(o + 3)? };
    camera.validate().map_err(|m| located(lua, format!("{fname}: {m}")))?;
    let ambient = a.triple(o + 4)?.as_vec3();
    let Value::Table(lt) = a.value(o + 5) else { return Err(a.bad(o + 5, "a table of lights")) };
    let mut lights = Vec::new();
    for i in 1..=lt.raw_len() {
        match lt.raw_get::<Value>(i)? {
            Value::UserData(u) if u.is::<LuaLight>() => lights.push(u.borrow::<LuaLight>()?.0),
            other => return Err(a.bad(o + 5, &format!("a table of lights (entry {i} is {})", describe(&other)))),
        }
    }
    Ok((camera, ambient, lights))
}

/// The scene below `root`, flattened in the session's era, with what rendering needs.
fn snapshot(lua: &Lua, fname: &str, root: NodeId) -> mlua::Result<(FlatScene, Arc<Registry>, SessionOptions)> {
    let loc = caller_location(lua);
    let mut st = state(lua)?;
    let (era, warning) = st.era.decide();
    if let Some(w) = warning {
        eprintln!("grsh: warning: {loc}: {w}");
    }
    let flat = st.graph.flatten(root, era.order()).map_err(|e| located(lua, format!("{fname}: {e}")))?;
    Ok((flat, st.registry.clone(), st.options.clone()))
}

/// A trailing options table (`gr.render`'s, `gr.preview`'s and `gr.frame`'s): every key
/// but `mode` is a frame setting — `renderer`, the stage keys, the frame's own keys and
/// each chosen stage's parameters, checked when the frame is planned.
fn options_arg(a: &Args<'_>, i: usize) -> mlua::Result<(FrameSettings, Option<FrameMode>)> {
    let mut settings = FrameSettings::new();
    let mut mode = None;
    match a.value(i) {
        Value::Nil => {}
        Value::Table(t) => {
            for pair in t.pairs::<Value, Value>() {
                let (k, v) = pair?;
                let key = match &k {
                    Value::String(s) => s.to_string_lossy(),
                    other => return Err(a.bad(i, &format!("a table with string keys (found key {})", describe(other)))),
                };
                if key == "mode" {
                    let Value::String(m) = &v else {
                        return Err(a.bad(i, &format!("mode 'preview', 'hair' or 'raytrace' (got {})", describe(&v))));
                    };
                    mode = Some(FrameMode::parse(&m.to_string_lossy()).ok_or_else(|| {
                        a.bad(i, &format!("mode 'preview', 'hair' or 'raytrace' (got '{}')", m.to_string_lossy()))
                    })?);
                    continue;
                }
                let value = match &v {
                    Value::Boolean(b) => ParamValue::Bool(*b),
                    Value::String(s) => ParamValue::Text(s.to_string_lossy()),
                    Value::Table(_) => {
                        ParamValue::Vector(triple(&v).map_err(|w| a.bad(i, &format!("options whose `{key}` is {w}")))?)
                    }
                    other => match as_number(other) {
                        Some(x) => ParamValue::Number(x),
                        None => {
                            return Err(a.bad(
                                i,
                                &format!(
                                    "options of numbers, booleans, strings or {{x, y, z}}; `{key}` is {}",
                                    describe(other)
                                ),
                            ))
                        }
                    },
                };
                settings.set(&key, value);
            }
        }
        other => return Err(a.bad(i, &format!("an options table (got {})", describe(other)))),
    }
    Ok((settings, mode))
}

/// `gr.render` (ray traced) or `gr.preview` (rasterised), to an image file (the format by
/// its extension).
pub(crate) fn render_with(
    lua: &Lua,
    fname: &str,
    a: MultiValue,
    root: Option<NodeId>,
    mode: FrameMode,
) -> mlua::Result<()> {
    let names: Vec<&str> = ["root node", "file name", "width", "height"]
        .into_iter()
        .chain(VIEW_NAMES)
        .chain(["options {renderer = ..., ...}"])
        .collect();
    let names = if root.is_some() { &names[1..] } else { &names[..] };
    let a = Args::between(lua, fname, names, names.len() - 1, a)?;
    let o = usize::from(root.is_none());
    let root = match root {
        Some(r) => r,
        None => node_arg(&a, 0)?,
    };
    let file = crate::animation::output_name(lua, fname, &a.string(o)?)?;
    let (mut width, mut height) = (a.count(o + 1)?, a.count(o + 2)?);
    let (camera, ambient, lights) = view_args(lua, fname, &a, o + 3)?;
    let (settings, asked_mode) = options_arg(&a, o + 9)?;
    if asked_mode.is_some() {
        return Err(a.bad(o + 9, "options without `mode` (that key is gr.frame's)"));
    }

    let started = Instant::now();
    let (flat, registry, options) = snapshot(lua, fname, root)?;
    if let Some((w, h)) = options.size_override {
        (width, height) = (w, h);
    }
    let fail = |e: grsh_engine::EngineError| located(lua, format!("{fname}: {e}"));
    let plan = crate::frame::plan(&registry, mode, &settings, &options).map_err(fail)?;
    let progress = TerminalProgress::new(options.quiet, file.clone());
    let view = View { camera, ambient, lights: &lights };
    // With --tile, only this run's tile of the image, written to a tile file.
    let window = crate::animation::window(lua, width, height).map_err(fail)?;
    let out = crate::frame::render_flat_window(&plan, &flat, &view, width, height, window, &progress).map_err(fail)?;
    let write_start = Instant::now();
    let written =
        crate::animation::write_output(lua, Path::new(&file), &out.image, &plan, &out.output, width, height, window)
            .map_err(fail)?;
    let (path, file) = (written.as_path(), written.display().to_string());
    let mut stages = out.stages;
    stages.push(("write", write_start.elapsed().as_secs_f64()));
    let seconds = started.elapsed().as_secs_f64();
    let samples = plan.options.samples_per_pixel;
    if !options.quiet {
        eprintln!(
            "grsh: wrote {file} ({width}x{height}, {samples} sample{} per pixel, {} instance{}) in {seconds:.2} s",
            if samples == 1 { "" } else { "s" },
            flat.instances.len(),
            if flat.instances.len() == 1 { "" } else { "s" },
        );
    }
    if options.verbose {
        let list: Vec<String> = stages.iter().map(|(n, s)| format!("{n} {:.1} ms", s * 1e3)).collect();
        eprintln!("grsh: {file}: {}: {}", plan.describe(), list.join(", "));
    }
    let stats = out.stats;
    state(lua)?.renders.push(RenderRecord { file: path.to_path_buf(), width, height, stats, seconds, stages });
    Ok(())
}

/// `gr.frame(root, eye, view, up, fov, ambient, lights [, {mode = 'preview'|'hair'|'raytrace',
/// density = 0.125}])`: a snapshot of the scene below `root` to render later, at any size
/// (`frame:render(w, h)`, or a window's `win:show(frame)` on its render thread).
fn frame(lua: &Lua, a: MultiValue) -> mlua::Result<LuaFrame> {
    const FNAME: &str = "gr.frame";
    let names: Vec<&str> =
        std::iter::once("root node").chain(VIEW_NAMES).chain(["options {mode = ..., density = ..., ...}"]).collect();
    let a = Args::between(lua, FNAME, &names, 7, a)?;
    let root = node_arg(&a, 0)?;
    let (camera, ambient, lights) = view_args(lua, FNAME, &a, 1)?;
    let (mut settings, mode) = options_arg(&a, 7)?;
    let mode = mode.unwrap_or(FrameMode::RayTrace);
    if mode == FrameMode::Preview && settings.get("density").is_none() {
        settings.set("density", ParamValue::Number(f64::from(DEFAULT_PREVIEW_DENSITY)));
    }
    let (flat, registry, options) = snapshot(lua, FNAME, root)?;
    let plan =
        crate::frame::plan(&registry, mode, &settings, &options).map_err(|e| located(lua, format!("{FNAME}: {e}")))?;
    Ok(LuaFrame(Arc::new(Frame { plan, flat, camera, ambient, lights, quiet: options.quiet, mode })))
}

/// What fraction of the strands interaction frames draw unless a frame says otherwise:
/// an eighth of the standard groom (~86k segments) keeps an llvmpipe frame near 30 ms.
pub const DEFAULT_PREVIEW_DENSITY: f32 = 0.125;
