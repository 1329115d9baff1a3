//! The fault paths with a scripted HAL: every tick asserts that no torque is NaN and that
//! outputs are off whenever the mode is not Stand.

use biped_firmware::{
    ActuatorError, Actuators, Clock, Config, FaultReason, ImuSample, Joint, JointSample,
    JointStatus, Mode, Robot, SensorError, Sensors, TorqueCommand,
};
use biped_model::{Params, Vec2};

/// A standing pose (hip 0.74 m above the feet, feet 0.24 m apart), at rest.
const POSE: [f32; 4] = [0.540, 0.283, 0.625, 0.748];
const PERIOD: u64 = 1000;

struct Scripted {
    now: u64,
    /// Added to the clock on every read after the first of a tick: a slow tick.
    tick_cost_us: u64,
    reads: u32,
    imu: Result<ImuSample, SensorError>,
    joints: [Result<JointSample, SensorError>; 4],
    /// Keep stamping samples with the current time (fresh) or not (they age).
    fresh: bool,
    /// With `fresh`, stamp the IMU too (`false`: a dead IMU whose last sample ages).
    imu_fresh: bool,
    /// Clock readings to return before the scripted cost model takes over again.
    readings: std::collections::VecDeque<u64>,
    sent: Vec<TorqueCommand>,
}

impl Scripted {
    fn new() -> Self {
        let imu = ImuSample {
            gyro_z: 0.0,
            accel: Vec2::new(0.0, 9.81),
            ..ImuSample::default()
        };
        let joint = |a: f32| {
            Ok(JointSample {
                angle: a,
                ..JointSample::default()
            })
        };
        Scripted {
            now: 0,
            tick_cost_us: 100,
            reads: 0,
            imu: Ok(imu),
            joints: POSE.map(joint),
            fresh: true,
            imu_fresh: true,
            readings: std::collections::VecDeque::new(),
            sent: Vec::new(),
        }
    }

    fn joint_mut(&mut self, j: Joint) -> &mut JointSample {
        match &mut self.joints[j.index()] {
            Ok(s) => s,
            Err(_) => panic!("joint {j:?} scripted as failing"),
        }
    }
}

impl Clock for Scripted {
    fn now_us(&mut self) -> u64 {
        if let Some(t) = self.readings.pop_front() {
            self.now = t;
            return t;
        }
        self.reads += 1;
        if self.reads % 2 == 0 {
            self.now += self.tick_cost_us;
        }
        self.now
    }
}

impl Sensors for Scripted {
    fn poll(&mut self, now_us: u64) {
        if self.fresh {
            if let (true, Ok(s)) = (self.imu_fresh, &mut self.imu) {
                s.timestamp_us = now_us;
            }
            for s in self.joints.iter_mut().flatten() {
                s.timestamp_us = now_us;
            }
        }
    }
    fn imu(&mut self) -> Result<ImuSample, SensorError> {
        self.imu
    }
    fn joint(&mut self, joint: Joint) -> Result<JointSample, SensorError> {
        self.joints[joint.index()]
    }
}

impl Actuators for Scripted {
    fn command(&mut self, cmd: &TorqueCommand) -> Result<(), ActuatorError> {
        self.sent.push(*cmd);
        Ok(())
    }
}

/// Runs one period: tick, check the invariants, advance the clock to the next period.
fn step(robot: &mut Robot<16>, hal: &mut Scripted) {
    let start = hal.now;
    let rec = robot.tick(hal);
    let cmd = *hal.sent.last().expect("a command every tick");
    for t in cmd.torques.to_array() {
        assert!(t.is_finite(), "NaN torque");
    }
    assert_eq!(cmd.torques, rec.torques);
    if robot.mode() != Mode::Stand {
        assert_eq!(
            cmd,
            TorqueCommand::DISABLED,
            "outputs on in {:?}",
            robot.mode()
        );
    }
    // The next period on the grid after the tick ended (a late end skips periods).
    hal.now = start + PERIOD * ((hal.now - start) / PERIOD + 1);
}

