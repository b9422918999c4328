//! The single-precision runtime against the double-precision one: the same source in two
//! precisions, so the f64 solution is the f32 one's independent reference (to f32's accuracy).
//! Each solve is also checked by its own defining equation, residual in f32's terms.

use ic_runtime::{dense::Mat as M64, f32::dense::Mat as M32};

const S: usize = 12;

/// A deterministic LCG in [-1, 1).
fn points(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

fn both(r: usize, c: usize, f: &mut impl FnMut() -> f64) -> (M64<S>, M32<S>) {
    let v: Vec<f64> = (0..r * c).map(|_| f()).collect();
    let a = M64::<S>::from_fn(r, c, |i, j| v[i * c + j]).unwrap();
    let b = M32::<S>::from_fn(r, c, |i, j| a.at(i, j) as f32).unwrap();
    (a, b)
}

/// |a − b|∞ / (1 + |a|∞): the f32 result against the f64 one.
fn rel(a: &M64<S>, b: &M32<S>) -> f64 {
    let mut d: f64 = 0.0;
    for i in 0..a.rows() {
        for j in 0..a.cols() {
            d = d.max((a.at(i, j) - f64::from(b.at(i, j))).abs());
        }
    }
    d / a.max_abs().max(1.0)
}

/// Systems of 2…6 states, 1…2 inputs, unstable and stable, with Q = CᵀC + I and R = I: the
/// sizes of the thesis' designs.
fn systems() -> Vec<[(M64<S>, M32<S>); 4]> {
    let mut f = points(0x5EED);
    let mut out = Vec::new();
    for n in 2..=6 {
        for m in 1..=2 {
            let a = both(n, n, &mut f);
            let b = both(n, m, &mut f);
            let q64 = M64::<S>::identity(n).unwrap();
            let q32 = M32::<S>::identity(n).unwrap();
            let r64 = M64::<S>::identity(m).unwrap();
            let r32 = M32::<S>::identity(m).unwrap();
            out.push([a, b, (q64, q32), (r64, r32)]);
        }
    }
    out
}

/// What f32 can promise for P: its forward error is about ε times the Riccati equation's
/// condition number, for which ‖P‖ (Q = R = I) stands in — the random systems that are nearly
/// uncontrollable have ‖P‖ ~ 10⁴ and lose four digits in f64 too. Ten times that, and never
/// above 1e-3.
fn riccati_bound(p: &M64<S>) -> f64 {
    (10.0 * f64::from(f32::EPSILON) * p.max_abs().max(1.0)).min(1e-3)
}

#[test]
fn riccati_in_f32_agrees_with_f64() {
    let mut worst: f64 = 0.0;
    for [a, b, q, r] in systems() {
        let p64 = ic_runtime::care::care(&a.0, &b.0, &q.0, &r.0).unwrap();
        let p32 = ic_runtime::f32::care::care(&a.1, &b.1, &q.1, &r.1).unwrap();
        let e = rel(&p64.p, &p32.p).max(rel(&p64.k, &p32.k));
        let bound = riccati_bound(&p64.p);
        assert!(
            e < bound,
            "n = {}: P, K differ by {e:e} > {bound:e}",
            a.0.rows()
        );
        let res = ic_runtime::f32::care::residual(&a.1, &b.1, &q.1, &r.1, &p32.p).unwrap();
        assert!(
            f64::from(res) < bound,
            "n = {}: residual {res:e} > {bound:e}",
            a.0.rows()
        );
        worst = worst.max(e / bound);
    }
    eprintln!(
        "worst difference of P and K, f32 against f64, as a fraction of the bound: {worst:e}"
    );
}

#[test]
fn warm_started_riccati_in_f32_agrees_with_f64() {
    for [a, b, q, r] in systems() {
        let cold = ic_runtime::f32::care::care(&a.1, &b.1, &q.1, &r.1).unwrap();
        // A redesign after a parameter change: A moved by 5 %, warm-started from the old P.
        let a64 = a.0.scale(1.05);
        let a32 = a.1.scale(1.05);
        let p64 = ic_runtime::care::care(&a64, &b.0, &q.0, &r.0).unwrap();
        let p32 = ic_runtime::f32::care::care_warm(&a32, &b.1, &q.1, &r.1, &cold.p).unwrap();
        let (e, bound) = (rel(&p64.p, &p32.p), riccati_bound(&p64.p));
        assert!(
            e < bound,
            "n = {}: warm P differs by {e:e} > {bound:e}",
            a.0.rows()
        );
    }
}

#[test]
fn exponential_and_hold_in_f32_agree_with_f64() {
    for [a, b, _, _] in systems() {
        for h in [1e-3, 1e-2, 0.1, 1.0] {
            let (phi64, gam64) = ic_runtime::expm::zoh(&a.0, &b.0, h).unwrap();
            let (phi32, gam32) = ic_runtime::f32::expm::zoh(&a.1, &b.1, h as f32).unwrap();
            let e = rel(&phi64, &phi32).max(rel(&gam64, &gam32));
            assert!(e < 1e-5, "h = {h}: Φ, Γ differ by {e:e}");
        }
    }
}

#[test]
fn lyapunov_in_f32_agrees_with_f64() {
    for [a, _, q, _] in systems() {
        // Shift A to be stable: F = A − (|A|₁ + 1) I.
        let n = a.0.rows();
        let s = a.0.norm1() + 1.0;
        let f64_ = a.0.sub(&M64::<S>::identity(n).unwrap().scale(s)).unwrap();
        let f32_ =
            a.1.sub(&M32::<S>::identity(n).unwrap().scale(s as f32))
                .unwrap();
        let x64 = ic_runtime::care::lyapunov(&f64_, &q.0).unwrap();
        let x32 = ic_runtime::f32::care::lyapunov(&f32_, &q.1).unwrap();
        let e = rel(&x64, &x32);
        assert!(e < 1e-5, "n = {n}: X differs by {e:e}");
    }
}

/// The §5.3 pendulum's design model after the printed changes (m_p × 2.5, l_p × 2): a motor's
/// B makes ‖BR⁻¹Bᵀ‖ ~1e5 × ‖Q‖, and the pair is close to uncontrollable (the α and θ̇ rows
/// nearly proportional to B). The cold CARE solves the Hamiltonian of the balanced equation
/// (P/γ, γ a power of two): without that balancing f32's sign function and ordered Schur both
/// failed on it (`NotStabilizable`). f32 reaches 3.9e-3 of f64's P and K here, far from what
/// rounding the inputs to f32 costs (9e-8, measured in f64 below): the closed loop's Lyapunov
/// steps are what is ill-conditioned in f32 (docs/hardware.md). Asserted: solved, within 1e-2 of
/// f64, and with the residual the solver itself accepts.
#[test]
fn the_pendulum_with_a_motor_input_is_solved_in_f32() {
    let a = [
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 626.3585, -1.2757055, -0.41640636],
        [0.0, 219.27588, -0.41640636, -0.14577575],
    ];
    let b = [531.54333, 173.50246];
    let a64 = M64::<S>::from_fn(4, 4, |i, j| a[i][j]).unwrap();
    let b64 = M64::<S>::from_fn(4, 1, |i, _| if i >= 2 { b[i - 2] } else { 0.0 }).unwrap();
    let q64 = M64::<S>::from_fn(4, 4, |i, j| if i == j && i < 2 { 1.0 } else { 0.0 }).unwrap();
    let r64 = M64::<S>::identity(1).unwrap();
    let to32 =
        |m: &M64<S>| M32::<S>::from_fn(m.rows(), m.cols(), |i, j| m.at(i, j) as f32).unwrap();
    let back =
        |m: &M32<S>| M64::<S>::from_fn(m.rows(), m.cols(), |i, j| f64::from(m.at(i, j))).unwrap();
    let (a32, b32, q32, r32) = (to32(&a64), to32(&b64), to32(&q64), to32(&r64));
    let p64 = ic_runtime::care::care(&a64, &b64, &q64, &r64).unwrap();
    let p32 = ic_runtime::f32::care::care(&a32, &b32, &q32, &r32).expect("the f32 cold CARE");
    let e = rel(&p64.p, &p32.p).max(rel(&p64.k, &p32.k));
    eprintln!("pendulum: f32 within {e:e} of f64");
    assert!(e < 1e-2, "P, K differ by {e:e}");
    // The inputs' own share: f64 on the inputs rounded to f32.
    let rounded = ic_runtime::care::care(&back(&a32), &back(&b32), &q64, &r64).unwrap();
    let inputs = rel(&p64.p, &to32(&rounded.p)).max(rel(&p64.k, &to32(&rounded.k)));
    assert!(inputs < 1e-6, "{inputs:e}");
    let res = ic_runtime::f32::care::residual(&a32, &b32, &q32, &r32, &p32.p).unwrap();
    assert!(
        res <= ic_runtime::f32::care::SCHUR_ACCEPTED_RESIDUAL,
        "{res:e}"
    );
}

