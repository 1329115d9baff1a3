//! The simulator survives anything and its bus behaves like CAN: a fallen robot lies on
//! the ground (contact at every body point), garbage torques never end a run (a plant
//! error holds the state and is counted), and a flood on the lowest-priority identifier
//! from one node leaves every other node's frames alone (per-node transmit queues,
//! arbitration across their heads).

use std::collections::HashMap;

use biped_firmware::protocol::{CanFrame, Message, TorqueCommand};
use biped_firmware::Mode;
use biped_host_sim::bus::Port;
use biped_host_sim::controller::Controller;
use biped_host_sim::firmware::FirmwareController;
use biped_host_sim::plant::CONTACT_POINT_NAMES;
use biped_host_sim::time::{secs_from_ns, NS_PER_MS};
use biped_host_sim::world::{Push, World, WorldConfig, IMU_DEVICE};
use biped_model::{idx, JointTorques};

/// xorshift32: deterministic, no dependency.
fn next(seed: &mut u32) -> u32 {
    *seed ^= *seed << 13;
    *seed ^= *seed >> 17;
    *seed ^= *seed << 5;
    *seed
}

/// Uniform in `[-1, 1)`.
fn uniform(seed: &mut u32) -> f32 {
    (next(seed) as f64 / f64::from(u32::MAX) * 2.0 - 1.0) as f32
}

/// The lowest point of the robot (every joint, mass point and foot) and its name.
fn lowest_point(world: &World) -> (f32, &'static str) {
    let k = world.plant().kinematics();
    [
        ("torso", k.torso),
        ("hip", k.hip),
        ("thigh_left", k.left.thigh),
        ("knee_left", k.left.knee),
        ("shank_left", k.left.shank),
        ("foot_left", k.left.foot),
        ("thigh_right", k.right.thigh),
        ("knee_right", k.right.knee),
        ("shank_right", k.right.shank),
        ("foot_right", k.right.foot),
    ]
    .iter()
    .map(|(n, p)| (p.pos.y, *n))
    .fold((f32::MAX, ""), |a, b| if b.0 < a.0 { b } else { a })
}

fn finite(world: &World) -> bool {
    let s = world.plant().state();
    s.q.iter().chain(&s.qd).all(|v| v.is_finite())
}

#[test]
fn a_fallen_robot_rests_on_the_ground() {
    // No controller: the servos stay limp; a push topples the collapsing robot forward.
    for (push, name) in [(25.0, "forward"), (-25.0, "backward")] {
        let cfg = WorldConfig {
            pushes: vec![Push {
                time_ns: 200 * NS_PER_MS,
                impulse: [push, 0.0],
            }],
            ..WorldConfig::default()
        };
        let mut w = World::new(cfg).expect("world");
        // Lowest point over the whole fall (impacts included), and once at rest.
        let mut lowest = (f32::MAX, "");
        let mut resting = (f32::MAX, "");
        for k in 0..4000 {
            w.begin_period().expect("plant");
            w.end_period().expect("plant");
            let l = lowest_point(&w);
            if l.0 < lowest.0 {
                lowest = l;
            }
            if k >= 2500 && l.0 < resting.0 {
                resting = l;
            }
        }
        let s = *w.plant().state();
        let kinetic = w.plant().model().energy(&s).expect("energy").kinetic;
        let impacts = w.stats().plant.impacts;
        println!(
            "fallen {name}: lowest point at rest (2.5..4 s) {:.4} m ({}), during the fall {:.4} m ({}), \
             torso at {:.3} m, kinetic energy after 4 s {:.2e} J",
            resting.0, resting.1, lowest.0, lowest.1, s.q[idx::Y0], kinetic
        );
        for (n, i) in CONTACT_POINT_NAMES.iter().zip(&impacts) {
            println!(
                "  {n:>10}: {} touchdowns, max {:.2} m/s, last {:.2} m/s",
                i.touchdowns, i.max_speed, i.last_speed
            );
        }
        assert!(resting.0 >= -0.01, "{name}: {resting:?}");
        // Impacts at a few m/s sink a point into the 1e5 N/m floor for a moment.
        assert!(lowest.0 >= -0.03, "{name}: {lowest:?}");
        // It fell, and it lies still.
        assert!(s.q[idx::Y0] < 0.4, "{name}: {s:?}");
        assert!(kinetic < 0.5, "{name}: {kinetic}");
        assert_eq!(w.stats().plant.errors, 0);
        // The impact speed of every body point that hit the ground was recorded; the
        // feet stood on it from the start (no touchdown) unless they lifted off.
        let body = &impacts[2..];
        assert!(body.iter().any(|i| i.touchdowns > 0), "{impacts:?}");
        for i in body.iter().filter(|i| i.touchdowns > 0) {
            assert!(i.max_speed > 0.05 && i.max_speed < 10.0, "{impacts:?}");
            assert!(i.last_speed <= i.max_speed);
        }
    }
}

