//! f32-only sine and cosine for an FPU without f64 (Cortex-M4F).
//!
//! `x = k * pi/2 + r` with `|r| <= pi/4` (plus a hair), then `sin r`, `cos r` from minimax
//! polynomials and a swap / sign flip by the quadrant `k mod 4`. Both results share one
//! reduction.
//!
//! - Fast path, `|x| < 2^13` (inline, about 60 instructions on an M4F alone, fewer per call
//!   where several are inlined together, as in `TrigTerms::new`, since they share the
//!   constants: one straight line with no branch in the common case): Cody-Waite
//!   reduction with pi/2 split in three f32 constants. The first two have so few
//!   significant bits that `k * PIO2_HI` and `k * PIO2_MID` are exact for `|k| < 2^13`;
//!   `x - k * PIO2_HI` is exact by Sterbenz's lemma and the next difference is exact
//!   because it fits in 24 bits at the common quantum, so `r` gets a single rounding (the
//!   last subtraction, half an ulp of `r`) plus `|k| * 1.7e-15` from the truncation of pi/2.
//! - Slow path, `|x| >= 2^13`, NaN, infinities (out of line, cold, about 120 instructions):
//!   Payne-Hanek reduction in integer arithmetic only. The 24-bit mantissa times a 96-bit
//!   window of 2/pi gives `x * 2/pi mod 4` in 2.62 fixed point, exact to 2^-61, ample even
//!   for the f32 closest to a multiple of pi/2 (16367173 * 2^72, 1.03e-9 quadrants away),
//!   so the result is accurate relative to its size there too.
//! - NaN and infinities give NaN; `|x| < 2^-12` gives `(x, 1)`, correctly rounded (the
//!   Taylor terms are below half an ulp there, so the fast path returns exactly that; only
//!   `sin(-0) = -0` needs a fix-up).
//!
//! Accuracy against the exact sine and cosine of the f32 input, measured over all 2^32
//! inputs: absolute error at most 7.9e-8 (two thirds of an ulp of 1.0; a correctly rounded
//! result may be off by 3e-8). The tests check a dense sample of that.

use super::Trig;

/// f32-only sin/cos: range reduction plus minimax polynomials. No f64, no dependency.
#[derive(Debug, Clone, Copy, Default)]
pub struct Minimax;

impl Trig for Minimax {
    #[inline]
    fn sin_cos(x: f32) -> (f32, f32) {
        sin_cos(x)
    }

    /// On x86-64 the four joint angles side by side in one SSE register (the batch's lane
    /// routine, the scalar bits in every lane) and `alpha` on its own: about 5% off the
    /// scalar forward dynamics. (All five in two registers, three lanes idle, is slower:
    /// packing and unpacking them costs more latency than it saves.) Elsewhere, e.g. a
    /// Cortex-M's one FPU lane, the trait's five scalar calls.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn sin_cos_5(x: [f32; 5]) -> [(f32, f32); 5] {
        let (s, c) = sin_cos_lanes(&[x[1], x[2], x[3], x[4]]);
        let a = sin_cos(x[0]);
        [a, (s[0], c[0]), (s[1], c[1]), (s[2], c[2]), (s[3], c[3])]
    }
}

/// Inputs with `|x|` below this (bit pattern of 2^-12) give `(x, 1.0)`: the Taylor
/// terms `x^3/6` and `x^2/2` are below half an ulp of the result there (tested).
#[cfg(test)]
const TINY_BITS: u32 = 0x3980_0000;
/// Inputs with `|x|` below this (bit pattern of 2^13) take the Cody-Waite path: there
/// `|k| <= 5216 < 2^13`, the bound for the exactness of `k * PIO2_HI` and `k * PIO2_MID`.
const FAST_BITS: u32 = 0x4600_0000;

