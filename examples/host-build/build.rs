//! Generates the rotational pendulum's controller code into OUT_DIR.
fn main() {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/rotpen.icm");
    if let Err(diagnostics) = icc::Builder::new().compile(model) {
        panic!("models/rotpen.icm does not check:\n{diagnostics}");
    }
}
