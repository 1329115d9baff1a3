//! Acceptance: the walking targets (issue 9) through `biped-sim`'s walking
//! scenarios: the firmware in closed loop on the simulated bus, commanded by the host
//! tool's `MotionCommand`s, with today's sensor noise, bus and servos; every figure from
//! the plant's truth (`Summary::gait`, `steps.csv`).
//!
//! Each target is its own test. Where a target is met the test asserts it; where it is
//! missed the test asserts the level achieved today (so that it cannot get worse
//! unnoticed), names the target and prints `TARGET MISSED` with the measured figure.
//! Missed today: cost of transport 0.115 (target 0.10); over seeds 1-300
//! (`push_report_seeds`) 6 seeds fall at a 10 N s push and 1452 of 1480 pushes recover
//! within 5 steps (seeds 301-600: 9, 1441 of 1473; 11, 1369 of 1475 and 19, 1340 of 1449
//! before the speed regulation's feed-forward and the longer push-off).
//!
//! The default tests are bounded (a few seconds of CPU each); the full-length targets
//! (20 seeds x 1000 steps) are `#[ignore]`d: `cargo test --release -p biped-tests --test
//! host_sim_walking -- --include-ignored --nocapture`.

use std::path::PathBuf;

use biped_firmware::protocol::MotionMode;
use biped_firmware::Mode;
use biped_host_sim::firmware::FirmwareController;
use biped_host_sim::gait::GaitSummary;
use biped_host_sim::host::PlanStep;
use biped_host_sim::run::{run, RunOptions, Summary};
use biped_host_sim::scenario::{Scenario, ScenarioParams, SPEED_PROFILE, WALK_START_S};
use biped_host_sim::time::ns_from_secs;
use biped_host_sim::trace::mode_code;
use biped_host_sim::world::WorldConfig;
use biped_model::Params;

/// The speed-tracking tolerance (m/s).
const SPEED_TOLERANCE: f64 = 0.05;
/// The steps the profile's 1.2 -> 0.3 m/s change takes to converge, asserted (target 10, met).
const ACHIEVED_1_2_TO_0_3_STEPS: u32 = 10;
/// The cost of transport achieved at 0.8 m/s, asserted (measured 0.115; target 0.10).
const ACHIEVED_COT: f64 = 0.12;

fn out_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("biped-walking-{}-{name}", std::process::id()))
}

/// One walking run, its summary and its `steps.csv` rows (step, time, speed, command).
fn walk(
    name: &str,
    scenario: Scenario,
    duration: f64,
    seed: u64,
    params: ScenarioParams,
) -> (Summary, Vec<[f64; 4]>) {
    walk_on(name, scenario, duration, seed, params, None)
}

/// [`walk`] on a plant with the masses of `plant` (the firmware's model stays RABBIT's).
fn walk_on(
    name: &str,
    scenario: Scenario,
    duration: f64,
    seed: u64,
    params: ScenarioParams,
    plant: Option<Params>,
) -> (Summary, Vec<[f64; 4]>) {
    let mut cfg = WorldConfig {
        seed,
        ..WorldConfig::default()
    };
    scenario.apply(&params, &mut cfg);
    // Built before the plant's masses change, as `biped-sim run` does; the firmware's
    // model keeps the nominal masses, in the stride map's re-runs too.
    let fw = FirmwareController::new(&cfg).expect("firmware");
    if let Some(p) = plant {
        cfg.firmware_params = Some(cfg.plant.params);
        cfg.plant.params = p;
    }
    let out = out_dir(&format!("{name}-{seed}"));
    let s = run(
        cfg,
        &RunOptions {
            duration,
            out: out.clone(),
            trace_every: 100,
            progress: false,
            stop_after_fall: Some(0.5),
            scenario,
            params,
        },
        Box::new(fw),
    )
    .expect("run");
    let csv = std::fs::read_to_string(out.join("steps.csv")).expect("steps.csv");
    let rows = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap_or(f64::NAN);
            [num(0), num(1), num(5), num(6)]
        })
        .collect();
    let _ = std::fs::remove_dir_all(out);
    (s, rows)
}

fn gait(s: &Summary) -> &GaitSummary {
    s.gait.as_ref().expect("a walking run has gait metrics")
}

