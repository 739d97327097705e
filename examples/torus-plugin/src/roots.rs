//! Real roots of low-degree polynomials on an interval, by derivative isolation.
//!
//! Closed forms for the quartic (Ferrari, the resolvent cubic) lose digits exactly where a
//! ray tracer needs them, near grazing rays, where two roots merge. This solver never takes
//! a closed form. The roots of `p'` split `[lo, hi]` into pieces on which `p` is monotonic,
//! so each piece holds at most one root, and that root lies where `p` changes sign. A
//! safeguarded Newton iteration (Newton steps inside a bracket that always shrinks,
//! falling back to bisection) then finds it to full `f64` precision. The roots of `p'` come
//! the same way from `p''`, down to a linear polynomial. A root of even multiplicity (a
//! tangent ray) does not change sign. [`first_root`] therefore also offers every interior
//! critical point to a caller-supplied test.

/// A polynomial of degree at most 4; `c[i]` is the coefficient of `x^i`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Poly {
    pub c: [f64; 5],
    pub degree: usize,
}

impl Poly {
    /// Horner evaluation.
    pub fn eval(&self, x: f64) -> f64 {
        self.c[..=self.degree].iter().rev().fold(0.0, |acc, &k| acc * x + k)
    }

    pub fn derivative(&self) -> Poly {
        let mut c = [0.0; 5];
        for i in 1..=self.degree {
            c[i - 1] = self.c[i] * i as f64;
        }
        Poly { c, degree: self.degree.saturating_sub(1) }
    }
}

/// Up to four roots in ascending order, without allocating.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Roots {
    values: [f64; 4],
    len: usize,
}

