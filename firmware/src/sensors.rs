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
    let mut first: Option<FaultReason> = None;
    let mut from_future = false;
    let mut note = |r: FaultReason, c: &mut u32| {
        bump(c);
        from_future |= matches!(
            r,
            FaultReason::ImuFromFuture | FaultReason::JointFromFuture(_)
        );
        if first.is_none() {
            first = Some(r);
        }
    };
    let mut m = Measurements::default();
    let mut predict = 0u8;
    let mut release = 0u8;
    let window_us = u64::from(limits.ride_through_us).max(stale_us);

    match sensors.imu() {
        Err(e) => {
            predict |= IMU_BIT;
            note(
                FaultReason::ImuUnavailable(e),
                &mut counters.imu_unavailable,
            );
        }
        Ok(imu) => {
            let age = now_us.saturating_sub(imu.timestamp_us);
            // A stamp after `now` has no age: `saturating_sub` would call it fresh forever.
            if imu.timestamp_us > now_us {
                predict |= IMU_BIT;
                note(FaultReason::ImuFromFuture, &mut counters.imu_future);
            } else if age > window_us {
                predict |= IMU_BIT;
                note(FaultReason::ImuStale, &mut counters.imu_stale);
            } else if !(within(imu.gyro_z, limits.gyro_rad_s)
                && imu.accel.x.is_finite()
                && imu.accel.y.is_finite())
            {
                // A clipped accelerometer is not a fault (an impact can do it): the
                // estimator's gate ignores readings far from 1 g.
                predict |= IMU_BIT;
                note(FaultReason::ImuInvalid, &mut counters.imu_invalid);
            } else if imu.fault {
                predict |= IMU_BIT;
                note(FaultReason::ImuFault, &mut counters.imu_fault);
            } else if age > stale_us {
                predict |= IMU_BIT;
                bump(&mut counters.imu_predicted);
            }
            m.imu = imu;
        }
    }

    for (slot, j) in m.joints.iter_mut().zip(Joint::ALL) {
        let bit = 1u8 << j.index();
        match sensors.joint(j) {
            Err(e) => {
                predict |= bit;
                release |= bit;
                note(
                    FaultReason::JointUnavailable(j, e),
                    &mut counters.joint_unavailable,
                );
            }
            Ok(s) => {
                let verdict = check_joint(
                    &s, j, now_us, stale_us, window_us, limits, expect, counters, &mut note,
                );
                match verdict {
                    JointVerdict::Fresh => {}
                    JointVerdict::Predicted => predict |= bit,
                    JointVerdict::Unusable => {
                        predict |= bit;
                        release |= bit;
                    }
                    JointVerdict::Released => release |= bit,
                }
                *slot = s;
            }
        }
    }
    Reading {
        measurements: m,
        predict,
        release,
        fault: first,
        from_future,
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

#[allow(clippy::too_many_arguments)]
fn check_joint(
    s: &JointReading,
    j: Joint,
    now_us: u64,
    stale_us: u64,
    window_us: u64,
    limits: &SensorLimits,
    expect: Expect,
    counters: &mut ErrorCounters,
    note: &mut impl FnMut(FaultReason, &mut u32),
) -> JointVerdict {
    let age = now_us.saturating_sub(s.timestamp_us);
    let verdict = if s.timestamp_us > now_us {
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
    };
    if s.status.torque_limited {
        bump(&mut counters.servo_torque_limited);
    }
    verdict
}
