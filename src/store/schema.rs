//! Migrations: numbered SQL files applied in order, tracked by `PRAGMA user_version`; the file is
//! marked as ours by `PRAGMA application_id`.

use super::{Result, StoreError};
use rusqlite::Connection;
use std::path::Path;

/// `PRAGMA application_id` of a hydra-batch store: "HYDR".
pub const APPLICATION_ID: i64 = 0x4859_4452;

const MIGRATIONS: &[&str] = &[
    include_str!("../../migrations/0001_init.sql"),
    include_str!("../../migrations/0002_views.sql"),
    include_str!("../../migrations/0003_random.sql"),
    include_str!("../../migrations/0004_descent_hessians.sql"),
];

/// The schema version this program writes.
pub const SCHEMA_VERSION: i64 = MIGRATIONS.len() as i64;

fn sqlite(path: &Path) -> impl Fn(rusqlite::Error) -> StoreError + '_ {
    move |source| match source {
        rusqlite::Error::SqliteFailure(e, _) if e.code == rusqlite::ErrorCode::NotADatabase => {
            StoreError::NotOurs(path.to_path_buf(), "the file is not an SQLite database".into())
        }
        source => StoreError::Sqlite {
            path: path.to_path_buf(),
            source,
        },
    }
}

/// Check that the file is a hydra-batch store this program can read; returns its version.
pub fn check(conn: &Connection, path: &Path) -> Result<i64> {
    let app: i64 = conn
        .query_row("PRAGMA application_id", [], |r| r.get(0))
        .map_err(sqlite(path))?;
    let version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .map_err(sqlite(path))?;
    if app != APPLICATION_ID {
        return Err(StoreError::NotOurs(
            path.to_path_buf(),
            format!("SQLite application_id is {app:#x}, expected {APPLICATION_ID:#x}"),
        ));
    }
    if version > SCHEMA_VERSION {
        return Err(StoreError::Newer {
            path: path.to_path_buf(),
            found: version,
            supported: SCHEMA_VERSION,
        });
    }
    Ok(version)
}

/// Apply the migrations the store lacks, each in its own transaction. `new` marks a file just
/// created (application_id 0, no tables).
pub fn migrate(conn: &mut Connection, path: &Path, new: bool) -> Result<()> {
    migrate_to(conn, path, new, SCHEMA_VERSION)
}

/// [`migrate`] up to `target` (tests build old stores with it).
pub fn migrate_to(conn: &mut Connection, path: &Path, new: bool, target: i64) -> Result<()> {
    let version = if new { 0 } else { check(conn, path)? };
    for (k, sql) in MIGRATIONS
        .iter()
        .enumerate()
        .take(target as usize)
        .skip(version as usize)
    {
        let tx = conn
            .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
            .map_err(sqlite(path))?;
        tx.execute_batch(sql).map_err(sqlite(path))?;
        if k + 1 == 2 {
            fill_log10(&tx).map_err(sqlite(path))?;
        }
        tx.pragma_update(None, "application_id", APPLICATION_ID)
            .map_err(sqlite(path))?;
        tx.pragma_update(None, "user_version", (k + 1) as i64)
            .map_err(sqlite(path))?;
        tx.commit().map_err(sqlite(path))?;
    }
    Ok(())
}

/// Migration 2 adds log10 columns; rows written before it get theirs here (the bundled SQLite has
/// no math functions, so the program computes them).
fn fill_log10(tx: &rusqlite::Transaction<'_>) -> rusqlite::Result<()> {
    let log = |v: f64| (v > 0.0 && v.is_finite()).then(|| v.log10());
    for (table, value, column) in [
        ("minima", "energy", "log10_energy"),
        ("saddles", "energy", "log10_energy"),
        ("edges", "barrier_forward", "log10_barrier_forward"),
        ("edges", "barrier_backward", "log10_barrier_backward"),
    ] {
        let rows: Vec<(i64, f64)> = tx
            .prepare(&format!("SELECT id, {value} FROM {table} WHERE {column} IS NULL"))?
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<rusqlite::Result<_>>()?;
        let mut update = tx.prepare(&format!("UPDATE {table} SET {column} = ?2 WHERE id = ?1"))?;
        for (id, v) in rows {
            update.execute(rusqlite::params![id, log(v)])?;
        }
    }
    Ok(())
}
