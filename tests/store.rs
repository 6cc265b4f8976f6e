//! Integration tests of the store through the `hydra-batch` binary: a whole job end to end and the
//! invariants of its result, determinism across worker counts, migrations, refusals (each with its
//! exit code, its message and the file left unchanged), the lease against a second runner, and
//! readers during a run.
//!
//! Jobs: tests/data/tiny.json (about 1.5 s), tests/data/small.json (about 5-10 s), jobs/demo.json
//! (behind `#[ignore]`: `cargo test --test store -- --ignored demo`).
//!
//! Tests named `regression_*` guard defects found and fixed in src/ (see each doc comment).
//! `floppy_contacts_stores_the_saddle_once` shows a limitation of model.md's identity rule (copies
//! of a saddle without non-rattlers, differing only in free disks) and the option that avoids it.

use hydra_batch::explore;
use hydra_batch::job::Job;
use hydra_batch::model::{HertzDisks, Landscape};
use hydra_batch::store::{APPLICATION_ID, SCHEMA_VERSION};
use rusqlite::types::Value;
use rusqlite::{Connection, OpenFlags};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime};

const BIN: &str = env!("CARGO_BIN_EXE_hydra-batch");

// ---------------------------------------------------------------------------------------------
// Helpers (tests/resume.rs has its own copy: tests/common is not ours to edit).

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn demo_job() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("jobs/demo.json")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

