//! The event QP of constrained intermittent control (`ic_runtime::constrained`) against
//! independent truths: the law's discrete trajectory simulated sample by sample (the rows), the
//! cost summed along that simulation (the metric), a feasible scaled hold and feasible
//! perturbations of the optimum (optimality), and a closed loop where clipping loses the
//! pendulum.

use ic_runtime::constrained::{rows, slacks, work, EventQp, Limit, Status};
use ic_runtime::control::{Held, HoldContext, Intermittent, Matrices, Timing, Trigger};
use ic_runtime::dense::Mat;
use ic_runtime::design::{design, HoldSpec, Problem, SizedProblem};
use ic_runtime::operating::OperatingPoint;
use nalgebra::{SMatrix, SVector};

type Mt = Mat<16>;
const N: usize = 4;
const SAMPLE: f64 = 0.01;
const POINTS: usize = 20;

/// The pendulum on a cart of the Riccati tests (cart position, angle, their rates), both
/// positions measured, with its LQR weights.
fn problem() -> Problem<16> {
    let a = Mt::from_fn(4, 4, |i, j| {
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 97.77, -0.645, -0.325],
            [0.0, 72.15, -0.325, -0.24],
        ][i][j]
    })
    .unwrap();
    let b = Mt::from_fn(4, 1, |i, _| [0.0, 0.0, 268.76, 135.42][i]).unwrap();
    let c = Mt::from_fn(2, 4, |i, j| if i == j { 1.0 } else { 0.0 }).unwrap();
    let q = Mt::from_fn(4, 4, |i, j| if i == j && i < 2 { 1.0 } else { 0.0 }).unwrap();
    let r = Mt::from_fn(1, 1, |_, _| 1.0).unwrap();
    Problem {
        a,
        b,
        c,
        q,
        r,
        hold: HoldSpec::SystemMatched,
        delay: 0.0,
        integrators: 0,
    }
}

type Law = Matrices<N, 1, 2, N>;

/// The law's discrete matrices at `sample`.
fn law(sample: f64) -> Law {
    let pr = problem();
    let d = design(&pr, None).unwrap();
    Matrices::from_design(&d, &pr.a, &pr.b, sample, 0, true).unwrap()
}

/// An operating point away from zero: the cart at 0.3 m (a position is free), u_eq = 0.
fn op() -> OperatingPoint<N, 1, 2> {
    OperatingPoint::new(&[0.3, 0.0, 0.0, 0.0], &[0.0], &[0.3, 0.0])
}

fn context<'a>(
    op: &'a OperatingPoint<N, 1, 2>,
    sp: &'a SizedProblem<N, 1, 2>,
    sample: f64,
) -> HoldContext<'a, N, 1, 2, N> {
    HoldContext {
        op,
        problem: sp,
        w: SVector::zeros(),
        u_base: op.u,
        redesigned: false,
        sample,
    }
}

/// |u| ≤ 0.5 V and, soft, |α| ≤ 0.12 rad.
const LIMITS: [Limit<'static>; 2] = [
    Limit {
        x: &[],
        u: &[1.0],
        offset: 0.0,
        lo: -0.5,
        hi: 0.5,
        soft: 0.0,
    },
    Limit {
        x: &[0.0, 1.0, 0.0, 0.0],
        u: &[],
        offset: 0.0,
        lo: -0.12,
        hi: 0.12,
        soft: 1e4,
    },
];
const V: usize = N + slacks(&LIMITS);
const R: usize = rows(&LIMITS, POINTS);
const K: usize = work(V, R);
type Qp = EventQp<N, N, V, R, K>;

