//! Walking in closed loop against the simulation HAL (sensor models with noise,
//! quantisation, the servo velocity filter, the one-period torque delay): Stand -> Walk ->
//! Stand through the Robot's API, touchdown from the estimate.
//! Run with `cargo test --release -p biped-firmware --features sim --test walk_closed_loop -- --nocapture`
//! (and `-- --ignored` for the 20-seed report). `WALK_DEBUG=1` prints estimate against
//! truth every 20 ticks.
#![cfg(feature = "sim")]

use biped_firmware::sim::{SimConfig, SimHal};
use biped_firmware::walk::StepReport;
use biped_firmware::{Config, Mode, Robot, WalkCommandError};
use biped_model::{idx, GroundContact, Model, Params, Stance, Vec2};

/// A robot standing (held, then settling on its own) on a plant with `plant` parameters,
/// the robot's model being RABBIT's.
fn start_with(seed: u64, plant: Params) -> (Robot<64>, SimHal) {
    let params = Params::RABBIT;
    let cfg = Config::DEFAULT;
    let stance = Stance {
        hip_height: cfg.controller.hip_height_m,
        half_stance: 0.12,
        alpha: 0.0,
    };
    let initial = Model::new(plant)
        .and_then(|m| m.standing_state(&stance, &GroundContact::DEFAULT))
        .expect("reachable stance");
    let sim_cfg = SimConfig {
        seed,
        ..SimConfig::DEFAULT
    };
    let mut sim = SimHal::new(sim_cfg, plant, initial).expect("valid start");
    let mut robot = Robot::new(cfg, params).expect("valid params");
    sim.start_held(&mut robot);
    (robot, sim)
}

fn start(seed: u64) -> (Robot<64>, SimHal) {
    start_with(seed, Params::RABBIT)
}

/// What a walk did.
#[derive(Debug, Default)]
struct Walk {
    /// Per-step reports (the Walker's), in order.
    steps: Vec<StepReport>,
    /// Per-step speeds from the plant's truth: torso x travelled over the step's time.
    true_speeds: Vec<f32>,
    /// The mode at the end and whether it fell (Safe).
    fell: bool,
    mode: Option<Mode>,
    fault: Option<biped_firmware::Fault>,
    /// Ticks spent walking.
    walk_ticks: u32,
}

impl Walk {
    /// Mean of the last `n` steps' true speeds (m/s).
    fn mean_last(&self, n: usize) -> f32 {
        let k = self.true_speeds.len().min(n).max(1);
        let tail = &self.true_speeds[self.true_speeds.len().saturating_sub(n)..];
        tail.iter().sum::<f32>() / k as f32
    }
}

/// Per-tick hook: (tick, robot, sim) -> may push, change the command, stop.
type Hook<'a> = &'a mut dyn FnMut(u32, &mut Robot<64>, &mut SimHal, &Walk);

