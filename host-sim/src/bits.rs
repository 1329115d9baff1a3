//! The bit stream of a classical CAN frame on the wire: CRC-15, bit stuffing and the
//! exact number of bits a frame occupies, for bus-load accounting.
//!
//! A frame is `SOF, arbitration, control, data, CRC` (all bit-stuffed: after five equal
//! bits the transmitter inserts one of the opposite level, which itself counts towards the
//! next run), then the unstuffed `CRC delimiter, ACK slot, ACK delimiter, EOF (7)` and the
//! 3-bit intermission. Unstuffed, that is `47 + 8 DLC` bits for a standard data frame and
//! `67 + 8 DLC` for an extended one; [`frame_bits`] adds the real stuff bits.

use biped_firmware::protocol::CanFrame;

/// Bits after the CRC sequence that are never stuffed: CRC delimiter, ACK slot, ACK
/// delimiter, 7 EOF bits, 3 intermission bits.
pub const TAIL_BITS: u32 = 13;

/// A frame's bits from SOF to the end of the CRC sequence, before stuffing, MSB first
/// (1 = recessive). At most 118 bits (extended, 8 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BitStream {
    /// The bits, the first (SOF) in bit `len - 1`.
    word: u128,
    len: u32,
}

impl BitStream {
    fn new() -> Self {
        BitStream { word: 0, len: 0 }
    }

    fn push(&mut self, value: u32, width: u32) {
        let mask = (1u128 << width) - 1;
        self.word = (self.word << width) | (u128::from(value) & mask);
        self.len += width;
    }

    /// Number of bits.
    pub fn len(&self) -> u32 {
        self.len
    }

    /// No bits.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The bits, SOF first.
    pub fn bits(&self) -> Vec<bool> {
        (0..self.len)
            .rev()
            .map(|i| (self.word >> i) & 1 == 1)
            .collect()
    }

    /// CRC-15 of the stream so far, a byte at a time from a table.
    fn crc(&self) -> u16 {
        // From a zero register, leading zero bits leave the CRC at zero: pad the stream in
        // front to whole bytes (the word holds zeros above `len`) and go a byte at a time.
        let mut crc: u16 = 0;
        let mut i = self.len.div_ceil(8) * 8;
        while i >= 8 {
            i -= 8;
            let byte = ((self.word >> i) & 0xFF) as u16;
            let idx = ((crc >> 7) ^ byte) & 0xFF;
            crc = ((crc << 8) ^ CRC15_TABLE[idx as usize]) & 0x7FFF;
        }
        crc
    }

    /// Number of stuff bits the transmitter inserts into this stream: the leading
    /// `len % 8` bits in one table lookup, then a byte at a time through a state table.
    pub fn stuff_bits(&self) -> u32 {
        // The stream starts from no run at all: its first `len % 8` bits in one lookup.
        let lead = self.len % 8;
        let head = ((self.word >> (self.len - lead)) & 0x7F) as usize;
        let e = LEAD_TABLE[lead as usize][head];
        let mut state = e >> 4;
        let mut stuffed = u32::from(e & 0x0F);
        let mut i = self.len - lead;
        while i >= 8 {
            i -= 8;
            let byte = ((self.word >> i) & 0xFF) as usize;
            let e = STUFF_TABLE[usize::from(state)][byte];
            state = e >> 4;
            stuffed += u32::from(e & 0x0F);
        }
        stuffed
    }
}

/// The stuffing state after one more bit `b`, and whether a stuff bit followed it. A
/// state is `level * 5 + count` (`count` 1..=4 equal bits of `level` last sent), 0 at
/// the start.
const fn stuff_step(state: u8, b: u8) -> (u8, u8) {
    let (level, count) = if state == 0 {
        (2, 0)
    } else {
        (state / 5, state % 5)
    };
    let count = if b == level { count + 1 } else { 1 };
    if count == 5 {
        // A stuff bit of the other level: it starts a run of one.
        ((1 - b) * 5 + 1, 1)
    } else {
        (b * 5 + count, 0)
    }
}

/// For each state and input byte (MSB first): `new_state << 4 | stuff_bits`.
const STUFF_TABLE: [[u8; 256]; 10] = {
    let mut t = [[0u8; 256]; 10];
    let mut s = 0;
    while s < 10 {
        let mut byte = 0;
        while byte < 256 {
            let mut state = s as u8;
            let mut n = 0u8;
            let mut k = 8;
            while k > 0 {
                k -= 1;
                let (ns, stuff) = stuff_step(state, ((byte >> k) & 1) as u8);
                state = ns;
                n += stuff;
            }
            t[s][byte] = (state << 4) | n;
            byte += 1;
        }
        s += 1;
    }
    t
};

