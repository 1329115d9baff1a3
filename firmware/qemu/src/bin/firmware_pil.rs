//! Processor-in-the-loop: the shipped firmware (`Robot` on its `CanHal`), no plant
//! inside, with its CAN link in SLCAN over the board's UART0 (CMSDK APB UART), which QEMU
//! connects to the host simulator's SLCAN endpoint (`-serial tcp:127.0.0.1:PORT`).
//!
//! Time: SysTick interrupts every control period (25,000 ticks of its 25 MHz clock =
//! 1 ms); the firmware's clock is SysTick's count. Run QEMU with
//! `-icount shift=0,sleep=off`: one guest instruction is 1 ns of virtual time, and while
//! the core sleeps in WFI the virtual clock jumps straight to the next SysTick interrupt.
//! Each period the MCU busy-polls the UART until the host's
//! [`PERIOD_MARK`](biped_firmware::slcan::pil::PERIOD_MARK) (virtual time passes while it
//! polls: one period is about 1,000,000 polling instructions, far more than the host
//! needs), sleeps to its period boundary, ticks and sends
//! [`TICK_MARK`](biped_firmware::slcan::pil::TICK_MARK) with the tick's instruction
//! count; the host advances the plant one period per tick mark. A tick that starts late
//! (the mark came after the boundary) is seen by the firmware's scheduler as a missed
//! period, as on hardware.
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
use biped_qemu::{exit, hprintln, peak_stack, systick_wraps, INSTR_PER_TICK};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use embedded_can::nb::Can;
use heapless::Deque;

/// SysTick ticks per control period: 1 ms at 25 MHz.
const PERIOD_TICKS: u32 = 25_000;

/// The firmware's clock: SysTick periods plus the count within the current one.
struct SysTickClock;

impl SysTickClock {
    /// SysTick ticks (25 MHz) since the periodic reload was set.
    fn ticks() -> u64 {
        loop {
            let w = systick_wraps();
            let v = cortex_m::peripheral::SYST::get_current();
            // The counter runs PERIOD_TICKS - 1, ..., 0 and the wrap exception is taken
            // as it reaches 0: `(N - v) mod N` continues the count of `w` wraps.
            if systick_wraps() == w {
                let within = (PERIOD_TICKS - v.min(PERIOD_TICKS)) % PERIOD_TICKS;
                return u64::from(w) * u64::from(PERIOD_TICKS) + u64::from(within);
            }
        }
    }
}

impl Clock for SysTickClock {
    fn now_us(&mut self) -> u64 {
        Self::ticks() / 25
    }
}

/// The CAN bus of the firmware: SLCAN on the UART, with the PIL link's own frames taken
/// out (the period marks) before the firmware's link sees the rest.
struct PilBus {
    slcan: SlcanCan<CmsdkUart, 32>,
    queue: Deque<CanFrame, 32>,
    period_marks: u32,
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
                Some(pil::PERIOD_MARK) => self.period_marks = self.period_marks.wrapping_add(1),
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

/// Sleeps until SysTick has wrapped past `after` (with `-icount sleep=off` the virtual
/// clock jumps to the wrap). Interrupts stay masked between the check and WFI so that a
/// wrap in between is not slept through: WFI wakes on a pending interrupt regardless.
fn sleep_past(after: u32) -> u32 {
    loop {
        cortex_m::interrupt::disable();
        let w = systick_wraps();
        if w != after {
            // SAFETY: re-enables what this function disabled; no critical section spans it.
            unsafe { cortex_m::interrupt::enable() };
            return w;
        }
        cortex_m::asm::wfi();
        // SAFETY: as above; the pending SysTick exception runs now.
        unsafe { cortex_m::interrupt::enable() };
    }
}

/// Instructions per tick, as u16 (a tick is well under 65,536): 60 s of ticks.
static mut SAMPLES: [u16; 60_000] = [0; 60_000];

#[entry]
fn main() -> ! {
    // Checks `-icount shift=0` (exit 3 otherwise), then the periodic SysTick.
    biped_qemu::init();
    // SAFETY: start-up, nothing else owns the core peripherals.
    let mut p = unsafe { cortex_m::Peripherals::steal() };
    p.SYST.disable_counter();
    p.SYST.set_clock_source(SystClkSource::Core);
    p.SYST.set_reload(PERIOD_TICKS - 1);
    p.SYST.clear_current();
    p.SYST.enable_interrupt();
    p.SYST.enable_counter();

    // SAFETY: UART0 is this image's alone. Divider for 115200 baud at 25 MHz (QEMU
    // ignores it).
    let uart = unsafe { CmsdkUart::new(MPS2_UART0, 217) };
    let mut slcan = SlcanCan::new(uart);
    slcan.open();
    let bus = PilBus {
        slcan,
        queue: Deque::new(),
        period_marks: 0,
        end: false,
        dropped: 0,
    };
    let Ok(mut robot) = Robot::<16>::new(Config::DEFAULT, Params::RABBIT) else {
        hprintln!("robot: invalid params");
        exit(2)
    };
    robot.request_stand();
    let mut hal: CanHal<PilBus, SysTickClock, 8> = CanHal::new(bus, SysTickClock);

    let mut ticks: u32 = 0;
    let mut marks_seen: u32 = 0;
    let mut last_wrap = systick_wraps();
    let (mut min, mut max) = (u64::MAX, 0u64);
    let mut stored = 0usize;
    // SAFETY: taken once, here; nothing else refers to SAMPLES.
    let samples: &mut [u16; 60_000] = unsafe { &mut *core::ptr::addr_of_mut!(SAMPLES) };
    loop {
        // This period's frames: bytes move only while the UART is read.
        loop {
            let bus = hal.link_mut().bus_mut();
            bus.pump();
            if bus.end || bus.period_marks != marks_seen {
                break;
            }
        }
        if hal.link_mut().bus_mut().end {
            break;
        }
        marks_seen = marks_seen.wrapping_add(1);
        last_wrap = sleep_past(last_wrap);

        let t0 = SysTickClock::ticks();
        robot.tick(&mut hal);
        let instructions = (SysTickClock::ticks() - t0) * INSTR_PER_TICK;
        min = min.min(instructions);
        max = max.max(instructions);
        if let Some(s) = samples.get_mut(stored) {
            *s = u16::try_from(instructions).unwrap_or(u16::MAX);
            stored += 1;
        }
        ticks = ticks.wrapping_add(1);

        let bus = hal.link_mut().bus_mut();
        if ticks % pil::REPORT_EVERY == 0 {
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
        d[..4].copy_from_slice(&u32::try_from(instructions).unwrap_or(u32::MAX).to_le_bytes());
        d[4..].copy_from_slice(&ticks.to_le_bytes());
        if let Some(f) = ext(pil::TICK_MARK, &d) {
            bus.send_now(&f);
        }
    }

    let samples = samples.get_mut(..stored).unwrap_or(&mut []);
    samples.sort_unstable();
    let median = samples.get(samples.len() / 2).copied().unwrap_or(0);
    hprintln!(
        "MCU: {} ticks, instructions per tick min {} median {} max {}",
        ticks,
        if ticks == 0 { 0 } else { min },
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
