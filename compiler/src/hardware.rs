//! `icc run` and `icc serve-plant`: a scenario's runner (see [`crate::simulate`]) also runs one of
//! its controllers against a device link in real time, or serves the scenario's simulated plant
//! behind one. This module builds the runner, passes it the link and its faults, and turns what
//! it wrote into the same summary and plots as `icc sim`, plus the loop statistics.

use std::path::{Path, PathBuf};

use ic_host::settings::{self, Values};

use crate::design::Designed;
use crate::ir::{self, Model, Scenario, Signal};
use crate::Failure;

/// Faults to inject on what one end sends, and its watchdog, as the command line gives them
/// (the `icc run` and `icc serve-plant` options).
#[derive(Clone, Debug, Default, PartialEq, clap::Args)]
pub struct LinkFaults {
    /// Probability a frame is dropped, e.g. 0.05.
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Probability a frame has a bit flipped (UDP only: a TCP stream cannot corrupt).
    #[arg(long, default_value_t = 0.0)]
    pub corrupt: f64,
    /// Probability a frame is sent twice (UDP only).
    #[arg(long, default_value_t = 0.0)]
    pub duplicate: f64,
    /// Probability a frame is overtaken by later ones (UDP only).
    #[arg(long, default_value_t = 0.0)]
    pub reorder: f64,
    /// Extra latency on every frame, e.g. 2ms.
    #[arg(long)]
    pub delay: Option<String>,
    /// A link outage LENGTH@START, e.g. 100ms@5s.
    #[arg(long)]
    pub outage: Option<String>,
    /// Data older than this is stale and the safe output is applied (default 20ms).
    #[arg(long)]
    pub watchdog: Option<String>,
    /// Seed of the fault generator.
    #[arg(long = "fault-seed")]
    pub seed: Option<u64>,
    /// A pre-shared key file (64 hexadecimal digits, e.g. from `openssl rand -hex 32`): frames
    /// are authenticated (protocol version 3, HMAC-SHA256); both ends need the same key (UDP only).
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
}

/// A non-negative duration option such as `2ms`, in seconds.
fn seconds(flag: &str, text: &str) -> Result<f64, String> {
    let v = crate::sweep::duration(text).map_err(|e| format!("--{flag}: {e}"))?;
    if v < 0.0 {
        return Err(format!("--{flag} {text}: a duration is not negative"));
    }
    Ok(v)
}

impl LinkFaults {
    /// The runner's settings, or why the faults are malformed.
    pub fn settings(&self) -> Result<Values, String> {
        let mut out = Values::default();
        for (setting, p) in [
            (&settings::LOSS, self.loss),
            (&settings::CORRUPT, self.corrupt),
            (&settings::DUPLICATE, self.duplicate),
            (&settings::REORDER, self.reorder),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!(
                    "--{} {p}: a probability is between 0 and 1",
                    setting.name
                ));
            }
            if p > 0.0 {
                out.set(setting, p)?;
            }
        }
        if let Some(d) = &self.delay {
            out.set(&settings::DELAY, seconds("delay", d)?)?;
        }
        if let Some(w) = &self.watchdog {
            let w = seconds("watchdog", w)?;
            if w <= 0.0 {
                return Err("--watchdog must be positive".into());
            }
            out.set(&settings::WATCHDOG, w)?;
        }
        if let Some(o) = &self.outage {
            let (len, at) = o
                .split_once('@')
                .ok_or_else(|| format!("--outage {o}: say LENGTH@START, e.g. 100ms@5s"))?;
            out.set(&settings::OUTAGE_FOR, seconds("outage", len)?)?;
            out.set(&settings::OUTAGE_AT, seconds("outage", at)?)?;
        }
        if let Some(s) = self.seed {
            out.set(&settings::FAULT_SEED, s as f64)?;
        }
        Ok(out)
    }
}

/// One real-time session: where, how long, what to write, what to break.
#[derive(Clone, Debug)]
pub struct Session {
    /// The device address (`udp://…`, `quarc://…`); for a server, where to listen.
    pub url: String,
    /// How long to run, s.
    pub duration: f64,
    /// Output directory.
    pub out: PathBuf,
    /// Faults on what this end sends.
    pub faults: LinkFaults,
    /// How long a plant server waits for its first command, e.g. `60s` (the runner's default
    /// when `None`).
    pub wait: Option<String>,
    /// No build messages.
    pub quiet: bool,
}

