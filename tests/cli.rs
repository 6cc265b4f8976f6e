//! End-to-end tests of the `hydra-batch` binary: the `minimize` -> `saddles` chain checked against
//! an independent implementation of the model (model.md section 1, written again below without
//! the library), determinism, and a table of bad inputs with their exit codes and messages.
//!
//! Run with `cargo test --test cli` (about 15 s on 2 cores). Tests named `bug_*` document bugs
//! found while writing these tests; they fail until the bug is fixed (see their comments).

// The oracle indexes coordinates and radii by one disk index, like the library.
#![allow(clippy::needless_range_loop)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

// ---------------------------------------------------------------------------------------------
// An independent implementation of the 19-disk Hertzian model (model.md section 1).
//
// Deliberately plain: all-pairs loops, `powf` for the Hertz powers, nalgebra's SymmetricEigen for
// the spectrum. Nothing here calls the library.
// ---------------------------------------------------------------------------------------------
mod oracle {
    use nalgebra::{DMatrix, SymmetricEigen};

    pub const N: usize = 19;
    pub const DIM: usize = 2 * N;

    /// 8 large disks (0.1313) then 11 small (0.0940); unit box, kappa = 1.
    pub fn radii() -> Vec<f64> {
        (0..N).map(|i| if i < 8 { 0.1313 } else { 0.0940 }).collect()
    }

    /// The wall overlaps of disk i: (coordinate index, sign of dE/dq per unit overlap, overlap).
    fn walls(x: &[f64], i: usize, r: f64) -> Vec<(usize, f64, f64)> {
        let mut out = Vec::new();
        for axis in 0..2 {
            let q = x[2 * i + axis];
            let low = r - q; // left / bottom wall: E = w^2/2, dE/dq = -w
            if low > 0.0 {
                out.push((2 * i + axis, -1.0, low));
            }
            let high = r - (1.0 - q); // right / top wall: dE/dq = +w
            if high > 0.0 {
                out.push((2 * i + axis, 1.0, high));
            }
        }
        out
    }

    /// Overlapping pairs i < j among the disks with `keep[i]`: (i, j, dx, dy, r, delta).
    fn pairs(x: &[f64], keep: &[bool]) -> Vec<(usize, usize, f64, f64, f64, f64)> {
        let rad = radii();
        let mut out = Vec::new();
        for i in 0..N {
            for j in (i + 1)..N {
                if !keep[i] || !keep[j] {
                    continue;
                }
                let dx = x[2 * i] - x[2 * j];
                let dy = x[2 * i + 1] - x[2 * j + 1];
                let r = (dx * dx + dy * dy).sqrt();
                let delta = rad[i] + rad[j] - r;
                if delta > 0.0 {
                    out.push((i, j, dx, dy, r, delta));
                }
            }
        }
        out
    }

    pub fn energy(x: &[f64]) -> f64 {
        let keep = vec![true; N];
        let rad = radii();
        let mut e = 0.0;
        for (_, _, _, _, _, delta) in pairs(x, &keep) {
            e += 4.0 / 9.0 * delta.powf(2.25);
        }
        for i in 0..N {
            for (_, _, w) in walls(x, i, rad[i]) {
                e += 0.5 * w * w;
            }
        }
        e
    }

    /// dE/dx (the force is minus this).
    pub fn gradient(x: &[f64]) -> Vec<f64> {
        let keep = vec![true; N];
        let rad = radii();
        let mut g = vec![0.0; DIM];
        for (i, j, dx, dy, r, delta) in pairs(x, &keep) {
            let f = delta.powf(1.25);
            let (ux, uy) = (dx / r, dy / r);
            g[2 * i] -= f * ux;
            g[2 * i + 1] -= f * uy;
            g[2 * j] += f * ux;
            g[2 * j + 1] += f * uy;
        }
        for i in 0..N {
            for (a, sign, w) in walls(x, i, rad[i]) {
                g[a] += sign * w;
            }
        }
        g
    }

    pub fn max_force(x: &[f64]) -> f64 {
        gradient(x).iter().fold(0.0, |m: f64, v| m.max(v.abs()))
    }

    /// The analytic Hessian of the disks with `keep[i]` (others deleted from the system), as a
    /// full DIM x DIM matrix whose rows and columns of deleted disks are zero.
    pub fn hessian_of(x: &[f64], keep: &[bool]) -> DMatrix<f64> {
        let rad = radii();
        let mut h = DMatrix::zeros(DIM, DIM);
        for (i, j, dx, dy, r, delta) in pairs(x, keep) {
            let kn = 1.25 * delta.powf(0.25);
            let t = delta.powf(1.25) / r;
            let u = [dx / r, dy / r];
            for a in 0..2 {
                for b in 0..2 {
                    let id = if a == b { 1.0 } else { 0.0 };
                    let uu = u[a] * u[b];
                    let v = kn * uu - t * (id - uu);
                    h[(2 * i + a, 2 * i + b)] += v;
                    h[(2 * j + a, 2 * j + b)] += v;
                    h[(2 * i + a, 2 * j + b)] -= v;
                    h[(2 * j + a, 2 * i + b)] -= v;
                }
            }
        }
        for i in 0..N {
            if keep[i] {
                for (a, _, _) in walls(x, i, rad[i]) {
                    h[(a, a)] += 1.0;
                }
            }
        }
        h
    }

    pub fn hessian(x: &[f64]) -> DMatrix<f64> {
        hessian_of(x, &[true; N])
    }

    pub fn eigenvalues(h: DMatrix<f64>) -> Vec<f64> {
        let mut v: Vec<f64> = SymmetricEigen::new(h).eigenvalues.iter().cloned().collect();
        v.sort_by(f64::total_cmp);
        v
    }

    /// Recursive rattler removal (model.md section 2): fewer than 3 contacts (disks and walls),
    /// recounting after each removal.
    pub fn rattlers(x: &[f64]) -> Vec<bool> {
        let rad = radii();
        let mut removed = vec![false; N];
        loop {
            let keep: Vec<bool> = removed.iter().map(|r| !r).collect();
            let mut count: Vec<usize> = (0..N).map(|i| walls(x, i, rad[i]).len()).collect();
            for (i, j, ..) in pairs(x, &keep) {
                count[i] += 1;
                count[j] += 1;
            }
            let next: Vec<usize> = (0..N).filter(|&i| !removed[i] && count[i] < 3).collect();
            if next.is_empty() {
                return removed;
            }
            for i in next {
                removed[i] = true;
            }
        }
    }

