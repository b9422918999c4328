//! icc's UDP device protocol (docs/protocol.md): versioned frames with a sequence number, a
//! timestamp and a CRC-32, encoded without allocation, and the receiver's link monitor that
//! drops duplicated, reordered and corrupt frames, counts losses and reports a stale link.
//!
//! Frame (all integers and floats big-endian, network order):
//!
//! | bytes | field |
//! |---|---|
//! | 0–1 | magic `b"IC"` |
//! | 2 | version, [`VERSION`] |
//! | 3 | kind ([`Kind`]) |
//! | 4–11 | session, u64: the sender's start time, µs since the Unix epoch (a restart is a larger one) |
//! | 12–15 | sequence number, u32, +1 per frame from each sender (wrapping) |
//! | 16–23 | timestamp, u64 µs on the sender's clock |
//! | 24 | channel count n ≤ [`MAX_CHANNELS`] |
//! | 25 … 25 + 8n − 1 | n × f64 |
//! | last 4 | CRC-32 (IEEE 802.3) of every byte before it |
//!
//! Version 2 added the session: a receiver follows one session, and only a sender with a larger
//! session id can replace it, so no frame of an earlier run, however valid, is ever taken again.
//!
//! Version 3 (feature `auth`) authenticates frames: between the channels and the CRC it carries
//! a 6-byte tag, the first 48 bits of HMAC-SHA256 under a 32-byte pre-shared [`Key`] of every
//! byte before it (truncated as MAVLink 2's message signing truncates its tag). A receiver with a
//! key takes only version 3 frames whose tag verifies; the session, sequence and timestamp it
//! covers make a forged session or a replayed frame as useless as a corrupt one.

/// Protocol version carried in every unauthenticated frame.
pub const VERSION: u8 = 2;
/// Protocol version of an authenticated frame.
pub const VERSION_SIGNED: u8 = 3;
/// Most channels a frame carries.
pub const MAX_CHANNELS: usize = 32;
/// Bytes of a version-2 frame with no channels.
pub const OVERHEAD: usize = HEADER + 4;
/// Bytes of the tag of a version-3 frame.
pub const TAG: usize = 6;
/// Bytes before the channels.
const HEADER: usize = 25;
/// Bytes of the largest frame (a version-3 frame of [`MAX_CHANNELS`] channels).
pub const MAX_FRAME: usize = OVERHEAD + 8 * MAX_CHANNELS + TAG;

/// A pre-shared key of protocol version 3: 32 bytes, the same at both ends of a link.
#[derive(Clone, PartialEq, Eq)]
pub struct Key(pub [u8; 32]);

impl core::fmt::Debug for Key {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Key(…)") // never printed
    }
}

impl Key {
    /// A key written as 64 hexadecimal digits (surrounding whitespace ignored), as in a key
    /// file; `None` for anything else.
    pub fn from_hex(text: &str) -> Option<Key> {
        let t = text.trim().as_bytes();
        if t.len() != 64 {
            return None;
        }
        let digit = |c: u8| match c {
            b'0'..=b'9' => Some(c - b'0'),
            b'a'..=b'f' => Some(c - b'a' + 10),
            b'A'..=b'F' => Some(c - b'A' + 10),
            _ => None,
        };
        let mut key = [0u8; 32];
        for (k, pair) in key.iter_mut().zip(t.chunks_exact(2)) {
            *k = digit(pair[0])? << 4 | digit(pair[1])?;
        }
        Some(Key(key))
    }
}

/// The tag of `bytes` under `key`: the first [`TAG`] bytes of HMAC-SHA256.
#[cfg(feature = "auth")]
pub fn tag(key: &Key, bytes: &[u8]) -> [u8; TAG] {
    use hmac::Mac;
    let mut out = [0u8; TAG];
    if let Ok(mut mac) = hmac::Hmac::<sha2::Sha256>::new_from_slice(&key.0) {
        mac.update(bytes);
        let full = mac.finalize().into_bytes();
        for (o, b) in out.iter_mut().zip(full.iter()) {
            *o = *b;
        }
    }
    out
}

