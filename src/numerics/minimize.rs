//! Minimisers: the paper's explicit gradient descent, FIRE 2.0, and a Newton polish with the
//! analytic Hessian.

use super::linalg::{dot, spectrum};
use crate::model::{max_abs, Landscape, PairList};

/// A minimisation's result and its cost.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Minimized {
    pub x: Vec<f64>,
    pub energy: f64,
    /// Largest force component `max |dE/dx_a|` at `x`.
    pub max_force: f64,
    pub iterations: u64,
    /// Gradient evaluations (a Hessian counts as one more, see `hessian_evals`).
    pub force_evals: u64,
    pub hessian_evals: u64,
    pub converged: bool,
}

impl Minimized {
    /// Concatenate the cost of an earlier stage.
    pub fn after(mut self, earlier: &Minimized) -> Self {
        self.iterations += earlier.iterations;
        self.force_evals += earlier.force_evals;
        self.hessian_evals += earlier.hessian_evals;
        self
    }
}

/// Explicit Euler gradient descent, paper eqn 6: `x <- x - dt grad E(x)` until every force
/// component is below `ftol`, or `max_iter` steps. Stops early (not converged) if the energy or
/// the state stops being finite.
pub fn gradient_descent<L: Landscape + ?Sized>(
    l: &L,
    x0: &[f64],
    dt: f64,
    ftol: f64,
    max_iter: u64,
) -> Minimized {
    let mut x = x0.to_vec();
    let mut g = vec![0.0; x.len()];
    let mut iterations = 0;
    let mut list = PairList::new();
    loop {
        let energy = l.energy_gradient_listed(&x, &mut g, &mut list);
        let max_force = max_abs(&g);
        let converged = max_force < ftol && energy.is_finite() && x.iter().all(|v| v.is_finite());
        if converged || iterations >= max_iter || !energy.is_finite() || !max_force.is_finite() {
            return Minimized {
                x,
                energy,
                max_force,
                iterations,
                force_evals: iterations + 1,
                hessian_evals: 0,
                converged,
            };
        }
        for (xa, ga) in x.iter_mut().zip(&g) {
            *xa -= dt * ga;
        }
        iterations += 1;
    }
}

/// Parameters of FIRE 2.0 (Guénault et al., Comput. Mater. Sci. 175, 109584, 2020), with unit
/// masses and the semi-implicit Euler integrator. The largest step is 0.5: the integrator is
/// stable for `dt < 2 / sqrt(lambda_max)`, and stiff packings reach `lambda_max` near 10 (a step of
/// 1.0 diverged to NaN on descents of the paper's job).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FireParams {
    pub dt: f64,
    pub dt_max: f64,
    pub dt_min: f64,
    pub n_delay: u32,
    pub f_inc: f64,
    pub f_dec: f64,
    pub alpha0: f64,
    pub f_alpha: f64,
}

impl Default for FireParams {
    fn default() -> Self {
        Self {
            dt: 0.1,
            dt_max: 0.5,
            dt_min: 0.002,
            n_delay: 20,
            f_inc: 1.1,
            f_dec: 0.5,
            alpha0: 0.25,
            f_alpha: 0.99,
        }
    }
}

/// FIRE 2.0 until every force component is below `ftol`. Note that FIRE's inertia can carry a
/// state into another basin than the gradient flow's (model.md section 8): use it where the basin
/// does not matter, or check it.
pub fn fire<L: Landscape + ?Sized>(l: &L, x0: &[f64], p: FireParams, ftol: f64, max_iter: u64) -> Minimized {
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut v = vec![0.0; n];
    let mut g = vec![0.0; n];
    let (mut dt, mut alpha) = (p.dt, p.alpha0);
    let mut n_pos = 0u32;
    let mut iterations = 0;
    let mut list = PairList::new();
    loop {
        let energy = l.energy_gradient_listed(&x, &mut g, &mut list);
        let max_force = max_abs(&g);
        let converged = max_force < ftol && energy.is_finite() && x.iter().all(|v| v.is_finite());
        if converged || iterations >= max_iter || !energy.is_finite() || !max_force.is_finite() {
            return Minimized {
                x,
                energy,
                max_force,
                iterations,
                force_evals: iterations + 1,
                hessian_evals: 0,
                converged,
            };
        }
        iterations += 1;
        // Power P = F . v with F = -g.
        let power = -dot(&g, &v);
        if power > 0.0 {
            n_pos += 1;
            if n_pos > p.n_delay {
                dt = (dt * p.f_inc).min(p.dt_max);
                alpha *= p.f_alpha;
            }
        } else {
            n_pos = 0;
            if iterations > p.n_delay as u64 {
                dt = (dt * p.f_dec).max(p.dt_min);
            }
            alpha = p.alpha0;
            for (xa, va) in x.iter_mut().zip(&v) {
                *xa -= 0.5 * dt * va;
            }
            v.iter_mut().for_each(|va| *va = 0.0);
        }
        for (va, ga) in v.iter_mut().zip(&g) {
            *va -= dt * ga;
        }
        let vnorm = dot(&v, &v).sqrt();
        let fnorm = dot(&g, &g).sqrt();
        if fnorm > 0.0 {
            for (va, ga) in v.iter_mut().zip(&g) {
                *va = (1.0 - alpha) * *va - alpha * vnorm * ga / fnorm;
            }
        }
        for (xa, va) in x.iter_mut().zip(&v) {
            *xa += dt * va;
        }
    }
}

