//! What the benchmarks and the examples share: their minima, the accurate descent that descents
//! are judged against, parameters with a JSON overlay from the environment, and reading a
//! store's coordinates.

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

/// Whether two minima are the same state by model.md's identity rule.
pub fn same_minimum(disks: &HertzDisks, a: &MinimumState, b: &MinimumState) -> bool {
    Identity::default().same(
        disks,
        &a.coords,
        &a.jamming.rattlers,
        &b.coords,
        &b.jamming.rattlers,
    )
}

/// Ends a benchmark or example on bad input from its environment: the message, exit code 2.
pub fn fail(message: String) -> ! {
    eprintln!("error: {message}");
    std::process::exit(2)
}

/// The parameters of `method` for `disks` with the JSON object in the environment variable `var`
/// (if set) laid over them by the job file's rule ([`hydra_batch::job::method_params`]):
/// `{"descent": {"polish": false}}` changes that field alone. Checked as a job file's are
/// ([`hydra_batch::job::check_params`]); an error ends the program with its message.
pub fn params_with(method: Method, disks: &HertzDisks, var: &str) -> SearchParams {
    let over = std::env::var(var)
        .ok()
        .map(|text| serde_json::from_str(&text).unwrap_or_else(|e| fail(format!("{var} is not JSON: {e}"))));
    let p = hydra_batch::job::method_params(method, disks.n(), over.as_ref(), var)
        .unwrap_or_else(|e| fail(e.to_string()));
    hydra_batch::job::check_params(&p, disks, None, var).unwrap_or_else(|e| fail(e.to_string()));
    p
}

/// A store's coordinates column (JSON) as a rusqlite value.
pub fn coords(text: &str) -> rusqlite::Result<Vec<f64>> {
    serde_json::from_str(text)
        .map_err(|e| rusqlite::Error::FromSqlConversionFailure(0, rusqlite::types::Type::Text, e.into()))
}
