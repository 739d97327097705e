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
    if let Ok(keep) = std::env::var("GRSH_KEEP_PBR_RENDERS") {
        std::fs::write(Path::new(&keep).join(format!("{name}-{hair_frame}.lua")), &script).unwrap();
    }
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

/// The A4 ray tracer with the reference's environment where rays leave the scene instead
/// of its sky gradient (Mitsuba's constant environment, black without one).
struct EnvironmentBackground(grsh_engine::glam::Vec3);

impl grsh_engine::Renderer for EnvironmentBackground {
    fn name(&self) -> &str {
        "raytracer-environment"
    }
    fn render(
        &self,
        job: &grsh_engine::RenderJob<'_>,
        ctx: &grsh_engine::RenderContext<'_>,
    ) -> grsh_engine::Result<grsh_engine::RenderOutput> {
        // One sample per pixel for the surfaces: at more, the A4 sky of the samples that miss
        // the sphere would mix into its edge pixels (a bright rim) before the environment
        // replaces the pixels that miss it altogether. The hair compositor still gets the
        // frame's samples.
        let job = grsh_engine::RenderJob {
            options: grsh_engine::RenderOptions { samples_per_pixel: 1, ..job.options },
            ..*job
        };
        let mut out = grsh_engine::Renderer::render(&grsh_raytracer::RayTracer, &job, ctx)?;
        for (c, d) in out.image.colour.iter_mut().zip(&out.image.depth) {
            if d.is_infinite() {
                *c = self.0;
            }
        }
        Ok(out)
    }
}

/// The interactive pipeline (`hybrid`'s stages: ray-traced surfaces, the hair's shadow
/// maps, hair composited by the GL pass) on a reference scene with strand shader
/// `shader`, and its metrics against Mitsuba. So that both hair models are compared
/// over the same, correct surroundings, the sphere's albedo becomes the A4 renderer's
/// `kd` divided by π (A4 shading has no 1/π: its `kd` is a Lambertian albedo over π) and
/// the background is the reference's environment, not the A4 sky.
fn interactive_metrics(name: &str, shader: &str) -> reference::Metrics {
    let dir = hair_pbr().join(name);
    let mut sc = reference::load(&dir).unwrap();
    for inst in &mut sc.scene.instances {
        if let Some(m) = &mut inst.material {
            if m.hair.is_none() {
                m.kd /= std::f32::consts::PI;
            }
        }
    }
    let mut registry = grsh::default_registry().unwrap();
    registry.register_renderer(EnvironmentBackground(sc.ambient)).unwrap();
    let hybrid = registry.preset("hybrid").unwrap();
    let stage = |s: &Option<String>| ParamValue::Text(s.clone().unwrap());
    // 16 samples per pixel, as a final render asks for them (`--samples 16`): gl-hair
    // draws the strands 4 × 4 times finer and averages, so that two fibres side by side in a pixel each cover their own part of
    // it (coverage blending at one sample counts them as overlapping: swatch 0.283 against
    // 0.236 with 16). Mitsuba's references have 1024.
    let settings = grsh_engine::FrameSettings::new()
        .with("samples", ParamValue::Count(16))
        .with("renderer", ParamValue::Text("raytracer-environment".into()))
        .with("shadows", stage(&hybrid.shadows))
        .with("compositor", stage(&hybrid.compositor))
        .with("strand_shader", ParamValue::Text(shader.into()));
    let settings = extra_settings(settings);
    let plan = FramePlan::resolve(&registry, &settings).unwrap();
    let req = FrameRequest {
        scene: &sc.scene,
        camera: sc.camera,
        width: sc.width,
        height: sc.height,
        ambient: sc.ambient,
        lights: &sc.lights,
        window: None,
    };
    let ours = render_frame(&plan, &req, &grsh_engine::progress::NoProgress).unwrap().image;
    if let Ok(keep) = std::env::var("GRSH_KEEP_PBR_RENDERS") {
        let path = Path::new(&keep).join(format!("{name}-{shader}.png"));
        let options = grsh_engine::image::WriteOptions { transfer: grsh_engine::Transfer::Srgb, ..Default::default() };
        ours.write(&path, &options).unwrap();
        ours.write(&path.with_extension("exr"), &grsh_engine::image::WriteOptions::default()).unwrap();
    }
    let theirs = Image::read(&dir.join("reference.exr")).unwrap();
    if let Ok(keep) = std::env::var("GRSH_KEEP_PBR_RENDERS") {
        let options = grsh_engine::image::WriteOptions { transfer: grsh_engine::Transfer::Srgb, ..Default::default() };
        theirs.write(&Path::new(&keep).join(format!("{name}-mitsuba.png")), &options).unwrap();
        // The mean of each eighth of the rows, ours then Mitsuba's: where the two part.
        let band = |img: &Image, b: u32| -> [f64; 3] {
            let mut m = [0.0f64; 3];
            let rows = img.height / 8;
            for y in b * rows..(b + 1) * rows {
                for x in 0..img.width {
                    let c = img.colour[img.index(x, y)];
                    for (k, v) in m.iter_mut().enumerate() {
                        *v += f64::from(c[k]) / f64::from(rows * img.width);
                    }
                }
            }
            m
        };
        for b in 0..8 {
            eprintln!("{name}-{shader} rows {b}/8: ours {:.5?} mitsuba {:.5?}", band(&ours, b), band(&theirs, b));
        }
    }
    let m = reference::compare(&ours, &theirs).unwrap();
    eprintln!("{name}-{shader}: rel_mae {:.4}, rel_bias {:.3?}", m.rel_mae[3], m.rel_bias);
    m
}

