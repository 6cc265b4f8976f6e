//! The reference case of ../shared/reference (the paper's MATLAB code run on one minimum, in
//! tests/data/): the saddle-index evidence model.md section 4 asks for ("Rattlers and the saddle
//! index"), string-by-string reproduction of the reference's climbs from its own kicks, and a
//! regression that paper and fast mode re-find the reference's saddles and far minima.
//!
//! `cargo test --test reference -- --nocapture` shows the evidence table (about 15 s on 2
//! cores). The full regression (128 strings, both modes, all 7 saddles, 30-60 s) is ignored:
//! `cargo test --test reference -- --ignored --nocapture`.

use hydra_batch::explore::{
    characterise, connect, run_string, Method, MinimumState, Outcome, SearchParams, StringAttempt, StringSlot,
};
use hydra_batch::model::{HertzDisks, Landscape};
use hydra_batch::numerics::identity::Identity;
use hydra_batch::numerics::jamming;
use hydra_batch::numerics::linalg::{eigenvalues, spectrum};
use hydra_batch::numerics::saddle::{count_negative, refine_saddle, refine_saddle_from, RefineParams};
use hydra_batch::numerics::string::{climb, ClimbParams, StringStop};
use rayon::prelude::*;

#[path = "../benches/common/mod.rs"]
#[allow(dead_code)] // (uses the benchmark's minima only)
mod bench_common;
use serde_json::Value;
use std::time::Instant;

fn data(name: &str) -> Value {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).expect("reference data")).expect("JSON")
}

fn vecf(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected an array, got {v}"))
        .iter()
        .map(|a| a.as_f64().expect("a number"))
        .collect()
}

fn max_force(disks: &HertzDisks, x: &[f64]) -> f64 {
    let mut g = vec![0.0; x.len()];
    disks.energy_gradient(x, &mut g);
    g.iter().fold(0.0, |m: f64, a| m.max(a.abs()))
}

fn rattlers(disks: &HertzDisks, x: &[f64]) -> Vec<bool> {
    jamming::rattlers(disks, x).0
}

/// model.md section 3, each configuration with its own rattlers.
fn same(disks: &HertzDisks, a: &[f64], b: &[f64]) -> bool {
    Identity::default().same(disks, a, &rattlers(disks, a), b, &rattlers(disks, b))
}

fn start_minimum(disks: &HertzDisks) -> MinimumState {
    let x = vecf(&data("start-minimum.json")["coords"]);
    let start = characterise(disks, &x);
    assert!(start.max_force < 1e-9, "the reference start is a minimum");
    start
}

// ---------------------------------------------------------------------------------------------
// The saddle-index evidence (model.md section 4).
// ---------------------------------------------------------------------------------------------

/// The four groups of the reference's converged strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Group {
    /// exitflag 1: the reference accepted it (one eigenvalue below -1e-12).
    Index1,
    /// exitflag 2 with exactly one eigenvalue below -1e-4: a real unstable mode plus a residual
    /// rattler mode of about -f/r.
    Residual,
    /// exitflag 2 with two eigenvalues below -1e-4.
    Index2,
    /// exitflag 2 with no eigenvalue below -1e-4.
    Index0,
}

