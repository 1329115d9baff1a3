//! The firmware wired up as on a board: [`Robot`] and [`CanHal`] over an
//! `embedded_can::nb::Can` driver, with a [`Clock`](biped_firmware::Clock) over a
//! free-running 32-bit 1 MHz timer, ticked at 1 kHz from the SysTick exception. The
//! starting point of a port (README, "Porting the firmware to a board").
//!
//! Two parts, marked below:
//! - **board support, what a port replaces**: the timer behind [`Counter32`] (here the
//!   MPS2 FPGA's 1 MHz counter, as QEMU models it) and the CAN driver (here `BenchCan`, a
//!   memory-backed stand-in that also plays the four servos and the IMU, answering each
//!   torque command with their frames);
//! - **the firmware, what a port keeps**: the `static` behind a critical-section mutex,
//!   `main` and the SysTick handler.
//!
//! `firmware/qemu/run.sh` builds it and runs it on QEMU mps2-an386 for 300 ticks; it
//! exits 0 if the robot stood on every tick from the second on, with no fault, no
//! overrun, no clock fault and no error after the first tick (which finds no sample
//! yet).

#![no_std]
#![no_main]

use core::cell::RefCell;
use core::sync::atomic::{AtomicU32, Ordering};

use biped_firmware::can_hal::CanHal;
use biped_firmware::hal::{Counter32, WrappingClock32};
use biped_firmware::protocol::{
    CanFrame, ImuFlags, ImuSample, Joint, JointFeedback, JointFlags, Message,
};
use biped_firmware::{Config, Mode, Robot};
use biped_model::Params;
use cortex_m::interrupt::{self, Mutex};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::{debug, hprintln};
use embedded_can::nb::Can;
use heapless::Deque;

// ==== board support: what a port replaces =================================================

/// Core clock of the mps2-an386 (Hz): SysTick counts it.
const CORE_CLOCK_HZ: u32 = 25_000_000;

/// The MPS2 FPGA's free-running counter: +1 every `PRESCALE + 1` cycles of its 25 MHz
/// clock, so with `PRESCALE = 24` a 32-bit counter of microseconds, as a board's 32-bit
/// timer set to 1 MHz (e.g. an STM32's TIM2 with `PSC = f_timer / 1 MHz - 1`) would be.
struct FpgaMicros;

impl FpgaMicros {
    const COUNTER: *mut u32 = 0x4002_8018 as *mut u32;
    const PRESCALE: *mut u32 = 0x4002_801c as *mut u32;

    /// Sets the counter running at 1 MHz from 0.
    fn start() -> Self {
        // SAFETY: the FPGA's system registers, owned by this driver alone; plain word
        // writes to device memory.
        unsafe {
            Self::PRESCALE.write_volatile(CORE_CLOCK_HZ / 1_000_000 - 1);
            Self::COUNTER.write_volatile(0);
        }
        FpgaMicros
    }
}

impl Counter32 for FpgaMicros {
    fn read_us(&mut self) -> u32 {
        // SAFETY: a word read of a device register with no side effect.
        unsafe { Self::COUNTER.read_volatile() }
    }
}

/// Receive FIFO depth of the stand-in (a bxCAN has 2 FIFOs of 3; the firmware drains
/// the FIFO every tick, so it must hold one period's frames: 5 here).
const RX_FIFO: usize = 8;

/// The CAN driver stand-in. A board's driver (e.g. `bxcan`, `fdcan`, `mcan`) implements
/// the same `embedded_can::nb::Can`: `transmit` puts a frame in a free mailbox without
/// blocking (or swaps out a pending lower-priority frame and returns it, or says
/// `WouldBlock`), `receive` pops the receive FIFO or says `WouldBlock`.
///
/// Here a transmitted `TorqueCommand` goes to the bench's servos and IMU, which answer at
/// once with one `ImuSample` and four `JointFeedback` frames (a standing robot's joint
/// angles, the servos `disabled` while the command is), read by the next tick.
struct BenchCan {
    rx: Deque<CanFrame, RX_FIFO>,
    seq: u8,
    /// Frames that found the receive FIFO full (a real FIFO's overrun).
    rx_overruns: u32,
}

impl BenchCan {
    const fn new() -> Self {
        BenchCan {
            rx: Deque::new(),
            seq: 0,
            rx_overruns: 0,
        }
    }

    /// The servos' and the IMU's answer to a command.
    fn answer(&mut self, enable: bool) {
        let seq = self.seq;
        self.seq = (seq + 1) & 0x0F;
        let mut frames: [Option<CanFrame>; 5] = [None; 5];
        if let Ok(imu) = ImuSample::new(0.0, 0.0, 9.81, seq, ImuFlags::default()) {
            frames[0] = Some(Message::ImuSample(imu).to_frame());
        }
        let pose = [0.59, 0.34, 0.62, 0.75];
        let flags = JointFlags {
            disabled: !enable,
            ..JointFlags::default()
        };
        for ((slot, joint), angle) in frames[1..].iter_mut().zip(Joint::ALL).zip(pose) {
            if let Ok(feedback) = JointFeedback::new(angle, 0.0, seq, flags) {
                *slot = Some(Message::JointFeedback { joint, feedback }.to_frame());
            }
        }
        for frame in frames.into_iter().flatten() {
            if self.rx.push_back(frame).is_err() {
                self.rx_overruns += 1;
            }
        }
    }
}

