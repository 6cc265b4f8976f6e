//! Dense symmetric eigenproblems and inertia counts of Hessians.
//!
//! Below [`LARGE`] (the 19 and 64 disks of the paper and the tests) nalgebra's unblocked solvers:
//! fastest there, and the stored networks depend on their results to the bit. From [`LARGE`] on,
//! faer's blocked ones, where the Hessians dominate a string's cost: at 256 and 1024 disks the
//! decomposition with vectors is 2.5 and 4 times faster than nalgebra's, and the inertia count by
//! `LBL^T` 7 and 15 times faster than nalgebra's tridiagonal form alone (`cargo bench --bench
//! kernel -- eigen`).

use nalgebra::{DMatrix, SymmetricEigen, SymmetricTridiagonal};

/// The matrix dimension from which faer decomposes and counts: the Hessians of 96 disks and more,
/// the systems whose force kernel uses a cell list.
pub const LARGE: usize = 192;

/// Eigenvalues in ascending order and the matching eigenvectors (as columns).
pub struct Spectrum {
    pub values: Vec<f64>,
    pub vectors: DMatrix<f64>,
}

/// nalgebra's symmetric eigensolver returns NaN for some finite, mostly-zero matrices (a single
/// contact of overlap 1e-12 in a 38 x 38 Hessian, say: dimforge/nalgebra#379). Where it does, the
/// matrix is decomposed again shifted by `sigma I` (the same eigenvectors, eigenvalues moved by
/// sigma, a rounding error of about 1e-16 sigma), with sigma of the order of the matrix's entries.
fn decompose(h: DMatrix<f64>, vectors: bool) -> (Vec<f64>, Option<DMatrix<f64>>) {
    let n = h.nrows();
    if n >= LARGE {
        if let Some(result) = decompose_blocked(&h, vectors) {
            return result;
        }
    }
    let scale = h.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let finite = |e: &SymmetricEigen<f64, nalgebra::Dyn>| {
        e.eigenvalues.iter().all(|v| v.is_finite())
            && (!vectors || e.eigenvectors.iter().all(|v| v.is_finite()))
    };
    let mut last = None;
    for sigma in [0.0, scale.max(1e-300), -scale.max(1e-300), 3.0 * scale + 1.0] {
        if !h.iter().all(|v| v.is_finite()) {
            break;
        }
        let mut shifted = h.clone();
        for k in 0..n {
            shifted[(k, k)] += sigma;
        }
        let e = SymmetricEigen::new(shifted);
        let ok = finite(&e);
        let values: Vec<f64> = e.eigenvalues.iter().map(|v| v - sigma).collect();
        let result = (values, vectors.then_some(e.eigenvectors));
        if ok {
            return result;
        }
        last = Some(result);
    }
    last.unwrap_or_else(|| {
        (
            vec![f64::NAN; n],
            vectors.then(|| DMatrix::from_element(n, n, f64::NAN)),
        )
    })
}

/// faer's decomposition (eigenvalues ascending), or None where the matrix or a result is not
/// finite or the iteration did not converge (the caller then tries nalgebra's).
fn decompose_blocked(h: &DMatrix<f64>, vectors: bool) -> Option<(Vec<f64>, Option<DMatrix<f64>>)> {
    if !h.iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = h.nrows();
    let a = faer::MatRef::from_column_major_slice(h.as_slice(), n, n);
    let (values, vectors) = if vectors {
        let e = a.self_adjoint_eigen(faer::Side::Lower).ok()?;
        let values: Vec<f64> = e.S().column_vector().iter().copied().collect();
        let u = e.U();
        (values, Some(DMatrix::from_fn(n, n, |r, c| u[(r, c)])))
    } else {
        (a.self_adjoint_eigenvalues(faer::Side::Lower).ok()?, None)
    };
    let finite = values
        .iter()
        .chain(vectors.iter().flat_map(|v| v.iter()))
        .all(|v| v.is_finite());
    finite.then_some((values, vectors))
}

