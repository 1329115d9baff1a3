//! The simulated world: the plant, the mock devices and the bus, advanced one control
//! period at a time.
//!
//! Time is integer nanoseconds ([`crate::time`]). Period `k` runs from
//! `t_k = k * period` to `t_{k+1}`:
//! 1. scheduled pushes and fault windows take effect; the servos and the IMU sample the
//!    plant at `t_k` and queue their frames;
//! 2. the bus runs to the controller's phase `t_k + controller_phase` and delivers;
//! 3. the controller runs (the in-process firmware through its CAN HAL, or socketcand
//!    clients); its frames enter the bus `compute_delay` later;
//! 4. the bus runs to `t_{k+1}` and delivers: the servos apply a command from their next
//!    cycle, `t_{k+1}` (one frame of latency, [`ServoConfig::latency_cycles`]);
//! 5. the plant integrates `[t_k, t_{k+1})` in sub-steps, the servo lags advancing with it.
//!
//! Nothing that happens to the robot ends the world: a step the plant's model refuses
//! holds the state (counted in [`WorldStats::plant`]); the IMU then reports a fault on
//! the bus for the next period (see [`MockImu::set_plant_held`]), and [`World::reset`]
//! puts the robot back on its feet.

use biped_firmware::protocol::{CanFrame, Message, TorqueCommand};
use biped_model::trig::Minimax;
use biped_model::{FootForces, JointTorques, Model, ModelError, Stance, State, Vec2};
use serde::Serialize;

use crate::bus::{Bus, BusConfig, BusStats, Delivery, EndpointStats, Port, SimCan};
use crate::devices::{
    imu_truth, ImuConfig, ImuFaults, ImuStats, ImuTruth, MockImu, MockServo, RxErrors, ServoConfig,
    ServoFaults, ServoStats, Window,
};
use crate::host::{HostNode, MotionPlan};
use crate::plant::{Plant, PlantConfig, PlantStats};
use crate::time::{secs_from_ns, NS_PER_MS, NS_PER_US};

/// Index of the IMU among the devices ([`Port::Device`]); the servos are 0..4 in
/// [`biped_firmware::protocol::Joint::ALL`] order.
pub const IMU_DEVICE: usize = 4;

/// A push: an impulse at the torso mass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Push {
    /// When (ns): at the start of the first period that begins at or after it.
    pub time_ns: u64,
    /// Impulse (N s), world frame (x forward, y up).
    pub impulse: [f32; 2],
}

/// Bus fault injection during a window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BusFault {
    /// When.
    pub window: Window,
    /// Frame loss probability during it.
    pub loss: f64,
    /// Corruption probability during it.
    pub corruption: f64,
}

/// Bursts of total frame loss on the bus: every frame lost for `length_ns` at the start
/// of every `period_ns`, from `from_ns` on (EMI bursts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct BusBursts {
    /// The first burst's start (ns).
    pub from_ns: u64,
    /// Each burst's length (ns).
    pub length_ns: u64,
    /// From one burst's start to the next (ns), more than `length_ns`.
    pub period_ns: u64,
}

impl BusBursts {
    /// Whether `t_ns` falls inside a burst.
    pub fn contains(&self, t_ns: u64) -> bool {
        t_ns >= self.from_ns
            && (t_ns - self.from_ns)
                .checked_rem(self.period_ns)
                .is_some_and(|phase| phase < self.length_ns)
    }
}