    /// model.md section 3: the same when every disk that is a non-rattler in either moved less
    /// than 1e-2 (squared displacement below 1e-4); all disks when neither has a non-rattler.
    pub fn same(a: &[f64], ra: &[bool], b: &[f64], rb: &[bool]) -> bool {
        let any = (0..N).any(|i| !ra[i] || !rb[i]);
        (0..N)
            .filter(|&i| !any || !ra[i] || !rb[i])
            .all(|i| (a[2 * i] - b[2 * i]).powi(2) + (a[2 * i + 1] - b[2 * i + 1]).powi(2) < 1e-4)
    }
}

// ---------------------------------------------------------------------------------------------
// Running the binary.
// ---------------------------------------------------------------------------------------------

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_hydra-batch"))
}

fn run(args: &[&str]) -> Output {
    let t0 = Instant::now();
    let out = bin().args(args).output().expect("the binary runs");
    eprintln!(
        "hydra-batch {} -> {:?} in {:.2} s",
        args.join(" "),
        out.status.code(),
        t0.elapsed().as_secs_f64()
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "the binary panicked: {stderr}");
    out
}

/// Run, require exit 0, parse stdout as JSON, and keep a copy in `file`.
fn run_json(args: &[&str], file: &Path) -> Value {
    let out = run(args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "hydra-batch {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(file, &out.stdout).unwrap();
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

fn path_str(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("expected a number, got {v}"))
}

fn fvec(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected an array, got {v}"))
        .iter()
        .map(f)
        .collect()
}

fn mask(indices: &Value) -> Vec<bool> {
    let mut m = vec![false; oracle::N];
    for i in indices.as_array().unwrap() {
        m[i.as_u64().unwrap() as usize] = true;
    }
    m
}

fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= abs + rel * a.abs().max(b.abs())
}

fn max_disp(a: &[f64], b: &[f64]) -> f64 {
    (0..oracle::N)
        .map(|i| ((a[2 * i] - b[2 * i]).powi(2) + (a[2 * i + 1] - b[2 * i + 1]).powi(2)).sqrt())
        .fold(0.0, f64::max)
}

/// Remove every key ending in "seconds", recursively: what is left must be bit-identical between
/// runs.
fn strip_seconds(v: &mut Value) {
    match v {
        Value::Object(m) => {
            m.retain(|k, _| !k.ends_with("seconds"));
            m.values_mut().for_each(strip_seconds);
        }
        Value::Array(a) => a.iter_mut().for_each(strip_seconds),
        _ => {}
    }
}

// ---------------------------------------------------------------------------------------------
// Checks of outputs against the oracle.
// ---------------------------------------------------------------------------------------------

/// A `minimize` output (or a far minimum of `saddles`) checked against the oracle: energy,
/// max force, rattlers, and the lowest eigenvalue of the rattler-free Hessian.
fn check_minimum(m: &Value, max_force: f64, what: &str) {
    let x = fvec(&m["coords"]);
    assert_eq!(x.len(), oracle::DIM, "{what}: coords");
    assert_eq!(fvec(&m["radii"]), oracle::radii(), "{what}: radii");
    assert_eq!(fvec(&m["box"]), vec![1.0, 1.0], "{what}: box");
    let e = oracle::energy(&x);
    assert!(
        close(f(&m["energy"]), e, 1e-12, 1e-300),
        "{what}: energy {} vs oracle {e}",
        m["energy"]
    );
    let mf = oracle::max_force(&x);
    assert!(mf < max_force, "{what}: oracle max force {mf:e} >= {max_force:e}");
    assert!(
        close(f(&m["max_force"]), mf, 1e-6, 1e-17),
        "{what}: max_force {} vs oracle {mf:e}",
        m["max_force"]
    );
    let rattlers = oracle::rattlers(&x);
    assert_eq!(
        mask(&m["rattlers"]),
        rattlers,
        "{what}: rattlers {}",
        m["rattlers"]
    );
    let label = m["label"].as_str().unwrap();
    if rattlers.iter().all(|&r| r) {
        assert_eq!(label, "floppy", "{what}");
        assert!(m["min_nonrattler_eigenvalue"].is_null(), "{what}");
    } else {
        // The Hessian of the system with the rattlers deleted: the kept rows and columns.
        let keep: Vec<bool> = rattlers.iter().map(|r| !r).collect();
        let kept: Vec<usize> = (0..oracle::DIM).filter(|&a| keep[a / 2]).collect();
        let h = oracle::hessian_of(&x, &keep)
            .select_rows(&kept)
            .select_columns(&kept);
        let lowest = oracle::eigenvalues(h)[0];
        let reported = f(&m["min_nonrattler_eigenvalue"]);
        assert!(
            close(reported, lowest, 1e-6, 1e-13),
            "{what}: min_nonrattler_eigenvalue {reported:e} vs oracle {lowest:e}"
        );
        let expected = if lowest > 1e-12 { "jammed" } else { "unstable" };
        assert_eq!(
            label, expected,
            "{what}: label for lowest non-rattler eigenvalue {lowest:e}"
        );
    }
}