/// For each of the 29 converged reference strings: the reference's rule at the unrefined point
/// reproduces its own count; after P-RFO refinement (following the lowest mode) the rule
/// `count_negative(values, negative_tol)` keeps the 10 index-1 strings and the 10 strings the
/// reference rejected only for a residual rattler mode, and rejects the 2 index-2 and 7 index-0
/// points.
#[test]
fn saddle_index_rule_on_the_reference_strings() {
    let r = data("reference-32-strings.json");
    let disks = HertzDisks::paper();
    let p = SearchParams::paper();
    let tol = p.negative_tol;
    assert_eq!(tol, 1e-8);
    assert_eq!(p.reference_negative_tol, 1e-12);
    let strings = r["strings"].as_array().unwrap();
    assert_eq!(strings.len(), 32);

    eprintln!(
        "\n{:>3} {:>4} {:>4} {:>4} | {:>10} {:>10} {:>8} | {:>8} {:>3} {:>10} {:>10} {:>5} | {:>5} {:>9} verdict",
        "str", "flag", "ref", "rule", "lowest", "2nd", "force", "force", "it", "lowest", "2nd", "<-1e4", "index", "group"
    );
    let mut rows: Vec<(usize, Group, bool)> = Vec::new();
    for s in strings {
        let k = s["index"].as_u64().unwrap() as usize;
        let flag = s["exitflag"].as_u64().unwrap();
        let Some(x) = s.get("saddle_coords").filter(|v| !v.is_null()).map(vecf) else {
            assert_eq!(
                flag, 0,
                "string {k}: only the strings that ran into NaN have no point"
            );
            continue;
        };
        let before = eigenvalues(disks.hessian(&x));
        let ref_nneg = s["ref_hessian_nneg"].as_u64().unwrap() as usize;
        // The reference's rule, at the unrefined point, reproduces its own count.
        let rule = count_negative(&before, p.reference_negative_tol);
        assert_eq!(rule, ref_nneg, "string {k}: the reference's rule");
        for (a, b) in before.iter().zip(vecf(&s["ref_hessian_lowest2"])) {
            assert!(
                (a - b).abs() < 1e-9,
                "string {k}: eigenvalue {a:e} vs the reference's {b:e}"
            );
        }
        let real = count_negative(&before, 1e-4);
        let group = match (flag, real) {
            (1, _) => Group::Index1,
            (2, 0) => Group::Index0,
            (2, 1) => Group::Residual,
            (2, 2) => Group::Index2,
            other => panic!("string {k}: unexpected (exitflag, modes below -1e-4) {other:?}"),
        };

        // Refine, following the lowest mode of the unrefined point.
        let follow: Vec<f64> = spectrum(disks.hessian(&x))
            .vectors
            .column(0)
            .iter()
            .cloned()
            .collect();
        let m = refine_saddle(&disks, &x, &follow, &RefineParams::default());
        let after = eigenvalues(disks.hessian(&m.x));
        let index = count_negative(&after, tol);
        // The pipeline's acceptance (explore::run_string): refined to a stationary point near the
        // string's point, index 1 under `negative_tol`.
        let near = same(&disks, &m.x, &x);
        let accepted = m.converged && near && index == 1;
        let verdict = match (m.converged, near, index) {
            (true, true, 1) => "saddle".to_string(),
            (false, _, _) => format!("rejected: refinement stalls at {:.0e}", m.max_force),
            (_, false, _) => "rejected: moved".to_string(),
            (_, _, i) => format!("rejected: index {i}"),
        };
        eprintln!(
            "{k:>3} {flag:>4} {ref_nneg:>4} {rule:>4} | {:>10.3e} {:>10.3e} {:>8.1e} | {:>8.1e} {:>3} {:>10.3e} {:>10.3e} {:>5} | {index:>5} {:>9} {verdict}",
            before[0],
            before[1],
            max_force(&disks, &x),
            m.max_force,
            m.iterations,
            after[0],
            after[1],
            count_negative(&after, 1e-4),
            format!("{group:?}"),
        );
        match group {
            Group::Index1 | Group::Residual => {
                assert!(accepted, "string {k} ({group:?}) should be kept: {verdict}");
                assert!(m.max_force < 1e-12, "string {k}");
                assert!(
                    after[0] < -1e-4,
                    "string {k}: the unstable mode survives refinement"
                );
                // At the refined point the residual mode has (nearly) vanished: three orders of
                // magnitude below the threshold.
                assert!(
                    after[1] > -1e-11,
                    "string {k}: second eigenvalue {:e} after refinement",
                    after[1]
                );
            }
            Group::Index2 => {
                assert!(!accepted, "string {k}: an index-2 point was kept");
                assert!(
                    count_negative(&after, 1e-4) >= 2,
                    "string {k}: still two real unstable modes"
                );
            }
            Group::Index0 => {
                assert!(!accepted, "string {k}: an index-0 point was kept");
                assert!(
                    m.converged && index == 0,
                    "string {k}: refines to a minimum ({verdict})"
                );
            }
        }
        if group == Group::Residual {
            // Without refinement the threshold 1e-8 would reject these too: the residual mode is
            // -6e-8 to -6e-6 at the reference's max force of 1e-6.
            assert!(
                count_negative(&before, tol) == 2,
                "string {k}: residual mode below -1e-8 before refinement"
            );
        }
        rows.push((k, group, accepted));
    }
    let count = |g: Group| rows.iter().filter(|r| r.1 == g).count();
    let kept = |g: Group| rows.iter().filter(|r| r.1 == g && r.2).count();
    eprintln!(
        "converged strings {}: index 1 {} (kept {}), residual {} (kept {}), index 2 {} (kept {}), index 0 {} (kept {})",
        rows.len(),
        count(Group::Index1),
        kept(Group::Index1),
        count(Group::Residual),
        kept(Group::Residual),
        count(Group::Index2),
        kept(Group::Index2),
        count(Group::Index0),
        kept(Group::Index0)
    );
    assert_eq!(rows.len(), 29);
    assert_eq!((count(Group::Index1), kept(Group::Index1)), (10, 10));
    assert_eq!((count(Group::Residual), kept(Group::Residual)), (10, 10));
    assert_eq!((count(Group::Index2), kept(Group::Index2)), (2, 0));
    assert_eq!((count(Group::Index0), kept(Group::Index0)), (7, 0));
}

