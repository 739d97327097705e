//! The physically based reference scenes (`../shared/reference/hair-pbr/*/scene.json`,
//! rendered by Mitsuba 3): loading one as engine values, and the error metric of its
//! README (`rel_mae = mean|a − b| / mean b`, `rel_bias = |mean a − mean b| / mean b`).
//!
//! `grsh bench pbr` and the reference tests use it; the tests also render the same scenes
//! from Lua scripts to check the `gr` side.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use grsh_engine::glam::{DMat4, DVec3, Vec3};
use grsh_engine::primitives::SpherePrimitive;
use grsh_engine::scene::FlatInstance;
use grsh_engine::{
    Camera, CurveSet, FlatScene, FrameSettings, Geometry, HairMaterial, Image, Material, NodeId, ParamValue, Pigment,
    PointLight, Primitive,
};
use serde_json::Value;

/// A reference scene as engine values.
pub struct ReferenceScene {
    pub name: String,
    pub dir: PathBuf,
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
    pub lights: Vec<PointLight>,
    pub ambient: Vec3,
    pub scene: FlatScene,
    /// `renderer = 'path'` with the scene's `max_depth` and `rr_depth`.
    pub settings: FrameSettings,
    pub strands_file: PathBuf,
    pub hair: HairMaterial,
    pub max_depth: u32,
    pub albedo: Option<Vec3>,
}

struct Strands(Arc<CurveSet>);

impl Primitive for Strands {
    fn type_name(&self) -> &str {
        "curves"
    }
    fn geometry(&self) -> grsh_engine::Result<Geometry> {
        Ok(Geometry::Curves(self.0.clone()))
    }
}

fn vec3(v: &Value, what: &str) -> Result<DVec3, String> {
    let a = v.as_array().filter(|a| a.len() == 3).ok_or_else(|| format!("{what} is not three numbers"))?;
    let n: Vec<f64> = a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect();
    Ok(DVec3::new(n[0], n[1], n[2]))
}

fn number(v: &Value, key: &str) -> Result<f64, String> {
    v.get(key).and_then(Value::as_f64).ok_or_else(|| format!("`{key}` is missing or not a number"))
}

