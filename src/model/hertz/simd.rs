//! The AVX2 kernel of [`HertzDisks`]' energy and gradient ([`super::Kernel::Avx2`]), for speed:
//! the scalar code's pair test branches on every pair; here pairs are tested 8 at a time in
//! single precision without branching on the outcome, and the contacts' terms computed 4 at a
//! time with the scalar code's IEEE operations (no fused multiply-add) and summed in its order,
//! so that the results are the same to the bit (tests/kernel_identity.rs).
//!
//! The contacts' coordinates are loaded pair by pair rather than gathered, and their terms
//! added from registers: on the AMD EPYC (Zen 3) of session 16 this took the 19-disk evaluation
//! from a pair list from about 345 to 235 ns (gathers there cost more than the square roots).
//!
//! `unsafe` is only the unaligned loads and stores (of bounds-checked slices of exactly the
//! accessed length), the gathers (indices clamped to the slices), the loads and stores of a
//! contact's coordinates and gradient entries at offsets below the slices' length (clamped, or a
//! [`PairList`]'s, see [`group_terms`]) and the calls into the `#[target_feature(enable = "avx2")]`
//! functions from [`evaluate`], after detecting AVX2.

use super::{poison, CellGrid, HertzDisks, PairList, CELL_LIST_MIN_DISKS, COINCIDENT};
use std::arch::x86_64::*;

/// Radii and finite coordinates (in magnitude) that the single-precision pair test handles, see
/// [`f32_margin`]; other inputs go to the scalar code.
const F32_MIN_RADIUS: f64 = 1.0 / (1u64 << 30) as f64;
const F32_MAX: f64 = (1u64 << 20) as f64;

/// Energy (and, with `GRAD`, the gradient into `grad`) as the scalar code computes it, or `None`
/// when AVX2 is missing or the input is one the kernel hands back (see [`super::Kernel`]; also
/// `x` or `grad` shorter than the system, which the scalar code rejects its own way).
pub(super) fn evaluate<const GRAD: bool>(d: &HertzDisks, x: &[f64], grad: &mut [f64]) -> Option<f64> {
    let n = d.radii.len();
    if !takes(d, x, if GRAD { grad.len() } else { usize::MAX }) {
        return None;
    }
    // The kernels see exactly the system's coordinates (and gradient entries, the rest zeroed as
    // by the scalar code); `poison` sees all of `x`, as in the scalar code.
    let (xs, grad) = if GRAD {
        grad.fill(0.0);
        (&x[..2 * n], &mut grad[..2 * n])
    } else {
        (&x[..2 * n], &mut [][..])
    };
    let (pair, wall) = if n < CELL_LIST_MIN_DISKS {
        // SAFETY: the CPU has AVX2 (detected above), all that `all_pairs` requires.
        unsafe { all_pairs::<GRAD>(d, xs, grad) }?
    } else {
        // (`try_with`: during thread teardown, the scalar code.)
        SCRATCH
            .try_with(|s| {
                let mut s = s.try_borrow_mut().ok()?;
                // SAFETY: the CPU has AVX2 (detected above), all that `cells` requires.
                unsafe { cells::<GRAD>(d, xs, grad, &mut s) }
            })
            .ok()??
    };
    Some(total(d, pair, wall, x))
}

/// Whether the kernels take the system `d` at `x` with a gradient buffer of `grad_len`
/// (`usize::MAX` for none): AVX2 present, radii in the single-precision test's range, `x` and
/// the buffer long enough.
fn takes(d: &HertzDisks, x: &[f64], grad_len: usize) -> bool {
    let n = d.radii.len();
    let radii_ok = d.min_radius >= F32_MIN_RADIUS && d.max_radius <= F32_MAX;
    x.len() >= 2 * n && grad_len >= 2 * n && radii_ok && is_x86_feature_detected!("avx2")
}

/// The energy from the pair and wall sums, as the scalar code forms it.
fn total(d: &HertzDisks, pair: f64, wall: f64, x: &[f64]) -> f64 {
    d.kappa * (4.0 / 9.0 * pair + 0.5 * wall) + poison(x)
}

// Unaligned loads and stores of `v[at..]`: the slicing is bounds-checked, and the access reads or
// writes exactly the sliced elements.

