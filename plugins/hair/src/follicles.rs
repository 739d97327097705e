//! Where strands grow: the follicle distributions over the scalp ellipsoid.
//!
//! Conventions: theta is the polar angle from the +y pole, in `[0, π]`; phi is the azimuth
//! about +y, `0` at +z and `π/2` at +x, in `[0, 2π)`. The follicle's offset from the
//! ellipsoid's centre is `(rx sinθ sinφ, ry cosθ, rz sinθ cosφ)`.

use std::f64::consts::{PI, TAU};

use grsh_engine::glam::DVec3;
use rayon::prelude::*;

use crate::rng::SplitMix64;
use crate::spec::{param_error, Distribution, HairSpec};
use grsh_engine::Result;

/// Where a strand grows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Follicle {
    /// Polar angle from +y, radians, `[0, π]`.
    pub theta: f64,
    /// Azimuth about +y from +z towards +x, radians, `[0, 2π)`.
    pub phi: f64,
    /// `(fx, fy, fz)`: the follicle relative to the ellipsoid's centre, object space.
    pub offset: DVec3,
    /// Index in the distribution before clipping; seeds the follicle's jitter.
    pub index: u32,
    /// The scalp's outward unit normal at the follicle.
    pub normal: DVec3,
}

impl Follicle {
    /// The five arguments of the length, rigidity and clipping functions.
    pub fn args(&self) -> [f64; 5] {
        [self.theta, self.phi, self.offset.x, self.offset.y, self.offset.z]
    }
}

/// The point of the ellipsoid at `(theta, phi)`, relative to its centre.
pub fn surface_offset(radii: DVec3, theta: f64, phi: f64) -> DVec3 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    DVec3::new(radii.x * st * sp, radii.y * ct, radii.z * st * cp)
}

/// `(theta, phi)` of a unit direction `q` (in scaled space, where the ellipsoid is the
/// unit sphere).
pub fn angles_of(q: DVec3) -> (f64, f64) {
    // atan2 rather than acos: accurate near the poles too.
    let theta = q.x.hypot(q.z).atan2(q.y);
    let mut phi = q.x.atan2(q.z);
    if phi < 0.0 {
        phi += TAU;
    }
    if phi >= TAU {
        phi = 0.0;
    }
    (theta, phi)
}

/// The outward unit normal of the ellipsoid at offset `o` from its centre.
pub fn surface_normal(radii: DVec3, o: DVec3) -> DVec3 {
    (o / (radii * radii)).normalize()
}

/// The unit tangent towards the south pole along the meridian (increasing theta).
pub fn meridian_south(radii: DVec3, theta: f64, phi: f64) -> DVec3 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    DVec3::new(radii.x * ct * sp, -radii.y * st, radii.z * ct * cp).normalize()
}

/// The surface area of the ellipsoid (Knud Thomsen's formula, within 1.1%).
pub fn ellipsoid_area(radii: DVec3) -> f64 {
    const P: f64 = 1.6075;
    let (a, b, c) = (radii.x.powf(P), radii.y.powf(P), radii.z.powf(P));
    4.0 * PI * ((a * b + a * c + b * c) / 3.0).powf(1.0 / P)
}

/// The mean horizontal radius² of a meridian, `(rx² + rz²)/2`, and the meridian's arc
/// speed `|∂P/∂θ|` at `theta`, averaged over phi in the squared sense.
fn meridian_speed(radii: DVec3, theta: f64) -> f64 {
    let h2 = 0.5 * (radii.x * radii.x + radii.z * radii.z);
    let (st, ct) = theta.sin_cos();
    (ct * ct * h2 + radii.y * radii.y * st * st).sqrt()
}

/// The length of a meridian from pole to pole.
fn meridian_length(radii: DVec3) -> f64 {
    const N: usize = 512;
    let h = PI / N as f64;
    (0..N).map(|i| meridian_speed(radii, (i as f64 + 0.5) * h)).sum::<f64>() * h
}

/// The perimeter of an ellipse with semi-axes `a`, `b` (Ramanujan's second formula).
fn ellipse_perimeter(a: f64, b: f64) -> f64 {
    if a + b == 0.0 {
        return 0.0;
    }
    let h = ((a - b) / (a + b)).powi(2);
    PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()))
}

/// One ring of latitude.
#[derive(Clone, Copy, Debug)]
struct Ring {
    theta: f64,
    count: u32,
    /// Offset of the first strand, as a fraction of the ring's phi spacing.
    shift: f64,
}

/// The follicle layout of a spec, counted before anything large is allocated.
#[derive(Clone, Debug)]
pub struct Layout {
    kind: LayoutKind,
    count: u64,
}

#[derive(Clone, Debug)]
enum LayoutKind {
    Rings { rings: Vec<Ring>, starts: Vec<u64> },
    Icosahedron { n: u64 },
}

