//! The OpenGL preview renderer, on a real EGL device.

mod common;

use std::sync::Arc;

use common::{byte, bytes_of};
use grsh_engine::glam::{DMat4, DVec3, Vec3};
use grsh_engine::progress::NoProgress;
use grsh_engine::scene::{FlatInstance, DEFAULT_MATERIAL};
use grsh_engine::{
    Aabb, Accelerator, Camera, CurveSet, CustomGeometry, CustomHit, EngineError, FlatScene, Geometry, Image, Material,
    NodeId, PointLight, Primitive, Registry, RenderContext, RenderJob, RenderOptions, Renderer, Result, SceneGeometry,
    SphereSet, TraceableScene, TriangleMesh,
};
use grsh_gl::preview::background;
use grsh_gl::{GlPlugin, PreviewRenderer, StrandLines};

struct Prim(Geometry);

impl Primitive for Prim {
    fn type_name(&self) -> &str {
        "test"
    }
    fn geometry(&self) -> Result<Geometry> {
        Ok(self.0.clone())
    }
}

/// The preview never traces; the job's context still needs an accelerator.
struct NoAccelerator;

impl Accelerator for NoAccelerator {
    fn name(&self) -> &str {
        "none"
    }
    fn build(&self, _: &SceneGeometry) -> Result<Box<dyn TraceableScene>> {
        Err(EngineError::InvalidScene("the preview must not build an acceleration structure".into()))
    }
}

fn scene(items: Vec<(Geometry, DMat4, Material)>) -> FlatScene {
    let mut flat = FlatScene::default();
    for (i, (g, m, material)) in items.into_iter().enumerate() {
        flat.prototypes.push(Arc::new(Prim(g)));
        flat.instances.push(FlatInstance {
            prototype: i,
            world_from_object: m,
            material: Some(material),
            node: NodeId(i as u32),
        });
    }
    flat
}

fn render(flat: &FlatScene, camera: Camera, w: u32, h: u32, lights: &[PointLight]) -> Image {
    render_with(flat, camera, w, h, lights, StrandLines::Auto)
}

fn render_with(flat: &FlatScene, camera: Camera, w: u32, h: u32, lights: &[PointLight], strands: StrandLines) -> Image {
    let job = RenderJob {
        scene: flat,
        camera,
        width: w,
        height: h,
        ambient: Vec3::splat(0.2),
        lights,
        options: RenderOptions::default(),
        window: None,
    };
    let renderer = PreviewRenderer::default();
    let name = match strands {
        StrandLines::Auto => "auto",
        StrandLines::Gl => "gl",
        StrandLines::Cpu => "cpu",
    };
    let given = [("strand_lines".to_string(), grsh_engine::ParamValue::Text(name.into()))];
    let params = grsh_engine::StageParams::check(renderer.params(), &given).unwrap();
    let ctx = RenderContext {
        accelerator: &NoAccelerator,
        prebuilt: None,
        shadow_providers: &[],
        strand_shader: &grsh_engine::pipeline::UnlitShader,
        params: &params,
        progress: &NoProgress,
    };
    renderer.render(&job, &ctx).unwrap_or_else(|e| panic!("{e}")).image
}

fn cam() -> Camera {
    Camera { eye: DVec3::new(0.0, 0.0, 10.0), view: DVec3::new(0.0, 0.0, -1.0), up: DVec3::Y, fov_y_degrees: 40.0 }
}

fn unit_sphere() -> Geometry {
    Geometry::Spheres(Arc::new(SphereSet { spheres: vec![(Vec3::ZERO, 1.0)] }))
}

fn light_at_eye() -> PointLight {
    PointLight { position: DVec3::new(0.0, 0.0, 10.0), colour: Vec3::ONE, falloff: [1.0, 0.0, 0.0] }
}

