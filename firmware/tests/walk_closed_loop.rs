//! Walking in closed loop against the simulation HAL (sensor models with noise,
//! quantisation, the servo velocity filter, the one-period torque delay): Stand -> Walk ->
//! Stand through the Robot's API (`Robot::request_walk`, Walk after
//! `Config::walk_settle_ticks`), touchdown from the estimate, never from the plant.
//!
//! Run with `cargo test --release -p biped-firmware --features sim --test walk_closed_loop -- --nocapture`;
//! `-- --ignored --nocapture` adds the 20-seed report (1000 steps each) and a tuning probe
//! (`WALK_SPEED`, `WALK_SEEDS` or `WALK_SEED_LIST`, `WALK_STEPS`). `WALK_DEBUG=1` prints every step and, every
//! `WALK_EVERY` ticks (default 20), the estimate against the truth.
//!
//! The per-step speeds asserted on are the plant's (torso x over the step's time), not
//! the Walker's own estimate; both are printed.
#![cfg(feature = "sim")]

use biped_firmware::hal::{
    ActuatorError, Actuators, Clock, ImuReading, Joint, JointCommand, JointReading, SensorError,
    Sensors,
};
use biped_firmware::protocol::WalkRefusal;
use biped_firmware::sim::{SimConfig, SimHal};
use biped_firmware::walk::{gait_for_speed, post_impact_state, Leg, StepReport};
use biped_firmware::{Config, HealthReport, Mode, Robot, WalkCommandError};
use biped_model::{idx, GroundContact, Model, Params, Stance, Vec2};

/// A robot standing (held, then on its own) on a plant with `plant` parameters, the
/// robot's own model being RABBIT's. Noise on, SimHal's defaults otherwise.
fn start_with(seed: u64, plant: Params) -> (Robot<64>, SimHal) {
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
    assert!(sim_cfg.noise);
    let mut sim = SimHal::new(sim_cfg, plant, initial).expect("valid start");
    let mut robot = Robot::new(cfg, Params::RABBIT).expect("valid params");
    sim.start_held(&mut robot);
    (robot, sim)
}

fn start(seed: u64) -> (Robot<64>, SimHal) {
    start_with(seed, Params::RABBIT)
}

/// What a walk did.
#[derive(Debug, Default)]
struct Walk {
    /// The Walker's per-step reports, in order.
    steps: Vec<StepReport>,
    /// The plant's per-step speeds: torso x velocity averaged over the step (m/s).
    true_speeds: Vec<f32>,
    /// Tick of each touchdown.
    step_ticks: Vec<u32>,
    /// Ended in Safe (a fall or a fault).
    fell: bool,
    /// No touchdown for `STALL_TICKS` while walking: standing still in Walk.
    stalled: bool,
    mode: Option<Mode>,
    fault: Option<biped_firmware::Fault>,
    /// The Walker's push-offs (its reaction to a backward push) over the walk.
    push_offs: u32,
    /// The Walker's steps on a faster gait after a forward push.
    forward_steps: u32,
}

/// Three seconds without a touchdown while walking is a stall.
const STALL_TICKS: u32 = 3000;

impl Walk {
    /// Mean of the last `n` steps' plant speeds (m/s).
    fn mean_last(&self, n: usize) -> f32 {
        let tail = &self.true_speeds[self.true_speeds.len().saturating_sub(n)..];
        tail.iter().sum::<f32>() / tail.len().max(1) as f32
    }

    fn ok(&self, steps: usize) -> bool {
        !self.fell && !self.stalled && self.steps.len() >= steps
    }
}

/// Per-tick hook, before the robot's tick: may push the plant or change the command.
type Hook<'a> = &'a mut dyn FnMut(u32, &mut Robot<64>, &mut SimHal, &Walk);

