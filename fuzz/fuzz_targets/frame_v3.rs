//! Fuzz protocol version 3: any datagram at a keyed receiver is an authentic frame or refused,
//! never a panic; an authentic one re-encodes to its bytes under the key, and nothing but a
//! frame signed with that key is ever taken (a signed frame of another key, an unsigned one).
#![no_main]

use ic_runtime::protocol::{Frame, FrameError, Key, MAX_FRAME};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let key = Key([0x3c; 32]);
    let other = Key([0xc3; 32]);
    match Frame::decode_with(data, Some(&key)) {
        Ok(frame) => {
            let mut buf = [0u8; MAX_FRAME];
            let n = frame.encode_signed(&key, &mut buf).expect("a decoded frame encodes");
            assert_eq!(&buf[..n], data);
            assert_eq!(Frame::decode_with(data, Some(&other)), Err(FrameError::BadTag));
        }
        Err(_) => {}
    }
    // A frame built from the input's bytes, signed with the other key, is refused under ours.
    if let Ok(frame) = Frame::decode(data) {
        let mut buf = [0u8; MAX_FRAME];
        if let Ok(n) = frame.encode_signed(&other, &mut buf) {
            assert_eq!(Frame::decode_with(&buf[..n], Some(&key)), Err(FrameError::BadTag));
        }
    }
});