/// `qp::factor` and a cold `qp::solve` of one QP in the runtime `$qp`/`$view` (one precision):
/// (x, solved, active constraints).
macro_rules! qp_solve {
    ($qp:ident, $view:ident, $real:ty, ($h:expr, $a:expr, $lin:expr, $lo:expr, $hi:expr), ($n:expr, $m:expr), $feasibility:expr) => {{
        let (n, m) = ($n, $m);
        let (mut r, mut u, mut buf) = (
            vec![0.0 as $real; n * n],
            vec![0.0 as $real; m * n],
            vec![0.0 as $real; 400],
        );
        $qp::factor(
            $view::MatRef::new(n, n, n, $h).unwrap(),
            $view::MatRef::new(m, n, n, $a).unwrap(),
            &mut $view::MatMut::new(n, n, n, &mut r).unwrap(),
            &mut $view::MatMut::new(m, n, n, &mut u).unwrap(),
            $view::Work::new(&mut buf),
        )
        .unwrap();
        let factors = $qp::Factors {
            r_inv: $view::MatRef::new(n, n, n, &r).unwrap(),
            u: $view::MatRef::new(m, n, n, &u).unwrap(),
        };
        let (mut x, mut ws) = (vec![0.0 as $real; n], $qp::Working::<6>::default());
        let options = $qp::Options {
            feasibility: $feasibility,
            max_iterations: 100,
        };
        let bounds: (&[$real], &[$real]) = ($lo, $hi);
        let (o, _) = $qp::solve(
            factors,
            $lin,
            bounds,
            &mut x,
            &mut ws,
            options,
            $view::Work::new(&mut buf),
        )
        .unwrap();
        (x, o == $qp::Outcome::Solved, ws.active().len())
    }};
}