#[derive(Debug)]
struct Out {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn run_program(program: &str, args: &[&str]) -> Out {
    let out = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("cannot start {program}: {e}"));
    Out {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn hb(args: &[&str]) -> Out {
    run_program(BIN, args)
}

/// Run and require exit code 0.
fn ok(args: &[&str]) -> Out {
    let out = hb(args);
    assert_eq!(
        out.code,
        Some(0),
        "hydra-batch {args:?} failed\nstdout:\n{}\nstderr:\n{}",
        out.stdout,
        out.stderr
    );
    out
}

fn init_store(dir: &Path, job: &Path, name: &str) -> PathBuf {
    let db = dir.join(name);
    let out = ok(&["init", "--job", s(job), "--db", s(&db)]);
    assert!(out.stderr.contains("created"), "{}", out.stderr);
    db
}

/// A child process that is killed (SIGKILL) and reaped if the test panics.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

fn spawn(args: &[&str]) -> Guard {
    Guard(
        Command::new(BIN)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn hydra-batch"),
    )
}

/// Wait for the child's exit code, at most `limit`.
fn wait_for(child: &mut Guard, limit: Duration) -> Option<i32> {
    let t = Instant::now();
    loop {
        if let Some(status) = child.0.try_wait().expect("try_wait") {
            return status.code();
        }
        assert!(t.elapsed() < limit, "the child did not exit within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn child_stderr(child: &mut Guard) -> String {
    use std::io::Read;
    let mut text = String::new();
    if let Some(mut e) = child.0.stderr.take() {
        let _ = e.read_to_string(&mut text);
    }
    text
}

fn status_json(db: &Path) -> serde_json::Value {
    let out = ok(&["status", "--db", s(db), "--json"]);
    serde_json::from_str(&out.stdout).unwrap_or_else(|e| panic!("status --json: {e}\n{}", out.stdout))
}

/// Wait until `status --json` shows the store running (and at least `explored` minima explored).
fn wait_running(db: &Path, child: &mut Guard, explored: i64, limit: Duration) -> serde_json::Value {
    let t = Instant::now();
    loop {
        if let Some(status) = child.0.try_wait().expect("try_wait") {
            panic!(
                "the run ended ({status}) before it was seen running; stderr:\n{}",
                child_stderr(child)
            );
        }
        let v = status_json(db);
        if !v["running"].is_null() && v["counts"]["explored"].as_i64().unwrap_or(0) >= explored {
            return v;
        }
        assert!(t.elapsed() < limit, "not running after {limit:?}: {v}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn open_ro(db: &Path) -> Connection {
    let c = Connection::open_with_flags(
        db,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .unwrap_or_else(|e| panic!("{}: {e}", db.display()));
    c.busy_timeout(Duration::from_secs(10)).unwrap();
    c
}

fn cell(v: Value) -> String {
    match v {
        Value::Null => "NULL".into(),
        Value::Integer(i) => i.to_string(),
        // Bits, so that equal means identical.
        Value::Real(r) => format!("f{:016x}", r.to_bits()),
        Value::Text(t) => format!("'{t}'"),
        Value::Blob(b) => format!("blob{b:?}"),
    }
}

/// Every row of a query, each as one line.
fn rows(c: &Connection, sql: &str) -> Vec<String> {
    let mut st = c.prepare(sql).unwrap_or_else(|e| panic!("{sql}: {e}"));
    let n = st.column_count();
    let rows = st
        .query_map([], |r| {
            (0..n)
                .map(|i| r.get::<_, Value>(i).map(cell))
                .collect::<rusqlite::Result<Vec<_>>>()
        })
        .unwrap_or_else(|e| panic!("{sql}: {e}"));
    rows.map(|r| r.unwrap().join("|")).collect()
}

fn int(c: &Connection, sql: &str) -> i64 {
    c.query_row(sql, [], |r| r.get(0))
        .unwrap_or_else(|e| panic!("{sql}: {e}"))
}

/// The network: what must be identical between runs of one job, whatever the workers and the
/// interruptions (no seconds, no timestamps).
const NETWORK: &[(&str, &str)] = &[
    (
        "minima",
        "SELECT id, energy, coords, label, rattlers, depth, parent FROM minima ORDER BY id",
    ),
    (
        "saddles",
        "SELECT id, energy, coords, hessian_index FROM saddles ORDER BY id",
    ),
    (
        "edges",
        "SELECT id, from_minimum, saddle, to_minimum, barrier_forward, barrier_backward FROM edges ORDER BY id",
    ),
    ("queue", "SELECT minimum, state FROM queue ORDER BY minimum"),
    (
        "string_attempts",
        "SELECT minimum, string_index, seed, outcome, saddle, new_saddle, iterations, force_evals
         FROM string_attempts ORDER BY minimum, string_index",
    ),
];

type Network = Vec<(&'static str, Vec<String>)>;

fn network(db: &Path) -> Network {
    let c = open_ro(db);
    NETWORK.iter().map(|(t, q)| (*t, rows(&c, q))).collect()
}

fn short(line: &str) -> String {
    if line.len() > 300 {
        format!("{}...", &line[..300])
    } else {
        line.to_string()
    }
}

fn assert_same_network(a: &Network, b: &Network, what: &str) {
    for ((table, ra), (_, rb)) in a.iter().zip(b) {
        if ra != rb {
            let i = ra
                .iter()
                .zip(rb)
                .position(|(x, y)| x != y)
                .unwrap_or(ra.len().min(rb.len()));
            panic!(
                "{what}: table {table} differs ({} rows vs {}); first difference at row {i}:\n  {}\n  {}",
                ra.len(),
                rb.len(),
                ra.get(i).map_or("(none)".into(), |l| short(l)),
                rb.get(i).map_or("(none)".into(), |l| short(l)),
            );
        }
    }
}

/// Bytes, modification time and permissions of a file (None if it does not exist).
type Print = Option<(Vec<u8>, SystemTime, u32)>;

fn fingerprint(p: &Path) -> Print {
    use std::os::unix::fs::PermissionsExt;
    let meta = std::fs::metadata(p).ok()?;
    Some((
        std::fs::read(p).ok()?,
        meta.modified().ok()?,
        meta.permissions().mode(),
    ))
}

fn listing(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

/// Run a command that must be refused with `code` and a message containing `needle`, leaving
/// each of `files` exactly as it was.
fn refused(args: &[&str], code: i32, needle: &str, files: &[&Path]) -> Out {
    let before: Vec<Print> = files.iter().map(|f| fingerprint(f)).collect();
    let out = hb(args);
    assert_eq!(
        out.code,
        Some(code),
        "hydra-batch {args:?}: expected exit {code}\nstdout:\n{}\nstderr:\n{}",
        out.stdout,
        out.stderr
    );
    assert!(
        out.stderr.contains(needle),
        "hydra-batch {args:?}: stderr does not say {needle:?}:\n{}",
        out.stderr
    );
    for (f, b) in files.iter().zip(before) {
        assert!(
            fingerprint(f) == b,
            "hydra-batch {args:?} changed {} (bytes, mtime or mode)",
            f.display()
        );
    }
    out
}

fn stored_job(c: &Connection) -> Job {
    let text: String = c
        .query_row("SELECT resolved FROM job WHERE id = 1", [], |r| r.get(0))
        .unwrap();
    serde_json::from_str(&text).expect("the resolved job parses")
}

// ---------------------------------------------------------------------------------------------
// Invariants of a finished store.

#[derive(Debug, Default, Clone, PartialEq)]
struct Facts {
    minima: i64,
    jammed: i64,
    floppy: i64,
    unstable: i64,
    saddles: i64,
    edges: i64,
    explored: i64,
    queued: i64,
    claimed: i64,
    attempts: i64,
    force_evals: i64,
    /// Rows whose log10 column is NULL although the value is positive (written before v2).
    null_log10: i64,
    /// Edges without descent Hessians (written before v4); the others' sum.
    null_descent_hessians: i64,
    descent_hessians: i64,
    /// Edges into an already known minimum whose barrier_backward is not exactly
    /// E(saddle) - E(to_minimum) (see `bug_barrier_backward_...`); recorded, not asserted.
    inexact_backward: Vec<String>,
}

fn parse_coords(text: &str, what: &str) -> Vec<f64> {
    let coords: Vec<f64> =
        serde_json::from_str(text).unwrap_or_else(|e| panic!("{what}: coords do not parse: {e}"));
    assert_eq!(
        serde_json::to_string(&coords).unwrap(),
        text,
        "{what}: coords do not round-trip through f64"
    );
    coords
}

fn check_log10(value: f64, stored: Option<f64>, what: &str, nulls: &mut i64) {
    match stored {
        Some(l) => assert_eq!(
            l.to_bits(),
            value.log10().to_bits(),
            "{what}: log10 {l} of {value}"
        ),
        None if value > 0.0 && value.is_finite() => *nulls += 1,
        None => {}
    }
}

/// Check everything that must hold of a store after a run ended (not killed): the network's
/// arithmetic, ids, queue, attempts, coordinates, the views. Returns the counts.
fn check_invariants(db: &Path) -> Facts {
    let c = open_ro(db);
    let integrity: String = c.query_row("PRAGMA integrity_check", [], |r| r.get(0)).unwrap();
    assert_eq!(integrity, "ok", "{}: integrity_check", db.display());
    assert!(
        rows(&c, "PRAGMA foreign_key_check").is_empty(),
        "foreign_key_check"
    );
    assert_eq!(int(&c, "PRAGMA application_id"), APPLICATION_ID);
    assert_eq!(int(&c, "PRAGMA user_version"), SCHEMA_VERSION);
    let job = stored_job(&c);
    let disks: HertzDisks = job.disks().unwrap();
    let k = job.strings_per_minimum as i64;
    let budget = job.explored_minima as i64;
    let mut facts = Facts::default();

    // Ids 1..=n with no gap.
    for table in ["minima", "saddles", "edges"] {
        let (n, lo, hi): (i64, Option<i64>, Option<i64>) = c
            .query_row(
                &format!("SELECT COUNT(*), MIN(id), MAX(id) FROM {table}"),
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .unwrap();
        if n > 0 {
            assert_eq!((lo, hi), (Some(1), Some(n)), "{table}: ids not contiguous");
        }
    }

    // The queue.
    let queue: BTreeMap<i64, String> = c
        .prepare("SELECT minimum, state FROM queue")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    let explored: BTreeSet<i64> = queue
        .iter()
        .filter(|(_, st)| *st == "explored")
        .map(|(m, _)| *m)
        .collect();
    facts.explored = explored.len() as i64;
    facts.queued = queue.values().filter(|st| *st == "queued").count() as i64;
    facts.claimed = queue.values().filter(|st| *st == "claimed").count() as i64;
    assert_eq!(facts.claimed, 0, "claims left after the run ended");
    assert!(explored.contains(&1), "the start minimum is not explored");
    if facts.explored < budget {
        assert_eq!(facts.queued, 0, "stopped below the budget with minima queued");
    } else {
        assert_eq!(facts.explored, budget, "explored more than the budget");
    }
    // Breadth-first: every explored minimum comes before every queued one.
    if let (Some(last), Some(first_queued)) = (
        explored.iter().max(),
        queue
            .iter()
            .filter(|(_, st)| *st == "queued")
            .map(|(m, _)| *m)
            .min(),
    ) {
        assert!(
            last < &first_queued,
            "minimum {first_queued} queued before {last} explored"
        );
    }

    // Minima.
    let mut energy_of: BTreeMap<i64, f64> = BTreeMap::new();
    let mut depth_of: BTreeMap<i64, i64> = BTreeMap::new();
    {
        type MinRow = (
            i64,
            f64,
            String,
            String,
            String,
            i64,
            f64,
            String,
            Option<i64>,
            i64,
            Option<f64>,
        );
        let mut st = c
            .prepare(
                "SELECT id, energy, coords, label, rattlers, n_rattlers, max_force, source, parent, depth,
                        log10_energy FROM minima ORDER BY id",
            )
            .unwrap();
        let list: Vec<MinRow> = st
            .query_map([], |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                    r.get(6)?,
                    r.get(7)?,
                    r.get(8)?,
                    r.get(9)?,
                    r.get(10)?,
                ))
            })
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        for (id, energy, coords, label, rattlers, n_rattlers, max_force, source, parent, depth, log10) in list
        {
            let what = format!("minimum {id}");
            let x = parse_coords(&coords, &what);
            assert_eq!(x.len(), disks.dim(), "{what}: coords length");
            disks.check_state(&x).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(
                disks.energy(&x).to_bits(),
                energy.to_bits(),
                "{what}: stored energy {energy:e} is not the energy of its coords {:e}",
                disks.energy(&x)
            );
            check_log10(energy, log10, &what, &mut facts.null_log10);
            let r: Vec<usize> = serde_json::from_str(&rattlers).unwrap();
            assert_eq!(r.len() as i64, n_rattlers, "{what}: n_rattlers");
            match label.as_str() {
                "jammed" => facts.jammed += 1,
                "floppy" => facts.floppy += 1,
                "unstable" => facts.unstable += 1,
                other => panic!("{what}: label {other}"),
            }
            if queue.contains_key(&id) {
                assert_eq!(label, "jammed", "{what} is queued or explored but not jammed");
                assert!(
                    max_force <= hydra_batch::runner::QUEUE_MAX_FORCE,
                    "{what} is queued with max force {max_force:e}"
                );
            }
            if id == 1 {
                assert_eq!((source.as_str(), parent, depth), ("start", None, 0), "{what}");
            } else {
                assert_eq!(source, "descent", "{what}");
                let p = parent.unwrap_or_else(|| panic!("{what} has no parent"));
                assert!(p < id && explored.contains(&p), "{what}: parent {p} not explored");
                assert_eq!(depth, depth_of[&p] + 1, "{what}: depth");
            }
            energy_of.insert(id, energy);
            depth_of.insert(id, depth);
            facts.minima += 1;
        }
    }
    assert_eq!(queue.keys().filter(|m| !energy_of.contains_key(m)).count(), 0);

    // Saddles.
    let mut saddle_of: BTreeMap<i64, (f64, i64, i64)> = BTreeMap::new();
    {
        type SadRow = (i64, f64, String, i64, i64, i64, Option<f64>);
        let list: Vec<SadRow> = c
            .prepare(
                "SELECT id, energy, coords, hessian_index, minimum, string_index, log10_energy
                 FROM saddles ORDER BY id",
            )
            .unwrap()
            .query_map([], |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                    r.get(6)?,
                ))
            })
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        for (id, energy, coords, index, minimum, string, log10) in list {
            let what = format!("saddle {id}");
            let x = parse_coords(&coords, &what);
            assert_eq!(x.len(), disks.dim(), "{what}: coords length");
            assert_eq!(
                disks.energy(&x).to_bits(),
                energy.to_bits(),
                "{what}: stored energy is not the energy of its coords"
            );
            assert_eq!(index, 1, "{what}: hessian_index");
            assert!(
                explored.contains(&minimum),
                "{what}: found from unexplored minimum {minimum}"
            );
            check_log10(energy, log10, &what, &mut facts.null_log10);
            saddle_of.insert(id, (energy, minimum, string));
            facts.saddles += 1;
        }
    }

    // Edges.
    {
        type EdgeRow = (i64, i64, i64, i64, f64, f64, Option<f64>, Option<f64>);
        let list: Vec<EdgeRow> = c
            .prepare(
                "SELECT id, from_minimum, saddle, to_minimum, barrier_forward, barrier_backward,
                        log10_barrier_forward, log10_barrier_backward FROM edges ORDER BY id",
            )
            .unwrap()
            .query_map([], |r| {
                Ok((
                    r.get(0)?,
                    r.get(1)?,
                    r.get(2)?,
                    r.get(3)?,
                    r.get(4)?,
                    r.get(5)?,
                    r.get(6)?,
                    r.get(7)?,
                ))
            })
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        let mut first_edge_into: BTreeMap<i64, i64> = BTreeMap::new();
        let mut saddles_seen = BTreeSet::new();
        for (id, from, saddle, to, forward, backward, lf, lb) in list {
            let what = format!("edge {id} ({from} -> saddle {saddle} -> {to})");
            let (es, found_from, _) = saddle_of[&saddle];
            let (ef, et) = (energy_of[&from], energy_of[&to]);
            assert!(saddles_seen.insert(saddle), "{what}: saddle on two edges");
            assert_eq!(
                found_from, from,
                "{what}: the saddle was found from another minimum"
            );
            assert!(explored.contains(&from), "{what}: from an unexplored minimum");
            assert!(
                es > ef && es > et,
                "{what}: saddle {es:e} not above {ef:e} and {et:e}"
            );
            assert_eq!(forward.to_bits(), (es - ef).to_bits(), "{what}: barrier_forward");
            // The edge that created `to` descended to exactly its stored state; an edge into a
            // minimum known before lands within the identity tolerance of it.
            let created = to != 1 && *first_edge_into.entry(to).or_insert(id) == id && to != from;
            if backward.to_bits() != (es - et).to_bits() {
                // Recorded, not asserted here: see bug_barrier_backward_is_saddle_minus_stored_to_energy.
                assert!(!created, "{what}: barrier_backward {backward:e} != {:e}", es - et);
                facts.inexact_backward.push(format!(
                    "{what}: barrier_backward {backward:e}, E_s - E_to {:e}, relative error {:.1e}",
                    es - et,
                    (backward - (es - et)) / (es - et)
                ));
            }
            check_log10(forward, lf, &what, &mut facts.null_log10);
            check_log10(backward, lb, &what, &mut facts.null_log10);
            facts.edges += 1;
        }
    }

    // String attempts: each stored kick is the library's for the string's slot (the run passes
    // the job's seed and strings per minimum, whatever the workers and interruptions).
    {
        let list: Vec<(i64, i64, i64, f64, String)> = c
            .prepare(
                "SELECT a.minimum, a.string_index, a.kick_disk, a.kick_theta, m.coords
                 FROM string_attempts a JOIN minima m ON m.id = a.minimum
                 ORDER BY a.minimum, a.string_index",
            )
            .unwrap()
            .query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
            })
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        let mut start: Option<(i64, explore::MinimumState)> = None;
        for (minimum, string, disk, theta, coords) in list {
            let what = format!("attempt ({minimum}, {string})");
            if start.as_ref().map(|s| s.0) != Some(minimum) {
                let x = parse_coords(&coords, &what);
                start = Some((minimum, explore::characterise(&disks, &x)));
            }
            let slot = explore::StringSlot {
                run: job.seed,
                minimum: minimum as u64,
                string: string as u64,
                strings: job.strings_per_minimum,
            };
            let (d, t, _) = explore::kick(&disks, &start.as_ref().unwrap().1, &job.params, slot);
            assert_eq!((disk, theta.to_bits()), (d as i64, t.to_bits()), "{what}: kick");
        }
    }

    // String attempts: every explored minimum has all its strings, nothing else has any.
    {
        type AttRow = (i64, i64, String, Option<i64>, bool, i64);
        let list: Vec<AttRow> = c
            .prepare(
                "SELECT minimum, string_index, outcome, saddle, new_saddle, force_evals
                 FROM string_attempts ORDER BY minimum, string_index",
            )
            .unwrap()
            .query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?, r.get(5)?))
            })
            .unwrap()
            .map(|r| r.unwrap())
            .collect();
        let mut per_minimum: BTreeMap<i64, Vec<i64>> = BTreeMap::new();
        let mut new_saddles = BTreeSet::new();
        for (minimum, string, outcome, saddle, new, evals) in list {
            let what = format!("attempt ({minimum}, {string})");
            per_minimum.entry(minimum).or_default().push(string);
            assert_eq!(
                outcome == "saddle",
                saddle.is_some(),
                "{what}: outcome {outcome} vs saddle"
            );
            if let Some(sid) = saddle {
                assert!(saddle_of.contains_key(&sid), "{what}: saddle {sid} missing");
            }
            if new {
                let sid = saddle.unwrap_or_else(|| panic!("{what}: new saddle without id"));
                assert_eq!(
                    (saddle_of[&sid].1, saddle_of[&sid].2),
                    (minimum, string),
                    "{what}: new saddle {sid} credited elsewhere"
                );
                assert!(new_saddles.insert(sid), "{what}: saddle {sid} new twice");
            }
            facts.attempts += 1;
            facts.force_evals += evals;
        }
        assert_eq!(
            new_saddles.len() as i64,
            facts.saddles,
            "new_saddle flags vs saddles"
        );
        let expected: Vec<i64> = (0..k).collect();
        for m in &explored {
            assert_eq!(
                per_minimum.get(m),
                Some(&expected),
                "explored minimum {m}: string attempts are not 0..{k}"
            );
        }
        assert!(
            per_minimum.keys().all(|m| explored.contains(m)),
            "attempts of an unexplored minimum"
        );
        assert_eq!(facts.attempts, facts.explored * k);
    }
    facts.force_evals += int(&c, "SELECT COALESCE(SUM(descent_force_evals), 0) FROM edges");
    facts.null_descent_hessians = int(
        &c,
        "SELECT COUNT(*) FROM edges WHERE descent_hessian_evals IS NULL",
    );
    facts.descent_hessians = int(&c, "SELECT COALESCE(SUM(descent_hessian_evals), 0) FROM edges");
    assert_eq!(
        int(&c, "SELECT COUNT(*) FROM edges WHERE descent_hessian_evals < 0"),
        0,
        "negative descent Hessians"
    );

    // The views answer and agree with the tables.
    assert_eq!(int(&c, "SELECT COUNT(*) FROM barriers"), facts.edges);
    assert_eq!(
        int(
            &c,
            "SELECT COUNT(*) FROM barriers b JOIN edges e ON e.id = b.edge
             WHERE b.barrier_forward = e.barrier_forward AND b.barrier_backward = e.barrier_backward
               AND b.saddle_energy - b.from_energy = b.barrier_forward
               AND b.self_loop = (b.from_minimum = b.to_minimum)"
        ),
        facts.edges,
        "barriers view"
    );
    assert_eq!(int(&c, "SELECT COUNT(*) FROM minimum_degree"), facts.minima);
    assert_eq!(
        int(&c, "SELECT COALESCE(SUM(degree), 0) FROM minimum_degree"),
        2 * facts.edges
    );
    assert_eq!(int(&c, "SELECT COUNT(*) FROM minimum_depth"), facts.minima);
    assert_eq!(
        int(
            &c,
            "SELECT COUNT(*) FROM minimum_depth d JOIN minima m ON m.id = d.minimum
             LEFT JOIN queue q ON q.minimum = m.id
             WHERE d.depth = m.depth AND d.state = COALESCE(q.state, 'not_queued')"
        ),
        facts.minima,
        "minimum_depth view"
    );
    assert_eq!(
        int(&c, "SELECT COALESCE(SUM(strings), 0) FROM outcomes"),
        facts.attempts
    );
    assert_eq!(
        int(&c, "SELECT COUNT(DISTINCT minimum) FROM outcomes"),
        facts.explored,
        "outcomes view"
    );
    facts
}

