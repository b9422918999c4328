//! Puts memory.x where the linker finds it (cortex-m-rt's link.x includes it). With the
//! `casadi` feature it also cross-compiles the CasADi peer (`target/peers/rotpen_casadi.c`, from
//! `bench/peers/setup`) with Debian's `arm-none-eabi-gcc -O3` for the core the firmware is built
//! for (Cortex-M7 with its double-precision FPU when `-C target-cpu=cortex-m7`, else Cortex-M4F)
//! and links it with newlib's libm.
use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("OUT_DIR"));
    std::fs::copy("memory.x", out.join("memory.x")).expect("memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    if std::env::var_os("CARGO_FEATURE_CASADI").is_some()
        && std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("none")
    {
        casadi(&out);
    }
}

fn casadi(out: &Path) {
    let source = Path::new("../../target/peers/rotpen_casadi.c");
    println!("cargo:rerun-if-changed={}", source.display());
    let flags = std::env::var("CARGO_ENCODED_RUSTFLAGS").unwrap_or_default();
    let cpu: &[&str] = if flags.contains("cortex-m7") {
        &["-mcpu=cortex-m7", "-mfpu=fpv5-d16"]
    } else {
        &["-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16"]
    };
    let gcc = |args: &[&str]| {
        Command::new("arm-none-eabi-gcc")
            .args(cpu)
            .args(["-mthumb", "-mfloat-abi=hard"])
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("the casadi feature needs arm-none-eabi-gcc: {e}"))
    };
    let object = out.join("rotpen_casadi.o");
    let built = gcc(&[
        "-O3",
        "-ffunction-sections",
        "-fdata-sections",
        "-c",
        &source.to_string_lossy(),
        "-o",
        &object.to_string_lossy(),
    ]);
    assert!(
        built.status.success(),
        "compiling {} (run bench/peers/setup first): {}",
        source.display(),
        String::from_utf8_lossy(&built.stderr)
    );
    let archive = out.join("librotpen_casadi.a");
    let _ = std::fs::remove_file(&archive);
    let ar = Command::new("arm-none-eabi-ar")
        .arg("rcs")
        .arg(&archive)
        .arg(&object)
        .status()
        .expect("arm-none-eabi-ar");
    assert!(ar.success());
    println!("cargo:rustc-link-lib=static=rotpen_casadi");
    // newlib's libm (sin, cos) and libc (errno) for this core's multilib.
    for lib in ["libm.a", "libc.a"] {
        let path = gcc(&[&format!("-print-file-name={lib}")]);
        let path = PathBuf::from(String::from_utf8_lossy(&path.stdout).trim());
        if let Some(dir) = path.parent() {
            println!("cargo:rustc-link-search=native={}", dir.display());
        }
    }
    println!("cargo:rustc-link-lib=static=m");
    println!("cargo:rustc-link-lib=static=c");
}