/// The number of eigenvalues of the symmetric `h` below `x` by Sylvester's law of inertia on the
/// Bunch-Kaufman factorisation `P (h - x I) P^T = L B L^T` (faer's `lblt`): the count of negative
/// eigenvalues of `B`, whose blocks are 1 x 1 (the sign of `d`; `d = 0` counts as below, as in
/// [`count_below`]) or 2 x 2 `[[a, b], [b, c]]` (one negative eigenvalue where `ac - b^2 < 0`,
/// two where the determinant is positive and `a + c < 0`, and where it is zero one eigenvalue
/// at 0 and one of the sign of `a + c`). None where the factors are not finite.
fn count_below_blocked(h: &DMatrix<f64>, x: f64) -> Option<usize> {
    let n = h.nrows();
    let shifted = faer::Mat::<f64>::from_fn(n, n, |r, c| if r == c { h[(r, c)] - x } else { h[(r, c)] });
    inertia(&shifted.lblt(faer::Side::Lower))
}

/// `x` with `h x = b` by faer's Bunch-Kaufman factorisation of the symmetric `h`, and the number
/// of `h`'s eigenvalues at or below 0 from its pivots (as [`count_below`] from [`LARGE`] on).
/// None where a pivot or `x` is not finite (a singular `h` gives an infinite `x`).
pub(crate) fn solve_symmetric(h: faer::Mat<f64>, b: &[f64]) -> Option<(Vec<f64>, usize)> {
    use faer::linalg::solvers::Solve;
    let f = h.lblt(faer::Side::Lower);
    let below = inertia(&f)?;
    let x = f.solve(faer::Mat::<f64>::from_fn(b.len(), 1, |r, _| b[r]));
    let x: Vec<f64> = (0..b.len()).map(|r| x[(r, 0)]).collect();
    x.iter().all(|v| v.is_finite()).then_some((x, below))
}

/// The eigenvalues at or below 0 of `B` in a Bunch-Kaufman factorisation (those of the factorised
/// matrix, by Sylvester's law of inertia); None where a pivot is not finite.
fn inertia(f: &faer::linalg::solvers::Lblt<f64>) -> Option<usize> {
    let (d, e) = (f.B_diag().column_vector(), f.B_subdiag().column_vector());
    let n = d.nrows();
    let (mut count, mut k) = (0, 0);
    while k < n {
        if k + 1 < n && e[k] != 0.0 {
            count += block_below(d[k], e[k], d[k + 1])?;
            k += 2;
        } else {
            if !d[k].is_finite() {
                return None;
            }
            count += usize::from(d[k] <= 0.0);
            k += 1;
        }
    }
    Some(count)
}

/// The eigenvalues of `[[a, b], [b, c]]` at or below 0, from the signs of its determinant and
/// trace, computed on the block scaled to a largest entry of 1 (so that neither overflows nor
/// underflows to a wrong sign: entries of 1e-170 square to 0 unscaled); None where an entry is
/// not finite. (Bunch-Kaufman's 2 x 2 pivots are indefinite, a negative determinant, in exact
/// arithmetic; the other cases guard against rounding.)
fn block_below(a: f64, b: f64, c: f64) -> Option<usize> {
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return None;
    }
    let m = a.abs().max(b.abs()).max(c.abs());
    if m == 0.0 {
        return Some(2);
    }
    let (a, b, c) = (a / m, b / m, c / m);
    let (det, trace) = (a * c - b * b, a + c);
    Some(if det < 0.0 {
        1
    } else if det > 0.0 {
        2 * usize::from(trace < 0.0)
    } else {
        1 + usize::from(trace <= 0.0)
    })
}

/// Eigen-decomposition of a symmetric matrix, sorted ascending. Non-finite only for a non-finite
/// matrix or where every shifted decomposition failed.
pub fn spectrum(h: DMatrix<f64>) -> Spectrum {
    let n = h.nrows();
    let (values, vectors) = decompose(h, true);
    let vectors = vectors.expect("asked for vectors");
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    Spectrum {
        values: order.iter().map(|&k| values[k]).collect(),
        vectors: DMatrix::from_fn(n, n, |r, c| vectors[(r, order[c])]),
    }
}

