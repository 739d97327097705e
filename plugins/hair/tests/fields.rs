//! The field functions: argument conventions, clipping, and bad returns.

mod support;

use std::cell::RefCell;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::rc::Rc;

use grsh_engine::glam::DVec3;
use grsh_engine::{FieldError, ScriptFn};
use grsh_hair::{grow, Fields, HairSpec, Layout, NumberField, Plane, PlanesField, Strands, VectorField};
use support::{func, polyline_length, rust_fn, Scalp, HEAD_RADII};

type Rows = Rc<RefCell<Vec<Vec<f64>>>>;

/// A function that records every argument row and returns `value(args)`.
fn recording(name: &str, rows: &Rows, value: impl Fn(&[f64]) -> Vec<f64> + 'static) -> ScriptFn {
    let rows = rows.clone();
    func(name, move |a, out| {
        rows.borrow_mut().push(a.to_vec());
        out.extend(value(a));
        Ok(())
    })
}

fn head(centre: DVec3) -> HairSpec {
    HairSpec { centre, radii: HEAD_RADII, density: 300.0, ..HairSpec::default() }
}

fn colliders(spec: &HairSpec) -> Vec<std::sync::Arc<dyn grsh_engine::Collider>> {
    vec![Scalp::arc(spec.centre, spec.radii)]
}

#[test]
fn field_functions_get_theta_phi_and_the_follicle_offset_by_the_documented_conventions() {
    let centre = DVec3::new(1.0, 2.0, -3.0);
    let spec = head(centre);
    let (lengths, rigidities, clips, forces): (Rows, Rows, Rows, Rows) = Default::default();
    let force_batches = rust_fn("force", {
        let forces = forces.clone();
        move |a: &[f64], out: &mut Vec<f64>| {
            forces.borrow_mut().push(a.to_vec());
            out.extend_from_slice(&[0.0, -1.0, 0.0]);
            Ok(())
        }
    });
    let fields = Fields {
        length: NumberField::Function(recording("length", &lengths, |_| vec![0.5])),
        rigidity: NumberField::Function(recording("rigidity", &rigidities, |_| vec![1.0])),
        clip: PlanesField::Function(recording("clip", &clips, |_| vec![])),
        force: VectorField::Function(force_batches.clone()),
    };
    let strands = grow(&spec, &fields, &colliders(&spec)).unwrap();
    let n = strands.len();
    assert_eq!(n as u64, Layout::plan(&spec).unwrap().count());

    // One call per follicle for each of length, rigidity and clip, with the same rows.
    assert_eq!(lengths.borrow().len(), n);
    assert_eq!(*lengths.borrow(), *rigidities.borrow());
    assert_eq!(*lengths.borrow(), *clips.borrow());
    let r = HEAD_RADII;
    for (i, a) in lengths.borrow().iter().enumerate() {
        let (theta, phi) = (a[0], a[1]);
        assert!((0.0..=PI).contains(&theta) && (0.0..TAU).contains(&phi), "{a:?}");
        let want = DVec3::new(r.x * theta.sin() * phi.sin(), r.y * theta.cos(), r.z * theta.sin() * phi.cos());
        let got = DVec3::new(a[2], a[3], a[4]);
        assert!((got - want).length() < 1e-12, "{got} vs {want}");
        // The root is centre + (fx, fy, fz).
        assert_eq!(strands.follicles[i].args().to_vec(), *a);
        assert!((strands.strand(i)[0] - (centre + got)).length() < 1e-15);
    }
    // Orientation: theta = 0 is the +y pole, phi = π/2 is +x and phi = 0 is +z.
    let rows = lengths.borrow();
    let argmax = |c: usize| rows.iter().max_by(|a, b| a[c].total_cmp(&b[c])).unwrap().clone();
    assert!(argmax(3)[0] < 0.1, "highest follicle {:?}", argmax(3));
    let x = argmax(2);
    assert!((x[1] - FRAC_PI_2).abs() < 0.1 && (x[0] - FRAC_PI_2).abs() < 0.1, "rightmost follicle {x:?}");
    let z = argmax(4);
    assert!(z[1].min(TAU - z[1]) < 0.1 && (z[0] - FRAC_PI_2).abs() < 0.1, "frontmost follicle {z:?}");

    // Force: joint-major, one batch per joint over every strand; (x, y, z) is the point
    // p_{i−1} where joint i sits, in object space.
    assert_eq!(*force_batches.batches.borrow(), spec.segments as u64);
    // clip: one `call` per follicle; length, rigidity: one `call_rows` each; force: one per joint.
    assert_eq!(strands.stats.script_calls, n as u64 + 2 + spec.segments as u64);
    assert_eq!(strands.stats.script_rows, (3 + spec.segments as u64) * n as u64);
    let forces = forces.borrow();
    assert_eq!(forces.len(), n * spec.segments as usize);
    for (row, a) in forces.iter().enumerate() {
        let (joint, s) = (row / n, row % n);
        assert_eq!(a[..5], rows[s][..]);
        assert_eq!(DVec3::new(a[5], a[6], a[7]), strands.strand(s)[joint]);
    }
}

