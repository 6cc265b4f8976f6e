//! Scaling of fast mode with the number of disks: N = 19, 64, 256, 1024 bidisperse disks at the
//! paper's size ratio.
//!
//! `cargo bench --bench scaling` (about 9-10 minutes on 2 cores by default). Prints a table and
//! writes `target/scaling/scaling.json`. For each N and packing fraction it measures:
//!
//! - the time of one force evaluation (energy + gradient) at a jammed minimum, with a pair list
//!   as strings and descents evaluate (`Landscape::energy_gradient_listed`),
//! - the time of one dense Hessian plus its eigendecomposition (`numerics::linalg::spectrum`),
//!   which fast mode uses in every P-RFO step, every Newton polish and in the jamming analysis,
//!   and plus the count of its negative modes (`linalg::count_below`), which every hand-off test
//!   asks first,
//! - climbing strings (`run_string`, `SearchParams::for_system(Method::Fast, N)`) from that
//!   minimum, in parallel with
//!   rayon, and the descents (`connect`) of each unique verified saddle as soon as it is found:
//!   force evaluations and CPU seconds per verified saddle (`Outcome::Saddle`) and per explored
//!   minimum of 128 strings (measured when 128 strings ran, else extrapolated and labelled so).
//!
//! Minima come from random configurations (seeds 1, 2, ...) by `find_minimum` (fast
//! `MinimizeParams`) and `characterise`; only converged `Label::Jammed` minima are used. String
//! seeds are those of `StringSlot { run: 1, minimum: 0, string: k, .. }`.
//!
//! Packing fractions: `paper` is `HertzDisks::paper_like(n)` (the 19-disk system's fraction, about
//! 0.739). With walls, 19 disks jam at that fraction, but it is below the jamming fraction of
//! larger systems: every random minimum of 64, 256 and 1024 disks tried was floppy (every disk a
//! rattler), so there is nothing to explore. The default therefore also measures every N at
//! fraction 0.84 (the same radii and size ratio in a smaller box), where the random minima of
//! every N here are jammed.
//!
//! Each (N, fraction) runs in a child process (this binary again) with a wall-clock budget: the
//! child stops starting strings that would not finish in time (it always starts at least two),
//! and the parent kills it when the budget (plus 2 s) is spent. Strings still running then are
//! reported as cut off, with the wall time they had used. Where no string finished, the cost of a string is
//! estimated from the Hessian and force-evaluation counts of strings at the next smaller N and
//! this N's measured unit costs, labelled `model`.
//!
//! Times are CPU time of the measuring thread (`CLOCK_THREAD_CPUTIME_ID`), so load from other
//! processes on a shared machine does not inflate them; an explored minimum's wall time is its
//! CPU time divided by the cores.
//!
//! Environment:
//! - `HYDRA_SCALING_SIZES` (default `19,64,256,1024`),
//! - `HYDRA_SCALING_PHI` (default `paper,0.84`): packing fractions, `paper` for `paper_like`,
//! - `HYDRA_SCALING_STRINGS` (default 128): strings per minimum at most,
//! - `HYDRA_SCALING_BUDGET`: seconds per (N, fraction), everything included (default 45, 60, 200,
//!   210 for N = 19, 64, 256, 1024; 45 + 0.19 N otherwise),
//! - `HYDRA_SCALING_SEEDS` (default 8): random starts tried for a jammed minimum (further seeds
//!   are not started after a fifth of the budget),
//! - `HYDRA_SCALING_FAST`: JSON laid over fast mode's parameters section by section, e.g.
//!   `{"refine": {"uphill_steps": 0}}`, to compare parameter sets at large N.

#[allow(dead_code)] // (uses the parameter overlay, not the minima or the reference descent)
mod common;

use hydra_batch::explore::{
    characterise, connect, find_minimum, random_configuration, run_string, Method, MinimizeParams,
    MinimumState, Outcome, StringSlot,
};
use hydra_batch::model::{HertzDisks, Landscape, PairList};
use hydra_batch::numerics::jamming::Label;
use hydra_batch::numerics::linalg::{count_below, spectrum};
use serde_json::{json, Value};
use std::hint::black_box;
use std::io::BufRead;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Strings of an explored minimum in the paper.
const PAPER_STRINGS: f64 = 128.0;
/// Environment variable that makes this binary a child measuring one (N, fraction).
const CHILD: &str = "HYDRA_SCALING_CHILD";

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(default)
}