/// SplitMix64's finaliser: a bijection that scatters nearby seeds.
fn mix_seed(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Every injected fault.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Faults {
    /// Per servo, [`biped_firmware::protocol::Joint::ALL`] order.
    pub servos: [ServoFaults; 4],
    /// The IMU.
    pub imu: ImuFaults,
    /// The bus.
    pub bus: Vec<BusFault>,
    /// Periodic bursts of total loss on the bus; they win over [`Faults::bus`].
    pub bus_bursts: Option<BusBursts>,
}

/// The initial posture of [`WorldConfig::default`]: the hip at the firmware's standing
/// height above the feet, the feet 0.2 m apart, the torso upright.
pub const DEFAULT_STANCE: Stance = Stance {
    hip_height: biped_firmware::Config::DEFAULT.controller.hip_height_m,
    half_stance: 0.10,
    alpha: 0.0,
};

/// Everything about the world.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// The plant (its `substep` is overridden by `period / substeps`).
    pub plant: PlantConfig,
    /// The initial posture.
    pub stance: Stance,
    /// Control period (ns).
    pub period_ns: u64,
    /// Integration sub-steps per period.
    pub substeps: u32,
    /// When in a period the controller runs, after the sensors sampled at its start (ns).
    pub controller_phase_ns: u64,
    /// Delay from the controller's tick to its frames entering the bus (ns).
    pub compute_delay_ns: u64,
    /// The servos.
    pub servo: ServoConfig,
    /// The IMU.
    pub imu: ImuConfig,
    /// The bus.
    pub bus: BusConfig,
    /// Fault injection.
    pub faults: Faults,
    /// Pushes.
    pub pushes: Vec<Push>,
    /// Seed of every random source.
    pub seed: u64,
    /// A host tool on the bus sending `MotionCommand`s along this plan, if any.
    pub host: Option<MotionPlan>,
    /// The masses and lengths the in-process firmware's model is built with, where they
    /// differ from the plant's (a model-error run: `--torso-payload-kg`,
    /// `--segment-mass-scale`); `None`: the plant's. Every firmware built from this
    /// configuration (the run's and the stride map's re-runs) takes them.
    pub firmware_params: Option<biped_model::Params>,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            plant: PlantConfig::default(),
            stance: DEFAULT_STANCE,
            period_ns: NS_PER_MS,
            substeps: 4,
            controller_phase_ns: 600 * NS_PER_US,
            compute_delay_ns: 50 * NS_PER_US,
            servo: ServoConfig::default(),
            imu: ImuConfig::default(),
            bus: BusConfig::default(),
            faults: Faults::default(),
            pushes: Vec::new(),
            seed: 1,
            host: None,
            firmware_params: None,
        }
    }
}

/// Counters of the whole world.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct WorldStats {
    /// The bus.
    pub bus: BusStats,
    /// The servos.
    pub servos: [ServoStats; 4],
    /// The IMU.
    pub imu: ImuStats,
    /// The firmware's CAN controller, if attached.
    pub firmware_can: EndpointStats,
    /// Frames refused by the devices, all kinds, summed over devices.
    pub device_rx_errors: RxErrors,
    /// Valid `TorqueCommand` frames seen on the bus.
    pub torque_commands: u64,
    /// Frames on the bus that the protocol refuses, each counted once, by kind.
    pub invalid_frames: RxErrors,
    /// Error frames (destroyed frames) on the bus.
    pub error_frames: u64,
    /// The plant: errors (each held the state), resets, touchdowns of every body point.
    pub plant: PlantStats,
    /// Periods in which the plant refused a step (the state was held in part or all of
    /// the period).
    pub plant_held_periods: u64,
}

/// The state of one period, for the trace.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PeriodRecord {
    /// Start of the period (ns).
    pub time_ns: u64,
    /// True state at the start of the period.
    pub state: State,
    /// Mean applied joint moments over the period (N m).
    pub applied: JointTorques,
    /// Foot forces at the start of the period (N).
    pub foot_forces: FootForces,
    /// What an ideal IMU would read at the start of the period.
    pub imu: ImuTruth,
    /// The latest valid `TorqueCommand` on the bus.
    pub command: Option<TorqueCommand>,
}

impl PeriodRecord {
    /// Start of the period (s), for output.
    pub fn time(&self) -> f64 {
        secs_from_ns(self.time_ns)
    }
}

/// The world.
pub struct World {
    cfg: WorldConfig,
    plant: Plant,
    servos: Vec<MockServo>,
    imu: MockImu,
    bus: Bus,
    firmware: Option<SimCan>,
    tick: u64,
    frames: Vec<CanFrame>,
    deliveries: Vec<Delivery>,
    outbox: Vec<Delivery>,
    pushes_done: usize,
    last_command: Option<TorqueCommand>,
    torque_commands: u64,
    invalid_frames: RxErrors,
    error_frames: u64,
    record: PeriodRecord,
    /// A plant error happened in the period being run.
    period_held: bool,
    plant_held_periods: u64,
    host: Option<HostNode>,
}

