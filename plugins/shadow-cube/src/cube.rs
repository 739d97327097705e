//! The cubes themselves: building one per light from world-space strands, and looking
//! points up in them.

use std::fmt;
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::cube_faces::WorldStrands;
use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::{CurveSet, EngineError, PointLight, Result, ShadowProvider};
use rayon::prelude::*;

use crate::raster::{clip_coords, dominant_face, view_projection, FaceMaps, LazyMap, Raster, FACE_COUNT};
use crate::ShadowCubeOptions;

/// The default [`ShadowCubeOptions::depth_bias`]: 1 % of the stored depth.
pub const DEFAULT_DEPTH_BIAS: f32 = 0.01;

/// The largest resolution accepted: six maps of 16384² `f32`s are 6 GiB per light.
pub const MAX_RESOLUTION: u32 = 16384;

/// Where a point falls in a cube: its face, texel and face-axis depth, with the depth
/// stored there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Texel {
    pub face: usize,
    /// Column, from `x/w = −1`.
    pub x: u32,
    /// Row, from `y/w = −1`.
    pub y: u32,
    /// The point's depth along the face's axis.
    pub depth: f32,
    /// The nearest hair depth stored in the texel (`+∞` if none).
    pub stored: f32,
}

/// One light's six depth maps and their matrices.
pub struct ShadowCube {
    light: Vec3,
    near: f32,
    resolution: u32,
    maps: [Vec<f32>; FACE_COUNT],
    matrices: [Mat4; FACE_COUNT],
}

impl fmt::Debug for ShadowCube {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let drawn: Vec<usize> = (0..FACE_COUNT).filter(|&i| !self.maps[i].is_empty()).collect();
        f.debug_struct("ShadowCube")
            .field("light", &self.light)
            .field("resolution", &self.resolution)
            .field("faces_with_hair", &drawn)
            .finish_non_exhaustive()
    }
}

impl ShadowCube {
    /// The light's position, as the maps were rendered from it.
    pub fn light(&self) -> Vec3 {
        self.light
    }

    pub fn resolution(&self) -> u32 {
        self.resolution
    }

    /// The depth below which points count as at the light (and are lit).
    pub fn near(&self) -> f32 {
        self.near
    }

    /// Face `face`'s map (row-major, `resolution²` texels of face-axis depth, or empty
    /// when no hair reached the face) and its world-to-clip matrix. Panics if
    /// `face >= 6`.
    pub fn face(&self, face: usize) -> (&[f32], Mat4) {
        (&self.maps[face], self.matrices[face])
    }

    /// Where `point` falls, or `None` for a point at the light (or not finite).
    pub fn locate(&self, point: Vec3) -> Option<Texel> {
        let d = point - self.light;
        let face = dominant_face(d);
        let c = clip_coords(face, d);
        if !(c.is_finite() && c.z > self.near) {
            return None;
        }
        let res = self.resolution as usize;
        let half = 0.5 * self.resolution as f32;
        let iw = 1.0 / c.z;
        let (x, y) = (cell((c.x * iw + 1.0) * half, res), cell((c.y * iw + 1.0) * half, res));
        let map = &self.maps[face];
        let stored = if map.is_empty() { f32::INFINITY } else { map[y * res + x] };
        Some(Texel { face, x: x as u32, y: y as u32, depth: c.z, stored })
    }

    /// 1 when `point` is lit by this cube's light, 0 when hair shadows it (with PCF, the
    /// lit fraction of the 2×2 texels around it).
    pub fn visibility(&self, point: Vec3, options: &ShadowCubeOptions) -> f32 {
        let d = point - self.light;
        let face = dominant_face(d);
        let c = clip_coords(face, d);
        if !(c.is_finite() && c.z > self.near) {
            return 1.0;
        }
        let map = &self.maps[face];
        if map.is_empty() {
            return 1.0;
        }
        let res = self.resolution as usize;
        let half = 0.5 * self.resolution as f32;
        // The same arithmetic as the rasteriser's, so a strand's own points find its texels.
        let iw = 1.0 / c.z;
        let (sx, sy) = ((c.x * iw + 1.0) * half, (c.y * iw + 1.0) * half);
        let scale = 1.0 + options.depth_bias;
        let lit = |x: usize, y: usize| if c.z > map[y * res + x] * scale { 0.0 } else { 1.0 };
        if !options.pcf {
            return lit(cell(sx, res), cell(sy, res));
        }
        // Bilinear weights over the four texels whose centres surround the point.
        let (u, v) = (sx - 0.5, sy - 0.5);
        let (fu, fv) = (u - u.floor(), v - v.floor());
        let (x0, y0) = (u.floor() as i64, v.floor() as i64);
        let clamp = |i: i64| i.clamp(0, res as i64 - 1) as usize;
        let (xa, xb, ya, yb) = (clamp(x0), clamp(x0 + 1), clamp(y0), clamp(y0 + 1));
        let top = lit(xa, ya) * (1.0 - fu) + lit(xb, ya) * fu;
        let bottom = lit(xa, yb) * (1.0 - fu) + lit(xb, yb) * fu;
        top * (1.0 - fv) + bottom * fv
    }