/// CRC-15/CAN, a byte at a time: the register after shifting `i << 7` through 8 steps.
/// [`STUFF_TABLE`] for the first `lead` (0..=7) bits of a stream, from the state of no
/// run (0): `LEAD_TABLE[lead][bits]`, the bits right-aligned.
const LEAD_TABLE: [[u8; 128]; 8] = {
    let mut t = [[0u8; 128]; 8];
    let mut lead = 0;
    while lead < 8 {
        let mut bits = 0;
        while bits < 128 {
            let mut state = 0u8;
            let mut n = 0u8;
            let mut k = lead;
            while k > 0 {
                k -= 1;
                let (ns, stuff) = stuff_step(state, ((bits >> k) & 1) as u8);
                state = ns;
                n += stuff;
            }
            t[lead][bits] = (state << 4) | n;
            bits += 1;
        }
        lead += 1;
    }
    t
};

/// [`STUFF_TABLE`] flat, for [`crc_and_stuff_bits`]: `STUFF_ROWS[state << 8 | byte]` is
/// `stuff_bits << 12 | new_state << 8`.
const STUFF_ROWS: [u16; 10 * 256] = {
    let mut t = [0u16; 10 * 256];
    let mut i = 0;
    while i < 10 * 256 {
        let e = STUFF_TABLE[i >> 8][i & 0xFF] as u16;
        t[i] = (e & 0x0F) << 12 | (e >> 4) << 8;
        i += 1;
    }
    t
};

/// The stuff bits of the last 7 bits of a stream from each state: `TAIL_TABLE[state][bits]`.
const TAIL_TABLE: [[u8; 128]; 10] = {
    let mut t = [[0u8; 128]; 10];
    let mut s = 0;
    while s < 10 {
        let mut bits = 0;
        while bits < 128 {
            let mut state = s as u8;
            let mut n = 0u8;
            let mut k = 7;
            while k > 0 {
                k -= 1;
                let (ns, stuff) = stuff_step(state, ((bits >> k) & 1) as u8);
                state = ns;
                n += stuff;
            }
            t[s][bits] = n;
            bits += 1;
        }
        s += 1;
    }
    t
};

const CRC15_TABLE: [u16; 256] = {
    let mut t = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 7;
        let mut k = 0;
        while k < 8 {
            let top = crc & 0x4000 != 0;
            crc = (crc << 1) & 0x7FFF;
            if top {
                crc ^= 0x4599;
            }
            k += 1;
        }
        t[i] = crc;
        i += 1;
    }
    t
};

/// CRC-15/CAN (polynomial 0x4599, initial value 0) of a bit sequence.
pub fn crc15(bits: &[bool]) -> u16 {
    let mut crc: u16 = 0;
    for &b in bits {
        let next = b ^ ((crc >> 14) & 1 == 1);
        crc = (crc << 1) & 0x7FFF;
        if next {
            crc ^= 0x4599;
        }
    }
    crc
}

/// Stuff bits inserted into `bits` (one after every run of five equal bits, the stuff
/// bit starting the next run).
pub fn count_stuff_bits(bits: &[bool]) -> u32 {
    let mut stuffed = 0;
    let mut run = 0;
    let mut last = None;
    for &b in bits {
        if Some(b) == last {
            run += 1;
        } else {
            last = Some(b);
            run = 1;
        }
        if run == 5 {
            stuffed += 1;
            // The stuff bit has the opposite level and begins a new run.
            last = Some(!b);
            run = 1;
        }
    }
    stuffed
}

