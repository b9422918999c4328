//! The Quanser QUARC stream: a QUARC model on the rig's target holds a Stream
//! Server block (URI `tcpip://0.0.0.0:PORT`); a third-party client connects over TCP and each
//! sample both sides write one packed vector of f64 (big-endian by default, the block's byte-order
//! setting). The stream has no header, sequence number or checksum: a sample is the next
//! `8·n` bytes. [`QuarcClient`] is the controller's end, with a channel [`Layout`] mapping the
//! model's signal vectors to the controller's outputs and inputs (index, scale and offset per
//! channel, e.g. encoder counts to radians); [`QuarcServer`] is the plant's end, the part of a
//! QUARC model icc's plant server emulates.
//!
//! What the link can and cannot tell (docs/hardware.md): TCP delivers bytes intact and in order,
//! so there is no corruption, duplication or reordering to detect; a sample that does not come
//! is noticed only by its absence, and a peer that goes away by the connection closing. Samples
//! that are not all finite are rejected. The client reconnects (every 50 ms) whenever it has no
//! connection (on its own thread, so a slow handshake never stalls the loop) — so it may start
//! before the server, and survives the server restarting.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use crate::link::{FaultQueue, Faults, Link};
use ic_runtime::protocol::LinkStats;

/// One channel: `value = scale · raw[index] + offset` on the way in, and
/// `raw[index] = scale · value + offset` on the way out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Channel {
    /// Position in the stream's vector.
    pub index: usize,
    /// Scale.
    pub scale: f64,
    /// Offset.
    pub offset: f64,
}

/// How the QUARC model's vectors map to the controller's outputs y and inputs u.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Width of the vector the model sends each sample.
    pub receive: usize,
    /// Width of the vector the model expects each sample.
    pub send: usize,
    /// One channel per controller output y.
    pub outputs: Vec<Channel>,
    /// One channel per controller input u (the other positions are sent as 0).
    pub inputs: Vec<Channel>,
    /// Big-endian (the default) or little-endian f64.
    pub big_endian: bool,
}

impl Layout {
    /// The identity layout: y and u in order, unscaled.
    pub fn identity(outputs: usize, inputs: usize) -> Layout {
        let ch = |index| Channel {
            index,
            scale: 1.0,
            offset: 0.0,
        };
        Layout {
            receive: outputs,
            send: inputs,
            outputs: (0..outputs).map(ch).collect(),
            inputs: (0..inputs).map(ch).collect(),
            big_endian: true,
        }
    }

    /// Parses the query of a `quarc://HOST:PORT?…` address, e.g.
    /// `recv=3&send=2&y=0*0.001534,2*0.001534&u=1*1+0&order=be`: `recv`/`send` are the vectors'
    /// widths, `y` and `u` one `INDEX[*SCALE][+OFFSET]` per output and input. What is not given
    /// is the identity layout for `outputs` outputs and `inputs` inputs.
    pub fn parse(query: &str, outputs: usize, inputs: usize) -> Result<Layout, String> {
        let mut l = Layout::identity(outputs, inputs);
        let mut widths = (None, None);
        for kv in query.split('&').filter(|s| !s.is_empty()) {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| format!("`{kv}` is not KEY=VALUE"))?;
            let width = || {
                v.parse::<usize>()
                    .map_err(|_| format!("`{k}={v}`: not a width"))
            };
            match k {
                "recv" => widths.0 = Some(width()?),
                "send" => widths.1 = Some(width()?),
                "y" => l.outputs = channels(v, outputs, "y")?,
                "u" => l.inputs = channels(v, inputs, "u")?,
                "order" => {
                    l.big_endian = match v {
                        "be" | "big" => true,
                        "le" | "little" => false,
                        _ => return Err(format!("`order={v}`: say be or le")),
                    }
                }
                _ => return Err(format!("unknown setting `{k}` (recv, send, y, u, order)")),
            }
        }
        let need = |chs: &[Channel]| chs.iter().map(|c| c.index + 1).max().unwrap_or(0);
        l.receive = widths.0.unwrap_or(need(&l.outputs).max(outputs));
        l.send = widths.1.unwrap_or(need(&l.inputs).max(inputs));
        if need(&l.outputs) > l.receive || need(&l.inputs) > l.send {
            return Err(format!(
                "a channel index is outside the vectors (recv={}, send={})",
                l.receive, l.send
            ));
        }
        if l.receive > 256 || l.send > 256 {
            return Err("vectors wider than 256 values".into());
        }
        Ok(l)
    }

    fn encode(&self, v: f64) -> [u8; 8] {
        if self.big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    }

    fn decode(&self, b: &[u8]) -> f64 {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[..8]);
        if self.big_endian {
            f64::from_be_bytes(a)
        } else {
            f64::from_le_bytes(a)
        }
    }
}

