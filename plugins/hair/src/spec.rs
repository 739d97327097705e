//! The hair's plain parameters ([`HairSpec`]), its field parameters ([`Fields`]), the
//! parameter table and the checks on both.

use grsh_engine::glam::DVec3;
use grsh_engine::{EngineError, FieldParam, ParamSet, ParamSpec, ParamValue, Result, Returns, ScriptFn};

use crate::follicles::ScalpMesh;

/// How follicles are spread over the scalp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Distribution {
    /// The seed's: rings of latitude evenly spaced in theta, strands evenly spaced in phi
    /// along each ring so that both spacings are about `1/sqrt(density)`.
    #[default]
    Rings,
    /// The seed's alternative: an inscribed icosahedron whose faces are subdivided into
    /// triangular grids, projected onto the ellipsoid.
    Icosahedron,
}

impl Distribution {
    pub const NAMES: [&'static str; 2] = ["rings", "icosahedron"];

    pub fn name(self) -> &'static str {
        match self {
            Distribution::Rings => "rings",
            Distribution::Icosahedron => "icosahedron",
        }
    }

    pub fn from_name(name: &str) -> Option<Distribution> {
        match name {
            "rings" => Some(Distribution::Rings),
            "icosahedron" => Some(Distribution::Icosahedron),
            _ => None,
        }
    }
}

/// Every non-field parameter of a hair primitive, checked. See the crate documentation
/// for the table of parameters, defaults and units.
#[derive(Clone, Debug, PartialEq)]
pub struct HairSpec {
    /// Centre of the scalp ellipsoid, object space.
    pub centre: DVec3,
    /// Semi-axes of the scalp ellipsoid along x, y, z (scene units).
    pub radii: DVec3,
    /// Strands per unit of scalp area; the nominal spacing is `1/sqrt(density)`.
    pub density: f64,
    /// Segments per strand, `k`.
    pub segments: u32,
    /// Tilt of the root direction from the surface normal towards the south pole, degrees.
    pub pore_angle: f64,
    /// Relative jitter of each strand's length: `L·(1 + jitter_length·U(−1, 1))`.
    pub jitter_length: f64,
    /// Relative jitter of each strand's rigidity.
    pub jitter_rigidity: f64,
    /// Follicles move by up to `jitter_position·spacing` along the surface.
    pub jitter_position: f64,
    /// The root direction turns by up to this many degrees, in a random direction.
    pub jitter_angle: f64,
    pub seed: u64,
    /// Linear RGB, each component ≥ 0.
    pub colour: DVec3,
    /// Pixel coverage for the blending pass, in (0, 1].
    pub alpha: f64,
    /// Strand radius for ray tracing and export, scene units.
    pub radius: f64,
    pub collision: bool,
    pub blend: bool,
    pub distribution: Distribution,
    /// The memory budget: more follicles than this is an error, found before allocating.
    pub max_strands: u64,
    /// Guide strands to grow under the fields; the others are interpolated from them
    /// (0: every strand is grown).
    pub guides: u64,
    /// Thickness of the hair layer at the bottom of the scalp, scene units: strands are
    /// kept above the strands beneath them (0: off, every strand may lie on the scalp).
    pub volume: f64,
    /// 0..1: roots stand up (the pore angle shrinks by this fraction) and stiffen.
    pub lift: f64,
    /// A mesh scalp and its follicles (`scalp = 'head.obj'`); `None`: the ellipsoid.
    pub scalp: Option<std::sync::Arc<crate::follicles::ScalpMesh>>,
}

