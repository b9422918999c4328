//! Helpers the end-to-end tests share: an RK4 step of a plant, and `icc sim` of a model's
//! scenario with its traces read back.

use std::path::Path;

use icc::simulate::Trace;

/// Integrates ẋ = f(x, u) over one sample with `sub` RK4 sub-steps.
#[allow(dead_code)] // not every test crate integrates a plant
pub fn advance<const N: usize, const M: usize>(
    f: impl Fn(&[f64; N], &[f64; M]) -> [f64; N],
    x: &mut [f64; N],
    u: &[f64; M],
    h: f64,
    sub: usize,
) {
    let dt = h / sub as f64;
    let add = |a: &[f64; N], b: &[f64; N], k: f64| -> [f64; N] {
        core::array::from_fn(|i| a[i] + k * b[i])
    };
    for _ in 0..sub {
        let k1 = f(x, u);
        let k2 = f(&add(x, &k1, dt / 2.0), u);
        let k3 = f(&add(x, &k2, dt / 2.0), u);
        let k4 = f(&add(x, &k3, dt), u);
        for i in 0..N {
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

/// `model`'s scenario `scenario` simulated by `icc sim`'s runner: the model and each
/// controller's trace, read against its schema (a temporary output directory, removed after).
#[allow(dead_code)] // not every test crate simulates
pub fn simulate(model: &str, scenario: &str) -> (icc::Designed, Vec<(String, Trace)>) {
    let source = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(model);
    let model = icc::load(&source).1.expect("valid model");
    let sc = model.scenario(scenario).expect("the scenario");
    let out = std::env::temp_dir().join(format!(
        "icc-tests-{}-{scenario}-{}",
        std::process::id(),
        source.file_stem().unwrap().to_string_lossy()
    ));
    let outcome = icc::simulate::run(&model, sc, &source, &out, true).expect("icc sim runs");
    let mut traces = Vec::new();
    for &ci in &sc.controllers {
        let name = model.controllers[ci].name.clone();
        let path = outcome
            .traces
            .iter()
            .find(|p| p.to_string_lossy().contains(&format!("trace.{name}.")))
            .unwrap_or_else(|| panic!("no trace for {name}"));
        let trace = icc::simulate::read_trace(&model, sc, ci, path, true).expect("reads");
        traces.push((name, trace));
    }
    let _ = std::fs::remove_dir_all(&out);
    (model, traces)
}
