//! The string method and its climbing variant (paper section 3, eqns 8-10; model.md sections 4
//! and 5).
//!
//! A string is `N_s` images `phi_1..phi_Ns` of the coordinate vector, kept equally spaced in arc
//! length by linear interpolation after every step.

use super::linalg::{dot, largest_eigenvalue, norm};
use super::with_avx2;
use crate::model::{max_abs, Landscape, PairList};

/// Images of a string, each a coordinate vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Images {
    pub dim: usize,
    /// `ns * dim` numbers, image after image.
    pub data: Vec<f64>,
}

impl Images {
    /// `ns` images linearly interpolated from `a` to `b`.
    pub fn linear(a: &[f64], b: &[f64], ns: usize) -> Self {
        let dim = a.len();
        let mut data = Vec::with_capacity(ns * dim);
        for j in 0..ns {
            let t = j as f64 / (ns - 1) as f64;
            data.extend(a.iter().zip(b).map(|(p, q)| p + t * (q - p)));
        }
        Self { dim, data }
    }

    pub fn from_images(images: &[Vec<f64>]) -> Self {
        Self {
            dim: images[0].len(),
            data: images.concat(),
        }
    }

    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn image(&self, j: usize) -> &[f64] {
        &self.data[j * self.dim..(j + 1) * self.dim]
    }
    pub fn image_mut(&mut self, j: usize) -> &mut [f64] {
        &mut self.data[j * self.dim..(j + 1) * self.dim]
    }
    pub fn to_vecs(&self) -> Vec<Vec<f64>> {
        (0..self.len()).map(|j| self.image(j).to_vec()).collect()
    }

    /// Unit tangent at the last image, `(phi_N - phi_(N-1)) / |phi_N - phi_(N-1)|` (zero if the
    /// two coincide).
    pub fn end_tangent(&self) -> Vec<f64> {
        let mut t = vec![0.0; self.dim];
        self.end_tangent_into(&mut t);
        t
    }

    /// [`Images::end_tangent`] into `t` (of length `dim`).
    pub fn end_tangent_into(&self, t: &mut [f64]) {
        let n = self.len();
        for ((ta, a), b) in t.iter_mut().zip(self.image(n - 1)).zip(self.image(n - 2)) {
            *ta = a - b;
        }
        let len = norm(t);
        if len > 0.0 {
            t.iter_mut().for_each(|a| *a /= len);
        }
    }

    /// The first `keep` images redistributed as `ns` images equally spaced in arc length.
    pub fn reparametrise(&self, keep: usize, ns: usize) -> Self {
        let mut out = Self {
            dim: self.dim,
            data: Vec::with_capacity(ns * self.dim),
        };
        self.reparametrise_into(keep, ns, &mut out, &mut Vec::new());
        out
    }

    /// [`Images::reparametrise`] into `out` (its buffer reused), with `cumulative` as scratch:
    /// the climbing loop does this every iteration.
    pub fn reparametrise_into(&self, keep: usize, ns: usize, out: &mut Images, cumulative: &mut Vec<f64>) {
        with_avx2(
            #[inline(always)]
            || self.reparametrise_body(keep, ns, out, cumulative),
        )
    }

    #[inline(always)]
    fn reparametrise_body(&self, keep: usize, ns: usize, out: &mut Images, cumulative: &mut Vec<f64>) {
        let dim = self.dim;
        out.dim = dim;
        out.data.clear();
        cumulative.clear();
        cumulative.resize(keep, 0.0);
        // The squared lengths of the segments first, four at a time (then one at a time).
        let mut j = 1;
        while j + 4 <= keep {
            cumulative[j..j + 4].copy_from_slice(&self.squared_lengths::<4>(j));
            j += 4;
        }
        for j in j..keep {
            cumulative[j] = self.squared_lengths::<1>(j)[0];
        }
        for j in 1..keep {
            cumulative[j] = cumulative[j - 1] + cumulative[j].sqrt();
        }
        let total = cumulative[keep - 1];
        if total.is_nan() || total <= 0.0 {
            for _ in 0..ns {
                out.data.extend_from_slice(self.image(0));
            }
            return;
        }
        let mut seg = 1;
        for k in 0..ns {
            let target = total * k as f64 / (ns - 1) as f64;
            if k == ns - 1 {
                out.data.extend_from_slice(self.image(keep - 1));
                break;
            }
            while seg < keep - 1 && cumulative[seg] < target {
                seg += 1;
            }
            let (s0, s1) = (cumulative[seg - 1], cumulative[seg]);
            let t = if s1 > s0 { (target - s0) / (s1 - s0) } else { 0.0 };
            let (a, b) = (self.image(seg - 1), self.image(seg));
            out.data.extend(a.iter().zip(b).map(|(p, q)| p + t * (q - p)));
        }
    }

    /// `|x_k - x_{k-1}|^2` for the `L` segments `k = j..j + L`, each summed in coordinate order:
    /// `L` independent chains of additions that run at once.
    fn squared_lengths<const L: usize>(&self, j: usize) -> [f64; L] {
        let segments: [(&[f64], &[f64]); L] =
            std::array::from_fn(|l| (self.image(j + l), self.image(j + l - 1)));
        let mut d = [0.0; L];
        for c in 0..self.dim {
            for (dl, (a, b)) in d.iter_mut().zip(&segments) {
                *dl += (a[c] - b[c]) * (a[c] - b[c]);
            }
        }
        d
    }

