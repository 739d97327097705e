//! The six faces of a light's shadow cube: which face a direction from the light falls
//! in, the face's clip coordinates and matrix, and clipping a segment to its frustum.
//!
//! Shadow providers that render maps around a point light (the shadow cube, deep
//! opacity maps) share these conventions, and the world-space strands they draw
//! ([`WorldStrands`]), so they live here rather than in either plugin (plugins never
//! depend on each other).
//!
//! Coordinates: a point `d` relative to the light has, in face `f`, the clip coordinates
//! `(x, y, w) = (right·d, up·d, dir·d)`; `x/w` and `y/w` lie in `[-1, 1]` inside the face
//! and map to texel coordinates `(x/w + 1)·res/2` (row 0 at `y/w = −1`, OpenGL window
//! order); `w` is the face-axis depth.

use std::ops::Range;
use std::sync::Arc;

use glam::{DMat3, Mat4, Vec3, Vec4};
use rayon::prelude::*;

use crate::error::{EngineError, Result};
use crate::geometry::CurveSet;

/// How many faces a cube has.
pub const FACE_COUNT: usize = 6;

/// The faces' names, in index order: the direction each looks along from the light.
pub const FACE_NAMES: [&str; FACE_COUNT] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// `(right, up, dir)` of each face: the face looks along `dir` with `right` and `up` its
/// image axes (a right-handed view: `right = dir × up`).
pub const FACE_BASES: [(Vec3, Vec3, Vec3); FACE_COUNT] = [
    (Vec3::new(0.0, 0.0, 1.0), Vec3::Y, Vec3::X),
    (Vec3::new(0.0, 0.0, -1.0), Vec3::Y, Vec3::NEG_X),
    (Vec3::X, Vec3::Z, Vec3::Y),
    (Vec3::X, Vec3::NEG_Z, Vec3::NEG_Y),
    (Vec3::NEG_X, Vec3::Y, Vec3::Z),
    (Vec3::X, Vec3::Y, Vec3::NEG_Z),
];

/// The direction face `face` looks along from the light.
pub fn face_direction(face: usize) -> Vec3 {
    FACE_BASES[face].2
}

/// The face whose frustum holds direction `d` (relative to the light): the one of its
/// dominant axis, towards its sign. Ties go to x before y before z, and a zero
/// component counts as positive.
#[inline]
pub fn dominant_face(d: Vec3) -> usize {
    let a = d.abs();
    if a.x >= a.y && a.x >= a.z {
        usize::from(d.x < 0.0)
    } else if a.y >= a.z {
        2 + usize::from(d.y < 0.0)
    } else {
        4 + usize::from(d.z < 0.0)
    }
}

/// `(x, y, w)` of `d` (relative to the light) in face `face`.
#[inline]
pub fn clip_coords(face: usize, d: Vec3) -> Vec3 {
    let (r, u, f) = FACE_BASES[face];
    Vec3::new(r.dot(d), u.dot(d), f.dot(d))
}

/// The world-to-clip matrix of face `face` of a light at `light`: OpenGL's 90°,
/// square, infinitely far perspective (`z_ndc = 1 − 2·near/w`) after a view from the
/// light along the face's direction. `clip.w` is the face-axis depth.
pub fn view_projection(face: usize, light: Vec3, near: f32) -> Mat4 {
    let (r, u, f) = FACE_BASES[face];
    let row = |v: Vec3, c: f32| Vec4::new(v.x, v.y, v.z, c - v.dot(light));
    let (x, y, w) = (row(r, 0.0), row(u, 0.0), row(f, 0.0));
    let z = row(f, -2.0 * near);
    Mat4::from_cols(x, y, z, w).transpose()
}

