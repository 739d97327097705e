//! Hair files through the real shell: a groom grown with `gr.hair`, written in every
//! format by `node:write_strands` (the extension chooses), read back with `gr.curves`,
//! and compared point by point; cyHair checked against its byte layout by a reader of
//! this test's own, USD opened (and written) with Pixar's `usd-core` where it is installed.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;

/// A small groom, scaled and moved so that world space differs from object space.
const GROOM: &str = "hair = gr.hair('hair', {radii = {0.9, 1.1, 1.0}, density = 40, segments = 6, length = 0.5,
                         colour = {0.5, 0.25, 0.125}, alpha = 0.75, radius = 0.01, seed = 3})
hair:scale(2, 2, 2)
hair:translate(0.25, -1.5, 0.125)
";

/// Mitsuba text: strands of (x, y, z, radius).
fn read_mitsuba(path: &Path) -> Vec<Vec<[f64; 4]>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut strands = vec![Vec::new()];
    for line in text.lines() {
        let line = line.split('#').next().unwrap().trim();
        if line.is_empty() {
            if !strands.last().unwrap().is_empty() {
                strands.push(Vec::new());
            }
            continue;
        }
        let v: Vec<f64> = line.split_whitespace().map(|w| w.parse().unwrap()).collect();
        assert_eq!(v.len(), 4, "{}: {line}", path.display());
        strands.last_mut().unwrap().push([v[0], v[1], v[2], v[3]]);
    }
    if strands.last().unwrap().is_empty() {
        strands.pop();
    }
    strands
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-6 * scale.max(a.abs()).max(b.abs())
}

fn assert_same_strands(what: &str, want: &[Vec<[f64; 4]>], got: &[Vec<[f64; 4]>]) {
    assert_eq!(want.len(), got.len(), "{what}: strand count");
    for (s, (a, b)) in want.iter().zip(got).enumerate() {
        assert_eq!(a.len(), b.len(), "{what}: points of strand {s}");
        for (k, (p, q)) in a.iter().zip(b).enumerate() {
            let scale = p[..3].iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for i in 0..3 {
                assert!(close(p[i], q[i], scale), "{what}: strand {s} point {k}: {p:?} vs {q:?}");
            }
            assert!(close(p[3], q[3], 0.0), "{what}: strand {s} point {k} radius: {} vs {}", p[3], q[3]);
        }
    }
}

