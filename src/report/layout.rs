//! Geometry of the network pictures (Fig 4 and 8) and the colour scale, shared by the figures
//! and the GEXF export: pure functions, no drawing.

use std::collections::BTreeMap;
use std::f64::consts::TAU;

/// A minimum as the ring layout needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RingNode {
    pub id: i64,
    /// Breadth-first depth from the start (`minima.depth`).
    pub depth: i64,
    /// The minimum whose saddle led here first.
    pub parent: Option<i64>,
}

/// Positions for the paper's picture of the network: the start (depth 0) in the centre, the
/// minima of depth d on a ring of radius d. On each ring the minima are spread evenly in the
/// order of their parents' angles (then ids), so children sit near their parents and few
/// edges cross. Several depth-0 nodes share a small inner ring.
pub fn ring_layout(nodes: &[RingNode]) -> BTreeMap<i64, (f64, f64)> {
    let mut rings: BTreeMap<i64, Vec<RingNode>> = BTreeMap::new();
    for n in nodes {
        rings.entry(n.depth.max(0)).or_default().push(*n);
    }
    let mut angle: BTreeMap<i64, f64> = BTreeMap::new();
    let mut out = BTreeMap::new();
    for (depth, mut ring) in rings {
        if depth == 0 && ring.len() == 1 {
            out.insert(ring[0].id, (0.0, 0.0));
            angle.insert(ring[0].id, 0.0);
            continue;
        }
        let key = |n: &RingNode| n.parent.and_then(|p| angle.get(&p).copied()).unwrap_or(0.0);
        ring.sort_by(|a, b| key(a).total_cmp(&key(b)).then(a.id.cmp(&b.id)));
        let radius = if depth == 0 { 0.3 } else { depth as f64 };
        let count = ring.len() as f64;
        // Centre the block of children around the mean parent angle of the ring.
        let offset = if depth <= 1 {
            0.0
        } else {
            ring.iter().map(key).sum::<f64>() / count - TAU * (count - 1.0) / (2.0 * count)
        };
        for (k, n) in ring.iter().enumerate() {
            let theta = (offset + TAU * k as f64 / count).rem_euclid(TAU);
            angle.insert(n.id, theta);
            out.insert(n.id, (radius * theta.cos(), radius * theta.sin()));
        }
    }
    out
}

/// Points of a quadratic Bezier curve from `a` to `b` bowed sideways by `bow` (in units of the
/// distance |ab|): parallel edges between one pair are drawn with different bows.
pub fn bowed_edge(a: (f64, f64), b: (f64, f64), bow: f64, points: usize) -> Vec<(f64, f64)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let c = (0.5 * (a.0 + b.0) - bow * dy, 0.5 * (a.1 + b.1) + bow * dx);
    let n = points.max(2);
    (0..n)
        .map(|k| {
            let t = k as f64 / (n - 1) as f64;
            let u = 1.0 - t;
            (
                u * u * a.0 + 2.0 * u * t * c.0 + t * t * b.0,
                u * u * a.1 + 2.0 * u * t * c.1 + t * t * b.1,
            )
        })
        .collect()
}

/// A closed loop of radius `r` that touches `p` and lies outward from the origin (a self-loop).
pub fn self_loop(p: (f64, f64), r: f64, points: usize) -> Vec<(f64, f64)> {
    let norm = (p.0 * p.0 + p.1 * p.1).sqrt();
    let (ux, uy) = if norm > 0.0 {
        (p.0 / norm, p.1 / norm)
    } else {
        (0.0, 1.0)
    };
    let c = (p.0 + r * ux, p.1 + r * uy);
    let n = points.max(3);
    (0..=n)
        .map(|k| {
            let t = TAU * k as f64 / n as f64;
            (c.0 + r * t.cos(), c.1 + r * t.sin())
        })
        .collect()
}

