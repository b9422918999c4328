//! Hardware in the loop over loopback: the rotational pendulum's nonlinear model served in real
//! time behind icc's UDP protocol (`ic_host::link::serve`), the generated §5.4 SMH/EKF
//! controller on the other end through `LinkBackend`, with faults injected on both directions
//! (loss, corruption, duplication, reordering, an outage).
//! Binds only 127.0.0.1, runs a few seconds, and joins its threads.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use ic_host::link::{serve, Faults, Link, LinkBackend, LoopStats};
use ic_host::quarc::{Layout, QuarcClient, QuarcServer};
use ic_host::udp::{Endpoint, UdpLink};
use ic_runtime::backend::Backend;
use icc_gen_rotpen as g;

/// Wraps the rig to record the largest |α| the real plant reaches.
struct Watched<B> {
    rig: B,
    max_alpha: Arc<Mutex<f64>>,
}

impl<B: Backend<1, 2>> Backend<1, 2> for Watched<B> {
    fn tick(&mut self) -> Option<f64> {
        self.rig.tick()
    }
    fn read(&mut self) -> [f64; 2] {
        let y = self.rig.read();
        if let Ok(mut m) = self.max_alpha.lock() {
            *m = m.max(y[1].abs());
        }
        y
    }
    fn write(&mut self, u: &[f64; 1]) {
        self.rig.write(u)
    }
}

/// Real-time runs take turns (two at once on two cores would measure each other).
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

struct Outcome {
    max_alpha: f64,
    controller: LoopStats,
    plant: LoopStats,
    link: ic_runtime::protocol::LinkStats,
}

/// Runs `seconds` of the §5.4 controller against the served plant from α = 3°, over UDP.
fn hil(seconds: f64, to_plant: Faults, to_controller: Faults) -> Outcome {
    let watchdog = Duration::from_millis(20);
    let mut plant_link = Endpoint::bind("127.0.0.1:0", None, watchdog).expect("bind");
    plant_link.set_faults(to_controller);
    let plant_addr = plant_link.local_addr().expect("address");
    let mut link = Endpoint::bind("127.0.0.1:0", Some(plant_addr), watchdog).expect("bind");
    link.set_faults(to_plant);
    hil_on(
        seconds,
        UdpLink::plant(plant_link),
        UdpLink::controller(link),
    )
}

/// The same over a QUARC stream (the client against icc's Stream Server emulation).
fn hil_quarc(seconds: f64, to_plant: Faults, to_controller: Faults) -> Outcome {
    let watchdog = Duration::from_millis(20);
    let mut server = QuarcServer::bind("127.0.0.1:0", watchdog).expect("bind");
    server
        .set_faults(to_controller)
        .expect("faults a TCP stream can have");
    let addr = server.local_addr().expect("address").to_string();
    let mut client = QuarcClient::new(&addr, Layout::identity(2, 1), watchdog).expect("client");
    client
        .set_faults(to_plant)
        .expect("faults a TCP stream can have");
    hil_on(seconds, server, client)
}

fn hil_on<Lp: Link + Send + 'static, Lc: Link>(seconds: f64, plant_link: Lp, link: Lc) -> Outcome {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let sample = Duration::from_millis(1);
    let max_alpha = Arc::new(Mutex::new(0.0f64));
    let watched = Arc::clone(&max_alpha);
    let server = std::thread::spawn(move || {
        let rig = ic_runtime::sim::Rig::new(
            |x: &[f64; 4], u: &[f64; 1], p: &g::Params| g::f(x, u, p),
            |x: &[f64; 4], u: &[f64; 1], p: &g::Params| g::h(x, u, p),
            |_, _| {},
            g::Params::REALTIME,
            [0.0, 3f64.to_radians(), 0.0, 0.0],
            0.001,
            seconds,
        );
        let mut plant = Watched {
            rig,
            max_alpha: watched,
        };
        serve(&mut plant, plant_link, sample, [0.0]).0
    });
    let mut backend: LinkBackend<Lc, 1, 2> =
        LinkBackend::new(link, sample, Duration::from_secs_f64(seconds), [0.0]);
    let mut ctrl = g::rt_smh_ekf::new().expect("designs");
    ctrl.filter.x[1] = 3f64.to_radians();
    ic_runtime::backend::run(&mut ctrl, &mut backend, |_| [0.0, 0.0]);
    let plant = server.join().expect("the plant thread ends");
    let max_alpha = *max_alpha.lock().expect("lock");
    Outcome {
        max_alpha,
        link: backend.link_stats(),
        controller: backend.stats,
        plant,
    }
}