/// The counts of `status --json` agree with the tables.
fn check_status_json(v: &serde_json::Value, f: &Facts, name: &str, budget: i64) {
    let counts = &v["counts"];
    for (key, want) in [
        ("minima", f.minima),
        ("jammed", f.jammed),
        ("floppy", f.floppy),
        ("unstable", f.unstable),
        ("saddles", f.saddles),
        ("edges", f.edges),
        ("explored", f.explored),
        ("queued", f.queued),
        ("claimed", f.claimed),
        ("attempts", f.attempts),
        ("force_evals", f.force_evals),
    ] {
        assert_eq!(
            counts[key].as_i64(),
            Some(want),
            "status --json counts.{key}: {v}"
        );
    }
    let outcomes: i64 = counts["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o[1].as_i64().unwrap())
        .sum();
    assert_eq!(outcomes, f.attempts, "status --json outcomes");
    assert_eq!(v["job"], name);
    assert_eq!(v["budget"].as_i64(), Some(budget));
    assert!(v["running"].is_null(), "running after the run ended: {v}");
}

// ---------------------------------------------------------------------------------------------
// sql in each format.

fn parse_csv(text: &str) -> Vec<Vec<String>> {
    let (mut out, mut row, mut field, mut quoted) = (Vec::new(), Vec::new(), String::new(), false);
    let mut chars = text.chars().peekable();
    while let Some(ch) = chars.next() {
        if quoted {
            match ch {
                '"' if chars.peek() == Some(&'"') => {
                    field.push('"');
                    chars.next();
                }
                '"' => quoted = false,
                ch => field.push(ch),
            }
        } else {
            match ch {
                '"' => quoted = true,
                ',' => row.push(std::mem::take(&mut field)),
                '\n' => {
                    row.push(std::mem::take(&mut field));
                    out.push(std::mem::take(&mut row));
                }
                ch => field.push(ch),
            }
        }
    }
    assert!(
        field.is_empty() && row.is_empty(),
        "CSV does not end with a newline"
    );
    out
}

fn check_sql_formats(db: &Path) {
    let c = open_ro(db);
    let q = "SELECT id, energy, coords, parent, label FROM minima ORDER BY id";
    type Row = (i64, f64, String, Option<i64>, String);
    let want: Vec<Row> = c
        .prepare(q)
        .unwrap()
        .query_map([], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
        })
        .unwrap()
        .map(|r| r.unwrap())
        .collect();

    // JSON: numbers exact, NULL as null, keys in the SELECT's order.
    let out = ok(&["sql", "--db", s(db), "--format", "json", q]);
    let list: Vec<serde_json::Value> = serde_json::from_str(&out.stdout).expect("sql json parses");
    let at = |key: &str| out.stdout.find(&format!("\"{key}\":")).expect("a key");
    assert!(
        at("id") < at("energy") && at("energy") < at("coords") && at("parent") < at("label"),
        "keys out of the SELECT's order:\n{}",
        &out.stdout[..out.stdout.len().min(300)]
    );
    assert_eq!(list.len(), want.len());
    for (v, (id, energy, coords, parent, label)) in list.iter().zip(&want) {
        assert_eq!(v["id"].as_i64(), Some(*id));
        assert_eq!(
            v["energy"].as_f64().map(f64::to_bits),
            Some(energy.to_bits()),
            "json energy"
        );
        assert_eq!(v["coords"].as_str(), Some(coords.as_str()));
        assert_eq!(v["parent"].as_i64(), *parent);
        assert_eq!(v["parent"].is_null(), parent.is_none());
        assert_eq!(v["label"].as_str(), Some(label.as_str()));
    }

    // CSV: a header, quoted coords, reals that parse back exactly, NULL as an empty field.
    let out = ok(&["sql", "--db", s(db), "--format", "csv", q]);
    let table = parse_csv(&out.stdout);
    assert_eq!(table[0], ["id", "energy", "coords", "parent", "label"]);
    assert_eq!(table.len(), want.len() + 1);
    for (r, (id, energy, coords, parent, label)) in table[1..].iter().zip(&want) {
        assert_eq!(r[0], id.to_string());
        assert_eq!(
            r[1].parse::<f64>().unwrap().to_bits(),
            energy.to_bits(),
            "csv energy {}",
            r[1]
        );
        assert_eq!(&r[2], coords);
        assert_eq!(r[3], parent.map_or(String::new(), |p| p.to_string()));
        assert_eq!(&r[4], label);
    }
    assert!(
        out.stdout.lines().nth(1).unwrap().contains(",\"["),
        "coords quoted in CSV"
    );

    // Table: header, rule, rows, count; long text cut with an ellipsis.
    let out = ok(&["sql", "--db", s(db), q]);
    let lines: Vec<&str> = out.stdout.lines().collect();
    assert_eq!(lines.len(), want.len() + 3, "table:\n{}", out.stdout);
    assert_eq!(
        lines[0].split_whitespace().collect::<Vec<_>>(),
        ["id", "energy", "coords", "parent", "label"]
    );
    assert!(lines[1].chars().all(|ch| ch == '-' || ch == ' '));
    assert_eq!(lines[lines.len() - 1], format!("({} rows)", want.len()));
    for (line, (id, _, _, _, label)) in lines[2..].iter().zip(&want) {
        let cells: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(cells[0], id.to_string());
        assert!(
            cells[2].ends_with('…') && cells[2].chars().count() == 48,
            "cut coords: {}",
            cells[2]
        );
        assert_eq!(cells[4], label);
    }
    let one = ok(&[
        "sql",
        "--db",
        s(db),
        "SELECT COUNT(*) AS n FROM minima WHERE id = 1",
    ]);
    assert!(one.stdout.ends_with("(1 row)\n"), "{}", one.stdout);

    // The views answer through `sql` too.
    for view in ["barriers", "minimum_degree", "minimum_depth", "outcomes"] {
        let out = ok(&[
            "sql",
            "--db",
            s(db),
            "--format",
            "csv",
            &format!("SELECT COUNT(*) FROM {view}"),
        ]);
        let n: i64 = parse_csv(&out.stdout)[1][0].parse().unwrap();
        assert_eq!(n, int(&c, &format!("SELECT COUNT(*) FROM {view}")), "{view}");
        assert!(n > 0, "{view} is empty");
    }
}

// ---------------------------------------------------------------------------------------------
// End to end.

fn end_to_end(job_path: &Path, workers: &str) -> (tempfile::TempDir, PathBuf, Facts) {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("e2e.db");
    let t = Instant::now();
    let out = ok(&["init", "--job", s(job_path), "--db", s(&db)]);
    assert!(
        out.stderr.contains("next: hydra-batch run --db"),
        "{}",
        out.stderr
    );
    let out = ok(&["run", "--db", s(&db), "--workers", workers, "--quiet"]);
    assert!(out.stderr.contains("done ("), "{}", out.stderr);
    eprintln!(
        "{}: init + run in {:.1} s",
        job_path.display(),
        t.elapsed().as_secs_f64()
    );

    let facts = check_invariants(&db);
    assert_eq!(facts.null_log10, 0, "a fresh store has every log10");
    assert_eq!(
        facts.null_descent_hessians, 0,
        "a fresh store has every edge's descent Hessians"
    );
    let job = stored_job(&open_ro(&db));
    let budget = job.explored_minima as i64;

    let v = status_json(&db);
    check_status_json(&v, &facts, &job.name, budget);
    assert_eq!(v["runs"].as_i64(), Some(1));

    let text = ok(&["status", "--db", s(&db)]).stdout;
    for want in [
        format!(
            "job      {} (method fast, {} strings per minimum)",
            job.name, job.strings_per_minimum
        ),
        format!(
            "explored {} of {budget} (queued {}, claimed 0)",
            facts.explored, facts.queued
        ),
        format!(
            "found    {} minima ({} jammed, {} floppy, {} unstable), {} saddles, {} edges",
            facts.minima, facts.jammed, facts.floppy, facts.unstable, facts.saddles, facts.edges
        ),
        format!("strings  {} attempts: ", facts.attempts),
        format!("work     {} force evaluations", facts.force_evals),
        "running  no".to_string(),
    ] {
        assert!(text.contains(&want), "status text lacks {want:?}:\n{text}");
    }
    if facts.explored == budget {
        assert!(text.contains("budget reached"), "{text}");
    }
    check_sql_formats(&db);
    (dir, db, facts)
}

/// The default end-to-end test, on tests/data/small.json (jobs/demo.json takes 40-90 s here).
#[test]
fn end_to_end_small_job() {
    let t = Instant::now();
    let (_dir, _db, facts) = end_to_end(&data("small.json"), "2");
    assert!(facts.edges > 0 && facts.explored > 1, "{facts:?}");
    if !facts.inexact_backward.is_empty() {
        eprintln!(
            "note: {} edges into known minima with inexact barrier_backward (bug_barrier_backward_...)",
            facts.inexact_backward.len()
        );
    }
    eprintln!(
        "end_to_end_small_job: {:.1} s, {facts:?}",
        t.elapsed().as_secs_f64()
    );
}

