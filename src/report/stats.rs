//! The statistics behind the report's figures (model.md section 7) as pure functions of plain
//! numbers and ids: no store, no drawing, no IO. Each is unit-tested on small hand-built inputs.
//!
//! Conventions: energies and barriers are compared in log10 (the paper plots nothing else);
//! callers drop non-positive values before taking logs ([`log10_positive`]) and say how many
//! they dropped. Minima are named by their store ids; links between them are undirected here
//! (a transition can be crossed both ways), self-loops and repeated links are allowed.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// `log10(v)` for a finite positive `v`, `None` otherwise (a floppy minimum's energy is zero).
pub fn log10_positive(v: f64) -> Option<f64> {
    (v > 0.0 && v.is_finite()).then(|| v.log10())
}

/// Energies below this are numerically zero for the histograms of log10 E (Fig 2, 5a): a
/// floppy minimum's energy is round-off (1e-22 to 1e-30 after a Newton polish, exactly 0 when no
/// disk touches another or a wall), and plotting its logarithm would stretch the axis over tens
/// of meaningless decades.
pub const NUMERICAL_ZERO: f64 = 1e-20;

/// log10 energies ready for a histogram, with the numerically zero ones gathered in one bin.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LogEnergies {
    /// log10 E of each energy at or above the floor, and [`LogEnergies::floor_bin`]'s centre
    /// for each one below it.
    pub values: Vec<f64>,
    /// Energies below the floor (zero included), counted in the floor bin.
    pub below_floor: usize,
    /// Of those, how many are exactly zero (or negative).
    pub zero: usize,
    /// Non-finite energies, left out of `values`.
    pub non_finite: usize,
    /// log10 of the floor.
    pub floor: f64,
    pub width: f64,
}

impl LogEnergies {
    /// The bin the energies below the floor are drawn in: `[log10 floor - width, log10 floor)`,
    /// the bin just left of the floor on a grid of `width` aligned with [`aligned_edges`] when
    /// `log10 floor` is a multiple of `width`.
    pub fn floor_bin(&self) -> (f64, f64) {
        (self.floor - self.width, self.floor)
    }
}

/// Split `energies` for a log10 histogram with bins of `width`: log10 E for E >= `floor`, and
/// the centre of the bin just below log10 `floor` for every smaller energy, zero included.
pub fn log_energies_with_floor(energies: &[f64], floor: f64, width: f64) -> LogEnergies {
    let log_floor = floor.log10();
    let mut out = LogEnergies {
        values: Vec::with_capacity(energies.len()),
        below_floor: 0,
        zero: 0,
        non_finite: 0,
        floor: log_floor,
        width,
    };
    for &e in energies {
        if !e.is_finite() {
            out.non_finite += 1;
        } else if e >= floor {
            out.values.push(e.log10());
        } else {
            out.below_floor += 1;
            if e <= 0.0 {
                out.zero += 1;
            }
            out.values.push(log_floor - 0.5 * width);
        }
    }
    out
}

/// Counts of values in given bins: bin `k` is `[edges[k], edges[k + 1])`, the last bin also
/// holds its right edge. Values outside the bins are counted in `below` / `above`, non-finite
/// ones in `non_finite`: nothing is silently lost.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Histogram {
    pub edges: Vec<f64>,
    pub counts: Vec<u64>,
    pub below: u64,
    pub above: u64,
    pub non_finite: u64,
}

impl Histogram {
    /// Values inside the bins.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Each bin's share of the values inside the bins (all zero when there are none).
    pub fn frequencies(&self) -> Vec<f64> {
        let total = self.total();
        self.counts
            .iter()
            .map(|&c| if total == 0 { 0.0 } else { c as f64 / total as f64 })
            .collect()
    }

    /// Bin centres.
    pub fn centres(&self) -> Vec<f64> {
        self.edges.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
    }
}

/// Histogram of `values` over the bins given by increasing `edges` (at least two).
pub fn histogram(values: &[f64], edges: &[f64]) -> Histogram {
    let bins = edges.len().saturating_sub(1);
    let mut h = Histogram {
        edges: edges.to_vec(),
        counts: vec![0; bins],
        below: 0,
        above: 0,
        non_finite: 0,
    };
    for &v in values {
        if !v.is_finite() {
            h.non_finite += 1;
        } else if bins == 0 || v < edges[0] {
            h.below += 1;
        } else if v > edges[bins] {
            h.above += 1;
        } else {
            // The first edge above v, minus one; v equal to the last edge goes in the last bin.
            let k = edges.partition_point(|&e| e <= v).saturating_sub(1).min(bins - 1);
            h.counts[k] += 1;
        }
    }
    h
}