/// The number of eigenvalues of the symmetric `h` below `x`, without computing them: Sylvester's
/// law of inertia on `T - x I`, `T` the Householder tridiagonal form (orthogonally similar to
/// `h`), whose `LDL^T` pivots are the Sturm sequence `q_0 = d_0 - x`, `q_i = d_i - x - e_(i-1)^2 /
/// q_(i-1)`; a pivot below `pivmin = MIN_POSITIVE max(1, max e_i^2)` in magnitude is replaced by
/// `-pivmin` (as LAPACK's `dstebz`), so an eigenvalue exactly at `x` counts as below it. A fifth
/// of a full decomposition's cost for the 19-disk Hessian: the hand-off test rejects most points
/// on their index alone. Where the tridiagonal form is not finite, the eigenvalues of [`decompose`]
/// (with its shifted retries) are counted. From [`LARGE`] on, the inertia of a Bunch-Kaufman
/// factorisation instead (a quarter of the tridiagonalisation's operations, blocked), with the
/// same fallback. None for a non-finite matrix or `x`, or where no decomposition is finite.
pub fn count_below(h: &DMatrix<f64>, x: f64) -> Option<usize> {
    if !h.iter().all(|v| v.is_finite()) || !x.is_finite() {
        return None;
    }
    if h.nrows() == 0 {
        return Some(0);
    }
    let counted = if h.nrows() >= LARGE {
        count_below_blocked(h, x)
    } else {
        count_below_sturm(h, x)
    };
    counted.or_else(|| {
        // Where the factors are not finite (nalgebra's Householder step can fail on finite,
        // mostly-zero matrices, see [`decompose`]), the decomposition with its shifted retries
        // decides.
        let values = eigenvalues(h.clone());
        values
            .iter()
            .all(|v| v.is_finite())
            .then(|| values.iter().filter(|&&v| v < x).count())
    })
}

