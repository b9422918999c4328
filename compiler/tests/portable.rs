//! Generated crates outside this workspace, as a user takes them: a crate generated elsewhere
//! and copied builds and passes its doc-tests where it lands; the C ABI links into a C program
//! that keeps the pendulum up, and one C library of two models into one program
//! (examples/c-host).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{code, icc};

fn root() -> PathBuf {
    std::fs::canonicalize(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).expect("root")
}

/// A fresh directory outside the workspace.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("icc-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read_dir").flatten() {
        let (src, dst) = (entry.path(), to.join(entry.file_name()));
        if src.is_dir() {
            copy_dir(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).expect("copy");
        }
    }
}

/// Cargo on `manifest`, sharing one target directory under the workspace's (so that repeated
/// runs build the dependencies once), with the workspace's lock file so the versions are the
/// ones this repository tests.
fn cargo(args: &[&str], manifest: &Path) -> std::process::Output {
    cargo_with(args, manifest, "target/icc-portable", &[])
}

/// [`cargo`] with its own target directory (under the workspace) and environment.
fn cargo_with(
    args: &[&str],
    manifest: &Path,
    target: &str,
    env: &[(&str, &str)],
) -> std::process::Output {
    let dir = manifest.parent().expect("crate dir");
    if !dir.join("Cargo.lock").exists() {
        std::fs::copy(root().join("Cargo.lock"), dir.join("Cargo.lock")).expect("lock");
    }
    let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.args(args)
        .arg("--manifest-path")
        .arg(manifest)
        .env("CARGO_TARGET_DIR", root().join(target))
        .current_dir(dir);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("cargo runs")
}

