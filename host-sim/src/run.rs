//! `run`: controller and plant in closed loop, as fast as the host goes, with a trace,
//! a summary and a plot.
//!
//! Everything per period is streamed (the trace to its file, statistics as running
//! sums, the plot's rows thinned in a bounded buffer), so memory does not grow with the
//! duration; the three files are written under temporary names and put in place
//! together when the run has succeeded ([`crate::output`]).

use std::fmt;
use std::io;
use std::path::PathBuf;
use std::time::Instant;

use biped_firmware::Mode;
use biped_model::{idx, ModelError, State};
use serde::Serialize;

use crate::controller::{Controller, ControllerStatus};
use crate::gait::{self, GaitMeter, GaitSummary, PeriodInput, StepRow};
use crate::output::{OutputDir, PathError};
use crate::plot;
use crate::scenario::{Scenario, ScenarioParams, WALK_START_S};
use crate::time::{ns_from_secs, secs_from_ns};
use crate::trace::{PlotBuffer, RunningStats, TraceRow, TraceWriter};
use crate::world::{World, WorldConfig, WorldStats};

/// Torso tilt beyond which the robot has fallen (rad), for the verdict: the firmware's
/// own default threshold.
pub const FALL_TILT_RAD: f32 = biped_firmware::Config::DEFAULT.controller.fall_tilt_rad;
/// Hip height above the ground below which the robot has fallen (m): the firmware's own
/// default threshold.
pub const FALL_HIP_HEIGHT_M: f32 = biped_firmware::Config::DEFAULT.controller.fall_hip_height_m;
/// The longest run (s of simulated time): a day. The memory is flat, but the trace is
/// about 0.4 MB per simulated second at `--trace-every 1`.
pub const MAX_DURATION_S: f64 = 86_400.0;

/// `run` options (those of the `run` command, whose flags the messages name).
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Simulated time (s).
    pub duration: f64,
    /// Output directory.
    pub out: PathBuf,
    /// Write every n-th period to the CSV trace.
    pub trace_every: u64,
    /// Show a progress bar (only if stderr is a terminal).
    pub progress: bool,
    /// Stop this long after a fall (s); run the whole duration if `None`.
    pub stop_after_fall: Option<f64>,
    /// The scenario (for the summary).
    pub scenario: Scenario,
    /// Its parameters.
    pub params: ScenarioParams,
}