/// What the Newton iteration should converge to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NewtonTarget {
    /// A minimum: steps use `|lambda|` (saddle-free Newton), so every step goes downhill.
    Minimum,
    /// The nearest stationary point of any index: the plain Newton step.
    Stationary,
}

/// Largest coordinate change of one Newton step.
const NEWTON_MAX_STEP: f64 = 0.01;
/// Between these max forces, a Newton step (not cut to `NEWTON_MAX_STEP`) that no halving makes
/// lower `|g|` is taken in full (see [`newton`]); below the lower one the force is at the
/// rounding level of the gradient and a stall is the end.
const NONMONOTONE_FORCE: std::ops::Range<f64> = 1e-13..1e-8;
/// Such full steps in a row, at most.
const NONMONOTONE_STEPS: u32 = 3;

/// After a full Newton-type step that lowers `|g|` ([`newton`], and P-RFO's
/// [`super::saddle::refine_saddle`]), the point a quarter of the step further on is tried too,
/// and kept if its `|g|` is lower still. A contact that closes at the stationary point (a
/// rattler's last contact, a pair that just touches at a saddle) pushes with
/// `kappa delta^(5/4)`, on which Newton's step from overlap `delta` lands at `delta / 5`: the
/// iteration converges linearly, the force falling by `5^(-5/4) = 0.134` per Hessian, which is
/// the ratio P-RFO traces show. Five quarters of the step land on `delta = 0` for that contact
/// alone under a plain Newton step; coupled to other contacts, or under P-RFO's shifts, nearly.
/// The try costs a force evaluation (0.3 us for 19 disks) against a Hessian and its
/// eigendecomposition (about 100 us).
const CLOSING_CONTACT_STRETCH: f64 = 0.25;

/// A point with its gradient, energy and max force: the current point and the trial points of
/// the Newton-type iterations ([`newton`], [`super::saddle::refine_saddle`]), so that accepting a
/// trial is one swap.
#[derive(Clone)]
pub(crate) struct Evaluated {
    pub x: Vec<f64>,
    pub g: Vec<f64>,
    pub energy: f64,
    pub max_force: f64,
}

impl Evaluated {
    /// `x`, evaluated.
    pub fn at<L: Landscape + ?Sized>(l: &L, x: Vec<f64>) -> Self {
        let mut p = Self::scratch(x.len());
        p.x = x;
        p.evaluate(l);
        p
    }

    /// Scratch for `n` coordinates, not evaluated.
    pub fn scratch(n: usize) -> Self {
        Self {
            x: vec![0.0; n],
            g: vec![0.0; n],
            energy: f64::NAN,
            max_force: f64::NAN,
        }
    }

    /// Moves to `from + t step` (the buffers reused) and evaluates there.
    pub fn step_from<L: Landscape + ?Sized>(&mut self, l: &L, from: &[f64], step: &[f64], t: f64) {
        for ((a, xa), sa) in self.x.iter_mut().zip(from).zip(step) {
            *a = xa + sa * t;
        }
        self.evaluate(l);
    }

    fn evaluate<L: Landscape + ?Sized>(&mut self, l: &L) {
        self.energy = l.energy_gradient(&self.x, &mut self.g);
        self.max_force = max_abs(&self.g);
    }

    /// Energy and max force finite.
    pub fn finite(&self) -> bool {
        self.energy.is_finite() && self.max_force.is_finite()
    }

    /// `|g|^2`.
    pub fn g2(&self) -> f64 {
        dot(&self.g, &self.g)
    }

    pub fn into_minimized(
        self,
        iterations: u64,
        force_evals: u64,
        hessian_evals: u64,
        ftol: f64,
    ) -> Minimized {
        Minimized {
            converged: self.max_force < ftol && self.energy.is_finite(),
            x: self.x,
            energy: self.energy,
            max_force: self.max_force,
            iterations,
            force_evals,
            hessian_evals,
        }
    }
}

