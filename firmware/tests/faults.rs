//! The fault paths with a scripted HAL: every tick asserts that no torque is NaN and that
//! outputs are off whenever the mode is not Stand.

use biped_firmware::controller;
use biped_firmware::{
    extend_u32, ActuatorError, Actuators, Clock, Config, ConfigError, Counter32, FaultReason,
    ImuReading, Joint, JointCommand, JointFlags, JointReading, Mode, Robot, RobotError, SafeAction,
    SensorError, Sensors, WrappingClock32,
};
use biped_model::{Params, Vec2};

#[path = "common/pose.rs"]
mod pose;
const PERIOD: u64 = 1000;

struct Scripted {
    now: u64,
    /// Added to the clock on every read after the first of a tick: a slow tick.
    tick_cost_us: u64,
    reads: u32,
    imu: Result<ImuReading, SensorError>,
    joints: [Result<JointReading, SensorError>; 4],
    /// Keep stamping samples with the current time (fresh) or not (they age).
    fresh: bool,
    /// With `fresh`, stamp the IMU too (`false`: a dead IMU whose last sample ages).
    imu_fresh: bool,
    /// Clock readings to return before the scripted cost model takes over again.
    readings: std::collections::VecDeque<u64>,
    sent: Vec<JointCommand>,
}

impl Scripted {
    fn new() -> Self {
        let imu = ImuReading {
            gyro_z: 0.0,
            accel: Vec2::new(0.0, 9.81),
            ..ImuReading::default()
        };
        let joint = |a: f32| {
            Ok(JointReading {
                angle: a,
                ..JointReading::default()
            })
        };
        Scripted {
            now: 0,
            tick_cost_us: 100,
            reads: 0,
            imu: Ok(imu),
            joints: pose::standing_joint_angles().map(joint),
            fresh: true,
            imu_fresh: true,
            readings: std::collections::VecDeque::new(),
            sent: Vec::new(),
        }
    }

