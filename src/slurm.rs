//! `grsh slurm`: an animation as a Slurm array job, one task per frame and tile, and a
//! merge job that runs when every task has succeeded.
//!
//! Task `id` (`SLURM_ARRAY_TASK_ID`) renders frame `FIRST + id / TILES`, tile
//! `id % TILES + 1`; the batch script does that arithmetic itself, so `--dry-run` shows
//! the whole mapping. Every task runs in the output folder and, when it succeeded, leaves
//! a list of the files it wrote (`grsh --done`) in `OUTPUT/.grsh/NAME/done/`. A task is
//! done when its list exists and every file on it is there (a tile, or the image it was
//! merged into); running `grsh slurm` again submits only the tasks that are not done, and
//! the merge job only when tiles are waiting for one. Nothing here needs Slurm's
//! accounting database: `--wait` polls `squeue` and then reads the lists and the logs.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Duration;

use grsh_engine::tiles::output_of_tile;

use crate::frames::{parse_frames, read_done, FrameRange};
use crate::RenderFlags;

#[derive(Debug, clap::Args)]
pub struct SlurmArgs {
    /// The Lua scene script (it reads its frame with gr.frame_number()).
    #[arg(value_name = "SCRIPT")]
    script: PathBuf,

    /// The frames to render, FIRST-LAST or one frame.
    #[arg(long, value_name = "FIRST-LAST", value_parser = parse_frames, default_value = "1")]
    frames: FrameRange,

    /// Tiles (bands of rows) per image: one array task each. 1 renders whole images and
    /// needs no merge job.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=10000))]
    tiles: u32,

    /// The Slurm partition to run in [default: the cluster's default partition].
    #[arg(long, value_name = "NAME")]
    partition: Option<String>,

    /// The time limit of every task and of the merge, in Slurm's format (e.g. 30,
    /// 2:00:00, 1-12) [default: the partition's].
    #[arg(long, value_name = "TIME")]
    time: Option<String>,

    /// The folder the images go to, which every node must see; tasks run in it, so the
    /// script's relative output names land there.
    #[arg(long, value_name = "DIR", default_value = ".")]
    output: PathBuf,

    /// CPUs (render threads) per task.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=4096))]
    cpus_per_task: u32,

    /// The jobs' name [default: grsh-SCRIPT, from the script's file name].
    #[arg(long, value_name = "NAME")]
    job_name: Option<String>,

    /// An extra argument for both sbatch calls (e.g. --sbatch-arg=--account=hair); repeatable.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,

    /// Wait until the jobs have finished, then report any task that failed (by frame and
    /// tile, with the end of its log) and exit 1 if one did.
    #[arg(long)]
    wait: bool,

    /// Print the batch scripts and the sbatch commands instead of submitting anything.
    #[arg(long)]
    dry_run: bool,

    /// Arguments for the script (after `--`), as `arg[1]`, `arg[2]`, ...
    #[arg(value_name = "ARGS", last = true)]
    args: Vec<String>,
}

/// Everything the batch scripts say.
struct Plan {
    name: String,
    /// The output folder, absolute.
    dir: PathBuf,
    /// `dir/.grsh/NAME`: scripts, done lists, logs.
    state: PathBuf,
    grsh: PathBuf,
    script: PathBuf,
    frames: FrameRange,
    tiles: u32,
    /// The render flags every task repeats.
    flags: Vec<String>,
    args: Vec<String>,
    partition: Option<String>,
    time: Option<String>,
    cpus: u32,
}

/// A word for a shell script: as it is when that is safe, else in single quotes.
fn quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn path_str(p: &Path) -> Result<&str, String> {
    p.to_str().ok_or_else(|| format!("{} is not UTF-8, which a batch script cannot name", p.display()))
}

