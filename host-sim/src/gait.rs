//! Gait metrics measured from the plant's truth, never from the firmware's estimate:
//! touchdowns from the feet's normal forces, steps between alternating touchdowns, and
//! per step its length, time, speed, mid-swing clearance, joint work and peaks.
//!
//! Everything is streamed: [`GaitMeter::add`] takes one period at a time and returns a
//! finished step's row (for `steps.csv`); the series kept for the plots are thinned in
//! bounded buffers ([`Thinned`]), so memory does not grow with the run.
//!
//! The stride map's dominant eigenvalue ([`stride_map`]) is found by finite differences
//! on re-simulations of the whole world (plant, devices, bus, firmware) from time 0: the
//! simulation is deterministic, so every re-run reaches the Poincare section in the
//! same state with the same random streams, and only the perturbation differs.

pub mod eigen;
pub mod plots;
pub mod stride;

use std::collections::VecDeque;

use biped_model::{idx, Kinematics, Params, Vec2};
use serde::Serialize;

use crate::world::PeriodRecord;

pub use stride::{stride_map, stride_map_with, Rerun, StrideMap};

/// Normal force above which a foot is in contact (N): well above the noise of a
/// swinging foot brushing the compliant ground, well below a stance foot's ~150 N.
pub const TOUCHDOWN_FORCE_N: f32 = 30.0;
/// Normal force below which a foot has lifted off (N) (hysteresis against chatter).
pub const LIFTOFF_FORCE_N: f32 = 5.0;
/// Shortest time a foot must have been off the ground for its landing to count as a
/// touchdown (s): the trailing foot's bounce just after the other foot lands is no step.
pub const MIN_SWING_S: f64 = 0.1;
/// Smallest normal force at which the friction ratio `|Fx / Fy|` is counted (N): a
/// foot just touching or leaving has a meaningless ratio.
pub const FRICTION_MIN_FORCE_N: f32 = 50.0;
/// The actuators' torque limit the issue sets (N m).
pub const TORQUE_LIMIT_NM: f64 = 80.0;
/// A step's speed within this of the command has converged (m/s): the 0.05.
pub const CONVERGED_TOLERANCE_MPS: f64 = 0.05;
/// Consecutive steps within the tolerance that make a convergence.
pub const CONVERGED_RUN: usize = 3;
/// Mid-swing crossing times kept for the stride map's determinism check.
pub const CROSSING_TIMES: usize = 2048;
/// Points kept per plotted series.
pub const PLOT_CAPACITY: usize = 2000;
/// Frames kept for the HTML animation.
pub const ANIMATION_CAPACITY: usize = 3000;
/// Periods between phase-portrait samples and between animation frames.
pub const PHASE_EVERY: u64 = 5;
/// Periods between animation frames (20 ms at 1 kHz).
pub const ANIMATION_EVERY: u64 = 20;
/// Periods between the stick figures of the strip (40 ms), and how many are kept (the
/// last 2.4 s of walking).
pub const STRIP_EVERY: u64 = 40;
/// Stick figures kept for the strip.
pub const STRIP_LEN: usize = 60;

/// A bounded series: when full, every other element is dropped and only every
/// `stride`-th new one is kept (the stride doubles), so it always spans the whole run.
#[derive(Debug, Clone)]
pub struct Thinned<T> {
    items: Vec<T>,
    capacity: usize,
    stride: u64,
    seen: u64,
}

impl<T> Thinned<T> {
    /// An empty series of at most `capacity` (>= 2) elements.
    pub fn new(capacity: usize) -> Self {
        Thinned {
            items: Vec::new(),
            capacity: capacity.max(2),
            stride: 1,
            seen: 0,
        }
    }

    /// Offers one element.
    pub fn push(&mut self, x: T) {
        if self.seen % self.stride == 0 {
            if self.items.len() >= self.capacity {
                let mut i = 0;
                self.items.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
                if self.seen % self.stride != 0 {
                    self.seen += 1;
                    return;
                }
            }
            self.items.push(x);
        }
        self.seen += 1;
    }

    /// The kept elements, in order.
    pub fn items(&self) -> &[T] {
        &self.items
    }
}

/// The points of a stick figure (m): torso mass, hip, left knee, left foot, right knee,
/// right foot.
pub type Pose = [[f32; 2]; 6];

