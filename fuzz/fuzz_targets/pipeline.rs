//! Fuzz the whole pipeline on structurally valid models: the fuzzer's bytes choose a model from
//! the grammar (the generator of `icc-tests`), which goes through check, derivation,
//! linearisation, design and code generation; no stage may panic, and generated code must parse.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text = icc_tests::random_model(&mut icc_tests::Bytes(data));
    if let Err(e) = icc_tests::pipeline(&text) {
        panic!("{e}\n{text}");
    }
});
