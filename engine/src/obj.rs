//! Wavefront OBJ loading.
//!
//! `tobj` does the parsing (polygons of any size, `v/vt/vn`, `v//vn`, negative indices,
//! `o`/`g`, comments). It reports what went wrong but not where, so when it fails we scan
//! the file once more to find the first offending line: errors always name the file and
//! the line, and the successful path pays for one parse only.

use std::io::BufReader;
use std::path::Path;

use glam::Vec3;

use crate::error::{EngineError, Result};
use crate::geometry::TriangleMesh;

/// Loads every face of every object in the file into one mesh.
pub fn load_obj(path: &Path) -> Result<TriangleMesh> {
    let bytes = std::fs::read(path).map_err(|source| EngineError::Io { path: path.to_path_buf(), source })?;
    parse_obj(path, &bytes)
}

/// Parses OBJ text; `path` is only used in messages.
pub fn parse_obj(path: &Path, bytes: &[u8]) -> Result<TriangleMesh> {
    parse_models(path, bytes).map(|(_, mesh)| mesh)
}

/// What a mesh scalp needs of an OBJ file besides its triangles: where each triangle's
/// corners lie in texture space, and which groups and material its face belongs to.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObjSurface {
    pub mesh: TriangleMesh,
    /// The texture coordinates (`vt` u, v) of each triangle's three corners, parallel to
    /// `mesh.triangles`; empty unless every face corner names one.
    pub texcoords: Vec<[[f32; 2]; 3]>,
    /// For each triangle, an index into `labels`.
    pub label_of: Vec<u32>,
    /// The names a face was given: the object (`o`), its groups (`g`, any number of
    /// names) and its material (`usemtl`) at that face, each set once.
    pub labels: Vec<Vec<String>>,
}

/// Loads an OBJ file as [`load_obj`] does, with its texture coordinates and each
/// triangle's object, group and material names.
pub fn load_obj_surface(path: &Path) -> Result<ObjSurface> {
    let bytes = std::fs::read(path).map_err(|source| EngineError::Io { path: path.to_path_buf(), source })?;
    parse_obj_surface(path, &bytes)
}

/// Parses OBJ text as [`parse_obj`] does, with what [`ObjSurface`] adds.
pub fn parse_obj_surface(path: &Path, bytes: &[u8]) -> Result<ObjSurface> {
    let (models, mesh) = parse_models(path, bytes)?;
    // Texture coordinates only when every face corner names one, for the reason vertex
    // normals are: tobj makes up an index for a corner without one.
    let with_texcoords =
        models.iter().all(|m| !m.mesh.texcoords.is_empty() && m.mesh.texcoord_indices.len() == m.mesh.indices.len())
            && every_corner_has(bytes, 1);
    let mut texcoords = Vec::new();
    if with_texcoords {
        for m in &models {
            let uv = |i: u32| [m.mesh.texcoords[2 * i as usize], m.mesh.texcoords[2 * i as usize + 1]];
            texcoords.extend(m.mesh.texcoord_indices.chunks_exact(3).map(|t| [uv(t[0]), uv(t[1]), uv(t[2])]));
        }
    }
    let (label_of, labels) = face_labels(bytes);
    if label_of.len() != mesh.triangles.len() || !(texcoords.is_empty() || texcoords.len() == mesh.triangles.len()) {
        return Err(EngineError::Obj {
            path: path.to_path_buf(),
            line: 1,
            message: format!(
                "cannot match the file's {} triangles to its faces' groups ({} found)",
                mesh.triangles.len(),
                label_of.len()
            ),
        });
    }
    Ok(ObjSurface { mesh, texcoords, label_of, labels })
}