/// `frac(j·golden ratio)`: ring shifts that never line up.
fn ring_shift(j: usize) -> f64 {
    (j as f64 * 0.618_033_988_749_894_8).fract()
}

impl Layout {
    /// Plans the distribution and checks the memory budget. The count is estimated from
    /// `area × density` first, so an absurd density fails at once (the message gives the
    /// estimate); otherwise it is counted exactly, before anything large is allocated.
    pub fn plan(spec: &HairSpec) -> Result<Layout> {
        let area = ellipsoid_area(spec.radii);
        let estimate = area * spec.density;
        let budget = spec.max_strands;
        // Counting exactly costs one step per ring, about sqrt(count): cheap up to 1e10.
        if estimate > (4.0 * budget as f64).max(1e10) {
            return Err(over_budget(spec, format!("about {estimate:.3e}"), area));
        }
        let points_error = |count: String| {
            param_error(format!(
                "{count} strands of {} segments make more points than the {} a curve set can index; lower \
                 `density` or `segments`",
                spec.segments,
                u32::MAX
            ))
        };
        if estimate * (spec.segments as f64 + 1.0) > 2.0 * u32::MAX as f64 {
            return Err(points_error(format!("about {estimate:.3e}")));
        }
        let s = spec.spacing();
        let layout = match spec.distribution {
            Distribution::Rings => {
                // Every ring holds at least one follicle, so more rings than the budget
                // allows strands is over it before the rings are made: a long, thin
                // ellipsoid (radii {1e-45, 2^31, 1e-300}) has almost no area, so the
                // estimate above passes, yet a meridian of 1e11 spacings.
                let rings = (meridian_length(spec.radii) / s).round();
                if rings.is_nan() || rings > budget as f64 {
                    return Err(over_budget(spec, format!("at least {rings:.3e} (one a ring)"), area));
                }
                let n_rings = (rings as usize).max(1);
                let dtheta = PI / n_rings as f64;
                let mut rings = Vec::with_capacity(n_rings);
                let mut starts = Vec::with_capacity(n_rings + 1);
                let mut total = 0u64;
                for j in 0..n_rings {
                    let theta = (j as f64 + 0.5) * dtheta;
                    let st = theta.sin();
                    let circumference = ellipse_perimeter(spec.radii.x * st, spec.radii.z * st);
                    let spacing = dtheta * meridian_speed(spec.radii, theta);
                    let count = ((circumference / spacing).round() as u32).max(1);
                    starts.push(total);
                    total += count as u64;
                    rings.push(Ring { theta, count, shift: ring_shift(j) });
                }
                starts.push(total);
                Layout { kind: LayoutKind::Rings { rings, starts }, count: total }
            }
            Distribution::Icosahedron => {
                // 10·n² + 2 points on a triangular grid of spacing h cover the area with
                // (√3/2)·h² each, so n follows from area × density.
                let n = (((estimate - 2.0).max(0.0) / 10.0).sqrt().round() as u64).max(1);
                Layout { kind: LayoutKind::Icosahedron { n }, count: 10 * n * n + 2 }
            }
        };
        if layout.count > budget {
            return Err(over_budget(spec, layout.count.to_string(), area));
        }
        if layout.count.saturating_mul(spec.segments as u64 + 1) > u32::MAX as u64 {
            return Err(points_error(layout.count.to_string()));
        }
        crate::grow::check_budget(layout.count, spec.segments)?;
        Ok(layout)
    }

    /// How many follicles the distribution has (before clipping).
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Every follicle, with position jitter applied.
    pub fn follicles(&self, spec: &HairSpec) -> Vec<Follicle> {
        let jitter = spec.jitter_position * spec.spacing();
        // The sines and cosines of (theta, phi) are taken once and shared by the offset and,
        // with jitter, the tangent frame: the same values `surface_offset`,
        // `meridian_south` and `ring_tangent` compute, at half the trigonometry (which
        // was a tenth of a constant-force groom's growth).
        let place = |index: u64, theta: f64, phi: f64| {
            let (st, ct) = theta.sin_cos();
            let (sp, cp) = phi.sin_cos();
            let r = spec.radii;
            let offset = DVec3::new(r.x * st * sp, r.y * ct, r.z * st * cp);
            if jitter > 0.0 {
                let south = DVec3::new(r.x * ct * sp, -r.y * st, r.z * ct * cp).normalize();
                let along = DVec3::new(r.x * cp, 0.0, -r.z * sp).normalize();
                jitter_follicle(spec, index as u32, offset, south, along, jitter)
            } else {
                Follicle { theta, phi, offset, index: index as u32, normal: surface_normal(r, offset) }
            }
        };
        match &self.kind {
            LayoutKind::Rings { rings, starts } => (0..self.count as usize)
                .into_par_iter()
                .with_min_len(1024)
                .map(|index| {
                    let index = index as u64;
                    let j = starts.partition_point(|&s| s <= index) - 1;
                    let ring = &rings[j];
                    let k = (index - starts[j]) as f64;
                    let phi = TAU * (k + ring.shift) / ring.count as f64;
                    place(index, ring.theta, if phi >= TAU { phi - TAU } else { phi })
                })
                .collect(),
            LayoutKind::Icosahedron { n } => icosahedron_points(*n)
                .into_par_iter()
                .enumerate()
                .map(|(i, q)| {
                    let (theta, phi) = angles_of(q);
                    place(i as u64, theta, phi)
                })
                .collect(),
        }
    }
}