/// 2/pi rounded to f32.
const FRAC_2_PI: f32 = core::f32::consts::FRAC_2_PI;
/// 1.5 * 2^23: adding and subtracting it rounds an f32 below 2^22 in magnitude to the
/// nearest integer (ties to even), and the sum's low mantissa bits are that integer
/// (two's complement for negative values), which gives the quadrant without a float to
/// int conversion.
const ROUNDER: f32 = 12_582_912.0;
/// pi/2 to 8 significant bits (0x1.92p0): `k * PIO2_HI` is exact for `|k| < 2^16`.
const PIO2_HI: f32 = 1.570_312_5;
/// Next 11 significant bits of pi/2 (0x1.fb4p-12): `k * PIO2_MID` is exact for `|k| < 2^13`.
const PIO2_MID: f32 = 4.837_513e-4;
/// pi/2 - PIO2_HI - PIO2_MID rounded to f32 (0x1.4442d2p-24); the remainder, 1.7e-15, is
/// below 1e-11 for `|k| < 2^13`.
const PIO2_LO: f32 = 7.549_79e-8;

// Minimax coefficients for absolute error on |r| <= pi/4 + 1e-3 (the margin covers k
// being off by one at quadrant boundaries because `x * FRAC_2_PI` rounds; the largest
// fast-path |r| is 0.78609), from a discrete minimax fit (linear programming on 12k
// points), rounded to f32. Evaluation rounding, not these errors, dominates the total.
// sin r = r + r^3 (S1 + S2 r^2 + S3 r^4), polynomial error 1.8e-9.
const S1: f32 = -0.166_666_51; // 0xbe2aaaa0
const S2: f32 = 0.008_331_972; // 0x3c0882d3
const S3: f32 = -1.949_476_3e-4; // 0xb94c6adb

// cos r = 1 - r^2/2 + r^4 (C1 + C2 r^2 + C3 r^4), polynomial error 1e-10.
const C1: f32 = 0.041_666_646; // 0x3d2aaaa5
const C2: f32 = -0.001_388_736; // 0xbab6063f
const C3: f32 = 2.443_753_3e-5; // 0x37ccff34

/// `(sin x, cos x)` for any f32 `x`; NaN and infinities give `(NaN, NaN)`.
#[inline]
pub fn sin_cos(x: f32) -> (f32, f32) {
    let ax = x.to_bits() & 0x7fff_ffff;
    // The fast reduction is computed whatever x is (it cannot fail) and replaced in the
    // rare case: then the common case is one straight line that dominates the code after
    // it, so where several sin_cos are inlined together they share the constants' loads.
    let (mut r, mut q) = reduce_fast(x);
    if ax >= FAST_BITS {
        (r, q) = reduce_large(x);
    }
    let (s, c) = kernel(r, q);
    // Tiny |x| need no path of their own: r = x, k = 0, and the Taylor terms are below
    // half an ulp, so the kernel returns (x, 1) exactly, except that its sum gives +0 for
    // x = -0.
    if ax == 0 {
        (x, c)
    } else {
        (s, c)
    }
}

/// [`sin_cos`] of every lane, bit for bit the same: the fast reduction and the kernel run
/// in one loop over the lanes with no branch in it (the quadrant swaps, sign flips and the
/// `-0` fix-up become selects), which LLVM vectorises; the rare lanes with `|x| >= 2^13`,
/// NaN or an infinity are then redone one by one with the scalar routine.
#[inline(always)]
pub(crate) fn sin_cos_lanes<const N: usize>(x: &[f32; N]) -> ([f32; N], [f32; N]) {
    let mut sin = [0.0; N];
    let mut cos = [0.0; N];
    let mut any_large = false;
    for ((&x, sin), cos) in x.iter().zip(&mut sin).zip(&mut cos) {
        let ax = x.to_bits() & 0x7fff_ffff;
        let (r, q) = reduce_fast(x);
        let (s, c) = kernel(r, q);
        *sin = if ax == 0 { x } else { s };
        *cos = c;
        any_large |= ax >= FAST_BITS;
    }
    if any_large {
        redo_large_lanes(x, &mut sin, &mut cos);
    }
    (sin, cos)
}

