//! Bad input: every failure names what and where, exits with status 1, never panics,
//! and never leaves a partial image or overwrites a good one (or anything that is not an
//! output).

mod common;

use common::*;

/// A scene that renders quickly, to which a test appends one bad line.
const PRELUDE: &str = "\
red = gr.material({1, 0, 0}, {0, 0, 0}, 0)
root = gr.node('root')
ball = gr.sphere('ball')
ball:set_material(red)
root:add_child(ball)
light = gr.light({0, 5, 5}, {1, 1, 1}, {1, 0, 0})
";
const PRELUDE_LINES: usize = 6;

fn render_line(file: &str, w: &str) -> String {
    format!(
        "gr.render(root, '{file}', {w}, 8, {{0, 0, 5}}, {{0, 0, -1}}, {{0, 1, 0}}, 50, {{0.1, 0.1, 0.1}}, {{light}})\n"
    )
}

/// Runs `PRELUDE + line` and checks that stderr names `script.lua:<line>` and contains
/// every fragment.
fn check(line: &str, fragments: &[&str]) {
    let s = Scratch::new("err");
    s.write("script.lua", &format!("{PRELUDE}{line}\n"));
    let stderr = run_fail(s.path(), &["script.lua"]);
    let at = format!("script.lua:{}:", PRELUDE_LINES + 1);
    assert!(stderr.contains(&at), "`{line}`: stderr should name {at}\n{stderr}");
    for f in fragments {
        assert!(stderr.contains(f), "`{line}`: stderr should contain `{f}`\n{stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(s.files(), vec!["script.lua".to_string()], "`{line}` left files behind");
}

#[test]
fn missing_script() {
    let s = Scratch::new("missing");
    let stderr = run_fail(s.path(), &["nope.lua"]);
    assert!(stderr.contains("cannot read script nope.lua") && stderr.contains("No such file"), "{stderr}");
}

#[test]
fn syntax_error_names_file_and_line() {
    let s = Scratch::new("syntax");
    s.write("broken.lua", "x = 1\ny = = 2\n");
    let stderr = run_fail(s.path(), &["broken.lua"]);
    assert!(stderr.contains("broken.lua:2:"), "{stderr}");
    assert!(stderr.contains("syntax error"), "{stderr}");
}

#[test]
fn runtime_error_has_a_traceback() {
    let s = Scratch::new("raise");
    s.write("raise.lua", "local function f()\n  error('the scene is wrong')\nend\nf()\n");
    let stderr = run_fail(s.path(), &["raise.lua"]);
    assert!(stderr.contains("raise.lua:2: the scene is wrong"), "{stderr}");
    assert!(stderr.contains("stack traceback") && stderr.contains("raise.lua:4"), "{stderr}");
}

#[test]
fn wrong_arity_names_the_function() {
    check("gr.node()", &["gr.node expects 1 argument (name), got 0"]);
    check("gr.joint('j', {0, 0, 0})", &["gr.joint expects 3 arguments"]);
    check("gr.sphere('a', 'b')", &["gr.sphere expects 1 argument"]);
    check("gr.cube()", &["gr.cube expects 1 argument"]);
    check("gr.nh_sphere('s', {0, 0, 0})", &["gr.nh_sphere expects 3 arguments"]);
    check("gr.nh_box('b', {0, 0, 0})", &["gr.nh_box expects 3 arguments"]);
    check("gr.mesh('m')", &["gr.mesh expects 2 to 3 arguments (name, OBJ file name, options), got 1"]);
    check(
        "gr.material({1, 1, 1}, {0, 0, 0})",
        &["gr.material expects 3 arguments (kd {r, g, b}, ks {r, g, b}, shininess), got 2"],
    );
    check("gr.light({0, 0, 0}, {1, 1, 1})", &["gr.light expects 3 arguments"]);
    check("gr.render(root, 'x.png', 8, 8)", &["gr.render expects 10 to 11 arguments", "got 4"]);
    check("root:add_child()", &["node:add_child expects 1 argument"]);
    check("ball:set_material()", &["node:set_material expects 1 argument"]);
    check("root:translate(1, 2)", &["node:translate expects 3 arguments (x, y, z), got 2"]);
    check("root:scale({1, 2, 3})", &["node:scale expects 3 arguments"]);
    check("root:rotate('x')", &["node:rotate expects 2 arguments"]);
    check("root:render('x.png', 8, 8)", &["node:render expects 9 to 10 arguments"]);
}

#[test]
fn wrong_types_name_the_function_and_argument() {
    check("gr.node(42)", &["gr.node: argument 1 (name) must be a string, got number 42"]);
    check(
        "gr.joint('j', {0, 0}, {0, 0, 0})",
        &["gr.joint: argument 2 (x range {min, init, max}) must be a table of three numbers", "has 2"],
    );
    check("gr.sphere({})", &["gr.sphere: argument 1 (name) must be a string"]);
    check("gr.cube(true)", &["gr.cube: argument 1 (name) must be a string, got boolean true"]);
    check(
        "gr.nh_sphere('s', {0, 'a', 0}, 1)",
        &["gr.nh_sphere: argument 2 (centre {x, y, z})", "entry 2 is string \"a\""],
    );
    check("gr.nh_sphere('s', {0, 0, 0}, -1)", &["gr.nh_sphere: argument 3 (radius) must be a positive number"]);
    check("gr.nh_box('b', {0, 0, 0}, 'big')", &["gr.nh_box: argument 3 (size) must be a number"]);
    check("gr.mesh('m', 3)", &["gr.mesh: argument 2 (OBJ file name) must be a string, got number 3"]);
    check("gr.mesh('m', {{0,0,0},{1,0,0},{0,1,0}}, {{0,1,7}})", &["gr.mesh: argument 3", "face 1 entry 3 is number 7"]);
    check(
        "gr.material({1, 1}, {0, 0, 0}, 10)",
        &["gr.material: argument 1 (kd {r, g, b}) must be a table of three numbers"],
    );
    check("gr.material({1, 1, 1}, {0, 0, 0}, 'shiny')", &["gr.material: argument 3 (shininess) must be a number"]);
    check("gr.light({0, 0, 0}, 'white', {1, 0, 0})", &["gr.light: argument 2 (colour {r, g, b})"]);
    check("gr.light({0, 0, 0}, {1, 1, 1}, {0, 0, 0})", &["gr.light: argument 3 (falloff {c0, c1, c2})"]);
    check(
        &render_line("x.png", "'wide'"),
        &["gr.render: argument 3 (width) must be a whole number of at least 1, got string \"wide\""],
    );
    check(
        "gr.render(ball, 'x.png', 8, 8, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.1, 0.1, 0.1}, {red})",
        &["gr.render: argument 10 (lights {light, ...})", "entry 1 is a material"],
    );
    check(
        "gr.render(red, 'x.png', 8, 8, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.1, 0.1, 0.1}, {light})",
        &["gr.render: argument 1 (root node) must be a node, got a material"],
    );
    check(
        "gr.render(root, 'x.png', 8, 8, {0, 0, 5}, {0, 0, 0}, {0, 1, 0}, 50, {0.1, 0.1, 0.1}, {light})",
        &["gr.render: the view direction is the zero vector"],
    );
    check("root:add_child(red)", &["node:add_child: argument 1 (child node) must be a node, got a material"]);
    check("root:add_child(root)", &["would make a cycle"]);
    check("ball:set_material(light)", &["node:set_material: argument 1 (material) must be a material"]);
    check("root:set_material(red)", &["`root` is not a geometry node"]);
    check("root:translate(1, nil, 3)", &["node:translate: argument 2 (y) must be a number, got nil"]);
    check(
        "root:rotate('w', 10)",
        &["node:rotate: argument 1 (axis ('x', 'y', 'z' or {x, y, z})) must be 'x', 'y', 'z' or an axis {x, y, z}"],
    );
    check("root:rotate({0, 0, 0}, 10)", &["node:rotate: argument 1", "must be a non-zero axis"]);
    check("root:rotate({0, 1}, 10)", &["node:rotate: argument 1", "table of three numbers"]);
    check("root:reset_transform(1)", &["node:reset_transform"]);
    check("ball:set_colour({1, 0, 0})", &["node:set_colour: `ball` is a sphere, not hair"]);
    check("root:set_colour({1, 0, 0})", &["node:set_colour: `root` is not a geometry node"]);
    check(
        "gr.frame(root, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.1, 0.1, 0.1}, {light}, {mode = 'fast'})",
        &["gr.frame: argument 8", "mode 'preview', 'hair' or 'raytrace' (got 'fast')"],
    );
    check(
        "gr.frame(root, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.1, 0.1, 0.1}, {light}, {density = 2})",
        &["gr.frame:", "`density` must be in (0, 1], got 2"],
    );
    check(
        "gr.frame(root, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.1, 0.1, 0.1}, {light}, {colour = 1})",
        &["gr.frame:", "unknown option `colour` for renderer `hybrid`", "samples, seed"],
    );
    check("gr.frame(root, {0, 0, 5})", &["gr.frame"]);
    check(
        "gr.frame(root, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.1, 0.1, 0.1}, {light}):render(0, 8)",
        &["frame:render", "0x8"],
    );
    check("root:rotate('x', '10deg')", &["node:rotate: argument 2 (angle (degrees)) must be a number"]);
}

#[test]
fn unknown_functions_suggest_the_nearest() {
    check("s = gr.spehre('s')", &["gr.spehre does not exist; did you mean gr.sphere"]);
    check("m = gr.materal({1,1,1}, {0,0,0}, 1)", &["gr.materal does not exist; did you mean gr.material"]);
    check("root:rotat('x', 1)", &["nodes have no method `rotat`; did you mean node:rotate"]);
}

#[test]
fn nan_and_infinite_transforms_are_rejected() {
    check("root:translate(0/0, 0, 0)", &["node:translate: argument 1 (x) must be a finite number"]);
    check("root:scale(1, math.huge, 1)", &["node:scale: argument 2 (y) must be a finite number"]);
    check("root:rotate('y', -math.huge)", &["node:rotate: argument 2 (angle (degrees)) must be a finite number"]);
    check("gr.nh_sphere('s', {0, 0/0, 0}, 1)", &["finite"]);
    // Finite values that overflow when composed are caught when the scene is flattened.
    check(
        &format!("for i = 1, 40 do root:scale(1e10, 1e10, 1e10) end {}", render_line("x.png", "8").trim_end()),
        &["world transform is not finite"],
    );
}

#[test]
fn missing_and_malformed_obj_files() {
    check("m = gr.mesh('m', 'nowhere.obj')", &["gr.mesh: cannot find OBJ file `nowhere.obj`"]);
    let s = Scratch::new("obj");
    s.write("bad.obj", "# a triangle with a bad vertex\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n");
    s.write("nan.obj", "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n");
    s.write("script.lua", "m = gr.mesh('m', 'bad.obj')\n");
    let stderr = run_fail(s.path(), &["script.lua"]);
    assert!(
        stderr.contains("script.lua:1:") && stderr.contains("bad.obj:6:") && stderr.contains("out of range"),
        "{stderr}"
    );
    s.write("script.lua", "m = gr.mesh('m', 'nan.obj')\n");
    let stderr = run_fail(s.path(), &["script.lua"]);
    assert!(stderr.contains("nan.obj:2:"), "{stderr}");
}

#[test]
fn image_too_large_is_a_clear_error() {
    check(&render_line("huge.png", "1000000000"), &["too large", "1000000000 x 8"]);
}

#[test]
fn output_into_a_missing_folder() {
    check(&render_line("no/such/folder/x.png", "8"), &["cannot write image no/such/folder/x.png", "does not exist"]);
}

#[test]
fn a_failed_render_never_overwrites_a_good_png() {
    let s = Scratch::new("keep");
    s.write("good.lua", &format!("{PRELUDE}{}", render_line("out.png", "8")));
    run_ok(s.path(), &["--quiet", "good.lua"]);
    let before = std::fs::read(s.path().join("out.png")).unwrap();
    assert!(before.starts_with(b"\x89PNG"));
    s.write("bad.lua", &format!("{PRELUDE}{}", render_line("out.png", "1000000000")));
    let stderr = run_fail(s.path(), &["bad.lua"]);
    assert!(stderr.contains("too large"), "{stderr}");
    assert_eq!(std::fs::read(s.path().join("out.png")).unwrap(), before, "the good PNG was changed");
    assert_eq!(s.files(), vec!["bad.lua", "good.lua", "out.png"], "temporary files were left behind");
}

#[test]
fn the_extension_picks_the_format_and_an_unknown_one_is_refused() {
    let s = Scratch::new("formats");
    let names = ["a.png", "b.JPG", "c.jpeg", "d.exr", "e.hdr"];
    let lines: String = names.iter().map(|n| render_line(n, "8")).collect();
    s.write("formats.lua", &format!("{PRELUDE}{lines}"));
    run_ok(s.path(), &["--quiet", "formats.lua"]);
    let magic: [&[u8]; 5] = [b"\x89PNG", b"\xFF\xD8", b"\xFF\xD8", b"\x76\x2F\x31\x01", b"#?RADIANCE"];
    for (n, m) in names.iter().zip(magic) {
        let bytes = std::fs::read(s.path().join(n)).unwrap();
        assert!(bytes.starts_with(m), "{n} starts with {:?}", &bytes[..bytes.len().min(10)]);
    }
    check(&render_line("x.tga", "8"), &["cannot write image x.tga", ".png, .jpg, .jpeg, .exr and .hdr"]);
    check(&render_line("x", "8"), &["cannot write image x", "no extension"]);
}

#[test]
fn outputs_never_replace_folders_pipes_or_the_script() {
    let s = Scratch::new("refuse");
    std::fs::create_dir(s.path().join("out.png")).unwrap();
    s.write("dir.lua", &format!("{PRELUDE}{}", render_line("out.png", "8")));
    let stderr = run_fail(s.path(), &["dir.lua"]);
    assert!(stderr.contains("cannot write image out.png: it is a directory"), "{stderr}");
    assert!(s.path().join("out.png").is_dir());

    let fifo = s.path().join("pipe.png");
    if std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|st| st.success()) {
        s.write("fifo.lua", &format!("{PRELUDE}{}", render_line("pipe.png", "8")));
        let stderr = run_fail(s.path(), &["fifo.lua"]);
        assert!(stderr.contains("pipe.png: it is a FIFO"), "{stderr}");
    } else {
        eprintln!("FIFO case skipped: mkfifo is not available");
    }

    // A script named like an image, rendering over itself.
    s.write("self.png", &format!("{PRELUDE}{}", render_line("self.png", "8")));
    let stderr = run_fail(s.path(), &["self.png"]);
    assert!(stderr.contains("one of this run's inputs"), "{stderr}");
    assert!(std::fs::read_to_string(s.path().join("self.png")).unwrap().starts_with("red = "));
    assert!(!s.files().iter().any(|f| f.ends_with(".tmp")), "{:?}", s.files());
}

#[test]
fn usage_errors_exit_2_and_help_explains_the_flags() {
    let out = grsh().args(["--samples", "0", "x.lua"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("samples must be at least 1"));
    let out = grsh().args(["--set", "samples", "x.lua"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not KEY=VALUE"));
    let out = grsh().arg("--help").output().unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in ["--era", "--threads", "--quiet", "--samples", "--size", "--renderer", "--set", "bench", "Exit status"]
    {
        assert!(help.contains(flag), "--help should explain {flag}:\n{help}");
    }
}

#[test]
fn script_arguments_reach_the_script() {
    let s = Scratch::new("args");
    s.write("args.lua", "print(arg[0], arg[1], arg[2], select('#', ...), ...)\n");
    let out = run_ok(s.path(), &["args.lua", "one", "--two"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.trim(), "args.lua\tone\t--two\t2\tone\t--two");
}

#[test]
fn an_unknown_hair_frame_lists_the_known_ones() {
    let line = "gr.render(root, 'x.png', 8, 8, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.1, 0.1, 0.1}, {light}, \
                {renderer = 'path', hair_frame = 'pbrt'})";
    check(line, &["`hair_frame` must be one of \"fibre\", \"mitsuba\", got \"pbrt\""]);
}
