//! The rasterised preview: a [`Renderer`] that draws a flat scene with OpenGL in a few
//! milliseconds instead of ray tracing it, as the seed's interactive `face.gr` did.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::glam::{DMat3, DMat4, Mat3, Vec3};
use grsh_engine::{
    CurveSet, EngineError, Geometry, Image, ParamSpec, ParamValue, RenderContext, RenderJob, RenderOutput, RenderStats,
    Renderer, Result, StageParams, TriangleMesh,
};

use crate::context::{Buffers, Framebuffer, GlContext, Program};
use crate::hair::{common_state, Blend, LineDrawer, FULLSCREEN_VS};
use crate::projection::{Projection, DEFAULT_NEAR};
use crate::strand_raster::{pack_colour, StrandRaster};

/// Longitude and latitude steps of the UV sphere spheres are tessellated into.
pub const SPHERE_SLICES: u32 = 32;
pub const SPHERE_STACKS: u32 = 16;

/// The background the ray tracer shows ([`grsh_engine::lighting::sky`]); the preview's
/// sky shader evaluates the same formula per pixel.
pub fn background(direction: Vec3) -> Vec3 {
    grsh_engine::lighting::sky(direction)
}

const SKY_FS: &str = r#"#version 450 core
in vec2 ndc;
uniform mat4 direction_from_clip;
out vec4 frag;
void main() {
    vec4 q = direction_from_clip * vec4(ndc, 1.0, 1.0);
    vec3 d = q.xyz / q.w;
    float len = length(d);
    float y = len > 0.0 ? d.y / len : 0.0;
    vec3 horizon = vec3(0.78, 0.84, 0.92);
    vec3 zenith = vec3(0.16, 0.27, 0.52);
    vec3 ground = vec3(0.32, 0.30, 0.30);
    vec3 c = y >= 0.0 ? mix(horizon, zenith, sqrt(y)) : mix(horizon, ground, min(sqrt(-y), 1.0));
    frag = vec4(c, 1.0);
}
"#;

const MESH_VS: &str = r#"#version 450 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
uniform mat4 clip_from_object;
uniform mat4 world_from_object;
uniform mat3 normal_to_world;
out vec3 world_position;
out vec3 world_normal;
void main() {
    gl_Position = clip_from_object * vec4(position, 1.0);
    world_position = (world_from_object * vec4(position, 1.0)).xyz;
    world_normal = normal_to_world * normal;
}
"#;

/// The most lights the mesh shader reads from a uniform block; scenes with more use the
/// same shader over a storage buffer. 256 × 48 bytes is within the 16 KiB every GL 4.5
/// device allows a uniform block.
const MAX_UNIFORM_LIGHTS: usize = 256;

/// The mesh shader's lights from a uniform block, for up to [`MAX_UNIFORM_LIGHTS`]: on
/// llvmpipe a storage buffer read in the per-light loop cost the face demo's head 9 ms
/// of a dragging frame with two lights (the frame's mesh pass took 13.5 ms; from a
/// uniform block, 4.5–6 ms).
const LIGHTS_UNIFORM: &str = "layout(std140, binding = 0) uniform Lights { Light lights[256]; };";
/// The mesh shader's lights from a storage buffer, for scenes with more.
const LIGHTS_STORAGE: &str = "layout(std430, binding = 0) readonly buffer Lights { Light lights[]; };";

/// `ambient·kd + Σ lights colour·att(d)·kd·|N·L|`: two-sided, no specular, no shadows.
/// `LIGHTS` is [`LIGHTS_UNIFORM`] or [`LIGHTS_STORAGE`].
const MESH_FS: &str = r#"#version 450 core
struct Light { vec4 position; vec4 colour; vec4 falloff; };
LIGHTS
uniform int light_count;
uniform vec3 kd;
uniform vec3 ambient;
in vec3 world_position;
in vec3 world_normal;
out vec4 frag;
void main() {
    float nl = length(world_normal);
    vec3 n = nl > 0.0 ? world_normal / nl : vec3(0.0);
    vec3 c = ambient * kd;
    for (int i = 0; i < light_count; ++i) {
        vec3 to_light = lights[i].position.xyz - world_position;
        float d = length(to_light);
        if (d <= 0.0) continue;
        vec3 f = lights[i].falloff.xyz;
        float denom = f.x + f.y * d + f.z * d * d;
        float att = denom > 1e-12 ? 1.0 / denom : 0.0;
        c += lights[i].colour.rgb * att * kd * abs(dot(n, to_light / d));
    }
    frag = vec4(c, 1.0);
}
"#;

/// Position and normal, object space.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
struct Vertex {
    position: [f32; 3],
    normal: [f32; 3],
}

/// Triangles ready to upload: a vertex list and indices.
#[derive(Clone, Debug, Default, PartialEq)]
struct MeshData {
    vertices: Vec<Vertex>,
    indices: Vec<u32>,
}

