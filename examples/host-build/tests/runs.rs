//! The build-time generated controller balances the pendulum.

#[test]
fn host_program_balances_the_pendulum() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_host-build"))
        .output()
        .expect("runs");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let alpha: f64 = text
        .split("alpha = ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .expect("prints alpha");
    assert!(alpha.abs() < 1.0, "{text}");
}
