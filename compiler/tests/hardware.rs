//! Hardware in the loop as a user runs it: `icc serve-plant` serves the §5.4 rig (the nonlinear
//! pendulum, real-time parameter set) on 127.0.0.1 and `icc run` drives it with the generated
//! SMH/EKF controller at 1 kHz in real time, through each protocol: 20 s clean and 20 s with 5 %
//! of the frames lost each way; then a client started before its server, and a server that
//! restarts under a running client (UDP with corrupted, duplicated and reordered frames too).
//! Every process is bounded in time and killed on failure.

#[allow(dead_code)] // only `field`: this file runs icc its own way
mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// Real-time runs take turns: two at once on a 2-core machine would measure each other.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn turn() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// A child process killed when dropped (a failing test leaves nothing running).
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    /// Waits at most `limit` for the process to exit; its exit code.
    fn finish(&mut self, limit: Duration) -> i32 {
        let end = Instant::now() + limit;
        while Instant::now() < end {
            if let Ok(Some(status)) = self.0.try_wait() {
                return status.code().unwrap_or(-1);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        panic!("process did not finish within {limit:?}");
    }
}

fn icc(args: &[String]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_icc"));
    cmd.args(args).current_dir(ROOT);
    cmd
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Starts `icc serve-plant` and waits until its plant is ready (built and listening).
fn serve(protocol: &str, port: u16, seconds: u32, out: &Path, faults: &[&str]) -> Proc {
    serve_with_log(protocol, port, seconds, out, faults).0
}

/// [`serve`], with the server's later stderr lines.
fn serve_with_log(
    protocol: &str,
    port: u16,
    seconds: u32,
    out: &Path,
    faults: &[&str],
) -> (Proc, mpsc::Receiver<String>) {
    let mut args = strings(&[
        "serve-plant",
        "models/rotpen.icm",
        "--scenario",
        "realtime_protocol",
        "--protocol",
        protocol,
        "--quiet",
    ]);
    args.extend([
        "--listen".into(),
        format!("127.0.0.1:{port}"),
        "--duration".into(),
        format!("{seconds}s"),
        "-o".into(),
        out.display().to_string(),
    ]);
    args.extend(strings(faults));
    let mut child = icc(&args)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("serve-plant starts");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let proc = Proc(child);
    let end = Instant::now() + Duration::from_secs(600);
    loop {
        let left = end.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) if line.contains("plant ready") => return (proc, rx),
            Ok(_) => {}
            Err(e) => panic!("the plant server did not come up: {e}"),
        }
    }
}

/// Starts `icc run` with the §5.4 SMH/EKF controller.
fn run(protocol: &str, port: u16, seconds: u32, out: &Path, faults: &[&str]) -> Proc {
    let mut args = strings(&[
        "run",
        "models/rotpen.icm",
        "--controller",
        "rt_smh_ekf",
        "--scenario",
        "realtime_protocol",
        "--quiet",
    ]);
    args.extend([
        "--backend".into(),
        format!("{protocol}://127.0.0.1:{port}"),
        "--duration".into(),
        format!("{seconds}s"),
        "-o".into(),
        out.display().to_string(),
    ]);
    args.extend(strings(faults));
    Proc(
        icc(&args)
            .stdout(Stdio::null())
            .spawn()
            .expect("run starts"),
    )
}

/// Column `name` of a CSV file, with the time column.
fn column(path: &Path, name: &str) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(path).expect("csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let i = header.iter().position(|h| *h == name).expect("column");
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            (v[0], v[i])
        })
        .collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("json")).expect("valid json")
}

/// The largest |α| of the served (true) plant after its first second (the scenario starts the
/// pendulum at 12°), up to `until`.
fn max_alpha_deg(plant: &Path, until: f64) -> f64 {
    column(&plant.join("plant.csv"), "y.alpha")
        .iter()
        .filter(|(t, _)| *t >= 1.0 && *t <= until)
        .map(|(_, a)| a.abs().to_degrees())
        .fold(0.0, f64::max)
}

