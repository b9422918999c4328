//! The UDP device protocol (docs/protocol.md) over real sockets, for hosts (`std` feature): an
//! [`Endpoint`] that sends and receives frames through a [`LinkMonitor`] and can inject faults on
//! what it sends; the controller side as a [`Backend`] ([`UdpBackend`]), which never hands a
//! controller a corrupt, duplicated or out-of-order frame and applies a safe command when the data
//! goes stale; and the plant side ([`serve`]), a simulated (or any) plant behind the protocol in
//! real time.

use std::collections::VecDeque;
use std::format;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};
use std::vec::Vec;

use crate::backend::Backend;
use crate::protocol::{Frame, Kind, LinkMonitor, LinkStats, MAX_FRAME};
use crate::sim::Rng;

/// Faults injected on the frames an endpoint sends (a lossy link, for tests).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// Probability a frame is dropped.
    pub loss: f64,
    /// Probability one byte of a frame is flipped.
    pub corrupt: f64,
    /// Probability a frame is sent twice.
    pub duplicate: f64,
    /// Extra latency on every frame.
    pub delay: Duration,
    /// No frame leaves during [at, at + length) after the endpoint started.
    pub outage: Option<(Duration, Duration)>,
    /// Seed of the fault generator.
    pub seed: u64,
}

/// One side of a link.
pub struct Endpoint {
    socket: UdpSocket,
    peer: Option<SocketAddr>,
    seq: u32,
    start: Instant,
    /// Faults on sending.
    pub faults: Faults,
    rng: Rng,
    queued: VecDeque<(Instant, Vec<u8>)>,
    /// What arrived, judged.
    pub monitor: LinkMonitor,
}

impl Endpoint {
    /// Binds `local` (e.g. `127.0.0.1:0`); `peer` is where frames go (`None`: answer whoever
    /// sent the last fresh frame, as a server does). `watchdog` bounds how old data may get.
    pub fn bind(
        local: &str,
        peer: Option<SocketAddr>,
        watchdog: Duration,
    ) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        Ok(Endpoint {
            socket,
            peer,
            seq: 0,
            start: Instant::now(),
            faults: Faults::default(),
            rng: Rng::new(0),
            queued: VecDeque::new(),
            monitor: LinkMonitor::new(watchdog.as_micros() as u64),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Sets the faults (and reseeds their generator).
    pub fn set_faults(&mut self, faults: Faults) {
        self.rng = Rng::new(faults.seed);
        self.faults = faults;
    }

    /// µs since this endpoint started.
    pub fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    /// Sends a frame of `values` (through the faults); errors other than a full socket buffer
    /// are returned.
    pub fn send(&mut self, kind: Kind, values: &[f64]) -> std::io::Result<()> {
        let Some(peer) = self.peer else {
            return Ok(());
        };
        let frame = Frame::new(kind, self.seq, self.now_us(), values)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{e:?}")))?;
        self.seq = self.seq.wrapping_add(1);
        let mut buf = [0u8; MAX_FRAME];
        let n = frame
            .encode(&mut buf)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{e:?}")))?;
        let mut bytes = buf[..n].to_vec();
        let elapsed = self.start.elapsed();
        let out = self
            .faults
            .outage
            .is_some_and(|(at, len)| elapsed >= at && elapsed < at + len);
        if out || self.rng.uniform() < self.faults.loss {
            return self.flush(peer);
        }
        if self.rng.uniform() < self.faults.corrupt {
            let at = (self.rng.uniform() * n as f64) as usize % n;
            bytes[at] ^= 1 << ((self.rng.uniform() * 8.0) as u32 % 8);
        }
        let copies = if self.rng.uniform() < self.faults.duplicate {
            2
        } else {
            1
        };
        let due = Instant::now() + self.faults.delay;
        for _ in 0..copies {
            self.queued.push_back((due, bytes.clone()));
        }
        self.flush(peer)
    }

    /// Sends the queued frames that are due.
    fn flush(&mut self, peer: SocketAddr) -> std::io::Result<()> {
        let now = Instant::now();
        while self.queued.front().is_some_and(|(due, _)| *due <= now) {
            if let Some((_, bytes)) = self.queued.pop_front() {
                match self.socket.send_to(&bytes, peer) {
                    Ok(_) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                    // Nobody listening yet (a client started before its server): not an error.
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                    Err(e) => return Err(e),
                }
            }
        }
        Ok(())
    }

    /// Drains the socket and returns the newest fresh frame that arrived (and its sender), if
    /// any; everything else is judged and counted by the monitor.
    pub fn receive(&mut self) -> Option<Frame> {
        if let Some(peer) = self.peer {
            let _ = self.flush(peer);
        }
        let mut newest = None;
        let mut buf = [0u8; MAX_FRAME + 1];
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok((n, from)) => match Frame::decode(&buf[..n]) {
                    Ok(frame) => {
                        let now = self.now_us();
                        match self.monitor.accept(&frame, now) {
                            crate::protocol::Verdict::Fresh
                            | crate::protocol::Verdict::Restarted => {
                                if self.peer.is_none() || frame.kind == Kind::Hello {
                                    self.peer = Some(from);
                                }
                                newest = Some(frame);
                            }
                            _ => {}
                        }
                    }
                    Err(_) => self.monitor.corrupt(),
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return newest,
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                Err(_) => return newest,
            }
        }
    }

    /// Whether the newest fresh data is older than the watchdog.
    pub fn stale(&self) -> bool {
        self.monitor.stale(self.now_us())
    }
}

/// Real-time loop statistics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoopStats {
    /// Samples run.
    pub samples: u64,
    /// Samples whose deadline (the next tick) had passed when the step finished.
    pub deadline_misses: u64,
    /// Samples at which the safe command was applied because the data was stale.
    pub safe_outputs: u64,
    /// Lateness of each tick against its schedule, µs (for jitter percentiles).
    pub lateness_us: Vec<f64>,
}