/// The render flags of this command line, as a task's command line repeats them.
fn forwarded_flags(flags: &RenderFlags) -> Result<Vec<String>, String> {
    use grsh_engine::ParamValue;
    let mut out = Vec::new();
    match flags.era {
        grsh_gr::EraSetting::Auto => {}
        grsh_gr::EraSetting::Forced(grsh_gr::Era::Legacy) => out.extend(["--era".into(), "legacy".into()]),
        grsh_gr::EraSetting::Forced(grsh_gr::Era::Modern) => out.extend(["--era".into(), "modern".into()]),
    }
    if let Some(n) = flags.samples {
        out.extend(["--samples".into(), n.to_string()]);
    }
    if let Some(r) = &flags.renderer {
        out.extend(["--renderer".into(), r.clone()]);
    }
    for (k, v) in &flags.set {
        let v = match v {
            ParamValue::Number(x) => x.to_string(),
            ParamValue::Count(c) => c.to_string(),
            ParamValue::Bool(b) => b.to_string(),
            ParamValue::Text(t) => t.clone(),
            ParamValue::Vector(v) => format!("{},{},{}", v.x, v.y, v.z),
            ParamValue::Planes(_) => return Err(format!("--set {k}: a list of planes cannot be passed on")),
        };
        out.extend(["--set".into(), format!("{k}={v}")]);
    }
    if let Some((w, h)) = flags.size {
        out.extend(["--size".into(), format!("{w}x{h}")]);
    }
    if flags.no_shadows {
        out.push("--no-shadows".into());
    }
    if flags.hair == crate::HairLevel::Quick {
        out.extend(["--hair".into(), "quick".into()]);
    }
    if let Some(n) = flags.shadow_resolution {
        out.extend(["--shadow-resolution".into(), n.to_string()]);
    }
    if flags.verbose {
        out.push("--verbose".into());
    }
    if flags.quiet {
        out.push("--quiet".into());
    }
    Ok(out)
}

impl Plan {
    fn tasks(&self) -> u64 {
        self.frames.len() * u64::from(self.tiles)
    }

    /// Frame and tile of task `id`.
    fn task(&self, id: u64) -> (i64, u32) {
        (self.frames.first + (id / u64::from(self.tiles)) as i64, (id % u64::from(self.tiles)) as u32 + 1)
    }

    fn done_list(&self, frame: i64, tile: u32) -> PathBuf {
        self.state.join("done").join(format!("frame-{frame}.tile-{tile}-of-{}", self.tiles))
    }

    fn logs(&self) -> PathBuf {
        self.state.join("logs")
    }

    fn header(&self, lines: &mut String, job: &str, log: &str) -> Result<(), String> {
        use std::fmt::Write as _;
        let _ = writeln!(lines, "#SBATCH --job-name={}", quote(job));
        let _ = writeln!(lines, "#SBATCH --output={}", quote(&format!("{}/{log}", path_str(&self.logs())?)));
        let _ = writeln!(lines, "#SBATCH --chdir={}", quote(path_str(&self.dir)?));
        if let Some(p) = &self.partition {
            let _ = writeln!(lines, "#SBATCH --partition={}", quote(p));
        }
        if let Some(t) = &self.time {
            let _ = writeln!(lines, "#SBATCH --time={}", quote(t));
        }
        Ok(())
    }