/// The lanes of [`sin_cos_lanes`] that need the Payne-Hanek reduction (or are not
/// finite), with the scalar routine: out of line, so the common case stays one loop.
#[cold]
#[inline(never)]
fn redo_large_lanes<const N: usize>(x: &[f32; N], sin: &mut [f32; N], cos: &mut [f32; N]) {
    for ((&x, sin), cos) in x.iter().zip(sin).zip(cos) {
        if x.to_bits() & 0x7fff_ffff >= FAST_BITS {
            (*sin, *cos) = sin_cos(x);
        }
    }
}

/// Cody-Waite reduction for `|x| < 2^13`: `(r, k)` with `x = k * pi/2 + r`; only the low
/// two bits of `k` are meaningful.
#[inline(always)]
fn reduce_fast(x: f32) -> (f32, u32) {
    let t = x * FRAC_2_PI + ROUNDER;
    let k = t - ROUNDER;
    // The first two products and differences are exact (module docs); `k * PIO2_LO`
    // rounds by at most 2^-37 and the last difference by half an ulp of r.
    let r = ((x - k * PIO2_HI) - k * PIO2_MID) - k * PIO2_LO;
    (r, t.to_bits())
}

/// `(sin, cos)` from the reduced argument `r` and the quadrant in the low bits of `q`.
#[inline(always)]
fn kernel(r: f32, q: u32) -> (f32, f32) {
    let z = r * r;
    let s = r + (r * z) * (S1 + z * (S2 + z * S3));
    // 1 - (z/2 - ...) rather than (1 - z/2) + ...: the one rounding of a value near 1
    // is the final one, 0.7 ulp less worst-case error at no cost.
    let c = 1.0 - (0.5 * z - (z * z) * (C1 + z * (C2 + z * C3)));
    // Quadrant q: sin x = (s, c, -s, -c)[q], cos x = (c, -s, -c, s)[q].
    let (a, b) = if q & 1 != 0 { (c, -s) } else { (s, c) };
    if q & 2 != 0 {
        (-a, -b)
    } else {
        (a, b)
    }
}

/// 2/pi in 24 overlapping 32-bit windows: `INV_PIO2_WINDOWS[i]` holds the bits of 2/pi
/// of weights 2^(-8i-8+31) to 2^(-8i-8), i.e. `floor(2/pi * 2^(8i+8)) mod 2^32`.
/// Windows `i`, `i+4` and `i+8` are 96 contiguous bits starting 8 bits further on for
/// each exponent step of 8, so the lookup needs no bit shifting.
#[rustfmt::skip]
const INV_PIO2_WINDOWS: [u32; 24] = [
    0x0000_00a2, 0x0000_a2f9, 0x00a2_f983, 0xa2f9_836e, 0xf983_6e4e, 0x836e_4e44, 0x6e4e_4415,
    0x4e44_1529, 0x4415_29fc, 0x1529_fc27, 0x29fc_2757, 0xfc27_57d1, 0x2757_d1f5, 0x57d1_f534,
    0xd1f5_34dd, 0xf534_ddc0, 0x34dd_c0db, 0xddc0_db62, 0xc0db_6295, 0xdb62_9599, 0x6295_993c,
    0x9599_3c43, 0x993c_4390, 0x3c43_9041,
];

/// pi/2 in 1.31 fixed point, rounded: 0xc90fdaa2 / 2^31 = pi/2 - 6e-11.
const PIO2_Q31: u64 = 0xc90f_daa2;

