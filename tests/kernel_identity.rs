//! Bit-identity of the Hertz energy and gradient, by both kernels (`Kernel::Scalar` and
//! `Kernel::Avx2`, compared on the same machine) and by the `Landscape` methods, against a frozen
//! copy of the scalar code (src/model/hertz.rs before the AVX2 kernel: `for_each_overlap`, the
//! cell list, `for_each_wall`, `poison`, `energy` and `energy_gradient`, copied verbatim apart
//! from taking the system's parameters as arguments; since session 17 the cell list visits its
//! pairs in the all-pairs loop's order, `i < j` lexicographic, which pair lists of every size
//! reproduce). On an AVX2 machine the AVX2 kernel must have run wherever it takes the input
//! (`takes`), so that it cannot silently fall back.
//!
//! Every floating-point result (energy, every gradient entry, the Hessian and the contact list)
//! must agree to the bit (`to_bits`), NaN included, on random configurations of 19 to 300 disks:
//! overlapping, outside the box, far outside it, on cell boundaries, with coincident and nearly
//! coincident centres, and with non-finite coordinates.

use hydra_batch::model::{HertzDisks, Kernel, Landscape, PairList};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------------------------------------
// Frozen reference (do not optimise)
// ---------------------------------------------------------------------------------------------

mod reference {
    const COINCIDENT: f64 = 1e-150;
    const CELL_LIST_MIN_DISKS: usize = 96;

