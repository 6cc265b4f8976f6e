//! Frictionless Hertzian disks in a rectangular box with soft walls (paper section 2, model.md
//! section 1).

use super::{Landscape, StateError};
use nalgebra::DMatrix;

#[cfg(target_arch = "x86_64")]
mod simd;

/// Radius of the paper's 8 large disks.
pub const PAPER_LARGE_RADIUS: f64 = 0.1313;
/// Radius of the paper's 11 small disks.
pub const PAPER_SMALL_RADIUS: f64 = 0.0940;

/// Centres closer than this are treated as coincident: the pair force then points along +x for
/// the lower-indexed disk (a documented, deterministic choice; the true gradient is undefined at
/// distance 0) and the Hessian keeps only its normal part, because the tangential part
/// `f/r` has no limit.
const COINCIDENT: f64 = 1e-150;

/// The most disks a system may have. Hessians are dense `2N x 2N` matrices (8 `(2N)^2` bytes
/// each: 537 MB at 4096 disks, 12.8 GB at 20,000), and 4096 disks is already hours per minimum.
pub const MAX_DISKS: usize = 4096;

/// From this many disks on the pair search uses a cell list (cost linear in N); below it the
/// plain all-pairs loop is faster.
const CELL_LIST_MIN_DISKS: usize = 96;

/// The contacts of a configuration.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Contacts {
    /// Overlapping pairs `(i, j)`, `i < j`, sorted.
    pub pairs: Vec<(usize, usize)>,
    /// Disks touching a wall, by disk.
    pub walls: Vec<(usize, Wall)>,
}

/// Candidate pairs for the energy and gradient of configurations near a reference one (a Verlet
/// list), for [`Landscape::energy_gradient_listed`]: one list per sequence of nearby
/// configurations (an image of a string, a descent).
///
/// A list built at `y` holds, in the scalar search's order (`i < j`, lexicographic), the pairs
/// with `|y_i - y_j|^2 < (R_i + R_j + skin)^2` (as computed), `skin = max R / 8`. It serves every
/// `x` with `|x_k - y_k| <= reach = skin / 4` for all coordinates `k` (as computed), and is
/// rebuilt at `x` otherwise. Why no overlap is missed: with `u = 2^-53`, each f64 operation off
/// by a relative `u` at most, and a loose `8u` for each chain of them, a pair left out has
/// `|y_i - y_j| >= (R_i + R_j + skin)(1 - 8u)`; each disk moved by at most `sqrt(2) reach (1 +
/// 8u)`, so `|x_i - x_j| >= R_i + R_j + skin (1 - sqrt(2) / 2) - 8u (R_i + R_j + 2 skin)`, which
/// is above `(R_i + R_j)(1 + 8u)`, beyond what the f64 test `r2 < s^2` can pass, by about `0.29
/// skin` against rounding of at most `300u skin` (as `R_i + R_j <= 16 skin`). The coordinates'
/// magnitude does not enter: a difference of f64 numbers is off by a relative `u`.
///
/// A list remembers the radii it was built for and is rebuilt for other radii (the box and
/// `kappa` do not enter it). From the cell list's size on, a rebuild finds the same pairs, in
/// the same order, with the cell search (cells of side `2 max R + skin`, see
/// [`HertzDisks::for_each_pair_padded`]). The AVX2 kernel uses the list; elsewhere it is ignored.
#[derive(Debug, Clone, Default)]
pub struct PairList {
    radii: Vec<f64>,
    reference: Vec<f64>,
    /// Candidates `i < j` as the offsets `[2 i, 2 j]` of their coordinates, `count` of them,
    /// then copies of the last up to a multiple of 4; every offset is below `2 radii.len() - 1`
    /// (the AVX2 kernel's unchecked loads rely on it).
    offsets: Vec<[u32; 2]>,
    /// By candidate (the copies included): the radius sum `R_i + R_j`.
    sums: Vec<f64>,
    /// Scratch of a rebuild by the cell search.
    keys: Vec<u64>,
    count: usize,
    reach: f64,
    rebuilds: u64,
}

impl PairList {
    pub fn new() -> Self {
        Self::default()
    }