/// Bin edges of width `width` on multiples of `width` that cover every finite value (one bin
/// around 0 when there is none).
pub fn aligned_edges(values: &[f64], width: f64) -> Vec<f64> {
    let finite = values.iter().copied().filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if width.is_nan() || width <= 0.0 || lo > hi {
        return vec![0.0, width.abs().max(1.0)];
    }
    let first = (lo / width).floor() as i64;
    let mut last = (hi / width).ceil() as i64;
    if last <= first {
        last = first + 1;
    }
    (first..=last).map(|k| k as f64 * width).collect()
}

/// Mean, sample standard deviation (n - 1 in the denominator, 0 for one value) and the Monte
/// Carlo error std/sqrt(n) of the paper's Fig 6b.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MeanError {
    pub n: usize,
    pub mean: f64,
    pub std: f64,
    pub sem: f64,
}

/// [`MeanError`] of the finite values; `None` when there is none.
pub fn mean_error(values: &[f64]) -> Option<MeanError> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return None;
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let std = if n > 1 {
        (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    Some(MeanError {
        n,
        mean,
        std,
        sem: std / (n as f64).sqrt(),
    })
}

/// [`MeanError`] of the samples of each key (e.g. the log10 barriers out of each minimum).
pub fn group_means(samples: &[(i64, f64)]) -> BTreeMap<i64, MeanError> {
    let mut groups: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
    for &(k, v) in samples {
        groups.entry(k).or_default().push(v);
    }
    groups
        .into_iter()
        .filter_map(|(k, v)| mean_error(&v).map(|m| (k, m)))
        .collect()
}

/// Unique saddles per minimum (Fig 6a): the number of distinct saddles among the
/// `(minimum, saddle)` pairs its strings reached (repeats counted once).
pub fn unique_saddles_per_minimum(pairs: &[(i64, i64)]) -> BTreeMap<i64, usize> {
    let mut sets: BTreeMap<i64, BTreeSet<i64>> = BTreeMap::new();
    for &(m, s) in pairs {
        sets.entry(m).or_default().insert(s);
    }
    sets.into_iter().map(|(m, s)| (m, s.len())).collect()
}

/// Signed distance of `(x, y)` from the line y = x: `(y - x) / sqrt 2`, negative below the line
/// (Fig 7b, d, f). With x the outgoing and y the incoming barrier, negative means the
/// transition leads uphill (the outgoing barrier is the higher one).
pub fn signed_distance_from_diagonal(x: f64, y: f64) -> f64 {
    (y - x) / std::f64::consts::SQRT_2
}

/// The pairs whose two ends both satisfy `keep` (the paper's "only those touching explored
/// minima", Fig 7e-f: every edge starts at an explored minimum, so this removes the edges
/// out to the periphery of minima found but never explored).
pub fn both_ends<T: Copy>(pairs: &[(i64, i64, T)], keep: &BTreeSet<i64>) -> Vec<(i64, i64, T)> {
    pairs
        .iter()
        .copied()
        .filter(|(a, b, _)| keep.contains(a) && keep.contains(b))
        .collect()
}

/// Edges that reach a minimum already known when they were found (Fig 5b): every edge into a
/// minimum except the one that discovered it, the lowest-id edge into it. Minima in `seeded`
/// (the start) were known before any edge, so every edge into them counts. `edges` are
/// `(edge id, to_minimum)`; returns edge ids in increasing order.
pub fn rediscoveries(edges: &[(i64, i64)], seeded: &BTreeSet<i64>) -> Vec<i64> {
    let mut first: BTreeMap<i64, i64> = BTreeMap::new();
    for &(id, to) in edges {
        if !seeded.contains(&to) {
            let e = first.entry(to).or_insert(id);
            *e = (*e).min(id);
        }
    }
    let mut out: Vec<i64> = edges
        .iter()
        .filter(|(id, to)| first.get(to) != Some(id))
        .map(|&(id, _)| id)
        .collect();
    out.sort_unstable();
    out
}

/// The correlation of log10 E between minima at one shortest-path distance.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HopCorrelation {
    /// Shortest path length in edges (1 = neighbours).
    pub hops: u32,
    /// Unordered pairs of minima at this distance, both with a value.
    pub pairs: u64,
    /// Pearson correlation over the pairs, symmetrised (each pair counted as (a, b) and (b, a),
    /// so both coordinates have the same mean and variance); `None` when undefined (no pair, or
    /// no variance).
    pub correlation: Option<f64>,
}

