//! `biped-sim`: the biped host simulator.

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use biped_host_sim::bus::BusConfig;
use biped_host_sim::controller::Controller;
use biped_host_sim::devices::{ImuConfig, ServoConfig};
use biped_host_sim::firmware::FirmwareController;
use biped_host_sim::run::{run, RunError, RunOptions, MAX_DURATION_S};
use biped_host_sim::scenario::{Scenario, ScenarioParams};
use biped_host_sim::serve::{serve, Pace, ServeOptions};
use biped_host_sim::slcan::{self, PilReport, SlcanConfig, SlcanController, SlcanEndpoint};
use biped_host_sim::socketcand::ServerConfig;
use biped_host_sim::sweep::spec::{Shard, SweepFlags, SweepSpec};
use biped_host_sim::sweep::{merge, run_sweep, SweepError};
use biped_host_sim::time::ns_from_secs;
use biped_host_sim::world::WorldConfig;
use clap::{value_parser, Args, Parser, Subcommand};

/// The largest push accepted (N s either way): 1.5 m/s for the whole 32 kg robot, far
/// beyond the ~8 N s it survives; a bound so the plant is never handed an absurd one.
const MAX_PUSH_NS: f64 = 50.0;
/// The longest `serve` (s): about 30 years.
const MAX_SERVE_S: f64 = 1e9;
/// The fastest and slowest pace of `serve` but 0 (multiples of real time).
const SPEED_RANGE: (f64, f64) = (1e-3, 1e3);
/// The longest client queue (frames): 32 MiB a client.
const MAX_QUEUE: usize = 1 << 20;

/// The lower end of an accepted range.
#[derive(Clone, Copy)]
enum Min {
    /// The value may equal it.
    Closed(f64),
    /// The value must exceed it.
    Open(f64),
}

/// A parser for a finite real number in `min ..= max` (`unit` for the messages), which
/// clap reports as "invalid value 'nan' for `--flag <V>`: must be finite and ...".
fn real(min: Min, max: f64, unit: &'static str) -> impl Fn(&str) -> Result<f64, String> + Clone {
    move |s: &str| {
        let range = match min {
            Min::Closed(lo) => format!("between {lo} and {max}"),
            Min::Open(lo) => format!("> {lo} and <= {max}"),
        };
        let range = if unit.is_empty() {
            range
        } else {
            format!("{range} {unit}")
        };
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("not a number: must be finite and {range}"))?;
        let above = match min {
            Min::Closed(lo) => v >= lo,
            Min::Open(lo) => v > lo,
        };
        if v.is_finite() && above && v <= max {
            Ok(v)
        } else {
            Err(format!("must be finite and {range}"))
        }
    }
}

/// `--speed`: 0 (as fast as possible) or a finite factor in [`SPEED_RANGE`].
fn speed_factor(s: &str) -> Result<f64, String> {
    let (lo, hi) = SPEED_RANGE;
    let why = || format!("must be 0 (as fast as possible) or finite and between {lo} and {hi}");
    let v: f64 = s.trim().parse().map_err(|_| why())?;
    if v == 0.0 || (v.is_finite() && (lo..=hi).contains(&v)) {
        Ok(v)
    } else {
        Err(why())
    }
}

/// `--queue`: 1 ..= [`MAX_QUEUE`] frames.
fn queue_length(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=MAX_QUEUE).contains(&n) => Ok(n),
        _ => Err(format!(
            "must be a whole number of frames between 1 and {MAX_QUEUE}"
        )),
    }
}