/// Payne-Hanek reduction for `|x| >= 2^13` (any value with biased exponent >= 128 works),
/// NaN and infinities: `(r, k)` as for [`reduce_fast`], with `|r| <= pi/4`.
#[cold]
#[inline(never)]
fn reduce_large(x: f32) -> (f32, u32) {
    let bits = x.to_bits();
    let ax = bits & 0x7fff_ffff;
    if ax >= 0x7f80_0000 {
        return (f32::NAN, 0);
    }
    // |x| = m * 2^(e - 150) with the 24-bit integer mantissa m. Split e = 128 + 8i + sh
    // (e >= 128 here): then |x| = (m << sh) * 2^(8i - 22), and with the windows W of 2/pi
    // the quadrant count |x| * 2/pi in units of 2^-62 is
    // (m << sh) * (W[i] * 2^32 + W[i+4] + W[i+8] * 2^-32 + ...), taken mod 2^64 (mod 4
    // quadrants): higher bits of 2/pi only add multiples of 4 quadrants.
    let e = ax >> 23;
    // `& 15` drops bit 7 of e (always set here) and bounds the index for the compiler.
    let i = ((e >> 3) & 15) as usize;
    let m = ((ax & 0x007f_ffff) | 0x0080_0000) << (e & 7);
    let w0 = INV_PIO2_WINDOWS[i];
    let w1 = INV_PIO2_WINDOWS[i + 4];
    let w2 = INV_PIO2_WINDOWS[i + 8];
    let p0 = (m.wrapping_mul(w0) as u64) << 32;
    let p1 = u64::from(m) * u64::from(w1);
    let p2 = (u64::from(m) * u64::from(w2)) >> 32;
    // 2.62 fixed point quadrant count; error below 2^-61 (truncated tail of 2/pi and p2).
    let f = p0.wrapping_add(p1).wrapping_add(p2);
    // Round to the nearest quadrant; the remainder lies in [-1/2, 1/2) quadrant.
    let n = f.wrapping_add(1 << 61) >> 62;
    let rem = f.wrapping_sub(n << 62) as i64;
    // r = rem * 2^-62 * pi/2, converted with a single rounding: normalise the magnitude,
    // multiply its top 32 bits by pi/2 in 1.31 fixed point, convert the top 32 bits of
    // the product (VCVT, round to nearest) and scale by an exact power of two.
    let mag = rem.unsigned_abs();
    let lz = mag.leading_zeros(); // >= 2 since mag <= 2^61; 64 if mag == 0
    let hi = (mag << (lz & 63)) >> 32;
    let top = ((hi * PIO2_Q31) >> 32) as u32;
    // |r| = top * 2^(-29 - lz); the biased exponent 98 - lz is in 34..=96, normal.
    let scale = f32::from_bits((98 - lz) << 23);
    let r = top as f32 * scale;
    let neg = (rem < 0) != (bits >> 31 != 0);
    let r = if neg { -r } else { r };
    // sin and cos of -x: the quadrant negates too.
    let n = n as u32;
    let q = if bits >> 31 != 0 { n.wrapping_neg() } else { n };
    (r, q)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::println;

    /// Max abs errors (sin, cos) against f64 sin / cos of the exact input.
    fn err(x: f32) -> (f64, f64) {
        let (s, c) = sin_cos(x);
        let xd = f64::from(x);
        (
            (f64::from(s) - xd.sin()).abs(),
            (f64::from(c) - xd.cos()).abs(),
        )
    }

    struct Max {
        sin: f64,
        cos: f64,
        at_sin: f32,
        at_cos: f32,
    }

    impl Max {
        fn new() -> Max {
            Max {
                sin: 0.0,
                cos: 0.0,
                at_sin: 0.0,
                at_cos: 0.0,
            }
        }
        fn add(&mut self, x: f32) {
            let (es, ec) = err(x);
            // NaN results count as the worst.
            if es > self.sin || es.is_nan() {
                self.sin = es;
                self.at_sin = x;
            }
            if ec > self.cos || ec.is_nan() {
                self.cos = ec;
                self.at_cos = x;
            }
        }
        fn merge(&mut self, o: Max) {
            if o.sin > self.sin || o.sin.is_nan() {
                self.sin = o.sin;
                self.at_sin = o.at_sin;
            }
            if o.cos > self.cos || o.cos.is_nan() {
                self.cos = o.cos;
                self.at_cos = o.at_cos;
            }
        }
        fn check(&self, what: &str, bound: f64) {
            println!(
                "{what}: max abs error sin {:.3e} (x = {:e}), cos {:.3e} (x = {:e})",
                self.sin, self.at_sin, self.cos, self.at_cos
            );
            assert!(
                self.sin <= bound,
                "{what}: sin error {:e} at {:e}",
                self.sin,
                self.at_sin
            );
            assert!(
                self.cos <= bound,
                "{what}: cos error {:e} at {:e}",
                self.cos,
                self.at_cos
            );
        }
    }

    /// The bound the tests assert. An exhaustive run over all 2^32 inputs
    /// (`exhaustive_all_f32`, ignored by default: it takes minutes) measured 7.90e-8 (7.80e-8 for |x| <= 100), two thirds of
    /// an ulp of 1.0; a correctly rounded result can be off by up to 2.98e-8.
    const BOUND: f64 = 8.0e-8;

    /// Runs `f` on `0..n` split over two threads and merges the maxima.
    fn par(n: u64, f: impl Fn(u64, &mut Max) + Sync) -> Max {
        let f = &f;
        std::thread::scope(|s| {
            let h: std::vec::Vec<_> = (0..2u64)
                .map(|t| {
                    s.spawn(move || {
                        let mut m = Max::new();
                        let mut i = t;
                        while i < n {
                            f(i, &mut m);
                            i += 2;
                        }
                        m
                    })
                })
                .collect();
            let mut m = Max::new();
            for h in h {
                m.merge(h.join().unwrap());
            }
            m
        })
    }

    #[test]
    fn dense_sweep_pm100() {
        // 2^24 + 1 evenly spaced points in [-100, 100] (step 1.2e-5) plus every f32 of
        // [0, pi] with stride 16 and both signs.
        const N: u64 = 1 << 24;
        let mut m = par(N + 1, |i, m| {
            m.add(-100.0 + 200.0 * (i as f64 / N as f64) as f32)
        });
        let top = core::f32::consts::PI.to_bits() as u64;
        m.merge(par(top / 16 + 1, |i, m| {
            let x = f32::from_bits((i * 16) as u32);
            m.add(x);
            m.add(-x);
        }));
        m.check("[-100, 100]", BOUND);
    }

    #[test]
    fn strided_all_bit_patterns() {
        // Every 97th bit pattern: all exponents, both signs, NaNs and infinities skipped
        // here (see `special_values`).
        const STRIDE: u64 = 97;
        let m = par((1u64 << 32) / STRIDE + 1, |i, m| {
            let x = f32::from_bits((i * STRIDE) as u32);
            if x.is_finite() {
                m.add(x);
            }
        });
        m.check("all f32, stride 97", BOUND);
    }

    /// The lane routine and `Trig::sin_cos_5` give `sin_cos`'s bits in every lane, at
    /// every 4099th bit pattern (NaNs, infinities, large and tiny arguments, -0 among
    /// them), each pattern in every lane position, the other lanes ordinary.
    #[test]
    fn lanes_and_five_match_scalar() {
        use crate::trig::Trig;
        let same = |a: (f32, f32), b: (f32, f32)| {
            a.0.to_bits() == b.0.to_bits() && a.1.to_bits() == b.1.to_bits()
        };
        let mut extra = [
            0.0f32,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            8192.0,
        ]
        .into_iter()
        .map(f32::to_bits);
        let mut bits = (0u64..1 << 32).step_by(4099).map(|b| b as u32);
        let mut n = 0;
        for b in core::iter::from_fn(|| bits.next().or_else(|| extra.next())) {
            let x = f32::from_bits(b);
            for lane in 0..8 {
                let mut v = [0.3f32, -1.2, 2.0, 0.7, -0.1, 5.0, -3.3, 1.0];
                v[lane] = x;
                let (s, c) = sin_cos_lanes(&v);
                for (i, &vi) in v.iter().enumerate() {
                    assert!(same((s[i], c[i]), sin_cos(vi)), "{vi:e} lane {i} of {v:?}");
                }
                if lane < 5 {
                    let mut v5 = [0.3f32, -1.2, 2.0, 0.7, -0.1];
                    v5[lane] = x;
                    let out = Minimax::sin_cos_5(v5);
                    for (i, &vi) in v5.iter().enumerate() {
                        assert!(same(out[i], sin_cos(vi)), "{vi:e} lane {i} of {v5:?}");
                    }
                }
            }
            n += 1;
        }
        assert!(n > 1_000_000, "{n}");
    }

    /// All 2^32 inputs; minutes of runtime, so kept out of the quick `cargo test` and run
    /// as a step of its own by `tests/run-all.sh`:
    /// `cargo test -p biped-model --lib trig::minimax -- --ignored exhaustive --nocapture`.
    #[test]
    #[ignore]
    fn exhaustive_all_f32() {
        let m = par(1u64 << 32, |i, m| {
            let x = f32::from_bits(i as u32);
            if x.is_finite() {
                m.add(x);
            } else {
                let (s, c) = sin_cos(x);
                assert!(s.is_nan() && c.is_nan(), "{x}");
            }
        });
        m.check("all 2^32 inputs", BOUND);
    }

    #[test]
    fn near_multiples_of_pi_over_2() {
        let mut m = Max::new();
        let mut worst_rel = 0f64;
        for &x in HARD_CASES {
            for x in [x, -x] {
                m.add(x);
                m.add(f32::from_bits(x.to_bits() + 1));
                m.add(f32::from_bits(x.to_bits() - 1));
                // The Payne-Hanek path keeps r to 2^-61 quadrants, so even the result
                // that is nearly zero here is accurate relative to its own size.
                if x.abs() >= 8192.0 {
                    let (s, c) = sin_cos(x);
                    let xd = f64::from(x);
                    let (small, exact) = if xd.sin().abs() < xd.cos().abs() {
                        (s, xd.sin())
                    } else {
                        (c, xd.cos())
                    };
                    worst_rel = worst_rel.max(((f64::from(small) - exact) / exact).abs());
                }
            }
        }
        println!("hard cases >= 2^13: max relative error of the near-zero result {worst_rel:.3e}");
        assert!(worst_rel < 2.0e-7, "relative error {worst_rel:e}");
        // The f32 values nearest to k * pi/2 for small k, on both sides of both paths.
        for k in 1..20_000u32 {
            let x = (f64::from(k) * core::f64::consts::FRAC_PI_2) as f32;
            for d in -2i32..=2 {
                let x = f32::from_bits(x.to_bits().wrapping_add_signed(d));
                m.add(x);
                m.add(-x);
            }
        }
        m.check("near multiples of pi/2", BOUND);
    }

    #[test]
    fn special_values() {
        for x in [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::from_bits(0x7fc0_1234),
        ] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan(), "{x}: {s} {c}");
        }
        let (s, c) = sin_cos(-0.0);
        assert!(s == 0.0 && s.is_sign_negative() && c == 1.0);
        let (s, c) = sin_cos(0.0);
        assert!(s == 0.0 && s.is_sign_positive() && c == 1.0);
        for x in [
            f32::MIN_POSITIVE,
            1e-45,
            f32::MAX,
            f32::MIN,
            8192.0,
            -8192.0,
            8191.999,
        ] {
            let (es, ec) = err(x);
            assert!(es <= BOUND && ec <= BOUND, "{x}: {es} {ec}");
        }
        // Through the trait.
        assert_eq!(<Minimax as Trig>::sin_cos(0.5), sin_cos(0.5));
    }

    /// Below 2^-12 the fast path gives `(x, 1)` exactly: every 997th bit pattern and the
    /// last 2^16 below the bound (where the Taylor terms come closest to half an ulp),
    /// both signs.
    #[test]
    fn tiny_arguments_give_x_and_1() {
        const STRIDE: u32 = 997;
        let check = |bits: u32| {
            for x in [f32::from_bits(bits), -f32::from_bits(bits)] {
                let (s, c) = sin_cos(x);
                assert!(s.to_bits() == x.to_bits() && c == 1.0, "{x:e}: {s:e} {c}");
            }
        };
        for i in 0..TINY_BITS / STRIDE {
            check(i * STRIDE);
        }
        for bits in TINY_BITS - (1 << 16)..TINY_BITS {
            check(bits);
        }
        // Just above the bound the Taylor terms count.
        assert_ne!(sin_cos(f32::from_bits(TINY_BITS + (1 << 22))).1, 1.0);
    }

    /// The fast-path boundary: the largest `|r|` there stays within the fitted interval.
    #[test]
    fn fast_reduction_stays_in_fitted_interval() {
        let mut worst = 0f32;
        let mut x = 0.7f32;
        while x < 8192.0 {
            worst = worst
                .max(reduce_fast(x).0.abs())
                .max(reduce_fast(-x).0.abs());
            x = f32::from_bits(x.to_bits() + 7);
        }
        println!(
            "fast path: max |r| = {worst} (pi/4 = {})",
            core::f32::consts::FRAC_PI_4
        );
        assert!(worst <= core::f32::consts::FRAC_PI_4 + 1e-3);
    }

    /// The f32 values closest to a multiple of pi/2, from an exhaustive search over every
    /// f32 >= 2 with a 160-bit 2/pi (distance in quadrants in the comments), plus the
    /// mantissa of the classic worst case, 16367173 * 2^72, as an integer.
    const HARD_CASES: &[f32] = &[
        7.729_179e28,   // 0x6f79be45 = 16367173 * 2^72, 1.03e-9
        2.199_938_5e10, // 0x50a3e87f, 1.28e-9
        1.545_835_8e29, // 0x6ff9be45, 2.06e-9
        4.399_877e10,   // 0x5123e87f, 2.56e-9
        252.898_21,     // 0x437ce5f1, 2.66e-9 (fast path)
        3.091_671_6e29, // 0x7079be45, 4.11e-9
        4.638_183_4e25, // 0x6a1976f1, 4.12e-9
        1.522_789e12,   // 0x53b146a6, 4.40e-9
        8.117_627e22,   // 0x65898498, 4.67e-9
        505.796_42,     // 0x43fce5f1, 5.33e-9 (fast path)
        4.386_558e33,   // 0x77584625, 6.51e-9
        4.278_160_4e7,  // 0x4c2332e9, 7.46e-9
        4.712_389,      // 0x4096cbe4, 7.59e-9 (fast path)
        1.034_129_2e27, // 0x6c55da58, 7.62e-9
        1.528_269e17,   // 0x5c07bcd0, 8.46e-9
        5.251_643_4e4,  // 0x474d246f, 1.03e-8
        3.795_570_7e30, // 0x723fa09a, 1.06e-8
        1_011.592_83,   // 0x447ce5f1, 1.07e-8 (fast path)
        2_709_675.5,    // 0x4a2562ae, 1.22e-8
        1.284_100_9e22, // 0x642e0733, 1.31e-8
        6.200_466_6e8,  // 0x4e13d4a5, 1.46e-8
        1.261_458_8e38, // 0x7ebdcda0, 1.47e-8
        3.286_793e19,   // 0x5fe4112c, 1.98e-8
        16_367_173.0,   // 0x4b79be45
    ];
}