/// The law's trajectory from x_p with the hold started at z, simulated: (u(j), x(j)) for
/// j = 0…J, in deviations.
fn trajectory(m: &Law, x_p: &[f64; N], z: &[f64], points: usize) -> Vec<(f64, [f64; N])> {
    let mut x = SVector::<f64, N>::from_column_slice(x_p);
    let mut h = SVector::<f64, N>::from_column_slice(z);
    let mut out = Vec::new();
    for _ in 0..=points {
        let u = -(m.hold_out * h)[0];
        out.push((u, x.into()));
        x = m.phi * x + m.gamma * u;
        h = m.phi_h * h;
    }
    out
}

/// The cost of the hold's departure δ = z − z₀, summed along its simulated trajectory: Σ h
/// (δxᵀQδx + δu²) + δx_Jᵀ P δx_J.
fn departure_cost(m: &Law, delta: &[f64]) -> f64 {
    let traj = trajectory(m, &[0.0; N], delta, POINTS);
    let mut j = 0.0;
    for (k, (u, x)) in traj.iter().enumerate() {
        let x = SVector::<f64, N>::from(*x);
        if k == POINTS {
            j += (x.transpose() * m.p * x)[0];
        } else {
            j += SAMPLE * (x[0] * x[0] + x[1] * x[1] + u * u);
        }
    }
    j
}

/// The QP's hold for x_p: (z, status).
fn shaped(qp: &mut Qp, m: &Law, x_p: &[f64; N]) -> ([f64; N], Status) {
    let (op, sp) = (op(), SizedProblem::from_problem(&problem()));
    let xp = SVector::from(*x_p);
    let mut z: [f64; N] = (m.k_h * xp).into();
    let status = qp.shape(
        &LIMITS,
        &context(&op, &sp, SAMPLE),
        Held::<N, 1, 2, N, 1>::Intermittent(m),
        &xp,
        &mut z,
    );
    (z, status)
}

#[test]
fn an_inactive_limit_changes_nothing_bit_for_bit() {
    let m = law(SAMPLE);
    let mut qp = Qp::new(POINTS, 1);
    for x_p in [[0.01, 0.002, -0.01, 0.003], [-0.02, -0.001, 0.0, 0.0]] {
        let (z, status) = shaped(&mut qp, &m, &x_p);
        assert_eq!(status, Status::Inactive, "{:?}", qp.build_error);
        let z0: [f64; N] = (m.k_h * SVector::from(x_p)).into();
        assert_eq!(z.map(f64::to_bits), z0.map(f64::to_bits));
    }
    assert_eq!(qp.counts.solves, 0);
}

#[test]
fn the_shaped_hold_meets_the_input_limit_at_every_sample_the_law_runs() {
    let m = law(SAMPLE);
    let mut qp = Qp::new(POINTS, 1);
    let x_p = [0.0, 0.1, 0.0, 0.0];
    let z0: [f64; N] = (m.k_h * SVector::from(x_p)).into();
    let free = trajectory(&m, &x_p, &z0, POINTS);
    assert!(
        free.iter().any(|(u, _)| u.abs() > 0.5),
        "the law's own hold is within the limit"
    );
    let (z, status) = shaped(&mut qp, &m, &x_p);
    assert!(matches!(status, Status::Solved(_)), "{status:?}");
    for (j, (u, _)) in trajectory(&m, &x_p, &z, POINTS).iter().enumerate() {
        assert!(u.abs() <= 0.5 + 1e-9, "u({j}) = {u}");
    }
}