/// The QP solver in f32 finds the f64 optimum of the same problem (a strictly convex QP of 6
/// variables and 12 two-sided rows), to f32's accuracy, with the same active set.
#[test]
fn qp_in_f32_agrees_with_f64() {
    use ic_runtime::{f32::qp as q32, f32::view as v32, qp as q64, view as v64};
    let mut f = points(11);
    let (n, m) = (6, 12);
    let b: Vec<f64> = (0..n * n).map(|_| f()).collect();
    let h: Vec<f64> = (0..n * n)
        .map(|k| {
            let (i, j) = (k / n, k % n);
            (0..n).map(|p| b[p * n + i] * b[p * n + j]).sum::<f64>()
                + if i == j { 0.5 } else { 0.0 }
        })
        .collect();
    let a: Vec<f64> = (0..m * n).map(|_| f()).collect();
    let lin: Vec<f64> = (0..n).map(|_| 3.0 * f()).collect();
    let (lo, hi) = (vec![-0.3; m], vec![0.3; m]);
    let (x64, solved64, active64) = qp_solve!(
        q64,
        v64,
        f64,
        (&h, &a, &lin, &lo[..], &hi[..]),
        (n, m),
        1e-10
    );
    let s32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let (h3, a3, l3, lo3, hi3) = (s32(&h), s32(&a), s32(&lin), s32(&lo), s32(&hi));
    let (x, solved32, active32) = qp_solve!(
        q32,
        v32,
        f32,
        (&h3, &a3, &l3, &lo3[..], &hi3[..]),
        (n, m),
        1e-5
    );
    assert!(solved64 && solved32);
    assert!(active64 > 0, "the problem has active constraints");
    assert_eq!(active32, active64);
    let err = x
        .iter()
        .zip(&x64)
        .map(|(a, b)| (*a as f64 - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-4, "f32 against f64: {err:e}");
}