/// Ticks the robot and plant until `steps` touchdowns, a fall, leaving Walk after having
/// walked, or `max_ticks`.
fn run(robot: &mut Robot<64>, sim: &mut SimHal, steps: usize, max_ticks: u32, hook: Hook) -> Walk {
    let debug = std::env::var_os("WALK_DEBUG").is_some();
    let mut w = Walk::default();
    let mut last_steps = 0u32;
    let mut step_x = sim.truth().q[idx::X0];
    let mut step_t = 0u32;
    let mut walked = false;
    for tick in 0..max_ticks {
        hook(tick, robot, sim, &w);
        robot.tick(sim);
        sim.step();
        match robot.mode() {
            Mode::Walk => {
                walked = true;
                w.walk_ticks += 1;
            }
            Mode::Safe => {
                w.fell = true;
                break;
            }
            _ if walked && w.steps.len() >= steps => break,
            _ => {}
        }
        if let Some(wk) = robot.walker() {
            if wk.steps() != last_steps {
                last_steps = wk.steps();
                let x = sim.truth().q[idx::X0];
                let dt = (tick - step_t) as f32 * 1e-3;
                if let Some(r) = wk.last_step() {
                    w.steps.push(r);
                    w.true_speeds.push(if dt > 0.0 { (x - step_x) / dt } else { 0.0 });
                    if debug {
                        println!(
                            "step {} at {tick}: {:?} true {:.3} m/s offset {:.3} tilt err {:.3} est tilt err {:.3} true rel h {:.4}",
                            last_steps,
                            r,
                            w.true_speeds.last().unwrap(),
                            wk.velocity_offset_mps(),
                            wk.tilt() - sim.truth().q[idx::ALPHA],
                            robot.estimate().state.q[idx::ALPHA] - sim.truth().q[idx::ALPHA],
                            {
                                let kt = sim.model().kinematics(sim.truth()).unwrap();
                                // The new stance foot is the one that just landed.
                                let (new_st, old_st) = match wk.stance() {
                                    biped_firmware::walk::Leg::Left => (kt.left.foot, kt.right.foot),
                                    biped_firmware::walk::Leg::Right => (kt.right.foot, kt.left.foot),
                                };
                                new_st.pos.y - old_st.pos.y
                            }
                        );
                    }
                }
                step_x = x;
                step_t = tick;
            }
        } else if walked && w.steps.is_empty() {
            break;
        }
        if debug && robot.mode() == Mode::Walk && tick % std::env::var("WALK_EVERY").ok().and_then(|v| v.parse().ok()).unwrap_or(20) == 0 {
            let e = robot.estimate();
            let t = sim.truth();
            let kt = sim.model().kinematics(t).unwrap();
            println!(
                "t {tick} q {:.2?} s {:.2} a {:.3}/{:.3} ad {:.2}/{:.2} hipv {:.2} formula {:.2} footvx {:.2} {:.2} feet y {:.3} {:.3} est {:.3} {:.3} c {:?} dbg {:.2?} qd {:.1?}/{:.1?} tq {:.0?}",
                &t.q[3..],
                robot.walker().map_or(-1.0, |w| w.phase()),
                robot.walker().map_or(0.0, |w| w.tilt()),
                t.q[idx::ALPHA],
                e.state.qd[idx::ALPHA],
                t.qd[idx::ALPHA],
                kt.hip.vel.x,
                {
                    let th = t.q[idx::ALPHA] - t.q[idx::BETA_R];
                    let sh = th + t.q[idx::GAMMA_R];
                    let w = t.qd[idx::ALPHA] - t.qd[idx::BETA_R];
                    (0.4 * th.cos() + 0.4 * sh.cos()) * w + 0.4 * sh.cos() * t.qd[idx::GAMMA_R]
                },
                kt.left.foot.vel.x,
                kt.right.foot.vel.x,
                kt.left.foot.pos.y,
                kt.right.foot.pos.y,
                e.kinematics.left.foot.pos.y,
                e.kinematics.right.foot.pos.y,
                e.contact,
                robot.walker().map(|w| w.dbg),
                &e.state.qd[3..],
                &t.qd[3..],
                robot.telemetry().latest().map(|r| r.torques.to_array()),
            );
        }
        if w.steps.len() >= steps && robot.mode() == Mode::Walk && !matches!(robot.walk_request(), None) {
            break;
        }
    }
    w.mode = Some(robot.mode());
    w.fault = robot.fault();
    w
}

fn no_hook() -> impl FnMut(u32, &mut Robot<64>, &mut SimHal, &Walk) {
    |_, _, _, _| {}
}

/// From a settled stand, walk at `speed` for `steps` steps.
fn walk_from_stand(seed: u64, plant: Params, speed: f32, steps: usize) -> Walk {
    let (mut robot, mut sim) = start_with(seed, plant);
    robot.request_walk(speed).expect("in range");
    let mut h = no_hook();
    run(&mut robot, &mut sim, steps, 1500 + 1000 * steps as u32, &mut h)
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

/// Stand -> Walk only after the stand has settled.
#[test]
fn walk_starts_only_after_the_stand_has_settled() {
    let (mut robot, mut sim) = start(1);
    robot.request_walk(0.8).expect("in range");
    let mut entered = None;
    for tick in 0..2000u32 {
        robot.tick(&mut sim);
        sim.step();
        if robot.mode() == Mode::Walk && entered.is_none() {
            entered = Some(tick);
        }
    }
    let at = entered.expect("never walked");
    assert!(at >= Config::DEFAULT.walk_settle_ticks, "walked after {at} ticks");
}

/// Acceptance 1: 0.8 m/s from a settled stand, 200 steps without a fall, seeds 1..=5.
#[test]
fn walks_200_steps_at_0_8_from_a_stand() {
    for seed in 1..=5u64 {
        let w = walk_from_stand(seed, Params::RABBIT, 0.8, 200);
        println!(
            "seed {seed}: {} steps, fell {} mode {:?} fault {:?}, mean of the last 20 steps {:.3} m/s (true)",
            w.steps.len(),
            w.fell,
            w.mode,
            w.fault,
            w.mean_last(20)
        );
        assert!(!w.fell && w.steps.len() >= 200, "seed {seed}: {} steps, fell {}", w.steps.len(), w.fell);
    }
}

/// Tuning probe: `WALK_SPEED`, `WALK_SEEDS`, `WALK_STEPS` from the environment.
#[test]
#[ignore]
fn probe() {
    let speed: f32 = std::env::var("WALK_SPEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0.8);
    let seeds: u64 = std::env::var("WALK_SEEDS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let steps: usize = std::env::var("WALK_STEPS").ok().and_then(|v| v.parse().ok()).unwrap_or(30);
    for seed in 1..=seeds {
        let w = walk_from_stand(seed, Params::RABBIT, speed, steps);
        let sp: Vec<String> = w.true_speeds.iter().map(|v| format!("{v:.2}")).collect();
        println!("seed {seed}: {} steps fell {} {:?} last20 {:.3} speeds {}", w.steps.len(), w.fell, w.fault.map(|f| f.reason), w.mean_last(20), sp.join(" "));
    }
}
