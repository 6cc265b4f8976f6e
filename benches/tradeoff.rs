//! Run time against error: paper mode and fast mode from the same minima with the same seeds.
//!
//! `cargo bench --bench tradeoff` (about three minutes on 2 Xeon cores; `HYDRA_BENCH_MINIMA` and
//! `HYDRA_BENCH_STRINGS` change the sample, default 3 minima x 128 strings, the paper job's
//! strings per minimum). Prints a table, writes `target/tradeoff/tradeoff.json` and
//! `target/tradeoff/time_vs_error.svg`.
//!
//! Re-finding is judged against sampling noise: paper mode runs twice, with run seeds 1 and 2
//! (other kicks), and the share of seed 1's unique saddles that paper mode re-finds with seed 2
//! is the ceiling that any method with as many strings can expect; fast mode runs with seed 1.
//! Saddles that paper mode's seed-1 strings reached at least twice are counted apart: those are
//! the ones a sample of this size resolves. Fast mode runs a second time with `HYDRA_BENCH_WIDE`
//! (default 4) times as many strings per minimum (with stratified kicks, the disks and sectors
//! are shared out among all of them): cheaper per verified saddle than paper mode by about as much, it shows what fast
//! mode re-finds when it samples more ("fast xK"; `HYDRA_BENCH_WIDE=1` skips it). And fast mode
//! runs with paper mode's kicks (random, rattlers too): string k of both then starts from the
//! same kicked state, and the share of the strings verified by both that reach the same saddle
//! measures how far the fast method departs from the paper's, with no sampling in it.
//!
//! For each method: wall time; force evaluations per verified and per unique saddle; the fraction
//! of strings that give a verified saddle; the errors of what the method reports (max force at
//! saddles and far minima, distance and energy difference to the saddle refined to machine
//! precision by Newton); and whether each descent ends in the minimum that an accurate gradient
//! flow (Dormand-Prince 5(4), tolerance 1e-11) reaches from the same saddle. "paper (raw)" is what
//! the paper's own method reports: the converged climbing image before any refinement.
//!
//! Unique saddles are told apart by fast mode's identity rule, for both methods:
//! `HYDRA_BENCH_FAST='{"identity": {"floppy": "contacts"}}'` compares saddles without
//! non-rattlers on their pressed disks only (`numerics::identity::Floppy`).

#[allow(dead_code)] // (uses the minima and the reference descent, not the store's columns)
mod common;

use common::reference_descent;

use hydra_batch::explore::{
    connect, run_string, Connection, Method, MinimumState, Outcome, SearchParams, StringAttempt, StringSlot,
};
use hydra_batch::model::{max_abs, HertzDisks, Landscape};
use hydra_batch::numerics::identity::Identity;
use hydra_batch::numerics::jamming;
use hydra_batch::numerics::minimize::{newton, NewtonTarget};
use rayon::prelude::*;
use serde_json::json;
use std::time::Instant;