fn standing() -> (Robot<16>, Scripted) {
    standing_at(0)
}

/// A robot standing on a healthy scripted HAL whose clock started at `t0_us`.
fn standing_at(t0_us: u64) -> (Robot<16>, Scripted) {
    let mut robot = Robot::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    let mut hal = Scripted::new();
    hal.now = t0_us;
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Idle);
    robot.request_stand();
    for _ in 0..10 {
        step(&mut robot, &mut hal);
    }
    assert_eq!(robot.mode(), Mode::Stand, "fault {:?}", robot.fault());
    assert!(hal.sent.last().expect("sent").enable);
    (robot, hal)
}

fn reason(robot: &Robot<16>) -> Option<FaultReason> {
    robot.fault().map(|f| f.reason)
}

#[test]
fn healthy_sensors_stand() {
    let (mut robot, mut hal) = standing();
    for _ in 0..100 {
        step(&mut robot, &mut hal);
    }
    assert_eq!(robot.mode(), Mode::Stand);
    assert_eq!(*robot.counters(), Default::default());
    assert_eq!(robot.scheduler().overruns, 0);
    assert_eq!(robot.telemetry().len(), 16);
}

#[test]
fn stale_imu_goes_safe_after_the_staleness_limit() {
    let (mut robot, mut hal) = standing();
    hal.fresh = false;
    // Samples stamped at the last fresh poll: 3 periods old is still accepted.
    for _ in 0..3 {
        step(&mut robot, &mut hal);
        assert_eq!(robot.mode(), Mode::Stand);
    }
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Safe);
    assert_eq!(reason(&robot), Some(FaultReason::ImuStale));
    assert_eq!(robot.counters().imu_stale, 1);
    // Latched: fresh data again does not leave Safe without a reset.
    hal.fresh = true;
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Safe);
    robot.reset();
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Idle);
}

#[test]
fn servo_fault_flag_goes_safe_within_one_period() {
    let (mut robot, mut hal) = standing();
    hal.joint_mut(Joint::KneeRight).status = JointStatus {
        fault: true,
        ..JointStatus::default()
    };
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Safe);
    assert_eq!(
        reason(&robot),
        Some(FaultReason::ServoFault(Joint::KneeRight))
    );
    assert_eq!(robot.counters().servo_fault, 1);
}

#[test]
fn servo_timeout_and_read_errors_go_safe() {
    let (mut robot, mut hal) = standing();
    hal.joint_mut(Joint::HipLeft).status.cmd_timeout = true;
    step(&mut robot, &mut hal);
    assert_eq!(
        reason(&robot),
        Some(FaultReason::ServoCommandTimeout(Joint::HipLeft))
    );

    let (mut robot, mut hal) = standing();
    hal.joints[Joint::HipRight.index()] = Err(SensorError::Bus);
    step(&mut robot, &mut hal);
    assert_eq!(
        reason(&robot),
        Some(FaultReason::JointUnavailable(
            Joint::HipRight,
            SensorError::Bus
        ))
    );
    assert_eq!(robot.counters().joint_unavailable, 1);
}

#[test]
fn nan_samples_go_safe() {
    let (mut robot, mut hal) = standing();
    if let Ok(s) = &mut hal.imu {
        s.gyro_z = f32::NAN;
    }
    step(&mut robot, &mut hal);
    assert_eq!(reason(&robot), Some(FaultReason::ImuInvalid));
    assert_eq!(robot.counters().imu_invalid, 1);

    let (mut robot, mut hal) = standing();
    hal.joint_mut(Joint::KneeLeft).velocity = f32::NAN;
    hal.joint_mut(Joint::HipLeft).angle = f32::INFINITY;
    step(&mut robot, &mut hal);
    // The first bad joint in order is the reason; both are counted.
    assert_eq!(
        reason(&robot),
        Some(FaultReason::JointInvalid(Joint::HipLeft))
    );
    assert_eq!(robot.counters().joint_invalid, 2);

    let (mut robot, mut hal) = standing();
    if let Ok(s) = &mut hal.imu {
        s.accel = Vec2::new(f32::NAN, 9.81);
    }
    step(&mut robot, &mut hal);
    assert_eq!(reason(&robot), Some(FaultReason::ImuInvalid));
}

