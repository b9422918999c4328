//! Tests of the QUARC stream client, server and layouts.

use super::*;

#[test]
fn layouts_parse_and_reject_what_does_not_fit() {
    let l = Layout::parse("recv=3&send=2&y=0*0.5,2*2+1&u=1*10", 2, 1).expect("parses");
    assert_eq!((l.receive, l.send), (3, 2));
    assert_eq!(
        l.outputs[1],
        Channel {
            index: 2,
            scale: 2.0,
            offset: 1.0
        }
    );
    assert_eq!(l.inputs[0].index, 1);
    assert_eq!(
        Layout::parse("", 2, 1).expect("identity"),
        Layout::identity(2, 1)
    );
    for bad in [
        "y=0",
        "y=0,5&recv=3",
        "u=x",
        "recv=two",
        "colour=red",
        "order=middle",
        "y=0*nan,1",
    ] {
        assert!(Layout::parse(bad, 2, 1).is_err(), "{bad}");
    }
}

#[test]
fn samples_cross_in_both_byte_orders_with_the_layout_applied() {
    for order in ["be", "le"] {
        let mut server = QuarcServer::bind("127.0.0.1:0", Duration::from_millis(50)).expect("bind");
        server.end.layout.big_endian = order == "be";
        let addr = server.local_addr().expect("addr").to_string();
        let layout = Layout::parse(
            &format!("recv=3&send=2&y=2*0.5,0+1&u=1*2&order={order}"),
            2,
            1,
        )
        .expect("layout");
        let mut client =
            QuarcClient::new(&addr, layout, Duration::from_millis(50)).expect("client");
        client.open();
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut y = [0.0; 2];
        let mut u = [0.0; 2];
        let (mut got_y, mut got_u) = (false, false);
        while Instant::now() < deadline && !(got_y && got_u) {
            server.send(&[4.0, 5.0, 6.0]);
            client.send(&[3.0]);
            std::thread::sleep(Duration::from_millis(1));
            got_y |= client.receive(&mut y);
            got_u |= server.receive(&mut u);
        }
        assert!(got_y && got_u, "{order}: nothing crossed");
        assert_eq!(y, [3.0, 5.0], "{order}");
        assert_eq!(u, [0.0, 6.0], "{order}");
        assert!(!client.stale());
    }
}

#[test]
fn split_writes_are_reassembled_and_non_finite_samples_rejected() {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr").to_string();
    let mut client =
        QuarcClient::new(&addr, Layout::identity(2, 1), Duration::from_secs(1)).expect("client");
    client.open();
    let (mut raw, _) = listener.accept().expect("accept");
    let mut bytes: Vec<u8> = [1.5f64, -2.0]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    bytes.extend([f64::NAN, 1.0].iter().flat_map(|v| v.to_be_bytes()));
    // The first sample in two pieces, then a NaN sample.
    raw.write_all(&bytes[..5]).expect("write");
    raw.flush().expect("flush");
    std::thread::sleep(Duration::from_millis(20));
    let mut y = [0.0; 2];
    assert!(!client.receive(&mut y), "half a sample is not a sample");
    raw.write_all(&bytes[5..16]).expect("write");
    std::thread::sleep(Duration::from_millis(20));
    assert!(client.receive(&mut y));
    assert_eq!(y, [1.5, -2.0]);
    raw.write_all(&bytes[16..]).expect("write");
    std::thread::sleep(Duration::from_millis(20));
    assert!(!client.receive(&mut y), "a NaN sample is rejected");
    assert_eq!(client.stats().corrupt, 1);
}

#[test]
fn a_client_before_its_server_and_across_a_restart_reconnects() {
    // Reserve a port, then free it: nobody listens there yet.
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("port")
        .port();
    let addr = format!("127.0.0.1:{port}");
    let mut client =
        QuarcClient::new(&addr, Layout::identity(1, 1), Duration::from_millis(20)).expect("client");
    let mut y = [0.0];
    client.open();
    client.send(&[0.0]);
    assert!(!client.receive(&mut y) && client.stale(), "no server yet");
    for round in 0..2 {
        let mut server = QuarcServer::bind(&addr, Duration::from_millis(20)).expect("bind");
        let deadline = Instant::now() + Duration::from_secs(2);
        let mut got = false;
        while Instant::now() < deadline && !got {
            server.send(&[round as f64 + 1.0]);
            client.send(&[0.0]);
            std::thread::sleep(Duration::from_millis(5));
            got = client.receive(&mut y);
        }
        assert!(got, "round {round}: no data after (re)connecting");
        assert_eq!(y, [round as f64 + 1.0]);
        drop(server);
        std::thread::sleep(Duration::from_millis(30));
        client.receive(&mut y);
        assert!(client.stale(), "round {round}: the server is gone");
    }
    assert_eq!(client.stats().restarts, 1);
}

