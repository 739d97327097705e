//! Backend-neutral geometry descriptions.
//!
//! A primitive *describes* its geometry with one of these values and never talks to a
//! backend itself, so adding a primitive needs no backend change and adding a backend needs
//! no primitive change (the shape Mitsuba uses). All coordinates are in the primitive's
//! object space, in `f32` because that is what ray-tracing and raster backends consume.

use std::fmt;
use std::sync::Arc;

use glam::Vec3;

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    /// The empty box: the identity of [`Aabb::union`].
    pub const EMPTY: Aabb = Aabb { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };

    pub fn new(min: Vec3, max: Vec3) -> Aabb {
        Aabb { min, max }
    }

    pub fn union(self, other: Aabb) -> Aabb {
        Aabb { min: self.min.min(other.min), max: self.max.max(other.max) }
    }

    pub fn include(self, p: Vec3) -> Aabb {
        Aabb { min: self.min.min(p), max: self.max.max(p) }
    }

    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }
}

/// An indexed triangle mesh. Shading uses face normals on both sides (A4's rule), so no
/// vertex normals are carried.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// Checks that every index is in range and every position is finite.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(format!("vertex {i} is not finite: {:?}", self.positions[i]));
        }
        let n = self.positions.len() as u32;
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(bad) = tri.iter().find(|&&i| i >= n) {
                return Err(format!("triangle {t} uses vertex {bad}, but the mesh has {n} vertices"));
            }
        }
        Ok(())
    }

    pub fn bounds(&self) -> Aabb {
        self.positions.iter().fold(Aabb::EMPTY, |b, &p| b.include(p))
    }

    /// The axis-aligned box from `min` to `min + size` as twelve triangles.
    pub fn cuboid(min: Vec3, size: Vec3) -> TriangleMesh {
        let c = |x: f32, y: f32, z: f32| min + size * Vec3::new(x, y, z);
        let positions = vec![
            c(0., 0., 0.),
            c(1., 0., 0.),
            c(1., 1., 0.),
            c(0., 1., 0.),
            c(0., 0., 1.),
            c(1., 0., 1.),
            c(1., 1., 1.),
            c(0., 1., 1.),
        ];
        // Outward counter-clockwise faces; winding does not matter for shading, but keeping
        // it consistent helps previews that light one side only.
        let quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [3, 7, 6, 2], [0, 4, 7, 3], [1, 2, 6, 5]];
        let triangles = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        TriangleMesh { positions, triangles }
    }
}

/// Exact spheres, each a centre and a radius. Backends must intersect them analytically.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SphereSet {
    pub spheres: Vec<(Vec3, f32)>,
}

/// Polyline curves (hair strands): round linear segments between consecutive points.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CurveSet {
    /// Points of all strands, concatenated: position and radius.
    pub points: Vec<(Vec3, f32)>,
    /// Index into `points` where each strand starts; strand `i` ends where `i + 1` starts.
    pub strand_starts: Vec<u32>,
    /// Colour and alpha of each strand.
    pub strand_colours: Vec<[f32; 4]>,
}

impl CurveSet {
    pub fn strand_count(&self) -> usize {
        self.strand_starts.len()
    }

    /// The points of strand `i`.
    pub fn strand(&self, i: usize) -> &[(Vec3, f32)] {
        let start = self.strand_starts[i] as usize;
        let end = self.strand_starts.get(i + 1).map_or(self.points.len(), |&e| e as usize);
        &self.points[start..end]
    }

    pub fn segment_count(&self) -> usize {
        (0..self.strand_count()).map(|i| self.strand(i).len().saturating_sub(1)).sum()
    }
}

/// The result of a custom primitive's ray intersection, in object space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CustomHit {
    /// Ray parameter of the hit (the ray's direction is not normalised).
    pub t: f32,
    /// Geometric normal at the hit, object space; need not be unit length.
    pub normal: Vec3,
}

/// Geometry that only the primitive itself knows how to intersect: the plugin gives the
/// backend bounds and an exact ray intersection per primitive part.
pub trait CustomGeometry: Send + Sync {
    /// How many independently bounded parts the geometry has (often one).
    fn part_count(&self) -> usize;
    /// Object-space bounds of part `part`.
    fn bounds(&self, part: usize) -> Aabb;
    /// The nearest intersection of the ray `origin + t·direction` with part `part` for `t`
    /// in `[t_min, t_max]`, or `None`.
    fn intersect(&self, part: usize, origin: Vec3, direction: Vec3, t_min: f32, t_max: f32) -> Option<CustomHit>;
    /// A triangle approximation for rasterising previews; `None` means previews skip it.
    fn tessellate(&self) -> Option<TriangleMesh> {
        None
    }
}

/// What a primitive hands to a backend.
#[derive(Clone)]
pub enum Geometry {
    Triangles(Arc<TriangleMesh>),
    Spheres(Arc<SphereSet>),
    Curves(Arc<CurveSet>),
    Custom(Arc<dyn CustomGeometry>),
}

impl fmt::Debug for Geometry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Geometry::Triangles(m) => write!(f, "Triangles({} triangles)", m.triangles.len()),
            Geometry::Spheres(s) => write!(f, "Spheres({})", s.spheres.len()),
            Geometry::Curves(c) => write!(f, "Curves({} strands)", c.strand_count()),
            Geometry::Custom(c) => write!(f, "Custom({} parts)", c.part_count()),
        }
    }
}

impl Geometry {
    /// Object-space bounds.
    pub fn bounds(&self) -> Aabb {
        match self {
            Geometry::Triangles(m) => m.bounds(),
            Geometry::Spheres(s) => s
                .spheres
                .iter()
                .fold(Aabb::EMPTY, |b, &(c, r)| b.union(Aabb::new(c - Vec3::splat(r), c + Vec3::splat(r)))),
            Geometry::Curves(c) => c
                .points
                .iter()
                .fold(Aabb::EMPTY, |b, &(p, r)| b.union(Aabb::new(p - Vec3::splat(r), p + Vec3::splat(r)))),
            Geometry::Custom(c) => (0..c.part_count()).fold(Aabb::EMPTY, |b, i| b.union(c.bounds(i))),
        }
    }
}
