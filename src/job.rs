//! Job files: everything that determines a run's results, validated and resolved once.
//!
//! A job file names the system, the start, the method and its parameters, the budget and a seed.
//! Parameters not given take the chosen method's defaults; the resolved job (every parameter
//! spelled out) is what the store keeps, so a resume never depends on this program's defaults or
//! on the environment.

use crate::explore::{Method, SearchParams};
use crate::model::{HertzDisks, Landscape, MAX_DISKS};
use crate::numerics::identity::{Floppy, IdentityRule};
use crate::numerics::string::{batch_refused, images_refused};
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// What is wrong with a job file. Messages name the field.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not valid JSON: {message}")]
    Json { path: String, message: String },
    #[error("{path}: field `{field}`: {message}")]
    Field {
        path: String,
        field: String,
        message: String,
    },
}

/// The system of disks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemSpec {
    /// Number of disks with the paper's size ratio and packing fraction (19: the paper's system).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disks: Option<usize>,
    /// Explicit radii (instead of `disks`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radii: Option<Vec<f64>>,
    /// Box sides `[lx, ly]` with explicit radii (default `[1, 1]`).
    #[serde(default, rename = "box", skip_serializing_if = "Option::is_none")]
    pub box_size: Option<[f64; 2]>,
}

/// Where the exploration starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Minimise from a uniformly random configuration with this seed; if that minimum is not
    /// jammed, seeds `random_seed + 1, + 2, ...` are tried (up to 1000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_seed: Option<u64>,
    /// Or start from these coordinates (minimised first).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coords: Option<Vec<f64>>,
}

/// How minima are sampled (model.md section 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampling {
    /// Explore from one minimum, then every new jammed minimum in the order found.
    #[default]
    Hydra,
    /// Draw `random_minima` minima from uniformly random starts, classify them (Fig 2), and
    /// explore the first `explored_minima` jammed ones independently: minima their saddles lead to
    /// are stored but not explored.
    Random,
}

/// A job file as written by a user.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JobFile {
    name: String,
    #[serde(default)]
    description: Option<String>,
    seed: u64,
    #[serde(default)]
    sampling: Sampling,
    #[serde(default)]
    system: Option<SystemSpec>,
    start: StartSpec,
    /// Minima to explore.
    explored_minima: u64,
    /// Minima to draw from random starts (random sampling only).
    #[serde(default)]
    random_minima: Option<u64>,
    strings_per_minimum: u64,
    method: Method,
    /// Overrides of the method's parameters (see `SearchParams`), nested like the resolved job.
    #[serde(default)]
    params: Option<Value>,
}

/// A validated job with every parameter resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    pub name: String,
    pub description: Option<String>,
    pub seed: u64,
    pub sampling: Sampling,
    pub system: SystemSpec,
    pub start: StartSpec,
    pub explored_minima: u64,
    /// Minima drawn from random starts (random sampling), from `start.random_seed` on.
    #[serde(default)]
    pub random_minima: Option<u64>,
    pub strings_per_minimum: u64,
    pub method: Method,
    pub params: SearchParams,
}

fn field(path: &str, field: impl Into<String>, message: impl Into<String>) -> JobError {
    JobError::Field {
        path: path.to_string(),
        field: field.into(),
        message: message.into(),
    }
}

/// Overlay `over` onto `base`, refusing keys that `base` does not have.
fn overlay(base: &mut Value, over: &Value, at: &str, path: &str) -> Result<(), JobError> {
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                let here = format!("{at}.{k}");
                match b.get_mut(k) {
                    None => {
                        let known: Vec<&String> = b.keys().collect();
                        return Err(field(
                            path,
                            here,
                            format!("unknown field; expected one of {known:?}"),
                        ));
                    }
                    Some(slot) if slot.is_object() && v.is_object() => overlay(slot, v, &here, path)?,
                    Some(slot) => *slot = v.clone(),
                }
            }
            Ok(())
        }
        _ => Err(field(path, at, "expected an object")),
    }
}