fn over_budget(spec: &HairSpec, count: String, area: f64) -> grsh_engine::EngineError {
    param_error(format!(
        "`density` {} gives {count} strands over this scalp (area {area:.4} square units), more than \
         `max_strands` = {} (the memory budget); lower `density` or raise `max_strands`",
        spec.density, spec.max_strands
    ))
}

/// Moves a follicle by up to `jitter` along the surface, in a uniformly random direction
/// and distance within that disc, and re-projects it onto the ellipsoid.
fn jitter_follicle(spec: &HairSpec, index: u32, offset: DVec3, south: DVec3, along: DVec3, jitter: f64) -> Follicle {
    let mut rng = SplitMix64::for_follicle(spec.seed, u64::from(index));
    let r = jitter * rng.unit().sqrt();
    let (s, c) = (TAU * rng.unit()).sin_cos();
    // An orthonormal basis of the tangent plane (the two tangents are not perpendicular
    // on a non-uniform ellipsoid), so the move is at most `jitter` long.
    let along = (along - south * along.dot(south)).normalize();
    let moved = offset + south * (r * c) + along * (r * s);
    let q = (moved / spec.radii).normalize();
    let (theta, phi) = angles_of(q);
    // `q·radii` is `surface_offset(radii, theta, phi)` to rounding, without the trigonometry.
    let offset = q * spec.radii;
    Follicle { theta, phi, offset, index, normal: surface_normal(spec.radii, offset) }
}

/// The grid points of an icosahedron inscribed in the unit sphere, each face subdivided
/// `n` times, projected onto the sphere: 12 vertices, `n − 1` points per edge and the
/// faces' interior points, each once (`10·n² + 2` in all).
fn icosahedron_points(n: u64) -> Vec<DVec3> {
    let g = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v = Vec::with_capacity(12);
    for a in [-1.0, 1.0] {
        for b in [-g, g] {
            v.push(DVec3::new(0.0, a, b));
            v.push(DVec3::new(a, b, 0.0));
            v.push(DVec3::new(b, 0.0, a));
        }
    }
    // Edges have length 2 in these coordinates; faces are triangles of edges.
    let edge = |i: usize, j: usize| ((v[i] - v[j]).length_squared() - 4.0).abs() < 1e-9;
    let mut edges = Vec::new();
    let mut faces = Vec::new();
    for i in 0..12 {
        for j in i + 1..12 {
            if edge(i, j) {
                edges.push((i, j));
                for k in j + 1..12 {
                    if edge(i, k) && edge(j, k) {
                        faces.push((i, j, k));
                    }
                }
            }
        }
    }
    debug_assert_eq!((edges.len(), faces.len()), (30, 20));
    let nf = n as f64;
    let mut points = Vec::with_capacity((10 * n * n + 2) as usize);
    points.extend(v.iter().map(|p| p.normalize()));
    for &(i, j) in &edges {
        for k in 1..n {
            points.push(v[i].lerp(v[j], k as f64 / nf).normalize());
        }
    }
    for &(a, b, c) in &faces {
        let (ab, ac) = (v[b] - v[a], v[c] - v[a]);
        for i in 1..n {
            for j in 1..n - i {
                points.push((v[a] + ab * (i as f64 / nf) + ac * (j as f64 / nf)).normalize());
            }
        }
    }
    debug_assert_eq!(points.len() as u64, 10 * n * n + 2);
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_round_trip() {
        let radii = DVec3::new(0.9, 1.1, 1.0);
        for &(t, p) in &[(0.3, 0.0), (1.2, 1.5), (2.9, 4.0), (PI / 2.0, PI / 2.0)] {
            let o = surface_offset(radii, t, p);
            let (t2, p2) = angles_of(o / radii);
            assert!((t - t2).abs() < 1e-12 && (p - p2).abs() < 1e-12, "{t} {p} -> {t2} {p2}");
        }
        // phi = π/2 is +x; theta = 0 is +y; phi = 0 is +z.
        assert!((surface_offset(radii, PI / 2.0, PI / 2.0) - DVec3::new(0.9, 0.0, 0.0)).length() < 1e-12);
        assert!((surface_offset(radii, 0.0, 1.0) - DVec3::new(0.0, 1.1, 0.0)).length() < 1e-12);
        assert!((surface_offset(radii, PI / 2.0, 0.0) - DVec3::new(0.0, 0.0, 1.0)).length() < 1e-12);
    }

    #[test]
    fn icosahedron_counts() {
        for n in 1..6 {
            let pts = icosahedron_points(n);
            assert_eq!(pts.len() as u64, 10 * n * n + 2);
            for (i, a) in pts.iter().enumerate() {
                for b in &pts[i + 1..] {
                    assert!((*a - *b).length() > 1e-6, "duplicate point");
                }
            }
        }
    }

    #[test]
    fn area_formula_is_exact_for_spheres() {
        assert!((ellipsoid_area(DVec3::splat(2.0)) - 16.0 * PI).abs() < 1e-9);
        assert!((meridian_length(DVec3::ONE) - PI).abs() < 1e-5);
    }
}

