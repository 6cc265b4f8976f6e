//! `minimize` and `saddles`: one search by hand, no store, JSON on stdout.

use super::CliError;
use crate::config::{self, Configuration};
use crate::explore::{
    self, Connection, Kicks, Method, MinimizeParams, MinimumState, Outcome, SearchParams, StringAttempt,
};
use crate::model::{HertzDisks, Landscape, MAX_DISKS};
use crate::numerics::jamming::Jamming;
use crate::numerics::linalg::eigenvalues;
use crate::numerics::saddle::count_negative;
use crate::numerics::string::{batch_refused, images_refused};
use anyhow::Context;
use rayon::prelude::*;
use serde_json::{json, Value};
use std::time::Instant;

#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("start").required(true).args(["random", "from"])))]
pub struct MinimizeArgs {
    /// Start from a uniformly random configuration of the paper's system (or of `--disks`).
    #[arg(long)]
    pub random: bool,
    /// Seed of the random start (default 1).
    #[arg(long, requires = "random")]
    pub seed: Option<u64>,
    /// Number of disks of a random start: the paper's size ratio and packing fraction (default 19,
    /// the paper's system).
    #[arg(long, requires = "random")]
    pub disks: Option<usize>,
    /// Start from a configuration file (`FILE` or `FILE#/json/pointer`).
    #[arg(long, value_name = "FILE")]
    pub from: Option<String>,
    /// paper: explicit gradient descent, dt 0.1, to max force 1e-7; fast: FIRE 2.0 then a Newton
    /// polish to max force near machine precision.
    #[arg(long, value_enum, default_value_t = Method::Fast)]
    pub method: Method,
    /// Newton polish at the end (default: on for fast, off for paper).
    #[arg(long)]
    pub polish: Option<bool>,
}

#[derive(clap::Args, Debug)]
pub struct SaddlesArgs {
    /// The minimum to climb from (`FILE` or `FILE#/json/pointer`), e.g. the output of `minimize`.
    #[arg(long, value_name = "FILE")]
    pub from: String,
    /// Number of climbing strings (at most 1,000,000, as in a job file).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub strings: u64,
    /// Seed; string k uses a seed derived from (seed, 0, k).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Climbing parameter nu (> 1).
    #[arg(long)]
    pub nu: Option<f64>,
    #[arg(long, value_enum, default_value_t = Method::Fast)]
    pub method: Method,
    /// Images of the climbing string (default 30 for paper, 16 for fast).
    #[arg(long)]
    pub images: Option<usize>,
    /// random: each string draws its disk and direction on its own (the paper); stratified: the
    /// strings share the disks out in turn and each disk's directions in equal sectors (default:
    /// random for paper, stratified for fast).
    #[arg(long, value_enum)]
    pub kicks: Option<Kicks>,
    /// Iteration cap of a climbing string (default 5e5 for paper; for fast 5000 at 19 disks,
    /// growing as the square root of the disks up to 2e4).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_iter: Option<u64>,
    /// Threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub threads: Option<u64>,
    /// Leave the path images out of the output.
    #[arg(long)]
    pub no_paths: bool,
}

fn load(spec: &str) -> Result<Configuration, CliError> {
    config::load(spec).map_err(|e| CliError::Usage(e.to_string()))
}

fn print(value: &Value) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value).context("cannot encode the result as JSON")?;
    println!("{text}");
    Ok(())
}

fn jamming_json(j: &Jamming) -> Value {
    json!({
        "label": j.label.as_str(),
        "rattlers": j.rattler_indices(),
        "contacts": j.pair_contacts + j.wall_contacts,
        "pair_contacts": j.pair_contacts,
        "wall_contacts": j.wall_contacts,
        "min_nonrattler_eigenvalue": j.min_eigenvalue(),
    })
}

/// A minimum as a configuration file plus its analysis.
fn minimum_json(disks: &HertzDisks, m: &MinimumState) -> Value {
    let mut v = json!({
        "coords": m.coords,
        "radii": disks.radii(),
        "box": [disks.box_size().0, disks.box_size().1],
        "energy": m.energy,
        "max_force": m.max_force,
    });
    merge(&mut v, jamming_json(&m.jamming));
    v
}

fn merge(into: &mut Value, from: Value) {
    if let (Some(a), Value::Object(b)) = (into.as_object_mut(), from) {
        a.extend(b);
    }
}