/// jobs/demo.json end to end (40-90 s on 2 cores with the 12-minima, 64-string demo).
/// Run with `cargo test --test store -- --ignored end_to_end_demo`.
#[test]
#[ignore = "slow: jobs/demo.json takes over 40 s"]
fn end_to_end_demo() {
    let t = Instant::now();
    let (_dir, _db, facts) = end_to_end(&demo_job(), "2");
    eprintln!("end_to_end_demo: {:.1} s, {facts:?}", t.elapsed().as_secs_f64());
}

/// Same job with 1 and 2 workers (and 4 on the tiny job, more threads than cores): identical
/// network.
#[test]
fn workers_do_not_change_the_network() {
    let t = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    for (job, counts) in [
        ("small.json", ["1", "2"].as_slice()),
        ("tiny.json", ["1", "4"].as_slice()),
    ] {
        let mut first: Option<Network> = None;
        for w in counts {
            let db = init_store(dir.path(), &data(job), &format!("{job}-w{w}.db"));
            ok(&["run", "--db", s(&db), "--workers", w, "--quiet"]);
            check_invariants(&db);
            let n = network(&db);
            match &first {
                None => first = Some(n),
                Some(f) => assert_same_network(f, &n, &format!("{job}: workers 1 vs {w}")),
            }
        }
    }
    eprintln!(
        "workers_do_not_change_the_network: {:.1} s",
        t.elapsed().as_secs_f64()
    );
}

// ---------------------------------------------------------------------------------------------
// Migrations.

const VIEWS: [&str; 4] = ["barriers", "minimum_degree", "minimum_depth", "outcomes"];
const LOG10_COLUMNS: [(&str, &str); 4] = [
    ("minima", "log10_energy"),
    ("saddles", "log10_energy"),
    ("edges", "log10_barrier_forward"),
    ("edges", "log10_barrier_backward"),
];

/// (user_version, views, log10 columns present).
fn schema_of(db: &Path) -> (i64, Vec<String>, Vec<String>) {
    let c = open_ro(db);
    let views = c
        .prepare("SELECT name FROM sqlite_master WHERE type = 'view' ORDER BY name")
        .unwrap()
        .query_map([], |r| r.get::<_, String>(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    let columns = LOG10_COLUMNS
        .iter()
        .filter(|(t, col)| {
            int(
                &c,
                &format!("SELECT COUNT(*) FROM pragma_table_info('{t}') WHERE name = '{col}'"),
            ) == 1
        })
        .map(|(t, col)| format!("{t}.{col}"))
        .collect();
    (int(&c, "PRAGMA user_version"), views, columns)
}

/// Turn a current store into what schema version 1 wrote: no views, no log10 columns, no sample
/// column (migration 3), no descent Hessians (migration 4).
fn downgrade_to_v1(db: &Path) {
    let c = Connection::open(db).unwrap();
    c.execute_batch(
        "DROP VIEW barriers; DROP VIEW minimum_degree; DROP VIEW minimum_depth; DROP VIEW outcomes;
         ALTER TABLE minima DROP COLUMN log10_energy;
         ALTER TABLE saddles DROP COLUMN log10_energy;
         ALTER TABLE edges DROP COLUMN log10_barrier_forward;
         ALTER TABLE edges DROP COLUMN log10_barrier_backward;
         ALTER TABLE minima DROP COLUMN sample;
         ALTER TABLE edges DROP COLUMN descent_hessian_evals;
         PRAGMA user_version = 1;",
    )
    .unwrap();
    c.close().unwrap();
    assert_eq!(schema_of(db), (1, vec![], vec![]));
}

fn current_schema() -> (i64, Vec<String>, Vec<String>) {
    (
        SCHEMA_VERSION,
        VIEWS.iter().map(|v| v.to_string()).collect(),
        LOG10_COLUMNS.iter().map(|(t, c)| format!("{t}.{c}")).collect(),
    )
}

/// A fresh store is at the current version; a version-1 store (fresh, or part-way through a run)
/// is migrated by `run`/`resume` and then carries on to the same network as a store that was
/// never old. `status` and `sql` read a version-1 store without writing to it.
#[test]
fn migrations() {
    let t = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let tiny = data("tiny.json");

    // An empty (just initialised) store: current schema, ours, views answer.
    let fresh = init_store(dir.path(), &tiny, "fresh.db");
    assert_eq!(SCHEMA_VERSION, 4);
    assert_eq!(schema_of(&fresh), current_schema());
    assert_eq!(int(&open_ro(&fresh), "PRAGMA application_id"), APPLICATION_ID);
    for view in VIEWS {
        ok(&["sql", "--db", s(&fresh), &format!("SELECT * FROM {view}")]);
    }

    // A version-1 copy of the empty store.
    let old = dir.path().join("v1.db");
    std::fs::copy(&fresh, &old).unwrap();
    downgrade_to_v1(&old);
    let before = fingerprint(&old);
    let out = ok(&["status", "--db", s(&old)]);
    assert!(out.stdout.contains("explored 0 of 3"), "{}", out.stdout);
    ok(&["status", "--db", s(&old), "--json"]);
    let out = refused(
        &["sql", "--db", s(&old), "SELECT * FROM barriers"],
        2,
        "no such table: barriers",
        &[&old],
    );
    assert!(
        out.stderr
            .contains("this store has schema version 1, older than this program's 4"),
        "{}",
        out.stderr
    );
    assert!(
        fingerprint(&old) == before,
        "status/sql wrote to a version-1 store"
    );
    assert_eq!(schema_of(&old).0, 1, "read-only commands do not migrate");

    // run migrates it, then explores as usual.
    ok(&["run", "--db", s(&old), "--workers", "2", "--quiet"]);
    assert_eq!(schema_of(&old), current_schema(), "after run on a v1 store");
    ok(&["run", "--db", s(&fresh), "--workers", "2", "--quiet"]);
    assert_same_network(
        &network(&fresh),
        &network(&old),
        "migrated v1 store vs fresh store",
    );
    let facts = check_invariants(&old);
    // The start minimum was written before the migration; migration 2 fills its log10 columns.
    assert_eq!(facts.null_log10, 0, "{facts:?}");

    // A version-1 store part-way through a run: resume migrates and finishes identically.
    let mid = init_store(dir.path(), &tiny, "mid.db");
    let out = hb(&[
        "run",
        "--db",
        s(&mid),
        "--workers",
        "2",
        "--quiet",
        "--stop-after",
        "1",
    ]);
    assert_eq!(out.code, Some(3), "{}", out.stderr);
    let edges_before = int(&open_ro(&mid), "SELECT COUNT(*) FROM edges");
    assert!(
        edges_before > 0,
        "the first minimum's edges are stored before the migration"
    );
    downgrade_to_v1(&mid);
    ok(&["resume", "--db", s(&mid), "--workers", "2", "--quiet"]);
    assert_eq!(schema_of(&mid), current_schema(), "after resume on a v1 store");
    assert_same_network(
        &network(&fresh),
        &network(&mid),
        "v1 store resumed vs fresh store",
    );
    // Migration 4 leaves the descent Hessians of the edges stored before it NULL, and the edges
    // after it have them as a store that was never old has.
    let (mid_facts, fresh_facts) = (check_invariants(&mid), check_invariants(&fresh));
    assert_eq!(mid_facts.null_descent_hessians, edges_before, "{mid_facts:?}");
    assert_eq!(fresh_facts.null_descent_hessians, 0, "{fresh_facts:?}");
    let after: i64 = int(
        &open_ro(&mid),
        &format!("SELECT COALESCE(SUM(descent_hessian_evals), 0) FROM edges WHERE id > {edges_before}"),
    );
    let fresh_after: i64 = int(
        &open_ro(&fresh),
        &format!("SELECT COALESCE(SUM(descent_hessian_evals), 0) FROM edges WHERE id > {edges_before}"),
    );
    assert_eq!(after, fresh_after, "descent Hessians after the migration");
    assert!(fresh_facts.descent_hessians > 0, "{fresh_facts:?}");
    eprintln!("migrations: {:.1} s", t.elapsed().as_secs_f64());
}

/// BUG (suspicious): migration 2 adds the log10 columns but does not fill them for rows written
/// before it, so a migrated store answers NULL in `barriers.log10_*` and `minimum_depth.
/// log10_energy` for every old row, mixed with values for new rows. (The bundled SQLite has no
/// log10() function, so the migration cannot fill them in SQL; the program would have to.)
#[test]
fn regression_migration_leaves_log10_null_for_old_rows() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("tiny.json"), "old.db");
    let out = hb(&[
        "run",
        "--db",
        s(&db),
        "--workers",
        "2",
        "--quiet",
        "--stop-after",
        "2",
    ]);
    assert_eq!(out.code, Some(3), "{}", out.stderr);
    downgrade_to_v1(&db);
    ok(&["resume", "--db", s(&db), "--workers", "2", "--quiet"]);
    let c = open_ro(&db);
    let nulls = int(
        &c,
        "SELECT COUNT(*) FROM minimum_depth WHERE log10_energy IS NULL AND energy > 0",
    );
    // (A minimum of energy 0, a floppy state without overlaps, has no log10: NULL is right.)
    let edge_nulls = int(
        &c,
        "SELECT COUNT(*) FROM barriers WHERE log10_barrier_forward IS NULL AND barrier_forward > 0",
    );
    assert_eq!(
        (nulls, edge_nulls),
        (0, 0),
        "after migrating, {nulls} minima and {edge_nulls} edges have NULL log10 values"
    );
}

// ---------------------------------------------------------------------------------------------
// Refusals.

fn pseudo_random_bytes(n: usize, mut seed: u64) -> Vec<u8> {
    (0..n)
        .map(|_| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 24) as u8
        })
        .collect()
}

/// Files that are not our stores: every command refuses them with exit 2, names the problem, and
/// leaves them (and their directory) untouched.
#[test]
fn refuses_files_that_are_not_our_stores() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let random = d.join("random.db");
    std::fs::write(&random, pseudo_random_bytes(8192, 0x9e37_79b9_7f4a_7c15)).unwrap();
    let text = d.join("notes.db");
    std::fs::write(&text, "these are my notes, not a database\n".repeat(100)).unwrap();
    let empty = d.join("empty.db");
    std::fs::write(&empty, b"").unwrap();
    let plain = d.join("plain.db");
    {
        let c = Connection::open(&plain).unwrap();
        c.execute_batch("CREATE TABLE t (a INTEGER); INSERT INTO t VALUES (1), (2);")
            .unwrap();
    }
    let other_app = d.join("other-app.db");
    {
        let c = Connection::open(&other_app).unwrap();
        c.execute_batch("PRAGMA application_id = 305419896; CREATE TABLE minima (id INTEGER);")
            .unwrap();
    }
    let cases: [(&Path, &str); 5] = [
        (&random, "the file is not an SQLite database"),
        (&text, "the file is not an SQLite database"),
        (&empty, "SQLite application_id is 0x0"),
        (&plain, "SQLite application_id is 0x0"),
        (&other_app, "SQLite application_id is 0x12345678"),
    ];
    let files_before = listing(d);
    for (f, why) in cases {
        for args in [
            vec!["run", "--db", s(f), "--quiet"],
            vec!["resume", "--db", s(f), "--quiet"],
            vec!["status", "--db", s(f)],
            vec!["status", "--db", s(f), "--json"],
            vec!["sql", "--db", s(f), "SELECT 1"],
        ] {
            let out = refused(&args, 2, "not a hydra-batch store", &[f]);
            assert!(out.stderr.contains(why), "{args:?}: {}", out.stderr);
        }
        // init never overwrites it either.
        refused(
            &["init", "--job", s(&data("tiny.json")), "--db", s(f)],
            2,
            "already exists",
            &[f],
        );
    }
    assert_eq!(
        listing(d),
        files_before,
        "files appeared beside the refused files"
    );
}

