//! Bus time of frames and the bus load of the protocol's schedule (see the table in
//! [`protocol`](super)).
//!
//! A standard (11-bit) data frame with `n` data bytes is 47 + 8n bits nominal: SOF 1,
//! identifier 11, RTR 1, IDE 1, r0 1, DLC 4, data 8n, CRC 15, CRC delimiter 1, ACK 2,
//! EOF 7 and the 3-bit intermission. Bit stuffing applies from SOF to the end of the CRC
//! (34 + 8n bits); in the worst case one stuff bit follows the first 5 equal bits and
//! then every 4 more, floor((34 + 8n - 1) / 4) bits.

use super::signal::MessageSpec;

/// Nominal bit rate of the bus (bit/s).
pub const BITRATE_BPS: u32 = 1_000_000;

/// Whether to count stuff bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Stuffing {
    /// No stuff bits (the frame's nominal length).
    Nominal,
    /// The most stuff bits any payload can cause.
    WorstCase,
}

/// Bits on the wire of a standard data frame with `dlc` data bytes (above 8 counts as 8,
/// as a classical frame never carries more).
pub const fn frame_bits(dlc: u8, stuffing: Stuffing) -> u32 {
    let data_bits = 8 * (if dlc > 8 { 8 } else { dlc }) as u32;
    let nominal = 47 + data_bits;
    match stuffing {
        Stuffing::Nominal => nominal,
        Stuffing::WorstCase => nominal + (34 + data_bits - 1) / 4,
    }
}

/// Time on the wire of a standard data frame (ns) at `bitrate_bps`, rounded up;
/// `u32::MAX` for a zero bit rate.
pub const fn frame_time_ns(dlc: u8, bitrate_bps: u32, stuffing: Stuffing) -> u32 {
    if bitrate_bps == 0 {
        return u32::MAX;
    }
    let ns = (frame_bits(dlc, stuffing) as u64 * 1_000_000_000).div_ceil(bitrate_bps as u64);
    if ns > u32::MAX as u64 {
        u32::MAX
    } else {
        ns as u32
    }
}

/// Bits per second that `messages` put on the bus at their nominal periods.
pub const fn bits_per_second(messages: &[MessageSpec], stuffing: Stuffing) -> u64 {
    let mut total = 0u64;
    let mut rest = messages;
    while let [m, tail @ ..] = rest {
        total += m.frames_per_second() as u64 * frame_bits(m.dlc, stuffing) as u64;
        rest = tail;
    }
    total
}

/// Bus load of `messages` at `bitrate_bps`, in parts per million (1_000_000 = 100 %),
/// rounded up; `u32::MAX` for a zero bit rate.
pub const fn bus_load_ppm(messages: &[MessageSpec], bitrate_bps: u32, stuffing: Stuffing) -> u32 {
    if bitrate_bps == 0 {
        return u32::MAX;
    }
    let ppm = (bits_per_second(messages, stuffing) * 1_000_000).div_ceil(bitrate_bps as u64);
    if ppm > u32::MAX as u64 {
        u32::MAX
    } else {
        ppm as u32
    }
}

/// The protocol's nominal bus load at [`BITRATE_BPS`] (ppm): 571_240, i.e. 57.1 %.
pub const NOMINAL_LOAD_PPM: u32 = bus_load_ppm(super::MESSAGES, BITRATE_BPS, Stuffing::Nominal);

/// The protocol's worst-case-stuffing bus load at [`BITRATE_BPS`] (ppm): 690_800, i.e. 69.1 %.
pub const WORST_CASE_LOAD_PPM: u32 =
    bus_load_ppm(super::MESSAGES, BITRATE_BPS, Stuffing::WorstCase);
