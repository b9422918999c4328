//! The model-independent half of the programs icc generates for the host: the simulation
//! runner of `icc sim`/`sweep` and its real-time modes (`icc run`, `icc serve-plant`).
//!
//! A generated runner is model glue only: it implements [`Runner`] (how to simulate the
//! scenario's controllers, how to serve its plant, how to run one controller against a link)
//! and calls [`main`], which reads the arguments and the [`settings`], opens the device link a
//! URL names and dispatches. Everything here is compiled, linted and unit-tested like any code.

pub mod link;
pub mod quarc;
pub mod settings;
pub mod udp;

use std::path::Path;
use std::time::Duration;

use ic_runtime::backend::Backend;
use ic_runtime::protocol::LinkStats;
use link::{Faults, Link, LoopStats};

pub use settings::get as setting;

/// What a generated runner provides.
pub trait Runner {
    /// Outputs of the plant (the QUARC layout checks its channels against it).
    const OUTPUTS: usize;
    /// Inputs of the plant.
    const INPUTS: usize;

    /// Simulates every controller of the scenario, writing their traces into `out`.
    fn simulate(&self, out: &Path) -> std::io::Result<()>;

    /// Serves the scenario's plant behind `link` for `duration` seconds, writing into `out`.
    fn serve<L: Link>(&self, link: L, out: &Path, duration: f64) -> std::io::Result<()>;

    /// Runs controller `name` against `link` for `duration` seconds, writing into `out`; `Ok(false)`
    /// if the scenario has no such controller with an estimator.
    fn run<L: Link>(&self, name: &str, link: L, out: &Path, duration: f64)
        -> std::io::Result<bool>;
}

/// What the runner was asked to do, from its arguments.
#[derive(Clone, Debug, PartialEq)]
pub enum Mode {
    /// `OUT`: simulate into OUT (default `.`).
    Simulate {
        /// Output directory.
        out: String,
    },
    /// `--serve URL DURATION OUT` (no controller: serve the plant) or
    /// `--run CONTROLLER URL DURATION OUT`.
    Link {
        /// The controller to run, or `None` to serve the plant.
        controller: Option<String>,
        /// The rig, or where to listen.
        url: String,
        /// Seconds.
        duration: f64,
        /// Output directory.
        out: String,
    },
}

impl Mode {
    /// Parses the runner's arguments (without the program name).
    pub fn parse(args: &[String]) -> Result<Mode, String> {
        let (mode, controller, rest) = match args.first().map(String::as_str) {
            Some(m @ "--run") => (m, args.get(1).cloned(), args.get(2..).unwrap_or(&[])),
            Some(m @ "--serve") => (m, None, &args[1..]),
            _ => {
                return Ok(Mode::Simulate {
                    out: args.first().cloned().unwrap_or_else(|| ".".into()),
                })
            }
        };
        let [url, duration, out] = rest else {
            return Err(format!("usage: {mode} [CONTROLLER] URL DURATION OUT"));
        };
        let duration = duration
            .parse::<f64>()
            .ok()
            .filter(|d| d.is_finite() && *d >= 0.0)
            .ok_or_else(|| format!("`{duration}` is not a duration in seconds"))?;
        Ok(Mode::Link {
            controller,
            url: url.clone(),
            duration,
            out: out.clone(),
        })
    }
}