#[test]
fn a_sphere_appears_where_the_camera_says() {
    let (w, h) = (120, 80);
    let centre = Vec3::new(1.0, 0.5, 0.0);
    let radius = 1.5f32;
    let m = DMat4::from_translation(centre.as_dvec3()) * DMat4::from_scale(DVec3::splat(radius as f64));
    let kd = Vec3::new(0.8, 0.4, 0.2);
    let material = Material::phong(kd, Vec3::ZERO, 0.0);
    let img = render(&scene(vec![(unit_sphere(), m, material)]), cam(), w, h, &[light_at_eye()]);

    let camera = cam();
    let rays = camera.rays(w, h);
    let eye = camera.eye.as_vec3();
    let analytic: Vec<Option<f32>> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            common::hit_sphere(eye, rays.direction(x as f32 + 0.5, y as f32 + 0.5), centre, radius)
        })
        .collect();
    let inside = |x: i64, y: i64| {
        x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && analytic[(y as u32 * w + x as u32) as usize].is_some()
    };
    let (mut covered, mut mismatched) = (0, 0);
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let drawn = img.depth[(y as u32 * w + x as u32) as usize].is_finite();
            let want = inside(x, y);
            covered += want as usize;
            if drawn != want {
                mismatched += 1;
                // Within 2 pixels of the analytic silhouette: a neighbour has the other label.
                let near_edge = (-2..=2).any(|dy| (-2..=2).any(|dx| inside(x + dx, y + dy) == drawn));
                assert!(near_edge, "pixel ({x}, {y}) drawn = {drawn}, analytic = {want}, far from the silhouette");
            }
        }
    }
    assert!(covered > 600, "{covered}");
    assert!(mismatched * 20 < covered, "{mismatched} of {covered} pixels off");

    // Depth and lighting at the pixel nearest the sphere's centre: the normal faces the
    // light at the eye, so colour = ambient·kd + kd·|N·L|·att ≈ (0.2 + 1)·kd.
    let p = camera.view_matrix().transform_point3(centre.as_dvec3());
    let proj = camera.projection_matrix(w as f64 / h as f64, 1.0, 100.0);
    let ndc = proj.project_point3(p);
    let (px, py) = (((ndc.x + 1.0) * 0.5 * w as f64) as u32, ((1.0 - ndc.y) * 0.5 * h as f64) as u32);
    let i = img.index(px, py);
    let t = analytic[i].unwrap();
    assert!((img.depth[i] - t).abs() < 0.03 * radius, "depth {} vs {t}", img.depth[i]);
    let expect = (kd * 1.2).min(Vec3::ONE);
    assert!((img.colour[i] - expect).abs().max_element() < 0.03, "{} vs {expect}", img.colour[i]);
}

#[test]
fn the_sky_is_the_ray_tracers_background() {
    let camera =
        Camera { eye: DVec3::new(0.0, 1.0, 5.0), view: DVec3::new(0.0, 0.3, -1.0), up: DVec3::Y, fov_y_degrees: 70.0 };
    let (w, h) = (40, 60);
    let img = render(&FlatScene::default(), camera, w, h, &[]);
    let rays = camera.rays(w, h);
    let mut worst = 0u8;
    for y in 0..h {
        for x in 0..w {
            let want = bytes_of(background(rays.direction(x as f32 + 0.5, y as f32 + 0.5)));
            let got = bytes_of(img.pixel(x, y));
            worst = worst.max(got.iter().zip(want).map(|(g, w)| g.abs_diff(w)).max().unwrap());
            assert_eq!(img.depth[img.index(x, y)], f32::INFINITY);
        }
    }
    assert!(worst <= 1, "sky differs from the formula by {worst}/255");
    // The view looks upwards, so the top is nearer the zenith than the bottom.
    assert!(img.pixel(0, 0).z < img.pixel(0, h - 1).z || img.pixel(0, 0).x < img.pixel(0, h - 1).x);
}

