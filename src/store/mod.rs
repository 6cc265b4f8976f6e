//! The store: one SQLite file that is the whole state of a run and its checkpoint.
//!
//! The only module that knows SQL. Every state change is one `BEGIN IMMEDIATE` transaction (in WAL
//! mode a deferred transaction that reads then writes fails at once with SQLITE_BUSY). The queue
//! is a list of claims with leases, so a later backend can share it between machines; today a
//! store has one runner at a time, guarded by the `lease` row.

mod schema;

pub use schema::{APPLICATION_ID, SCHEMA_VERSION};

use crate::job::Job;
use rusqlite::{params, Connection, OpenFlags, OptionalExtension, TransactionBehavior};
use std::path::{Path, PathBuf};

/// What can go wrong with a store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{0}: no such store (create one with `hydra-batch init`)")]
    Missing(PathBuf),
    #[error("{0}: already exists; init refuses to overwrite a store (choose another --db or delete it)")]
    Exists(PathBuf),
    #[error("{0}: not a hydra-batch store ({1})")]
    NotOurs(PathBuf, String),
    #[error("{0}: cannot create a store there: {1} is not an existing directory (create it first)")]
    NoDirectory(PathBuf, PathBuf),
    #[error("{0}: the store or its directory is read-only for this user; run and resume write to it (status, sql, report and export only read)")]
    ReadOnly(PathBuf),
    #[error("{path}: store schema version {found} is newer than this program supports ({supported}); use a newer hydra-batch")]
    Newer {
        path: PathBuf,
        found: i64,
        supported: i64,
    },
    #[error("{path}: the store is being run by {owner} (pid {pid} on {host}, lease valid for {seconds:.0} s more); a second run is refused")]
    Leased {
        path: PathBuf,
        owner: String,
        host: String,
        pid: i64,
        seconds: f64,
    },
    #[error("{path}: lost the lease to {owner}; stopping without writing")]
    LeaseLost { path: PathBuf, owner: String },
    #[error("{path}: pragma {pragma} is {found:?} after setting it to {wanted:?}")]
    Pragma {
        path: PathBuf,
        pragma: &'static str,
        wanted: String,
        found: String,
    },
    /// The stored job is missing or does not read as a job (edited by hand, or written by
    /// another program): bad input, like a wrong job file.
    #[error("{path}: {message}")]
    Job { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Sqlite { path: PathBuf, source: rusqlite::Error },
}

pub type Result<T> = std::result::Result<T, StoreError>;

impl StoreError {
    /// The same error about another path (init works on a temporary file, the user named another).
    pub fn at(self, to: &Path) -> Self {
        let to = to.to_path_buf();
        match self {
            StoreError::Missing(_) => StoreError::Missing(to),
            StoreError::Exists(_) => StoreError::Exists(to),
            StoreError::NotOurs(_, m) => StoreError::NotOurs(to, m),
            StoreError::ReadOnly(_) => StoreError::ReadOnly(to),
            StoreError::Newer { found, supported, .. } => StoreError::Newer {
                path: to,
                found,
                supported,
            },
            StoreError::Pragma {
                pragma,
                wanted,
                found,
                ..
            } => StoreError::Pragma {
                path: to,
                pragma,
                wanted,
                found,
            },
            StoreError::Job { message, .. } => StoreError::Job { path: to, message },
            StoreError::Invalid { message, .. } => StoreError::Invalid { path: to, message },
            StoreError::Sqlite { source, .. } => StoreError::Sqlite { path: to, source },
            other => other,
        }
    }
}

/// A minimum or saddle as the identity rule needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct KnownState {
    pub id: i64,
    pub energy: f64,
    pub coords: Vec<f64>,
    pub rattlers: Vec<bool>,
}

/// A minimum row.
#[derive(Debug, Clone, PartialEq)]
pub struct MinimumRow {
    pub id: i64,
    pub energy: f64,
    pub coords: Vec<f64>,
    pub label: String,
    pub max_force: f64,
    pub rattlers: Vec<usize>,
    pub contacts: usize,
    pub min_eigenvalue: Option<f64>,
    pub source: &'static str,
    pub parent: Option<i64>,
    pub depth: i64,
    /// The draw index of a minimum from a random start (random sampling), else None.
    pub sample: Option<u64>,
    /// Put it on the to-explore list.
    pub queue: bool,
}

/// A saddle row.
#[derive(Debug, Clone, PartialEq)]
pub struct SaddleRow {
    pub id: i64,
    pub energy: f64,
    pub coords: Vec<f64>,
    pub max_force: f64,
    pub hessian_index: usize,
    pub negative_eigenvalue: f64,
    pub index_reference: Option<usize>,
    pub rattlers: Vec<usize>,
    pub minimum: i64,
    pub string_index: u64,
}

/// An edge row.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeRow {
    pub id: i64,
    pub from_minimum: i64,
    pub saddle: i64,
    pub to_minimum: i64,
    pub barrier_forward: f64,
    pub barrier_backward: f64,
    pub near_is_start: bool,
    pub far_converged: bool,
    pub one_transition_cuts: u64,
    pub descent_iterations: u64,
    pub descent_force_evals: u64,
    /// Hessians of both descents (the stiff integrator's and the Newton polishes'); None for an
    /// edge stored before schema 4.
    pub descent_hessian_evals: Option<u64>,
    pub path: Vec<Vec<f64>>,
    pub path_energies: Vec<f64>,
}

/// The string attempts of one outcome, summed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OutcomeRow {
    pub outcome: String,
    pub strings: i64,
    pub force_evals: i64,
    pub hessian_evals: i64,
    pub seconds: f64,
}

