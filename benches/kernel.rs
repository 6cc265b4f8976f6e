//! Kernel benchmarks: energy + gradient of Hertzian disk packings against a plain all-pairs
//! baseline, the 19-disk Hessian, its eigendecomposition and its count of negative modes by
//! inertia (and at 256 and 1024 disks both against nalgebra's unblocked solvers), and one climbing string
//! in paper and fast mode.
//!
//! Run with `cargo bench --bench kernel`. The run takes about one minute after compiling (every
//! group sets its own warm-up, measurement time and sample size). After criterion's groups a
//! summary table (measured with a plain `Instant` loop in the same run) is printed to stderr, so
//! the library/baseline ratio is visible even when criterion's output is filtered.

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion, SamplingMode};
use hydra_batch::explore::{
    characterise, random_configuration, run_string, MinimumState, SearchParams, StringSlot,
};
use hydra_batch::model::{HertzDisks, Landscape, PairList};
use hydra_batch::numerics::jamming::Label;
use hydra_batch::numerics::linalg::{count_below, spectrum};
use hydra_batch::numerics::minimize::gradient_descent;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// System sizes of the energy + gradient benchmark.
const SIZES: [usize; 4] = [19, 64, 256, 1024];

/// Climbing string index used for the paper-mode string (from the reference minimum with run
/// seed 1: converges to an index-1 saddle in about 1e4 iterations, 0.1-0.2 s).
const PAPER_STRING: u64 = 2;
/// Climbing string index used for the fast-mode string (converges to a saddle, under 0.1 s).
const FAST_STRING: u64 = 2;

/// A dense configuration at (or near) a gradient-descent minimum.
struct Case {
    n: usize,
    disks: HertzDisks,
    x: Vec<f64>,
    /// Evaluations per timing loop of the summary table.
    reps: u32,
}

/// Plain all-pairs energy and gradient with `powf`, straight from model.md section 1: pair
/// energy (4/9) kappa delta^(9/4), force kappa delta^(5/4) along the centre line, walls
/// (kappa/2) w^2. Every unordered pair once.
fn baseline_energy_gradient(radii: &[f64], lx: f64, ly: f64, kappa: f64, x: &[f64], grad: &mut [f64]) -> f64 {
    let n = radii.len();
    grad.iter_mut().for_each(|g| *g = 0.0);
    let mut energy = 0.0;
    for i in 0..n {
        for j in (i + 1)..n {
            let dx = x[2 * i] - x[2 * j];
            let dy = x[2 * i + 1] - x[2 * j + 1];
            let r = (dx * dx + dy * dy).sqrt();
            let delta = radii[i] + radii[j] - r;
            if delta > 0.0 {
                energy += 4.0 / 9.0 * kappa * delta.powf(2.25);
                let f = kappa * delta.powf(1.25);
                let (ux, uy) = if r > 0.0 { (dx / r, dy / r) } else { (1.0, 0.0) };
                grad[2 * i] -= f * ux;
                grad[2 * i + 1] -= f * uy;
                grad[2 * j] += f * ux;
                grad[2 * j + 1] += f * uy;
            }
        }
    }
    for i in 0..n {
        let r = radii[i];
        for (axis, side) in [(0, lx), (1, ly)] {
            let q = x[2 * i + axis];
            let low = r - q;
            if low > 0.0 {
                energy += 0.5 * kappa * low * low;
                grad[2 * i + axis] -= kappa * low;
            }
            let high = r - (side - q);
            if high > 0.0 {
                energy += 0.5 * kappa * high * high;
                grad[2 * i + axis] += kappa * high;
            }
        }
    }
    energy
}

fn baseline(disks: &HertzDisks, x: &[f64], grad: &mut [f64]) -> f64 {
    let (lx, ly) = disks.box_size();
    baseline_energy_gradient(disks.radii(), lx, ly, disks.kappa(), x, grad)
}