/// `None` is the paper's packing fraction (`HertzDisks::paper_like`).
type Fraction = Option<f64>;

fn fraction_name(phi: Fraction) -> String {
    phi.map_or("paper".to_string(), |f| format!("{f}"))
}

/// `n` disks, 8/19 of them large, the paper's radii, in a square box: `paper_like(n)` or the box
/// that gives packing fraction `phi`.
fn system(n: usize, phi: Fraction) -> HertzDisks {
    phi.map_or_else(
        || HertzDisks::paper_like(n),
        |phi| HertzDisks::paper_like_at(n, phi),
    )
}

fn packing_fraction(disks: &HertzDisks) -> f64 {
    let (lx, ly) = disks.box_size();
    disks
        .radii()
        .iter()
        .map(|r| std::f64::consts::PI * r * r)
        .sum::<f64>()
        / (lx * ly)
}

fn default_budget(n: usize) -> f64 {
    match n {
        19 => 45.0,
        64 => 60.0,
        256 => 200.0,
        1024 => 210.0,
        _ => 45.0 + 0.19 * n as f64,
    }
}

/// Best of three timings of loops of `f`, in CPU ns per call (loops of about 0.1 s).
fn ns_per_call(mut f: impl FnMut() -> f64) -> f64 {
    let t = thread_cpu();
    black_box(f());
    let once = (thread_cpu() - t).max(1e-9);
    let reps = ((0.1 / once) as u64).clamp(1, 10_000_000);
    (0..3)
        .map(|_| {
            let t = thread_cpu();
            for _ in 0..reps {
                black_box(f());
            }
            (thread_cpu() - t) * 1e9 / reps as f64
        })
        .fold(f64::INFINITY, f64::min)
}

/// Best CPU time in seconds of `f` over repetitions that take about `total` seconds (at least
/// one).
fn best_seconds<T>(total: f64, mut f: impl FnMut() -> T) -> f64 {
    let t0 = thread_cpu();
    let mut best = f64::INFINITY;
    let mut reps = 0;
    while reps == 0 || (thread_cpu() - t0 < total && reps < 1000) {
        let t = thread_cpu();
        black_box(f());
        best = best.min(thread_cpu() - t);
        reps += 1;
    }
    best
}

/// CPU time of the calling thread, seconds. `run_string` and `connect` run on one thread, so this
/// is their cost without the time other processes on a shared machine take.
fn thread_cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn emit(v: Value) {
    println!("{v}");
}

