//! `grsh bench`: the speed figures the project tracks.
//!
//! For each scene it measures (a) the whole process, start to PNG written, by running
//! this same executable as a child the way a user would, and (b) in-process render
//! statistics: the acceleration structure's build time and rays per second per thread.
//! Primary and shadow throughputs come from two renders of the same scene, with and
//! without shadow rays: the first gives primary rays (with shading) over its trace time,
//! the difference of the two times gives the shadow rays' share.
//!
//! Everything it measures runs from an installed binary: the head mesh and the face
//! demo's scene module are built into the executable and written to a temporary folder
//! at run time ([`Bundle`]); the ray-tracing scenes are CS488's `nonhier.lua` and
//! `macho-cows.lua` when `--scenes` or `../shared/cs488/a4-2024` has them (course files,
//! which grsh cannot ship), else grsh's own stand-ins of the same kind and size
//! ([`SPHERES`], [`ARCHES`]). The output says which.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::Registry;
use grsh_gr::{RenderRecord, Session, SessionOptions};

use crate::icosphere::{icosahedron, icosphere, unit as normalise};

/// Which measurements to make.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Suite {
    /// Ray tracing: nonhier.lua and macho-cows.lua at 512² (or grsh's stand-ins for them).
    Rays,
    /// Hair growth: the standard groom (50,000 strands × 16 segments) with a Lua force
    /// field and with a constant force.
    Hair,
    /// The standard hair frame: the standard groom on the CC0 head at 512², one light,
    /// full hair lighting, hair shadows (6 × 512² deep opacity maps unless `--set` chooses
    /// others: the title says which), the ray-traced head, the GL blend pass.
    Frame,
    /// The face demo's frames (examples/face.lua, the seed's long hair, `seed_long`, so
    /// that the figures compare with earlier ones, at its window's scene size):
    /// interactive preview frames while the head turns, Hair Lighting, Ray Trace; the
    /// first two also with `strand_lines = "gl"` (the hair's lines as GL_LINES), in turn.
    /// It names the GL device: Hair Lighting's target is 0.4 s on llvmpipe, 60 fps on a GPU.
    Face,
    /// The physically based path tracer on the Mitsuba 3 reference scenes: time and
    /// error against the references (not part of `all`).
    Pbr,
    /// The path-traced bob (the face demo's `seed_bob`, `--resolution`² at `--spp`) in one
    /// process against `--tiles` tiles as array tasks on the Slurm cluster that sbatch
    /// reaches (SLURM_CONF; scripts/slurm-one-node.sh starts a private one-node one):
    /// the overhead per task and the time per task (not part of `all`).
    Cluster,
    /// Everything but `pbr` and `cluster`.
    All,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// What to measure.
    #[arg(value_enum, default_value = "all")]
    suite: Suite,

    /// Folder holding nonhier.lua, macho-cows.lua and their OBJ files
    /// [default: ../shared/cs488/a4-2024 when it exists, else grsh's own stand-in scenes].
    #[arg(long, value_name = "DIR")]
    scenes: Option<PathBuf>,

    /// Image width and height in pixels.
    #[arg(long, value_name = "N", default_value_t = 512)]
    resolution: u32,

    /// The examples folder, for the face benchmark [default: ./examples when it holds
    /// lib/face_scene.lua, else the copy built into grsh].
    #[arg(long, value_name = "DIR")]
    examples: Option<PathBuf>,

    /// Repetitions of each measurement; the best and the median are printed.
    #[arg(long, value_name = "N", default_value_t = 5)]
    runs: usize,

    /// The physically based reference scenes, for `pbr` [default:
    /// ../shared/reference/hair-pbr beside the source tree].
    #[arg(long, value_name = "DIR")]
    reference: Option<PathBuf>,

    /// Samples per pixel, for `pbr` [default: each scene's own: 64 for ball and swatch,
    /// 16 for bob].
    #[arg(long, value_name = "N")]
    spp: Option<u32>,

    /// For `pbr`: install Mitsuba 3 (the `mitsuba` wheel) into a virtual environment in
    /// grsh's cache folder when it is not there yet, to time it side by side. Its LLVM
    /// variant also needs libLLVM (Debian: `apt-get install libllvm19`).
    #[arg(long)]
    install_mitsuba: bool,

    /// For `cluster`: the image's width and height [default: 256; the issue's figure is 1024].
    #[arg(long, value_name = "N", default_value_t = 256)]
    cluster_resolution: u32,

    /// For `cluster`: samples per pixel [default: 16; the issue's figure is 256].
    #[arg(long, value_name = "N", default_value_t = 16)]
    cluster_spp: u32,

    /// For `cluster`: tiles, one array task each.
    #[arg(long, value_name = "N", default_value_t = 4)]
    tiles: u32,
}

struct Case {
    script: &'static str,
    samples: u32,
}

/// CS488's scenes, found in `--scenes` or `../shared/cs488/a4-2024`.
const COURSE_CASES: &[Case] =
    &[Case { script: "nonhier.lua", samples: 1 }, Case { script: "macho-cows.lua", samples: 4 }];