fn env(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A unique saddle: coordinates, rattlers, how many strings reached it.
type Found = (Vec<f64>, Vec<bool>, usize);

#[derive(Default)]
struct Tally {
    seconds: f64,
    string_evals: u64,
    descent_evals: u64,
    /// Hessians (hand-off tests, P-RFO, ROS2 steps, Newton polishes), not counted in the force
    /// evaluations: at 19 disks a Hessian with its eigendecomposition costs about 300 of them
    /// (`cargo bench --bench kernel -- eigen`); ROS2 factorises its matrix by Cholesky instead.
    hessians: u64,
    strings: usize,
    verified: usize,
    unique: usize,
    saddle_force: Vec<f64>,
    saddle_distance: Vec<f64>,
    saddle_energy_error: Vec<f64>,
    minimum_force: Vec<f64>,
    descents: usize,
    descents_agree: usize,
    /// Descents not compared: the accurate flow (or the method) had not converged, as happens on
    /// the way to an unjammed state, where the energy falls as a power of time.
    unresolved: usize,
    near_is_start: usize,
    /// Barriers of the unique saddles (those with a descent).
    barriers: Vec<f64>,
    /// The same, once for every verified string that reached the saddle: the distribution of
    /// the saddle a string finds, which does not grow with the number of strings as the unique
    /// saddles' does (more strings reach more of the rare saddles).
    string_barriers: Vec<f64>,
    /// Unique saddles per minimum, with their coordinates, rattlers and how many strings reached
    /// them (for re-finding).
    saddles: Vec<Vec<Found>>,
    /// Per minimum, the unique saddle (an index into `saddles`) each string verified.
    string_saddle: Vec<Vec<Option<usize>>>,
    /// Per minimum and unique saddle: whether its near side's descent returned to the start
    /// (None without a descent).
    near_home: Vec<Vec<Option<bool>>>,
}

/// The saddle refined to machine precision (Newton to the nearest stationary point).
fn exact_saddle(disks: &HertzDisks, x: &[f64]) -> (Vec<f64>, f64) {
    let m = newton(disks, x, NewtonTarget::Stationary, 1e-16, 60);
    (m.x, m.energy)
}

fn unstable_mode(disks: &HertzDisks, x: &[f64], tangent: &[f64]) -> Vec<f64> {
    let s = hydra_batch::numerics::linalg::spectrum(disks.hessian(x));
    let mut v: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
    if v.iter().zip(tangent).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
        v.iter_mut().for_each(|a| *a = -*a);
    }
    v
}

