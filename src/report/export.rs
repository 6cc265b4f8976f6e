//! Exports of one store's network for other programs: GraphML (networkx, igraph, yEd), GEXF
//! (Gephi), PATHSAMPLE's database files, and CSV.
//!
//! Nodes are minima, edges are saddles (one per saddle, directed from the explored minimum whose
//! string found it to the minimum on the far side); several edges between one pair and
//! self-loops are kept in every format. Numbers are written so they read back to the same f64
//! (Rust's shortest round-trip form). An export only writes over a previous export of the same
//! format, never over anything else (in particular never over a store).

use super::layout::{self, ColourScale, RingNode};
use super::{io, Network, ReportError, Result};
use crate::store::{EdgeRow, MinimumRow};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The export formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// One GraphML file: typed attributes (energies double, labels string).
    Graphml,
    /// One GEXF 1.2 file for Gephi, with colours by log10 E and the ring layout.
    Gexf,
    /// A directory with PATHSAMPLE's min.data, ts.data, points.min and points.ts.
    Pathsample,
    /// A directory with nodes.csv and edges.csv.
    Csv,
}

impl Format {
    pub fn name(self) -> &'static str {
        match self {
            Format::Graphml => "graphml",
            Format::Gexf => "gexf",
            Format::Pathsample => "pathsample",
            Format::Csv => "csv",
        }
    }

    /// The files a directory format writes (empty for the one-file formats).
    pub fn directory_files(self) -> &'static [&'static str] {
        match self {
            Format::Pathsample => &["min.data", "ts.data", "points.min", "points.ts", "README.txt"],
            Format::Csv => &["nodes.csv", "edges.csv"],
            _ => &[],
        }
    }
}

/// The marker written into GraphML and GEXF files, by which a later export recognises them.
const MARKER: &str = "hydra-batch export";

/// A float that reads back to the same f64: the shortest round-trip digits, positional for
/// magnitudes in [1e-4, 1e7) and zero, scientific otherwise (`NaN`, `inf` and `-inf` for the
/// others).
fn num(v: f64) -> String {
    if v == 0.0 || (v.is_finite() && (1e-4..1e7).contains(&v.abs())) {
        format!("{v}")
    } else if v.is_finite() {
        format!("{v:e}")
    } else if v.is_nan() {
        "NaN".into()
    } else if v > 0.0 {
        "inf".into()
    } else {
        "-inf".into()
    }
}

fn xml(s: &str) -> String {
    super::html::escape(s)
}

/// Check that `out` may be written by `format`: a new path, or a previous export of the same
/// format; never a store, never a directory holding the store.
fn check_target(format: Format, out: &Path, store: &Path) -> Result<()> {
    let store_c = store.canonicalize().ok();
    if format.directory_files().is_empty() {
        if out.is_dir() {
            return Err(ReportError::OutExists(out.to_path_buf(), format.name()));
        }
        if out.exists() {
            if out.canonicalize().ok() == store_c {
                return Err(ReportError::OutIsStore {
                    out: out.to_path_buf(),
                    store: store.to_path_buf(),
                });
            }
            let head: Vec<u8> = std::fs::read(out)
                .map_err(io(out))?
                .into_iter()
                .take(4096)
                .collect();
            let head = String::from_utf8_lossy(&head);
            let tag = if format == Format::Graphml {
                "<graphml"
            } else {
                "<gexf"
            };
            if !(head.contains(MARKER) && head.contains(tag)) {
                return Err(ReportError::OutExists(out.to_path_buf(), format.name()));
            }
        }
        return Ok(());
    }
    if out.exists() && !out.is_dir() {
        return Err(ReportError::OutNotDirectory(out.to_path_buf()));
    }
    if out.is_dir() {
        let dir = out.canonicalize().map_err(io(out))?;
        if store_c.as_ref().is_some_and(|s| s.starts_with(&dir)) {
            return Err(ReportError::OutIsStore {
                out: out.to_path_buf(),
                store: store.to_path_buf(),
            });
        }
        for entry in std::fs::read_dir(out).map_err(io(out))? {
            let entry = entry.map_err(io(out))?;
            let name = entry.file_name();
            let ours = name
                .to_str()
                .is_some_and(|n| format.directory_files().contains(&n));
            if !ours || !entry.path().is_file() {
                return Err(ReportError::OutExists(out.to_path_buf(), format.name()));
            }
        }
    }
    Ok(())
}