/// grsh's stand-ins for them, written into the [`Bundle`].
const OWN_CASES: &[Case] = &[Case { script: "spheres.lua", samples: 1 }, Case { script: "arches.lua", samples: 4 }];

/// The head mesh (CC0, examples/assets/head) and the face demo's scene module, built into
/// the binary so that the benchmarks run from an installed copy.
const HEAD_OBJ: &str = include_str!("../examples/assets/head/head.obj");
const FACE_SCENE_LUA: &str = include_str!("../examples/lib/face_scene.lua");
const TIE_OBJ: &str = include_str!("../examples/assets/tie.obj");

/// The stand-in for nonhier.lua: the same spheres, box, materials and lights, with a
/// stellated icosahedron (`spiky.obj`, 60 triangles) where nonhier has a small stellated
/// dodecahedron (60 triangles).
const SPHERES: &str = r#"-- grsh bench's stand-in for CS488's nonhier.lua: spheres, a box, a spiky mesh, two lights.
mat1 = gr.material({0.7, 1.0, 0.7}, {0.5, 0.7, 0.5}, 25)
mat2 = gr.material({0.5, 0.5, 0.5}, {0.5, 0.7, 0.5}, 25)
mat3 = gr.material({1.0, 0.6, 0.1}, {0.5, 0.7, 0.5}, 25)
mat4 = gr.material({0.7, 0.6, 1.0}, {0.5, 0.4, 0.8}, 25)
root = gr.node('root')
for _, s in ipairs({{'s1', {0, 0, -400}, 100, mat1}, {'s2', {200, 50, -100}, 150, mat1},
                    {'s3', {0, -1200, -500}, 1000, mat2}, {'s4', {-150, -85, 150}, 30, mat3},
                    {'s5', {0, 100, -250}, 25, mat1}}) do
  local n = gr.nh_sphere(s[1], s[2], s[3]); n:set_material(s[4]); root:add_child(n)
end
b1 = gr.nh_box('b1', {-200, -225, 100}, 100)
b1:set_material(mat4)
root:add_child(b1)
spiky = gr.mesh('spiky', 'spiky.obj')
spiky:set_material(mat3)
root:add_child(spiky)
white_light = gr.light({-100.0, 150.0, 400.0}, {0.9, 0.9, 0.9}, {1, 0, 0})
magenta_light = gr.light({400.0, 100.0, 150.0}, {0.7, 0.0, 0.7}, {1, 0, 0})
gr.render(root, 'spheres.png', 512, 512, {0, 0, 800}, {0, 0, -1}, {0, 1, 0}, 50,
          {0.3, 0.3, 0.3}, {white_light, magenta_light})
"#;

/// The stand-in for macho-cows.lua: a ring of six instanced arches (boxes and a squashed
/// sphere), three instances of a ~4,400-face mesh (the head, where macho-cows has its
/// ~5,800-face cow), a geodesic sphere altar (`geodesic.obj`, 320 triangles, where it has
/// a buckyball) on a floor (`floor.obj`), one light.
const ARCHES: &str = r#"-- grsh bench's stand-in for CS488's macho-cows.lua: instanced arches and meshes.
stone = gr.material({0.8, 0.7, 0.7}, {0.0, 0.0, 0.0}, 0)
grass = gr.material({0.1, 0.7, 0.1}, {0.0, 0.0, 0.0}, 0)
hide = gr.material({0.84, 0.6, 0.53}, {0.3, 0.3, 0.3}, 20)
arc = gr.node('arc')
arc:translate(0, 0, -10)
p1 = gr.nh_box('p1', {0, 0, 0}, 1); arc:add_child(p1); p1:set_material(stone)
p1:scale(0.8, 4, 0.8); p1:translate(-2.4, 0, -0.4)
p2 = gr.nh_box('p2', {0, 0, 0}, 1); arc:add_child(p2); p2:set_material(stone)
p2:scale(0.8, 4, 0.8); p2:translate(1.6, 0, -0.4)
s = gr.nh_sphere('s', {0, 0, 0}, 1); arc:add_child(s); s:set_material(stone)
s:scale(4, 0.6, 0.6); s:translate(0, 4, 0)
-- The head spans y 5.9 to 8.5 in its own units: 2.6 tall, like the cow's 2 after scaling.
head = gr.mesh('head', 'head.obj')
head:set_material(hide)
head:translate(0, -7.2, -0.6)
head:scale(0.8, 0.8, 0.8)
scene = gr.node('scene')
scene:rotate('X', 23)
floor = gr.mesh('floor', 'floor.obj'); scene:add_child(floor); floor:set_material(grass)
floor:scale(30, 30, 30)
altar = gr.mesh('altar', 'geodesic.obj'); scene:add_child(altar); altar:set_material(stone)
altar:scale(1.5, 1.5, 1.5)
for i, pt in ipairs({{{1, 1.3, 14}, 20}, {{5, 1.3, -11}, 180}, {{-5.5, 1.3, -3}, -60}}) do
  local h = gr.node('head' .. i)
  scene:add_child(h); h:add_child(head)
  h:scale(1.4, 1.4, 1.4); h:rotate('Y', pt[2]); h:translate(pt[1][1], pt[1][2], pt[1][3])
