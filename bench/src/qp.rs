//! icc's QP solver (`ic_runtime::qp`) against OSQP, DAQP and ProxQP on the same problems, in one
//! run (`icc-bench --peers`; the peers from pip: `osqp`, `daqp`, `proxsuite`, timed by
//! `bench/peers/qp_peers.py` with each solver's own reported solve time, setup excluded as
//! icc's offline factorisation is). The problems: the rotary pendulum's condensed linear MPC
//! (20 inputs over 200 ms at 10 ms, the input within ±3 V and α within ±10°, from a state where
//! both bind) and a random family. Every peer's solution is compared with icc's (the largest
//! difference, goal ≤ 1e-6), and icc's iterations are reported over 10,000 random QPs against its
//! bound.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use ic_runtime::dense::Mat;
use ic_runtime::qp::{factor, solve, Factors, Options, Outcome, Working};
use ic_runtime::view::{MatMut, MatRef, Work};
use icc_gen_rotpen as rotpen;

/// Variables of the largest problem (the MPC's horizon).
const N: usize = 20;
/// icc's iteration bound: the documented worst case of a solve.
const MAX_ITERATIONS: usize = 200;
/// A solve's options.
const OPTIONS: Options = Options {
    feasibility: 1e-10,
    max_iterations: MAX_ITERATIONS,
};

/// One QP: min ½xᵀHx + fᵀx, lo ≤ Ax ≤ hi (row-major; ±∞ for no bound).
#[derive(Clone)]
struct Qp {
    n: usize,
    m: usize,
    h: Vec<f64>,
    f: Vec<f64>,
    a: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

/// icc's factorisation of a QP (what icc computes offline): R⁻¹ and U = AR⁻¹.
struct Factored {
    r_inv: Vec<f64>,
    u: Vec<f64>,
}

fn factored(q: &Qp) -> Result<Factored, String> {
    let (n, m) = (q.n, q.m);
    let (mut r_inv, mut u) = (vec![0.0; n * n], vec![0.0; m * n]);
    let mut buf = vec![0.0; ic_runtime::qp::factor_work(n)];
    let e = |e: ic_runtime::Error| format!("{e:?}");
    factor(
        MatRef::new(n, n, n, &q.h).map_err(e)?,
        MatRef::new(m, n, n, &q.a).map_err(e)?,
        &mut MatMut::new(n, n, n, &mut r_inv).map_err(e)?,
        &mut MatMut::new(m, n, n, &mut u).map_err(e)?,
        Work::new(&mut buf),
    )
    .map_err(e)?;
    Ok(Factored { r_inv, u })
}

/// A cold solve of `q`: x, the outcome and the iterations, with a working set of the event
/// QP's size (as its controller keeps) for a problem that small, else of `N`.
fn icc_solve(q: &Qp, fq: &Factored, buf: &mut [f64]) -> (Vec<f64>, Outcome, usize) {
    if q.n <= EVENT_V {
        icc_solve_in::<EVENT_V>(q, fq, buf)
    } else {
        icc_solve_in::<N>(q, fq, buf)
    }
}

/// The variables of the event QP of `rotpen_event` (the hold's four and one slack).
const EVENT_V: usize = icc_gen_rotpen_3v::lim_smh::design::QP_V;

fn icc_solve_in<const W: usize>(
    q: &Qp,
    fq: &Factored,
    buf: &mut [f64],
) -> (Vec<f64>, Outcome, usize) {
    let (n, m) = (q.n, q.m);
    let factors = Factors {
        r_inv: MatRef::clamped(n, n, n, &fq.r_inv),
        u: MatRef::clamped(m, n, n, &fq.u),
    };
    let mut x = vec![0.0; n];
    let mut ws = Working::<W>::default();
    let r = solve(
        factors,
        &q.f,
        (&q.lo, &q.hi),
        &mut x,
        &mut ws,
        OPTIONS,
        Work::new(buf),
    );
    match r {
        Ok((outcome, it)) => (x, outcome, it),
        Err(_) => (vec![f64::NAN; n], Outcome::Infeasible, 0),
    }
}

/// The median of `reps` cold solves, ns.
fn icc_time(q: &Qp, fq: &Factored, reps: usize) -> f64 {
    let mut buf = vec![0.0; ic_runtime::qp::solve_work(N)];
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            std::hint::black_box(icc_solve(q, fq, &mut buf));
            s.elapsed().as_secs_f64() * 1e9
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// xorshift64* in [−1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64) * 2.0
            - 1.0
    }
}

