//! The firmware's top level: one [`Robot`] owns the model, scheduler, estimator, mode
//! machine, counters and telemetry, and [`Robot::tick`] runs one period:
//! sensors -> estimator -> controller -> actuators.

use biped_model::trig::Minimax;
use biped_model::{idx, Model, ModelError, Params, TrigTerms, Vec2};

use crate::config::{Config, ConfigError, ControllerConfig};
use crate::controller;
use crate::estimator::{Estimate, Estimator};
use crate::fault::{Fault, FaultReason, HealthReport, Mode, SafeAction};
use crate::hal::{Hal, JointCommand};
use crate::math::clamp_abs;
use crate::protocol::{MotionMode, WalkRefusal};
use crate::scheduler::{ClockEvent, Scheduler, SchedulerStats, TickStart};
use crate::sensors::{self, ErrorCounters, Expect};
use crate::telemetry::{Telemetry, TickRecord};
use crate::walk::{self, WalkConfig, Walker};

/// The model as the firmware uses it: f32 minimax trigonometry.
pub type FirmwareModel = Model<Minimax>;

/// Why [`Robot::new`] refused to build a robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RobotError {
    /// The model parameters are invalid.
    Model(ModelError),
    /// The configuration is invalid ([`Config::validate`]).
    Config(ConfigError),
}

impl From<ModelError> for RobotError {
    fn from(e: ModelError) -> Self {
        RobotError::Model(e)
    }
}

impl From<ConfigError> for RobotError {
    fn from(e: ConfigError) -> Self {
        RobotError::Config(e)
    }
}

impl core::fmt::Display for RobotError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RobotError::Model(e) => write!(f, "invalid model parameters: {e:?}"),
            RobotError::Config(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for RobotError {}

/// A walking speed within this of the command range (m/s, 0.3 to 1.2) is taken as the range's
/// end: half of [`MotionCommand`](crate::protocol::MotionCommand)'s 0.01 m/s step, so that
/// 0.30 m/s on the wire (0.29999998 decoded) is the slowest gait, not a refusal.
pub const WALK_SPEED_TOLERANCE_MPS: f32 =
    0.5 * crate::protocol::motion_command::field::SPEED.factor;

/// After a walk the stand's targets move from where the walk left them to the configured
/// ones over this time (s).
const RISE_S: f32 = 1.5;

/// The stand's hip and knee damping at the start of the rise after a walk, as multiples
/// of the configured ones (blended to them over [`RISE_S`]).
const RISE_DAMPING_SCALE: (f32, f32) = (1.5, 2.0);

/// The launch trim's integral rates (1/s): each trim moves by this times its error a
/// second, a time constant of 0.5 s, slower than the stand's own response (about 0.1 s)
/// so that the two do not fight.
const TRIM_RATE_PER_S: f32 = 2.0;

/// The launch trim's bounds: torso pitch (rad), hip target forward (m) and up (m). A
/// load beyond what these take out is not walked with (after [`LAUNCH_TIMEOUT_S`] the
/// walk is refused).
const TRIM_MAX: (f32, f32, f32) = (0.3, 0.1, 0.05);

/// The walk launches once the trimmed stand is this close (low-passed): torso pitch
/// within this of its target (rad) ...
const TRIM_PITCH_TOLERANCE_RAD: f32 = 0.02;

/// ... and the model's centre of mass within this of the feet midpoint (m).
const TRIM_COM_TOLERANCE_M: f32 = 0.01;

/// The low-pass on the trim's errors for the launch's check (s).
const TRIM_FILTER_S: f32 = 0.1;

/// A stand trimmed this long (s) after a walk request without settling refuses the walk
/// ([`WalkRefusal::LaunchUnsettled`]): a load beyond what the trim's bounds take out
/// would otherwise keep it waiting for ever. (A +10 kg torso payload settles before the
/// stand's own settle time, 2 s.)
const LAUNCH_TIMEOUT_S: f32 = 5.0;

/// A launch trim given up (a walk refused, [`WalkRefusal::LaunchUnsettled`], or a walk
/// request withdrawn before the launch) is ramped out of the stand's targets over this
/// (s), not dropped in one tick: its offsets reach 0.3 rad of torso pitch, 0.1 m of hip
/// shift and 0.05 m of hip height, and a step of those in the targets is a torque step
/// of the joint PD's gains times them, a jolt on real hardware (see [`TrimFade`]).
const TRIM_FADE_S: f32 = 0.5;

/// The load estimate's low-pass on the unmodelled load (s): longer than the stand's own
/// response (about 0.1 s), so that a push's transient stays well below [`LOAD_ON_KG`]
/// (biped-sim, 5 N s: -1.8..+1.0 kg; 7 N s: -3.4..+1.6 kg; 0.05 s gave -8.4..+6.0 kg).
const LOAD_FILTER_S: f32 = 0.2;

/// The load estimate acts once the low-passed unmodelled load exceeds this (kg): a
/// payload on the torso. Below it the model keeps its masses exactly, so the stand and
/// walk of a robot within it are the ones without the estimate, bit for bit (the nominal
/// stand reads within +-0.5 kg at rest; +20 % segment masses read 4.7 kg, -20 % -4.8 kg,
/// +10 kg on the torso 9.9 kg). biped-sim's stand without the estimate stands with 5 kg
/// and falls with 6 kg.
const LOAD_ON_KG: f32 = 5.5;

/// How long (s) the low-passed load must stay over [`LOAD_ON_KG`] before the estimate
/// acts: longer than a push's transient while standing.
const LOAD_HOLD_S: f32 = 0.15;

/// The time constant (s) with which the model's torso mass follows the estimate (+10 kg
/// in biped-sim: over the threshold 0.2 s into the stand, 10.0 kg after 10 s).
const LOAD_TIME_S: f32 = 0.2;

/// The most the estimate adds to the model's torso mass (kg): beyond the robot's own
/// 32 kg nothing stands.
const LOAD_MAX_KG: f32 = 32.0;

/// The walk's torso leaned forward by this per kg of the estimated payload (rad/kg), up
/// to [`LOAD_LEAN_MAX_RAD`]: see [`WalkConfig::load_torso_lean_rad`].
const LOAD_LEAN_RAD_PER_KG: f32 = 0.0075;

/// The most the torso is leaned forward for a payload (rad).
const LOAD_LEAN_MAX_RAD: f32 = 0.2;

/// The walking configuration for a payload of `payload_kg` (kg) estimated by the stand:
/// the default one without. With a payload, no speed feed-forward
/// ([`WalkConfig::speed_feed_forward`]): its offsets are the nominal plant's, and with
/// them SimHal's +12 kg torso fell on seeds 1-5 after 57-156 steps (FallHipLow), where
/// the integral alone walks 200 (`walk_closed_loop -- --ignored payload_report_seeds`).
/// The feed-forward is off only while the estimate is at or above [`LOAD_ON_KG`] (where
/// an estimate starts): once a payload is taken off, the estimate settles toward the
/// plant's small unmodelled residual, not exactly 0, and the nominal plant's offsets
/// apply again below the threshold.
fn walk_config(payload_kg: f32) -> WalkConfig {
    let mut cfg = WalkConfig::DEFAULT;
    if payload_kg > 0.0 {
        cfg.load_torso_lean_rad = (LOAD_LEAN_RAD_PER_KG * payload_kg).min(LOAD_LEAN_MAX_RAD);
    }
    if payload_kg >= LOAD_ON_KG {
        cfg.speed_feed_forward = [[0.0; 2]; 4];
    }
    cfg
}

/// What the stand learns of a load the model does not know (a payload on the torso):
/// the vertical force its feedback adds to the feet ([`controller::unmodelled_weight_n`])
/// is low-passed and, above [`LOAD_ON_KG`], integrated into the model's torso mass, so the
/// stand's (and then the walk's) feed-forward and centre of mass carry it.
#[derive(Debug, Clone, Copy, Default)]
struct LoadEstimate {
    /// The low-passed unmodelled load against the current model (kg).
    residual_kg: f32,
    /// Added to the model's torso mass (kg), 0 ..= [`LOAD_MAX_KG`].
    payload_kg: f32,
    /// Consecutive stand ticks with `residual_kg` over [`LOAD_ON_KG`].
    above_ticks: u32,
}

/// The stand before a walk (Stand with a walk asked for) trims out what the model does not
/// know (what the [`LoadEstimate`] leaves): without it the stand holds its targets only
/// through the joint PD's errors (+10 kg on the torso before the load estimate: leaning
/// back 0.16 rad, the hip behind both feet, the centre of mass over the rear foot, from
/// where the launch tipped backward).
/// Integrals on the torso pitch, on the model centre of mass's offset from the feet
/// midpoint and on the hip height are added to the standing controller's targets. Only
/// after a walk request: the stand on its own stays as it is, but for the
/// [`TRIM_FADE_S`] after a trim is given up, while its offsets ramp out ([`TrimFade`]).
#[derive(Debug, Clone, Copy, Default)]
struct LaunchTrim {
    /// Added to the torso pitch target (rad).
    pitch_rad: f32,
    /// Added to the hip target, forward and up (m).
    hip_x_m: f32,
    hip_y_m: f32,
    /// The torso pitch error (rad) and the centre of mass's (m), low-passed from the
    /// first tick's (so that a walk asked for long after the stand began launches at
    /// once if the stand is where it should be, and waits if it is not).
    pitch_error: f32,
    com_error: f32,
    /// Ticks trimmed, saturating.
    ticks: u32,
}

impl LaunchTrim {
    /// The offsets it adds to the stand's targets: torso pitch (rad), hip forward and up
    /// (m).
    fn offsets(&self) -> (f32, f32, f32) {
        (self.pitch_rad, self.hip_x_m, self.hip_y_m)
    }

    /// Close enough to its targets to launch from (and measured at least once).
    fn settled(&self) -> bool {
        self.ticks > 0
            && self.pitch_error.abs() <= TRIM_PITCH_TOLERANCE_RAD
            && self.com_error.abs() <= TRIM_COM_TOLERANCE_M
    }
}

/// A launch trim's offsets on their way out of the stand's targets after the trim was
/// given up: scaled by `left`, which falls from 1 to 0 over [`TRIM_FADE_S`].
#[derive(Debug, Clone, Copy)]
struct TrimFade {
    /// The trim's offsets when it was given up ([`LaunchTrim::offsets`]).
    given_up: (f32, f32, f32),
    /// The share of them still in the targets, 1 ..= 0.
    left: f32,
}

impl TrimFade {
    /// The offsets (torso pitch (rad), hip forward and up (m)) in the targets now.
    fn offsets(&self) -> (f32, f32, f32) {
        let (pitch, x, y) = self.given_up;
        (self.left * pitch, self.left * x, self.left * y)
    }
}

/// Why [`Robot::request_walk`] refused a speed command.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum WalkCommandError {
    /// NaN, infinite, or outside the command range, 0.3 to 1.2 (m/s, the value given).
    SpeedOutOfRange(f32),
    /// [`Robot::launch_walking`] outside Idle, or with a fault latched.
    NotIdle,
    /// A walk was refused ([`Robot::walk_refused`]) and no stand or idle request has
    /// cleared it since.
    Refused(WalkRefusal),
}

