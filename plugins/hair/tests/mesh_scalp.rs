//! Mesh scalps: follicles spread by area over an OBJ's triangles where a mask says so.

mod support;

use grsh_engine::glam::DVec3;
use grsh_engine::{ParamArg, ParamSet, ParamValue};
use grsh_hair::{grow, param_specs, HairSpec};
use support::func;

/// The cube [-1, 1]³ as an OBJ file (12 triangles, outward faces).
fn cube_obj() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("grsh-scalp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("cube.obj");
    let mut text = String::new();
    for z in [-1, 1] {
        for y in [-1, 1] {
            for x in [-1, 1] {
                text += &format!("v {x} {y} {z}\n");
            }
        }
    }
    // Vertex i+1 is (x, y, z) with bits x = i&1, y = i&2, z = i&4.
    for f in ["1 3 4 2", "5 6 8 7", "1 2 6 5", "3 7 8 4", "1 5 7 3", "2 4 8 6"] {
        text += &format!("f {f}\n");
    }
    std::fs::write(&path, text).unwrap();
    path
}

fn on_cube(p: DVec3) -> f64 {
    // Distance from the cube's surface for a point on or near it.
    let q = p.abs();
    (q.max_element() - 1.0).abs()
}

#[test]
fn follicles_lie_on_the_mesh_where_the_mask_is_positive_at_the_asked_density() {
    let path = cube_obj();
    let mask = func("mask", |a, out| {
        out.push(if a[0] > 0.0 { 1.0 } else { -1.0 });
        Ok(())
    });
    let params = ParamSet::check(
        &param_specs(),
        vec![
            ("scalp".to_string(), ParamArg::Value(ParamValue::Text(path.display().to_string()))),
            ("mask".to_string(), ParamArg::Function(mask)),
            ("density".to_string(), ParamArg::Value(ParamValue::Number(500.0))),
            ("collision".to_string(), ParamArg::Value(ParamValue::Bool(false))),
            ("length".to_string(), ParamArg::Value(ParamValue::Number(0.3))),
        ],
    )
    .unwrap();
    let (spec, fields) = HairSpec::from_params(&params).unwrap();
    let scalp = spec.scalp.clone().unwrap();
    assert!((scalp.area - 24.0).abs() < 1e-9);
    // The mask keeps x > 0: the +x face (area 4) and half of four others (area 8).
    let n = scalp.follicles.len() as f64;
    assert!((n / (500.0 * 12.0) - 1.0).abs() < 0.05, "{n} follicles for 6000 asked");
    for f in &scalp.follicles {
        let p = spec.centre + f.offset;
        assert!(on_cube(p) < 1e-5, "follicle {p} is off the mesh");
        assert!(p.x > 0.0, "follicle {p} where the mask is negative");
        // The normal is the face's, outward.
        assert!((f.normal.abs().max_element() - 1.0).abs() < 1e-6 && f.normal.dot(p) > 0.0, "{:?}", f.normal);
    }
    let strands = grow(&spec, &fields, &[]).unwrap();
    assert_eq!(strands.len(), scalp.follicles.len());
    for s in 0..strands.len() {
        let root = strands.strand(s)[0];
        assert!(on_cube(root) < 1e-5 && root.x > 0.0);
        // Strands leave the surface outwards (within the pore angle of the normal).
        let first = strands.strand(s)[1] - root;
        assert!(first.dot(strands.follicles[s].normal) > 0.0);
    }
    let e = ParamSet::check(
        &param_specs(),
        vec![("scalp".to_string(), ParamArg::Value(ParamValue::Text("/no/such/head.obj".into())))],
    )
    .map(|p| HairSpec::from_params(&p).err().unwrap().to_string())
    .unwrap();
    assert!(e.contains("`scalp`") && e.contains("head.obj"), "{e}");
}