    pub struct Sys<'a> {
        pub radii: &'a [f64],
        pub lx: f64,
        pub ly: f64,
        pub kappa: f64,
        pub max_radius: f64,
    }

    impl Sys<'_> {
        #[inline]
        pub fn for_each_overlap(&self, x: &[f64], mut visit: impl FnMut(usize, usize, f64, f64, f64, f64)) {
            let n = self.radii.len();
            if n < CELL_LIST_MIN_DISKS {
                for i in 0..n {
                    let (xi, yi, ri) = (x[2 * i], x[2 * i + 1], self.radii[i]);
                    for j in (i + 1)..n {
                        let dx = xi - x[2 * j];
                        let dy = yi - x[2 * j + 1];
                        let s = ri + self.radii[j];
                        let r2 = dx * dx + dy * dy;
                        if r2 < s * s {
                            visit(i, j, dx, dy, r2, s);
                        }
                    }
                }
            } else {
                self.for_each_overlap_cells(x, visit);
            }
        }

        fn for_each_overlap_cells(&self, x: &[f64], mut visit: impl FnMut(usize, usize, f64, f64, f64, f64)) {
            let n = self.radii.len();
            let cell = 2.0 * self.max_radius;
            let ncx = ((self.lx / cell).floor() as usize).max(1);
            let ncy = ((self.ly / cell).floor() as usize).max(1);
            let (wx, wy) = (self.lx / ncx as f64, self.ly / ncy as f64);
            let cell_of = |i: usize| -> usize {
                let cx = ((x[2 * i] / wx).floor().max(0.0) as usize).min(ncx - 1);
                let cy = ((x[2 * i + 1] / wy).floor().max(0.0) as usize).min(ncy - 1);
                cy * ncx + cx
            };
            let mut start = vec![0usize; ncx * ncy + 1];
            let cells: Vec<usize> = (0..n).map(cell_of).collect();
            for &c in &cells {
                start[c + 1] += 1;
            }
            for c in 0..ncx * ncy {
                start[c + 1] += start[c];
            }
            let mut fill = start.clone();
            let mut order = vec![0usize; n];
            for (i, &c) in cells.iter().enumerate() {
                order[fill[c]] = i;
                fill[c] += 1;
            }
            let mut found = Vec::new();
            let mut pair = |i: usize, j: usize| {
                let (a, b) = if i < j { (i, j) } else { (j, i) };
                let dx = x[2 * a] - x[2 * b];
                let dy = x[2 * a + 1] - x[2 * b + 1];
                let s = self.radii[a] + self.radii[b];
                let r2 = dx * dx + dy * dy;
                if r2 < s * s {
                    found.push((a, b, dx, dy, r2, s));
                }
            };
            for cy in 0..ncy {
                for cx in 0..ncx {
                    let c = cy * ncx + cx;
                    let here = &order[start[c]..start[c + 1]];
                    for (k, &i) in here.iter().enumerate() {
                        for &j in &here[k + 1..] {
                            pair(i, j);
                        }
                    }
                    let neighbours = [
                        (cx + 1 < ncx).then(|| c + 1),
                        (cy + 1 < ncy && cx > 0).then(|| c + ncx - 1),
                        (cy + 1 < ncy).then(|| c + ncx),
                        (cy + 1 < ncy && cx + 1 < ncx).then(|| c + ncx + 1),
                    ];
                    for d in neighbours.into_iter().flatten() {
                        for &i in here {
                            for &j in &order[start[d]..start[d + 1]] {
                                pair(i, j);
                            }
                        }
                    }
                }
            }
            found.sort_by_key(|&(a, b, ..)| (a, b));
            for (a, b, dx, dy, r2, s) in found {
                visit(a, b, dx, dy, r2, s);
            }
        }

        #[inline]
        pub fn for_each_wall(&self, x: &[f64], mut visit: impl FnMut(usize, usize, f64, f64)) {
            for (i, &r) in self.radii.iter().enumerate() {
                for (axis, side) in [(0, self.lx), (1, self.ly)] {
                    let q = x[2 * i + axis];
                    let low = r - q;
                    if low > 0.0 {
                        visit(i, axis, -1.0, low);
                    }
                    let high = r - (side - q);
                    if high > 0.0 {
                        visit(i, axis, 1.0, high);
                    }
                }
            }
        }

        #[inline]
        fn direction(dx: f64, dy: f64, r2: f64) -> (f64, f64, f64) {
            let r = r2.sqrt();
            if r > COINCIDENT {
                (dx / r, dy / r, r)
            } else {
                (1.0, 0.0, 0.0)
            }
        }

        pub fn energy(&self, x: &[f64]) -> f64 {
            let mut pair = 0.0;
            self.for_each_overlap(x, |_, _, _, _, r2, s| {
                let delta = s - r2.sqrt();
                pair += delta * delta * quarter(delta);
            });
            let mut wall = 0.0;
            self.for_each_wall(x, |_, _, _, w| wall += w * w);
            self.kappa * (4.0 / 9.0 * pair + 0.5 * wall) + poison(x)
        }

        pub fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
            grad.iter_mut().for_each(|g| *g = 0.0);
            let k = self.kappa;
            let mut pair = 0.0;
            self.for_each_overlap(x, |i, j, dx, dy, r2, s| {
                let r = r2.sqrt();
                let delta = s - r;
                let q = quarter(delta);
                pair += delta * delta * q;
                let f = k * delta * q;
                let (fx, fy) = if r > COINCIDENT {
                    let c = f / r;
                    (c * dx, c * dy)
                } else {
                    (f, 0.0)
                };
                grad[2 * i] -= fx;
                grad[2 * i + 1] -= fy;
                grad[2 * j] += fx;
                grad[2 * j + 1] += fy;
            });
            let mut wall = 0.0;
            self.for_each_wall(x, |i, axis, sign, w| {
                wall += w * w;
                grad[2 * i + axis] += sign * k * w;
            });
            k * (4.0 / 9.0 * pair + 0.5 * wall) + poison(x)
        }

        /// Row-major `dim x dim`.
        pub fn hessian(&self, x: &[f64]) -> Vec<f64> {
            let d = 2 * self.radii.len();
            let mut h = vec![0.0; d * d];
            let k = self.kappa;
            self.for_each_overlap(x, |i, j, dx, dy, r2, s| {
                let (ux, uy, r) = Self::direction(dx, dy, r2);
                let delta = s - r;
                let q = quarter(delta);
                let kn = 1.25 * k * q;
                let t = if r > COINCIDENT { k * delta * q / r } else { 0.0 };
                let b = [
                    [kn * ux * ux - t * (1.0 - ux * ux), (kn + t) * ux * uy],
                    [(kn + t) * ux * uy, kn * uy * uy - t * (1.0 - uy * uy)],
                ];
                for a in 0..2 {
                    for c in 0..2 {
                        h[(2 * i + a) * d + 2 * i + c] += b[a][c];
                        h[(2 * j + a) * d + 2 * j + c] += b[a][c];
                        h[(2 * i + a) * d + 2 * j + c] -= b[a][c];
                        h[(2 * j + a) * d + 2 * i + c] -= b[a][c];
                    }
                }
            });
            self.for_each_wall(x, |i, axis, _, _| h[(2 * i + axis) * d + 2 * i + axis] += k);
            h
        }

        pub fn pairs(&self, x: &[f64]) -> Vec<(usize, usize)> {
            let mut pairs = Vec::new();
            self.for_each_overlap(x, |i, j, _, _, _, _| pairs.push((i, j)));
            pairs.sort_unstable();
            pairs
        }
    }

    #[inline]
    fn poison(x: &[f64]) -> f64 {
        let mut acc = [0.0; 4];
        let chunks = x.chunks_exact(4);
        let rest = chunks.remainder();
        for c in chunks {
            for l in 0..4 {
                acc[l] += c[l] * 0.0;
            }
        }
        rest.iter()
            .fold(acc[0] + acc[1] + acc[2] + acc[3], |a, v| a + v * 0.0)
    }

    #[inline]
    fn quarter(delta: f64) -> f64 {
        delta.sqrt().sqrt()
    }
}

