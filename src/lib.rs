//! The `grsh` shell: command-line parsing, plugin wiring, and the benchmark.
//!
//! This crate is where plugins meet: it registers the Embree accelerator and the ray
//! tracer into a [`Registry`], lets an embedding binary add its own plugins
//! ([`main_with`]), and runs the script through a [`grsh_gr::Session`].

mod bench;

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
    #[arg(short = 'j', long, value_name = "N", global = true)]
    threads: Option<usize>,

    /// Print nothing but errors: no progress bar, no summary lines.
    #[arg(short, long, global = true)]
    quiet: bool,

    /// Samples per pixel for anti-aliasing: 1, 4, 9, 16, ... (a square grid in each pixel).
    #[arg(short, long, value_name = "N", default_value_t = 1, value_parser = parse_samples, global = true)]
    samples: u32,

    /// Render every image at WIDTHxHEIGHT (e.g. 512x512) instead of the size the script asks for.
    #[arg(long, value_name = "WxH", value_parser = parse_size, global = true)]
    size: Option<(u32, u32)>,

    /// Trace no shadow rays (a quicker, flatter preview).
    #[arg(long, global = true)]
    no_shadows: bool,

    /// How to draw hair: `full` (hair lighting, shadows, every strand) or `quick` (the
    /// seed's interactive level: unlit, every fourth strand).
    #[arg(long, value_name = "LEVEL", default_value = "full", value_parser = parse_hair, global = true)]
    hair: grsh_gr::HairQuality,

    /// Texels on a side of each of the six depth maps of a light's hair shadow cube.
    #[arg(long, value_name = "N", default_value_t = 512, global = true)]
    shadow_resolution: u32,

    /// Print how long each stage of every render took.
    #[arg(short, long, global = true)]
    verbose: bool,

    /// List the registered plugins and the primitive types they add to `gr`, then exit.
    #[arg(long)]
    plugins: bool,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the project's speed figures: rays, hair growth, the hair frame.
    ///
    /// `rays`: CS488's nonhier.lua (1 sample per pixel) and macho-cows.lua (4 samples) at
    /// 512x512 — the whole process's wall time from start to PNG written, the
    /// acceleration structure's build time, primary and shadow rays per second per thread
    /// (with shading). `hair`: the standard groom (50,000 strands x 16 segments) grown
    /// with a Lua force field and with a constant force — time from script to strands,
    /// strands/s, segments/s, share of time inside Lua. `frame`: the standard hair frame
    /// on the CC0 head at 512x512 — whole process and each stage (shadow cube, ray
    /// tracing, hair lighting, sort, draw, ...).
    Bench(bench::BenchArgs),
}

const AFTER_HELP: &str = "\
Examples:
  grsh scene.lua                 render every gr.render call in scene.lua
  grsh -s 4 --size 1024x1024 scene.lua
                                 4 samples per pixel, at 1024x1024
  grsh --era legacy old.lua      force pre-2016 transform order
  grsh bench                     print the speed figures

Exit status: 0 on success, 1 when the script or a render fails, 2 on bad usage.";

fn parse_samples(s: &str) -> Result<u32, String> {
    let n: u32 = s.parse().map_err(|_| format!("`{s}` is not a whole number"))?;
    let r = (n as f64).sqrt().round() as u32;
    if n == 0 || r * r != n {
        return Err(format!("{n} is not a square number (use 1, 4, 9, 16, ...)"));
    }
    Ok(n)
}