fn positive(path: &str, name: &str, v: f64) -> Result<(), JobError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(field(
            path,
            name,
            format!("must be a finite number above 0, got {v}"),
        ))
    }
}

/// The parameters of `method` for a system of `disks` disks ([`SearchParams::for_system`]) with
/// a job file's `params` object laid over them: keys that the
/// parameters do not have are refused, objects are merged key by key, anything else replaces
/// the default, but for `params.method`, which must stay `method`; `path` names the source in
/// messages. The job file's rule, also for the benchmarks and examples that take parameters from
/// the environment.
pub fn method_params(
    method: Method,
    disks: usize,
    over: Option<&Value>,
    path: &str,
) -> Result<SearchParams, JobError> {
    let mut params = serde_json::to_value(SearchParams::for_system(method, disks)).expect("params encode");
    if let Some(over) = over {
        overlay(&mut params, over, "params", path)?;
    }
    let params: SearchParams = serde_path_to_error::deserialize(&params)
        .map_err(|e| field(path, format!("params.{}", e.path()), e.into_inner().to_string()))?;
    if params.method != method {
        let name = |m: Method| serde_json::to_string(&m).expect("a method encodes");
        return Err(field(
            path,
            "params.method",
            format!(
                "{} differs from the job's `method` {}; the method is chosen by the top-level `method`",
                name(params.method),
                name(method)
            ),
        ));
    }
    Ok(params)
}

/// JSON text to a value, as `serde_json::from_str` reads it but refusing an object that repeats
/// a key: serde_json keeps the last one silently, so a job file with `"method": "fast"` and,
/// further down, `"method": "paper"` would run paper mode.
fn strict_json(text: &str) -> Result<Value, serde_json::Error> {
    use serde::de::{DeserializeSeed, Deserializer, Error, MapAccess, SeqAccess, Visitor};

    struct Strict;
    impl<'de> DeserializeSeed<'de> for Strict {
        type Value = Value;
        fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
            d.deserialize_any(Strict)
        }
    }
    impl<'de> Visitor<'de> for Strict {
        type Value = Value;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a JSON value")
        }
        fn visit_bool<E: Error>(self, v: bool) -> Result<Value, E> {
            Ok(Value::Bool(v))
        }
        fn visit_i64<E: Error>(self, v: i64) -> Result<Value, E> {
            Ok(Value::from(v))
        }
        fn visit_u64<E: Error>(self, v: u64) -> Result<Value, E> {
            Ok(Value::from(v))
        }
        fn visit_f64<E: Error>(self, v: f64) -> Result<Value, E> {
            Ok(Value::from(v))
        }
        fn visit_str<E: Error>(self, v: &str) -> Result<Value, E> {
            Ok(Value::from(v))
        }
        fn visit_unit<E: Error>(self) -> Result<Value, E> {
            Ok(Value::Null)
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
            let mut items = Vec::new();
            while let Some(item) = seq.next_element_seed(Strict)? {
                items.push(item);
            }
            Ok(Value::Array(items))
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
            let mut object = serde_json::Map::new();
            while let Some(key) = map.next_key::<String>()? {
                if object.contains_key(&key) {
                    return Err(A::Error::custom(format!("the key `{key}` appears twice")));
                }
                let value = map.next_value_seed(Strict)?;
                object.insert(key, value);
            }
            Ok(Value::Object(object))
        }
    }

    let mut de = serde_json::Deserializer::from_str(text);
    let value = Strict.deserialize(&mut de)?;
    de.end()?;
    Ok(value)
}

impl Job {
    /// Read and validate a job file.
    pub fn load(path: &str) -> Result<(Job, String), JobError> {
        let text = std::fs::read_to_string(path).map_err(|source| JobError::Io {
            path: path.to_string(),
            source,
        })?;
        let job = Self::parse(&text, path)?;
        Ok((job, text))
    }

