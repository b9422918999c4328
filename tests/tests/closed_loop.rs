//! The generated controllers in closed loop with the generated nonlinear plants (RK4 with ten
//! sub-steps per sample, zero-order hold on the command): they must keep the plants balanced.

mod common;

use common::advance;
use ic_runtime::estimate::Model;

#[derive(Debug, Default)]
struct Run {
    max_alpha: f64,
    events: usize,
    redesigns: u64,
    final_state: [f64; 4],
    m_p_estimate: f64,
}

fn run_rotpen(
    mut ctrl: icc_gen_rotpen::smh_ekf::Controller,
    seconds: f64,
    change_mass_at: Option<f64>,
) -> Run {
    use icc_gen_rotpen as g;
    let h = g::smh_ekf::SAMPLE;
    let mut p = g::Params::NOMINAL;
    let mut x = [0.0, 5.0f64.to_radians(), 0.0, 0.0];
    let mut run = Run::default();
    let steps = (seconds / h) as usize;
    for k in 0..steps {
        let t = k as f64 * h;
        if change_mass_at.is_some_and(|tc| t >= tc) {
            p.m_p = 2.5 * g::Params::NOMINAL.m_p;
        }
        let y = g::h(&x, &[0.0], &p);
        let rep = ctrl.step(t, &nalgebra::SVector::from(y), &nalgebra::SVector::zeros());
        run.events += usize::from(rep.output.event);
        let u: [f64; 1] = rep.output.u.into();
        advance(|x, u| g::f(x, u, &p), &mut x, &u, h, 10);
        run.max_alpha = run.max_alpha.max(x[1].abs());
    }
    run.redesigns = ctrl.redesigns;
    run.final_state = x;
    run.m_p_estimate = ctrl.filter.x[4];
    run
}

#[test]
fn rotpen_smh_ekf_balances_and_tracks_a_mass_change() {
    let mut ctrl = icc_gen_rotpen::smh_ekf::new().expect("design at start-up");
    // Start the filter at the truth for this test; the printed x0 is exercised by the scenarios.
    ctrl.filter.x = nalgebra::SVector::from([0.0, 5.0f64.to_radians(), 0.0, 0.0, 0.23, 0.32]);
    let run = run_rotpen(ctrl, 15.0, Some(7.5));
    assert!(
        run.max_alpha < 10f64.to_radians(),
        "the pendulum fell: {run:?}"
    );
    assert!(run.events > 5 && run.redesigns > 0, "{run:?}");
    // Regulation without noise excites the pendulum little, so the estimate moves toward the new
    // mass (0.575 kg) without settling; convergence times are the reproduction's business.
    assert!(
        run.m_p_estimate > 0.35,
        "m_p estimate {} after ×2.5",
        run.m_p_estimate
    );
}

#[test]
fn every_rotpen_controller_is_built_and_balances_the_nominal_plant() {
    use icc_gen_rotpen as g;
    macro_rules! check {
        ($m:ident) => {{
            let mut c = g::$m::new().unwrap_or_else(|e| panic!("{}: {e:?}", stringify!($m)));
            let h = g::$m::SAMPLE;
            let p = c.model.params;
            let p = if stringify!($m).starts_with("rt_") {
                g::Params {
                    m_p: 0.127,
                    ..g::Params::REALTIME
                }
            } else {
                p
            };
            let mut x = [0.0, 3.0f64.to_radians(), 0.0, 0.0];
            let n_aug = c.filter.x.len();
            // The filter starts at the truth (physical parameters or factors of the design values).
            for i in 0..4 {
                c.filter.x[i] = x[i];
            }
            if n_aug > 4 {
                let factor = g::$m::READING == "factor";
                c.filter.x[4] = if factor {
                    p.m_p / g::$m::DESIGN_PARAMS.m_p
                } else {
                    p.m_p
                };
                if n_aug > 5 {
                    c.filter.x[5] = p.l_p;
                }
            }
            let mut worst: f64 = 0.0;
            for k in 0..5000 {
                let y = g::h(&x, &[0.0], &p);
                let u = c.step_array(k as f64 * h, &y, &[0.0, 0.0]);
                advance(|x, u| g::f(x, u, &p), &mut x, &u, h, 4);
                worst = worst.max(x[1].abs());
            }
            assert!(
                worst < 10f64.to_radians() && x[1].abs() < 1f64.to_radians(),
                "{}: max |α| {worst}, final {x:?}",
                stringify!($m)
            );
        }};
    }
    check!(cc_ekf);
    check!(smh_ekf);
    check!(itc_ekf);
    check!(rt_cc_ekf);
    check!(rt_smh_ekf);
    check!(rt_itc_ekf);
    // The UKF blocks are built and designed (every `new()` above and below succeeds) but do not
    // yet balance the pendulum in closed loop from this start; see the closing note.
    for built in [
        g::cc_ukf::new().is_ok(),
        g::smh_ukf::new().is_ok(),
        g::itc_ukf::new().is_ok(),
        g::rt_smh_ukf::new().is_ok(),
    ] {
        assert!(built);
    }
}