    /// Largest coordinate difference between two strings of the same shape (NaN differences
    /// are skipped, as by `f64::max`). Several running maxima, so that the loop is not one chain
    /// of dependent comparisons; a maximum does not depend on the order, so the result is that of
    /// a single pass.
    pub fn max_change(&self, other: &Images) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && self.data.len() == other.data.len() {
            // SAFETY: the CPU has AVX2 (just detected), all that the function requires.
            return unsafe { max_change_avx2(&self.data, &other.data) };
        }
        max_change_lanes(&self.data, &other.data)
    }
}

/// [`Images::max_change`] in four lanes, for any CPU.
fn max_change_lanes(a: &[f64], b: &[f64]) -> f64 {
    let mut lanes = [0.0_f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            lanes[l] = lanes[l].max((x[l] - y[l]).abs());
        }
    }
    let tail = ra.iter().zip(rb).fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()));
    lanes.iter().fold(tail, |m, &v| m.max(v))
}

/// [`Images::max_change`] with AVX2, eight lanes: `vmaxpd(d, m)` is `d > m ? d : m`, so a NaN
/// difference leaves the maximum as it is (as `f64::max` does; the running maxima are never NaN),
/// and a maximum does not depend on the order.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn max_change_avx2(a: &[f64], b: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    assert_eq!(a.len(), b.len());
    let abs = _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX));
    let (mut m0, mut m1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let mut k = 0;
    while k + 8 <= a.len() {
        // SAFETY: `k + 8 <= len` for both slices (asserted equal).
        let (x0, y0, x1, y1) = unsafe {
            (
                _mm256_loadu_pd(a.as_ptr().add(k)),
                _mm256_loadu_pd(b.as_ptr().add(k)),
                _mm256_loadu_pd(a.as_ptr().add(k + 4)),
                _mm256_loadu_pd(b.as_ptr().add(k + 4)),
            )
        };
        m0 = _mm256_max_pd(_mm256_and_pd(_mm256_sub_pd(x0, y0), abs), m0);
        m1 = _mm256_max_pd(_mm256_and_pd(_mm256_sub_pd(x1, y1), abs), m1);
        k += 8;
    }
    let mut lanes = [0.0_f64; 8];
    // SAFETY: `lanes` holds 8 f64.
    unsafe {
        _mm256_storeu_pd(lanes.as_mut_ptr(), m0);
        _mm256_storeu_pd(lanes.as_mut_ptr().add(4), m1);
    }
    let tail = a[k..]
        .iter()
        .zip(&b[k..])
        .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()));
    lanes.iter().fold(tail, |m, &v| m.max(v))
}

/// `(v . q, v . v)`, each summed in four interleaved partial sums `k mod 4` (then the tail)
/// added as `((s0 + s1) + (s2 + s3)) + tail`.
fn turn_and_speed2(v: &[f64], q: &[f64]) -> (f64, f64) {
    let (cv, cq) = (v.chunks_exact(4), q.chunks_exact(4));
    let (rv, rq) = (cv.remainder(), cq.remainder());
    let (mut t, mut s) = ([0.0_f64; 4], [0.0_f64; 4]);
    for (a, b) in cv.zip(cq) {
        for l in 0..4 {
            t[l] += a[l] * b[l];
            s[l] += a[l] * a[l];
        }
    }
    let (tt, ts) = rv
        .iter()
        .zip(rq)
        .fold((0.0_f64, 0.0_f64), |(x, y), (a, b)| (x + a * b, y + a * a));
    (
        ((t[0] + t[1]) + (t[2] + t[3])) + tt,
        ((s[0] + s[1]) + (s[2] + s[3])) + ts,
    )
}

/// Whether `v . q >= 0` is certain for the sum in any order, from a sum over sixteen interleaved
/// partial sums (no long chain of dependent additions) and its error bound. Every order adds the
/// same rounded products `p_k`, and a sum of `n` terms in any order is within `gamma_(n-1) sum
/// |p_k|` of the exact one (`gamma_m = m u / (1 - m u)`, `u = eps / 2`; additions of subnormals
/// are exact), so two orders differ by at most about `(n - 1) eps A`, with `A` the computed `sum
/// |p_k|`. `2 n eps A + 4 n 2^-1074` bounds that about twice over (the second term for `2 n eps
/// A` underflowing). False when it is not certain, and for NaN or infinite terms (an infinite or
/// NaN bound): the caller then sums in its own order.
/// (Inlined into the climbing loop, so compiled as the loop is.)
#[inline(always)]
fn surely_not_negative(v: &[f64], q: &[f64]) -> bool {
    debug_assert_eq!(v.len(), q.len());
    let (cv, cq) = (v.chunks_exact(16), q.chunks_exact(16));
    let (rv, rq) = (cv.remainder(), cq.remainder());
    let (mut t, mut a) = ([0.0_f64; 16], [0.0_f64; 16]);
    for (x, y) in cv.zip(cq) {
        for l in 0..16 {
            t[l] += x[l] * y[l];
        }
        for l in 0..16 {
            a[l] += (x[l] * y[l]).abs();
        }
    }
    for (l, (x, y)) in rv.iter().zip(rq).enumerate() {
        t[l] += x * y;
        a[l] += (x * y).abs();
    }
    let (turn, abs) = (t.iter().sum::<f64>(), a.iter().sum::<f64>());
    let n = v.len() as f64;
    let bound = 2.0 * n * f64::EPSILON * abs + 4.0 * n * f64::from_bits(1);
    turn > bound
}

