//! The seam between strand shaders and compositors: a shader with a GPU model that the
//! compositor runs is never called per joint; the compositor gets positions, radii,
//! absorption and each light's visibility instead. Otherwise every joint is shaded on the
//! CPU as before.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use grsh_engine::glam::{DMat4, DVec3, Vec3};
use grsh_engine::pipeline::{render_frame, FrameRequest};
use grsh_engine::progress::NoProgress;
use grsh_engine::scene::FlatInstance;
use grsh_engine::{
    Camera, CompositeJob, CompositeOutput, CurveSet, FlatScene, FramePlan, FrameSettings, Geometry, HairMaterial,
    Image, LightSample, LitStrands, Material, NodeId, ParamValue, PixelMeaning, PointLight, Primitive, Registry,
    RenderContext, RenderJob, RenderOutput, RenderStats, Renderer, Result, StrandCompositor, StrandPoint, StrandShader,
    Transfer,
};

/// An accelerator over nothing: no ray hits.
struct Nothing;
struct Empty;
impl grsh_engine::TraceableScene for Empty {
    fn intersect(&self, _: &grsh_engine::Ray, _: f32, _: f32) -> Option<grsh_engine::Hit> {
        None
    }
    fn occluded(&self, _: &grsh_engine::Ray, _: f32, _: f32) -> bool {
        false
    }
    fn bounds(&self) -> grsh_engine::Aabb {
        grsh_engine::Aabb::EMPTY
    }
}
impl grsh_engine::Accelerator for Nothing {
    fn name(&self) -> &str {
        "nothing"
    }
    fn build(&self, _: &grsh_engine::SceneGeometry) -> Result<Box<dyn grsh_engine::TraceableScene>> {
        Ok(Box::new(Empty))
    }
}

struct Blank;
impl Renderer for Blank {
    fn name(&self) -> &str {
        "blank"
    }
    fn render(&self, job: &RenderJob<'_>, _: &RenderContext<'_>) -> Result<RenderOutput> {
        Ok(RenderOutput { image: Image::try_new(job.width, job.height)?, stats: RenderStats::default() })
    }
}

/// Counts its `shade` calls; says it has a GPU model `mock`.
struct Counting {
    calls: Arc<AtomicUsize>,
}
impl StrandShader for Counting {
    fn name(&self) -> &str {
        "counting"
    }
    fn gpu_model(&self) -> Option<&str> {
        Some("mock")
    }
    fn pixel_meaning(&self) -> PixelMeaning {
        PixelMeaning::Radiance
    }
    fn shade(&self, p: &StrandPoint, _: Vec3, _: &mut dyn Iterator<Item = LightSample>) -> Vec3 {
        self.calls.fetch_add(1, Ordering::Relaxed);
        p.colour
    }
}

/// Keeps the strands it was given; runs `mock` when `gpu` says so.
struct Keeping {
    gpu: bool,
    seen: Arc<Mutex<Option<LitStrands>>>,
}
impl StrandCompositor for Keeping {
    fn name(&self) -> &str {
        if self.gpu {
            "keeping-gpu"
        } else {
            "keeping"
        }
    }
    fn gpu_models(&self) -> &[&str] {
        if self.gpu {
            &["mock"]
        } else {
            &[]
        }
    }
    fn composite(&self, job: &CompositeJob<'_>) -> Result<CompositeOutput> {
        *self.seen.lock().unwrap() = Some(job.strands.clone());
        Ok(CompositeOutput { image: job.background.clone(), timings: Vec::new(), segments: 0 })
    }
}

struct Strands(Arc<CurveSet>);
impl Primitive for Strands {
    fn type_name(&self) -> &str {
        "curves"
    }
    fn geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Curves(self.0.clone()))
    }
}