impl Session {
    /// Checks the session, builds the runner and runs it in `mode` (`--serve` or `--run NAME`).
    fn launch(
        &self,
        model: &Designed,
        sc: &Scenario,
        source: &Path,
        mode: &[&str],
    ) -> Result<(), Failure> {
        check_url(&self.url)?;
        let mut settings = self.faults.settings()?;
        if let Some(w) = &self.wait {
            settings.set(&settings::WAIT, seconds("wait", w)?)?;
        }
        let f = &self.faults;
        if self.url.starts_with("quarc://") {
            // The runtime's own rule, checked before anything is built.
            ic_host::quarc::tcp_faults(ic_host::link::Faults {
                corrupt: f.corrupt,
                duplicate: f.duplicate,
                reorder: f.reorder,
                ..Default::default()
            })?;
        }
        if let Some(key) = &f.key {
            if !self.url.starts_with("udp://") {
                return Err("--key: authenticated frames are a UDP protocol (version 3); QUARC streams carry none".into());
            }
            ic_host::read_key(key)?;
        }
        let binary = crate::simulate::build_runner(model, sc, source, self.quiet)?;
        std::fs::create_dir_all(&self.out)
            .map_err(|e| format!("cannot create {}: {e}", self.out.display()))?;
        let mut args: Vec<String> = mode.iter().map(|s| s.to_string()).collect();
        args.extend([
            self.url.clone(),
            self.duration.to_string(),
            self.out.display().to_string(),
        ]);
        let mut cmd = std::process::Command::new(&binary);
        cmd.args(&args).env(settings::ENV, settings.to_string());
        match &f.key {
            Some(key) => cmd.env(ic_host::KEY_ENV, key),
            None => cmd.env_remove(ic_host::KEY_ENV),
        };
        let status = crate::output::run_child(&mut cmd, false)
            .map_err(|e| format!("cannot run {}: {e}", binary.display()))?
            .status;
        if status.success() {
            Ok(())
        } else {
            Err("the run failed (see the messages above)".into())
        }
    }
}

/// Checks a device address: `udp://HOST:PORT` or `quarc://HOST:PORT[?layout]`.
pub fn check_url(url: &str) -> Result<(), String> {
    let (protocol, rest) = url
        .split_once("://")
        .ok_or_else(|| format!("`{url}`: say udp://HOST:PORT or quarc://HOST:PORT"))?;
    if !matches!(protocol, "udp" | "quarc") {
        return Err(format!(
            "`{url}`: unknown protocol `{protocol}` (udp, quarc)"
        ));
    }
    let host = rest.split_once('?').map_or(rest, |(h, _)| h);
    let Some((name, port)) = host.rsplit_once(':').filter(|(n, _)| !n.is_empty()) else {
        return Err(format!("`{url}`: no port (HOST:PORT, or [IPv6]:PORT)"));
    };
    if name.contains(':') && !(name.starts_with('[') && name.ends_with(']')) {
        return Err(format!(
            "`{url}`: write an IPv6 address in brackets, e.g. [::1]:{port}"
        ));
    }
    match port.parse::<u32>() {
        Ok(p) if (1..=65535).contains(&p) => Ok(()),
        Ok(p) => Err(format!("`{url}`: port {p} is outside 1–65535")),
        Err(_) => Err(format!("`{url}`: `{port}` is not a port number")),
    }
}

/// The scenario `icc run` uses when none is named: controller `ci` alone, zero references,
/// adaptation from the start.
pub fn bare_scenario(model: &Model, ci: ir::ControllerId, duration: f64) -> Scenario {
    let c = &model.controllers[ci];
    let p = model.plant_of(c);
    Scenario {
        name: format!("run_{}", c.name),
        controllers: vec![ci],
        duration,
        params: c.params.clone(),
        references: vec![Signal::Operating; p.outputs.len()],
        changes: Vec::new(),
        noise: Default::default(),
        disturbances: Vec::new(),
        pulses: Vec::new(),
        pulls: Vec::new(),
        adapt_from: 0.0,
        initial: vec![0.0; p.states.len()],
        initial_given: vec![false; p.states.len()],
        windows: Vec::new(),
        friction: Vec::new(),
        backlash: Vec::new(),
        stops: Vec::new(),
        span: Default::default(),
    }
}

/// `icc serve-plant`: serves scenario `sc`'s plant at the session's (listening) address; writes
/// `plant.csv` and `plant_loop.json`, and returns the latter.
pub fn serve_plant(
    model: &Designed,
    sc: &Scenario,
    source: &Path,
    session: &Session,
) -> Result<serde_json::Value, Failure> {
    session.launch(model, sc, source, &["--serve"])?;
    Ok(read_json(&session.out.join("plant_loop.json"))?)
}

fn read_json(path: &Path) -> Result<serde_json::Value, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// What `icc run` produced.
pub struct RunOutcome {
    /// The trace.
    pub trace: PathBuf,
    /// summary.json's content (with the loop statistics under `loop`).
    pub summary: crate::simulate::Summary,
    /// Plots written.
    pub plots: Vec<PathBuf>,
}

/// `icc run` fails (exit 1, its output kept) when fewer samples than this had fresh data.
pub const MIN_DATA_FRACTION: f64 = 0.2;