/// Fig 9: for every shortest-path distance d >= 1 in the undirected multigraph of `links`
/// (breadth-first search from every node), the correlation of the values of all node pairs at
/// distance d. Nodes are `(id, value)`; a node without a value (E = 0) still carries paths but
/// forms no pair. Links naming unknown ids and self-loops do not change distances.
pub fn hop_correlation(nodes: &[(i64, Option<f64>)], links: &[(i64, i64)]) -> Vec<HopCorrelation> {
    let index: BTreeMap<i64, usize> = nodes.iter().enumerate().map(|(k, &(id, _))| (id, k)).collect();
    let n = nodes.len();
    let mut adjacent: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(a, b) in links {
        if let (Some(&i), Some(&j)) = (index.get(&a), index.get(&b)) {
            if i != j {
                adjacent[i].push(j);
                adjacent[j].push(i);
            }
        }
    }
    for list in &mut adjacent {
        list.sort_unstable();
        list.dedup();
    }
    // Per distance: ordered pairs, sum of a, sum of a^2, sum of a*b.
    let mut acc: Vec<(u64, f64, f64, f64)> = Vec::new();
    let mut dist = vec![u32::MAX; n];
    let mut queue = VecDeque::new();
    for s in 0..n {
        let Some(a) = nodes[s].1 else { continue };
        dist.iter_mut().for_each(|d| *d = u32::MAX);
        dist[s] = 0;
        queue.clear();
        queue.push_back(s);
        while let Some(u) = queue.pop_front() {
            for &v in &adjacent[u] {
                if dist[v] == u32::MAX {
                    dist[v] = dist[u] + 1;
                    queue.push_back(v);
                    if let Some(b) = nodes[v].1 {
                        let d = dist[v] as usize;
                        if acc.len() < d {
                            acc.resize(d, (0, 0.0, 0.0, 0.0));
                        }
                        let e = &mut acc[d - 1];
                        e.0 += 1;
                        e.1 += a;
                        e.2 += a * a;
                        e.3 += a * b;
                    }
                }
            }
        }
    }
    acc.into_iter()
        .enumerate()
        .map(|(k, (count, sum, sum2, cross))| {
            let correlation = (count > 0)
                .then(|| {
                    let c = count as f64;
                    let mean = sum / c;
                    let var = sum2 / c - mean * mean;
                    let cov = cross / c - mean * mean;
                    // Relative tolerance: a constant value has var at rounding level.
                    (var > 1e-12 * (sum2 / c).abs().max(f64::MIN_POSITIVE))
                        .then(|| (cov / var).clamp(-1.0, 1.0))
                })
                .flatten();
            HopCorrelation {
                hops: k as u32 + 1,
                pairs: count / 2,
                correlation,
            }
        })
        .collect()
}

/// One panel of Fig 10: the outgoing barriers of the minima whose log10 E falls in one bin.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EnergyGroup {
    /// Bin centre in log10 E; the bin is `[centre - width/2, centre + width/2)`.
    pub centre: f64,
    pub width: f64,
    /// Distinct starting minima in the bin.
    pub minima: usize,
    pub histogram: Histogram,
}

