//! A deterministic in-suite fuzz of the whole pipeline (issue #15): random structurally valid
//! models, with hostile names and numbers, go through check, derivation, linearisation, design
//! and code generation. Each stage may refuse a model with a diagnostic or an error; none may
//! panic, and every generated crate must parse.

use icc_tests::{pipeline, random_model, Reached, SplitMix};

#[test]
fn random_models_never_break_the_pipeline() {
    let mut reached = std::collections::BTreeMap::new();
    for seed in 0..3000u64 {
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