/// The stuffed part of a frame (SOF through CRC) as sent on the wire, before stuffing.
/// Error frames are not transmitted as data: they get the stream of an empty standard
/// frame with identifier 0 (they only matter for accounting, see [`frame_bits`]).
pub fn bit_stream(frame: &CanFrame) -> BitStream {
    let mut s = BitStream::new();
    let rtr = u32::from(frame.is_remote() && !frame.is_error());
    let dlc = u32::from(frame.len());
    s.push(0, 1); // SOF, dominant
    if frame.is_extended() && !frame.is_error() {
        let id = frame.can_id() & biped_firmware::protocol::frame::CAN_EFF_MASK;
        s.push(id >> 18, 11); // base identifier
        s.push(1, 1); // SRR, recessive
        s.push(1, 1); // IDE, recessive: extended
        s.push(id & 0x3FFFF, 18); // identifier extension
        s.push(rtr, 1);
        s.push(0, 2); // r1, r0
    } else {
        let id = if frame.is_error() {
            0
        } else {
            frame.can_id() & biped_firmware::protocol::frame::CAN_SFF_MASK
        };
        s.push(id, 11);
        s.push(rtr, 1);
        s.push(0, 1); // IDE, dominant: standard
        s.push(0, 1); // r0
    }
    s.push(dlc, 4);
    if rtr == 0 && !frame.is_error() {
        for &byte in frame.data() {
            s.push(u32::from(byte), 8);
        }
    }
    let crc = s.crc();
    s.push(u32::from(crc), 15);
    s
}

/// A data or remote frame's CRC-15 and stuff bits, as [`bit_stream`]'s
/// `BitStream::crc`/`BitStream::stuff_bits` give them, without building the stream: the
/// header (SOF to DLC, 19 or 39 bits) in a `u64`, padded in front with zeros to whole
/// bytes so that the data bytes stay whole bytes for the CRC's table (leading zeros leave
/// the register at zero); the stuffing takes the header's first `19 % 8` or `39 % 8`
/// bits in one lookup, then whole bytes, and the CRC's last 7 bits in one more.
/// `frame_bits` is 8 % of a sweep's loop through `bit_stream` (the `u128` shifts).
fn crc_and_stuff_bits(frame: &CanFrame) -> (u16, u32) {
    let remote = frame.is_remote();
    let rtr = u64::from(remote);
    let dlc = u64::from(frame.len());
    let (head, head_len) = if frame.is_extended() {
        let id = u64::from(frame.can_id() & biped_firmware::protocol::frame::CAN_EFF_MASK);
        // SOF 0, base identifier, SRR 1, IDE 1, extension, RTR, r1 r0 0, DLC.
        let h = (id >> 18) << 27 | 1 << 26 | 1 << 25 | (id & 0x3FFFF) << 7 | rtr << 6 | dlc;
        (h, 39u32)
    } else {
        let id = u64::from(frame.can_id() & biped_firmware::protocol::frame::CAN_SFF_MASK);
        // SOF 0, identifier, RTR, IDE 0, r0 0, DLC.
        (id << 7 | rtr << 6 | dlc, 19u32)
    };
    let data: &[u8] = if remote { &[] } else { frame.data() };

    // The CRC from a zero register is linear in the message: each byte's share is a table
    // entry by its distance from the end, all looked up at once instead of one after the
    // other through the register.
    let head_bytes = head_len.div_ceil(8) as usize;
    let mut from_end = head_bytes + data.len();
    let mut crc: u16 = 0;
    for k in (0..head_bytes).rev() {
        from_end -= 1;
        crc ^= CRC15_BY_POSITION[from_end][((head >> (8 * k)) & 0xFF) as usize];
    }
    for &b in data {
        from_end -= 1;
        crc ^= CRC15_BY_POSITION[from_end][usize::from(b)];
    }

    let lead = head_len % 8;
    let e = LEAD_TABLE[lead as usize][((head >> (head_len - lead)) & 0x7F) as usize];
    let mut stuffed = u32::from(e & 0x0F);
    // The state as its row's offset in the flat table: the next index is one OR away.
    let mut row = usize::from(e >> 4) << 8;
    let mut byte = |row: &mut usize, b: u8| {
        let e = STUFF_ROWS[*row | usize::from(b)];
        *row = usize::from(e & 0x0F00);
        stuffed += u32::from(e >> 12);
    };
    let mut i = head_len - lead;
    while i >= 8 {
        i -= 8;
        byte(&mut row, ((head >> i) & 0xFF) as u8);
    }
    for &b in data {
        byte(&mut row, b);
    }
    byte(&mut row, (crc >> 7) as u8);
    stuffed += u32::from(TAIL_TABLE[row >> 8][usize::from(crc & 0x7F)]);
    (crc, stuffed)
}

/// The most bytes [`crc_and_stuff_bits`] runs the CRC over: an extended header (5) and
/// 8 data bytes.
const CRC_MAX_BYTES: usize = 13;