fn run_method(
    disks: &HertzDisks,
    minima: &[MinimumState],
    p: &SearchParams,
    strings: u64,
    run_seed: u64,
) -> (Tally, Tally) {
    let mut t = Tally::default();
    let mut raw = Tally::default();
    let id = p.identity;
    for (m, start) in minima.iter().enumerate() {
        let t0 = Instant::now();
        let attempts: Vec<StringAttempt> = StringSlot::all(run_seed, m as u64, strings)
            .into_par_iter()
            .map(|slot| run_string(disks, start, p, slot))
            .collect();
        let mut unique: Vec<usize> = Vec::new();
        let mut reached: Vec<usize> = Vec::new();
        let mut string_saddle = vec![None; attempts.len()];
        for (k, a) in attempts.iter().enumerate() {
            if let (Outcome::Saddle, Some(s)) = (a.outcome, &a.saddle) {
                let seen = unique.iter().position(|&u| {
                    let o = attempts[u].saddle.as_ref().expect("saddle");
                    id.same(disks, &s.coords, &s.rattlers, &o.coords, &o.rattlers)
                });
                string_saddle[k] = Some(seen.unwrap_or(unique.len()));
                match seen {
                    Some(u) => reached[u] += 1,
                    None => {
                        unique.push(k);
                        reached.push(1);
                    }
                }
            }
        }
        t.string_saddle.push(string_saddle);
        let connections: Vec<Option<Connection>> = unique
            .par_iter()
            .map(|&k| connect(disks, start, &attempts[k], p))
            .collect();
        t.seconds += t0.elapsed().as_secs_f64();
        t.strings += attempts.len();
        t.string_evals += attempts.iter().map(|a| a.force_evals).sum::<u64>();
        t.descent_evals += connections.iter().flatten().map(|c| c.force_evals).sum::<u64>();
        t.hessians += attempts.iter().map(|a| a.hessian_evals).sum::<u64>()
            + connections.iter().flatten().map(|c| c.hessian_evals).sum::<u64>();
        let verified = attempts.iter().filter(|a| a.outcome == Outcome::Saddle).count();
        t.verified += verified;
        t.unique += unique.len();
        let mut mine = Vec::new();
        let mut home = Vec::new();
        // Errors, and the descent check, per unique saddle (outside the timing).
        let checks: Vec<_> = unique
            .par_iter()
            .zip(&connections)
            .map(|(&k, c)| {
                let a = &attempts[k];
                let s = a.saddle.as_ref().expect("saddle");
                let (exact, e_exact) = exact_saddle(disks, &s.coords);
                let images = a.images.as_ref().expect("images");
                let climbing = images.image(images.len() - 1).to_vec();
                let mut g = vec![0.0; climbing.len()];
                let e_raw = disks.energy_gradient(&climbing, &mut g);
                let mode = unstable_mode(disks, &exact, &s.unstable_mode);
                let reference = reference_descent(disks, &exact, &mode, 1.0);
                let resolved = reference.max_force < 1e-9
                    && c.as_ref().is_some_and(|c| c.far.max_force < 1e-9 || p.method == Method::Paper);
                let agree = c.as_ref().filter(|_| resolved).map(|c| {
                    let same =
                        id.same(disks, &c.far.coords, &c.far.jamming.rattlers, &reference.coords, &reference.jamming.rattlers);
                    if !same {
                        eprintln!(
                            "  descent differs: {:?} mode, method ends {} E={:.6e} F={:.1e}, flow ends {} E={:.6e} F={:.1e}, max disp {:.2e}",
                            p.method,
                            c.far.label().as_str(),
                            c.far.energy,
                            c.far.max_force,
                            reference.label().as_str(),
                            reference.energy,
                            reference.max_force,
                            Identity::max_displacement2(&c.far.coords, &reference.coords).sqrt()
                        );
                    }
                    same
                });
                (s.clone(), exact, e_exact, climbing, e_raw, max_abs(&g), agree)
            })
            .collect();
        for (((s, exact, e_exact, climbing, e_raw, raw_force, agree), c), &times) in
            checks.into_iter().zip(&connections).zip(&reached)
        {
            t.saddle_force.push(s.max_force);
            t.saddle_distance
                .push(Identity::max_displacement2(&s.coords, &exact).sqrt());
            t.saddle_energy_error.push((s.energy - e_exact).abs());
            raw.saddle_force.push(raw_force);
            raw.saddle_distance
                .push(Identity::max_displacement2(&climbing, &exact).sqrt());
            raw.saddle_energy_error.push((e_raw - e_exact).abs());
            if let Some(c) = c {
                t.minimum_force.push(c.far.max_force);
                t.descents += usize::from(agree.is_some());
                t.unresolved += usize::from(agree.is_none());
                t.descents_agree += usize::from(agree == Some(true));
                t.near_is_start += usize::from(c.near_is_start);
                t.barriers.push(s.energy - start.energy);
                t.string_barriers
                    .extend(std::iter::repeat_n(s.energy - start.energy, times));
            }
            let (r, _) = jamming::rattlers(disks, &s.coords);
            mine.push((s.coords.clone(), r, times));
            home.push(c.as_ref().map(|c| c.near_is_start));
        }
        t.saddles.push(mine);
        t.near_home.push(home);
    }
    (t, raw)
}

fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

fn max(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::NAN, f64::max)
}

/// Kolmogorov-Smirnov distance between two samples.
fn ks(a: &[f64], b: &[f64]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::NAN;
    }
    let mut all: Vec<f64> = a.iter().chain(b).cloned().collect();
    all.sort_by(f64::total_cmp);
    let cdf = |v: &[f64], x: f64| v.iter().filter(|&&y| y <= x).count() as f64 / v.len() as f64;
    all.iter()
        .map(|&x| (cdf(a, x) - cdf(b, x)).abs())
        .fold(0.0, f64::max)
}