#[test]
fn every_format_round_trips_through_gr_curves() {
    let s = Scratch::new("strands-rt");
    s.write(
        "rt.lua",
        &format!(
            "{GROOM}
hair:write_strands('ref.txt')
local st = hair:stats()
assert(math.type(st.strands) == 'integer' and math.type(st.segments) == 'integer', 'counts must be integers')
assert(math.type(st.seconds) == 'float', 'times are floats')
for _, ext in ipairs({{'hair', 'usda', 'obj', 'curves'}}) do
  hair:write_strands('g.' .. ext)
  local back = gr.curves('back_' .. ext, 'g.' .. ext)
  local bs = back:stats()
  assert(bs.strands == st.strands, ext .. ': ' .. bs.strands .. ' strands, grown ' .. st.strands)
  assert(bs.segments == st.segments, ext .. ': segments')
  assert(bs.points == st.segments + st.strands, ext .. ': points')
  assert(math.type(bs.points) == 'integer')
  -- The read node is in its own object space: written again, it is the same file.
  back:write_strands('back_' .. ext .. '.txt')
  back:write_strands('again.' .. ext)
end
hair:write_strands('g.pbrt')
print(st.strands, st.segments)
"
        ),
    );
    let out = run_ok(s.path(), &["--quiet", "rt.lua"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let counts: Vec<usize> = stdout.split_whitespace().map(|w| w.parse().unwrap()).collect();
    let (strands, segments) = (counts[0], counts[1]);
    assert!(strands > 50, "{strands} strands");

    let want = read_mitsuba(&s.path().join("ref.txt"));
    assert_eq!(want.len(), strands);
    // World space: the node's scale and translation were applied (radius 0.01 × 2).
    assert!(want.iter().flatten().all(|p| (p[3] - 0.02).abs() < 1e-7), "radii should be scaled by 2");
    for ext in ["hair", "usda", "obj", "curves"] {
        let got = read_mitsuba(&s.path().join(format!("back_{ext}.txt")));
        assert_same_strands(ext, &want, &got);
        // Colour and alpha too, where the format has them: a second write of what was read
        // is the same file, byte for byte.
        let first = std::fs::read(s.path().join(format!("g.{ext}"))).unwrap();
        let again = std::fs::read(s.path().join(format!("again.{ext}"))).unwrap();
        assert!(first == again, "{ext}: writing what was read back should give the same file");
    }

    // cyHair, by this test's own reader of the byte layout.
    let cy = CyHair::parse(&std::fs::read(s.path().join("g.hair")).unwrap());
    assert_eq!(cy.strands.len(), strands);
    assert_same_strands("cyHair bytes", &want, &cy.strands);
    assert_eq!(cy.flags & 0b11111, 0b11111, "segments, points, thickness, transparency and colour arrays");
    for (c, t) in cy.colours.iter().zip(&cy.transparency) {
        assert!((c[0] - 0.5).abs() < 1e-6 && (c[1] - 0.25).abs() < 1e-6 && (c[2] - 0.125).abs() < 1e-6, "{c:?}");
        assert!((t - 0.25).abs() < 1e-6, "transparency {t} for alpha 0.75");
    }

    // USD: the colour and opacity are in the file.
    let usda = std::fs::read_to_string(s.path().join("g.usda")).unwrap();
    assert!(usda.starts_with("#usda 1.0"), "{}", &usda[..usda.len().min(200)]);
    assert!(usda.contains("def BasisCurves") && usda.contains("primvars:displayColor"), "{usda:.400}");
    assert!(usda.contains("primvars:displayOpacity"), "the strands are not opaque");

    // pbrt: one curve shape per strand (radii are constant) and a hair material.
    let pbrt = std::fs::read_to_string(s.path().join("g.pbrt")).unwrap();
    assert_eq!(pbrt.matches("Material \"hair\"").count(), 1, "{pbrt:.600}");
    assert_eq!(pbrt.matches("Shape \"curve\"").count(), strands, "{pbrt:.600}");
    assert!(pbrt.contains("\"rgb color\" [ 0.5 0.25 0.125 ]"), "the strands' colour is the fibre colour: {pbrt:.600}");
    let _ = segments;
}

/// A cyHair file as its published layout says, read without the project's code.
struct CyHair {
    flags: u32,
    strands: Vec<Vec<[f64; 4]>>,
    transparency: Vec<f32>,
    colours: Vec<[f32; 3]>,
}

impl CyHair {
    fn parse(b: &[u8]) -> CyHair {
        assert!(b.len() >= 128, "a cyHair header is 128 bytes");
        assert_eq!(&b[0..4], b"HAIR");
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        let f32_at = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        let (n_strands, n_points, flags, default_segments) =
            (u32_at(4) as usize, u32_at(8) as usize, u32_at(12), u32_at(16) as usize);
        let default_thickness = f32_at(20);
        let mut o = 128;
        let segments: Vec<usize> = if flags & 1 != 0 {
            let v = (0..n_strands).map(|i| u16::from_le_bytes([b[o + 2 * i], b[o + 2 * i + 1]]) as usize).collect();
            o += 2 * n_strands;
            v
        } else {
            vec![default_segments; n_strands]
        };
        assert_eq!(segments.iter().map(|s| s + 1).sum::<usize>(), n_points, "points per strand add up");
        assert!(flags & 2 != 0, "a points array");
        let points: Vec<[f32; 3]> = (0..n_points).map(|i| [0, 1, 2].map(|k| f32_at(o + 12 * i + 4 * k))).collect();
        o += 12 * n_points;
        let thickness: Vec<f32> = if flags & 4 != 0 {
            let v = (0..n_points).map(|i| f32_at(o + 4 * i)).collect();
            o += 4 * n_points;
            v
        } else {
            vec![default_thickness; n_points]
        };
        let mut transparency = Vec::new();
        if flags & 8 != 0 {
            transparency = (0..n_points).map(|i| f32_at(o + 4 * i)).collect();
            o += 4 * n_points;
        }
        let mut colours = Vec::new();
        if flags & 16 != 0 {
            colours = (0..n_points).map(|i| [0, 1, 2].map(|k| f32_at(o + 12 * i + 4 * k))).collect();
            o += 12 * n_points;
        }
        assert_eq!(o, b.len(), "the arrays fill the file exactly");
        let mut strands = Vec::new();
        let mut i = 0;
        for s in segments {
            let strand = (i..i + s + 1)
                .map(|k| {
                    let p = points[k];
                    [f64::from(p[0]), f64::from(p[1]), f64::from(p[2]), f64::from(thickness[k]) / 2.0]
                })
                .collect();
            strands.push(strand);
            i += s + 1;
        }
        CyHair { flags, strands, transparency, colours }
    }
}

/// A cyHair file of two strands with a colour per point, written by the layout alone.
fn cyhair_bytes() -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(b"HAIR");
    for v in [2u32, 5, 0b10111, 0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in [1.0f32, 0.0, 1.0, 1.0, 1.0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.resize(128, 0);
    for s in [2u16, 1] {
        b.extend_from_slice(&s.to_le_bytes());
    }
    let points = [[0.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 2.0, 0.5], [1.0, 0.0, 0.0], [1.0, 1.5, 0.0]];
    for p in points {
        for v in p {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    for t in [0.2f32, 0.1, 0.05, 0.3, 0.3] {
        b.extend_from_slice(&t.to_le_bytes());
    }
    let colours = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.5, 0.5, 0.5], [0.5, 0.5, 0.5]];
    for c in colours {
        for v in c {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b
}

/// A cyHair file whose second strand is a single point (zero segments, which cyHair
/// allows and the reader keeps).
fn cyhair_with_a_one_point_strand() -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(b"HAIR");
    // Two strands, four points, segments and points arrays, no defaults used.
    for v in [2u32, 4, 0b00011, 0] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in [0.05f32, 0.0, 1.0, 0.6, 0.4] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.resize(128, 0);
    for s in [2u16, 0] {
        b.extend_from_slice(&s.to_le_bytes());
    }
    for p in [[0.0f32, -0.5, 0.0], [0.0, 0.0, 0.1], [0.1, 0.5, 0.0], [0.3, 0.0, 0.0]] {
        for v in p {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b
}

/// Every way hair is lit and drawn takes a strand of one point: the CPU-lit seed model
/// (which once took its tangent from the point before it, out of bounds), the GPU fibre
/// model, and the path tracer.
#[test]
fn a_strand_of_one_point_renders_with_every_strand_shader() {
    let s = Scratch::new("strands-one-point");
    std::fs::write(s.path().join("one.hair"), cyhair_with_a_one_point_strand()).unwrap();
    s.write(
        "one.lua",
        "local c = gr.curves('c', 'one.hair')
assert(c:stats().strands == 2 and c:stats().points == 4, 'both strands kept')
for name, o in pairs({['seed.png'] = {strand_shader = 'seed'}, ['fibre.png'] = {},
                      ['path.png'] = {renderer = 'path', samples = 4}}) do
  gr.render(c, name, 32, 32, {0, 0, 3}, {0, 0, -1}, {0, 1, 0}, 40, {0.2, 0.2, 0.2},
            {gr.light({1, 2, 3}, {1, 1, 1}, {1, 0, 0})}, o)
end
",
    );
    run_ok(s.path(), &["--quiet", "one.lua"]);
    for name in ["seed.png", "fibre.png", "path.png"] {
        assert!(s.path().join(name).is_file(), "{name} was not written");
    }
}

#[test]
fn a_foreign_cyhair_file_is_read_and_recolouring_replaces_its_point_colours() {
    let s = Scratch::new("strands-cy");
    std::fs::write(s.path().join("two.hair"), cyhair_bytes()).unwrap();
    s.write(
        "cy.lua",
        "local c = gr.curves('c', 'two.hair')
local st = c:stats()
assert(st.strands == 2 and st.points == 5 and st.segments == 3, 'stats')
c:write_strands('two.txt')
c:write_strands('kept.hair')
c:set_colour({0.25, 0.5, 1.0})
c:write_strands('recoloured.hair')
",
    );
    run_ok(s.path(), &["--quiet", "cy.lua"]);
    let txt = read_mitsuba(&s.path().join("two.txt"));
    let expect = [
        vec![[0.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.05], [0.0, 2.0, 0.5, 0.025]],
        vec![[1.0, 0.0, 0.0, 0.15], [1.0, 1.5, 0.0, 0.15]],
    ];
    assert_same_strands("two.hair", &expect, &txt);
    // Per-point colours travel through a read and a write...
    let kept = CyHair::parse(&std::fs::read(s.path().join("kept.hair")).unwrap());
    assert_eq!(kept.colours[..3], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    // ...and set_colour replaces them all.
    let re = CyHair::parse(&std::fs::read(s.path().join("recoloured.hair")).unwrap());
    assert!(re.colours.iter().all(|c| *c == [0.25, 0.5, 1.0]), "{:?}", re.colours);
}

#[test]
fn bad_hair_files_are_errors_naming_the_file_and_the_script_line() {
    let s = Scratch::new("strands-bad");
    let mut short = cyhair_bytes();
    short.truncate(150);
    std::fs::write(s.path().join("short.hair"), short).unwrap();
    s.write("bad.obj", "v 0 0 0\nv 1 0 0\nl 1 7\n");
    for (line, fragments) in [
        ("gr.curves('c', 'short.hair')", vec!["short.hair", "byte"]),
        ("gr.curves('c', 'missing.usda')", vec!["cannot find hair file `missing.usda`"]),
        ("gr.curves('c', 'g.pbrt')", vec!["pbrt files are written, not read"]),
        ("gr.curves('c', 'g.abc')", vec!["names no hair format", ".hair"]),
        ("gr.curves('c', 'bad.obj')", vec!["bad.obj:3"]),
        ("gr.curves('c', 'bad.obj', {radius = -1})", vec!["radius"]),
        ("gr.curves('c', 'bad.obj', {thickness = 1})", vec!["unknown key `thickness`"]),
    ] {
        s.write("bad.lua", &format!("local x = 1\n{line}\n"));
        let stderr = run_fail(s.path(), &["bad.lua"]);
        assert!(stderr.contains("bad.lua:2:"), "{line}: the script line: {stderr}");
        for f in fragments {
            assert!(stderr.contains(f), "{line}: stderr should contain `{f}`: {stderr}");
        }
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    s.write("w.lua", "hair = gr.hair('h', {density = 5, segments = 2})\nhair:write_strands('h.usdc')\n");
    let stderr = run_fail(s.path(), &["w.lua"]);
    assert!(stderr.contains("w.lua:2:") && stderr.contains(".usda"), "{stderr}");
}

/// The Python with Pixar's `usd-core` that scripts/setup.sh installs, if any.
fn usd_python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("GRSH_USD_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let home = std::env::var_os("HOME")?;
    let cache =
        std::env::var_os("XDG_CACHE_HOME").map(PathBuf::from).unwrap_or_else(|| Path::new(&home).join(".cache"));
    let p = cache.join("grsh/usd-venv/bin/python");
    p.is_file().then_some(p)
}

#[test]
fn usd_core_opens_the_written_usda() {
    let python = usd_python().filter(|p| {
        Command::new(p).args(["-c", "from pxr import Usd"]).output().map(|o| o.status.success()).unwrap_or(false)
    });
    let Some(python) = python else {
        let why = "Pixar's usd-core is not installed (scripts/setup.sh puts it in ~/.cache/grsh/usd-venv; \
                   GRSH_USD_PYTHON names another Python with it)";
        if std::env::var("CI").is_ok_and(|v| v == "true" || v == "1") {
            panic!("usd_core_opens_the_written_usda: {why}, and CI must run this check");
        }
        eprintln!("usd_core_opens_the_written_usda: skipped: {why}");
        return;
    };
    let s = Scratch::new("strands-usd");
    s.write("u.lua", &format!("{GROOM}hair:write_strands('g.usda')\nhair:write_strands('g.txt')\n"));
    run_ok(s.path(), &["--quiet", "u.lua"]);
    let want = read_mitsuba(&s.path().join("g.txt"));
    let check = r#"
import sys
from pxr import Usd, UsdGeom
stage = Usd.Stage.Open(sys.argv[1])
prim = stage.GetDefaultPrim()
curves = UsdGeom.BasisCurves(prim)
assert prim.GetTypeName() == "BasisCurves", prim.GetTypeName()
counts = curves.GetCurveVertexCountsAttr().Get()
points = curves.GetPointsAttr().Get()
widths = curves.GetWidthsAttr().Get()
print(len(counts), sum(counts), len(points), len(widths), curves.GetWidthsInterpolation(), min(widths), max(widths),
      curves.GetTypeAttr().Get())
"#;
    let out = Command::new(&python).args(["-c", check]).arg(s.path().join("g.usda")).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "usd-core failed: {}\n{stdout}", String::from_utf8_lossy(&out.stderr));
    let f: Vec<&str> = stdout.split_whitespace().collect();
    let n_points: usize = want.iter().map(Vec::len).sum();
    assert_eq!(f[0].parse::<usize>().unwrap(), want.len(), "{stdout}");
    assert_eq!(f[1].parse::<usize>().unwrap(), n_points, "{stdout}");
    assert_eq!(f[2].parse::<usize>().unwrap(), n_points, "{stdout}");
    assert_eq!(f[3].parse::<usize>().unwrap(), n_points, "{stdout}");
    assert_eq!(f[4], "vertex", "{stdout}");
    for w in [f[5], f[6]] {
        assert!((w.parse::<f64>().unwrap() - 0.04).abs() < 1e-6, "widths are diameters, 2 × 0.02: {stdout}");
    }
    assert_eq!(f[7], "linear", "{stdout}");

    // And the other way: a layer USD itself wrote, read by gr.curves.
    let author = r#"
import sys
from pxr import Usd, UsdGeom, Vt, Gf
stage = Usd.Stage.CreateNew(sys.argv[1])
UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
root = UsdGeom.Xform.Define(stage, "/groom")
root.AddTranslateOp().Set(Gf.Vec3d(1, 0, 0))
c = UsdGeom.BasisCurves.Define(stage, "/groom/hair")
c.CreateTypeAttr(UsdGeom.Tokens.linear)
c.CreateCurveVertexCountsAttr(Vt.IntArray([3, 2]))
c.CreatePointsAttr(Vt.Vec3fArray([(0, 0, 0), (0, 1, 0), (0, 2, 1), (2, 0, 0), (2, 0, 3)]))
c.CreateWidthsAttr(Vt.FloatArray([0.2, 0.1, 0.05, 0.3, 0.3]))
c.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
stage.GetRootLayer().Save()
"#;
    let out = Command::new(&python).args(["-c", author]).arg(s.path().join("py.usda")).output().unwrap();
    assert!(out.status.success(), "usd-core failed: {}", String::from_utf8_lossy(&out.stderr));
    s.write("r.lua", "gr.curves('c', 'py.usda'):write_strands('py.txt')\n");
    run_ok(s.path(), &["--quiet", "r.lua"]);
    let expect = [
        vec![[1.0, 0.0, 0.0, 0.1], [1.0, 1.0, 0.0, 0.05], [1.0, 2.0, 1.0, 0.025]],
        vec![[3.0, 0.0, 0.0, 0.15], [3.0, 0.0, 3.0, 0.15]],
    ];
    assert_same_strands("usd-core's layer", &expect, &read_mitsuba(&s.path().join("py.txt")));
}
