//! Random sampling (model.md section 6): minima drawn from uniformly random starts, classified,
//! and explored independently, in the same tables as a hydra run.

use rusqlite::Connection;
use std::path::{Path, PathBuf};
use std::process::Command;

fn hb(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hydra-batch"))
        .args(args)
        .output()
        .expect("run hydra-batch")
}

fn data(name: &str) -> String {
    format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn store(dir: &Path, name: &str, workers: &str) -> PathBuf {
    let db = dir.join(name);
    let s = db.to_str().unwrap();
    let out = hb(&["init", "--job", &data("random-tiny.json"), "--db", s]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = hb(&["run", "--db", s, "--workers", workers, "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    db
}

fn rows(db: &Path, sql: &str) -> Vec<String> {
    let c = Connection::open(db).unwrap();
    let mut st = c.prepare(sql).unwrap();
    let n = st.column_count();
    st.query_map([], |r| {
        Ok((0..n)
            .map(|i| format!("{:?}", r.get::<_, rusqlite::types::Value>(i).unwrap()))
            .collect::<Vec<_>>()
            .join("|"))
    })
    .unwrap()
    .map(|r| r.unwrap())
    .collect()
}

fn one(db: &Path, sql: &str) -> i64 {
    Connection::open(db)
        .unwrap()
        .query_row(sql, [], |r| r.get(0))
        .unwrap()
}

#[test]
fn random_sampling_draws_classifies_and_explores_independently() {
    let dir = tempfile::tempdir().unwrap();
    let db = store(dir.path(), "r.db", "2");
    // Distinct draws (12 starts, duplicates by the identity rule kept once), each a start of its own.
    let drawn = one(&db, "SELECT COUNT(*) FROM minima WHERE sample IS NOT NULL");
    assert!((1..=12).contains(&drawn), "{drawn} draws");
    assert_eq!(
        one(
            &db,
            "SELECT COUNT(*) FROM minima WHERE sample IS NOT NULL AND (source != 'start' OR depth != 0)"
        ),
        0
    );
    // Only jammed draws are queued, and nothing a descent found.
    assert_eq!(
        one(
            &db,
            "SELECT COUNT(*) FROM queue q JOIN minima m ON m.id = q.minimum WHERE m.sample IS NULL"
        ),
        0
    );
    assert_eq!(
        one(
            &db,
            "SELECT COUNT(*) FROM queue q JOIN minima m ON m.id = q.minimum WHERE m.label != 'jammed'"
        ),
        0
    );
    // The budget: 2 explored, the lowest ids first, each with all its strings.
    assert_eq!(
        rows(
            &db,
            "SELECT minimum FROM queue WHERE state = 'explored' ORDER BY minimum"
        )
        .len(),
        2
    );
    let first_two = rows(&db, "SELECT minimum FROM queue ORDER BY minimum LIMIT 2");
    assert_eq!(
        first_two,
        rows(
            &db,
            "SELECT minimum FROM queue WHERE state = 'explored' ORDER BY minimum"
        )
    );
    assert_eq!(one(&db, "SELECT COUNT(*) FROM string_attempts"), 2 * 6);
    // Edges leave explored random minima only.
    assert_eq!(
        one(
            &db,
            "SELECT COUNT(*) FROM edges e JOIN minima m ON m.id = e.from_minimum WHERE m.sample IS NULL"
        ),
        0
    );
    assert_eq!(
        one(
            &db,
            "SELECT COUNT(*) FROM edges WHERE barrier_forward <= 0 OR barrier_backward <= 0"
        ),
        0
    );
}

#[test]
fn random_sampling_is_the_same_for_any_number_of_workers() {
    let dir = tempfile::tempdir().unwrap();
    let a = store(dir.path(), "a.db", "1");
    let b = store(dir.path(), "b.db", "2");
    for sql in [
        "SELECT id, energy, coords, label, sample FROM minima ORDER BY id",
        "SELECT id, energy, coords FROM saddles ORDER BY id",
        "SELECT id, from_minimum, saddle, to_minimum, barrier_forward, barrier_backward FROM edges ORDER BY id",
        "SELECT minimum, string_index, outcome, saddle FROM string_attempts ORDER BY minimum, string_index",
    ] {
        assert_eq!(rows(&a, sql), rows(&b, sql), "{sql}");
    }
}

#[test]
fn random_sampling_job_fields_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text, needle) in [
        (
            "no count",
            r#"{"name":"r","seed":1,"sampling":"random","start":{"random_seed":1},"explored_minima":1,"strings_per_minimum":2,"method":"fast"}"#,
            "random_minima",
        ),
        (
            "zero",
            r#"{"name":"r","seed":1,"sampling":"random","start":{"random_seed":1},"random_minima":0,"explored_minima":1,"strings_per_minimum":2,"method":"fast"}"#,
            "random_minima",
        ),
        (
            "hydra with count",
            r#"{"name":"r","seed":1,"start":{"random_seed":1},"random_minima":3,"explored_minima":1,"strings_per_minimum":2,"method":"fast"}"#,
            "random_minima",
        ),
        (
            "coords start",
            r#"{"name":"r","seed":1,"sampling":"random","start":{"coords":[0.5,0.5]},"random_minima":3,"explored_minima":1,"strings_per_minimum":2,"method":"fast","system":{"radii":[0.1]}}"#,
            "start",
        ),
    ] {
        let job = dir.path().join(format!("{}.json", name.replace(' ', "-")));
        std::fs::write(&job, text).unwrap();
        let db = dir.path().join("x.db");
        let out = hb(&[
            "init",
            "--job",
            job.to_str().unwrap(),
            "--db",
            db.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
        assert!(!db.exists(), "{name}: a store was created");
    }
}
