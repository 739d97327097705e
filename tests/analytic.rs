//! `simple.lua` (five spheres, two lights) rendered by grsh agrees with an independent
//! f64 computation of the A4 model — camera, ray–sphere intersection, Phong shading and
//! shadow rays — within 2/255 at every interior pixel.

mod common;

use common::*;

type V = [f64; 3];
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn mul(a: V, s: f64) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn norm(a: V) -> V {
    mul(a, 1.0 / dot(a, a).sqrt())
}
fn hadamard(a: V, b: V) -> V {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

struct Mat {
    kd: V,
    ks: V,
    p: f64,
}
const MAT1: Mat = Mat { kd: [0.7, 1.0, 0.7], ks: [0.5, 0.7, 0.5], p: 25.0 };
const MAT2: Mat = Mat { kd: [0.5, 0.5, 0.5], ks: [0.5, 0.7, 0.5], p: 25.0 };
const MAT3: Mat = Mat { kd: [1.0, 0.6, 0.1], ks: [0.5, 0.7, 0.5], p: 25.0 };

/// The scene of `simple.lua`, transcribed.
const SPHERES: &[(V, f64, &Mat)] = &[
    ([0.0, 0.0, -400.0], 100.0, &MAT1),
    ([200.0, 50.0, -100.0], 150.0, &MAT1),
    ([0.0, -1200.0, -500.0], 1000.0, &MAT2),
    ([-100.0, 25.0, -300.0], 50.0, &MAT3),
    ([0.0, 100.0, -250.0], 25.0, &MAT1),
];
const LIGHTS: &[(V, V)] = &[([-100.0, 150.0, 400.0], [0.9, 0.9, 0.9]), ([400.0, 100.0, 150.0], [0.7, 0.0, 0.7])];
const AMBIENT: V = [0.3, 0.3, 0.3];
const EYE: V = [0.0, 0.0, 800.0];
const SIZE: u32 = 256;

/// Nearest sphere hit along a unit ray: (t, sphere index).
fn nearest(o: V, d: V, t_min: f64, t_max: f64) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (i, &(c, r, _)) in SPHERES.iter().enumerate() {
        let oc = sub(o, c);
        let b = dot(oc, d);
        let disc = b * b - (dot(oc, oc) - r * r);
        if disc < 0.0 {
            continue;
        }
        let s = disc.sqrt();
        for t in [-b - s, -b + s] {
            if t > t_min && t < t_max && best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, i));
                break;
            }
        }
    }
    best
}

/// What a primary ray through image position (x, y) sees: the sphere, which lights are
/// blocked, and the A4 colour.
fn trace(x: f64, y: f64) -> Option<(usize, [bool; 2], V)> {
    let half = (25.0f64).to_radians().tan();
    let d = norm([(2.0 * x / SIZE as f64 - 1.0) * half, (1.0 - 2.0 * y / SIZE as f64) * half, -1.0]);
    let (t, i) = nearest(EYE, d, 0.0, f64::INFINITY)?;
    let (c, _, m) = SPHERES[i];
    let p = add(EYE, mul(d, t));
    let n = norm(sub(p, c));
    let v = mul(d, -1.0);
    let mut colour = hadamard(AMBIENT, m.kd);
    let mut blocked = [false; 2];
    for (li, &(lp, lc)) in LIGHTS.iter().enumerate() {
        let to = sub(lp, p);
        let dist = dot(to, to).sqrt();
        let l = mul(to, 1.0 / dist);
        if nearest(add(p, mul(n, 1e-6 * 1000.0)), l, 0.0, dist).is_some() {
            blocked[li] = true;
            continue;
        }
        let ndl = dot(n, l);
        let r = sub(mul(n, 2.0 * ndl), l);
        let spec = dot(r, v).max(0.0).powf(m.p);
        let lit = add(mul(m.kd, ndl.max(0.0)), mul(m.ks, spec));
        colour = add(colour, hadamard(lc, lit));
    }
    Some((i, blocked, colour))
}

#[test]
#[cfg_attr(
    not(has_cs488),
    ignore = "../shared/cs488 is absent: the course fixtures ship with the project's CI, not with clones"
)]
fn simple_lua_matches_the_analytic_a4_colours() {
    let scratch = Scratch::new("analytic");
    let script = cs488().join("a4-2024/simple.lua");
    run_ok(scratch.path(), &["--quiet", script.to_str().unwrap()]);
    let png = Png::read(&scratch.path().join("simple.png"));
    assert_eq!((png.width, png.height), (SIZE, SIZE));

    let mut tested = 0;
    let mut worst = 0u8;
    for py in 0..SIZE {
        for px in 0..SIZE {
            let (cx, cy) = (px as f64 + 0.5, py as f64 + 0.5);
            let Some((sphere, blocked, colour)) = trace(cx, cy) else { continue };
            // Interior pixels only: the same sphere and the same shadows all over the pixel.
            let interior = [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)]
                .iter()
                .all(|&(dx, dy)| matches!(trace(cx + dx, cy + dy), Some((s, b, _)) if s == sphere && b == blocked));
            if !interior {
                continue;
            }
            let expected = colour.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8);
            let got = png.pixel(px, py);
            for k in 0..3 {
                let d = expected[k].abs_diff(got[k]);
                worst = worst.max(d);
                assert!(d <= 2, "pixel ({px}, {py}) channel {k}: expected {expected:?}, grsh wrote {got:?}");
            }
            tested += 1;
        }
    }
    assert!(tested > 20_000, "only {tested} interior pixels were compared");
    eprintln!("simple.lua: {tested} interior pixels agree with the analytic model (worst difference {worst}/255)");

    // Background pixels are not one constant colour (the course asks for that).
    let top = png.pixel(2, 2);
    let mid = png.pixel(2, SIZE / 2);
    assert!(trace(2.5, 2.5).is_none() && trace(2.5, SIZE as f64 / 2.0 + 0.5).is_none());
    assert_ne!(top, mid, "the background should be a gradient");
}
