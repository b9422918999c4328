//! End-to-end and reproduction tests for icc live in `tests/`. This library holds what the tests
//! and the fuzz targets share: a generator of structurally valid, numerically hostile models.

/// Where the generator's choices come from: a seeded generator in the suite, the fuzzer's bytes
/// under `cargo fuzz`.
pub trait Choices {
    /// A number below `n` (0 when `n` is 0).
    fn below(&mut self, n: usize) -> usize;
}

/// SplitMix64: a small, well-mixed deterministic generator.
pub struct SplitMix(pub u64);

impl Choices for SplitMix {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        if n == 0 {
            0
        } else {
            (z % n as u64) as usize
        }
    }
}

/// The fuzzer's bytes, one per choice (zeros once they run out).
pub struct Bytes<'a>(pub &'a [u8]);

impl Choices for Bytes<'_> {
    fn below(&mut self, n: usize) -> usize {
        let Some((&b, rest)) = self.0.split_first() else {
            return 0;
        };
        self.0 = rest;
        if n == 0 {
            0
        } else {
            usize::from(b) % n
        }
    }
}

fn pick<'a, C: Choices>(c: &mut C, list: &[&'a str]) -> &'a str {
    list[c.below(list.len())]
}

/// Names, including Rust keywords and names the generated crate defines itself.
const NAMES: &[&str] = &[
    "m",
    "l",
    "k",
    "type",
    "fn",
    "Params",
    "Model",
    "model",
    "f64",
    "core",
    "self",
    "r#x",
    "x1",
    "NOMINAL",
    "N_STATES",
    "STATE_NAMES",
    "estimation_0",
    "design_0",
    "state",
    "output",
    "a",
    "A",
    "match",
    "gen",
    "_q",
];

/// Parameter values, from harmless to hostile.
const VALUES: &[&str] = &[
    "1", "0.5 kg", "0", "1e-9", "9.81", "2 m", "5 deg", "1e300", "-1", "0.3302 m", "100", "1e-300",
];

/// A random scalar expression over the parameters and coordinate `q`.
fn expr<C: Choices>(c: &mut C, params: &[String], q: &str, depth: usize) -> String {
    if depth == 0 || c.below(3) == 0 {
        return match c.below(4) {
            0 => pick(c, &["1", "2", "0.5", "1e3", "pi"]).to_string(),
            1 if !params.is_empty() => params[c.below(params.len())].clone(),
            _ => q.to_string(),
        };
    }
    let a = expr(c, params, q, depth - 1);
    match c.below(8) {
        0 => format!("({a} + {})", expr(c, params, q, depth - 1)),
        1 => format!("({a} * {})", expr(c, params, q, depth - 1)),
        2 => format!("({a} / {})", expr(c, params, q, depth - 1)),
        3 => format!("({a})^{}", pick(c, &["2", "3", "0.5", "-1", "-2"])),
        4 => format!(
            "{}({a})",
            pick(c, &["sin", "cos", "exp", "log", "sqrt", "abs", "tan"])
        ),
        5 => format!("-{a}"),
        _ => format!("({a} - {})", expr(c, params, q, depth - 1)),
    }
}