#[test]
fn a_mesh_with_a_negative_scale_is_still_drawn() {
    let (w, h) = (64, 64);
    let cube = Geometry::Triangles(Arc::new(TriangleMesh::cuboid(Vec3::splat(-0.5), Vec3::ONE)));
    let turn = DMat4::from_rotation_y(0.5) * DMat4::from_rotation_x(0.4);
    let camera = cam();
    let light = [light_at_eye()];
    let plain = render(
        &scene(vec![(cube.clone(), turn * DMat4::from_scale(DVec3::splat(2.0)), DEFAULT_MATERIAL)]),
        camera,
        w,
        h,
        &light,
    );
    let mirrored = render(
        &scene(vec![(cube, turn * DMat4::from_scale(DVec3::new(-2.0, 2.0, 2.0)), DEFAULT_MATERIAL)]),
        camera,
        w,
        h,
        &light,
    );
    let cover = |img: &Image| img.depth.iter().map(|d| d.is_finite()).collect::<Vec<_>>();
    let n = cover(&plain).iter().filter(|&&c| c).count();
    assert!(n > 300, "the cube covers {n} pixels");
    // A cube centred on its origin is its own mirror image: the same pixels, the same
    // faces, the same two-sided lighting, though every triangle's winding is reversed.
    assert_eq!(cover(&plain), cover(&mirrored));
    for (a, b) in plain.colour.iter().zip(&mirrored.colour) {
        let (a, b) = (bytes_of(*a), bytes_of(*b));
        assert!(a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= 1), "{a:?} vs {b:?}");
    }
    // A single triangle seen from its back is drawn too.
    let tri = TriangleMesh {
        positions: vec![Vec3::new(-1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, -1.0, 0.0)],
        triangles: vec![[0, 1, 2]],
        ..Default::default()
    };
    let g = Geometry::Triangles(Arc::new(tri));
    for m in
        [DMat4::IDENTITY, DMat4::from_scale(DVec3::new(1.0, 1.0, -1.0)), DMat4::from_rotation_y(std::f64::consts::PI)]
    {
        let img = render(&scene(vec![(g.clone(), m, DEFAULT_MATERIAL)]), camera, 32, 32, &light);
        let centre = img.index(16, 17);
        assert!(img.depth[centre].is_finite(), "triangle under {m:?} not drawn");
        let lit = img.colour[centre];
        assert!((lit.x - 0.7 * 1.2).abs() < 0.02, "two-sided lighting: {lit}");
    }
}

struct Tess(Option<TriangleMesh>);

impl CustomGeometry for Tess {
    fn part_count(&self) -> usize {
        1
    }
    fn bounds(&self, _: usize) -> Aabb {
        Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0))
    }
    fn intersect(&self, _: usize, _: Vec3, _: Vec3, _: f32, _: f32) -> Option<CustomHit> {
        None
    }
    fn tessellate(&self) -> Option<TriangleMesh> {
        self.0.clone()
    }
}

#[test]
fn custom_geometry_is_drawn_through_its_tessellation_or_skipped() {
    let camera = cam();
    let cube = TriangleMesh::cuboid(Vec3::splat(-1.0), Vec3::splat(2.0));
    let with = Geometry::Custom(Arc::new(Tess(Some(cube))));
    let without = Geometry::Custom(Arc::new(Tess(None)));
    let img = render(&scene(vec![(with, DMat4::IDENTITY, DEFAULT_MATERIAL)]), camera, 32, 32, &[]);
    assert!(img.depth[img.index(16, 16)].is_finite());
    let img = render(&scene(vec![(without, DMat4::IDENTITY, DEFAULT_MATERIAL)]), camera, 32, 32, &[]);
    assert!(img.depth.iter().all(|d| d.is_infinite()));
}

/// Past the uniform block's 256 lights the mesh shader reads them from a storage buffer:
/// 300 lights of a 300th of the brightness light a sphere as one light does.
#[test]
fn a_scene_with_hundreds_of_lights_is_lit_as_with_their_sum() {
    let flat = scene(vec![(unit_sphere(), DMat4::IDENTITY, DEFAULT_MATERIAL)]);
    let one = light_at_eye();
    let many: Vec<PointLight> = (0..300).map(|_| PointLight { colour: one.colour / 300.0, ..one }).collect();
    let a = render(&flat, cam(), 64, 48, &[one]);
    let b = render(&flat, cam(), 64, 48, &many);
    let c = render(&flat, cam(), 64, 48, &many[..200]);
    let worst = (0..a.colour.len()).map(|i| (a.colour[i] - b.colour[i]).abs().max_element()).fold(0.0, f32::max);
    assert!(worst <= 1.5 / 255.0, "300 lights differ from their sum by {worst}");
    let centre = a.index(32, 24);
    assert!(a.colour[centre].x > c.colour[centre].x + 0.1, "200 of the 300 light it less: {:?}", c.colour[centre]);
}