impl core::fmt::Display for WalkCommandError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            WalkCommandError::SpeedOutOfRange(v) => write!(
                f,
                "walking speed {v} m/s outside {}..={} m/s",
                walk::min_speed_mps(),
                walk::max_speed_mps()
            ),
            WalkCommandError::NotIdle => write!(f, "walking can be launched only from Idle"),
            WalkCommandError::Refused(WalkRefusal::LaunchUnsettled) => write!(
                f,
                "walk refused: the stand did not settle within {LAUNCH_TIMEOUT_S} s (a load \
                 beyond the launch trim); ask to stand, then walk again"
            ),
        }
    }
}

impl core::error::Error for WalkCommandError {}

/// The stages of one [`Robot::tick`], in the order they first run, for a [`Probe`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The HAL's poll, the host's motion command, the clock and bus checks.
    Poll,
    /// [`sensors::read_into`]: the IMU and joint samples read and validated.
    Sensors,
    /// [`Estimator::update`].
    Estimator,
    /// The mode machine, the fall checks and the finiteness guards on the torques.
    Modes,
    /// The controller proper: [`Walker::tick`], the standing controller (also in the
    /// descent).
    Controller,
    /// The torque command and the health report handed to the HAL.
    Actuators,
    /// The scheduler's bookkeeping and the telemetry record.
    Telemetry,
}

impl Stage {
    /// Every stage, in [`Stage::index`] order.
    pub const ALL: [Stage; 7] = [
        Stage::Poll,
        Stage::Sensors,
        Stage::Estimator,
        Stage::Modes,
        Stage::Controller,
        Stage::Actuators,
        Stage::Telemetry,
    ];

    /// Position in [`Stage::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// A short name for reports.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Poll => "poll",
            Stage::Sensors => "sensors",
            Stage::Estimator => "estimator",
            Stage::Modes => "modes",
            Stage::Controller => "controller",
            Stage::Actuators => "actuators",
            Stage::Telemetry => "telemetry",
        }
    }
}

/// Told as each stage of a tick begins ([`Robot::tick_probed`]): a profiler's hook that
/// charges the time up to the next call (or the tick's end) to `stage`. A stage may be
/// entered more than once per tick. `()` is the probe that does nothing, which
/// [`Robot::tick`] uses: it compiles away.
pub trait Probe {
    /// `stage` starts now.
    fn enter(&mut self, stage: Stage);
}

