//! The seed's pixel-blending hair pass.
//!
//! The original (`Gr_GLPrepareHair`, `DrawHairSegs`) cut each lit strand into segments,
//! sorted them by depth with `qsort`, put the depth buffer in read-only mode, turned on
//! blending and drew the segments back to front, so that a hair thinner than a pixel
//! covers it by about its alpha; `NO_PIXEL_BLEND` drew them as plain opaque lines instead.
//! This pass does the same on a headless context, over an optional background image
//! (colour and depth, e.g. the ray-traced head) so that hair behind opaque geometry is
//! hidden and hair in front of it is blended.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use grsh_engine::budget;
use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::occlusion::DepthBlocks;
use grsh_engine::{Camera, Image, Result, MAX_GPU_LIGHTS, MAX_GPU_MATERIALS};
use rayon::prelude::*;

use crate::context::{backend_error, Buffers, Framebuffer, GlContext, Program, Texture};
use crate::projection::{Projection, DEFAULT_NEAR};

/// The hair pass draws the engine's lit strands as they are (no copy).
pub use grsh_engine::LitStrands as HairStrands;

/// Checks strands before they reach the GL.
fn validate(strands: &HairStrands) -> Result<()> {
    strands.check().map_err(|m| backend_error(format!("hair strands: {m}")))
}

/// Whether point `p` starts a segment (is followed by another point of its strand), as a
/// per-point table.
/// Per point, 1 where it is its strand's first point, 2 where its last (3 for both).
fn strand_ends(strands: &HairStrands) -> Vec<u32> {
    let mut ends = vec![0u32; strands.points.len()];
    for i in 0..strands.strand_count() {
        let r = strands.strand_range(i);
        if let (Some(first), Some(last)) = (ends.get_mut(r.start), r.end.checked_sub(1)) {
            *first |= 1;
            if let Some(e) = ends.get_mut(last) {
                *e |= 2;
            }
        }
    }
    ends
}

fn segment_starts(strands: &HairStrands) -> Vec<bool> {
    let mut starts = vec![false; strands.points.len()];
    for i in 0..strands.strand_count() {
        let r = strands.strand_range(i);
        if r.len() >= 2 {
            starts[r.start..r.end - 1].fill(true);
        }
    }
    starts
}

/// What the hair pass measured, in seconds (wall time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HairTimings {
    /// Computing segment depths and sorting them back to front (CPU).
    pub sort_seconds: f64,
    /// Building the index list and handing vertices, indices and the background to the GL.
    pub upload_seconds: f64,
    /// Drawing the background and the lines, until the GL finished (`glFinish`).
    pub draw_seconds: f64,
    /// Shading strand points on the GPU (the fibre model), until the GL finished; 0
    /// when the strands came shaded.
    pub shade_seconds: f64,
    /// `glReadPixels` of colour and depth and their conversion to an engine image.
    pub readback_seconds: f64,
    /// Segments drawn.
    pub segments: u64,
}

impl HairTimings {
    pub fn total_seconds(&self) -> f64 {
        self.sort_seconds + self.upload_seconds + self.shade_seconds + self.draw_seconds + self.readback_seconds
    }

    /// Segments drawn per second of drawing.
    pub fn segments_per_second(&self) -> f64 {
        if self.draw_seconds > 0.0 {
            self.segments as f64 / self.draw_seconds
        } else {
            0.0
        }
    }
}

/// What the hair pass draws.
#[derive(Clone, Copy, Debug)]
pub struct HairInput<'a> {
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub strands: &'a HairStrands,
    /// Colour and depth (engine convention) to composite over; its size must be
    /// `width` × `height`. Without one the hair is drawn over black at infinite depth.
    pub background: Option<&'a Image>,
}

/// A finished hair frame.
#[derive(Clone, Debug)]
pub struct HairOutput {
    /// Colour as read back (`byte / 255`, linear) and depth (engine convention): the
    /// background's depth where the hair blends, the hair's where it is opaque.
    pub image: Image,
    pub timings: HairTimings,
}

const LINE_VS: &str = r#"#version 450 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec4 colour;
uniform mat4 clip_from_world;
uniform float opaque;
out vec4 v_colour;
void main() {
    gl_Position = clip_from_world * vec4(position, 1.0);
    v_colour = vec4(colour.rgb, mix(colour.a, 1.0, opaque));
}
"#;

const LINE_FS: &str = r#"#version 450 core
in vec4 v_colour;
out vec4 frag;
void main() {
    frag = v_colour;
}
"#;

/// Strands with width: each sorted segment is a screen-aligned ribbon expanded here from
/// `gl_VertexID` alone (six vertices, two triangles, per segment), reading the points,
/// colours, radii and the sorted segment list from storage buffers, so that the upload is
/// the strands themselves plus one index per segment rather than CPU-side quads. The
/// ribbon is the projected diameter wide (at least a pixel) plus half a pixel each side
/// for the edge filter (see `COVERAGE`), so a strand thinner than a pixel covers the
/// right fraction of the pixels it crosses. Used when some strands are too wide for the wide lines.
const RIBBON_VS: &str = r#"#version 450 core
layout(std430, binding = 0) readonly buffer Points { float pos[]; };
layout(std430, binding = 1) readonly buffer Colours { vec4 col[]; };
layout(std430, binding = 2) readonly buffer Radii { float rad[]; };
layout(std430, binding = 3) readonly buffer Order { uint seg[]; };
layout(std430, binding = 9) readonly buffer Quarters { uvec4 quarters[]; };
layout(std430, binding = 10) readonly buffer Ends { uint ends[]; };
uniform mat4 clip_from_world;
uniform vec2 viewport;
uniform float pixels_per_unit;
uniform float opaque;
uniform vec3 eye;
out vec4 v_colour;
flat out uvec4 v_q;
noperspective out float v_across;
noperspective out float v_half;
flat out float v_hsign;
HSIGN
// The points buffer starts with one unused point (see `RibbonDrawer::upload_strands`).
vec3 P(uint i) { uint k = 3u * (i + 1u); return vec3(pos[k], pos[k + 1u], pos[k + 2u]); }
void main() {
    uint s = uint(gl_VertexID) / 6u;
    uint c = uint(gl_VertexID) % 6u;
    // Corners (end, side): (0,-) (1,-) (1,+) | (0,-) (1,+) (0,+).
    uint end = (c == 1u || c == 2u || c == 4u) ? 1u : 0u;
    float side = (c == 2u || c == 4u || c == 5u) ? 1.0 : -1.0;
    uint i0 = seg[s];
    uint i = i0 + end;
    vec4 a = clip_from_world * vec4(P(i0), 1.0);
    vec4 b = clip_from_world * vec4(P(i0 + 1u), 1.0);
    vec4 me = end == 1u ? b : a;
    v_colour = vec4(col[i].rgb, mix(col[i].a, 1.0, opaque));
    // The segment's first point's quarters at all six corners, so that both triangles
    // get the same flat values.
#if QUARTERS
    v_q = quarters[i0];
#else
    v_q = uvec4(0u);
#endif
    v_across = 0.0;
    v_half = 0.0;
    v_hsign = 1.0;
    // A segment reaching behind the eye is left out (the lines were clipped; hair that
    // close to the eye is rare and would be a blur of one strand).
    if (a.w <= 1e-6 || b.w <= 1e-6) {
        gl_Position = vec4(0.0, 0.0, -2.0, 1.0);
        return;
    }
    vec2 d = (b.xy / b.w - a.xy / a.w) * viewport;
    float len = length(d);
    vec2 dir = len > 1e-6 ? d / len : vec2(1.0, 0.0);
    vec2 nrm = vec2(-dir.y, dir.x);
    float width = 2.0 * rad[i] * pixels_per_unit / me.w;
    float extent = 0.5 * max(width, 1.0) + 0.5;
    // Where the strand goes on past this end, the corner lies on the bisector of the two
    // segments' normals (a mitre), as far out as keeps it `extent` from this segment's
    // centre line: the next segment's ribbon computes the same corner (the same point's
    // width), so the two meet edge to edge. Square ends would leave a wedge uncovered on
    // the outside of every bend, which shows once strands are a few pixels wide (a grid
    // of holes along rows of joints in a supersampled frame). `ends` marks a strand's
    // first point (1) and last (2); bends sharper than 120° keep the square end.
    vec2 offset = nrm;
    bool goes_on = (ends[i] & (end == 1u ? 2u : 1u)) == 0u;
    if (goes_on) {
        vec4 c = clip_from_world * vec4(P(end == 1u ? i + 1u : i - 1u), 1.0);
        if (c.w > 1e-6) {
            vec2 d2 = end == 1u ? (c.xy / c.w - b.xy / b.w) * viewport : (a.xy / a.w - c.xy / c.w) * viewport;
            float l2 = length(d2);
            vec2 m = nrm + (l2 > 1e-6 ? vec2(-d2.y, d2.x) / l2 : nrm);
            float ml = length(m);
            float cosine = ml > 1e-3 ? dot(m / ml, nrm) : 0.0;
            if (cosine > 0.5) {
                offset = m / ml / cosine;
            }
        }
    }
    gl_Position = me + vec4(offset * (side * extent) * 2.0 / viewport * me.w, 0.0, 0.0);
    v_across = side * extent;
    v_half = 0.5 * width;
    v_hsign = across_sign(P(i0), P(i0 + 1u), rad[i], b, nrm);
}
"#;

