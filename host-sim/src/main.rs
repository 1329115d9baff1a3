//! `biped-sim`: the biped host simulator.

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::process::ExitCode;

use biped_host_sim::bus::BusConfig;
use biped_host_sim::controller::Controller;
use biped_host_sim::devices::{ImuConfig, ServoConfig};
use biped_host_sim::firmware::FirmwareController;
use biped_host_sim::run::{run, RunOptions};
use biped_host_sim::scenario::{Scenario, ScenarioParams};
use biped_host_sim::serve::{serve, Pace, ServeOptions};
use biped_host_sim::socketcand::ServerConfig;
use biped_host_sim::world::WorldConfig;
use clap::{Args, Parser, Subcommand};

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
}

/// Options of the simulated world.
#[derive(Args, Clone)]
struct WorldArgs {
    /// What happens [default: push for `run`, stand for `serve`].
    #[arg(long, value_enum)]
    scenario: Option<Scenario>,
    /// Push magnitude (N s, at the torso; negative pushes backward), scenario `push`.
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    push_ns: f32,
    /// Push time (s).
    #[arg(long, default_value_t = 2.0)]
    push_time: f64,
    /// When the fault scenarios' faults start (s).
    #[arg(long, default_value_t = 2.0)]
    fault_time: f64,
    /// Seed of every random source (noise, loss, corruption).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Integration sub-steps per 1 ms period (RK4).
    #[arg(long, default_value_t = 4)]
    substeps: u32,
    /// Servo torque lag time constant (ms).
    #[arg(long, default_value_t = 1.0)]
    servo_tau_ms: f64,
    /// Servo command latency (control cycles).
    #[arg(long, default_value_t = 1)]
    servo_latency: u32,
    /// Servo command timeout (ms): limp without a valid command for this long.
    #[arg(long, default_value_t = 10.0)]
    servo_timeout_ms: f64,
    /// Servo torque limit (N m).
    #[arg(long, default_value_t = 100.0)]
    servo_torque_limit: f32,
    /// Scale of the IMU noise and bias (0 = ideal IMU, up to quantisation).
    #[arg(long, default_value_t = 1.0)]
    imu_noise: f64,
    /// CAN bit rate (bit/s).
    #[arg(long, default_value_t = 1_000_000)]
    bitrate: u32,
    /// Probability of losing each frame on the bus.
    #[arg(long, default_value_t = 0.0)]
    bus_loss: f64,
    /// Probability of a flipped data bit in each frame.
    #[arg(long, default_value_t = 0.0)]
    bus_corruption: f64,
}

impl WorldArgs {
    fn config(&self, default: Scenario) -> (WorldConfig, ScenarioParams, Scenario) {
        let scenario = self.scenario.unwrap_or(default);
        let mut cfg = WorldConfig {
            seed: self.seed,
            substeps: self.substeps.max(1),
            servo: ServoConfig {
                time_constant: self.servo_tau_ms * 1e-3,
                latency_cycles: self.servo_latency,
                timeout: self.servo_timeout_ms * 1e-3,
                torque_limit: self.servo_torque_limit,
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
        let k = self.imu_noise.max(0.0);
        cfg.imu = ImuConfig {
            gyro_noise: d.gyro_noise * k,
            gyro_bias: d.gyro_bias * k,
            accel_noise: d.accel_noise * k,
            accel_bias: [d.accel_bias[0] * k, d.accel_bias[1] * k],
            ..d
        };
        let params = ScenarioParams {
            push_ns: self.push_ns,
            push_time: self.push_time,
            fault_time: self.fault_time,
        };
        scenario.apply(&params, &mut cfg);
        (cfg, params, scenario)
    }
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// Simulated time (s).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Output directory.
    #[arg(long, default_value = "sim-out")]
    out: PathBuf,
    /// Write every n-th period to the CSV trace.
    #[arg(long, default_value_t = 1)]
    trace_every: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Keep simulating this long after a fall (s).
    #[arg(long, default_value_t = 1.0)]
    after_fall: f64,
}

#[derive(Args)]
struct ServeArgs {
    #[command(flatten)]
    world: WorldArgs,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    host: IpAddr,
    /// TCP port; 0 picks a free one (printed as `listening on HOST:PORT`).
    #[arg(long, default_value_t = 29536)]
    port: u16,
    /// Simulated time per wall time (1 = real time; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Advance one period per TorqueCommand received from a client.
    #[arg(long, conflicts_with_all = ["speed", "with_firmware"])]
    lockstep: bool,
    /// Stop after this much simulated time (s).
    #[arg(long)]
    duration: Option<f64>,
    /// Run the in-process firmware on the bus too (clients then sniff, or add frames).
    #[arg(long)]
    with_firmware: bool,
    /// Benchmark: send each client N test frames (id 0x7FF) right after rawmode.
    #[arg(long)]
    flood: Option<u64>,
    /// Benchmark: echo every frame a client sends straight back to it.
    #[arg(long)]
    echo: bool,
    /// Benchmark: no simulation, the socketcand server alone (hub, echo, flood).
    #[arg(long, conflicts_with_all = ["lockstep", "with_firmware"])]
    no_sim: bool,
    /// Frames queued per client before further ones are dropped.
    #[arg(long, default_value_t = 8192)]
    queue: usize,
    /// Most socketcand clients connected at once (at least 1); more are refused with
    /// `< error too many clients >`.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..))]
    max_clients: u32,
    /// Print the counters on stdout every this many simulated seconds.
    #[arg(long)]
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
            let (cfg, params, scenario) = a.world.config(Scenario::Push);
            let controller: Box<dyn Controller> = match FirmwareController::new(&cfg) {
                Ok(c) => Box::new(c),
                Err(e) => {
                    eprintln!("biped-sim: firmware: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let opts = RunOptions {
                duration: a.duration,
                out: a.out,
                trace_every: a.trace_every,
                progress: !a.quiet,
                stop_after_fall: Some(a.after_fall),
                scenario,
                params,
            };
            match run(cfg, &opts, controller) {
                Ok(s) => {
                    use std::io::Write as _;
                    // A closed stdout (e.g. `| head`) is not an error of the run.
                    let mut out = std::io::stdout().lock();
                    let _ = write!(out, "{}", s.text());
                    let _ = writeln!(out, "  output: {}", s.files.join(", "));
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("biped-sim: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Command::Serve(a) => {
            let (cfg, _, _) = a.world.config(Scenario::Stand);
            let pace = if a.lockstep {
                Pace::Lockstep
            } else if a.speed > 0.0 {
                Pace::Speed(a.speed)
            } else {
                Pace::Unlimited
            };
            let controller: Option<Box<dyn Controller>> = if a.with_firmware {
                match FirmwareController::new(&cfg) {
                    Ok(c) => Some(Box::new(c)),
                    Err(e) => {
                        eprintln!("biped-sim: firmware: {e}");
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
