//! `grsh bench pbr`: the physically based renderer against Mitsuba 3, side by side in one
//! command, each as a whole process (start to EXR written: parsing the scene, loading
//! strands and meshes, building, rendering, writing), on the same scene file:
//!
//! - `ball` and `swatch`, the reference scenes of `../shared/reference/hair-pbr` (when
//!   present), at 64 spp; grsh's error against Mitsuba's 1024-spp reference is printed
//!   beside the README's 64-spp noise floor;
//! - `bob`, the face demo's `seed_bob` (the seed's bob, which these figures have always
//!   measured; grown by grsh from examples/lib/face_scene.lua, written
//!   as Mitsuba curve text) on the CC0 head at 512², 16 spp, depth 8; its error is against
//!   Mitsuba's image of the same spp, so it is two noise levels.
//!
//! grsh runs as `grsh --quiet scene.lua` (the script [`crate::reference::lua_script`]
//! writes from the scene file); Mitsuba runs `llvm_ad_rgb` through a small Python driver
//! (below) in the virtual environment `--install-mitsuba` makes. Peak memory is each
//! process's maximum resident set (`wait4`). Also printed: closest-hit rays per second
//! on the scene's curves through grsh's accelerator and through bare Embree.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::glam::Vec3;
use grsh_engine::{Image, Ray, Registry};
use serde_json::{json, Value};

use crate::reference;

/// What `grsh bench pbr` was asked.
pub struct PbrOptions {
    pub reference: Option<PathBuf>,
    /// Samples per pixel for every scene, instead of each scene's own.
    pub spp: Option<u32>,
    pub runs: usize,
    pub install_mitsuba: bool,
    /// A folder holding `examples/lib/face_scene.lua` and the head (the bench bundle).
    pub bundle: PathBuf,
}

/// The Mitsuba side: builds Mitsuba's scene from the same `scene.json` (the references'
/// format plus `mesh` shapes) and renders it. Kept beside grsh so that it runs for users
/// who do not have the project's reference folder.
const MITSUBA_DRIVER: &str = r#"
import sys, os, json
scene_path, variant, spp, seed, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
import mitsuba as mi
mi.set_variant(variant)
import drjit as dr
d = os.path.dirname(os.path.abspath(scene_path))
sc = json.load(open(scene_path))
T = mi.ScalarTransform4f
cam, film, integ = sc['camera'], sc['film'], sc['integrator']
m = {'type': 'scene',
     'integrator': {'type': 'path', 'max_depth': integ['max_depth'], 'rr_depth': integ['rr_depth'],
                    'hide_emitters': integ.get('hide_emitters', False)},
     'sensor': {'type': 'perspective', 'fov': cam['fov_deg'], 'fov_axis': 'y',
                'near_clip': cam.get('near_clip', 0.01), 'far_clip': cam.get('far_clip', 1000.0),
                'to_world': T().look_at(origin=cam['eye'], target=cam['target'], up=cam['up']),
                'sampler': {'type': 'independent', 'sample_count': spp, 'seed': seed},
                'film': {'type': 'hdrfilm', 'width': film['width'], 'height': film['height'],
                         'rfilter': {'type': 'box'}, 'pixel_format': 'rgb', 'component_format': 'float32',
                         'sample_border': film.get('sample_border', False)}}}
for i, L in enumerate(sc['lights']):
    m[f'light{i}'] = {'type': 'point', 'position': L['position'],
                      'intensity': {'type': 'rgb', 'value': L['intensity_rgb']}}
env = sc.get('environment')
if env:
    m['env'] = {'type': 'constant', 'radiance': {'type': 'rgb', 'value': env['radiance_rgb']}}