/// The runner's entry: parses the arguments and the settings, then simulates, serves or runs.
/// A usage or link error ends the process with exit code 1 and a message.
pub fn main<R: Runner>(runner: R) -> std::io::Result<()> {
    let fail = |what: String| -> ! {
        eprintln!("error: {what}");
        std::process::exit(1)
    };
    if let Err(e) = settings::init() {
        fail(e);
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mode = Mode::parse(&args).unwrap_or_else(|e| fail(e));
    let (controller, url, duration, out) = match mode {
        Mode::Simulate { out } => return runner.simulate(Path::new(&out)),
        Mode::Link {
            controller,
            url,
            duration,
            out,
        } => (controller, url, duration, out),
    };
    let out = Path::new(&out);
    let listen = controller.is_none();
    let (faults, watchdog) = faults(listen);
    let Some((protocol, addr)) = url.split_once("://") else {
        fail(format!("`{url}`: say udp://HOST:PORT or quarc://HOST:PORT"));
    };
    let ran = match protocol {
        "udp" => {
            let mut endpoint = udp_endpoint(addr, listen, watchdog)
                .unwrap_or_else(|e| fail(format!("cannot bind for `{url}`: {e}")));
            endpoint.set_faults(faults);
            if let Some(key) = link_key().unwrap_or_else(|e| fail(e)) {
                endpoint.set_key(key);
            }
            match &controller {
                None => runner
                    .serve(udp::UdpLink::plant(endpoint), out, duration)
                    .map(|()| true),
                Some(c) => runner.run(c, udp::UdpLink::controller(endpoint), out, duration),
            }
        }
        "quarc" => {
            let (host, query) = addr.split_once('?').unwrap_or((addr, ""));
            match &controller {
                None => {
                    let mut server = quarc::QuarcServer::bind(host, watchdog)
                        .unwrap_or_else(|e| fail(format!("cannot listen on `{host}`: {e}")));
                    server.set_faults(faults).unwrap_or_else(|e| fail(e));
                    runner.serve(server, out, duration).map(|()| true)
                }
                Some(c) => {
                    let layout = quarc::Layout::parse(query, R::OUTPUTS, R::INPUTS)
                        .unwrap_or_else(|e| fail(format!("`{url}`: {e}")));
                    let mut client =
                        quarc::QuarcClient::new(host, layout, watchdog).unwrap_or_else(|e| fail(e));
                    client.set_faults(faults).unwrap_or_else(|e| fail(e));
                    runner.run(c, client, out, duration)
                }
            }
        }
        other => fail(format!("unknown protocol `{other}` (udp, quarc)")),
    }?;
    if !ran {
        let name = controller.unwrap_or_default();
        fail(format!(
            "no controller `{name}` with an estimator in this scenario"
        ));
    }
    Ok(())
}

/// A trace file being written: its header, then one line per row, the numbers in Rust's
/// shortest round-trip form, comma separated (every number is kept exactly).
#[derive(Debug)]
pub struct TraceWriter {
    w: std::io::BufWriter<std::fs::File>,
}

impl TraceWriter {
    /// Creates `path` and writes `header`.
    pub fn create(path: &Path, header: &str) -> std::io::Result<TraceWriter> {
        use std::io::Write;
        // A trace is megabytes: 256 KiB per write call instead of the default 8 KiB.
        let mut w = std::io::BufWriter::with_capacity(1 << 18, std::fs::File::create(path)?);
        writeln!(w, "{header}")?;
        Ok(TraceWriter { w })
    }

    /// Writes one row: each value as the shortest text that reads back to the same `f64`,
    /// whole numbers without a fraction (`1`, `1924`), NaN and infinities as `NaN`, `inf`,
    /// `-inf` (as Rust's `f64` parser reads them).
    pub fn row(&mut self, values: impl IntoIterator<Item = f64>) -> std::io::Result<()> {
        use std::io::Write;
        let (mut float, mut int) = (zmij::Buffer::new(), itoa::Buffer::new());
        for (i, v) in values.into_iter().enumerate() {
            if i > 0 {
                self.w.write_all(b",")?;
            }
            // Whole numbers below 2^53 are exact as integers; −0 keeps its sign as `-0.0`.
            let whole = v.fract() == 0.0 && v.abs() < 9.007_199_254_740_992e15;
            let text = if whole && (v != 0.0 || v.is_sign_positive()) {
                int.format(v as i64)
            } else {
                float.format(v)
            };
            self.w.write_all(text.as_bytes())?;
        }
        self.w.write_all(b"\n")
    }

    /// Writes out what is buffered.
    pub fn finish(mut self) -> std::io::Result<()> {
        use std::io::Write;
        self.w.flush()
    }
}

/// How one controller's simulation went: how long it took, and how it ended early if it did.
#[derive(Clone, Debug, PartialEq)]
pub struct Simulated {
    /// Simulated time, s (the last sample's time).
    pub seconds: f64,
    /// Wall-clock time spent simulating it, trace writing included, s.
    pub wall_seconds: f64,
    /// Why the run ended before the scenario's end, if it did.
    pub ended: Option<Ended>,
}

/// Why a controller's simulation ended early; its trace holds every sample up to then.
#[derive(Clone, Debug, PartialEq)]
pub enum Ended {
    /// The plant's state went non-finite.
    Failed(String),
    /// A `stop when` condition of the scenario held (the user's envelope was left).
    Stopped(String),
}

impl Ended {
    /// What to say.
    pub fn message(&self) -> &str {
        match self {
            Ended::Failed(m) | Ended::Stopped(m) => m,
        }
    }
}

/// The name of the file in which a runner's `simulate` reports each controller's [`Simulated`]
/// (`icc sim` reads it into `summary.json`'s `realtime_factor` and removes it).
pub const TIMING_FILE: &str = "timing.json";

/// Writes [`TIMING_FILE`] into `out`: `{"NAME": {"seconds": s, "wall_seconds": w}, …}`.
pub fn write_timing(out: &Path, runs: &[(&str, Simulated)]) -> std::io::Result<()> {
    let map: serde_json::Map<String, serde_json::Value> = runs
        .iter()
        .map(|(name, s)| {
            let mut v = serde_json::json!({"seconds": s.seconds, "wall_seconds": s.wall_seconds});
            match &s.ended {
                Some(Ended::Failed(m)) => v["failed"] = m.as_str().into(),
                Some(Ended::Stopped(m)) => v["stopped"] = m.as_str().into(),
                None => {}
            }
            ((*name).to_string(), v)
        })
        .collect();
    std::fs::write(
        out.join(TIMING_FILE),
        serde_json::Value::Object(map).to_string(),
    )
}

/// Simulates one controller of a scenario into the trace at `path` (with `header`): each call
/// of `sample` advances the simulated rig by one sample, steps the controller, pushes the trace
/// row and returns the sample's time with, if the run must end there (the plant's state went
/// non-finite, or a `stop when` held), why: the row is written and the run ends, its trace
/// kept. `None` ends the run at the scenario's end. Returns the simulated and the wall-clock
/// time and how it ended.
pub fn simulate(
    name: &'static str,
    duration: f64,
    header: &str,
    path: &Path,
    mut sample: impl FnMut(&mut Vec<f64>) -> Option<(f64, Option<Ended>)>,
) -> std::io::Result<Simulated> {
    let start = std::time::Instant::now();
    let mut last = 0.0;
    let mut w = TraceWriter::create(path, header)?;
    let mut row: Vec<f64> = Vec::new();
    let mut progress = Progress::new(name, duration);
    let mut ended = None;
    loop {
        row.clear();
        let Some((t, end)) = sample(&mut row) else {
            break;
        };
        progress.at(t);
        last = t;
        w.row(row.iter().copied())?;
        if end.is_some() {
            progress.end();
            ended = end;
            break;
        }
    }
    w.finish()?;
    Ok(Simulated {
        seconds: last,
        wall_seconds: start.elapsed().as_secs_f64(),
        ended,
    })
}

/// One controller of a generated runner, as [`run_link`] drives it against a device link.
pub trait LinkController<const M: usize, const P: usize> {
    /// Restarts from the start-up design and initial estimate, keeping the parameter estimates
    /// (after the data was stale too long: the state estimate and the law's memory are then
    /// worthless).
    fn restart(&mut self);
    /// One sample at time `t` with measurement `ym` (NaN while the data is stale): the command
    /// to send, already the rig's physical, limited command.
    fn step(&mut self, t: f64, ym: &[f64; P]) -> [f64; M];
    /// The trace row of the last step, given `y`, the newest measurement anyone here knows.
    fn row(&self, t: f64, y: &[f64; P], row: &mut Vec<f64>);
}

/// Runs `controller` against `link` for `duration` seconds at period `sample`: the safe output
/// (zero) goes out until the first measurement; after data stale longer than the
/// [`settings::RESET_AFTER`] setting (default 0.1 s) the controller restarts when data returns.
/// Writes `trace.csv` (with `header`) and `loop.json` into `out`.
pub fn run_link<L: Link, C: LinkController<M, P>, const M: usize, const P: usize>(
    link: L,
    mut controller: C,
    header: &str,
    out: &Path,
    sample: f64,
    duration: f64,
) -> std::io::Result<()> {
    let reset_after = setting(&settings::RESET_AFTER).unwrap_or(0.1);
    let mut stale_from: Option<f64> = None;
    let mut resets = 0u64;
    let mut backend = link::LinkBackend::<L, M, P>::new(
        link,
        Duration::from_secs_f64(sample),
        Duration::from_secs_f64(duration),
        [0.0; M],
    );
    let mut w = TraceWriter::create(&out.join("trace.csv"), header)?;
    let mut row: Vec<f64> = Vec::new();
    // Ctrl-C (or `icc run` passing on its SIGTERM) ends the run early: the trace and the loop
    // statistics of what ran are written as at the end.
    static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    let _ = ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::Relaxed));
    while let Some(t) = backend.tick() {
        if STOP.load(std::sync::atomic::Ordering::Relaxed) {
            eprintln!("interrupted at t = {t:.3} s: keeping what ran");
            break;
        }
        let ym = backend.read();
        // Until the first measurement the controller does not run: the safe output goes out
        // (and tells the rig where this controller is).
        if backend.last().is_none() {
            backend.write(&[0.0; M]);
            continue;
        }
        if backend.stale() {
            stale_from.get_or_insert(t);
        } else if let Some(since) = stale_from.take() {
            if t - since > reset_after {
                controller.restart();
                resets += 1;
            }
        }
        let command = controller.step(t, &ym);
        backend.write(&command);
        // The trace starts with the first measurement; `y` holds the newest one (the rig's
        // output as far as anyone here knows).
        let Some(y) = backend.last() else { continue };
        row.clear();
        controller.row(t, &y, &mut row);
        w.row(row.iter().copied())?;
    }
    w.finish()?;
    write_loop(
        &out.join("loop.json"),
        &backend.stats,
        &backend.link_stats(),
        Some(resets),
    )
}

