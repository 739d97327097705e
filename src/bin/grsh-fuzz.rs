//! `grsh-fuzz`: a fuzzer on stable Rust for everything grsh reads from its users — OBJ
//! meshes, the hair file readers (Mitsuba text, OBJ polylines, cyHair, USD) and the `gr`
//! API driven by generated Lua scripts.
//!
//! Why not `cargo fuzz`: it needs a nightly compiler and libFuzzer's instrumentation, which
//! a fresh CI machine does not have and which would rebuild the whole tree a second time.
//! This harness is a plain loop instead: it mutates the inputs of a corpus
//! (`fuzz/corpus/TARGET/`, plus seeds the engine's own writers make), runs each mutant in
//! the process and watches for what must never happen:
//!
//! - a **panic**, even one a Lua `pcall` swallows (a panic hook sees every one);
//! - an **abort** (an allocation that fails, a stack overflow): a `SIGABRT` handler writes
//!   the input being run to `fuzz/crashes/` before the process dies;
//! - a reader that **succeeds with data it promises never to return** (a non-finite point,
//!   a negative radius, strand starts out of order, an out-of-range triangle index);
//! - an input that runs for more than [`SLOW_SECONDS`] (reported as slow, kept).
//!
//! Without coverage feedback, the loop keeps a mutant when its outcome is new: success, or
//! an error message not seen before once its numbers are masked. That steers it towards
//! inputs that reach new checks in the readers.
//!
//! Every finding is written to `fuzz/crashes/TARGET-HASH.EXT` and the run exits 1.
//! `grsh-fuzz --replay FILE TARGET` runs one file. `scripts/fuzz.sh SECONDS` runs every
//! target for that long; CI runs each for 30 s.

use std::collections::HashSet;
use std::ffi::CString;
use std::io::Cursor;
use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clap::Parser;
use grsh_engine::{CurveSet, Registry};

/// An input that takes longer than this is reported.
const SLOW_SECONDS: f64 = 10.0;
/// Mutants never grow past this many bytes.
const MAX_INPUT: usize = 64 * 1024;
/// The in-memory corpus keeps at most this many inputs per target.
const MAX_CORPUS: usize = 4096;

#[derive(Parser, Debug)]
#[command(name = "grsh-fuzz", about = "Fuzz grsh's readers and its Lua API (stable Rust, no instrumentation)")]
struct Cli {
    /// Targets to run, in turn [default: all]: obj, mitsuba, obj-curves, cyhair, usda, lua.
    targets: Vec<String>,
    /// Seconds to run each target.
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// Seed of the mutations: the same seed runs the same inputs (the Lua target's timing
    /// aside).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The corpus folder (one subfolder per target).
    #[arg(long, default_value = "fuzz/corpus")]
    corpus: PathBuf,
    /// Where findings are written.
    #[arg(long, default_value = "fuzz/crashes")]
    crashes: PathBuf,
    /// Runs this one file through the (single) target named and reports what happened.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Goes on after a finding (one file per kind of finding) instead of stopping the
    /// target at the first.
    #[arg(long)]
    keep_going: bool,
    /// Prints every new class of outcome (an error message with its numbers masked).
    #[arg(long)]
    verbose: bool,
    /// Targets fuzzed at once, each group in a process of its own (so an abort in one
    /// leaves the others running and its own input saved). Each target's mutations depend
    /// on the seed and its name alone, so this changes the wall time, not what is run.
    #[arg(short, long, default_value_t = 1)]
    jobs: usize,
    /// Leaves out the table's header (the rows of a child run under `--jobs`).
    #[arg(long, hide = true)]
    no_header: bool,
}

/// What one run of an input gave.
enum Outcome {
    Ok,
    /// The input was refused; the message.
    Refused(String),
    /// A promise was broken: a finding.
    Broken(String),
}

/// A fuzz target: how to run an input and the seeds it starts from.
struct Target {
    name: &'static str,
    /// The extension findings are written with.
    ext: &'static str,
    /// Whether inputs are text: mutations then also splice tokens and numbers.
    text: bool,
    builtin_seeds: fn() -> Vec<Vec<u8>>,
}

/// Targets that check the harness itself (tests/fuzz.rs): their runner panics inside a
/// Lua `pcall`, or aborts, on an input holding `BOOM`. Not run by default.
const SELF_TESTS: [Target; 2] = [
    Target { name: "self-test-panic", ext: "txt", text: true, builtin_seeds: boom_seeds },
    Target { name: "self-test-abort", ext: "txt", text: true, builtin_seeds: boom_seeds },
];

fn boom_seeds() -> Vec<Vec<u8>> {
    vec![b"a harmless input".to_vec(), b"then BOOM".to_vec()]
}

/// The self-test targets' runner.
fn run_self_test(target: &str, input: &[u8]) -> Outcome {
    if !input.windows(4).any(|w| w == b"BOOM") {
        return Outcome::Ok;
    }
    if target == "self-test-abort" {
        std::process::abort();
    }
    // A panic in a Rust callback that a script's pcall catches: the script goes on and
    // ends well, and only the panic hook knows.
    let lua = mlua::Lua::new();
    let result = (|| -> mlua::Result<()> {
        let f = lua.create_function(|_, ()| -> mlua::Result<()> { panic!("the self-test's deliberate panic") })?;
        lua.globals().set("boom", f)?;
        lua.load("pcall(boom)").exec()
    })();
    match result {
        Ok(()) => Outcome::Ok,
        Err(e) => Outcome::Refused(e.to_string()),
    }
}

