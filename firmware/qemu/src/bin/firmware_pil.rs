//! Processor-in-the-loop: the shipped firmware (`Robot` on its `CanHal`), no plant
//! inside, with its CAN link in SLCAN over the board's UART0 (CMSDK APB UART), which QEMU
//! connects to the host simulator's SLCAN endpoint (`-serial tcp:127.0.0.1:PORT`).
//!
//! Time, in lockstep with the host: each period the host sends the bus frames of period
//! `k`, then [`PERIOD_MARK`](biped_firmware::slcan::pil::PERIOD_MARK) carrying `k`. The
//! MCU reads the UART until the mark (sleeping in WFI on its receive interrupt between
//! bytes), then ticks with its clock at `k` periods plus
//! the SysTick time since the mark (SysTick free-running at 25 MHz; under
//! `-icount shift=0` one guest instruction is 1 ns, so the clock inside a tick is the
//! tick's own instruction count). It sends its torque command and reports as bus frames,
//! then [`TICK_MARK`](biped_firmware::slcan::pil::TICK_MARK) with the tick's instruction
//! count; the host advances the plant one period per tick mark.
//!
//! Why not SysTick alone: QEMU does not model the UART's byte timing, and while the MCU
//! waits for bytes its virtual clock runs at the emulator's speed (polling) or with wall
//! time (WFI under `-icount`'s default `sleep=on`), both of which depend on the host's
//! load (each byte is one QEMU main-loop round trip). A clock that counted the wait would
//! make sensor frames look stale at random. So the wait is not part of
//! the firmware's time; what is: the tick's instructions, its sample timestamps (stamped
//! by the tick, from its own clock), a tick longer than a period (the scheduler counts
//! the overrun). Not represented: wire and UART latency, wait states, pipeline stalls,
//! interrupt latency.
//!
//! Exits (semihosting) after the host's
//! [`END_MARK`](biped_firmware::slcan::pil::END_MARK), printing the instructions per tick,
//! the SLCAN counters and the stack: status 0 if the robot was standing, 1 if not.

#![no_std]
#![no_main]

use biped_firmware::can_hal::CanHal;
use biped_firmware::hal::Clock;
use biped_firmware::protocol::CanFrame;
use biped_firmware::slcan::{pil, SlcanCan, SlcanCounters};
use biped_firmware::{Config, Mode, Robot};
use biped_model::Params;
use biped_qemu::cmsdk_uart::{CmsdkUart, MPS2_UART0};
use biped_qemu::{exit, hprintln, peak_stack, ticks, INSTR_PER_TICK};
use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m_rt::entry;
use embedded_can::nb::Can;
use heapless::Deque;

/// Control period (µs), as the host's plant steps it.
const PERIOD_US: u64 = 1000;
/// The host's period index of the tick running (from its last `PERIOD_MARK`).
static PERIOD: AtomicU32 = AtomicU32::new(0);
/// SysTick count (25 MHz) when that mark arrived, low and high word (the M4 has no 64-bit
/// atomics; only the main loop writes them, between ticks).
static ANCHOR_LO: AtomicU32 = AtomicU32::new(0);
static ANCHOR_HI: AtomicU32 = AtomicU32::new(0);

fn anchor() -> u64 {
    (u64::from(ANCHOR_HI.load(Ordering::Relaxed)) << 32)
        | u64::from(ANCHOR_LO.load(Ordering::Relaxed))
}

fn set_anchor(t: u64) {
    ANCHOR_LO.store(t as u32, Ordering::Relaxed);
    ANCHOR_HI.store((t >> 32) as u32, Ordering::Relaxed);
}

/// The firmware's clock in lockstep: the host's period plus SysTick time since its mark.
struct LockstepClock;

impl Clock for LockstepClock {
    fn now_us(&mut self) -> u64 {
        let since = ticks().saturating_sub(anchor());
        u64::from(PERIOD.load(Ordering::Relaxed)) * PERIOD_US + since / 25
    }
}

/// The CAN bus of the firmware: SLCAN on the UART, with the PIL link's own frames taken
/// out (the period marks) before the firmware's link sees the rest.
struct PilBus {
    slcan: SlcanCan<CmsdkUart, 32>,
    queue: Deque<CanFrame, 32>,
    period_marks: u32,
    last_period: u32,
    end: bool,
    dropped: u32,
}