/// The part `[t0, t1]` of the segment `a + t·(b − a)`, `t ∈ [0, 1]` (clip coordinates),
/// that lies inside a face's frustum `|x| ≤ w, |y| ≤ w, w ≥ near`; `None` if none does.
/// The constraints are linear in `t`, so this is exact (Liang–Barsky).
#[inline]
pub fn clip_segment(a: Vec3, b: Vec3, near: f32) -> Option<(f32, f32)> {
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    let planes = [
        (a.z - a.x, b.z - b.x),
        (a.z + a.x, b.z + b.x),
        (a.z - a.y, b.z - b.y),
        (a.z + a.y, b.z + b.y),
        (a.z - near, b.z - near),
    ];
    for (ca, cb) in planes {
        if ca < 0.0 && cb < 0.0 {
            return None;
        }
        if ca < 0.0 {
            t0 = t0.max(ca / (ca - cb));
        } else if cb < 0.0 {
            t1 = t1.min(ca / (ca - cb));
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// The depth below which a point counts as at a light at `light` (and is lit): above
/// the relative precision of `f32` positions around it.
#[inline]
pub fn near_depth(light: Vec3) -> f32 {
    1e-5 * (1.0 + light.abs().max_element())
}

/// The memory a cube-map shadow provider needs for `lights` lights' maps of `face_bytes`
/// a face: six finished faces per light, and as many again for each chunk drawn at once
/// (one per thread). Providers check it against the budget before allocating anything.
pub fn cube_maps_bytes(lights: usize, face_bytes: f64) -> f64 {
    lights as f64 * FACE_COUNT as f64 * face_bytes * (1.0 + rayon::current_num_threads() as f64)
}

/// Every strand of a frame's hair in world space, as the cube-face shadow providers draw
/// it: points with their radii in `w` (scaled by the matrix's mean scale `|det|^(1/3)`, as
/// the Mitsuba export does), and each strand of two points or more as its range of
/// points. Strands rather than a list of segments: drawers walk a strand's segments in
/// order, and nothing per segment is stored.
#[derive(Clone, Debug, Default)]
pub struct WorldStrands {
    pub points: Vec<Vec4>,
    pub strands: Vec<Range<u32>>,
    segments: usize,
}

impl WorldStrands {
    /// The strands of `occluders` (each curve set with its world-from-object matrix);
    /// `provider` names the stage in errors (a strand that overruns its points, more
    /// points than `u32` indices reach).
    pub fn new(occluders: &[(Arc<CurveSet>, Mat4)], provider: &str) -> Result<WorldStrands> {
        let total: usize = occluders.iter().map(|(c, _)| c.points.len()).sum();
        if total > u32::MAX as usize {
            return Err(EngineError::InvalidScene(format!("{provider}: {total} hair points are too many")));
        }
        let mut points = Vec::with_capacity(total);
        let mut strands = Vec::new();
        let mut segments = 0;
        for (k, (curves, m)) in occluders.iter().enumerate() {
            let base = points.len();
            let len = curves.points.len();
            let scale = DMat3::from_mat4(m.as_dmat4()).determinant().abs().cbrt() as f32;
            let mut world: Vec<Vec4> = curves
                .points
                .par_iter()
                .with_min_len(4096)
                .map(|&(p, r)| m.transform_point3(p).extend(r * scale))
                .collect();
            points.append(&mut world);
            for (i, &start) in curves.strand_starts.iter().enumerate() {
                let start = start as usize;
                let end = curves.strand_starts.get(i + 1).map_or(len, |&e| e as usize);
                if start > end || end > len {
                    return Err(EngineError::InvalidScene(format!(
                        "{provider}: strand {i} of curve set {k} spans points {start}..{end} of {len}"
                    )));
                }
                if end - start >= 2 {
                    strands.push((base + start) as u32..(base + end) as u32);
                    segments += end - start - 1;
                }
            }
        }
        Ok(WorldStrands { points, strands, segments })
    }

    /// How many segments the strands have.
    pub fn segment_count(&self) -> usize {
        self.segments
    }

    /// Strands per chunk when they are drawn in parallel into per-chunk maps of
    /// `face_bytes` a face and merged: a few chunks per thread balance the load when
    /// other work shares the cores, bounded so that the maps (rarely more than three
    /// faces per chunk) stay within about half a gigabyte, and no chunk smaller than
    /// about 4096 segments, whose maps would cost more to merge than to draw.
    pub fn chunk_len(&self, face_bytes: usize) -> usize {
        let by_memory = ((512usize << 20) / (3 * face_bytes.max(1))).max(1);
        let chunks = (rayon::current_num_threads() * 2).min(by_memory).min(self.segments.div_ceil(4096)).max(1);
        self.strands.len().div_ceil(chunks).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_faces_are_right_handed_and_look_along_their_axes() {
        for (face, &(r, u, f)) in FACE_BASES.iter().enumerate() {
            assert_eq!(r, f.cross(u), "face {}", FACE_NAMES[face]);
            assert_eq!(dominant_face(f), face);
            assert_eq!(dominant_face(f + 0.3 * r - 0.2 * u), face);
            let c = clip_coords(face, 2.0 * f + 0.5 * r - 0.25 * u);
            assert_eq!(c, Vec3::new(0.5, -0.25, 2.0));
        }
    }

    #[test]
    fn the_matrix_agrees_with_the_clip_coordinates() {
        let light = Vec3::new(0.5, -1.0, 2.0);
        for face in 0..FACE_COUNT {
            let m = view_projection(face, light, 1e-3);
            let p = light + Vec3::new(0.3, -0.7, 1.1);
            let c = clip_coords(face, p - light);
            let h = m * p.extend(1.0);
            assert!((h.x - c.x).abs() < 1e-6 && (h.y - c.y).abs() < 1e-6 && (h.w - c.z).abs() < 1e-6, "{h} {c}");
            assert!((h.z - (c.z - 2e-3)).abs() < 1e-6);
        }
    }

    #[test]
    fn clipping_keeps_the_part_inside_the_frustum() {
        // From x/w = −2 to x/w = 2 at w = 1: the middle half is inside.
        let (t0, t1) = clip_segment(Vec3::new(-2.0, 0.0, 1.0), Vec3::new(2.0, 0.0, 1.0), 1e-3).unwrap();
        assert!((t0 - 0.25).abs() < 1e-6 && (t1 - 0.75).abs() < 1e-6);
        assert!(clip_segment(Vec3::new(2.0, 0.0, 1.0), Vec3::new(3.0, 0.0, 1.0), 1e-3).is_none());
        assert!(clip_segment(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, -2.0), 1e-3).is_none());
    }

    #[test]
    fn world_strands_keep_strands_of_two_points_or_more_and_scale_radii() {
        let curves = CurveSet {
            points: vec![(Vec3::ZERO, 0.1), (Vec3::X, 0.1), (Vec3::Y, 0.2), (Vec3::Z, 0.1), (Vec3::ONE, 0.1)],
            strand_starts: vec![0, 2, 3],
            strand_colours: vec![[1.0; 4]; 3],
            ..Default::default()
        };
        let m = Mat4::from_scale(Vec3::splat(2.0));
        let w = WorldStrands::new(&[(Arc::new(curves), m)], "test").unwrap();
        assert_eq!(w.strands, vec![0..2, 3..5]);
        assert_eq!(w.segment_count(), 2);
        assert_eq!(w.points[4], Vec4::new(2.0, 2.0, 2.0, 0.2));
        let bad = CurveSet { points: vec![(Vec3::ZERO, 0.1)], strand_starts: vec![0, 3], ..Default::default() };
        let e = WorldStrands::new(&[(Arc::new(bad), Mat4::IDENTITY)], "test").unwrap_err().to_string();
        assert!(e.contains("test: strand 0 of curve set 0 spans points 0..3 of 1"), "{e}");
    }
}