end
for i = 1, 6 do
  local a = gr.node('arc' .. i)
  a:rotate('Y', (i - 1) * 60)
  scene:add_child(a); a:add_child(arc)
end
gr.render(scene, 'arches.png', 256, 256, {0, 2, 30}, {0, 0, -1}, {0, 1, 0}, 50,
          {0.4, 0.4, 0.4}, {gr.light({200, 202, 430}, {0.8, 0.8, 0.8}, {1, 0, 0})})
"#;

/// A temporary folder holding what the benchmarks need that grsh carries inside itself:
/// `head.obj`, `examples/lib/face_scene.lua` (with `examples/assets/head/head.obj` and the
/// ponytail's `examples/assets/tie.obj`), the
/// stand-in scenes and their meshes. Removed when dropped.
pub struct Bundle {
    dir: PathBuf,
}

impl Bundle {
    pub fn new() -> Result<Bundle, String> {
        let dir = std::env::temp_dir().join(format!("grsh-bench-files-{}", std::process::id()));
        let bundle = Bundle { dir };
        let write = |rel: &str, contents: &str| -> Result<(), String> {
            let p = bundle.dir.join(rel);
            if let Some(parent) = p.parent() {
                std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
            }
            std::fs::write(&p, contents).map_err(|e| format!("{}: {e}", p.display()))
        };
        write("scenes/head.obj", HEAD_OBJ)?;
        write("scenes/spheres.lua", SPHERES)?;
        write("scenes/arches.lua", ARCHES)?;
        write("scenes/spiky.obj", &spiky_obj())?;
        write("scenes/geodesic.obj", &geodesic_obj())?;
        write("scenes/floor.obj", "v -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nf 4 3 2 1\n")?;
        write("examples/lib/face_scene.lua", FACE_SCENE_LUA)?;
        write("examples/assets/head/head.obj", HEAD_OBJ)?;
        write("examples/assets/tie.obj", TIE_OBJ)?;
        Ok(bundle)
    }

    pub fn path(&self) -> &Path {
        &self.dir
    }
}

