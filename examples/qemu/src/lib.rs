//! The program that runs on the target and on the host alike: the §5.4 adaptive SMH controller
//! `rt_smh_ekf` against the generated nonlinear pendulum (real-time parameters), integrated by
//! RK4 on the same processor, 5 s at 1 kHz from α = 12°, the arm reference a ±10° square wave.
//! It reports every 10th command and a summary line through `out`, so the target's run (QEMU,
//! semihosting) can be compared with the host's, line by line, and a `cost` line: instructions
//! (as counted by `clock`) for the start-up design, the steps with and without an event (an
//! event redesigns) and the EKF step alone. Then the same with the single-precision controller of
//! `generated/rotpen_f32` (the plant stays f64), its lines prefixed `f32.`.
#![no_std]

use core::fmt::Write;

use ic_runtime::backend::Backend;
use ic_runtime::nalgebra::SVector;
use icc_gen_rotpen as plant;

/// What the target measures (a host measures nothing: only the commands are compared).
pub trait Meter {
    /// Instructions since start.
    fn instructions(&mut self) -> u64;
    /// Paints the free stack again (the deepest use is measured from here).
    fn repaint_stack(&mut self);
    /// Bytes of stack used at the deepest point since the last paint.
    fn stack_peak(&mut self) -> usize;
}

/// The §5.4 protocol for controller module `$ctrl` (scalar `$s`) against the f64 pendulum,
/// every report line prefixed with `$tag`.
macro_rules! protocol {
    ($out:ident, $meter:ident, $ctrl:path, $s:ty, $tag:literal) => {{
        use $ctrl as controller;
        let (out, meter) = ($out, $meter);
        meter.repaint_stack();
        let start = meter.instructions();
        let designed = controller::new();
        let cost_new = meter.instructions() - start;
        let stack_new = meter.stack_peak();
        meter.repaint_stack();
        let Ok(mut ctrl) = designed else {
            let _ = writeln!(out, "{}design failed", $tag);
            return false;
        };
        let mut x0 = plant::X_EQ;
        x0[1] = 12.0f64.to_radians();
        let no_change = |_: f64, _: &mut plant::Params| {};
        let mut rig = ic_runtime::sim::Rig::new(
            plant::f,
            plant::h,
            no_change,
            plant::Params::REALTIME,
            x0,
            controller::SAMPLE as f64,
            5.0,
        );
        let (lo, hi) = plant::ACTUATOR_LIMIT;
        let (mut k, mut max_alpha, mut events) = (0u32, 0.0f64, 0u32);
        // Instructions of the steps without and with an event: (sum, count, max).
        let mut quiet = (0u64, 0u64, 0u64);
        let mut eventful = (0u64, 0u64, 0u64);
        let to_s = |v: [f64; plant::N_OUTPUTS]| SVector::from(v.map(|x| x as $s));
        let mut last = (
            SVector::<$s, { plant::N_OUTPUTS }>::zeros(),
            SVector::<$s, { plant::N_INPUTS }>::zeros(),
        );
        while let Some(t) = rig.tick() {
            let y = to_s(rig.read());
            let w = to_s([
                if t % 10.0 < 5.0 { -10.0f64 } else { 10.0 }.to_radians(),
                0.0,
            ]);
            let before = meter.instructions();
            let report = ctrl.step(t as $s, &y, &w);
            let cost = meter.instructions() - before;
            let bucket = if report.output.event {
                &mut eventful
            } else {
                &mut quiet
            };
            *bucket = (bucket.0 + cost, bucket.1 + 1, bucket.2.max(cost));
            events += u32::from(report.output.event);
            let u: [f64; plant::N_INPUTS] = report.output.u.map(|v| v as f64).into();
            // The torque the ±10 V amplifier can deliver (5.13), at the true state.
            let p = plant::Params::REALTIME;
            let volts = plant::actuator(&rig.x, &u, &p)[0].clamp(lo, hi);
            let per_volt = p.eta_g * p.eta_m * p.K_g * p.k_t / p.R_m;
            let tau = per_volt * (volts - p.K_g * p.k_m * rig.x[2]);
            rig.write(&[tau]);
            last = (y, report.output.u);
            if k % 10 == 0 {
                let _ = writeln!(out, "{}u {k} {:e}", $tag, u[0]);
            }
            if t >= 1.0 {
                max_alpha = max_alpha.max(rig.x[1].abs());
            }
            k += 1;
        }
        let stack_loop = meter.stack_peak();
        // The EKF step alone, on a copy, at the last sample's measurement and command.
        let mut copy = ctrl;
        let (y, u) = last;
        let before = meter.instructions();
        for _ in 0..100 {
            let _ = copy
                .filter
                .ekf_step(&copy.model, &u, &y, controller::SAMPLE);
        }
        let cost_ekf = (meter.instructions() - before) / 100;
        let mean = |b: (u64, u64, u64)| b.0 / b.1.max(1);
        let _ = writeln!(
            out,
            "{}cost new {cost_new} step_no_event {} step_event {} step_event_max {} ekf {cost_ekf} events {} step_no_event_max {}",
            $tag,
            mean(quiet),
            mean(eventful),
            eventful.2,
            eventful.1,
            quiet.2
        );
        let _ = writeln!(
            out,
            "{}memory stack_new {stack_new} stack_loop {stack_loop} controller_bytes {}",
            $tag,
            core::mem::size_of::<controller::Controller>()
        );
        let up = max_alpha < 20.0f64.to_radians();
        let _ = writeln!(
            out,
            "{}done samples {k} events {events} redesigns {} failed_redesigns {} max_alpha_deg {:e} m_p_factor {:e}",
            $tag,
            ctrl.redesigns,
            ctrl.redesign_failures,
            max_alpha.to_degrees(),
            ctrl.parameter_estimates()
                .first()
                .map_or(f64::NAN, |&v| v as f64)
        );
        up
    }};
}