/// [`count_below`] by the Sturm sequence of nalgebra's Householder tridiagonal form; None where
/// that form is not finite.
fn count_below_sturm(h: &DMatrix<f64>, x: f64) -> Option<usize> {
    let (d, e) = SymmetricTridiagonal::new(h.clone()).unpack_tridiagonal();
    if !d.iter().chain(e.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let largest_e2 = e.iter().fold(1.0_f64, |m, v| m.max(v * v));
    let pivmin = f64::MIN_POSITIVE * largest_e2;
    let mut count = 0;
    let mut q = 1.0_f64;
    for (i, di) in d.iter().enumerate() {
        let coupling = if i == 0 { 0.0 } else { e[i - 1] * e[i - 1] / q };
        q = di - x - coupling;
        if q.abs() < pivmin {
            q = -pivmin;
        }
        if q < 0.0 {
            count += 1;
        }
    }
    Some(count)
}

/// Eigenvalues only, ascending. (Below [`LARGE`] computed with the eigenvectors, so that they are
/// [`spectrum`]'s to the bit.)
pub fn eigenvalues(h: DMatrix<f64>) -> Vec<f64> {
    let vectors = h.nrows() < LARGE;
    let (mut v, _) = decompose(h, vectors);
    v.sort_by(f64::total_cmp);
    v
}

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// The largest eigenvalue of a symmetric positive semi-definite matrix, by
/// power iteration: the Rayleigh quotient after `iterations` products, from a fixed vector of
/// alternating signs (the stiffest mode of a packing is two touching disks moving against each
/// other). It approaches `lambda_max` from below; O(iterations n^2), no decomposition.
pub fn largest_eigenvalue(h: &DMatrix<f64>, iterations: usize) -> f64 {
    let n = h.nrows();
    // Symmetric: the column-major columns are the rows.
    let h = h.as_slice();
    let mut v: Vec<f64> = (0..n).map(|k| if k % 4 < 2 { 1.0 } else { -1.0 }).collect();
    let mut w = vec![0.0; n];
    let mut estimate = 0.0;
    for _ in 0..iterations {
        let len = norm(&v);
        if len == 0.0 || !len.is_finite() {
            return estimate;
        }
        v.iter_mut().for_each(|a| *a /= len);
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = dot(&h[i * n..(i + 1) * n], &v);
        }
        estimate = dot(&v, &w);
        std::mem::swap(&mut v, &mut w);
    }
    estimate
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Symmetric test matrices of the sizes `sizes`: dense random, sparse (mostly zero, like a
    /// Hessian with few contacts) with entries over 14 decades, repeated eigenvalues, diagonal,
    /// and zero.
    fn kinds(sizes: &[usize], seed: u64) -> Vec<DMatrix<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        for &n in sizes {
            let dense = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
            out.push(&dense + dense.transpose());
            let mut sparse = DMatrix::zeros(n, n);
            for _ in 0..n {
                let (i, j) = (rng.gen_range(0..n), rng.gen_range(0..n));
                let v = rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-12..2));
                sparse[(i, j)] += v;
                sparse[(j, i)] += v;
            }
            out.push(sparse);
            // Q diag(0, 0, 0, 1, 1, 1, ...) Q^T - 0.5: repeated eigenvalues.
            let q = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0)).qr().q();
            let d = DMatrix::from_diagonal(&nalgebra::DVector::from_fn(n, |i, _| (i / 3) as f64 - 0.5));
            out.push(&q * d * q.transpose());
            out.push(DMatrix::from_diagonal(&nalgebra::DVector::from_fn(n, |i, _| {
                (i as f64 - 2.5) * 1e-3
            })));
            out.push(DMatrix::zeros(n, n));
        }
        out
    }

    /// Test matrices below [`LARGE`], where nalgebra decomposes and counts.
    fn matrices() -> Vec<DMatrix<f64>> {
        kinds(&[1, 2, 3, 5, 16, 38, 64], 5)
    }

    /// Test matrices at and above [`LARGE`], where faer decomposes and counts: the [`kinds`],
    /// and the Hessian of 100 disks at 0.84 packing fraction at random places (contacts of every
    /// overlap, most entries zero).
    fn large_matrices() -> Vec<DMatrix<f64>> {
        use crate::model::{HertzDisks, Landscape};
        let mut out = kinds(&[LARGE, LARGE + 13], 7);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let disks = HertzDisks::paper_like_at(100, 0.84);
        let (lx, ly) = disks.box_size();
        let x: Vec<f64> = (0..200)
            .map(|k| rng.gen_range(0.0..1.0) * if k % 2 == 0 { lx } else { ly })
            .collect();
        out.push(disks.hessian(&x));
        out
    }

    #[test]
    fn large_spectra_are_nalgebras_and_orthonormal() {
        for h in large_matrices() {
            let n = h.nrows();
            let scale = h.iter().fold(0.0_f64, |m, v| m.max(v.abs())).max(1e-300);
            let tol = 1e-13 * scale * n as f64;
            let blocked = spectrum(h.clone());
            let mut reference: Vec<f64> = SymmetricEigen::new(h.clone())
                .eigenvalues
                .iter()
                .copied()
                .collect();
            reference.sort_by(f64::total_cmp);
            for (a, b) in blocked.values.iter().zip(&reference) {
                assert!(
                    (a - b).abs() <= tol,
                    "n {n}: eigenvalue {a} against nalgebra's {b}"
                );
            }
            assert_eq!(eigenvalues(h.clone()).len(), n);
            for (a, b) in eigenvalues(h.clone()).iter().zip(&reference) {
                assert!(
                    (a - b).abs() <= tol,
                    "n {n}: eigenvalue {a} (values only) against {b}"
                );
            }
            let v = &blocked.vectors;
            let residual =
                &h * v - v * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(blocked.values.clone()));
            let residual = residual.iter().fold(0.0_f64, |m, r| m.max(r.abs()));
            assert!(residual <= tol, "n {n}: |H V - V L| {residual}");
            let gram = v.transpose() * v - DMatrix::<f64>::identity(n, n);
            let gram = gram.iter().fold(0.0_f64, |m, r| m.max(r.abs()));
            assert!(gram <= 1e-13 * n as f64, "n {n}: |V^T V - I| {gram}");
        }
    }

    #[test]
    fn count_below_agrees_with_the_spectrum() {
        for h in matrices().into_iter().chain(large_matrices()) {
            let n = h.nrows();
            let scale = h.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            let values = spectrum(h.clone()).values;
            // Away from every eigenvalue by more than the decompositions' rounding, the counts
            // agree: just beside each eigenvalue, and midway between neighbours (the tiny ones of
            // the sparse matrices included).
            let probes = values
                .iter()
                .flat_map(|v| [v - 1e-3 * (1.0 + v.abs()), v + 1e-3 * (1.0 + v.abs())])
                .chain(values.windows(2).map(|w| 0.5 * (w[0] + w[1])))
                .chain([-1e-6, 0.0, 1e-6]);
            for x in probes {
                if values
                    .iter()
                    .any(|v| (v - x).abs() <= 1e-12 * (1.0 + scale) * n as f64)
                {
                    continue;
                }
                let expected = values.iter().filter(|&&v| v < x).count();
                assert_eq!(
                    count_below(&h, x),
                    Some(expected),
                    "n {n}, x {x}, values {values:?}"
                );
            }
        }
    }

    #[test]
    fn two_by_two_blocks_count_their_eigenvalues_at_or_below_zero() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..2000 {
            let [a, b, c] = [(); 3].map(|_| rng.gen_range(-1.0..1.0));
            let values = eigenvalues(DMatrix::from_row_slice(2, 2, &[a, b, b, c]));
            if values.iter().any(|v: &f64| v.abs() < 1e-12) {
                continue;
            }
            let expected = values.iter().filter(|&&v| v < 0.0).count();
            assert_eq!(block_below(a, b, c), Some(expected), "{a} {b} {c}: {values:?}");
        }
        // A zero eigenvalue counts as below, as in `count_below`.
        assert_eq!(block_below(1.0, 1.0, 1.0), Some(1));
        assert_eq!(block_below(-1.0, 1.0, -1.0), Some(2));
        assert_eq!(block_below(0.0, 0.0, 0.0), Some(2));
        assert_eq!(block_below(f64::INFINITY, 0.0, 1.0), None);
        // Entries whose products underflow or overflow unscaled.
        assert_eq!(block_below(0.0, 1e-170, 0.0), Some(1));
        assert_eq!(block_below(1e-170, 1e-200, 1e-170), Some(0));
        assert_eq!(block_below(-1e200, 1e200, 0.5e200), Some(1));
        assert_eq!(block_below(-1e200, 1e-100, -1e200), Some(2));
    }

    /// At and above [`LARGE`]: eigenvalues exactly at the threshold count as below (as the Sturm
    /// count below [`LARGE`]), and matrices whose factorisation underflows or overflows are counted
    /// right (through the scaled 2 x 2 rule, or the fallback to the decomposition).
    #[test]
    fn large_counts_at_ties_and_extreme_scales() {
        let n = LARGE;
        assert_eq!(count_below(&DMatrix::zeros(n, n), 0.0), Some(n));
        let diagonal = DMatrix::from_diagonal(&nalgebra::DVector::from_fn(n, |i, _| i as f64));
        assert_eq!(count_below(&diagonal, 5.0), Some(6));
        assert_eq!(count_below(&diagonal, 5.5), Some(6));
        // Blocks [[0, b], [b, 0]] (eigenvalues +-b) along the diagonal: Bunch-Kaufman takes each
        // as a 2 x 2 pivot.
        for b in [1e-170, 1.0, 1e200] {
            let h = DMatrix::from_fn(n, n, |r, c| if r / 2 == c / 2 && r != c { b } else { 0.0 });
            assert_eq!(count_below(&h, 0.0), Some(n / 2), "b = {b}");
        }
    }

    #[test]
    fn count_below_survives_a_vanishing_pivot_and_an_empty_matrix() {
        // [[0, 1], [1, 0]] at 0: the first pivot is exactly zero; the eigenvalues are -1 and 1.
        let h = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 1.0, 0.0]);
        assert_eq!(count_below(&h, 0.0), Some(1));
        assert_eq!(count_below(&DMatrix::<f64>::zeros(0, 0), 0.0), Some(0));
    }

    #[test]
    fn count_below_refuses_non_finite_input() {
        let mut h = DMatrix::<f64>::identity(4, 4);
        assert_eq!(count_below(&h, 2.0), Some(4));
        assert_eq!(count_below(&h, f64::NAN), None);
        h[(1, 2)] = f64::NAN;
        h[(2, 1)] = f64::NAN;
        assert_eq!(count_below(&h, 0.0), None);
    }
}
