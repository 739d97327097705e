//! The cantilever model, checked against its closed form, and the growth's physical sense.

mod support;

use grsh_engine::glam::DVec3;
use grsh_hair::{grow, Fields, HairSpec, NumberField, Plane, PlanesField, Strands, VectorField};
use support::{constant_vector, polyline_length, Scalp, HEAD_RADII};

/// A spec with every jitter off.
fn exact() -> HairSpec {
    HairSpec {
        jitter_length: 0.0,
        jitter_rigidity: 0.0,
        jitter_position: 0.0,
        jitter_angle: 0.0,
        ..HairSpec::default()
    }
}

/// One strand at the front of the unit sphere (theta = π/2, phi = 0, root (0, 0, 1)):
/// density 0.1 gives one ring of two follicles (phi = 0 and π), and a plane removes
/// the back one.
fn front_strand(length: f64, rigidity: f64, force: VectorField, segments: u32, pore_angle: f64) -> Strands {
    let spec = HairSpec { density: 0.1, segments, pore_angle, collision: false, ..exact() };
    let fields = Fields {
        length: NumberField::Const(length),
        rigidity: NumberField::Const(rigidity),
        force,
        clip: PlanesField::Const(vec![Plane::new(DVec3::ZERO, DVec3::new(0.0, 0.0, -1.0))]),
    };
    let strands = grow(&spec, &fields, &[]).unwrap();
    assert_eq!(strands.len(), 1);
    assert_eq!(strands.stats.follicles, 2);
    assert_eq!(strands.stats.removed, 1);
    let f = strands.follicles[0];
    assert!((f.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-15 && f.phi == 0.0, "{f:?}");
    strands
}

/// The closed form of the discrete model when `u_0 ⟂ f` and `f` is uniform. The strand
/// stays in the plane of `u_0` and `f̂`; let `α_i` be the angle of segment `i` from `u_0`
/// towards `f̂`. Then `‖f⊥‖ = ‖f‖·cos α_{i−1}`, and the step `q − p = d·u + y_i·f̂⊥` turns
/// the direction by `atan(y_i / d)` with `y_i = ‖f⊥‖·d³·(k−i+1)²/(4·EI)`:
/// `α_i = min(α_{i−1} + atan(d²·(k−i+1)²·‖f‖·cos α_{i−1} / (4·EI)), π/2)`, `α_0 = 0` (a
/// step never bends the strand past the force's direction, at `π/2`), and
/// `p_i = p_{i−1} + d·(cos α_i·u_0 + sin α_i·f̂)`.
fn closed_form(root: DVec3, u0: DVec3, f: DVec3, length: f64, rigidity: f64, k: u32) -> Vec<DVec3> {
    let d = length / k as f64;
    let (g, f_hat) = (f.length(), f.normalize());
    let mut alpha = 0.0f64;
    let mut points = vec![root];
    let mut p = root;
    for i in 1..=k {
        let m = (k - i + 1) as f64;
        alpha = (alpha + (d * d * m * m * g * alpha.cos() / (4.0 * rigidity)).atan()).min(std::f64::consts::FRAC_PI_2);
        p += (u0 * alpha.cos() + f_hat * alpha.sin()) * d;
        points.push(p);
    }
    points
}

#[test]
fn a_single_strand_matches_the_closed_form_node_by_node() {
    for &(length, rigidity, g, k) in
        &[(1.0, 1.0, 1.0, 16), (2.5, 0.7, 3.0, 16), (0.8, 2.0, 0.5, 5), (1.5, 0.05, 1.0, 32)]
    {
        let force = DVec3::new(0.0, -g, 0.0);
        let strands = front_strand(length, rigidity, VectorField::Const(force), k, 0.0);
        let got = strands.strand(0);
        let want = closed_form(DVec3::Z, DVec3::Z, force, length, rigidity, k);
        assert_eq!(got.len(), want.len());
        for (i, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!((*a - *b).length() < 1e-9, "L {length} EI {rigidity} |f| {g} k {k}: node {i}: {a} vs {b}");
        }
        // Joint-major growth through a script function gives the very same numbers.
        let by_function = front_strand(length, rigidity, VectorField::Function(constant_vector("g", force)), k, 0.0);
        assert_eq!(by_function.points, strands.points);
    }
}

/// The angle of the last segment from the initial direction (+z) towards −y.
fn tip_angle(strands: &Strands) -> f64 {
    let s = strands.strand(0);
    let v = s[s.len() - 1] - s[s.len() - 2];
    (-v.y).atan2(v.z)
}

#[test]
fn stiffer_strands_bend_less_and_longer_strands_droop_more() {
    let gravity = || VectorField::Const(DVec3::new(0.0, -1.0, 0.0));
    let soft = front_strand(1.0, 0.5, gravity(), 16, 0.0);
    let stiff = front_strand(1.0, 4.0, gravity(), 16, 0.0);
    assert!(tip_angle(&stiff) < tip_angle(&soft), "{} vs {}", tip_angle(&stiff), tip_angle(&soft));
    let drop = |s: &Strands| s.strand(0)[0].y - s.strand(0).last().unwrap().y;
    assert!(drop(&stiff) < drop(&soft));

    let short = front_strand(0.5, 1.0, gravity(), 16, 0.0);
    let long = front_strand(2.0, 1.0, gravity(), 16, 0.0);
    assert!(tip_angle(&long) > tip_angle(&short));
    assert!(drop(&long) / 2.0 > drop(&short) / 0.5, "droop relative to length grows with length");
    // Gravity bends towards −y and never past it.
    assert!(tip_angle(&long) > 0.0 && tip_angle(&long) < std::f64::consts::FRAC_PI_2);
}

#[test]
fn the_root_direction_is_the_normal_tilted_down_the_meridian() {
    let none = || VectorField::Const(DVec3::ZERO);
    let straight = front_strand(1.0, 1.0, none(), 4, 30.0);
    let s = straight.strand(0);
    let want = DVec3::new(0.0, -0.5, 3f64.sqrt() / 2.0);
    for w in s.windows(2) {
        assert!(((w[1] - w[0]) / 0.25 - want).length() < 1e-12, "{}", w[1] - w[0]);
    }
}

#[test]
fn strand_lengths_equal_the_length_function_with_collision_on() {
    let spec = HairSpec { radii: HEAD_RADII, density: 300.0, jitter_length: 0.0, ..HairSpec::default() };
    let length = |a: &[f64]| 0.6 + 0.8 * (1.0 + a[0].cos()) + 0.1 * a[1].sin();
    let fields = Fields {
        length: NumberField::Function(support::func("len", move |a, out| {
            out.push(length(a));
            Ok(())
        })),
        force: VectorField::Const(DVec3::new(0.0, -8.0, 0.0)),
        ..Fields::default()
    };
    let strands = grow(&spec, &fields, &[Scalp::arc(spec.centre, spec.radii)]).unwrap();
    assert!(strands.stats.collisions > 100, "the style should touch the head: {:?}", strands.stats);
    for i in 0..strands.len() {
        let want = length(&strands.follicles[i].args());
        assert_eq!(strands.lengths[i], want);
        let got = polyline_length(strands.strand(i));
        assert!((got / want - 1.0).abs() < 1e-6, "strand {i}: {got} vs {want}");
    }

    // With length jitter the polyline has the jittered length, within ±10% of the field.
    let spec = HairSpec { jitter_length: 0.1, ..spec };
    let jittered = grow(&spec, &fields, &[Scalp::arc(spec.centre, spec.radii)]).unwrap();
    let mut differ = 0;
    for i in 0..jittered.len() {
        let field = length(&jittered.follicles[i].args());
        let l = jittered.lengths[i];
        assert!((l / field - 1.0).abs() <= 0.1 + 1e-12);
        assert!((polyline_length(jittered.strand(i)) / l - 1.0).abs() < 1e-6);
        differ += usize::from((l / field - 1.0).abs() > 1e-3);
    }
    assert!(differ > jittered.len() / 2);
}

#[test]
fn collision_keeps_a_long_drooping_style_out_of_the_head() {
    let spec =
        HairSpec { radii: HEAD_RADII, centre: DVec3::new(0.2, 1.5, -0.3), density: 400.0, ..HairSpec::default() };
    let fields = Fields {
        length: NumberField::Const(3.0),
        force: VectorField::Const(DVec3::new(0.0, -20.0, 0.0)),
        ..Fields::default()
    };
    let scalp = Scalp { centre: spec.centre, radii: spec.radii };
    let inside = |s: &Strands| s.points.iter().filter(|&&p| scalp.scaled_radius(p) < 1.0 - 1e-9).count();

    let off = grow(&HairSpec { collision: false, ..spec.clone() }, &fields, &[]).unwrap();
    assert!(inside(&off) > 1000, "without collision the style goes through the head: {}", inside(&off));

    let on = grow(&spec, &fields, &[Scalp::arc(spec.centre, spec.radii)]).unwrap();
    assert_eq!(inside(&on), 0);
    assert!(on.stats.collisions > 0);
    for i in 0..on.len() {
        assert!((polyline_length(on.strand(i)) / 3.0 - 1.0).abs() < 0.1 + 1e-6);
        assert!((polyline_length(on.strand(i)) / on.lengths[i] - 1.0).abs() < 1e-6);
    }
}
