//! Bit fields in a CAN payload, numbered as in a DBC `@1` (Intel, little-endian) signal:
//! bit `n` is bit `n % 8` of byte `n / 8`, and a field's start is its least significant bit.
//!
//! A message's `parse` and `emit` load the payload word once ([`load_word`]), take every
//! field from it or put every field into it ([`field_unsigned`], [`field_signed`],
//! [`with_field`]) and store it once ([`store_word`]); a packet's single-field accessor
//! does the same for its one field, one load (and store) per call.
//!
//! Every function here is total. A classical CAN payload is at most 8 bytes, so only the
//! first 64 bits exist: bits past the end of the slice (or past bit 63) read as zero and
//! are never written, and widths are capped at 64.

/// The first 8 bytes as a little-endian word; missing bytes read as zero.
#[inline]
pub(crate) fn load_word(data: &[u8]) -> u64 {
    // One fixed-size copy per payload length (a classical payload has 0..=8 bytes), so
    // that no length is a variable-length `memcpy` call.
    match data.len() {
        0 => 0,
        1 => load_prefix::<1>(data),
        2 => load_prefix::<2>(data),
        3 => load_prefix::<3>(data),
        4 => load_prefix::<4>(data),
        5 => load_prefix::<5>(data),
        6 => load_prefix::<6>(data),
        7 => load_prefix::<7>(data),
        _ => load_prefix::<8>(data),
    }
}

/// The first `N` (at most 8) bytes of `data` as the low bytes of a little-endian word,
/// the rest zero; 0 if `data` is shorter than `N`.
#[inline(always)]
fn load_prefix<const N: usize>(data: &[u8]) -> u64 {
    let mut bytes = [0u8; 8];
    if let (Some(dst), Some(src)) = (bytes.first_chunk_mut::<N>(), data.first_chunk::<N>()) {
        *dst = *src;
    }
    u64::from_le_bytes(bytes)
}

/// Writes `word`, little-endian, over the first 8 bytes of `data` (fewer if `data` is
/// shorter: the bits past its end do not exist on the wire and are dropped).
#[inline]
pub(crate) fn store_word(data: &mut [u8], word: u64) {
    match data.len() {
        0 => {}
        1 => store_prefix::<1>(data, word),
        2 => store_prefix::<2>(data, word),
        3 => store_prefix::<3>(data, word),
        4 => store_prefix::<4>(data, word),
        5 => store_prefix::<5>(data, word),
        6 => store_prefix::<6>(data, word),
        7 => store_prefix::<7>(data, word),
        _ => store_prefix::<8>(data, word),
    }
}

/// Writes the low `N` (at most 8) bytes of `word`, little-endian, over the first `N`
/// bytes of `data`; nothing if `data` is shorter than `N`.
#[inline(always)]
fn store_prefix<const N: usize>(data: &mut [u8], word: u64) {
    let bytes = word.to_le_bytes();
    if let (Some(dst), Some(src)) = (data.first_chunk_mut::<N>(), bytes.first_chunk::<N>()) {
        *dst = *src;
    }
}

const fn low_mask(len: u32) -> u64 {
    if len >= 64 {
        u64::MAX
    } else {
        (1u64 << len) - 1
    }
}

/// The `len`-bit unsigned field of `word` whose least significant bit is bit `start`.
#[inline(always)]
pub(crate) const fn field_unsigned(word: u64, start: u32, len: u32) -> u64 {
    if len == 0 || start >= 64 {
        return 0;
    }
    (word >> start) & low_mask(len)
}

/// The `len`-bit two's-complement field of `word` at `start`, sign-extended.
#[inline(always)]
pub(crate) const fn field_signed(word: u64, start: u32, len: u32) -> i64 {
    let len = if len > 64 { 64 } else { len };
    if len == 0 {
        return 0;
    }
    let raw = field_unsigned(word, start, len);
    // Shift the field's sign bit to bit 63, then shift back arithmetically.
    let spare = 64 - len;
    ((raw << spare) as i64) >> spare
}

/// `word` with the low `len` bits of `value` at `start` and every other bit unchanged.
/// A signed value is passed as its two's-complement bit pattern (`value as u64`).
#[inline(always)]
pub(crate) const fn with_field(word: u64, start: u32, len: u32, value: u64) -> u64 {
    if len == 0 || start >= 64 {
        return word;
    }
    // Bits that would land past bit 63 fall off the shift: they do not exist on the wire.
    let field = low_mask(len) << start;
    (word & !field) | ((value << start) & field)
}

