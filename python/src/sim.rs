//! The simulated robot bus in-process: [`Sim`].
//!
//! The same loop as `biped-sim serve` (see `biped_host_sim::serve::serve`), with Python
//! as the one socketcand client, `Port::Client(0)`:
//! `begin_period` (sensors sample, bus runs to the controller's phase, frames out to
//! Python), Python's frames enter the bus, the firmware ticks (if on), `end_period`
//! (bus to the period's end, frames out, plant integrates), and the next `begin_period`.
//!
//! Two paces. Lockstep: a period ends when Python sends a valid `TorqueCommand`, or on
//! [`Sim::advance`]; nothing else moves time, so the same seed and the same calls give
//! the same frames bit for bit. Free-running: on every call the world first catches up
//! with the wall clock times the speed factor.

use std::collections::VecDeque;
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use biped_firmware::protocol::frame::{
    CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_ERR_MASK, CAN_RTR_FLAG, CAN_SFF_MASK,
};
use biped_firmware::protocol::{CanFrame, Message, TorqueCommand};
use biped_host_sim::bus::{BusConfig, Port};
use biped_host_sim::controller::Controller;
use biped_host_sim::devices::{ImuConfig, Window};
use biped_host_sim::scenario::{Scenario, ScenarioParams};
use biped_host_sim::time::{ns_from_secs, secs_from_ns};
use biped_host_sim::world::{BusFault, Push, WorldConfig};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyByteArray, PyDict, PyList, PyType};

use crate::{FirmwareController, World};

/// Python's port on the bus.
const PYTHON_PORT: Port = Port::Client(0);

/// Most periods one call runs to catch up with the wall clock in free-running mode, so
/// that a call returns within a bounded time after a long pause of the caller.
const MAX_CATCH_UP: u64 = 2_000;

const SCENARIOS: [Scenario; 5] = [
    Scenario::Stand,
    Scenario::Push,
    Scenario::SensorFault,
    Scenario::ServoFault,
    Scenario::BusBurst,
];

/// A frame as Python receives it.
#[derive(Debug, Clone, Copy)]
struct RxFrame {
    /// End of transmission (s, simulated).
    time: f64,
    frame: CanFrame,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Pace {
    Lockstep,
    /// Simulated seconds per wall second.
    Free(f64),
}

struct Inner {
    world: World,
    firmware: Option<FirmwareController>,
    pace: Pace,
    started: Instant,
    rx: VecDeque<RxFrame>,
    rx_capacity: usize,
    rx_overruns: u64,
    receive_own: bool,
    tx_frames: u64,
}

impl Inner {
    fn collect(&mut self) {
        let receive_own = self.receive_own;
        for d in self.world.drain_outbox() {
            if d.origin == PYTHON_PORT && !receive_own {
                continue;
            }
            if self.rx.len() >= self.rx_capacity {
                // As a socket's receive buffer: the newest frame is dropped, and counted.
                self.rx_overruns += 1;
                continue;
            }
            self.rx.push_back(RxFrame {
                time: secs_from_ns(d.time_ns),
                frame: d.frame,
            });
        }
    }

    /// Ends the current period and begins the next, as `serve` does. A plant error holds
    /// the state and is counted in the world's statistics; it never ends the simulation.
    fn complete_period(&mut self) {
        if let Some(fw) = self.firmware.as_mut() {
            fw.tick(self.world.controller_time_us());
        }
        let _ = self.world.end_period();
        self.collect();
        let _ = self.world.begin_period();
        self.collect();
    }

    fn catch_up(&mut self) {
        if let Pace::Free(speed) = self.pace {
            let due = self.started.elapsed().as_secs_f64() * speed
                / secs_from_ns(self.world.config().period_ns);
            let target = (due.floor() as u64).min(self.world.tick() + MAX_CATCH_UP);
            while self.world.tick() < target {
                self.complete_period();
            }
        }
    }
}

fn window(arg: &str, from: f64, to: f64) -> PyResult<Window> {
    if from.is_nan() || to.is_nan() || from > to || from < 0.0 {
        return Err(PyValueError::new_err(format!(
            "{arg}: window ({from}, {to}) must have 0 <= from <= to (s)"
        )));
    }
    Ok(Window::from_secs(from, to))
}

fn probability(arg: &str, p: f64) -> PyResult<f64> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(PyValueError::new_err(format!(
            "{arg}: {p} is not a probability in [0, 1]"
        )))
    }
}