/// Fig 10: group `(minimum, log10 E of the minimum, log10 barrier)` samples by the minimum's
/// log10 E in bins of `width` centred on multiples of `width`, and histogram each group's
/// barriers over `barrier_edges`. Groups in increasing energy; empty groups are left out.
pub fn barrier_histograms_by_energy(
    samples: &[(i64, f64, f64)],
    width: f64,
    barrier_edges: &[f64],
) -> Vec<EnergyGroup> {
    let mut groups: BTreeMap<i64, (BTreeSet<i64>, Vec<f64>)> = BTreeMap::new();
    for &(m, e, b) in samples {
        if !e.is_finite() || width.is_nan() || width <= 0.0 {
            continue;
        }
        let k = (e / width + 0.5).floor() as i64;
        let g = groups.entry(k).or_default();
        g.0.insert(m);
        g.1.push(b);
    }
    groups
        .into_iter()
        .map(|(k, (minima, barriers))| EnergyGroup {
            centre: k as f64 * width,
            width,
            minima: minima.len(),
            histogram: histogram(&barriers, barrier_edges),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn energies_below_the_floor_share_the_bin_left_of_it() {
        let e = [1e-5, 1e-20, 3e-21, 0.0, 1e-30, f64::NAN, 2e-8];
        let l = log_energies_with_floor(&e, 1e-20, 0.25);
        assert_eq!((l.below_floor, l.zero, l.non_finite), (3, 1, 1));
        assert_eq!(l.floor, -20.0);
        assert_eq!(l.floor_bin(), (-20.25, -20.0));
        assert_eq!(l.values.len(), 6);
        assert!(close(l.values[0], -5.0) && close(l.values[1], -20.0));
        assert_eq!(&l.values[2..5], &[-20.125; 3]);
        // On the aligned grid they land in the floor bin, the floor itself in the next one.
        let edges = aligned_edges(&l.values, 0.25);
        assert_eq!(edges[0], -20.25);
        let h = histogram(&l.values, &edges);
        assert_eq!((h.counts[0], h.counts[1]), (3, 1));
        assert_eq!(h.total(), 6);
    }

    #[test]
    fn histogram_bins_are_half_open_and_the_last_is_closed() {
        let h = histogram(&[0.0, 0.5, 1.0, 1.5, 2.0, -0.1, 2.1, f64::NAN], &[0.0, 1.0, 2.0]);
        assert_eq!(h.counts, vec![2, 3]);
        assert_eq!((h.below, h.above, h.non_finite), (1, 1, 1));
        assert_eq!(h.total(), 5);
        assert_eq!(h.frequencies(), vec![0.4, 0.6]);
        assert_eq!(h.centres(), vec![0.5, 1.5]);
    }

    #[test]
    fn histogram_without_bins_counts_everything_outside() {
        let h = histogram(&[1.0, 2.0], &[0.0]);
        assert!(h.counts.is_empty());
        assert_eq!(h.below, 2);
        assert_eq!(h.frequencies(), Vec::<f64>::new());
    }

    #[test]
    fn aligned_edges_cover_the_values_on_multiples_of_the_width() {
        assert_eq!(aligned_edges(&[-5.3, -4.1], 0.5), vec![-5.5, -5.0, -4.5, -4.0]);
        assert_eq!(aligned_edges(&[2.0, 2.0], 1.0), vec![2.0, 3.0]);
        assert_eq!(aligned_edges(&[], 1.0), vec![0.0, 1.0]);
        assert_eq!(aligned_edges(&[f64::NAN], 0.25), vec![0.0, 1.0]);
        let e = aligned_edges(&[-7.0, -3.2, f64::INFINITY], 1.0);
        assert_eq!(e, vec![-7.0, -6.0, -5.0, -4.0, -3.0]);
        let h = histogram(&[-7.0, -3.2], &e);
        assert_eq!(h.total(), 2);
    }

    #[test]
    fn mean_error_is_std_over_sqrt_n_with_the_sample_std() {
        let m = mean_error(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(m.n, 4);
        assert!(close(m.mean, 2.5));
        // Sample variance: (2.25 + 0.25 + 0.25 + 2.25) / 3 = 5/3.
        assert!(close(m.std, (5.0f64 / 3.0).sqrt()));
        assert!(close(m.sem, (5.0f64 / 3.0).sqrt() / 2.0));
        let one = mean_error(&[7.0, f64::NAN]).unwrap();
        assert_eq!((one.n, one.mean, one.std, one.sem), (1, 7.0, 0.0, 0.0));
        assert!(mean_error(&[]).is_none());
    }

    #[test]
    fn group_means_per_key() {
        let g = group_means(&[(1, 2.0), (2, 5.0), (1, 4.0)]);
        assert_eq!(g.len(), 2);
        assert!(close(g[&1].mean, 3.0));
        assert_eq!(g[&1].n, 2);
        assert!(close(g[&2].mean, 5.0));
    }

    #[test]
    fn unique_saddles_count_repeats_once() {
        let u = unique_saddles_per_minimum(&[(1, 10), (1, 11), (1, 10), (2, 10), (3, 12)]);
        assert_eq!(u.into_iter().collect::<Vec<_>>(), vec![(1, 2), (2, 1), (3, 1)]);
    }

    #[test]
    fn signed_distance_is_negative_below_the_diagonal() {
        assert!(close(signed_distance_from_diagonal(1.0, 1.0), 0.0));
        assert!(close(signed_distance_from_diagonal(2.0, 1.0), -1.0 / 2f64.sqrt()));
        assert!(close(
            signed_distance_from_diagonal(-3.0, -1.0),
            2.0 / 2f64.sqrt()
        ));
    }

    #[test]
    fn both_ends_keeps_links_between_kept_nodes() {
        let keep: BTreeSet<i64> = [1, 2].into();
        let pairs = [(1, 2, 'a'), (1, 3, 'b'), (2, 2, 'c'), (3, 1, 'd')];
        assert_eq!(both_ends(&pairs, &keep), vec![(1, 2, 'a'), (2, 2, 'c')]);
    }

    #[test]
    fn rediscoveries_skip_the_discovering_edge() {
        // Edges (id, to): 1 -> 1 (self-loop on the start), 2 finds minimum 2, 3 finds 3,
        // 4 re-finds 2, 5 re-finds the start, 6 re-finds 3.
        let edges = [(1, 1), (2, 2), (3, 3), (4, 2), (5, 1), (6, 3)];
        let seeded: BTreeSet<i64> = [1].into();
        assert_eq!(rediscoveries(&edges, &seeded), vec![1, 4, 5, 6]);
        // Order of the input does not matter.
        let shuffled = [(6, 3), (4, 2), (3, 3), (2, 2), (1, 1), (5, 1)];
        assert_eq!(rediscoveries(&shuffled, &seeded), vec![1, 4, 5, 6]);
    }

    #[test]
    fn hop_correlation_on_a_path_graph() {
        // 1 - 2 - 3 - 4 with values 0, 1, 2, 3.
        let nodes = [(1, Some(0.0)), (2, Some(1.0)), (3, Some(2.0)), (4, Some(3.0))];
        let links = [(1, 2), (2, 3), (3, 4)];
        let c = hop_correlation(&nodes, &links);
        assert_eq!(
            c.iter().map(|h| (h.hops, h.pairs)).collect::<Vec<_>>(),
            vec![(1, 3), (2, 2), (3, 1)]
        );
        // d = 1: ordered pairs (0,1),(1,0),(1,2),(2,1),(2,3),(3,2): mean 1.5,
        // var = 19/6 - 2.25 = 11/12, cov = 16/6 - 2.25 = 5/12, corr = 5/11.
        assert!(close(c[0].correlation.unwrap(), 5.0 / 11.0));
        // d = 2: ordered pairs (0,2),(2,0),(1,3),(3,1): mean 1.5, var = 14/4 - 2.25 = 1.25,
        // cov = 6/4 - 2.25 = -0.75, corr = -0.6.
        assert!(close(c[1].correlation.unwrap(), -0.6));
        // d = 3: one pair (0, 3), perfectly anti-correlated when symmetrised.
        assert!(close(c[2].correlation.unwrap(), -1.0));
    }

    #[test]
    fn hop_correlation_uses_shortest_paths_in_the_multigraph() {
        // A triangle with a doubled edge and a self-loop: every pair is at distance 1.
        let nodes = [(10, Some(1.0)), (20, Some(2.0)), (30, Some(4.0))];
        let links = [(10, 20), (20, 10), (20, 30), (30, 10), (30, 30), (99, 10)];
        let c = hop_correlation(&nodes, &links);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].pairs, 3);
    }

    #[test]
    fn hop_correlation_paths_pass_through_nodes_without_a_value() {
        // 1 - 2 - 3 where 2 has no value (E = 0): 1 and 3 are a pair at distance 2.
        let nodes = [(1, Some(5.0)), (2, None), (3, Some(5.0))];
        let c = hop_correlation(&nodes, &[(1, 2), (2, 3)]);
        assert_eq!(c.len(), 2);
        assert_eq!((c[0].pairs, c[0].correlation), (0, None));
        // Equal values: no variance, correlation undefined.
        assert_eq!((c[1].hops, c[1].pairs, c[1].correlation), (2, 1, None));
        // Disconnected nodes form no pair.
        let c = hop_correlation(&[(1, Some(1.0)), (2, Some(2.0))], &[]);
        assert!(c.is_empty());
    }

    #[test]
    fn barrier_groups_by_the_energy_of_the_start() {
        let edges = [-7.0, -6.0, -5.0, -4.0];
        // Minimum 1 at log10 E = -5.2 (group -5), minimum 2 at -6.4 (group -6), 3 at -4.6 (-5).
        let samples = [(1, -5.2, -5.5), (1, -5.2, -4.5), (2, -6.4, -6.5), (3, -4.6, -5.1)];
        let g = barrier_histograms_by_energy(&samples, 1.0, &edges);
        assert_eq!(g.len(), 2);
        assert_eq!((g[0].centre, g[0].minima), (-6.0, 1));
        assert_eq!(g[0].histogram.counts, vec![1, 0, 0]);
        assert_eq!((g[1].centre, g[1].minima), (-5.0, 2));
        assert_eq!(g[1].histogram.counts, vec![0, 2, 1]);
        assert!(close(g[1].histogram.frequencies().iter().sum::<f64>(), 1.0));
    }

    #[test]
    fn log10_of_non_positive_is_none() {
        assert_eq!(log10_positive(100.0), Some(2.0));
        assert_eq!(log10_positive(0.0), None);
        assert_eq!(log10_positive(-1.0), None);
        assert_eq!(log10_positive(f64::NAN), None);
    }
}
