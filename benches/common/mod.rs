//! What the benchmarks and the examples share: their minima, the accurate descent that descents
//! are judged against, and fast mode's parameters with a JSON overlay from the environment.

use hydra_batch::explore::{
    characterise, find_minimum, random_configuration, Method, MinimizeParams, MinimumState, SearchParams,
};
use hydra_batch::model::{HertzDisks, Landscape};
use hydra_batch::numerics::flow::gradient_flow;
use hydra_batch::numerics::identity::Identity;
use hydra_batch::numerics::jamming::Label;
use hydra_batch::numerics::minimize::{newton, NewtonTarget};

/// The benchmark's minima: the reference minimum, then jammed minima from random starts
/// (seeds 1, 2, ... in order, so the same `count` always gives the same minima).
pub fn minima(disks: &HertzDisks, count: usize) -> Vec<MinimumState> {
    let text = std::fs::read_to_string("tests/data/start-minimum.json").expect("reference minimum");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let coords: Vec<f64> = serde_json::from_value(v["coords"].clone()).expect("coords");
    let mut out = vec![characterise(disks, &coords)];
    let mp = MinimizeParams::for_method(Method::Fast);
    let mut seed = 1;
    while out.len() < count {
        let m = find_minimum(disks, &random_configuration(disks, seed), &mp);
        let s = characterise(disks, &m.x);
        if m.converged && s.label() == Label::Jammed {
            out.push(s);
        }
        seed += 1;
    }
    out
}

/// The minimum the accurate gradient flow reaches from `saddle + sign push v`, polished, with the
/// smallest push of 1e-5, 1e-4, 1e-3, 1e-2 that goes downhill (Hertz contacts that barely touch
/// make the saddle's quadratic region tiny), so the flow follows the steepest-descent path out
/// of the saddle.
pub fn reference_descent(disks: &HertzDisks, saddle: &[f64], mode: &[f64], sign: f64) -> MinimumState {
    let e = disks.energy(saddle);
    let at = |push: f64| -> Vec<f64> {
        saddle
            .iter()
            .zip(mode)
            .map(|(x, v)| x + sign * push * v)
            .collect()
    };
    let x0 = [1e-5, 1e-4, 1e-3, 1e-2]
        .map(at)
        .into_iter()
        .find(|x| disks.energy(x) < e)
        .unwrap_or_else(|| at(1e-2));
    let flow = gradient_flow(disks, &x0, 1e-12, 1e-12, 1e-10, 50_000_000);
    let polished = newton(disks, &flow.x, NewtonTarget::Minimum, 1e-15, 60);
    let moved = Identity::max_displacement2(&polished.x, &flow.x).sqrt();
    characterise(disks, if moved < 1e-3 { &polished.x } else { &flow.x })
}

/// Fast mode's parameters with the JSON object in the environment variable `var` (if set) laid
/// over them section by section: `{"descent": {"polish": false}}` changes that field alone.
pub fn fast_params_with(var: &str) -> SearchParams {
    let mut p = serde_json::to_value(SearchParams::fast()).expect("params");
    if let Ok(over) = std::env::var(var) {
        let over: serde_json::Value =
            serde_json::from_str(&over).unwrap_or_else(|e| panic!("{var} is not JSON: {e}"));
        for (section, values) in over
            .as_object()
            .unwrap_or_else(|| panic!("{var} is not an object"))
        {
            match values.as_object() {
                Some(values) => {
                    for (k, v) in values {
                        p[section][k] = v.clone();
                    }
                }
                None => p[section] = values.clone(),
            }
        }
    }
    serde_json::from_value(p).unwrap_or_else(|e| panic!("{var} gives invalid parameters: {e}"))
}