#[derive(Parser)]
#[command(
    name = "biped-sim",
    version,
    about = "Biped host simulator: plant, mock CAN devices, firmware in the loop, socketcand server"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Firmware (in-process, through its CAN HAL) and plant in closed loop, as fast as
    /// possible; writes a CSV trace, summary.json and plot.svg.
    Run(RunArgs),
    /// The plant and the mock devices on a socketcand server for an external controller
    /// (python-can's `socketcand` interface), optionally with the firmware in the loop.
    Serve(ServeArgs),
    /// Many runs over a grid or random sample of scenario parameters and seeds, on every
    /// core: runs.csv (one row per run), summary.json (survival) and map.svg (survival
    /// over push time and magnitude); `--shard K/N` for one slice, `sweep merge` to join.
    Sweep(SweepArgs),
}

/// Options of the simulated world.
#[derive(Args, Clone)]
struct WorldArgs {
    /// What happens [default: push for `run`, stand for `serve`].
    #[arg(long, value_enum)]
    scenario: Option<Scenario>,
    /// Push magnitude (N s, at the torso; negative pushes backward), scenario `push`;
    /// at most 50 N s either way (1.5 m/s for the whole robot: far beyond any fall).
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true,
          value_parser = real(Min::Closed(-MAX_PUSH_NS), MAX_PUSH_NS, "N s"))]
    push_ns: f64,
    /// Push time (s): scenario `push` 2 s by default; `walk-push`'s first push, by default
    /// 3 s after walking starts (the walk has settled by then).
    #[arg(long, value_parser = real(Min::Closed(0.0), MAX_DURATION_S, "s"))]
    push_time: Option<f64>,
    /// When the fault scenarios' faults start (s).
    #[arg(long, default_value_t = 2.0, value_parser = real(Min::Closed(0.0), MAX_DURATION_S, "s"))]
    fault_time: f64,
    /// Scenario bus-burst: length of each burst of total frame loss (ms), 0.001 ..= 10000,
    /// shorter than --burst-period-ms.
    #[arg(long, default_value_t = 10.0, value_parser = real(Min::Closed(1e-3), 10_000.0, "ms"))]
    burst_length_ms: f64,
    /// Scenario bus-burst: from one burst's start to the next (ms), 0.001 ..= 60000.
    #[arg(long, default_value_t = 500.0, value_parser = real(Min::Closed(1e-3), 60_000.0, "ms"))]
    burst_period_ms: f64,
    /// Scenarios walk and walk-push: the walking speed the host tool commands (m/s),
    /// within the firmware's command range (0.3 ..= 1.2; the gait library goes on to 1.4
    /// for the speed regulation only).
    #[arg(long, default_value_t = 0.8, value_parser = real(Min::Closed(-10.0), 10.0, "m/s"))]
    speed_mps: f64,
    /// Scenario walk-speeds: how long each speed of 0.5, 0.8, 1.2, 0.3 m/s is held (s),
    /// 1 ..= 3600.
    #[arg(long, default_value_t = 8.0, value_parser = real(Min::Closed(1.0), 3600.0, "s"))]
    speed_hold_s: f64,
    /// Scenario walk-push: from one push to the next (s), 0.5 ..= 3600.
    #[arg(long, default_value_t = 4.0, value_parser = real(Min::Closed(0.5), 3600.0, "s"))]
    push_every_s: f64,
    /// Scenario walk-push: number of pushes, 1 ..= 10000.
    #[arg(long, default_value_t = 5, value_parser = value_parser!(u32).range(1..=10_000))]
    push_count: u32,
    /// Walking scenarios: steps after the start or a speed change left out of the
    /// speed-tracking error, 0 ..= 1000.
    #[arg(long, default_value_t = 5, value_parser = value_parser!(u32).range(0..=1000))]
    settle_steps: u32,
    /// Seed of every random source (noise, loss, corruption).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Integration sub-steps per 1 ms period (RK4), 1..=100.
    #[arg(long, default_value_t = 4, value_parser = value_parser!(u32).range(1..=100))]
    substeps: u32,
    /// Servo torque lag time constant (ms), 0 (none) ..= 1000.
    #[arg(long, default_value_t = 1.0, value_parser = real(Min::Closed(0.0), 1000.0, "ms"))]
    servo_tau_ms: f64,
    /// Servo command latency (control cycles), 0..=100.
    #[arg(long, default_value_t = 1, value_parser = value_parser!(u32).range(0..=100))]
    servo_latency: u32,
    /// Servo command timeout (ms): limp without a valid command for this long; at least
    /// one control period.
    #[arg(long, default_value_t = 10.0, value_parser = real(Min::Closed(1.0), 60_000.0, "ms"))]
    servo_timeout_ms: f64,
    /// Servo torque limit (N m), > 0 and at most 1000 (it may exceed what a `TorqueCommand`
    /// carries).
    #[arg(long, default_value_t = 100.0, value_parser = real(Min::Open(0.0), 1000.0, "N m"))]
    servo_torque_limit: f64,
    /// Scale of the IMU noise and bias (0 = ideal IMU, up to quantisation), at most 100.
    #[arg(long, default_value_t = 1.0, value_parser = real(Min::Closed(0.0), 100.0, ""))]
    imu_noise: f64,
    /// CAN bit rate (bit/s), CAN's 10 kbit/s ..= 1 Mbit/s.
    #[arg(long, default_value_t = 1_000_000,
          value_parser = value_parser!(u32).range(10_000..=1_000_000))]
    bitrate: u32,
    /// Probability of losing each frame on the bus, 0..=1.
    #[arg(long, default_value_t = 0.0, value_parser = real(Min::Closed(0.0), 1.0, ""))]
    bus_loss: f64,
    /// Probability of a flipped data bit in each frame, 0..=1.
    #[arg(long, default_value_t = 0.0, value_parser = real(Min::Closed(0.0), 1.0, ""))]
    bus_corruption: f64,
}