impl Probe for () {
    #[inline(always)]
    fn enter(&mut self, _: Stage) {}
}

/// The biped firmware, with a telemetry ring of the last `N` ticks.
pub struct Robot<const N: usize = 64> {
    cfg: Config,
    model: FirmwareModel,
    scheduler: Scheduler,
    estimator: Estimator,
    mode: Mode,
    stand_requested: bool,
    /// The walking speed asked for (m/s), if walking is asked for.
    walk_requested: Option<f32>,
    /// The walking controller while walking.
    walker: Option<Walker>,
    /// After a walk: the stand's hip height (m) and torso pitch (rad) where the walk
    /// left them, ramped to the configured ones over [`RISE_S`]; ticks since.
    rise: Option<(f32, f32, u32)>,
    /// Receive time (µs) of the last host `MotionCommand` acted on.
    motion_seen_us: Option<u64>,
    /// Whether the current walk request came over the bus (and so times out).
    walk_from_bus: bool,
    /// Host `MotionCommand`s refused (speed out of range, or a walk refused), saturating.
    motion_commands_refused: u32,
    /// Why the last walk asked for was refused, until a stand or idle request.
    walk_refused: Option<WalkRefusal>,
    fault: Option<Fault>,
    /// What Safe does; `Limp` outside Safe.
    safe_action: SafeAction,
    /// When the descent started (µs) and the hip's height above the feet then (m).
    descent_start: (u64, f32),
    /// Joints released (zero torque) during the descent, bits `1 << Joint::index()`.
    released: u8,
    /// Ticks since entering Stand, saturating: servos may still report `disabled` for
    /// the first few while the first enabled commands reach them.
    ticks_in_stand: u32,
    /// Ticks since the last health report.
    ticks_since_report: u32,
    counters: ErrorCounters,
    /// This tick's sensor readings: kept here so that `sensors::read_into` fills them
    /// in place (a local is zeroed and copied, some 200 instructions on the M4F).
    reading: sensors::Reading,
    /// The HAL's count of foreign torque commands at the previous tick.
    foreign_commands_seen: u32,
    telemetry: Telemetry<N>,
    /// The stand's trim while a walk is asked for: reset on every mode change; a new walk
    /// request starts it from the offsets of a trim still fading out.
    trim: LaunchTrim,
    /// A trim given up, on its way out of the stand's targets; `None` outside Stand.
    fade: Option<TrimFade>,
    /// The parameters the robot was built with: the model's, less the load estimate.
    params: Params,
    load: LoadEstimate,
}

impl<const N: usize> Robot<N> {
    /// A robot in [`Mode::Idle`]. Errors if the configuration ([`Config::validate`]) or
    /// the parameters are invalid.
    pub fn new(cfg: Config, params: Params) -> Result<Self, RobotError> {
        cfg.validate()?;
        Ok(Robot {
            cfg,
            model: Model::with_trig(params)?,
            scheduler: Scheduler::new(cfg.period_us),
            estimator: Estimator::new(cfg.estimator),
            mode: Mode::Idle,
            stand_requested: false,
            walk_requested: None,
            walker: None,
            rise: None,
            trim: LaunchTrim::default(),
            fade: None,
            motion_seen_us: None,
            walk_from_bus: false,
            motion_commands_refused: 0,
            walk_refused: None,
            fault: None,
            safe_action: SafeAction::Limp,
            descent_start: (0, 0.0),
            released: 0,
            ticks_in_stand: 0,
            ticks_since_report: 0,
            counters: ErrorCounters::default(),
            reading: sensors::Reading::default(),
            foreign_commands_seen: 0,
            telemetry: Telemetry::new(),
            params,
            load: LoadEstimate::default(),
        })
    }

    /// Asks to stand: Idle goes to Stand on the first tick with healthy sensors.
    pub fn request_stand(&mut self) {
        self.stand_requested = true;
        self.walk_refused = None;
    }

    /// Asks to go limp: Stand (or Walk) goes to Idle on the next tick.
    pub fn request_idle(&mut self) {
        self.stand_requested = false;
        self.walk_requested = None;
        self.walk_refused = None;
    }

    /// Asks to walk at `speed_mps` (m/s, within the command range, 0.3 to 1.2): Stand goes to
    /// Walk once standing has settled; while walking, the new speed applies from the
    /// next step. Implies a stand request. A NaN, infinite or out-of-range speed is
    /// refused and changes nothing; within [`WALK_SPEED_TOLERANCE_MPS`] of the range's ends it
    /// is taken as that end (0.3 m/s sent as the bus's fixed point decodes to 0.29999998).
    pub fn request_walk(&mut self, speed_mps: f32) -> Result<(), WalkCommandError> {
        let (lo, hi) = (walk::min_speed_mps(), walk::max_speed_mps());
        if !(speed_mps >= lo - WALK_SPEED_TOLERANCE_MPS
            && speed_mps <= hi + WALK_SPEED_TOLERANCE_MPS)
        {
            return Err(WalkCommandError::SpeedOutOfRange(speed_mps));
        }
        if let Some(r) = self.walk_refused {
            return Err(WalkCommandError::Refused(r));
        }
        let speed_mps = crate::math::clamp(speed_mps, lo, hi);
        self.stand_requested = true;
        if self.walk_requested.is_none() {
            // A new request trims the stand afresh, from the offsets of a trim still
            // fading out (the targets move on from where they are).
            let (pitch_rad, hip_x_m, hip_y_m) =
                self.fade.take().map_or((0.0, 0.0, 0.0), |f| f.offsets());
            self.trim = LaunchTrim {
                pitch_rad,
                hip_x_m,
                hip_y_m,
                ..LaunchTrim::default()
            };
        }
        self.walk_requested = Some(speed_mps);
        if let Some(w) = self.walker.as_mut() {
            w.set_command(speed_mps);
        }
        Ok(())
    }

    /// Launches walking mid-stride from Idle, `stance` leg on the ground: for a robot
    /// released on its gait's orbit (a test rig, a gantry; see
    /// [`walk::post_impact_state`]), not the normal start, which is Stand -> Walk by
    /// [`Robot::request_walk`]. The walker takes its first tilt from the line through the
    /// feet, both down just after a touchdown ([`Walker::level_at_start`]). Refused
    /// (changing nothing) outside Idle, with a fault latched, or for a bad speed.
    pub fn launch_walking(
        &mut self,
        speed_mps: f32,
        stance: walk::Leg,
    ) -> Result<(), WalkCommandError> {
        if self.mode != Mode::Idle || self.fault.is_some() {
            return Err(WalkCommandError::NotIdle);
        }
        self.request_walk(speed_mps)?;
        let mut walker = Walker::new(walk_config(self.load.payload_kg), stance, speed_mps);
        walker.level_at_start();
        self.walker = Some(walker);
        self.set_mode(Mode::Walk);
        Ok(())
    }

