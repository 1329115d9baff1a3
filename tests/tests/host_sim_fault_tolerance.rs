//! Issue 13, fault tolerance, in closed loop on the host simulator: the firmware rides
//! through a lossy bus (uniform loss, bursts of total loss) on its estimator's
//! predictions, and when it must stop (a knee servo faulting) it sits down instead of
//! collapsing, measured by the plant's impact speed at every body point.
//!
//! The quick tests (a few seeds, 10-20 s) run with `cargo test`; the 20-seed 60 s
//! targets are `#[ignore]`d:
//! `cargo test -p biped-tests --test host_sim_fault_tolerance -- --ignored --nocapture`.

use std::path::PathBuf;

use biped_firmware::{Config, FaultReason, Joint, Mode, SafeAction};
use biped_host_sim::firmware::FirmwareController;
use biped_host_sim::plant::CONTACT_POINT_NAMES;
use biped_host_sim::run::{run, RunOptions, Summary};
use biped_host_sim::scenario::{Scenario, ScenarioParams};
use biped_host_sim::world::WorldConfig;

/// Index of the torso's point mass in the plant's impact records.
const TORSO: usize = 2;

/// A folder of its own for every run (tests run in parallel).
fn out_dir(name: &str, seed: u64) -> PathBuf {
    static RUNS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    std::env::temp_dir().join(format!(
        "biped-sim-ft-{}-{name}-{seed}-{n}",
        std::process::id()
    ))
}

/// Runs `scenario` for `seconds` with uniform frame loss `loss` and `seed`, on the
/// firmware configured with `fw`.
fn run_with(scenario: Scenario, seconds: f64, loss: f64, seed: u64, fw: Config) -> Summary {
    let params = ScenarioParams::default();
    let mut cfg = WorldConfig {
        seed,
        ..WorldConfig::default()
    };
    cfg.bus.loss = loss;
    cfg.bus.seed = seed;
    scenario.apply(&params, &mut cfg);
    let controller = FirmwareController::with_config(&cfg, fw).expect("firmware");
    let out = out_dir(scenario.name(), seed);
    let s = run(
        cfg,
        &RunOptions {
            duration: seconds,
            out: out.clone(),
            trace_every: 100,
            progress: false,
            stop_after_fall: Some(2.5),
            scenario,
            params,
        },
        Box::new(controller),
    )
    .expect("run");
    let _ = std::fs::remove_dir_all(out);
    s
}

/// Seeds out of `seeds` on which the robot stood `seconds` at uniform loss `loss`.
fn stands_under_loss(loss: f64, seconds: f64, seeds: std::ops::RangeInclusive<u64>) -> (u64, u64) {
    let n = seeds.clone().count() as u64;
    let mut stood = 0;
    for seed in seeds {
        let s = run_with(Scenario::Stand, seconds, loss, seed, Config::DEFAULT);
        let predicted = s.controller.predicted_samples;
        println!(
            "loss {:.0} %, seed {seed}: {} ({} frames lost, {predicted} samples predicted)",
            100.0 * loss,
            if s.stood {
                "stood".to_string()
            } else {
                format!("fell at {:?} s, fault {:?}", s.fell_at, s.controller.fault)
            },
            s.frames_lost,
        );
        stood += u64::from(s.stood);
    }
    (stood, n)
}