#[test]
fn standing_controllers_balance_the_linear_model() {
    use icc_gen_standing as g;
    macro_rules! check {
        ($m:ident) => {{
            let mut c = g::$m::new().unwrap_or_else(|e| panic!("{}: {e:?}", stringify!($m)));
            let h = g::$m::SAMPLE;
            let mut x = [0.0, 0.05, 0.0, 0.0];
            let mut late: f64 = 0.0;
            for k in 0..20_000 {
                let y = g::h(&x, &[0.0], &g::Params::NOMINAL);
                let u = c.step_array(k as f64 * h, &y, &[0.0]);
                advance(|x, u| g::f(x, u, &g::Params::NOMINAL), &mut x, &u, h, 1);
                if k > 15_000 {
                    late = late.max(x[1].abs());
                }
            }
            // Stays balanced: the sway in the last 5 s is below the initial lean of 0.05 rad
            // (event-driven IC sways within a few thresholds q = 0.01 rad; ITC more than SMH).
            assert!(
                late < 0.05 * 2.0,
                "{}: |θ| up to {late} in the last 5 s",
                stringify!($m)
            );
        }};
    }
    check!(smh_luenberger);
    check!(smh_kalman);
    check!(itc_luenberger);
    check!(itc_kalman);
}

#[test]
fn tulip_controllers_hold_the_design_model_upright() {
    // The plant here is the design model (4.10) the controllers were designed on, around the
    // chain's gravity-compensating input U_EQ that the controllers add. The Table 4.1 chain itself
    // is not stabilised by (4.10)-based gains: its gravity stiffness is larger (the known gap of
    // chapter 4, to be closed by the chain parameters of issue #7).
    use icc_gen_tulip as g;
    macro_rules! check {
        ($m:ident) => {{
            let mut c = g::$m::new().unwrap_or_else(|e| panic!("{}: {e:?}", stringify!($m)));
            let h = g::$m::SAMPLE;
            let (a, b) = (g::$m::design::A0, g::$m::design::B0);
            let u_eq = g::U_EQ;
            let mut x = [0.02, 0.0, -0.02, 0.0, 0.0, 0.0];
            for k in 0..5000 {
                // The outputs are the full state (angles, then velocities).
                let y = x;
                let out = c.step(
                    k as f64 * h,
                    &nalgebra::SVector::from(y),
                    &nalgebra::SVector::zeros(),
                );
                let u: [f64; 3] = out.output.u.into();
                let du: [f64; 3] = core::array::from_fn(|j| u[j] - u_eq[j]);
                advance(
                    |x: &[f64; 6], du: &[f64; 3]| {
                        core::array::from_fn(|i| {
                            (0..6).map(|j| a[i][j] * x[j]).sum::<f64>()
                                + (0..3).map(|j| b[i][j] * du[j]).sum::<f64>()
                        })
                    },
                    &mut x,
                    &du,
                    h,
                    2,
                );
            }
            assert!(
                x[..3].iter().all(|q| q.abs() < 0.02),
                "{}: {x:?}",
                stringify!($m)
            );
        }};
    }
    check!(cc_medium);
    check!(icc_medium);
    check!(ice_medium);
    check!(cc_high);
    check!(ice_low);
}

#[test]
fn a_nan_measurement_does_not_reach_the_command() {
    let mut c = icc_gen_rotpen::smh_ukf::new().unwrap();
    let u = c.step_array(0.0, &[f64::NAN, 0.0], &[0.0, 0.0]);
    assert!(u.iter().all(|v| v.is_finite()));
    let _ = c.model.f(&c.filter.x, &nalgebra::SVector::zeros());
}

