//! A socketcand-compatible TCP server (raw mode), a hub between the simulated bus and
//! any number of clients such as python-can's `socketcand` interface.
//!
//! Protocol, as `socketcand` and python-can 4.6.1 speak it (every message is one
//! `< ... >` element, no separators needed):
//! - on connect the server sends `< hi >`;
//! - `< open CHANNEL >` -> `< ok >` (any channel name);
//! - `< rawmode >` -> `< ok >`; bus traffic starts a few milliseconds later
//!   ([`ServerConfig::hold`]), because python-can reads that `< ok >` with one
//!   `recv(256)` and compares it whole: a frame glued onto it would fail the handshake;
//! - client `< send ID LEN B0 B1 ... >`: hex identifier (8 digits = extended), decimal
//!   length 0..8, bytes as 1-2 hex digits each; malformed ones are counted and ignored,
//!   as socketcand does;
//! - server `< frame ID SECS.USECS HEXDATA >`: 3 hex digits for a standard identifier,
//!   8 for an extended one, data as contiguous uppercase hex pairs (an empty payload
//!   leaves two spaces: `< frame 123 1.000000  >`); the time is simulated time;
//! - server `< error CLASS SECS.USECS >` for an error frame (SocketCAN error class bits,
//!   as socketcand prints them; python-can makes an error frame of it);
//! - `< echo >` -> `< echo >`; any other command -> `< error unknown command >`.
//!
//! Extensions: `< stats >` -> `< stats key=value ... >` with the server's and the
//! simulation's counters (python-can ignores such a reply with a warning); `< reset >`
//! -> `< ok >`, and the simulation puts the robot back in its initial standing state at
//! the start of its next period ([`Server::take_reset_requests`]).
//!
//! Hub: a client's frames go to every other client at once (stamped with the current
//! simulated time) and into the simulation, whose devices see them on the bus.
//!
//! The wire format alone, with no I/O, is [`codec`]; this module is the server.
//!
//! Each client has a reader thread (commands in) and a writer thread (frames out) with a
//! bounded queue: a client that cannot keep up loses frames, counted, and never slows
//! the simulation. Malformed input, abrupt disconnects and many clients only ever
//! affect the client concerned.

use std::fmt::Write as _;
use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread;
use std::time::Duration;

use biped_firmware::protocol::CanFrame;
use serde::Serialize;

pub mod codec;

pub use codec::{
    format_frame, parse_command, write_time, Command, Element, Framer, MAX_COMMAND_LEN,
};

/// Client frames and commands waiting for the simulation ([`Server::try_recv`]), all
/// clients together, before the readers block: a few periods of the busiest traffic
/// (python-can sends one frame per `send`, the simulation drains them every period).
pub const INBOUND_QUEUE_CAPACITY: usize = 4096;

/// Bytes a writer gathers from its queue into one `write` (a frame renders to 20..=52
/// bytes: a thousand or more of them), 4 KiB below [`WRITE_BUFFER_CAPACITY`] so that
/// the frame or reply that crosses it does not make the buffer grow.
pub const WRITE_BATCH_BYTES: usize = 60 * 1024;

/// Capacity of a writer's text buffer: one batch of [`WRITE_BATCH_BYTES`] and the
/// element that crosses it.
pub const WRITE_BUFFER_CAPACITY: usize = 64 * 1024;

/// Bytes a reader takes from its socket at once.
pub const READ_CHUNK_BYTES: usize = 4096;

/// The identifier of the `--flood` benchmark's frames: the lowest priority, so that they
/// never delay a control frame on a shared bus.
pub const FLOOD_ID: u16 = 0x7FF;

