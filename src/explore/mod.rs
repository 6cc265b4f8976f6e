//! The per-minimum pipeline of the hydra string method: kick, climb, verify, connect, classify.
//!
//! Pure functions that return values: nothing here writes to a store or spawns threads of its
//! own (the caller decides how to run strings in parallel). Every random choice comes from a
//! generator seeded by [`string_seed`], so a string's result depends only on (run seed, minimum,
//! string index) and never on thread timing.

mod params;

pub use params::{DescentParams, HandOff, Method, MinimizeParams, SearchParams};

use crate::model::{max_abs, HertzDisks, Landscape};
use crate::numerics::identity::Identity;
use crate::numerics::jamming::{self, Jamming, Label};
use crate::numerics::linalg::{dot, eigenvalues, spectrum};
use crate::numerics::minimize::{self, Minimized, NewtonTarget};
use crate::numerics::saddle::{count_negative, refine_saddle};
use crate::numerics::string::{self, Images, StringStop};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// splitmix64 finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of string `string` from minimum `minimum` in a run with seed `run`.
pub fn string_seed(run: u64, minimum: u64, string: u64) -> u64 {
    mix(mix(mix(run) ^ minimum) ^ string)
}

/// A minimum with its jamming analysis.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MinimumState {
    pub coords: Vec<f64>,
    pub energy: f64,
    pub max_force: f64,
    pub jamming: Jamming,
}

impl MinimumState {
    pub fn label(&self) -> Label {
        self.jamming.label
    }
}

/// Energy, max force and jamming analysis of a configuration.
pub fn characterise(disks: &HertzDisks, x: &[f64]) -> MinimumState {
    let mut g = vec![0.0; x.len()];
    let energy = disks.energy_gradient(x, &mut g);
    MinimumState {
        coords: x.to_vec(),
        energy,
        max_force: max_abs(&g),
        jamming: jamming::analyse(disks, x),
    }
}

/// A uniformly random configuration: every centre uniform in the box (paper section 2).
pub fn random_configuration(disks: &HertzDisks, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(mix(seed));
    let (lx, ly) = disks.box_size();
    (0..disks.n())
        .flat_map(|_| [rng.gen::<f64>() * lx, rng.gen::<f64>() * ly])
        .collect::<Vec<_>>()
}

/// Minimise from `x0` by the chosen method: paper, explicit gradient descent (eqn 6) to max force
/// `ftol`; fast, FIRE 2.0 then a Newton polish. With `polish`, either ends with a Newton polish.
pub fn find_minimum(disks: &HertzDisks, x0: &[f64], p: &MinimizeParams) -> Minimized {
    let first = match p.method {
        Method::Paper => minimize::gradient_descent(disks, x0, p.dt, p.ftol, p.max_iter),
        Method::Fast => {
            let fire = minimize::FireParams {
                dt: p.dt,
                ..Default::default()
            };
            minimize::fire(disks, x0, fire, p.ftol, p.max_iter)
        }
    };
    if p.polish && first.energy.is_finite() {
        minimize::newton(disks, &first.x, NewtonTarget::Minimum, 1e-15, 60).after(&first)
    } else {
        first
    }
}

/// How one climbing string ended. The list is fixed: the store and the reports rely on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Converged, refined to a stationary point with exactly one negative Hessian eigenvalue.
    Saddle,
    /// Converged and refined, but the index is not 1.
    WrongIndex,
    /// The refinement found no stationary point near the converged climbing image.
    RefineFailed,
    /// The iteration cap was reached.
    NotConverged,
    /// The string was cut at a decrease of the energy until nothing was left.
    TruncatedToNothing,
    /// The climbing image went through a wall.
    LeftBox,
    /// An energy or coordinate stopped being finite.
    NonFinite,
}

impl Outcome {
    pub const ALL: [Outcome; 7] = [
        Outcome::Saddle,
        Outcome::WrongIndex,
        Outcome::RefineFailed,
        Outcome::NotConverged,
        Outcome::TruncatedToNothing,
        Outcome::LeftBox,
        Outcome::NonFinite,
    ];
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Saddle => "saddle",
            Outcome::WrongIndex => "wrong_index",
            Outcome::RefineFailed => "refine_failed",
            Outcome::NotConverged => "not_converged",
            Outcome::TruncatedToNothing => "truncated_to_nothing",
            Outcome::LeftBox => "left_box",
            Outcome::NonFinite => "non_finite",
        }
    }
}

