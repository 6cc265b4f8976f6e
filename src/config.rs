//! Configuration files: `{"coords": [x0, y0, x1, y1, ...]}` with optional `"radii"` and
//! `"box": [lx, ly]`, validated before any numerics sees them.
//!
//! Outputs of `minimize` and `saddles` are configuration files too (extra keys are ignored, near
//! misses of the three are refused), and a path may end in `#/json/pointer` to pick a nested
//! configuration, such as `out.json#/saddles/0/far_minimum`.

use crate::model::{HertzDisks, Landscape, StateError, SystemError};
use std::path::Path;

/// What is wrong with a configuration file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not valid JSON: {message}")]
    Json { path: String, message: String },
    #[error("{path}: no value at JSON pointer {pointer}")]
    Pointer { path: String, pointer: String },
    #[error("{path}: {message}")]
    Shape { path: String, message: String },
    #[error("{path}: {source}")]
    System {
        path: String,
        #[source]
        source: SystemError,
    },
    #[error("{path}: {source}")]
    State {
        path: String,
        #[source]
        source: StateError,
    },
}

#[derive(serde::Deserialize)]
struct ConfigFile {
    coords: Vec<f64>,
    radii: Option<Vec<f64>>,
    #[serde(rename = "box")]
    box_size: Option<[f64; 2]>,
}

/// A validated configuration: the system and a state of it.
#[derive(Debug, Clone)]
pub struct Configuration {
    pub disks: HertzDisks,
    pub coords: Vec<f64>,
}

/// Read `FILE` or `FILE#/pointer`, build the system (the paper's unless radii are given) and
/// check the state: right length, finite, every centre inside the box.
pub fn load(spec: &str) -> Result<Configuration, ConfigError> {
    let (file, pointer) = match spec.split_once('#') {
        Some((f, p)) => (f, Some(p)),
        None => (spec, None),
    };
    let text = std::fs::read_to_string(Path::new(file)).map_err(|source| ConfigError::Io {
        path: file.to_string(),
        source,
    })?;
    parse(&text, file, pointer)
}

/// [`load`] on text already read; `path` names it in messages.
pub fn parse(text: &str, path: &str, pointer: Option<&str>) -> Result<Configuration, ConfigError> {
    let json_err = |e: serde_json::Error| ConfigError::Json {
        path: path.to_string(),
        message: e.to_string(),
    };
    let mut value: serde_json::Value = serde_json::from_str(text).map_err(json_err)?;
    if let Some(p) = pointer {
        value = value.pointer(p).cloned().ok_or_else(|| ConfigError::Pointer {
            path: path.to_string(),
            pointer: p.to_string(),
        })?;
    }
    let shape = |message: String| ConfigError::Shape {
        path: path.to_string(),
        message,
    };
    if !value.is_object() {
        return Err(shape("expected a JSON object with a \"coords\" array".into()));
    }
    // Other keys are ignored (outputs carry energies and labels), so a misspelt `radii` or `box`
    // would silently give the paper's system: a key close to a known one is refused.
    if let Some(object) = value.as_object() {
        for key in object.keys() {
            if let Some(known) = misspelt(key) {
                return Err(shape(format!(
                    "unknown key {key:?}: did you mean {known:?}? (keys other than coords, radii \
                     and box are ignored)"
                )));
            }
        }
    }
    if let Some(coords) = value.get("coords").and_then(|c| c.as_array()) {
        if let Some(k) = coords.iter().position(|v| !v.is_number()) {
            return Err(shape(format!(
                "coords[{k}] is {} (expected a finite number)",
                coords[k]
            )));
        }
    }
    let file: ConfigFile = serde_json::from_value(value).map_err(|e| shape(e.to_string()))?;
    let system = |source| ConfigError::System {
        path: path.to_string(),
        source,
    };
    let disks = match file.radii {
        Some(radii) => {
            let [lx, ly] = file.box_size.unwrap_or([1.0, 1.0]);
            HertzDisks::new(radii, lx, ly, 1.0).map_err(system)?
        }
        None => match file.box_size {
            Some([lx, ly]) => {
                HertzDisks::new(HertzDisks::paper().radii().to_vec(), lx, ly, 1.0).map_err(system)?
            }
            None => HertzDisks::paper(),
        },
    };
    if file.coords.len() != disks.dim() {
        return Err(shape(format!(
            "coords has {} numbers but the system of {} disks needs {} (x0, y0, x1, y1, ...)",
            file.coords.len(),
            disks.n(),
            disks.dim()
        )));
    }
    disks
        .check_state(&file.coords)
        .map_err(|source| ConfigError::State {
            path: path.to_string(),
            source,
        })?;
    Ok(Configuration {
        disks,
        coords: file.coords,
    })
}

