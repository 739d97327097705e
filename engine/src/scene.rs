//! The scene graph: a DAG of named nodes, each with a list of transform operations.
//!
//! A node may have many parents (instancing). Transform calls are recorded as operations
//! rather than folded into a matrix at once, because the two eras of CS488 scripts compose
//! them in opposite orders ([`TransformOrder`]) and the shell may only learn the era from
//! evidence that appears later in the script. Matrices are `f64` so that the two orders
//! can be compared to 1e-9.

use std::collections::HashMap;
use std::sync::Arc;

use glam::{DMat4, DVec3};

use crate::error::{EngineError, Result};
use crate::lighting::Material;
use crate::traits::Primitive;

/// Index of a node in its [`SceneGraph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub u32);

/// A coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

/// One recorded transform call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TransformOp {
    Translate(DVec3),
    Scale(DVec3),
    /// Right-hand rule rotation about an axis, in degrees.
    Rotate(Axis, f64),
    /// Right-hand rule rotation about any axis (not necessarily unit length), in degrees:
    /// what an arcball produces.
    RotateAbout(DVec3, f64),
}

impl TransformOp {
    pub fn matrix(&self) -> DMat4 {
        match *self {
            TransformOp::Translate(t) => DMat4::from_translation(t),
            TransformOp::Scale(s) => DMat4::from_scale(s),
            TransformOp::Rotate(axis, deg) => {
                let r = deg.to_radians();
                match axis {
                    Axis::X => DMat4::from_rotation_x(r),
                    Axis::Y => DMat4::from_rotation_y(r),
                    Axis::Z => DMat4::from_rotation_z(r),
                }
            }
            TransformOp::RotateAbout(axis, deg) => DMat4::from_axis_angle(axis.normalize(), deg.to_radians()),
        }
    }
}

/// How a node's recorded operations compose into its matrix.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransformOrder {
    /// 2016+ scripts: each call pre-multiplies, so calls apply in the order written.
    PreMultiply,
    /// Pre-2016 scripts: each call post-multiplies, so the last call applies first.
    PostMultiply,
}

/// What a node is.
#[derive(Clone)]
pub enum NodeKind {
    /// A plain transform node.
    Transform,
    /// An A3 joint: ranges in degrees (min, initial, max) about x and y. The ray tracer
    /// treats it as a plain node.
    Joint { x: [f64; 3], y: [f64; 3] },
    /// A node carrying a primitive and, once set, a material.
    Geometry { primitive: Arc<dyn Primitive>, material: Option<Material> },
}

/// One node of the graph.
#[derive(Clone)]
pub struct Node {
    pub name: String,
    pub kind: NodeKind,
    pub ops: Vec<TransformOp>,
    pub children: Vec<NodeId>,
}

impl Node {
    /// The node's own matrix (parent-from-node) under the given composition order.
    pub fn local_matrix(&self, order: TransformOrder) -> DMat4 {
        match order {
            TransformOrder::PreMultiply => self.ops.iter().fold(DMat4::IDENTITY, |m, op| op.matrix() * m),
            TransformOrder::PostMultiply => self.ops.iter().fold(DMat4::IDENTITY, |m, op| m * op.matrix()),
        }
    }
}

/// The material used for geometry whose script never set one.
pub const DEFAULT_MATERIAL: Material =
    Material::phong(glam::Vec3::new(0.7, 0.7, 0.7), glam::Vec3::new(0.0, 0.0, 0.0), 0.0);

/// At most this many geometry occurrences after flattening: a DAG can describe an
/// exponential number of them, and past this it is a mistake, not a scene.
pub const MAX_FLAT_INSTANCES: usize = 4_000_000;

/// An arena of nodes. Node ids are only meaningful in the graph that made them.
#[derive(Clone, Default)]
pub struct SceneGraph {
    nodes: Vec<Node>,
}

/// One geometry occurrence after flattening the DAG.
#[derive(Clone, Debug)]
pub struct FlatInstance {
    /// Index into [`FlatScene::prototypes`].
    pub prototype: usize,
    pub world_from_object: DMat4,
    /// The material the script set on the node, if it set one.
    pub material: Option<Material>,
    pub node: NodeId,
}

impl FlatInstance {
    /// The material surfaces shade with: the node's, or [`DEFAULT_MATERIAL`].
    pub fn surface_material(&self) -> Material {
        self.material.unwrap_or(DEFAULT_MATERIAL)
    }
}

/// The DAG below one root, flattened: each distinct primitive once, and every path from the
/// root to a geometry node as an instance of it.
#[derive(Clone, Default)]
pub struct FlatScene {
    pub prototypes: Vec<Arc<dyn Primitive>>,
    pub instances: Vec<FlatInstance>,
}