/// A stationary point found by a climbing string and refined.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SaddlePoint {
    pub coords: Vec<f64>,
    pub energy: f64,
    pub max_force: f64,
    /// Eigenvalues of the full Hessian (rattlers included) below `-negative_tol`.
    pub index: usize,
    /// The lowest eigenvalues of the full Hessian, ascending (at most 4).
    pub lowest_eigenvalues: Vec<f64>,
    /// The saddle's own rattlers (for the identity rule).
    pub rattlers: Vec<bool>,
    /// Unit eigenvector of the lowest mode, oriented away from the starting minimum.
    pub unstable_mode: Vec<f64>,
}

/// One climbing string: its kick, its outcome and its cost.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StringAttempt {
    pub string: u64,
    pub seed: u64,
    pub kick_disk: usize,
    pub kick_theta: f64,
    pub outcome: Outcome,
    /// String iterations plus refinement iterations.
    pub iterations: u64,
    pub force_evals: u64,
    pub hessian_evals: u64,
    pub truncations: u64,
    pub seconds: f64,
    /// Negative eigenvalues at the unrefined climbing image under the reference code's rule
    /// (eigenvalues below `reference_negative_tol`), for like-for-like comparison.
    pub index_reference: Option<usize>,
    pub saddle: Option<SaddlePoint>,
    /// The string when it stopped (the path from the minimum to the climbing image).
    #[serde(skip)]
    pub images: Option<Images>,
}

/// The kick of a string: which disk moves and in which direction.
fn kick(
    disks: &HertzDisks,
    start: &MinimumState,
    p: &SearchParams,
    rng: &mut ChaCha8Rng,
) -> (usize, f64, Vec<f64>) {
    let candidates: Vec<usize> = if p.kick_rattlers || start.jamming.rattlers.iter().all(|&r| r) {
        (0..disks.n()).collect()
    } else {
        start.jamming.non_rattlers()
    };
    let disk = candidates[rng.gen_range(0..candidates.len())];
    let theta = rng.gen::<f64>() * std::f64::consts::TAU;
    let mut end = start.coords.clone();
    end[2 * disk] += p.kick * theta.cos();
    end[2 * disk + 1] += p.kick * theta.sin();
    (disk, theta, end)
}

/// Whether every disk centre of `x` is inside the box.
fn in_box(disks: &HertzDisks) -> impl Fn(&[f64]) -> bool + '_ {
    let (lx, ly) = disks.box_size();
    move |x: &[f64]| {
        x.chunks_exact(2)
            .all(|c| (0.0..=lx).contains(&c[0]) && (0.0..=ly).contains(&c[1]))
    }
}