/// Loads `dir/scene.json` and its strands.
pub fn load(dir: &Path) -> Result<ReferenceScene, String> {
    let json_path = dir.join("scene.json");
    let text = std::fs::read_to_string(&json_path).map_err(|e| format!("cannot read {}: {e}", json_path.display()))?;
    let d: Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", json_path.display()))?;
    let fail = |m: String| format!("{}: {m}", json_path.display());
    let (camera, width, height) = camera_and_film(&d).map_err(fail)?;
    let mut lights = Vec::new();
    for l in d["lights"].as_array().into_iter().flatten() {
        lights.push(PointLight {
            position: vec3(&l["position"], "light position").map_err(fail)?,
            colour: vec3(&l["intensity_rgb"], "light intensity").map_err(fail)?.as_vec3(),
            falloff: [0.0, 0.0, 1.0],
        });
    }
    let ambient = match d.get("environment") {
        Some(Value::Object(_)) => vec3(&d["environment"]["radiance_rgb"], "environment").map_err(fail)?.as_vec3(),
        _ => Vec3::ZERO,
    };
    let mut scene = FlatScene::default();
    let mut strands_file = PathBuf::new();
    let mut hair = HairMaterial::default();
    let mut albedo = None;
    for (i, s) in d["shapes"].as_array().into_iter().flatten().enumerate() {
        let (prim, material): (Arc<dyn Primitive>, Material) = match s["type"].as_str() {
            Some("curves") => {
                strands_file = dir.join(s["file"].as_str().ok_or_else(|| fail("a curves shape has no file".into()))?);
                let curves = grsh_engine::read_strands(&strands_file).map_err(|e| e.to_string())?;
                let b = &s["bsdf"];
                hair = HairMaterial {
                    pigment: Pigment::Melanin {
                        eumelanin: number(b, "eumelanin").map_err(fail)? as f32,
                        pheomelanin: number(b, "pheomelanin").map_err(fail)? as f32,
                    },
                    roughness: number(b, "longitudinal_roughness").map_err(fail)? as f32,
                    azimuthal_roughness: number(b, "azimuthal_roughness").map_err(fail)? as f32,
                    tilt: number(b, "scale_tilt_deg").map_err(fail)? as f32,
                    ior: number(b, "int_ior").map_err(fail)? as f32,
                };
                let m = Material { hair: Some(hair), ..Material::phong(Vec3::splat(0.3), Vec3::ZERO, 0.0) };
                (Arc::new(Strands(Arc::new(curves))), m)
            }
            Some("sphere") => {
                let c = vec3(&s["center"], "sphere centre").map_err(fail)?.as_vec3();
                let r = number(s, "radius").map_err(fail)? as f32;
                let kd = vec3(&s["bsdf"]["albedo_rgb"], "sphere albedo").map_err(fail)?.as_vec3();
                albedo = Some(kd);
                (Arc::new(SpherePrimitive::new(c, r)), Material::phong(kd, Vec3::ZERO, 0.0))
            }
            other => return Err(fail(format!("shape {i} has a type grsh does not load here: {other:?}"))),
        };
        scene.prototypes.push(prim);
        scene.instances.push(FlatInstance {
            prototype: i,
            world_from_object: DMat4::IDENTITY,
            material: Some(material),
            node: NodeId(i as u32),
        });
    }
    let integrator = &d["integrator"];
    let max_depth = number(integrator, "max_depth").map_err(fail)? as u32;
    let settings = FrameSettings::new()
        .with("renderer", ParamValue::Text("path".into()))
        .with("max_depth", ParamValue::Number(f64::from(max_depth)))
        .with("rr_depth", ParamValue::Number(number(integrator, "rr_depth").map_err(fail)?));
    Ok(ReferenceScene {
        name: dir.file_name().map_or("scene".into(), |n| n.to_string_lossy().into_owned()),
        dir: dir.to_path_buf(),
        width,
        height,
        camera,
        lights,
        ambient,
        scene,
        settings,
        strands_file,
        hair,
        max_depth,
        albedo,
    })
}

/// The README's metrics of image `a` against reference `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    /// Per channel, then all channels pooled.
    pub rel_mae: [f64; 4],
    pub rel_bias: [f64; 4],
    /// rel_mae after averaging 4 × 4 pixel blocks of both images.
    pub rel_mae_binned: f64,
}

/// Compares two images of the same size.
pub fn compare(a: &Image, b: &Image) -> Result<Metrics, String> {
    if a.width != b.width || a.height != b.height {
        return Err(format!("sizes differ: {}x{} and {}x{}", a.width, a.height, b.width, b.height));
    }
    let mut mae = [0.0f64; 4];
    let mut ma = [0.0f64; 4];
    let mut mb = [0.0f64; 4];
    for (x, y) in a.colour.iter().zip(&b.colour) {
        for c in 0..3 {
            let (p, q) = (f64::from(x[c]), f64::from(y[c]));
            mae[c] += (p - q).abs();
            ma[c] += p;
            mb[c] += q;
        }
    }
    for v in [&mut mae, &mut ma, &mut mb] {
        v[3] = v[0] + v[1] + v[2];
    }
    let mut rel_mae = [0.0; 4];
    let mut rel_bias = [0.0; 4];
    for c in 0..4 {
        rel_mae[c] = mae[c] / mb[c].max(1e-30);
        rel_bias[c] = (ma[c] - mb[c]).abs() / mb[c].max(1e-30);
    }
    let bin = |img: &Image| -> Vec<f64> {
        let (bw, bh) = (img.width / 4, img.height / 4);
        let mut out = vec![0.0; (bw * bh * 3) as usize];
        for y in 0..bh * 4 {
            for x in 0..bw * 4 {
                let c = img.colour[img.index(x, y)];
                let i = ((y / 4) * bw + x / 4) as usize * 3;
                for k in 0..3 {
                    out[i + k] += f64::from(c[k]) / 16.0;
                }
            }
        }
        out
    };
    let (ba, bb) = (bin(a), bin(b));
    let num: f64 = ba.iter().zip(&bb).map(|(p, q)| (p - q).abs()).sum();
    let den: f64 = bb.iter().sum();
    Ok(Metrics { rel_mae, rel_bias, rel_mae_binned: num / den.max(1e-30) })
}