/// A stick figure of kinematics.
pub fn pose(k: &Kinematics) -> Pose {
    let p = |v: Vec2| [v.x, v.y];
    [
        p(k.torso.pos),
        p(k.hip.pos),
        p(k.left.knee.pos),
        p(k.left.foot.pos),
        p(k.right.knee.pos),
        p(k.right.foot.pos),
    ]
}

/// One step: from a touchdown of one foot to the next touchdown of the other.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct StepRow {
    /// Step number, from 1.
    pub index: u32,
    /// The touchdown ending it (s).
    pub time: f64,
    /// The foot that touched down: 0 left, 1 right.
    pub foot: u8,
    /// Touchdown foot ahead of the stance foot at the touchdown (m).
    pub length: f64,
    /// From the previous touchdown (s).
    pub duration: f64,
    /// Hip displacement over the step per its time (m/s).
    pub speed: f64,
    /// Commanded speed at the touchdown (m/s; NaN if none).
    pub command: f64,
    /// Swing foot height above the ground when it passed the stance foot (m; NaN if it
    /// did not pass it).
    pub clearance: f64,
    /// Positive joint work over the step (J).
    pub positive_work: f64,
    /// Largest |torque| of each joint over the step (N m), hips L R, knees L R.
    pub peak_torque: [f64; 4],
    /// Largest |Fx / Fy| of a loaded foot over the step.
    pub friction_ratio: f64,
}

impl StepRow {
    /// The CSV header of `steps.csv`.
    pub const CSV_HEADER: &'static str = "step,time,foot,length,duration,speed,command,clearance,positive_work,peak_hip_l,peak_hip_r,peak_knee_l,peak_knee_r,friction_ratio";

    /// The row as CSV (no newline).
    pub fn csv(&self) -> String {
        let f = |v: f64| {
            if v.is_finite() {
                format!("{v:.5}")
            } else {
                String::new()
            }
        };
        format!(
            "{},{:.4},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.index,
            self.time,
            if self.foot == 0 { "L" } else { "R" },
            f(self.length),
            f(self.duration),
            f(self.speed),
            f(self.command),
            f(self.clearance),
            f(self.positive_work),
            f(self.peak_torque[0]),
            f(self.peak_torque[1]),
            f(self.peak_torque[2]),
            f(self.peak_torque[3]),
            f(self.friction_ratio)
        )
    }
}

/// Convergence after a change of the commanded speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpeedChange {
    /// The step at which the new command was first in force.
    pub at_step: u32,
    /// Previous command (m/s).
    pub from_mps: f64,
    /// New command (m/s).
    pub to_mps: f64,
    /// Steps from the change to the first of [`CONVERGED_RUN`] consecutive steps within
    /// [`CONVERGED_TOLERANCE_MPS`] of the command; `None` if that never happened.
    pub steps_to_converge: Option<u32>,
}

/// A push and the steps the gait took to recover from it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PushRecovery {
    /// When (s).
    pub time: f64,
    /// Horizontal impulse (N s).
    pub impulse: f64,
    /// Steps finished after the push up to the first whose speed is within
    /// [`CONVERGED_TOLERANCE_MPS`] of the command (1: the step under way), counted only
    /// once the recovery is confirmed: [`RECOVERY_CONFIRM_STEPS`] more steps walked
    /// after that one, or the next push came first. `None` if no step was within the
    /// tolerance within [`RECOVERY_HORIZON_STEPS`], or the robot fell (or the run ended)
    /// before the confirmation: a step on speed on the way to a fall is no recovery.
    pub steps_to_recover: Option<u32>,
}

/// Steps after a push beyond which it counts as not recovered.
pub const RECOVERY_HORIZON_STEPS: u32 = 50;

/// A push's recovery counts once this many steps have been walked after the first step
/// back on speed (about 1 s at 0.8 m/s), or at the next push: a pushed robot that
/// passes the command's speed on its way to a fall (biped-sim, seed 33: a step within
/// 0.05 m/s 0.35 s after a -10 N s push, a fall 0.2 s later) has not recovered. A fall
/// after the next push is that push's.
pub const RECOVERY_CONFIRM_STEPS: u32 = 3;

