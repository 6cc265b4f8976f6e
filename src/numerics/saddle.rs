//! Newton-type refinement of a saddle (partitioned rational function optimisation with mode
//! following) and the count of negative Hessian modes.

use super::linalg::{norm, solve_symmetric, spectrum, Spectrum, LARGE};
use super::minimize::{try_closing_contact, Evaluated, Minimized};
use crate::model::{max_abs, Landscape};
use nalgebra::DMatrix;

/// Iterations left to a refinement after its first step that raised `|g|`
/// ([`RefineParams::uphill_steps`]): the step is a gamble, and one that has not paid off by then
/// ends as the monotone rule would have ended it. Without the cap, at 256 disks (a Hessian with
/// its eigendecomposition costs 11,000 force evaluations there) fast mode's strings took 44
/// Hessians each instead of 34 without uphill steps; with it 29, while at 19 disks the saving
/// stays (the paper job's first 12 minima: 21.61M string evaluations and 16,356 Hessians,
/// against 21.55M and 16,875 uncapped, 24.28M and 23,843 without uphill steps).
const UPHILL_GRACE: u64 = 20;

/// From [`LARGE`] on, a refinement ends after this many iterations in a row that each change
/// the max force by less than [`STALL_CHANGE`]: it has stalled (at 256 disks, on steps the trust
/// region had cut to slivers) and would mostly stay so until its iterations run out, each with a
/// Hessian and its eigendecomposition (1.4 s at 1024 disks). Not always: one of the reference
/// strings at 19 disks (tests/reference.rs) has 4 such iterations and then converges in 3 more.
/// Below [`LARGE`], where a Hessian costs a few hundred force evaluations, refinements go on as
/// they always have.
const STALL_ITERATIONS: u64 = 3;
/// The relative change of the max force below which an iteration counts as stalled. None of the
/// 28 hand-off refinements that converged in 40 strings at 256 disks had one such iteration;
/// 8 of the 15 that failed spent most of their 20 iterations on them.
const STALL_CHANGE: f64 = 1e-3;

/// The largest rational-function shift, relative to the smallest `|lambda|` it acts on, at which a
/// P-RFO step counts as Newton's ([`RefineParams::newton_tail`]). A guard rather than a limit in
/// practice: the shifts grow as the square of the step, so within the trust radius they are far
/// smaller (0.1 and 1 instead give the same steps on the paper job's minima).
const NEWTON_SHIFT: f64 = 1e-2;

/// The Newton step `s` with `H s = -g` on the coordinates whose rows of `h` are not all zero (0
/// on the others), by faer's Bunch-Kaufman `LBL^T` (14 us for the 19-disk Hessian against 90 us
/// for its decomposition; 7 ms against 40 ms at 256 disks). None unless `zero_modes` coordinates
/// are left out and the rest of `h` has exactly one eigenvalue at or below 0 (its inertia, from
/// the factorisation's pivots), or where the step is not finite.
fn newton_step(h: &DMatrix<f64>, g: &[f64], zero_modes: usize) -> Option<Vec<f64>> {
    let n = g.len();
    let kept: Vec<usize> = (0..n)
        .filter(|&i| h.column(i).iter().any(|&v| v != 0.0))
        .collect();
    if n - kept.len() != zero_modes {
        return None;
    }
    let m = kept.len();
    let reduced = faer::Mat::<f64>::from_fn(m, m, |r, c| h[(kept[r], kept[c])]);
    let rhs: Vec<f64> = kept.iter().map(|&i| -g[i]).collect();
    let (solved, below) = solve_symmetric(reduced, &rhs)?;
    if below != 1 {
        return None;
    }
    let mut step = vec![0.0; n];
    for (&i, v) in kept.iter().zip(&solved) {
        step[i] = *v;
    }
    Some(step)
}