fn impacts_line(s: &Summary) -> String {
    CONTACT_POINT_NAMES
        .iter()
        .zip(&s.world.plant.impacts)
        .map(|(n, i)| format!("{n} {:.2}", i.max_speed))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The firmware as it was before the descent: Safe goes limp at once (one tick of
/// descent, then its timeout).
fn limp_only() -> Config {
    let mut c = Config::DEFAULT;
    c.descent.timeout_us = 1;
    c
}

#[test]
fn ten_percent_loss_stands_on_three_seeds() {
    let (stood, n) = stands_under_loss(0.10, 15.0, 1..=3);
    assert_eq!(stood, n, "10 % loss: stood on {stood} of {n} seeds");
}

#[test]
fn twenty_percent_loss_stands_on_three_seeds() {
    let (stood, n) = stands_under_loss(0.20, 10.0, 1..=3);
    assert_eq!(stood, n, "20 % loss: stood on {stood} of {n} seeds");
}

#[test]
fn bursts_of_10_ms_total_loss_every_500_ms_are_ridden_through() {
    for seed in 1..=2 {
        let s = run_with(Scenario::BusBurst, 15.0, 0.0, seed, Config::DEFAULT);
        print!("{}", s.text());
        assert!(s.stood, "{}", s.text());
        assert_eq!(s.controller.mode, Mode::Stand, "{}", s.text());
        // Every burst loses about ten periods of frames; the firmware predicted through.
        assert!(s.frames_lost > 1000, "{}", s.frames_lost);
        assert!(s.controller.predicted_samples > 100, "{}", s.text());
    }
}

#[test]
fn a_knee_servo_fault_sits_down_softly() {
    let p = ScenarioParams::default();
    let fault_time = p.fault_time + 2.0;
    for seed in 1..=3 {
        let s = run_with(Scenario::ServoFault, 8.0, 0.0, seed, Config::DEFAULT);
        let limp = run_with(Scenario::ServoFault, 8.0, 0.0, seed, limp_only());
        let torso = s.world.plant.impacts[TORSO].max_speed;
        let torso_limp = limp.world.plant.impacts[TORSO].max_speed;
        println!("seed {seed}: descent: {}", impacts_line(&s));
        println!(
            "seed {seed}: limp at once (before): {}",
            impacts_line(&limp)
        );
        println!(
            "seed {seed}: torso peak impact {torso:.2} m/s (limp at once {torso_limp:.2} m/s), down at {:?} s, limp at {:?} s",
            s.fell_at, s.controller.limp_at
        );
        let fault = s.controller.fault.expect("fault");
        assert_eq!(fault.reason, FaultReason::ServoFault(Joint::KneeRight));
        // On the ground and at rest within 2 s of the fault.
        let fell = s.fell_at.expect("it sits down");
        assert!(fell - fault_time <= 2.0, "down {fell} s");
        let rest = s.controller.limp_at.expect("at rest");
        assert!(rest - fault_time <= 2.0, "limp at {rest} s");
        assert_eq!(s.controller.safe_action, Some(SafeAction::Limp));
        assert!(torso <= 1.0, "torso hit the ground at {torso} m/s");
        // The comparison is meaningful: limp at once hits harder.
        assert!(torso_limp > 1.0, "limp collapse torso {torso_limp} m/s");
    }
}

#[test]
#[ignore = "20 seeds x 60 s: cargo test -p biped-tests --test host_sim_fault_tolerance -- --ignored --nocapture"]
fn ten_percent_loss_stands_60_s_on_20_seeds() {
    let (stood, n) = stands_under_loss(0.10, 60.0, 1..=20);
    println!("10 % loss, 60 s: stood on {stood} of {n} seeds");
    assert_eq!(stood, n);
}

#[test]
#[ignore = "20 seeds x 60 s: cargo test -p biped-tests --test host_sim_fault_tolerance -- --ignored --nocapture"]
fn twenty_percent_loss_stands_60_s_on_most_seeds() {
    let (stood, n) = stands_under_loss(0.20, 60.0, 1..=20);
    println!("20 % loss, 60 s: stood on {stood} of {n} seeds");
    assert!(2 * stood > n, "stood on {stood} of {n}");
}

#[test]
#[ignore = "20 seeds x 60 s: cargo test -p biped-tests --test host_sim_fault_tolerance -- --ignored --nocapture"]
fn bursts_stand_60_s_on_20_seeds() {
    let mut stood = 0;
    for seed in 1..=20 {
        let s = run_with(Scenario::BusBurst, 60.0, 0.0, seed, Config::DEFAULT);
        println!("bursts, seed {seed}: stood {}", s.stood);
        stood += u64::from(s.stood);
    }
    println!("bursts of 10 ms every 500 ms, 60 s: stood on {stood} of 20 seeds");
    assert_eq!(stood, 20);
}

/// The CLI and the sweep give the world and the bus the same seed: the loss pattern must
/// still change with it (it used to be `seed ^ seed = 0` for every seed).
#[test]
fn the_loss_pattern_changes_with_the_seed() {
    let lost = |seed| {
        let params = ScenarioParams::default();
        let mut cfg = WorldConfig {
            seed,
            ..WorldConfig::default()
        };
        cfg.bus.loss = 0.1;
        cfg.bus.seed = seed;
        let controller = FirmwareController::new(&cfg).expect("firmware");
        let out = out_dir("seeded", seed);
        let s = run(
            cfg,
            &RunOptions {
                duration: 0.5,
                out: out.clone(),
                trace_every: 100,
                progress: false,
                stop_after_fall: None,
                scenario: Scenario::Stand,
                params,
            },
            Box::new(controller),
        )
        .expect("run");
        let _ = std::fs::remove_dir_all(out);
        s.frames_lost
    };
    let (a, b) = (lost(1), lost(2));
    println!("frames lost: seed 1 {a}, seed 2 {b}");
    assert_ne!(a, b);
}