/// A push being followed: its figure, the steps finished since it, and the first step
/// back on speed with the steps walked after it, until the recovery is confirmed.
#[derive(Debug, Clone, Copy)]
struct PushTrack {
    recovery: PushRecovery,
    steps: u32,
    on_speed_at: Option<u32>,
    steps_after: u32,
    done: bool,
}

/// Gait metrics of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GaitSummary {
    /// When the host tool first asked to walk (s).
    pub walk_commanded_at: Option<f64>,
    /// When the firmware first reported Mode::Walk (s).
    pub walk_entered_at: Option<f64>,
    /// Steps the firmware's walker counted (`Walker::steps`, the largest seen).
    pub firmware_steps: u32,
    /// The firmware's last step report (length m, time s, speed m/s), if any.
    pub firmware_last_step: Option<[f64; 3]>,
    /// Host `MotionCommand`s the firmware refused (a speed outside its gait library).
    pub motion_commands_refused: u32,
    /// Steps measured on the plant (alternating touchdowns after walking was asked for).
    pub steps: u32,
    /// Falls (the run stops after one).
    pub falls: u32,
    /// Hip displacement per time from the first to the last touchdown (m/s).
    pub mean_speed: Option<f64>,
    /// Mean step length (m).
    pub mean_step_length: Option<f64>,
    /// Mean step time (s).
    pub mean_step_time: Option<f64>,
    /// Mean |v_step - v_cmd| over the steps at least `settle_steps` after the start or
    /// a speed change (m/s).
    pub speed_error_mean: Option<f64>,
    /// Steps in that mean.
    pub speed_error_steps: u32,
    /// The steps left out of it after each change.
    pub settle_steps: u32,
    /// Every change of the commanded speed while walking, with its convergence.
    pub speed_changes: Vec<SpeedChange>,
    /// Every push while walking, with its recovery.
    pub pushes: Vec<PushRecovery>,
    /// Lowest swing-foot height above the ground at mid-swing (m).
    pub min_midswing_clearance: Option<f64>,
    /// Positive joint work from the first to the last touchdown (J).
    pub positive_work: f64,
    /// Hip displacement from the first to the last touchdown (m).
    pub distance: f64,
    /// Positive joint work / (m g distance).
    pub cost_of_transport: Option<f64>,
    /// Largest |torque| per joint while walking (N m), hips L R, knees L R.
    pub peak_torque: [f64; 4],
    /// The limit they are held against (N m).
    pub torque_limit: f64,
    /// Largest |Fx / Fy| of a loaded foot while walking.
    pub peak_friction_ratio: f64,
    /// The ground's friction coefficient.
    pub friction_coefficient: f64,
    /// RMS joint tracking error while walking (rad): the plant's true joint angles
    /// against the walking controller's virtual constraints at the true phase, over all
    /// four outputs.
    pub tracking_rms: Option<f64>,
    /// The same per output, stance hip, swing hip, stance knee, swing knee (rad).
    pub tracking_rms_outputs: Option<[f64; 4]>,
    /// The stride map's dominant eigenvalue, if measured.
    pub stride_map: Option<StrideMap>,
    /// Why the stride map was not measured, if it was not.
    pub stride_map_note: Option<String>,
}