#[test]
fn the_optimum_costs_no_more_than_a_scaled_hold_or_any_feasible_neighbour() {
    let m = law(SAMPLE);
    let mut qp = Qp::new(POINTS, 1);
    // α within its soft limit all along, so the slack is zero and the cost is the hold's.
    let x_p = [0.0, 0.08, 0.0, 0.0];
    let z0: [f64; N] = (m.k_h * SVector::from(x_p)).into();
    let (z, status) = shaped(&mut qp, &m, &x_p);
    assert!(matches!(status, Status::Solved(_)), "{status:?}");
    let feasible = |z: &[f64; N]| {
        trajectory(&m, &x_p, z, POINTS)
            .iter()
            .all(|(u, x)| u.abs() <= 0.5 + 1e-9 && x[1].abs() <= 0.12 + 1e-9)
    };
    assert!(feasible(&z));
    let cost =
        |z: &[f64; N]| departure_cost(&m, &core::array::from_fn::<f64, N, _>(|i| z[i] - z0[i]));
    let peak = trajectory(&m, &x_p, &z0, POINTS)
        .iter()
        .map(|(u, _)| u.abs())
        .fold(0.0, f64::max);
    let scaled = z0.map(|v| v * 0.5 / peak);
    assert!(feasible(&scaled));
    assert!(
        cost(&z) < cost(&scaled),
        "{} against the scaled hold's {}",
        cost(&z),
        cost(&scaled)
    );
    // Feasible neighbours (a fixed pseudo-random set) never cost less.
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut tried = 0;
    for _ in 0..2000 {
        let scale = 1e-3 * z.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        let n: [f64; N] = core::array::from_fn(|i| z[i] + scale * next());
        if feasible(&n) {
            tried += 1;
            assert!(
                cost(&n) >= cost(&z) * (1.0 - 1e-9),
                "a neighbour costs less"
            );
        }
    }
    assert!(tried > 10, "only {tried} feasible neighbours");
}

#[test]
fn an_infeasible_hard_state_limit_falls_back_to_the_input_limits_and_a_soft_one_is_solved() {
    const HARD: [Limit<'static>; 2] = [
        LIMITS[0],
        Limit {
            x: &[0.0, 1.0, 0.0, 0.0],
            u: &[],
            offset: 0.0,
            lo: -0.05,
            hi: 0.05,
            soft: 0.0,
        },
    ];
    const RH: usize = rows(&HARD, POINTS);
    const KH: usize = work(N, RH);
    let m = law(SAMPLE);
    let (op, sp) = (op(), SizedProblem::from_problem(&problem()));
    // α is already 0.1 at the event: no hold can bring α(0) within 0.05.
    let x_p = SVector::from([0.0, 0.1, 0.0, 0.0]);
    let mut hard = EventQp::<N, N, N, RH, KH>::new(POINTS, 1);
    let mut z: [f64; N] = (m.k_h * x_p).into();
    let status = hard.shape(
        &HARD,
        &context(&op, &sp, SAMPLE),
        Held::<N, 1, 2, N, 1>::Intermittent(&m),
        &x_p,
        &mut z,
    );
    assert_eq!(status, Status::Infeasible);
    for (j, (u, _)) in trajectory(&m, &x_p.into(), &z, POINTS).iter().enumerate() {
        assert!(u.abs() <= 0.5 + 1e-9, "the fallback's u({j}) = {u}");
    }
    let mut soft = Qp::new(POINTS, 1);
    let (_, status) = shaped(&mut soft, &m, &[0.0, 0.1, 0.0, 0.0]);
    assert!(matches!(status, Status::Solved(_)), "{status:?}");
}

