//! Shared harness for the QEMU `mps2-an386` (Cortex-M4F) images: start-up, instruction
//! counting with SysTick, semihosting output and exit status, panic and fault handling,
//! and stack-use measurement.
//!
//! QEMU models no DWT cycle counter. Run with `-icount shift=0`: every guest instruction
//! then takes exactly 1 ns of virtual time, and SysTick on its 25 MHz core clock ticks
//! once every 40 instructions, repeatably from run to run. The figures are therefore
//! *instruction counts*, not cycles: a real M4F adds wait states, pipeline refills on
//! branches (1-3 cycles), 2-cycle loads without forwarding, 14-cycle VDIV/VSQRT, etc.
//!
//! Call [`init`] first thing in `main`.

#![no_std]
#![deny(missing_docs)]

use core::fmt;
use core::hint::black_box;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{exception, ExceptionFrame};
pub use cortex_m_semihosting::{hprint, hprintln};

pub mod cmsdk_uart;

/// Instructions per SysTick tick under `-icount shift=0`: the 1 GHz virtual instruction
/// clock over the board's SysTick clock, 25 MHz on mps2-an386 and mps2-an500, 20 MHz on
/// mps2-an505 (the thumbv8m.main build). [`init`] checks it against a block of
/// instructions of known length.
pub const INSTR_PER_TICK: u64 = if cfg!(board_an505) { 50 } else { 40 };

/// SysTick wraps, counted by its exception: together with the 24-bit down counter they
/// form a 64-bit tick count.
static WRAPS: AtomicU32 = AtomicU32::new(0);

/// Fixed cost of one [`ticks`] pair, in instructions, measured by [`init`].
static OVERHEAD: AtomicU32 = AtomicU32::new(0);

const RELOAD: u32 = 0x00ff_ffff;

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// Starts SysTick free-running on the core clock with the wrap interrupt, checks the
/// instructions-per-tick ratio and calibrates the measurement overhead. Exits with
/// status 3 if SysTick does not count as `-icount shift=0` should.
pub fn init() {
    // Called once at start-up; `steal` is fine because nothing else owns the peripherals.
    let mut p = unsafe { cortex_m::Peripherals::steal() };
    p.SYST.disable_counter();
    p.SYST.set_clock_source(SystClkSource::Core);
    p.SYST.set_reload(RELOAD);
    p.SYST.clear_current();
    p.SYST.enable_interrupt();
    p.SYST.enable_counter();

    // 200 x (999 NOPs + return) plus a few loop instructions per round: about 200_800
    // instructions. The block is out of line: inline, its 2 KB would push this function's
    // literal pool out of Thumb's reach.
    let t = instructions(|| {
        for _ in 0..black_box(200u32) {
            nops_1000();
        }
    });
    if !(200_000..=202_000).contains(&t) {
        hprintln!(
            "harness: SysTick counted {} instructions for ~200800; run QEMU with -icount shift=0",
            t
        );
        exit(3);
    }
    // Overhead of one measurement (a `ticks` pair), below the 40-instruction resolution
    // for a single pair: average 4000 back-to-back calls.
    let n = 4000u64;
    let a = ticks();
    for _ in 0..n {
        black_box(ticks());
    }
    let b = ticks();
    OVERHEAD.store(((b - a) * INSTR_PER_TICK / n) as u32, Ordering::Relaxed);
}

/// Exactly 1000 NOPs and a return, out of line so that no literal pool has to reach
/// across them.
#[inline(never)]
fn nops_1000() {
    // Only NOPs.
    unsafe { core::arch::asm!(".rept 999", "nop", ".endr", options(nomem, nostack)) };
}

/// The 64-bit SysTick tick count since [`init`] (one tick = [`INSTR_PER_TICK`]
/// instructions).
#[inline(always)]
pub fn ticks() -> u64 {
    loop {
        let w = WRAPS.load(Ordering::Relaxed);
        let v = cortex_m::peripheral::SYST::get_current();
        // The counter runs RELOAD, ..., 1, 0, RELOAD, ...; the wrap exception is taken the
        // moment it reaches 0, so `0 - v mod 2^24` continues the count of `w` wraps
        // (0 right after a wrap, 1 at the next RELOAD, ...). An unchanged `w` on either
        // side means `v` belongs to it.
        if WRAPS.load(Ordering::Relaxed) == w {
            return (u64::from(w) << 24) | u64::from(v.wrapping_neg() & RELOAD);
        }
    }
}