/// The environment variable naming the file of a link's pre-shared key (protocol version 3):
/// `icc run --key FILE` and `icc serve-plant --key FILE` set it for their runner.
pub const KEY_ENV: &str = "ICC_LINK_KEY_FILE";

/// The pre-shared key of [`KEY_ENV`]'s file (64 hexadecimal digits), if one is named.
pub fn link_key() -> Result<Option<ic_runtime::protocol::Key>, String> {
    let Some(path) = std::env::var_os(KEY_ENV) else {
        return Ok(None);
    };
    read_key(Path::new(&path)).map(Some)
}

/// Reads a key file: 64 hexadecimal digits (32 bytes), nothing else but whitespace.
pub fn read_key(path: &Path) -> Result<ic_runtime::protocol::Key, String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("key file {}: {e}", path.display()))?;
    if !meta.is_file() || meta.len() > 4096 {
        return Err(format!(
            "key file {}: not a small regular file",
            path.display()
        ));
    }
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("key file {}: {e}", path.display()))?;
    ic_runtime::protocol::Key::from_hex(&text).ok_or_else(|| {
        format!(
            "key file {}: expected 64 hexadecimal digits (32 bytes; e.g. `openssl rand -hex 32`)",
            path.display()
        )
    })
}

/// A UDP endpoint: bound to `addr` when listening; otherwise bound to the peer's address family
/// (an IPv4 socket cannot reach [::1]) and aimed at `addr`.
fn udp_endpoint(addr: &str, listen: bool, watchdog: Duration) -> Result<udp::Endpoint, String> {
    if listen {
        return udp::Endpoint::bind(addr, None, watchdog).map_err(|e| e.to_string());
    }
    use std::net::ToSocketAddrs;
    let peer = match addr.to_socket_addrs().map(|mut a| a.next()) {
        Ok(Some(peer)) => peer,
        Ok(None) => return Err(format!("`{addr}` names no address")),
        Err(e) => return Err(format!("`{addr}`: {e}")),
    };
    let local = match (peer.is_ipv6(), peer.ip().is_loopback()) {
        (false, true) => "127.0.0.1:0",
        (false, false) => "0.0.0.0:0",
        (true, true) => "[::1]:0",
        (true, false) => "[::]:0",
    };
    udp::Endpoint::bind(local, Some(peer), watchdog).map_err(|e| e.to_string())
}

