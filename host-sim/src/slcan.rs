//! An SLCAN endpoint on the simulated bus: a TCP port that speaks the Lawicel serial-CAN
//! dialect of a USB-CAN adapter, for the emulated MCU (QEMU's `-serial
//! tcp:127.0.0.1:PORT`, processor-in-the-loop) or any SLCAN client (python-can's `slcan`
//! interface with `socket://127.0.0.1:PORT`).
//!
//! [`SlcanEndpoint`] is the adapter side: it answers `O`, `C`, `Sn` with `\r`, `F` with
//! `F00\r`, `V`/`N` with a version, a frame while the channel is closed with BEL, and
//! once open it sends the bus's frames as `t`/`T` lines. With `garbage` > 0 it garbles
//! that share of the bus-frame lines it sends (a corrupted digit, which loses the frame,
//! or a line of junk before it), seeded.
//!
//! [`SlcanController`] puts the endpoint's peer on the bus as the robot's controller, in
//! lockstep: each period it sends the frames the firmware's port received, then
//! [`pil::PERIOD_MARK`]; it waits for the peer's [`pil::TICK_MARK`] (an MCU running
//! `firmware_pil`) or, from a peer that never sent one, a `TorqueCommand`, and puts the
//! peer's frames on the bus; the plant then advances one period. No reply within
//! `reply_timeout` (wall time) and the period goes on without one (counted).

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use biped_firmware::protocol::{CanFrame, Message, Node, NodeState};
use biped_firmware::slcan::{encode_frame, pil, Decoder, Line, SlcanError};
use biped_firmware::Mode;
use biped_model::State;
use embedded_can::nb::Can;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::bus::SimCan;
use crate::controller::{Controller, ControllerStatus};
use crate::world::World;

/// The least time the first period waits for the peer's answer (wall time).
const FIRST_REPLY_TIMEOUT: Duration = Duration::from_secs(30);

/// Where and how the endpoint listens.
#[derive(Debug, Clone)]
pub struct SlcanConfig {
    /// Address to listen on (port 0 picks a free one).
    pub bind: SocketAddr,
    /// Share of the bus-frame lines sent to the peer that are garbled, 0..=1.
    pub garbage: f64,
    /// Seed of the garbling.
    pub seed: u64,
    /// How long to wait (wall time) for the peer's end of a period.
    pub reply_timeout: Duration,
}

/// `tcp:PORT` or `tcp:HOST:PORT` (host 127.0.0.1 if omitted), as `--slcan` takes it.
pub fn parse_address(s: &str) -> Result<SocketAddr, String> {
    let rest = s
        .strip_prefix("tcp:")
        .ok_or_else(|| format!("'{s}': expected tcp:PORT or tcp:HOST:PORT"))?;
    let with_host = if rest.contains(':') {
        rest.to_string()
    } else {
        format!("127.0.0.1:{rest}")
    };
    with_host
        .parse()
        .map_err(|_| format!("'{s}': expected tcp:PORT or tcp:HOST:PORT"))
}

/// The endpoint's counters.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SlcanStats {
    /// Peers that connected.
    pub connections: u64,
    /// Frames received from the peer.
    pub rx_frames: u64,
    /// Frame lines sent to the peer.
    pub tx_frames: u64,
    /// Lines from the peer with a framing error.
    pub rx_framing_errors: u64,
    /// Lines from the peer too long.
    pub rx_overruns: u64,
    /// Lines of garbage from the peer.
    pub rx_garbage: u64,
    /// BELs sent (a frame while closed, a bad command).
    pub bells_sent: u64,
    /// Lines garbled on purpose (`garbage`).
    pub garbled_lines: u64,
    /// Periods that ended without the peer's reply (timeout or no peer).
    pub reply_timeouts: u64,
    /// Frames from the peer the bus port refused (its transmit mailboxes were full).
    pub tx_refused: u64,
}

enum Event {
    Line(Result<Line, SlcanError>),
    Closed,
}

struct Connection {
    writer: TcpStream,
    events: Receiver<Event>,
    open: bool,
}

/// What [`SlcanEndpoint::next_frame`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    /// A frame from the peer.
    Frame(CanFrame),
    /// Nothing before the deadline.
    Timeout,
    /// No peer (it closed the connection, or none connected).
    Disconnected,
}