/// Run climbing string number `string` from `start` with seed `seed`, then verify what it
/// converged to: the reference code's index count at the climbing image, a P-RFO refinement
/// (following the string's tangent) to max force below `refine.accept`, and the index by the full
/// Hessian at the refined point with threshold `negative_tol`.
pub fn run_string(
    disks: &HertzDisks,
    start: &MinimumState,
    p: &SearchParams,
    string: u64,
    seed: u64,
) -> StringAttempt {
    let t0 = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (kick_disk, kick_theta, end) = kick(disks, start, p, &mut rng);
    // Cost of the refinements tried during the climb, and the one that succeeded.
    let mut cost = (0u64, 0u64, 0u64);
    let mut handed: Option<Minimized> = None;
    let run = {
        let mut threshold = p.hand_off.map_or(0.0, |h| h.max_force);
        let mut test = |x: &[f64], tau: &[f64], fmax: f64| -> bool {
            let Some(h) = p.hand_off else { return false };
            if fmax > threshold {
                return false;
            }
            cost.2 += 1;
            let s = spectrum(disks.hessian(x));
            let v: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
            if count_negative(&s.values, h.negative_tol) != 1 || dot(&v, tau).abs() < h.min_overlap {
                return false;
            }
            let refined = refine_saddle(disks, x, tau, &p.refine);
            cost.0 += refined.iterations;
            cost.1 += refined.force_evals;
            cost.2 += refined.hessian_evals;
            let moved = Identity::max_displacement2(&refined.x, x);
            if refined.converged && moved < h.max_move * h.max_move && in_box(disks)(&refined.x) {
                handed = Some(refined);
                true
            } else {
                // Not yet in the refinement's reach: climb on and try again closer in.
                tracing::debug!(
                    string,
                    max_force = refined.max_force,
                    moved2 = moved,
                    "hand-off refinement failed"
                );
                threshold *= 0.1;
                false
            }
        };
        let every = p.hand_off.map_or(0, |h| h.every);
        string::climb(
            disks,
            &start.coords,
            &end,
            &p.climb,
            &in_box(disks),
            every,
            &mut test,
        )
    };
    let mut attempt = StringAttempt {
        string,
        seed,
        kick_disk,
        kick_theta,
        outcome: Outcome::NotConverged,
        iterations: run.iterations + cost.0,
        force_evals: run.force_evals + cost.1,
        hessian_evals: cost.2,
        truncations: run.truncations,
        seconds: 0.0,
        index_reference: None,
        saddle: None,
        images: None,
    };
    attempt.outcome = match run.stop {
        StringStop::NotConverged => Outcome::NotConverged,
        StringStop::TruncatedToNothing => Outcome::TruncatedToNothing,
        StringStop::LeftDomain => Outcome::LeftBox,
        StringStop::NonFinite => Outcome::NonFinite,
        StringStop::Converged | StringStop::HandedOff => {
            let climbing = run.images.image(run.images.len() - 1).to_vec();
            let tau = run.images.end_tangent();
            let refined = match handed {
                Some(r) => r,
                None => {
                    let ev = eigenvalues(disks.hessian(&climbing));
                    attempt.index_reference = Some(count_negative(&ev, p.reference_negative_tol));
                    let r = refine_saddle(disks, &climbing, &tau, &p.refine);
                    attempt.iterations += r.iterations;
                    attempt.force_evals += r.force_evals;
                    attempt.hessian_evals += r.hessian_evals + 1;
                    r
                }
            };
            attempt.hessian_evals += 1;
            let (rattlers, _) = jamming::rattlers(disks, &refined.x);
            let (climbing_rattlers, _) = jamming::rattlers(disks, &climbing);
            let near = run.stop == StringStop::HandedOff
                || p.identity
                    .same(&refined.x, &rattlers, &climbing, &climbing_rattlers);
            if !refined.converged || !near || !in_box(disks)(&refined.x) {
                tracing::debug!(
                    string,
                    converged = refined.converged,
                    max_force = refined.max_force,
                    near,
                    moved2 = Identity::max_displacement2(&refined.x, &climbing),
                    "refinement failed"
                );
                Outcome::RefineFailed
            } else {
                let s = spectrum(disks.hessian(&refined.x));
                let index = count_negative(&s.values, p.negative_tol);
                let mut mode: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
                if dot(&mode, &tau) < 0.0 {
                    mode.iter_mut().for_each(|a| *a = -*a);
                }
                attempt.saddle = Some(SaddlePoint {
                    coords: refined.x,
                    energy: refined.energy,
                    max_force: refined.max_force,
                    index,
                    lowest_eigenvalues: s.values.iter().take(4).cloned().collect(),
                    rattlers,
                    unstable_mode: mode,
                });
                if index == 1 {
                    Outcome::Saddle
                } else {
                    Outcome::WrongIndex
                }
            }
        }
    };
    attempt.images = Some(run.images);
    attempt.seconds = t0.elapsed().as_secs_f64();
    attempt
}

/// The path from a saddle down to the minima on both sides.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Connection {
    /// The minimum on the far side of the saddle.
    pub far: MinimumState,
    /// Whether the far end is a converged minimum (the descent reached its tolerance).
    pub far_converged: bool,
    /// The minimum the near side of the saddle descends to.
    pub near: MinimumState,
    /// Whether `near` is the starting minimum by the identity rule (it should be: the saddle is
    /// on the edge of its basin). Recorded, not enforced.
    pub near_is_start: bool,
    /// Times the descended path had more than one maximum and was cut at the first minimum past
    /// the saddle.
    pub one_transition_cuts: u64,
    /// Images from the starting minimum over the saddle to the far minimum.
    pub path: Vec<Vec<f64>>,
    pub path_energies: Vec<f64>,
    pub iterations: u64,
    pub force_evals: u64,
    pub seconds: f64,
}

/// Gradient descent (eqn 6) from `x0` that also samples its trajectory every `spacing` of
/// distance travelled, then the Newton polish if asked.
fn descend(disks: &HertzDisks, x0: &[f64], d: &DescentParams, spacing: f64) -> (Minimized, Vec<Vec<f64>>) {
    let mut x = x0.to_vec();
    let mut g = vec![0.0; x.len()];
    let mut samples = vec![x.clone()];
    let mut iterations = 0;
    let stop_at = if d.polish {
        d.handoff_force
    } else {
        d.step_tol / d.dt
    };
    let min = loop {
        let energy = disks.energy_gradient(&x, &mut g);
        let max_force = max_abs(&g);
        let converged = max_force < stop_at;
        if converged || iterations >= d.max_iter || !energy.is_finite() || !max_force.is_finite() {
            break Minimized {
                x: x.clone(),
                energy,
                max_force,
                iterations,
                force_evals: iterations + 1,
                hessian_evals: 0,
                converged,
            };
        }
        x.iter_mut().zip(&g).for_each(|(a, b)| *a -= d.dt * b);
        iterations += 1;
        let last = samples.last().expect("one sample");
        let dist: f64 = x
            .iter()
            .zip(last)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        if dist >= spacing {
            samples.push(x.clone());
        }
    };
    let min = if d.polish && min.energy.is_finite() {
        let polished = minimize::newton(disks, &min.x, NewtonTarget::Minimum, 1e-15, 60).after(&min);
        Minimized {
            converged: polished.max_force < d.polish_accept,
            ..polished
        }
    } else {
        min
    };
    if samples.last() != Some(&min.x) {
        samples.push(min.x.clone());
    }
    (min, samples)
}

