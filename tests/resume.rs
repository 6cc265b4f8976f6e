//! Interruptions of the batch runner through the `hydra-batch` binary: SIGKILL at random instants,
//! SIGINT and SIGTERM, and `--stop-after`, each followed by `resume` until done; the network must
//! be identical to that of an uninterrupted run, with no minimum explored twice and no string
//! attempt lost.
//!
//! Jobs: tests/data/small.json (about 5-10 s uninterrupted), tests/data/tiny.json (about 1.5 s).
//! The 50-kill version is `#[ignore]`d: `cargo test --test resume -- --ignored kill_50`.
//! Tests named `regression_*` guard defects found and fixed in src/.

use rusqlite::types::Value;
use rusqlite::{Connection, OpenFlags};
use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_hydra-batch");

// ---------------------------------------------------------------------------------------------
// Helpers (tests/store.rs has its own copy: tests/common is not ours to edit).

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

#[derive(Debug)]
struct Out {
    code: Option<i32>,
    stderr: String,
}

fn hb(args: &[&str]) -> Out {
    let out = Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("spawn hydra-batch");
    Out {
        code: out.status.code(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn ok(args: &[&str]) -> Out {
    let out = hb(args);
    assert_eq!(out.code, Some(0), "hydra-batch {args:?} failed:\n{}", out.stderr);
    out
}

fn init_store(dir: &Path, job: &str, name: &str) -> PathBuf {
    let db = dir.join(name);
    ok(&["init", "--job", s(&data(job)), "--db", s(&db)]);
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

fn child_stderr(child: &mut Guard) -> String {
    use std::io::Read;
    let mut text = String::new();
    if let Some(mut e) = child.0.stderr.take() {
        let _ = e.read_to_string(&mut text);
    }
    text
}

fn status_json(db: &Path) -> serde_json::Value {
    let out = Command::new(BIN)
        .args(["status", "--db", s(db), "--json"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Wait until `status --json` shows the store running with at least `explored` minima explored.
fn wait_running(db: &Path, child: &mut Guard, explored: i64, limit: Duration) -> serde_json::Value {
    let t = Instant::now();
    loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            panic!(
                "the run ended ({status}) before it was seen running: {}",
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
        Value::Real(r) => format!("f{:016x}", r.to_bits()),
        Value::Text(t) => format!("'{t}'"),
        Value::Blob(b) => format!("blob{b:?}"),
    }
}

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

/// The network: what must be identical between runs of one job (no seconds, no timestamps).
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

/// The network of an uninterrupted run of `job` (2 workers), computed once per test binary.
fn reference(job: &str) -> Network {
    static CACHE: Mutex<BTreeMap<String, Network>> = Mutex::new(BTreeMap::new());
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(n) = cache.get(job) {
        return n.clone();
    }
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), job, "reference.db");
    let t = Instant::now();
    ok(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    eprintln!("reference run of {job}: {:.1} s", t.elapsed().as_secs_f64());
    check_whole(&db, true);
    let n = network(&db);
    cache.insert(job.to_string(), n.clone());
    n
}

/// What holds at every instant, even right after a SIGKILL: integrity, whole minima only (every
/// explored minimum has all its strings, nothing else has any), no dangling rows. With `ended`
/// (a run ended normally), no claims are left either. Returns the explored count.
fn check_whole(db: &Path, ended: bool) -> i64 {
    let c = open_ro(db);
    let integrity: String = c.query_row("PRAGMA integrity_check", [], |r| r.get(0)).unwrap();
    assert_eq!(integrity, "ok", "{}: integrity_check", db.display());
    assert!(
        rows(&c, "PRAGMA foreign_key_check").is_empty(),
        "foreign_key_check"
    );
    let k = int(
        &c,
        "SELECT json_extract(resolved, '$.strings_per_minimum') FROM job",
    );
    for (what, sql) in [
        (
            "explored minima without all their strings",
            "SELECT COUNT(*) FROM queue q WHERE q.state = 'explored' AND (
               (SELECT COUNT(*) FROM string_attempts a WHERE a.minimum = q.minimum) != ?1
               OR (SELECT MAX(string_index) FROM string_attempts a WHERE a.minimum = q.minimum) != ?1 - 1)",
        ),
        (
            "attempts of unexplored minima",
            "SELECT COUNT(*) FROM string_attempts a WHERE ?1 > 0 AND a.minimum NOT IN
               (SELECT minimum FROM queue WHERE state = 'explored')",
        ),
        (
            "saddles of unexplored minima",
            "SELECT COUNT(*) FROM saddles s WHERE ?1 > 0 AND s.minimum NOT IN
               (SELECT minimum FROM queue WHERE state = 'explored')",
        ),
        (
            "minima found from unexplored minima",
            "SELECT COUNT(*) FROM minima m WHERE ?1 > 0 AND m.parent IS NOT NULL AND m.parent NOT IN
               (SELECT minimum FROM queue WHERE state = 'explored')",
        ),
        (
            "new saddles not credited once",
            "SELECT ABS((SELECT COUNT(*) FROM saddles) - (SELECT COUNT(*) FROM string_attempts
               WHERE new_saddle AND ?1 > 0))",
        ),
        (
            "gaps in ids",
            "SELECT (SELECT COALESCE(MAX(id), 0) - COUNT(*) FROM minima) + (SELECT COALESCE(MAX(id), 0) - COUNT(*)
               FROM saddles) + (SELECT COALESCE(MAX(id), 0) - COUNT(*) FROM edges) + 0 * ?1",
        ),
        (
            "explored minima not committed by a recorded run",
            "SELECT COUNT(*) FROM queue WHERE state = 'explored' AND ?1 > 0 AND run NOT IN (SELECT id FROM runs)",
        ),
    ] {
        let n: i64 = c.query_row(sql, [k], |r| r.get(0)).unwrap_or_else(|e| panic!("{sql}: {e}"));
        assert_eq!(n, 0, "{}: {what}", db.display());
    }
    if ended {
        assert_eq!(
            int(&c, "SELECT COUNT(*) FROM queue WHERE state = 'claimed'"),
            0,
            "claims left"
        );
        assert_eq!(int(&c, "SELECT COUNT(*) FROM lease"), 0, "lease left");
    }
    int(&c, "SELECT COUNT(*) FROM queue WHERE state = 'explored'")
}

/// A small deterministic generator for the kill instants (printed, so a failure can be replayed).
struct XorShift(u64);

impl XorShift {
    fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

// ---------------------------------------------------------------------------------------------
// SIGKILL.

/// Kill runs of small.json with SIGKILL after random delays of 0.1-3 s, `kills` times in all,
/// resuming after each; whenever a store reaches its budget its network is compared with the
/// uninterrupted run's, and a new store is started until all the kills are done.
fn kill_and_resume(kills: usize, seed: u64) {
    let t0 = Instant::now();
    let want = reference("small.json");
    let dir = tempfile::tempdir().unwrap();
    let mut rng = XorShift(seed);
    let (mut done, mut rounds) = (0usize, 0usize);
    while done < kills {
        rounds += 1;
        let db = init_store(dir.path(), "small.json", &format!("kill-{rounds}.db"));
        let (mut command, mut log) = ("run", Vec::new());
        while done < kills {
            let delay = Duration::from_secs_f64(0.1 + 2.9 * rng.next_f64());
            let mut child = spawn(&[command, "--db", s(&db), "--workers", "2", "--quiet"]);
            let t = Instant::now();
            while t.elapsed() < delay && child.0.try_wait().unwrap().is_none() {
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = child.0.kill();
            let status = child.0.wait().unwrap();
            command = "resume";
            let explored = check_whole(&db, false);
            if status.signal() == Some(9) {
                done += 1;
                log.push(format!("{:.2}s->{explored}", delay.as_secs_f64()));
            } else {
                assert_eq!(
                    status.code(),
                    Some(0),
                    "a run failed: {}",
                    child_stderr(&mut child)
                );
                log.push(format!("finished->{explored}"));
                break;
            }
        }
        // Carry on to the end.
        ok(&["resume", "--db", s(&db), "--workers", "2", "--quiet"]);
        check_whole(&db, true);
        eprintln!("round {rounds}: kill instants -> explored: {}", log.join(", "));
        assert_same_network(
            &want,
            &network(&db),
            &format!("round {rounds} ({})", log.join(", ")),
        );
        // Killed runs never recorded an end; the last one did.
        let c = open_ro(&db);
        let runs = rows(&c, "SELECT command, stop_reason FROM runs ORDER BY id");
        assert_eq!(
            runs.last().map(String::as_str),
            Some("'resume'|'budget'"),
            "{runs:?}"
        );
    }
    eprintln!(
        "kill_and_resume: {done} kills over {rounds} stores, all identical, {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

#[test]
fn kill_4_times_then_resume_is_identical() {
    kill_and_resume(4, 0x2545_f491_4f6c_dd1d);
}

/// 50 SIGKILLs (several stores of small.json); about 2-4 minutes on 2 cores.
/// Run with `cargo test --test resume -- --ignored kill_50 --nocapture`.
#[test]
#[ignore = "slow: 50 kills"]
fn kill_50_times_then_resume_is_identical() {
    kill_and_resume(50, 0x9e37_79b9_7f4a_7c15);
}

// ---------------------------------------------------------------------------------------------
// SIGINT, SIGTERM.

fn signal_then_resume(signal: &str) {
    let t0 = Instant::now();
    let want = reference("small.json");
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), "small.json", "signal.db");
    let mut child = spawn(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    wait_running(&db, &mut child, 1, Duration::from_secs(60));
    let pid = child.0.id().to_string();
    let t = Instant::now();
    let kill = Command::new("kill").args([signal, &pid]).status().unwrap();
    assert!(kill.success(), "kill {signal} {pid}");
    let status = loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "still running 10 s after {signal}"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = t.elapsed().as_secs_f64();
    let stderr = child_stderr(&mut child);
    assert_eq!(
        status.code(),
        Some(3),
        "exit after {signal}: {status}; stderr:\n{stderr}"
    );
    assert!(took < 5.0, "exited {took:.1} s after {signal}");
    for needle in [
        "stopping after the current transaction".to_string(),
        "interrupted after exploring".to_string(),
        "everything committed is kept".to_string(),
        format!("resume with: hydra-batch resume --db {}", db.display()),
    ] {
        assert!(
            stderr.contains(&needle),
            "{signal}: stderr lacks {needle:?}:\n{stderr}"
        );
    }
    let explored = check_whole(&db, true);
    assert!(explored >= 1, "explored {explored}");
    let c = open_ro(&db);
    assert_eq!(
        rows(
            &c,
            "SELECT command, stop_reason, stopped_at IS NOT NULL FROM runs ORDER BY id"
        ),
        ["'init'|'initialised'|1", "'run'|'interrupted'|1"]
    );
    assert!(status_json(&db)["running"].is_null());
    drop(c);
    ok(&["resume", "--db", s(&db), "--workers", "2", "--quiet"]);
    check_whole(&db, true);
    assert_same_network(
        &want,
        &network(&db),
        &format!("interrupted by {signal} and resumed"),
    );
    let c = open_ro(&db);
    assert_eq!(
        rows(&c, "SELECT command, stop_reason FROM runs WHERE id = 3"),
        ["'resume'|'budget'"]
    );
    eprintln!(
        "{signal}: exit 3 {took:.2} s after the signal, {explored} minima kept; total {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

#[test]
fn sigint_then_resume_is_identical() {
    signal_then_resume("-INT");
}

#[test]
fn sigterm_then_resume_is_identical() {
    signal_then_resume("-TERM");
}

// ---------------------------------------------------------------------------------------------
// --stop-after.

#[test]
fn stop_after_then_resume_is_identical() {
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();

    // small.json: stop after 2, then after 1 more, then resume to the end.
    let want = reference("small.json");
    let db = init_store(dir.path(), "small.json", "stop.db");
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
    assert!(
        out.stderr
            .contains("interrupted after exploring 2 minima in this run (2 of 8 in all)"),
        "{}",
        out.stderr
    );
    assert!(
        out.stderr.contains("resume with: hydra-batch resume --db"),
        "{}",
        out.stderr
    );
    assert_eq!(check_whole(&db, true), 2);
    let out = hb(&[
        "resume",
        "--db",
        s(&db),
        "--workers",
        "2",
        "--quiet",
        "--stop-after",
        "1",
    ]);
    assert_eq!(out.code, Some(3), "{}", out.stderr);
    assert_eq!(check_whole(&db, true), 3);
    ok(&["resume", "--db", s(&db), "--workers", "2", "--quiet"]);
    assert_same_network(&want, &network(&db), "small.json stopped after 2, 1 and resumed");
    assert_eq!(
        rows(&open_ro(&db), "SELECT command, stop_reason FROM runs ORDER BY id"),
        [
            "'init'|'initialised'",
            "'run'|'interrupted'",
            "'resume'|'interrupted'",
            "'resume'|'budget'"
        ]
    );

    // tiny.json one minimum at a time with one worker (no strings of the next minimum in flight).
    let want = reference("tiny.json");
    let db = init_store(dir.path(), "tiny.json", "steps.db");
    let mut steps = 0;
    loop {
        let out = hb(&[
            "resume",
            "--db",
            s(&db),
            "--workers",
            "1",
            "--quiet",
            "--stop-after",
            "1",
        ]);
        check_whole(&db, true);
        match out.code {
            Some(0) => break,
            Some(3) => steps += 1,
            other => panic!("exit {other:?}: {}", out.stderr),
        }
        assert!(steps <= 3, "more steps than the budget");
    }
    assert_same_network(&want, &network(&db), "tiny.json one minimum per run");
    // A finished store: resume has nothing to do and says so.
    let out = ok(&["resume", "--db", s(&db), "--quiet"]);
    assert!(
        out.stderr
            .contains("done (budget reached): explored 0 minima in this run, 3 of 3"),
        "{}",
        out.stderr
    );
    assert_same_network(&want, &network(&db), "after a resume of a finished store");
    eprintln!(
        "stop_after_then_resume_is_identical: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

// ---------------------------------------------------------------------------------------------
// Bugs found (each fails today; see the report).

/// BUG (minor): `--stop-after K` is checked before the budget, so a run whose K-th minimum is
/// also the last of the budget reports "interrupted", exits 3, records stop_reason
/// 'interrupted' and tells the user to resume a store that is finished.
#[test]
fn regression_stop_after_that_reaches_the_budget_is_done() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), "tiny.json", "b.db");
    let out = hb(&[
        "run",
        "--db",
        s(&db),
        "--workers",
        "2",
        "--quiet",
        "--stop-after",
        "3",
    ]);
    let runs = rows(
        &open_ro(&db),
        "SELECT stop_reason FROM runs WHERE command = 'run'",
    );
    assert!(
        out.code == Some(0) && runs == ["'budget'"],
        "the budget (3) was reached, yet exit {:?}, stop_reason {runs:?}, stderr: {}",
        out.code,
        out.stderr.trim()
    );
}

/// BUG (minor): after a runner is killed (SIGKILL, a crash, a power cut), `status` reports it as
/// running ("running  yes: pid N" / `"running": {...}`) until its lease expires, up to 60 s,
/// although `run`/`resume` know it is dead (`LeaseOwner::is_dead`) and take over at once.
#[test]
fn regression_status_does_not_report_a_killed_run_as_running() {
    let dir = tempfile::tempdir().unwrap();
    let db = init_store(dir.path(), "small.json", "k.db");
    let mut child = spawn(&["run", "--db", s(&db), "--workers", "2", "--quiet"]);
    wait_running(&db, &mut child, 0, Duration::from_secs(30));
    child.0.kill().unwrap();
    child.0.wait().unwrap();
    let v = status_json(&db);
    assert!(
        v["running"].is_null(),
        "the run was killed, yet status says running: {}",
        v["running"]
    );
}