#[test]
fn curves_are_drawn_as_lines_in_their_colours() {
    let camera = cam();
    let curves = CurveSet {
        points: vec![
            (Vec3::new(-3.0, 0.0, 0.0), 0.01),
            (Vec3::new(0.0, 0.0, 0.0), 0.01),
            (Vec3::new(3.0, 0.0, 0.0), 0.01),
        ],
        strand_starts: vec![0],
        strand_colours: vec![[1.0, 0.5, 0.0, 0.3]],
        ..Default::default()
    };
    let g = Geometry::Curves(Arc::new(curves));
    // Moved up by the instance matrix: y = 0.5 → above the image centre.
    let m = DMat4::from_translation(DVec3::new(0.0, 0.5, 0.0));
    let (w, h) = (48, 48);
    let flat = scene(vec![(g, m, DEFAULT_MATERIAL)]);
    for strands in [StrandLines::Gl, StrandLines::Cpu] {
        let img = render_with(&flat, camera, w, h, &[], strands);
        let lit: Vec<(u32, u32)> = (0..w * h)
            .filter(|&i| bytes_of(img.colour[i as usize]) == [255, byte(0.5), 0])
            .map(|i| (i % w, i / w))
            .collect();
        assert!(lit.len() >= 20, "{strands:?}: {} pixels in the curve's colour", lit.len());
        assert!(lit.iter().all(|&(_, y)| y < h / 2), "{strands:?}: the curve is drawn above the centre");
        let (x, y) = lit[lit.len() / 2];
        let d = img.depth[img.index(x, y)];
        assert!((d - 10.0).abs() < 0.2, "{strands:?}: curve depth {d}");
    }
}

/// Strand colours at every level come out of the CPU's lines in the bytes the GL writes
/// for them; halfway between two levels, in one of the two (the GL's line colour is
/// interpolated, and a value within a unit in the last place of a half may go either way).
#[test]
fn strands_drawn_on_the_cpu_have_the_gl_s_bytes_at_every_level() {
    // One horizontal strand per row, its red the row's value: levels, halves and
    // values just off them.
    let (w, h) = (16u32, 240u32);
    let camera =
        Camera { eye: DVec3::new(0.0, 0.0, 10.0), view: DVec3::new(0.0, 0.0, -1.0), up: DVec3::Y, fov_y_degrees: 40.0 };
    let half_height = 10.0 * (20.0f64).to_radians().tan();
    let mut curves = CurveSet::default();
    let mut values = Vec::new();
    for row in 0..h {
        let v = match row % 3 {
            0 => (row / 3) as f32 / 79.0,
            1 => ((row / 3) as f32 * 3.2 + 0.5) / 255.0,
            _ => ((row / 3) as f32 * 3.2 + 0.5) / 255.0 + 1e-7,
        };
        values.push(v.min(1.0));
        let y = ((1.0 - (row as f64 + 0.5) / h as f64 * 2.0) * half_height) as f32;
        curves.strand_starts.push(curves.points.len() as u32);
        curves.points.push((Vec3::new(-20.0, y, 0.0), 0.01));
        curves.points.push((Vec3::new(20.0, y, 0.0), 0.01));
        curves.strand_colours.push([v.min(1.0), 1.0 - v.min(1.0), 0.5, 1.0]);
    }
    let flat = scene(vec![(Geometry::Curves(Arc::new(curves)), DMat4::IDENTITY, DEFAULT_MATERIAL)]);
    let gl = render_with(&flat, camera, w, h, &[], StrandLines::Gl);
    let cpu = render_with(&flat, camera, w, h, &[], StrandLines::Cpu);
    let mut wrong = Vec::new();
    for row in 0..h {
        let (a, b) = (bytes_of(gl.pixel(w / 2, row)), bytes_of(cpu.pixel(w / 2, row)));
        let v = values[row as usize];
        let near_half = |v: f32| ((v * 255.0).fract() - 0.5).abs() < 1e-3;
        let allowed = |k: usize, x: f32| a[k] == b[k] || (near_half(x) && a[k].abs_diff(b[k]) == 1);
        if !(allowed(0, v) && allowed(1, 1.0 - v) && a[2] == b[2]) {
            wrong.push((v, a, b));
        }
    }
    assert!(
        wrong.is_empty(),
        "{} of {h} colours differ (value, GL, CPU): {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(8)]
    );
}

