//! Test data read by the unit tests (through `#[path]` from `src/lib.rs`) and the integration
//! tests alike.

/// The reference's start minimum (`tests/data/start-minimum.json`), 19 disks.
pub fn start_minimum() -> Vec<f64> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/start-minimum.json"
    ))
    .expect("tests/data/start-minimum.json");
    let json: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    json["coords"]
        .as_array()
        .expect("coords")
        .iter()
        .map(|c| c.as_f64().expect("number"))
        .collect()
}