    /// Asks to stop walking: Walk goes to Stand at the next touchdown (double support).
    pub fn request_stop_walking(&mut self) {
        self.walk_requested = None;
    }

    /// The walking speed asked for (m/s), if walking is asked for.
    pub fn walk_request(&self) -> Option<f32> {
        self.walk_requested
    }

    /// Host `MotionCommand`s refused since boot, for a speed outside the command range or
    /// a walk refused ([`Robot::walk_refused`]) (saturating).
    pub fn motion_commands_refused(&self) -> u32 {
        self.motion_commands_refused
    }

    /// Why the last walk asked for was refused, if it was: held (later walk requests are
    /// refused, the robot stands) until [`Robot::request_stand`], [`Robot::request_idle`]
    /// or [`Robot::reset`]. Reported in `MotionStatus`.
    pub fn walk_refused(&self) -> Option<WalkRefusal> {
        self.walk_refused
    }

    /// Acts on the HAL's latest host command if it is new; stops a bus-requested walk
    /// when commands have stopped for [`Config::motion_command_timeout_ms`].
    fn follow_motion_command<H: Hal>(&mut self, hal: &mut H, now_us: u64) {
        if let Some(m) = hal.motion_command() {
            if self.motion_seen_us != Some(m.timestamp_us) {
                self.motion_seen_us = Some(m.timestamp_us);
                match m.mode {
                    MotionMode::Idle => {
                        self.request_idle();
                        self.walk_from_bus = false;
                    }
                    MotionMode::Stand => {
                        self.request_stand();
                        self.request_stop_walking();
                        self.walk_from_bus = false;
                    }
                    MotionMode::Walk => match self.request_walk(m.speed_mps) {
                        Ok(()) => self.walk_from_bus = true,
                        Err(_) => {
                            self.motion_commands_refused =
                                self.motion_commands_refused.saturating_add(1);
                        }
                    },
                }
            }
        }
        let timeout_us = u64::from(self.cfg.motion_command_timeout_ms) * 1000;
        if let (true, Some(seen)) = (self.walk_from_bus, self.motion_seen_us) {
            if now_us.saturating_sub(seen) > timeout_us && self.walk_requested.is_some() {
                // Commands stopped: keep standing, stop walking at the next touchdown.
                self.request_stop_walking();
                self.walk_from_bus = false;
            }
        }
    }

    /// The walking controller, while walking.
    pub fn walker(&self) -> Option<&Walker> {
        self.walker.as_ref()
    }

