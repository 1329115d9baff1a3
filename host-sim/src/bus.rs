//! The in-process CAN bus: arbitration by identifier on a timeline at the configured
//! bit rate, bus-load accounting with the real stuff bits of every frame, seeded frame
//! loss and corruption, and [`SimCan`], the firmware-side endpoint implementing
//! [`embedded_can::nb::Can`].
//!
//! Every node ([`Port`]) has a transmit queue of its own, bounded at
//! [`NODE_QUEUE_CAPACITY`], as every CAN controller has its own mailboxes: a node that
//! floods the bus fills only its own queue (the refused frames are counted for it), and
//! whenever the bus falls idle the lowest identifier among the nodes' queue heads wins,
//! so a low-priority flood only takes the bus time the others leave idle.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};

use biped_firmware::protocol::frame::{CAN_EFF_MASK, CAN_SFF_MASK};
use biped_firmware::protocol::CanFrame;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::bits;
use crate::time::{secs_from_ns, NS_PER_MS, NS_PER_S};

/// The window of the peak-load figure ([`BusStats::peak_load`]): 1 ms, one control
/// period (ns).
pub const LOAD_WINDOW_NS: u64 = NS_PER_MS;

/// Who put a frame on the bus. A frame is delivered to every port but its origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum Port {
    /// A simulated device (servo or IMU), by index.
    Device(usize),
    /// The firmware under test.
    Firmware,
    /// A socketcand client, by connection number.
    Client(u64),
    /// A real CAN interface bridged in (SocketCAN).
    Bridge,
    /// The simulated host tool ([`crate::host::HostNode`]) sending `MotionCommand`s.
    Host,
}

/// Bus parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusConfig {
    /// Bit rate (bit/s).
    pub bitrate: u32,
    /// Probability that a frame is destroyed on the wire (it takes its bus time, every
    /// receiver sees an error instead, and it is not retransmitted).
    pub loss: f64,
    /// Probability that one data bit of a frame is flipped undetected (the CRC is assumed
    /// to miss it: a test of the receivers' own checks).
    pub corruption: f64,
    /// Seed of the injection RNG.
    pub seed: u64,
}

impl Default for BusConfig {
    fn default() -> Self {
        BusConfig {
            bitrate: 1_000_000,
            loss: 0.0,
            corruption: 0.0,
            seed: 1,
        }
    }
}

/// Counters of the bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct BusStats {
    /// Frames transmitted (lost and corrupted included).
    pub frames: u64,
    /// Bits on the wire, stuff bits and intermission included.
    pub bits: u64,
    /// Stuff bits among them.
    pub stuff_bits: u64,
    /// Frames destroyed by loss injection.
    pub lost: u64,
    /// Frames delivered with a flipped bit.
    pub corrupted: u64,
    /// Frames that had to wait for the bus past the end of the period they were queued in.
    pub deferred: u64,
    /// Largest queueing delay, enqueue to end of transmission (s).
    pub max_latency: f64,
    /// Busiest [`LOAD_WINDOW_NS`] window seen (fraction of the bit time, 0..=1).
    pub peak_load: f64,
    /// Frames refused because their node's queue already held [`NODE_QUEUE_CAPACITY`]
    /// (all nodes; [`Bus::node_stats`] has them per node).
    pub overflow: u64,
}

/// Most frames waiting for the bus at once in one node's transmit queue.
pub const NODE_QUEUE_CAPACITY: usize = 1024;

/// Counters of one node's transmit queue.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct NodeStats {
    /// Frames accepted into the queue.
    pub queued: u64,
    /// Frames refused because the queue was full.
    pub refused: u64,
    /// Frames that waited past the end of the period they were queued in.
    pub deferred: u64,
    /// Frames that went out on the bus (lost ones included).
    pub sent: u64,
    /// Most frames waiting at once.
    pub max_depth: u64,
}

/// Which of a node's waiting frames competes for the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum QueueOrder {
    /// The lowest identifier among the waiting frames, as a CAN controller with several
    /// transmit mailboxes sends them (the devices and the firmware).
    Priority,
    /// The oldest frame first, as Linux sends the frames of one SocketCAN socket (the
    /// socketcand clients and a bridged interface).
    Fifo,
}

