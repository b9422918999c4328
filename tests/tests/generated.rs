//! The generated crates against the compiler's own evaluation of the IR (the oracle), the
//! checked-in copies against a fresh regeneration, and the generated EKF model against the
//! runtime's generic one with finite-difference Jacobians.

use std::path::Path;

use icc::mechanics::derive;
use icc::sym::{Values, Var};

fn model(name: &str) -> icc::Designed {
    icc::load(Path::new(&format!("../models/{name}.icm")))
        .1
        .expect("valid model")
}

fn points(seed: u64, count: usize, dims: usize) -> Vec<Vec<f64>> {
    let mut s = seed;
    (0..count)
        .map(|_| {
            (0..dims)
                .map(|_| {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
                })
                .collect()
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

/// Every model with a checked-in crate: its path under `models/` and the crate's directory.
const CRATES: [(&str, &str); 18] = [
    ("rotpen", "rotpen"),
    ("rotpen_f32", "rotpen_f32"),
    ("standing", "standing"),
    ("tulip", "tulip"),
    ("cartpole", "cartpole"),
    ("arms", "arms"),
    ("upper_body", "upper_body"),
    ("arm6", "arm6"),
    ("bench/tulip3", "tulip3"),
    ("bench/chain3", "chain3"),
    ("bench/chain6", "chain6"),
    ("bench/chain12", "chain12"),
    ("bench/chain24", "chain24"),
    ("held_pendulum", "held_pendulum"),
    ("speed_motor", "speed_motor"),
    ("tank", "tank"),
    ("maglev", "maglev"),
    ("rotpen_limits", "rotpen_3v"),
];

#[test]
fn checked_in_crates_are_up_to_date() {
    for (name, dir) in CRATES {
        let m = model(name);
        let dir = Path::new("../generated").join(dir);
        let source = format!("models/{name}.icm");
        let options = icc::codegen::Options::default();
        let fresh = icc::codegen::generate(&m, Path::new(&source), &options).expect("generates");
        let again = icc::codegen::generate(&m, Path::new(&source), &options).expect("generates");
        assert_eq!(fresh, again, "generation is deterministic");
        for (file, text) in &fresh.files {
            let on_disk = std::fs::read_to_string(dir.join(file)).unwrap_or_default();
            assert!(
                on_disk == *text,
                "{}/{} is stale: run `cargo run -p icc -- build models/{name}.icm`",
                dir.display(),
                file.display()
            );
        }
        assert!(fresh.files.iter().any(|(_, t)| t.contains("#![no_std]")));
        // No file of an earlier generation is left behind (a controller since removed).
        let sources = |dir: &Path| -> Vec<std::path::PathBuf> {
            std::fs::read_dir(dir)
                .map(|d| d.flatten().map(|e| e.path()).collect())
                .unwrap_or_default()
        };
        for on_disk in sources(&dir.join("src"))
            .into_iter()
            .chain(sources(&dir.join("src/model")))
        {
            let rel = on_disk.strip_prefix(&dir).expect("under the crate");
            assert!(
                on_disk.is_dir() || fresh.files.iter().any(|(p, _)| p == rel),
                "{} is not generated any more: remove it",
                on_disk.display()
            );
        }
    }
}

#[test]
fn rotpen_functions_match_the_oracle() {
    use icc_gen_rotpen as g;
    let m = model("rotpen");
    let plant = m.plant("rotpen").unwrap();
    let mut d = derive(plant);
    let n = 4;
    let xs: Vec<Var> = (0..n as u32).map(Var::State).collect();
    let f = d.f.clone().unwrap();
    let fx = d.graph.jacobian(&f, &xs);
    for (set, p) in [
        (None, g::Params::NOMINAL),
        (Some("realtime"), g::Params::REALTIME),
    ] {
        let phi = plant.param_values(set);
        assert_eq!(p.to_array().to_vec(), phi);
        for pt in points(1, 300, 5) {
            let x = [pt[0], pt[1] * 3.0, pt[2] * 5.0, pt[3] * 5.0];
            let u = [pt[4]];
            let oracle = d.eval_f(&x, &u, &phi);
            let got = g::f(&x, &u, &p);
            for i in 0..n {
                assert!(
                    close(got[i], oracle[i]),
                    "f[{i}] at {x:?}: {} vs {}",
                    got[i],
                    oracle[i]
                );
            }
            let values = Values {
                params: phi.clone(),
                states: x.to_vec(),
                inputs: u.to_vec(),
                ..Values::default()
            };
            let jac = g::f_x(&x, &u, &p);
            for i in 0..n {
                for j in 0..n {
                    assert!(
                        close(jac[i][j], d.graph.eval(fx[i][j], &values)),
                        "f_x[{i}][{j}]"
                    );
                }
            }
        }
        let lin = icc::design::linearize(plant, &mut d, &phi);
        let a = g::a_matrix(&p);
        for i in 0..n {
            for j in 0..n {
                assert!(close(a[i][j], lin.a[i][j]), "A[{i}][{j}]");
            }
        }
    }
}

#[test]
fn rotpen_augmented_models_match_the_oracle() {
    use icc_gen_rotpen as g;
    let m = model("rotpen");
    for (name, f_aug, f_aug_x) in [
        (
            "smh_ukf",
            g::smh_ukf::design::f_aug as fn(&[f64; 6], &[f64; 1], &g::Params) -> [f64; 6],
            g::smh_ukf::design::f_aug_x as fn(&[f64; 6], &[f64; 1], &g::Params) -> [[f64; 6]; 6],
        ),
        (
            "cc_ekf",
            g::cc_ekf::design::f_aug,
            g::cc_ekf::design::f_aug_x,
        ),
    ] {
        let c = m.controller(name).unwrap();
        let plant = &m.plants[c.plant];
        let mut d = derive(plant);
        let aug = icc::design::augment(&mut d, c.estimator.as_ref().unwrap(), &c.params).unwrap();
        for pt in points(2, 300, 7) {
            let x = [
                pt[0],
                pt[1],
                pt[2] * 4.0,
                pt[3] * 4.0,
                0.2 + pt[4].abs(),
                0.2 + pt[5].abs(),
            ];
            let u = [pt[6]];
            let values = Values {
                params: c.params.clone(),
                states: x.to_vec(),
                inputs: u.to_vec(),
                ..Values::default()
            };
            let got = f_aug(
                &x,
                &u,
                &g::Params::from_array(&c.params.clone().try_into().unwrap()),
            );
            let jac = f_aug_x(
                &x,
                &u,
                &g::Params::from_array(&c.params.clone().try_into().unwrap()),
            );
            for i in 0..6 {
                assert!(
                    close(got[i], d.graph.eval(aug.f[i], &values)),
                    "{name} f_aug[{i}]"
                );
                for j in 0..6 {
                    assert!(
                        close(jac[i][j], d.graph.eval(aug.f_x[i][j], &values)),
                        "{name} f_aug_x[{i}][{j}]"
                    );
                }
            }
        }
    }
}

#[test]
fn standing_and_tulip_match_the_oracle() {
    let m = model("standing");
    let plant = m.plant("standing").unwrap();
    let mut d = derive(plant);
    let phi = plant.param_values(None);
    let lin = icc::design::linearize(plant, &mut d, &phi);
    let a = icc_gen_standing::a_matrix(&icc_gen_standing::Params::NOMINAL);
    for i in 0..4 {
        for j in 0..4 {
            assert!(close(a[i][j], lin.a[i][j]));
        }
    }
    let m = model("tulip");
    let plant = m.plant("tulip").unwrap();
    let d = derive(plant);
    let phi = plant.param_values(None);
    for pt in points(3, 100, 9) {
        let x = [pt[0] * 0.5, pt[1] * 0.5, pt[2] * 0.5, pt[3], pt[4], pt[5]];
        let u = [pt[6] * 10.0, pt[7] * 10.0, pt[8] * 10.0];
        let oracle = d.eval_f(&x, &u, &phi);
        let got = icc_gen_tulip::f(&x, &u, &icc_gen_tulip::Params::NOMINAL);
        for i in 0..6 {
            assert!(
                (got[i] - oracle[i]).abs() <= 1e-10 * (1.0 + oracle[i].abs()),
                "tulip f[{i}]: {} vs {}",
                got[i],
                oracle[i]
            );
        }
    }
    // u_eq compensates gravity at the upright pose.
    let f = icc_gen_tulip::f(
        &icc_gen_tulip::X_EQ,
        &icc_gen_tulip::U_EQ,
        &icc_gen_tulip::Params::NOMINAL,
    );
    assert!(f.iter().all(|v| v.abs() < 1e-12), "{f:?}");
}

#[test]
fn large_chain_mass_matrix_and_dynamics_match_the_oracle() {
    // Six links: the generated M comes from RNEA columns (τ(q, 0, e_j) − G), the oracle from the
    // symbolic ∂τ/∂q̈; the generated f is the articulated-body algorithm, the oracle an LU solve
    // of the oracle's M q̈ = rhs.
    let m = model("bench/chain6");
    let plant = m.plant("chain6").unwrap();
    let d = derive(plant);
    let mut solved = d.clone();
    solved.f = None;
    let mech = d.mechanical.as_ref().expect("a chain is mechanical");
    let phi = plant.param_values(None);
    let p = icc_gen_chain6::Params::NOMINAL;
    for pt in points(11, 50, 18) {
        let x: [f64; 12] = std::array::from_fn(|i| pt[i] * if i < 6 { 1.5 } else { 2.0 });
        let u: [f64; 6] = std::array::from_fn(|i| pt[12 + i] * 5.0);
        let values = Values {
            params: phi.clone(),
            coords: x[..6].to_vec(),
            vels: x[6..].to_vec(),
            inputs: u.to_vec(),
            ..Values::default()
        };
        let got = icc_gen_chain6::mass_matrix(&x, &u, &p);
        for i in 0..6 {
            for j in 0..6 {
                let want = d.graph.eval(mech.mass[i][j], &values);
                assert!(
                    (got[i][j] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "M[{i}][{j}]: {} vs {want}",
                    got[i][j]
                );
            }
        }
        let f = icc_gen_chain6::f(&x, &u, &p);
        let oracle = solved.eval_f(&x, &u, &phi);
        for i in 0..12 {
            assert!(
                (f[i] - oracle[i]).abs() <= 1e-9 * (1.0 + oracle[i].abs()),
                "f[{i}]: {} vs {}",
                f[i],
                oracle[i]
            );
        }
    }
}

/// The generated model with the runtime's finite-difference Jacobians instead of the exact ones.
struct FiniteDifference(icc_gen_rotpen::smh_ekf::design::Model);
impl ic_runtime::estimate::Model<6, 1, 2> for FiniteDifference {
    fn f(
        &self,
        x: &nalgebra::SVector<f64, 6>,
        u: &nalgebra::SVector<f64, 1>,
    ) -> nalgebra::SVector<f64, 6> {
        self.0.f(x, u)
    }
    fn h(&self, x: &nalgebra::SVector<f64, 6>) -> nalgebra::SVector<f64, 2> {
        self.0.h(x)
    }
}

/// The fused `ekf_predict` of every rotpen estimation module against the runtime's composition
/// of the same model's stage functions (`rk4_with_jacobian`, then F P Fᵀ multiplied out): a
/// second algorithm for the same numbers, at random states, inputs and covariances, with a step
/// long enough that the stage products matter.
#[test]
fn fused_ekf_prediction_equals_the_composed_one() {
    use ic_runtime::estimate::{rk4_with_jacobian, Model};
    use nalgebra::{SMatrix, SVector};
    fn check<const N: usize>(
        model: &impl Model<N, 1, 2>,
        fused: impl Fn(&[f64; N], &[[f64; N]; N], &[f64; 1], f64) -> ([f64; N], [[f64; N]; N]),
        seed: u64,
    ) {
        for p in points(seed, 30, N + 1 + N * N) {
            let mut x = [0.0; N];
            for i in 0..N {
                x[i] = 0.5 * p[i];
            }
            // Estimated parameters (after the 4 states) stay positive.
            for v in x.iter_mut().skip(4) {
                *v = 0.2 + 0.1 * v.abs();
            }
            let u = [p[N]];
            let a = SMatrix::<f64, N, N>::from_fn(|i, j| p[N + 1 + i * N + j]);
            let cov = a * a.transpose() + SMatrix::<f64, N, N>::identity();
            let rows: [[f64; N]; N] =
                core::array::from_fn(|i| core::array::from_fn(|j| cov[(i, j)]));
            let h = 0.01;
            let (xf, pf) = fused(&x, &rows, &u, h);
            let (xc, f) = rk4_with_jacobian(model, &SVector::from(x), &SVector::from(u), h);
            let pc = f * cov * f.transpose();
            for i in 0..N {
                assert!(close(xf[i], xc[i]), "x⁻[{i}]: {} vs {}", xf[i], xc[i]);
                for j in 0..N {
                    assert!(
                        (pf[i][j] - pc[(i, j)]).abs() <= 1e-11 * (1.0 + pc.abs().max()),
                        "P⁻[{i}][{j}]: {} vs {}",
                        pf[i][j],
                        pc[(i, j)]
                    );
                    assert_eq!(pf[i][j], pf[j][i], "exactly symmetric");
                }
            }
            // And the model hands it to the filter.
            let (xm, pm) = model
                .predict(&SVector::from(x), &cov, &SVector::from(u), h)
                .expect("the generated model uses its fused prediction");
            assert_eq!(xm.as_slice(), &xf[..]);
            assert!((0..N).all(|i| (0..N).all(|j| pm[(i, j)] == pf[i][j])));
        }
    }
    use icc_gen_rotpen as r;
    let params = r::Params::NOMINAL;
    check(
        &r::estimation_0::Model { params },
        |x, c, u, h| r::estimation_0::ekf_predict(x, c, u, &params, h),
        31,
    );
    check(
        &r::estimation_1::Model { params },
        |x, c, u, h| r::estimation_1::ekf_predict(x, c, u, &params, h),
        32,
    );
    check(
        &r::estimation_2::Model { params },
        |x, c, u, h| r::estimation_2::ekf_predict(x, c, u, &params, h),
        33,
    );
}

#[test]
fn generated_ekf_agrees_with_the_generic_finite_difference_ekf() {
    use ic_runtime::estimate::{Filter, Model};
    use icc_gen_rotpen::smh_ekf as c;
    let exact = c::design::Model {
        params: c::DESIGN_PARAMS,
    };
    let generic = FiniteDifference(exact);
    let mat = |m: [[f64; 6]; 6]| nalgebra::SMatrix::<f64, 6, 6>::from_fn(|i, j| m[i][j]);
    // Start near the truth: from the printed x0 (1 kg, 1 m) the filter's transient is so sensitive
    // that rounding-level Jacobian differences separate the two runs.
    let start = Filter {
        x: nalgebra::SVector::from([0.0, 0.04, 0.0, 0.0, 0.25, 0.3]),
        p: mat(c::design::P0),
        q: mat(c::design::Q),
        r: nalgebra::SMatrix::<f64, 2, 2>::from_fn(|i, j| c::design::R[i][j]),
    };
    let (mut a, mut b) = (start, start);
    let mut truth = nalgebra::SVector::<f64, 6>::from([0.0, 0.05, 0.0, 0.0, 0.23, 0.32]);
    for k in 0..2000 {
        let u = nalgebra::SVector::<f64, 1>::new(0.02 * (k as f64 * 0.01).sin());
        truth = ic_runtime::estimate::rk4(&exact, &truth, &u, c::SAMPLE);
        let y = exact.h(&truth);
        a.ekf_step(&exact, &u, &y, c::SAMPLE);
        b.ekf_step(&generic, &u, &y, c::SAMPLE);
        assert!(
            (a.x - b.x).norm() < 1e-5 * (1.0 + a.x.norm()),
            "step {k}: {} vs {}",
            a.x,
            b.x
        );
    }
}

#[test]
fn emitted_rust_for_the_standing_model() {
    // The smallest of the three crates, reviewed as a snapshot; the other two are covered by
    // `checked_in_crates_are_up_to_date` against their checked-in copies.
    let m = model("standing");
    let g = icc::codegen::generate(
        &m,
        Path::new("models/standing.icm"),
        &icc::codegen::Options::default(),
    )
    .unwrap();
    let file = |path: &str| {
        g.files
            .iter()
            .find(|(p, _)| p == Path::new(path))
            .map(|(_, t)| t.as_str())
            .expect(path)
    };
    insta::assert_snapshot!("standing_lib_rs", file("src/lib.rs"));
    insta::assert_snapshot!("standing_model_rs", file("src/model.rs"));
    insta::assert_snapshot!("standing_smh_kalman_rs", file("src/model/smh_kalman.rs"));
}

/// The generated `aba` against a second algorithm: TUlip's `f` (the adjugate inverse of M, the
/// form its crate chose) and the cart-pole's LU solve of its generated M(q) q̈ = rhs, with the
/// unactuated pendulum's effort zero.
#[test]
fn generated_aba_equals_the_adjugate_and_the_mass_matrix_solve() {
    use icc_gen_cartpole as cp;
    use icc_gen_tulip as tu;
    for pt in points(23, 100, 9) {
        let x: [f64; 6] = std::array::from_fn(|i| pt[i] * 1.5);
        let u: [f64; 3] = std::array::from_fn(|i| pt[6 + i] * 20.0);
        let p = tu::Params::NOMINAL;
        let f = tu::f(&x, &u, &p);
        let qdd = tu::aba(&[x[0], x[1], x[2]], &[x[3], x[4], x[5]], &u, &p);
        for i in 0..3 {
            assert!(
                (qdd[i] - f[3 + i]).abs() <= 1e-10 * (1.0 + f[3 + i].abs()),
                "TUlip q̈{i}: {} vs {}",
                qdd[i],
                f[3 + i]
            );
        }
        let (xc, uc) = ([x[0] * 0.2, x[1], x[3], x[4]], [u[0]]);
        let pc = cp::Params::NOMINAL;
        let m = cp::mass_matrix(&xc, &uc, &pc);
        let r = cp::rhs(&xc, &uc, &pc);
        let solved = nalgebra::Matrix2::new(m[0][0], m[0][1], m[1][0], m[1][1])
            .lu()
            .solve(&nalgebra::Vector2::new(r[0], r[1]))
            .expect("M is regular");
        let qdd = cp::aba(&[xc[0], xc[1]], &[xc[2], xc[3]], &[uc[0], 0.0], &pc);
        for i in 0..2 {
            assert!(
                (qdd[i] - solved[i]).abs() <= 1e-10 * (1.0 + solved[i].abs()),
                "cart-pole q̈{i}: {} vs {}",
                qdd[i],
                solved[i]
            );
        }
    }
}

/// The standing model's observers are designed offline (`OBSERVER_*`, so `new()` designs
/// nothing): the numbers the runtime's own design gives at start-up, to the bit, and the exact
/// ZOH discretisation of the observer x̂' = (A − LC) x̂ + B u + L y, with the offline gain L,
/// by a second algorithm (nalgebra's matrix exponential of the block [[A − LC, B, L], 0]·h).
#[test]
fn standing_observers_are_the_runtime_design_and_the_exact_discretisation() {
    use ic_runtime::dense::Mat;
    use icc_gen_standing as g;
    use nalgebra::DMatrix;
    fn dense<const R: usize, const C: usize>(m: &[[f64; C]; R]) -> Mat<16> {
        Mat::from_fn(R, C, |i, j| m[i][j]).unwrap()
    }
    fn dyn_matrix<const R: usize, const C: usize>(m: &[[f64; C]; R]) -> DMatrix<f64> {
        DMatrix::from_fn(R, C, |i, j| m[i][j])
    }
    fn same<const R: usize, const C: usize>(got: &[[f64; C]; R], want: &Mat<16>, what: &str) {
        assert_eq!((want.rows(), want.cols()), (R, C), "{what}");
        for (i, row) in got.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert_eq!(v.to_bits(), want.at(i, j).to_bits(), "{what}[{i}][{j}]");
            }
        }
    }
    /// e^{[[F, G], [0, 0]]·h} by nalgebra: [Φ, Γ] are its first rows.
    fn block_exp(f: &DMatrix<f64>, g: &DMatrix<f64>, h: f64) -> DMatrix<f64> {
        let (n, k) = (f.nrows(), g.ncols());
        let mut big = DMatrix::zeros(n + k, n + k);
        big.view_mut((0, 0), (n, n)).copy_from(f);
        big.view_mut((0, n), (n, k)).copy_from(g);
        (big * h).exp()
    }
    /// `got` against the block of `e` from column `col`, to 1e-12.
    fn near<const R: usize, const C: usize>(got: &[[f64; C]; R], e: &DMatrix<f64>, col: usize) {
        for (i, row) in got.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let want = e[(i, col + j)];
                assert!(
                    (v - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "[{i}][{}]: {v} vs {want}",
                    col + j
                );
            }
        }
    }
    use g::smh_kalman as k;
    use g::smh_luenberger as lu;
    let d = model("standing");
    let l = ic_runtime::design::observer_gain(
        &dense(&lu::design::A0),
        &dense(&lu::design::C0),
        &dense(&lu::design::Q),
        &dense(&lu::design::R),
    )
    .unwrap();
    let [phi, gamma_u, gamma_y] = ic_runtime::design::luenberger_discrete(
        &dense(&lu::design::A0),
        &dense(&lu::design::B0),
        &dense(&lu::design::C0),
        &l,
        lu::SAMPLE,
    )
    .unwrap();
    same(&lu::design::OBSERVER_PHI, &phi, "Φ_o");
    same(&lu::design::OBSERVER_GAMMA_U, &gamma_u, "Γ_u");
    same(&lu::design::OBSERVER_GAMMA_Y, &gamma_y, "Γ_y");
    let offline = icc::design::offline(&d, d.controller("smh_luenberger").unwrap()).unwrap();
    let l = offline.l.expect("an observer gain");
    let l = DMatrix::from_fn(4, 1, |i, j| l[i][j]);
    let (a, c) = (dyn_matrix(&lu::design::A0), dyn_matrix(&lu::design::C0));
    let e = block_exp(
        &(&a - &l * &c),
        &DMatrix::from_fn(4, 2, |i, j| {
            if j == 0 {
                lu::design::B0[i][0]
            } else {
                l[(i, 0)]
            }
        }),
        lu::SAMPLE,
    );
    near(&lu::design::OBSERVER_PHI, &e, 0);
    near(&lu::design::OBSERVER_GAMMA_U, &e, 4);
    near(&lu::design::OBSERVER_GAMMA_Y, &e, 5);
    // The Kalman filter's model is the plant's ZOH discretisation (Φ, Γ) = e^{[[A, B], 0]h}.
    let (phi, gamma) =
        ic_runtime::expm::zoh(&dense(&k::design::A0), &dense(&k::design::B0), k::SAMPLE).unwrap();
    same(&k::design::OBSERVER_PHI, &phi, "Φ");
    same(&k::design::OBSERVER_GAMMA, &gamma, "Γ");
    let e = block_exp(
        &dyn_matrix(&k::design::A0),
        &dyn_matrix(&k::design::B0),
        k::SAMPLE,
    );
    near(&k::design::OBSERVER_PHI, &e, 0);
    near(&k::design::OBSERVER_GAMMA, &e, 4);
}

/// The checked-in crates read as a person would write them: no `2usize` literals, no
/// `let _ = (x, u, p);` to silence arguments a function does not read (they are `_u`), and
/// no `unused_parens` allowance (rustc's lint then checks, in every workspace build, that
/// no parenthesis is redundant).
#[test]
fn generated_code_has_no_suffixes_silenced_arguments_or_allowed_parens() {
    let mut files = 0;
    for (_, dir) in CRATES {
        let src = Path::new("../generated").join(dir).join("src");
        let modules = std::fs::read_dir(src.join("model"))
            .map(|d| d.flatten().map(|e| e.path()).collect::<Vec<_>>())
            .unwrap_or_default();
        for path in [src.join("lib.rs"), src.join("model.rs")]
            .into_iter()
            .chain(modules)
        {
            let text = std::fs::read_to_string(&path).expect("a source file");
            let suffixed = text
                .match_indices("usize")
                .filter(|(i, _)| text[..*i].ends_with(|c: char| c.is_ascii_digit()))
                .count();
            assert_eq!(
                suffixed,
                0,
                "{}: integer literals with a usize suffix",
                path.display()
            );
            assert!(!text.contains("let _ = ("), "{}", path.display());
            assert!(!text.contains("unused_parens"), "{}", path.display());
            files += 1;
        }
    }
    assert!(files > 3 * CRATES.len(), "{files} files read");
}

/// The names a Rust source defines at its top level or in a module one level in (a
/// controller's `design`) — `pub const`, `pub type`, `pub struct`, `pub fn` — and the sibling
/// modules it re-exports (`pub use super::m::*;`).
fn defined(text: &str) -> (Vec<String>, Vec<String>) {
    let mut names = Vec::new();
    let mut glob = Vec::new();
    for line in text.lines() {
        let line = line.strip_prefix("    ").unwrap_or(line);
        for kw in [
            "pub const ",
            "pub type ",
            "pub struct ",
            "pub fn ",
            "pub mod ",
        ] {
            if let Some(rest) = line.strip_prefix(kw) {
                names.push(
                    rest.chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_')
                        .collect(),
                );
            }
        }
        // A controller's `design` submodule re-exports its shared modules from two levels up.
        let line = line.replacen("pub use super::super::", "pub use super::", 1);
        if let Some(m) = line
            .strip_prefix("pub use super::")
            .and_then(|r| r.strip_suffix("::*;"))
        {
            glob.push(m.to_string());
        }
    }
    (names, glob)
}

/// The constants a doc names in backticks: `SAMPLE`, `DESIGN_*` (a family), `super::X_EQ`.
fn named_constants(doc: &str) -> Vec<String> {
    doc.split('`')
        .skip(1)
        .step_by(2)
        .map(|s| s.trim_start_matches("super::"))
        .filter(|s| {
            let body = s.trim_end_matches('*');
            body.len() > 1
                && body.starts_with(|c: char| c.is_ascii_uppercase())
                && body
                    .chars()
                    .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
        })
        .map(str::to_string)
        .collect()
}

/// Every doc sentence's facts hold in every checked-in crate: each constant a module's doc
/// names in capitals (`OBSERVER_*`, `X_OP`, `ACTUATOR_LIMIT`) exists in the module, in what it
/// re-exports or in the plant's items, and the crate header's counts are the crate's sizes.
#[test]
fn the_docs_name_only_constants_the_crates_define() {
    let mut checked = 0;
    for (_, dir) in CRATES {
        let src = Path::new("../generated").join(dir).join("src");
        let read = |p: &Path| std::fs::read_to_string(p).expect("a source file");
        let plant = read(&src.join("model.rs"));
        let (plant_names, _) = defined(&plant);
        let files: Vec<std::path::PathBuf> = std::fs::read_dir(src.join("model"))
            .map(|d| d.flatten().map(|e| e.path()).collect())
            .unwrap_or_default();
        let modules: Vec<(String, String)> = files
            .iter()
            .map(|p| {
                (
                    p.file_stem().unwrap().to_string_lossy().into_owned(),
                    read(p),
                )
            })
            .collect();
        let names_of = |text: &str| -> Vec<String> {
            let (mut names, globs) = defined(text);
            for g in globs {
                if let Some((_, t)) = modules.iter().find(|(m, _)| *m == g) {
                    names.extend(defined(t).0);
                }
            }
            names.extend(plant_names.iter().cloned());
            names
        };
        let holds = |name: &str, names: &[String]| match name.strip_suffix('*') {
            Some(family) => names.iter().any(|n| n.starts_with(family)),
            None => names.iter().any(|n| n == name),
        };
        let controllers: Vec<Vec<String>> = modules
            .iter()
            .filter(|(_, t)| t.contains("pub type Controller"))
            .map(|(_, t)| names_of(t))
            .collect();
        for (module, text) in &modules {
            let doc: String = text.lines().filter_map(|l| l.strip_prefix("//!")).collect();
            let names = names_of(text);
            for c in named_constants(&doc) {
                assert!(
                    holds(&c, &names),
                    "{dir}::{module}: its doc names `{c}`, which it lacks"
                );
                checked += 1;
            }
        }
        // The crate's doc: the plant's items, or what every controller module has.
        let lib = read(&src.join("lib.rs"));
        let doc: String = lib.lines().filter_map(|l| l.strip_prefix("//!")).collect();
        for c in named_constants(&doc) {
            let everywhere = !controllers.is_empty() && controllers.iter().all(|n| holds(&c, n));
            assert!(
                holds(&c, &plant_names) || everywhere,
                "{dir}: the crate doc names `{c}`"
            );
            checked += 1;
        }
        let size = |konst: &str| -> usize {
            let at = plant
                .find(&format!("pub const {konst}: usize = "))
                .expect(konst);
            let rest = &plant[at + konst.len() + 20..];
            rest[..rest.find(';').unwrap()].parse().expect("a size")
        };
        let count = |n: usize, noun: &str| format!("{n} {noun}{}", if n == 1 { "" } else { "s" });
        let header = format!(
            "{}, {}, {}, {}.",
            count(size("N_STATES"), "state"),
            count(size("N_INPUTS"), "input"),
            count(size("N_OUTPUTS"), "output"),
            count(size("N_PARAMS"), "parameter")
        );
        assert!(
            lib.contains(&header),
            "{dir}: the header does not say {header}"
        );
        // icc designs offline in f64 whatever the crate computes in: no doc says otherwise.
        for (module, text) in &modules {
            for line in text.lines().filter(|l| l.contains("offline")) {
                assert!(
                    !line.contains("in f32"),
                    "{dir}::{module}: a doc says the offline design is in f32: {line}"
                );
            }
        }
    }
    assert!(checked > 100, "{checked} names checked");
}
