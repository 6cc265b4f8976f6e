//! Physics test suite: the model against finite differences and against an independent
//! implementation (tests/common/independent.rs, written from model.md alone), the numerics on the
//! Müller-Brown surface against high-precision reference values, and the jamming analysis.
//!
//! Every check that compares with a tolerance also checks, in the same case, that a deliberately
//! wrong answer (a factor 2, a flipped sign, a doubled wall term, a flipped tangential term)
//! fails the same comparison: a tolerance too loose to see these would make the test useless.

// Numerical code indexes several arrays by one coordinate or mode index.
#![allow(clippy::needless_range_loop)]

mod common;

use common::data::start_minimum;
use common::independent as ind;
use hydra_batch::model::{max_abs, HertzDisks, Landscape, MullerBrown, Wall};
use hydra_batch::numerics::jamming::{analyse, rattlers, Label};
use hydra_batch::numerics::minimize::{fire, gradient_descent, newton, FireParams, NewtonTarget};
use hydra_batch::numerics::saddle::{count_negative, refine_saddle, RefineParams};
use hydra_batch::numerics::string::{climb, ClimbParams, StringStop};
use nalgebra::DMatrix;
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// `cases` cases, or `PROPTEST_CASES` when set (for a longer run).
fn config(cases: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    ProptestConfig {
        cases,
        // Do not write proptest-regressions/ files into the repository.
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn gradient<L: Landscape>(l: &L, x: &[f64]) -> Vec<f64> {
    let mut g = vec![0.0; l.dim()];
    l.energy_gradient(x, &mut g);
    g
}

fn to_rows(h: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..h.nrows())
        .map(|a| (0..h.ncols()).map(|b| h[(a, b)]).collect())
        .collect()
}

fn system(d: &HertzDisks) -> (Vec<f64>, f64, f64) {
    let (lx, ly) = d.box_size();
    (d.radii().to_vec(), lx, ly)
}

/// Central finite differences of the energy against `grad`, with the step actually taken
/// (`(x + h) - (x - h)` in floating point). Error model: truncation `h^2/6 E'''` plus round-off
/// `eps E / h`; the caller keeps the stencil inside one smooth piece of the energy.
/// Tolerance per component: `1e-7 + 1e-6 |fd|`.
fn check_gradient_fd(energy: &dyn Fn(&[f64]) -> f64, x: &[f64], grad: &[f64], h: f64) -> Result<(), String> {
    let mut xp = x.to_vec();
    for a in 0..x.len() {
        xp[a] = x[a] + h;
        let (up, ep) = (xp[a], energy(&xp));
        xp[a] = x[a] - h;
        let (down, em) = (xp[a], energy(&xp));
        xp[a] = x[a];
        let fd = (ep - em) / (up - down);
        let tol = 1e-7 + 1e-6 * fd.abs();
        if (grad[a] - fd).abs() > tol || !grad[a].is_finite() {
            return Err(format!(
                "component {a}: gradient {} vs finite difference {fd}",
                grad[a]
            ));
        }
    }
    Ok(())
}

/// Central finite differences of the gradient against the Hessian `hess`, column by column, plus
/// exact symmetry. Tolerance per entry: `1e-7 + 1e-5 s` with `s` the largest |entry| of rows a
/// and b (the FD error of an entry is relative to the terms summed into it, not to their sum,
/// which can cancel).
fn check_hessian_fd(
    grad: &dyn Fn(&[f64]) -> Vec<f64>,
    x: &[f64],
    hess: &[Vec<f64>],
    h: f64,
) -> Result<(), String> {
    let d = x.len();
    let row_max: Vec<f64> = hess.iter().map(|r| max_abs(r)).collect();
    let mut xp = x.to_vec();
    for b in 0..d {
        xp[b] = x[b] + h;
        let (up, gp) = (xp[b], grad(&xp));
        xp[b] = x[b] - h;
        let (down, gm) = (xp[b], grad(&xp));
        xp[b] = x[b];
        for a in 0..d {
            let fd = (gp[a] - gm[a]) / (up - down);
            let tol = 1e-7 + 1e-5 * row_max[a].max(row_max[b]);
            if (hess[a][b] - fd).abs() > tol || !hess[a][b].is_finite() {
                return Err(format!(
                    "entry ({a}, {b}): Hessian {} vs finite difference {fd}",
                    hess[a][b]
                ));
            }
        }
    }
    for a in 0..d {
        for b in 0..a {
            if hess[a][b] != hess[b][a] {
                return Err(format!("not symmetric at ({a}, {b})"));
            }
        }
    }
    Ok(())
}

/// The tangential part `sum (f/r)(I - u u^T)` (with the block signs of the Hessian) of the pair
/// Hessian, from the independent geometry: subtracting it twice flips its sign, a plausible bug.
fn tangential_part(radii: &[f64], x: &[f64]) -> Vec<Vec<f64>> {
    let d = x.len();
    let mut t = vec![vec![0.0; d]; d];
    for (i, j) in ind::contact_pairs(radii, x) {
        let dx = [x[2 * i] - x[2 * j], x[2 * i + 1] - x[2 * j + 1]];
        let r = (dx[0] * dx[0] + dx[1] * dx[1]).sqrt();
        let delta = radii[i] + radii[j] - r;
        let c = delta.powf(1.25) / r;
        for a in 0..2 {
            for b in 0..2 {
                let id = if a == b { 1.0 } else { 0.0 };
                let k = c * (id - dx[a] * dx[b] / (r * r));
                t[2 * i + a][2 * i + b] += k;
                t[2 * j + a][2 * j + b] += k;
                t[2 * i + a][2 * j + b] -= k;
                t[2 * j + a][2 * i + b] -= k;
            }
        }
    }
    t
}

fn add_scaled(a: &[Vec<f64>], s: f64, b: &[Vec<f64>]) -> Vec<Vec<f64>> {
    a.iter()
        .zip(b)
        .map(|(ra, rb)| ra.iter().zip(rb).map(|(p, q)| p + s * q).collect())
        .collect()
}

fn scaled(a: &[Vec<f64>], s: f64) -> Vec<Vec<f64>> {
    a.iter().map(|r| r.iter().map(|v| s * v).collect()).collect()
}

/// The largest single force term: the largest `delta^(5/4)` of a pair and `w` of a wall. The
/// round-off of a finite difference of the gradient is about `eps * force_scale / h`.
fn force_scale(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> f64 {
    let mut m: f64 = 0.0;
    for (i, j) in ind::contact_pairs(radii, x) {
        let r = (x[2 * i] - x[2 * j]).hypot(x[2 * i + 1] - x[2 * j + 1]);
        m = m.max((radii[i] + radii[j] - r).powf(1.25));
    }
    for (i, k) in ind::wall_contacts(radii, lx, ly, x) {
        let q = x[2 * i + k % 2];
        let side = if k % 2 == 0 { lx } else { ly };
        m = m.max(if k < 2 {
            radii[i] - q
        } else {
            radii[i] - (side - q)
        });
    }
    m
}

/// Smallest distance between two centres.
fn min_distance(x: &[f64]) -> f64 {
    let n = x.len() / 2;
    let mut m = f64::INFINITY;
    for i in 0..n {
        for j in (i + 1)..n {
            m = m.min((x[2 * i] - x[2 * j]).hypot(x[2 * i + 1] - x[2 * j + 1]));
        }
    }
    m
}

/// Finite-difference checks of gradient and Hessian of `disks` at `x`, with the power checks
/// (wrong answers must fail the same comparison). Returns Ok(false) when the configuration was
/// skipped.
///
/// Smoothness: the pair energy (4/9) delta^(9/4) is C^2 but not C^3 at delta = 0 (its third
/// derivative ~ delta^(-3/4) diverges), and the wall energy w^2/2 is only C^1 at w = 0 (its second
/// derivative jumps from 0 to 1). A central difference whose stencil crosses delta = 0 or w = 0,
/// or comes close to it, has an error of order 1 for the Hessian (the jump of the wall stiffness,
/// or k_n ~ delta^(1/4) varying on the scale of the step) and of order h for the gradient. So the
/// steps are tied to `gap`, the smallest |delta| or |w| over all pairs and walls (contacts or
/// not): h_grad = min(1e-6, gap/10) and h_hess = min(1e-6, gap/100). Then the truncation error of
/// a Hessian entry, relative to k_n, is about (1/32)(h/delta)^2 <= 3e-6 (tolerance 1e-5), and the
/// gradient's is below 1e-9. Two nearly coincident centres (distance r) are the other
/// non-smooth place: the pair energy is a cone in x_i - x_j at r = 0 and the tangential
/// stiffness f/r varies on the scale r, so both steps are also at most r_min/1000 (relative
/// error (h/r)^2/6 < 1e-6). A configuration is skipped when the round-off of the Hessian
/// difference, eps * force_scale / h_hess, would exceed 2e-8 (a fifth of the absolute
/// tolerance): in a random state, when some contact is within ~1e-6 of forming or breaking
/// (probability ~1e-3) or two centres are within ~1e-5.
fn fd_checks(disks: &HertzDisks, x: &[f64]) -> Result<bool, String> {
    let (radii, lx, ly) = system(disks);
    let gap = ind::min_gap(&radii, lx, ly, x);
    let r_min = min_distance(x);
    let hg = (gap / 10.0).min(1e-6).min(r_min / 1000.0);
    let hh = (gap / 100.0).min(1e-6).min(r_min / 1000.0);
    let roundoff = f64::EPSILON * force_scale(&radii, lx, ly, x) / hh;
    if roundoff.is_nan() || roundoff > 2e-8 {
        return Ok(false);
    }
    let energy = |y: &[f64]| disks.energy(y);
    let grad = |y: &[f64]| gradient(disks, y);
    let g = grad(x);
    check_gradient_fd(&energy, x, &g, hg)?;
    let h = to_rows(&disks.hessian(x));
    check_hessian_fd(&grad, x, &h, hh)?;

    // Power: the same comparisons must reject plausible bugs. (At a minimum the gradient is ~0
    // and a factor 2 on it is invisible: those two checks need some force.)
    let fail = |what: &str, r: Result<(), String>| match r {
        Ok(()) => Err(format!("the check did not catch {what}")),
        Err(_) => Ok(()),
    };
    if max_abs(&g) > 1e-5 {
        let g2: Vec<f64> = g.iter().map(|v| 2.0 * v).collect();
        fail(
            "a gradient twice too large",
            check_gradient_fd(&energy, x, &g2, hg),
        )?;
        let gm: Vec<f64> = g.iter().map(|v| -v).collect();
        fail(
            "a gradient of the wrong sign",
            check_gradient_fd(&energy, x, &gm, hg),
        )?;
    }
    fail(
        "a Hessian twice too large",
        check_hessian_fd(&grad, x, &scaled(&h, 2.0), hh),
    )?;
    fail(
        "a Hessian of the wrong sign",
        check_hessian_fd(&grad, x, &scaled(&h, -1.0), hh),
    )?;
    let walls = ind::wall_contacts(&radii, lx, ly, x);
    if !walls.is_empty() {
        let mut hw = h.clone();
        for &(i, k) in &walls {
            let a = 2 * i + k % 2;
            hw[a][a] += 1.0;
        }
        fail("a doubled wall stiffness", check_hessian_fd(&grad, x, &hw, hh))?;
    }
    let t = tangential_part(&radii, x);
    if max_abs(&t.concat()) > 1e-4 {
        fail(
            "a tangential term of the wrong sign",
            check_hessian_fd(&grad, x, &add_scaled(&h, 2.0, &t), hh),
        )?;
    }
    Ok(true)
}

/// Library vs independent implementation: energy, forces, Hessian and contacts, to 1e-12 relative
/// (the two differ only in summation order and in `powf` against `sqrt(sqrt())`, both a few ulp).
fn agree_with_independent(disks: &HertzDisks, x: &[f64]) -> Result<(), String> {
    let (radii, lx, ly) = system(disks);
    let e_ind = ind::energy(&radii, lx, ly, x);
    let e = disks.energy(x);
    let mut g = vec![0.0; x.len()];
    let e2 = disks.energy_gradient(x, &mut g);
    if (e - e_ind).abs() > 1e-12 * e_ind.abs() || (e2 - e).abs() > 1e-14 * e.abs() {
        return Err(format!("energy {e} (with gradient {e2}) vs independent {e_ind}"));
    }
    let f_ind = ind::forces(&radii, lx, ly, x);
    let fscale = max_abs(&f_ind);
    for a in 0..x.len() {
        if (-g[a] - f_ind[a]).abs() > 1e-12 * fscale {
            return Err(format!("force {a}: {} vs independent {}", -g[a], f_ind[a]));
        }
    }
    let h_ind = ind::hessian(&radii, lx, ly, x);
    let h = disks.hessian(x);
    let hscale = max_abs(&h_ind.concat());
    for a in 0..x.len() {
        for b in 0..x.len() {
            if (h[(a, b)] - h_ind[a][b]).abs() > 1e-12 * hscale {
                return Err(format!(
                    "Hessian ({a}, {b}): {} vs independent {}",
                    h[(a, b)],
                    h_ind[a][b]
                ));
            }
        }
    }
    let c = disks.contacts(x);
    let pairs_ind = ind::contact_pairs(&radii, x);
    if c.pairs != pairs_ind {
        let missing: Vec<_> = pairs_ind.iter().filter(|p| !c.pairs.contains(p)).collect();
        let extra: Vec<_> = c.pairs.iter().filter(|p| !pairs_ind.contains(p)).collect();
        return Err(format!(
            "contact pairs differ: missing {missing:?}, extra {extra:?}"
        ));
    }
    let mut walls: Vec<(usize, usize)> = c
        .walls
        .iter()
        .map(|&(i, w)| {
            let k = match w {
                Wall::Left => 0,
                Wall::Bottom => 1,
                Wall::Right => 2,
                Wall::Top => 3,
            };
            (i, k)
        })
        .collect();
    walls.sort_unstable();
    if walls != ind::wall_contacts(&radii, lx, ly, x) {
        return Err("wall contacts differ".into());
    }
    Ok(())
}

/// Coordinates of the disks of `d`, uniform in `[-margin, lx + margin] x [-margin, ly + margin]`,
/// a quarter of them placed on a cell boundary up to +-1e-12, where floor() decides. The cells
/// assumed are those of the library's doc comment (side >= 2 max R, an integer number per box
/// side); if the library's cells differ, these coordinates are merely random.
fn positions(d: &HertzDisks, margin: f64) -> impl Strategy<Value = Vec<f64>> {
    let n = d.radii().len();
    let (lx, ly) = d.box_size();
    let cell = 2.0 * d.radii().iter().cloned().fold(0.0, f64::max);
    let coord = |side: f64| {
        let cells = (side / cell).floor() as i64;
        prop_oneof![
            3 => -margin..side + margin,
            1 => (0..=cells, -1i32..=1)
                .prop_map(move |(k, e)| k as f64 * side / cells.max(1) as f64 + e as f64 * 1e-12),
        ]
    };
    (
        prop::collection::vec(coord(lx), n),
        prop::collection::vec(coord(ly), n),
    )
        .prop_map(|(xs, ys)| xs.into_iter().zip(ys).flat_map(|(a, b)| [a, b]).collect())
}

// ---------------------------------------------------------------------------------------------
// Analytic values
// ---------------------------------------------------------------------------------------------

/// Hand-computed values: one pair counted once, one wall, the signs of the forces.
#[test]
fn hertz_analytic_two_disks_and_a_wall() {
    let disks = HertzDisks::new(vec![0.1, 0.1], 1.0, 1.0, 1.0).unwrap();
    // Pair at distance 0.15 in the middle: overlap 0.05, no wall.
    let x = [0.425, 0.5, 0.575, 0.5];
    let e = 4.0 / 9.0 * 0.05_f64.powf(2.25);
    assert!((disks.energy(&x) - e).abs() < 1e-13 * e);
    let g = gradient(&disks, &x);
    let f = 0.05_f64.powf(1.25);
    // Repulsive: disk 0 (left) is pushed to -x, its gradient is +f.
    let expected = [f, 0.0, -f, 0.0];
    for a in 0..4 {
        assert!((g[a] - expected[a]).abs() < 1e-15, "{g:?} vs {expected:?}");
    }
    // One disk 0.03 into the left wall and 0.02 into the top wall, the other far away.
    let x = [0.07, 0.92, 0.5, 0.3];
    let e = 0.5 * (0.03_f64.powi(2) + 0.02_f64.powi(2));
    assert!((disks.energy(&x) - e).abs() < 1e-15);
    let g = gradient(&disks, &x);
    // Forces into the box: +x from the left wall, -y from the top wall.
    let expected = [-0.03, 0.02, 0.0, 0.0];
    for a in 0..4 {
        assert!((g[a] - expected[a]).abs() < 1e-15, "{g:?} vs {expected:?}");
    }
    let h = disks.hessian(&x);
    assert_eq!(h[(0, 0)], 1.0);
    assert_eq!(h[(1, 1)], 1.0);
    assert_eq!(h.iter().filter(|v| **v != 0.0).count(), 2);
    // The independent implementation agrees on both.
    for x in [[0.425, 0.5, 0.575, 0.5], [0.07, 0.92, 0.5, 0.3]] {
        agree_with_independent(&disks, &x).unwrap();
    }
}

#[test]
fn paper_system_and_paper_like_sizes() {
    let p = HertzDisks::paper();
    assert_eq!(p.radii(), &ind::paper_radii()[..]);
    assert_eq!(p.box_size(), (1.0, 1.0));
    assert_eq!(p.dim(), 38);
    assert_eq!(HertzDisks::paper_like(19), p);
    assert_eq!(HertzDisks::paper_like(4096).n(), 4096);
    let too_many = HertzDisks::new(vec![1e-3; 4097], 1.0, 1.0, 1.0).unwrap_err();
    assert_eq!(too_many, hydra_batch::model::SystemError::TooMany(4097));
    assert!(too_many.to_string().contains("at most 4096 disks"), "{too_many}");
    let phi = |d: &HertzDisks| {
        let (lx, ly) = d.box_size();
        d.radii()
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .sum::<f64>()
            / (lx * ly)
    };
    let phi_paper = phi(&p);
    assert!((phi_paper - 0.7386).abs() < 1e-3, "{phi_paper}");
    for n in [64, 100, 1024] {
        let d = HertzDisks::paper_like_at(n, 0.84);
        assert_eq!(d.radii(), HertzDisks::paper_like(n).radii());
        assert!((phi(&d) - 0.84).abs() < 1e-12, "n = {n}: {}", phi(&d));
    }
    for n in [128, 300] {
        let d = HertzDisks::paper_like(n);
        let (lx, ly) = d.box_size();
        assert_eq!(d.radii().len(), n);
        assert!(lx > 1.0 && lx == ly);
        let large = d.radii().iter().filter(|&&r| r == 0.1313).count();
        assert_eq!(large + d.radii().iter().filter(|&&r| r == 0.0940).count(), n);
        assert!((large as f64 / n as f64 - 8.0 / 19.0).abs() < 0.5 / n as f64);
        assert!(
            (phi(&d) - phi_paper).abs() < 1e-12,
            "n = {n}: {} vs {phi_paper}",
            phi(&d)
        );
    }
}

#[test]
fn check_state_rejects_bad_states() {
    let p = HertzDisks::paper();
    let x = start_minimum();
    assert!(p.check_state(&x).is_ok());
    assert!(p.check_state(&x[..36]).is_err());
    let mut y = x.clone();
    y[5] = f64::NAN;
    assert!(p.check_state(&y).is_err());
    let mut y = x.clone();
    y[4] = -1e-9;
    assert!(p.check_state(&y).is_err());
    let mut y = x.clone();
    y[7] = 1.0 + 1e-9;
    assert!(p.check_state(&y).is_err());
}

// ---------------------------------------------------------------------------------------------
// Finite differences
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config(1024))]

    /// Uniform random positions of the paper's 19 disks in the unit box: large overlaps, wall
    /// contacts.
    #[test]
    fn fd_uniform_paper(x in prop::collection::vec(0.0..1.0f64, 38)) {
        let disks = HertzDisks::paper();
        let (radii, lx, ly) = system(&disks);
        prop_assume!(!ind::contact_pairs(&radii, &x).is_empty());
        prop_assume!(!ind::wall_contacts(&radii, lx, ly, &x).is_empty());
        let done = fd_checks(&disks, &x).map_err(TestCaseError::fail)?;
        prop_assume!(done, "contact network within ~1e-6 of changing");
    }

    /// Dense, jammed-like states: the reference minimum moved by up to 0.01 per coordinate (small
    /// overlaps 1e-4..1e-2, as at minima and saddles, many wall contacts).
    #[test]
    fn fd_dense_paper(dx in prop::collection::vec(-0.01..0.01f64, 38)) {
        let disks = HertzDisks::paper();
        let x: Vec<f64> = start_minimum().iter().zip(&dx).map(|(a, b)| a + b).collect();
        let (radii, lx, ly) = system(&disks);
        prop_assume!(ind::contact_pairs(&radii, &x).len() >= 10);
        prop_assume!(!ind::wall_contacts(&radii, lx, ly, &x).is_empty());
        let done = fd_checks(&disks, &x).map_err(TestCaseError::fail)?;
        prop_assume!(done, "contact network within ~1e-6 of changing");
    }
}