/// The key of a configuration that `key` is a near miss of, if any: the same but for case, one
/// edit away, starting with it (`box_size`), or, for the longer `coords` and `radii`, starting
/// with the same four letters (`radius`, `coordinates`). Short unrelated keys (`job`, `max`,
/// `ratio`) are not near misses.
fn misspelt(key: &str) -> Option<&'static str> {
    const KNOWN: [&str; 3] = ["coords", "radii", "box"];
    if KNOWN.contains(&key) {
        return None;
    }
    let lower = key.to_lowercase();
    KNOWN.into_iter().find(|known| {
        lower == *known
            || edit_distance(&lower, known) <= 1
            || lower.starts_with(known)
            || (known.len() >= 5 && lower.get(..4) == known.get(..4))
    })
}

/// Levenshtein distance between `a` and `b` (by characters).
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitute = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_misses_of_the_keys_are_caught_and_output_keys_are_not() {
        assert_eq!(edit_distance("radius", "radii"), 2);
        assert_eq!(edit_distance("", "box"), 3);
        assert_eq!(edit_distance("coords", "coords"), 0);
        for (key, known) in [
            ("radius", "radii"),
            ("radi", "radii"),
            ("coord", "coords"),
            ("cords", "coords"),
            ("coordinates", "coords"),
            ("Box", "box"),
            ("RADII", "radii"),
            ("boxes", "box"),
            ("box_size", "box"),
            ("bx", "box"),
        ] {
            assert_eq!(misspelt(key), Some(known), "{key}");
        }
        // Short or unrelated keys a user may add.
        for key in [
            "x", "lx", "ly", "dx", "to", "max", "pos", "top", "job", "tol", "idx", "ratio", "words",
            "colors", "rad",
        ] {
            assert_eq!(misspelt(key), None, "{key}");
        }
        // Every key that `minimize` and `saddles` write (src/cli/oneshot.rs).
        for key in [
            "attempts",
            "barrier_backward",
            "barrier_forward",
            "box",
            "contacts",
            "converged",
            "coords",
            "descent_force_evals",
            "descent_hessian_evals",
            "descent_iterations",
            "descent_seconds",
            "duplicate_of_string",
            "energy",
            "far_is_start",
            "far_minimum",
            "force_evals",
            "found_by_strings",
            "hessian_evals",
            "id",
            "index",
            "index_reference",
            "iterations",
            "kick_disk",
            "kick_theta",
            "label",
            "lowest_eigenvalues",
            "max_force",
            "method",
            "min_nonrattler_eigenvalue",
            "near_is_start",
            "near_minimum_energy",
            "negative_eigenvalue",
            "one_transition_cuts",
            "outcome",
            "outcome_counts",
            "pair_contacts",
            "params",
            "path",
            "path_energies",
            "radii",
            "rattlers",
            "saddle",
            "saddle_energy",
            "saddles",
            "seconds",
            "seed",
            "start",
            "string",
            "strings",
            "truncations",
            "wall_contacts",
        ] {
            assert_eq!(misspelt(key), None, "{key}");
        }
    }
}
