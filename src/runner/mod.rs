//! The batch runner: a worker pool that climbs strings, and one writer that commits each
//! minimum's results in one transaction.
//!
//! The only module that knows both rayon and the store. Minima are claimed in queue order (id
//! order, which is breadth-first order) and committed in that order, while the strings of the
//! next minimum may already run: a minimum's strings depend only on their slots (job seed, minimum
//! id, string index, and the job's strings per minimum), and its saddles are processed against
//! exactly the minima and saddles committed before it, so the network is the same whatever the number of workers and however often the run was
//! interrupted.

use crate::explore::{self, MinimumState, Outcome, StringAttempt};
use crate::job::{Job, Sampling};
use crate::model::HertzDisks;
use crate::numerics::identity::Identity;
use crate::numerics::jamming::Label;
use crate::numerics::minimize::Minimized;
use crate::store::{
    AttemptRow, EdgeRow, Exploration, KnownState, LeaseOwner, MinimumRow, SaddleRow, Store, StoreError,
};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::collections::VecDeque;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A minimum found at the far side of a saddle is queued only when jammed and its max force is
/// below this (a descent that hit its cap is not a minimum to climb from).
pub const QUEUE_MAX_FORCE: f64 = 1e-5;

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StopReason {
    /// The job's budget of explored minima is reached.
    Budget,
    /// Nothing is left to explore.
    Exhausted,
    /// A shutdown was requested (SIGINT, SIGTERM); everything committed is kept.
    Interrupted,
}

impl StopReason {
    pub fn as_str(self) -> &'static str {
        match self {
            StopReason::Budget => "budget",
            StopReason::Exhausted => "exhausted",
            StopReason::Interrupted => "interrupted",
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("the stored job is not usable: {0}")]
    Job(String),
    #[error("cannot start {0} worker threads: {1}")]
    Pool(usize, String),
    #[error("minimum {minimum}, string {string}: the computation panicked ({message}); this is a bug, please report it")]
    Panic {
        minimum: i64,
        string: u64,
        message: String,
    },
}

/// Add a finished string to its minimum's batch, keeping a kept near side
/// ([`StringAttempt::near_side`]) only if no lower string with one reached the same saddle: the
/// commit gives saddles their ids in string order, so only the lowest can be new and descended by
/// `connect`. Without this a batch would hold the near side of every string (paths of up to some
/// 250 samples against the string's 16 images), most of them for saddles found many times.
/// `checked` lists the strings that arrived with a near side, so the outcome does not depend on
/// the order they arrive in (the identity rule is not transitive); dropping one too many costs
/// `connect` a descent, never a different result.
fn hold(
    attempts: &mut Vec<StringAttempt>,
    checked: &mut Vec<usize>,
    mut a: StringAttempt,
    disks: &HertzDisks,
    identity: &Identity,
) {
    if let (Some(_), Some(s)) = (&a.near_side, &a.saddle) {
        for &k in checked.iter() {
            let b = &mut attempts[k];
            let t = b.saddle.as_ref().expect("a near side comes with a saddle");
            if identity.same(disks, &s.coords, &s.rattlers, &t.coords, &t.rattlers) {
                if b.string < a.string {
                    a.near_side = None;
                } else {
                    b.near_side = None;
                }
            }
        }
        checked.push(attempts.len());
    }
    attempts.push(a);
}

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub workers: usize,
    /// `run` or `resume`, recorded in the runs table.
    pub command: &'static str,
    /// Draw progress bars on stderr (only shown when it is a terminal).
    pub progress: bool,
    /// Minima whose strings may run at once (the one being committed and the next ones).
    pub window: usize,
    /// Lease time to live, renewed while working.
    pub lease_ttl: f64,
    /// Stop (as if interrupted) after committing this many minima in this run (tests, debugging).
    pub stop_after: Option<u64>,
}