fn sys(d: &HertzDisks) -> reference::Sys<'_> {
    let (lx, ly) = d.box_size();
    reference::Sys {
        radii: d.radii(),
        lx,
        ly,
        kappa: d.kappa(),
        max_radius: d.radii().iter().cloned().fold(0.0, f64::max),
    }
}

fn system(n: usize) -> HertzDisks {
    if n == 19 {
        HertzDisks::paper()
    } else {
        HertzDisks::paper_like(n)
    }
}

// ---------------------------------------------------------------------------------------------
// Configurations
// ---------------------------------------------------------------------------------------------

/// A random configuration of `d` built from `seed` in one of several styles, then decorated with
/// coincident pairs, near-coincident pairs and non-finite or huge coordinates by `extras`.
fn configuration(d: &HertzDisks, style: u8, extras: u8, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = d.n();
    let (lx, ly) = d.box_size();
    let rmax = d.radii().iter().cloned().fold(0.0, f64::max);
    let cell = 2.0 * rmax;
    let (ncx, ncy) = (((lx / cell).floor()).max(1.0), ((ly / cell).floor()).max(1.0));
    let mut x: Vec<f64> = Vec::with_capacity(2 * n);
    for _ in 0..n {
        let (px, py) = match style % 8 % 6 {
            // Uniform in the box: at packing fraction 0.74, many overlaps.
            0 => (rng.gen_range(0.0..lx), rng.gen_range(0.0..ly)),
            // Uniform with a margin outside the box.
            1 => (
                rng.gen_range(-0.3 * lx..1.3 * lx),
                rng.gen_range(-0.3 * ly..1.3 * ly),
            ),
            // Sparse-ish near-lattice: few overlaps, many near misses.
            2 => {
                let k = x.len() / 2;
                let side = (n as f64).sqrt().ceil();
                let (a, b) = ((k as f64) % side, ((k as f64) / side).floor());
                (
                    (a + 0.5) * lx / side + rng.gen_range(-0.02..0.02),
                    (b + 0.5) * ly / side + rng.gen_range(-0.02..0.02),
                )
            }
            // On cell boundaries up to +-1e-12 (where floor() decides the cell).
            3 => {
                let bx = rng.gen_range(0..=ncx as i64) as f64 * lx / ncx;
                let by = rng.gen_range(0..=ncy as i64) as f64 * ly / ncy;
                let e = [-1e-12, 0.0, 1e-12];
                (
                    bx + e[rng.gen_range(0..3)] + rng.gen_range(-0.05..0.05) * f64::from(rng.gen_range(0..2)),
                    by + e[rng.gen_range(0..3)],
                )
            }
            // A tight cluster: nearly every pair overlaps.
            4 => (
                0.5 * lx + rng.gen_range(-0.1..0.1),
                0.5 * ly + rng.gen_range(-0.1..0.1),
            ),
            // Near a corner, partly outside: walls on two sides and overlaps.
            _ => (rng.gen_range(-0.1..0.3), rng.gen_range(-0.1..0.3)),
        };
        x.push(px);
        x.push(py);
    }
    // Near the contact threshold: pairs at distance s (1 + delta), delta from a few ulps to
    // 1e-6 either way (where a single-precision pre-filter would go wrong), the whole
    // configuration shifted far from the origin for some (coarser coordinates).
    if style % 8 >= 6 {
        let radii = d.radii();
        let deltas = [
            0.0, 1e-16, -1e-16, 3e-16, -3e-16, 1e-12, -1e-12, 1e-9, -1e-9, 3e-8, -3e-8, 1e-7, -1e-7, 1e-6,
            -1e-6,
        ];
        for _ in 0..rng.gen_range(n / 4..n + 1) {
            let (a, b) = (rng.gen_range(0..n), rng.gen_range(0..n));
            if a == b {
                continue;
            }
            let s = radii[a] + radii[b];
            let dist = s * (1.0 + deltas[rng.gen_range(0..deltas.len())]);
            let t: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            x[2 * b] = x[2 * a] + dist * t.cos();
            x[2 * b + 1] = x[2 * a + 1] + dist * t.sin();
        }
        if style % 8 == 7 {
            let shift = [1.0, 1e3, 1e5, 5e5, 2e6][rng.gen_range(0..5)];
            x.iter_mut().for_each(|v| *v += shift);
        }
    }
    // Coincident pairs (distance exactly 0 or far below 1e-150).
    if extras & 1 != 0 {
        for _ in 0..rng.gen_range(1..4) {
            let (a, b) = (rng.gen_range(0..n), rng.gen_range(0..n));
            x[2 * b] = x[2 * a];
            x[2 * b + 1] = x[2 * a + 1];
        }
    }
    // Near the origin, separations that straddle the coincident threshold.
    if extras & 2 != 0 {
        let (a, b) = (rng.gen_range(0..n), rng.gen_range(0..n));
        let seps = [1e-100, 1e-149, 1e-150, 1e-151, 1e-200, 1e-310, 5e-324, 0.0];
        x[2 * a] = 0.0;
        x[2 * a + 1] = 0.0;
        x[2 * b] = seps[rng.gen_range(0..seps.len())];
        x[2 * b + 1] = seps[rng.gen_range(0..seps.len())];
    }
    // A non-finite coordinate.
    if extras & 4 != 0 {
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN];
        let a = rng.gen_range(0..2 * n);
        x[a] = bad[rng.gen_range(0..bad.len())];
    }
    // Huge and tiny finite coordinates (cell index saturation).
    if extras & 8 != 0 {
        let big = [1e300, -1e300, f64::MAX, f64::MIN, 1e20, -1e20, -0.0, 5e-324];
        for _ in 0..rng.gen_range(1..3) {
            let a = rng.gen_range(0..2 * n);
            x[a] = big[rng.gen_range(0..big.len())];
        }
    }
    x
}