/// The reference minimum itself (tiny overlaps) and the independent Hessian there.
#[test]
fn fd_at_reference_minimum() {
    let disks = HertzDisks::paper();
    let x = start_minimum();
    // One pair (2, 13) overlaps by only 2e-9 here: the steps shrink to 2e-10 and 2e-11.
    assert!(
        fd_checks(&disks, &x).unwrap(),
        "gap too small at the reference minimum"
    );
}

// ---------------------------------------------------------------------------------------------
// Library against the independent implementation (all pairs vs cell list)
// ---------------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn independent_paper(x in positions(&HertzDisks::paper(), 0.05)) {
        agree_with_independent(&HertzDisks::paper(), &x).map_err(TestCaseError::fail)?;
    }
}

fn rectangular_120() -> HertzDisks {
    let radii: Vec<f64> = (0..120)
        .map(|i| if i % 3 == 0 { 0.1313 } else { 0.0940 })
        .collect();
    HertzDisks::new(radii, 4.1, 1.3, 1.0).unwrap()
}

proptest! {
    #![proptest_config(config(192))]

    /// 128 disks: above the cell-list threshold.
    #[test]
    fn independent_paper_like_128(x in positions(&HertzDisks::paper_like(128), 0.05)) {
        let disks = HertzDisks::paper_like(128);
        agree_with_independent(&disks, &x).map_err(TestCaseError::fail)?;
    }

    /// A rectangular box (different cell counts along x and y).
    #[test]
    fn independent_rectangular_120(x in positions(&rectangular_120(), 0.05)) {
        let disks = rectangular_120();
        agree_with_independent(&disks, &x).map_err(TestCaseError::fail)?;
    }
}