/// Each triangle's label set (tobj splits faces of n corners into n - 2 triangles, in the
/// file's order, and drops faces of fewer than 3) and the distinct sets.
fn face_labels(bytes: &[u8]) -> (Vec<u32>, Vec<Vec<String>>) {
    let text = String::from_utf8_lossy(bytes);
    let (mut object, mut groups, mut material) = (Vec::<String>::new(), Vec::<String>::new(), Vec::<String>::new());
    let mut labels: Vec<Vec<String>> = Vec::new();
    let mut label_of = Vec::new();
    let mut current: Option<u32> = None;
    for (_, line) in logical_lines(&text) {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("o") => (object, current) = (words.map(String::from).collect(), None),
            Some("g") => (groups, current) = (words.map(String::from).collect(), None),
            Some("usemtl") => {
                let name = line.trim_start().strip_prefix("usemtl").unwrap_or("").trim().to_string();
                (material, current) = (vec![name], None);
            }
            Some("f") => {
                let corners = words.count();
                if corners < 3 {
                    continue;
                }
                let index = *current.get_or_insert_with(|| {
                    let mut set: Vec<String> = object.iter().chain(&groups).chain(&material).cloned().collect();
                    set.sort();
                    set.dedup();
                    match labels.iter().position(|l| *l == set) {
                        Some(i) => i as u32,
                        None => {
                            labels.push(set);
                            (labels.len() - 1) as u32
                        }
                    }
                });
                label_of.extend(std::iter::repeat_n(index, corners - 2));
            }
            _ => {}
        }
    }
    (label_of, labels)
}

/// Parses OBJ text into tobj's models and the one mesh of all their faces.
fn parse_models(path: &Path, bytes: &[u8]) -> Result<(Vec<tobj::Model>, TriangleMesh)> {
    let fail = |line: usize, message: String| EngineError::Obj { path: path.to_path_buf(), line, message };
    let opts = tobj::LoadOptions { triangulate: true, single_index: false, ignore_points: true, ignore_lines: true };
    let mut reader = BufReader::new(bytes);
    // Materials are not used (A4 scripts set materials from Lua), so `mtllib` resolves to
    // nothing rather than opening files.
    let loaded = tobj::load_obj_buf(&mut reader, &opts, |_| Ok(Default::default()));
    let models = match loaded {
        Ok((models, _)) => models,
        Err(e) => {
            let (line, message) = locate_error(bytes, &e);
            return Err(fail(line, message));
        }
    };
    let mut mesh = TriangleMesh::default();
    for m in &models {
        let base = mesh.positions.len() as u32;
        mesh.positions.extend(m.mesh.positions.chunks_exact(3).map(|p| Vec3::new(p[0], p[1], p[2])));
        mesh.triangles.extend(m.mesh.indices.chunks_exact(3).map(|t| [base + t[0], base + t[1], base + t[2]]));
    }
    if mesh.triangles.is_empty() {
        let lines = bytes.split(|&b| b == b'\n').count();
        return Err(fail(lines.max(1), "the file defines no faces (`f` lines)".into()));
    }
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        let line = nth_line_starting_with(bytes, "v", i).unwrap_or(1);
        return Err(fail(line, format!("vertex {} is not finite", i + 1)));
    }
    // Vertex normals only when every face corner names one: tobj makes up an index for a
    // corner without one (the previous corner's), which would shade with a wrong normal.
    let with_normals =
        models.iter().all(|m| !m.mesh.normals.is_empty() && m.mesh.normal_indices.len() == m.mesh.indices.len())
            && every_corner_has(bytes, 2);
    if with_normals {
        mesh = with_vertex_normals(&models, &mesh);
    }
    Ok((models, mesh))
}

/// Whether every `f` line's vertices all name the `part`th index (1: `v/vt`, 2: `v//vn`).
fn every_corner_has(bytes: &[u8], part: usize) -> bool {
    String::from_utf8_lossy(bytes).lines().all(|l| {
        let mut words = l.split_whitespace();
        words.next() != Some("f") || words.all(|w| w.split('/').nth(part).is_some_and(|n| !n.is_empty()))
    })
}

/// The mesh with one vertex per distinct (position, normal) pair of the file's corners,
/// so that normals are parallel to positions as [`TriangleMesh::normals`] wants. A file
/// with one normal per position keeps its vertices; one with per-face normals on shared
/// positions (hard edges) gets the position once per normal.
fn with_vertex_normals(models: &[tobj::Model], faceted: &TriangleMesh) -> TriangleMesh {
    let mut out = TriangleMesh::default();
    let mut index = std::collections::HashMap::new();
    let mut base = 0u32;
    for (mi, m) in models.iter().enumerate() {
        // A normal that is not finite counts as none: the face normal shades there.
        let normals: Vec<Vec3> = m
            .mesh
            .normals
            .chunks_exact(3)
            .map(|n| Vec3::new(n[0], n[1], n[2]))
            .map(|n| if n.is_finite() { n } else { Vec3::ZERO })
            .collect();
        let corners: Vec<u32> = m
            .mesh
            .indices
            .iter()
            .zip(&m.mesh.normal_indices)
            .map(|(&v, &n)| {
                *index.entry((base + v, mi, n)).or_insert_with(|| {
                    out.positions.push(faceted.positions[(base + v) as usize]);
                    out.normals.push(normals.get(n as usize).copied().unwrap_or(Vec3::ZERO));
                    (out.positions.len() - 1) as u32
                })
            })
            .collect();
        out.triangles.extend(corners.chunks_exact(3).map(|t| [t[0], t[1], t[2]]));
        base += (m.mesh.positions.len() / 3) as u32;
    }
    out
}