for i, s in enumerate(sc['shapes']):
    if s['type'] == 'curves':
        b = s['bsdf']
        m[f'shape{i}'] = {'type': 'linearcurve', 'filename': os.path.join(d, s['file']),
            'bsdf': {'type': 'hair', 'eumelanin': b['eumelanin'], 'pheomelanin': b['pheomelanin'],
                     'longitudinal_roughness': b['longitudinal_roughness'],
                     'azimuthal_roughness': b['azimuthal_roughness'], 'scale_tilt': b['scale_tilt_deg'],
                     'int_ior': b['int_ior'], 'ext_ior': b.get('ext_ior', 1.000277)}}
    else:
        bsdf = {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': s['bsdf']['albedo_rgb']}}
        if s['type'] == 'sphere':
            m[f'shape{i}'] = {'type': 'sphere', 'center': s['center'], 'radius': s['radius'], 'bsdf': bsdf}
        else:
            xf = T()
            for op in s.get('transform', []):
                if op[0] == 'translate': xf = xf.translate(op[1])
                elif op[0] == 'scale': xf = xf.scale(op[1])
                else: xf = xf.rotate({'x': [1, 0, 0], 'y': [0, 1, 0], 'z': [0, 0, 1]}[op[1]], op[2])
            m[f'shape{i}'] = {'type': 'obj', 'filename': os.path.join(d, s['file']), 'face_normals': True,
                              'to_world': xf, 'bsdf': bsdf}
scene = mi.load_dict(m)
img = mi.render(scene, spp=spp, seed=seed)
dr.eval(img); dr.sync_thread()
mi.Bitmap(img, pixel_format=mi.Bitmap.PixelFormat.RGB).convert(component_format=mi.Struct.Type.Float32).write(out)
"#;

/// Traces the bench's curve rays through Mitsuba 3's own Embree scene of the same strands
/// (a `linearcurve`, nothing else), on one thread as grsh's rate is measured: argv is the
/// strand file and the rays (six little-endian f32 a ray: origin, direction). Prints
/// `RATE rays_per_second hits`, the best of three after one that compiles the kernel.
const MITSUBA_RATE_DRIVER: &str = r#"
import sys, time, array
strands, rays_path = sys.argv[1], sys.argv[2]
import mitsuba as mi
mi.set_variant('llvm_ad_rgb')
import drjit as dr
dr.set_thread_count(1)
scene = mi.load_dict({'type': 'scene', 'hair': {'type': 'linearcurve', 'filename': strands}})
a = array.array('f')
a.frombytes(open(rays_path, 'rb').read())
c = [mi.Float(list(a[i::6])) for i in range(6)]
ray = mi.Ray3f(mi.Point3f(c[0], c[1], c[2]), mi.Vector3f(c[3], c[4], c[5]))
n = len(a) // 6
best, hits = float('inf'), 0
for k in range(4):
    t = time.perf_counter()
    pi = scene.ray_intersect_preliminary(ray)
    dr.eval(pi.t); dr.sync_thread()
    e = time.perf_counter() - t
    if k > 0 and e < best:
        best = e
    hits = int(dr.count(dr.isfinite(pi.t))[0])
print('RATE', n / best, hits)
"#;

/// The Mitsuba version the references were made with and the bench installs.
const MITSUBA_VERSION: &str = "3.9.1";
/// Where Debian's libLLVM 19 (`apt-get install libllvm19`) puts the library Dr.Jit's
/// LLVM back end loads.
const LIBLLVM: &str = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1";

fn cache_dir() -> PathBuf {
    match (std::env::var_os("XDG_CACHE_HOME"), std::env::var_os("HOME")) {
        (Some(x), _) if !x.is_empty() => PathBuf::from(x).join("grsh"),
        (_, Some(h)) => PathBuf::from(h).join(".cache/grsh"),
        _ => std::env::temp_dir().join("grsh-cache"),
    }
}

/// The Python that has Mitsuba: `GRSH_MITSUBA_PYTHON`, else the bench's own venv.
fn mitsuba_python() -> PathBuf {
    std::env::var_os("GRSH_MITSUBA_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| cache_dir().join("mitsuba-venv/bin/python"))
}

fn mitsuba_command(python: &Path) -> Command {
    let mut c = Command::new(python);
    if std::env::var_os("DRJIT_LIBLLVM_PATH").is_none() && Path::new(LIBLLVM).is_file() {
        c.env("DRJIT_LIBLLVM_PATH", LIBLLVM);
    }
    c
}

/// Whether Mitsuba's LLVM variant runs, or why not.
fn mitsuba_status(python: &Path) -> Result<(), String> {
    mitsuba_installed(python)?;
    if std::env::var_os("DRJIT_LIBLLVM_PATH").is_none() && !Path::new(LIBLLVM).is_file() {
        // Dr.Jit then takes whatever older libLLVM the system has: with Debian 12's LLVM 15
        // the variant starts, then aborts in code generation at the first render.
        return Err(format!(
            "its llvm_ad_rgb variant needs libLLVM 19, and {LIBLLVM} is missing (Debian: apt-get install libllvm19; or set DRJIT_LIBLLVM_PATH)"
        ));
    }
    Ok(())
}

/// Whether the cache's Python has a Mitsuba whose LLVM variant loads, or why not.
fn mitsuba_installed(python: &Path) -> Result<(), String> {
    if !python.exists() {
        return Err(format!(
            "not installed ({} is missing; `grsh bench pbr --install-mitsuba` makes it)",
            python.display()
        ));
    }
    let out = mitsuba_command(python)
        .args(["-c", "import mitsuba as mi; mi.set_variant('llvm_ad_rgb'); print(mi.__version__)"])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").to_string();
        return Err(format!(
            "its llvm_ad_rgb variant does not start ({last}); it needs libLLVM (Debian: apt-get install libllvm19) and DRJIT_LIBLLVM_PATH"
        ));
    }
    Ok(())
}

fn install_mitsuba(python: &Path) -> Result<(), String> {
    let venv = python.parent().and_then(Path::parent).ok_or("no folder for the virtual environment")?;
    println!("installing mitsuba=={MITSUBA_VERSION} into {} ...", venv.display());
    let ok = |c: &mut Command, what: &str| -> Result<(), String> {
        let s = c.status().map_err(|e| format!("{what}: {e}"))?;
        if s.success() {
            Ok(())
        } else {
            Err(format!("{what} failed ({s})"))
        }
    };
    if !python.exists() {
        ok(Command::new("python3").arg("-m").arg("venv").arg(venv), "python3 -m venv")?;
    }
    ok(
        Command::new(python).args(["-m", "pip", "install", "--quiet", &format!("mitsuba=={MITSUBA_VERSION}")]),
        "pip install mitsuba",
    )
}

/// A finished child process: wall seconds from spawn to exit and its peak resident set.
struct Measured {
    seconds: f64,
    peak_mb: f64,
}

/// Runs `cmd` to completion, measuring it; its stderr is kept for the error message.
fn measure(cmd: &mut Command, what: &str, scratch: &Path) -> Result<Measured, String> {
    let err_path = scratch.join("stderr.txt");
    let err = std::fs::File::create(&err_path).map_err(|e| format!("{}: {e}", err_path.display()))?;
    let t = Instant::now();
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .map_err(|e| format!("cannot start {what}: {e}"))?;
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid value for wait4 to fill.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `pid` is our own, not yet reaped child; both pointers are valid.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let seconds = t.elapsed().as_secs_f64();
    drop(child); // reaped by wait4 already; dropping a Child never waits or kills
    if r != pid {
        return Err(format!("{what}: waiting for it failed ({})", std::io::Error::last_os_error()));
    }
    if !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
        let text = std::fs::read_to_string(&err_path).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(6).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        return Err(format!("{what} failed (wait status {status}):\n{}", tail.join("\n")));
    }
    // Linux reports ru_maxrss in KiB.
    Ok(Measured { seconds, peak_mb: usage.ru_maxrss as f64 / 1024.0 })
}

