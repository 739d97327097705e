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
use grsh_gl::{GlPlugin, PreviewRenderer};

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
    let params = grsh_engine::StageParams::default();
    let ctx = RenderContext {
        accelerator: &NoAccelerator,
        prebuilt: None,
        shadow_providers: &[],
        strand_shader: &grsh_engine::pipeline::UnlitShader,
        params: &params,
        progress: &NoProgress,
    };
    PreviewRenderer.render(&job, &ctx).unwrap_or_else(|e| panic!("{e}")).image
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
    let img = render(&scene(vec![(g, m, DEFAULT_MATERIAL)]), camera, w, h, &[]);
    let lit: Vec<(u32, u32)> = (0..w * h)
        .filter(|&i| bytes_of(img.colour[i as usize]) == [255, byte(0.5), 0])
        .map(|i| (i % w, i / w))
        .collect();
    assert!(lit.len() >= 20, "{} pixels in the curve's colour", lit.len());
    assert!(lit.iter().all(|&(_, y)| y < h / 2), "the curve is drawn above the centre");
    let (x, y) = lit[lit.len() / 2];
    let d = img.depth[img.index(x, y)];
    assert!((d - 10.0).abs() < 0.2, "curve depth {d}");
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
