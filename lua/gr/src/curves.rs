//! Hair files through `gr`: `gr.curves(name, path [, {radius = r}])` loads strands from
//! any readable hair format, `node:write_strands(path [, root])` writes them in the format
//! the extension names, and `node:stats()` gives counts as integers.
//!
//! The formats themselves are `grsh_engine::strands`; this file only wires them to Lua:
//! where files are looked up, what is protected from being overwritten, which occurrence
//! of a node is written, and what its material means to a pbrt file.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use grsh_engine::glam::{DMat3, DMat4};
use grsh_engine::strands::{read_strands_with, ReadOptions};
use grsh_engine::{CurveSet, Geometry, Material, NodeId, NodeKind, Primitive, StrandFormat, StrandMaterialInfo};
use mlua::{Lua, MultiValue, Table, Value};

use crate::args::{as_number, describe, located, Args};
use crate::session::State;

fn state(lua: &Lua) -> mlua::Result<mlua::AppDataRefMut<'_, State>> {
    lua.app_data_mut::<State>().ok_or_else(|| mlua::Error::RuntimeError("grsh: session state is missing".into()))
}

/// Adds `gr.curves` to the module table.
pub(crate) fn register(lua: &Lua, gr: &Table) -> mlua::Result<()> {
    gr.set("curves", lua.create_function(curves)?)
}

/// Strands read from a hair file: a [`CurveSet`] in the node's object space.
struct FileCurves {
    curves: Arc<CurveSet>,
}

impl Primitive for FileCurves {
    fn type_name(&self) -> &str {
        "curves"
    }
    fn geometry(&self) -> grsh_engine::Result<Geometry> {
        Ok(Geometry::Curves(self.curves.clone()))
    }
    fn statistics(&self) -> Vec<(&'static str, f64)> {
        let c = &self.curves;
        vec![
            ("strands", c.strand_count() as f64),
            ("points", c.points.len() as f64),
            ("segments", c.segment_count() as f64),
        ]
    }
}

/// `gr.curves(name, path [, {radius = r}])`.
fn curves(lua: &Lua, a: MultiValue) -> mlua::Result<crate::gr::NodeRef> {
    const FNAME: &str = "gr.curves";
    let a = Args::between(lua, FNAME, &["name", "hair file name", "options {radius = r}"], 2, a)?;
    let name = a.string(0)?;
    let file = a.path(1)?;
    let mut options = ReadOptions::default();
    match a.value(2) {
        Value::Nil => {}
        Value::Table(t) => {
            for pair in t.pairs::<Value, Value>() {
                let (k, v) = pair?;
                let key = match &k {
                    Value::String(s) => s.to_string_lossy(),
                    other => return Err(a.bad(2, &format!("a table with string keys (found key {})", describe(other)))),
                };
                match key.as_str() {
                    "radius" => match as_number(&v) {
                        Some(r) if r.is_finite() && r > 0.0 => options.default_radius = r as f32,
                        _ => {
                            return Err(
                                a.bad(2, &format!("options whose `radius` is a positive number, got {}", describe(&v)))
                            )
                        }
                    },
                    _ => return Err(a.bad(2, &format!("options with the key `radius` only (unknown key `{key}`)"))),
                }
            }
        }
        other => return Err(a.bad(2, &format!("an options table {{radius = r}}, got {}", describe(other)))),
    }
    // Refuse write-only and unknown formats before looking for the file.
    let format = StrandFormat::from_path(&file).map_err(|e| located(lua, format!("{FNAME}: {e}")))?;
    if !format.is_readable() {
        let e = read_strands_with(&file, &options).err().map(|e| e.to_string()).unwrap_or_default();
        return Err(located(lua, format!("{FNAME}: {e}")));
    }
    let path = resolve_input(lua, FNAME, "hair file", &file)?;
    state(lua)?.inputs.push(path.clone());
    let loaded = read_strands_with(&path, &options).map_err(|e| located(lua, format!("{FNAME}: {e}")))?;
    let primitive: Arc<dyn Primitive> = Arc::new(FileCurves { curves: Arc::new(loaded) });
    let id = state(lua)?.graph.add(name, NodeKind::Geometry { primitive, material: None });
    Ok(crate::gr::NodeRef(id))
}

/// What is at an input path.
enum Candidate {
    File(PathBuf),
    Missing,
    /// Something is there but cannot be read as a file: why, in words.
    Unusable(String),
}