impl MeshData {
    /// What the ray tracer shades: a smooth mesh as it is, its vertex normals interpolated
    /// across each triangle, and any other as a triangle soup with face normals.
    fn of_mesh(mesh: &TriangleMesh) -> MeshData {
        if mesh.is_smooth() && mesh.normals.len() == mesh.positions.len() {
            MeshData::smooth(mesh)
        } else {
            MeshData::faceted(mesh)
        }
    }

    /// The mesh's own vertices and normals. The fragment shader lights both sides, so a
    /// normal need not face the viewer; each normal is turned to the side of the first face
    /// that uses its vertex, which is the side the ray tracer's shading normal takes.
    fn smooth(mesh: &TriangleMesh) -> MeshData {
        let mut vertices: Vec<Vertex> = mesh
            .positions
            .iter()
            .zip(&mesh.normals)
            .map(|(p, n)| Vertex { position: p.to_array(), normal: n.to_array() })
            .collect();
        let mut turned = vec![false; vertices.len()];
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let face = mesh.face_normal(t);
            for &i in tri {
                let i = i as usize;
                if !turned[i] {
                    turned[i] = true;
                    let n = Vec3::from_array(vertices[i].normal);
                    // A zero normal (none given) shades with the face's, as tracing does.
                    vertices[i].normal = if n == Vec3::ZERO {
                        face.to_array()
                    } else if n.dot(face) < 0.0 {
                        (-n).to_array()
                    } else {
                        n.to_array()
                    };
                }
            }
        }
        MeshData { vertices, indices: mesh.triangles.iter().flatten().copied().collect() }
    }

    /// A triangle soup with face normals (the ray tracer shades faceted meshes so).
    fn faceted(mesh: &TriangleMesh) -> MeshData {
        let mut out = MeshData::default();
        for tri in &mesh.triangles {
            let [a, b, c] = tri.map(|i| mesh.positions[i as usize]);
            let n = (b - a).cross(c - a);
            for p in [a, b, c] {
                out.indices.push(out.vertices.len() as u32);
                out.vertices.push(Vertex { position: p.to_array(), normal: n.to_array() });
            }
        }
        out
    }

    /// A UV sphere around `centre` with smooth normals, appended.
    fn push_sphere(&mut self, centre: Vec3, radius: f32) {
        let base = self.vertices.len() as u32;
        for j in 0..=SPHERE_STACKS {
            let theta = std::f32::consts::PI * j as f32 / SPHERE_STACKS as f32;
            for i in 0..=SPHERE_SLICES {
                let phi = std::f32::consts::TAU * i as f32 / SPHERE_SLICES as f32;
                let n = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
                self.vertices.push(Vertex { position: (centre + n * radius).to_array(), normal: n.to_array() });
            }
        }
        let row = SPHERE_SLICES + 1;
        for j in 0..SPHERE_STACKS {
            for i in 0..SPHERE_SLICES {
                let (a, b) = (base + j * row + i, base + (j + 1) * row + i);
                if j != 0 {
                    self.indices.extend_from_slice(&[a, b, a + 1]);
                }
                if j != SPHERE_STACKS - 1 {
                    self.indices.extend_from_slice(&[a + 1, b, b + 1]);
                }
            }
        }
    }
}

/// A prototype on the GL.
enum GpuPrototype {
    Mesh {
        buffers: Buffers<'static>,
        count: usize,
    },
    /// The segment indices of the density the curve set was last drawn at, and either a
    /// line drawer holding its points and colours or, for the CPU's lines, each point's
    /// packed colour (the points are the geometry's own).
    Curves {
        lines: CurveLines,
        stride: usize,
        count: usize,
    },
    Nothing,
}