/// The link's faults and watchdog from the settings. The two directions of a link draw their
/// faults independently: a controller's default fault seed differs from a server's.
pub fn faults(listen: bool) -> (Faults, Duration) {
    use settings::*;
    let secs = |s: &Setting| get(s).and_then(|v| Duration::try_from_secs_f64(v).ok());
    let faults = Faults {
        loss: get(&LOSS).unwrap_or(0.0),
        corrupt: get(&CORRUPT).unwrap_or(0.0),
        duplicate: get(&DUPLICATE).unwrap_or(0.0),
        reorder: get(&REORDER).unwrap_or(0.0),
        reorder_lag: secs(&REORDER_LAG).unwrap_or(Duration::from_millis(2)),
        delay: secs(&DELAY).unwrap_or_default(),
        outage: secs(&OUTAGE_AT).zip(secs(&OUTAGE_FOR)),
        seed: get(&FAULT_SEED).map_or(if listen { 1 } else { 2 }, |s| s as u64),
    };
    (faults, secs(&WATCHDOG).unwrap_or(Duration::from_millis(20)))
}

/// The loop statistics of a real-time run as JSON (`loop.json`, `plant_loop.json`): samples,
/// deadline misses, safe outputs, jitter and compute-time percentiles (µs), the link's frame
/// counts and, for a controller, how often it restarted after stale data.
pub fn loop_json(stats: &LoopStats, link: &LinkStats, resets: Option<u64>) -> serde_json::Value {
    let mut v = serde_json::json!({
        "samples": stats.samples,
        "deadline_misses": stats.deadline_misses,
        "safe_outputs": stats.safe_outputs,
        "no_data": stats.no_data,
        "jitter_us": {"p50": stats.jitter(0.5), "p99": stats.jitter(0.99), "max": stats.jitter(1.0)},
        "compute_us": {"p50": stats.compute(0.5), "p99": stats.compute(0.99), "max": stats.compute(1.0)},
        "link": {
            "fresh": link.fresh,
            "lost": link.lost,
            "duplicated": link.duplicated,
            "late": link.late,
            "corrupt": link.corrupt,
            "restarts": link.restarts,
            "rejected": link.rejected,
            "refused": link.refused,
            "unauthenticated": link.unauthenticated,
            "send_errors": link.send_errors,
        },
    });
    if let Some(r) = resets {
        v["controller_resets"] = r.into();
    }
    v
}