/// The 7 unique saddles of the reference refine to index-1 stationary points of the same state,
/// at energies within the reference's own precision (its points have max force 1e-6; saddle 3,
/// with the softest mode, -1.9e-4, moves most: 1.1e-4 relative).
#[test]
fn reference_saddles_refine_to_index_1() {
    let r = data("reference-32-strings.json");
    let disks = HertzDisks::paper();
    let tol = SearchParams::paper().negative_tol;
    let mut hessians = 0;
    for s in r["saddles"].as_array().unwrap() {
        let id = s["saddle"].as_u64().unwrap();
        let x = vecf(&s["coords"]);
        let e_ref = s["energy"].as_f64().unwrap();
        assert!(
            (disks.energy(&x) / e_ref - 1.0).abs() < 1e-12,
            "saddle {id}: energy convention (pairs once)"
        );
        let follow: Vec<f64> = spectrum(disks.hessian(&x))
            .vectors
            .column(0)
            .iter()
            .cloned()
            .collect();
        let m = refine_saddle(&disks, &x, &follow, &RefineParams::default());
        hessians += m.hessian_evals;
        // Given the spectrum at the start (as the hand-off test has it), the same refinement to
        // the bit, one Hessian fewer.
        let given = spectrum(disks.hessian(&x));
        let g = refine_saddle_from(&disks, &x, &follow, &RefineParams::default(), Some(given));
        assert!(
            g.x == m.x && g.energy == m.energy && g.iterations == m.iterations,
            "saddle {id}: refine_saddle_from differs"
        );
        assert_eq!(
            (g.force_evals, g.hessian_evals + 1),
            (m.force_evals, m.hessian_evals)
        );
        let ev = eigenvalues(disks.hessian(&m.x));
        eprintln!(
            "reference saddle {id}: E {e_ref:.6e} -> {:.6e} ({:+.1e}), max force {:.0e} -> {:.0e}, lowest {:.3e} -> {:.3e}",
            m.energy,
            m.energy / e_ref - 1.0,
            max_force(&disks, &x),
            m.max_force,
            vecf(&s["hessian_lowest3"])[0],
            ev[0]
        );
        assert!(
            m.converged,
            "saddle {id}: refinement did not converge ({:e})",
            m.max_force
        );
        assert_eq!(
            count_negative(&ev, tol),
            1,
            "saddle {id}: index after refinement, {:?}",
            &ev[..3]
        );
        assert!(
            same(&disks, &m.x, &x),
            "saddle {id}: refinement moved to another state"
        );
        assert!(
            (m.energy / e_ref - 1.0).abs() < 2e-4,
            "saddle {id}: energy {:e} vs {e_ref:e}",
            m.energy
        );
    }
    // Saddles 1 and 4 each have a contact that closes at the saddle: P-RFO without the try a
    // quarter step further (numerics::minimize) converges there linearly, at 5^(-5/4) per
    // Hessian, and needs 10 and 34 of the 81 Hessians in all; with it 4 and 9 of 50.
    assert!(hessians <= 55, "{hessians} Hessians for the 7 reference saddles");
}

// ---------------------------------------------------------------------------------------------
// The reference's climbs, string by string, from its own kicks.
// ---------------------------------------------------------------------------------------------

/// The reference's kick of string k (1-based): the end of the initial string.
fn reference_kick(r: &Value, x0: &[f64], k: usize) -> (usize, Vec<f64>) {
    let disk = r["setup"]["kick_particle_1based"][k - 1].as_u64().unwrap() as usize - 1;
    let theta = r["setup"]["kick_theta"][k - 1].as_f64().unwrap();
    assert_eq!(
        r["strings"][k - 1]["kick_particle_0based"].as_u64(),
        Some(disk as u64)
    );
    let mut end = x0.to_vec();
    end[2 * disk] += 0.04 * theta.cos();
    end[2 * disk + 1] += 0.04 * theta.sin();
    (disk, end)
}

/// The reference code's stopping rule: step change and climbing force both below 1e-6 (model.md
/// section 4). Its cap in this run was 1e5 steps.
fn reference_climb() -> ClimbParams {
    ClimbParams {
        step_tol: 1e-6,
        force_tol: Some(1e-6),
        max_iter: 100_000,
        ..ClimbParams::default()
    }
}

fn in_unit_box(x: &[f64]) -> bool {
    x.chunks_exact(2)
        .all(|c| (0.0..=1.0).contains(&c[0]) && (0.0..=1.0).contains(&c[1]))
}