struct Hil {
    max_alpha_deg: f64,
    rms_theta: f64,
    summary: serde_json::Value,
}

/// 20 s of the §5.4 protocol through `protocol` with `faults` on both ends.
fn hil(protocol: &str, dir: &Path, faults: &[&str]) -> Hil {
    let port = free_port();
    let (plant_dir, run_dir) = (dir.join("plant"), dir.join("run"));
    let mut server = serve(protocol, port, 21, &plant_dir, faults);
    let mut client = run(protocol, port, 20, &run_dir, faults);
    assert_eq!(client.finish(Duration::from_secs(120)), 0, "icc run failed");
    assert_eq!(
        server.finish(Duration::from_secs(30)),
        0,
        "serve-plant failed"
    );
    let summary = json(&run_dir.join("summary.json"));
    Hil {
        max_alpha_deg: max_alpha_deg(&plant_dir, 20.0),
        rms_theta: summary["rms"]["theta"].as_f64().expect("rms θ"),
        summary,
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("icc-hil-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

#[test]
fn twenty_seconds_at_1_khz_through_each_protocol_with_five_percent_loss() {
    let _turn = turn();
    let dir = scratch("20s");
    for protocol in ["udp", "quarc"] {
        let clean = hil(protocol, &dir.join(format!("{protocol}-clean")), &[]);
        let lossy = hil(
            protocol,
            &dir.join(format!("{protocol}-lossy")),
            &["--loss", "0.05"],
        );
        let (l, c) = (&lossy.summary["loop"], &clean.summary["loop"]);
        println!(
            "{protocol}: clean rms θ {:.4} rad, max |α| {:.2}°; 5 % loss rms θ {:.4} rad ({:.2}×), max |α| {:.2}°; \
             no-data samples {} vs {}; jitter p50/p99/max {}/{}/{} µs; deadline misses {}; compute p50/p99 {}/{} µs",
            clean.rms_theta,
            clean.max_alpha_deg,
            lossy.rms_theta,
            lossy.rms_theta / clean.rms_theta,
            lossy.max_alpha_deg,
            l["no_data"],
            c["no_data"],
            l["jitter_us"]["p50"],
            l["jitter_us"]["p99"],
            l["jitter_us"]["max"],
            l["deadline_misses"],
            l["compute_us"]["p50"],
            l["compute_us"]["p99"],
        );
        for (what, r) in [("clean", &clean), ("lossy", &lossy)] {
            assert!(
                r.max_alpha_deg < 10.0,
                "{protocol} {what}: |α| reached {:.2}°",
                r.max_alpha_deg
            );
            assert!(
                r.summary["loop"]["samples"].as_u64().unwrap_or(0) >= 19_900,
                "{protocol} {what}: {}",
                r.summary["loop"]
            );
        }
        assert!(
            lossy.rms_theta <= 1.5 * clean.rms_theta,
            "{protocol}: tracking error {:.4} with 5 % loss against {:.4} without",
            lossy.rms_theta,
            clean.rms_theta
        );
        // The loss happened: about 5 % fewer measurements arrived than on the clean link.
        let fresh = |r: &Hil| r.summary["loop"]["link"]["fresh"].as_f64().unwrap_or(0.0);
        let arrived = fresh(&lossy) / fresh(&clean);
        println!(
            "{protocol}: measurements received clean {} lossy {} ({arrived:.3})",
            fresh(&clean),
            fresh(&lossy)
        );
        assert!(
            (0.90..0.98).contains(&arrived),
            "{protocol}: {arrived} of the clean run's measurements arrived"
        );
        if protocol == "udp" {
            let lost = l["link"]["lost"].as_u64().unwrap_or(0);
            assert!((600..1_600).contains(&lost), "udp: {lost} frames lost");
        }
    }
}

#[test]
fn a_client_before_its_server_waits_safely_and_a_restarted_server_is_picked_up() {
    let _turn = turn();
    let dir = scratch("restart");
    for protocol in ["udp", "quarc"] {
        let faults: &[&str] = if protocol == "udp" {
            &[
                "--corrupt",
                "0.01",
                "--duplicate",
                "0.01",
                "--reorder",
                "0.01",
            ]
        } else {
            &[]
        };
        let port = free_port();
        // Build the runner first so that the client can start before any server exists.
        let warm = dir.join(format!("{protocol}-warm"));
        drop(serve(protocol, free_port(), 1, &warm, &["--wait", "1s"]));

        let run_dir = dir.join(format!("{protocol}-run"));
        let mut client = run(protocol, port, 16, &run_dir, faults);
        std::thread::sleep(Duration::from_secs(1));
        // The first server serves 3 s, then goes away; the second comes up 0.3 s later.
        let first = dir.join(format!("{protocol}-first"));
        let mut server = serve(protocol, port, 3, &first, faults);
        assert_eq!(server.finish(Duration::from_secs(60)), 0);
        std::thread::sleep(Duration::from_millis(300));
        let second = dir.join(format!("{protocol}-second"));
        let mut server = serve(protocol, port, 3, &second, faults);
        assert_eq!(server.finish(Duration::from_secs(60)), 0);
        assert_eq!(
            client.finish(Duration::from_secs(60)),
            0,
            "{protocol}: the client failed"
        );
        for plant in [&first, &second] {
            let a = max_alpha_deg(plant, 3.0);
            assert!(
                a < 10.0,
                "{protocol} {}: |α| reached {a:.2}°",
                plant.display()
            );
        }
        let l = json(&run_dir.join("loop.json"));
        // Safe output before the first server, and between the two.
        let safe = l["safe_outputs"].as_u64().unwrap_or(0);
        assert!(safe >= 1_000, "{protocol}: {safe} safe outputs");
        // The gap between the two servers is longer than the reset time (0.1 s): the controller
        // restarted from its start-up design when the second came.
        let resets = l["controller_resets"].as_u64().unwrap_or(0);
        assert!(resets >= 1, "{protocol}: {resets} controller resets");
        if protocol == "udp" {
            let link = &l["link"];
            assert!(
                link["corrupt"].as_u64().unwrap_or(0) > 0
                    && link["restarts"].as_u64().unwrap_or(0) >= 1,
                "udp: {link}"
            );
        } else {
            assert!(
                l["link"]["restarts"].as_u64().unwrap_or(0) >= 1,
                "quarc: {l}"
            );
        }
        // The controller was given NaN (not old data) while the data was stale, and its trace
        // starts with the first measurement.
        let ym = column(&run_dir.join("trace.csv"), "ym.alpha");
        let stale = ym.iter().filter(|(_, v)| v.is_nan()).count();
        assert!(
            stale >= 200,
            "{protocol}: {stale} stale samples in the trace"
        );
        assert!(
            ym[0].1.is_finite(),
            "{protocol}: the trace starts before any data"
        );
    }
}

/// A soak over loopback (issue #15): while `icc run` holds the served pendulum, a second client
/// floods the plant server with garbage, replays of valid command frames from an earlier
/// session (a +10 V command), wrong-width commands, hellos and measurement frames. The pendulum
/// stays up, no hostile frame restarts the link or counts as data, and every one is counted.
#[test]
fn a_hostile_second_client_cannot_disturb_a_running_loop() {
    use ic_runtime::protocol::{Frame, Kind, MAX_FRAME};
    let _turn = turn();
    let dir = scratch("soak");
    let port = free_port();
    let (plant_dir, run_dir) = (dir.join("plant"), dir.join("run"));
    let (mut server, log) = serve_with_log("udp", port, 13, &plant_dir, &[]);
    let mut client = run("udp", port, 12, &run_dir, &[]);
    // The attack starts once the controller holds the pendulum (its session is the one the
    // server follows; an earlier run's frames can never displace it). Before that, the first
    // sender is whoever comes first: the protocol has no authentication (docs/protocol.md).
    let end = Instant::now() + Duration::from_secs(300);
    loop {
        match log.recv_timeout(end.saturating_duration_since(Instant::now())) {
            Ok(line) if line.contains("controller connected") => break,
            Ok(_) => {}
            Err(e) => panic!("no controller reached the server: {e}"),
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    let hostile = std::thread::spawn(move || {
        let socket = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
        let to = format!("127.0.0.1:{port}");
        let mut buf = [0u8; MAX_FRAME];
        let send = |f: Frame, buf: &mut [u8; MAX_FRAME]| {
            let n = f.encode(buf).expect("encode");
            let _ = socket.send_to(&buf[..n], &to);
        };
        let (mut garbage, mut well_formed) = (0u64, 0u64);
        let start = Instant::now();
        let mut k = 0u32;
        while start.elapsed() < Duration::from_secs(9) {
            k += 1;
            // A replayed command of an earlier run (session 1, valid CRC), +10 V.
            send(
                Frame::new(Kind::Command, k, 0, &[10.0])
                    .unwrap()
                    .in_session(1),
                &mut buf,
            );
            // Wrong width, a hello and a measurement sent to the rig, all of an earlier session.
            send(
                Frame::new(Kind::Command, k, 0, &[1.0, 2.0, 3.0])
                    .unwrap()
                    .in_session(1),
                &mut buf,
            );
            send(
                Frame::new(Kind::Hello, k, 0, &[]).unwrap().in_session(1),
                &mut buf,
            );
            send(
                Frame::new(Kind::Measurement, k, 0, &[0.0, 0.0])
                    .unwrap()
                    .in_session(1),
                &mut buf,
            );
            // Forged sessions: a hello and a command of session 2⁶⁴ − 1 (which would make every
            // genuine frame "of an earlier session"), and a hello of a plausible newer one.
            send(
                Frame::new(Kind::Hello, k, 0, &[])
                    .unwrap()
                    .in_session(u64::MAX),
                &mut buf,
            );
            send(
                Frame::new(Kind::Command, k, 0, &[10.0])
                    .unwrap()
                    .in_session(u64::MAX),
                &mut buf,
            );
            send(
                Frame::new(Kind::Hello, k, 0, &[])
                    .unwrap()
                    .in_session(now_us() + 1_000_000),
                &mut buf,
            );
            well_formed += 7;
            // Garbage, and every 100th round a burst of it.
            let burst = if k.is_multiple_of(100) { 200 } else { 1 };
            for j in 0..burst {
                let junk: Vec<u8> = (0..(7 + (k + j) % 60))
                    .map(|b| (b * 31 + k) as u8)
                    .collect();
                let _ = socket.send_to(&junk, &to);
                garbage += 1;
            }
            std::thread::sleep(Duration::from_micros(700));
        }
        (garbage, well_formed)
    });
    let (garbage, well_formed) = hostile.join().expect("hostile client");
    assert_eq!(client.finish(Duration::from_secs(120)), 0, "icc run failed");
    assert_eq!(
        server.finish(Duration::from_secs(30)),
        0,
        "serve-plant failed"
    );
    let link = json(&plant_dir.join("plant_loop.json"))["link"].clone();
    let n = |k: &str| link[k].as_u64().unwrap_or(0);
    println!("soak: {garbage} garbage, {well_formed} well-formed hostile frames; link {link}");
    assert_eq!(n("restarts"), 0, "a replay restarted the link: {link}");
    assert!(
        n("corrupt") >= garbage * 99 / 100,
        "garbage not counted: {link}"
    );
    // From another address while the controller's data is fresh, every one is refused (the
    // peer is pinned); an earlier or impossible session is rejected.
    assert!(
        n("rejected") + n("refused") >= well_formed * 99 / 100,
        "hostile frames not counted: {link}"
    );
    assert!(n("lost") < 200, "replays inflated the loss count: {link}");
    let alpha = max_alpha_deg(&plant_dir, 12.0);
    assert!(alpha < 15.0, "the pendulum fell: max |α| {alpha:.1}°");
    let stale = column(&plant_dir.join("plant.csv"), "stale");
    // While the controller runs (it stops after 12 s; the server serves on 1 s longer).
    let stale_after_start = stale
        .iter()
        .filter(|(t, s)| *t > 0.5 && *t < 11.0 && *s > 0.5)
        .count();
    // The flood costs CPU on a 2-core machine, so a few commands may come late (then the
    // server applies its safe command, never an old one); the loop must stay essentially fresh.
    let running = stale.iter().filter(|(t, _)| *t > 0.5 && *t < 11.0).count();
    assert!(
        stale_after_start * 20 < running,
        "{stale_after_start} of {running} samples stale under attack"
    );
}

/// examples/host-run — a user's own program outside the workspace layout (its own workspace,
/// the generated crate by path, the runtime by version with a `[patch]`) — built with cargo and
/// run against the served §5.4 rig over UDP for 4 s: the true pendulum stays up.
/// Ctrl-C on `icc run` (#40) keeps what ran: the trace up to the interrupt, the summary and
/// `loop.json`, and icc exits 1 (the run did not finish as asked).
#[cfg(target_os = "linux")]
#[test]
fn an_interrupted_run_keeps_the_trace_summary_and_loop_of_what_ran() {
    let _turn = turn();
    let dir = scratch("interrupted");
    let port = free_port();
    let (plant_dir, run_dir) = (dir.join("plant"), dir.join("run"));
    let _server = serve("udp", port, 120, &plant_dir, &[]);
    let mut client = run("udp", port, 100, &run_dir, &[]);
    let end = Instant::now() + Duration::from_secs(600);
    while !common::children(client.0.id())
        .iter()
        .any(|(_, exe)| exe.to_string_lossy().contains("icc-sim"))
    {
        assert!(
            client.0.try_wait().ok().flatten().is_none(),
            "icc run ended before its loop started"
        );
        assert!(Instant::now() < end, "no loop within 600 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_secs(3));
    common::send("INT", client.0.id());
    assert_eq!(client.finish(Duration::from_secs(60)), 1);
    let trace = column(&run_dir.join("trace.csv"), "y.alpha");
    let last = trace.last().expect("rows").0;
    assert!(
        trace.len() > 1000 && last > 1.0 && last < 90.0,
        "{} rows up to t = {last} s",
        trace.len()
    );
    let summary = json(&run_dir.join("summary.json"));
    assert!(summary["loop"].is_object(), "{summary:#}");
    assert!(json(&run_dir.join("loop.json")).is_object());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_users_own_host_program_drives_the_served_rig() {
    let _turn = turn();
    let root = std::fs::canonicalize(ROOT).expect("root");
    let manifest = root.join("examples/host-run/Cargo.toml");
    let target = root.join("target/icc-portable");
    let build = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["build", "-q", "--release", "--manifest-path"])
        .arg(&manifest)
        .env("CARGO_TARGET_DIR", &target)
        .output()
        .expect("cargo runs");
    assert!(
        build.status.success(),
        "{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let dir = std::env::temp_dir().join(format!("icc-host-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let port = free_port();
    let plant_dir = dir.join("plant");
    let mut server = serve("udp", port, 5, &plant_dir, &[]);
    let out = Command::new(target.join("release/host-run"))
        .arg(format!("127.0.0.1:{port}"))
        .arg("4")
        .output()
        .expect("host-run runs");
    let line = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{line}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        server.finish(Duration::from_secs(30)),
        0,
        "serve-plant failed"
    );
    let field = |name: &str| common::field(&line, name);
    assert!(
        field("measured") >= 0.9 * field("samples"),
        "too few measurements: {line}"
    );
    // The served plant's true angle, not what the program measured.
    let alpha = max_alpha_deg(&plant_dir, 4.0);
    assert!(
        alpha < 20.0,
        "the pendulum fell: max |α| {alpha:.1}° ({line})"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// µs since the Unix epoch (a session id of now).
fn now_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}