fn finite(arg: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(PyValueError::new_err(format!("{arg}: {v} is not finite")))
    }
}

fn joint(arg: &str, j: usize) -> PyResult<usize> {
    if j < 4 {
        Ok(j)
    } else {
        Err(PyValueError::new_err(format!(
            "{arg}: joint {j} out of range 0..4 (hip_left, hip_right, knee_left, knee_right)"
        )))
    }
}

/// The simulated robot bus. Thread-safe: every method takes the simulation's lock, and
/// runs of periods release the GIL.
#[pyclass(frozen, module = "biped_sim._native")]
pub struct Sim {
    inner: Mutex<Inner>,
}

impl Sim {
    /// Takes up to `max` received frames, catching up with the wall clock first in
    /// free-running mode. Without the GIL only when it must wait for the lock or run
    /// periods: the receive loop's common case is one uncontended lock.
    fn drain(&self, py: Python<'_>, max: usize) -> PyResult<Vec<RxFrame>> {
        let take = |inner: &mut Inner| {
            let n = max.min(inner.rx.len());
            inner.rx.drain(..n).collect()
        };
        if let Ok(mut inner) = self.inner.try_lock() {
            if inner.pace == Pace::Lockstep {
                return Ok(take(&mut inner));
            }
        }
        py.detach(|| {
            let mut inner = self.lock()?;
            inner.catch_up();
            Ok(take(&mut inner))
        })
    }

    fn lock(&self) -> PyResult<MutexGuard<'_, Inner>> {
        self.inner
            .lock()
            .map_err(|_| PyRuntimeError::new_err("the simulation panicked earlier"))
    }
}

