//! The firmware's walking controller on the compliant plant with the TRUE state as its
//! estimate (no sensors, no bus): it must reproduce what the gait library was validated
//! with (`gait/src/plant.rs`), touchdown detected from the kinematics it is given.

use biped_firmware::estimator::Estimate;
use biped_firmware::walk::{gait_for_speed, post_impact_state, Leg, WalkConfig, Walker};
use biped_firmware::Config;
use biped_model::trig::Minimax;
use biped_model::{idx, GroundContact, Integrator, Model, Params, Vec2};

/// Walks `speed` for up to `steps` touchdowns; returns (steps, distance m, time s).
/// `tilt_error` (rad) is added to the torso angle the controller is given, as a biased
/// tilt estimate would.
fn walk(speed: f32, steps: u32, wcfg: WalkConfig, tilt_error: f32) -> (u32, f32, f32) {
    let model = Model::<Minimax>::with_trig(Params::RABBIT).unwrap();
    let ground = GroundContact::DEFAULT;
    let cfg = Config::DEFAULT;
    let p = model.params();
    let sink = p.total_mass() * p.g / ground.stiffness;
    let mut state = post_impact_state(&model, &gait_for_speed(speed), sink).unwrap();
    let x_start = state.q[idx::X0];
    let mut walker = Walker::new(wcfg, Leg::Left, speed);
    let mut time = 0.0f32;
    let mut delayed = biped_model::JointTorques::ZERO;
    while walker.steps() < steps && time < 60.0 {
        let mut seen = state;
        seen.q[idx::ALPHA] += tilt_error;
        let kinematics = model.kinematics(&seen).unwrap();
        let est = Estimate {
            state: seen,
            kinematics,
            contact: [true, true],
            gyro_bias: 0.0,
            base_accel: Vec2::ZERO,
            accel_tilt: 0.0,
        };
        let out = walker
            .tick(&model, &cfg.controller, &est, 1e-3)
            .unwrap_or_else(|e| {
                panic!(
                    "controller refused at {time} s after {} steps: {e:?}",
                    walker.steps()
                )
            });
        if out.touchdown && std::env::var_os("WALK_DEBUG").is_some() {
            println!(
                "  t {time:.3} step {} {:?} gait {:.3} m/s",
                walker.steps(),
                walker.last_step(),
                walker.gait_speed_mps()
            );
        }
        let applied = if std::env::var_os("WALK_DELAY").is_some() {
            core::mem::replace(&mut delayed, out.torques)
        } else {
            out.torques
        };
        for _ in 0..4 {
            state = Integrator::Rk4ImplicitFriction
                .step(&model, Some(&ground), &state, &applied, 2.5e-4)
                .unwrap()
                .state;
        }
        time += 1e-3;
        let hip_y = state.q[idx::Y0] - 0.2 * state.q[idx::ALPHA].cos();
        if hip_y < 0.45 || state.q[idx::ALPHA].abs() > 1.2 {
            break;
        }
    }
    (walker.steps(), state.q[idx::X0] - x_start, time)
}

/// Every gait of the library on the true state, the closed loop's floor on the gait speed
/// (`min_gait_speed_mps`) off: the control law itself, without the estimator. Every gait
/// walks 20 steps within 0.06 m/s of its speed (0.3: 0.311, 0.5: 0.517, 0.8: 0.825,
/// 1.0: 1.004, 1.2: 1.179 m/s; the 0.3 m/s gait alone goes at 0.41 m/s, the speed
/// regulation's torso lean below the slowest gait slows it). `WALK_DELAY=1` adds the
/// one-period torque delay (0.310, 0.516, 0.824, 1.001, 1.144 m/s).
#[test]
fn walks_every_speed_on_the_true_state() {
    let cfg = WalkConfig {
        min_gait_speed_mps: 0.0,
        ..WalkConfig::DEFAULT
    };
    let mut failed = Vec::new();
    for speed in [0.3f32, 0.5, 0.8, 1.0, 1.2] {
        let (steps, dist, time) = walk(speed, 20, cfg, 0.0);
        let mean = dist / time;
        println!(
            "true state {speed:.1} m/s: {steps} steps, {dist:.2} m in {time:.2} s, {mean:.3} m/s"
        );
        if steps < 20 || (mean - speed).abs() > 0.06 {
            failed.push(speed);
        }
    }
    assert_eq!(
        failed,
        Vec::<f32>::new(),
        "gaits that did not walk 20 steps at their speed"
    );
}

/// A tilt estimate 0.01 rad too far back makes the landed swing foot look 4.5 mm above the
/// stance foot over a 0.45 m step: touchdown must still be found (the foot has stopped).
#[test]
fn touchdown_is_found_with_a_tilt_error_that_lifts_the_foot() {
    for speed in [0.8f32, 1.2] {
        let (steps, dist, time) = walk(speed, 20, WalkConfig::DEFAULT, -0.01);
        println!(
            "tilt error -0.01 rad, {speed} m/s: {steps} steps, {:.3} m/s",
            dist / time
        );
        assert_eq!(steps, 20, "{steps} steps at {speed} m/s");
    }
}
