//! The descents of a store's edges replayed one after another on one thread, with fast mode's
//! parameters (overlaid by `HYDRA_REPLAY_FAST`, JSON) and with the same but without the switch to
//! the stiff integrator: the CPU time, force evaluations and Hessians of each, and how often the
//! two end in the same far minimum (the identity rule). The saddles are the store's, so both
//! replays descend from exactly the same points; `check_descents` judges either against the
//! accurate flow.
//!
//! ```text
//! cargo run --release --example replay_descents -- run.db   (HYDRA_REPLAY_EDGES=N: the first N)
//! ```

#[path = "../benches/common/mod.rs"]
#[allow(dead_code)] // (uses the overlay and the reference descent, not the minima)
mod common;

use anyhow::Context;
use hydra_batch::explore::{characterise, connect, Connection, Method, SaddlePoint, StringAttempt};
use hydra_batch::model::{HertzDisks, Landscape};
use hydra_batch::numerics::jamming;
use hydra_batch::numerics::linalg::spectrum;
use rusqlite::Connection as Db;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).context("usage: replay_descents STORE")?;
    let limit: i64 = std::env::var("HYDRA_REPLAY_EDGES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(i64::MAX);
    let db = Db::open_with_flags(&path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)?;
    let mut q = db.prepare(
        "SELECT s.coords, a.coords FROM edges e JOIN saddles s ON s.id = e.saddle \
         JOIN minima a ON a.id = e.from_minimum ORDER BY e.id LIMIT ?1",
    )?;
    let rows: Vec<(Vec<f64>, Vec<f64>)> = q
        .query_map([limit], |r| {
            Ok((
                common::coords(&r.get::<_, String>(0)?)?,
                common::coords(&r.get::<_, String>(1)?)?,
            ))
        })?
        .collect::<Result<_, _>>()?;
    let disks = HertzDisks::paper();
    if rows
        .iter()
        .any(|(s, f)| s.len() != disks.dim() || f.len() != disks.dim())
    {
        anyhow::bail!("{path}: not a store of the paper's 19-disk system");
    }
    let cases: Vec<_> = rows
        .iter()
        .map(|(saddle, from)| {
            let s = spectrum(disks.hessian(saddle));
            let mut mode: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
            let away: f64 = mode
                .iter()
                .zip(saddle.iter().zip(from))
                .map(|(v, (a, b))| v * (a - b))
                .sum();
            if away < 0.0 {
                mode.iter_mut().for_each(|v| *v = -*v);
            }
            let attempt = StringAttempt::of_saddle(
                0,
                SaddlePoint {
                    coords: saddle.clone(),
                    energy: disks.energy(saddle),
                    max_force: 0.0,
                    index: 1,
                    lowest_eigenvalues: s.values.iter().take(4).cloned().collect(),
                    rattlers: jamming::rattlers(&disks, saddle).0,
                    unstable_mode: mode,
                },
            );
            (characterise(&disks, from), attempt)
        })
        .collect();
    let with = common::params_with(Method::Fast, &disks, "HYDRA_REPLAY_FAST");
    let mut without = with;
    without.descent.stiff = None;
    let mut ends: Vec<Vec<Option<Connection>>> = Vec::new();
    for (name, p) in [("with the stiff switch", with), ("without", without)] {
        let t0 = Instant::now();
        let got: Vec<Option<Connection>> = cases
            .iter()
            .map(|(start, a)| connect(&disks, start, a, &p))
            .collect();
        let seconds = t0.elapsed().as_secs_f64();
        let ok = got.iter().flatten();
        println!(
            "{name}: {} descents in {seconds:.2} s, {} force evaluations, {} Hessians, {} far minima converged, {} near sides at the start",
            got.len(),
            ok.clone().map(|c| c.force_evals).sum::<u64>(),
            ok.clone().map(|c| c.hessian_evals).sum::<u64>(),
            ok.clone().filter(|c| c.far_converged).count(),
            ok.filter(|c| c.near_is_start).count(),
        );
        ends.push(got);
    }
    // Where the two differ, which one ends where the accurate flow ends (from either side).
    let same = |a: &hydra_batch::explore::MinimumState, b: &hydra_batch::explore::MinimumState| {
        common::same_minimum(&disks, a, b)
    };
    let (mut agree, mut one_sided, mut right) = (0, 0, [0, 0]);
    for (k, (a, b)) in ends[0].iter().zip(&ends[1]).enumerate() {
        match (a, b) {
            (Some(a), Some(b)) if !same(&a.far, &b.far) => {
                let s = cases[k].1.saddle.as_ref().expect("a saddle");
                let flow = [-1.0, 1.0]
                    .map(|sign| common::reference_descent(&disks, &s.coords, &s.unstable_mode, sign));
                for (r, c) in right.iter_mut().zip([a, b]) {
                    *r += usize::from(flow.iter().any(|m| same(m, &c.far)));
                }
            }
            (Some(_), None) | (None, Some(_)) => one_sided += 1,
            _ => agree += 1,
        }
    }
    println!(
        "the same far minimum (or no edge) in both: {agree} of {}; an edge in one only: {one_sided}; where the far minima differ, the far minimum is an end of the accurate flow (from either side, as check_descents judges) for the one with the switch {} times, for the one without {} times",
        cases.len(),
        right[0],
        right[1]
    );
    Ok(())
}
