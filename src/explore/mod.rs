//! The per-minimum pipeline of the hydra string method: kick, climb, verify, connect, classify.
//!
//! Pure functions that return values: nothing here writes to a store or spawns threads of its
//! own (the caller decides how to run strings in parallel). Every random choice comes from a
//! generator seeded by [`string_seed`], so a string's result depends only on its
//! [`StringSlot`] (run seed, minimum, string index, and the minimum's number of strings, which
//! stratified kicks share out) and never on thread timing.

mod params;

pub use params::{
    fast_climb_cap, DescentParams, HandOff, Kicks, Method, MinimizeParams, SearchParams, StiffFlow,
};

use crate::model::{max_abs, HertzDisks, Landscape, PairList};
use crate::numerics::flow;
use crate::numerics::identity::Identity;
use crate::numerics::jamming::{self, Jamming, Label};
use crate::numerics::linalg::{count_below, dot, eigenvalues, spectrum, Spectrum};
use crate::numerics::minimize::{self, Minimized, NewtonTarget};
use crate::numerics::saddle::{count_negative, refine_saddle, refine_saddle_from};
use crate::numerics::string::{self, Images, StringStop};
use rand::seq::SliceRandom;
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

/// Where a string sits among the strings of its minimum: its seed and its kick derive from this
/// alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StringSlot {
    /// The run's seed.
    pub run: u64,
    /// The minimum's id.
    pub minimum: u64,
    /// The string's index among the minimum's strings.
    pub string: u64,
    /// How many strings the minimum gets (stratified kicks share the disks and the directions
    /// out among them).
    pub strings: u64,
}

impl StringSlot {
    /// The slots of all `strings` strings of `minimum` in a run with seed `run`, in string
    /// order: the count they share is the count they are.
    pub fn all(run: u64, minimum: u64, strings: u64) -> Vec<StringSlot> {
        (0..strings)
            .map(|string| StringSlot {
                run,
                minimum,
                string,
                strings,
            })
            .collect()
    }

    /// The seed of the string's own generator: [`string_seed`] of (run, minimum, string).
    pub fn seed(&self) -> u64 {
        string_seed(self.run, self.minimum, self.string)
    }

    /// The seed shared by every string of the minimum (the order of its disks under stratified
    /// kicks): that of a string index no run reaches.
    fn shared_seed(&self) -> u64 {
        string_seed(self.run, self.minimum, u64::MAX)
    }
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
    characterise_counted(disks, x).0
}

/// [`characterise`] and what it evaluated: `(force evaluations, Hessians)`, one energy and
/// gradient and [`jamming::analyse_counted`]'s Hessians.
fn characterise_counted(disks: &HertzDisks, x: &[f64]) -> (MinimumState, (u64, u64)) {
    let mut g = vec![0.0; x.len()];
    let energy = disks.energy_gradient(x, &mut g);
    let (jamming, hessians) = jamming::analyse_counted(disks, x);
    let m = MinimumState {
        coords: x.to_vec(),
        energy,
        max_force: max_abs(&g),
        jamming,
    };
    (m, (1, hessians))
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
    let descend = |x: &[f64], ftol: f64| match p.method {
        Method::Paper => minimize::gradient_descent(disks, x, p.dt, ftol, p.max_iter),
        Method::Fast => {
            let fire = minimize::FireParams {
                dt: p.dt,
                ..Default::default()
            };
            minimize::fire(disks, x, fire, ftol, p.max_iter)
        }
    };
    let mut best = descend(x0, p.ftol);
    if p.polish && best.converged {
        // Newton polish; where it stalls (soft modes of a nearly unjammed state), descend to a
        // tighter tolerance and polish again. The result is never worse than the descent.
        let mut ftol = p.ftol;
        for _ in 0..4 {
            let polished = minimize::newton(disks, &best.x, NewtonTarget::Minimum, 1e-15, 60);
            best = if polished.max_force < best.max_force {
                polished.after(&best)
            } else {
                best.after(&polished)
            };
            if best.max_force < 1e-13 {
                break;
            }
            ftol *= 0.01;
            let more = descend(&best.x, ftol);
            best = if more.max_force < best.max_force {
                more.after(&best)
            } else {
                best.after(&more)
            };
        }
        best.converged = best.max_force < p.ftol;
    }
    best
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
    /// The near side of the saddle as the hand-off's check (`hand_off.near_side`) followed it
    /// back to the start; [`connect`] takes it instead of descending again.
    #[serde(skip)]
    pub near_side: Option<NearSide>,
}

/// A descent from the near side of a saddle that came back to the start, and the unstable mode
/// it left the saddle along (`saddle - push mode`).
#[derive(Debug, Clone, PartialEq)]
pub struct NearSide {
    pub mode: Vec<f64>,
    pub descent: Minimized,
    /// The descent's samples, from the point off the saddle to the last one (within the identity
    /// tolerance of the start).
    pub path: Vec<Vec<f64>>,
}