/// A string attempt row.
#[derive(Debug, Clone, PartialEq)]
pub struct AttemptRow {
    pub string_index: u64,
    pub seed: u64,
    pub kick_disk: usize,
    pub kick_theta: f64,
    pub outcome: &'static str,
    pub iterations: u64,
    pub force_evals: u64,
    pub hessian_evals: u64,
    pub truncations: u64,
    pub seconds: f64,
    pub index_reference: Option<usize>,
    pub hessian_index: Option<usize>,
    pub stationary_energy: Option<f64>,
    pub saddle: Option<i64>,
    pub new_saddle: bool,
}

/// Everything the exploration of one minimum produced: committed in one transaction.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Exploration {
    pub minimum: i64,
    pub attempts: Vec<AttemptRow>,
    pub saddles: Vec<SaddleRow>,
    pub minima: Vec<MinimumRow>,
    pub edges: Vec<EdgeRow>,
    pub seconds: f64,
}

impl Exploration {
    /// The first non-finite number about to be stored, if any (SQLite would store NaN as NULL).
    pub fn non_finite(&self) -> Option<String> {
        let bad = |v: &f64| !v.is_finite();
        for m in &self.minima {
            if bad(&m.energy) || bad(&m.max_force) || m.coords.iter().any(bad) {
                return Some(format!("value in minimum {}", m.id));
            }
        }
        for sd in &self.saddles {
            if bad(&sd.energy)
                || bad(&sd.max_force)
                || bad(&sd.negative_eigenvalue)
                || sd.coords.iter().any(bad)
            {
                return Some(format!("value in saddle {}", sd.id));
            }
        }
        for d in &self.edges {
            if bad(&d.barrier_forward) || bad(&d.barrier_backward) || d.path_energies.iter().any(bad) {
                return Some(format!("value in edge {}", d.id));
            }
        }
        None
    }
}

/// Who holds a lease.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaseOwner {
    pub owner: String,
    pub host: String,
    pub pid: i64,
}

impl LeaseOwner {
    /// This process.
    pub fn this_process() -> Self {
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .or_else(|_| std::fs::read_to_string("/etc/hostname"))
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "unknown-host".into());
        let pid = std::process::id() as i64;
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        Self {
            owner: format!("{host}:{pid}:{nanos:x}"),
            host,
            pid,
        }
    }

    /// Whether a process holding a lease is certainly gone: same host, and no such pid.
    fn is_dead(host: &str, pid: i64) -> bool {
        let here = Self::this_process();
        host == here.host && pid != here.pid && !Path::new(&format!("/proc/{pid}")).exists()
    }
}

/// Seconds since the Unix epoch.
pub fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Counts for `status` and the runner.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Counts {
    pub minima: i64,
    pub jammed: i64,
    pub floppy: i64,
    pub unstable: i64,
    pub saddles: i64,
    pub edges: i64,
    pub explored: i64,
    pub queued: i64,
    pub claimed: i64,
    pub attempts: i64,
    pub force_evals: i64,
    pub explore_seconds: f64,
    pub outcomes: Vec<(String, i64)>,
}

/// A row of the runs table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunRow {
    pub id: i64,
    pub command: String,
    pub started_at: String,
    pub stopped_at: Option<String>,
    pub stop_reason: Option<String>,
    pub workers: Option<i64>,
}

/// A value of a query result.
pub type Cell = rusqlite::types::Value;

pub struct Store {
    conn: Connection,
    path: PathBuf,
}

fn json_vec<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("numbers encode")
}

/// SQLite's failure when it may not write the store or create a file beside it.
fn write_refused(e: &StoreError) -> bool {
    matches!(e, StoreError::Sqlite {
        source: rusqlite::Error::SqliteFailure(f, _),
        ..
    } if matches!(f.code, rusqlite::ErrorCode::ReadOnly | rusqlite::ErrorCode::CannotOpen))
}

/// Whether this user may read the file at all (if not, SQLite's own error says so).
fn readable(path: &Path) -> bool {
    std::fs::File::open(path).is_ok()
}

/// The `-wal` file beside a store.
fn wal_of(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push("-wal");
    PathBuf::from(name)
}