impl World {
    /// A world at rest in its stance at time 0.
    pub fn new(cfg: WorldConfig) -> Result<Self, ModelError> {
        let mut plant_cfg = cfg.plant;
        plant_cfg.substep = secs_from_ns(cfg.period_ns) / f64::from(cfg.substeps.max(1));
        let state = Model::<Minimax>::with_trig(plant_cfg.params)?
            .standing_state(&cfg.stance, &plant_cfg.ground)?;
        let plant = Plant::new(plant_cfg, state)?;
        let servos = biped_firmware::protocol::Joint::ALL
            .iter()
            .zip(cfg.faults.servos.iter())
            .map(|(&j, f)| {
                let servo = ServoConfig {
                    period_ns: cfg.period_ns,
                    ..cfg.servo
                };
                MockServo::new(j, servo, f.clone())
            })
            .collect();
        let imu = MockImu::new(cfg.imu, cfg.faults.imu.clone(), cfg.seed ^ 0x1A0);
        let mut bus_cfg = cfg.bus;
        // Mixed, not XORed: `biped-sim run` and `sweep` set both seeds to `--seed`, and
        // `s ^ s = 0` gave every seed the same loss pattern.
        bus_cfg.seed = mix_seed(bus_cfg.seed) ^ cfg.seed;
        let mut pushes = cfg.pushes.clone();
        pushes.sort_by_key(|p| p.time_ns);
        let cfg = WorldConfig { pushes, ..cfg };
        Ok(World {
            host: cfg.host.clone().map(HostNode::new),
            bus: Bus::new(bus_cfg),
            cfg,
            plant,
            servos,
            imu,
            firmware: None,
            tick: 0,
            frames: Vec::new(),
            deliveries: Vec::new(),
            outbox: Vec::new(),
            pushes_done: 0,
            last_command: None,
            torque_commands: 0,
            invalid_frames: RxErrors::default(),
            error_frames: 0,
            record: PeriodRecord::default(),
            period_held: false,
            plant_held_periods: 0,
        })
    }

    /// Puts the robot back in its initial stance at rest, as at time 0; time, the bus,
    /// the devices' configuration and every counter go on. The servos forget their
    /// encoder history (the jump is not a joint velocity) and the IMU its plant fault.
    pub fn reset(&mut self) -> Result<(), ModelError> {
        for s in &mut self.servos {
            s.reset_measurement();
        }
        self.imu.set_plant_held(false);
        self.period_held = false;
        self.plant.reset()
    }

    /// Connects the firmware's CAN controller to the bus.
    pub fn attach_firmware(&mut self, can: SimCan) {
        self.firmware = Some(can);
    }

    /// The configuration.
    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The host tool, if there is one.
    pub fn host(&self) -> Option<&HostNode> {
        self.host.as_ref()
    }

    /// Replaces the plant's state now (between periods), e.g. to perturb it for a
    /// finite-difference stride map; the devices measure the new state from the next
    /// period.
    pub fn set_plant_state(&mut self, state: State) -> Result<(), ModelError> {
        self.plant.set_state(state)
    }

    /// The bus.
    pub fn bus(&self) -> &Bus {
        &self.bus
    }

    /// Periods completed.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Start of the current period (ns).
    pub fn time_ns(&self) -> u64 {
        self.tick.saturating_mul(self.cfg.period_ns)
    }

    /// Start of the current period (s), for output.
    pub fn time(&self) -> f64 {
        secs_from_ns(self.time_ns())
    }

    /// When the controller runs in the current period (ns).
    pub fn controller_time_ns(&self) -> u64 {
        self.time_ns().saturating_add(self.cfg.controller_phase_ns)
    }

    /// When the controller runs in the current period (s), for output.
    pub fn controller_time(&self) -> f64 {
        secs_from_ns(self.controller_time_ns())
    }

    /// The controller's clock for the current period (µs, as the firmware counts).
    pub fn controller_time_us(&self) -> u64 {
        self.controller_time_ns() / NS_PER_US
    }

    /// The latest valid `TorqueCommand` seen on the bus.
    pub fn last_command(&self) -> Option<TorqueCommand> {
        self.last_command
    }

    /// The record of the period last begun (filled in by [`end_period`](Self::end_period)).
    pub fn record(&self) -> &PeriodRecord {
        &self.record
    }

    /// Counters.
    pub fn stats(&self) -> WorldStats {
        let mut servos = [ServoStats::default(); 4];
        let mut errors = RxErrors::default();
        for (s, out) in self.servos.iter().zip(servos.iter_mut()) {
            *out = *s.stats();
            errors.add(&s.stats().rx_errors);
        }
        errors.add(&self.imu.stats().rx_errors);
        WorldStats {
            bus: *self.bus.stats(),
            servos,
            imu: *self.imu.stats(),
            firmware_can: self
                .firmware
                .as_ref()
                .map(|f| f.stats())
                .unwrap_or_default(),
            device_rx_errors: errors,
            torque_commands: self.torque_commands,
            invalid_frames: self.invalid_frames,
            error_frames: self.error_frames,
            plant: *self.plant.stats(),
            plant_held_periods: self.plant_held_periods,
        }
    }

