//! What a device link must do, whatever carries it: the [`Link`] trait that both
//! device protocols implement (icc's UDP frames, [`crate::udp`]; the QUARC stream,
//! [`crate::quarc`]), the fault injector they share ([`FaultQueue`]), the controller side as a
//! [`Backend`] ([`LinkBackend`]: fresh data only, the safe command when data is stale, loop
//! statistics), and the plant side ([`Server`], [`serve`]: a simulated or any plant behind a link
//! in real time).

use std::time::{Duration, Instant};

use ic_runtime::backend::Backend;
use ic_runtime::protocol::LinkStats;
use ic_runtime::sim::Rng;

/// One end of a device link carrying one vector of f64 per sample each way.
pub trait Link {
    /// Sends one sample's values (a measurement from a plant, a command from a controller).
    /// Transport errors are not the caller's business: a link that cannot send goes stale at
    /// the other end, whose watchdog handles it.
    fn send(&mut self, values: &[f64]);
    /// Takes what has arrived; if a fresh, well-formed sample of `out.len()` values is among it,
    /// copies the newest into `out` and returns true.
    fn receive(&mut self, out: &mut [f64]) -> bool;
    /// Whether the newest fresh data is older than the watchdog (or none has come yet).
    fn stale(&self) -> bool;
    /// The counters.
    fn stats(&self) -> LinkStats;
    /// Called once before the first sample (a client announcing itself).
    fn open(&mut self) {}
    /// Called once after the last sample (saying goodbye).
    fn close(&mut self) {}
    /// Starts the faults' clock (an outage's `at`) again from now.
    fn restart_fault_clock(&mut self) {}
}

/// Faults injected on the frames a link sends (a misbehaving network, for tests).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// Probability a frame is dropped.
    pub loss: f64,
    /// Probability one bit of a frame is flipped.
    pub corrupt: f64,
    /// Probability a frame is sent twice.
    pub duplicate: f64,
    /// Probability a frame is held back by `reorder_lag`, so that later ones overtake it.
    pub reorder: f64,
    /// How long a reordered frame is held back.
    pub reorder_lag: Duration,
    /// Extra latency on every frame.
    pub delay: Duration,
    /// No frame leaves during [at, at + length) after the first frame was sent (or since
    /// [`Link::restart_fault_clock`]).
    pub outage: Option<(Duration, Duration)>,
    /// Seed of the fault generator.
    pub seed: u64,
}

impl Faults {
    /// Whether any fault is set.
    pub fn any(&self) -> bool {
        self.loss > 0.0
            || self.corrupt > 0.0
            || self.duplicate > 0.0
            || self.reorder > 0.0
            || self.delay > Duration::ZERO
            || self.outage.is_some()
    }
}

/// Outgoing frames through [`Faults`]: dropped, corrupted, duplicated, held back or delayed, then
/// released in the order they fall due.
#[derive(Debug)]
pub struct FaultQueue {
    faults: Faults,
    rng: Rng,
    start: Option<Instant>,
    /// (due, bytes), sorted by due time (stable: equal times keep their order).
    queued: Vec<(Instant, Vec<u8>)>,
}

impl FaultQueue {
    /// A queue with `faults`, whose outage clock starts with the first frame.
    pub fn new(faults: Faults) -> FaultQueue {
        FaultQueue {
            faults,
            rng: Rng::new(faults.seed),
            start: None,
            queued: Vec::new(),
        }
    }

    /// Starts the outage clock again from now.
    pub fn restart_clock(&mut self) {
        self.start = Some(Instant::now());
    }

    /// The faults.
    pub fn faults(&self) -> Faults {
        self.faults
    }

    /// Queues one frame through the faults.
    pub fn push(&mut self, mut bytes: Vec<u8>) {
        let f = self.faults;
        let elapsed = self.start.get_or_insert_with(Instant::now).elapsed();
        let out = f
            .outage
            .is_some_and(|(at, len)| elapsed >= at && elapsed < at + len);
        if out || (f.loss > 0.0 && self.rng.uniform() < f.loss) {
            return;
        }
        if f.corrupt > 0.0 && self.rng.uniform() < f.corrupt && !bytes.is_empty() {
            let n = bytes.len();
            let at = (self.rng.uniform() * n as f64) as usize % n;
            bytes[at] ^= 1 << ((self.rng.uniform() * 8.0) as u32 % 8);
        }
        let mut due = Instant::now() + f.delay;
        if f.reorder > 0.0 && self.rng.uniform() < f.reorder {
            due += f.reorder_lag;
        }
        let copies = if f.duplicate > 0.0 && self.rng.uniform() < f.duplicate {
            2
        } else {
            1
        };
        for _ in 0..copies {
            let at = self.queued.partition_point(|(d, _)| *d <= due);
            self.queued.insert(at, (due, bytes.clone()));
        }
    }