#[test]
fn the_pendulum_stays_up_over_a_lossy_corrupting_link_and_through_an_outage() {
    // Clean link first: the baseline.
    let clean = hil(3.0, Faults::default(), Faults::default());
    assert!(
        clean.max_alpha < 10f64.to_radians(),
        "clean: {}",
        clean.max_alpha
    );
    assert!(
        clean.controller.samples >= 2900,
        "{}",
        clean.controller.samples
    );
    // 5 % loss each way, 1 % corrupted, 1 % duplicated frames towards the controller.
    let lossy = Faults {
        loss: 0.05,
        seed: 1,
        ..Faults::default()
    };
    let nasty = Faults {
        loss: 0.05,
        corrupt: 0.01,
        duplicate: 0.01,
        reorder: 0.01,
        reorder_lag: Duration::from_millis(3),
        seed: 2,
        ..Faults::default()
    };
    let run = hil(3.0, lossy, nasty);
    assert!(
        run.max_alpha < 10f64.to_radians(),
        "lossy: α reached {}",
        run.max_alpha
    );
    let s = run.link;
    assert!(
        s.lost > 50 && s.corrupt > 5 && s.duplicated > 5 && s.late > 5,
        "{s:?}"
    );
    // A 100 ms outage of the measurements at 1 s: the controller applies its safe output while
    // the data is stale (beyond the 20 ms watchdog) and recovers when the link returns.
    let outage = Faults {
        outage: Some((Duration::from_millis(1000), Duration::from_millis(100))),
        ..Faults::default()
    };
    let run = hil(3.0, Faults::default(), outage);
    assert!(
        run.controller.safe_outputs >= 40 && run.controller.safe_outputs <= 200,
        "safe outputs {}",
        run.controller.safe_outputs
    );
    assert!(
        run.max_alpha < 20f64.to_radians(),
        "outage: α reached {}",
        run.max_alpha
    );
    println!(
        "HIL jitter p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; deadline misses {} (controller), {} (plant)",
        clean.controller.jitter(0.5),
        clean.controller.jitter(0.99),
        clean.controller.jitter(1.0),
        clean.controller.deadline_misses,
        clean.plant.deadline_misses
    );
}

#[test]
fn a_delayed_link_and_the_quarc_stream_through_loss_and_an_outage() {
    // 2 ms of extra latency each way on UDP: the controller's predictor covers 3 ms of loop
    // delay, the link adds to it; the pendulum must still stay up.
    let delay = Faults {
        delay: Duration::from_millis(2),
        ..Faults::default()
    };
    let run = hil(3.0, delay, delay);
    assert!(
        run.max_alpha < 10f64.to_radians(),
        "2 ms delay: α reached {}",
        run.max_alpha
    );
    // The QUARC stream: 5 % of the samples lost each way, then a 100 ms outage of the
    // measurements at 1 s; the safe output covers the outage and control resumes.
    let lossy = Faults {
        loss: 0.05,
        seed: 5,
        ..Faults::default()
    };
    let run = hil_quarc(3.0, lossy, lossy);
    assert!(
        run.max_alpha < 10f64.to_radians(),
        "quarc, lossy: α reached {}",
        run.max_alpha
    );
    assert!(run.controller.no_data > 60, "{:?}", run.controller.no_data);
    let outage = Faults {
        outage: Some((Duration::from_millis(1000), Duration::from_millis(100))),
        ..Faults::default()
    };
    let run = hil_quarc(3.0, Faults::default(), outage);
    assert!(
        run.controller.safe_outputs >= 40 && run.controller.safe_outputs <= 200,
        "quarc: safe outputs {}",
        run.controller.safe_outputs
    );
    assert!(
        run.max_alpha < 20f64.to_radians(),
        "quarc outage: α reached {}",
        run.max_alpha
    );
}