/// Export the network of the store `db` in `format` to `out` (a file for GraphML and GEXF, a
/// directory for PATHSAMPLE and CSV). Returns the files written.
pub fn export(db: &Path, format: Format, out: &Path) -> Result<Vec<PathBuf>> {
    let net = Network::open(db)?;
    check_target(format, out, db)?;
    let write = |path: PathBuf, bytes: &[u8]| -> Result<PathBuf> {
        std::fs::write(&path, bytes).map_err(io(&path))?;
        Ok(path)
    };
    // Like `report`, create what is missing of the path.
    if !format.directory_files().is_empty() {
        std::fs::create_dir_all(out).map_err(io(out))?;
    } else if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io(parent))?;
    }
    match format {
        Format::Graphml => Ok(vec![write(out.to_path_buf(), graphml(&net).as_bytes())?]),
        Format::Gexf => Ok(vec![write(out.to_path_buf(), gexf(&net).as_bytes())?]),
        Format::Csv => {
            let (nodes, edges) = csv(&net);
            Ok(vec![
                write(out.join("nodes.csv"), nodes.as_bytes())?,
                write(out.join("edges.csv"), edges.as_bytes())?,
            ])
        }
        Format::Pathsample => {
            let p = pathsample(&net);
            Ok(vec![
                write(out.join("min.data"), p.min_data.as_bytes())?,
                write(out.join("ts.data"), p.ts_data.as_bytes())?,
                write(out.join("points.min"), &p.points_min)?,
                write(out.join("points.ts"), &p.points_ts)?,
                write(out.join("README.txt"), p.readme.as_bytes())?,
            ])
        }
    }
}

/// A typed attribute of a node or an edge.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Double(f64),
    Long(i64),
    Int(i64),
    Bool(bool),
    Text(String),
}

impl Value {
    fn text(&self) -> String {
        match self {
            Value::Double(v) => num(*v),
            Value::Long(v) | Value::Int(v) => v.to_string(),
            Value::Bool(v) => v.to_string(),
            Value::Text(s) => s.clone(),
        }
    }
}

/// Attribute names and types, in the order they are declared.
const NODE_ATTRS: [(&str, &str); 14] = [
    ("minimum", "long"),
    ("energy", "double"),
    ("log10_energy", "double"),
    ("label", "string"),
    ("state", "string"),
    ("explored", "boolean"),
    ("source", "string"),
    ("parent", "long"),
    ("depth", "int"),
    ("n_rattlers", "int"),
    ("contacts", "int"),
    ("max_force", "double"),
    ("min_eigenvalue", "double"),
    ("coords", "string"),
];

const EDGE_ATTRS: [(&str, &str); 16] = [
    ("edge", "long"),
    ("saddle", "long"),
    ("saddle_energy", "double"),
    ("barrier_forward", "double"),
    ("barrier_backward", "double"),
    ("log10_barrier_forward", "double"),
    ("log10_barrier_backward", "double"),
    ("self_loop", "boolean"),
    ("hessian_index", "int"),
    ("negative_eigenvalue", "double"),
    ("string_index", "long"),
    ("near_is_start", "boolean"),
    ("far_converged", "boolean"),
    ("descent_iterations", "long"),
    ("descent_force_evals", "long"),
    ("descent_hessian_evals", "long"),
];

