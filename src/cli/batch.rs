//! `init`, `run`, `resume`, `status` and `sql`: the batch runner over a store.

use super::CliError;
use crate::job::Job;
use crate::runner::{self, InitError, RunError, RunOptions, StopReason};
use crate::store::{Cell, Store, StoreError};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(clap::Args, Debug)]
pub struct InitArgs {
    /// The job file (see jobs/).
    #[arg(long, value_name = "FILE")]
    pub job: PathBuf,
    /// The store to create; refused if the file exists.
    #[arg(long, value_name = "FILE")]
    pub db: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The store (created by `init`).
    #[arg(long, value_name = "FILE")]
    pub db: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub workers: Option<u64>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Stop cleanly after exploring this many minima (as if interrupted).
    #[arg(long, hide = true, value_parser = clap::value_parser!(u64).range(1..))]
    pub stop_after: Option<u64>,
}

#[derive(clap::Args, Debug)]
pub struct StatusArgs {
    /// The store (opened read-only).
    #[arg(long, value_name = "FILE")]
    pub db: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Table,
    Csv,
    Json,
}

#[derive(clap::Args, Debug)]
pub struct SqlArgs {
    /// The store (opened read-only).
    #[arg(long, value_name = "FILE")]
    pub db: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
    /// A read-only statement, e.g. "SELECT id, energy, label FROM minima".
    pub query: String,
}

fn store_error(e: StoreError) -> CliError {
    match e {
        StoreError::Missing(_)
        | StoreError::Exists(_)
        | StoreError::NotOurs(..)
        | StoreError::NoDirectory(..)
        | StoreError::ReadOnly(_)
        | StoreError::Newer { .. }
        | StoreError::Job { .. } => CliError::Usage(e.to_string()),
        StoreError::Leased { .. } => CliError::Busy(e.to_string()),
        // SQLite's own lock, held past the busy timeout by another connection (a `sqlite3` shell
        // in a write transaction, say): busy as a leased store is. The transaction that waited
        // wrote nothing; what was committed before it is kept. (SQLITE_LOCKED, a conflict within
        // one connection or a shared cache, would be a bug here and stays a failure.)
        StoreError::Sqlite { ref source, .. }
            if source.sqlite_error_code() == Some(rusqlite::ErrorCode::DatabaseBusy) =>
        {
            CliError::Busy(format!(
                "{e} (another connection holds a write lock on the store; try again once it ends)"
            ))
        }
        other => CliError::Failure(other.into()),
    }
}

pub fn init(args: InitArgs) -> Result<(), CliError> {
    let path = args.job.display().to_string();
    let (job, text) = Job::load(&path).map_err(|e| CliError::Usage(e.to_string()))?;
    let summary = runner::init(&args.db, &job, &text).map_err(|e| match e {
        InitError::Store(s) => store_error(s),
        InitError::Job(m) => CliError::Usage(format!("{path}: {m}")),
        other => CliError::Failure(other.into()),
    })?;
    if job.sampling == crate::job::Sampling::Random {
        eprintln!(
            "created {} for job {:?}: {} distinct minima from {} random starts, {} jammed and queued; \
             next: hydra-batch run --db {}",
            args.db.display(),
            job.name,
            summary.minima,
            job.random_minima.unwrap_or(0),
            summary.jammed,
            args.db.display()
        );
    } else {
        // Seeds after `random_seed` are tried until one minimises to a jammed state (mod 2^64).
        let from = summary
            .start_seed
            .map_or(String::new(), |s| format!(" from random seed {s}"));
        eprintln!(
            "created {} for job {:?}: start minimum{from} E = {:.6e} ({}, {} rattlers, max force {:.1e}); next: \
             hydra-batch run --db {}",
            args.db.display(),
            job.name,
            summary.energy,
            summary.label,
            summary.rattlers,
            summary.max_force,
            args.db.display()
        );
    }
    Ok(())
}

/// The flag set by SIGINT / SIGTERM. A second signal exits at once (the store is consistent at
/// every instant, so that loses only the minimum in progress).
fn shutdown_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = Arc::clone(&flag);
        let _ = ctrlc::set_handler(move || {
            if f.swap(true, Ordering::SeqCst) {
                eprintln!("hydra-batch: second signal, exiting now");
                std::process::exit(super::exit::INTERRUPTED);
            }
            eprintln!("hydra-batch: stopping after the current transaction (signal again to exit now)");
        });
        flag
    })
    .clone()
}