/// The try of [`CLOSING_CONTACT_STRETCH`] after the full step `step` that led to `cur`, made
/// only while its max force is at least `ftol` (a converged point stays) and the stretched step,
/// `1.25` times `max |step|`, stays within `limit`; `trial` is scratch. True if the stretched
/// point was kept (finite, lower `|g|`); `force_evals` counts the evaluation.
pub(crate) fn try_closing_contact<L: Landscape + ?Sized>(
    l: &L,
    step: &[f64],
    limit: f64,
    ftol: f64,
    cur: &mut Evaluated,
    trial: &mut Evaluated,
    force_evals: &mut u64,
) -> bool {
    if cur.max_force < ftol || (1.0 + CLOSING_CONTACT_STRETCH) * max_abs(step) > limit {
        return false;
    }
    trial.step_from(l, &cur.x, step, CLOSING_CONTACT_STRETCH);
    *force_evals += 1;
    if !(trial.finite() && trial.g2() < cur.g2()) {
        return false;
    }
    std::mem::swap(cur, trial);
    true
}

/// Newton iteration with the analytic Hessian: `dx = -sum_k (v_k . g) / lambda_k v_k` over the
/// modes with `|lambda_k| > 1e-12 max |lambda|` (the pseudo-inverse; free rattlers have exact
/// zero modes). A step is cut to at most 0.01 per coordinate and halved until it lowers
/// `|g|`; at max forces from 1e-13 to 1e-8, up to 3 uncut full steps in a row may raise it (a
/// wall contact that opens and closes makes the iteration alternate), and a full step that
/// lowers it is followed by a try a quarter step further ([`try_closing_contact`]). Stops when
/// the max force is below `ftol`, at `max_iter`, or when `|g|` stops decreasing; returns the
/// point of lowest max force seen (steps are accepted on `|g|`, the 2-norm, so that can be an
/// earlier point).
pub fn newton<L: Landscape + ?Sized>(
    l: &L,
    x0: &[f64],
    target: NewtonTarget,
    ftol: f64,
    max_iter: u64,
) -> Minimized {
    let n = x0.len();
    let mut cur = Evaluated::at(l, x0.to_vec());
    let (mut iterations, mut force_evals, mut hessian_evals) = (0, 1, 0);
    let mut trial = Evaluated::scratch(n);
    // The first (full, uncut by halving) trial of an iteration.
    let mut full = Evaluated::scratch(n);
    // The point of lowest max force seen: (x, energy, max force).
    let mut best = (cur.x.clone(), cur.energy, cur.max_force);
    // Full steps taken in a row that did not lower |g|.
    let mut uphill = 0;
    while cur.max_force >= ftol && iterations < max_iter && cur.max_force.is_finite() {
        iterations += 1;
        let s = spectrum(l.hessian(&cur.x));
        hessian_evals += 1;
        let scale = s.values.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let cut = 1e-12 * scale;
        let mut step = vec![0.0; n];
        for (k, &lambda) in s.values.iter().enumerate() {
            if lambda.abs() <= cut {
                continue;
            }
            let col = s.vectors.column(k);
            let gk: f64 = col.iter().zip(&cur.g).map(|(a, b)| a * b).sum();
            let denom = match target {
                NewtonTarget::Minimum => lambda.abs(),
                NewtonTarget::Stationary => lambda,
            };
            for (sa, va) in step.iter_mut().zip(col.iter()) {
                *sa -= gk / denom * va;
            }
        }
        let biggest = max_abs(&step);
        let capped = biggest > NEWTON_MAX_STEP;
        if capped {
            step.iter_mut().for_each(|a| *a *= NEWTON_MAX_STEP / biggest);
        }
        let mut improved = false;
        let gnorm = cur.g2();
        for halving in 0..8 {
            trial.step_from(l, &cur.x, &step, 1.0);
            force_evals += 1;
            if halving == 0 {
                full.clone_from(&trial);
            }
            if trial.finite() && trial.g2() < gnorm {
                std::mem::swap(&mut cur, &mut trial);
                improved = true;
                if halving == 0 && !capped {
                    if cur.max_force < best.2 {
                        best = (cur.x.clone(), cur.energy, cur.max_force);
                    }
                    let limit = NEWTON_MAX_STEP;
                    try_closing_contact(l, &step, limit, ftol, &mut cur, &mut trial, &mut force_evals);
                }
                break;
            }
            step.iter_mut().for_each(|a| *a *= 0.5);
        }
        if improved {
            uphill = 0;
        } else if NONMONOTONE_FORCE.contains(&cur.max_force) && !capped && uphill < NONMONOTONE_STEPS {
            // A disk just touching a wall (the wall's Hessian entry jumps between kappa and 0
            // as the contact opens and closes) makes the iteration alternate between a point
            // where that force is zero and one where the others are; every other step raises
            // |g|, the pair of steps lowers it by orders of magnitude. Take the full step and
            // keep the best point seen.
            uphill += 1;
            if !full.finite() {
                break;
            }
            std::mem::swap(&mut cur, &mut full);
        } else {
            break;
        }
        if cur.max_force < best.2 {
            best = (cur.x.clone(), cur.energy, cur.max_force);
        }
    }
    if best.2 < cur.max_force {
        (cur.x, cur.energy, cur.max_force) = best;
    }
    cur.into_minimized(iterations, force_evals, hessian_evals, ftol)
}