    fn joint_mut(&mut self, j: Joint) -> &mut JointReading {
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
    fn imu(&mut self) -> Result<ImuReading, SensorError> {
        self.imu
    }
    fn joint(&mut self, joint: Joint) -> Result<JointReading, SensorError> {
        self.joints[joint.index()]
    }
}

impl Actuators for Scripted {
    fn command(&mut self, cmd: &JointCommand) -> Result<(), ActuatorError> {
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
    assert_eq!(rec.safe_action, robot.safe_action());
    let descending = robot.safe_action() == Some(SafeAction::Descend);
    if descending {
        // Only a fault that leaves torque safe descends; the released joints get none.
        let reason = robot.fault().expect("Safe has a fault").reason;
        assert!(!reason.torque_is_unsafe(), "descending on {reason:?}");
        let limit = robot.config().descent.torque_limit_nm;
        for (j, t) in Joint::ALL.iter().zip(cmd.torques.to_array()) {
            assert!(t.abs() <= limit, "{t} N m beyond the descent's limit");
            if robot.released_joints() & (1 << j.index()) != 0 {
                assert_eq!(t, 0.0, "released {j:?} still driven");
            }
        }
        assert!(cmd.enable);
    } else if robot.mode() != Mode::Stand {
        assert_eq!(
            cmd,
            JointCommand::DISABLED,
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
    standing_with(Config::DEFAULT, t0_us)
}

/// A robot with `cfg` standing on a healthy scripted HAL whose clock started at `t0_us`.
fn standing_with(cfg: Config, t0_us: u64) -> (Robot<16>, Scripted) {
    let mut robot = Robot::new(cfg, Params::RABBIT).expect("valid");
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
fn stale_imu_goes_safe_after_the_ride_through_window() {
    let (mut robot, mut hal) = standing();
    hal.fresh = false;
    let window = Config::DEFAULT.sensors.ride_through_us as u64 / PERIOD;
    // Samples stamped at the last fresh poll: 3 periods old is still accepted as it is,
    // older is predicted up to the window, then stale.
    for k in 1..=window {
        step(&mut robot, &mut hal);
        assert_eq!(robot.mode(), Mode::Stand, "{k} periods old");
    }
    assert_eq!(robot.counters().imu_predicted, window as u32 - 3);
    assert_eq!(robot.counters().joint_predicted, [window as u32 - 3; 4]);
    assert_eq!(robot.counters().total(), 0, "a prediction is not an error");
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
    hal.joint_mut(Joint::KneeRight).status = JointFlags {
        fault: true,
        ..JointFlags::default()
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
    hal.joints[Joint::HipRight.index()] = Err(SensorError::NoSample);
    step(&mut robot, &mut hal);
    assert_eq!(
        reason(&robot),
        Some(FaultReason::JointUnavailable(
            Joint::HipRight,
            SensorError::NoSample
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
    hal.now += 25 * PERIOD;
    step(&mut robot, &mut hal);
    assert_eq!(reason(&robot), Some(FaultReason::ImuStale));
    assert!(robot.counters().joint_stale >= 4);
}

#[test]
fn clock_jump_forward_within_the_window_is_ridden_through() {
    let (mut robot, mut hal) = standing();
    hal.fresh = false;
    hal.now += 10 * PERIOD;
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Stand, "fault {:?}", robot.fault());
    assert_eq!(robot.counters().imu_predicted, 1);
    assert_eq!(robot.counters().joint_stale, 0);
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
        assert!(hal.sent.last().is_some_and(|c| c
            .torques
            .to_array()
            .iter()
            .all(|t| t.is_finite())));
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

/// A 32-bit microsecond timer behind [`WrappingClock32`]: like `Scripted`'s clock, the
/// second read of a tick is `cost` later; the next tick starts a period after the last.
struct Timer32 {
    raw: u32,
    cost: u32,
    reads: u32,
}

impl Counter32 for Timer32 {
    fn read_us(&mut self) -> u32 {
        self.reads += 1;
        if self.reads % 2 == 0 {
            self.raw = self.raw.wrapping_add(self.cost);
        }
        self.raw
    }
}

/// `Scripted`'s sensors and actuators on a wrapping 32-bit clock.
struct Wrapped {
    clock: WrappingClock32<Timer32>,
    inner: Scripted,
}

impl Clock for Wrapped {
    fn now_us(&mut self) -> u64 {
        self.clock.now_us()
    }
}

impl Sensors for Wrapped {
    fn poll(&mut self, now_us: u64) {
        self.inner.poll(now_us);
    }
    fn imu(&mut self) -> Result<ImuReading, SensorError> {
        self.inner.imu()
    }
    fn joint(&mut self, joint: Joint) -> Result<JointReading, SensorError> {
        self.inner.joint(joint)
    }
}

impl Actuators for Wrapped {
    fn command(&mut self, cmd: &JointCommand) -> Result<(), ActuatorError> {
        self.inner.command(cmd)
    }
}

/// The timer wraps (after 71.6 min) between the start and the end of a tick: no
/// backward step, the right duration, and the robot stands on.
#[test]
fn a_32_bit_timer_wrapping_inside_a_tick_is_no_fault() {
    const COST: u32 = 512;
    const BEFORE: u32 = 30;
    let mut robot = Robot::<16>::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    let mut hal = Wrapped {
        clock: WrappingClock32::new(Timer32 {
            raw: 0xFFFF_FF00u32.wrapping_sub(BEFORE * PERIOD as u32),
            cost: COST,
            reads: 0,
        }),
        inner: Scripted::new(),
    };
    robot.request_stand();
    let tick = |robot: &mut Robot<16>, hal: &mut Wrapped| {
        let rec = robot.tick(hal);
        let timer = hal.clock.counter_mut();
        timer.raw = timer.raw.wrapping_add(PERIOD as u32 - COST);
        rec
    };
    for _ in 0..BEFORE {
        tick(&mut robot, &mut hal);
    }
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    // This tick starts at raw 0xFFFF_FF00 and ends at raw 0x0000_0100.
    let rec = tick(&mut robot, &mut hal);
    assert_eq!(rec.time_us, 0xFFFF_FF00);
    assert_eq!(rec.duration_us, COST);
    assert_eq!(robot.scheduler().last_duration_us, COST);
    for _ in 0..100 {
        tick(&mut robot, &mut hal);
    }
    assert_eq!(robot.scheduler().clock_backward, 0);
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    assert!(robot
        .telemetry()
        .latest()
        .is_some_and(|r| r.time_us > 1 << 32));
}

#[test]
fn extend_u32_follows_wraps_and_keeps_backward_steps() {
    assert_eq!(extend_u32(0xFFFF_FF00, 0x100), 0x1_0000_0100);
    assert_eq!(extend_u32(0x1_0000_0100, 0xFFFF_FF00), 0xFFFF_FF00);
    assert_eq!(extend_u32(5 << 32 | 1000, 400), 5 << 32 | 400);
    assert_eq!(extend_u32(100, 0xFFFF_FFFF), 0, "back past the epoch");
    assert_eq!(extend_u32(7 << 32, 0x7FFF_FFFF), 7 << 32 | 0x7FFF_FFFF);
}

/// Saturation maps NaN to `-limit` and infinity to `±limit`: a finiteness check after it
/// never fires. The guard runs on the unsaturated torques.
#[test]
fn a_non_finite_torque_is_caught_before_saturation() {
    let (robot, _hal) = standing();
    let mut cfg = Config::DEFAULT.controller;
    cfg.hip_kp_nm_rad = f32::NAN;
    let out = controller::stand(robot.model(), &cfg, robot.estimate()).expect("model");
    assert_eq!(out.non_finite, 0b0011, "both hips");
    assert_eq!(
        out.torques.hip_left, -cfg.hip_torque_limit_nm,
        "what saturation makes of NaN"
    );

    // Through the robot: a valid (finite) but absurd damping overflows to -inf at the
    // first fast joint velocity (f32::MAX * 30). It must go safe with nothing enabled, not send -80 N m.
    let mut cfg = Config::DEFAULT;
    cfg.controller.knee_kd_nm_s_rad = f32::MAX;
    let (mut robot, mut hal) = standing_with(cfg, 0);
    hal.joint_mut(Joint::KneeLeft).velocity = 30.0;
    step(&mut robot, &mut hal);
    assert_eq!(reason(&robot), Some(FaultReason::NonFiniteTorque));
    assert_eq!(robot.counters().non_finite_torques, 1);
    assert_eq!(*hal.sent.last().expect("sent"), JointCommand::DISABLED);
}

#[test]
fn an_invalid_config_is_refused_naming_the_field() {
    assert_eq!(Config::DEFAULT.validate(), Ok(()));
    type Edit = fn(&mut Config);
    let cases: &[(Edit, &str)] = &[
        (|c| c.period_us = 0, "period_us"),
        (
            |c| c.max_consecutive_overruns = 0,
            "max_consecutive_overruns",
        ),
        (|c| c.clock_stall_ticks = 0, "clock_stall_ticks"),
        (|c| c.health_period_ticks = 0, "health_period_ticks"),
        (|c| c.sensors.gyro_rad_s = f32::NAN, "sensors.gyro_rad_s"),
        (
            |c| c.sensors.joint_angle_rad = f32::INFINITY,
            "sensors.joint_angle_rad",
        ),
        (
            |c| c.sensors.joint_velocity_rad_s = -1.0,
            "sensors.joint_velocity_rad_s",
        ),
        (|c| c.sensors.stale_periods = 0, "sensors.stale_periods"),
        (
            |c| c.estimator.tilt_crossover_rad_s = 0.0,
            "estimator.tilt_crossover_rad_s",
        ),
        (
            |c| c.estimator.accel_gate_m_s2 = f32::NAN,
            "estimator.accel_gate_m_s2",
        ),
        (
            |c| c.estimator.kinematic_tilt_crossover_rad_s = -5.0,
            "estimator.kinematic_tilt_crossover_rad_s",
        ),
        (
            |c| c.estimator.min_foot_span_m = f32::NAN,
            "estimator.min_foot_span_m",
        ),
        (
            |c| c.estimator.contact_height_m = 0.0,
            "estimator.contact_height_m",
        ),
        (
            |c| c.estimator.velocity_time_constant_s = 0.0,
            "estimator.velocity_time_constant_s",
        ),
        (
            |c| c.estimator.accel_time_constant_s = f32::NEG_INFINITY,
            "estimator.accel_time_constant_s",
        ),
        (
            |c| c.estimator.gravity_m_s2 = f32::NAN,
            "estimator.gravity_m_s2",
        ),
        (
            |c| c.controller.hip_height_m = 0.0,
            "controller.hip_height_m",
        ),
        (
            |c| c.controller.hip_kp_nm_rad = f32::NAN,
            "controller.hip_kp_nm_rad",
        ),
        (
            |c| c.controller.hip_kd_nm_s_rad = -1.0,
            "controller.hip_kd_nm_s_rad",
        ),
        (
            |c| c.controller.knee_kp_nm_rad = f32::INFINITY,
            "controller.knee_kp_nm_rad",
        ),
        (
            |c| c.controller.knee_kd_nm_s_rad = f32::NAN,
            "controller.knee_kd_nm_s_rad",
        ),
        (|c| c.controller.com_gain = f32::NAN, "controller.com_gain"),
        (
            |c| c.controller.com_velocity_gain_s = -0.1,
            "controller.com_velocity_gain_s",
        ),
        (
            |c| c.controller.hip_torque_limit_nm = f32::NAN,
            "controller.hip_torque_limit_nm",
        ),
        (
            |c| c.controller.knee_torque_limit_nm = 100.0,
            "controller.knee_torque_limit_nm",
        ),
        (
            |c| c.controller.hip_range_rad = (1.5, -1.5),
            "controller.hip_range_rad",
        ),
        (
            |c| c.controller.knee_range_rad = (f32::NAN, 2.3),
            "controller.knee_range_rad",
        ),
        (
            |c| c.controller.limit_stiffness_nm_rad = f32::NAN,
            "controller.limit_stiffness_nm_rad",
        ),
        (
            |c| c.controller.fall_tilt_rad = 0.0,
            "controller.fall_tilt_rad",
        ),
        (
            |c| c.controller.fall_hip_height_m = 0.8,
            "controller.fall_hip_height_m",
        ),
    ];
    for (edit, field) in cases {
        let mut cfg = Config::DEFAULT;
        edit(&mut cfg);
        let expected = Err(ConfigError::InvalidField(field));
        assert_eq!(cfg.validate(), expected, "{field}");
        assert_eq!(
            Robot::<16>::new(cfg, Params::RABBIT).err(),
            Some(RobotError::Config(ConfigError::InvalidField(field))),
            "{field}"
        );
    }
    // The model's own error still comes through, typed.
    let mut params = Params::RABBIT;
    params.m0 = f32::NAN;
    assert!(matches!(
        Robot::<16>::new(Config::DEFAULT, params).err(),
        Some(RobotError::Model(_))
    ));
}

/// Issue 13: 10 ms without any sample (every frame lost) is ridden through on the
/// estimator's prediction, counted per sensor, and not a fault.
#[test]
fn ten_ms_without_samples_is_ridden_through() {
    let (mut robot, mut hal) = standing();
    hal.fresh = false;
    for _ in 0..10 {
        step(&mut robot, &mut hal);
        assert_eq!(robot.mode(), Mode::Stand, "fault {:?}", robot.fault());
        assert!(hal.sent.last().expect("sent").enable);
    }
    hal.fresh = true;
    for _ in 0..10 {
        step(&mut robot, &mut hal);
    }
    assert_eq!(robot.mode(), Mode::Stand);
    // Ages 4..=10 periods were predicted: 7 ticks per sensor.
    assert_eq!(robot.counters().imu_predicted, 7);
    assert_eq!(robot.counters().joint_predicted, [7; 4]);
    assert_eq!(robot.counters().predicted(), 35);
    assert_eq!(robot.counters().total(), 0);
}

/// Issue 13: a servo fault while standing starts the descent: the faulted joint is
/// released at once while the others stay enabled, and the descent ends limp (here by
/// its timeout: the scripted robot never moves).
#[test]
fn a_servo_fault_descends_with_the_joint_released_then_goes_limp() {
    let (mut robot, mut hal) = standing();
    hal.joint_mut(Joint::KneeRight).status.fault = true;
    step(&mut robot, &mut hal);
    assert_eq!(robot.mode(), Mode::Safe);
    assert_eq!(
        reason(&robot),
        Some(FaultReason::ServoFault(Joint::KneeRight))
    );
    assert_eq!(robot.safe_action(), Some(SafeAction::Descend));
    let cmd = *hal.sent.last().expect("sent");
    assert!(cmd.enable, "the other servos carry the descent");
    assert_eq!(cmd.torques.to_array()[Joint::KneeRight.index()], 0.0);
    assert!(cmd.torques.to_array()[Joint::KneeLeft.index()] != 0.0);
    let timeout_ticks = u64::from(robot.config().descent.timeout_us) / PERIOD;
    for _ in 1..timeout_ticks {
        step(&mut robot, &mut hal);
        assert_eq!(robot.safe_action(), Some(SafeAction::Descend));
    }
    step(&mut robot, &mut hal);
    assert_eq!(robot.safe_action(), Some(SafeAction::Limp));
    assert_eq!(*hal.sent.last().expect("sent"), JointCommand::DISABLED);
    // The reason stays the first fault's.
    assert_eq!(
        reason(&robot),
        Some(FaultReason::ServoFault(Joint::KneeRight))
    );
}

/// Issue 13: faults that make torque unsafe go limp at once, never descend; one during a
/// descent ends it.
#[test]
fn torque_unsafe_faults_go_limp_at_once() {
    let (mut robot, mut hal) = standing();
    hal.now -= 5 * PERIOD;
    step(&mut robot, &mut hal);
    assert_eq!(reason(&robot), Some(FaultReason::ClockBackward));
    assert_eq!(robot.safe_action(), Some(SafeAction::Limp));

    let (mut robot, mut hal) = standing();
    hal.joint_mut(Joint::HipLeft).status.fault = true;
    step(&mut robot, &mut hal);
    assert_eq!(robot.safe_action(), Some(SafeAction::Descend));
    hal.now -= 5 * PERIOD;
    step(&mut robot, &mut hal);
    assert_eq!(robot.safe_action(), Some(SafeAction::Limp));
    assert_eq!(*hal.sent.last().expect("sent"), JointCommand::DISABLED);
    assert_eq!(
        reason(&robot),
        Some(FaultReason::ServoFault(Joint::HipLeft))
    );
}
