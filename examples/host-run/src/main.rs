//! A host program as a user writes it: the §5.4 adaptive SMH controller `rt_smh_ekf` of the
//! generated crate `icc-gen-rotpen`, stepped at 1 kHz against a rig that speaks icc's UDP
//! protocol (docs/protocol.md) — the Quanser pendulum behind a bridge, or `icc serve-plant`.
//!
//! ```sh
//! icc serve-plant models/rotpen.icm --scenario realtime_protocol --listen 127.0.0.1:18000 --protocol udp
//! cargo run --release --manifest-path examples/host-run/Cargo.toml -- 127.0.0.1:18000 10
//! ```
//!
//! Each sample: the newest measurement (NaN while stale: the EKF predicts only), the controller's
//! torque, the motor voltage of (5.13) at the estimated state, limited to ±10 V, sent; the safe
//! output when the link is stale or the command is not finite (the runtime's `LinkBackend`).
//! Prints one summary line; exits 0 if the measured pendulum angle stayed within 20° after the
//! first second, 1 if not, 2 on bad arguments or a socket error.

use std::time::Duration;

use ic_runtime::backend::Backend;
use ic_host::link::LinkBackend;
use ic_runtime::nalgebra::SVector;
use ic_host::udp::{Endpoint, UdpLink};
use icc_gen_rotpen as plant;
use plant::rt_smh_ekf as controller;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(addr), seconds) = (
        args.get(1)
            .and_then(|a| a.parse::<std::net::SocketAddr>().ok()),
        args.get(2).map_or(Some(10.0), |s| s.parse::<f64>().ok()),
    ) else {
        eprintln!("usage: host-run HOST:PORT [SECONDS]");
        std::process::exit(2);
    };
    let Some(seconds) = seconds.filter(|s| s.is_finite() && *s > 0.0 && *s < 1e6) else {
        eprintln!("SECONDS must be a positive number");
        std::process::exit(2);
    };
    let endpoint = match Endpoint::bind("0.0.0.0:0", Some(addr), Duration::from_millis(20)) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("cannot open a UDP socket: {e}");
            std::process::exit(2);
        }
    };
    let mut rig = LinkBackend::<_, 1, { plant::N_OUTPUTS }>::new(
        UdpLink::controller(endpoint),
        Duration::from_secs_f64(controller::SAMPLE),
        Duration::from_secs_f64(seconds),
        [0.0], // 0 V: the safe output of the voltage the rig takes
    );
    let mut ctrl = match controller::new() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("the design failed: {e}");
            std::process::exit(2);
        }
    };
    let (lo, hi) = plant::ACTUATOR_LIMIT;
    let w = SVector::<f64, { plant::N_OUTPUTS }>::zeros();
    let (mut max_alpha, mut events, mut measured) = (0.0f64, 0u64, 0u64);
    while let Some(t) = rig.tick() {
        let y = rig.read();
        let report = ctrl.step(t, &SVector::from(y), &w);
        events += u64::from(report.output.event);
        // The voltage that realises the torque, at the estimated state (5.13), limited.
        let x_hat: [f64; plant::N_STATES] = ctrl.state().into();
        let u: [f64; plant::N_INPUTS] = report.output.u.into();
        let volts = plant::actuator(&x_hat, &u, &controller::DESIGN_PARAMS)[0];
        rig.write(&[if volts.is_finite() {
            volts.clamp(lo, hi)
        } else {
            0.0
        }]);
        if y[1].is_finite() {
            measured += 1;
            if t >= 1.0 {
                max_alpha = max_alpha.max(y[1].abs());
            }
        }
    }
    let link = rig.link_stats();
    println!(
        "samples {} measured {measured} events {events} redesigns {} max_alpha_deg {:.3} deadline_misses {} lost {}",
        rig.stats.samples,
        ctrl.redesigns,
        max_alpha.to_degrees(),
        rig.stats.deadline_misses,
        link.lost
    );
    let up = measured > 0 && max_alpha.to_degrees() < 20.0;
    std::process::exit(if up { 0 } else { 1 });
}