/// Garbage joint moments: ordinary, huge, absurd, NaN and infinite, zero.
fn garbage_torques(seed: &mut u32) -> JointTorques {
    JointTorques::from_array([0; 4].map(|_: i32| {
        let x = uniform(seed);
        match next(seed) % 10 {
            0..=3 => 100.0 * x,
            4 | 5 => 1e4 * x,
            6 => 1e30 * x,
            7 => f32::NAN,
            8 => f32::INFINITY * x.signum(),
            _ => 0.0,
        }
    }))
}

#[test]
fn garbage_torques_never_end_the_run() {
    // Seeded random, huge, NaN and infinite moments straight into the plant for 20 s:
    // every period completes, the state stays finite (held where the model refused a
    // step), every refusal is counted, and a reset stands the robot up again.
    let mut w = World::new(WorldConfig::default()).expect("world");
    let initial = *w.plant().state();
    let mut seed = 0x1234_5677;
    let mut errored_periods = 0u64;
    let mut moved_periods = 0u64;
    for k in 0..20_000u64 {
        let before = *w.plant().state();
        let a = w.begin_period();
        let b = w.end_period_with_torques(&garbage_torques(&mut seed));
        errored_periods += u64::from(a.is_err() || b.is_err());
        assert!(finite(&w), "period {k}");
        moved_periods += u64::from(*w.plant().state() != before);
    }
    let s = w.stats();
    println!(
        "garbage torques 20 s: {errored_periods} periods with a plant error ({} errors, last {:?}), {moved_periods} periods moved, lowest point {:.3} m",
        s.plant.errors,
        s.plant.last_error,
        lowest_point(&w).0
    );
    assert_eq!(w.tick(), 20_000);
    assert_eq!(s.plant_held_periods, errored_periods);
    assert!(s.plant.errors >= errored_periods && errored_periods > 1000);
    assert!(s.plant.last_error.is_some());
    // The plant was not stuck: most periods had finite moments on every sub-step.
    assert!(moved_periods > 1000, "{moved_periods}");
    w.reset().expect("reset");
    assert_eq!(*w.plant().state(), initial);
    assert_eq!(w.stats().plant.resets, 1);
    // Standing at rest again, the plant integrates (the robot sags without commands).
    w.begin_period().expect("plant");
    w.end_period().expect("plant");
    assert!(finite(&w));
    assert_ne!(*w.plant().state(), initial);
}

/// A valid `TorqueCommand` with random torques over the wire's whole range, enabled.
fn random_command(seed: &mut u32, seq: u8) -> CanFrame {
    let t = [0; 4].map(|_: i32| uniform(seed) * TorqueCommand::MAX_TORQUE_NM);
    let enable = next(seed) % 8 != 0;
    Message::TorqueCommand(TorqueCommand::new(t, seq, enable).expect("command")).to_frame()
}

