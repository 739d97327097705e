//! The A4 primitives every scene may use: spheres, boxes and meshes.
//!
//! They live in the engine (not in a plugin) because the `gr` module's fixed A4 commands
//! construct them directly; they are plain geometry descriptions and need no backend.

use std::sync::Arc;

use glam::Vec3;

use crate::error::Result;
use crate::geometry::{Geometry, SphereSet, TriangleMesh};
use crate::traits::Primitive;

/// An exact sphere (`gr.sphere` is the unit sphere; `gr.nh_sphere` has its own centre and
/// radius).
#[derive(Clone, Debug)]
pub struct SpherePrimitive {
    geometry: Arc<SphereSet>,
}

impl SpherePrimitive {
    pub fn new(centre: Vec3, radius: f32) -> SpherePrimitive {
        SpherePrimitive { geometry: Arc::new(SphereSet { spheres: vec![(centre, radius)] }) }
    }
}

impl Primitive for SpherePrimitive {
    fn type_name(&self) -> &str {
        "sphere"
    }
    fn geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Spheres(self.geometry.clone()))
    }
}

/// A triangle mesh: OBJ meshes, inline A4 meshes, and boxes.
#[derive(Clone, Debug)]
pub struct MeshPrimitive {
    kind: &'static str,
    mesh: Arc<TriangleMesh>,
}

impl MeshPrimitive {
    pub fn new(mesh: TriangleMesh) -> MeshPrimitive {
        MeshPrimitive { kind: "mesh", mesh: Arc::new(mesh) }
    }

    /// The box from `min` to `min + size` (`gr.cube` is the unit box from the origin).
    pub fn cuboid(min: Vec3, size: f32) -> MeshPrimitive {
        MeshPrimitive { kind: "box", mesh: Arc::new(TriangleMesh::cuboid(min, Vec3::splat(size))) }
    }

    pub fn mesh(&self) -> &TriangleMesh {
        &self.mesh
    }

    /// Triangulates convex planar polygons given as 0-based vertex indices (the pre-2016
    /// inline form), as fans.
    pub fn from_polygons(positions: Vec<Vec3>, faces: &[Vec<u32>]) -> std::result::Result<MeshPrimitive, String> {
        let mut triangles = Vec::new();
        for (f, face) in faces.iter().enumerate() {
            if face.len() < 3 {
                return Err(format!("face {} has {} vertices; a face needs at least 3", f + 1, face.len()));
            }
            for i in 1..face.len() - 1 {
                triangles.push([face[0], face[i], face[i + 1]]);
            }
        }
        let mesh = TriangleMesh { positions, triangles, normals: Vec::new() };
        mesh.validate()?;
        Ok(MeshPrimitive::new(mesh))
    }
}

impl Primitive for MeshPrimitive {
    fn type_name(&self) -> &str {
        self.kind
    }
    fn geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Triangles(self.mesh.clone()))
    }
}