#[test]
fn refuses_a_store_from_a_newer_schema() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("tiny.json"), "newer.db");
    {
        let c = Connection::open(&db).unwrap();
        c.pragma_update(None, "user_version", 99).unwrap();
        c.close().unwrap();
    }
    for args in [
        vec!["run", "--db", s(&db), "--quiet"],
        vec!["resume", "--db", s(&db)],
        vec!["status", "--db", s(&db)],
        vec!["sql", "--db", s(&db), "SELECT * FROM minima"],
    ] {
        let out = refused(&args, 2, "store schema version 99 is newer", &[&db]);
        assert!(out.stderr.contains("use a newer hydra-batch"), "{}", out.stderr);
    }
    assert_eq!(schema_of(&db).0, 99);
}

#[test]
fn refuses_init_over_an_existing_file_and_commands_on_a_missing_store() {
    let dir = tempfile::tempdir().unwrap();
    let tiny = data("tiny.json");
    let db = init_store(dir.path(), &tiny, "store.db");
    let note = dir.path().join("note.txt");
    std::fs::write(&note, "keep me").unwrap();
    for f in [&db, &note] {
        refused(
            &["init", "--job", s(&tiny), "--db", s(f)],
            2,
            "already exists",
            &[f],
        );
    }
    let before = listing(dir.path());
    let missing = dir.path().join("missing.db");
    for args in [
        vec!["resume", "--db", s(&missing)],
        vec!["run", "--db", s(&missing)],
        vec!["status", "--db", s(&missing)],
        vec!["sql", "--db", s(&missing), "SELECT 1"],
    ] {
        refused(
            &args,
            2,
            "no such store (create one with `hydra-batch init`)",
            &[],
        );
    }
    assert_eq!(
        listing(dir.path()),
        before,
        "a command on a missing store created files"
    );
    // A directory where the store should be, and a store in a directory that does not exist.
    let a_dir = dir.path().join("a-directory.db");
    std::fs::create_dir(&a_dir).unwrap();
    for args in [
        vec!["run", "--db", s(&a_dir), "--quiet"],
        vec!["resume", "--db", s(&a_dir), "--quiet"],
        vec!["status", "--db", s(&a_dir)],
        vec!["sql", "--db", s(&a_dir), "SELECT 1"],
    ] {
        refused(&args, 2, "not a hydra-batch store (it is a directory)", &[]);
    }
    assert!(listing(&a_dir).is_empty(), "files appeared in the directory");
    let nowhere = dir.path().join("no-such-dir").join("store.db");
    refused(
        &["init", "--job", s(&tiny), "--db", s(&nowhere)],
        2,
        "no-such-dir is not an existing directory (create it first)",
        &[],
    );
    assert!(!dir.path().join("no-such-dir").exists());
    // Bad flags.
    refused(&["run", "--db", s(&db), "--workers", "0"], 2, "--workers", &[&db]);
    refused(
        &["resume", "--db", s(&db), "--workers", "0"],
        2,
        "0 is not in 1..=4096",
        &[&db],
    );
    refused(
        &["run", "--db", s(&db), "--stop-after", "0"],
        2,
        "--stop-after",
        &[&db],
    );
}

/// How to run commands that file permissions must stop: directly (an empty prefix) when `blocked`
/// (they stop this user), else, as root, through setpriv as nobody, after `chown -R nobody` of
/// `owned` and opening the test's temporary directory `tmp` (0700) to others; `None`, with a
/// message, when that is impossible.
fn unprivileged(test: &str, blocked: bool, owned: &Path, tmp: &Path) -> Option<Vec<String>> {
    use std::os::unix::fs::PermissionsExt;
    if blocked {
        return Some(Vec::new());
    }
    let prefix: Vec<String> = ["--reuid=65534", "--regid=65534", "--clear-groups", BIN]
        .iter()
        .map(|a| a.to_string())
        .collect();
    let probe = hb_as(&prefix, &["--version"]);
    let chown = run_program("chown", &["-R", "65534:65534", s(owned)]);
    if probe.code != Some(0) || chown.code != Some(0) {
        eprintln!(
            "SKIPPED {test}: running as root (permissions do not stop it) and cannot run as nobody \
             via setpriv: {}{}",
            probe.stderr, chown.stderr
        );
        return None;
    }
    std::fs::set_permissions(tmp, std::fs::Permissions::from_mode(0o755)).unwrap();
    eprintln!("{test}: running as root, so the commands run as nobody");
    Some(prefix)
}

/// `hydra-batch args` behind `prefix` (see [`unprivileged`]).
fn hb_as(prefix: &[String], args: &[&str]) -> Out {
    if prefix.is_empty() {
        hb(args)
    } else {
        let mut all: Vec<&str> = prefix.iter().map(String::as_str).collect();
        all.extend_from_slice(args);
        run_program("setpriv", &all)
    }
}

/// `run` and `resume` (behind `prefix`, see [`unprivileged`]) refuse `db` as read-only: exit 2.
fn refuses_to_write(prefix: &[String], db: &Path) {
    for command in ["run", "resume"] {
        let out = hb_as(prefix, &[command, "--db", s(db), "--quiet"]);
        assert_eq!(out.code, Some(2), "{command} on a read-only store: {out:?}");
        assert!(
            out.stderr
                .contains("the store or its directory is read-only for this user"),
            "{}",
            out.stderr
        );
    }
}

/// `run` on a store file without write permission: exit 2 (bad input), says why, changes
/// nothing. Tests run as root here, where chmod does not stop writes: the command then runs as
/// `nobody` through setpriv, or the test is skipped with a message.
#[test]
fn refuses_to_run_a_read_only_store() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("ro");
    std::fs::create_dir(&sub).unwrap();
    let db = init_store(&sub, &data("tiny.json"), "ro.db");
    std::fs::set_permissions(&db, std::fs::Permissions::from_mode(0o444)).unwrap();
    let blocked = std::fs::OpenOptions::new().append(true).open(&db).is_err();
    // As root, nobody owns the directory and the 0444 file.
    let test = "refuses_to_run_a_read_only_store";
    let Some(prefix) = unprivileged(test, blocked, &sub, dir.path()) else {
        return;
    };
    let before = fingerprint(&db);
    let as_user = |args: &[&str]| hb_as(&prefix, args);
    refuses_to_write(&prefix, &db);
    assert!(
        fingerprint(&db) == before,
        "run or resume changed a read-only store"
    );
    // Reading works.
    let out = as_user(&["status", "--db", s(&db)]);
    assert_eq!(out.code, Some(0), "status on a read-only store: {out:?}");
    let out = as_user(&["sql", "--db", s(&db), "SELECT COUNT(*) FROM minima"]);
    assert_eq!(out.code, Some(0), "sql on a read-only store: {out:?}");
    assert!(fingerprint(&db) == before);
}

/// A store in a directory the user may not write (a shared results directory): `status`, `sql`,
/// `report` and `export` read it (SQLite cannot create the `-shm` file a WAL reader needs, so the
/// store is opened as immutable), and nothing appears in the directory. With a `-wal` file there
/// (commits not in the main file) it is refused instead of read without them. As root the
/// commands run as nobody through setpriv, or the test is skipped with a message.
#[test]
fn reads_a_store_in_a_directory_it_may_not_write() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let shared = dir.path().join("shared");
    std::fs::create_dir(&shared).unwrap();
    let db = init_store(&shared, &data("tiny.json"), "results.db");
    ok(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    let count = [
        "sql",
        "--db",
        s(&db),
        "--format",
        "csv",
        "SELECT COUNT(*) FROM minima",
    ];
    let minima = hb(&count);
    let mine = dir.path().join("mine");
    std::fs::create_dir(&mine).unwrap();
    std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o555)).unwrap();
    let blocked = std::fs::write(shared.join("probe"), b"").is_err();
    // As root, `shared` stays root's (0555); nobody gets a directory of its own for outputs.
    let test = "reads_a_store_in_a_directory_it_may_not_write";
    let Some(prefix) = unprivileged(test, blocked, &mine, dir.path()) else {
        return;
    };
    let as_user = |args: &[&str]| hb_as(&prefix, args);
    let before = fingerprint(&db);
    let files = listing(&shared);
    let out = as_user(&["status", "--db", s(&db)]);
    assert_eq!(out.code, Some(0), "status: {out:?}");
    assert!(out.stdout.contains("explored"), "{}", out.stdout);
    let out = as_user(&count);
    assert_eq!(out.code, Some(0), "sql: {out:?}");
    assert_eq!(out.stdout, minima.stdout, "sql reads every minimum");
    let report = mine.join("report");
    let out = as_user(&["report", "--db", s(&db), "--out", s(&report)]);
    assert_eq!(out.code, Some(0), "report: {out:?}");
    assert!(report.join("index.html").exists());
    let graphml = mine.join("net.graphml");
    let out = as_user(&[
        "export",
        "--db",
        s(&db),
        "--format",
        "graphml",
        "--out",
        s(&graphml),
    ]);
    assert_eq!(out.code, Some(0), "export: {out:?}");
    assert!(fingerprint(&db) == before, "a read changed the store");
    assert_eq!(listing(&shared), files, "files appeared beside the store");
    // Writing commands are refused, naming the cause.
    refuses_to_write(&prefix, &db);
    assert!(fingerprint(&db) == before && listing(&shared) == files);
    // A store copied with a -wal file that holds a commit the main file lacks, and no -shm (as
    // after a crash, or a copy of a store in use): refused, directly and through a symbolic link,
    // never read as the main file alone.
    std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o755)).unwrap();
    let copied = dir.path().join("copied");
    std::fs::create_dir(&copied).unwrap();
    let c = Connection::open(&db).unwrap();
    c.pragma_update(None, "wal_autocheckpoint", 0).unwrap();
    c.execute("UPDATE job SET name = 'changed in the wal'", [])
        .unwrap();
    for suffix in ["", "-wal"] {
        let name = format!("results.db{suffix}");
        std::fs::copy(shared.join(&name), copied.join(&name)).unwrap();
    }
    drop(c);
    assert!(copied.join("results.db-wal").metadata().unwrap().len() > 0);
    let link = mine.join("link.db");
    std::os::unix::fs::symlink(copied.join("results.db"), &link).unwrap();
    std::fs::set_permissions(&copied, std::fs::Permissions::from_mode(0o555)).unwrap();
    let stored = copied.join("results.db");
    let copy_before = fingerprint(&stored);
    for store in [&stored, &link] {
        let out = as_user(&["sql", "--db", s(store), "--format", "csv", "SELECT name FROM job"]);
        assert_ne!(out.code, Some(0), "read without the -wal file's commit: {out:?}");
        assert!(
            out.stderr.contains(s(store)) && !out.stderr.contains("immutable"),
            "{}",
            out.stderr
        );
    }
    assert!(fingerprint(&stored) == copy_before);
    std::fs::set_permissions(&copied, std::fs::Permissions::from_mode(0o755)).unwrap();
}