    /// Validate job text; `path` names it in messages.
    pub fn parse(text: &str, path: &str) -> Result<Job, JobError> {
        let value = strict_json(text).map_err(|e| JobError::Json {
            path: path.to_string(),
            message: e.to_string(),
        })?;
        if !value.is_object() {
            return Err(field(path, "(top level)", "a job file is a JSON object"));
        }
        let de = serde_path_to_error::deserialize::<_, JobFile>(&value);
        let file = de.map_err(|e| {
            let at = e.path().to_string();
            field(
                path,
                if at == "." { "(top level)".into() } else { at },
                e.into_inner().to_string(),
            )
        })?;
        let system = file.system.unwrap_or(SystemSpec {
            disks: Some(19),
            radii: None,
            box_size: None,
        });
        // (A system that names both or neither is refused by `validate` below.)
        let n = system.disks.or(system.radii.as_ref().map(Vec::len)).unwrap_or(19);
        let params = method_params(file.method, n, file.params.as_ref(), path)?;
        let job = Job {
            name: file.name,
            description: file.description,
            seed: file.seed,
            sampling: file.sampling,
            system,
            start: file.start,
            explored_minima: file.explored_minima,
            random_minima: file.random_minima,
            strings_per_minimum: file.strings_per_minimum,
            method: file.method,
            params,
        };
        job.check(path)?;
        Ok(job)
    }

    /// The system the job describes.
    pub fn disks(&self) -> Result<HertzDisks, String> {
        match (&self.system.disks, &self.system.radii) {
            (Some(_), Some(_)) => Err("give either `disks` or `radii`, not both".into()),
            (Some(19), None) if self.system.box_size.is_none() => Ok(HertzDisks::paper()),
            (Some(n), None) if self.system.box_size.is_none() => {
                if (2..=MAX_DISKS).contains(n) {
                    Ok(HertzDisks::paper_like(*n))
                } else {
                    Err(format!("between 2 and {MAX_DISKS} disks, got {n}"))
                }
            }
            (Some(_), None) => Err("`box` goes with explicit `radii`".into()),
            (None, Some(radii)) => {
                let [lx, ly] = self.system.box_size.unwrap_or([1.0, 1.0]);
                HertzDisks::new(radii.clone(), lx, ly, 1.0).map_err(|e| e.to_string())
            }
            (None, None) => Err("give `disks` or `radii`".into()),
        }
    }

    /// The checks of a job, and its system: those of [`Job::parse`], and of a job read back from
    /// a store (`path` names it in messages), so that a store written by another version, or
    /// edited, gets an error instead of a run that aborts on memory.
    pub fn check(&self, path: &str) -> Result<HertzDisks, JobError> {
        let disks = self.disks().map_err(|m| field(path, "system", m))?;
        if self.name.trim().is_empty() {
            return Err(field(path, "name", "must not be empty"));
        }
        match (&self.start.random_seed, &self.start.coords) {
            (Some(_), Some(_)) => {
                return Err(field(path, "start", "give `random_seed` or `coords`, not both"))
            }
            (None, None) => return Err(field(path, "start", "give `random_seed` or `coords`")),
            (None, Some(c)) => {
                if c.len() != disks.dim() {
                    return Err(field(
                        path,
                        "start.coords",
                        format!(
                            "has {} numbers, the system of {} disks needs {}",
                            c.len(),
                            disks.n(),
                            disks.dim()
                        ),
                    ));
                }
                disks
                    .check_state(c)
                    .map_err(|e| field(path, "start.coords", e.to_string()))?;
            }
            _ => {}
        }
        match (self.sampling, self.random_minima) {
            (Sampling::Random, None) => {
                return Err(field(
                    path,
                    "random_minima",
                    "random sampling needs the number of minima to draw",
                ))
            }
            (Sampling::Random, Some(0)) | (Sampling::Random, Some(100_001..)) => {
                return Err(field(path, "random_minima", "must be between 1 and 100000"))
            }
            (Sampling::Random, _) if self.start.random_seed.is_none() => {
                return Err(field(
                    path,
                    "start",
                    "random sampling draws from `random_seed` on; give it",
                ))
            }
            (Sampling::Hydra, Some(_)) => {
                return Err(field(path, "random_minima", "goes with \"sampling\": \"random\""))
            }
            _ => {}
        }
        if self.explored_minima == 0 {
            return Err(field(path, "explored_minima", "must be at least 1"));
        }
        if self.strings_per_minimum == 0 || self.strings_per_minimum > 1_000_000 {
            return Err(field(
                path,
                "strings_per_minimum",
                "must be between 1 and 1000000",
            ));
        }
        check_params(&self.params, &disks, Some(self.strings_per_minimum), path)?;
        Ok(disks)
    }
}