/// The adapter side of SLCAN on a TCP port, one peer at a time.
pub struct SlcanEndpoint {
    listener: TcpListener,
    conn: Option<Connection>,
    cfg: SlcanConfig,
    rng: StdRng,
    out: Vec<u8>,
    /// Frames that arrived while waiting for `O`, for the next [`next_frame`](Self::next_frame).
    pending: std::collections::VecDeque<CanFrame>,
    stats: SlcanStats,
}

impl SlcanEndpoint {
    /// Listens on `cfg.bind`.
    pub fn bind(cfg: SlcanConfig) -> io::Result<Self> {
        let listener = TcpListener::bind(cfg.bind)?;
        Ok(SlcanEndpoint {
            listener,
            conn: None,
            rng: StdRng::seed_from_u64(cfg.seed ^ 0x51CA_u64),
            cfg,
            out: Vec::with_capacity(4096),
            pending: std::collections::VecDeque::new(),
            stats: SlcanStats::default(),
        })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Counters.
    pub fn stats(&self) -> &SlcanStats {
        &self.stats
    }

    /// Whether a peer is connected and has opened the channel.
    pub fn is_open(&self) -> bool {
        self.conn.as_ref().is_some_and(|c| c.open)
    }

    /// Waits up to `timeout` for a peer to connect and send `O`. Returns whether one did.
    pub fn wait_open(&mut self, timeout: Duration) -> io::Result<bool> {
        let deadline = Instant::now() + timeout;
        while !self.is_open() {
            if self.conn.is_none() {
                self.listener.set_nonblocking(true)?;
                match self.listener.accept() {
                    Ok((stream, _)) => self.attach(stream)?,
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                        if Instant::now() >= deadline {
                            return Ok(false);
                        }
                        std::thread::sleep(Duration::from_millis(2));
                        continue;
                    }
                    Err(e) => return Err(e),
                }
            }
            // Short waits: `next_frame` answers `O` but returns only with a frame.
            let step = deadline.min(Instant::now() + Duration::from_millis(5));
            // A frame before `O` was refused with BEL already; one after it is kept; a
            // lost peer is waited for again.
            if let Received::Frame(f) = self.next_frame(step) {
                self.pending.push_back(f);
            }
            if Instant::now() >= deadline && !self.is_open() {
                return Ok(false);
            }
        }
        Ok(true)
    }

    fn attach(&mut self, stream: TcpStream) -> io::Result<()> {
        stream.set_nonblocking(false)?;
        stream.set_nodelay(true)?;
        let mut reader = stream.try_clone()?;
        let (tx, rx) = mpsc::channel();
        std::thread::Builder::new()
            .name("slcan-rx".into())
            .spawn(move || {
                let mut decoder = Decoder::new();
                let mut buf = [0u8; 4096];
                loop {
                    let n = match reader.read(&mut buf) {
                        Ok(0) | Err(_) => break,
                        Ok(n) => n,
                    };
                    for &b in buf.get(..n).unwrap_or(&[]) {
                        if let Some(line) = decoder.feed(b) {
                            if tx.send(Event::Line(line)).is_err() {
                                return;
                            }
                        }
                    }
                }
                let _ = tx.send(Event::Closed);
            })?;
        self.pending.clear();
        self.conn = Some(Connection {
            writer: stream,
            events: rx,
            open: false,
        });
        self.stats.connections += 1;
        Ok(())
    }

    /// Queues a bus frame for the peer (if its channel is open), garbled with the
    /// configured probability. Sent by [`flush`](Self::flush).
    pub fn send_frame(&mut self, frame: &CanFrame) {
        if !self.is_open() {
            return;
        }
        let Some(line) = encode_frame(frame) else {
            return;
        };
        let mut line = line.to_vec();
        if self.cfg.garbage > 0.0 && self.rng.random_bool(self.cfg.garbage.clamp(0.0, 1.0)) {
            self.stats.garbled_lines += 1;
            if self.rng.random_bool(0.5) {
                // A digit no longer hex: a framing error, the frame is lost.
                let i = self.rng.random_range(1..line.len() - 1);
                if let Some(c) = line.get_mut(i) {
                    *c = b'G' + self.rng.random_range(0..20u8);
                }
            } else {
                // A line of junk before the frame: printable, starting with no command.
                self.out.push(b'#');
                for _ in 0..self.rng.random_range(1..20) {
                    self.out.push(self.rng.random_range(0x20..0x7Fu8));
                }
                self.out.push(b'\r');
            }
        }
        self.out.extend_from_slice(&line);
        self.stats.tx_frames += 1;
    }