/// Random start, then the paper's gradient descent (dt 0.1, max force 1e-7) with an iteration
/// cap: the overlaps of a real packing, not of a random start.
fn dense_case(n: usize) -> Case {
    let disks = if n == 19 {
        HertzDisks::paper()
    } else {
        HertzDisks::paper_like(n)
    };
    let (cap, reps) = match n {
        19 => (300_000, 200_000),
        64 => (200_000, 50_000),
        256 => (50_000, 5_000),
        _ => (20_000, 500),
    };
    let t = Instant::now();
    // At N = 19 many random minima are floppy or barely jammed: take the first jammed one (the
    // jamming analysis needs a dense eigendecomposition, so larger N take the first minimum).
    let mut seed = 7 + n as u64;
    let m = loop {
        let m = gradient_descent(&disks, &random_configuration(&disks, seed), 0.1, 1e-7, cap);
        if n > 19 || seed >= 40 + n as u64 || characterise(&disks, &m.x).label() == Label::Jammed {
            break m;
        }
        seed += 1;
    };
    let contacts = disks.contacts(&m.x);
    eprintln!(
        "setup N={n}: seed {seed}, box {:.3}, descent {} iterations ({}), E = {:.3e}, \
         max force = {:.1e}, {} pair contacts, {} wall contacts, {:.2} s",
        disks.box_size().0,
        m.iterations,
        if m.converged { "converged" } else { "capped" },
        m.energy,
        m.max_force,
        contacts.pairs.len(),
        contacts.walls.len(),
        t.elapsed().as_secs_f64()
    );
    // The baseline must compute the same thing.
    let mut g_lib = vec![0.0; disks.dim()];
    let mut g_base = vec![0.0; disks.dim()];
    let e_lib = disks.energy_gradient(&m.x, &mut g_lib);
    let e_base = baseline(&disks, &m.x, &mut g_base);
    let g_err = g_lib
        .iter()
        .zip(&g_base)
        .fold(0.0_f64, |a, (p, q)| a.max((p - q).abs()));
    let g_scale = g_lib.iter().fold(0.0_f64, |a, p| a.max(p.abs())).max(1e-300);
    assert!(
        (e_lib - e_base).abs() <= 1e-12 * e_lib.abs() && g_err <= 1e-10 * g_scale.max(1e-6),
        "baseline disagrees with the library at N = {n}: E {e_lib} vs {e_base}, gradient error {g_err}"
    );
    Case {
        n,
        disks,
        x: m.x,
        reps,
    }
}

fn reference_minimum(disks: &HertzDisks) -> MinimumState {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/start-minimum.json");
    let config = hydra_batch::config::load(path).expect("reference minimum");
    characterise(disks, &config.coords)
}

/// A group measured for 3 s after 0.7 s of warm-up, 30 samples: what the single evaluations of
/// this benchmark need.
fn short_group<'a>(c: &'a mut Criterion, name: &str) -> BenchmarkGroup<'a, WallTime> {
    let mut group = c.benchmark_group(name);
    group
        .warm_up_time(Duration::from_millis(700))
        .measurement_time(Duration::from_secs(3))
        .sample_size(30);
    group
}

fn bench_energy_gradient(c: &mut Criterion, cases: &[Case]) {
    let mut group = short_group(c, "energy_gradient");
    for case in cases {
        let mut grad = vec![0.0; case.disks.dim()];
        group.bench_with_input(BenchmarkId::new("library", case.n), case, |b, case| {
            b.iter(|| black_box(case.disks.energy_gradient(black_box(&case.x), &mut grad)))
        });
        let mut list = PairList::new();
        group.bench_with_input(BenchmarkId::new("listed", case.n), case, |b, case| {
            b.iter(|| {
                black_box(
                    case.disks
                        .energy_gradient_listed(black_box(&case.x), &mut grad, &mut list),
                )
            })
        });
        group.bench_with_input(BenchmarkId::new("baseline", case.n), case, |b, case| {
            b.iter(|| black_box(baseline(&case.disks, black_box(&case.x), &mut grad)))
        });
    }
    group.finish();
}

fn bench_hessian(c: &mut Criterion, case19: &Case) {
    let mut group = short_group(c, "hessian");
    group.bench_function(BenchmarkId::new("library", case19.n), |b| {
        b.iter(|| black_box(case19.disks.hessian(black_box(&case19.x))))
    });
    group.finish();
}

