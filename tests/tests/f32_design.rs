//! The single-precision controllers' designs against the double-precision one. A fixed design
//! is computed offline by icc in f64 and emitted as constants (`DESIGN_*`), so `new()` designs
//! nothing on the target; redesigns at events then run in the precision of the crate. For every
//! controller of `generated/rotpen_f32` and the same controller of `generated/rotpen` (the same
//! design inputs — checked first):
//! - the f64 crate's constants are exactly what the runtime's own design computes in f64;
//! - the f32 crate's constants agree with them to 1e-4 relative (the accuracy for design
//!   constants; they are the f64 design rounded, ~6e-8);
//! - the design the f32 runtime computes at an event, at the same parameters, agrees with the
//!   f64 design to 1e-4 relative too (2e-5 to 4e-5 measured, with the CARE balanced; 1.3e-4 for
//!   §5.4 before): what a redesign in f32 costs in accuracy (`runtime/tests/f32.rs` bounds the
//!   solver itself).
//!
//! Agreement is per matrix, in the max norm, relative to the f64 matrix.

use icc_gen_rotpen as f64_crate;
use icc_gen_rotpen_f32 as f32_crate;

/// Relative agreement required of the emitted f32 design constants.
const CONSTANTS: f64 = 1e-4;
/// Relative agreement required of a design computed in f32 at an event.
const REDESIGN: f64 = 1e-4;

/// The matrices of a `Matrices` value, in field order, as f64.
macro_rules! flat {
    ($m:expr) => {{
        let m = &$m;
        let f = |v: &[_]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
        [
            ("k", f(m.k.as_slice())),
            ("phi", f(m.phi.as_slice())),
            ("gamma", f(m.gamma.as_slice())),
            ("phi_c", f(m.phi_c.as_slice())),
            ("phi_h", f(m.phi_h.as_slice())),
            ("k_h", f(m.k_h.as_slice())),
            ("hold_out", f(m.hold_out.as_slice())),
            ("e_pp", f(m.e_pp.as_slice())),
            ("e_ph", f(m.e_ph.as_slice())),
            ("x_ss", f(m.x_ss.as_slice())),
            ("u_ss", f(m.u_ss.as_slice())),
            ("riccati", f(m.p.as_slice())),
        ]
    }};
}

/// The largest relative difference of `got` against `want`, matrix by matrix, and where.
fn worst(got: &[(&str, Vec<f64>)], want: &[(&str, Vec<f64>)]) -> (f64, String) {
    let mut worst = (0.0, String::new());
    for ((name, g), (_, w)) in got.iter().zip(want) {
        let scale = w.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let err = g
            .iter()
            .zip(w)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let rel = if scale > 0.0 { err / scale } else { err };
        if rel >= worst.0 {
            worst = (rel, name.to_string());
        }
    }
    worst
}

/// The intermittent law's design matrices and the samples its predictor spans.
macro_rules! law {
    ($ctrl:expr, $rt:ident) => {{
        let $rt::adaptive::Law::Intermittent(ic) = &$ctrl.law else {
            panic!("an intermittent law")
        };
        (ic.m, ic.timing.delay_steps + ic.timing.sampling_delay_steps)
    }};
}

/// `value`, whose type is inferred as `like`'s.
fn same_type<T>(_like: &T, value: T) -> T {
    value
}

/// The design of `problem` as the runtime `$rt` computes it (a redesign's routine).
macro_rules! runtime_design {
    ($rt:ident, $problem:expr, $sample:expr, $steps:expr, $like:expr) => {{
        let problem = &$problem;
        let d = $rt::design::design(problem, None).expect("the runtime design");
        let m =
            $rt::control::Matrices::from_design(&d, &problem.a, &problem.b, $sample, $steps, true)
                .expect("the discretisation");
        same_type(&$like, m)
    }};
}

macro_rules! same_design {
    ($ctrl:ident) => {{
        use f32_crate::$ctrl as single;
        use f64_crate::$ctrl as double;
        use ic_runtime::f32 as rt32;
        use ic_runtime as rt64;
        let name = stringify!($ctrl);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-7 * b.abs().max(1e-30);
        let inputs = |d: &[f64], s: &[f32]| d.iter().zip(s).all(|(&d, &s)| close(s as f64, d));
        assert!(inputs(
            &double::DESIGN_PARAMS.to_array(),
            &single::DESIGN_PARAMS.to_array()
        ));
        assert!(inputs(double::design::LQR_Q.as_flattened(), single::design::LQR_Q.as_flattened()));
        assert!(inputs(double::design::LQR_R.as_flattened(), single::design::LQR_R.as_flattened()));
        assert!(inputs(double::design::A0.as_flattened(), single::design::A0.as_flattened()));
        assert!(inputs(double::design::B0.as_flattened(), single::design::B0.as_flattened()));
        assert!(close(single::design::DELAY as f64, double::design::DELAY));
        assert!(close(single::SAMPLE as f64, double::SAMPLE));
        let s = single::new().expect("the f32 controller");
        let d = double::new().expect("the f64 controller");
        let ((s_m, s_steps), (d_m, d_steps)) = (law!(s, rt32), law!(d, rt64));
        assert_eq!(s_steps, d_steps);
        let f64_design = flat!(d_m);
        // The emitted f64 constants are the runtime's own f64 design, to the bit.
        let runtime64 = runtime_design!(rt64, d.problem.to_problem::<16>().expect("a capacity of 16"), double::SAMPLE, d_steps, d_m);
        assert_eq!(
            worst(&flat!(runtime64), &f64_design).0,
            0.0,
            "{name}: the f64 constants are not the runtime's design"
        );
        let (constants, at) = worst(&flat!(s_m), &f64_design);
        assert!(constants <= CONSTANTS, "{name}: {at} differs by {constants:e} in f32");
        let runtime32 = runtime_design!(rt32, s.problem.to_problem::<16>().expect("a capacity of 16"), single::SAMPLE, s_steps, s_m);
        let (redesign, where_) = worst(&flat!(runtime32), &f64_design);
        eprintln!(
            "{name}: f32 constants within {constants:.1e} ({at}), f32 design at an event within {redesign:.1e} ({where_})"
        );
        assert!(redesign <= REDESIGN, "{name}: {where_} differs by {redesign:e} in an f32 design");
    }};
}

#[test]
fn f32_designs_agree_with_the_f64_design() {
    same_design!(smh_ekf);
    same_design!(smh_ukf);
    same_design!(rt_smh_ekf);
    same_design!(rt_smh_ukf);
}
