//! Descents of a store checked against the accurate gradient flow: for every edge (or the first
//! `HYDRA_CHECK_EDGES`), the Dormand-Prince 5(4) flow at tolerance 1e-12 from both sides of the
//! stored saddle, polished, and whether the stored far minimum is where one of them ends (by the
//! store's identity rule). The tradeoff benchmark does this for its own three minima; this does
//! it for a run, to put a rate on "descents agree with the accurate flow".
//!
//! ```text
//! hydra-batch init --job JOB --db run.db && hydra-batch run --db run.db
//! cargo run --release --example check_descents -- run.db
//! ```

#[path = "../benches/common/mod.rs"]
mod common;

use hydra_batch::explore::{characterise, MinimumState};
use hydra_batch::model::{HertzDisks, Landscape};
use hydra_batch::numerics::identity::Identity;
use hydra_batch::numerics::linalg::spectrum;
use rayon::prelude::*;
use rusqlite::Connection;
use std::time::Instant;

struct Edge {
    id: i64,
    saddle: Vec<f64>,
    from: Vec<f64>,
    to: Vec<f64>,
    near_is_start: bool,
}

fn coords(text: &str) -> Vec<f64> {
    serde_json::from_str(text).expect("coordinates as a JSON array")
}

fn main() {
    let path = std::env::args().nth(1).expect("usage: check_descents STORE");
    let limit: i64 = std::env::var("HYDRA_CHECK_EDGES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(i64::MAX);
    let db = Connection::open_with_flags(&path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY).expect("store");
    let mut q = db
        .prepare(
            "SELECT e.id, s.coords, a.coords, b.coords, e.near_is_start FROM edges e \
             JOIN saddles s ON s.id = e.saddle JOIN minima a ON a.id = e.from_minimum \
             JOIN minima b ON b.id = e.to_minimum ORDER BY e.id LIMIT ?1",
        )
        .expect("query");
    let edges: Vec<Edge> = q
        .query_map([limit], |r| {
            Ok(Edge {
                id: r.get(0)?,
                saddle: coords(&r.get::<_, String>(1)?),
                from: coords(&r.get::<_, String>(2)?),
                to: coords(&r.get::<_, String>(3)?),
                near_is_start: r.get::<_, i64>(4)? != 0,
            })
        })
        .expect("edges")
        .collect::<Result<_, _>>()
        .expect("edges");
    let disks = HertzDisks::paper();
    let id = Identity::default();
    let same = |a: &MinimumState, b: &MinimumState| {
        id.same(&a.coords, &a.jamming.rattlers, &b.coords, &b.jamming.rattlers)
    };
    let t0 = Instant::now();
    let results: Vec<(i64, bool, bool, f64, f64, f64)> = edges
        .par_iter()
        .map(|e| {
            let s = spectrum(disks.hessian(&e.saddle));
            let mode: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
            let ends = [-1.0, 1.0].map(|sign| common::reference_descent(&disks, &e.saddle, &mode, sign));
            let (from, to) = (characterise(&disks, &e.from), characterise(&disks, &e.to));
            let far_ok = ends.iter().any(|m| same(m, &to));
            // Both ends accounted for: the far one, and the start where the near side leads home.
            let both_ok = (same(&ends[0], &to) && (!e.near_is_start || same(&ends[1], &from)))
                || (same(&ends[1], &to) && (!e.near_is_start || same(&ends[0], &from)));
            (e.id, far_ok, both_ok, to.energy, ends[0].energy, ends[1].energy)
        })
        .collect();
    let far = results.iter().filter(|r| r.1).count();
    let both = results.iter().filter(|r| r.2).count();
    for r in results.iter().filter(|r| !r.1) {
        println!(
            "edge {}: stored far minimum E = {:.8e}, the accurate flow ends at {:.8e} and {:.8e}",
            r.0, r.3, r.4, r.5
        );
    }
    println!(
        "{path}: {} edges; the stored far minimum is an end of the accurate flow for {far} ({:.1}%), \
         both ends consistent for {both} ({:.1}%); {:.0} s",
        results.len(),
        100.0 * far as f64 / results.len().max(1) as f64,
        100.0 * both as f64 / results.len().max(1) as f64,
        t0.elapsed().as_secs_f64()
    );
}
