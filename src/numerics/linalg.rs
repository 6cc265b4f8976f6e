//! Small dense symmetric eigenproblems (the Hessians of up to a few hundred disks).

use nalgebra::{DMatrix, SymmetricEigen, SymmetricTridiagonal};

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
/// (with its shifted retries) are counted. None for a non-finite matrix or `x`, or where no
/// decomposition is finite.
pub fn count_below(h: &DMatrix<f64>, x: f64) -> Option<usize> {
    if !h.iter().all(|v| v.is_finite()) || !x.is_finite() {
        return None;
    }
    if h.nrows() == 0 {
        return Some(0);
    }
    let (d, e) = SymmetricTridiagonal::new(h.clone()).unpack_tridiagonal();
    if !d.iter().chain(e.iter()).all(|v| v.is_finite()) {
        // nalgebra's Householder step can fail on finite, mostly-zero matrices (see
        // [`decompose`]); the decomposition with its shifted retries decides.
        let values = eigenvalues(h.clone());
        return values
            .iter()
            .all(|v| v.is_finite())
            .then(|| values.iter().filter(|&&v| v < x).count());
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

/// Eigenvalues only, ascending.
pub fn eigenvalues(h: DMatrix<f64>) -> Vec<f64> {
    let (mut v, _) = decompose(h, true);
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

    /// Symmetric test matrices: dense random, sparse (mostly zero, like a Hessian with few
    /// contacts) with entries over 14 decades, repeated eigenvalues, diagonal, and zero.
    fn matrices() -> Vec<DMatrix<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut out = Vec::new();
        for n in [1usize, 2, 3, 5, 16, 38, 64] {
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

    #[test]
    fn count_below_agrees_with_the_spectrum() {
        for h in matrices() {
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