    fn render(light: Vec3, resolution: u32, options: &ShadowCubeOptions, hair: &WorldStrands) -> ShadowCube {
        let res = resolution as usize;
        let near = 1e-5 * (1.0 + light.abs().max_element());
        let raster = Raster { res, near, widen: options.widen };
        // Per-chunk maps merged by minimum, so the maps do not depend on the thread count.
        let chunk_len = hair.chunk_len(res * res * 4);
        let maps = hair
            .strands
            .par_chunks(chunk_len)
            .map(|chunk| {
                let mut maps = FaceMaps::default();
                for strand in chunk {
                    for i in strand.start as usize..strand.end as usize - 1 {
                        let (a, b) = (hair.points[i], hair.points[i + 1]);
                        raster.segment(&mut maps, a.truncate() - light, a.w, b.truncate() - light, b.w);
                    }
                }
                maps
            })
            .reduce(FaceMaps::default, FaceMaps::merge);
        ShadowCube {
            light,
            near,
            resolution,
            maps: maps.0.map(LazyMap::into_depths),
            matrices: std::array::from_fn(|face| view_projection(face, light, near)),
        }
    }
}

/// The texel column or row holding screen coordinate `s`, clamped into the map.
#[inline]
fn cell(s: f32, res: usize) -> usize {
    (s as usize).min(res - 1)
}

/// The provider: one [`ShadowCube`] per light, in the render's light order.
pub struct ShadowCubes {
    cubes: Vec<ShadowCube>,
    resolution: u32,
    options: ShadowCubeOptions,
    segments: usize,
    build_seconds: f64,
}

impl fmt::Debug for ShadowCubes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ShadowCubes")
            .field("cubes", &self.cubes)
            .field("options", &self.options)
            .field("segments", &self.segments)
            .field("build_seconds", &self.build_seconds)
            .finish()
    }
}

impl ShadowCubes {
    /// Renders the cube of every light from the strands of `occluders` (each curve set
    /// with its world-from-object matrix), `resolution²` texels per face.
    pub fn build(
        lights: &[PointLight],
        occluders: &[(Arc<CurveSet>, Mat4)],
        resolution: u32,
        options: ShadowCubeOptions,
    ) -> Result<ShadowCubes> {
        let start = Instant::now();
        if !(1..=MAX_RESOLUTION).contains(&resolution) {
            return Err(EngineError::Param(format!(
                "shadow-cube: resolution must be 1 to {MAX_RESOLUTION} texels, got {resolution}"
            )));
        }
        if !(options.depth_bias.is_finite() && options.depth_bias >= 0.0) {
            return Err(EngineError::Param(format!(
                "shadow-cube: depth bias must be finite and >= 0, got {}",
                options.depth_bias
            )));
        }
        if let Some((i, l)) = lights.iter().enumerate().find(|(_, l)| !l.position.as_vec3().is_finite()) {
            return Err(EngineError::InvalidScene(format!(
                "shadow-cube: light {i} is at {}, which is not a finite f32 position",
                l.position
            )));
        }
        let hair = WorldStrands::new(occluders, "shadow-cube")?;
        let cubes =
            lights.iter().map(|l| ShadowCube::render(l.position.as_vec3(), resolution, &options, &hair)).collect();
        Ok(ShadowCubes {
            cubes,
            resolution,
            options,
            segments: hair.segment_count(),
            build_seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// How many lights (cubes) it was built for.
    pub fn light_count(&self) -> usize {
        self.cubes.len()
    }

    pub fn resolution(&self) -> u32 {
        self.resolution
    }

    pub fn options(&self) -> &ShadowCubeOptions {
        &self.options
    }

    /// Strand segments drawn (into each cube).
    pub fn segment_count(&self) -> usize {
        self.segments
    }

    /// Wall seconds [`ShadowCubes::build`] took, all lights together.
    pub fn build_seconds(&self) -> f64 {
        self.build_seconds
    }

    /// The cube of light `light`.
    pub fn cube(&self, light: usize) -> Option<&ShadowCube> {
        self.cubes.get(light)
    }

    /// [`ShadowCube::face`] of light `light`. Panics if `light` or `face` is out of range.
    pub fn face(&self, light: usize, face: usize) -> (&[f32], Mat4) {
        self.cubes[light].face(face)
    }
}

impl ShadowProvider for ShadowCubes {
    /// See the crate docs; a light index out of range is lit.
    fn visibility(&self, light: usize, point: Vec3) -> f32 {
        self.cubes.get(light).map_or(1.0, |c| c.visibility(point, &self.options))
    }
}
