//! Fuzz the UDP frame decoder and the link monitor: any datagrams, in any order, decode or are
//! refused, and the monitor's verdicts never panic; an accepted frame re-encodes to its bytes.
#![no_main]

use ic_runtime::protocol::{Frame, Kind, LinkMonitor, MAX_FRAME};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut monitor = LinkMonitor::new(1_000);
    let mut now = 0u64;
    // Datagrams, each after a two-byte big-endian length.
    let mut rest = data;
    while let [hi, lo, tail @ ..] = rest {
        let len = (usize::from(*hi) << 8 | usize::from(*lo)).min(tail.len());
        let (datagram, next) = tail.split_at(len);
        rest = next;
        now += 137;
        match Frame::decode(datagram) {
            Ok(frame) => {
                let mut buf = [0u8; MAX_FRAME];
                let n = frame.encode(&mut buf).expect("a decoded frame encodes");
                assert_eq!(&buf[..n], datagram);
                let width = datagram.len() % 4;
                let _ = monitor.judge(&frame, Kind::Command, width, now);
            }
            Err(_) => monitor.corrupt(),
        }
        let _ = monitor.stale(now);
    }
});