    /// The array job's batch script, for the tasks `ids` (Slurm's `--array` syntax).
    fn array_script(&self, ids: &str) -> Result<String, String> {
        use std::fmt::Write as _;
        let mut s = String::from("#!/bin/bash\n");
        let _ = writeln!(
            s,
            "# grsh: frames {} of {}, {} tile{} each: one array task per frame and tile.",
            self.frames,
            self.script.display(),
            self.tiles,
            if self.tiles == 1 { "" } else { "s" }
        );
        self.header(&mut s, &self.name, "task-%A-%a.out")?;
        let _ = writeln!(s, "#SBATCH --array={ids}");
        let _ = writeln!(s, "#SBATCH --cpus-per-task={}", self.cpus);
        s.push_str("set -euo pipefail\n");
        let _ = writeln!(s, "first={}", self.frames.first);
        let _ = writeln!(s, "tiles={}", self.tiles);
        s.push_str("id=${SLURM_ARRAY_TASK_ID:?this script runs as a Slurm array task}\n");
        s.push_str("frame=$(( first + id / tiles ))\n");
        s.push_str("tile=$(( id % tiles + 1 ))\n");
        let _ = writeln!(s, "echo \"grsh: task $id: frame $frame, tile $tile of $tiles, on $(hostname)\"");
        let mut cmd = vec![quote(path_str(&self.grsh)?), "--threads".into(), "\"${SLURM_CPUS_PER_TASK:-1}\"".into()];
        cmd.extend(["--frames".into(), "\"$frame\"".into()]);
        if self.tiles > 1 {
            cmd.extend(["--tile".into(), "\"$tile/$tiles\"".into()]);
        }
        let done = self.state.join("done");
        cmd.extend(["--done".into(), format!("{}\"/frame-$frame.tile-$tile-of-$tiles\"", quote(path_str(&done)?))]);
        cmd.extend(self.flags.iter().map(|f| quote(f)));
        cmd.push(quote(path_str(&self.script)?));
        if !self.args.is_empty() {
            cmd.extend(self.args.iter().map(|a| quote(a)));
        }
        let _ = writeln!(s, "exec {}", cmd.join(" "));
        Ok(s)
    }

    /// The merge job's batch script.
    fn merge_script(&self) -> Result<String, String> {
        use std::fmt::Write as _;
        let mut s = String::from("#!/bin/bash\n");
        let _ = writeln!(s, "# grsh: merges the tiles of frames {} of {}.", self.frames, self.script.display());
        self.header(&mut s, &format!("{}-merge", self.name), "merge-%j.out")?;
        s.push_str("#SBATCH --cpus-per-task=1\n");
        s.push_str("set -euo pipefail\n");
        let _ = writeln!(s, "exec {} merge {}", quote(path_str(&self.grsh)?), quote(path_str(&self.dir)?));
        Ok(s)
    }

    /// Whether task `id` has finished: its list exists and names files that are there
    /// (each tile, or the image it has been merged into). Also says whether any of its
    /// tiles still waits to be merged.
    fn status(&self, id: u64) -> (bool, bool) {
        let (frame, tile) = self.task(id);
        let Some(files) = read_done(&self.done_list(frame, tile), &self.dir) else { return (false, false) };
        let mut unmerged = false;
        for f in files {
            if f.is_file() {
                unmerged |= output_of_tile(&f).is_some();
                continue;
            }
            match output_of_tile(&f) {
                Some((image, _)) if image.is_file() => {}
                _ => return (false, false),
            }
        }
        (true, unmerged)
    }
}

/// `0-3,7,9-10` for sorted ids.
fn array_spec(ids: &[u64]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < ids.len() {
        let start = ids[i];
        let mut end = start;
        while i + 1 < ids.len() && ids[i + 1] == end + 1 {
            i += 1;
            end = ids[i];
        }
        parts.push(if start == end { start.to_string() } else { format!("{start}-{end}") });
        i += 1;
    }
    parts.join(",")
}

/// Runs `sbatch --parsable ARGS... SCRIPT` and returns the job id it printed.
fn sbatch(extra: &[String], args: &[String], script: &Path) -> Result<String, String> {
    let out = Command::new("sbatch").arg("--parsable").args(extra).args(args).arg(script).output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            "sbatch was not found: is Slurm installed on this machine? (--dry-run prints the batch scripts without it)"
                .to_string()
        } else {
            format!("cannot run sbatch: {e}")
        }
    })?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(format!(
            "sbatch {} failed ({}): {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    // `--parsable` prints `ID` or `ID;CLUSTER`.
    let id: String = stdout.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(format!("sbatch printed `{}` where a job id was expected", stdout.trim()));
    }
    Ok(id)
}

/// Whether Slurm still lists any of `jobs` as pending or running.
fn any_queued(jobs: &[String]) -> bool {
    let out = Command::new("squeue").args(["-h", "-o", "%i", "-j", &jobs.join(",")]).output();
    match out {
        // squeue fails for ids the controller has already forgotten: those are finished.
        Ok(o) if o.status.success() => !String::from_utf8_lossy(&o.stdout).trim().is_empty(),
        _ => false,
    }
}