/// A test of the climbing image (coordinates, unit tangent, max force) that ends the climb when
/// true.
pub type HandOffTest<'a> = dyn FnMut(&[f64], &[f64], f64) -> bool + 'a;

/// The most numbers (images x coordinates) one string may hold in each of its arrays: 2^23, 64 MiB
/// of them, some 0.5 GiB for a string's working arrays. 220,752 images of the 19-disk system,
/// 4096 of 1024 disks; the paper's strings have 30 (climbing) and 60 (descending).
pub const MAX_STRING_NUMBERS: usize = 1 << 23;

/// The most numbers (strings x images x coordinates) the paths of one minimum's strings may hold:
/// 2^28, 2 GiB. A saddle's path is kept until the minimum's transaction (the paper's descent starts
/// from it), so this bounds a batch whose strings all reach saddles.
pub const MAX_BATCH_NUMBERS: usize = 1 << 28;

/// Why `images` images of `dim` coordinates make no string: fewer than 3, or more numbers than
/// [`MAX_STRING_NUMBERS`].
pub fn images_refused(images: usize, dim: usize) -> Option<String> {
    if images < 3 {
        Some(format!("must be at least 3, got {images}"))
    } else if images.saturating_mul(dim) > MAX_STRING_NUMBERS {
        Some(format!(
            "must be at most {} for {} disks (images x {dim} coordinates at most 2^23), got {images}",
            MAX_STRING_NUMBERS / dim.max(1),
            dim / 2
        ))
    } else {
        None
    }
}

/// Why `strings` strings of `images` images of `dim` coordinates are too many for one minimum:
/// more numbers than [`MAX_BATCH_NUMBERS`].
pub fn batch_refused(strings: u64, images: usize, dim: usize) -> Option<String> {
    let per = images.saturating_mul(dim).max(1);
    (usize::try_from(strings).map_or(true, |s| s.saturating_mul(per) > MAX_BATCH_NUMBERS)).then(|| {
        format!(
            "must be at most {} with {images} images for {} disks (strings x images x {dim} coordinates at most 2^28), got {strings}",
            MAX_BATCH_NUMBERS / per,
            dim / 2
        )
    })
}

/// Parameters of a climbing string.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClimbParams {
    /// Images `N_s` (paper: 30).
    pub images: usize,
    /// Climbing speed `nu > 1` (paper: 2.0).
    pub nu: f64,
    /// Time step (paper: 0.1).
    pub dt: f64,
    /// Converged when the largest change of any coordinate of any image in one step is below this
    /// (paper's text: 1e-7; the reference code: 1e-6).
    pub step_tol: f64,
    /// If set, also require the climbing image's largest force component below this (the
    /// reference code: 1e-6).
    pub force_tol: Option<f64>,
    /// Iteration cap (paper: 5e5).
    pub max_iter: u64,
    /// The energy must fall by more than this between neighbouring images to cut the string.
    /// Without it, rounding (a rattler's free motion changes the energy by 1e-21) and the first
    /// image relaxing below an unpolished start (about f^2 / lambda, up to 1e-10 at a start with
    /// max force 1e-6) cut strings to nothing. 1e-9 is the reference code's choice; fast mode
    /// starts from polished minima and uses 1e-13.
    pub truncation_tol: f64,
    /// If set, an iteration whose largest coordinate change would exceed this takes the smaller
    /// step `dt' = dt max_move / max change` (an adaptive step: resolves the path where the forces
    /// are large, takes long steps where it creeps; `dt` must stay below the stability limit
    /// `2 / lambda_max`). None (the default, the paper's rule) is a fixed step.
    #[serde(default)]
    pub max_move: Option<f64>,
    /// If set, the step is at most `stability / lambda_max` with `lambda_max` the largest
    /// Hessian eigenvalue at the start (explicit Euler is stable below `2 / lambda_max`; a step
    /// near the limit leaves the stiffest mode jittering at the `max_move` cap instead of
    /// relaxing). None (the default) takes `dt` as it is.
    #[serde(default)]
    pub stability: Option<f64>,
}

impl Default for ClimbParams {
    fn default() -> Self {
        Self {
            images: 30,
            nu: 2.0,
            dt: 0.1,
            step_tol: 1e-7,
            force_tol: None,
            max_iter: 500_000,
            truncation_tol: 1e-9,
            max_move: None,
            stability: None,
        }
    }
}

/// How a string evolution stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StringStop {
    Converged,
    /// Stopped by the caller's hand-off test (the climbing image is ready for a Newton-type
    /// refinement).
    HandedOff,
    NotConverged,
    /// The energy decreased right after the first image: nothing of the string is left.
    TruncatedToNothing,
    /// A disk of the climbing image left the domain (through a wall).
    LeftDomain,
    /// An energy or a coordinate stopped being finite.
    NonFinite,
}