/// Instructions executed by one call of `f`, minus the measurement overhead. Resolution:
/// [`INSTR_PER_TICK`] instructions, so use [`per_iteration`] for anything short.
#[inline(always)]
pub fn instructions(f: impl FnOnce()) -> u64 {
    let a = ticks();
    f();
    let b = ticks();
    ((b - a) * INSTR_PER_TICK).saturating_sub(u64::from(OVERHEAD.load(Ordering::Relaxed)))
}

/// A mean cost per iteration, in tenths of an instruction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct PerIter {
    /// Instructions per iteration, times 10.
    pub tenths: u64,
}

impl fmt::Display for PerIter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.tenths / 10, self.tenths % 10)
    }
}

/// Runs `body(i)` for `i in 0..n` in a loop that is not inlined, so that the loop shape
/// does not depend on the caller.
#[inline(never)]
fn run_loop(n: u32, body: &mut dyn FnMut(u32)) {
    for i in 0..n {
        body(black_box(i));
    }
}

/// Mean instructions per iteration of `body(i)`, `i in 0..n`: the loop with `body`,
/// minus the same loop with `baseline` (which should do the same input loads and
/// `black_box`es of the outputs, without the work), divided by `n`. With a large `n` the
/// 40-instruction tick resolution and the fixed overhead vanish.
pub fn per_iteration(n: u32, mut body: impl FnMut(u32), mut baseline: impl FnMut(u32)) -> PerIter {
    let full = instructions(|| run_loop(n, &mut body));
    let base = instructions(|| run_loop(n, &mut baseline));
    PerIter {
        tenths: full.saturating_sub(base) * 10 / u64::from(n.max(1)),
    }
}

/// Minimum, median and maximum of a set of per-call samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stats {
    /// Smallest sample.
    pub min: u64,
    /// Median (upper median for an even count).
    pub median: u64,
    /// Largest sample.
    pub max: u64,
}

impl Stats {
    /// Sorts `samples` in place and takes the statistics; all zero if empty.
    pub fn of(samples: &mut [u64]) -> Stats {
        samples.sort_unstable();
        match (
            samples.first(),
            samples.get(samples.len() / 2),
            samples.last(),
        ) {
            (Some(&min), Some(&median), Some(&max)) => Stats { min, median, max },
            _ => Stats {
                min: 0,
                median: 0,
                max: 0,
            },
        }
    }
}

impl fmt::Display for Stats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "min {} / median {} / max {}",
            self.min, self.median, self.max
        )
    }
}

/// Per-call samples: `samples[i]` = instructions of `f(i)` (each call measured on its
/// own, so with the 40-instruction resolution; meant for calls of a few hundred
/// instructions or more), then their [`Stats`].
pub fn sample<const N: usize>(mut f: impl FnMut(usize)) -> Stats {
    let mut s = [0u64; N];
    for (i, v) in s.iter_mut().enumerate() {
        *v = instructions(|| f(black_box(i)));
    }
    Stats::of(&mut s)
}

// ---- tick breakdown -----------------------------------------------------------------

use biped_firmware::{Probe, Stage};

/// Stages of the firmware's tick ([`Stage::ALL`]).
pub const STAGES: usize = Stage::ALL.len();

/// A [`Probe`] that charges SysTick time to the stages of one firmware tick, in
/// instructions ([`INSTR_PER_TICK`] resolution per stage entry). Each entry reads SysTick
/// once (a few tens of instructions with the bookkeeping, charged to the stages around
/// it), so a probed tick costs more than a plain one: compare with an unprobed run.
pub struct StageTimer {
    last: u64,
    current: usize,
    acc: [u64; STAGES],
}

impl StageTimer {
    /// Runs `f` with a fresh timer (the time before the first [`Probe::enter`] and after
    /// `f`'s last one are charged to the first and last stage entered) and returns the
    /// instructions per stage, [`Stage::index`] order.
    #[inline(always)]
    pub fn run(f: impl FnOnce(&mut StageTimer)) -> [u64; STAGES] {
        let mut t = StageTimer {
            last: ticks(),
            current: 0,
            acc: [0; STAGES],
        };
        f(&mut t);
        t.charge(ticks());
        t.acc.map(|a| a * INSTR_PER_TICK)
    }

    #[inline(always)]
    fn charge(&mut self, now: u64) {
        if let Some(a) = self.acc.get_mut(self.current) {
            *a += now - self.last;
        }
        self.last = now;
    }
}

impl Probe for StageTimer {
    #[inline(always)]
    fn enter(&mut self, stage: Stage) {
        self.charge(ticks());
        self.current = stage.index();
    }
}

/// Per-stage samples of up to `N` ticks ([`StageTimer::run`]'s arrays) and their
/// summary.
pub struct Breakdown<const N: usize> {
    samples: [[u16; N]; STAGES],
    totals: [u16; N],
    n: usize,
}

