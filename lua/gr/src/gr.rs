//! The `gr` module: the CS488 A4 commands, node methods, and one constructor per
//! registered primitive factory.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::glam::{DVec3, Vec3};
use grsh_engine::primitives::{MeshPrimitive, SpherePrimitive};
use grsh_engine::scene::Axis;
use grsh_engine::{
    Camera, CurveSet, FlatScene, FrameSettings, Geometry, Material, ModifierUse, NodeId, NodeKind, ParamArg, ParamKind,
    ParamSet, ParamValue, PointLight, Primitive, PrimitiveFactory, Registry, Returns, TransformOp,
};
use mlua::{Lua, MetaMethod, MultiValue, Table, UserData, UserDataMethods, Value};

use crate::args::{as_number, caller_location, describe, located, triple, Args};
use crate::era::Era;
use crate::field::{planes_constant, LuaField};
use crate::frame::{render_flat, Frame, FrameMode, LuaFrame, View};
use crate::progress::TerminalProgress;
use crate::session::{RenderRecord, SessionOptions, State};

/// A node of the session's scene graph, as Lua sees it.
#[derive(Clone, Copy, Debug)]
pub struct NodeRef(pub NodeId);

/// A material value.
#[derive(Clone, Copy, Debug)]
pub struct LuaMaterial(pub Material);

/// A light value.
#[derive(Clone, Copy, Debug)]
pub struct LuaLight(pub PointLight);

impl UserData for LuaMaterial {}
impl UserData for LuaLight {}

fn state(lua: &Lua) -> mlua::Result<mlua::AppDataRefMut<'_, State>> {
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

/// The names `gr` provides, for "did you mean" suggestions.
const BUILTINS: &[&str] = &[
    "node",
    "joint",
    "sphere",
    "cube",
    "nh_sphere",
    "nh_box",
    "mesh",
    "material",
    "hair_material",
    "light",
    "render",
    "preview",
    "frame",
    "curves",
];