#[test]
fn out_of_range_samples_go_safe() {
    let (mut robot, mut hal) = standing();
    if let Ok(s) = &mut hal.imu {
        s.gyro_z = 40.0;
    }
    step(&mut robot, &mut hal);
    assert_eq!(reason(&robot), Some(FaultReason::ImuInvalid));
}

#[test]
fn clock_jump_forward_counts_missed_periods_and_keeps_standing() {
    let (mut robot, mut hal) = standing();
    hal.now += 10 * PERIOD;
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Stand);
    assert_eq!(robot.scheduler().missed_periods, 10);
    // The estimator integrated at most two periods: the tilt did not jump.
    assert!(robot.estimate().state.q[2].abs() < 1e-3);
    for _ in 0..10 {
        step(&mut robot, &mut hal);
    }
    assert_eq!(robot.mode(), Mode::Stand);
}

#[test]
fn clock_jump_forward_with_old_samples_goes_safe_stale() {
    let (mut robot, mut hal) = standing();
    hal.fresh = false;
    hal.now += 10 * PERIOD;
    step(&mut robot, &mut hal);
    assert_eq!(reason(&robot), Some(FaultReason::ImuStale));
    assert!(robot.counters().joint_stale >= 4);
}

#[test]
fn clock_jump_backward_goes_safe() {
    let (mut robot, mut hal) = standing();
    hal.now -= 5 * PERIOD;
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Safe);
    assert_eq!(reason(&robot), Some(FaultReason::ClockBackward));
    assert_eq!(robot.scheduler().clock_backward, 1);
}

#[test]
fn overruns_are_counted_and_a_run_of_them_goes_safe() {
    let (mut robot, mut hal) = standing();
    hal.tick_cost_us = 1500;
    // Each tick overruns; the period after an overrun is missed.
    step(&mut robot, &mut hal);
    assert_eq!(robot.scheduler().overruns, 1);
    step(&mut robot, &mut hal);
    assert_eq!(robot.scheduler().missed_periods, 1);
    assert_eq!(robot.mode(), Mode::Stand);
    assert_eq!(robot.mode(), Mode::Stand);
    for _ in 0..3 {
        step(&mut robot, &mut hal);
    }
    assert_eq!(robot.scheduler().overruns, 5);
    assert_eq!(robot.mode(), Mode::Stand);
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Safe);
    assert_eq!(reason(&robot), Some(FaultReason::Overruns));

    // A single overrun followed by normal ticks stays in Stand.
    let (mut robot, mut hal) = standing();
    hal.tick_cost_us = 1500;
    step(&mut robot, &mut hal);
    hal.tick_cost_us = 100;
    for _ in 0..20 {
        step(&mut robot, &mut hal);
    }
    assert_eq!(robot.mode(), Mode::Stand);
    assert_eq!(robot.scheduler().overruns, 1);
}

#[test]
fn fall_is_detected() {
    let (mut robot, mut hal) = standing();
    // The accelerometer and gyro say the torso has tipped far forward.
    if let Ok(s) = &mut hal.imu {
        s.gyro_z = -30.0;
    }
    for _ in 0..40 {
        step(&mut robot, &mut hal);
    }
    assert_eq!(robot.mode(), Mode::Safe);
    assert_eq!(reason(&robot), Some(FaultReason::FallTilt));
}