#[test]
fn random_commands_on_the_bus_never_break_the_plant() {
    // A client driving the servos with garbage (every torque the wire carries, random
    // every period) for 20 s: the robot flails, falls and is thrown about; the plant
    // integrates every period and stays finite and above the floor.
    let mut w = World::new(WorldConfig::default()).expect("world");
    let mut seed = 0x2545_F491;
    let mut lowest = (f32::MAX, "");
    let mut held = 0u32;
    for k in 0..20_000u32 {
        let a = w.begin_period();
        w.submit(random_command(&mut seed, (k & 0xF) as u8), Port::Client(1));
        let b = w.end_period();
        held += u32::from(a.is_err() || b.is_err());
        assert!(finite(&w), "period {k}");
        let l = lowest_point(&w);
        if l.0 < lowest.0 {
            lowest = l;
        }
    }
    println!(
        "random commands 20 s: {held} periods held by a plant error, lowest point {:.4} m ({})",
        lowest.0, lowest.1
    );
    assert_eq!(held, 0);
    assert!(lowest.0 >= -0.02, "{lowest:?}");
    assert!(w.stats().torque_commands >= 19_990);
}

#[test]
fn a_flood_on_0x7ff_leaves_the_control_frames_alone() {
    let cfg = WorldConfig::default();
    let mut fw = FirmwareController::new(&cfg).expect("firmware");
    let mut w = World::new(cfg).expect("world");
    fw.attach(&mut w);
    let flood = Port::Client(7);
    let mut flood_sent = 0u64;
    let mut delivered: HashMap<Port, u64> = HashMap::new();
    let mut imu_frames = 0u64;
    let mut commands = 0u64;
    let mut late = Vec::new();
    let periods = 3000u64;
    for k in 0..periods {
        let phase = w.controller_time_ns();
        let period_end = w.time_ns() + w.config().period_ns;
        w.begin_period().expect("plant");
        // 10,000 frames as fast as a client sends them: 1000 per period from 0.5 s.
        if k >= 500 && flood_sent < 10_000 {
            for _ in 0..1000 {
                let f = CanFrame::standard(0x7FF, &flood_sent.to_le_bytes()).expect("frame");
                w.submit(f, flood);
                flood_sent += 1;
            }
        }
        fw.tick(w.controller_time_us());
        w.end_period().expect("plant");
        for d in w.drain_outbox() {
            assert!(!d.lost);
            *delivered.entry(d.origin).or_default() += 1;
            let id = d.frame.standard_id().unwrap_or(0);
            // The sensors' frames reach the controller before it ticks, its command
            // reaches the servos within the period: none is late, none is missing.
            let deadline = match (d.origin, id) {
                (Port::Device(IMU_DEVICE), 0x110) => {
                    imu_frames += 1;
                    phase
                }
                (Port::Device(_), 0x121..=0x124) => phase,
                (Port::Firmware, TorqueCommand::ID) => {
                    commands += 1;
                    period_end
                }
                _ => u64::MAX,
            };
            if d.time_ns > deadline {
                late.push((k, id, secs_from_ns(d.time_ns - deadline)));
            }
        }
    }
    let s = w.stats();
    let flood_out = delivered.get(&flood).copied().unwrap_or(0);
    println!(
        "flood: {flood_sent} frames on 0x7FF offered, {flood_out} sent in the idle bus time, \
         {} refused; control: {commands} commands and {imu_frames} IMU frames of {periods} periods; \
         firmware {:?}, hip {:.3} m; bus load {:.1} %",
        s.bus.overflow,
        fw.status().mode,
        w.plant().kinematics().hip.pos.y,
        100.0 * w.bus().mean_load(w.time_ns()),
    );
    for port in (0..=IMU_DEVICE)
        .map(Port::Device)
        .chain([Port::Firmware, flood])
    {
        println!("  {port:?}: {:?}", w.bus().node(port));
    }
    let link = fw.link_counters();
    let worst_late = late.iter().map(|l| l.2).fold(0.0, f64::max);
    println!(
        "  late control frames: {} (worst {:.1} us); firmware link: {} received, {} lost, {} tx dropped",
        late.len(),
        worst_late * 1e6,
        link.rx_frames,
        link.seq_lost,
        link.tx_dropped
    );
    // The robot stands and not one control frame was refused or lost: the firmware's
    // and the servos' sequence counters saw no gap.
    assert_eq!(fw.status().mode, Mode::Stand);
    assert_eq!((link.seq_lost, link.tx_dropped), (0, 0), "{link:?}");
    assert!(s.servos.iter().all(|x| x.seq_lost == 0), "{:?}", s.servos);
    // CAN does not preempt: a flood frame that started in idle bus time just before the
    // sensors sampled delays them by at most its own length (8 data bytes: <= 135 bits,
    // 135 us at 1 Mbit/s), which can push the last feedback frame a little past the
    // controller's phase (read one tick later). Rare, and never more than that.
    assert!(late.len() <= 10 && worst_late < 135e-6, "{late:?}");
    assert!(w.plant().kinematics().hip.pos.y > 0.7);
    assert_eq!(commands, periods);
    assert_eq!(imu_frames, s.imu.samples_sent);
    assert_eq!(imu_frames, periods);
    for (i, servo) in s.servos.iter().enumerate() {
        let feedback = delivered.get(&Port::Device(i)).copied().unwrap_or(0);
        // Feedback plus the housekeeping frames: at least one frame per period.
        assert!(feedback >= servo.feedback_sent, "servo {i}");
        assert_eq!(servo.feedback_sent, periods);
        assert_eq!(servo.timeout_periods, 0, "servo {i}");
    }
    // The flood took what was left of the bus, and the rest was refused.
    assert!(flood_out > 500, "{flood_out}");
    assert!(s.bus.overflow > 0);
    assert_eq!(
        flood_out + s.bus.overflow + w.bus().pending() as u64,
        flood_sent
    );
    // Every refusal is the flooding node's, counted for it; the others' queues never
    // refused one.
    assert_eq!(w.bus().node(flood).refused, s.bus.overflow);
    for port in (0..=IMU_DEVICE).map(Port::Device).chain([Port::Firmware]) {
        let n = w.bus().node(port);
        assert_eq!(n.refused, 0, "{port:?}: {n:?}");
        assert!(n.sent >= periods, "{port:?}: {n:?}");
    }
}