/// The library's climbing string with the reference's kicks and stopping rule. Strings the
/// reference never truncated follow the same trajectory: same step count, the same point to
/// 1e-7. Truncations are decided by energy differences at the 1e-9 level, so strings with
/// truncations may diverge, but most still reach the same state. The 3 strings that ran into NaN
/// are stopped as soon as a disk leaves the box.
#[test]
fn reference_kicks_reproduce_the_reference_strings() {
    let r = data("reference-32-strings.json");
    let disks = HertzDisks::paper();
    let x0 = vecf(&r["start"]["coords"]);
    let t0 = Instant::now();
    let runs: Vec<_> = (1..=32usize)
        .into_par_iter()
        .map(|k| {
            let (_, end) = reference_kick(&r, &x0, k);
            let mut no_hand_off = |_: &[f64], _: &[f64], _: f64| false;
            climb(
                &disks,
                &x0,
                &end,
                &reference_climb(),
                &in_unit_box,
                0,
                &mut no_hand_off,
            )
        })
        .collect();
    let mut same_state = 0;
    let mut converged_ref = 0;
    for (k, run) in (1..=32usize).zip(&runs) {
        let s = &r["strings"][k - 1];
        let flag = s["exitflag"].as_u64().unwrap();
        let steps = s["steps"].as_u64().unwrap();
        let truncations = s["truncations"].as_u64().unwrap();
        let mut line = format!(
            "string {k:>2}: reference flag {flag} steps {steps:>5} truncations {truncations:>2} | ours {:?} after {} (truncations {})",
            run.stop, run.iterations, run.truncations
        );
        if flag == 0 {
            assert!(
                matches!(run.stop, StringStop::LeftDomain | StringStop::NonFinite),
                "string {k}: the reference ran into NaN, ours {:?}",
                run.stop
            );
        } else {
            converged_ref += 1;
        }
        if run.stop == StringStop::Converged && flag != 0 {
            let x = run.images.image(run.images.len() - 1);
            let y = vecf(&s["saddle_coords"]);
            let d2 = Identity::max_displacement2(x, &y);
            let is_same = same(&disks, x, &y);
            same_state += is_same as usize;
            line += &format!(" | max displacement^2 {d2:.1e}, same {is_same}");
            if truncations == 0 && steps > 1 {
                assert!(
                    d2 < 1e-12,
                    "string {k}: untruncated climb ends {d2:e} away from the reference"
                );
                assert!(
                    run.iterations.abs_diff(steps) <= 1,
                    "string {k}: {} steps vs {steps}",
                    run.iterations
                );
            }
        } else if truncations == 0 && steps > 1 && flag != 0 && run.stop != StringStop::TruncatedToNothing {
            // (TruncatedToNothing here is `bug_rattler_kick_is_cut_to_nothing_by_roundoff`.)
            panic!(
                "string {k}: the reference converged without truncation, ours {:?}",
                run.stop
            );
        }
        eprintln!("{line}");
    }
    eprintln!(
        "{same_state} of {converged_ref} converged reference strings reproduced (same state), {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    assert!(
        same_state >= 20,
        "only {same_state} of {converged_ref} reference strings reproduced"
    );
}