    /// Queues a PIL link frame (never garbled: it is the lockstep's own sync).
    pub fn send_control(&mut self, frame: &CanFrame) {
        if !self.is_open() {
            return;
        }
        if let Some(line) = encode_frame(frame) {
            self.out.extend_from_slice(&line);
        }
    }

    /// Writes what is queued. A failed write drops the peer.
    pub fn flush(&mut self) {
        if self.out.is_empty() {
            return;
        }
        if let Some(c) = self.conn.as_mut() {
            if c.writer.write_all(&self.out).is_err() {
                self.conn = None;
            }
        }
        self.out.clear();
    }

    fn reply(&mut self, bytes: &[u8]) {
        self.out.extend_from_slice(bytes);
        self.flush();
    }

    /// The next frame from the peer before `deadline`, answering its commands meanwhile.
    pub fn next_frame(&mut self, deadline: Instant) -> Received {
        if let Some(f) = self.pending.pop_front() {
            return Received::Frame(f);
        }
        loop {
            let Some(c) = self.conn.as_mut() else {
                return Received::Disconnected;
            };
            let open = c.open;
            let wait = deadline.saturating_duration_since(Instant::now());
            let event = match c.events.recv_timeout(wait) {
                Ok(e) => e,
                Err(RecvTimeoutError::Timeout) => return Received::Timeout,
                Err(RecvTimeoutError::Disconnected) => Event::Closed,
            };
            let line = match event {
                Event::Closed => {
                    self.conn = None;
                    return Received::Disconnected;
                }
                Event::Line(line) => line,
            };
            match line {
                Ok(Line::Frame(f)) if open => {
                    self.stats.rx_frames += 1;
                    return Received::Frame(f);
                }
                Ok(Line::Open) => {
                    self.set_open(true);
                    self.reply(b"\r");
                }
                Ok(Line::Close) => {
                    self.set_open(false);
                    self.reply(b"\r");
                }
                // The simulated bus keeps its own bit rate; accepted while closed, as an
                // adapter accepts it.
                Ok(Line::Bitrate(_)) if !open => self.reply(b"\r"),
                Ok(Line::Status) => self.reply(b"F00\r"),
                Ok(Line::Version) => self.reply(b"V1013\r"),
                Ok(Line::Ack | Line::Bell | Line::StatusFlags(_)) => {}
                // A frame while closed, a bit rate while open.
                Ok(Line::Frame(_) | Line::Bitrate(_)) => self.bell(),
                Err(e) => {
                    match e {
                        SlcanError::Framing => self.stats.rx_framing_errors += 1,
                        SlcanError::Overrun => self.stats.rx_overruns += 1,
                        SlcanError::Garbage => self.stats.rx_garbage += 1,
                    }
                    self.bell();
                }
            }
        }
    }

    fn set_open(&mut self, open: bool) {
        if let Some(c) = self.conn.as_mut() {
            c.open = open;
        }
    }

    fn bell(&mut self) {
        self.stats.bells_sent += 1;
        self.reply(&[biped_firmware::slcan::BELL]);
    }
}

/// What the PIL peer (the emulated MCU) reported over the link, for the run's summary.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PilReport {
    /// Instructions of each tick the MCU ran (its `TICK_MARK`s), in order.
    pub instructions: Vec<u32>,
    /// The MCU's SLCAN counters, last report: framing errors, overruns, garbage lines,
    /// stream errors.
    pub mcu_line_counters: [u16; 4],
    /// The endpoint's counters.
    pub endpoint: SlcanStats,
}

impl PilReport {
    /// Minimum, median and maximum instructions per tick, if any tick was reported.
    pub fn instruction_stats(&self) -> Option<(u32, u32, u32)> {
        let mut v = self.instructions.clone();
        v.sort_unstable();
        Some((*v.first()?, *v.get(v.len() / 2)?, *v.last()?))
    }

    /// The human text: one line for the MCU, one for the line.
    pub fn text(&self) -> String {
        let mut s = String::new();
        match self.instruction_stats() {
            Some((min, med, max)) => s.push_str(&format!(
                "  MCU (QEMU mps2-an386, -icount shift=0): {} ticks, instructions per tick min {} / median {} / max {}\n",
                self.instructions.len(),
                min,
                med,
                max
            )),
            None => s.push_str("  MCU: no tick reported (is the firmware_pil image running?)\n"),
        }
        let [f, o, g, e] = self.mcu_line_counters;
        let h = &self.endpoint;
        s.push_str(&format!(
            "  SLCAN line: MCU counted {f} framing errors, {o} overruns, {g} garbage lines, {e} stream errors; \
             host counted {} framing errors, {} overruns, {} garbage lines; {} lines garbled on purpose, {} reply timeouts\n",
            h.rx_framing_errors, h.rx_overruns, h.rx_garbage, h.garbled_lines, h.reply_timeouts
        ));
        s
    }
}