/// Coverage of the pixel by the strand, from the distance to its centre line (a box
/// filter one pixel wide), times the sub-pixel width factor. Coverage is alpha even for
/// opaque strands (`blend = false` forces only the strand's own alpha to 1): dropping
/// what covers less than half a pixel would lose every strand thinner than that.
const RIBBON_FS: &str = r#"#version 450 core
in vec4 v_colour;
flat in uvec4 v_q;
noperspective in float v_across;
noperspective in float v_half;
flat in float v_hsign;
out vec4 frag;
COVERAGE
void main() {
    float coverage = covered(v_across, v_half);
    // Nothing covered writes nothing (opaque strands write depth).
    if (coverage <= 0.0) {
        discard;
    }
#if QUARTERS
    vec3 rgb = v_colour.rgb * seen_part(v_across, v_half, v_hsign, v_q);
#else
    vec3 rgb = v_colour.rgb;
#endif
    frag = vec4(rgb, v_colour.a * coverage);
}
"#;

/// Strands with width as wide `GL_LINES` over the shared points, the cheaper way to draw
/// the same coverage as the ribbons when every strand is at most a few pixels wide: one
/// line primitive and two shared vertices per segment, where a ribbon is two triangles and
/// six vertices (on llvmpipe the ribbons made the face demo's draw three times slower than
/// the seed's lines). The line is drawn wide enough (`glLineWidth`, the same for the whole
/// frame) to hold nearly every strand's filtered footprint, and the fragment shader keeps
/// only the coverage (`COVERAGE`). A non-smooth wide line spans its width along the minor
/// axis (in the column of an x-major line), so the coverage is measured along that axis
/// too: the strand's width there is its projected diameter over the cosine of its angle
/// to the major axis, and its box-filtered coverage of the column's pixels sums to that,
/// the strand's area in the column, at any sub-pixel position. The centre line reaches the fragments as
/// the provoking (second) vertex's flat outputs, computed there from the segment's two
/// points; attribute 0 is the previous point (the points buffer read one point earlier).
const AA_LINE_VS: &str = r#"#version 450 core
layout(location = 0) in vec3 previous;
layout(location = 1) in vec3 position;
layout(location = 2) in vec4 colour;
layout(location = 3) in float radius;
// The GPU fibre model's colour in each quarter of the fibre's width over its averaged
// colour (`colour`), packed (see `unpack_quarter`); unused for other colours.
layout(location = 4) in uvec4 quarters;
uniform mat4 clip_from_world;
uniform vec2 viewport;
uniform float pixels_per_unit;
uniform float opaque;
uniform vec3 eye;
out vec4 v_colour;
flat out uvec4 v_q;
noperspective out float v_half;
flat out vec2 v_origin;
flat out vec2 v_normal;
flat out float v_hsign;
HSIGN
void main() {
    vec4 a = clip_from_world * vec4(previous, 1.0);
    vec4 b = clip_from_world * vec4(position, 1.0);
    gl_Position = b;
    v_colour = vec4(colour.rgb, mix(colour.a, 1.0, opaque));
#if QUARTERS
    v_q = quarters;
#else
    v_q = uvec4(0u);
#endif
    float width = b.w > 1e-6 ? 2.0 * radius * pixels_per_unit / b.w : 0.0;
    v_half = 0.5 * width;
    // The previous point behind the eye: its direction from the part in front.
    if (a.w < 1e-6 && b.w > 1e-6) {
        a = mix(a, b, (1e-6 - a.w) / (b.w - a.w));
    }
    vec2 sa = (a.xy / max(a.w, 1e-6) * 0.5 + 0.5) * viewport;
    vec2 sb = (b.xy / max(b.w, 1e-6) * 0.5 + 0.5) * viewport;
    vec2 d = sb - sa;
    float len = length(d);
    vec2 dir = len > 1e-6 ? d / len : vec2(1.0, 0.0);
    v_origin = sb;
    v_normal = vec2(-dir.y, dir.x);
    v_hsign = across_sign(previous, position, radius, b, v_normal);
}
"#;

const AA_LINE_FS: &str = r#"#version 450 core
in vec4 v_colour;
flat in uvec4 v_q;
noperspective in float v_half;
flat in vec2 v_origin;
flat in vec2 v_normal;
flat in float v_hsign;
out vec4 frag;
COVERAGE
void main() {
    // Distance and half width along the minor axis: the perpendicular ones over the
    // cosine of the angle to the major axis (the normal's larger component).
    float minor = max(abs(v_normal.x), abs(v_normal.y));
    float across = dot(gl_FragCoord.xy - v_origin, v_normal) / minor;
    float half_width = v_half / minor;
    float coverage = covered(across, half_width);
    if (coverage <= 0.0) {
        discard;
    }
#if QUARTERS
    vec3 rgb = v_colour.rgb * seen_part(across, half_width, v_hsign, v_q);
#else
    vec3 rgb = v_colour.rgb;
#endif
    frag = vec4(rgb, v_colour.a * coverage);
}
"#;

/// The widest `glLineWidth` the wide-line path uses; a frame whose strands need wider
/// lines is drawn as ribbons, whose fragments follow each strand's own width instead of
/// the widest one's.
const MAX_AA_LINE_WIDTH: f32 = 8.0;

/// The coverage of a pixel whose centre lies `d` pixels from a strand's centre line, the
/// strand `half_width` pixels wide each side: the overlap of the pixel's one-pixel box
/// across the line with the strand, which is what a box pixel filter (the path tracer's,
/// Mitsuba's) gives. It sums to the strand's width over the pixels across it wherever the
/// centre falls, and it is continuous in the strand's position, so a moving or tilted
/// strand fades from pixel to pixel without steps. It once spread strands thinner than a
/// pixel as a one-pixel tent, which moves a column's centroid exactly with the centre
/// line but blurs every fibre over two pixels: next to Mitsuba's lock of hair
/// (`tests/pbr_reference.rs`) the box is closer per pixel (rel_mae 0.315 against 0.330
/// with the quarters of `seen_part`, 0.370 against 0.378 without). Zero beyond
/// `half_width + 0.5`.
const COVERAGE: &str = r#"QUARTER_PACKING
float covered(float d, float half_width) {
    return clamp(min(d + half_width, 0.5) - max(d - half_width, -0.5), 0.0, 1.0);
}
// The colour of the part of the fibre the pixel covers, over the fibre's averaged colour:
// the pixel whose centre lies `d` from the centre line sees the offsets h (-1 to 1 across
// the fibre, `sign` saying which way h grows on screen) between its box's edges, and the
// fibre's colour is given per quarter of h (`c0` at h in [-1, -1/2] ... `c3` at
// [1/2, 1]), each weighed by how much of it the pixel sees. A pixel that sees the whole
// fibre gets the quarters' mean, 1. The quarters come packed, one `uint` each (see
// `unpack_quarter`).
vec3 seen_part(float d, float half_width, float sign, uvec4 q) {
    vec3 c0 = unpack_quarter(q.x);
    vec3 c1 = unpack_quarter(q.y);
    vec3 c2 = unpack_quarter(q.z);
    vec3 c3 = unpack_quarter(q.w);
    float inv = 1.0 / max(half_width, 1e-6);
    float a = clamp((d - 0.5) * inv, -1.0, 1.0) * sign;
    float b = clamp((d + 0.5) * inv, -1.0, 1.0) * sign;
    float lo = min(a, b);
    float hi = max(a, b);
    vec4 w = max(min(vec4(hi), vec4(-0.5, 0.0, 0.5, 1.0)) - max(vec4(lo), vec4(-1.0, -0.5, 0.0, 0.5)), vec4(0.0));
    float total = w.x + w.y + w.z + w.w;
    return total > 1e-6 ? (c0 * w.x + c1 * w.y + c2 * w.z + c3 * w.w) / total : 0.25 * (c0 + c1 + c2 + c3);
}"#;

/// Which way the fibre's across offset h grows on screen, for `seen_part`: the GPU fibre
/// model gives h > 0 on the side of `t × v` (tangent from `p0` to `p1`, `v` towards the
/// eye), and this projects that direction at `p1` (clip position `c1`) to see whether it
/// points along the screen normal `normal` (+1) or against it (-1).
const HSIGN: &str = r#"float across_sign(vec3 p0, vec3 p1, float radius, vec4 c1, vec2 normal) {
    vec3 side = cross(p1 - p0, eye - p1);
    float len = length(side);
    if (len < 1e-12 || c1.w <= 1e-6) {
        return 1.0;
    }
    vec3 q = p1 + side / len * max(radius, 1e-4 * length(eye - p1));
    vec4 cq = clip_from_world * vec4(q, 1.0);
    if (cq.w <= 1e-6) {
        return 1.0;
    }
    vec2 s = (cq.xy / cq.w - c1.xy / c1.w) * viewport;
    return dot(s, normal) >= 0.0 ? 1.0 : -1.0;
}"#;

/// A triangle that covers the viewport, from `gl_VertexID` alone.
pub(crate) const FULLSCREEN_VS: &str = r#"#version 450 core
out vec2 ndc;
void main() {
    vec2 p = vec2(gl_VertexID == 1 ? 3.0 : -1.0, gl_VertexID == 2 ? 3.0 : -1.0);
    ndc = p;
    gl_Position = vec4(p, 0.0, 1.0);
}
"#;