/// The 1-based line of the `n`th (0-based) line whose first word is `word`.
fn nth_line_starting_with(bytes: &[u8], word: &str, n: usize) -> Option<usize> {
    String::from_utf8_lossy(bytes)
        .lines()
        .enumerate()
        .filter(|(_, l)| l.split_whitespace().next() == Some(word))
        .nth(n)
        .map(|(i, _)| i + 1)
}

/// The file's logical lines, each with the number of its first physical line: tobj joins
/// lines ending in a backslash, so both re-readers of a file do too.
fn logical_lines(text: &str) -> impl Iterator<Item = (usize, String)> + '_ {
    let mut raw = text.lines().enumerate();
    std::iter::from_fn(move || {
        let (first, l) = raw.next()?;
        let mut line = String::new();
        let mut l = l;
        while let Some(stripped) = l.strip_suffix('\\') {
            line.push_str(stripped);
            line.push(' ');
            match raw.next() {
                Some((_, next)) => l = next,
                // A backslash on the last line continues nothing: that line is dropped.
                None => return None,
            }
        }
        line.push_str(l);
        Some((first + 1, line))
    })
}

/// Finds the first line that makes tobj fail, re-reading the file the way tobj does.
fn locate_error(bytes: &[u8], err: &tobj::LoadError) -> (usize, String) {
    let text = String::from_utf8_lossy(bytes);
    let (mut nv, mut nt, mut nn) = (0usize, 0usize, 0usize);
    let mut last = 1;
    for (line_no, line) in logical_lines(&text) {
        last = line_no;
        let mut words = line.split_whitespace();
        let Some(tag) = words.next() else { continue };
        let args: Vec<&str> = words.collect();
        let floats_ok = |min: usize, max: usize| {
            args.len() >= min && args.len() <= max && args.iter().all(|a| a.parse::<f32>().is_ok())
        };
        match tag {
            "v" => {
                if !floats_ok(3, 7) {
                    return (
                        line_no,
                        format!("a vertex (`v`) needs 3 numbers (optionally w or r g b), got `{}`", line.trim()),
                    );
                }
                nv += 1;
            }
            "vt" => {
                if !floats_ok(1, 3) {
                    return (
                        line_no,
                        format!("a texture coordinate (`vt`) needs 1 to 3 numbers, got `{}`", line.trim()),
                    );
                }
                nt += 1;
            }
            "vn" => {
                if !floats_ok(3, 3) {
                    return (line_no, format!("a normal (`vn`) needs 3 numbers, got `{}`", line.trim()));
                }
                nn += 1;
            }
            "f" => {
                if !args.is_empty() && args.len() < 3 {
                    continue; // Points and lines are ignored, as tobj does.
                }
                for a in &args {
                    if let Err(m) = check_face_vertex(a, nv, nt, nn) {
                        return (line_no, format!("face vertex `{a}`: {m}"));
                    }
                }
                if args.is_empty() {
                    return (line_no, "a face (`f`) with no vertices".into());
                }
            }
            _ => {}
        }
    }
    (last, format!("cannot parse the file: {err}"))
}

