//! Derivation cost against chain length: N-link planar chains through RNEA and through the
//! Lagrangian path, and the rotational pendulum end to end.
//!
//! Run: `cargo run --release -p icc --example derive_chains`

use std::time::{Duration, Instant};

use icc::ir::{Chain, Expr, Joint, JointKind, Link};
use icc::mechanics::{chain_lagrangian, rnea};
use icc::sym::Graph;

fn planar_chain(n: usize) -> Chain {
    let num = Expr::Num;
    Chain {
        gravity: [0.0, 0.0, -9.81],
        joints: (0..n)
            .map(|i| Joint {
                name: format!("q{i}"),
                kind: JointKind::Revolute,
                axis: 1,
                limit: None,
            })
            .collect(),
        links: (0..n)
            .map(|i| Link {
                name: format!("l{i}"),
                mass: num(1.0 + 0.1 * i as f64),
                length: num(0.3),
                com: [num(0.01), num(0.0), num(0.15)],
                inertia: [num(0.0075), num(0.0075), num(0.0)],
                parent: i.checked_sub(1),
                origin: [num(0.0), num(0.0), num(if i == 0 { 0.0 } else { 0.3 })],
            })
            .collect(),
        actuated: (0..n).collect(),
        equilibrium: vec![0.0; n],
        output_joints: (0..n).collect(),
    }
}

fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (Duration, T) {
    let mut best = Duration::MAX;
    let mut out = None;
    for _ in 0..runs {
        let t = Instant::now();
        let r = f();
        best = best.min(t.elapsed());
        out = Some(r);
    }
    (best, out.expect("at least one run"))
}

fn main() {
    let rotpen = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/rotpen.icm");
    let (t, size) = best_of(20, || {
        let (_, model) = icc::load(&rotpen);
        let model = model.expect("valid");
        let plant = model.plant("rotpen").expect("rotpen");
        let mut d = icc::mechanics::derive(plant);
        let _ = icc::design::linearize(plant, &mut d, &plant.param_values(None));
        d.size()
    });
    println!(
        "rotpen: check + derive + linearise {:.2} ms, f/h size {size} nodes\n",
        t.as_secs_f64() * 1e3
    );
    println!(
        "| N | RNEA τ(q,q̇,q̈) ms | RNEA nodes | nodes/N | Lagrangian M,C,G ms | Lagrangian nodes |"
    );
    println!("|---|---|---|---|---|---|");
    let mut lagrange_too_slow = false;
    for n in 1..=12 {
        let chain = planar_chain(n);
        let (t_rnea, size_rnea) = best_of(5, || {
            let mut g = Graph::new();
            let tau = rnea(&mut g, &chain);
            g.dag_size(&tau)
        });
        let lagrange = if lagrange_too_slow {
            None
        } else {
            let (t, size) = best_of(1, || {
                let mut g = Graph::new();
                let m = chain_lagrangian(&mut g, &chain);
                let roots: Vec<_> = m
                    .mass
                    .iter()
                    .flatten()
                    .chain(&m.coriolis)
                    .chain(&m.gravity)
                    .copied()
                    .collect();
                g.dag_size(&roots)
            });
            lagrange_too_slow = t > Duration::from_secs(20);
            Some((t, size))
        };
        let (lt, ls) = lagrange.map_or(("skipped".into(), "-".into()), |(t, s)| {
            (format!("{:.1}", t.as_secs_f64() * 1e3), s.to_string())
        });
        println!(
            "| {n} | {:.2} | {size_rnea} | {:.0} | {lt} | {ls} |",
            t_rnea.as_secs_f64() * 1e3,
            size_rnea as f64 / n as f64
        );
    }
    // Spatial chains (axes alternating y, x) through the whole plant path: derivation (RNEA,
    // M(q), the chain's energies) and the linearisation at the equilibrium, timed apart.
    println!("\n| N | derive ms | linearise ms | linearise / N² µs |");
    println!("|---|---|---|---|");
    for n in [12, 24, 48, 96] {
        let mut text = String::from("plant chain {\n    gravity = (0, 0, -9.81)\n");
        for i in 1..=n {
            let axis = if i % 2 == 1 { "y" } else { "x" };
            text.push_str(&format!(
                "    joint j{i} revolute {axis}\n    link l{i} {{ mass = 1 kg, length = 0.3 m, inertia = rod }}\n"
            ));
        }
        text.push_str("    output j1\n}\n");
        let (_, model) = icc::load_str(std::path::Path::new("chain.icm"), &text);
        let model = model.expect("the chain checks");
        let plant = &model.plants[0];
        let params = plant.param_values(None);
        let (t_derive, mut d) = best_of(3, || icc::mechanics::derive(plant));
        let (t_lin, _) = best_of(3, || icc::design::linearize(plant, &mut d, &params));
        println!(
            "| {n} | {:.1} | {:.1} | {:.2} |",
            t_derive.as_secs_f64() * 1e3,
            t_lin.as_secs_f64() * 1e3,
            t_lin.as_secs_f64() * 1e6 / (n * n) as f64
        );
    }
}