pub fn minimize(args: MinimizeArgs) -> Result<(), CliError> {
    if args.from.is_some() && (args.seed.is_some() || args.disks.is_some()) {
        return Err(CliError::Usage(
            "--seed and --disks go with --random, not with --from".into(),
        ));
    }
    let (disks, x0, seed) = if let Some(from) = &args.from {
        let c = load(from)?;
        (c.disks, c.coords, None)
    } else {
        let disks = match args.disks {
            None => HertzDisks::paper(),
            Some(n) if (2..=MAX_DISKS).contains(&n) => HertzDisks::paper_like(n),
            Some(n) => {
                return Err(CliError::Usage(format!(
                    "--disks must be between 2 and {MAX_DISKS}, got {n}"
                )))
            }
        };
        let seed = args.seed.unwrap_or(1);
        let x0 = explore::random_configuration(&disks, seed);
        (disks, x0, Some(seed))
    };
    let mut p = MinimizeParams::for_method(args.method);
    if let Some(polish) = args.polish {
        p.polish = polish;
    }
    let t0 = Instant::now();
    let m = explore::find_minimum(&disks, &x0, &p);
    let state = explore::characterise(&disks, &m.x);
    let mut out = minimum_json(&disks, &state);
    merge(
        &mut out,
        json!({
            "method": args.method,
            "seed": seed,
            "converged": m.converged,
            "iterations": m.iterations,
            "force_evals": m.force_evals,
            "hessian_evals": m.hessian_evals,
            "seconds": t0.elapsed().as_secs_f64(),
        }),
    );
    if let Err(e) = disks.check_state(&m.x) {
        return Err(CliError::Failure(anyhow::anyhow!(
            "the minimisation ended outside the domain ({e}); nothing printed"
        )));
    }
    print(&out)?;
    if !m.converged || !m.energy.is_finite() {
        return Err(CliError::Failure(anyhow::anyhow!(
            "the minimisation did not converge (max force {:e} after {} iterations)",
            m.max_force,
            m.iterations
        )));
    }
    Ok(())
}

fn attempt_json(a: &StringAttempt, duplicate_of: Option<usize>, saddle_id: Option<usize>) -> Value {
    json!({
        "string": a.string,
        "seed": a.seed,
        "kick_disk": a.kick_disk,
        "kick_theta": a.kick_theta,
        "outcome": a.outcome.as_str(),
        "iterations": a.iterations,
        "force_evals": a.force_evals,
        "hessian_evals": a.hessian_evals,
        "truncations": a.truncations,
        "seconds": a.seconds,
        "index_reference": a.index_reference,
        "index": a.saddle.as_ref().map(|s| s.index),
        "saddle_energy": a.saddle.as_ref().map(|s| s.energy),
        "saddle": saddle_id,
        "duplicate_of_string": duplicate_of,
    })
}

/// Most results above this max force are not minima: `saddles` refuses them.
const START_MAX_FORCE: f64 = 1e-5;

