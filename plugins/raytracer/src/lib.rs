//! The A4 ray tracer: a [`Renderer`] over any [`Accelerator`].
//!
//! It owns primary rays, shadow rays and CS488 A4 Phong shading; it does not know which
//! accelerator traces (Embree in the shell, anything else in a user's binary) and imports
//! no other plugin. Parallel over image tiles with rayon; every tracing thread is prepared
//! by the accelerator (FTZ/DAZ for Embree) before it traces.
//!
//! Shading, exactly as `LUA-API.md` states it:
//! `ambient·kd + Σ lights colour·att(d)·(kd·max(0, N·L) + ks·max(0, R·V)^p)` where `N` is
//! the hit's shading normal turned towards the viewer (faceted meshes shade with face
//! normals on both sides, smooth ones with their interpolated vertex normals), `d` the
//! surface-to-light distance, and a light counts only when the shadow ray — which leaves
//! along the geometric normal — reaches it and every shadow provider lets it through.
//!
//! Parameters: none of its own; the job's [`RenderOptions`] choose samples per pixel (a
//! regular √n × √n grid in each pixel) and whether to trace shadows.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use std::sync::Arc;

use grsh_engine::camera::RayGenerator;
use grsh_engine::glam::{Mat3, Vec3};
use grsh_engine::lighting::hair_colour;
use grsh_engine::pipeline::{strand_lights, StrandLighting};
use grsh_engine::{
    CurveSet, EngineError, Geometry, Hit, Image, LightSample, Material, Plugin, Ray, Registry, RenderContext,
    RenderJob, RenderOutput, RenderStats, Renderer, Result, SceneGeometry, StrandPoint, StrandShader, TraceableScene,
};
use rayon::prelude::*;

/// Registers [`RayTracer`].
#[derive(Debug, Default)]
pub struct RayTracerPlugin;

impl Plugin for RayTracerPlugin {
    fn name(&self) -> &'static str {
        "raytracer"
    }
    fn build(&self, registry: &mut Registry) -> Result<()> {
        registry.register_renderer(RayTracer)?;
        registry.register_strand_shader(SeedHairShader)?;
        registry.register_strand_shader(grsh_engine::pipeline::UnlitShader)
    }
}

/// The seed's hair lighting model as a [`StrandShader`]
/// ([`grsh_engine::lighting::hair_colour`]): the strand's colour, diffuse `sin θ` and
/// specular `cosⁿ(π − φ − θ)` about the tangent. Hair whose script set no material gets
/// a grey highlight (ks 0.3, exponent 30), so it still shines.
#[derive(Debug, Default, Clone, Copy)]
pub struct SeedHairShader;

impl StrandShader for SeedHairShader {
    fn name(&self) -> &str {
        "seed"
    }
    fn summary(&self) -> &str {
        "the seed's hair lighting model (LeBlanc et al. 1991): diffuse sin θ, specular cos^n(π − φ − θ)"
    }
    fn shade(&self, p: &StrandPoint, ambient: Vec3, lights: &mut dyn Iterator<Item = LightSample>) -> Vec3 {
        let (specular, exponent) = match &p.material {
            Some(m) => (m.ks, m.shininess),
            None => (HAIR_SPECULAR, HAIR_EXPONENT),
        };
        hair_colour(p.colour, specular, exponent, ambient, p.tangent, p.to_eye, lights.map(|l| (l.direction, l.colour)))
    }
}

/// The A4 ray tracer.
#[derive(Debug, Default, Clone, Copy)]
pub struct RayTracer;

/// Tiles are square so that neighbouring rays stay coherent for the accelerator.
const TILE: u32 = 32;

/// The background where a ray hits nothing: the engine's sky gradient.
#[inline]
pub fn background(direction: Vec3) -> Vec3 {
    grsh_engine::lighting::sky(direction)
}

/// What lighting a hit on hair needs: each segment's strand and first point, in the
/// numbering accelerators use for curve hits ([`CurveSet::segments`]).
struct HairLookup {
    curves: Arc<CurveSet>,
    segments: Vec<(u32, u32)>,
}

