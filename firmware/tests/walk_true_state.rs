//! The firmware's walking controller on the compliant plant with the TRUE state as its
//! estimate (no sensors, no bus): it must reproduce what the gait library was validated
//! with (`gait/src/plant.rs`), touchdown detected from the kinematics it is given.

use biped_firmware::estimator::Estimate;
use biped_firmware::walk::{gait_for_speed, Gait, Leg, WalkConfig, Walker};
use biped_firmware::Config;
use biped_model::trig::Minimax;
use biped_model::{idx, GroundContact, Integrator, Model, Params, State, Vec2};

/// The gait's post-impact state (`s = 0`, design rate), stance (left) foot at the origin
/// sunk to its static depth.
fn start_state(model: &Model<Minimax>, g: &Gait) -> State {
    let d = g.desired(g.theta_plus);
    let mut s = State::default();
    let rate = g.rate_plus;
    s.q[idx::ALPHA] = g.theta_plus + d.h[0] - 0.5 * d.h[2];
    s.qd[idx::ALPHA] = (1.0 + d.dh[0] - 0.5 * d.dh[2]) * rate;
    for (i, j) in [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R]
        .into_iter()
        .enumerate()
    {
        s.q[j] = d.h[i];
        s.qd[j] = d.dh[i] * rate;
    }
    let k = model.kinematics(&s).unwrap();
    let p = model.params();
    let sink = p.total_mass() * p.g / GroundContact::DEFAULT.stiffness;
    s.q[idx::X0] = -k.left.foot.pos.x;
    s.q[idx::Y0] = -k.left.foot.pos.y - sink;
    s.qd[idx::X0] = -k.left.foot.vel.x;
    s.qd[idx::Y0] = -k.left.foot.vel.y;
    s
}

/// Walks `speed` for up to `steps` touchdowns; returns (steps, distance m, time s).
fn walk(speed: f32, steps: u32, wcfg: WalkConfig) -> (u32, f32, f32) {
    let model = Model::<Minimax>::with_trig(Params::RABBIT).unwrap();
    let ground = GroundContact::DEFAULT;
    let cfg = Config::DEFAULT;
    let mut state = start_state(&model, &gait_for_speed(speed));
    let x_start = state.q[idx::X0];
    let mut walker = Walker::new(wcfg, Leg::Left, speed);
    let mut time = 0.0f32;
    while walker.steps() < steps && time < 60.0 {
        let kinematics = model.kinematics(&state).unwrap();
        let est = Estimate {
            state,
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
        for _ in 0..4 {
            state = Integrator::Rk4ImplicitFriction
                .step(&model, Some(&ground), &state, &out.torques, 2.5e-4)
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

#[test]
fn walks_every_speed_on_the_true_state() {
    for speed in [0.3f32, 0.5, 0.8, 1.0, 1.2] {
        let (steps, dist, time) = walk(speed, 20, WalkConfig::DEFAULT);
        println!(
            "true state {speed:.1} m/s: {steps} steps, {dist:.2} m in {time:.2} s, {:.3} m/s",
            dist / time
        );
        assert_eq!(steps, 20, "fell at {speed} m/s after {steps} steps");
        let mean = dist / time;
        assert!((mean - speed).abs() <= 0.05, "{mean} m/s for {speed} m/s");
    }
}