fn channels(spec: &str, count: usize, what: &str) -> Result<Vec<Channel>, String> {
    let chs = spec
        .split(',')
        .map(|c| {
            let (rest, offset) = match c.split_once('+') {
                Some((r, o)) => (r, o.parse::<f64>().ok()),
                None => (c, Some(0.0)),
            };
            let (index, scale) = match rest.split_once('*') {
                Some((i, s)) => (i.parse::<usize>().ok(), s.parse::<f64>().ok()),
                None => (rest.parse::<usize>().ok(), Some(1.0)),
            };
            match (index, scale, offset) {
                (Some(index), Some(scale), Some(offset))
                    if scale.is_finite() && offset.is_finite() =>
                {
                    Ok(Channel {
                        index,
                        scale,
                        offset,
                    })
                }
                _ => Err(format!("`{c}` in {what}=…: say INDEX[*SCALE][+OFFSET]")),
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    if chs.len() != count {
        return Err(format!(
            "{what}=… lists {} channels; the controller has {count}",
            chs.len()
        ));
    }
    Ok(chs)
}

/// What one pass over received bytes found.
#[derive(Clone, Debug, PartialEq)]
pub struct Scan {
    /// The newest vector whose values are all finite, decoded through the layout.
    pub newest: Option<Vec<f64>>,
    /// Complete vectors with every value finite.
    pub finite: u64,
    /// Complete vectors with a non-finite value (dropped).
    pub non_finite: u64,
    /// Bytes of complete vectors (a partial vector at the end waits for the rest).
    pub consumed: usize,
}

/// Reads the complete vectors of `width` values in `bytes` in one linear pass (decoding each
/// value once to judge it, and the newest finite vector once more to return it).
pub fn scan(layout: &Layout, bytes: &[u8], width: usize) -> Scan {
    let size = 8 * width;
    let mut out = Scan {
        newest: None,
        finite: 0,
        non_finite: 0,
        consumed: 0,
    };
    if size == 0 {
        return out;
    }
    let complete = bytes.len() / size;
    let mut newest = None;
    for k in 0..complete {
        let vector = &bytes[k * size..(k + 1) * size];
        if vector.chunks(8).all(|b| layout.decode(b).is_finite()) {
            out.finite += 1;
            newest = Some(k);
        } else {
            out.non_finite += 1;
        }
    }
    out.newest = newest.map(|k| {
        bytes[k * size..(k + 1) * size]
            .chunks(8)
            .map(|b| layout.decode(b))
            .collect()
    });
    out.consumed = complete * size;
    out
}

/// Most bytes one `fill` reads from the socket.
const MAX_READ_PER_CALL: usize = 256 << 10;

/// The byte stream of one connection: what has been read but not yet used, what is still to
/// be written, and the faults on sending.
struct Stream {
    socket: Option<TcpStream>,
    inbox: Vec<u8>,
    outbox: Vec<u8>,
    queue: FaultQueue,
}

impl Stream {
    fn new(faults: Faults) -> Stream {
        Stream {
            socket: None,
            inbox: Vec::new(),
            outbox: Vec::new(),
            queue: FaultQueue::new(faults),
        }
    }

    /// Takes up a new connection (or none), with nothing of the old one left over.
    fn attach(&mut self, socket: Option<TcpStream>) {
        self.socket = socket.filter(|s| {
            let _ = s.set_nodelay(true);
            s.set_nonblocking(true).is_ok()
        });
        self.inbox.clear();
        self.outbox.clear();
        self.queue.clear();
    }

    fn drop_connection(&mut self) {
        self.attach(None);
    }

    /// Queues one sample and writes what is due; a peer that stops reading (more than a second
    /// of samples backed up) is dropped.
    fn send(&mut self, bytes: Vec<u8>) {
        if self.socket.is_none() {
            return;
        }
        self.queue.push(bytes);
        self.flush();
    }

    fn flush(&mut self) {
        while let Some(b) = self.queue.pop_due() {
            self.outbox.extend_from_slice(&b);
        }
        let Some(s) = self.socket.as_mut() else {
            return;
        };
        while !self.outbox.is_empty() {
            match s.write(&self.outbox) {
                Ok(0) => return self.drop_connection(),
                Ok(n) => {
                    self.outbox.drain(..n);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => return self.drop_connection(),
            }
        }
        if self.outbox.len() > 1 << 20 {
            self.drop_connection();
        }
    }

    /// Reads what has arrived; returns false if the connection closed.
    fn fill(&mut self) -> bool {
        self.flush();
        let Some(s) = self.socket.as_mut() else {
            return false;
        };
        let mut buf = [0u8; 4096];
        let mut read = 0;
        loop {
            if read >= MAX_READ_PER_CALL {
                // A flood waits in the kernel (and TCP slows its sender); each sample does a
                // bounded amount of work.
                return true;
            }
            match s.read(&mut buf) {
                Ok(0) => {
                    self.drop_connection();
                    return false;
                }
                Ok(n) => {
                    read += n;
                    self.inbox.extend_from_slice(&buf[..n]);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return true,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => {
                    self.drop_connection();
                    return false;
                }
            }
        }
    }
}

/// What both ends share: the stream, the freshness clock and the counters.
struct End {
    stream: Stream,
    layout: Layout,
    start: Instant,
    last_fresh: Option<Instant>,
    watchdog: Duration,
    stats: LinkStats,
    /// Whether a client was ever attached (a later one is a restart).
    had_client: bool,
    /// When the current connection was taken up.
    attached_at: Instant,
}

/// A QUARC server's client that has sent no complete command for this long gives up its slot
/// to a newcomer.
pub const IDLE_CLIENT: Duration = Duration::from_millis(500);

impl End {
    /// Takes every complete vector of `width` values that has arrived; the newest finite one
    /// is returned.
    fn take(&mut self, width: usize) -> Option<Vec<f64>> {
        self.stream.fill();
        let scan = scan(&self.layout, &self.stream.inbox, width);
        self.stats.fresh += scan.finite;
        self.stats.late += scan.finite.saturating_sub(1);
        self.stats.corrupt += scan.non_finite;
        self.stream.inbox.drain(..scan.consumed);
        if scan.newest.is_some() {
            self.last_fresh = Some(Instant::now());
        }
        scan.newest
    }

    fn pack(&self, raw: &[f64]) -> Vec<u8> {
        raw.iter().flat_map(|&v| self.layout.encode(v)).collect()
    }

    fn stale(&self) -> bool {
        self.stream.socket.is_none() || self.last_fresh.is_none_or(|t| t.elapsed() > self.watchdog)
    }
}

/// `faults` if a TCP stream can have them (loss, delay, outages), or why not.
pub fn tcp_faults(faults: Faults) -> Result<Faults, String> {
    if faults.corrupt > 0.0 || faults.duplicate > 0.0 || faults.reorder > 0.0 {
        return Err(
            "a TCP stream is delivered intact, once and in order: corruption, \
                    duplication and reordering cannot happen on the QUARC stream (test them \
                    on the UDP protocol); loss, delay and outages can"
                .into(),
        );
    }
    Ok(faults)
}

/// The controller's end of a QUARC stream.
pub struct QuarcClient {
    addr: SocketAddr,
    end: End,
    next_attempt: Instant,
    connected_once: bool,
    /// A connection attempt under way on its own thread (a TCP handshake may take longer than
    /// a sample; the loop must not wait for it).
    pending: Option<std::sync::mpsc::Receiver<std::io::Result<TcpStream>>>,
}

impl QuarcClient {
    /// A client for the Stream Server at `addr` (`HOST:PORT`) with `layout`; it connects on
    /// first use and again whenever the connection is lost. `watchdog` bounds how old data may
    /// get before the safe command is applied.
    pub fn new(addr: &str, layout: Layout, watchdog: Duration) -> Result<QuarcClient, String> {
        let addr = addr
            .to_socket_addrs()
            .map_err(|e| format!("`{addr}`: {e}"))?
            .next()
            .ok_or_else(|| format!("`{addr}` resolves to no address"))?;
        Ok(QuarcClient {
            addr,
            end: End {
                stream: Stream::new(Faults::default()),
                layout,
                start: Instant::now(),
                last_fresh: None,
                watchdog,
                stats: LinkStats::default(),
                had_client: false,
                attached_at: Instant::now(),
            },
            next_attempt: Instant::now(),
            connected_once: false,
            pending: None,
        })
    }

    /// Faults on what this end sends (loss, delay, outage; a TCP stream cannot corrupt,
    /// duplicate or reorder).
    pub fn set_faults(&mut self, faults: Faults) -> Result<(), String> {
        self.end.stream.queue = FaultQueue::new(tcp_faults(faults)?);
        Ok(())
    }

    /// Whether a connection is up.
    pub fn connected(&self) -> bool {
        self.end.stream.socket.is_some()
    }

    /// Starts a connection attempt if there is no connection (at most every 50 ms, one at a
    /// time, each given a second) and takes up one that has succeeded.
    fn ensure_connected(&mut self) {
        if self.end.stream.socket.is_some() {
            return;
        }
        if let Some(attempt) = &self.pending {
            match attempt.try_recv() {
                Ok(Ok(s)) => {
                    if self.connected_once {
                        self.end.stats.restarts += 1;
                    }
                    self.connected_once = true;
                    self.end.stream.attach(Some(s));
                    self.end.last_fresh = None;
                    self.pending = None;
                }
                Ok(Err(_)) | Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    self.pending = None;
                    self.next_attempt = Instant::now() + Duration::from_millis(50);
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => {}
            }
            return;
        }
        if Instant::now() < self.next_attempt {
            return;
        }
        let (tx, rx) = std::sync::mpsc::channel();
        let addr = self.addr;
        std::thread::spawn(move || {
            let _ = tx.send(TcpStream::connect_timeout(&addr, Duration::from_secs(1)));
        });
        self.pending = Some(rx);
    }

    /// µs since the client was made.
    pub fn now_us(&self) -> u64 {
        self.end.start.elapsed().as_micros() as u64
    }
}

impl Link for QuarcClient {
    fn send(&mut self, u: &[f64]) {
        self.ensure_connected();
        let l = &self.end.layout;
        let mut raw = std::vec![0.0; l.send];
        for (c, &v) in l.inputs.iter().zip(u) {
            raw[c.index] = c.scale * v + c.offset;
        }
        let bytes = self.end.pack(&raw);
        self.end.stream.send(bytes);
    }

    fn receive(&mut self, y: &mut [f64]) -> bool {
        self.ensure_connected();
        let width = self.end.layout.receive;
        let Some(raw) = self.end.take(width) else {
            return false;
        };
        if self.end.layout.outputs.len() != y.len() {
            return false;
        }
        for (out, c) in y.iter_mut().zip(&self.end.layout.outputs) {
            *out = c.scale * raw[c.index] + c.offset;
        }
        true
    }

    fn stale(&self) -> bool {
        self.end.stale()
    }

    fn stats(&self) -> LinkStats {
        self.end.stats
    }

    fn restart_fault_clock(&mut self) {
        self.end.stream.queue.restart_clock();
    }

    fn open(&mut self) {
        self.ensure_connected();
    }
}

/// The plant's end of a QUARC stream: the Stream Server block. It accepts one client at a time
/// (a new connection replaces the old one, so a client that restarts is served again) and uses
/// the identity layout.
pub struct QuarcServer {
    listener: TcpListener,
    end: End,
}

impl QuarcServer {
    /// Listens on `addr` (e.g. `127.0.0.1:18000`); `watchdog` bounds how old commands may get.
    pub fn bind(addr: &str, watchdog: Duration) -> std::io::Result<QuarcServer> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        Ok(QuarcServer {
            listener,
            end: End {
                stream: Stream::new(Faults::default()),
                layout: Layout::identity(0, 0),
                start: Instant::now(),
                last_fresh: None,
                watchdog,
                stats: LinkStats::default(),
                had_client: false,
                attached_at: Instant::now(),
            },
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Faults on what this end sends (loss, delay, outage).
    pub fn set_faults(&mut self, faults: Faults) -> Result<(), String> {
        self.end.stream.queue = FaultQueue::new(tcp_faults(faults)?);
        Ok(())
    }

    /// Takes a client if none is connected. Like the Stream Server block, it keeps its client
    /// until that connection is lost: a second client is refused (closed at once, counted in
    /// `refused`), so nobody can evict a running controller — unless the client it has sent no
    /// complete command for [`IDLE_CLIENT`] (or twice the watchdog, if longer): a connection
    /// that sends three bytes and idles does not hold the only slot.
    fn accept(&mut self) {
        while let Ok((s, _)) = self.listener.accept() {
            if self.end.stream.socket.is_some() {
                // Only with a newcomer waiting: notice a client that has gone (its data stays
                // queued for `take`), so that the per-sample path reads the socket once.
                self.end.stream.fill();
            }
            let idle = self.end.watchdog.saturating_mul(2).max(IDLE_CLIENT);
            let since = self.end.last_fresh.unwrap_or(self.end.attached_at);
            if self.end.stream.socket.is_some() && since.elapsed() > idle {
                self.end.stream.drop_connection();
            }
            if self.end.stream.socket.is_some() {
                self.end.stats.refused += 1;
                drop(s);
                continue;
            }
            if self.end.had_client {
                self.end.stats.restarts += 1;
            }
            self.end.had_client = true;
            self.end.stream.attach(Some(s));
            self.end.last_fresh = None;
            self.end.attached_at = Instant::now();
        }
    }
}

impl Link for QuarcServer {
    fn send(&mut self, y: &[f64]) {
        self.accept();
        let bytes = self.end.pack(y);
        self.end.stream.send(bytes);
    }

    fn receive(&mut self, u: &mut [f64]) -> bool {
        self.accept();
        match self.end.take(u.len()) {
            Some(raw) => {
                u.copy_from_slice(&raw);
                true
            }
            None => false,
        }
    }

    fn stale(&self) -> bool {
        self.end.stale()
    }

    fn stats(&self) -> LinkStats {
        self.end.stats
    }

    fn restart_fault_clock(&mut self) {
        self.end.stream.queue.restart_clock();
    }
}

#[cfg(test)]
mod tests;
