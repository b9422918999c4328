//! Ops against each other and against the peers, interleaved in one run: `--pair A,B` and
//! `--peers` (CasADi's generated C, after checking that it computes icc's numbers).

use std::hint::black_box;

use ic_runtime::estimate::rk4_with_jacobian;
use nalgebra::SVector;

#[cfg(feature = "rust-peers")]
use crate::dense;
use crate::timing::measure_pair;
use crate::{aug, fail, op, peers, pendulum_inputs, rotpen, rotpen_filter, wanted, Options, TABLE};
#[cfg(feature = "rust-peers")]
use ic_runtime::care::care;

/// `--pair A,B`: the two ops interleaved, and A's per-call time over B's.
pub fn compare(o: &Options, a: &str, b: &str) {
    let (op_a, op_b) = (op(a), op(b));
    let (ta, tb, ratio) = measure_pair(o.quick, op_a, op_b);
    let out = serde_json::json!({
        "ops": {a: {"median_ns": ta.median_ns, "min_ns": ta.min_ns, "iters": ta.iters},
                b: {"median_ns": tb.median_ns, "min_ns": tb.min_ns, "iters": tb.iters}},
        "ratio": ratio,
    });
    if o.json {
        println!("{out}");
    } else {
        println!(
            "{a}: {:.1} ns, {b}: {:.1} ns, {a} / {b} = {ratio:.4e} (median over interleaved rounds)",
            ta.median_ns, tb.median_ns
        );
    }
}

/// The peers' timings of the ops that ran (`results`), and icc's time over CasADi's:
/// `({"casadi": …, "kfilter": …}, {op: icc / casadi})`.
pub fn run_peers(
    o: &Options,
    results: &serde_json::Map<String, serde_json::Value>,
) -> (serde_json::Value, serde_json::Value) {
    let (casadi, ratios) = run_casadi(o, results);
    let kfilter = if wanted(o, "rotpen.ekf_step") {
        run_kfilter(o)
    } else {
        serde_json::json!({})
    };
    let oxictl = run_oxictl(o);
    let pinocchio = crate::pinocchio::run(o);
    (
        serde_json::json!({"casadi": casadi, "kfilter": kfilter, "oxictl": oxictl, "pinocchio": pinocchio}),
        ratios,
    )
}

/// oxictl's CARE on `care4`'s problem (the upright pendulum, its LQR weights) with the 50,000
/// iterations oxictl's own test uses: whether it reaches icc's solution (its Riccati residual
/// and the largest difference of P, against icc's residual), and its time against `care4`.
#[cfg(feature = "rust-peers")]
fn run_oxictl(o: &Options) -> serde_json::Value {
    let mut entry = serde_json::json!({});
    if wanted(o, "care4") {
        entry["care4"] = oxictl_care(o);
    }
    if wanted(o, "rotpen.ekf_step") {
        let ekf = run_ekf_peer(o, "oxictl", crate::rust_peers::OxFilter::new);
        entry["rotpen.ekf_step"] = ekf["rotpen.ekf_step"].clone();
    }
    if wanted(o, "rotpen.ukf_step") {
        // icc's UKF corrects with the exact linear update for y = [θ, α] (the unscented
        // transform of a linear h is that update), oxictl's with re-drawn sigma points; with
        // α = 1e-4 the weights reach 1e8, so the two agree to rounding amplified that much.
        let ukf = crate::ukf_params();
        let model = aug::Model {
            params: rotpen::Params::NOMINAL,
        };
        let run = run_filter_peer(
            o,
            ("oxictl", "rotpen.ukf_step", 1e-6),
            crate::rust_peers::OxUkf::new,
            move |f, u, y| f.ukf_step(&model, u, y, 0.001, &ukf),
        );
        entry["rotpen.ukf_step"] = run["rotpen.ukf_step"].clone();
    }
    if wanted(o, "rotpen.controller_step_smh_fixed") {
        entry["self_triggered_lqr"] = self_triggered(o);
    }
    entry
}

/// The closed loops' start: upright, the pendulum 5° off.
#[cfg(feature = "rust-peers")]
fn start() -> [f64; 4] {
    let mut x0 = rotpen::X_EQ;
    x0[1] = 5f64.to_radians();
    x0
}

/// A sample of a closed loop: the true state, the measurement and the time.
#[cfg(feature = "rust-peers")]
type Sample = ([f64; 4], [f64; 2], f64);

