//! Reading and validating the sensors: the first stage of every tick. A sample that is
//! missing, stale beyond the ride-through window, stamped in the future, non-finite, out
//! of range or flagged by its sender is a fault; every problem found is counted, and the
//! first (in joint order, IMU first) is returned. A sample stale but within the window
//! ([`crate::config::SensorLimits::ride_through_us`]) is not a fault: it is marked for
//! the estimator to predict, and counted.

use crate::config::SensorLimits;
use crate::fault::FaultReason;
use crate::hal::{ImuReading, Joint, JointReading, Sensors};
use crate::math::within;

/// Validated sensor readings for one tick: what [`read`] hands to the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Measurements {
    /// The torso IMU.
    pub imu: ImuReading,
    /// The joints, `[hip_left, hip_right, knee_left, knee_right]`.
    pub joints: [JointReading; 4],
}

/// Error counters of the sensor and actuator paths. All saturate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct ErrorCounters {
    /// IMU reads that failed.
    pub imu_unavailable: u32,
    /// IMU samples older than the ride-through window.
    pub imu_stale: u32,
    /// Ticks on which the IMU sample was stale but within the ride-through window and
    /// the estimator predicted it (a lost frame ridden through, not an error).
    pub imu_predicted: u32,
    /// The same per joint, [`Joint::ALL`] order.
    pub joint_predicted: [u32; 4],
    /// IMU samples stamped later than the tick's time.
    pub imu_future: u32,
    /// IMU samples with NaN, infinite or out-of-range values.
    pub imu_invalid: u32,
    /// IMU samples with the fault flag.
    pub imu_fault: u32,
    /// Joint reads that failed (all joints).
    pub joint_unavailable: u32,
    /// Joint samples older than the ride-through window.
    pub joint_stale: u32,
    /// Joint samples stamped later than the tick's time.
    pub joint_future: u32,
    /// Joint samples with NaN, infinite or out-of-range values.
    pub joint_invalid: u32,
    /// Joint samples with the fault flag.
    pub servo_fault: u32,
    /// Joint samples with the command-timeout flag.
    pub servo_cmd_timeout: u32,
    /// Joint samples with the disabled flag while standing.
    pub servo_disabled: u32,
    /// Joint samples with the torque-limited flag (not a fault).
    pub servo_torque_limited: u32,
    /// Torque commands the HAL could not send.
    pub command_errors: u32,
    /// Ticks on which the model refused the estimated state.
    pub model_errors: u32,
    /// Ticks whose controller torques came out non-finite (should stay 0).
    pub non_finite_torques: u32,
    /// Ticks that saw `TorqueCommand` frames this MCU did not send.
    pub foreign_commands: u32,
}

impl ErrorCounters {
    /// Every error counter added up (saturating): the `error_count` of the MCU's
    /// `Status`. Predicted samples are not errors and are left out ([`Self::predicted`]).
    pub fn total(&self) -> u32 {
        self.imu_unavailable
            .saturating_add(self.imu_stale)
            .saturating_add(self.imu_future)
            .saturating_add(self.imu_invalid)
            .saturating_add(self.imu_fault)
            .saturating_add(self.joint_unavailable)
            .saturating_add(self.joint_stale)
            .saturating_add(self.joint_future)
            .saturating_add(self.joint_invalid)
            .saturating_add(self.servo_fault)
            .saturating_add(self.servo_cmd_timeout)
            .saturating_add(self.servo_disabled)
            .saturating_add(self.servo_torque_limited)
            .saturating_add(self.command_errors)
            .saturating_add(self.model_errors)
            .saturating_add(self.non_finite_torques)
            .saturating_add(self.foreign_commands)
    }

    /// Every predicted sample, IMU and joints (saturating).
    pub fn predicted(&self) -> u32 {
        self.joint_predicted
            .iter()
            .fold(self.imu_predicted, |a, &b| a.saturating_add(b))
    }
}

/// The bit of the IMU in [`Reading`]'s sensor masks; joint `j` has `1 << j.index()`.
pub const IMU_BIT: u8 = 1 << 4;