/// Per-instance shading data.
struct InstanceShading {
    /// The script's material, if it set one (hair without one shades with its shader's
    /// own default).
    set_material: Option<Material>,
    material: Material,
    /// Index into [`Shading::hair`] when the instance is a curve set.
    hair: Option<usize>,
    world_from_object: Mat3,
}

/// Per-render constants the shading loop reads.
struct Shading<'a> {
    job: &'a RenderJob<'a>,
    ctx: &'a RenderContext<'a>,
    scene: &'a dyn TraceableScene,
    /// One entry per accelerator instance (same order as the flat scene's instances).
    instances: Vec<InstanceShading>,
    hair: Vec<HairLookup>,
}

/// Hair whose script set no material gets this highlight from the seed's shader, so it
/// still shines.
const HAIR_SPECULAR: Vec3 = Vec3::splat(0.3);
const HAIR_EXPONENT: f32 = 30.0;

impl Shading<'_> {
    /// Colour of the surface hit by `ray`, with shadow rays counted into `shadow_rays`.
    #[inline]
    fn shade(&self, ray: &Ray, hit: &Hit, shadow_rays: &mut u64) -> Vec3 {
        let inst = &self.instances[hit.instance as usize];
        if let Some(h) = inst.hair {
            return self.shade_hair(ray, hit, inst, &self.hair[h], shadow_rays);
        }
        let m = &inst.material;
        let p = ray.origin + ray.direction * hit.t;
        let v = (-ray.direction).normalize();
        // The geometric normal, towards the viewer, places shadow rays; the shading normal
        // (a smooth mesh's interpolated one, else the same) lights the point. The accelerator
        // gives both on one side, so one flip turns both.
        let (mut ng, mut n) = (hit.normal.normalize_or_zero(), hit.shading_normal.normalize_or_zero());
        if n == Vec3::ZERO {
            n = ng;
        }
        if ng.dot(v) < 0.0 {
            (ng, n) = (-ng, -n);
        }
        let mut colour = self.job.ambient * m.kd;
        // Shadow rays start a little off the surface, by an amount relative to the hit
        // point's magnitude: f32 positions have relative precision, so a fixed offset
        // would be too small for thousand-unit scenes and too large for tiny ones.
        let eps = 1e-4 * (1.0 + p.abs().max_element());
        let origin = p + ng * eps;
        for (li, light) in self.job.lights.iter().enumerate() {
            let to_light = light.position.as_vec3() - p;
            let d = to_light.length();
            if d <= eps {
                continue;
            }
            let l = to_light / d;
            if self.job.options.shadows {
                *shadow_rays += 1;
                let shadow = Ray { origin, direction: l };
                if self.scene.occluded(&shadow, 0.0, d - 2.0 * eps) {
                    continue;
                }
            }
            let mut visibility = 1.0;
            for provider in self.ctx.shadow_providers {
                visibility *= provider.visibility(li, p);
            }
            if visibility <= 0.0 {
                continue;
            }
            let n_dot_l = n.dot(l);
            let r = 2.0 * n_dot_l * n - l;
            let spec = r.dot(v).max(0.0).powf(m.shininess);
            let lit = m.kd * n_dot_l.max(0.0) + m.ks * spec;
            colour += light.colour * light.attenuation(d) * visibility * lit;
        }
        colour
    }
}