/// BUG (src/numerics/string.rs, `climb`, the monotonicity cut): reference strings 4 and 18 kick
/// disk 13, a rattler of the start with one residual contact. Moving it lowers the energy by
/// 6.8e-21 (2 ulp of 2.39e-5), and the strict `energies[j] < energies[j - 1]` at `j == 1` ends
/// the string at once as `TruncatedToNothing`. model.md section 4 (and the reference, which
/// ignores decreases above -1e-9 and never cuts at the first two images): such a string
/// "converges at once to an index-0 point". String 32 (the reference: converged, no truncation)
/// is cut to nothing the same way after 24,187 steps, E(image 1) - E(image 0) = -4.7e-20, image 1
/// differing from the start only by the free motion of rattler 13. The same cut ends 22-34 of 128
/// paper-mode strings from this minimum, e.g. 16 of 48 kick angles of disk 14.
#[test]
fn regression_rattler_kick_is_cut_to_nothing_by_roundoff() {
    let r = data("reference-32-strings.json");
    let disks = HertzDisks::paper();
    let x0 = vecf(&r["start"]["coords"]);
    let mut problems = Vec::new();
    for k in [4usize, 18, 32] {
        let (disk, end) = reference_kick(&r, &x0, k);
        assert_eq!(
            rattlers(&disks, &x0)[disk],
            k != 32,
            "strings 4 and 18 kick a rattler"
        );
        let mut no = |_: &[f64], _: &[f64], _: f64| false;
        let run = climb(&disks, &x0, &end, &reference_climb(), &in_unit_box, 0, &mut no);
        let de = disks.energy(run.images.image(1)) - disks.energy(&x0);
        eprintln!(
            "string {k}: {:?} after {} iterations, E(image 1) - E(image 0) = {de:e}",
            run.stop, run.iterations
        );
        if run.stop != StringStop::Converged {
            problems.push(format!("string {k}: {:?} (energy difference {de:e})", run.stop));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("; "));
}

// ---------------------------------------------------------------------------------------------
// Regression: run_string + connect re-find the reference's saddles and far minima.
// ---------------------------------------------------------------------------------------------

/// Our saddle matches reference saddle `k` when it is the same state (model.md section 3, each
/// with its own rattlers) and its energy is within 2e-4 (the reference's precision, see
/// `reference_saddles_refine_to_index_1`). The energy is needed: reference saddles 1 and 7 are the
/// same state by the identity rule (they differ only in disks 1, 17 and 18, rattlers at both), at
/// energies 10 % apart.
fn match_reference(
    disks: &HertzDisks,
    refs: &[(Vec<f64>, Vec<bool>, f64)],
    x: &[f64],
    e: f64,
) -> Option<usize> {
    let rx = rattlers(disks, x);
    refs.iter()
        .position(|(y, ry, ey)| Identity::default().same(disks, x, &rx, y, ry) && (e / ey - 1.0).abs() < 2e-4)
}

/// Strings from the reference minimum, in parallel; the first string to reach each reference
/// saddle is connected. Returns (reference saddle index, attempt, connection) per saddle found.
fn refind(
    method: Method,
    strings: u64,
    seed: u64,
) -> Vec<(usize, StringAttempt, hydra_batch::explore::Connection)> {
    let r = data("reference-32-strings.json");
    let disks = HertzDisks::paper();
    let start = start_minimum(&disks);
    let p = SearchParams::for_method(method);
    let refs: Vec<(Vec<f64>, Vec<bool>, f64)> = r["saddles"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            let x = vecf(&s["coords"]);
            let ra = rattlers(&disks, &x);
            (x, ra, s["energy"].as_f64().unwrap())
        })
        .collect();
    let t0 = Instant::now();
    let attempts: Vec<StringAttempt> = StringSlot::all(seed, 0, strings)
        .into_par_iter()
        .map(|slot| run_string(&disks, &start, &p, slot))
        .collect();
    let climb_seconds = t0.elapsed().as_secs_f64();
    let mut first: Vec<Option<usize>> = vec![None; refs.len()];
    let mut other = Vec::new();
    for (k, a) in attempts.iter().enumerate() {
        if a.outcome != Outcome::Saddle {
            continue;
        }
        let s = a.saddle.as_ref().unwrap();
        match match_reference(&disks, &refs, &s.coords, s.energy) {
            Some(i) => {
                first[i].get_or_insert(k);
            }
            None => other.push(format!("{:.5e}", s.energy)),
        }
    }
    let found: Vec<(usize, usize)> = first
        .iter()
        .enumerate()
        .filter_map(|(i, k)| k.map(|k| (i, k)))
        .collect();
    let conns: Vec<_> = found
        .par_iter()
        .map(|&(_, k)| connect(&disks, &start, &attempts[k], &p).expect("a saddle connects"))
        .collect();
    let mut counts = std::collections::BTreeMap::new();
    for a in &attempts {
        *counts.entry(a.outcome.as_str()).or_insert(0) += 1;
    }
    eprintln!(
        "{method:?}, {strings} strings, seed {seed}: {counts:?}; climbing {climb_seconds:.1} s, total {:.1} s; reference saddles found {:?}; saddles not in the reference at E {:?}",
        t0.elapsed().as_secs_f64(),
        found.iter().map(|f| f.0 + 1).collect::<Vec<_>>(),
        other
    );
    found
        .into_iter()
        .zip(conns)
        .map(|((i, k), c)| (i, attempts[k].clone(), c))
        .collect()
}

