//! A host program whose controller is generated at build time: it balances the simulated
//! rotational pendulum for two seconds with the §5.3 SMH/EKF controller and prints the result.

#[allow(
    clippy::all,
    clippy::pedantic,
    non_snake_case,
    unused_parens,
    dead_code,
    missing_docs
)]
mod rotpen {
    include!(concat!(env!("OUT_DIR"), "/rotpen.rs"));
}

fn main() {
    let mut ctrl = match rotpen::smh_ekf::new() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("the design failed: {e:?}");
            std::process::exit(1);
        }
    };
    let p = rotpen::Params::NOMINAL;
    let h = rotpen::smh_ekf::SAMPLE;
    let mut x = [0.0, 0.05, 0.0, 0.0];
    ctrl.filter.x = nalgebra::SVector::from([x[0], x[1], x[2], x[3], p.m_p, p.l_p]);
    let mut events = 0;
    for k in 0..2000 {
        let y = rotpen::h(&x, &[0.0], &p);
        let report = ctrl.step(
            k as f64 * h,
            &nalgebra::SVector::from(y),
            &nalgebra::SVector::zeros(),
        );
        events += usize::from(report.output.event);
        let u: [f64; 1] = report.output.u.into();
        // Explicit Euler with 10 sub-steps is plenty for a demonstration.
        for _ in 0..10 {
            let dx = rotpen::f(&x, &u, &p);
            for i in 0..4 {
                x[i] += h / 10.0 * dx[i];
            }
        }
    }
    println!(
        "after 2 s: alpha = {:.4} deg, {events} events",
        x[1].to_degrees()
    );
}
