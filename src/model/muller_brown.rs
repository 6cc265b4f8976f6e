//! The Müller-Brown surface (K. Müller and L. D. Brown, Theor. Chim. Acta 53, 75, 1979): a 2D
//! textbook landscape with three minima and two saddles, used to test minimisers, strings and the
//! saddle check against known answers.

use super::Landscape;
use nalgebra::DMatrix;

const A: [f64; 4] = [-200.0, -100.0, -170.0, 15.0];
const AA: [f64; 4] = [-1.0, -1.0, -6.5, 0.7];
const B: [f64; 4] = [0.0, 0.0, 11.0, 0.6];
const C: [f64; 4] = [-10.0, -10.0, -6.5, 0.7];
const X0: [f64; 4] = [1.0, 0.0, -0.5, -1.0];
const Y0: [f64; 4] = [0.0, 0.5, 1.5, 1.0];

/// `E(x, y) = sum_k A_k exp(a_k (x - x0_k)^2 + b_k (x - x0_k)(y - y0_k) + c_k (y - y0_k)^2)`
/// with the original parameters.
///
/// ```
/// use hydra_batch::model::{Landscape, MullerBrown};
/// // The deepest minimum, E = -146.699... at (-0.558, 1.442).
/// let e = MullerBrown.energy(&[-0.558224, 1.441726]);
/// assert!((e + 146.69951).abs() < 1e-4);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MullerBrown;

impl MullerBrown {
    /// For each term: its value `A exp(q)`, and `dx`, `dy` from its centre.
    #[inline]
    fn terms(x: &[f64]) -> impl Iterator<Item = (usize, f64, f64, f64)> + '_ {
        (0..4).map(move |k| {
            let dx = x[0] - X0[k];
            let dy = x[1] - Y0[k];
            let v = A[k] * (AA[k] * dx * dx + B[k] * dx * dy + C[k] * dy * dy).exp();
            (k, v, dx, dy)
        })
    }
}

impl Landscape for MullerBrown {
    fn dim(&self) -> usize {
        2
    }

    fn particles(&self) -> usize {
        1
    }

    fn energy(&self, x: &[f64]) -> f64 {
        Self::terms(x).map(|(_, v, _, _)| v).sum()
    }

    fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        grad[0] = 0.0;
        grad[1] = 0.0;
        let mut e = 0.0;
        for (k, v, dx, dy) in Self::terms(x) {
            e += v;
            grad[0] += v * (2.0 * AA[k] * dx + B[k] * dy);
            grad[1] += v * (B[k] * dx + 2.0 * C[k] * dy);
        }
        e
    }

    fn hessian(&self, x: &[f64]) -> DMatrix<f64> {
        let mut h = DMatrix::zeros(2, 2);
        for (k, v, dx, dy) in Self::terms(x) {
            let px = 2.0 * AA[k] * dx + B[k] * dy;
            let py = B[k] * dx + 2.0 * C[k] * dy;
            h[(0, 0)] += v * (px * px + 2.0 * AA[k]);
            h[(1, 1)] += v * (py * py + 2.0 * C[k]);
            h[(0, 1)] += v * (px * py + B[k]);
        }
        h[(1, 0)] = h[(0, 1)];
        h
    }
}