/// A node's attribute values (absent ones left out: the start has no parent, a floppy minimum
/// no log10 energy nor eigenvalue).
fn node_values(net: &Network, m: &MinimumRow) -> Vec<(&'static str, Value)> {
    let mut v = vec![
        ("minimum", Value::Long(m.id)),
        ("energy", Value::Double(m.energy)),
    ];
    if let Some(l) = super::stats::log10_positive(m.energy) {
        v.push(("log10_energy", Value::Double(l)));
    }
    v.push(("label", Value::Text(m.label.clone())));
    v.push(("state", Value::Text(net.state(m.id).to_string())));
    v.push(("explored", Value::Bool(net.is_explored(m.id))));
    v.push(("source", Value::Text(m.source.to_string())));
    if let Some(p) = m.parent {
        v.push(("parent", Value::Long(p)));
    }
    v.push(("depth", Value::Int(m.depth)));
    v.push(("n_rattlers", Value::Int(m.rattlers.len() as i64)));
    v.push(("contacts", Value::Int(m.contacts as i64)));
    v.push(("max_force", Value::Double(m.max_force)));
    if let Some(e) = m.min_eigenvalue {
        v.push(("min_eigenvalue", Value::Double(e)));
    }
    v.push((
        "coords",
        Value::Text(serde_json::to_string(&m.coords).expect("numbers encode")),
    ));
    v
}

fn edge_values(net: &Network, e: &EdgeRow) -> Vec<(&'static str, Value)> {
    let s = net.saddle(e.saddle).expect("checked at load");
    let mut v = vec![
        ("edge", Value::Long(e.id)),
        ("saddle", Value::Long(e.saddle)),
        ("saddle_energy", Value::Double(s.energy)),
        ("barrier_forward", Value::Double(e.barrier_forward)),
        ("barrier_backward", Value::Double(e.barrier_backward)),
    ];
    if let Some(l) = super::stats::log10_positive(e.barrier_forward) {
        v.push(("log10_barrier_forward", Value::Double(l)));
    }
    if let Some(l) = super::stats::log10_positive(e.barrier_backward) {
        v.push(("log10_barrier_backward", Value::Double(l)));
    }
    v.extend([
        ("self_loop", Value::Bool(e.from_minimum == e.to_minimum)),
        ("hessian_index", Value::Int(s.hessian_index as i64)),
        ("negative_eigenvalue", Value::Double(s.negative_eigenvalue)),
        ("string_index", Value::Long(s.string_index as i64)),
        ("near_is_start", Value::Bool(e.near_is_start)),
        ("far_converged", Value::Bool(e.far_converged)),
        ("descent_iterations", Value::Long(e.descent_iterations as i64)),
        ("descent_force_evals", Value::Long(e.descent_force_evals as i64)),
    ]);
    // (None in a store from before schema 4.)
    if let Some(h) = e.descent_hessian_evals {
        v.push(("descent_hessian_evals", Value::Long(h as i64)));
    }
    v
}

/// The ring layout of the network pictures (start in the centre, ring = depth).
fn positions(net: &Network) -> std::collections::BTreeMap<i64, (f64, f64)> {
    let ring: Vec<RingNode> = net
        .minima
        .iter()
        .map(|m| RingNode {
            id: m.id,
            depth: m.depth,
            parent: m.parent,
        })
        .collect();
    layout::ring_layout(&ring)
}

