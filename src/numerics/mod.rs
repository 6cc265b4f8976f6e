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
