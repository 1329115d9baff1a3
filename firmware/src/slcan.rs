//! CAN over a byte stream in the Lawicel SLCAN protocol (the ASCII dialect of USB-CAN
//! adapters and of python-can's `slcan` interface), so the firmware's [`CanHal`] runs
//! over a UART: to a UART-to-CAN bridge on a robot, or to the host simulator from the
//! emulated MCU (processor-in-the-loop).
//!
//! Lines end in `\r`:
//!
//! | line | meaning |
//! |---|---|
//! | `tIIILDD..` | data frame, 3 hex digits of standard id, DLC digit, 2 hex digits a byte |
//! | `TIIIIIIIILDD..` | data frame, 8 hex digits of extended id |
//! | `rIIIL`, `RIIIIIIIIL` | remote frame |
//! | `O`, `C` | open, close the channel |
//! | `Sn` | bit rate `n` (0 = 10 kbit/s .. 8 = 1 Mbit/s) |
//! | `F` | status flags (answered `Fxx\r`) |
//! | `V`, `N` | version, serial number |
//! | (empty), `z`, `Z` | acknowledgement of a command, of a transmitted frame |
//!
//! A BEL (0x07) answers a command that failed. Both directions use the same [`Decoder`]
//! ([`Decoder::feed`] never panics on any byte) and [`encode_frame`]; what was wrong on
//! the line is counted in [`SlcanCounters`].
//!
//! [`SlcanCan`] is an `embedded_can::nb::Can` over any [`ByteStream`] (a non-blocking
//! byte reader/writer): the client side of the dialect, like python-can.
//!
//! [`CanHal`]: crate::can_hal::CanHal

use embedded_can::{Frame as _, Id};
use heapless::{Deque, Vec};

use crate::protocol::frame::CAN_MAX_DLEN;
use crate::protocol::CanFrame;

/// Longest line this module reads or writes, terminator excluded: `T`, 8 id digits, DLC,
/// 16 data digits (26 bytes), with room for a 4-digit timestamp some adapters append.
pub const MAX_LINE: usize = 30;

/// The acknowledgement of a command.
pub const ACK: u8 = b'\r';
/// The answer to a command that failed (ASCII BEL).
pub const BELL: u8 = 0x07;

/// A non-blocking byte reader and writer: a UART, a USB CDC endpoint, a socket.
pub trait ByteStream {
    /// A fault of the stream itself (not "no byte yet", which is `WouldBlock`).
    type Error: core::fmt::Debug;

    /// The next received byte, or `WouldBlock` if none is waiting.
    fn read_byte(&mut self) -> nb::Result<u8, Self::Error>;

    /// Sends one byte, or `WouldBlock` if the transmitter is full.
    fn write_byte(&mut self, byte: u8) -> nb::Result<(), Self::Error>;
}

/// What was wrong with a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SlcanError {
    /// A line longer than [`MAX_LINE`] (its bytes up to the next `\r` are dropped).
    Overrun,
    /// A frame line of the wrong length, with a non-hex digit, a DLC above 8 or an id out
    /// of range.
    Framing,
    /// A line that starts with no known command letter, or bytes that are not printable
    /// ASCII.
    Garbage,
}

/// One decoded line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Line {
    /// A data or remote frame.
    Frame(CanFrame),
    /// `O`: open the channel.
    Open,
    /// `C`: close the channel.
    Close,
    /// `Sn`: bit rate code `n` (0..=8).
    Bitrate(u8),
    /// `F`: read the status flags.
    Status,
    /// `Fxx`: the status flags an adapter answered.
    StatusFlags(u8),
    /// `V` / `N` (or an adapter's answer to them, which starts with the same letter).
    Version,
    /// An empty line: an acknowledgement.
    Ack,
    /// A BEL: the peer refused the last command.
    Bell,
}

/// What went wrong on the line, cumulative.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SlcanCounters {
    /// Frames decoded.
    pub rx_frames: u32,
    /// Frames encoded and handed to the stream.
    pub tx_frames: u32,
    /// Lines with a framing error ([`SlcanError::Framing`]).
    pub framing_errors: u32,
    /// Lines too long ([`SlcanError::Overrun`]) and frames dropped for a full receive
    /// queue.
    pub overruns: u32,
    /// Lines of garbage ([`SlcanError::Garbage`]).
    pub garbage: u32,
    /// BELs received: the peer refused a command or frame.
    pub bells: u32,
    /// Faults the byte stream reported.
    pub stream_errors: u32,
}