proptest! {
    #![proptest_config(config(96))]

    #[test]
    fn independent_paper_like_300(x in positions(&HertzDisks::paper_like(300), 0.05)) {
        let disks = HertzDisks::paper_like(300);
        agree_with_independent(&disks, &x).map_err(TestCaseError::fail)?;
    }
}

/// Disks far outside the box (clamped into the border cells), overlapping each other out there,
/// and in the corners.
#[test]
fn independent_far_outside_box() {
    let disks = HertzDisks::paper_like(128);
    let (l, _) = disks.box_size();
    let mut rng = StdRng::seed_from_u64(7);
    let mut x: Vec<f64> = (0..256).map(|_| rng.gen_range(0.0..l)).collect();
    let far = [
        (-0.7, 1.0),
        (-0.65, 1.05),
        (l + 0.5, 0.3),
        (l + 0.45, 0.35),
        (-2.0, -2.0),
        (-1.9, -2.05),
        (l + 3.0, l + 3.0),
        (l + 3.1, l + 2.95),
        (0.5, -0.3),
        (0.55, -0.25),
    ];
    for (k, (a, b)) in far.iter().enumerate() {
        x[2 * k] = *a;
        x[2 * k + 1] = *b;
    }
    agree_with_independent(&disks, &x).unwrap();
    let pairs = disks.contacts(&x).pairs;
    for k in 0..5 {
        assert!(
            pairs.contains(&(2 * k, 2 * k + 1)),
            "pair {} outside the box missed",
            k
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Coincident centres
// ---------------------------------------------------------------------------------------------

fn assert_finite(disks: &HertzDisks, x: &[f64]) -> (f64, Vec<f64>, DMatrix<f64>) {
    let e = disks.energy(x);
    let mut g = vec![0.0; x.len()];
    let e2 = disks.energy_gradient(x, &mut g);
    let h = disks.hessian(x);
    assert!(e.is_finite() && e2.is_finite(), "energy {e} {e2}");
    assert!(g.iter().all(|v| v.is_finite()), "gradient {g:?}");
    assert!(h.iter().all(|v| v.is_finite()), "Hessian not finite");
    (e, g, h)
}

#[test]
fn coincident_two_disks() {
    let disks = HertzDisks::paper();
    let (radii, lx, ly) = system(&disks);
    let mut x = start_minimum();
    // Disk 10 on top of disk 3 (a large and a small disk).
    x[20] = x[6];
    x[21] = x[7];
    let (e, g, _) = assert_finite(&disks, &x);
    // The energy is well defined at distance 0.
    let e_ind = ind::energy(&radii, lx, ly, &x);
    assert!((e - e_ind).abs() < 1e-12 * e_ind, "{e} vs {e_ind}");
    // The coincident pair's force is full size, along one direction, equal and opposite.
    let f = (radii[3] + radii[10]).powf(1.25);
    assert!(max_abs(&g) > 0.5 * f);
    // Deterministic.
    let (e2, g2, h2) = assert_finite(&disks, &x);
    assert_eq!(e, e2);
    assert_eq!(g, g2);
    assert_eq!(h2, disks.hessian(&x));
    // Two disks alone at one point in the middle: net force zero, a pushing direction.
    let two = HertzDisks::new(vec![0.1313, 0.094], 1.0, 1.0, 1.0).unwrap();
    let y = [0.5, 0.5, 0.5, 0.5];
    let (e, g, _) = assert_finite(&two, &y);
    assert!((e - 4.0 / 9.0 * (0.2253_f64).powf(2.25)).abs() < 1e-15);
    assert!((g[0] + g[2]).abs() < 1e-15 && (g[1] + g[3]).abs() < 1e-15);
    assert!((g[0].hypot(g[1]) - 0.2253_f64.powf(1.25)).abs() < 1e-14, "{g:?}");
    // Gradient descent separates them.
    let m = gradient_descent(&two, &y, 0.1, 1e-10, 100_000);
    assert!(m.converged && m.energy < 1e-15, "{m:?}");
}

#[test]
fn coincident_all_disks_and_near_coincident() {
    let disks = HertzDisks::paper();
    for p in [(0.5, 0.5), (0.0, 0.0), (1.0, 0.3)] {
        let x: Vec<f64> = (0..19).flat_map(|_| [p.0, p.1]).collect();
        let (e, g, _) = assert_finite(&disks, &x);
        assert!(e > 0.0);
        // Newton's third law: the pair forces cancel, only walls push the cluster.
        let (radii, lx, ly) = system(&disks);
        let walls: f64 = ind::forces(&radii, lx, ly, &x).iter().step_by(2).sum();
        let sum: f64 = g.iter().step_by(2).sum();
        assert!((sum + walls).abs() < 1e-12, "{sum} {walls}");
    }
    for big in [(0.5, 0.5), (0.3, 0.7)] {
        let x: Vec<f64> = (0..128).flat_map(|_| [big.0, big.1]).collect();
        assert_finite(&HertzDisks::paper_like(128), &x);
    }
    // Nearly coincident, down to subnormal separations: near the origin, where such separations
    // are representable (0.5 + 1e-100 == 0.5). Both disks then also press on the left and bottom
    // walls, whose gradient part -(R - q) is removed before checking the pair force.
    let two = HertzDisks::new(vec![0.1313, 0.094], 1.0, 1.0, 1.0).unwrap();
    let f = 0.2253_f64.powf(1.25);
    for d in [1e-100, 1e-149, 1e-151, 1e-200, 1e-310, 5e-324] {
        for x in [
            [0.0, 0.0, d, 0.0],
            [0.0, 0.0, 0.0, d],
            [0.0, 0.0, d, d],
            [d, d, 0.0, 0.0],
        ] {
            assert!(x.iter().any(|&v| v > 0.0));
            let (_, g, _) = assert_finite(&two, &x);
            let radii = two.radii();
            let pair: Vec<f64> = (0..4).map(|a| g[a] + (radii[a / 2] - x[a])).collect();
            assert!((pair[0].hypot(pair[1]) - f).abs() < 1e-12, "d = {d}: {g:?}");
            assert!((pair[0] + pair[2]).abs() < 1e-12 && (pair[1] + pair[3]).abs() < 1e-12);
        }
    }
    // Analyse and minimisation do not produce NaN from a coincident state.
    let x: Vec<f64> = (0..19).flat_map(|_| [0.5, 0.5]).collect();
    let j = analyse(&disks, &x);
    assert!(j.eigenvalues.iter().all(|v| v.is_finite()));
    let m = fire(&disks, &x, FireParams::default(), 1e-9, 100_000);
    assert!(m.x.iter().all(|v| v.is_finite()) && m.energy.is_finite());
}

// ---------------------------------------------------------------------------------------------
// Müller-Brown
// ---------------------------------------------------------------------------------------------

// Reference stationary points of the Müller-Brown surface, standard parameters
// A = (-200, -100, -170, 15), a = (-1, -1, -6.5, 0.7), b = (0, 0, 11, 0.6), c = (-10, -10, -6.5, 0.7),
// x0 = (1, 0, -0.5, -1), y0 = (0, 0.5, 1.5, 1). Computed with mpmath at 40 digits: 60 Newton steps
// with the analytic gradient and Hessian from the published 6-digit positions, final gradient
// below 1e-38, each rounded to the nearest f64 (Python `repr(float(mpf))`). 20-digit values:
//   minimum A (-0.55822363463302427747, 1.4417258418046686551)  E = -146.6995172099540137
//   minimum B ( 0.62349940493087650977, 0.028037758528685665749) E = -108.16672411685235499
//   minimum C (-0.050010822998206057751, 0.46669410487197208777) E = -80.767818129659028156
//   saddle 1 (-0.82200155873273209741, 0.62431280281487136129)  E = -40.664843508657404291
//   saddle 2 ( 0.21248658200066200686, 0.29298832510736776515)  E = -72.24894011232521151
// Hessian eigenvalues: A (410.53, 4068.2), B (543.84, 3005.4), C (221.04, 1479.2),
// saddle 1 (-750.86, 490.24), saddle 2 (-735.25, 510.89).
// They agree with the published values: minima (-0.558224, 1.441726) E = -146.699,
// (0.623499, 0.028038) E = -108.167, (-0.050011, 0.466694) E = -80.768; saddles
// (-0.822002, 0.624313) E = -40.665, (0.212487, 0.292988) E = -72.249.
const MB_MINIMA: [([f64; 2], f64); 3] = [
    ([-0.5582236346330243, 1.4417258418046686], -146.69951720995402),
    ([0.6234994049308765, 0.028037758528685664], -108.16672411685235),
    ([-0.050010822998206056, 0.4666941048719721], -80.76781812965903),
];
const MB_SADDLES: [([f64; 2], f64); 2] = [
    ([-0.8220015587327321, 0.6243128028148713], -40.664843508657405),
    ([0.212486582000662, 0.2929883251073678], -72.24894011232522),
];
/// Saddles adjacent to each minimum (A - saddle 1 - C - saddle 2 - B).
const MB_ADJACENT: [&[usize]; 3] = [&[0], &[1], &[0, 1]];

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q) * (p - q))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn muller_brown_reference_points() {
    let mb = MullerBrown;
    for (p, e) in MB_MINIMA.iter().chain(&MB_SADDLES) {
        assert!((mb.energy(p) - e).abs() < 1e-12, "{p:?}: {} vs {e}", mb.energy(p));
        assert!(max_abs(&gradient(&mb, p)) < 1e-10);
    }
    for (p, _) in &MB_MINIMA {
        let ev = ind::eigenvalues(&to_rows(&mb.hessian(p)));
        assert_eq!(count_negative(&ev, 1e-8), 0);
    }
    for (p, _) in &MB_SADDLES {
        let ev = ind::eigenvalues(&to_rows(&mb.hessian(p)));
        assert_eq!(count_negative(&ev, 1e-8), 1);
    }
}

proptest! {
    #![proptest_config(config(512))]

    /// Müller-Brown gradient and Hessian against finite differences (smooth everywhere).
    #[test]
    fn fd_muller_brown(x in -1.5..1.2f64, y in -0.5..2.0f64) {
        let mb = MullerBrown;
        let p = [x, y];
        let energy = |q: &[f64]| mb.energy(q);
        let grad = |q: &[f64]| gradient(&mb, q);
        let g = grad(&p);
        // MB values are O(100) and curvatures O(1e3): scale the step and the check.
        check_gradient_fd(&energy, &p, &g, 1e-6).map_err(TestCaseError::fail)?;
        let h = to_rows(&mb.hessian(&p));
        check_hessian_fd(&grad, &p, &h, 1e-6).map_err(TestCaseError::fail)?;
        prop_assert!(check_hessian_fd(&grad, &p, &scaled(&h, 2.0), 1e-6).is_err());
    }
}

#[test]
fn muller_brown_newton_reaches_minima() {
    let mb = MullerBrown;
    for (m, e) in &MB_MINIMA {
        for (dx, dy) in [(0.05, 0.03), (-0.04, 0.05), (0.02, -0.06)] {
            let start = [m[0] + dx, m[1] + dy];
            let r = newton(&mb, &start, NewtonTarget::Minimum, 1e-10, 200);
            assert!(r.converged, "{start:?}: {r:?}");
            assert!(dist(&r.x, m) < 1e-8, "{start:?} -> {:?}, expected {m:?}", r.x);
            assert!((r.energy - e).abs() < 1e-9);
        }
    }
}

#[test]
fn muller_brown_refine_saddle_reaches_saddles() {
    let mb = MullerBrown;
    for (s, e) in &MB_SADDLES {
        for (dx, dy) in [(0.03, 0.02), (-0.02, 0.03), (0.01, -0.03)] {
            let start = [s[0] + dx, s[1] + dy];
            let r = refine_saddle(&mb, &start, &[1.0, 0.0], &RefineParams::default());
            assert!(
                dist(&r.x, s) < 1e-8,
                "{start:?} -> {:?}, expected {s:?}: {r:?}",
                r.x
            );
            assert!(r.converged && (r.energy - e).abs() < 1e-9);
            let ev = ind::eigenvalues(&to_rows(&mb.hessian(&r.x)));
            assert_eq!(count_negative(&ev, 1e-8), 1, "{ev:?}");
        }
    }
}

/// A climbing string from each minimum, kicked 0.15 in 12 directions, converges to a point from
/// which refine_saddle lands on a saddle adjacent to that minimum. From the deepest minimum A the
/// surface has no saddle on the far side: kicks between 60 and 240 degrees climb the growing
/// 4th term (+15 exp(...)) towards infinity, and the string must stop as NonFinite, not as a
/// converged point.
#[test]
fn muller_brown_climbing_string_finds_adjacent_saddles() {
    mb_climbs_to_adjacent_saddles(
        &ClimbParams {
            images: 30,
            nu: 2.0,
            dt: 1e-4,
            step_tol: 1e-9,
            force_tol: None,
            max_iter: 1_000_000,
            truncation_tol: 1e-12,
            max_move: None,
            stability: None,
        },
        60.0..=240.0,
        &[StringStop::NonFinite],
    );
}

/// The same with fast mode's adaptive step: a step of at most 1.6 / lambda_max at the start
/// (dt 1.0 is only the upper bound) and no coordinate moving more than 1e-3 per step. It must
/// reach the saddles that a resolved fixed step (1e-5) reaches. Towards infinity the capped step
/// climbs 1e-3 per iteration, so those strings end at the iteration cap rather than at an
/// overflow.
#[test]
fn muller_brown_adaptive_step_finds_the_same_saddles() {
    mb_climbs_to_adjacent_saddles(
        &ClimbParams {
            images: 30,
            nu: 2.0,
            dt: 1.0,
            step_tol: 1e-9,
            force_tol: None,
            max_iter: 100_000,
            truncation_tol: 1e-12,
            max_move: Some(1e-3),
            stability: Some(1.6),
        },
        60.0..=270.0,
        &[StringStop::NonFinite, StringStop::NotConverged],
    );
}

/// From every minimum, 12 kicks; from the deepest minimum A, kicks in `no_saddle_from_a` climb
/// towards infinity and must end as one of `no_saddle`. (At 270 degrees the string with dt
/// 1e-4 reaches the saddle next to A, with dt 1e-5 it goes to infinity like the adaptive step:
/// the first is a discretisation effect of steps of up to 0.03.)
fn mb_climbs_to_adjacent_saddles(
    p: &ClimbParams,
    no_saddle_from_a: std::ops::RangeInclusive<f64>,
    no_saddle: &[StringStop],
) {
    let mb = MullerBrown;
    let kick = 0.15;
    for (k, (m, _)) in MB_MINIMA.iter().enumerate() {
        let mut found = Vec::new();
        for angle in (0..12).map(|a| 30.0 * a as f64) {
            let a = angle.to_radians();
            let end = [m[0] + kick * a.cos(), m[1] + kick * a.sin()];
            let run = climb(&mb, m, &end, p, &|_| true, 0, &mut |_, _, _| false);
            if k == 0 && no_saddle_from_a.contains(&angle) {
                assert!(
                    no_saddle.contains(&run.stop),
                    "min {k}, kick at {angle} degrees: {:?}",
                    run.stop
                );
                continue;
            }
            assert_eq!(
                run.stop,
                StringStop::Converged,
                "min {k}, kick at {angle} degrees"
            );
            let last = run.images.image(run.images.len() - 1).to_vec();
            let tau = run.images.end_tangent();
            let r = refine_saddle(&mb, &last, &tau, &RefineParams::default());
            let hit = MB_SADDLES.iter().position(|(s, _)| dist(&r.x, s) < 1e-8);
            let what = format!(
                "min {k}, kick at {angle} degrees: climbed to {last:?}, refined to {:?}",
                r.x
            );
            let s = hit.unwrap_or_else(|| panic!("{what}: no saddle"));
            assert!(MB_ADJACENT[k].contains(&s), "{what}: saddle {s} is not adjacent");
            // The climbing image itself is already close.
            assert!(dist(&last, &MB_SADDLES[s].0) < 1e-6, "{what}");
            assert_eq!(
                count_negative(&ind::eigenvalues(&to_rows(&mb.hessian(&r.x))), 1e-8),
                1
            );
            // The string rises monotonically from the minimum to the saddle.
            assert!(
                run.energies.windows(2).all(|w| w[1] >= w[0]),
                "{what}: {:?}",
                run.energies
            );
            found.push(s);
        }
        found.sort_unstable();
        found.dedup();
        assert_eq!(found, MB_ADJACENT[k], "min {k}: saddles found");
    }
}

// ---------------------------------------------------------------------------------------------
// Jamming
// ---------------------------------------------------------------------------------------------

/// The independent rattlers, contacts, reduced eigenvalues and label against `analyse`.
fn jamming_agrees(disks: &HertzDisks, x: &[f64]) -> Label {
    let (radii, lx, ly) = system(disks);
    let j = analyse(disks, x);
    let r_ind = ind::rattlers(&radii, lx, ly, x);
    assert_eq!(j.rattlers, r_ind, "rattlers");
    assert_eq!(rattlers(disks, x).0, r_ind);
    let alive = vec![true; radii.len()];
    assert_eq!(
        j.contacts,
        ind::contact_counts(&radii, lx, ly, x, &alive),
        "contacts"
    );
    let ev_ind = ind::reduced_eigenvalues(&radii, lx, ly, x);
    assert_eq!(j.eigenvalues.len(), ev_ind.len());
    let scale = ev_ind.last().copied().unwrap_or(0.0).abs();
    for (a, b) in j.eigenvalues.iter().zip(&ev_ind) {
        assert!((a - b).abs() < 1e-12 * scale.max(1.0), "eigenvalues {a} vs {b}");
    }
    let label = ind::label(&radii, lx, ly, x);
    // A smallest eigenvalue within rounding of the 1e-12 threshold could legitimately fall on
    // either side in two implementations; flag it rather than compare.
    if let Some(&l0) = ev_ind.first() {
        assert!(
            (l0 - 1e-12).abs() > 1e-13,
            "smallest eigenvalue {l0} at the threshold"
        );
    }
    assert_eq!(j.label.as_str(), label);
    j.label
}

#[test]
fn jamming_reference_minimum() {
    let disks = HertzDisks::paper();
    let (radii, lx, ly) = system(&disks);
    let x = start_minimum();
    // It is a minimum of this model (the oracle's force convention is ours).
    assert!(max_abs(&ind::forces(&radii, lx, ly, &x)) < 1e-10);
    assert!(max_abs(&gradient(&disks, &x)) < 1e-10);
    assert_eq!(jamming_agrees(&disks, &x), Label::Jammed);
    let j = analyse(&disks, &x);
    assert_eq!(j.rattlers.iter().filter(|r| !**r).count(), 18);
    assert_eq!(
        ind::rattlers(&radii, lx, ly, &x).iter().filter(|r| !**r).count(),
        18
    );
    assert_eq!(ind::label(&radii, lx, ly, &x), "jammed");
}

#[test]
fn jamming_minima_from_random_starts() {
    let disks = HertzDisks::paper();
    let mut labels = Vec::new();
    for seed in 0..6u64 {
        let mut rng = StdRng::seed_from_u64(seed);
        let x0: Vec<f64> = (0..38).map(|_| rng.gen_range(0.0..1.0)).collect();
        let m = gradient_descent(&disks, &x0, 0.1, 1e-7, 2_000_000);
        assert!(m.converged, "seed {seed}: {m:?}");
        labels.push((seed, jamming_agrees(&disks, &m.x), m.iterations));
    }
    println!("{labels:?}");
}

/// Hand-made cases of the recursive removal: a chain that unravels, a floppy state.
#[test]
fn jamming_hand_made() {
    // No contact at all (small radii): every disk is a rattler.
    let small = HertzDisks::new(vec![0.01; 19], 1.0, 1.0, 1.0).unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    let x: Vec<f64> = (0..19)
        .flat_map(|k| [0.05 + 0.05 * k as f64, rng.gen_range(0.2..0.8)])
        .collect();
    assert_eq!(jamming_agrees(&small, &x), Label::Floppy);
    // A corner disk touching two walls and one disk: 3 contacts, but its neighbour has only one
    // more contact, so the neighbour goes first and then the corner disk.
    let three = HertzDisks::new(vec![0.1, 0.1, 0.1], 1.0, 1.0, 1.0).unwrap();
    let x = [0.099, 0.099, 0.28, 0.099, 0.6, 0.6];
    let (r, c) = rattlers(&three, &x);
    assert_eq!(c, vec![3, 2, 0]);
    assert_eq!(r, vec![true, true, true]);
    assert_eq!(jamming_agrees(&three, &x), Label::Floppy);
}

// ---------------------------------------------------------------------------------------------
// Regressions
// ---------------------------------------------------------------------------------------------

/// A NaN state must never be reported as a converged minimum. It was: `max_abs` folded with
/// `f64::max`, which ignores NaN, so a NaN gradient read as zero force, and a disk with a NaN
/// coordinate failed every overlap test and silently dropped out of a finite energy.
#[test]
fn nan_state_is_not_converged() {
    let mut defects = Vec::new();
    if !max_abs(&[f64::NAN, 1.0]).is_nan() {
        defects.push(format!("max_abs([NaN, 1]) = {}", max_abs(&[f64::NAN, 1.0])));
    }
    let mb = MullerBrown;
    let x = [f64::NAN, 0.0];
    let runs = [
        ("gradient_descent", gradient_descent(&mb, &x, 0.1, 1e-7, 10)),
        ("fire", fire(&mb, &x, FireParams::default(), 1e-7, 10)),
        ("newton", newton(&mb, &x, NewtonTarget::Minimum, 1e-7, 10)),
        (
            "refine_saddle",
            refine_saddle(&mb, &x, &[1.0, 0.0], &RefineParams::default()),
        ),
    ];
    for (name, m) in runs {
        if m.converged {
            defects.push(format!(
                "{name} from (NaN, 0): converged, energy {}, max_force {}",
                m.energy, m.max_force
            ));
        }
    }
    let p = HertzDisks::paper();
    let mut y = start_minimum();
    y[0] = f64::NAN;
    if p.energy(&y).is_finite() {
        defects.push(format!("HertzDisks energy with x0 = NaN: {}", p.energy(&y)));
    }
    assert!(defects.is_empty(), "{defects:#?}");
}

// ---------------------------------------------------------------------------------------------
// Step-size guard
// ---------------------------------------------------------------------------------------------

/// The power-iteration estimate of lambda_max that bounds fast mode's climbing step: at jammed
/// minima from random starts (only those are explored) it is within 5% below the largest eigenvalue of the full
/// decomposition, never above it (beyond rounding), so `1.6 / estimate` stays below the Euler
/// limit `2 / lambda_max`.
#[test]
fn largest_eigenvalue_estimate_at_minima() {
    use hydra_batch::explore::{find_minimum, random_configuration, Method, MinimizeParams};
    use hydra_batch::numerics::linalg::{eigenvalues, largest_eigenvalue};
    // 64 disks at the paper's packing fraction were floppy at every seed tried: 64 at 0.84 (the
    // scaling benchmark's fraction; the box side follows from the disks' area).
    let dense = {
        let p = HertzDisks::paper_like(64);
        let area: f64 = p.radii().iter().map(|r| std::f64::consts::PI * r * r).sum();
        let side = (area / 0.84).sqrt();
        HertzDisks::new(p.radii().to_vec(), side, side, 1.0).unwrap()
    };
    for d in [HertzDisks::paper(), dense] {
        let mp = MinimizeParams::for_method(Method::Fast);
        let mut checked = 0;
        for seed in 0..12 {
            let m = find_minimum(&d, &random_configuration(&d, seed), &mp);
            if analyse(&d, &m.x).label != Label::Jammed {
                // Not explored, so no string climbs from it.
                continue;
            }
            checked += 1;
            let h = d.hessian(&m.x);
            let exact = *eigenvalues(h.clone()).last().expect("eigenvalues");
            let estimate = largest_eigenvalue(&h, 50);
            assert!(
                estimate <= exact * (1.0 + 1e-12) && estimate >= 0.95 * exact,
                "n {} seed {seed}: estimate {estimate}, lambda_max {exact}",
                d.n()
            );
        }
        assert!(
            checked >= 3,
            "n {}: only {checked} of 12 random minima are jammed",
            d.n()
        );
    }
    // A matrix with a known spectrum: diag(1, 2, 3) rotated.
    let q = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
    let a = q
        * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 2.0, 3.0])).fixed_view::<3, 3>(0, 0)
        * q.transpose();
    let a = DMatrix::from_iterator(3, 3, a.iter().cloned());
    assert!((largest_eigenvalue(&a, 200) - 3.0).abs() < 1e-9);
}