/// One node: its counters, how many frames it has waiting, and, for a FIFO node, the
/// queue itself. The priority nodes' frames wait together in [`Bus::mailboxes`]: with
/// lowest-identifier-first both within a node and across nodes, one set picks the same
/// winner as per-node heads would, at the cost of the old single queue.
#[derive(Debug)]
struct Node {
    port: Port,
    order: QueueOrder,
    waiting: usize,
    fifo: VecDeque<Pending>,
    /// [`QueueOrder::Fifo`]: the first this many frames are counted as deferred (a FIFO's
    /// frames are ready in queue order, so the deferred ones are a prefix; this keeps the
    /// end-of-period accounting of a long flood queue from rescanning it).
    deferred_prefix: usize,
    stats: NodeStats,
}

impl Node {
    fn new(port: Port) -> Self {
        let order = match port {
            Port::Device(_) | Port::Firmware => QueueOrder::Priority,
            Port::Client(_) | Port::Bridge | Port::Host => QueueOrder::Fifo,
        };
        Node {
            port,
            order,
            waiting: 0,
            fifo: VecDeque::new(),
            deferred_prefix: 0,
            stats: NodeStats::default(),
        }
    }

    /// Marks the FIFO's frames queued by `until` that are still waiting as deferred (once
    /// each); returns how many were newly marked.
    fn mark_fifo_deferred(&mut self, until: u64) -> u64 {
        let mut n = 0;
        for p in self.fifo.iter_mut().skip(self.deferred_prefix) {
            if p.queued > until {
                break;
            }
            p.deferred = true;
            n += 1;
        }
        self.deferred_prefix += n;
        self.stats.deferred += n as u64;
        n as u64
    }
}

/// Where the frame that wins arbitration waits.
#[derive(Debug, Clone, Copy)]
enum Winner {
    /// In [`Bus::mailboxes`], at this position.
    Mailbox(usize),
    /// At the head of this node's FIFO.
    Fifo(usize),
}

/// A frame as it left the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delivery {
    /// The frame as the receivers see it: possibly corrupted, or an error frame if lost.
    pub frame: CanFrame,
    /// Who sent it.
    pub origin: Port,
    /// End of transmission (ns, simulated time).
    pub time_ns: u64,
    /// The frame was destroyed: `frame` is the SocketCAN error frame reporting it.
    pub lost: bool,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    frame: CanFrame,
    /// [`arbitration_key`] of the frame, computed once.
    key: u64,
    origin: Port,
    /// Index of the origin in [`Bus::nodes`].
    node: usize,
    /// When it was queued (ns).
    queued: u64,
    order: u64,
    deferred: bool,
}

/// SocketCAN error class `CAN_ERR_PROT`: a protocol violation (here: a destroyed frame).
pub const CAN_ERR_PROT: u32 = 0x0000_0008;
/// `data[2]` of a `CAN_ERR_PROT` error frame: `CAN_ERR_PROT_FORM`.
pub const CAN_ERR_PROT_FORM: u8 = 0x02;

/// Arbitration priority: lower wins. Base identifier first, then RTR/SRR, IDE, the
/// extension and RTR, as the bits go out on the wire.
pub fn arbitration_key(frame: &CanFrame) -> u64 {
    let rtr = u64::from(frame.is_remote());
    if frame.is_extended() {
        let id = u64::from(frame.can_id() & CAN_EFF_MASK);
        ((id >> 18) << 21) | (1 << 20) | (1 << 19) | ((id & 0x3FFFF) << 1) | rtr
    } else {
        let id = u64::from(frame.can_id() & CAN_SFF_MASK);
        (id << 21) | (rtr << 20)
    }
}

/// The bus.
#[derive(Debug)]
pub struct Bus {
    cfg: BusConfig,
    rng: StdRng,
    /// In order of first submission; found by a linear search (a handful of nodes, the
    /// devices first: cheaper than a map).
    nodes: Vec<Node>,
    /// The waiting frames of every [`QueueOrder::Priority`] node.
    mailboxes: Vec<Pending>,
    pending: usize,
    order: u64,
    /// When the bus is next idle (ns).
    free_at: u64,
    stats: BusStats,
    /// Largest queueing delay so far (ns): [`BusStats::max_latency`] in seconds.
    max_latency_ns: u64,
    /// Start of the current load window (ns).
    window_start: u64,
    window_bits: u64,
}

