//! `serve`: the world on the socketcand server, for external controllers (and sniffers),
//! in real time, faster, as fast as possible, or in lockstep with the client's commands.

use std::io::{self, Write};
use std::time::{Duration, Instant};

use biped_firmware::protocol::{Message, TorqueCommand};
use serde::Serialize;

use crate::bus::Port;
use crate::controller::Controller;
use crate::error::SimError;
use crate::plant::CONTACT_POINT_NAMES;
use crate::socketcand::{Server, ServerConfig, ServerStats};
use crate::time::{ns_from_secs, secs_from_ns};
use crate::world::{World, WorldConfig, WorldStats};

/// How the simulation is paced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// Simulated time runs at this multiple of wall time (1.0 = real time).
    Speed(f64),
    /// As fast as the host goes.
    Unlimited,
    /// One period per valid `TorqueCommand` received from a client.
    Lockstep,
}

/// Periods between refreshes of the counters that `< stats >` answers with (20 ms of
/// simulated time at 1 ms): often enough for a polling client, rare enough that the
/// text costs nothing against the periods themselves.
pub const SIM_STATS_REFRESH_PERIODS: u64 = 20;

/// `serve` options.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Pacing.
    pub pace: Pace,
    /// Stop after this much simulated time (s); run until killed otherwise.
    pub duration: Option<f64>,
    /// Print a stats line on stdout this often (simulated s); never if `None`.
    pub stats_every: Option<f64>,
    /// No simulation: the server alone (hub, echo, flood), for benchmarks.
    pub no_sim: bool,
    /// Bridge the simulated bus to this SocketCAN interface (needs feature `socketcan`).
    pub socketcan: Option<String>,
}

/// What a `serve` did.
#[derive(Debug, Clone, Serialize)]
pub struct ServeReport {
    /// Simulated time reached (s).
    pub sim_time: f64,
    /// Wall time (s).
    pub wall_time: f64,
    /// World counters.
    pub world: WorldStats,
    /// Server counters.
    pub server: ServerStats,
}

/// The name of a bus node in `< stats >` keys: `servo_hip_left`.., `imu`, `firmware`,
/// `client_N`, `bridge`.
pub fn node_name(port: Port) -> String {
    match port {
        Port::Device(crate::world::IMU_DEVICE) => "imu".into(),
        Port::Device(i) => match biped_firmware::protocol::Joint::from_index(i) {
            Some(j) => format!("servo_{}", joint_name(j)),
            None => format!("device_{i}"),
        },
        Port::Firmware => "firmware".into(),
        Port::Client(n) => format!("client_{n}"),
        Port::Bridge => "bridge".into(),
        Port::Host => "host".into(),
    }
}

fn joint_name(j: biped_firmware::protocol::Joint) -> &'static str {
    use biped_firmware::protocol::Joint;
    match j {
        Joint::HipLeft => "hip_left",
        Joint::HipRight => "hip_right",
        Joint::KneeLeft => "knee_left",
        Joint::KneeRight => "knee_right",
    }
}