/// Copies the background texel of each pixel and its window depth (computed on the CPU
/// from the engine depth with the same projection, see `projection.rs`) into the
/// framebuffer. Textures hold row 0 at the top, so rows are flipped here.
const BACKGROUND_FS: &str = r#"#version 450 core
layout(binding = 0) uniform sampler2D colour_tex;
layout(binding = 1) uniform sampler2D depth_tex;
uniform int scale;
out vec4 frag;
ivec2 size;
// The window depth of image pixel `g` (GL rows, bottom up), clamped to the image.
float depth_at(ivec2 g) {
    g = clamp(g, ivec2(0), size - 1);
    return texelFetch(depth_tex, ivec2(g.x, size.y - 1 - g.y), 0).r;
}
void main() {
    size = textureSize(colour_tex, 0);
    // A supersampled framebuffer is `scale` times the image on a side: each of its pixels
    // takes the colour of the image pixel it lies in.
    ivec2 p = ivec2(gl_FragCoord.xy) / scale;
    frag = vec4(texelFetch(colour_tex, ivec2(p.x, size.y - 1 - p.y), 0).rgb, 1.0);
    float d = depth_at(p);
    if (scale > 1) {
        // Its depth is interpolated between the four image pixels around it where they
        // lie on one smooth surface (within 3 % of each other; 0 is nothing drawn):
        // with the pixel's one depth a strand lying on a sloping surface would be hidden
        // in the same part of every pixel, a grid of holes at the image's pixel pitch.
        vec2 s = gl_FragCoord.xy / float(scale) - 0.5;
        ivec2 b = ivec2(floor(s));
        vec2 f = s - vec2(b);
        float d00 = depth_at(b);
        float d10 = depth_at(b + ivec2(1, 0));
        float d01 = depth_at(b + ivec2(0, 1));
        float d11 = depth_at(b + ivec2(1, 1));
        float lo = min(min(d00, d10), min(d01, d11));
        float hi = max(max(d00, d10), max(d01, d11));
        if (lo > 0.0 && hi <= lo * 1.03) {
            d = mix(mix(d00, d10, f.x), mix(d01, d11, f.x), f.y);
        }
    }
    gl_FragDepth = d;
}
"#;

/// Sets the state every pass here assumes: reversed `[0, 1]` depth, no culling.
pub(crate) fn common_state() {
    // SAFETY: the caller made a context current.
    unsafe {
        gl::ClipControl(gl::LOWER_LEFT, gl::ZERO_TO_ONE);
        gl::Disable(gl::CULL_FACE);
        gl::Disable(gl::SCISSOR_TEST);
        gl::Disable(gl::STENCIL_TEST);
        gl::Disable(gl::MULTISAMPLE);
        gl::Disable(gl::LINE_SMOOTH);
        gl::LineWidth(1.0);
        gl::DepthRange(0.0, 1.0);
    }
}

/// Draws polylines with per-point colour: the hair pass's lines and the preview's curves.
pub(crate) struct LineDrawer<'c> {
    ctx: &'c GlContext,
    program: Program<'c>,
    buffers: Buffers<'c>,
    clip_from_world: i32,
    opaque: i32,
}

/// How a [`LineDrawer`] blends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Blend {
    /// `SRC_ALPHA, ONE_MINUS_SRC_ALPHA`, depth test on, depth writes off.
    Alpha,
    /// Alpha forced to 1, no blending, depth writes on.
    Opaque,
}

impl<'c> LineDrawer<'c> {
    pub fn new(ctx: &'c GlContext) -> Result<LineDrawer<'c>> {
        let program = Program::new(ctx, "hair line", LINE_VS, LINE_FS)?;
        let buffers = Buffers::new(ctx, 3)?;
        let clip_from_world = program.uniform("clip_from_world");
        let opaque = program.uniform("opaque");
        // SAFETY: the context is current (Program::new made it so); the buffers are ours.
        unsafe {
            gl::BindVertexArray(buffers.vao);
            gl::BindBuffer(gl::ARRAY_BUFFER, buffers.buffers[0]);
            gl::VertexAttribPointer(0, 3, gl::FLOAT, gl::FALSE, 12, std::ptr::null());
            gl::EnableVertexAttribArray(0);
            gl::BindBuffer(gl::ARRAY_BUFFER, buffers.buffers[1]);
            gl::VertexAttribPointer(1, 4, gl::FLOAT, gl::FALSE, 16, std::ptr::null());
            gl::EnableVertexAttribArray(1);
            gl::BindBuffer(gl::ELEMENT_ARRAY_BUFFER, buffers.buffers[2]);
            gl::BindVertexArray(0);
        }
        ctx.check_error("setting up the line buffers")?;
        Ok(LineDrawer { ctx, program, buffers, clip_from_world, opaque })
    }

    /// Hands the points and colours to the GL.
    pub fn upload_vertices(&self, points: &[Vec3], colours: &[[f32; 4]]) -> Result<()> {
        self.ctx.make_current()?;
        // SAFETY: the context is current; the slices outlive the calls, which copy them;
        // glam's Vec3 is three packed f32s.
        unsafe {
            gl::BindBuffer(gl::ARRAY_BUFFER, self.buffers.buffers[0]);
            gl::BufferData(gl::ARRAY_BUFFER, size_of_val(points) as isize, points.as_ptr().cast(), gl::STREAM_DRAW);
            gl::BindBuffer(gl::ARRAY_BUFFER, self.buffers.buffers[1]);
            gl::BufferData(gl::ARRAY_BUFFER, size_of_val(colours) as isize, colours.as_ptr().cast(), gl::STREAM_DRAW);
            gl::BindBuffer(gl::ARRAY_BUFFER, 0);
        }
        self.ctx.check_error("uploading hair vertices")
    }

    /// Hands the segment index pairs to the GL.
    pub fn upload_indices(&self, indices: &[u32]) -> Result<()> {
        self.ctx.make_current()?;
        // SAFETY: the context is current; the VAO records the element buffer binding.
        unsafe {
            gl::BindVertexArray(self.buffers.vao);
            gl::BufferData(
                gl::ELEMENT_ARRAY_BUFFER,
                size_of_val(indices) as isize,
                indices.as_ptr().cast(),
                gl::STREAM_DRAW,
            );
            gl::BindVertexArray(0);
        }
        self.ctx.check_error("uploading hair segment indices")
    }

    fn begin(&self, clip_from_world: &Mat4, blend: Blend) {
        // SAFETY: the caller made the context current; the program and VAO are alive.
        unsafe {
            common_state();
            gl::UseProgram(self.program.id);
            gl::UniformMatrix4fv(self.clip_from_world, 1, gl::FALSE, clip_from_world.to_cols_array().as_ptr());
            gl::Enable(gl::DEPTH_TEST);
            gl::DepthFunc(gl::GREATER);
            match blend {
                Blend::Alpha => {
                    gl::Uniform1f(self.opaque, 0.0);
                    gl::DepthMask(gl::FALSE);
                    gl::Enable(gl::BLEND);
                    gl::BlendEquation(gl::FUNC_ADD);
                    gl::BlendFunc(gl::SRC_ALPHA, gl::ONE_MINUS_SRC_ALPHA);
                }
                Blend::Opaque => {
                    gl::Uniform1f(self.opaque, 1.0);
                    gl::DepthMask(gl::TRUE);
                    gl::Disable(gl::BLEND);
                }
            }
            gl::BindVertexArray(self.buffers.vao);
        }
    }

    fn end(&self) {
        // SAFETY: the caller made the context current.
        unsafe {
            gl::BindVertexArray(0);
            gl::UseProgram(0);
            gl::Disable(gl::BLEND);
            gl::DepthMask(gl::TRUE);
        }
    }

    /// Draws `count` indices (pairs) from the uploaded index buffer as `GL_LINES`.
    pub fn draw_segments(&self, clip_from_world: &Mat4, blend: Blend, count: usize) -> Result<()> {
        self.ctx.make_current()?;
        self.begin(clip_from_world, blend);
        // SAFETY: the index buffer holds `count` u32 indices into the uploaded vertices.
        unsafe { gl::DrawElements(gl::LINES, count as i32, gl::UNSIGNED_INT, std::ptr::null()) };
        self.end();
        self.ctx.check_error("drawing hair segments")
    }
}

/// Storage buffer bindings shared by the ribbon and fibre programs.
const POINTS: usize = 0;
const COLOURS: usize = 1;
const RADII: usize = 2;
const ORDER: usize = 3;
const MATERIALS: usize = 4;
const TRANSMITTANCE: usize = 5;
const SHADED: usize = 6;
/// Not a storage buffer: the segments' index pairs for the wide lines.
const INDICES: usize = 7;
/// The points the fibre pass shades: those of the segments drawn.
const SHADE_LIST: usize = 8;
/// The buffer textures the fibre shading pass reads (`fibre.glsl`): sampler, buffer and
/// texel format, one texture unit each from 0. With storage buffers read instead, the
/// pass on `hair_pass_speed`'s 850k points took 191–260 ms against 143–177 (best of 15
/// frames, three rounds, llvmpipe on 2 cores).
const FIBRE_TEXELS: [(&str, usize, u32); 5] = [
    ("point_texels", POINTS, gl::RGB32F),
    ("sigma_texels", COLOURS, gl::RGBA32F),
    ("material_texels", MATERIALS, gl::R32UI),
    ("transmittance_texels", TRANSMITTANCE, gl::R32UI),
    ("list_texels", SHADE_LIST, gl::R32UI),
];
/// The GPU fibre model's colour per quarter of each fibre's width over its averaged
/// colour (four RGB ratios a point).
const SHADED_BINS: usize = 9;
/// Per point, whether it starts (1) or ends (2) its strand: where ribbons join.
const ENDS: usize = 10;

/// What the GPU shading wrote for each point (its colour averaged across the fibre and its
/// packed quarters), read in place: both buffers stay mapped for reading until this is
/// dropped. Nothing may use the two buffers meanwhile; the CPU's lines only read them.
pub(crate) struct Shaded<'c> {
    ctx: &'c GlContext,
    /// The two buffers, and whether each is mapped.
    buffers: [(u32, bool); 2],
    colours: &'c [[f32; 4]],
    quarters: &'c [[u32; 4]],
}