/// The 19-disk Hessian: its eigendecomposition (nalgebra's `SymmetricEigen`, sorted) against the
/// count of its eigenvalues below a threshold by inertia (what the hand-off test asks first).
fn bench_eigen(c: &mut Criterion, case19: &Case) {
    let h = case19.disks.hessian(&case19.x);
    let mut group = short_group(c, "eigen");
    group.bench_function(BenchmarkId::new("spectrum", case19.n), |b| {
        b.iter(|| black_box(spectrum(black_box(h.clone()))))
    });
    group.bench_function(BenchmarkId::new("count_below", case19.n), |b| {
        b.iter(|| black_box(count_below(black_box(&h), -1e-6)))
    });
    group.finish();
}

/// Per-string cost measured once in setup.
struct StringCost {
    mode: &'static str,
    k: u64,
    seconds: f64,
    force_evals: u64,
    hessian_evals: u64,
}

fn bench_strings(c: &mut Criterion, disks: &HertzDisks, start: &MinimumState) -> Vec<StringCost> {
    let modes = [
        ("paper", SearchParams::paper(), PAPER_STRING),
        ("fast", SearchParams::fast(), FAST_STRING),
    ];
    let mut costs = Vec::new();
    let mut group = c.benchmark_group("string");
    group
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3))
        .sample_size(10);
    for (mode, p, k) in modes {
        let slot = StringSlot {
            run: 1,
            minimum: 0,
            string: k,
            strings: 128,
        };
        let t = Instant::now();
        let a = run_string(disks, start, &p, slot);
        let seconds = t.elapsed().as_secs_f64();
        eprintln!(
            "setup string {mode} k={k}: outcome {}, {} iterations, {} force evals, {} Hessians, \
             {:.3} s, {:.0} ns per force eval (whole string)",
            a.outcome.as_str(),
            a.iterations,
            a.force_evals,
            a.hessian_evals,
            seconds,
            seconds * 1e9 / a.force_evals as f64
        );
        costs.push(StringCost {
            mode,
            k,
            seconds,
            force_evals: a.force_evals,
            hessian_evals: a.hessian_evals,
        });
        group.bench_function(BenchmarkId::new(mode, k), |b| {
            b.iter(|| black_box(run_string(disks, start, &p, slot)))
        });
    }
    group.finish();
    costs
}

/// The contacts' arithmetic that no correctly rounded kernel avoids, with nothing else: for each
/// pair contact, `r = sqrt(r2)`, `delta = s - r`, `q = sqrt(sqrt(delta))`, the energy term `delta
/// delta q` (summed) and the force factor `kappa delta q / r` (stored), 4 contacts at a time with
/// AVX2, from `r2` and `s` laid out in arrays (no pair scan, gathers, walls or gradient sums).
/// `r2.len()` is a multiple of 4. `None` without AVX2.
fn contact_floor(r2: &[f64], s: &[f64], kappa: f64, out: &mut [f64]) -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, all that `contact_floor_avx2` requires.
            return Some(unsafe { contact_floor_avx2(r2, s, kappa, out) });
        }
    }
    let _ = (r2, s, kappa, out);
    None
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn contact_floor_avx2(r2: &[f64], s: &[f64], kappa: f64, out: &mut [f64]) -> f64 {
    use std::arch::x86_64::*;
    assert!(r2.len().is_multiple_of(4) && s.len() == r2.len() && out.len() == r2.len());
    let k = _mm256_set1_pd(kappa);
    let mut e = _mm256_setzero_pd();
    for t in (0..r2.len()).step_by(4) {
        let (a, b, o) = (&r2[t..t + 4], &s[t..t + 4], &mut out[t..t + 4]);
        // SAFETY: each slice is 4 f64, the 32 bytes read or written.
        let (r2v, sv) = unsafe { (_mm256_loadu_pd(a.as_ptr()), _mm256_loadu_pd(b.as_ptr())) };
        let r = _mm256_sqrt_pd(r2v);
        let delta = _mm256_sub_pd(sv, r);
        let q = _mm256_sqrt_pd(_mm256_sqrt_pd(delta));
        e = _mm256_add_pd(e, _mm256_mul_pd(_mm256_mul_pd(delta, delta), q));
        let c = _mm256_div_pd(_mm256_mul_pd(_mm256_mul_pd(k, delta), q), r);
        // SAFETY: as above.
        unsafe { _mm256_storeu_pd(o.as_mut_ptr(), c) };
    }
    let mut lanes = [0.0; 4];
    // SAFETY: `lanes` is 4 f64.
    unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), e) };
    lanes.iter().sum()
}

