//! The firmware's authenticated link against the host's endpoint (protocol version 3): the
//! host takes the rig's signed measurements, the rig takes the host's signed commands, and the
//! rig refuses a command signed with another key or not signed at all.

use firmware_example::link::RigLink;
use ic_runtime::protocol::{Frame, Key, Kind, MAX_FRAME};

#[test]
fn signed_frames_cross_and_forgeries_do_not() {
    let key = Key([0x42; 32]);
    let mut rig = RigLink::new(key.clone(), 7, 20_000);
    let mut buf = [0u8; MAX_FRAME];
    let n = rig.measurement(&[0.1, -0.2], 1_000, &mut buf);
    let host_view = Frame::decode_with(&buf[..n], Some(&key)).expect("the host takes it");
    assert_eq!(host_view.channels(), [0.1, -0.2]);
    assert_eq!(host_view.session, 7);
    let command = |key: Option<&Key>, seq: u32, v: f64| {
        let f = Frame::new(Kind::Command, seq, 0, &[v])
            .unwrap()
            .in_session(9);
        let mut out = [0u8; MAX_FRAME];
        let n = match key {
            Some(k) => f.encode_signed(k, &mut out).unwrap(),
            None => f.encode(&mut out).unwrap(),
        };
        out[..n].to_vec()
    };
    let mut u = [0.0];
    assert!(rig.command(&command(Some(&key), 1, 2.5), 1, 10, &mut u));
    assert_eq!(u, [2.5]);
    assert!(!rig.command(&command(Some(&Key([1; 32])), 2, 9.0), 1, 20, &mut u));
    assert!(!rig.command(&command(None, 3, 9.0), 1, 30, &mut u));
    assert_eq!(u, [2.5]);
    assert_eq!(rig.monitor.stats.unauthenticated, 2);
    // A replay of the authentic frame is a duplicate, not a new command.
    assert!(!rig.command(&command(Some(&key), 1, 2.5), 1, 40, &mut u));
}