/// The end of a log, indented: from its last `grsh: error` line (the message, then some
/// of the traceback), else its last `n` lines; or why there is none.
fn log_tail(path: &Path, n: usize) -> String {
    match std::fs::read_to_string(path) {
        Ok(t) => {
            let lines: Vec<&str> = t.lines().collect();
            let from =
                lines.iter().rposition(|l| l.starts_with("grsh: error")).unwrap_or(lines.len().saturating_sub(n));
            lines[from..].iter().take(n).map(|l| format!("    {l}")).collect::<Vec<_>>().join("\n")
        }
        Err(e) => format!("    (no log at {}: {e})", path.display()),
    }
}

pub fn run(args: &SlurmArgs, flags: &RenderFlags) -> Result<ExitCode, String> {
    let cwd = std::env::current_dir().map_err(|e| format!("cannot find the current folder: {e}"))?;
    let script = cwd.join(&args.script);
    if !script.is_file() {
        return Err(format!("cannot read script {}: it is not a file", args.script.display()));
    }
    let dir = cwd.join(&args.output);
    if !dir.is_dir() {
        return Err(format!(
            "the output folder {} does not exist; make it (on a file system every node sees) first",
            args.output.display()
        ));
    }
    let dir = dir.canonicalize().map_err(|e| format!("cannot use the output folder {}: {e}", dir.display()))?;
    let script = script.canonicalize().map_err(|e| format!("cannot use {}: {e}", script.display()))?;
    let stem = script.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into());
    let name = args.job_name.clone().unwrap_or_else(|| format!("grsh-{stem}"));
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) {
        return Err(format!("--job-name `{name}`: use letters, digits, '-', '_' and '.' only"));
    }
    let grsh = std::env::current_exe().map_err(|e| format!("cannot find this grsh binary: {e}"))?;
    let plan = Plan {
        state: dir.join(".grsh").join(&name),
        name,
        dir,
        grsh,
        script,
        frames: args.frames,
        tiles: args.tiles,
        flags: forwarded_flags(flags)?,
        args: args.args.clone(),
        partition: args.partition.clone(),
        time: args.time.clone(),
        cpus: args.cpus_per_task,
    };
    let total = plan.tasks();

    // What is missing: tasks without a complete list, and tiles not yet merged.
    let mut missing = Vec::new();
    let mut unmerged = false;
    for id in 0..total {
        let (done, waiting) = plan.status(id);
        if !done {
            missing.push(id);
        }
        unmerged |= waiting;
    }
    let needs_merge = plan.tiles > 1 && (unmerged || !missing.is_empty());
    let array_path = plan.state.join("array.sh");
    let merge_path = plan.state.join("merge.sh");
    let ids = array_spec(&missing);

    if args.dry_run {
        if missing.is_empty() && !needs_merge {
            println!("# nothing to submit: all {total} tasks are done and merged");
            return Ok(ExitCode::SUCCESS);
        }
        let extra: String = args.sbatch_args.iter().map(|a| format!(" {}", quote(a))).collect();
        if !missing.is_empty() {
            println!("# {} (tasks {ids} of 0-{})", array_path.display(), total - 1);
            print!("{}", plan.array_script(&ids)?);
            println!("# submit: sbatch --parsable{extra} {}", array_path.display());
        }
        if needs_merge {
            println!("\n# {}", merge_path.display());
            print!("{}", plan.merge_script()?);
            let dep = if missing.is_empty() {
                String::new()
            } else {
                " --dependency=afterok:<array job id> --kill-on-invalid-dep=yes".into()
            };
            println!("# submit: sbatch --parsable{extra}{dep} {}", merge_path.display());
        }
        return Ok(ExitCode::SUCCESS);
    }
    if missing.is_empty() && !needs_merge {
        eprintln!("grsh: nothing to do: all {total} tasks of frames {} are done", plan.frames);
        return Ok(ExitCode::SUCCESS);
    }

    for d in [plan.state.join("done"), plan.logs()] {
        std::fs::create_dir_all(&d).map_err(|e| format!("cannot make {}: {e}", d.display()))?;
    }
    let write = |path: &Path, text: String| {
        grsh_engine::output::write_atomically(path, &[], |w| w.write_all(text.as_bytes())).map_err(|e| e.to_string())
    };
    let mut jobs = Vec::new();
    let mut array_id = None;
    if !missing.is_empty() {
        write(&array_path, plan.array_script(&ids)?)?;
        let id = sbatch(&args.sbatch_args, &[], &array_path)?;
        println!(
            "array job {id}: {} task{} of {total} (frames {}, {} tile{} each)",
            missing.len(),
            if missing.len() == 1 { "" } else { "s" },
            plan.frames,
            plan.tiles,
            if plan.tiles == 1 { "" } else { "s" }
        );
        jobs.push(id.clone());
        array_id = Some(id);
    }
    if needs_merge {
        write(&merge_path, plan.merge_script()?)?;
        let dep = match &array_id {
            Some(a) => vec![format!("--dependency=afterok:{a}"), "--kill-on-invalid-dep=yes".into()],
            None => vec![],
        };
        let id = sbatch(&args.sbatch_args, &dep, &merge_path)?;
        match &array_id {
            Some(a) => println!("merge job {id}: runs when every task of {a} has succeeded"),
            None => println!("merge job {id}: merges the tiles already rendered"),
        }
        jobs.push(id);
    }
    eprintln!("grsh: logs in {}; run the same command again to submit whatever is missing", plan.logs().display());
    if !args.wait {
        return Ok(ExitCode::SUCCESS);
    }

    while any_queued(&jobs) {
        std::thread::sleep(Duration::from_millis(500));
    }
    let mut failed = 0;
    for &id in &missing {
        if plan.status(id).0 {
            continue;
        }
        failed += 1;
        let (frame, tile) = plan.task(id);
        let log = plan.logs().join(format!("task-{}-{id}.out", array_id.as_deref().unwrap_or("")));
        eprintln!(
            "grsh: task {id} of {} (job {}) failed: frame {frame}, tile {tile} of {}; its log {} ends:\n{}",
            plan.name,
            array_id.as_deref().unwrap_or("?"),
            plan.tiles,
            log.display(),
            log_tail(&log, 5)
        );
    }
    if failed == 0 && needs_merge {
        let waiting = (0..total).filter(|&id| plan.status(id).1).count();
        if waiting > 0 {
            failed += 1;
            let merge_id = jobs.last().cloned().unwrap_or_default();
            let log = plan.logs().join(format!("merge-{merge_id}.out"));
            eprintln!(
                "grsh: the merge job {merge_id} of {} left the tiles of {waiting} task{} unmerged; its log {} ends:\n{}",
                plan.name,
                if waiting == 1 { "" } else { "s" },
                log.display(),
                log_tail(&log, 5)
            );
        }
    }
    if failed > 0 {
        if missing.iter().any(|&id| !plan.status(id).0) {
            eprintln!("grsh: the merge job did not run; run the same command again to submit the failed tasks");
        }
        return Ok(ExitCode::from(1));
    }
    eprintln!("grsh: frames {} are done in {}", plan.frames, plan.dir.display());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_specs_are_ranges() {
        assert_eq!(array_spec(&[0, 1, 2, 3]), "0-3");
        assert_eq!(array_spec(&[1, 3, 4, 5, 9]), "1,3-5,9");
        assert_eq!(array_spec(&[7]), "7");
    }

    #[test]
    fn words_are_quoted_for_the_shell() {
        assert_eq!(quote("/a/b.lua"), "/a/b.lua");
        assert_eq!(quote("it's"), r"'it'\''s'");
        assert_eq!(quote("a b"), "'a b'");
        assert_eq!(quote(""), "''");
    }
}