/// Every point of every strand on the kept side of its planes.
fn assert_clipped(strands: &Strands, planes: impl Fn(usize) -> Vec<Plane>) {
    for i in 0..strands.len() {
        for plane in planes(i) {
            for p in strands.strand(i) {
                assert!(plane.side(*p) <= 1e-12, "strand {i} point {p} is on the cut side of {plane:?}");
            }
        }
    }
}

#[test]
fn planes_truncate_strands_where_they_first_cross_and_remove_strands_rooted_on_a_cut_side() {
    let spec = head(DVec3::new(0.0, 0.5, 0.0));
    let centre = spec.centre;
    // A "face" plane (roots in front of z = 0.35 go: a bald face) and a plane below which
    // the hair is cut (y < centre.y − 0.2, relative to the head), with a normal that is
    // not unit length.
    let face = Plane::new(centre + DVec3::new(0.0, 0.0, 0.35), DVec3::new(0.0, 0.0, 1.0));
    let cut = Plane::new(centre + DVec3::new(0.0, -0.2, 0.0), DVec3::new(0.0, -3.0, 0.0));
    let planes = vec![face, cut];
    let long = Fields {
        length: NumberField::Const(2.0),
        force: VectorField::Const(DVec3::new(0.0, -4.0, 0.0)),
        ..Fields::default()
    };
    let fields = Fields { clip: PlanesField::Const(planes.clone()), ..long.clone() };
    let strands = grow(&spec, &fields, &colliders(&spec)).unwrap();
    assert_clipped(&strands, |_| planes.clone());

    // Exactly the follicles whose roots are on the kept side of both planes grow.
    let all = Layout::plan(&spec).unwrap().follicles(&spec);
    let kept: Vec<u32> =
        all.iter().filter(|f| planes.iter().all(|p| p.side(centre + f.offset) <= 0.0)).map(|f| f.index).collect();
    assert_eq!(strands.follicles.iter().map(|f| f.index).collect::<Vec<_>>(), kept);
    assert!(kept.len() < all.len() * 3 / 4 && kept.len() > all.len() / 4, "{} of {}", kept.len(), all.len());
    assert_eq!(strands.stats.removed as usize, all.len() - kept.len());
    assert!(strands.follicles.iter().all(|f| f.offset.z <= 0.35 && f.offset.y >= -0.2));

    // Truncated strands end on a plane and are shorter; the others have their length.
    let truncated = strands.clipped.iter().filter(|c| **c).count();
    assert!(truncated > strands.len() / 3, "{truncated} truncated of {}", strands.len());
    assert_eq!(strands.stats.truncated as usize, truncated);
    let unclipped = grow(&spec, &long, &colliders(&spec)).unwrap();
    assert_eq!(kept.len(), strands.len());
    for (i, &index) in kept.iter().enumerate() {
        let s = strands.strand(i);
        let l = polyline_length(s);
        if strands.clipped[i] {
            let end = *s.last().unwrap();
            assert!(planes.iter().any(|p| p.side(end).abs() < 1e-12), "strand {i} ends at {end}, on no plane");
            assert!(l < strands.lengths[i]);
            // Up to the cut, it is the strand that would have grown.
            let whole = unclipped.strand(index as usize);
            assert_eq!(s[..s.len() - 1], whole[..s.len() - 1]);
            // And the cut is at the first crossing: the unclipped strand's next point is
            // the first one on a cut side.
            assert!(planes.iter().any(|p| p.side(whole[s.len() - 1]) > 0.0));
        } else {
            assert!((l / strands.lengths[i] - 1.0).abs() < 1e-6);
        }
    }

    // A clipping *function* giving the same planes gives the same strands.
    let by_function = Fields {
        clip: PlanesField::Function(func("face_planes", move |_, out| {
            for p in [face, cut] {
                out.extend_from_slice(&[p.point.x, p.point.y, p.point.z, p.normal.x, p.normal.y, p.normal.z]);
            }
            Ok(())
        })),
        ..long.clone()
    };
    let again = grow(&spec, &by_function, &colliders(&spec)).unwrap();
    assert_eq!(again.points, strands.points);
    assert_eq!(again.starts, strands.starts);

    // Joint-major growth (a force function) drops truncated strands from later batches
    // and still grows exactly the same strands.
    let rows_per_batch: Rows = Default::default();
    let force = rust_fn("gravity", {
        let rows = rows_per_batch.clone();
        move |_: &[f64], out: &mut Vec<f64>| {
            rows.borrow_mut().push(vec![]);
            out.extend_from_slice(&[0.0, -4.0, 0.0]);
            Ok(())
        }
    });
    let joint_major = Fields { force: VectorField::Function(force.clone()), ..fields.clone() };
    let again = grow(&spec, &joint_major, &colliders(&spec)).unwrap();
    assert_eq!(again.points, strands.points);
    assert_eq!(again.starts, strands.starts);
    assert_eq!(again.clipped, strands.clipped);
    let grown_segments: u64 = strands.stats.segments;
    assert!((rows_per_batch.borrow().len() as u64) < kept.len() as u64 * spec.segments as u64);
    assert!(rows_per_batch.borrow().len() as u64 >= grown_segments);
}

