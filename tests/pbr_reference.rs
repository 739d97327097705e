//! The physically based renderer against Mitsuba 3: each scene of
//! `../shared/reference/hair-pbr` is written as a Lua script (gr.curves, gr.hair_material,
//! the diffuse sphere, the point light, the camera, the environment as `ambient`),
//! rendered by `grsh` with the `path` renderer to EXR at 64 samples per pixel, and
//! compared with Mitsuba's 1024-spp `reference.exr` by the README's metric: `rel_mae`
//! within the 64-spp noise floor the README states (Mitsuba against itself) plus a
//! small margin, and each channel's mean within 2 %.
//!
//! Determinism is checked in-process: the same seed gives bit-identical pixels on one
//! thread and on two.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use grsh::reference;
use grsh_engine::pipeline::{render_frame, FrameRequest};
use grsh_engine::{FramePlan, Image, ParamValue};

fn hair_pbr() -> PathBuf {
    project().join("../shared/reference/hair-pbr")
}

/// The 64-spp noise floor of a scene (Mitsuba at 64 spp against its 1024-spp reference).
fn floor_64(dir: &Path) -> f64 {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    m["64spp_vs_reference"]["all"]["rel_mae"].as_f64().unwrap()
}

/// `bias` is the most a channel's mean may be off, relative; `hair_frame` is the path
/// renderer's option of that name.
fn check_scene(name: &str, hair_frame: &str, margin: f64, bias: f64) {
    let dir = hair_pbr().join(name);
    let scratch = Scratch::new(&format!("pbr-{name}-{hair_frame}"));
    let script =
        reference::lua_script(&dir.join("scene.json"), &scratch.path().join("out.exr"), 64, 1, hair_frame).unwrap();
    scratch.write("scene.lua", &script);
    run_ok(scratch.path(), &["--quiet", "scene.lua"]);
    let ours = Image::read(&scratch.path().join("out.exr")).unwrap();
    let theirs = Image::read(&dir.join("reference.exr")).unwrap();
    let m = reference::compare(&ours, &theirs).unwrap();
    let floor = floor_64(&dir);
    eprintln!(
        "{name}, hair_frame {hair_frame}: rel_mae {:.4} (64-spp floor {floor:.4}), rel_bias {:?}",
        m.rel_mae[3], m.rel_bias
    );
    assert!(
        m.rel_mae[3] <= floor * (1.0 + margin) + 0.002,
        "{name}: rel_mae {} against a floor of {floor}",
        m.rel_mae[3]
    );
    for c in 0..3 {
        assert!(m.rel_bias[c] < bias, "{name}: channel {c}'s mean is {:.2} % off", m.rel_bias[c] * 100.0);
    }
}

#[test]
#[cfg_attr(
    not(has_hair_pbr),
    ignore = "../shared/reference/hair-pbr is absent: the reference renders ship with the project's CI, not with clones"
)]
fn ball_matches_mitsuba() {
    check_scene("ball", "mitsuba", 0.1, 0.02);
    check_scene("ball", "fibre", 0.1, 0.02);
}

#[test]
#[cfg_attr(
    not(has_hair_pbr),
    ignore = "../shared/reference/hair-pbr is absent: the reference renders ship with the project's CI, not with clones"
)]
fn swatch_matches_mitsuba() {
    // With Mitsuba's frame the means agree within 0.2 % (Mitsuba against itself at 64 spp:
    // 0.1 %). grsh's own frame keeps the cuticle tilt the same way round on both sides of
    // a fibre, where Mitsuba 3.9 flips it on the side facing -z; light that crosses the
    // lock then comes out 2.5 % less red (measured; blue and green within 0.6 %), so that
    // frame is held to 3 %.
    check_scene("swatch", "mitsuba", 0.1, 0.02);
    check_scene("swatch", "fibre", 0.1, 0.03);
}

/// The reference scene at 64², 4 spp, with `seed`, on the current rayon pool.
fn render_64(sc: &reference::ReferenceScene, seed: f64) -> Image {
    let registry = grsh::default_registry().unwrap();
    let settings = sc.settings.clone().with("samples", ParamValue::Number(4.0)).with("seed", ParamValue::Number(seed));
    let plan = FramePlan::resolve(&registry, &settings).unwrap();
    let req = FrameRequest {
        scene: &sc.scene,
        camera: sc.camera,
        width: 64,
        height: 64,
        ambient: sc.ambient,
        lights: &sc.lights,
        window: None,
    };
    render_frame(&plan, &req, &grsh_engine::progress::NoProgress).unwrap().image
}

fn render_with_threads(threads: usize, sc: &reference::ReferenceScene) -> Image {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| render_64(sc, 7.0))
}

#[test]
#[cfg_attr(
    not(has_hair_pbr),
    ignore = "../shared/reference/hair-pbr is absent: the reference renders ship with the project's CI, not with clones"
)]
fn same_seed_same_pixels_on_any_number_of_threads() {
    let sc = reference::load(&hair_pbr().join("ball")).unwrap();
    let a = render_with_threads(1, &sc);
    let b = render_with_threads(2, &sc);
    assert!(a
        .colour
        .iter()
        .zip(&b.colour)
        .all(|(p, q)| p.to_array().map(f32::to_bits) == q.to_array().map(f32::to_bits)));
    assert!(a.colour.iter().any(|c| c.max_element() > 0.0));
    // Another seed gives another picture.
    let c = render_64(&sc, 8.0);
    assert!(a.colour != c.colour);
}