/// `sql` runs read-only statements only: writes are refused with exit 2 and the store unchanged.
#[test]
fn sql_refuses_writing_statements() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("tiny.json"), "store.db");
    ok(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    let net = network(&db);
    for q in [
        "INSERT INTO minima (id, energy) VALUES (99, 0.0)",
        "DELETE FROM minima",
        "DELETE FROM queue WHERE state = 'explored'",
        "UPDATE edges SET barrier_forward = 0",
        "DROP TABLE edges",
        "DROP VIEW barriers",
        "CREATE TABLE t (a)",
        "ALTER TABLE minima ADD COLUMN x",
        "PRAGMA user_version = 7",
        "PRAGMA journal_mode = delete",
        "VACUUM",
        "REPLACE INTO lease (id, owner, host, pid, run, expires_at) VALUES (1, 'x', 'y', 1, 1, 1e12)",
        "WITH x AS (SELECT 1) DELETE FROM runs",
    ] {
        refused(
            &["sql", "--db", s(&db), q],
            2,
            "only read-only statements are allowed",
            &[&db],
        );
    }
    // A write after a read in one argument is never run (it is ignored: see the report).
    let before = fingerprint(&db);
    let _ = hb(&["sql", "--db", s(&db), "SELECT 1; DROP TABLE edges"]);
    assert!(fingerprint(&db) == before);
    assert_same_network(&net, &network(&db), "after refused writes");
    check_invariants(&db);
}

fn tiny_value() -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(data("tiny.json")).unwrap()).unwrap()
}

/// Bad job files: exit 2, the message names the field, and no store (or temporary) file is left.
#[test]
fn refuses_bad_job_files() {
    use serde_json::json;
    let with = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = tiny_value();
        f(&mut v);
        v.to_string()
    };
    let mut outside: Vec<f64> = (0..38).map(|i| 0.05 + 0.9 * (i as f64) / 38.0).collect();
    outside[6] = 1.5;
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "unknown field",
            with(&|v| v["colour"] = json!("red")),
            vec!["field `colour`", "unknown field"],
        ),
        (
            "missing field",
            with(&|v| drop(v.as_object_mut().unwrap().remove("seed"))),
            vec!["missing field `seed`"],
        ),
        (
            "missing start",
            with(&|v| drop(v.as_object_mut().unwrap().remove("start"))),
            vec!["missing field `start`"],
        ),
        (
            "wrong type",
            with(&|v| v["seed"] = json!("three")),
            vec!["field `seed`", "invalid type"],
        ),
        (
            "negative seed",
            with(&|v| v["seed"] = json!(-3)),
            vec!["field `seed`"],
        ),
        (
            "wrong method",
            with(&|v| v["method"] = json!("slow")),
            vec!["field `method`", "slow"],
        ),
        (
            "negative dt",
            with(&|v| v["params"] = json!({"climb": {"dt": -0.1}})),
            vec!["field `params.climb.dt`", "-0.1"],
        ),
        (
            "nu 0.5",
            with(&|v| v["params"] = json!({"climb": {"nu": 0.5}})),
            vec!["field `params.climb.nu`", "0.5"],
        ),
        (
            "images 1",
            with(&|v| v["params"] = json!({"climb": {"images": 1}})),
            vec!["field `params.climb.images`"],
        ),
        (
            "stability at the Euler limit",
            with(&|v| v["params"] = json!({"climb": {"stability": 2.0}})),
            vec!["field `params.climb.stability`", "below 2"],
        ),
        (
            "zero max_move",
            with(&|v| v["params"] = json!({"climb": {"max_move": 0.0}})),
            vec!["field `params.climb.max_move`", "above 0"],
        ),
        (
            "negative stiff descent tolerance",
            with(&|v| v["params"] = json!({"descent": {"stiff": {"tol": -1e-7}}})),
            vec!["field `params.descent.stiff.tol`", "-0.0000001"],
        ),
        (
            "unknown stiff descent field",
            with(&|v| v["params"] = json!({"descent": {"stiff": {"after": 10}}})),
            vec!["params.descent.stiff.after", "unknown field"],
        ),
        (
            "stiff descent without the flow it switches from",
            with(&|v| {
                v["method"] = json!("paper");
                v["params"] = json!({"descent": {"stiff": {"after_steps": 10, "tol": 1e-7, "max_dim": 64}}});
            }),
            vec!["field `params.descent.stiff`", "needs params.descent.flow_tol"],
        ),
        (
            "params.method against method",
            with(&|v| {
                v["method"] = json!("fast");
                v["params"] = json!({"method": "paper"});
            }),
            vec!["field `params.method`", "differs from the job's `method`"],
        ),
        (
            // A cell grid of the disks' size would have 10^12 cells: this aborted for want of
            // memory before session 17 coarsened the grid.
            "tiny disks in a huge box, never jammed",
            with(&|v| v["system"] = json!({"radii": vec![1e-4; 100], "box": [100.0, 100.0]})),
            vec!["no jammed minimum from random seeds"],
        ),
        (
            "unknown param",
            with(&|v| v["params"] = json!({"climb": {"speed": 1}})),
            vec!["field `params.climb.speed`", "unknown field"],
        ),
        (
            "param wrong type",
            with(&|v| v["params"] = json!({"climb": {"images": "many"}})),
            vec!["params.climb.images"],
        ),
        (
            "unknown kicks",
            with(&|v| v["params"] = json!({"kicks": "sideways"})),
            vec!["field `params.kicks`", "expected `random` or `stratified`"],
        ),
        (
            "zero strings",
            with(&|v| v["strings_per_minimum"] = json!(0)),
            vec!["field `strings_per_minimum`"],
        ),
        (
            "zero budget",
            with(&|v| v["explored_minima"] = json!(0)),
            vec!["field `explored_minima`"],
        ),
        (
            "negative radius",
            with(&|v| v["system"] = json!({"radii": [0.1, -0.05, 0.1]})),
            vec!["field `system`", "radius 1"],
        ),
        (
            "radius too big",
            with(&|v| v["system"] = json!({"radii": [0.1, 0.7]})),
            vec!["field `system`", "does not fit"],
        ),
        (
            "no radii",
            with(&|v| v["system"] = json!({"radii": []})),
            vec!["field `system`", "at least one disk"],
        ),
        (
            "radius not a number",
            with(&|v| v["system"] = json!({"radii": [0.1, "big"]})),
            vec!["field `system.radii[1]`"],
        ),
        (
            "too many disks",
            with(&|v| v["system"] = json!({"disks": 20000})),
            vec!["field `system`", "between 2 and 4096 disks, got 20000"],
        ),
        (
            "too many radii",
            with(&|v| v["system"] = json!({"radii": vec![0.001; 5000]})),
            vec!["field `system`", "at most 4096 disks", "got 5000"],
        ),
        (
            "more climbing images than memory allows",
            with(&|v| v["params"] = json!({"climb": {"images": 1_000_000_000u64}})),
            vec![
                "field `params.climb.images`",
                "must be at most 220752 for 19 disks",
                "got 1000000000",
            ],
        ),
        (
            "more descent images than memory allows",
            with(&|v| v["params"] = json!({"descent": {"images": 300_000}})),
            vec!["field `params.descent.images`", "at most 220752 for 19 disks"],
        ),
        (
            "more strings of a minimum than memory allows",
            with(&|v| v["strings_per_minimum"] = json!(1_000_000)),
            vec![
                "field `strings_per_minimum`",
                "at most 441505 with 16 images for 19 disks",
            ],
        ),
        (
            "two descent images",
            with(&|v| v["params"] = json!({"descent": {"images": 2}})),
            vec!["field `params.descent.images`", "at least 3, got 2"],
        ),
        (
            "radii not a list",
            with(&|v| v["system"] = json!({"radii": 0.1})),
            vec!["field `system.radii`"],
        ),
        (
            "disks and radii",
            with(&|v| v["system"] = json!({"disks": 19, "radii": [0.1, 0.1]})),
            vec!["field `system`", "not both"],
        ),
        (
            "one disk",
            with(&|v| v["system"] = json!({"disks": 1})),
            vec!["field `system`", "between 2 and 4096 disks, got 1"],
        ),
        (
            "coords outside the box",
            with(&|v| v["start"] = json!({"coords": outside})),
            vec!["field `start.coords`", "disk 3", "outside the box"],
        ),
        (
            "coords wrong length",
            with(&|v| v["start"] = json!({"coords": [0.5, 0.5, 0.5]})),
            vec!["field `start.coords`", "has 3 numbers", "needs 38"],
        ),
        (
            "two starts",
            with(&|v| v["start"] = json!({"random_seed": 1, "coords": [0.5, 0.5]})),
            vec!["field `start`", "not both"],
        ),
        (
            "not JSON",
            "{\"name\": \"tiny\", seed: 3".to_string(),
            vec!["not valid JSON"],
        ),
        (
            "JSON not an object",
            "[1, 2, 3]".to_string(),
            vec!["a job file is a JSON object"],
        ),
        ("empty file", String::new(), vec!["not valid JSON"]),
        (
            "a repeated key",
            {
                let text = serde_json::to_string(&tiny_value()).unwrap();
                text.replacen('{', r#"{"method": "paper", "#, 1)
            },
            vec!["not valid JSON", "the key `method` appears twice"],
        ),
        (
            "a repeated nested key",
            with(&|v| v["params"] = json!({"climb": {"nu": 3.0}})).replacen(
                r#""nu":3.0"#,
                r#""nu":3.0,"nu":2.0"#,
                1,
            ),
            vec!["not valid JSON", "the key `nu` appears twice"],
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (k, (what, text, needles)) in cases.iter().enumerate() {
        let sub = dir.path().join(format!("case{k}"));
        std::fs::create_dir(&sub).unwrap();
        let job = sub.join("job.json");
        std::fs::write(&job, text).unwrap();
        let db = sub.join("store.db");
        let out = hb(&["init", "--job", s(&job), "--db", s(&db)]);
        assert_eq!(out.code, Some(2), "{what}: exit code; stderr:\n{}", out.stderr);
        for needle in needles {
            assert!(
                out.stderr.contains(needle),
                "{what}: stderr lacks {needle:?}:\n{}",
                out.stderr
            );
        }
        assert!(
            out.stderr.contains("job.json"),
            "{what}: the message names the file"
        );
        assert_eq!(
            listing(&sub),
            BTreeSet::from(["job.json".to_string()]),
            "{what}: init left files behind"
        );
    }
    // A job file that does not exist.
    let out = refused(
        &[
            "init",
            "--job",
            s(&dir.path().join("nope.json")),
            "--db",
            s(&dir.path().join("x.db")),
        ],
        2,
        "cannot read",
        &[],
    );
    assert!(!dir.path().join("x.db").exists(), "{}", out.stderr);
}

// ---------------------------------------------------------------------------------------------
// The lease and readers.

/// While one run holds the store, a second `run` or `resume` is refused with exit 4 and a clear
/// message; the first run finishes normally and no minimum is explored twice.
#[test]
fn second_run_is_refused_while_one_runs() {
    let t = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("small.json"), "busy.db");
    let mut first = spawn(&["run", "--db", s(&db), "--workers", "1", "--quiet"]);
    let v = wait_running(&db, &mut first, 0, Duration::from_secs(30));
    assert_eq!(v["running"]["pid"].as_i64(), Some(first.0.id() as i64), "{v}");
    let text = ok(&["status", "--db", s(&db)]).stdout;
    assert!(
        text.contains(&format!("running  yes: pid {}", first.0.id())),
        "{text}"
    );
    for command in ["run", "resume"] {
        let out = hb(&[command, "--db", s(&db), "--workers", "1", "--quiet"]);
        if first.0.try_wait().unwrap().is_some() {
            panic!("the first run ended before the second was refused; make small.json longer");
        }
        assert_eq!(out.code, Some(4), "second {command}: {out:?}");
        for needle in [
            "is being run by".to_string(),
            format!("pid {}", first.0.id()),
            "a second run is refused".to_string(),
        ] {
            assert!(
                out.stderr.contains(&needle),
                "second {command}: lacks {needle:?}: {}",
                out.stderr
            );
        }
    }
    let code = wait_for(&mut first, Duration::from_secs(120));
    assert_eq!(code, Some(0), "first run: {}", child_stderr(&mut first));
    let facts = check_invariants(&db);
    let c = open_ro(&db);
    // The refused runs left no trace: one init, one run, which explored everything.
    assert_eq!(
        rows(&c, "SELECT command, stop_reason FROM runs ORDER BY id"),
        ["'init'|'initialised'", "'run'|'budget'"]
    );
    assert_eq!(
        int(
            &c,
            "SELECT COUNT(*) FROM queue WHERE state = 'explored' AND run = 2"
        ),
        facts.explored
    );
    assert_eq!(
        int(
            &c,
            "SELECT COUNT(*) FROM (SELECT minimum, string_index FROM string_attempts GROUP BY 1, 2)"
        ),
        facts.attempts
    );
    eprintln!(
        "second_run_is_refused_while_one_runs: {:.1} s",
        t.elapsed().as_secs_f64()
    );
}

