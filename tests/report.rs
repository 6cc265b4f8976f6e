//! Integration tests of `hydra-batch report` and `hydra-batch export` through the binary, on one
//! small store built once (tests/data/tiny.json: 3 minima x 6 strings, about 2 s): the report's
//! files (every figure as a well-formed PNG and SVG, index.html naming them, summary.json with
//! the store's counts), every export format against SQL counts (GraphML and GEXF also through
//! python3 + networkx when available), and the refusals (exit code 2, nothing changed): a
//! missing store, an --out that is neither empty nor a previous report or export, an --out that
//! is the store. The store itself is never written. A second store of random sampling
//! (tests/data/random-tiny.json: 12 random draws, 2 of them explored with 6 strings) is reported
//! together with the hydra store for Fig 2 and 7a-b.

use rusqlite::{Connection, OpenFlags};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

const BIN: &str = env!("CARGO_BIN_EXE_hydra-batch");

struct Out {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn hydra(args: &[&str]) -> Out {
    let out = Command::new(BIN).args(args).output().expect("run hydra-batch");
    Out {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// The job: tests/data/tiny.json, or tests/data/report.json if tiny.json is not there.
fn job() -> PathBuf {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let tiny = data.join("tiny.json");
    if tiny.exists() {
        tiny
    } else {
        data.join("report.json")
    }
}

/// A store explored once for all tests, under Cargo's temporary directory for integration tests
/// (one per test process, so concurrent runs do not collide).
fn store() -> &'static Path {
    static STORE: OnceLock<PathBuf> = OnceLock::new();
    STORE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        let db = dir.join("tiny.db");
        let init = hydra(&["init", "--job", s(&job()), "--db", s(&db)]);
        assert_eq!(init.code, Some(0), "init: {}", init.stderr);
        let run = hydra(&["run", "--db", s(&db), "--quiet"]);
        assert_eq!(run.code, Some(0), "run: {}", run.stderr);
        db
    })
}

/// A store of random sampling (tests/data/random-tiny.json), explored once for all tests.
fn random_store() -> &'static Path {
    static STORE: OnceLock<PathBuf> = OnceLock::new();
    STORE.get_or_init(|| {
        let dir =
            Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("report-random-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        let db = dir.join("random-tiny.db");
        let job = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/random-tiny.json");
        let init = hydra(&["init", "--job", s(&job), "--db", s(&db)]);
        assert_eq!(init.code, Some(0), "init: {}", init.stderr);
        let run = hydra(&["run", "--db", s(&db), "--quiet"]);
        assert_eq!(run.code, Some(0), "run: {}", run.stderr);
        db
    })
}

fn sql_count(db: &Path, sql: &str) -> i64 {
    let conn = Connection::open_with_flags(db, OpenFlags::SQLITE_OPEN_READ_ONLY).unwrap();
    conn.query_row(sql, [], |r| r.get(0)).unwrap()
}

fn sql_energies(db: &Path, sql: &str) -> Vec<f64> {
    let conn = Connection::open_with_flags(db, OpenFlags::SQLITE_OPEN_READ_ONLY).unwrap();
    let mut st = conn.prepare(sql).unwrap();
    let rows = st.query_map([], |r| r.get(0)).unwrap();
    rows.map(|r| r.unwrap()).collect()
}

fn digest(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap()
}