/// Random strands around, behind, in front of and through a sphere, some reaching
/// behind the eye: the lines drawn on the CPU (what llvmpipe gets by default) are the
/// GL's, pixel for pixel but for the GL's own rounding, and meshes hide them alike.
#[test]
fn strands_drawn_on_the_cpu_are_the_gl_lines_and_meshes_hide_them_alike() {
    let mut seed = 7u64;
    let mut rnd = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let mut curves = CurveSet::default();
    for s in 0..1500 {
        curves.strand_starts.push(curves.points.len() as u32);
        let mut p = Vec3::new(3.5 * rnd(), 2.5 * rnd(), 3.0 * rnd());
        // A few strands run from behind the sphere to past the eye (z = 10).
        let step = if s % 100 == 0 { Vec3::new(0.05 * rnd(), 0.05 * rnd(), 1.6) } else { Vec3::ZERO };
        for _ in 0..9 {
            curves.points.push((p, 0.01));
            p += step + 0.25 * Vec3::new(rnd(), rnd(), rnd());
        }
        curves.strand_colours.push([0.5 + 0.5 * rnd(), 0.5 + 0.5 * rnd(), 0.5 + 0.5 * rnd(), 1.0]);
    }
    let flat = scene(vec![
        (unit_sphere(), DMat4::from_scale(DVec3::splat(1.5)), DEFAULT_MATERIAL),
        (Geometry::Curves(Arc::new(curves)), DMat4::IDENTITY, DEFAULT_MATERIAL),
    ]);
    let (w, h) = (200, 150);
    let gl = render_with(&flat, cam(), w, h, &[light_at_eye()], StrandLines::Gl);
    let cpu = render_with(&flat, cam(), w, h, &[light_at_eye()], StrandLines::Cpu);
    let n = (w * h) as usize;
    let differ = (0..n).filter(|&i| bytes_of(gl.colour[i]) != bytes_of(cpu.colour[i])).count();
    let sky = background(Vec3::Z);
    let hair = (0..n).filter(|&i| gl.depth[i].is_finite() && (gl.depth[i] - 10.0).abs() > 1.6).count();
    assert!(hair > n / 5, "{hair} pixels of hair or sphere of {n}; sky {sky:?}");
    assert!(differ * 100 < n * 3, "{differ} of {n} pixels differ between GL_LINES and the CPU's lines");
    // Where both drew the same colour, the depth is the same but where the two pick
    // another segment of the strand (at joints, where the GL's diamond rule and the
    // CPU's half-open steps part): a segment that runs towards the eye spans a good
    // part of a unit of depth in a pixel or two.
    let (mut same, mut exact) = (0, 0);
    for i in 0..n {
        if bytes_of(gl.colour[i]) == bytes_of(cpu.colour[i]) && gl.depth[i].is_finite() {
            let e = (gl.depth[i] - cpu.depth[i]).abs() / gl.depth[i];
            assert!(e <= 0.1, "pixel {i}: depth {} (GL) and {} (CPU)", gl.depth[i], cpu.depth[i]);
            same += 1;
            exact += usize::from(e <= 1e-4);
        }
    }
    eprintln!("{differ} of {n} pixels differ; {exact} of {same} alike have the same depth within 1e-4");
    assert!(same > n / 5 && exact * 100 > same * 95, "{exact} of {same} pixels have the same depth");
}

#[test]
fn the_same_scene_gives_a_bit_identical_image_and_the_plugin_registers_it() {
    let camera = cam();
    let items = vec![
        (unit_sphere(), DMat4::from_translation(DVec3::new(-1.0, 0.0, 0.0)), DEFAULT_MATERIAL),
        (
            Geometry::Triangles(Arc::new(TriangleMesh::cuboid(Vec3::ZERO, Vec3::ONE))),
            DMat4::from_rotation_z(0.3),
            Material::phong(Vec3::new(0.2, 0.9, 0.3), Vec3::ZERO, 0.0),
        ),
    ];
    let flat = scene(items);
    let lights = [
        light_at_eye(),
        PointLight { position: DVec3::new(5.0, 5.0, 5.0), colour: Vec3::new(0.5, 0.4, 0.3), falloff: [1.0, 0.01, 0.0] },
    ];
    let a = render(&flat, camera, 80, 60, &lights);
    let b = render(&flat, camera, 80, 60, &lights);
    assert_eq!(a, b);

    let mut registry = Registry::new();
    registry.add(GlPlugin).unwrap();
    assert_eq!(registry.plugin_names(), vec!["gl"]);
    let r = registry.renderer("gl-preview").unwrap();
    assert_eq!(r.name(), "gl-preview");
}

#[test]
fn renders_from_several_threads_at_once() {
    let flat = Arc::new(scene(vec![(unit_sphere(), DMat4::IDENTITY, DEFAULT_MATERIAL)]));
    let images: Vec<Image> = (0..3)
        .map(|_| {
            let flat = flat.clone();
            std::thread::spawn(move || render(&flat, cam(), 40, 30, &[light_at_eye()]))
        })
        .collect::<Vec<_>>()
        .into_iter()
        .map(|h| h.join().unwrap())
        .collect();
    assert_eq!(images[0], images[1]);
    assert_eq!(images[1], images[2]);
}