impl GaitSummary {
    /// The text lines of the printed summary.
    pub fn text(&self) -> String {
        let o = |v: Option<f64>, d: usize| v.map_or_else(|| "n/a".into(), |v| format!("{v:.d$}"));
        let mut s = format!(
            "  walking: commanded at {} s, Mode::Walk at {} s; {} steps on the plant ({} counted by the firmware), {} falls\n",
            o(self.walk_commanded_at, 3),
            o(self.walk_entered_at, 3),
            self.steps,
            self.firmware_steps,
            self.falls
        );
        if self.motion_commands_refused > 0 {
            s.push_str(&format!(
                "  the firmware refused {} MotionCommands (speed outside its gait library as decoded)\n",
                self.motion_commands_refused
            ));
        }
        s.push_str(&format!(
            "  gait: mean speed {} m/s, step length {} m, step time {} s; speed error {} m/s over {} steps (after {} settle steps)\n",
            o(self.mean_speed, 3),
            o(self.mean_step_length, 3),
            o(self.mean_step_time, 3),
            o(self.speed_error_mean, 3),
            self.speed_error_steps,
            self.settle_steps
        ));
        for c in &self.speed_changes {
            s.push_str(&format!(
                "  speed change at step {}: {:.2} -> {:.2} m/s, converged in {}\n",
                c.at_step,
                c.from_mps,
                c.to_mps,
                c.steps_to_converge
                    .map_or_else(|| "never".into(), |n| format!("{n} steps"))
            ));
        }
        if !self.pushes.is_empty() {
            let worst = self
                .pushes
                .iter()
                .map(|p| p.steps_to_recover)
                .max_by_key(|n| n.map_or(u32::MAX, |n| n));
            s.push_str(&format!(
                "  pushes: {}, recovered (a step within {CONVERGED_TOLERANCE_MPS} m/s of the command, then {RECOVERY_CONFIRM_STEPS} more steps without a fall) within 5 steps: {}, slowest: {}\n",
                self.pushes.len(),
                self.pushes
                    .iter()
                    .filter(|p| p.steps_to_recover.is_some_and(|n| n <= 5))
                    .count(),
                match worst {
                    Some(Some(n)) => format!("{n} steps"),
                    Some(None) => "never".into(),
                    None => "n/a".into(),
                }
            ));
        }
        if let (Some(r), Some(o)) = (self.tracking_rms, self.tracking_rms_outputs) {
            s.push_str(&format!(
                "  tracking RMS {r:.4} rad (stance hip {:.4}, swing hip {:.4}, stance knee {:.4}, swing knee {:.4})\n",
                o[0], o[1], o[2], o[3]
            ));
        }
        s.push_str(&format!(
            "  min mid-swing clearance {} m, cost of transport {}, peak torque {:.1} N m (limit {:.0}), peak friction ratio {:.3} (mu {:.2})\n",
            o(self.min_midswing_clearance, 3),
            o(self.cost_of_transport, 3),
            self.peak_torque.iter().fold(0.0f64, |a, &b| a.max(b)),
            self.torque_limit,
            self.peak_friction_ratio,
            self.friction_coefficient
        ));
        match (&self.stride_map, &self.stride_map_note) {
            (Some(m), _) => s.push_str(&format!(
                "  stride map: dominant |eigenvalue| {:.3} ({}x{} Jacobian at mid-swing crossing {}; {:.3} / {:.3} / {:.3} at 0.5 / 1 / 2 x the perturbation: {})\n",
                m.max_abs_eigenvalue,
                m.dim,
                m.dim,
                m.section_step,
                m.max_abs_by_scale.first().copied().unwrap_or(f64::NAN),
                m.max_abs_by_scale.get(1).copied().unwrap_or(f64::NAN),
                m.max_abs_by_scale.get(2).copied().unwrap_or(f64::NAN),
                if m.well_determined { "well determined" } else { "POORLY DETERMINED (the map is rough at this scale)" }
            )),
            (None, Some(n)) => s.push_str(&format!("  stride map: not measured: {n}\n")),
            (None, None) => {}
        }
        s
    }
}

/// Which feet are loaded, with hysteresis; touchdowns after a real swing.
#[derive(Debug, Clone, Copy, Default)]
pub struct ContactDetector {
    down: [bool; 2],
    /// Time off the ground of each foot since its liftoff (s).
    airborne: [f64; 2],
    last: Option<usize>,
}

impl ContactDetector {
    /// Feet in contact at the start (standing: both).
    pub fn new(down: [bool; 2]) -> Self {
        ContactDetector {
            down,
            airborne: [0.0; 2],
            last: None,
        }
    }

    /// Updates with the normal forces `[left, right]` (N) of a sample `dt` (s) after the
    /// previous one; returns the foot that touched down, if one did after at least
    /// [`MIN_SWING_S`] off the ground and it is not the foot that touched down last.
    pub fn update(&mut self, fy: [f32; 2], dt: f64) -> Option<usize> {
        let mut td = None;
        for (i, &f) in fy.iter().enumerate() {
            if self.down[i] {
                if f < LIFTOFF_FORCE_N {
                    self.down[i] = false;
                    self.airborne[i] = 0.0;
                }
            } else if f > TOUCHDOWN_FORCE_N {
                self.down[i] = true;
                if self.last != Some(i) && self.airborne[i] >= MIN_SWING_S {
                    td = Some(i);
                }
            } else {
                self.airborne[i] += dt;
            }
        }
        if td.is_some() {
            self.last = td;
        }
        td
    }

