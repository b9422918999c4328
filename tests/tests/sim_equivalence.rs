//! What `icc sim` simulates is what the generated code does on a rig: a scenario is simulated by
//! `icc sim`'s runner, and the measurements and references it recorded are then fed, sample by
//! sample, to the firmware entry point `step(&mut ctrl, t, y, w)` of the checked-in crate
//! `generated/rotpen` (what a user links into their firmware). The commands must be identical,
//! bit for bit, for a CC, an SMH and an ITC controller: the simulated controller is given
//! nothing else (no true state, no true parameters) and computes nothing differently.
//!
//! The runner is built where `icc sim` builds it (`icc::simulate::scratch_dir`).

use std::path::Path;

use icc::simulate::Column;
use icc_gen_rotpen as g;

/// The §5.3 scenario, shortened: a reference square wave, a mass change, actuator and output
/// noise; the CSV trace keeps every number exactly (Rust's shortest round-trip formatting).
const SCENARIO: &str = "
scenario equivalence for cc_ekf, smh_ekf, itc_ekf {
    duration 4 s
    reference theta = square(0 deg, 11.5 deg, period = 2 s)
    at 1.5 s set m_p *= 2.5
    noise actuator 0.01, output 0.001, seed 3
}
";

fn column(trace: &icc::simulate::Trace, column: Column) -> Vec<f64> {
    trace
        .get(column)
        .unwrap_or_else(|e| panic!("{e}: {:?}", trace.schema.header()))
}

/// Replays `trace` through `step` and returns the number of samples compared.
fn replay<C>(
    trace: &icc::simulate::Trace,
    mut ctrl: C,
    step: impl Fn(&mut C, f64, &[f64; 2], &[f64; 2]) -> [f64; 1],
) -> usize {
    // rotpen's outputs are (theta, alpha) and its input tau (checked in the test).
    let t = column(trace, Column::Time);
    let (y0, y1) = (
        column(trace, Column::Measured(0)),
        column(trace, Column::Measured(1)),
    );
    let (r0, r1) = (
        column(trace, Column::Reference(0)),
        column(trace, Column::Reference(1)),
    );
    let u = column(trace, Column::Input(0));
    for k in 0..t.len() {
        let out = step(&mut ctrl, t[k], &[y0[k], y1[k]], &[r0[k], r1[k]]);
        assert_eq!(
            out[0].to_bits(),
            u[k].to_bits(),
            "sample {k} (t = {} s): step gives {}, icc sim commanded {}",
            t[k],
            out[0],
            u[k]
        );
    }
    t.len()
}

#[test]
fn icc_sim_commands_equal_the_generated_step_on_the_same_measurements() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let source = root.join("models/rotpen.icm");
    let text = std::fs::read_to_string(&source).expect("models/rotpen.icm") + SCENARIO;
    let (map, result) = icc::load_str(&source, &text);
    let model = result.unwrap_or_else(|e| match e {
        icc::CheckError::Invalid(d) => panic!("{}", icc::diag::render(&map, &d, false)),
        icc::CheckError::Io(e) | icc::CheckError::Bug(e) => panic!("{e}"),
    });
    let sc = model
        .scenarios
        .iter()
        .find(|s| s.name == "equivalence")
        .expect("the scenario");
    let out = std::env::temp_dir().join(format!("icc-equivalence-{}", std::process::id()));
    let outcome = icc::simulate::run(&model, sc, &source, &out, true).expect("icc sim runs");
    let trace = |name: &str| {
        let path = outcome
            .traces
            .iter()
            .find(|p| p.to_string_lossy().contains(&format!("trace.{name}.")))
            .unwrap_or_else(|| panic!("no trace for {name}: {:?}", outcome.traces));
        let ci = model.controller_id(name).expect("the controller");
        icc::simulate::read_trace(&model, sc, ci, path, true).expect("the trace reads")
    };
    let plant = model.scenario_plant(sc);
    assert_eq!(
        (plant.outputs.as_slice(), plant.inputs.as_slice()),
        (
            &["theta".to_string(), "alpha".to_string()][..],
            &["tau".to_string()][..]
        )
    );
    let n = replay(
        &trace("cc_ekf"),
        g::cc_ekf::new().expect("design"),
        g::cc_ekf::step,
    );
    assert_eq!(n, 4000);
    let smh = trace("smh_ekf");
    replay(&smh, g::smh_ekf::new().expect("design"), |c, t, y, w| {
        g::smh_ekf::step(c, t, y, w)
    });
    let itc = trace("itc_ekf");
    replay(&itc, g::itc_ekf::new().expect("design"), |c, t, y, w| {
        g::itc_ekf::step(c, t, y, w)
    });
    // The intermittent controllers did run intermittently (so the holds were exercised).
    for (name, tr) in [("smh_ekf", &smh), ("itc_ekf", &itc)] {
        let events = column(tr, Column::Event)
            .iter()
            .filter(|&&e| e > 0.5)
            .count();
        assert!(events > 10 && events < 1000, "{name}: {events} events");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// FNV-1a of a trace's text with its `compute_ns` column (a wall-clock time) removed, and its
/// `estimator_status` and true-state `x.<state>` columns (added after the digests were pinned,
/// so that they still pin every other column bit for bit).
fn digest(path: &Path) -> u64 {
    let text = std::fs::read_to_string(path).expect("trace");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let skip: Vec<usize> = (0..header.len())
        .filter(|&i| {
            header[i] == "compute_ns"
                || header[i] == "estimator_status"
                || header[i].starts_with("x.")
        })
        .collect();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |s: &str| {
        for b in s.bytes().chain([b'\n']) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for line in std::iter::once(header.join(",")).chain(lines.map(String::from)) {
        let kept: Vec<&str> = line
            .split(',')
            .enumerate()
            .filter(|(i, _)| !skip.contains(i))
            .map(|(_, v)| v)
            .collect();
        eat(&kept.join(","));
    }
    h
}

/// The traces of the scenario above are pinned, bit for bit (compute times aside), by
/// `tests/golden/equivalence-traces.txt`: a change of the pipeline that is meant to change no
/// number (the restructuring of issue #14) must leave them as they are. A change that is meant
/// to change the numbers regenerates the file with `ICC_UPDATE_GOLDEN=1` and says why in its
/// commit.
#[test]
fn the_simulated_traces_are_pinned() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let source = root.join("models/rotpen.icm");
    let text = std::fs::read_to_string(&source).expect("model") + SCENARIO;
    let model = icc::load_str(&source, &text).1.expect("valid model");
    let sc = model.scenario("equivalence").expect("the scenario");
    let out = std::env::temp_dir().join(format!("icc-pinned-{}", std::process::id()));
    let outcome = icc::simulate::run(&model, sc, &source, &out, true).expect("icc sim runs");
    let got: String = outcome
        .traces
        .iter()
        .map(|p| {
            let name = p.file_name().unwrap_or_default().to_string_lossy();
            format!("{name} {:016x}\n", digest(p))
        })
        .collect();
    let _ = std::fs::remove_dir_all(&out);
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("golden/equivalence-traces.txt");
    if std::env::var_os("ICC_UPDATE_GOLDEN").is_some() {
        std::fs::create_dir_all(golden.parent().unwrap()).expect("golden dir");
        std::fs::write(&golden, &got).expect("golden");
    }
    let want = std::fs::read_to_string(&golden).expect("tests/golden/equivalence-traces.txt");
    assert_eq!(
        got, want,
        "the traces changed; if that is intended, rerun with ICC_UPDATE_GOLDEN=1"
    );
}