impl PilBus {
    /// Moves every decoded frame into the queue, counting the marks.
    fn pump(&mut self) {
        while let Ok(f) = self.slcan.receive() {
            let raw = match f.id() {
                embedded_can::Id::Extended(id) => Some(id.as_raw()),
                embedded_can::Id::Standard(_) => None,
            };
            match raw {
                Some(pil::PERIOD_MARK) => {
                    self.period_marks = self.period_marks.wrapping_add(1);
                    let d = f.data();
                    let b = |i: usize| d.get(i).copied().unwrap_or(0);
                    self.last_period = u32::from_le_bytes([b(0), b(1), b(2), b(3)]);
                }
                Some(pil::END_MARK) => self.end = true,
                Some(id) if pil::is_pil(id) => {}
                _ => {
                    if self.queue.push_back(f).is_err() {
                        self.dropped = self.dropped.wrapping_add(1);
                    }
                }
            }
        }
    }

    /// Sends a frame and waits until the UART took all of its line.
    fn send_now(&mut self, frame: &CanFrame) {
        loop {
            match self.slcan.transmit(frame) {
                Err(nb::Error::WouldBlock) => continue,
                _ => break,
            }
        }
        while let Ok(false) = self.slcan.flush_tx() {}
    }
}

impl Can for PilBus {
    type Frame = CanFrame;
    type Error = embedded_can::ErrorKind;

    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, Self::Error> {
        let r = self.slcan.transmit(frame)?;
        // The line goes out now: on QEMU the UART takes a byte at once; on hardware at
        // 1 Mbaud a 22-byte line takes 220 µs.
        while let Ok(false) = self.slcan.flush_tx() {}
        Ok(r)
    }

