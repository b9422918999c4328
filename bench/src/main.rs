//! `icc-bench`: what icc's generated code and runtime cost per call.
//!
//! Run `cargo run --release -p icc-bench -- --json` for one JSON object
//! `{"ops": {"<name>": {"median_ns": x, "min_ns": y, "iters": n}, ...}}` on stdout; without
//! `--json` it prints a table. `--filter NAME` runs the ops whose name contains NAME; `--quick`
//! runs each op once (the test suite uses it to check that every op runs).
//!
//! Each op is timed in batches after a warm-up: the batch is sized to take about 100 µs, the
//! inputs vary from call to call (so nothing folds away) and pass through `black_box`, and the
//! per-call time of each batch is recorded; `median_ns` and `min_ns` are over batches.
//!
//! `--peers` also times the peers on the same model, inputs and batching, in the same run:
//! CasADi's generated C (built by `bench/peers/setup`) for `rotpen.f`, `rotpen.f_jac` and
//! `rotpen.rk4_jac`, after checking that it computes the same numbers, and Pinocchio's C++ ABA
//! and RNEA for the `.aba` and `.rnea` ops. The JSON then has `"peers": {"casadi": {op:
//! {"median_ns", …}}, "kfilter": {…}, "oxictl": {…}, "pinocchio": {…}}` and `"ratios": {op: icc
//! / casadi}`; the other peers (kfilter's EKF, oxictl's EKF, UKF and CARE with `--features
//! rust-peers`, Pinocchio) carry their ratio as `icc_over_peer`. A peer that is not available
//! is reported as `{"unavailable": why}`, never as a zero.

mod against;
mod chain_plot;
mod peers;
mod pinocchio;
mod qp;
#[cfg(feature = "rust-peers")]
mod rust_peers;
mod timing;

use std::hint::black_box;

use ic_runtime::care::{care, care_warm};
use ic_runtime::dense::Mat;
use ic_runtime::estimate::{rk4_with_jacobian, Filter, Model, Ukf};
use icc_gen_rotpen as rotpen;
use icc_gen_rotpen::smh_ekf::{self, design as aug};
use nalgebra::{SMatrix, SVector};

use crate::timing::measure;

struct Options {
    json: bool,
    quick: bool,
    filter: Option<String>,
    plot: Option<std::path::PathBuf>,
    peers: bool,
    /// `--pair A,B`: only ops A and B, interleaved, and A's time over B's.
    pair: Option<(String, String)>,
}