/// One closed loop on the nonlinear pendulum (nominal parameters, 1 ms, the rig's RK4, no
/// noise) from α = 5° for 5 s: the controller's command at each sample from (t, true state,
/// measurement), and whether it updated. Its updates, the cost Σ (xᵀQx + R u²) h with the
/// LQR weights, the largest |α| after 1 s, and every sample's (state, measurement, time).
#[cfg(feature = "rust-peers")]
fn closed_loop(
    mut control: impl FnMut(f64, &[f64; 4], &[f64; 2]) -> (f64, bool),
) -> (serde_json::Value, Vec<Sample>) {
    use ic_runtime::backend::Backend as _;
    let no_change = |_: f64, _: &mut rotpen::Params| {};
    let p = rotpen::Params::NOMINAL;
    let mut rig =
        ic_runtime::sim::Rig::new(rotpen::f, rotpen::h, no_change, p, start(), 0.001, 5.0);
    let (q, r) = (rotpen::smh_fixed::LQR_Q, rotpen::smh_fixed::LQR_R[0][0]);
    let (mut updates, mut cost, mut worst) = (0u64, 0.0f64, 0.0f64);
    let mut samples = Vec::new();
    while let Some(t) = rig.tick() {
        let (x, y) = (rig.x, rig.read());
        let (u, updated) = control(t, &x, &y);
        samples.push((x, y, t));
        updates += u64::from(updated);
        let xqx: f64 = (0..4)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .map(|(i, j)| x[i] * q[i][j] * x[j])
            .sum();
        cost += (xqx + r * u * u) * 0.001;
        if t >= 1.0 {
            worst = worst.max(x[1].abs());
        }
        rig.write(&[u]);
    }
    let summary = serde_json::json!({"updates": updates, "cost": cost,
        "max_abs_alpha_deg_after_1s": worst.to_degrees(), "stayed_up": worst < 0.35});
    (summary, samples)
}

/// icc's `smh_fixed` (y = [θ, α] through its EKF, the system-matched hold, the prediction-error
/// trigger at 0.5°, the 3 ms delay) against oxictl's self-triggered LQR (the same K, the true
/// state, σ = 0.1, 0.5, 0.9) in the same closed loop ([`closed_loop`]): updates, cost, and the
/// controllers' time per sample on the samples of their own loops, interleaved.
#[cfg(feature = "rust-peers")]
fn self_triggered(o: &Options) -> serde_json::Value {
    use rotpen::smh_fixed;
    // icc's own design model and LQR gain (designed by icc at the nominal parameters).
    let (a, b, k) = (smh_fixed::A0, smh_fixed::B0, smh_fixed::DESIGN_K[0]);
    let design = || smh_fixed::new().unwrap_or_else(|e| fail(&format!("smh_fixed: {e:?}")));
    let mut ctrl = design();
    let (icc, icc_samples) = closed_loop(|t, _, y| {
        let report = ctrl.step(t, &SVector::from(*y), &SVector::zeros());
        (report.output.u[0], report.output.event)
    });
    let mut out = serde_json::json!({"icc_smh_fixed": icc});
    for sigma in [0.1, 0.5, 0.9] {
        let make = || {
            crate::rust_peers::OxSelfTriggered::new(&a, &b, k, sigma, start())
                .unwrap_or_else(|| fail("oxictl refused the self-triggered LQR"))
        };
        let mut peer = make();
        let a_cl_norm = peer.a_cl_norm;
        let (mut theirs, samples) = closed_loop(|t, x, _| peer.update(x, t));
        theirs["a_cl_norm"] = serde_json::json!(a_cl_norm);
        // Its interval before the clamp to [1 ms, 1 s].
        theirs["interval_s"] = serde_json::json!((1.0 + sigma).ln() / a_cl_norm);
        // Each controller replays its own loop's samples, from its start each time round.
        let (mut ours, mut peer, n) = (design(), make(), samples.len().min(icc_samples.len()));
        let (ys, xs) = (icc_samples.clone(), samples);
        let (ti, tp, ratio) = measure_pair(
            o.quick,
            move |i| {
                let (_, y, t) = ys[i as usize % n];
                if (i as usize).is_multiple_of(n) {
                    ours = design();
                }
                black_box(ours.step(t, &SVector::from(y), &SVector::zeros()));
            },
            move |i| {
                let (x, _, t) = xs[i as usize % n];
                if (i as usize).is_multiple_of(n) {
                    peer = make();
                }
                black_box(peer.update(&x, t));
            },
        );
        theirs["median_ns_per_sample"] = serde_json::json!(tp.median_ns);
        theirs["icc_median_ns_per_sample"] = serde_json::json!(ti.median_ns);
        theirs["icc_over_peer"] = serde_json::json!(ratio);
        out[format!("oxictl_sigma_{sigma}")] = theirs;
    }
    out
}

