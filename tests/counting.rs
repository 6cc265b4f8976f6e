//! The explorer's cost columns against the landscape's own count (the `count-evals` feature:
//! `cargo test --features count-evals --test counting`). Every force evaluation and
//! Hessian that `run_string`, `connect` and `find_minimum` make must be in the counts they report,
//! and nothing else: those counts are `string_attempts.force_evals` and `hessian_evals`, the
//! edges' descent costs, and the benchmarks' "evaluations per verified saddle".
#![cfg(feature = "count-evals")]

use hydra_batch::explore::{
    connect, find_minimum, run_string, Connection, Method, MinimumState, Outcome, SearchParams,
    StringAttempt, StringSlot,
};
use hydra_batch::model::tally::{self, Tally};
use hydra_batch::model::HertzDisks;
use rayon::prelude::*;

#[path = "../benches/common/mod.rs"]
#[allow(dead_code)] // (uses the benchmark's minima only)
mod bench_common;

/// `f()` and what the landscape evaluated on this thread meanwhile.
fn counted<T>(f: impl FnOnce() -> T) -> (T, Tally) {
    let before = tally::read();
    let out = f();
    (out, tally::read().since(before))
}

fn start() -> (HertzDisks, MinimumState) {
    let disks = HertzDisks::paper();
    let start = bench_common::minima(&disks, 2).remove(1);
    (disks, start)
}

fn strings(
    disks: &HertzDisks,
    start: &MinimumState,
    p: &SearchParams,
    n: u64,
) -> Vec<(StringAttempt, Tally)> {
    StringSlot::all(1, 0, n)
        .into_par_iter()
        .map(|slot| counted(|| run_string(disks, start, p, slot)))
        .collect()
}

fn reported(a: &StringAttempt) -> Tally {
    Tally {
        force_evals: a.force_evals,
        hessian_evals: a.hessian_evals,
    }
}

fn connection_cost(c: &Connection) -> Tally {
    Tally {
        force_evals: c.force_evals,
        hessian_evals: c.hessian_evals,
    }
}

#[test]
fn fast_strings_and_their_descents_report_what_they_evaluate() {
    let (disks, start) = start();
    let p = SearchParams::fast();
    let attempts = strings(&disks, &start, &p, 24);
    let mut outcomes = std::collections::BTreeSet::new();
    for (a, t) in &attempts {
        outcomes.insert(a.outcome.as_str());
        assert_eq!(reported(a), *t, "string {} ({})", a.string, a.outcome.as_str());
    }
    let saddles: Vec<&StringAttempt> = attempts
        .iter()
        .map(|(a, _)| a)
        .filter(|a| a.outcome == Outcome::Saddle)
        .collect();
    // Strings that reach a saddle, leave the box and stop at the cap.
    assert!(outcomes.len() >= 3 && saddles.len() >= 12, "{outcomes:?}");
    assert!(saddles.iter().any(|a| a.near_side.is_some()));
    // Each saddle connected with the near side the check kept and without it (a fresh descent
    // on both sides), and by paper mode's descent (its string relaxed past the saddle).
    let paper = SearchParams::paper();
    let (mut near_elsewhere, mut connected) = (0, 0);
    for a in saddles {
        let fresh = StringAttempt {
            near_side: None,
            ..a.clone()
        };
        for (attempt, p) in [(a, &p), (&fresh, &p), (&fresh, &paper)] {
            let (c, t) = counted(|| connect(&disks, &start, attempt, p));
            // (Paper mode's descent of fast mode's string can fail to go below the saddle.)
            let Some(c) = c else {
                assert_eq!(p.method, Method::Paper, "string {}", a.string);
                continue;
            };
            connected += 1;
            near_elsewhere += usize::from(!c.near_is_start);
            assert_eq!(
                connection_cost(&c),
                t,
                "string {}, near side kept: {}, {:?}",
                a.string,
                attempt.near_side.is_some(),
                p.method
            );
        }
    }
    eprintln!("{connected} connections, {near_elsewhere} near sides elsewhere");
}

/// Fast mode's climb without the hand-off: the strings that converge take the index test at the
/// climbing image and `refine_saddle` from it, a path the hand-off otherwise pre-empts.
#[test]
fn fast_strings_without_the_hand_off_report_what_they_evaluate() {
    let (disks, start) = start();
    let mut p = SearchParams::fast();
    p.hand_off = None;
    p.climb.max_iter = 3000;
    let attempts = strings(&disks, &start, &p, 6);
    assert!(
        attempts
            .iter()
            .any(|(a, _)| a.outcome == Outcome::Saddle && a.index_reference.is_some()),
        "no string converged to a saddle"
    );
    for (a, t) in &attempts {
        assert_eq!(reported(a), *t, "string {} ({})", a.string, a.outcome.as_str());
    }
}

#[test]
fn paper_strings_and_their_descents_report_what_they_evaluate() {
    let (disks, start) = start();
    let mut p = SearchParams::paper();
    // A cap of 1e5 iterations (5e5 in the paper): seed 1's first 4 strings reach two saddles,
    // fail a refinement and stop at the cap.
    p.climb.max_iter = 100_000;
    let mut saddles = 0;
    for (a, t) in strings(&disks, &start, &p, 4) {
        assert_eq!(reported(&a), t, "string {} ({})", a.string, a.outcome.as_str());
        if a.outcome == Outcome::Saddle {
            saddles += 1;
            let (c, t) = counted(|| connect(&disks, &start, &a, &p).expect("connects"));
            assert_eq!(connection_cost(&c), t, "string {}", a.string);
        }
    }
    assert!(saddles >= 1, "no paper string reached a saddle");
}

#[test]
fn minimisations_report_what_they_evaluate() {
    let disks = HertzDisks::paper();
    let x0 = hydra_batch::explore::random_configuration(&disks, 7);
    for method in [Method::Fast, Method::Paper] {
        let mp = hydra_batch::explore::MinimizeParams::for_method(method);
        let (m, t) = counted(|| find_minimum(&disks, &x0, &mp));
        assert_eq!(
            Tally {
                force_evals: m.force_evals,
                hessian_evals: m.hessian_evals
            },
            t,
            "{method:?}"
        );
    }
}
