//! A real one-node Slurm: `scripts/slurm-one-node.sh` starts munged, slurmctld and slurmd
//! with a private configuration in a scratch folder; `grsh slurm ... --frames 1-4
//! --tiles 2 --wait` renders an animation as an array job and a merge job on it; the
//! merged frames must equal the one-process frames byte for byte. Then a rerun submits
//! nothing, a lost frame is resubmitted alone, and a failing frame is reported by task,
//! frame and tile. The daemons are stopped by their pids when the test ends, also when it
//! fails.
//!
//! Without Slurm (the Debian packages `slurm-wlm` and `munge`, which scripts/setup.sh
//! installs) or without root, the test fails in CI (`CI=true`) and is skipped by name,
//! with the reason, elsewhere.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{grsh, project, run_ok, Scratch};

const SCENE: &str = r#"
local f = gr.frame_number()
if f == tonumber(arg[1] or -1) then error(('frame %d breaks on purpose'):format(f)) end
local root = gr.node('root')
local ball = gr.nh_sphere('ball', {0, 0, -1}, 1.2)
ball:set_material(gr.material({0.7, 0.3, 0.2}, {0.5, 0.5, 0.5}, 25))
root:add_child(ball)
local box = gr.nh_box('box', {-1.6 + 0.4 * f, -1.2, 0.5}, 0.6)
box:set_material(gr.material({0.2, 0.6, 0.3}, {0.2, 0.2, 0.2}, 10))
root:add_child(box)
local tuft = gr.hair('tuft', {centre = {0, 0, -1}, radii = {1.2, 1.2, 1.2}, density = 40, segments = 4,
                              length = 0.3 + 0.1 * f, force = {0.5 * f, -1, 0}, colour = {0.9, 0.8, 0.2}})
root:add_child(tuft)
local light = gr.light({3, 4, 5}, {0.9, 0.9, 0.9}, {1, 0, 0})
gr.render(root, 'f-%04d.png', 40, 36, {0, 0, 6}, {0, 0, -1}, {0, 1, 0}, 40, {0.3, 0.3, 0.3}, {light},
          {renderer = arg[2] or 'path', samples = 4})
"#;

