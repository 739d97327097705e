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
    Ok(mesh)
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

/// Finds the first line that makes tobj fail, re-reading the file the way tobj does.
fn locate_error(bytes: &[u8], err: &tobj::LoadError) -> (usize, String) {
    let text = String::from_utf8_lossy(bytes);
    let (mut nv, mut nt, mut nn) = (0usize, 0usize, 0usize);
    let mut last = 1;
    let mut logical = String::new();
    let mut start_line = 0;
    for (i, raw) in text.lines().enumerate() {
        // tobj joins lines ending in a backslash, so do we.
        if logical.is_empty() {
            start_line = i + 1;
        }
        if let Some(stripped) = raw.strip_suffix('\\') {
            logical.push_str(stripped);
            logical.push(' ');
            continue;
        }
        logical.push_str(raw);
        let line = std::mem::take(&mut logical);
        let line_no = start_line;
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