/// Limits in absolute terms: the cart's position is limited to [0.25, 0.35] m about an
/// operating point at 0.3 m: a deviation of −0.01 m whose trajectory stays within it needs no
/// QP (read as deviations, the limits would exclude the operating point itself); one of −0.06
/// m is beyond it at the event.
#[test]
fn limits_are_absolute_about_a_non_zero_operating_point() {
    const CART: [Limit<'static>; 1] = [Limit {
        x: &[1.0, 0.0, 0.0, 0.0],
        u: &[],
        offset: 0.0,
        lo: 0.25,
        hi: 0.35,
        soft: 0.0,
    }];
    const RC: usize = rows(&CART, POINTS);
    const KC: usize = work(N, RC);
    let m = law(SAMPLE);
    let (op, sp) = (op(), SizedProblem::from_problem(&problem()));
    let mut qp = EventQp::<N, N, N, RC, KC>::new(POINTS, 1);
    let mut run = |x: [f64; N]| {
        let x_p = SVector::from(x);
        let mut z: [f64; N] = (m.k_h * x_p).into();
        qp.shape(
            &CART,
            &context(&op, &sp, SAMPLE),
            Held::<N, 1, 2, N, 1>::Intermittent(&m),
            &x_p,
            &mut z,
        )
    };
    let small = [-0.01, 0.0, 0.0, 0.0];
    let z0: Vec<f64> = (m.k_h * SVector::from(small)).iter().copied().collect();
    let within = trajectory(&m, &small, &z0, POINTS)
        .iter()
        .all(|(_, x)| (0.25..=0.35).contains(&(0.3 + x[0])));
    assert!(within, "the law's own trajectory leaves the limits");
    assert_eq!(run(small), Status::Inactive);
    assert_eq!(run([-0.06, 0.0, 0.0, 0.0]), Status::Infeasible);
}

/// The linearised pendulum on a cart under clock-driven intermittent control with the
/// system-matched hold (an event every 100 ms at a 1 ms sample), from α = 0.1 rad with
/// |u| ≤ 0.1 on a 400 ms horizon: the law's hold with its command clipped loses the pendulum
/// (|α| passes 1 rad within 3 s); the same law with its hold shaped by the event QP
/// (`Intermittent::step_shaped`, as a loop with limits runs it) keeps it up and meets the
/// limit at every sample. The plant is the exact ZOH of (A, B).
#[test]
fn where_clipping_loses_the_pendulum_the_event_qp_keeps_it_up() {
    const SLOW: [Limit<'static>; 1] = [Limit {
        x: &[],
        u: &[1.0],
        offset: 0.0,
        lo: -0.1,
        hi: 0.1,
        soft: 0.0,
    }];
    const J: usize = 400;
    const RS: usize = rows(&SLOW, J);
    const KS: usize = work(N, RS);
    let dt = 0.001;
    let m = law(dt);
    let (op, sp) = (op(), SizedProblem::from_problem(&problem()));
    let timing = Timing {
        sample: dt,
        min_steps: 100,
        threshold: 0.0,
        delay_steps: 0,
        sampling_delay_steps: 0,
        trigger: Trigger::PredictionError,
    };
    let run = |constrained: bool| -> (bool, f64, u64) {
        let mut ic = Intermittent::<N, 1, 2, N, 1>::new(m, timing, SMatrix::identity()).unwrap();
        let mut qp = Box::new(EventQp::<N, N, N, RS, KS>::new(J, 1));
        let mut x = SVector::<f64, N>::from([0.0, 0.1, 0.0, 0.0]);
        let mut peak: f64 = 0.0;
        for _ in 0..3000 {
            let ctx = context(&op, &sp, dt);
            let out = if constrained {
                ic.step_shaped(
                    &x,
                    &SVector::zeros(),
                    ic.would_trigger(&x, &SVector::zeros()),
                    &mut |held, x_p, z| {
                        qp.shape(&SLOW, &ctx, held, x_p, z);
                    },
                )
            } else {
                ic.step(&x, &SVector::zeros())
            };
            let u = if constrained {
                out.u[0]
            } else {
                out.u[0].clamp(-0.1, 0.1)
            };
            peak = peak.max(u.abs());
            x = m.phi * x + m.gamma * u;
            if x[1].abs() > 1.0 {
                return (false, peak, qp.counts.solves);
            }
        }
        (x[1].abs() < 1e-3, peak, qp.counts.solves)
    };
    let (clipped_up, _, _) = run(false);
    let (constrained_up, peak, solves) = run(true);
    assert!(
        !clipped_up,
        "clipping keeps the pendulum up: not the case this test is about"
    );
    assert!(constrained_up, "the event QP loses the pendulum");
    assert!(peak <= 0.1 + 1e-9, "the command reaches {peak}");
    assert!(solves > 0 && solves <= 30, "{solves} solves in 30 events");
}

