//! An independent reference implementation of the model (model.md sections 1 and 2), written from
//! the specification alone, for cross-checking the library and the CLI outputs.
//!
//! Deliberately simple: a plain all-pairs loop, `powf` for the Hertz powers, dense `Vec<Vec<f64>>`
//! matrices and a cyclic Jacobi eigenvalue solver. Nothing here is shared with `src/`.
//!
//! Conventions (model.md section 1):
//! - coordinates `x = [x0, y0, x1, y1, ...]`, box `[0, lx] x [0, ly]` with a wall on every side;
//! - pair overlap `delta = R_i + R_j - |x_i - x_j|`, pair energy `(4/9) kappa delta^(9/4)`, each
//!   unordered pair once; wall overlap `w = R_i - distance to wall`, wall energy `(kappa/2) w^2`;
//! - kappa = 1 throughout;
//! - coincident centres (r = 0): the direction `u` of `x_i - x_j` is taken as +x for the lower
//!   index i < j, and the tangential Hessian term `-(f/r)(I - u u^T)`, which diverges as r -> 0,
//!   is omitted. Only finiteness is checked for such states, never agreement with the library.
#![allow(dead_code)]
// Numerical code indexes several arrays by one coordinate index.
#![allow(clippy::needless_range_loop)]

/// Hertz exponent of the energy: E = (4/9) delta^(9/4).
const E_POW: f64 = 9.0 / 4.0;
/// Force exponent: f = delta^(5/4).
const F_POW: f64 = 5.0 / 4.0;
/// Stiffness exponent: k_n = (5/4) delta^(1/4).
const K_POW: f64 = 1.0 / 4.0;

/// The paper's 19 radii: 8 large (0.1313) then 11 small (0.0940).
pub fn paper_radii() -> Vec<f64> {
    let mut r = vec![0.1313; 8];
    r.resize(19, 0.0940);
    r
}

/// Unit vector from disk j to disk i, and the distance. For coincident centres, (1, 0) with r = 0
/// when i < j, (-1, 0) when i > j, so that the pair is antisymmetric.
fn pair_geometry(x: &[f64], i: usize, j: usize) -> ([f64; 2], f64) {
    let dx = x[2 * i] - x[2 * j];
    let dy = x[2 * i + 1] - x[2 * j + 1];
    let r = (dx * dx + dy * dy).sqrt();
    if r > 0.0 {
        ([dx / r, dy / r], r)
    } else if i < j {
        ([1.0, 0.0], 0.0)
    } else {
        ([-1.0, 0.0], 0.0)
    }
}

/// The four wall overlaps of disk i: [left, bottom, right, top], each index = coordinate
/// (0 = x, 1 = y) and the sign s of d w / d coordinate.
fn wall_overlaps(radii: &[f64], lx: f64, ly: f64, x: &[f64], i: usize) -> [(f64, usize, f64); 4] {
    let r = radii[i];
    let (xi, yi) = (x[2 * i], x[2 * i + 1]);
    [
        (r - xi, 0, -1.0),
        (r - yi, 1, -1.0),
        (r - (lx - xi), 0, 1.0),
        (r - (ly - yi), 1, 1.0),
    ]
}

