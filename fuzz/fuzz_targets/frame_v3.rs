//! Fuzz protocol version 3: any datagram at a keyed receiver is an authentic frame or refused,
//! never a panic; an authentic one re-encodes to its bytes under the key, and nothing but a
//! frame signed with that key is ever taken (a signed frame of another key, an unsigned one,
//! a signed one with any bit changed).
#![no_main]

use ic_runtime::protocol::{Frame, FrameError, Key, MAX_FRAME};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let key = Key([0x3c; 32]);
    let other = Key([0xc3; 32]);
    if let Ok(frame) = Frame::decode_with(data, Some(&key)) {
        let mut buf = [0u8; MAX_FRAME];
        let n = frame
            .encode_signed(&key, &mut buf)
            .expect("a decoded frame encodes");
        assert_eq!(&buf[..n], data);
        assert_eq!(
            Frame::decode_with(data, Some(&other)),
            Err(FrameError::BadTag)
        );
    }
    // The rest of the input as an unsigned frame, signed here (random bytes are almost never
    // an authentic frame, so this is what reaches the signed decoder's paths): taken under the
    // key, as the same frame; refused under the other key; refused with the bit the first
    // byte picks flipped.
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    if let Ok(frame) = Frame::decode(rest) {
        let mut buf = [0u8; MAX_FRAME];
        if let Ok(n) = frame.encode_signed(&key, &mut buf) {
            let signed = &buf[..n];
            let taken = Frame::decode_with(signed, Some(&key)).expect("a signed frame is taken");
            let mut again = [0u8; MAX_FRAME];
            let m = taken
                .encode_signed(&key, &mut again)
                .expect("a taken frame encodes");
            assert_eq!(&again[..m], signed);
            assert_eq!(
                Frame::decode_with(signed, Some(&other)),
                Err(FrameError::BadTag)
            );
            let mut tampered = buf;
            tampered[pick as usize % n] ^= 1 << (pick % 8);
            assert!(
                Frame::decode_with(&tampered[..n], Some(&key)).is_err(),
                "a frame with a bit flipped is taken"
            );
        }
    }
});