/// The square [0, 2] × [0, 1] in z = 0 (normal +z) as two groups of two triangles: the
/// left half `left` with material `skin`, the right half `right` with material `hair`.
/// Texture coordinates run backwards along x (u = 1 − x/2), so they differ from any
/// triangle's barycentric coordinates.
fn halves_obj() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("grsh-scalp-groups-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("halves.obj");
    let mut text = String::from("mtllib halves.mtl\n");
    for x in [0, 1, 2] {
        for y in [0, 1] {
            text += &format!("v {x} {y} 0\nvt {} {y}\n", 1.0 - x as f64 / 2.0);
        }
    }
    // Vertex (and texture coordinate) 2x + y + 1 is (x, y).
    text += "g left\nusemtl skin\nf 1/1 3/3 4/4 2/2\ng right\nusemtl hair\nf 3/3 5/5 6/6 4/4\n";
    std::fs::write(&path, text).unwrap();
    path
}

fn scalp_params(path: &std::path::Path, extra: Vec<(&str, ParamArg)>) -> grsh_engine::Result<ParamSet> {
    let mut args = vec![
        ("scalp".to_string(), ParamArg::Value(ParamValue::Text(path.display().to_string()))),
        ("density".to_string(), ParamArg::Value(ParamValue::Number(4000.0))),
        ("collision".to_string(), ParamArg::Value(ParamValue::Bool(false))),
        ("length".to_string(), ParamArg::Value(ParamValue::Number(0.1))),
    ];
    args.extend(extra.into_iter().map(|(k, v)| (k.to_string(), v)));
    ParamSet::check(&param_specs(), args)
}

#[test]
fn the_mask_gets_the_objs_texture_coordinates() {
    let path = halves_obj();
    // u = 1 − x/2: the mask keeps u > 0.75, which is x < 0.5, a quarter of the square.
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let log = seen.clone();
    let mask = func("mask", move |a, out| {
        log.lock().unwrap().push([a[0], a[1], a[3], a[4]]);
        out.push(if a[3] > 0.75 { 1.0 } else { 0.0 });
        Ok(())
    });
    let params = scalp_params(&path, vec![("mask", ParamArg::Function(mask))]).unwrap();
    let (spec, _) = HairSpec::from_params(&params).unwrap();
    let scalp = spec.scalp.clone().unwrap();
    let n = scalp.follicles.len() as f64;
    assert!((n / (4000.0 * 0.5) - 1.0).abs() < 0.05, "{n} follicles for 2000 asked");
    for f in &scalp.follicles {
        let p = spec.centre + f.offset;
        assert!(p.x < 0.5 + 1e-9, "follicle {p} where u <= 0.75");
    }
    // Every candidate's (u, v) is its point's texture coordinates: (1 − x/2, y).
    let seen = seen.lock().unwrap();
    assert!(seen.len() > 7000, "{} candidates", seen.len());
    for [x, y, u, v] in seen.iter() {
        assert!((u - (1.0 - x / 2.0)).abs() < 1e-5 && (v - y).abs() < 1e-5, "({x}, {y}) got u, v = {u}, {v}");
    }
}

#[test]
fn groups_choose_faces_by_obj_group_or_material() {
    let path = halves_obj();
    for (groups, left, right) in [("left", true, false), ("hair", false, true), ("skin right", true, true)] {
        let params = scalp_params(&path, vec![("groups", ParamArg::Value(ParamValue::Text(groups.into())))]).unwrap();
        let (spec, _) = HairSpec::from_params(&params).unwrap();
        let scalp = spec.scalp.clone().unwrap();
        let asked = 4000.0 * (left as u8 + right as u8) as f64;
        let n = scalp.follicles.len() as f64;
        // Density stays strands per unit of area, over the chosen faces only.
        assert!((n / asked - 1.0).abs() < 0.05, "groups = {groups:?}: {n} follicles for {asked} asked");
        for f in &scalp.follicles {
            let x = (spec.centre + f.offset).x;
            assert!(if x < 1.0 { left } else { right }, "groups = {groups:?}: a follicle at x = {x}");
        }
    }
    // A name the file does not have lists the names it has.
    let params = scalp_params(&path, vec![("groups", ParamArg::Value(ParamValue::Text("scalp".into())))]).unwrap();
    let e = HairSpec::from_params(&params).map(drop).unwrap_err().to_string();
    assert!(e.contains("`groups` \"scalp\"") && e.contains("hair, left, right, skin"), "{e}");
}
