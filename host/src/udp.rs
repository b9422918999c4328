//! The UDP device protocol (docs/protocol.md) over real sockets, for hosts: an
//! [`Endpoint`] that sends and receives frames through a [`LinkMonitor`] and can inject faults on
//! what it sends, and [`UdpLink`], an endpoint as a [`Link`] — so that the controller side
//! ([`crate::link::LinkBackend`]) never hands a controller a corrupt, duplicated or out-of-order
//! frame, and the plant side ([`crate::link::serve`]) serves a plant behind it.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

pub use crate::link::Faults;
use crate::link::{FaultQueue, Link};
use ic_runtime::protocol::{Frame, Key, Kind, LinkMonitor, LinkStats, Verdict, MAX_FRAME};

/// One side of a link.
pub struct Endpoint {
    socket: UdpSocket,
    peer: Option<SocketAddr>,
    /// A server (bound without a peer) answers whoever sent the newest fresh data.
    answers_sender: bool,
    /// This endpoint's session id, in every frame it sends.
    session: u64,
    seq: u32,
    start: Instant,
    queue: FaultQueue,
    /// What arrived, judged.
    pub monitor: LinkMonitor,
    /// The pre-shared key: with one, frames are sent and taken authenticated only (version 3).
    key: Option<Key>,
}

