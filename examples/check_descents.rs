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
#[allow(dead_code)] // (uses the reference descent, not the minima)
mod common;

use anyhow::{bail, Context};
use hydra_batch::explore::{characterise, MinimumState};
use hydra_batch::model::{HertzDisks, Landscape};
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

/// One edge checked: the stored far minimum's energy, and where the accurate flow ends.
struct Checked {
    id: i64,
    far_ok: bool,
    both_ok: bool,
    stored: f64,
    ends: [f64; 2],
}

fn main() {
    if let Err(e) = run() {
        eprintln!("check_descents: {e:#}");
        std::process::exit(1);
    }
}

/// A usage error: said on stderr, exit code 2.
fn usage(message: &str) -> ! {
    eprintln!("check_descents: {message}");
    std::process::exit(2)
}

fn run() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (Some(path), None) = (args.next(), args.next()) else {
        usage("usage: check_descents STORE (HYDRA_CHECK_EDGES=N checks the first N edges)")
    };
    let limit: i64 = match std::env::var("HYDRA_CHECK_EDGES") {
        Ok(v) => match v.parse() {
            Ok(n) if n > 0 => n,
            _ => usage(&format!(
                "HYDRA_CHECK_EDGES must be a positive integer, got {v:?}"
            )),
        },
        Err(_) => i64::MAX,
    };
    if !std::path::Path::new(&path).is_file() {
        usage(&format!("{path}: no such store"));
    }
    let db = Connection::open_with_flags(&path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
        .with_context(|| format!("{path}: cannot open"))?;
    let mut q = db
        .prepare(
            "SELECT e.id, s.coords, a.coords, b.coords, e.near_is_start FROM edges e \
             JOIN saddles s ON s.id = e.saddle JOIN minima a ON a.id = e.from_minimum \
             JOIN minima b ON b.id = e.to_minimum ORDER BY e.id LIMIT ?1",
        )
        .unwrap_or_else(|e| usage(&format!("{path}: not a hydra-batch store ({e})")));
    let edges: Vec<Edge> = q
        .query_map([limit], |r| {
            Ok(Edge {
                id: r.get(0)?,
                saddle: common::coords(&r.get::<_, String>(1)?)?,
                from: common::coords(&r.get::<_, String>(2)?)?,
                to: common::coords(&r.get::<_, String>(3)?)?,
                near_is_start: r.get::<_, i64>(4)? != 0,
            })
        })
        .and_then(|rows| rows.collect::<Result<_, _>>())
        .with_context(|| format!("{path}: reading the edges"))?;
    let disks = HertzDisks::paper();
    if let Some(e) = edges
        .iter()
        .find(|e| [&e.saddle, &e.from, &e.to].iter().any(|x| x.len() != disks.dim()))
    {
        bail!("{path}: edge {} is not of the paper's 19-disk system", e.id);
    }
    let same = |a: &MinimumState, b: &MinimumState| common::same_minimum(&disks, a, b);
    let t0 = Instant::now();
    let results: Vec<Checked> = edges
        .par_iter()
        .map(|e| {
            let s = spectrum(disks.hessian(&e.saddle));
            let mode: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
            let ends = [-1.0, 1.0].map(|sign| common::reference_descent(&disks, &e.saddle, &mode, sign));
            let (from, to) = (characterise(&disks, &e.from), characterise(&disks, &e.to));
            // Both ends accounted for: the far one, and the start where the near side leads home.
            let both_ok = (same(&ends[0], &to) && (!e.near_is_start || same(&ends[1], &from)))
                || (same(&ends[1], &to) && (!e.near_is_start || same(&ends[0], &from)));
            Checked {
                id: e.id,
                far_ok: ends.iter().any(|m| same(m, &to)),
                both_ok,
                stored: to.energy,
                ends: [ends[0].energy, ends[1].energy],
            }
        })
        .collect();
    let far = results.iter().filter(|r| r.far_ok).count();
    let both = results.iter().filter(|r| r.both_ok).count();
    for r in results.iter().filter(|r| !r.far_ok) {
        println!(
            "edge {}: stored far minimum E = {:.8e}, the accurate flow ends at {:.8e} and {:.8e}",
            r.id, r.stored, r.ends[0], r.ends[1]
        );
    }
    let share = |k: usize| 100.0 * k as f64 / results.len().max(1) as f64;
    println!(
        "{path}: {} edges; the stored far minimum is an end of the accurate flow for {far} ({:.1}%), \
         both ends consistent for {both} ({:.1}%); {:.0} s",
        results.len(),
        share(far),
        share(both),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