fn parse_hair(s: &str) -> Result<grsh_gr::HairQuality, String> {
    match s {
        "full" => Ok(grsh_gr::HairQuality::Full),
        "quick" => Ok(grsh_gr::HairQuality::Quick),
        _ => Err(format!("`{s}` is not a hair level: use full or quick")),
    }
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

/// Registers the plugins that come with grsh.
pub fn default_registry() -> grsh_engine::Result<Registry> {
    let mut r = Registry::new();
    r.add(grsh_embree::EmbreePlugin)?;
    r.add(grsh_raytracer::RayTracerPlugin)?;
    r.add(grsh_ellipsoid::EllipsoidPlugin)?;
    r.add(grsh_hair::HairPlugin)?;
    r.add(grsh_shadow_cube::ShadowCubePlugin)?;
    r.add(grsh_gl::GlPlugin)?;
    Ok(r)
}

/// Runs the shell with grsh's plugins plus whatever `extra` registers: a user's binary
/// adds a plugin in one line, `grsh::main_with(|r| r.add(MyPlugin).map(drop))`.
pub fn main_with(extra: impl FnOnce(&mut Registry) -> grsh_engine::Result<()>) -> ExitCode {
    let cli = Cli::parse();
    match run(cli, extra) {
        Ok(code) => code,
        Err(message) => {
            eprintln!("grsh: error: {message}");
            ExitCode::from(1)
        }
    }
}

fn run(cli: Cli, extra: impl FnOnce(&mut Registry) -> grsh_engine::Result<()>) -> Result<ExitCode, String> {
    let flags = &cli.render;
    if let Some(n) = flags.threads {
        if n == 0 {
            return Err("--threads must be at least 1".into());
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| format!("cannot start {n} threads: {e}"))?;
    }
    let mut registry = default_registry().map_err(|e| e.to_string())?;
    extra(&mut registry).map_err(|e| format!("registering plugins: {e}"))?;
    let registry = Arc::new(registry);

    if flags.plugins {
        print_plugins(&registry);
        return Ok(ExitCode::SUCCESS);
    }
    let options = SessionOptions {
        era: flags.era,
        quiet: flags.quiet,
        samples_per_pixel: flags.samples,
        size_override: flags.size,
        shadows: !flags.no_shadows,
        hair_quality: flags.hair,
        shadow_resolution: flags.shadow_resolution,
        verbose: flags.verbose,
    };
    if let Some(Command::Bench(args)) = &cli.command {
        return bench::run(args, registry, options).map(|()| ExitCode::SUCCESS);
    }
    let Some(script) = &cli.script else {
        return Err("no script given. Usage: grsh [OPTIONS] SCRIPT [ARGS]... (see grsh --help)".into());
    };
    let session = Session::new(registry, options.clone()).map_err(|e| e.to_string())?;
    // The window module, for scripts that build their own demos (examples/face.lua).
    grsh_ui::register(session.lua()).map_err(|e| format!("cannot set up the ui module: {e}"))?;
    match session.run_file(script, &cli.args) {
        Ok(outcome) => {
            if outcome.renders.is_empty() {
                match outcome.returned_root {
                    // An A3 "puppet" script: show it, as a preview named after the script.
                    Some(root) => {
                        let stem = script.file_stem().map_or("preview".into(), |s| s.to_string_lossy().into_owned());
                        let file = PathBuf::from(format!("{stem}.png"));
                        let (w, h) = options.size_override.unwrap_or((512, 512));
                        if let Err(e) = session.preview_node(root, &file, w, h) {
                            return Err(match e {
                                ScriptError::Lua { message, .. } => message,
                                other => other.to_string(),
                            });
                        }
                    }
                    None if !options.quiet => {
                        eprintln!("grsh: {} made no gr.render call, so no image was written", script.display())
                    }
                    None => {}
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(ScriptError::Lua { message, traceback }) => {
            eprintln!("grsh: error: {message}");
            if let Some(tb) = traceback {
                eprintln!("{}", tb.trim_end());
            }
            Ok(ExitCode::from(1))
        }
        Err(e) => Err(e.to_string()),
    }
}

fn print_plugins(registry: &Registry) {
    println!("plugins: {}", registry.plugin_names().join(", "));
    for f in registry.primitive_factories() {
        println!("\ngr.{}(name, {{...}}): {}", f.type_name(), f.summary());
        for p in f.params() {
            let default = p.default.as_ref().map_or("required".to_string(), |d| format!("default {d:?}"));
            println!("  {:<16} {} ({default}): {}", p.name, p.kind, p.doc);
        }
    }
}
