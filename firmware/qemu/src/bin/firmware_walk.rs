//! The firmware walking in closed loop on the MCU: `Robot` and the `sim` plant (sensor
//! models with noise, quantisation, the servo velocity filter, the one-period torque
//! delay), Stand -> Walk at 0.8 m/s after the stand has settled, for `STEPS` steps.
//! Instructions per tick while walking (the tick only, not the plant): median and max.
//! Exit 0 only if it walked the steps and at least `MIN_DISTANCE_M` without a fall.

#![no_std]
#![no_main]

use biped_firmware::{Config, Mode};
use biped_model::idx;
use biped_qemu::{exit, hprintln, instructions};
use cortex_m_rt::entry;

const SPEED_MPS: f32 = 0.8;
const STEPS: u32 = 20;
/// 20 steps of about 0.4 m.
const MIN_DISTANCE_M: f32 = 6.0;
/// Walking ticks sampled (20 steps take about 9 s at 1 kHz).
const SAMPLES: usize = 12_000;

#[entry]
fn main() -> ! {
    biped_qemu::init();
    let cfg = Config::DEFAULT;
    let (mut robot, mut sim) = biped_qemu::closed_loop!(0.0, 0.0);
    if robot.request_walk(SPEED_MPS).is_err() {
        hprintln!("walk: {} m/s refused", SPEED_MPS);
        exit(2)
    }

    let mut samples = [0u16; SAMPLES];
    let mut n = 0usize;
    let mut x_start = None;
    let max_ticks = cfg.walk_settle_ticks + 1000 * (STEPS + 5);
    let mut steps = 0;
    for _ in 0..max_ticks {
        let walking = robot.mode() == Mode::Walk;
        let count = instructions(|| {
            let _ = robot.tick(&mut sim);
        });
        if walking {
            if let Some(s) = samples.get_mut(n) {
                *s = u16::try_from(count).unwrap_or(u16::MAX);
                n += 1;
            }
        }
        sim.step();
        if robot.mode() == Mode::Walk && x_start.is_none() {
            x_start = Some(sim.truth().q[idx::X0]);
        }
        steps = robot.walker().map_or(steps, |w| w.steps());
        if robot.mode() == Mode::Safe || steps >= STEPS {
            break;
        }
    }
    let distance = sim.truth().q[idx::X0] - x_start.unwrap_or(sim.truth().q[idx::X0]);
    let samples = samples.get_mut(..n.max(1)).unwrap_or(&mut []);
    samples.sort_unstable();
    hprintln!(
        "firmware tick (Walk at {} m/s, closed loop, {} ticks walking): instructions min {} median {} max {}",
        SPEED_MPS,
        n,
        samples.first().copied().unwrap_or(0),
        samples.get(samples.len() / 2).copied().unwrap_or(0),
        samples.last().copied().unwrap_or(0)
    );
    hprintln!(
        "walked {} steps, {} m; last step {:?}; mode {:?}, fault {:?}",
        steps,
        distance,
        robot.walker().and_then(|w| w.last_step()),
        robot.mode(),
        robot.fault()
    );
    if steps >= STEPS && distance >= MIN_DISTANCE_M && robot.mode() == Mode::Walk {
        exit(0)
    } else {
        hprintln!(
            "FAILED: did not walk {} steps and {} m",
            STEPS,
            MIN_DISTANCE_M
        );
        exit(1)
    }
}