#[pymethods]
impl Sim {
    /// A world at rest in its stance at time 0, its first period begun.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (
        *, scenario = "stand", seed = 1, firmware = false, pace = "lockstep", speed = 1.0,
        imu_noise = 1.0, bus_loss = 0.0, bus_corruption = 0.0, bitrate = 1_000_000,
        substeps = 4, push_ns = 5.0, push_time = 2.0, fault_time = 2.0,
        pushes = Vec::new(), servo_silent = Vec::new(), servo_fault = Vec::new(),
        imu_dropout = Vec::new(), imu_fault = Vec::new(), bus_faults = Vec::new(),
        receive_own_messages = false, rx_capacity = 1 << 20,
    ))]
    fn new(
        scenario: &str,
        seed: u64,
        firmware: bool,
        pace: &str,
        speed: f64,
        imu_noise: f64,
        bus_loss: f64,
        bus_corruption: f64,
        bitrate: u32,
        substeps: u32,
        push_ns: f64,
        push_time: f64,
        fault_time: f64,
        pushes: Vec<(f64, f32, f32)>,
        servo_silent: Vec<(usize, f64, f64)>,
        servo_fault: Vec<(usize, f64, f64)>,
        imu_dropout: Vec<(f64, f64)>,
        imu_fault: Vec<(f64, f64)>,
        bus_faults: Vec<(f64, f64, f64, f64)>,
        receive_own_messages: bool,
        rx_capacity: usize,
    ) -> PyResult<Self> {
        let scenario = SCENARIOS
            .iter()
            .copied()
            .find(|s| s.name() == scenario)
            .ok_or_else(|| {
                let names: Vec<_> = SCENARIOS.iter().map(|s| s.name()).collect();
                PyValueError::new_err(format!(
                    "scenario: unknown {scenario:?}, expected one of {names:?}"
                ))
            })?;
        let pace = match pace {
            "lockstep" => Pace::Lockstep,
            "free" => {
                if !(speed.is_finite() && speed > 0.0) {
                    return Err(PyValueError::new_err(format!(
                        "speed: {speed} must be finite and > 0 (simulated s per wall s)"
                    )));
                }
                Pace::Free(speed)
            }
            other => {
                return Err(PyValueError::new_err(format!(
                    "pace: unknown {other:?}, expected \"lockstep\" or \"free\""
                )))
            }
        };
        if !(0.0..=100.0).contains(&imu_noise) {
            return Err(PyValueError::new_err(format!(
                "imu_noise: {imu_noise} must be in [0, 100]"
            )));
        }
        if !(10_000..=1_000_000).contains(&bitrate) {
            return Err(PyValueError::new_err(format!(
                "bitrate: {bitrate} must be in 10000..=1000000 (bit/s)"
            )));
        }
        if !(1..=64).contains(&substeps) {
            return Err(PyValueError::new_err(format!(
                "substeps: {substeps} must be in 1..=64"
            )));
        }
        if rx_capacity == 0 {
            return Err(PyValueError::new_err("rx_capacity: must be at least 1"));
        }
        let mut cfg = WorldConfig {
            seed,
            substeps,
            bus: BusConfig {
                bitrate,
                loss: probability("bus_loss", bus_loss)?,
                corruption: probability("bus_corruption", bus_corruption)?,
                seed,
            },
            ..WorldConfig::default()
        };
        let d = ImuConfig::default();
        cfg.imu = ImuConfig {
            gyro_noise: d.gyro_noise * imu_noise,
            gyro_bias: d.gyro_bias * imu_noise,
            accel_noise: d.accel_noise * imu_noise,
            accel_bias: [d.accel_bias[0] * imu_noise, d.accel_bias[1] * imu_noise],
            ..d
        };
        let params = ScenarioParams {
            push_ns: finite("push_ns", push_ns)? as f32,
            push_time: finite("push_time", push_time)?,
            fault_time: finite("fault_time", fault_time)?,
            ..ScenarioParams::default()
        };
        scenario.apply(&params, &mut cfg);
        for (t, fx, fy) in pushes {
            if !(t.is_finite() && t >= 0.0 && fx.is_finite() && fy.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "pushes: ({t}, {fx}, {fy}) must be finite (time >= 0 s, impulse N s)"
                )));
            }
            cfg.pushes.push(Push {
                time_ns: ns_from_secs(t),
                impulse: [fx, fy],
            });
        }
        for (j, a, b) in servo_silent {
            let w = window("servo_silent", a, b)?;
            cfg.faults.servos[joint("servo_silent", j)?].silent.push(w);
        }
        for (j, a, b) in servo_fault {
            let w = window("servo_fault", a, b)?;
            cfg.faults.servos[joint("servo_fault", j)?].fault.push(w);
        }
        for (a, b) in imu_dropout {
            cfg.faults.imu.dropout.push(window("imu_dropout", a, b)?);
        }
        for (a, b) in imu_fault {
            cfg.faults.imu.fault.push(window("imu_fault", a, b)?);
        }
        for (a, b, loss, corruption) in bus_faults {
            cfg.faults.bus.push(BusFault {
                window: window("bus_faults", a, b)?,
                loss: probability("bus_faults loss", loss)?,
                corruption: probability("bus_faults corruption", corruption)?,
            });
        }
        let mut fw = if firmware {
            Some(
                FirmwareController::new(&cfg)
                    .map_err(|e| PyValueError::new_err(format!("firmware: {e}")))?,
            )
        } else {
            None
        };
        let mut world =
            World::new(cfg).map_err(|e| PyValueError::new_err(format!("world: {e}")))?;
        if let Some(fw) = fw.as_mut() {
            fw.attach(&mut world);
        }
        let mut inner = Inner {
            world,
            firmware: fw,
            pace,
            started: Instant::now(),
            rx: VecDeque::new(),
            rx_capacity,
            rx_overruns: 0,
            receive_own: receive_own_messages,
            tx_frames: 0,
        };
        let _ = inner.world.begin_period();
        inner.collect();
        Ok(Sim {
            inner: Mutex::new(inner),
        })
    }

    /// Puts a frame from Python on the bus, at the controller's phase of the current
    /// period. `can_id` in SocketCAN form (id | CAN_EFF_FLAG | CAN_RTR_FLAG).
    ///
    /// In lockstep a valid `TorqueCommand` then ends the period; returns whether it did.
    fn send(&self, py: Python<'_>, can_id: u32, data: &[u8], dlc: u8) -> PyResult<bool> {
        if can_id & CAN_ERR_FLAG != 0 {
            return Err(PyValueError::new_err(
                "error frames cannot be sent: a node signals errors, it does not transmit them",
            ));
        }
        let id = can_id & !(CAN_EFF_FLAG | CAN_RTR_FLAG);
        let extended = can_id & CAN_EFF_FLAG != 0;
        let limit = if extended { 0x1FFF_FFFF } else { 0x7FF };
        if id > limit {
            return Err(PyValueError::new_err(format!(
                "arbitration_id 0x{id:X} does not fit a {} identifier",
                if extended { "29-bit" } else { "11-bit" }
            )));
        }
        let frame = if can_id & CAN_RTR_FLAG != 0 {
            CanFrame::remote_frame(to_id(id, extended)?, dlc)
        } else {
            CanFrame::data_frame(to_id(id, extended)?, data)
        }
        .map_err(|e| PyValueError::new_err(format!("invalid frame: {e:?}")))?;
        // The lock is taken and released without the GIL: a thread that holds it while
        // running periods never waits for the GIL with it.
        py.detach(|| {
            let mut inner = self.lock()?;
            inner.catch_up();
            inner.world.submit(frame, PYTHON_PORT);
            inner.tx_frames += 1;
            let command = frame.standard_id() == Some(TorqueCommand::ID)
                && matches!(Message::parse(&frame), Ok(Message::TorqueCommand(_)));
            if command && inner.pace == Pace::Lockstep {
                inner.complete_period();
                Ok(true)
            } else {
                Ok(false)
            }
        })
    }

    /// Runs `periods` whole periods (lockstep or not); returns the periods completed so far.
    fn advance(&self, py: Python<'_>, periods: u64) -> PyResult<u64> {
        py.detach(|| {
            let mut inner = self.lock()?;
            for _ in 0..periods {
                inner.complete_period();
            }
            Ok(inner.world.tick())
        })
    }

    /// Up to `max` received frames, oldest first, as instances of python-can's
    /// `Message` class `cls`, built here without its `__init__` (the receive path's cost
    /// is the object, not the call): the attributes python-can's SocketCAN interface sets,
    /// an error frame as `is_error_frame` with the error class as `arbitration_id`.
    fn take_messages<'py>(
        &self,
        py: Python<'py>,
        max: usize,
        cls: &Bound<'py, PyType>,
        channel: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyList>> {
        let frames = self.drain(py, max)?;
        if frames.is_empty() {
            return Ok(PyList::empty(py));
        }
        let new = cls.getattr(intern!(py, "__new__"))?;
        let f = PyBool::new(py, false).to_owned().into_any();
        let t = PyBool::new(py, true).to_owned().into_any();
        let list = PyList::empty(py);
        for r in &frames {
            let fr = r.frame;
            let id = fr.can_id();
            let error = id & CAN_ERR_FLAG != 0;
            let extended = !error && id & CAN_EFF_FLAG != 0;
            let remote = !error && id & CAN_RTR_FLAG != 0;
            let arbitration_id = if error {
                id & CAN_ERR_MASK
            } else if extended {
                id & CAN_EFF_MASK
            } else {
                id & CAN_SFF_MASK
            };
            let m = new.call1((cls,))?;
            let flag = |b: bool| if b { &t } else { &f };
            m.setattr(intern!(py, "timestamp"), r.time)?;
            m.setattr(intern!(py, "arbitration_id"), arbitration_id)?;
            m.setattr(intern!(py, "is_extended_id"), flag(extended))?;
            m.setattr(intern!(py, "is_remote_frame"), flag(remote))?;
            m.setattr(intern!(py, "is_error_frame"), flag(error))?;
            m.setattr(intern!(py, "channel"), channel)?;
            m.setattr(intern!(py, "is_fd"), &f)?;
            m.setattr(intern!(py, "is_rx"), &t)?;
            m.setattr(intern!(py, "bitrate_switch"), &f)?;
            m.setattr(intern!(py, "error_state_indicator"), &f)?;
            let data = if remote { &[][..] } else { fr.data() };
            m.setattr(intern!(py, "data"), PyByteArray::new(py, data))?;
            m.setattr(intern!(py, "dlc"), fr.len())?;
            list.append(m)?;
        }
        Ok(list)
    }

    /// Frames waiting for Python.
    fn pending(&self) -> PyResult<usize> {
        Ok(self.lock()?.rx.len())
    }

    /// Wall seconds until the next period is due (free-running; 0 when one is due now,
    /// infinity in lockstep, where only Python moves time).
    fn seconds_to_next_period(&self) -> PyResult<f64> {
        let inner = self.lock()?;
        Ok(match inner.pace {
            Pace::Lockstep => f64::INFINITY,
            Pace::Free(speed) => {
                let next =
                    (inner.world.tick() + 1) as f64 * secs_from_ns(inner.world.config().period_ns);
                (next / speed - inner.started.elapsed().as_secs_f64()).max(0.0)
            }
        })
    }

    /// Periods completed.
    #[getter]
    fn tick(&self) -> PyResult<u64> {
        Ok(self.lock()?.world.tick())
    }

    /// Start of the current period (s, simulated).
    #[getter]
    fn time(&self) -> PyResult<f64> {
        Ok(self.lock()?.world.time())
    }

    /// The control period (s).
    #[getter]
    fn period(&self) -> PyResult<f64> {
        Ok(secs_from_ns(self.lock()?.world.config().period_ns))
    }

    /// The plant's true state at the start of the current period and what acted on it:
    /// a dict of `time` (s), `q`, `qd` (7 each), `foot_forces` `[F_Lx, F_Ly, F_Rx, F_Ry]`
    /// (N), `applied` (the last period's mean joint moments, N m), `hip_height` (m).
    fn truth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let inner = self.lock()?;
        let plant = inner.world.plant();
        let s = plant.state();
        let f = plant.foot_forces();
        let d = PyDict::new(py);
        d.set_item("time", inner.world.time())?;
        d.set_item("q", s.q.to_vec())?;
        d.set_item("qd", s.qd.to_vec())?;
        d.set_item(
            "foot_forces",
            vec![f.left.x, f.left.y, f.right.x, f.right.y],
        )?;
        d.set_item("applied", plant.applied_torques().to_array().to_vec())?;
        d.set_item("hip_height", plant.kinematics().hip.pos.y)?;
        Ok(d)
    }

    /// The world's counters as JSON (bus, servos, IMU, plant, torque commands, error
    /// frames, ...), plus Python's own: frames sent, receive-buffer overruns.
    fn stats_json(&self) -> PyResult<String> {
        let inner = self.lock()?;
        let mut v = serde_json::to_value(inner.world.stats())
            .map_err(|e| PyRuntimeError::new_err(format!("stats: {e}")))?;
        if let Some(o) = v.as_object_mut() {
            o.insert("python_tx_frames".into(), inner.tx_frames.into());
            o.insert("python_rx_overruns".into(), inner.rx_overruns.into());
        }
        Ok(v.to_string())
    }

    /// The firmware's mode, latched fault, scheduler and CAN link counters, or `None`
    /// without the firmware.
    fn firmware<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let inner = self.lock()?;
        let Some(fw) = inner.firmware.as_ref() else {
            return Ok(None);
        };
        let st = fw.status();
        let d = PyDict::new(py);
        d.set_item("mode", format!("{:?}", st.mode))?;
        d.set_item(
            "fault",
            st.fault.map(|f| (format!("{:?}", f.reason), f.time)),
        )?;
        d.set_item("ticks", st.ticks)?;
        d.set_item("overruns", st.overruns)?;
        d.set_item("missed_periods", st.missed_periods)?;
        let link = PyDict::new(py);
        for (k, v) in fw.link_counters_list() {
            link.set_item(k, v)?;
        }
        d.set_item("link", link)?;
        d.set_item("counters", fw.counters().to_string())?;
        Ok(Some(d))
    }

    /// Puts the robot back in its initial stance at rest (time and counters go on); the
    /// firmware, if on, restarts as after a power cycle.
    fn reset_robot(&self) -> PyResult<()> {
        let mut inner = self.lock()?;
        let _ = inner.world.reset();
        if let Some(fw) = inner.firmware.as_mut() {
            Controller::reset(fw);
        }
        Ok(())
    }
}

trait LinkCountersList {
    fn link_counters_list(&self) -> Vec<(&'static str, u64)>;
}

impl LinkCountersList for FirmwareController {
    fn link_counters_list(&self) -> Vec<(&'static str, u64)> {
        Controller::link_counters(self)
    }
}

fn to_id(id: u32, extended: bool) -> PyResult<embedded_can::Id> {
    let id = if extended {
        embedded_can::ExtendedId::new(id).map(embedded_can::Id::Extended)
    } else {
        u16::try_from(id)
            .ok()
            .and_then(embedded_can::StandardId::new)
            .map(embedded_can::Id::Standard)
    };
    id.ok_or_else(|| PyValueError::new_err("identifier out of range"))
}