impl RunOptions {
    /// Refuses options no run can honour: a duration that is not finite, shorter than
    /// one control period (`period`, s) or longer than [`MAX_DURATION_S`]; a trace
    /// stride of 0; a non-finite or negative time after a fall; a push or the faults of
    /// a fault scenario due at or after the end, which would silently never happen.
    pub fn validate(&self, period: f64) -> Result<(), RunError> {
        let bad = |flag: &'static str, value: f64, reason: String| {
            Err(RunError::InvalidOption {
                flag,
                value: value.to_string(),
                reason,
            })
        };
        let d = self.duration;
        if !(d.is_finite() && d >= period && d <= MAX_DURATION_S) {
            return bad(
                "--duration",
                d,
                format!("must be finite, at least one period ({period} s) and at most {MAX_DURATION_S} s"),
            );
        }
        if self.trace_every == 0 {
            return bad("--trace-every", 0.0, "must be at least 1".into());
        }
        if let Some(a) = self.stop_after_fall {
            if !(a.is_finite() && a >= 0.0) {
                return bad("--after-fall", a, "must be finite and >= 0 s".into());
            }
        }
        let p = &self.params;
        let never = |flag, t: f64, what: &str| {
            if t.is_finite() && t >= 0.0 && t < d {
                Ok(())
            } else {
                bad(
                    flag,
                    t,
                    format!("must be finite, >= 0 s and before the end of the run (--duration {d} s), or {what} would never happen"),
                )
            }
        };
        match self.scenario {
            Scenario::Stand => Ok(()),
            Scenario::Push => never("--push-time", p.push_time, "the push"),
            Scenario::SensorFault | Scenario::ServoFault => {
                never("--fault-time", p.fault_time, "the faults")
            }
            Scenario::BusBurst => {
                never("--fault-time", p.fault_time, "the bursts")?;
                let (len, per) = (p.burst_length, p.burst_period);
                if !(len.is_finite() && len > 0.0) {
                    return bad(
                        "--burst-length-ms",
                        len * 1e3,
                        "must be finite and > 0".into(),
                    );
                }
                // A burst as long as its period is total loss for ever, not a burst.
                if !(per.is_finite() && per > len) {
                    return bad(
                        "--burst-period-ms",
                        per * 1e3,
                        format!(
                            "must be finite and longer than --burst-length-ms ({} ms)",
                            len * 1e3
                        ),
                    );
                }
                Ok(())
            }
            Scenario::Walk | Scenario::WalkSpeeds | Scenario::WalkPush => {
                let (lo, hi) = (
                    biped_firmware::walk::min_speed_mps(),
                    biped_firmware::walk::max_speed_mps(),
                );
                let v = p.speed_mps;
                if self.scenario != Scenario::WalkSpeeds && !(v >= lo && v <= hi) {
                    return bad(
                        "--speed-mps",
                        f64::from(v),
                        format!("must be within the firmware's gait library, {lo} ..= {hi} m/s"),
                    );
                }
                if self.scenario == Scenario::WalkPush {
                    if !(p.push_time.is_finite() && p.push_time >= WALK_START_S) {
                        return bad(
                            "--push-time",
                            p.push_time,
                            format!("must be at or after the start of walking ({WALK_START_S} s)"),
                        );
                    }
                    if !(p.push_every.is_finite() && p.push_every > 0.0) {
                        return bad(
                            "--push-every-s",
                            p.push_every,
                            "must be finite and > 0".into(),
                        );
                    }
                    if p.push_count == 0 {
                        return bad("--push-count", 0.0, "must be at least 1".into());
                    }
                }
                if self.scenario == Scenario::WalkSpeeds
                    && !(p.speed_hold.is_finite() && p.speed_hold > 0.0)
                {
                    return bad(
                        "--speed-hold-s",
                        p.speed_hold,
                        "must be finite and > 0".into(),
                    );
                }
                let last = self.scenario.last_event(p).unwrap_or(WALK_START_S);
                if last.partial_cmp(&d) != Some(std::cmp::Ordering::Less) {
                    let what = match self.scenario {
                        Scenario::Walk => format!("walking starts at {WALK_START_S} s"),
                        Scenario::WalkSpeeds => format!(
                            "the speed profile's last change is at {last} s ({WALK_START_S} s + 3 x --speed-hold-s)"
                        ),
                        _ => format!(
                            "the last push can come as late as {last} s (--push-time + (--push-count - 1) x --push-every-s + half of --push-every-s)"
                        ),
                    };
                    return bad("--duration", d, format!("must be longer: {what}"));
                }
                Ok(())
            }
        }
    }
}

/// Periods between updates of the progress bar: ten a second of simulated time, cheap
/// against the periods themselves.
const PROGRESS_EVERY_PERIODS: u64 = 100;

/// Why a run failed. None of these leaves a summary: the output folder keeps the
/// previous run's files.
#[derive(Debug)]
pub enum RunError {
    /// An option out of range.
    InvalidOption {
        /// The flag.
        flag: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        reason: String,
    },
    /// The world could not be built from its configuration.
    World(ModelError),
    /// The plant failed during the run (e.g. its state became non-finite).
    Plant {
        /// Simulated time of the failing period (s).
        time: f64,
        /// What failed.
        error: ModelError,
    },
    /// Reading or writing the output folder.
    Io(PathError),
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::InvalidOption {
                flag,
                value,
                reason,
            } => write!(f, "invalid value '{value}' for '{flag}': {reason}"),
            RunError::World(e) => write!(f, "world configuration: {e}"),
            RunError::Plant { time, error } => write!(
                f,
                "plant error at t = {time:.3} s: {error}; the run has no result"
            ),
            RunError::Io(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RunError {}

impl From<PathError> for RunError {
    fn from(e: PathError) -> Self {
        RunError::Io(e)
    }
}

/// Root-mean-square estimation errors.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct EstimatorErrors {
    /// Periods compared.
    pub samples: u64,
    /// Torso angle (rad).
    pub alpha: f64,
    /// Torso rate (rad/s).
    pub alpha_rate: f64,
    /// Joint angles, all four (rad).
    pub joint_angle: f64,
    /// Joint velocities, all four (rad/s).
    pub joint_velocity: f64,
    /// Torso height (m).
    pub y0: f64,
    /// Torso horizontal position, after removing the mean offset (the estimator's x
    /// origin is arbitrary) (m).
    pub x0: f64,
    /// Torso velocity, both components (m/s).
    pub torso_velocity: f64,
}

#[derive(Debug, Default)]
struct ErrorAccumulator {
    n: u64,
    sums: [f64; 6],
    x0: RunningStats,
}

impl ErrorAccumulator {
    fn add(&mut self, truth: &State, est: &State) {
        let d = |i: usize| f64::from(est.q[i] - truth.q[i]);
        let dv = |i: usize| f64::from(est.qd[i] - truth.qd[i]);
        self.n += 1;
        self.sums[0] += d(idx::ALPHA).powi(2);
        self.sums[1] += dv(idx::ALPHA).powi(2);
        let joints = [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R];
        self.sums[2] += joints.iter().map(|&i| d(i).powi(2)).sum::<f64>() / 4.0;
        self.sums[3] += joints.iter().map(|&i| dv(i).powi(2)).sum::<f64>() / 4.0;
        self.sums[4] += d(idx::Y0).powi(2);
        self.sums[5] += (dv(idx::X0).powi(2) + dv(idx::Y0).powi(2)) / 2.0;
        self.x0.add(d(idx::X0));
    }

