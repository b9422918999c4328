//! The Riccati solvers on the standard benchmark collections, as scipy's own test suite holds
//! them (`scipy/linalg/tests/test_solvers.py`; exported to `tests/data/*.json` by
//! `tests/data/export_are.py`): CAREX for the continuous equation the LQR design solves, DAREX
//! (and the other discrete cases of that file) for the discrete equation of the Kalman gain.
//! The residual is measured exactly as scipy measures it, and each case must reach scipy's
//! required accuracy; where scipy marks a case as a known failure, icc must do no worse than the
//! accuracy scipy's required-decimals list would have asked for, or simply solve it.
//!
//! `cargo test -p icc --test riccati -- --nocapture` prints the table of the closing note.

use ic_runtime::dense::Mat;
use nalgebra::DMatrix;
use serde_json::Value;

/// 2 × 64: the Hamiltonian of the largest case.
const S: usize = 128;

fn load(name: &str) -> Vec<Value> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/");
    let text = std::fs::read_to_string(format!("{path}{name}")).expect("the exported cases");
    let v: Value = serde_json::from_str(&text).expect("JSON");
    v["cases"].as_array().expect("cases").clone()
}

fn dm(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = v
        .as_array()
        .expect("rows")
        .iter()
        .map(|r| {
            r.as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_f64().expect("number"))
                .collect()
        })
        .collect();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// A case's (A, B, Q, R).
fn matrices(case: &Value) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    (
        dm(&case["a"]),
        dm(&case["b"]),
        dm(&case["q"]),
        dm(&case["r"]),
    )
}

fn to_mat(m: &DMatrix<f64>) -> Mat<S> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)]).expect("fits")
}

fn from_mat(m: &Mat<S>) -> DMatrix<f64> {
    DMatrix::from_fn(m.rows(), m.cols(), |i, j| m.at(i, j))
}

fn min_eig(m: &DMatrix<f64>) -> f64 {
    let sym = (m + m.transpose()) * 0.5;
    sym.symmetric_eigenvalues().min()
}

/// Whether Q has an eigenvalue below zero beyond rounding (not an LQR weight or covariance).
fn indefinite(q: &DMatrix<f64>) -> bool {
    min_eig(q) < -1e-12 * q.norm().max(1.0)
}

/// max |XA + AᵀX − XBR⁻¹BᵀX + Q|, the residual scipy's test measures.
fn care_residual(
    x: &DMatrix<f64>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> f64 {
    let xb = x * b;
    let res = x * a + a.transpose() * x + q
        - &xb * r.clone().lu().solve(&xb.transpose()).expect("R invertible");
    res.amax()
}

/// On a thread with a stack for 128 × 128 matrices.
fn big_stack<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(512 << 20)
            .spawn_scoped(s, f)
            .expect("thread")
            .join()
            .expect("no panic")
    })
}

/// The decimals scipy's `assert_array_almost_equal(res, 0, decimal=d)` would grant: the largest
/// d with max|res| < 1.5·10^-d.
fn decimals(max_abs: f64) -> f64 {
    if max_abs == 0.0 {
        return 99.0;
    }
    (-(max_abs / 1.5).log10()).floor()
}

