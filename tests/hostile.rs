//! Hostile and careless input (issue 15): interrupted writes, binary chunks, the
//! sandbox, the time limit, numbers that do not fit, memory budgets. Each test
//! reproduces what a careless or hostile user did and checks the error, the exit status
//! and that nothing outside the output changed.

mod common;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{grsh, run_fail, run_ok, Scratch};

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Files whose names end in `.tmp`, anywhere in `dir` (not recursively).
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect()
}

/// A groom big enough that writing it as Mitsuba text takes a while (about two million
/// points), so that a signal can arrive during the write.
const BIG_GROOM: &str =
    "hair = gr.hair('hair', {radii = {1, 1, 1}, density = 60000, segments = 24, length = 0.5, seed = 1})\n";

fn interrupt_during_write_strands(signal: &str) {
    let s = Scratch::new(&format!("sig-{signal}"));
    let target = s.write("big.txt", "the old file\n");
    s.write("big.lua", &format!("{BIG_GROOM}hair:write_strands('big.txt')\nprint('wrote')\n"));
    let mut child = grsh()
        .current_dir(s.path())
        .args(["-q", "big.lua"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for the temporary file to appear: the write is in flight.
    let start = Instant::now();
    let mut seen = false;
    while start.elapsed() < Duration::from_secs(120) {
        if !temporaries(s.path()).is_empty() {
            seen = true;
            break;
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(seen, "grsh finished or took too long before its temporary file appeared");
    let killed = Command::new("kill").args([&format!("-{signal}"), &child.id().to_string()]).status().unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    use std::os::unix::process::ExitStatusExt;
    let expected = if signal == "INT" { 2 } else { 15 };
    assert_eq!(
        out.status.signal(),
        Some(expected),
        "grsh should die of SIG{signal}: {:?} {}",
        out.status,
        stderr(&out)
    );
    assert!(!String::from_utf8_lossy(&out.stdout).contains("wrote"), "the write finished before the signal");
    assert_eq!(temporaries(s.path()), Vec::<String>::new(), "a temporary file was left behind");
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "the old file\n", "the target was changed");
}

#[test]
fn sigint_during_write_strands_leaves_no_temporary_and_the_old_file() {
    interrupt_during_write_strands("INT");
}

#[test]
fn sigterm_during_write_strands_leaves_no_temporary_and_the_old_file() {
    interrupt_during_write_strands("TERM");
}

/// Writes `bytecode.luac` (a precompiled chunk that returns 42) and `bytemod.lua` (the
/// same bytes under a module's name) with grsh itself, outside any sandbox.
fn make_bytecode(s: &Scratch) {
    s.write(
        "dump.lua",
        "local f = assert(io.open('bytecode.luac', 'wb'))\n\
         f:write(string.dump(function() return 42 end))\n\
         f:close()\n\
         local g = assert(io.open('bytemod.lua', 'wb'))\n\
         g:write(string.dump(function() return {answer = 42} end))\n\
         g:close()\n",
    );
    run_ok(s.path(), &["-q", "dump.lua"]);
    assert!(std::fs::read(s.path().join("bytecode.luac")).unwrap().starts_with(b"\x1bLua"));
}

#[test]
fn a_precompiled_script_is_refused() {
    let s = Scratch::new("bytecode-script");
    make_bytecode(&s);
    let err = run_fail(s.path(), &["bytecode.luac"]);
    assert!(err.contains("bytecode.luac") && err.contains("binary (precompiled) Lua chunks are refused"), "{err}");
    // Mutated bytecode, which crashed Lua's loader, is refused the same way.
    let mut bytes = std::fs::read(s.path().join("bytecode.luac")).unwrap();
    for b in bytes.iter_mut().skip(20).step_by(3) {
        *b ^= 0x5a;
    }
    std::fs::write(s.path().join("mutated.luac"), bytes).unwrap();
    let err = run_fail(s.path(), &["mutated.luac"]);
    assert!(err.contains("mutated.luac") && err.contains("refused"), "{err}");
}

#[test]
fn binary_chunks_are_refused_by_load_loadfile_dofile_and_require() {
    let s = Scratch::new("bytecode-load");
    make_bytecode(&s);
    s.write(
        "loads.lua",
        r#"
local dumped = string.dump(function() return 1 end)
local f, e = load(dumped, 'dumped', 'b')
assert(f == nil and e:find('chunk "dumped": binary %(precompiled%) Lua chunks are refused'), tostring(e))
f, e = load(dumped)
assert(f == nil and e:find('binary %(precompiled%)'), tostring(e))
f, e = load("\27Lua garbage")
assert(f == nil and e:find('refused'), tostring(e))
-- A reader function that hands over bytecode piece by piece.
local given = false
f, e = load(function() if given then return nil end given = true return dumped end, '=reader')
assert(f == nil and e:find('chunk "reader"'), tostring(e))
-- Text still loads, with and without an explicit environment.
assert(load('return 7')() == 7)
assert(load('return x', 'env', 't', {x = 8})() == 8)
assert(load('return 9', 'bt', 'bt')() == 9)
f, e = loadfile('bytecode.luac')
assert(f == nil and e:find('bytecode.luac: binary'), tostring(e))
f, e = loadfile('bytecode.luac', 'b')
assert(f == nil and e:find('refused'), tostring(e))
local ok, err = pcall(dofile, 'bytecode.luac')
assert(not ok and err:find('bytecode.luac: binary'), tostring(err))
ok, err = pcall(require, 'bytemod')
assert(not ok and err:find("error loading module 'bytemod'") and err:find('bytemod.lua: binary'), tostring(err))
print('all refused')
"#,
    );
    let out = run_ok(s.path(), &["-q", "loads.lua"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("all refused"));
    // Unprotected, the same calls are errors that name the script's line.
    s.write("plain.lua", "dofile('bytecode.luac')\n");
    let err = run_fail(s.path(), &["plain.lua"]);
    assert!(err.contains("plain.lua:1:") && err.contains("bytecode.luac: binary"), "{err}");
}

/// A small scene that renders one PNG at `file`.
fn render_to(file: &str) -> String {
    format!(
        "local root = gr.node('root')\n\
         local s = gr.sphere('s')\n\
         root:add_child(s)\n\
         s:set_material(gr.material({{0.5, 0.5, 0.5}}, {{0, 0, 0}}, 1))\n\
         gr.render(root, '{file}', 8, 8, {{0, 0, 5}}, {{0, 0, -1}}, {{0, 1, 0}}, 50, {{0.3, 0.3, 0.3}}, {{}})\n"
    )
}

#[test]
fn the_sandbox_refuses_each_escape() {
    let s = Scratch::new("sandbox");
    std::fs::create_dir(s.path().join("job")).unwrap();
    let job = s.path().join("job");
    let outside = s.path().join("outside.png");
    let cases: &[(&str, &str)] = &[
        ("os.execute('touch pwned')", "attempt to call a nil value (field 'execute')"),
        ("os.remove('x')", "field 'remove'"),
        ("io.open('pwned', 'w')", "global 'io'"),
        ("io.popen('touch pwned')", "global 'io'"),
        ("require('io')", "module 'io' not found"),
        ("package.loadlib('libc.so.6', 'system')", "package.loadlib is not available in --sandbox"),
        ("require('socket.core')", "module 'socket.core' not found"),
        (
            "error(select(2, load(string.dump(function() end), 'x', 'b')))",
            "binary (precompiled) Lua chunks are refused",
        ),
        ("loadfile('/etc/passwd')", "loadfile is not available in --sandbox"),
        ("dofile('/etc/passwd')", "dofile is not available in --sandbox"),
        ("debug.getinfo(1)", "global 'debug'"),
    ];
    for (i, (code, expected)) in cases.iter().enumerate() {
        let name = format!("escape{i}.lua");
        std::fs::write(job.join(&name), format!("assert(gr.sandboxed())\n{code}\n")).unwrap();
        let err = run_fail(&job, &["--sandbox", &name]);
        assert!(err.contains(&format!("{name}:2:")) && err.contains(expected), "{code}: {err}");
    }
    // Writing outside the script's folder: by a relative path, an absolute one, and
    // through a symbolic link planted in the folder.
    std::os::unix::fs::symlink(&outside, job.join("link.png")).unwrap();
    for target in ["../outside.png", outside.to_str().unwrap(), "link.png"] {
        std::fs::write(job.join("write.lua"), render_to(target)).unwrap();
        let err = run_fail(&job, &["--sandbox", "write.lua"]);
        assert!(err.contains("outside the output folder"), "{target}: {err}");
    }
    assert!(!outside.exists(), "a sandboxed script wrote outside its folder");
    assert_eq!(common::Scratch::files(&s), ["job"]);
    // Inside the folder, rendering works; os.time and friends are there.
    std::fs::write(
        job.join("fine.lua"),
        format!("assert(os.time() and os.clock() and os.date())\n{}", render_to("ok.png")),
    )
    .unwrap();
    run_ok(&job, &["-q", "--sandbox", "fine.lua"]);
    assert!(job.join("ok.png").is_file());
    // Without --sandbox the flag is false and the libraries are all there.
    std::fs::write(job.join("free.lua"), "assert(not gr.sandboxed() and io and os.execute)\n").unwrap();
    run_ok(&job, &["-q", "free.lua"]);
    assert!(!job.join("pwned").exists());
}

#[test]
fn the_time_limit_stops_a_runaway_field_function() {
    let s = Scratch::new("time-limit");
    s.write(
        "spin.lua",
        "function spin(theta, phi, fx, fy, fz)\n  while true do end\nend\n\
         hair = gr.hair('hair', {radii = {1, 1, 1}, density = 10, segments = 4, length = spin})\n",
    );
    let start = Instant::now();
    let out = grsh().current_dir(s.path()).args(["-q", "--time-limit", "1", "spin.lua"]).output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(start.elapsed() < Duration::from_secs(20), "took {:?}", start.elapsed());
    assert!(err.contains("spin") && err.contains("time limit of 1 s") && err.contains("spin.lua:2"), "{err}");
    // A loop in the script itself, and one that catches the error, stop too.
    s.write("main.lua", "local n = 0\nwhile true do n = n + 1 end\n");
    let err = run_fail(s.path(), &["--time-limit", "0.5", "main.lua"]);
    assert!(err.contains("main.lua:2") && err.contains("time limit of 0.5 s") && err.contains("main chunk"), "{err}");
    s.write("sly.lua", "while true do pcall(function() while true do end end) end\n");
    let start = Instant::now();
    let err = run_fail(s.path(), &["--time-limit", "0.5", "sly.lua"]);
    assert!(err.contains("time limit of 0.5 s"), "{err}");
    assert!(start.elapsed() < Duration::from_secs(20));
}

#[test]
fn bad_limit_values_are_usage_errors() {
    let s = Scratch::new("limit-usage");
    s.write("a.lua", "");
    for args in [["--time-limit", "0"], ["--time-limit", "nan"], ["--memory-limit", "4Q"], ["--memory-limit", "-1G"]] {
        let out = grsh().current_dir(s.path()).args(args).arg("a.lua").output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
    }
}

#[test]
fn numbers_that_single_precision_cannot_hold_are_errors_naming_the_argument() {
    let s = Scratch::new("numbers");
    let cases: &[(&str, &str)] = &[
        ("gr.nh_sphere('s', {1e300, 0, 0}, 1)", "argument 2 (centre"),
        ("gr.nh_sphere('s', {0, 0, 0}, 1e39)", "argument 3 (radius)"),
        ("gr.nh_box('b', {0, 0, 0}, -1e300)", "argument 3"),
        ("gr.material({1e39, 0, 0}, {0, 0, 0}, 10)", "argument 1"),
        ("gr.light({0, 0, 0}, {1, 1, 1}, {1, 0, 1e300})", "argument 3"),
        ("gr.hair('h', {radii = {1, 1, 1}, density = 10, length = 1e300})", "parameter `length`"),
        ("gr.hair('h', {radii = {1e300, 1, 1}, density = 10})", "parameter `radii`"),
    ];
    for (i, (code, expected)) in cases.iter().enumerate() {
        let name = format!("n{i}.lua");
        s.write(&name, &format!("\n{code}\n"));
        let err = run_fail(s.path(), &[&name]);
        assert!(
            err.contains(&format!("{name}:2:")) && err.contains(expected) && err.contains("single precision"),
            "{code}: {err}"
        );
        assert!(err.len() < 2000, "the message is too long: {err}");
    }
    // A length function whose answer a double holds, but whose strands leave single
    // precision.
    s.write(
        "far.lua",
        "\nh = gr.hair('h', {radii = {1, 1, 1}, density = 10, length = function() return 1e300 end})\nh:write_strands('far.txt')\n",
    );
    let err = run_fail(s.path(), &["far.lua"]);
    assert!(err.contains("far.lua:2:") && err.contains("the strand of the follicle at theta"), "{err}");
    assert!(err.contains("single precision"), "{err}");
    assert!(!s.path().join("far.txt").exists());
}

#[test]
fn usage_errors_exit_2_quickly() {
    let s = Scratch::new("usage");
    s.write("a.lua", "");
    for args in [&[][..], &["-j", "0", "a.lua"][..], &["--threads", "1000000", "a.lua"][..]] {
        let start = Instant::now();
        let out = grsh().current_dir(s.path()).args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(start.elapsed() < Duration::from_secs(5), "{args:?} took {:?}", start.elapsed());
    }
}

#[test]
fn options_after_the_script_are_the_scripts() {
    let s = Scratch::new("script-args");
    s.write("a.lua", "print(select('#', ...), ...)\nprint(arg[0], arg[1], arg[4])\n");
    let out = run_ok(s.path(), &["-j", "1", "a.lua", "-q", "-s", "4", "--size=9x9"]);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(stdout.contains("4\t-q\t-s\t4\t--size=9x9"), "{stdout}");
    assert!(stdout.contains("a.lua\t-q\t--size=9x9"), "{stdout}");
    // -q before the script is grsh's, so the summary line is not printed.
    let out = run_ok(s.path(), &["-q", "a.lua", "x"]);
    assert!(stderr(&out).is_empty(), "{}", stderr(&out));
    // Subcommands, clap's `help` among them, are not scripts.
    let out = run_ok(s.path(), &["help"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"));
}

#[test]
fn a_huge_bad_return_value_is_shown_short() {
    let s = Scratch::new("long-value");
    s.write(
        "long.lua",
        "hair = gr.hair('h', {radii = {1, 1, 1}, density = 10, length = function() return string.rep('x', 10000000) end})\n",
    );
    let err = run_fail(s.path(), &["long.lua"]);
    assert!(err.contains("long.lua:1:") && err.contains("xxx...") && err.contains("10000000 bytes"), "{err}");
    assert!(err.len() < 3000, "{} bytes of message", err.len());
}

#[test]
fn image_save_is_not_reported_as_no_output() {
    let s = Scratch::new("image-save");
    s.write(
        "save.lua",
        "local root = gr.node('root')\n\
         local f = gr.frame(root, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.3, 0.3, 0.3}, {})\n\
         f:render(4, 4):save('saved.png')\n",
    );
    let out = run_ok(s.path(), &["save.lua"]);
    assert!(s.path().join("saved.png").is_file());
    assert!(!stderr(&out).contains("made no gr.render call"), "{}", stderr(&out));
    s.write("nothing.lua", "local x = 1\n");
    let out = run_ok(s.path(), &["nothing.lua"]);
    assert!(stderr(&out).contains("made no gr.render call"), "{}", stderr(&out));
}

/// Runs grsh under `prlimit --as` (4 GB of address space), so that an allocation that
/// fails aborts the process and fails the test instead of an error; `None` where prlimit
/// is missing.
fn run_limited(cwd: &Path, args: &[&str]) -> Option<Output> {
    run_limited_to(4_000_000_000, cwd, args)
}

/// [`run_limited`] with `bytes` of address space.
fn run_limited_to(bytes: u64, cwd: &Path, args: &[&str]) -> Option<Output> {
    let probe = Command::new("prlimit").arg("--version").output();
    if !probe.is_ok_and(|o| o.status.success()) {
        eprintln!("skipped: prlimit is not available");
        return None;
    }
    Some(
        Command::new("prlimit")
            .arg(format!("--as={bytes}"))
            .arg(env!("CARGO_BIN_EXE_grsh"))
            .args(args)
            .current_dir(cwd)
            .output()
            .unwrap(),
    )
}

#[test]
fn memory_budgets_are_errors_not_aborts() {
    let s = Scratch::new("budget");
    let cases: &[(&str, &[&str], &[&str])] = &[
        // The default budget, half the physical memory, is far below 100 GiB of points.
        ("gr.hair('h', {radii = {1, 1, 1}, segments = 65536})", &[], &["65536 segments", "GiB", "--memory-limit"]),
        ("gr.hair('h', {radii = {1, 1, 1}, density = 1e8, max_strands = 1e12})", &[], &["lower `density`"]),
        // Almost no area, so the area estimate passes, but 1e11 rings along a long meridian
        // (found by scripts/fuzz.sh: it aborted on a 1.3 TB allocation).
        ("gr.hair('h', {density = 173, radii = {1e-45, 2^31, 1e-300}})", &[], &["one a ring", "max_strands"]),
        ("gr.hair('h', {radii = {1, 1, 1}})", &["--memory-limit", "1M"], &["16 segments", "budget of 1.0 MiB"]),
        ("local t = {} for i = 1, 1e9 do t[i] = i end", &["--memory-limit", "64M"], &["out of memory", "64.0 MiB"]),
        ("local s = string.rep('x', 1e10)", &[], &["too large"]),
        // Six 16384² maps per light, per thread, for three lights: tens of GiB.
        (
            "root = gr.node('r') h = gr.hair('h', {density = 50, segments = 4}) root:add_child(h) \
             local l = gr.light({0, 5, 5}, {1, 1, 1}, {1, 0, 0}) \
             gr.render(root, 'sc.png', 8, 8, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0, 0, 0}, {l, l, l}, \
             {renderer = 'hybrid', shadows = 'shadow-cube', resolution = 16384})",
            &[],
            &["the shadow cube (3 lights, 16384² texels a face)", "lower `resolution`", "--memory-limit"],
        ),
        // The default hair shadows, asked for the most texels and layers.
        (
            "root = gr.node('r') h = gr.hair('h', {density = 50, segments = 4}) root:add_child(h) \
             local l = gr.light({0, 5, 5}, {1, 1, 1}, {1, 0, 0}) \
             gr.render(root, 'do.png', 8, 8, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0, 0, 0}, {l, l, l}, \
             {renderer = 'hybrid', resolution = 8192, layers = 16})",
            &[],
            &["the deep opacity maps (3 lights, 8192² texels a face, 16 layers)", "--memory-limit"],
        ),
        // One hair under 400 parents, written as one file: 400 copies of its points.
        (
            "root = gr.node('r') h = gr.hair('h', {density = 2000, segments = 16}) \
             for i = 1, 400 do local n = gr.node('n' .. i) n:add_child(h) root:add_child(n) end \
             h:write_strands('all.txt', root)",
            &["--memory-limit", "256M"],
            &["writing the 400 occurrences of `h`", "budget of 256.0 MiB"],
        ),
        // One hair under 10,000 parents, lit and composited: every occurrence's points.
        (
            "root = gr.node('r') h = gr.hair('h', {density = 2000, segments = 16}) \
             for i = 1, 10000 do local n = gr.node('n' .. i) n:add_child(h) root:add_child(n) end \
             local l = gr.light({0, 5, 5}, {1, 1, 1}, {1, 0, 0}) \
             gr.render(root, 'many.png', 8, 8, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0, 0, 0}, {l}, \
             {renderer = 'hybrid'})",
            &["--memory-limit", "1G"],
            &["lighting the hair (10000 occurrences of hair", "the `path` renderer", "budget of 1.0 GiB"],
        ),
        // A clipping function that returns a thousand planes for every follicle.
        (
            "local many = {} for i = 1, 1000 do many[i] = {{0, -1000, 0}, {0, -1, 0}} end \
             gr.hair('h', {density = 2000, clip = function() return many end})",
            &["--memory-limit", "64M"],
            &["the clipping planes of `clip` function", "return fewer planes"],
        ),
    ];
    for (i, (code, flags, expected)) in cases.iter().enumerate() {
        let name = format!("b{i}.lua");
        s.write(&name, &format!("{code}\n"));
        let mut args = flags.to_vec();
        args.push(&name);
        let Some(out) = run_limited(s.path(), &args) else { return };
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{code}: {err}");
        assert!(expected.iter().all(|e| err.contains(e)), "{code}: {err}");
    }
    // The path tracer shares the hair's tables between its 10,000 occurrences, so the same
    // scene renders in 1.5 GB of address space (each occurrence used to get its own
    // per-strand absorption table: 3 GB of them).
    s.write(
        "many.lua",
        "root = gr.node('r') h = gr.hair('h', {density = 2000, segments = 16})\n\
         for i = 1, 10000 do local n = gr.node('n' .. i) n:add_child(h) root:add_child(n) end\n\
         local l = gr.light({0, 5, 5}, {1, 1, 1}, {1, 0, 0})\n\
         gr.render(root, 'many.png', 8, 8, {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0, 0, 0}, {l}, \
         {renderer = 'path', samples = 1})\n",
    );
    let Some(out) = run_limited_to(1_500_000_000, s.path(), &["many.lua"]) else { return };
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(s.path().join("many.png").is_file());

    // A million samples per pixel no longer allocates every ray of a tile at once: the
    // render runs (in bounded memory) until the time limit stops it.
    s.write("r.lua", &render_to("r.png"));
    let Some(out) = run_limited(s.path(), &["-q", "-s", "1000000", "--size", "32x32", "--time-limit", "2", "r.lua"])
    else {
        return;
    };
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("time limit of 2 s"), "{err}");
    assert_eq!(temporaries(s.path()), Vec::<String>::new());
}

#[test]
fn errors_mlua_raises_itself_name_the_line() {
    let s = Scratch::new("dot-call");
    s.write("dot.lua", "local n = gr.node('n')\nn.translate(1, 2, 3)\n");
    let err = run_fail(s.path(), &["dot.lua"]);
    assert!(err.contains("dot.lua:2: bad argument `self`") && err.contains("called with a colon"), "{err}");
    s.write(
        "px.lua",
        "local f = gr.frame(gr.node('r'), {0, 0, 5}, {0, 0, -1}, {0, 1, 0}, 50, {0.3, 0.3, 0.3}, {})\n\
         local im = f:render(4, 4)\n\
         print(im:pixel(-1, -1))\n",
    );
    let err = run_fail(s.path(), &["px.lua"]);
    assert!(err.contains("px.lua:3: bad argument"), "{err}");
}

#[test]
fn inputs_that_are_not_files_say_what_they_are() {
    let s = Scratch::new("inputs");
    std::fs::create_dir_all(s.path().join("folder.obj")).unwrap();
    std::os::unix::fs::symlink("loop.obj", s.path().join("loop.obj")).unwrap();
    assert!(Command::new("mkfifo").arg(s.path().join("fifo.obj")).status().unwrap().success());
    let cases = [
        ("gr.mesh('m', 'folder.obj')", "`folder.obj` is a folder, not a file"),
        ("gr.mesh('m', '/dev/zero')", "`/dev/zero` is not a regular file"),
        ("gr.mesh('m', 'fifo.obj')", "`fifo.obj` is not a regular file"),
        ("gr.mesh('m', 'loop.obj')", "cannot read `loop.obj`"),
        ("gr.curves('c', 'folder.obj')", "`folder.obj` is a folder, not a file"),
        ("gr.mesh('m', 'absent.obj')", "cannot find OBJ file `absent.obj`"),
    ];
    for (i, (code, expected)) in cases.iter().enumerate() {
        let name = format!("i{i}.lua");
        s.write(&name, &format!("{code}\n"));
        let err = run_fail(s.path(), &[&name]);
        assert!(err.contains(expected) && err.contains(&format!("{name}:1:")), "{code}: {err}");
    }
    // A file name that is not UTF-8 opens the file it names.
    use std::os::unix::ffi::OsStringExt;
    let odd = std::ffi::OsString::from_vec(b"bad\xff.obj".to_vec());
    std::fs::write(s.path().join(&odd), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    s.write("odd.lua", "m = gr.mesh('m', 'bad\\255.obj') print('loaded')\n");
    let out = run_ok(s.path(), &["odd.lua"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("loaded"), "{}", stderr(&out));
}

/// `grsh … | head -1`: once the reader has gone, grsh ends quietly, killed by SIGPIPE as
/// `cat` would be, without a panic's message and backtrace; a script's `print` into the
/// pipe ends it the same way. The reader is closed before grsh starts, so the first write
/// meets it.
#[test]
fn a_closed_stdout_pipe_ends_grsh_by_sigpipe_without_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    let s = Scratch::new("sigpipe");
    s.write("loop.lua", "for i = 1, 1e9 do print(i) end\n");
    for args in [&["--plugins"][..], &["loop.lua"][..]] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = grsh()
            .current_dir(s.path())
            .args(args)
            .stdout(Stdio::from(writer))
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        assert_eq!(
            out.status.signal(),
            Some(13),
            "grsh {args:?} should die of SIGPIPE: {:?} {}",
            out.status,
            stderr(&out)
        );
        assert_eq!(stderr(&out), "", "grsh {args:?} printed to stderr");
    }
}