/// `key=value` pairs of the world's (and the in-process controller's) counters, for
/// `< stats >`.
///
/// Besides the bus, device and protocol counters: `plant_errors`, `plant_last_error`
/// (a [`crate::plant::error_name`] or `none`), `plant_held_periods`, `plant_resets`,
/// `hip_height` and `torso_height` (m, true);
/// per contact point `impact_POINT_count`, `impact_POINT_max_speed`,
/// `impact_POINT_last_speed` (m/s); the frames each bus node's transmit queue refused,
/// `bus_refused_NODE` (every device and the firmware always, clients once they sent),
/// their sum `bus_refused`, and `control_refused` over the devices and the firmware; the
/// in-process firmware's link counters `firmware_link_*`.
pub fn stats_text(world: &World, controller: Option<&dyn Controller>) -> String {
    let s = world.stats();
    let e = s.invalid_frames;
    let timeouts: u64 = s.servos.iter().map(|x| x.timeout_periods).sum();
    let servo_cmds: u64 = s.servos.iter().map(|x| x.commands).sum();
    format!(
        "time={:.6} ticks={} bus_frames={} bus_lost={} bus_corrupted={} bus_load={:.4} \
         torque_commands={} servo_commands={} servo_timeout_periods={} \
         invalid_frames={} invalid_unknown_id={} invalid_wrong_length={} \
         invalid_bad_payload={} invalid_other={} device_rx_errors={} imu_samples={}",
        world.time(),
        world.tick(),
        s.bus.frames,
        s.bus.lost,
        s.bus.corrupted,
        world.bus().mean_load(world.time_ns()),
        s.torque_commands,
        servo_cmds,
        timeouts,
        e.total(),
        e.unknown_id,
        e.wrong_length,
        e.bad_payload,
        e.other,
        s.device_rx_errors.total(),
        s.imu.samples_sent,
    ) + &plant_and_bus_text(world)
        + &controller
            .map(|c| {
                c.link_counters()
                    .iter()
                    .map(|(k, v)| format!(" firmware_link_{k}={v}"))
                    .collect::<String>()
            })
            .unwrap_or_default()
        + &controller
            .map(|c| {
                let st = c.status();
                format!(
                    " controller_mode={:?} controller_fault={}",
                    st.mode,
                    st.fault
                        .map(|f| format!("{:?}@{:.3}", f.reason, f.time).replace(' ', ""))
                        .unwrap_or_else(|| "none".into())
                )
            })
            .unwrap_or_default()
}

fn plant_and_bus_text(world: &World) -> String {
    use std::fmt::Write as _;
    let s = world.stats();
    let p = &s.plant;
    let k = world.plant().kinematics();
    let mut out = format!(
        " plant_errors={} plant_last_error={} plant_held_periods={} plant_resets={} \
         hip_height={:.4} torso_height={:.4}",
        p.errors,
        p.last_error.unwrap_or("none"),
        s.plant_held_periods,
        p.resets,
        k.hip.pos.y,
        k.torso.pos.y,
    );
    for (name, i) in CONTACT_POINT_NAMES.iter().zip(&p.impacts) {
        let _ = write!(
            out,
            " impact_{name}_count={} impact_{name}_max_speed={:.3} impact_{name}_last_speed={:.3}",
            i.touchdowns, i.max_speed, i.last_speed
        );
    }
    let bus = world.bus();
    let control = (0..=crate::world::IMU_DEVICE)
        .map(Port::Device)
        .chain([Port::Firmware]);
    let mut control_refused = 0;
    for port in control {
        let n = bus.node(port).refused;
        control_refused += n;
        let _ = write!(out, " bus_refused_{}={n}", node_name(port));
    }
    for (port, n) in bus.node_stats() {
        if matches!(port, Port::Client(_) | Port::Bridge) {
            let _ = write!(out, " bus_refused_{}={}", node_name(port), n.refused);
        }
    }
    let _ = write!(
        out,
        " bus_refused={} control_refused={control_refused}",
        s.bus.overflow
    );
    out
}

#[cfg(feature = "socketcan")]
type Bridge = crate::socketcan_bridge::Bridge;
#[cfg(not(feature = "socketcan"))]
type Bridge = ();

#[cfg(feature = "socketcan")]
fn open_bridge(iface: Option<&str>) -> Result<Option<Bridge>, SimError> {
    match iface {
        None => Ok(None),
        Some(i) => {
            let b = Bridge::open(i).map_err(|source| SimError::Bridge {
                interface: i.to_owned(),
                source,
            })?;
            eprintln!("bridging the simulated bus to {i}");
            Ok(Some(b))
        }
    }
}

#[cfg(not(feature = "socketcan"))]
fn open_bridge(iface: Option<&str>) -> Result<Option<Bridge>, SimError> {
    match iface {
        None => Ok(None),
        Some(_) => Err(SimError::SocketcanUnsupported),
    }
}