/// oxictl's CARE against icc's `care4` (see [`run_oxictl`]).
#[cfg(feature = "rust-peers")]
fn oxictl_care(o: &Options) -> serde_json::Value {
    let p = rotpen::Params::NOMINAL;
    let (a, b) = (rotpen::a_matrix(&p), rotpen::b_matrix(&p));
    let (q, r) = (aug::LQR_Q, aug::LQR_R[0][0]);
    let iterations = 50_000;
    let Some((theirs, residual)) = crate::rust_peers::oxictl_care(&a, &b, &q, r, iterations) else {
        return serde_json::json!({"failed": "solve_care returned None"});
    };
    let ours = care(&dense(&a), &dense(&b), &dense(&q), &dense(&aug::LQR_R))
        .unwrap_or_else(|e| fail(&format!("care: {e:?}")));
    let diff = (0..4)
        .flat_map(|i| (0..4).map(move |j| (i, j)))
        .map(|(i, j)| (ours.p.at(i, j) - theirs[i][j]).abs())
        .fold(
            0.0f64,
            |m, d| if d.is_nan() { f64::INFINITY } else { m.max(d) },
        );
    let scale = (0..4).map(|i| ours.p.at(i, i).abs()).fold(0.0f64, f64::max);
    let (icc, t, ratio) = measure_pair(o.quick, op("care4"), |_| {
        black_box(crate::rust_peers::oxictl_care(
            black_box(&a),
            &b,
            &q,
            r,
            iterations,
        ));
    });
    serde_json::json!({"median_ns": t.median_ns, "min_ns": t.min_ns, "iters": t.iters,
        "icc_median_ns": icc.median_ns, "icc_over_peer": ratio, "iterations": iterations,
        "residual": residual, "p_max_abs_diff": diff, "p_scale": scale,
        "agrees": diff <= 1e-6 * scale})
}

#[cfg(not(feature = "rust-peers"))]
fn run_oxictl(_: &Options) -> serde_json::Value {
    serde_json::json!({"unavailable": RUST_PEERS})
}

/// kfilter's EKF against icc's `rotpen.ekf_step`, after checking that they agree; its entry
/// holds icc's time over kfilter's as `icc_over_peer`.
#[cfg(feature = "rust-peers")]
fn run_kfilter(o: &Options) -> serde_json::Value {
    run_ekf_peer(o, "kfilter", crate::rust_peers::KFilter::new)
}

/// `name`'s EKF (made by `new`) against icc's `rotpen.ekf_step`: both from the same start over
/// the same measurements, compared to 1e-9 after every step, then timed interleaved.
#[cfg(feature = "rust-peers")]
fn run_ekf_peer<F: crate::rust_peers::PeerFilter>(
    o: &Options,
    name: &str,
    new: fn() -> F,
) -> serde_json::Value {
    let model = aug::Model {
        params: rotpen::Params::NOMINAL,
    };
    run_filter_peer(o, (name, "rotpen.ekf_step", 1e-9), new, move |f, u, y| {
        f.ekf_step(&model, u, y, 0.001)
    })
}

