//! The plugin seen as the shell sees it: registry, parameter table, factory, geometry,
//! export and determinism.

mod support;

use std::sync::Arc;

use grsh_engine::glam::{DMat4, DVec3};
use grsh_engine::{ColliderShape, Geometry, ParamArg, ParamSet, ParamValue, PrimitiveContext, Registry, ScriptFn};
use grsh_hair::{grow, Fields, HairPlugin, HairPrimitive, HairSpec, VectorField};
use support::{constant_vector, func, Scalp, ScalpFactory, HEAD_RADII};

fn registry(with_collider: bool) -> (Registry, Arc<std::sync::Mutex<Vec<ColliderShape>>>) {
    let mut r = Registry::new();
    r.add(HairPlugin).unwrap();
    let factory = ScalpFactory::default();
    let asked = factory.asked.clone();
    if with_collider {
        r.register_collider_factory(factory).unwrap();
    }
    (r, asked)
}

fn params(given: Vec<(&str, ParamArg)>) -> grsh_engine::Result<ParamSet> {
    let (r, _) = registry(false);
    let f = r.primitive_factory("hair").unwrap();
    ParamSet::check(f.params(), given.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
}

fn v(x: f64, y: f64, z: f64) -> ParamArg {
    ParamArg::Value(ParamValue::Vector(DVec3::new(x, y, z)))
}

fn n(x: f64) -> ParamArg {
    ParamArg::Value(ParamValue::Number(x))
}

#[test]
fn the_factory_is_gr_hair_and_lists_every_parameter() {
    let (r, _) = registry(false);
    let f = r.primitive_factory("hair").expect("hair registered");
    let names: Vec<&str> = f.params().iter().map(|p| p.name).collect();
    assert_eq!(
        names,
        [
            "centre",
            "radii",
            "density",
            "segments",
            "length",
            "force",
            "clip",
            "rigidity",
            "pore_angle",
            "jitter_length",
            "jitter_rigidity",
            "jitter_position",
            "jitter_angle",
            "seed",
            "colour",
            "alpha",
            "radius",
            "collision",
            "blend",
            "distribution",
            "max_strands",
            "guides",
            "volume",
            "lift",
            "scalp",
            "mask",
            "groups",
            "collider",
            "modifiers"
        ]
    );
    assert!(f
        .params()
        .iter()
        .all(|p| (p.default.is_some() || p.kind == grsh_engine::ParamKind::Modifiers) && !p.doc.is_empty()));
    let e = params(vec![("densty", n(5.0))]).unwrap_err().to_string();
    assert!(e.contains("unknown parameter `densty`; valid parameters are: centre, radii, density"), "{e}");
    // A plain (non-field) parameter refuses a function.
    let e = params(vec![("density", ParamArg::Function(constant_vector("f", DVec3::ZERO)))]).unwrap_err().to_string();
    assert!(e.contains("`density` must be"), "{e}");
}

#[test]
fn create_grows_hair_with_the_registry_s_collider_for_its_scalp() {
    let (r, asked) = registry(true);
    let f = r.primitive_factory("hair").unwrap();
    let centre = DVec3::new(0.0, 1.7, 0.1);
    let force: ScriptFn = func("style_force", |a, out| {
        out.extend_from_slice(&[0.0, -2.0, -0.5 * a[7].max(0.0)]);
        Ok(())
    });
    let p = params(vec![
        ("centre", v(centre.x, centre.y, centre.z)),
        ("radii", v(HEAD_RADII.x, HEAD_RADII.y, HEAD_RADII.z)),
        ("density", n(400.0)),
        ("segments", ParamArg::Value(ParamValue::Count(12))),
        ("length", ParamArg::Value(ParamValue::Count(2))),
        ("force", ParamArg::Function(force)),
        ("colour", v(0.5, 0.25, 0.125)),
        ("seed", n(0.0)),
        ("distribution", ParamArg::Value(ParamValue::Text("icosahedron".into()))),
    ])
    .unwrap();
    let prim = f.create(&p, &PrimitiveContext { registry: &r }).unwrap();
    assert_eq!(prim.type_name(), "hair");
    assert_eq!(*asked.lock().unwrap(), vec![ColliderShape::Ellipsoid { centre, radii: HEAD_RADII }]);
    let Geometry::Curves(curves) = prim.geometry().unwrap() else { panic!("hair describes curves") };
    assert!(curves.strand_count() > 1000);
    assert_eq!(curves.segment_count(), curves.strand_count() * 12);
    assert!(curves.strand_colours.iter().all(|c| *c == [0.5, 0.25, 0.125, 0.5]));
    assert!(curves.points.iter().all(|(_, r)| *r == 0.002));
    let stats = prim.statistics();
    let stat = |k: &str| stats.iter().find(|(n, _)| *n == k).map(|(_, v)| *v).unwrap();
    assert_eq!(stat("strands"), curves.strand_count() as f64);
    assert_eq!(stat("segments"), curves.segment_count() as f64);
    assert_eq!(stat("script_calls"), 12.0, "one force batch per joint");
    assert!(stat("seconds") >= stat("script_seconds") && stat("script_seconds") > 0.0);
    let scalp = Scalp { centre, radii: HEAD_RADII };
    assert!(curves.points.iter().all(|(p, _)| scalp.scaled_radius(p.as_dvec3()) > 1.0 - 1e-6));

    // Without `blend` the strands are opaque.
    let p = params(vec![("blend", ParamArg::Value(ParamValue::Bool(false))), ("density", n(100.0))]).unwrap();
    let Geometry::Curves(curves) = f.create(&p, &PrimitiveContext { registry: &r }).unwrap().geometry().unwrap() else {
        panic!()
    };
    assert!(curves.strand_colours.iter().all(|c| c[3] == 1.0));

    // Bad values from the script table are errors from `create`.
    for (key, value, want) in [
        ("segments", ParamArg::Value(ParamValue::Count(0)), "`segments`"),
        ("density", n(0.0), "`density` must be greater than 0"),
        ("alpha", n(2.0), "`alpha`"),
        ("seed", n(1.5), "`seed` must be a whole number"),
        ("distribution", ParamArg::Value(ParamValue::Text("spiral".into())), "\"rings\", \"icosahedron\""),
    ] {
        let p = params(vec![(key, value)]).unwrap();
        let e = f.create(&p, &PrimitiveContext { registry: &r }).err().unwrap().to_string();
        assert!(e.contains(want), "{want:?} missing from: {e}");
    }
}

#[test]
fn collision_without_a_collider_factory_is_a_clear_error() {
    let (r, _) = registry(false);
    let f = r.primitive_factory("hair").unwrap();
    let e = f.create(&params(vec![]).unwrap(), &PrimitiveContext { registry: &r }).err().unwrap().to_string();
    assert!(e.contains("no collider factory handles the scalp ellipsoid") && e.contains("collision = false"), "{e}");
    let p = params(vec![("collision", ParamArg::Value(ParamValue::Bool(false))), ("density", n(50.0))]).unwrap();
    assert!(f.create(&p, &PrimitiveContext { registry: &r }).is_ok());
}

fn exported(spec: &HairSpec, fields: &Fields) -> Vec<u8> {
    let prim = HairPrimitive::grow(spec.clone(), fields, &[Scalp::arc(spec.centre, spec.radii)]).unwrap();
    let mut out = Vec::new();
    prim.curves().write_mitsuba_to(&mut out, DMat4::from_translation(DVec3::new(0.0, 1.0, 0.0))).unwrap();
    out
}

#[test]
fn the_same_seed_gives_byte_identical_strands_and_another_seed_does_not() {
    let spec = HairSpec { radii: HEAD_RADII, density: 600.0, ..HairSpec::default() };
    let fields = Fields::default();
    let a = exported(&spec, &fields);
    assert_eq!(a, exported(&spec, &fields));
    assert_ne!(a, exported(&HairSpec { seed: 2, ..spec.clone() }, &fields));

    // Independent of the thread count and of whether the force is a constant or a
    // function returning that constant.
    let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    assert_eq!(a, one_thread.install(|| exported(&spec, &Fields::default())));
    let by_function = Fields {
        force: VectorField::Function(constant_vector("gravity", DVec3::new(0.0, -1.0, 0.0))),
        ..Fields::default()
    };
    assert_eq!(a, exported(&spec, &by_function));
    let strands = grow(&spec, &fields, &[Scalp::arc(spec.centre, spec.radii)]).unwrap();
    let again = grow(&spec, &by_function, &[Scalp::arc(spec.centre, spec.radii)]).unwrap();
    assert_eq!(strands.points, again.points);
}

#[test]
fn write_strands_writes_mitsuba_curves_atomically() {
    let spec = HairSpec { density: 50.0, segments: 4, ..HairSpec::default() };
    let prim = HairPrimitive::grow(spec.clone(), &Fields::default(), &[Scalp::arc(spec.centre, spec.radii)]).unwrap();
    let dir = std::env::temp_dir().join(format!("grsh-hair-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("hair.txt");
    let world_from_object = DMat4::from_scale(DVec3::splat(2.0));
    prim.write_strands(&path, world_from_object).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let curves = prim.curves();
    let blocks: Vec<&str> = text.trim_end().split("\n\n").collect();
    assert_eq!(blocks.len(), curves.strand_count());
    for (i, block) in blocks.iter().enumerate() {
        let lines: Vec<&str> = block.lines().collect();
        assert_eq!(lines.len(), 5);
        for (line, (p, r)) in lines.iter().zip(curves.strand(i)) {
            let nums: Vec<f32> = line.split(' ').map(|x| x.parse().unwrap()).collect();
            assert_eq!(nums, vec![p.x * 2.0, p.y * 2.0, p.z * 2.0, r * 2.0]);
        }
    }
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "no temporary file is left behind");
    std::fs::remove_dir_all(&dir).unwrap();
}