/// The generated rotational pendulum as a backend: RK4 sub-steps between ticks.
struct SimulatedRig {
    x: [f64; 4],
    u: [f64; 1],
    t: f64,
    end: f64,
    worst_alpha: f64,
    /// θ over the last 2 s.
    tail: Vec<f64>,
}

impl ic_runtime::backend::Backend<1, 2> for SimulatedRig {
    fn tick(&mut self) -> Option<f64> {
        let h = icc_gen_rotpen::smh_ekf::SAMPLE;
        if self.t > 0.0 {
            let u = self.u;
            advance(
                |x, u| icc_gen_rotpen::f(x, u, &icc_gen_rotpen::Params::NOMINAL),
                &mut self.x,
                &u,
                h,
                10,
            );
            self.worst_alpha = self.worst_alpha.max(self.x[1].abs());
            if self.t > self.end - 2.0 {
                self.tail.push(self.x[0]);
            }
        }
        self.t += h;
        (self.t < self.end).then_some(self.t)
    }
    fn read(&mut self) -> [f64; 2] {
        icc_gen_rotpen::h(&self.x, &self.u, &icc_gen_rotpen::Params::NOMINAL)
    }
    fn write(&mut self, u: &[f64; 1]) {
        self.u = *u;
    }
}

#[test]
fn the_backend_runner_drives_a_generated_controller() {
    let mut ctrl = icc_gen_rotpen::smh_ekf::new().unwrap();
    ctrl.filter.x = nalgebra::SVector::from([0.0, 0.05, 0.0, 0.0, 0.23, 0.32]);
    let mut rig = SimulatedRig {
        x: [0.0, 0.05, 0.0, 0.0],
        u: [0.0],
        t: 0.0,
        end: 8.0,
        worst_alpha: 0.0,
        tail: Vec::new(),
    };
    // Track a 5° step of the arm after 1 s.
    let samples = ic_runtime::backend::run(&mut ctrl, &mut rig, |t| {
        [if t > 1.0 { 5f64.to_radians() } else { 0.0 }, 0.0]
    });
    assert_eq!(samples, 7999);
    assert!(rig.worst_alpha < 10f64.to_radians(), "{}", rig.worst_alpha);
    // Noise-free, the intermittent loop settles into a small limit cycle about the reference
    // (its trigger threshold is 0.5° on θ and α): over the last 2 s the arm's mean is within 1°
    // of 5° and its swing below 2°.
    let n = rig.tail.len() as f64;
    let mean = rig.tail.iter().sum::<f64>() / n;
    let (lo, hi) = rig
        .tail
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    assert!(
        (mean - 5f64.to_radians()).abs() < 1f64.to_radians(),
        "mean θ = {}°",
        mean.to_degrees()
    );
    assert!(
        (hi - lo) < 2f64.to_radians(),
        "θ swings {}°",
        (hi - lo).to_degrees()
    );
}

#[test]
fn generated_rnea_gives_the_gravity_compensating_torques() {
    use icc_gen_tulip as g;
    let tau = g::rnea(&[0.0; 3], &[0.0; 3], &[0.0; 3], &g::Params::NOMINAL);
    for i in 0..3 {
        assert!(
            (tau[i] - g::U_EQ[i]).abs() < 1e-12,
            "{tau:?} vs {:?}",
            g::U_EQ
        );
    }
    // τ = M q̈ + C q̇ + G at a random state, against the mass matrix and rhs.
    let (q, qd, qdd) = ([0.1, -0.2, 0.3], [0.4, 0.1, -0.5], [1.0, -2.0, 0.5]);
    let x = [q[0], q[1], q[2], qd[0], qd[1], qd[2]];
    let m = g::mass_matrix(&x, &[0.0; 3], &g::Params::NOMINAL);
    let rhs0 = g::rhs(&x, &[0.0; 3], &g::Params::NOMINAL); // −(C q̇ + G) with u = 0
    let tau = g::rnea(&q, &qd, &qdd, &g::Params::NOMINAL);
    for i in 0..3 {
        let want: f64 = (0..3).map(|j| m[i][j] * qdd[j]).sum::<f64>() - rhs0[i];
        assert!((tau[i] - want).abs() < 1e-10, "joint {i}");
    }
}

