//! Node values in Lua (`NodeRef`) and their methods.

use grsh_engine::glam::DVec3;
use grsh_engine::scene::Axis;
use grsh_engine::{NodeId, NodeKind, TransformOp};
use mlua::{FromLuaMulti, IntoLuaMulti, Lua, MaybeSend, MetaMethod, MultiValue, UserData, UserDataMethods, Value};

use crate::args::{describe, located, Args};
use crate::frame::FrameMode;
use crate::gr::{render, render_with, state, suggest, LuaMaterial};

/// A node of the session's scene graph, as Lua sees it.
#[derive(Clone, Copy, Debug)]
pub struct NodeRef(pub NodeId);

/// Adds methods to nodes and keeps their names, so that the message for a method that does
/// not exist suggests from what was registered rather than from a list kept by hand.
struct Methods<'m, M> {
    methods: &'m mut M,
    names: Vec<String>,
}

impl<M: UserDataMethods<NodeRef>> Methods<'_, M> {
    fn add_method<F, A, R>(&mut self, name: &str, method: F)
    where
        F: Fn(&Lua, &NodeRef, A) -> mlua::Result<R> + MaybeSend + 'static,
        A: FromLuaMulti,
        R: IntoLuaMulti,
    {
        self.names.push(name.to_string());
        self.methods.add_method(name, method);
    }
}

impl UserData for NodeRef {
    fn add_methods<M: UserDataMethods<Self>>(methods: &mut M) {
        let mut m = Methods { methods, names: Vec::new() };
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
        m.add_method("set_colour", |lua, this, a: MultiValue| crate::hair::set_colour(lua, this.0, a));
        m.add_method("modify", |lua, this, a: MultiValue| crate::hair::modify(lua, this.0, a));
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
        let Methods { methods: m, names } = m;
        m.add_meta_method(MetaMethod::ToString, |lua, this, ()| {
            Ok(format!("node '{}'", state(lua)?.graph.node(this.0).name))
        });
        m.add_meta_method(MetaMethod::Index, move |lua, _this, key: Value| -> mlua::Result<Value> {
            let key = match &key {
                Value::String(s) => s.to_string_lossy(),
                other => describe(other),
            };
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

pub(crate) fn node_arg(a: &Args<'_>, i: usize) -> mlua::Result<NodeId> {
    match a.value(i) {
        Value::UserData(u) => u.borrow::<NodeRef>().map(|n| n.0).map_err(|_| a.bad(i, "a node")),
        _ => Err(a.bad(i, "a node")),
    }
}