/// Whether `tag` ([`TAG`] bytes) is the tag of `bytes` under `key`, compared in constant time.
#[cfg(feature = "auth")]
fn authentic(key: &Key, bytes: &[u8], tag: &[u8]) -> bool {
    use hmac::Mac;
    if tag.len() != TAG {
        return false;
    }
    match hmac::Hmac::<sha2::Sha256>::new_from_slice(&key.0) {
        Ok(mut mac) => {
            mac.update(bytes);
            mac.verify_truncated_left(tag).is_ok()
        }
        Err(_) => false,
    }
}

/// Without the `auth` feature no tag verifies: a keyed receiver takes nothing.
#[cfg(not(feature = "auth"))]
fn authentic(_: &Key, _: &[u8], _: &[u8]) -> bool {
    false
}

const MAGIC: [u8; 2] = *b"IC";

/// What a frame carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Rig → controller: the measurements y.
    Measurement = 1,
    /// Controller → rig: the command u.
    Command = 2,
    /// Either side, at start: announces the channel count; no values needed.
    Hello = 3,
    /// Either side, at a clean stop.
    Bye = 4,
}

impl Kind {
    fn from_byte(b: u8) -> Option<Kind> {
        match b {
            1 => Some(Kind::Measurement),
            2 => Some(Kind::Command),
            3 => Some(Kind::Hello),
            4 => Some(Kind::Bye),
            _ => None,
        }
    }
}

/// A decoded frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// What it carries.
    pub kind: Kind,
    /// The sender's session (its start time, µs since the Unix epoch).
    pub session: u64,
    /// Sender's sequence number.
    pub seq: u32,
    /// Sender's timestamp, µs.
    pub stamp_us: u64,
    /// Number of valid entries in `values`.
    pub len: usize,
    /// The channels (entries past `len` are zero).
    pub values: [f64; MAX_CHANNELS],
}

impl Frame {
    /// A frame of `values` (at most [`MAX_CHANNELS`]; more is `TooManyChannels`).
    pub fn new(kind: Kind, seq: u32, stamp_us: u64, values: &[f64]) -> Result<Frame, FrameError> {
        if values.len() > MAX_CHANNELS {
            return Err(FrameError::TooManyChannels);
        }
        let mut v = [0.0; MAX_CHANNELS];
        v[..values.len()].copy_from_slice(values);
        Ok(Frame {
            kind,
            session: 0,
            seq,
            stamp_us,
            len: values.len(),
            values: v,
        })
    }

    /// The same frame from session `session`.
    pub fn in_session(mut self, session: u64) -> Frame {
        self.session = session;
        self
    }

    /// The valid channels.
    pub fn channels(&self) -> &[f64] {
        &self.values[..self.len]
    }

    /// Encodes into `out`; returns the number of bytes written (`BufferTooSmall` if it does not
    /// fit).
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, FrameError> {
        let body = self.encode_body(out, VERSION, 0)?;
        Ok(seal(out, body))
    }

    /// Writes everything before the tag and the CRC of a frame of `version`, checking that
    /// `out` has room for `extra` more bytes and the CRC; returns the length written.
    fn encode_body(&self, out: &mut [u8], version: u8, extra: usize) -> Result<usize, FrameError> {
        let n = OVERHEAD + 8 * self.len + extra;
        if self.len > MAX_CHANNELS {
            return Err(FrameError::TooManyChannels);
        }
        if out.len() < n {
            return Err(FrameError::BufferTooSmall);
        }
        out[0..2].copy_from_slice(&MAGIC);
        out[2] = version;
        out[3] = self.kind as u8;
        out[4..12].copy_from_slice(&self.session.to_be_bytes());
        out[12..16].copy_from_slice(&self.seq.to_be_bytes());
        out[16..24].copy_from_slice(&self.stamp_us.to_be_bytes());
        out[24] = self.len as u8;
        for (k, v) in self.channels().iter().enumerate() {
            out[HEADER + 8 * k..HEADER + 8 + 8 * k].copy_from_slice(&v.to_be_bytes());
        }
        Ok(HEADER + 8 * self.len)
    }