#[test]
fn corruption_is_refused_on_a_tcp_stream() {
    let mut server = QuarcServer::bind("127.0.0.1:0", Duration::from_millis(20)).expect("bind");
    assert!(server
        .set_faults(Faults {
            corrupt: 0.01,
            ..Faults::default()
        })
        .is_err());
    assert!(server
        .set_faults(Faults {
            loss: 0.05,
            ..Faults::default()
        })
        .is_ok());
}

/// Like the Stream Server block, the server keeps its client: a second connection is closed
/// at once and counted, and the first is still served; once the first goes, the next is
/// taken.
#[test]
fn a_second_client_cannot_evict_the_first() {
    let mut server = QuarcServer::bind("127.0.0.1:0", Duration::from_secs(1)).expect("bind");
    let addr = server.local_addr().expect("addr");
    let mut first = TcpStream::connect(addr).expect("first");
    let mut u = [0.0];
    let send = |s: &mut TcpStream, v: f64| s.write_all(&v.to_be_bytes()).expect("write");
    send(&mut first, 1.0);
    std::thread::sleep(Duration::from_millis(20));
    assert!(server.receive(&mut u) && u == [1.0]);
    let mut second = TcpStream::connect(addr).expect("second");
    std::thread::sleep(Duration::from_millis(20));
    let _ = server.receive(&mut u);
    second
        .set_read_timeout(Some(Duration::from_secs(1)))
        .expect("timeout");
    let mut byte = [0u8; 1];
    assert!(
        matches!(second.read(&mut byte), Ok(0) | Err(_)),
        "the newcomer is closed"
    );
    assert_eq!(server.stats().refused, 1);
    send(&mut first, 2.0);
    std::thread::sleep(Duration::from_millis(20));
    assert!(
        server.receive(&mut u) && u == [2.0],
        "the first client is still served"
    );
    drop(first);
    std::thread::sleep(Duration::from_millis(20));
    let _ = server.receive(&mut u);
    let mut third = TcpStream::connect(addr).expect("third");
    send(&mut third, 3.0);
    std::thread::sleep(Duration::from_millis(20));
    assert!(
        server.receive(&mut u) && u == [3.0],
        "a new client once the first has gone"
    );
    assert_eq!(server.stats().restarts, 1);
}

/// A flood is read in bounded pieces and parsed in one linear pass per sample: memory stays
/// bounded and every vector is counted exactly once.
#[test]
fn a_flood_is_bounded_and_fully_counted() {
    let mut server = QuarcServer::bind("127.0.0.1:0", Duration::from_secs(1)).expect("bind");
    let addr = server.local_addr().expect("addr");
    let mut flood = TcpStream::connect(addr).expect("connect");
    let vectors = 256 << 10; // 2 MiB of one-value commands
    let bytes: Vec<u8> = (0..vectors)
        .flat_map(|k| f64::from(k).to_be_bytes())
        .collect();
    let writer = std::thread::spawn(move || {
        flood.write_all(&bytes).expect("flood");
        flood
    });
    let mut u = [0.0];
    let mut last = -1.0;
    let deadline = Instant::now() + Duration::from_secs(20);
    while server.stats().fresh < vectors as u64 && Instant::now() < deadline {
        if server.receive(&mut u) {
            assert!(u[0] > last, "vectors arrive in order");
            last = u[0];
        }
        assert!(server.end.stream.inbox.len() < MAX_READ_PER_CALL + 8);
    }
    let _flood = writer.join().expect("writer");
    assert_eq!(server.stats().fresh, vectors as u64);
    assert_eq!(last, f64::from(vectors - 1));
}

/// A first connection that sends three bytes and idles does not hold the server's only slot
/// (#40): once it has sent no complete command for the idle limit, the real controller is taken
/// and served; while a controller sends, a newcomer is still refused.
#[test]
fn an_idle_first_connection_gives_up_the_slot() {
    let mut server = QuarcServer::bind("127.0.0.1:0", Duration::from_millis(20)).expect("bind");
    let addr = server.local_addr().expect("addr").to_string();
    let mut squatter = TcpStream::connect(&addr).expect("connect");
    squatter.write_all(&[1, 2, 3]).expect("three bytes");
    let mut u = [0.0];
    for _ in 0..5 {
        server.send(&[0.5]);
        server.receive(&mut u);
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut client =
        QuarcClient::new(&addr, Layout::identity(1, 1), Duration::from_millis(20)).expect("client");
    client.open();
    let deadline = Instant::now() + IDLE_CLIENT * 4;
    let mut served = 0;
    while Instant::now() < deadline && served < 20 {
        client.send(&[7.0]);
        server.send(&[0.5]);
        if server.receive(&mut u) {
            assert_eq!(u, [7.0]);
            served += 1;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        served >= 20,
        "the real controller was not served ({served} commands)"
    );
    // Now a sending controller holds the slot: a newcomer is refused.
    let refused = server.stats().refused;
    let _late = TcpStream::connect(&addr).expect("connect");
    for _ in 0..10 {
        client.send(&[7.0]);
        server.send(&[0.5]);
        server.receive(&mut u);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(server.stats().refused > refused);
    assert!(!server.stale());
}
