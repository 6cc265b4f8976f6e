//! Reports and exports: read-only over one or more stores.
//!
//! A report is a directory: `index.html` (every figure of the paper the stores have data for,
//! with captions, a summary of each store, and a note naming the run that would produce each
//! figure they lack), `summary.json` (the same numbers) and `figures/` (each figure as SVG and
//! PNG, drawn with an embedded font so no system font is needed). An export writes one store's
//! network in a format other programs read: GraphML, GEXF, PATHSAMPLE's files, CSV.
//!
//! Stores are opened with [`Store::open_read_only`]; nothing here writes to a store, and a report
//! or export never replaces a file it did not write itself (a previous report or export).
//! All SQL lives in [`crate::store`] (its "report queries" block).
//!
//! - [`stats`]: the statistics behind the figures, as pure functions.
//! - [`layout`]: the ring layout of the network pictures and the colour scale.
//! - [`figures`]: the figures (plotters), and which ones the stores cannot give.
//! - [`html`]: the page, `index.html`.
//! - [`export`]: GraphML, GEXF, PATHSAMPLE, CSV.

pub mod export;
pub mod figures;
pub mod html;
pub mod layout;
pub mod stats;

use crate::job::{Job, Sampling};
use crate::model::HertzDisks;
use crate::store::{Counts, EdgeRow, MinimumRow, RunRow, SaddleRow, Store, StoreError};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// What can go wrong with a report or an export.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("no store given (use --db FILE, once per store)")]
    NoStores,
    #[error("{0} and {1} are the same store; give each store once")]
    SameStore(PathBuf, PathBuf),
    #[error("{0}: not empty and not a previous report (it has no hydra-batch summary.json); choose another --out or empty it")]
    OutNotEmpty(PathBuf),
    #[error("{0}: exists and is not a directory")]
    OutNotDirectory(PathBuf),
    #[error("{0}: exists and is not a previous {1} export of hydra-batch; refusing to overwrite it")]
    OutExists(PathBuf, &'static str),
    #[error("{out}: would write over or next to the store {store}; choose an --out away from the store")]
    OutIsStore { out: PathBuf, store: PathBuf },
    #[error("{path}: the stored job's system is invalid: {message}")]
    System { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Data { path: PathBuf, message: String },
    #[error("the embedded font does not load")]
    Font,
    #[error("figure {figure}: drawing failed: {message}")]
    Draw { figure: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl ReportError {
    /// Whether the error is the user's input (a missing or foreign store, an --out that may not
    /// be written), as opposed to a failure while working.
    pub fn is_usage(&self) -> bool {
        match self {
            ReportError::Store(e) => matches!(
                e,
                StoreError::Missing(_)
                    | StoreError::NotOurs(..)
                    | StoreError::Newer { .. }
                    | StoreError::Job { .. }
            ),
            ReportError::NoStores
            | ReportError::SameStore(..)
            | ReportError::OutNotEmpty(_)
            | ReportError::OutNotDirectory(_)
            | ReportError::OutExists(..)
            | ReportError::OutIsStore { .. } => true,
            _ => false,
        }
    }
}

pub type Result<T> = std::result::Result<T, ReportError>;

pub(crate) fn io(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// How string attempts of one outcome went (the store's sums).
pub use crate::store::OutcomeRow as OutcomeCount;

/// Everything a report reads from one store, loaded once (edge paths are read on demand).
pub struct Network {
    pub path: PathBuf,
    pub job: Job,
    pub disks: HertzDisks,
    pub counts: Counts,
    pub runs: Vec<RunRow>,
    /// Wall-clock seconds of the runs and resumes.
    pub run_seconds: f64,
    pub outcomes: Vec<OutcomeCount>,
    pub minima: Vec<MinimumRow>,
    /// Queue state of each queued minimum (queued, claimed, explored).
    pub states: BTreeMap<i64, String>,
    pub saddles: Vec<SaddleRow>,
    /// Edges with their path energies; `path` is empty (see [`Network::edge_path`]).
    pub edges: Vec<EdgeRow>,
    /// Distinct (minimum, saddle) pairs the strings of each explored minimum reached.
    pub string_saddles: Vec<(i64, i64)>,
    minimum_index: BTreeMap<i64, usize>,
    saddle_index: BTreeMap<i64, usize>,
    store: Store,
}

impl Network {
    /// Open a store read-only and load its network.
    pub fn open(path: &Path) -> Result<Network> {
        let store = Store::open_read_only(path)?;
        let job = store.job()?;
        let disks = job.disks().map_err(|message| ReportError::System {
            path: path.to_path_buf(),
            message,
        })?;
        let minima = store.report_minima()?;
        let saddles = store.report_saddles()?;
        let minimum_index = minima.iter().enumerate().map(|(k, m)| (m.id, k)).collect();
        let saddle_index = saddles.iter().enumerate().map(|(k, s)| (s.id, k)).collect();
        let net = Network {
            path: path.to_path_buf(),
            counts: store.counts()?,
            runs: store.runs()?,
            run_seconds: store.report_run_seconds()?,
            outcomes: store.report_outcomes()?,
            states: store.report_queue_states()?.into_iter().collect(),
            edges: store.report_edges()?,
            string_saddles: store.report_string_saddles()?,
            job,
            disks,
            minima,
            saddles,
            minimum_index,
            saddle_index,
            store,
        };
        net.check()?;
        Ok(net)
    }

    /// Every id an edge or a string names exists, and coordinates fit the system.
    fn check(&self) -> Result<()> {
        let bad = |message: String| ReportError::Data {
            path: self.path.clone(),
            message,
        };
        let dim = 2 * self.disks.n();
        for m in &self.minima {
            if m.coords.len() != dim {
                return Err(bad(format!(
                    "minimum {} has {} coordinates, expected {dim}",
                    m.id,
                    m.coords.len()
                )));
            }
        }
        for e in &self.edges {
            for id in [e.from_minimum, e.to_minimum] {
                if self.minimum(id).is_none() {
                    return Err(bad(format!(
                        "edge {} names minimum {id}, which does not exist",
                        e.id
                    )));
                }
            }
            if self.saddle(e.saddle).is_none() {
                return Err(bad(format!(
                    "edge {} names saddle {}, which does not exist",
                    e.id, e.saddle
                )));
            }
        }
        for &(m, s) in &self.string_saddles {
            if self.minimum(m).is_none() || self.saddle(s).is_none() {
                return Err(bad(format!(
                    "a string of minimum {m} names saddle {s}; one of them does not exist"
                )));
            }
        }
        Ok(())
    }

    pub fn minimum(&self, id: i64) -> Option<&MinimumRow> {
        self.minimum_index.get(&id).map(|&k| &self.minima[k])
    }

    pub fn saddle(&self, id: i64) -> Option<&SaddleRow> {
        self.saddle_index.get(&id).map(|&k| &self.saddles[k])
    }

    /// log10 of a minimum's energy (`None` for E <= 0 or an unknown id).
    pub fn log10_energy(&self, id: i64) -> Option<f64> {
        self.minimum(id).and_then(|m| stats::log10_positive(m.energy))
    }

    pub fn is_explored(&self, id: i64) -> bool {
        self.states.get(&id).is_some_and(|s| s == "explored")
    }

    /// Ids of the explored minima.
    pub fn explored(&self) -> BTreeSet<i64> {
        self.states
            .iter()
            .filter(|(_, s)| s.as_str() == "explored")
            .map(|(&id, _)| id)
            .collect()
    }

    /// Exploration state of a minimum: queued, claimed, explored, or not_queued.
    pub fn state(&self, id: i64) -> &str {
        self.states.get(&id).map_or("not_queued", |s| s.as_str())
    }

    /// The images of one edge's path.
    pub fn edge_path(&self, edge: i64) -> Result<Vec<Vec<f64>>> {
        Ok(self.store.report_edge_path(edge)?)
    }

    /// The climbing parameter nu of the stored job.
    pub fn nu(&self) -> f64 {
        self.job.params.climb.nu
    }

    pub fn method(&self) -> String {
        serde_json::to_value(self.job.method)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default()
    }

    /// A short name for legends: `job (K strings, nu V)`.
    pub fn label(&self) -> String {
        format!(
            "{} ({} strings, nu {})",
            self.job.name,
            self.job.strings_per_minimum,
            self.nu()
        )
    }

    /// [`Network::label`] with the sampling in front: `random: job (K strings, nu V)`.
    pub fn kind_label(&self) -> String {
        format!("{}: {}", self.sampling(), self.label())
    }

    /// The minimum a store's pictures start from: the start of a hydra store; for a random
    /// store the first explored draw (the first draw may be floppy and never explored), else the
    /// first draw.
    pub fn first_start(&self) -> Option<&MinimumRow> {
        let mut starts = self.minima.iter().filter(|m| m.source == "start");
        let first = starts.clone().next();
        if self.is_random() {
            starts.find(|m| self.is_explored(m.id)).or(first)
        } else {
            first
        }
    }

    /// Whether the store's job used random sampling (model.md section 6): independent minima
    /// from uniformly random starts instead of a network grown from one start.
    pub fn is_random(&self) -> bool {
        self.job.sampling == Sampling::Random
    }

    /// The sampling of the stored job, as the job file names it: "hydra" or "random".
    pub fn sampling(&self) -> &'static str {
        match self.job.sampling {
            Sampling::Hydra => "hydra",
            Sampling::Random => "random",
        }
    }

    /// The minima drawn from random starts (`minima.sample` set), in id order; none in a hydra
    /// store.
    pub fn draws(&self) -> impl Iterator<Item = &MinimumRow> {
        self.minima.iter().filter(|m| m.sample.is_some())
    }

    /// Explored minima that were drawn from random starts: the independent minima of Fig 7a-b.
    pub fn explored_draws(&self) -> BTreeSet<i64> {
        self.draws()
            .filter(|m| self.is_explored(m.id))
            .map(|m| m.id)
            .collect()
    }

    /// Edges that are self-loops, and edges beyond the first between one unordered pair.
    pub fn self_loops_and_repeats(&self) -> (usize, usize) {
        let mut pairs: BTreeMap<(i64, i64), usize> = BTreeMap::new();
        let mut loops = 0;
        for e in &self.edges {
            if e.from_minimum == e.to_minimum {
                loops += 1;
            }
            let key = (e.from_minimum.min(e.to_minimum), e.from_minimum.max(e.to_minimum));
            *pairs.entry(key).or_default() += 1;
        }
        (loops, pairs.values().map(|&n| n - 1).sum())
    }
}

/// Open every store; at least one, each once (a store compared with itself, under the same or
/// another name, is a mistake).
pub fn open_all(paths: &[PathBuf]) -> Result<Vec<Network>> {
    if paths.is_empty() {
        return Err(ReportError::NoStores);
    }
    // (A path that does not resolve is left to `Network::open` to refuse.)
    let files: Vec<Option<PathBuf>> = paths.iter().map(|p| p.canonicalize().ok()).collect();
    for (j, b) in files.iter().enumerate() {
        if let Some(i) = files[..j].iter().position(|a| a.is_some() && a == b) {
            return Err(ReportError::SameStore(paths[i].clone(), paths[j].clone()));
        }
    }
    paths.iter().map(|p| Network::open(p)).collect()
}

/// Force evaluations of one store, by where they were spent.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ForceEvals {
    pub strings: i64,
    pub descents: i64,
    pub total: i64,
}

/// Hessians computed: by the strings (hand-off tests, refinements) and by the descents (None when
/// an edge was stored before schema 4 recorded them).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HessianEvals {
    pub strings: i64,
    pub descents: Option<i64>,
}

/// The numbers of one store, as `summary.json` and the page give them.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StoreSummary {
    /// 1-based position among the `--db` arguments (figure files of one store carry it).
    pub index: usize,
    pub path: String,
    pub job: String,
    /// How the store's minima were sampled: "hydra" (a network grown from one start) or
    /// "random" (independent minima from random starts).
    pub sampling: String,
    /// Random sampling: the random starts drawn (the job's `random_minima`).
    pub random_starts: Option<u64>,
    /// Random sampling: the distinct minima those starts reached (`minima.sample` set); a start
    /// that reached a minimum already drawn adds none.
    pub random_minima: Option<usize>,
    pub method: String,
    pub strings_per_minimum: u64,
    pub nu: f64,
    pub budget: u64,
    pub minima: i64,
    pub jammed: i64,
    pub floppy: i64,
    pub unstable: i64,
    pub saddles: i64,
    pub edges: i64,
    pub self_loops: usize,
    /// Edges beyond the first between one pair of minima (several saddles between them).
    pub repeated_edges: usize,
    /// Edges whose saddle, followed down on its near side, did not return to the minimum the
    /// string started from (recorded by the run, not enforced).
    pub near_side_elsewhere: usize,
    /// Edges whose far descent did not converge (their far minimum is never queued).
    pub far_not_converged: usize,
    pub explored: i64,
    pub queued: i64,
    pub claimed: i64,
    /// Minima never queued: floppy, unstable, or reached by a descent that did not converge.
    pub not_queued: i64,
    pub max_depth: i64,
    pub string_attempts: i64,
    pub outcomes: Vec<OutcomeCount>,
    pub force_evals: ForceEvals,
    pub hessian_evals: HessianEvals,
    /// Wall-clock seconds of the runs and resumes.
    pub run_seconds: f64,
    /// Seconds spent exploring minima (sum over explored minima; more than the wall clock
    /// when several workers ran).
    pub explore_seconds: f64,
    pub runs: Vec<RunRow>,
}