/// A curve set's upload for one of the two ways of drawing it.
enum CurveLines {
    Gl(LineDrawer<'static>),
    Cpu { colours: Vec<u32>, segments: Vec<u32> },
}

/// A prototype's upload, and the geometry it came from: holding the geometry's `Arc`
/// keeps its address (the cache key) from being reused while the upload is cached.
struct Cached {
    geometry: Geometry,
    gpu: GpuPrototype,
    frame: u64,
}

struct MeshProgram {
    program: Program<'static>,
    /// Whether the lights come from a storage buffer (else a uniform block).
    storage: bool,
    clip_from_object: i32,
    world_from_object: i32,
    normal_to_world: i32,
    kd: i32,
    ambient: i32,
    light_count: i32,
}

fn upload_mesh(ctx: &'static GlContext, data: &MeshData) -> Result<GpuPrototype> {
    if data.indices.is_empty() {
        return Ok(GpuPrototype::Nothing);
    }
    let buffers = Buffers::new(ctx, 2)?;
    // SAFETY: the context is current (Buffers::new made it so); the slices outlive the
    // copying calls; Vertex is repr(C), six packed f32s.
    unsafe {
        gl::BindVertexArray(buffers.vao);
        gl::BindBuffer(gl::ARRAY_BUFFER, buffers.buffers[0]);
        gl::BufferData(
            gl::ARRAY_BUFFER,
            size_of_val(data.vertices.as_slice()) as isize,
            data.vertices.as_ptr().cast(),
            gl::STATIC_DRAW,
        );
        let stride = size_of::<Vertex>() as i32;
        gl::VertexAttribPointer(0, 3, gl::FLOAT, gl::FALSE, stride, std::ptr::null());
        gl::EnableVertexAttribArray(0);
        gl::VertexAttribPointer(1, 3, gl::FLOAT, gl::FALSE, stride, 12 as *const _);
        gl::EnableVertexAttribArray(1);
        gl::BindBuffer(gl::ELEMENT_ARRAY_BUFFER, buffers.buffers[1]);
        gl::BufferData(
            gl::ELEMENT_ARRAY_BUFFER,
            size_of_val(data.indices.as_slice()) as isize,
            data.indices.as_ptr().cast(),
            gl::STATIC_DRAW,
        );
        gl::BindVertexArray(0);
        gl::BindBuffer(gl::ARRAY_BUFFER, 0);
    }
    ctx.check_error("uploading a preview mesh")?;
    Ok(GpuPrototype::Mesh { buffers, count: data.indices.len() })
}

/// Each point's colour: its strand's, white where the curve set has none.
fn point_colours(curves: &CurveSet) -> Vec<[f32; 4]> {
    let mut colours = Vec::with_capacity(curves.points.len());
    for s in 0..curves.strand_count() {
        let c = curves.strand_colours.get(s).copied().unwrap_or([1.0; 4]);
        colours.extend(std::iter::repeat_n(c, curves.strand(s).len()));
    }
    colours
}

/// Uploads a curve set's points and colours (once per curve set), or for the CPU's
/// lines packs its colours.
fn upload_curves(ctx: &'static GlContext, curves: &CurveSet, cpu: bool) -> Result<GpuPrototype> {
    let colours = point_colours(curves);
    let lines = if cpu {
        CurveLines::Cpu { colours: colours.into_iter().map(pack_colour).collect(), segments: Vec::new() }
    } else {
        let lines = LineDrawer::new(ctx)?;
        let points: Vec<Vec3> = curves.points.iter().map(|&(p, _)| p).collect();
        lines.upload_vertices(&points, &colours)?;
        CurveLines::Gl(lines)
    };
    Ok(GpuPrototype::Curves { lines, stride: 0, count: 0 })
}

/// Segment index pairs (for `GL_LINES`) of every `stride`-th strand. Below full density
/// (interaction frames) a strand is also drawn with fewer joints: on llvmpipe a frame's
/// cost is mostly per line (set-up and the partly covered 4 × 4 blocks of a one-pixel
/// line, not its pixels: at the face demo's interaction density, 16 lines a strand took
/// 36 ms, 8 took 26 ms, 4 took 16 ms, on 2 cores), and a turning head needs the shape of the hair,
/// not its detail. Joints are left out where the strand is straight, not every other one
/// (see [`PREVIEW_SAGITTA`]), so straight runs become one line and curls keep theirs.
/// Opaque lines need no order. Pairs rather than line strips ended by a restart index:
/// Mesa's draw module (llvmpipe) splits a restarted draw into one small draw per strip,
/// and at thousands of strands those draws cost more than the lines themselves; the
/// pixels are the same, since a strip's segments are rasterised as separate lines.
fn strand_segments(curves: &CurveSet, stride: usize) -> Vec<u32> {
    let mut out = Vec::new();
    for s in (0..curves.strand_count()).step_by(stride.max(1)) {
        let start = curves.strand_starts[s] as usize;
        let points = curves.strand(s);
        if points.len() < 2 {
            continue;
        }
        if stride == 1 {
            out.extend((start..start + points.len() - 1).flat_map(|k| [k as u32, k as u32 + 1]));
            continue;
        }
        let mut a = 0;
        while a + 1 < points.len() {
            let b = straight_run(points, a);
            out.extend([(start + a) as u32, (start + b) as u32]);
            a = b;
        }
    }
    out
}

/// How far a left-out joint may lie from the line drawn in its place in an interaction
/// frame, over that line's length: 3 % is a sagitta of a pixel on a 33-pixel line, and a
/// circular arc keeps a line per 14 degrees of turn or so. On the face demo's long hair
/// this draws 30,400 lines where every other joint drew 49,500 (all 16 joints: 99,000),
/// and the crown looks as it does with every joint; drawing every run of four as one
/// line bares the scalp where the strands bend at the roots.
const PREVIEW_SAGITTA: f32 = 0.03;

/// The most joints one interaction-frame line stands for (its length limits how far a
/// slightly bent run drifts from the strand when the hair is seen up close).
const PREVIEW_MAX_RUN: usize = 4;

/// The last joint after `a` that a straight line from `a` may reach, leaving out the
/// joints between: at most [`PREVIEW_MAX_RUN`] on, with every joint left out within
/// [`PREVIEW_SAGITTA`] of the line's length of it. At least `a + 1`.
fn straight_run(points: &[(Vec3, f32)], a: usize) -> usize {
    let mut best = a + 1;
    for b in a + 2..points.len().min(a + PREVIEW_MAX_RUN + 1) {
        let (pa, pb) = (points[a].0, points[b].0);
        let chord = pb - pa;
        let len = chord.length();
        if !(len > 0.0 && len.is_finite()) {
            break;
        }
        let dir = chord / len;
        let straight = points[a + 1..b].iter().all(|&(p, _)| {
            let v = p - pa;
            (v - dir * v.dot(dir)).length() <= PREVIEW_SAGITTA * len
        });
        if !straight {
            break;
        }
        best = b;
    }
    best
}

/// The geometry's address: the key of its cached upload.
fn geometry_key(g: &Geometry) -> usize {
    match g {
        Geometry::Triangles(a) => Arc::as_ptr(a) as *const () as usize,
        Geometry::Spheres(a) => Arc::as_ptr(a) as *const () as usize,
        Geometry::Curves(a) => Arc::as_ptr(a) as *const () as usize,
        Geometry::Custom(a) => Arc::as_ptr(a) as *const () as usize,
    }
}

/// Object-space triangles of a geometry, or nothing to draw (curves are uploaded apart).
fn describe(geometry: &Geometry) -> Option<MeshData> {
    match geometry {
        Geometry::Triangles(m) => Some(MeshData::of_mesh(m)),
        Geometry::Spheres(s) => {
            let mut data = MeshData::default();
            for &(c, r) in &s.spheres {
                data.push_sphere(c, r);
            }
            Some(data)
        }
        Geometry::Custom(c) => c.tessellate().map(|m| MeshData::of_mesh(&m)),
        Geometry::Curves(_) => None,
    }
}

/// The OpenGL preview renderer (`"gl-preview"`): every instance of the flat scene
/// rasterised with its world matrix (triangles as given, spheres as 32 × 16 UV spheres,
/// custom geometry through `tessellate()` and skipped without one, curves as opaque
/// one-pixel lines in their strand colours — every ⌈1/`hair_density`⌉-th strand, and below
/// full density with its straight runs of up to four segments drawn as one line, see
/// [`RenderOptions::hair_density`](grsh_engine::RenderOptions::hair_density)), no
/// back-face culling (negative scales flip winding, as the seed noted), lit by
/// `ambient·kd + Σ lights colour·att(d)·kd·|N·L|` (two-sided, no specular, no shadows)
/// over the ray tracer's sky.
///
/// It draws on the calling thread's shared context ([`crate::context::thread_context`])
/// and keeps, per thread, its programs, the framebuffer and each prototype's upload
/// (keyed by the geometry's `Arc`, dropped when a frame no longer uses it). So the
/// renderer is `Send + Sync` and a window that turns a scene re-renders it without
/// compiling or uploading anything: only the draw and the readback remain. One sample
/// per pixel, whatever the job's options ask.
///
/// How the curves' lines are drawn is its parameter `strand_lines`: by default
/// (`"auto"`) as `GL_LINES` on a GPU and on the CPU ([`crate::strand_raster`]) where the
/// GL device is Mesa's software rasteriser, which draws many short lines slowly (the same
/// pixels, up to the GL's rounding, in a fifth of the time on the face demo's dragging
/// frame); `"gl"` or `"cpu"` choose one whatever the device. A frame whose lines would not
/// fit the memory budget on the CPU (they are all projected at once) is drawn by the GL.
#[derive(Clone, Debug)]
pub struct PreviewRenderer {
    specs: Vec<ParamSpec>,
}

impl Default for PreviewRenderer {
    fn default() -> Self {
        PreviewRenderer {
            specs: vec![ParamSpec::optional(
                "strand_lines",
                ParamValue::Text("auto".into()),
                "who draws the hair's lines: \"gl\" (GL_LINES), \"cpu\" (stepped on the CPU's cores, merged by depth) or \"auto\" (the CPU where the GL device is the llvmpipe software rasteriser, which draws many short lines slowly; the GL on a GPU)",
            )],
        }
    }
}

/// Who rasterises the preview's curves (the renderer's `strand_lines`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StrandLines {
    /// The CPU on a software GL device, the GL on a GPU.
    #[default]
    Auto,
    /// `GL_LINES`, whatever the device.
    Gl,
    /// The CPU, whatever the device: stepped along each line with all cores and merged
    /// into the image, nearest fragment first, as the framebuffer is read back.
    Cpu,
}