#[test]
fn bang_bang_full_torque_never_breaks_the_plant() {
    // Every joint driven at the wire's full torque, the sign flipping every 25 ms: the
    // robot is thrown about and slammed into the floor, again and again, for 10 s.
    let mut w = World::new(WorldConfig::default()).expect("world");
    let mut held = 0u32;
    let mut first_error = None;
    let mut lowest = (f32::MAX, "");
    for k in 0..10_000u32 {
        let sign = if (k / 25) % 2 == 0 { 1.0 } else { -1.0 };
        let t = TorqueCommand::MAX_TORQUE_NM * sign;
        let cmd = TorqueCommand::new([t, -t, t, -t], (k & 0xF) as u8, true).expect("command");
        let a = w.begin_period();
        w.submit(Message::TorqueCommand(cmd).to_frame(), Port::Client(1));
        let b = w.end_period();
        if a.is_err() || b.is_err() {
            held += 1;
            first_error.get_or_insert((k, *w.plant().state()));
        }
        assert!(finite(&w), "period {k}");
        let l = lowest_point(&w);
        if l.0 < lowest.0 {
            lowest = l;
        }
    }
    println!(
        "bang-bang 10 s: {held} periods held, lowest point {:.4} m ({}), impacts {:?}",
        lowest.0,
        lowest.1,
        w.stats().plant.impacts
    );
    assert_eq!(held, 0, "first error {first_error:?}");
    assert!(lowest.0 >= -0.03, "{lowest:?}");
}