/// A state on the descent from a saddle of the paper's system (max force 9.8e-7) whose minimum
/// has a disk just touching a wall: the wall's Hessian entry switches between kappa (1 here) and
/// 0 as it touches and lets go, and Newton alternates between a point where that force vanishes
/// and one where the others do (every other step raises |g|). A Newton that stops at the first
/// rise ends at a max force of 1.0e-11; the polish must get below the 1e-12 that stored minima
/// need, stay in its basin (within the descent's 1e-3 acceptance; its minimum is 1.1e-4 away) and
/// end at a jammed minimum.
#[test]
fn newton_polish_gets_through_a_wall_contact_that_opens_and_closes() {
    let d = HertzDisks::paper();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/newton-alternating.json"
    ))
    .expect("tests/data/newton-alternating.json");
    let x: Vec<f64> = serde_json::from_str(&text).expect("a JSON array of coordinates");
    let mut g = vec![0.0; x.len()];
    d.energy_gradient(&x, &mut g);
    assert!(max_abs(&g) > 1e-7 && max_abs(&g) < 1e-6);
    let m = newton(&d, &x, NewtonTarget::Minimum, 1e-15, 60);
    assert!(m.max_force < 1e-12, "max force {:e}", m.max_force);
    let moved = x.iter().zip(&m.x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(moved < 1e-3, "moved {moved:e}");
    assert_eq!(analyse(&d, &m.x).label, Label::Jammed);
    assert!(m.energy < d.energy(&x));
}