impl Shading<'_> {
    /// Hair is lit with the hair lighting model (`grsh_engine::lighting::hair_colour`):
    /// the strand's colour, diffuse sin θ and specular cosⁿ(π − φ − θ) about the segment's
    /// tangent; a point in shadow gets the ambient term only.
    fn shade_hair(
        &self,
        ray: &Ray,
        hit: &Hit,
        inst: &InstanceShading,
        hair: &HairLookup,
        shadow_rays: &mut u64,
    ) -> Vec3 {
        let Some(&(strand, first)) = hair.segments.get(hit.part as usize) else { return Vec3::ZERO };
        let (a, _) = hair.curves.points[first as usize];
        let (b, radius) = hair.curves.points[first as usize + 1];
        let tangent = (inst.world_from_object * (b - a)).normalize_or_zero();
        let rgba = hair.curves.strand_colours.get(strand as usize).copied().unwrap_or([1.0; 4]);
        let p = ray.origin + ray.direction * hit.t;
        let point = StrandPoint {
            position: p,
            tangent,
            to_eye: (-ray.direction).normalize(),
            colour: Vec3::new(rgba[0], rgba[1], rgba[2]),
            material: inst.set_material,
        };
        let scale = inst.world_from_object.determinant().abs().cbrt();
        let shadows = self.job.options.shadows;
        let lighting = StrandLighting {
            lights: self.job.lights,
            shadows_on: shadows,
            occluders: shadows.then_some(self.scene),
            providers: self.ctx.shadow_providers,
            min_transmittance: self.ctx.strand_shader.min_transmittance(),
        };
        let mut lights = strand_lights(lighting, p, radius * scale, shadow_rays);
        self.ctx.strand_shader.shade(&point, self.job.ambient, &mut lights)
    }
}

impl Renderer for RayTracer {
    fn name(&self) -> &str {
        "raytracer"
    }
    fn summary(&self) -> &str {
        "the CS488 A4 Whitted ray tracer: Phong surfaces, shadow rays, a regular grid of samples per pixel, hair lit by the strand shader"
    }

    fn renders_windows(&self) -> bool {
        true
    }

    fn render(&self, job: &RenderJob<'_>, ctx: &RenderContext<'_>) -> Result<RenderOutput> {
        job.camera.validate().map_err(EngineError::InvalidScene)?;
        let mut image = Image::try_new(job.width, job.height)?;

        let build_start = Instant::now();
        let geometry = SceneGeometry::from_flat(job.scene)?;
        // A frame that built the scene already (for its hair's shadow rays) shares it.
        let built;
        let scene: &dyn TraceableScene = match ctx.prebuilt {
            Some(s) => s,
            None => {
                built = ctx.accelerator.build(&geometry)?;
                built.as_ref()
            }
        };
        let build_seconds = build_start.elapsed().as_secs_f64();

        let mut hair = Vec::new();
        let mut hair_of_prototype = vec![None; geometry.prototypes.len()];
        for (i, g) in geometry.prototypes.iter().enumerate() {
            if let Geometry::Curves(c) = g {
                hair_of_prototype[i] = Some(hair.len());
                hair.push(HairLookup { curves: c.clone(), segments: c.segments().collect() });
            }
        }
        let instances = job
            .scene
            .instances
            .iter()
            .map(|i| InstanceShading {
                set_material: i.material,
                material: i.surface_material(),
                hair: hair_of_prototype[i.prototype],
                world_from_object: Mat3::from_mat4(i.world_from_object.as_mat4()),
            })
            .collect();
        let shading = Shading { job, ctx, scene, instances, hair };

        let trace_start = Instant::now();
        ctx.accelerator.prepare_thread();
        rayon::broadcast(|_| ctx.accelerator.prepare_thread());

        let rays = job.camera.rays(job.width, job.height);
        let n = (job.options.samples_per_pixel.max(1) as f64).sqrt().floor() as u32;
        let tiles_x = job.width.div_ceil(TILE);
        let tiles_y = job.height.div_ceil(TILE);
        // A window (a tile of a larger render) keeps the 32 x 32 tiles it meets, drawn
        // whole: each tile's rays then go to the accelerator in the same batches as in
        // the whole image, so packet tracing gives every pixel the same value.
        let tiles: Vec<(u32, u32)> = (0..tiles_y)
            .flat_map(|ty| (0..tiles_x).map(move |tx| (tx, ty)))
            .filter(|&(tx, ty)| job.window.is_none_or(|w| w.meets(tx * TILE, ty * TILE, TILE, TILE)))
            .collect();
        ctx.progress.start("ray tracing", tiles.len() as u64);
        let cancelled = AtomicBool::new(false);

        let results: Vec<TileResult> = tiles
            .par_iter()
            .map(|&(tx, ty)| {
                if cancelled.load(Ordering::Relaxed) || ctx.progress.cancelled() {
                    cancelled.store(true, Ordering::Relaxed);
                    return TileResult::default();
                }
                let r = render_tile(&shading, &rays, tx * TILE, ty * TILE, n);
                ctx.progress.advance(1);
                r
            })
            .collect();
        ctx.progress.finish();
        if cancelled.load(Ordering::Relaxed) {
            return Err(EngineError::Cancelled);
        }

        let mut stats = RenderStats { build_seconds, threads: rayon::current_num_threads(), ..Default::default() };
        for r in results {
            stats.primary_rays += r.primary_rays;
            stats.shadow_rays += r.shadow_rays;
            for (i, (c, d)) in r.pixels.into_iter().enumerate() {
                let x = r.x0 + i as u32 % r.w;
                let y = r.y0 + i as u32 / r.w;
                let idx = image.index(x, y);
                image.colour[idx] = c;
                image.depth[idx] = d;
            }
        }
        stats.trace_seconds = trace_start.elapsed().as_secs_f64();
        Ok(RenderOutput { image, stats })
    }
}