impl StringAttempt {
    /// String `string`'s attempt that reached `saddle`, with no kick or cost recorded: a stored
    /// saddle replayed through [`connect`] (whose fast-mode descents read only the saddle).
    pub fn of_saddle(string: u64, saddle: SaddlePoint) -> Self {
        StringAttempt {
            string,
            seed: 0,
            kick_disk: 0,
            kick_theta: 0.0,
            outcome: Outcome::Saddle,
            iterations: 0,
            force_evals: 0,
            hessian_evals: 0,
            truncations: 0,
            seconds: 0.0,
            index_reference: None,
            saddle: Some(saddle),
            images: None,
            near_side: None,
        }
    }

    /// Drop the path unless the outcome is a saddle: only a saddle's path is read again (by
    /// [`connect`]: the paper's descent starts from it), and a batch that keeps every attempt
    /// until its minimum is committed would otherwise hold strings x images x coordinates.
    pub fn without_unused_path(mut self) -> Self {
        if self.outcome != Outcome::Saddle {
            self.images = None;
            self.near_side = None;
        }
        self
    }
}

/// The kick of a string: which disk moves and in which direction.
///
/// Stratified kicks (`Kicks::Stratified`): with the `n` candidate disks in an order shuffled by
/// the minimum's shared generator, and a phase `phi_j` uniform on [0, 1) for the j-th of them from
/// the same generator, string `s` kicks disk `order[j]`, `j = s mod n`, its turn `t = s div n`
/// among that disk's `m` strings, in the direction `theta = 2 pi frac((t + u) / m + phi_j)` with
/// `u` uniform on [0, 1) from the string's own generator. The phase makes each string's kick
/// uniform over the disks and directions on its own, not only the minimum's strings together.
///
/// Returns the disk, the direction and the kicked copy of the minimum (the end of the initial
/// string).
pub fn kick(
    disks: &HertzDisks,
    start: &MinimumState,
    p: &SearchParams,
    slot: StringSlot,
) -> (usize, f64, Vec<f64>) {
    let rng = &mut ChaCha8Rng::seed_from_u64(slot.seed());
    let candidates: Vec<usize> = if p.kick_rattlers || start.jamming.rattlers.iter().all(|&r| r) {
        (0..disks.n()).collect()
    } else {
        start.jamming.non_rattlers()
    };
    let (disk, theta) = match p.kicks {
        Kicks::Random => {
            let disk = candidates[rng.gen_range(0..candidates.len())];
            (disk, rng.gen::<f64>() * std::f64::consts::TAU)
        }
        Kicks::Stratified => {
            debug_assert!(slot.string < slot.strings, "{slot:?}");
            let (order, phases) = stratification(candidates, slot);
            let n = order.len() as u64;
            let (s, strings) = (slot.string, slot.strings.max(slot.string + 1));
            let (j, turn) = ((s % n) as usize, s / n);
            let turns = strings / n + u64::from(s % n < strings % n);
            let sector = (turn as f64 + rng.gen::<f64>()) / turns as f64;
            (order[j], (sector + phases[j]).fract() * std::f64::consts::TAU)
        }
    };
    let mut end = start.coords.clone();
    end[2 * disk] += p.kick * theta.cos();
    end[2 * disk + 1] += p.kick * theta.sin();
    (disk, theta, end)
}

/// The minimum's order of its candidate disks under stratified kicks and the phase of each
/// disk's sectors (a fraction of the circle), both from the generator of the slot's shared seed.
fn stratification(mut candidates: Vec<usize>, slot: StringSlot) -> (Vec<usize>, Vec<f64>) {
    let shared = &mut ChaCha8Rng::seed_from_u64(slot.shared_seed());
    candidates.shuffle(shared);
    let phases = candidates.iter().map(|_| shared.gen::<f64>()).collect();
    (candidates, phases)
}

/// The eigenvector of the lowest eigenvalue, oriented along `tau` (`v . tau >= 0`): a saddle's
/// unstable mode pointing away from the start.
fn lowest_mode_along(s: &Spectrum, tau: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
    if dot(&v, tau) < 0.0 {
        v.iter_mut().for_each(|a| *a = -*a);
    }
    v
}

/// Whether every disk centre of `x` is inside the box.
fn in_box(disks: &HertzDisks) -> impl Fn(&[f64]) -> bool + '_ {
    let (lx, ly) = disks.box_size();
    move |x: &[f64]| {
        x.chunks_exact(2)
            .all(|c| (0.0..=lx).contains(&c[0]) && (0.0..=ly).contains(&c[1]))
    }
}