    fn finish(&self) -> EstimatorErrors {
        if self.n == 0 {
            return EstimatorErrors::default();
        }
        let n = self.n as f64;
        let r = |i: usize| (self.sums[i] / n).sqrt();
        let x0 = self.x0.std_dev();
        EstimatorErrors {
            samples: self.n,
            alpha: r(0),
            alpha_rate: r(1),
            joint_angle: r(2),
            joint_velocity: r(3),
            y0: r(4),
            x0,
            torso_velocity: r(5),
        }
    }
}

/// The outcome of a run.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scenario.
    pub scenario: Scenario,
    /// Scenario parameters.
    pub params: ScenarioParams,
    /// Seed.
    pub seed: u64,
    /// Simulated time (s).
    pub sim_time: f64,
    /// Wall time of the loop (s).
    pub wall_time: f64,
    /// Simulated seconds per wall second.
    pub speed_x_realtime: f64,
    /// CPU time of the loop's thread (s): the loop runs on one core.
    pub cpu_time: f64,
    /// Simulated seconds per CPU second of that one core (what the host's other load
    /// does not distort).
    pub speed_x_realtime_cpu: f64,
    /// Rows in the trace.
    pub trace_rows: u64,
    /// Whether the robot stayed up for the whole run.
    pub stood: bool,
    /// When it fell (s), if it did.
    pub fell_at: Option<f64>,
    /// Largest torso tilt (rad).
    pub max_tilt_rad: f64,
    /// Largest torso tilt (deg).
    pub max_tilt_deg: f64,
    /// Lowest hip height above the ground (m).
    pub min_hip_height: f64,
    /// Largest horizontal excursion of the torso from its start (m).
    pub max_torso_excursion: f64,
    /// Estimator RMS errors while the controller was standing and the robot up.
    pub estimator_rms: EstimatorErrors,
    /// The controller's last status.
    pub controller: ControllerStatus,
    /// Controller counters, as it reports them.
    pub controller_counters: serde_json::Value,
    /// Mean bus load (fraction).
    pub bus_load: f64,
    /// Busiest 1 ms window (fraction).
    pub bus_peak_load: f64,
    /// Frames lost on the bus (injected).
    pub frames_lost: u64,
    /// World counters.
    pub world: WorldStats,
    /// Longest host time of one controller tick (µs); 0 from [`simulate`], which does
    /// not time the ticks.
    pub max_controller_tick_us: f64,
    /// Output files.
    pub files: Vec<String>,
    /// Gait metrics of a walking scenario, from the plant's truth.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gait: Option<GaitSummary>,
}