fn options() -> Result<Options, String> {
    let mut o = Options {
        json: false,
        quick: false,
        filter: None,
        plot: None,
        peers: false,
        pair: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--json" => o.json = true,
            "--quick" => o.quick = true,
            "--filter" => o.filter = Some(args.next().ok_or("--filter needs a NAME")?),
            "--plot" => o.plot = Some(args.next().ok_or("--plot needs a PATH")?.into()),
            "--peers" => o.peers = true,
            "--pair" => {
                let v = args.next().ok_or("--pair needs A,B")?;
                let (a, b) = v.split_once(',').ok_or("--pair needs A,B")?;
                o.pair = Some((a.into(), b.into()));
            }
            "-h" | "--help" => {
                println!(
                    "usage: icc-bench [--json] [--quick] [--filter NAME] [--plot FILE.svg] [--peers] [--pair A,B]"
                );
                println!("  --peers also times CasADi's C and Pinocchio (bench/peers/setup builds them), kfilter and oxictl (--features rust-peers), and the QP solver against OSQP, DAQP and ProxQP (pip install osqp daqp proxsuite)");
                println!("  --pair A,B  times ops A and B interleaved and prints A / B");
                println!("  --plot  also draws the chainN.rnea cost against N (an SVG)");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}` (try --help)")),
        }
    }
    Ok(o)
}

/// Number of precomputed inputs the ops cycle through.
const TABLE: usize = 1024;

/// A small deterministic wobble in [-1, 1] for call k and channel c (precomputed in the tables
/// below, so that computing inputs is not timed).
fn wobble(k: u64, c: usize) -> f64 {
    ((k as f64) * (0.013 + 0.007 * c as f64)).sin()
}

/// `TABLE` precomputed inputs; call k uses entry k mod `TABLE`.
struct Table<T>(Vec<T>);
impl<T> Table<T> {
    fn new(f: impl Fn(u64) -> T) -> Self {
        Table((0..TABLE as u64).map(f).collect())
    }
    fn at(&self, k: u64) -> &T {
        &self.0[k as usize % TABLE]
    }
}

/// The augmented pendulum state [θ, α, θ̇, α̇, m_p, l_p] near the upright, varied with k.
fn aug_state(k: u64) -> [f64; 6] {
    [
        0.1 * wobble(k, 0),
        0.05 * wobble(k, 1),
        0.5 * wobble(k, 2),
        0.5 * wobble(k, 3),
        0.23 * (1.0 + 0.1 * wobble(k, 4)),
        0.32 * (1.0 + 0.1 * wobble(k, 5)),
    ]
}

/// The measurement y = [θ, α] for call k.
fn measurement(k: u64) -> SVector<f64, 2> {
    SVector::from([0.001 * wobble(k, 0), 0.04 + 0.001 * wobble(k, 1)])
}

/// The runtime's generic EKF path: the same model with the trait's finite-difference Jacobians.
struct FiniteDifference(aug::Model);
impl Model<6, 1, 2> for FiniteDifference {
    fn f(&self, x: &SVector<f64, 6>, u: &SVector<f64, 1>) -> SVector<f64, 6> {
        self.0.f(x, u)
    }
    fn h(&self, x: &SVector<f64, 6>) -> SVector<f64, 2> {
        self.0.h(x)
    }
}

/// The generated model's EKF composed by the runtime (before the fused `ekf_predict`): the exact
/// stage Jacobians with their sparse products and the identity-tail propagation, in loops.
struct Composed(aug::Model);
impl Model<6, 1, 2> for Composed {
    fn f(&self, x: &SVector<f64, 6>, u: &SVector<f64, 1>) -> SVector<f64, 6> {
        self.0.f(x, u)
    }
    fn h(&self, x: &SVector<f64, 6>) -> SVector<f64, 2> {
        self.0.h(x)
    }
    fn f_and_f_x(
        &self,
        x: &SVector<f64, 6>,
        u: &SVector<f64, 1>,
    ) -> (SVector<f64, 6>, SMatrix<f64, 6, 6>) {
        self.0.f_and_f_x(x, u)
    }
    fn f_and_f_x_mul(
        &self,
        x: &SVector<f64, 6>,
        u: &SVector<f64, 1>,
        m: &SMatrix<f64, 6, 6>,
    ) -> (SVector<f64, 6>, SMatrix<f64, 6, 6>) {
        self.0.f_and_f_x_mul(x, u, m)
    }
    fn propagate(&self, f: &SMatrix<f64, 6, 6>, p: &SMatrix<f64, 6, 6>) -> SMatrix<f64, 6, 6> {
        self.0.propagate(f, p)
    }
    fn output_states(&self) -> Option<[usize; 2]> {
        self.0.output_states()
    }
    fn bounds(&self, i: usize) -> Option<(f64, f64)> {
        self.0.bounds(i)
    }
}

/// The filter of §5.3.1 (P0, Q, R = 0.002 I of the `smh_ekf` controller).
fn rotpen_filter() -> Filter<6, 2> {
    Filter {
        x: SVector::from([0.0, 0.04, 0.0, 0.0, 0.25, 0.3]),
        p: SMatrix::from_fn(|i, j| aug::P0[i][j]),
        q: SMatrix::from_fn(|i, j| aug::Q[i][j]),
        r: SMatrix::from_fn(|i, j| aug::R[i][j]),
    }
}

/// A filter step on call k, restarting the filter every 1000 calls so the covariance stays in
/// the range a running estimator sees.
fn filter_op<const N: usize, const P: usize>(
    init: fn() -> Filter<N, P>,
    mut step: impl FnMut(&mut Filter<N, P>, u64),
) -> impl FnMut(u64) {
    let mut f = init();
    move |k| {
        if k % 1000 == 0 {
            f = init();
        }
        step(&mut f, k);
        black_box(&f);
    }
}

type D = Mat<{ aug::S }>;

fn dense<const R: usize, const C: usize>(m: &[[f64; C]; R]) -> D {
    D::from_fn(R, C, |i, j| m[i][j]).unwrap_or_else(|e| fail(&format!("matrix: {e:?}")))
}

fn fail(msg: &str) -> ! {
    eprintln!("icc-bench: {msg}");
    std::process::exit(1)
}

/// (A, B) of the pendulum at the design parameters with m_p scaled by `scale`.
fn pendulum_ab(scale: f64) -> (D, D) {
    let mut p = rotpen::Params::NOMINAL;
    p.m_p *= scale;
    (dense(&rotpen::a_matrix(&p)), dense(&rotpen::b_matrix(&p)))
}

/// τ(q, q̇, q̈) of an N-link chain.
type Rnea<const N: usize> = fn(&[f64; N], &[f64; N], &[f64; N]) -> [f64; N];

fn chain_op<const N: usize>(rnea: Rnea<N>) -> impl FnMut(u64) {
    let inputs = Table::new(|k| {
        let q: [f64; N] = std::array::from_fn(|i| 0.3 * wobble(k, i));
        let qd: [f64; N] = std::array::from_fn(|i| 0.5 * wobble(k, i + N));
        let qdd: [f64; N] = std::array::from_fn(|i| wobble(k, i + 2 * N));
        (q, qd, qdd)
    });
    move |k| {
        let (q, qd, qdd) = inputs.at(k);
        black_box(rnea(black_box(q), black_box(qd), black_box(qdd)));
    }
}

type Op = (&'static str, Box<dyn FnMut(u64)>);

/// The spread of `rotpen.ukf_step` (the thesis' α 1e-4, β 2, κ 0), for icc and its peer.
fn ukf_params() -> Ukf {
    Ukf {
        alpha: 1e-4,
        beta: 2.0,
        kappa: 0.0,
    }
}

/// The generated chain functions of one signature, f(q, q̇, x, φ) → [f64; N] (RNEA: x = q̈;
/// ABA: x = τ), from one table: as timed ops, and by name on slices for checking a peer.
macro_rules! chain_functions {
    ($($name:literal => $krate:ident::$func:ident, $n:literal;)*) => {
        fn chain_ops() -> Vec<Op> {
            vec![$((
                $name,
                Box::new(chain_op::<$n>(|q, qd, x| $krate::$func(q, qd, x, &$krate::Params::NOMINAL))) as Box<dyn FnMut(u64)>,
            )),*]
        }

        /// `op`'s generated function on slices of its size; `None` for another op or size.
        fn chain_fn(op: &str, q: &[f64], qd: &[f64], x: &[f64]) -> Option<Vec<f64>> {
            match op {
                $($name => Some($krate::$func(q.try_into().ok()?, qd.try_into().ok()?, x.try_into().ok()?, &$krate::Params::NOMINAL).to_vec()),)*
                _ => None,
            }
        }
    };
}

chain_functions! {
    "tulip3.rnea" => icc_gen_tulip3::rnea, 3;
    "chain3.rnea" => icc_gen_chain3::rnea, 3;
    "chain6.rnea" => icc_gen_chain6::rnea, 6;
    "chain12.rnea" => icc_gen_chain12::rnea, 12;
    "chain24.rnea" => icc_gen_chain24::rnea, 24;
    "arms.rnea" => icc_gen_arms::rnea, 6;
    "tulip3.aba" => icc_gen_tulip3::aba, 3;
    "chain3.aba" => icc_gen_chain3::aba, 3;
    "chain6.aba" => icc_gen_chain6::aba, 6;
    "chain12.aba" => icc_gen_chain12::aba, 12;
    "chain24.aba" => icc_gen_chain24::aba, 24;
    "arms.aba" => icc_gen_arms::aba, 6;
}

/// Inputs of the pendulum ops: augmented state, command and measurement.
struct PendulumInput {
    x: [f64; 6],
    u: [f64; 1],
    y: SVector<f64, 2>,
}

fn pendulum_inputs() -> Table<PendulumInput> {
    Table::new(|k| PendulumInput {
        x: aug_state(k),
        u: [0.01 * wobble(k, 7)],
        y: measurement(k),
    })
}

/// icc's op `name`, ready to time (the bench's table, [`ops`], read by the peers' modules).
fn op(name: &str) -> Box<dyn FnMut(u64)> {
    match ops().into_iter().find(|(n, _)| *n == name) {
        Some((_, op)) => op,
        None => fail(&format!("no op `{name}`")),
    }
}

/// Every op the bench times, by name: the estimator's, the controller's and the numerics'.
fn ops() -> Vec<Op> {
    let mut v = estimator_ops();
    v.extend(filter_variant_ops());
    v.extend(controller_ops());
    v.extend(numeric_ops());
    v.extend(robot_ops());
    v
}

/// The rotary pendulum's model functions and filter steps.
fn estimator_ops() -> Vec<Op> {
    let params = rotpen::Params::NOMINAL;
    let model = aug::Model { params };
    let mut v: Vec<Op> = Vec::new();
    let inp = pendulum_inputs();
    v.push((
        "rotpen.f",
        Box::new(move |k| {
            let i = inp.at(k);
            black_box(aug::f_aug(black_box(&i.x), &i.u, &params));
        }),
    ));
    let inp = pendulum_inputs();
    v.push((
        "rotpen.f_jac",
        Box::new(move |k| {
            let i = inp.at(k);
            black_box(aug::f_aug_and_jacobian(black_box(&i.x), &i.u, &params));
        }),
    ));
    let inp = pendulum_inputs();
    v.push((
        "rotpen.rk4_jac",
        Box::new(move |k| {
            let i = inp.at(k);
            let x = SVector::from(i.x);
            black_box(rk4_with_jacobian(
                &model,
                black_box(&x),
                &SVector::from(i.u),
                0.001,
            ));
        }),
    ));
    let inp = pendulum_inputs();
    v.push((
        "rotpen.ekf_step",
        Box::new(filter_op(rotpen_filter, move |f, k| {
            let i = inp.at(k);
            black_box(f.ekf_step(&model, &SVector::from(i.u), black_box(&i.y), 0.001));
        })),
    ));
    let ukf = ukf_params();
    let inp = pendulum_inputs();
    v.push((
        "rotpen.ukf_step",
        Box::new(filter_op(rotpen_filter, move |f, k| {
            let i = inp.at(k);
            black_box(f.ukf_step(&model, &SVector::from(i.u), black_box(&i.y), 0.001, &ukf));
        })),
    ));
    v
}

/// The rotary pendulum's EKF step by the composed and the finite-difference prediction, and the fused prediction alone.
fn filter_variant_ops() -> Vec<Op> {
    let params = rotpen::Params::NOMINAL;
    let model = aug::Model { params };
    let mut v: Vec<Op> = Vec::new();
    let composed = Composed(model);
    let inp = pendulum_inputs();
    v.push((
        "rotpen.ekf_step_composed",
        Box::new(filter_op(rotpen_filter, move |f, k| {
            let i = inp.at(k);
            black_box(f.ekf_step(&composed, &SVector::from(i.u), black_box(&i.y), 0.001));
        })),
    ));
    let inp = pendulum_inputs();
    v.push((
        "rotpen.ekf_predict",
        Box::new(move |k| {
            let i = inp.at(k);
            black_box(aug::ekf_predict(
                black_box(&i.x),
                &aug::P0,
                &i.u,
                &params,
                0.001,
            ));
        }),
    ));
    let generic = FiniteDifference(model);
    let inp = pendulum_inputs();
    v.push((
        "rotpen.ekf_step_generic_fd",
        Box::new(filter_op(rotpen_filter, move |f, k| {
            let i = inp.at(k);
            black_box(f.ekf_step(&generic, &SVector::from(i.u), black_box(&i.y), 0.001));
        })),
    ));
    v
}

/// The rotary pendulum's redesigns and controller steps.
fn controller_ops() -> Vec<Op> {
    let mut v: Vec<Op> = Vec::new();
    let mut smh = smh_ekf::new().unwrap_or_else(|e| fail(&format!("smh_ekf design: {e:?}")));
    let inp = pendulum_inputs();
    v.push((
        "rotpen.redesign_smh",
        Box::new(move |k| {
            let i = inp.at(k);
            smh.filter.x[4] = i.x[4];
            smh.filter.x[5] = i.x[5];
            if let Err(e) = smh.redesign_now() {
                fail(&format!("smh redesign: {e:?}"));
            }
        }),
    ));
    let mut itc =
        rotpen::itc_ekf::new().unwrap_or_else(|e| fail(&format!("itc_ekf design: {e:?}")));
    let inp = pendulum_inputs();
    v.push((
        "rotpen.redesign_tapping",
        Box::new(move |k| {
            let i = inp.at(k);
            itc.filter.x[4] = i.x[4];
            itc.filter.x[5] = i.x[5];
            if let Err(e) = itc.redesign_now() {
                fail(&format!("itc redesign: {e:?}"));
            }
        }),
    ));
    let ctrl = smh_ekf::new().unwrap_or_else(|e| fail(&format!("smh_ekf design: {e:?}")));
    v.push((
        "rotpen.controller_step_smh_ekf",
        controller_op(ctrl, smh_ekf::SAMPLE, smh_ekf::step),
    ));
    let fixed = rotpen::smh_fixed::new().unwrap_or_else(|e| fail(&format!("smh_fixed: {e:?}")));
    v.push((
        "rotpen.controller_step_smh_fixed",
        controller_op(fixed, rotpen::smh_fixed::SAMPLE, rotpen::smh_fixed::step),
    ));
    v
}

/// The CARE, cold and warm, and the matrix exponential.
fn numeric_ops() -> Vec<Op> {
    let mut v: Vec<Op> = Vec::new();
    let (q, r) = (dense(&aug::LQR_Q), dense(&aug::LQR_R));
    let problems: Vec<(D, D)> = (0..8)
        .map(|i| pendulum_ab(1.0 + 0.001 * i as f64))
        .collect();
    v.push((
        "care4",
        Box::new(move |k| {
            let (a, b) = &problems[(k % 8) as usize];
            black_box(care(black_box(a), b, &q, &r).unwrap_or_else(|e| fail(&format!("{e:?}"))));
        }),
    ));
    let (a0, b0) = pendulum_ab(1.0);
    let first = care(&a0, &b0, &q, &r).unwrap_or_else(|e| fail(&format!("care: {e:?}")));
    let changed: Vec<(D, D)> = (0..8)
        .map(|i| pendulum_ab(1.01 + 0.0001 * i as f64))
        .collect();
    let p0 = first.p;
    v.push((
        "care4_warm",
        Box::new(move |k| {
            let (a, b) = &changed[(k % 8) as usize];
            black_box(
                care_warm(black_box(a), b, &q, &r, &p0).unwrap_or_else(|e| fail(&format!("{e:?}"))),
            );
        }),
    ));
    // The predictor exponent of the SMH design over Δmin: [[A, −BK], [0, A − BK]]·50 ms.
    let bk = b0.mul(&first.k).unwrap_or_else(|e| fail(&format!("{e:?}")));
    let expm_args: Vec<D> = (0..8)
        .map(|i| {
            D::from_fn(8, 8, |r, c| {
                let v = match (r < 4, c < 4) {
                    (true, true) => a0.at(r, c),
                    (true, false) => -bk.at(r, c - 4),
                    (false, false) => a0.at(r - 4, c - 4) - bk.at(r - 4, c - 4),
                    (false, true) => 0.0,
                };
                v * 0.05 * (1.0 + 0.01 * i as f64)
            })
            .unwrap_or_else(|e| fail(&format!("{e:?}")))
        })
        .collect();
    v.push((
        "expm8",
        Box::new(move |k| {
            black_box(
                ic_runtime::expm::expm(black_box(&expm_args[(k % 8) as usize]))
                    .unwrap_or_else(|e| fail(&format!("{e:?}"))),
            );
        }),
    ));
    v
}

/// The robots' dynamics and filters: TUlip's CRBA, the 3-link chain's and the 6-DoF arm's EKF.
fn robot_ops() -> Vec<Op> {
    let mut v: Vec<Op> = Vec::new();
    let states = Table::new(|k| -> [f64; 6] { std::array::from_fn(|i| 0.3 * wobble(k, i)) });
    v.push((
        "tulip3.crba",
        Box::new(move |k| {
            black_box(icc_gen_tulip3::mass_matrix(
                black_box(states.at(k)),
                &[0.0; 3],
                &icc_gen_tulip3::Params::NOMINAL,
            ));
        }),
    ));
    v.extend(chain_ops());
    use icc_gen_chain3::cc_ekf::design as chain_ekf;
    let chain_model = chain_ekf::Model {
        params: icc_gen_chain3::Params::NOMINAL,
    };
    let chain_inputs = Table::new(|k| {
        // chain3 measures its full state (angles, then velocities): `cc` and `ic` have no
        // estimator.
        let y = SVector::from([
            0.01 * wobble(k, 0),
            0.01 * wobble(k, 1),
            0.01 * wobble(k, 2),
            0.1 * wobble(k, 6),
            0.1 * wobble(k, 7),
            0.1 * wobble(k, 8),
        ]);
        let u = SVector::from([0.1 * wobble(k, 3), 0.1 * wobble(k, 4), 0.1 * wobble(k, 5)]);
        (u, y)
    });
    v.push((
        "chain3.ekf_step",
        Box::new(filter_op(
            || Filter::<6, 6> {
                x: SVector::zeros(),
                p: SMatrix::from_fn(|i, j| chain_ekf::P0[i][j]),
                q: SMatrix::from_fn(|i, j| chain_ekf::Q[i][j]),
                r: SMatrix::from_fn(|i, j| chain_ekf::R[i][j]),
            },
            move |f, k| {
                let (u, y) = chain_inputs.at(k);
                black_box(f.ekf_step(&chain_model, u, black_box(y), 0.001));
            },
        )),
    ));
    // The 6-link arm's EKF: 12 states and its payload mass, from the six joint angles.
    use icc_gen_arm6::smh_ekf::design as arm_ekf;
    let arm_model = arm_ekf::Model {
        params: icc_gen_arm6::Params::NOMINAL,
    };
    let arm_inputs = Table::new(|k| {
        let y = SVector::<f64, 6>::from_fn(|i, _| 0.01 * wobble(k, i));
        let u = SVector::<f64, 6>::from_fn(|i, _| 0.1 * wobble(k, i + 6));
        (u, y)
    });
    v.push((
        "arm6.ekf_step",
        Box::new(filter_op(
            || Filter::<13, 6> {
                x: SVector::from_fn(|i, _| arm_ekf::X0[i]),
                p: SMatrix::from_fn(|i, j| arm_ekf::P0[i][j]),
                q: SMatrix::from_fn(|i, j| arm_ekf::Q[i][j]),
                r: SMatrix::from_fn(|i, j| arm_ekf::R[i][j]),
            },
            move |f, k| {
                let (u, y) = arm_inputs.at(k);
                black_box(f.ekf_step(&arm_model, u, black_box(y), 0.001));
            },
        )),
    ));
    v
}

/// Whether `--filter` selects op `name` (every op without a filter).
fn wanted(o: &Options, name: &str) -> bool {
    o.filter.as_deref().is_none_or(|f| selected(name, f))
}

/// `--filter NAME`: the op named exactly NAME if there is one, else every op whose name contains
/// NAME (`rotpen.` selects the pendulum ops, `chain` the chains).
fn selected(name: &str, filter: &str) -> bool {
    if OP_NAMES.contains(&filter) {
        name == filter
    } else {
        name.contains(filter)
    }
}

/// One whole sample of the controller `ctrl` per call (its firmware entry `step`, every
/// `sample` seconds) on the bench's measurements.
fn controller_op<C: 'static>(
    mut ctrl: C,
    sample: f64,
    step: impl Fn(&mut C, f64, &[f64; 2], &[f64; 2]) -> [f64; 1] + 'static,
) -> Box<dyn FnMut(u64)> {
    let inp = pendulum_inputs();
    Box::new(move |k| {
        let y = inp.at(k).y;
        black_box(step(
            &mut ctrl,
            k as f64 * sample,
            &[y[0], y[1]],
            &[0.0, 0.0],
        ));
    })
}

/// Every op, in the order they run.
const OP_NAMES: [&str; 30] = [
    "rotpen.f",
    "rotpen.f_jac",
    "rotpen.rk4_jac",
    "rotpen.ekf_step",
    "rotpen.ukf_step",
    "rotpen.ekf_step_composed",
    "rotpen.ekf_predict",
    "rotpen.ekf_step_generic_fd",
    "rotpen.redesign_smh",
    "rotpen.redesign_tapping",
    "rotpen.controller_step_smh_ekf",
    "rotpen.controller_step_smh_fixed",
    "care4",
    "care4_warm",
    "expm8",
    "tulip3.crba",
    "tulip3.rnea",
    "chain3.rnea",
    "chain6.rnea",
    "chain12.rnea",
    "chain24.rnea",
    "arms.rnea",
    "tulip3.aba",
    "chain3.aba",
    "chain6.aba",
    "chain12.aba",
    "chain24.aba",
    "arms.aba",
    "chain3.ekf_step",
    "arm6.ekf_step",
];

fn main() {
    let o = options().unwrap_or_else(|e| fail(&e));
    if let Some((a, b)) = &o.pair {
        against::compare(&o, a, b);
        return;
    }
    let mut results = serde_json::Map::new();
    if !o.json {
        println!("| op | median ns | min ns | calls |");
        println!("|---|---|---|---|");
    }
    for (name, mut op) in ops() {
        if !wanted(&o, name) {
            continue;
        }
        let t = measure(o.quick, &mut op);
        if !o.json {
            println!(
                "| {name} | {:.1} | {:.1} | {} |",
                t.median_ns, t.min_ns, t.iters
            );
        }
        results.insert(
            name.into(),
            serde_json::json!({"median_ns": t.median_ns, "min_ns": t.min_ns, "iters": t.iters}),
        );
    }
    if let Some(path) = &o.plot {
        if let Err(e) = chain_plot::plot_chains(&results, path) {
            fail(&format!("plot: {e}"));
        }
    }
    let mut out = serde_json::json!({ "ops": results });
    if o.peers {
        let (peers, ratios) = against::run_peers(&o, &results);
        if !o.json {
            println!("\n| peer op | median ns | icc / peer |\n|---|---|---|");
            for (peer, entries) in peers.as_object().into_iter().flatten() {
                match entries.as_object() {
                    Some(ops) if !ops.contains_key("unavailable") => {
                        for (name, t) in ops {
                            // CasADi's ratios are the JSON's `ratios`; the others carry theirs.
                            let ratio = t["icc_over_peer"].as_f64().or(if peer == "casadi" {
                                ratios[name].as_f64()
                            } else {
                                None
                            });
                            println!(
                                "| {peer} {name} | {:.1} | {} |",
                                t["median_ns"].as_f64().unwrap_or(f64::NAN),
                                ratio.map_or("—".into(), |r| format!("{r:.2}×"))
                            );
                        }
                    }
                    _ => println!("| {peer} | unavailable: {} | |", entries["unavailable"]),
                }
            }
        }
        out["peers"] = peers;
        out["ratios"] = ratios;
        if wanted(&o, "qp") {
            let q = qp::run(o.quick);
            if !o.json {
                qp::print(&q);
            }
            out["qp"] = q;
        }
    }
    if o.json {
        println!("{out}");
    }
}
