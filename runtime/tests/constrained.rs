//! The event QP of constrained intermittent control (`ic_runtime::constrained`) against
//! independent truths: its unconstrained minimiser is the estimate itself (LQR optimality), its
//! constraint rows are the hold's trajectory as the block exponential integrates it, and a
//! constrained optimum is feasible and costs no more than a feasible scaled hold.

use ic_runtime::care::care;
use ic_runtime::constrained::{build, build_work, rows, Constraints, EventQp, HoldDesign};
use ic_runtime::dense::Mat;
use ic_runtime::qp::{factor, solve, Factors, Options, Outcome, Working};
use ic_runtime::view::{MatMut, MatRef, Work};

type M = Mat<16>;
const N: usize = 4;
const POINTS: usize = 20;
const STEP: f64 = 0.01;

/// The pendulum on a cart of the Riccati tests, its LQR weights, and its LQR solution.
fn pendulum() -> (M, M, M, M, M, M) {
    let a = M::from_fn(4, 4, |i, j| {
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 97.77, -0.645, -0.325],
            [0.0, 72.15, -0.325, -0.24],
        ][i][j]
    })
    .unwrap();
    let b = M::from_fn(4, 1, |i, _| [0.0, 0.0, 268.76, 135.42][i]).unwrap();
    let q = M::from_fn(4, 4, |i, j| if i == j && i < 2 { 1.0 } else { 0.0 }).unwrap();
    let r = M::from_fn(1, 1, |_, _| 1.0).unwrap();
    let lqr = care(&a, &b, &q, &r).unwrap();
    (a, b, q, r, lqr.p, lqr.k)
}

/// The built QP's storage.
struct Built {
    h: Vec<f64>,
    w_hx: Vec<f64>,
    a: Vec<f64>,
    offset: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Built {
    fn view(&self) -> EventQp<'_> {
        let total = self.lo.len();
        EventQp {
            h: MatRef::new(N, N, N, &self.h).unwrap(),
            w_hx: MatRef::new(N, N, N, &self.w_hx).unwrap(),
            a: MatRef::new(total, N, N, &self.a).unwrap(),
            offset: MatRef::new(total, N, N, &self.offset).unwrap(),
            lo: &self.lo,
            hi: &self.hi,
        }
    }
}

/// The event QP with |u| ≤ `u_max` and, if given, |α| ≤ `alpha_max`, on the tests' grid.
fn built(u_max: f64, alpha_max: Option<f64>) -> Built {
    built_with(u_max, alpha_max, (POINTS, STEP))
}

/// The same on a grid of `points` steps of `step`.
fn built_with(u_max: f64, alpha_max: Option<f64>, (points, step): (usize, f64)) -> Built {
    let (a, b, q, r, p, k) = pendulum();
    let c_rows: Vec<f64> = match alpha_max {
        Some(_) => vec![0.0, 1.0, 0.0, 0.0],
        None => vec![],
    };
    let c = c_rows.len() / N;
    let total = rows(1, c, points);
    let mut out = Built {
        h: vec![0.0; N * N],
        w_hx: vec![0.0; N * N],
        a: vec![0.0; total * N],
        offset: vec![0.0; total * N],
        lo: vec![0.0; total],
        hi: vec![0.0; total],
    };
    let (ylo, yhi) = match alpha_max {
        Some(v) => (vec![-v], vec![v]),
        None => (vec![], vec![]),
    };
    let constraints = Constraints {
        step,
        points,
        u: (&[-u_max], &[u_max]),
        c: MatRef::new(c, N, N, &c_rows).unwrap(),
        y: (&ylo, &yhi),
    };
    let design = HoldDesign {
        a: a.view(),
        b: b.view(),
        k: k.view(),
        p: p.view(),
        q: q.view(),
        r: r.view(),
    };
    let mut buf = vec![0.0; build_work(N)];
    build(
        design,
        constraints,
        (
            &mut MatMut::new(N, N, N, &mut out.h).unwrap(),
            &mut MatMut::new(N, N, N, &mut out.w_hx).unwrap(),
            &mut MatMut::new(total, N, N, &mut out.a).unwrap(),
            &mut MatMut::new(total, N, N, &mut out.offset).unwrap(),
            &mut out.lo,
            &mut out.hi,
        ),
        Work::new(&mut buf),
    )
    .unwrap();
    out
}

/// The event's η by the QP: (η, whether x̂ needed no QP, outcome).
fn event(qp: &Built, x_hat: &[f64; N]) -> ([f64; N], bool, Outcome) {
    event_of(qp, x_hat, qp.lo.len())
}