    /// How often the list was (re)built.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// How far (in every coordinate) from the configuration it was last built at the list
    /// serves; 0 before it is first built.
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// The number of candidate pairs.
    pub fn candidates(&self) -> usize {
        self.count
    }

    /// Rebuilds the list at `x` for `d` (`x` of length `2 n`).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    fn rebuild(&mut self, d: &HertzDisks, x: &[f64]) {
        let n = d.radii.len();
        assert!(n <= MAX_DISKS && x.len() == 2 * n);
        let skin = d.max_radius / 8.0;
        self.rebuilds += 1;
        self.radii.clone_from(&d.radii);
        self.reference.clear();
        self.reference.extend_from_slice(x);
        self.reach = skin / 4.0;
        self.offsets.clear();
        let offsets = &mut self.offsets;
        d.for_each_pair_padded(skin, x, &mut self.keys, |i, j, _, _, _, _| {
            offsets.push([2 * i as u32, 2 * j as u32])
        });
        self.count = self.offsets.len();
        // (An empty list needs no padding.)
        if let Some(&pad) = self.offsets.last() {
            self.offsets.resize(self.count.next_multiple_of(4), pad);
        }
        self.sums.clear();
        let r = &d.radii;
        self.sums.extend(
            self.offsets
                .iter()
                .map(|&[a, b]| r[a as usize / 2] + r[b as usize / 2]),
        );
    }
}

/// Calls `visit(i, j, dx, dy, r2, s)` for every pair `i < j` (lexicographic) closer than `s =
/// (R_i + pad) + R_j` (with `dx = x_i - x_j`, `r2 = dx^2 + dy^2 < s^2`): the all-pairs search of
/// [`HertzDisks::for_each_pair_padded`].
#[inline]
fn for_each_pair_within(
    radii: &[f64],
    pad: f64,
    x: &[f64],
    mut visit: impl FnMut(usize, usize, f64, f64, f64, f64),
) {
    let n = radii.len();
    for i in 0..n {
        let (xi, yi, ri) = (x[2 * i], x[2 * i + 1], radii[i] + pad);
        for j in (i + 1)..n {
            let dx = xi - x[2 * j];
            let dy = yi - x[2 * j + 1];
            let s = ri + radii[j];
            let r2 = dx * dx + dy * dy;
            if r2 < s * s {
                visit(i, j, dx, dy, r2, s);
            }
        }
    }
}

/// The pair `(i, j)` of a key `i 2^32 + j` of [`HertzDisks::cell_pairs`].
fn key_pair(key: u64) -> (usize, usize) {
    ((key >> 32) as usize, (key & u64::from(u32::MAX)) as usize)
}

/// The cells of [`HertzDisks::cell_pairs`]: `ncx` by `ncy`, of sides `wx` and `wy`.
#[derive(Debug, Clone, Copy)]
struct CellGrid {
    ncx: usize,
    ncy: usize,
    wx: f64,
    wy: f64,
}

impl CellGrid {
    /// The cell index along `axis` (0 for x) of the coordinate `q`: `min(max(floor(q / w), 0),
    /// cells - 1)`, as a float (NaN goes to 0 as `f64::max` ignores it, `-inf` to 0, `+inf` and
    /// huge values to the last cell).
    #[inline]
    fn index(&self, q: f64, axis: usize) -> f64 {
        let (w, cells) = if axis == 0 {
            (self.wx, self.ncx)
        } else {
            (self.wy, self.ncy)
        };
        (q / w).floor().max(0.0).min((cells - 1) as f64)
    }
}

/// One of the four walls of the box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Wall {
    Left,
    Right,
    Bottom,
    Top,
}

