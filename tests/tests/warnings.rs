//! Models under `tests/warn/` are accepted, each with at least one warning (a stable mode no
//! input reaches, a sample period slow against the loop, a threshold below the noise, ...): the
//! rendered warnings are snapshotted, and `--deny-warnings` turns them into exit code 1 (compiler/tests/semantic.rs).

use std::path::Path;

#[test]
fn meaning_level_warnings_are_reported_and_can_be_denied() {
    let mut files: Vec<_> = std::fs::read_dir("warn")
        .expect("tests/warn exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "icm"))
        .collect();
    files.sort();
    assert!(files.len() >= 5, "the corpus has {} models", files.len());
    for path in files {
        let rel = Path::new("warn").join(path.file_name().expect("a file name"));
        let (map, result) = icc::load(&rel);
        let model = result.unwrap_or_else(|e| panic!("{} was refused: {e:?}", rel.display()));
        assert!(!model.warnings.is_empty(), "{}: no warning", rel.display());
        assert!(model.warnings.iter().all(|w| w.is_warning()));
        let text = icc::diag::render(&map, &model.warnings, false);
        assert!(
            text.contains("warning:") && text.contains("warn/"),
            "{text}"
        );
        let name = rel
            .file_stem()
            .and_then(|s| s.to_str())
            .expect("utf-8")
            .to_string();
        insta::with_settings!({ snapshot_path => "snapshots/warn", prepend_module_to_snapshot => false }, {
            insta::assert_snapshot!(name, text);
        });
    }
}

/// Every model under `models/` (the thesis models, the benchmark chains, the examples) checks
/// with no errors, and a model that draws a warning says so in a comment (`// ... warns ...`)
/// naming the controller it is about.
#[test]
fn every_shipped_model_checks_and_explains_its_warnings() {
    let mut files = Vec::new();
    let mut dirs = vec![Path::new("../models").to_path_buf()];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).expect("models/ exists").flatten() {
            let path = entry.path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|x| x == "icm") {
                files.push(path);
            }
        }
    }
    files.sort();
    assert!(files.len() >= 9, "{} models", files.len());
    for path in files {
        let (map, result) = icc::load(&path);
        let model = result.unwrap_or_else(|e| match e {
            icc::CheckError::Invalid(d) => {
                panic!(
                    "{}:\n{}",
                    path.display(),
                    icc::diag::render(&map, &d, false)
                )
            }
            icc::CheckError::Io(e) | icc::CheckError::Bug(e) => panic!("{e}"),
        });
        let text = std::fs::read_to_string(&path).expect("readable");
        let comments: Vec<&str> = text
            .lines()
            .filter_map(|l| l.split_once("//").map(|(_, c)| c))
            .collect();
        for w in &model.warnings {
            let rendered = icc::diag::render(&map, std::slice::from_ref(w), false);
            let about = model
                .controllers
                .iter()
                .map(|c| c.name.as_str())
                .find(|c| rendered.contains(&format!("`{c}`")));
            let words = |c: &str| -> Vec<String> {
                c.split(|ch: char| !(ch.is_alphanumeric() || ch == '_'))
                    .map(str::to_string)
                    .collect()
            };
            let explained = comments.iter().any(|c| {
                c.contains("warn") && about.is_none_or(|name| words(c).iter().any(|w| w == name))
            });
            assert!(
                explained,
                "{}: this warning is not explained in a comment:\n{rendered}",
                path.display()
            );
        }
    }
}

/// Whether a mode is reachable does not depend on units (#40): a unit mass on a spring of
/// stiffness k, pushed by its input, is controllable and observable for every k, so from k = 1
/// to 1e12 N/m the check neither refuses it nor warns that a mode is barely reachable or seen.
/// Two such springs, the input on one only, are refused at every k (the other's mode, the same
/// eigenvalue, is not reachable).
#[test]
fn reachability_is_judged_independently_of_the_units() {
    let one = |k: f64| {
        format!(
            "plant spring {{\n  param m = 1 kg\n  param k = {k:e} N/m\n  coord q\n  input u\n  \
             kinetic = m*q'^2/2\n  potential = k*q^2/2\n  force q = u\n  output q\n}}\n\
             controller cc for spring {{\n  sample 1 us\n  lqr Q = diag(1, 1), R = 1\n  continuous\n  \
             estimator kalman {{ Q = 1 * I; R = 1 }}\n}}\n"
        )
    };
    let two = |k: f64| {
        format!(
            "plant spring {{\n  param m = 1 kg\n  param k = {k:e} N/m\n  coord q, r\n  input u\n  \
             kinetic = m*q'^2/2 + m*r'^2/2\n  potential = k*q^2/2 + k*r^2/2\n  force q = u\n  output q, r, q_dot, r_dot\n}}\n\
             controller cc for spring {{\n  sample 1 us\n  lqr Q = diag(1, 1, 1, 1), R = 1\n  continuous\n}}\n"
        )
    };
    let path = Path::new("spring.icm");
    for e in 0..=12 {
        let k = 10f64.powi(e);
        let (map, result) = icc::load_str(path, &one(k));
        let m = result.unwrap_or_else(|err| panic!("k = {k:e} refused: {err:?}"));
        let text = icc::diag::render(&map, &m.warnings, false);
        assert!(
            !text.contains("reachable") && !text.contains("PBH"),
            "k = {k:e}:\n{text}"
        );
        let (map, refused) = icc::load_str(path, &two(k));
        let Err(icc::CheckError::Invalid(d)) = refused else {
            panic!("k = {k:e}: a spring no input moves was accepted");
        };
        let text = icc::diag::render(&map, &d, false);
        assert!(text.contains("not reachable"), "k = {k:e}:\n{text}");
    }
}

/// The threshold-below-noise warning compares in the output's units, through C (#40): a 1 mm
/// level threshold read by a 50 V/m sensor is 50 mV on the output, so 10 mV of noise is below it
/// and draws no warning; 100 mV of noise is above it and does.
#[test]
fn threshold_against_noise_is_compared_through_the_output_matrix() {
    let model = |sigma: f64| {
        format!(
            "plant tank {{\n  param area = 0.5 m^2\n  param k = 0.01 m^2/s\n  param gain = 50 V/m\n  \
             state h : m\n  input q\n  output level\n  A = [-k/area]\n  B = [1/area]\n  C = [gain]\n  \
             equilibrium h = 0.4 m\n}}\n\
             controller smh for tank {{\n  sample 10 ms\n  lqr Q = diag(10), R = 1\n  hold system_matched\n  \
             trigger prediction_error on (h) threshold 1 mm min_interval 200 ms\n  \
             estimator kalman {{ Q = 1e-8; R = 1e-4 }}\n}}\n\
             scenario level for smh {{\n  duration 60 s\n  noise output {sigma} V, seed 1\n}}\n"
        )
    };
    let warns = |sigma: f64| {
        let (map, result) = icc::load_str(Path::new("tank.icm"), &model(sigma));
        let m = result.unwrap_or_else(|e| panic!("σ = {sigma}: refused: {e:?}"));
        icc::diag::render(&map, &m.warnings, false).contains("below scenario")
    };
    assert!(!warns(0.01), "10 mV of noise against a 50 mV threshold");
    assert!(!warns(0.049));
    assert!(warns(0.1), "100 mV of noise against a 50 mV threshold");
}