fn svg_plot(points: &[(String, f64, f64)]) -> String {
    // Log-log scatter: force evaluations per verified saddle against the max force at saddles.
    let (w, h, pad) = (640.0, 420.0, 70.0);
    let lx: Vec<f64> = points.iter().map(|p| p.1.log10()).collect();
    let ly: Vec<f64> = points.iter().map(|p| p.2.max(1e-18).log10()).collect();
    let (x0, x1) = (
        lx.iter().cloned().fold(f64::INFINITY, f64::min).floor(),
        lx.iter().cloned().fold(f64::NEG_INFINITY, f64::max).ceil(),
    );
    let (y0, y1) = (
        ly.iter().cloned().fold(f64::INFINITY, f64::min).floor(),
        ly.iter().cloned().fold(f64::NEG_INFINITY, f64::max).ceil(),
    );
    let px = |v: f64| pad + (v - x0) / (x1 - x0).max(1.0) * (w - 2.0 * pad);
    let py = |v: f64| h - pad - (v - y0) / (y1 - y0).max(1.0) * (h - 2.0 * pad);
    let mut s = format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n");
    s += &format!(
        "<line x1=\"{pad}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n",
        h - pad,
        w - pad,
        h - pad
    );
    s += &format!(
        "<line x1=\"{pad}\" y1=\"{pad}\" x2=\"{pad}\" y2=\"{}\" stroke=\"black\"/>\n",
        h - pad
    );
    for e in (x0 as i32)..=(x1 as i32) {
        s += &format!(
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">1e{e}</text>\n",
            px(e as f64),
            h - pad + 18.0
        );
    }
    for e in (y0 as i32)..=(y1 as i32) {
        s += &format!(
            "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">1e{e}</text>\n",
            pad - 6.0,
            py(e as f64) + 4.0
        );
    }
    s += &format!(
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">force evaluations per verified saddle</text>\n",
        w / 2.0,
        h - 20.0
    );
    s += &format!("<text x=\"18\" y=\"{}\" transform=\"rotate(-90 18 {})\" text-anchor=\"middle\">max force at reported saddles</text>\n", h / 2.0, h / 2.0);
    for (i, p) in points.iter().enumerate() {
        s += &format!("<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"5\" fill=\"#1f77b4\"/><text x=\"{:.1}\" y=\"{:.1}\">{}</text>\n", px(lx[i]), py(ly[i]), px(lx[i]) + 8.0, py(ly[i]) - 6.0, p.0);
    }
    s += "</svg>\n";
    s
}