#[test]
fn clipping_functions_may_differ_per_follicle() {
    // Cut each strand by a plane across its own path, at a height depending on phi:
    // per-follicle planes, found from the arguments.
    let spec = HairSpec { collision: false, jitter_position: 0.0, ..head(DVec3::ZERO) };
    let plane_for = |a: &[f64]| {
        let root = DVec3::new(a[2], a[3], a[4]);
        Plane::new(root + DVec3::new(0.0, -0.2 - 0.1 * a[1].sin().abs(), 0.0), DVec3::new(0.0, -1.0, 0.0))
    };
    let fields = Fields {
        clip: PlanesField::Function(func("per_follicle", move |a, out| {
            let p = plane_for(a);
            out.extend_from_slice(&[p.point.x, p.point.y, p.point.z, p.normal.x, p.normal.y, p.normal.z]);
            Ok(())
        })),
        length: NumberField::Const(1.5),
        ..Fields::default()
    };
    let strands = grow(&spec, &fields, &[]).unwrap();
    assert_clipped(&strands, |i| vec![plane_for(&strands.follicles[i].args())]);
    assert!(strands.clipped.iter().filter(|c| **c).count() > strands.len() / 2);
}

fn err(spec: &HairSpec, fields: &Fields) -> String {
    grow(spec, fields, &colliders(spec)).expect_err("growth should fail").to_string()
}