/// Total energy, each pair counted once, kappa = 1.
pub fn energy(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> f64 {
    let n = radii.len();
    assert_eq!(x.len(), 2 * n);
    let mut e = 0.0;
    for i in 0..n {
        for j in (i + 1)..n {
            let (_, r) = pair_geometry(x, i, j);
            let delta = radii[i] + radii[j] - r;
            if delta > 0.0 {
                e += 4.0 / 9.0 * delta.powf(E_POW);
            }
        }
        for (w, _, _) in wall_overlaps(radii, lx, ly, x, i) {
            if w > 0.0 {
                e += 0.5 * w * w;
            }
        }
    }
    e
}

/// Forces F = -grad E.
pub fn forces(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> Vec<f64> {
    let n = radii.len();
    assert_eq!(x.len(), 2 * n);
    let mut f = vec![0.0; 2 * n];
    for i in 0..n {
        for j in (i + 1)..n {
            let (u, r) = pair_geometry(x, i, j);
            let delta = radii[i] + radii[j] - r;
            if delta > 0.0 {
                let fm = delta.powf(F_POW);
                for a in 0..2 {
                    f[2 * i + a] += fm * u[a];
                    f[2 * j + a] -= fm * u[a];
                }
            }
        }
        for (w, c, s) in wall_overlaps(radii, lx, ly, x, i) {
            if w > 0.0 {
                // E = w^2/2, dE/dc = w * s, F = -w s.
                f[2 * i + c] -= w * s;
            }
        }
    }
    f
}

/// Analytic Hessian of the energy (dense, 2N x 2N).
pub fn hessian(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> Vec<Vec<f64>> {
    let keep = vec![true; radii.len()];
    hessian_of_subsystem(radii, lx, ly, x, &keep)
}

/// Hessian of the system in which only the disks with `keep[i]` exist (the others are deleted
/// from the system, not merely from the matrix). Rows/columns of deleted disks are dropped: the
/// result is 2M x 2M for M kept disks, in the order of their indices.
pub fn hessian_of_subsystem(radii: &[f64], lx: f64, ly: f64, x: &[f64], keep: &[bool]) -> Vec<Vec<f64>> {
    let n = radii.len();
    assert_eq!(x.len(), 2 * n);
    let mut h = vec![vec![0.0; 2 * n]; 2 * n];
    for i in 0..n {
        if !keep[i] {
            continue;
        }
        for j in (i + 1)..n {
            if !keep[j] {
                continue;
            }
            let (u, r) = pair_geometry(x, i, j);
            let delta = radii[i] + radii[j] - r;
            if delta > 0.0 {
                let kn = 5.0 / 4.0 * delta.powf(K_POW);
                let fm = delta.powf(F_POW);
                let t = if r > 0.0 { fm / r } else { 0.0 };
                for a in 0..2 {
                    for b in 0..2 {
                        let id = if a == b { 1.0 } else { 0.0 };
                        let k = kn * u[a] * u[b] - t * (id - u[a] * u[b]);
                        h[2 * i + a][2 * i + b] += k;
                        h[2 * j + a][2 * j + b] += k;
                        h[2 * i + a][2 * j + b] -= k;
                        h[2 * j + a][2 * i + b] -= k;
                    }
                }
            }
        }
        for (w, c, _) in wall_overlaps(radii, lx, ly, x, i) {
            if w > 0.0 {
                h[2 * i + c][2 * i + c] += 1.0;
            }
        }
    }
    let idx: Vec<usize> = (0..2 * n).filter(|&k| keep[k / 2]).collect();
    idx.iter()
        .map(|&a| idx.iter().map(|&b| h[a][b]).collect())
        .collect()
}

/// Eigenvalues of a symmetric matrix, ascending, by cyclic Jacobi rotations.
pub fn eigenvalues(h: &[Vec<f64>]) -> Vec<f64> {
    let n = h.len();
    let mut a: Vec<Vec<f64>> = h.to_vec();
    for row in &a {
        assert_eq!(row.len(), n, "matrix must be square");
    }
    let frob: f64 = a.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|p| (0..n).filter(move |&q| q != p).map(move |q| (p, q)))
            .map(|(p, q)| a[p][q] * a[p][q])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-15 * frob || off == 0.0 {
            break;
        }
        for p in 0..n {
            for q in (p + 1)..n {
                let apq = a[p][q];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // A <- J^T A J with J the rotation in the (p, q) plane.
                for k in 0..n {
                    let akp = a[k][p];
                    let akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[p][k];
                    let aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
            }
        }
    }
    let mut ev: Vec<f64> = (0..n).map(|k| a[k][k]).collect();
    ev.sort_by(|p, q| p.partial_cmp(q).unwrap());
    ev
}

/// Number of contacts (other disks with delta > 0, walls with w > 0) of every disk, counting only
/// disks with `alive[j]`.
pub fn contact_counts(radii: &[f64], lx: f64, ly: f64, x: &[f64], alive: &[bool]) -> Vec<usize> {
    let n = radii.len();
    let mut c = vec![0usize; n];
    for i in 0..n {
        for (w, _, _) in wall_overlaps(radii, lx, ly, x, i) {
            if w > 0.0 {
                c[i] += 1;
            }
        }
        for j in 0..n {
            if j != i && alive[j] {
                let (_, r) = pair_geometry(x, i, j);
                if radii[i] + radii[j] - r > 0.0 {
                    c[i] += 1;
                }
            }
        }
    }
    c
}

/// Rattlers by recursive removal: repeatedly remove one disk with fewer than 3 contacts
/// (contacts with removed disks do not count), recounting after each removal. `true` = rattler.
pub fn rattlers(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> Vec<bool> {
    let n = radii.len();
    let mut alive = vec![true; n];
    loop {
        let c = contact_counts(radii, lx, ly, x, &alive);
        match (0..n).find(|&i| alive[i] && c[i] < 3) {
            Some(i) => alive[i] = false,
            None => break,
        }
    }
    alive.iter().map(|&a| !a).collect()
}

/// Eigenvalues (ascending) of the Hessian of the non-rattlers alone (rattlers deleted from the
/// system). Empty when every disk is a rattler.
pub fn reduced_eigenvalues(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> Vec<f64> {
    let keep: Vec<bool> = rattlers(radii, lx, ly, x).iter().map(|&r| !r).collect();
    eigenvalues(&hessian_of_subsystem(radii, lx, ly, x, &keep))
}

/// "floppy" (no non-rattler), "jammed" (every eigenvalue of the non-rattler Hessian > 1e-12) or
/// "unstable" (some eigenvalue <= 1e-12).
pub fn label(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> &'static str {
    let ev = reduced_eigenvalues(radii, lx, ly, x);
    if ev.is_empty() {
        "floppy"
    } else if ev.iter().all(|&e| e > 1e-12) {
        "jammed"
    } else {
        "unstable"
    }
}

/// Largest absolute component.
pub fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, &a| m.max(a.abs()))
}

/// Overlapping pairs `(i, j)`, `i < j` (delta > 0), in lexicographic order.
pub fn contact_pairs(radii: &[f64], x: &[f64]) -> Vec<(usize, usize)> {
    let n = radii.len();
    let mut pairs = Vec::new();
    for i in 0..n {
        for j in (i + 1)..n {
            let (_, r) = pair_geometry(x, i, j);
            if radii[i] + radii[j] - r > 0.0 {
                pairs.push((i, j));
            }
        }
    }
    pairs
}

/// Wall contacts `(disk, wall)` with wall 0 = left, 1 = bottom, 2 = right, 3 = top (w > 0).
pub fn wall_contacts(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> Vec<(usize, usize)> {
    let mut walls = Vec::new();
    for i in 0..radii.len() {
        for (k, (w, _, _)) in wall_overlaps(radii, lx, ly, x, i).into_iter().enumerate() {
            if w > 0.0 {
                walls.push((i, k));
            }
        }
    }
    walls
}

/// Smallest |delta| over all pairs and |w| over all walls (contacts or not): how close the
/// configuration is to a change of its contact network, where the energy stops being smooth.
pub fn min_gap(radii: &[f64], lx: f64, ly: f64, x: &[f64]) -> f64 {
    let n = radii.len();
    let mut m = f64::INFINITY;
    for i in 0..n {
        for j in (i + 1)..n {
            let (_, r) = pair_geometry(x, i, j);
            m = m.min((radii[i] + radii[j] - r).abs());
        }
        for (w, _, _) in wall_overlaps(radii, lx, ly, x, i) {
            m = m.min(w.abs());
        }
    }
    m
}
