//! The QP solver (`ic_runtime::qp`) against independent truths: the optimum found by
//! enumerating every active set of small problems, the KKT conditions of larger ones, a cold
//! start for a warm one, and constraints that contradict or repeat each other.
use ic_runtime::dense::Mat;
use ic_runtime::qp::{factor, solve, Factors, Options, Outcome, Working};
use ic_runtime::view::{MatMut, MatRef, Work};

type Real = f64;

/// xorshift64*: the tests' deterministic numbers in [−1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> Real {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        (v as Real / (1u64 << 53) as Real) * 2.0 - 1.0
    }
}

const NMAX: usize = 12;
const MMAX: usize = 40;

/// A random strictly convex QP with n variables and m two-sided constraints, x = 0 inside
/// (so feasible), some bounds infinite.
struct Qp {
    n: usize,
    m: usize,
    h: [Real; NMAX * NMAX],
    a: [Real; MMAX * NMAX],
    f: [Real; NMAX],
    lo: [Real; MMAX],
    hi: [Real; MMAX],
}

fn random_qp(rng: &mut Rng, n: usize, m: usize) -> Qp {
    let mut q = Qp {
        n,
        m,
        h: [0.0; NMAX * NMAX],
        a: [0.0; MMAX * NMAX],
        f: [0.0; NMAX],
        lo: [0.0; MMAX],
        hi: [0.0; MMAX],
    };
    let mut b = [0.0; NMAX * NMAX];
    for v in b.iter_mut().take(n * n) {
        *v = rng.next();
    }
    for i in 0..n {
        for j in 0..n {
            let s: Real = (0..n).map(|k| b[k * n + i] * b[k * n + j]).sum();
            q.h[i * n + j] = s + if i == j { 0.1 } else { 0.0 };
        }
    }
    for v in q.a.iter_mut().take(m * n) {
        *v = rng.next();
    }
    for v in q.f.iter_mut().take(n) {
        *v = 3.0 * rng.next();
    }
    for i in 0..m {
        q.lo[i] = -0.2 - rng.next().abs();
        q.hi[i] = 0.2 + rng.next().abs();
        if rng.next() > 0.6 {
            q.lo[i] = Real::NEG_INFINITY;
        }
    }
    q
}

/// The solve of `q`, from the working set `ws`: (outcome, iterations, x).
fn run(q: &Qp, ws: &mut Working<NMAX>) -> (Outcome, usize, [Real; NMAX]) {
    let (n, m) = (q.n, q.m);
    let h = MatRef::new(n, n, n, &q.h).unwrap();
    let a = MatRef::new(m, n, n, &q.a).unwrap();
    let (mut r_inv, mut u) = ([0.0; NMAX * NMAX], [0.0; MMAX * NMAX]);
    let mut buf = [0.0; ic_runtime::qp::solve_work(NMAX)];
    {
        let mut rv = MatMut::new(n, n, n, &mut r_inv).unwrap();
        let mut uv = MatMut::new(m, n, n, &mut u).unwrap();
        factor(h, a, &mut rv, &mut uv, Work::new(&mut buf)).unwrap();
    }
    let factors = Factors {
        r_inv: MatRef::new(n, n, n, &r_inv).unwrap(),
        u: MatRef::new(m, n, n, &u).unwrap(),
    };
    let mut x = [0.0; NMAX];
    let options = Options {
        feasibility: 1e-10,
        max_iterations: 200,
    };
    let (outcome, iterations) = solve(
        factors,
        &q.f[..n],
        (&q.lo[..m], &q.hi[..m]),
        &mut x[..n],
        ws,
        options,
        Work::new(&mut buf),
    )
    .unwrap();
    (outcome, iterations, x)
}