impl Roots {
    fn push(&mut self, x: f64) {
        // A root at a breakpoint can be found from both sides; keep it once.
        if self.len > 0 && self.values[self.len - 1] >= x {
            return;
        }
        if self.len < self.values.len() {
            self.values[self.len] = x;
            self.len += 1;
        }
    }

    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

/// Every root of `p` in `[lo, hi]` at which `p` changes sign or is exactly zero, ascending.
/// The leading coefficient must be non-zero. Roots are found to within `xtol`
/// (absolute) or to full precision, whichever is coarser.
pub(crate) fn roots_in(p: &Poly, lo: f64, hi: f64, xtol: f64) -> Roots {
    let mut out = Roots::default();
    if lo.is_nan() || hi.is_nan() || lo > hi || p.degree == 0 {
        return out;
    }
    if p.degree == 1 {
        let x = -p.c[0] / p.c[1];
        if (lo..=hi).contains(&x) {
            out.push(x);
        }
        return out;
    }
    let dp = p.derivative();
    let critical = roots_in(&dp, lo, hi, xtol);
    let mut a = lo;
    let mut fa = p.eval(a);
    for &b in critical.as_slice().iter().chain(std::iter::once(&hi)) {
        let fb = p.eval(b);
        if fa == 0.0 {
            out.push(a);
        } else if (fa < 0.0) != (fb < 0.0) && fb != 0.0 {
            out.push(solve_bracketed(p, &dp, a, b, fa, xtol));
        }
        a = b;
        fa = fb;
    }
    if fa == 0.0 {
        out.push(a);
    }
    out
}

/// The smallest `x` in `[lo, hi]` where `p` has a root: a sign change, an exact zero, or an
/// interior critical point (a local extremum) that `touches(x)` accepts as a double root.
pub(crate) fn first_root(p: &Poly, lo: f64, hi: f64, xtol: f64, touches: impl Fn(f64) -> bool) -> Option<f64> {
    if lo.is_nan() || hi.is_nan() || lo > hi {
        return None;
    }
    let dp = p.derivative();
    let critical = roots_in(&dp, lo, hi, xtol);
    let mut a = lo;
    let mut fa = p.eval(a);
    let mut a_is_critical = false;
    for &b in critical.as_slice().iter().chain(std::iter::once(&hi)) {
        if fa == 0.0 || (a_is_critical && touches(a)) {
            return Some(a);
        }
        let fb = p.eval(b);
        if (fa < 0.0) != (fb < 0.0) && fb != 0.0 {
            return Some(solve_bracketed(p, &dp, a, b, fa, xtol));
        }
        a = b;
        fa = fb;
        a_is_critical = true;
    }
    // `a` is now `hi`: a root exactly at the end counts; a tangency there does not need to,
    // since `hi` is not a critical point.
    (fa == 0.0).then_some(a)
}

/// The root of `p` in `[a, b]`, where `p(a) = fa` and `p(b)` have opposite signs and `p` is
/// monotonic. Newton steps that would leave the bracket, or that do not shrink it fast
/// enough, are replaced by bisection (Numerical Recipes' `rtsafe`).
fn solve_bracketed(p: &Poly, dp: &Poly, a: f64, b: f64, fa: f64, xtol: f64) -> f64 {
    // Orient the bracket so that p(neg) < 0 < p(pos).
    let (mut neg, mut pos) = if fa < 0.0 { (a, b) } else { (b, a) };
    let mut x = 0.5 * (a + b);
    let mut step_before_last = (b - a).abs();
    let mut last_step = step_before_last;
    let mut f = p.eval(x);
    let mut df = dp.eval(x);
    for _ in 0..128 {
        if f == 0.0 {
            return x;
        }
        if f < 0.0 {
            neg = x;
        } else {
            pos = x;
        }
        let newton_leaves_bracket = ((x - pos) * df - f) * ((x - neg) * df - f) > 0.0;
        let newton_too_slow = (2.0 * f).abs() > (step_before_last * df).abs();
        step_before_last = last_step;
        if newton_leaves_bracket || newton_too_slow || df == 0.0 {
            last_step = 0.5 * (pos - neg);
            let mid = neg + last_step;
            if mid == neg || mid == pos {
                return mid;
            }
            x = mid;
        } else {
            last_step = f / df;
            let next = x - last_step;
            if next == x {
                return x;
            }
            x = next;
        }
        if last_step.abs() <= xtol || last_step.abs() <= 4.0 * f64::EPSILON * x.abs() {
            return x;
        }
        f = p.eval(x);
        df = dp.eval(x);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from_roots(r: [f64; 4]) -> Poly {
        // (x - r0)(x - r1)(x - r2)(x - r3), ascending coefficients.
        let mut c = [1.0, 0.0, 0.0, 0.0, 0.0];
        for (k, &root) in r.iter().enumerate() {
            for i in (0..=k + 1).rev() {
                let lower = if i > 0 { c[i - 1] } else { 0.0 };
                c[i] = lower - root * c[i];
            }
        }
        Poly { c, degree: 4 }
    }

    #[test]
    fn finds_four_distinct_roots() {
        let p = from_roots([-2.0, -0.5, 0.25, 3.0]);
        let r = roots_in(&p, -10.0, 10.0, 0.0);
        let expected = [-2.0, -0.5, 0.25, 3.0];
        assert_eq!(r.as_slice().len(), 4, "{:?}", r.as_slice());
        for (got, want) in r.as_slice().iter().zip(expected) {
            assert!((got - want).abs() < 1e-14, "{got} vs {want}");
        }
        assert!((first_root(&p, -1.0, 10.0, 0.0, |_| false).unwrap() + 0.5).abs() < 1e-14);
        assert!((first_root(&p, -0.4, 10.0, 0.0, |_| false).unwrap() - 0.25).abs() < 1e-14);
        assert_eq!(first_root(&p, 3.5, 10.0, 0.0, |_| false), None);
    }

    #[test]
    fn close_roots_are_separated() {
        let p = from_roots([1.0, 1.0 + 1e-6, 2.0, 5.0]);
        let r = roots_in(&p, 0.0, 10.0, 0.0);
        assert_eq!(r.as_slice().len(), 4, "{:?}", r.as_slice());
        // Two roots 1e-6 apart are ill-conditioned: p' there is only ~1e-5.
        assert!((r.as_slice()[0] - 1.0).abs() < 1e-9, "{:?}", r.as_slice());
        assert!((r.as_slice()[1] - (1.0 + 1e-6)).abs() < 1e-9, "{:?}", r.as_slice());
        assert!((r.as_slice()[2] - 2.0).abs() < 1e-14);
        assert!((r.as_slice()[3] - 5.0).abs() < 1e-14);
    }

    #[test]
    fn touching_roots_are_offered_to_the_tangency_test() {
        // (x - 1)^2 (x - 3)(x - 4) + 1e-12: a local minimum just above zero near 1, no
        // sign change there.
        let mut p = from_roots([1.0, 1.0, 3.0, 4.0]);
        p.c[0] += 1e-12;
        let near_one = |x: f64| (x - 1.0).abs() < 1e-9;
        assert!((first_root(&p, 0.0, 10.0, 0.0, near_one).unwrap() - 1.0).abs() < 1e-9);
        assert!((first_root(&p, 0.0, 10.0, 0.0, |_| false).unwrap() - 3.0).abs() < 1e-9);
        // An end point is not a critical point, so it is not offered.
        assert!((first_root(&p, 1.0 + 1e-12, 10.0, 0.0, near_one).unwrap() - 3.0).abs() < 1e-9);
    }

    #[test]
    fn roots_exactly_at_the_ends_count() {
        let p = from_roots([-1.0, 0.5, 2.0, 3.0]);
        assert_eq!(first_root(&p, 0.5, 1.0, 0.0, |_| false), Some(0.5));
        assert_eq!(first_root(&p, 0.0, 0.5, 0.0, |_| false), Some(0.5));
        assert_eq!(first_root(&p, 0.6, 0.4, 0.0, |_| true), None);
    }
}