/// A random strictly convex QP with x = 0 feasible (H = BᵀB + 0.1 I; about two thirds of the
/// lower bounds infinite).
fn random(rng: &mut Rng, n: usize, m: usize) -> Qp {
    let b: Vec<f64> = (0..n * n).map(|_| rng.next()).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            h[i * n + j] = (0..n).map(|k| b[k * n + i] * b[k * n + j]).sum::<f64>()
                + if i == j { 0.1 } else { 0.0 };
        }
    }
    let a = (0..m * n).map(|_| rng.next()).collect();
    let f = (0..n).map(|_| 3.0 * rng.next()).collect();
    let (mut lo, mut hi) = (vec![0.0; m], vec![0.0; m]);
    for i in 0..m {
        lo[i] = -0.2 - rng.next().abs();
        hi[i] = 0.2 + rng.next().abs();
        if rng.next() > 0.33 {
            continue;
        }
        lo[i] = f64::NEG_INFINITY;
    }
    Qp {
        n,
        m,
        h,
        f,
        a,
        lo,
        hi,
    }
}

/// The rotary pendulum's condensed MPC at the design parameters: x_{k+1} = Φx_k + Γu_k at
/// Δ = 10 ms (the exact ZOH of the design's linearisation), cost Σ_{k=1}^{N} x_kᵀQx_k +
/// u_{k−1}ᵀRu_{k−1} with the LQR weights, from x₀ = (θ, α, θ̇, α̇) = (0.6 rad, 0.1 rad, 0, 0);
/// |u| ≤ 3 V and |α_k| ≤ 10°.
fn rotpen_mpc() -> Result<Qp, String> {
    let e = |e: ic_runtime::Error| format!("{e:?}");
    let (a0, b0) = (rotpen::linear_0::A0, rotpen::linear_0::B0);
    let a = Mat::<8>::from_fn(4, 4, |i, j| a0[i][j]).map_err(e)?;
    let b = Mat::<8>::from_fn(4, 1, |i, _| b0[i][0]).map_err(e)?;
    let (phi, gamma) = ic_runtime::expm::zoh(&a, &b, 0.01).map_err(e)?;
    let (q, r) = (rotpen::linear_0::LQR_Q, rotpen::linear_0::LQR_R[0][0]);
    let x0 = [0.6, 0.1, 0.0, 0.0];
    // Free response Φ^k x0 and the impulse responses Φ^{k−1−j} Γ, k = 1..N.
    let mut free = vec![[0.0; 4]; N + 1];
    let mut imp = vec![[0.0; 4]; N + 1]; // Φ^{i} Γ for i = 0..N
    free[0] = x0;
    imp[0] = [
        gamma.at(0, 0),
        gamma.at(1, 0),
        gamma.at(2, 0),
        gamma.at(3, 0),
    ];
    let step = |v: &[f64; 4]| -> [f64; 4] {
        let mut o = [0.0; 4];
        for (i, oi) in o.iter_mut().enumerate() {
            *oi = (0..4).map(|j| phi.at(i, j) * v[j]).sum();
        }
        o
    };
    for k in 1..=N {
        free[k] = step(&free[k - 1]);
        imp[k] = step(&imp[k - 1]);
    }
    // x_k = free[k] + Σ_{j<k} imp[k−1−j] u_j.
    let col = |k: usize, j: usize| if j < k { imp[k - 1 - j] } else { [0.0; 4] };
    let mut h = vec![0.0; N * N];
    let mut f = vec![0.0; N];
    for k in 1..=N {
        for i in 0..N {
            let ci = col(k, i);
            let qci: Vec<f64> = (0..4)
                .map(|p| (0..4).map(|s| q[p][s] * ci[s]).sum())
                .collect();
            f[i] += (0..4).map(|p| qci[p] * free[k][p]).sum::<f64>();
            for j in 0..N {
                let cj = col(k, j);
                h[i * N + j] += (0..4).map(|p| qci[p] * cj[p]).sum::<f64>();
            }
        }
    }
    for i in 0..N {
        h[i * N + i] += r;
    }
    // Rows: u_j (j < N), then α_k (k = 1..N).
    let m = 2 * N;
    let mut am = vec![0.0; m * N];
    let (mut lo, mut hi) = (vec![-3.0; m], vec![3.0; m]);
    let limit = 10f64.to_radians();
    for j in 0..N {
        am[j * N + j] = 1.0;
    }
    for k in 1..=N {
        let row = N + k - 1;
        for j in 0..N {
            am[row * N + j] = col(k, j)[1];
        }
        lo[row] = -limit - free[k][1];
        hi[row] = limit - free[k][1];
    }
    Ok(Qp {
        n: N,
        m,
        h,
        f,
        a: am,
        lo,
        hi,
    })
}