/// One tick's sensor readings, validated.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Reading {
    /// The readings; a sensor in [`Reading::predict`] holds whatever arrived (maybe
    /// nothing, maybe NaN) and must not be used.
    pub measurements: Measurements,
    /// Sensors the estimator must predict instead of reading ([`IMU_BIT`], joint bits):
    /// stale within the window, or unusable (a fault).
    pub predict: u8,
    /// Joints whose torque must be released: their sample is unusable or their servo
    /// reports a fault, a command timeout or disabled output.
    pub release: u8,
    /// The first fault found, if any.
    pub fault: Option<FaultReason>,
    /// Whether any sample was stamped in the future ([`FaultReason::torque_is_unsafe`]),
    /// even if an earlier sensor's fault is the one named in [`Reading::fault`]: the
    /// answer must be limp, not a descent.
    pub from_future: bool,
}

fn bump(c: &mut u32) {
    *c = c.saturating_add(1);
}

/// What the caller expects of the servos' `disabled` flag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// Outputs should be enabled: a disabled servo is a fault.
    Enabled,
    /// Outputs are (or were just) disabled: the flag is expected.
    Either,
}

/// Reads the IMU and the four joints and validates them at time `now_us` with the
/// staleness limit `stale_us`; a sample stale by at most `limits.ride_through_us` is
/// marked to be predicted instead of a fault.
pub fn read<S: Sensors>(
    sensors: &mut S,
    now_us: u64,
    stale_us: u64,
    limits: &SensorLimits,
    expect: Expect,
    counters: &mut ErrorCounters,
) -> Reading {
    let mut out = Reading::default();
    read_into(
        sensors, now_us, stale_us, limits, expect, counters, &mut out,
    );
    out
}

/// [`read`] into `out`, every field of which it sets: the caller's slot, so that no
/// reading is copied (on the M4F each copy of a [`Reading`] is a 128-byte `memcpy`, some
/// 170 instructions).
pub fn read_into<S: Sensors>(
    sensors: &mut S,
    now_us: u64,
    stale_us: u64,
    limits: &SensorLimits,
    expect: Expect,
    counters: &mut ErrorCounters,
    out: &mut Reading,
) {
    // Every check of a sample is first made in one go; only a sample that fails one
    // (rare) takes the out-of-line path that names, counts and classifies the problem.
    out.predict = 0;
    out.release = 0;
    out.fault = None;
    out.from_future = false;
    let window_us = u64::from(limits.ride_through_us).max(stale_us);

    match sensors.imu() {
        Err(e) => {
            out.measurements.imu = ImuReading::default();
            out.predict |= IMU_BIT;
            note(
                out,
                FaultReason::ImuUnavailable(e),
                &mut counters.imu_unavailable,
            );
        }
        Ok(imu) => {
            // `age <= stale_us` also means within the window (`window_us >= stale_us`).
            let fresh = imu.timestamp_us <= now_us
                && now_us - imu.timestamp_us <= stale_us
                && within(imu.gyro_z, limits.gyro_rad_s)
                && imu.accel.x.is_finite()
                && imu.accel.y.is_finite()
                && !imu.fault;
            if !fresh {
                check_imu(&imu, now_us, stale_us, window_us, limits, counters, out);
            }
            out.measurements.imu = imu;
        }
    }

    for (slot, j) in out.measurements.joints.iter_mut().zip(Joint::ALL) {
        let bit = 1u8 << j.index();
        match sensors.joint(j) {
            Err(e) => {
                *slot = JointReading::default();
                out.predict |= bit;
                out.release |= bit;
                note_joint(
                    &mut out.fault,
                    &mut out.from_future,
                    FaultReason::JointUnavailable(j, e),
                    &mut counters.joint_unavailable,
                );
            }
            Ok(s) => {
                let fresh = s.timestamp_us <= now_us
                    && now_us - s.timestamp_us <= stale_us
                    && within(s.angle, limits.joint_angle_rad)
                    && within(s.velocity, limits.joint_velocity_rad_s)
                    && !s.status.fault
                    && !s.status.cmd_timeout
                    && !(s.status.disabled && expect == Expect::Enabled);
                if !fresh {
                    let verdict = check_joint(
                        &s,
                        j,
                        now_us,
                        stale_us,
                        window_us,
                        limits,
                        expect,
                        counters,
                        &mut out.fault,
                        &mut out.from_future,
                    );
                    match verdict {
                        JointVerdict::Fresh => {}
                        JointVerdict::Predicted => out.predict |= bit,
                        JointVerdict::Unusable => {
                            out.predict |= bit;
                            out.release |= bit;
                        }
                        JointVerdict::Released => out.release |= bit,
                    }
                }
                if s.status.torque_limited {
                    bump(&mut counters.servo_torque_limited);
                }
                *slot = s;
            }
        }
    }
}

