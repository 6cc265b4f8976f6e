//! hydra-batch maps the energy landscape of jammed granular packings with the hydra string
//! method (Newhall, Soft Matter 21, 4839, 2025).
//!
//! ```text
//!   cli ──▶ explore ──▶ numerics ──▶ model
//! ```
//!
//! - [`model`]: landscapes (Hertzian disks in a box, Müller-Brown) behind one trait.
//! - [`numerics`]: minimisers, strings, saddle refinement, jamming analysis, identity rule.
//! - [`explore`]: the per-minimum pipeline (climb, verify, connect, classify) as pure functions
//!   returning values; it never writes anywhere.
//! - [`config`]: configuration files (coordinates in, states out) and their validation.
//!
//! The library emits `tracing` events but installs no subscriber and no signal handler.

// Numerical code indexes several arrays by one image or mode index.
#![allow(clippy::needless_range_loop)]

pub mod cli;
pub mod config;
pub mod explore;
pub mod job;
pub mod model;
pub mod numerics;
pub mod report;
pub mod runner;
pub mod store;

/// Data the unit tests share with the integration tests (`tests/data`).
#[cfg(test)]
#[path = "../tests/common/data.rs"]
pub(crate) mod testdata;