impl Bus {
    /// An idle bus.
    pub fn new(cfg: BusConfig) -> Self {
        Bus {
            rng: StdRng::seed_from_u64(cfg.seed ^ 0xB05_B05),
            cfg,
            nodes: Vec::new(),
            mailboxes: Vec::new(),
            pending: 0,
            order: 0,
            free_at: 0,
            stats: BusStats::default(),
            max_latency_ns: 0,
            window_start: 0,
            window_bits: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &BusConfig {
        &self.cfg
    }

    /// Changes the loss and corruption probabilities (fault injection during a run).
    pub fn set_injection(&mut self, loss: f64, corruption: f64) {
        self.cfg.loss = loss;
        self.cfg.corruption = corruption;
    }

    /// Counters so far.
    pub fn stats(&self) -> &BusStats {
        &self.stats
    }

    /// Frames waiting for the bus, all nodes.
    pub fn pending(&self) -> usize {
        self.pending
    }

    /// Every node that has submitted a frame, with its queue's counters.
    pub fn node_stats(&self) -> impl Iterator<Item = (Port, NodeStats)> + '_ {
        self.nodes.iter().map(|n| (n.port, n.stats))
    }

    /// One node's counters (zero if it never submitted).
    pub fn node(&self, port: Port) -> NodeStats {
        self.nodes
            .iter()
            .find(|n| n.port == port)
            .map(|n| n.stats)
            .unwrap_or_default()
    }

    /// Queues a frame from `origin` for transmission at time `t` (ns). A node whose queue
    /// holds [`NODE_QUEUE_CAPACITY`] frames refuses more (counted for it and in
    /// `overflow`), as a CAN controller with every mailbox busy would; the other nodes'
    /// queues are not affected.
    pub fn submit(&mut self, frame: CanFrame, origin: Port, t: u64) {
        let i = match self.nodes.iter().position(|n| n.port == origin) {
            Some(i) => i,
            None => {
                self.nodes.push(Node::new(origin));
                self.nodes.len() - 1
            }
        };
        let Some(node) = self.nodes.get_mut(i) else {
            return;
        };
        if node.waiting >= NODE_QUEUE_CAPACITY {
            node.stats.refused += 1;
            self.stats.overflow += 1;
            return;
        }
        let mut p = Pending {
            key: arbitration_key(&frame),
            frame,
            origin,
            node: i,
            queued: t,
            order: self.order,
            deferred: false,
        };
        match node.order {
            QueueOrder::Priority => self.mailboxes.push(p),
            QueueOrder::Fifo => {
                // A FIFO cannot send a frame before the one ahead of it: it is ready no
                // earlier.
                if let Some(last) = node.fifo.back() {
                    p.queued = p.queued.max(last.queued);
                }
                node.fifo.push_back(p);
            }
        }
        node.waiting += 1;
        node.stats.queued += 1;
        node.stats.max_depth = node.stats.max_depth.max(node.waiting as u64);
        self.pending += 1;
        self.order += 1;
    }

    /// Runs the bus up to time `until` (ns): every pending frame whose transmission ends
    /// by then (inclusive) goes out; whenever the bus falls idle, the lowest identifier among the
    /// nodes' queue heads wins. Frames that do not fit stay queued (and are counted as
    /// deferred once).
    pub fn run_until(&mut self, until: u64, out: &mut Vec<Delivery>) {
        let bitrate = u64::from(self.cfg.bitrate.max(1));
        // At a bit rate that divides 1 GHz a frame's time is a product, not a 64-bit
        // division per frame: the same nanoseconds (the division is then exact).
        let ns_per_bit = (NS_PER_S % bitrate == 0).then_some(NS_PER_S / bitrate);
        while self.pending > 0 {
            // The bus is next free at `now`; if nobody is waiting then, jump to the
            // earliest queued frame.
            let mut now = self.free_at;
            let fifo_heads = self.nodes.iter().filter_map(|n| n.fifo.front());
            let earliest = self
                .mailboxes
                .iter()
                .chain(fifo_heads)
                .map(|p| p.queued)
                .min()
                .unwrap_or(u64::MAX);
            if earliest > now {
                now = earliest;
            }
            let mut best: Option<((u64, u64), Winner)> = None;
            for (i, p) in self.mailboxes.iter().enumerate() {
                if p.queued <= now && best.is_none_or(|(k, _)| (p.key, p.order) < k) {
                    best = Some(((p.key, p.order), Winner::Mailbox(i)));
                }
            }
            for (i, n) in self.nodes.iter().enumerate() {
                if let Some(p) = n.fifo.front() {
                    if p.queued <= now && best.is_none_or(|(k, _)| (p.key, p.order) < k) {
                        best = Some(((p.key, p.order), Winner::Fifo(i)));
                    }
                }
            }
            let Some((_, winner)) = best else {
                break;
            };
            let p = match winner {
                Winner::Mailbox(i) => self.mailboxes.get(i).copied(),
                Winner::Fifo(i) => self.nodes.get(i).and_then(|n| n.fifo.front()).copied(),
            };
            let Some(p) = p else {
                break;
            };
            let nbits = bits::frame_bits(&p.frame);
            // Rounded up to the nanosecond: exact at every bit rate that divides 1 GHz
            // (1 Mbit/s, 500, 250, 125 kbit/s).
            let end = now
                + match ns_per_bit {
                    Some(k) => u64::from(nbits) * k,
                    None => (u64::from(nbits) * NS_PER_S).div_ceil(bitrate),
                };
            if end > until {
                self.count_deferred(until);
                break;
            }
            match winner {
                Winner::Mailbox(i) => {
                    self.mailboxes.swap_remove(i);
                }
                Winner::Fifo(i) => {
                    if let Some(n) = self.nodes.get_mut(i) {
                        n.fifo.pop_front();
                        n.deferred_prefix = n.deferred_prefix.saturating_sub(1);
                    }
                }
            }
            if let Some(n) = self.nodes.get_mut(p.node) {
                n.waiting -= 1;
                n.stats.sent += 1;
            }
            self.pending -= 1;
            self.free_at = end;
            self.account(end, nbits, &p.frame);
            let latency = end - p.queued;
            if latency > self.max_latency_ns {
                self.max_latency_ns = latency;
                self.stats.max_latency = secs_from_ns(latency);
            }
            out.push(self.inject(p, end));
        }
    }

    fn count_deferred(&mut self, until: u64) {
        // A frame queued by `until` that is still waiting misses its period; count it once.
        for p in &mut self.mailboxes {
            if p.queued <= until && !p.deferred {
                p.deferred = true;
                self.stats.deferred += 1;
                if let Some(n) = self.nodes.get_mut(p.node) {
                    n.stats.deferred += 1;
                }
            }
        }
        for n in &mut self.nodes {
            self.stats.deferred += n.mark_fifo_deferred(until);
        }
    }

    fn account(&mut self, end: u64, nbits: u32, frame: &CanFrame) {
        self.stats.frames += 1;
        self.stats.bits += u64::from(nbits);
        if !frame.is_error() {
            self.stats.stuff_bits += u64::from(nbits - bits::nominal_bits(frame));
        }
        // Load windows, by end time.
        while end >= self.window_start + LOAD_WINDOW_NS {
            self.close_window();
        }
        self.window_bits += u64::from(nbits);
    }

    fn close_window(&mut self) {
        let load =
            self.window_bits as f64 / (f64::from(self.cfg.bitrate) * secs_from_ns(LOAD_WINDOW_NS));
        if load > self.stats.peak_load {
            self.stats.peak_load = load;
        }
        self.window_bits = 0;
        self.window_start += LOAD_WINDOW_NS;
    }

    fn inject(&mut self, p: Pending, end: u64) -> Delivery {
        if self.cfg.loss > 0.0 && self.rng.random_bool(self.cfg.loss.min(1.0)) {
            self.stats.lost += 1;
            let mut data = [0u8; 8];
            data[2] = CAN_ERR_PROT_FORM;
            let frame = CanFrame::error_frame(CAN_ERR_PROT, data).unwrap_or_default();
            return Delivery {
                frame,
                origin: p.origin,
                time_ns: end,
                lost: true,
            };
        }
        let mut frame = p.frame;
        if self.cfg.corruption > 0.0
            && !frame.is_empty()
            && !frame.is_remote()
            && self.rng.random_bool(self.cfg.corruption.min(1.0))
        {
            let mut data = [0u8; 8];
            let len = frame.data().len();
            data[..len].copy_from_slice(frame.data());
            let bit = self.rng.random_range(0..len * 8);
            data[bit / 8] ^= 1 << (bit % 8);
            if let Ok(f) = CanFrame::data_frame(frame.id(), &data[..len]) {
                frame = f;
                self.stats.corrupted += 1;
            }
        }
        Delivery {
            frame,
            origin: p.origin,
            time_ns: end,
            lost: false,
        }
    }

    /// Mean bus load over `duration_ns` (fraction of the bit time).
    pub fn mean_load(&self, duration_ns: u64) -> f64 {
        if duration_ns == 0 {
            return 0.0;
        }
        self.stats.bits as f64 / (f64::from(self.cfg.bitrate) * secs_from_ns(duration_ns))
    }
}

/// Why the simulated controller refused an operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimCanError {
    /// The receive FIFO overflowed since the last receive: frames were dropped.
    Overrun,
}