/// The child: one (N, fraction), results as JSON lines on stdout.
fn child(spec: &str) {
    let parts: Vec<&str> = spec.split(',').collect();
    let n: usize = parts[0].parse().expect("n");
    let phi: Fraction = parts[1].parse().ok();
    let budget: f64 = parts[2].parse().expect("budget");
    let strings: u64 = parts[3].parse().expect("strings");
    let seeds: u64 = parts[4].parse().expect("seeds");
    let t0 = Instant::now();
    let disks = system(n, phi);
    let mp = MinimizeParams::for_method(Method::Fast);

    // A jammed minimum from random starts.
    let mut start: Option<MinimumState> = None;
    for seed in 1..=seeds {
        if seed > 1 && t0.elapsed().as_secs_f64() > 0.2 * budget {
            break;
        }
        let t = thread_cpu();
        let m = find_minimum(&disks, &random_configuration(&disks, seed), &mp);
        let find_s = thread_cpu() - t;
        let t = thread_cpu();
        let s = characterise(&disks, &m.x);
        let characterise_s = thread_cpu() - t;
        let rattlers = s.jamming.rattlers.iter().filter(|&&r| r).count();
        eprintln!(
            "  N={n} phi={}: seed {seed}: find_minimum {find_s:.2} s ({} force evals, {} Hessians), {} with {rattlers} rattlers, characterise {characterise_s:.2} s",
            fraction_name(phi),
            m.force_evals,
            m.hessian_evals,
            s.label().as_str()
        );
        emit(json!({
            "kind": "seed", "seed": seed, "find_minimum_seconds": find_s, "force_evals": m.force_evals,
            "hessian_evals": m.hessian_evals, "converged": m.converged, "max_force": m.max_force,
            "energy": m.energy, "label": s.label().as_str(), "rattlers": rattlers,
            "characterise_seconds": characterise_s,
        }));
        if m.converged && s.label() == Label::Jammed {
            start = Some(s);
            break;
        }
    }
    let Some(start) = start else {
        emit(json!({"kind": "done", "seconds": t0.elapsed().as_secs_f64()}));
        return;
    };

    // Unit costs at the minimum.
    let mut g = vec![0.0; disks.dim()];
    // As strings and descents evaluate: with a pair list.
    let mut list = PairList::new();
    let eval_ns = ns_per_call(|| disks.energy_gradient_listed(black_box(&start.coords), &mut g, &mut list));
    let hessian_s = best_seconds(0.5, || disks.hessian(black_box(&start.coords)));
    let spectrum_s = best_seconds(0.5, || spectrum(disks.hessian(&start.coords)).values[0]) - hessian_s;
    let values_only_s =
        best_seconds(0.3, || disks.hessian(&start.coords).symmetric_eigenvalues()[0]) - hessian_s;
    // (What the hand-off test asks first: the count of modes below its tolerance.)
    let p = common::params_with(Method::Fast, &disks, "HYDRA_SCALING_FAST");
    let tol = p.hand_off.map_or(0.0, |h| h.negative_tol);
    let count_s = best_seconds(0.3, || {
        count_below(&disks.hessian(&start.coords), -tol).unwrap_or(0) as f64
    }) - hessian_s;
    eprintln!(
        "  N={n} phi={}: force eval {eval_ns:.0} ns, Hessian {:.2} ms + spectrum {:.1} ms (count of negative modes {:.1} ms, nalgebra's eigenvalues only {:.1} ms)",
        fraction_name(phi),
        hessian_s * 1e3,
        spectrum_s * 1e3,
        count_s * 1e3,
        values_only_s * 1e3
    );
    emit(json!({
        "kind": "timing", "force_eval_ns": eval_ns, "hessian_ms": hessian_s * 1e3,
        "spectrum_ms": spectrum_s * 1e3, "eigenvalues_only_ms": values_only_s * 1e3,
        "count_below_ms": count_s * 1e3,
        "energy": start.energy, "rattlers": start.jamming.rattlers.iter().filter(|&&r| r).count(),
        "pair_contacts": start.jamming.pair_contacts, "wall_contacts": start.jamming.wall_contacts,
        "seconds": t0.elapsed().as_secs_f64(),
    }));

    // Strings, in order, on every rayon thread. Past the first `max(2, threads)` a string is
    // started only if the mean string so far would still finish within the budget.
    let next = AtomicU64::new(0);
    let threads = rayon::current_num_threads();
    let always = threads.max(2) as u64;
    let finished: Mutex<(f64, u64)> = Mutex::new((0.0, 0));
    let unique: Mutex<Vec<(Vec<f64>, Vec<bool>)>> = Mutex::new(Vec::new());
    let worker = || loop {
        let k = next.fetch_add(1, Ordering::SeqCst);
        if k >= strings {
            return;
        }
        if k >= always {
            let (sum, count) = *finished.lock().expect("lock");
            let mean = if count > 0 {
                sum / count as f64
            } else {
                f64::INFINITY
            };
            if t0.elapsed().as_secs_f64() + mean > 0.95 * budget {
                return;
            }
        }
        emit(json!({"kind": "string_start", "string": k, "at": t0.elapsed().as_secs_f64()}));
        let cpu = thread_cpu();
        let slot = StringSlot {
            run: 1,
            minimum: 0,
            string: k,
            strings,
        };
        let a = run_string(&disks, &start, &p, slot);
        let cpu = thread_cpu() - cpu;
        {
            let mut f = finished.lock().expect("lock");
            f.0 += a.seconds;
            f.1 += 1;
        }
        emit(json!({
            "kind": "string", "string": k, "outcome": a.outcome.as_str(), "iterations": a.iterations,
            "force_evals": a.force_evals, "hessian_evals": a.hessian_evals, "seconds": a.seconds,
            "cpu_seconds": cpu,
        }));
        let Some(s) = a.saddle.as_ref().filter(|_| a.outcome == Outcome::Saddle) else {
            continue;
        };
        let new = {
            let mut u = unique.lock().expect("lock");
            let seen = u
                .iter()
                .any(|(x, r)| p.identity.same(&disks, &s.coords, &s.rattlers, x, r));
            if !seen {
                u.push((s.coords.clone(), s.rattlers.clone()));
            }
            !seen
        };
        if new {
            let (t, cpu) = (Instant::now(), thread_cpu());
            let c = connect(&disks, &start, &a, &p);
            let (seconds, cpu) = (t.elapsed().as_secs_f64(), thread_cpu() - cpu);
            // One Hessian + eigendecomposition at the saddle (not counted in any cost): the
            // strings' Hessians are taken near saddles, not at the minimum.
            let t = thread_cpu();
            black_box(spectrum(disks.hessian(&s.coords)).values[0]);
            let at_saddle = thread_cpu() - t;
            emit(json!({
                "kind": "connect", "string": k, "seconds": seconds, "cpu_seconds": cpu, "saddle_hessian_eigen_seconds": at_saddle,
                "force_evals": c.as_ref().map_or(0, |c| c.force_evals), "edge": c.is_some(),
                "near_is_start": c.as_ref().is_some_and(|c| c.near_is_start),
            }));
        }
    };
    rayon::scope(|s| {
        for _ in 0..threads {
            s.spawn(|_| worker());
        }
    });
    emit(json!({"kind": "done", "seconds": t0.elapsed().as_secs_f64()}));
}

