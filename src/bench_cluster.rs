//! `grsh bench cluster`: what a Slurm cluster costs and gains on the path-traced bob.
//!
//! It renders the face demo's `seed_bob` (the seed's bob, which these figures have always
//! measured) with the path tracer twice: in one process on every
//! core of this machine, and as `--tiles` array tasks of one CPU each, merged by a merge
//! job, on the cluster that `sbatch` reaches (`SLURM_CONF`). Each task's log holds the
//! task's own time (`grsh: rendered 1 frame, tile I/N in S s`), so the figures separate
//! the rendering from what the cluster adds: submitting, scheduling, starting a process
//! per task, growing the hair again in every task, and the merge.
//!
//! The work folder is a temporary one, so on a cluster of several nodes set `TMPDIR` to a
//! folder they share.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use crate::bench::Bundle;

const BOB: &str = r#"-- grsh bench cluster: the face demo's bob, path traced.
-- Tasks run in the output folder: the module is found from the script's own folder.
local here = arg[0]:match('(.*/)') or './'
package.path = here .. 'examples/lib/?.lua;' .. package.path
local face = require('face_scene')
local hair = face.grow('seed_bob')
local root = face.scene(hair)
gr.render(root, 'bob.png', SIZE, SIZE, face.EYE, face.VIEW, face.UP, face.FOV, face.AMBIENT, face.lights(),
          {renderer = 'path', samples = SPP, max_depth = 8})
"#;

fn uptime() -> String {
    Command::new("uptime")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "(uptime is not available)".into())
}

/// Seconds from each `task-*.out` log under `logs`.
fn task_seconds(logs: &Path) -> Vec<f64> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(logs) else { return out };
    for e in entries.flatten() {
        if !e.file_name().to_string_lossy().starts_with("task-") {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(e.path()) else { continue };
        for line in text.lines() {
            if let Some(rest) = line.strip_prefix("grsh: rendered ") {
                if let Some(s) = rest.rsplit(" in ").next().and_then(|t| t.strip_suffix(" s")) {
                    if let Ok(x) = s.parse::<f64>() {
                        out.push(x);
                    }
                }
            }
        }
    }
    out
}

pub fn run(bundle: &Bundle, size: u32, spp: u32, tiles: u32) -> Result<(), String> {
    if tiles == 0 {
        return Err("--tiles must be at least 1".into());
    }
    let exe = std::env::current_exe().map_err(|e| format!("cannot find grsh's own executable: {e}"))?;
    let sinfo = Command::new("sinfo").args(["-h", "-o", "%D %c %T"]).output();
    let nodes = match sinfo {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).trim().to_string(),
        _ => {
            return Err("no Slurm cluster answers (sinfo failed): start a private one-node cluster with \
                        `bash scripts/slurm-one-node.sh start DIR` and set SLURM_CONF=DIR/slurm.conf"
                .into())
        }
    };
    let dir = bundle.path();
    let script = BOB.replace("SIZE", &size.to_string()).replace("SPP", &spp.to_string());
    std::fs::write(dir.join("bob.lua"), script).map_err(|e| format!("{}: {e}", dir.display()))?;
    let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    println!("cluster: the path-traced bob, {size}x{size}, {spp} spp; Slurm nodes (count, CPUs, state): {nodes}");
    println!("load before: {}", uptime());

    let start = Instant::now();
    let status = Command::new(&exe)
        .current_dir(dir)
        .args(["--quiet", "bob.lua"])
        .status()
        .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
    if !status.success() {
        return Err(format!("the one-process render failed ({status})"));
    }
    let one = start.elapsed().as_secs_f64();
    let whole = std::fs::read(dir.join("bob.png")).map_err(|e| format!("bob.png: {e}"))?;
    println!("one process ({cpus} threads), start to PNG: {one:.2} s");

    let out = dir.join("cluster");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let start = Instant::now();
    let result = Command::new(&exe)
        .current_dir(dir)
        .args(["slurm", "bob.lua", "--tiles", &tiles.to_string(), "--cpus-per-task", "1", "--output", "cluster"])
        .args(["--job-name", "grsh-bench", "--wait"])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
    let cluster = start.elapsed().as_secs_f64();
    if !result.status.success() {
        return Err(format!(
            "grsh slurm failed ({}): {}",
            result.status,
            String::from_utf8_lossy(&result.stderr).trim()
        ));
    }
    let merged = std::fs::read(out.join("bob.png")).map_err(|e| format!("the merged bob.png: {e}"))?;
    let tasks = task_seconds(&out.join(".grsh/grsh-bench/logs"));
    println!("load after: {}", uptime());
    println!(
        "{tiles} tiles as {tiles} array tasks (1 CPU each) + merge job, submit to merged PNG: {cluster:.2} s \
         (merged image {} the one-process image)",
        if merged == whole { "byte-identical to" } else { "DIFFERS from" }
    );
    if tasks.len() as u32 == tiles {
        let sum: f64 = tasks.iter().sum();
        let mean = sum / tasks.len() as f64;
        let max = tasks.iter().cloned().fold(0.0, f64::max);
        let min = tasks.iter().cloned().fold(f64::INFINITY, f64::min);
        println!(
            "time per task, inside the task (hair growth + its tile, 1 thread): mean {mean:.2} s, {min:.2}-{max:.2} s"
        );
        // What the cluster spent beyond rendering, per task, in CPU-seconds: the wall
        // time times the CPUs that ran tasks, less the tasks' own time.
        let slots = cpus.min(tiles as usize) as f64;
        let overhead = ((cluster * slots - sum) / f64::from(tiles)).max(0.0);
        println!("overhead per task (scheduling, process start, the merge job's share): {overhead:.2} s");
        println!(
            "on N nodes a frame takes about {mean:.2} s x {tiles} / N + {overhead:.2} s: more nodes pay off while \
             a tile takes much longer than {overhead:.2} s"
        );
    } else {
        println!("(found the times of {} of {tiles} tasks in the logs)", tasks.len());
    }
    Ok(())
}