/// `name`'s filter (made by `new`) against icc's op `op`, whose filter `ours` steps: both from
/// the same start over the same measurements, compared to `tol` (relative to each part's
/// scale) after every step, then timed interleaved.
#[cfg(feature = "rust-peers")]
fn run_filter_peer<F: crate::rust_peers::PeerFilter>(
    o: &Options,
    (name, op_name, tol): (&str, &str, f64),
    new: fn() -> F,
    ours_step: impl Fn(
        &mut ic_runtime::estimate::Filter<6, 2>,
        &SVector<f64, 1>,
        &SVector<f64, 2>,
    ) -> ic_runtime::estimate::Status,
) -> serde_json::Value {
    let inp = pendulum_inputs();
    let (mut ours, mut theirs) = (rotpen_filter(), new());
    for k in (0..TABLE as u64).step_by(97) {
        let i = inp.at(k);
        ours_step(&mut ours, &SVector::from(i.u), &i.y);
        if !theirs.step(&i.u, &[i.y[0], i.y[1]]) {
            fail(&format!("{name}'s filter failed at input {k}"));
        }
        let rows = (0..6).flat_map(|r| (0..6).map(move |c| (r, c)));
        let a: Vec<f64> = ours
            .x
            .iter()
            .copied()
            .chain(rows.map(|rc| ours.p[rc]))
            .collect();
        if let Err(e) = close(&a, &theirs.state(), tol) {
            fail(&format!(
                "{name}'s filter does not compute what icc's {op_name} does: {e} at input {k}"
            ));
        }
    }
    let mut filter = new();
    let (icc, t, ratio) = measure_pair(o.quick, op(op_name), |k| {
        if k % 1000 == 0 {
            filter = new();
        }
        let i = inp.at(k);
        black_box(filter.step(&i.u, &[i.y[0], i.y[1]]));
    });
    serde_json::json!({op_name: {"median_ns": t.median_ns, "min_ns": t.min_ns,
        "iters": t.iters, "icc_median_ns": icc.median_ns, "icc_over_peer": ratio}})
}

/// Why the Rust peers are unavailable, and how to have them.
#[cfg(not(feature = "rust-peers"))]
const RUST_PEERS: &str =
    "built without the Rust peers: cargo run --release -p icc-bench --features rust-peers -- --peers";

#[cfg(not(feature = "rust-peers"))]
fn run_kfilter(_: &Options) -> serde_json::Value {
    eprintln!("peers: kfilter and oxictl are not available, running without them: {RUST_PEERS}");
    serde_json::json!({"unavailable": RUST_PEERS})
}

/// Whether `theirs` equals `ours` to `tol` relative, the first six entries (a state) and the
/// rest (a covariance) each against its own scale.
fn close(ours: &[f64], theirs: &[f64], tol: f64) -> Result<(), String> {
    if ours.len() != theirs.len() {
        return Err(format!("{} values against {}", ours.len(), theirs.len()));
    }
    let x_len = 6.min(ours.len());
    let scale_of = |v: &[f64]| v.iter().fold(1e-300f64, |m, v| m.max(v.abs()));
    let scales = (scale_of(&ours[..x_len]), scale_of(&ours[x_len..]));
    for (n, (a, b)) in ours.iter().zip(theirs).enumerate() {
        let scale = if n < x_len { scales.0 } else { scales.1 };
        if (a - b).abs() > tol * scale {
            return Err(format!("entry {n}: icc {a:e}, peer {b:e}"));
        }
    }
    Ok(())
}

/// CasADi's timings and icc's time over CasADi's per op.
fn run_casadi(
    o: &Options,
    results: &serde_json::Map<String, serde_json::Value>,
) -> (serde_json::Value, serde_json::Value) {
    let lib = match peers::casadi() {
        Ok(lib) => lib,
        Err(why) => {
            eprintln!("peers: CasADi is not available, running without it: {why}");
            return (
                serde_json::json!({"unavailable": why}),
                serde_json::json!({}),
            );
        }
    };
    let mut timed = serde_json::Map::new();
    let mut ratios = serde_json::Map::new();
    // (icc's op, CasADi's function). CasADi's `NAME` computes icc's `rotpen.NAME`; the UKF step
    // is timed against CasADi's EKF step, the performance issue's yardstick for the UKF, under
    // its own key. Each function is checked against icc once.
    let mut checked = Vec::new();
    for (op, function) in [
        ("rotpen.f", "f"),
        ("rotpen.f_jac", "f_jac"),
        ("rotpen.rk4_jac", "rk4_jac"),
        ("rotpen.ekf_step", "ekf_step"),
        ("rotpen.ukf_step", "ekf_step"),
    ] {
        if !wanted(o, op) {
            continue;
        }
        let same = format!("rotpen.{function}");
        let key = if op == same {
            same.clone()
        } else {
            format!("{same} against icc's {op}")
        };
        let mut fun = lib
            .function(function)
            .unwrap_or_else(|e| fail(&format!("CasADi `{function}`: {e}")));
        if !checked.contains(&function) {
            if let Err(e) = agrees(&same, &mut fun) {
                fail(&format!(
                    "CasADi's {same} does not compute what icc's does: {e}"
                ));
            }
            checked.push(function);
        }
        let inp = pendulum_inputs();
        let ours = crate::op(op);
        let (icc, t, ratio) = if function == "ekf_step" {
            let mut filter = CasadiFilter::new();
            measure_pair(o.quick, ours, |k| {
                if k % 1000 == 0 {
                    filter = CasadiFilter::new();
                }
                let i = inp.at(k);
                filter.step(&mut fun, &i.u, black_box(&i.y));
                black_box(&filter);
            })
        } else {
            measure_pair(o.quick, ours, |k| {
                let i = inp.at(k);
                fun.call(&[black_box(&i.x), &i.u]);
                black_box(&fun);
            })
        };
        if results.contains_key(op) {
            ratios.insert(key.clone(), serde_json::json!(ratio));
        }
        timed.insert(
            key,
            serde_json::json!({"median_ns": t.median_ns, "min_ns": t.min_ns, "iters": t.iters,
                "icc_median_ns": icc.median_ns}),
        );
    }
    (
        serde_json::Value::Object(timed),
        serde_json::Value::Object(ratios),
    )
}