impl WorldArgs {
    fn config(&self, default: Scenario) -> (WorldConfig, ScenarioParams, Scenario) {
        let (mut cfg, params, scenario) = self.base_config(default);
        scenario.apply(&params, &mut cfg);
        (cfg, params, scenario)
    }

    /// The world before the scenario's events, its parameters and the scenario.
    fn base_config(&self, default: Scenario) -> (WorldConfig, ScenarioParams, Scenario) {
        let scenario = self.scenario.unwrap_or(default);
        let mut cfg = WorldConfig {
            seed: self.seed,
            substeps: self.substeps,
            servo: ServoConfig {
                time_constant: self.servo_tau_ms * 1e-3,
                latency_cycles: self.servo_latency,
                timeout_ns: ns_from_secs(self.servo_timeout_ms * 1e-3),
                torque_limit: self.servo_torque_limit as f32,
                ..ServoConfig::default()
            },
            bus: BusConfig {
                bitrate: self.bitrate,
                loss: self.bus_loss,
                corruption: self.bus_corruption,
                seed: self.seed,
            },
            ..WorldConfig::default()
        };
        let d = ImuConfig::default();
        let k = self.imu_noise;
        cfg.imu = ImuConfig {
            gyro_noise: d.gyro_noise * k,
            gyro_bias: d.gyro_bias * k,
            accel_noise: d.accel_noise * k,
            accel_bias: [d.accel_bias[0] * k, d.accel_bias[1] * k],
            ..d
        };
        let params = ScenarioParams {
            push_ns: self.push_ns as f32,
            push_time: self.push_time.unwrap_or(match scenario {
                Scenario::WalkPush => biped_host_sim::scenario::WALK_START_S + 3.0,
                _ => ScenarioParams::default().push_time,
            }),
            fault_time: self.fault_time,
            burst_length: self.burst_length_ms * 1e-3,
            burst_period: self.burst_period_ms * 1e-3,
            speed_mps: self.speed_mps as f32,
            speed_hold: self.speed_hold_s,
            push_every: self.push_every_s,
            push_count: self.push_count,
            settle_steps: self.settle_steps,
            stride_map: true,
        };
        (cfg, params, scenario)
    }
}