/// The optimum by brute force: every set of at most n constraint sides, its KKT system
/// solved, the one whose point is feasible with non-negative multipliers.
fn brute_force(q: &Qp) -> [Real; NMAX] {
    let mut best = None;
    let mut chosen = [0usize; NMAX];
    fn subsets(
        q: &Qp,
        start: usize,
        depth: usize,
        chosen: &mut [usize; NMAX],
        best: &mut Option<[Real; NMAX]>,
    ) {
        if best.is_some() {
            return;
        }
        if let Some(x) = kkt(q, &chosen[..depth]) {
            *best = Some(x);
            return;
        }
        if depth == q.n {
            return;
        }
        for s in start..2 * q.m {
            chosen[depth] = s;
            subsets(q, s + 1, depth + 1, chosen, best);
        }
    }
    subsets(q, 0, 0, &mut chosen, &mut best);
    best.expect("a strictly convex feasible QP has an optimum")
}

/// The KKT point of the constraint sides `set` (side 2i: row i at hi, 2i + 1: at lo), if it
/// is the optimum (feasible, multipliers ≥ 0).
fn kkt(q: &Qp, set: &[usize]) -> Option<[Real; NMAX]> {
    let (n, k) = (q.n, set.len());
    let row = |c: usize| {
        (
            c / 2,
            if c.is_multiple_of(2) {
                1.0 as Real
            } else {
                -1.0
            },
        )
    };
    if set.windows(2).any(|w| w[0] / 2 == w[1] / 2) {
        return None;
    }
    let mut kkt = Mat::<16>::zeros(n + k, n + k).ok()?;
    let mut rhs = Mat::<16>::zeros(n + k, 1).ok()?;
    for i in 0..n {
        for j in 0..n {
            kkt.set(i, j, q.h[i * n + j]);
        }
        rhs.set(i, 0, -q.f[i]);
    }
    for (p, &c) in set.iter().enumerate() {
        let (r, _) = row(c);
        let b = if c.is_multiple_of(2) {
            q.hi[r]
        } else {
            q.lo[r]
        };
        if !b.is_finite() {
            return None;
        }
        for j in 0..n {
            kkt.set(n + p, j, q.a[r * n + j]);
            kkt.set(j, n + p, q.a[r * n + j]);
        }
        rhs.set(n + p, 0, b);
    }
    let sol = kkt.solve(&rhs).ok()?;
    // ν of row r: Hx + f + Σ ν a = 0; at hi λ = ν ≥ 0, at lo λ = −ν ≥ 0.
    for (p, &c) in set.iter().enumerate() {
        let (_, s) = row(c);
        if s * sol.at(n + p, 0) < -1e-9 {
            return None;
        }
    }
    let mut x = [0.0; NMAX];
    for (i, v) in x.iter_mut().enumerate().take(n) {
        *v = sol.at(i, 0);
    }
    for r in 0..q.m {
        let ax: Real = (0..n).map(|j| q.a[r * n + j] * x[j]).sum();
        if ax > q.hi[r] + 1e-9 || ax < q.lo[r] - 1e-9 {
            return None;
        }
    }
    Some(x)
}

#[test]
fn small_qps_agree_with_the_brute_force_optimum() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut active_seen = 0;
    for trial in 0..300 {
        let n = 1 + trial % 4;
        let m = trial % 7;
        let q = random_qp(&mut rng, n, m);
        let mut ws = Working::default();
        let (outcome, _, x) = run(&q, &mut ws);
        assert_eq!(outcome, Outcome::Solved, "trial {trial}");
        let want = brute_force(&q);
        for i in 0..n {
            assert!(
                (x[i] - want[i]).abs() <= 1e-8 * (1.0 + want[i].abs()),
                "trial {trial}: x{i} {} against {}",
                x[i],
                want[i]
            );
        }
        active_seen += ws.active().len();
    }
    assert!(
        active_seen > 200,
        "the family exercises constraints: {active_seen}"
    );
}