/// A small model that parses: one plant (Lagrangian or state-space), up to two controllers and
/// a scenario, with names and numbers drawn to provoke the checker, the derivation, the design
/// and the code generator.
pub fn random_model<C: Choices>(c: &mut C) -> String {
    let mut text = String::new();
    let n_params = 1 + c.below(3);
    let mut params: Vec<String> = Vec::new();
    for _ in 0..n_params {
        let name = pick(c, NAMES).to_string();
        if !params.contains(&name) && name != "q" {
            params.push(name);
        }
    }
    text.push_str("plant p {\n");
    // The first parameter may be estimated (then its name reaches the estimator's code).
    let estimated = !params.is_empty() && c.below(2) == 0;
    for (k, p) in params.iter().enumerate() {
        let mark = if k == 0 && estimated {
            " estimate in (0, 10)"
        } else {
            ""
        };
        text.push_str(&format!("    param {p} = {}{mark}\n", pick(c, VALUES)));
    }
    if c.below(4) == 0 && !params.is_empty() {
        let set = pick(c, &["fast", "nominal", "heavy", "Heavy", "self"]);
        text.push_str(&format!(
            "    params {set} {{ {} = {} }}\n",
            params[0],
            pick(c, VALUES)
        ));
    }
    let (states, outputs) = if c.below(3) == 0 {
        state_space(c, &mut text)
    } else {
        lagrangian(c, &params, &mut text)
    };
    if !text.ends_with("}\n") {
        text.push_str("}\n");
    }
    let mut controllers = Vec::new();
    for k in 0..c.below(3) {
        let name = if c.below(4) == 0 {
            pick(c, NAMES).to_string()
        } else {
            format!("c{k}")
        };
        if controllers.contains(&name) {
            continue;
        }
        let body = controller_body(c, states, &outputs, estimated.then(|| &params[0]));
        text.push_str(&format!("controller {name} for p {{\n{body}}}\n"));
        controllers.push(name);
    }
    if let Some(first) = controllers.first() {
        text.push_str(&format!(
            "scenario s for {first} {{ duration {}; initial {} = {} }}\n",
            pick(c, &["1 s", "10 s"]),
            outputs[0],
            pick(c, &["0.1", "0", "1"])
        ));
    }
    text
}

/// How far a model got through the pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reached {
    /// `check` refused it with diagnostics.
    Refused,
    /// It checked; generation refused it with a model error.
    Checked,
    /// A crate was generated (and parsed).
    Generated,
}

/// Runs a model through every stage (and generates each scenario's simulation runner). Every stage may refuse the model; none may panic or
/// produce code that does not parse.
pub fn pipeline(text: &str) -> Result<Reached, String> {
    let path = std::path::Path::new("gen.icm");
    let (map, result) = icc::load_str(path, text);
    let model = match result {
        Ok(m) => m,
        Err(icc::CheckError::Invalid(diags)) => {
            let rendered = icc::diag::render(&map, &diags, false);
            if rendered.is_empty() {
                return Err("diagnostics rendered as nothing".into());
            }
            return Ok(Reached::Refused);
        }
        Err(icc::CheckError::Io(e)) => return Err(format!("I/O error on text: {e}")),
        Err(icc::CheckError::Bug(e)) => return Err(format!("internal error: {e}")),
    };
    for plant in model.plant_ids() {
        match icc::report::linear_report(&model, plant, None) {
            Some(r) => drop(r.json()),
            None => return Err("a designed plant has no nominal linearisation".into()),
        }
    }
    for c in &model.controllers {
        let _ = icc::design::offline(&model, c);
    }
    for sc in &model.scenarios {
        if let Err(e @ icc::Failure::Bug(_)) =
            icc::simulate::runner_source(&model, sc, "icc-gen-p", "icc-gen-p")
        {
            return Err(e.to_string());
        }
    }
    match icc::codegen::generate(&model, path, &icc::codegen::Options::default()) {
        Ok(_) => Ok(Reached::Generated),
        Err(icc::codegen::GenError::Model(_) | icc::codegen::GenError::NoPlant) => {
            Ok(Reached::Checked)
        }
        Err(e @ icc::codegen::GenError::Bug(_)) => Err(e.to_string()),
    }
}