impl SceneGraph {
    pub fn new() -> SceneGraph {
        SceneGraph::default()
    }

    pub fn add(&mut self, name: impl Into<String>, kind: NodeKind) -> NodeId {
        let id = NodeId(self.nodes.len() as u32);
        self.nodes.push(Node { name: name.into(), kind, ops: Vec::new(), children: Vec::new() });
        id
    }

    pub fn node(&self, id: NodeId) -> &Node {
        &self.nodes[id.0 as usize]
    }

    pub fn node_mut(&mut self, id: NodeId) -> &mut Node {
        &mut self.nodes[id.0 as usize]
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Records a transform operation; rejects non-finite values.
    pub fn push_op(&mut self, id: NodeId, op: TransformOp) -> Result<()> {
        let finite = match op {
            TransformOp::Translate(v) | TransformOp::Scale(v) => v.is_finite(),
            TransformOp::Rotate(_, d) => d.is_finite(),
            TransformOp::RotateAbout(a, d) => a.is_finite() && d.is_finite() && a.length_squared() > 0.0,
        };
        if !finite {
            return Err(EngineError::InvalidScene(format!(
                "node `{}`: transform values must be finite numbers, got {op:?}",
                self.node(id).name
            )));
        }
        self.node_mut(id).ops.push(op);
        Ok(())
    }

    /// Forgets a node's recorded transform calls, so it is the identity again (an
    /// interactive script sets a turntable or arcball rotation afresh every frame).
    pub fn reset_transform(&mut self, id: NodeId) {
        self.node_mut(id).ops.clear();
    }

    /// Adds `child` below `parent`. Adding the same child twice is allowed (it is drawn
    /// twice, as the course's shell did); making a cycle is an error.
    pub fn add_child(&mut self, parent: NodeId, child: NodeId) -> Result<()> {
        if parent == child || self.reaches(child, parent) {
            return Err(EngineError::InvalidScene(format!(
                "adding `{}` as a child of `{}` would make a cycle",
                self.node(child).name,
                self.node(parent).name
            )));
        }
        self.node_mut(parent).children.push(child);
        Ok(())
    }

    /// The nodes that have `id` as a child (once each, in id order).
    pub fn parents_of(&self, id: NodeId) -> Vec<NodeId> {
        (0..self.nodes.len() as u32).map(NodeId).filter(|&p| self.node(p).children.contains(&id)).collect()
    }

    /// The world matrix of `id` along every path from a parentless node down to it (one
    /// entry for a node that is not instanced), or an error past `limit` paths.
    pub fn world_matrices(&self, id: NodeId, order: TransformOrder, limit: usize) -> Result<Vec<DMat4>> {
        let mut parents: Vec<Vec<NodeId>> = vec![Vec::new(); self.nodes.len()];
        for (p, n) in self.nodes.iter().enumerate() {
            for &c in &n.children {
                if !parents[c.0 as usize].contains(&NodeId(p as u32)) {
                    parents[c.0 as usize].push(NodeId(p as u32));
                }
            }
        }
        // Walk upwards, accumulating node_from_ancestor products; each path ends at a
        // node with no parents. A child listed twice under one parent is drawn twice by
        // `flatten`, so count it twice here too.
        let mut out = Vec::new();
        let mut stack = vec![(id, self.node(id).local_matrix(order))];
        while let Some((n, m)) = stack.pop() {
            if parents[n.0 as usize].is_empty() {
                out.push(m);
                if out.len() > limit {
                    return Err(EngineError::InvalidScene(format!(
                        "node `{}` appears more than {limit} times in the scene",
                        self.node(id).name
                    )));
                }
                continue;
            }
            for &p in &parents[n.0 as usize] {
                let times = self.node(p).children.iter().filter(|&&c| c == n).count();
                for _ in 0..times {
                    stack.push((p, self.node(p).local_matrix(order) * m));
                }
            }
        }
        Ok(out)
    }

    /// Whether `to` is reachable from `from` following child links.
    ///
    /// It costs the size of `from`'s subgraph, not of the whole graph: `add_child` asks it
    /// on every call, and a script that adds a million leaves to a root must stay linear
    /// (a visited table the size of the graph made it quadratic: 1M calls took 12 s).
    fn reaches(&self, from: NodeId, to: NodeId) -> bool {
        if from == to {
            return true;
        }
        if self.node(from).children.is_empty() {
            return false;
        }
        let mut seen = std::collections::HashSet::new();
        let mut stack = vec![from];
        while let Some(n) = stack.pop() {
            if n == to {
                return true;
            }
            if !seen.insert(n) {
                continue;
            }
            stack.extend(self.node(n).children.iter().copied());
        }
        false
    }

    /// The world matrix of every geometry occurrence below `root`, in depth-first order.
    pub fn flatten(&self, root: NodeId, order: TransformOrder) -> Result<FlatScene> {
        let mut flat = FlatScene::default();
        let mut proto_index: HashMap<*const (), usize> = HashMap::new();
        let mut stack = vec![(root, DMat4::IDENTITY)];
        while let Some((id, parent)) = stack.pop() {
            let node = self.node(id);
            let world = parent * node.local_matrix(order);
            if !world.is_finite() {
                return Err(EngineError::InvalidScene(format!(
                    "node `{}`: its world transform is not finite (check its scale and translate values)",
                    node.name
                )));
            }
            if let NodeKind::Geometry { primitive, material } = &node.kind {
                if flat.instances.len() >= MAX_FLAT_INSTANCES {
                    return Err(EngineError::InvalidScene(format!(
                        "the scene below `{}` expands to more than {MAX_FLAT_INSTANCES} geometry instances",
                        self.node(root).name
                    )));
                }
                let key = Arc::as_ptr(primitive) as *const ();
                let prototype = *proto_index.entry(key).or_insert_with(|| {
                    flat.prototypes.push(primitive.clone());
                    flat.prototypes.len() - 1
                });
                flat.instances.push(FlatInstance {
                    prototype,
                    world_from_object: world,
                    material: *material,
                    node: id,
                });
            }
            // Reverse so that children are visited in the order they were added.
            for &c in node.children.iter().rev() {
                stack.push((c, world));
            }
        }
        Ok(flat)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_compose_oppositely() {
        let mut g = SceneGraph::new();
        let n = g.add("n", NodeKind::Transform);
        g.push_op(n, TransformOp::Scale(DVec3::new(2.0, 2.0, 2.0))).unwrap();
        g.push_op(n, TransformOp::Translate(DVec3::new(1.0, 0.0, 0.0))).unwrap();
        let p = DVec3::new(1.0, 0.0, 0.0);
        // Pre-multiply: scale first, then translate.
        assert_eq!(g.node(n).local_matrix(TransformOrder::PreMultiply).transform_point3(p), DVec3::new(3.0, 0.0, 0.0));
        // Post-multiply: translate first, then scale.
        assert_eq!(g.node(n).local_matrix(TransformOrder::PostMultiply).transform_point3(p), DVec3::new(4.0, 0.0, 0.0));
    }

    #[test]
    fn world_matrices_follow_every_path() {
        let mut g = SceneGraph::new();
        let root = g.add("root", NodeKind::Transform);
        let a = g.add("a", NodeKind::Transform);
        let b = g.add("b", NodeKind::Transform);
        let leaf = g.add("leaf", NodeKind::Transform);
        g.push_op(a, TransformOp::Translate(DVec3::X)).unwrap();
        g.push_op(b, TransformOp::Translate(DVec3::Y)).unwrap();
        g.add_child(root, a).unwrap();
        g.add_child(root, b).unwrap();
        g.add_child(a, leaf).unwrap();
        assert_eq!(g.world_matrices(leaf, TransformOrder::PreMultiply, 10).unwrap().len(), 1);
        g.add_child(b, leaf).unwrap();
        let mut ends: Vec<DVec3> = g
            .world_matrices(leaf, TransformOrder::PreMultiply, 10)
            .unwrap()
            .iter()
            .map(|m| m.transform_point3(DVec3::ZERO))
            .collect();
        ends.sort_by(|p, q| p.x.total_cmp(&q.x));
        assert_eq!(ends, vec![DVec3::Y, DVec3::X]);
        assert!(g.world_matrices(leaf, TransformOrder::PreMultiply, 1).is_err());
        assert_eq!(g.parents_of(leaf), vec![a, b]);
    }

    #[test]
    fn cycles_are_rejected_and_nan_too() {
        let mut g = SceneGraph::new();
        let a = g.add("a", NodeKind::Transform);
        let b = g.add("b", NodeKind::Transform);
        g.add_child(a, b).unwrap();
        assert!(g.add_child(b, a).unwrap_err().to_string().contains("cycle"));
        assert!(g.add_child(a, a).is_err());
        assert!(g.push_op(a, TransformOp::Translate(DVec3::new(f64::NAN, 0.0, 0.0))).is_err());
        assert!(g.push_op(a, TransformOp::Rotate(Axis::X, f64::INFINITY)).is_err());
    }
}