#[test]
fn larger_qps_meet_the_kkt_conditions() {
    let mut rng = Rng(42);
    for trial in 0..50 {
        let q = random_qp(&mut rng, NMAX, MMAX);
        let mut ws = Working::default();
        let (outcome, iterations, x) = run(&q, &mut ws);
        assert_eq!(outcome, Outcome::Solved, "trial {trial}");
        assert!(iterations <= 200);
        let (n, m) = (q.n, q.m);
        let ax = |r: usize| (0..n).map(|j| q.a[r * n + j] * x[j]).sum::<Real>();
        // Primal feasibility.
        for r in 0..m {
            assert!(
                ax(r) <= q.hi[r] + 1e-9 && ax(r) >= q.lo[r] - 1e-9,
                "{trial}: row {r}"
            );
        }
        // Stationarity Hx + f + Σ s λ a = 0, multipliers ≥ 0, active rows at their bound.
        let mut g = [0.0; NMAX];
        for i in 0..n {
            g[i] = (0..n).map(|j| q.h[i * n + j] * x[j]).sum::<Real>() + q.f[i];
        }
        for (a, &l) in ws.active().iter().zip(ws.multipliers()) {
            assert!(l >= 0.0);
            let b = if a.upper { q.hi[a.row] } else { q.lo[a.row] };
            assert!(
                (ax(a.row) - b).abs() <= 1e-9 * (1.0 + b.abs()),
                "{trial}: complementarity"
            );
            let s = if a.upper { 1.0 } else { -1.0 };
            for i in 0..n {
                g[i] += s * l * q.a[a.row * n + i];
            }
        }
        let scale = q.f.iter().fold(1.0 as Real, |s, v| s.max(v.abs()));
        assert!(
            g.iter().all(|v| v.abs() <= 1e-9 * scale),
            "{trial}: stationarity {g:?}"
        );
    }
}

#[test]
fn a_warm_start_reaches_the_same_optimum_in_fewer_iterations() {
    let mut rng = Rng(7);
    let (mut cold_total, mut warm_total) = (0, 0);
    for trial in 0..30 {
        let mut q = random_qp(&mut rng, 8, 30);
        let mut ws = Working::default();
        run(&q, &mut ws);
        // The next event's QP: the linear term moved by 1 %.
        for v in q.f.iter_mut() {
            *v *= 1.01;
        }
        let (o_cold, it_cold, x_cold) = run(&q, &mut Working::default());
        let (o_warm, it_warm, x_warm) = run(&q, &mut ws);
        assert_eq!((o_cold, o_warm), (Outcome::Solved, Outcome::Solved));
        for i in 0..8 {
            assert!(
                (x_cold[i] - x_warm[i]).abs() <= 1e-9 * (1.0 + x_cold[i].abs()),
                "{trial}"
            );
        }
        cold_total += it_cold;
        warm_total += it_warm;
    }
    assert!(
        warm_total < cold_total,
        "warm {warm_total} against cold {cold_total}"
    );
}

#[test]
fn contradictory_constraints_are_infeasible_and_a_repeated_one_is_not() {
    // x₁ ≥ 1 and x₁ ≤ −1 (two rows e₁), with H = I, f = 0.
    let mut q = Qp {
        n: 2,
        m: 2,
        h: [0.0; NMAX * NMAX],
        a: [0.0; MMAX * NMAX],
        f: [0.0; NMAX],
        lo: [0.0; MMAX],
        hi: [0.0; MMAX],
    };
    (q.h[0], q.h[3]) = (1.0, 1.0);
    (q.a[0], q.a[2]) = (1.0, 1.0);
    (q.lo[0], q.hi[0]) = (1.0, Real::INFINITY);
    (q.lo[1], q.hi[1]) = (Real::NEG_INFINITY, -1.0);
    assert_eq!(run(&q, &mut Working::default()).0, Outcome::Infeasible);
    // The same row twice, x₁ ≤ 1, with the unconstrained optimum at x₁ = 2.
    (q.lo[0], q.hi[0]) = (Real::NEG_INFINITY, 1.0);
    (q.lo[1], q.hi[1]) = (Real::NEG_INFINITY, 1.0);
    q.f[0] = -2.0;
    let (outcome, _, x) = run(&q, &mut Working::default());
    assert_eq!(outcome, Outcome::Solved);
    assert!((x[0] - 1.0).abs() < 1e-12 && x[1].abs() < 1e-12, "{x:?}");
}