/// The endpoint's peer as the robot's controller, in lockstep (see the module docs).
pub struct SlcanController {
    endpoint: SlcanEndpoint,
    can: SimCan,
    report: Arc<Mutex<PilReport>>,
    period: u32,
    pil_peer: bool,
    estimate_parts: [Option<(f32, f32)>; 7],
    estimate: Option<State>,
    mcu_state: Option<NodeState>,
    enabled: bool,
    ticks: u64,
    first_wait: Duration,
}

impl SlcanController {
    /// A controller on `endpoint`; the first period waits up to `first_wait` for the
    /// peer to connect and open. `report` is shared with the caller, for after the run.
    pub fn new(
        endpoint: SlcanEndpoint,
        first_wait: Duration,
        report: Arc<Mutex<PilReport>>,
    ) -> Self {
        SlcanController {
            endpoint,
            can: SimCan::new(64, 16),
            report,
            period: 0,
            pil_peer: false,
            estimate_parts: [None; 7],
            estimate: None,
            mcu_state: None,
            enabled: false,
            ticks: 0,
            first_wait,
        }
    }

    fn report(&self) -> std::sync::MutexGuard<'_, PilReport> {
        self.report.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn pil_frame(&mut self, raw: u32, data: &[u8]) -> bool {
        let word = |i: usize| -> u32 {
            let mut b = [0u8; 4];
            for (k, v) in b.iter_mut().enumerate() {
                *v = data.get(i + k).copied().unwrap_or(0);
            }
            u32::from_le_bytes(b)
        };
        self.pil_peer = true;
        match raw {
            pil::TICK_MARK => {
                self.report().instructions.push(word(0));
                // Only the answer to this period's mark ends it (see `pil::TICK_MARK`).
                return word(4) == self.period.wrapping_sub(1);
            }
            pil::LINE_COUNTERS => {
                let mut c = [0u16; 4];
                for (i, v) in c.iter_mut().enumerate() {
                    let lo = data.get(2 * i).copied().unwrap_or(0);
                    let hi = data.get(2 * i + 1).copied().unwrap_or(0);
                    *v = u16::from_le_bytes([lo, hi]);
                }
                self.report().mcu_line_counters = c;
            }
            r if (pil::ESTIMATE..pil::ESTIMATE + 7).contains(&r) => {
                let i = (r - pil::ESTIMATE) as usize;
                if let Some(slot) = self.estimate_parts.get_mut(i) {
                    *slot = Some((f32::from_bits(word(0)), f32::from_bits(word(4))));
                }
            }
            _ => {}
        }
        false
    }

    fn bus_frame(&mut self, f: CanFrame) -> bool {
        let mut ends_period = false;
        match Message::parse(&f) {
            Ok(Message::TorqueCommand(c)) => {
                self.enabled = c.enable();
                ends_period = !self.pil_peer;
            }
            Ok(Message::Status {
                node: Node::Mcu,
                status,
            }) => self.mcu_state = Some(status.state),
            Ok(Message::Heartbeat {
                node: Node::Mcu,
                heartbeat,
            }) => self.mcu_state = Some(heartbeat.state),
            _ => {}
        }
        if self.can.transmit(&f).is_err() {
            self.endpoint.stats.tx_refused += 1;
        }
        ends_period
    }
}

impl Controller for SlcanController {
    fn attach(&mut self, world: &mut World) {
        world.attach_firmware(self.can.clone());
    }