impl Shaded<'_> {
    /// Each point's colour averaged across the fibre; borrowed from `self`, so that no
    /// slice of the mapping outlives it.
    pub fn colours(&self) -> &[[f32; 4]] {
        self.colours
    }

    /// Each point's packed quarters, borrowed as [`Shaded::colours`].
    pub fn quarters(&self) -> &[[u32; 4]] {
        self.quarters
    }
}

impl Drop for Shaded<'_> {
    fn drop(&mut self) {
        if !self.buffers.iter().any(|b| b.1) || self.ctx.make_current().is_err() {
            return;
        }
        // SAFETY: the context is current and the buffers marked were mapped by
        // `read_shaded`; the slices into them are not used past this point (they borrow
        // `self`). A mapping for reading loses nothing if the GL reports it lost.
        unsafe {
            for (b, _) in self.buffers.iter().filter(|b| b.1) {
                gl::BindBuffer(gl::SHADER_STORAGE_BUFFER, *b);
                gl::UnmapBuffer(gl::SHADER_STORAGE_BUFFER);
            }
            gl::BindBuffer(gl::SHADER_STORAGE_BUFFER, 0);
        }
    }
}

/// Draws strands as anti-aliased ribbons with their width, shading them first on the GPU
/// when they come with [`grsh_engine::GpuStrandShading`].
pub(crate) struct RibbonDrawer<'c> {
    ctx: &'c GlContext,
    /// The ribbons' and the wide lines' programs, each without and with the GPU fibre
    /// model's quarters across the fibre (`QUARTERS` 0 and 1: colours from the CPU are
    /// the same across the fibre, and their fragments skip `seen_part`).
    program: [Program<'c>; 2],
    lines: [Program<'c>; 2],
    fibre: Program<'c>,
    buffers: Buffers<'c>,
    /// The widest line the GL draws.
    max_line_width: f32,
}

/// How strands with width are drawn this frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum WidthDrawing {
    /// Wide `GL_LINES` this many pixels wide.
    Lines(f32),
    /// Ribbons of two triangles per segment.
    Ribbons,
}

