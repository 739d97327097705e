//! The `grsh` shell: command-line parsing, plugin wiring, and the benchmark.
//!
//! This crate is where plugins meet: it registers the Embree accelerator and the ray
//! tracer into a [`Registry`], lets an embedding binary add its own plugins
//! ([`main_with`]), and runs the script through a [`grsh_gr::Session`].

mod bench;
mod bench_cluster;
mod bench_pbr;
mod frames;
pub mod icosphere;
mod interrupt;
mod merge;
pub mod reference;
mod slurm;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use clap::{Parser, Subcommand};
use grsh_engine::Registry;
use grsh_gr::{EraSetting, ScriptError, Session, SessionOptions};

/// grsh: a ray tracer shell for hair, driven by Lua scene scripts.
///
/// Runs SCRIPT the way `lua` would, with the `gr` module loaded: CS488 A4 scene scripts
/// of both eras run unmodified, and every `gr.render` call writes a PNG (relative paths
/// are relative to the working directory). Extra arguments reach the script as `arg`
/// and `...`.
#[derive(Debug, Parser)]
#[command(name = "grsh", version, args_conflicts_with_subcommands = true, after_help = AFTER_HELP)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,

    /// The Lua scene script to run.
    #[arg(value_name = "SCRIPT")]
    script: Option<PathBuf>,

    /// Arguments passed to the script (as `arg[1]`, `arg[2]`, ... and `...`).
    #[arg(value_name = "ARGS", trailing_var_arg = true, allow_hyphen_values = true)]
    args: Vec<String>,

    #[command(flatten)]
    render: RenderFlags,

    /// Render frames FIRST to LAST (e.g. 1-240, or one frame: 17), each in a fresh Lua
    /// state: the script reads the number with gr.frame_number(), and output names take
    /// a frame pattern (turn-%04d.png). Several frames and a name without a pattern is
    /// an error [default: frame 1 alone].
    #[arg(long, value_name = "FIRST-LAST", value_parser = frames::parse_frames)]
    frames: Option<frames::FrameRange>,

    /// Render only tile I of N (rows) of every image, to a tile file beside it
    /// (NAME.tile-I-of-N.grtile); `grsh merge` puts the tiles together into the image.
    #[arg(long, value_name = "I/N", value_parser = grsh_engine::TileSpec::parse)]
    tile: Option<grsh_engine::TileSpec>,

    /// When every frame succeeded, write FILE: the files this run wrote, one per line
    /// (what `grsh slurm` reads to tell done tasks from missing ones).
    #[arg(long, value_name = "FILE", hide = true)]
    done: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
struct RenderFlags {
    /// How transform calls compose: `modern` (2016+ scripts: calls apply in the order
    /// written), `legacy` (pre-2016 scripts: the last call applies first), or `auto`
    /// (decided from the script: inline-table gr.mesh, global `unpack` or
    /// `string.gfind` mean legacy; OBJ-file gr.mesh or `table.unpack` mean modern).
    #[arg(long, value_name = "ERA", default_value = "auto", global = true)]
    era: EraSetting,

    /// Worker threads for rendering [default: one per CPU core].
    #[arg(short = 'j', long, value_name = "N", value_parser = parse_threads, global = true)]
    threads: Option<usize>,

    /// Print nothing but errors: no progress bar, no summary lines.
    #[arg(short, long, global = true)]
    quiet: bool,

    /// Samples per pixel (the A4 ray tracer puts them on a square grid, so it rounds
    /// down to 1, 4, 9, 16, ...; the path tracer takes any count) [same as --set samples=N].
    #[arg(short, long, value_name = "N", value_parser = parse_samples, global = true)]
    samples: Option<u32>,

    /// Render every gr.render call with this preset or renderer (see --plugins):
    /// e.g. `hybrid` (the seed's composite, the default), `whitted`, `path`.
    #[arg(long, value_name = "NAME", global = true)]
    renderer: Option<String>,