/// [`event`] for a QP of `total` rows (the QP is solved even when x̂ needs none).
fn event_of(qp: &Built, x_hat: &[f64; N], total: usize) -> ([f64; N], bool, Outcome) {
    let v = qp.view();
    let (mut f, mut lo, mut hi) = (vec![0.0; N], vec![0.0; total], vec![0.0; total]);
    let free = v.data(x_hat, &mut f, (&mut lo, &mut hi), 1e-12).unwrap();
    let (mut r_inv, mut u) = (vec![0.0; N * N], vec![0.0; total * N]);
    let mut buf = vec![0.0; 1000];
    factor(
        v.h,
        v.a,
        &mut MatMut::new(N, N, N, &mut r_inv).unwrap(),
        &mut MatMut::new(total, N, N, &mut u).unwrap(),
        Work::new(&mut buf),
    )
    .unwrap();
    let factors = Factors {
        r_inv: MatRef::new(N, N, N, &r_inv).unwrap(),
        u: MatRef::new(total, N, N, &u).unwrap(),
    };
    let mut eta = [0.0; N];
    let options = Options {
        feasibility: 1e-10,
        max_iterations: 200,
    };
    let mut ws = Working::<N>::default();
    let (outcome, _) = solve(
        factors,
        &f,
        (&lo, &hi),
        &mut eta,
        &mut ws,
        options,
        Work::new(&mut buf),
    )
    .unwrap();
    (eta, free, outcome)
}

#[test]
fn without_constraints_the_event_qp_is_minimised_by_the_estimate() {
    let qp = built(f64::INFINITY, None);
    for x_hat in [
        [0.1, 0.05, -0.2, 0.3],
        [-0.4, 0.01, 0.5, -0.1],
        [0.0, -0.08, 0.0, 0.0],
    ] {
        let (eta, free, outcome) = event(&qp, &x_hat);
        assert!(free && outcome == Outcome::Solved);
        let scale = x_hat.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for i in 0..N {
            assert!(
                (eta[i] - x_hat[i]).abs() <= 1e-7 * scale,
                "{i}: {} against {}",
                eta[i],
                x_hat[i]
            );
        }
    }
}

#[test]
fn the_rows_are_the_trajectory_of_plant_and_hold() {
    let qp = built(10.0, Some(0.2));
    let (a, b, _, _, _, k) = pendulum();
    let bk = b.mul(&k).unwrap();
    let f = M::from_fn(8, 8, |i, j| match (i < N, j < N) {
        (true, true) => a.at(i, j),
        (true, false) => -bk.at(i, j - N),
        (false, false) => a.at(i - N, j - N) - bk.at(i - N, j - N),
        (false, true) => 0.0,
    })
    .unwrap();
    let (x_hat, eta) = ([0.1, 0.05, -0.2, 0.3], [0.08, 0.02, -0.1, 0.25]);
    let v = qp.view();
    for j in [0, 7, POINTS] {
        let e = ic_runtime::expm::expm(&f.scale(STEP * j as f64)).unwrap();
        let xi: Vec<f64> = (0..8)
            .map(|r| {
                (0..8)
                    .map(|s| e.at(r, s) * if s < N { x_hat[s] } else { eta[s - N] })
                    .sum()
            })
            .collect();
        let u: f64 = -(0..N).map(|s| k.at(0, s) * xi[N + s]).sum::<f64>();
        let row_u: f64 = (0..N).map(|s| v.a.at(2 * j, s) * eta[s]).sum();
        assert!(
            (row_u - u).abs() <= 1e-9 * (1.0 + u.abs()),
            "u at {j}: {row_u} against {u}"
        );
        let alpha = xi[1];
        let row_y: f64 = (0..N)
            .map(|s| v.a.at(2 * j + 1, s) * eta[s] + v.offset.at(2 * j + 1, s) * x_hat[s])
            .sum();
        assert!(
            (row_y - alpha).abs() <= 1e-9 * (1.0 + alpha.abs()),
            "α at {j}: {row_y} against {alpha}"
        );
    }
}