/// The SLCAN controller and the report it fills, shared for after the run.
type PilController = (SlcanController, Arc<Mutex<PilReport>>);

/// The SLCAN endpoint as the controller (processor-in-the-loop).
#[derive(Args, Clone)]
struct SlcanArgs {
    /// The controller is the peer of an SLCAN endpoint on this address, `tcp:PORT` or
    /// `tcp:HOST:PORT` (host 127.0.0.1; port 0 picks one, printed as `slcan listening
    /// on HOST:PORT`), in lockstep: e.g. QEMU with `-serial tcp:127.0.0.1:PORT`.
    #[arg(long, value_parser = slcan::parse_address)]
    slcan: Option<SocketAddr>,
    /// Share of the bus-frame lines sent on the SLCAN line that are garbled, 0..=1.
    #[arg(long, default_value_t = 0.0, requires = "slcan",
          value_parser = real(Min::Closed(0.0), 1.0, ""))]
    slcan_garbage: f64,
    /// Wall time a period waits for the SLCAN peer's reply before going on without it (ms).
    #[arg(long, default_value_t = 1000.0, requires = "slcan",
          value_parser = real(Min::Open(0.0), 600_000.0, "ms"))]
    slcan_timeout_ms: f64,
    /// Wall time the first period waits for the SLCAN peer to connect and open (s).
    #[arg(long, default_value_t = 120.0, requires = "slcan",
          value_parser = real(Min::Closed(0.0), 86_400.0, "s"))]
    slcan_wait: f64,
}

impl SlcanArgs {
    /// The endpoint bound and its controller, with the report shared for afterwards.
    fn controller(&self, seed: u64) -> Result<Option<PilController>, String> {
        let Some(bind) = self.slcan else {
            return Ok(None);
        };
        let endpoint = SlcanEndpoint::bind(SlcanConfig {
            bind,
            garbage: self.slcan_garbage,
            seed,
            reply_timeout: Duration::from_secs_f64(self.slcan_timeout_ms * 1e-3),
        })
        .map_err(|e| format!("slcan: {bind}: {e}"))?;
        let addr = endpoint.local_addr().map_err(|e| format!("slcan: {e}"))?;
        {
            use std::io::Write as _;
            let mut out = std::io::stdout().lock();
            let _ = writeln!(out, "slcan listening on {addr}");
            let _ = out.flush();
        }
        let report = Arc::new(Mutex::new(PilReport::default()));
        let c = SlcanController::new(
            endpoint,
            Duration::from_secs_f64(self.slcan_wait),
            report.clone(),
        );
        Ok(Some((c, report)))
    }
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    world: WorldArgs,
    #[command(flatten)]
    slcan: SlcanArgs,
    /// Simulated time (s), 0.001 ..= 86400.
    #[arg(long, default_value_t = 10.0, value_parser = real(Min::Closed(1e-3), MAX_DURATION_S, "s"))]
    duration: f64,
    /// Output directory.
    #[arg(long, default_value = "sim-out")]
    out: PathBuf,
    /// Write every n-th period to the CSV trace (n >= 1).
    #[arg(long, default_value_t = 1, value_parser = value_parser!(u64).range(1..))]
    trace_every: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Keep simulating this long after a fall (s).
    #[arg(long, default_value_t = 1.0, value_parser = real(Min::Closed(0.0), MAX_DURATION_S, "s"))]
    after_fall: f64,
    /// Walking scenarios: skip the stride-map eigenvalue (it re-simulates the run up to
    /// its Poincare section once per state coordinate).
    #[arg(long)]
    no_stride_map: bool,
    /// A payload on the plant's torso (kg, at the torso's centre of mass), 0 ..= 50: the
    /// firmware's model keeps the nominal masses (issue 9: +10 kg).
    #[arg(long, default_value_t = 0.0, value_parser = real(Min::Closed(0.0), MAX_PAYLOAD_KG, "kg"))]
    torso_payload_kg: f64,
    /// Scale of every segment mass of the plant (torso, thighs, shanks), 0.5 ..= 2; the
    /// firmware's model keeps the nominal masses (issue 9: 0.8 and 1.2).
    #[arg(long, default_value_t = 1.0, value_parser = real(Min::Closed(0.5), 2.0, ""))]
    segment_mass_scale: f64,
}