fn main() {
    let disks = HertzDisks::paper();
    let n_minima = env("HYDRA_BENCH_MINIMA", 3);
    let strings = env("HYDRA_BENCH_STRINGS", 128) as u64;
    let minima = common::minima(&disks, n_minima);
    eprintln!(
        "tradeoff: {n_minima} minima x {strings} strings, {} threads",
        rayon::current_num_threads()
    );
    // Tuning: `HYDRA_BENCH_FAST='{"descent": {...}}'` overlays fast mode's parameters, and
    // `HYDRA_BENCH_FAST_ONLY=1` runs fast mode alone (its costs and errors, no comparison).
    let fast_params = common::params_with(Method::Fast, &disks, "HYDRA_BENCH_FAST");
    let (fast, _) = run_method(&disks, &minima, &fast_params, strings, 1);
    if std::env::var("HYDRA_BENCH_FAST_ONLY").is_ok() {
        let per = (fast.string_evals + fast.descent_evals) as f64 / fast.verified.max(1) as f64;
        println!(
            "fast only: {:.2} s, {} unique, {}/{} verified, {per:.0} evals/verified ({} in strings, {} in descents), {} Hessians, saddle F {:.1e}, minimum F {:.1e}, descents agreeing {}/{} ({} unresolved), near_is_start {}",
            fast.seconds, fast.unique, fast.verified, fast.strings, fast.string_evals, fast.descent_evals, fast.hessians,
            max(&fast.saddle_force), max(&fast.minimum_force), fast.descents_agree, fast.descents, fast.unresolved, fast.near_is_start
        );
        return;
    }
    let wide = env("HYDRA_BENCH_WIDE", 4).max(1) as u64;
    let fast_wide = (wide > 1).then(|| run_method(&disks, &minima, &fast_params, wide * strings, 1).0);
    // One identity rule for every method and the comparison: fast mode's (model.md's unless
    // `HYDRA_BENCH_FAST` sets `identity`).
    let paper_params = SearchParams {
        identity: fast_params.identity,
        ..SearchParams::paper()
    };
    let (paper, paper_raw) = run_method(&disks, &minima, &paper_params, strings, 1);
    let (paper2, _) = run_method(&disks, &minima, &paper_params, strings, 2);
    // Fast mode with paper mode's kicks (random, rattlers too): string k of both starts from the
    // same kicked state, so the two methods can be compared string by string, free of sampling.
    let same_kicks_params = SearchParams {
        kicks: paper_params.kicks,
        kick_rattlers: paper_params.kick_rattlers,
        ..fast_params
    };
    let (same_kicks, _) = run_method(&disks, &minima, &same_kicks_params, strings, 1);

    let per = |t: &Tally, n: usize| (t.string_evals + t.descent_evals) as f64 / n.max(1) as f64;
    // Re-found: paper's (seed 1) unique saddles that another run found too, per minimum; all of
    // them, and those that at least two of paper's strings reached.
    let id = fast_params.identity;
    let refind = |other: &Tally| {
        let (mut all, mut all_hit, mut twice, mut twice_hit) = (0, 0, 0, 0);
        for (ps, fs) in paper.saddles.iter().zip(&other.saddles) {
            for (x, r, times) in ps {
                let hit = usize::from(fs.iter().any(|(y, q, _)| id.same(&disks, x, r, y, q)));
                all += 1;
                all_hit += hit;
                if *times >= 2 {
                    twice += 1;
                    twice_hit += hit;
                }
            }
        }
        (all_hit, all, twice_hit, twice)
    };
    let (refound, paper_total, refound2, paper_twice) = refind(&fast);
    // String by string: of the strings that both verify, those that reach the same saddle; and
    // the strings that only one of them verifies.
    let (mut both, mut agree, mut paper_only, mut fast_only) = (0, 0, 0, 0);
    for m in 0..minima.len() {
        let (ps, fs) = (&paper.string_saddle[m], &same_kicks.string_saddle[m]);
        for (p, f) in ps.iter().zip(fs) {
            match (p, f) {
                (Some(p), Some(f)) => {
                    let (x, r, _) = &paper.saddles[m][*p];
                    let (y, q, _) = &same_kicks.saddles[m][*f];
                    both += 1;
                    agree += usize::from(id.same(&disks, y, q, x, r));
                }
                (Some(_), None) => paper_only += 1,
                (None, Some(_)) => fast_only += 1,
                (None, None) => {}
            }
        }
    }
    let (noise, _, noise2, _) = refind(&paper2);
    let log = |v: &[f64]| {
        v.iter()
            .filter(|b| **b > 0.0)
            .map(|b| b.log10())
            .collect::<Vec<_>>()
    };
    let paper_log = log(&paper.barriers);
    let ks_barriers = ks(&paper_log, &log(&fast.barriers));
    let ks_noise = ks(&paper_log, &log(&paper2.barriers));
    // The two-sample KS distance that rejects "the same distribution" at the 5% level
    // (asymptotic: 1.358 sqrt((n + m) / (n m))).
    let ks_critical = |other: &Tally| {
        let (n, m) = (paper_log.len() as f64, log(&other.barriers).len() as f64);
        1.358 * ((n + m) / (n * m)).sqrt()
    };
    // Per verified string. Strings that reach the same saddle, or start from the same minimum,
    // are not independent samples, so the asymptotic critical value does not apply (paper mode
    // against itself exceeds it): paper seed 2 against paper is the scale.
    let per_string = |other: &Tally| ks(&log(&paper.string_barriers), &log(&other.string_barriers));
    let (ks_strings, ks_strings_noise) = (per_string(&fast), per_string(&paper2));
    let wide_name = format!("fast x{wide}");
    let wide_refind = fast_wide
        .as_ref()
        .map(|w| (refind(w), ks(&paper_log, &log(&w.barriers))));

    println!(
        "\n{:<20} {:>8} {:>6} {:>9} {:>12} {:>12} {:>10} {:>10} {:>10} {:>10} {:>10} {:>9}",
        "method",
        "seconds",
        "unique",
        "verified",
        "evals/verif",
        "evals/uniq",
        "hess/verif",
        "F saddle",
        "dist",
        "dE",
        "F minimum",
        "descents"
    );
    let mut rows: Vec<(&str, &Tally, &Tally)> = vec![
        ("paper (raw)", &paper, &paper_raw),
        ("paper", &paper, &paper),
        ("paper seed 2", &paper2, &paper2),
        ("fast", &fast, &fast),
        ("fast (paper's kicks)", &same_kicks, &same_kicks),
    ];
    if let Some(w) = &fast_wide {
        rows.push((&wide_name, w, w));
    }
    let mut plot = Vec::new();
    let mut json_rows = Vec::new();
    for (name, t, e) in rows {
        let mf = if name == "paper (raw)" {
            &paper.minimum_force
        } else {
            &t.minimum_force
        };
        println!(
            "{:<20} {:>8.2} {:>6} {:>4}/{:<4} {:>12.0} {:>12.0} {:>10.1} {:>10.1e} {:>10.1e} {:>10.1e} {:>10.1e} {:>4}/{:<4}",
            name, t.seconds, t.unique, t.verified, t.strings, per(t, t.verified), per(t, t.unique),
            t.hessians as f64 / t.verified.max(1) as f64,
            max(&e.saddle_force), max(&e.saddle_distance), max(&e.saddle_energy_error), max(mf), t.descents_agree, t.descents
        );
        if t.unresolved > 0 {
            println!(
                "{:<20} ({} descents not compared: unconverged flow towards an unjammed state)",
                "", t.unresolved
            );
        }
        plot.push((name.to_string(), per(t, t.verified), max(&e.saddle_force)));
        json_rows.push(json!({
            "method": name, "seconds": t.seconds, "strings": t.strings, "verified": t.verified, "unique": t.unique,
            "string_force_evals": t.string_evals, "descent_force_evals": t.descent_evals, "hessians": t.hessians,
            "force_evals_per_verified_saddle": per(t, t.verified), "force_evals_per_unique_saddle": per(t, t.unique),
            "verified_fraction": t.verified as f64 / t.strings.max(1) as f64,
            "saddle_max_force": {"max": max(&e.saddle_force), "median": median(&e.saddle_force)},
            "saddle_distance_to_exact": {"max": max(&e.saddle_distance), "median": median(&e.saddle_distance)},
            "saddle_energy_error": {"max": max(&e.saddle_energy_error), "median": median(&e.saddle_energy_error)},
            "minimum_max_force": {"max": max(mf), "median": median(mf)},
            "descents": t.descents, "descents_agreeing_with_accurate_flow": t.descents_agree, "descents_unresolved": t.unresolved, "near_is_start": t.near_is_start,
            "unique_saddles_per_minimum": t.saddles.iter().map(|s| s.len()).collect::<Vec<_>>(),
            "log10_barriers": log(&t.barriers),
        }));
    }
    let ratio = per(&paper, paper.verified) / per(&fast, fast.verified);
    let pct = |a: usize, b: usize| 100.0 * a as f64 / b.max(1) as f64;
    println!("\nfast vs paper: {ratio:.1}x fewer force evaluations per verified saddle");
    println!(
        "re-found of paper's {paper_total} unique saddles: fast {refound} ({:.0}%), paper seed 2 {noise} ({:.0}%, the sampling ceiling); of the {paper_twice} reached by 2+ paper strings: fast {refound2} ({:.0}%), paper seed 2 {noise2} ({:.0}%)",
        pct(refound, paper_total),
        pct(noise, paper_total),
        pct(refound2, paper_twice),
        pct(noise2, paper_twice)
    );
    println!(
        "KS distance of log10 barrier distributions: fast vs paper {ks_barriers:.3} (5% critical value {:.3}), paper seed 2 vs paper {ks_noise:.3} ({:.3})",
        ks_critical(&fast),
        ks_critical(&paper2)
    );
    println!(
        "KS distance of log10 barriers per verified string (the saddle each string reached; the strings are not independent samples, so no critical value): fast vs paper {ks_strings:.3}, paper seed 2 vs paper {ks_strings_noise:.3}"
    );
    // Fast mode's unique saddles with a descent, by whether paper mode (either seed) finds them
    // too: how many have a near side that returns to the start.
    let mut by_paper = [(0, 0); 2];
    for (m, fs) in fast.saddles.iter().enumerate() {
        for (i, (x, r, _)) in fs.iter().enumerate() {
            let Some(home) = fast.near_home[m][i] else {
                continue;
            };
            let found = [&paper, &paper2]
                .iter()
                .any(|t| t.saddles[m].iter().any(|(y, q, _)| id.same(&disks, y, q, x, r)));
            let bin = &mut by_paper[usize::from(found)];
            bin.0 += 1;
            bin.1 += usize::from(home);
        }
    }
    println!(
        "near side back at the start: paper {}/{}, fast {}/{}; of fast's unique saddles that paper mode (seed 1 or 2) finds too {}/{}, of the others {}/{}",
        paper.near_is_start, paper.descents + paper.unresolved, fast.near_is_start, fast.descents + fast.unresolved,
        by_paper[1].1, by_paper[1].0, by_paper[0].1, by_paper[0].0
    );
    println!(
        "string by string (fast with paper mode's kicks, the same kicked state for string k of both): of the {both} strings that both verify, {agree} reach the same saddle ({:.1}%); paper mode alone verifies {paper_only}, fast mode alone {fast_only}",
        pct(agree, both)
    );
    if let (Some(w), Some(((hit, _, hit2, _), ks_wide))) = (&fast_wide, wide_refind) {
        println!(
            "{wide_name} ({} strings per minimum): {:.1}x fewer force evaluations per verified saddle than paper, re-found {hit} of {paper_total} ({:.0}%), of the {paper_twice} reached twice {hit2} ({:.0}%), KS vs paper {ks_wide:.3} ({:.3}), {:.2}x paper's force evaluations in all",
            wide * strings,
            per(&paper, paper.verified) / per(w, w.verified),
            pct(hit, paper_total),
            pct(hit2, paper_twice),
            ks_critical(w),
            (w.string_evals + w.descent_evals) as f64 / (paper.string_evals + paper.descent_evals) as f64
        );
    }
    println!(
        "unique saddles per minimum: paper {:?}, fast {:?}{}",
        paper.saddles.iter().map(|s| s.len()).collect::<Vec<_>>(),
        fast.saddles.iter().map(|s| s.len()).collect::<Vec<_>>(),
        fast_wide.as_ref().map_or(String::new(), |w| format!(
            ", {wide_name} {:?}",
            w.saddles.iter().map(|s| s.len()).collect::<Vec<_>>()
        ))
    );
    let dir = std::path::Path::new("target/tradeoff");
    std::fs::create_dir_all(dir).expect("output dir");
    let out = json!({
        "minima": n_minima, "strings_per_minimum": strings, "threads": rayon::current_num_threads(),
        "methods": json_rows,
        "fast_vs_paper": {"evals_per_verified_ratio": ratio, "refound": refound, "paper_unique": paper_total,
            "refound_of_reached_twice": refound2, "paper_reached_twice": paper_twice, "ks_log10_barriers": ks_barriers,
            "ks_log10_barriers_per_string": ks_strings},
        "fast_same_kicks_vs_paper": {"both_verified": both, "same_saddle": agree, "paper_only": paper_only, "fast_only": fast_only},
        "paper_seed2_vs_paper": {"refound": noise, "refound_of_reached_twice": noise2, "ks_log10_barriers": ks_noise,
            "ks_log10_barriers_per_string": ks_strings_noise},
        "fast_wide_vs_paper": wide_refind.map(|((hit, _, hit2, _), k)| json!({"strings_per_minimum": wide * strings,
            "refound": hit, "refound_of_reached_twice": hit2, "ks_log10_barriers": k})),
    });
    std::fs::write(
        dir.join("tradeoff.json"),
        serde_json::to_string_pretty(&out).expect("json"),
    )
    .expect("write json");
    std::fs::write(dir.join("time_vs_error.svg"), svg_plot(&plot)).expect("write svg");
    println!("wrote target/tradeoff/tradeoff.json and target/tradeoff/time_vs_error.svg");
}
