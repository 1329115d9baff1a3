//! Reading and validating the sensors: the first stage of every tick. A sample that is
//! missing, stale, stamped in the future, non-finite, out of range or flagged by its sender is a fault; every
//! problem found is counted, and the first (in joint order, IMU first) is returned.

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
    /// IMU samples older than the staleness limit.
    pub imu_stale: u32,
    /// IMU samples stamped later than the tick's time.
    pub imu_future: u32,
    /// IMU samples with NaN, infinite or out-of-range values.
    pub imu_invalid: u32,
    /// IMU samples with the fault flag.
    pub imu_fault: u32,
    /// Joint reads that failed (all joints).
    pub joint_unavailable: u32,
    /// Stale joint samples.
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
    /// Every counter added up (saturating): the `error_count` of the MCU's `Status`.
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
/// staleness limit `stale_us`.
pub fn read<S: Sensors>(
    sensors: &mut S,
    now_us: u64,
    stale_us: u64,
    limits: &SensorLimits,
    expect: Expect,
    counters: &mut ErrorCounters,
) -> Result<Measurements, FaultReason> {
    let mut first: Option<FaultReason> = None;
    let mut note = |r: FaultReason, c: &mut u32| {
        bump(c);
        if first.is_none() {
            first = Some(r);
        }
    };
    let mut m = Measurements::default();

    match sensors.imu() {
        Err(e) => note(
            FaultReason::ImuUnavailable(e),
            &mut counters.imu_unavailable,
        ),
        Ok(imu) => {
            // A stamp after `now` has no age: `saturating_sub` would call it fresh forever.
            if imu.timestamp_us > now_us {
                note(FaultReason::ImuFromFuture, &mut counters.imu_future);
            } else if now_us.saturating_sub(imu.timestamp_us) > stale_us {
                note(FaultReason::ImuStale, &mut counters.imu_stale);
            } else if !(within(imu.gyro_z, limits.gyro_rad_s)
                && imu.accel.x.is_finite()
                && imu.accel.y.is_finite())
            {
                // A clipped accelerometer is not a fault (an impact can do it): the
                // estimator's gate ignores readings far from 1 g.
                note(FaultReason::ImuInvalid, &mut counters.imu_invalid);
            } else if imu.fault {
                note(FaultReason::ImuFault, &mut counters.imu_fault);
            }
            m.imu = imu;
        }
    }

    for (slot, j) in m.joints.iter_mut().zip(Joint::ALL) {
        match sensors.joint(j) {
            Err(e) => note(
                FaultReason::JointUnavailable(j, e),
                &mut counters.joint_unavailable,
            ),
            Ok(s) => {
                check_joint(&s, j, now_us, stale_us, limits, expect, counters, &mut note);
                *slot = s;
            }
        }
    }
    match first {
        None => Ok(m),
        Some(r) => Err(r),
    }
}

#[allow(clippy::too_many_arguments)]
fn check_joint(
    s: &JointReading,
    j: Joint,
    now_us: u64,
    stale_us: u64,
    limits: &SensorLimits,
    expect: Expect,
    counters: &mut ErrorCounters,
    note: &mut impl FnMut(FaultReason, &mut u32),
) {
    if s.timestamp_us > now_us {
        note(FaultReason::JointFromFuture(j), &mut counters.joint_future);
    } else if now_us.saturating_sub(s.timestamp_us) > stale_us {
        note(FaultReason::JointStale(j), &mut counters.joint_stale);
    } else if !(within(s.angle, limits.joint_angle_rad)
        && within(s.velocity, limits.joint_velocity_rad_s))
    {
        note(FaultReason::JointInvalid(j), &mut counters.joint_invalid);
    } else if s.status.fault {
        note(FaultReason::ServoFault(j), &mut counters.servo_fault);
    } else if s.status.cmd_timeout {
        note(
            FaultReason::ServoCommandTimeout(j),
            &mut counters.servo_cmd_timeout,
        );
    } else if s.status.disabled && expect == Expect::Enabled {
        note(FaultReason::ServoDisabled(j), &mut counters.servo_disabled);
    }
    if s.status.torque_limited {
        bump(&mut counters.servo_torque_limited);
    }
}