/// Best (fastest) of `runs`, with its memory.
fn best_of(runs: usize, mut f: impl FnMut() -> Result<Measured, String>) -> Result<Measured, String> {
    let mut best: Option<Measured> = None;
    for _ in 0..runs.max(1) {
        let m = f()?;
        if best.as_ref().is_none_or(|b| m.seconds < b.seconds) {
            best = Some(m);
        }
    }
    best.ok_or_else(|| "no run".into())
}

/// One benchmark scene: a `scene.json`, its spp, and what its error is measured against.
struct BenchScene {
    name: String,
    json: PathBuf,
    spp: u32,
    /// Mitsuba's 1024-spp reference and the 64-spp noise floor, for the reference scenes.
    reference: Option<(PathBuf, f64)>,
    strands: PathBuf,
}

/// Grows the face demo's `seed_bob` with grsh, writes it as Mitsuba curve text, and describes
/// the bob scene (head, hair, two physical point lights, a dim environment).
fn bob_scene(bundle: &Path, scratch: &Path) -> Result<BenchScene, String> {
    let dir = scratch.join("bob");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let strands = dir.join("bob.txt");
    let lib = bundle.join("examples/lib");
    let grow = format!(
        "package.path = {:?} .. '/?.lua;' .. package.path\n\
         local face = require('face_scene')\n\
         local hair = face.grow('seed_bob')\n\
         local root = face.scene(hair)\n\
         hair:write_strands({:?}, root)\n",
        lib.to_string_lossy(),
        strands.to_string_lossy()
    );
    let script = dir.join("grow.lua");
    std::fs::write(&script, grow).map_err(|e| format!("{}: {e}", script.display()))?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find grsh itself: {e}"))?;
    measure(Command::new(&exe).arg("--quiet").arg(&script), "growing the bob", &dir)?;
    let head = bundle.join("examples/assets/head/head.obj");
    std::fs::copy(&head, dir.join("head.obj")).map_err(|e| format!("{}: {e}", head.display()))?;
    // The face demo's view (examples/lib/face_scene.lua): the skull centre, the 40° turn.
    let c = [0.0, 7.55, 0.55];
    let scene = json!({
        "film": {"width": 512, "height": 512, "sample_border": false},
        "camera": {"eye": [0.0, 7.5, 9.0], "target": [0.0, 7.2, 0.0], "up": [0, 1, 0], "fov_deg": 27.0},
        // The demo's lights made physical: intensity = its colour × the squared distance
        // to the skull, so the head is lit about as brightly as in the demo.
        "lights": [
            {"type": "point", "position": [4.0, 11.0, 9.0], "intensity_rgb": [89.4, 87.4, 84.4]},
            {"type": "point", "position": [-7.0, 6.0, -3.0], "intensity_rgb": [19.2, 19.2, 25.6]}
        ],
        "environment": {"type": "constant", "radiance_rgb": [0.1, 0.1, 0.1]},
        "shapes": [
            {"type": "mesh", "file": "head.obj",
             "transform": [["translate", c], ["rotate", "y", 40.0], ["translate", [-c[0], -c[1], -c[2]]]],
             "bsdf": {"type": "diffuse", "albedo_rgb": [0.85, 0.64, 0.52]}},
            {"type": "curves", "file": "bob.txt",
             "bsdf": {"type": "hair", "eumelanin": 1.3, "pheomelanin": 0.2, "longitudinal_roughness": 0.3,
                      "azimuthal_roughness": 0.3, "scale_tilt_deg": 2.0, "int_ior": 1.55}}
        ],
        "integrator": {"type": "path", "max_depth": 8, "rr_depth": 5}
    });
    let json_path = dir.join("scene.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&scene).unwrap_or_default())
        .map_err(|e| format!("{}: {e}", json_path.display()))?;
    Ok(BenchScene { name: "bob".into(), json: json_path, spp: 16, reference: None, strands })
}

fn reference_scene(dir: &Path, name: &str) -> Result<BenchScene, String> {
    let sdir = dir.join(name);
    let metrics: Value = std::fs::read_to_string(sdir.join("metrics.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let floor = metrics["64spp_vs_reference"]["all"]["rel_mae"].as_f64().unwrap_or(f64::NAN);
    let json_path = sdir.join("scene.json");
    let d: Value = std::fs::read_to_string(&json_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| format!("cannot read {}", json_path.display()))?;
    let file = d["shapes"]
        .as_array()
        .and_then(|a| a.iter().find(|s| s["type"] == "curves"))
        .and_then(|s| s["file"].as_str())
        .ok_or_else(|| format!("{}: no curves", json_path.display()))?;
    Ok(BenchScene {
        name: name.into(),
        json: json_path,
        spp: 64,
        reference: Some((sdir.join("reference.exr"), floor)),
        strands: sdir.join(file),
    })
}

/// Mitsuba 3's closest-hit rate (rays a second on one thread) and hit count for `rays` on
/// the curves of `strands` alone.
fn mitsuba_ray_rate(python: &Path, strands: &Path, rays: &[Ray], scratch: &Path) -> Result<(f64, usize), String> {
    let rays_path = scratch.join("rate-rays.bin");
    let mut bytes = Vec::with_capacity(rays.len() * 24);
    for r in rays {
        for v in [r.origin.x, r.origin.y, r.origin.z, r.direction.x, r.direction.y, r.direction.z] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(&rays_path, bytes).map_err(|e| format!("{}: {e}", rays_path.display()))?;
    let driver = scratch.join("mitsuba_rate.py");
    std::fs::write(&driver, MITSUBA_RATE_DRIVER).map_err(|e| format!("{}: {e}", driver.display()))?;
    let out = mitsuba_command(python)
        .arg(&driver)
        .arg(strands)
        .arg(&rays_path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().find_map(|l| l.strip_prefix("RATE "));
    let parsed = line.and_then(|l| {
        let mut it = l.split_whitespace();
        Some((it.next()?.parse::<f64>().ok()?, it.next()?.parse::<usize>().ok()?))
    });
    match (out.status.success(), parsed) {
        (true, Some(p)) => Ok(p),
        _ => {
            let err = String::from_utf8_lossy(&out.stderr);
            Err(format!("its rate driver failed ({}): {}", out.status, err.lines().last().unwrap_or("no message")))
        }
    }
}

/// Camera rays through every pixel of `scene.json`'s camera, plus one ray in a random
/// direction from just off each first hit: the mix of coherent and incoherent rays a
/// path tracer traces.
fn rate_rays(json_path: &Path, scene: &dyn grsh_engine::TraceableScene) -> Result<Vec<Ray>, String> {
    let sc = reference::camera_of(json_path)?;
    let (w, h) = (sc.1, sc.2);
    let gen = sc.0.rays(w, h);
    let mut rays = Vec::with_capacity((w * h * 2) as usize);
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    for y in 0..h {
        for x in 0..w {
            let r = Ray { origin: gen.origin, direction: gen.direction(x as f32 + 0.5, y as f32 + 0.5) };
            rays.push(r);
            if let Some(hit) = scene.intersect(&r, 0.0, f32::INFINITY) {
                let p = r.origin + r.direction * hit.t;
                let z = 1.0 - 2.0 * rnd();
                let phi = std::f32::consts::TAU * rnd();
                let s = (1.0 - z * z).max(0.0).sqrt();
                let d = Vec3::new(s * phi.cos(), s * phi.sin(), z);
                let n = hit.normal.normalize_or_zero();
                let side = if n.dot(d) >= 0.0 { n } else { -n };
                rays.push(Ray { origin: p + side * 1e-4, direction: d });
            }
        }
    }
    Ok(rays)
}

pub fn run(registry: Arc<Registry>, opts: PbrOptions) -> Result<(), String> {
    let _ = &registry;
    let scratch = std::env::temp_dir().join(format!("grsh-bench-pbr-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).map_err(|e| format!("cannot make {}: {e}", scratch.display()))?;
    let result = run_in(&opts, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    result
}

fn run_in(opts: &PbrOptions, scratch: &Path) -> Result<(), String> {
    let python = mitsuba_python();
    if opts.install_mitsuba && mitsuba_installed(&python).is_err() {
        install_mitsuba(&python)?;
    }
    let mitsuba = mitsuba_status(&python);

    let mut scenes = Vec::new();
    match opts.reference.clone().or_else(reference::default_dir) {
        Some(dir) => {
            for name in ["ball", "swatch"] {
                scenes.push(reference_scene(&dir, name)?);
            }
        }
        None => println!(
            "the reference scenes (ball, swatch) are not here: pass --reference DIR (the hair-pbr folder of the project's shared material); measuring bob only"
        ),
    }
    scenes.push(bob_scene(&opts.bundle, scratch)?);

    println!(
        "pbr: grsh's path tracer (hair_frame = 'mitsuba', Mitsuba's fibre frame) and Mitsuba {MITSUBA_VERSION} (llvm_ad_rgb) on the same scene files, each a whole process (start to EXR written), best of {} (load average {}, {} threads)",
        opts.runs.max(1),
        crate::bench::load_average(),
        rayon::current_num_threads()
    );
    if let Err(why) = &mitsuba {
        println!("Mitsuba 3: {why}; printing grsh's figures alone");
    }
    println!(
        "{:<7} {:>9} {:>4} {:>5} {:>8} {:>8} {:>10} {:>10} {:>7} {:>9} {:>9}",
        "scene", "size", "spp", "depth", "grsh s", "grsh MB", "mitsuba s", "mitsuba MB", "ratio", "rel_mae", "against"
    );
    let exe = std::env::current_exe().map_err(|e| format!("cannot find grsh itself: {e}"))?;
    for sc in &scenes {
        let spp = opts.spp.unwrap_or(sc.spp);
        let d: Value = serde_json::from_str(&std::fs::read_to_string(&sc.json).map_err(|e| e.to_string())?)
            .map_err(|e| e.to_string())?;
        let size = format!("{}x{}", d["film"]["width"], d["film"]["height"]);
        let depth = d["integrator"]["max_depth"].as_u64().unwrap_or(0);
        let ours_exr = scratch.join(format!("{}-grsh.exr", sc.name));
        let script = scratch.join(format!("{}.lua", sc.name));
        std::fs::write(&script, reference::lua_script(&sc.json, &ours_exr, spp, 1, "mitsuba")?)
            .map_err(|e| format!("{}: {e}", script.display()))?;
        let ours = best_of(opts.runs, || measure(Command::new(&exe).arg("--quiet").arg(&script), "grsh", scratch))?;
        let theirs_exr = scratch.join(format!("{}-mitsuba.exr", sc.name));
        let theirs = match &mitsuba {
            Ok(()) => Some(best_of(opts.runs, || {
                let driver = scratch.join("mitsuba_driver.py");
                std::fs::write(&driver, MITSUBA_DRIVER).map_err(|e| format!("{}: {e}", driver.display()))?;
                measure(
                    mitsuba_command(&python)
                        .arg(&driver)
                        .arg(&sc.json)
                        .arg("llvm_ad_rgb")
                        .arg(spp.to_string())
                        .arg("1")
                        .arg(&theirs_exr),
                    "Mitsuba",
                    scratch,
                )
            })?),
            Err(_) => None,
        };
        let image = Image::read(&ours_exr).map_err(|e| e.to_string())?;
        let (error, against) = match (&sc.reference, &theirs) {
            (Some((r, floor)), _) => {
                let m = reference::compare(&image, &Image::read(r).map_err(|e| e.to_string())?)?;
                (format!("{:.4}", m.rel_mae[3]), format!("ref {floor:.4}"))
            }
            (None, Some(_)) => {
                let m = reference::compare(&image, &Image::read(&theirs_exr).map_err(|e| e.to_string())?)?;
                (format!("{:.4}", m.rel_mae[3]), format!("mitsuba {spp}"))
            }
            (None, None) => ("-".into(), "-".into()),
        };
        if let Ok(keep) = std::env::var("GRSH_BENCH_KEEP") {
            // The pictures, for people: grsh's and Mitsuba's EXRs side by side.
            let keep = Path::new(&keep);
            let _ = std::fs::copy(&ours_exr, keep.join(format!("{}-grsh.exr", sc.name)));
            let _ = std::fs::copy(&theirs_exr, keep.join(format!("{}-mitsuba.exr", sc.name)));
        }
        let (ms, mm, ratio) = match &theirs {
            Some(t) => {
                (format!("{:.2}", t.seconds), format!("{:.0}", t.peak_mb), format!("{:.2}", ours.seconds / t.seconds))
            }
            None => ("-".into(), "-".into(), "-".into()),
        };
        println!(
            "{:<7} {:>9} {:>4} {:>5} {:>8.2} {:>8.0} {:>10} {:>10} {:>7} {:>9} {:>9}",
            sc.name, size, spp, depth, ours.seconds, ours.peak_mb, ms, mm, ratio, error, against
        );
    }
    println!("ratio = grsh's time / Mitsuba's (goal: at most 0.5); rel_mae = mean|a - b| / mean b against Mitsuba's 1024-spp reference (its 64-spp noise floor beside it) or against Mitsuba's render at the same spp");

    // Ray rates on the curves alone (one thread), grsh's accelerator against bare Embree.
    for sc in &scenes {
        let curves = grsh_engine::read_strands(&sc.strands).map_err(|e| e.to_string())?;
        let accel = grsh_embree::EmbreeAccelerator::new();
        let geometry = grsh_engine::SceneGeometry {
            prototypes: vec![grsh_engine::Geometry::Curves(Arc::new(curves.clone()))],
            instances: vec![grsh_engine::InstanceDesc {
                prototype: 0,
                world_from_object: grsh_engine::glam::Mat4::IDENTITY,
            }],
        };
        let built = accel.build_scene(&geometry).map_err(|e| e.to_string())?;
        let rays = rate_rays(&sc.json, &built)?;
        let [(ours, n_ours), (raw, n_raw)] =
            grsh_embree::rate::curve_ray_rates(&curves, &rays, 3).map_err(|e| e.to_string())?;
        // Mitsuba's Embree on the very same rays: how fast the peer's ray tracing is on its
        // own, which bounds how much faster than Mitsuba a path tracer tracing the same
        // rays can be.
        let theirs = match &mitsuba {
            Ok(()) => match mitsuba_ray_rate(&python, &sc.strands, &rays, scratch) {
                Ok((rate, hits)) => format!(", Mitsuba 3's Embree {:.2} M/s (hits {hits})", rate / 1e6),
                Err(why) => format!(", Mitsuba 3's Embree not measured: {why}"),
            },
            Err(_) => String::new(),
        };
        println!(
            "curve rays, {} ({} segments, {} rays, 1 thread): grsh {:.2} M/s, bare Embree {:.2} M/s = {:.0} % (hits {} and {}){theirs}",
            sc.name,
            curves.segment_count(),
            rays.len(),
            ours / 1e6,
            raw / 1e6,
            100.0 * ours / raw,
            n_ours,
            n_raw
        );
    }
    Ok(())
}