/// Frames from the real interface onto the simulated bus (and to the clients).
#[allow(unused_variables, clippy::ptr_arg)]
fn bridge_in(
    bridge: &mut Option<Bridge>,
    buf: &mut Vec<biped_firmware::protocol::CanFrame>,
    world: &mut World,
    server: &Server,
) {
    #[cfg(feature = "socketcan")]
    if let Some(b) = bridge.as_mut() {
        buf.clear();
        b.recv_all(buf);
        for f in buf.iter() {
            world.submit(*f, Port::Bridge);
            server.broadcast(f, world.controller_time(), None);
        }
    }
}

/// The server alone: client frames are relayed by the hub and otherwise dropped.
fn serve_without_sim(
    server: &Server,
    opts: &ServeOptions,
    world: WorldStats,
) -> io::Result<ServeReport> {
    let start = Instant::now();
    loop {
        let t = start.elapsed().as_secs_f64();
        if opts.duration.is_some_and(|d| t >= d) {
            break;
        }
        server.set_time(t);
        while server.try_recv().is_some() {}
        let _ = server.recv_timeout(Duration::from_millis(5));
    }
    let report = ServeReport {
        sim_time: 0.0,
        wall_time: start.elapsed().as_secs_f64(),
        world,
        server: server.stats(),
    };
    println!(
        "server {}",
        serde_json::to_string(&report.server).unwrap_or_default()
    );
    Ok(report)
}

fn broadcast(world: &mut World, server: &Server, bridge: &mut Option<Bridge>) {
    server.set_time(world.time());
    #[cfg(not(feature = "socketcan"))]
    let _ = bridge;
    for d in world.drain_outbox() {
        #[cfg(feature = "socketcan")]
        if let Some(b) = bridge.as_mut() {
            if d.origin != Port::Bridge && !d.lost {
                b.send(&d.frame);
            }
        }
        // Clients' own frames were relayed by the hub when they arrived (a destroyed
        // one still shows up as the error frame every node sees).
        if matches!(d.origin, Port::Client(_)) && !d.lost {
            continue;
        }
        server.broadcast(&d.frame, secs_from_ns(d.time_ns), None);
    }
}

fn is_command(frame: &biped_firmware::protocol::CanFrame) -> bool {
    frame.standard_id() == Some(TorqueCommand::ID)
        && matches!(Message::parse(frame), Ok(Message::TorqueCommand(_)))
}