    /// The foot of the last touchdown.
    pub fn last(&self) -> Option<usize> {
        self.last
    }
}

/// Mid-swing events: the feet's horizontal order changes (the swing foot passes the
/// stance foot), at most once per [`MIN_SWING_S`] (feet hovering about each other, or
/// moved across by a perturbation, make no new swing).
#[derive(Debug, Clone, Copy, Default)]
pub struct MidSwing {
    prev: Option<f32>,
    last: Option<f64>,
}

impl MidSwing {
    /// Updates with `x_right - x_left` (m) at time `t` (s); `Some(lambda)` when it changed
    /// sign between the previous sample and this one, at `prev + lambda (this - prev)`.
    pub fn update(&mut self, d: f32, t: f64) -> Option<f32> {
        let out = match self.prev {
            Some(p) if (p < 0.0) != (d < 0.0) && p != d => Some((p / (p - d)).clamp(0.0, 1.0)),
            _ => None,
        }
        .filter(|_| self.last.is_none_or(|l| t - l >= MIN_SWING_S));
        if out.is_some() {
            self.last = Some(t);
        }
        self.prev = Some(d);
        out
    }
}

/// What [`GaitMeter::add`] needs of one period besides its record.
#[derive(Debug, Clone, Copy)]
pub struct PeriodInput<'a> {
    /// The period's record (state and forces at its start, applied torques over it).
    pub record: &'a PeriodRecord,
    /// The kinematics of `record.state`.
    pub kinematics: &'a Kinematics,
    /// The period (s).
    pub period: f64,
    /// The host tool's commanded speed now, if it asks to walk.
    pub command: Option<f32>,
    /// The robot has not fallen.
    pub up: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct StepAcc {
    work: f64,
    peak: [f64; 4],
    friction: f64,
    clearance: f64,
}

/// The streaming gait meter.
#[derive(Debug, Clone)]
pub struct GaitMeter {
    settle_steps: u32,
    weight: f64,
    ground: f64,
    contact: ContactDetector,
    midswing: MidSwing,
    prev_d: f32,
    prev_feet_y: [f32; 2],
    step: StepAcc,
    last_td: Option<(f64, f64)>,
    first_td: Option<(f64, f64, f64)>,
    work_total: f64,
    work_at_last_td: f64,
    steps: u32,
    sum_len: f64,
    sum_time: f64,
    err_sum: f64,
    err_n: u32,
    since_change: u32,
    last_command: Option<f64>,
    changes: Vec<SpeedChange>,
    /// Steps in a row within tolerance since the latest change (for its convergence).
    in_tol_run: u32,
    min_clearance: Option<f64>,
    peak: [f64; 4],
    peak_friction: f64,
    ticks: u64,
    /// The latest period's start (s).
    last_time: f64,
    walking_since: Option<f64>,
    /// Pushes (time s, impulse N s), each followed to its confirmed recovery.
    pushes: Vec<PushTrack>,
    /// Sums of squared tracking errors per output, and their count.
    tracking: ([f64; 4], u64),
    /// Mid-swing crossings while walking (the stride map's sections).
    pub midswings: u32,
    /// The times of the first [`CROSSING_TIMES`] of them (s): a re-run must reproduce
    /// them.
    pub crossing_times: Vec<f64>,
    /// When the controller first reported Mode::Walk (s).
    pub walk_entered_at: Option<f64>,
    /// The largest step count the controller's walker reported.
    pub firmware_steps: u32,
    /// The controller's last step report (length m, time s, speed m/s).
    pub firmware_last_step: Option<[f64; 3]>,
    /// Per-step series for the plots.
    pub rows: Thinned<StepRow>,
    /// Stance-leg angle and rate (rad, rad/s) over the run, for the phase portrait.
    pub phase: Thinned<[f32; 2]>,
    /// Time and pose, for the HTML animation.
    pub frames: Thinned<(f32, Pose)>,
    /// The last poses at [`STRIP_EVERY`], for the stick-figure strip.
    pub strip: VecDeque<(f32, Pose)>,
}