    /// Set a frame option for every gr.render call, as its options table would: a stage
    /// (`shadows=shadow-cube`, `strand_shader=seed`), a frame key (`seed=3`) or a chosen
    /// stage's parameter (`resolution=1024`). Repeatable; values are numbers, true/false,
    /// x,y,z vectors or text.
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = parse_setting, global = true)]
    set: Vec<(String, grsh_engine::ParamValue)>,

    /// Render every image at WIDTHxHEIGHT (e.g. 512x512) instead of the size the script asks for.
    #[arg(long, value_name = "WxH", value_parser = parse_size, global = true)]
    size: Option<(u32, u32)>,

    /// Trace no shadow rays (a quicker, flatter preview) [same as --set shadow_rays=false].
    #[arg(long, global = true)]
    no_shadows: bool,

    /// How to draw hair: `full` (lit and shadowed, every strand) or `quick` (the seed's
    /// interactive level: unlit, every fourth strand) [quick is strand_shader=unlit,
    /// density=0.25 where the frame composites hair].
    #[arg(long, value_name = "LEVEL", default_value = "full", value_parser = parse_hair, global = true)]
    hair: HairLevel,

    /// Texels on a side of each face of a light's hair shadow maps (deep opacity or
    /// the shadow cube) [same as --set resolution=N, where the frame has hair shadows].
    #[arg(long, value_name = "N", global = true)]
    shadow_resolution: Option<u32>,

    /// Print how long each stage of every render took.
    #[arg(short, long, global = true)]
    verbose: bool,

    /// Run an untrusted script: no `io`, `os` only for time and date, no loading of
    /// files or C modules but `require` beside the script, and files written only inside
    /// the script's folder (`gr.sandboxed()` says true).
    #[arg(long, global = true)]
    sandbox: bool,

    /// Stop the script after SECONDS of wall time, with an error naming the Lua function
    /// that was running (a render still going is stopped a second later).
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds, global = true)]
    time_limit: Option<f64>,

    /// Memory the script may use: Lua's own allocations, and the estimate checked before
    /// each big allocation (a size like 512M or 4G; K, M, G and T are powers of 1024)
    /// [default: half the physical memory].
    #[arg(long, value_name = "SIZE", value_parser = parse_memory, global = true)]
    memory_limit: Option<u64>,

    /// List the registered plugins, the primitive types they add to `gr`, and every
    /// frame stage (renderers, shadow providers, strand shaders, compositors, presets)
    /// with its parameters, then exit.
    #[arg(long)]
    plugins: bool,

    /// With --plugins: print the parameter tables as the Markdown that docs/LUA-API.md
    /// holds.
    #[arg(long, requires = "plugins")]
    markdown: bool,
}

/// The `--hair` levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum HairLevel {
    Full,
    Quick,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the project's speed figures: rays, hair growth, the hair frame, the face demo;
    /// `pbr` (against Mitsuba 3) and `cluster` (on Slurm) on request.
    ///
    /// `rays`: CS488's nonhier.lua (1 sample per pixel) and macho-cows.lua (4 samples) at
    /// 512x512 — the whole process's wall time from start to PNG written, the
    /// acceleration structure's build time, primary and shadow rays per second per thread
    /// (with shading). `hair`: the standard groom (50,000 strands x 16 segments) grown
    /// with a Lua force field and with a constant force — time from script to strands,
    /// strands/s, segments/s, share of time inside Lua. `frame`: the standard hair frame
    /// on the CC0 head at 512x512 — whole process and each stage (shadow cube, ray
    /// tracing, hair lighting, sort, draw, ...). `pbr`: grsh's path tracer and Mitsuba 3
    /// side by side, each a whole process on the same scene file (the reference ball and
    /// swatch, the face demo's bob): time, peak memory, their ratio, the error, and curve
    /// rays per second against bare Embree. `cluster`: one process against tiles as
    /// Slurm array tasks.
    Bench(bench::BenchArgs),

    /// Put tiles together: every image whose tiles (NAME.tile-I-of-N.grtile, from
    /// `grsh --tile I/N`) are named or lie in a named folder (searched recursively) is
    /// written as NAME, in the format its name asks for, byte for byte the image one
    /// process renders; then its tiles are removed (unless --keep).
    Merge(merge::MergeArgs),

    /// Render an animation on a Slurm cluster: one array task per frame and tile, then a
    /// job that merges the tiles once every task succeeded.
    ///
    /// Writes two batch scripts to OUTPUT/.grsh/NAME/, submits them with sbatch (the
    /// merge with --dependency=afterok on the array) and prints the job ids. Every task
    /// runs in OUTPUT, which every node must see, as it must see this grsh binary, the
    /// Embree library beside it, the script and its assets. Running it again submits
    /// only the frames and tiles that are missing.
    Slurm(slurm::SlurmArgs),
}