/// What the parent collected from one child.
#[derive(Default)]
struct Run {
    n: usize,
    phi: Fraction,
    fraction: f64,
    budget: f64,
    seeds: Vec<Value>,
    timing: Option<Value>,
    /// String index -> parent time (s since the child started) when it started.
    started: std::collections::BTreeMap<u64, f64>,
    strings: Vec<Value>,
    connects: Vec<Value>,
    killed: bool,
    wall: f64,
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or(f64::NAN)
}

impl Run {
    fn jammed(&self) -> bool {
        self.timing.is_some()
    }
    fn finished(&self) -> usize {
        self.strings.len()
    }
    fn verified(&self) -> usize {
        self.strings.iter().filter(|s| s["outcome"] == "saddle").count()
    }
    fn string_evals(&self) -> f64 {
        self.strings.iter().map(|s| f(s, "force_evals")).sum()
    }
    fn string_seconds(&self) -> f64 {
        self.strings.iter().map(|s| f(s, "cpu_seconds")).sum()
    }
    fn string_hessians(&self) -> f64 {
        self.strings.iter().map(|s| f(s, "hessian_evals")).sum()
    }
    fn connect_evals(&self) -> f64 {
        self.connects.iter().map(|c| f(c, "force_evals")).sum()
    }
    fn connect_seconds(&self) -> f64 {
        self.connects.iter().map(|c| f(c, "cpu_seconds")).sum()
    }
    /// Strings started but not finished when the child was killed, with the time they had run.
    fn cut_off(&self) -> Vec<(u64, f64)> {
        self.started
            .iter()
            .filter(|(k, _)| !self.strings.iter().any(|s| s["string"].as_u64() == Some(**k)))
            .map(|(&k, &at)| (k, self.wall - at))
            .collect()
    }
    fn eval_s(&self) -> f64 {
        self.timing
            .as_ref()
            .map_or(f64::NAN, |t| f(t, "force_eval_ns") * 1e-9)
    }
    /// One dense Hessian plus its eigendecomposition, seconds.
    fn hessian_eigen_s(&self) -> f64 {
        self.timing
            .as_ref()
            .map_or(f64::NAN, |t| (f(t, "hessian_ms") + f(t, "spectrum_ms")) * 1e-3)
    }
    /// One dense Hessian plus the count of its negative modes (what a hand-off test that fails
    /// on the index costs), seconds.
    fn hessian_count_s(&self) -> f64 {
        self.timing
            .as_ref()
            .map_or(f64::NAN, |t| (f(t, "hessian_ms") + f(t, "count_below_ms")) * 1e-3)
    }
    /// CPU seconds of an explored minimum of 128 strings: measured when 128 strings finished,
    /// else the mean string and descent cost per string times 128.
    fn per_minimum(&self) -> Option<(f64, bool)> {
        let k = self.finished();
        if k == 0 {
            return None;
        }
        let total = self.string_seconds() + self.connect_seconds();
        if k as f64 >= PAPER_STRINGS && self.cut_off().is_empty() {
            Some((total, false))
        } else {
            Some((total / k as f64 * PAPER_STRINGS, true))
        }
    }
}

