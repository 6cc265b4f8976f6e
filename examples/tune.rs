//! Tuning aid: climbing strings only (no descents), one parameter set, from the tradeoff
//! benchmark's minima. Not a benchmark: it prints costs and the saddles re-found, to choose the
//! fast mode's parameters before the tradeoff benchmark judges them.
//!
//! ```text
//! HYDRA_TUNE_METHOD=paper HYDRA_TUNE_SAVE=target/paper-saddles.json cargo run --release --example tune
//! HYDRA_TUNE='{"hand_off":{"max_force":1e-3}}' HYDRA_TUNE_REF=target/paper-saddles.json \
//!     cargo run --release --example tune
//! ```
//! Saddles are told apart by the parameters' identity rule (`HYDRA_TUNE='{"identity":
//! {"floppy": "contacts"}}'` for the option), in the reference file and in the comparison.
//! `HYDRA_TUNE_MINIMA` (3) and `HYDRA_TUNE_STRINGS` (32) set the sample; `HYDRA_TUNE_SEED` (1) the
//! run seed of the strings; `HYDRA_TUNE_STORE=path.db` takes the first minima that the run in
//! that store explored instead, their ids seeding the strings: with the job's seed and strings per
//! minimum (and the store's parameters: `HYDRA_TUNE='{"kicks": "random"}'` for a store made
//! before stratified kicks, `{"climb": {"max_iter": 20000}}` for one made before session 14's
//! cap) these are the store's own strings (the same force evaluations as its
//! `string_attempts`), a sample of the job's real minima to tune on. `HYDRA_TUNE_LIST=1` prints
//! every string's outcome, iterations, kick (disk, whether a rattler, direction) and saddle
//! energy (to compare two parameter sets string by string); `HYDRA_TUNE_TRACE=m:k` follows
//! string k of the m-th minimum every 20 iterations (energy, max force, the lowest eigenvalues,
//! the overlap of the lowest mode with the tangent, and what a P-RFO refinement from there
//! reaches). The file `HYDRA_TUNE_SAVE` writes also holds how many strings reached each saddle, and
//! a run against it prints the re-found by that count (1, 2, 3 or more of the reference's
//! strings): the saddles one or two strings reach are where sampling alone decides.

#[path = "../benches/common/mod.rs"]
#[allow(dead_code)] // (uses the minima, not the reference descent)
mod common;

use hydra_batch::explore::{
    run_string, Method, MinimumState, Outcome, SearchParams, StringAttempt, StringSlot,
};
use hydra_batch::model::{HertzDisks, Landscape};
use hydra_batch::numerics::identity::Identity;
use hydra_batch::numerics::jamming;
use hydra_batch::store::Store;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

type Saddles = Vec<Vec<(Vec<f64>, Vec<bool>)>>;

/// What `HYDRA_TUNE_SAVE` writes: the unique saddles of each minimum and how many strings
/// reached each. (A file of the bare saddles, as written before the counts, still reads.)
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
enum Reference {
    Counted {
        saddles: Saddles,
        strings: Vec<Vec<usize>>,
    },
    Bare(Saddles),
}