impl Can for BenchCan {
    type Frame = CanFrame;
    type Error = embedded_can::ErrorKind;

    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, Self::Error> {
        if let Ok(Message::TorqueCommand(command)) = Message::parse(frame) {
            self.answer(command.enable());
        }
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<CanFrame, Self::Error> {
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

/// Ends the QEMU run (semihosting); a board would reset or halt.
fn exit(success: bool) -> ! {
    debug::exit(if success {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::bkpt();
    }
}

#[exception]
unsafe fn HardFault(_frame: &cortex_m_rt::ExceptionFrame) -> ! {
    exit(false)
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("PANIC: {}", info);
    exit(false)
}

// ==== the firmware: what a port keeps =====================================================

/// The control period the SysTick reload gives: 1 kHz, `Config::period_us`.
const TICK_HZ: u32 = 1_000;
/// Ticks to run before `main` reports and exits.
const RUN_TICKS: u32 = 300;

type Hal = CanHal<BenchCan, WrappingClock32<FpgaMicros>>;

/// What the tick owns: the robot and its HAL.
struct Firmware {
    robot: Robot<16>,
    hal: Hal,
}

/// Shared by `main` (which builds it) and the SysTick handler (which ticks it): taken
/// only inside a critical section, so the two never hold it at once.
static FIRMWARE: Mutex<RefCell<Option<Firmware>>> = Mutex::new(RefCell::new(None));
/// Ticks run, and ticks after the first not in Stand (the first finds no sample yet).
static TICKS: AtomicU32 = AtomicU32::new(0);
static NOT_STANDING: AtomicU32 = AtomicU32::new(0);

#[entry]
fn main() -> ! {
    let Some(mut core) = cortex_m::Peripherals::take() else {
        exit(false)
    };
    let Ok(mut robot) = Robot::new(Config::DEFAULT, Params::RABBIT) else {
        hprintln!("invalid configuration or parameters");
        exit(false)
    };
    robot.request_stand();
    let hal = CanHal::new(BenchCan::new(), WrappingClock32::new(FpgaMicros::start()));
    interrupt::free(|cs| FIRMWARE.borrow(cs).replace(Some(Firmware { robot, hal })));

    // 1 kHz SysTick: the tick runs in its handler, so a slow main loop cannot delay it.
    let syst = &mut core.SYST;
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(CORE_CLOCK_HZ / TICK_HZ - 1);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();

    // Sleep between ticks; a board may do background work here instead.
    while TICKS.load(Ordering::Relaxed) < RUN_TICKS {
        cortex_m::asm::wfi();
    }
    syst.disable_interrupt();

    let ok = interrupt::free(|cs| {
        let Ok(slot) = FIRMWARE.borrow(cs).try_borrow() else {
            return false;
        };
        let Some(Firmware { robot, hal }) = slot.as_ref() else {
            return false;
        };
        let s = robot.scheduler();
        let link = hal.link().counters();
        hprintln!(
            "robot_on_can: {} ticks at {} Hz, mode {:?}, fault {:?}",
            s.ticks,
            TICK_HZ,
            robot.mode(),
            robot.fault()
        );
        hprintln!(
            "scheduler: overruns {}, missed periods {}, clock backward {}, stalls {}, max tick {} us",
            s.overruns,
            s.missed_periods,
            s.clock_backward,
            s.clock_stalls,
            s.max_duration_us
        );
        let errors = robot.counters();
        hprintln!(
            "link: rx {} messages, tx {} frames, rx FIFO overruns {}; firmware errors {}",
            link.rx_messages,
            link.tx_sent,
            hal.link().bus().rx_overruns,
            errors.total()
        );
        // Missed periods are reported, not required to be 0: while the core sleeps in
        // `wfi`, QEMU's virtual clock (`-icount`) follows the host's, so a busy host delays
        // SysTick by whole periods, which the scheduler counts as it would a late timer
        // interrupt on a board. The first tick finds no sample yet (1 IMU + 4 joints
        // unavailable): 5 errors, and none after.
        robot.mode() == Mode::Stand
            && robot.fault().is_none()
            && s.ticks >= RUN_TICKS
            && s.overruns == 0
            && s.clock_backward == 0
            && s.clock_stalls == 0
            && errors.imu_unavailable == 1
            && errors.joint_unavailable == 4
            && errors.total() == 5
            && NOT_STANDING.load(Ordering::Relaxed) == 0
    });
    exit(ok)
}

/// The 1 kHz tick.
#[exception]
fn SysTick() {
    interrupt::free(|cs| {
        // `try_borrow_mut`, not `borrow_mut`: no panic path, and `main` only borrows
        // inside a critical section, so it never fails here.
        let Ok(mut slot) = FIRMWARE.borrow(cs).try_borrow_mut() else {
            return;
        };
        let Some(Firmware { robot, hal }) = slot.as_mut() else {
            return;
        };
        let record = robot.tick(hal);
        let n = TICKS.fetch_add(1, Ordering::Relaxed);
        if n > 0 && record.mode != Mode::Stand {
            NOT_STANDING.fetch_add(1, Ordering::Relaxed);
        }
    });
}