/// Per-string model for a size where no string finished: the Hessian and force-evaluation counts
/// of the strings of the largest smaller N (same fraction) at this N's unit costs.
fn model(runs: &[Run], r: &Run) -> Option<(usize, f64, f64, f64)> {
    let base = runs
        .iter()
        .filter(|b| b.phi == r.phi && b.n < r.n && b.finished() > 0)
        .max_by_key(|b| b.n)?;
    let k = base.finished() as f64;
    let (h, e) = (base.string_hessians() / k, base.string_evals() / k);
    Some((base.n, h, e, h * r.hessian_eigen_s() + e * r.eval_s()))
}

fn measure(n: usize, phi: Fraction, budget: f64, strings: u64, seeds: u64) -> Run {
    let disks = system(n, phi);
    let mut run = Run {
        n,
        phi,
        fraction: packing_fraction(&disks),
        budget,
        ..Default::default()
    };
    eprintln!(
        "N={n} phi={} ({:.4}, box {:.3}): budget {budget:.0} s",
        fraction_name(phi),
        run.fraction,
        disks.box_size().0
    );
    let exe = std::env::current_exe().expect("this binary");
    let t0 = Instant::now();
    let mut child = std::process::Command::new(exe)
        .env(
            CHILD,
            format!("{n},{},{budget},{strings},{seeds}", fraction_name(phi)),
        )
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .expect("start the child");
    let out = child.stdout.take().expect("child stdout");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let reader = std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    // Grace for the last string's report and the child's exit.
    let deadline = t0 + Duration::from_secs_f64(budget + 2.0);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) => {
                let Ok(v) = serde_json::from_str::<Value>(&line) else {
                    continue;
                };
                match v["kind"].as_str() {
                    Some("seed") => run.seeds.push(v),
                    Some("timing") => run.timing = Some(v),
                    Some("string_start") => {
                        run.started
                            .insert(v["string"].as_u64().unwrap_or(0), t0.elapsed().as_secs_f64());
                    }
                    Some("string") => run.strings.push(v),
                    Some("connect") => run.connects.push(v),
                    _ => {}
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                run.killed = true;
                // The child is ours: kill it by its handle.
                let _ = child.kill();
                break;
            }
        }
    }
    run.wall = t0.elapsed().as_secs_f64();
    let _ = child.wait();
    let _ = reader.join();
    run
}

fn human(seconds: f64) -> String {
    if !seconds.is_finite() {
        "-".into()
    } else if seconds < 1.0 {
        format!("{:.1} ms", seconds * 1e3)
    } else if seconds < 120.0 {
        format!("{seconds:.2} s")
    } else if seconds < 7200.0 {
        format!("{:.1} min", seconds / 60.0)
    } else if seconds < 3.0 * 86400.0 {
        format!("{:.1} h", seconds / 3600.0)
    } else {
        format!("{:.1} d", seconds / 86400.0)
    }
}

