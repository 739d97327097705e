//! What only hair and curve nodes take: the fibre material (`gr.hair_material`), strand
//! colours (`node:set_colour`) and strand modifiers (`node:modify` and the `modifiers`
//! parameter of primitives), kept apart from the A4 layer in `gr.rs`.

use std::sync::Arc;

use grsh_engine::glam::Vec3;
use grsh_engine::{
    CurveSet, Geometry, Material, ModifierUse, NodeId, NodeKind, ParamArg, ParamKind, ParamValue, Primitive,
};
use mlua::{Lua, MultiValue, Value};

use crate::args::{as_number, describe, located, triple, Args};
use crate::gr::{param_arg, state, LuaMaterial};

/// `gr.hair_material{eumelanin = 1.3, pheomelanin = 0.2, roughness = 0.3,
/// azimuthal_roughness = 0.3, tilt = 2, ior = 1.55}` (Mitsuba 3's names and defaults), or
/// with `colour = {r, g, b}` in place of the melanins, or `colour = 'strand'` for each
/// strand's own colour: a fibre for the physically based renderer, set with
/// `node:set_material` on hair and curve nodes.
pub(crate) fn hair_material(lua: &Lua, a: MultiValue) -> mlua::Result<LuaMaterial> {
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
pub(crate) fn set_colour(lua: &Lua, id: NodeId, a: MultiValue) -> mlua::Result<()> {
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

/// `{{'name', {key = value, ...}}, ...}`: each modifier found in the registry and its
/// table checked against its parameters. Messages name the entry, the modifier and the key.
pub(crate) fn modifier_list(lua: &Lua, v: &Value) -> Result<Vec<ModifierUse>, String> {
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
pub(crate) fn modify(lua: &Lua, id: NodeId, a: MultiValue) -> mlua::Result<()> {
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
