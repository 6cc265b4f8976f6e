//! The gradient flow `dx/dt = -grad E(x)` integrated accurately: the reference that tells which
//! minimum a state belongs to, against which the cheaper descents are checked.

use super::minimize::Minimized;
use crate::model::{max_abs, Landscape, PairList};
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// Dormand-Prince 5(4) tableau (nodes 0, 1/5, 3/10, 4/5, 8/9, 1, 1; the flow is autonomous).
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// Fifth-order weights (the last row of A) and the difference to the fourth-order ones.
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// Whether a flow stops before its next step: converged, out of its budget of gradients, or no
/// longer finite.
fn must_stop(max_force: f64, energy: f64, ftol: f64, evals: u64, max_evals: u64) -> bool {
    max_force < ftol || evals >= max_evals || !energy.is_finite() || !max_force.is_finite()
}

/// A flow's result where it stopped: `slope` is the gradient there (or the velocity, its
/// negative), and `(steps, evals, hessians)` what it cost.
fn stopped(
    x: Vec<f64>,
    energy: f64,
    slope: &[f64],
    ftol: f64,
    (steps, evals, hessians): (u64, u64, u64),
) -> Minimized {
    let max_force = max_abs(slope);
    Minimized {
        x,
        energy,
        max_force,
        iterations: steps,
        force_evals: evals,
        hessian_evals: hessians,
        converged: max_force < ftol,
    }
}

/// One component's error relative to its tolerance, `|e| / (atol + rtol max(|x|, |y|))`;
/// infinite where not finite (a stage far beyond stability), which rejects the step.
fn scaled_error(e: f64, x: f64, y: f64, atol: f64, rtol: f64) -> f64 {
    let v = (e / (atol + rtol * x.abs().max(y.abs()))).abs();
    if v.is_finite() {
        v
    } else {
        f64::INFINITY
    }
}

/// The standard step-size controller for an error estimate of order `1 / exponent`:
/// `0.9 err^(-exponent)`, within [0.2, 5].
fn step_factor(err: f64, exponent: f64) -> f64 {
    let factor = if err.is_infinite() {
        0.2
    } else if err > 0.0 {
        0.9 * err.powf(-exponent)
    } else {
        5.0
    };
    factor.clamp(0.2, 5.0)
}

/// Gradient evaluations per step, accepted or rejected (the six stages after the first; the
/// first is the last one of the step before).
pub const EVALS_PER_STEP: u64 = 6;

/// Integrate the gradient flow from `x0` with Dormand-Prince 5(4) and error control
/// `max_a |err_a| / (atol + rtol |x_a|) <= 1` until the max force is below `ftol` (or
/// `max_evals` gradient evaluations). The flow, not a minimiser: the step is limited by accuracy
/// and stability, never by a line search or inertia, so the end point is in the basin of `x0`.
/// Near a minimum the step sits at the stability limit and the stiff modes keep an amplitude of
/// about the tolerance, so `ftol` must be above `lambda_max * atol`; polish with Newton after.
pub fn gradient_flow<L: Landscape + ?Sized>(
    l: &L,
    x0: &[f64],
    atol: f64,
    rtol: f64,
    ftol: f64,
    max_evals: u64,
) -> Minimized {
    gradient_flow_observed(l, x0, atol, rtol, ftol, max_evals, &mut |_| true)
}