/// An absolute path as the path of a `file:` URI: bytes other than unreserved characters and `/`
/// percent-encoded (so that `?`, `#` and `%` in a name are not read as URI syntax).
fn uri_path(path: &Path) -> String {
    #[cfg(unix)]
    let bytes = std::os::unix::ffi::OsStrExt::as_bytes(path.as_os_str()).to_vec();
    #[cfg(not(unix))]
    let bytes = path.to_string_lossy().replace('\\', "/").into_bytes();
    let mut out = String::new();
    for &b in &bytes {
        if b.is_ascii_alphanumeric() || b"/-_.~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

fn log10(v: f64) -> Option<f64> {
    (v > 0.0 && v.is_finite()).then(|| v.log10())
}

impl Store {
    fn err(&self) -> impl Fn(rusqlite::Error) -> StoreError + '_ {
        |source| StoreError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Create a new store for `job` at `path`; refuses an existing file. `init` writes the start
    /// minimum through [`Store::insert_start`] before the file is moved into place, so a failed
    /// init leaves nothing behind.
    pub fn create(path: &Path, job: &Job, job_text: &str) -> Result<Store> {
        if path.exists() {
            return Err(StoreError::Exists(path.to_path_buf()));
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE
                | OpenFlags::SQLITE_OPEN_CREATE
                | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|source| StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        })?;
        let mut store = Store {
            conn,
            path: path.to_path_buf(),
        };
        store.configure()?;
        schema::migrate(&mut store.conn, &store.path, true)?;
        let resolved = serde_json::to_string_pretty(job).expect("job encodes");
        store
            .conn
            .execute(
                "INSERT INTO job (id, name, job_file, resolved, seed, created_at, program_version)
                 VALUES (1, ?1, ?2, ?3, ?4, strftime('%Y-%m-%dT%H:%M:%fZ', 'now'), ?5)",
                params![
                    job.name,
                    job_text,
                    resolved,
                    job.seed as i64,
                    env!("CARGO_PKG_VERSION")
                ],
            )
            .map_err(store.err())?;
        Ok(store)
    }

    /// Open an existing store for writing, migrating it to this program's schema; refused when
    /// the file may not be written (SQLite would open it read-only and fail at the first write).
    pub fn open(path: &Path) -> Result<Store> {
        let flags = OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        // In a directory this user may not write, SQLite cannot create the -shm file and fails
        // at the first read; a file it may read but not write, it opens read-only.
        let mut store = match Self::open_with(path, flags) {
            Err(e) if write_refused(&e) && readable(path) => {
                return Err(StoreError::ReadOnly(path.to_path_buf()))
            }
            other => other?,
        };
        if store
            .conn
            .is_readonly(rusqlite::DatabaseName::Main)
            .map_err(store.err())?
        {
            return Err(StoreError::ReadOnly(path.to_path_buf()));
        }
        store.configure()?;
        schema::migrate(&mut store.conn, &store.path, false)?;
        Ok(store)
    }

    /// Open an existing store for reading only (`status`, `sql`, reports): never writes.
    ///
    /// A WAL reader needs the `-shm` file, which SQLite creates beside the store: in a directory
    /// we may not write (a shared results directory) that fails. The store is then opened as
    /// immutable, provided that no `-wal` file is beside the file (through symbolic links): every
    /// commit is then in the main file, so the reader sees all of it. (Such a reader takes no
    /// locks: a run started meanwhile by a user who may write there could change pages under it.)
    pub fn open_read_only(path: &Path) -> Result<Store> {
        let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let store = match Self::open_with(path, flags) {
            Err(e) if write_refused(&e) && readable(path) => {
                // The -wal file is beside the file itself, not beside a symbolic link to it. If
                // the immutable open fails too, the first error is the one to report.
                match path.canonicalize() {
                    Ok(file) if !wal_of(&file).exists() => {
                        Self::open_immutable(path, &file, flags).map_err(|_| e)?
                    }
                    _ => return Err(e),
                }
            }
            other => other?,
        };
        store
            .conn
            .busy_timeout(std::time::Duration::from_secs(10))
            .map_err(store.err())?;
        schema::check(&store.conn, &store.path)?;
        store
            .conn
            .pragma_update(None, "query_only", true)
            .map_err(store.err())?;
        Ok(store)
    }

    /// [`Self::open_with`] through a `file:` URI with `immutable=1` (see [`Self::open_read_only`]).
    /// `file` is `path` made absolute, with symbolic links resolved.
    fn open_immutable(path: &Path, file: &Path, flags: OpenFlags) -> Result<Store> {
        let uri = format!("file:{}?immutable=1", uri_path(file));
        Self::connect(path, &uri, flags | OpenFlags::SQLITE_OPEN_URI)
    }

    fn open_with(path: &Path, flags: OpenFlags) -> Result<Store> {
        if !path.exists() {
            return Err(StoreError::Missing(path.to_path_buf()));
        }
        if path.is_dir() {
            return Err(StoreError::NotOurs(
                path.to_path_buf(),
                "it is a directory".into(),
            ));
        }
        Self::connect(path, path, flags)
    }

    /// Open `target` (the store's path, or a URI naming it) as the store at `path`, and check
    /// that it is ours.
    fn connect(path: &Path, target: impl AsRef<Path>, flags: OpenFlags) -> Result<Store> {
        let conn = Connection::open_with_flags(target, flags).map_err(|source| StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        })?;
        let store = Store {
            conn,
            path: path.to_path_buf(),
        };
        // A file that is not SQLite fails here, on the first read.
        schema::check(&store.conn, &store.path)?;
        Ok(store)
    }

    /// WAL, full sync, foreign keys, a busy timeout; each pragma read back.
    fn configure(&mut self) -> Result<()> {
        self.conn
            .busy_timeout(std::time::Duration::from_secs(10))
            .map_err(self.err())?;
        let checks: [(&'static str, &str, &str); 3] = [
            ("journal_mode", "wal", "wal"),
            ("synchronous", "FULL", "2"),
            ("foreign_keys", "ON", "1"),
        ];
        for (pragma, value, expect) in checks {
            self.conn.pragma_update(None, pragma, value).map_err(self.err())?;
            let found: String = self
                .conn
                .pragma_query_value(None, pragma, |r| r.get::<_, rusqlite::types::Value>(0))
                .map(|v| match v {
                    rusqlite::types::Value::Integer(i) => i.to_string(),
                    rusqlite::types::Value::Text(t) => t.to_lowercase(),
                    other => format!("{other:?}"),
                })
                .map_err(self.err())?;
            if found != expect {
                return Err(StoreError::Pragma {
                    path: self.path.clone(),
                    pragma,
                    wanted: value.into(),
                    found,
                });
            }
        }
        Ok(())
    }

    /// Close the store (checkpointing the WAL).
    pub fn close(self) -> Result<()> {
        let path = self.path.clone();
        self.conn
            .close()
            .map_err(|(_, source)| StoreError::Sqlite { path, source })
    }

    /// The resolved job.
    pub fn job(&self) -> Result<Job> {
        let bad = |message: String| StoreError::Job {
            path: self.path.clone(),
            message,
        };
        use rusqlite::types::Value;
        // Read as any value: a `resolved` that is not text (a blob written by hand) is a bad job,
        // not an SQLite failure.
        let value: Value = self
            .conn
            .query_row("SELECT resolved FROM job WHERE id = 1", [], |r| r.get(0))
            .optional()
            .map_err(self.err())?
            .ok_or_else(|| bad("the store has no job".into()))?;
        let text = match value {
            Value::Text(text) => text,
            Value::Null => return Err(bad("the stored job is NULL".into())),
            Value::Integer(_) | Value::Real(_) => {
                return Err(bad("the stored job is a number, not JSON text".into()))
            }
            Value::Blob(_) => return Err(bad("the stored job is a blob, not JSON text".into())),
        };
        serde_json::from_str(&text).map_err(|e| bad(format!("the stored job does not parse: {e}")))
    }

    /// The job file as given at init.
    pub fn job_file(&self) -> Result<String> {
        self.conn
            .query_row("SELECT job_file FROM job WHERE id = 1", [], |r| r.get(0))
            .map_err(self.err())
    }

    /// Insert the start minima (depth 0) in one transaction, queued as their rows say.
    pub fn insert_start(&mut self, minima: &[MinimumRow]) -> Result<()> {
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(|source| StoreError::Sqlite {
                path: self.path.clone(),
                source,
            })?;
        for m in minima {
            insert_minimum(&tx, m).map_err(|source| StoreError::Sqlite {
                path: self.path.clone(),
                source,
            })?;
        }
        tx.commit().map_err(|source| StoreError::Sqlite {
            path: self.path.clone(),
            source,
        })
    }

    /// Start a run: take the lease (refused while another live process holds it), record the run.
    pub fn begin_run(&mut self, who: &LeaseOwner, command: &str, workers: usize, ttl: f64) -> Result<i64> {
        let path = self.path.clone();
        let e = |source| StoreError::Sqlite {
            path: path.clone(),
            source,
        };
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(e)?;
        let held: Option<(String, String, i64, f64)> = tx
            .query_row(
                "SELECT owner, host, pid, expires_at FROM lease WHERE id = 1",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)),
            )
            .optional()
            .map_err(e)?;
        let t = now();
        if let Some((owner, host, pid, expires)) = held {
            if expires > t && !LeaseOwner::is_dead(&host, pid) {
                return Err(StoreError::Leased {
                    path: self.path.clone(),
                    owner,
                    host,
                    pid,
                    seconds: expires - t,
                });
            }
        }
        tx.execute(
            "INSERT INTO runs (command, program_version, workers, host, pid, started_at)
             VALUES (?1, ?2, ?3, ?4, ?5, strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))",
            params![
                command,
                env!("CARGO_PKG_VERSION"),
                workers as i64,
                who.host,
                who.pid
            ],
        )
        .map_err(e)?;
        let run = tx.last_insert_rowid();
        tx.execute(
            "INSERT INTO lease (id, owner, host, pid, run, expires_at) VALUES (1, ?1, ?2, ?3, ?4, ?5)
             ON CONFLICT(id) DO UPDATE SET owner = excluded.owner, host = excluded.host,
                 pid = excluded.pid, run = excluded.run, expires_at = excluded.expires_at",
            params![who.owner, who.host, who.pid, run, t + ttl],
        )
        .map_err(e)?;
        // Claims left by a runner that stopped without committing go back on the queue.
        tx.execute(
            "UPDATE queue SET state = 'queued', claimed_by = NULL, lease_expires = NULL WHERE state = 'claimed'",
            [],
        )
        .map_err(e)?;
        tx.commit().map_err(e)?;
        Ok(run)
    }

    /// Extend the lease; fails if another runner has taken it.
    pub fn renew_lease(&mut self, who: &LeaseOwner, ttl: f64) -> Result<()> {
        let n = self
            .conn
            .execute(
                "UPDATE lease SET expires_at = ?1 WHERE id = 1 AND owner = ?2",
                params![now() + ttl, who.owner],
            )
            .map_err(self.err())?;
        if n == 1 {
            Ok(())
        } else {
            Err(self.lease_lost())
        }
    }

    fn lease_lost(&self) -> StoreError {
        let owner = self
            .conn
            .query_row("SELECT owner FROM lease WHERE id = 1", [], |r| r.get(0))
            .unwrap_or_else(|_| "nobody".to_string());
        StoreError::LeaseLost {
            path: self.path.clone(),
            owner,
        }
    }

    /// End a run: record why, release the lease and the claims.
    pub fn end_run(&mut self, who: &LeaseOwner, run: i64, reason: &str) -> Result<()> {
        let path = self.path.clone();
        let e = |source| StoreError::Sqlite {
            path: path.clone(),
            source,
        };
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(e)?;
        tx.execute(
            "UPDATE runs SET stopped_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now'), stop_reason = ?2 WHERE id = ?1",
            params![run, reason],
        )
        .map_err(e)?;
        tx.execute(
            "UPDATE queue SET state = 'queued', claimed_by = NULL, lease_expires = NULL
             WHERE state = 'claimed' AND claimed_by = ?1",
            params![who.owner],
        )
        .map_err(e)?;
        tx.execute(
            "DELETE FROM lease WHERE id = 1 AND owner = ?1",
            params![who.owner],
        )
        .map_err(e)?;
        tx.commit().map_err(e)
    }

    /// Claim the first queued minimum with id above `after` (queue order is id order, which is
    /// breadth-first order). Returns its id and coordinates.
    pub fn claim_next(&mut self, who: &LeaseOwner, after: i64, ttl: f64) -> Result<Option<(i64, Vec<f64>)>> {
        let path = self.path.clone();
        let e = |source| StoreError::Sqlite {
            path: path.clone(),
            source,
        };
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(e)?;
        let next: Option<(i64, String)> = tx
            .query_row(
                "SELECT q.minimum, m.coords FROM queue q JOIN minima m ON m.id = q.minimum
                 WHERE q.state = 'queued' AND q.minimum > ?1 ORDER BY q.minimum LIMIT 1",
                params![after],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .map_err(e)?;
        let Some((id, coords)) = next else {
            return Ok(None);
        };
        tx.execute(
            "UPDATE queue SET state = 'claimed', claimed_by = ?2, lease_expires = ?3 WHERE minimum = ?1",
            params![id, who.owner, now() + ttl],
        )
        .map_err(e)?;
        tx.commit().map_err(e)?;
        let coords = serde_json::from_str(&coords).map_err(|err| StoreError::Invalid {
            path: self.path.clone(),
            message: format!("minimum {id}: coords do not parse: {err}"),
        })?;
        Ok(Some((id, coords)))
    }

    fn known(&self, table: &str) -> Result<Vec<KnownState>> {
        let mut stmt = self
            .conn
            .prepare(&format!(
                "SELECT id, energy, coords, rattlers FROM {table} ORDER BY id"
            ))
            .map_err(self.err())?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, f64>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(self.err())?;
        let mut out = Vec::new();
        for row in rows {
            let (id, energy, coords, rattlers) = row.map_err(self.err())?;
            let coords: Vec<f64> = serde_json::from_str(&coords).map_err(|err| StoreError::Invalid {
                path: self.path.clone(),
                message: format!("{table} {id}: coords do not parse: {err}"),
            })?;
            let list: Vec<usize> = serde_json::from_str(&rattlers).map_err(|err| StoreError::Invalid {
                path: self.path.clone(),
                message: format!("{table} {id}: rattlers do not parse: {err}"),
            })?;
            let mut mask = vec![false; coords.len() / 2];
            for i in list {
                if i < mask.len() {
                    mask[i] = true;
                }
            }
            out.push(KnownState {
                id,
                energy,
                coords,
                rattlers: mask,
            });
        }
        Ok(out)
    }

    /// All minima, for the identity rule.
    pub fn known_minima(&self) -> Result<Vec<KnownState>> {
        self.known("minima")
    }

    /// All saddles, for the identity rule.
    pub fn known_saddles(&self) -> Result<Vec<KnownState>> {
        self.known("saddles")
    }

    /// Energy and depth of a minimum.
    pub fn minimum_energy_depth(&self, id: i64) -> Result<(f64, i64)> {
        self.conn
            .query_row(
                "SELECT energy, depth FROM minima WHERE id = ?1",
                params![id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .map_err(self.err())
    }

    /// The largest ids in use: (minima, saddles, edges).
    pub fn max_ids(&self) -> Result<(i64, i64, i64)> {
        self.conn
            .query_row(
                "SELECT (SELECT COALESCE(MAX(id), 0) FROM minima), (SELECT COALESCE(MAX(id), 0) FROM saddles),
                        (SELECT COALESCE(MAX(id), 0) FROM edges)",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .map_err(self.err())
    }

    /// Commit everything one minimum's exploration produced, in one transaction, if this runner
    /// still holds the lease and the claim; the same transaction extends the lease by `ttl`.
    pub fn commit_exploration(
        &mut self,
        who: &LeaseOwner,
        run: i64,
        ttl: f64,
        x: &Exploration,
    ) -> Result<()> {
        if let Some(what) = x.non_finite() {
            return Err(StoreError::Invalid {
                path: self.path.clone(),
                message: format!("minimum {}: refusing to store a non-finite {what}", x.minimum),
            });
        }
        let path = self.path.clone();
        let e = |source| StoreError::Sqlite {
            path: path.clone(),
            source,
        };
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(e)?;
        let lease: Option<String> = tx
            .query_row("SELECT owner FROM lease WHERE id = 1", [], |r| r.get(0))
            .optional()
            .map_err(e)?;
        let claim: Option<(String, Option<String>)> = tx
            .query_row(
                "SELECT state, claimed_by FROM queue WHERE minimum = ?1",
                params![x.minimum],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .map_err(e)?;
        if lease.as_deref() != Some(who.owner.as_str())
            || claim != Some(("claimed".into(), Some(who.owner.clone())))
        {
            drop(tx);
            return Err(self.lease_lost());
        }
        for m in &x.minima {
            insert_minimum(&tx, m).map_err(e)?;
        }
        {
            let mut st = tx
                .prepare_cached(
                    "INSERT INTO saddles (id, energy, coords, max_force, hessian_index, negative_eigenvalue,
                         index_reference, rattlers, n_rattlers, minimum, string_index, log10_energy)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)",
                )
                .map_err(e)?;
            for s in &x.saddles {
                st.execute(params![
                    s.id,
                    s.energy,
                    json_vec(&s.coords),
                    s.max_force,
                    s.hessian_index as i64,
                    s.negative_eigenvalue,
                    s.index_reference.map(|v| v as i64),
                    json_vec(&s.rattlers),
                    s.rattlers.len() as i64,
                    s.minimum,
                    s.string_index as i64,
                    log10(s.energy),
                ])
                .map_err(e)?;
            }
        }
        {
            let mut st = tx
                .prepare_cached(
                    "INSERT INTO edges (id, from_minimum, saddle, to_minimum, barrier_forward, barrier_backward,
                         near_is_start, far_converged, one_transition_cuts, descent_iterations,
                         descent_force_evals, path, path_energies, log10_barrier_forward, log10_barrier_backward,
                         descent_hessian_evals)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16)",
                )
                .map_err(e)?;
            for d in &x.edges {
                st.execute(params![
                    d.id,
                    d.from_minimum,
                    d.saddle,
                    d.to_minimum,
                    d.barrier_forward,
                    d.barrier_backward,
                    d.near_is_start,
                    d.far_converged,
                    d.one_transition_cuts as i64,
                    d.descent_iterations as i64,
                    d.descent_force_evals as i64,
                    json_vec(&d.path),
                    json_vec(&d.path_energies),
                    log10(d.barrier_forward),
                    log10(d.barrier_backward),
                    d.descent_hessian_evals.map(|v| v as i64),
                ])
                .map_err(e)?;
            }
        }
        {
            let mut st = tx
                .prepare_cached(
                    "INSERT INTO string_attempts (minimum, string_index, seed, kick_disk, kick_theta, outcome,
                         iterations, force_evals, hessian_evals, truncations, seconds, index_reference,
                         hessian_index, stationary_energy, saddle, new_saddle)
                     VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16)",
                )
                .map_err(e)?;
            for a in &x.attempts {
                st.execute(params![
                    x.minimum,
                    a.string_index as i64,
                    a.seed as i64,
                    a.kick_disk as i64,
                    a.kick_theta,
                    a.outcome,
                    a.iterations as i64,
                    a.force_evals as i64,
                    a.hessian_evals as i64,
                    a.truncations as i64,
                    a.seconds,
                    a.index_reference.map(|v| v as i64),
                    a.hessian_index.map(|v| v as i64),
                    a.stationary_energy,
                    a.saddle,
                    a.new_saddle,
                ])
                .map_err(e)?;
            }
        }
        tx.execute(
            "UPDATE lease SET expires_at = ?1 WHERE id = 1",
            params![now() + ttl],
        )
        .map_err(e)?;
        tx.execute(
            "UPDATE queue SET state = 'explored', claimed_by = NULL, lease_expires = NULL, run = ?2,
                 seconds = ?3, explored_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
             WHERE minimum = ?1",
            params![x.minimum, run, x.seconds],
        )
        .map_err(e)?;
        tx.commit().map_err(e)
    }

    /// Counts of everything, for `status`.
    pub fn counts(&self) -> Result<Counts> {
        let c = &self.conn;
        let one = |sql: &str| -> Result<i64> { c.query_row(sql, [], |r| r.get(0)).map_err(self.err()) };
        let mut counts = Counts {
            minima: one("SELECT COUNT(*) FROM minima")?,
            jammed: one("SELECT COUNT(*) FROM minima WHERE label = 'jammed'")?,
            floppy: one("SELECT COUNT(*) FROM minima WHERE label = 'floppy'")?,
            unstable: one("SELECT COUNT(*) FROM minima WHERE label = 'unstable'")?,
            saddles: one("SELECT COUNT(*) FROM saddles")?,
            edges: one("SELECT COUNT(*) FROM edges")?,
            explored: one("SELECT COUNT(*) FROM queue WHERE state = 'explored'")?,
            queued: one("SELECT COUNT(*) FROM queue WHERE state = 'queued'")?,
            claimed: one("SELECT COUNT(*) FROM queue WHERE state = 'claimed'")?,
            attempts: one("SELECT COUNT(*) FROM string_attempts")?,
            force_evals: one(
                "SELECT COALESCE((SELECT SUM(force_evals) FROM string_attempts), 0)
                      + COALESCE((SELECT SUM(descent_force_evals) FROM edges), 0)",
            )?,
            explore_seconds: c
                .query_row(
                    "SELECT COALESCE(SUM(seconds), 0.0) FROM queue WHERE state = 'explored'",
                    [],
                    |r| r.get(0),
                )
                .map_err(self.err())?,
            outcomes: Vec::new(),
        };
        let mut st = c
            .prepare("SELECT outcome, COUNT(*) FROM string_attempts GROUP BY outcome ORDER BY COUNT(*) DESC, outcome")
            .map_err(self.err())?;
        let rows = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(self.err())?;
        for row in rows {
            counts.outcomes.push(row.map_err(self.err())?);
        }
        Ok(counts)
    }

    /// The lease of a runner that is alive: not expired, and not held by a process that is gone.
    pub fn live_lease(&self) -> Result<Option<(String, String, i64, f64)>> {
        Ok(self
            .lease()?
            .filter(|l| l.3 > 0.0 && !LeaseOwner::is_dead(&l.1, l.2)))
    }

    /// The lease, if any: (owner, host, pid, seconds left).
    pub fn lease(&self) -> Result<Option<(String, String, i64, f64)>> {
        self.conn
            .query_row(
                "SELECT owner, host, pid, expires_at FROM lease WHERE id = 1",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get::<_, f64>(3)? - now())),
            )
            .optional()
            .map_err(self.err())
    }

    /// The runs, oldest first.
    pub fn runs(&self) -> Result<Vec<RunRow>> {
        let mut st = self
            .conn
            .prepare("SELECT id, command, started_at, stopped_at, stop_reason, workers FROM runs ORDER BY id")
            .map_err(self.err())?;
        let rows = st
            .query_map([], |r| {
                Ok(RunRow {
                    id: r.get(0)?,
                    command: r.get(1)?,
                    started_at: r.get(2)?,
                    stopped_at: r.get(3)?,
                    stop_reason: r.get(4)?,
                    workers: r.get(5)?,
                })
            })
            .map_err(self.err())?;
        rows.collect::<std::result::Result<_, _>>().map_err(self.err())
    }

    /// The store's schema version (`PRAGMA user_version`; older than [`SCHEMA_VERSION`] until a
    /// writing command migrates it).
    pub fn schema_version(&self) -> Result<i64> {
        self.conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(self.err())
    }

    /// Run a read-only query: column names and rows. Statements that write are refused.
    pub fn query(&self, sql: &str) -> Result<(Vec<String>, Vec<Vec<Cell>>)> {
        let invalid = |message: &str| StoreError::Invalid {
            path: self.path.clone(),
            message: message.into(),
        };
        let mut batch = rusqlite::Batch::new(&self.conn, sql);
        let mut statements = 0;
        while batch.next().map_err(self.err())?.is_some() {
            statements += 1;
        }
        match statements {
            0 => return Err(invalid("the query is empty")),
            1 => {}
            _ => return Err(invalid("give one statement at a time")),
        }
        let mut st = self.conn.prepare(sql).map_err(self.err())?;
        if !st.readonly() {
            return Err(invalid(
                "only read-only statements are allowed (SELECT, WITH ..., PRAGMA reads)",
            ));
        }
        let names: Vec<String> = st.column_names().iter().map(|s| s.to_string()).collect();
        let n = names.len();
        let rows = st
            .query_map([], |r| {
                (0..n)
                    .map(|i| r.get::<_, Cell>(i))
                    .collect::<std::result::Result<Vec<_>, _>>()
            })
            .map_err(self.err())?;
        let rows = rows
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(self.err())?;
        Ok((names, rows))
    }

    /// `PRAGMA integrity_check`: "ok" when sound.
    pub fn integrity_check(&self) -> Result<String> {
        self.conn
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))
            .map_err(self.err())
    }

    // --- report queries ---
    // Read-only queries for `report` and `export` (src/report/); nothing in this block writes.

    /// Parse a JSON column of one row, with a message naming the row.
    fn report_json<T: serde::de::DeserializeOwned>(&self, what: &str, id: i64, text: &str) -> Result<T> {
        serde_json::from_str(text).map_err(|err| StoreError::Invalid {
            path: self.path.clone(),
            message: format!("{what} {id}: does not parse: {err}"),
        })
    }

    /// `select` (an expression of `column`) if `table` has `column`, else `NULL` (a store opened
    /// read-only is not migrated, so an old one lacks the columns of later schemas).
    fn select_if_present(&self, table: &str, column: &str, select: &'static str) -> Result<&'static str> {
        let has: bool = self
            .conn
            .query_row(
                "SELECT COUNT(*) > 0 FROM pragma_table_info(?1) WHERE name = ?2",
                params![table, column],
                |r| r.get(0),
            )
            .map_err(self.err())?;
        Ok(if has { select } else { "NULL" })
    }

    /// Every minimum in id order. `queue` is true when the minimum is on the to-explore list (in
    /// any state); [`Store::report_queue_states`] gives the state. A store older than schema 3
    /// (opened read-only, so not migrated) has no `sample` column: its minima have none.
    pub fn report_minima(&self) -> Result<Vec<MinimumRow>> {
        let sample = self.select_if_present("minima", "sample", "m.sample")?;
        let mut st = self
            .conn
            .prepare(&format!(
                "SELECT m.id, m.energy, m.label, m.max_force, m.contacts, m.min_eigenvalue, m.source,
                        m.parent, m.depth, q.minimum IS NOT NULL, m.coords, m.rattlers, {sample}
                 FROM minima m LEFT JOIN queue q ON q.minimum = m.id ORDER BY m.id"
            ))
            .map_err(self.err())?;
        let rows = st
            .query_map([], |r| {
                let source: String = r.get(6)?;
                let row = MinimumRow {
                    id: r.get(0)?,
                    energy: r.get(1)?,
                    coords: Vec::new(),
                    label: r.get(2)?,
                    max_force: r.get(3)?,
                    rattlers: Vec::new(),
                    contacts: r.get::<_, i64>(4)?.max(0) as usize,
                    min_eigenvalue: r.get(5)?,
                    source: if source == "start" { "start" } else { "descent" },
                    parent: r.get(7)?,
                    depth: r.get(8)?,
                    sample: r.get::<_, Option<i64>>(12)?.map(|v| v as u64),
                    queue: r.get(9)?,
                };
                Ok((row, r.get::<_, String>(10)?, r.get::<_, String>(11)?))
            })
            .map_err(self.err())?;
        let mut out = Vec::new();
        for row in rows {
            let (mut m, coords, rattlers) = row.map_err(self.err())?;
            m.coords = self.report_json("minimum coords", m.id, &coords)?;
            m.rattlers = self.report_json("minimum rattlers", m.id, &rattlers)?;
            out.push(m);
        }
        Ok(out)
    }

    /// The queue state (queued, claimed, explored) of every minimum on the to-explore list.
    pub fn report_queue_states(&self) -> Result<Vec<(i64, String)>> {
        let mut st = self
            .conn
            .prepare("SELECT minimum, state FROM queue ORDER BY minimum")
            .map_err(self.err())?;
        let rows = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(self.err())?;
        rows.collect::<std::result::Result<_, _>>().map_err(self.err())
    }

    /// Every saddle in id order.
    pub fn report_saddles(&self) -> Result<Vec<SaddleRow>> {
        let mut st = self
            .conn
            .prepare(
                "SELECT id, energy, max_force, hessian_index, negative_eigenvalue, index_reference, minimum,
                        string_index, coords, rattlers
                 FROM saddles ORDER BY id",
            )
            .map_err(self.err())?;
        let rows = st
            .query_map([], |r| {
                let row = SaddleRow {
                    id: r.get(0)?,
                    energy: r.get(1)?,
                    coords: Vec::new(),
                    max_force: r.get(2)?,
                    hessian_index: r.get::<_, i64>(3)?.max(0) as usize,
                    negative_eigenvalue: r.get(4)?,
                    index_reference: r.get::<_, Option<i64>>(5)?.map(|v| v.max(0) as usize),
                    rattlers: Vec::new(),
                    minimum: r.get(6)?,
                    string_index: r.get::<_, i64>(7)?.max(0) as u64,
                };
                Ok((row, r.get::<_, String>(8)?, r.get::<_, String>(9)?))
            })
            .map_err(self.err())?;
        let mut out = Vec::new();
        for row in rows {
            let (mut s, coords, rattlers) = row.map_err(self.err())?;
            s.coords = self.report_json("saddle coords", s.id, &coords)?;
            s.rattlers = self.report_json("saddle rattlers", s.id, &rattlers)?;
            out.push(s);
        }
        Ok(out)
    }

    /// Every edge in id order, with its path energies but without its path images (`path` is
    /// empty: [`Store::report_edge_path`] reads one edge's images). A store older than schema 4
    /// (opened read-only) has no descent Hessians: its edges have none.
    pub fn report_edges(&self) -> Result<Vec<EdgeRow>> {
        let hessians = self.select_if_present("edges", "descent_hessian_evals", "descent_hessian_evals")?;
        let mut st = self
            .conn
            .prepare(&format!(
                "SELECT id, from_minimum, saddle, to_minimum, barrier_forward, barrier_backward, near_is_start,
                        far_converged, one_transition_cuts, descent_iterations, descent_force_evals,
                        path_energies, {hessians}
                 FROM edges ORDER BY id"
            ))
            .map_err(self.err())?;
        let count = |v: i64| v.max(0) as u64;
        let rows = st
            .query_map([], |r| {
                let row = EdgeRow {
                    id: r.get(0)?,
                    from_minimum: r.get(1)?,
                    saddle: r.get(2)?,
                    to_minimum: r.get(3)?,
                    barrier_forward: r.get(4)?,
                    barrier_backward: r.get(5)?,
                    near_is_start: r.get(6)?,
                    far_converged: r.get(7)?,
                    one_transition_cuts: count(r.get(8)?),
                    descent_iterations: count(r.get(9)?),
                    descent_force_evals: count(r.get(10)?),
                    descent_hessian_evals: r.get::<_, Option<i64>>(12)?.map(count),
                    path: Vec::new(),
                    path_energies: Vec::new(),
                };
                Ok((row, r.get::<_, String>(11)?))
            })
            .map_err(self.err())?;
        let mut out = Vec::new();
        for row in rows {
            let (mut e, energies) = row.map_err(self.err())?;
            e.path_energies = self.report_json("edge path_energies", e.id, &energies)?;
            out.push(e);
        }
        Ok(out)
    }

    /// The images of one edge's path, from its from_minimum over the saddle to its to_minimum.
    pub fn report_edge_path(&self, edge: i64) -> Result<Vec<Vec<f64>>> {
        let text: String = self
            .conn
            .query_row("SELECT path FROM edges WHERE id = ?1", params![edge], |r| {
                r.get(0)
            })
            .map_err(self.err())?;
        self.report_json("edge path", edge, &text)
    }

    /// The distinct (minimum, saddle) pairs that string attempts reached: every saddle a minimum's
    /// strings found, new or already known.
    pub fn report_string_saddles(&self) -> Result<Vec<(i64, i64)>> {
        let mut st = self
            .conn
            .prepare(
                "SELECT DISTINCT minimum, saddle FROM string_attempts WHERE saddle IS NOT NULL
                 ORDER BY minimum, saddle",
            )
            .map_err(self.err())?;
        let rows = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(self.err())?;
        rows.collect::<std::result::Result<_, _>>().map_err(self.err())
    }

    /// How every string attempt ended, one row per outcome, most frequent first.
    pub fn report_outcomes(&self) -> Result<Vec<OutcomeRow>> {
        let mut st = self
            .conn
            .prepare(
                "SELECT outcome, COUNT(*), COALESCE(SUM(force_evals), 0), COALESCE(SUM(hessian_evals), 0),
                        COALESCE(SUM(seconds), 0.0)
                 FROM string_attempts GROUP BY outcome ORDER BY COUNT(*) DESC, outcome",
            )
            .map_err(self.err())?;
        let rows = st
            .query_map([], |r| {
                Ok(OutcomeRow {
                    outcome: r.get(0)?,
                    strings: r.get(1)?,
                    force_evals: r.get(2)?,
                    hessian_evals: r.get(3)?,
                    seconds: r.get(4)?,
                })
            })
            .map_err(self.err())?;
        rows.collect::<std::result::Result<_, _>>().map_err(self.err())
    }

    /// Wall-clock seconds of every `run` and `resume` (a run that stopped without recording its
    /// end counts up to its last explored minimum).
    pub fn report_run_seconds(&self) -> Result<f64> {
        self.conn
            .query_row(
                "SELECT COALESCE(SUM((julianday(COALESCE(r.stopped_at,
                        (SELECT MAX(explored_at) FROM queue q WHERE q.run = r.id), r.started_at))
                      - julianday(r.started_at)) * 86400.0), 0.0)
                 FROM runs r WHERE r.command IN ('run', 'resume')",
                [],
                |r| r.get(0),
            )
            .map_err(self.err())
    }
    // --- end of report queries ---
}