#[inline]
#[target_feature(enable = "avx2")]
fn load4(v: &[f64], at: usize) -> __m256d {
    let v = &v[at..at + 4];
    // SAFETY: `v` is 4 f64, the 32 bytes read.
    unsafe { _mm256_loadu_pd(v.as_ptr()) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn store4(v: &mut [f64], at: usize, a: __m256d) {
    let v = &mut v[at..at + 4];
    // SAFETY: `v` is 4 f64, the 32 bytes written.
    unsafe { _mm256_storeu_pd(v.as_mut_ptr(), a) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn load2(v: &[f64], at: usize) -> __m128d {
    let v = &v[at..at + 2];
    // SAFETY: `v` is 2 f64, the 16 bytes read.
    unsafe { _mm_loadu_pd(v.as_ptr()) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn store2(v: &mut [f64], at: usize, a: __m128d) {
    let v = &mut v[at..at + 2];
    // SAFETY: `v` is 2 f64, the 16 bytes written.
    unsafe { _mm_storeu_pd(v.as_mut_ptr(), a) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn load8f(v: &[f32], at: usize) -> __m256 {
    let v = &v[at..at + 8];
    // SAFETY: `v` is 8 f32, the 32 bytes read.
    unsafe { _mm256_loadu_ps(v.as_ptr()) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn load8u(v: &[u16], at: usize) -> __m128i {
    let v = &v[at..at + 8];
    // SAFETY: `v` is 8 u16, the 16 bytes read.
    unsafe { _mm_loadu_si128(v.as_ptr().cast()) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn store8u(v: &mut [u16], at: usize, a: __m128i) {
    let v = &mut v[at..at + 8];
    // SAFETY: `v` is 8 u16, the 16 bytes written.
    unsafe { _mm_storeu_si128(v.as_mut_ptr().cast(), a) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn load4i(v: &[u32], at: usize) -> __m128i {
    let v = &v[at..at + 4];
    // SAFETY: `v` is 4 u32, the 16 bytes read.
    unsafe { _mm_loadu_si128(v.as_ptr().cast()) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn store4i(v: &mut [u32], at: usize, a: __m128i) {
    let v = &mut v[at..at + 4];
    // SAFETY: `v` is 4 u32, the 16 bytes written.
    unsafe { _mm_storeu_si128(v.as_mut_ptr().cast(), a) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn load8i(v: &[u32], at: usize) -> __m256i {
    let v = &v[at..at + 8];
    // SAFETY: `v` is 8 u32, the 32 bytes read.
    unsafe { _mm256_loadu_si256(v.as_ptr().cast()) }
}
#[inline]
#[target_feature(enable = "avx2")]
fn store8i(v: &mut [u32], at: usize, a: __m256i) {
    let v = &mut v[at..at + 8];
    // SAFETY: `v` is 8 u32, the 32 bytes written.
    unsafe { _mm256_storeu_si256(v.as_mut_ptr().cast(), a) }
}

/// For an 8-bit mask, the numbers of its set lanes in order (then zeros).
static LANES8: [[u16; 8]; 256] = {
    let mut t = [[0u16; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let (mut out, mut lane) = (0, 0);
        while lane < 8 {
            if m & (1 << lane) != 0 {
                t[m][out] = lane as u16;
                out += 1;
            }
            lane += 1;
        }
        m += 1;
    }
    t
};
/// For an 8-bit mask, the number of its set lanes.
static POPCOUNT8: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut m = 0;
    while m < 256 {
        t[m] = (m as u32).count_ones() as u8;
        m += 1;
    }
    t
};

/// The margin `eps` of the single-precision pair test for the coordinates `x`, or `None` when a
/// coordinate is infinite or a finite one exceeds `F32_MAX` in magnitude.
///
/// The test `r2 < s^2` in f32 with the radii inflated to [`inflate`]`(R, eps) = R (1 + 2^-16) +
/// eps`, `eps = B 2^-20 + 2^-100` where `B` bounds `|x|`, passes every pair the scalar f64 test
/// passes (and some that nearly do; the f64 test is then repeated on each, see [`contact_core`]).
/// Why: with `u = 2^-24` (f32) and `U = 2^-53` (f64), the f64 test passing means `D < S (1 + 5 U)`
/// for the exact distance `D` and radius sum `S`. Rounding the coordinates to f32 moves each by at
/// most `B u`, so the f32 differences are off by at most `E = 2 B u` (plus `u` relative; the
/// `2^-100` covers subnormal rounding), and the f32 `r2` is at most `(D + sqrt(2) E)^2 (1 +
/// 2^-21)`, while the f32 threshold is at least `(S (1 + 2^-16) + 2 eps)^2 (1 - 2^-21)`, larger
/// since `eps >= 8 E`. With radii in `[2^-30, 2^20]` and `B <= 2^20` no f32 value overflows and
/// the threshold is a normal number. NaN coordinates fail both tests.
#[inline]
#[target_feature(enable = "avx2")]
fn f32_margin(x: &[f64]) -> Option<f64> {
    // The largest |coordinate|, NaN ignored (`max(a, acc)` is `acc` when `a` is NaN).
    let abs = _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX));
    let mut acc = _mm256_setzero_pd();
    let mut t = 0;
    while t + 4 <= x.len() {
        acc = _mm256_max_pd(_mm256_and_pd(load4(x, t), abs), acc);
        t += 4;
    }
    let mut lanes = [0.0; 4];
    store4(&mut lanes, 0, acc);
    let bound = x[t..].iter().chain(&lanes).fold(0.0, |b: f64, v| b.max(v.abs()));
    (bound <= F32_MAX).then(|| bound / (1u64 << 20) as f64 + 1.0 / 2f64.powi(100))
}

/// A radius inflated for the single-precision pair test: `R (1 + 2^-16) + eps` (see
/// [`f32_margin`]).
#[inline]
fn inflate(r: f64, eps: f64) -> f32 {
    (r * (1.0 + 1.0 / 65536.0) + eps) as f32
}

/// Listed candidate pairs are processed once at least this many have gathered (so that their
/// square roots overlap with the rest of the search).
const FLUSH: usize = 16;

/// Pair and wall sums (without the factors `4/9 kappa` and `kappa/2`) of the all-pairs search
/// (`n < CELL_LIST_MIN_DISKS`), with `GRAD` the gradient added to `grad` (zero on entry).
#[target_feature(enable = "avx2")]
fn all_pairs<const GRAD: bool>(d: &HertzDisks, x: &[f64], grad: &mut [f64]) -> Option<(f64, f64)> {
    let eps = f32_margin(x)?;
    // (Smaller buffers to fill for the paper's 19 disks: a few percent.)
    let pair = if d.radii.len() <= 25 {
        pair_search::<GRAD, 32, { FLUSH + 40 }>(&d.radii, x, d.kappa, eps, grad)
    } else {
        pair_search::<GRAD, 104, { FLUSH + 112 }>(&d.radii, x, d.kappa, eps, grad)
    };
    Some((pair, walls::<GRAD>(&d.radii, x, d.lx, d.ly, d.kappa, grad)))
}

/// The pair sum of the scalar code's all-pairs loop (`i < j`, lexicographic), with `GRAD` the
/// pair forces added to `grad`. For each `i`, the pairs `(i, j)` are tested 8 at a time in single
/// precision (see [`f32_margin`]) and the codes `i << 8 | j` of the candidates appended to a list
/// without branching on the outcome (all 8 lanes are stored, the count advances by the number of
/// candidates); at the end of a row the list is handed to [`drain`] once it holds `FLUSH` or more.
/// `CAP >= n + 7` is the size of the padded f32 copies, `BUF >= FLUSH + CAP + 8` that of the list
/// (it holds fewer than `FLUSH` codes at the start of a row, which adds fewer than `n`, and a
/// store writes 8).
#[target_feature(enable = "avx2")]
fn pair_search<const GRAD: bool, const CAP: usize, const BUF: usize>(
    radii: &[f64],
    x: &[f64],
    kappa: f64,
    eps: f64,
    grad: &mut [f64],
) -> f64 {
    let n = radii.len();
    assert!(n + 7 <= CAP && CAP < 256 && BUF >= FLUSH + CAP + 8 && x.len() == 2 * n);
    // Coordinates and inflated radii in f32, padded with disks that overlap nothing (NaN).
    let (mut xs, mut ys, mut rs) = ([f32::NAN; CAP], [f32::NAN; CAP], [0.0f32; CAP]);
    for (i, &r) in radii.iter().enumerate() {
        xs[i] = x[2 * i] as f32;
        ys[i] = x[2 * i + 1] as f32;
        rs[i] = inflate(r, eps);
    }
    let mut codes = [0u16; BUF];
    let (mut count, mut pair) = (0, 0.0);
    for i in 0..n {
        let (xi, yi, ri) = (
            _mm256_set1_ps(xs[i]),
            _mm256_set1_ps(ys[i]),
            _mm256_set1_ps(rs[i]),
        );
        let mut base = _mm_set1_epi16(((i << 8) | (i + 1)) as i16);
        let mut j = i + 1;
        while j < n {
            let dx = _mm256_sub_ps(xi, load8f(&xs, j));
            let dy = _mm256_sub_ps(yi, load8f(&ys, j));
            let s = _mm256_add_ps(ri, load8f(&rs, j));
            let r2 = _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy));
            let m = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(r2, _mm256_mul_ps(s, s))) as usize;
            store8u(&mut codes, count, _mm_add_epi16(base, load8u(&LANES8[m], 0)));
            count += POPCOUNT8[m] as usize;
            base = _mm_add_epi16(base, _mm_set1_epi16(8));
            j += 8;
        }
        let last = i + 1 == n;
        if count >= FLUSH || last {
            // Whole groups of 4 but at the end; the rest moves to the front.
            let take = if last { count } else { count & !3 };
            drain::<GRAD>(x, radii, kappa, &codes, take, &mut pair, grad);
            let rest = load8u(&codes, take);
            store8u(&mut codes, 0, rest);
            count -= take;
        }
    }
    pair
}

/// Adds the listed pairs `codes[..count]` (`i << 8 | j`, `i < j`) to `pair` and (with `GRAD`)
/// `grad` in list order, as the scalar code's pair visitor: `pair += e`, `grad_i -= (fx, fy)`,
/// `grad_j += (fx, fy)` with the terms of [`contact_terms`], 4 pairs at a time ([`group_terms`],
/// [`add_terms`]). `codes` holds `count` rounded up to 4 (the entries past `count` are computed
/// and dropped, their disks clamped to `n - 1`).
#[inline]
#[target_feature(enable = "avx2")]
fn drain<const GRAD: bool>(
    x: &[f64],
    radii: &[f64],
    kappa: f64,
    codes: &[u16],
    count: usize,
    pair: &mut f64,
    grad: &mut [f64],
) {
    let n = radii.len();
    assert!(
        n >= 1
            && x.len() == 2 * n
            && (!GRAD || grad.len() == 2 * n)
            && count.next_multiple_of(4) <= codes.len()
    );
    let last = n - 1;
    let mut start = 0;
    while start < count {
        let c = &codes[start..start + 4];
        let ab = [0, 1, 2, 3].map(|k| {
            [
                ((c[k] >> 8) as usize).min(last),
                ((c[k] & 0xff) as usize).min(last),
            ]
        });
        let s = _mm256_add_pd(
            _mm256_setr_pd(radii[ab[0][0]], radii[ab[1][0]], radii[ab[2][0]], radii[ab[3][0]]),
            _mm256_setr_pd(radii[ab[0][1]], radii[ab[1][1]], radii[ab[2][1]], radii[ab[3][1]]),
        );
        let offsets = ab.map(|[a, b]| [2 * a as u32, 2 * b as u32]);
        // SAFETY: every disk is at most `n - 1` (clamped), so every offset is below `2 n - 1`,
        // and `x` (and with `GRAD` `grad`) has `2 n` entries (asserted above).
        unsafe {
            let terms = group_terms::<GRAD>(x, kappa, &offsets, s);
            add_terms::<GRAD>(&offsets, count - start, terms, pair, grad);
        }
        start += 4;
    }
}

/// [`drain`] of a [`PairList`]'s candidates, from its coordinate offsets and radius sums.
#[inline]
#[target_feature(enable = "avx2")]
fn drain_listed(x: &[f64], kappa: f64, list: &PairList, pair: &mut f64, grad: &mut [f64]) {
    let (count, offsets, sums) = (list.count, &list.offsets[..], &list.sums[..]);
    assert!(x.len() == 2 * list.radii.len() && grad.len() == x.len());
    assert!(sums.len() == offsets.len() && count.next_multiple_of(4) == offsets.len());
    // SAFETY (of each call below): a list's offsets are below `2 n - 1` for the `n` disks it was
    // built for (see `PairList::offsets`), and `x` and `grad` have `2 n` entries (asserted above).
    let terms =
        |start: usize| unsafe { group_terms::<true>(x, kappa, &offsets[start..], load4(sums, start)) };
    if count == 0 {
        return;
    }
    // One group's terms ahead of its sums (software pipelining: the next group's square roots
    // start before this group's additions; 213 to 200 ns at 19 disks in session 16).
    let mut current = terms(0);
    let mut start = 0;
    while start < count {
        let next = if start + 4 < count {
            terms(start + 4)
        } else {
            current
        };
        // SAFETY: as above.
        unsafe { add_terms::<true>(&offsets[start..], count - start, current, pair, grad) };
        current = next;
        start += 4;
    }
}

/// The terms ([`contact_terms`]) of the 4 pairs at the coordinate offsets `offsets` (`[2 i, 2 j]`)
/// with the radius sums `s`, kept in registers: the loads are of the coordinates only.
///
/// # Safety
///
/// The CPU has AVX2, and every offset is below `x.len() - 1`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn group_terms<const GRAD: bool>(x: &[f64], kappa: f64, offsets: &[[u32; 2]], s: __m256d) -> Terms {
    let o = &offsets[..4];
    debug_assert!(o.iter().all(|&[a, b]| (a.max(b) as usize) + 1 < x.len()));
    // SAFETY: each offset is below `x.len() - 1` (the caller's promise): the 16 bytes read lie
    // in `x`.
    let at = |k: u32| unsafe { _mm_loadu_pd(x.as_ptr().add(k as usize)) };
    let (pa, pb): ([__m128d; 4], [__m128d; 4]) = (
        std::array::from_fn(|k| at(o[k][0])),
        std::array::from_fn(|k| at(o[k][1])),
    );
    // [x0 y0 x2 y2] and [x1 y1 x3 y3], then [x0 x1 x2 x3] and [y0 y1 y2 y3].
    let (la, ha) = (_mm256_set_m128d(pa[2], pa[0]), _mm256_set_m128d(pa[3], pa[1]));
    let (lb, hb) = (_mm256_set_m128d(pb[2], pb[0]), _mm256_set_m128d(pb[3], pb[1]));
    let dx = _mm256_sub_pd(_mm256_unpacklo_pd(la, ha), _mm256_unpacklo_pd(lb, hb));
    let dy = _mm256_sub_pd(_mm256_unpackhi_pd(la, ha), _mm256_unpackhi_pd(lb, hb));
    contact_terms::<GRAD>(dx, dy, s, kappa)
}

/// Adds the first `len` (at most 4) of the terms `(e, fx, fy)` of the pairs at `offsets` to `pair`
/// and (with `GRAD`) to `grad`, in order: `pair += e`, `grad_i -= (fx, fy)`, `grad_j += (fx, fy)`,
/// from registers.
///
/// # Safety
///
/// The CPU has AVX2, and with `GRAD` every offset is below `grad.len() - 1`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn add_terms<const GRAD: bool>(
    offsets: &[[u32; 2]],
    len: usize,
    (e, fx, fy): Terms,
    pair: &mut f64,
    grad: &mut [f64],
) {
    let (elo, ehi) = (_mm256_castpd256_pd128(e), _mm256_extractf128_pd::<1>(e));
    let es = [elo, _mm_unpackhi_pd(elo, elo), ehi, _mm_unpackhi_pd(ehi, ehi)];
    // [fx0 fy0 fx2 fy2] and [fx1 fy1 fx3 fy3], then each pair's (fx, fy).
    let (lo, hi) = (_mm256_unpacklo_pd(fx, fy), _mm256_unpackhi_pd(fx, fy));
    let fs = [
        _mm256_castpd256_pd128(lo),
        _mm256_castpd256_pd128(hi),
        _mm256_extractf128_pd::<1>(lo),
        _mm256_extractf128_pd::<1>(hi),
    ];
    let g = grad.as_mut_ptr();
    for (t, &[a, b]) in offsets[..4].iter().enumerate().take(len) {
        *pair += _mm_cvtsd_f64(es[t]);
        if GRAD {
            debug_assert!((a.max(b) as usize) + 1 < grad.len());
            // SAFETY: each offset is below `grad.len() - 1` (the caller's promise).
            unsafe {
                let (ga, gb) = (g.add(a as usize), g.add(b as usize));
                _mm_storeu_pd(ga, _mm_sub_pd(_mm_loadu_pd(ga), fs[t]));
                _mm_storeu_pd(gb, _mm_add_pd(_mm_loadu_pd(gb), fs[t]));
            }
        }
    }
}

/// The energy terms and the forces' x and y components of 4 pairs.
type Terms = (__m256d, __m256d, __m256d);

/// The scalar pair visitor's terms for 4 pairs with the differences `dx = x_a - x_b`, `dy` and
/// the radius sums `s`: with `r2 = dx^2 + dy^2`, `r = sqrt(r2)`, `delta = s - r` and `q =
/// sqrt(sqrt(delta))`, the energy terms `delta delta q` and, with `GRAD` (else zero), the forces
/// `(fx, fy) = (kappa delta q / r) (dx, dy)` (`(kappa delta q, 0)` when `r <= COINCIDENT`). A pair
/// failing the scalar test `r2 < s^2` (a candidate that does not overlap) gives `+0` in every
/// output, which adds nothing: the sums start at `+0`, pair and wall terms are `>= +0`, and no
/// gradient entry is ever `-0` (in round-to-nearest `a + b` and `a - b` are `-0` only when `a` is).
#[inline]
#[target_feature(enable = "avx2")]
fn contact_terms<const GRAD: bool>(dx: __m256d, dy: __m256d, s: __m256d, kappa: f64) -> Terms {
    let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
    let hit = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(s, s));
    let r = _mm256_sqrt_pd(r2);
    let delta = _mm256_sub_pd(s, r);
    let q = _mm256_sqrt_pd(_mm256_sqrt_pd(delta));
    let e = _mm256_and_pd(_mm256_mul_pd(_mm256_mul_pd(delta, delta), q), hit);
    if !GRAD {
        return (e, _mm256_setzero_pd(), _mm256_setzero_pd());
    }
    let fv = _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(kappa), delta), q);
    let c = _mm256_div_pd(fv, r);
    let apart = _mm256_cmp_pd::<_CMP_GT_OQ>(r, _mm256_set1_pd(COINCIDENT));
    let fx = _mm256_and_pd(_mm256_blendv_pd(fv, _mm256_mul_pd(c, dx), apart), hit);
    let fy = _mm256_and_pd(_mm256_and_pd(_mm256_mul_pd(c, dy), apart), hit);
    (e, fx, fy)
}

/// [`contact_terms`] for the 4 pairs `(a, b)` (lanes of disk indices, clamped to `n - 1`, so that
/// any lanes are safe to gather), the energy terms stored into `e[to..to + 4]` and, with `GRAD`,
/// the forces into `f[2 to..2 to + 8]` as `(fx, fy)` by pair: the cell list's kernel, which sums
/// them later in the scalar order.
#[inline]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn contact_core<const GRAD: bool>(
    x: &[f64],
    radii: &[f64],
    kappa: f64,
    a: __m128i,
    b: __m128i,
    e: &mut [f64],
    f: &mut [f64],
    to: usize,
) {
    let n = radii.len();
    assert!(n >= 1 && x.len() == 2 * n && x.len() <= i32::MAX as usize);
    let last = _mm_set1_epi32((n - 1) as i32);
    let (a, b) = (_mm_min_epu32(a, last), _mm_min_epu32(b, last));
    let (a2, b2) = (_mm_add_epi32(a, a), _mm_add_epi32(b, b));
    // SAFETY: every lane is at most `n - 1` (clamped above, no overflow as `2 n <= i32::MAX`), so
    // `2 a + 1 < 2 n = x.len()` and `a < n = radii.len()`: every gathered f64 lies in its slice.
    let (xa, ya, xb, yb, ra, rb) = unsafe {
        let (px, py) = (x.as_ptr(), x.as_ptr().add(1));
        (
            _mm256_i32gather_pd::<8>(px, a2),
            _mm256_i32gather_pd::<8>(py, a2),
            _mm256_i32gather_pd::<8>(px, b2),
            _mm256_i32gather_pd::<8>(py, b2),
            _mm256_i32gather_pd::<8>(radii.as_ptr(), a),
            _mm256_i32gather_pd::<8>(radii.as_ptr(), b),
        )
    };
    let (ev, fx, fy) = contact_terms::<GRAD>(
        _mm256_sub_pd(xa, xb),
        _mm256_sub_pd(ya, yb),
        _mm256_add_pd(ra, rb),
        kappa,
    );
    store4(e, to, ev);
    if GRAD {
        // [fx0 fy0 fx2 fy2] and [fx1 fy1 fx3 fy3], then [fx0 fy0 fx1 fy1], [fx2 fy2 fx3 fy3].
        let (lo, hi) = (_mm256_unpacklo_pd(fx, fy), _mm256_unpackhi_pd(fx, fy));
        store4(f, 2 * to, _mm256_permute2f128_pd::<0x20>(lo, hi));
        store4(f, 2 * to + 4, _mm256_permute2f128_pd::<0x31>(lo, hi));
    }
}

/// The wall sum (without `kappa / 2`) of [`HertzDisks::for_each_wall`] and, with `GRAD`, its
/// gradient terms `-kappa w` (low wall) and `+kappa w` (high wall) added to `grad`, in the scalar
/// code's order, 4 coordinates at a time. A coordinate `q` has at most one wall overlap
/// (`w = R - q` or `w = R - (side - q)`): a disk fits in the box, `2 R <= side`, so `q < R` and
/// `side - q < R` exclude each other, also in floating point. The other adds `+0` to the sum and
/// `+-0` to the gradient, which changes nothing (see [`contact_core`]).
#[inline]
#[target_feature(enable = "avx2")]
fn walls<const GRAD: bool>(radii: &[f64], x: &[f64], lx: f64, ly: f64, kappa: f64, grad: &mut [f64]) -> f64 {
    let dim = 2 * radii.len();
    assert!(x.len() == dim && (!GRAD || grad.len() == dim));
    let side = _mm256_setr_pd(lx, ly, lx, ly);
    // The scalar code's `sign * kappa`.
    let (k_low, k_high) = (_mm256_set1_pd(-kappa), _mm256_set1_pd(kappa));
    let zero = _mm256_setzero_pd();
    let mut wall = 0.0;
    let mut t = 0;
    while t + 4 <= dim {
        let q = load4(x, t);
        // [r0 r0 r1 r1] for the coordinates [x0 y0 x1 y1].
        let r = _mm256_permute4x64_pd::<0b01_01_00_00>(_mm256_castpd128_pd256(load2(radii, t / 2)));
        let low = _mm256_sub_pd(r, q);
        let high = _mm256_sub_pd(r, _mm256_sub_pd(side, q));
        let wl = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(low, zero), low);
        let wh = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(high, zero), high);
        if GRAD {
            let g = _mm256_add_pd(load4(grad, t), _mm256_mul_pd(k_low, wl));
            store4(grad, t, _mm256_add_pd(g, _mm256_mul_pd(k_high, wh)));
        }
        // The one overlap (or +0), exactly.
        let w = _mm256_add_pd(wl, wh);
        let mut w2 = [0.0; 4];
        store4(&mut w2, 0, _mm256_mul_pd(w, w));
        wall = wall + w2[0] + w2[1] + w2[2] + w2[3];
        t += 4;
    }
    // The last disk when n is odd: the scalar code.
    while t < dim {
        let (r, q, side) = (radii[t / 2], x[t], if t % 2 == 0 { lx } else { ly });
        let low = r - q;
        if low > 0.0 {
            wall += low * low;
            if GRAD {
                grad[t] += -kappa * low;
            }
        }
        let high = r - (side - q);
        if high > 0.0 {
            wall += high * high;
            if GRAD {
                grad[t] += kappa * high;
            }
        }
        t += 1;
    }
    wall
}

/// `_mm256_permutevar8x32_epi32` indices that move the lanes selected by an 8-bit mask to the
/// front, in lane order.
static COMPRESS8X32: [[u32; 8]; 256] = {
    let mut t = [[0u32; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let (mut out, mut lane) = (0, 0);
        while lane < 8 {
            if m & (1 << lane) != 0 {
                t[m][out] = lane as u32;
                out += 1;
            }
            lane += 1;
        }
        m += 1;
    }
    t
};

/// Buffers of the cell-list kernel, kept per thread so that a call allocates nothing once they
/// have grown to the system's size.
#[derive(Default)]
struct Scratch {
    /// By disk: its cell.
    cell: Vec<u32>,
    /// By cell: where its disks start in cell order (and one past the end); a fill pointer.
    start: Vec<u32>,
    fill: Vec<u32>,
    /// By position in cell order: the disk, its cell, its f32 coordinates and inflated radius.
    id: Vec<u32>,
    pcell: Vec<u32>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    rs: Vec<f32>,
    /// By cell, see [`CellInfo`].
    info: Vec<CellInfo>,
    /// Candidate pairs: the positions; the disks, energy terms and forces.
    cp: Vec<u32>,
    cq: Vec<u32>,
    ca: Vec<u32>,
    cb: Vec<u32>,
    e: Vec<f64>,
    f: Vec<f64>,
    /// The counting sorts: counts, the candidates by `b`, then by `(a, b)`.
    counts: Vec<u32>,
    by_b: Vec<u32>,
    perm: Vec<u32>,
}

/// Writes the items of `order` (indices into `keys`, each key below `range`) into `out`, stably
/// sorted by key (`counts` is scratch).
fn counting_sort(
    keys: &[u32],
    order: impl Iterator<Item = u32> + Clone,
    range: usize,
    counts: &mut Vec<u32>,
    out: &mut [u32],
) {
    filled(counts, range + 1, 0);
    for t in order.clone() {
        counts[keys[t as usize] as usize + 1] += 1;
    }
    let mut total = 0;
    for v in counts.iter_mut() {
        total += *v;
        *v = total;
    }
    for t in order {
        let slot = &mut counts[keys[t as usize] as usize];
        out[*slot as usize] = t;
        *slot += 1;
    }
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::default();
}

/// `v` with at least `len` elements (new ones `fill`, old contents kept).
fn at_least<T: Copy>(v: &mut Vec<T>, len: usize, fill: T) {
    if v.len() < len {
        v.resize(len, fill);
    }
}

/// `v` with exactly `len` elements, all `fill`.
fn filled<T: Copy>(v: &mut Vec<T>, len: usize, fill: T) {
    v.clear();
    v.resize(len, fill);
}

/// What the search of a disk in cell `c` needs: `[a_end, b_lo, b_hi]`, where `p + 1..a_end` are
/// the positions after it in its own cell and the east cell, `b_lo..b_hi` those of the three
/// cells above (contiguous in cell order).
type CellInfo = [u32; 3];

/// Pair and wall sums (without the factors) of the cell-list search (`n >= CELL_LIST_MIN_DISKS`),
/// with `GRAD` the gradient added to `grad` (zero on entry), the pairs summed in the order of
/// [`HertzDisks::for_each_pair_padded`], `i < j` lexicographic.
///
/// The search runs disk by disk (in cell order), over two ranges of positions: its own cell
/// after it followed by the east cell, and the three cells above (contiguous in cell order), 8
/// positions at a time in single precision (see [`f32_margin`]). The candidates' terms are
/// computed in the order found and summed in the order of two counting sorts, by the second
/// disk and then (stable) by the first.
#[target_feature(enable = "avx2")]
fn cells<const GRAD: bool>(
    d: &HertzDisks,
    x: &[f64],
    grad: &mut [f64],
    s: &mut Scratch,
) -> Option<(f64, f64)> {
    let (radii, n) = (&d.radii[..], d.radii.len());
    // The scalar code's cells.
    let grid = d.cell_grid(0.0);
    let CellGrid { ncx, ncy, wx, wy } = grid;
    let eps = f32_margin(x)?;
    let ncells = ncx * ncy;
    // (At most `MAX_DISKS` disks and `4 n + 1024` cells, see `cell_grid`: positions and cells
    // fit in i32 lanes.)
    assert!(x.len() == 2 * n && (!GRAD || grad.len() == 2 * n) && n < 1 << 24 && ncells < 1 << 27);
    // Each disk's cell, as the scalar code: min(max(floor(q / w), 0), cells - 1) (`max` with a
    // NaN first operand gives the second, 0, as `f64::max` does).
    filled(&mut s.cell, n, 0);
    {
        let w = _mm256_setr_pd(wx, wy, wx, wy);
        let top = _mm256_setr_pd(
            (ncx - 1) as f64,
            (ncy - 1) as f64,
            (ncx - 1) as f64,
            (ncy - 1) as f64,
        );
        let mut i = 0;
        while i + 2 <= n {
            let q = _mm256_floor_pd(_mm256_div_pd(load4(x, 2 * i), w));
            let c = _mm256_cvttpd_epi32(_mm256_min_pd(_mm256_max_pd(q, _mm256_setzero_pd()), top));
            let mut t = [0u32; 4];
            store4i(&mut t, 0, c);
            s.cell[i] = t[1] * ncx as u32 + t[0];
            s.cell[i + 1] = t[3] * ncx as u32 + t[2];
            i += 2;
        }
        if i < n {
            let (cx, cy) = (grid.index(x[2 * i], 0), grid.index(x[2 * i + 1], 1));
            s.cell[i] = (cy as usize * ncx + cx as usize) as u32;
        }
    }
    // Stable counting sort of the disks by cell, and their data in that order (padded with 8
    // disks that overlap nothing: a chunk of 8 positions starts at most at `n`).
    filled(&mut s.start, ncells + 1, 0);
    for &c in &s.cell {
        s.start[c as usize + 1] += 1;
    }
    let mut total = 0;
    for v in s.start.iter_mut() {
        total += *v;
        *v = total;
    }
    s.fill.clear();
    s.fill.extend_from_slice(&s.start[..ncells]);
    at_least(&mut s.id, n, 0);
    at_least(&mut s.pcell, n, 0);
    for v in [&mut s.xs, &mut s.ys, &mut s.rs] {
        at_least(v, n + 8, 0.0);
    }
    s.xs[n..n + 8].fill(f32::NAN);
    s.ys[n..n + 8].fill(f32::NAN);
    s.rs[n..n + 8].fill(0.0);
    {
        let (id, pcell, xs, ys, rs) = (
            &mut s.id[..n],
            &mut s.pcell[..n],
            &mut s.xs[..n],
            &mut s.ys[..n],
            &mut s.rs[..n],
        );
        for (i, &c) in s.cell.iter().enumerate() {
            let slot = &mut s.fill[c as usize];
            let p = *slot as usize;
            *slot += 1;
            id[p] = i as u32;
            pcell[p] = c;
            xs[p] = x[2 * i] as f32;
            ys[p] = x[2 * i + 1] as f32;
            rs[p] = inflate(radii[i], eps);
        }
    }
    filled(&mut s.info, ncells, [0; 3]);
    // An upper bound on the candidates.
    let mut most = 16;
    for cy in 0..ncy {
        for cx in 0..ncx {
            let c = cy * ncx + cx;
            let st = &s.start;
            let self_end = st[c + 1];
            let a_end = if cx + 1 < ncx { st[c + 2] } else { st[c + 1] };
            let (b_lo, b_hi) = if cy + 1 < ncy {
                let lo = if cx > 0 { st[c + ncx - 1] } else { st[c + ncx] };
                let hi = if cx + 1 < ncx {
                    st[c + ncx + 2]
                } else {
                    st[c + ncx + 1]
                };
                (lo, hi)
            } else {
                (n as u32, n as u32)
            };
            s.info[c] = [a_end, b_lo, b_hi];
            let here = (self_end - st[c]) as usize;
            most += here * ((a_end - st[c]) as usize + (b_hi - b_lo) as usize);
        }
    }
    // Crowded beyond any packing (many disks per cell): the scalar code, rather than lists of
    // that many candidates.
    if most > 64 * n + 4096 {
        return None;
    }
    for v in [&mut s.cp, &mut s.cq] {
        at_least(v, most + 8, 0);
    }
    // The search (on slices of fixed lengths, so that the compiler keeps their bounds in
    // registers and merges their checks).
    let mut count = 0;
    {
        let len = n + 8;
        let (xs, ys, rs) = (&s.xs[..len], &s.ys[..len], &s.rs[..len]);
        let (pcell, info) = (&s.pcell[..n], &s.info[..ncells]);
        let cap = most + 8;
        let (cp, cq) = (&mut s.cp[..cap], &mut s.cq[..cap]);
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        for p in 0..n {
            let inf = &info[pcell[p] as usize];
            let (a_end, b_lo, b_hi) = (inf[0] as usize, inf[1] as usize, inf[2] as usize);
            let (xi, yi, ri) = (
                _mm256_set1_ps(xs[p]),
                _mm256_set1_ps(ys[p]),
                _mm256_set1_ps(rs[p]),
            );
            let pv = _mm256_set1_epi32(p as i32);
            // One chunk of 8 positions from q0 (those before `end` count): test, append.
            macro_rules! chunk8 {
                ($q0:expr, $end:expr) => {{
                    let (q0, end): (usize, usize) = ($q0, $end);
                    let dx = _mm256_sub_ps(xi, load8f(xs, q0));
                    let dy = _mm256_sub_ps(yi, load8f(ys, q0));
                    let sum = _mm256_add_ps(ri, load8f(rs, q0));
                    let r2 = _mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy));
                    let hit = _mm256_cmp_ps::<_CMP_LT_OQ>(r2, _mm256_mul_ps(sum, sum));
                    let q = _mm256_add_epi32(_mm256_set1_epi32(q0 as i32), lanes);
                    let inside = _mm256_cmpgt_epi32(_mm256_set1_epi32(end as i32), q);
                    let m = _mm256_movemask_ps(_mm256_and_ps(hit, _mm256_castsi256_ps(inside))) as usize;
                    let perm = load8i(&COMPRESS8X32[m], 0);
                    store8i(cq, count, _mm256_permutevar8x32_epi32(q, perm));
                    store8i(cp, count, pv);
                    count += POPCOUNT8[m] as usize;
                }};
            }
            // Own cell after p, then east; then the row above: one chunk each, more only for
            // crowded cells.
            let mut q0 = p + 1;
            loop {
                chunk8!(q0, a_end);
                q0 += 8;
                if q0 >= a_end {
                    break;
                }
            }
            let mut q0 = b_lo;
            loop {
                chunk8!(q0, b_hi);
                q0 += 8;
                if q0 >= b_hi {
                    break;
                }
            }
        }
    }
    // The candidates' terms, 4 at a time in the order found.
    let cap = count + 4;
    at_least(&mut s.ca, cap, 0);
    at_least(&mut s.cb, cap, 0);
    at_least(&mut s.e, cap, 0.0);
    at_least(&mut s.f, 2 * cap, 0.0);
    {
        assert!(n >= 1 && s.id.len() >= n);
        let last = _mm_set1_epi32((n - 1) as i32);
        let mut t = 0;
        while t < count {
            let p4 = _mm_min_epu32(load4i(&s.cp, t), last);
            let q4 = _mm_min_epu32(load4i(&s.cq, t), last);
            // SAFETY: the positions are clamped to `n - 1`, and `n <= s.id.len()`.
            let (ip, iq) = unsafe {
                let id = s.id.as_ptr().cast::<i32>();
                (_mm_i32gather_epi32::<4>(id, p4), _mm_i32gather_epi32::<4>(id, q4))
            };
            let (a, b) = (_mm_min_epu32(ip, iq), _mm_max_epu32(ip, iq));
            store4i(&mut s.ca, t, a);
            store4i(&mut s.cb, t, b);
            contact_core::<GRAD>(x, radii, d.kappa, a, b, &mut s.e, &mut s.f, t);
            t += 4;
        }
    }
    // The candidates in `(a, b)` order (each pair is found once): a counting sort by `b`, then a
    // stable one by `a`. Then the sums in that order.
    filled(&mut s.by_b, count, 0);
    counting_sort(&s.cb[..count], 0..count as u32, n, &mut s.counts, &mut s.by_b);
    filled(&mut s.perm, count, 0);
    counting_sort(
        &s.ca[..count],
        s.by_b.iter().copied(),
        n,
        &mut s.counts,
        &mut s.perm,
    );
    let mut pair = 0.0;
    for &u in &s.perm {
        let u = u as usize;
        pair += s.e[u];
        if GRAD {
            let (i, j) = (s.ca[u] as usize, s.cb[u] as usize);
            let fxy = load2(&s.f, 2 * u);
            store2(grad, 2 * i, _mm_sub_pd(load2(grad, 2 * i), fxy));
            store2(grad, 2 * j, _mm_add_pd(load2(grad, 2 * j), fxy));
        }
    }
    Some((pair, walls::<GRAD>(radii, x, d.lx, d.ly, d.kappa, grad)))
}

/// Energy and gradient as [`evaluate`]`::<true>` computes them, from the candidate pairs of
/// `list` (rebuilt first when `x` has left its reach, see [`PairList`]), or `None` for radii
/// the kernel does not take, and where a rebuild is due at coordinates that [`evaluate`] hands
/// back. (A list built at coordinates up to `2^20` in magnitude serves points up to its reach
/// beyond, which [`evaluate`] would hand back: the f64 test and sums need no such bound, only the
/// single-precision scan does. From the cell list's size on, it also serves the crowded or sparse
/// cells that [`cells`] hands back: the list's search is the scalar one.)
///
/// The search is the cost the list saves: at the paper's 19 disks, the 171 pairs that
/// [`pair_search`] tests for about 30 candidates; from 96 disks on, the cells, scan and sorts of
/// [`cells`]. The candidates go through [`drain_listed`], which tests each in f64 again (a
/// candidate that does not overlap adds `+0`) and sums in list order, the scalar code's order
/// (`i < j`): the results are the same to the bit.
pub(super) fn evaluate_listed(
    d: &HertzDisks,
    x: &[f64],
    grad: &mut [f64],
    list: &mut PairList,
) -> Option<f64> {
    let n = d.radii.len();
    if !takes(d, x, grad.len()) {
        return None;
    }
    grad.fill(0.0);
    let (xs, grad) = (&x[..2 * n], &mut grad[..2 * n]);
    // SAFETY: the CPU has AVX2 (detected above), all that `listed` requires.
    let (pair, wall) = unsafe { listed(d, xs, grad, list) }?;
    Some(total(d, pair, wall, x))
}

/// Pair and wall sums (see [`all_pairs`] and [`cells`]) from the list's candidates, `None` for
/// coordinates that [`f32_margin`] rejects (as both do) where the list must be rebuilt.
#[target_feature(enable = "avx2")]
fn listed(d: &HertzDisks, x: &[f64], grad: &mut [f64], list: &mut PairList) -> Option<(f64, f64)> {
    // A list is built only at coordinates that `f32_margin` accepts (finite or NaN, at most
    // 2^20 in magnitude). One built at NaN serves nothing, so every `x` served is finite.
    if !(list.radii == d.radii && within(x, &list.reference, list.reach)) {
        f32_margin(x)?;
        list.rebuild(d, x);
    }
    let mut pair = 0.0;
    drain_listed(x, d.kappa, list, &mut pair, grad);
    Some((pair, walls::<true>(&d.radii, x, d.lx, d.ly, d.kappa, grad)))
}

/// Whether every `|x_k - y_k| <= reach` (false when a difference is NaN, or the lengths differ).
#[inline]
#[target_feature(enable = "avx2")]
fn within(x: &[f64], y: &[f64], reach: f64) -> bool {
    if x.len() != y.len() {
        return false;
    }
    let abs = _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX));
    let h = _mm256_set1_pd(reach);
    let mut ok = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    let mut t = 0;
    while t + 4 <= x.len() {
        let d = _mm256_and_pd(_mm256_sub_pd(load4(x, t), load4(y, t)), abs);
        ok = _mm256_and_pd(ok, _mm256_cmp_pd::<_CMP_LE_OQ>(d, h));
        t += 4;
    }
    _mm256_movemask_pd(ok) == 0b1111 && x[t..].iter().zip(&y[t..]).all(|(a, b)| (a - b).abs() <= reach)
}
