//! `gr.mesh` in the forms of every era: OBJ files, inline vertex and face tables, and the
//! A3 `(meshId, name)` form with its built-in cube and sphere.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use grsh_engine::glam::Vec3;
use grsh_engine::primitives::{MeshPrimitive, SpherePrimitive};
use grsh_engine::Primitive;
use mlua::{Lua, MultiValue, Value};

use crate::args::{as_number, describe, located, triple, Args};
use crate::era::Era;
use crate::gr::{geometry_node, note, state};
use crate::node::NodeRef;

/// `gr.mesh` in its three forms: `(name, 'file.obj')` (2016+), `(name, verts, faces)`
/// (pre-2016, 0-based convex polygons) and `(meshId, name)` (2016+ A3: `meshId.obj`,
/// looked up like OBJ files, for any meshId; the unit cube and sphere for 'cube' and
/// 'sphere' when no such file exists).
pub(crate) fn mesh(lua: &Lua, a: MultiValue) -> mlua::Result<NodeRef> {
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
    let second_path = a.path(1)?;
    if !second.to_ascii_lowercase().ends_with(".obj") {
        if let Some(node) = a3_mesh(lua, &first, &second, &second_path)? {
            return Ok(node);
        }
    }
    note(lua, Era::Modern, "gr.mesh of an OBJ file")?;
    let path = resolve_obj(lua, &second_path)?;
    load_mesh(lua, first, path)
}

/// The A3 form `gr.mesh(meshId, name)`: `meshId.obj` where OBJ files are found, else the
/// built-in unit cube or sphere. `None` when it is neither and `name` is an OBJ file (an
/// A4 call whose file lacks the `.obj` extension).
fn a3_mesh(lua: &Lua, id: &str, name: &str, name_path: &Path) -> mlua::Result<Option<NodeRef>> {
    let file = format!("{id}.obj");
    let found = crate::curves::resolve_input(lua, "gr.mesh", "OBJ file", &file).ok();
    let builtin: Option<Arc<dyn Primitive>> = match id {
        "cube" => Some(Arc::new(MeshPrimitive::cuboid(Vec3::splat(-0.5), 1.0))),
        "sphere" => Some(Arc::new(SpherePrimitive::new(Vec3::ZERO, 1.0))),
        _ => None,
    };
    if found.is_none() && builtin.is_none() && crate::curves::input_exists(lua, name_path) {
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
fn resolve_obj(lua: &Lua, name: &Path) -> mlua::Result<PathBuf> {
    crate::curves::resolve_input(lua, "gr.mesh", "OBJ file", name)
}