/// N disks with radii `R_i` in the box `[0, Lx] x [0, Ly]`, coordinates `[x0, y0, x1, y1, ...]`.
///
/// With overlap `delta_ij = R_i + R_j - |x_i - x_j|` (a contact when positive) and wall overlaps
/// `w = R_i - x_i`, `R_i - (Lx - x_i)`, `R_i - y_i`, `R_i - (Ly - y_i)`:
///
/// ```text
/// E = sum_{i<j, delta_ij > 0} (4/9) kappa delta_ij^(9/4)  +  sum_{walls, w > 0} (kappa/2) w^2
/// ```
///
/// Each unordered pair is counted once (the paper's eqn 4 counts it twice and has a sign slip;
/// its dynamics, eqn 6, are the gradient of the energy above). The force on disk i from j is
/// `kappa delta^(5/4) (x_i - x_j)/|x_i - x_j|` (repulsive, eqn 2 with its sign corrected), a wall
/// pushes with `kappa w` into the box (eqn 3).
///
/// Powers use `delta^(1/4) = sqrt(sqrt(delta))`: correctly rounded operations only, so results are
/// bit-identical on every machine, and about four times cheaper than `powf`.
///
/// ```
/// use hydra_batch::model::{HertzDisks, Landscape};
/// let disks = HertzDisks::new(vec![0.5, 0.5], 1.0, 1.0, 1.0).unwrap();
/// // Two disks of radius 0.5 at distance 0.1 (overlap 0.9), each 0.05 into a side wall; the top
/// // and bottom walls just touch (overlap 0) and add nothing.
/// let e = disks.energy(&[0.45, 0.5, 0.55, 0.5]);
/// let expected = 4.0 / 9.0 * 0.9_f64.powf(2.25) + 2.0 * 0.5 * 0.05_f64.powi(2);
/// assert!((e - expected).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct HertzDisks {
    radii: Vec<f64>,
    lx: f64,
    ly: f64,
    kappa: f64,
    max_radius: f64,
    /// (Read by the AVX2 kernel only.)
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    min_radius: f64,
}

/// Which code computes [`HertzDisks`]' energy and gradient.
///
/// The AVX2 kernel (x86_64, detected at run time) computes what the scalar code computes, bit for
/// bit: the same IEEE operations, 4 pairs at a time, summed in the same order. The scalar code is
/// its definition, and runs wherever the AVX2 kernel does not: without AVX2, and for inputs it
/// hands back (radii outside `[2^-30, 2^20]`, a coordinate infinite or beyond `2^20` in
/// magnitude, a cell list with crowded cells).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// The scalar code, on every CPU.
    Scalar,
    /// The AVX2 kernel where it runs, else the scalar code.
    Avx2,
}

impl Kernel {
    /// The kernel of [`Landscape::energy`] and [`Landscape::energy_gradient`]: `Avx2`, or `Scalar`
    /// when the environment variable `HYDRA_SCALAR_KERNEL` is set to anything but empty or `0`
    /// (read once, at the first call).
    pub fn preferred() -> Self {
        static SCALAR: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        let scalar = *SCALAR.get_or_init(|| {
            std::env::var_os("HYDRA_SCALAR_KERNEL").is_some_and(|v| !v.is_empty() && v != "0")
        });
        if scalar {
            Kernel::Scalar
        } else {
            Kernel::Avx2
        }
    }
}

/// What went wrong building a [`HertzDisks`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SystemError {
    #[error("a system needs at least one disk")]
    NoDisks,
    #[error("at most {MAX_DISKS} disks (every Hessian is a dense 2N x 2N matrix), got {0}")]
    TooMany(usize),
    #[error("radius {index} must be finite and positive, got {value}")]
    BadRadius { index: usize, value: f64 },
    #[error("box side {name} must be finite and positive, got {value}")]
    BadBox { name: &'static str, value: f64 },
    #[error("kappa must be finite and positive, got {0}")]
    BadKappa(f64),
    #[error("disk {index} of radius {radius} does not fit in a {lx} x {ly} box")]
    DoesNotFit {
        index: usize,
        radius: f64,
        lx: f64,
        ly: f64,
    },
}