/// Every saddle of a `saddles` output checked against the oracle (model.md sections 4 and 5).
/// `far_force` bounds the far minimum's max force (paper mode relaxes to a step of 1e-7 only).
fn check_saddles(
    out: &Value,
    start_coords: &[f64],
    strings: usize,
    far_force: f64,
    strict: bool,
    what: &str,
) {
    let start = &out["start"];
    assert_eq!(
        fvec(&start["coords"]),
        start_coords,
        "{what}: start coords are the input's"
    );
    let e_start = oracle::energy(start_coords);
    assert!(
        close(f(&start["energy"]), e_start, 1e-12, 0.0),
        "{what}: start energy"
    );

    // Attempts and counts are consistent.
    let attempts = out["attempts"].as_array().unwrap();
    assert_eq!(attempts.len(), strings, "{what}: one attempt per string");
    let counts = out["outcome_counts"].as_object().unwrap();
    let total: u64 = counts.values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(total as usize, strings, "{what}: outcome counts {counts:?}");
    let saddles = out["saddles"].as_array().unwrap();
    for (k, a) in attempts.iter().enumerate() {
        assert_eq!(a["string"].as_u64(), Some(k as u64), "{what}");
        let n = counts[a["outcome"].as_str().unwrap()].as_u64().unwrap();
        assert!(n >= 1, "{what}: attempt {k} outcome not counted");
        if a["outcome"] == "saddle" {
            assert_eq!(a["index"].as_u64(), Some(1), "{what}: attempt {k}");
            let id = a["saddle"].as_u64().unwrap() as usize;
            assert!(id < saddles.len(), "{what}: attempt {k} points at saddle {id}");
            let found_by: Vec<u64> = saddles[id]["found_by_strings"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect();
            assert!(
                found_by.contains(&(k as u64)),
                "{what}: attempt {k} not in found_by_strings"
            );
        }
    }
    assert!(
        saddles.len() as u64 <= counts["saddle"].as_u64().unwrap(),
        "{what}: more unique saddles than saddle outcomes"
    );

    let mut seen: Vec<(Vec<f64>, Vec<bool>)> = Vec::new();
    let mut bordering = 0;
    for (id, s) in saddles.iter().enumerate() {
        let w = format!("{what}: saddle {id}");
        let x = fvec(&s["coords"]);
        assert_eq!(x.len(), oracle::DIM, "{w}");
        assert!(
            x.iter().all(|v| (0.0..=1.0).contains(v)),
            "{w}: a centre outside the box"
        );

        // A stationary point of index 1, by the oracle.
        let e_s = oracle::energy(&x);
        let mf = oracle::max_force(&x);
        assert!(mf < 1e-10, "{w}: oracle max force {mf:e}");
        assert!(
            f(&s["max_force"]) < 1e-10,
            "{w}: reported max force {}",
            s["max_force"]
        );
        let ev = oracle::eigenvalues(oracle::hessian(&x));
        let negative = ev.iter().filter(|&&v| v < -1e-8).count();
        assert_eq!(negative, 1, "{w}: lowest eigenvalues {:?}", &ev[..4]);
        assert_eq!(s["index"].as_u64(), Some(1), "{w}");
        assert!(
            close(f(&s["negative_eigenvalue"]), ev[0], 1e-6, 1e-12),
            "{w}: negative eigenvalue {} vs {}",
            s["negative_eigenvalue"],
            ev[0]
        );
        for (k, v) in fvec(&s["lowest_eigenvalues"]).iter().enumerate() {
            assert!(
                (v - ev[k]).abs() < 1e-10,
                "{w}: lowest_eigenvalues[{k}] {v:e} vs oracle {:e}",
                ev[k]
            );
        }
        assert!(
            close(f(&s["energy"]), e_s, 1e-12, 0.0),
            "{w}: energy {} vs oracle {e_s}",
            s["energy"]
        );
        let rattlers = oracle::rattlers(&x);
        assert_eq!(mask(&s["rattlers"]), rattlers, "{w}: rattlers");

        // Unique by the identity rule.
        for (k, (y, ry)) in seen.iter().enumerate() {
            assert!(!oracle::same(&x, &rattlers, y, ry), "{w}: the same as saddle {k}");
        }
        seen.push((x.clone(), rattlers));

        // The far minimum.
        let far = &s["far_minimum"];
        assert!(far.is_object(), "{w}: no far minimum");
        check_minimum(far, far_force, &format!("{w} far minimum"));
        let xf = fvec(&far["coords"]);
        let e_far = oracle::energy(&xf);
        let evf = oracle::eigenvalues(oracle::hessian(&xf));
        // No real unstable mode at a minimum; residual rattler modes are about -f/r.
        assert!(
            evf[0] > -100.0 * far_force,
            "{w}: far minimum has eigenvalue {:e}",
            evf[0]
        );

        // Energies and barriers.
        assert!(
            e_s > e_start,
            "{w}: saddle energy {e_s:e} not above the start {e_start:e}"
        );
        assert!(
            e_s > e_far,
            "{w}: saddle energy {e_s:e} not above the far minimum {e_far:e}"
        );
        let bf = f(&s["barrier_forward"]);
        let bb = f(&s["barrier_backward"]);
        assert!(
            (bf - (e_s - e_start)).abs() <= 1e-15,
            "{w}: barrier_forward {bf:e} vs {:e}",
            e_s - e_start
        );
        assert!(
            (bb - (e_s - e_far)).abs() <= 1e-15,
            "{w}: barrier_backward {bb:e} vs {:e}",
            e_s - e_far
        );
        assert!(bf > 0.0 && bb > 0.0, "{w}: barriers {bf:e} {bb:e}");
        // The near side descends to the start for most saddles: `connect` records this and does
        // not enforce it, and a climbing string can cross a ridge (an index-2 region) to a saddle
        // that does not border the start's basin, in paper mode too (32 of its 41 unique saddles
        // on the tradeoff benchmark's minima border the start; from this test's minimum, seed 4:
        // 3 of 4). Strict: at least half of them in paper mode; in fast mode, where 68% of the
        // paper job's edges border their start (1493 of 2201), a quarter: a sample of 7 saddles
        // has fewer than half in 16% of draws, fewer than a quarter in 0.6% (binomial). Checked
        // after the loop.
        let near_is_start = s["near_is_start"].as_bool().expect("near_is_start");
        bordering += usize::from(near_is_start);
        if !near_is_start {
            eprintln!(
                "{w}: WARNING: near side descends to E {} , not to the start",
                s["near_minimum_energy"]
            );
        }
        let e_near = if near_is_start {
            e_start
        } else {
            f(&s["near_minimum_energy"])
        };
        let far_rattlers = oracle::rattlers(&xf);
        let start_rattlers = oracle::rattlers(start_coords);
        assert_eq!(
            s["far_is_start"].as_bool(),
            Some(oracle::same(&xf, &far_rattlers, start_coords, &start_rattlers)),
            "{w}: far_is_start"
        );

        // The path: one maximum, near the saddle, ends at the two minima.
        let pe = fvec(&s["path_energies"]);
        assert!(pe.len() >= 3, "{w}: path of {} images", pe.len());
        let last = pe.len() - 1;
        assert!(
            close(pe[last], e_far, 1e-12, 0.0),
            "{w}: path ends at {:e}, far minimum {e_far:e}",
            pe[last]
        );
        assert!(
            close(pe[0], e_near, 1e-6, 0.0),
            "{w}: path starts at {:e}, near minimum {e_near:e}",
            pe[0]
        );
        let top = (0..pe.len()).max_by(|&a, &b| pe[a].total_cmp(&pe[b])).unwrap();
        assert!(
            top > 0 && top < last,
            "{w}: the path's maximum is at an end ({top})"
        );
        let lower = e_near.max(e_far);
        assert!(
            pe[top] >= e_s - 0.05 * (e_s - lower),
            "{w}: path maximum {:e} far below the saddle {e_s:e}",
            pe[top]
        );
        // Maxima that stand out by more than a millionth of the energy range (images bunched in a
        // minimum differ by rounding only).
        let maxima = hydra_batch::explore::count_maxima(&pe, hydra_batch::explore::transition_tol(&pe));
        if strict {
            assert!(
                pe[top] <= e_s * (1.0 + 1e-9),
                "{w}: the path goes {:e} above the saddle",
                pe[top] / e_s - 1.0
            );
            assert_eq!(maxima, 1, "{w}: {maxima} maxima along the path");
        } else if pe[top] > e_s * (1.0 + 1e-9) || maxima != 1 {
            eprintln!(
                "{w}: WARNING: path maximum {:+.2e} relative to the saddle, {maxima} maxima",
                pe[top] / e_s - 1.0
            );
        }
        if let Some(path) = s["path"].as_array() {
            assert_eq!(path.len(), pe.len(), "{w}: path and path_energies");
            let images: Vec<Vec<f64>> = path.iter().map(fvec).collect();
            for (j, im) in images.iter().enumerate() {
                assert!(
                    close(oracle::energy(im), pe[j], 1e-10, 1e-300),
                    "{w}: path_energies[{j}]"
                );
            }
            assert!(
                max_disp(&images[last], &xf) < 1e-12,
                "{w}: the path does not end at the far minimum"
            );
            let nearest = (0..images.len())
                .min_by(|&a, &b| max_disp(&images[a], &x).total_cmp(&max_disp(&images[b], &x)))
                .unwrap();
            assert!(
                !strict || nearest.abs_diff(top) <= 1,
                "{w}: path maximum at {top}, image nearest the saddle {nearest}"
            );
        }
        eprintln!(
            "{w}: E {e_s:.6e} (start {e_start:.6e}, far {e_far:.6e}), lowest {:.3e} {:.3e}, max force {mf:.1e}, far max force {:.1e}, far {}",
            ev[0],
            ev[1],
            oracle::max_force(&xf),
            far["label"]
        );
    }
    assert!(
        !strict || (if what == "fast" { 4 } else { 2 }) * bordering >= saddles.len(),
        "{what}: the near side descends to the start for only {bordering} of {} saddles",
        saddles.len()
    );
}

/// `minimize --random --seed 1` (fast, the default), checked and written to `dir/min.json`.
fn random_minimum(dir: &Path) -> (PathBuf, Value) {
    let file = dir.join("min.json");
    let m = run_json(&["minimize", "--random", "--seed", "1"], &file);
    assert_eq!(m["converged"], true);
    check_minimum(&m, 1e-10, "minimize --random --seed 1");
    assert!(m["iterations"].as_u64().unwrap() > 0 && m["force_evals"].as_u64().unwrap() > 0);
    (file, m)
}

// ---------------------------------------------------------------------------------------------
// The oracle itself is checked against finite differences, so that the checks above mean
// something.
// ---------------------------------------------------------------------------------------------

#[test]
fn oracle_is_consistent_with_finite_differences() {
    // A squeezed configuration: many pair and wall contacts.
    let mut x = Vec::new();
    let mut s = 12345u64;
    for _ in 0..oracle::DIM {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        x.push(0.05 + 0.9 * ((s >> 11) as f64 / (1u64 << 53) as f64));
    }
    let g = oracle::gradient(&x);
    let h = oracle::hessian(&x);
    let eps = 1e-6;
    for a in 0..oracle::DIM {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[a] += eps;
        xm[a] -= eps;
        let fd = (oracle::energy(&xp) - oracle::energy(&xm)) / (2.0 * eps);
        assert!(
            (fd - g[a]).abs() < 1e-7 * (1.0 + g[a].abs()),
            "gradient {a}: {fd} vs {}",
            g[a]
        );
        let (gp, gm) = (oracle::gradient(&xp), oracle::gradient(&xm));
        for b in 0..oracle::DIM {
            let fd = (gp[b] - gm[b]) / (2.0 * eps);
            assert!(
                (fd - h[(b, a)]).abs() < 1e-5 * (1.0 + h[(b, a)].abs()),
                "hessian ({b},{a}): {fd} vs {}",
                h[(b, a)]
            );
        }
    }
    assert!(h.is_square() && (h.clone() - h.transpose()).amax() == 0.0);
}

// ---------------------------------------------------------------------------------------------
// 1. The chain minimize -> saddles -> far minimum -> minimize / saddles.
// ---------------------------------------------------------------------------------------------

#[test]
fn chain_fast() {
    let dir = tempfile::tempdir().unwrap();
    let (min_file, m) = random_minimum(dir.path());
    let x0 = fvec(&m["coords"]);
    let out_file = dir.path().join("saddles.json");
    let out = run_json(
        &[
            "saddles",
            "--from",
            path_str(&min_file),
            "--strings",
            "8",
            "--seed",
            "1",
            "--method",
            "fast",
        ],
        &out_file,
    );
    let saddles = out["saddles"].as_array().unwrap();
    assert!(
        !saddles.is_empty(),
        "fast mode found no saddle in 8 strings: {}",
        out["outcome_counts"]
    );
    check_saddles(&out, &x0, 8, 1e-10, true, "fast");

    // The far minimum of the first saddle, fed back through a JSON pointer.
    let far = &saddles[0]["far_minimum"];
    let spec = format!("{}#/saddles/0/far_minimum", path_str(&out_file));
    let again = run_json(&["minimize", "--from", &spec], &dir.path().join("far-min.json"));
    check_minimum(&again, 1e-10, "minimize --from far_minimum");
    assert!(
        close(f(&again["energy"]), f(&far["energy"]), 1e-9, 0.0),
        "re-minimising the far minimum changed its energy"
    );
    assert!(
        max_disp(&fvec(&again["coords"]), &fvec(&far["coords"])) < 1e-6,
        "re-minimising the far minimum moved it"
    );
    let from_far = run_json(
        &[
            "saddles",
            "--from",
            &spec,
            "--strings",
            "2",
            "--seed",
            "3",
            "--no-paths",
        ],
        &dir.path().join("far-saddles.json"),
    );
    assert_eq!(fvec(&from_far["start"]["coords"]), fvec(&far["coords"]));
    assert_eq!(from_far["attempts"].as_array().unwrap().len(), 2);
    for s in from_far["saddles"].as_array().unwrap() {
        assert!(s.get("path").is_none(), "--no-paths still printed a path");
        assert!(s["path_energies"].is_array());
    }
    check_saddles(
        &from_far,
        &fvec(&far["coords"]),
        2,
        1e-10,
        false,
        "fast from the far minimum",
    );
}

#[test]
fn chain_paper() {
    // Paper-mode strings from the (fast, polished) random minimum. Paper mode from a paper-mode
    // minimum finds nothing at all: see `bug_paper_strings_from_paper_minimum_truncate_to_nothing`.
    let dir = tempfile::tempdir().unwrap();
    let (min_file, m) = random_minimum(dir.path());
    let x0 = fvec(&m["coords"]);
    let out_file = dir.path().join("saddles.json");
    let out = run_json(
        &[
            "saddles",
            "--from",
            path_str(&min_file),
            "--strings",
            "8",
            "--seed",
            "1",
            "--method",
            "paper",
        ],
        &out_file,
    );
    assert!(
        !out["saddles"].as_array().unwrap().is_empty(),
        "paper mode found no saddle: {}",
        out["outcome_counts"]
    );
    for a in out["attempts"].as_array().unwrap() {
        // A converged paper-mode string records the reference code's index count.
        if a["outcome"] == "saddle" || a["outcome"] == "wrong_index" {
            assert!(a["index_reference"].is_u64(), "no index_reference: {a}");
        }
    }
    // The 60-image descent stops at a step of 1e-7 (max force about 1e-6).
    check_saddles(&out, &x0, 8, 1e-5, true, "paper");
    for s in out["saddles"].as_array().unwrap() {
        assert_eq!(
            s["path_energies"].as_array().unwrap().len(),
            60,
            "paper mode: 60 images"
        );
    }
    let spec = format!("{}#/saddles/0/far_minimum", path_str(&out_file));
    let again = run_json(
        &["minimize", "--from", &spec, "--method", "paper"],
        &dir.path().join("far.json"),
    );
    check_minimum(&again, 1e-7, "minimize --method paper --from far_minimum");
    let from_far = run_json(
        &[
            "saddles",
            "--from",
            &spec,
            "--strings",
            "1",
            "--method",
            "fast",
            "--no-paths",
        ],
        &dir.path().join("far-saddles.json"),
    );
    assert_eq!(
        fvec(&from_far["start"]["coords"]),
        fvec(&out["saddles"][0]["far_minimum"]["coords"])
    );
}

// ---------------------------------------------------------------------------------------------
// 2. Determinism.
// ---------------------------------------------------------------------------------------------

#[test]
fn determinism_same_command_and_thread_counts() {
    let dir = tempfile::tempdir().unwrap();
    let (min_file, _) = random_minimum(dir.path());
    let from = path_str(&min_file);
    let base = ["saddles", "--from", from, "--seed", "7"];
    let go = |extra: &[&str], name: &str| -> Value {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        let mut v = run_json(&args, &dir.path().join(name));
        strip_seconds(&mut v);
        v
    };
    let a = go(&["--strings", "8"], "a.json");
    let b = go(&["--strings", "8"], "b.json");
    assert!(a == b, "two runs of the same command differ");
    let t1 = go(&["--strings", "8", "--threads", "1"], "t1.json");
    let t2 = go(&["--strings", "8", "--threads", "2"], "t2.json");
    assert!(t1 == t2, "--threads 1 and --threads 2 differ");
    assert!(a == t1, "default threads and --threads 1 differ");
    assert!(
        !a["saddles"].as_array().unwrap().is_empty(),
        "nothing to compare: {}",
        a["outcome_counts"]
    );

    // Paper mode too (fewer strings: it is slower).
    let p1 = go(
        &[
            "--method",
            "paper",
            "--strings",
            "4",
            "--threads",
            "1",
            "--no-paths",
        ],
        "p1.json",
    );
    let p2 = go(
        &[
            "--method",
            "paper",
            "--strings",
            "4",
            "--threads",
            "2",
            "--no-paths",
        ],
        "p2.json",
    );
    assert!(p1 == p2, "paper mode: --threads 1 and --threads 2 differ");

    // And minimize.
    let m1 = run(&["minimize", "--random", "--seed", "4", "--method", "paper"]);
    let m2 = run(&["minimize", "--random", "--seed", "4", "--method", "paper"]);
    let parse = |o: &Output| {
        let mut v: Value = serde_json::from_slice(&o.stdout).unwrap();
        strip_seconds(&mut v);
        v
    };
    assert_eq!(parse(&m1), parse(&m2));
}

// ---------------------------------------------------------------------------------------------
// 3. Bad input: exit code, message, nothing on stdout, no panic.
// ---------------------------------------------------------------------------------------------

/// A configuration that is nowhere near a minimum: every centre uniform in [0.1, 0.9].
fn random_coords(seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..oracle::DIM)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            0.1 + 0.8 * ((s >> 11) as f64 / (1u64 << 53) as f64)
        })
        .collect()
}