/// Counts a problem with counter `c` and keeps the first fault of the tick.
fn note(out: &mut Reading, r: FaultReason, c: &mut u32) {
    note_joint(&mut out.fault, &mut out.from_future, r, c);
}

/// [`note`] on the fields of a [`Reading`] whose measurements are borrowed elsewhere.
#[cold]
fn note_joint(
    first: &mut Option<FaultReason>,
    from_future: &mut bool,
    r: FaultReason,
    c: &mut u32,
) {
    bump(c);
    *from_future |= matches!(
        r,
        FaultReason::ImuFromFuture | FaultReason::JointFromFuture(_)
    );
    if first.is_none() {
        *first = Some(r);
    }
}

/// The IMU sample that failed the fresh check: what is wrong, counted, and whether it is
/// to be predicted.
#[cold]
#[inline(never)]
fn check_imu(
    imu: &ImuReading,
    now_us: u64,
    stale_us: u64,
    window_us: u64,
    limits: &SensorLimits,
    counters: &mut ErrorCounters,
    out: &mut Reading,
) {
    let age = now_us.saturating_sub(imu.timestamp_us);
    // A stamp after `now` has no age: `saturating_sub` would call it fresh forever.
    if imu.timestamp_us > now_us {
        out.predict |= IMU_BIT;
        note(out, FaultReason::ImuFromFuture, &mut counters.imu_future);
    } else if age > window_us {
        out.predict |= IMU_BIT;
        note(out, FaultReason::ImuStale, &mut counters.imu_stale);
    } else if !(within(imu.gyro_z, limits.gyro_rad_s)
        && imu.accel.x.is_finite()
        && imu.accel.y.is_finite())
    {
        // A clipped accelerometer is not a fault (an impact can do it): the
        // estimator's gate ignores readings far from 1 g.
        out.predict |= IMU_BIT;
        note(out, FaultReason::ImuInvalid, &mut counters.imu_invalid);
    } else if imu.fault {
        out.predict |= IMU_BIT;
        note(out, FaultReason::ImuFault, &mut counters.imu_fault);
    } else if age > stale_us {
        out.predict |= IMU_BIT;
        bump(&mut counters.imu_predicted);
    }
}

/// What [`check_joint`] found.
enum JointVerdict {
    /// Usable.
    Fresh,
    /// Stale within the window: to be predicted.
    Predicted,
    /// Not to be used, and its torque released.
    Unusable,
    /// Usable, but its servo must get no torque.
    Released,
}

/// The joint sample that failed the fresh check: what is wrong (the first problem in
/// this order), counted, and what to do with it. The torque-limited flag is not a
/// problem and is counted by the caller.
#[allow(clippy::too_many_arguments)]
#[cold]
#[inline(never)]
fn check_joint(
    s: &JointReading,
    j: Joint,
    now_us: u64,
    stale_us: u64,
    window_us: u64,
    limits: &SensorLimits,
    expect: Expect,
    counters: &mut ErrorCounters,
    first: &mut Option<FaultReason>,
    from_future: &mut bool,
) -> JointVerdict {
    let mut note = |r: FaultReason, c: &mut u32| note_joint(first, from_future, r, c);
    let age = now_us.saturating_sub(s.timestamp_us);
    if s.timestamp_us > now_us {
        note(FaultReason::JointFromFuture(j), &mut counters.joint_future);
        JointVerdict::Unusable
    } else if age > window_us {
        note(FaultReason::JointStale(j), &mut counters.joint_stale);
        JointVerdict::Unusable
    } else if !(within(s.angle, limits.joint_angle_rad)
        && within(s.velocity, limits.joint_velocity_rad_s))
    {
        note(FaultReason::JointInvalid(j), &mut counters.joint_invalid);
        JointVerdict::Unusable
    } else if s.status.fault {
        note(FaultReason::ServoFault(j), &mut counters.servo_fault);
        JointVerdict::Released
    } else if s.status.cmd_timeout {
        note(
            FaultReason::ServoCommandTimeout(j),
            &mut counters.servo_cmd_timeout,
        );
        JointVerdict::Released
    } else if s.status.disabled && expect == Expect::Enabled {
        note(FaultReason::ServoDisabled(j), &mut counters.servo_disabled);
        JointVerdict::Released
    } else if age > stale_us {
        if let Some(c) = counters.joint_predicted.get_mut(j.index()) {
            bump(c);
        }
        JointVerdict::Predicted
    } else {
        JointVerdict::Fresh
    }
}