impl SlcanCounters {
    /// Counts a decode error.
    pub fn count(&mut self, error: SlcanError) {
        let c = match error {
            SlcanError::Overrun => &mut self.overruns,
            SlcanError::Framing => &mut self.framing_errors,
            SlcanError::Garbage => &mut self.garbage,
        };
        *c = c.wrapping_add(1);
    }

    /// Every line error: framing errors, overruns and garbage.
    pub fn errors(&self) -> u32 {
        self.framing_errors
            .wrapping_add(self.overruns)
            .wrapping_add(self.garbage)
    }
}

/// Splits a byte stream into lines and decodes them: push bytes in with [`feed`](Self::feed).
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    line: Vec<u8, MAX_LINE>,
    /// The current line overflowed or held a non-printable byte: drop it at its `\r`.
    poisoned: Option<SlcanError>,
}

impl Decoder {
    /// A decoder at the start of a line.
    pub const fn new() -> Self {
        Decoder {
            line: Vec::new(),
            poisoned: None,
        }
    }

    /// Takes one byte; returns the decoded line when `byte` ends one. Never panics.
    pub fn feed(&mut self, byte: u8) -> Option<Result<Line, SlcanError>> {
        match byte {
            ACK | b'\n' if byte == b'\n' && self.line.is_empty() && self.poisoned.is_none() => {
                // A `\n` after `\r` (some tools send `\r\n`): nothing.
                None
            }
            ACK | b'\n' => {
                let result = match self.poisoned.take() {
                    Some(e) => Err(e),
                    None => parse_line(&self.line),
                };
                self.line.clear();
                Some(result)
            }
            BELL if self.line.is_empty() && self.poisoned.is_none() => Some(Ok(Line::Bell)),
            0x20..=0x7E => {
                if self.poisoned.is_none() && self.line.push(byte).is_err() {
                    self.poisoned = Some(SlcanError::Overrun);
                }
                None
            }
            _ => {
                if self.poisoned.is_none() {
                    self.poisoned = Some(SlcanError::Garbage);
                }
                None
            }
        }
    }
}