fn no_stride_map() -> ScenarioParams {
    ScenarioParams {
        stride_map: false,
        ..ScenarioParams::default()
    }
}

/// `steps` steps at 0.8 m/s without a fall for each seed.
fn steady(seeds: std::ops::Range<u64>, steps: u32) {
    // 0.8 m/s takes about 0.57 s a step; half as much again for margin.
    let duration = WALK_START_S + f64::from(steps) * 0.57 * 1.5;
    let mut failures = Vec::new();
    for seed in seeds {
        // One folder per length: the 100- and 1000-step runs may run at once.
        let name = format!("steady-{steps}");
        let (s, _) = walk(&name, Scenario::Walk, duration, seed, no_stride_map());
        let g = gait(&s);
        println!(
            "seed {seed}: {} steps, {} falls, mean speed {:?} m/s, mode {:?}",
            g.steps, g.falls, g.mean_speed, s.controller.mode
        );
        if g.falls > 0 || g.steps < steps || s.controller.mode != Mode::Walk {
            failures.push(format!(
                "seed {seed}: {} steps (target {steps}), {} falls, ended in {:?}{}",
                g.steps,
                g.falls,
                s.controller.mode,
                s.controller
                    .fault
                    .map(|f| format!(", {:?} at {:.3} s", f.reason, f.time))
                    .unwrap_or_default()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn walks_100_steps_at_0_8_mps_for_3_seeds() {
    steady(1..4, 100);
}

#[test]
#[ignore = "20 seeds x 1000 steps: about 11,000 s of simulated walking"]
fn walks_1000_steps_at_0_8_mps_for_20_seeds() {
    steady(1..21, 1000);
}

#[test]
fn tracks_every_speed_from_0_3_to_1_2_mps_within_0_05() {
    let mut failures = Vec::new();
    for v in [0.3f32, 0.5, 0.8, 1.0, 1.2] {
        let params = ScenarioParams {
            speed_mps: v,
            ..no_stride_map()
        };
        let (s, _) = walk(&format!("speed-{v}"), Scenario::Walk, 30.0, 1, params);
        let g = gait(&s);
        println!(
            "{v:.1} m/s: {} steps, {} falls, mean speed {:?}, speed error {:?} over {} steps",
            g.steps, g.falls, g.mean_speed, g.speed_error_mean, g.speed_error_steps
        );
        // Measured: 0.007, 0.005, 0.008, 0.012, 0.036 m/s (0.017 at 0.8 before the speed
        // regulation's feed-forward; 1.2 m/s through the gaits beyond
        // it: the 1.2 gait walks at 1.08-1.11 behind the servos' lag and latency).
        let ok = g.falls == 0
            && g.speed_error_steps >= 20
            && g.speed_error_mean.is_some_and(|e| e <= SPEED_TOLERANCE);
        if !ok {
            failures.push(format!(
                "{v:.1} m/s: speed error {:?} m/s over {} steps (asserted <= {SPEED_TOLERANCE} over >= 20), {} falls",
                g.speed_error_mean, g.speed_error_steps, g.falls
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn goes_from_0_5_to_0_8_mps_within_10_steps() {
    let hold = 10.0;
    let params = ScenarioParams {
        speed_hold: hold,
        ..no_stride_map()
    };
    let duration = WALK_START_S + hold * SPEED_PROFILE.len() as f64;
    let (s, _) = walk("profile", Scenario::WalkSpeeds, duration, 1, params);
    let g = gait(&s);
    print!("{}", s.text());
    assert_eq!(g.falls, 0, "fell: {}", s.text());
    let change = g
        .speed_changes
        .iter()
        .find(|c| (c.from_mps - 0.5).abs() < 1e-3 && (c.to_mps - 0.8).abs() < 1e-3)
        .unwrap_or_else(|| panic!("no 0.5 -> 0.8 change walked: {:?}", g.speed_changes));
    let n = change
        .steps_to_converge
        .unwrap_or_else(|| panic!("0.5 -> 0.8 m/s never converged: {change:?}"));
    assert!(n <= 10, "0.5 -> 0.8 m/s took {n} steps (target 10)");
    // The other changes of the profile, walked without a fall (asserted above): 0.8 -> 1.2
    // within the target (measured 7 steps; 10 before the speed feed-forward), 1.2 -> 0.3
    // too (measured 9; 10 before it).
    let mut failures = Vec::new();
    for c in &g.speed_changes {
        if c.steps_to_converge.is_none_or(|n| n > 10) {
            println!(
                "TARGET MISSED: {:.1} -> {:.1} m/s converged in {:?} steps (target 10)",
                c.from_mps, c.to_mps, c.steps_to_converge
            );
        }
        let bound = if c.to_mps < c.from_mps && c.from_mps - c.to_mps > 0.5 {
            ACHIEVED_1_2_TO_0_3_STEPS
        } else {
            10
        };
        if c.steps_to_converge.is_none_or(|n| n > bound) {
            failures.push(format!(
                "{:.1} -> {:.1} m/s converged in {:?} steps (asserted <= {bound})",
                c.from_mps, c.to_mps, c.steps_to_converge
            ));
        }
    }
    assert_eq!(
        g.speed_changes.len(),
        SPEED_PROFILE.len() - 1,
        "{:?}",
        g.speed_changes
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The `walk-push` run of the push tests: five 10 N s pushes (signs and phases drawn
/// from `seed`) from 1.5 s into the walk, every 4 s; its summary and `steps.csv` rows.
fn walk_pushed(name: &str, seed: u64) -> (Summary, Vec<[f64; 4]>) {
    let params = ScenarioParams {
        push_ns: 10.0,
        push_time: WALK_START_S + 1.5,
        push_every: 4.0,
        push_count: 5,
        ..no_stride_map()
    };
    let duration = params.push_time + 5.0 * 4.0 + 4.0;
    walk(name, Scenario::WalkPush, duration, seed, params)
}

/// Target: +-10 N s at any phase recovered within 5 steps. Achieved: seeds 1-3 walk all
/// five pushes, each recovered within 5 steps (15 of 15; the ones near a touchdown through
/// the rear leg's push-off). Seed 3's first push, a backward one at s = 0.14 on the launch
/// ramp (0.63 m/s, 2 s into the walk), fell while the push-off ended at a 2.5 cm rise of
/// the hip with the body's orbital energy still negative; with the push-off going on while
/// the energy is low (`WalkConfig::push_off_stall_energy`) it recovers in 5 steps. Over
/// seeds 1-10 (`push_report_seeds`) 1 falls, 45 of 50 pushes recovered within 5 steps (a
/// recovery counts once 3 more steps are walked after the first step back on speed);
/// over seeds 1-300 (`PUSH_SEEDS=300`) 6 fall, 1452 of 1480 within 5; seeds 301-600
/// (`PUSH_SEED_START=301`) 9 fall, 1441 of 1473 (11 / 1369 of 1475 and 19 / 1340 of 1449
/// before the speed regulation's feed-forward and the push-off on to 0.8 of the wanted
/// energy; 27 / 1328 of 1444 and 29 / 1298 of 1428
/// before the swing hip's cap after a push-off; 31 / 1314 of 1423 and 43 / 1269 of 1400
/// before the step on a faster gait after a late forward push). Before the push-off a
/// backward push near a touchdown fell on each of the 3 seeds. Asserted is what holds:
/// no seed falls, every push recovered within 5 steps.
#[test]
fn recovers_from_10_ns_pushes_at_random_phases_within_5_steps() {
    let mut failures = Vec::new();
    let mut recovered = 0;
    let mut fallen = 0;
    for seed in 1..4u64 {
        let (s, _) = walk_pushed("push", seed);
        let g = gait(&s);
        println!(
            "seed {seed}: {} steps, {} falls, {:?}",
            g.steps, g.falls, g.pushes
        );
        if g.falls > 0 {
            fallen += 1;
            println!(
                "TARGET MISSED: seed {seed} fell at {:.3} s",
                s.fell_at.unwrap_or(f64::NAN)
            );
            continue;
        }
        for p in &g.pushes {
            match p.steps_to_recover {
                Some(n) if n <= 5 => recovered += 1,
                r => failures.push(format!(
                    "seed {seed}: push of {:+} N s at {:.3} s recovered in {r:?} steps (5)",
                    p.impulse, p.time
                )),
            }
        }
    }
    println!("pushes recovered within 5 steps on the seeds that did not fall: {recovered}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(fallen == 0, "{fallen} of 3 seeds fell (achieved: 0)");
    assert!(
        recovered >= 15,
        "{recovered} pushes recovered (achieved: 15)"
    );
}

/// Where a push fell in its step: the fraction of the step's time (between the
/// touchdowns before and after it, from `steps.csv` rows) and the time from the nearest
/// touchdown (s, negative: before it).
fn push_phase(rows: &[[f64; 4]], t: f64) -> Option<(f64, f64)> {
    let before = rows
        .iter()
        .map(|r| r[1])
        .filter(|&x| x <= t)
        .fold(f64::NAN, f64::max);
    let after = rows
        .iter()
        .map(|r| r[1])
        .filter(|&x| x > t)
        .fold(f64::NAN, f64::min);
    if !before.is_finite() {
        return None;
    }
    // A push in the step the robot fell in has no touchdown after it: the phase by the
    // step before's length.
    let len = if after.is_finite() {
        after - before
    } else {
        let prev = rows
            .iter()
            .map(|r| r[1])
            .filter(|&x| x < before)
            .fold(f64::NAN, f64::max);
        before - prev
    };
    let from_td = if after.is_finite() && after - t < t - before {
        t - after
    } else {
        t - before
    };
    (len > 0.0).then(|| ((t - before) / len, from_td))
}

/// The push scenario of [`recovers_from_10_ns_pushes_at_random_phases_within_5_steps`]
/// over `PUSH_SEEDS` seeds (default 10) from `PUSH_SEED_START` (default 1): per seed the
/// falls and each push's recovery, and per fall the push before it (its sign, the phase
/// of its step, the time from the nearest touchdown), the time to the fall and the
/// controller's fault; then the totals by sign and phase, printed (a report, nothing
/// asserted). The recovery is the confirmed one ([`biped_host_sim::gait::PushRecovery`]).
#[test]
#[ignore = "a report over more seeds"]
fn push_report_seeds() {
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let seeds = env("PUSH_SEEDS", 10);
    let start = env("PUSH_SEED_START", 1);
    let (mut fallen, mut pushes, mut recovered) = (0, 0, 0);
    // Falls by [backward, forward] push and quarter of the step.
    let mut by_phase = [[0u32; 4]; 2];
    // Pushes by sign and quarter, and those not recovered within 5 steps without a fall.
    let mut all_phase = [[0u32; 4]; 2];
    let mut slow_phase = [[0u32; 4]; 2];
    for seed in start..start + seeds {
        let (s, steps) = walk_pushed("push-report", seed);
        let g = gait(&s);
        let rows: Vec<String> = g
            .pushes
            .iter()
            .map(|p| format!("{:+.0}@{:.2}s:{:?}", p.impulse, p.time, p.steps_to_recover))
            .collect();
        println!(
            "seed {seed:3}: {} falls (at {:?} s), {}",
            g.falls,
            s.fell_at,
            rows.join(" ")
        );
        for p in &g.pushes {
            let sign = usize::from(p.impulse > 0.0);
            let q = push_phase(&steps, p.time).map_or(0, |(f, _)| ((f * 4.0) as usize).min(3));
            all_phase[sign][q] += 1;
            if p.steps_to_recover.is_none_or(|n| n > 5) && g.falls == 0 {
                slow_phase[sign][q] += 1;
            }
        }
        if let Some(t_fall) = s.fell_at {
            let last = g.pushes.iter().rfind(|p| p.time < t_fall);
            if let Some(p) = last {
                let ph = push_phase(&steps, p.time);
                let sign = usize::from(p.impulse > 0.0);
                let q = ph.map_or(0, |(f, _)| ((f * 4.0) as usize).min(3));
                by_phase[sign][q] += 1;
                println!(
                    "  FALL seed {seed}: push {:+.0} N s at {:.3} s, step phase {:.2}, {:+.3} s from a touchdown, fell {:.2} s later, {} steps after the push, fault {:?}",
                    p.impulse,
                    p.time,
                    ph.map_or(f64::NAN, |x| x.0),
                    ph.map_or(f64::NAN, |x| x.1),
                    t_fall - p.time,
                    steps.iter().filter(|r| r[1] > p.time && r[1] < t_fall).count(),
                    s.controller.fault.map(|f| f.reason),
                );
            }
        }
        if std::env::var("PUSH_PRINT_STEPS").is_ok() {
            for r in &steps {
                println!(
                    "  step {:.0} at {:.3} s: {:.3} m/s (command {:.2})",
                    r[0], r[1], r[2], r[3]
                );
            }
        }
        fallen += usize::from(g.falls > 0);
        pushes += g.pushes.len();
        recovered += g
            .pushes
            .iter()
            .filter(|p| p.steps_to_recover.is_some_and(|n| n <= 5))
            .count();
    }
    println!(
        "falls by the push before them (quarters of the step): backward {:?}, forward {:?}",
        by_phase[0], by_phase[1]
    );
    println!(
        "pushes by quarter: backward {:?}, forward {:?}; not within 5 steps on seeds that did not fall: backward {:?}, forward {:?}",
        all_phase[0], all_phase[1], slow_phase[0], slow_phase[1]
    );
    println!(
        "seeds {start}..={}: {fallen} fell; {recovered} of {pushes} pushes recovered within 5 steps",
        start + seeds - 1
    );
}

/// A stop through the bus: the host tool walks the robot at `speed` from
/// [`WALK_START_S`] for `walk_s`, then sends `MotionCommand` stand. Returns the run's
/// summary, the time from the stand command to the firmware's Stand (s, from the trace's
/// `mode`), the longest step walked before it (s; `steps.csv` ends with the walk
/// command) and the plant's mean torso speed over the run's last 3 s (m/s).
fn stop_through_the_bus(
    speed: f32,
    seed: u64,
    walk_s: f64,
    stand_s: f64,
) -> (Summary, Option<f64>, f64, f64) {
    let params = ScenarioParams {
        speed_mps: speed,
        stride_map: false,
        ..ScenarioParams::default()
    };
    let mut cfg = WorldConfig {
        seed,
        ..WorldConfig::default()
    };
    Scenario::Walk.apply(&params, &mut cfg);
    let stop_at = WALK_START_S + walk_s;
    let plan = cfg
        .host
        .as_mut()
        .expect("the walk scenario has a host tool");
    plan.steps.push(PlanStep {
        from_ns: ns_from_secs(stop_at),
        mode: MotionMode::Stand.code(),
        speed_mps: 0.0,
    });
    let fw = FirmwareController::new(&cfg).expect("firmware");
    let out = out_dir(&format!("stop-{speed}-{seed}"));
    let s = run(
        cfg,
        &RunOptions {
            duration: stop_at + stand_s,
            out: out.clone(),
            trace_every: 10,
            progress: false,
            stop_after_fall: Some(0.5),
            scenario: Scenario::Walk,
            params,
        },
        Box::new(fw),
    )
    .expect("run");
    let read = |f: &str| std::fs::read_to_string(out.join(f)).expect(f);
    let rows = |csv: &str| -> Vec<Vec<f64>> {
        csv.lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .map(|v| v.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect()
    };
    let longest_step = rows(&read("steps.csv"))
        .iter()
        .filter_map(|r| r.get(4).copied())
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    // `trace.csv`: `t`, the true `q` (x0 first), ..., `mode` last.
    let trace = rows(&read("trace.csv"));
    let stand = f64::from(mode_code(Mode::Stand));
    let stood_at = trace
        .iter()
        .find(|r| r[0] > stop_at && r.last() == Some(&stand))
        .map(|r| r[0] - stop_at);
    let x_at = |t: f64| trace.iter().find(|r| r[0] >= t).map_or(f64::NAN, |r| r[1]);
    let end = trace.last().map_or(f64::NAN, |r| r[0]);
    let mean_speed = (x_at(end) - x_at(end - 3.0)).abs() / 3.0;
    let _ = std::fs::remove_dir_all(out);
    (s, stood_at, longest_step, mean_speed)
}

/// A stop request through the bus (`MotionCommand` stand after 6 s of walking): the
/// firmware comes to Stand within 10 steps (its time to Stand under 10 of the walk's
/// longest steps) and stands at rest (mean torso speed under 0.05 m/s over the last 3 s)
/// from 0.3, 0.5, 0.8, 1.0 and 1.2 m/s (seed 1): Stand 2.29 / 2.78 / 2.90 / 5.22 / 6.55 s
/// after the command, all at rest (2.29 / 2.78 / 2.87 / 5.23 / 6.50 before the speed
/// feed-forward and the longer push-off). (Before the stop ramp's start at 0.61 m/s from the slow
/// gaits, 0.3 and 0.5 m/s reached Stand only 5.6 / 6.2 s after the command and fell
/// 0.35 s later.) No scenario of `biped-sim` stops a walk; this adds the stand
/// command to `walk`'s host plan.
#[test]
fn a_stop_through_the_bus_ends_in_a_stand_at_rest() {
    for speed in [0.3f32, 0.5, 0.8, 1.0, 1.2] {
        let (s, stood_at, step, v) = stop_through_the_bus(speed, 1, 6.0, 10.0);
        println!(
            "stop at {speed} m/s through the bus: Stand {} s after the stand command (steps up to {step:.3} s), mode {:?} at the end, fell at {:?}, mean speed over the last 3 s {v:.4} m/s",
            stood_at.map_or("never".into(), |t| format!("{t:.2}")),
            s.controller.mode,
            s.fell_at
        );
        assert!(s.fell_at.is_none(), "{speed} m/s: fell at {:?}", s.fell_at);
        assert_eq!(s.controller.mode, Mode::Stand, "{speed} m/s");
        let t = stood_at.unwrap_or(f64::INFINITY);
        assert!(
            t < 10.0 * step,
            "{speed} m/s: Stand {t} s after the stand command"
        );
        assert!(v < 0.05, "{speed} m/s: still moving at {v:.3} m/s");
    }
}

#[test]
fn the_stride_map_eigenvalue_is_at_most_0_6() {
    let (s, _) = walk("eigen", Scenario::Walk, 20.0, 1, ScenarioParams::default());
    let g = gait(&s);
    let m = g
        .stride_map
        .as_ref()
        .unwrap_or_else(|| panic!("stride map not measured: {:?}", g.stride_map_note));
    println!(
        "stride map at crossing {} ({:.3} s): |lambda| max {:.3} (at 0.5 / 1 / 2 x the perturbation {:?}, spread {:.2})",
        m.section_step, m.section_time, m.max_abs_eigenvalue, m.max_abs_by_scale, m.spread
    );
    assert!(
        m.max_abs_eigenvalue <= 0.6,
        "dominant |eigenvalue| {:.3} (target 0.6)",
        m.max_abs_eigenvalue
    );
}

/// A model-error run measures its stride map on the same closed loop: the map's re-runs
/// build their firmware from the run's configuration, whose model must keep the nominal
/// masses while the plant has the error (`WorldConfig::firmware_params`). With the
/// scaled masses in the re-runs' firmware the re-run from the start differed from the
/// run and the map was refused as not deterministic. Measured: |lambda| 3.2, poorly
/// determined (6.4 / 3.2 / 2.6 at the three perturbation sizes), though the walk itself
/// holds 0.80 m/s for 100 steps: the map of the nominal firmware on a heavier plant is
/// not the 0.6 target's (printed, not asserted).
#[test]
fn the_stride_map_of_a_mass_error_run_is_measured_on_the_runs_firmware() {
    let plant = Params::RABBIT.with_mass_error(1.2, 0.0);
    let (s, _) = walk_on(
        "eigen-mass",
        Scenario::Walk,
        20.0,
        1,
        ScenarioParams::default(),
        Some(plant),
    );
    let g = gait(&s);
    assert_eq!(g.falls, 0, "fell: {}", s.text());
    let m = g.stride_map.as_ref().unwrap_or_else(|| {
        panic!(
            "stride map not measured with +20 % segments: {:?}",
            g.stride_map_note
        )
    });
    println!(
        "+20 % segments: stride map |lambda| max {:.3} ({:?})",
        m.max_abs_eigenvalue, m.max_abs_by_scale
    );
}

#[test]
fn swings_clear_of_the_ground_within_torque_and_friction_limits() {
    let (s, _) = walk("limits", Scenario::Walk, 30.0, 1, no_stride_map());
    let g = gait(&s);
    print!("{}", s.text());
    assert_eq!(g.falls, 0, "fell");
    assert!(g.steps >= 20, "{} steps", g.steps);
    let c = g.min_midswing_clearance.expect("clearance");
    assert!(c >= 0.05, "mid-swing clearance {c:.3} m (target 0.05)");
    let peak = g.peak_torque.iter().fold(0.0f64, |a, &b| a.max(b));
    assert!(peak <= g.torque_limit, "peak torque {peak:.1} N m");
    assert!(
        g.peak_friction_ratio <= g.friction_coefficient,
        "friction ratio {:.3} > mu {:.2}",
        g.peak_friction_ratio,
        g.friction_coefficient
    );
}

#[test]
fn cost_of_transport_at_0_8_mps_0_115_achieved_against_0_10() {
    let (s, _) = walk("cot", Scenario::Walk, 30.0, 1, no_stride_map());
    let g = gait(&s);
    assert_eq!(g.falls, 0, "fell: {}", s.text());
    let cot = g.cost_of_transport.expect("cost of transport");
    println!("cost of transport at 0.8 m/s: {cot:.3} (target 0.10)");
    if cot > 0.10 {
        println!("TARGET MISSED: cost of transport {cot:.3} (target 0.10)");
    }
    assert!(
        cot <= ACHIEVED_COT,
        "cost of transport {cot:.3} (achieved {ACHIEVED_COT})"
    );
}

/// Target: +10 kg on the torso and +-20 % on the segment masses in the plant (not in the
/// firmware): still walks, speed within 0.05 m/s (0.8 m/s, 100 steps; `biped-sim run
/// --scenario walk --torso-payload-kg 10` / `--segment-mass-scale 1.2`). Met, asserted
/// for all three. +10 kg: the stand estimates the payload from its feedback and adds it
/// to the model's torso mass (`Robot`'s load estimate; without it the stand drifted
/// back and fell at 2.2 s, before the walk command), and the walk leans the torso
/// forward by 0.0075 rad per estimated kg (upright, the crouched stance knee held 42 kg
/// at its 80 N m clamp and the walk fell). Measured (seed 1): +10 kg 168 steps at
/// 0.813 m/s (error 0.028; the payload is walked without the speed feed-forward, 0.811
/// with it), +20 % segments 140 at 0.799 (0.005), -20 % 142 at 0.800 (0.003); before the
/// speed feed-forward 0.813 (0.028) / 0.802 (0.009) / 0.804 (0.006).
#[test]
fn walks_with_plant_mass_errors() {
    let r = Params::RABBIT;
    let cases = [
        ("+10 kg torso", r.with_mass_error(1.0, 10.0)),
        ("+20 % segments", r.with_mass_error(1.2, 0.0)),
        ("-20 % segments", r.with_mass_error(0.8, 0.0)),
    ];
    let steps = 100u32;
    let duration = WALK_START_S + f64::from(steps) * 0.57 * 1.5;
    let mut failures = Vec::new();
    for (name, plant) in cases {
        let (s, _) = walk_on(
            "mass",
            Scenario::Walk,
            duration,
            1,
            no_stride_map(),
            Some(plant),
        );
        let g = gait(&s);
        println!(
            "{name}: {} steps, {} falls (at {:?} s), mean speed {:?}, speed error {:?} m/s, mode {:?}, fault {:?}",
            g.steps,
            g.falls,
            s.fell_at,
            g.mean_speed,
            g.speed_error_mean,
            s.controller.mode,
            s.controller.fault.map(|f| (f.reason, f.time))
        );
        let ok = g.falls == 0
            && g.steps >= steps
            && g.speed_error_mean.is_some_and(|e| e <= SPEED_TOLERANCE);
        if !ok {
            failures.push(format!(
                "{name}: {} steps, {} falls, speed error {:?} m/s",
                g.steps, g.falls, g.speed_error_mean
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