impl GaitMeter {
    /// A meter for a robot of `params` on ground at `ground_height` (m), leaving
    /// `settle_steps` out of the speed-tracking error after each change.
    pub fn new(params: &Params, ground_height: f32, settle_steps: u32) -> Self {
        GaitMeter {
            settle_steps,
            weight: f64::from(params.total_mass()) * f64::from(params.g),
            ground: f64::from(ground_height),
            contact: ContactDetector::new([true, true]),
            midswing: MidSwing::default(),
            prev_d: 0.0,
            prev_feet_y: [0.0; 2],
            step: StepAcc {
                clearance: f64::NAN,
                ..StepAcc::default()
            },
            last_td: None,
            first_td: None,
            work_total: 0.0,
            work_at_last_td: 0.0,
            steps: 0,
            sum_len: 0.0,
            sum_time: 0.0,
            err_sum: 0.0,
            err_n: 0,
            since_change: 0,
            last_command: None,
            changes: Vec::new(),
            in_tol_run: 0,
            min_clearance: None,
            peak: [0.0; 4],
            peak_friction: 0.0,
            ticks: 0,
            last_time: 0.0,
            walking_since: None,
            pushes: Vec::new(),
            tracking: ([0.0; 4], 0),
            midswings: 0,
            crossing_times: Vec::new(),
            walk_entered_at: None,
            firmware_steps: 0,
            firmware_last_step: None,
            rows: Thinned::new(PLOT_CAPACITY),
            phase: Thinned::new(4 * PLOT_CAPACITY),
            frames: Thinned::new(ANIMATION_CAPACITY),
            strip: VecDeque::with_capacity(STRIP_LEN),
        }
    }

    /// Also reports the recovery from each of `pushes` (time s, impulse N s).
    pub fn with_pushes(mut self, pushes: impl IntoIterator<Item = (f64, f64)>) -> Self {
        self.pushes = pushes
            .into_iter()
            .map(|(time, impulse)| PushTrack {
                recovery: PushRecovery {
                    time,
                    impulse,
                    steps_to_recover: None,
                },
                steps: 0,
                on_speed_at: None,
                steps_after: 0,
                done: false,
            })
            .collect();
        self
    }

    /// Takes the walking controller's output errors of one period (rad), for the RMS
    /// tracking error.
    pub fn add_tracking(&mut self, err: [f32; 4]) {
        if err.iter().all(|e| e.is_finite()) {
            for (s, e) in self.tracking.0.iter_mut().zip(err) {
                *s += f64::from(e) * f64::from(e);
            }
            self.tracking.1 += 1;
        }
    }