impl Drop for Bundle {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn obj_text(v: &[[f64; 3]], f: &[[usize; 3]]) -> String {
    let mut s = String::new();
    for p in v {
        s.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
    }
    for t in f {
        s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    s
}

/// A stellated icosahedron: a pyramid on every face, 60 triangles, about 70 across and
/// centred where nonhier.lua's dodecahedron is, (-150, 200, -100).
fn spiky_obj() -> String {
    let (mut v, f) = icosahedron();
    let mut faces = Vec::new();
    for t in &f {
        let c = (0..3).map(|k| (v[t[0]][k] + v[t[1]][k] + v[t[2]][k]) / 3.0).collect::<Vec<_>>();
        let apex = normalise([c[0], c[1], c[2]]).map(|x| x * 1.6);
        v.push(apex);
        let a = v.len() - 1;
        faces.extend([[t[0], t[1], a], [t[1], t[2], a], [t[2], t[0], a]]);
    }
    let placed: Vec<[f64; 3]> =
        v.iter().map(|p| [p[0] * 45.0 - 150.0, p[1] * 45.0 + 200.0, p[2] * 45.0 - 100.0]).collect();
    obj_text(&placed, &faces)
}

/// The icosahedron subdivided twice onto the unit sphere: 320 triangles.
fn geodesic_obj() -> String {
    let (v, f) = icosphere(2);
    obj_text(&v, &f)
}

pub fn run(args: &BenchArgs, registry: Arc<Registry>, base: SessionOptions) -> Result<(), String> {
    let bundle = Bundle::new()?;
    if matches!(args.suite, Suite::Rays | Suite::All) {
        rays(args, &bundle, registry.clone(), base.clone())?;
    }
    if matches!(args.suite, Suite::Hair | Suite::All) {
        hair(args, registry.clone(), base.clone())?;
    }
    if matches!(args.suite, Suite::Frame | Suite::All) {
        frame(args, &bundle, registry.clone(), base.clone())?;
    }
    if matches!(args.suite, Suite::Face | Suite::All) {
        face(args, &bundle, registry.clone(), base)?;
    }
    // The physically based figures take minutes and the project's reference scenes, so
    // `all` leaves them to `grsh bench pbr`.
    if args.suite == Suite::Pbr {
        let opts = crate::bench_pbr::PbrOptions {
            reference: args.reference.clone(),
            spp: args.spp,
            runs: args.runs,
            install_mitsuba: args.install_mitsuba,
            bundle: bundle.path().to_path_buf(),
        };
        crate::bench_pbr::run(registry, opts)?;
    }
    // It needs a cluster, and it renders minutes of path tracing: on its own only.
    if args.suite == Suite::Cluster {
        crate::bench_cluster::run(&bundle, args.cluster_resolution, args.cluster_spp, args.tiles)?;
    }
    Ok(())
}

/// The standard hair frame, as a script; `HEAD` is replaced by the head mesh's path.
const FRAME: &str = r#"
local a, b, c, p = 0.79, 0.97, 1.03, 1.6075
local area = 4 * math.pi * (((a*b)^p + (a*c)^p + (b*c)^p) / 3) ^ (1 / p)
local skin = gr.material({0.85, 0.64, 0.52}, {0.15, 0.12, 0.10}, 12)
root = gr.node('root')
head = gr.mesh('head', 'HEAD')
head:set_material(skin)
root:add_child(head)
hair = gr.hair('hair', {centre = {0, 7.55, 0.60}, radii = {a, b, c}, density = 50000 / area * 1.04,
                        segments = 16, length = 1.2, force = {0, -9, -1.5}, seed = 11})
root:add_child(hair)
bench_stats = hair:stats()
gr.render(root, 'frame.png', 512, 512, {0, 7.3, 8}, {0, -0.05, -1}, {0, 1, 0}, 30, {0.3, 0.3, 0.3},
          {gr.light({4, 11, 9}, {0.9, 0.88, 0.85}, {1, 0, 0})})
"#;

fn frame(args: &BenchArgs, bundle: &Bundle, registry: Arc<Registry>, base: SessionOptions) -> Result<(), String> {
    let head = bundle.path().join("scenes/head.obj");
    let runs = args.runs.max(1);
    let work = std::env::temp_dir().join(format!("grsh-bench-frame-{}", std::process::id()));
    std::fs::create_dir_all(&work).map_err(|e| format!("{}: {e}", work.display()))?;
    let script = work.join("frame.lua");
    std::fs::write(&script, FRAME.replace("HEAD", &head.display().to_string())).map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    println!(
        "\nthe standard hair frame (512², 1 light, {}), best and median of {runs} runs (load average {})",
        frame_shadows(&registry, &base),
        load_average()
    );
    println!("head mesh: built into grsh (examples/assets/head/head.obj), written to {}", head.display());
    let result = (|| -> Result<(), String> {
        let mut wall = Vec::new();
        for _ in 0..runs {
            let t = Instant::now();
            let status = Command::new(&exe)
                .current_dir(&work)
                .arg("--quiet")
                .args(setting_args(&base))
                .arg(&script)
                .status()
                .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
            wall.push(t.elapsed().as_secs_f64());
            if !status.success() {
                return Err(format!("the frame script failed ({status})"));
            }
        }
        wall.sort_by(f64::total_cmp);
        // In-process, for the stages.
        let session = Session::new(registry.clone(), SessionOptions { quiet: true, ..base.clone() })
            .map_err(|e| e.to_string())?;
        let cwd = std::env::current_dir().map_err(|e| e.to_string())?;
        std::env::set_current_dir(&work).map_err(|e| e.to_string())?;
        let outcome = session.run_file(&script, &[]);
        std::env::set_current_dir(cwd).map_err(|e| e.to_string())?;
        let outcome = outcome.map_err(|e| e.to_string())?;
        let stats: mlua::Table = session.lua().globals().get("bench_stats").map_err(|e| e.to_string())?;
        let strands: f64 = stats.get("strands").unwrap_or(f64::NAN);
        let segments: f64 = stats.get("segments").unwrap_or(f64::NAN);
        let grow: f64 = stats.get("seconds").unwrap_or(f64::NAN);
        let record = outcome.renders.first().ok_or("the frame script rendered nothing")?;
        println!("script → PNG, whole process: {:.3} s best, {:.3} s median", wall[0], wall[wall.len() / 2]);
        println!("{strands} strands, {segments} segments; growth {:.1} ms", grow * 1e3);
        let mut line = Vec::new();
        for (name, secs) in &record.stages {
            line.push(format!("{name} {:.1} ms", secs * 1e3));
        }
        println!("stages: {}", line.join(", "));
        if let Some((_, draw)) = record.stages.iter().find(|(n, _)| *n == "draw") {
            println!("blend pass: {:.2} M segments/s", segments / draw / 1e6);
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&work);
    result
}

/// The command line's frame settings again, as flags for a child `grsh`: the whole-process
/// figure is then measured with the same stages as the in-process one (and the title).
fn setting_args(base: &SessionOptions) -> Vec<String> {
    use grsh_engine::ParamValue;
    let mut out = Vec::new();
    for (k, v) in &base.settings.entries {
        let v = match v {
            ParamValue::Number(x) => x.to_string(),
            ParamValue::Count(n) => n.to_string(),
            ParamValue::Bool(b) => b.to_string(),
            ParamValue::Text(t) => t.clone(),
            ParamValue::Vector(p) => format!("{},{},{}", p.x, p.y, p.z),
            // Not something the command line can say.
            ParamValue::Planes(_) => continue,
        };
        out.extend(["--set".to_string(), format!("{k}={v}")]);
    }
    // The lenient settings come from two flags only (see `main_with`).
    if let Some(ParamValue::Number(n)) = base.soft_settings.get("resolution") {
        out.extend(["--shadow-resolution".to_string(), n.to_string()]);
    }
    if base.soft_settings.get("density").is_some() {
        out.extend(["--hair".to_string(), "quick".to_string()]);
    }
    out
}

/// The standard frame's hair shadows as `gr.render` will make them under the command
/// line's settings (`--set shadows=...`, `--set resolution=...`, `--shadow-resolution`):
/// the frame benchmark's title says what it measured, not what the defaults are.
fn frame_shadows(registry: &Registry, base: &SessionOptions) -> String {
    let plan = match grsh_gr::frame_plan(registry, grsh_gr::FrameMode::RayTrace, &Default::default(), base) {
        Ok(plan) => plan,
        Err(e) => return format!("shadows unknown: {e}"),
    };
    let Some((provider, params)) = &plan.shadows else { return "no hair shadows".into() };
    let name = provider.name();
    let mut what = match params.count("resolution") {
        // Both providers render six 90° faces per light.
        Ok(r) => format!("{name} shadows, 6 × {r}² maps"),
        Err(_) => format!("{name} shadows"),
    };
    if let Ok(layers) = params.count("layers") {
        what.push_str(&format!(" of {layers} layers"));
    }
    what
}

/// The standard groom, as a script: `FORCE` is replaced by the force parameter and
/// `EXTRA` by further keys (modifiers, guides).
const GROOM: &str = r#"
-- Gravity plus a styling term: a sweep towards the back that grows with distance from
-- the crown, and a little pull towards the face's midline.
function style(theta, phi, fx, fy, fz, x, y, z)
  local sweep = 0.35 * (1.1 - y)
  return {-0.15 * x, -1.0, -sweep}
end
-- The ellipsoid's area (Knud Thomsen's formula) sets the density for 50,000 strands.
local a, b, c, p = 0.9, 1.1, 1.0, 1.6075
local area = 4 * math.pi * (((a*b)^p + (a*c)^p + (b*c)^p) / 3) ^ (1 / p)
groom = gr.hair('groom', {radii = {a, b, c}, density = 50000 / area, segments = 16,
                          length = 0.7, force = FORCE, seed = 7EXTRA})
bench_stats = groom:stats()
"#;

/// The hair benchmark's cases: label, force, extra keys of `gr.hair`.
const HAIR_CASES: &[(&str, &str, &str)] = &[
    ("Lua function", "style", ""),
    ("constant", "{0, -1, 0}", ""),
    (
        "Lua + clump/curl/frizz",
        "style",
        ", modifiers = {{'clump', {count = 300, strength = 0.6}}, {'curl', {radius = 0.015, frequency = 6}}, \
         {'frizz', {amplitude = 0.02}}}",
    ),
    ("500 guides + Lua", "style", ", guides = 500"),
];

fn hair(args: &BenchArgs, registry: Arc<Registry>, base: SessionOptions) -> Result<(), String> {
    let runs = args.runs.max(1);
    let work = std::env::temp_dir().join(format!("grsh-bench-hair-{}", std::process::id()));
    std::fs::create_dir_all(&work).map_err(|e| format!("{}: {e}", work.display()))?;
    println!("\nhair growth: the standard groom, best and median of {runs} runs (load average {})", load_average());
    println!(
        "{:<22} {:>8} {:>9}  {:>17}  {:>11} {:>13}  {:>8}",
        "force", "strands", "segments", "script → strands", "strands/s", "segments/s", "in Lua"
    );
    let result = (|| -> Result<(), String> {
        for (label, force, extra) in HAIR_CASES {
            let script = work.join("groom.lua");
            std::fs::write(&script, GROOM.replace("FORCE", force).replace("EXTRA", extra))
                .map_err(|e| e.to_string())?;
            let mut times = Vec::new();
            let mut last = Vec::new();
            for _ in 0..runs {
                let session = Session::new(registry.clone(), SessionOptions { quiet: true, ..base.clone() })
                    .map_err(|e| e.to_string())?;
                let t = Instant::now();
                session.run_file(&script, &[]).map_err(|e| e.to_string())?;
                times.push(t.elapsed().as_secs_f64());
                let stats: mlua::Table = session.lua().globals().get("bench_stats").map_err(|e| e.to_string())?;
                last = stats.pairs::<String, f64>().filter_map(|kv| kv.ok()).collect();
            }
            times.sort_by(f64::total_cmp);
            let get = |k: &str| last.iter().find(|(n, _)| n == k).map_or(f64::NAN, |(_, v)| *v);
            let (strands, segments) = (get("strands"), get("segments"));
            let best = times[0];
            let lua_share = get("script_seconds") / get("seconds");
            println!(
                "{:<22} {:>8} {:>9}  {:>7.3} / {:<7.3}s  {:>11.0} {:>13.0}  {:>7.0}%",
                label,
                strands,
                segments,
                best,
                times[times.len() / 2],
                strands / best,
                segments / best,
                100.0 * lua_share
            );
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&work);
    result
}

fn rays(args: &BenchArgs, bundle: &Bundle, registry: Arc<Registry>, base: SessionOptions) -> Result<(), String> {
    let course = PathBuf::from("../shared/cs488/a4-2024");
    let (dir, cases, source) = match &args.scenes {
        Some(d) => (d.clone(), COURSE_CASES, format!("CS488's scenes from {} (--scenes)", d.display())),
        None if course.join("nonhier.lua").is_file() && course.join("macho-cows.lua").is_file() => {
            (course.clone(), COURSE_CASES, format!("CS488's scenes from {}", course.display()))
        }
        None => {
            let d = bundle.path().join("scenes");
            let source = format!(
                "grsh's own stand-ins for CS488's nonhier.lua and macho-cows.lua (spheres.lua, arches.lua; \
                 built into grsh, written to {}); pass --scenes DIR, or run beside ../shared/cs488, for the course's",
                d.display()
            );
            (d, OWN_CASES, source)
        }
    };
    let dir = dir.canonicalize().map_err(|e| format!("{}: {e}", dir.display()))?;
    let runs = args.runs.max(1);
    let n = args.resolution;
    let work = std::env::temp_dir().join(format!("grsh-bench-{}", std::process::id()));
    std::fs::create_dir_all(&work).map_err(|e| format!("{}: {e}", work.display()))?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find grsh's own executable: {e}"))?;

    println!("grsh bench: {n}x{n}, best and median of {runs} runs, {} threads", rayon::current_num_threads());
    println!("scenes: {source}");
    println!("load average before: {}", load_average());
    println!(
        "{:<15} {:>3}  {:>22}  {:>10}  {:>18}  {:>17}",
        "scene", "spp", "whole process (s)", "BVH (ms)", "primary Mrays/s/t", "shadow Mrays/s/t"
    );
    let result = (|| -> Result<(), String> {
        for case in cases {
            let script = dir.join(case.script);
            if !script.is_file() {
                return Err(format!("{} is missing", script.display()));
            }
            // (a) The whole process, as a user runs it.
            let mut wall = Vec::new();
            for _ in 0..runs {
                let t = Instant::now();
                let status = Command::new(&exe)
                    .current_dir(&work)
                    .args(["--quiet", "--size", &format!("{n}x{n}"), "--samples", &case.samples.to_string()])
                    .args(base.era_flag())
                    .arg(&script)
                    .status()
                    .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
                wall.push(t.elapsed().as_secs_f64());
                if !status.success() {
                    return Err(format!("{} failed ({status})", case.script));
                }
            }
            // (b) In-process statistics.
            let opts = |shadows: bool| {
                let mut settings = base.settings.clone();
                settings.set("samples", grsh_engine::ParamValue::Number(f64::from(case.samples)));
                settings.set("shadow_rays", grsh_engine::ParamValue::Bool(shadows));
                SessionOptions { quiet: true, size_override: Some((n, n)), settings, ..base.clone() }
            };
            let mut with = Vec::new();
            let mut without = Vec::new();
            for _ in 0..runs {
                with.push(render_once(&registry, opts(true), &script, &work)?);
                without.push(render_once(&registry, opts(false), &script, &work)?);
            }
            let best = |v: &[RenderRecord], f: fn(&RenderRecord) -> f64| v.iter().map(f).fold(f64::INFINITY, f64::min);
            let build = best(&with, |r| r.stats.build_seconds);
            let t_full = best(&with, |r| r.stats.trace_seconds);
            let t_primary = best(&without, |r| r.stats.trace_seconds);
            let threads = with[0].stats.threads.max(1) as f64;
            let primary = without[0].stats.primary_rays as f64 / t_primary / threads / 1e6;
            let shadow_rays = with[0].stats.shadow_rays as f64;
            let shadow_time = (t_full - t_primary).max(1e-9);
            let shadow = shadow_rays / shadow_time / threads / 1e6;
            wall.sort_by(f64::total_cmp);
            println!(
                "{:<15} {:>3}  {:>10.3} / {:<9.3}  {:>10.2}  {:>18.1}  {:>17.1}",
                case.script,
                case.samples,
                wall[0],
                wall[wall.len() / 2],
                build * 1e3,
                primary,
                shadow
            );
            println!(
                "{:<15}      ({} primary rays in {:.1} ms without shadows; {} shadow rays in {:.1} ms more)",
                "",
                without[0].stats.primary_rays,
                t_primary * 1e3,
                with[0].stats.shadow_rays,
                shadow_time * 1e3
            );
        }
        Ok(())
    })();
    let _ = std::fs::remove_dir_all(&work);
    println!("load average after: {}", load_average());
    result
}

fn render_once(
    registry: &Arc<Registry>,
    options: SessionOptions,
    script: &Path,
    work: &Path,
) -> Result<RenderRecord, String> {
    let session = Session::new(registry.clone(), options).map_err(|e| e.to_string())?;
    let cwd = std::env::current_dir().map_err(|e| e.to_string())?;
    std::env::set_current_dir(work).map_err(|e| e.to_string())?;
    let outcome = session.run_file(script, &[]);
    std::env::set_current_dir(cwd).map_err(|e| e.to_string())?;
    let outcome = outcome.map_err(|e| e.to_string())?;
    outcome.renders.into_iter().next().ok_or_else(|| format!("{} rendered nothing", script.display()))
}

pub(crate) fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// The face demo's scene area at its default window size (760 × 640 less the menu bar,
/// buttons and status line), in pixels.
const FACE_SCENE: (u32, u32) = (760, 565);

/// Builds face.lua's scene with the seed's long hair (the style these figures have always
/// measured; the demo's own styles grow as many strands) and returns a function that makes a frame of it,
/// turned by a given angle, in a given mode.
const FACE: &str = r#"
package.path = EXAMPLES .. '/lib/?.lua;' .. package.path
local face = require('face_scene')
local hair = face.grow('seed_long')
local root, turn = face.scene(hair)
local lights = face.lights()
bench_stats = hair:stats()
function bench_frame(mode, degrees, lines)
  turn:reset_transform()
  turn:rotate({0.3, 1, 0.1}, degrees)
  local density = (mode == "preview") and face.INTERACTIVE_DENSITY or 1
  return gr.frame(root, face.EYE, face.VIEW, face.UP, face.FOV, face.AMBIENT, lights,
                  {mode = mode, density = density, strand_lines = lines})
end
"#;

fn face(args: &BenchArgs, bundle: &Bundle, registry: Arc<Registry>, base: SessionOptions) -> Result<(), String> {
    let (examples, source) = match &args.examples {
        Some(d) => (d.clone(), format!("{} (--examples)", d.display())),
        None if Path::new("examples/lib/face_scene.lua").is_file() => {
            (PathBuf::from("examples"), "./examples (the working directory's)".to_string())
        }
        None => {
            let d = bundle.path().join("examples");
            let source = format!("built into grsh (lib/face_scene.lua and the head), written to {}", d.display());
            (d, source)
        }
    };
    if !examples.join("lib/face_scene.lua").is_file() {
        return Err(format!("the face benchmark needs {}/lib/face_scene.lua (see --examples)", examples.display()));
    }
    let runs = args.runs.max(1);
    let (w, h) = FACE_SCENE;
    let session = Session::new(registry, SessionOptions { quiet: true, ..base.clone() }).map_err(|e| e.to_string())?;
    let lua = session.lua();
    let fail = |e: mlua::Error| e.to_string();
    lua.globals().set("EXAMPLES", examples.display().to_string()).map_err(fail)?;
    lua.load(FACE).set_name("=bench face").exec().map_err(fail)?;
    let stats: mlua::Table = lua.globals().get("bench_stats").map_err(fail)?;
    let strands: f64 = stats.get("strands").unwrap_or(f64::NAN);
    let segments: f64 = stats.get("segments").unwrap_or(f64::NAN);
    let make: mlua::Function = lua.globals().get("bench_frame").map_err(fail)?;
    let frame = |mode: &str, degrees: f64, lines: &str| -> Result<(Arc<grsh_gr::Frame>, f64), String> {
        let t = Instant::now();
        let ud: mlua::AnyUserData = make.call((mode, degrees, lines)).map_err(fail)?;
        let f = ud.borrow::<grsh_gr::LuaFrame>().map_err(fail)?.0.clone();
        Ok((f, t.elapsed().as_secs_f64()))
    };
    println!(
        "\nthe face demo: the seed's long hair, {strands:.0} strands, {segments:.0} segments, {w}x{h} scene (load average {})",
        load_average()
    );
    println!("face scene: {source}");
    // The frames render on this thread's GL context; which device that is sets the
    // target the lit frame is held to: 0.4 s on the llvmpipe software rasteriser, 60
    // frames a second on a GPU.
    let gpu = match grsh_gl::thread_context() {
        Ok(ctx) => {
            println!(
                "GL device: {} ({}; {})",
                ctx.renderer(),
                ctx.version(),
                if ctx.is_software() { "the software rasteriser" } else { "a GPU" }
            );
            !ctx.is_software()
        }
        Err(e) => return Err(format!("the face benchmark needs an OpenGL 4.5 device: {e}")),
    };

    // Interactive frames: what one step of a drag costs — the Lua callback's frame (the
    // scene snapshot), the render on the window's render thread, the 8-bit conversion the
    // texture upload needs. The first frame also uploads the scene; it is reported apart.
    // The turn is drawn again with `strand_lines = "gl"` (the hair's lines as GL_LINES
    // whatever the device), right after: not frame by frame in turn, since the preview
    // keeps one upload of the hair per way of drawing it and switching remakes it.
    #[derive(Default)]
    struct Interactive {
        first: Option<f64>,
        total: Vec<f64>,
        renders: Vec<f64>,
        snap_sum: f64,
        convert_sum: f64,
    }
    let variants = ["auto", "gl"];
    let mut interactive: Vec<Interactive> = variants.iter().map(|_| Interactive::default()).collect();
    let n = (runs * 6).max(12);
    for (v, lines) in interactive.iter_mut().zip(variants) {
        for i in 0..=n {
            let (f, snap) = frame("preview", 3.0 * i as f64, lines)?;
            let t = Instant::now();
            let out = f.render(w, h, &grsh_engine::progress::NoProgress).map_err(|e| e.to_string())?;
            let render = t.elapsed().as_secs_f64();
            let t = Instant::now();
            std::hint::black_box(out.image.to_rgb8());
            let convert = t.elapsed().as_secs_f64();
            if i == 0 {
                v.first = Some(snap + render + convert);
                continue;
            }
            v.snap_sum += snap;
            v.convert_sum += convert;
            v.renders.push(render);
            v.total.push(snap + render + convert);
        }
    }
    for (v, lines) in interactive.iter_mut().zip(variants) {
        v.total.sort_by(f64::total_cmp);
        v.renders.sort_by(f64::total_cmp);
        let median = v.total[v.total.len() / 2];
        if lines == "auto" {
            println!(
                "interactive frame at {:.3} density (unlit): {:.1} ms best / {:.1} ms median = {:.0} fps (target ≥ 30 fps, 33 ms); \
                 render {:.1} ms median, snapshot {:.2} ms, 8-bit conversion {:.1} ms; first frame (uploads) {:.1} ms",
                grsh_gr::DEFAULT_PREVIEW_DENSITY,
                v.total[0] * 1e3,
                median * 1e3,
                1.0 / median,
                v.renders[v.renders.len() / 2] * 1e3,
                v.snap_sum / n as f64 * 1e3,
                v.convert_sum / n as f64 * 1e3,
                v.first.unwrap_or(f64::NAN) * 1e3
            );
        } else {
            println!(
                "  the same with strand_lines = \"{lines}\": {:.1} ms best / {:.1} ms median = {:.0} fps",
                v.total[0] * 1e3,
                median * 1e3,
                1.0 / median
            );
        }
    }

    // The lit frames, a run of each in turn; Hair Lighting also with GL_LINES.
    let lit = [
        ("hair", "Hair Lighting", if gpu { "≥ 60 fps on a GPU" } else { "≤ 0.4 s on llvmpipe" }, "auto"),
        ("hair", "  the same with strand_lines = \"gl\"", "", "gl"),
        ("raytrace", "Ray Trace", "", "auto"),
    ];
    let mut times = vec![Vec::new(); lit.len()];
    let mut stages = vec![Vec::new(); lit.len()];
    let mut parts = vec![Vec::new(); lit.len()];
    for i in 0..runs {
        for (k, &(mode, _, _, lines)) in lit.iter().enumerate() {
            let (f, snap) = frame(mode, 5.0 * i as f64, lines)?;
            let t = Instant::now();
            let out = f.render(w, h, &grsh_engine::progress::NoProgress).map_err(|e| e.to_string())?;
            times[k].push(snap + t.elapsed().as_secs_f64());
            stages[k].push(out.stages);
            parts[k].push(out.stage_parts);
        }
    }
    for (k, &(_, label, target, _)) in lit.iter().enumerate() {
        let times = &mut times[k];
        times.sort_by(f64::total_cmp);
        // Each stage's best over the runs: on a shared machine one run's figures swing by
        // tens of milliseconds, and a stage's least time is what the code costs.
        let list: Vec<String> = stage_bests(&stages[k])
            .iter()
            .map(|&(n, s)| {
                // A stage's parts, each its own best, in brackets after it.
                let runs: Vec<Vec<(&'static str, f64)>> =
                    parts[k].iter().map(|run| run.iter().filter(|p| p.0 == n).map(|p| (p.1, p.2)).collect()).collect();
                let sub: Vec<String> = stage_bests(&runs).iter().map(|(p, s)| format!("{p} {:.0}", s * 1e3)).collect();
                if sub.is_empty() {
                    format!("{n} {:.0} ms", s * 1e3)
                } else {
                    format!("{n} {:.0} ms ({})", s * 1e3, sub.join(", "))
                }
            })
            .collect();
        println!(
            "{label}: {:.3} s best / {:.3} s median = {:.1} fps{}; each stage's best: {}",
            times[0],
            times[times.len() / 2],
            1.0 / times[times.len() / 2],
            if target.is_empty() { String::new() } else { format!(" (target {target})") },
            list.join(", ")
        );
    }
    println!("load average after: {}", load_average());
    Ok(())
}

/// The least time of each named stage over several runs' stage lists, in the order the
/// stages first appear (a stage missing from some runs counts where it ran).
fn stage_bests(runs: &[Vec<(&'static str, f64)>]) -> Vec<(&'static str, f64)> {
    let mut best: Vec<(&'static str, f64)> = Vec::new();
    for &(name, seconds) in runs.iter().flatten() {
        match best.iter_mut().find(|(n, _)| *n == name) {
            Some((_, s)) => *s = s.min(seconds),
            None => best.push((name, seconds)),
        }
    }
    best
}