impl RunOutcome {
    /// Why the run does not count as a success: no or too little usable data from the rig. A
    /// measurement the controller rejected (not finite, beyond its range or its estimator's
    /// innovation gate: the summary's `measurements_rejected`, stale samples included) is no
    /// data, so a rig that sends finite garbage fails as one that sends nothing does.
    pub fn problem(&self, url: &str) -> Option<String> {
        let l = self.summary.loop_json();
        let samples = l["samples"].as_u64().unwrap_or(0);
        let missing = l["no_data"].as_u64().unwrap_or(samples).min(samples);
        let rejected = (self.summary.measurements_rejected as u64).min(samples);
        let without = missing.max(rejected);
        let fresh = l["link"]["fresh"].as_u64().unwrap_or(0);
        let fraction = if samples > 0 {
            1.0 - without as f64 / samples as f64
        } else {
            0.0
        };
        if fresh == 0 {
            Some(format!("no measurement arrived from {url}: is the rig (or `icc serve-plant`) running, and sending to this host?"))
        } else if fraction < MIN_DATA_FRACTION && rejected > missing {
            Some(format!(
                "the controller rejected {rejected} of {samples} measurements from {url} as implausible (not finite, or beyond its estimator's innovation gate): the rig sends values the model cannot explain (units, scaling, a corrupt sensor?); the run is kept but does not count as a success"
            ))
        } else if fraction < MIN_DATA_FRACTION {
            Some(format!(
                "only {:.0} % of the samples had fresh data from {url} ({} of {samples}); the run is kept but does not count as a success",
                100.0 * fraction,
                samples - without
            ))
        } else {
            None
        }
    }
}

/// `icc run`: controller `ci` of scenario `sc` (references and adaptation start from it) against
/// the rig at the session's address; writes trace.csv, loop.json, summary.json and plots.
pub fn run_controller(
    model: &Designed,
    sc: &Scenario,
    ci: ir::ControllerId,
    source: &Path,
    session: &Session,
) -> Result<RunOutcome, Failure> {
    // A controller without an estimator measures its whole state (`icc check` refuses it
    // otherwise), so it runs on a rig like any other.
    let c = &model.controllers[ci];
    session.launch(model, sc, source, &["--run", &c.name])?;
    let out = &session.out;
    let trace_path = out.join("trace.csv");
    let trace = crate::simulate::read_trace(model, sc, ci, &trace_path, false)?;
    let mut summary = crate::simulate::summarize(model, sc, ci, &trace)?;
    summary.loop_stats = Some(read_json(&out.join("loop.json"))?);
    let text = crate::simulate::Summary::file_text(std::slice::from_ref(&summary));
    std::fs::write(out.join("summary.json"), text)
        .map_err(|e| format!("cannot write summary.json: {e}"))?;
    let plots = crate::simulate::plot(model, sc, &[(ci, trace)], out)?;
    Ok(RunOutcome {
        trace: trace_path,
        summary,
        plots,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_become_runner_settings_and_bad_ones_are_refused() {
        let f = LinkFaults {
            loss: 0.05,
            delay: Some("2ms".into()),
            outage: Some("100ms@5s".into()),
            ..LinkFaults::default()
        };
        assert_eq!(
            f.settings().unwrap().to_string(),
            "loss=0.05,delay=0.002,outage_for=0.1,outage_at=5"
        );
        for bad in [
            LinkFaults {
                loss: 1.5,
                ..LinkFaults::default()
            },
            LinkFaults {
                outage: Some("100ms".into()),
                ..LinkFaults::default()
            },
            LinkFaults {
                delay: Some("2 parsecs".into()),
                ..LinkFaults::default()
            },
            LinkFaults {
                watchdog: Some("0ms".into()),
                ..LinkFaults::default()
            },
        ] {
            assert!(bad.settings().is_err(), "{bad:?}");
        }
    }

    /// A rig that sends finite garbage fails as one that sends nothing does (#40): 2,998 of
    /// 3,002 measurements rejected is not a success, though every sample had a fresh frame.
    #[test]
    fn rejected_measurements_are_not_data() {
        let outcome = |rejected: u64, no_data: u64| RunOutcome {
            trace: PathBuf::new(),
            summary: crate::simulate::Summary {
                measurements_rejected: rejected as usize,
                loop_stats: Some(serde_json::json!({
                    "samples": 3002, "no_data": no_data, "link": {"fresh": 3000},
                })),
                ..Default::default()
            },
            plots: Vec::new(),
        };
        let why = outcome(2998, 2).problem("udp://rig:1").expect("a failure");
        assert!(why.contains("rejected 2998 of 3002"), "{why}");
        assert!(outcome(3, 2).problem("udp://rig:1").is_none());
        let why = outcome(2900, 2900)
            .problem("udp://rig:1")
            .expect("a failure");
        assert!(why.contains("fresh data"), "{why}");
    }

    #[test]
    fn device_addresses_are_checked() {
        assert!(check_url("udp://127.0.0.1:18000").is_ok());
        assert!(check_url("quarc://10.0.0.2:18000?recv=3&y=0,1").is_ok());
        for bad in ["127.0.0.1:18000", "tcp://h:1", "udp://host", "quarc://h:x"] {
            assert!(check_url(bad).is_err(), "{bad}");
        }
    }
}
