//! Run-time choice of the instruction set for the hot code: [`SimdPath`].
//!
//! On x86-64 the forward dynamics (scalar and batch) are compiled twice: for the build's
//! target (SSE2 by default) and in `#[target_feature(enable = "avx2")]` functions (AVX2's
//! three-operand VEX forms and 8-lane registers), from one generic body inlined into each,
//! so both do the same IEEE operations in the same order and give the same bits (no FMA is
//! enabled, and Rust never contracts `a * b + c` on its own). The batch forward dynamics run
//! the AVX2 instance where the machine supports it; the scalar forward dynamics run it only
//! when asked (`Model::forward_dynamics_on`: an out-of-line call pays only for states at
//! rest in memory).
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
//! compare the two). Other targets (the Cortex-M4F) compile the portable code only.

/// Which compiled instance of the hot code runs: the build's own target features
/// ([`SimdPath::PORTABLE`]: SSE2 on a default x86-64 build, the FPU's one lane on a
/// Cortex-M) or, on x86-64, AVX2 ([`SimdPath::avx2`]). The results are the same bits on
/// every path; only the speed differs.
///
/// A `SimdPath` other than `PORTABLE` can only be had from a machine that runs it, which
/// is what makes [`Model::forward_dynamics_on`](crate::Model::forward_dynamics_on) and [`Model::forward_dynamics_batch_on`](crate::Model::forward_dynamics_batch_on)
/// safe to call with any value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimdPath(PathKind);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PathKind {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

impl SimdPath {
    /// Which instance: the field is private to this module, so that only
    /// [`SimdPath::avx2`] makes a non-portable path.
    #[inline]
    pub(crate) fn kind(self) -> PathKind {
        self.0
    }

    /// The code compiled for the build's target features, which every machine that
    /// runs the build supports.
    pub const PORTABLE: SimdPath = SimdPath(PathKind::Portable);

    /// The AVX2 path, if this is x86-64 and the processor and the OS support AVX2 (a
    /// CPUID / XGETBV test, made once and cached); `None` on other targets.
    #[inline]
    pub fn avx2() -> Option<SimdPath> {
        #[cfg(target_arch = "x86_64")]
        {
            // A build for AVX2 runs only where it is supported: no need to ask. (Its
            // portable path is then AVX2 code too.)
            if cfg!(target_feature = "avx2") || has_avx2() {
                return Some(SimdPath(PathKind::Avx2));
            }
        }
        None
    }

    /// The fastest path this machine runs: [`SimdPath::avx2`] where there is one, else
    /// [`SimdPath::PORTABLE`]. What
    /// [`Model::forward_dynamics_batch`](crate::Model::forward_dynamics_batch) uses.
    #[inline]
    pub fn detected() -> SimdPath {
        Self::avx2().unwrap_or(Self::PORTABLE)
    }

    /// `"portable"` or `"avx2"`, for reports.
    pub fn name(self) -> &'static str {
        match self.0 {
            PathKind::Portable => "portable",
            #[cfg(target_arch = "x86_64")]
            PathKind::Avx2 => "avx2",
        }
    }
}

#[cfg(target_arch = "x86_64")]
use core::sync::atomic::{AtomicU8, Ordering};

#[cfg(target_arch = "x86_64")]
/// Not asked yet.
const UNKNOWN: u8 = 0;
#[cfg(target_arch = "x86_64")]
/// Asked: AVX2 is not usable.
const NO: u8 = 1;
#[cfg(target_arch = "x86_64")]
/// Asked: AVX2 is usable.
const YES: u8 = 2;

#[cfg(target_arch = "x86_64")]
/// The cached answer. Relaxed ordering is enough: the value is a pure function of the
/// machine, so two threads that both ask find the same answer and store the same value.
static AVX2: AtomicU8 = AtomicU8::new(UNKNOWN);

#[cfg(target_arch = "x86_64")]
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

#[cfg(target_arch = "x86_64")]
#[cold]
#[inline(never)]
fn detect_and_cache() -> bool {
    let yes = detect_avx2();
    AVX2.store(if yes { YES } else { NO }, Ordering::Relaxed);
    yes
}

#[cfg(target_arch = "x86_64")]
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
