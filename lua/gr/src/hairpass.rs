//! `gr.render` of a scene with hair, the way the seed drew it: the ray tracer draws the
//! other geometry to colour and depth (with the hair's shadows from a shadow cube), the
//! hair's joints are lit with the hair lighting model, and a strand compositor (the GL
//! plugin's pixel-blending pass) draws the strands, sorted by depth, over that image.
//!
//! Everything here goes through engine traits found in the registry; where no strand
//! compositor is registered, `gr.render` ray-traces the hair as curves instead.

use std::sync::Arc;
use std::time::Instant;

use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::lighting::hair_colour;
use grsh_engine::scene::{FlatInstance, DEFAULT_MATERIAL};
use grsh_engine::{
    Accelerator, CompositeJob, CurveSet, FlatScene, Geometry, Image, LitStrands, PointLight, Ray, Registry,
    RenderContext, RenderJob, RenderStats, Renderer, Result, SceneGeometry, ShadowProvider, StrandCompositor,
    TraceableScene,
};
use rayon::prelude::*;

/// How much of the seed's full hair rendering to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HairQuality {
    /// Lighting, shadows (shadow cube and shadow rays) and every strand.
    #[default]
    Full,
    /// The seed's interactive level: no lighting or shadows, every fourth strand.
    Quick,
}

/// Hair instances of a flattened scene, with their curves.
pub struct HairParts {
    pub hair: Vec<(Arc<CurveSet>, FlatInstance)>,
    pub surfaces: FlatScene,
}

/// Splits a flattened scene into its curve instances (hair) and everything else.
pub fn split(flat: &FlatScene) -> Result<HairParts> {
    let mut hair = Vec::new();
    let mut surfaces = FlatScene::default();
    let mut remap = vec![None; flat.prototypes.len()];
    for inst in &flat.instances {
        let proto = &flat.prototypes[inst.prototype];
        match proto.geometry()? {
            Geometry::Curves(c) => hair.push((c, inst.clone())),
            _ => {
                let idx = *remap[inst.prototype].get_or_insert_with(|| {
                    surfaces.prototypes.push(proto.clone());
                    surfaces.prototypes.len() - 1
                });
                surfaces.instances.push(FlatInstance { prototype: idx, ..inst.clone() });
            }
        }
    }
    Ok(HairParts { hair, surfaces })
}

/// What the composited render cost, stage by stage.
pub struct HairFrame {
    pub image: Image,
    pub stats: RenderStats,
    pub stages: Vec<(&'static str, f64)>,
}

pub struct Tools<'a> {
    pub registry: &'a Registry,
    pub renderer: &'a dyn Renderer,
    pub accelerator: &'a dyn Accelerator,
    pub compositor: &'a dyn StrandCompositor,
    pub progress: &'a dyn grsh_engine::Progress,
    pub quality: HairQuality,
    pub shadow_resolution: u32,
}

/// Renders `job` (whose scene is `parts.surfaces`) with the hair composited over it.
pub fn render_with_hair(job: &RenderJob<'_>, parts: &HairParts, t: &Tools<'_>) -> Result<HairFrame> {
    let mut stages = Vec::new();
    let full = t.quality == HairQuality::Full;

    // 1. The hair's shadow cube, for its shadows on surfaces and on itself.
    let mut shadows: Vec<Arc<dyn ShadowProvider>> = Vec::new();
    if full && job.options.shadows {
        if let Some(factory) = t.registry.shadow_provider_factory() {
            let start = Instant::now();
            let occluders: Vec<(Arc<CurveSet>, Mat4)> =
                parts.hair.iter().map(|(c, i)| (c.clone(), i.world_from_object.as_mat4())).collect();
            shadows.push(factory.build(job.lights, &occluders, t.shadow_resolution)?);
            stages.push(("shadow cube", start.elapsed().as_secs_f64()));
        }
    }

    // 2. The other geometry, ray traced to colour and depth.
    let start = Instant::now();
    let ctx = RenderContext { accelerator: t.accelerator, shadow_providers: &shadows, progress: t.progress };
    let traced = t.renderer.render(job, &ctx)?;
    stages.push(("ray tracing", start.elapsed().as_secs_f64()));

    // 3. Light every joint.
    let start = Instant::now();
    let occluder_scene = if full && job.options.shadows {
        Some(t.accelerator.build(&SceneGeometry::from_flat(&parts.surfaces)?)?)
    } else {
        None
    };
    let strands = light_strands(job, parts, full, occluder_scene.as_deref(), &shadows, t.accelerator);
    stages.push(("hair lighting", start.elapsed().as_secs_f64()));

    // 4. The seed's pixel blending, over the ray-traced image.
    let blend = parts.hair.iter().any(|(c, _)| c.strand_colours.iter().any(|rgba| rgba[3] < 1.0));
    let out = t.compositor.composite(&CompositeJob {
        camera: job.camera,
        strands: &strands,
        background: &traced.image,
        blend,
    })?;
    stages.extend(out.timings.iter().map(|&(name, s)| (name, s)));
    Ok(HairFrame { image: out.image, stats: traced.stats, stages })
}