const TARGETS: [Target; 6] = [
    Target { name: "obj", ext: "obj", text: true, builtin_seeds: obj_seeds },
    Target { name: "mitsuba", ext: "txt", text: true, builtin_seeds: mitsuba_seeds },
    Target { name: "obj-curves", ext: "obj", text: true, builtin_seeds: obj_curve_seeds },
    Target { name: "cyhair", ext: "hair", text: false, builtin_seeds: cyhair_seeds },
    Target { name: "usda", ext: "usda", text: true, builtin_seeds: usda_seeds },
    Target { name: "lua", ext: "lua", text: true, builtin_seeds: Vec::new },
];

// ---------------------------------------------------------------------------------------
// Crash capture

/// The message of the last panic, set by the hook even when something caught the panic.
static PANICKED: Mutex<Option<String>> = Mutex::new(None);
static PANIC_SEEN: AtomicBool = AtomicBool::new(false);
/// The input being run and where to write it if the process aborts.
static CURRENT_PTR: AtomicPtr<u8> = AtomicPtr::new(std::ptr::null_mut());
static CURRENT_LEN: AtomicUsize = AtomicUsize::new(0);
static ABORT_PATH: AtomicPtr<libc::c_char> = AtomicPtr::new(std::ptr::null_mut());

fn install_hooks() {
    panic::set_hook(Box::new(|info| {
        let message = format!("{info}");
        PANIC_SEEN.store(true, Ordering::SeqCst);
        if let Ok(mut slot) = PANICKED.lock() {
            slot.get_or_insert(message);
        }
    }));
    extern "C" fn on_abort(signal: libc::c_int) {
        // Only async-signal-safe calls: open, write, close, signal, raise.
        let path = ABORT_PATH.load(Ordering::SeqCst);
        let ptr = CURRENT_PTR.load(Ordering::SeqCst);
        let len = CURRENT_LEN.load(Ordering::SeqCst);
        if !path.is_null() && !ptr.is_null() {
            // SAFETY: the path is a leaked CString and the input a buffer the main loop
            // keeps alive while it is published here.
            unsafe {
                let fd = libc::open(path, libc::O_WRONLY | libc::O_CREAT | libc::O_TRUNC, 0o644);
                if fd >= 0 {
                    libc::write(fd, ptr.cast(), len);
                    libc::close(fd);
                }
                let note = b"grsh-fuzz: the process aborted; the input it ran is saved as ";
                libc::write(2, note.as_ptr().cast(), note.len());
                libc::write(2, path.cast(), libc::strlen(path));
                libc::write(2, b"\n".as_ptr().cast(), 1);
            }
        }
        // SAFETY: restores the default action and re-raises, so the process still dies
        // of the signal it got.
        unsafe {
            libc::signal(signal, libc::SIG_DFL);
            libc::raise(signal);
        }
    }
    // SAFETY: installs a handler that only makes async-signal-safe calls.
    unsafe {
        libc::signal(libc::SIGABRT, on_abort as *const () as libc::sighandler_t);
    }
}

/// Publishes `input` as the one to save if the process aborts while it runs.
fn publish(input: &[u8]) {
    CURRENT_PTR.store(input.as_ptr() as *mut u8, Ordering::SeqCst);
    CURRENT_LEN.store(input.len(), Ordering::SeqCst);
}

fn take_panic() -> Option<String> {
    if !PANIC_SEEN.swap(false, Ordering::SeqCst) {
        return None;
    }
    PANICKED.lock().ok().and_then(|mut s| s.take()).or_else(|| Some("a panic".into()))
}

// ---------------------------------------------------------------------------------------
// Random numbers and mutation