impl Summary {
    /// The short human text.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let verdict = match self.fell_at {
            None => "STOOD".to_string(),
            Some(t) => format!("FELL at {t:.3} s (run stopped at {:.3} s)", self.sim_time),
        };
        s.push_str(&format!(
            "scenario {} ({:.1} s, seed {}): {}\n",
            self.scenario.name(),
            self.sim_time,
            self.seed,
            verdict
        ));
        if self.scenario == Scenario::Push {
            s.push_str(&format!(
                "  push {:.1} N s {} at {:.2} s\n",
                self.params.push_ns.abs(),
                if self.params.push_ns < 0.0 {
                    "backward"
                } else {
                    "forward"
                },
                self.params.push_time
            ));
        }
        s.push_str(&format!(
            "  largest torso tilt {:.2} deg, lowest hip {:.3} m, torso excursion {:.3} m\n",
            self.max_tilt_deg, self.min_hip_height, self.max_torso_excursion
        ));
        // How hard each point hit the ground: the measure of a fall (and of a descent).
        let impacts = &self.world.plant.impacts;
        if impacts.iter().any(|i| i.touchdowns > 0) {
            s.push_str("  peak impact speed (m/s, touchdowns):");
            for (name, i) in crate::plant::CONTACT_POINT_NAMES.iter().zip(impacts) {
                s.push_str(&format!(" {name} {:.2} ({})", i.max_speed, i.touchdowns));
            }
            s.push('\n');
        }
        let e = &self.estimator_rms;
        s.push_str(&format!(
            "  estimator RMS: alpha {:.2e} rad, alpha' {:.2e} rad/s, joints {:.2e} rad / {:.2e} rad/s, y0 {:.2e} m, torso vel {:.2e} m/s ({} samples)\n",
            e.alpha, e.alpha_rate, e.joint_angle, e.joint_velocity, e.y0, e.torso_velocity, e.samples
        ));
        let c = &self.controller;
        s.push_str(&format!(
            "  controller: mode {:?}, fault {}, overruns {}, missed periods {}, max tick {:.1} us (host)\n",
            c.mode,
            c.fault
                .as_ref()
                .map(|f| format!("{:?} at {:.3} s", f.reason, f.time))
                .unwrap_or_else(|| "none".into()),
            c.overruns,
            c.missed_periods,
            self.max_controller_tick_us
        ));
        if c.safe_action.is_some() || c.predicted_samples > 0 {
            s.push_str(&format!(
                "  stopping: {}, limp {}; samples predicted (ridden through) {}\n",
                c.safe_action
                    .map(|a| format!("{a:?}"))
                    .unwrap_or_else(|| "not stopping".into()),
                c.limp_at
                    .map(|t| format!("at {t:.3} s"))
                    .unwrap_or_else(|| "never".into()),
                c.predicted_samples
            ));
        }
        s.push_str(&format!(
            "  bus: load {:.1} % mean, {:.1} % peak (1 ms), {} frames, {} lost, {} corrupted, {} invalid\n",
            100.0 * self.bus_load,
            100.0 * self.bus_peak_load,
            self.world.bus.frames,
            self.frames_lost,
            self.world.bus.corrupted,
            self.world.invalid_frames.total()
        ));
        if let Some(g) = &self.gait {
            s.push_str(&g.text());
        }
        s.push_str(&format!(
            "  speed: {:.1} s simulated in {:.3} s wall, {:.3} s CPU on one core = {}x real time (wall), {}x (CPU)\n",
            self.sim_time,
            self.wall_time,
            self.cpu_time,
            speed_ratio(self.speed_x_realtime),
            speed_ratio(self.speed_x_realtime_cpu)
        ));
        s
    }
}

/// A real-time ratio with the digits it needs: whole numbers from 10 up, else three
/// significant digits (a run paced by a slow client or QEMU at 0.11x printed as "0x").
fn speed_ratio(x: f64) -> String {
    if !x.is_finite() || x >= 10.0 {
        format!("{x:.0}")
    } else if x >= 1.0 {
        format!("{x:.2}")
    } else {
        format!("{x:.3}")
    }
}

/// CPU time of the calling thread (s).
pub fn thread_cpu_time() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

/// Hip height above the ground and whether anything but a foot is below it.
fn posture(world: &World) -> (f32, bool) {
    let k = world.plant().kinematics();
    let g = world.plant().config().ground.ground_height;
    let body_down = [
        k.torso.pos.y,
        k.hip.pos.y,
        k.left.knee.pos.y,
        k.right.knee.pos.y,
    ]
    .iter()
    .any(|&y| y < g);
    (k.hip.pos.y - g, body_down)
}

/// What the period loop measured.
struct LoopOutcome {
    errors: ErrorAccumulator,
    max_tilt: f64,
    min_hip: f64,
    max_exc: f64,
    fell_at: Option<f64>,
    max_tick_us: f64,
    wall: f64,
    cpu: f64,
}