/// World-space strands with a lit colour at every point.
fn light_strands(
    job: &RenderJob<'_>,
    parts: &HairParts,
    full: bool,
    occluders: Option<&dyn TraceableScene>,
    shadows: &[Arc<dyn ShadowProvider>],
    accelerator: &dyn Accelerator,
) -> LitStrands {
    let eye = job.camera.eye.as_vec3();
    let step = if full { 1 } else { 4 };
    let mut out = LitStrands::default();
    for (curves, inst) in &parts.hair {
        let m = inst.world_from_object.as_mat4();
        let (specular, exponent) = if inst.material == DEFAULT_MATERIAL {
            (Vec3::splat(0.3), 30.0)
        } else {
            (inst.material.ks, inst.material.shininess)
        };
        let lit: Vec<(Vec<Vec3>, Vec<[f32; 4]>)> = (0..curves.strand_count())
            .into_par_iter()
            .step_by(step)
            .map_init(
                || accelerator.prepare_thread(),
                |_, s| {
                    let rgba = curves.strand_colours.get(s).copied().unwrap_or([1.0; 4]);
                    let base = Vec3::new(rgba[0], rgba[1], rgba[2]);
                    let pts: Vec<Vec3> = curves.strand(s).iter().map(|&(p, _)| m.transform_point3(p)).collect();
                    let colours = (0..pts.len())
                        .map(|j| {
                            if !full {
                                return [rgba[0], rgba[1], rgba[2], rgba[3]];
                            }
                            let p = pts[j];
                            let tangent = if j + 1 < pts.len() { pts[j + 1] - pts[j] } else { pts[j] - pts[j - 1] };
                            let tangent = tangent.normalize_or_zero();
                            let to_eye = (eye - p).normalize_or_zero();
                            let c = hair_colour(
                                base,
                                specular,
                                exponent,
                                job.ambient,
                                tangent,
                                to_eye,
                                visible_lights(job.lights, p, occluders, shadows, job.options.shadows),
                            );
                            [c.x, c.y, c.z, rgba[3]]
                        })
                        .collect();
                    (pts, colours)
                },
            )
            .collect();
        for (pts, colours) in lit {
            out.strand_starts.push(out.points.len() as u32);
            out.points.extend(pts);
            out.colours.extend(colours);
        }
    }
    out
}

/// The lights that reach `p` (direction, attenuated colour): a joint in the shadow of
/// hair (the shadow cube) or of a surface (a shadow ray) gets nothing from that light.
fn visible_lights<'a>(
    lights: &'a [PointLight],
    p: Vec3,
    occluders: Option<&'a dyn TraceableScene>,
    shadows: &'a [Arc<dyn ShadowProvider>],
    shadows_on: bool,
) -> impl Iterator<Item = (Vec3, Vec3)> + 'a {
    lights.iter().enumerate().filter_map(move |(li, light)| {
        let to_light = light.position.as_vec3() - p;
        let d = to_light.length();
        if d <= 0.0 {
            return None;
        }
        let l = to_light / d;
        if shadows_on {
            let v: f32 = shadows.iter().map(|s| s.visibility(li, p)).product();
            if v <= 0.0 {
                return None;
            }
            if let Some(scene) = occluders {
                let eps = 1e-4 * (1.0 + p.abs().max_element());
                if scene.occluded(&Ray { origin: p + l * eps, direction: l }, 0.0, d - 2.0 * eps) {
                    return None;
                }
            }
            return Some((l, light.colour * light.attenuation(d) * v));
        }
        Some((l, light.colour * light.attenuation(d)))
    })
}