    /// Encodes as an authenticated (version 3) frame under `key` into `out`; returns the
    /// number of bytes written.
    #[cfg(feature = "auth")]
    pub fn encode_signed(&self, key: &Key, out: &mut [u8]) -> Result<usize, FrameError> {
        let body = self.encode_body(out, VERSION_SIGNED, TAG)?;
        let t = tag(key, &out[..body]);
        out[body..body + TAG].copy_from_slice(&t);
        Ok(seal(out, body + TAG))
    }

    /// Decodes one unauthenticated (version 2) datagram; every malformed input is an error,
    /// never a panic. A version-3 frame is `Signed`: it needs its key (`Frame::decode_with`, with the `auth` feature).
    pub fn decode(bytes: &[u8]) -> Result<Frame, FrameError> {
        Self::decode_checked(bytes, None)
    }

    /// Decodes one datagram as a receiver holding `key` (or none) does: with a key only an
    /// authenticated frame whose tag verifies is a frame (a version-2 one is `Unsigned`, a
    /// wrong or forged tag `BadTag`); without one, as [`Frame::decode`].
    #[cfg(feature = "auth")]
    pub fn decode_with(bytes: &[u8], key: Option<&Key>) -> Result<Frame, FrameError> {
        Self::decode_checked(bytes, key)
    }

    /// The decoder of both versions, for a receiver with `key` or without one.
    fn decode_checked(bytes: &[u8], key: Option<&Key>) -> Result<Frame, FrameError> {
        if bytes.len() < OVERHEAD {
            return Err(FrameError::TooShort);
        }
        if bytes[0..2] != MAGIC {
            return Err(FrameError::BadMagic);
        }
        let n = bytes[24] as usize;
        if n > MAX_CHANNELS {
            return Err(FrameError::TooManyChannels);
        }
        let tagged = match bytes[2] {
            VERSION => 0,
            VERSION_SIGNED => TAG,
            _ => return Err(FrameError::BadVersion),
        };
        if bytes.len() != OVERHEAD + 8 * n + tagged {
            return Err(FrameError::BadLength);
        }
        let body = bytes.len() - 4;
        let crc = u32::from_be_bytes([
            bytes[body],
            bytes[body + 1],
            bytes[body + 2],
            bytes[body + 3],
        ]);
        if crc != crc32(&bytes[..body]) {
            return Err(FrameError::BadCrc);
        }
        match (tagged, key) {
            (0, Some(_)) => return Err(FrameError::Unsigned),
            (0, None) => {}
            (_, None) => return Err(FrameError::Signed),
            (_, Some(key)) => {
                let start = body - TAG;
                if !authentic(key, &bytes[..start], &bytes[start..body]) {
                    return Err(FrameError::BadTag);
                }
            }
        }
        let kind = Kind::from_byte(bytes[3]).ok_or(FrameError::BadKind)?;
        let mut word = [0u8; 8];
        word.copy_from_slice(&bytes[4..12]);
        let session = u64::from_be_bytes(word);
        word.copy_from_slice(&bytes[16..24]);
        let stamp_us = u64::from_be_bytes(word);
        let seq = u32::from_be_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]);
        let mut values = [0.0; MAX_CHANNELS];
        for (k, v) in values.iter_mut().enumerate().take(n) {
            word.copy_from_slice(&bytes[HEADER + 8 * k..HEADER + 8 + 8 * k]);
            *v = f64::from_be_bytes(word);
        }
        Ok(Frame {
            kind,
            session,
            seq,
            stamp_us,
            len: n,
            values,
        })
    }
}

/// Why a datagram is not a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// Shorter than the smallest frame.
    TooShort,
    /// Not an icc frame.
    BadMagic,
    /// A protocol version this runtime does not speak.
    BadVersion,
    /// An unknown kind byte.
    BadKind,
    /// More than [`MAX_CHANNELS`] channels.
    TooManyChannels,
    /// The length does not match the channel count.
    BadLength,
    /// The checksum does not match: corrupted in transit.
    BadCrc,
    /// An authenticated frame whose tag does not verify under the receiver's key: forged,
    /// altered, or signed with another key.
    BadTag,
    /// An authenticated (version 3) frame at a receiver without a key.
    Signed,
    /// An unauthenticated (version 2) frame at a receiver that requires authentication.
    Unsigned,
    /// The output buffer is too small.
    BufferTooSmall,
}