#[test]
fn a_binding_input_limit_is_met_at_the_least_cost() {
    let u_max = 0.5;
    let qp = built(u_max, None);
    let x_hat = [0.0, 0.1, 0.0, 0.0];
    let (eta, free, outcome) = event(&qp, &x_hat);
    assert!(!free, "the unconstrained hold exceeds the limit");
    assert_eq!(outcome, Outcome::Solved);
    let v = qp.view();
    let u_at = |e: &[f64; N], j: usize| (0..N).map(|s| v.a.at(j, s) * e[s]).sum::<f64>();
    for j in 0..=POINTS {
        assert!(
            u_at(&eta, j).abs() <= u_max + 1e-9,
            "u({j}) = {}",
            u_at(&eta, j)
        );
    }
    // The estimate's hold scaled down until it meets the limit is feasible: the optimum costs
    // no more; the unconstrained hold (infeasible) costs no more than the optimum.
    let peak = (0..=POINTS)
        .map(|j| u_at(&x_hat, j).abs())
        .fold(0.0, f64::max);
    let scaled = x_hat.map(|x| x * u_max / peak);
    let mut f = vec![0.0; N];
    let total = qp.lo.len();
    let (mut lo, mut hi) = (vec![0.0; total], vec![0.0; total]);
    v.data(&x_hat, &mut f, (&mut lo, &mut hi), 0.0).unwrap();
    let (j_opt, j_scaled, j_free) = (v.cost(&eta, &f), v.cost(&scaled, &f), v.cost(&x_hat, &f));
    assert!(
        j_opt <= j_scaled + 1e-12 * j_scaled.abs(),
        "{j_opt} against the scaled hold's {j_scaled}"
    );
    assert!(
        j_free <= j_opt + 1e-12 * j_opt.abs(),
        "{j_free} against {j_opt}"
    );
    assert!(j_opt < j_scaled, "the QP improves on scaling");
}

#[test]
fn a_small_estimate_needs_no_qp() {
    let qp = built(0.5, Some(0.2));
    let (_, free, _) = event(&qp, &[0.0, 0.001, 0.0, 0.0]);
    assert!(free, "a small deviation satisfies every row as it is");
}

/// The linearised pendulum on a cart under intermittent control with the system-matched hold,
/// events every 100 ms, from α = 0.1 rad with |u| ≤ 0.1 on a 400 ms horizon gridded at the 1 ms
/// sample: the hold starting from the estimate with its command clipped loses the pendulum (|α|
/// passes 1 rad within 3 s), the hold starting from the event QP's η keeps it up and meets the
/// limit at every sample. The plant is the
/// exact ZOH of (A, B) at 1 ms, an independent integration of the same equations.
#[test]
fn where_clipping_loses_the_pendulum_the_event_qp_keeps_it_up() {
    let (u_max, points, step) = (0.1, 400, 0.001);
    let (a, b, _, _, _, k) = pendulum();
    let total = rows(1, 0, points);
    let qp = built_with(u_max, None, (points, step));
    let dt = 0.001;
    let (phi, gamma) = ic_runtime::expm::zoh(&a, &b, dt).unwrap();
    let phi_h = ic_runtime::expm::expm(&a.sub(&b.mul(&k).unwrap()).unwrap().scale(dt)).unwrap();
    let run = |constrained: bool| -> (bool, f64) {
        let (mut x, mut xh) = ([0.0, 0.1, 0.0, 0.0], [0.0; N]);
        let mut peak: f64 = 0.0;
        for t in 0..3000 {
            if t % 100 == 0 {
                xh = x;
                if constrained {
                    let (eta, free, outcome) = event_of(&qp, &x, total);
                    assert!(free || outcome == Outcome::Solved, "{outcome:?}");
                    if !free {
                        xh = eta;
                    }
                }
            }
            let u = -(0..N).map(|s| k.at(0, s) * xh[s]).sum::<f64>();
            let u = if constrained {
                u
            } else {
                u.clamp(-u_max, u_max)
            };
            peak = peak.max(u.abs());
            let next = |m: &M, v: &[f64; N]| -> [f64; N] {
                core::array::from_fn(|i| (0..N).map(|j| m.at(i, j) * v[j]).sum::<f64>())
            };
            let xn = next(&phi, &x);
            x = core::array::from_fn(|i| xn[i] + gamma.at(i, 0) * u);
            xh = next(&phi_h, &xh);
            if x[1].abs() > 1.0 {
                return (false, peak);
            }
        }
        (x[1].abs() < 1e-3, peak)
    };
    let (clipped_up, _) = run(false);
    let (constrained_up, peak) = run(true);
    assert!(
        !clipped_up,
        "clipping keeps the pendulum up: not the case this test is about"
    );
    assert!(constrained_up, "the event QP loses the pendulum");
    assert!(peak <= u_max + 1e-9, "the command reaches {peak}");
}
