//! Run-time detection of AVX2 on x86-64 for the batch dynamics, without `std`.
//!
//! `std::is_x86_feature_detected!` is not available to a `no_std` crate, so this asks the
//! processor itself (CPUID) and the operating system (XGETBV), once, and caches the answer
//! in an atomic. AVX2 is usable when:
//!
//! - CPUID leaf 1 reports AVX (ECX bit 28) and OSXSAVE (ECX bit 27: the OS enabled XSAVE,
//!   which also makes XGETBV legal to execute);
//! - XCR0 (XGETBV 0) has bits 1 and 2 set: the OS saves and restores the XMM and YMM
//!   registers on a context switch (without this, a 256-bit register could be corrupted
//!   by any interrupt);
//! - CPUID leaf 7, subleaf 0 reports AVX2 (EBX bit 5), and leaf 7 exists (leaf 0's EAX).
//!
//! The same three tests `std` makes for `is_x86_feature_detected!("avx2")` (the tests
//! compare the two).

use core::sync::atomic::{AtomicU8, Ordering};

/// Not asked yet.
const UNKNOWN: u8 = 0;
/// Asked: AVX2 is not usable.
const NO: u8 = 1;
/// Asked: AVX2 is usable.
const YES: u8 = 2;

/// The cached answer. Relaxed ordering is enough: the value is a pure function of the
/// machine, so two threads that both ask find the same answer and store the same value.
static AVX2: AtomicU8 = AtomicU8::new(UNKNOWN);

/// Whether this processor and operating system can run AVX2 code: asked once, then one
/// relaxed load.
#[inline]
pub(crate) fn has_avx2() -> bool {
    match AVX2.load(Ordering::Relaxed) {
        YES => true,
        NO => false,
        _ => detect_and_cache(),
    }
}

#[cold]
#[inline(never)]
fn detect_and_cache() -> bool {
    let yes = detect_avx2();
    AVX2.store(if yes { YES } else { NO }, Ordering::Relaxed);
    yes
}

/// CPUID and XGETBV (module docs).
// CPUID exists on every x86-64 processor; `__cpuid` is a safe function from Rust 1.87,
// an `unsafe` one in older compilers (the crate's minimum is 1.85), hence the allow.
#[allow(unsafe_code, unused_unsafe)]
fn detect_avx2() -> bool {
    use core::arch::x86_64::{__cpuid, __cpuid_count, _xgetbv};
    // SAFETY: CPUID is part of the x86-64 base instruction set.
    let max_leaf = unsafe { __cpuid(0) }.eax;
    if max_leaf < 7 {
        return false;
    }
    // SAFETY: as above; leaf 1 always exists.
    let ecx1 = unsafe { __cpuid(1) }.ecx;
    let osxsave = ecx1 & (1 << 27) != 0;
    let avx = ecx1 & (1 << 28) != 0;
    if !(osxsave && avx) {
        return false;
    }
    // SAFETY: OSXSAVE set means the OS enabled XSAVE (CR4.OSXSAVE), which is what makes
    // XGETBV executable; `_xgetbv` is `#[target_feature(enable = "xsave")]`, and a
    // processor that reports OSXSAVE supports XSAVE.
    let xcr0 = unsafe { _xgetbv(0) };
    if xcr0 & 0b110 != 0b110 {
        return false;
    }
    // SAFETY: leaf 7 exists (checked against the maximum leaf above).
    let ebx7 = unsafe { __cpuid_count(7, 0) }.ebx;
    ebx7 & (1 << 5) != 0
}
