//! Energy landscapes: the one place that knows a formula for an energy.
//!
//! Everything above this module (minimisers, strings, the explorer) sees a landscape only through
//! the [`Landscape`] trait: energy, gradient and analytic Hessian of one coordinate vector. No IO,
//! no threads, no allocation in the hot path of [`Landscape::energy_gradient`].

mod hertz;
mod muller_brown;
#[cfg(feature = "count-evals")]
pub mod tally;

pub use hertz::{
    Contacts, HertzDisks, Kernel, PairList, SystemError, Wall, MAX_DISKS, PAPER_LARGE_RADIUS,
    PAPER_SMALL_RADIUS,
};
pub use muller_brown::MullerBrown;

use nalgebra::DMatrix;

/// Why a coordinate vector is not a state of a landscape.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StateError {
    #[error("expected {expected} coordinates, got {got}")]
    WrongLength { expected: usize, got: usize },
    #[error("coordinate {index} is not finite ({value})")]
    NotFinite { index: usize, value: f64 },
    #[error("disk {disk} at ({x:?}, {y:?}) is outside the box [0, {lx}] x [0, {ly}]")]
    OutsideBox {
        disk: usize,
        x: f64,
        y: f64,
        lx: f64,
        ly: f64,
    },
}

/// A smooth potential energy surface `E(x)` over `R^dim`.
///
/// Implementations must keep the three functions exactly consistent: the gradient is the
/// derivative of the energy and the Hessian the derivative of the gradient (tests check both
/// against finite differences).
pub trait Landscape: Sync {
    /// Number of coordinates.
    fn dim(&self) -> usize;

    /// Energy `E(x)`.
    fn energy(&self, x: &[f64]) -> f64;

    /// Energy and gradient `grad E(x)` (written into `grad`, which has length `dim`).
    /// The force is `F = -grad E`.
    fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64;

    /// [`Self::energy_gradient`], the same to the bit, helped by `list` where the landscape has a
    /// pair search: a caller that evaluates a sequence of nearby configurations (an image of a
    /// string, the stages of a descent) keeps one [`PairList`] for it. Ignored by default.
    fn energy_gradient_listed(&self, x: &[f64], grad: &mut [f64], list: &mut PairList) -> f64 {
        let _ = list;
        self.energy_gradient(x, grad)
    }

    /// Analytic Hessian `d^2 E / dx_a dx_b` (symmetric, `dim x dim`).
    fn hessian(&self, x: &[f64]) -> DMatrix<f64>;

    /// Number of particles the coordinates describe, two coordinates each. Kicks of a climbing
    /// string and the identity rule work per particle.
    fn particles(&self) -> usize {
        self.dim() / 2
    }

    /// Whether `x` is a legal state: right length, finite, and inside the domain.
    fn check_state(&self, x: &[f64]) -> Result<(), StateError> {
        if x.len() != self.dim() {
            return Err(StateError::WrongLength {
                expected: self.dim(),
                got: x.len(),
            });
        }
        match x.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(StateError::NotFinite {
                index,
                value: x[index],
            }),
            None => Ok(()),
        }
    }
}

/// Largest absolute component of a vector (the max-force norm when applied to a gradient); NaN if
/// any component is NaN (`f64::max` would silently skip it and report a NaN gradient as zero force).
///
/// With the sign bit cleared, the bit patterns of doubles order as their magnitudes, and every NaN
/// lies above infinity: the maximum of `bits & !(1 << 63)` as an integer is the largest magnitude,
/// or a NaN. Eight independent running maxima, merged at the end (a maximum does not depend on the
/// order), compiled for AVX2 where the CPU has it (64-bit integer compares, four lanes): the
/// climbing loop takes this over every image's velocity each step, where a chain of dependent
/// compare-and-selects costs as much as a force evaluation.
pub fn max_abs(v: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (just detected), all that `max_abs_avx2` requires.
        return unsafe { max_abs_avx2(v) };
    }
    max_abs_bits(v)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn max_abs_avx2(v: &[f64]) -> f64 {
    max_abs_bits(v)
}

#[inline(always)]
fn max_abs_bits(v: &[f64]) -> f64 {
    const MAGNITUDE: u64 = !(1 << 63);
    let bits = |a: &f64| (a.to_bits() & MAGNITUDE) as i64;
    let chunks = v.chunks_exact(8);
    let tail = chunks.remainder().iter().map(bits).fold(0, i64::max);
    let lanes = chunks.fold([0_i64; 8], |mut m, c| {
        for l in 0..8 {
            m[l] = m[l].max(bits(&c[l]));
        }
        m
    });
    f64::from_bits(lanes.iter().fold(tail, |m, &a| m.max(a)) as u64)
}

#[cfg(test)]
mod tests {
    use super::max_abs;
    use rand::{Rng, SeedableRng};

    #[test]
    fn max_abs_is_the_single_pass_maximum() {
        let single = |v: &[f64]| {
            v.iter().fold(
                0.0_f64,
                |m, a| if a.abs() > m || a.is_nan() { a.abs() } else { m },
            )
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for len in [0usize, 1, 3, 4, 5, 38, 570, 571] {
            for nan in [None, Some(0), Some(len / 2), Some(len.saturating_sub(1))] {
                let mut v: Vec<f64> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
                if let (Some(k), true) = (nan, len > 0) {
                    v[k] = f64::NAN;
                }
                let (got, want) = (max_abs(&v), single(&v));
                assert!(
                    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                    "len {len}, NaN at {nan:?}: {got} vs {want}"
                );
                assert_eq!(got.is_nan(), nan.is_some() && len > 0);
            }
        }
        // Signed zeros, infinities and NaNs of either sign, in every lane position.
        for special in [-0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN] {
            for at in 0..11 {
                let mut v: Vec<f64> = (0..11).map(|k| (k as f64 - 5.0) * 0.1).collect();
                v[at] = special;
                let (got, want) = (max_abs(&v), single(&v));
                assert!(
                    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                    "{special} at {at}: {got} vs {want}"
                );
            }
            let mut both = vec![1.0; 9];
            both[2] = f64::INFINITY;
            both[7] = special;
            assert_eq!(max_abs(&both).is_nan(), special.is_nan());
        }
        assert_eq!(max_abs(&[-0.0, -0.0]).to_bits(), 0.0_f64.to_bits());
    }
}
