//! A deterministic in-suite fuzz of the whole pipeline (issue #15): random structurally valid
//! models, with hostile names and numbers, go through check, derivation, linearisation, design
//! and code generation. Each stage may refuse a model with a diagnostic or an error; none may
//! panic, and every generated crate must parse.

use icc_tests::{pipeline, random_model, Reached, SplitMix};

#[test]
fn random_models_never_break_the_pipeline() {
    let mut reached = std::collections::BTreeMap::new();
    for seed in 0..4000u64 {
        let text = random_model(&mut SplitMix(seed));
        match std::panic::catch_unwind(|| pipeline(&text)) {
            Ok(Ok(r)) => *reached.entry(format!("{r:?}")).or_insert(0) += 1,
            Ok(Err(e)) => panic!("seed {seed}: {e}\n{text}"),
            Err(_) => panic!("seed {seed} panicked on\n{text}"),
        }
    }
    // The generator must exercise the later stages, not only the checker.
    let generated = reached
        .get(&format!("{:?}", Reached::Generated))
        .copied()
        .unwrap_or(0);
    println!("{reached:?}");
    assert!(generated >= 300, "{reached:?}");
}

/// Models cargo-fuzz found (fuzz/fuzz_targets/pipeline.rs), kept as regressions: each hung or
/// panicked before its fix.
#[test]
fn fuzz_findings_stay_fixed() {
    let findings = [
        // The zero 3×3 state-space plant: nalgebra's uncapped Schur iteration
        // (complex_eigenvalues) never ended on the zero matrix in `icc linearize`.
        "plant p {\n    param l = 0\n    state x0, x1, x2\n    input u\n    output x0, x1, x2\n    \
         A = [0, 0, 0; 0, 0, 0; 0, 0, 0]\n    B = [0; 0; 0]\n    C = [0, 0, 0; 0, 0, 0; 0, 0, 0]\n}\n",
    ];
    for text in findings {
        let start = std::time::Instant::now();
        assert!(pipeline(text).is_ok(), "{text}");
        // A hang guard, not a speed goal: the unfixed case never ends.
        assert!(start.elapsed().as_secs() < 30, "{text}");
    }
}