/// The GraphML document of `net`.
pub fn graphml(net: &Network) -> String {
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        out,
        "<!-- {MARKER} {}: minima are nodes, saddles are edges (directed from the explored minimum that found \
         the saddle to the far minimum); {} nodes, {} edges. -->",
        env!("CARGO_PKG_VERSION"),
        net.minima.len(),
        net.edges.len()
    );
    out.push_str(
        "<graphml xmlns=\"http://graphml.graphdrawing.org/xmlns\" \
         xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" \
         xsi:schemaLocation=\"http://graphml.graphdrawing.org/xmlns http://graphml.graphdrawing.org/xmlns/1.0/graphml.xsd\">\n",
    );
    for (name, ty) in NODE_ATTRS {
        let _ = writeln!(
            out,
            "  <key id=\"n_{name}\" for=\"node\" attr.name=\"{name}\" attr.type=\"{ty}\"/>"
        );
    }
    for (name, ty) in [("x", "double"), ("y", "double")] {
        let _ = writeln!(
            out,
            "  <key id=\"n_{name}\" for=\"node\" attr.name=\"{name}\" attr.type=\"{ty}\"/>"
        );
    }
    for (name, ty) in EDGE_ATTRS {
        let _ = writeln!(
            out,
            "  <key id=\"e_{name}\" for=\"edge\" attr.name=\"{name}\" attr.type=\"{ty}\"/>"
        );
    }
    let _ = writeln!(
        out,
        "  <graph id=\"{}\" edgedefault=\"directed\">",
        xml(&net.job.name)
    );
    let pos = positions(net);
    for m in &net.minima {
        let _ = writeln!(out, "    <node id=\"m{}\">", m.id);
        for (k, v) in node_values(net, m) {
            let _ = writeln!(out, "      <data key=\"n_{k}\">{}</data>", xml(&v.text()));
        }
        let (x, y) = pos[&m.id];
        let _ = writeln!(out, "      <data key=\"n_x\">{}</data>", num(x));
        let _ = writeln!(out, "      <data key=\"n_y\">{}</data>", num(y));
        out.push_str("    </node>\n");
    }
    for e in &net.edges {
        let _ = writeln!(
            out,
            "    <edge id=\"e{}\" source=\"m{}\" target=\"m{}\">",
            e.id, e.from_minimum, e.to_minimum
        );
        for (k, v) in edge_values(net, e) {
            let _ = writeln!(out, "      <data key=\"e_{k}\">{}</data>", xml(&v.text()));
        }
        out.push_str("    </edge>\n");
    }
    out.push_str("  </graph>\n</graphml>\n");
    out
}

/// GEXF's name of a type.
fn gexf_type(ty: &str) -> &str {
    match ty {
        "int" => "integer",
        other => other,
    }
}

