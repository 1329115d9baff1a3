//! The host simulator in closed loop: the firmware (through its own CAN HAL on the
//! simulated bus) standing and taking a push; a joint PD written here on the protocol's
//! `CanLink` standing too (the plant and bus hold a robot up independently of the
//! firmware's controller); no controller: the robot collapses.

use std::path::PathBuf;

use biped_firmware::protocol::{self, CanLink, Joint, Message};
use biped_firmware::{FaultReason, Mode};
use biped_host_sim::bus::SimCan;
use biped_host_sim::firmware::FirmwareController;
use biped_host_sim::run::{run, RunOptions, Summary};
use biped_host_sim::scenario::{Scenario, ScenarioParams};
use biped_host_sim::world::{World, WorldConfig};
use biped_model::{idx, FootForces, Model, Params, Vec2};

fn out_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("biped-sim-test-{}-{name}", std::process::id()))
}

fn run_scenario(scenario: Scenario, seconds: f64) -> Summary {
    run_scenario_on(scenario, seconds, None)
}

/// [`run_scenario`] on a plant with `plant` parameters (the firmware's model keeping
/// RABBIT's), if given.
fn run_scenario_on(scenario: Scenario, seconds: f64, plant: Option<Params>) -> Summary {
    let params = ScenarioParams::default();
    let mut cfg = WorldConfig::default();
    scenario.apply(&params, &mut cfg);
    let fw = FirmwareController::new(&cfg).expect("firmware");
    if let Some(p) = plant {
        cfg.firmware_params = Some(cfg.plant.params);
        cfg.plant.params = p;
    }
    // (Its own directory: the tests run in parallel, each removing its files.)
    let out = match plant {
        Some(_) => out_dir(&format!("{}-plant", scenario.name())),
        None => out_dir(scenario.name()),
    };
    let s = run(
        cfg,
        &RunOptions {
            duration: seconds,
            out: out.clone(),
            trace_every: 10,
            progress: false,
            stop_after_fall: Some(0.5),
            scenario,
            params,
        },
        Box::new(fw),
    )
    .expect("run");
    for f in ["trace.csv", "summary.json", "plot.svg"] {
        assert!(out.join(f).metadata().expect(f).len() > 100, "{f}");
    }
    let _ = std::fs::remove_dir_all(out);
    s
}

#[test]
fn firmware_stands_through_the_can_hal() {
    let s = run_scenario(Scenario::Stand, 4.0);
    print!("{}", s.text());
    assert!(s.stood, "{}", s.text());
    assert!(s.max_tilt_deg < 2.0, "{}", s.text());
    assert_eq!(s.controller.mode, Mode::Stand);
    assert!(s.estimator_rms.alpha < 0.01, "{:?}", s.estimator_rms);
    assert!(s.estimator_rms.joint_angle < 1e-3, "{:?}", s.estimator_rms);
    // Every period: one command, one IMU sample, four feedback frames, on a bus
    // loaded about 60 %.
    assert_eq!(s.world.torque_commands, 4000);
    assert_eq!(s.world.imu.samples_sent, 4000);
    assert!(s.bus_load > 0.5 && s.bus_load < 0.75, "{}", s.bus_load);
    assert_eq!(s.world.invalid_frames.total(), 0);
}

/// +10 kg on the plant's torso, not in the firmware's model: the stand estimates the load
/// from its feedback and adds it to the model's torso mass (`Robot`'s load estimate).
/// Without it the stand drifted back onto the rear foot and fell at 2.2 s. Measured:
/// largest tilt 2.9 deg standing 10 s, 5.2 deg through the default 5 N s push (2.2 and 5.1
/// before the estimate waited 0.15 s over its threshold, which keeps a push on a robot with
/// +20 % segment masses from reading as a payload).
#[test]
fn a_torso_payload_the_model_does_not_know_stands() {
    let plant = Params::RABBIT.with_mass_error(1.0, 10.0);
    for (scenario, max_tilt_deg) in [(Scenario::Stand, 3.0), (Scenario::Push, 6.0)] {
        let s = run_scenario_on(scenario, 10.0, Some(plant));
        print!("{}", s.text());
        assert!(s.stood, "{}", s.text());
        assert!(s.max_tilt_deg < max_tilt_deg, "{}", s.text());
        assert_eq!(s.controller.mode, Mode::Stand);
    }
}

/// The firmware's counters reach `summary.json` as objects with one number per counter
/// (not as a `Debug` string), and its mode and fault as typed values.
#[test]
fn the_summary_holds_the_firmware_counters_as_json_objects() {
    let s = run_scenario(Scenario::ServoFault, 4.5);
    let json = serde_json::to_value(&s).expect("summary");
    let counters = &json["controller_counters"];
    println!("{}", serde_json::to_string(counters).expect("counters"));
    let link = &counters["link"];
    assert!(
        link["rx_frames"].as_u64().expect("rx_frames") > 4000,
        "{link}"
    );
    // Every command it sent, and its own housekeeping frames.
    let tx_sent = link["tx_sent"].as_u64().expect("tx_sent");
    assert!(tx_sent >= s.world.torque_commands, "{link}");
    assert!(
        counters["robot"]["servo_fault"]
            .as_u64()
            .expect("servo_fault")
            > 0,
        "{counters}"
    );
    assert_eq!(
        counters["scheduler"]["ticks"].as_u64(),
        Some(4500),
        "{counters}"
    );
    assert_eq!(json["controller"]["mode"], "Safe");
    assert_eq!(
        json["controller"]["fault"]["reason"],
        serde_json::json!({ "ServoFault": "KneeRight" })
    );
}