#[test]
fn bad_input_table() {
    let dir = tempfile::tempdir().unwrap();
    let (min_file, m) = random_minimum(dir.path());
    let min = path_str(&min_file).to_string();
    let c = fvec(&m["coords"]);
    let radii = oracle::radii();
    let write = |name: &str, text: String| -> String {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let obj = |v: Value| v.to_string();
    let list = |first: &str| -> String {
        let rest: Vec<String> = c[1..].iter().map(|v| format!("{v:?}")).collect();
        format!("{{\"coords\": [{first}, {}]}}", rest.join(", "))
    };
    let full = std::fs::read_to_string(&min_file).unwrap();
    let mut outside = c.clone();
    outside[0] = 1.5;
    let mut below = c.clone();
    below[3] = -0.01;
    let mut neg_radius = radii.clone();
    neg_radius[0] = -0.1;

    let missing = dir.path().join("nope.json").to_str().unwrap().to_string();
    let not_json = write("not.json", "hello".into());
    let empty = write("empty.json", String::new());
    let truncated = write("trunc.json", full[..full.len() / 2].to_string());
    let array = write("array.json", "[1, 2, 3]".into());
    let no_coords = write("nocoords.json", obj(serde_json::json!({ "radii": radii })));
    let coords_number = write("coordsnum.json", "{\"coords\": 5}".into());
    let short = write("short.json", obj(serde_json::json!({ "coords": c[..37] })));
    let longer: Vec<f64> = c.iter().copied().chain([0.5, 0.5]).collect();
    let long = write("long.json", obj(serde_json::json!({ "coords": longer })));
    let null = write("null.json", list("null"));
    let string = write("string.json", list("\"0.5\""));
    let nan = write("nan.json", list("NaN"));
    let inf = write("inf.json", list("Infinity"));
    let huge = write("huge.json", list("1e999"));
    let outside = write("outside.json", obj(serde_json::json!({ "coords": outside })));
    let below = write("below.json", obj(serde_json::json!({ "coords": below })));
    let neg_radius = write(
        "negr.json",
        obj(serde_json::json!({ "coords": c, "radii": neg_radius })),
    );
    let few_radii = write(
        "fewr.json",
        obj(serde_json::json!({ "coords": c, "radii": radii[..18] })),
    );
    let str_radii = write(
        "strr.json",
        obj(serde_json::json!({ "coords": c, "radii": "big" })),
    );
    let misspelt = write(
        "radius.json",
        obj(serde_json::json!({ "coords": c, "radius": radii })),
    );
    let zero_box = write(
        "box0.json",
        obj(serde_json::json!({ "coords": c, "box": [0.0, 1.0] })),
    );
    let too_many = write(
        "big.json",
        obj(serde_json::json!({ "coords": vec![0.5; 2 * 4097], "radii": vec![0.001; 4097] })),
    );
    let random = write(
        "random.json",
        obj(serde_json::json!({ "coords": random_coords(5) })),
    );
    let dir_path = dir.path().to_str().unwrap().to_string();
    let bad_pointer = format!("{min}#/saddles/0/far_minimum");
    let pointer_to_array = format!("{min}#/coords");

    // (arguments, exit code, substring of stderr (lowercase), whether the message is ours)
    let file_cases: Vec<(&str, &str, &str)> = vec![
        ("file not found", &missing, "cannot read"),
        ("a directory", &dir_path, "cannot read"),
        ("not JSON", &not_json, "not valid json"),
        ("empty file", &empty, "not valid json"),
        ("truncated JSON", &truncated, "not valid json"),
        ("JSON array", &array, "expected a json object"),
        ("missing coords", &no_coords, "coords"),
        ("coords not an array", &coords_number, "invalid type"),
        ("coords too short", &short, "coords has 37 numbers"),
        ("coords too long", &long, "coords has 40 numbers"),
        ("null in coords", &null, "coords[0] is null"),
        ("string in coords", &string, "coords[0] is \"0.5\""),
        ("NaN token", &nan, "not valid json"),
        ("Infinity token", &inf, "not valid json"),
        ("1e999 overflows", &huge, "out of range"),
        ("disk outside the box", &outside, "outside the box"),
        ("negative coordinate", &below, "disk 1 at"),
        (
            "negative radius",
            &neg_radius,
            "radius 0 must be finite and positive",
        ),
        ("radii count", &few_radii, "system of 18 disks needs 36"),
        ("radii not an array", &str_radii, "invalid type"),
        ("zero box side", &zero_box, "box side lx"),
        (
            "4097 disks",
            &too_many,
            "at most 4096 disks (every Hessian is a dense 2N x 2N matrix), got 4097",
        ),
        (
            "misspelt radii",
            &misspelt,
            "unknown key \"radius\": did you mean \"radii\"?",
        ),
        (
            "JSON pointer to nothing",
            &bad_pointer,
            "no value at json pointer /saddles/0/far_minimum",
        ),
        (
            "JSON pointer to an array",
            &pointer_to_array,
            "expected a json object",
        ),
    ];
    let mut cases: Vec<(String, Vec<String>, i32, String)> = Vec::new();
    for (name, file, msg) in &file_cases {
        for cmd in ["minimize", "saddles"] {
            cases.push((
                format!("{cmd}: {name}"),
                vec![cmd.into(), "--from".into(), file.to_string()],
                2,
                msg.to_string(),
            ));
        }
    }
    let s = |v: &[&str]| v.iter().map(|a| a.to_string()).collect::<Vec<_>>();
    let more: Vec<(&str, Vec<String>, i32, &str)> = vec![
        (
            "--strings 0",
            s(&["saddles", "--from", &min, "--strings", "0"]),
            2,
            "invalid value '0' for '--strings",
        ),
        (
            "--strings 10^12",
            s(&["saddles", "--from", &min, "--strings", "1000000000000"]),
            2,
            "invalid value '1000000000000' for '--strings",
        ),
        (
            "--strings -1",
            s(&["saddles", "--from", &min, "--strings", "-1"]),
            2,
            "unexpected argument '-1'",
        ),
        (
            "--strings abc",
            s(&["saddles", "--from", &min, "--strings", "abc"]),
            2,
            "invalid value 'abc'",
        ),
        (
            "--nu 0.5",
            s(&["saddles", "--from", &min, "--nu", "0.5"]),
            2,
            "--nu must be a number above 1, got 0.5",
        ),
        (
            "--nu 1",
            s(&["saddles", "--from", &min, "--nu", "1"]),
            2,
            "--nu must be a number above 1",
        ),
        (
            "--nu NaN",
            s(&["saddles", "--from", &min, "--nu", "NaN"]),
            2,
            "--nu must be a number above 1",
        ),
        (
            "--nu inf",
            s(&["saddles", "--from", &min, "--nu", "inf"]),
            2,
            "--nu must be a number above 1",
        ),
        (
            "--images 2",
            s(&["saddles", "--from", &min, "--images", "2"]),
            2,
            "--images must be at least 3",
        ),
        (
            "--images beyond memory",
            s(&["saddles", "--from", &min, "--images", "1000000000"]),
            2,
            "--images must be at most 220752 for 19 disks",
        ),
        (
            "--strings x --images beyond memory",
            s(&[
                "saddles",
                "--from",
                &min,
                "--strings",
                "1000000",
                "--images",
                "1000",
            ]),
            2,
            "--strings must be at most 7064 with 1000 images for 19 disks",
        ),
        (
            "--threads 0",
            s(&["saddles", "--from", &min, "--threads", "0"]),
            2,
            "--threads",
        ),
        (
            "--method bogus",
            s(&["saddles", "--from", &min, "--method", "bogus"]),
            2,
            "possible values: paper, fast",
        ),
        (
            "--random with --from",
            s(&["minimize", "--random", "--from", &min]),
            2,
            "cannot be used with",
        ),
        (
            "neither --random nor --from",
            s(&["minimize"]),
            2,
            "<--random|--from <file>>",
        ),
        (
            "--max-iter 0",
            s(&["saddles", "--from", &min, "--max-iter", "0"]),
            2,
            "invalid value '0' for '--max-iter",
        ),
        (
            "--log bogus",
            s(&["--log", "bogus", "minimize", "--random"]),
            2,
            "possible values: error, warn, info, debug, trace",
        ),
        (
            "--log after the subcommand",
            s(&["minimize", "--random", "--log", "deubg"]),
            2,
            "invalid value 'deubg' for '--log",
        ),
        (
            "saddles without --from",
            s(&["saddles"]),
            2,
            "required arguments were not provided",
        ),
        (
            "unknown flag (minimize)",
            s(&["minimize", "--random", "--bogus"]),
            2,
            "unexpected argument '--bogus'",
        ),
        (
            "unknown flag (saddles)",
            s(&["saddles", "--from", &min, "--bogus"]),
            2,
            "unexpected argument '--bogus'",
        ),
        (
            "unknown subcommand",
            s(&["frobnicate"]),
            2,
            "unrecognized subcommand",
        ),
        (
            "--disks 1",
            s(&["minimize", "--random", "--disks", "1"]),
            2,
            "--disks must be between 2 and 4096, got 1",
        ),
        (
            "--disks 5000",
            s(&["minimize", "--random", "--disks", "5000"]),
            2,
            "--disks must be between 2 and 4096, got 5000",
        ),
        (
            "not a minimum",
            s(&["saddles", "--from", &random, "--strings", "1"]),
            2,
            "not a minimum",
        ),
    ];
    for (name, args, code, msg) in more {
        cases.push((name.to_string(), args, code, msg.to_string()));
    }

    let mut failures = Vec::new();
    for (name, args, code, msg) in &cases {
        let refs: Vec<&str> = args.iter().map(|a| a.as_str()).collect();
        let out = run(&refs);
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        let mut problems = Vec::new();
        if out.status.code() != Some(*code) {
            problems.push(format!("exit {:?}, expected {code}", out.status.code()));
        }
        if !out.stdout.is_empty() {
            problems.push(format!(
                "stdout not empty: {:?}",
                String::from_utf8_lossy(&out.stdout)
            ));
        }
        if !stderr.to_lowercase().contains(&msg.to_lowercase()) {
            problems.push(format!("stderr lacks {msg:?}"));
        }
        if stderr.contains("panicked") {
            problems.push("panicked".into());
        }
        // Our own messages are one line starting `hydra-batch: error:`; clap's start `error:`.
        let first = stderr.lines().next().unwrap_or("");
        if first.starts_with("hydra-batch: error:") {
            if stderr.trim_end().lines().count() != 1 {
                problems.push("more than one line on stderr".into());
            }
        } else if !first.starts_with("error:") {
            problems.push(format!("stderr does not start with an error line: {first:?}"));
        }
        eprintln!("{name:32} exit {:?}: {}", out.status.code(), first);
        if !problems.is_empty() {
            failures.push(format!(
                "{name} ({}): {}\n    stderr: {stderr}",
                args.join(" "),
                problems.join("; ")
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// Bugs found while writing these tests. Each fails until its bug is fixed.
// ---------------------------------------------------------------------------------------------

/// BUG: the climbing string's monotonicity check (`src/numerics/string.rs`, `climb`:
/// `(1..ns).find(|&j| energies[j] < energies[j - 1])`, cut to nothing when `j == 1`) has no
/// tolerance. From a minimum that is not converged to machine precision (here the paper
/// minimiser's output, max force 1e-7) the second image relaxes a little below the first
/// (E(image 1) - E(image 0) about -3e-15) and every string ends `truncated_to_nothing`: `minimize
/// --method paper` followed by `saddles --method paper` finds no saddle at all (8 of 8 strings),
/// exit 0. The same happens at round-off level from polished minima when the first images differ
/// from the minimum mostly by rattler motion (see `bug_truncation_at_roundoff_level`). The
/// reference code ignores decreases above -1e-9 and never cuts at the first two images.
#[test]
fn regression_paper_strings_from_paper_minimum_truncate_to_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("paper-min.json");
    let m = run_json(
        &["minimize", "--random", "--seed", "1", "--method", "paper"],
        &file,
    );
    check_minimum(&m, 1e-7, "minimize --method paper");
    let out = run_json(
        &[
            "saddles",
            "--from",
            path_str(&file),
            "--strings",
            "8",
            "--seed",
            "1",
            "--method",
            "paper",
            "--no-paths",
        ],
        &dir.path().join("s.json"),
    );
    let counts = &out["outcome_counts"];
    eprintln!("paper from paper minimum: {counts}");
    assert!(
        counts["truncated_to_nothing"].as_u64().unwrap() < 8,
        "all 8 paper-mode strings from the paper-mode minimum were truncated to nothing: {counts}"
    );
    assert!(
        !out["saddles"].as_array().unwrap().is_empty(),
        "no saddle: {counts}"
    );
}

/// BUG (same cause, library level): from the polished seed-1 minimum (max force 7e-16), paper
/// strings are cut to nothing because image 1 is 1 ulp (4e-22) below image 0: the string's first
/// images differ from the minimum mostly by the free motion of a rattler (disk 8 or 14), so their
/// energy equals the minimum's to round-off. A decrease at round-off level is not a decrease.
#[test]
fn regression_truncation_at_roundoff_level() {
    use hydra_batch::explore::{characterise, run_string, Outcome, SearchParams, StringSlot};
    use hydra_batch::model::HertzDisks;
    let dir = tempfile::tempdir().unwrap();
    let (_, m) = random_minimum(dir.path());
    let disks = HertzDisks::paper();
    let start = characterise(&disks, &fvec(&m["coords"]));
    let p = SearchParams::paper();
    let e0 = oracle::energy(&start.coords);
    let mut bad = Vec::new();
    for slot in StringSlot::all(1, 0, 8) {
        let k = slot.string;
        let a = run_string(&disks, &start, &p, slot);
        if a.outcome != Outcome::TruncatedToNothing {
            continue;
        }
        let images = a.images.as_ref().expect("the string's images");
        let e1 = oracle::energy(images.image(1));
        let moved: Vec<usize> = (0..oracle::N)
            .filter(|&i| max_disp_disk(images.image(1), &start.coords, i) > 1e-6)
            .collect();
        eprintln!(
            "string {k}: truncated to nothing after {} iterations; E(image 1) - E(image 0) = {:e} ({:.1} ulp); disks moved > 1e-6 at image 1: {moved:?}; rattlers of the start {:?}",
            a.iterations,
            e1 - e0,
            (e1 - e0) / (e0 * f64::EPSILON),
            start.jamming.rattler_indices()
        );
        // A real decrease, not round-off.
        if e1 - e0 > -1e-12 * e0 {
            bad.push(k);
        }
    }
    assert!(
        bad.is_empty(),
        "strings {bad:?} were truncated to nothing by a round-off-level decrease"
    );
}

fn max_disp_disk(a: &[f64], b: &[f64], i: usize) -> f64 {
    ((a[2 * i] - b[2 * i]).powi(2) + (a[2 * i + 1] - b[2 * i + 1]).powi(2)).sqrt()
}

/// BUG: `minimize --random` in its default (fast) mode exits 1, "the minimisation did not
/// converge", for most seeds. FIRE reaches max force 1e-7, then the Newton polish
/// (`explore::find_minimum` -> `minimize::newton(.., 1e-15, 60)`) stalls (a step that does not
/// lower max |g| in 8 halvings ends it) and its own `converged: max_force < 1e-15` becomes the
/// result's. Seeds 3, 5, 9, 10 are floppy minima (E about 1e-20, max force 1e-11 to 1e-12),
/// seeds 2, 7 stop at 3e-8 and 1e-7, so even the paper's 1e-7 criterion is not always met
/// after the polish. Exit 1 after printing the JSON; paper mode converges for the same seeds.
#[test]
fn regression_fast_minimize_fails_for_most_random_seeds() {
    let mut failed = Vec::new();
    for seed in 1..=10u64 {
        let s = seed.to_string();
        let out = run(&["minimize", "--random", "--seed", &s]);
        if out.status.code() != Some(0) {
            let v: Value = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
            failed.push(format!(
                "seed {seed}: exit {:?}, label {}, max force {}, energy {}",
                out.status.code(),
                v["label"],
                v["max_force"],
                v["energy"]
            ));
        }
    }
    assert!(
        failed.is_empty(),
        "fast minimize failed for {} of 10 seeds:\n{}",
        failed.len(),
        failed.join("\n")
    );
}

/// BUG: `--seed` and `--disks` of `minimize` are declared `requires = "random"` but are accepted
/// and silently ignored with `--from` (exit 0). Probably clap counts the `--random` flag's
/// default value `false` as present.
#[test]
fn regression_seed_without_random_is_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let (min_file, _) = random_minimum(dir.path());
    for extra in [["--seed", "3"], ["--disks", "5"]] {
        let out = run(&["minimize", "--from", path_str(&min_file), extra[0], extra[1]]);
        assert_eq!(
            out.status.code(),
            Some(2),
            "minimize --from FILE {} {} was accepted",
            extra[0],
            extra[1]
        );
    }
}

/// BUG: `saddles` accepts an index-1 saddle as the minimum to climb from: it checks only the
/// max force (`START_MAX_FORCE`, src/cli/oneshot.rs). The saddle below is even labelled "jammed",
/// because its unstable mode is carried by disks that are rattlers at the saddle (model.md
/// section 4), so only the full Hessian shows it is not a minimum.
#[test]
fn regression_saddles_accepts_a_saddle_as_start() {
    let dir = tempfile::tempdir().unwrap();
    let (min_file, _) = random_minimum(dir.path());
    let out_file = dir.path().join("s.json");
    let out = run_json(
        &[
            "saddles",
            "--from",
            path_str(&min_file),
            "--strings",
            "8",
            "--seed",
            "1",
            "--no-paths",
        ],
        &out_file,
    );
    let saddles = out["saddles"].as_array().unwrap();
    assert!(!saddles.is_empty());
    let x = fvec(&saddles[0]["coords"]);
    assert!(
        oracle::eigenvalues(oracle::hessian(&x))[0] < -1e-4,
        "saddle 0 has a negative mode"
    );
    let spec = format!("{}#/saddles/0", path_str(&out_file));
    let again = run(&["saddles", "--from", &spec, "--strings", "1", "--no-paths"]);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert_eq!(
        again.status.code(),
        Some(2),
        "a saddle was accepted as the start; stderr: {stderr}"
    );
    assert!(stderr.contains("not a minimum"), "{stderr}");
}

/// Regression (fast mode, `explore::connect`): the descents started from `saddle +- push v` with
/// `push = 0.01` and `v` the unit unstable mode, without checking that these points are below
/// the saddle. Saddles found by strings can sit where a contact is about to form: then the
/// quadratic model holds only within about 1e-9, and one of the pushed points is far above the
/// saddle (one found here rises 44% at 0.01). The "near" descent then ended at another minimum
/// (near_is_start false, so the recorded edge start -> far was not an edge of the landscape), and
/// the reported path rose above the saddle. Now the push shrinks until it goes downhill. Case: from
/// the far minimum of saddle 5 of the seed-1 chain, the strings of seed 3, with the paper's iid
/// kicks (the case was found before fast mode's kicks were stratified). Until session 19 it was
/// saddle 0's: since P-RFO's Newton tail that saddle comes out 1 ulp away, where a contact just
/// touches on both sides of its unstable mode, so that neither descent goes below it and it has
/// no edge (and no far minimum).
#[test]
fn regression_fast_connect_pushes_uphill() {
    let dir = tempfile::tempdir().unwrap();
    let (min_file, _) = random_minimum(dir.path());
    let out_file = dir.path().join("s.json");
    run_json(
        &[
            "saddles",
            "--from",
            path_str(&min_file),
            "--strings",
            "8",
            "--seed",
            "1",
            "--no-paths",
            "--kicks",
            "random",
        ],
        &out_file,
    );
    let spec = format!("{}#/saddles/5/far_minimum", path_str(&out_file));
    let out = run_json(
        &[
            "saddles",
            "--from",
            &spec,
            "--strings",
            "2",
            "--seed",
            "3",
            "--kicks",
            "random",
        ],
        &dir.path().join("f.json"),
    );
    let mut problems = Vec::new();
    let mut uphill = 0;
    for (id, s) in out["saddles"].as_array().unwrap().iter().enumerate() {
        let x = fvec(&s["coords"]);
        let e_s = oracle::energy(&x);
        let eig = nalgebra::SymmetricEigen::new(oracle::hessian(&x));
        let k = (0..oracle::DIM)
            .min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))
            .unwrap();
        let v: Vec<f64> = eig.eigenvectors.column(k).iter().cloned().collect();
        for sign in [-1.0, 1.0] {
            let y: Vec<f64> = x.iter().zip(&v).map(|(a, b)| a + sign * 0.01 * b).collect();
            uphill += usize::from(oracle::energy(&y) > e_s);
        }
        if s["near_is_start"] != true {
            problems.push(format!(
                "saddle {id}: near side ends at E {} , not at the start",
                s["near_minimum_energy"]
            ));
        }
        let top = fvec(&s["path_energies"]).iter().cloned().fold(f64::MIN, f64::max);
        if top > e_s * (1.0 + 1e-9) {
            problems.push(format!(
                "saddle {id}: the path rises {:.2e} above the saddle",
                top / e_s - 1.0
            ));
        }
    }
    assert!(
        uphill > 0,
        "the case no longer has a saddle where a push of 0.01 goes uphill"
    );
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