/// `CRC15_BY_POSITION[j][b]`: the CRC-15 of byte `b` followed by `j` zero bytes, from a
/// zero register; the CRC of a message is the XOR of its bytes' entries.
const CRC15_BY_POSITION: [[u16; 256]; CRC_MAX_BYTES] = {
    let mut t = [[0u16; 256]; CRC_MAX_BYTES];
    let mut b = 0;
    while b < 256 {
        t[0][b] = CRC15_TABLE[b];
        let mut j = 1;
        while j < CRC_MAX_BYTES {
            let c = t[j - 1][b];
            t[j][b] = ((c << 8) ^ CRC15_TABLE[((c >> 7) & 0xFF) as usize]) & 0x7FFF;
            j += 1;
        }
        b += 1;
    }
    t
};

/// Unstuffed bits of a frame including the intermission: `47 + 8 DLC` (standard) or
/// `67 + 8 DLC` (extended); remote frames carry no data bits.
pub fn nominal_bits(frame: &CanFrame) -> u32 {
    let base = if frame.is_extended() && !frame.is_error() {
        67
    } else {
        47
    };
    let data = if frame.is_remote() || frame.is_error() {
        0
    } else {
        8 * u32::from(frame.len())
    };
    base + data
}

/// Bus time of a frame in bits: nominal bits plus the stuff bits of its real bit stream.
/// An error frame (a SocketCAN status report, not a frame on the wire) is counted as an
/// error flag plus delimiter plus intermission, 6 + 8 + 3 bits.
pub fn frame_bits(frame: &CanFrame) -> u32 {
    if frame.is_error() {
        return 17;
    }
    nominal_bits(frame) + crc_and_stuff_bits(frame).1
}