/// `GRSH_PBR_SET=name=value,...` adds frame settings to the interactive renders, for
/// trying the shadow provider's options against the references without editing this file
/// (`resolution=1024c` is a count, `filter=1` a number, anything else text; for example
/// `GRSH_PBR_SET=resolution=1024c,depth_bias=0.0005`). Unset, nothing changes.
fn extra_settings(mut settings: grsh_engine::FrameSettings) -> grsh_engine::FrameSettings {
    let list = std::env::var("GRSH_PBR_SET").unwrap_or_default();
    for item in list.split(',').filter(|s| !s.is_empty()) {
        let (name, value) = item.split_once('=').unwrap_or_else(|| panic!("GRSH_PBR_SET: {item:?} is not name=value"));
        let value = match (value.strip_suffix('c').map(str::parse::<u64>), value.parse::<f64>()) {
            (Some(Ok(n)), _) => ParamValue::Count(n),
            (_, Ok(x)) => ParamValue::Number(x),
            _ => ParamValue::Text(value.into()),
        };
        settings = settings.with(name, value);
    }
    settings
}

/// Both models' `rel_mae` on `name`, printed; the fibre model must be at least twice as
/// close to Mitsuba as the seed's and within `bound`; the fibre model's metrics are returned.
fn fibre_is_closer_than_seed(name: &str, bound: f64) -> reference::Metrics {
    let seed = interactive_metrics(name, "seed").rel_mae[3];
    let metrics = interactive_metrics(name, "fibre");
    let fibre = metrics.rel_mae[3];
    eprintln!("{name}, interactive pipeline against Mitsuba: rel_mae seed {seed:.4}, fibre {fibre:.4}");
    assert!(fibre * 2.0 <= seed, "{name}: fibre {fibre} is not 2x closer than seed {seed}");
    assert!(fibre < bound, "{name}: fibre rel_mae {fibre}, bound {bound}");
    metrics
}

/// The bound, 0.25 (measured 0.052, 0.060 at one sample; seed 4.7).
#[test]
#[cfg_attr(
    not(has_hair_pbr),
    ignore = "../shared/reference/hair-pbr is absent: the reference renders ship with the project's CI, not with clones"
)]
fn interactive_ball_is_within_a_quarter_of_mitsuba_and_closer_with_fibre_than_seed() {
    fibre_is_closer_than_seed("ball", 0.25);
}

/// The bound, 0.25, and the colour (measured 0.236; seed 35). The history:
/// 0.81 before the longitudinal lobes were Gaussians in θ_i + θ_o, the TRT lobe had its
/// azimuthal width and the hair framebuffer was sRGB; 0.379 before each pixel saw its own
/// part of a fibre's width (`seen_part` in gl-hair); 0.314 before d'Eon's lobes replaced
/// the Gaussians (40 % too dark at the tips' oblique light, `plugins/path/tests/
/// fibre_fit.rs`); 0.296 with the forward-scattered light of [F7]–[F8] (engine/src/
/// fibre.rs), which brought the lock's red from 15 % under Mitsuba's to 7 %. Then three
/// changes: a deep opacity frustum fitted to the hair (about four times the texels of a
/// cube face on the lock), a strand's own coverage left out of its lookup (so finer maps
/// do not darken it) with `depth_bias` 0.0015, and the strands supersampled at these 16
/// samples: 0.236.
#[test]
#[cfg_attr(
    not(has_hair_pbr),
    ignore = "../shared/reference/hair-pbr is absent: the reference renders ship with the project's CI, not with clones"
)]
fn interactive_swatch_is_within_a_quarter_of_mitsuba_and_closer_with_fibre_than_seed() {
    let m = fibre_is_closer_than_seed("swatch", 0.25);
    // The colour: 0.079, 0.014, 0.045 in R, G, B (0.148, 0.024, 0.056 before the
    // forward-scattered light), 0.023 pooled.
    assert!(m.rel_bias[..3].iter().all(|&b| b < 0.1), "swatch: rel_bias {:?}", m.rel_bias);
    assert!(m.rel_bias[3] < 0.03, "swatch: rel_bias {:?}", m.rel_bias);
}