impl FrameError {
    /// Whether the datagram failed authentication (counted as `unauthenticated`) rather than
    /// its integrity (`corrupt`).
    pub fn is_authentication(self) -> bool {
        matches!(
            self,
            FrameError::BadTag | FrameError::Signed | FrameError::Unsigned
        )
    }
}

const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

/// Appends the CRC of `out[..len]` (its room checked by the caller); returns the frame's length.
fn seal(out: &mut [u8], len: usize) -> usize {
    let crc = crc32(&out[..len]);
    out[len..len + 4].copy_from_slice(&crc.to_be_bytes());
    len + 4
}

/// CRC-32 (IEEE 802.3, reflected, as in zlib and Ethernet).
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c = CRC_TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

/// What the monitor made of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Newer than anything seen: use it.
    Fresh,
    /// A frame already seen (same sequence number): dropped.
    Duplicate,
    /// Older than the newest seen (arrived out of order): dropped.
    Late,
    /// The sender restarted: a frame of a newer session. Accepted as fresh; the sequence count
    /// restarts with it.
    Restarted,
    /// Not data this receiver can use: a frame of an earlier session (a replay), of the wrong
    /// kind or width, or with a non-finite value. Dropped, and it does not keep the link fresh.
    Rejected,
    /// A `Hello`: its session is followed from now on (a newer one counts as a restart); it
    /// carries no data and does not keep the link fresh.
    Hello,
}

/// Counters a link keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames accepted.
    pub fresh: u64,
    /// Frames never seen (gaps in the sequence).
    pub lost: u64,
    /// Duplicates dropped.
    pub duplicated: u64,
    /// Late (reordered) frames dropped.
    pub late: u64,
    /// Datagrams that failed to decode (corrupt, truncated, foreign).
    pub corrupt: u64,
    /// Sender restarts seen.
    pub restarts: u64,
    /// Well-formed frames refused: an earlier session, the wrong kind or width, a non-finite
    /// value (and, on a QUARC server, a second client while one is connected).
    pub rejected: u64,
    /// A second client refused while one was connected (QUARC server), or frames from an
    /// address other than the pinned peer's (UDP).
    pub refused: u64,
    /// Frames that failed authentication (protocol version 3): a tag that does not verify, an
    /// unsigned frame at a keyed receiver or a signed one at a receiver without the key.
    pub unauthenticated: u64,
    /// Sends that failed (other than a full socket buffer).
    pub send_errors: u64,
}

/// The receiving side of a link: which frames to use, and whether the data is stale.
#[derive(Clone, Copy, Debug)]
pub struct LinkMonitor {
    newest: Option<u32>,
    session: Option<u64>,
    last_fresh_us: Option<u64>,
    /// Data older than this (µs on the receiver's clock) is stale: apply the safe output.
    pub watchdog_us: u64,
    /// The counters.
    pub stats: LinkStats,
}

impl LinkMonitor {
    /// A monitor with a watchdog of `watchdog_us` µs.
    pub fn new(watchdog_us: u64) -> LinkMonitor {
        LinkMonitor {
            newest: None,
            session: None,
            last_fresh_us: None,
            watchdog_us,
            stats: LinkStats::default(),
        }
    }