/// Writes [`loop_json`] to `path`.
pub fn write_loop(
    path: &Path,
    stats: &LoopStats,
    link: &LinkStats,
    resets: Option<u64>,
) -> std::io::Result<()> {
    std::fs::write(path, format!("{:#}\n", loop_json(stats, link, resets)))
}

/// A progress bar on stderr for one simulated controller, shown when `ICC_SIM_PROGRESS` is set.
#[derive(Debug)]
pub struct Progress {
    name: &'static str,
    duration: f64,
    shown: Option<usize>,
    terminal: bool,
}

impl Progress {
    /// A bar for controller `name` over `duration` seconds.
    pub fn new(name: &'static str, duration: f64) -> Progress {
        use std::io::IsTerminal;
        let on = std::env::var_os("ICC_SIM_PROGRESS").is_some();
        Progress {
            name,
            duration,
            shown: on.then_some(0),
            terminal: std::io::stderr().is_terminal(),
        }
    }

    /// Shows time `t`: on a terminal a bar redrawn in place; otherwise (a log, a pipe) a plain
    /// line at each quarter, never a `\r` frame.
    pub fn at(&mut self, t: f64) {
        let Some(shown) = &mut self.shown else {
            return;
        };
        let now = (t / self.duration * 20.0) as usize;
        if now <= *shown {
            return;
        }
        *shown = now;
        if self.terminal {
            eprint!(
                "\r  {:<16} [{:<20}] {:3.0} %",
                self.name,
                "#".repeat(now.min(20)),
                100.0 * t / self.duration
            );
            if now >= 19 {
                eprintln!();
                self.shown = Some(usize::MAX);
            }
        } else if now.is_multiple_of(5) || now >= 19 {
            eprintln!("  {:<16} {:3.0} %", self.name, (25 * (now / 5)).min(100));
            if now >= 19 {
                self.shown = Some(usize::MAX);
            }
        }
    }

