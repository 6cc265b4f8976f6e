//! Numerical methods over any [`Landscape`](crate::model::Landscape): minimisers, the climbing
//! and relaxing strings, Newton-type saddle refinement, jamming analysis and the identity rule.
//!
//! Pure functions of their inputs: no IO, no threads, no global state, deterministic. Every
//! routine reports how many gradient evaluations it spent, because cost is what the benchmarks
//! compare.

pub mod flow;
pub mod identity;
pub mod jamming;
pub mod linalg;
pub mod minimize;
pub mod saddle;
pub mod string;

/// `f()`, compiled for AVX2 where the CPU has it (`f` an `#[inline(always)]` closure, so that its
/// body is compiled into both copies). Passes that go element by element give the same bits
/// with wider vectors: Rust never fuses a multiply and an add, and never reorders a sum.
#[inline(always)]
pub(crate) fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(test)]
    if BASELINE.get() {
        return f();
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (just detected), all that `avx2` requires.
        return unsafe { avx2(f) };
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(test)]
thread_local! {
    static BASELINE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// `f()` with every [`with_avx2`] inside it on the baseline copy, on any CPU: tests compare the
/// two.
#[cfg(test)]
pub(crate) fn on_baseline<R>(f: impl FnOnce() -> R) -> R {
    BASELINE.set(true);
    let r = f();
    BASELINE.set(false);
    r
}