fn main() {
    let disks = HertzDisks::paper();
    let method = match std::env::var("HYDRA_TUNE_METHOD").as_deref() {
        Ok("paper") => Method::Paper,
        _ => Method::Fast,
    };
    let p = common::params_with(method, &disks, "HYDRA_TUNE");
    let n_minima = env("HYDRA_TUNE_MINIMA", 3);
    let strings = env("HYDRA_TUNE_STRINGS", 32) as u64;
    let run_seed = env("HYDRA_TUNE_SEED", 1) as u64;
    // The minima and the ids their strings' seeds derive from (their index here, or their id in
    // the store).
    let (ids, minima): (Vec<u64>, Vec<MinimumState>) = match std::env::var("HYDRA_TUNE_STORE") {
        Ok(path) => store_minima(&disks, &path, n_minima).into_iter().unzip(),
        Err(_) => common::minima(&disks, n_minima)
            .into_iter()
            .enumerate()
            .map(|(m, s)| (m as u64, s))
            .unzip(),
    };
    if let Ok(k) = std::env::var("HYDRA_TUNE_TRACE") {
        let bad = || -> ! {
            common::fail(format!(
                "HYDRA_TUNE_TRACE is `m:k` (a minimum below {} and a string index), got {k:?}",
                ids.len()
            ))
        };
        let (m, string) = k.split_once(':').unwrap_or_else(|| bad());
        let m: usize = m.parse().ok().filter(|&m| m < ids.len()).unwrap_or_else(|| bad());
        let slot = StringSlot {
            run: run_seed,
            minimum: ids[m],
            string: string.parse().unwrap_or_else(|_| bad()),
            strings,
        };
        trace(&disks, &minima[m], &p, slot);
        return;
    }
    let id = p.identity;
    let t0 = Instant::now();
    let mut outcomes: BTreeMap<&str, (usize, u64)> = BTreeMap::new();
    let mut iters: BTreeMap<&str, Vec<u64>> = BTreeMap::new();
    let (mut evals, mut hessians, mut verified) = (0u64, 0u64, 0usize);
    let mut found: Saddles = Vec::new();
    let mut reached: Vec<Vec<usize>> = Vec::new();
    for (m, start) in minima.iter().enumerate() {
        let attempts: Vec<StringAttempt> = StringSlot::all(run_seed, ids[m], strings)
            .into_par_iter()
            .map(|slot| run_string(&disks, start, &p, slot))
            .collect();
        let mut mine: Vec<(Vec<f64>, Vec<bool>)> = Vec::new();
        let mut counts: Vec<usize> = Vec::new();
        for a in &attempts {
            if std::env::var("HYDRA_TUNE_LIST").is_ok() {
                let rattler = start.jamming.rattlers[a.kick_disk];
                println!(
                    "string {m}:{} {} {} iterations, kick disk {}{} at {:.3}, saddle energy {}",
                    a.string,
                    a.outcome.as_str(),
                    a.iterations,
                    a.kick_disk,
                    if rattler { " (rattler)" } else { "" },
                    a.kick_theta,
                    a.saddle
                        .as_ref()
                        .map_or("-".to_string(), |s| format!("{:.12e}", s.energy))
                );
            }
            let e = outcomes.entry(a.outcome.as_str()).or_default();
            e.0 += 1;
            e.1 += a.force_evals;
            iters.entry(a.outcome.as_str()).or_default().push(a.iterations);
            evals += a.force_evals;
            hessians += a.hessian_evals;
            if let (Outcome::Saddle, Some(s)) = (a.outcome, &a.saddle) {
                verified += 1;
                let (r, _) = jamming::rattlers(&disks, &s.coords);
                match mine
                    .iter()
                    .position(|(c, rc)| id.same(&disks, &s.coords, &r, c, rc))
                {
                    Some(i) => counts[i] += 1,
                    None => {
                        mine.push((s.coords.clone(), r));
                        counts.push(1);
                    }
                }
            }
        }
        found.push(mine);
        reached.push(counts);
    }
    let seconds = t0.elapsed().as_secs_f64();
    let unique: usize = found.iter().map(Vec::len).sum();
    println!(
        "{:?}: {seconds:.1} s, {evals} evals, {hessians} hessians, {verified} verified, {unique} unique, {:.0} evals/verified",
        method,
        evals as f64 / verified.max(1) as f64
    );
    for (o, (n, e)) in &outcomes {
        let mut v = iters[o].clone();
        v.sort();
        let q = |f: f64| v[((v.len() - 1) as f64 * f) as usize];
        println!(
            "  {o:22} {n:5} strings {e:12} evals; iterations p10 {} p50 {} p90 {} max {}",
            q(0.1),
            q(0.5),
            q(0.9),
            q(1.0)
        );
    }
    if let Ok(path) = std::env::var("HYDRA_TUNE_REF") {
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| common::fail(format!("HYDRA_TUNE_REF {path}: {e}")));
        let parsed = serde_json::from_str(&text).unwrap_or_else(|e| {
            common::fail(format!(
                "HYDRA_TUNE_REF {path} is not a file HYDRA_TUNE_SAVE wrote: {e}"
            ))
        });
        let (reference, their_counts) = match parsed {
            Reference::Counted { saddles, strings } => (saddles, Some(strings)),
            Reference::Bare(saddles) => (saddles, None),
        };
        if reference.len() != minima.len() {
            common::fail(format!(
                "HYDRA_TUNE_REF {path} holds the saddles of {} minima, this run has {}: run it with the same HYDRA_TUNE_MINIMA and HYDRA_TUNE_STORE",
                reference.len(),
                minima.len()
            ));
        }
        let (mut total, mut hit) = (0, 0);
        let mut missed = Vec::new();
        // By how many of the reference's strings reached the saddle (1, 2, 3 or more): saddles,
        // re-found.
        let mut by_reach = [(0, 0); 3];
        for (m, (theirs, ours)) in reference.iter().zip(&found).enumerate() {
            for (i, (c, r)) in theirs.iter().enumerate() {
                total += 1;
                let again = ours.iter().any(|(oc, or)| id.same(&disks, oc, or, c, r));
                if again {
                    hit += 1;
                } else {
                    missed.push(format!("{m}:{i}"));
                }
                if let Some(counts) = &their_counts {
                    let bin = &mut by_reach[counts[m][i].clamp(1, 3) - 1];
                    bin.0 += 1;
                    bin.1 += usize::from(again);
                }
            }
        }
        println!(
            "  re-found {hit} of {total} reference saddles; missed {}",
            missed.join(" ")
        );
        if their_counts.is_some() {
            let [one, two, more] = by_reach;
            println!(
                "  re-found by the reference's strings per saddle: 1 string {} of {}, 2 strings {} of {}, 3 or more {} of {}",
                one.1, one.0, two.1, two.0, more.1, more.0
            );
        }
        // Barrier distributions of the unique saddles: log10 (E_saddle - E_minimum).
        let barriers = |set: &Saddles| -> Vec<f64> {
            set.iter()
                .zip(&minima)
                .flat_map(|(ss, m)| ss.iter().map(|(c, _)| (disks.energy(c) - m.energy).log10()))
                .collect()
        };
        let (a, b) = (barriers(&reference), barriers(&found));
        let cdf = |v: &[f64], x: f64| v.iter().filter(|&&y| y <= x).count() as f64 / v.len() as f64;
        let ks = a
            .iter()
            .chain(&b)
            .map(|&x| (cdf(&a, x) - cdf(&b, x)).abs())
            .fold(0.0, f64::max);
        println!("  KS distance of log10 barriers of unique saddles against the reference: {ks:.3}");
        let quartiles = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
            format!("{:.2} / {:.2} / {:.2}", q(0.25), q(0.5), q(0.75))
        };
        println!(
            "  log10 barrier quartiles: reference {}, these {}",
            quartiles(&a),
            quartiles(&b)
        );
    }
    if let Ok(path) = std::env::var("HYDRA_TUNE_SAVE") {
        let saved = Reference::Counted {
            saddles: found,
            strings: reached,
        };
        let text = serde_json::to_string(&saved).expect("saddles and counts encode");
        std::fs::write(&path, text).unwrap_or_else(|e| common::fail(format!("HYDRA_TUNE_SAVE {path}: {e}")));
    }
}