// ---------------------------------------------------------------------------------------------
// Checks
// ---------------------------------------------------------------------------------------------

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|a| a.to_bits()).collect()
}

/// Whether this machine runs the AVX2 kernel at all.
fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    return false;
}

/// Whether the AVX2 kernel must take `x` (see `Kernel`): on an AVX2 machine, coordinates NaN or
/// at most `2^20` in magnitude and, for the cell list (96 disks and more), a configuration
/// `spread` over the box by construction (no crowded cells). The radii of every system here are
/// in the kernel's range.
fn takes(d: &HertzDisks, x: &[f64], spread: bool) -> bool {
    avx2() && x.iter().all(|v| v.is_nan() || v.abs() <= 1048576.0) && (d.n() < 96 || spread)
}

/// Energy, gradient, Hessian and contacts of `d` at `x` against the frozen reference, to the bit,
/// by both kernels and by the `Landscape` methods; with `avx2`, the AVX2 kernel must have run.
fn check(d: &HertzDisks, x: &[f64], with_hessian: bool, avx2: bool) -> Result<(), TestCaseError> {
    let r = sys(d);
    let dim = d.dim();
    let mut g_ref = vec![0.0; dim];
    let e_ref = r.energy_gradient(x, &mut g_ref);
    let e_only_ref = r.energy(x);
    for kernel in [Some(Kernel::Scalar), Some(Kernel::Avx2), None] {
        // A dirty gradient buffer: every entry must be overwritten.
        let mut g = vec![f64::NAN; dim];
        let (e, e_only, ran) = match kernel {
            Some(k) => {
                let ((e, ran), (e_only, ran_only)) =
                    (d.energy_gradient_with(k, x, &mut g), d.energy_with(k, x));
                prop_assert_eq!(ran, ran_only);
                (e, e_only, Some(ran))
            }
            None => (d.energy_gradient(x, &mut g), d.energy(x), None),
        };
        let by = kernel.map_or("Landscape".to_string(), |k| format!("{k:?}"));
        prop_assert_eq!(
            e.to_bits(),
            e_ref.to_bits(),
            "{}: energy_gradient energy {} vs {}",
            by,
            e,
            e_ref
        );
        prop_assert_eq!(bits(&g), bits(&g_ref), "{}: gradient differs", by);
        prop_assert_eq!(
            e_only.to_bits(),
            e_only_ref.to_bits(),
            "{}: energy {} vs {}",
            by,
            e_only,
            e_only_ref
        );
        if x.iter().any(|v| !v.is_finite()) {
            prop_assert!(
                e.is_nan() && e_only.is_nan(),
                "{}: a non-finite coordinate must poison the energy",
                by
            );
        }
        match kernel {
            Some(Kernel::Scalar) => prop_assert_eq!(ran, Some(Kernel::Scalar)),
            Some(Kernel::Avx2) if avx2 => {
                prop_assert_eq!(ran, Some(Kernel::Avx2), "the AVX2 kernel did not run")
            }
            _ => {}
        }
    }
    // With a pair list: built at `x`, then serving points within its reach (all coordinates
    // moved by up to 0.999 reach, pseudo-randomly), each against the reference.
    let mut list = PairList::new();
    let mut g = vec![f64::NAN; dim];
    let e = d.energy_gradient_listed(x, &mut g, &mut list);
    prop_assert_eq!(e.to_bits(), e_ref.to_bits(), "listed energy {} vs {}", e, e_ref);
    prop_assert_eq!(bits(&g), bits(&g_ref), "listed gradient differs");
    // (On an AVX2 machine, at any size: coordinates NaN or at most 2^20, which the list is
    // built at, crowded or not; it serves only points near finite ones.)
    let built = lists_used() && x.iter().all(|v| v.is_nan() || v.abs() <= 1048576.0);
    prop_assert_eq!(list.rebuilds(), u64::from(built), "the list was (not) built");
    if built {
        // The candidates are the pairs within the skin, whichever search found them.
        let within = pairs_within(&r, x, r.max_radius / 8.0).len();
        prop_assert_eq!(list.candidates(), within, "the list's candidates");
    }
    if built && x.iter().all(|v| v.is_finite()) {
        let mut state = x.iter().fold(0u64, |h, v| h.rotate_left(5) ^ v.to_bits());
        for _ in 0..4 {
            let moved: Vec<f64> = x
                .iter()
                .map(|v| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let u = (state >> 11) as f64 / (1u64 << 53) as f64;
                    v + 0.999 * list.reach() * (2.0 * u - 1.0)
                })
                .collect();
            let mut g_ref = vec![0.0; dim];
            let e_ref = r.energy_gradient(&moved, &mut g_ref);
            let e = d.energy_gradient_listed(&moved, &mut g, &mut list);
            prop_assert_eq!(e.to_bits(), e_ref.to_bits(), "served energy {} vs {}", e, e_ref);
            prop_assert_eq!(bits(&g), bits(&g_ref), "served gradient differs");
        }
        prop_assert_eq!(list.rebuilds(), 1, "a point within reach rebuilt the list");
    }
    prop_assert_eq!(d.contacts(x).pairs, r.pairs(x));
    // The cell list misses no overlap: the overlapping pairs by the all-pairs test, whatever the
    // size (independent of the reference's own cell list).
    prop_assert_eq!(r.pairs(x), pairs_within(&r, x, 0.0), "the cell list's overlaps");
    if with_hessian {
        let h = d.hessian(x);
        let h_ref = r.hessian(x);
        let h_rows: Vec<f64> = (0..dim)
            .flat_map(|a| (0..dim).map(move |b| (a, b)))
            .map(|(a, b)| h[(a, b)])
            .collect();
        prop_assert_eq!(bits(&h_rows), bits(&h_ref), "hessian differs");
    }
    Ok(())
}