/// Runs the periods of a closed loop, handing every period's row to `trace` and to
/// `plot` when there is one (a sweep's run has neither: it needs only the verdict).
/// `time_ticks`: read the host clock around every controller tick for
/// `max_controller_tick_us` (two clock reads a period, about 1 % of a sweep's run, which
/// does not report it).
fn closed_loop(
    world: &mut World,
    controller: &mut dyn Controller,
    opts: &RunOptions,
    time_ticks: bool,
    mut trace: impl FnMut(u64, &TraceRow) -> Result<(), RunError>,
    mut plot_rows: Option<&mut PlotBuffer>,
    mut gait: Option<GaitSink<'_>>,
) -> Result<LoopOutcome, RunError> {
    let plan = world.config().host.clone();
    let period_ns = world.config().period_ns.max(1);
    let ticks = (ns_from_secs(opts.duration) + period_ns / 2) / period_ns;
    let bar = if opts.progress && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let b = indicatif::ProgressBar::new(ticks);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} ms sim ({per_sec}) {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };

    let x_start = f64::from(world.plant().state().q[idx::X0]);
    if let Some(p) = plot_rows.as_deref_mut() {
        for push in &world.config().pushes {
            p.mark_event(secs_from_ns(push.time_ns));
        }
    }
    let mut errors = ErrorAccumulator::default();
    let mut max_tilt = 0.0f64;
    let mut min_hip = f64::INFINITY;
    let mut max_exc = 0.0f64;
    let mut fell_at: Option<f64> = None;
    let mut max_tick_us = 0.0f64;
    let mut last_mode = None;
    let start = Instant::now();
    let cpu_start = thread_cpu_time();
    let plant_error = |time| move |error| RunError::Plant { time, error };
    for k in 0..ticks {
        if let (Some(f), Some(after)) = (fell_at, opts.stop_after_fall) {
            if world.time() >= f + after {
                break;
            }
        }
        world.begin_period().map_err(plant_error(world.time()))?;
        if time_ticks {
            let t0 = Instant::now();
            controller.tick(world.controller_time_us());
            let dt = t0.elapsed().as_secs_f64() * 1e6;
            if dt > max_tick_us {
                max_tick_us = dt;
            }
        } else {
            controller.tick(world.controller_time_us());
        }
        let estimate = controller.estimate();
        let mode = controller.mode();
        world.end_period().map_err(plant_error(world.time()))?;
        // Nobody listens to the bus's deliveries in a run: drop them, or they pile up.
        drop(world.drain_outbox());
        let rec = *world.record();
        let tilt = f64::from(rec.state.q[idx::ALPHA].abs());
        max_tilt = max_tilt.max(tilt);
        let (hip, body_down) = posture(world);
        min_hip = min_hip.min(f64::from(hip));
        max_exc = max_exc.max((f64::from(rec.state.q[idx::X0]) - x_start).abs());
        let down = tilt > f64::from(FALL_TILT_RAD) || hip < FALL_HIP_HEIGHT_M || body_down;
        if down && fell_at.is_none() {
            fell_at = Some(rec.time());
            if let Some(p) = plot_rows.as_deref_mut() {
                p.mark_event(rec.time());
            }
        }
        if last_mode != Some(mode) {
            // A fault latches with a mode change: only then is the status worth asking.
            if last_mode.is_some() {
                if let (Some(fault), Some(p)) =
                    (controller.status().fault, plot_rows.as_deref_mut())
                {
                    p.mark_event(fault.time);
                }
            }
            last_mode = Some(mode);
        }
        // Compare while the controller is standing and the robot is up.
        if let (Some(e), None, Mode::Stand) = (&estimate, fell_at, mode) {
            errors.add(&rec.state, e);
        }
        let row = TraceRow {
            record: rec,
            estimate,
            mode,
        };
        trace(k, &row)?;
        if let Some(p) = plot_rows.as_deref_mut() {
            p.push(row);
        }
        if let (Some((meter, steps)), Some(plan)) = (gait.as_mut(), plan.as_ref()) {
            if mode == Mode::Walk && meter.walk_entered_at.is_none() {
                meter.walk_entered_at = Some(rec.time());
            }
            if let Some((n, last)) = controller.walk_progress() {
                meter.firmware_steps = meter.firmware_steps.max(n);
                if let Some(l) = last {
                    meter.firmware_last_step = Some(l.map(f64::from));
                }
            }
            if fell_at.is_none() {
                if let Some(e) = controller.walk_tracking_error(&rec.state) {
                    meter.add_tracking(e);
                }
            }
            let kin = world
                .plant()
                .model()
                .kinematics(&rec.state)
                .map_err(plant_error(rec.time()))?;
            let input = PeriodInput {
                record: &rec,
                kinematics: &kin,
                period: secs_from_ns(period_ns),
                command: plan.walk_speed_at(rec.time_ns),
                up: fell_at.is_none(),
            };
            if let Some(step) = meter.add(&input) {
                steps(&step)?;
            }
        }
        if let Some(b) = &bar {
            if k % PROGRESS_EVERY_PERIODS == 0 {
                b.set_position(k);
            }
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let cpu = thread_cpu_time() - cpu_start;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(LoopOutcome {
        errors,
        max_tilt,
        min_hip,
        max_exc,
        fell_at,
        max_tick_us,
        wall,
        cpu,
    })
}

/// The gait meter of a walking run and where its finished steps go.
type GaitSink<'a> = (
    &'a mut GaitMeter,
    &'a mut dyn FnMut(&StepRow) -> Result<(), RunError>,
);