impl embedded_can::Error for SimCanError {
    fn kind(&self) -> embedded_can::ErrorKind {
        match self {
            SimCanError::Overrun => embedded_can::ErrorKind::Overrun,
        }
    }
}

/// Counters of a [`SimCan`] endpoint.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct EndpointStats {
    /// Frames received into the FIFO.
    pub rx: u64,
    /// Frames dropped because the receive FIFO was full.
    pub rx_overruns: u64,
    /// Frames accepted for transmission.
    pub tx: u64,
    /// Transmit attempts refused because every mailbox was busy.
    pub tx_would_block: u64,
}

#[derive(Debug)]
struct EndpointInner {
    rx: VecDeque<CanFrame>,
    tx: VecDeque<CanFrame>,
    rx_capacity: usize,
    tx_capacity: usize,
    overrun_pending: bool,
    stats: EndpointStats,
}

/// Receive FIFO entries of the firmware's CAN controller ([`SimCan::firmware`]): ten
/// periods of the control traffic (five sensor frames a period, and housekeeping), so
/// that frames survive a tick that polls late.
pub const FIRMWARE_RX_FIFO_LEN: usize = 64;

/// Transmit mailboxes of the firmware's CAN controller ([`SimCan::firmware`]): the
/// firmware sends one command a period and its housekeeping now and then; eight leave
/// room for a burst without ever refusing one.
pub const FIRMWARE_TX_MAILBOXES: usize = 8;

