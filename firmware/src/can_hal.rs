//! The HAL over CAN: the protocol's [`CanLink`] on any `embedded_can::nb::Can` bus plus a
//! monotonic clock. A real MCU's CAN peripheral driver plugs in unchanged; so does the
//! host simulator's bus endpoint.
//!
//! Each tick, [`Sensors::poll`] drains the receive FIFO into the link (stamping frames
//! with the tick's time); reads return the latest sample of each source with that stamp,
//! so staleness is judged by the firmware. [`Actuators::command`] encodes a
//! `TorqueCommand` with a running sequence number, queues it (replacing any older one
//! still queued) and flushes. [`Actuators::report`] publishes the MCU's `Status` and
//! `Heartbeat` (node [`Node::Mcu`]).

use embedded_can::nb::Can;

use crate::fault::{FaultReason, HealthReport, Mode, SensorError};
use crate::hal::{
    ActuatorError, Actuators, Clock, ImuReading, Joint, JointCommand, JointReading, MotionRequest,
    Sensors,
};
use crate::protocol::{
    self, CanLink, ControllerMode, FaultCode, Heartbeat, Message, MotionStatus, Node, NodeState,
    RxFrame, Status,
};

/// The CAN HAL: a [`CanLink`] with a transmit queue of `TXQ` frames, and a clock.
pub struct CanHal<C: Can, K: Clock, const TXQ: usize = 8> {
    link: CanLink<C, TXQ>,
    clock: K,
    tx_seq: u8,
    status_seq: u8,
    motion_seq: u8,
    heartbeat_counter: u8,
}

impl<C: Can, K: Clock, const TXQ: usize> CanHal<C, K, TXQ> {
    /// A HAL on `bus` with `clock`; nothing received yet.
    pub fn new(bus: C, clock: K) -> Self {
        CanHal {
            link: CanLink::new(bus),
            clock,
            tx_seq: 0,
            status_seq: 0,
            motion_seq: 0,
            heartbeat_counter: 0,
        }
    }

    /// The link, for its counters and the other messages (status, heartbeats).
    pub fn link(&self) -> &CanLink<C, TXQ> {
        &self.link
    }

    /// The link, mutably (e.g. to clear the transmit queue).
    pub fn link_mut(&mut self) -> &mut CanLink<C, TXQ> {
        &mut self.link
    }
}

impl<C: Can, K: Clock, const TXQ: usize> Clock for CanHal<C, K, TXQ> {
    fn now_us(&mut self) -> u64 {
        self.clock.now_us()
    }
}

impl<C: Can, K: Clock, const TXQ: usize> Sensors for CanHal<C, K, TXQ>
where
    C::Frame: RxFrame,
{
    fn poll(&mut self, now_us: u64) {
        self.link.poll(now_us);
    }

    fn foreign_commands(&self) -> u32 {
        self.link.counters().rx_foreign_commands
    }

    fn motion_command(&mut self) -> Option<MotionRequest> {
        let c = self.link.motion_command()?;
        Some(MotionRequest {
            mode: c.value.mode(),
            speed_mps: c.value.speed_mps(),
            seq: c.value.seq(),
            timestamp_us: c.time_us,
        })
    }

    fn imu(&mut self) -> Result<ImuReading, SensorError> {
        let s = self.link.imu_sample().ok_or(SensorError::NoSample)?;
        let v = &s.value;
        let flags = v.flags();
        Ok(ImuReading {
            gyro_z: v.gyro_z_rad_s(),
            accel: biped_model::Vec2::new(v.accel_x_m_s2(), v.accel_y_m_s2()),
            seq: v.seq(),
            // A clipped reading (`saturated`) is not a fault: the estimator gates the
            // accelerometer, and a clipped gyro means a fall the fall check sees.
            fault: flags.gyro_fault || flags.accel_fault,
            timestamp_us: s.time_us,
        })
    }

    fn joint(&mut self, joint: Joint) -> Result<JointReading, SensorError> {
        let s = self
            .link
            .joint_feedback(joint)
            .ok_or(SensorError::NoSample)?;
        let v = &s.value;
        Ok(JointReading {
            angle: v.angle_rad(),
            velocity: v.velocity_rad_s(),
            seq: v.seq(),
            status: v.flags(),
            timestamp_us: s.time_us,
        })
    }
}

