//! Animations and tiles without Slurm: a 4-frame animation rendered in one process, and
//! the same frames rendered as 4 × 4 tiles by 16 processes and merged, give the same
//! image files byte for byte — for the A4 ray tracer, the hybrid hair renderer (ray
//! traced surfaces, GL strands composited over them) and the path tracer. Also the frame
//! patterns, the errors, and `grsh slurm --dry-run`.

mod common;

use std::path::Path;

use common::{grsh, run_fail, run_ok, Scratch};

/// A small animated scene: a sphere, a box that moves with the frame, a tuft of hair
/// whose length grows with it. `RENDERER` and `OUT` are replaced.
const SCENE: &str = r#"
local f = gr.frame_number()
local first, last = gr.frame_range()
local root = gr.node('root')
local ball = gr.nh_sphere('ball', {0, 0, -1}, 1.2)
ball:set_material(gr.material({0.7, 0.3, 0.2}, {0.5, 0.5, 0.5}, 25))
root:add_child(ball)
local box = gr.nh_box('box', {-1.6 + 0.4 * (f - first), -1.2, 0.5}, 0.6)
box:set_material(gr.material({0.2, 0.6, 0.3}, {0.2, 0.2, 0.2}, 10))
root:add_child(box)
local tuft = gr.hair('tuft', {centre = {0, 0, -1}, radii = {1.2, 1.2, 1.2}, density = 60, segments = 4,
                              length = 0.3 + 0.1 * f, force = {0.5 * f, -1, 0}, colour = {0.9, 0.8, 0.2},
                              alpha = 0.7, seed = f})
root:add_child(tuft)
local light = gr.light({3, 4, 5}, {0.9, 0.9, 0.9}, {1, 0, 0})
gr.render(root, 'OUT', 40, 37, {0, 0, 6}, {0, 0, -1}, {0, 1, 0}, 40, {0.3, 0.3, 0.3}, {light},
          {renderer = 'RENDERER', samples = 4})
"#;

fn scene(renderer: &str, out: &str) -> String {
    SCENE.replace("RENDERER", renderer).replace("OUT", out)
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Renders frames 1-4 whole in `one/` and as 4 tiles per frame in `tiles/`, merges the
/// tiles, and compares every file.
fn one_process_equals_merged_tiles(renderer: &str, ext: &str) {
    let s = Scratch::new(&format!("tiles-{renderer}"));
    let out = format!("f-%02d.{ext}");
    s.write("anim.lua", &scene(renderer, &out));
    let one = s.path().join("one");
    let tiles = s.path().join("tiles");
    std::fs::create_dir_all(&one).unwrap();
    std::fs::create_dir_all(&tiles).unwrap();
    run_ok(&one, &["--quiet", "--frames", "1-4", "../anim.lua"]);
    for i in 1..=4 {
        let tile = format!("{i}/4");
        // One thread for the tiles, every core for the whole frames: the pixels may not
        // depend on the thread count either.
        run_ok(&tiles, &["--quiet", "-j", "1", "--frames", "1-4", "--tile", &tile, "../anim.lua"]);
    }
    let written: Vec<String> =
        std::fs::read_dir(&tiles).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(written.len(), 16, "4 frames x 4 tiles: {written:?}");
    assert!(written.iter().all(|n| n.ends_with(".grtile")), "tiles only, no images yet: {written:?}");
    run_ok(&tiles, &["merge", "--quiet", "."]);
    let mut distinct = std::collections::HashSet::new();
    for f in 1..=4 {
        let name = format!("f-{f:02}.{ext}");
        let a = read(&one.join(&name));
        let b = read(&tiles.join(&name));
        assert!(a == b, "{renderer}: {name} merged from tiles differs from the one-process render");
        distinct.insert(a);
    }
    assert_eq!(distinct.len(), 4, "{renderer}: the frames should differ from each other");
    let left: Vec<String> = std::fs::read_dir(&tiles)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".grtile"))
        .collect();
    assert!(left.is_empty(), "merge removes the tiles it used: {left:?}");
}

#[test]
fn a4_ray_tracer_tiles_merge_byte_identical() {
    one_process_equals_merged_tiles("whitted", "png");
}

#[test]
fn hybrid_hair_tiles_merge_byte_identical() {
    one_process_equals_merged_tiles("hybrid", "png");
}

#[test]
fn path_tracer_tiles_merge_byte_identical() {
    // EXR: the float pixels themselves must survive the tile files.
    one_process_equals_merged_tiles("path", "exr");
}

#[test]
fn path_tracer_png_tiles_merge_byte_identical() {
    let s = Scratch::new("tiles-path-png");
    s.write("a.lua", &scene("path", "p.png"));
    run_ok(s.path(), &["--quiet", "a.lua"]);
    std::fs::rename(s.path().join("p.png"), s.path().join("whole.png")).unwrap();
    for i in 1..=3 {
        run_ok(s.path(), &["--quiet", "--tile", &format!("{i}/3"), "a.lua"]);
    }
    run_ok(
        s.path(),
        &["merge", "--quiet", "p.png.tile-1-of-3.grtile", "p.png.tile-2-of-3.grtile", "p.png.tile-3-of-3.grtile"],
    );
    assert!(read(&s.path().join("p.png")) == read(&s.path().join("whole.png")));
}