/// The event QP of constrained SMH on the ±3 V rotary pendulum (`models/rotpen_limits.icm`,
/// controller `lim_smh`: |V_m| ≤ 3 V, soft |α| ≤ 10°, 50 ms horizon on a 5 ms grid) at the
/// first event whose plan needs it, in the closed loop with the crate's own model from
/// α = 0.1 rad: the problem the controller solves, exported in textbook form.
fn rotpen_event() -> Result<Qp, String> {
    use icc_gen_rotpen_3v as g;
    let mut ctrl = g::lim_smh::new().map_err(|e| format!("{e:?}"))?;
    let p = g::Params::REALTIME;
    let mut x = g::lim_smh::X_OP;
    x[g::state::ALPHA] += 0.1;
    let (v, r) = (g::lim_smh::design::QP_V, g::lim_smh::design::QP_ROWS);
    let mut found: Option<Qp> = None;
    for k in 0..2000 {
        let t = k as f64 * g::lim_smh::SAMPLE;
        let y = nalgebra::SVector::from(g::h(&x, &g::lim_smh::U_OP, &p));
        let w = nalgebra::SVector::from(g::lim_smh::Y_OP);
        let ic_runtime::bounded::Bounded { inner, limits, qp } = &mut ctrl;
        let report = inner.step_shaped(t, &y, &w, &mut |ctx, held, x_p, z| {
            let z0 = z.to_vec();
            let status = qp.shape(limits, ctx, held, x_p, z);
            if found.is_none() && matches!(status, ic_runtime::constrained::Status::Solved(_)) {
                let mut q = Qp {
                    n: v,
                    m: r,
                    h: vec![0.0; v * v],
                    f: vec![0.0; v],
                    a: vec![0.0; r * v],
                    lo: vec![0.0; r],
                    hi: vec![0.0; r],
                };
                let out = (&mut q.h[..], &mut q.f[..], &mut q.a[..]);
                if qp.export(limits, ctx, held, x_p, &z0, out, (&mut q.lo, &mut q.hi)) {
                    found = Some(q);
                }
            }
        });
        if let Some(q) = found.take() {
            return Ok(q);
        }
        let u: [f64; 1] = report.output.u.into();
        let f = |x: &[f64; 4], u: &[f64; 1]| g::f(x, u, &p);
        let dt = g::lim_smh::SAMPLE / 4.0;
        for _ in 0..4 {
            let k1 = f(&x, &u);
            let add =
                |a: &[f64; 4], b: &[f64; 4], s: f64| core::array::from_fn(|i| a[i] + s * b[i]);
            let k2 = f(&add(&x, &k1, dt / 2.0), &u);
            let k3 = f(&add(&x, &k2, dt / 2.0), &u);
            let k4 = f(&add(&x, &k3, dt), &u);
            x = core::array::from_fn(|i| {
                x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
        }
    }
    Err("no event of the closed loop needed its QP".into())
}

/// The JSON the peers' script reads.
fn problems_json(qps: &[Qp]) -> serde_json::Value {
    let bound = |v: &[f64]| -> Vec<serde_json::Value> {
        v.iter()
            .map(|b| {
                if b.is_finite() {
                    (*b).into()
                } else {
                    serde_json::Value::Null
                }
            })
            .collect()
    };
    let list: Vec<_> = qps
        .iter()
        .map(|q| {
            serde_json::json!({"n": q.n, "m": q.m, "h": q.h, "f": q.f, "a": q.a,
                "lo": bound(&q.lo), "hi": bound(&q.hi)})
        })
        .collect();
    serde_json::json!({ "qps": list })
}

/// Runs the peers' script on `qps`: its JSON, or why it could not run.
fn peers(qps: &[Qp]) -> Result<serde_json::Value, String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/peers");
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let (input, output) = (dir.join("qp_problems.json"), dir.join("qp_peers.json"));
    std::fs::write(&input, problems_json(qps).to_string()).map_err(|e| e.to_string())?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("peers/qp_peers.py");
    let run = Command::new("python3")
        .arg(&script)
        .arg(&input)
        .arg(&output)
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if !run.status.success() {
        return Err(String::from_utf8_lossy(&run.stderr).trim().to_string());
    }
    let text = std::fs::read_to_string(&output).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| e.to_string())
}