fn parent() {
    let sizes: Vec<usize> = std::env::var("HYDRA_SCALING_SIZES")
        .unwrap_or_else(|_| "19,64,256,1024".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let fractions: Vec<Fraction> = std::env::var("HYDRA_SCALING_PHI")
        .unwrap_or_else(|_| "paper,0.84".into())
        .split(',')
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .map(|s| {
            if s == "paper" {
                None
            } else {
                Some(s.parse().expect("HYDRA_SCALING_PHI"))
            }
        })
        .collect();
    let strings: u64 = env_or("HYDRA_SCALING_STRINGS", PAPER_STRINGS as u64);
    let seeds: u64 = env_or("HYDRA_SCALING_SEEDS", 8);
    let budget_override: Option<f64> = std::env::var("HYDRA_SCALING_BUDGET")
        .ok()
        .and_then(|v| v.parse().ok());
    let threads = rayon::current_num_threads();
    eprintln!(
        "scaling: sizes {sizes:?}, fractions {:?}, up to {strings} strings, {threads} threads, fast mode",
        fractions.iter().map(|p| fraction_name(*p)).collect::<Vec<_>>()
    );
    let t_all = Instant::now();
    let mut sorted = sizes.clone();
    sorted.sort_unstable();
    let mut runs = Vec::new();
    for &phi in &fractions {
        for &n in &sorted {
            let budget = budget_override.unwrap_or_else(|| default_budget(n));
            runs.push(measure(n, phi, budget, strings, seeds));
        }
    }

    println!("\nfast mode, {threads} threads; seconds are CPU seconds of one thread (thread CPU time: other load on the machine does not count), divide by the cores for wall time");
    println!("strings: finished (finished/started when some were cut off at the budget); s/minimum: 128 strings plus the descents of their unique saddles");
    println!(
        "{:>5} {:>6} {:>5} {:>9} {:>11} {:>8} {:>9} {:>11} {:>11} {:>22}",
        "N",
        "phi",
        "dim",
        "ns/eval",
        "ms Hess+eig",
        "strings",
        "verified",
        "evals/verif",
        "s/verif",
        "s/minimum (128 str.)"
    );
    let mut rows = Vec::new();
    let mut notes = Vec::new();
    for r in &runs {
        let dim = 2 * r.n;
        let phi = format!("{:.3}", r.fraction);
        if !r.jammed() {
            let labels: Vec<&str> = r.seeds.iter().filter_map(|s| s["label"].as_str()).collect();
            let setup: f64 = r
                .seeds
                .iter()
                .map(|s| f(s, "find_minimum_seconds") + f(s, "characterise_seconds"))
                .sum();
            let why = format!(
                "no jammed minimum: {} seed(s) tried ({}), {}{}",
                r.seeds.len(),
                labels.join(", "),
                human(setup),
                if r.killed {
                    ", killed at the budget during setup"
                } else {
                    ""
                }
            );
            println!("{:>5} {:>6} {:>5}  {why}", r.n, phi, dim);
            rows.push(json!({"n": r.n, "phi": r.fraction, "dim": dim, "jammed_minimum": false, "seeds": r.seeds, "note": why, "killed": r.killed}));
            continue;
        }
        let t = r.timing.as_ref().expect("timing");
        let verified = r.verified();
        let cut = r.cut_off();
        let evals = r.string_evals() + r.connect_evals();
        let secs = r.string_seconds() + r.connect_seconds();
        let per_verified = |x: f64| {
            if verified > 0 {
                x / verified as f64
            } else {
                f64::NAN
            }
        };
        let started = r.started.len();
        let strings_col = if cut.is_empty() {
            format!("{}", r.finished())
        } else {
            format!("{}/{}", r.finished(), started)
        };
        let modelled = model(&runs, r);
        let minimum_col = match (r.per_minimum(), modelled) {
            (Some((s, false)), _) => format!("{} measured", human(s)),
            (Some((s, true)), _) => format!("{} extrap.", human(s)),
            (None, Some((_, _, _, s))) => format!("~{} model", human(s * PAPER_STRINGS)),
            (None, None) => "-".into(),
        };
        println!(
            "{:>5} {:>6} {:>5} {:>9.0} {:>11.1} {:>8} {:>9} {:>11.0} {:>11} {:>22}",
            r.n,
            phi,
            dim,
            f(t, "force_eval_ns"),
            r.hessian_eigen_s() * 1e3,
            strings_col,
            verified,
            per_verified(evals),
            if verified > 0 {
                human(per_verified(secs))
            } else {
                "-".into()
            },
            minimum_col
        );
        // Where the time goes: the strings' Hessians at the measured unit costs, against the
        // measured string CPU time. A Hessian is a full spectrum (P-RFO steps, passing hand-off
        // tests) or only a count of negative modes (failing ones), and the strings do not record
        // which: the share lies between all counts and all spectra.
        let k = r.finished() as f64;
        let hess_share = r.string_hessians() * r.hessian_eigen_s() / r.string_seconds();
        let hess_share_low = r.string_hessians() * r.hessian_count_s() / r.string_seconds();
        let eval_share = r.string_evals() * r.eval_s() / r.string_seconds();
        let setup = r.seeds.last().expect("seed");
        let setup_h = f(setup, "hessian_evals");
        let dominant = if r.finished() > 0 {
            format!(
                "N={} phi={phi}: per string {:.0} force evals and {:.0} Hessians; of the string time, the Hessians ~{:.0}% if all were counts of negative modes, ~{:.0}% if all were spectra; force evals ~{:.0}%",
                r.n,
                r.string_evals() / k,
                r.string_hessians() / k,
                100.0 * hess_share_low,
                100.0 * hess_share,
                100.0 * eval_share
            )
        } else if let Some((base, h, e, s)) = modelled {
            // Hessians per string at the smaller sizes measured (same fraction), to say whether
            // the counts grow with N (then the model is a lower bound).
            let counts: Vec<(usize, f64)> = runs
                .iter()
                .filter(|b| b.phi == r.phi && b.n < r.n && b.finished() > 0)
                .map(|b| (b.n, b.string_hessians() / b.finished() as f64))
                .collect();
            let growing = counts.len() > 1 && counts.windows(2).all(|w| w[1].1 > w[0].1);
            format!(
                "N={} phi={phi}: no string finished within the budget; model with N={base}'s counts per string ({h:.0} Hessian+eigen, {e:.0} force evals) at this N's unit costs: {} per string, Hessian+eigen {:.1}% of it{}",
                r.n,
                human(s),
                100.0 * h * r.hessian_eigen_s() / s,
                if growing {
                    format!(
                        "; Hessians per string grew with N ({}), so this is likely a lower bound",
                        counts.iter().map(|(n, c)| format!("N={n}: {c:.0}")).collect::<Vec<_>>().join(", ")
                    )
                } else {
                    String::new()
                }
            )
        } else {
            format!("N={} phi={phi}: no string finished within the budget", r.n)
        };
        notes.push(dominant);
        if !cut.is_empty() {
            notes.push(format!(
                "N={} phi={phi}: {} string(s) cut off at the budget after {} (unfinished: not counted above)",
                r.n,
                cut.len(),
                cut.iter()
                    .map(|(k, s)| format!("#{k} {}", human(*s)))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        let he = r.hessian_eigen_s();
        let mut at_saddles: Vec<f64> = r
            .connects
            .iter()
            .map(|c| f(c, "saddle_hessian_eigen_seconds"))
            .collect();
        at_saddles.sort_by(f64::total_cmp);
        notes.push(format!(
            "N={} phi={phi}: one Hessian+eigen at the minimum = {} = {:.0} force evals (the count of negative modes: {}, nalgebra's eigenvalues only: {}){}; setup: find_minimum {} with {:.0} Hessians (x {} = {}), characterise {}",
            r.n,
            human(he),
            he / r.eval_s(),
            human(f(t, "count_below_ms") * 1e-3),
            human(f(t, "eigenvalues_only_ms") * 1e-3),
            if at_saddles.is_empty() {
                String::new()
            } else {
                format!(
                    ", at the unique saddles median {}",
                    human(at_saddles[at_saddles.len() / 2])
                )
            },
            human(f(setup, "find_minimum_seconds")),
            setup_h,
            human(he),
            human(setup_h * he),
            human(f(setup, "characterise_seconds"))
        ));
        let outcomes: std::collections::BTreeMap<String, usize> =
            r.strings.iter().fold(Default::default(), |mut m, s| {
                *m.entry(s["outcome"].as_str().unwrap_or("?").to_string())
                    .or_default() += 1;
                m
            });
        rows.push(json!({
            "n": r.n, "phi": r.fraction, "dim": dim, "jammed_minimum": true, "seeds": r.seeds,
            "minimum": t, "budget_seconds": r.budget, "wall_seconds": r.wall, "killed": r.killed,
            "force_eval_ns": f(t, "force_eval_ns"), "hessian_eigen_ms": he * 1e3, "saddle_hessian_eigen_ms_median": at_saddles.get(at_saddles.len() / 2).map(|s| s * 1e3),
            "strings_started": started, "strings_finished": r.finished(), "verified": verified,
            "unique": r.connects.len(), "outcomes": outcomes,
            "strings_cut_off": cut.iter().map(|(k, s)| json!({"string": k, "seconds": s})).collect::<Vec<_>>(),
            "string_force_evals": r.string_evals(), "string_hessian_evals": r.string_hessians(),
            "string_cpu_seconds": r.string_seconds(), "descent_force_evals": r.connect_evals(),
            "descent_cpu_seconds": r.connect_seconds(),
            "force_evals_per_verified": per_verified(evals), "cpu_seconds_per_verified": per_verified(secs),
            "hessian_share_of_string_time": if k > 0.0 { hess_share } else { f64::NAN },
            "hessian_share_of_string_time_if_counts": if k > 0.0 { hess_share_low } else { f64::NAN },
            "cpu_seconds_per_minimum_128": r.per_minimum().map(|m| m.0),
            "per_minimum_extrapolated": r.per_minimum().map(|m| m.1),
            "model": modelled.map(|(base, h, e, s)| json!({"from_n": base, "hessians_per_string": h, "force_evals_per_string": e, "cpu_seconds_per_string": s, "cpu_seconds_per_minimum_128": s * PAPER_STRINGS})),
            "strings": r.strings, "descents": r.connects,
        }));
    }
    println!();
    for n in &notes {
        println!("{n}");
    }
    // Verdicts from the numbers.
    let paper_floppy: Vec<usize> = runs
        .iter()
        .filter(|r| r.phi.is_none() && !r.jammed())
        .map(|r| r.n)
        .collect();
    if !paper_floppy.is_empty() {
        println!(
            "\nAt the paper's packing fraction (paper_like, ~0.739) no jammed minimum was found for N = {paper_floppy:?}: \
             the fraction is below the jamming fraction of these larger systems, their random minima are floppy and there is nothing to explore."
        );
    }
    for r in runs.iter().filter(|r| r.jammed()) {
        let per_min = r
            .per_minimum()
            .map(|m| m.0)
            .or_else(|| model(&runs, r).map(|m| m.3 * PAPER_STRINGS));
        let he = r.hessian_eigen_s();
        if (r.verified() == 0 && he > 1.0) || per_min.is_some_and(|s| s > 86400.0) {
            println!(
                "FAST MODE IS NOT USABLE AT N={} (phi {:.3}): one dense Hessian+eigendecomposition (dim {}) costs {} ({:.0} force evaluations), \
                 {} verified saddles within {}; an explored minimum of 128 strings would take ~{} on one core.",
                r.n,
                r.fraction,
                2 * r.n,
                human(he),
                he / r.eval_s(),
                r.verified(),
                human(r.budget),
                per_min.map_or("?".into(), human)
            );
        }
    }
    let dir = std::path::Path::new("target/scaling");
    std::fs::create_dir_all(dir).expect("output dir");
    let out = json!({
        "mode": "fast", "threads": threads, "strings_per_minimum": strings, "seeds": seeds,
        "sizes": sizes, "fractions": fractions.iter().map(|p| fraction_name(*p)).collect::<Vec<_>>(),
        "seconds_are": "CPU seconds of one thread (CLOCK_THREAD_CPUTIME_ID around each run_string and connect); per-string wall times are under strings[].seconds, cut-off strings are wall times",
        "total_wall_seconds": t_all.elapsed().as_secs_f64(), "rows": rows, "notes": notes,
    });
    std::fs::write(
        dir.join("scaling.json"),
        serde_json::to_string_pretty(&out).expect("json"),
    )
    .expect("write json");
    println!(
        "wrote target/scaling/scaling.json ({} total)",
        human(t_all.elapsed().as_secs_f64())
    );
}

fn main() {
    match std::env::var(CHILD) {
        Ok(spec) => child(&spec),
        Err(_) => parent(),
    }
}