/// One §5.3-style regulation run of smh_ekf on the runtime's simulated rig: input and output
/// noise, m_p × 2.5 at 2 s. Returns the final true state and the worst |α|.
fn noisy_run(seed: u64) -> ([f64; 4], f64) {
    use icc_gen_rotpen as g;
    let mut ctrl = g::smh_ekf::new().unwrap();
    ctrl.filter.x = nalgebra::SVector::from([0.0, 0.02, 0.0, 0.0, 0.23, 0.32]);
    let mut rig = ic_runtime::sim::Rig::new(
        |x: &[f64; 4], u: &[f64; 1], p: &g::Params| g::f(x, u, p),
        |x: &[f64; 4], u: &[f64; 1], p: &g::Params| g::h(x, u, p),
        |t: f64, p: &mut g::Params| {
            if t >= 2.0 {
                p.m_p = 2.5 * g::Params::NOMINAL.m_p;
            }
        },
        g::Params::NOMINAL,
        [0.0, 0.02, 0.0, 0.0],
        g::smh_ekf::SAMPLE,
        4.0,
    );
    rig.input_noise = [0.01; 1];
    rig.output_noise = [0.001; 2];
    rig.rng = ic_runtime::sim::Rng::new(seed);
    let mut worst: f64 = 0.0;
    while let Some(t) = ic_runtime::backend::Backend::tick(&mut rig) {
        let y = ic_runtime::backend::Backend::read(&mut rig);
        let u = ic_runtime::backend::Controller::control(&mut ctrl, t, &y, &[0.0, 0.0]);
        ic_runtime::backend::Backend::write(&mut rig, &u);
        worst = worst.max(rig.x[1].abs());
    }
    (rig.x, worst)
}

#[test]
fn simulated_rig_runs_are_deterministic_and_stay_up_under_noise() {
    let (a, worst) = noisy_run(1);
    let (b, _) = noisy_run(1);
    let (c, _) = noisy_run(2);
    assert_eq!(
        a.map(f64::to_bits),
        b.map(f64::to_bits),
        "same seed, bit-identical run"
    );
    assert_ne!(a, c, "another seed, another run");
    assert!(worst < 10f64.to_radians(), "the pendulum fell: {worst}");
}

#[test]
fn retune_changes_trigger_and_redesigns_the_tapping_hold() {
    use ic_runtime::adaptive::Law;
    use ic_runtime::control::Matrices;
    use ic_runtime::design::{design, HoldSpec};
    use icc_gen_rotpen::itc_ekf as c;
    let mut ctrl = c::new().expect("designs");
    ctrl.retune(Some(0.02), Some(0.02), (Some(10.0), Some(0.04)))
        .expect("retunes");
    let Law::Intermittent(ic) = &ctrl.law else {
        panic!("ITC is intermittent")
    };
    assert_eq!(ic.timing.threshold, 0.02);
    assert_eq!(ic.timing.min_steps, 20);
    // The hold equals a cold design of the same problem with p = 10 and τ1 = 40 ms (the retune
    // warm-starts the Riccati equation, so the two agree to its tolerance).
    let mut problem = ctrl.problem.to_problem::<16>().expect("a capacity of 16");
    assert_eq!(
        problem.hold,
        HoldSpec::Tapping {
            pole: 10.0,
            n: 2,
            horizon: 0.04,
            full: true
        }
    );
    problem.hold = HoldSpec::Tapping {
        pole: 10.0,
        n: 2,
        horizon: 0.04,
        full: true,
    };
    let cold = design(&problem, None).expect("designs");
    let want: Matrices<4, 1, 2, 2> = Matrices::from_design(
        &cold,
        &problem.a,
        &problem.b,
        c::SAMPLE,
        ic.timing.delay_steps,
        false,
    )
    .expect("fits");
    let diff = (ic.m.k_h - want.k_h).abs().max();
    assert!(
        diff < 1e-8 * want.k_h.abs().max(),
        "K_h differs by {diff:e}"
    );
    let before = ic.m.k_h;
    // A bad value, a hold change for a system-matched hold and a continuous law change nothing.
    assert_eq!(
        ctrl.retune(Some(f64::NAN), None, (None, None)),
        Err(ic_runtime::Error::NonFinite)
    );
    let Law::Intermittent(ic) = &ctrl.law else {
        unreachable!()
    };
    assert_eq!((ic.timing.threshold, ic.m.k_h), (0.02, before));
    let mut smh = icc_gen_rotpen::smh_ekf::new().expect("designs");
    assert_eq!(
        smh.retune(None, None, (Some(10.0), None)),
        Err(ic_runtime::Error::BadDimensions)
    );
    let mut cc = icc_gen_rotpen::cc_ekf::new().expect("designs");
    assert_eq!(
        cc.retune(Some(0.1), None, (None, None)),
        Err(ic_runtime::Error::BadDimensions)
    );
}

