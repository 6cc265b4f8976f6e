//! Minimisers: the paper's explicit gradient descent, FIRE 2.0, and a Newton polish with the
//! analytic Hessian.

use super::linalg::{dot, spectrum};
use crate::model::{max_abs, Landscape};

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
    loop {
        let energy = l.energy_gradient(&x, &mut g);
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
    loop {
        let energy = l.energy_gradient(&x, &mut g);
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

/// The try of [`CLOSING_CONTACT_STRETCH`] after the full step `step` that led to `x` (gradient
/// `g`, energy `energy`, max force `max_force`), made only while that max force is at least
/// `ftol` (a converged point stays) and the stretched step, `1.25` times `max |step|`, stays
/// within `limit`. `trial` and `g_trial` are scratch. True if the stretched point was kept
/// (lower `|g|`, finite); `force_evals` counts the evaluation.
#[allow(clippy::too_many_arguments)]
pub(crate) fn try_closing_contact<L: Landscape + ?Sized>(
    l: &L,
    step: &[f64],
    limit: f64,
    ftol: f64,
    x: &mut Vec<f64>,
    g: &mut Vec<f64>,
    energy: &mut f64,
    max_force: &mut f64,
    trial: &mut Vec<f64>,
    g_trial: &mut Vec<f64>,
    force_evals: &mut u64,
) -> bool {
    if *max_force < ftol || (1.0 + CLOSING_CONTACT_STRETCH) * max_abs(step) > limit {
        return false;
    }
    for ((t, xa), sa) in trial.iter_mut().zip(x.iter()).zip(step) {
        *t = xa + CLOSING_CONTACT_STRETCH * sa;
    }
    let e = l.energy_gradient(trial, g_trial);
    *force_evals += 1;
    let m = max_abs(g_trial);
    if !(e.is_finite() && m.is_finite() && dot(g_trial, g_trial) < dot(g, g)) {
        return false;
    }
    std::mem::swap(x, trial);
    std::mem::swap(g, g_trial);
    *energy = e;
    *max_force = m;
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
    let mut x = x0.to_vec();
    let mut g = vec![0.0; n];
    let mut energy = l.energy_gradient(&x, &mut g);
    let mut max_force = max_abs(&g);
    let (mut iterations, mut force_evals, mut hessian_evals) = (0, 1, 0);
    let mut trial = vec![0.0; n];
    let mut g_trial = vec![0.0; n];
    // The first (full, uncut by halving) trial of an iteration: point, gradient, energy.
    let (mut x_full, mut g_full, mut e_full) = (vec![0.0; n], vec![0.0; n], f64::NAN);
    // The point of lowest max force seen: (x, energy, max force).
    let mut best = (x.clone(), energy, max_force);
    // Full steps taken in a row that did not lower |g|.
    let mut uphill = 0;
    while max_force >= ftol && iterations < max_iter && max_force.is_finite() {
        iterations += 1;
        let s = spectrum(l.hessian(&x));
        hessian_evals += 1;
        let scale = s.values.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let cut = 1e-12 * scale;
        let mut step = vec![0.0; n];
        for (k, &lambda) in s.values.iter().enumerate() {
            if lambda.abs() <= cut {
                continue;
            }
            let col = s.vectors.column(k);
            let gk: f64 = col.iter().zip(&g).map(|(a, b)| a * b).sum();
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
        let gnorm = dot(&g, &g);
        for halving in 0..8 {
            for ((t, xa), sa) in trial.iter_mut().zip(&x).zip(&step) {
                *t = xa + sa;
            }
            let e = l.energy_gradient(&trial, &mut g_trial);
            force_evals += 1;
            if halving == 0 {
                x_full.copy_from_slice(&trial);
                g_full.copy_from_slice(&g_trial);
                e_full = e;
            }
            let m = max_abs(&g_trial);
            if e.is_finite() && m.is_finite() && dot(&g_trial, &g_trial) < gnorm {
                std::mem::swap(&mut x, &mut trial);
                std::mem::swap(&mut g, &mut g_trial);
                energy = e;
                max_force = m;
                improved = true;
                if halving == 0 && !capped {
                    if max_force < best.2 {
                        best = (x.clone(), energy, max_force);
                    }
                    try_closing_contact(
                        l,
                        &step,
                        NEWTON_MAX_STEP,
                        ftol,
                        &mut x,
                        &mut g,
                        &mut energy,
                        &mut max_force,
                        &mut trial,
                        &mut g_trial,
                        &mut force_evals,
                    );
                }
                break;
            }
            step.iter_mut().for_each(|a| *a *= 0.5);
        }
        if improved {
            uphill = 0;
        } else if NONMONOTONE_FORCE.contains(&max_force) && !capped && uphill < NONMONOTONE_STEPS {
            // A disk just touching a wall (the wall's Hessian entry jumps between kappa and 0
            // as the contact opens and closes) makes the iteration alternate between a point
            // where that force is zero and one where the others are; every other step raises
            // |g|, the pair of steps lowers it by orders of magnitude. Take the full step and
            // keep the best point seen.
            uphill += 1;
            let m = max_abs(&g_full);
            if !(e_full.is_finite() && m.is_finite()) {
                break;
            }
            std::mem::swap(&mut x, &mut x_full);
            std::mem::swap(&mut g, &mut g_full);
            energy = e_full;
            max_force = m;
        } else {
            break;
        }
        if max_force < best.2 {
            best = (x.clone(), energy, max_force);
        }
    }
    let (x, energy, max_force) = if best.2 < max_force {
        best
    } else {
        (x, energy, max_force)
    };
    Minimized {
        x,
        energy,
        max_force,
        iterations,
        force_evals,
        hessian_evals,
        converged: max_force < ftol && energy.is_finite(),
    }
}
