//! `firmware_stand` with a payload the robot's model does not know: +10 kg on the plant's
//! torso (`Params::with_mass_error(1.0, 10.0)`), 3 s of closed-loop Stand (3000 ticks)
//! after the same 0.02 m/s nudge. The stand's load estimate passes its threshold about
//! 0.35 s in and then moves the model's torso mass every tick toward the payload
//! (`Robot`'s `LoadEstimate`): instructions per tick over the whole stand and over the
//! ticks after the estimate acted (the tick with the model following the payload), the
//! estimate reached, and exit 0 only if the robot stood (Stand throughout, torso tilt
//! < 0.15 rad, hip 0.6..0.85 m, no NaN torque) and the estimate acted (over 5.5 kg, its
//! threshold, by the end).

#![no_std]
#![no_main]

use biped_firmware::Mode;
use biped_model::idx;
use biped_qemu::{exit, hprintln, instructions};
use cortex_m_rt::entry;

const TICKS: usize = 3000;
const PAYLOAD_KG: f32 = 10.0;

/// Min, median and max of `samples` (sorted in place).
fn stats(samples: &mut [u16]) -> (u16, u16, u16) {
    samples.sort_unstable();
    (
        samples.first().copied().unwrap_or(0),
        samples.get(samples.len() / 2).copied().unwrap_or(0),
        samples.last().copied().unwrap_or(0),
    )
}

#[entry]
fn main() -> ! {
    biped_qemu::init();
    let (mut robot, mut sim) = biped_qemu::closed_loop!(
        0.02,
        0.02,
        biped_model::Params::RABBIT.with_mass_error(1.0, PAYLOAD_KG)
    );

    let mut samples = [0u16; TICKS];
    // The first tick after which the model carries a payload estimate.
    let mut acted_at = None;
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
        if acted_at.is_none() && robot.payload_estimate_kg() > 0.0 {
            acted_at = Some(k + 1);
        }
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
    let standing = if stood { TICKS } else { failed_at.max(1) };
    let payload = robot.payload_estimate_kg();
    let from = acted_at.unwrap_or(standing).min(standing);
    let (amin, amed, amax) = stats(samples.get_mut(from..standing).unwrap_or(&mut []));
    let (min, med, max) = stats(samples.get_mut(..standing).unwrap_or(&mut []));
    hprintln!(
        "firmware tick (Stand, +{} kg torso payload, closed loop, {} ticks in Stand): instructions min {} median {} max {}",
        PAYLOAD_KG,
        standing,
        min,
        med,
        max
    );
    hprintln!(
        "  with the payload estimate acting (from tick {}, {} ticks): instructions min {} median {} max {}; estimate {} kg after {} s",
        from,
        standing - from,
        amin,
        amed,
        amax,
        payload,
        TICKS as f32 * 1e-3
    );
    // The estimate must have acted: else this measured the nominal stand.
    if stood && acted_at.is_some() && payload > 5.5 {
        hprintln!("stood {} s with the payload", TICKS as f32 * 1e-3);
        exit(0)
    } else {
        hprintln!(
            "FAILED: stood {} (tick {}), estimate acted {:?}, estimate {} kg; mode {:?} fault {:?}",
            stood,
            failed_at,
            acted_at,
            payload,
            robot.mode(),
            robot.fault()
        );
        exit(1)
    }
}