impl Default for HairSpec {
    fn default() -> HairSpec {
        HairSpec {
            centre: DVec3::ZERO,
            radii: DVec3::ONE,
            density: 2000.0,
            segments: 16,
            pore_angle: 20.0,
            jitter_length: 0.1,
            jitter_rigidity: 0.1,
            jitter_position: 0.3,
            jitter_angle: 5.0,
            seed: 1,
            colour: DVec3::new(0.35, 0.22, 0.12),
            alpha: 0.5,
            radius: 0.002,
            collision: true,
            blend: true,
            distribution: Distribution::Rings,
            max_strands: 2_000_000,
            guides: 0,
            volume: 0.0,
            lift: 0.0,
            scalp: None,
        }
    }
}

/// A clipping plane: `(x − point)·normal > 0` is the side that is cut away.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub point: DVec3,
    /// Need not be unit length; must not be zero.
    pub normal: DVec3,
}

impl Plane {
    pub fn new(point: DVec3, normal: DVec3) -> Plane {
        Plane { point, normal }
    }

    /// Positive on the cut side (in units of `|normal|`).
    #[inline]
    pub fn side(&self, x: DVec3) -> f64 {
        (x - self.point).dot(self.normal)
    }
}

/// A number per follicle: a constant or `f(theta, phi, fx, fy, fz)`.
#[derive(Clone)]
pub enum NumberField {
    Const(f64),
    Function(ScriptFn),
}

/// A vector per strand point: a constant or `f(theta, phi, fx, fy, fz, x, y, z)`.
#[derive(Clone)]
pub enum VectorField {
    Const(DVec3),
    Function(ScriptFn),
}

/// Clipping planes per follicle: a constant list or `f(theta, phi, fx, fy, fz)`.
#[derive(Clone)]
pub enum PlanesField {
    Const(Vec<Plane>),
    Function(ScriptFn),
}

/// The hair's four field parameters: the seed's `length_function`, `force_function` and
/// `clipping_function`, and the rigidity.
#[derive(Clone)]
pub struct Fields {
    /// Strand length, scene units, > 0.
    pub length: NumberField,
    /// Force at a point of a strand, object space.
    pub force: VectorField,
    /// Planes that cut the strand.
    pub clip: PlanesField,
    /// Flexural rigidity EI, > 0.
    pub rigidity: NumberField,
}

impl Default for Fields {
    fn default() -> Fields {
        Fields {
            length: NumberField::Const(1.0),
            force: VectorField::Const(DVec3::new(0.0, -1.0, 0.0)),
            clip: PlanesField::Const(Vec::new()),
            rigidity: NumberField::Const(1.0),
        }
    }
}

pub(crate) fn param_error(message: String) -> EngineError {
    EngineError::Param(message)
}