/// Checks of the saddles re-found against the reference's, with its far minima. Where our far
/// minimum cannot match the reference's, the reason is known:
/// - saddle 3: the reference's point is a creeping, unconverged climb (lowest eigenvalue -1.9e-4
///   at max force 1e-6) whose rattler 11 sits 0.03 from the stationary point; its far minimum is
///   the same state as ours, 1.2 % lower in energy (rattler contacts).
/// - saddle 4: the far minimum is marginal (the reference: not jammed, lowest non-rattler
///   eigenvalue -3e-6, E 2.8e-11); both energies must be tiny (below 1e-8).
/// - saddle 6: the reference's descent had two maxima and its one-transition cut re-interpolated
///   the wrong images (model.md section 5), ending at the start. Ours must end at a minimum that
///   is not the start, below the saddle.
fn check_refound(method: Method, found: &[(usize, StringAttempt, hydra_batch::explore::Connection)]) {
    let r = data("reference-32-strings.json");
    let disks = HertzDisks::paper();
    let start = start_minimum(&disks);
    let refs = r["saddles"].as_array().unwrap();
    for (i, a, c) in found {
        let rs = &refs[*i];
        let s = a.saddle.as_ref().unwrap();
        let e_ref = rs["energy"].as_f64().unwrap();
        let far_ref = vecf(&rs["far_minimum"]["coords"]);
        let e_far_ref = rs["far_minimum"]["energy"].as_f64().unwrap();
        let far_same = same(&disks, &c.far.coords, &far_ref);
        eprintln!(
            "  reference saddle {} (E {e_ref:.6e}) by string {}: E {:.6e} ({:+.1e}), far minimum E {:.6e} vs {e_far_ref:.6e} ({:+.1e}), same state {far_same}, {:?}, near is start {}",
            i + 1,
            a.string,
            s.energy,
            s.energy / e_ref - 1.0,
            c.far.energy,
            c.far.energy / e_far_ref - 1.0,
            c.far.label(),
            c.near_is_start
        );
        assert!(
            s.max_force < 1e-12 && s.index == 1,
            "{method:?}: saddle {}",
            i + 1
        );
        assert!(
            c.near_is_start,
            "{method:?}: saddle {}: the near side is not the start",
            i + 1
        );
        assert!(
            c.far.energy < s.energy,
            "{method:?}: saddle {}: far minimum above the saddle",
            i + 1
        );
        let far_tol = match method {
            // The 60-image descent stops at a step of 1e-7 (max force about 1e-6, the reference's
            // 1e-7): energies agree to about 1e-5.
            Method::Paper => 1e-4,
            Method::Fast => 1e-5,
        };
        match i + 1 {
            3 => {
                assert!(far_same, "{method:?}: saddle 3: far minimum");
                assert!(
                    (c.far.energy / e_far_ref - 1.0).abs() < 2e-2,
                    "{method:?}: saddle 3: far energy"
                );
            }
            4 => {
                // Not compared by state: the descent creeps along the marginal modes, so where it
                // stops depends on the last digits of the saddle.
                assert!(
                    c.far.energy < 1e-8 && e_far_ref < 1e-8,
                    "{method:?}: saddle 4: far energy"
                );
            }
            6 => {
                assert!(
                    !same(&disks, &c.far.coords, &start.coords),
                    "{method:?}: saddle 6: far minimum is the start"
                );
            }
            k => {
                assert!(far_same, "{method:?}: saddle {k}: far minimum is another state");
                assert!(
                    (c.far.energy / e_far_ref - 1.0).abs() < far_tol,
                    "{method:?}: saddle {k}: far energy {:e} vs {e_far_ref:e}",
                    c.far.energy
                );
            }
        }
    }
}

/// Paper mode (30-image climbs to the paper's 1e-7, P-RFO verification, 60-image descents) and
/// fast mode re-find several of the 7 reference saddles with 32 strings each, within about 12 s
/// on 2 cores. Kicks come from another generator than the reference's, so strings do not match
/// one by one.
#[test]
fn paper_and_fast_mode_refind_reference_saddles() {
    let paper = refind(Method::Paper, 32, 1);
    check_refound(Method::Paper, &paper);
    assert!(
        paper.len() >= 3,
        "paper mode re-found only {} reference saddles",
        paper.len()
    );
    let fast = refind(Method::Fast, 32, 1);
    check_refound(Method::Fast, &fast);
    assert!(
        fast.len() >= 4,
        "fast mode re-found only {} reference saddles",
        fast.len()
    );
}

/// All 7 reference saddles in both modes with the paper's 128 strings per minimum. Takes about
/// 30-60 s on 2 cores: `cargo test --test reference -- --ignored --nocapture`.
///
/// The seeds are chosen: saddle 5 is reached only by kicks of disk 14 (in the corner) at angles
/// of about 5.3-5.9 rad, 0.5 % of paper-mode strings; 512 paper strings of seeds 1-4 held none
/// such kick. Seed 12 has two (strings 2 and 21). Fast mode's kicks are stratified over the
/// non-rattlers, so they differ: seed 1 misses saddle 5 there (it reached it with independent
/// kicks), seeds 2, 3 and 4 reach it.
#[test]
#[ignore]
fn all_reference_saddles_with_128_strings() {
    for (method, seed) in [(Method::Paper, 12), (Method::Fast, 2)] {
        let found = refind(method, 128, seed);
        check_refound(method, &found);
        let ids: Vec<usize> = found.iter().map(|f| f.0 + 1).collect();
        assert_eq!(
            ids.len(),
            7,
            "{method:?}: found reference saddles {ids:?} of 1..=7"
        );
    }
}

