//! A bridge from the simulated bus to a real Linux CAN interface (`can0`, `vcan0`) with
//! the `socketcan` crate (feature `socketcan`): frames the simulation puts on its bus go
//! out on the interface, frames from the interface go onto the simulated bus.

use std::io;

use biped_firmware::protocol::CanFrame;
use socketcan::{CanSocket, EmbeddedFrame, Frame as _, Socket};

/// Most frames taken from the interface in one period ([`Bridge::recv_all`]): a flooded
/// interface cannot stall the simulation, and 256 a millisecond is more than a 1 Mbit/s
/// bus carries (about 20).
pub const MAX_FRAMES_PER_POLL: usize = 256;

/// An open raw CAN socket, non-blocking.
pub struct Bridge {
    sock: CanSocket,
    /// Frames written to the interface.
    pub sent: u64,
    /// Frames read from the interface.
    pub received: u64,
    /// Frames that could not be written (transmit queue full, or not representable).
    pub send_errors: u64,
}

/// The protocol's frame for a `socketcan` frame, through the SocketCAN `struct can_frame`
/// layout that both share.
pub fn from_socketcan(f: &socketcan::CanFrame) -> Option<CanFrame> {
    let mut bytes = [0u8; CanFrame::SIZE];
    bytes[..4].copy_from_slice(&f.id_word().to_ne_bytes());
    let data = f.data();
    let len = match f {
        socketcan::CanFrame::Remote(_) => f.dlc(),
        _ => data.len(),
    };
    bytes[4] = u8::try_from(len).ok()?;
    for (dst, src) in bytes[8..].iter_mut().zip(data) {
        *dst = *src;
    }
    CanFrame::from_bytes(&bytes).ok()
}

/// The `socketcan` frame for a protocol frame; `None` for error frames (status reports
/// that are not written to a bus).
pub fn to_socketcan(f: &CanFrame) -> Option<socketcan::CanFrame> {
    if f.is_error() {
        None
    } else if f.is_remote() {
        socketcan::CanFrame::new_remote(f.id(), usize::from(f.len()))
    } else {
        socketcan::CanFrame::new(f.id(), f.data())
    }
}

impl Bridge {
    /// Opens `iface` (e.g. `vcan0`).
    pub fn open(iface: &str) -> io::Result<Bridge> {
        let sock = CanSocket::open(iface)?;
        sock.set_nonblocking(true)?;
        Ok(Bridge {
            sock,
            sent: 0,
            received: 0,
            send_errors: 0,
        })
    }

    /// Reads every frame waiting on the interface.
    pub fn recv_all(&mut self, out: &mut Vec<CanFrame>) {
        // Bounded, so that a flooded interface cannot stall a period.
        for _ in 0..MAX_FRAMES_PER_POLL {
            match self.sock.read_frame() {
                Ok(f) => {
                    if let Some(f) = from_socketcan(&f) {
                        self.received += 1;
                        out.push(f);
                    }
                }
                Err(_) => break,
            }
        }
    }

    /// Writes a frame (never blocks: a full queue counts a send error).
    pub fn send(&mut self, frame: &CanFrame) {
        match to_socketcan(frame) {
            Some(f) => match self.sock.write_frame(&f) {
                Ok(()) => self.sent += 1,
                Err(_) => self.send_errors += 1,
            },
            None => {
                if !frame.is_error() {
                    self.send_errors += 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversion_round_trips() {
        for f in [
            CanFrame::standard(0x121, &[1, 2, 3, 4, 5]).unwrap(),
            CanFrame::standard(0x7FF, &[]).unwrap(),
            CanFrame::extended(0x1ABC_DEF0, &[9; 8]).unwrap(),
        ] {
            let s = to_socketcan(&f).unwrap();
            assert_eq!(from_socketcan(&s), Some(f));
        }
        assert!(to_socketcan(&CanFrame::error_frame(8, [0; 8]).unwrap()).is_none());
    }
}