fn hex_digit(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// The number `digits` spell in hex (at most 8 digits).
fn hex(digits: &[u8]) -> Option<u32> {
    if digits.is_empty() || digits.len() > 8 {
        return None;
    }
    digits.iter().try_fold(0u32, |acc, &c| {
        hex_digit(c).map(|d| (acc << 4) | u32::from(d))
    })
}

/// Decodes one line (without its `\r`).
pub fn parse_line(line: &[u8]) -> Result<Line, SlcanError> {
    let Some((&kind, rest)) = line.split_first() else {
        return Ok(Line::Ack);
    };
    match kind {
        b't' | b'T' | b'r' | b'R' => parse_frame(kind, rest).map(Line::Frame),
        b'O' if rest.is_empty() => Ok(Line::Open),
        b'C' if rest.is_empty() => Ok(Line::Close),
        b'S' => match rest {
            [d @ b'0'..=b'8'] => Ok(Line::Bitrate(d - b'0')),
            _ => Err(SlcanError::Framing),
        },
        b'F' if rest.is_empty() => Ok(Line::Status),
        b'F' => match hex(rest) {
            Some(v) if rest.len() == 2 => Ok(Line::StatusFlags(v as u8)),
            _ => Err(SlcanError::Framing),
        },
        b'V' | b'v' | b'N' => Ok(Line::Version),
        // A Lawicel adapter's acknowledgement of a transmitted `t` / `T` frame.
        b'z' | b'Z' if rest.is_empty() => Ok(Line::Ack),
        _ => Err(SlcanError::Garbage),
    }
}

fn parse_frame(kind: u8, rest: &[u8]) -> Result<CanFrame, SlcanError> {
    let extended = kind.is_ascii_uppercase();
    let remote = kind == b'r' || kind == b'R';
    let id_len = if extended { 8 } else { 3 };
    let (id_digits, rest) = rest.split_at_checked(id_len).ok_or(SlcanError::Framing)?;
    let (&dlc, data) = rest.split_first().ok_or(SlcanError::Framing)?;
    let raw_id = hex(id_digits).ok_or(SlcanError::Framing)?;
    let dlc = hex_digit(dlc).ok_or(SlcanError::Framing)?;
    if usize::from(dlc) > CAN_MAX_DLEN {
        return Err(SlcanError::Framing);
    }
    let id: Id = if extended {
        embedded_can::ExtendedId::new(raw_id)
            .ok_or(SlcanError::Framing)?
            .into()
    } else {
        let id = u16::try_from(raw_id).map_err(|_| SlcanError::Framing)?;
        embedded_can::StandardId::new(id)
            .ok_or(SlcanError::Framing)?
            .into()
    };
    if remote {
        // A timestamp (4 hex digits) may follow.
        if !(data.is_empty() || data.len() == 4) {
            return Err(SlcanError::Framing);
        }
        return CanFrame::remote_frame(id, dlc).map_err(|_| SlcanError::Framing);
    }
    let n = usize::from(dlc) * 2;
    let (payload, tail) = data.split_at_checked(n).ok_or(SlcanError::Framing)?;
    if !(tail.is_empty() || (tail.len() == 4 && hex(tail).is_some())) {
        return Err(SlcanError::Framing);
    }
    let mut bytes = [0u8; CAN_MAX_DLEN];
    for (dst, pair) in bytes.iter_mut().zip(payload.chunks_exact(2)) {
        let [hi, lo] = [pair.first(), pair.get(1)];
        let (Some(hi), Some(lo)) = (
            hi.copied().and_then(hex_digit),
            lo.copied().and_then(hex_digit),
        ) else {
            return Err(SlcanError::Framing);
        };
        *dst = (hi << 4) | lo;
    }
    let data = bytes.get(..usize::from(dlc)).ok_or(SlcanError::Framing)?;
    CanFrame::data_frame(id, data).map_err(|_| SlcanError::Framing)
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

fn hex_char(nibble: u32) -> u8 {
    HEX.get((nibble & 0xF) as usize).copied().unwrap_or(b'0')
}

/// The line of `frame`, `\r` included. `None` for a SocketCAN error frame, which has no
/// SLCAN form.
pub fn encode_frame(frame: &CanFrame) -> Option<Vec<u8, { MAX_LINE + 1 }>> {
    if frame.is_error() {
        return None;
    }
    let mut out: Vec<u8, { MAX_LINE + 1 }> = Vec::new();
    let (kind, id, digits) = match frame.id() {
        Id::Standard(id) => (b't', u32::from(id.as_raw()), 3),
        Id::Extended(id) => (b'T', id.as_raw(), 8),
    };
    let kind = match (frame.is_remote(), kind) {
        (false, k) => k,
        (true, b't') => b'r',
        (true, _) => b'R',
    };
    // Capacity: 1 + 8 + 1 + 16 + 1 = 27 <= MAX_LINE + 1, so no push below can fail.
    let _ = out.push(kind);
    for i in (0..digits).rev() {
        let _ = out.push(hex_char(id >> (4 * i)));
    }
    let _ = out.push(hex_char(u32::from(frame.dlc() as u8)));
    if !frame.is_remote() {
        for &b in frame.data() {
            let _ = out.push(hex_char(u32::from(b >> 4)));
            let _ = out.push(hex_char(u32::from(b)));
        }
    }
    let _ = out.push(ACK);
    Some(out)
}

/// `embedded_can::nb::Can` over a byte stream in SLCAN, as the client of an adapter (or
/// of the simulator's endpoint): [`open`](Self::open) sends `C`, `S8`, `O`; received
/// frames wait in a queue of `RXQ`; a frame being transmitted is held until the stream
/// took all of its bytes.
pub struct SlcanCan<S: ByteStream, const RXQ: usize = 32> {
    stream: S,
    decoder: Decoder,
    rx: Deque<CanFrame, RXQ>,
    tx: Vec<u8, { MAX_LINE + 1 }>,
    tx_sent: usize,
    counters: SlcanCounters,
}

impl<S: ByteStream, const RXQ: usize> SlcanCan<S, RXQ> {
    /// The stream, nothing sent yet.
    pub fn new(stream: S) -> Self {
        SlcanCan {
            stream,
            decoder: Decoder::new(),
            rx: Deque::new(),
            tx: Vec::new(),
            tx_sent: 0,
            counters: SlcanCounters::default(),
        }
    }

    /// Opens the channel at 1 Mbit/s: `C\r S8\r O\r`, each byte retried until the stream
    /// takes it (a stream fault is counted and the rest is still sent).
    pub fn open(&mut self) {
        for &b in b"C\rS8\rO\r" {
            loop {
                match self.stream.write_byte(b) {
                    Ok(()) => break,
                    Err(nb::Error::WouldBlock) => continue,
                    Err(nb::Error::Other(_)) => {
                        self.counters.stream_errors = self.counters.stream_errors.wrapping_add(1);
                        break;
                    }
                }
            }
        }
    }

    /// Line error and traffic counters.
    pub fn counters(&self) -> &SlcanCounters {
        &self.counters
    }

    /// Frames decoded and waiting for [`receive`](embedded_can::nb::Can::receive).
    pub fn rx_len(&self) -> usize {
        self.rx.len()
    }

    /// The stream.
    pub fn stream_mut(&mut self) -> &mut S {
        &mut self.stream
    }

    /// Reads every byte waiting on the stream into the receive queue; returns how many
    /// frames it decoded. A full queue drops the new frame and counts an overrun.
    pub fn pump(&mut self) -> usize {
        let mut frames = 0;
        loop {
            let byte = match self.stream.read_byte() {
                Ok(b) => b,
                Err(nb::Error::WouldBlock) => break,
                Err(nb::Error::Other(_)) => {
                    self.counters.stream_errors = self.counters.stream_errors.wrapping_add(1);
                    break;
                }
            };
            match self.decoder.feed(byte) {
                None => {}
                Some(Ok(Line::Frame(f))) => {
                    self.counters.rx_frames = self.counters.rx_frames.wrapping_add(1);
                    frames += 1;
                    if self.rx.push_back(f).is_err() {
                        self.counters.overruns = self.counters.overruns.wrapping_add(1);
                    }
                }
                Some(Ok(Line::Bell)) => {
                    self.counters.bells = self.counters.bells.wrapping_add(1);
                }
                // Acknowledgements and the adapter's answers: nothing to do.
                Some(Ok(_)) => {}
                Some(Err(e)) => self.counters.count(e),
            }
        }
        frames
    }

    /// Sends what is left of the line being transmitted; `Ok(true)` once all of it went
    /// (the stream took every byte), `Ok(false)` while the stream is full.
    pub fn flush_tx(&mut self) -> Result<bool, embedded_can::ErrorKind> {
        self.drain_tx()
    }

    fn drain_tx(&mut self) -> Result<bool, embedded_can::ErrorKind> {
        while let Some(&b) = self.tx.get(self.tx_sent) {
            match self.stream.write_byte(b) {
                Ok(()) => self.tx_sent += 1,
                Err(nb::Error::WouldBlock) => return Ok(false),
                Err(nb::Error::Other(_)) => {
                    self.counters.stream_errors = self.counters.stream_errors.wrapping_add(1);
                    // The line is broken off: the peer will see a framing error.
                    self.tx.clear();
                    self.tx_sent = 0;
                    return Err(embedded_can::ErrorKind::Other);
                }
            }
        }
        self.tx.clear();
        self.tx_sent = 0;
        Ok(true)
    }
}

impl<S: ByteStream, const RXQ: usize> embedded_can::nb::Can for SlcanCan<S, RXQ> {
    type Frame = CanFrame;
    type Error = embedded_can::ErrorKind;

    /// Queues `frame`'s line and sends as much of it as the stream takes. `WouldBlock`
    /// while an earlier line is still going out; an error frame is refused (`Other`).
    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, Self::Error> {
        if !self.drain_tx()? {
            return Err(nb::Error::WouldBlock);
        }
        let line = encode_frame(frame).ok_or(nb::Error::Other(embedded_can::ErrorKind::Other))?;
        self.tx = line;
        self.tx_sent = 0;
        self.counters.tx_frames = self.counters.tx_frames.wrapping_add(1);
        self.drain_tx()?;
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<CanFrame, Self::Error> {
        if self.rx.is_empty() {
            self.pump();
        }
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

pub mod pil {
    //! The processor-in-the-loop link's own frames, between the host simulator's SLCAN
    //! endpoint and the emulated MCU. Extended identifiers `0x1F1D_xxxx`, which the
    //! robot's bus never uses (its protocol is 11-bit): they travel only on the SLCAN
    //! line, never onto the simulated bus.
    //!
    //! Each control period: the host sends the period's bus frames, then
    //! [`PERIOD_MARK`]; the MCU waits for the mark, sleeps to its own SysTick period
    //! boundary, ticks (its torque command and reports go out as bus frames), then sends
    //! every [`REPORT_EVERY`] ticks its [`ESTIMATE`] and [`LINE_COUNTERS`], and last
    //! [`TICK_MARK`]. The host advances the plant one period per [`TICK_MARK`].

    /// Host to MCU: the period's frames are all sent. Data: period index, `u32` LE.
    pub const PERIOD_MARK: u32 = 0x1F1D_0000;
    /// Host to MCU: the run is over; print the figures and exit.
    pub const END_MARK: u32 = 0x1F1D_0001;
    /// MCU to host, once right after it opened the channel: it is a PIL peer, whose
    /// periods end with [`TICK_MARK`] (not with its `TorqueCommand`). No data.
    pub const HELLO: u32 = 0x1F1D_0102;
    /// MCU to host: the tick is done. Data: instructions of the tick (`u32` LE), then
    /// the period index of the [`PERIOD_MARK`] it answers (`u32` LE): the host ends a
    /// period only with the answer to its own mark, so a late answer cannot shift the
    /// lockstep by a period.
    pub const TICK_MARK: u32 = 0x1F1D_0100;
    /// MCU to host: the MCU's SLCAN counters, `u16` LE each: framing errors, overruns,
    /// garbage lines, stream errors.
    pub const LINE_COUNTERS: u32 = 0x1F1D_0101;
    /// MCU to host, `ESTIMATE + i` for `i` in 0..7: the state estimate's `q[i]` (rad or
    /// m) and `qd[i]` (rad/s or m/s), `f32` LE each.
    pub const ESTIMATE: u32 = 0x1F1D_0200;
    /// Ticks between two estimates and line-counter reports.
    pub const REPORT_EVERY: u32 = 10;

    /// Whether `raw_id` (an extended identifier) belongs to the PIL link.
    pub const fn is_pil(raw_id: u32) -> bool {
        raw_id & 0x1FFF_0000 == 0x1F1D_0000
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_all(bytes: &[u8]) -> std::vec::Vec<Result<Line, SlcanError>> {
        let mut d = Decoder::new();
        bytes.iter().filter_map(|&b| d.feed(b)).collect()
    }

    #[test]
    fn standard_frame_round_trips() {
        let f = CanFrame::standard(0x123, &[0xDE, 0xAD, 0x01]).unwrap();
        let line = encode_frame(&f).unwrap();
        assert_eq!(&line[..], b"t1233DEAD01\r");
        assert_eq!(decode_all(&line), [Ok(Line::Frame(f))]);
    }

    #[test]
    fn extended_and_remote_frames_round_trip() {
        let f = CanFrame::extended(0x1ABC_DEF0, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        let line = encode_frame(&f).unwrap();
        assert_eq!(&line[..], b"T1ABCDEF080102030405060708\r");
        assert_eq!(decode_all(&line), [Ok(Line::Frame(f))]);
        let r = CanFrame::remote_frame(embedded_can::StandardId::new(0x7FF).unwrap(), 2).unwrap();
        let line = encode_frame(&r).unwrap();
        assert_eq!(&line[..], b"r7FF2\r");
        assert_eq!(decode_all(&line), [Ok(Line::Frame(r))]);
        // An extended remote frame (its kind letter once came from byte arithmetic that
        // overflowed in checked builds).
        let r =
            CanFrame::remote_frame(embedded_can::ExtendedId::new(0x1ABC_DEF0).unwrap(), 3).unwrap();
        let line = encode_frame(&r).unwrap();
        assert_eq!(&line[..], b"R1ABCDEF03\r");
        assert_eq!(decode_all(&line), [Ok(Line::Frame(r))]);
    }

    #[test]
    fn commands_and_answers() {
        assert_eq!(
            decode_all(b"O\rC\rS8\rF\rF0A\rV1013\r\r\x07"),
            [
                Ok(Line::Open),
                Ok(Line::Close),
                Ok(Line::Bitrate(8)),
                Ok(Line::Status),
                Ok(Line::StatusFlags(0x0A)),
                Ok(Line::Version),
                Ok(Line::Ack),
                Ok(Line::Bell),
            ]
        );
    }

    #[test]
    fn bad_lines_are_classified() {
        assert_eq!(
            decode_all(b"t12\rt1239\rt800\rT2000000000\rt1231G0\rS9\rX\rt12\x01\r"),
            [
                Err(SlcanError::Framing),
                Err(SlcanError::Framing),
                Err(SlcanError::Framing),
                Err(SlcanError::Framing),
                Err(SlcanError::Framing),
                Err(SlcanError::Framing),
                Err(SlcanError::Garbage),
                Err(SlcanError::Garbage),
            ]
        );
        let mut long = std::vec![b't'; 100];
        long.push(b'\r');
        long.extend_from_slice(b"t0010\r");
        assert_eq!(
            decode_all(&long),
            [
                Err(SlcanError::Overrun),
                Ok(Line::Frame(CanFrame::standard(1, &[]).unwrap()))
            ]
        );
    }
}