const AFTER_HELP: &str = "\
Examples:
  grsh scene.lua                 render every gr.render call in scene.lua
  grsh -s 4 --size 1024x1024 scene.lua
                                 4 samples per pixel, at 1024x1024
  grsh --era legacy old.lua      force pre-2016 transform order
  grsh bench                     print the speed figures
  grsh --frames 1-240 turn.lua   render an animation (gr.render(root, 'turn-%04d.png', ...))
  grsh --tile 2/4 scene.lua      render the second of four bands of rows to tile files
  grsh merge out/                put the tiles in out/ together into their images
  grsh slurm turn.lua --frames 1-240 --tiles 4 --output /shared/turn --wait
                                 the same on a Slurm cluster, as an array job

Exit status: 0 on success, 1 when the script or a render fails, 2 on bad usage.";

fn parse_samples(s: &str) -> Result<u32, String> {
    let n: u32 = s.parse().map_err(|_| format!("`{s}` is not a whole number"))?;
    if n == 0 {
        return Err("samples must be at least 1".into());
    }
    Ok(n)
}

/// Most worker threads `--threads` takes: far more than any machine's cores, far fewer
/// than would take seconds to start (and then fail).
const MAX_THREADS: usize = 4096;

fn parse_threads(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if (1..=MAX_THREADS).contains(&n) => Ok(n),
        _ => Err(format!("`{}` is not a thread count from 1 to {MAX_THREADS}", short(s))),
    }
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && x <= 1e9 => Ok(x),
        _ => Err(format!("`{}` is not a number of seconds above 0", short(s))),
    }
}

/// `4G`, `512M`, `100K`, `123` (bytes); the suffixes are powers of 1024.
fn parse_memory(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (digits, unit) = match t.char_indices().last() {
        Some((i, c)) if c.is_ascii_alphabetic() => (&t[..i], c.to_ascii_uppercase()),
        _ => (t, 'B'),
    };
    let shift = match unit {
        'B' => 0,
        'K' => 10,
        'M' => 20,
        'G' => 30,
        'T' => 40,
        _ => return Err(format!("`{}` is not a size: use a number with K, M, G or T, e.g. 4G", short(s))),
    };
    match digits.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && x * ((1u64 << shift) as f64) < 1.8e19 => {
            Ok((x * (1u64 << shift) as f64) as u64)
        }
        _ => Err(format!("`{}` is not a size: use a number with K, M, G or T, e.g. 4G", short(s))),
    }
}

/// A command-line value cut to 40 characters for an error message.
fn short(s: &str) -> String {
    if s.chars().count() > 40 {
        format!("{}...", s.chars().take(40).collect::<String>())
    } else {
        s.to_string()
    }
}

fn parse_hair(s: &str) -> Result<HairLevel, String> {
    match s {
        "full" => Ok(HairLevel::Full),
        "quick" => Ok(HairLevel::Quick),
        _ => Err(format!("`{s}` is not a hair level: use full or quick")),
    }
}