impl StrandLines {
    pub const NAMES: [&'static str; 3] = ["auto", "gl", "cpu"];

    /// The stage parameter `strand_lines`, or an error naming the choices.
    pub fn from_param(params: &StageParams) -> Result<StrandLines> {
        let name = params.text("strand_lines")?;
        StrandLines::from_name(name).ok_or_else(|| {
            EngineError::Param(format!(
                "`strand_lines` must be one of {}, got {name:?}",
                StrandLines::NAMES.map(|n| format!("\"{n}\"")).join(", ")
            ))
        })
    }

    pub fn from_name(name: &str) -> Option<StrandLines> {
        match name {
            "auto" => Some(StrandLines::Auto),
            "gl" => Some(StrandLines::Gl),
            "cpu" => Some(StrandLines::Cpu),
            _ => None,
        }
    }
}

impl Renderer for PreviewRenderer {
    fn name(&self) -> &str {
        "gl-preview"
    }
    fn summary(&self) -> &str {
        "OpenGL rasteriser: two-sided Lambert surfaces, hair as unlit lines at the frame's density"
    }

    fn params(&self) -> &[ParamSpec] {
        &self.specs
    }

    fn render(&self, job: &RenderJob<'_>, rctx: &RenderContext<'_>) -> Result<RenderOutput> {
        job.camera.validate().map_err(EngineError::InvalidScene)?;
        let strands = StrandLines::from_param(rctx.params)?;
        // Fails early, with the engine's message, for sizes no image can have.
        Image::try_new(job.width, job.height)?;
        let build_start = Instant::now();
        let ctx = crate::context::thread_context()?;
        STATE.with(|cell| {
            let mut slot = cell.borrow_mut();
            if slot.is_none() {
                *slot = Some(PreviewState::new(ctx)?);
            }
            let cpu = match strands {
                StrandLines::Auto => ctx.is_software(),
                StrandLines::Gl => false,
                StrandLines::Cpu => true,
            } && cpu_lines_fit(job);
            slot.as_mut().expect("set above").render(job, rctx, build_start, cpu)
        })
    }
}

thread_local! {
    static STATE: RefCell<Option<PreviewState>> = const { RefCell::new(None) };
}

/// Whether the CPU's lines for every curve instance of the job fit the memory budget:
/// they hold each segment projected at once (and again in its bands), where `GL_LINES`
/// stream them; a frame past the budget is drawn by the GL.
fn cpu_lines_fit(job: &RenderJob<'_>) -> bool {
    let mut points = 0.0;
    for inst in &job.scene.instances {
        if let Ok(Geometry::Curves(c)) = job.scene.prototypes[inst.prototype].geometry() {
            points += c.points.len() as f64;
        }
    }
    let pixels = f64::from(job.width) * f64::from(job.height);
    grsh_engine::budget::check("", points * crate::strand_raster::BYTES_PER_SEGMENT + pixels * 8.0, "").is_ok()
}

/// What the preview keeps on a thread between frames.
struct PreviewState {
    ctx: &'static GlContext,
    sky: Program<'static>,
    sky_vao: Buffers<'static>,
    mesh: MeshProgram,
    /// The mesh program for scenes with more than [`MAX_UNIFORM_LIGHTS`] lights, made
    /// when one first comes.
    many_lights_mesh: Option<MeshProgram>,
    light_buffer: Buffers<'static>,
    framebuffer: Option<Framebuffer<'static>>,
    cache: HashMap<usize, Cached>,
    frame: u64,
    /// The CPU's lines, kept between frames (a frame-sized buffer costs a page fault per
    /// 4 KiB when it is new); merged into the image as it is read back.
    strand_raster: StrandRaster,
}

impl MeshProgram {
    fn new(ctx: &'static GlContext, storage: bool) -> Result<MeshProgram> {
        let fs = MESH_FS.replace("LIGHTS", if storage { LIGHTS_STORAGE } else { LIGHTS_UNIFORM });
        let program = Program::new(ctx, "preview mesh", MESH_VS, &fs)?;
        Ok(MeshProgram {
            clip_from_object: program.uniform("clip_from_object"),
            world_from_object: program.uniform("world_from_object"),
            normal_to_world: program.uniform("normal_to_world"),
            kd: program.uniform("kd"),
            ambient: program.uniform("ambient"),
            light_count: program.uniform("light_count"),
            program,
            storage,
        })
    }

