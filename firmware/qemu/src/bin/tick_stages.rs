//! Where the firmware's tick goes, stage by stage ([`biped_firmware::Stage`]): the
//! `firmware_stand` and `firmware_walk` scenarios again (2 s of Stand after a 0.02 m/s
//! nudge; Stand -> Walk at 0.8 m/s, 20 steps) with every tick run through
//! [`Robot::tick_probed`] and [`StageTimer`]. Per stage: mean, median and max
//! instructions per tick, and its share of the mean.
//!
//! A separate image on purpose: with the probed tick in the same image as the plain one
//! LLVM inlines the stages differently (two call sites instead of one), which moves the
//! plain tick's count by +-80 instructions; here only the probed tick exists, and the
//! headline figures stay `firmware_stand`'s and `firmware_walk`'s. Each probe entry
//! reads SysTick (with the bookkeeping about 40 instructions, charged to the stages
//! around it) and is a barrier the optimiser cannot move code across, so the probed
//! total is a few hundred above the plain tick; the printed total says by how much
//! against the plain images' figure run in the same build.
//! Exit 0 only if the robot stood the 2 s and walked the 20 steps, as those images
//! require.

#![no_std]
#![no_main]

use biped_firmware::sim::SimHal;
use biped_firmware::{Config, Mode, Robot};
use biped_model::idx;
use biped_qemu::{exit, hprintln, Breakdown, StageTimer};
use cortex_m_rt::entry;

const STAND_TICKS: usize = 2000;
const SPEED_MPS: f32 = 0.8;
const STEPS: u32 = 20;
const MIN_DISTANCE_M: f32 = 6.0;
const WALK_SAMPLES: usize = 12_000;

/// One probed tick and the plant's step; the stages if `keep`.
fn tick(robot: &mut Robot<16>, sim: &mut SimHal) -> [u64; biped_qemu::STAGES] {
    let stages = StageTimer::run(|p| {
        let _ = robot.tick_probed(sim, p);
    });
    sim.step();
    stages
}

#[entry]
fn main() -> ! {
    biped_qemu::init();
    let mut ok = true;

    // Stand, as `firmware_stand`.
    let (mut robot, mut sim) = biped_qemu::closed_loop!(0.02, 0.02);
    let mut stand = Breakdown::<STAND_TICKS>::new();
    for _ in 0..STAND_TICKS {
        let stages = tick(&mut robot, &mut sim);
        if robot.mode() != Mode::Stand {
            break;
        }
        stand.add(&stages);
    }
    ok &= robot.mode() == Mode::Stand;
    hprintln!(
        "standing tick by stage (instructions per tick, probed; mode {:?}):",
        robot.mode()
    );
    stand.print();

    // Walk, as `firmware_walk`.
    let (mut robot, mut sim) = biped_qemu::closed_loop!(0.0, 0.0);
    if robot.request_walk(SPEED_MPS).is_err() {
        hprintln!("walk: {} m/s refused", SPEED_MPS);
        exit(2)
    }
    let mut walk = Breakdown::<WALK_SAMPLES>::new();
    let max_ticks = Config::DEFAULT.walk_settle_ticks + 1000 * (STEPS + 5);
    let mut x_start = None;
    let mut steps = 0;
    for _ in 0..max_ticks {
        let walking = robot.mode() == Mode::Walk;
        let stages = tick(&mut robot, &mut sim);
        if walking {
            walk.add(&stages);
        }
        if robot.mode() == Mode::Walk && x_start.is_none() {
            x_start = Some(sim.truth().q[idx::X0]);
        }
        steps = robot.walker().map_or(steps, |w| w.steps());
        if robot.mode() == Mode::Safe || steps >= STEPS {
            break;
        }
    }
    let distance = sim.truth().q[idx::X0] - x_start.unwrap_or(sim.truth().q[idx::X0]);
    hprintln!(
        "walking tick by stage (instructions per tick, probed; {} steps, {} m, mode {:?}):",
        steps,
        distance,
        robot.mode()
    );
    walk.print();
    ok &= steps >= STEPS && distance >= MIN_DISTANCE_M && robot.mode() == Mode::Walk;
    if ok {
        exit(0)
    } else {
        hprintln!(
            "FAILED: did not stand 2 s, or did not walk {} steps and {} m",
            STEPS,
            MIN_DISTANCE_M
        );
        exit(1)
    }
}
