//! Walking in closed loop against the simulation HAL (sensor models, quantisation, the
//! one-period torque delay): Stand -> Walk -> Stand through the Robot's API.
//! Run with `cargo test --release -p biped-firmware --features sim --test walk_closed_loop -- --nocapture`.
#![cfg(feature = "sim")]

use biped_firmware::sim::{SimConfig, SimHal};
use biped_firmware::{Config, Mode, Robot, WalkCommandError};
use biped_model::{idx, GroundContact, Model, Params, Stance};

fn start(seed: u64) -> (Robot<64>, SimHal) {
    let params = Params::RABBIT;
    let cfg = Config::DEFAULT;
    let stance = Stance {
        hip_height: cfg.controller.hip_height_m,
        half_stance: 0.12,
        alpha: 0.0,
    };
    let initial = Model::new(params)
        .and_then(|m| m.standing_state(&stance, &GroundContact::DEFAULT))
        .expect("reachable stance");
    let sim_cfg = SimConfig {
        seed,
        ..SimConfig::DEFAULT
    };
    let mut sim = SimHal::new(sim_cfg, params, initial).expect("valid start");
    let mut robot = Robot::new(cfg, params).expect("valid params");
    sim.start_held(&mut robot);
    (robot, sim)
}

/// A walk launched mid-stride on the gait's orbit: steps, fault, distance, time.
fn launched(speed: f32, seconds: f32, seed: u64) -> (u32, Option<biped_firmware::Fault>, f32, f32) {
    let params = Params::RABBIT;
    let model = Model::<biped_model::trig::Minimax>::with_trig(params).unwrap();
    let sink = params.total_mass() * params.g / GroundContact::DEFAULT.stiffness;
    let initial = biped_firmware::walk::post_impact_state(
        &model,
        &biped_firmware::walk::gait_for_speed(speed),
        sink,
    )
    .unwrap();
    let sim_cfg = SimConfig {
        seed,
        noise: std::env::var_os("WALK_NOISE_OFF").is_none(),
        encoder_bits: std::env::var("WALK_ENC")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(SimConfig::DEFAULT.encoder_bits),
        ..SimConfig::DEFAULT
    };
    let mut sim = SimHal::new(sim_cfg, params, initial).expect("valid start");
    let mut robot = Robot::<64>::new(Config::DEFAULT, params).expect("valid params");
    robot
        .launch_walking(speed, biped_firmware::walk::Leg::Left)
        .unwrap();
    let x0 = sim.truth().q[idx::X0];
    let mut ticks = 0;
    let _ = &model;
    for _ in 0..(seconds * 1000.0) as u32 {
        robot.tick(&mut sim);
        sim.step();
        if robot.mode() != Mode::Walk {
            break;
        }
        ticks += 1;
        if std::env::var_os("WALK_DEBUG").is_some() && ticks % 20 == 0 {
            let e = robot.estimate();
            let t = sim.truth();
            let kt = model.kinematics(t).unwrap();
            println!(
                "t {ticks} alpha est {:.3} true {:.3} | swing h est {:.3} true {:.3} | qd est {:?} true {:?} tq {:?}",
                e.state.q[idx::ALPHA],
                t.q[idx::ALPHA],
                e.kinematics.right.foot.pos.y - e.kinematics.left.foot.pos.y,
                kt.right.foot.pos.y - kt.left.foot.pos.y,
                &e.state.qd[2..],
                &t.qd[2..],
                robot.telemetry().latest().map(|r| r.torques),
            );
        }
    }
    let steps = robot.walker().map_or(0, |w| w.steps());
    (
        steps,
        robot.fault(),
        sim.truth().q[idx::X0] - x0,
        ticks as f32 * 1e-3,
    )
}

#[test]
fn out_of_range_walking_speeds_are_refused() {
    let (mut robot, _sim) = start(1);
    for v in [f32::NAN, f32::INFINITY, -0.5, 0.0, 5.0] {
        assert!(matches!(
            robot.request_walk(v),
            Err(WalkCommandError::SpeedOutOfRange(_))
        ));
    }
    assert!(robot.walker().is_none());
}

/// Stand -> Walk after the stand has settled; whatever happens next, the robot is never
/// left walking out of control: it walks, or a fall or fault latches Safe with its
/// reason. (Today it falls within the first step in closed loop: see the report printed.)
#[test]
fn walk_starts_from_a_settled_stand_and_a_fall_goes_safe() {
    let (mut robot, mut sim) = start(1);
    robot.request_walk(0.8).expect("in range");
    let mut entered_walk_at = None;
    for tick in 0..3000u32 {
        robot.tick(&mut sim);
        sim.step();
        if robot.mode() == Mode::Walk && entered_walk_at.is_none() {
            entered_walk_at = Some(tick);
        }
        if robot.mode() == Mode::Safe {
            break;
        }
    }
    let at = entered_walk_at.expect("never walked");
    assert!(
        at >= Config::DEFAULT.walk_settle_ticks,
        "walked after {at} ticks"
    );
    match robot.mode() {
        Mode::Walk => {}
        Mode::Safe => {
            let f = robot.fault().expect("Safe latches a fault");
            println!(
                "from stand at 0.8 m/s: Safe after {} ms walking: {:?}",
                f.time_us / 1000 - u64::from(at),
                f.reason
            );
            assert!(robot.walker().is_none());
        }
        m => panic!("ended in {m:?}"),
    }
}

/// Launched mid-stride on the gait's orbit (no standing start): printed figures only.
#[test]
fn launched_walk_report() {
    for speed in [0.3f32, 0.8, 1.2] {
        let (steps, fault, dist, time) = launched(speed, 12.0, 1);
        println!(
            "launched {speed} m/s: {steps} steps, fault {fault:?}, {dist:.2} m in {time:.2} s"
        );
        assert!(steps > 0 || fault.is_some(), "neither walked nor faulted");
    }
}
