//! Backend-neutral geometry descriptions.
//!
//! A primitive *describes* its geometry with one of these values and never talks to a
//! backend itself, so adding a primitive needs no backend change and adding a backend needs
//! no primitive change (the shape Mitsuba uses). All coordinates are in the primitive's
//! object space, in `f32` because that is what ray-tracing and raster backends consume.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{DMat3, DMat4, Vec3};

use crate::error::Result;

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

/// An indexed triangle mesh, shaded on both sides. Without `normals` it is faceted: every
/// renderer shades it with face normals (A4's rule, and what the course scenes expect).
/// With them it is smooth: renderers shade with the normal interpolated from the hit's
/// barycentric coordinates, but still offset rays and decide sides by the face normal, so
/// smooth shading never lets light through the surface.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriangleMesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Shading normal of each vertex (parallel to `positions`, object space, any length
    /// but not zero), or empty for face normals.
    pub normals: Vec<Vec3>,
}

impl TriangleMesh {
    /// Checks that every index is in range, every position is finite and the normals,
    /// when present, are one finite vector per vertex.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(format!("vertex {i} is not finite: {:?}", self.positions[i]));
        }
        if !self.normals.is_empty() {
            if self.normals.len() != self.positions.len() {
                return Err(format!(
                    "the mesh has {} vertex normals for {} vertices",
                    self.normals.len(),
                    self.positions.len()
                ));
            }
            if let Some(i) = self.normals.iter().position(|n| !n.is_finite()) {
                return Err(format!("the normal of vertex {i} is not finite: {:?}", self.normals[i]));
            }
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

    /// Whether renderers shade the mesh with vertex normals.
    pub fn is_smooth(&self) -> bool {
        !self.normals.is_empty()
    }

    /// The face normal of triangle `t` (`(b − a) × (c − a)`, not normalised).
    pub fn face_normal(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.triangles[t].map(|i| self.positions[i as usize]);
        (b - a).cross(c - a)
    }

    /// The shading normal at barycentric `(u, v)` of triangle `t`, where the point is
    /// `(1 − u − v)·a + u·b + v·c` (Embree's convention): the vertex normals interpolated
    /// and turned to the side of the face normal, or the face normal when the mesh has no
    /// vertex normals or they cancel out there. Not normalised.
    pub fn shading_normal(&self, t: usize, u: f32, v: f32) -> Vec3 {
        let face = self.face_normal(t);
        if self.normals.is_empty() {
            return face;
        }
        let [a, b, c] = self.triangles[t].map(|i| self.normals[i as usize]);
        let n = a * (1.0 - u - v) + b * u + c * v;
        if n.length_squared() <= 0.0 || !n.is_finite() {
            return face;
        }
        // OBJ files may wind faces inconsistently with their normals; the side of the
        // face normal is the one ray offsets and side tests use, so shading follows it.
        if n.dot(face) < 0.0 {
            -n
        } else {
            n
        }
    }

    /// The mesh with smooth vertex normals computed from its faces: at each corner, the
    /// unit normals of the faces around the vertex, weighted by their angle at the vertex
    /// (so that how a surface is split into triangles does not tilt the normal). With
    /// `crease_degrees`, a face only contributes to a corner of a face whose normal is
    /// within that angle of its own, and a vertex on such a crease is split, so edges
    /// sharper than the angle stay sharp. Degenerate faces contribute nothing; a vertex
    /// whose faces all are degenerate gets its face normal at render time.
    pub fn with_smooth_normals(&self, crease_degrees: Option<f32>) -> TriangleMesh {
        let nv = self.positions.len();
        let units: Vec<Vec3> = (0..self.triangles.len()).map(|t| self.face_normal(t).normalize_or_zero()).collect();
        // Angle of each triangle at each of its corners.
        let angle = |t: usize, k: usize| -> f32 {
            let tri = self.triangles[t];
            let p = self.positions[tri[k] as usize];
            let e1 = (self.positions[tri[(k + 1) % 3] as usize] - p).normalize_or_zero();
            let e2 = (self.positions[tri[(k + 2) % 3] as usize] - p).normalize_or_zero();
            e1.dot(e2).clamp(-1.0, 1.0).acos()
        };
        let mut sums = vec![Vec3::ZERO; nv];
        for (t, tri) in self.triangles.iter().enumerate() {
            for (k, &i) in tri.iter().enumerate() {
                sums[i as usize] += units[t] * angle(t, k);
            }
        }
        let Some(crease) = crease_degrees.filter(|c| *c < 180.0) else {
            let normals = sums.into_iter().map(Vec3::normalize_or_zero).collect();
            return TriangleMesh { normals, ..self.clone() };
        };
        // Per corner: the faces around its vertex within the crease angle of its face.
        let cos_crease = crease.max(0.0).to_radians().cos();
        let mut around: Vec<Vec<(u32, u8)>> = vec![Vec::new(); nv];
        for (t, tri) in self.triangles.iter().enumerate() {
            for (k, &i) in tri.iter().enumerate() {
                around[i as usize].push((t as u32, k as u8));
            }
        }
        let mut out = TriangleMesh { positions: Vec::with_capacity(nv), triangles: Vec::new(), normals: Vec::new() };
        let mut index: std::collections::HashMap<(u32, [u32; 3]), u32> = std::collections::HashMap::new();
        out.triangles = self
            .triangles
            .iter()
            .enumerate()
            .map(|(t, tri)| {
                tri.map(|i| {
                    let mut n = Vec3::ZERO;
                    for &(f, k) in &around[i as usize] {
                        if units[f as usize].dot(units[t]) >= cos_crease || f as usize == t {
                            n += units[f as usize] * angle(f as usize, k as usize);
                        }
                    }
                    let n = n.normalize_or_zero();
                    let key = (i, n.to_array().map(f32::to_bits));
                    *index.entry(key).or_insert_with(|| {
                        out.positions.push(self.positions[i as usize]);
                        out.normals.push(n);
                        (out.positions.len() - 1) as u32
                    })
                })
            })
            .collect();
        out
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
        TriangleMesh { positions, triangles, normals: Vec::new() }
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
    /// Colour of each point, parallel to `points`, or empty for none (the usual case).
    /// Renderers draw `strand_colours`; this carries per-point colour that interchange
    /// formats hold (cyHair, USD `displayColor` per vertex) through a read and a write, and
    /// the writers in [`crate::strands`] prefer it to the strand colours when present.
    pub point_colours: Vec<[f32; 3]>,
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

    /// Every segment as (strand, index of its first point), numbered strand by strand:
    /// this is the numbering of [`crate::Hit::part`] for curves, which every accelerator
    /// must follow.
    pub fn segments(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        (0..self.strand_count()).flat_map(move |s| {
            let first = self.strand_starts[s];
            let count = self.strand(s).len().saturating_sub(1) as u32;
            (0..count).map(move |k| (s as u32, first + k))
        })
    }

    /// Writes the strands in Mitsuba's curve text format: one `x y z radius` line per
    /// point, a blank line between strands. Points are mapped by `world_from_object`;
    /// radii are scaled by the transform's mean scale, `|det|^(1/3)` of its linear part.
    /// Numbers are printed in the shortest form that reads back to the same `f32`, so the
    /// output is byte-identical for identical curves.
    pub fn write_mitsuba_to(&self, out: &mut dyn Write, world_from_object: DMat4) -> std::io::Result<()> {
        let scale = DMat3::from_mat4(world_from_object).determinant().abs().cbrt();
        let mut line = String::with_capacity(64);
        for i in 0..self.strand_count() {
            if i > 0 {
                out.write_all(b"\n")?;
            }
            for &(p, r) in self.strand(i) {
                use fmt::Write as _;
                let w = world_from_object.transform_point3(p.as_dvec3()).as_vec3();
                line.clear();
                let _ = writeln!(line, "{} {} {} {}", w.x, w.y, w.z, (f64::from(r) * scale) as f32);
                out.write_all(line.as_bytes())?;
            }
        }
        Ok(())
    }

    /// [`CurveSet::write_mitsuba_to`] into the file `path`, atomically and under the
    /// rules of [`crate::output::write_atomically`]: the text goes to a temporary file
    /// beside it, which is renamed over `path` only once complete, so a reader never sees
    /// half a file and a failed write leaves any old file intact; directories, devices,
    /// FIFOs and read-only files are refused.
    pub fn write_mitsuba(&self, path: &Path, world_from_object: DMat4) -> Result<()> {
        self.write_mitsuba_protected(path, world_from_object, &[])
    }

    /// [`CurveSet::write_mitsuba`], refusing to overwrite any of `protect` (the running
    /// script, the files it loaded).
    pub fn write_mitsuba_protected(&self, path: &Path, world_from_object: DMat4, protect: &[PathBuf]) -> Result<()> {
        crate::output::write_atomically(path, protect, |out| self.write_mitsuba_to(out, world_from_object))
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

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn two_strands() -> CurveSet {
        CurveSet {
            points: vec![
                (Vec3::new(0.0, 1.0, 0.0), 0.5),
                (Vec3::new(0.0, 2.0, 0.25), 0.5),
                (Vec3::new(1.0, 0.0, 0.0), 0.125),
                (Vec3::new(2.0, 0.0, 0.0), 0.125),
                (Vec3::new(3.0, 0.0, 0.0), 0.125),
            ],
            strand_starts: vec![0, 2],
            strand_colours: vec![[1.0; 4]; 2],
            ..Default::default()
        }
    }

    /// An octahedron: six vertices, eight faces meeting at 90° edges.
    fn octahedron() -> TriangleMesh {
        let positions = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        let triangles = vec![[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
        TriangleMesh { positions, triangles, normals: Vec::new() }
    }

    #[test]
    fn smooth_normals_point_along_the_vertex_of_a_symmetric_mesh_and_creases_split_vertices() {
        let mesh = octahedron();
        assert_eq!(mesh.shading_normal(0, 0.2, 0.3), mesh.face_normal(0));
        let smooth = mesh.with_smooth_normals(None);
        smooth.validate().unwrap();
        assert_eq!(smooth.positions.len(), 6);
        for (p, n) in smooth.positions.iter().zip(&smooth.normals) {
            assert!((n.normalize() - *p).length() < 1e-5, "{p} {n}");
        }
        // At a corner, the shading normal is the vertex's.
        let n = smooth.shading_normal(0, 0.0, 0.0).normalize();
        assert!((n - Vec3::X).length() < 1e-5, "{n}");
        // Faces meet at 90° (dihedral 109.47°, normals 70.5° apart): a 60° crease keeps
        // every face flat, one vertex per face corner; a 120° one (more than the 109.5°
        // between opposite faces at a vertex) smooths again.
        let creased = mesh.with_smooth_normals(Some(60.0));
        creased.validate().unwrap();
        assert_eq!(creased.positions.len(), 24);
        for t in 0..creased.triangles.len() {
            let n = creased.shading_normal(t, 0.3, 0.3).normalize();
            assert!((n - creased.face_normal(t).normalize()).length() < 1e-5);
        }
        assert_eq!(mesh.with_smooth_normals(Some(120.0)).positions.len(), 6);
    }

    #[test]
    fn mitsuba_curves_are_one_point_per_line_with_blank_lines_between_strands() {
        let m = DMat4::from_translation(DVec3::new(0.0, 0.0, 1.0)) * DMat4::from_scale(DVec3::splat(2.0));
        let mut out = Vec::new();
        two_strands().write_mitsuba_to(&mut out, m).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(text, "0 2 1 1\n0 4 1.5 1\n\n2 0 1 0.25\n4 0 1 0.25\n6 0 1 0.25\n");
    }

    #[test]
    fn mitsuba_files_are_written_atomically_and_replace_old_ones() {
        let dir = std::env::temp_dir().join(format!("grsh-curves-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("hair.txt");
        std::fs::write(&path, "old").unwrap();
        two_strands().write_mitsuba(&path, DMat4::IDENTITY).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("0 1 0 0.5\n"), "{text}");
        let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(leftovers.len(), 1, "{leftovers:?}");
        let e = two_strands().write_mitsuba(&dir.join("missing/hair.txt"), DMat4::IDENTITY).unwrap_err();
        assert!(e.to_string().contains("cannot write"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
