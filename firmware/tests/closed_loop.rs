//! Closed loop against the simulation HAL: standing, pushes, estimator accuracy.
//! Run with `cargo test -p biped-firmware --features sim --test closed_loop -- --nocapture`.
#![cfg(feature = "sim")]

use biped_firmware::sim::{SimConfig, SimHal};
use biped_firmware::{Config, Mode, Robot};
use biped_model::{idx, GroundContact, Model, Params, Stance, Vec2};

/// Standing criteria, checked on every tick after the first `SETTLE` ticks.
const MAX_TILT_RAD: f32 = 0.15;
const HIP_HEIGHT_BAND_M: (f32, f32) = (0.60, 0.85);

#[derive(Debug, Default)]
struct Run {
    ticks: u32,
    stood: bool,
    max_tilt: f32,
    min_hip: f32,
    max_hip: f32,
    max_torque: f32,
    tilt_err2: f64,
    vel_err2: f64,
    samples: u32,
    first_failure: Option<String>,
}

impl Run {
    fn tilt_rms(&self) -> f64 {
        (self.tilt_err2 / self.samples.max(1) as f64).sqrt()
    }
    fn vel_rms(&self) -> f64 {
        (self.vel_err2 / self.samples.max(1) as f64).sqrt()
    }
}

fn start(alpha0: f32, seed: u64) -> (Robot<64>, SimHal) {
    let params = Params::RABBIT;
    let cfg = Config::DEFAULT;
    let stance = Stance {
        hip_height: cfg.controller.hip_height_m,
        half_stance: 0.12,
        alpha: alpha0,
    };
    let mut initial = Model::new(params)
        .and_then(|m| m.standing_state(&stance, &GroundContact::DEFAULT))
        .expect("reachable stance");
    // A slight perturbation of the velocities too.
    initial.qd[idx::X0] = 0.05;
    initial.qd[idx::ALPHA] = -0.1;
    let sim_cfg = SimConfig {
        seed,
        ..SimConfig::DEFAULT
    };
    let mut sim = SimHal::new(sim_cfg, params, initial).expect("valid start");
    let mut robot = Robot::new(cfg, params).expect("valid params");
    sim.start_held(&mut robot);
    (robot, sim)
}

/// Runs `seconds`; applies `push` at `push_at_s`. Stops at the first failed criterion.
fn run(robot: &mut Robot<64>, sim: &mut SimHal, seconds: f32, push: Option<(f32, Vec2)>) -> Run {
    let ticks = (seconds * 1000.0) as u32;
    let settle = 20;
    let mut r = Run {
        min_hip: f32::MAX,
        ..Run::default()
    };
    for k in 0..ticks {
        if let Some((at, p)) = push {
            if k == (at * 1000.0) as u32 {
                sim.push(p);
            }
        }
        let rec = robot.tick(sim);
        for t in rec.torques.to_array() {
            assert!(t.is_finite(), "NaN torque at tick {k}");
            r.max_torque = r.max_torque.max(t.abs());
        }
        sim.step();
        r.ticks = k + 1;
        let truth = *sim.truth();
        let kin = sim.model().kinematics(&truth).expect("finite");
        let tilt = truth.q[idx::ALPHA];
        let hip = kin.hip.pos.y;
        if k >= settle {
            r.max_tilt = r.max_tilt.max(tilt.abs());
            r.min_hip = r.min_hip.min(hip);
            r.max_hip = r.max_hip.max(hip);
            let est = robot.estimate();
            let e_a = (est.state.q[idx::ALPHA] - tilt) as f64;
            let e_v = (est.state.qd[idx::X0] - truth.qd[idx::X0]) as f64;
            r.tilt_err2 += e_a * e_a;
            r.vel_err2 += e_v * e_v;
            r.samples += 1;
            let fail = if robot.mode() != Mode::Stand {
                Some(format!("mode {:?} ({:?})", robot.mode(), robot.fault()))
            } else if tilt.abs() > MAX_TILT_RAD {
                Some(format!("tilt {tilt}"))
            } else if !(HIP_HEIGHT_BAND_M.0..=HIP_HEIGHT_BAND_M.1).contains(&hip) {
                Some(format!("hip height {hip}"))
            } else {
                sim.plant_error().map(|e| format!("plant error {e:?}"))
            };
            if let Some(f) = fail {
                r.first_failure = Some(format!("t = {:.3} s: {f}", k as f32 * 1e-3));
                return r;
            }
        }
    }
    r.stood = true;
    r
}