/// A mesh scalp (`scalp = 'head.obj'`): the mesh and the follicles on it that the mask
/// kept.
#[derive(Clone, PartialEq)]
pub struct ScalpMesh {
    pub file: String,
    pub mesh: grsh_engine::TriangleMesh,
    pub follicles: Vec<Follicle>,
    /// The mesh's whole area.
    pub area: f64,
}

impl std::fmt::Debug for ScalpMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ScalpMesh({}, {} triangles, {} follicles)",
            self.file,
            self.mesh.triangles.len(),
            self.follicles.len()
        )
    }
}

/// Candidate follicles spread by area over the mesh's triangles (those `chosen` marks,
/// or all): triangle `t` of area `A` gets `floor(A·density + u_t)` points (`u_t` uniform
/// per triangle), each uniform in the triangle, with the face's unit normal; `(theta,
/// phi)` and the offset are taken from the spec's centre and radii, as for the ellipsoid.
/// Also returns each candidate's `(x, y, z, u, v)` for the mask: `u, v` are its texture
/// coordinates, interpolated from the triangle's corners, when the file has them, else its
/// barycentric coordinates in its triangle.
pub fn mesh_candidates(
    spec: &HairSpec,
    surface: &grsh_engine::obj::ObjSurface,
    chosen: Option<&[bool]>,
) -> Result<(Vec<Follicle>, Vec<f64>)> {
    let mesh = &surface.mesh;
    let tri = |t: &[u32; 3]| {
        let p = |i: u32| mesh.positions[i as usize].as_dvec3();
        (p(t[0]), p(t[1]), p(t[2]))
    };
    let is_chosen = |ti: usize| chosen.is_none_or(|c| c[ti]);
    let area: f64 = mesh
        .triangles
        .iter()
        .enumerate()
        .filter(|(ti, _)| is_chosen(*ti))
        .map(|(_, t)| {
            let (a, b, c) = tri(t);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let estimate = area * spec.density;
    if estimate > spec.max_strands as f64 {
        return Err(param_error(format!(
            "`density` {} gives about {estimate:.0} strands over the scalp mesh (area {area:.4} square units), more than \
             `max_strands` = {}; lower `density` or raise `max_strands`",
            spec.density, spec.max_strands
        )));
    }
    let mut follicles = Vec::with_capacity(estimate as usize + 16);
    let mut args = Vec::with_capacity(5 * (estimate as usize + 16));
    for (ti, t) in mesh.triangles.iter().enumerate() {
        if !is_chosen(ti) {
            continue;
        }
        let (a, b, c) = tri(t);
        let cross = (b - a).cross(c - a);
        let area = 0.5 * cross.length();
        let Some(normal) = cross.try_normalize() else { continue };
        let mut rng = SplitMix64::for_follicle(spec.seed ^ 0x5ca1_9000, ti as u64);
        let count = (area * spec.density + rng.unit()).floor() as usize;
        for _ in 0..count {
            let (r1, r2) = (rng.unit().sqrt(), rng.unit());
            let (u, v) = (r1 * (1.0 - r2), r1 * r2);
            let x = a + (b - a) * u + (c - a) * v;
            let offset = x - spec.centre;
            let (theta, phi) = angles_of((offset / spec.radii).normalize_or(DVec3::Y));
            follicles.push(Follicle { theta, phi, offset, index: follicles.len() as u32, normal });
            let (s, t) = match surface.texcoords.get(ti) {
                Some([ta, tb, tc]) => {
                    let at =
                        |k: usize| ta[k] as f64 + (tb[k] as f64 - ta[k] as f64) * u + (tc[k] as f64 - ta[k] as f64) * v;
                    (at(0), at(1))
                }
                None => (u, v),
            };
            args.extend_from_slice(&[x.x, x.y, x.z, s, t]);
        }
    }
    Ok((follicles, args))
}
