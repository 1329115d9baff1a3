//! The socketcand server byte for byte: the handshake as python-can reads it (each reply
//! alone in its own TCP segment), frame rendering, the hub between clients, malformed
//! input, disconnects.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpStream};
use std::time::{Duration, Instant};

use biped_firmware::protocol::CanFrame;
use biped_host_sim::socketcand::{Server, ServerConfig};

struct Client {
    s: TcpStream,
    buf: Vec<u8>,
}

impl Client {
    fn connect(server: &Server) -> Client {
        let s = TcpStream::connect(server.local_addr()).expect("connect");
        s.set_read_timeout(Some(Duration::from_secs(5)))
            .expect("timeout");
        Client { s, buf: Vec::new() }
    }

    /// One `recv`, as python-can's `_expect_msg` does it (`recv(256)`).
    fn recv_once(&mut self) -> String {
        let mut b = [0u8; 256];
        let n = self.s.read(&mut b).expect("read");
        String::from_utf8_lossy(&b[..n]).into_owned()
    }

    fn send(&mut self, text: &str) {
        self.s.write_all(text.as_bytes()).expect("write");
    }

    fn element(&mut self) -> String {
        loop {
            if let Some(start) = self.buf.iter().position(|&b| b == b'<') {
                if let Some(end) = self.buf[start..].iter().position(|&b| b == b'>') {
                    let el =
                        String::from_utf8_lossy(&self.buf[start..start + end + 1]).into_owned();
                    self.buf.drain(..start + end + 1);
                    return el;
                }
            }
            let mut b = [0u8; 4096];
            let n = self.s.read(&mut b).expect("read");
            assert!(n > 0, "closed");
            self.buf.extend_from_slice(&b[..n]);
        }
    }

    fn handshake(&mut self) {
        assert_eq!(self.recv_once(), "< hi >");
        self.send("< open can0 >");
        assert_eq!(self.recv_once(), "< ok >");
        self.send("< rawmode >");
        assert_eq!(self.recv_once(), "< ok >");
    }
}

fn server() -> Server {
    Server::start(ServerConfig::default()).expect("bind")
}

#[test]
fn handshake_replies_arrive_alone_even_with_traffic() {
    let srv = server();
    let mut c = Client::connect(&srv);
    assert_eq!(c.recv_once(), "< hi >");
    c.send("< open can0 >");
    assert_eq!(c.recv_once(), "< ok >");
    c.send("< rawmode >");
    // Traffic starts right away; the `< ok >` must still come alone.
    let f = CanFrame::standard(0x110, &[1, 2, 3]).unwrap();
    let t0 = Instant::now();
    while srv.ready_clients() == 0 {
        assert!(t0.elapsed() < Duration::from_secs(5));
        std::thread::sleep(Duration::from_millis(1));
    }
    for _ in 0..100 {
        srv.broadcast(&f, 1.5, None);
    }
    assert_eq!(c.recv_once(), "< ok >");
    assert_eq!(c.element(), "< frame 110 1.500000 010203 >");
}

#[test]
fn frames_render_and_hub_relays_between_clients() {
    let srv = server();
    let mut a = Client::connect(&srv);
    let mut b = Client::connect(&srv);
    a.handshake();
    b.handshake();
    srv.set_time(2.0);
    std::thread::sleep(Duration::from_millis(50));
    a.send("< send 123 3 de ad 1 >< send 0000ABCD 0 >");
    assert_eq!(b.element(), "< frame 123 2.000000 DEAD01 >");
    assert_eq!(b.element(), "< frame 0000ABCD 2.000000  >");
    // The sender does not get its own frames back; the simulation does.
    let m = srv.recv_timeout(Duration::from_secs(2)).expect("inbound");
    assert_eq!(
        m.frame,
        CanFrame::standard(0x123, &[0xDE, 0xAD, 1]).unwrap()
    );
    srv.broadcast(&CanFrame::error_frame(0x8, [0; 8]).unwrap(), 3.0, None);
    assert_eq!(a.element(), "< error 008 3.000000 >");
    a.send("< echo >");
    assert_eq!(a.element(), "< echo >");
}

#[test]
fn malformed_input_and_disconnects_leave_the_server_working() {
    let srv = server();
    {
        let mut c = Client::connect(&srv);
        c.handshake();
        c.send("garbage< bogus >< send 123 9 >< send zz 1 1 >");
        assert_eq!(c.element(), "< error unknown command >");
        c.s.write_all(&[b'<'; 1]).unwrap();
        c.s.write_all(&[0xFF; 1000]).unwrap();
        c.send(">< echo >");
        assert_eq!(c.element(), "< echo >");
    }
    for i in 0..30 {
        let mut s = TcpStream::connect(srv.local_addr()).expect("connect");
        if i % 2 == 0 {
            let _ = s.write_all(b"< open can0 >< rawmode >< send 1");
        }
        let _ = s.shutdown(Shutdown::Both);
    }
    let st = srv.stats();
    // "garbage" (7 stray bytes), bogus, two bad sends, the non-ASCII element.
    assert!(st.malformed >= 5, "{st:?}");
    let mut c = Client::connect(&srv);
    c.handshake();
    srv.broadcast(&CanFrame::standard(0x121, &[0; 5]).unwrap(), 0.25, None);
    assert_eq!(c.element(), "< frame 121 0.250000 0000000000 >");
    let t0 = Instant::now();
    while srv.stats().clients > 1 {
        assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", srv.stats());
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_slow_client_drops_frames_without_blocking() {
    let srv = Server::start(ServerConfig {
        queue_capacity: 64,
        ..ServerConfig::default()
    })
    .expect("bind");
    let mut c = Client::connect(&srv);
    c.handshake();
    let f = CanFrame::standard(0x110, &[0; 7]).unwrap();
    let t0 = Instant::now();
    for _ in 0..200_000 {
        srv.broadcast(&f, 0.0, None);
    }
    // 200k broadcasts to a client that reads nothing: bounded time, frames dropped.
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    assert!(srv.stats().frames_dropped > 100_000, "{:?}", srv.stats());
}

#[test]
fn reset_is_acknowledged_and_handed_to_the_simulation() {
    let server = Server::start(ServerConfig::default()).expect("server");
    let mut c = Client::connect(&server);
    assert_eq!(c.recv_once(), "< hi >");
    // Before a bus is open too: it is a command to the simulator, not to the bus.
    c.send("< reset >");
    assert_eq!(c.element(), "< ok >");
    c.send("< reset >< reset >");
    assert_eq!(c.element(), "< ok >");
    assert_eq!(c.element(), "< ok >");
    assert_eq!(server.take_reset_requests(), 3);
    assert_eq!(server.take_reset_requests(), 0);
    c.send("< reset now >");
    assert_eq!(c.element(), "< error unknown command >");
    assert_eq!(server.take_reset_requests(), 0);
}