/// The checks of a job file's `params` for `disks` (those of [`Job::check`] that need no more of
/// the job than its strings per minimum, when given), for the benchmarks and examples that take
/// parameters from the environment too: they accept nothing a job file refuses.
pub fn check_params(
    p: &SearchParams,
    disks: &HertzDisks,
    strings_per_minimum: Option<u64>,
    path: &str,
) -> Result<(), JobError> {
    for (name, images) in [
        ("params.climb.images", p.climb.images),
        ("params.descent.images", p.descent.images),
    ] {
        if let Some(why) = images_refused(images, disks.dim()) {
            return Err(field(path, name, why));
        }
    }
    if let Some(why) = strings_per_minimum.and_then(|k| batch_refused(k, p.climb.images, disks.dim())) {
        return Err(field(path, "strings_per_minimum", why));
    }
    if !(p.climb.nu.is_finite() && p.climb.nu > 1.0) {
        return Err(field(
            path,
            "params.climb.nu",
            format!("must be a number above 1, got {}", p.climb.nu),
        ));
    }
    positive(path, "params.climb.dt", p.climb.dt)?;
    positive(path, "params.climb.step_tol", p.climb.step_tol)?;
    if let Some(t) = p.climb.force_tol {
        positive(path, "params.climb.force_tol", t)?;
    }
    if !(p.climb.truncation_tol.is_finite() && p.climb.truncation_tol >= 0.0) {
        return Err(field(
            path,
            "params.climb.truncation_tol",
            "must be a finite number, 0 or above",
        ));
    }
    if let Some(m) = p.climb.max_move {
        positive(path, "params.climb.max_move", m)?;
    }
    if let Some(c) = p.climb.stability {
        if !(c.is_finite() && c > 0.0 && c < 2.0) {
            return Err(field(
                path,
                "params.climb.stability",
                format!("must be above 0 and below 2 (explicit Euler's limit), got {c}"),
            ));
        }
    }
    if p.climb.max_iter == 0 {
        return Err(field(path, "params.climb.max_iter", "must be at least 1"));
    }
    positive(path, "params.kick", p.kick)?;
    if p.kick > 0.5 * disks.box_size().0.min(disks.box_size().1) {
        return Err(field(
            path,
            "params.kick",
            format!("{} is larger than half the box", p.kick),
        ));
    }
    if let Some(h) = &p.hand_off {
        if h.every == 0 {
            return Err(field(path, "params.hand_off.every", "must be at least 1"));
        }
        positive(path, "params.hand_off.max_force", h.max_force)?;
        positive(path, "params.hand_off.negative_tol", h.negative_tol)?;
        positive(path, "params.hand_off.max_move", h.max_move)?;
        if !(0.0..=1.0).contains(&h.min_overlap) {
            return Err(field(
                path,
                "params.hand_off.min_overlap",
                "must be between 0 and 1",
            ));
        }
    }
    positive(path, "params.refine.ftol", p.refine.ftol)?;
    positive(path, "params.refine.accept", p.refine.accept)?;
    positive(path, "params.refine.max_step", p.refine.max_step)?;
    positive(path, "params.refine.soft_factor", p.refine.soft_factor)?;
    positive(path, "params.negative_tol", p.negative_tol)?;
    positive(path, "params.reference_negative_tol", p.reference_negative_tol)?;
    positive(path, "params.identity.tol", p.identity.tol)?;
    if p.identity.rule == IdentityRule::Reference && p.identity.floppy != Floppy::AllDisks {
        return Err(field(
                path,
                "params.identity.floppy",
                "applies to the max_displacement rule only (the reference rule takes every configuration without non-rattlers as new)",
            ));
    }
    let d = &p.descent;
    positive(path, "params.descent.push", d.push)?;
    positive(path, "params.descent.dt", d.dt)?;
    positive(path, "params.descent.step_tol", d.step_tol)?;
    positive(path, "params.descent.handoff_force", d.handoff_force)?;
    positive(path, "params.descent.polish_accept", d.polish_accept)?;
    positive(path, "params.descent.polish_max_move", d.polish_max_move)?;
    if let Some(t) = d.flow_tol {
        positive(path, "params.descent.flow_tol", t)?;
    }
    if let Some(s) = d.stiff {
        positive(path, "params.descent.stiff.tol", s.tol)?;
        if d.flow_tol.is_none() {
            return Err(field(
                path,
                "params.descent.stiff",
                "switches from the Dormand-Prince flow, so it needs params.descent.flow_tol",
            ));
        }
    }
    if d.max_iter == 0 {
        return Err(field(path, "params.descent.max_iter", "must be at least 1"));
    }
    if p.climb.dt > 1.0 || d.dt > 1.0 {
        return Err(field(
            path,
            "params",
            "dt above 1 is unstable for kappa = 1 walls",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The climbing cap of a minimal fast-mode job with `extra` fields.
    fn cap(extra: &str) -> Result<u64, JobError> {
        let text = format!(
            r#"{{"name": "t", "seed": 1, "start": {{"random_seed": 1}}, "explored_minima": 1,
                "strings_per_minimum": 1, "method": "fast"{extra}}}"#
        );
        Job::parse(&text, "t.json").map(|job| job.params.climb.max_iter)
    }

    #[test]
    fn a_jobs_climbing_cap_follows_its_system_unless_the_job_sets_it() {
        let radii = format!("[{}]", vec!["0.02"; 64].join(", "));
        assert_eq!(cap("").unwrap(), 5_000);
        assert_eq!(cap(r#", "system": {"disks": 19}"#).unwrap(), 5_000);
        assert_eq!(cap(r#", "system": {"disks": 64}"#).unwrap(), 10_000);
        assert_eq!(
            cap(&format!(r#", "system": {{"radii": {radii}}}"#)).unwrap(),
            10_000
        );
        assert_eq!(cap(r#", "system": {"disks": 256}"#).unwrap(), 19_000);
        assert_eq!(cap(r#", "system": {"disks": 4096}"#).unwrap(), 20_000);
        let set = r#", "system": {"disks": 64}, "params": {"climb": {"max_iter": 777}}"#;
        assert_eq!(cap(set).unwrap(), 777);
        let both = format!(r#", "system": {{"disks": 64, "radii": {radii}}}"#);
        assert!(cap(&both).is_err());
    }

    #[test]
    fn hand_off_near_side_is_a_job_parameter_on_below_96_disks_and_off_in_old_stores() {
        let fast = SearchParams::fast().hand_off.expect("fast mode hands off");
        let text = format!(
            r#"{{"name": "t", "seed": 1, "start": {{"random_seed": 1}}, "explored_minima": 1,
                "strings_per_minimum": 1, "method": "fast", "params": {{"hand_off": {{"near_side": {}}}}}}}"#,
            !fast.near_side
        );
        let h = Job::parse(&text, "t.json").unwrap().params.hand_off.unwrap();
        assert_eq!(h.near_side, !fast.near_side);
        assert_eq!(
            crate::explore::HandOff {
                near_side: fast.near_side,
                ..h
            },
            fast,
            "the other fields keep fast mode's values"
        );
        // A hand-off as stores made before the field hold it.
        let mut old = serde_json::to_value(fast).unwrap();
        old.as_object_mut().unwrap().remove("near_side");
        let h: crate::explore::HandOff = serde_json::from_value(old).unwrap();
        assert!(!h.near_side);
        // On by default below 96 disks, off from there on unless the job sets it.
        let near_side = |extra: &str| {
            let text = format!(
                r#"{{"name": "t", "seed": 1, "start": {{"random_seed": 1}}, "explored_minima": 1,
                    "strings_per_minimum": 1, "method": "fast"{extra}}}"#
            );
            Job::parse(&text, "t.json")
                .unwrap()
                .params
                .hand_off
                .unwrap()
                .near_side
        };
        assert!(near_side(""));
        assert!(near_side(r#", "system": {"disks": 95}"#));
        assert!(!near_side(r#", "system": {"disks": 96}"#));
        assert!(near_side(
            r#", "system": {"disks": 256}, "params": {"hand_off": {"near_side": true}}"#
        ));
    }

    #[test]
    fn strict_json_reads_what_serde_json_reads_and_refuses_repeated_keys() {
        let text = r#"{"a": [1, -2, 3.5, 1e300, "x", null, true, {"b": {}}], "c": 18446744073709551615}"#;
        let plain: Value = serde_json::from_str(text).unwrap();
        assert_eq!(strict_json(text).unwrap(), plain);
        for bad in [
            r#"{"a": 1, "a": 2}"#,
            r#"{"a": {"b": 1, "c": 2, "b": 1}}"#,
            r#"[{"d": 1, "d": 1}]"#,
        ] {
            let e = strict_json(bad).expect_err(bad).to_string();
            assert!(e.contains("appears twice") && e.contains("line 1"), "{bad}: {e}");
        }
        assert!(strict_json(r#"{"a": 1} x"#).is_err(), "trailing characters");
        assert!(strict_json("").is_err());
    }

    #[test]
    fn the_floppy_choice_is_read_and_refused_with_the_reference_rule() {
        let identity = |json: &str| {
            let text = format!(
                r#"{{"name": "t", "seed": 1, "start": {{"random_seed": 1}}, "explored_minima": 1,
                    "strings_per_minimum": 1, "method": "fast", "params": {{"identity": {json}}}}}"#
            );
            Job::parse(&text, "t.json").map(|job| job.params.identity)
        };
        assert_eq!(identity("{}").unwrap().floppy, Floppy::AllDisks);
        let contacts = identity(r#"{"floppy": "contacts"}"#).unwrap();
        assert_eq!(
            (contacts.rule, contacts.floppy),
            (IdentityRule::MaxDisplacement, Floppy::Contacts)
        );
        let e = identity(r#"{"rule": "reference", "floppy": "contacts"}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("params.identity.floppy") && e.contains("max_displacement"),
            "{e}"
        );
        let e = identity(r#"{"floppy": "free"}"#).unwrap_err().to_string();
        assert!(
            e.contains("params.identity.floppy") && e.contains("contacts"),
            "{e}"
        );
        assert!(identity(r#"{"rule": "reference"}"#).is_ok());
    }

    #[test]
    fn paper_mode_keeps_its_cap_at_any_size() {
        let text = r#"{"name": "t", "seed": 1, "start": {"random_seed": 1}, "explored_minima": 1,
            "strings_per_minimum": 1, "method": "paper", "system": {"disks": 64}}"#;
        let job = Job::parse(text, "t.json").expect("a valid job");
        assert_eq!(job.params.climb.max_iter, 500_000);
    }
}
