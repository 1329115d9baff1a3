//! The SocketCAN bridge on a real `vcan0` (feature `socketcan`). Ignored by default: it
//! needs a kernel with vcan and the interface up, which `tests/run-all.sh` sets up where it
//! can (and otherwise says that it did not run this test, instead of counting it as a pass).
//! Run by hand where `vcan0` exists:
//! `cargo test -p biped-tests --features socketcan --test host_sim_socketcan -- --ignored`.
//! Run without `vcan0`, it fails, saying so: a test that cannot run never passes.

#[cfg(feature = "socketcan")]
#[test]
#[ignore = "needs a vcan0 interface (tests/run-all.sh runs it where one exists)"]
fn socketcan_bridge_on_vcan0() {
    imp::run();
}

#[cfg(feature = "socketcan")]
mod imp {
    use std::path::Path;
    use std::time::{Duration, Instant};

    use biped_firmware::protocol::{Message, TorqueCommand};
    use biped_host_sim::bus::Port;
    use biped_host_sim::socketcan_bridge::{from_socketcan, to_socketcan, Bridge};
    use biped_host_sim::world::{World, WorldConfig};
    use socketcan::{CanSocket, Socket};

    const IFACE: &str = "vcan0";

    pub fn run() {
        assert!(
            Path::new("/sys/class/net").join(IFACE).exists(),
            "no {IFACE} here: create it first (modprobe vcan; ip link add dev {IFACE} type vcan; \
             ip link set up {IFACE})"
        );
        let mut bridge = Bridge::open(IFACE).expect("open the bridge's socket");
        let peer = CanSocket::open(IFACE).expect("open the peer's socket");
        peer.set_nonblocking(true).expect("nonblocking");
        let mut world = World::new(WorldConfig::default()).expect("world");
        let mut seen_imu = 0;
        let mut seen_feedback = 0;
        let mut inbound = Vec::new();
        for k in 0..200u32 {
            world.begin_period().expect("plant");
            // The peer is the controller: one enabled zero-torque command per period.
            let cmd = TorqueCommand::new([0.0; 4], k as u8, true).expect("finite");
            let frame = to_socketcan(&Message::TorqueCommand(cmd).to_frame()).expect("frame");
            peer.write_frame(&frame).expect("peer write");
            std::thread::sleep(Duration::from_millis(1));
            inbound.clear();
            bridge.recv_all(&mut inbound);
            for f in &inbound {
                world.submit(*f, Port::Bridge);
            }
            world.end_period().expect("plant");
            let out: Vec<_> = world.drain_outbox().collect();
            for d in out {
                if d.origin != Port::Bridge && !d.lost {
                    bridge.send(&d.frame);
                }
            }
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_millis(5) {
                match peer.read_frame() {
                    Ok(f) => match from_socketcan(&f).and_then(|f| Message::parse(&f).ok()) {
                        Some(Message::ImuSample(_)) => seen_imu += 1,
                        Some(Message::JointFeedback { .. }) => seen_feedback += 1,
                        _ => {}
                    },
                    Err(_) => break,
                }
            }
        }
        let s = world.stats();
        println!(
            "SocketCAN bridge on {IFACE}: {} frames out, {} in; peer saw {seen_imu} IMU and \
             {seen_feedback} feedback frames; servos took {} commands",
            bridge.sent, bridge.received, s.servos[0].commands
        );
        assert!(
            seen_imu > 150 && seen_feedback > 600,
            "{seen_imu} {seen_feedback}"
        );
        assert!(s.servos[0].commands > 150, "{:?}", s.servos[0]);
    }
}