/// What any reader must see at any instant: whole minima only.
const CONSISTENCY: &str = "SELECT
  (SELECT COUNT(*) FROM queue WHERE state = 'explored') AS explored,
  (SELECT COUNT(*) FROM queue q WHERE q.state = 'explored'
     AND (SELECT COUNT(*) FROM string_attempts a WHERE a.minimum = q.minimum) != (SELECT json_extract(resolved, '$.strings_per_minimum') FROM job)) AS partial_minima,
  (SELECT COUNT(*) FROM string_attempts a WHERE a.minimum NOT IN (SELECT minimum FROM queue WHERE state = 'explored')) AS orphan_attempts,
  (SELECT COUNT(*) FROM string_attempts a WHERE a.saddle IS NOT NULL AND a.saddle NOT IN (SELECT id FROM saddles)) AS missing_saddles,
  (SELECT COUNT(*) FROM edges e WHERE e.saddle NOT IN (SELECT id FROM saddles)
     OR e.from_minimum NOT IN (SELECT id FROM minima) OR e.to_minimum NOT IN (SELECT id FROM minima)) AS dangling_edges,
  (SELECT COUNT(*) FROM saddles s WHERE s.minimum NOT IN (SELECT minimum FROM queue WHERE state = 'explored')) AS saddles_of_unexplored,
  (SELECT COUNT(*) FROM minima m WHERE m.parent IS NOT NULL AND m.parent NOT IN (SELECT minimum FROM queue WHERE state = 'explored')) AS minima_of_unexplored,
  (SELECT COUNT(*) FROM minima) AS minima";

/// Returns (explored, minima) after checking that the snapshot is whole.
fn check_consistency_row(names: &[String], values: &[i64], who: &str) -> (i64, i64) {
    for (n, v) in names.iter().zip(values) {
        if n != "explored" && n != "minima" {
            assert_eq!(*v, 0, "{who} saw {n} = {v}");
        }
    }
    (values[0], values[values.len() - 1])
}

fn consistency_by_connection(c: &Connection, who: &str) -> (i64, i64) {
    let tx = c.unchecked_transaction().unwrap();
    let mut st = tx.prepare(CONSISTENCY).unwrap();
    let names: Vec<String> = st.column_names().iter().map(|n| n.to_string()).collect();
    let values: Vec<i64> = st
        .query_row([], |r| {
            (0..names.len())
                .map(|i| r.get(i))
                .collect::<rusqlite::Result<Vec<i64>>>()
        })
        .unwrap_or_else(|e| panic!("{who}: {e}"));
    // And, in the same snapshot, every edge's rows exist with the energies the barriers say.
    let bad: i64 = tx
        .query_row(
            "SELECT COUNT(*) FROM edges e LEFT JOIN saddles s ON s.id = e.saddle
             LEFT JOIN minima m ON m.id = e.from_minimum
             WHERE s.id IS NULL OR m.id IS NULL OR e.barrier_forward != s.energy - m.energy",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(bad, 0, "{who}: edges without their rows");
    drop(st);
    tx.commit().unwrap();
    check_consistency_row(&names, &values, who)
}

/// Readers (`hydra-batch sql`, `status`, a fresh and a long-lived rusqlite read-only connection)
/// polled while a run goes on never fail and never see a minimum half written.
#[test]
fn readers_during_a_run() {
    let t = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("small.json"), "read.db");
    let long_lived = open_ro(&db);
    let mut child = spawn(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    let (mut polls, mut last_explored, mut seen) = (0u32, 0i64, BTreeSet::new());
    while child.0.try_wait().unwrap().is_none() {
        let out = hb(&["sql", "--db", s(&db), "--format", "json", CONSISTENCY]);
        assert_eq!(out.code, Some(0), "sql during a run failed: {}", out.stderr);
        let v: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
        let row = v[0].as_object().unwrap();
        let names: Vec<String> = [
            "explored",
            "partial_minima",
            "orphan_attempts",
            "missing_saddles",
            "dangling_edges",
            "saddles_of_unexplored",
            "minima_of_unexplored",
            "minima",
        ]
        .iter()
        .map(|n| n.to_string())
        .collect();
        let values: Vec<i64> = names.iter().map(|n| row[n].as_i64().unwrap()).collect();
        let (e1, _) = check_consistency_row(&names, &values, "hydra-batch sql");
        let out = hb(&["status", "--db", s(&db), "--json"]);
        assert_eq!(out.code, Some(0), "status during a run failed: {}", out.stderr);
        let (e2, _) = consistency_by_connection(&open_ro(&db), "a fresh connection");
        let (e3, _) = consistency_by_connection(&long_lived, "a long-lived connection");
        let explored = e1.max(e2).max(e3);
        assert!(
            e1 >= last_explored && e2 >= e1 && e3 >= e2,
            "explored went back: {last_explored} {e1} {e2} {e3}"
        );
        last_explored = explored;
        seen.insert(explored);
        polls += 1;
    }
    assert_eq!(
        child.0.wait().unwrap().code(),
        Some(0),
        "{}",
        child_stderr(&mut child)
    );
    assert!(polls >= 20, "only {polls} polls during the run");
    assert!(seen.len() >= 3, "the readers saw only explored counts {seen:?}");
    check_invariants(&db);
    eprintln!(
        "readers_during_a_run: {polls} polls, explored counts seen {seen:?}, {:.1} s",
        t.elapsed().as_secs_f64()
    );
}

// ---------------------------------------------------------------------------------------------
// Bugs found (each fails today; see the report).

/// BUG: `edges.barrier_backward` is documented as E(saddle) - E(to_minimum), but when the far side
/// of a saddle is identified with a minimum already known, the runner stores
/// `s.energy - far.energy` (the energy of the state the descent reached, within the identity
/// tolerance of the stored minimum), not the stored minimum's energy (src/runner/mod.rs, the
/// `EdgeRow { barrier_backward: s.energy - far.energy, .. }`). The `barriers` view then shows
/// `saddle_energy - to_energy != barrier_backward`. Usually off by ~1e-20 (relative 1e-15), but
/// not always: when the far descent did not converge (far_converged = 0) and is still identified
/// with a known minimum, the error is that of the unconverged state. In jobs/demo.json (12 x 64),
/// edge 68 (8 -> saddle 68 -> 38, far_converged 0) stores barrier_backward 8.936e-7 while
/// E(saddle 68) - E(minimum 38) = 1.018e-6: 12 % low.
#[test]
fn regression_barrier_backward_is_saddle_minus_stored_to_energy() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("small.json"), "b.db");
    ok(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    let facts = check_invariants(&db);
    assert!(
        facts.inexact_backward.is_empty(),
        "barrier_backward != E_saddle - E_to exactly:\n{}",
        facts.inexact_backward.join("\n")
    );
}

/// BUG: `sql --format json` turns each row into a JSON object keyed by column name, so columns
/// with the same name collapse into one key (the last one wins): `SELECT m.id, s.id ...` loses
/// the minima ids without a word.
#[test]
fn regression_sql_json_keeps_every_column() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("tiny.json"), "j.db");
    let out = ok(&[
        "sql",
        "--db",
        s(&db),
        "--format",
        "json",
        "SELECT 1 AS id, 2 AS id",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
    let text = v.to_string();
    assert!(
        text.contains('1') && text.contains('2'),
        "a column was dropped: {}",
        out.stdout
    );
}

/// A store whose stored job the checks of `init` refuse (written by another version, or edited):
/// `run` and `resume` stop with exit 2 and the field, before a run begins, and change nothing.
#[test]
fn refuses_a_stored_job_that_init_would_refuse() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("tiny.json"), "x.db");
    {
        let c = Connection::open(&db).unwrap();
        c.execute(
            // A kick larger than half the box (harmless if unchecked: the strings leave the box).
            "UPDATE job SET resolved = json_set(resolved, '$.params.kick', 0.9)",
            [],
        )
        .unwrap();
        c.close().unwrap();
    }
    for command in ["run", "resume"] {
        let out = refused(
            &[command, "--db", s(&db), "--workers", "1", "--quiet"],
            2,
            "the stored job is not usable",
            &[&db],
        );
        for want in ["field `params.kick`", "0.9 is larger than half the box"] {
            assert!(
                out.stderr.contains(want),
                "{command}: lacks {want:?}:\n{}",
                out.stderr
            );
        }
        assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    }
}