impl StoreSummary {
    pub fn of(index: usize, net: &Network) -> StoreSummary {
        let c = &net.counts;
        let (self_loops, repeated_edges) = net.self_loops_and_repeats();
        let string_evals: i64 = net.outcomes.iter().map(|o| o.force_evals).sum();
        let descent_evals: i64 = net.edges.iter().map(|e| e.descent_force_evals as i64).sum();
        let descent_hessians: Option<i64> = net
            .edges
            .iter()
            .map(|e| e.descent_hessian_evals.map(|h| h as i64))
            .sum();
        StoreSummary {
            index,
            path: net.path.display().to_string(),
            job: net.job.name.clone(),
            sampling: net.sampling().into(),
            random_starts: net.is_random().then_some(net.job.random_minima).flatten(),
            random_minima: net.is_random().then(|| net.draws().count()),
            method: net.method(),
            strings_per_minimum: net.job.strings_per_minimum,
            nu: net.nu(),
            budget: net.job.explored_minima,
            minima: c.minima,
            jammed: c.jammed,
            floppy: c.floppy,
            unstable: c.unstable,
            saddles: c.saddles,
            edges: c.edges,
            self_loops,
            repeated_edges,
            near_side_elsewhere: net.edges.iter().filter(|e| !e.near_is_start).count(),
            far_not_converged: net.edges.iter().filter(|e| !e.far_converged).count(),
            explored: c.explored,
            queued: c.queued,
            claimed: c.claimed,
            not_queued: c.minima - net.states.len() as i64,
            max_depth: net.minima.iter().map(|m| m.depth).max().unwrap_or(0),
            string_attempts: c.attempts,
            outcomes: net.outcomes.clone(),
            force_evals: ForceEvals {
                strings: string_evals,
                descents: descent_evals,
                total: string_evals + descent_evals,
            },
            hessian_evals: HessianEvals {
                strings: net.outcomes.iter().map(|o| o.hessian_evals).sum(),
                descents: descent_hessians,
            },
            run_seconds: net.run_seconds,
            explore_seconds: c.explore_seconds,
            runs: net.runs.clone(),
        }
    }
}