/// The controller alone, as a firmware's timer interrupt runs it: `new()`, then `n` steps on
/// measurements and references it cannot predict (`black_box`), at the 1 ms sample. Returns
/// the sum of the commands (NaN when the design failed). Nothing else is linked: no plant, no
/// formatting — `bench/mcu`'s text of one controller.
macro_rules! controller_only {
    ($ctrl:path, $s:ty, $n:ident) => {{
        use $ctrl as controller;
        let Ok(mut ctrl) = controller::new() else {
            return f64::NAN;
        };
        let mut sum = 0.0f64;
        for k in 0..$n {
            let y = core::hint::black_box(SVector::<$s, { plant::N_OUTPUTS }>::zeros());
            let w = core::hint::black_box(SVector::<$s, { plant::N_OUTPUTS }>::zeros());
            let report = ctrl.step(k as $s * controller::SAMPLE, &y, &w);
            sum += f64::from(report.output.u[0]);
        }
        sum
    }};
}

/// [`controller_only!`] for the f64 `rt_smh_ekf`.
pub fn controller_only(n: u32) -> f64 {
    controller_only!(plant::rt_smh_ekf, f64, n)
}

/// [`controller_only!`] for the f32 `rt_smh_ekf` of `generated/rotpen_f32`.
pub fn controller_only_f32(n: u32) -> f64 {
    controller_only!(icc_gen_rotpen_f32::rt_smh_ekf, f32, n)
}

/// Runs the loop with the f64 controller (`generated/rotpen`), writing its report to `out`.
/// Returns whether the pendulum stayed up.
pub fn run(out: &mut impl Write, meter: &mut impl Meter) -> bool {
    protocol!(out, meter, plant::rt_smh_ekf, f64, "")
}

/// The same loop with the f32 controller whose redesigns are spread over the open-loop interval
/// (`redesign spread`); its lines are prefixed `f32.spread.`.
pub fn run_f32_spread(out: &mut impl Write, meter: &mut impl Meter) -> bool {
    protocol!(
        out,
        meter,
        icc_gen_rotpen_f32::rt_smh_ekf_spread,
        f32,
        "f32.spread."
    )
}

/// The same loop with the f32 controller (`generated/rotpen_f32`, `scalar f32`) against the
/// same f64 pendulum; every report line is prefixed `f32.`.
pub fn run_f32(out: &mut impl Write, meter: &mut impl Meter) -> bool {
    protocol!(out, meter, icc_gen_rotpen_f32::rt_smh_ekf, f32, "f32.")
}

#[cfg(feature = "casadi")]
extern "C" {
    /// CasADi's generated EKF step (bench/peers/casadi_rotpen.py): inputs x, P, u, y, Q, R
    /// (dense, column-major), outputs x⁺, P⁺; no work arrays.
    fn ekf_step(
        arg: *const *const f64,
        res: *const *mut f64,
        iw: *mut i64,
        w: *mut f64,
        mem: i32,
    ) -> i32;
}

/// icc's EKF step for [`casadi_peer`], a function of its own as CasADi's is (so that both counts
/// include a call, and the disassembly shows each step apart).
#[cfg(feature = "casadi")]
#[inline(never)]
fn icc_ekf_step(
    filter: &mut ic_runtime::estimate::Filter<6, 2>,
    model: &plant::smh_ekf::design::Model,
    u: [f64; 1],
    y: [f64; 2],
) {
    let _ = filter.ekf_step(model, &SVector::from(u), &SVector::from(y), 0.001);
}