    /// Clears a latched fault: Safe goes to Idle (counters are kept). The stand request is
    /// cleared too, so the robot does not stand up again by itself.
    pub fn reset(&mut self) {
        if self.mode == Mode::Safe {
            self.set_mode(Mode::Idle);
        }
        self.fault = None;
        self.safe_action = SafeAction::Limp;
        self.released = 0;
        self.stand_requested = false;
        self.walk_requested = None;
        self.walk_refused = None;
        self.walker = None;
        self.estimator.reset();
        // The load estimate starts again from the model's own masses (a payload taken off
        // while the robot was limp, or an estimate that misled it into a fall). Across
        // Idle and Safe it is kept: the load is the robot's, not the mode's.
        // (The robot's own torso mass was valid when it was built: this cannot fail.)
        if self.model.set_torso_mass(self.params.m0).is_ok() {
            self.load = LoadEstimate::default();
        }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// What [`Mode::Safe`] is doing; `None` in the other modes.
    pub fn safe_action(&self) -> Option<SafeAction> {
        (self.mode == Mode::Safe).then_some(self.safe_action)
    }

    /// Joints released (zero torque) by the descent, bits `1 << Joint::index()`.
    pub fn released_joints(&self) -> u8 {
        self.released
    }

    /// Sensor, actuator and model error counters.
    pub fn counters(&self) -> &ErrorCounters {
        &self.counters
    }

    /// Scheduler counters: ticks, overruns, missed periods, clock faults, durations.
    pub fn scheduler(&self) -> &SchedulerStats {
        self.scheduler.stats()
    }

    /// The latest state estimate.
    pub fn estimate(&self) -> &Estimate {
        self.estimator.estimate()
    }

    /// Recent tick records.
    pub fn telemetry(&self) -> &Telemetry<N> {
        &self.telemetry
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The model.
    pub fn model(&self) -> &FirmwareModel {
        &self.model
    }

    /// Microseconds until the next tick is due at `now_us` (0 if due).
    pub fn wait_us(&self, now_us: u64) -> u64 {
        self.scheduler.wait_us(now_us)
    }

    /// For a main loop: runs a tick if one is due on the HAL's clock, else returns `None`.
    pub fn poll<H: Hal>(&mut self, hal: &mut H) -> Option<TickRecord> {
        let now = hal.now_us();
        let start = self.scheduler.poll(now)?;
        Some(self.run(hal, start, &mut ()))
    }

    /// For a periodic timer interrupt: runs one tick now. The scheduler still measures
    /// it and counts missed periods and clock faults.
    pub fn tick<H: Hal>(&mut self, hal: &mut H) -> TickRecord {
        self.tick_probed(hal, &mut ())
    }

    /// [`Robot::tick`] telling `probe` as each [`Stage`] begins: where a tick's time goes.
    pub fn tick_probed<H: Hal, P: Probe>(&mut self, hal: &mut H, probe: &mut P) -> TickRecord {
        probe.enter(Stage::Poll);
        let now = hal.now_us();
        let start = self.scheduler.start(now);
        self.run(hal, start, probe)
    }

    /// One stand tick of the [`LoadEstimate`] from the standing controller's `feedback`:
    /// not in the rise after a walk (its transient reads as load), and never past a
    /// non-finite estimate. Sets the model's torso mass when the estimate changes.
    fn estimate_load(&mut self, feedback: &[f32; 4]) {
        if self.rise.is_some() {
            return;
        }
        let kg = controller::unmodelled_weight_n(&self.estimator.estimate().kinematics, feedback)
            / self.params.g;
        if !kg.is_finite() {
            return;
        }
        // One tick's reading never moves the filter by more than the whole range.
        let kg = crate::math::clamp(kg, -LOAD_MAX_KG, LOAD_MAX_KG);
        let dt = self.cfg.period_s();
        let l = &mut self.load;
        l.residual_kg += (dt / LOAD_FILTER_S).min(1.0) * (kg - l.residual_kg);
        // A load held, not a push's transient (which can pass the threshold for a few
        // hundredths of a second: 7 N s on +20 % segments).
        l.above_ticks = if l.residual_kg > LOAD_ON_KG {
            l.above_ticks.saturating_add(1)
        } else {
            0
        };
        if l.payload_kg > 0.0 || l.above_ticks as f32 * dt > LOAD_HOLD_S {
            let payload = crate::math::clamp(
                l.payload_kg + dt / LOAD_TIME_S * l.residual_kg,
                0.0,
                LOAD_MAX_KG,
            );
            if payload != l.payload_kg {
                let m0 = self.params.with_mass_error(1.0, payload).m0;
                // Only the torso mass's terms, not a rebuilt model: the estimate moves
                // every tick while it follows a payload, and `Model::with_trig` (validate
                // every parameter, precompute every term, copy the model) made the M4F
                // stand tick with +10 kg 3820 instructions (median; 3660 with this, 3620
                // without a payload: `firmware_stand_payload`). The same bits. Valid for
                // every payload in range: a failure keeps the model as it was.
                if self.model.set_torso_mass(m0).is_ok() {
                    l.payload_kg = payload;
                }
            }
        }
    }

    /// The torso payload the stand has estimated and added to the model (kg; 0 while the
    /// unmodelled load stays below the estimate's threshold).
    pub fn payload_estimate_kg(&self) -> f32 {
        self.load.payload_kg
    }

    /// The stand's low-passed unmodelled load against the current model (kg).
    pub fn unmodelled_load_kg(&self) -> f32 {
        self.load.residual_kg
    }

    fn set_mode(&mut self, mode: Mode) {
        if mode != self.mode {
            #[cfg(feature = "defmt")]
            defmt::info!("mode {} -> {}", self.mode, mode);
            self.mode = mode;
            self.ticks_in_stand = 0;
            self.rise = None;
            self.trim = LaunchTrim::default();
            self.fade = None;
        }
    }

    /// The offsets the stand's targets carried in the last tick: torso pitch (rad), hip
    /// forward and hip up (m). The launch trim's while a walk is asked for in Stand (as
    /// the last tick left them), those of a trim given up while they ramp out
    /// (over 0.5 s), else zero.
    pub fn stand_target_offsets(&self) -> (f32, f32, f32) {
        match (self.walk_requested, self.fade) {
            (Some(_), _) if self.mode == Mode::Stand => self.trim.offsets(),
            (None, Some(f)) => f.offsets(),
            _ => (0.0, 0.0, 0.0),
        }
    }

    /// Latches the first fault and goes to Safe: a descent if the robot was standing and
    /// torque is still safe, else limp. A later torque-unsafe fault ends a descent.
    fn enter_safe(&mut self, reason: FaultReason, time_us: u64) {
        self.enter_safe_with(reason, time_us, false);
    }

    /// [`Self::enter_safe`]; `limp` forces limp whatever `reason` (a torque-unsafe
    /// fault seen on the same tick behind a milder first one).
    fn enter_safe_with(&mut self, reason: FaultReason, time_us: u64, limp: bool) {
        let limp = limp || reason.torque_is_unsafe();
        if self.fault.is_none() {
            #[cfg(feature = "defmt")]
            defmt::warn!("fault {} at {} us", reason, time_us);
            self.fault = Some(Fault { reason, time_us });
        }
        if self.mode == Mode::Safe {
            if limp {
                self.safe_action = SafeAction::Limp;
            }
            return;
        }
        let descend = self.mode == Mode::Stand && !limp;
        self.safe_action = if descend {
            SafeAction::Descend
        } else {
            SafeAction::Limp
        };
        self.descent_start = (time_us, hip_height(self.estimator.estimate()));
        self.set_mode(Mode::Safe);
    }

    fn run<H: Hal, P: Probe>(
        &mut self,
        hal: &mut H,
        start: TickStart,
        probe: &mut P,
    ) -> TickRecord {
        let now = start.start_us;
        let period_us = self.scheduler.period_us();
        hal.poll(now);
        self.follow_motion_command(hal, now);

        // Clock health first: without it staleness means nothing. A clock that stepped
        // back or stopped is latched whatever the mode, so that a reset is needed (and
        // samples stamped before the step then read as from the future, not as fresh).
        let stats = *self.scheduler.stats();
        let clock_fault = match start.event {
            ClockEvent::Backward => Some(FaultReason::ClockBackward),
            _ if stats.consecutive_stalls >= self.cfg.clock_stall_ticks => {
                Some(FaultReason::ClockStalled)
            }
            _ if stats.consecutive_overruns >= self.cfg.max_consecutive_overruns => {
                Some(FaultReason::Overruns)
            }
            _ => None,
        };
        if let Some(r @ (FaultReason::ClockBackward | FaultReason::ClockStalled)) = clock_fault {
            self.enter_safe(r, now);
        }
        // Another sender of torque commands: the servos are not ours alone.
        let foreign = hal.foreign_commands();
        let bus_fault = if foreign != self.foreign_commands_seen {
            self.foreign_commands_seen = foreign;
            self.counters.foreign_commands = self.counters.foreign_commands.saturating_add(1);
            Some(FaultReason::ForeignCommand)
        } else {
            None
        };

        // Sensors.
        let stale_us = period_us.saturating_mul(u64::from(self.cfg.sensors.stale_periods));
        // Servos are expected enabled once Stand has had time to reach them.
        let grace = self.cfg.sensors.stale_periods.saturating_add(2);
        let driving = matches!(self.mode, Mode::Stand | Mode::Walk);
        let expect = if driving && self.ticks_in_stand > grace {
            Expect::Enabled
        } else {
            Expect::Either
        };
        probe.enter(Stage::Sensors);
        sensors::read_into(
            hal,
            now,
            stale_us,
            &self.cfg.sensors,
            expect,
            &mut self.counters,
            &mut self.reading,
        );
        let reading = &self.reading;
        let (release, reading_fault, from_future) =
            (reading.release, reading.fault, reading.from_future);

        // Estimator: always, on the readings it can use and predictions for the rest.
        let period_s = self.cfg.period_s();
        let dt = start.dt_us as f32 * 1e-6;
        probe.enter(Stage::Estimator);
        self.estimator.update(
            &self.model,
            &reading.measurements,
            reading.predict,
            dt,
            2.0 * period_s,
        );
        probe.enter(Stage::Modes);
        let sensor_fault = clock_fault.or(bus_fault).or(reading_fault);
        // Any of these anywhere in the tick makes torque unsafe, whichever fault is named.
        let limp =
            from_future || bus_fault.is_some() || clock_fault.is_some_and(|r| r.torque_is_unsafe());

        // Mode machine and controller.
        let mut cmd = JointCommand::DISABLED;
        let mut saturated = 0;
        match self.mode {
            Mode::Idle => {
                if self.stand_requested && sensor_fault.is_none() && self.estimator.is_initialised()
                {
                    self.set_mode(Mode::Stand);
                }
            }
            Mode::Stand => {
                if !self.stand_requested {
                    self.set_mode(Mode::Idle);
                } else if let Some(r) = sensor_fault {
                    self.released = release;
                    self.enter_safe_with(r, now, limp);
                } else if let Some(v) = self.walk_requested {
                    // Walk starts from a settled stand, trimmed (see `LaunchTrim`): the
                    // rear foot stays, the front leg takes the first step (see
                    // `Walker::from_stand`).
                    if self.ticks_in_stand > self.cfg.walk_settle_ticks && self.trim.settled() {
                        self.walker = Some(Walker::from_stand(
                            walk_config(self.load.payload_kg),
                            self.estimator.estimate(),
                            v,
                        ));
                        self.set_mode(Mode::Walk);
                    } else if self.ticks_in_stand > self.cfg.walk_settle_ticks
                        && self.trim.ticks as f32 * period_s > LAUNCH_TIMEOUT_S
                    {
                        // The trim has not settled in time (counted once the stand's own
                        // settle time is over: a long one must not refuse every walk):
                        // stand on, untrimmed, and say why (MotionStatus) instead of
                        // waiting for ever.
                        self.walk_requested = None;
                        self.walk_from_bus = false;
                        self.walk_refused = Some(WalkRefusal::LaunchUnsettled);
                    }
                }
            }
            Mode::Walk => {
                if !self.stand_requested {
                    self.set_mode(Mode::Idle);
                } else if let Some(r) = sensor_fault {
                    self.released = release;
                    self.enter_safe_with(r, now, limp);
                } else if self.walk_requested.is_none() {
                    if let Some(w) = self.walker.as_mut() {
                        w.request_stop();
                    }
                }
            }
            Mode::Safe => {
                if let Some(r) = sensor_fault {
                    self.enter_safe_with(r, now, limp);
                }
                self.released |= release;
            }
        }
        if self.mode == Mode::Walk {
            let mut parts = Parts {
                cfg: &self.cfg,
                model: &self.model,
                counters: &mut self.counters,
            };
            let (est, trig) = self.estimator.estimate_with_trig(&self.model);
            match parts.walk_torques(&mut self.walker, est, trig, probe) {
                Ok((c, sat, stopped)) => {
                    cmd = c;
                    saturated = sat;
                    if stopped {
                        // Double support at rest: the stand takes over, on the Walker's
                        // tilt (the estimator's is off by several hundredths after a walk).
                        if let Some(w) = self.walker.as_ref() {
                            self.estimator.set_tilt(w.tilt(), w.gyro_bias());
                        }
                        self.set_mode(Mode::Stand);
                        // The walk ends crouched (hip ~0.63 m) and leaning: the stand's
                        // targets rise from there (a jump to 0.74 m throws the body
                        // forward at 0.8 m/s).
                        let tilt = self.walker.as_ref().map_or(0.0, Walker::tilt);
                        self.rise = Some((hip_height(self.estimator.estimate()), tilt, 0));
                    }
                }
                Err(r) => self.enter_safe(r, now),
            }
            self.ticks_in_stand = self.ticks_in_stand.saturating_add(1);
        }
        if self.mode != Mode::Walk {
            self.walker = None;
        }
        if self.mode == Mode::Stand && !cmd.enable {
            let mut parts = Parts {
                cfg: &self.cfg,
                model: &self.model,
                counters: &mut self.counters,
            };
            // The trim is only for a stand with a walk asked for; without one the stand
            // takes the path it always took, with a given-up trim's offsets ramping out.
            let (est, trig) = self.estimator.estimate_with_trig(&self.model);
            let out = if self.walk_requested.is_some() {
                parts.trimmed_stand_torques(&mut self.rise, &mut self.trim, est, trig, probe)
            } else {
                // A trim given up (the walk refused or its request withdrawn) ramps out.
                // Tested on its offsets, not on its ticks: a request withdrawn before its
                // first trimmed tick still carries the offsets of the fade it took over.
                if self.trim.offsets() != (0.0, 0.0, 0.0) {
                    self.fade = Some(TrimFade {
                        given_up: self.trim.offsets(),
                        left: 1.0,
                    });
                    self.trim = LaunchTrim::default();
                }
                // One call of the stand for both (a second one inlined cost 1.5 KB of
                // flash); adding zero offsets leaves the stand's bits as they were. The
                // share is lowered first, so that the fade holds the offsets this tick
                // applied (`stand_target_offsets`, and where a new request resumes).
                let offsets = match self.fade.as_mut() {
                    Some(f) => {
                        f.left = (f.left - period_s / TRIM_FADE_S).max(0.0);
                        f.offsets()
                    }
                    None => (0.0, 0.0, 0.0),
                };
                parts.stand_torques(&mut self.rise, offsets, est, trig, probe)
            };
            if self.fade.is_some_and(|f| f.left <= 0.0) {
                self.fade = None;
            }
            match out {
                Ok((c, sat, feedback)) => {
                    cmd = c;
                    saturated = sat;
                    self.estimate_load(&feedback);
                }
                Err(r) => {
                    self.enter_safe(r, now);
                }
            }
            self.ticks_in_stand = self.ticks_in_stand.saturating_add(1);
        }
        if self.mode == Mode::Safe && self.safe_action == SafeAction::Descend {
            let mut parts = Parts {
                cfg: &self.cfg,
                model: &self.model,
                counters: &mut self.counters,
            };
            let est = self.estimator.estimate();
            match parts.descent_torques(self.descent_start, self.released, est, now, probe) {
                Some((c, sat)) => {
                    cmd = c;
                    saturated = sat;
                }
                None => self.safe_action = SafeAction::Limp,
            }
        }

        probe.enter(Stage::Actuators);
        // Actuators: always send, so that the servos' command timeouts stay fed.
        if hal.command(&cmd).is_err() {
            self.counters.command_errors = self.counters.command_errors.saturating_add(1);
        }
        // Housekeeping: the first tick and then every `health_period_ticks`.
        if self.ticks_since_report == 0 {
            let health = HealthReport {
                mode: self.mode,
                fault: self.fault.map(|f| f.reason),
                safe_action: self.safe_action(),
                predicted: self.counters.predicted(),
                error_count: self.counters.total(),
                overruns: self.scheduler.stats().overruns,
                steps: self.walker.as_ref().map_or(0, Walker::steps),
                walk_command_mps: self.walker.as_ref().and(self.walk_requested),
                step_speed_mps: self
                    .walker
                    .as_ref()
                    .and_then(Walker::last_step)
                    .map(|s| s.speed_mps),
                walk_refused: self.walk_refused,
            };
            if hal.report(&health).is_err() {
                self.counters.command_errors = self.counters.command_errors.saturating_add(1);
            }
        }
        self.ticks_since_report = self.ticks_since_report.saturating_add(1);
        if self.ticks_since_report >= self.cfg.health_period_ticks {
            self.ticks_since_report = 0;
        }

        probe.enter(Stage::Telemetry);
        let end = hal.now_us();
        let duration_us = self.scheduler.finish(now, end);
        let est = self.estimator.estimate();
        let record = TickRecord {
            time_us: now,
            mode: self.mode,
            fault: self.fault.map(|f| f.reason),
            safe_action: self.safe_action(),
            torso_angle: est.state.q[idx::ALPHA],
            torso_rate: est.state.qd[idx::ALPHA],
            base_position: Vec2::new(est.state.q[idx::X0], est.state.q[idx::Y0]),
            base_velocity: Vec2::new(est.state.qd[idx::X0], est.state.qd[idx::Y0]),
            contact: est.contact,
            torques: cmd.torques,
            enable: cmd.enable,
            saturated,
            duration_us,
        };
        self.telemetry.push(record);
        record
    }
}

/// What the controllers need of a [`Robot`] besides the estimate, borrowed apart from its
/// estimator: the estimate is then used where it lies instead of copied (about 250
/// bytes, some 350 instructions of `memcpy` on the M4F every tick).
struct Parts<'a> {
    cfg: &'a Config,
    model: &'a FirmwareModel,
    counters: &'a mut ErrorCounters,
}

/// The stand's settings, the hip height and torso pitch targets moved along the rise
/// after a walk (see [`RISE_S`]) and its damping raised at first; the rise ends when the
/// targets reach the configured ones.
fn rise_targets(config: &Config, rise: &mut Option<(f32, f32, u32)>) -> ControllerConfig {
    let mut cfg = config.controller;
    if let Some((h0, p0, ticks)) = rise.as_mut() {
        *ticks = ticks.saturating_add(1);
        let f = (*ticks as f32 * config.period_s() / RISE_S).min(1.0);
        cfg.hip_height_m = *h0 + (cfg.hip_height_m - *h0) * f;
        cfg.torso_pitch_rad = *p0 + (cfg.torso_pitch_rad - *p0) * f;
        // The crouch a walk ends in (knees 1.3-1.45 rad, the feet 0.2 m apart)
        // oscillates at about 25 Hz with the upright stand's damping, and on some
        // stops the oscillation grows into a fall (3 of 15 from 0.3-0.5 m/s, within
        // 0.5 s of the handover): more damping there, blended out with the rise (also
        // in the trimmed stand of a walk asked for again during the rise).
        let (hip_kd, knee_kd) = RISE_DAMPING_SCALE;
        cfg.hip_kd_nm_s_rad *= 1.0 + (hip_kd - 1.0) * (1.0 - f);
        cfg.knee_kd_nm_s_rad *= 1.0 + (knee_kd - 1.0) * (1.0 - f);
        if f >= 1.0 {
            *rise = None;
        }
    }
    cfg
}

/// The hip's height above the feet's mean height (m).
fn hip_height(est: &Estimate) -> f32 {
    let k = &est.kinematics;
    k.hip.pos.y - 0.5 * (k.left.foot.pos.y + k.right.foot.pos.y)
}

impl Parts<'_> {
    /// Fall checks, the walking controller, and the finiteness guard on the torques.
    /// Returns the command, the saturated joints, and whether a requested stop completed.
    fn walk_torques<P: Probe>(
        &mut self,
        walker: &mut Option<Walker>,
        est: &Estimate,
        trig: &TrigTerms,
        probe: &mut P,
    ) -> Result<(JointCommand, u8, bool), FaultReason> {
        let period_s = self.cfg.period_s();
        let Some(walker) = walker.as_mut() else {
            // Walk is only entered with a walker; kept total.
            return Err(FaultReason::NonFiniteTorque);
        };
        probe.enter(Stage::Controller);
        let out = walker.tick_with(self.model, &self.cfg.controller, est, trig, period_s);
        probe.enter(Stage::Modes);
        // The tilt checked is the Walker's own (set in its tick): the estimator's jolts by
        // up to 0.3 rad around touchdowns, past the limit on the forward-leaning fast gaits.
        if let Some(r) = controller::fall_check_with_tilt(&self.cfg.controller, est, walker.tilt())
        {
            return Err(r);
        }
        let out = match out {
            Ok(o) => o,
            Err(e) => {
                self.counters.model_errors = self.counters.model_errors.saturating_add(1);
                return Err(FaultReason::Model(e));
            }
        };
        if out.non_finite != 0 || !out.torques.to_array().iter().all(|t| t.is_finite()) {
            self.counters.non_finite_torques = self.counters.non_finite_torques.saturating_add(1);
            return Err(FaultReason::NonFiniteTorque);
        }
        Ok((
            JointCommand {
                torques: out.torques,
                enable: true,
            },
            out.saturated,
            out.stopped,
        ))
    }