/// Server settings.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Address to listen on; port 0 picks a free one.
    pub bind: SocketAddr,
    /// Frames queued per client before further ones are dropped.
    pub queue_capacity: usize,
    /// Quiet time after the rawmode `< ok >` before bus traffic flows.
    pub hold: Duration,
    /// Most clients connected at once; more are refused.
    pub max_clients: usize,
    /// Send each client this many test frames (id 0x7FF, 8-byte counter payload) as fast
    /// as the connection takes them, right after rawmode: a throughput benchmark.
    pub flood: Option<u64>,
    /// Echo every frame a client sends back to it at once (besides the hub): a
    /// round-trip benchmark.
    pub echo: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            queue_capacity: 8192,
            hold: Duration::from_millis(30),
            max_clients: 64,
            flood: None,
            echo: false,
        }
    }
}

/// Server counters.
#[derive(Debug, Default)]
pub struct ServerCounters {
    /// Connections accepted.
    pub connections: AtomicU64,
    /// Connections refused (too many clients).
    pub refused: AtomicU64,
    /// Connections closed.
    pub disconnects: AtomicU64,
    /// Well-formed commands.
    pub commands: AtomicU64,
    /// Malformed or unknown commands, stray bytes, commands in the wrong state.
    pub malformed: AtomicU64,
    /// Frames received from clients.
    pub frames_in: AtomicU64,
    /// Frames written to clients.
    pub frames_out: AtomicU64,
    /// Frames dropped because a client's queue was full.
    pub frames_dropped: AtomicU64,
}

/// A snapshot of [`ServerCounters`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ServerStats {
    /// Connections accepted.
    pub connections: u64,
    /// Connections refused.
    pub refused: u64,
    /// Connections closed.
    pub disconnects: u64,
    /// Clients connected now.
    pub clients: u64,
    /// Well-formed commands.
    pub commands: u64,
    /// Malformed commands.
    pub malformed: u64,
    /// Frames in.
    pub frames_in: u64,
    /// Frames out.
    pub frames_out: u64,
    /// Frames dropped for slow clients.
    pub frames_dropped: u64,
}

/// A frame from a client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Inbound {
    /// Connection number.
    pub client: u64,
    /// The frame.
    pub frame: CanFrame,
}

enum Out {
    Frame(CanFrame, f64),
    Text(String),
    EnterRaw,
}

struct Client {
    id: u64,
    tx: SyncSender<Out>,
    /// [`NOT_RAW`], [`ACCEPTING`] or [`RAW`].
    ready: Arc<AtomicU8>,
}

/// Not in raw mode: no bus frames.
const NOT_RAW: u8 = 0;
/// Rawmode being entered: bus frames are queued (the writer drops any ahead of `< ok >`).
const ACCEPTING: u8 = 1;
/// The rawmode `< ok >` is queued: every frame from now on reaches the client.
const RAW: u8 = 2;

struct Shared {
    cfg: ServerConfig,
    clients: Mutex<Vec<Client>>,
    counters: ServerCounters,
    sim_stats: Mutex<String>,
    time_us: AtomicU64,
    stop: AtomicBool,
    inbound: SyncSender<Inbound>,
    /// `< reset >` commands not yet taken by the simulation.
    reset_requests: AtomicU64,
}

impl Shared {
    fn clients(&self) -> MutexGuard<'_, Vec<Client>> {
        self.clients.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn time(&self) -> f64 {
        self.time_us.load(Ordering::Relaxed) as f64 * 1e-6
    }

    fn broadcast(&self, frame: &CanFrame, time: f64, except: Option<u64>) {
        let mut clients = self.clients();
        let mut gone: Option<u64> = None;
        for c in clients.iter() {
            if Some(c.id) == except || c.ready.load(Ordering::Acquire) == NOT_RAW {
                continue;
            }
            match c.tx.try_send(Out::Frame(*frame, time)) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    self.counters.frames_dropped.fetch_add(1, Ordering::Relaxed);
                }
                // The writer ended (connection closed): forget the client.
                Err(TrySendError::Disconnected(_)) => gone = Some(c.id),
            }
        }
        if let Some(id) = gone {
            clients.retain(|c| c.id != id);
        }
    }
}

/// The running server. Dropping it stops accepting (clients' threads end with their
/// connections).
pub struct Server {
    shared: Arc<Shared>,
    addr: SocketAddr,
    inbound: Receiver<Inbound>,
}