/// Checks one `v`, `v/vt`, `v//vn` or `v/vt/vn` reference against the counts so far.
fn check_face_vertex(token: &str, nv: usize, nt: usize, nn: usize) -> std::result::Result<(), String> {
    let parts: Vec<&str> = token.split('/').collect();
    if parts.len() > 3 {
        return Err("expected v, v/vt, v//vn or v/vt/vn".into());
    }
    let check = |s: &str, count: usize, what: &str, required: bool| -> std::result::Result<(), String> {
        if s.is_empty() {
            return if required { Err(format!("missing {what} index")) } else { Ok(()) };
        }
        let i: isize = s.parse().map_err(|_| format!("`{s}` is not a whole number"))?;
        let ok = if i > 0 { i as usize <= count } else { i < 0 && i.unsigned_abs() <= count };
        if ok {
            Ok(())
        } else {
            Err(format!("{what} index {i} is out of range: {count} defined before this line"))
        }
    };
    check(parts[0], nv, "vertex", true)?;
    if let Some(t) = parts.get(1) {
        check(t, nt, "texture coordinate", false)?;
    }
    if let Some(n) = parts.get(2) {
        check(n, nn, "normal", false)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logical_lines_join_backslashes_and_keep_the_first_line_number() {
        let lines: Vec<(usize, String)> = logical_lines("v 1 \\\n2 3\nf 1 2 3\n\ng a\\").collect();
        assert_eq!(lines, vec![(1, "v 1  2 3".to_string()), (3, "f 1 2 3".to_string()), (4, String::new())]);
    }

    fn parse(s: &str) -> Result<TriangleMesh> {
        parse_obj(Path::new("t.obj"), s.as_bytes())
    }

    #[test]
    fn polygons_slashes_and_negative_indices() {
        let m = parse(
            "# a quad and a pentagon\no a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n\
             f 1/1/1 2/1/1 3/1/1 4/1/1\ng b\nv 2 0 0\nf -1//1 -2//1 -3//1\nf 1 2 3 4 5\n",
        )
        .unwrap();
        assert_eq!(m.triangles.len(), 2 + 1 + 3);
        for t in &m.triangles {
            for &i in t {
                assert!((i as usize) < m.positions.len());
            }
        }
    }

    #[test]
    fn vertex_normals_are_kept_per_corner_and_only_when_every_corner_has_one() {
        // Two triangles sharing an edge, each corner with its own face's normal on one
        // side and a shared normal on the edge: the shared edge keeps one vertex per
        // distinct normal.
        let m = parse(
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvn 0 0 1\nvn 0 0.6 0.8\n\
             f 1//1 2//1 3//2\nf 2//1 4//1 3//2\n",
        )
        .unwrap();
        assert!(m.is_smooth());
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.normals.len(), 4);
        m.validate().unwrap();
        let n = m.shading_normal(0, 0.0, 1.0);
        assert!((n - Vec3::new(0.0, 0.6, 0.8)).length() < 1e-6, "{n}");
        // A face without normals makes the whole file faceted.
        let m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\nf 1 2 3\n").unwrap();
        assert!(!m.is_smooth());
        let m = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        assert!(!m.is_smooth());
    }

    #[test]
    fn surfaces_keep_texture_coordinates_and_each_triangles_groups_and_material() {
        let s = parse_obj_surface(
            Path::new("t.obj"),
            b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 0.5 0\nvt 0.5 1\nvt 0 1\n\
              o head\ng scalp crown\nusemtl hair\nf 1/1 2/2 3/3 4/4\ng face\nf 1/1 2/2 3/3\n",
        )
        .unwrap();
        assert_eq!(s.mesh.triangles.len(), 3);
        assert_eq!(s.texcoords.len(), 3);
        assert_eq!(s.texcoords[0], [[0.0, 0.0], [0.5, 0.0], [0.5, 1.0]]);
        let names = |t: usize| s.labels[s.label_of[t] as usize].join(" ");
        assert_eq!(names(0), "crown hair head scalp");
        assert_eq!(names(1), "crown hair head scalp");
        assert_eq!(names(2), "face hair head");
        // A face without texture coordinates: none are kept.
        let s = parse_obj_surface(Path::new("t.obj"), b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf 1 2 3\n")
            .unwrap();
        assert!(s.texcoords.is_empty());
        assert_eq!(s.label_of, vec![0, 0]);
        assert_eq!(s.labels, vec![Vec::<String>::new()]);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap_err().to_string();
        assert!(e.starts_with("t.obj:4:"), "{e}");
        assert!(e.contains("out of range"), "{e}");
        let e = parse("v 0 0 0\nv 1 zero 0\n").unwrap_err().to_string();
        assert!(e.starts_with("t.obj:2:"), "{e}");
        let e = parse("v 0 0 0\n").unwrap_err().to_string();
        assert!(e.contains("no faces"), "{e}");
    }
}