/// What `summary.json` holds: the stores' numbers, the figures drawn, the figures missing and
/// every file written (a later report over the same directory removes exactly those).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Always "hydra-batch report": marks the directory as a report.
    pub generator: String,
    pub program_version: String,
    pub stores: Vec<StoreSummary>,
    pub figures: Vec<figures::FigureEntry>,
    pub missing: Vec<figures::MissingFigure>,
    pub files: Vec<String>,
}

/// The marker in `summary.json` that a directory is a report.
pub const REPORT_GENERATOR: &str = "hydra-batch report";

/// Make `out` ready for a report: create it, or accept an empty directory, or a previous report
/// (whose listed files are removed; anything else in it is left alone). Refuses a directory
/// holding one of the stores.
fn prepare_report_dir(out: &Path, stores: &[PathBuf]) -> Result<()> {
    if out.exists() && !out.is_dir() {
        return Err(ReportError::OutNotDirectory(out.to_path_buf()));
    }
    std::fs::create_dir_all(out).map_err(io(out))?;
    let dir = out.canonicalize().map_err(io(out))?;
    for s in stores {
        if let Ok(c) = s.canonicalize() {
            if c.starts_with(&dir) {
                return Err(ReportError::OutIsStore {
                    out: out.to_path_buf(),
                    store: s.clone(),
                });
            }
        }
    }
    let mut entries = std::fs::read_dir(out).map_err(io(out))?;
    if entries.next().is_none() {
        return Ok(());
    }
    let summary = out.join("summary.json");
    let previous: Option<serde_json::Value> = std::fs::read_to_string(&summary)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let Some(previous) = previous.filter(|v| v["generator"] == REPORT_GENERATOR) else {
        return Err(ReportError::OutNotEmpty(out.to_path_buf()));
    };
    let listed = previous["files"].as_array().cloned().unwrap_or_default();
    for f in listed.iter().filter_map(|f| f.as_str()) {
        let rel = Path::new(f);
        let plain = rel
            .components()
            .all(|c| matches!(c, std::path::Component::Normal(_)));
        let path = out.join(rel);
        if plain && path.is_file() {
            std::fs::remove_file(&path).map_err(io(&path))?;
        }
    }
    Ok(())
}

/// Write a report over `stores` into the directory `out` (see the module doc). Returns the
/// summary it wrote.
pub fn write_report(stores: &[PathBuf], out: &Path) -> Result<Summary> {
    let networks = open_all(stores)?;
    prepare_report_dir(out, stores)?;
    let fig_dir = out.join("figures");
    std::fs::create_dir_all(&fig_dir).map_err(io(&fig_dir))?;
    let (figures, missing) = figures::render_all(&networks, &fig_dir)?;
    let mut files: Vec<String> = figures
        .iter()
        .flat_map(|f| [f.svg.clone(), f.png.clone()])
        .collect();
    files.push("index.html".into());
    files.push("summary.json".into());
    let summary = Summary {
        generator: REPORT_GENERATOR.into(),
        program_version: env!("CARGO_PKG_VERSION").into(),
        stores: networks
            .iter()
            .enumerate()
            .map(|(k, n)| StoreSummary::of(k + 1, n))
            .collect(),
        figures,
        missing,
        files,
    };
    let index = out.join("index.html");
    std::fs::write(&index, html::page(&summary)).map_err(io(&index))?;
    let json = out.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).expect("summary encodes");
    std::fs::write(&json, text + "\n").map_err(io(&json))?;
    Ok(summary)
}