#[test]
fn firmware_recovers_from_the_default_push() {
    let s = run_scenario(Scenario::Push, 5.0);
    print!("{}", s.text());
    assert!(s.stood, "{}", s.text());
    assert!(s.max_tilt_deg > 1.0, "the push did something: {}", s.text());
}

#[test]
fn firmware_detects_a_servo_fault() {
    let s = run_scenario(Scenario::ServoFault, 6.0);
    print!("{}", s.text());
    let fault = s.controller.fault.expect("fault latched");
    assert_eq!(
        fault.reason,
        FaultReason::ServoFault(biped_firmware::Joint::KneeRight)
    );
    let p = ScenarioParams::default();
    let t = fault.time;
    assert!(t >= p.fault_time + 2.0 && t < p.fault_time + 2.01, "{t}");
}

#[test]
fn a_joint_pd_on_the_bus_holds_the_plant_up() {
    let mut w = World::new(WorldConfig::default()).expect("world");
    let can = SimCan::firmware();
    w.attach_firmware(can.clone());
    let mut link: CanLink<SimCan, 8> = CanLink::new(can);
    let s0 = *w.plant().state();
    let model = Model::new(Params::RABBIT).expect("model");
    let half = 0.5 * Params::RABBIT.total_mass() * Params::RABBIT.g;
    let f = FootForces {
        left: Vec2::new(0.0, half),
        right: Vec2::new(0.0, half),
    };
    let hold = model
        .inverse_dynamics(&s0, &[0.0; 7], &f)
        .expect("id")
        .torques
        .to_array();
    let coords = [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R];
    let (mut ax, mut ay) = (0.0, 0.0);
    for k in 0..3000u32 {
        w.begin_period().expect("plant");
        link.poll(w.controller_time_us());
        let mut t = [0.0f32; 4];
        for (i, j) in Joint::ALL.iter().enumerate() {
            if let Some(fb) = link.joint_feedback(*j) {
                let e = s0.q[coords[i]] - fb.value.angle_rad();
                t[i] = hold[i] + 400.0 * e - 15.0 * fb.value.velocity_rad_s();
            }
        }
        let c = protocol::TorqueCommand::new(t, k as u8, true).expect("finite");
        link.send(&Message::TorqueCommand(c)).expect("queued");
        link.flush();
        w.end_period().expect("plant");
        if k >= 2000 {
            ax += w.record().imu.accel_x / 1000.0;
            ay += w.record().imu.accel_y / 1000.0;
        }
    }
    let s = w.plant().state();
    assert!((s.q[idx::Y0] - s0.q[idx::Y0]).abs() < 0.01, "{:?}", s.q);
    assert!(s.q[idx::ALPHA].abs() < 0.02, "{:?}", s.q);
    // The ideal IMU at rest reads gravity on average (no integrator chatter in the
    // foot forces).
    assert!((ay - 9.81).abs() < 0.1 && ax.abs() < 0.1, "{ax} {ay}");
    assert_eq!(link.counters().seq_lost, 0);
}

#[test]
fn without_a_controller_the_robot_collapses() {
    let mut w = World::new(WorldConfig::default()).expect("world");
    let y0 = w.plant().state().q[idx::Y0];
    for _ in 0..800 {
        w.begin_period().expect("plant");
        w.end_period().expect("plant");
    }
    assert!(w.plant().state().q[idx::Y0] < y0 - 0.2);
    // The servos never got a command: they report disabled, not a timeout.
    assert_eq!(w.stats().servos[0].timeout_periods, 0);
}

#[test]
fn runs_are_deterministic_per_seed() {
    let trace = |seed: u64| {
        let mut cfg = WorldConfig {
            seed,
            ..WorldConfig::default()
        };
        Scenario::SensorFault.apply(
            &ScenarioParams {
                fault_time: 0.1,
                ..ScenarioParams::default()
            },
            &mut cfg,
        );
        let mut fw = FirmwareController::new(&cfg).expect("firmware");
        let mut w = World::new(cfg).expect("world");
        biped_host_sim::controller::Controller::attach(&mut fw, &mut w);
        let mut out = Vec::new();
        for _ in 0..1500 {
            w.begin_period().expect("plant");
            biped_host_sim::controller::Controller::tick(&mut fw, w.controller_time_us());
            w.end_period().expect("plant");
            out.push(*w.plant().state());
        }
        (out, w.stats().bus.lost)
    };
    let (a, lost_a) = trace(3);
    let (b, lost_b) = trace(3);
    assert_eq!(a, b);
    assert_eq!(lost_a, lost_b);
    assert!(lost_a > 0, "the loss window was in the run");
    let (c, _) = trace(4);
    assert_ne!(a, c, "another seed, other noise");
}