/// The rotpen EKF step (`smh_ekf`'s augmented model: m_p and l_p estimated, §5.3's P0, Q and
/// R) against CasADi's generated C for the same step, from the same start over the same 100
/// steps: the instructions per step of each, and whether they agree to 1e-9 relative at the
/// end. Reports `peer ekf_icc N ekf_casadi N agree 0|1`.
#[cfg(feature = "casadi")]
pub fn casadi_peer(out: &mut impl Write, meter: &mut impl Meter) {
    use ic_runtime::estimate::Filter;
    use ic_runtime::nalgebra::SMatrix;
    use plant::smh_ekf::design as aug;
    let model = aug::Model {
        params: plant::Params::NOMINAL,
    };
    let start = [0.0, 0.04, 0.0, 0.0, 0.25, 0.3];
    let mut filter = Filter {
        x: SVector::from(start),
        p: SMatrix::from_fn(|i, j| aug::P0[i][j]),
        q: SMatrix::from_fn(|i, j| aug::Q[i][j]),
        r: SMatrix::from_fn(|i, j| aug::R[i][j]),
    };
    let (u, y) = ([0.01], [0.001, 0.041]);
    let before = meter.instructions();
    for _ in 0..100 {
        icc_ekf_step(&mut filter, &model, u, y);
    }
    let icc = (meter.instructions() - before) / 100;
    // CasADi's state, column-major (P, Q and R are symmetric, so the same arrays).
    let col = |m: &[[f64; 6]; 6]| -> [f64; 36] { core::array::from_fn(|k| m[k % 6][k / 6]) };
    let (mut x, mut p) = (start, col(&aug::P0));
    let q = col(&aug::Q);
    let r = [aug::R[0][0], aug::R[1][0], aug::R[0][1], aug::R[1][1]];
    let (mut x_next, mut p_next) = ([0.0; 6], [0.0; 36]);
    let before = meter.instructions();
    for _ in 0..100 {
        let args = [
            x.as_ptr(),
            p.as_ptr(),
            u.as_ptr(),
            y.as_ptr(),
            q.as_ptr(),
            r.as_ptr(),
        ];
        let res = [x_next.as_mut_ptr(), p_next.as_mut_ptr()];
        // SAFETY: six inputs and two outputs of the sizes CasADi generated; no work arrays.
        unsafe {
            ekf_step(
                args.as_ptr(),
                res.as_ptr(),
                core::ptr::null_mut(),
                core::ptr::null_mut(),
                0,
            );
        }
        (x, p) = (x_next, p_next);
    }
    let casadi = (meter.instructions() - before) / 100;
    let scale = |v: &mut dyn Iterator<Item = f64>| v.fold(1e-300f64, |m, a| m.max(a.abs()));
    let (sx, sp) = (
        scale(&mut filter.x.iter().copied()),
        scale(&mut filter.p.iter().copied()),
    );
    let agree = (0..6).all(|i| (filter.x[i] - x[i]).abs() <= 1e-9 * sx)
        && (0..36).all(|k| (filter.p[(k % 6, k / 6)] - p[k]).abs() <= 1e-9 * sp);
    let _ = writeln!(
        out,
        "peer ekf_icc {icc} ekf_casadi {casadi} agree {}",
        u8::from(agree)
    );
}

/// The instructions of one protocol frame on this core, each the mean of 100: a 2-channel
/// measurement encoded and decoded as version 2, then signed and verified as version 3 (HMAC-
/// SHA256 under a 32-byte key). One `frames` line.
#[cfg(feature = "frames")]
pub fn frame_costs(out: &mut impl Write, meter: &mut impl Meter) {
    use ic_runtime::protocol::{Frame, Key, Kind, MAX_FRAME};
    let key = Key(core::hint::black_box([0x5a; 32]));
    let frames: [Frame; 100] = core::array::from_fn(|k| {
        let y = [0.1 * k as f64, -0.2];
        match Frame::new(Kind::Measurement, k as u32, 1000 * k as u64, &y) {
            Ok(f) => f.in_session(1_700_000_000_000_000),
            Err(_) => Frame::new(Kind::Hello, 0, 0, &[]).unwrap_or_else(|_| unreachable!()),
        }
    });
    let mut buf = [[0u8; MAX_FRAME]; 100];
    let mut len = [0usize; 100];
    let mut cost = |f: &mut dyn FnMut(usize) -> bool| {
        let before = meter.instructions();
        let mut ok = 0;
        for k in 0..100 {
            ok += usize::from(core::hint::black_box(f(k)));
        }
        ((meter.instructions() - before) / 100, ok)
    };
    let (encode_v2, _) = cost(&mut |k| {
        len[k] = frames[k].encode(&mut buf[k]).unwrap_or(0);
        len[k] > 0
    });
    let (decode_v2, ok_v2) = cost(&mut |k| Frame::decode(&buf[k][..len[k]]).is_ok());
    let (sign_v3, _) = cost(&mut |k| {
        len[k] = frames[k].encode_signed(&key, &mut buf[k]).unwrap_or(0);
        len[k] > 0
    });
    let (verify_v3, ok_v3) =
        cost(&mut |k| Frame::decode_with(&buf[k][..len[k]], Some(&key)).is_ok());
    let _ = writeln!(
        out,
        "frames encode_v2 {encode_v2} decode_v2 {decode_v2} sign_v3 {sign_v3} verify_v3 {verify_v3} ok {ok_v2} {ok_v3}"
    );
}