/// [`gradient_flow`] calling `observe(x)` after every accepted step; it stops (not converged) when
/// `observe` returns false.
pub fn gradient_flow_observed<L: Landscape + ?Sized>(
    l: &L,
    x0: &[f64],
    atol: f64,
    rtol: f64,
    ftol: f64,
    max_evals: u64,
    observe: &mut dyn FnMut(&[f64]) -> bool,
) -> Minimized {
    let n = x0.len();
    let mut x = x0.to_vec();
    // The stages and steps stay close together: one pair list serves them.
    let mut list = PairList::new();
    let mut k = vec![vec![0.0; n]; 7];
    let mut g = vec![0.0; n];
    let mut energy = l.energy_gradient_listed(&x, &mut g, &mut list);
    // k holds the velocity -grad E.
    k[0].iter_mut().zip(&g).for_each(|(a, b)| *a = -b);
    let mut evals = 1u64;
    let mut h = 1e-3;
    let mut steps = 0u64;
    let mut stage = vec![0.0; n];
    let mut next = vec![0.0; n];
    let mut estimate = vec![0.0; n];
    // The energy at the last stage, which is the next state (FSAL).
    let mut stage_energy = energy;
    loop {
        if must_stop(max_abs(&k[0]), energy, ftol, evals, max_evals) {
            return stopped(x, energy, &k[0], ftol, (steps, evals, 0));
        }
        for s in 1..7 {
            // `x + sum_r (h A[s][r]) k[r]`, each coordinate summed in the order of `r`, one pass
            // over the coordinates per term.
            stage.copy_from_slice(&x);
            for (r, kr) in k.iter().enumerate().take(s) {
                let c = h * A[s][r];
                stage.iter_mut().zip(kr).for_each(|(v, ka)| *v += c * ka);
            }
            stage_energy = l.energy_gradient_listed(&stage, &mut g, &mut list);
            evals += 1;
            k[s].iter_mut().zip(&g).for_each(|(a, b)| *a = -b);
        }
        // The last stage is the fifth-order solution (FSAL): `stage` holds x + h sum A[6] k.
        // The error `h sum_s E[s] k[s]`, each coordinate summed in the order of `s` from the
        // start of a float `sum` (the same bits as summing per coordinate), one pass per term.
        estimate.fill(std::iter::empty::<f64>().sum());
        for (es, ks) in E.iter().zip(&k) {
            estimate.iter_mut().zip(ks).for_each(|(e, ka)| *e += es * ka);
        }
        let mut err = 0.0_f64;
        for a in 0..n {
            err = err.max(scaled_error(estimate[a] * h, x[a], stage[a], atol, rtol));
        }
        tracing::trace!(h, err, "dopri step");
        if err <= 1.0 {
            next.copy_from_slice(&stage);
            std::mem::swap(&mut x, &mut next);
            energy = stage_energy;
            // k[6] is the velocity at the new state; the old k[0] is overwritten next step.
            k.swap(0, 6);
            steps += 1;
            if !observe(&x) {
                return stopped(x, energy, &k[0], ftol, (steps, evals, 0));
            }
        }
        // The error estimate is O(h^5).
        h *= step_factor(err, 0.2);
    }
}

/// `gamma = 1 + 1/sqrt(2)` of the ROS2 Rosenbrock method (Verwer et al. 1999), which makes it
/// L-stable: its stability function `(1 + (1 - 2 gamma) z) / (1 - gamma z)^2` vanishes at
/// `z -> -inf`.
const ROS2_GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// Accepted steps one factorisation of ROS2's matrix may serve.
const ROS2_REUSE: u32 = 8;

/// Gradient evaluations per accepted ROS2 step (a rejected one costs one).
pub const ROS2_EVALS_PER_STEP: u64 = 2;