impl<'c> RibbonDrawer<'c> {
    pub fn new(ctx: &'c GlContext) -> Result<RibbonDrawer<'c>> {
        let mut range = [1.0f32; 2];
        let variant = |src: &str, quarters: bool| {
            let define = format!("#version 450 core\n#define QUARTERS {}\n", u8::from(quarters));
            src.replace("HSIGN", HSIGN)
                .replace("COVERAGE", COVERAGE)
                .replace("QUARTER_PACKING", crate::fibre::QUARTER_PACKING)
                .replacen("#version 450 core\n", &define, 1)
        };
        let ribbons = |q| Program::new(ctx, "hair ribbon", &variant(RIBBON_VS, q), &variant(RIBBON_FS, q));
        let lines = |q| Program::new(ctx, "hair wide line", &variant(AA_LINE_VS, q), &variant(AA_LINE_FS, q));
        let program = [ribbons(false)?, ribbons(true)?];
        // SAFETY: the context is current (Program::new made it so); two floats are written.
        unsafe { gl::GetFloatv(gl::ALIASED_LINE_WIDTH_RANGE, range.as_mut_ptr()) };
        Ok(RibbonDrawer {
            ctx,
            program,
            lines: [lines(false)?, lines(true)?],
            fibre: Program::compute(
                ctx,
                "fibre shading",
                &crate::fibre::FIBRE_CS.replace("QUARTER_PACKING", crate::fibre::QUARTER_PACKING),
            )?,
            buffers: {
                let mut b = Buffers::new(ctx, 11)?;
                b.add_textures(FIBRE_TEXELS.len())?;
                b
            },
            max_line_width: range[1],
        })
    }

    /// Wide lines when the strands fit in a line of at most [`MAX_AA_LINE_WIDTH`]
    /// pixels, else ribbons. The line holds a strand `w` pixels wide along the minor axis
    /// when it is `1 + max(w, 1)` wide (the edge filter's half pixel each side of a strand
    /// drawn at least a pixel wide, see `COVERAGE`). The width is set
    /// by the 99th percentile of the points' projected diameters (of at most 4096 of
    /// them), not the widest: one strand by the eye would otherwise widen every line of
    /// the frame; the few wider ones lose the outer edge of their filter. The angle is
    /// not counted either (a diagonal strand is wider along the minor axis by up to
    /// sqrt 2), for the same reason.
    pub fn choose(&self, strands: &HairStrands, projection: &Projection) -> WidthDrawing {
        let m = projection.clip_from_world();
        let row_w = Vec3::new(m.x_axis.w, m.y_axis.w, m.z_axis.w);
        let w0 = m.w_axis.w;
        let ppu = projection.pixels_per_unit();
        let step = (strands.points.len() / 4096).max(1);
        let mut widths: Vec<f32> = strands
            .points
            .iter()
            .zip(&strands.radii)
            .step_by(step)
            .map(|(p, &r)| {
                let w = row_w.dot(*p) + w0;
                if w > 1e-6 {
                    2.0 * r * ppu / w
                } else {
                    0.0
                }
            })
            .collect();
        widths.sort_by(f32::total_cmp);
        let typical = widths.get(widths.len() * 99 / 100).copied().unwrap_or(0.0);
        let line = (1.0 + typical.max(1.0)).ceil();
        if line <= MAX_AA_LINE_WIDTH.min(self.max_line_width) {
            WidthDrawing::Lines(line)
        } else {
            WidthDrawing::Ribbons
        }
    }

    fn upload<T>(&self, binding: usize, data: &[T]) {
        // SAFETY: the caller made the context current; the slice outlives the call, which
        // copies it; a zero-length buffer gets one byte so that binding it is valid.
        unsafe {
            gl::BindBuffer(gl::SHADER_STORAGE_BUFFER, self.buffers.buffers[binding]);
            let bytes = size_of_val(data);
            if bytes == 0 {
                gl::BufferData(gl::SHADER_STORAGE_BUFFER, 4, std::ptr::null(), gl::STREAM_DRAW);
            } else {
                gl::BufferData(gl::SHADER_STORAGE_BUFFER, bytes as isize, data.as_ptr().cast(), gl::STREAM_DRAW);
            }
            gl::BindBufferBase(gl::SHADER_STORAGE_BUFFER, binding as u32, self.buffers.buffers[binding]);
        }
    }

    /// Hands the strands and the segment order to the GL. The points buffer starts with
    /// one unused point, so that the wide lines can read each vertex's previous point as
    /// an attribute of the same buffer twelve bytes earlier; every shader here reads point
    /// `i` at `i + 1`.
    /// With `how` `None`, only what the GPU shading reads (the strands are drawn on the
    /// CPU).
    pub fn upload_strands(&self, strands: &HairStrands, order: &[u32], how: Option<WidthDrawing>) -> Result<()> {
        self.ctx.make_current()?;
        let bytes = size_of_val(strands.points.as_slice());
        // SAFETY: the context is current; the buffer gets room for the prefix and the
        // points before the points are copied after the prefix.
        unsafe {
            gl::BindBuffer(gl::SHADER_STORAGE_BUFFER, self.buffers.buffers[POINTS]);
            gl::BufferData(gl::SHADER_STORAGE_BUFFER, (bytes + 12) as isize, std::ptr::null(), gl::STREAM_DRAW);
            gl::BufferSubData(gl::SHADER_STORAGE_BUFFER, 0, 12, [0.0f32; 3].as_ptr().cast());
            gl::BufferSubData(gl::SHADER_STORAGE_BUFFER, 12, bytes as isize, strands.points.as_ptr().cast());
            gl::BindBufferBase(gl::SHADER_STORAGE_BUFFER, POINTS as u32, self.buffers.buffers[POINTS]);
        }
        self.upload(COLOURS, &strands.colours);
        self.upload(RADII, &strands.radii);
        match how {
            None => {}
            Some(WidthDrawing::Ribbons) => {
                self.upload(ORDER, order);
                self.upload(ENDS, &strand_ends(strands));
            }
            Some(WidthDrawing::Lines(_)) => {
                let indices: Vec<u32> = order.par_iter().flat_map_iter(|&i| [i, i + 1]).collect();
                // SAFETY: as in `upload`; the index buffer is bound to the VAO when drawn. An
                // empty list (all the hair hidden) gets four uninitialised bytes, never read:
                // an empty Vec's pointer is dangling, so it must not be copied from.
                unsafe {
                    gl::BindBuffer(gl::ARRAY_BUFFER, self.buffers.buffers[INDICES]);
                    let data = if indices.is_empty() { std::ptr::null() } else { indices.as_ptr().cast() };
                    gl::BufferData(
                        gl::ARRAY_BUFFER,
                        size_of_val(indices.as_slice()).max(4) as isize,
                        data,
                        gl::STREAM_DRAW,
                    );
                    gl::BindBuffer(gl::ARRAY_BUFFER, 0);
                }
            }
        }
        if let Some(g) = &strands.gpu {
            self.upload(MATERIALS, &g.point_material);
            self.upload(TRANSMITTANCE, &g.transmittance);
        }
        self.ctx.check_error("uploading hair strands")
    }

    /// Runs the fibre model once per point of the segments in `order` (those drawn) into
    /// the shaded colour buffer, which the ribbons then read instead of the uploaded
    /// colours. Points of no drawn segment (hair the background hides) are not shaded.
    pub fn shade(&self, strands: &HairStrands, order: &[u32]) -> Result<()> {
        let Some(g) = &strands.gpu else { return Ok(()) };
        if g.model != crate::fibre::FIBRE_MODEL {
            return Err(backend_error(format!("gl-hair has no GPU strand model `{}`", g.model)));
        }
        self.ctx.make_current()?;
        let n = strands.points.len();
        // Buffer textures have a size limit of their own (at least 65536 texels, 2^27 on
        // llvmpipe and common GPUs): past it, fetches would read zeros.
        let mut max_texels = 0;
        // SAFETY: the context is current; one integer is written.
        unsafe { gl::GetIntegerv(gl::MAX_TEXTURE_BUFFER_SIZE, &mut max_texels) };
        if n + 1 > max_texels.max(0) as usize {
            return Err(backend_error(format!(
                "the hair has {n} points, more than this GL's buffer textures hold ({max_texels}) for GPU \
                 strand shading; use fewer strands or a lower hair density"
            )));
        }
        // On all threads: marking a point used is the same whichever segment does it first,
        // and rayon's filter keeps the points in order, so the list is the one a single
        // pass makes. (These were two passes on one core over every segment and point, a
        // serial part of every GPU frame.)
        let used: Vec<AtomicBool> =
            (0..n).into_par_iter().with_min_len(1 << 14).map(|_| AtomicBool::new(false)).collect();
        order.par_iter().with_min_len(1 << 14).for_each(|&i| {
            used[i as usize].store(true, Ordering::Relaxed);
            used[i as usize + 1].store(true, Ordering::Relaxed);
        });
        let list: Vec<u32> = (0..n as u32)
            .into_par_iter()
            .with_min_len(1 << 14)
            .filter(|&i| used[i as usize].load(Ordering::Relaxed))
            .collect();
        self.upload(SHADE_LIST, &list);
        let p = &self.fibre;
        let mut pos = [[0.0f32; 3]; MAX_GPU_LIGHTS];
        let mut col = [[0.0f32; 3]; MAX_GPU_LIGHTS];
        let mut fall = [[0.0f32; 3]; MAX_GPU_LIGHTS];
        for (k, l) in g.lights.iter().enumerate().take(MAX_GPU_LIGHTS) {
            pos[k] = l.position.as_vec3().to_array();
            col[k] = l.colour.to_array();
            fall[k] = l.falloff;
        }
        let mut mats = [[0.0f32; 4]; MAX_GPU_MATERIALS];
        for (k, m) in g.materials.iter().enumerate().take(MAX_GPU_MATERIALS) {
            mats[k] = [m.roughness, m.tilt, m.ior, m.azimuthal_roughness];
        }
        // SAFETY: the context is current; the arrays outlive the calls; the shaded buffer
        // gets n vec4s before the dispatch writes them.
        unsafe {
            gl::BindBuffer(gl::SHADER_STORAGE_BUFFER, self.buffers.buffers[SHADED]);
            gl::BufferData(gl::SHADER_STORAGE_BUFFER, (16 * n.max(1)) as isize, std::ptr::null(), gl::STREAM_COPY);
            gl::BindBufferBase(gl::SHADER_STORAGE_BUFFER, SHADED as u32, self.buffers.buffers[SHADED]);
            gl::BindBuffer(gl::SHADER_STORAGE_BUFFER, self.buffers.buffers[SHADED_BINS]);
            gl::BufferData(gl::SHADER_STORAGE_BUFFER, (16 * n.max(1)) as isize, std::ptr::null(), gl::STREAM_COPY);
            gl::BindBufferBase(gl::SHADER_STORAGE_BUFFER, SHADED_BINS as u32, self.buffers.buffers[SHADED_BINS]);
            gl::UseProgram(p.id);
            // The pass reads through buffer textures (see `fibre.glsl`), attached again
            // each frame as the buffers' storage is.
            for (u, &(name, buffer, format)) in FIBRE_TEXELS.iter().enumerate() {
                gl::ActiveTexture(gl::TEXTURE0 + u as u32);
                gl::BindTexture(gl::TEXTURE_BUFFER, self.buffers.textures[u]);
                gl::TexBuffer(gl::TEXTURE_BUFFER, format, self.buffers.buffers[buffer]);
                gl::Uniform1i(p.uniform(name), u as i32);
            }
            gl::Uniform1ui(p.uniform("point_count"), list.len() as u32);
            gl::Uniform3fv(p.uniform("eye"), 1, g.eye.to_array().as_ptr());
            gl::Uniform3fv(p.uniform("ambient"), 1, g.ambient.to_array().as_ptr());
            gl::Uniform1i(p.uniform("light_count"), g.lights.len().min(MAX_GPU_LIGHTS) as i32);
            gl::Uniform3fv(p.uniform("light_position"), MAX_GPU_LIGHTS as i32, pos.as_ptr().cast());
            gl::Uniform3fv(p.uniform("light_colour"), MAX_GPU_LIGHTS as i32, col.as_ptr().cast());
            gl::Uniform3fv(p.uniform("light_falloff"), MAX_GPU_LIGHTS as i32, fall.as_ptr().cast());
            gl::Uniform4fv(p.uniform("material"), MAX_GPU_MATERIALS as i32, mats.as_ptr().cast());
            let groups = list.len().div_ceil(64).max(1);
            let row = groups.min(65535);
            gl::DispatchCompute(row as u32, groups.div_ceil(row) as u32, 1);
            gl::MemoryBarrier(gl::SHADER_STORAGE_BARRIER_BIT | gl::VERTEX_ATTRIB_ARRAY_BARRIER_BIT);
            gl::UseProgram(0);
            for u in (0..FIBRE_TEXELS.len() as u32).rev() {
                gl::ActiveTexture(gl::TEXTURE0 + u);
                gl::BindTexture(gl::TEXTURE_BUFFER, 0);
            }
            // The ribbons read the shaded colours where they read colours.
            gl::BindBufferBase(gl::SHADER_STORAGE_BUFFER, COLOURS as u32, self.buffers.buffers[SHADED]);
        }
        self.ctx.check_error("shading hair on the GPU")
    }

    /// What `shade` wrote for the strands' `n` points: each one's colour averaged across
    /// the fibre and its packed quarters (points of no drawn segment hold whatever the
    /// buffers held), mapped rather than copied: a copy was 32 bytes a point on one thread
    /// (21 MB for the face demo) while the other core waited.
    pub fn read_shaded(&self, n: usize) -> Result<Shaded<'_>> {
        self.ctx.make_current()?;
        let ids = [self.buffers.buffers[SHADED], self.buffers.buffers[SHADED_BINS]];
        let mut out = Shaded { ctx: self.ctx, buffers: ids.map(|b| (b, false)), colours: &[], quarters: &[] };
        if n == 0 {
            return Ok(out);
        }
        let mut mapped = [std::ptr::null_mut::<std::ffi::c_void>(); 2];
        // SAFETY: the context is current; `shade` gave both buffers 16 bytes per point for
        // these `n` points. Each is mapped once, for reading; a null pointer (a failed
        // map) is refused below before any slice is made.
        unsafe {
            gl::MemoryBarrier(gl::BUFFER_UPDATE_BARRIER_BIT | gl::CLIENT_MAPPED_BUFFER_BARRIER_BIT);
            for ((b, is_mapped), ptr) in out.buffers.iter_mut().zip(&mut mapped) {
                gl::BindBuffer(gl::SHADER_STORAGE_BUFFER, *b);
                *ptr = gl::MapBufferRange(gl::SHADER_STORAGE_BUFFER, 0, (16 * n) as isize, gl::MAP_READ_BIT);
                *is_mapped = !ptr.is_null();
            }
            gl::BindBuffer(gl::SHADER_STORAGE_BUFFER, 0);
        }
        if mapped.iter().any(|p| p.is_null() || (*p as usize) % 16 != 0) {
            // Whatever was mapped is unmapped as `out` is dropped.
            drop(out);
            return Err(backend_error(format!(
                "the GL could not map the GPU shading for reading: {}",
                self.ctx.check_error("mapping").err().map_or("no error reported".to_string(), |e| e.to_string())
            )));
        }
        // SAFETY: both pointers are non-null, 16-byte aligned and point to `16 * n` bytes
        // that stay mapped, and unchanged, until `out` is dropped; the fields are private
        // and lent out only for as long as `out` is borrowed.
        unsafe {
            out.colours = std::slice::from_raw_parts(mapped[0].cast::<[f32; 4]>(), n);
            out.quarters = std::slice::from_raw_parts(mapped[1].cast::<[u32; 4]>(), n);
        }
        self.ctx.check_error("mapping the GPU shading for reading")?;
        Ok(out)
    }