impl RunOptions {
    pub fn new(workers: usize, command: &'static str) -> Self {
        Self {
            workers,
            command,
            progress: true,
            window: 2,
            lease_ttl: 60.0,
            stop_after: None,
        }
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunSummary {
    pub reason: StopReason,
    /// Minima explored by this run.
    pub explored_now: u64,
    /// Minima explored in the store in all.
    pub explored: u64,
    pub budget: u64,
    pub seconds: f64,
}

struct InFlight {
    id: i64,
    start: Arc<MinimumState>,
    results: mpsc::Receiver<Result<StringAttempt, (u64, String)>>,
    started: Instant,
}

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Explore the store at `path` until the budget is reached, nothing is left, or `shutdown`.
pub fn run(path: &Path, opts: &RunOptions, shutdown: &AtomicBool) -> Result<RunSummary, RunError> {
    let mut store = Store::open(path)?;
    let job = store.job()?;
    let disks = job
        .check(&path.display().to_string())
        .map_err(|e| RunError::Job(e.to_string()))?;
    let who = LeaseOwner::this_process();
    let run = store.begin_run(&who, opts.command, opts.workers, opts.lease_ttl)?;
    let result = explore_loop(&mut store, &job, &disks, &who, run, opts, shutdown);
    let reason = match &result {
        Ok(s) => s.reason.as_str(),
        Err(_) => "error",
    };
    match store.end_run(&who, run, reason) {
        Ok(()) | Err(StoreError::LeaseLost { .. }) => {}
        Err(e) if result.is_ok() => return Err(e.into()),
        // The run's own error is what the user needs; a resume releases the claims.
        Err(e) => tracing::debug!("could not record the end of the run: {e}"),
    }
    result
}

#[allow(clippy::too_many_arguments)]
fn explore_loop(
    store: &mut Store,
    job: &Job,
    disks: &HertzDisks,
    who: &LeaseOwner,
    run: i64,
    opts: &RunOptions,
    shutdown: &AtomicBool,
) -> Result<RunSummary, RunError> {
    let t0 = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.workers)
        .thread_name(|i| format!("hydra-worker-{i}"))
        .build()
        .map_err(|e| RunError::Pool(opts.workers, e.to_string()))?;
    let params = job.params;
    // One copy of the system for every string the pool runs ('static, as its tasks need).
    let shared_disks = Arc::new(disks.clone());
    let strings = job.strings_per_minimum;
    let budget = job.explored_minima;
    let mut known_minima = store.known_minima()?;
    let mut known_saddles = store.known_saddles()?;
    let (mut max_minimum, mut max_saddle, mut max_edge) = store.max_ids()?;
    let mut explored = store.counts()?.explored as u64;
    let explored_before = explored;
    let mut in_flight: VecDeque<InFlight> = VecDeque::new();
    let mut last_claimed = 0i64;
    let mut last_renewal = Instant::now();

    let bars = MultiProgress::with_draw_target(if opts.progress {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let run_bar = bars.add(ProgressBar::new(budget));
    run_bar.set_style(
        ProgressStyle::with_template(
            "explored {pos}/{len} minima [{bar:30}] {elapsed_precise} eta {eta} {msg}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    run_bar.set_position(explored.min(budget));
    let min_bar = bars.add(ProgressBar::new(strings));
    min_bar.set_style(
        ProgressStyle::with_template("  minimum {prefix}: strings {pos}/{len} [{bar:30}] eta {eta}")
            .expect("template")
            .progress_chars("=> "),
    );

    let finish = |reason: StopReason, explored: u64| {
        run_bar.finish_and_clear();
        min_bar.finish_and_clear();
        Ok(RunSummary {
            reason,
            explored_now: explored - explored_before,
            explored,
            budget,
            seconds: t0.elapsed().as_secs_f64(),
        })
    };

    loop {
        if shutdown.load(Ordering::SeqCst) {
            return finish(StopReason::Interrupted, explored);
        }
        // Keep the pool fed: claim minima in queue order while the budget allows.
        while in_flight.len() < opts.window.max(1) && explored + (in_flight.len() as u64) < budget {
            let Some((id, coords)) = store.claim_next(who, last_claimed, opts.lease_ttl)? else {
                break;
            };
            last_claimed = id;
            let start = Arc::new(explore::characterise(disks, &coords));
            let (tx, rx) = mpsc::channel();
            for slot in explore::StringSlot::all(job.seed, id as u64, strings) {
                let (tx, start, disks) = (tx.clone(), Arc::clone(&start), Arc::clone(&shared_disks));
                pool.spawn(move || {
                    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        explore::run_string(&disks, &start, &params, slot)
                    }))
                    .map_err(|p| (slot.string, panic_message(p)));
                    let _ = tx.send(result);
                });
            }
            tracing::debug!(minimum = id, "claimed");
            in_flight.push_back(InFlight {
                id,
                start,
                results: rx,
                started: Instant::now(),
            });
        }
        let Some(front) = in_flight.pop_front() else {
            let reason = if explored >= budget {
                StopReason::Budget
            } else {
                StopReason::Exhausted
            };
            return finish(reason, explored);
        };
        min_bar.set_prefix(front.id.to_string());
        min_bar.set_position(0);
        min_bar.reset_eta();
        let mut attempts: Vec<StringAttempt> = Vec::with_capacity(strings as usize);
        let mut checked: Vec<usize> = Vec::new();
        while (attempts.len() as u64) < strings {
            match front.results.recv_timeout(Duration::from_millis(100)) {
                Ok(Ok(a)) => {
                    hold(
                        &mut attempts,
                        &mut checked,
                        a.without_unused_path(),
                        disks,
                        &params.identity,
                    );
                    min_bar.inc(1);
                }
                Ok(Err((string, message))) => {
                    return Err(RunError::Panic {
                        minimum: front.id,
                        string,
                        message,
                    })
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(RunError::Panic {
                        minimum: front.id,
                        string: u64::MAX,
                        message: "a worker stopped without a result".into(),
                    })
                }
            }
            if shutdown.load(Ordering::SeqCst) {
                return finish(StopReason::Interrupted, explored);
            }
            if last_renewal.elapsed() > Duration::from_secs_f64(opts.lease_ttl / 4.0) {
                store.renew_lease(who, opts.lease_ttl)?;
                last_renewal = Instant::now();
            }
        }
        attempts.sort_by_key(|a| a.string);

        // Serial processing, in string order (model.md section 5).
        let (start_energy, start_depth) = store.minimum_energy_depth(front.id)?;
        let mut x = Exploration {
            minimum: front.id,
            ..Default::default()
        };
        let mut pending_saddles: Vec<KnownState> = Vec::new();
        let mut new_saddles: Vec<(usize, i64)> = Vec::new();
        for (k, a) in attempts.iter().enumerate() {
            let mut row = attempt_row(a);
            if let (Outcome::Saddle, Some(s)) = (a.outcome, &a.saddle) {
                let found = known_saddles
                    .iter()
                    .chain(&pending_saddles)
                    .find(|t| {
                        params
                            .identity
                            .same(disks, &s.coords, &s.rattlers, &t.coords, &t.rattlers)
                    })
                    .map(|t| t.id);
                row.saddle = Some(found.unwrap_or_else(|| {
                    max_saddle += 1;
                    pending_saddles.push(KnownState {
                        id: max_saddle,
                        energy: s.energy,
                        coords: s.coords.clone(),
                        rattlers: s.rattlers.clone(),
                    });
                    new_saddles.push((k, max_saddle));
                    row.new_saddle = true;
                    max_saddle
                }));
            }
            x.attempts.push(row);
        }
        let connections: Vec<Option<explore::Connection>> = pool.install(|| {
            new_saddles
                .par_iter()
                .map(|&(k, _)| explore::connect(disks, &front.start, &attempts[k], &params))
                .collect()
        });
        let mut pending_minima: Vec<KnownState> = Vec::new();
        for (&(k, saddle_id), conn) in new_saddles.iter().zip(&connections) {
            let a = &attempts[k];
            let s = a.saddle.as_ref().expect("saddle outcome");
            x.saddles.push(SaddleRow {
                id: saddle_id,
                energy: s.energy,
                coords: s.coords.clone(),
                max_force: s.max_force,
                hessian_index: s.index,
                negative_eigenvalue: s.lowest_eigenvalues.first().copied().unwrap_or(f64::NAN),
                index_reference: a.index_reference,
                rattlers: (0..s.rattlers.len()).filter(|&i| s.rattlers[i]).collect(),
                minimum: front.id,
                string_index: a.string,
            });
            let Some(c) = conn else { continue };
            let far = &c.far;
            let found = known_minima
                .iter()
                .chain(&pending_minima)
                .find(|m| {
                    params
                        .identity
                        .same(disks, &far.coords, &far.jamming.rattlers, &m.coords, &m.rattlers)
                })
                .map(|m| (m.id, m.energy));
            let (to, to_energy) = match found {
                Some(known) => known,
                None => {
                    max_minimum += 1;
                    pending_minima.push(KnownState {
                        id: max_minimum,
                        energy: far.energy,
                        coords: far.coords.clone(),
                        rattlers: far.jamming.rattlers.clone(),
                    });
                    x.minima.push(minimum_row(
                        max_minimum,
                        far,
                        "descent",
                        Some(front.id),
                        start_depth + 1,
                        job.sampling == Sampling::Hydra
                            && far.label() == Label::Jammed
                            && c.far_converged
                            && far.max_force <= QUEUE_MAX_FORCE,
                    ));
                    (max_minimum, far.energy)
                }
            };
            max_edge += 1;
            x.edges.push(EdgeRow {
                id: max_edge,
                from_minimum: front.id,
                saddle: saddle_id,
                to_minimum: to,
                barrier_forward: s.energy - start_energy,
                // Against the stored minimum (the descent's end is the same state, not the same point).
                barrier_backward: s.energy - to_energy,
                near_is_start: c.near_is_start,
                far_converged: c.far_converged,
                one_transition_cuts: c.one_transition_cuts,
                descent_iterations: c.iterations,
                descent_force_evals: c.force_evals,
                descent_hessian_evals: Some(c.hessian_evals),
                path: c.path.clone(),
                path_energies: c.path_energies.clone(),
            });
        }
        x.seconds = front.started.elapsed().as_secs_f64();
        store.commit_exploration(who, run, opts.lease_ttl, &x)?;
        last_renewal = Instant::now();
        known_saddles.extend(pending_saddles);
        known_minima.extend(pending_minima);
        explored += 1;
        run_bar.set_position(explored.min(budget));
        run_bar.set_message(format!(
            "{} minima, {} saddles",
            known_minima.len(),
            known_saddles.len()
        ));
        tracing::info!(
            minimum = front.id,
            new_saddles = x.saddles.len(),
            new_minima = x.minima.len(),
            seconds = x.seconds,
            "explored"
        );
        if explored < budget && opts.stop_after.is_some_and(|n| explored - explored_before >= n) {
            return finish(StopReason::Interrupted, explored);
        }
    }
}

fn attempt_row(a: &StringAttempt) -> AttemptRow {
    AttemptRow {
        string_index: a.string,
        seed: a.seed,
        kick_disk: a.kick_disk,
        kick_theta: a.kick_theta,
        outcome: a.outcome.as_str(),
        iterations: a.iterations,
        force_evals: a.force_evals,
        hessian_evals: a.hessian_evals,
        truncations: a.truncations,
        seconds: a.seconds,
        index_reference: a.index_reference,
        hessian_index: a.saddle.as_ref().map(|s| s.index),
        stationary_energy: a.saddle.as_ref().map(|s| s.energy),
        saddle: None,
        new_saddle: false,
    }
}

/// A store row for a minimum.
pub fn minimum_row(
    id: i64,
    m: &MinimumState,
    source: &'static str,
    parent: Option<i64>,
    depth: i64,
    queue: bool,
) -> MinimumRow {
    MinimumRow {
        id,
        energy: m.energy,
        coords: m.coords.clone(),
        label: m.label().as_str().to_string(),
        max_force: m.max_force,
        rattlers: m.jamming.rattler_indices(),
        contacts: m.jamming.pair_contacts + m.jamming.wall_contacts,
        min_eigenvalue: m.jamming.min_eigenvalue(),
        source,
        parent,
        depth,
        sample: None,
        queue,
    }
}

/// The minima of random sampling: `count` draws from uniformly random starts (seeds `seed`,
/// `seed + 1`, ...), each minimised with the job's method, duplicates (by the identity rule) kept
/// once. Jammed, converged ones are queued; the job's budget decides how many are explored.
pub fn random_minima(job: &Job, disks: &HertzDisks, seed: u64, count: u64) -> (Vec<MinimumRow>, u64) {
    let mp = explore::MinimizeParams::for_method(job.method);
    let drawn: Vec<(Minimized, MinimumState)> = (0..count)
        .into_par_iter()
        .map(|t| {
            let m = explore::find_minimum(
                disks,
                &explore::random_configuration(disks, seed.wrapping_add(t)),
                &mp,
            );
            let state = explore::characterise(disks, &m.x);
            (m, state)
        })
        .collect();
    let evals = drawn.iter().map(|(m, _)| m.force_evals).sum();
    let mut rows: Vec<MinimumRow> = Vec::new();
    for (t, (m, state)) in drawn.iter().enumerate() {
        if !state.energy.is_finite() {
            continue;
        }
        let r = &state.jamming.rattlers;
        let duplicate = rows.iter().any(|row| {
            let mut mask = vec![false; row.coords.len() / 2];
            row.rattlers.iter().for_each(|&i| mask[i] = true);
            job.params
                .identity
                .same(disks, &state.coords, r, &row.coords, &mask)
        });
        if duplicate {
            continue;
        }
        let queue = m.converged && state.label() == Label::Jammed;
        let mut row = minimum_row(rows.len() as i64 + 1, state, "start", None, 0, queue);
        row.sample = Some(t as u64);
        rows.push(row);
    }
    (rows, evals)
}

/// What `init` did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InitSummary {
    pub energy: f64,
    pub label: &'static str,
    pub rattlers: usize,
    pub max_force: f64,
    /// The random seed whose minimum was jammed (random starts only).
    pub start_seed: Option<u64>,
    pub force_evals: u64,
    /// Start minima stored (1, or the distinct random draws) and how many of them are queued.
    pub minima: usize,
    pub jammed: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum InitError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{0}")]
    Job(String),
    #[error("{path}: cannot move the new store into place: {source}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Find the start minimum of `job` (minimised with the job's method; a random start retries seeds
/// until the minimum is jammed).
pub fn start_minimum(job: &Job, disks: &HertzDisks) -> Result<(MinimumState, Option<u64>, u64), String> {
    let mp = explore::MinimizeParams::for_method(job.method);
    let mut evals = 0;
    let attempt = |x0: &[f64], evals: &mut u64| {
        let m = explore::find_minimum(disks, x0, &mp);
        *evals += m.force_evals;
        (explore::characterise(disks, &m.x), m.converged)
    };
    match (&job.start.coords, job.start.random_seed) {
        (Some(coords), _) => {
            let (state, converged) = attempt(coords, &mut evals);
            if !converged || state.label() != Label::Jammed {
                return Err(format!(
                    "start.coords minimise to a {} state (max force {:.2e}), not a jammed minimum to explore from",
                    state.label().as_str(),
                    state.max_force
                ));
            }
            Ok((state, None, evals))
        }
        (None, Some(seed)) => {
            for t in 0..1000u64 {
                let s = seed.wrapping_add(t);
                let (state, converged) = attempt(&explore::random_configuration(disks, s), &mut evals);
                if converged && state.label() == Label::Jammed {
                    return Ok((state, Some(s), evals));
                }
            }
            Err(format!(
                "no jammed minimum from random seeds {seed} to {}",
                seed.wrapping_add(999)
            ))
        }
        (None, None) => Err("the job has no start".into()),
    }
}

/// Create the store at `db` for `job`: validate, find the start minimum, and only then move the
/// new file into place, so a failed init leaves nothing behind and never replaces a file.
pub fn init(db: &Path, job: &Job, job_text: &str) -> Result<InitSummary, InitError> {
    if db.exists() {
        return Err(StoreError::Exists(db.to_path_buf()).into());
    }
    // Before the start minimum's search, and in the user's words rather than the temporary file's.
    let dir = db
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(StoreError::NoDirectory(db.to_path_buf(), dir.to_path_buf()).into());
    }
    let disks = job.disks().map_err(InitError::Job)?;
    let (starts, summary) = match (job.sampling, job.random_minima) {
        (Sampling::Random, Some(count)) => {
            let seed = job.start.random_seed.unwrap_or(0);
            let (rows, force_evals) = random_minima(job, &disks, seed, count);
            let first = rows
                .first()
                .ok_or_else(|| InitError::Job("no finite minimum was drawn".into()))?;
            let summary = InitSummary {
                energy: first.energy,
                label: Label::from_str_static(&first.label),
                rattlers: first.rattlers.len(),
                max_force: first.max_force,
                start_seed: Some(seed),
                force_evals,
                minima: rows.len(),
                jammed: rows.iter().filter(|r| r.queue).count(),
            };
            (rows, summary)
        }
        _ => {
            let (state, start_seed, force_evals) = start_minimum(job, &disks).map_err(InitError::Job)?;
            let summary = InitSummary {
                energy: state.energy,
                label: state.label().as_str(),
                rattlers: state.jamming.rattler_indices().len(),
                max_force: state.max_force,
                start_seed,
                force_evals,
                minima: 1,
                jammed: 1,
            };
            (vec![minimum_row(1, &state, "start", None, 0, true)], summary)
        }
    };
    let name = db
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "store".into());
    let tmp = db.with_file_name(format!(".{name}.init-{}", std::process::id()));
    let cleanup = |p: &Path| {
        for suffix in ["", "-wal", "-shm", "-journal"] {
            let _ = std::fs::remove_file(format!("{}{suffix}", p.display()));
        }
    };
    let build = || -> Result<(), InitError> {
        let mut store = Store::create(&tmp, job, job_text)?;
        let who = LeaseOwner::this_process();
        let run = store.begin_run(&who, "init", 1, 60.0)?;
        store.insert_start(&starts)?;
        store.end_run(&who, run, "initialised")?;
        store.close()?;
        // A hard link never replaces an existing file.
        std::fs::hard_link(&tmp, db).map_err(|source| {
            if source.kind() == std::io::ErrorKind::AlreadyExists {
                InitError::Store(StoreError::Exists(db.to_path_buf()))
            } else {
                InitError::Io {
                    path: db.to_path_buf(),
                    source,
                }
            }
        })?;
        Ok(())
    };
    let result = build().map_err(|e| match e {
        InitError::Store(s) => InitError::Store(s.at(db)),
        other => other,
    });
    cleanup(&tmp);
    result?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explore::{NearSide, SaddlePoint};