    /// The next frame that is due, if any.
    pub fn pop_due(&mut self) -> Option<Vec<u8>> {
        if self
            .queued
            .first()
            .is_some_and(|(d, _)| *d <= Instant::now())
        {
            Some(self.queued.remove(0).1)
        } else {
            None
        }
    }

    /// Drops everything queued (the connection it was meant for is gone).
    pub fn clear(&mut self) {
        self.queued.clear();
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
    /// Samples at which no fresh data had arrived (the previous data was used, or none).
    pub no_data: u64,
    /// Lateness of each tick against its schedule, µs (for jitter percentiles).
    pub lateness_us: Vec<f64>,
    /// Time from reading the measurement to writing the command, per sample, µs.
    pub compute_us: Vec<f64>,
}

/// The p-th percentile (0 ≤ p ≤ 1, nearest rank) of `v`; 0 when empty.
pub fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize]
}

impl LoopStats {
    /// The p-th percentile of the tick lateness (0 ≤ p ≤ 1), µs.
    pub fn jitter(&self, p: f64) -> f64 {
        percentile(&self.lateness_us, p)
    }

    /// The p-th percentile of the per-step compute time, µs.
    pub fn compute(&self, p: f64) -> f64 {
        percentile(&self.compute_us, p)
    }
}

/// Sleeps until `deadline` (sleeping most of the way, then spinning for the last 200 µs).
pub fn wait_until(deadline: Instant) {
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
/// measurement is the newest fresh sample (NaN when stale, which the estimators reject), and when
/// the data is stale, or the command is not finite, the command sent is `safe` instead.
pub struct LinkBackend<L: Link, const M: usize, const P: usize> {
    /// The link.
    pub link: L,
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
    read_at: Instant,
    /// The newest fresh measurement, once one has come.
    last: Option<[f64; P]>,
}

impl<L: Link, const M: usize, const P: usize> LinkBackend<L, M, P> {
    /// A backend on `link` running every `sample` for `duration`.
    pub fn new(link: L, sample: Duration, duration: Duration, safe: [f64; M]) -> Self {
        LinkBackend {
            link,
            sample,
            duration,
            safe,
            stats: LoopStats::default(),
            start: None,
            next: Instant::now(),
            read_at: Instant::now(),
            last: None,
        }
    }

    /// The link counters.
    pub fn link_stats(&self) -> LinkStats {
        self.link.stats()
    }

    /// Whether the data is stale (the safe command goes out).
    pub fn stale(&self) -> bool {
        self.link.stale()
    }

    /// The newest fresh measurement ever received, stale or not; `None` before the first.
    pub fn last(&self) -> Option<[f64; P]> {
        self.last
    }
}

impl<L: Link, const M: usize, const P: usize> Backend<M, P> for LinkBackend<L, M, P> {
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
            self.link.open();
        }
        let late = Instant::now().saturating_duration_since(self.next);
        self.stats.lateness_us.push(late.as_secs_f64() * 1e6);
        self.stats.samples += 1;
        let t = self.next.duration_since(start);
        if t < self.duration {
            Some(t.as_secs_f64())
        } else {
            self.link.close();
            None
        }
    }

    fn read(&mut self) -> [f64; P] {
        let mut fresh = [0.0; P];
        if self.link.receive(&mut fresh) {
            self.last = Some(fresh);
        } else {
            self.stats.no_data += 1;
        }
        self.read_at = Instant::now();
        match self.last {
            Some(y) if !self.link.stale() => y,
            _ => [f64::NAN; P],
        }
    }

    fn write(&mut self, u: &[f64; M]) {
        self.stats
            .compute_us
            .push(self.read_at.elapsed().as_secs_f64() * 1e6);
        let command = if self.link.stale() || u.iter().any(|v| !v.is_finite()) {
            self.stats.safe_outputs += 1;
            self.safe
        } else {
            *u
        };
        self.link.send(&command);
    }
}