/// The parameter table of `gr.hair`, with the defaults of [`HairSpec::default`] and
/// [`Fields::default`].
pub fn param_specs() -> Vec<ParamSpec> {
    let d = HairSpec::default();
    let v = ParamValue::Vector;
    let n = ParamValue::Number;
    vec![
        ParamSpec::optional("centre", v(d.centre), "centre of the scalp ellipsoid, object space, scene units"),
        ParamSpec::optional("radii", v(d.radii), "semi-axes of the scalp ellipsoid along x, y, z, scene units, each > 0"),
        ParamSpec::optional("density", n(d.density), "strands per unit of scalp area (> 0); spacing is 1/sqrt(density)"),
        ParamSpec::optional("segments", ParamValue::Count(d.segments as u64), "segments per strand (k >= 1)"),
        ParamSpec::field(
            "length",
            Returns::Number,
            n(1.0),
            "length_function(theta, phi, fx, fy, fz) or a constant: strand length, scene units, > 0",
        ),
        ParamSpec::field(
            "force",
            Returns::Vector,
            v(DVec3::new(0.0, -1.0, 0.0)),
            "force_function(theta, phi, fx, fy, fz, x, y, z) or a constant: force on the strand at (x, y, z), object space",
        ),
        ParamSpec::field(
            "clip",
            Returns::Planes,
            ParamValue::Planes(Vec::new()),
            "clipping_function(theta, phi, fx, fy, fz) or a constant list of planes {{point}, {normal}}; the normal's side is cut",
        ),
        ParamSpec::field(
            "rigidity",
            Returns::Number,
            n(1.0),
            "flexural rigidity EI (force x length^2), > 0: a number or f(theta, phi, fx, fy, fz)",
        ),
        ParamSpec::optional("pore_angle", n(d.pore_angle), "tilt of the root from the surface normal towards the south pole, degrees, 0..90"),
        ParamSpec::optional("jitter_length", n(d.jitter_length), "relative jitter of strand length, 0 <= j < 1"),
        ParamSpec::optional("jitter_rigidity", n(d.jitter_rigidity), "relative jitter of rigidity, 0 <= j < 1"),
        ParamSpec::optional("jitter_position", n(d.jitter_position), "follicle jitter along the surface, fraction of the spacing, 0..1"),
        ParamSpec::optional("jitter_angle", n(d.jitter_angle), "jitter of the root direction, degrees, 0..90"),
        ParamSpec::optional("seed", n(d.seed as f64), "seed of the jitter: a whole number >= 0"),
        ParamSpec::optional("colour", v(d.colour), "hair colour, linear RGB, each >= 0"),
        ParamSpec::optional("alpha", n(d.alpha), "pixel coverage of a strand for the blending pass, in (0, 1]"),
        ParamSpec::optional("radius", n(d.radius), "strand radius for ray tracing and export, scene units, > 0"),
        ParamSpec::optional("collision", ParamValue::Bool(d.collision), "keep strands out of the scalp ellipsoid"),
        ParamSpec::optional("blend", ParamValue::Bool(d.blend), "pixel-blend strands with alpha (false: opaque, alpha 1)"),
        ParamSpec::optional("distribution", ParamValue::Text(d.distribution.name().into()), "\"rings\" or \"icosahedron\""),
        ParamSpec::optional("max_strands", ParamValue::Count(d.max_strands), "memory budget: most follicles allowed"),
        ParamSpec::optional(
            "guides",
            n(0.0),
            "guide strands grown under the fields (the force is called guides x segments times); the rest follow the nearest guides; 0: every strand is grown",
        ),
        ParamSpec::optional(
            "volume",
            n(0.0),
            "hair stacks instead of lying on the scalp: thickness of the layer at the bottom of the scalp, scene units, >= 0 (0: off)",
        ),
        ParamSpec::optional(
            "lift",
            n(0.0),
            "roots stand up and stiffen, 0..1: the pore angle x (1 - lift), root rigidity x (1 + 20 lift)",
        ),
        ParamSpec::optional(
            "scalp",
            ParamValue::Text(String::new()),
            "an OBJ file whose triangles are the scalp: follicles spread by area at `density` per unit area where `mask` > 0 (\"\": the ellipsoid)",
        ),
        ParamSpec::field(
            "mask",
            Returns::Number,
            n(1.0),
            "with `scalp`: f(x, y, z, u, v) -> weight per candidate follicle (u, v: its OBJ texture coordinates, or barycentric in its triangle when the file has none); kept where > 0, with probability min(weight, 1)",
        ),
        ParamSpec::optional(
            "groups",
            ParamValue::Text(String::new()),
            "with `scalp`: names of OBJ objects (o), groups (g) or materials (usemtl), separated by spaces; only their faces grow hair (\"\": every face)",
        ),
        ParamSpec::optional(
            "collider",
            ParamValue::Text("ellipsoid".into()),
            "what collision keeps strands out of: \"ellipsoid\" (centre, radii), \"scalp\" (the scalp mesh) or an OBJ file (a closed mesh)",
        ),
        ParamSpec::modifiers(
            "modifiers",
            "strand modifiers applied after growth, in order: {{'clump', {count = 300}}, {'curl', {radius = 0.02}}, ...} (grsh --plugins lists them)",
        ),
    ]
}