    /// An attempt of string `string` that reached a saddle at `coords` and kept a near side.
    fn checked_attempt(string: u64, coords: Vec<f64>) -> StringAttempt {
        let n = coords.len();
        let descent = Minimized {
            x: coords.clone(),
            energy: 0.0,
            max_force: 0.0,
            iterations: 1,
            force_evals: 1,
            hessian_evals: 0,
            converged: false,
        };
        StringAttempt {
            near_side: Some(NearSide {
                mode: vec![0.0; n],
                descent,
                path: vec![coords.clone()],
            }),
            ..StringAttempt::of_saddle(
                string,
                SaddlePoint {
                    coords,
                    energy: 0.0,
                    max_force: 0.0,
                    index: 1,
                    lowest_eigenvalues: vec![-1.0],
                    rattlers: vec![false; n / 2],
                    unstable_mode: vec![0.0; n],
                },
            )
        }
    }

    /// Which strings keep their near side does not depend on the order they arrive in, though the
    /// identity rule is not transitive: of saddles A ~ B ~ C with A and C apart (disk 0 moved by
    /// 0.008 and 0.016 against a tolerance of 0.01), strings 0, 1 and 2 keep only A's, in every
    /// order; a string alone keeps its own.
    #[test]
    fn held_near_sides_do_not_depend_on_the_arrival_order() {
        let disks = HertzDisks::paper();
        let identity = Identity::default();
        let base = crate::testdata::start_minimum();
        let moved = |d: f64| {
            let mut x = base.clone();
            x[0] += d;
            x
        };
        let saddles = [moved(0.0), moved(0.008), moved(0.016)];
        assert!(identity.same(&disks, &saddles[0], &[false; 19], &saddles[1], &[false; 19]));
        assert!(identity.same(&disks, &saddles[1], &[false; 19], &saddles[2], &[false; 19]));
        assert!(!identity.same(&disks, &saddles[0], &[false; 19], &saddles[2], &[false; 19]));
        for order in [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]] {
            let (mut attempts, mut checked) = (Vec::new(), Vec::new());
            for &k in &order {
                let a = checked_attempt(k as u64, saddles[k].clone());
                hold(&mut attempts, &mut checked, a, &disks, &identity);
            }
            attempts.sort_by_key(|a| a.string);
            let kept: Vec<bool> = attempts.iter().map(|a| a.near_side.is_some()).collect();
            assert_eq!(kept, [true, false, false], "arrival order {order:?}");
        }
        let (mut attempts, mut checked) = (Vec::new(), Vec::new());
        hold(
            &mut attempts,
            &mut checked,
            checked_attempt(5, moved(0.1)),
            &disks,
            &identity,
        );
        assert!(attempts[0].near_side.is_some());
    }
}