/// After a full step to `cur`: a try a quarter step further, for a contact that closes at the
/// saddle ([`try_closing_contact`]); `(trust radius, ftol, iteration, step kind)`. Whether the
/// try was kept.
fn after_full_step<L: Landscape + ?Sized>(
    l: &L,
    step: &[f64],
    (trust, ftol, iterations, kind): (f64, f64, u64, &str),
    cur: &mut Evaluated,
    trial: &mut Evaluated,
    force_evals: &mut u64,
) -> bool {
    let kept = try_closing_contact(l, step, trust, ftol, cur, trial, force_evals);
    tracing::debug!(
        iterations,
        kept,
        max_force = cur.max_force,
        kind,
        "quarter-step try"
    );
    kept
}

/// Stalled iterations in a row after one that took the max force from `before` to `after`.
fn stalled_after(stalled: u64, before: f64, after: f64) -> u64 {
    if (after - before).abs() < STALL_CHANGE * before {
        stalled + 1
    } else {
        0
    }
}

/// Parameters of the saddle refinement.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefineParams {
    /// Stop when every force component is below this.
    pub ftol: f64,
    /// A refined point counts as stationary when its largest force component is below this.
    pub accept: f64,
    /// Largest coordinate change of one step (trust radius).
    pub max_step: f64,
    pub max_iter: u64,
    /// Negative modes with `|lambda| <= soft_factor * max force` are left alone, unless followed. A rattler
    /// that still touches one neighbour with a residual force f has a tangential mode of about
    /// `-f/r` (r >= 2 R_min), whose Newton step `g/lambda` is meaningless; 10 covers
    /// `sqrt(2) / (2 R_min)` for the paper's disks, and the cut vanishes as the force does.
    pub soft_factor: f64,
    /// Steps that raise `|g|` allowed in all, each the first trial of its iteration (the full
    /// P-RFO step within the trust radius). 0 (the default, and stores made before this
    /// existed): every accepted step lowers `|g|`. From a climbing image, the first steps often
    /// raise `|g|` while the iteration heads for the saddle (descending along the modes not
    /// followed, over contacts that open and close), and the monotone rule then shrinks the
    /// trust radius until the refinement gives up; the checks of the result (converged, near the
    /// start point, the index at the refined point) are the same either way. After the first
    /// such step the refinement has [`UPHILL_GRACE`] iterations left.
    #[serde(default)]
    pub uphill_steps: u64,
    /// Newton steps without a decomposition once P-RFO is in its quadratic regime (see
    /// [`refine_saddle`]). false (the default, and stores made before this existed): every
    /// iteration decomposes its Hessian.
    #[serde(default)]
    pub newton_tail: bool,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            ftol: 1e-14,
            accept: 1e-12,
            max_step: 0.01,
            max_iter: 100,
            soft_factor: 10.0,
            uphill_steps: 0,
            newton_tail: false,
        }
    }
}