    /// Takes one period; returns the step that a touchdown in it finished, if any.
    pub fn add(&mut self, p: &PeriodInput<'_>) -> Option<StepRow> {
        let r = p.record;
        let k = p.kinematics;
        let t = r.time();
        self.last_time = t;
        let tick = self.ticks;
        self.ticks += 1;
        let pose = pose(k);
        if tick % ANIMATION_EVERY == 0 {
            self.frames.push((t as f32, pose));
        }
        let fy = [r.foot_forces.left.y, r.foot_forces.right.y];
        let td = self.contact.update(fy, p.period);
        let d = k.right.foot.pos.x - k.left.foot.pos.x;
        let ms = self.midswing.update(d, t);
        let feet_y = [k.left.foot.pos.y, k.right.foot.pos.y];
        let walking = p.command.is_some() && p.up;
        if !walking {
            self.prev_d = d;
            self.prev_feet_y = feet_y;
            return None;
        }
        self.walking_since.get_or_insert(t);
        if tick % STRIP_EVERY == 0 {
            if self.strip.len() >= STRIP_LEN {
                self.strip.pop_front();
            }
            self.strip.push_back((t as f32, pose));
        }
        if tick % PHASE_EVERY == 0 {
            if let Some(st) = self.contact.last() {
                let foot = if st == 0 { k.left.foot } else { k.right.foot };
                self.phase
                    .push(stance_leg_angle(k.hip.pos, k.hip.vel, foot.pos, foot.vel));
            }
        }
        // Joint work and peaks: the applied moments over the period against the joint
        // rates at its start.
        let tau = r.applied.to_array();
        let rates = [
            r.state.qd[idx::BETA_L],
            r.state.qd[idx::BETA_R],
            r.state.qd[idx::GAMMA_L],
            r.state.qd[idx::GAMMA_R],
        ];
        for j in 0..4 {
            let pw = f64::from(tau[j]) * f64::from(rates[j]);
            if pw > 0.0 {
                self.work_total += pw * p.period;
                self.step.work += pw * p.period;
            }
            let a = f64::from(tau[j].abs());
            self.step.peak[j] = self.step.peak[j].max(a);
            self.peak[j] = self.peak[j].max(a);
        }
        for f in [r.foot_forces.left, r.foot_forces.right] {
            if f.y > FRICTION_MIN_FORCE_N {
                let ratio = f64::from((f.x / f.y).abs());
                self.step.friction = self.step.friction.max(ratio);
                self.peak_friction = self.peak_friction.max(ratio);
            }
        }
        if let Some(lambda) = ms {
            self.midswings += 1;
            if self.crossing_times.len() < CROSSING_TIMES {
                self.crossing_times.push(t);
            }
            // The swing foot is the higher one; its height at the crossing, interpolated.
            let lerp = |a: f32, b: f32| f64::from(a + lambda * (b - a));
            let h = lerp(self.prev_feet_y[0], feet_y[0]).max(lerp(self.prev_feet_y[1], feet_y[1]))
                - self.ground;
            self.step.clearance = if self.step.clearance.is_finite() {
                self.step.clearance.min(h)
            } else {
                h
            };
        }
        self.prev_d = d;
        self.prev_feet_y = feet_y;
        let foot = td?;
        let hip_x = f64::from(k.hip.pos.x);
        let (new, other) = if foot == 0 {
            (k.left.foot.pos.x, k.right.foot.pos.x)
        } else {
            (k.right.foot.pos.x, k.left.foot.pos.x)
        };
        let command = p.command.map_or(f64::NAN, f64::from);
        let prev = self.last_td.replace((t, hip_x));
        if self.first_td.is_none() {
            self.first_td = Some((t, hip_x, self.work_total));
        }
        self.work_at_last_td = self.work_total;
        let acc = std::mem::replace(
            &mut self.step,
            StepAcc {
                clearance: f64::NAN,
                ..StepAcc::default()
            },
        );
        self.steps += 1;
        let (duration, speed) = match prev {
            Some((t0, x0)) if t > t0 => (t - t0, (hip_x - x0) / (t - t0)),
            _ => (f64::NAN, f64::NAN),
        };
        let row = StepRow {
            index: self.steps,
            time: t,
            foot: foot as u8,
            length: f64::from(new - other),
            duration,
            speed,
            command,
            clearance: acc.clearance,
            positive_work: acc.work,
            peak_torque: acc.peak,
            friction_ratio: acc.friction,
        };
        self.account(&row);
        self.rows.push(row);
        Some(row)
    }

    /// Step statistics and speed tracking of one finished step.
    fn account(&mut self, row: &StepRow) {
        let err = (row.speed - row.command).abs();
        // (A pending recovery is also confirmed by the next push: `summary`.)
        for p in self.pushes.iter_mut() {
            if p.done || p.recovery.time >= row.time {
                continue;
            }
            if let Some(n) = p.on_speed_at {
                p.steps_after += 1;
                if p.steps_after >= RECOVERY_CONFIRM_STEPS {
                    p.recovery.steps_to_recover = Some(n);
                    p.done = true;
                }
                continue;
            }
            if p.steps >= RECOVERY_HORIZON_STEPS {
                p.done = true;
                continue;
            }
            p.steps += 1;
            if err <= CONVERGED_TOLERANCE_MPS {
                p.on_speed_at = Some(p.steps);
            }
        }
        if row.clearance.is_finite() {
            self.min_clearance = Some(
                self.min_clearance
                    .map_or(row.clearance, |c| c.min(row.clearance)),
            );
        }
        if !row.duration.is_finite() {
            // The first step has no previous touchdown: nothing to time.
            self.last_command = Some(row.command);
            return;
        }
        self.sum_len += row.length;
        self.sum_time += row.duration;
        match self.last_command {
            Some(c) if (c - row.command).abs() > 1e-6 => {
                self.changes.push(SpeedChange {
                    at_step: row.index,
                    from_mps: c,
                    to_mps: row.command,
                    steps_to_converge: None,
                });
                self.since_change = 0;
                self.in_tol_run = 0;
            }
            _ => {}
        }
        self.last_command = Some(row.command);
        let err = (row.speed - row.command).abs();
        if self.since_change >= self.settle_steps && err.is_finite() {
            self.err_sum += err;
            self.err_n += 1;
        }
        if err <= CONVERGED_TOLERANCE_MPS {
            self.in_tol_run += 1;
        } else {
            self.in_tol_run = 0;
        }
        if let Some(c) = self.changes.last_mut() {
            if c.steps_to_converge.is_none() && self.in_tol_run as usize >= CONVERGED_RUN {
                c.steps_to_converge =
                    Some((row.index + 1).saturating_sub(c.at_step + CONVERGED_RUN as u32));
            }
        }
        self.since_change += 1;
    }