    /// Where the lights are bound for this program.
    fn light_target(&self) -> u32 {
        if self.storage {
            gl::SHADER_STORAGE_BUFFER
        } else {
            gl::UNIFORM_BUFFER
        }
    }
}

impl PreviewState {
    fn new(ctx: &'static GlContext) -> Result<PreviewState> {
        Ok(PreviewState {
            ctx,
            sky: Program::new(ctx, "sky", FULLSCREEN_VS, SKY_FS)?,
            sky_vao: Buffers::new(ctx, 0)?,
            mesh: MeshProgram::new(ctx, false)?,
            many_lights_mesh: None,
            light_buffer: Buffers::new(ctx, 1)?,
            framebuffer: None,
            cache: HashMap::new(),
            frame: 0,
            strand_raster: StrandRaster::default(),
        })
    }

    /// Renders a frame; `cpu` draws the curves with [`StrandRaster`] rather than `GL_LINES`.
    fn render(
        &mut self,
        job: &RenderJob<'_>,
        rctx: &RenderContext<'_>,
        build_start: Instant,
        cpu: bool,
    ) -> Result<RenderOutput> {
        let ctx = self.ctx;
        let (w, h) = (job.width, job.height);
        if self.framebuffer.as_ref().is_none_or(|fb| (fb.width(), fb.height()) != (w, h)) {
            self.framebuffer = None;
            self.framebuffer = Some(Framebuffer::new(ctx, w, h)?);
        }
        let projection = Projection::new(&job.camera, w, h, DEFAULT_NEAR);
        let clip_from_world = projection.clip_from_world_f64();
        self.frame += 1;
        let frame = self.frame;

        // Lights, three vec4 per light (std140 and std430 lay them out alike), padded
        // to the uniform block's fixed size when they fit it.
        let mut light_data: Vec<[f32; 4]> = job
            .lights
            .iter()
            .flat_map(|l| {
                let p = l.position.as_vec3();
                [
                    [p.x, p.y, p.z, 1.0],
                    [l.colour.x, l.colour.y, l.colour.z, 0.0],
                    [l.falloff[0], l.falloff[1], l.falloff[2], 0.0],
                ]
            })
            .collect();
        let many_lights = job.lights.len() > MAX_UNIFORM_LIGHTS;
        if many_lights && self.many_lights_mesh.is_none() {
            self.many_lights_mesh = Some(MeshProgram::new(ctx, true)?);
        }
        if !many_lights {
            light_data.resize(3 * MAX_UNIFORM_LIGHTS, [0.0; 4]);
        }
        let mesh = if many_lights { self.many_lights_mesh.as_ref().expect("made above") } else { &self.mesh };
        let light_target = mesh.light_target();
        ctx.make_current()?;
        // SAFETY: the context is current; the data outlives the copying call.
        unsafe {
            gl::BindBuffer(light_target, self.light_buffer.buffers[0]);
            let bytes = size_of_val(light_data.as_slice()) as isize;
            gl::BufferData(light_target, bytes, light_data.as_ptr().cast(), gl::STREAM_DRAW);
            gl::BindBuffer(light_target, 0);
        }
        ctx.check_error("uploading lights")?;

        // Prototypes the scene uses, uploaded unless an earlier frame did.
        let scene = job.scene;
        let stride = (1.0 / job.options.hair_density.clamp(1e-6, 1.0)).round().max(1.0) as usize;
        let mut keys = vec![None; scene.prototypes.len()];
        for inst in &scene.instances {
            if keys[inst.prototype].is_some() {
                continue;
            }
            let geometry = scene.prototypes[inst.prototype].geometry()?;
            let key = geometry_key(&geometry);
            // An upload for the other way of drawing curves (a renderer with other
            // `strands` on this thread) is made again.
            if let Some(Cached { gpu: GpuPrototype::Curves { lines, .. }, .. }) = self.cache.get(&key) {
                if matches!(lines, CurveLines::Cpu { .. }) != cpu {
                    self.cache.remove(&key);
                }
            }
            let entry = match self.cache.entry(key) {
                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::hash_map::Entry::Vacant(v) => {
                    let gpu = match &geometry {
                        Geometry::Curves(c) => upload_curves(ctx, c, cpu)?,
                        g => match describe(g) {
                            Some(data) => upload_mesh(ctx, &data)?,
                            None => GpuPrototype::Nothing,
                        },
                    };
                    v.insert(Cached { geometry: geometry.clone(), gpu, frame })
                }
            };
            entry.frame = frame;
            if let (GpuPrototype::Curves { lines, stride: s, count }, Geometry::Curves(c)) = (&mut entry.gpu, &geometry)
            {
                if *s != stride {
                    let indices = strand_segments(c, stride);
                    *count = indices.len();
                    match lines {
                        CurveLines::Gl(lines) => lines.upload_indices(&indices)?,
                        CurveLines::Cpu { segments, .. } => *segments = indices,
                    }
                    *s = stride;
                }
            }
            keys[inst.prototype] = Some(key);
        }
        // Uploads no instance uses any more go now, so memory follows the scene.
        self.cache.retain(|_, c| c.frame == frame);
        let build_seconds = build_start.elapsed().as_secs_f64();

        let trace_start = Instant::now();
        let fb = self.framebuffer.as_ref().expect("made above");
        rctx.progress.start("rasterising", scene.instances.len() as u64);
        fb.clear([0.0, 0.0, 0.0, 1.0])?;
        let mesh = if many_lights { self.many_lights_mesh.as_ref().expect("made above") } else { &self.mesh };
        // Meshes.
        // SAFETY: the context is current; programs and VAOs are alive.
        unsafe {
            common_state();
            gl::Disable(gl::BLEND);
            gl::Enable(gl::DEPTH_TEST);
            gl::DepthFunc(gl::GREATER);
            gl::DepthMask(gl::TRUE);
            gl::UseProgram(mesh.program.id);
            gl::BindBufferBase(light_target, 0, self.light_buffer.buffers[0]);
            gl::Uniform1i(mesh.light_count, job.lights.len() as i32);
            gl::Uniform3f(mesh.ambient, job.ambient.x, job.ambient.y, job.ambient.z);
        }
        ctx.check_error("setting up the preview meshes")?;
        for inst in &scene.instances {
            if rctx.progress.cancelled() {
                return Err(EngineError::Cancelled);
            }
            let Some(key) = keys[inst.prototype] else { continue };
            if let GpuPrototype::Mesh { buffers, count } = &self.cache[&key].gpu {
                let m = inst.world_from_object;
                let normal = DMat3::from_mat4(m).inverse().transpose();
                let normal: Mat3 = if normal.is_finite() { normal.as_mat3() } else { Mat3::ZERO };
                let k = inst.surface_material().kd;
                // SAFETY: the mesh program is in use; the VAO and its index buffer are alive.
                unsafe {
                    gl::UniformMatrix4fv(mesh.clip_from_object, 1, gl::FALSE, mat(clip_from_world * m).as_ptr());
                    gl::UniformMatrix4fv(mesh.world_from_object, 1, gl::FALSE, mat(m).as_ptr());
                    gl::UniformMatrix3fv(mesh.normal_to_world, 1, gl::FALSE, normal.to_cols_array().as_ptr());
                    gl::Uniform3f(mesh.kd, k.x, k.y, k.z);
                    gl::BindVertexArray(buffers.vao);
                    gl::DrawElements(gl::TRIANGLES, *count as i32, gl::UNSIGNED_INT, std::ptr::null());
                }
                rctx.progress.advance(1);
            }
        }
        // SAFETY: the context is current.
        unsafe {
            gl::BindVertexArray(0);
            gl::BindBufferBase(light_target, 0, 0);
            gl::UseProgram(0);
        }
        ctx.check_error("drawing preview meshes")?;

        // Curves: opaque lines in the strand colours.
        let mut strands_drawn = false;
        if cpu {
            self.strand_raster.clear(w, h);
            let mut any = false;
            for inst in &scene.instances {
                let Some(key) = keys[inst.prototype] else { continue };
                let cached = &self.cache[&key];
                if let (
                    GpuPrototype::Curves { lines: CurveLines::Cpu { colours, segments }, .. },
                    Geometry::Curves(c),
                ) = (&cached.gpu, &cached.geometry)
                {
                    if rctx.progress.cancelled() {
                        return Err(EngineError::Cancelled);
                    }
                    let m = (clip_from_world * inst.world_from_object).as_mat4();
                    self.strand_raster.draw(&m, &c.points, colours, segments, DEFAULT_NEAR);
                    any = true;
                    rctx.progress.advance(1);
                }
            }
            self.strand_raster.finish();
            strands_drawn = any;
        } else {
            for inst in &scene.instances {
                let Some(key) = keys[inst.prototype] else { continue };
                if let GpuPrototype::Curves { lines: CurveLines::Gl(lines), count, .. } = &self.cache[&key].gpu {
                    let m = (clip_from_world * inst.world_from_object).as_mat4();
                    fb.bind()?;
                    lines.draw_segments(&m, Blend::Opaque, *count)?;
                    rctx.progress.advance(1);
                }
            }
        }
        // The sky last, where nothing was drawn: the pixels still at the cleared depth (0,
        // the far end of the reversed depth; the full-screen triangle lies at 0 too), so
        // its per-pixel formula runs only where it shows. Everything above is opaque, so
        // the order changes no pixel.
        fb.bind()?;
        // SAFETY: the context is current; the program and its VAO are alive.
        unsafe {
            common_state();
            gl::Enable(gl::DEPTH_TEST);
            gl::DepthFunc(gl::EQUAL);
            gl::DepthMask(gl::FALSE);
            gl::Disable(gl::BLEND);
            gl::UseProgram(self.sky.id);
            gl::UniformMatrix4fv(
                self.sky.uniform("direction_from_clip"),
                1,
                gl::FALSE,
                projection.world_direction_from_clip().to_cols_array().as_ptr(),
            );
            gl::BindVertexArray(self.sky_vao.vao);
            gl::DrawArrays(gl::TRIANGLES, 0, 3);
            gl::BindVertexArray(0);
            gl::UseProgram(0);
            gl::DepthMask(gl::TRUE);
            gl::DepthFunc(gl::GREATER);
        }
        ctx.check_error("drawing the sky")?;
        rctx.progress.finish();
        let over = strands_drawn.then(|| self.strand_raster.keys());
        let image = fb.read_image_over(&job.camera, DEFAULT_NEAR, over)?;
        let stats = RenderStats {
            build_seconds,
            trace_seconds: trace_start.elapsed().as_secs_f64(),
            threads: 1,
            ..Default::default()
        };
        Ok(RenderOutput { image, stats })
    }
}

fn mat(m: DMat4) -> [f32; 16] {
    m.as_mat4().to_cols_array()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uv_sphere_vertices_lie_on_the_sphere_and_triangles_are_not_degenerate() {
        let mut d = MeshData::default();
        d.push_sphere(Vec3::new(1.0, 2.0, 3.0), 2.0);
        for v in &d.vertices {
            let p = Vec3::from_array(v.position);
            assert!(((p - Vec3::new(1.0, 2.0, 3.0)).length() - 2.0).abs() < 1e-5);
        }
        assert_eq!(d.indices.len() as u32, 3 * (2 * SPHERE_SLICES * SPHERE_STACKS - 2 * SPHERE_SLICES));
        for t in d.indices.chunks(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| Vec3::from_array(d.vertices[i as usize].position));
            assert!((b - a).cross(c - a).length() > 1e-6, "degenerate triangle {t:?}");
        }
    }