#[test]
fn a_babbling_client_against_the_firmware_never_breaks_the_plant() {
    // A client sends 3000 full-torque TorqueCommands (the sign flipping every 200) over
    // 30 ms, fighting the firmware's own: the robot is thrown over and lands flat, legs
    // nearly in line with the torso (close to the model's singular pose). At some start
    // times this ended in a blow-up (velocities of hundreds of rad/s, then
    // NonFiniteResult at every step); it must not at any.
    let mut worst = (f32::MAX, 0u32);
    for start in 300..330u32 {
        let cfg = WorldConfig::default();
        let mut fw = FirmwareController::new(&cfg).expect("firmware");
        let mut w = World::new(cfg).expect("world");
        fw.attach(&mut w);
        for k in 0..2500u32 {
            let a = w.begin_period();
            if (start..start + 30).contains(&k) {
                for i in (k - start) * 100..(k - start + 1) * 100 {
                    let t = if (i / 200) % 2 == 0 { 80.0 } else { -80.0 };
                    let cmd =
                        TorqueCommand::new([t, -t, t, -t], (i & 0xF) as u8, true).expect("command");
                    w.submit(Message::TorqueCommand(cmd).to_frame(), Port::Client(1));
                }
            }
            fw.tick(w.controller_time_us());
            let b = w.end_period();
            assert!(
                a.is_ok() && b.is_ok(),
                "start {start}, period {k}: {a:?} {b:?}"
            );
            let l = lowest_point(&w).0;
            if l < worst.0 {
                worst = (l, start);
            }
        }
        assert!(
            w.plant().kinematics().hip.pos.y < 0.45,
            "start {start}: did not fall"
        );
    }
    println!(
        "babbling client, 30 start times: no plant error, lowest point {:.4} m (start {})",
        worst.0, worst.1
    );
    assert!(worst.0 >= -0.03, "{worst:?}");
}

#[test]
fn a_held_plant_shows_on_the_bus_as_an_imu_fault() {
    use biped_firmware::protocol::{FaultCode, Node, NodeState};
    let mut w = World::new(WorldConfig::default()).expect("world");
    // The IMU's Status and the flags of its samples, from the frames of one period.
    let imu_view = |w: &mut World| {
        let mut status = None;
        let mut flagged = None;
        for d in w.drain_outbox() {
            match Message::parse(&d.frame) {
                Ok(Message::Status {
                    node: Node::Imu,
                    status: s,
                }) => status = Some((s.state, s.fault)),
                Ok(Message::ImuSample(s)) => {
                    flagged = Some(s.flags().gyro_fault && s.flags().accel_fault)
                }
                _ => {}
            }
        }
        (status, flagged)
    };
    for _ in 0..5 {
        w.begin_period().expect("plant");
        w.end_period().expect("plant");
    }
    let _ = imu_view(&mut w);
    // A period the plant refuses (NaN moments): held, counted, and the next period's IMU
    // reports a fault at once.
    let held = *w.plant().state();
    w.begin_period().expect("plant");
    let nan = JointTorques {
        hip_left: f32::NAN,
        ..JointTorques::ZERO
    };
    assert!(w.end_period_with_torques(&nan).is_err());
    assert_eq!(*w.plant().state(), held);
    let _ = imu_view(&mut w);
    w.begin_period().expect("plant");
    w.end_period().expect("plant");
    assert_eq!(
        imu_view(&mut w),
        (Some((NodeState::Fault, FaultCode::SensorFault)), Some(true))
    );
    let s = w.stats();
    assert_eq!((s.plant_held_periods, s.plant.errors), (1, 4));
    assert_eq!(s.plant.last_error, Some("NonFiniteInput(JointTorque)"));
    // A clean period clears it: the IMU says so at once.
    w.begin_period().expect("plant");
    w.end_period().expect("plant");
    assert_eq!(
        imu_view(&mut w),
        (Some((NodeState::Operational, FaultCode::None)), Some(false))
    );
}