/// Best of three timings of `reps` calls of `f`, in ns per call.
fn ns_per_call(reps: u32, mut f: impl FnMut() -> f64) -> f64 {
    (0..3)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                black_box(f());
            }
            t.elapsed().as_secs_f64() * 1e9 / reps as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn summary(cases: &[Case], strings: &[StringCost]) {
    eprintln!();
    eprintln!("energy+gradient, ns per evaluation (best of 3 Instant loops)");
    eprintln!("(listed: with a pair list built at the point, as a string's image or a descent keeps one)");
    eprintln!(
        "{:>6} {:>8} {:>14} {:>14} {:>14} {:>8} {:>8}",
        "N", "reps", "library", "listed", "baseline", "ratio", "listed"
    );
    for case in cases {
        let mut grad = vec![0.0; case.disks.dim()];
        let lib = ns_per_call(case.reps, || {
            case.disks.energy_gradient(black_box(&case.x), &mut grad)
        });
        let mut list = PairList::new();
        let listed = ns_per_call(case.reps, || {
            case.disks
                .energy_gradient_listed(black_box(&case.x), &mut grad, &mut list)
        });
        let base = ns_per_call(case.reps, || baseline(&case.disks, black_box(&case.x), &mut grad));
        eprintln!(
            "{:>6} {:>8} {:>14.1} {:>14.1} {:>14.1} {:>8.2} {:>8.2}",
            case.n,
            case.reps,
            lib,
            listed,
            base,
            base / lib,
            base / listed
        );
    }
    if let Some(case19) = cases.iter().find(|c| c.n == 19) {
        // Where the 19-disk evaluation's time goes: the same positions with the radii halved (no
        // pair contact: the pair scan and the fixed costs) and 2 of those disks (the fixed costs).
        let (lx, ly) = case19.disks.box_size();
        let halved = |n: usize| {
            let radii = case19.disks.radii()[..n].iter().map(|r| 0.5 * r).collect();
            HertzDisks::new(radii, lx, ly, case19.disks.kappa()).expect("halved radii fit")
        };
        let mut grad = vec![0.0; case19.disks.dim()];
        let full = ns_per_call(case19.reps, || {
            case19.disks.energy_gradient(black_box(&case19.x), &mut grad)
        });
        let (scan, two) = (halved(19), halved(2));
        let scan_contacts = scan.contacts(&case19.x);
        assert!(scan_contacts.pairs.is_empty() && two.contacts(&case19.x[..4]).pairs.is_empty());
        let no_contacts = ns_per_call(case19.reps, || {
            scan.energy_gradient(black_box(&case19.x), &mut grad)
        });
        let fixed = ns_per_call(case19.reps, || {
            two.energy_gradient(black_box(&case19.x[..4]), &mut grad[..4])
        });
        let contacts = case19.disks.contacts(&case19.x);
        eprintln!(
            "energy+gradient N=19: {full:.0} ns with {} pair and {} wall contacts; the same positions \
             without pair contacts (radii halved, {} wall contacts) {no_contacts:.0} ns; 2 of those \
             disks {fixed:.0} ns",
            contacts.pairs.len(),
            contacts.walls.len(),
            scan_contacts.walls.len()
        );
        // The floor: the contacts' square roots and divisions alone (padded to a multiple of 4
        // with copies of the first contact, as the library's kernel pads its lists).
        let (radii, x) = (case19.disks.radii(), &case19.x);
        let (mut r2, mut s): (Vec<f64>, Vec<f64>) = contacts
            .pairs
            .iter()
            .map(|&(i, j)| {
                let (dx, dy) = (x[2 * i] - x[2 * j], x[2 * i + 1] - x[2 * j + 1]);
                (dx * dx + dy * dy, radii[i] + radii[j])
            })
            .unzip();
        while !r2.len().is_multiple_of(4) {
            r2.push(r2[0]);
            s.push(s[0]);
        }
        let mut out = vec![0.0; r2.len()];
        let kappa = case19.disks.kappa();
        if contact_floor(&r2, &s, kappa, &mut out).is_some() {
            let floor = ns_per_call(case19.reps, || {
                contact_floor(black_box(&r2), black_box(&s), kappa, &mut out).unwrap_or(0.0)
            });
            eprintln!(
                "energy+gradient N=19 floor: the {} contacts' 3 square roots and 1 division each, 4 \
                 at a time with nothing else, {floor:.0} ns ({:.0}% of {full:.0} ns)",
                contacts.pairs.len(),
                100.0 * floor / full
            );
        }
        let h = ns_per_call(20_000, || case19.disks.hessian(black_box(&case19.x))[(0, 0)]);
        eprintln!("hessian N=19: {h:.0} ns");
        let m = case19.disks.hessian(&case19.x);
        let full = ns_per_call(5_000, || spectrum(black_box(m.clone())).values[0]);
        let count = ns_per_call(5_000, || count_below(black_box(&m), -1e-6).unwrap_or(0) as f64);
        eprintln!(
            "eigen N=19: eigendecomposition {full:.0} ns, negative modes by inertia {count:.0} ns ({:.1}x)",
            full / count
        );
    }
    // From `linalg::LARGE` on, faer's blocked solvers; nalgebra's, which served every size
    // before, is the baseline: its decomposition, and the tridiagonal form on which the count was
    // computed. (At 256 disks the best of 3 means of 3 calls; at 1024, where nalgebra takes
    // seconds, one call.)
    for case in cases.iter().filter(|c| c.n >= 256) {
        let m = case.disks.hessian(&case.x);
        let ms = |f: &mut dyn FnMut() -> f64| {
            if case.n > 256 {
                let t = Instant::now();
                black_box(f());
                t.elapsed().as_secs_f64() * 1e3
            } else {
                ns_per_call(3, f) * 1e-6
            }
        };
        let full = ms(&mut || spectrum(black_box(m.clone())).values[0]);
        let full_base = ms(&mut || nalgebra::SymmetricEigen::new(black_box(m.clone())).eigenvalues[0]);
        let count = ms(&mut || count_below(black_box(&m), -1e-6).unwrap_or(0) as f64);
        let count_base = ms(&mut || {
            nalgebra::SymmetricTridiagonal::new(black_box(m.clone()))
                .unpack_tridiagonal()
                .0[0]
        });
        eprintln!(
            "eigen N={} (dimension {}): eigendecomposition {full:.1} ms (nalgebra's {full_base:.1} ms, \
             {:.1}x), negative modes by inertia {count:.1} ms (nalgebra's tridiagonal form alone \
             {count_base:.1} ms, {:.1}x)",
            case.n,
            2 * case.n,
            full_base / full,
            count_base / count
        );
    }
    eprintln!("strings from the reference minimum (setup run)");
    eprintln!(
        "{:>6} {:>4} {:>10} {:>12} {:>10} {:>14}",
        "mode", "k", "ms", "force evals", "Hessians", "ns/force eval"
    );
    for s in strings {
        eprintln!(
            "{:>6} {:>4} {:>10.1} {:>12} {:>10} {:>14.0}",
            s.mode,
            s.k,
            s.seconds * 1e3,
            s.force_evals,
            s.hessian_evals,
            s.seconds * 1e9 / s.force_evals as f64
        );
    }
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    let cases: Vec<Case> = SIZES.iter().map(|&n| dense_case(n)).collect();
    bench_energy_gradient(&mut c, &cases);
    bench_hessian(&mut c, &cases[0]);
    bench_eigen(&mut c, &cases[0]);
    let disks = HertzDisks::paper();
    let start = reference_minimum(&disks);
    let strings = bench_strings(&mut c, &disks, &start);
    c.final_summary();
    summary(&cases, &strings);
}