/// The pairs `i < j` closer than `(R_i + pad) + R_j` (`pad = 0` adds exactly nothing) by the
/// plain all-pairs test.
fn pairs_within(r: &reference::Sys<'_>, x: &[f64], pad: f64) -> Vec<(usize, usize)> {
    let n = r.radii.len();
    (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter(|&(i, j)| {
            let (dx, dy) = (x[2 * i] - x[2 * j], x[2 * i + 1] - x[2 * j + 1]);
            let s = (r.radii[i] + pad) + r.radii[j];
            dx * dx + dy * dy < s * s
        })
        .collect()
}

/// Styles of `configuration` that spread the disks over the box.
fn spread(style: u8) -> bool {
    matches!(style % 8, 0 | 2 | 3 | 6)
}

fn config(cases: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

const SIZES: [usize; 6] = [19, 64, 95, 96, 128, 300];

proptest! {
    #![proptest_config(config(3000))]

    /// Random sizes, styles and decorations.
    #[test]
    fn bit_identical_random(size in 0..SIZES.len(), style in 0u8..8, extras in 0u8..16, seed in any::<u64>()) {
        let n = SIZES[size];
        let d = system(n);
        let x = configuration(&d, style, extras, seed);
        check(&d, &x, n <= 128 && seed % 8 == 0, takes(&d, &x, spread(style)))?;
    }

    /// Fully random coordinates for the paper system (proptest's own values, shrinkable).
    #[test]
    fn bit_identical_paper_raw(x in prop::collection::vec(-0.2..1.2f64, 38)) {
        let d = HertzDisks::paper();
        check(&d, &x, true, takes(&d, &x, true))?;
    }
}

/// Each size, style and decoration at least once (deterministic).
#[test]
fn bit_identical_every_style() {
    for &n in &SIZES {
        let d = system(n);
        for style in 0..8 {
            for extras in 0..16 {
                for seed in 0..3 {
                    let x = configuration(&d, style, extras, seed * 1000 + u64::from(extras));
                    check(&d, &x, n <= 96 && seed == 0, takes(&d, &x, spread(style))).unwrap();
                }
            }
        }
    }
}

/// `presses` (one disk's pairs, `O(N)`) is entry `i` of `bearing` (the pair search, the cell
/// list from 96 disks on) at every threshold, on every size, style and decoration.
#[test]
fn presses_is_bearings_entry() {
    let mut pressing = [0usize; 2];
    for &n in &SIZES {
        let d = system(n);
        for style in 0..8 {
            for extras in 0..16 {
                let x = configuration(&d, style, extras, 77 + u64::from(extras));
                for min_force in [0.0, 1e-11, 1e-4] {
                    let all = d.bearing(&x, min_force);
                    for (i, &b) in all.iter().enumerate() {
                        assert_eq!(
                            d.presses(&x, i, min_force),
                            b,
                            "n {n} style {style} extras {extras} disk {i} min_force {min_force}"
                        );
                        pressing[usize::from(b)] += 1;
                    }
                }
            }
        }
    }
    assert!(pressing.iter().all(|&k| k > 1000), "{pressing:?}");
}

/// Every disk on one point, and every disk at the same NaN.
#[test]
fn bit_identical_degenerate() {
    for &n in &SIZES {
        let d = system(n);
        let (lx, ly) = d.box_size();
        for p in [(0.5 * lx, 0.5 * ly), (0.0, 0.0), (lx, 0.3 * ly), (-1.0, 2.0 * ly)] {
            let x: Vec<f64> = (0..n).flat_map(|_| [p.0, p.1]).collect();
            check(&d, &x, n <= 64, takes(&d, &x, false)).unwrap();
        }
        let x = vec![f64::NAN; 2 * n];
        check(&d, &x, false, takes(&d, &x, false)).unwrap();
        assert!(d.energy(&x).is_nan());
    }
}

/// Other systems: polydisperse radii in a rectangular box with kappa != 1 (all-pairs and cell
/// list), one and two disks, and disks so small that the cell list would have far more cells
/// than disks (coarsened to at most `4 N + 1024`; the AVX2 kernel handed these back before).
#[test]
fn bit_identical_other_systems() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut systems = vec![
        HertzDisks::new(vec![0.2], 1.0, 1.0, 1.0).unwrap(),
        HertzDisks::new(vec![0.2, 0.3], 1.0, 1.5, 3.0).unwrap(),
        HertzDisks::new(vec![1e-3; 150], 1.0, 1.0, 1.0).unwrap(),
    ];
    for (n, lx, ly, kappa) in [(40, 2.0, 1.0, 2.5), (97, 3.0, 2.0, 0.7), (500, 6.0, 4.0, 1.5)] {
        let radii: Vec<f64> = (0..n).map(|_| rng.gen_range(0.04..0.16)).collect();
        systems.push(HertzDisks::new(radii, lx, ly, kappa).unwrap());
    }
    for d in &systems {
        for style in 0..8 {
            for extras in [0, 1, 2, 4, 8, 3] {
                for seed in 0..4 {
                    let x = configuration(d, style, extras, seed);
                    let avx2 = takes(d, &x, spread(style));
                    check(d, &x, d.n() <= 40 && seed == 0, avx2).unwrap();
                }
            }
        }
    }
}

/// Tiny disks in a huge box: a cell grid of the disks' size would have 10^12 cells. Every
/// kernel evaluates (on coarser cells), to the same bits, and the energy is that of the pairs
/// and walls summed directly.
#[test]
fn huge_sparse_box_evaluates() {
    let n = 100;
    let d = HertzDisks::new(vec![1e-4; n], 100.0, 100.0, 1.0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // Pairs of disks overlapping by 1e-5, scattered; disk 0 also into the left wall by 2e-5.
    let mut x = vec![0.0; 2 * n];
    for p in 0..n / 2 {
        let (cx, cy) = (rng.gen_range(1.0..99.0), rng.gen_range(1.0..99.0));
        let cx = if p == 0 { 0.8e-4 } else { cx };
        x[4 * p..4 * p + 4].copy_from_slice(&[cx, cy, cx + 1.9e-4, cy]);
    }
    let dim = 2 * n;
    let (mut g1, mut g2, mut g3) = (vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]);
    let (e1, _) = d.energy_gradient_with(Kernel::Scalar, &x, &mut g1);
    let (e2, ran) = d.energy_gradient_with(Kernel::Avx2, &x, &mut g2);
    let e3 = d.energy_gradient_listed(&x, &mut g3, &mut PairList::new());
    if avx2() {
        assert_eq!(ran, Kernel::Avx2, "the AVX2 kernel takes the coarsened grid");
    }
    assert_eq!((e1.to_bits(), bits(&g1)), (e2.to_bits(), bits(&g2)));
    assert_eq!((e1.to_bits(), bits(&g1)), (e3.to_bits(), bits(&g3)));
    // (4/9) delta^(9/4) per pair and (1/2) w^2 for the wall (kappa 1); the coordinates near 50
    // carry the distances to about 1e-10 of themselves.
    let delta: f64 = 2e-4 - 1.9e-4;
    let expected = (n / 2) as f64 * 4.0 / 9.0 * delta.powf(2.25) + 0.5 * 2e-5_f64.powi(2);
    assert!((e1 - expected).abs() < 1e-6 * expected, "{e1} against {expected}");
}

/// Whether `energy_gradient_listed` uses its list here (the AVX2 kernel runs and is preferred).
fn lists_used() -> bool {
    avx2() && Kernel::preferred() == Kernel::Avx2
}

/// Two disks of radius 0.2 in a 2 x 2 box: a list built at `x0` serves `moved(reach)` (of the
/// list's own reach), where energy and gradient must be the reference's. The energy there and the
/// list's candidates.
fn served_pair(x0: [f64; 4], moved: impl Fn(f64) -> [f64; 4]) -> (f64, usize) {
    let d = HertzDisks::new(vec![PAIR_RADIUS, PAIR_RADIUS], 2.0, 2.0, 1.0).unwrap();
    let mut list = PairList::new();
    let (mut g, mut g_ref) = (vec![0.0; 4], vec![0.0; 4]);
    d.energy_gradient_listed(&x0, &mut g, &mut list);
    let x = moved(list.reach());
    let e_ref = sys(&d).energy_gradient(&x, &mut g_ref);
    let e = d.energy_gradient_listed(&x, &mut g, &mut list);
    assert_eq!(list.rebuilds(), 1, "the moved point is served by the first list");
    assert_eq!((e.to_bits(), bits(&g)), (e_ref.to_bits(), bits(&g_ref)));
    (e, list.candidates())
}

const PAIR_RADIUS: f64 = 0.2;

/// A pair just outside contact when the list is built comes into contact within its reach: the
/// list must hold it. Two disks of radius `R` at distance `2 R + 0.4 skin` (`skin = R / 8`, reach
/// `skin / 4`) each move by 0.99 of the reach towards the other in both coordinates: they overlap.
#[test]
fn pair_list_holds_pairs_that_come_into_contact() {
    if !lists_used() {
        return;
    }
    let skin = PAIR_RADIUS / 8.0;
    let x0 = [0.5, 0.5, 0.5 + 2.0 * PAIR_RADIUS + 0.4 * skin, 0.5];
    let (e, candidates) = served_pair(x0, |reach| {
        assert_eq!(reach, skin / 4.0);
        let m = 0.99 * reach;
        [x0[0] + m, 0.5 + m, x0[2] - m, 0.5 - m]
    });
    assert!(e > 0.0, "the disks overlap after the move");
    assert_eq!(candidates, 1);
}

/// The worst case of the reach: two disks on a diagonal just beyond the list's threshold
/// (distance `(2 R + skin)(1 + 1e-9)`, so not listed) each move by all but `1e-12` of the reach
/// in both coordinates towards the other, closing the gap by `2 sqrt(2) reach = 0.71 skin`. The
/// list serves the point without the pair, which must not overlap: a reach of `skin / 2` or more
/// would let it.
#[test]
fn pair_list_reach_is_safe_in_the_worst_case() {
    if !lists_used() {
        return;
    }
    let skin = PAIR_RADIUS / 8.0;
    let offset = (2.0 * PAIR_RADIUS + skin) * (1.0 + 1e-9) / 2f64.sqrt();
    let x0 = [0.6, 0.6, 0.6 + offset, 0.6 + offset];
    let (e, candidates) = served_pair(x0, |reach| {
        let m = reach * (1.0 - 1e-12);
        [x0[0] + m, x0[1] + m, x0[2] - m, x0[3] - m]
    });
    assert_eq!(candidates, 0, "the pair is just outside the list");
    assert_eq!(e, 0.0, "the disks still do not overlap");
}

/// One list used by turns for two 19-disk systems with other radii, at the same points: each
/// system's results, as the list is rebuilt for the other's radii.
#[test]
fn pair_list_is_rebuilt_for_other_radii() {
    let (a, b) = (
        HertzDisks::paper(),
        HertzDisks::new(vec![0.125; 19], 1.0, 1.0, 1.0).unwrap(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut list = PairList::new();
    let mut differ = 0;
    for round in 0..50u64 {
        let x = configuration(&a, 0, 0, rng.gen());
        for (k, d) in [&a, &b, &a].into_iter().enumerate() {
            let (mut g, mut g_ref) = (vec![0.0; 38], vec![0.0; 38]);
            let e_ref = sys(d).energy_gradient(&x, &mut g_ref);
            let e = d.energy_gradient_listed(&x, &mut g, &mut list);
            assert_eq!(
                (e.to_bits(), bits(&g)),
                (e_ref.to_bits(), bits(&g_ref)),
                "round {round}, system {k}"
            );
            if lists_used() {
                assert_eq!(
                    list.rebuilds(),
                    3 * round + k as u64 + 1,
                    "round {round}, system {k}"
                );
            }
        }
        differ += usize::from(b.contacts(&x).pairs != a.contacts(&x).pairs);
    }
    assert!(
        differ > 25,
        "the two systems' contacts differ at only {differ} of 50 points"
    );
}

/// One list follows random walks of random configurations of systems of 19 to 300 disks (below
/// and from the cell list's size; steps of a tenth of the reach, so that it serves many points
/// between rebuilds); every point against the reference.
#[test]
fn pair_list_follows_random_walks() {
    let mut walks = 0;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let systems = [
        system(19),
        system(64),
        system(95),
        HertzDisks::new(vec![0.11; 19], 1.0, 1.0, 1.0).unwrap(),
        system(96),
        system(300),
    ];
    let mut list = PairList::new();
    let mut served = 0;
    for _ in 0..20 {
        for d in &systems {
            let r = sys(d);
            let dim = d.dim();
            let mut x = configuration(d, rng.gen_range(0..8), 0, rng.gen());
            let reach = d.radii().iter().cloned().fold(0.0, f64::max) / 32.0;
            let before = list.rebuilds();
            let (mut g, mut g_ref) = (vec![0.0; dim], vec![0.0; dim]);
            for _ in 0..200 {
                for v in x.iter_mut() {
                    *v += rng.gen_range(-0.1..0.1) * reach;
                }
                let e_ref = r.energy_gradient(&x, &mut g_ref);
                let e = d.energy_gradient_listed(&x, &mut g, &mut list);
                assert_eq!(e.to_bits(), e_ref.to_bits());
                assert_eq!(bits(&g), bits(&g_ref));
            }
            if takes(d, &x, true) && lists_used() {
                walks += 1;
                let builds = list.rebuilds() - before;
                assert!(builds >= 1, "a new system must rebuild the list");
                served += 200 - builds;
            }
        }
    }
    assert!(
        !lists_used() || (walks > 40 && served > walks * 150),
        "{walks} walks, {served} points served"
    );
}