fn number_field(params: &ParamSet, key: &str) -> Result<NumberField> {
    Ok(match params.field(key)? {
        FieldParam::Function(f) => NumberField::Function(f.clone()),
        FieldParam::Const(ParamValue::Number(x)) => NumberField::Const(*x),
        FieldParam::Const(ParamValue::Count(c)) => NumberField::Const(*c as f64),
        FieldParam::Const(v) => return Err(param_error(format!("`{key}` must be a number or a function, got {v:?}"))),
    })
}

impl HairSpec {
    /// Reads and checks a parameter set made against [`param_specs`].
    pub fn from_params(params: &ParamSet) -> Result<(HairSpec, Fields)> {
        let seed = params.number("seed")?;
        if !(seed >= 0.0 && seed.fract() == 0.0 && seed < 2f64.powi(64)) {
            return Err(param_error(format!("`seed` must be a whole number >= 0, got {seed}")));
        }
        let segments = params.count("segments")?;
        let guides = params.number("guides")?;
        if !(guides >= 0.0 && guides.fract() == 0.0 && guides <= 1e12) {
            return Err(param_error(format!("`guides` must be a whole number >= 0, got {guides}")));
        }
        let distribution = params.text("distribution")?;
        let spec = HairSpec {
            centre: params.vector("centre")?,
            radii: params.vector("radii")?,
            density: params.number("density")?,
            segments: u32::try_from(segments).unwrap_or(u32::MAX),
            pore_angle: params.number("pore_angle")?,
            jitter_length: params.number("jitter_length")?,
            jitter_rigidity: params.number("jitter_rigidity")?,
            jitter_position: params.number("jitter_position")?,
            jitter_angle: params.number("jitter_angle")?,
            seed: seed as u64,
            colour: params.vector("colour")?,
            alpha: params.number("alpha")?,
            radius: params.number("radius")?,
            collision: params.bool("collision")?,
            blend: params.bool("blend")?,
            distribution: Distribution::from_name(distribution).ok_or_else(|| {
                param_error(format!(
                    "`distribution` must be one of {}, got {distribution:?}",
                    Distribution::NAMES.map(|n| format!("\"{n}\"")).join(", ")
                ))
            })?,
            max_strands: params.count("max_strands")?,
            guides: params.number("guides")? as u64,
            volume: params.number("volume")?,
            lift: params.number("lift")?,
            scalp: None,
        };
        let mut spec = spec;
        let file = params.text("scalp")?;
        if !file.is_empty() {
            spec.validate()?;
            spec.scalp = Some(std::sync::Arc::new(ScalpMesh::load(&spec, file, params)?));
        }
        let force = match params.field("force")? {
            FieldParam::Function(f) => VectorField::Function(f.clone()),
            FieldParam::Const(ParamValue::Vector(v)) => VectorField::Const(*v),
            FieldParam::Const(v) => {
                return Err(param_error(format!("`force` must be a vector or a function, got {v:?}")))
            }
        };
        let clip = match params.field("clip")? {
            FieldParam::Function(f) => PlanesField::Function(f.clone()),
            FieldParam::Const(ParamValue::Planes(p)) => {
                PlanesField::Const(p.iter().map(|&[a, n]| Plane::new(a, n)).collect())
            }
            FieldParam::Const(v) => {
                return Err(param_error(format!("`clip` must be a list of planes or a function, got {v:?}")))
            }
        };
        let fields = Fields {
            length: number_field(params, "length")?,
            force,
            clip,
            rigidity: number_field(params, "rigidity")?,
        };
        spec.validate()?;
        fields.validate()?;
        Ok((spec, fields))
    }