    /// Draws `segments` sorted segments as wide lines, with the colours `shade` wrote
    /// when `shaded`.
    pub fn draw_lines(
        &self,
        projection: &Projection,
        blend: Blend,
        segments: usize,
        width: f32,
        shaded: bool,
    ) -> Result<()> {
        self.ctx.make_current()?;
        let p = &self.lines[usize::from(shaded)];
        let (w, h) = projection.size();
        let b = &self.buffers.buffers;
        let colours = if shaded { b[SHADED] } else { b[COLOURS] };
        // SAFETY: the context is current; the attributes read the uploaded buffers (the
        // points with their one-point prefix, so `previous` at vertex i is point i - 1 and
        // `position` point i), and the index buffer holds `2 * segments` indices of points.
        unsafe {
            common_state();
            gl::UseProgram(p.id);
            gl::UniformMatrix4fv(
                p.uniform("clip_from_world"),
                1,
                gl::FALSE,
                projection.clip_from_world().to_cols_array().as_ptr(),
            );
            gl::Uniform2f(p.uniform("viewport"), w as f32, h as f32);
            gl::Uniform1f(p.uniform("pixels_per_unit"), projection.pixels_per_unit());
            gl::Uniform3fv(p.uniform("eye"), 1, projection.eye().to_array().as_ptr());
            gl::BindVertexArray(self.buffers.vao);
            gl::BindBuffer(gl::ARRAY_BUFFER, b[POINTS]);
            gl::VertexAttribPointer(0, 3, gl::FLOAT, gl::FALSE, 12, std::ptr::null());
            gl::VertexAttribPointer(1, 3, gl::FLOAT, gl::FALSE, 12, 12 as *const _);
            gl::BindBuffer(gl::ARRAY_BUFFER, colours);
            gl::VertexAttribPointer(2, 4, gl::FLOAT, gl::FALSE, 16, std::ptr::null());
            gl::BindBuffer(gl::ARRAY_BUFFER, b[RADII]);
            gl::VertexAttribPointer(3, 1, gl::FLOAT, gl::FALSE, 4, std::ptr::null());
            // Shaded colours vary across the fibre by four ratios a point, packed in a
            // `uvec4`; other colours are the same across it (that program reads none).
            if shaded {
                gl::BindBuffer(gl::ARRAY_BUFFER, b[SHADED_BINS]);
                gl::VertexAttribIPointer(4, 4, gl::UNSIGNED_INT, 16, std::ptr::null());
            }
            gl::BindBuffer(gl::ARRAY_BUFFER, 0);
            let attributes = if shaded { 5 } else { 4 };
            for a in 0..attributes {
                gl::EnableVertexAttribArray(a);
            }
            gl::BindBuffer(gl::ELEMENT_ARRAY_BUFFER, b[INDICES]);
            gl::Enable(gl::DEPTH_TEST);
            gl::DepthFunc(gl::GREATER);
            gl::Enable(gl::BLEND);
            gl::BlendEquation(gl::FUNC_ADD);
            gl::BlendFunc(gl::SRC_ALPHA, gl::ONE_MINUS_SRC_ALPHA);
            let opaque = blend == Blend::Opaque;
            gl::Uniform1f(p.uniform("opaque"), if opaque { 1.0 } else { 0.0 });
            gl::DepthMask(if opaque { gl::TRUE } else { gl::FALSE });
            gl::ProvokingVertex(gl::LAST_VERTEX_CONVENTION);
            gl::LineWidth(width);
            gl::DrawElements(gl::LINES, (2 * segments) as i32, gl::UNSIGNED_INT, std::ptr::null());
            gl::LineWidth(1.0);
            for a in 0..attributes {
                gl::DisableVertexAttribArray(a);
            }
            gl::BindVertexArray(0);
            gl::UseProgram(0);
            gl::Disable(gl::BLEND);
            gl::DepthMask(gl::TRUE);
        }
        self.ctx.check_error("drawing hair as wide lines")
    }

    /// Draws `segments` sorted segments as ribbons.
    pub fn draw(&self, projection: &Projection, blend: Blend, segments: usize, shaded: bool) -> Result<()> {
        self.ctx.make_current()?;
        let p = &self.program[usize::from(shaded)];
        let (w, h) = projection.size();
        // SAFETY: the context is current; the storage buffers hold what the program reads
        // (`segments` entries in the order buffer, each naming a point followed by another).
        unsafe {
            common_state();
            gl::UseProgram(p.id);
            gl::UniformMatrix4fv(
                p.uniform("clip_from_world"),
                1,
                gl::FALSE,
                projection.clip_from_world().to_cols_array().as_ptr(),
            );
            gl::Uniform2f(p.uniform("viewport"), w as f32, h as f32);
            gl::Uniform1f(p.uniform("pixels_per_unit"), projection.pixels_per_unit());
            gl::Uniform3fv(p.uniform("eye"), 1, projection.eye().to_array().as_ptr());
            gl::Enable(gl::DEPTH_TEST);
            gl::DepthFunc(gl::GREATER);
            // Ribbons always blend their coverage; opaque strands also write their depth
            // (the seed's NO_PIXEL_BLEND), which hides nothing drawn later, back to front.
            gl::Enable(gl::BLEND);
            gl::BlendEquation(gl::FUNC_ADD);
            gl::BlendFunc(gl::SRC_ALPHA, gl::ONE_MINUS_SRC_ALPHA);
            let opaque = blend == Blend::Opaque;
            gl::Uniform1f(p.uniform("opaque"), if opaque { 1.0 } else { 0.0 });
            gl::DepthMask(if opaque { gl::TRUE } else { gl::FALSE });
            gl::BindVertexArray(self.buffers.vao);
            gl::DrawArrays(gl::TRIANGLES, 0, (segments * 6) as i32);
            gl::BindVertexArray(0);
            gl::UseProgram(0);
            gl::Disable(gl::BLEND);
            gl::DepthMask(gl::TRUE);
        }
        self.ctx.check_error("drawing hair ribbons")
    }
}

/// Loads a background image (colour and depth) into the bound framebuffer.
struct BackgroundLoader<'c> {
    ctx: &'c GlContext,
    program: Program<'c>,
    vao: Buffers<'c>,
    colour: Texture<'c>,
    depth: Texture<'c>,
    window_depth: Vec<f32>,
}