impl LoopStats {
    /// The p-th percentile of the tick lateness (0 ≤ p ≤ 1), µs.
    pub fn jitter(&self, p: f64) -> f64 {
        let mut v = self.lateness_us.clone();
        if v.is_empty() {
            return 0.0;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize]
    }
}

/// Sleeps until `deadline` (sleeping most of the way, then spinning for the last 200 µs).
fn wait_until(deadline: Instant) {
    loop {
        let now = Instant::now();
        if now >= deadline {
            return;
        }
        let left = deadline - now;
        if left > Duration::from_micros(300) {
            std::thread::sleep(left - Duration::from_micros(200));
        } else {
            std::hint::spin_loop();
        }
    }
}

/// The controller side as a [`Backend`]: one tick per sample on the host's clock; the
/// measurement is the newest fresh frame (NaN when stale, which the estimators reject), and when
/// the data is stale the command sent is `safe` instead of the controller's.
pub struct UdpBackend<const M: usize, const P: usize> {
    /// The link.
    pub link: Endpoint,
    /// The sample period.
    pub sample: Duration,
    /// Stop after this long.
    pub duration: Duration,
    /// The command applied when data is stale.
    pub safe: [f64; M],
    /// Loop statistics.
    pub stats: LoopStats,
    start: Option<Instant>,
    next: Instant,
    y: [f64; P],
}

impl<const M: usize, const P: usize> UdpBackend<M, P> {
    /// A backend on `link` running every `sample` for `duration`.
    pub fn new(link: Endpoint, sample: Duration, duration: Duration, safe: [f64; M]) -> Self {
        UdpBackend {
            link,
            sample,
            duration,
            safe,
            stats: LoopStats::default(),
            start: None,
            next: Instant::now(),
            y: [f64::NAN; P],
        }
    }

    /// The link counters.
    pub fn link_stats(&self) -> LinkStats {
        self.link.monitor.stats
    }
}

impl<const M: usize, const P: usize> Backend<M, P> for UdpBackend<M, P> {
    fn tick(&mut self) -> Option<f64> {
        let start = *self.start.get_or_insert_with(|| {
            self.next = Instant::now();
            Instant::now()
        });
        if self.stats.samples > 0 {
            if Instant::now() > self.next + self.sample {
                self.stats.deadline_misses += 1;
            }
            self.next += self.sample;
            wait_until(self.next);
        } else {
            let _ = self.link.send(Kind::Hello, &[]);
        }
        let late = Instant::now().saturating_duration_since(self.next);
        self.stats.lateness_us.push(late.as_secs_f64() * 1e6);
        self.stats.samples += 1;
        let t = self.next.duration_since(start);
        (t < self.duration).then_some(t.as_secs_f64())
    }

    fn read(&mut self) -> [f64; P] {
        if let Some(frame) = self.link.receive() {
            if frame.kind == Kind::Measurement && frame.len == P {
                self.y.copy_from_slice(frame.channels());
            }
        }
        if self.link.stale() {
            [f64::NAN; P]
        } else {
            self.y
        }
    }

    fn write(&mut self, u: &[f64; M]) {
        let command = if self.link.stale() || u.iter().any(|v| !v.is_finite()) {
            self.stats.safe_outputs += 1;
            self.safe
        } else {
            *u
        };
        let _ = self.link.send(Kind::Command, &command);
    }
}

/// Serves a plant behind the protocol in real time: every `sample` it advances `plant` (a
/// [`Backend`] such as the simulated rig) to the next tick, sends its measurement, and applies the
/// newest fresh command — or `safe` once commands have been stale for longer than the link's
/// watchdog. Returns the loop statistics when the plant stops.
pub fn serve<const M: usize, const P: usize>(
    plant: &mut impl Backend<M, P>,
    link: &mut Endpoint,
    sample: Duration,
    safe: [f64; M],
) -> LoopStats {
    let mut stats = LoopStats::default();
    let mut next = Instant::now();
    let mut u = safe;
    while plant.tick().is_some() {
        let y = plant.read();
        let _ = link.send(Kind::Measurement, &y);
        // Commands for this sample arrive within it; take the newest.
        let deadline = next + sample;
        while Instant::now() < deadline {
            if let Some(frame) = link.receive() {
                if frame.kind == Kind::Command && frame.len == M {
                    u.copy_from_slice(frame.channels());
                }
            }
            std::thread::sleep(Duration::from_micros(50));
        }
        if link.stale() {
            u = safe;
            stats.safe_outputs += 1;
        }
        plant.write(&u);
        stats.samples += 1;
        let late = Instant::now().saturating_duration_since(deadline);
        if late > sample {
            stats.deadline_misses += 1;
        }
        stats.lateness_us.push(late.as_secs_f64() * 1e6);
        next = deadline;
    }
    let _ = link.send(Kind::Bye, &[]);
    stats
}