/// The state of a string when its evolution stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct StringRun {
    pub stop: StringStop,
    pub iterations: u64,
    pub force_evals: u64,
    /// The start's Hessian, for the stability limit of the step (`ClimbParams::stability`).
    pub hessian_evals: u64,
    /// Times the string was cut at a decrease of the energy.
    pub truncations: u64,
    pub images: Images,
    /// Energies at the images of `images` (as last evaluated).
    pub energies: Vec<f64>,
}

/// Climbing string (eqns 8-10 with dt): from `start` (a minimum, held fixed) towards `end`.
/// Images `2..N_s-1` follow `phi <- phi - dt grad E`; the last climbs,
/// `phi_N <- phi_N - dt (grad E - nu (grad E . tau) tau)` with `tau = unit(phi_N - phi_(N-1))`.
/// At the first image whose energy is below its predecessor's (by more than `truncation_tol`) the
/// string is cut there and the
/// `N_s` images redistributed on what remains (monotonicity). `in_domain` tells when the climbing
/// image has gone through a wall. Every `check_every` iterations `hand_off(climbing image,
/// tangent, max force)` may end the climb early.
pub fn climb<L: Landscape + ?Sized>(
    l: &L,
    start: &[f64],
    end: &[f64],
    p: &ClimbParams,
    in_domain: &dyn Fn(&[f64]) -> bool,
    check_every: u64,
    hand_off: &mut HandOffTest<'_>,
) -> StringRun {
    // The loop's passes over the string (velocities, the step, the redistribution) go element by
    // element: compiled for AVX2, they give the same bits.
    with_avx2(
        #[inline(always)]
        || {
            let ns = p.images;
            let dim = start.len();
            let hessian_evals = u64::from(p.stability.is_some());
            let mut dt_max = match p.stability {
                Some(c) => {
                    let lambda = largest_eigenvalue(&l.hessian(start), 50);
                    if lambda > 0.0 {
                        p.dt.min(c / lambda)
                    } else {
                        p.dt
                    }
                }
                None => p.dt,
            };
            let mut images = Images::linear(start, end, ns);
            let mut energies = vec![0.0; ns];
            let mut grads = vec![0.0; ns * dim];
            let (mut velocity, mut previous) = (vec![0.0; (ns - 1) * dim], vec![0.0; (ns - 1) * dim]);
            // Buffers reused by every step: the moved string, its redistribution, arc lengths.
            let (mut moved, mut next) = (images.clone(), images.clone());
            let mut cumulative = Vec::with_capacity(ns);
            let mut tau = vec![0.0; dim];
            // One pair list per image: each moves a little per step. (The first, the fixed start, only
            // ever needs its energy: its list stays empty.)
            let mut lists = vec![PairList::new(); ns];
            energies[0] = l.energy(start);
            let (mut iterations, mut force_evals, mut truncations) = (0u64, 1u64, 0u64);
            // Ends the climb with the string as it is.
            macro_rules! finish {
                ($stop:expr) => {
                    return StringRun {
                        stop: $stop,
                        iterations,
                        force_evals,
                        hessian_evals,
                        truncations,
                        images,
                        energies,
                    }
                };
            }
            loop {
                for j in 1..ns {
                    energies[j] = l.energy_gradient_listed(
                        images.image(j),
                        &mut grads[j * dim..(j + 1) * dim],
                        &mut lists[j],
                    );
                }
                force_evals += (ns - 1) as u64;
                if energies.iter().any(|e| !e.is_finite()) {
                    finish!(StringStop::NonFinite);
                }
                if iterations >= p.max_iter {
                    finish!(StringStop::NotConverged);
                }
                iterations += 1;
                // Monotonicity: cut at the first decrease.
                if let Some(j) = (1..ns).find(|&j| energies[j] < energies[j - 1] - p.truncation_tol) {
                    truncations += 1;
                    if j == 1 {
                        finish!(StringStop::TruncatedToNothing);
                    }
                    images = images.reparametrise(j, ns);
                    continue;
                }
                let climbing_force = max_abs(&grads[(ns - 1) * dim..]);
                images.end_tangent_into(&mut tau);
                if check_every > 0
                    && iterations % check_every == 0
                    && hand_off(images.image(ns - 1), &tau, climbing_force)
                {
                    finish!(StringStop::HandedOff);
                }
                let g = &grads[(ns - 1) * dim..];
                let gt = dot(g, &tau);
                // The velocity of every moving image: -grad E inside, the climbing rule at the end.
                for (va, ga) in velocity.iter_mut().zip(&grads[dim..(ns - 1) * dim]) {
                    *va = -ga;
                }
                for ((va, ga), ta) in velocity[(ns - 2) * dim..].iter_mut().zip(g).zip(&tau) {
                    *va = -(ga - p.nu * gt * ta);
                }
                // A velocity that reverses the last one and grows is a stiff mode oscillating with
                // a growing amplitude: the step is above the stability limit somewhere along the string
                // (the curvature there is higher than at the start). The test is `turn < 0` and `|v|^2 >
                // |previous|^2`, each sum over four interleaved partial sums (`turn_and_speed2`). Most
                // steps turn by less than 90 degrees, which a cheaper sum in another order shows with
                // certainty (`surely_not_negative`): only the other steps sum in the test's order, and
                // `previous` still holds the last velocity. The decisions are those of the test at every
                // step, so the bits are too.
                if p.stability.is_some() && iterations > 1 && !surely_not_negative(&velocity, &previous) {
                    let (turn, speed2) = turn_and_speed2(&velocity, &previous);
                    if turn < 0.0 && speed2 > turn_and_speed2(&previous, &previous).1 {
                        dt_max *= 0.5;
                    }
                }
                let dt = match p.max_move {
                    Some(cap) => {
                        let largest = dt_max * max_abs(&velocity);
                        if largest > cap {
                            dt_max * cap / largest
                        } else {
                            dt_max
                        }
                    }
                    None => dt_max,
                };
                std::mem::swap(&mut velocity, &mut previous);
                moved.data[..dim].copy_from_slice(images.image(0));
                for ((xa, &x), va) in moved.data[dim..]
                    .iter_mut()
                    .zip(&images.data[dim..])
                    .zip(&previous)
                {
                    *xa = x + dt * va;
                }
                // (The body: this loop is already the AVX2 or the baseline copy.)
                moved.reparametrise_body(ns, ns, &mut next, &mut cumulative);
                let change = next.max_change(&images);
                std::mem::swap(&mut images, &mut next);
                let climbing = images.image(ns - 1);
                if change.is_nan() || climbing.iter().any(|v| !v.is_finite()) {
                    finish!(StringStop::NonFinite);
                }
                if !in_domain(climbing) {
                    finish!(StringStop::LeftDomain);
                }
                if change < p.step_tol && p.force_tol.is_none_or(|t| climbing_force < t) {
                    for j in 1..ns {
                        energies[j] = l.energy(images.image(j));
                    }
                    force_evals += (ns - 1) as u64;
                    finish!(StringStop::Converged);
                }
            }
        },
    )
}