/// A stored job that does not read as a job at all (not JSON, a field no version wrote, not text,
/// or no job row) is bad input as a wrong job file is: exit 2 with the parser's message, for every
/// command that reads it, and nothing changed or written.
#[test]
fn refuses_a_stored_job_that_does_not_parse() {
    let dir = tempfile::tempdir().unwrap();
    for (name, edit, want) in [
        (
            "garbage.db",
            "UPDATE job SET resolved = 'garbage'",
            "the stored job does not parse",
        ),
        (
            "unknown.db",
            "UPDATE job SET resolved = json_set(resolved, '$.zzz', 1)",
            "unknown field `zzz`",
        ),
        (
            "blob.db",
            "UPDATE job SET resolved = x'7b7d'",
            "the stored job is a blob",
        ),
        ("none.db", "DELETE FROM job", "the store has no job"),
    ] {
        let db = init_store(dir.path(), &data("tiny.json"), name);
        let dest = dir.path().join(format!("{name}.out"));
        {
            let c = Connection::open(&db).unwrap();
            c.execute(edit, []).unwrap();
            c.close().unwrap();
        }
        for args in [
            vec!["run", "--db", s(&db), "--workers", "1", "--quiet"],
            vec!["resume", "--db", s(&db), "--workers", "1", "--quiet"],
            vec!["status", "--db", s(&db)],
            vec!["report", "--db", s(&db), "--out", s(&dest)],
            vec!["export", "--db", s(&db), "--format", "csv", "--out", s(&dest)],
        ] {
            let out = refused(&args, 2, want, &[&db]);
            assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
            assert!(!dest.exists(), "{args:?} wrote {}", dest.display());
        }
    }
}

/// Another connection holding SQLite's write lock past the store's busy timeout (10 s) makes
/// `run` stop as a leased store does: exit 4, a message that says so, and nothing written. The
/// same store then says, when a claim is left without a live run, that `resume` explores it again.
#[test]
fn a_store_locked_by_another_connection_is_busy() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), &data("tiny.json"), "x.db");
    let c = Connection::open(&db).unwrap();
    c.execute_batch("BEGIN IMMEDIATE").unwrap();
    refused(
        &["run", "--db", s(&db), "--workers", "1", "--quiet"],
        4,
        "another connection holds a write lock",
        &[&db],
    );
    c.execute_batch("ROLLBACK").unwrap();
    c.close().unwrap();
    // What a run killed after its claims leaves (claims, no lease held), with work left: the
    // budget raised past what tiny.json explores (3 minima, 4 more queued).
    ok(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    let c = Connection::open(&db).unwrap();
    c.execute_batch(
        "UPDATE job SET resolved = json_set(resolved, '$.explored_minima', 50);
         UPDATE queue SET state = 'claimed' WHERE state = 'queued';",
    )
    .unwrap();
    let claimed: i64 = c
        .query_row("SELECT COUNT(*) FROM queue WHERE state = 'claimed'", [], |r| {
            r.get(0)
        })
        .unwrap();
    c.close().unwrap();
    assert!(claimed > 0, "tiny.json left nothing queued");
    let text = ok(&["status", "--db", s(&db)]).stdout;
    assert!(
        text.contains(&format!(
            "claimed {claimed} by a run that stopped; `resume` explores them again"
        )) && text.contains("s left once resumed")
            && text.contains("running  no"),
        "{text}"
    );
}

/// BUG: on a store where nothing is left to explore (queue empty, budget not reached) `status`
/// still prints "about N s left": src/cli/batch.rs computes
/// `remaining = (budget - explored).max(0).min(explored + queued + claimed)`, where `explored +`
/// does not belong (remaining can never exceed queued + claimed).
#[test]
fn regression_status_on_an_exhausted_store() {
    let dir = tempfile::tempdir().unwrap();
    // An exhausted store, made deterministic by hand (which job runs dry depends on the physics):
    // finish tiny.json, raise the budget to 50 and empty the queue; `run` agrees nothing is left.
    let db = init_store(dir.path(), &data("tiny.json"), "x.db");
    ok(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    {
        let c = Connection::open(&db).unwrap();
        c.execute_batch(
            "UPDATE job SET resolved = json_set(resolved, '$.explored_minima', 50);
             DELETE FROM queue WHERE state = 'queued';",
        )
        .unwrap();
        c.close().unwrap();
    }
    let out = ok(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    assert!(out.stderr.contains("nothing left to explore"), "{}", out.stderr);
    let v = status_json(&db);
    assert_eq!(v["counts"]["queued"].as_i64(), Some(0));
    let text = ok(&["status", "--db", s(&db)]).stdout;
    assert!(
        !text.contains("s left") && v["eta_seconds"].as_f64().unwrap_or(0.0) == 0.0,
        "nothing is left to explore, yet:\n{text}\neta_seconds = {}",
        v["eta_seconds"]
    );
}

/// `params.identity.floppy = "contacts"` (`numerics::identity::Floppy`): a saddle without
/// non-rattlers is compared on the disks that press on something, so copies that differ only in
/// where free disks sit are stored once. The same strings under both rules (the same two minima
/// explored, the same seeds; three saddles without non-rattlers at distinct energies, one of them
/// in three copies under model.md's rule): under model.md's rule the README's query finds copies with the same edge and energies
/// equal to 12 digits, and the library's rule would merge some stored pairs (else the case would
/// not test the option); under the option neither finds any, every saddle of the other store
/// keeps its energy here (to 1e-12: nothing merged that differs), and the option is kept in the
/// store's resolved job (what `resume` uses).
#[test]
fn floppy_contacts_stores_the_saddle_once() {
    use hydra_batch::numerics::identity::{Floppy, Identity};
    use hydra_batch::numerics::jamming;
    let dir = tempfile::tempdir().unwrap();
    let disks = HertzDisks::paper();
    let contacts = Identity {
        floppy: Floppy::Contacts,
        ..Identity::default()
    };
    // (pairs of stored saddles that the option takes as one, the README's query, energies)
    let run = |floppy: &str| {
        let job = dir.path().join(format!("{floppy}.json"));
        std::fs::write(
            &job,
            format!(
                r#"{{"name":"dup","seed":1,"start":{{"random_seed":1}},"explored_minima":2,"strings_per_minimum":12,"method":"fast","params":{{"identity":{{"floppy":"{floppy}"}}}}}}"#
            ),
        )
        .unwrap();
        let db = init_store(dir.path(), &job, &format!("{floppy}.db"));
        ok(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
        let c = open_ro(&db);
        let stored = rows(
            &c,
            "SELECT json_extract(resolved, '$.params.identity.floppy') FROM job",
        );
        assert_eq!(stored, [format!("'{floppy}'")], "the resolved job's identity");
        let saddles: Vec<(i64, f64, Vec<f64>)> = c
            .prepare("SELECT id, energy, coords FROM saddles ORDER BY id")
            .unwrap()
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get::<_, String>(2)?)))
            .unwrap()
            .map(|r| {
                let (id, e, text) = r.unwrap();
                (id, e, serde_json::from_str(&text).unwrap())
            })
            .collect();
        let rattlers: Vec<Vec<bool>> = saddles
            .iter()
            .map(|(_, _, x)| jamming::rattlers(&disks, x).0)
            .collect();
        let mut pairs = Vec::new();
        for a in 0..saddles.len() {
            for b in a + 1..saddles.len() {
                if contacts.same(&disks, &saddles[b].2, &rattlers[b], &saddles[a].2, &rattlers[a]) {
                    pairs.push((saddles[a].0, saddles[b].0));
                }
            }
        }
        let copies = rows(
            &c,
            "SELECT e.from_minimum, e.to_minimum, printf('%.12e', s.energy) AS energy, count(*) AS copies
             FROM edges e JOIN saddles s ON s.id = e.saddle
             WHERE s.n_rattlers = json_array_length(s.coords) / 2
             GROUP BY 1, 2, 3 HAVING copies > 1",
        );
        (pairs, copies, saddles.iter().map(|s| s.1).collect::<Vec<f64>>())
    };
    let (pairs, copies, all_energies) = run("all_disks");
    assert!(
        !pairs.is_empty() && !copies.is_empty(),
        "under model.md's rule the case stores no copies: {pairs:?}, {copies:?}"
    );
    let (pairs, copies, energies) = run("contacts");
    assert!(
        pairs.is_empty(),
        "saddles stored apart that are the same state: {pairs:?}"
    );
    assert!(copies.is_empty(), "copies on one edge: {copies:?}");
    for e in all_energies {
        assert!(
            energies.iter().any(|f| ((f - e) / e).abs() < 1e-12),
            "a saddle at E = {e:e} was merged into another: {energies:?}"
        );
    }
}

/// BUG (suspicious): a job file that is a JSON array is read positionally (serde accepts a
/// sequence for a struct; `deny_unknown_fields` does not stop it), so
/// `["tiny", null, 3, "hydra", null, {"random_seed": 1}, 3, 6, "fast", null]` is a valid job.
#[test]
fn regression_job_file_must_be_an_object() {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("array.json");
    std::fs::write(
        &job,
        r#"["tiny", null, 3, "hydra", null, {"random_seed": 1}, 3, 6, "fast", null]"#,
    )
    .unwrap();
    let db = dir.path().join("a.db");
    let out = hb(&["init", "--job", s(&job), "--db", s(&db)]);
    assert_eq!(
        out.code,
        Some(2),
        "a JSON array was accepted as a job: {}",
        out.stderr
    );
    assert!(!db.exists());
}

/// BUG: the lease is renewed only while the runner waits more than lease_ttl / 4 (15 s) for one
/// minimum's strings; `commit_exploration` does not extend it, and `last_renewal` is reset after
/// every commit (src/runner/mod.rs). So in a run whose minima each take under 15 s the lease
/// expires 60 s after the run began: `status` then says "running no", and a second `run` is
/// accepted, takes the lease, and the first run dies with "lost the lease" (exit 1).
/// Takes about 70 s of two busy cores: `cargo test --test store -- --ignored bug_lease`.
#[test]
#[ignore = "slow: ~70 s (regression: the lease expired after 60 s of a healthy run)"]
fn lease_is_kept_through_a_long_run() {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("long.json");
    std::fs::write(
        &job,
        r#"{"name":"long","seed":3,"start":{"random_seed":1},"explored_minima":1000,"strings_per_minimum":16,"method":"fast"}"#,
    )
    .unwrap();
    let db = init_store(dir.path(), &job, "long.db");
    let mut first = spawn(&["run", "--db", s(&db), "--workers", "1", "--quiet"]);
    wait_running(&db, &mut first, 0, Duration::from_secs(30));
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(65) {
        if let Some(status) = first.0.try_wait().unwrap() {
            panic!(
                "the first run ended ({status}) after {:.0} s, before the lease could expire: {}",
                t.elapsed().as_secs_f64(),
                child_stderr(&mut first)
            );
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    let v = status_json(&db);
    let second = hb(&[
        "run",
        "--db",
        s(&db),
        "--workers",
        "1",
        "--quiet",
        "--stop-after",
        "1",
    ]);
    let first_code = wait_for(&mut first, Duration::from_secs(300));
    let first_err = child_stderr(&mut first);
    assert!(
        !v["running"].is_null() && second.code == Some(4) && first_code == Some(0),
        "65 s into a healthy run: status running = {}, a second run exited {:?} ({}), \
         the first run exited {first_code:?} ({})",
        v["running"],
        second.code,
        second.stderr.trim(),
        first_err.trim()
    );
}