/// Run the climbing string of `slot` from `start`, then verify what it converged to: the
/// reference code's index count at the climbing image, a P-RFO refinement (following the string's
/// tangent) to max force below `refine.accept`, and the index by the full Hessian at the refined
/// point with threshold `negative_tol`.
pub fn run_string(
    disks: &HertzDisks,
    start: &MinimumState,
    p: &SearchParams,
    slot: StringSlot,
) -> StringAttempt {
    let t0 = Instant::now();
    let (string, seed) = (slot.string, slot.seed());
    let (kick_disk, kick_theta, end) = kick(disks, start, p, slot);
    // Cost of the refinements tried during the climb, and the one that succeeded.
    let mut cost = (0u64, 0u64, 0u64);
    // The saddle handed off to, with the spectrum at it and the near side's descent when
    // `hand_off.near_side` checked it.
    let mut handed: Option<(Minimized, Option<(Spectrum, NearSide)>)> = None;
    // Saddles a hand-off refined but `hand_off.near_side` refused.
    let mut refused: Vec<Vec<f64>> = Vec::new();
    let run = {
        let mut threshold = p.hand_off.map_or(0.0, |h| h.max_force);
        // Back-off: tests skipped before the next one, and the current interval (in tests).
        let (mut skip, mut interval) = (0u64, 1u64);
        let mut test = |x: &[f64], tau: &[f64], fmax: f64| -> bool {
            let Some(h) = p.hand_off else { return false };
            if fmax > threshold {
                return false;
            }
            if skip > 0 {
                skip -= 1;
                return false;
            }
            let mut failed = || {
                if let Some(max) = h.backoff {
                    interval = (2 * interval).min((max / h.every).max(1));
                    skip = interval - 1;
                }
            };
            cost.2 += 1;
            // The index first, by inertia (most tests end there), then the mode's overlap.
            let hessian = disks.hessian(x);
            if count_below(&hessian, -h.negative_tol) != Some(1) {
                failed();
                return false;
            }
            let s = spectrum(hessian);
            let v: Vec<f64> = s.vectors.column(0).iter().cloned().collect();
            if dot(&v, tau).abs() < h.min_overlap {
                failed();
                return false;
            }
            // (The refinement starts from this spectrum: one decomposition fewer per test that
            // passes.)
            let refined = refine_saddle_from(disks, x, tau, &p.refine, Some(s));
            cost.0 += refined.iterations;
            cost.1 += refined.force_evals;
            cost.2 += refined.hessian_evals;
            let moved = Identity::max_displacement2(&refined.x, x);
            if refined.converged && moved < h.max_move * h.max_move && in_box(disks)(&refined.x) {
                let mut checked = None;
                if h.near_side {
                    let again = refused
                        .iter()
                        .any(|r| Identity::max_displacement2(&refined.x, r) < p.identity.tol);
                    let home = !again && {
                        let s = spectrum(disks.hessian(&refined.x));
                        let mode = lowest_mode_along(&s, tau);
                        let (descent, path, home, energies) =
                            near_side(disks, start, &refined.x, refined.energy, &mode, p, true);
                        cost.0 += descent.iterations;
                        cost.1 += descent.force_evals + energies;
                        cost.2 += descent.hessian_evals + 1;
                        checked = home.then_some((s, NearSide { mode, descent, path }));
                        home
                    };
                    if !home {
                        tracing::debug!(string, again, "hand-off refused: the near side leads elsewhere");
                        if !again {
                            refused.push(refined.x);
                        }
                        failed();
                        return false;
                    }
                }
                handed = Some((refined, checked));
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
                failed();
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
        hessian_evals: run.hessian_evals + cost.2,
        truncations: run.truncations,
        seconds: 0.0,
        index_reference: None,
        saddle: None,
        images: None,
        near_side: None,
    };
    attempt.outcome = match run.stop {
        StringStop::NotConverged => Outcome::NotConverged,
        StringStop::TruncatedToNothing => Outcome::TruncatedToNothing,
        StringStop::LeftDomain => Outcome::LeftBox,
        StringStop::NonFinite => Outcome::NonFinite,
        StringStop::Converged | StringStop::HandedOff => {
            let climbing = run.images.image(run.images.len() - 1).to_vec();
            let tau = run.images.end_tangent();
            // An accepted check left the spectrum at the refined saddle (its Hessian counted there).
            let (refined, checked) = match handed {
                Some(handed) => handed,
                None => {
                    let ev = eigenvalues(disks.hessian(&climbing));
                    attempt.index_reference = Some(count_negative(&ev, p.reference_negative_tol));
                    let r = refine_saddle(disks, &climbing, &tau, &p.refine);
                    attempt.iterations += r.iterations;
                    attempt.force_evals += r.force_evals;
                    attempt.hessian_evals += r.hessian_evals + 1;
                    (r, None)
                }
            };
            let (rattlers, _) = jamming::rattlers(disks, &refined.x);
            let (climbing_rattlers, _) = jamming::rattlers(disks, &climbing);
            let near = run.stop == StringStop::HandedOff
                || p.identity
                    .same(disks, &refined.x, &rattlers, &climbing, &climbing_rattlers);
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
                let (s, near) = checked.map_or_else(
                    || {
                        attempt.hessian_evals += 1;
                        (spectrum(disks.hessian(&refined.x)), None)
                    },
                    |(s, n)| (s, Some(n)),
                );
                let index = count_negative(&s.values, p.negative_tol);
                let mode = lowest_mode_along(&s, &tau);
                // (`connect` takes it only if it left along this mode.)
                attempt.near_side = near;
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

/// Energy differences below this do not make a maximum: a millionth of the energy range along the
/// path (images bunched in a minimum differ by rounding only).
pub fn transition_tol(e: &[f64]) -> f64 {
    let (lo, hi) = e.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
        (a.min(v), b.max(v))
    });
    1e-6 * (hi - lo).max(0.0)
}

/// Maxima of the energy along a path, with hysteresis `tol`: a maximum is a rise of more than
/// `tol` followed by a fall of more than `tol`.
pub fn count_maxima(e: &[f64], tol: f64) -> usize {
    let (mut count, mut rising, mut low, mut high) =
        (0, false, e.first().copied().unwrap_or(0.0), f64::NEG_INFINITY);
    for &v in e {
        if rising {
            if v > high {
                high = v;
            } else if v < high - tol {
                count += 1;
                rising = false;
                low = v;
            }
        } else if v < low {
            low = v;
        } else if v > low + tol {
            rising = true;
            high = v;
        }
    }
    count
}

/// Up to `n` of `points` (always the first and the last), about equally spaced in arc length.
fn pick_by_arc_length(points: &[Vec<f64>], n: usize) -> Vec<Vec<f64>> {
    if points.len() <= n {
        return points.to_vec();
    }
    let mut s = vec![0.0; points.len()];
    for j in 1..points.len() {
        let d: f64 = points[j]
            .iter()
            .zip(&points[j - 1])
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        s[j] = s[j - 1] + d.sqrt();
    }
    let total = s[points.len() - 1];
    let mut picked: Vec<usize> = (0..n)
        .map(|k| {
            let target = total * k as f64 / (n - 1) as f64;
            s.partition_point(|&v| v < target).min(points.len() - 1)
        })
        .collect();
    picked.dedup();
    picked.into_iter().map(|j| points[j].clone()).collect()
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
    /// The descents' steps (`edges.descent_iterations`).
    pub iterations: u64,
    /// What `connect` evaluated (`edges.descent_force_evals`): both descents from the points it
    /// tried off the saddle, the energies along `path` and the characterisation of the ends it
    /// found; except a near side taken from the hand-off's check ([`StringAttempt::near_side`]),
    /// whose cost is the string's. (A `connect` that returns `None` has spent its evaluations
    /// too, and they are in no column.)
    pub force_evals: u64,
    /// Hessians of the same (`edges.descent_hessian_evals`): ROS2's factorisations, the Newton
    /// polishes and those of the ends' characterisation.
    pub hessian_evals: u64,
    pub seconds: f64,
}

/// Descent from `x0` along the gradient flow (eqn 6), sampling the trajectory every `spacing` of
/// distance travelled: explicit Euler with step `dt` (the paper), or Dormand-Prince 5(4) with
/// error control (`flow_tol`), which follows the flow closely enough to end in the basin the flow
/// ends in; with `stiff` (and at most `stiff.max_dim` coordinates), a descent still going after
/// `stiff.after_steps` steps goes on with the L-stable ROS2, whose steps are not held to the
/// stiffest mode's stability limit. With `polish`, each time the max force drops below the
/// hand-off force the Newton polish is tried; it is accepted only if it converges without moving any disk more than
/// `polish_max_move` (a Newton step in a soft direction can otherwise carry the state into another
/// basin), else the descent goes on to a ten times smaller hand-off force.
fn descend(
    disks: &HertzDisks,
    x0: &[f64],
    d: &DescentParams,
    spacing: f64,
    arrived: &dyn Fn(&[f64]) -> bool,
) -> (Minimized, Vec<Vec<f64>>, bool) {
    let mut samples = vec![x0.to_vec()];
    let there = std::cell::Cell::new(false);
    let mut sample = |x: &[f64]| -> bool {
        if arrived(x) {
            there.set(true);
            return false;
        }
        let last = samples.last().expect("one sample");
        let dist: f64 = x
            .iter()
            .zip(last)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        if dist >= spacing {
            samples.push(x.to_vec());
        }
        true
    };
    let mut stop_at = if d.polish {
        d.handoff_force
    } else {
        d.step_tol / d.dt
    };
    let mut x = x0.to_vec();
    let (mut iterations, mut force_evals, mut hessian_evals) = (0u64, 0u64, 0u64);
    let min = loop {
        let budget = d.max_iter.saturating_sub(iterations);
        let stage = match d.flow_tol {
            Some(tol) => {
                // Dormand-Prince for the first `stiff.after_steps` steps, then ROS2 for the rest
                // of the budget (the slow final approach to a soft minimum). `max_iter` caps the
                // steps tried by both together.
                let evals = flow::EVALS_PER_STEP.saturating_mul(budget);
                let stiff = d.stiff.filter(|s| disks.dim() <= s.max_dim);
                let explicit = stiff.map_or(evals, |s| {
                    flow::EVALS_PER_STEP
                        .saturating_mul(s.after_steps.saturating_sub(iterations))
                        .min(evals)
                });
                let dopri = flow::gradient_flow_observed(disks, &x, tol, tol, stop_at, explicit, &mut sample);
                let rest = budget.saturating_sub(dopri.force_evals.div_ceil(flow::EVALS_PER_STEP));
                match stiff {
                    Some(s) if !dopri.converged && !there.get() && rest > 0 && dopri.energy.is_finite() => {
                        let ros2 = flow::ROS2_EVALS_PER_STEP * rest;
                        flow::stiff_flow_observed(disks, &dopri.x, s.tol, s.tol, stop_at, ros2, &mut sample)
                            .after(&dopri)
                    }
                    _ => dopri,
                }
            }
            None => {
                let mut g = vec![0.0; x.len()];
                let mut list = PairList::new();
                let mut steps = 0;
                loop {
                    let energy = disks.energy_gradient_listed(&x, &mut g, &mut list);
                    let max_force = max_abs(&g);
                    if max_force < stop_at || steps >= budget || !energy.is_finite() || !max_force.is_finite()
                    {
                        break Minimized {
                            x: x.clone(),
                            energy,
                            max_force,
                            iterations: steps,
                            force_evals: steps + 1,
                            hessian_evals: 0,
                            converged: max_force < stop_at,
                        };
                    }
                    x.iter_mut().zip(&g).for_each(|(a, b)| *a -= d.dt * b);
                    steps += 1;
                    if !sample(&x) {
                        let energy = disks.energy_gradient(&x, &mut g);
                        break Minimized {
                            x: x.clone(),
                            energy,
                            max_force: max_abs(&g),
                            iterations: steps,
                            // (One evaluation before each of the steps, and this one.)
                            force_evals: steps + 1,
                            hessian_evals: 0,
                            converged: false,
                        };
                    }
                }
            }
        };
        iterations += stage.iterations.max(1);
        force_evals += stage.force_evals;
        hessian_evals += stage.hessian_evals;
        x.clone_from(&stage.x);
        if there.get() {
            break Minimized {
                iterations,
                force_evals,
                hessian_evals,
                ..stage
            };
        }
        if !stage.converged && d.polish && stage.energy.is_finite() {
            // The flow ran out of budget: typically on the way to an unjammed state, where the
            // energy falls as a power of time. Finish with FIRE and a polish, kept only if it
            // stays within 0.01 (the identity tolerance) of where the flow got to.
            let fire = minimize::fire(disks, &stage.x, minimize::FireParams::default(), 1e-13, 20_000);
            let polished = minimize::newton(disks, &fire.x, NewtonTarget::Minimum, 1e-15, 60);
            force_evals += fire.force_evals + polished.force_evals;
            hessian_evals += polished.hessian_evals;
            let best = if polished.max_force < fire.max_force {
                polished
            } else {
                fire
            };
            let moved = Identity::max_displacement2(&best.x, &stage.x).sqrt();
            if best.max_force < d.polish_accept && moved <= 0.01 {
                break Minimized {
                    iterations,
                    force_evals,
                    hessian_evals,
                    converged: true,
                    ..best
                };
            }
        }
        if !stage.converged || !d.polish {
            break Minimized {
                iterations,
                force_evals,
                hessian_evals,
                ..stage
            };
        }
        let polished = minimize::newton(disks, &x, NewtonTarget::Minimum, 1e-15, 60);
        force_evals += polished.force_evals;
        hessian_evals += polished.hessian_evals;
        let moved = Identity::max_displacement2(&polished.x, &x).sqrt();
        if polished.max_force < d.polish_accept && moved <= d.polish_max_move {
            break Minimized {
                iterations,
                force_evals,
                hessian_evals,
                converged: true,
                ..polished
            };
        }
        stop_at *= 0.1;
    };
    if samples.last() != Some(&min.x) {
        samples.push(min.x.clone());
    }
    (min, samples, there.get())
}

/// A point just off a saddle along its unstable mode `v`: `x + sign push v`. If that point is
/// not below the saddle (Hertz contacts that barely touch make the saddle's quadratic region
/// tiny, and far from it the landscape is not quadratic), ten times larger pushes up to 0.01 are
/// tried, then halvings from `push`; a saddle on a contact that just touches can have no downhill
/// point along the mode on one side (the energy grows as push^(9/4) there), and then the point
/// is as close to it as tried. Also the number of energies evaluated.
fn off_saddle(
    disks: &HertzDisks,
    x: &[f64],
    energy: f64,
    v: &[f64],
    sign: f64,
    push: f64,
) -> (Vec<f64>, u64) {
    let at = |push: f64| -> Vec<f64> { x.iter().zip(v).map(|(x, v)| x + sign * push * v).collect() };
    let larger = std::iter::successors(Some(push), |p| (p * 10.0 <= 0.010_000_1).then_some(p * 10.0));
    let smaller = std::iter::successors(Some(push * 0.5), |p| (*p > 1e-8).then_some(p * 0.5));
    let mut evals = 0;
    let point = larger
        .chain(smaller)
        .map(at)
        .find(|x| {
            evals += 1;
            disks.energy(x) < energy
        })
        .unwrap_or_else(|| at(1e-8));
    (point, evals)
}

/// The descent from the near side of a saddle (`x - push v`, `v` its unstable mode oriented away
/// from the start), sampled along the way, whether it came back to `start`, and the energies the
/// `below_ends` test evaluated (not in the descent's `force_evals`, which counts those of the
/// points tried off the saddle). It only has to
/// show that: it stops as soon as every non-rattler of the start is within the identity
/// tolerance of its place there, and with `below_ends` (the hand-off's check, which needs no
/// minimum) as soon as it is elsewhere with an energy below the start's, which a flow to the
/// start never reaches.
fn near_side(
    disks: &HertzDisks,
    start: &MinimumState,
    x: &[f64],
    energy: f64,
    v: &[f64],
    p: &SearchParams,
    below_ends: bool,
) -> (Minimized, Vec<Vec<f64>>, bool, u64) {
    let (d, tol) = (&p.descent, p.identity.tol);
    let start_disks: Vec<usize> = start.jamming.non_rattlers();
    let below = std::cell::Cell::new(false);
    // Energies evaluated by the `below_ends` test.
    let energies = std::cell::Cell::new(0u64);
    let home = |x: &[f64]| {
        let back = start_disks.iter().all(|&i| {
            let (dx, dy) = (
                x[2 * i] - start.coords[2 * i],
                x[2 * i + 1] - start.coords[2 * i + 1],
            );
            dx * dx + dy * dy < tol
        });
        if back || !below_ends {
            return back;
        }
        energies.set(energies.get() + 1);
        let gone = disks.energy(x) < start.energy - 1e-12 * start.energy.abs();
        below.set(gone);
        gone
    };
    let spacing = 0.2 * d.push.max(1e-3);
    let (x0, pushes) = off_saddle(disks, x, energy, v, -1.0, d.push);
    let (mut m, path, there) = descend(disks, &x0, d, spacing, &home);
    m.force_evals += pushes;
    (m, path, there && !below.get(), energies.get())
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
/// In both, the near side is checked by a descent from `saddle - push v`, or taken from the
/// attempt when the hand-off's check already followed it home along the same `v`.
pub fn connect(
    disks: &HertzDisks,
    start: &MinimumState,
    attempt: &StringAttempt,
    p: &SearchParams,
) -> Option<Connection> {
    let t0 = Instant::now();
    let saddle = attempt.saddle.as_ref()?;
    let d = &p.descent;
    let shift = |sign: f64| {
        off_saddle(
            disks,
            &saddle.coords,
            saddle.energy,
            &saddle.unstable_mode,
            sign,
            d.push,
        )
    };
    let spacing = 0.2 * d.push.max(1e-3);
    // The near side's cost, where it ended unless back at the start, and its samples. The
    // hand-off's check may have followed it home already: the same descent (its early exit below
    // the start's energy did not fire), with its cost in the string's.
    let (cost, near_end, mut near_path) = match &attempt.near_side {
        Some(n) if n.mode == saddle.unstable_mode => ((0, 0, 0), None, n.path.clone()),
        _ => {
            let (m, path, home, _) = near_side(
                disks,
                start,
                &saddle.coords,
                saddle.energy,
                &saddle.unstable_mode,
                p,
                false,
            );
            (
                (m.iterations, m.force_evals, m.hessian_evals),
                (!home).then_some(m.x),
                path,
            )
        }
    };
    let near_home = near_end.is_none();
    if near_home {
        // Arrived within the identity tolerance of the start: the path begins at the start itself.
        near_path.push(start.coords.clone());
    }
    let (mut iterations, mut force_evals, mut hessian_evals) = cost;
    let mut cuts = 0;
    let (far_x, far_converged, mut path, mut energies) = match p.method {
        Method::Fast => {
            let (x0, pushes) = shift(1.0);
            let (far_min, far_path, _) = descend(disks, &x0, d, spacing, &|_| false);
            iterations += far_min.iterations;
            force_evals += far_min.force_evals + pushes;
            hessian_evals += far_min.hessian_evals;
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
                let tol = transition_tol(e);
                let maxima = count_maxima(e, tol);
                let cut = (top + 1..e.len() - 1).find(|&j| e[j] + tol <= e[j + 1]);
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
                            hessian_evals += m.hessian_evals;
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
        // Points of the trajectories themselves, about equally spaced in arc length: an
        // interpolation between the flow's steps would cut corners of a curved valley.
        path = pick_by_arc_length(&path, d.images);
        energies = path.iter().map(|x| disks.energy(x)).collect();
        force_evals += path.len() as u64;
    }
    let (near, near_cost) =
        near_end.map_or_else(|| (start.clone(), (0, 0)), |x| characterise_counted(disks, &x));
    let (far, far_cost) = characterise_counted(disks, &far_x);
    force_evals += near_cost.0 + far_cost.0;
    hessian_evals += near_cost.1 + far_cost.1;
    let finite = |m: &MinimumState| m.energy.is_finite() && m.coords.iter().all(|v| v.is_finite());
    // A saddle where a contact just touches can have no downhill side at all: a descent that ends
    // no lower than the saddle found no minimum beyond it.
    let below = |m: &MinimumState| m.energy < saddle.energy - 1e-12 * saddle.energy.abs();
    if !below(&far) || !below(&near) {
        tracing::warn!(
            string = attempt.string,
            "the descent from a saddle did not go below it; no edge recorded"
        );
        return None;
    }
    if !finite(&near) || !finite(&far) || path.iter().flatten().any(|v| !v.is_finite()) {
        tracing::warn!(
            string = attempt.string,
            "the descent from a saddle became non-finite; no edge recorded"
        );
        return None;
    }
    // (A start without non-rattlers is home to every descent: only the identity rule decides.)
    let near_is_start = (near_home && start.jamming.rattlers.iter().any(|&r| !r))
        || p.identity.same(
            disks,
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
        hessian_evals,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::start_minimum;
    use std::collections::BTreeMap;

    /// The kicks of `strings` strings of one minimum: (disk, direction) in string order.
    fn kicks_of(
        disks: &HertzDisks,
        start: &MinimumState,
        p: &SearchParams,
        run: u64,
        strings: u64,
    ) -> Vec<(usize, f64)> {
        StringSlot::all(run, 9, strings)
            .into_iter()
            .map(|slot| {
                let (disk, theta, end) = kick(disks, start, p, slot);
                // The end of the initial string is the minimum with that disk moved by the kick.
                for (i, (&e, &s)) in end.iter().zip(&start.coords).enumerate() {
                    let want = match (i / 2 == disk, i % 2) {
                        (false, _) => s,
                        (true, 0) => s + p.kick * theta.cos(),
                        (true, _) => s + p.kick * theta.sin(),
                    };
                    assert_eq!(e, want, "coordinate {i} of {slot:?}'s kick");
                }
                (disk, theta)
            })
            .collect()
    }

    #[test]
    fn stratified_kicks_share_the_disks_and_the_directions_out_evenly() {
        let disks = HertzDisks::paper();
        let mut start = characterise(&disks, &start_minimum());
        // Two rattlers of our choosing: 17 candidate disks.
        start.jamming.rattlers = (0..disks.n()).map(|i| i == 3 || i == 7).collect();
        let p = SearchParams::fast();
        assert_eq!(p.kicks, Kicks::Stratified);
        assert!(!p.kick_rattlers);
        let n = 17u64;
        let mut kicked_by_small_runs = std::collections::BTreeSet::new();
        for strings in [1u64, 5, 16, 17, 18, 128, 130] {
            for run in 1..=20u64 {
                let kicks = kicks_of(&disks, &start, &p, run, strings);
                assert_eq!(kicks, kicks_of(&disks, &start, &p, run, strings));
                let mut per_disk: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
                for &(disk, theta) in &kicks {
                    assert!(disk != 3 && disk != 7, "rattler {disk} kicked");
                    per_disk.entry(disk).or_default().push(theta);
                }
                assert_eq!(per_disk.len() as u64, strings.min(n), "{strings} strings");
                let slot = StringSlot {
                    run,
                    minimum: 9,
                    string: 0,
                    strings,
                };
                let (order, phases) = stratification(start.jamming.non_rattlers(), slot);
                for (disk, thetas) in &per_disk {
                    let m = thetas.len() as u64;
                    assert!(
                        m == strings / n || m == strings.div_ceil(n),
                        "{strings} strings: disk {disk} kicked {m} times"
                    );
                    // One direction in each of the disk's m equal sectors, which start at the
                    // disk's phase.
                    let phase = phases[order.iter().position(|d| d == disk).expect("a candidate")];
                    let mut sectors: Vec<f64> = thetas
                        .iter()
                        .map(|t| (t / std::f64::consts::TAU - phase).rem_euclid(1.0) * m as f64)
                        .collect();
                    sectors.sort_by(f64::total_cmp);
                    for (i, &sector) in sectors.iter().enumerate() {
                        assert!(
                            (sector - (i as f64 + 0.5)).abs() <= 0.5 + 1e-9,
                            "{strings} strings: disk {disk}'s kick {i} of {m} in sector {sector}"
                        );
                    }
                }
                if strings == 5 {
                    kicked_by_small_runs.extend(per_disk.into_keys());
                }
            }
        }
        // Which disks a few strings kick depends on the run, not on the disks' numbering.
        assert_eq!(kicked_by_small_runs.len() as u64, n);
        // Other runs, other directions.
        assert_ne!(
            kicks_of(&disks, &start, &p, 1, 128),
            kicks_of(&disks, &start, &p, 2, 128)
        );
        // Each string's kick is uniform on its own: string 0 of 128 over 400 runs, by quadrant
        // (100 expected in each; without the phases all would be in the first eighth).
        let mut quadrants = [0; 4];
        for run in 1..=400u64 {
            let slot = StringSlot {
                run,
                minimum: 9,
                string: 0,
                strings: 128,
            };
            let (_, theta, _) = kick(&disks, &start, &p, slot);
            assert!((0.0..std::f64::consts::TAU).contains(&theta), "{theta}");
            quadrants[(theta / std::f64::consts::FRAC_PI_2) as usize] += 1;
        }
        assert!(quadrants.iter().all(|&q| q > 60), "{quadrants:?}");
    }

    #[test]
    fn random_kicks_depend_on_the_strings_own_seed_alone() {
        let disks = HertzDisks::paper();
        let start = characterise(&disks, &start_minimum());
        let p = SearchParams::paper();
        assert_eq!(p.kicks, Kicks::Random);
        let kicks = kicks_of(&disks, &start, &p, 1, 128);
        assert_eq!(kicks[..16], kicks_of(&disks, &start, &p, 1, 16)[..]);
        // The paper's draw: disk and direction from the first two numbers of the string's
        // generator.
        for (k, &(disk, theta)) in kicks.iter().enumerate() {
            let mut rng = ChaCha8Rng::seed_from_u64(string_seed(1, 9, k as u64));
            assert_eq!(disk, rng.gen_range(0..disks.n()));
            assert_eq!(theta, rng.gen::<f64>() * std::f64::consts::TAU);
        }
        // An iid draw does not share 128 strings out as evenly as the stratified one.
        let mut counts = vec![0; disks.n()];
        kicks.iter().for_each(|&(d, _)| counts[d] += 1);
        assert!(counts.iter().max().unwrap() - counts.iter().min().unwrap() > 1);
    }

    #[test]
    fn maxima_with_hysteresis() {
        assert_eq!(count_maxima(&[0.0, 1.0, 0.0], 0.1), 1);
        assert_eq!(count_maxima(&[0.0, 1.0, 0.5, 2.0, 0.0], 0.1), 2);
        // Rounding-level wiggles in a flat stretch are not maxima.
        assert_eq!(
            count_maxima(&[1.0, 1.0 + 1e-15, 1.0, 1.0 + 1e-15, 2.0, 1.5], 1e-6),
            1
        );
        // A path that ends at its top has no maximum.
        assert_eq!(count_maxima(&[0.0, 1.0, 2.0], 0.1), 0);
        assert_eq!(count_maxima(&[], 0.1), 0);
    }

    #[test]
    fn arc_length_picks_keep_the_ends() {
        let pts: Vec<Vec<f64>> = (0..100).map(|k| vec![(k as f64).powi(2), 0.0]).collect();
        let picked = pick_by_arc_length(&pts, 10);
        assert!(picked.len() <= 10 && picked.len() >= 8);
        assert_eq!(picked.first(), pts.first());
        assert_eq!(picked.last(), pts.last());
    }
}
