//! The socketcand wire format, with no I/O: [`Framer`] splits a byte stream into
//! `< ... >` elements, [`parse_command`] reads a client's command, [`format_frame`]
//! renders a frame as the server sends it. The server ([`super::Server`]) moves these
//! over TCP; anything else speaking socketcand (a test, a client) can use them alone.

use std::fmt::Write as _;

use biped_firmware::protocol::frame::{CAN_EFF_MASK, CAN_SFF_MASK};
use biped_firmware::protocol::CanFrame;

/// Longest command accepted (bytes between `<` and `>`); longer input is discarded.
pub const MAX_COMMAND_LEN: usize = 256;

/// Formats `t` (s) as socketcand's `SECS.USECS`.
pub fn write_time(out: &mut String, t: f64) {
    let us = if t.is_finite() && t > 0.0 {
        (t * 1e6).round() as u64
    } else {
        0
    };
    let _ = write!(out, "{}.{:06}", us / 1_000_000, us % 1_000_000);
}

/// Appends the socketcand rendering of a frame (nothing for a remote frame, which
/// socketcand does not forward either).
pub fn format_frame(out: &mut String, frame: &CanFrame, t: f64) {
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    if frame.is_error() {
        let class = frame.can_id() & CAN_EFF_MASK;
        let _ = write!(out, "< error {class:03X} ");
        write_time(out, t);
        out.push_str(" >");
        return;
    }
    if frame.is_remote() {
        return;
    }
    if frame.is_extended() {
        let _ = write!(out, "< frame {:08X} ", frame.can_id() & CAN_EFF_MASK);
    } else {
        let _ = write!(out, "< frame {:03X} ", frame.can_id() & CAN_SFF_MASK);
    }
    write_time(out, t);
    out.push(' ');
    for b in frame.data() {
        out.push(HEX[usize::from(b >> 4)] as char);
        out.push(HEX[usize::from(b & 15)] as char);
    }
    out.push_str(" >");
}

/// A parsed client command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Command {
    /// `< open CH >`.
    Open(String),
    /// `< rawmode >`.
    RawMode,
    /// `< send ... >`, well formed.
    Send(CanFrame),
    /// `< echo >`.
    Echo,
    /// `< stats >` (extension).
    Stats,
    /// `< reset >` (extension): the robot back in its initial standing state.
    Reset,
    /// `< send ... >` with a syntax error.
    BadSend,
    /// Anything else.
    Unknown,
}

fn parse_hex_u32(s: &str) -> Option<u32> {
    if s.is_empty() || s.len() > 8 || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    u32::from_str_radix(s, 16).ok()
}

/// Parses the text between `<` and `>`.
pub fn parse_command(body: &str) -> Command {
    let mut words = body.split_ascii_whitespace();
    match words.next() {
        Some("open") => match (words.next(), words.next()) {
            (Some(ch), None) => Command::Open(ch.to_string()),
            _ => Command::Unknown,
        },
        Some("rawmode") if words.next().is_none() => Command::RawMode,
        Some("echo") if words.next().is_none() => Command::Echo,
        Some("stats") if words.next().is_none() => Command::Stats,
        Some("reset") if words.next().is_none() => Command::Reset,
        Some("send") => parse_send(words).map_or(Command::BadSend, Command::Send),
        _ => Command::Unknown,
    }
}

fn parse_send<'a>(mut words: impl Iterator<Item = &'a str>) -> Option<CanFrame> {
    let id_str = words.next()?;
    let id = parse_hex_u32(id_str)?;
    let len_str = words.next()?;
    if len_str.is_empty() || len_str.len() > 2 || !len_str.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let len: usize = len_str.parse().ok()?;
    if len > 8 {
        return None;
    }
    let mut data = [0u8; 8];
    let mut n = 0;
    for w in words {
        if n >= len || w.len() > 2 {
            return None;
        }
        data[n] = u8::try_from(parse_hex_u32(w)?).ok()?;
        n += 1;
    }
    if n != len {
        return None;
    }
    if id_str.len() == 8 {
        CanFrame::extended(id, &data[..len]).ok()
    } else if id <= CAN_SFF_MASK {
        CanFrame::standard(id as u16, &data[..len]).ok()
    } else {
        None
    }
}

/// Splits a byte stream into `< ... >` elements, skipping what lies between them.
#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    in_element: bool,
    overflow: bool,
}