fn candidate(path: &Path) -> Candidate {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Candidate::File(path.to_path_buf()),
        Ok(m) if m.is_dir() => Candidate::Unusable(format!("`{}` is a folder, not a file", path.display())),
        Ok(_) => Candidate::Unusable(format!(
            "`{}` is not a regular file (a device, FIFO or socket), so it is not read",
            path.display()
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Candidate::Missing,
        Err(e) => Candidate::Unusable(format!("cannot read `{}`: {e}", path.display())),
    }
}

/// Whether anything at all is at `name` as an input would be looked up (a file, or a
/// folder, device or broken path that [`resolve_input`] would explain).
pub(crate) fn input_exists(lua: &Lua, name: &Path) -> bool {
    let direct = name.to_path_buf();
    let beside = state(lua).map(|st| st.script_dir.join(name)).ok();
    !matches!(candidate(&direct), Candidate::Missing)
        || (direct.is_relative() && beside.is_some_and(|b| !matches!(candidate(&b), Candidate::Missing)))
}

/// Input files (OBJ meshes, hair files) are looked up relative to the working directory
/// first, then to the script's folder. Something there that is not a regular file (a
/// folder, `/dev/zero`, a symbolic link loop) is an error that says what it is, not "cannot
/// find".
pub(crate) fn resolve_input(lua: &Lua, fname: &str, what: &str, name: impl AsRef<Path>) -> mlua::Result<PathBuf> {
    let name = name.as_ref();
    let direct = name.to_path_buf();
    let script_dir = state(lua)?.script_dir.clone();
    let beside = script_dir.join(name);
    let mut candidates = vec![candidate(&direct)];
    if direct.is_relative() {
        candidates.push(candidate(&beside));
    }
    let mut unusable = None;
    for c in candidates {
        match c {
            Candidate::File(p) => return Ok(p),
            Candidate::Unusable(why) => {
                unusable.get_or_insert(why);
            }
            Candidate::Missing => {}
        }
    }
    if let Some(why) = unusable {
        return Err(located(lua, format!("{fname}: {what}: {why}")));
    }
    Err(located(
        lua,
        format!(
            "{fname}: cannot find {what} `{}` (looked in the working directory and in {})",
            name.display(),
            script_dir.display()
        ),
    ))
}

/// `node:stats()`: counts as Lua integers, times (`*seconds`) and anything fractional as
/// floats.
pub(crate) fn stats_table(lua: &Lua, stats: Vec<(&'static str, f64)>) -> mlua::Result<Table> {
    let t = lua.create_table()?;
    for (k, v) in stats {
        let whole = v.fract() == 0.0 && v.abs() < 9.0e15;
        if whole && !k.ends_with("seconds") {
            t.set(k, v as i64)?;
        } else {
            t.set(k, v)?;
        }
    }
    Ok(t)
}

/// What a pbrt file's `Material "hair"` gets from a hair node: its material's parameters
/// when it has a hair material, else pbrt's defaults with the strands' mean colour as the
/// fibre colour. `gr.material` gives Phong materials, which say nothing a hair BSDF uses.
pub(crate) fn strand_material(material: Option<&Material>, curves: &CurveSet) -> StrandMaterialInfo {
    let _phong = material; // Phong kd/ks/shininess have no hair-BSDF meaning.
    let mut info = StrandMaterialInfo::default();
    if !curves.strand_colours.is_empty() {
        let mut sum = [0.0f64; 3];
        for c in &curves.strand_colours {
            for k in 0..3 {
                sum[k] += f64::from(c[k]);
            }
        }
        let n = curves.strand_colours.len() as f64;
        info.colour = Some(sum.map(|s| ((s / n) as f32).clamp(0.0, 1.0)));
    }
    info
}

/// `node:write_strands(path [, root])`: the node's curves in world coordinates, in the
/// format the file's extension names. Without `root`, the world is the node's one path up
/// to a parentless ancestor; a node instanced several times needs `root`, and then every
/// occurrence below it is written.
pub(crate) fn write_strands(lua: &Lua, id: NodeId, a: MultiValue) -> mlua::Result<()> {
    let a = Args::between(lua, "node:write_strands", &["file name", "root node"], 1, a)?;
    let file = a.string(0)?;
    let root = match a.value(1) {
        Value::Nil => None,
        Value::UserData(u) => Some(u.borrow::<crate::gr::NodeRef>().map(|n| n.0).map_err(|_| a.bad(1, "a node"))?),
        _ => return Err(a.bad(1, "a node")),
    };
    let fail = |m: String| located(lua, format!("node:write_strands: {m}"));
    let path = Path::new(&file);
    let format = StrandFormat::from_path(path).map_err(|e| fail(e.to_string()))?;
    let (name, primitive, material, worlds, quiet) = {
        let mut st = state(lua)?;
        let (era, _) = st.era.decide();
        let node = st.graph.node(id);
        let NodeKind::Geometry { primitive, material } = &node.kind else {
            return Err(fail(format!("`{}` is not a geometry node, so it has no strands", node.name)));
        };
        let (name, primitive, material) = (node.name.clone(), primitive.clone(), *material);
        let worlds = match root {
            Some(r) => {
                let flat = st.graph.flatten(r, era.order()).map_err(|e| fail(e.to_string()))?;
                let w: Vec<_> = flat.instances.iter().filter(|i| i.node == id).map(|i| i.world_from_object).collect();
                if w.is_empty() {
                    return Err(fail(format!("`{name}` is not below `{}`", st.graph.node(r).name)));
                }
                w
            }
            None => {
                // The node's own transform counts, as in a render (its geometry is in its
                // object space below its own matrix).
                let w = st.graph.world_matrices(id, era.order(), 1).map_err(|e| fail(e.to_string()))?;
                if w.len() > 1 {
                    return Err(fail(format!(
                        "`{name}` appears {} times in the scene; pass the root whose occurrences to write: node:write_strands(file, root)",
                        w.len()
                    )));
                }
                w
            }
        };
        (name, primitive, material, worlds, st.options.quiet)
    };
    let geometry = primitive.geometry().map_err(|e| fail(e.to_string()))?;
    let Geometry::Curves(curves) = geometry else {
        return Err(fail(format!(
            "`{name}` is a {}, not hair: only curve primitives have strands",
            primitive.type_name()
        )));
    };
    let (curves, world) = if worlds.len() == 1 {
        (curves, worlds[0])
    } else {
        // Several occurrences: one set of strands in world space, occurrence after occurrence,
        // which a hair under 10,000 parents makes 10,000 times as big: checked first.
        let copies = worlds.len() as f64;
        let points = curves.points.len() as f64 * copies;
        let bytes = copies
            * (curves.points.len() as f64 * 16.0
                + curves.strand_count() as f64 * 20.0
                + curves.point_colours.len() as f64 * 12.0);
        grsh_engine::budget::check(
            &format!("writing the {} occurrences of `{name}` ({points} points)", worlds.len()),
            bytes,
            "write fewer occurrences (a root nearer the hair) or thinner hair",
        )
        .map_err(|e| fail(e.to_string()))?;
        if points >= u32::MAX as f64 {
            return Err(fail(format!(
                "the {} occurrences of `{name}` hold {points} points, more than a strand file's 2^32 - 1",
                worlds.len()
            )));
        }
        (Arc::new(occurrences(&curves, &worlds)), DMat4::IDENTITY)
    };
    let info = (format == StrandFormat::Pbrt).then(|| strand_material(material.as_ref(), &curves));
    grsh_engine::output::write_atomically(path, &crate::gr::inputs(lua), |out| {
        grsh_engine::write_strands_to(format, &curves, world, info.as_ref(), out)
    })
    .map_err(|e| fail(e.to_string()))?;
    if !quiet {
        eprintln!("grsh: wrote {} strands of `{name}` to {file} ({format})", curves.strand_count());
    }
    Ok(())
}

/// Every occurrence's strands in world space; radii scale with each transform's mean scale,
/// as the writers do.
fn occurrences(curves: &CurveSet, worlds: &[DMat4]) -> CurveSet {
    let mut all = CurveSet::default();
    for w in worlds {
        let s = DMat3::from_mat4(*w).determinant().abs().cbrt();
        for i in 0..curves.strand_count() {
            all.strand_starts.push(all.points.len() as u32);
            all.strand_colours.push(curves.strand_colours.get(i).copied().unwrap_or([1.0; 4]));
            for &(p, r) in curves.strand(i) {
                let q = w.transform_point3(p.as_dvec3()).as_vec3();
                all.points.push((q, (f64::from(r) * s) as f32));
            }
        }
        if curves.point_colours.len() == curves.points.len() {
            all.point_colours.extend_from_slice(&curves.point_colours);
        }
    }
    if all.point_colours.len() != all.points.len() {
        all.point_colours.clear();
    }
    all
}