/// Follow a verified saddle down to the minimum on its far side (model.md section 5).
///
/// - `Method::Paper`: the climbing string extended `push` past the saddle along its end tangent,
///   redistributed on `descent.images` images and relaxed by the plain string method (eqn 8)
///   to `descent.ftol` largest change; if the energy along it has more than one maximum, it is cut
///   at the first minimum past the saddle and relaxed again.
/// - `Method::Fast`: gradient descent from `saddle + push v` (v the unstable mode, oriented
///   away from the start) with a Newton polish at the end.
///
/// In both, the near side is checked by a descent from `saddle - push v`.
pub fn connect(
    disks: &HertzDisks,
    start: &MinimumState,
    attempt: &StringAttempt,
    p: &SearchParams,
) -> Option<Connection> {
    let t0 = Instant::now();
    let saddle = attempt.saddle.as_ref()?;
    let d = &p.descent;
    let shift = |sign: f64| -> Vec<f64> {
        saddle
            .coords
            .iter()
            .zip(&saddle.unstable_mode)
            .map(|(x, v)| x + sign * d.push * v)
            .collect()
    };
    let spacing = 0.2 * d.push;
    let (near_min, near_path) = descend(disks, &shift(-1.0), d, spacing);
    let mut iterations = near_min.iterations;
    let mut force_evals = near_min.force_evals;
    let mut cuts = 0;
    let (far_x, far_converged, mut path, mut energies) = match p.method {
        Method::Fast => {
            let (far_min, far_path) = descend(disks, &shift(1.0), d, spacing);
            iterations += far_min.iterations;
            force_evals += far_min.force_evals;
            let mut path: Vec<Vec<f64>> = near_path.into_iter().rev().collect();
            path.push(saddle.coords.clone());
            path.extend(far_path);
            (far_min.x.clone(), far_min.converged, path, Vec::new())
        }
        Method::Paper => {
            let images = attempt.images.as_ref()?;
            let ns = images.len();
            let mut all = images.to_vecs();
            let tau = images.end_tangent();
            let end: Vec<f64> = all[ns - 1]
                .iter()
                .zip(&tau)
                .map(|(x, t)| x + d.push * t)
                .collect();
            all.push(end);
            let mut current = Images::from_images(&all).reparametrise(ns + 1, d.images);
            loop {
                let run = string::relax(disks, current, d.dt, d.step_tol, d.max_iter);
                iterations += run.iterations;
                force_evals += run.force_evals;
                let e = &run.energies;
                let top = (0..e.len()).max_by(|&a, &b| e[a].total_cmp(&e[b])).unwrap_or(0);
                let maxima = (1..e.len() - 1)
                    .filter(|&j| e[j] > e[j - 1] && e[j] >= e[j + 1])
                    .count();
                let cut = (top + 1..e.len() - 1).find(|&j| e[j] <= e[j + 1]);
                match cut {
                    Some(j) if maxima > 1 && cuts < d.max_cuts => {
                        cuts += 1;
                        current = run.images.reparametrise(j + 1, d.images);
                    }
                    _ => {
                        let last = run.images.image(run.images.len() - 1).to_vec();
                        let converged = run.stop == StringStop::Converged;
                        let (far, conv) = if d.polish {
                            let m = minimize::newton(disks, &last, NewtonTarget::Minimum, 1e-15, 60);
                            force_evals += m.force_evals;
                            let ok = m.max_force < d.polish_accept;
                            (m.x, ok)
                        } else {
                            (last, converged)
                        };
                        break (far, conv, run.images.to_vecs(), run.energies.clone());
                    }
                }
            }
        }
    };
    if energies.is_empty() || path.len() != energies.len() {
        let sampled = Images::from_images(&path);
        let images = sampled.reparametrise(sampled.len(), d.images);
        path = images.to_vecs();
        energies = path.iter().map(|x| disks.energy(x)).collect();
    }
    let near = characterise(disks, &near_min.x);
    let far = characterise(disks, &far_x);
    let near_is_start = p.identity.same(
        &near.coords,
        &near.jamming.rattlers,
        &start.coords,
        &start.jamming.rattlers,
    );
    Some(Connection {
        far,
        far_converged,
        near,
        near_is_start,
        one_transition_cuts: cuts,
        path,
        path_energies: energies,
        iterations,
        force_evals,
        seconds: t0.elapsed().as_secs_f64(),
    })
}