impl HertzDisks {
    /// A system with the given radii, box sides and stiffness, validated.
    pub fn new(radii: Vec<f64>, lx: f64, ly: f64, kappa: f64) -> Result<Self, SystemError> {
        if radii.is_empty() {
            return Err(SystemError::NoDisks);
        }
        if radii.len() > MAX_DISKS {
            return Err(SystemError::TooMany(radii.len()));
        }
        for (index, &value) in radii.iter().enumerate() {
            if !(value.is_finite() && value > 0.0) {
                return Err(SystemError::BadRadius { index, value });
            }
        }
        for (name, value) in [("lx", lx), ("ly", ly)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SystemError::BadBox { name, value });
            }
        }
        if !(kappa.is_finite() && kappa > 0.0) {
            return Err(SystemError::BadKappa(kappa));
        }
        if let Some((index, &radius)) = radii
            .iter()
            .enumerate()
            .find(|(_, &r)| 2.0 * r > lx || 2.0 * r > ly)
        {
            return Err(SystemError::DoesNotFit {
                index,
                radius,
                lx,
                ly,
            });
        }
        let max_radius = radii.iter().cloned().fold(0.0, f64::max);
        let min_radius = radii.iter().cloned().fold(f64::INFINITY, f64::min);
        Ok(Self {
            radii,
            lx,
            ly,
            kappa,
            max_radius,
            min_radius,
        })
    }

    /// The paper's system: 8 large disks (radius 0.1313) then 11 small (0.0940) in the unit box,
    /// kappa = 1.
    pub fn paper() -> Self {
        Self::bidisperse(8, 11, PAPER_LARGE_RADIUS, PAPER_SMALL_RADIUS, 1.0)
    }

    /// `n_large` disks of radius `r_large` then `n_small` of radius `r_small` in a square box of
    /// side `side`, kappa = 1. Used to scale the paper's system up at the same size ratio.
    ///
    /// # Panics
    ///
    /// If [`HertzDisks::new`] refuses the system: more than [`MAX_DISKS`] disks, or a radius or
    /// side that is not finite and positive, or a disk wider than the box.
    pub fn bidisperse(n_large: usize, n_small: usize, r_large: f64, r_small: f64, side: f64) -> Self {
        let mut radii = vec![r_large; n_large];
        radii.extend(std::iter::repeat_n(r_small, n_small));
        Self::new(radii, side, side, 1.0).expect("valid bidisperse system")
    }

    /// The paper's size ratio and packing fraction (`sum pi R^2 / area` of the 19-disk system,
    /// about 0.74) for `n` disks, 8/19 of them large, in a square box scaled to keep that fraction.
    /// Panics for `n` of 0 or above [`MAX_DISKS`] (see [`HertzDisks::bidisperse`]).
    pub fn paper_like(n: usize) -> Self {
        let n_large = ((n as f64) * 8.0 / 19.0).round() as usize;
        let n_small = n - n_large;
        let area_paper = 8.0 * PAPER_LARGE_RADIUS.powi(2) + 11.0 * PAPER_SMALL_RADIUS.powi(2);
        let area = n_large as f64 * PAPER_LARGE_RADIUS.powi(2) + n_small as f64 * PAPER_SMALL_RADIUS.powi(2);
        let side = (area / area_paper).sqrt();
        Self::bidisperse(n_large, n_small, PAPER_LARGE_RADIUS, PAPER_SMALL_RADIUS, side)
    }

    /// [`HertzDisks::paper_like`]'s disks in the square box of packing fraction `phi`
    /// (`sum pi R^2 / side^2`): the scaling benchmark's systems, denser than the paper's, whose
    /// random minima jam from 64 disks on.
    pub fn paper_like_at(n: usize, phi: f64) -> Self {
        let n_large = ((n as f64) * 8.0 / 19.0).round() as usize;
        let area = std::f64::consts::PI
            * (n_large as f64 * PAPER_LARGE_RADIUS.powi(2)
                + (n - n_large) as f64 * PAPER_SMALL_RADIUS.powi(2));
        Self::bidisperse(
            n_large,
            n - n_large,
            PAPER_LARGE_RADIUS,
            PAPER_SMALL_RADIUS,
            (area / phi).sqrt(),
        )
    }

    pub fn n(&self) -> usize {
        self.radii.len()
    }
    pub fn radii(&self) -> &[f64] {
        &self.radii
    }
    pub fn box_size(&self) -> (f64, f64) {
        (self.lx, self.ly)
    }
    pub fn kappa(&self) -> f64 {
        self.kappa
    }

    /// The system made of the disks `keep` only (in that order), as used to take the Hessian of a
    /// packing with its rattlers deleted.
    pub fn subsystem(&self, keep: &[usize]) -> Self {
        let radii: Vec<f64> = keep.iter().map(|&i| self.radii[i]).collect();
        let max_radius = radii.iter().cloned().fold(0.0, f64::max);
        let min_radius = radii.iter().cloned().fold(f64::INFINITY, f64::min);
        Self {
            radii,
            max_radius,
            min_radius,
            ..self.clone()
        }
    }

    /// Calls `visit(i, j, dx, dy, r2, s)` for every overlapping pair `i < j` (with
    /// `dx = x_i - x_j`, `r2 = dx^2 + dy^2 < s^2`, `s = R_i + R_j`). The one pair search used by
    /// energy, gradient, Hessian and contacts.
    #[inline]
    fn for_each_overlap(&self, x: &[f64], visit: impl FnMut(usize, usize, f64, f64, f64, f64)) {
        self.for_each_pair_padded(0.0, x, &mut Vec::new(), visit);
    }

    /// The cell list's grid: cells of side at least `2 max R + pad`, `ncx` by `ncy` of them, at
    /// most `4 N + 1024` (tiny disks in a big box would otherwise ask for billions of cells, and
    /// memory for them). Coarser cells keep the search exact; the sums do not depend on the grid.
    fn cell_grid(&self, pad: f64) -> CellGrid {
        let cell = 2.0 * self.max_radius + pad;
        let most = 4 * self.radii.len() + 1024;
        // (`as usize` saturates.)
        let mut ncx = ((self.lx / cell).floor() as usize).clamp(1, most);
        let mut ncy = ((self.ly / cell).floor() as usize).clamp(1, most);
        while ncx * ncy > most {
            if ncx >= ncy {
                ncx = ncx.div_ceil(2);
            } else {
                ncy = ncy.div_ceil(2);
            }
        }
        CellGrid {
            ncx,
            ncy,
            wx: self.lx / ncx as f64,
            wy: self.ly / ncy as f64,
        }
    }

    /// The pair search of [`for_each_overlap`](Self::for_each_overlap) (`pad = 0`, which adds
    /// exactly nothing) and of a [`PairList`]'s rebuild (`pad` its skin): `visit(i, j, dx, dy,
    /// r2, s)` for the pairs closer than `s = (R_i + pad) + R_j`, in the all-pairs order `i < j`
    /// lexicographic whichever search finds them (all pairs below [`CELL_LIST_MIN_DISKS`], the
    /// cell list from there on, `keys` its scratch), so that the sums do not depend on the
    /// search.
    fn for_each_pair_padded(
        &self,
        pad: f64,
        x: &[f64],
        keys: &mut Vec<u64>,
        mut visit: impl FnMut(usize, usize, f64, f64, f64, f64),
    ) {
        if self.radii.len() < CELL_LIST_MIN_DISKS {
            return for_each_pair_within(&self.radii, pad, x, visit);
        }
        self.cell_pairs(pad, x, keys);
        for &k in keys.iter() {
            let (a, b) = key_pair(k);
            // (The same operations as the test that found the pair.)
            let (dx, dy) = (x[2 * a] - x[2 * b], x[2 * a + 1] - x[2 * b + 1]);
            let s = (self.radii[a] + pad) + self.radii[b];
            visit(a, b, dx, dy, dx * dx + dy * dy, s);
        }
    }

    /// The pairs `i < j` with `r2 < s^2`, `s = (R_i + pad) + R_j`, as keys `i 2^32 + j` in
    /// increasing order into `keys`. Cells of side at least `2 max R + pad`, so such pairs sit in
    /// the same or adjacent cells. Disks outside the box are clamped into the border cells, which
    /// keeps the search exact (clamping never separates two cells by more than one).
    fn cell_pairs(&self, pad: f64, x: &[f64], keys: &mut Vec<u64>) {
        let n = self.radii.len();
        let grid = self.cell_grid(pad);
        let CellGrid { ncx, ncy, .. } = grid;
        // `as usize` is exact: the index is a whole number in `[0, cells - 1]`.
        let cell_of = |i: usize| -> usize {
            let (cx, cy) = (grid.index(x[2 * i], 0), grid.index(x[2 * i + 1], 1));
            cy as usize * ncx + cx as usize
        };
        // Counting sort of disks by cell: `start[c]..start[c+1]` indexes `order`.
        let mut start = vec![0usize; ncx * ncy + 1];
        let cells: Vec<usize> = (0..n).map(cell_of).collect();
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..ncx * ncy {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0usize; n];
        for (i, &c) in cells.iter().enumerate() {
            order[fill[c]] = i;
            fill[c] += 1;
        }
        keys.clear();
        let mut pair = |i: usize, j: usize| {
            let (a, b) = if i < j { (i, j) } else { (j, i) };
            let dx = x[2 * a] - x[2 * b];
            let dy = x[2 * a + 1] - x[2 * b + 1];
            let s = (self.radii[a] + pad) + self.radii[b];
            if dx * dx + dy * dy < s * s {
                keys.push(((a as u64) << 32) | b as u64);
            }
        };
        for cy in 0..ncy {
            for cx in 0..ncx {
                let c = cy * ncx + cx;
                let here = &order[start[c]..start[c + 1]];
                for (k, &i) in here.iter().enumerate() {
                    for &j in &here[k + 1..] {
                        pair(i, j);
                    }
                }
                // Half stencil: east, north-west, north, north-east.
                let neighbours = [
                    (cx + 1 < ncx).then(|| c + 1),
                    (cy + 1 < ncy && cx > 0).then(|| c + ncx - 1),
                    (cy + 1 < ncy).then(|| c + ncx),
                    (cy + 1 < ncy && cx + 1 < ncx).then(|| c + ncx + 1),
                ];
                for d in neighbours.into_iter().flatten() {
                    for &i in here {
                        for &j in &order[start[d]..start[d + 1]] {
                            pair(i, j);
                        }
                    }
                }
            }
        }
        // (Each pair is found once.)
        keys.sort_unstable();
    }

    /// Calls `visit(i, axis, sign, w)` for every wall contact: `w > 0` is the overlap, `axis` 0
    /// for x and 1 for y, `sign` -1 for the left/bottom wall (its force pushes towards +) and +1
    /// for the right/top wall.
    #[inline]
    fn for_each_wall(&self, x: &[f64], mut visit: impl FnMut(usize, usize, f64, f64)) {
        for i in 0..self.radii.len() {
            self.for_each_wall_of(x, i, |axis, sign, w| visit(i, axis, sign, w));
        }
    }

    /// [`for_each_wall`](Self::for_each_wall) for disk `i` alone: `visit(axis, sign, w)`.
    #[inline]
    fn for_each_wall_of(&self, x: &[f64], i: usize, mut visit: impl FnMut(usize, f64, f64)) {
        let r = self.radii[i];
        for (axis, side) in [(0, self.lx), (1, self.ly)] {
            let q = x[2 * i + axis];
            let low = r - q;
            if low > 0.0 {
                visit(axis, -1.0, low);
            }
            let high = r - (side - q);
            if high > 0.0 {
                visit(axis, 1.0, high);
            }
        }
    }

    /// The force `kappa delta^(5/4)` of a pair that overlaps by `delta`.
    #[inline]
    fn pair_force(&self, delta: f64) -> f64 {
        self.kappa * delta * quarter(delta)
    }

    /// Every contact: overlapping pairs `(i, j)` with `i < j`, and wall contacts.
    pub fn contacts(&self, x: &[f64]) -> Contacts {
        let mut pairs = Vec::new();
        self.for_each_overlap(x, |i, j, _, _, _, _| pairs.push((i, j)));
        pairs.sort_unstable();
        let mut walls = Vec::new();
        self.for_each_wall(x, |i, axis, sign, _| {
            let wall = match (axis, sign < 0.0) {
                (0, true) => Wall::Left,
                (0, false) => Wall::Right,
                (_, true) => Wall::Bottom,
                (_, false) => Wall::Top,
            };
            walls.push((i, wall));
        });
        Contacts { pairs, walls }
    }

    /// Which disks press on another disk or a wall with a force above `min_force`: a pair's
    /// `kappa delta^(5/4)`, a wall's `kappa w`.
    pub fn bearing(&self, x: &[f64], min_force: f64) -> Vec<bool> {
        let mut out = vec![false; self.radii.len()];
        self.for_each_overlap(x, |i, j, _, _, r2, s| {
            if self.pair_force(s - r2.sqrt()) > min_force {
                out[i] = true;
                out[j] = true;
            }
        });
        self.for_each_wall(x, |i, _, _, w| {
            if self.kappa * w > min_force {
                out[i] = true;
            }
        });
        out
    }

    /// Whether disk `i` presses on another disk or a wall with a force above `min_force`: entry
    /// `i` of [`bearing`](Self::bearing), by a scan of `i`'s pairs alone (`O(N)`), for a caller
    /// that asks about a few disks.
    pub fn presses(&self, x: &[f64], i: usize, min_force: f64) -> bool {
        // (The operations of the pair search, with the lower index first.)
        let pair = |j: usize| {
            let (a, b) = (i.min(j), i.max(j));
            let (dx, dy) = (x[2 * a] - x[2 * b], x[2 * a + 1] - x[2 * b + 1]);
            let (r2, s) = (dx * dx + dy * dy, (self.radii[a] + 0.0) + self.radii[b]);
            r2 < s * s && self.pair_force(s - r2.sqrt()) > min_force
        };
        let mut wall = false;
        self.for_each_wall_of(x, i, |_, _, w| wall |= self.kappa * w > min_force);
        wall || (0..self.radii.len()).any(|j| j != i && pair(j))
    }

    /// Unit vector from j to i and the distance, with the coincident-centre convention.
    #[inline]
    fn direction(dx: f64, dy: f64, r2: f64) -> (f64, f64, f64) {
        let r = r2.sqrt();
        if r > COINCIDENT {
            (dx / r, dy / r, r)
        } else {
            (1.0, 0.0, 0.0)
        }
    }
}