/// The problem sets: the rotpen event QP, the rotpen condensed MPC and two random families.
fn problem_sets(quick: bool) -> Result<Vec<(&'static str, Vec<Qp>)>, String> {
    let (event, mpc) = (rotpen_event()?, rotpen_mpc()?);
    let mut rng = Rng(0x1CC0_9E37);
    let count = if quick { 5 } else { 50 };
    let mut random_set = |n, m| (0..count).map(|_| random(&mut rng, n, m)).collect();
    Ok(vec![
        ("rotpen_event", vec![event]),
        ("rotpen_mpc", vec![mpc]),
        ("random_10x30", random_set(10, 30)),
        ("random_20x60", random_set(20, 60)),
    ])
}

/// The comparison: per problem set and peer, the peer's median solve time, icc's over it and
/// the largest solution difference; and icc's iterations over 10,000 random QPs.
pub fn run(quick: bool) -> serde_json::Value {
    let sets = match problem_sets(quick) {
        Ok(sets) => sets,
        Err(e) => return serde_json::json!({ "unavailable": e }),
    };
    let mut out = serde_json::json!({});
    let mut buf = vec![0.0; ic_runtime::qp::solve_work(N)];
    for (name, qps) in &sets {
        let factors: Vec<_> = qps.iter().map(factored).collect();
        let Ok(factors) = factors.into_iter().collect::<Result<Vec<_>, _>>() else {
            out[*name] = serde_json::json!({"unavailable": "a QP did not factor"});
            continue;
        };
        let solved: Vec<_> = qps
            .iter()
            .zip(&factors)
            .map(|(q, f)| icc_solve(q, f, &mut buf))
            .collect();
        let reps = if quick { 3 } else { 201 };
        let mut times: Vec<f64> = qps
            .iter()
            .zip(&factors)
            .map(|(q, f)| icc_time(q, f, reps))
            .collect();
        let all_solved = solved.iter().all(|s| s.1 == Outcome::Solved);
        let first_iterations = solved.first().map(|s| s.2).unwrap_or(0);
        times.sort_by(f64::total_cmp);
        let icc_ns = times[times.len() / 2];
        let mut entry = serde_json::json!({"icc_median_ns": icc_ns, "icc_all_solved": all_solved,
            "icc_iterations_first": first_iterations});
        match peers(qps) {
            Err(e) => entry["peers"] = serde_json::json!({ "unavailable": e }),
            Ok(p) => {
                for (peer, r) in p.as_object().into_iter().flatten() {
                    if r.get("unavailable").is_some() {
                        entry[peer] = r.clone();
                        continue;
                    }
                    let mut t: Vec<f64> = r["solve_ns"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .filter_map(|v| v.as_f64())
                        .collect();
                    t.sort_by(f64::total_cmp);
                    let peer_ns = t.get(t.len() / 2).copied().unwrap_or(f64::NAN);
                    let diff = solved
                        .iter()
                        .zip(r["x"].as_array().into_iter().flatten())
                        .flat_map(|(s, x)| {
                            s.0.iter()
                                .zip(x.as_array().into_iter().flatten())
                                .map(|(a, b)| (a - b.as_f64().unwrap_or(f64::NAN)).abs())
                                .collect::<Vec<_>>()
                        })
                        .fold(0.0, f64::max);
                    entry[peer] = serde_json::json!({"median_ns": peer_ns,
                        "icc_over_peer": icc_ns / peer_ns, "max_abs_difference": diff});
                }
            }
        }
        out[*name] = entry;
    }
    out["random_family"] = iteration_distribution(if quick { 100 } else { 10_000 });
    out
}

/// icc's iterations over `count` random QPs of 4–20 variables and 0–60 rows, cold: min,
/// median, 99th percentile and max, against the bound; and whether every one was solved.
fn iteration_distribution(count: usize) -> serde_json::Value {
    let mut rng = Rng(0x5EED_10C0);
    let mut buf = vec![0.0; ic_runtime::qp::solve_work(N)];
    let (mut iters, mut unsolved) = (Vec::with_capacity(count), 0);
    for k in 0..count {
        let n = 4 + k % 17;
        let m = (k * 7) % 61;
        let q = random(&mut rng, n, m);
        let Ok(f) = factored(&q) else {
            unsolved += 1;
            continue;
        };
        let (_, outcome, it) = icc_solve(&q, &f, &mut buf);
        if outcome != Outcome::Solved {
            unsolved += 1;
        }
        iters.push(it);
    }
    iters.sort_unstable();
    let at = |p: f64| {
        iters
            .get(((iters.len() as f64 - 1.0) * p) as usize)
            .copied()
            .unwrap_or(0)
    };
    serde_json::json!({"qps": count, "not_solved": unsolved, "bound": MAX_ITERATIONS,
        "min": at(0.0), "median": at(0.5), "p99": at(0.99), "max": at(1.0)})
}

/// Prints [`run`]'s result as tables.
pub fn print(r: &serde_json::Value) {
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    println!("\n| QPs | icc median ns | peer | peer median ns | icc / peer | largest difference |");
    println!("|---|---|---|---|---|---|");
    for set in ["rotpen_event", "rotpen_mpc", "random_10x30", "random_20x60"] {
        let e = &r[set];
        let icc = num(&e["icc_median_ns"]);
        if let Some(why) = e.get("peers").and_then(|p| p.get("unavailable")) {
            println!("| {set} | {icc:.0} | peers | unavailable: {why} | | |");
            continue;
        }
        for peer in ["daqp", "osqp", "proxqp"] {
            let p = &e[peer];
            match p.get("unavailable") {
                Some(why) => println!("| {set} | {icc:.0} | {peer} | unavailable: {why} | | |"),
                None => println!(
                    "| {set} | {icc:.0} | {peer} | {:.0} | {:.2}× | {:.1e} |",
                    num(&p["median_ns"]),
                    num(&p["icc_over_peer"]),
                    num(&p["max_abs_difference"])
                ),
            }
        }
    }
    let d = &r["random_family"];
    println!(
        "\nicc's iterations over {} random QPs (bound {}): min {} / median {} / p99 {} / max {}; not solved: {}",
        d["qps"], d["bound"], d["min"], d["median"], d["p99"], d["max"], d["not_solved"]
    );
}