/// `KEY=VALUE` for `--set`: numbers, `true`/`false`, `x,y,z` vectors, else text.
fn parse_setting(s: &str) -> Result<(String, grsh_engine::ParamValue), String> {
    use grsh_engine::ParamValue;
    let (k, v) = s.split_once('=').ok_or_else(|| format!("`{s}` is not KEY=VALUE, e.g. samples=16"))?;
    let k = k.trim();
    if k.is_empty() || !k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        return Err(format!("`{k}` is not an option name"));
    }
    let v = v.trim();
    let value = match v {
        "true" => ParamValue::Bool(true),
        "false" => ParamValue::Bool(false),
        _ => {
            let parts: Vec<&str> = v.split(',').collect();
            if let Ok(x) = v.parse::<f64>() {
                if !x.is_finite() {
                    return Err(format!("{k}: `{v}` is not a finite number"));
                }
                ParamValue::Number(x)
            } else if parts.len() == 3 && parts.iter().all(|p| p.trim().parse::<f64>().is_ok()) {
                let n: Vec<f64> = parts.iter().map(|p| p.trim().parse().unwrap_or(0.0)).collect();
                ParamValue::Vector(grsh_engine::glam::DVec3::new(n[0], n[1], n[2]))
            } else {
                ParamValue::Text(v.to_string())
            }
        }
    };
    Ok((k.to_string(), value))
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT, e.g. 512x512"))?;
    let w: u32 = w.trim().parse().map_err(|_| format!("width `{w}` is not a whole number"))?;
    let h: u32 = h.trim().parse().map_err(|_| format!("height `{h}` is not a whole number"))?;
    if w == 0 || h == 0 {
        return Err("width and height must be at least 1".into());
    }
    Ok((w, h))
}

/// Registers the plugins that come with grsh, the presets made of their stages, and
/// the default accelerator and strand shader.
pub fn default_registry() -> grsh_engine::Result<Registry> {
    let mut r = Registry::new();
    r.add(grsh_embree::EmbreePlugin)?;
    r.add(grsh_raytracer::RayTracerPlugin)?;
    r.add(grsh_ellipsoid::EllipsoidPlugin)?;
    r.add(grsh_hair::HairPlugin)?;
    r.add(grsh_groom::GroomPlugin)?;
    r.add(grsh_mesh_collider::MeshColliderPlugin)?;
    r.add(grsh_shadow_cube::ShadowCubePlugin)?;
    r.add(grsh_deep_opacity::DeepOpacityPlugin)?;
    r.add(grsh_gl::GlPlugin)?;
    r.add(grsh_path::PathPlugin)?;
    r.set_default_accelerator("embree");
    r.set_default_strand_shader("seed");
    // The composited presets shade hair with the GPU fibre model; the ray tracer alone
    // keeps the seed's.
    let preset = |name: &str, summary: &str, renderer: &str, shadows: Option<&str>, compositor: Option<&str>| {
        grsh_engine::Preset {
            name: name.into(),
            summary: summary.into(),
            renderer: renderer.into(),
            shadows: shadows.map(Into::into),
            strand_shader: Some(if compositor.is_some() { "fibre" } else { "seed" }.into()),
            compositor: compositor.map(Into::into),
        }
    };
    r.register_preset(preset(
        "hybrid",
        "the seed's composite, what gr.render draws: ray-traced surfaces with the hair's deep opacity shadows, lit hair blended over them",
        "raytracer",
        Some("deep-opacity"),
        Some("gl-hair"),
    ))?;
    r.register_preset(preset(
        "whitted",
        "the A4 ray tracer alone: hair traced as curves and lit by the seed's model, shadows from shadow rays",
        "raytracer",
        None,
        None,
    ))?;
    r.register_preset(preset(
        "preview",
        "the GL rasteriser: Lambert surfaces and unlit hair lines at the frame's density",
        "gl-preview",
        None,
        None,
    ))?;
    r.register_preset(preset(
        "hair-lighting",
        "the face demo's Hair Lighting: rasterised surfaces, every strand lit and deep-opacity shadowed, blended over them",
        "gl-preview",
        Some("deep-opacity"),
        Some("gl-hair"),
    ))?;
    Ok(r)
}

/// Runs the shell with grsh's plugins plus whatever `extra` registers: a user's binary
/// adds a plugin in one line, `grsh::main_with(|r| r.add(MyPlugin).map(drop))`.
pub fn main_with(extra: impl FnOnce(&mut Registry) -> grsh_engine::Result<()>) -> ExitCode {
    let cli = Cli::parse_from(script_args_last(std::env::args_os().collect()));
    if let Err(e) = interrupt::install() {
        eprintln!("grsh: warning: cannot watch for Ctrl-C (an interrupted write may leave a temporary file): {e}");
    }
    match run(cli, extra) {
        Ok(code) => code,
        Err(message) => {
            eprintln!("grsh: error: {message}");
            ExitCode::from(1)
        }
    }
}