/// The viridis colour map (perceptually uniform, readable in grey), sampled at 9 stops and
/// interpolated linearly: `t` in [0, 1] to RGB.
pub fn viridis(t: f64) -> (u8, u8, u8) {
    const STOPS: [(f64, f64, f64); 9] = [
        (68.0, 1.0, 84.0),
        (71.0, 44.0, 122.0),
        (59.0, 81.0, 139.0),
        (44.0, 113.0, 142.0),
        (33.0, 144.0, 141.0),
        (39.0, 173.0, 129.0),
        (92.0, 200.0, 99.0),
        (170.0, 220.0, 50.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (STOPS.len() - 1) as f64;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f64;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    let mix = |p: f64, q: f64| (p + f * (q - p)).round().clamp(0.0, 255.0) as u8;
    (mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A linear colour scale over `[lo, hi]` (a degenerate range maps everything to the middle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourScale {
    pub lo: f64,
    pub hi: f64,
}

impl ColourScale {
    /// The scale spanning the finite values (`[0, 1]` when there is none).
    pub fn spanning(values: impl IntoIterator<Item = f64>) -> Self {
        let (lo, hi) = values
            .into_iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        if lo > hi {
            Self { lo: 0.0, hi: 1.0 }
        } else {
            Self { lo, hi }
        }
    }

    /// Position of `v` on the scale, in [0, 1].
    pub fn fraction(&self, v: f64) -> f64 {
        if self.hi > self.lo {
            ((v - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0)
        } else {
            0.5
        }
    }

    pub fn colour(&self, v: f64) -> (u8, u8, u8) {
        viridis(self.fraction(v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(id: i64, depth: i64, parent: Option<i64>) -> RingNode {
        RingNode { id, depth, parent }
    }

    #[test]
    fn rings_by_depth_with_the_start_in_the_centre() {
        let nodes = [
            node(1, 0, None),
            node(2, 1, Some(1)),
            node(3, 1, Some(1)),
            node(4, 1, Some(1)),
            node(5, 2, Some(2)),
            node(6, 2, Some(4)),
        ];
        let p = ring_layout(&nodes);
        assert_eq!(p.len(), 6);
        assert_eq!(p[&1], (0.0, 0.0));
        for id in [2, 3, 4] {
            let r = (p[&id].0.powi(2) + p[&id].1.powi(2)).sqrt();
            assert!((r - 1.0).abs() < 1e-12, "{id}: {r}");
        }
        for id in [5, 6] {
            let r = (p[&id].0.powi(2) + p[&id].1.powi(2)).sqrt();
            assert!((r - 2.0).abs() < 1e-12, "{id}: {r}");
        }
        // Distinct positions on a ring.
        assert!(p[&2] != p[&3] && p[&3] != p[&4]);
        // A child is nearer its parent than the other ring-2 node is.
        let d = |a: (f64, f64), b: (f64, f64)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
        assert!(d(p[&5], p[&2]) < d(p[&6], p[&2]));
    }

    #[test]
    fn bowed_edges_start_and_end_at_the_nodes() {
        let pts = bowed_edge((0.0, 0.0), (2.0, 0.0), 0.25, 5);
        assert_eq!(pts.len(), 5);
        assert_eq!(pts[0], (0.0, 0.0));
        assert_eq!(pts[4], (2.0, 0.0));
        // Bowed to the left of a -> b by half the control offset.
        assert!((pts[2].1 - 0.25).abs() < 1e-12);
        let straight = bowed_edge((0.0, 0.0), (2.0, 0.0), 0.0, 3);
        assert_eq!(straight[1], (1.0, 0.0));
    }

    #[test]
    fn self_loops_touch_their_node() {
        let pts = self_loop((1.0, 0.0), 0.1, 8);
        assert!((pts[4].0 - 1.0).abs() < 1e-12 && pts[4].1.abs() < 1e-12);
        assert!(pts.iter().all(|q| q.0 >= 1.0 - 1e-12));
    }

    #[test]
    fn viridis_ends_and_scale() {
        assert_eq!(viridis(0.0), (68, 1, 84));
        assert_eq!(viridis(1.0), (253, 231, 37));
        assert_eq!(viridis(f64::NAN), (68, 1, 84));
        let s = ColourScale::spanning([-6.0, -4.0, f64::NEG_INFINITY]);
        assert_eq!((s.lo, s.hi), (-6.0, -4.0));
        assert_eq!(s.fraction(-5.0), 0.5);
        assert_eq!(s.fraction(0.0), 1.0);
        assert_eq!(ColourScale::spanning([3.0]).fraction(3.0), 0.5);
    }
}