/// Two free disks that overlap by 1e-3 in the middle of the box: their minima are every
/// configuration where they just touch or are apart. The pair force `kappa delta^(5/4)` makes
/// Newton's step land at `delta / 5` (the force falls by 5^(-5/4) = 0.134 per iteration: 13
/// Hessians to a max force below 1e-15); with the try five quarters along each full step, the
/// first step lands on the closing contact (1 Hessian). The same holds for P-RFO at a saddle
/// where a contact closes (the reference saddles: tests/reference.rs).
#[test]
fn newton_lands_on_a_contact_that_closes_at_the_minimum() {
    let d = HertzDisks::new(vec![0.1, 0.1], 1.0, 1.0, 1.0).unwrap();
    let x = vec![0.4, 0.5, 0.4 + 0.2 - 1e-3, 0.5];
    let mut g = vec![0.0; 4];
    d.energy_gradient(&x, &mut g);
    assert!(max_abs(&g) > 1e-4, "a contact to open: {:e}", max_abs(&g));
    let m = newton(&d, &x, NewtonTarget::Minimum, 1e-15, 60);
    assert!(m.max_force < 1e-15, "max force {:e}", m.max_force);
    assert!(m.hessian_evals <= 2, "{} Hessians", m.hessian_evals);
    // It stops where the disks just touch, not apart: the overlap left is tiny.
    let gap = (m.x[2] - m.x[0]).hypot(m.x[3] - m.x[1]) - 0.2;
    assert!(gap.abs() < 1e-6, "gap {gap:e}");
}