/// Ticks the robot and plant until `steps` touchdowns, a fall, a stall, leaving Walk
/// after having walked, or `max_ticks`.
fn run(robot: &mut Robot<64>, sim: &mut SimHal, steps: usize, max_ticks: u32, hook: Hook) -> Walk {
    let debug = std::env::var_os("WALK_DEBUG").is_some();
    let every: u32 = std::env::var("WALK_EVERY")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let mut w = Walk::default();
    let mut last_steps = 0u32;
    let mut step_t = None;
    let mut walked = false;
    let mut vx_sum = 0.0f64;
    let mut vx_n = 0u32;
    for tick in 0..max_ticks {
        hook(tick, robot, sim, &w);
        robot.tick(sim);
        sim.step();
        if walked {
            vx_sum += f64::from(sim.truth().qd[idx::X0]);
            vx_n += 1;
        }
        match robot.mode() {
            Mode::Walk if !walked => {
                walked = true;
                step_t = Some(tick);
            }
            Mode::Walk => {}
            Mode::Safe => {
                w.fell = true;
                break;
            }
            _ if walked => break,
            _ => {}
        }
        if let Some(wk) = robot.walker() {
            w.push_offs = wk.push_offs();
            w.forward_steps = wk.forward_push_steps();
        }
        if let (Some(wk), Some(t0)) = (robot.walker(), step_t) {
            if wk.steps() != last_steps {
                last_steps = wk.steps();
                if let Some(r) = wk.last_step() {
                    w.steps.push(r);
                    w.step_ticks.push(tick);
                    // The mean of the plant's torso velocity over the step (f64 sum): the
                    // plant's f32 x loses resolution past ~100 m (at 160 m x differences
                    // read 8 % slow over a step).
                    w.true_speeds.push(if vx_n > 0 {
                        (vx_sum / f64::from(vx_n)) as f32
                    } else {
                        0.0
                    });
                    vx_sum = 0.0;
                    vx_n = 0;
                    if debug {
                        println!(
                            "step {last_steps} at {tick}: {r:?} plant {:.3} m/s gait {:.3} m/s tilt error {:.4} (estimator's {:.3}) level {:.4}",
                            w.true_speeds.last().copied().unwrap_or(0.0),
                            wk.gait_speed_mps(),
                            wk.tilt() - sim.truth().q[idx::ALPHA],
                            robot.estimate().state.q[idx::ALPHA] - sim.truth().q[idx::ALPHA],
                            wk.level_error(),
                        );
                    }
                }
                step_t = Some(tick);
            } else if tick - t0 > STALL_TICKS {
                w.stalled = true;
                break;
            }
        }
        if debug && robot.mode() == Mode::Walk && tick % every.max(1) == 0 {
            let e = robot.estimate();
            let t = sim.truth();
            let kt = sim.model().kinematics(t).unwrap();
            println!(
                "t {tick} s {:.2} tilt {:.3} est {:.3} true {:.3} | hip vx {:.2} | feet x {:.3} {:.3} stance {:?} | feet y {:.3} {:.3} est {:.3} {:.3} | q {:.2?} | qd est {:.1?} true {:.1?} | tq {:.0?}",
                robot.walker().map_or(-1.0, |w| w.phase()),
                robot.walker().map_or(0.0, |w| w.tilt()),
                e.state.q[idx::ALPHA],
                t.q[idx::ALPHA],
                kt.hip.vel.x,
                kt.left.foot.pos.x - kt.hip.pos.x,
                kt.right.foot.pos.x - kt.hip.pos.x,
                robot.walker().map(|w| w.stance()),
                kt.left.foot.pos.y,
                kt.right.foot.pos.y,
                e.kinematics.left.foot.pos.y,
                e.kinematics.right.foot.pos.y,
                &t.q[3..],
                &e.state.qd[2..],
                &t.qd[2..],
                robot.telemetry().latest().map(|r| r.torques.to_array()),
            );
        }
        if walked && w.steps.len() >= steps {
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

/// Settle plus a generous second per step.
fn budget(steps: usize) -> u32 {
    Config::DEFAULT.walk_settle_ticks + 1000 + 1000 * steps as u32
}

/// From a settled stand, walk at `speed` for `steps` steps.
fn walk_from_stand(seed: u64, plant: Params, speed: f32, steps: usize) -> Walk {
    let (mut robot, mut sim) = start_with(seed, plant);
    robot.request_walk(speed).expect("in range");
    let mut h = no_hook();
    run(&mut robot, &mut sim, steps, budget(steps), &mut h)
}

/// An unpushed walk (a start, a speed, a speed change) takes no push-off and no step on
/// a faster gait after a forward push: those react to pushes only.
fn assert_no_push_reaction(w: &Walk, what: &str) {
    assert_eq!(
        (w.push_offs, w.forward_steps),
        (0, 0),
        "{what}: push-offs and forward-push steps without a push"
    );
}

fn summary(w: &Walk) -> String {
    format!(
        "{} steps, fell {} ({:?}), stalled {}, plant speed over the last 20 steps {:.3} m/s, {} push-offs, {} forward-push steps",
        w.steps.len(),
        w.fell,
        w.fault.map(|f| f.reason),
        w.stalled,
        w.mean_last(20),
        w.push_offs,
        w.forward_steps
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

/// Stand -> Walk only after the stand has settled.
#[test]
fn walk_starts_only_after_the_stand_has_settled() {
    let (mut robot, mut sim) = start(1);
    robot.request_walk(0.8).expect("in range");
    let mut entered = None;
    for tick in 0..Config::DEFAULT.walk_settle_ticks + 100 {
        robot.tick(&mut sim);
        sim.step();
        if robot.mode() == Mode::Walk && entered.is_none() {
            entered = Some(tick);
        }
    }
    let at = entered.expect("never walked");
    assert!(
        at >= Config::DEFAULT.walk_settle_ticks,
        "walked after {at} ticks"
    );
}

/// Acceptance 1: 0.8 m/s from a settled stand, seeds 1..=5: 200 steps without a fall or
/// a stall for every seed, the mean plant speed over the last 20 steps within 0.05 m/s of
/// 0.8 (measured: 0.80 for each).
#[test]
fn walks_from_a_stand_at_0_8_seeds_1_to_5() {
    const MIN_STEPS: usize = 200;
    const MIN_FULL: usize = 5;
    let mut full = 0;
    let mut fewest = usize::MAX;
    for seed in 1..=5u64 {
        let w = walk_from_stand(seed, Params::RABBIT, 0.8, 200);
        println!("0.8 m/s seed {seed}: {}", summary(&w));
        assert_no_push_reaction(&w, "0.8 m/s");
        fewest = fewest.min(w.steps.len());
        let err = w.mean_last(20) - 0.8;
        assert!(err.abs() <= 0.05, "seed {seed}: speed error {err:+.3} m/s");
        if w.ok(200) {
            full += 1;
        }
    }
    println!("0.8 m/s: {full} of 5 seeds walked 200 steps, the fewest {fewest}");
    assert!(fewest >= MIN_STEPS, "a seed walked only {fewest} steps");
    assert!(full >= MIN_FULL, "{full} of 5 seeds walked 200 steps");
}

/// 1000 steps at 0.8 m/s for seeds 1..=20 without a fall or a stall (steps, falls, mean
/// speed per seed printed). In `tests/run-all.sh`.
#[test]
#[ignore = "20 seeds x 1000 steps: run by tests/run-all.sh"]
fn report_1000_steps_20_seeds() {
    let mut falls = 0;
    let mut stalls = 0;
    for seed in 1..=20u64 {
        let w = walk_from_stand(seed, Params::RABBIT, 0.8, 1000);
        let mean = w.true_speeds.iter().skip(5).sum::<f32>()
            / (w.true_speeds.len().saturating_sub(5)).max(1) as f32;
        println!(
            "seed {seed:2}: {:4} steps, fell {}, stalled {}, mean plant speed {mean:.3} m/s",
            w.steps.len(),
            w.fell,
            w.stalled
        );
        falls += usize::from(w.fell);
        stalls += usize::from(w.stalled);
    }
    println!("20 seeds x 1000 steps at 0.8 m/s: {falls} falls, {stalls} stalls");
    assert_eq!(
        (falls, stalls),
        (0, 0),
        "the issue's target: 0 falls in 20 x 1000 steps"
    );
}

/// Tuning probe: `WALK_SPEED`, `WALK_SEEDS` (1..=n) or `WALK_SEED_LIST` ("3 5 9"),
/// `WALK_STEPS`, `WALK_PLANT` (`torso10`, `plus20`, `minus20`: the plant's masses) from the
/// environment.
#[test]
#[ignore]
fn probe() {
    let env = |k: &str| std::env::var(k).ok();
    let speed: f32 = env("WALK_SPEED")
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.8);
    let seeds: u64 = env("WALK_SEEDS").and_then(|v| v.parse().ok()).unwrap_or(3);
    let steps: usize = env("WALK_STEPS").and_then(|v| v.parse().ok()).unwrap_or(30);
    let list: Vec<u64> = env("WALK_SEED_LIST")
        .map(|v| {
            v.split_whitespace()
                .filter_map(|x| x.parse().ok())
                .collect()
        })
        .unwrap_or_else(|| (1..=seeds).collect());
    let r = Params::RABBIT;
    let plant = match env("WALK_PLANT").as_deref() {
        Some("torso10") => Params {
            m0: r.m0 + 10.0,
            ..r
        },
        Some("plus20") => Params {
            m0: r.m0 * 1.2,
            m1: r.m1 * 1.2,
            m2: r.m2 * 1.2,
            ..r
        },
        Some("minus20") => Params {
            m0: r.m0 * 0.8,
            m1: r.m1 * 0.8,
            m2: r.m2 * 0.8,
            ..r
        },
        _ => r,
    };
    for seed in list {
        let w = walk_from_stand(seed, plant, speed, steps);
        let sp: Vec<String> = w.true_speeds.iter().map(|v| format!("{v:.2}")).collect();
        println!("seed {seed}: {} | speeds {}", summary(&w), sp.join(" "));
    }
}

/// Acceptance 2: commanded 0.3 to 1.2 m/s by 0.1, each sustained >= 50 steps (seed 1);
/// mean plant speed over the last 20 steps within 0.05 m/s of the command (asserted for
/// every command; measured: within 0.01 but 0.4 m/s, +0.026; mean |error| 0.005). The
/// 0.3 m/s gait alone walks at 0.42 m/s; the regulation's torso lean below the slowest
/// gait brings it to 0.30.
#[test]
fn sustains_each_commanded_speed_for_50_steps() {
    let mut errors = Vec::new();
    for speed in [0.3f32, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2] {
        let w = walk_from_stand(1, Params::RABBIT, speed, 60);
        let err = w.mean_last(20) - speed;
        println!("{speed:.1} m/s: {}, error {err:+.3} m/s", summary(&w));
        assert!(w.ok(50), "{speed} m/s: {}", summary(&w));
        assert_no_push_reaction(&w, &format!("{speed} m/s"));
        assert!(err.abs() <= 0.05, "{speed} m/s: error {err:+.3} m/s");
        errors.push(err.abs());
    }
    let mean = errors.iter().sum::<f32>() / errors.len() as f32;
    println!("mean |speed error| over 0.3..=1.2 m/s: {mean:.3} m/s");
}

/// Steps from a command change until the plant's per-step speed is within 0.05 m/s of
/// the new command (and stays there for 3 steps), `None` if never.
fn speed_change(seed: u64, from: f32, to: f32) -> (Walk, Option<usize>, usize) {
    let (mut robot, mut sim) = start(seed);
    robot.request_walk(from).expect("in range");
    let change_at = 30usize;
    let mut changed = None;
    let mut hook = |_: u32, r: &mut Robot<64>, _: &mut SimHal, w: &Walk| {
        if changed.is_none() && w.steps.len() >= change_at {
            r.request_walk(to).expect("in range");
            changed = Some(w.steps.len());
        }
    };
    let w = run(
        &mut robot,
        &mut sim,
        change_at + 30,
        budget(change_at + 30),
        &mut hook,
    );
    let at = changed.unwrap_or(change_at);
    let after = w.true_speeds.get(at..).unwrap_or(&[]);
    let within = after
        .windows(3)
        .position(|s| s.iter().all(|v| (v - to).abs() <= 0.05))
        .map(|i| i + 1);
    (w, within, at)
}

/// Acceptance 3: speed changes after 30 steps: steps until the plant's per-step speed
/// is within 0.05 m/s of the new command (and stays so for 3 steps). Target: within 10
/// steps. Measured: 0.5 -> 0.8 m/s 5 (4 before the speed regulation's feed-forward),
/// 1.0 -> 1.2 m/s 4 (the ramp's step grows with the speed, and the gaits beyond 1.2
/// m/s), 0.8 -> 0.5 m/s 9 (12 before the feed-forward), all asserted within 10 (the
/// regulation's integral gain, 0.1 m/s per m/s a step, is what the stop's rest relies on;
/// at 0.2 the stop no longer comes to rest).
#[test]
fn speed_changes() {
    for (from, to, max) in [(0.5f32, 0.8f32, 10usize), (1.0, 1.2, 10), (0.8, 0.5, 10)] {
        let (w, within, at) = speed_change(1, from, to);
        let tail: Vec<String> = w
            .true_speeds
            .iter()
            .skip(at)
            .map(|v| format!("{v:.2}"))
            .collect();
        println!(
            "  per-step plant speeds after the change: {}",
            tail.join(" ")
        );
        println!(
            "{from} -> {to} m/s at step {at}: within 0.05 m/s after {within:?} steps; {}",
            summary(&w)
        );
        assert!(w.ok(at + 20), "{from} -> {to}: {}", summary(&w));
        assert_no_push_reaction(&w, &format!("{from} -> {to}"));
        let n = within.unwrap_or(usize::MAX);
        assert!(n <= max, "{from} -> {to}: {within:?} steps");
    }
}

/// Walks 20 steps at `speed`, asks to stop, then needs Stand within 10 steps and the
/// stand held 3 s, the plant at rest at the end. `Ok((ms from the request to Stand,
/// steps walked after the request))`.
fn stop_after(seed: u64, speed: f32) -> Result<(u32, u32), String> {
    let (mut robot, mut sim) = start(seed);
    robot.request_walk(speed).expect("in range");
    let mut h = no_hook();
    let w = run(&mut robot, &mut sim, 20, budget(20), &mut h);
    if !w.ok(20) {
        return Err(format!("before the stop: {}", summary(&w)));
    }
    let steps_before = robot.walker().map_or(0, |w| w.steps());
    robot.request_stop_walking();
    let debug = std::env::var_os("WALK_DEBUG").is_some();
    let mut last_steps = steps_before;
    let mut stood_at = None;
    for tick in 0..20_000u32 {
        robot.tick(&mut sim);
        sim.step();
        if let Some(wk) = robot.walker() {
            if wk.steps() != last_steps {
                last_steps = wk.steps();
                if debug {
                    println!(
                        "stopping: step {} at {tick} ms: {:?}, gait {:.2} m/s, plant {:.2} m/s",
                        wk.steps() - steps_before,
                        wk.last_step(),
                        wk.gait_speed_mps(),
                        sim.truth().qd[idx::X0]
                    );
                }
            }
        }
        if debug && tick % 10 == 0 {
            let t = sim.truth();
            let kt = sim.model().kinematics(t).unwrap();
            println!(
                "t {tick} {:?} est tilt {:.3} vx {:.2} hip y {:.3} feet x {:.3} {:.3} y {:.3} {:.3} q {:.2?}",
                robot.mode(),
                robot.estimate().state.q[idx::ALPHA],
                t.qd[idx::X0],
                kt.hip.pos.y,
                kt.left.foot.pos.x - kt.hip.pos.x,
                kt.right.foot.pos.x - kt.hip.pos.x,
                kt.left.foot.pos.y,
                kt.right.foot.pos.y,
                &t.q[2..]
            );
        }
        match robot.mode() {
            Mode::Stand if stood_at.is_none() => stood_at = Some(tick),
            Mode::Safe => {
                return Err(format!(
                    "Safe {tick} ms after the stop request: {:?}",
                    robot.fault()
                ))
            }
            _ => {}
        }
        if let Some(t) = stood_at {
            if robot.mode() != Mode::Stand {
                return Err(format!("left Stand {} ms after", tick - t));
            }
            if tick - t >= 3000 {
                break;
            }
        } else if let Some(wk) = robot.walker() {
            if wk.steps() > steps_before + 10 {
                return Err(format!(
                    "still walking {} steps after the stop request",
                    wk.steps() - steps_before
                ));
            }
        }
    }
    let t = stood_at.ok_or("never stood")?;
    let vx = sim.truth().qd[idx::X0];
    if vx.abs() >= 0.05 {
        return Err(format!("standing but still moving at {vx:.3} m/s"));
    }
    Ok((t, last_steps - steps_before))
}

/// Runs [`stop_after`] for each `(seed, speed)` (`WALK_SPEED`, `WALK_SEED` pick some of
/// them, for tuning) and prints each; returns the failed ones.
fn stop_cases(mut cases: Vec<(u64, f32)>) -> Vec<(u64, f32)> {
    if let Some(v) = std::env::var("WALK_SPEED")
        .ok()
        .and_then(|v| v.parse::<f32>().ok())
    {
        cases.retain(|c| (c.1 - v).abs() < 1e-3);
    }
    if let Some(seed) = std::env::var("WALK_SEED")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
    {
        cases.retain(|c| c.0 == seed);
    }
    let mut failed = Vec::new();
    for (seed, speed) in cases {
        match stop_after(seed, speed) {
            Ok((t, n)) => println!(
                "stop at {speed:.1} m/s seed {seed}: Stand {t} ms and {n} steps after the request, held 3 s"
            ),
            Err(e) => {
                println!("stop at {speed:.1} m/s seed {seed}: FAILED: {e}");
                failed.push((seed, speed));
            }
        }
    }
    println!("stops failed: {failed:?}");
    failed
}

/// The commanded speeds a stop is tried from: 0.3 to 1.2 m/s by 0.1.
fn stop_speeds() -> Vec<f32> {
    (3..=12).map(|i| i as f32 * 0.1).collect()
}

/// Acceptance 4: a stop request while walking: the gait slows by 0.1 m/s a step to the
/// slowest (from below 0.51 m/s through the 0.51 and 0.41 gaits first), the body comes
/// to rest in a step it cannot finish, the rear foot is put down and the stand takes
/// over (its targets rising from the walk's crouch, with more damping at first); then it
/// stands for 3 s at rest (|vx| < 0.05 m/s). Target: Stand within 10 steps of the
/// request from every speed. Met: 0.3 to 1.2 m/s by 0.1 (seed 1), 0.8 m/s seeds 1..=5
/// and 0.3, 0.4, 0.5 m/s seeds 1..=5 (Stand 2.8-3.1 s and 3 steps after the request
/// from 0.3-0.5 m/s, 1.9 s / 2 steps from 0.6, 3.3 s / 4 from 0.8, 5.3 s / 7 from 1.0,
/// 6.5 s / 9 from 1.2). Before, 0.3-0.5 m/s walked on (the slowest gait at about 0.41
/// m/s) 11 steps after the request. `--ignored stop_report_seeds`: seeds 1..=10, 100 of
/// 100 with the same step counts (Stand 2.8-3.1 s from 0.3-0.5, 1.9 from 0.6, 3.3 from
/// 0.8, 5.3 from 1.0, 6.4-6.5 from 1.2) after the speed feed-forward as before it.
#[test]
fn a_stop_request_ends_in_a_stand_that_holds() {
    let mut cases: Vec<(u64, f32)> = stop_speeds().into_iter().map(|v| (1u64, v)).collect();
    cases.extend((2..=5u64).map(|s| (s, 0.8f32)));
    cases.extend((2..=5u64).flat_map(|s| [(s, 0.3f32), (s, 0.4), (s, 0.5)]));
    let failed = stop_cases(cases);
    assert!(failed.is_empty(), "stops failed: {failed:?}");
}

/// Stops from every speed of [`stop_speeds`] over seeds 1..=10 (100 stops, about 10 s).
#[test]
#[ignore]
fn stop_report_seeds() {
    let cases: Vec<(u64, f32)> = (1..=10u64)
        .flat_map(|s| stop_speeds().into_iter().map(move |v| (s, v)))
        .collect();
    let failed = stop_cases(cases);
    assert!(failed.is_empty(), "stops failed: {failed:?}");
}

/// The stand's load estimate (SimHal, 10 s of standing): a torso payload the model does
/// not know is found and added to the model; the nominal robot and +-20 % segment
/// masses stay below the estimate's threshold, so their model keeps its masses; a reset
/// forgets the estimate.
#[test]
fn the_stand_estimates_a_torso_payload_and_a_reset_forgets_it() {
    let r = Params::RABBIT;
    let cases = [
        ("nominal", r, 0.0, 0.0),
        ("+20 % segments", r.with_mass_error(1.2, 0.0), 0.0, 0.0),
        ("-20 % segments", r.with_mass_error(0.8, 0.0), 0.0, 0.0),
        ("+10 kg torso", r.with_mass_error(1.0, 10.0), 9.0, 11.0),
    ];
    for (name, plant, lo, hi) in cases {
        let (mut robot, mut sim) = start_with(1, plant);
        for _ in 0..10_000 {
            robot.tick(&mut sim);
            sim.step();
        }
        let (payload, residual) = (robot.payload_estimate_kg(), robot.unmodelled_load_kg());
        println!("{name}: payload estimate {payload:.2} kg, residual {residual:+.2} kg");
        assert_eq!(robot.mode(), Mode::Stand, "{name}");
        assert!(
            (lo..=hi).contains(&payload),
            "{name}: payload estimate {payload} kg, not in {lo}..={hi}"
        );
        robot.reset();
        assert_eq!(robot.payload_estimate_kg(), 0.0, "{name}");
        assert_eq!(robot.unmodelled_load_kg(), 0.0, "{name}");
    }
    // A push while standing reads as a transient, not a payload: the +20 % segments'
    // residual (4.7 kg) is the nearest to the threshold.
    for impulse in [5.0f32, -5.0, 7.0, -7.0] {
        let (mut robot, mut sim) = start_with(1, r.with_mass_error(1.2, 0.0));
        let mut peak = 0.0f32;
        for t in 0..6_000 {
            if t == 3_000 {
                sim.push(Vec2::new(impulse, 0.0));
            }
            robot.tick(&mut sim);
            sim.step();
            peak = peak.max(robot.unmodelled_load_kg());
        }
        println!("+20 % segments, {impulse:+} N s push standing: residual peak {peak:.2} kg");
        assert_eq!(robot.mode(), Mode::Stand, "{impulse:+} N s");
        assert_eq!(robot.payload_estimate_kg(), 0.0, "{impulse:+} N s");
    }
}

/// Acceptance 5: the plant's masses differ from the robot's model (RABBIT): +10 kg
/// torso, and all segments +-20 %. Target: still walks (100 steps), speed within
/// 0.05 m/s, at 0.8 m/s. Met, asserted for all three. +10 kg: the stand estimates the
/// payload from its feedback (`Robot`'s load estimate, the model's torso mass then
/// carries it), the launch trim starts the walk upright with the centre of mass between
/// the feet, and the walk leans the torso forward by 0.0075 rad per estimated kg
/// (`WalkConfig::load_torso_lean_rad`). Upright, the crouched gaits' stance knee (about
/// 1.2 rad at mid-stance) held 42 kg at its 80 N m clamp early in each stance and the
/// walk fell after 1 step with the nominal model, 35 with the estimated payload;
/// leaning forward brings the ground force's line nearer the knee. Seeds 1-5, 200
/// steps: 6, 8, 10, 12 kg walk (0.800-0.823 m/s); 15 kg falls after 6-20 steps (the Robot
/// walks a payload without the speed feed-forward: with it +12 kg fell on all five seeds
/// after 57-156 steps). Seed 1, 100 steps: +10 kg 0.804 m/s, +20 % / -20 % segments
/// 0.804 / 0.801 (with the feed-forward on the payload too, 0.802 for +10 kg).
#[test]
fn walks_with_plant_mass_errors() {
    let r = Params::RABBIT;
    let cases = [
        ("+10 kg torso", r.with_mass_error(1.0, 10.0)),
        ("+20 % segments", r.with_mass_error(1.2, 0.0)),
        ("-20 % segments", r.with_mass_error(0.8, 0.0)),
    ];
    let speed = 0.8;
    for (name, plant) in cases {
        let w = walk_from_stand(1, plant, speed, 100);
        println!(
            "{name}: {}, speed error {:+.3} m/s",
            summary(&w),
            w.mean_last(20) - speed
        );
        assert!(w.ok(100), "{name}: {}", summary(&w));
        let err = w.mean_last(20) - speed;
        assert!(err.abs() <= 0.05, "{name}: speed error {err:+.3} m/s");
    }
}

/// Acceptance 6: torso pushes of +-10 N s at several phases of a step, after 20 steps at
/// `speed`: steps until the plant's per-step speed is back within 0.1 m/s of its mean
/// before the push for 3 steps (printed). Returns (recovered steps or None, fell).
fn push(seed: u64, speed: f32, impulse: f32, phase: f32) -> (Option<usize>, Walk) {
    let (mut robot, mut sim) = start(seed);
    robot.request_walk(speed).expect("in range");
    let mut pushed_at = None;
    let mut hook = |_: u32, r: &mut Robot<64>, s: &mut SimHal, w: &Walk| {
        if pushed_at.is_none() && w.steps.len() >= 20 {
            if let Some(wk) = r.walker() {
                if wk.phase() >= phase {
                    s.push(Vec2::new(impulse, 0.0));
                    pushed_at = Some(w.steps.len());
                }
            }
        }
    };
    let w = run(&mut robot, &mut sim, 40, budget(40), &mut hook);
    let at = pushed_at.unwrap_or(20);
    let before = w.true_speeds.get(at.saturating_sub(6)..at).unwrap_or(&[]);
    let reference = before.iter().sum::<f32>() / before.len().max(1) as f32;
    let after = w.true_speeds.get(at..).unwrap_or(&[]);
    let rec = after
        .windows(3)
        .position(|s| s.iter().all(|v| (v - reference).abs() <= 0.1))
        .map(|i| i + 1);
    (rec, w)
}

/// Pushes of +-10 N s at the torso at 0.8 m/s at 20 phases of a step (s = 0.025 to 0.975
/// by 0.05, seed 1): recovered = walking on and the per-step speed back within 0.1 m/s of
/// its mean before the push for 3 steps. Target: all, within 5 steps. Met: forward in 1-4
/// steps, backward in 2-4 (`push_report_seeds`: 197 of 200 over seeds 1-5 with
/// `PUSH_FINE=1`, forward pushes at s = 0.825-0.875 in 6 steps, no fall; backward over
/// seeds 6-10, `PUSH_FINE=1 PUSH_BACK=1 PUSH_FIRST_SEED=6`, 100 of 100 in 2-4 steps;
/// before the speed feed-forward, 99 of 100 walked on and 98 within 5 steps, the fall
/// seed 8's backward push at s = 0.925). Before the push-off (the swing knee extending while the rear
/// foot is still down behind the hip, `WalkConfig::push_off_energy`), every backward push
/// at s <= 0.225 or >= 0.775 fell (150 of 200 over seeds 1-5): the body stalled before
/// mid-stance and the crouched stance knee gave way (FallHipLow).
#[test]
fn recovers_from_torso_pushes() {
    let mut survived = 0;
    let mut total = 0;
    let mut failed = Vec::new();
    for impulse in [10.0f32, -10.0] {
        for i in 0..20 {
            let phase = 0.025 + 0.05 * i as f32;
            let (rec, w) = push(1, 0.8, impulse, phase);
            println!(
                "push {impulse:+} N s at s = {phase:.3}: recovered after {rec:?} steps; {}",
                summary(&w)
            );
            total += 1;
            if w.ok(40) && rec.is_some_and(|n| n <= 5) {
                survived += 1;
            } else {
                failed.push((impulse, phase));
            }
        }
    }
    println!("pushes recovered within 5 steps: {survived} of {total}");
    assert!(failed.is_empty(), "not recovered: {failed:?}");
}

/// Push probe: `PUSH_NS`, `PUSH_S`, `PUSH_SEED` from the environment; prints every 10
/// ticks from the push for 2 s the true centre of mass over the stance foot, its orbital
/// energy `vx^2 - g / y dx^2` and the walker's phase and foot aim.
#[test]
#[ignore]
fn push_probe() {
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f32>().ok());
    let impulse = env("PUSH_NS").unwrap_or(-10.0);
    let phase = env("PUSH_S").unwrap_or(0.05);
    let seed = env("PUSH_SEED").unwrap_or(1.0) as u64;
    let after = env("PUSH_AFTER").unwrap_or(20.0) as usize;
    let (mut robot, mut sim) = start(seed);
    robot.request_walk(0.8).expect("in range");
    let mut pushed_at: Option<u32> = None;
    let mut hook = |tick: u32, r: &mut Robot<64>, s: &mut SimHal, w: &Walk| {
        if pushed_at.is_none() && w.steps.len() >= after {
            if let Some(wk) = r.walker() {
                if wk.phase() >= phase {
                    s.push(Vec2::new(impulse, 0.0));
                    pushed_at = Some(tick);
                }
            }
        }
        let near = w.steps.len() + 1 >= after && pushed_at.is_none_or(|p| tick < p + 2500);
        if near && tick % env("PUSH_EVERY").map_or(10, |v| v as u32) == 0 {
            if let Some(wk) = r.walker() {
                let t = s.truth();
                let k = s.model().kinematics(t).unwrap();
                let st = match wk.stance() {
                    biped_firmware::walk::Leg::Left => (k.left.foot, k.right.foot),
                    biped_firmware::walk::Leg::Right => (k.right.foot, k.left.foot),
                };
                let dx = k.com.pos.x - st.0.pos.x;
                let y = k.com.pos.y - st.0.pos.y;
                let e = k.com.vel.x * k.com.vel.x - 9.81 / y * dx * dx;
                println!(
                    "t {tick} {} step {} s {:.3} dev {:+.3} e {:+.3} {} com dx {:+.3} y {:.3} vx {:+.3} E {:+.3} | sw dx {:+.3} y {:.3} aim {:+.3} | st x {:.3} vx {:+.3} y {:.4} | x0 {:.3} vx0 {:+.3} | err {:+.2?} | alpha {:+.3} q {:.2?} tq {:.0?}",
                    if pushed_at.is_some() { "P" } else { "-" },
                    w.steps.len(),
                    wk.phase(),
                    wk.energy_deviation(),
                    wk.orbital_energy(),
                    if wk.pushing_off() { "PO" } else { "--" },
                    dx,
                    y,
                    k.com.vel.x,
                    e,
                    st.1.pos.x - st.0.pos.x,
                    st.1.pos.y,
                    wk.foot_aim_m(),
                    st.0.pos.x,
                    st.0.vel.x,
                    st.0.pos.y,
                    t.q[0],
                    t.qd[0],
                    wk.output_errors(),
                    t.q[idx::ALPHA],
                    &t.q[3..],
                    r.telemetry().latest().map(|x| x.torques.to_array()),
                );
            }
        }
    };
    let w = run(&mut robot, &mut sim, 30, budget(30), &mut hook);
    let sp: Vec<String> = w.true_speeds.iter().map(|v| format!("{v:.2}")).collect();
    println!("{} | speeds {}", summary(&w), sp.join(" "));
    println!("plant error: {:?}", sim.plant_error());
}

/// The push table of [`recovers_from_torso_pushes`] over seeds 1..=`PUSH_SEEDS` (default
/// 5): recovered within 5 steps per seed and case, printed.
#[test]
#[ignore]
fn push_report_seeds() {
    let seeds: u64 = std::env::var("PUSH_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    let fine = std::env::var_os("PUSH_FINE").is_some();
    let phases: Vec<f32> = if fine {
        (0..20).map(|i| 0.025 + 0.05 * i as f32).collect()
    } else {
        vec![0.05, 0.25, 0.45, 0.65, 0.85]
    };
    let mut total = 0;
    let mut ok = 0;
    let impulses: &[f32] = if std::env::var_os("PUSH_BACK").is_some() {
        &[-10.0]
    } else {
        &[10.0, -10.0]
    };
    for &impulse in impulses {
        for &phase in &phases {
            let mut row = Vec::new();
            let first: u64 = std::env::var("PUSH_FIRST_SEED")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(1);
            for seed in first..first + seeds {
                let (rec, w) = push(seed, 0.8, impulse, phase);
                let good = w.ok(40) && rec.is_some_and(|n| n <= 5);
                total += 1;
                ok += usize::from(good);
                row.push(if w.fell {
                    "fell".to_string()
                } else {
                    format!("{rec:?}")
                });
            }
            println!("push {impulse:+} N s at s = {phase}: {}", row.join(" "));
        }
    }
    println!("pushes recovered within 5 steps over {seeds} seeds: {ok} of {total}");
}

/// A robot released mid-stride on the `speed` gait's orbit (a gantry's release, just after
/// a touchdown, left foot in stance): [`Robot::launch_walking`] from Idle after one tick
/// that initialises the estimator on the released state.
fn launch_mid_stride(seed: u64, speed: f32, steps: usize) -> Walk {
    let (mut robot, mut sim) = released_mid_stride(seed, speed);
    let mut h = no_hook();
    run(&mut robot, &mut sim, steps, 1000 * steps as u32, &mut h)
}

/// The robot and plant of [`launch_mid_stride`], launched and not yet ticked in Walk.
fn released_mid_stride(seed: u64, speed: f32) -> (Robot<64>, SimHal) {
    let model = Model::new(Params::RABBIT).expect("valid params");
    let p = model.params();
    let sink = p.total_mass() * p.g / GroundContact::DEFAULT.stiffness;
    let initial = post_impact_state(&model, &gait_for_speed(speed), sink).expect("orbit");
    let sim_cfg = SimConfig {
        seed,
        ..SimConfig::DEFAULT
    };
    let mut sim = SimHal::new(sim_cfg, Params::RABBIT, initial).expect("valid start");
    let mut robot: Robot<64> = Robot::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    // The SimHal samples its sensors as it steps: the first tick reads none, the
    // estimator starts again on the next (the plant runs 2 ms unpowered).
    robot.tick(&mut sim);
    sim.step();
    robot.reset();
    robot.tick(&mut sim);
    sim.step();
    if std::env::var_os("WALK_DEBUG").is_some() {
        println!(
            "released: tilt estimate {:.4} true {:.4}, estimator initialised {}",
            robot.estimate().state.q[idx::ALPHA],
            sim.truth().q[idx::ALPHA],
            robot.estimate().state.q[idx::ALPHA].is_finite()
        );
    }
    robot
        .launch_walking(speed, Leg::Left)
        .expect("launch from Idle");
    (robot, sim)
}

/// The Walker's first tilt on a mid-stride launch, from the line through the feet
/// ([`biped_firmware::walk::Walker::level_at_start`]), against the plant's torso at that
/// tick (seed 1): within 3 mrad at every speed (measured -0.7 to -2.3 mrad). Released on
/// the orbit, both feet stand at the same depth, so their apparent height difference is
/// all tilt error. The level check after a touchdown subtracts
/// `WalkConfig::touchdown_level_m` (1.6 mm: the landed foot's apparent height 5 ms into
/// a real touchdown, the new stance foot loading while the rear one unloads); taken off
/// here too it put the first tilt +1.1 to +6.9 mrad off (6.9 at 0.3 m/s, the shortest
/// step), so the start leaves it out.
#[test]
fn the_first_tilt_of_a_mid_stride_launch_is_the_plants() {
    let mut worst = 0.0f32;
    for speed in [0.3f32, 0.5, 0.8, 1.0, 1.2] {
        let (mut robot, mut sim) = released_mid_stride(1, speed);
        robot.tick(&mut sim);
        assert_eq!(robot.mode(), Mode::Walk);
        let tilt = robot.walker().expect("walking").tilt();
        let truth = sim.truth().q[idx::ALPHA];
        println!(
            "{speed:.1} m/s: first tilt {tilt:+.4} rad, plant {truth:+.4}, error {:+.4}",
            tilt - truth
        );
        worst = worst.max((tilt - truth).abs());
    }
    assert!(worst < 0.003, "first tilt off by {worst:.4} rad");
}

/// `Robot::launch_walking` mid-stride (a gantry's release on the orbit just after a
/// touchdown), 0.3 to 1.2 m/s, seed 1: 100 steps without a fall or a stall, the mean plant
/// speed over the last 20 steps within 0.05 m/s of the command (measured: 0.300, 0.505,
/// 0.801, 1.001, 1.222). The estimator's first tilt is upright (0 rad: the accelerometer
/// reads the body's own acceleration and is not believed), as much as 0.41 rad off the
/// orbit's torso; the Walker takes its first tilt from the line through the feet (both
/// down just after a touchdown). Before, only 0.8 m/s (torso 0.015 rad from upright)
/// walked: 0.3, 0.5, 1.0 and 1.2 fell within 2 steps.
#[test]
fn launches_mid_stride_at_every_speed() {
    let mut failures = Vec::new();
    for speed in [0.3f32, 0.5, 0.8, 1.0, 1.2] {
        let w = launch_mid_stride(1, speed, 100);
        let err = w.mean_last(20) - speed;
        println!(
            "mid-stride launch at {speed:.1} m/s: {}, error {err:+.3} m/s",
            summary(&w)
        );
        if !w.ok(100) || err.abs() > 0.05 {
            failures.push(format!("{speed} m/s: {}", summary(&w)));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// Torso payloads of 6 to 15 kg (the stand's load estimate acts above 5.5 kg) at 0.8 m/s,
/// seeds 1-5, 200 steps each (about 10 s): 6, 8, 10, 12 kg walk within 0.05 m/s
/// (asserted); 15 kg falls after 6-20 steps (printed: the stance knee at its clamp again).
#[test]
#[ignore]
fn payload_report_seeds() {
    let mut failed = Vec::new();
    for kg in [6.0f32, 8.0, 10.0, 12.0, 15.0] {
        for seed in 1..=5u64 {
            let w = walk_from_stand(seed, Params::RABBIT.with_mass_error(1.0, kg), 0.8, 200);
            let err = w.mean_last(20) - 0.8;
            println!(
                "+{kg} kg torso, seed {seed}: {}, speed error {err:+.3} m/s",
                summary(&w)
            );
            if kg <= 12.0 && !(w.ok(200) && err.abs() <= 0.05) {
                failed.push((kg, seed));
            }
        }
    }
    assert!(
        failed.is_empty(),
        "payloads (kg, seed) not walking: {failed:?}"
    );
}

/// SimHal keeping the Robot's last health report.
struct Reporting<'a>(&'a mut SimHal, &'a mut Option<HealthReport>);

impl Clock for Reporting<'_> {
    fn now_us(&mut self) -> u64 {
        self.0.now_us()
    }
}

impl Sensors for Reporting<'_> {
    fn imu(&mut self) -> Result<ImuReading, SensorError> {
        self.0.imu()
    }

    fn joint(&mut self, joint: Joint) -> Result<JointReading, SensorError> {
        self.0.joint(joint)
    }
}

impl Actuators for Reporting<'_> {
    fn command(&mut self, cmd: &JointCommand) -> Result<(), ActuatorError> {
        self.0.command(cmd)
    }

    fn report(&mut self, health: &HealthReport) -> Result<(), ActuatorError> {
        *self.1 = Some(*health);
        Ok(())
    }
}

/// A robot held standing whose hip stop (0.45 rad; the front hip needs about 0.5) its
/// launch trim cannot settle within, just asked to walk at 0.8 m/s: the trim keeps
/// integrating until the walk is refused after `LAUNCH_TIMEOUT_S` (5 s).
fn unsettled_walk_request() -> (Robot<64>, SimHal) {
    let (_, mut sim) = start(1);
    let mut cfg = Config::DEFAULT;
    cfg.controller.hip_range_rad.1 = 0.45;
    let mut robot = Robot::<64>::new(cfg, Params::RABBIT).expect("valid");
    sim.start_held(&mut robot);
    robot.request_walk(0.8).expect("in range");
    (robot, sim)
}

/// A stand that does not settle refuses the walk after the launch timeout (5 s of the
/// launch trim) instead of waiting for ever: here a hip stop at 0.45 rad (the stand's
/// front hip needs about 0.5) holds the torso about 0.1 rad back, beyond what the trim
/// takes out. The robot stands on, the refusal is held (a walk asked for again is refused
/// with it; `MotionStatus` carries it, `motion_command.rs`) until a stand request clears
/// it, after which a walk may be asked for again.
#[test]
fn a_stand_that_does_not_settle_refuses_the_walk() {
    let (mut robot, mut sim) = unsettled_walk_request();
    let mut refused_at = None;
    let mut report = None;
    for t in 0..8_000u32 {
        robot.tick(&mut Reporting(&mut sim, &mut report));
        sim.step();
        assert_eq!(robot.mode(), Mode::Stand, "tick {t}: {:?}", robot.fault());
        if refused_at.is_none() && robot.walk_refused().is_some() {
            refused_at = Some(t);
        }
    }
    println!(
        "refused after {refused_at:?} ticks, torso {:.3} rad",
        sim.truth().q[idx::ALPHA]
    );
    // The trim starts with the request (tick 0); refused once it has trimmed 5 s.
    assert!(
        refused_at.is_some_and(|t| (5_000..=5_002).contains(&t)),
        "{refused_at:?}"
    );
    assert_eq!(robot.walk_refused(), Some(WalkRefusal::LaunchUnsettled));
    // And the Robot says so in its health report (MotionStatus on the bus).
    let report = report.expect("reported");
    assert_eq!(report.walk_refused, Some(WalkRefusal::LaunchUnsettled));
    assert_eq!(report.mode, Mode::Stand);
    assert_eq!(robot.walk_request(), None);
    assert_eq!(
        robot.request_walk(0.8),
        Err(WalkCommandError::Refused(WalkRefusal::LaunchUnsettled))
    );
    robot.request_stand();
    assert_eq!(robot.walk_refused(), None);
    robot
        .request_walk(0.8)
        .expect("asked again after a stand request");
    assert_eq!(robot.walk_request(), Some(0.8));
}

/// A walk request withdrawn while an earlier trim fades out, asked for again and
/// withdrawn again between two ticks (before a trimmed tick ran): the fade goes on from
/// where it was instead of dropping the offsets in one tick.
#[test]
fn a_walk_request_withdrawn_twice_keeps_the_trim_fading() {
    let (mut robot, mut sim) = unsettled_walk_request();
    let mut last = robot.stand_target_offsets();
    let mut at_withdrawal = (0.0, 0.0, 0.0);
    let mut max_step = [0.0f32; 3];
    for t in 0..4_000u32 {
        match t {
            // 3 s of trimming (the refusal comes after 5 s), then withdrawn.
            3_000 => {
                at_withdrawal = last;
                robot.request_stop_walking();
            }
            // 0.1 s into the fade: asked for and withdrawn again before the next tick.
            3_100 => {
                robot.request_walk(0.8).expect("not refused");
                robot.request_stop_walking();
            }
            _ => {}
        }
        robot.tick(&mut sim);
        sim.step();
        assert_eq!(robot.mode(), Mode::Stand, "tick {t}: {:?}", robot.fault());
        let now = robot.stand_target_offsets();
        if t >= 2_900 {
            let steps = [now.0 - last.0, now.1 - last.1, now.2 - last.2];
            for (m, d) in max_step.iter_mut().zip(steps) {
                *m = m.max(d.abs());
            }
        }
        if t == 3_099 {
            assert!(
                now.0.abs() > 0.5 * at_withdrawal.0.abs(),
                "tick {t}: {now:?}"
            );
        }
        last = now;
    }
    println!("offsets at the withdrawal {at_withdrawal:?}; largest per-tick change {max_step:?}");
    assert!(
        at_withdrawal.0.abs() > 0.05,
        "the trim had something to drop: {at_withdrawal:?}"
    );
    assert_eq!(
        last,
        (0.0, 0.0, 0.0),
        "faded out 0.9 s after the withdrawal"
    );
    assert_offset_steps_bounded(max_step);
}

/// Asserts that the stand's target offsets (torso pitch, hip x, hip y) never changed by
/// more per tick than `max_step` allows: the trim integrates at 2 /s of errors of at most
/// ~0.1 (0.2e-3 per tick), and a given-up trim's ramp takes 1/500 of offsets of at most
/// 0.3 rad / 0.1 m / 0.05 m per tick. Dropped in one tick, they step by the whole offset.
fn assert_offset_steps_bounded(max_step: [f32; 3]) {
    let bound = [
        0.3 / 500.0 + 0.3e-3,
        0.1 / 500.0 + 0.3e-3,
        0.05 / 500.0 + 0.3e-3,
    ];
    for ((m, b), name) in max_step.iter().zip(bound).zip(["pitch", "hip x", "hip y"]) {
        assert!(*m <= b, "{name}: a per-tick change of {m}, over {b}");
    }
}

/// A refused walk's launch trim ramps out of the stand's targets (0.5 s) instead of
/// leaving them in one tick: in the stand of `a_stand_that_does_not_settle_refuses_the_walk`
/// (a hip stop at 0.45 rad) the trim has reached its torso pitch bound when the walk is
/// refused. Through the refusal no target offset moves by more than a bound per tick
/// (the trim's own integration, or the ramp's 1/500 of the offsets), the offsets are gone
/// 0.5 s later, and the robot stands on. (Offsets at the refusal: 0.3 rad, 0.087 m,
/// 0.0007 m; the largest per-tick change with the ramp 0.0006 rad, 0.00017 m.)
#[test]
fn a_refused_walks_trim_ramps_out_of_the_stand() {
    let (mut robot, mut sim) = unsettled_walk_request();
    let mut refused_at = None;
    let mut offsets_at_refusal = (0.0, 0.0, 0.0);
    let mut last = robot.stand_target_offsets();
    // The largest per-tick change of each offset, and of each joint torque, from 0.5 s
    // before the refusal to 1 s after it.
    let mut max_step = [0.0f32; 3];
    let mut max_torque_step = 0.0f32;
    let mut last_torques = [0.0f32; 4];
    let mut max_tilt = 0.0f32;
    for t in 0..7_000u32 {
        let rec = robot.tick(&mut sim);
        sim.step();
        assert_eq!(robot.mode(), Mode::Stand, "tick {t}: {:?}", robot.fault());
        let now = robot.stand_target_offsets();
        let torques = rec.torques.to_array();
        if refused_at.is_none() && robot.walk_refused().is_some() {
            refused_at = Some(t);
            offsets_at_refusal = last;
        }
        if (4_500..6_000).contains(&t) {
            let steps = [now.0 - last.0, now.1 - last.1, now.2 - last.2];
            for (m, d) in max_step.iter_mut().zip(steps) {
                *m = m.max(d.abs());
            }
            for (a, b) in torques.iter().zip(last_torques) {
                max_torque_step = max_torque_step.max((a - b).abs());
            }
        }
        if let Some(r) = refused_at {
            if t == r + 500 {
                assert_eq!(
                    now,
                    (0.0, 0.0, 0.0),
                    "tick {t}: the trim is out 0.5 s later"
                );
            }
        }
        max_tilt = max_tilt.max(sim.truth().q[idx::ALPHA].abs());
        // The fade's moving targets must not read as a payload (the stand's feedback
        // through the ramp is the load estimate's input).
        assert_eq!(robot.payload_estimate_kg(), 0.0, "tick {t}");
        last = now;
        last_torques = torques;
    }
    println!(
        "refused at tick {refused_at:?}: offsets {offsets_at_refusal:?} (pitch rad, hip x, y m); \
         largest per-tick change {max_step:?}, of a torque {max_torque_step:.2} N m; max tilt {max_tilt:.3} rad"
    );
    let r = refused_at.expect("refused");
    assert!((5_000..=5_002).contains(&r), "refused at {r}");
    // The trim had something to drop: a step of it would fail the bounds below.
    assert!(
        offsets_at_refusal.0.abs() > 0.1,
        "pitch offset {offsets_at_refusal:?}"
    );
    assert_offset_steps_bounded(max_step);
    // The jolt itself: dropped in one tick the offsets stepped a joint torque by 21.3 N m
    // (0.82 N m with the ramp, the stand's noise).
    assert!(
        max_torque_step < 5.0,
        "a per-tick torque change of {max_torque_step} N m"
    );
    assert!(max_tilt < 0.2, "max tilt {max_tilt}");
}

/// The speed regulation's feed-forward (`WalkConfig::speed_feed_forward`, -0.05 m/s at
/// 0.8) is the offset its integral settles at on the simulated nominal plant, so with it
/// the integral (`Walker::velocity_offset_mps`) stays near 0: 30 steps from a stand at
/// 0.8 m/s, seeds 1-3, |integral| < 0.02 m/s (measured -0.003, -0.004, -0.003). Without
/// the feed-forward (the default's offsets set to 0) the integral has to carry the offset
/// itself and this fails (seed 1: -0.049).
#[test]
fn the_speed_integral_stays_near_zero_with_the_feed_forward() {
    for seed in 1..=3u64 {
        let (mut robot, mut sim) = start(seed);
        robot.request_walk(0.8).expect("in range");
        let mut h = no_hook();
        let w = run(&mut robot, &mut sim, 30, budget(30), &mut h);
        assert!(w.ok(30), "seed {seed}: {}", summary(&w));
        let integral = robot.walker().map(|wk| wk.velocity_offset_mps());
        println!("seed {seed}: integral after 30 steps {integral:?} m/s");
        let integral = integral.expect("still walking");
        assert!(
            integral.abs() < 0.02,
            "seed {seed}: integral {integral:+.4} m/s"
        );
    }
}