#[cfg(test)]
mod tests {
    use super::*;

    // One field through a payload slice, as a packet accessor reads and writes it.
    fn get_unsigned(data: &[u8], start: u32, len: u32) -> u64 {
        field_unsigned(load_word(data), start, len)
    }

    fn get_signed(data: &[u8], start: u32, len: u32) -> i64 {
        field_signed(load_word(data), start, len)
    }

    fn set(data: &mut [u8], start: u32, len: u32, value: u64) {
        store_word(data, with_field(load_word(data), start, len, value));
    }

    #[test]
    fn intel_numbering() {
        // A 12-bit field at bit 4 spans the high nibble of byte 0 and all of byte 1.
        let mut d = [0u8; 3];
        set(&mut d, 4, 12, 0xABC);
        assert_eq!(d, [0xC0, 0xAB, 0x00]);
        assert_eq!(get_unsigned(&d, 4, 12), 0xABC);
        assert_eq!(get_unsigned(&d, 0, 4), 0);
    }

    #[test]
    fn signed_fields_sign_extend() {
        let mut d = [0u8; 8];
        set(&mut d, 14, 14, (-8191i64) as u64);
        assert_eq!(get_signed(&d, 14, 14), -8191);
        assert_eq!(get_unsigned(&d, 0, 14), 0);
        assert_eq!(get_unsigned(&d, 28, 36), 0);
        set(&mut d, 63, 1, 1);
        assert_eq!(get_signed(&d, 63, 1), -1);
        assert_eq!(get_signed(&d, 0, 64), i64::MIN + (0x2001 << 14));
    }

    #[test]
    fn out_of_range_is_total() {
        let mut short = [0xFFu8; 2];
        assert_eq!(get_unsigned(&short, 8, 16), 0xFF);
        assert_eq!(get_unsigned(&short, 64, 8), 0);
        assert_eq!(get_unsigned(&short, 0, 0), 0);
        assert_eq!(get_signed(&short, 0, 200), 0xFFFF);
        set(&mut short, 12, 16, 0);
        assert_eq!(short, [0xFF, 0x0F]);
        set(&mut short, 100, 8, 0xFF);
        set(&mut short, 0, 0, 0xFF);
        assert_eq!(short, [0xFF, 0x0F]);
        let mut long = [0u8; 10];
        set(&mut long, 60, 8, 0xFF);
        assert_eq!(long, [0, 0, 0, 0, 0, 0, 0, 0xF0, 0, 0]);
        let mut empty: [u8; 0] = [];
        set(&mut empty, 0, 8, 1);
        assert_eq!(get_signed(&empty, 0, 8), 0);
    }

    /// Bit `n` of a payload, by the DBC's definition (bit `n % 8` of byte `n / 8`).
    fn bit(data: &[u8], n: u32) -> u64 {
        data.get((n / 8) as usize)
            .map_or(0, |byte| u64::from(byte >> (n % 8) & 1))
    }

    #[test]
    fn word_fields_match_the_bitwise_definition() {
        // Deterministic pseudo-random payloads, fields and values (a 64-bit LCG).
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            state >> 11
        };
        for _ in 0..20_000 {
            let len_bytes = (next() % 10) as usize;
            let mut data: Vec<u8> = (0..len_bytes).map(|_| next() as u8).collect();
            let (start, len, value) = ((next() % 70) as u32, (next() % 66) as u32, next());
            let word = load_word(&data);
            let expected = (0..len.min(64))
                .filter(|i| start + i < 64)
                .fold(0u64, |acc, i| acc | bit(&data, start + i) << i);
            assert_eq!(field_unsigned(word, start, len), expected);
            let before = data.clone();
            store_word(&mut data, with_field(word, start, len, value));
            for n in 0..(8 * len_bytes as u32) {
                let inside = n >= start && n - start < len.min(64) && n < 64;
                let want = if inside {
                    value >> (n - start) & 1
                } else {
                    bit(&before, n)
                };
                assert_eq!(bit(&data, n), want, "bit {n} of {start}+{len}");
            }
        }
    }
}