#[test]
fn stands_30_s_from_a_perturbed_start() {
    let (mut robot, mut sim) = start(0.05, 1);
    let r = run(&mut robot, &mut sim, 30.0, None);
    println!(
        "stand 30 s: stood {} max tilt {:.4} rad, hip {:.3}..{:.3} m, max |torque| {:.1} N m",
        r.stood, r.max_tilt, r.min_hip, r.max_hip, r.max_torque
    );
    println!(
        "estimator error vs truth: torso angle RMS {:.2e} rad, base velocity RMS {:.2e} m/s",
        r.tilt_rms(),
        r.vel_rms()
    );
    println!("scheduler {:?}", robot.scheduler());
    println!("counters {:?}", robot.counters());
    assert!(r.stood, "fell: {:?}", r.first_failure);
    assert!(r.tilt_rms() < 0.01);
    assert!(r.vel_rms() < 0.05);
}

#[test]
fn recovers_from_a_5_ns_push_both_ways() {
    for dir in [1.0f32, -1.0] {
        let (mut robot, mut sim) = start(0.02, 2);
        let r = run(
            &mut robot,
            &mut sim,
            5.0,
            Some((1.0, Vec2::new(5.0 * dir, 0.0))),
        );
        println!(
            "push {:+} N s: stood {} max tilt {:.3} rad, hip {:.3}..{:.3} m, max |torque| {:.1} N m",
            5.0 * dir,
            r.stood,
            r.max_tilt,
            r.min_hip,
            r.max_hip,
            r.max_torque
        );
        assert!(r.stood, "push {}: {:?}", 5.0 * dir, r.first_failure);
    }
}

#[test]
fn largest_push_survived() {
    for dir in [1.0f32, -1.0] {
        // Bisection on the magnitude (N s) between a survived and a failed push.
        let survives = |p: f32| {
            let (mut robot, mut sim) = start(0.0, 3);
            run(
                &mut robot,
                &mut sim,
                4.0,
                Some((0.5, Vec2::new(p * dir, 0.0))),
            )
            .stood
        };
        let (mut lo, mut hi) = (0.0f32, 80.0f32);
        if survives(hi) {
            lo = hi;
        } else {
            while hi - lo > 0.25 {
                let mid = 0.5 * (lo + hi);
                if survives(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
        }
        println!("largest push survived, direction {dir:+}: {lo:.2} N s");
        assert!(lo >= 5.0);
    }
}

/// The simulated sensors and servos work on the wire's grid: every sample the sim HAL
/// reports, and every torque it applies, survives the protocol's encode and decode
/// unchanged and within range (a copied LSB that drifted from the `SignalSpec`s, as a
/// 0.02 N m torque step once did, fails here).
#[test]
fn sim_sensors_and_servos_work_on_the_wire_grid() {
    use biped_firmware::protocol::{imu_sample, joint_feedback, torque_command, SignalSpec};
    use biped_firmware::{Joint, Sensors};

    let on_grid = |spec: &SignalSpec, v: f32, what: &str| {
        let back = spec.decode(spec.encode(v));
        assert_eq!(back, v, "{what} {v} is not a {} code", spec.name);
        assert!(!spec.clips(v), "{what} {v} beyond the wire range");
    };
    let (mut robot, mut sim) = start(0.05, 4);
    for k in 0..3000u32 {
        if k == 1000 {
            // A hard push: large rates and accelerations.
            sim.push(Vec2::new(6.0, 0.0));
        }
        robot.tick(&mut sim);
        sim.step();
        let imu = sim.imu().expect("sim IMU");
        on_grid(&imu_sample::field::GYRO_Z, imu.gyro_z, "gyro");
        on_grid(&imu_sample::field::ACCEL_X, imu.accel.x, "accel x");
        on_grid(&imu_sample::field::ACCEL_Y, imu.accel.y, "accel y");
        for j in Joint::ALL {
            let s = sim.joint(j).expect("sim joint");
            on_grid(&joint_feedback::field::ANGLE, s.angle, "angle");
            on_grid(&joint_feedback::field::VELOCITY, s.velocity, "velocity");
        }
        for (t, spec) in sim.applied().torques.to_array().into_iter().zip([
            torque_command::field::HIP_LEFT,
            torque_command::field::HIP_RIGHT,
            torque_command::field::KNEE_LEFT,
            torque_command::field::KNEE_RIGHT,
        ]) {
            on_grid(&spec, t, "torque");
        }
    }
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
}