/// Runs the server and the world until the duration is reached (or forever).
pub fn serve(
    world_cfg: WorldConfig,
    server_cfg: ServerConfig,
    opts: &ServeOptions,
    mut controller: Option<Box<dyn Controller>>,
) -> Result<ServeReport, SimError> {
    let mut world = World::new(world_cfg)?;
    if let Some(c) = controller.as_mut() {
        c.attach(&mut world);
    }
    let mut bridge = open_bridge(opts.socketcan.as_deref())?;
    let server = Server::start(server_cfg)?;
    {
        let mut out = io::stdout().lock();
        writeln!(out, "listening on {}", server.local_addr())?;
        out.flush()?;
    }
    if opts.no_sim {
        return Ok(serve_without_sim(&server, opts, world.stats())?);
    }
    let mut bridged = Vec::new();
    server.set_sim_stats(stats_text(&world, controller.as_deref()));
    if opts.pace == Pace::Lockstep {
        // In lockstep the first period waits for a client, so that it sees the robot
        // from t = 0 (at rest).
        while server.ready_clients() == 0 {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    let start = Instant::now();
    let end_ns = opts.duration.map(ns_from_secs);
    let stats_every_ns = opts.stats_every.map(ns_from_secs);
    let mut next_stats_ns = stats_every_ns;
    loop {
        if end_ns.is_some_and(|end| world.time_ns() >= end) {
            break;
        }
        if server.take_reset_requests() > 0 {
            // A failed reset (it cannot fail from a valid initial state) is counted as
            // a plant error like any other; serving goes on.
            let _ = world.reset();
            if let Some(c) = controller.as_mut() {
                c.reset();
            }
        }
        // A plant error holds the state and is reported in `< stats >` and on the bus
        // (the IMU's fault); it never ends the server.
        let _ = world.begin_period();
        broadcast(&mut world, &server, &mut bridge);
        if opts.pace == Pace::Lockstep {
            loop {
                match server.recv_timeout(Duration::from_millis(50)) {
                    Some(m) => {
                        world.submit(m.frame, Port::Client(m.client));
                        if is_command(&m.frame) {
                            break;
                        }
                    }
                    None => server.set_sim_stats(stats_text(&world, controller.as_deref())),
                }
            }
        }
        while let Some(m) = server.try_recv() {
            world.submit(m.frame, Port::Client(m.client));
        }
        bridge_in(&mut bridge, &mut bridged, &mut world, &server);
        if let Some(c) = controller.as_mut() {
            c.tick(world.controller_time_us());
        }
        let _ = world.end_period();
        broadcast(&mut world, &server, &mut bridge);
        if world.tick() % SIM_STATS_REFRESH_PERIODS == 0 {
            server.set_sim_stats(stats_text(&world, controller.as_deref()));
        }
        if let (Some(every), Some(due)) = (stats_every_ns, next_stats_ns) {
            if world.time_ns() >= due {
                let mut out = io::stdout().lock();
                writeln!(out, "stats {}", stats_text(&world, controller.as_deref()))?;
                out.flush()?;
                next_stats_ns = Some(due.saturating_add(every));
            }
        }
        match opts.pace {
            Pace::Speed(speed) if speed > 0.0 => {
                let target = Duration::from_secs_f64(world.time() / speed);
                let now = start.elapsed();
                if target > now + Duration::from_micros(200) {
                    std::thread::sleep(target - now);
                }
            }
            _ => {}
        }
    }
    let report = ServeReport {
        sim_time: world.time(),
        wall_time: start.elapsed().as_secs_f64(),
        world: world.stats(),
        server: server.stats(),
    };
    let mut out = io::stdout().lock();
    writeln!(out, "stats {}", stats_text(&world, controller.as_deref()))?;
    writeln!(
        out,
        "done: {:.3} s simulated in {:.3} s wall",
        report.sim_time, report.wall_time
    )?;
    out.flush()?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use biped_model::{ModelError, ParamName};

    use super::*;

    fn options() -> ServeOptions {
        ServeOptions {
            pace: Pace::Unlimited,
            duration: Some(0.01),
            stats_every: None,
            no_sim: false,
            socketcan: None,
        }
    }

    /// A world the model refuses ends `serve` before it binds, with the model's error
    /// typed.
    #[test]
    fn an_invalid_world_is_a_typed_error() {
        let mut cfg = WorldConfig::default();
        cfg.plant.params.m0 = -1.0;
        let server = ServerConfig {
            bind: "127.0.0.1:0".parse().expect("address"),
            ..ServerConfig::default()
        };
        match serve(cfg, server, &options(), None) {
            Err(SimError::World(ModelError::InvalidParameter(ParamName::M0))) => {}
            other => panic!("{other:?}"),
        }
    }

    /// `--socketcan` in a build without the feature is its own error.
    #[cfg(not(feature = "socketcan"))]
    #[test]
    fn socketcan_without_the_feature_is_a_typed_error() {
        let server = ServerConfig {
            bind: "127.0.0.1:0".parse().expect("address"),
            ..ServerConfig::default()
        };
        let opts = ServeOptions {
            socketcan: Some("vcan0".into()),
            ..options()
        };
        match serve(WorldConfig::default(), server, &opts, None) {
            Err(e @ SimError::SocketcanUnsupported) => {
                assert!(e.to_string().contains("--features socketcan"), "{e}")
            }
            other => panic!("{other:?}"),
        }
    }
}
