//! What [`HertzDisks`](super::HertzDisks) evaluated on this thread, counted at the landscape
//! itself (the `count-evals` feature, off in the binary): an independent check of the cost
//! columns that every part of the explorer adds up by hand (`force_evals`, `hessian_evals`), on
//! which the benchmarks' "evaluations per verified saddle" rest.
//!
//! An energy alone counts as a force evaluation, as the explorer counts it.

use std::cell::Cell;

thread_local! {
    static COUNTS: Cell<Tally> = const { Cell::new(Tally { force_evals: 0, hessian_evals: 0 }) };
}

/// Evaluations counted on the calling thread since it started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tally {
    /// Energies, and energies with gradients.
    pub force_evals: u64,
    /// Analytic Hessians.
    pub hessian_evals: u64,
}

impl Tally {
    /// The evaluations since `earlier` (a reading on the same thread).
    pub fn since(self, earlier: Tally) -> Tally {
        Tally {
            force_evals: self.force_evals - earlier.force_evals,
            hessian_evals: self.hessian_evals - earlier.hessian_evals,
        }
    }
}

/// The calling thread's counts so far.
pub fn read() -> Tally {
    COUNTS.with(Cell::get)
}

pub(super) fn force() {
    add(1, 0);
}

pub(super) fn hessian() {
    add(0, 1);
}

fn add(force_evals: u64, hessian_evals: u64) {
    COUNTS.with(|c| {
        let t = c.get();
        c.set(Tally {
            force_evals: t.force_evals + force_evals,
            hessian_evals: t.hessian_evals + hessian_evals,
        });
    });
}