/// The GEXF 1.2 document of `net`, with Gephi's visual attributes: nodes coloured by log10 E
/// (viridis), placed on the rings of the report's network picture, floppy minima as triangles.
pub fn gexf(net: &Network) -> String {
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    out.push_str(
        "<gexf xmlns=\"http://www.gexf.net/1.2draft\" xmlns:viz=\"http://www.gexf.net/1.2draft/viz\" version=\"1.2\">\n",
    );
    let _ = writeln!(
        out,
        "  <meta>\n    <creator>{MARKER} {}</creator>\n    <description>{}: minima (nodes) and saddles (edges, \
         directed from the explored minimum that found the saddle); {} nodes, {} edges</description>\n  </meta>",
        env!("CARGO_PKG_VERSION"),
        xml(&net.job.name),
        net.minima.len(),
        net.edges.len()
    );
    out.push_str("  <graph mode=\"static\" defaultedgetype=\"directed\">\n");
    out.push_str("    <attributes class=\"node\">\n");
    for (name, ty) in NODE_ATTRS {
        let _ = writeln!(
            out,
            "      <attribute id=\"{name}\" title=\"{name}\" type=\"{}\"/>",
            gexf_type(ty)
        );
    }
    out.push_str("    </attributes>\n    <attributes class=\"edge\">\n");
    for (name, ty) in EDGE_ATTRS {
        let _ = writeln!(
            out,
            "      <attribute id=\"{name}\" title=\"{name}\" type=\"{}\"/>",
            gexf_type(ty)
        );
    }
    out.push_str("    </attributes>\n    <nodes>\n");
    let pos = positions(net);
    let scale = ColourScale::spanning(
        net.minima
            .iter()
            .filter(|m| m.label != "floppy")
            .filter_map(|m| super::stats::log10_positive(m.energy)),
    );
    for m in &net.minima {
        let _ = writeln!(out, "      <node id=\"{}\" label=\"minimum {}\">", m.id, m.id);
        out.push_str("        <attvalues>\n");
        for (k, v) in node_values(net, m) {
            let _ = writeln!(
                out,
                "          <attvalue for=\"{k}\" value=\"{}\"/>",
                xml(&v.text())
            );
        }
        out.push_str("        </attvalues>\n");
        let (r, g, b) = match super::stats::log10_positive(m.energy) {
            Some(v) if m.label != "floppy" => scale.colour(v),
            _ => layout::viridis(0.0),
        };
        let (x, y) = pos[&m.id];
        let _ = writeln!(
            out,
            "        <viz:color r=\"{r}\" g=\"{g}\" b=\"{b}\"/>\n        <viz:position x=\"{}\" y=\"{}\" z=\"0.0\"/>\n        \
             <viz:size value=\"{}\"/>\n        <viz:shape value=\"{}\"/>",
            num(100.0 * x),
            num(100.0 * y),
            if net.is_explored(m.id) { 10 } else { 6 },
            if m.label == "floppy" { "triangle" } else { "disc" }
        );
        out.push_str("      </node>\n");
    }
    out.push_str("    </nodes>\n    <edges>\n");
    for e in &net.edges {
        let _ = writeln!(
            out,
            "      <edge id=\"{}\" source=\"{}\" target=\"{}\" label=\"saddle {}\">",
            e.id, e.from_minimum, e.to_minimum, e.saddle
        );
        out.push_str("        <attvalues>\n");
        for (k, v) in edge_values(net, e) {
            let _ = writeln!(
                out,
                "          <attvalue for=\"{k}\" value=\"{}\"/>",
                xml(&v.text())
            );
        }
        out.push_str("        </attvalues>\n      </edge>\n");
    }
    out.push_str("    </edges>\n  </graph>\n</gexf>\n");
    out
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn csv_row(values: &[(&'static str, Value)], columns: &[(&str, &str)]) -> String {
    columns
        .iter()
        .map(|(name, _)| {
            values
                .iter()
                .find(|(k, _)| k == name)
                .map_or(String::new(), |(_, v)| csv_field(&v.text()))
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// `nodes.csv` (one row per minimum) and `edges.csv` (one row per saddle, with `from_minimum`
/// and `to_minimum`); an absent value is an empty field.
pub fn csv(net: &Network) -> (String, String) {
    let mut nodes = NODE_ATTRS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(",");
    nodes = nodes.replacen("minimum", "id", 1);
    nodes.push('\n');
    for m in &net.minima {
        nodes.push_str(&csv_row(&node_values(net, m), &NODE_ATTRS));
        nodes.push('\n');
    }
    let mut edges = String::from("id,from_minimum,to_minimum,");
    edges.push_str(
        &EDGE_ATTRS
            .iter()
            .skip(1)
            .map(|(n, _)| *n)
            .collect::<Vec<_>>()
            .join(","),
    );
    edges.push('\n');
    let columns: Vec<(&str, &str)> = EDGE_ATTRS.iter().skip(1).copied().collect();
    for e in &net.edges {
        let _ = writeln!(
            edges,
            "{},{},{},{}",
            e.id,
            e.from_minimum,
            e.to_minimum,
            csv_row(&edge_values(net, e), &columns)
        );
    }
    (nodes, edges)
}

/// PATHSAMPLE's database files.
pub struct Pathsample {
    pub min_data: String,
    pub ts_data: String,
    pub points_min: Vec<u8>,
    pub points_ts: Vec<u8>,
    pub readme: String,
}

/// Placeholders for what the store does not hold (documented in the README written beside).
const LOG_PRODUCT_FREQUENCIES: f64 = 0.0;
const POINT_GROUP_ORDER: u32 = 1;
const MOMENTS_OF_INERTIA: &str = "1.0 1.0 1.0";

/// One record of points.min / points.ts: 3N little-endian f64, (x, y, 0) per disk.
fn point_record(coords: &[f64], out: &mut Vec<u8>) {
    for xy in coords.chunks(2) {
        for v in [xy[0], xy.get(1).copied().unwrap_or(0.0), 0.0] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}

/// The PATHSAMPLE files of `net`: line k of `min.data` is minimum k in id order, line k of
/// `ts.data` edge k in id order.
pub fn pathsample(net: &Network) -> Pathsample {
    let mut p = Pathsample {
        min_data: String::new(),
        ts_data: String::new(),
        points_min: Vec::new(),
        points_ts: Vec::new(),
        readme: String::new(),
    };
    let mut line = std::collections::BTreeMap::new();
    for (k, m) in net.minima.iter().enumerate() {
        line.insert(m.id, k + 1);
        let _ = writeln!(
            p.min_data,
            "{} {} {POINT_GROUP_ORDER} {MOMENTS_OF_INERTIA}",
            num(m.energy),
            num(LOG_PRODUCT_FREQUENCIES)
        );
        point_record(&m.coords, &mut p.points_min);
    }
    for e in &net.edges {
        let s = net.saddle(e.saddle).expect("checked at load");
        let _ = writeln!(
            p.ts_data,
            "{} {} {POINT_GROUP_ORDER} {} {} {MOMENTS_OF_INERTIA}",
            num(s.energy),
            num(LOG_PRODUCT_FREQUENCIES),
            line[&e.from_minimum],
            line[&e.to_minimum]
        );
        point_record(&s.coords, &mut p.points_ts);
    }
    let n = net.disks.n();
    p.readme = format!(
        "PATHSAMPLE database written by {MARKER} {version} from {store} (job {job}).\n\
         \n\
         min.data   one line per minimum, {minima} lines in increasing hydra-batch id (line k is the\n\
         \x20          minimum with the k-th smallest id; ids are 1, 2, ... so normally line k = id k):\n\
         \x20          energy  log_product_of_frequencies  point_group_order  Ix Iy Iz\n\
         ts.data    one line per saddle (= edge), {edges} lines in edge id order:\n\
         \x20          energy  log_product_of_frequencies  point_group_order  min1  min2  Ix Iy Iz\n\
         \x20          min1 = the explored minimum whose string found the saddle, min2 = the minimum on\n\
         \x20          its far side (line numbers of min.data, from 1); self-loops (min1 = min2) and\n\
         \x20          several saddles between one pair are kept.\n\
         points.min, points.ts   coordinates without header, one record per line above: 3N = {dof}\n\
         \x20          little-endian f64, (x, y, 0) for each of the N = {n} disks (the system is 2D, z = 0;\n\
         \x20          PATHSAMPLE: NATOMS {n}, unformatted direct access).\n\
         \n\
         The store does not hold frequencies, symmetry or moments; these placeholder values stand in:\n\
         log_product_of_frequencies = {lpf} (every state the same vibrational prefactor),\n\
         point_group_order = {pg} (disks are labelled: no symmetry), Ix Iy Iz = {moi} (unused for\n\
         disks in a box). Energies are hydra-batch's (each pair counted once: see its README).\n",
        version = env!("CARGO_PKG_VERSION"),
        store = net.path.display(),
        job = net.job.name,
        minima = net.minima.len(),
        edges = net.edges.len(),
        dof = 3 * n,
        lpf = num(LOG_PRODUCT_FREQUENCIES),
        pg = POINT_GROUP_ORDER,
        moi = MOMENTS_OF_INERTIA,
    );
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip() {
        for v in [
            2.8504706651342796e-6,
            0.1,
            -3.0,
            1e-300,
            123456.789,
            0.0,
            -5.545083424063766,
            1e7,
            1e-4,
        ] {
            assert_eq!(num(v).parse::<f64>().unwrap(), v);
        }
        assert_eq!(num(0.0), "0");
        assert_eq!(num(-4.5), "-4.5");
        assert_eq!(num(2.5e-6), "2.5e-6");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(num(f64::NEG_INFINITY), "-inf");
    }

    #[test]
    fn point_records_are_xyz_little_endian() {
        let mut out = Vec::new();
        point_record(&[0.25, 0.5, 0.75, 1.0], &mut out);
        assert_eq!(out.len(), 6 * 8);
        let v: Vec<f64> = out
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(v, vec![0.25, 0.5, 0.0, 0.75, 1.0, 0.0]);
    }

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("[1,2]"), "\"[1,2]\"");
        assert_eq!(csv_field("plain"), "plain");
        assert_eq!(csv_field("a\"b"), "\"a\"\"b\"");
    }
}
