//! The walking controller's tick (`biped_firmware::walk::Walker::tick`: phase, Bezier,
//! the 5x5 pinned-foot solve, inverse dynamics, touchdown) on the M4F, measured while it
//! walks the compliant plant at 0.8 m/s for 2 s given the plant's TRUE state (the closed
//! loop through the estimator is measured on the host: `firmware/tests/walk_closed_loop.rs`
//! and the status in `firmware/src/walk.rs`).
//! Instructions per tick (the controller only, not the plant); exit 0 only if it took
//! at least 3 steps without a fall or a refused tick.

#![no_std]
#![no_main]

use biped_firmware::estimator::Estimate;
use biped_firmware::walk::{gait_for_speed, post_impact_state, Leg, WalkConfig, Walker};
use biped_firmware::{Config, FirmwareModel};
use biped_model::trig::Minimax;
use biped_model::{idx, GroundContact, Integrator, Params, Trig, Vec2};
use biped_qemu::{exit, hprintln, instructions};
use cortex_m_rt::entry;

const TICKS: usize = 2000;
const SPEED_MPS: f32 = 0.8;

#[entry]
fn main() -> ! {
    biped_qemu::init();
    let params = Params::RABBIT;
    let cfg = Config::DEFAULT;
    let ground = GroundContact::DEFAULT;
    let Ok(model) = FirmwareModel::with_trig(params) else {
        hprintln!("model: invalid params");
        exit(2)
    };
    let sink = params.total_mass() * params.g / ground.stiffness;
    let Ok(mut state) = post_impact_state(&model, &gait_for_speed(SPEED_MPS), sink) else {
        hprintln!("gait: no start state");
        exit(2)
    };
    let mut walker = Walker::new(WalkConfig::DEFAULT, Leg::Left, SPEED_MPS);
    let mut samples = [0u16; TICKS];
    let mut ok = true;
    let mut ticks_done = 0usize;
    for s in samples.iter_mut() {
        let Ok(kinematics) = model.kinematics(&state) else {
            ok = false;
            break;
        };
        let est = Estimate {
            state,
            kinematics,
            contact: [true, true],
            gyro_bias: 0.0,
            base_accel: Vec2::ZERO,
            accel_tilt: 0.0,
        };
        let mut out = None;
        let n = instructions(|| {
            out = walker.tick(&model, &cfg.controller, &est, 1e-3).ok();
        });
        *s = u16::try_from(n).unwrap_or(u16::MAX);
        let Some(out) = out else {
            ok = false;
            break;
        };
        for _ in 0..4 {
            match Integrator::Rk4ImplicitFriction.step(
                &model,
                Some(&ground),
                &state,
                &out.torques,
                2.5e-4,
            ) {
                Ok(step) => state = step.state,
                Err(_) => ok = false,
            }
        }
        ticks_done += 1;
        let (_, cos_alpha) = Minimax::sin_cos(state.q[idx::ALPHA]);
        let hip_y = state.q[idx::Y0] - params.r0 * cos_alpha;
        if !ok || hip_y < 0.45 {
            ok = false;
            break;
        }
    }
    let samples = samples.get_mut(..ticks_done.max(1)).unwrap_or(&mut []);
    samples.sort_unstable();
    hprintln!(
        "walk tick ({} ticks at {} m/s, true state): instructions min {} median {} max {}",
        ticks_done,
        SPEED_MPS,
        samples.first().copied().unwrap_or(0),
        samples.get(samples.len() / 2).copied().unwrap_or(0),
        samples.last().copied().unwrap_or(0)
    );
    hprintln!("steps {}, last {:?}", walker.steps(), walker.last_step());
    if ok && walker.steps() >= 3 {
        exit(0)
    } else {
        hprintln!("FAILED: fell or refused after {} ticks", ticks_done);
        exit(1)
    }
}
