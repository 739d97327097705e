//! `gr.mesh` in the forms of every era: OBJ files, inline vertex and face tables, and the
//! A3 `(meshId, name)` form with its built-in cube and sphere.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use grsh_engine::glam::Vec3;
use grsh_engine::primitives::{MeshPrimitive, SpherePrimitive};
use grsh_engine::{Primitive, TriangleMesh};
use mlua::{Lua, MultiValue, Value};

use crate::args::{as_number, describe, located, triple, Args};
use crate::era::Era;
use crate::gr::{geometry_node, note, state};
use crate::node::NodeRef;

/// How a mesh is shaded: `gr.mesh`'s options table.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Shading {
    /// `smooth`: `None` (absent) uses an OBJ file's vertex normals when every face has them
    /// and face normals otherwise; `Some(true)` also computes vertex normals when the file
    /// has none; `Some(false)` always shades with face normals.
    smooth: Option<bool>,
    /// `crease` (degrees): computed normals keep edges sharper than this.
    crease: Option<f32>,
}

impl Shading {
    /// Reads the options table (argument `i`); unknown keys and wrong types are errors.
    fn from_arg(a: &Args<'_>, i: usize) -> mlua::Result<Shading> {
        const KEYS: &str = "options {smooth = true|false, crease = degrees}";
        let t = match a.value(i) {
            Value::Nil => return Ok(Shading::default()),
            Value::Table(t) => t.clone(),
            _ => return Err(a.bad(i, &format!("an {KEYS} table"))),
        };
        let mut out = Shading::default();
        for pair in t.pairs::<Value, Value>() {
            let (k, v) = pair?;
            let key = match &k {
                Value::String(s) => s.to_string_lossy(),
                other => return Err(a.bad(i, &format!("{KEYS} with string keys (found key {})", describe(other)))),
            };
            match (key.as_str(), &v) {
                ("smooth", Value::Boolean(b)) => out.smooth = Some(*b),
                ("smooth", other) => {
                    return Err(a.bad(i, &format!("{KEYS} whose `smooth` is true or false, got {}", describe(other))))
                }
                ("crease", v) => match as_number(v) {
                    Some(d) if (0.0..=180.0).contains(&d) => out.crease = Some(d as f32),
                    _ => {
                        return Err(a.bad(
                            i,
                            &format!("{KEYS} whose `crease` is an angle from 0 to 180 degrees, got {}", describe(v)),
                        ))
                    }
                },
                _ => return Err(a.bad(i, &format!("{KEYS} (unknown key `{key}`)"))),
            }
        }
        if out.crease.is_some() && out.smooth != Some(true) {
            return Err(a.bad(i, &format!("{KEYS} with `smooth = true` where `crease` is given")));
        }
        Ok(out)
    }

    /// The mesh as these options shade it.
    fn apply(self, mesh: TriangleMesh) -> TriangleMesh {
        match self.smooth {
            Some(false) => TriangleMesh { normals: Vec::new(), ..mesh },
            Some(true) if !mesh.is_smooth() => mesh.with_smooth_normals(self.crease),
            _ => mesh,
        }
    }
}

/// `gr.mesh` in its three forms: `(name, 'file.obj' [, options])` (2016+),
/// `(name, verts, faces [, options])` (pre-2016, 0-based convex polygons) and
/// `(meshId, name [, options])` (2016+ A3: `meshId.obj`, looked up like OBJ files, for any
/// meshId; the unit cube and sphere for 'cube' and 'sphere' when no such file exists).
/// The options table says how the mesh is shaded ([`Shading`]); without it every form
/// shades as it always did (face normals, or an OBJ file's own vertex normals).
pub(crate) fn mesh(lua: &Lua, a: MultiValue) -> mlua::Result<NodeRef> {
    let n = a.len();
    let inline = n == 4 || (n == 3 && matches!(a.get(1), Some(Value::Table(_))));
    if inline {
        let a = Args::between(
            lua,
            "gr.mesh",
            &["name", "vertices {{x, y, z}, ...}", "faces {{i, j, k, ...}, ...}", "options"],
            3,
            a,
        )?;
        let name = a.string(0)?;
        let shading = Shading::from_arg(&a, 3)?;
        let prim = inline_mesh(&a)?;
        note(lua, Era::Legacy, "an inline-table gr.mesh")?;
        let prim = match shading.smooth {
            Some(true) => MeshPrimitive::new(shading.apply(prim.mesh().clone())),
            _ => prim,
        };
        return geometry_node(lua, name, Arc::new(prim));
    }
    let a = Args::between(lua, "gr.mesh", &["name", "OBJ file name", "options"], 2, a)?;
    let first = a.string(0)?;
    let second = a.string(1)?;
    let second_path = a.path(1)?;
    let shading = Shading::from_arg(&a, 2)?;
    if !second.to_ascii_lowercase().ends_with(".obj") {
        if let Some(node) = a3_mesh(lua, &first, &second, &second_path, shading)? {
            return Ok(node);
        }
    }
    note(lua, Era::Modern, "gr.mesh of an OBJ file")?;
    let path = resolve_obj(lua, &second_path)?;
    load_mesh(lua, first, path, shading)
}

/// The A3 form `gr.mesh(meshId, name)`: `meshId.obj` where OBJ files are found, else the
/// built-in unit cube or sphere. `None` when it is neither and `name` is an OBJ file (an
/// A4 call whose file lacks the `.obj` extension).
fn a3_mesh(lua: &Lua, id: &str, name: &str, name_path: &Path, shading: Shading) -> mlua::Result<Option<NodeRef>> {
    let file = format!("{id}.obj");
    let found = crate::curves::resolve_input(lua, "gr.mesh", "OBJ file", &file).ok();
    let builtin: Option<Arc<dyn Primitive>> = match id {
        "cube" => Some(Arc::new(match shading.smooth {
            Some(true) => {
                MeshPrimitive::new(shading.apply(MeshPrimitive::cuboid(Vec3::splat(-0.5), 1.0).mesh().clone()))
            }
            _ => MeshPrimitive::cuboid(Vec3::splat(-0.5), 1.0),
        })),
        "sphere" => Some(Arc::new(SpherePrimitive::new(Vec3::ZERO, 1.0))),
        _ => None,
    };
    if found.is_none() && builtin.is_none() && crate::curves::input_exists(lua, name_path) {
        return Ok(None);
    }
    note(lua, Era::Modern, "the A3 form gr.mesh(meshId, name)")?;
    match (found, builtin) {
        (Some(path), _) => load_mesh(lua, name.to_string(), path, shading).map(Some),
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

fn load_mesh(lua: &Lua, name: String, path: PathBuf, shading: Shading) -> mlua::Result<NodeRef> {
    state(lua)?.inputs.push(path.clone());
    let loaded = grsh_engine::obj::load_obj(&path).map_err(|e| located(lua, format!("gr.mesh: {e}")))?;
    geometry_node(lua, name, Arc::new(MeshPrimitive::new(shading.apply(loaded))))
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