    /// One tick of the descent. Upright: the standing controller with its hip target
    /// sinking from where it was at the fault toward the crouch. Down (the hip below
    /// [`crate::config::DescentConfig::rest_hip_height_m`] above the feet, or the torso
    /// tilted beyond [`crate::config::DescentConfig::rest_tilt_rad`]): joint damping only, which brakes the legs without
    /// pushing against the floor. The released joints get zero torque, every torque is
    /// within the descent's limit. `None` when it is over: down and every joint slower
    /// than the rest speed, the timeout passed, or the controller failed (then limp).
    fn descent_torques<P: Probe>(
        &mut self,
        (start_us, start_height): (u64, f32),
        released: u8,
        est: &Estimate,
        now_us: u64,
        probe: &mut P,
    ) -> Option<(JointCommand, u8)> {
        let d = self.cfg.descent;
        let elapsed_us = now_us.saturating_sub(start_us);
        if elapsed_us >= u64::from(d.timeout_us) {
            return None;
        }
        let qd = &est.state.qd;
        let joint_qd = [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R]
            .map(|k| qd.get(k).copied().unwrap_or(f32::NAN));
        // NaN counts as fast: never at rest on a NaN.
        let at_rest = joint_qd.iter().all(|v| v.abs() <= d.rest_joint_speed_rad_s);
        let height = hip_height(est);
        let down =
            !(height > d.rest_hip_height_m) || !(est.state.q[idx::ALPHA].abs() <= d.rest_tilt_rad);
        let sunk = d.sink_rate_m_s * (elapsed_us as f32 * 1e-6);
        let mut ccfg = self.cfg.controller;
        ccfg.hip_height_m = (start_height - sunk).max(d.crouch_hip_height_m);
        ccfg.hip_torque_limit_nm = d.torque_limit_nm;
        ccfg.knee_torque_limit_nm = d.torque_limit_nm;
        ccfg.torso_pitch_rad = d.torso_pitch_rad;
        ccfg.hip_kp_nm_rad = d.hip_kp_nm_rad;
        ccfg.hip_kd_nm_s_rad = d.hip_kd_nm_s_rad;
        probe.enter(Stage::Controller);
        let out = controller::stand(self.model, &ccfg, est);
        probe.enter(Stage::Modes);
        let (c, mut saturated) = self.guard(out).ok()?;
        let mut torques = c.torques.to_array();
        if down {
            if at_rest {
                return None;
            }
            // Down: every joint only brakes, so nothing pushes against the floor.
            for ((t, v), j) in torques.iter_mut().zip(joint_qd).zip(crate::hal::Joint::ALL) {
                let raw = -d.damping_nm_s_rad * v;
                saturated &= !(1 << j.index());
                if !(raw.abs() <= d.torque_limit_nm) {
                    saturated |= 1 << j.index();
                }
                // A NaN velocity gives no torque rather than a saturated one.
                *t = if raw.is_finite() {
                    crate::math::clamp_abs(raw, d.torque_limit_nm)
                } else {
                    0.0
                };
            }
        }
        for (t, j) in torques.iter_mut().zip(crate::hal::Joint::ALL) {
            if released & (1 << j.index()) != 0 {
                *t = 0.0;
            }
        }
        Some((
            JointCommand {
                torques: biped_model::JointTorques::from_array(torques),
                enable: true,
            },
            saturated & !released,
        ))
    }