/// `HYDRA_TUNE_STORE=path.db`: the first `count` minima that the store's run explored (by id),
/// with their ids.
fn store_minima(disks: &HertzDisks, path: &str, count: usize) -> Vec<(u64, MinimumState)> {
    fn opened<T>(r: Result<T, hydra_batch::store::StoreError>) -> T {
        r.unwrap_or_else(|e| common::fail(format!("HYDRA_TUNE_STORE: {e}")))
    }
    let store = opened(Store::open_read_only(std::path::Path::new(path)));
    let explored: Vec<i64> = opened(store.report_queue_states())
        .into_iter()
        .filter(|(_, state)| state == "explored")
        .map(|(id, _)| id)
        .take(count)
        .collect();
    opened(store.report_minima())
        .into_iter()
        .filter(|m| explored.contains(&m.id))
        .map(|m| (m.id as u64, hydra_batch::explore::characterise(disks, &m.coords)))
        .collect()
}

/// `HYDRA_TUNE_TRACE=m:k`: the climb of string k from the m-th minimum (its seeds from the
/// minimum's index, or its store id, and the run seed).
pub fn trace(disks: &HertzDisks, start: &MinimumState, p: &SearchParams, slot: StringSlot) {
    use hydra_batch::numerics::linalg::{dot, spectrum};
    use hydra_batch::numerics::saddle::count_negative;
    use hydra_batch::numerics::string;
    let (_, _, end) = hydra_batch::explore::kick(disks, start, p, slot);
    let mut it = 0u64;
    let mut test = |x: &[f64], tau: &[f64], fmax: f64| -> bool {
        it += 20;
        let s = spectrum(disks.hessian(x));
        let v: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
        let e = disks.energy(x);
        println!(
            "{it:6} E-E0 {:.3e} fmax {fmax:.2e} neg {} l0 {:.2e} l1 {:.2e} lmax {:.2e} overlap {:.2}",
            e - start.energy,
            count_negative(&s.values, 1e-6),
            s.values[0],
            s.values[1],
            s.values[s.values.len() - 1],
            dot(&v, tau).abs()
        );
        if fmax < 1e-4 {
            let r = hydra_batch::numerics::saddle::refine_saddle(disks, x, tau, &p.refine);
            let moved = Identity::max_displacement2(&r.x, x).sqrt();
            let s = spectrum(disks.hessian(&r.x));
            println!(
                "        refine: converged {} fmax {:.1e} moved {moved:.2e} E-E0 {:.3e} neg {}",
                r.converged,
                r.max_force,
                r.energy - start.energy,
                count_negative(&s.values, 1e-8)
            );
        }
        false
    };
    let r = string::climb(disks, &start.coords, &end, &p.climb, &|_| true, 20, &mut test);
    println!("stop {:?} after {}", r.stop, r.iterations);
}