#[test]
fn frame_number_and_patterns() {
    let s = Scratch::new("frame-number");
    s.write(
        "n.lua",
        "local a, b = gr.frame_range()\n\
         print(('frame %d of %d-%d'):format(gr.frame_number(), a, b))\n",
    );
    let out = run_ok(s.path(), &["--frames", "3-5", "n.lua"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout, "frame 3 of 3-5\nframe 4 of 3-5\nframe 5 of 3-5\n");
    let out = run_ok(s.path(), &["n.lua"]);
    assert_eq!(String::from_utf8_lossy(&out.stdout), "frame 1 of 1-1\n", "no --frames is frame 1 of 1");

    // Without a pattern, several frames would overwrite each other: an error naming the
    // file, the line and a fix; one frame is fine.
    s.write("p.lua", &scene("whitted", "plain.png"));
    let err = run_fail(s.path(), &["--frames", "1-2", "p.lua"]);
    assert!(err.contains("frame 1: p.lua:") && err.contains("'plain.png' has no frame pattern"), "{err}");
    assert!(err.contains("plain-%04d.png"), "{err}");
    assert!(!s.path().join("plain.png").exists());
    run_ok(s.path(), &["--quiet", "--frames", "7", "p.lua"]);
    assert!(s.path().join("plain.png").is_file());
    s.write("q.lua", &scene("whitted", "q-%03d.png"));
    run_ok(s.path(), &["--quiet", "--frames", "9-10", "q.lua"]);
    assert!(s.path().join("q-009.png").is_file() && s.path().join("q-010.png").is_file());
}

#[test]
fn bad_frames_tiles_and_merges_are_clear_errors() {
    let s = Scratch::new("tile-errors");
    s.write("a.lua", &scene("whitted", "a.png"));
    for (args, want) in [
        (vec!["--frames", "5-2", "a.lua"], "runs backwards"),
        (vec!["--frames", "x", "a.lua"], "not a whole number"),
        (vec!["--tile", "0/4", "a.lua"], "numbered 1 to 4"),
        (vec!["--tile", "3", "a.lua"], "is not I/N"),
    ] {
        let out = grsh().current_dir(s.path()).args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(want), "{args:?}: {stderr}");
    }
    // More tiles than rows.
    let err = run_fail(s.path(), &["--tile", "1/38", "a.lua"]);
    assert!(err.contains("a.lua:") && err.contains("at most 37 tiles"), "{err}");
    // An incomplete set of tiles names the missing ones and writes nothing.
    run_ok(s.path(), &["--quiet", "--tile", "1/3", "a.lua"]);
    run_ok(s.path(), &["--quiet", "--tile", "3/3", "a.lua"]);
    let err = run_fail(s.path(), &["merge", "."]);
    assert!(err.contains("tile 2 of 3 is missing"), "{err}");
    assert!(!s.path().join("a.png").exists());
    // A damaged tile is named.
    let t = s.path().join("a.png.tile-1-of-3.grtile");
    let bytes = read(&t);
    std::fs::write(&t, &bytes[..bytes.len() - 5]).unwrap();
    run_ok(s.path(), &["--quiet", "--tile", "2/3", "a.lua"]);
    let err = run_fail(s.path(), &["merge", "."]);
    assert!(err.contains("a.png.tile-1-of-3.grtile") && err.contains("cut short"), "{err}");
    let err = run_fail(s.path(), &["merge", "a.lua"]);
    assert!(err.contains("is not a tile file"), "{err}");
}

#[test]
fn slurm_dry_run_shows_the_array_and_the_dependency() {
    let s = Scratch::new("slurm-dry");
    s.write("anim.lua", &scene("path", "f-%04d.png"));
    std::fs::create_dir_all(s.path().join("out")).unwrap();
    let out = run_ok(
        s.path(),
        &[
            "slurm",
            "anim.lua",
            "--frames",
            "1-240",
            "--tiles",
            "4",
            "--partition",
            "render",
            "--time",
            "1:00:00",
            "--output",
            "out",
            "--dry-run",
            "--renderer",
            "path",
            "-s",
            "16",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("#SBATCH --array=0-959\n"), "240 frames x 4 tiles = 960 tasks:\n{text}");
    assert!(text.contains("--dependency=afterok:<array job id>"), "{text}");
    assert!(text.contains("#SBATCH --partition=render") && text.contains("#SBATCH --time=1:00:00"), "{text}");
    assert!(text.contains("frame=$(( first + id / tiles ))") && text.contains("tile=$(( id % tiles + 1 ))"), "{text}");
    assert!(text.contains("--tile \"$tile/$tiles\"") && text.contains("--samples 16 --renderer path"), "{text}");
    assert!(text.contains(" merge "), "{text}");
    assert!(!s.path().join("out/.grsh").exists(), "--dry-run writes nothing");

    // One tile per frame: whole images, and no merge job.
    let out = run_ok(s.path(), &["slurm", "anim.lua", "--frames", "1-4", "--output", "out", "--dry-run"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("#SBATCH --array=0-3\n") && !text.contains("afterok") && !text.contains("--tile"), "{text}");

    let err = run_fail(s.path(), &["slurm", "anim.lua", "--frames", "1-4", "--output", "missing", "--dry-run"]);
    assert!(err.contains("the output folder missing does not exist"), "{err}");
}