    fn receive(&mut self) -> nb::Result<CanFrame, Self::Error> {
        self.pump();
        self.queue.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

fn ext(id: u32, data: &[u8]) -> Option<CanFrame> {
    CanFrame::extended(id, data).ok()
}

/// UART0's receive interrupt on `mps2-an386`.
#[derive(Clone, Copy)]
struct Uart0Rx;

// SAFETY: 0 is UART0's receive IRQ on mps2-an385/an386 (QEMU `mps2.c`).
unsafe impl cortex_m::interrupt::InterruptNumber for Uart0Rx {
    fn number(self) -> u16 {
        0
    }
}

/// Sleeps until a byte arrives: WFI on the UART's receive interrupt with PRIMASK set (no
/// handler runs; WFI still wakes on it), so the emulator's CPU thread idles instead of
/// polling while the host sends. The interrupt is masked again before PRIMASK clears.
fn wait_for_byte(uart: &mut CmsdkUart) {
    cortex_m::interrupt::disable();
    // SAFETY: PRIMASK is set, so unmasking cannot run a handler; masked again below.
    unsafe { cortex_m::peripheral::NVIC::unmask(Uart0Rx) };
    if !uart.rx_ready() {
        cortex_m::asm::wfi();
    }
    cortex_m::peripheral::NVIC::mask(Uart0Rx);
    uart.clear_rx_interrupt();
    cortex_m::peripheral::NVIC::unpend(Uart0Rx);
    // SAFETY: re-enables what this function disabled.
    unsafe { cortex_m::interrupt::enable() };
}

/// Instructions per tick, as u16 (a tick is well under 65,536): 60 s of ticks.
static mut SAMPLES: [u16; 60_000] = [0; 60_000];

#[entry]
fn main() -> ! {
    // SysTick free-running; checks `-icount shift=0` (exit 3 otherwise).
    biped_qemu::init();

    // SAFETY: UART0 is this image's alone. Divider for 115200 baud at 25 MHz (QEMU
    // ignores it).
    let mut uart = unsafe { CmsdkUart::new(MPS2_UART0, 217) };
    uart.enable_rx_interrupt();
    let mut slcan = SlcanCan::new(uart);
    slcan.open();
    let mut bus = PilBus {
        slcan,
        queue: Deque::new(),
        period_marks: 0,
        last_period: 0,
        end: false,
        dropped: 0,
    };
    if let Some(hello) = ext(pil::HELLO, &[]) {
        bus.send_now(&hello);
    }
    let Ok(mut robot) = Robot::<16>::new(Config::DEFAULT, Params::RABBIT) else {
        hprintln!("robot: invalid params");
        exit(2)
    };
    robot.request_stand();
    let mut hal: CanHal<PilBus, LockstepClock, 8> = CanHal::new(bus, LockstepClock);

    let mut tick_count: u32 = 0;
    let mut marks_seen: u32 = 0;
    let (mut min, mut max) = (u64::MAX, 0u64);
    let mut stored = 0usize;
    // SAFETY: taken once, here; nothing else refers to SAMPLES.
    let samples: &mut [u16; 60_000] = unsafe { &mut *core::ptr::addr_of_mut!(SAMPLES) };
    loop {
        // This period's frames. WFI between bytes leaves the emulator's main loop, which
        // hands the UART one byte per round trip, a core of its own: about 3x faster
        // than polling on a loaded 2-core host.
        loop {
            let bus = hal.link_mut().bus_mut();
            bus.pump();
            if bus.end || bus.period_marks != marks_seen {
                break;
            }
            wait_for_byte(bus.slcan.stream_mut());
        }
        if hal.link_mut().bus_mut().end {
            break;
        }
        // Marks that piled up (a late tick) are answered once, by the latest: the host
        // waits for the answer to its newest mark only.
        marks_seen = hal.link_mut().bus_mut().period_marks;
        let period = hal.link_mut().bus_mut().last_period;
        let t0 = ticks();
        PERIOD.store(period, Ordering::Relaxed);
        set_anchor(t0);
        robot.tick(&mut hal);
        let instructions = (ticks() - t0) * INSTR_PER_TICK;
        min = min.min(instructions);
        max = max.max(instructions);
        if let Some(s) = samples.get_mut(stored) {
            *s = u16::try_from(instructions).unwrap_or(u16::MAX);
            stored += 1;
        }
        tick_count = tick_count.wrapping_add(1);

        let bus = hal.link_mut().bus_mut();
        if tick_count % pil::REPORT_EVERY == 0 {
            let state = robot.estimate().state;
            for (i, (q, qd)) in state.q.iter().zip(state.qd.iter()).enumerate() {
                let mut d = [0u8; 8];
                d[..4].copy_from_slice(&q.to_le_bytes());
                d[4..].copy_from_slice(&qd.to_le_bytes());
                if let Some(f) = ext(pil::ESTIMATE + i as u32, &d) {
                    bus.send_now(&f);
                }
            }
            let c: SlcanCounters = *bus.slcan.counters();
            let w = |v: u32| u16::try_from(v).unwrap_or(u16::MAX).to_le_bytes();
            let mut d = [0u8; 8];
            d[0..2].copy_from_slice(&w(c.framing_errors));
            d[2..4].copy_from_slice(&w(c.overruns.wrapping_add(bus.dropped)));
            d[4..6].copy_from_slice(&w(c.garbage));
            d[6..8].copy_from_slice(&w(c.stream_errors));
            if let Some(f) = ext(pil::LINE_COUNTERS, &d) {
                bus.send_now(&f);
            }
        }
        let mut d = [0u8; 8];
        d[..4].copy_from_slice(
            &u32::try_from(instructions)
                .unwrap_or(u32::MAX)
                .to_le_bytes(),
        );
        d[4..].copy_from_slice(&period.to_le_bytes());
        if let Some(f) = ext(pil::TICK_MARK, &d) {
            bus.send_now(&f);
        }
    }

    let samples = samples.get_mut(..stored).unwrap_or(&mut []);
    samples.sort_unstable();
    let median = samples.get(samples.len() / 2).copied().unwrap_or(0);
    hprintln!(
        "MCU: {} ticks, instructions per tick min {} median {} max {}",
        tick_count,
        if tick_count == 0 { 0 } else { min },
        median,
        max
    );
    let c = *hal.link_mut().bus_mut().slcan.counters();
    hprintln!("MCU SLCAN: {:?}", c);
    hprintln!("MCU link: {:?}", hal.link().counters());
    hprintln!("MCU scheduler: {:?}", robot.scheduler());
    hprintln!("MCU peak stack {} bytes", peak_stack());
    hprintln!("MCU mode {:?} fault {:?}", robot.mode(), robot.fault());
    exit(if robot.mode() == Mode::Stand { 0 } else { 1 })
}