pub fn saddles(args: SaddlesArgs) -> Result<(), CliError> {
    let c = load(&args.from)?;
    let mut p = SearchParams::for_system(args.method, c.disks.n());
    if let Some(nu) = args.nu {
        if !(nu.is_finite() && nu > 1.0) {
            return Err(CliError::Usage(format!(
                "--nu must be a number above 1, got {nu}"
            )));
        }
        p.climb.nu = nu;
    }
    if let Some(images) = args.images {
        if let Some(why) = images_refused(images, c.disks.dim()) {
            return Err(CliError::Usage(format!("--images {why}")));
        }
        p.climb.images = images;
    }
    if let Some(why) = batch_refused(args.strings, p.climb.images, c.disks.dim()) {
        return Err(CliError::Usage(format!("--strings {why}")));
    }
    if let Some(m) = args.max_iter {
        p.climb.max_iter = m;
    }
    if let Some(kicks) = args.kicks {
        p.kicks = kicks;
    }
    let disks = &c.disks;
    let start = explore::characterise(disks, &c.coords);
    if start.max_force > START_MAX_FORCE {
        return Err(CliError::Usage(format!(
            "{}: not a minimum (max force {:.3e} > {START_MAX_FORCE:e}); run `hydra-batch minimize --from` on it first",
            args.from, start.max_force
        )));
    }
    // A residual force f leaves rattler modes of about -f/r: only modes below that are real.
    let threshold = p.negative_tol.max(p.refine.soft_factor * start.max_force);
    let negative = count_negative(&eigenvalues(disks.hessian(&start.coords)), threshold);
    if negative > 0 {
        return Err(CliError::Usage(format!(
            "{}: not a minimum: the Hessian has {negative} negative eigenvalue(s) below -{threshold:e} \
             (a saddle?); run `hydra-batch minimize --from` on it first",
            args.from
        )));
    }

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0) as usize)
        .build()
        .context("cannot start the thread pool")?;
    let t0 = Instant::now();
    let attempts: Vec<StringAttempt> = pool.install(|| {
        explore::StringSlot::all(args.seed, 0, args.strings)
            .into_par_iter()
            .map(|slot| explore::run_string(disks, &start, &p, slot).without_unused_path())
            .collect()
    });
    // Unique saddles, in string order, by the identity rule (with the saddles' own rattlers).
    let mut unique: Vec<usize> = Vec::new();
    let mut owner: Vec<Option<usize>> = vec![None; attempts.len()];
    for (k, a) in attempts.iter().enumerate() {
        if a.outcome != Outcome::Saddle {
            continue;
        }
        let s = a.saddle.as_ref().expect("a saddle outcome has a saddle");
        let found = unique.iter().position(|&u| {
            let t = attempts[u].saddle.as_ref().expect("saddle");
            p.identity
                .same(disks, &s.coords, &s.rattlers, &t.coords, &t.rattlers)
        });
        match found {
            Some(id) => owner[k] = Some(id),
            None => {
                owner[k] = Some(unique.len());
                unique.push(k);
            }
        }
    }
    let connections: Vec<Option<Connection>> = pool.install(|| {
        unique
            .par_iter()
            .map(|&k| explore::connect(disks, &start, &attempts[k], &p))
            .collect()
    });
    let mut counts = serde_json::Map::new();
    for o in Outcome::ALL {
        counts.insert(
            o.as_str().into(),
            json!(attempts.iter().filter(|a| a.outcome == o).count()),
        );
    }
    let saddles: Vec<Value> = unique
        .iter()
        .zip(&connections)
        .enumerate()
        .map(|(id, (&k, conn))| {
            let s = attempts[k].saddle.as_ref().expect("saddle");
            let found_by: Vec<u64> = (0..attempts.len()).filter(|&j| owner[j] == Some(id)).map(|j| attempts[j].string).collect();
            let mut v = json!({
                "id": id,
                "found_by_strings": found_by,
                "coords": s.coords,
                "radii": disks.radii(),
                "box": [disks.box_size().0, disks.box_size().1],
                "energy": s.energy,
                "max_force": s.max_force,
                "index": s.index,
                "negative_eigenvalue": s.lowest_eigenvalues.first(),
                "lowest_eigenvalues": s.lowest_eigenvalues,
                "rattlers": (0..s.rattlers.len()).filter(|&i| s.rattlers[i]).collect::<Vec<_>>(),
                "barrier_forward": s.energy - start.energy,
            });
            if let Some(c) = conn {
                let mut far = minimum_json(disks, &c.far);
                merge(&mut far, json!({ "converged": c.far_converged }));
                merge(
                    &mut v,
                    json!({
                        "far_minimum": far,
                        "far_is_start": p.identity.same(disks, &c.far.coords, &c.far.jamming.rattlers, &start.coords, &start.jamming.rattlers),
                        "barrier_backward": s.energy - c.far.energy,
                        "near_is_start": c.near_is_start,
                        "near_minimum_energy": c.near.energy,
                        "one_transition_cuts": c.one_transition_cuts,
                        "descent_iterations": c.iterations,
                        "descent_force_evals": c.force_evals,
                        "descent_hessian_evals": c.hessian_evals,
                        "descent_seconds": c.seconds,
                        "path_energies": c.path_energies,
                    }),
                );
                if !args.no_paths {
                    merge(&mut v, json!({ "path": c.path }));
                }
            }
            v
        })
        .collect();
    let total_evals: u64 = attempts.iter().map(|a| a.force_evals).sum::<u64>()
        + connections.iter().flatten().map(|c| c.force_evals).sum::<u64>();
    let start_json = minimum_json(disks, &start);
    let out = json!({
        "method": args.method,
        "seed": args.seed,
        "strings": args.strings,
        "params": p,
        "start": start_json,
        "outcome_counts": counts,
        "attempts": attempts.iter().enumerate().map(|(k, a)| {
            let dup = owner[k].and_then(|id| (unique[id] != k).then(|| attempts[unique[id]].string as usize));
            attempt_json(a, dup, owner[k])
        }).collect::<Vec<_>>(),
        "saddles": saddles,
        "force_evals": total_evals,
        "seconds": t0.elapsed().as_secs_f64(),
    });
    print(&out)
}