/// Width and height of a PNG after checking its signature, IHDR and IEND.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert!(b.len() > 33, "{}: too short", path.display());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}: not a PNG", path.display());
    assert_eq!(&b[12..16], b"IHDR", "{}: no IHDR", path.display());
    assert_eq!(
        &b[b.len() - 8..b.len() - 4],
        b"IEND",
        "{}: truncated",
        path.display()
    );
    let w = u32::from_be_bytes(b[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(b[20..24].try_into().unwrap());
    (w, h)
}

fn python_networkx() -> bool {
    Command::new("python3")
        .args(["-c", "import networkx"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn report_draws_every_figure_as_png_and_svg_with_a_page_and_a_summary() {
    let db = store();
    let before = digest(db);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let r = hydra(&["report", "--db", s(db), "--out", s(&out)]);
    assert_eq!(r.code, Some(0), "report: {}", r.stderr);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(index.starts_with("<!DOCTYPE html>") && index.trim_end().ends_with("</html>"));
    let figures = summary["figures"].as_array().unwrap();
    let ids: Vec<&str> = figures.iter().map(|f| f["id"].as_str().unwrap()).collect();
    for want in [
        "config-s1",
        "fig03-s1",
        "fig04-s1",
        "fig05a",
        "fig06a",
        "fig06b",
        "fig07cd-s1",
        "fig08-s1",
        "fig09",
        "fig10-s1",
    ] {
        assert!(ids.contains(&want), "{want} missing from {ids:?}");
    }
    for f in figures {
        let (svg, png) = (f["svg"].as_str().unwrap(), f["png"].as_str().unwrap());
        let (w, h) = png_size(&out.join(png));
        assert!(w >= 400 && h >= 300, "{png}: {w}x{h}");
        let text = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(
            text.contains("<svg") && text.trim_end().ends_with("</svg>"),
            "{svg}"
        );
        assert!(
            index.contains(&format!("src=\"{svg}\"")),
            "index.html does not show {svg}"
        );
        let caption = f["caption"].as_str().unwrap();
        assert!(
            !caption.is_empty() && index.contains(&html_escape(caption)),
            "{svg}: caption"
        );
    }
    // Every file listed exists, and nothing else was written.
    let mut listed: Vec<String> = summary["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    listed.sort();
    let mut found: Vec<String> = std::fs::read_dir(out.join("figures"))
        .unwrap()
        .map(|e| format!("figures/{}", e.unwrap().file_name().to_str().unwrap()))
        .chain(["index.html".to_string(), "summary.json".to_string()])
        .collect();
    found.sort();
    assert_eq!(listed, found);
    // Figures the store cannot give are named, with the run that would.
    let missing: Vec<&str> = summary["missing"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].as_str().unwrap())
        .collect();
    assert!(
        missing.contains(&"fig02") && missing.contains(&"fig07ab"),
        "{missing:?}"
    );
    assert!(index.contains("random"), "the page says why Fig 2 is missing");
    for m in summary["missing"].as_array().unwrap() {
        if m["id"] == "fig02" || m["id"] == "fig07ab" {
            let produce = m["produce"].as_str().unwrap();
            assert!(
                produce.contains("jobs/random.json") && produce.contains("hydra-batch report"),
                "{produce}"
            );
        }
    }
    assert!(
        index.contains("strings_per_minimum"),
        "the page says how to produce Fig 6"
    );
    // The summary's numbers are the store's.
    let st = &summary["stores"][0];
    assert_eq!(st["minima"], sql_count(db, "SELECT COUNT(*) FROM minima"));
    assert_eq!(st["edges"], sql_count(db, "SELECT COUNT(*) FROM edges"));
    assert_eq!(st["saddles"], sql_count(db, "SELECT COUNT(*) FROM saddles"));
    assert_eq!(
        st["string_attempts"],
        sql_count(db, "SELECT COUNT(*) FROM string_attempts")
    );
    assert_eq!(
        st["explored"],
        sql_count(db, "SELECT COUNT(*) FROM queue WHERE state = 'explored'")
    );
    let outcomes: i64 = st["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["strings"].as_i64().unwrap())
        .sum();
    assert_eq!(outcomes, sql_count(db, "SELECT COUNT(*) FROM string_attempts"));
    assert_eq!(
        st["force_evals"]["total"],
        sql_count(
            db,
            "SELECT (SELECT SUM(force_evals) FROM string_attempts) + (SELECT SUM(descent_force_evals) FROM edges)"
        )
    );
    assert_eq!(
        st["hessian_evals"]["strings"],
        sql_count(db, "SELECT SUM(hessian_evals) FROM string_attempts")
    );
    assert_eq!(
        st["hessian_evals"]["descents"],
        sql_count(db, "SELECT SUM(descent_hessian_evals) FROM edges")
    );
    assert!(st["hessian_evals"]["descents"].as_i64().unwrap() > 0);
    assert!(st["run_seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(digest(db), before, "the report wrote into the store");
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

#[test]
fn report_over_several_stores_has_per_store_figures() {
    let db = store();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("two");
    // A copy: one store given twice is refused.
    let copy = dir.path().join("copy.db");
    std::fs::copy(db, &copy).unwrap();
    let r = hydra(&["report", "--db", s(db), "--db", s(&copy), "--out", s(&out)]);
    assert_eq!(r.code, Some(0), "report: {}", r.stderr);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stores"].as_array().unwrap().len(), 2);
    for f in [
        "figures/fig04-s1.png",
        "figures/fig04-s2.png",
        "figures/fig10-s2.svg",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
}

#[test]
fn report_of_a_hydra_and_a_random_store_draws_fig2_and_fig7ab() {
    let (hydra_db, random_db) = (store(), random_store());
    let before = (digest(hydra_db), digest(random_db));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("both");
    let r = hydra(&[
        "report",
        "--db",
        s(hydra_db),
        "--db",
        s(random_db),
        "--out",
        s(&out),
    ]);
    assert_eq!(r.code, Some(0), "report: {}", r.stderr);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let index = std::fs::read_to_string(out.join("index.html")).unwrap();
    let figures = summary["figures"].as_array().unwrap();
    let figure = |id: &str| figures.iter().find(|f| f["id"] == id);
    let files: Vec<&str> = summary["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    for id in ["fig02", "fig07ab", "fig05a"] {
        let f = figure(id).unwrap_or_else(|| panic!("{id} not drawn: {:?}", summary["missing"]));
        let (svg, png) = (f["svg"].as_str().unwrap(), f["png"].as_str().unwrap());
        assert_eq!(
            (svg, png),
            (
                format!("figures/{id}.svg").as_str(),
                format!("figures/{id}.png").as_str()
            )
        );
        let (w, h) = png_size(&out.join(png));
        assert!(w >= 400 && h >= 300, "{png}: {w}x{h}");
        let text = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(
            text.contains("<svg") && text.trim_end().ends_with("</svg>"),
            "{svg}"
        );
        assert!(
            files.contains(&svg) && files.contains(&png),
            "{id} not listed in files"
        );
        assert!(
            index.contains(&format!("src=\"{svg}\"")),
            "index.html does not show {svg}"
        );
    }
    let missing: Vec<&str> = summary["missing"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].as_str().unwrap())
        .collect();
    assert!(
        !missing.contains(&"fig02") && !missing.contains(&"fig07ab"),
        "{missing:?}"
    );
    // Fig 2 counts the random draws, Fig 7a-b the edges out of the explored draws.
    assert_eq!(
        figure("fig02").unwrap()["points"],
        sql_count(random_db, "SELECT COUNT(*) FROM minima WHERE sample IS NOT NULL")
    );
    assert_eq!(
        figure("fig07ab").unwrap()["points"],
        sql_count(
            random_db,
            "SELECT COUNT(*) FROM edges e JOIN minima m ON m.id = e.from_minimum \
             JOIN queue q ON q.minimum = m.id AND q.state = 'explored' \
             WHERE m.sample IS NOT NULL AND e.barrier_forward > 0 AND e.barrier_backward > 0"
        )
    );
    let floppy = sql_count(
        random_db,
        "SELECT COUNT(*) FROM minima WHERE sample IS NOT NULL AND label = 'floppy' AND energy < 1e-20",
    );
    if floppy > 0 {
        let caption = figure("fig02").unwrap()["caption"].as_str().unwrap();
        assert!(caption.contains("E < 1e-20"), "{caption}");
    }
    // Fig 5a names each store's sampling.
    let caption = figure("fig05a").unwrap()["caption"].as_str().unwrap();
    assert!(
        caption.contains("hydra: ") && caption.contains("random: "),
        "{caption}"
    );
    // The random store has no network picture, only a note; the hydra store keeps its own.
    assert!(figure("fig04-s1").is_some() && figure("fig08-s1").is_some());
    assert!(figure("fig04-s2").is_none() && figure("fig08-s2").is_none());
    assert!(missing.contains(&"fig04-s2"), "{missing:?}");
    assert!(figure("fig07cd-s1").is_some() && figure("fig07cd-s2").is_none());
    // The summary and the page say which sampling each store used.
    let stores = summary["stores"].as_array().unwrap();
    assert_eq!(stores[0]["sampling"], "hydra");
    assert_eq!(stores[1]["sampling"], "random");
    assert_eq!(
        stores[1]["random_minima"],
        sql_count(random_db, "SELECT COUNT(*) FROM minima WHERE sample IS NOT NULL")
    );
    assert!(index.contains("<th>sampling</th>"), "no sampling row");
    assert!(index.contains("<td>random: ") && index.contains("<td>hydra: "));
    assert_eq!(
        (digest(hydra_db), digest(random_db)),
        before,
        "the report wrote into a store"
    );
}

#[test]
fn report_reads_a_store_from_before_random_sampling() {
    // A schema-2 store has no minima.sample and no edges.descent_hessian_evals column; a report
    // opens it read-only (no migration) and reads its edges without Hessians.
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("old.db");
    std::fs::copy(store(), &old).unwrap();
    {
        let conn = Connection::open(&old).unwrap();
        conn.execute_batch(
            "ALTER TABLE minima DROP COLUMN sample; ALTER TABLE edges DROP COLUMN descent_hessian_evals;
             PRAGMA user_version = 2;",
        )
        .unwrap();
    }
    let before = digest(&old);
    let out = dir.path().join("report");
    let r = hydra(&["report", "--db", s(&old), "--out", s(&out)]);
    assert_eq!(r.code, Some(0), "report: {}", r.stderr);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stores"][0]["sampling"], "hydra");
    assert!(
        summary["stores"][0]["hessian_evals"]["descents"].is_null(),
        "edges without descent Hessians sum to none"
    );
    assert!(summary["stores"][0]["hessian_evals"]["strings"].as_i64().unwrap() > 0);
    assert_eq!(digest(&old), before, "the report migrated or wrote the store");
}

#[test]
fn report_replaces_a_previous_report_and_refuses_any_other_directory() {
    let db = store();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("again");
    assert_eq!(hydra(&["report", "--db", s(db), "--out", s(&out)]).code, Some(0));
    // A file of the user's inside a previous report is left alone.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let again = hydra(&["report", "--db", s(db), "--out", s(&out)]);
    assert_eq!(again.code, Some(0), "{}", again.stderr);
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "mine");
    // A directory that is not a report: exit 2, unchanged.
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("data.txt"), "keep").unwrap();
    let r = hydra(&["report", "--db", s(db), "--out", s(&other)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("not empty"), "{}", r.stderr);
    assert_eq!(std::fs::read_dir(&other).unwrap().count(), 1);
    // A file: exit 2.
    let file = dir.path().join("file.txt");
    std::fs::write(&file, "x").unwrap();
    assert_eq!(hydra(&["report", "--db", s(db), "--out", s(&file)]).code, Some(2));
    // The directory holding the store: exit 2, the store unchanged.
    let before = digest(db);
    let r = hydra(&["report", "--db", s(db), "--out", s(db.parent().unwrap())]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert_eq!(digest(db), before);
}

#[test]
fn report_and_export_refuse_a_missing_or_foreign_store() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.db");
    let out = dir.path().join("out");
    let r = hydra(&["report", "--db", s(&missing), "--out", s(&out)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("no such store"), "{}", r.stderr);
    assert!(!out.exists(), "nothing is created for a bad store");
    let text = dir.path().join("text.db");
    std::fs::write(&text, "not a database").unwrap();
    let r = hydra(&["export", "--db", s(&text), "--format", "csv", "--out", s(&out)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(!out.exists());
    let r = hydra(&["export", "--db", s(store()), "--format", "xml", "--out", s(&out)]);
    assert_eq!(r.code, Some(2), "an unknown format is a usage error");
    let r = hydra(&["report", "--out", s(&out)]);
    assert_eq!(r.code, Some(2), "--db is required");
    // One store twice, by the same name or through a symbolic link: exit 2, nothing written.
    let link = dir.path().join("link.db");
    std::os::unix::fs::symlink(store(), &link).unwrap();
    for other in [store().to_path_buf(), link] {
        let r = hydra(&["report", "--db", s(store()), "--db", s(&other), "--out", s(&out)]);
        assert_eq!(r.code, Some(2), "{}", r.stderr);
        assert!(r.stderr.contains("are the same store"), "{}", r.stderr);
        assert!(!out.exists());
    }
}

#[test]
fn export_csv_has_one_row_per_minimum_and_per_edge() {
    let db = store();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("csv");
    let r = hydra(&["export", "--db", s(db), "--format", "csv", "--out", s(&out)]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let nodes = std::fs::read_to_string(out.join("nodes.csv")).unwrap();
    let edges = std::fs::read_to_string(out.join("edges.csv")).unwrap();
    assert!(
        nodes.starts_with("id,energy,"),
        "{}",
        nodes.lines().next().unwrap()
    );
    assert!(edges.starts_with("id,from_minimum,to_minimum,saddle,"));
    assert_eq!(
        nodes.lines().count() as i64 - 1,
        sql_count(db, "SELECT COUNT(*) FROM minima")
    );
    assert_eq!(
        edges.lines().count() as i64 - 1,
        sql_count(db, "SELECT COUNT(*) FROM edges")
    );
    // Energies round-trip exactly (the second column; coords are quoted at the end).
    let energies: Vec<f64> = nodes
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(
        energies,
        sql_energies(db, "SELECT energy FROM minima ORDER BY id")
    );
    // Exporting again over the previous export is allowed.
    let again = hydra(&["export", "--db", s(db), "--format", "csv", "--out", s(&out)]);
    assert_eq!(again.code, Some(0), "{}", again.stderr);
}

#[test]
fn export_pathsample_writes_min_data_ts_data_and_points() {
    let db = store();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ps");
    let r = hydra(&[
        "export",
        "--db",
        s(db),
        "--format",
        "pathsample",
        "--out",
        s(&out),
    ]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let minima = sql_count(db, "SELECT COUNT(*) FROM minima") as usize;
    let edges = sql_count(db, "SELECT COUNT(*) FROM edges") as usize;
    let min_data = std::fs::read_to_string(out.join("min.data")).unwrap();
    let ts_data = std::fs::read_to_string(out.join("ts.data")).unwrap();
    assert_eq!(min_data.lines().count(), minima);
    assert_eq!(ts_data.lines().count(), edges);
    let energies: Vec<f64> = min_data
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 6, "min.data: {l}");
            assert_eq!(f[2], "1", "point group order placeholder");
            f[0].parse().unwrap()
        })
        .collect();
    assert_eq!(
        energies,
        sql_energies(db, "SELECT energy FROM minima ORDER BY id")
    );
    let saddle_energies = sql_energies(
        db,
        "SELECT s.energy FROM edges e JOIN saddles s ON s.id = e.saddle ORDER BY e.id",
    );
    for (l, want) in ts_data.lines().zip(&saddle_energies) {
        let f: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(f.len(), 8, "ts.data: {l}");
        assert_eq!(f[0].parse::<f64>().unwrap(), *want);
        for m in [f[3], f[4]] {
            let m: usize = m.parse().unwrap();
            assert!((1..=minima).contains(&m), "ts.data names minimum {m}");
        }
    }
    // 19 disks: 3 x 19 doubles per record.
    let record = 3 * 19 * 8;
    assert_eq!(
        std::fs::metadata(out.join("points.min")).unwrap().len() as usize,
        minima * record
    );
    assert_eq!(
        std::fs::metadata(out.join("points.ts")).unwrap().len() as usize,
        edges * record
    );
    let points = std::fs::read(out.join("points.min")).unwrap();
    let x0 = f64::from_le_bytes(points[..8].try_into().unwrap());
    let z0 = f64::from_le_bytes(points[16..24].try_into().unwrap());
    let conn = Connection::open_with_flags(db, OpenFlags::SQLITE_OPEN_READ_ONLY).unwrap();
    let first: f64 = conn
        .query_row(
            "SELECT json_extract(coords, '$[0]') FROM minima ORDER BY id LIMIT 1",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!((x0, z0), (first, 0.0));
    assert!(std::fs::read_to_string(out.join("README.txt"))
        .unwrap()
        .contains("placeholder"));
}

#[test]
fn export_graphml_and_gexf_load_in_networkx_with_multi_edges_and_float_energies() {
    let db = store();
    let before = digest(db);
    let dir = tempfile::tempdir().unwrap();
    // In directories that do not exist yet: created, as `report` creates its directory.
    let graphml = dir.path().join("new").join("net.graphml");
    let gexf = dir.path().join("newer").join("deeper").join("net.gexf");
    for (format, out) in [("graphml", &graphml), ("gexf", &gexf)] {
        let r = hydra(&["export", "--db", s(db), "--format", format, "--out", s(out)]);
        assert_eq!(r.code, Some(0), "{format}: {}", r.stderr);
        // Again over the previous export: allowed.
        let r = hydra(&["export", "--db", s(db), "--format", format, "--out", s(out)]);
        assert_eq!(r.code, Some(0), "{format} again: {}", r.stderr);
    }
    let minima = sql_count(db, "SELECT COUNT(*) FROM minima");
    let edges = sql_count(db, "SELECT COUNT(*) FROM edges");
    let text = std::fs::read_to_string(&graphml).unwrap();
    assert_eq!(text.matches("<node id=").count() as i64, minima);
    assert_eq!(text.matches("<edge id=").count() as i64, edges);
    assert!(text.contains("attr.name=\"energy\" attr.type=\"double\""));
    assert!(text.contains("attr.name=\"label\" attr.type=\"string\""));
    let text = std::fs::read_to_string(&gexf).unwrap();
    assert_eq!(text.matches("<node id=").count() as i64, minima);
    assert_eq!(text.matches("<edge id=").count() as i64, edges);
    assert_eq!(digest(db), before, "an export wrote into the store");
    if !python_networkx() {
        eprintln!("skipping the networkx check: python3 with networkx is not available");
        return;
    }
    let script = r#"
import json, sys, networkx as nx
g = nx.read_graphml(sys.argv[1])
h = nx.read_gexf(sys.argv[2])
nodes = sorted(g.nodes(data=True), key=lambda n: n[1]["minimum"])
print(json.dumps({
    "graphml": [g.number_of_nodes(), g.number_of_edges(), nx.number_of_selfloops(g)],
    "gexf": [h.number_of_nodes(), h.number_of_edges()],
    "energy_types": sorted({type(d["energy"]).__name__ for _, d in nodes}),
    "barrier_types": sorted({type(d["barrier_forward"]).__name__ for *_, d in g.edges(data=True)}),
    "label_types": sorted({type(d["label"]).__name__ for _, d in nodes}),
    "energies": [d["energy"] for _, d in nodes],
    "gexf_energy": type(h.nodes["1"]["energy"]).__name__,
}))
"#;
    let out = Command::new("python3")
        .args(["-c", script, s(&graphml), s(&gexf)])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let loops = sql_count(db, "SELECT COUNT(*) FROM edges WHERE from_minimum = to_minimum");
    assert_eq!(v["graphml"], serde_json::json!([minima, edges, loops]));
    assert_eq!(v["gexf"], serde_json::json!([minima, edges]));
    assert_eq!(v["energy_types"], serde_json::json!(["float"]));
    assert_eq!(v["barrier_types"], serde_json::json!(["float"]));
    assert_eq!(v["label_types"], serde_json::json!(["str"]));
    assert_eq!(v["gexf_energy"], "float");
    let energies: Vec<f64> = serde_json::from_value(v["energies"].clone()).unwrap();
    assert_eq!(
        energies,
        sql_energies(db, "SELECT energy FROM minima ORDER BY id")
    );
}

#[test]
fn export_refuses_to_overwrite_anything_but_its_own_previous_export() {
    let db = store();
    let before = digest(db);
    let dir = tempfile::tempdir().unwrap();
    // The store itself.
    let r = hydra(&["export", "--db", s(db), "--format", "graphml", "--out", s(db)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert_eq!(digest(db), before);
    // Someone else's file.
    let file = dir.path().join("thesis.graphml");
    std::fs::write(&file, "<?xml version=\"1.0\"?><graphml></graphml>").unwrap();
    let r = hydra(&["export", "--db", s(db), "--format", "graphml", "--out", s(&file)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(std::fs::read_to_string(&file).unwrap().ends_with("</graphml>"));
    // A GraphML export is not a GEXF export.
    let g = dir.path().join("net.graphml");
    assert_eq!(
        hydra(&["export", "--db", s(db), "--format", "graphml", "--out", s(&g)]).code,
        Some(0)
    );
    let r = hydra(&["export", "--db", s(db), "--format", "gexf", "--out", s(&g)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    // A directory with other files, for a directory format.
    let d = dir.path().join("mixed");
    std::fs::create_dir(&d).unwrap();
    std::fs::write(d.join("nodes.csv"), "x").unwrap();
    std::fs::write(d.join("other.txt"), "y").unwrap();
    let r = hydra(&["export", "--db", s(db), "--format", "csv", "--out", s(&d)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert_eq!(std::fs::read_to_string(d.join("nodes.csv")).unwrap(), "x");
    let stdout_is_quiet = r.stdout.is_empty();
    assert!(stdout_is_quiet);
}