    /// Checks every value's range; the messages name the parameter, the value and what
    /// was expected.
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, want: &str, got: String| Err(param_error(format!("`{key}` must be {want}, got {got}")));
        let v3 = |v: DVec3| format!("{{{}, {}, {}}}", v.x, v.y, v.z);
        if !self.centre.is_finite() {
            return bad("centre", "three finite numbers", v3(self.centre));
        }
        if !(self.radii.is_finite() && self.radii.min_element() > 0.0) {
            return bad("radii", "three numbers greater than 0 (scene units)", v3(self.radii));
        }
        if !(self.density.is_finite() && self.density > 0.0) {
            return bad("density", "greater than 0 (strands per unit of scalp area)", self.density.to_string());
        }
        if self.segments == 0 || self.segments > 1 << 16 {
            return bad("segments", "a whole number from 1 to 65536", self.segments.to_string());
        }
        if !(0.0..=90.0).contains(&self.pore_angle) {
            return bad("pore_angle", "from 0 to 90 (degrees from the surface normal)", self.pore_angle.to_string());
        }
        for (key, j) in [("jitter_length", self.jitter_length), ("jitter_rigidity", self.jitter_rigidity)] {
            if !(0.0..1.0).contains(&j) {
                return bad(key, "at least 0 and less than 1 (a fraction)", j.to_string());
            }
        }
        if !(0.0..=1.0).contains(&self.jitter_position) {
            return bad("jitter_position", "from 0 to 1 (a fraction of the spacing)", self.jitter_position.to_string());
        }
        if !(0.0..=90.0).contains(&self.jitter_angle) {
            return bad("jitter_angle", "from 0 to 90 (degrees)", self.jitter_angle.to_string());
        }
        if !(self.colour.is_finite() && self.colour.min_element() >= 0.0) {
            return bad("colour", "three numbers >= 0 (linear RGB)", v3(self.colour));
        }
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return bad("alpha", "in (0, 1] (pixel coverage)", self.alpha.to_string());
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return bad("radius", "greater than 0 (scene units)", self.radius.to_string());
        }
        if !(self.volume.is_finite() && self.volume >= 0.0) {
            return bad("volume", "at least 0 (scene units)", self.volume.to_string());
        }
        if !(0.0..=1.0).contains(&self.lift) {
            return bad("lift", "from 0 to 1", self.lift.to_string());
        }
        if self.guides > self.max_strands {
            return bad("guides", "a whole number from 0 to `max_strands`", self.guides.to_string());
        }
        if self.max_strands == 0 {
            return bad("max_strands", "at least 1", "0".into());
        }
        Ok(())
    }

    /// The nominal spacing of follicles, `1/sqrt(density)`, scene units.
    pub fn spacing(&self) -> f64 {
        1.0 / self.density.sqrt()
    }
}

impl Fields {
    /// Checks the constant fields (functions are checked per value, as they return).
    pub fn validate(&self) -> Result<()> {
        for (key, field, what) in [
            ("length", &self.length, "a positive length (scene units)"),
            ("rigidity", &self.rigidity, "a positive flexural rigidity"),
        ] {
            if let NumberField::Const(x) = field {
                if !(x.is_finite() && *x > 0.0) {
                    return Err(param_error(format!("`{key}` must be {what}, got {x}")));
                }
            }
        }
        if let VectorField::Const(f) = &self.force {
            if !f.is_finite() {
                return Err(param_error(format!("`force` must be finite, got {{{}, {}, {}}}", f.x, f.y, f.z)));
            }
        }
        if let PlanesField::Const(planes) = &self.clip {
            for (i, p) in planes.iter().enumerate() {
                if !(p.point.is_finite() && p.normal.is_finite() && p.normal.length_squared() > 0.0) {
                    return Err(param_error(format!(
                        "`clip` plane {} must have a finite point and a non-zero normal, got point {{{}, {}, {}}} \
                         and normal {{{}, {}, {}}}",
                        i + 1,
                        p.point.x,
                        p.point.y,
                        p.point.z,
                        p.normal.x,
                        p.normal.y,
                        p.normal.z
                    )));
                }
            }
        }
        Ok(())
    }
}