/// The protocol's code for why the firmware went safe.
fn fault_code(reason: FaultReason) -> FaultCode {
    match reason {
        FaultReason::ImuUnavailable(_)
        | FaultReason::ImuStale
        | FaultReason::ImuFromFuture
        | FaultReason::JointUnavailable(..)
        | FaultReason::JointStale(_)
        | FaultReason::JointFromFuture(_) => FaultCode::SensorStale,
        FaultReason::ImuInvalid | FaultReason::JointInvalid(_) | FaultReason::Model(_) => {
            FaultCode::SensorOutOfRange
        }
        FaultReason::ImuFault | FaultReason::ServoFault(_) => FaultCode::SensorFault,
        FaultReason::ServoCommandTimeout(_) | FaultReason::ServoDisabled(_) => {
            FaultCode::CommandTimeout
        }
        FaultReason::FallTilt | FaultReason::FallHipLow => FaultCode::Fall,
        FaultReason::ClockBackward
        | FaultReason::ClockStalled
        | FaultReason::Overruns
        | FaultReason::NonFiniteTorque => FaultCode::Overrun,
        FaultReason::ForeignCommand => FaultCode::BusError,
    }
}

impl<C: Can, K: Clock, const TXQ: usize> Actuators for CanHal<C, K, TXQ> {
    fn command(&mut self, cmd: &JointCommand) -> Result<(), ActuatorError> {
        self.tx_seq = self.tx_seq.wrapping_add(1) & 0x0F;
        let wire = protocol::TorqueCommand::new(cmd.torques.to_array(), self.tx_seq, cmd.enable)
            .map_err(|_| ActuatorError::Encode)?;
        let sent = self.link.send(&Message::TorqueCommand(wire));
        // Flush whatever is queued even if this one was refused.
        self.link.flush();
        sent.map_err(ActuatorError::from)
    }

    fn report(&mut self, health: &HealthReport) -> Result<(), ActuatorError> {
        let state = match health.mode {
            Mode::Idle | Mode::Stand | Mode::Walk => NodeState::Operational,
            Mode::Safe => NodeState::Safe,
        };
        let status = Status {
            state,
            fault: health.fault.map_or(FaultCode::None, fault_code),
            error_count: u16::try_from(health.error_count).unwrap_or(u16::MAX),
            detail: u16::try_from(health.overruns).unwrap_or(u16::MAX),
            temperature_c: None,
            seq: self.status_seq,
        };
        self.status_seq = self.status_seq.wrapping_add(1);
        let heartbeat = Heartbeat {
            state,
            counter: self.heartbeat_counter,
        };
        self.heartbeat_counter = self.heartbeat_counter.wrapping_add(1);
        let mode = match health.mode {
            Mode::Idle => ControllerMode::Idle,
            Mode::Stand => ControllerMode::Stand,
            Mode::Walk => ControllerMode::Walk,
            Mode::Safe => ControllerMode::Safe,
        };
        // A NaN speed is reported as 0 rather than not at all: the mode still matters.
        let finite = |v: Option<f32>| v.filter(|v| v.is_finite()).unwrap_or(0.0);
        let motion = MotionStatus::new(
            mode,
            u16::try_from(health.steps).unwrap_or(u16::MAX),
            finite(health.walk_command_mps),
            finite(health.step_speed_mps),
            self.motion_seq,
        )
        .map_err(|_| ActuatorError::Encode)?
        .with_walk_refused(health.walk_refused);
        self.motion_seq = self.motion_seq.wrapping_add(1);
        let node = Node::Mcu;
        let a = self.link.send(&Message::Status { node, status });
        let b = self.link.send(&Message::Heartbeat { node, heartbeat });
        let c = self.link.send(&Message::MotionStatus(motion));
        self.link.flush();
        a.and(b).and(c).map_err(ActuatorError::from)
    }
}
