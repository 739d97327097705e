//! The hair primitive through the real shell: the seed's three script functions with
//! their conventions, errors that name the function, the follicle and what came back,
//! strand export in world coordinates, and reproducibility.

mod common;

use common::*;

/// A small groom; `extra` is spliced into the parameter table.
fn groom(extra: &str) -> String {
    format!(
        "hair = gr.hair('hair', {{radii = {{0.9, 1.1, 1.0}}, density = 60, segments = 8, length = 0.5, {extra}}})\n"
    )
}

#[test]
fn field_functions_get_the_documented_arguments() {
    let s = Scratch::new("conv");
    // The script checks the conventions itself and fails loudly if they do not hold:
    // (fx, fy, fz) = (rx sinθ sinφ, ry cosθ, rz sinθ cosφ) with θ from +y and φ from +z.
    s.write(
        "conv.lua",
        &format!(
            "local rx, ry, rz = 0.9, 1.1, 1.0
calls = {{length = 0, force = 0, clip = 0}}
local function check(theta, phi, fx, fy, fz)
  assert(theta >= 0 and theta <= math.pi, 'theta out of range ' .. theta)
  local ex, ey, ez = rx * math.sin(theta) * math.sin(phi), ry * math.cos(theta), rz * math.sin(theta) * math.cos(phi)
  assert(math.abs(fx - ex) + math.abs(fy - ey) + math.abs(fz - ez) < 1e-9,
         string.format('follicle (%g, %g, %g) is not at theta %g phi %g', fx, fy, fz, theta, phi))
end
function len(theta, phi, fx, fy, fz) check(theta, phi, fx, fy, fz); calls.length = calls.length + 1; return 0.5 end
function frc(theta, phi, fx, fy, fz, x, y, z) check(theta, phi, fx, fy, fz); calls.force = calls.force + 1; return {{0, -1, 0}} end
function clp(theta, phi, fx, fy, fz) check(theta, phi, fx, fy, fz); calls.clip = calls.clip + 1; return {{}} end
{}
local st = hair:stats()
assert(calls.length == st.strands, 'length called ' .. calls.length .. ' times for ' .. st.strands .. ' strands')
assert(calls.force == st.strands * 8, 'force called ' .. calls.force .. ' times')
assert(calls.clip == st.strands)
print(st.strands)
",
            groom("length = 'len', force = frc, clip = clp")
        ),
    );
    let out = run_ok(s.path(), &["conv.lua"]);
    let strands: f64 = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
    assert!(strands > 100.0, "{strands} strands");
}

fn fails_with(script: &str, fragments: &[&str]) {
    let s = Scratch::new("hairerr");
    s.write("bad.lua", script);
    let stderr = run_fail(s.path(), &["bad.lua"]);
    for f in fragments {
        assert!(stderr.contains(f), "stderr should contain `{f}`:\n{stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn bad_field_returns_name_function_follicle_and_value() {
    let bad = |body: &str, fragments: &[&str]| {
        fails_with(
            &format!(
                "function bad_force(theta, phi, fx, fy, fz, x, y, z)\n  {body}\nend\n{}",
                groom("force = bad_force")
            ),
            fragments,
        )
    };
    bad("return nil", &["bad.lua:4:", "bad_force", "force", "theta", "phi", "returned nil"]);
    bad("return 'down'", &["bad_force", "returned string \"down\""]);
    bad("return {0, -1}", &["bad_force", "a table with 2 array entries"]);
    bad("return {0, 0/0, 0}", &["bad_force", "NaN"]);
    bad("return {0, math.huge, 0}", &["bad_force", "inf"]);
    bad("error('the comb broke')", &["bad_force", "the comb broke", "stack traceback", "bad.lua:2"]);
    fails_with(
        &format!("function bad_len() return -1 end\n{}", groom("length = bad_len")),
        &["bad_len", "length", "theta", "-1"],
    );
    fails_with(
        &format!("function planes() return {{ {{{{0, 0, 0}}, {{0, 0, 0}}}} }} end\n{}", groom("clip = planes")),
        &["planes", "zero vector"],
    );
}

#[test]
fn bad_parameters_are_clear() {
    fails_with(&groom("lenght = 2"), &["unknown parameter `lenght`", "valid parameters are:", "length"]);
    fails_with(&groom("force = 'no_such_function'"), &["`no_such_function` names no global function"]);
    fails_with(&groom("segments = 0"), &["segments"]);
    fails_with("hair = gr.hair('h', {density = 0})\n", &["density"]);
    fails_with("hair = gr.hair('h', {density = 1e12})\n", &["max_strands"]);
}

#[test]
fn strands_export_in_world_coordinates_and_reproducibly() {
    let s = Scratch::new("export");
    let script = |seed: u32, file: &str| {
        format!(
            "root = gr.node('root')\nhead = gr.node('head')\nhead:translate(10, 0, 0)\nroot:add_child(head)\n{}head:add_child(hair)\nhair:write_strands('{file}')\n",
            groom(&format!("seed = {seed}"))
        )
    };
    s.write("a.lua", &script(1, "a.txt"));
    s.write("b.lua", &script(1, "b.txt"));
    s.write("c.lua", &script(2, "c.txt"));
    for f in ["a.lua", "b.lua", "c.lua"] {
        run_ok(s.path(), &["--quiet", f]);
    }
    let a = std::fs::read_to_string(s.path().join("a.txt")).unwrap();
    let b = std::fs::read_to_string(s.path().join("b.txt")).unwrap();
    let c = std::fs::read_to_string(s.path().join("c.txt")).unwrap();
    assert_eq!(a, b, "the same script and seed must give byte-identical strands");
    assert_ne!(a, c, "another seed must give other strands");
    // Mitsuba's curve format: `x y z radius` per point, a blank line between strands.
    let strands: Vec<&str> = a.split("\n\n").collect();
    assert!(strands.len() > 100);
    for strand in &strands {
        let points: Vec<Vec<f64>> = strand
            .lines()
            .map(|l| l.split(' ').map(|w| w.parse::<f64>().unwrap_or_else(|_| panic!("bad line `{l}`"))).collect())
            .collect();
        assert_eq!(points.len(), 9, "8 segments give 9 points");
        for p in &points {
            assert_eq!(p.len(), 4);
            // The head node moved the scalp to x = 10.
            assert!(p[0] > 8.0 && p[0] < 12.0, "x = {} is not in world coordinates", p[0]);
            assert!(p[3] > 0.0);
        }
    }
}

#[test]
fn a_scene_with_hair_renders() {
    let s = Scratch::new("render");
    s.write(
        "scene.lua",
        &format!(
            "root = gr.node('root')\n{}root:add_child(hair)\ngr.render(root, 'hair.png', 64, 48, {{0, 0, 5}}, {{0, 0, -1}}, {{0, 1, 0}}, 40, {{0.3, 0.3, 0.3}}, {{gr.light({{2, 4, 5}}, {{1, 1, 1}}, {{1, 0, 0}})}})\n",
            groom("")
        ),
    );
    run_ok(s.path(), &["--quiet", "scene.lua"]);
    let png = Png::read(&s.path().join("hair.png"));
    assert_eq!((png.width, png.height), (64, 48));
}
