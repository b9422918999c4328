//! Fuzz the whole front end: any bytes must give a model or diagnostics, never a panic.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.icm");
    let (map, result) = icc::load_str(path, &String::from_utf8_lossy(data));
    if let Err(icc::CheckError::Invalid(diags)) = result {
        let _ = icc::diag::render(&map, &diags, false);
    }
});
