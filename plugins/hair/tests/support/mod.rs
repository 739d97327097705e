//! Shared by the tests and the speed example: a scalp collider and Rust functions that
//! stand in for script functions.
//!
//! The collider here is written out again on purpose (the hair crate may not depend on
//! the ellipsoid plugin, not even for tests): it is a plain radial push, cruder than the
//! plugin's slide, which also exercises the hair's re-measure-and-retry loop.

#![allow(dead_code)]

use std::cell::RefCell;
use std::rc::Rc;
use std::sync::{Arc, Mutex};

use grsh_engine::glam::DVec3;
use grsh_engine::{Collider, ColliderFactory, ColliderShape, FieldError, Returns, ScriptFn, ScriptFunction};

/// An axis-aligned solid ellipsoid whose `resolve` pushes the end point out radially.
pub struct Scalp {
    pub centre: DVec3,
    pub radii: DVec3,
}

impl Scalp {
    pub fn scaled_radius(&self, p: DVec3) -> f64 {
        ((p - self.centre) / self.radii).length()
    }

    pub fn arc(centre: DVec3, radii: DVec3) -> Arc<dyn Collider> {
        Arc::new(Scalp { centre, radii })
    }
}

impl Collider for Scalp {
    fn contains(&self, p: DVec3) -> bool {
        self.scaled_radius(p) < 1.0 - 1e-9
    }

    fn resolve(&self, _from: DVec3, to: DVec3) -> DVec3 {
        if !self.contains(to) {
            return to;
        }
        let q = ((to - self.centre) / self.radii).try_normalize().unwrap_or(DVec3::Y);
        self.centre + q * (1.0 + 1e-6) * self.radii
    }
}

/// A collider factory for ellipsoids that records the shapes it was asked for.
#[derive(Default)]
pub struct ScalpFactory {
    pub asked: Arc<Mutex<Vec<ColliderShape>>>,
}

impl ColliderFactory for ScalpFactory {
    fn name(&self) -> &str {
        "test-scalp"
    }

    fn collider(&self, shape: &ColliderShape) -> Option<Arc<dyn Collider>> {
        self.asked.lock().unwrap().push(*shape);
        match *shape {
            ColliderShape::Ellipsoid { centre, radii } => Some(Scalp::arc(centre, radii)),
        }
    }
}

/// A Rust closure as a script function: it appends its result's numbers to `out`.
pub struct RustFn<F> {
    pub name: String,
    pub f: F,
    pub calls: RefCell<u64>,
    pub batches: RefCell<u64>,
}

impl<F: Fn(&[f64], &mut Vec<f64>) -> Result<(), FieldError>> ScriptFunction for RustFn<F> {
    fn describe(&self) -> String {
        format!("`{}` (rust)", self.name)
    }

    fn call(&self, args: &[f64], _returns: Returns, out: &mut Vec<f64>) -> Result<(), FieldError> {
        *self.calls.borrow_mut() += 1;
        (self.f)(args, out)
    }

    fn call_rows(
        &self,
        args: &[f64],
        arity: usize,
        _returns: Returns,
        out: &mut Vec<f64>,
    ) -> Result<(), (usize, FieldError)> {
        *self.batches.borrow_mut() += 1;
        for (row, a) in args.chunks_exact(arity).enumerate() {
            *self.calls.borrow_mut() += 1;
            (self.f)(a, out).map_err(|e| (row, e))?;
        }
        Ok(())
    }
}

pub fn rust_fn<F>(name: &str, f: F) -> Rc<RustFn<F>>
where
    F: Fn(&[f64], &mut Vec<f64>) -> Result<(), FieldError> + 'static,
{
    Rc::new(RustFn { name: name.into(), f, calls: RefCell::new(0), batches: RefCell::new(0) })
}

/// A script function handle from a closure.
pub fn func<F>(name: &str, f: F) -> ScriptFn
where
    F: Fn(&[f64], &mut Vec<f64>) -> Result<(), FieldError> + 'static,
{
    Rc::new(RustFn { name: name.into(), f, calls: RefCell::new(0), batches: RefCell::new(0) })
}

/// A function that returns the same number every time.
pub fn constant_number(name: &str, x: f64) -> ScriptFn {
    func(name, move |_, out| {
        out.push(x);
        Ok(())
    })
}

/// A function that returns the same vector every time.
pub fn constant_vector(name: &str, v: DVec3) -> ScriptFn {
    func(name, move |_, out| {
        out.extend_from_slice(&[v.x, v.y, v.z]);
        Ok(())
    })
}

/// The standard groom's scalp: a head-sized ellipsoid.
pub const HEAD_RADII: DVec3 = DVec3::new(0.9, 1.1, 1.0);

/// Polyline length.
pub fn polyline_length(points: &[DVec3]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).length()).sum()
}

/// The smallest distance between any two points, or `cell` if no two are closer than
/// that (a uniform grid of `cell`-sized boxes, so it is quick).
pub fn min_distance(points: &[DVec3], cell: f64) -> f64 {
    use std::collections::HashMap;
    let mut lo = f64::INFINITY;
    let key = |p: DVec3| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64, (p.z / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
    for (i, &p) in points.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i);
    }
    for (i, &p) in points.iter().enumerate() {
        let (x, y, z) = key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = grid.get(&(x + dx, y + dy, z + dz)) {
                        for &j in v {
                            if j != i {
                                lo = lo.min((points[j] - p).length());
                            }
                        }
                    }
                }
            }
        }
    }
    lo.min(cell)
}