/// One element of the stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Element {
    /// The text between `<` and `>`.
    Command(String),
    /// Bytes that were not a well-formed element (stray, too long, not ASCII).
    Garbage,
}

impl Framer {
    /// Feeds bytes; calls `f` for every element completed.
    pub fn feed(&mut self, bytes: &[u8], mut f: impl FnMut(Element)) {
        for &b in bytes {
            if !self.in_element {
                match b {
                    b'<' => {
                        self.in_element = true;
                        self.overflow = false;
                        self.buf.clear();
                    }
                    b' ' | b'\t' | b'\r' | b'\n' => {}
                    _ => f(Element::Garbage),
                }
                continue;
            }
            match b {
                b'>' => {
                    self.in_element = false;
                    if self.overflow {
                        f(Element::Garbage);
                    } else {
                        match std::str::from_utf8(&self.buf) {
                            Ok(s) if s.is_ascii() => f(Element::Command(s.to_string())),
                            _ => f(Element::Garbage),
                        }
                    }
                    self.buf.clear();
                }
                b'<' => {
                    // An element inside an element: the first was broken; restart.
                    f(Element::Garbage);
                    self.overflow = false;
                    self.buf.clear();
                }
                _ => {
                    if self.buf.len() < MAX_COMMAND_LEN {
                        self.buf.push(b);
                    } else {
                        self.overflow = true;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_render_as_socketcand_does() {
        let mut s = String::new();
        let f = CanFrame::standard(0x123, &[0xDE, 0xAD, 0x01]).unwrap();
        format_frame(&mut s, &f, 1.5);
        assert_eq!(s, "< frame 123 1.500000 DEAD01 >");
        s.clear();
        format_frame(&mut s, &CanFrame::standard(0x123, &[]).unwrap(), 1.0);
        assert_eq!(s, "< frame 123 1.000000  >");
        s.clear();
        format_frame(
            &mut s,
            &CanFrame::extended(0x1ABCDEF, &[1]).unwrap(),
            0.000001,
        );
        assert_eq!(s, "< frame 01ABCDEF 0.000001 01 >");
        s.clear();
        let e = CanFrame::error_frame(0x8, [0; 8]).unwrap();
        format_frame(&mut s, &e, 2.25);
        assert_eq!(s, "< error 008 2.250000 >");
    }

    #[test]
    fn send_commands_parse_like_socketcand() {
        // python-can writes bytes without zero padding and the length in hex.
        let f = parse_command("send 100 8 0 ff a 1 2 3 4 5 ");
        assert_eq!(
            f,
            Command::Send(CanFrame::standard(0x100, &[0, 0xFF, 0xA, 1, 2, 3, 4, 5]).unwrap())
        );
        assert_eq!(
            parse_command("send 0000ABCD 0 "),
            Command::Send(CanFrame::extended(0xABCD, &[]).unwrap())
        );
        assert_eq!(
            parse_command("send 7FF 0"),
            Command::Send(CanFrame::standard(0x7FF, &[]).unwrap())
        );
        for bad in [
            "send",
            "send 800 0",
            "send 123 9 1 2 3 4 5 6 7 8 9",
            "send 123 2 1",
            "send 123 1 1 2",
            "send 123 1 100",
            "send xyz 0",
            "send 123 a 1",
            "send 3FFFFFFF 0",
        ] {
            assert_eq!(parse_command(bad), Command::BadSend, "{bad}");
        }
        assert_eq!(parse_command("open can0"), Command::Open("can0".into()));
        assert_eq!(parse_command(" reset "), Command::Reset);
        assert_eq!(parse_command("reset now"), Command::Unknown);
        assert_eq!(parse_command("bcmmode"), Command::Unknown);
        assert_eq!(parse_command(""), Command::Unknown);
    }

    #[test]
    fn framer_resyncs_after_garbage() {
        let mut fr = Framer::default();
        let mut got = Vec::new();
        fr.feed(b"xx< hi >< op", |e| got.push(e));
        fr.feed(b"en can0 ><", |e| got.push(e));
        fr.feed(&[b'a'; 300], |e| got.push(e));
        fr.feed(b">< echo >\xff< \xfe >", |e| got.push(e));
        assert_eq!(
            got,
            [
                Element::Garbage,
                Element::Garbage,
                Element::Command(" hi ".into()),
                Element::Command(" open can0 ".into()),
                Element::Garbage,
                Element::Command(" echo ".into()),
                Element::Garbage,
                Element::Garbage,
            ]
        );
    }
}