/// Fast mode's refinement may take 2 steps that raise |g| (`refine.uphill_steps`): from the
/// reference minimum, 32 strings with and without them. With them the hand-off refinements that
/// the monotone rule gave up on succeed, so the strings cost fewer Hessians; every saddle is
/// still refined to a max force below 1e-12 with index 1, and most strings end where they end
/// without them. Since the hand-off waits for a max force of 1e-5 (session 18) the strings climb
/// closer before they hand off, and these 32 take 316 -> 203 Hessians but 2.7% more force
/// evaluations (on the tuning minima of `examples/tune.rs`, 16 seeds, 5% fewer: 25.2M against
/// 26.4M): the evaluations may grow by at most 5%.
#[test]
fn uphill_steps_rescue_hand_off_refinements() {
    let with = SearchParams::fast();
    assert_eq!(with.refine.uphill_steps, 2);
    let mut without = with;
    without.refine.uphill_steps = 0;
    let c = compare_strings(&without, &with);
    assert!(c.hessians.1 < c.hessians.0, "Hessians {:?}", c.hessians);
    assert!(
        (c.evals.1 as f64) < 1.05 * c.evals.0 as f64,
        "evaluations {:?}",
        c.evals
    );
    assert!(c.same_end >= 28, "only {} of 32 strings end alike", c.same_end);
    assert!(c.verified >= 24, "only {} of 32 strings verified", c.verified);
}

/// Two parameter sets on the same 32 strings from the reference minimum.
struct Comparison {
    /// Strings with the same outcome and, if any, the same saddle under both.
    same_end: usize,
    /// Strings verified under the second set.
    verified: usize,
    /// Strings with a saddle under both sets at the same coordinates to the bit.
    identical: usize,
    hessians: (u64, u64),
    evals: (u64, u64),
}

/// The first 32 strings from the reference minimum under `a` and under `b`, after checking that
/// every saddle `b` verifies has a max force below 1e-12 and index 1.
fn compare_strings(a: &SearchParams, b: &SearchParams) -> Comparison {
    let disks = HertzDisks::paper();
    let start = start_minimum(&disks);
    let pairs: Vec<(StringAttempt, StringAttempt)> = StringSlot::all(1, 0, 32)
        .into_par_iter()
        .map(|slot| {
            (
                run_string(&disks, &start, a, slot),
                run_string(&disks, &start, b, slot),
            )
        })
        .collect();
    let (mut same_end, mut verified, mut identical) = (0, 0, 0);
    for (x, y) in &pairs {
        if let (Outcome::Saddle, Some(s)) = (y.outcome, &y.saddle) {
            assert!(s.max_force < 1e-12 && s.index == 1, "string {}", y.string);
            verified += 1;
        }
        let end = |t: &StringAttempt| t.saddle.as_ref().map(|s| s.coords.clone());
        identical += usize::from(matches!((end(x), end(y)), (Some(p), Some(q)) if p == q));
        let agree = match (end(x), end(y)) {
            (Some(p), Some(q)) => same(&disks, &p, &q),
            (None, None) => true,
            _ => false,
        } && x.outcome == y.outcome;
        same_end += usize::from(agree);
    }
    let sum = |f: &dyn Fn(&(StringAttempt, StringAttempt)) -> u64| pairs.iter().map(f).sum::<u64>();
    let c = Comparison {
        same_end,
        verified,
        identical,
        hessians: (sum(&|p| p.0.hessian_evals), sum(&|p| p.1.hessian_evals)),
        evals: (sum(&|p| p.0.force_evals), sum(&|p| p.1.force_evals)),
    };
    eprintln!(
        "32 strings: Hessians {} -> {}, evaluations {} -> {}, {same_end} end alike, {verified} verified, {identical} to the bit",
        c.hessians.0, c.hessians.1, c.evals.0, c.evals.1
    );
    c
}

/// Fast mode's refinement takes Newton steps (a Bunch-Kaufman solve, a sixth of a
/// decomposition's cost at 19 disks) once P-RFO is in its quadratic regime (`refine.newton_tail`):
/// from the reference minimum, 32 strings with and without. Every saddle is still refined to a
/// max force below 1e-12 with index 1, every string ends where it ends without the tail, and the
/// Hessians and evaluations grow by less than 1%. Some saddles differ in their last bits (the tail
/// was taken: without it the code is the same, to the bit).
#[test]
fn newton_tail_ends_strings_where_p_rfo_does() {
    let with = SearchParams::fast();
    assert!(with.refine.newton_tail);
    let mut without = with;
    without.refine.newton_tail = false;
    let c = compare_strings(&without, &with);
    assert_eq!(c.same_end, 32, "only {} of 32 strings end alike", c.same_end);
    assert!(
        c.identical < c.verified,
        "the tail was not taken: all {} saddles to the bit",
        c.identical
    );
    assert!(
        (c.hessians.1 as f64) < 1.01 * c.hessians.0 as f64,
        "Hessians {:?}",
        c.hessians
    );
    assert!(
        (c.evals.1 as f64) < 1.01 * c.evals.0 as f64,
        "evaluations {:?}",
        c.evals
    );
    assert!(c.verified >= 24, "only {} of 32 strings verified", c.verified);
}