/// The worst-case stuff bits for a frame of this format and length, `floor((n - 1) / 4)`
/// over the `n` stuffed bits.
pub fn worst_case_stuff_bits(frame: &CanFrame) -> u32 {
    let n = nominal_bits(frame) - TAIL_BITS;
    (n - 1) / 4
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_of_known_frame() {
        // Standard id 0x000, DLC 0: the first 19 bits are all dominant, so the CRC is 0
        // and the stuffed region is 34 zeros: a stuff bit after every 5, 6 in all.
        let f = CanFrame::standard(0, &[]).unwrap();
        let s = bit_stream(&f);
        assert_eq!(s.len(), 34);
        assert_eq!(crc15(&s.bits()[..19]), 0);
        assert_eq!(count_stuff_bits(&s.bits()), s.stuff_bits());
        assert_eq!(s.stuff_bits(), 6);
        assert_eq!(frame_bits(&f), 47 + 6);
        // The worst case: each stuff bit starts the next run of five.
        let mut worst = vec![false; 5];
        for i in 0..7 {
            worst.extend([i % 2 == 0; 4]);
        }
        assert_eq!(count_stuff_bits(&worst), 8);
    }

    #[test]
    fn stuffing_counts_the_stuff_bit_in_the_next_run() {
        // 00000 -> stuff 1; then 1111 after the stuff bit makes a run of five ones.
        let bits = [
            false, false, false, false, false, true, true, true, true, false,
        ];
        assert_eq!(count_stuff_bits(&bits), 2);
        let alternating: Vec<bool> = (0..100).map(|i| i % 2 == 0).collect();
        assert_eq!(count_stuff_bits(&alternating), 0);
    }

    #[test]
    fn crc_matches_reference_vector() {
        // CRC-15/CAN check value for the ASCII string "123456789" is 0x059E.
        let mut bits = Vec::new();
        for byte in b"123456789" {
            for i in (0..8).rev() {
                bits.push((byte >> i) & 1 == 1);
            }
        }
        assert_eq!(crc15(&bits), 0x059E);
    }

    #[test]
    fn fast_paths_match_the_bitwise_definitions() {
        let mut x = 0x1234_5678_9ABC_DEF0u64;
        for n in 0..3000u32 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let len = (n % 9) as usize;
            let data = x.to_le_bytes();
            let f = if n % 3 == 0 {
                CanFrame::extended((x >> 35) as u32 & 0x1FFF_FFFF, &data[..len]).unwrap()
            } else {
                CanFrame::standard((x >> 53) as u16 & 0x7FF, &data[..len]).unwrap()
            };
            let s = bit_stream(&f);
            let bits = s.bits();
            let k = bits.len() - 15;
            let crc = bits[k..].iter().fold(0u16, |c, b| (c << 1) | u16::from(*b));
            assert_eq!(crc15(&bits[..k]), crc, "{f:?}");
            assert_eq!(s.stuff_bits(), count_stuff_bits(&bits), "{f:?}");
        }
        // Long runs, and runs ending exactly on a stuff bit.
        for pattern in [0u64, u64::MAX, 0xF0F0_F0F0_F0F0_F0F0, 0x07C1_F07C_1F07_C1F0] {
            let f = CanFrame::standard(0, &pattern.to_le_bytes()).unwrap();
            let s = bit_stream(&f);
            assert_eq!(s.stuff_bits(), count_stuff_bits(&s.bits()), "{pattern:x}");
        }
    }

    /// `frame_bits`'s own path against `bit_stream` and the bitwise definitions, on every
    /// kind of frame it counts: standard and extended, data (0..=8 bytes) and remote.
    #[test]
    fn frame_bits_without_the_stream_matches_the_bitwise_definitions() {
        let mut x = 0x0DDB_A11C_AFE5_EED5u64;
        let check = |f: CanFrame| {
            let s = bit_stream(&f);
            let bits = s.bits();
            let k = bits.len() - 15;
            let crc = bits[k..].iter().fold(0u16, |c, b| (c << 1) | u16::from(*b));
            assert_eq!(
                crc_and_stuff_bits(&f),
                (crc, count_stuff_bits(&bits)),
                "{f:?}"
            );
            assert_eq!(crc15(&bits[..k]), crc, "{f:?}");
            assert_eq!(frame_bits(&f), nominal_bits(&f) + s.stuff_bits(), "{f:?}");
        };
        for n in 0..20_000u32 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let len = (n % 9) as usize;
            // Runs of equal bits are where stuffing happens: half the frames get data
            // with long runs (each byte 0x00 or 0xFF from x's bits), chosen by a bit of
            // x apart from the kind's `n % 4`, so that both kinds of data frame get both.
            let data = if (x >> 3) & 1 == 0 {
                x.to_le_bytes()
            } else {
                x.to_le_bytes().map(|b| if b & 1 == 0 { 0 } else { 0xFF })
            };
            let id_bits = (x >> 29) as u32;
            check(match n % 4 {
                0 => CanFrame::extended(id_bits & 0x1FFF_FFFF, &data[..len]).unwrap(),
                1 => CanFrame::remote_frame(
                    embedded_can::StandardId::new((id_bits & 0x7FF) as u16).unwrap(),
                    len as u8,
                )
                .unwrap(),
                2 => CanFrame::remote_frame(
                    embedded_can::ExtendedId::new(id_bits & 0x1FFF_FFFF).unwrap(),
                    len as u8,
                )
                .unwrap(),
                _ => CanFrame::standard((id_bits & 0x7FF) as u16, &data[..len]).unwrap(),
            });
        }
        for pattern in [0u64, u64::MAX, 0xF0F0_F0F0_F0F0_F0F0, 0x07C1_F07C_1F07_C1F0] {
            for id in [0, 0x7FF, 0x555] {
                check(CanFrame::standard(id, &pattern.to_le_bytes()).unwrap());
                check(
                    CanFrame::extended(u32::from(id) << 18 | 0x3FFFF, &pattern.to_le_bytes())
                        .unwrap(),
                );
            }
        }
    }

    #[test]
    fn lengths_and_bounds() {
        for len in 0..=8usize {
            let data = [0x55u8; 8];
            let f = CanFrame::standard(0x123, &data[..len]).unwrap();
            let st = bit_stream(&f);
            assert_eq!(st.len(), 34 + 8 * len as u32);
            assert_eq!(count_stuff_bits(&st.bits()), st.stuff_bits());
            let bits = st.bits();
            let n = bits.len();
            assert_eq!(crc15(&bits[..n - 15]), {
                let mut c = 0u16;
                for b in &bits[n - 15..] {
                    c = (c << 1) | u16::from(*b);
                }
                c
            });
            assert!(frame_bits(&f) >= nominal_bits(&f));
            assert!(frame_bits(&f) - nominal_bits(&f) <= worst_case_stuff_bits(&f));
            let e = CanFrame::extended(0x1ABC_DEF0, &data[..len]).unwrap();
            assert_eq!(bit_stream(&e).len(), 54 + 8 * len as u32);
            assert_eq!(nominal_bits(&e), 67 + 8 * len as u32);
        }
        let worst = CanFrame::standard(0, &[0; 8]).unwrap();
        assert_eq!(worst_case_stuff_bits(&worst), 24);
    }
}