/// The event of `the_shaped_hold_meets_the_input_limit_at_every_sample_the_law_runs` in one
/// precision of the runtime: the shaped hold z and the status.
macro_rules! event_in {
    ($($rt:ident)::+, $real:ty) => {{
        use $($rt)::+ as rt;
        type Mr = rt::dense::Mat<16>;
        let pr = problem();
        let cast = |m: &Mt| Mr::from_fn(m.rows(), m.cols(), |i, j| m.at(i, j) as $real).unwrap();
        let p = rt::design::Problem {
            a: cast(&pr.a),
            b: cast(&pr.b),
            c: cast(&pr.c),
            q: cast(&pr.q),
            r: cast(&pr.r),
            hold: rt::design::HoldSpec::SystemMatched,
            delay: 0.0,
            integrators: 0,
        };
        let d = rt::design::design(&p, None).unwrap();
        let m: rt::control::Matrices<N, 1, 2, N> =
            rt::control::Matrices::from_design(&d, &p.a, &p.b, SAMPLE as $real, 0, true).unwrap();
        let op = rt::operating::OperatingPoint::<N, 1, 2>::new(&[0.3, 0.0, 0.0, 0.0], &[0.0], &[0.3, 0.0]);
        let sp = rt::design::SizedProblem::from_problem(&p);
        let ctx = rt::control::HoldContext {
            op: &op,
            problem: &sp,
            w: nalgebra::SVector::zeros(),
            u_base: op.u,
            redesigned: false,
            sample: SAMPLE as $real,
        };
        const L2: [rt::constrained::Limit<'static>; 1] = [rt::constrained::Limit {
            x: &[],
            u: &[1.0],
            offset: 0.0,
            lo: -0.5,
            hi: 0.5,
            soft: 0.0,
        }];
        const R2: usize = rt::constrained::rows(&L2, POINTS);
        const K2: usize = rt::constrained::work(N, R2);
        let mut qp = rt::constrained::EventQp::<N, N, N, R2, K2>::new(POINTS, 1);
        let x_p = nalgebra::SVector::<$real, N>::from([0.0, 0.1, 0.0, 0.0]);
        let mut z: [$real; N] = (m.k_h * x_p).into();
        let status = qp.shape(&L2, &ctx, rt::control::Held::<N, 1, 2, N, 1>::Intermittent(&m), &x_p, &mut z);
        (z.map(f64::from), matches!(status, rt::constrained::Status::Solved(_)))
    }};
}

#[test]
fn the_event_qp_in_f32_plans_the_commands_of_f64_and_meets_the_limit() {
    let (z64, solved64) = event_in!(ic_runtime, f64);
    let (z32, solved32) = event_in!(ic_runtime::f32, f32);
    assert!(solved64 && solved32);
    // The plans' costs, not z: along directions the horizon barely sees, rounding moves z
    // between the precisions while the plans cost the same.
    let m = law(SAMPLE);
    let z0: [f64; N] = (m.k_h * SVector::from([0.0, 0.1, 0.0, 0.0])).into();
    let cost =
        |z: &[f64; N]| departure_cost(&m, &core::array::from_fn::<f64, N, _>(|i| z[i] - z0[i]));
    let (c64, c32) = (cost(&z64), cost(&z32));
    assert!(
        (c32 - c64).abs() <= 1e-2 * c64,
        "the f32 plan costs {c32}, the f64 one {c64}"
    );
    // The f32 hold, run by the f64 law, meets the limit to f32's accuracy.
    for (j, (u, _)) in trajectory(&law(SAMPLE), &[0.0, 0.1, 0.0, 0.0], &z32, POINTS)
        .iter()
        .enumerate()
    {
        assert!(u.abs() <= 0.5 * (1.0 + 1e-3), "u({j}) = {u}");
    }
}