    /// The metrics so far. `fell`: the run ended in a fall.
    pub fn summary(&self, fell: bool, friction: f32) -> GaitSummary {
        let timed = self.steps.saturating_sub(1);
        let mean = |s: f64| (timed > 0).then(|| s / f64::from(timed));
        let (distance, span, work) = match (self.first_td, self.last_td) {
            (Some((t0, x0, w0)), Some((t1, x1))) => (x1 - x0, t1 - t0, self.work_at_last_td - w0),
            _ => (0.0, 0.0, 0.0),
        };
        GaitSummary {
            steps: self.steps,
            falls: u32::from(fell),
            mean_speed: (span > 0.0).then(|| distance / span),
            mean_step_length: mean(self.sum_len),
            mean_step_time: mean(self.sum_time),
            speed_error_mean: (self.err_n > 0).then(|| self.err_sum / f64::from(self.err_n)),
            speed_error_steps: self.err_n,
            settle_steps: self.settle_steps,
            speed_changes: self.changes.clone(),
            // Only the pushes that happened: a run stopped after a fall ends early. A
            // push back on speed whose confirmation is still pending is confirmed by the
            // next push, whenever that came (the one place of that rule: a fall after it,
            // even before a touchdown, is the later push's).
            pushes: self
                .pushes
                .iter()
                .filter(|p| p.recovery.time <= self.last_time)
                .map(|p| {
                    let next_came = self.pushes.iter().any(|q| {
                        q.recovery.time > p.recovery.time && q.recovery.time <= self.last_time
                    });
                    match p.on_speed_at {
                        Some(n) if !p.done && next_came => PushRecovery {
                            steps_to_recover: Some(n),
                            ..p.recovery
                        },
                        _ => p.recovery,
                    }
                })
                .collect(),
            min_midswing_clearance: self.min_clearance,
            positive_work: work,
            distance,
            cost_of_transport: cost_of_transport(work, self.weight, distance),
            peak_torque: self.peak,
            torque_limit: TORQUE_LIMIT_NM,
            peak_friction_ratio: self.peak_friction,
            friction_coefficient: f64::from(friction),
            tracking_rms: (self.tracking.1 > 0).then(|| {
                (self.tracking.0.iter().sum::<f64>() / (4.0 * self.tracking.1 as f64)).sqrt()
            }),
            tracking_rms_outputs: (self.tracking.1 > 0)
                .then(|| self.tracking.0.map(|s| (s / self.tracking.1 as f64).sqrt())),
            walk_entered_at: self.walk_entered_at,
            firmware_steps: self.firmware_steps,
            firmware_last_step: self.firmware_last_step,
            ..GaitSummary::default()
        }
    }
}

/// Mechanical cost of transport: positive work (J) per weight (N) and distance (m);
/// `None` without forward distance.
pub fn cost_of_transport(positive_work: f64, weight: f64, distance: f64) -> Option<f64> {
    (distance > 1e-9 && weight > 0.0).then(|| positive_work / (weight * distance))
}

/// The stance leg's angle from the vertical (rad, hip ahead of the foot positive) and
/// its rate (rad/s).
pub fn stance_leg_angle(hip: Vec2, hip_vel: Vec2, foot: Vec2, foot_vel: Vec2) -> [f32; 2] {
    let (dx, dy) = (hip.x - foot.x, hip.y - foot.y);
    let (vx, vy) = (hip_vel.x - foot_vel.x, hip_vel.y - foot_vel.y);
    let r2 = (dx * dx + dy * dy).max(1e-9);
    [dx.atan2(dy), (vx * dy - dx * vy) / r2]
}

#[cfg(test)]
mod tests;