/// CasADi's EKF state, started as [`rotpen_filter`] and stepped by its `ekf_step`: P, Q and R
/// dense and column-major, as CasADi takes them.
#[derive(Debug)]
struct CasadiFilter {
    x: [f64; 6],
    p: [f64; 36],
    q: [f64; 36],
    r: [f64; 4],
}

impl CasadiFilter {
    fn new() -> CasadiFilter {
        let f = rotpen_filter();
        let mut out = CasadiFilter {
            x: [0.0; 6],
            p: [0.0; 36],
            q: [0.0; 36],
            r: [0.0; 4],
        };
        out.x.copy_from_slice(f.x.as_slice());
        out.p.copy_from_slice(f.p.as_slice());
        out.q.copy_from_slice(f.q.as_slice());
        out.r.copy_from_slice(f.r.as_slice());
        out
    }

    /// One step; the new estimate and covariance replace the old.
    fn step(&mut self, fun: &mut peers::Function, u: &[f64; 1], y: &SVector<f64, 2>) -> i32 {
        let status = fun.call(&[&self.x, &self.p, u, y.as_slice(), &self.q, &self.r]);
        let (x, p) = fun.outputs_dense_column_major();
        self.x.copy_from_slice(&x[..6]);
        self.p.copy_from_slice(&p[..36]);
        status
    }
}

/// Whether CasADi's `op` (derived by CasADi from the thesis' Lagrangian) and icc's agree to
/// 1e-9 relative at a spread of the bench's inputs: two independent derivations.
fn agrees(op: &str, fun: &mut peers::Function) -> Result<(), String> {
    let params = rotpen::Params::NOMINAL;
    let model = aug::Model { params };
    let inp = pendulum_inputs();
    // The EKF runs both filters over the same inputs from the same start and compares each step.
    let mut filters = (rotpen_filter(), CasadiFilter::new());
    for k in (0..TABLE as u64).step_by(97) {
        let i = inp.at(k);
        // icc's outputs in CasADi's order: the value, then its Jacobian row by row.
        let ours: Vec<f64> = match op {
            "rotpen.f" => aug::f_aug(&i.x, &i.u, &params).to_vec(),
            "rotpen.f_jac" => {
                let (f, j) = aug::f_aug_and_jacobian(&i.x, &i.u, &params);
                f.iter().chain(j.iter().flatten()).copied().collect()
            }
            "rotpen.ekf_step" => {
                let (f, _) = &mut filters;
                f.ekf_step(&model, &SVector::from(i.u), &i.y, 0.001);
                let rows = (0..6).flat_map(|r| (0..6).map(move |c| (r, c)));
                f.x.iter().copied().chain(rows.map(|rc| f.p[rc])).collect()
            }
            _ => {
                let (x1, phi) =
                    rk4_with_jacobian(&model, &SVector::from(i.x), &SVector::from(i.u), 0.001);
                let rows = (0..6).flat_map(|r| (0..6).map(move |c| (r, c)));
                x1.iter().copied().chain(rows.map(|rc| phi[rc])).collect()
            }
        };
        let status = if op == "rotpen.ekf_step" {
            filters.1.step(fun, &i.u, &i.y)
        } else {
            fun.call(&[&i.x, &i.u])
        };
        if status != 0 {
            return Err(format!("the call failed at input {k}"));
        }
        close(&ours, &fun.flat(), 1e-9).map_err(|e| format!("{e} at input {k}"))?;
    }
    Ok(())
}