/// `icc build models/rotpen.icm -o <dir> --runtime-path <absolute runtime> [extra]`.
fn generate(dir: &Path, extra: &[&str]) {
    let runtime = root().join("runtime");
    let mut args = vec![
        "build",
        "models/rotpen.icm",
        "-o",
        dir.to_str().expect("utf-8 temp dir"),
        "--runtime-path",
        runtime.to_str().expect("utf-8 root"),
    ];
    args.extend(extra);
    let out = icc(&args);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_crate_generated_elsewhere_and_copied_builds_and_passes_its_doc_tests() {
    let base = scratch("relocate");
    let first = base.join("generated-here/rotpen");
    generate(&first, &[]);
    let toml = std::fs::read_to_string(first.join("Cargo.toml")).expect("Cargo.toml");
    let runtime = root().join("runtime");
    assert!(
        toml.contains(&format!(
            "ic-runtime = {{ version = \"{}\", path = \"{}\" }}",
            icc::codegen::runtime_requirement(),
            runtime.display()
        )),
        "the runtime path is written exactly as given:\n{toml}"
    );
    // Vendored into another project's tree, and the original removed.
    let moved = base.join("their-project/vendor/rotpen");
    copy_dir(&first, &moved);
    std::fs::remove_dir_all(base.join("generated-here")).expect("rm");
    let manifest = moved.join("Cargo.toml");
    let build = cargo(&["build", "-q"], &manifest);
    assert!(
        build.status.success(),
        "{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let doc = cargo(&["test", "-q", "--doc"], &manifest);
    let stdout = String::from_utf8_lossy(&doc.stdout);
    assert!(
        doc.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&doc.stderr)
    );
    // One doc-test per controller of the model.
    let controllers = std::fs::read_to_string(root().join("models/rotpen.icm"))
        .expect("model")
        .lines()
        .filter(|l| l.starts_with("controller "))
        .count();
    assert!(
        stdout.contains(&format!("{controllers} passed")),
        "{controllers} doc-tests expected:\n{stdout}"
    );
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn without_a_runtime_path_the_crate_asks_for_the_runtime_by_version() {
    let base = scratch("by-version");
    let out = icc(&[
        "build",
        "models/dcmotor.icm",
        "-o",
        base.join("dcmotor").to_str().expect("utf-8"),
    ]);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let toml = std::fs::read_to_string(base.join("dcmotor/Cargo.toml")).expect("Cargo.toml");
    let line = format!("ic-runtime = \"{}\"\n", icc::codegen::runtime_requirement());
    assert!(toml.contains(&line), "{toml}");
    assert!(!toml.contains("path"), "no path into icc's tree: {toml}");
    // The requirement is the runtime's own major.minor.
    let runtime_toml = std::fs::read_to_string(root().join("Cargo.toml")).expect("root toml");
    let version = runtime_toml
        .lines()
        .skip_while(|l| *l != "[workspace.package]")
        .find_map(|l| l.strip_prefix("version = \""))
        .and_then(|v| v.strip_suffix('"'))
        .expect("workspace version");
    assert!(
        version.starts_with(&format!("{}.", icc::codegen::runtime_requirement())),
        "{version}"
    );
    let _ = std::fs::remove_dir_all(&base);
}

/// Compiles `examples/c-host/<source>` against the headers in `include` and the static
/// library `lib` into `exe`, strictly (C99, every warning an error).
fn compile_c(include: &Path, source: &str, lib: &Path, exe: &Path) {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let compiled = Command::new(&cc)
        .args([
            "-std=c99",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
        ])
        .arg("-I")
        .arg(include)
        .arg(root().join("examples/c-host").join(source))
        .arg(lib)
        .arg("-lm")
        .arg("-o")
        .arg(exe)
        .output()
        .unwrap_or_else(|e| panic!("the C compiler `{cc}` runs: {e}"));
    assert!(
        compiled.status.success(),
        "{}",
        String::from_utf8_lossy(&compiled.stderr)
    );
}

#[test]
fn a_c_program_links_the_c_abi_and_keeps_the_pendulum_up() {
    let base = scratch("c-host");
    let krate = base.join("rotpen");
    generate(&krate, &["--c-abi"]);
    let header = krate.join("include/icc_gen_rotpen.h");
    assert!(header.is_file(), "the header is written");
    let build = cargo(
        &["build", "-q", "--release"],
        &krate.join("capi/Cargo.toml"),
    );
    assert!(
        build.status.success(),
        "{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let lib = root().join("target/icc-portable/release/libicc_gen_rotpen_capi.a");
    assert!(lib.is_file(), "{} is built", lib.display());
    let exe = base.join("c-host");
    compile_c(&krate.join("include"), "main.c", &lib, &exe);
    let run = Command::new(&exe).output().expect("the C host runs");
    let line = String::from_utf8_lossy(&run.stdout).into_owned();
    assert_eq!(
        run.status.code(),
        Some(0),
        "the pendulum fell or the API failed: {line}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let field = |name: &str| common::field(&line, name);
    assert_eq!(field("samples"), 10_000.0);
    // Two instances of the context-pointer API on the same measurements agree sample for sample.
    assert_eq!(field("contexts_agree"), 500.0, "{line}");
    assert!(
        field("events") >= 10.0 && field("redesigns") >= 1.0,
        "{line}"
    );
    // The C plant's pendulum mass is the §5.4 rig's 0.127 kg; the controller starts from a
    // design at 0.07 kg and estimates m_p as a factor of it.
    let truth = 0.127 / 0.07;
    assert!(
        (field("m_p_factor") - truth).abs() < 0.1 * truth,
        "m_p factor {} against {truth}",
        field("m_p_factor")
    );
    let _ = std::fs::remove_dir_all(&base);
}

/// Two models, one static library: `icc build --c-abi rotpen.icm tank.icm -o DIR` builds one
/// `libicc_capi.a` (two single-model libraries each carry `core` and `rust_eh_personality`, so
/// they do not link together), and a C program drives the tank through its static and its
/// context API to the closed-form operating point while the pendulum's controller, in the same
/// program, commands its u_eq at its operating point (examples/c-host/two_models.c).
#[test]
fn one_c_library_of_two_models_links_into_one_program() {
    let base = scratch("c-library");
    let dir = base.join("lib");
    let runtime = root().join("runtime");
    let out = icc(&[
        "build",
        "--c-abi",
        "models/rotpen.icm",
        "models/tank.icm",
        "-o",
        dir.to_str().expect("utf-8 temp dir"),
        "--runtime-path",
        runtime.to_str().expect("utf-8 root"),
    ]);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    for file in [
        "rotpen/Cargo.toml",
        "tank/src/model.rs",
        "include/icc_gen_rotpen.h",
        "include/icc_gen_tank.h",
        "README.md",
    ] {
        assert!(dir.join(file).is_file(), "{file} is written");
    }
    let build = cargo(&["build", "-q", "--release"], &dir.join("capi/Cargo.toml"));
    assert!(
        build.status.success(),
        "{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let lib = root().join("target/icc-portable/release/libicc_capi.a");
    let exe = base.join("two-models");
    compile_c(&dir.join("include"), "two_models.c", &lib, &exe);
    let run = Command::new(&exe).output().expect("the C program runs");
    let line = String::from_utf8_lossy(&run.stdout).into_owned();
    assert_eq!(run.status.code(), Some(0), "{line}");
    let field = |name: &str| common::field(&line, name);
    // The event-driven loop had events, the continuous one one per sample.
    assert_eq!(field("cc_events"), 6000.0, "{line}");
    assert!(field("smh_events") >= 1.0, "{line}");
    assert_eq!(field("pendulum_at_u_eq"), 1000.0, "{line}");
    let _ = std::fs::remove_dir_all(&base);
}

/// The no-panic probe's QP entry: `qp::factor` and `qp::solve` at sizes given at run time.
const QP_PROBE: &str = r#"
fn qp_run(
    (n, m): (usize, usize),
    (h, a, f, lo, hi): (&[f64], &[f64], &[f64], &[f64], &[f64]),
    x: &mut [f64],
    ws: &mut ic_runtime::qp::Working<20>,
    buf: &mut [f64],
    (r_inv, u): (&mut [f64], &mut [f64]),
) -> ic_runtime::Result<usize> {
    use ic_runtime::qp;
    use ic_runtime::view::{MatMut, MatRef, Work};
    qp::factor(
        MatRef::new(n, n, n, h)?,
        MatRef::new(m, n, n, a)?,
        &mut MatMut::new(n, n, n, r_inv)?,
        &mut MatMut::new(m, n, n, u)?,
        Work::new(buf),
    )?;
    let factors = qp::Factors {
        r_inv: MatRef::new(n, n, n, r_inv)?,
        u: MatRef::new(m, n, n, u)?,
    };
    let options = qp::Options { feasibility: 1e-9, max_iterations: 100 };
    let (f, lo, hi) = (f.get(..n).unwrap_or(&[]), lo.get(..m).unwrap_or(&[]), hi.get(..m).unwrap_or(&[]));
    let x = x.get_mut(..n).unwrap_or(&mut []);
    let (_, iterations) = qp::solve(factors, f, (lo, hi), x, ws, options, Work::new(buf))?;
    Ok(iterations)
}

#[no_mangle]
pub extern "C" fn qp_probe(
    size: &[usize; 2],
    problem: &[f64; 1320],
    x: &mut [f64; 20],
    ws: &mut ic_runtime::qp::Working<20>,
    buf: &mut [f64; 1000],
    factors: &mut [f64; 1200],
) -> usize {
    let (h, rest) = problem.split_at(400);
    let (a, rest) = rest.split_at(800);
    let (f, rest) = rest.split_at(20);
    let (lo, hi) = rest.split_at(50);
    let (r_inv, u) = factors.split_at_mut(400);
    qp_run((size[0], size[1]), (h, a, f, lo, hi), x, ws, buf, (r_inv, u)).unwrap_or(0)
}
"#;

/// Builds a `cdylib` probe (no_std, `panic = "abort"`, fat LTO) whose panic handler calls a
/// symbol that does not exist, linked with `--no-undefined`: it links only if no panic is
/// reachable from its exported functions. Returns the build's output.
fn probe(name: &str, deps: &[(String, PathBuf)], body: &str) -> std::process::Output {
    let dir = root().join("target/icc-no-panic").join(name);
    std::fs::create_dir_all(dir.join("src")).expect("probe dir");
    let mut toml = format!(
        "[package]\nname = \"{name}\"\nversion = \"0.0.0\"\nedition = \"2021\"\npublish = false\n\n[lib]\ncrate-type = [\"cdylib\"]\n\n[dependencies]\n"
    );
    for (package, path) in deps {
        toml.push_str(&format!(
            "{package} = {{ path = \"{}\" }}\n",
            path.display()
        ));
    }
    toml.push_str(&format!(
        "\n[patch.crates-io]\nic-runtime = {{ path = \"{}\" }}\n\n[profile.release]\npanic = \"abort\"\nlto = \"fat\"\ncodegen-units = 1\n\n[workspace]\n",
        root().join("runtime").display()
    ));
    std::fs::write(dir.join("Cargo.toml"), toml).expect("write");
    let lib = format!(
        "#![no_std]\n#![allow(improper_ctypes_definitions)]\n\n#[panic_handler]\nfn panic(_: &core::panic::PanicInfo) -> ! {{\n    extern \"C\" {{\n        fn a_panic_is_reachable() -> !;\n    }}\n    unsafe {{ a_panic_is_reachable() }}\n}}\n\n#[no_mangle]\npub extern \"C\" fn rust_eh_personality() {{}}\n\n{body}"
    );
    std::fs::write(dir.join("src/lib.rs"), lib).expect("write");
    cargo_with(
        &["build", "-q", "--release"],
        &dir.join("Cargo.toml"),
        "target/icc-no-panic/target",
        &[(
            "RUSTFLAGS",
            "-C link-arg=-Wl,--no-undefined -C link-arg=-lc",
        )],
    )
}

#[test]
fn no_controller_step_of_a_checked_in_crate_can_panic() {
    // The check can fail: a probe with a reachable index panic does not link.
    let control = probe(
        "panics",
        &[],
        "#[no_mangle]\npub extern \"C\" fn pick(i: usize) -> f64 {\n    [1.0f64, 2.0][i]\n}\n",
    );
    assert!(
        !control.status.success(),
        "a reachable panic was not detected"
    );
    assert!(
        String::from_utf8_lossy(&control.stderr).contains("a_panic_is_reachable"),
        "{}",
        String::from_utf8_lossy(&control.stderr)
    );
    // Every controller of every checked-in crate: `new` (the start-up design) and `step`
    // (estimator, law, redesign at events).
    let mut deps = Vec::new();
    let mut body = String::new();
    let mut count = 0;
    for entry in std::fs::read_dir(root().join("generated"))
        .expect("generated/")
        .flatten()
    {
        let dir = entry.path();
        let model = std::fs::read_to_string(dir.join("src/model.rs")).expect("model.rs");
        // A crate without controllers has no module files.
        let modules_text: String = std::fs::read_dir(dir.join("src/model"))
            .into_iter()
            .flatten()
            .flatten()
            .map(|f| std::fs::read_to_string(f.path()).expect("a module's file"))
            .collect();
        let toml = std::fs::read_to_string(dir.join("Cargo.toml")).expect("Cargo.toml");
        let package = toml
            .lines()
            .find_map(|l| l.strip_prefix("name = \""))
            .and_then(|n| n.strip_suffix('"'))
            .expect("package name")
            .to_string();
        let krate = package.replace('-', "_");
        // A single-precision crate (`scalar f32`) steps in f32.
        let real = if modules_text.contains("ic_runtime::f32::") {
            "f32"
        } else {
            "f64"
        };
        // The crate-level modules are the controllers (which define `Controller`) and the
        // constants and models they share (`estimation_N`, `linear_N`, `design_N`).
        let modules = model
            .lines()
            .filter_map(|l| l.strip_prefix("pub mod ")?.strip_suffix(';'))
            .filter(|m| {
                std::fs::read_to_string(dir.join(format!("src/model/{m}.rs")))
                    .is_ok_and(|text| text.contains("pub type Controller"))
            });
        for module in modules {
            count += 1;
            let m = format!("{krate}::{module}");
            body.push_str(&format!(
                "#[no_mangle]\npub extern \"C\" fn step_{count}(c: &mut {m}::Controller, t: {real}, y: &[{real}; {krate}::N_OUTPUTS], w: &[{real}; {krate}::N_OUTPUTS], u: &mut [{real}; {krate}::N_INPUTS]) {{\n    *u = {m}::step(c, t, y, w);\n}}\n\n#[no_mangle]\npub extern \"C\" fn new_{count}(out: &mut core::mem::MaybeUninit<{m}::Controller>) -> bool {{\n    match {m}::new() {{\n        Ok(c) => {{\n            out.write(c);\n            true\n        }}\n        Err(_) => false,\n    }}\n}}\n\n"
            ));
        }
        deps.push((package, dir));
    }
    assert!(count >= 30, "{count} controllers found");
    // The QP solver constrained controllers will call, at sizes known only at run time.
    body.push_str(QP_PROBE);
    deps.push(("ic-runtime".into(), root().join("runtime")));
    let build = probe("controllers", &deps, &body);
    assert!(
        build.status.success(),
        "a panic is reachable from a controller's new or step:\n{}",
        String::from_utf8_lossy(&build.stderr)
    );
}

/// `icc build --example firmware` writes a cortex-m-rt program around the crate that builds
/// for a Cortex-M4F as written (vector table, linker script, SysTick at the sample period),
/// so that a user starts from a firmware that links (#40). Needs the thumbv7em target (the CI
/// installs it; without it the test says so and passes).
#[test]
fn the_firmware_example_builds_for_a_cortex_m() {
    let sysroot = Command::new("rustc")
        .args(["--print", "sysroot"])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    if !Path::new(&sysroot)
        .join("lib/rustlib/thumbv7em-none-eabihf")
        .is_dir()
    {
        eprintln!(
            "the thumbv7em-none-eabihf target is not installed: the firmware example is not built"
        );
        return;
    }
    let base = scratch("firmware-example");
    // An f64 crate, and an f32 one as a Cortex-M4F's single-precision FPU wants.
    for (model, package) in [
        ("models/rotpen.icm", "icc-gen-rotpen"),
        ("models/rotpen_f32.icm", "icc-gen-rotpen-f32"),
    ] {
        let krate = base.join(package);
        let runtime = root().join("runtime");
        let out = icc(&[
            "build",
            model,
            "-o",
            krate.to_str().expect("utf-8 temp dir"),
            "--runtime-path",
            runtime.to_str().expect("utf-8 root"),
            "--example",
            "firmware",
        ]);
        assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
        let fw = krate.join("firmware");
        assert!(fw.join("src/main.rs").is_file() && fw.join("memory.x").is_file());
        // The versions examples/qemu builds with (cortex-m, cortex-m-rt), as the CI has them.
        std::fs::copy(
            root().join("examples/qemu/Cargo.lock"),
            fw.join("Cargo.lock"),
        )
        .expect("lock");
        let target_dir = root().join("target/icc-firmware-example");
        let out = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
            .args(["build", "-q", "--release"])
            .current_dir(&fw)
            .env("CARGO_TARGET_DIR", &target_dir)
            .env_remove("RUSTFLAGS")
            .output()
            .expect("cargo runs");
        assert!(
            out.status.success(),
            "{model}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let elf = target_dir.join(format!("thumbv7em-none-eabihf/release/{package}-firmware"));
        assert!(elf.is_file(), "{} is built", elf.display());
        // An ARM ELF (e_machine 40), linked by cortex-m-rt's script.
        let bytes = std::fs::read(&elf).expect("elf");
        assert_eq!(&bytes[..4], b"\x7fELF");
        assert_eq!(u16::from_le_bytes([bytes[18], bytes[19]]), 40);
    }
    let _ = std::fs::remove_dir_all(&base);
}