/// `0` for a finite state and NaN otherwise: added to energies so that a non-finite coordinate
/// (which fails every overlap test and would silently drop its disk) poisons the result.
#[inline]
fn poison(x: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let chunks = x.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..4 {
            acc[l] += c[l] * 0.0;
        }
    }
    rest.iter()
        .fold(acc[0] + acc[1] + acc[2] + acc[3], |a, v| a + v * 0.0)
}

/// `delta^(1/4)` by two square roots (correctly rounded, cheap).
#[inline]
fn quarter(delta: f64) -> f64 {
    delta.sqrt().sqrt()
}

impl HertzDisks {
    /// [`Landscape::energy`] by `kernel`, and the kernel that ran (`Scalar` when `Avx2` is missing
    /// or hands the input back).
    pub fn energy_with(&self, kernel: Kernel, x: &[f64]) -> (f64, Kernel) {
        if kernel == Kernel::Avx2 {
            #[cfg(target_arch = "x86_64")]
            if let Some(e) = simd::evaluate::<false>(self, x, &mut []) {
                return (e, Kernel::Avx2);
            }
        }
        (self.energy_scalar(x), Kernel::Scalar)
    }

    /// [`Landscape::energy_gradient`] by `kernel`, and the kernel that ran (see
    /// [`Self::energy_with`]).
    pub fn energy_gradient_with(&self, kernel: Kernel, x: &[f64], grad: &mut [f64]) -> (f64, Kernel) {
        if kernel == Kernel::Avx2 {
            #[cfg(target_arch = "x86_64")]
            if let Some(e) = simd::evaluate::<true>(self, x, grad) {
                return (e, Kernel::Avx2);
            }
        }
        (self.energy_gradient_scalar(x, grad), Kernel::Scalar)
    }