/// The firmware's CAN controller on the simulated bus: a receive FIFO and transmit
/// mailboxes, shared with the simulator that moves frames between them and the [`Bus`].
///
/// Implements [`embedded_can::nb::Can`] with [`CanFrame`] frames, so the firmware's CAN
/// HAL runs on it unchanged. Cloning gives another handle to the same controller.
#[derive(Debug, Clone)]
pub struct SimCan {
    inner: Arc<Mutex<EndpointInner>>,
}

impl SimCan {
    /// The firmware's controller: [`FIRMWARE_RX_FIFO_LEN`] receive FIFO entries and
    /// [`FIRMWARE_TX_MAILBOXES`] transmit mailboxes.
    pub fn firmware() -> Self {
        SimCan::new(FIRMWARE_RX_FIFO_LEN, FIRMWARE_TX_MAILBOXES)
    }

    /// A controller with `rx_capacity` receive FIFO entries and `tx_capacity` transmit
    /// mailboxes.
    pub fn new(rx_capacity: usize, tx_capacity: usize) -> Self {
        SimCan {
            inner: Arc::new(Mutex::new(EndpointInner {
                rx: VecDeque::with_capacity(rx_capacity),
                tx: VecDeque::with_capacity(tx_capacity),
                rx_capacity: rx_capacity.max(1),
                tx_capacity: tx_capacity.max(1),
                overrun_pending: false,
                stats: EndpointStats::default(),
            })),
        }
    }