    /// Frames delivered to external ports (socketcand clients, a bridge) since the last
    /// call: every frame on the bus, with its origin, so a hub can skip the sender.
    pub fn drain_outbox(&mut self) -> std::vec::Drain<'_, Delivery> {
        self.outbox.drain(..)
    }

    /// Step 1 and 2: events, sensor sampling, bus up to the controller's phase.
    ///
    /// The period is always completed: an `Err` says that the plant refused a push or
    /// could not evaluate its accelerations (the state was held; counted in
    /// [`WorldStats::plant`]), and the world can go on.
    pub fn begin_period(&mut self) -> Result<(), ModelError> {
        let t = self.time_ns();
        let mut error = None;
        while let Some(p) = self.cfg.pushes.get(self.pushes_done) {
            if p.time_ns > t {
                break;
            }
            if let Err(e) = self.plant.push(Vec2::new(p.impulse[0], p.impulse[1])) {
                error.get_or_insert(e);
            }
            self.pushes_done += 1;
        }
        let in_burst = self.cfg.faults.bus_bursts.is_some_and(|b| b.contains(t));
        let (loss, corruption) = if in_burst {
            (1.0, 0.0)
        } else {
            self.cfg
                .faults
                .bus
                .iter()
                .find(|b| b.window.contains(t))
                .map(|b| (b.loss, b.corruption))
                .unwrap_or((self.cfg.bus.loss, self.cfg.bus.corruption))
        };
        self.bus.set_injection(loss, corruption);

        if let Err(e) = self.plant.refresh() {
            error.get_or_insert(e);
        }
        let state = *self.plant.state();
        self.record = PeriodRecord {
            time_ns: t,
            state,
            applied: JointTorques::ZERO,
            foot_forces: self.plant.foot_forces(),
            imu: imu_truth(
                &state,
                self.plant.torso_acceleration(),
                self.cfg.imu.gravity,
            ),
            command: None,
        };
        let mut frames = std::mem::take(&mut self.frames);
        for (i, servo) in self.servos.iter_mut().enumerate() {
            frames.clear();
            servo.sample(&state, t, self.tick, &mut frames);
            for f in &frames {
                self.bus.submit(*f, Port::Device(i), t);
            }
        }
        frames.clear();
        self.imu.sample(
            &state,
            self.plant.torso_acceleration(),
            t,
            self.tick,
            &mut frames,
        );
        for f in &frames {
            self.bus.submit(*f, Port::Device(IMU_DEVICE), t);
        }
        frames.clear();
        self.frames = frames;
        if let Some(h) = self.host.as_mut() {
            if let Some(f) = h.poll(t, self.cfg.period_ns) {
                self.bus.submit(f, Port::Host, t);
            }
        }
        self.run_bus(self.controller_time_ns());
        match error {
            Some(e) => {
                self.period_held = true;
                Err(e)
            }
            None => Ok(()),
        }
    }

    /// Step 3, for an external controller: a frame from `port` enters the bus now (at
    /// the controller's phase plus the compute delay).
    pub fn submit(&mut self, frame: CanFrame, port: Port) {
        let t = self.controller_time_ns() + self.cfg.compute_delay_ns;
        self.bus.submit(frame, port, t);
    }

    /// Steps 4 and 5: the firmware's frames go on the bus, the bus runs to the end of the
    /// period, the plant integrates under the servos' moments.
    ///
    /// The period is always completed: an `Err` says that the plant refused a sub-step
    /// (the state was held; counted in [`WorldStats::plant`]), and the world can go on.
    pub fn end_period(&mut self) -> Result<(), ModelError> {
        self.finish_period(None)
    }

    /// [`end_period`](Self::end_period) with `torques` applied at the joints directly
    /// instead of the servos' moments (which still run, unused): actuators outside the
    /// servo model, or inputs no `TorqueCommand` can carry (NaN, huge values) for tests
    /// of the plant's robustness.
    pub fn end_period_with_torques(&mut self, torques: &JointTorques) -> Result<(), ModelError> {
        self.finish_period(Some(torques))
    }

    fn finish_period(&mut self, direct: Option<&JointTorques>) -> Result<(), ModelError> {
        if let Some(fw) = &self.firmware {
            let mut tx = std::mem::take(&mut self.frames);
            tx.clear();
            fw.take_transmitted(&mut tx);
            let t = self.controller_time_ns() + self.cfg.compute_delay_ns;
            for f in &tx {
                self.bus.submit(*f, Port::Firmware, t);
            }
            tx.clear();
            self.frames = tx;
        }
        let t0 = self.time_ns();
        // Frames whose transmission ends by the end of the period, inclusive.
        self.run_bus(t0 + self.cfg.period_ns);
        let n = self.cfg.substeps.max(1);
        let h = secs_from_ns(self.cfg.period_ns) / f64::from(n);
        let mut sum = [0.0f32; 4];
        let mut error = None;
        for k in 0..n {
            let ts = t0 + u64::from(k) * self.cfg.period_ns / u64::from(n);
            let mut m = [0.0f32; 4];
            for (mi, s) in m.iter_mut().zip(self.servos.iter_mut()) {
                *mi = s.advance(ts, h);
            }
            if let Some(d) = direct {
                m = d.to_array();
            }
            for (a, b) in sum.iter_mut().zip(m) {
                *a += b;
            }
            if let Err(e) = self.plant.substep(&JointTorques::from_array(m)) {
                error.get_or_insert(e);
            }
        }
        self.record.applied = JointTorques::from_array(sum.map(|x| x / n as f32));
        self.record.command = self.last_command;
        self.tick += 1;
        let held = self.period_held || error.is_some();
        self.period_held = false;
        self.plant_held_periods += u64::from(held);
        // The IMU measures a held plant as a fault, from the next period's sample.
        self.imu.set_plant_held(held);
        match error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn run_bus(&mut self, until_ns: u64) {
        let mut out = std::mem::take(&mut self.deliveries);
        out.clear();
        self.bus.run_until(until_ns, &mut out);
        for d in &out {
            self.route(d);
        }
        // The firmware's share in one go (one lock of its controller, not one a frame): it
        // reads its FIFO only in its tick, after this.
        if let Some(fw) = &self.firmware {
            fw.deliver_all(
                out.iter()
                    .filter(|d| !d.lost && d.origin != Port::Firmware)
                    .map(|d| d.frame),
            );
        }
        self.outbox.extend(out.iter().copied());
        out.clear();
        self.deliveries = out;
    }

    fn route(&mut self, d: &Delivery) {
        if d.lost {
            self.error_frames += 1;
            return;
        }
        let parsed = Message::parse(&d.frame);
        match &parsed {
            Ok(Message::TorqueCommand(c)) => {
                self.last_command = Some(*c);
                self.torque_commands += 1;
            }
            Ok(_) => {}
            Err(e) => self.invalid_frames.count(*e),
        }
        for (i, s) in self.servos.iter_mut().enumerate() {
            if d.origin != Port::Device(i) {
                s.receive_parsed(&d.frame, &parsed, d.time_ns);
            }
        }
        if d.origin != Port::Device(IMU_DEVICE) {
            self.imu.receive_parsed(&d.frame, &parsed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use biped_model::idx;

    #[test]
    fn sensors_reach_the_firmware_port_before_its_phase() {
        let mut w = World::new(WorldConfig::default()).unwrap();
        let can = SimCan::firmware();
        w.attach_firmware(can.clone());
        w.begin_period().unwrap();
        // 4 feedback + 1 IMU (+ housekeeping in the first period, on a state change).
        assert!(can.rx_len() >= 5, "{}", can.rx_len());
        w.end_period().unwrap();
        assert_eq!(w.tick(), 1);
        assert!(w.bus().stats().frames >= 5);
    }

    #[test]
    fn without_commands_the_robot_collapses() {
        let mut w = World::new(WorldConfig::default()).unwrap();
        let y0 = w.plant().state().q[idx::Y0];
        for _ in 0..500 {
            w.begin_period().unwrap();
            w.end_period().unwrap();
        }
        assert!(w.plant().state().q[idx::Y0] < y0 - 0.1);
        let s = w.stats();
        assert_eq!(s.servos[0].feedback_sent, 500);
        assert_eq!(s.imu.samples_sent, 500);
    }
}