impl Server {
    /// Binds and starts accepting.
    pub fn start(cfg: ServerConfig) -> io::Result<Server> {
        let listener = TcpListener::bind(cfg.bind)?;
        let addr = listener.local_addr()?;
        let (tx, rx) = mpsc::sync_channel(INBOUND_QUEUE_CAPACITY);
        let shared = Arc::new(Shared {
            cfg,
            clients: Mutex::new(Vec::new()),
            counters: ServerCounters::default(),
            sim_stats: Mutex::new(String::new()),
            time_us: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            inbound: tx,
            reset_requests: AtomicU64::new(0),
        });
        let s = shared.clone();
        thread::Builder::new()
            .name("socketcand-accept".into())
            .spawn(move || accept_loop(listener, s))?;
        Ok(Server {
            shared,
            addr,
            inbound: rx,
        })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Sends a bus frame to every client in raw mode except `except` (the sender, for
    /// the hub). Never blocks: a full queue drops the frame for that client.
    pub fn broadcast(&self, frame: &CanFrame, time: f64, except: Option<u64>) {
        self.shared.broadcast(frame, time, except);
    }

    /// Sets the simulated time that stamps frames the hub relays between clients (s).
    pub fn set_time(&self, t: f64) {
        self.shared
            .time_us
            .store((t.max(0.0) * 1e6) as u64, Ordering::Relaxed);
    }

    /// Takes a frame a client sent, if any.
    pub fn try_recv(&self) -> Option<Inbound> {
        self.inbound.try_recv().ok()
    }

    /// Waits up to `timeout` for a frame from a client.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Inbound> {
        self.inbound.recv_timeout(timeout).ok()
    }

    /// How many `< reset >` commands arrived since the last call (the simulation acts
    /// on any number as on one).
    pub fn take_reset_requests(&self) -> u64 {
        self.shared.reset_requests.swap(0, Ordering::AcqRel)
    }

    /// Sets the simulation's part of the `< stats >` reply (`key=value` pairs).
    pub fn set_sim_stats(&self, text: String) {
        *self
            .shared
            .sim_stats
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = text;
    }

    /// Clients in raw mode (every frame broadcast from now on reaches them).
    pub fn ready_clients(&self) -> usize {
        self.shared
            .clients()
            .iter()
            .filter(|c| c.ready.load(Ordering::Acquire) == RAW)
            .count()
    }

    /// Counters.
    pub fn stats(&self) -> ServerStats {
        stats_of(&self.shared)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        // Wake the acceptor so it sees the flag.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_millis(100));
    }
}

fn stats_of(shared: &Shared) -> ServerStats {
    let c = &shared.counters;
    let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
    ServerStats {
        connections: get(&c.connections),
        refused: get(&c.refused),
        disconnects: get(&c.disconnects),
        clients: shared.clients().len() as u64,
        commands: get(&c.commands),
        malformed: get(&c.malformed),
        frames_in: get(&c.frames_in),
        frames_out: get(&c.frames_out),
        frames_dropped: get(&c.frames_dropped),
    }
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    let mut next_id = 1u64;
    for stream in listener.incoming() {
        if shared.stop.load(Ordering::Acquire) {
            break;
        }
        let Ok(stream) = stream else {
            // Transient accept errors (e.g. EMFILE): back off a little and go on.
            thread::sleep(Duration::from_millis(5));
            continue;
        };
        if shared.clients().len() >= shared.cfg.max_clients {
            shared.counters.refused.fetch_add(1, Ordering::Relaxed);
            let mut s = stream;
            let _ = s.write_all(b"< error too many clients >");
            let _ = s.shutdown(Shutdown::Both);
            continue;
        }
        let id = next_id;
        next_id += 1;
        shared.counters.connections.fetch_add(1, Ordering::Relaxed);
        if let Err(e) = start_client(stream, id, shared.clone()) {
            eprintln!("socketcand: client {id}: {e}");
            shared.counters.disconnects.fetch_add(1, Ordering::Relaxed);
        }
    }
}

fn start_client(stream: TcpStream, id: u64, shared: Arc<Shared>) -> io::Result<()> {
    stream.set_nodelay(true)?;
    let writer_stream = stream.try_clone()?;
    let (tx, rx) = mpsc::sync_channel(shared.cfg.queue_capacity.max(1));
    let ready = Arc::new(AtomicU8::new(NOT_RAW));
    tx.send(Out::Text("< hi >".into()))
        .map_err(|_| io::Error::other("writer gone"))?;
    shared.clients().push(Client {
        id,
        tx: tx.clone(),
        ready: ready.clone(),
    });
    let s = shared.clone();
    let r = ready.clone();
    thread::Builder::new()
        .name(format!("socketcand-w{id}"))
        .spawn(move || writer(writer_stream, rx, r, s))?;
    let s = shared;
    thread::Builder::new()
        .name(format!("socketcand-r{id}"))
        .spawn(move || {
            let mut stream = stream;
            reader(&mut stream, id, tx, &ready, &s);
            let _ = stream.shutdown(Shutdown::Both);
            s.clients().retain(|c| c.id != id);
            ready.store(NOT_RAW, Ordering::Release);
            s.counters.disconnects.fetch_add(1, Ordering::Relaxed);
        })?;
    Ok(())
}

fn flood_frame(i: u64) -> CanFrame {
    CanFrame::standard(FLOOD_ID, &i.to_le_bytes()).unwrap_or_default()
}

fn writer(mut stream: TcpStream, rx: Receiver<Out>, ready: Arc<AtomicU8>, shared: Arc<Shared>) {
    let mut buf = String::with_capacity(WRITE_BUFFER_CAPACITY);
    // Whether `< ok >` of rawmode has gone out: bus frames queued before it (the reader
    // marks the client ready just before queueing it) are dropped, never sent ahead.
    let mut raw = false;
    let result = (|| -> io::Result<()> {
        loop {
            let first = match rx.recv() {
                Ok(m) => m,
                Err(_) => return Ok(()),
            };
            buf.clear();
            let mut frames = 0u64;
            let mut next = Some(first);
            while let Some(m) = next.take() {
                match m {
                    Out::Frame(f, t) => {
                        if raw {
                            format_frame(&mut buf, &f, t);
                            frames += 1;
                        }
                    }
                    Out::Text(s) => buf.push_str(&s),
                    Out::EnterRaw => {
                        raw = true;
                        buf.push_str("< ok >");
                        stream.write_all(buf.as_bytes())?;
                        buf.clear();
                        // Frames queued meanwhile wait in the channel: they go out
                        // after the quiet time.
                        thread::sleep(shared.cfg.hold);
                        if let Some(n) = shared.cfg.flood {
                            flood(&mut stream, n, &shared)?;
                        }
                    }
                }
                if buf.len() < WRITE_BATCH_BYTES {
                    next = rx.try_recv().ok();
                }
            }
            if !buf.is_empty() {
                stream.write_all(buf.as_bytes())?;
            }
            shared
                .counters
                .frames_out
                .fetch_add(frames, Ordering::Relaxed);
        }
    })();
    let _ = result;
    ready.store(NOT_RAW, Ordering::Release);
    let _ = stream.shutdown(Shutdown::Both);
}

fn flood(stream: &mut TcpStream, n: u64, shared: &Shared) -> io::Result<()> {
    let mut buf = String::with_capacity(WRITE_BUFFER_CAPACITY);
    let mut i = 0;
    while i < n {
        buf.clear();
        while i < n && buf.len() < WRITE_BATCH_BYTES {
            format_frame(&mut buf, &flood_frame(i), i as f64 * 1e-6);
            i += 1;
        }
        stream.write_all(buf.as_bytes())?;
    }
    shared.counters.frames_out.fetch_add(n, Ordering::Relaxed);
    Ok(())
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    NoBus,
    Bus,
    Raw,
}

fn reader(stream: &mut TcpStream, id: u64, tx: SyncSender<Out>, ready: &AtomicU8, shared: &Shared) {
    let mut framer = Framer::default();
    let mut state = State::NoBus;
    let mut buf = [0u8; READ_CHUNK_BYTES];
    let counters = &shared.counters;
    loop {
        let n = match stream.read(&mut buf) {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        let mut replies: Vec<Out> = Vec::new();
        let mut quit = false;
        framer.feed(&buf[..n], |e| {
            let cmd = match e {
                Element::Garbage => {
                    counters.malformed.fetch_add(1, Ordering::Relaxed);
                    return;
                }
                Element::Command(s) => parse_command(&s),
            };
            match (state, cmd) {
                (State::NoBus, Command::Open(_)) => {
                    state = State::Bus;
                    counters.commands.fetch_add(1, Ordering::Relaxed);
                    replies.push(Out::Text("< ok >".into()));
                }
                (State::Bus, Command::RawMode) => {
                    state = State::Raw;
                    counters.commands.fetch_add(1, Ordering::Relaxed);
                    replies.push(Out::EnterRaw);
                }
                (State::Raw, Command::Send(frame)) => {
                    counters.commands.fetch_add(1, Ordering::Relaxed);
                    counters.frames_in.fetch_add(1, Ordering::Relaxed);
                    let now = shared.time();
                    if shared.cfg.echo {
                        replies.push(Out::Frame(frame, now));
                    }
                    // The hub: every other client gets it at once; the simulation's
                    // devices get it through the bus.
                    shared.broadcast(&frame, now, Some(id));
                    if shared.inbound.send(Inbound { client: id, frame }).is_err() {
                        quit = true;
                    }
                }
                (_, Command::Echo) => {
                    counters.commands.fetch_add(1, Ordering::Relaxed);
                    replies.push(Out::Text("< echo >".into()));
                }
                (_, Command::Stats) => {
                    counters.commands.fetch_add(1, Ordering::Relaxed);
                    replies.push(Out::Text(stats_reply(shared)));
                }
                (_, Command::Reset) => {
                    counters.commands.fetch_add(1, Ordering::Relaxed);
                    shared.reset_requests.fetch_add(1, Ordering::AcqRel);
                    replies.push(Out::Text("< ok >".into()));
                }
                (_, Command::BadSend) | (State::NoBus | State::Bus, Command::Send(_)) => {
                    // socketcand ignores a malformed send (it only logs it).
                    counters.malformed.fetch_add(1, Ordering::Relaxed);
                }
                _ => {
                    counters.malformed.fetch_add(1, Ordering::Relaxed);
                    replies.push(Out::Text("< error unknown command >".into()));
                }
            }
        });
        for r in replies {
            let enter_raw = matches!(r, Out::EnterRaw);
            if enter_raw {
                // From now on bus frames are queued for this client. Those that land
                // before the `< ok >` are dropped by the writer; those after it wait out
                // the quiet time. So every frame broadcast after the client has seen the
                // `< ok >` reaches it.
                ready.store(ACCEPTING, Ordering::Release);
            }
            // Replies and echoes must not be lost: block on this client's own queue.
            if tx.send(r).is_err() {
                return;
            }
            if enter_raw {
                ready.store(RAW, Ordering::Release);
            }
        }
        if quit {
            return;
        }
    }
}

fn stats_reply(shared: &Shared) -> String {
    let s = stats_of(shared);
    let mut out = String::from("< stats");
    let _ = write!(
        out,
        " connections={} clients={} commands={} malformed={} frames_in={} frames_out={} frames_dropped={}",
        s.connections, s.clients, s.commands, s.malformed, s.frames_in, s.frames_out, s.frames_dropped
    );
    let sim = shared.sim_stats.lock().unwrap_or_else(|e| e.into_inner());
    if !sim.is_empty() {
        out.push(' ');
        out.push_str(&sim);
    }
    out.push_str(" >");
    out
}