impl<const N: usize> Breakdown<N> {
    /// No samples.
    pub const fn new() -> Self {
        Breakdown {
            samples: [[0; N]; STAGES],
            totals: [0; N],
            n: 0,
        }
    }

    /// Adds one tick's stages (ignored once `N` are held).
    pub fn add(&mut self, stages: &[u64; STAGES]) {
        let Some(t) = self.totals.get_mut(self.n) else {
            return;
        };
        *t = u16::try_from(stages.iter().sum::<u64>()).unwrap_or(u16::MAX);
        for (s, &v) in self.samples.iter_mut().zip(stages) {
            if let Some(x) = s.get_mut(self.n) {
                *x = u16::try_from(v).unwrap_or(u16::MAX);
            }
        }
        self.n += 1;
    }

    /// Prints one line per stage that ran (mean, median, max instructions per tick and
    /// its share of the mean), then the probed tick's total. Sorts the samples.
    pub fn print(&mut self) {
        let n = self.n.max(1);
        let mean_total: u64 = self
            .totals
            .get(..self.n)
            .unwrap_or(&[])
            .iter()
            .map(|&v| u64::from(v))
            .sum::<u64>()
            / n as u64;
        for (stage, s) in Stage::ALL.iter().zip(self.samples.iter_mut()) {
            let s = s.get_mut(..self.n).unwrap_or(&mut []);
            let sum: u64 = s.iter().map(|&v| u64::from(v)).sum();
            if sum == 0 {
                continue;
            }
            s.sort_unstable();
            let mean = sum / n as u64;
            hprintln!(
                "  {:<10} mean {:>5} median {:>5} max {:>5}  ({}% of the mean)",
                stage.name(),
                mean,
                s.get(s.len() / 2).copied().unwrap_or(0),
                s.last().copied().unwrap_or(0),
                (mean * 100 + mean_total / 2) / mean_total.max(1)
            );
        }
        let t = self.totals.get_mut(..self.n).unwrap_or(&mut []);
        t.sort_unstable();
        let med = t.get(t.len() / 2).copied().unwrap_or(0);
        hprintln!(
            "  {:<10} mean {:>5} median {:>5} max {:>5}  ({} ticks; the plain tick is a few hundred less)",
            "total",
            mean_total,
            med,
            t.last().copied().unwrap_or(0),
            self.n
        );
    }
}

impl<const N: usize> Default for Breakdown<N> {
    fn default() -> Self {
        Self::new()
    }
}

// ---- stack ----------------------------------------------------------------------------

extern "C" {
    /// Lowest address of the stack (cortex-m-rt's linker script: end of the static data).
    static _stack_end: u32;
    /// Initial stack pointer (top of RAM).
    static _stack_start: u32;
}

/// The value cortex-m-rt's `paint-stack` feature fills the stack with at reset.
pub const PAINT: u32 = 0xcccc_cccc;

fn stack_bounds() -> (usize, usize) {
    // Only the addresses of the linker symbols are used, never their contents.
    (
        core::ptr::addr_of!(_stack_end) as usize,
        core::ptr::addr_of!(_stack_start) as usize,
    )
}

/// Lowest address at or above `from` whose word is no longer the paint value.
fn first_used(from: usize, to: usize) -> usize {
    let mut a = from;
    while a < to {
        // Reads of painted, word-aligned RAM inside the stack region.
        if unsafe { core::ptr::read_volatile(a as *const u32) } != PAINT {
            break;
        }
        a += 4;
    }
    a
}

/// Peak stack use since reset (bytes): from the top of the stack down to the lowest word
/// that no longer holds the reset paint. Includes exception frames (SysTick).
pub fn peak_stack() -> usize {
    let (lo, hi) = stack_bounds();
    hi - first_used(lo, hi)
}

/// Stack bytes used by `f` below the caller's stack pointer (including exception frames
/// taken meanwhile): repaints up to `window` bytes below the current SP, runs `f`, scans.
/// Returns `window` if `f` used all of it.
#[inline(never)]
pub fn stack_used_by(window: usize, f: impl FnOnce()) -> usize {
    let sp = cortex_m::register::msp::read() as usize;
    let (lo, _) = stack_bounds();
    // Stay a little below SP: this function's frame is above it, but leave room anyway.
    let top = (sp - 16) & !3;
    let bottom = top.saturating_sub(window).max(lo);
    let mut a = bottom;
    while a < top {
        // Words below the live stack pointer: free stack, not in use by anyone.
        unsafe { core::ptr::write_volatile(a as *mut u32, PAINT) };
        a += 4;
    }
    f();
    top - first_used(bottom, top)
}

// ---- the closed-loop scenario ------------------------------------------------------------