#[test]
fn bad_returns_name_the_function_the_parameter_the_follicle_and_the_value() {
    let spec = head(DVec3::ZERO);
    let raising = |name: &str| {
        func(name, |a, out| {
            if a[0] > 2.0 {
                return Err(FieldError {
                    message: "raised an error: style.lua:7: boom".into(),
                    traceback: Some("stack traceback:\n\tstyle.lua:7: in function 'style'".into()),
                });
            }
            out.push(1.0);
            Ok(())
        })
    };
    let e = err(&spec, &Fields { length: NumberField::Function(raising("style_length")), ..Fields::default() });
    for want in [
        "`length` function `style_length` (rust) failed",
        "theta = 2.",
        "phi = ",
        "boom",
        "stack traceback",
        "style.lua:7",
    ] {
        assert!(e.contains(want), "{want:?} missing from: {e}");
    }
    let e = err(&spec, &Fields { rigidity: NumberField::Function(raising("stiff")), ..Fields::default() });
    assert!(e.contains("`rigidity` function `stiff` (rust) failed") && e.contains("theta = 2."), "{e}");

    let negative = func("negative", |a, out| {
        out.push(if a[0] > 1.5 { -0.25 } else { 1.0 });
        Ok(())
    });
    let e = err(&spec, &Fields { length: NumberField::Function(negative), ..Fields::default() });
    assert!(e.contains("`length` function `negative` (rust) returned -0.25") && e.contains("theta = 1."), "{e}");
    let zero = func("zero", |_, out| {
        out.push(0.0);
        Ok(())
    });
    let e = err(&spec, &Fields { rigidity: NumberField::Function(zero), ..Fields::default() });
    assert!(e.contains("`rigidity` function `zero` (rust) returned 0"), "{e}");

    // A force that fails part-way up the strands names the joint and the point.
    let high = func("updraft", |a, out| {
        if a[6] < -0.5 {
            return Err(FieldError { message: "returned nil; expected a vector".into(), traceback: None });
        }
        out.extend_from_slice(&[0.0, -1.0, 0.0]);
        Ok(())
    });
    let e = err(&spec, &Fields { force: VectorField::Function(high), ..Fields::default() });
    for want in ["`force` function `updraft` (rust) failed", "theta = ", "joint ", "of 16", "returned nil"] {
        assert!(e.contains(want), "{want:?} missing from: {e}");
    }
    let nan = func("nan", |_, out| {
        out.extend_from_slice(&[0.0, f64::NAN, 0.0]);
        Ok(())
    });
    let e = err(&spec, &Fields { force: VectorField::Function(nan), ..Fields::default() });
    assert!(e.contains("`force` function `nan` (rust) returned {0, NaN, 0}") && e.contains("must be finite"), "{e}");

    // Wrongly shaped results (a wrapper would reject them; a Rust impl might not).
    let short = func("short", |_, out| {
        out.push(1.0);
        Ok(())
    });
    let e = err(&spec, &Fields { force: VectorField::Function(short), ..Fields::default() });
    assert!(e.contains("expected 3 per call"), "{e}");
    let bad_plane = func("bad_plane", |_, out| {
        out.extend_from_slice(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        Ok(())
    });
    let e = err(&spec, &Fields { clip: PlanesField::Function(bad_plane), ..Fields::default() });
    assert!(e.contains("`clip` function `bad_plane` (rust) returned plane 1") && e.contains("non-zero normal"), "{e}");
    let odd = func("odd", |_, out| {
        out.extend_from_slice(&[0.0; 5]);
        Ok(())
    });
    let e = err(&spec, &Fields { clip: PlanesField::Function(odd), ..Fields::default() });
    assert!(e.contains("returned 5 numbers") && e.contains("6 per plane"), "{e}");
}

#[test]
fn bad_constants_are_clear_errors() {
    let ok = head(DVec3::ZERO);
    let f = Fields::default();
    let cases: Vec<(HairSpec, Fields, &str)> = vec![
        (HairSpec { density: 0.0, ..ok.clone() }, f.clone(), "`density` must be greater than 0"),
        (HairSpec { density: -5.0, ..ok.clone() }, f.clone(), "`density`"),
        (HairSpec { segments: 0, ..ok.clone() }, f.clone(), "`segments` must be a whole number from 1"),
        (
            HairSpec { radii: DVec3::new(1.0, 0.0, 1.0), ..ok.clone() },
            f.clone(),
            "`radii` must be three numbers greater than 0",
        ),
        (HairSpec { alpha: 0.0, ..ok.clone() }, f.clone(), "`alpha` must be in (0, 1]"),
        (HairSpec { alpha: 1.5, ..ok.clone() }, f.clone(), "`alpha`"),
        (HairSpec { radius: 0.0, ..ok.clone() }, f.clone(), "`radius`"),
        (HairSpec { pore_angle: 120.0, ..ok.clone() }, f.clone(), "`pore_angle`"),
        (HairSpec { jitter_length: 1.0, ..ok.clone() }, f.clone(), "`jitter_length`"),
        (ok.clone(), Fields { length: NumberField::Const(-1.0), ..f.clone() }, "`length` must be a positive length"),
        (ok.clone(), Fields { length: NumberField::Const(0.0), ..f.clone() }, "`length`"),
        (ok.clone(), Fields { rigidity: NumberField::Const(0.0), ..f.clone() }, "`rigidity` must be a positive"),
        (
            ok.clone(),
            Fields { clip: PlanesField::Const(vec![Plane::new(DVec3::ZERO, DVec3::ZERO)]), ..f.clone() },
            "`clip` plane 1 must have a finite point and a non-zero normal",
        ),
    ];
    for (spec, fields, want) in cases {
        let e = err(&spec, &fields);
        assert!(e.contains(want), "{want:?} missing from: {e}");
    }
    // Collision needs a collider.
    let e = grow(&ok, &f, &[]).err().unwrap().to_string();
    assert!(e.contains("`collision` is on but no collider was given"), "{e}");
}

#[test]
fn the_memory_budget_is_checked_before_anything_is_allocated() {
    let start = std::time::Instant::now();
    let e = err(&HairSpec { density: 1e12, ..head(DVec3::ZERO) }, &Fields::default());
    assert!(start.elapsed().as_secs_f64() < 0.5, "took {:?}", start.elapsed());
    assert!(e.contains("`density` 1000000000000 gives about 1.2") && e.contains("`max_strands` = 2000000"), "{e}");
    let e = err(&HairSpec { density: 1e300, ..head(DVec3::ZERO) }, &Fields::default());
    assert!(e.contains("max_strands"), "{e}");
    // A huge budget does not make a huge density slow either: the points would not fit
    // a curve set's u32 indices.
    let start = std::time::Instant::now();
    let e = err(&HairSpec { density: 1e18, max_strands: u64::MAX / 2, ..head(DVec3::ZERO) }, &Fields::default());
    assert!(start.elapsed().as_secs_f64() < 0.5 && e.contains("more points than"), "{e}");

    // Just over the budget: the exact count.
    let spec = HairSpec { max_strands: 1000, ..head(DVec3::ZERO) };
    let count = Layout::plan(&HairSpec { max_strands: u64::MAX / 2, ..spec.clone() }).unwrap().count();
    let e = err(&spec, &Fields::default());
    assert!(e.contains(&format!("gives {count} strands")) && e.contains("`max_strands` = 1000"), "{e}");
    let fits = HairSpec { max_strands: count, ..spec };
    assert_eq!(grow(&fits, &Fields::default(), &colliders(&fits)).unwrap().len() as u64, count);
}

#[test]
fn clipping_every_root_leaves_an_empty_but_valid_hair() {
    let spec = head(DVec3::ZERO);
    // The plane's cut side holds the whole scalp.
    let everything = Plane::new(DVec3::new(0.0, -5.0, 0.0), DVec3::Y);
    let fields = Fields {
        clip: PlanesField::Const(vec![everything]),
        length: NumberField::Function(func("never_called", |_, _| panic!("no follicle is left to ask"))),
        force: VectorField::Function(func("never_called_either", |_, _| panic!("no strand is left to push"))),
        ..Fields::default()
    };
    let strands = grow(&spec, &fields, &colliders(&spec)).unwrap();
    assert!(strands.is_empty() && strands.points.is_empty());
    assert_eq!(strands.stats.removed, strands.stats.follicles);
    let curves = strands.to_curves(0.01, [1.0; 4]).unwrap();
    assert_eq!((curves.strand_count(), curves.segment_count()), (0, 0));
}