/// The lowest root of the secular equation `lambda = sum_i g_i^2 / (lambda - lambda_i)` below
/// `min_i lambda_i`: the rational-function shift of the minimising modes. The left side minus the
/// right is increasing on that interval, so bisection is safe.
fn rfo_shift(modes: &[(f64, f64)]) -> f64 {
    if modes.is_empty() {
        return 0.0;
    }
    let g2: f64 = modes.iter().map(|(_, g)| g * g).sum();
    let lmin = modes.iter().map(|(l, _)| *l).fold(f64::INFINITY, f64::min);
    let f = |x: f64| x - modes.iter().map(|(l, g)| g * g / (x - l)).sum::<f64>();
    let mut lo = lmin.min(0.0) - g2.sqrt() - 1.0;
    let mut hi = lmin - 1e-300_f64.max(lmin.abs() * 1e-15);
    if f(hi) <= 0.0 {
        return hi;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-16 * hi.abs().max(1e-300) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// P-RFO (Baker, J. Comput. Chem. 7, 385, 1986) maximising along one followed Hessian mode and
/// minimising along all others. The followed mode is first the eigenvector with the largest
/// overlap with `follow` (the climbing string's tangent, say), then at every step the one with
/// the largest overlap with the previous followed mode, among the negative modes if there are
/// any. Modes with
/// `|lambda| <= 1e-12 max |lambda|` (free rattlers) and negative modes above
/// `-soft_factor max |g|` (residual rattler contacts) are left alone. Near an index-1 saddle the
/// step is Newton's, so convergence is quadratic, but for a contact that closes at the saddle
/// (linear: a full step within the trust radius is followed by a try a quarter step further,
/// [`try_closing_contact`]). A trust region on the largest coordinate change (at most
/// `max_step`) shrinks until a step lowers `|g|` (the 2-norm), so every accepted point is better
/// than the last, but for up to `uphill_steps` full steps taken although they raise it (after
/// the first of which the refinement has [`UPHILL_GRACE`] iterations left). From [`LARGE`] on, a
/// refinement that stalls ends early ([`STALL_ITERATIONS`]).
///
/// With `newton_tail`, after an iteration that shows the quadratic regime the next ones take the
/// Newton step `H s = -g` by a factorisation ([`newton_step`]: a sixth of a decomposition's cost
/// at 19 and at 256 disks). The regime: one negative active mode, the one followed; no modes
/// left alone but zero ones; both rational-function shifts below [`NEWTON_SHIFT`] of the
/// smallest `|lambda|` they act on (so that P-RFO's step is Newton's to that fraction); the full
/// step taken, lowering `|g|`, and no contact closing (no quarter step kept). A Newton step is
/// taken only where the Hessian's zero modes are still as many as its all-zero rows (free
/// rattlers, which stay put, as P-RFO leaves zero modes alone), the rest of it has exactly one
/// eigenvalue at or below 0, and the whole step lies within the trust radius and lowers `|g|`;
/// else the iteration decomposes the same Hessian and goes on as P-RFO. The index is verified
/// where it always is, at the refined point.
pub fn refine_saddle<L: Landscape + ?Sized>(
    l: &L,
    x0: &[f64],
    follow: &[f64],
    p: &RefineParams,
) -> Minimized {
    refine_saddle_from(l, x0, follow, p, None)
}

/// [`refine_saddle`] given the spectrum of the Hessian at `x0` (the hand-off test's), which its
/// first iteration uses instead of decomposing that Hessian again; `hessian_evals` then counts
/// only the Hessians it computes itself. The same result as [`refine_saddle`], to the bit. (At
/// 1024 disks a spectrum takes 1.5 s.)
pub fn refine_saddle_from<L: Landscape + ?Sized>(
    l: &L,
    x0: &[f64],
    follow: &[f64],
    p: &RefineParams,
    first: Option<Spectrum>,
) -> Minimized {
    refine(l, x0, follow, p, first).0
}

/// [`refine_saddle_from`] and the number of its iterations that took a Newton step.
fn refine<L: Landscape + ?Sized>(
    l: &L,
    x0: &[f64],
    follow: &[f64],
    p: &RefineParams,
    mut first: Option<Spectrum>,
) -> (Minimized, u64) {
    let n = x0.len();
    let mut newton_steps = 0;
    let mut cur = Evaluated::at(l, x0.to_vec());
    let (mut iterations, mut force_evals, mut hessian_evals) = (0, 1, 0);
    let mut followed = follow.to_vec();
    let mut trust = p.max_step;
    let mut uphill = p.uphill_steps;
    // The iteration of the first step that raised |g|.
    let mut went_up: Option<u64> = None;
    let mut trial = Evaluated::scratch(n);
    // Iterations in a row that changed the max force by less than STALL_CHANGE.
    let mut stalled: u64 = 0;
    // The last iteration showed the quadratic regime (with this many zero modes): try Newton's
    // step first.
    let mut newton: Option<usize> = None;
    'outer: while cur.max_force >= p.ftol && iterations < p.max_iter && cur.max_force.is_finite() {
        if went_up.is_some_and(|t| iterations - t >= UPHILL_GRACE) || stalled >= STALL_ITERATIONS {
            break;
        }
        iterations += 1;
        let max_force = cur.max_force;
        let mut hessian = None;
        if let Some(zero_modes) = newton.take() {
            let h = l.hessian(&cur.x);
            hessian_evals += 1;
            if let Some(step) = newton_step(&h, &cur.g, zero_modes).filter(|s| max_abs(s) <= trust) {
                trial.step_from(l, &cur.x, &step, 1.0);
                force_evals += 1;
                tracing::debug!(
                    iterations,
                    max_force = trial.max_force,
                    energy = trial.energy,
                    "newton step"
                );
                if trial.finite() && norm(&trial.g) < norm(&cur.g) {
                    std::mem::swap(&mut cur, &mut trial);
                    let closing = (trust, p.ftol, iterations, "newton");
                    let kept = after_full_step(l, &step, closing, &mut cur, &mut trial, &mut force_evals);
                    if n >= LARGE {
                        stalled = stalled_after(stalled, max_force, cur.max_force);
                    }
                    // (A kept quarter step is a contact closing: the linear regime.)
                    newton = (!kept).then_some(zero_modes);
                    newton_steps += 1;
                    continue;
                }
            }
            hessian = Some(h);
        }
        let s = first.take().unwrap_or_else(|| match hessian.take() {
            Some(h) => spectrum(h),
            None => {
                hessian_evals += 1;
                spectrum(l.hessian(&cur.x))
            }
        });
        let scale = s.values.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let zero = 1e-12 * scale;
        let cut = zero.max(p.soft_factor * max_force);
        // Modes left alone: zero modes, and weakly negative ones (residual rattler contacts).
        let active = |k: usize| s.values[k] > zero || s.values[k] < -cut;
        let overlap = |k: usize| -> f64 {
            s.vectors
                .column(k)
                .iter()
                .zip(&followed)
                .map(|(a, b)| a * b)
                .sum::<f64>()
                .abs()
        };
        // Follow a negative mode when there is one (the overlap alone can jump to a positive mode
        // when contacts form or break and two modes cross).
        let negative: Vec<usize> = (0..n).filter(|&k| s.values[k] < -cut).collect();
        let negative_count = negative.len();
        let candidates: Vec<usize> = if negative.is_empty() {
            (0..n).collect()
        } else {
            negative
        };
        let f = candidates
            .iter()
            .copied()
            .max_by(|&a, &b| overlap(a).total_cmp(&overlap(b)))
            .unwrap_or(0);
        let gk: Vec<f64> = (0..n)
            .map(|k| s.vectors.column(k).iter().zip(&cur.g).map(|(a, b)| a * b).sum())
            .collect();
        let lf = s.values[f];
        let lambda_p = 0.5 * lf + (0.25 * lf * lf + gk[f] * gk[f]).sqrt();
        let others: Vec<(f64, f64)> = (0..n)
            .filter(|&k| k != f && active(k))
            .map(|k| (s.values[k], gk[k]))
            .collect();
        let lambda_n = rfo_shift(&others);
        // Whether this iteration is in Newton's quadratic regime (`newton_tail`).
        let zero_modes = (0..n).filter(|&k| s.values[k].abs() <= zero).count();
        let left_alone = (0..n).filter(|&k| !active(k)).count();
        let quadratic = p.newton_tail
            && negative_count == 1
            && left_alone == zero_modes
            && lambda_p <= NEWTON_SHIFT * lf.abs()
            && others
                .iter()
                .all(|&(lk, _)| lambda_n.abs() <= NEWTON_SHIFT * lk.abs());
        let mut step = vec![0.0; n];
        for k in 0..n {
            let h = if k == f {
                let d = lf - lambda_p;
                if d != 0.0 {
                    -gk[k] / d
                } else {
                    0.0
                }
            } else if active(k) {
                -gk[k] / (s.values[k] - lambda_n)
            } else {
                0.0
            };
            for (sa, va) in step.iter_mut().zip(s.vectors.column(k).iter()) {
                *sa += h * va;
            }
        }
        followed = s.vectors.column(f).iter().cloned().collect();
        let full = max_abs(&step);
        if !full.is_finite() || full == 0.0 {
            break;
        }
        // Trust region on the largest coordinate change: shrink until the step lowers |g|.
        let gnorm = norm(&cur.g);
        let mut first = true;
        loop {
            let length = full.min(trust);
            trial.step_from(l, &cur.x, &step, length / full);
            force_evals += 1;
            tracing::debug!(
                iterations,
                max_force = trial.max_force,
                energy = trial.energy,
                followed = f,
                lambda_followed = lf,
                lowest = s.values[0],
                step = length,
                "p-rfo step"
            );
            let lower = norm(&trial.g) < gnorm;
            if trial.finite() && (lower || (first && uphill > 0)) {
                if !lower {
                    uphill -= 1;
                    went_up.get_or_insert(iterations);
                }
                std::mem::swap(&mut cur, &mut trial);
                let mut kept = false;
                if length == full {
                    let closing = (trust, p.ftol, iterations, "p-rfo");
                    kept = after_full_step(l, &step, closing, &mut cur, &mut trial, &mut force_evals);
                }
                newton = (quadratic && lower && length == full && !kept).then_some(zero_modes);
                if length == trust {
                    trust = (2.0 * trust).min(p.max_step);
                }
                if n >= LARGE {
                    stalled = stalled_after(stalled, max_force, cur.max_force);
                }
                break;
            }
            first = false;
            trust = 0.25 * length;
            if trust < 1e-14 {
                break 'outer;
            }
        }
    }
    (
        cur.into_minimized(iterations, force_evals, hessian_evals, p.accept),
        newton_steps,
    )
}
/// Number of eigenvalues below `-tol`.
pub fn count_negative(values: &[f64], tol: f64) -> usize {
    values.iter().filter(|&&v| v < -tol).count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// `E = x_0 - eps x_0^2 / 2 + sum_(i >= 1) x_i^2` in `dim` coordinates: an index-1 saddle at
    /// `x_0 = 1 / eps`, far from the start, on a slope of force about 1 that every step (at most
    /// `max_step`) lowers by only `eps max_step`.
    struct Slope {
        eps: f64,
        dim: usize,
    }

    impl Landscape for Slope {
        fn dim(&self) -> usize {
            self.dim
        }
        fn energy(&self, x: &[f64]) -> f64 {
            x[0] - 0.5 * self.eps * x[0] * x[0] + x[1..].iter().map(|v| v * v).sum::<f64>()
        }
        fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
            grad[0] = 1.0 - self.eps * x[0];
            for (g, v) in grad[1..].iter_mut().zip(&x[1..]) {
                *g = 2.0 * v;
            }
            self.energy(x)
        }
        fn hessian(&self, _: &[f64]) -> DMatrix<f64> {
            DMatrix::from_fn(self.dim, self.dim, |r, c| match (r, c) {
                (0, 0) => -self.eps,
                _ if r == c => 2.0,
                _ => 0.0,
            })
        }
    }

    fn refine_on(eps: f64, dim: usize, max_iter: u64) -> Minimized {
        let mut follow = vec![0.0; dim];
        follow[0] = 1.0;
        let p = RefineParams {
            max_iter,
            ..RefineParams::default()
        };
        refine_saddle(&Slope { eps, dim }, &vec![0.0; dim], &follow, &p)
    }

    /// `E = cos x_0 + x_1^2 / 2 + x_1^4 / 10 + x_0 x_1 / 4` in 4 coordinates, `x_2` and `x_3`
    /// free (no energy, zero Hessian rows: a rattler's): an index-1 saddle at the origin of
    /// `(x_0, x_1)`, anharmonic, so that a refinement from a little way off takes several
    /// iterations. Within 1e-3 of the saddle its Hessian is `understated` times the true one
    /// (1: the true one), and with `flipped` its `x_1` curvature has the wrong sign there (a
    /// second negative mode).
    struct Anharmonic {
        understated: f64,
        flipped: bool,
    }

    impl Landscape for Anharmonic {
        fn dim(&self) -> usize {
            4
        }
        fn energy(&self, x: &[f64]) -> f64 {
            x[0].cos() + 0.5 * x[1] * x[1] + 0.1 * x[1].powi(4) + 0.25 * x[0] * x[1]
        }
        fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
            grad[0] = -x[0].sin() + 0.25 * x[1];
            grad[1] = x[1] + 0.4 * x[1].powi(3) + 0.25 * x[0];
            grad[2] = 0.0;
            grad[3] = 0.0;
            self.energy(x)
        }
        fn hessian(&self, x: &[f64]) -> DMatrix<f64> {
            let mut h = DMatrix::zeros(4, 4);
            h[(0, 0)] = -x[0].cos();
            h[(1, 1)] = 1.0 + 1.2 * x[1] * x[1];
            h[(0, 1)] = 0.25;
            h[(1, 0)] = 0.25;
            let near = x[0] * x[0] + x[1] * x[1] < 1e-6;
            if near && self.flipped {
                h[(1, 1)] = -h[(1, 1)];
            }
            h * if near { self.understated } else { 1.0 }
        }
    }

    /// The refinement from `(0.005, -0.004, 5, -7)` following `x_0`, without and with
    /// `newton_tail`, each with its count of Newton steps.
    fn without_and_with_tail(l: &Anharmonic) -> [(Minimized, u64); 2] {
        let x0 = [0.005, -0.004, 5.0, -7.0];
        let follow = [1.0, 0.0, 0.0, 0.0];
        [false, true].map(|newton_tail| {
            let p = RefineParams {
                newton_tail,
                ..RefineParams::default()
            };
            refine(l, &x0, &follow, &p, None)
        })
    }

    /// `b` (with the tail, `newton` Newton steps) is P-RFO's refinement `a` to the bit: no Newton
    /// step, the same point, iterations and Hessians.
    fn assert_p_rfos(a: &Minimized, b: &Minimized, newton: u64) {
        assert_eq!(newton, 0);
        assert_eq!(a.x, b.x);
        assert_eq!((a.iterations, a.hessian_evals), (b.iterations, b.hessian_evals));
    }

    /// With `newton_tail` the refinement ends at the saddle P-RFO reaches, to rounding, with
    /// Newton steps for its last iterations (one decomposition in all here) and the free
    /// coordinates untouched; without, every iteration decomposes. (From within the trust
    /// radius: farther away the steps are cut to it and no iteration is quadratic.)
    #[test]
    fn newton_tail_ends_where_p_rfo_does_with_fewer_decompositions() {
        let [(a, none), (b, newton)] = without_and_with_tail(&Anharmonic {
            understated: 1.0,
            flipped: false,
        });
        assert_eq!(none, 0);
        assert!(a.converged && b.converged, "{a:?} {b:?}");
        assert!(a.x[0].abs() < 1e-13 && a.x[1].abs() < 1e-13, "{a:?}");
        for k in 0..2 {
            assert!((a.x[k] - b.x[k]).abs() < 1e-13, "{a:?} {b:?}");
        }
        assert_eq!((b.x[2], b.x[3]), (5.0, -7.0));
        assert!(newton >= 1, "{newton} Newton steps in {b:?}");
        assert_eq!(b.hessian_evals, b.iterations);
        assert_eq!(
            (a.iterations, b.iterations - newton),
            (b.iterations, 1),
            "{a:?} {b:?}"
        );
    }

    /// A Newton step that does not lower `|g|` is not taken: the iteration decomposes the same
    /// Hessian and goes on as P-RFO, so the refinement ends where it ends without the tail, to the
    /// bit, at the cost of the rejected trial point's evaluation. Here the Hessian near the saddle
    /// is 0.3 times the true one, so that every full step there is 3.3 times too long and raises
    /// `|g|`: the first, true, step lands within 1e-3 in the quadratic regime, and the Newton step
    /// tried there is the only one (no later full step lowers `|g|`).
    #[test]
    fn a_newton_step_that_raises_the_force_falls_back_to_p_rfo() {
        let [(a, _), (b, newton)] = without_and_with_tail(&Anharmonic {
            understated: 0.3,
            flipped: false,
        });
        assert!(a.converged, "{a:?}");
        assert_p_rfos(&a, &b, newton);
        assert_eq!(
            b.force_evals,
            a.force_evals + 1,
            "one Newton step tried: {a:?} {b:?}"
        );
    }

    /// Where the Hessian has a second eigenvalue below 0 by the time the tail would take over, its
    /// factorisation's inertia refuses the Newton step before any trial point: the refinement is
    /// P-RFO's to the bit, evaluations included.
    #[test]
    fn a_second_negative_mode_refuses_the_newton_step() {
        let [(a, _), (b, newton)] = without_and_with_tail(&Anharmonic {
            understated: 1.0,
            flipped: true,
        });
        assert_p_rfos(&a, &b, newton);
        assert_eq!(a.force_evals, b.force_evals);
    }

    /// `newton_step` against nalgebra's LU on Hessian-like matrices with free coordinates (zero
    /// rows and columns) and one negative eigenvalue, below and from [`LARGE`]; it refuses a
    /// second negative eigenvalue and a count of zero modes that is not the zero rows'.
    #[test]
    fn newton_steps_solve_on_the_coordinates_that_are_not_free() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for n in [6, 38, LARGE + 13] {
            // Q diag(-1, 1, 2, ...) Q^T on all but the last two coordinates, which are free.
            let m = n - 2;
            let q = DMatrix::from_fn(m, m, |_, _| rng.gen_range(-1.0..1.0)).qr().q();
            let d = DMatrix::from_diagonal(&nalgebra::DVector::from_fn(m, |i, _| {
                if i == 0 {
                    -1.0
                } else {
                    i as f64
                }
            }));
            let inner = &q * d * q.transpose();
            let mut h = DMatrix::zeros(n, n);
            h.view_mut((0, 0), (m, m)).copy_from(&inner);
            let g: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let step = newton_step(&h, &g, 2).expect("one negative eigenvalue");
            let rhs = nalgebra::DVector::from_fn(m, |r, _| -g[r]);
            let lu = inner.clone().lu().solve(&rhs).expect("regular");
            for r in 0..m {
                assert!(
                    (step[r] - lu[r]).abs() < 1e-10 * (1.0 + lu[r].abs()),
                    "n {n}, {r}"
                );
            }
            assert_eq!((step[n - 2], step[n - 1]), (0.0, 0.0));
            assert!(newton_step(&h, &g, 0).is_none(), "n {n}: zero modes miscounted");
            let mut two = h.clone();
            let flip =
                &q * DMatrix::from_diagonal(&nalgebra::DVector::from_fn(m, |i, _| {
                    if i < 2 {
                        -1.0
                    } else {
                        i as f64
                    }
                })) * q.transpose();
            two.view_mut((0, 0), (m, m)).copy_from(&flip);
            assert!(
                newton_step(&two, &g, 2).is_none(),
                "n {n}: two negative eigenvalues"
            );
        }
    }

    #[test]
    fn stalled_iterations_are_relative_changes_below_stall_change_in_a_row() {
        // Relative: the same change is a stall at force 1 and not at force 1e-6 ...
        assert_eq!(stalled_after(0, 1.0, 1.0 - 0.5 * STALL_CHANGE), 1);
        assert_eq!(stalled_after(0, 1e-6, 1e-6 * (1.0 - 2.0 * STALL_CHANGE)), 0);
        assert_eq!(stalled_after(2, 1e-6, 1e-6 * (1.0 + 0.5 * STALL_CHANGE)), 3);
        // ... and an iteration that moves the force ends the run.
        assert_eq!(stalled_after(2, 1.0, 0.9), 0);
        assert_eq!(stalled_after(2, 1.0, 1.1), 0);
    }

    #[test]
    fn from_large_on_a_refinement_that_stalls_ends_after_stall_iterations() {
        let stalled = refine_on(1e-6, LARGE, 100);
        assert!(!stalled.converged);
        assert_eq!(stalled.iterations, STALL_ITERATIONS, "{stalled:?}");
        assert_eq!(stalled.hessian_evals, STALL_ITERATIONS);
        // Below LARGE it goes on to its last iteration.
        for dim in [2, LARGE - 1] {
            let small = refine_on(1e-6, dim, 100);
            assert!(!small.converged && small.iterations == 100, "{dim}: {small:?}");
        }
        // Where each step changes the force by more than STALL_CHANGE the refinement goes on, and
        // reaches the saddle (at x_0 = 1 / eps = 2.5, 250 steps of 0.01).
        let moving = refine_on(0.4, LARGE, 1000);
        // (Newton's last step is exact on this quadratic.)
        assert!(
            moving.converged && (moving.x[0] - 2.5).abs() < 1e-12,
            "{:?}",
            moving.x[0]
        );
    }
}