    /// Fall checks, the standing controller, and the finiteness guard on the torques
    /// before saturation (which would turn a NaN into a valid-looking `-limit`). Also
    /// returns the controller's feedback ([`controller::StandOutput::feedback`]).
    /// `offsets` (torso pitch (rad), hip forward and up (m)) are added to the targets: a
    /// given-up trim's as they ramp out ([`TrimFade`]), else zero.
    fn stand_torques<P: Probe>(
        &mut self,
        rise: &mut Option<(f32, f32, u32)>,
        (pitch, hip_x, hip_y): (f32, f32, f32),
        est: &Estimate,
        trig: &TrigTerms,
        probe: &mut P,
    ) -> Result<(JointCommand, u8, [f32; 4]), FaultReason> {
        if let Some(r) = controller::fall_check(&self.cfg.controller, est) {
            return Err(r);
        }
        let mut cfg = rise_targets(self.cfg, rise);
        cfg.torso_pitch_rad += pitch;
        cfg.hip_height_m += hip_y;
        probe.enter(Stage::Controller);
        let out = controller::stand_shifted(self.model, &cfg, est, trig, hip_x);
        probe.enter(Stage::Modes);
        let feedback = out.as_ref().map_or([0.0; 4], |o| o.feedback);
        let (c, sat) = self.guard(out)?;
        Ok((c, sat, feedback))
    }