/// Everything after the script belongs to the script, as with `lua`: `grsh scene.lua -q`
/// passes `-q` to the script as `arg[1]`. clap would take a known flag after the script
/// for grsh, so a `--` goes in before the script (the first word that is not an option,
/// an option's value or a subcommand).
fn script_args_last(mut argv: Vec<std::ffi::OsString>) -> Vec<std::ffi::OsString> {
    use clap::CommandFactory;
    let command = Cli::command();
    let takes_value = |word: &str| {
        command.get_arguments().any(|a| {
            let named = match word.strip_prefix("--") {
                Some(long) => a.get_long() == Some(long),
                None => word.len() == 2 && a.get_short() == word.chars().nth(1),
            };
            named && a.get_action().takes_values()
        })
    };
    let mut i = 1;
    while i < argv.len() {
        let Some(word) = argv[i].to_str() else { break };
        if word == "--" {
            return argv;
        }
        if word.starts_with('-') && word.len() > 1 {
            // `--size 512x512` takes the next word; `--size=512x512` and `-s4` do not.
            i += if !word.contains('=') && takes_value(word) { 2 } else { 1 };
            continue;
        }
        // clap adds `help` as a subcommand only when it builds the command.
        if word == "help" || command.get_subcommands().any(|c| c.get_name() == word) {
            return argv;
        }
        argv.insert(i, "--".into());
        return argv;
    }
    argv
}

/// A usage error (exit status 2, as clap's own), printed the way clap prints them.
fn usage_error(message: &str) -> ! {
    use clap::CommandFactory;
    Cli::command().error(clap::error::ErrorKind::MissingRequiredArgument, message).exit()
}