/// The gradient flow integrated by ROS2, a linearly implicit (Rosenbrock) method: with
/// `M = I + gamma h H`,
///
/// `M k1 = -grad E(x_n)`, `M k2 = -grad E(x_n + h k1) - 2 k1`,
/// `x_{n+1} = x_n + (3/2) h k1 + (1/2) h k2`,
///
/// second order, with the error of the embedded linearly implicit Euler step `h (k1 + k2) / 2`
/// held to `max_a |err_a| / (atol + rtol |x_a|) <= 1`. Being L-stable, its step is limited by
/// how the slow modes curve, not by the stiffest one as an explicit method's is, which matters
/// where the flow creeps along a soft valley towards a marginally jammed minimum (condition
/// numbers of 1e4 and more). The order does not depend on `H` being the exact Hessian (the
/// terms in `H` cancel at order `h^2`: a W-method), so a factorisation of `M` serves up to
/// `ROS2_REUSE` (8) steps while the step the controller asks for is within a factor 2 above the
/// one it was made for; a rejected step factorises again at the current state. A step costs two
/// gradients (a rejected one, one); a factorisation at a state not factorised before, one
/// Hessian; `h` is halved until `M` is positive definite (`h < 1 / (gamma |lambda_min|)` near a
/// saddle), and after 60 halvings (a Hessian that is not finite) the integration stops, not
/// converged. A step whose new state has a non-finite energy or gradient is rejected. Stops as
/// [`gradient_flow_observed`] does, `max_evals` counting gradients.
pub fn stiff_flow_observed<L: Landscape + ?Sized>(
    l: &L,
    x0: &[f64],
    atol: f64,
    rtol: f64,
    ftol: f64,
    max_evals: u64,
    observe: &mut dyn FnMut(&[f64]) -> bool,
) -> Minimized {
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut list = PairList::new();
    let mut g = vec![0.0; n];
    let mut energy = l.energy_gradient_listed(&x, &mut g, &mut list);
    let (mut evals, mut hessians, mut steps) = (1u64, 0u64, 0u64);
    let mut h = 1e-3;
    let mut mid = vec![0.0; n];
    let mut g1 = vec![0.0; n];
    let mut next = vec![0.0; n];
    // The factorisation of `M` in use, the step it was made for, and the steps it has served;
    // the Hessian at the current state once computed.
    let mut factored: Option<(Cholesky<f64, Dyn>, f64, u32)> = None;
    let (mut k1, mut k2) = (DVector::zeros(n), DVector::zeros(n));
    let mut hess_here: Option<DMatrix<f64>> = None;
    loop {
        if must_stop(max_abs(&g), energy, ftol, evals, max_evals) {
            return stopped(x, energy, &g, ftol, (steps, evals, hessians));
        }
        match &factored {
            // ROS2 keeps its order with any matrix in place of the Jacobian (it is a W-method),
            // so an older factorisation serves while the step it was made for is within a
            // factor 2 below the one the controller asks for.
            Some((_, made_for, served)) if *served < ROS2_REUSE && h >= *made_for && h <= 2.0 * made_for => {
                h = *made_for
            }
            _ => {
                let hess = hess_here.get_or_insert_with(|| {
                    hessians += 1;
                    l.hessian(&x)
                });
                // Halving h makes `M` definite unless the Hessian is not finite.
                let mut halvings = 0;
                factored = loop {
                    let mut m = hess.scale(ROS2_GAMMA * h);
                    for a in 0..n {
                        m[(a, a)] += 1.0;
                    }
                    if let Some(c) = m.cholesky() {
                        break Some((c, h, 0));
                    }
                    h *= 0.5;
                    halvings += 1;
                    if halvings > 60 {
                        tracing::debug!(
                            "ROS2: no step size makes I + gamma h H definite (a Hessian not finite?)"
                        );
                        return stopped(x, energy, &g, ftol, (steps, evals, hessians));
                    }
                };
            }
        }
        let (chol, _, served) = factored.as_mut().expect("factorised above");
        k1.iter_mut().zip(&g).for_each(|(k, g)| *k = -g);
        chol.solve_mut(&mut k1);
        for a in 0..n {
            mid[a] = x[a] + h * k1[a];
        }
        l.energy_gradient_listed(&mid, &mut g1, &mut list);
        evals += 1;
        for a in 0..n {
            k2[a] = -g1[a] - 2.0 * k1[a];
        }
        chol.solve_mut(&mut k2);
        let mut err = 0.0_f64;
        for a in 0..n {
            next[a] = x[a] + h * (1.5 * k1[a] + 0.5 * k2[a]);
            err = err.max(scaled_error(0.5 * h * (k1[a] + k2[a]), x[a], next[a], atol, rtol));
        }
        tracing::trace!(h, err, "ros2 step");
        // The error estimate is O(h^2). A step to a state whose energy or gradient is not
        // finite is rejected as one far beyond stability is.
        let mut accepted = err <= 1.0;
        let mut next_energy = energy;
        if accepted {
            next_energy = l.energy_gradient_listed(&next, &mut g1, &mut list);
            evals += 1;
            accepted = next_energy.is_finite() && max_abs(&g1).is_finite();
        }
        h *= step_factor(if accepted || err > 1.0 { err } else { f64::INFINITY }, 0.5);
        if accepted {
            *served += 1;
            std::mem::swap(&mut x, &mut next);
            std::mem::swap(&mut g, &mut g1);
            energy = next_energy;
            hess_here = None;
            steps += 1;
            if !observe(&x) {
                return stopped(x, energy, &g, ftol, (steps, evals, hessians));
            }
        } else {
            // Rejected: the next try factorises the Hessian at this state.
            factored = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::MullerBrown;
    use crate::numerics::minimize::gradient_descent;

    #[test]
    fn both_flows_from_both_sides_of_a_muller_brown_saddle() {
        // Saddle 1 (between minima A and C) and its unstable direction, roughly.
        let saddle = [-0.822_001_558_732_732, 0.624_312_802_814_871];
        let eig = nalgebra::SymmetricEigen::new(MullerBrown.hessian(&saddle));
        let k = if eig.eigenvalues[0] < eig.eigenvalues[1] {
            0
        } else {
            1
        };
        let v = [eig.eigenvectors[(0, k)], eig.eigenvectors[(1, k)]];
        let dopri = |x0: &[f64]| gradient_flow(&MullerBrown, x0, 1e-10, 1e-8, 1e-4, 1_000_000);
        let ros2 =
            |x0: &[f64]| stiff_flow_observed(&MullerBrown, x0, 1e-8, 1e-8, 1e-4, 1_000_000, &mut |_| true);
        type Flow<'a> = &'a dyn Fn(&[f64]) -> Minimized;
        let flows: [(&str, Flow); 2] = [("Dormand-Prince", &dopri), ("ROS2", &ros2)];
        for (name, flow) in flows {
            let mut ends = Vec::new();
            for sign in [-1.0, 1.0] {
                let x0 = [saddle[0] + sign * 0.01 * v[0], saddle[1] + sign * 0.01 * v[1]];
                let flow = flow(&x0);
                let euler = gradient_descent(&MullerBrown, &x0, 1e-5, 1e-4, 10_000_000);
                assert!(flow.converged && euler.converged, "{name}: {flow:?} {euler:?}");
                let d = ((flow.x[0] - euler.x[0]).powi(2) + (flow.x[1] - euler.x[1]).powi(2)).sqrt();
                assert!(d < 1e-5, "{name} and tiny-step Euler end {d} apart");
                ends.push(flow.x);
            }
            // The two sides end in different minima (A and C).
            assert!((ends[0][0] - ends[1][0]).abs() > 0.1, "{name}: {ends:?}");
        }
    }

    /// `E = sum_a lambda_a (x_a - 1/2)^2 / 2` with `lambda` from 1e-4 to 1: a condition number
    /// of 1e4, as near a marginally jammed minimum, centred like a disk in the unit box. The
    /// exact flow is `x_a(t) - 1/2 = (x_a(0) - 1/2) exp(-lambda_a t)`.
    struct StiffQuadratic(Vec<f64>);

    impl Landscape for StiffQuadratic {
        fn dim(&self) -> usize {
            self.0.len()
        }
        fn energy(&self, x: &[f64]) -> f64 {
            x.iter()
                .zip(&self.0)
                .map(|(x, l)| 0.5 * l * (x - 0.5).powi(2))
                .sum()
        }
        fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
            for ((g, x), l) in grad.iter_mut().zip(x).zip(&self.0) {
                *g = l * (x - 0.5);
            }
            self.energy(x)
        }
        fn hessian(&self, _: &[f64]) -> nalgebra::DMatrix<f64> {
            nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_vec(self.0.clone()))
        }
    }

    #[test]
    fn stiff_flow_follows_a_stiff_valley_in_far_fewer_steps() {
        let l = StiffQuadratic((0..6).map(|a| 10f64.powf(-4.0 + 0.8 * a as f64)).collect());
        let x0 = vec![0.51; 6];
        // The softest force falls tenfold. Dormand-Prince needs ftol above lambda_max * atol,
        // the amplitude its stiff modes keep at the stability limit.
        let ftol = 1e-7;
        let mut worst = 0.0_f64;
        let mut observed = 0;
        let stiff = stiff_flow_observed(&l, &x0, 1e-6, 1e-6, ftol, 1_000_000, &mut |x| {
            // The time the softest coordinate says has passed; the other soft ones must agree.
            let t = -((x[0] - 0.5) / (x0[0] - 0.5)).ln() / l.0[0];
            for a in 1..3 {
                let exact = (x0[a] - 0.5) * (-l.0[a] * t).exp();
                worst = worst.max((x[a] - 0.5 - exact).abs() / (x0[a] - 0.5));
            }
            observed += 1;
            true
        });
        let dopri = gradient_flow(&l, &x0, 1e-8, 1e-8, ftol, 100_000_000);
        assert!(stiff.converged && dopri.converged, "{stiff:?} {dopri:?}");
        assert_eq!(stiff.iterations, observed);
        // A factorisation serves up to ROS2_REUSE steps, and a Hessian is computed only where
        // one is factorised.
        assert!(stiff.hessian_evals < stiff.iterations, "{stiff:?}");
        assert!(stiff.hessian_evals as f64 >= stiff.iterations as f64 / f64::from(ROS2_REUSE));
        assert!(
            worst < 1e-3,
            "ROS2 strays {worst:e} (relative) from the exact flow"
        );
        assert!(
            5 * stiff.iterations < dopri.iterations,
            "ROS2 {} steps, Dormand-Prince {}",
            stiff.iterations,
            dopri.iterations
        );
    }

    #[test]
    fn stiff_flow_keeps_to_its_budget_and_stops_on_a_hessian_that_is_not_finite() {
        let l = StiffQuadratic((0..6).map(|a| 10f64.powf(-4.0 + 0.8 * a as f64)).collect());
        let x0 = vec![0.51; 6];
        for budget in [1, 2, 3, 50] {
            let m = stiff_flow_observed(&l, &x0, 1e-6, 1e-6, 1e-12, budget, &mut |_| true);
            assert!(
                !m.converged && m.force_evals <= budget + ROS2_EVALS_PER_STEP,
                "{budget}: {m:?}"
            );
        }
        struct NanHessian;
        impl Landscape for NanHessian {
            fn dim(&self) -> usize {
                2
            }
            fn energy(&self, x: &[f64]) -> f64 {
                0.5 * (x[0] * x[0] + x[1] * x[1])
            }
            fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
                grad.copy_from_slice(x);
                self.energy(x)
            }
            fn hessian(&self, _: &[f64]) -> nalgebra::DMatrix<f64> {
                nalgebra::DMatrix::from_element(2, 2, f64::NAN)
            }
        }
        let m = stiff_flow_observed(&NanHessian, &[1.0, 1.0], 1e-6, 1e-6, 1e-9, 1000, &mut |_| true);
        assert!(!m.converged && m.iterations == 0 && m.x == [1.0, 1.0], "{m:?}");
    }
}
