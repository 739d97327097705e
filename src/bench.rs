//! `grsh bench`: the speed figures the project tracks.
//!
//! For each scene it measures (a) the whole process, start to PNG written, by running
//! this same executable as a child the way a user would, and (b) in-process render
//! statistics: the acceleration structure's build time and rays per second per thread.
//! Primary and shadow throughputs come from two renders of the same scene, with and
//! without shadow rays: the first gives primary rays (with shading) over its trace time,
//! the difference of the two times gives the shadow rays' share.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::Registry;
use grsh_gr::{RenderRecord, Session, SessionOptions};

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Folder holding nonhier.lua, macho-cows.lua and their OBJ files
    /// [default: ../shared/cs488/a4-2024 when it exists].
    #[arg(long, value_name = "DIR")]
    scenes: Option<PathBuf>,

    /// Image width and height in pixels.
    #[arg(long, value_name = "N", default_value_t = 512)]
    resolution: u32,

    /// Repetitions of each measurement; the best and the median are printed.
    #[arg(long, value_name = "N", default_value_t = 5)]
    runs: usize,
}

struct Case {
    script: &'static str,
    samples: u32,
}

const CASES: &[Case] = &[Case { script: "nonhier.lua", samples: 1 }, Case { script: "macho-cows.lua", samples: 4 }];

pub fn run(args: &BenchArgs, registry: Arc<Registry>, base: SessionOptions) -> Result<(), String> {
    let dir = match &args.scenes {
        Some(d) => d.clone(),
        None => {
            let d = PathBuf::from("../shared/cs488/a4-2024");
            if !d.is_dir() {
                return Err("grsh bench needs CS488's A4 scenes: pass --scenes DIR (the folder with nonhier.lua and macho-cows.lua)".into());
            }
            d
        }
    };
    let dir = dir.canonicalize().map_err(|e| format!("{}: {e}", dir.display()))?;
    let runs = args.runs.max(1);
    let n = args.resolution;
    let work = std::env::temp_dir().join(format!("grsh-bench-{}", std::process::id()));
    std::fs::create_dir_all(&work).map_err(|e| format!("{}: {e}", work.display()))?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find grsh's own executable: {e}"))?;

    println!("grsh bench: {n}x{n}, best and median of {runs} runs, {} threads", rayon::current_num_threads());
    println!("load average before: {}", load_average());
    println!(
        "{:<15} {:>3}  {:>22}  {:>10}  {:>18}  {:>17}",
        "scene", "spp", "whole process (s)", "BVH (ms)", "primary Mrays/s/t", "shadow Mrays/s/t"
    );
    let result = (|| -> Result<(), String> {
        for case in CASES {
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
            let opts = |shadows| SessionOptions {
                quiet: true,
                samples_per_pixel: case.samples,
                size_override: Some((n, n)),
                shadows,
                ..base.clone()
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

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}
