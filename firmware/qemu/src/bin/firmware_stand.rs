//! The firmware's tick in closed loop against the `sim` plant for 2 s of simulated time
//! (2000 ticks): instructions per tick (the tick only, not the plant), peak stack, and
//! exit 0 only if the robot stood (Stand throughout, torso tilt < 0.15 rad, hip 0.6..0.85
//! m, no NaN torque).

#![no_std]
#![no_main]

use biped_firmware::{Mode, Robot};
use biped_model::idx;
use biped_qemu::{exit, hprintln, instructions, peak_stack, stack_used_by};
use cortex_m_rt::entry;

const TICKS: usize = 2000;

#[entry]
fn main() -> ! {
    biped_qemu::init();
    let (mut robot, mut sim) = biped_qemu::closed_loop!(0.02, 0.02);

    // Instructions per tick, u16 to keep RAM small (a tick is well under 65k).
    let mut samples = [0u16; TICKS];
    let mut stood = true;
    let mut failed_at = 0usize;
    for (k, s) in samples.iter_mut().enumerate() {
        let mut enable = false;
        let mut finite = true;
        let n = instructions(|| {
            let rec = robot.tick(&mut sim);
            enable = rec.enable;
            finite = rec.torques.to_array().iter().all(|t| t.is_finite());
        });
        *s = u16::try_from(n).unwrap_or(u16::MAX);
        sim.step();
        let truth = *sim.truth();
        let tilt = truth.q[idx::ALPHA];
        let hip = sim
            .model()
            .kinematics(&truth)
            .map(|k| k.hip.pos.y)
            .unwrap_or(0.0);
        let ok = finite
            && robot.mode() == Mode::Stand
            && enable
            && tilt.abs() < 0.15
            && (0.6..=0.85).contains(&hip)
            && sim.plant_error().is_none();
        if stood && !ok {
            stood = false;
            failed_at = k;
        }
    }
    // Stand ticks only: after a fall the Safe ticks skip the controller.
    let standing = if stood { TICKS } else { failed_at.max(1) };
    let samples = samples.get_mut(..standing).unwrap_or(&mut []);
    samples.sort_unstable();
    let (min, med, max) = (
        samples.first().copied().unwrap_or(0),
        samples.get(samples.len() / 2).copied().unwrap_or(0),
        samples.last().copied().unwrap_or(0),
    );
    hprintln!(
        "firmware tick (Stand, closed loop, {} ticks in Stand): instructions min {} median {} max {}",
        standing,
        min,
        med,
        max
    );
    // The tick's own stack (the plant, the sample buffer and printing are not the
    // firmware's): one more tick with the stack below this frame repainted.
    let tick_stack = stack_used_by(16 * 1024, || {
        let _ = robot.tick(&mut sim);
    });
    hprintln!(
        "RAM: Robot<16> state {} bytes, firmware tick stack {} bytes; whole image peak stack {} bytes (plant and sample buffer included)",
        core::mem::size_of::<Robot<16>>(),
        tick_stack,
        peak_stack()
    );
    hprintln!("scheduler {:?}", robot.scheduler());
    if stood {
        hprintln!("stood {} s", TICKS as f32 * 1e-3);
        exit(0)
    } else {
        hprintln!(
            "FELL at tick {}: mode {:?} fault {:?}",
            failed_at,
            robot.mode(),
            robot.fault()
        );
        exit(1)
    }
}