    /// Judges a decoded frame received at `now_us` (receiver's clock), expecting data frames of
    /// `kind` with `width` channels. Only those, all finite, of the current or a newer session,
    /// and newer than anything seen, are fresh and keep the link alive; a `Hello` of a newer
    /// session starts following it (without refreshing the watchdog).
    pub fn judge(&mut self, frame: &Frame, kind: Kind, width: usize, now_us: u64) -> Verdict {
        let data = frame.kind == kind
            && frame.len == width
            && frame.channels().iter().all(|v| v.is_finite());
        let hello = frame.kind == Kind::Hello;
        if !data && !hello {
            self.stats.rejected += 1;
            return Verdict::Rejected;
        }
        let newer_session = match self.session {
            None => true,
            Some(s) if frame.session > s => true,
            Some(s) if frame.session < s => {
                self.stats.rejected += 1;
                return Verdict::Rejected;
            }
            Some(_) => false,
        };
        if newer_session {
            if self.session.is_some() {
                self.stats.restarts += 1;
            }
            self.session = Some(frame.session);
            self.newest = None;
        }
        if hello {
            return Verdict::Hello;
        }
        let verdict = match self.newest {
            None if newer_session && self.stats.restarts > 0 => Verdict::Restarted,
            None => Verdict::Fresh,
            Some(newest) => {
                // Sequence arithmetic modulo 2³²: ahead when the forward distance is below 2³¹.
                let ahead = frame.seq.wrapping_sub(newest);
                if ahead == 0 {
                    self.stats.duplicated += 1;
                    return Verdict::Duplicate;
                } else if ahead < 1 << 31 {
                    self.stats.lost += u64::from(ahead - 1);
                    Verdict::Fresh
                } else {
                    // Behind: reordered in transit, or replayed. Never taken.
                    self.stats.late += 1;
                    return Verdict::Late;
                }
            }
        };
        self.stats.fresh += 1;
        self.newest = Some(frame.seq);
        self.last_fresh_us = Some(now_us);
        verdict
    }

    /// Counts a datagram that did not decode.
    pub fn corrupt(&mut self) {
        self.stats.corrupt += 1;
    }