    fn lock(&self) -> MutexGuard<'_, EndpointInner> {
        // A panic while holding the lock leaves plain queues behind: still usable.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Simulator side: a frame arrives from the bus. Dropped (and counted) if the FIFO is
    /// full, as a hardware FIFO would.
    pub fn deliver(&self, frame: CanFrame) {
        self.deliver_all([frame]);
    }

    /// [`deliver`](Self::deliver) of each of `frames` in order, under one lock.
    pub fn deliver_all(&self, frames: impl IntoIterator<Item = CanFrame>) {
        let mut g = self.lock();
        for frame in frames {
            if g.rx.len() >= g.rx_capacity {
                g.stats.rx_overruns += 1;
                g.overrun_pending = true;
            } else {
                g.rx.push_back(frame);
                g.stats.rx += 1;
            }
        }
    }

    /// Simulator side: takes every frame the firmware queued for transmission.
    pub fn take_transmitted(&self, out: &mut Vec<CanFrame>) {
        let mut g = self.lock();
        out.extend(g.tx.drain(..));
    }

    /// Counters.
    pub fn stats(&self) -> EndpointStats {
        self.lock().stats
    }

    /// Frames waiting in the receive FIFO.
    pub fn rx_len(&self) -> usize {
        self.lock().rx.len()
    }
}