    /// The energy by the scalar pair search ([`Self::for_each_overlap`]): the definition that the
    /// AVX2 kernel reproduces.
    fn energy_scalar(&self, x: &[f64]) -> f64 {
        let mut pair = 0.0;
        self.for_each_overlap(x, |_, _, _, _, r2, s| {
            let delta = s - r2.sqrt();
            pair += delta * delta * quarter(delta);
        });
        let mut wall = 0.0;
        self.for_each_wall(x, |_, _, _, w| wall += w * w);
        self.kappa * (4.0 / 9.0 * pair + 0.5 * wall) + poison(x)
    }

    /// Energy and gradient by the scalar pair search (see [`Self::energy_scalar`]).
    fn energy_gradient_scalar(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        grad.iter_mut().for_each(|g| *g = 0.0);
        let k = self.kappa;
        let mut pair = 0.0;
        self.for_each_overlap(x, |i, j, dx, dy, r2, s| {
            let r = r2.sqrt();
            let delta = s - r;
            let q = quarter(delta);
            pair += delta * delta * q;
            // The repulsion kappa delta^(5/4) along (dx, dy) / r; coincident centres push along +x.
            let f = k * delta * q;
            let (fx, fy) = if r > COINCIDENT {
                let c = f / r;
                (c * dx, c * dy)
            } else {
                (f, 0.0)
            };
            grad[2 * i] -= fx;
            grad[2 * i + 1] -= fy;
            grad[2 * j] += fx;
            grad[2 * j + 1] += fy;
        });
        let mut wall = 0.0;
        self.for_each_wall(x, |i, axis, sign, w| {
            wall += w * w;
            grad[2 * i + axis] += sign * k * w;
        });
        k * (4.0 / 9.0 * pair + 0.5 * wall) + poison(x)
    }
}