fn run(cli: Cli, extra: impl FnOnce(&mut Registry) -> grsh_engine::Result<()>) -> Result<ExitCode, String> {
    let flags = &cli.render;
    if let Some(bytes) = flags.memory_limit {
        grsh_engine::budget::set_limit(bytes);
    }
    if let Some(n) = flags.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| format!("cannot start {n} threads: {e}"))?;
    }
    let mut registry = default_registry().map_err(|e| e.to_string())?;
    extra(&mut registry).map_err(|e| format!("registering plugins: {e}"))?;
    let registry = Arc::new(registry);

    if flags.plugins {
        if flags.markdown {
            print!("{}", stage_tables(&registry));
        } else {
            print_plugins(&registry);
        }
        return Ok(ExitCode::SUCCESS);
    }
    use grsh_engine::{FrameSettings, ParamValue};
    let mut settings = FrameSettings::new();
    let mut soft_settings = FrameSettings::new();
    if let Some(r) = &flags.renderer {
        settings.set("renderer", ParamValue::Text(r.clone()));
    }
    if let Some(n) = flags.samples {
        settings.set("samples", ParamValue::Number(f64::from(n)));
    }
    if flags.no_shadows {
        settings.set("shadow_rays", ParamValue::Bool(false));
    }
    if let Some(n) = flags.shadow_resolution {
        soft_settings.set("resolution", ParamValue::Number(f64::from(n)));
    }
    if flags.hair == HairLevel::Quick {
        soft_settings.set("density", ParamValue::Number(0.25));
        settings.set("strand_shader", ParamValue::Text("unlit".into()));
    }
    for (k, v) in &flags.set {
        settings.set(k, v.clone());
    }
    let options = SessionOptions {
        era: flags.era,
        quiet: flags.quiet,
        size_override: flags.size,
        verbose: flags.verbose,
        settings,
        soft_settings,
        sandbox: flags.sandbox,
        time_limit: flags.time_limit,
        lua_memory_limit: Some(usize::try_from(grsh_engine::budget::limit()).unwrap_or(usize::MAX)),
        ..SessionOptions::default()
    };
    match &cli.command {
        Some(Command::Bench(args)) => return bench::run(args, registry, options).map(|()| ExitCode::SUCCESS),
        Some(Command::Merge(args)) => return merge::run(args),
        Some(Command::Slurm(args)) => return slurm::run(args, flags),
        None => {}
    }
    let Some(script) = &cli.script else {
        usage_error("no script given");
    };
    if let Some(seconds) = flags.time_limit {
        interrupt::watchdog(seconds, script);
    }
    let range = cli.frames.unwrap_or_default();
    let mut written = Vec::new();
    let started = std::time::Instant::now();
    for number in range.first..=range.last {
        let options = SessionOptions {
            frame: grsh_gr::FrameInfo { number, first: range.first, last: range.last },
            tile: cli.tile,
            ..options.clone()
        };
        // A fresh Lua state for every frame: a frame depends on its number alone, never on
        // what an earlier frame left behind, so any frame renders the same alone or in a run.
        let session = Session::new(registry.clone(), options).map_err(|e| e.to_string())?;
        // The window module, for scripts that build their own demos (examples/face.lua).
        grsh_ui::register(session.lua()).map_err(|e| format!("cannot set up the ui module: {e}"))?;
        let several = range.first != range.last;
        let at = if several { format!("frame {number}: ") } else { String::new() };
        match run_frame(&session, script, &cli.args, &session.options(), number, several) {
            Ok(files) => written.extend(files),
            Err(ScriptError::Lua { message, traceback }) => {
                eprintln!("grsh: error: {at}{message}");
                if let Some(tb) = traceback {
                    eprintln!("{}", tb.trim_end());
                }
                return Ok(ExitCode::from(1));
            }
            Err(e) => return Err(format!("{at}{e}")),
        }
    }
    if let Some(done) = &cli.done {
        frames::write_done(done, &written)?;
    }
    // The run's own time, which a cluster task's log keeps (`grsh bench cluster` reads it).
    if !flags.quiet && (cli.frames.is_some() || cli.tile.is_some()) {
        let n = range.len();
        let what = match cli.tile {
            Some(t) => format!(", tile {t}"),
            None => String::new(),
        };
        eprintln!(
            "grsh: rendered {n} frame{}{what} in {:.3} s",
            if n == 1 { "" } else { "s" },
            started.elapsed().as_secs_f64()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs the script for one frame; returns the files it wrote.
fn run_frame(
    session: &Session,
    script: &std::path::Path,
    args: &[String],
    options: &SessionOptions,
    number: i64,
    several: bool,
) -> Result<Vec<PathBuf>, ScriptError> {
    let outcome = session.run_file(script, args)?;
    let mut files: Vec<PathBuf> = outcome.renders.iter().map(|r| r.file.clone()).collect();
    if outcome.renders.is_empty() {
        match outcome.returned_root {
            // An A3 "puppet" script: show it, as a preview named after the script.
            Some(root) => {
                let stem = script.file_stem().map_or("preview".into(), |s| s.to_string_lossy().into_owned());
                let name = if several { format!("{stem}-{number:04}.png") } else { format!("{stem}.png") };
                let (w, h) = options.size_override.unwrap_or((512, 512));
                let file = PathBuf::from(name);
                session.preview_node(root, &file, w, h).map_err(|e| match e {
                    ScriptError::Lua { message, .. } => ScriptError::Lua { message, traceback: None },
                    other => other,
                })?;
                files.extend(session.take_renders().into_iter().map(|r| r.file));
            }
            // `image:save` and `node:write_strands` write files too, and a script that ran
            // a window did what it was for.
            None if !options.quiet && grsh_engine::output::files_written() == 0 && grsh_ui::windows_run() == 0 => {
                eprintln!("grsh: {} made no gr.render call, so no image was written", script.display())
            }
            None => {}
        }
    }
    Ok(files)
}

fn print_params(params: &[grsh_engine::ParamSpec]) {
    for p in params {
        println!("    {:<16} {} ({}): {}", p.name, p.kind, p.default_words(), p.doc);
    }
}

fn print_plugins(registry: &Registry) {
    println!("plugins: {}", registry.plugin_names().join(", "));
    println!("\nprimitives (gr.<type>(name, {{...}})):");
    for (f, plugin) in registry.primitive_factories() {
        println!("  gr.{} [{plugin}]: {}", f.type_name(), f.summary());
        print_params(f.params());
    }
    println!("\nrenderers:");
    for (r, plugin) in registry.renderers() {
        println!("  {} [{plugin}]: {}", r.name(), r.summary());
        print_params(r.params());
    }
    println!("\nshadow providers (shadows = NAME):");
    for (s, plugin) in registry.shadow_providers() {
        println!("  {} [{plugin}]: {}", s.name(), s.summary());
        print_params(s.params());
    }
    println!("\nstrand shaders (strand_shader = NAME):");
    for (s, plugin) in registry.strand_shaders() {
        println!("  {} [{plugin}]: {}", s.name(), s.summary());
    }
    println!("\nstrand compositors (compositor = NAME):");
    for (c, plugin) in registry.strand_compositors() {
        println!("  {} [{plugin}]: {}", c.name(), c.summary());
        print_params(c.params());
    }
    println!("\naccelerators (accelerator = NAME):");
    for (a, plugin) in registry.accelerators() {
        println!("  {} [{plugin}]", a.name());
    }
    println!("\npresets (renderer = NAME):");
    for (p, _) in registry.presets() {
        let mut stages = vec![format!("renderer {}", p.renderer)];
        if let Some(s) = &p.shadows {
            stages.push(format!("shadows {s}"));
        }
        if let Some(s) = &p.strand_shader {
            stages.push(format!("strand shader {s}"));
        }
        if let Some(c) = &p.compositor {
            stages.push(format!("compositor {c}"));
        }
        println!("  {}: {} [{}]", p.name, p.summary, stages.join(", "));
    }
    println!("\nstrand modifiers (gr.hair{{modifiers = {{{{NAME, {{...}}}}, ...}}}}, hair:modify(NAME, {{...}})):");
    for (m, plugin) in registry.modifiers() {
        println!("  {} [{plugin}]: {}", m.name(), m.summary());
        print_params(m.params());
    }
    println!("\nframe options (every frame):");
    print_params(&grsh_engine::pipeline::frame_params());
}

/// The parameter tables of every primitive and stage, as the Markdown that
/// docs/LUA-API.md holds between its `<!-- params:begin -->` and `<!-- params:end -->`
/// markers (a test compares them).
pub fn stage_tables(registry: &Registry) -> String {
    use std::fmt::Write as _;
    fn table(out: &mut String, title: &str, summary: &str, params: &[grsh_engine::ParamSpec]) {
        let _ = writeln!(out, "#### {title}\n");
        if !summary.is_empty() {
            let _ = writeln!(out, "{summary}\n");
        }
        if params.is_empty() {
            let _ = writeln!(out, "No parameters.\n");
            return;
        }
        let _ = writeln!(out, "| key | kind | default | meaning |\n|---|---|---|---|");
        for p in params {
            let default = match &p.default {
                Some(d) => format!("`{d:?}`"),
                None if p.kind == grsh_engine::ParamKind::Modifiers => "none".to_string(),
                None => "required".to_string(),
            };
            let _ = writeln!(out, "| `{}` | {} | {default} | {} |", p.name, p.kind, p.doc.replace('|', "\\|"));
        }
        out.push('\n');
    }
    let mut out = String::new();
    table(
        &mut out,
        "Every frame",
        "Keys every gr.render, gr.preview and gr.frame options table takes.",
        &grsh_engine::pipeline::frame_params(),
    );
    for (f, _) in registry.primitive_factories() {
        table(&mut out, &format!("gr.{}", f.type_name()), f.summary(), f.params());
    }
    for (r, _) in registry.renderers() {
        table(&mut out, &format!("renderer `{}`", r.name()), r.summary(), r.params());
    }
    for (s, _) in registry.shadow_providers() {
        table(&mut out, &format!("shadows `{}`", s.name()), s.summary(), s.params());
    }
    for (c, _) in registry.strand_compositors() {
        table(&mut out, &format!("compositor `{}`", c.name()), c.summary(), c.params());
    }
    for (m, _) in registry.modifiers() {
        table(&mut out, &format!("modifier `{}`", m.name()), m.summary(), m.params());
    }
    out
}