pub fn run(args: RunArgs, command: &'static str) -> Result<(), CliError> {
    if command == "resume" && !args.db.exists() {
        return Err(store_error(StoreError::Missing(args.db.clone())));
    }
    let workers = args
        .workers
        .map(|w| w as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let mut opts = RunOptions::new(workers, command);
    opts.progress = !args.quiet;
    opts.stop_after = args.stop_after;
    let flag = shutdown_flag();
    let summary = runner::run(&args.db, &opts, &flag).map_err(|e| match e {
        RunError::Store(s) => store_error(s),
        RunError::Job(_) => CliError::Usage(e.to_string()),
        other => CliError::Failure(other.into()),
    })?;
    match summary.reason {
        StopReason::Interrupted => {
            eprintln!(
                "interrupted after exploring {} minima in this run ({} of {} in all); everything committed is kept.\n\
                 resume with: hydra-batch resume --db {}",
                summary.explored_now,
                summary.explored,
                summary.budget,
                args.db.display()
            );
            Err(CliError::Interrupted)
        }
        reason => {
            eprintln!(
                "done ({}): explored {} minima in this run, {} of {} in all, in {:.1} s",
                if reason == StopReason::Budget {
                    "budget reached"
                } else {
                    "nothing left to explore"
                },
                summary.explored_now,
                summary.explored,
                summary.budget,
                summary.seconds
            );
            Ok(())
        }
    }
}

pub fn status(args: StatusArgs) -> Result<(), CliError> {
    let store = Store::open_read_only(&args.db).map_err(store_error)?;
    let job = store.job().map_err(store_error)?;
    let c = store.counts().map_err(store_error)?;
    let lease = store.live_lease().map_err(store_error)?;
    let runs: Vec<_> = store
        .runs()
        .map_err(store_error)?
        .into_iter()
        .filter(|r| r.command != "init")
        .collect();
    let (_, rows) = store
        .query(
            "SELECT COALESCE(SUM((julianday(COALESCE(r.stopped_at,
                        (SELECT MAX(explored_at) FROM queue q WHERE q.run = r.id), r.started_at))
                      - julianday(r.started_at)) * 86400.0), 0.0)
             FROM runs r WHERE r.command IN ('run', 'resume')",
        )
        .map_err(store_error)?;
    let wall = match rows.first().and_then(|r| r.first()) {
        Some(Cell::Real(v)) => *v,
        _ => 0.0,
    };
    let budget = job.explored_minima as i64;
    let remaining = (budget - c.explored).max(0).min(c.queued + c.claimed);
    let rate = if wall > 0.0 { c.explored as f64 / wall } else { 0.0 };
    let eta = (rate > 0.0).then(|| remaining as f64 / rate);
    let running = lease.as_ref();
    if args.json {
        let v = serde_json::json!({
            "job": job.name,
            "method": job.method,
            "budget": budget,
            "counts": c,
            "running": running.map(|l| serde_json::json!({"owner": l.0, "host": l.1, "pid": l.2})),
            "runs": runs.len(),
            "run_seconds": wall,
            "minima_per_hour": rate * 3600.0,
            "eta_seconds": eta,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| CliError::Failure(e.into()))?
        );
        return Ok(());
    }
    println!("store    {}", args.db.display());
    let method = serde_json::to_value(job.method)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default();
    println!(
        "job      {} (method {method}, {} strings per minimum)",
        job.name, job.strings_per_minimum
    );
    // Claims without a live run are what a stopped run left: resume explores them again.
    let stale = if running.is_none() && c.claimed > 0 {
        " by a run that stopped; `resume` explores them again"
    } else {
        ""
    };
    println!(
        "explored {} of {} (queued {}, claimed {}{stale})",
        c.explored, budget, c.queued, c.claimed
    );
    println!(
        "found    {} minima ({} jammed, {} floppy, {} unstable), {} saddles, {} edges",
        c.minima, c.jammed, c.floppy, c.unstable, c.saddles, c.edges
    );
    let outcomes: Vec<String> = c.outcomes.iter().map(|(o, n)| format!("{o} {n}")).collect();
    println!(
        "strings  {} attempts: {}",
        c.attempts,
        if outcomes.is_empty() {
            "-".into()
        } else {
            outcomes.join(", ")
        }
    );
    println!(
        "work     {} force evaluations, {:.1} s in {} run(s)",
        c.force_evals,
        wall,
        runs.len()
    );
    match eta {
        Some(s) if remaining > 0 => println!(
            "rate     {:.1} minima per hour; about {:.0} s left{}",
            rate * 3600.0,
            s,
            if running.is_some() { "" } else { " once resumed" }
        ),
        _ if c.explored >= budget => {
            println!("rate     {:.1} minima per hour; budget reached", rate * 3600.0)
        }
        _ => println!("rate     -"),
    }
    match running {
        Some((owner, host, pid, _)) => println!("running  yes: pid {pid} on {host} ({owner})"),
        None => println!("running  no"),
    }
    Ok(())
}

fn cell_text(c: &Cell) -> String {
    match c {
        Cell::Null => "NULL".into(),
        Cell::Integer(i) => i.to_string(),
        Cell::Real(r) => format!("{r:?}"),
        Cell::Text(t) => t.clone(),
        Cell::Blob(b) => format!("<{} bytes>", b.len()),
    }
}