impl<'c> BackgroundLoader<'c> {
    fn new(ctx: &'c GlContext) -> Result<BackgroundLoader<'c>> {
        Ok(BackgroundLoader {
            ctx,
            program: Program::new(ctx, "background", FULLSCREEN_VS, BACKGROUND_FS)?,
            vao: Buffers::new(ctx, 0)?,
            colour: Texture::new(ctx)?,
            depth: Texture::new(ctx)?,
            window_depth: Vec::new(),
        })
    }

    /// Uploads the image's colour and its depth converted to window depth.
    fn upload(&mut self, image: &Image, projection: &Projection) -> Result<()> {
        self.window_depth.resize(image.depth.len(), 0.0);
        projection.window_depths(&image.depth, &mut self.window_depth);
        self.ctx.make_current()?;
        let (w, h) = (image.width as i32, image.height as i32);
        // SAFETY: the context is current; `colour` holds w·h packed RGB f32 texels and
        // `window_depth` w·h f32s; the calls copy them.
        unsafe {
            gl::PixelStorei(gl::UNPACK_ALIGNMENT, 4);
            gl::PixelStorei(gl::UNPACK_ROW_LENGTH, 0);
            for (tex, internal, format, data) in [
                (self.colour.id, gl::RGB32F, gl::RGB, image.colour.as_ptr().cast::<std::ffi::c_void>()),
                (self.depth.id, gl::R32F, gl::RED, self.window_depth.as_ptr().cast()),
            ] {
                gl::BindTexture(gl::TEXTURE_2D, tex);
                gl::TexParameteri(gl::TEXTURE_2D, gl::TEXTURE_MIN_FILTER, gl::NEAREST as i32);
                gl::TexParameteri(gl::TEXTURE_2D, gl::TEXTURE_MAG_FILTER, gl::NEAREST as i32);
                gl::TexParameteri(gl::TEXTURE_2D, gl::TEXTURE_MAX_LEVEL, 0);
                gl::TexImage2D(gl::TEXTURE_2D, 0, internal as i32, w, h, 0, format, gl::FLOAT, data);
            }
            gl::BindTexture(gl::TEXTURE_2D, 0);
        }
        self.ctx.check_error("uploading the background image")
    }

    /// Draws the uploaded background over the whole bound framebuffer, colour and depth,
    /// each of its pixels `scale` × `scale` framebuffer pixels.
    fn draw(&self, scale: u32) -> Result<()> {
        self.ctx.make_current()?;
        // SAFETY: the context is current; program, VAO and textures are alive.
        unsafe {
            common_state();
            gl::UseProgram(self.program.id);
            gl::Uniform1i(self.program.uniform("scale"), scale.max(1) as i32);
            gl::ActiveTexture(gl::TEXTURE0);
            gl::BindTexture(gl::TEXTURE_2D, self.colour.id);
            gl::ActiveTexture(gl::TEXTURE1);
            gl::BindTexture(gl::TEXTURE_2D, self.depth.id);
            // Depth writes happen only with the depth test on; ALWAYS lets every texel in.
            gl::Enable(gl::DEPTH_TEST);
            gl::DepthFunc(gl::ALWAYS);
            gl::DepthMask(gl::TRUE);
            gl::Disable(gl::BLEND);
            gl::BindVertexArray(self.vao.vao);
            gl::DrawArrays(gl::TRIANGLES, 0, 3);
            gl::BindVertexArray(0);
            gl::BindTexture(gl::TEXTURE_2D, 0);
            gl::ActiveTexture(gl::TEXTURE0);
            gl::BindTexture(gl::TEXTURE_2D, 0);
            gl::UseProgram(0);
        }
        self.ctx.check_error("drawing the background image")
    }
}

/// The order-preserving map from `f32` to `u32` (total order, negatives first).
#[inline]
fn ordered_bits(v: f32) -> u32 {
    let b = v.to_bits();
    if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Items per chunk of [`radix_sort_by_key`]'s parallel passes.
const RADIX_CHUNK: usize = 32 << 10;

/// Stable LSD radix sort of `items` by `key`, 8 bits at a time; `scratch` is reused.
///
/// Each pass counts and scatters in chunks on all threads: a chunk's items with a digit go
/// to a slice of that digit's run of their own, after the chunks before it, so the order is
/// the one a pass on one thread gives. `hair_pass_speed`'s sort of 800k segments (keys,
/// sort and order together) went from 15.2–16.4 ms to 13.6–13.9 ms on two cores with it.
fn radix_sort_by_key<T: Copy + Send + Sync>(items: &mut Vec<T>, scratch: &mut Vec<T>, key: impl Fn(&T) -> u32 + Sync) {
    let n = items.len();
    if n < 2 {
        return;
    }
    // All four digits' histograms of every chunk in one pass: their sums say which digits
    // vary, and until a pass moves the items they are its chunks' own.
    let chunk_hists: Vec<[[u32; 256]; 4]> = items
        .par_chunks(RADIX_CHUNK)
        .map(|chunk| {
            let mut hist = [[0u32; 256]; 4];
            for it in chunk {
                let k = key(it);
                for (b, h) in hist.iter_mut().enumerate() {
                    h[((k >> (8 * b)) & 0xff) as usize] += 1;
                }
            }
            hist
        })
        .collect();
    scratch.clear();
    scratch.resize(n, items[0]);
    // Whether a pass has moved the items, after which the chunks hold other items than
    // those the histograms were counted over.
    let mut moved = false;
    for b in 0..4 {
        let count = |d: usize| chunk_hists.iter().map(|h| h[b][d] as usize).sum::<usize>();
        // A digit that is the same for every item moves nothing.
        if (0..256).any(|d| count(d) == n) {
            continue;
        }
        // Each chunk's count of this digit, counted afresh once the items have moved.
        let hists: Vec<[u32; 256]> = if !moved {
            chunk_hists.iter().map(|h| h[b]).collect()
        } else {
            items
                .par_chunks(RADIX_CHUNK)
                .map(|chunk| {
                    let mut h = [0u32; 256];
                    for it in chunk {
                        h[((key(it) >> (8 * b)) & 0xff) as usize] += 1;
                    }
                    h
                })
                .collect()
        };
        let chunks: Vec<&[T]> = items.chunks(RADIX_CHUNK).collect();
        crate::bands::scatter_by_chunk(
            scratch,
            chunks.len(),
            256,
            |c, d| hists[c][d] as usize,
            |c, slices| {
                let mut next = [0usize; 256];
                for it in chunks[c] {
                    let d = ((key(it) >> (8 * b)) & 0xff) as usize;
                    slices[d][next[d]] = *it;
                    next[d] += 1;
                }
            },
        );
        std::mem::swap(items, scratch);
        moved = true;
    }
}

/// The first point of every segment, in drawing order: back to front by the view depth of
/// the segment's midpoint (`(mid − eye)·forward`), ties in point order. The order depends
/// only on the input, never on thread timing.
///
/// Keys are computed in parallel; the sort itself is a stable radix sort on the 32-bit
/// depth key (one pass per byte that varies, each on all threads): on one thread it took
/// 20–40 ms on 800k segments, level with or faster than rayon's `par_sort_unstable` on
/// both cores (the benchmark example compares them), and it is stable, so ties keep point
/// order with no index in the key.
pub fn sort_segments_back_to_front(strands: &HairStrands, camera: &Camera) -> Vec<u32> {
    sort_filtered(strands, camera, |_| true)
}

/// The sort of [`sort_segments_back_to_front`] over the segments `keep` accepts (by first
/// point).
fn sort_filtered(strands: &HairStrands, camera: &Camera, keep: impl Fn(usize) -> bool + Sync) -> Vec<u32> {
    let eye = camera.eye.as_vec3();
    let forward = camera.frame().forward.as_vec3();
    let starts = segment_starts(strands);
    let points = &strands.points;
    // (descending-depth key, first point): farther segments get smaller keys.
    let mut keyed: Vec<(u32, u32)> = (0..points.len())
        .into_par_iter()
        .filter(|&i| starts[i] && keep(i))
        .map(|i| {
            let mid = (points[i] + points[i + 1]) * 0.5;
            (!ordered_bits((mid - eye).dot(forward)), i as u32)
        })
        .collect();
    let mut scratch = Vec::new();
    radix_sort_by_key(&mut keyed, &mut scratch, |k| k.0);
    keyed.into_par_iter().map(|(_, i)| i).collect()
}

/// What [`sort_visible_segments_back_to_front`] culls against: the background's depth
/// blocks, and the width (pixels) of the wide lines drawn, if that is how.
pub struct Culling<'a> {
    pub blocks: &'a DepthBlocks,
    pub line_width: f32,
}

/// How far beyond half its projected diameter a strand's fragments reach from its centre
/// line, at most: half the widest wide line, or a ribbon's filter, plus a pixel for the
/// rasteriser's rounding (see [`sort_visible_segments_back_to_front`]).
pub const REACH: f32 = 0.5 * MAX_AA_LINE_WIDTH + 1.0;

/// As [`sort_segments_back_to_front`], leaving out the segments the background hides
/// (see [`grsh_engine::occlusion`]); the order of those kept is the same. On llvmpipe
/// every segment costs the rasteriser its 4×4 pixel blocks whether or not a fragment
/// survives the depth test, and in the face demo half the hair lies behind the head.
pub fn sort_visible_segments_back_to_front(strands: &HairStrands, camera: &Camera, cull: &Culling<'_>) -> Vec<u32> {
    // Each point once: where it lands and how far its fragments reach (the wide line's
    // half width, or a ribbon's half extent, see `RIBBON_VS`, plus a pixel); `None`
    // behind the eye.
    let screen: Vec<Option<(f32, f32, f32, f32)>> = strands
        .points
        .par_iter()
        .enumerate()
        .with_min_len(4096)
        .map(|(i, &p)| {
            let s = cull.blocks.project(p)?;
            let diameter = strands.radii.get(i).map_or(0.0, |r| 2.0 * r * s.pixels_per_unit);
            Some((s.x, s.y, s.z, 0.5 * cull.line_width.max(diameter.max(1.0) + 1.0) + 1.0))
        })
        .collect();
    sort_filtered(strands, camera, |i| match (screen[i], screen[i + 1]) {
        (Some(a), Some(b)) => !cull.blocks.hides((a.0, a.1), (b.0, b.1), a.3.max(b.3), a.2.min(b.2), 1e-4),
        _ => true,
    })
}

/// The seed's hair pass on a [`GlContext`]: shaders are compiled once and the framebuffer
/// kept while the size stays the same, so rendering frame after frame pays only for the
/// frame.
pub struct HairPass<'c> {
    ctx: &'c GlContext,
    lines: LineDrawer<'c>,
    ribbons: RibbonDrawer<'c>,
    background: BackgroundLoader<'c>,
    framebuffer: Option<Framebuffer<'c>>,
    /// The CPU's lines' buffers, kept between frames (see [`crate::wide_lines::Scratch`]).
    scratch: crate::wide_lines::Scratch,
    /// Blend the lines (`true`, the seed's default), or draw them opaque with depth writes
    /// (`false`, the seed's `NO_PIXEL_BLEND`).
    pub blend: bool,
    /// Near plane distance; hair closer to the eye is clipped.
    pub near: f32,
    /// Leave out segments the background hides (see [`grsh_engine::occlusion`]; on by
    /// default). The
    /// image is the same either way; off, for checking that, every segment is drawn.
    pub cull_hidden: bool,
    /// Draw the strands `supersample` × `supersample` times finer than the image and
    /// average each pixel's block (1, the default, draws at the image's size). Coverage
    /// blending counts two strands side by side in a pixel as if one lay over the other;
    /// at the finer size each covers its own sub-pixels, so a pixel gets what a box
    /// filter over the true picture gives. At most [`MAX_SUPERSAMPLE`], and less where the
    /// GL's size limit or the memory budget needs it.
    pub supersample: u32,
    /// Who draws strands with width as wide lines: the GL, or on a software device
    /// (`Auto`, the default) the CPU ([`crate::wide_lines`]), which llvmpipe's per-line
    /// set-up makes several times quicker. Ribbons (strands wider than the wide lines
    /// allow, or supersampled), the seed's one-pixel lines and frames past the memory
    /// budget on the CPU are always the GL's.
    pub strand_lines: crate::preview::StrandLines,
}

/// The largest [`HairPass::supersample`] used: 16 samples per pixel.
pub const MAX_SUPERSAMPLE: u32 = 4;

/// Bytes a supersampled pixel costs while it is read back and averaged: the half-float
/// colour and float depth read back, the window depths, and the engine image's colour
/// and depth.
const SUPERSAMPLED_PIXEL_BYTES: f64 = 16.0 + 4.0 + 4.0 + 12.0 + 4.0;