/// The plant side of a link, one sample at a time: [`Server::exchange`] sends the plant's
/// measurement, collects the commands that arrive within the sample and returns the newest — or
/// `safe` once commands have been stale for longer than the link's watchdog.
pub struct Server<L: Link, const M: usize> {
    /// The link.
    pub link: L,
    /// The sample period.
    pub sample: Duration,
    /// The command applied when commands are stale.
    pub safe: [f64; M],
    /// Loop statistics.
    pub stats: LoopStats,
    u: [f64; M],
    next: Option<Instant>,
}

impl<L: Link, const M: usize> Server<L, M> {
    /// A server on `link` with period `sample`.
    pub fn new(link: L, sample: Duration, safe: [f64; M]) -> Self {
        Server {
            link,
            sample,
            safe,
            stats: LoopStats::default(),
            u: safe,
            next: None,
        }
    }

    /// One sample: sends `y`, waits out the sample collecting commands, returns the command to
    /// apply over the next sample.
    pub fn exchange(&mut self, y: &[f64]) -> [f64; M] {
        let start = *self.next.get_or_insert_with(Instant::now);
        self.link.send(y);
        let deadline = start + self.sample;
        let mut fresh = false;
        let mut got = [0.0; M];
        loop {
            if self.link.receive(&mut got) {
                self.u = got;
                fresh = true;
            }
            if Instant::now() >= deadline {
                break;
            }
            std::thread::sleep(Duration::from_micros(50));
        }
        if !fresh {
            self.stats.no_data += 1;
        }
        if self.link.stale() {
            self.u = self.safe;
            self.stats.safe_outputs += 1;
        }
        self.stats.samples += 1;
        let late = Instant::now().saturating_duration_since(deadline);
        if late > self.sample {
            self.stats.deadline_misses += 1;
        }
        self.stats.lateness_us.push(late.as_secs_f64() * 1e6);
        self.next = Some(deadline);
        self.u
    }
}

/// Serves `plant` (a [`Backend`] such as the simulated rig) behind `link` in real time until the
/// plant stops; returns the loop statistics.
pub fn serve<L: Link, const M: usize, const P: usize>(
    plant: &mut impl Backend<M, P>,
    link: L,
    sample: Duration,
    safe: [f64; M],
) -> (LoopStats, L) {
    let mut server = Server::new(link, sample, safe);
    while plant.tick().is_some() {
        let y = plant.read();
        let u = server.exchange(&y);
        plant.write(&u);
    }
    server.link.close();
    (server.stats, server.link)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec;

    #[test]
    fn the_fault_queue_drops_duplicates_and_reorders_at_the_rates_asked() {
        let mut q = FaultQueue::new(Faults {
            loss: 0.1,
            duplicate: 0.05,
            seed: 3,
            ..Faults::default()
        });
        for i in 0..10_000u32 {
            q.push(i.to_le_bytes().to_vec());
        }
        let mut out = Vec::new();
        while let Some(b) = q.pop_due() {
            out.push(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        }
        let mut distinct = out.clone();
        distinct.dedup();
        let lost = 10_000 - distinct.len();
        let dup = out.len() - distinct.len();
        assert!((900..1100).contains(&lost), "lost {lost}");
        assert!((350..550).contains(&dup), "duplicated {dup}");
        assert!(out.windows(2).all(|w| w[0] <= w[1]), "no reordering asked");

        let mut q = FaultQueue::new(Faults {
            reorder: 0.2,
            reorder_lag: Duration::from_millis(2),
            seed: 4,
            ..Faults::default()
        });
        for i in 0..200u32 {
            q.push(i.to_le_bytes().to_vec());
            std::thread::sleep(Duration::from_micros(100));
        }
        std::thread::sleep(Duration::from_millis(3));
        let mut out = Vec::new();
        while let Some(b) = q.pop_due() {
            out.push(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        }
        assert_eq!(out.len(), 200, "reordering loses nothing");
        let inversions = out.windows(2).filter(|w| w[0] > w[1]).count();
        assert!(inversions > 10, "{inversions} inversions");
    }

    #[test]
    fn an_outage_sends_nothing_during_its_window() {
        let mut q = FaultQueue::new(Faults {
            outage: Some((Duration::ZERO, Duration::from_secs(3600))),
            ..Faults::default()
        });
        q.push(vec![1, 2, 3]);
        assert!(q.pop_due().is_none());
    }

    #[test]
    fn percentiles_by_nearest_rank() {
        let v: Vec<f64> = (1..=101).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.5), 51.0);
        assert_eq!(percentile(&v, 0.99), 100.0);
        assert_eq!(percentile(&v, 1.0), 101.0);
        assert_eq!(percentile(&[], 0.5), 0.0);
    }
}