/// SplitMix64: small, fast, and the same sequence everywhere.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
    fn chance(&mut self, p: f64) -> bool {
        ((self.next() >> 11) as f64 / (1u64 << 53) as f64) < p
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Numbers that sit on the edges readers must handle: zero, signs, the limits of f32 and
/// the integer types, non-finite spellings, long digit strings.
const INTERESTING_NUMBERS: [&str; 24] = [
    "0",
    "-0",
    "1",
    "-1",
    "2",
    "0.5",
    "1e39",
    "-1e39",
    "1e-46",
    "3.4028236e38",
    "nan",
    "inf",
    "-inf",
    "NaN",
    "4294967295",
    "4294967296",
    "-2147483649",
    "65535",
    "65536",
    "9999999999999999999999",
    "1e308",
    "1e400",
    "0x10",
    "",
];

const INTERESTING_BYTES: [u8; 16] =
    [0, 0xff, 0x7f, 0x80, b'\n', b'\r', b' ', b'\t', b'-', b'.', b'e', b'/', b'#', b'"', b'9', 0xc3];

/// Where the numbers of a text input are: byte ranges of runs of digits, signs, dots and
/// exponents.
fn number_spans(input: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < input.len() {
        if input[i].is_ascii_digit() || (input[i] == b'-' && input.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            let start = i;
            i += 1;
            while i < input.len() && (input[i].is_ascii_digit() || b".eE-+".contains(&input[i])) {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

fn line_spans(input: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = 0;
    for (i, &b) in input.iter().enumerate() {
        if b == b'\n' {
            spans.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < input.len() {
        spans.push((start, input.len()));
    }
    spans
}

/// One to eight stacked mutations of `input`, some splicing in `other`.
fn mutate(rng: &mut Rng, input: &[u8], other: &[u8], text: bool) -> Vec<u8> {
    let mut out = input.to_vec();
    let rounds = 1 + rng.below(8);
    for _ in 0..rounds {
        let choice = rng.below(if text { 10 } else { 7 });
        match choice {
            // Flip a bit.
            0 if !out.is_empty() => {
                let i = rng.below(out.len());
                out[i] ^= 1 << rng.below(8);
            }
            // An interesting byte.
            1 if !out.is_empty() => {
                let i = rng.below(out.len());
                out[i] = *rng.pick(&INTERESTING_BYTES);
            }
            // Delete a range.
            2 if !out.is_empty() => {
                let i = rng.below(out.len());
                let n = 1 + rng.below((out.len() - i).min(64));
                out.drain(i..i + n);
            }
            // Duplicate a range.
            3 if !out.is_empty() => {
                let i = rng.below(out.len());
                let n = 1 + rng.below((out.len() - i).min(256));
                let chunk = out[i..i + n].to_vec();
                let at = rng.below(out.len() + 1);
                out.splice(at..at, chunk);
            }
            // Splice in part of another input.
            4 if !other.is_empty() => {
                let i = rng.below(other.len());
                let n = 1 + rng.below((other.len() - i).min(512));
                let at = rng.below(out.len() + 1);
                out.splice(at..at, other[i..i + n].iter().copied());
            }
            // Overwrite four bytes with an interesting 32-bit value (binary headers).
            5 if out.len() >= 4 => {
                let values: [u32; 9] =
                    [0, 1, 0x7fff_ffff, 0x8000_0000, 0xffff_ffff, 0xffff, 0x1_0000, 0x7f80_0000, 0x7fc0_0000];
                let v = rng.pick(&values).to_le_bytes();
                let i = rng.below(out.len() - 3);
                out[i..i + 4].copy_from_slice(&v);
            }
            // Truncate.
            6 if !out.is_empty() => {
                let n = rng.below(out.len());
                out.truncate(n);
            }
            // Replace a number with an interesting one.
            7 => {
                let spans = number_spans(&out);
                if !spans.is_empty() {
                    let (a, b) = *rng.pick(&spans);
                    out.splice(a..b, rng.pick(&INTERESTING_NUMBERS).bytes());
                }
            }
            // Duplicate or drop a line.
            8 => {
                let lines = line_spans(&out);
                if !lines.is_empty() {
                    let (a, b) = *rng.pick(&lines);
                    if rng.chance(0.5) {
                        let line = out[a..b].to_vec();
                        let times = 1 + rng.below(16);
                        for _ in 0..times {
                            out.splice(b..b, line.iter().copied());
                        }
                    } else {
                        out.drain(a..b);
                    }
                }
            }
            // Swap two lines.
            9 => {
                let lines = line_spans(&out);
                if lines.len() >= 2 {
                    let (a, b) = *rng.pick(&lines);
                    let line = out[a..b].to_vec();
                    out.drain(a..b);
                    let at = rng.below(out.len() + 1);
                    out.splice(at..at, line);
                }
            }
            _ => {}
        }
    }
    out.truncate(MAX_INPUT);
    out
}

// ---------------------------------------------------------------------------------------
// The reader targets

fn check_mesh(mesh: &grsh_engine::TriangleMesh) -> Outcome {
    match mesh.validate() {
        Ok(()) => Outcome::Ok,
        Err(m) => Outcome::Broken(format!("the OBJ loader returned a mesh that fails its own check: {m}")),
    }
}

/// What every hair reader promises about a curve set it returns.
fn check_curves(c: &CurveSet) -> Outcome {
    if let Some(i) = c.points.iter().position(|(p, r)| !p.is_finite() || !r.is_finite() || *r < 0.0) {
        return Outcome::Broken(format!("point {i} is {:?}: not finite, or a negative radius", c.points[i]));
    }
    if c.strand_starts.first().is_some_and(|&s| s != 0) {
        return Outcome::Broken("the first strand does not start at point 0".into());
    }
    if c.strand_starts.windows(2).any(|w| w[1] < w[0]) {
        return Outcome::Broken("strand starts are out of order".into());
    }
    if c.strand_starts.last().is_some_and(|&s| s as usize > c.points.len()) {
        return Outcome::Broken("a strand starts past the last point".into());
    }
    if c.strand_colours.len() != c.strand_starts.len() {
        return Outcome::Broken(format!(
            "{} strand colours for {} strands",
            c.strand_colours.len(),
            c.strand_starts.len()
        ));
    }
    if !c.point_colours.is_empty() && c.point_colours.len() != c.points.len() {
        return Outcome::Broken(format!("{} point colours for {} points", c.point_colours.len(), c.points.len()));
    }
    // What is read must also write: the writers index by the same arrays.
    let mut sink = Vec::new();
    if let Err(e) = grsh_engine::strands::write_mitsuba_to(c, grsh_engine::glam::DMat4::IDENTITY, &mut sink) {
        return Outcome::Broken(format!("a curve set the reader returned cannot be written back: {e}"));
    }
    Outcome::Ok
}

fn run_reader(target: &str, input: &[u8]) -> Outcome {
    let name = Path::new("fuzz-input");
    let refused = |e: grsh_engine::EngineError| Outcome::Refused(e.to_string());
    match target {
        "obj" => grsh_engine::obj::parse_obj(name, input).map_or_else(refused, |m| check_mesh(&m)),
        "mitsuba" => {
            grsh_engine::strands::read_mitsuba_from(Cursor::new(input), name).map_or_else(refused, |c| check_curves(&c))
        }
        "obj-curves" => grsh_engine::strands::read_obj_from(Cursor::new(input), name, 0.002)
            .map_or_else(refused, |c| check_curves(&c)),
        "cyhair" => grsh_engine::strands::read_cyhair_from(input, name).map_or_else(refused, |c| check_curves(&c)),
        "usda" => grsh_engine::strands::read_usda_from(input, name, 0.002).map_or_else(refused, |c| check_curves(&c)),
        other => unreachable!("no reader target {other}"),
    }
}

fn small_curves() -> CurveSet {
    use grsh_engine::glam::Vec3;
    let mut c = CurveSet::default();
    for s in 0..3 {
        c.strand_starts.push(c.points.len() as u32);
        for j in 0..4 {
            c.points.push((Vec3::new(s as f32 * 0.1, -(j as f32) * 0.2, 0.05 * j as f32), 0.004 - 0.001 * j as f32));
        }
        c.strand_colours.push([0.3, 0.2, 0.1, 0.5 + 0.1 * s as f32]);
    }
    c
}

fn written(write: impl Fn(&CurveSet, &mut Vec<u8>) -> std::io::Result<()>) -> Vec<u8> {
    let mut out = Vec::new();
    write(&small_curves(), &mut out).expect("writing to memory");
    out
}

fn obj_seeds() -> Vec<Vec<u8>> {
    vec![b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nvt 0 0\nf 1/1/1 2/1/1 3/1/1\nf -1 -2 -3\nf 1//1 2//1 4//1 3//1\n"
        .to_vec()]
}

fn mitsuba_seeds() -> Vec<Vec<u8>> {
    vec![written(|c, o| grsh_engine::strands::write_mitsuba_to(c, grsh_engine::glam::DMat4::IDENTITY, o))]
}

fn obj_curve_seeds() -> Vec<Vec<u8>> {
    vec![written(|c, o| grsh_engine::strands::write_obj_to(c, grsh_engine::glam::DMat4::IDENTITY, o))]
}

fn cyhair_seeds() -> Vec<Vec<u8>> {
    vec![written(|c, o| grsh_engine::strands::write_cyhair_to(c, grsh_engine::glam::DMat4::IDENTITY, o))]
}

fn usda_seeds() -> Vec<Vec<u8>> {
    vec![written(|c, o| grsh_engine::strands::write_usda_to(c, grsh_engine::glam::DMat4::IDENTITY, "hair", o))]
}

// ---------------------------------------------------------------------------------------
// The Lua target: scripts generated from the gr API, run in a sandboxed session

/// Numbers a generated script passes: mostly ordinary, sometimes on an edge.
fn lua_number(rng: &mut Rng) -> String {
    const EDGES: [&str; 16] = [
        "0",
        "-1",
        "1e300",
        "-1e300",
        "1e39",
        "1e-45",
        "0/0",
        "1/0",
        "-1/0",
        "2^31",
        "2^53",
        "-0.0",
        "math.huge",
        "1e-300",
        "3.5",
        "65536",
    ];
    if rng.chance(0.2) {
        rng.pick(&EDGES).to_string()
    } else {
        format!("{:.3}", (rng.next() % 4000) as f64 / 1000.0 - 1.0)
    }
}

fn lua_triple(rng: &mut Rng) -> String {
    if rng.chance(0.05) {
        return rng.pick(&["{}", "{1, 2}", "'x'", "nil", "{1, 2, 3, 4}", "{'a', 'b', 'c'}"]).to_string();
    }
    format!("{{{}, {}, {}}}", lua_number(rng), lua_number(rng), lua_number(rng))
}

fn lua_small_count(rng: &mut Rng) -> String {
    if rng.chance(0.1) {
        rng.pick(&["0", "-1", "0.5", "1e12", "2^32", "'8'", "nil"]).to_string()
    } else {
        (1 + rng.below(12)).to_string()
    }
}

/// A hair table: small enough to grow quickly, with now and then a value on an edge.
fn lua_hair_options(rng: &mut Rng) -> String {
    let mut keys = vec![
        format!("density = {}", if rng.chance(0.1) { lua_number(rng) } else { (5 + rng.below(200)).to_string() }),
        format!("segments = {}", lua_small_count(rng)),
    ];
    let optional: [&dyn Fn(&mut Rng) -> String; 14] = [
        &|r| format!("length = {}", lua_number(r)),
        &|r| format!("radii = {}", lua_triple(r)),
        &|r| format!("centre = {}", lua_triple(r)),
        &|r| format!("force = {}", lua_triple(r)),
        &|r| {
            format!(
                "force = function(t, p, fx, fy, fz, x, y, z) return {{{}, -1, {}}} end",
                lua_number(r),
                lua_number(r)
            )
        },
        &|r| format!("length = function() return {} end", lua_number(r)),
        &|r| format!("clip = {{{{{}, {}}}}}", lua_triple(r), lua_triple(r)),
        &|r| format!("rigidity = {}", lua_number(r)),
        &|r| format!("guides = {}", lua_small_count(r)),
        &|r| format!("volume = {}", lua_number(r)),
        &|r| format!("lift = {}", lua_number(r)),
        &|r| format!("max_strands = {}", lua_small_count(r)),
        &|r| format!("radius = {}", lua_number(r)),
        &|r| {
            let m = r.pick(&[
                "clump",
                "curl",
                "wave",
                "frizz",
                "noise",
                "taper",
                "trim",
                "flyaway",
                "colour_variation",
                "nope",
            ]);
            format!("modifiers = {{{{'{m}', {{strength = {}}}}}}}", lua_number(r))
        },
    ];
    for _ in 0..rng.below(5) {
        keys.push(rng.pick(&optional)(rng));
    }
    if rng.chance(0.05) {
        keys.push("bogus = 1".into());
    }
    format!("{{{}}}", keys.join(", "))
}

/// One statement of a generated script, each wrapped in `pcall` so that a refused call
/// does not end the script and later calls still run.
fn lua_statement(rng: &mut Rng, nodes: &mut Vec<String>, k: usize) -> String {
    let node = |rng: &mut Rng, nodes: &[String]| -> String {
        if nodes.is_empty() || rng.chance(0.03) {
            rng.pick(&["nil", "1", "'n'", "{}"]).to_string()
        } else {
            rng.pick(nodes).clone()
        }
    };
    let name = format!("n{k}");
    let body = match rng.below(20) {
        0 => format!("{name} = gr.node('{name}')"),
        1 => format!("{name} = gr.sphere('{name}')"),
        2 => format!("{name} = gr.cube('{name}')"),
        3 => format!("{name} = gr.nh_sphere('{name}', {}, {})", lua_triple(rng), lua_number(rng)),
        4 => format!("{name} = gr.nh_box('{name}', {}, {})", lua_triple(rng), lua_number(rng)),
        5 => format!(
            "{name} = gr.mesh('{name}', {{{}, {}, {}}}, {{{{0, 1, 2}}, {{0, {}, 1}}}})",
            lua_triple(rng),
            lua_triple(rng),
            lua_triple(rng),
            lua_small_count(rng)
        ),
        6 => format!(
            "{name} = gr.mesh('{name}', '{}')",
            rng.pick(&["tri.obj", "missing.obj", ".", "/dev/null", "tri.obj/x"])
        ),
        7 | 8 => format!("{name} = gr.hair('{name}', {})", lua_hair_options(rng)),
        9 => format!("{name} = gr.curves('{name}', '{}')", rng.pick(&["strands.txt", "missing.txt", "tri.obj"])),
        10 | 11 => format!("{}:add_child({})", node(rng, nodes), node(rng, nodes)),
        12 => format!("{}:translate({}, {}, {})", node(rng, nodes), lua_number(rng), lua_number(rng), lua_number(rng)),
        13 => format!("{}:scale({}, {}, {})", node(rng, nodes), lua_number(rng), lua_number(rng), lua_number(rng)),
        14 => format!(
            "{}:rotate({}, {})",
            node(rng, nodes),
            rng.pick(&["'x'", "'Y'", "'q'", "{0, 0, 0}", "{1, 1, 0}"]),
            lua_number(rng)
        ),
        15 => format!(
            "{}:set_material({})",
            node(rng, nodes),
            if rng.chance(0.5) {
                format!("gr.material({}, {}, {})", lua_triple(rng), lua_triple(rng), lua_number(rng))
            } else {
                format!("gr.hair_material{{eumelanin = {}, roughness = {}}}", lua_number(rng), lua_number(rng))
            }
        ),
        16 => format!("{}:set_colour({})", node(rng, nodes), lua_triple(rng)),
        17 => format!(
            "{}:write_strands('{}')",
            node(rng, nodes),
            rng.pick(&["out.txt", "out.hair", "out.usda", "out.pbrt", "out.obj", "out.zzz", "../escape.txt"])
        ),
        18 => format!("{}:modify('{}', {{}})", node(rng, nodes), rng.pick(&["curl", "taper", "clump", "nope"])),
        _ => {
            let size = || ["1", "2", "4", "8", "0", "-3", "1e9", "0.5"];
            let w =
                if rng.chance(0.9) { rng.pick(&["4", "8", "12"]).to_string() } else { rng.pick(&size()).to_string() };
            let h =
                if rng.chance(0.9) { rng.pick(&["4", "8", "12"]).to_string() } else { rng.pick(&size()).to_string() };
            let renderer = rng.pick(&["'whitted'", "'hybrid'", "'path'", "'preview'", "'hair-lighting'", "'nope'"]);
            let file = rng.pick(&["'out.png'", "'out.exr'", "'out.hdr'", "'out.jpg'", "'out.bmp'", "'sub/out.png'"]);
            let samples = if rng.chance(0.9) { (1 + rng.below(4)).to_string() } else { lua_small_count(rng) };
            format!(
                "gr.render({}, {file}, {w}, {h}, {}, {}, {}, {}, {}, {{gr.light({}, {}, {})}}, {{renderer = {renderer}, samples = {samples}}})",
                node(rng, nodes),
                lua_triple(rng),
                lua_triple(rng),
                lua_triple(rng),
                lua_number(rng),
                lua_triple(rng),
                lua_triple(rng),
                lua_triple(rng),
                lua_triple(rng)
            )
        }
    };
    if body.starts_with(&format!("{name} =")) {
        nodes.push(name);
    }
    format!("pcall(function() {body} end)\n")
}

fn lua_script(rng: &mut Rng) -> Vec<u8> {
    // A scene that renders when nothing goes wrong: a root, a sphere and some hair.
    let mut s = String::from(
        "root = gr.node('root')\nball = gr.sphere('ball')\nroot:add_child(ball)\n\
         pcall(function() fur = gr.hair('fur', {density = 20, segments = 4, length = 0.5}) ball:add_child(fur) end)\n",
    );
    let mut nodes = vec!["root".to_string(), "ball".to_string(), "fur".to_string()];
    let n = 1 + rng.below(14);
    for k in 0..n {
        s.push_str(&lua_statement(rng, &mut nodes, k));
    }
    s.into_bytes()
}

/// Runs generated scripts in a fresh sandboxed session each, in a private folder (the
/// sandbox lets a script write only there).
struct LuaRunner {
    registry: Arc<Registry>,
    dir: PathBuf,
    previous: PathBuf,
}

impl LuaRunner {
    fn new() -> Result<LuaRunner, String> {
        let registry = Arc::new(grsh::default_registry().map_err(|e| e.to_string())?);
        let dir = std::env::temp_dir().join(format!("grsh-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| format!("cannot make {}: {e}", dir.display()))?;
        std::fs::write(dir.join("tri.obj"), b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").map_err(|e| e.to_string())?;
        std::fs::write(dir.join("strands.txt"), b"0 0 0 0.01\n0 1 0 0.01\n\n1 0 0 0.01\n1 1 0 0.005\n")
            .map_err(|e| e.to_string())?;
        // Renders are small and growth is bounded by the budget: a script that asks for
        // more must be refused with an error, never abort.
        grsh_engine::budget::set_limit(2 << 30);
        // Scripts name their outputs relative to the working folder, which the sandbox
        // confines writes to: work in the private folder.
        let previous = std::env::current_dir().map_err(|e| e.to_string())?;
        std::env::set_current_dir(&dir).map_err(|e| format!("cannot enter {}: {e}", dir.display()))?;
        Ok(LuaRunner { registry, dir, previous })
    }

    fn run(&self, script: &[u8]) -> Outcome {
        let path = self.dir.join("fuzz.lua");
        if let Err(e) = std::fs::write(&path, script) {
            return Outcome::Broken(format!("cannot write the script: {e}"));
        }
        let options = grsh_gr::SessionOptions {
            quiet: true,
            sandbox: true,
            time_limit: Some(5.0),
            lua_memory_limit: Some(256 << 20),
            ..Default::default()
        };
        let session = match grsh_gr::Session::new(self.registry.clone(), options) {
            Ok(s) => s,
            Err(e) => return Outcome::Broken(format!("cannot start a session: {e}")),
        };
        let outcome = match session.run_file(&path, &[]) {
            Ok(_) => Outcome::Ok,
            Err(e) => Outcome::Refused(e.to_string()),
        };
        // Nothing may appear outside the folder.
        if self.dir.parent().is_some_and(|p| p.join("escape.txt").exists()) {
            return Outcome::Broken("a sandboxed script wrote outside its folder".into());
        }
        outcome
    }
}

impl Drop for LuaRunner {
    fn drop(&mut self) {
        let _ = std::env::set_current_dir(&self.previous);
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

// ---------------------------------------------------------------------------------------
// The loop

/// An outcome's class: errors with their numbers masked, so that "line 3" and "line 4"
/// are one class.
fn signature(outcome: &Outcome) -> String {
    match outcome {
        Outcome::Ok => "ok".into(),
        Outcome::Refused(m) | Outcome::Broken(m) => {
            // Quoted input and numbers vary from mutant to mutant without reaching a new
            // check: the class is the message up to its first quote, numbers masked, and
            // every Lua syntax error is one class.
            if m.starts_with("syntax error") {
                return "syntax error".into();
            }
            let mut masked = String::new();
            for c in m.chars().take_while(|c| !"`'\"".contains(*c)).take(100) {
                if !c.is_ascii_digit() {
                    masked.push(c);
                } else if !masked.ends_with('#') {
                    masked.push('#');
                }
            }
            masked
        }
    }
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

fn load_corpus(dir: &Path) -> Vec<Vec<u8>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_file()).collect())
        .unwrap_or_default();
    files.sort();
    files.iter().filter_map(|p| std::fs::read(p).ok()).collect()
}

struct Report {
    execs: u64,
    seconds: f64,
    corpus: usize,
    classes: usize,
    findings: Vec<PathBuf>,
    slow: usize,
}

fn save_finding(cli: &Cli, target: &Target, input: &[u8], why: &str) -> PathBuf {
    let _ = std::fs::create_dir_all(&cli.crashes);
    let path = cli.crashes.join(format!("{}-{:016x}.{}", target.name, fnv(input), target.ext));
    let _ = std::fs::write(&path, input);
    let _ = std::fs::write(path.with_extension(format!("{}.why", target.ext)), why);
    eprintln!("grsh-fuzz: {}: FINDING, saved as {}: {why}", target.name, path.display());
    path
}

/// Keeps an input that ran longer than [`SLOW_SECONDS`]: worth a look (a loop that
/// does not end would never come back), but not a failure, since a valid scene may be
/// big.
fn save_slow(cli: &Cli, target: &Target, input: &[u8], seconds: f64) {
    let path = cli.crashes.join(format!("slow-{}-{:016x}.{}", target.name, fnv(input), target.ext));
    let _ = std::fs::write(&path, input);
    eprintln!("grsh-fuzz: {}: slow input ({seconds:.1} s), saved as {}", target.name, path.display());
}

/// Runs one input, catching panics; the outcome and the seconds it took.
fn run_one(target: &Target, lua: Option<&LuaRunner>, input: &[u8]) -> (Outcome, f64) {
    publish(input);
    let started = Instant::now();
    let result = panic::catch_unwind(AssertUnwindSafe(|| match lua {
        Some(l) => l.run(input),
        None if target.name.starts_with("self-test") => run_self_test(target.name, input),
        None => run_reader(target.name, input),
    }));
    let seconds = started.elapsed().as_secs_f64();
    let outcome = match (result, take_panic()) {
        (_, Some(message)) => Outcome::Broken(format!("panicked: {message}")),
        (Err(_), None) => Outcome::Broken("panicked".into()),
        (Ok(o), None) => o,
    };
    (outcome, seconds)
}

fn fuzz(cli: &Cli, target: &Target, rng: &mut Rng) -> Result<Report, String> {
    let lua = if target.name == "lua" { Some(LuaRunner::new()?) } else { None };
    let _ = std::fs::create_dir_all(&cli.crashes);
    let abort_path = cli.crashes.join(format!("{}-aborted.{}", target.name, target.ext));
    let c = CString::new(abort_path.to_string_lossy().as_bytes()).map_err(|e| e.to_string())?;
    ABORT_PATH.store(c.into_raw(), Ordering::SeqCst);

    let mut corpus = (target.builtin_seeds)();
    corpus.extend(load_corpus(&cli.corpus.join(target.name)));
    let mut seen = HashSet::new();
    let mut report = Report { execs: 0, seconds: 0.0, corpus: 0, classes: 0, findings: Vec::new(), slow: 0 };
    let deadline = Duration::from_secs_f64(cli.seconds.max(0.0));
    let started = Instant::now();
    let mut i = 0usize;
    while started.elapsed() < deadline {
        // The seeds run as they are first; then mutants of the corpus, and for the Lua
        // target fresh generated scripts half of the time.
        let input = if i < corpus.len() && report.execs < corpus.len() as u64 {
            corpus[i].clone()
        } else if lua.is_some() && (corpus.is_empty() || rng.chance(0.5)) {
            lua_script(rng)
        } else {
            let a = rng.below(corpus.len());
            let b = rng.below(corpus.len());
            mutate(rng, &corpus[a], &corpus[b], target.text)
        };
        i += 1;
        let (outcome, seconds) = run_one(target, lua.as_ref(), &input);
        report.execs += 1;
        if let Outcome::Broken(why) = &outcome {
            // One file per kind of finding; the first one ends the target unless asked
            // to go on.
            if !seen.contains(&signature(&outcome)) {
                report.findings.push(save_finding(cli, target, &input, why));
            }
            if !cli.keep_going {
                seen.insert(signature(&outcome));
                break;
            }
        } else if seconds > SLOW_SECONDS {
            report.slow += 1;
            save_slow(cli, target, &input, seconds);
        }
        if cli.verbose && !seen.contains(&signature(&outcome)) {
            eprintln!("grsh-fuzz: {}: new outcome: {}", target.name, signature(&outcome));
        }
        if seen.insert(signature(&outcome)) && corpus.len() < MAX_CORPUS {
            corpus.push(input);
        }
    }
    report.seconds = started.elapsed().as_secs_f64();
    report.corpus = corpus.len();
    report.classes = seen.len();
    Ok(report)
}

/// The run's exit status, pointing at the findings when there are any.
fn finish(failed: bool, cli: &Cli) -> ExitCode {
    if failed {
        eprintln!("grsh-fuzz: findings are in {}", cli.crashes.display());
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

fn print_header() {
    println!("{:<11} {:>9} {:>9} {:>10} {:>8} {:>8}", "target", "execs", "execs/s", "classes", "corpus", "findings");
}

/// FNV-1a of a target's name: what its random stream is seeded with, besides `--seed`.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Runs the targets in `cli.jobs` child processes of this program, the targets dealt out
/// in turn, and prints their rows under one header once all have finished. Fails when any
/// child does (a finding, an error, or a child killed by an abort, whose input its
/// handler saved).
fn fuzz_in_processes(cli: &Cli, chosen: &[&Target]) -> ExitCode {
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("grsh-fuzz: error: cannot find this program to run its targets in parallel: {e}");
            return ExitCode::FAILURE;
        }
    };
    let groups = cli.jobs.min(chosen.len());
    let mut children = Vec::new();
    for g in 0..groups {
        let names: Vec<&str> = chosen.iter().skip(g).step_by(groups).map(|t| t.name).collect();
        let mut cmd = std::process::Command::new(&exe);
        cmd.args(&names)
            .arg("--seconds")
            .arg(cli.seconds.to_string())
            .arg("--seed")
            .arg(cli.seed.to_string())
            .arg("--corpus")
            .arg(&cli.corpus)
            .arg("--crashes")
            .arg(&cli.crashes)
            .arg("--no-header")
            .stdout(std::process::Stdio::piped());
        if cli.keep_going {
            cmd.arg("--keep-going");
        }
        if cli.verbose {
            cmd.arg("--verbose");
        }
        match cmd.spawn() {
            Ok(child) => children.push((names.join(", "), child)),
            Err(e) => {
                eprintln!("grsh-fuzz: error: cannot start a fuzzing process for {}: {e}", names.join(", "));
                return ExitCode::FAILURE;
            }
        }
    }
    print_header();
    let mut failed = false;
    for (names, child) in children {
        match child.wait_with_output() {
            Ok(out) => {
                print!("{}", String::from_utf8_lossy(&out.stdout));
                if !out.status.success() {
                    eprintln!("grsh-fuzz: the process fuzzing {names} ended with {}", out.status);
                    failed = true;
                }
            }
            Err(e) => {
                eprintln!("grsh-fuzz: error: waiting for the process fuzzing {names}: {e}");
                failed = true;
            }
        }
    }
    finish(failed, cli)
}

fn main() -> ExitCode {
    let mut cli = Cli::parse();
    // The Lua target works in its own folder: make the folders named here absolute first.
    if let Ok(cwd) = std::env::current_dir() {
        cli.corpus = cwd.join(&cli.corpus);
        cli.crashes = cwd.join(&cli.crashes);
    }
    install_hooks();
    let names: Vec<String> =
        if cli.targets.is_empty() { TARGETS.iter().map(|t| t.name.to_string()).collect() } else { cli.targets.clone() };
    let mut chosen = Vec::new();
    for n in &names {
        match TARGETS.iter().chain(&SELF_TESTS).find(|t| t.name == n) {
            Some(t) => chosen.push(t),
            None => {
                let valid: Vec<&str> = TARGETS.iter().map(|t| t.name).collect();
                eprintln!("grsh-fuzz: error: no target `{n}`; the targets are {}", valid.join(", "));
                return ExitCode::from(2);
            }
        }
    }
    if let Some(file) = &cli.replay {
        let [target] = chosen.as_slice() else {
            eprintln!("grsh-fuzz: error: --replay needs exactly one target");
            return ExitCode::from(2);
        };
        let input = match std::fs::read(file) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("grsh-fuzz: error: cannot read {}: {e}", file.display());
                return ExitCode::from(2);
            }
        };
        let lua = if target.name == "lua" {
            match LuaRunner::new() {
                Ok(l) => Some(l),
                Err(e) => {
                    eprintln!("grsh-fuzz: error: {e}");
                    return ExitCode::FAILURE;
                }
            }
        } else {
            None
        };
        let (outcome, seconds) = run_one(target, lua.as_ref(), &input);
        return match outcome {
            Outcome::Ok => {
                println!("{}: accepted in {seconds:.3} s", file.display());
                ExitCode::SUCCESS
            }
            Outcome::Refused(m) => {
                println!("{}: refused in {seconds:.3} s: {m}", file.display());
                ExitCode::SUCCESS
            }
            Outcome::Broken(m) => {
                println!("{}: FINDING: {m}", file.display());
                ExitCode::FAILURE
            }
        };
    }
    if cli.jobs > 1 && chosen.len() > 1 {
        return fuzz_in_processes(&cli, &chosen);
    }
    let mut failed = false;
    if !cli.no_header {
        print_header();
    }
    for target in chosen {
        // A stream of its own per target, so that the inputs a target runs do not depend
        // on which targets ran before it or beside it.
        let mut rng = Rng(cli.seed ^ name_hash(target.name));
        match fuzz(&cli, target, &mut rng) {
            Ok(r) => {
                println!(
                    "{:<11} {:>9} {:>9.0} {:>10} {:>8} {:>8}{}",
                    target.name,
                    r.execs,
                    r.execs as f64 / r.seconds.max(1e-9),
                    r.classes,
                    r.corpus,
                    r.findings.len(),
                    if r.slow > 0 { format!(" ({} slow)", r.slow) } else { String::new() }
                );
                failed |= !r.findings.is_empty();
            }
            Err(e) => {
                eprintln!("grsh-fuzz: error: {}: {e}", target.name);
                failed = true;
            }
        }
    }
    finish(failed, &cli)
}