/// The summary of a finished loop.
fn summarize(
    world: &World,
    controller: &dyn Controller,
    opts: &RunOptions,
    o: &LoopOutcome,
    trace_rows: u64,
    files: Vec<String>,
) -> Summary {
    let sim_time = world.time();
    let stats = world.stats();
    Summary {
        scenario: opts.scenario,
        params: opts.params,
        seed: world.config().seed,
        sim_time,
        wall_time: o.wall,
        speed_x_realtime: if o.wall > 0.0 { sim_time / o.wall } else { 0.0 },
        cpu_time: o.cpu,
        speed_x_realtime_cpu: if o.cpu > 0.0 { sim_time / o.cpu } else { 0.0 },
        trace_rows,
        stood: o.fell_at.is_none(),
        fell_at: o.fell_at,
        max_tilt_rad: o.max_tilt,
        max_tilt_deg: o.max_tilt.to_degrees(),
        min_hip_height: o.min_hip,
        max_torso_excursion: o.max_exc,
        estimator_rms: o.errors.finish(),
        controller: controller.status(),
        controller_counters: controller.counters(),
        bus_load: world.bus().mean_load(world.time_ns()),
        bus_peak_load: stats.bus.peak_load,
        frames_lost: stats.bus.lost,
        world: stats,
        max_controller_tick_us: o.max_tick_us,
        files,
        gait: None,
    }
}

/// Runs a closed loop like [`run`] and returns its summary alone: no trace, no plot, no
/// files (`trace_rows` 0, `files` empty), and the controller's ticks are not timed
/// (`max_controller_tick_us` 0). What a sweep's runs use.
pub fn simulate(
    world_cfg: WorldConfig,
    opts: &RunOptions,
    mut controller: Box<dyn Controller>,
) -> Result<Summary, RunError> {
    opts.validate(secs_from_ns(world_cfg.period_ns))?;
    let mut world = World::new(world_cfg).map_err(RunError::World)?;
    controller.attach(&mut world);
    let outcome = closed_loop(
        &mut world,
        controller.as_mut(),
        opts,
        false,
        |_, _| Ok(()),
        None,
        None,
    )?;
    Ok(summarize(
        &world,
        controller.as_ref(),
        opts,
        &outcome,
        0,
        Vec::new(),
    ))
}

fn step_err(
    path: &std::path::Path,
    tmp: &std::path::Path,
    action: &'static str,
    e: io::Error,
) -> RunError {
    RunError::Io(PathError {
        for_file: Some(path.to_path_buf()),
        ..PathError::new(action, tmp, e)
    })
}

/// The section of the stride map: mid-swing crossing `settle_steps + 4` (at least the
/// 6th), past the first steps' transient.
fn stride_section(settle_steps: u32) -> u32 {
    settle_steps.max(2) + 4
}