/// The robot and plant the closed-loop images (`firmware_stand`,
/// `firmware_stand_payload`, `firmware_walk`, `tick_stages`) start from, as
/// `(Robot<16>, SimHal)`: `Robot<16>` with
/// [`biped_firmware::Config::DEFAULT`] on the `sim` plant with
/// [`biped_model::Params::RABBIT`], standing at the controller's hip height on feet 0.24 m
/// apart with the torso at `$alpha_rad` and the base moving forward at `$nudge_m_s` (m/s),
/// held in Stand. An optional third argument is the plant's parameters (a payload the
/// robot's model does not know, `Params::with_mass_error`); the robot's are RABBIT's.
/// Exits with status 2 and a message if any part of it is refused.
///
/// A macro, not a function: expanded in each image, the images compile as they did with
/// the setup written out. As a library function it changed the code layout, and with it
/// the tick's instruction counts by 40 and each image's flash by 15 KB.
#[macro_export]
macro_rules! closed_loop {
    ($alpha_rad:expr, $nudge_m_s:expr) => {
        $crate::closed_loop!($alpha_rad, $nudge_m_s, biped_model::Params::RABBIT)
    };
    ($alpha_rad:expr, $nudge_m_s:expr, $plant:expr) => {{
        use biped_firmware::sim::{SimConfig, SimHal};
        use biped_firmware::{Config, Robot};
        use biped_model::{idx, GroundContact, Model, Params, Stance};
        use $crate::{exit, hprintln};
        let params = Params::RABBIT;
        let plant: Params = $plant;
        let cfg = Config::DEFAULT;
        let stance = Stance {
            hip_height: cfg.controller.hip_height_m,
            half_stance: 0.12,
            alpha: $alpha_rad,
        };
        let Ok(mut initial) =
            Model::new(params).and_then(|m| m.standing_state(&stance, &GroundContact::DEFAULT))
        else {
            hprintln!("sim: stance out of reach");
            exit(2)
        };
        initial.qd[idx::X0] = $nudge_m_s;
        let Ok(mut sim) = SimHal::new(SimConfig::DEFAULT, plant, initial) else {
            hprintln!("sim: invalid start");
            exit(2)
        };
        let Ok(mut robot) = Robot::<16>::new(cfg, params) else {
            hprintln!("robot: invalid params");
            exit(2)
        };
        sim.start_held(&mut robot);
        (robot, sim)
    }};
}

// ---- exit, panic, faults ---------------------------------------------------------------

/// Ends the QEMU run with `code` as its exit status (0 = success), via semihosting
/// `SYS_EXIT_EXTENDED` (QEMU: `ADP_Stopped_ApplicationExit` plus the status).
pub fn exit(code: u32) -> ! {
    const SYS_EXIT_EXTENDED: usize = 0x20;
    const ADP_STOPPED_APPLICATION_EXIT: u32 = 0x20026;
    let block = [ADP_STOPPED_APPLICATION_EXIT, code];
    // Semihosting call: QEMU reads the two words and exits.
    unsafe { cortex_m_semihosting::syscall(SYS_EXIT_EXTENDED, &block) };
    // Only reached if the host ignored it: fall back to the plain exit (0 or 1).
    cortex_m_semihosting::debug::exit(if code == 0 {
        cortex_m_semihosting::debug::EXIT_SUCCESS
    } else {
        cortex_m_semihosting::debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::bkpt();
    }
}

#[cfg(not(feature = "link-time-no-panic"))]
#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("PANIC: {}", info);
    exit(101)
}

/// With `link-time-no-panic` the panic handler calls a function that exists nowhere: an
/// image links only if the optimiser proved every panic unreachable. `run.sh` builds
/// `firmware_size` (the firmware's whole tick over the CAN HAL) this way.
#[cfg(feature = "link-time-no-panic")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    extern "C" {
        fn a_panic_is_reachable_in_this_image() -> !;
    }
    // SAFETY: never called in an image that links; in one that would call it, the
    // link fails first.
    unsafe { a_panic_is_reachable_in_this_image() }
}

// Under `link-time-no-panic` the fault handlers only exit: semihosting's printing keeps
// its stdout handle in a `RefCell`, whose borrow check is a panic path of its own.
#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    #[cfg(not(feature = "link-time-no-panic"))]
    hprintln!("HARD FAULT at pc {:#010x}: {:?}", ef.pc(), ef);
    #[cfg(feature = "link-time-no-panic")]
    let _ = ef;
    exit(102)
}

#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    #[cfg(not(feature = "link-time-no-panic"))]
    hprintln!("unexpected exception {}", irqn);
    #[cfg(feature = "link-time-no-panic")]
    let _ = irqn;
    exit(103)
}