    fn tick(&mut self, _now_us: u64) {
        if !self.endpoint.is_open() {
            let wait = std::mem::replace(&mut self.first_wait, Duration::ZERO);
            if !matches!(self.endpoint.wait_open(wait), Ok(true)) {
                self.endpoint.stats.reply_timeouts += 1;
                // Nobody to talk to: what the bus delivered is dropped, not hoarded.
                while self.can.receive().is_ok() {}
                self.sync_report();
                return;
            }
        }
        while let Ok(f) = self.can.receive() {
            self.endpoint.send_frame(&f);
        }
        if let Ok(mark) = CanFrame::extended(pil::PERIOD_MARK, &self.period.to_le_bytes()) {
            self.endpoint.send_control(&mark);
        }
        self.endpoint.flush();
        self.period = self.period.wrapping_add(1);
        self.estimate_parts = [None; 7];
        // The first answer may take a while: the emulator translates the whole tick's
        // code on its first run.
        let timeout = if self.ticks == 0 {
            self.endpoint.cfg.reply_timeout.max(FIRST_REPLY_TIMEOUT)
        } else {
            self.endpoint.cfg.reply_timeout
        };
        let deadline = Instant::now() + timeout;
        loop {
            match self.endpoint.next_frame(deadline) {
                Received::Frame(f) => {
                    let done = match f.id() {
                        embedded_can::Id::Extended(id) if pil::is_pil(id.as_raw()) => {
                            self.pil_frame(id.as_raw(), f.data())
                        }
                        _ => self.bus_frame(f),
                    };
                    if done {
                        break;
                    }
                }
                Received::Timeout | Received::Disconnected => {
                    self.endpoint.stats.reply_timeouts += 1;
                    break;
                }
            }
        }
        self.ticks += 1;
        self.estimate = if self.estimate_parts.iter().all(Option::is_some) {
            let mut s = State::default();
            for (i, p) in self.estimate_parts.iter().enumerate() {
                if let (Some((q, qd)), Some(sq), Some(sqd)) = (p, s.q.get_mut(i), s.qd.get_mut(i)) {
                    *sq = *q;
                    *sqd = *qd;
                }
            }
            Some(s)
        } else {
            None
        };
        self.sync_report();
    }

    fn estimate(&self) -> Option<State> {
        self.estimate
    }

    fn status(&self) -> ControllerStatus {
        ControllerStatus {
            mode: self.mode(),
            fault: None,
            overruns: 0,
            missed_periods: self.endpoint.stats.reply_timeouts,
            ticks: self.ticks,
            // The SLCAN line carries no safe action, limp time or prediction count.
            safe_action: None,
            limp_at: None,
            predicted_samples: 0,
        }
    }

    /// The MCU's mode as its `Status` and its torque commands show it (the SLCAN line
    /// carries no richer report).
    fn mode(&self) -> Mode {
        match self.mcu_state {
            Some(NodeState::Safe) => Mode::Safe,
            _ if self.enabled => Mode::Stand,
            _ => Mode::Idle,
        }
    }

    fn counters(&self) -> serde_json::Value {
        serde_json::to_value(&*self.report()).unwrap_or_default()
    }

    fn link_counters(&self) -> Vec<(&'static str, u64)> {
        let s = &self.endpoint.stats;
        vec![
            ("slcan_rx_frames", s.rx_frames),
            ("slcan_tx_frames", s.tx_frames),
            (
                "slcan_rx_errors",
                s.rx_framing_errors + s.rx_overruns + s.rx_garbage,
            ),
            ("slcan_garbled_lines", s.garbled_lines),
            ("slcan_reply_timeouts", s.reply_timeouts),
        ]
    }
}

impl SlcanController {
    fn sync_report(&self) {
        let stats = self.endpoint.stats.clone();
        self.report().endpoint = stats;
    }
}

