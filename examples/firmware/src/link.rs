//! The firmware's end of an authenticated link (protocol version 3, docs/protocol.md): a rig's
//! firmware signs each measurement frame and takes a command only if its tag verifies under the
//! pre-shared key, in `no_std` without a heap. The key is the same 32 bytes as the host's key
//! file (`icc run --key FILE`); here it is a constant the board's configuration provides.

use ic_runtime::protocol::{Frame, Key, Kind, LinkMonitor, Verdict, MAX_FRAME};

/// The rig's end: its session, its sequence and the monitor that judges the commands.
pub struct RigLink {
    key: Key,
    session: u64,
    seq: u32,
    /// The commands that arrived, judged (fresh, late, duplicated, unauthenticated, …).
    pub monitor: LinkMonitor,
}

impl RigLink {
    /// A rig link under `key`; `session` must grow with every boot (a counter kept in flash,
    /// or the start time where the board has a clock); `watchdog_us` bounds how old a command
    /// may get before the safe output applies.
    pub fn new(key: Key, session: u64, watchdog_us: u64) -> RigLink {
        RigLink {
            key,
            session,
            seq: 0,
            monitor: LinkMonitor::new(watchdog_us),
        }
    }

    /// The signed measurement frame of `y` at `stamp_us` into `out`: its length (0 if `y` has
    /// more channels than a frame carries).
    pub fn measurement(&mut self, y: &[f64], stamp_us: u64, out: &mut [u8; MAX_FRAME]) -> usize {
        let Ok(frame) = Frame::new(Kind::Measurement, self.seq, stamp_us, y) else {
            return 0;
        };
        self.seq = self.seq.wrapping_add(1);
        frame
            .in_session(self.session)
            .encode_signed(&self.key, out)
            .unwrap_or(0)
    }

    /// The command a datagram carries, if it is authentic, fresh and of `width` channels
    /// (into `u`); anything else is judged, counted and dropped.
    pub fn command(&mut self, datagram: &[u8], width: usize, now_us: u64, u: &mut [f64]) -> bool {
        let frame = match Frame::decode_with(datagram, Some(&self.key)) {
            Ok(f) => f,
            Err(e) if e.is_authentication() => {
                self.monitor.stats.unauthenticated += 1;
                return false;
            }
            Err(_) => {
                self.monitor.corrupt();
                return false;
            }
        };
        match self.monitor.judge(&frame, Kind::Command, width, now_us) {
            Verdict::Fresh | Verdict::Restarted if u.len() == width => {
                u.copy_from_slice(frame.channels());
                true
            }
            _ => false,
        }
    }

    /// Whether the newest command is older than the watchdog.
    pub fn stale(&self, now_us: u64) -> bool {
        self.monitor.stale(now_us)
    }
}