/// Two strands of three points, radius tapering 0.02 → 0.01, the instance scaled by 2.
fn scene() -> FlatScene {
    let mut c = CurveSet::default();
    for s in 0..2 {
        c.strand_starts.push(c.points.len() as u32);
        for k in 0..3 {
            c.points.push((Vec3::new(s as f32, k as f32, 0.0), 0.02 - 0.005 * k as f32));
        }
        c.strand_colours.push([0.5, 0.3, 0.2, 1.0]);
    }
    let hair = HairMaterial {
        pigment: grsh_engine::Pigment::Melanin { eumelanin: 1.3, pheomelanin: 0.2 },
        ..HairMaterial::default()
    };
    FlatScene {
        prototypes: vec![Arc::new(Strands(Arc::new(c)))],
        instances: vec![FlatInstance {
            prototype: 0,
            world_from_object: DMat4::from_scale(DVec3::splat(2.0)),
            material: Some(Material { hair: Some(hair), ..Material::phong(Vec3::ONE, Vec3::ZERO, 0.0) }),
            node: NodeId(0),
        }],
    }
}

fn run(gpu: bool, lights: usize) -> (usize, LitStrands, Transfer) {
    let calls = Arc::new(AtomicUsize::new(0));
    let seen = Arc::new(Mutex::new(None));
    let mut r = Registry::new();
    r.register_accelerator(Nothing).unwrap();
    r.register_renderer(Blank).unwrap();
    r.register_strand_shader(Counting { calls: calls.clone() }).unwrap();
    r.register_strand_compositor(Keeping { gpu, seen: seen.clone() }).unwrap();
    let settings = FrameSettings::new()
        .with("renderer", ParamValue::Text("blank".into()))
        .with("strand_shader", ParamValue::Text("counting".into()))
        .with("compositor", ParamValue::Text(if gpu { "keeping-gpu" } else { "keeping" }.into()));
    let plan = FramePlan::resolve(&r, &settings).unwrap();
    let lights: Vec<PointLight> = (0..lights)
        .map(|k| PointLight { position: DVec3::new(k as f64, 5.0, 5.0), colour: Vec3::ONE, falloff: [1.0, 0.0, 0.0] })
        .collect();
    let flat = scene();
    let camera = Camera { eye: DVec3::new(0.0, 2.0, 10.0), view: DVec3::NEG_Z, up: DVec3::Y, fov_y_degrees: 40.0 };
    let req = FrameRequest {
        scene: &flat,
        camera,
        width: 16,
        height: 16,
        ambient: Vec3::ZERO,
        lights: &lights,
        window: None,
    };
    let out = render_frame(&plan, &req, &NoProgress).unwrap();
    let strands = seen.lock().unwrap().take().unwrap();
    (calls.load(Ordering::Relaxed), strands, out.output.transfer)
}

#[test]
fn a_gpu_model_the_compositor_runs_is_not_shaded_per_joint() {
    let (calls, strands, transfer) = run(true, 2);
    assert_eq!(calls, 0, "shade was called per joint");
    let g = strands.gpu.as_ref().expect("GPU shading inputs");
    assert_eq!(g.model, "mock");
    assert_eq!(g.lights.len(), 2);
    assert_eq!(strands.points.len(), 6);
    assert_eq!(g.transmittance.len(), 6);
    // Nothing is in the way: every light arrives whole.
    assert!(g.transmittance.iter().all(|t| t[0] == 255 && t[1] == 255 && t[2] == 0), "{:?}", g.transmittance);
    // Radii taper and are scaled by the instance.
    assert!((strands.radii[0] - 0.04).abs() < 1e-6 && (strands.radii[2] - 0.02).abs() < 1e-6, "{:?}", strands.radii);
    // Colours hold the absorption of gr.hair_material's melanin, the path tracer's.
    let sigma = HairMaterial::melanin_sigma_a(1.3, 0.2);
    assert!((Vec3::new(strands.colours[0][0], strands.colours[0][1], strands.colours[0][2]) - sigma).length() < 1e-6);
    // A strand's last point is marked, so its tangent looks back.
    assert_eq!(g.point_material.iter().map(|m| m >> 31).collect::<Vec<_>>(), [0, 0, 1, 0, 0, 1]);
    assert_eq!(transfer, Transfer::Srgb, "radiance hair makes 'auto' write sRGB");
}

#[test]
fn without_the_gpu_model_every_joint_is_shaded_on_the_cpu() {
    let (calls, strands, _) = run(false, 2);
    assert_eq!(calls, 6);
    assert!(strands.gpu.is_none());
    assert_eq!(strands.radii.len(), 6);
    // More lights than the GPU path takes: the CPU shades.
    let (calls, strands, _) = run(true, grsh_engine::MAX_GPU_LIGHTS + 1);
    assert_eq!(calls, 6);
    assert!(strands.gpu.is_none());
}