/// A walking run's gait summary (with the stride map, if asked for) and its figures,
/// staged in `out` (their paths appended to `files`).
#[allow(clippy::too_many_arguments)]
fn walk_outputs(
    out: &mut OutputDir,
    files: &mut Vec<PathBuf>,
    meter: &GaitMeter,
    cfg: &WorldConfig,
    opts: &RunOptions,
    outcome: &LoopOutcome,
    friction: f32,
    motion_refused: u32,
    title: &str,
) -> Result<GaitSummary, RunError> {
    let mut g = meter.summary(outcome.fell_at.is_some(), friction);
    g.motion_commands_refused = motion_refused;
    g.walk_commanded_at = cfg
        .host
        .as_ref()
        .and_then(|p| p.walk_start_ns())
        .map(secs_from_ns);
    let section = stride_section(opts.params.settle_steps);
    if !opts.params.stride_map {
        g.stride_map_note =
            Some("not asked for (--no-stride-map, or not the in-process firmware)".into());
    } else if meter.midswings < section + 2 {
        g.stride_map_note = Some(format!(
            "the run walked through {} mid-swing crossings; the section is crossing {section} and a stride two more",
            meter.midswings
        ));
    } else {
        match gait::stride_map(cfg, biped_firmware::Config::DEFAULT, section) {
            // The re-runs stand for this run only if they reach its section when it did.
            Ok(m) => match meter.crossing_times.get(section as usize - 1) {
                Some(&t) if (t - m.section_time).abs() < 1e-9 => g.stride_map = Some(m),
                t => {
                    g.stride_map_note = Some(format!(
                        "the re-run reached the section at {:.4} s, the run at {t:?} s: not deterministic",
                        m.section_time
                    ))
                }
            },
            Err(e) => g.stride_map_note = Some(e),
        }
    }
    let rows = meter.rows.items();
    let strip: Vec<_> = meter.strip.iter().copied().collect();
    let figures: [(&'static str, String); 5] = [
        (
            "gait-strip.svg",
            gait::plots::strip_svg(&strip, &format!("{title}: the last steps")),
        ),
        (
            "gait-phase.svg",
            gait::plots::phase_svg(meter.phase.items(), &format!("{title}: phase portrait")),
        ),
        (
            "gait-steps.svg",
            gait::plots::steps_svg(rows, &format!("{title}: per step")),
        ),
        (
            "gait-torques.svg",
            gait::plots::torques_svg(
                rows,
                g.torque_limit,
                &format!("{title}: torques against the limit"),
            ),
        ),
        (
            "walk.html",
            gait::plots::walk_html(meter.frames.items(), title, &g.text()),
        ),
    ];
    for (name, body) in figures {
        out.write(name, body.as_bytes())?;
        files.push(out.path(name));
    }
    Ok(g)
}

/// Runs a closed loop and writes `trace.csv`, `summary.json` and `plot.svg` into the
/// output folder, replacing a previous run's only when this one has succeeded.
pub fn run(
    world_cfg: WorldConfig,
    opts: &RunOptions,
    mut controller: Box<dyn Controller>,
) -> Result<Summary, RunError> {
    opts.validate(secs_from_ns(world_cfg.period_ns))?;
    let seed = world_cfg.seed;
    let walking = opts.scenario.walks() && world_cfg.host.is_some();
    // Kept for the stride map's re-runs from time 0.
    let replay_cfg = walking.then(|| world_cfg.clone());
    let mut world = World::new(world_cfg).map_err(RunError::World)?;
    controller.attach(&mut world);
    let mut out = OutputDir::open(&opts.out)?;
    let trace_path = out.path("trace.csv");
    let (file, trace_tmp) = out.create("trace.csv")?;
    let trace_err = |action, e| PathError {
        for_file: Some(trace_path.clone()),
        ..PathError::new(action, &trace_tmp, e)
    };
    let mut csv = TraceWriter::new(file).map_err(|e| trace_err("writing", e))?;

    let mut plot_rows = PlotBuffer::default();
    let mut meter = GaitMeter::new(
        &world.plant().config().params,
        world.plant().config().ground.ground_height,
        opts.params.settle_steps,
    )
    .with_pushes(
        world
            .config()
            .pushes
            .iter()
            .map(|p| (secs_from_ns(p.time_ns), f64::from(p.impulse[0]))),
    );
    let mut steps_out = None;
    if walking {
        let path = out.path("steps.csv");
        let (file, tmp) = out.create("steps.csv")?;
        let mut w = io::BufWriter::new(file);
        io::Write::write_all(&mut w, format!("{}\n", StepRow::CSV_HEADER).as_bytes())
            .map_err(|e| step_err(&path, &tmp, "writing", e))?;
        steps_out = Some((w, path, tmp));
    }
    let mut write_step = |row: &StepRow| -> Result<(), RunError> {
        if let Some((w, path, tmp)) = steps_out.as_mut() {
            io::Write::write_all(w, format!("{}\n", row.csv()).as_bytes())
                .map_err(|e| step_err(path, tmp, "writing", e))?;
        }
        Ok(())
    };
    let outcome = closed_loop(
        &mut world,
        controller.as_mut(),
        opts,
        true,
        |k, row| {
            if k % opts.trace_every == 0 {
                csv.write_row(row).map_err(|e| trace_err("writing", e))?;
            }
            Ok(())
        },
        Some(&mut plot_rows),
        walking.then_some((
            &mut meter,
            &mut write_step as &mut dyn FnMut(&StepRow) -> Result<(), RunError>,
        )),
    )?;
    let trace_rows = csv.rows();
    let file = csv.finish().map_err(|e| trace_err("writing", e))?;
    file.sync_all().map_err(|e| trace_err("syncing", e))?;
    drop(file);
    let mut gait_files = Vec::new();
    if let Some((w, path, tmp)) = steps_out {
        let file = w
            .into_inner()
            .map_err(|e| step_err(&path, &tmp, "writing", e.into_error()))?;
        file.sync_all()
            .map_err(|e| step_err(&path, &tmp, "syncing", e))?;
        gait_files.push(path);
    }

    let sim_time = world.time();
    let title = format!(
        "biped-sim run: {} ({:.1} s, seed {})",
        opts.scenario.name(),
        sim_time,
        seed
    );
    let mut events: Vec<(f64, String)> = world
        .config()
        .pushes
        .iter()
        .filter(|p| p.time_ns < world.time_ns())
        .map(|p| {
            (
                secs_from_ns(p.time_ns),
                format!("push {:.1} N s", p.impulse[0]),
            )
        })
        .collect();
    if let Some(f) = outcome.fell_at {
        events.push((f, "fell".into()));
    }
    if let Some(fault) = controller.status().fault {
        events.push((fault.time, format!("{:?}", fault.reason)));
    }
    let svg = plot::render(
        &plot_rows.series(),
        &plot_rows.snapshot_rows(),
        world.plant().model(),
        &title,
        &events,
    );
    drop(plot_rows);
    let plot_path = out.path("plot.svg");
    out.write("plot.svg", svg.as_bytes())?;
    let gait_summary = match replay_cfg {
        Some(cfg) => Some(walk_outputs(
            &mut out,
            &mut gait_files,
            &meter,
            &cfg,
            opts,
            &outcome,
            world.plant().config().ground.friction,
            controller.motion_commands_refused().unwrap_or(0),
            &title,
        )?),
        None => None,
    };
    let summary_path = out.path("summary.json");
    let files = [&trace_path, &summary_path, &plot_path]
        .into_iter()
        .chain(gait_files.iter())
        .map(|p| p.display().to_string())
        .collect();
    let mut summary = summarize(
        &world,
        controller.as_ref(),
        opts,
        &outcome,
        trace_rows,
        files,
    );
    summary.gait = gait_summary;
    let json = serde_json::to_string_pretty(&summary).map_err(|e| {
        RunError::Io(PathError::new(
            "encoding",
            &summary_path,
            io::Error::other(e),
        ))
    })?;
    // The summary goes last: it is the mark that the folder holds a whole run.
    out.write("summary.json", (json + "\n").as_bytes())?;
    out.commit()?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_speed_ratio_below_one_keeps_its_digits() {
        assert_eq!(speed_ratio(0.111), "0.111");
        assert_eq!(speed_ratio(0.0004), "0.000");
        assert_eq!(speed_ratio(1.5), "1.50");
        assert_eq!(speed_ratio(167.4), "167");
        assert_eq!(speed_ratio(f64::INFINITY), "inf");
    }

    fn opts(duration: f64, scenario: Scenario) -> RunOptions {
        RunOptions {
            duration,
            out: PathBuf::from("unused"),
            trace_every: 1,
            progress: false,
            stop_after_fall: Some(1.0),
            scenario,
            params: ScenarioParams::default(),
        }
    }

    #[test]
    fn options_out_of_range_are_refused_by_flag() {
        for (o, flag) in [
            (opts(f64::INFINITY, Scenario::Stand), "--duration"),
            (opts(f64::NAN, Scenario::Stand), "--duration"),
            (opts(0.0, Scenario::Stand), "--duration"),
            (opts(1e300, Scenario::Stand), "--duration"),
            (opts(1.0, Scenario::Push), "--push-time"),
            (opts(2.0, Scenario::ServoFault), "--fault-time"),
            (
                RunOptions {
                    trace_every: 0,
                    ..opts(3.0, Scenario::Push)
                },
                "--trace-every",
            ),
            (
                RunOptions {
                    stop_after_fall: Some(f64::NAN),
                    ..opts(3.0, Scenario::Push)
                },
                "--after-fall",
            ),
        ] {
            let e = o.validate(1e-3).unwrap_err();
            assert!(e.to_string().contains(&format!("for '{flag}'")), "{e}");
        }
        opts(3.0, Scenario::Push).validate(1e-3).unwrap();
        opts(1e-3, Scenario::Stand).validate(1e-3).unwrap();
    }
}