impl Drop for SlcanController {
    /// Tells a PIL peer that the run is over (it prints its figures and exits).
    fn drop(&mut self) {
        if let Ok(end) = CanFrame::extended(pil::END_MARK, &[]) {
            self.endpoint.send_control(&end);
            self.endpoint.flush();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::WorldConfig;
    use biped_firmware::protocol::TorqueCommand;

    fn endpoint(garbage: f64) -> SlcanEndpoint {
        SlcanEndpoint::bind(SlcanConfig {
            bind: "127.0.0.1:0".parse().unwrap(),
            garbage,
            seed: 7,
            reply_timeout: Duration::from_secs(5),
        })
        .unwrap()
    }

    #[test]
    fn addresses() {
        assert_eq!(
            parse_address("tcp:29600").unwrap(),
            "127.0.0.1:29600".parse().unwrap()
        );
        assert_eq!(
            parse_address("tcp:0.0.0.0:1").unwrap(),
            "0.0.0.0:1".parse().unwrap()
        );
        for bad in ["29600", "udp:1", "tcp:", "tcp:x", "tcp:70000", "tcp:1:2:3"] {
            assert!(parse_address(bad).is_err(), "{bad}");
        }
    }

    /// What a fake peer saw and did.
    #[derive(Default, Debug)]
    struct PeerLog {
        bells: u64,
        acks: u64,
        frames: u64,
        imu_frames: u64,
        marks: u64,
        errors: u64,
    }

    /// A client like python-can: a frame before `O` (refused with BEL), `O`, then per
    /// period a limp `TorqueCommand` once the period's mark came.
    fn peer(addr: SocketAddr, periods: u64) -> std::thread::JoinHandle<PeerLog> {
        std::thread::spawn(move || {
            let mut s = TcpStream::connect(addr).unwrap();
            s.write_all(b"t0010\rC\rS8\rO\r").unwrap();
            let mut log = PeerLog::default();
            let mut d = Decoder::new();
            let mut buf = [0u8; 4096];
            let mut seq = 0u8;
            while log.marks < periods {
                let n = s.read(&mut buf).unwrap();
                assert!(n > 0, "endpoint closed early");
                for &b in &buf[..n] {
                    match d.feed(b) {
                        Some(Ok(Line::Bell)) => log.bells += 1,
                        Some(Ok(Line::Ack)) => log.acks += 1,
                        Some(Ok(Line::Frame(f))) => match f.id() {
                            embedded_can::Id::Extended(id) if id.as_raw() == pil::PERIOD_MARK => {
                                log.marks += 1;
                                seq = seq.wrapping_add(1) & 0x0F;
                                let cmd = Message::TorqueCommand(TorqueCommand::limp(seq));
                                s.write_all(&encode_frame(&cmd.to_frame()).unwrap())
                                    .unwrap();
                            }
                            _ => {
                                log.frames += 1;
                                if matches!(Message::parse(&f), Ok(Message::ImuSample(_))) {
                                    log.imu_frames += 1;
                                }
                            }
                        },
                        Some(Ok(_)) => {}
                        Some(Err(_)) => log.errors += 1,
                        None => {}
                    }
                }
            }
            log
        })
    }

    fn run_periods(garbage: f64, periods: u64) -> (PeerLog, SlcanStats, u64) {
        let ep = endpoint(garbage);
        let addr = ep.local_addr().unwrap();
        let report = Arc::new(Mutex::new(PilReport::default()));
        let mut c = SlcanController::new(ep, Duration::from_secs(10), report.clone());
        let mut world = World::new(WorldConfig::default()).unwrap();
        c.attach(&mut world);
        let peer = peer(addr, periods);
        for _ in 0..periods {
            world.begin_period().unwrap();
            c.tick(world.controller_time_us());
            world.end_period().unwrap();
            drop(world.drain_outbox());
        }
        let log = peer.join().unwrap();
        let stats = report.lock().unwrap().endpoint.clone();
        (log, stats, world.stats().torque_commands)
    }

    /// The endpoint answers the dialect (BEL for a frame while closed, `\r` for C, S8,
    /// O), sends the devices' frames each period with its mark, and the peer's torque
    /// commands reach the bus, one period each.
    #[test]
    fn endpoint_lockstep_with_a_client() {
        let (log, stats, commands) = run_periods(0.0, 50);
        assert_eq!(log.bells, 1, "{log:?}");
        assert_eq!(log.acks, 3, "{log:?}");
        assert_eq!(log.marks, 50);
        assert_eq!(log.imu_frames, 50, "{log:?}");
        assert!(log.frames >= 250, "{log:?}");
        assert_eq!(log.errors, 0);
        assert_eq!(commands, 50);
        assert_eq!(stats.reply_timeouts, 0);
        assert_eq!(stats.bells_sent, 1);
    }

    /// With garbage injected, every garbled line is exactly one line error at the peer,
    /// and the lockstep goes on (the marks are never garbled).
    #[test]
    fn garbled_lines_are_one_error_each() {
        let (log, stats, commands) = run_periods(0.2, 200);
        assert!(stats.garbled_lines > 50, "{stats:?}");
        assert_eq!(log.errors, stats.garbled_lines, "{log:?} {stats:?}");
        assert_eq!(log.marks, 200);
        assert_eq!(commands, 200);
    }

    /// A peer that never connects: the period goes on after the wait, counted.
    #[test]
    fn no_peer_times_out_and_counts() {
        let report = Arc::new(Mutex::new(PilReport::default()));
        let mut c = SlcanController::new(endpoint(0.0), Duration::from_millis(20), report.clone());
        let mut world = World::new(WorldConfig::default()).unwrap();
        c.attach(&mut world);
        for _ in 0..3 {
            world.begin_period().unwrap();
            c.tick(world.controller_time_us());
            world.end_period().unwrap();
        }
        assert_eq!(report.lock().unwrap().endpoint.reply_timeouts, 3);
    }
}