/// The mean of each `k` × `k` block of `big`'s colour, and its nearest depth.
fn downsample(big: &Image, k: u32) -> Result<Image> {
    let (w, h) = (big.width / k, big.height / k);
    let mut out = Image::try_new(w, h)?;
    let inv = 1.0 / (k * k) as f32;
    out.colour.par_chunks_mut(w as usize).zip(out.depth.par_chunks_mut(w as usize)).enumerate().for_each(
        |(y, (colour, depth))| {
            for x in 0..w as usize {
                let mut c = grsh_engine::glam::Vec3::ZERO;
                let mut d = f32::INFINITY;
                for j in 0..k {
                    let row = (y as u32 * k + j) * big.width;
                    for i in 0..k {
                        let at = (row + x as u32 * k + i) as usize;
                        c += big.colour[at];
                        d = d.min(big.depth[at]);
                    }
                }
                colour[x] = c * inv;
                depth[x] = d;
            }
        },
    );
    Ok(out)
}

impl std::fmt::Debug for HairPass<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HairPass")
            .field("blend", &self.blend)
            .field("near", &self.near)
            .field("cull_hidden", &self.cull_hidden)
            .finish()
    }
}

impl<'c> HairPass<'c> {
    /// Compiles the pass's shaders on `ctx`. Blending on.
    pub fn new(ctx: &'c GlContext) -> Result<HairPass<'c>> {
        Ok(HairPass {
            ctx,
            lines: LineDrawer::new(ctx)?,
            ribbons: RibbonDrawer::new(ctx)?,
            background: BackgroundLoader::new(ctx)?,
            framebuffer: None,
            scratch: crate::wide_lines::Scratch::default(),
            blend: true,
            near: DEFAULT_NEAR,
            cull_hidden: true,
            supersample: 1,
            strand_lines: crate::preview::StrandLines::Auto,
        })
    }

    /// Draws one hair frame.
    pub fn render(&mut self, input: &HairInput<'_>) -> Result<HairOutput> {
        let (w, h) = (input.width, input.height);
        input.camera.validate().map_err(|e| backend_error(format!("hair pass camera: {e}")))?;
        validate(input.strands)?;
        if let Some(bg) = input.background {
            if (bg.width, bg.height) != (w, h) {
                return Err(backend_error(format!(
                    "the background image is {} x {} but the hair frame is {w} x {h}",
                    bg.width, bg.height
                )));
            }
        }
        if !(self.near > 0.0 && self.near.is_finite()) {
            return Err(backend_error(format!("the near plane must be a positive distance, got {}", self.near)));
        }
        // Strands shaded on the GPU are radiance: their framebuffer keeps it in linear half
        // floats, which keeps the dark levels (see `Framebuffer::with_encoding`).
        let float = input.strands.gpu.is_some();
        // The supersampled size: as fine as asked, within the GL's limit and the budget.
        let mut k = self.supersample.clamp(1, MAX_SUPERSAMPLE);
        let fits = |k: u32| {
            let bytes = f64::from(w) * f64::from(h) * f64::from(k * k) * SUPERSAMPLED_PIXEL_BYTES;
            self.ctx.check_size(w * k, h * k).is_ok() && budget::check("", bytes, "").is_ok()
        };
        while k > 1 && !fits(k) {
            k -= 1;
        }
        let (fw, fh) = (w * k, h * k);
        if !matches!(&self.framebuffer, Some(f) if f.width() == fw && f.height() == fh && f.float() == float) {
            self.framebuffer = None;
            self.framebuffer = Some(Framebuffer::with_encoding(self.ctx, fw, fh, float)?);
        }
        let projection = Projection::new(&input.camera, fw, fh, self.near);
        let clip_from_world = projection.clip_from_world();
        let strands = input.strands;
        let mut timings = HairTimings::default();

        let ribbons = !strands.radii.is_empty();
        // Supersampled strands are several pixels wide: ribbons, whose joints meet.
        let how = if ribbons && k == 1 { self.ribbons.choose(strands, &projection) } else { WidthDrawing::Ribbons };
        // The CPU's lines hold every segment set up at once: a frame past the memory
        // budget goes to the GL, which streams them.
        let cpu_lines = matches!(how, WidthDrawing::Lines(_))
            && ribbons
            && match self.strand_lines {
                crate::preview::StrandLines::Auto => self.ctx.is_software(),
                crate::preview::StrandLines::Gl => false,
                crate::preview::StrandLines::Cpu => true,
            }
            && budget::check(
                "",
                crate::wide_lines::memory_bytes(strands.points.len(), strands.points.len(), fw, fh),
                "",
            )
            .is_ok();

        // The background first (the GL draws over it; the CPU's lines take it as it is).
        let t = Instant::now();
        if let Some(bg) = input.background.filter(|_| !cpu_lines) {
            // Its depths are converted along its own pixels' rays.
            self.background.upload(bg, &Projection::new(&input.camera, w, h, self.near))?;
        }
        timings.upload_seconds = t.elapsed().as_secs_f64();

        // Sort, leaving out what the background hides.
        let t = Instant::now();
        let order = match input.background.filter(|_| self.cull_hidden) {
            Some(bg) => {
                let blocks = DepthBlocks::new(&input.camera, bg);
                let line_width = match how {
                    WidthDrawing::Lines(width) => width,
                    WidthDrawing::Ribbons => 1.0,
                };
                sort_visible_segments_back_to_front(strands, &input.camera, &Culling { blocks: &blocks, line_width })
            }
            None => sort_segments_back_to_front(strands, &input.camera),
        };
        timings.sort_seconds = t.elapsed().as_secs_f64();

        // Upload: strands with radii are ribbons that read the points and the order
        // directly; without, the seed's index pairs for GL_LINES.
        let t = Instant::now();
        if cpu_lines {
            // Only what the GPU shading reads.
            if strands.gpu.is_some() {
                self.ribbons.upload_strands(strands, &order, None)?;
            }
        } else if ribbons {
            self.ribbons.upload_strands(strands, &order, Some(how))?;
        } else {
            self.lines.upload_vertices(&strands.points, &strands.colours)?;
            let indices: Vec<u32> = order.par_iter().flat_map_iter(|&i| [i, i + 1]).collect();
            self.lines.upload_indices(&indices)?;
        }
        timings.segments = order.len() as u64;
        self.ctx.finish()?;
        timings.upload_seconds += t.elapsed().as_secs_f64();

        if cpu_lines {
            let WidthDrawing::Lines(line_width) = how else { unreachable!("cpu_lines needs wide lines") };
            let t = Instant::now();
            let shaded = match &strands.gpu {
                Some(_) => {
                    self.ribbons.shade(strands, &order)?;
                    let shaded = self.ribbons.read_shaded(strands.points.len())?;
                    timings.shade_seconds = t.elapsed().as_secs_f64();
                    Some(shaded)
                }
                None => None,
            };
            let t = Instant::now();
            let (colours, quarters) = match &shaded {
                Some(s) => (s.colours(), Some(s.quarters())),
                None => (strands.colours.as_slice(), None),
            };
            let image = crate::wide_lines::WideLines {
                projection: &projection,
                points: &strands.points,
                radii: &strands.radii,
                colours,
                quarters,
                order: &order,
                line_width,
                opaque: !self.blend,
                four_wide: true,
                skip_hidden: true,
            }
            .draw(input.background, &mut self.scratch)?;
            timings.draw_seconds = t.elapsed().as_secs_f64();
            return Ok(HairOutput { image, timings });
        }

        // Draw.
        let t = Instant::now();
        let fb = self.framebuffer.as_ref().expect("made above");
        fb.clear([0.0, 0.0, 0.0, 1.0])?;
        if input.background.is_some() {
            self.background.draw(k)?;
        }
        let blend = if self.blend { Blend::Alpha } else { Blend::Opaque };
        if ribbons {
            if strands.gpu.is_some() {
                self.ctx.finish()?;
                let s = Instant::now();
                self.ribbons.shade(strands, &order)?;
                self.ctx.finish()?;
                timings.shade_seconds = s.elapsed().as_secs_f64();
            }
            match how {
                WidthDrawing::Lines(width) => {
                    self.ribbons.draw_lines(&projection, blend, order.len(), width, strands.gpu.is_some())?
                }
                WidthDrawing::Ribbons => self.ribbons.draw(&projection, blend, order.len(), strands.gpu.is_some())?,
            }
        } else {
            self.lines.draw_segments(&clip_from_world, blend, order.len() * 2)?;
        }
        self.ctx.finish()?;
        timings.draw_seconds = t.elapsed().as_secs_f64() - timings.shade_seconds;

        // Read back.
        let t = Instant::now();
        let image = fb.read_image(&input.camera, self.near)?;
        let image = if k > 1 { downsample(&image, k)? } else { image };
        timings.readback_seconds = t.elapsed().as_secs_f64();
        Ok(HairOutput { image, timings })
    }
}

#[cfg(test)]
mod radix_tests {
    use super::*;

    #[test]
    fn the_radix_sort_is_a_stable_sort_across_chunks() {
        // Several chunks, keys with ties and with bytes that vary and bytes that do not.
        let n = 3 * RADIX_CHUNK + 77;
        let items: Vec<(u32, u32)> =
            (0..n as u32).map(|i| (((i.wrapping_mul(2_654_435_761) >> 13) % 5000) | 0x7f00_0000, i)).collect();
        let mut scratch = Vec::new();
        // And the same keys with a lowest byte that does not vary, so the first pass that
        // moves anything is the second digit's.
        for shifted in [items.clone(), items.iter().map(|&(k, i)| ((k & 0xffff) << 8, i)).collect()] {
            let mut sorted = shifted.clone();
            radix_sort_by_key(&mut sorted, &mut scratch, |k| k.0);
            let mut expected = shifted;
            expected.sort_by_key(|k| k.0);
            assert_eq!(sorted, expected);
        }
    }
}