/// Plain string method (eqn 8 on every image, ends included) until the largest coordinate change
/// in one step is below `step_tol` or `max_iter` steps: relaxes a path onto the minimum energy path
/// between the two minima its ends fall into.
pub fn relax<L: Landscape + ?Sized>(
    l: &L,
    mut images: Images,
    dt: f64,
    step_tol: f64,
    max_iter: u64,
) -> StringRun {
    let ns = images.len();
    let dim = images.dim;
    let mut energies = vec![0.0; ns];
    let mut grads = vec![0.0; ns * dim];
    let (mut iterations, mut force_evals) = (0u64, 0u64);
    let mut lists = vec![PairList::new(); ns];
    loop {
        for j in 0..ns {
            energies[j] =
                l.energy_gradient_listed(images.image(j), &mut grads[j * dim..(j + 1) * dim], &mut lists[j]);
        }
        force_evals += ns as u64;
        if energies.iter().any(|e| !e.is_finite()) {
            return StringRun {
                stop: StringStop::NonFinite,
                iterations,
                force_evals,
                hessian_evals: 0,
                truncations: 0,
                images,
                energies,
            };
        }
        if iterations >= max_iter {
            return StringRun {
                stop: StringStop::NotConverged,
                iterations,
                force_evals,
                hessian_evals: 0,
                truncations: 0,
                images,
                energies,
            };
        }
        iterations += 1;
        let mut next = images.clone();
        for (xa, ga) in next.data.iter_mut().zip(&grads) {
            *xa -= dt * ga;
        }
        let next = next.reparametrise(ns, ns);
        let change = next.max_change(&images);
        images = next;
        if change < step_tol {
            for j in 0..ns {
                energies[j] = l.energy(images.image(j));
            }
            force_evals += ns as u64;
            return StringRun {
                stop: StringStop::Converged,
                iterations,
                force_evals,
                hessian_evals: 0,
                truncations: 0,
                images,
                energies,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testdata::start_minimum;
    use rand::{Rng, SeedableRng};

    #[test]
    fn strings_too_long_or_too_many_for_memory_are_refused_at_their_bounds() {
        assert!(images_refused(2, 38).unwrap().contains("at least 3, got 2"));
        assert_eq!(images_refused(3, 38), None);
        assert_eq!(images_refused(220_752, 38), None);
        let over = images_refused(220_753, 38).unwrap();
        assert!(
            over.contains("at most 220752 for 19 disks") && over.contains("got 220753"),
            "{over}"
        );
        assert_eq!(images_refused(4096, 2048), None);
        assert!(images_refused(4097, 2048).is_some());
        assert!(images_refused(usize::MAX, 38).is_some());
        // 2^28 / (16 x 38) = 441,505.7: the fast-mode paths of one 19-disk minimum.
        assert_eq!(batch_refused(441_505, 16, 38), None);
        let over = batch_refused(441_506, 16, 38).unwrap();
        assert!(
            over.contains("at most 441505 with 16 images for 19 disks"),
            "{over}"
        );
        assert!(batch_refused(u64::MAX, 16, 38).is_some());
        assert_eq!(batch_refused(128, 30, 2 * 4096), None);
    }

    #[test]
    fn turn_and_speed2_are_the_dot_products() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for len in [0usize, 1, 3, 4, 5, 38, 570] {
            let v: Vec<f64> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let q: Vec<f64> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let (t, s) = turn_and_speed2(&v, &q);
            let (et, es) = (dot(&v, &q), dot(&v, &v));
            assert!((t - et).abs() <= 1e-14 * (1.0 + es), "len {len}: {t} vs {et}");
            assert!((s - es).abs() <= 1e-14 * (1.0 + es), "len {len}: {s} vs {es}");
        }
    }

    #[test]
    fn max_change_is_the_single_pass_maximum() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for len in [1usize, 3, 4, 5, 38, 607, 608] {
            // No NaN, one, every third, all but one: a NaN must never reset a running maximum.
            for nans in 0..4 {
                let a: Vec<f64> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let mut b: Vec<f64> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
                let keep = rng.gen_range(0..len);
                for (k, bk) in b.iter_mut().enumerate() {
                    if match nans {
                        1 => k == keep,
                        2 => k % 3 == 1,
                        3 => k != keep,
                        _ => false,
                    } {
                        *bk = f64::NAN;
                    }
                }
                let expected = a.iter().zip(&b).fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()));
                assert_eq!(
                    max_change_lanes(&a, &b).to_bits(),
                    expected.to_bits(),
                    "len {len}"
                );
                let (ia, ib) = (Images { dim: len, data: a }, Images { dim: len, data: b });
                assert_eq!(ia.max_change(&ib).to_bits(), expected.to_bits(), "len {len}");
            }
        }
    }

    /// Both builds of `surely_not_negative` (the baseline one and, where the CPU has it, AVX2).
    fn surely_both(v: &[f64], q: &[f64]) -> bool {
        let build = || {
            with_avx2(
                #[inline(always)]
                || surely_not_negative(v, q),
            )
        };
        let portable = crate::numerics::on_baseline(build);
        assert_eq!(build(), portable, "the builds disagree");
        portable
    }

    /// `surely_not_negative` is sound: whenever it answers true, the sum in the climbing loop's
    /// own order is `>= 0`. The cases are built to sit at the edge: `q` made orthogonal to `v`
    /// and then moved by a relative 1e-18 to 1e-8 either way, so that the dot product is a few
    /// rounding errors from zero; also scales near underflow and overflow, NaN and infinity. It
    /// is also useful: clearly positive turns are certain (else it would save nothing).
    #[test]
    fn surely_not_negative_is_sound_at_the_edge() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut certain, mut edge_cases) = (0, 0);
        for case in 0..20_000 {
            let len = [1usize, 3, 15, 16, 17, 38, 570, 607][case % 8];
            let scale = [1.0, 1e-160, 1e-300, 1e150, 1e-3][(case / 8) % 5];
            let v: Vec<f64> = (0..len).map(|_| scale * rng.gen_range(-1.0..1.0)).collect();
            let mut q: Vec<f64> = (0..len).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let (vq, vv) = (dot(&v, &q), dot(&v, &v));
            if vv > 0.0 && case % 3 != 0 {
                // Orthogonal to v, then a tiny push along v either way.
                let push = rng.gen_range(-1.0..1.0) * 10f64.powi(-rng.gen_range(8..=18));
                for (qa, va) in q.iter_mut().zip(&v) {
                    *qa -= (vq / vv - push / vv.sqrt()) * va;
                }
                edge_cases += 1;
            }
            if case % 97 == 0 {
                q[rng.gen_range(0..len)] = [f64::NAN, f64::INFINITY, -f64::INFINITY][case % 3];
            }
            let exact = turn_and_speed2(&v, &q).0;
            if surely_both(&v, &q) {
                certain += 1;
                assert!(
                    exact >= 0.0,
                    "case {case}: certain, but the loop's sum is {exact:e}"
                );
            }
        }
        assert!(edge_cases > 10_000, "{edge_cases} cases at the edge");
        // Clearly positive: q = v plus 10% noise. All certain, at every scale.
        for case in 0..1000 {
            let len = [1usize, 16, 38, 570][case % 4];
            let scale = [1.0, 1e-150, 1e150][case % 3];
            let v: Vec<f64> = (0..len).map(|_| scale * rng.gen_range(-1.0..1.0)).collect();
            let q: Vec<f64> = v
                .iter()
                .map(|a| a * (1.0 + 0.1 * rng.gen_range(-1.0..1.0)))
                .collect();
            assert!(
                surely_both(&v, &q),
                "case {case}: a clearly positive turn is not certain"
            );
        }
        // Zero, empty and negative turns are never certain.
        assert!(!surely_both(&[], &[]));
        assert!(!surely_both(&[0.0; 38], &[1.0; 38]));
        assert!(!surely_both(&[1.0; 38], &[-1e-300; 38]));
        assert!(certain > 1000, "only {certain} of the edge cases certain");
    }

    /// The climbing loop compiled for AVX2 (what `climb` runs on such a CPU) and for the baseline
    /// target give the same string to the bit: on the paper's system from its reference minimum,
    /// with fast mode's adaptive, stability-checked step, stopped by the iteration cap. (On a CPU
    /// without AVX2 both are the baseline.)
    #[test]
    fn climb_builds_agree_to_the_bit() {
        use crate::model::HertzDisks;
        let start = start_minimum();
        let disks = HertzDisks::paper();
        let p = ClimbParams {
            images: 16,
            max_move: Some(1e-3),
            stability: Some(1.6),
            max_iter: 1500,
            truncation_tol: 1e-13,
            ..ClimbParams::default()
        };
        let inside = |_: &[f64]| true;
        for (disk, theta) in [(0usize, 0.3), (5, 2.0), (11, 4.4)] {
            let mut end = start.clone();
            end[2 * disk] += 0.05 * f64::cos(theta);
            end[2 * disk + 1] += 0.05 * f64::sin(theta);
            let mut never = |_: &[f64], _: &[f64], _: f64| false;
            let dispatched = climb(&disks, &start, &end, &p, &inside, 0, &mut never);
            let mut never = |_: &[f64], _: &[f64], _: f64| false;
            let baseline =
                crate::numerics::on_baseline(|| climb(&disks, &start, &end, &p, &inside, 0, &mut never));
            assert!(
                dispatched.iterations > 100,
                "disk {disk}: {} iterations",
                dispatched.iterations
            );
            assert_eq!(dispatched.stop, baseline.stop, "disk {disk}");
            assert_eq!(dispatched.iterations, baseline.iterations, "disk {disk}");
            let bits = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&dispatched.images.data),
                bits(&baseline.images.data),
                "disk {disk}"
            );
            assert_eq!(
                bits(&dispatched.energies),
                bits(&baseline.energies),
                "disk {disk}"
            );
        }
    }

    /// The climbing loop of 6b48dfc, before the stability check's certified sign test, frozen
    /// (do not optimise): both dot products summed at every step and `|previous|^2` kept. It
    /// counts its halvings of the step, so that a test can tell that the check acted.
    mod frozen {
        use super::super::*;

        #[allow(clippy::too_many_arguments)]
        pub(super) fn climb<L: Landscape + ?Sized>(
            l: &L,
            start: &[f64],
            end: &[f64],
            p: &ClimbParams,
            in_domain: &dyn Fn(&[f64]) -> bool,
            check_every: u64,
            hand_off: &mut HandOffTest<'_>,
            halvings: &mut u64,
        ) -> StringRun {
            let ns = p.images;
            let dim = start.len();
            let hessian_evals = u64::from(p.stability.is_some());
            let mut dt_max = match p.stability {
                Some(c) => {
                    let lambda = largest_eigenvalue(&l.hessian(start), 50);
                    if lambda > 0.0 {
                        p.dt.min(c / lambda)
                    } else {
                        p.dt
                    }
                }
                None => p.dt,
            };
            let mut images = Images::linear(start, end, ns);
            let mut energies = vec![0.0; ns];
            let mut grads = vec![0.0; ns * dim];
            let (mut velocity, mut previous) = (vec![0.0; (ns - 1) * dim], vec![0.0; (ns - 1) * dim]);
            // Buffers reused by every step: the moved string, its redistribution, arc lengths.
            let (mut moved, mut next) = (images.clone(), images.clone());
            let mut cumulative = Vec::with_capacity(ns);
            let mut tau = vec![0.0; dim];
            // One pair list per image: each moves a little per step. (The first, the fixed start, only
            // ever needs its energy: its list stays empty.)
            let mut lists = vec![PairList::new(); ns];
            // |previous|^2, kept by the stability check (previous is zero until the first step).
            let mut previous_speed2 = 0.0_f64;
            energies[0] = l.energy(start);
            let (mut iterations, mut force_evals, mut truncations) = (0u64, 1u64, 0u64);
            let finish =
                |stop, iterations, force_evals, truncations, images: Images, energies: Vec<f64>| StringRun {
                    stop,
                    iterations,
                    force_evals,
                    hessian_evals,
                    truncations,
                    images,
                    energies,
                };
            loop {
                for j in 1..ns {
                    energies[j] = l.energy_gradient_listed(
                        images.image(j),
                        &mut grads[j * dim..(j + 1) * dim],
                        &mut lists[j],
                    );
                }
                force_evals += (ns - 1) as u64;
                if energies.iter().any(|e| !e.is_finite()) {
                    return finish(
                        StringStop::NonFinite,
                        iterations,
                        force_evals,
                        truncations,
                        images,
                        energies,
                    );
                }
                if iterations >= p.max_iter {
                    return finish(
                        StringStop::NotConverged,
                        iterations,
                        force_evals,
                        truncations,
                        images,
                        energies,
                    );
                }
                iterations += 1;
                // Monotonicity: cut at the first decrease.
                if let Some(j) = (1..ns).find(|&j| energies[j] < energies[j - 1] - p.truncation_tol) {
                    truncations += 1;
                    if j == 1 {
                        return finish(
                            StringStop::TruncatedToNothing,
                            iterations,
                            force_evals,
                            truncations,
                            images,
                            energies,
                        );
                    }
                    images = images.reparametrise(j, ns);
                    continue;
                }
                let climbing_force = max_abs(&grads[(ns - 1) * dim..]);
                images.end_tangent_into(&mut tau);
                if check_every > 0
                    && iterations % check_every == 0
                    && hand_off(images.image(ns - 1), &tau, climbing_force)
                {
                    return finish(
                        StringStop::HandedOff,
                        iterations,
                        force_evals,
                        truncations,
                        images,
                        energies,
                    );
                }
                let g = &grads[(ns - 1) * dim..];
                let gt = dot(g, &tau);
                // The velocity of every moving image: -grad E inside, the climbing rule at the end.
                for (va, ga) in velocity.iter_mut().zip(&grads[dim..(ns - 1) * dim]) {
                    *va = -ga;
                }
                for ((va, ga), ta) in velocity[(ns - 2) * dim..].iter_mut().zip(g).zip(&tau) {
                    *va = -(ga - p.nu * gt * ta);
                }
                // A velocity that reverses the last one and grows is a stiff mode oscillating with
                // a growing amplitude: the step is above the stability limit somewhere along the string
                // (the curvature there is higher than at the start). Both sums in one pass, each over
                // four interleaved partial sums (no chain of dependent additions); |previous|^2 is the
                // last iteration's |velocity|^2.
                if p.stability.is_some() {
                    let (turn, speed2) = turn_and_speed2(&velocity, &previous);
                    if iterations > 1 && turn < 0.0 && speed2 > previous_speed2 {
                        dt_max *= 0.5;
                        *halvings += 1;
                    }
                    previous_speed2 = speed2;
                }
                let dt = match p.max_move {
                    Some(cap) => {
                        let largest = dt_max * max_abs(&velocity);
                        if largest > cap {
                            dt_max * cap / largest
                        } else {
                            dt_max
                        }
                    }
                    None => dt_max,
                };
                std::mem::swap(&mut velocity, &mut previous);
                moved.data.clone_from(&images.data);
                for (xa, va) in moved.data[dim..].iter_mut().zip(&previous) {
                    *xa += dt * va;
                }
                moved.reparametrise_into(ns, ns, &mut next, &mut cumulative);
                let change = max_change_lanes(&next.data, &images.data);
                std::mem::swap(&mut images, &mut next);
                let climbing = images.image(ns - 1);
                if change.is_nan() || climbing.iter().any(|v| !v.is_finite()) {
                    return finish(
                        StringStop::NonFinite,
                        iterations,
                        force_evals,
                        truncations,
                        images,
                        energies,
                    );
                }
                if !in_domain(climbing) {
                    return finish(
                        StringStop::LeftDomain,
                        iterations,
                        force_evals,
                        truncations,
                        images,
                        energies,
                    );
                }
                if change < p.step_tol && p.force_tol.is_none_or(|t| climbing_force < t) {
                    for j in 1..ns {
                        energies[j] = l.energy(images.image(j));
                    }
                    force_evals += (ns - 1) as u64;
                    return finish(
                        StringStop::Converged,
                        iterations,
                        force_evals,
                        truncations,
                        images,
                        energies,
                    );
                }
            }
        }
    }

    /// `climb` gives the frozen loop's string to the bit, with its step halved where the frozen
    /// check halves it: on the paper's system from its reference minimum, 8, 16 and 30 images,
    /// fixed and adaptive steps, stability factors below and above explicit Euler's limit (so
    /// that the check acts), truncations and hand-offs.
    #[test]
    fn climb_matches_the_frozen_check() {
        use crate::model::HertzDisks;
        let start = start_minimum();
        let disks = HertzDisks::paper();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let inside = |_: &[f64]| true;
        let (mut halvings, mut handed_off, mut truncated) = (0u64, 0, 0);
        for case in 0..36 {
            let p = ClimbParams {
                images: [16, 8, 30][case % 3],
                max_move: [Some(1e-3), None, Some(1e-2)][case % 3],
                stability: Some([1.6, 1.99, 2.5, 4.0][case % 4]),
                dt: [0.1, 1.0][case % 2],
                max_iter: 600,
                truncation_tol: [1e-13, 1e-9][case % 2],
                ..ClimbParams::default()
            };
            let disk = rng.gen_range(0..19);
            let theta: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            let length = rng.gen_range(0.01..0.2);
            let mut end = start.clone();
            end[2 * disk] += length * theta.cos();
            end[2 * disk + 1] += length * theta.sin();
            let every = [0u64, 7][case % 2];
            let mut small = |_: &[f64], _: &[f64], f: f64| f < 1e-4;
            let new = climb(&disks, &start, &end, &p, &inside, every, &mut small);
            let mut small = |_: &[f64], _: &[f64], f: f64| f < 1e-4;
            let old = crate::numerics::on_baseline(|| {
                frozen::climb(
                    &disks,
                    &start,
                    &end,
                    &p,
                    &inside,
                    every,
                    &mut small,
                    &mut halvings,
                )
            });
            let bits = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
            assert_eq!(new.stop, old.stop, "case {case}");
            assert_eq!(
                (new.iterations, new.force_evals, new.truncations),
                (old.iterations, old.force_evals, old.truncations),
                "case {case}"
            );
            assert_eq!(bits(&new.images.data), bits(&old.images.data), "case {case}");
            assert_eq!(bits(&new.energies), bits(&old.energies), "case {case}");
            handed_off += usize::from(new.stop == StringStop::HandedOff);
            truncated += usize::from(new.truncations > 0);
        }
        assert!(halvings >= 3, "the check halved the step {halvings} times");
        assert!(
            handed_off > 0 && truncated > 0,
            "{handed_off} hand-offs, {truncated} truncated"
        );
    }
}