/// The README's promise: a backward step anywhere is a fault. Here the step happens
/// inside a tick (its end reads 1 s before its start), and the dead IMU's last sample
/// keeps the stamp from before the step.
#[test]
fn clock_backward_inside_a_tick_goes_safe_on_the_next_tick() {
    let (mut robot, mut hal) = standing_at(10_000_000);
    while hal.now < 10_200_000 {
        step(&mut robot, &mut hal);
    }
    assert_eq!(robot.mode(), Mode::Stand);
    // One tick: start 10.2 s, end 9.2 s; its samples are stamped 10.2 s.
    hal.readings.extend([10_200_000, 9_200_000]);
    robot.tick(&mut hal);
    assert_eq!(robot.scheduler().clock_backward, 1);
    // The clock goes on from 9.2 s; the IMU is dead, its sample keeps 10.2 s.
    hal.imu_fresh = false;
    hal.now = 9_201_000;
    let mut standing_ticks = 0;
    for _ in 0..1100 {
        step(&mut robot, &mut hal);
        if robot.mode() == Mode::Stand {
            standing_ticks += 1;
        }
    }
    println!("ticks standing after the backward step: {standing_ticks}");
    assert_eq!(standing_ticks, 0, "stood on a dead IMU");
    assert_eq!(reason(&robot), Some(FaultReason::ClockBackward));
    assert!(hal.sent.iter().rev().take(1100).all(|c| !c.enable));

    // After a reset the old sample, stamped 10.2 s, is from the future: no standing up.
    robot.reset();
    robot.request_stand();
    for _ in 0..20 {
        step(&mut robot, &mut hal);
        assert_ne!(robot.mode(), Mode::Stand);
        assert!(!hal.sent.last().expect("sent").enable);
    }
    assert!(robot.counters().imu_future >= 20);
}

#[test]
fn a_sample_from_the_future_goes_safe() {
    let (mut robot, mut hal) = standing();
    hal.fresh = false;
    if let Ok(s) = &mut hal.imu {
        s.timestamp_us = hal.now + 5 * PERIOD;
    }
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Safe);
    assert_eq!(reason(&robot), Some(FaultReason::ImuFromFuture));
    assert_eq!(robot.counters().imu_future, 1);
    assert_eq!(robot.counters().imu_stale, 0);

    let (mut robot, mut hal) = standing();
    hal.fresh = false;
    let future = hal.now + 1;
    for s in hal.joints.iter_mut().flatten() {
        s.timestamp_us = hal.now;
    }
    if let Ok(s) = &mut hal.imu {
        s.timestamp_us = hal.now;
    }
    hal.joint_mut(Joint::KneeLeft).timestamp_us = future;
    step(&mut robot, &mut hal);
    assert_eq!(
        reason(&robot),
        Some(FaultReason::JointFromFuture(Joint::KneeLeft))
    );
    assert_eq!(robot.counters().joint_future, 1);
}

/// A clock that stops: every reading the same. With the IMU dead as well, nothing else
/// would ever notice.
#[test]
fn a_stalled_clock_goes_safe() {
    let (mut robot, mut hal) = standing();
    hal.imu_fresh = false;
    hal.tick_cost_us = 0;
    let mut standing_ticks = 0;
    for _ in 0..10_000 {
        robot.tick(&mut hal);
        assert!(hal.sent.last().is_some_and(|c| c.torques.to_array().iter().all(|t| t.is_finite())));
        if robot.mode() == Mode::Stand {
            standing_ticks += 1;
        }
    }
    println!("ticks standing on a stopped clock: {standing_ticks} of 10000");
    assert_eq!(reason(&robot), Some(FaultReason::ClockStalled));
    // The first tick still reads a new time; the next `limit - 1` repeat it and stand,
    // the `limit`-th repeat is the fault.
    let limit = Config::DEFAULT.clock_stall_ticks;
    assert_eq!(standing_ticks, limit);
    assert!(robot.scheduler().clock_stalls >= limit);
}