/// Unique saddles of `strings` strings from the tradeoff benchmark's second minimum under `p`
/// (seed 1), with whether the descent from each one's near side comes back to the start.
fn near_sides(p: &SearchParams, strings: u64) -> Vec<(Vec<f64>, bool)> {
    let disks = HertzDisks::paper();
    let start = bench_common::minima(&disks, 2).remove(1);
    let attempts: Vec<StringAttempt> = StringSlot::all(1, 0, strings)
        .into_par_iter()
        .map(|slot| run_string(&disks, &start, p, slot))
        .collect();
    let mut unique: Vec<&StringAttempt> = Vec::new();
    for a in attempts.iter().filter(|a| a.outcome == Outcome::Saddle) {
        let s = a.saddle.as_ref().expect("saddle");
        assert!(s.max_force < 1e-12 && s.index == 1, "string {}", a.string);
        if !unique
            .iter()
            .any(|u| same(&disks, &u.saddle.as_ref().expect("saddle").coords, &s.coords))
        {
            unique.push(a);
        }
    }
    unique
        .par_iter()
        .filter_map(|a| {
            connect(&disks, &start, a, p)
                .map(|c| (a.saddle.as_ref().expect("saddle").coords.clone(), c.near_is_start))
        })
        .collect()
}

/// `hand_off.near_side`: a refined saddle is handed off only if the descent from its near side
/// comes back to the start. From the tradeoff benchmark's second minimum (its strings seeded as
/// minimum 0), 64 strings: without the
/// check 5 of fast mode's 19 unique saddles lead elsewhere on their near side; with it none of its
/// 14 does, and each is one of those found without it.
#[test]
fn near_side_check_keeps_saddles_that_border_the_start() {
    let on = SearchParams::fast();
    assert!(
        on.hand_off.expect("fast mode hands off").near_side,
        "fast mode's default"
    );
    let mut off = on;
    off.hand_off.as_mut().expect("fast mode hands off").near_side = false;
    let (without, with) = (near_sides(&off, 64), near_sides(&on, 64));
    let elsewhere = |v: &[(Vec<f64>, bool)]| v.iter().filter(|(_, home)| !home).count();
    eprintln!(
        "64 strings: {} unique saddles, {} lead elsewhere; with the check {} and {}",
        without.len(),
        elsewhere(&without),
        with.len(),
        elsewhere(&with)
    );
    assert!(elsewhere(&without) > 0, "the case shows no saddle to refuse");
    assert_eq!(elsewhere(&with), 0);
    let disks = HertzDisks::paper();
    assert!(with
        .iter()
        .all(|(x, _)| without.iter().any(|(y, _)| same(&disks, x, y))));
}

/// A near side that the hand-off's check followed home serves `connect` as it is: the edge is
/// the one a fresh descent gives (the check's early exit below the start's energy cannot have
/// fired on a descent that came home), and its cost, already the string's, is not counted again.
#[test]
fn the_checks_near_side_serves_the_connection_unchanged() {
    let disks = HertzDisks::paper();
    let start = bench_common::minima(&disks, 2).remove(1);
    let p = SearchParams::fast();
    let attempts: Vec<StringAttempt> = StringSlot::all(1, 0, 8)
        .into_par_iter()
        .map(|slot| run_string(&disks, &start, &p, slot))
        .collect();
    let checked: Vec<&StringAttempt> = attempts.iter().filter(|a| a.near_side.is_some()).collect();
    assert!(
        checked.len() >= 3,
        "only {} of 8 strings kept a near side",
        checked.len()
    );
    for a in checked {
        let fresh = StringAttempt {
            near_side: None,
            ..a.clone()
        };
        let (reused, again) = (
            connect(&disks, &start, a, &p).expect("a saddle connects"),
            connect(&disks, &start, &fresh, &p).expect("a saddle connects"),
        );
        let descent = &a.near_side.as_ref().expect("kept").descent;
        assert!(reused.near_is_start, "string {}", a.string);
        assert_eq!(
            (
                &reused.far,
                &reused.near,
                reused.far_converged,
                reused.one_transition_cuts
            ),
            (
                &again.far,
                &again.near,
                again.far_converged,
                again.one_transition_cuts
            ),
            "string {}",
            a.string
        );
        assert_eq!(reused.path, again.path, "string {}", a.string);
        assert_eq!(reused.path_energies, again.path_energies, "string {}", a.string);
        assert_eq!(
            (
                reused.iterations + descent.iterations,
                reused.force_evals + descent.force_evals,
                reused.hessian_evals + descent.hessian_evals
            ),
            (again.iterations, again.force_evals, again.hessian_evals),
            "string {}: the reused descent's cost",
            a.string
        );
    }
}