    /// Ends the bar's line early (the run stopped), so that what follows starts a line.
    pub fn end(&mut self) {
        if self.terminal && self.shown.is_some_and(|s| s > 0 && s < usize::MAX) {
            eprintln!();
        }
        if self.shown.is_some() {
            self.shown = Some(usize::MAX);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn modes_parse_and_bad_arguments_say_why() {
        assert_eq!(
            Mode::parse(&args(&["out/x"])).unwrap(),
            Mode::Simulate {
                out: "out/x".into()
            }
        );
        assert_eq!(
            Mode::parse(&[]).unwrap(),
            Mode::Simulate { out: ".".into() }
        );
        assert_eq!(
            Mode::parse(&args(&["--serve", "udp://h:1", "2.5", "o"])).unwrap(),
            Mode::Link {
                controller: None,
                url: "udp://h:1".into(),
                duration: 2.5,
                out: "o".into()
            }
        );
        assert_eq!(
            Mode::parse(&args(&["--run", "c", "udp://h:1", "3", "o"])).unwrap(),
            Mode::Link {
                controller: Some("c".into()),
                url: "udp://h:1".into(),
                duration: 3.0,
                out: "o".into()
            }
        );
        assert!(Mode::parse(&args(&["--run", "c", "udp://h:1"]))
            .unwrap_err()
            .contains("usage"));
        assert!(Mode::parse(&args(&["--serve", "u", "soon", "o"]))
            .unwrap_err()
            .contains("not a duration"));
        assert!(Mode::parse(&args(&["--serve", "u", "NaN", "o"])).is_err());
    }

    #[test]
    fn trace_rows_keep_every_number_exactly() {
        let path = std::env::temp_dir().join(format!("ic-host-trace-{}", std::process::id()));
        // Edge cases, then values spread over the whole range (bit patterns of a LCG).
        let mut rows = vec![
            vec![0.1 + 0.2, -0.0, 1e-300, f64::MAX],
            vec![f64::NAN, f64::INFINITY, 5.0, -1.5e10],
            vec![
                9.007_199_254_740_992e15,
                9.007_199_254_740_994e15,
                -1924.0,
                1e21,
            ],
            vec![f64::NEG_INFINITY, f64::MIN_POSITIVE, 5e-324, 0.0],
        ];
        let mut s = 7u64;
        for _ in 0..250 {
            rows.push(
                (0..4)
                    .map(|_| {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        f64::from_bits(s)
                    })
                    .collect(),
            );
        }
        let mut w = TraceWriter::create(&path, "a,b,c,d").unwrap();
        for r in &rows {
            w.row(r.iter().copied()).unwrap();
        }
        w.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("a,b,c,d"));
        assert_eq!(text.lines().nth(2), Some("NaN,inf,5,-15000000000"));
        assert_eq!(lines.clone().count(), rows.len());
        for (line, want) in lines.zip(&rows) {
            let got: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(want) {
                assert!(
                    g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan()),
                    "{g} vs {w}"
                );
            }
        }
    }

    #[test]
    fn loop_json_holds_every_count() {
        let stats = LoopStats {
            samples: 3,
            deadline_misses: 1,
            lateness_us: vec![1.0, 2.0, 3.0],
            ..Default::default()
        };
        let link = LinkStats {
            fresh: 5,
            ..Default::default()
        };
        let v = loop_json(&stats, &link, Some(2));
        assert_eq!(v["samples"], 3);
        assert_eq!(v["deadline_misses"], 1);
        assert_eq!(v["jitter_us"]["max"], stats.jitter(1.0));
        assert_eq!(v["link"]["fresh"], 5);
        assert_eq!(v["controller_resets"], 2);
        assert!(loop_json(&stats, &link, None)
            .get("controller_resets")
            .is_none());
    }
}