/// The reference folder beside the repository (`../shared/reference/hair-pbr`), if any.
pub fn default_dir() -> Option<PathBuf> {
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/hair-pbr");
    here.is_dir().then_some(here)
}

/// A scene description (`scene.json`, in the reference scenes' format; see their README)
/// as a grsh script that renders it with the `path` renderer to `out`, so that grsh and
/// Mitsuba can be run on one file, each as a whole process. Besides the references'
/// `curves` and `sphere` shapes it knows `mesh`: an OBJ `file` (relative to the scene's
/// folder), a `transform` (a list of `["translate", [x, y, z]]`, `["rotate", "x"|"y"|"z",
/// degrees]` and `["scale", [x, y, z]]`, outermost first) and a diffuse `bsdf`.
/// `hair_frame` is the path renderer's option of that name: `"mitsuba"` reproduces the
/// frame Mitsuba 3.9 shaded the references with, `"fibre"` is grsh's own.
pub fn lua_script(scene_json: &Path, out: &Path, spp: u32, seed: u64, hair_frame: &str) -> Result<String, String> {
    let text = std::fs::read_to_string(scene_json).map_err(|e| format!("cannot read {}: {e}", scene_json.display()))?;
    let d: Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", scene_json.display()))?;
    let dir = scene_json.parent().unwrap_or(Path::new("."));
    let fail = |m: String| format!("{}: {m}", scene_json.display());
    let v = |x: DVec3| format!("{{{}, {}, {}}}", x.x, x.y, x.z);
    let q = |p: &Path| format!("{:?}", p.to_string_lossy());
    let lua_vec = |val: &Value, what: &str| vec3(val, what).map(v).map_err(fail);
    let mut s = String::from("local root = gr.node('root')\n");
    for (i, shape) in d["shapes"].as_array().into_iter().flatten().enumerate() {
        let file = |key: &str| -> Result<String, String> {
            let f = shape[key].as_str().ok_or_else(|| fail(format!("shape {i} has no `{key}`")))?;
            Ok(q(&dir.join(f)))
        };
        match shape["type"].as_str() {
            Some("curves") => {
                let b = &shape["bsdf"];
                let n = |k: &str| number(b, k).map_err(fail);
                s += &format!(
                    "local s{i} = gr.curves('shape{i}', {})\n\
                     s{i}:set_material(gr.hair_material{{eumelanin = {}, pheomelanin = {}, roughness = {}, azimuthal_roughness = {}, tilt = {}, ior = {}}})\n\
                     root:add_child(s{i})\n",
                    file("file")?,
                    n("eumelanin")?,
                    n("pheomelanin")?,
                    n("longitudinal_roughness")?,
                    n("azimuthal_roughness")?,
                    n("scale_tilt_deg")?,
                    n("int_ior")?
                );
            }
            Some(kind @ ("sphere" | "mesh")) => {
                let kd = lua_vec(&shape["bsdf"]["albedo_rgb"], "a diffuse albedo")?;
                // One node per transform, so that the script's era (which orders a node's
                // own transforms) does not matter.
                let mut parent = "root".to_string();
                let mut k = 0;
                let mut node = |s: &mut String, parent: &mut String, op: String| {
                    s.push_str(&format!(
                        "local t{i}_{k} = gr.node('t{i}_{k}')\nt{i}_{k}:{op}\n{parent}:add_child(t{i}_{k})\n"
                    ));
                    *parent = format!("t{i}_{k}");
                    k += 1;
                };
                let prim = if kind == "sphere" {
                    let c = vec3(&shape["center"], "a sphere's centre").map_err(fail)?;
                    let r = number(shape, "radius").map_err(fail)?;
                    node(&mut s, &mut parent, format!("translate({}, {}, {})", c.x, c.y, c.z));
                    node(&mut s, &mut parent, format!("scale({r}, {r}, {r})"));
                    format!("gr.sphere('shape{i}')")
                } else {
                    for op in shape["transform"].as_array().into_iter().flatten() {
                        let op = op.as_array().ok_or_else(|| fail(format!("shape {i}: a transform is not a list")))?;
                        let call = match (op.first().and_then(Value::as_str), op.get(1), op.get(2)) {
                            (Some(f @ ("translate" | "scale")), Some(x), None) => {
                                let x = vec3(x, "a transform's vector").map_err(fail)?;
                                format!("{f}({}, {}, {})", x.x, x.y, x.z)
                            }
                            (Some("rotate"), Some(Value::String(axis)), Some(deg)) if deg.is_number() => {
                                format!("rotate('{axis}', {deg})")
                            }
                            _ => return Err(fail(format!("shape {i}: cannot read the transform {op:?}"))),
                        };
                        node(&mut s, &mut parent, call);
                    }
                    format!("gr.mesh('shape{i}', {})", file("file")?)
                };
                s += &format!(
                    "local s{i} = {prim}\ns{i}:set_material(gr.material({kd}, {{0, 0, 0}}, 0))\n{parent}:add_child(s{i})\n"
                );
            }
            other => return Err(fail(format!("shape {i} has a type grsh does not load here: {other:?}"))),
        }
    }
    let film = &d["film"];
    let cam = &d["camera"];
    let eye = vec3(&cam["eye"], "camera.eye").map_err(fail)?;
    let target = vec3(&cam["target"], "camera.target").map_err(fail)?;
    let mut lights = Vec::new();
    for l in d["lights"].as_array().into_iter().flatten() {
        lights.push(format!(
            "gr.light({}, {}, {{0, 0, 1}})",
            lua_vec(&l["position"], "a light's position")?,
            lua_vec(&l["intensity_rgb"], "a light's intensity")?
        ));
    }
    let ambient = match d.get("environment") {
        Some(Value::Object(_)) => lua_vec(&d["environment"]["radiance_rgb"], "the environment")?,
        _ => "{0, 0, 0}".into(),
    };
    let integrator = &d["integrator"];
    s += &format!(
        "gr.render(root, {}, {}, {}, {}, {}, {}, {}, {ambient}, {{{}}},\n  {{renderer = 'path', samples = {spp}, seed = {seed}, max_depth = {}, rr_depth = {}, hair_frame = {hair_frame:?}}})\n",
        q(out),
        number(film, "width").map_err(fail)?,
        number(film, "height").map_err(fail)?,
        v(eye),
        v(target - eye),
        lua_vec(&cam["up"], "camera.up")?,
        number(cam, "fov_deg").map_err(fail)?,
        lights.join(", "),
        number(integrator, "max_depth").map_err(fail)?,
        number(integrator, "rr_depth").map_err(fail)?,
    );
    Ok(s)
}

/// The camera and film size of a `scene.json`.
pub fn camera_of(scene_json: &Path) -> Result<(Camera, u32, u32), String> {
    let text = std::fs::read_to_string(scene_json).map_err(|e| format!("cannot read {}: {e}", scene_json.display()))?;
    let d: Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", scene_json.display()))?;
    camera_and_film(&d).map_err(|m| format!("{}: {m}", scene_json.display()))
}

/// A scene description's camera and film size.
fn camera_and_film(d: &Value) -> Result<(Camera, u32, u32), String> {
    let cam = &d["camera"];
    let eye = vec3(&cam["eye"], "camera.eye")?;
    let target = vec3(&cam["target"], "camera.target")?;
    let camera =
        Camera { eye, view: target - eye, up: vec3(&cam["up"], "camera.up")?, fov_y_degrees: number(cam, "fov_deg")? };
    let film = &d["film"];
    Ok((camera, number(film, "width")? as u32, number(film, "height")? as u32))
}