/// The cluster this test started; stopped when dropped, by the pids it recorded.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Result<Cluster, String> {
        let out = Command::new("bash")
            .arg(project().join("scripts/slurm-one-node.sh"))
            .arg("start")
            .arg(dir)
            .output()
            .map_err(|e| format!("cannot run scripts/slurm-one-node.sh: {e}"))?;
        let cluster = Cluster { dir: dir.to_path_buf(), conf: dir.join("slurm.conf") };
        if !out.status.success() {
            return Err(format!(
                "scripts/slurm-one-node.sh start failed ({}): {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(cluster)
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ =
            Command::new("bash").arg(project().join("scripts/slurm-one-node.sh")).arg("stop").arg(&self.dir).status();
    }
}

/// Why a one-node Slurm cannot run here, if it cannot.
fn missing_slurm() -> Option<String> {
    let found = |tool: &str| {
        ["/usr/sbin", "/usr/bin", "/usr/local/sbin", "/usr/local/bin"].iter().any(|d| Path::new(d).join(tool).is_file())
    };
    let absent: Vec<&str> =
        ["munged", "slurmctld", "slurmd", "sbatch", "squeue"].into_iter().filter(|t| !found(t)).collect();
    if !absent.is_empty() {
        return Some(format!(
            "Slurm is not installed ({} missing; scripts/setup.sh installs the Debian packages slurm-wlm and munge)",
            absent.join(", ")
        ));
    }
    let uid = Command::new("id").arg("-u").output().ok().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if uid.as_deref() != Some("0") {
        return Some("a one-node Slurm needs root (slurmd starts jobs as their users)".into());
    }
    None
}

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

fn slurm(s: &Scratch, conf: &Path, args: &[&str]) -> std::process::Output {
    grsh().current_dir(s.path()).env("SLURM_CONF", conf).arg("slurm").args(args).output().unwrap()
}

#[test]
fn slurm_array_job_merges_to_the_one_process_frames() {
    if let Some(why) = missing_slurm() {
        if in_ci() {
            panic!("slurm_array_job_merges_to_the_one_process_frames: {why}, and CI must run this check");
        }
        eprintln!("slurm_array_job_merges_to_the_one_process_frames: skipped: {why}");
        return;
    }
    let s = Scratch::new("slurm");
    s.write("anim.lua", SCENE);
    let one = s.path().join("one");
    std::fs::create_dir_all(&one).unwrap();
    run_ok(&one, &["--quiet", "--frames", "1-4", "../anim.lua"]);
    let cluster = Cluster::start(&s.path().join("cluster")).unwrap_or_else(|e| panic!("{e}"));
    std::fs::create_dir_all(s.path().join("out")).unwrap();

    let args = ["anim.lua", "--frames", "1-4", "--tiles", "2", "--output", "out", "--wait"];
    let out = slurm(&s, &cluster.conf, &args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "grsh slurm failed: {}\nstdout: {stdout}\nstderr: {stderr}", out.status);
    assert!(stdout.contains("array job ") && stdout.contains("merge job "), "{stdout}");
    for f in 1..=4 {
        let name = format!("f-{f:04}.png");
        let a = std::fs::read(one.join(&name)).unwrap();
        let b = std::fs::read(s.path().join("out").join(&name)).unwrap_or_else(|e| panic!("{name}: {e}\n{stderr}"));
        assert!(a == b, "{name} from the cluster differs from the one-process frame");
    }
    let tiles: Vec<_> = std::fs::read_dir(s.path().join("out"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".grtile"))
        .collect();
    assert!(tiles.is_empty(), "the merge job removes the tiles");

    // Everything is there: nothing to submit.
    let out = slurm(&s, &cluster.conf, &args);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing to do"), "{}", String::from_utf8_lossy(&out.stderr));

    // A lost frame is submitted again, alone: its two tasks and the merge.
    std::fs::remove_file(s.path().join("out/f-0003.png")).unwrap();
    let dry = slurm(&s, &cluster.conf, &[&args[..7], &["--dry-run"]].concat());
    let text = String::from_utf8_lossy(&dry.stdout);
    assert!(text.contains("#SBATCH --array=4-5\n"), "{text}");
    let out = slurm(&s, &cluster.conf, &args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read(one.join("f-0003.png")).unwrap() == std::fs::read(s.path().join("out/f-0003.png")).unwrap());

    // The hybrid hair renderer too (its GL strand pass runs headless inside the tasks).
    let hybrid = s.path().join("hybrid-one");
    std::fs::create_dir_all(&hybrid).unwrap();
    run_ok(&hybrid, &["--quiet", "--frames", "1-2", "../anim.lua", "-1", "hybrid"]);
    std::fs::create_dir_all(s.path().join("hy")).unwrap();
    let out = slurm(
        &s,
        &cluster.conf,
        &["anim.lua", "--frames", "1-2", "--tiles", "2", "--output", "hy", "--wait", "--", "-1", "hybrid"],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for name in ["f-0001.png", "f-0002.png"] {
        assert!(
            std::fs::read(hybrid.join(name)).unwrap() == std::fs::read(s.path().join("hy").join(name)).unwrap(),
            "hybrid {name} from the cluster differs from the one-process frame"
        );
    }

    // A frame that fails is reported by task, frame and tile, with its log, and the run
    // exits 1; the merge does not run.
    std::fs::create_dir_all(s.path().join("bad")).unwrap();
    let out = slurm(
        &s,
        &cluster.conf,
        &["anim.lua", "--frames", "1-2", "--tiles", "2", "--output", "bad", "--wait", "--", "2"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("task 2 of grsh-anim") && stderr.contains("frame 2, tile 1 of 2"), "{stderr}");
    assert!(stderr.contains("task 3 of grsh-anim") && stderr.contains("frame 2, tile 2 of 2"), "{stderr}");
    assert!(stderr.contains("frame 2 breaks on purpose"), "the log's end is shown: {stderr}");
    assert!(!stderr.contains("task 0 of") && !stderr.contains("task 1 of"), "{stderr}");
    assert!(!s.path().join("bad/f-0001.png").exists(), "no merge after a failed task");
    drop(cluster);
}