/// A session id for a new endpoint: its start time in µs since the Unix epoch, and larger than
/// any this process handed out before (so a restart within one process is newer too).
fn new_session() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static LAST: AtomicU64 = AtomicU64::new(0);
    let now = epoch_us().max(1);
    let mut prev = LAST.load(Ordering::Relaxed);
    loop {
        let next = now.max(prev + 1);
        match LAST.compare_exchange(prev, next, Ordering::Relaxed, Ordering::Relaxed) {
            Ok(_) => return next,
            Err(p) => prev = p,
        }
    }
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
            answers_sender: peer.is_none(),
            session: new_session(),
            peer,
            seq: 0,
            start: Instant::now(),
            queue: FaultQueue::new(Faults::default()),
            monitor: LinkMonitor::new(watchdog.as_micros() as u64),
            key: None,
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Authenticates the link with `key` (protocol version 3): frames are signed, and only
    /// frames whose tag verifies are taken; anything else counts as `unauthenticated`.
    pub fn set_key(&mut self, key: Key) {
        self.key = Some(key);
    }

    /// Sets the faults on sending (and reseeds their generator; an outage's clock starts now).
    pub fn set_faults(&mut self, faults: Faults) {
        self.queue = FaultQueue::new(faults);
    }

    /// The faults on sending.
    pub fn faults(&self) -> Faults {
        self.queue.faults()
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
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{e:?}")))?
            .in_session(self.session);
        self.seq = self.seq.wrapping_add(1);
        let mut buf = [0u8; MAX_FRAME];
        let n = match &self.key {
            Some(key) => frame.encode_signed(key, &mut buf),
            None => frame.encode(&mut buf),
        }
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{e:?}")))?;
        self.queue.push(buf[..n].to_vec());
        self.flush(peer)
    }

    /// Sends the queued frames that are due.
    fn flush(&mut self, peer: SocketAddr) -> std::io::Result<()> {
        while let Some(bytes) = self.queue.pop_due() {
            match self.socket.send_to(&bytes, peer) {
                Ok(_) => {}
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                // Nobody listening yet (a client started before its server): not an error.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Drains the socket and returns the newest fresh frame that arrived (and its sender), if
    /// any; everything else is judged and counted by the monitor.
    pub fn receive(&mut self, kind: Kind, width: usize) -> Option<Frame> {
        if let Some(peer) = self.peer {
            if self.flush(peer).is_err() {
                self.monitor.stats.send_errors += 1;
            }
        }
        let mut newest = None;
        let mut buf = [0u8; MAX_FRAME + 1];
        let ceiling = epoch_us().saturating_add(MAX_SESSION_AHEAD.as_micros() as u64);
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok((n, from)) => match Frame::decode_with(&buf[..n], self.key.as_ref()) {
                    Ok(frame) if !self.admits(from, &frame, ceiling) => {}
                    Ok(frame) => {
                        let now = self.now_us();
                        match self.monitor.judge(&frame, kind, width, now) {
                            Verdict::Fresh | Verdict::Restarted => {
                                if self.answers_sender {
                                    self.peer = Some(from);
                                }
                                newest = Some(frame);
                            }
                            Verdict::Hello if self.answers_sender => self.peer = Some(from),
                            _ => {}
                        }
                    }
                    Err(e) if e.is_authentication() => self.monitor.stats.unauthenticated += 1,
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

    /// Whether a well-formed frame from `from` may be judged at all (docs/protocol.md, threat
    /// model). A client takes frames only from the address it talks to. A server is pinned to
    /// its controller while that controller's data is fresh: another address is refused
    /// (counted in `refused`) until the data has gone stale, so a second sender can neither
    /// take the measurements nor feed commands. A session more than [`MAX_SESSION_AHEAD`]
    /// ahead of this host's clock (`ceiling`, read once per drain) is no real start time (sessions are µs since the Unix
    /// epoch): it is rejected, so that one forged frame of session 2⁶⁴ − 1 cannot make every
    /// genuine frame "of an earlier session".
    fn admits(&mut self, from: SocketAddr, frame: &Frame, ceiling: u64) -> bool {
        if frame.session > ceiling {
            self.monitor.stats.rejected += 1;
            return false;
        }
        let foreign = match self.peer {
            Some(peer) if !self.answers_sender => peer != from,
            Some(peer) => peer != from && !self.stale(),
            None => false,
        };
        if foreign {
            self.monitor.stats.refused += 1;
        }
        !foreign
    }
}

/// How far ahead of this host's clock a peer's session (its start time) may be: clocks of the
/// two machines may differ, but not by this much.
pub const MAX_SESSION_AHEAD: Duration = Duration::from_secs(24 * 3600);

/// µs since the Unix epoch.
fn epoch_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// An [`Endpoint`] as a [`Link`]: a controller's sends commands and takes measurements, a
/// plant's the other way round.
pub struct UdpLink {
    /// The endpoint.
    pub endpoint: Endpoint,
    outgoing: Kind,
    incoming: Kind,
}

impl UdpLink {
    /// The controller's end: talks to the plant at `peer`.
    pub fn controller(endpoint: Endpoint) -> UdpLink {
        UdpLink {
            endpoint,
            outgoing: Kind::Command,
            incoming: Kind::Measurement,
        }
    }

    /// The plant's end: answers whichever controller last sent a fresh frame.
    pub fn plant(endpoint: Endpoint) -> UdpLink {
        UdpLink {
            endpoint,
            outgoing: Kind::Measurement,
            incoming: Kind::Command,
        }
    }
}

impl Link for UdpLink {
    fn send(&mut self, values: &[f64]) {
        if self.endpoint.send(self.outgoing, values).is_err() {
            self.endpoint.monitor.stats.send_errors += 1;
        }
    }

    fn receive(&mut self, out: &mut [f64]) -> bool {
        match self.endpoint.receive(self.incoming, out.len()) {
            Some(frame) => {
                out.copy_from_slice(frame.channels());
                true
            }
            None => false,
        }
    }

    fn stale(&self) -> bool {
        self.endpoint.stale()
    }

    fn stats(&self) -> LinkStats {
        self.endpoint.monitor.stats
    }

    fn open(&mut self) {
        let _ = self.endpoint.send(Kind::Hello, &[]);
    }

    fn close(&mut self) {
        let _ = self.endpoint.send(Kind::Bye, &[]);
    }

    fn restart_fault_clock(&mut self) {
        self.endpoint.queue.restart_clock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn endpoint(peer: Option<SocketAddr>) -> Endpoint {
        Endpoint::bind("127.0.0.1:0", peer, Duration::from_millis(50)).expect("bind")
    }

    /// Sends a raw frame from `socket` to `to`.
    fn forge(
        socket: &UdpSocket,
        to: SocketAddr,
        kind: Kind,
        session: u64,
        seq: u32,
        values: &[f64],
    ) {
        let frame = Frame::new(kind, seq, 0, values)
            .unwrap()
            .in_session(session);
        let mut buf = [0u8; MAX_FRAME];
        let n = frame.encode(&mut buf).unwrap();
        socket.send_to(&buf[..n], to).unwrap();
    }

    /// A rogue on another port can neither take a server's measurements (a hello of the
    /// current session) nor lock its controller out (session 2⁶⁴ − 1); a client takes nothing
    /// from any address but its server's (#40).
    #[test]
    fn the_peer_is_pinned_and_sessions_bounded() {
        let mut server = endpoint(None);
        let server_addr = server.local_addr().unwrap();
        let mut controller = endpoint(Some(server_addr));
        let rogue = UdpSocket::bind("127.0.0.1:0").unwrap();
        let step = |server: &mut Endpoint, controller: &mut Endpoint, k: usize| {
            controller.send(Kind::Command, &[k as f64]).unwrap();
            std::thread::sleep(Duration::from_millis(1));
            let got = server.receive(Kind::Command, 1);
            server.send(Kind::Measurement, &[0.25]).unwrap();
            std::thread::sleep(Duration::from_millis(1));
            (got, controller.receive(Kind::Measurement, 1))
        };
        for k in 0..5 {
            step(&mut server, &mut controller, k);
        }
        let session = controller.session;
        let mut fresh = (0, 0);
        for k in 5..105 {
            forge(&rogue, server_addr, Kind::Hello, session, 0, &[]);
            forge(
                &rogue,
                server_addr,
                Kind::Command,
                u64::MAX,
                k as u32,
                &[99.0],
            );
            forge(
                &rogue,
                controller.local_addr().unwrap(),
                Kind::Measurement,
                server.session,
                1 << 30,
                &[99.0],
            );
            let (c, m) = step(&mut server, &mut controller, k);
            if let Some(c) = c {
                assert_eq!(
                    c.channels(),
                    [k as f64],
                    "the server took the rogue's command"
                );
                fresh.0 += 1;
            }
            if let Some(m) = m {
                assert_eq!(
                    m.channels(),
                    [0.25],
                    "the controller took the rogue's measurement"
                );
                fresh.1 += 1;
            }
        }
        assert!(
            fresh.0 > 90 && fresh.1 > 90,
            "the real loop lost its link: {fresh:?}"
        );
        assert!(
            server.monitor.stats.refused >= 90,
            "{:?}",
            server.monitor.stats
        );
        assert!(
            server.monitor.stats.rejected >= 90,
            "{:?}",
            server.monitor.stats
        );
        assert_eq!(server.monitor.stats.restarts, 0);
        assert!(controller.monitor.stats.refused >= 90);
        // Once the controller has gone quiet past the watchdog, another may take over.
        std::thread::sleep(Duration::from_millis(80));
        let mut second = endpoint(Some(server_addr));
        let mut taken = false;
        for k in 0..50 {
            let (c, _) = step(&mut server, &mut second, k);
            taken |= c.is_some();
        }
        assert!(taken, "a new controller is served once the old one is gone");
    }

    /// With a pre-shared key (protocol version 3) the loop runs as before, and a sender
    /// without the key — unsigned frames, or signed with another key — is never taken, not
    /// even when the real controller has gone quiet and the server would follow a newcomer.
    #[test]
    fn a_keyed_link_takes_only_authentic_frames() {
        let key = Key([0x5a; 32]);
        let mut server = endpoint(None);
        server.set_key(key.clone());
        let server_addr = server.local_addr().unwrap();
        let mut controller = endpoint(Some(server_addr));
        controller.set_key(key);
        let mut taken = 0;
        for k in 0..20 {
            controller.send(Kind::Command, &[k as f64]).unwrap();
            std::thread::sleep(Duration::from_millis(1));
            taken += usize::from(server.receive(Kind::Command, 1).is_some());
            server.send(Kind::Measurement, &[0.25]).unwrap();
        }
        assert!(taken >= 18, "{taken}");
        std::thread::sleep(Duration::from_millis(80)); // the controller's data goes stale
        let rogue = UdpSocket::bind("127.0.0.1:0").unwrap();
        let session = controller.session + 1;
        let mut wrong = endpoint(Some(server_addr));
        wrong.set_key(Key([0xa5; 32]));
        for k in 0..50 {
            forge(&rogue, server_addr, Kind::Hello, session, 0, &[]);
            forge(&rogue, server_addr, Kind::Command, session, k, &[99.0]);
            wrong.send(Kind::Command, &[99.0]).unwrap();
            std::thread::sleep(Duration::from_millis(1));
            assert!(
                server.receive(Kind::Command, 1).is_none(),
                "an unauthenticated command was taken"
            );
        }
        assert!(
            server.monitor.stats.unauthenticated >= 140,
            "{:?}",
            server.monitor.stats
        );
    }
}