    /// Whether the newest accepted data is older than the watchdog (or there is none yet).
    pub fn stale(&self, now_us: u64) -> bool {
        self.last_fresh_us
            .is_none_or(|t| now_us.saturating_sub(t) > self.watchdog_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u32) -> Frame {
        Frame::new(
            Kind::Measurement,
            seq,
            1_000 * u64::from(seq),
            &[0.1, -2.5, 3e-9],
        )
        .unwrap()
    }

    #[test]
    fn round_trip_and_the_crc_check_value() {
        // The standard check value of CRC-32/IEEE.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        let f = frame(7);
        let mut buf = [0u8; MAX_FRAME];
        let n = f.encode(&mut buf).unwrap();
        assert_eq!(n, OVERHEAD + 24);
        assert_eq!(Frame::decode(&buf[..n]), Ok(f));
        let big = Frame::new(Kind::Command, u32::MAX, u64::MAX, &[1.0; MAX_CHANNELS]).unwrap();
        let n = big.encode(&mut buf).unwrap();
        // The largest frame is a signed one; an unsigned one is its tag shorter.
        assert_eq!(n, MAX_FRAME - TAG);
        assert_eq!(Frame::decode(&buf[..n]), Ok(big));
        assert_eq!(
            Frame::new(Kind::Command, 0, 0, &[0.0; MAX_CHANNELS + 1]),
            Err(FrameError::TooManyChannels)
        );
        assert_eq!(f.encode(&mut buf[..10]), Err(FrameError::BufferTooSmall));
    }

    #[test]
    fn every_single_bit_flip_and_truncation_is_rejected() {
        let mut buf = [0u8; MAX_FRAME];
        let n = frame(42).encode(&mut buf).unwrap();
        for byte in 0..n {
            for bit in 0..8 {
                let mut bad = buf;
                bad[byte] ^= 1 << bit;
                assert!(
                    Frame::decode(&bad[..n]).is_err(),
                    "flip {byte}:{bit} accepted"
                );
            }
        }
        for len in 0..n {
            assert!(
                Frame::decode(&buf[..len]).is_err(),
                "truncated to {len} accepted"
            );
        }
        assert!(Frame::decode(&[0xFF; MAX_FRAME + 100]).is_err());
    }

    #[test]
    fn the_monitor_drops_duplicates_and_late_frames_and_counts_losses() {
        let mut m = LinkMonitor::new(100_000);
        let judge = |m: &mut LinkMonitor, f: &Frame, t| m.judge(f, Kind::Measurement, 3, t);
        assert!(m.stale(0), "no data yet");
        assert_eq!(judge(&mut m, &frame(1), 1_000), Verdict::Fresh);
        assert_eq!(judge(&mut m, &frame(1), 1_100), Verdict::Duplicate);
        assert_eq!(judge(&mut m, &frame(4), 2_000), Verdict::Fresh); // 2 and 3 lost so far
        assert_eq!(judge(&mut m, &frame(3), 2_100), Verdict::Late); // 3 arrives late: dropped
        assert_eq!(judge(&mut m, &frame(5), 3_000), Verdict::Fresh);
        assert_eq!(
            m.stats,
            LinkStats {
                fresh: 3,
                lost: 2,
                duplicated: 1,
                late: 1,
                ..LinkStats::default()
            }
        );
        assert!(!m.stale(3_000 + 100_000));
        assert!(m.stale(3_000 + 100_001), "a 100 ms watchdog");
        // Wrapping sequence numbers are in order.
        let mut w = LinkMonitor::new(1);
        assert_eq!(
            w.judge(&frame(u32::MAX), Kind::Measurement, 3, 0),
            Verdict::Fresh
        );
        assert_eq!(w.judge(&frame(0), Kind::Measurement, 3, 1), Verdict::Fresh);
        assert_eq!(w.stats.lost, 0);
    }

    /// Only well-formed data of the followed session keeps a link alive; a replay from far back
    /// or from an earlier session is never taken; a restart needs a newer session.
    #[test]
    fn only_fresh_data_of_the_current_session_is_taken() {
        let mut m = LinkMonitor::new(100_000);
        let s1 = |seq| frame(seq).in_session(10);
        let judge = |m: &mut LinkMonitor, f: &Frame, t| m.judge(f, Kind::Measurement, 3, t);
        // A Hello announces the session but is not data.
        let hello = Frame::new(Kind::Hello, 0, 0, &[]).unwrap().in_session(10);
        assert_eq!(judge(&mut m, &hello, 0), Verdict::Hello);
        assert!(m.stale(0), "a Hello does not make the link fresh");
        for seq in 1..=1_000 {
            assert_eq!(judge(&mut m, &s1(seq), u64::from(seq)), Verdict::Fresh);
        }
        // Wrong kind, wrong width, non-finite values: rejected, and the watchdog runs on.
        let command = Frame::new(Kind::Command, 1_001, 0, &[0.1, 0.2, 0.3])
            .unwrap()
            .in_session(10);
        let narrow = Frame::new(Kind::Measurement, 1_002, 0, &[0.1])
            .unwrap()
            .in_session(10);
        let inf = Frame::new(Kind::Measurement, 1_003, 0, &[f64::INFINITY, 0.0, 0.0]).unwrap();
        let nan = Frame::new(Kind::Measurement, 1_004, 0, &[f64::NAN, 0.0, 0.0]).unwrap();
        for bad in [command, narrow, inf.in_session(10), nan.in_session(10)] {
            assert_eq!(judge(&mut m, &bad, 200_000), Verdict::Rejected, "{bad:?}");
        }
        assert!(m.stale(200_000), "bad frames never keep the link alive");
        // A frame replayed from 900 frames ago is late, not a restart.
        assert_eq!(judge(&mut m, &s1(100), 200_001), Verdict::Late);
        assert_eq!(m.stats.restarts, 0);
        assert_eq!(m.stats.lost, 0, "no jump in the loss count");
        // An earlier session is rejected; a newer one is a restart and its count starts over.
        assert_eq!(
            judge(&mut m, &frame(5_000).in_session(9), 200_002),
            Verdict::Rejected
        );
        assert_eq!(
            judge(&mut m, &frame(0).in_session(11), 200_003),
            Verdict::Restarted
        );
        assert_eq!(
            judge(&mut m, &frame(1).in_session(11), 200_004),
            Verdict::Fresh
        );
        assert_eq!(
            judge(&mut m, &s1(1_001), 200_005),
            Verdict::Rejected,
            "the old session is over"
        );
        assert_eq!((m.stats.restarts, m.stats.rejected), (1, 6));
    }

    #[test]
    fn random_datagrams_never_panic_and_rarely_pass() {
        let mut seed = 0x1234_5678_9ABC_DEF0u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        let mut passed = 0;
        for _ in 0..100_000 {
            let len = (next() as usize) % (MAX_FRAME + 8);
            let mut buf = [0u8; MAX_FRAME + 8];
            for b in buf.iter_mut().take(len) {
                *b = next() as u8;
            }
            // Half the time, a valid header so that the CRC is what has to catch it.
            if len >= OVERHEAD && next() % 2 == 0 {
                buf[0..2].copy_from_slice(&MAGIC);
                buf[2] = VERSION;
                buf[3] = 1;
                buf[16] = ((len - OVERHEAD) / 8) as u8;
            }
            if Frame::decode(&buf[..len]).is_ok() {
                passed += 1;
            }
        }
        assert_eq!(passed, 0, "random bytes decoded as frames");
    }

    /// Protocol version 3 (#40): the tag is the first 48 bits of HMAC-SHA256 of every byte
    /// before it, checked against Python's `hmac` (hashlib) on the same frame; the CRC covers the
    /// tag; a keyed receiver takes only frames that verify under its key.
    #[cfg(feature = "auth")]
    #[test]
    fn authenticated_frames() {
        let key = Key(core::array::from_fn(|i| i as u8));
        let frame = Frame::new(Kind::Command, 7, 123_456, &[0.5, -2.0])
            .unwrap()
            .in_session(1_700_000_000_000_000);
        let mut buf = [0u8; MAX_FRAME];
        let n = frame.encode_signed(&key, &mut buf).unwrap();
        assert_eq!(n, OVERHEAD + 16 + TAG);
        // python3: hmac.new(bytes(range(32)), frame_bytes, hashlib.sha256).digest()[:6]
        assert_eq!(buf[n - 10..n - 4], [0x8a, 0xb1, 0xab, 0x17, 0xc1, 0x90]);
        assert_eq!(buf[n - 4..n], 0x9df7_2be1u32.to_be_bytes());
        let bytes = &buf[..n];
        assert_eq!(Frame::decode_with(bytes, Some(&key)), Ok(frame));
        // Without the key, with another key, or a version-2 frame at a keyed receiver: refused.
        assert_eq!(Frame::decode(bytes), Err(FrameError::Signed));
        let other = Key([7; 32]);
        assert_eq!(
            Frame::decode_with(bytes, Some(&other)),
            Err(FrameError::BadTag)
        );
        let mut plain = [0u8; MAX_FRAME];
        let m = frame.encode(&mut plain).unwrap();
        assert_eq!(
            Frame::decode_with(&plain[..m], Some(&key)),
            Err(FrameError::Unsigned)
        );
        assert_eq!(Frame::decode_with(&plain[..m], None), Ok(frame));
        // A forger who fixes the CRC after changing a value, the session or the sequence still
        // fails the tag; every single bit flip fails the CRC or the tag.
        for (at, what) in [
            (HEADER, "a value"),
            (4, "the session"),
            (15, "the sequence"),
        ] {
            let mut forged = buf;
            forged[at] ^= 0x40;
            let crc = crc32(&forged[..n - 4]);
            forged[n - 4..n].copy_from_slice(&crc.to_be_bytes());
            assert_eq!(
                Frame::decode_with(&forged[..n], Some(&key)),
                Err(FrameError::BadTag),
                "{what}"
            );
        }
        for bit in 0..n * 8 {
            let mut flipped = buf;
            flipped[bit / 8] ^= 1 << (bit % 8);
            assert!(
                Frame::decode_with(&flipped[..n], Some(&key)).is_err(),
                "bit {bit}"
            );
        }
        assert!(Key::from_hex(&"0f".repeat(32)).is_some_and(|k| k.0 == [0x0f; 32]));
        for bad in ["", "0f", &"zz".repeat(32), &"0f".repeat(33)] {
            assert!(Key::from_hex(bad).is_none(), "{bad}");
        }
    }
}