#[test]
fn carex_cases_reach_scipys_accuracy() {
    let cases = load("carex.json");
    let mut failures = Vec::new();
    println!("| CAREX | n | m | decimals icc | scipy requires | scipy reaches | time |");
    println!("|---|---|---|---|---|---|---|");
    for case in &cases {
        let (a, b, q, r) = matrices(case);
        let id = case["case"].as_u64().unwrap_or(0);
        let n = a.nrows();
        if indefinite(&q) {
            // An indefinite Q is not an LQR weight; icc check refuses it (with its eigenvalue).
            println!(
                "| {id} | {n} | {} | Q indefinite (λ_min {:.1e}): refused | | | |",
                b.ncols(),
                min_eig(&q)
            );
            continue;
        }
        let start = std::time::Instant::now();
        let sol = big_stack(|| {
            ic_runtime::care::care(&to_mat(&a), &to_mat(&b), &to_mat(&q), &to_mat(&r))
                .map(|s| from_mat(&s.p))
        });
        let time = start.elapsed();
        let required = case["min_decimal"].as_f64();
        let got = match &sol {
            Ok(x) => decimals(care_residual(x, &a, &b, &q, &r)),
            Err(_) => f64::NEG_INFINITY,
        };
        println!(
            "| {id} | {n} | {} | {} | {} | {} | {:.1} ms |",
            b.ncols(),
            match &sol {
                Ok(_) => format!("{got}"),
                Err(e) => format!("failed: {e}"),
            },
            required.map_or("none (known failure)".into(), |d| format!("{d}")),
            case["scipy_achieved"],
            time.as_secs_f64() * 1e3
        );
        // scipy's list of required decimals, or for its known failures what scipy reaches.
        let floor = required.or_else(|| case["scipy_achieved"].as_f64());
        match floor {
            Some(d) if got < d => failures.push(format!(
                "CAREX {id}: {got} decimals, scipy requires or reaches {d}"
            )),
            _ => {}
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn darex_cases_reach_scipys_accuracy() {
    let cases = load("darex.json");
    let mut failures = Vec::new();
    println!("| DARE | n | m | max abs residual icc | scipy requires | scipy reaches | time |");
    println!("|---|---|---|---|---|---|---|");
    for case in &cases {
        let (a, b, q, r) = matrices(case);
        let id = case["case"].as_u64().unwrap_or(0);
        if min_eig(&r) <= 0.0 || indefinite(&q) {
            // R ⪰̸ 0 or an indefinite Q: not a covariance pair; icc check refuses it.
            println!(
                "| {id} | {} | {} | not a covariance pair (R or Q) | | | |",
                a.nrows(),
                b.ncols()
            );
            continue;
        }
        let start = std::time::Instant::now();
        let sol = big_stack(|| {
            ic_runtime::care::dare(&to_mat(&a), &to_mat(&b), &to_mat(&q), &to_mat(&r))
                .map(|x| from_mat(&x))
        });
        let time = start.elapsed();
        let tol = case["max_tol"].as_f64().expect("a tolerance");
        let worst = match &sol {
            Ok(x) => {
                let (xa, xb) = (x * &a, x * &b);
                let s = &r + b.transpose() * &xb;
                let res = a.transpose() * &xa - x + &q
                    - a.transpose() * &xb * s.lu().solve(&(b.transpose() * &xa)).expect("S");
                res.amax()
            }
            Err(_) => f64::INFINITY,
        };
        println!(
            "| {id} | {} | {} | {} | {tol:.1e} | {} | {:.1} ms |",
            a.nrows(),
            b.ncols(),
            match &sol {
                Ok(_) => format!("{worst:.1e}"),
                Err(e) => format!("failed: {e}"),
            },
            case["scipy_achieved"],
            time.as_secs_f64() * 1e3
        );
        if worst > tol {
            failures.push(format!("DARE case {id}: residual {worst:e} above {tol:e}"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A case written as a user would write it: a state-space plant with C = I and a continuous LQR
/// controller, sampled at 1 ms — or, for a plant too fast to sample at 1 ms (the controller
/// runs e^{Ah}: CAREX 12's ‖A‖ ~ 3e6 s⁻¹ overflows it), at a tenth of 1/‖A‖∞.
fn as_model(case: &Value) -> String {
    let (a, b, q, r) = matrices(case);
    let (n, m) = (a.nrows(), b.ncols());
    let speed = (0..n)
        .map(|i| (0..n).map(|j| a[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let sample = if speed * 1e-3 > 1.0 {
        format!("{:e} s", 0.1 / speed)
    } else {
        "1 ms".to_string()
    };
    let mat = |x: &DMatrix<f64>| {
        let rows: Vec<String> = (0..x.nrows())
            .map(|i| {
                (0..x.ncols())
                    .map(|j| format!("{:e}", x[(i, j)]))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .collect();
        format!("[{}]", rows.join("; "))
    };
    let states: Vec<String> = (1..=n).map(|i| format!("x{i}")).collect();
    let inputs: Vec<String> = (1..=m).map(|i| format!("u{i}")).collect();
    let id = DMatrix::<f64>::identity(n, n);
    format!(
        "plant carex {{\n state {s}\n input {u}\n output {s}\n A = {a}\n B = {b}\n C = {c}\n}}\n\
         controller lqr for carex {{\n sample {sample}\n lqr Q = {q}, R = {r}\n continuous\n}}\n",
        s = states.join(", "),
        u = inputs.join(", "),
        a = mat(&a),
        b = mat(&b),
        c = mat(&id),
        q = mat(&q),
        r = mat(&r),
    )
}

#[test]
fn every_carex_case_through_icc_check_and_icc_design() {
    // As `icc design` runs them: the model checked (PBH, dimensions, the offline design), then
    // designed; the Riccati solution P it reports meets the same accuracy as above.
    let mut failures = Vec::new();
    for case in &load("carex.json") {
        let id = case["case"].as_u64().unwrap_or(0);
        let (a, b, q, r) = matrices(case);
        if indefinite(&q) {
            continue;
        }
        let text = as_model(case);
        let path = std::path::PathBuf::from(format!("carex{id}.icm"));
        let (map, result) = icc::load_str(&path, &text);
        let model = match result {
            Ok(m) => m,
            Err(icc::CheckError::Invalid(d)) => {
                failures.push(format!(
                    "CAREX {id}: {}",
                    icc::diag::render(&map, &d, false)
                ));
                continue;
            }
            Err(icc::CheckError::Io(e) | icc::CheckError::Bug(e)) => panic!("{e}"),
        };
        let d = match icc::design::offline(&model, &model.controllers[0]) {
            Ok(d) => d,
            Err(e) => {
                failures.push(format!("CAREX {id}: {e}"));
                continue;
            }
        };
        let n = a.nrows();
        let x = DMatrix::from_fn(n, n, |i, j| d.p[i][j]);
        let worst = care_residual(&x, &a, &b, &q, &r);
        let floor = case["min_decimal"]
            .as_f64()
            .or_else(|| case["scipy_achieved"].as_f64());
        if floor.is_some_and(|want| decimals(worst) < want) {
            failures.push(format!("CAREX {id}: residual {worst:e}"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn lyapunov_solvers_agree_with_a_kronecker_solve_on_random_stable_systems() {
    // Fᵀ X + X F + Q = 0 ⇔ (I ⊗ Fᵀ + Fᵀ ⊗ I) vec X = −vec Q, solved by LU on the n² unknowns;
    // F = M − (α + max Re λ(M)) I is stable with margin α, Q = W Wᵀ. A fixed generator so the
    // systems are the same on every run.
    let mut seed = 0x2545_F491_4F6C_DD1Du64;
    let mut uniform = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for n in [1, 2, 3, 5, 6, 7, 10, 16] {
        for _ in 0..5 {
            let m = DMatrix::from_fn(n, n, |_, _| uniform());
            let shift = m
                .complex_eigenvalues()
                .iter()
                .map(|z| z.re)
                .fold(f64::MIN, f64::max);
            let f = &m - DMatrix::identity(n, n) * (shift + 0.1);
            let w = DMatrix::from_fn(n, n, |_, _| uniform());
            let q = &w * w.transpose();
            let ft = f.transpose();
            let kron = DMatrix::from_fn(n * n, n * n, |r, c| {
                let (i, j, k, l) = (r % n, r / n, c % n, c / n);
                (if j == l { ft[(i, k)] } else { 0.0 }) + (if i == k { ft[(j, l)] } else { 0.0 })
            });
            let rhs = DMatrix::from_fn(n * n, 1, |r, _| -q[(r % n, r / n)]);
            let vec_x = kron.lu().solve(&rhs).expect("a unique solution");
            let want = DMatrix::from_fn(n, n, |i, j| vec_x[(i + j * n, 0)]);
            let got = big_stack(|| {
                ic_runtime::care::lyapunov(&to_mat(&f), &to_mat(&q)).map(|x| from_mat(&x))
            })
            .expect("solved");
            let err = (&got - &want).amax() / want.amax();
            assert!(err < 1e-9, "n = {n}: relative difference {err:e}");
        }
    }
}