/// The largest torso payload `run` takes (kg): beyond the robot's own 32 kg nothing
/// stands.
const MAX_PAYLOAD_KG: f64 = 50.0;

impl RunArgs {
    /// The plant's masses as the mass flags make them (the firmware's stay nominal): the
    /// segments scaled, then the payload on the torso. Unchanged at the defaults.
    fn plant_masses(&self, cfg: &mut biped_host_sim::world::WorldConfig) {
        if self.segment_mass_scale == 1.0 && self.torso_payload_kg == 0.0 {
            return;
        }
        // The firmware's model keeps the nominal masses, in every firmware built from
        // `cfg` (the stride map's re-runs too).
        cfg.firmware_params = Some(cfg.plant.params);
        cfg.plant.params = cfg
            .plant
            .params
            .with_mass_error(self.segment_mass_scale as f32, self.torso_payload_kg as f32);
    }
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
struct SweepArgs {
    #[command(subcommand)]
    command: Option<SweepCommand>,
    #[command(flatten)]
    world: WorldArgs,
    /// A grid axis, NAME=LO:HI:POINTS (POINTS values from LO to HI, both included);
    /// repeatable, the first varying slowest. NAME: push-ns, push-time, fault-time,
    /// imu-noise, bus-loss, servo-tau-ms, torso-mass-error.
    #[arg(long, value_name = "NAME=LO:HI:POINTS")]
    grid: Vec<String>,
    /// A randomly sampled parameter, NAME=LO:HI (uniform); repeatable.
    #[arg(long, value_name = "NAME=LO:HI")]
    sample: Vec<String>,
    /// Random samples of the --sample parameters (at each grid point).
    #[arg(long, default_value_t = 1)]
    samples: u64,
    /// Seed of the random sampling.
    #[arg(long, default_value_t = 1)]
    sample_seed: u64,
    /// Seeds per parameter point: seed, seed + 1, ... (--seed is the first).
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Simulated time of each run (s), 0.001 ..= 86400.
    #[arg(long, default_value_t = 4.0, value_parser = real(Min::Closed(1e-3), MAX_DURATION_S, "s"))]
    duration: f64,
    /// Keep simulating this long after a fall (s).
    #[arg(long, default_value_t = 0.0, value_parser = real(Min::Closed(0.0), MAX_DURATION_S, "s"))]
    after_fall: f64,
    /// Worker threads, 1 ..= 1024 [default: every core].
    #[arg(long, value_parser = value_parser!(u32).range(1..=1024))]
    jobs: Option<u32>,
    /// Run only the slice K/N (runs i with i % N == K, K from 0); merge with `sweep merge`.
    #[arg(long, default_value = "0/1", allow_hyphen_values = true)]
    shard: String,
    /// Output directory.
    #[arg(long, default_value = "sweep-out")]
    out: PathBuf,
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Combines every shard's folder of one sweep into the table, summary and map one
    /// machine would write.
    Merge {
        /// Output directory.
        #[arg(long, default_value = "sweep-out")]
        out: PathBuf,
        /// The shards' output folders, in any order.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
    },
}

/// `biped-sim sweep` and `biped-sim sweep merge`.
fn sweep(a: SweepArgs) -> ExitCode {
    let usage = |e: SweepError| {
        eprintln!("biped-sim: {e}");
        match e {
            SweepError::Spec(_) => ExitCode::from(2),
            _ => ExitCode::FAILURE,
        }
    };
    if let Some(SweepCommand::Merge { out, shards }) = a.command {
        return match merge(&shards, &out) {
            Ok(stats) => {
                use std::io::Write as _;
                // A closed stdout (e.g. `| head`) is not an error of the merge.
                let _ = writeln!(
                    std::io::stdout().lock(),
                    "merged {} shards: {} runs, {} stood, {} fell, {} errors\n  output: {}",
                    shards.len(),
                    stats.runs,
                    stats.stood,
                    stats.fell,
                    stats.errors,
                    out.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => usage(e),
        };
    }
    let (base, params, scenario) = a.world.base_config(Scenario::Push);
    let flags = SweepFlags {
        scenario,
        base,
        params,
        duration: a.duration,
        after_fall: a.after_fall,
        grid: a.grid,
        sample: a.sample,
        samples: a.samples,
        sample_seed: a.sample_seed,
        seeds: a.seeds,
    };
    let spec = match SweepSpec::new(flags) {
        Ok(s) => s,
        Err(e) => return usage(e.into()),
    };
    let shard = match Shard::parse(&a.shard) {
        Ok(s) => s,
        Err(e) => return usage(e.into()),
    };
    let jobs = a.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
    match run_sweep(&spec, shard, jobs, &a.out) {
        Ok((stats, tp)) => {
            let survival = stats.survival_fraction.map_or_else(
                || "none finished".to_string(),
                |f| format!("{:.1} %", 100.0 * f),
            );
            use std::io::Write as _;
            // A closed stdout (e.g. `| head`) is not an error of the sweep.
            let _ = writeln!(
                std::io::stdout().lock(),
                "sweep {} (shard {shard}): {} runs, {} stood, {} fell, {} errors: survival {survival}\n  {}\n  output: {}",
                spec.design.scenario,
                stats.runs,
                stats.stood,
                stats.fell,
                stats.errors,
                tp.text(),
                a.out.display()
            );
            ExitCode::SUCCESS
        }
        Err(e) => usage(e),
    }
}

#[derive(Args)]
struct ServeArgs {
    #[command(flatten)]
    world: WorldArgs,
    #[command(flatten)]
    slcan: SlcanArgs,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    host: IpAddr,
    /// TCP port; 0 picks a free one (printed as `listening on HOST:PORT`).
    #[arg(long, default_value_t = 29536)]
    port: u16,
    /// Simulated time per wall time (1 = real time; 0 = as fast as possible), else
    /// 0.001 ..= 1000.
    #[arg(long, default_value_t = 1.0, value_parser = speed_factor)]
    speed: f64,
    /// Advance one period per TorqueCommand received from a client.
    #[arg(long, conflicts_with_all = ["speed", "with_firmware", "slcan"])]
    lockstep: bool,
    /// Stop after this much simulated time (s; wall time with --no-sim), 0.001 ..= 1e9.
    #[arg(long, value_parser = real(Min::Closed(1e-3), MAX_SERVE_S, "s"))]
    duration: Option<f64>,
    /// Run the in-process firmware on the bus too (clients then sniff, or add frames).
    #[arg(long, conflicts_with = "slcan")]
    with_firmware: bool,
    /// Benchmark: send each client N test frames (id 0x7FF) right after rawmode (N >= 1).
    #[arg(long, value_parser = value_parser!(u64).range(1..))]
    flood: Option<u64>,
    /// Benchmark: echo every frame a client sends straight back to it.
    #[arg(long)]
    echo: bool,
    /// Benchmark: no simulation, the socketcand server alone (hub, echo, flood).
    #[arg(long, conflicts_with_all = ["lockstep", "with_firmware"])]
    no_sim: bool,
    /// Frames queued per client before further ones are dropped, 1 ..= 1048576.
    #[arg(long, default_value_t = 8192, value_parser = queue_length)]
    queue: usize,
    /// Most socketcand clients connected at once, 1 ..= 4096; more are refused with
    /// `< error too many clients >`.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=4096))]
    max_clients: u32,
    /// Print the counters on stdout every this many simulated seconds, 0.001 ..= 1e9.
    #[arg(long, value_parser = real(Min::Closed(1e-3), MAX_SERVE_S, "s"))]
    stats_every: Option<f64>,
    /// Bridge the simulated bus to this SocketCAN interface (e.g. vcan0).
    #[cfg(feature = "socketcan")]
    #[arg(long)]
    socketcan: Option<String>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(a) => {
            let (mut cfg, params, scenario) = a.world.config(Scenario::Push);
            let (controller, pil): (Box<dyn Controller>, _) = match a.slcan.controller(cfg.seed) {
                Ok(Some((c, report))) => (Box::new(c), Some(report)),
                Ok(None) => match FirmwareController::new(&cfg) {
                    Ok(c) => (Box::new(c), None),
                    Err(e) => {
                        eprintln!("biped-sim: firmware: {e}");
                        return ExitCode::FAILURE;
                    }
                },
                Err(e) => {
                    eprintln!("biped-sim: {e}");
                    return ExitCode::FAILURE;
                }
            };
            // After the firmware is built: its model keeps the nominal masses.
            a.plant_masses(&mut cfg);
            let opts = RunOptions {
                duration: a.duration,
                out: a.out,
                trace_every: a.trace_every,
                progress: !a.quiet,
                stop_after_fall: Some(a.after_fall),
                scenario,
                params: ScenarioParams {
                    // Only the in-process firmware can be re-run from the start.
                    stride_map: params.stride_map && !a.no_stride_map && pil.is_none(),
                    ..params
                },
            };
            match run(cfg, &opts, controller) {
                Ok(s) => {
                    use std::io::Write as _;
                    // A closed stdout (e.g. `| head`) is not an error of the run.
                    let mut out = std::io::stdout().lock();
                    let _ = write!(out, "{}", s.text());
                    if let Some(report) = pil {
                        let r = report.lock().unwrap_or_else(|e| e.into_inner());
                        let _ = write!(out, "{}", r.text());
                    }
                    let _ = writeln!(out, "  output: {}", s.files.join(", "));
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("biped-sim: {e}");
                    match e {
                        // A usage error, like the ones clap finds itself.
                        RunError::InvalidOption { .. } => ExitCode::from(2),
                        _ => ExitCode::FAILURE,
                    }
                }
            }
        }
        Command::Sweep(a) => sweep(a),
        Command::Serve(a) => {
            let (cfg, _, _) = a.world.config(Scenario::Stand);
            let pace = if a.lockstep {
                Pace::Lockstep
            } else if a.speed > 0.0 {
                Pace::Speed(a.speed)
            } else {
                Pace::Unlimited
            };
            let slcan = match a.slcan.controller(cfg.seed) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("biped-sim: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let controller: Option<Box<dyn Controller>> = if let Some((c, _)) = slcan {
                Some(Box::new(c))
            } else if a.with_firmware {
                match FirmwareController::new(&cfg) {
                    Ok(c) => Some(Box::new(c)),
                    Err(e) => {
                        eprintln!("biped-sim: {e}");
                        return ExitCode::FAILURE;
                    }
                }
            } else {
                None
            };
            let server = ServerConfig {
                bind: SocketAddr::new(a.host, a.port),
                queue_capacity: a.queue,
                max_clients: a.max_clients as usize,
                flood: a.flood,
                echo: a.echo,
                ..ServerConfig::default()
            };
            let opts = ServeOptions {
                pace,
                duration: a.duration,
                stats_every: a.stats_every,
                no_sim: a.no_sim,
                #[cfg(feature = "socketcan")]
                socketcan: a.socketcan,
                #[cfg(not(feature = "socketcan"))]
                socketcan: None,
            };
            match serve(cfg, server, &opts, controller) {
                Ok(_) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("biped-sim: {e}");
                    ExitCode::FAILURE
                }
            }
        }
    }
}