impl embedded_can::nb::Can for SimCan {
    type Frame = CanFrame;
    type Error = SimCanError;

    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, SimCanError> {
        let mut g = self.lock();
        if g.tx.len() >= g.tx_capacity {
            g.stats.tx_would_block += 1;
            return Err(nb::Error::WouldBlock);
        }
        g.tx.push_back(*frame);
        g.stats.tx += 1;
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<CanFrame, SimCanError> {
        let mut g = self.lock();
        if g.overrun_pending {
            g.overrun_pending = false;
            return Err(nb::Error::Other(SimCanError::Overrun));
        }
        g.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::nb::Can;

    fn f(id: u16, len: usize) -> CanFrame {
        CanFrame::standard(id, &[0xA5; 8][..len]).unwrap()
    }

    #[test]
    fn arbitration_orders_by_id_and_accounts_bits() {
        let mut bus = Bus::new(BusConfig::default());
        bus.submit(f(0x300, 8), Port::Device(0), 0);
        bus.submit(f(0x121, 5), Port::Device(1), 0);
        bus.submit(f(0x100, 8), Port::Firmware, 0);
        let mut out = Vec::new();
        bus.run_until(NS_PER_MS, &mut out);
        let ids: Vec<_> = out.iter().map(|d| d.frame.standard_id().unwrap()).collect();
        assert_eq!(ids, [0x100, 0x121, 0x300]);
        let total: u32 = [f(0x300, 8), f(0x121, 5), f(0x100, 8)]
            .iter()
            .map(bits::frame_bits)
            .sum();
        assert_eq!(bus.stats().bits, u64::from(total));
        // 1 µs a bit at 1 Mbit/s, exactly.
        assert_eq!(out[2].time_ns, u64::from(total) * 1_000);
    }

    #[test]
    fn overload_defers_to_next_period() {
        let mut bus = Bus::new(BusConfig::default());
        for i in 0..12 {
            bus.submit(f(0x200 + i, 8), Port::Device(0), 0);
        }
        let mut out = Vec::new();
        bus.run_until(NS_PER_MS, &mut out);
        assert!(out.len() < 12 && out.len() >= 7, "{}", out.len());
        assert!(bus.stats().deferred > 0);
        let first = out.len();
        bus.run_until(2 * NS_PER_MS, &mut out);
        assert_eq!(out.len(), 12, "{first}");
    }

    #[test]
    fn a_full_node_queue_refuses_only_that_nodes_frames() {
        let mut bus = Bus::new(BusConfig::default());
        let flood = Port::Client(3);
        for _ in 0..NODE_QUEUE_CAPACITY + 10 {
            bus.submit(f(0x7FF, 8), flood, 0);
        }
        bus.submit(f(0x121, 5), Port::Device(0), 0);
        bus.submit(f(0x100, 7), Port::Firmware, 0);
        assert_eq!(bus.node(flood).refused, 10);
        assert_eq!(bus.stats().overflow, 10);
        assert_eq!(bus.node(Port::Device(0)).refused, 0);
        assert_eq!(bus.node(Port::Firmware).refused, 0);
        assert_eq!(bus.pending(), NODE_QUEUE_CAPACITY + 2);
        let mut out = Vec::new();
        bus.run_until(NS_PER_MS, &mut out);
        // The other nodes' frames win arbitration over the flood's queue head.
        let ids: Vec<_> = out.iter().map(|d| d.frame.standard_id().unwrap()).collect();
        assert_eq!(ids[..2], [0x100, 0x121]);
        assert!(ids[2..].iter().all(|&i| i == 0x7FF));
        assert_eq!(bus.node(flood).sent as usize, ids.len() - 2);
        assert_eq!(bus.node(Port::Device(0)).sent, 1);
        // The flood frames still waiting missed their period, each counted once.
        let waiting = (NODE_QUEUE_CAPACITY - (ids.len() - 2)) as u64;
        assert_eq!(bus.node(flood).deferred, waiting);
        bus.run_until(NS_PER_MS, &mut out);
        assert_eq!(bus.node(flood).deferred, waiting);
    }

    #[test]
    fn a_nodes_queue_head_competes_by_its_kind() {
        // A device's queue offers its lowest identifier (transmit mailboxes); a client's
        // offers its oldest frame (a SocketCAN socket sends in order).
        let mut bus = Bus::new(BusConfig::default());
        bus.submit(f(0x301, 8), Port::Device(0), 0);
        bus.submit(f(0x121, 5), Port::Device(0), 0);
        bus.submit(f(0x400, 8), Port::Client(1), 0);
        bus.submit(f(0x200, 8), Port::Client(1), 0);
        let mut out = Vec::new();
        bus.run_until(NS_PER_MS, &mut out);
        let ids: Vec<_> = out.iter().map(|d| d.frame.standard_id().unwrap()).collect();
        assert_eq!(ids, [0x121, 0x301, 0x400, 0x200]);
    }

    #[test]
    fn loss_injection_is_seeded() {
        let run = |seed| {
            let mut bus = Bus::new(BusConfig {
                loss: 0.3,
                seed,
                ..BusConfig::default()
            });
            let mut out = Vec::new();
            for k in 0..100 {
                bus.submit(f(0x121, 5), Port::Device(0), k * NS_PER_MS);
                bus.run_until((k + 1) * NS_PER_MS, &mut out);
            }
            out.iter().map(|d| d.lost).collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        let lost = run(7).iter().filter(|l| **l).count();
        assert!((15..=45).contains(&lost), "{lost}");
    }

    #[test]
    fn endpoint_fifo() {
        let mut can = SimCan::new(2, 1);
        can.deliver(f(1, 0));
        can.deliver(f(2, 0));
        can.deliver(f(3, 0));
        assert_eq!(can.receive(), Err(nb::Error::Other(SimCanError::Overrun)));
        assert_eq!(can.receive().unwrap(), f(1, 0));
        assert_eq!(can.receive().unwrap(), f(2, 0));
        assert_eq!(can.receive(), Err(nb::Error::WouldBlock));
        assert_eq!(can.transmit(&f(5, 1)), Ok(None));
        assert_eq!(can.transmit(&f(6, 1)), Err(nb::Error::WouldBlock));
        let mut out = Vec::new();
        can.take_transmitted(&mut out);
        assert_eq!(out, [f(5, 1)]);
        // Delivered in one go, the same: the third overruns.
        let mut all = SimCan::new(2, 1);
        all.deliver_all([f(1, 0), f(2, 0), f(3, 0)]);
        assert_eq!(all.stats().rx_overruns, 1);
        assert_eq!(all.stats().rx, 2);
        assert_eq!(all.receive(), Err(nb::Error::Other(SimCanError::Overrun)));
        assert_eq!(all.receive().unwrap(), f(1, 0));
        assert_eq!(all.receive().unwrap(), f(2, 0));
        assert_eq!(all.receive(), Err(nb::Error::WouldBlock));
    }
}