fn cell_json(c: &Cell) -> serde_json::Value {
    match c {
        Cell::Null => serde_json::Value::Null,
        Cell::Integer(i) => (*i).into(),
        Cell::Real(r) => {
            serde_json::Number::from_f64(*r).map_or(serde_json::Value::Null, serde_json::Value::Number)
        }
        Cell::Text(t) => t.clone().into(),
        Cell::Blob(b) => format!("<{} bytes>", b.len()).into(),
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Widest cell shown in a table; longer text (coordinates, paths) is cut with an ellipsis.
const TABLE_CELL: usize = 48;

pub fn sql(args: SqlArgs) -> Result<(), CliError> {
    let store = Store::open_read_only(&args.db).map_err(store_error)?;
    let (names, rows) = store.query(&args.query).map_err(|e| match e {
        StoreError::Sqlite { source, .. } => {
            // A read-only store is not migrated: a query of a newer column fails on an older one.
            let older = match store.schema_version() {
                Ok(v) if v < crate::store::SCHEMA_VERSION => format!(
                    " (this store has schema version {v}, older than this program's {}: \
                     `hydra-batch resume` migrates it)",
                    crate::store::SCHEMA_VERSION
                ),
                _ => String::new(),
            };
            CliError::Usage(format!("{}: {source}{older}", args.db.display()))
        }
        StoreError::Invalid { message, .. } => CliError::Usage(message),
        other => store_error(other),
    })?;
    let mut out = String::new();
    match args.format {
        Format::Json => {
            // Repeated column names (SELECT m.id, s.id ...) get a suffix, so no column is lost.
            let mut keys: Vec<String> = Vec::with_capacity(names.len());
            for n in &names {
                let mut key = n.clone();
                let mut k = 2;
                while keys.contains(&key) {
                    key = format!("{n}_{k}");
                    k += 1;
                }
                keys.push(key);
            }
            // Written by hand to keep the SELECT's column order (a JSON map sorts its keys).
            let text =
                |v: &serde_json::Value| serde_json::to_string(v).map_err(|e| CliError::Failure(e.into()));
            let keys: Vec<String> = keys
                .iter()
                .map(|k| text(&k.as_str().into()))
                .collect::<Result<_, _>>()?;
            let mut objects = Vec::with_capacity(rows.len());
            for r in &rows {
                let fields: Vec<String> = keys
                    .iter()
                    .zip(r)
                    .map(|(k, c)| Ok(format!("    {k}: {}", text(&cell_json(c))?)))
                    .collect::<Result<_, CliError>>()?;
                objects.push(if fields.is_empty() {
                    "  {}".to_string()
                } else {
                    format!("  {{\n{}\n  }}", fields.join(",\n"))
                });
            }
            out = if objects.is_empty() {
                "[]\n".to_string()
            } else {
                format!("[\n{}\n]\n", objects.join(",\n"))
            };
        }
        Format::Csv => {
            out.push_str(&names.iter().map(|n| csv_field(n)).collect::<Vec<_>>().join(","));
            out.push('\n');
            for r in &rows {
                out.push_str(
                    &r.iter()
                        // NULL is an empty field, as `sqlite3 -csv` and `export` write it.
                        .map(|c| match c {
                            Cell::Null => String::new(),
                            c => csv_field(&cell_text(c)),
                        })
                        .collect::<Vec<_>>()
                        .join(","),
                );
                out.push('\n');
            }
        }
        Format::Table => {
            let cut = |s: String| -> String {
                if s.chars().count() > TABLE_CELL {
                    let mut t: String = s.chars().take(TABLE_CELL - 1).collect();
                    t.push('…');
                    t
                } else {
                    s
                }
            };
            let cells: Vec<Vec<String>> = rows
                .iter()
                .map(|r| r.iter().map(|c| cut(cell_text(c))).collect())
                .collect();
            let mut width: Vec<usize> = names.iter().map(|n| n.chars().count()).collect();
            for r in &cells {
                for (w, c) in width.iter_mut().zip(r) {
                    *w = (*w).max(c.chars().count());
                }
            }
            let line = |items: &[String]| -> String {
                items
                    .iter()
                    .zip(&width)
                    .map(|(s, w)| format!("{s:<w$}", w = *w))
                    .collect::<Vec<_>>()
                    .join("  ")
                    .trim_end()
                    .to_string()
            };
            out.push_str(&line(&names));
            out.push('\n');
            out.push_str(&line(&width.iter().map(|w| "-".repeat(*w)).collect::<Vec<_>>()));
            out.push('\n');
            for r in &cells {
                out.push_str(&line(r));
                out.push('\n');
            }
            out.push_str(&format!(
                "({} row{})\n",
                rows.len(),
                if rows.len() == 1 { "" } else { "s" }
            ));
        }
    }
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    match stdout.write_all(out.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other.map_err(|e| CliError::Failure(e.into())),
    }
}