/// A random state-space plant's statements (the plant's block is open in `text`): its state
/// count and output names.
fn state_space<C: Choices>(c: &mut C, text: &mut String) -> (usize, Vec<String>) {
    let n = 1 + c.below(3);
    let states: Vec<String> = (0..n).map(|i| format!("x{i}")).collect();
    let num = |c: &mut C| pick(c, &["0", "1", "-1", "-1e6", "2", "1e300", "0.5"]).to_string();
    let mat = |c: &mut C, r: usize, k: usize| {
        let rows: Vec<String> = (0..r)
            .map(|_| (0..k).map(|_| num(c)).collect::<Vec<_>>().join(", "))
            .collect();
        format!("[{}]", rows.join("; "))
    };
    // Some states declare a unit (right or wrong for the matrices that follow).
    let declared: Vec<String> = states
        .iter()
        .map(|x| match c.below(8) {
            0 => format!("{x} : {}", pick(c, &["m", "rad", "m/s", "A", "mm"])),
            _ => x.clone(),
        })
        .collect();
    text.push_str(&format!(
        "    state {}\n    input u\n    output {}\n",
        declared.join(", "),
        states.join(", ")
    ));
    text.push_str(&format!(
        "    A = {}\n    B = {}\n    C = {}\n",
        mat(c, n, n),
        mat(c, n, 1),
        mat(c, n, n)
    ));
    (n, states)
}

/// A random one-coordinate Lagrangian plant's statements, closing its block: its state count
/// and output names.
fn lagrangian<C: Choices>(c: &mut C, params: &[String], text: &mut String) -> (usize, Vec<String>) {
    let q = "q";
    let mass = params.first().cloned().unwrap_or_else(|| "1".into());
    let kinetic = match c.below(3) {
        0 => format!("1/2*{mass}*q'^2"),
        1 => format!("1/2*({})*q'^2", expr(c, params, q, 2)),
        _ => format!("1/2*q'^2 + {mass}*q'^2*{}", expr(c, params, q, 1)),
    };
    text.push_str(match c.below(8) {
        0 => "    coord q : rad\n    input u\n",
        1 => "    coord q : m\n    input u\n",
        _ => "    coord q\n    input u\n",
    });
    text.push_str(&format!("    kinetic = {kinetic}\n"));
    if c.below(4) != 0 {
        text.push_str(&format!("    potential = {}\n", expr(c, params, q, 3)));
    }
    text.push_str("    force q = u\n    output q\n}\n");
    (2, vec!["q".to_string()])
}

/// A random controller block's statements, for a plant of `states` states whose first output
/// is `outputs[0]`; `estimated`, the parameter an EKF or UKF may estimate.
fn controller_body<C: Choices>(
    c: &mut C,
    states: usize,
    outputs: &[String],
    estimated: Option<&String>,
) -> String {
    let q = (0..states)
        .map(|_| pick(c, &["1", "10", "0"]))
        .collect::<Vec<_>>()
        .join(", ");
    let mut body = format!(
        "    sample {}\n    lqr Q = diag({q}), R = {}\n",
        pick(c, &["1 ms", "10 ms", "0.1 s"]),
        pick(c, &["1", "0.01", "1e-12"])
    );
    match c.below(3) {
        0 => body.push_str("    continuous\n"),
        1 => body.push_str(&format!(
            "    hold system_matched\n    trigger prediction_error threshold {} min_interval {}\n",
            pick(c, &["0.01", "0", "1"]),
            pick(c, &["10 ms", "100 ms", "1 s"])
        )),
        _ => body.push_str("    hold system_matched\n    trigger clock min_interval 50 ms\n"),
    }
    let lagrangian = outputs[0] == "q";
    match (c.below(3), estimated) {
        (0, _) => body.push_str(&format!(
            "    estimator kalman {{\n        Q = {} * I\n        R = {} * I\n    }}\n",
            pick(c, &["1e-3", "1", "0"]),
            pick(c, &["1e-4", "1"])
        )),
        (1, Some(param)) if lagrangian => body.push_str(&format!(
            "    redesign {}\n    estimator {} {{\n        estimate {} as {}\n        P0 = 0.1 * I\n        Q = 1e-6 * I\n        R = 1e-3 * I\n    }}\n",
            pick(c, &["at_events", "every_sample", "never"]),
            pick(c, &["ekf", "ukf"]),
            param,
            pick(c, &["value", "factor"])
        )),
        _ => {}
    }
    body
}