#[derive(Default)]
struct TileResult {
    x0: u32,
    y0: u32,
    w: u32,
    pixels: Vec<(Vec3, f32)>,
    primary_rays: u64,
    shadow_rays: u64,
}

/// Rays traced together in one `intersect_many`: enough to keep the accelerator's packets
/// full, and a bounded amount of memory however many samples a pixel takes (a tile of
/// 32 x 32 pixels at a million samples each would otherwise need 24 GB of rays at once).
const RAY_BATCH: usize = 1 << 16;

fn render_tile(s: &Shading<'_>, gen: &RayGenerator, x0: u32, y0: u32, n: u32) -> TileResult {
    let w = TILE.min(s.job.width - x0);
    let h = TILE.min(s.job.height - y0);
    let per_pixel = u64::from(n) * u64::from(n);
    let total = u64::from(w * h) * per_pixel;
    let mut sums = vec![Vec3::ZERO; (w * h) as usize];
    let mut depths = vec![f32::INFINITY; (w * h) as usize];
    let mut shadow_rays = 0;
    let mut rays = Vec::with_capacity(RAY_BATCH.min(total as usize));
    let mut hits = Vec::with_capacity(rays.capacity());
    // Samples in order, pixel by pixel and each pixel's grid row by row, as one long
    // sequence cut into batches: every pixel adds its samples in the same order as
    // when a tile was traced in one go, so images stay bit for bit the same.
    let mut first = 0u64;
    while first < total {
        let last = (first + RAY_BATCH as u64).min(total);
        rays.clear();
        for k in first..last {
            let (p, j) = ((k / per_pixel) as u32, (k % per_pixel) as u32);
            let (x, y) = (x0 + p % w, y0 + p / w);
            let (sx, sy) = (j % n, j / n);
            let fx = x as f32 + (sx as f32 + 0.5) / n as f32;
            let fy = y as f32 + (sy as f32 + 0.5) / n as f32;
            rays.push(Ray { origin: gen.origin, direction: gen.direction(fx, fy) });
        }
        hits.clear();
        hits.resize(rays.len(), None);
        s.scene.intersect_many(&rays, 0.0, f32::INFINITY, &mut hits);
        for (k, (ray, hit)) in (first..last).zip(rays.iter().zip(&hits)) {
            let p = (k / per_pixel) as usize;
            match hit {
                Some(hit) => {
                    sums[p] += s.shade(ray, hit, &mut shadow_rays);
                    depths[p] = depths[p].min(hit.t * ray.direction.length());
                }
                None => sums[p] += background(ray.direction),
            }
        }
        first = last;
    }
    let inv = 1.0 / per_pixel as f32;
    let pixels = sums.into_iter().zip(depths).map(|(sum, depth)| (sum * inv, depth)).collect();
    TileResult { x0, y0, w, pixels, primary_rays: total, shadow_rays }
}