impl Landscape for HertzDisks {
    fn dim(&self) -> usize {
        2 * self.radii.len()
    }

    fn particles(&self) -> usize {
        self.radii.len()
    }

    fn energy(&self, x: &[f64]) -> f64 {
        #[cfg(feature = "count-evals")]
        super::tally::force();
        self.energy_with(Kernel::preferred(), x).0
    }

    fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        #[cfg(feature = "count-evals")]
        super::tally::force();
        self.energy_gradient_with(Kernel::preferred(), x, grad).0
    }

    /// With the AVX2 kernel ([`Kernel::preferred`]), the pair search (all pairs, or the cell
    /// list) is replaced by the list's candidates; otherwise [`Landscape::energy_gradient`].
    fn energy_gradient_listed(&self, x: &[f64], grad: &mut [f64], list: &mut PairList) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if Kernel::preferred() == Kernel::Avx2 {
            if let Some(e) = simd::evaluate_listed(self, x, grad, list) {
                // (The fallback below is counted by `energy_gradient`.)
                #[cfg(feature = "count-evals")]
                super::tally::force();
                return e;
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = list;
        self.energy_gradient(x, grad)
    }

    /// Pair blocks `+-(k_n u u^T - (f/r)(I - u u^T))` with `k_n = (5/4) kappa delta^(1/4)` and
    /// `f = kappa delta^(5/4)`; each wall contact adds `kappa` on its diagonal entry.
    fn hessian(&self, x: &[f64]) -> DMatrix<f64> {
        #[cfg(feature = "count-evals")]
        super::tally::hessian();
        let d = self.dim();
        let mut h = DMatrix::zeros(d, d);
        let k = self.kappa;
        self.for_each_overlap(x, |i, j, dx, dy, r2, s| {
            let (ux, uy, r) = Self::direction(dx, dy, r2);
            let delta = s - r;
            let q = quarter(delta);
            let kn = 1.25 * k * q;
            let t = if r > COINCIDENT { k * delta * q / r } else { 0.0 };
            let b = [
                [kn * ux * ux - t * (1.0 - ux * ux), (kn + t) * ux * uy],
                [(kn + t) * ux * uy, kn * uy * uy - t * (1.0 - uy * uy)],
            ];
            for a in 0..2 {
                for c in 0..2 {
                    h[(2 * i + a, 2 * i + c)] += b[a][c];
                    h[(2 * j + a, 2 * j + c)] += b[a][c];
                    h[(2 * i + a, 2 * j + c)] -= b[a][c];
                    h[(2 * j + a, 2 * i + c)] -= b[a][c];
                }
            }
        });
        self.for_each_wall(x, |i, axis, _, _| h[(2 * i + axis, 2 * i + axis)] += k);
        h
    }

    fn check_state(&self, x: &[f64]) -> Result<(), StateError> {
        if x.len() != self.dim() {
            return Err(StateError::WrongLength {
                expected: self.dim(),
                got: x.len(),
            });
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(StateError::NotFinite {
                index,
                value: x[index],
            });
        }
        for disk in 0..self.n() {
            let (px, py) = (x[2 * disk], x[2 * disk + 1]);
            if !(0.0..=self.lx).contains(&px) || !(0.0..=self.ly).contains(&py) {
                return Err(StateError::OutsideBox {
                    disk,
                    x: px,
                    y: py,
                    lx: self.lx,
                    ly: self.ly,
                });
            }
        }
        Ok(())
    }
}