fn insert_minimum(tx: &rusqlite::Transaction<'_>, m: &MinimumRow) -> rusqlite::Result<()> {
    tx.prepare_cached(
        "INSERT INTO minima (id, energy, coords, label, max_force, rattlers, n_rattlers, contacts,
             min_eigenvalue, source, parent, depth, log10_energy, sample)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)",
    )?
    .execute(params![
        m.id,
        m.energy,
        json_vec(&m.coords),
        m.label,
        m.max_force,
        json_vec(&m.rattlers),
        m.rattlers.len() as i64,
        m.contacts as i64,
        m.min_eigenvalue,
        m.source,
        m.parent,
        m.depth,
        log10(m.energy),
        m.sample.map(|v| v as i64),
    ])?;
    if m.queue {
        tx.prepare_cached("INSERT INTO queue (minimum, state) VALUES (?1, 'queued')")?
            .execute(params![m.id])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uri_paths_encode_what_a_uri_would_read_as_syntax() {
        assert_eq!(
            uri_path(Path::new("/data/run 1/a?b#c%d/é.db")),
            "/data/run%201/a%3Fb%23c%25d/%C3%A9.db"
        );
        assert_eq!(uri_path(Path::new("/x/y-z_1.~db")), "/x/y-z_1.~db");
        assert_eq!(wal_of(Path::new("/x/s.db")), PathBuf::from("/x/s.db-wal"));
    }
}