/// Surfaces that shadow every point above `y = 7` (world), counting the shadow rays.
struct HalfShadow(Arc<AtomicUsize>);
struct Above(Arc<AtomicUsize>);
impl grsh_engine::TraceableScene for Above {
    fn intersect(&self, _: &grsh_engine::Ray, _: f32, _: f32) -> Option<grsh_engine::Hit> {
        None
    }
    fn occluded(&self, ray: &grsh_engine::Ray, _: f32, _: f32) -> bool {
        self.0.fetch_add(1, Ordering::Relaxed);
        ray.origin.y > 7.0
    }
    fn bounds(&self) -> grsh_engine::Aabb {
        grsh_engine::Aabb::EMPTY
    }
}
impl grsh_engine::Accelerator for HalfShadow {
    fn name(&self) -> &str {
        "half-shadow"
    }
    fn build(&self, _: &grsh_engine::SceneGeometry) -> Result<Box<dyn grsh_engine::TraceableScene>> {
        Ok(Box::new(Above(self.0.clone())))
    }
}

/// The surfaces' shadow rays are traced at every other point and the ends; a point between
/// two that agree takes theirs, the one where they disagree traces its own, so a strand
/// crossing a shadow's edge gets the same bytes as tracing every point, with fewer rays.
#[test]
fn points_between_agreeing_shadow_rays_take_theirs() {
    let rays = Arc::new(AtomicUsize::new(0));
    let seen = Arc::new(Mutex::new(None));
    let mut r = Registry::new();
    r.register_accelerator(HalfShadow(rays.clone())).unwrap();
    r.register_renderer(Blank).unwrap();
    r.register_strand_shader(Counting { calls: Arc::new(AtomicUsize::new(0)) }).unwrap();
    r.register_strand_compositor(Keeping { gpu: true, seen: seen.clone() }).unwrap();
    let settings = FrameSettings::new()
        .with("accelerator", ParamValue::Text("half-shadow".into()))
        .with("renderer", ParamValue::Text("blank".into()))
        .with("strand_shader", ParamValue::Text("counting".into()))
        .with("compositor", ParamValue::Text("keeping-gpu".into()));
    let plan = FramePlan::resolve(&r, &settings).unwrap();
    // One strand of 13 points up the y axis, world y = 0, 1, ..., 12.
    let mut c = CurveSet::default();
    c.strand_starts.push(0);
    c.points.extend((0..13).map(|k| (Vec3::new(0.0, k as f32, 0.0), 0.01)));
    c.strand_colours.push([0.5, 0.3, 0.2, 1.0]);
    let flat = FlatScene {
        prototypes: vec![Arc::new(Strands(Arc::new(c)))],
        instances: vec![FlatInstance {
            prototype: 0,
            world_from_object: DMat4::IDENTITY,
            material: None,
            node: NodeId(0),
        }],
    };
    let lights = [PointLight { position: DVec3::new(0.0, 6.0, 20.0), colour: Vec3::ONE, falloff: [1.0, 0.0, 0.0] }];
    let req = FrameRequest {
        scene: &flat,
        camera: Camera { eye: DVec3::new(0.0, 6.0, 30.0), view: DVec3::NEG_Z, up: DVec3::Y, fov_y_degrees: 40.0 },
        width: 16,
        height: 16,
        ambient: Vec3::ZERO,
        lights: &lights,
        window: None,
    };
    render_frame(&plan, &req, &NoProgress).unwrap();
    let strands = seen.lock().unwrap().take().unwrap();
    let bytes: Vec<u8> = strands.gpu.as_ref().unwrap().transmittance.iter().map(|t| t[0]).collect();
    let want: Vec<u8> = (0..13).map(|k| if k as f32 > 7.0 { 0 } else { 255 }).collect();
    assert_eq!(bytes, want);
    // Points 0, 2, ..., 12 and the one between 6 and 8, whose rays disagree.
    assert_eq!(rays.load(Ordering::Relaxed), 8);
}