    /// [`Self::stand_torques`] with a walk asked for: the launch trim's offsets added to
    /// the targets and its integrals advanced.
    fn trimmed_stand_torques<P: Probe>(
        &mut self,
        rise: &mut Option<(f32, f32, u32)>,
        trim: &mut LaunchTrim,
        est: &Estimate,
        trig: &TrigTerms,
        probe: &mut P,
    ) -> Result<(JointCommand, u8, [f32; 4]), FaultReason> {
        if let Some(r) = controller::fall_check(&self.cfg.controller, est) {
            return Err(r);
        }
        let mut cfg = rise_targets(self.cfg, rise);
        let pitch_target = cfg.torso_pitch_rad;
        let height_target = cfg.hip_height_m;
        cfg.torso_pitch_rad += trim.pitch_rad;
        cfg.hip_height_m += trim.hip_y_m;
        probe.enter(Stage::Controller);
        let out = controller::stand_shifted(self.model, &cfg, est, trig, trim.hip_x_m);
        probe.enter(Stage::Modes);
        if let Ok(o) = &out {
            let k = &est.kinematics;
            let dt = self.cfg.period_s();
            // The centre-of-mass terms' part of the hip target: zero with the model's
            // centre of mass over the feet midpoint and still.
            let com_error = o.hip_target.x - k.hip.pos.x - trim.hip_x_m;
            let pitch_error = pitch_target - est.state.q[idx::ALPHA];
            let height_error = height_target - hip_height(est);
            let step = TRIM_RATE_PER_S * dt;
            let (max_pitch, max_x, max_y) = TRIM_MAX;
            // A NaN error leaves the trim as it was (`clamp_abs` would turn a NaN into a
            // limit: skip it).
            if com_error.is_finite() && pitch_error.is_finite() && height_error.is_finite() {
                trim.pitch_rad = clamp_abs(trim.pitch_rad + step * pitch_error, max_pitch);
                trim.hip_x_m = clamp_abs(trim.hip_x_m + step * com_error, max_x);
                trim.hip_y_m = clamp_abs(trim.hip_y_m + step * height_error, max_y);
                let a = if trim.ticks == 0 {
                    1.0
                } else {
                    (dt / TRIM_FILTER_S).min(1.0)
                };
                trim.pitch_error += a * (pitch_error - trim.pitch_error);
                trim.com_error += a * (com_error - trim.com_error);
                trim.ticks = trim.ticks.saturating_add(1);
            }
        }
        let feedback = out.as_ref().map_or([0.0; 4], |o| o.feedback);
        let (c, sat) = self.guard(out)?;
        Ok((c, sat, feedback))
    }

    /// The standing controller's result through the finiteness guard, counted.
    fn guard(
        &mut self,
        out: Result<controller::StandOutput, ModelError>,
    ) -> Result<(JointCommand, u8), FaultReason> {
        let out = match out {
            Ok(o) => o,
            Err(e) => {
                self.counters.model_errors = self.counters.model_errors.saturating_add(1);
                return Err(FaultReason::Model(e));
            }
        };
        if out.non_finite != 0 || !out.torques.to_array().iter().all(|t| t.is_finite()) {
            self.counters.non_finite_torques = self.counters.non_finite_torques.saturating_add(1);
            return Err(FaultReason::NonFiniteTorque);
        }
        Ok((
            JointCommand {
                torques: out.torques,
                enable: true,
            },
            out.saturated,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A payload the stand has estimated is walked without the speed feed-forward (the
    /// nominal plant's offsets: with them +12 kg fell), and with the forward lean.
    #[test]
    fn a_payload_is_walked_without_the_speed_feed_forward() {
        let nominal = walk_config(0.0);
        assert_eq!(
            nominal.speed_feed_forward,
            WalkConfig::DEFAULT.speed_feed_forward
        );
        assert_eq!(nominal.load_torso_lean_rad, 0.0);
        let loaded = walk_config(10.0);
        assert_eq!(loaded.speed_feed_forward, [[0.0; 2]; 4]);
        assert!(loaded.load_torso_lean_rad > 0.0);
        assert_eq!(walk_config(LOAD_ON_KG).speed_feed_forward, [[0.0; 2]; 4]);
        // A payload taken off: the estimate's residual below where one starts walks with
        // the feed-forward again (and the small lean of what is left).
        let residual = walk_config(0.5 * LOAD_ON_KG);
        assert_eq!(
            residual.speed_feed_forward,
            WalkConfig::DEFAULT.speed_feed_forward
        );
        assert!(residual.load_torso_lean_rad > 0.0);
    }
}
