//! Fuzz the QUARC stream reader: a channel layout from the first line, then received bytes
//! scanned into vectors; nothing panics, and every complete vector is counted once.
#![no_main]

use ic_host::quarc::{scan, Layout};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let (query, bytes) = match data.iter().position(|&b| b == b'\n') {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let query = String::from_utf8_lossy(query);
    let outputs = bytes.first().map_or(2, |&b| usize::from(b % 5));
    if let Ok(layout) = Layout::parse(&query, outputs, 1) {
        let width = layout.receive.max(outputs);
        let s = scan(&layout, bytes, width);
        if width > 0 {
            assert_eq!(s.finite + s.non_finite, (bytes.len() / (8 * width)) as u64);
            assert_eq!(s.consumed % (8 * width), 0);
        }
    }
});