/// The triangles of `surface` whose face has one of the space-separated `groups` names
/// (object, group or material), or `None` for every triangle when `groups` is empty.
fn chosen_triangles(surface: &grsh_engine::obj::ObjSurface, file: &str, groups: &str) -> Result<Option<Vec<bool>>> {
    let wanted: Vec<&str> = groups.split_whitespace().collect();
    if wanted.is_empty() {
        return Ok(None);
    }
    let label_chosen: Vec<bool> =
        surface.labels.iter().map(|names| names.iter().any(|n| wanted.contains(&n.as_str()))).collect();
    let chosen: Vec<bool> = surface.label_of.iter().map(|&l| label_chosen[l as usize]).collect();
    if !chosen.contains(&true) {
        let mut names: Vec<&str> = surface.labels.iter().flatten().map(String::as_str).collect();
        names.sort_unstable();
        names.dedup();
        let known = if names.is_empty() { "none".to_string() } else { names.join(", ") };
        return Err(param_error(format!(
            "`groups` {groups:?}: no face of `scalp` {file:?} is in one; its objects, groups and materials: {known}"
        )));
    }
    Ok(Some(chosen))
}

impl crate::follicles::ScalpMesh {
    /// Loads `file`, spreads candidate follicles over it (see
    /// [`crate::follicles::mesh_candidates`]) over the faces the `groups` of `params` name
    /// (every face when it is empty), and keeps those the `mask` field weighs above 0, each
    /// with probability `min(weight, 1)`.
    pub fn load(spec: &HairSpec, file: &str, params: &ParamSet) -> Result<crate::follicles::ScalpMesh> {
        let surface = grsh_engine::obj::load_obj_surface(std::path::Path::new(file))
            .map_err(|e| param_error(format!("`scalp` {file:?}: {e}")))?;
        if surface.mesh.triangles.is_empty() {
            return Err(param_error(format!("`scalp` {file:?} has no triangles")));
        }
        let chosen = chosen_triangles(&surface, file, params.text("groups")?)?;
        let (candidates, args) = crate::follicles::mesh_candidates(spec, &surface, chosen.as_deref())?;
        let mesh = surface.mesh;
        let weights: Vec<f64> = match params.field("mask")? {
            FieldParam::Const(ParamValue::Number(x)) => vec![*x; candidates.len()],
            FieldParam::Const(v) => {
                return Err(param_error(format!("`mask` must be a number or a function, got {v:?}")))
            }
            FieldParam::Function(f) => {
                let mut out = Vec::with_capacity(candidates.len());
                if !candidates.is_empty() {
                    f.call_rows(&args, 5, Returns::Number, &mut out).map_err(|(row, e)| {
                        param_error(format!(
                            "`mask` function {} failed at x, y, z = {:.4}, {:.4}, {:.4}: {e}",
                            f.describe(),
                            args[row * 5],
                            args[row * 5 + 1],
                            args[row * 5 + 2]
                        ))
                    })?;
                }
                if out.len() != candidates.len() {
                    return Err(param_error(format!(
                        "`mask` function {} gave {} numbers for {} follicles",
                        f.describe(),
                        out.len(),
                        candidates.len()
                    )));
                }
                out
            }
        };
        let mut follicles = Vec::with_capacity(candidates.len());
        for (f, w) in candidates.into_iter().zip(weights) {
            let keep = w >= 1.0
                || (w > 0.0 && crate::rng::SplitMix64::for_follicle(spec.seed ^ 0x3a5c, f.index as u64).unit() < w);
            if keep {
                follicles.push(crate::follicles::Follicle { index: follicles.len() as u32, ..f });
            }
        }
        let area = mesh
            .triangles
            .iter()
            .map(|t| {
                let p = |i: u32| mesh.positions[i as usize].as_dvec3();
                0.5 * (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0])).length()
            })
            .sum();
        Ok(crate::follicles::ScalpMesh { file: file.to_string(), mesh, follicles, area })
    }
}