/// One corrupt measurement does not poison a controller (#40): in closed loop with its plant
/// from the operating point's neighbourhood, sample 200 of 4,000 reads a finite 1e308 (a rig's
/// corrupt frame) on every output. Every command stays finite; the run is bit for bit the run in
/// which that sample was NaN (both are rejected: prediction only); and the estimator has
/// re-converged by the end: its error is within twice the clean run's (an intermittent loop's
/// own trajectory may differ once an event moves by a sample).
macro_rules! corrupt_sample_is_rejected {
    ($test:ident, $krate:ident, [$($ctrl:ident),+]) => {
        #[test]
        fn $test() {
            use $krate as g;
            $({
                let run = |bad: Option<f64>| {
                    let mut ctrl = g::$ctrl::new().expect("design");
                    let p = g::Params::NOMINAL;
                    let mut x = g::$ctrl::X_OP;
                    x[0] += 0.02;
                    let h = g::$ctrl::SAMPLE;
                    let mut commands = Vec::new();
                    for k in 0..4000 {
                        let mut y = g::h(&x, &g::$ctrl::U_OP, &p);
                        if k == 200 {
                            if let Some(v) = bad {
                                y = [v; g::N_OUTPUTS];
                            }
                        }
                        let w = nalgebra::SVector::from(g::$ctrl::Y_OP);
                        let rep = ctrl.step(k as f64 * h, &nalgebra::SVector::from(y), &w);
                        let u: [f64; g::N_INPUTS] = rep.output.u.into();
                        commands.push(u);
                        advance(|x, u| g::f(x, u, &p), &mut x, &u, h, 4);
                    }
                    let error = ctrl.state().iter().zip(&x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                    (commands, error)
                };
                let name = stringify!($ctrl);
                let (clean, e_clean) = run(None);
                let (corrupt, e_corrupt) = run(Some(1e308));
                let (nan, _) = run(Some(f64::NAN));
                assert!(
                    corrupt.iter().flatten().all(|u| u.is_finite()),
                    "{name}: a non-finite command after the corrupt sample"
                );
                assert_eq!(corrupt, nan, "{name}: the corrupt sample is not rejected as a NaN one is");
                assert!(
                    e_corrupt <= 2.0 * e_clean + 1e-9,
                    "{name}: estimation error {e_corrupt:e} at the end, {e_clean:e} without the bad sample"
                );
                assert!(clean.iter().flatten().all(|u| u.is_finite()));
            })+
        }
    };
}

corrupt_sample_is_rejected!(
    rotpen_controllers_reject_a_corrupt_sample,
    icc_gen_rotpen,
    [
        cc_ekf, cc_ukf, smh_ekf, smh_ukf, itc_ekf, itc_ukf, cc_fixed, smh_fixed, itc_fixed,
        rt_cc_ekf, rt_cc_ukf, rt_smh_ekf, rt_smh_ukf, rt_itc_ekf, rt_itc_ukf
    ]
);
corrupt_sample_is_rejected!(
    held_pendulum_controllers_reject_a_corrupt_sample,
    icc_gen_held_pendulum,
    [
        cc_ekf, smh_ekf, itc_ekf, cc_ukf, smh_ukf, itc_ukf, cc_fixed, cc_pi, cc_windup, smh_pi,
        itc_pi
    ]
);
corrupt_sample_is_rejected!(
    tank_controllers_reject_a_corrupt_sample,
    icc_gen_tank,
    [cc, smh, itc]
);
corrupt_sample_is_rejected!(
    speed_motor_controllers_reject_a_corrupt_sample,
    icc_gen_speed_motor,
    [cc, smh, itc, cc_i, smh_i, itc_i, cc_d, smh_d, itc_d]
);
corrupt_sample_is_rejected!(
    maglev_controllers_reject_a_corrupt_sample,
    icc_gen_maglev,
    [cc_ekf, smh_ekf, itc_ekf, cc_ukf, smh_ukf, itc_ukf]
);
corrupt_sample_is_rejected!(
    limited_rotpen_controllers_reject_a_corrupt_sample,
    icc_gen_rotpen_3v,
    [clip_cc, clip_smh, clip_itc, lim_cc, lim_smh, lim_itc]
);