    fn strand(points: &[Vec3]) -> Vec<(Vec3, f32)> {
        points.iter().map(|&p| (p, 0.01)).collect()
    }

    /// The lines `strand_segments` draws a strand with below full density, as joint runs.
    fn runs(points: &[(Vec3, f32)]) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let mut a = 0;
        while a + 1 < points.len() {
            let b = straight_run(points, a);
            out.push((a, b));
            a = b;
        }
        out
    }

    #[test]
    fn interaction_lines_merge_a_straight_strand_four_joints_at_a_time() {
        let points = strand(&(0..17).map(|k| Vec3::new(0.0, -0.1 * k as f32, 0.0)).collect::<Vec<_>>());
        assert_eq!(runs(&points), [(0, 4), (4, 8), (8, 12), (12, 16)]);
    }

    #[test]
    fn interaction_lines_keep_every_joint_of_a_tight_curl() {
        // A circle in 16 segments turns 22.5 degrees a joint: far beyond the sagitta.
        let points: Vec<Vec3> = (0..17)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 16.0;
                Vec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let points = strand(&points);
        assert_eq!(runs(&points), (0..16).map(|k| (k, k + 1)).collect::<Vec<_>>());
    }

    #[test]
    fn interaction_lines_stay_within_the_sagitta_of_every_joint_they_leave_out() {
        // A gentle bend, a right-angled kink at joint 11 and a repeated point after it:
        // each line reaches as far as it may, and never past a joint that lies off it.
        let mut points: Vec<Vec3> = (0..12).map(|k| Vec3::new(0.002 * (k * k) as f32, -0.1 * k as f32, 0.0)).collect();
        points.push(points[11] + Vec3::new(0.3, 0.0, 0.0));
        points.push(points[12]);
        points.push(points[12] + Vec3::new(0.3, 0.0, 0.0));
        let points = strand(&points);
        let runs = runs(&points);
        assert_eq!(runs.first().map(|r| r.0), Some(0));
        assert_eq!(runs.last().map(|r| r.1), Some(points.len() - 1));
        for w in runs.windows(2) {
            assert_eq!(w[0].1, w[1].0, "the lines join up");
        }
        for &(a, b) in &runs {
            assert!(b > a && b - a <= PREVIEW_MAX_RUN);
            let (pa, pb) = (points[a].0, points[b].0);
            let dir = (pb - pa).normalize();
            for &(p, _) in &points[a + 1..b] {
                let v = p - pa;
                assert!((v - dir * v.dot(dir)).length() <= PREVIEW_SAGITTA * (pb - pa).length() + 1e-6);
            }
        }
        assert!(runs.len() < points.len() - 1, "the straight part is merged: {runs:?}");
        assert!(runs.iter().any(|&(_, b)| b == 11), "the kink at joint 11 is kept: {runs:?}");
    }

    #[test]
    fn background_matches_the_ray_tracers_formula() {
        assert_eq!(background(Vec3::X), Vec3::new(0.78, 0.84, 0.92));
        assert!((background(Vec3::Y) - Vec3::new(0.16, 0.27, 0.52)).length() < 1e-6);
        assert!((background(-Vec3::Y) - Vec3::new(0.32, 0.30, 0.30)).length() < 1e-6);
    }
}