pub fn register(lua: &Lua) -> mlua::Result<()> {
    let gr = lua.create_table()?;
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
            geometry_node(lua, a.string(0)?, Arc::new(SpherePrimitive::new(Vec3::ZERO, 1.0)))
        })?,
    )?;
    gr.set(
        "cube",
        lua.create_function(|lua, a: MultiValue| {
            let a = Args::exact(lua, "gr.cube", &["name"], a)?;
            geometry_node(lua, a.string(0)?, Arc::new(MeshPrimitive::cuboid(Vec3::ZERO, 1.0)))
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
    gr.set("mesh", lua.create_function(mesh)?)?;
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
    gr.set("hair_material", lua.create_function(hair_material)?)?;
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
    )?;
    gr.set("render", lua.create_function(|lua, a: MultiValue| render(lua, "gr.render", a, None))?)?;
    gr.set(
        "preview",
        lua.create_function(|lua, a: MultiValue| render_with(lua, "gr.preview", a, None, FrameMode::Preview))?,
    )?;
    gr.set("frame", lua.create_function(frame)?)?;
    crate::curves::register(lua, &gr)?;

    // One constructor per primitive factory that plugins registered.
    let factories: Vec<Arc<dyn PrimitiveFactory>> =
        state(lua)?.registry.primitive_factories().map(|(f, _)| f.clone()).collect();
    for f in factories {
        let name = f.type_name().to_string();
        if BUILTINS.contains(&name.as_str()) {
            return Err(mlua::Error::RuntimeError(format!(
                "a plugin registers a primitive named `{name}`, which would hide the built-in gr.{name}"
            )));
        }
        let func = lua.create_function(move |lua, a: MultiValue| plugin_primitive(lua, f.as_ref(), a))?;
        gr.set(name, func)?;
    }

    // Unknown names are errors that suggest the nearest ones.
    let names: Vec<String> = gr.pairs::<String, Value>().filter_map(|kv| kv.ok().map(|(k, _)| k)).collect();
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
    gr.set_metatable(Some(meta))?;
    lua.globals().set("gr", gr.clone())?;
    // `require('gr')` works too, as in scripts written for other shells.
    let loaded: Table = lua.globals().get::<Table>("package")?.get("loaded")?;
    loaded.set("gr", gr)?;
    record_required_files(lua)?;

    install_era_aliases(lua)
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
fn suggest(key: &str, names: &[String]) -> String {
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

fn note(lua: &Lua, era: Era, what: &str) -> mlua::Result<()> {
    let loc = caller_location(lua);
    state(lua)?.era.note(era, || format!("{what} at {loc}"));
    Ok(())
}

/// `gr.hair_material{eumelanin = 1.3, pheomelanin = 0.2, roughness = 0.3,
/// azimuthal_roughness = 0.3, tilt = 2, ior = 1.55}` (Mitsuba 3's names and defaults), or
/// with `colour = {r, g, b}` in place of the melanins, or `colour = 'strand'` for each
/// strand's own colour: a fibre for the physically based renderer, set with
/// `node:set_material` on hair and curve nodes.
fn hair_material(lua: &Lua, a: MultiValue) -> mlua::Result<LuaMaterial> {
    use grsh_engine::{HairMaterial, Pigment};
    let a = Args::between(lua, "gr.hair_material", &["parameters {eumelanin = ..., roughness = ..., ...}"], 0, a)?;
    let mut m = HairMaterial::default();
    let (mut eu, mut pheo, mut colour) = (None, None, None);
    match a.value(0) {
        Value::Nil => {}
        Value::Table(t) => {
            for pair in t.pairs::<Value, Value>() {
                let (k, v) = pair?;
                let key = match &k {
                    Value::String(s) => s.to_string_lossy(),
                    other => return Err(a.bad(0, &format!("a table with string keys (found key {})", describe(other)))),
                };
                let number = |lo: f64, hi: f64| -> mlua::Result<f32> {
                    match as_number(&v) {
                        Some(x) if x.is_finite() && x >= lo && x <= hi => Ok(x as f32),
                        _ => Err(a.bad(0, &format!("`{key}` a number from {lo} to {hi} (got {})", describe(&v)))),
                    }
                };
                match key.as_str() {
                    "eumelanin" => eu = Some(number(0.0, 1e4)?),
                    "pheomelanin" => pheo = Some(number(0.0, 1e4)?),
                    "roughness" => m.roughness = number(0.0, 1.0)?,
                    "azimuthal_roughness" => m.azimuthal_roughness = number(0.0, 1.0)?,
                    "tilt" => m.tilt = number(-45.0, 45.0)?,
                    "ior" => m.ior = number(1.0001, 10.0)?,
                    "colour" | "color" => {
                        colour = Some(match &v {
                            Value::String(s) if s.to_string_lossy() == "strand" => None,
                            _ => {
                                let c = triple(&v).map_err(|w| a.bad(0, &format!("`colour` {w} or 'strand'")))?;
                                if c.min_element() < 0.0 || c.max_element() > 1.0 {
                                    return Err(a.bad(0, "`colour` three numbers in [0, 1]"));
                                }
                                Some(c.as_vec3())
                            }
                        })
                    }
                    other => {
                        return Err(located(
                            lua,
                            format!(
                                "gr.hair_material: unknown parameter `{other}`; valid parameters are: eumelanin, pheomelanin, colour, roughness, azimuthal_roughness, tilt, ior"
                            ),
                        ))
                    }
                }
            }
        }
        other => return Err(a.bad(0, &format!("a table of parameters (got {})", describe(other)))),
    }
    m.pigment = match (colour, eu.is_some() || pheo.is_some()) {
        (Some(_), true) => {
            return Err(located(
                lua,
                "gr.hair_material: give either `colour` or the melanins (eumelanin, pheomelanin), not both",
            ))
        }
        (Some(Some(c)), false) => Pigment::Colour(c),
        (Some(None), false) => Pigment::StrandColour,
        (None, _) => Pigment::Melanin { eumelanin: eu.unwrap_or(1.3), pheomelanin: pheo.unwrap_or(0.2) },
    };
    let kd = m.display_colour(Vec3::splat(0.5));
    Ok(LuaMaterial(Material { kd, ks: Vec3::splat(0.3), shininess: 30.0, hair: Some(m) }))
}

fn new_node(lua: &Lua, name: String, kind: NodeKind) -> mlua::Result<NodeRef> {
    Ok(NodeRef(state(lua)?.graph.add(name, kind)))
}

fn geometry_node(lua: &Lua, name: String, primitive: Arc<dyn Primitive>) -> mlua::Result<NodeRef> {
    new_node(lua, name, NodeKind::Geometry { primitive, material: None })
}

/// `gr.mesh` in its three forms: `(name, 'file.obj')` (2016+), `(name, verts, faces)`
/// (pre-2016, 0-based convex polygons) and `(meshId, name)` (2016+ A3: `meshId.obj`,
/// looked up like OBJ files, for any meshId; the unit cube and sphere for 'cube' and
/// 'sphere' when no such file exists).
fn mesh(lua: &Lua, a: MultiValue) -> mlua::Result<NodeRef> {
    let n = a.len();
    if n == 3 {
        let a = Args::exact(lua, "gr.mesh", &["name", "vertices {{x, y, z}, ...}", "faces {{i, j, k, ...}, ...}"], a)?;
        let name = a.string(0)?;
        let prim = inline_mesh(&a)?;
        note(lua, Era::Legacy, "an inline-table gr.mesh")?;
        return geometry_node(lua, name, Arc::new(prim));
    }
    let a = Args::exact(lua, "gr.mesh", &["name", "OBJ file name"], a)?;
    let first = a.string(0)?;
    let second = a.string(1)?;
    if !second.to_ascii_lowercase().ends_with(".obj") {
        if let Some(node) = a3_mesh(lua, &first, &second)? {
            return Ok(node);
        }
    }
    note(lua, Era::Modern, "gr.mesh of an OBJ file")?;
    let path = resolve_obj(lua, &second)?;
    load_mesh(lua, first, path)
}

/// The A3 form `gr.mesh(meshId, name)`: `meshId.obj` where OBJ files are found, else the
/// built-in unit cube or sphere. `None` when it is neither and `name` is an OBJ file (an
/// A4 call whose file lacks the `.obj` extension).
fn a3_mesh(lua: &Lua, id: &str, name: &str) -> mlua::Result<Option<NodeRef>> {
    let file = format!("{id}.obj");
    let found = crate::curves::resolve_input(lua, "gr.mesh", "OBJ file", &file).ok();
    let builtin: Option<Arc<dyn Primitive>> = match id {
        "cube" => Some(Arc::new(MeshPrimitive::cuboid(Vec3::splat(-0.5), 1.0))),
        "sphere" => Some(Arc::new(SpherePrimitive::new(Vec3::ZERO, 1.0))),
        _ => None,
    };
    if found.is_none() && builtin.is_none() && resolve_obj(lua, name).is_ok() {
        return Ok(None);
    }
    note(lua, Era::Modern, "the A3 form gr.mesh(meshId, name)")?;
    match (found, builtin) {
        (Some(path), _) => load_mesh(lua, name.to_string(), path).map(Some),
        (None, Some(prim)) => geometry_node(lua, name.to_string(), prim).map(Some),
        (None, None) => {
            let dir = state(lua)?.script_dir.clone();
            Err(located(
                lua,
                format!(
                    "gr.mesh: the A3 mesh '{id}' needs {file} (looked in the working directory and in {}); \
                     without a file only 'cube' and 'sphere' are built in",
                    dir.display()
                ),
            ))
        }
    }
}

fn load_mesh(lua: &Lua, name: String, path: PathBuf) -> mlua::Result<NodeRef> {
    state(lua)?.inputs.push(path.clone());
    let loaded = grsh_engine::obj::load_obj(&path).map_err(|e| located(lua, format!("gr.mesh: {e}")))?;
    geometry_node(lua, name, Arc::new(MeshPrimitive::new(loaded)))
}

fn inline_mesh(a: &Args<'_>) -> mlua::Result<MeshPrimitive> {
    let Value::Table(verts) = a.value(1) else { return Err(a.bad(1, "a table of vertices {{x, y, z}, ...}")) };
    let Value::Table(faces) = a.value(2) else { return Err(a.bad(2, "a table of faces {{i, j, k, ...}, ...}")) };
    let mut positions = Vec::with_capacity(verts.raw_len());
    for i in 1..=verts.raw_len() {
        let v: Value = verts.raw_get(i)?;
        let p = triple(&v).map_err(|w| a.bad(1, &format!("a table of vertices; vertex {i} must be {w}")))?;
        positions.push(p.as_vec3());
    }
    let nv = positions.len();
    let mut polys = Vec::with_capacity(faces.raw_len());
    for f in 1..=faces.raw_len() {
        let Value::Table(face) = faces.raw_get::<Value>(f)? else {
            return Err(a.bad(2, &format!("a table of faces; face {f} must be a table of vertex indices")));
        };
        let mut idx = Vec::with_capacity(face.raw_len());
        for k in 1..=face.raw_len() {
            let v: Value = face.raw_get(k)?;
            match as_number(&v) {
                Some(x) if x.fract() == 0.0 && x >= 0.0 && (x as usize) < nv => idx.push(x as u32),
                _ => {
                    return Err(a.bad(
                        2,
                        &format!(
                            "a table of faces with 0-based vertex indices below {nv}; face {f} entry {k} is {}",
                            describe(&v)
                        ),
                    ))
                }
            }
        }
        polys.push(idx);
    }
    MeshPrimitive::from_polygons(positions, &polys).map_err(|m| a.bad(2, &format!("valid faces ({m})")))
}

/// OBJ paths are relative to the working directory first, then to the script's folder.
fn resolve_obj(lua: &Lua, name: &str) -> mlua::Result<PathBuf> {
    crate::curves::resolve_input(lua, "gr.mesh", "OBJ file", name)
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
fn param_arg(lua: &Lua, kind: ParamKind, v: &Value) -> Result<ParamArg, String> {
    if kind == ParamKind::Modifiers {
        return modifier_list(lua, v).map(ParamArg::Modifiers);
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

/// `{{'name', {key = value, ...}}, ...}`: each modifier found in the registry and its
/// table checked against its parameters. Messages name the entry, the modifier and the key.
fn modifier_list(lua: &Lua, v: &Value) -> Result<Vec<ModifierUse>, String> {
    const WHAT: &str = "a list of modifiers {{'name', {key = value, ...}}, ...}";
    let Value::Table(list) = v else { return Err(WHAT.into()) };
    let mut out = Vec::with_capacity(list.raw_len());
    for i in 1..=list.raw_len() {
        let entry: Value = list.raw_get(i).unwrap_or(Value::Nil);
        let Value::Table(entry) = entry else {
            return Err(format!("{WHAT} (entry {i} is {}, not a table {{'name', {{...}}}})", describe(&entry)));
        };
        let name: Value = entry.raw_get(1).unwrap_or(Value::Nil);
        let Value::String(name) = name else {
            return Err(format!("{WHAT} (entry {i} starts with {}, not a modifier name)", describe(&name)));
        };
        let params: Value = entry.raw_get(2).unwrap_or(Value::Nil);
        out.push(modifier_use(lua, &name.to_string_lossy(), &params).map_err(|e| format!("{WHAT}; entry {i}: {e}"))?);
    }
    Ok(out)
}

/// One modifier by name with its parameter table (nil for the defaults), checked.
fn modifier_use(lua: &Lua, name: &str, params: &Value) -> Result<ModifierUse, String> {
    let registry = state(lua).map_err(|e| e.to_string())?.registry.clone();
    let modifier = registry.modifier(name).map_err(|e| e.to_string())?;
    let mut given = Vec::new();
    match params {
        Value::Nil => {}
        Value::Table(t) => {
            for pair in t.pairs::<Value, Value>() {
                let (k, v) = pair.map_err(|e| e.to_string())?;
                let Value::String(k) = k else {
                    return Err(format!("modifier `{name}`: parameters need string keys (found key {})", describe(&k)));
                };
                let key = k.to_string_lossy();
                let kind = modifier.params().iter().find(|s| s.name == key).map(|s| s.kind);
                let value = match kind {
                    None => ParamArg::Value(ParamValue::Bool(false)),
                    Some(ParamKind::Modifiers) => {
                        return Err(format!("modifier `{name}`: `{key}` cannot nest modifiers"))
                    }
                    Some(kind) => param_arg(lua, kind, &v).map_err(|what| {
                        format!("modifier `{name}`: parameter `{key}` must be {what}, got {}", describe(&v))
                    })?,
                };
                given.push((key, value));
            }
        }
        other => return Err(format!("modifier `{name}`: parameters must be a table, got {}", describe(other))),
    }
    ModifierUse::check(modifier, given).map_err(|e| match e {
        grsh_engine::EngineError::Param(m) => m,
        other => other.to_string(),
    })
}

/// `node:modify(name [, {key = value, ...}])`: the hair node's strands changed by one
/// modifier, in place of the old ones (no regrowth).
fn modify(lua: &Lua, id: NodeId, a: MultiValue) -> mlua::Result<()> {
    let a = Args::between(lua, "node:modify", &["modifier name", "parameters {key = value, ...}"], 1, a)?;
    let name = a.string(0)?;
    let fail = |m: String| located(lua, format!("node:modify: {m}"));
    let modifier = modifier_use(lua, &name, a.value(1)).map_err(fail)?;
    let (node_name, primitive) = {
        let st = state(lua)?;
        let node = st.graph.node(id);
        let NodeKind::Geometry { primitive, .. } = &node.kind else {
            return Err(fail(format!("`{}` is not a geometry node", node.name)));
        };
        (node.name.clone(), primitive.clone())
    };
    let new = match primitive.modify(std::slice::from_ref(&modifier)) {
        None => {
            return Err(fail(format!(
                "`{node_name}` is a {}, which has no strands to modify (hair nodes do)",
                primitive.type_name()
            )))
        }
        Some(r) => r.map_err(|e| fail(e.to_string()))?,
    };
    if let NodeKind::Geometry { primitive, .. } = &mut state(lua)?.graph.node_mut(id).kind {
        *primitive = new;
    }
    Ok(())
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

fn node_arg(a: &Args<'_>, i: usize) -> mlua::Result<NodeId> {
    match a.value(i) {
        Value::UserData(u) => u.borrow::<NodeRef>().map(|n| n.0).map_err(|_| a.bad(i, "a node")),
        _ => Err(a.bad(i, "a node")),
    }
}

/// `gr.render(root, file, w, h, eye, view, up, fov, ambient, lights)`; `node:render`
/// passes its node as `root`.
fn render(lua: &Lua, fname: &str, a: MultiValue, root: Option<NodeId>) -> mlua::Result<()> {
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
fn render_with(lua: &Lua, fname: &str, a: MultiValue, root: Option<NodeId>, mode: FrameMode) -> mlua::Result<()> {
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
    let file = a.string(o)?;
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
    let out = render_flat(&plan, &flat, &view, width, height, &progress).map_err(fail)?;
    let path = Path::new(&file);
    let write_start = Instant::now();
    out.image.write(path, &frame_write_options(lua, &plan.output)).map_err(fail)?;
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

/// A curve primitive with every strand's colour replaced (`node:set_colour`), keeping the
/// strands themselves and the original's statistics.
/// It copies what it keeps of the original, so recolouring again drops the last copy.
struct Recoloured {
    type_name: String,
    statistics: Vec<(&'static str, f64)>,
    curves: Arc<CurveSet>,
}

impl Primitive for Recoloured {
    fn type_name(&self) -> &str {
        &self.type_name
    }
    fn geometry(&self) -> grsh_engine::Result<Geometry> {
        Ok(Geometry::Curves(self.curves.clone()))
    }
    fn statistics(&self) -> Vec<(&'static str, f64)> {
        self.statistics.clone()
    }
}

/// `node:set_colour({r, g, b} [, alpha])` on a hair (curves) node.
fn set_colour(lua: &Lua, id: NodeId, a: MultiValue) -> mlua::Result<()> {
    let a = Args::between(lua, "node:set_colour", &["colour {r, g, b}", "alpha"], 1, a)?;
    let c = a.triple(0)?;
    if c.min_element() < 0.0 {
        return Err(a.bad(0, "three non-negative numbers"));
    }
    let alpha = match a.value(1) {
        Value::Nil => None,
        _ => {
            let v = a.number(1)?;
            if !(0.0..=1.0).contains(&v) {
                return Err(a.bad(1, "a number in [0, 1]"));
            }
            Some(v as f32)
        }
    };
    let mut st = state(lua)?;
    let node = st.graph.node(id);
    let name = node.name.clone();
    let NodeKind::Geometry { primitive, .. } = &node.kind else {
        return Err(located(lua, format!("node:set_colour: `{name}` is not a geometry node")));
    };
    let inner = primitive.clone();
    let Geometry::Curves(curves) = inner.geometry().map_err(|e| located(lua, format!("node:set_colour: {e}")))? else {
        return Err(located(
            lua,
            format!(
                "node:set_colour: `{name}` is a {}, not hair: only curve primitives have strand colours",
                inner.type_name()
            ),
        ));
    };
    let mut recoloured = (*curves).clone();
    // Per-point colours would win over the new strand colours in every writer.
    recoloured.point_colours.clear();
    for rgba in &mut recoloured.strand_colours {
        *rgba = [c.x as f32, c.y as f32, c.z as f32, alpha.unwrap_or(rgba[3])];
    }
    let new: Arc<dyn Primitive> = Arc::new(Recoloured {
        type_name: inner.type_name().to_string(),
        statistics: inner.statistics(),
        curves: Arc::new(recoloured),
    });
    if let NodeKind::Geometry { primitive, .. } = &mut st.graph.node_mut(id).kind {
        *primitive = new;
    }
    Ok(())
}

impl UserData for NodeRef {
    fn add_methods<M: UserDataMethods<Self>>(m: &mut M) {
        m.add_method("add_child", |lua, this, a: MultiValue| {
            let a = Args::exact(lua, "node:add_child", &["child node"], a)?;
            let child = node_arg(&a, 0)?;
            state(lua)?.graph.add_child(this.0, child).map_err(|e| located(lua, format!("node:add_child: {e}")))
        });
        m.add_method("set_material", |lua, this, a: MultiValue| {
            let a = Args::exact(lua, "node:set_material", &["material"], a)?;
            let mat = match a.value(0) {
                Value::UserData(u) if u.is::<LuaMaterial>() => u.borrow::<LuaMaterial>()?.0,
                _ => return Err(a.bad(0, "a material (from gr.material or gr.hair_material)")),
            };
            let mut st = state(lua)?;
            let node = st.graph.node_mut(this.0);
            match &mut node.kind {
                NodeKind::Geometry { material, .. } => {
                    *material = Some(mat);
                    Ok(())
                }
                _ => Err(located(
                    lua,
                    format!(
                        "node:set_material: `{}` is not a geometry node; only geometry nodes take materials",
                        node.name
                    ),
                )),
            }
        });
        m.add_method("translate", |lua, this, a: MultiValue| {
            let v = three_numbers(lua, "node:translate", a)?;
            push_op(lua, this.0, "node:translate", TransformOp::Translate(v))
        });
        m.add_method("scale", |lua, this, a: MultiValue| {
            let v = three_numbers(lua, "node:scale", a)?;
            push_op(lua, this.0, "node:scale", TransformOp::Scale(v))
        });
        m.add_method("rotate", |lua, this, a: MultiValue| {
            let a = Args::exact(lua, "node:rotate", &["axis ('x', 'y', 'z' or {x, y, z})", "angle (degrees)"], a)?;
            let deg = a.number(1)?;
            let op = match a.value(0) {
                Value::Table(_) => {
                    let v = a.triple(0)?;
                    if v.length_squared() == 0.0 {
                        return Err(a.bad(0, "a non-zero axis"));
                    }
                    TransformOp::RotateAbout(v, deg)
                }
                _ => TransformOp::Rotate(
                    match a.string(0)?.to_ascii_lowercase().as_str() {
                        "x" => Axis::X,
                        "y" => Axis::Y,
                        "z" => Axis::Z,
                        _ => return Err(a.bad(0, "'x', 'y', 'z' or an axis {x, y, z}")),
                    },
                    deg,
                ),
            };
            push_op(lua, this.0, "node:rotate", op)
        });
        m.add_method("reset_transform", |lua, this, a: MultiValue| {
            Args::exact(lua, "node:reset_transform", &[], a)?;
            state(lua)?.graph.reset_transform(this.0);
            Ok(())
        });
        m.add_method("set_colour", |lua, this, a: MultiValue| set_colour(lua, this.0, a));
        m.add_method("modify", |lua, this, a: MultiValue| modify(lua, this.0, a));
        m.add_method("render", |lua, this, a: MultiValue| render(lua, "node:render", a, Some(this.0)));
        m.add_method("preview", |lua, this, a: MultiValue| {
            render_with(lua, "node:preview", a, Some(this.0), FrameMode::Preview)
        });
        m.add_method("name", |lua, this, ()| Ok(state(lua)?.graph.node(this.0).name.clone()));
        m.add_method("write_strands", |lua, this, a: MultiValue| crate::curves::write_strands(lua, this.0, a));
        m.add_method("stats", |lua, this, ()| {
            let stats = match &state(lua)?.graph.node(this.0).kind {
                NodeKind::Geometry { primitive, .. } => primitive.statistics(),
                _ => Vec::new(),
            };
            crate::curves::stats_table(lua, stats)
        });
        m.add_meta_method(MetaMethod::ToString, |lua, this, ()| {
            Ok(format!("node '{}'", state(lua)?.graph.node(this.0).name))
        });
        m.add_meta_method(MetaMethod::Index, |lua, _this, key: Value| -> mlua::Result<Value> {
            let key = match &key {
                Value::String(s) => s.to_string_lossy(),
                other => describe(other),
            };
            const METHODS: &[&str] = &[
                "add_child",
                "set_material",
                "translate",
                "scale",
                "rotate",
                "reset_transform",
                "set_colour",
                "modify",
                "render",
                "preview",
                "name",
                "write_strands",
                "stats",
            ];
            let names: Vec<String> = METHODS.iter().map(|s| s.to_string()).collect();
            let hint = suggest(&key, &names).replace("gr.", "node:");
            Err(located(lua, format!("nodes have no method `{key}`{hint}")))
        });
    }
}

fn three_numbers(lua: &Lua, fname: &str, a: MultiValue) -> mlua::Result<DVec3> {
    let a = Args::exact(lua, fname, &["x", "y", "z"], a)?;
    Ok(DVec3::new(a.number(0)?, a.number(1)?, a.number(2)?))
}

fn push_op(lua: &Lua, id: NodeId, fname: &str, op: TransformOp) -> mlua::Result<()> {
    state(lua)?.graph.push_op(id, op).map_err(|e| located(lua, format!("{fname}: {e}")))
}
