//! A uniform grid over points for nearest-neighbour queries (clump centres, guide
//! strands): plain data, `Sync`, queried from many threads at once.

use std::collections::HashMap;

use glam::DVec3;

/// At most this many points are searched one by one: cheaper than the shells.
const BRUTE_FORCE_POINTS: usize = 32;

/// Points bucketed into cubic cells; [`PointGrid::nearest`] searches outwards shell by
/// shell until no nearer point can lie further out.
#[derive(Clone, Debug)]
pub struct PointGrid {
    points: Vec<DVec3>,
    cell: f64,
    origin: DVec3,
    cells: HashMap<(i32, i32, i32), Vec<u32>>,
    /// The largest cell index distance to any occupied cell from the grid's box.
    extent: i32,
}

impl PointGrid {
    /// A grid over `points` with about `per_cell` points in an occupied cell.
    pub fn new(points: Vec<DVec3>, per_cell: f64) -> PointGrid {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for p in &points {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        if points.is_empty() {
            lo = DVec3::ZERO;
            hi = DVec3::ONE;
        }
        let size = (hi - lo).max(DVec3::splat(1e-9));
        // Points on a surface: cells ~ area / (n / per_cell), so the side goes as 1/sqrt(n).
        let area = (size.x * size.y + size.y * size.z + size.x * size.z) * 2.0;
        let n = (points.len() as f64 / per_cell.max(1.0)).max(1.0);
        let cell = (area / n).sqrt().max(size.max_element() * 1e-6);
        let mut cells: HashMap<(i32, i32, i32), Vec<u32>> = HashMap::new();
        let key = |p: DVec3| {
            let q = ((p - lo) / cell).floor();
            (q.x as i32, q.y as i32, q.z as i32)
        };
        for (i, p) in points.iter().enumerate() {
            cells.entry(key(*p)).or_default().push(i as u32);
        }
        let extent = ((size / cell).ceil().max_element() as i32) + 1;
        PointGrid { points, cell, origin: lo, cells, extent }
    }

    pub fn points(&self) -> &[DVec3] {
        &self.points
    }

    /// The indices of the `k` points nearest `p` (fewer if there are fewer), nearest
    /// first, into `out` (cleared first). Ties go to the lower index.
    pub fn nearest(&self, p: DVec3, k: usize, out: &mut Vec<(f64, u32)>) {
        out.clear();
        if self.points.is_empty() || k == 0 {
            return;
        }
        let q = ((p - self.origin) / self.cell).floor();
        // A few points, or a query outside the grid's box (a degenerate grid of one guide
        // is a box of one tiny cell, and a root a metre away is then 10^8 cells out),
        // would make the shell search below walk millions of empty shells: every point
        // is looked at instead.
        let reach = (self.extent + 2) as f64;
        // Written so that a NaN query (never produced today) also takes the safe path.
        let inside = q.abs().max_element() <= reach;
        if self.points.len() <= BRUTE_FORCE_POINTS || !inside {
            for (i, point) in self.points.iter().enumerate() {
                let d = (*point - p).length_squared();
                if out.len() < k || (d, i as u32) < out[out.len() - 1] {
                    let at = out.partition_point(|e| *e < (d, i as u32));
                    out.insert(at, (d, i as u32));
                    out.truncate(k);
                }
            }
            return;
        }
        let c = (q.x as i32, q.y as i32, q.z as i32);
        // The point's distance outside the grid's box, in cells, bounds how far to look.
        let mut r = 0i32;
        loop {
            for dx in -r..=r {
                for dy in -r..=r {
                    for dz in -r..=r {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                            continue;
                        }
                        let Some(list) = self.cells.get(&(c.0 + dx, c.1 + dy, c.2 + dz)) else { continue };
                        for &i in list {
                            let d = (self.points[i as usize] - p).length_squared();
                            if out.len() < k || (d, i) < out[out.len() - 1] {
                                let at = out.partition_point(|e| *e < (d, i));
                                out.insert(at, (d, i));
                                out.truncate(k);
                            }
                        }
                    }
                }
            }
            // Every point in shells beyond r is at least r·cell away.
            let reach = r as f64 * self.cell;
            if out.len() == k && out[k - 1].0 <= reach * reach {
                break;
            }
            let outside = (c.0.abs().max(c.1.abs()).max(c.2.abs())) + self.extent;
            if r > outside {
                break;
            }
            r += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_matches_brute_force() {
        let mut points = Vec::new();
        let mut x = 1u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..2000 {
            points.push(DVec3::new(next(), next() * 0.5, next()).normalize());
        }
        let grid = PointGrid::new(points.clone(), 2.0);
        let mut out = Vec::new();
        for _ in 0..200 {
            let p = DVec3::new(next() * 2.0 - 1.0, next() * 2.0 - 1.0, next() * 2.0 - 1.0) * 1.3;
            grid.nearest(p, 3, &mut out);
            let mut brute: Vec<(f64, u32)> =
                points.iter().enumerate().map(|(i, q)| ((*q - p).length_squared(), i as u32)).collect();
            brute.sort_by(|a, b| a.partial_cmp(b).unwrap());
            assert_eq!(out, brute[..3].to_vec());
        }
    }

    /// Found by grsh-fuzz: `gr.hair{guides = 1, ...}` made a grid of one point, whose cell
    /// is a nanometre wide, and every root a unit away searched 10^9 shells.
    #[test]
    fn a_degenerate_grid_answers_distant_queries_at_once() {
        let grid = PointGrid::new(vec![DVec3::new(0.0, 1.0, 0.0)], 4.0);
        let mut out = Vec::new();
        let started = std::time::Instant::now();
        grid.nearest(DVec3::new(1.0, 0.0, 0.0), 3, &mut out);
        assert_eq!(out, vec![(2.0, 0)]);
        let many: Vec<DVec3> = (0..100).map(|i| DVec3::new(i as f64 * 1e-12, 0.0, 0.0)).collect();
        let grid = PointGrid::new(many, 4.0);
        grid.nearest(DVec3::new(5.0, 5.0, 5.0), 2, &mut out);
        assert_eq!(out.len(), 2);
        grid.nearest(DVec3::splat(1e300), 2, &mut out);
        assert_eq!(out.len(), 2);
        assert!(started.elapsed().as_secs_f64() < 1.0);
    }
}
