//! The walking scenarios' plumbing, whatever the walking controller can do: the host
//! tool's `MotionCommand`s on the bus, the firmware entering Mode::Walk over them, a
//! fall counted and ending in Safe, the new flags refused by name, and the gait
//! outputs (steps.csv, the SVGs, walk.html) written and well-formed.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use biped_firmware::protocol::motion_command::MotionMode;
use biped_firmware::protocol::{Message, MotionCommand};
use biped_firmware::Mode;
use biped_host_sim::bus::Port;
use biped_host_sim::controller::Controller;
use biped_host_sim::firmware::FirmwareController;
use biped_host_sim::run::{run, RunOptions, Summary};
use biped_host_sim::scenario::{Scenario, ScenarioParams, WALK_START_S};
use biped_host_sim::world::{World, WorldConfig};

const BIN: &str = env!("CARGO_BIN_EXE_biped-sim");

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("biped-walk-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    d
}

fn walk_config(scenario: Scenario, params: &ScenarioParams, seed: u64) -> WorldConfig {
    let mut cfg = WorldConfig {
        seed,
        ..WorldConfig::default()
    };
    scenario.apply(params, &mut cfg);
    cfg
}

#[test]
fn the_host_tool_commands_walking_over_the_bus_and_the_firmware_follows() {
    let params = ScenarioParams {
        speed_mps: 0.8,
        ..ScenarioParams::default()
    };
    let cfg = walk_config(Scenario::Walk, &params, 3);
    let mut fw = FirmwareController::new(&cfg).expect("firmware");
    let mut w = World::new(cfg).expect("world");
    fw.attach(&mut w);
    let mut commands = Vec::new();
    let mut walk_at = None;
    let walk_tick = (WALK_START_S * 1e3).round() as u64;
    for _ in 0..(walk_tick + 100) {
        let _ = w.begin_period();
        fw.tick(w.controller_time_us());
        let _ = w.end_period();
        for d in w.drain_outbox() {
            if d.origin == Port::Host {
                match Message::parse(&d.frame) {
                    Ok(Message::MotionCommand(c)) => commands.push((d.time_ns, c)),
                    other => panic!("the host sent {other:?}"),
                }
            }
        }
        if walk_at.is_none() && fw.mode() == Mode::Walk {
            walk_at = Some(w.tick());
        }
    }
    // One command every 20 ms from time 0, in sequence.
    let n = (walk_tick + 100) / 20;
    assert_eq!(commands.len() as u64, n, "{} commands", commands.len());
    for (i, (t, c)) in commands.iter().enumerate() {
        assert_eq!(t / 20_000_000, i as u64, "command {i} at {t} ns");
        assert_eq!(c.seq(), i as u8);
        let want = if *t >= walk_tick * 1_000_000 {
            MotionMode::Walk
        } else {
            MotionMode::Stand
        };
        assert_eq!(c.mode(), want, "command {i} at {t} ns");
        if want == MotionMode::Walk {
            assert!((c.speed_mps() - 0.8).abs() < 0.006, "{c:?}");
        }
    }
    // The firmware stood first, then walked at the first walk command (its settle time
    // in Stand has passed by then).
    let at = walk_at.expect("the firmware never entered Mode::Walk");
    assert!(
        (walk_tick..=walk_tick + 2).contains(&at),
        "Mode::Walk at tick {at}, the command at {walk_tick}"
    );
    assert_eq!(w.host().map(|h| h.sent()), Some(n));
    // The command frames are the only foreign traffic: nothing on the bus refused them.
    assert_eq!(w.stats().invalid_frames.total(), 0);
    // A MotionCommand is what a python-can tool would send: the same bytes.
    let f =
        Message::MotionCommand(MotionCommand::new(MotionMode::Walk, 0.8, 0).unwrap()).to_frame();
    assert_eq!(f.can_id(), 0x200);
}

fn options(out: &Path, scenario: Scenario, duration: f64, params: ScenarioParams) -> RunOptions {
    RunOptions {
        duration,
        out: out.to_path_buf(),
        trace_every: 10,
        progress: false,
        stop_after_fall: Some(1.0),
        scenario,
        params,
    }
}

fn run_walk(out: &Path, scenario: Scenario, duration: f64, params: ScenarioParams) -> Summary {
    let opts = options(out, scenario, duration, params);
    let cfg = walk_config(scenario, &opts.params, 1);
    let fw = FirmwareController::new(&cfg).expect("firmware");
    run(cfg, &opts, Box::new(fw)).expect("run")
}

#[test]
fn a_fall_while_walking_is_counted_and_ends_in_safe() {
    // A 50 N s shove (1.5 m/s for the whole robot) floors any walking controller.
    let out = scratch("fall");
    let params = ScenarioParams {
        push_ns: 50.0,
        push_time: biped_host_sim::scenario::WALK_START_S + 0.6,
        push_count: 1,
        push_every: 1.0,
        stride_map: false,
        ..ScenarioParams::default()
    };
    let s = run_walk(
        &out,
        Scenario::WalkPush,
        biped_host_sim::scenario::WALK_START_S + 3.0,
        params,
    );
    let g = s.gait.as_ref().expect("gait metrics");
    assert!(s.fell_at.is_some(), "{}", s.text());
    assert_eq!(g.falls, 1, "{}", s.text());
    assert_eq!(s.controller.mode, Mode::Safe, "{}", s.text());
    assert!(s.text().contains("1 falls"), "{}", s.text());
    let _ = fs::remove_dir_all(out);
}

/// A minimal XML well-formedness check: every tag closes in order, attributes quoted,
/// no stray `<` or `&` in text.
fn well_formed(xml: &str) -> Result<(), String> {
    let mut stack: Vec<&str> = Vec::new();
    let mut rest = xml;
    while let Some(i) = rest.find('<') {
        let text = &rest[..i];
        check_text(text)?;
        let after = &rest[i + 1..];
        let end = after.find('>').ok_or("unterminated tag")?;
        let tag = &after[..end];
        rest = &after[end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack.pop().ok_or(format!("</{name}> closes nothing"))?;
            if open != name.trim() {
                return Err(format!("<{open}> closed by </{name}>"));
            }
            continue;
        }
        let self_closing = tag.ends_with('/');
        let body = tag.trim_end_matches('/');
        let name = body.split_whitespace().next().ok_or("empty tag")?;
        if body.matches('"').count() % 2 != 0 {
            return Err(format!("unbalanced quotes in <{tag}>"));
        }
        if !self_closing {
            stack.push(name);
        }
    }
    check_text(rest)?;
    if stack.is_empty() {
        Ok(())
    } else {
        Err(format!("unclosed {stack:?}"))
    }
}

fn check_text(t: &str) -> Result<(), String> {
    let mut s = t;
    while let Some(i) = s.find('&') {
        let e = &s[i..];
        if !["&amp;", "&lt;", "&gt;", "&quot;", "&#"]
            .iter()
            .any(|p| e.starts_with(p))
        {
            return Err(format!("bare & in {t:?}"));
        }
        s = &s[i + 1..];
    }
    Ok(())
}

#[test]
fn the_xml_check_finds_broken_documents() {
    assert!(well_formed(r#"<svg a="1"><g><line x="2"/></g><text>a &lt; b</text></svg>"#).is_ok());
    assert!(well_formed("<svg><g></svg>").is_err());
    assert!(well_formed("<svg>a & b</svg>").is_err());
    assert!(well_formed(r#"<svg a="1><g/></svg>"#).is_err());
    assert!(well_formed("<svg>").is_err());
}

#[test]
fn a_walking_run_writes_its_steps_figures_and_animation() {
    let out = scratch("outputs");
    let s = run_walk(
        &out,
        Scenario::Walk,
        WALK_START_S + 5.0,
        ScenarioParams {
            stride_map: false,
            ..ScenarioParams::default()
        },
    );
    let g = s.gait.as_ref().expect("gait metrics");
    assert!(g.steps >= 4 && g.falls == 0, "{}", s.text());
    for name in [
        "trace.csv",
        "steps.csv",
        "plot.svg",
        "gait-strip.svg",
        "gait-phase.svg",
        "gait-steps.svg",
        "gait-torques.svg",
        "walk.html",
        "summary.json",
    ] {
        assert!(
            s.files.iter().any(|f| f.ends_with(name)),
            "{name} missing from {:?}",
            s.files
        );
        assert!(out.join(name).is_file(), "{name} not written");
    }
    for name in [
        "gait-strip.svg",
        "gait-phase.svg",
        "gait-steps.svg",
        "gait-torques.svg",
    ] {
        let svg = fs::read_to_string(out.join(name)).unwrap();
        assert!(svg.starts_with("<svg"), "{name}");
        well_formed(&svg).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    // steps.csv: the header and one row per step the summary counts.
    let steps = fs::read_to_string(out.join("steps.csv")).unwrap();
    let mut lines = steps.lines();
    assert!(lines.next().unwrap().starts_with("step,time,foot,length"));
    assert_eq!(lines.count() as u32, g.steps);
    // walk.html: self-contained (no network), with a canvas and a trajectory that parses.
    let html = fs::read_to_string(out.join("walk.html")).unwrap();
    assert!(html.contains("<canvas"));
    assert!(!html.contains("http://") && !html.contains("https://") && !html.contains("src="));
    let data = html
        .split("const F = ")
        .nth(1)
        .and_then(|r| r.split(";\n").next())
        .expect("embedded trajectory");
    let frames: Vec<Vec<f64>> = serde_json::from_str(data).expect("trajectory JSON");
    assert!(frames.len() >= 100, "{} frames", frames.len());
    assert!(frames.iter().all(|f| f.len() == 13));
    assert!(
        frames.windows(2).all(|w| w[1][0] > w[0][0]),
        "time not increasing"
    );
    // The summary JSON carries the gait, and the printed summary too.
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["gait"]["steps"].as_u64(), Some(u64::from(g.steps)));
    assert_eq!(json["gait"]["torque_limit"].as_f64(), Some(80.0));
    assert!(
        s.text()
            .contains(&format!("  walking: commanded at {WALK_START_S:.3} s")),
        "{}",
        s.text()
    );
    let _ = fs::remove_dir_all(out);
}

#[test]
fn the_walking_flags_are_refused_by_name() {
    let out = scratch("flags");
    let o = out.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["--scenario", "walk", "--speed-mps", "2.0"], "--speed-mps"),
        (&["--scenario", "walk", "--speed-mps", "0.1"], "--speed-mps"),
        (&["--scenario", "walk", "--speed-mps", "nan"], "--speed-mps"),
        (&["--scenario", "walk", "--duration", "0.5"], "--duration"),
        (
            &["--scenario", "walk-speeds", "--duration", "20"],
            "--duration",
        ),
        (
            &["--scenario", "walk-speeds", "--speed-hold-s", "0.5"],
            "--speed-hold-s",
        ),
        (
            &["--scenario", "walk-push", "--push-time", "0.5"],
            "--push-time",
        ),
        (
            &["--scenario", "walk-push", "--push-count", "0"],
            "--push-count",
        ),
        (
            &["--scenario", "walk-push", "--push-every-s", "0"],
            "--push-every-s",
        ),
        (
            &["--scenario", "walk-push", "--duration", "5"],
            "--duration",
        ),
        (
            &["--scenario", "walk", "--settle-steps", "5000"],
            "--settle-steps",
        ),
    ];
    for (args, flag) in cases {
        let o = Command::new(BIN)
            .args(["run", "--quiet", "--out", o])
            .args(*args)
            .output()
            .expect("run biped-sim");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag),
            "{args:?}: the message does not name {flag}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let _ = fs::remove_dir_all(out);
}

/// An oracle: the firmware's own walking controller (`Walker`) on the plant's TRUE
/// state, its torques applied at the joints directly (no sensors, no bus), released on
/// the gait library's orbit at 0.8 m/s. It walks (the firmware's
/// `walk_true_state` test), so it exercises the gait metrics and the stride map on a
/// real gait, which the closed loop cannot give yet.
fn oracle_world(speed: f32) -> Result<biped_host_sim::gait::Rerun, String> {
    use biped_firmware::estimator::Estimate;
    use biped_firmware::walk::{gait_for_speed, post_impact_state, Leg, WalkConfig, Walker};
    use biped_model::Vec2;

    let mut world = World::new(WorldConfig::default()).map_err(|e| e.to_string())?;
    let model = *world.plant().model();
    let p = model.params();
    let sink = p.total_mass() * p.g / world.plant().config().ground.stiffness;
    let start =
        post_impact_state(&model, &gait_for_speed(speed), sink).map_err(|e| e.to_string())?;
    world.set_plant_state(start).map_err(|e| e.to_string())?;
    let mut walker = Walker::new(WalkConfig::DEFAULT, Leg::Left, speed);
    let ctrl = biped_firmware::Config::DEFAULT.controller;
    let step = move |w: &mut World| {
        let _ = w.begin_period();
        let state = *w.plant().state();
        let est = Estimate {
            state,
            kinematics: w.plant().kinematics(),
            contact: [true, true],
            gyro_bias: 0.0,
            base_accel: Vec2::ZERO,
            accel_tilt: 0.0,
        };
        let torques = walker
            .tick(&model, &ctrl, &est, 1e-3)
            .map(|o| o.torques)
            .unwrap_or(biped_model::JointTorques::ZERO);
        let _ = w.end_period_with_torques(&torques);
    };
    Ok((world, Box::new(step), 0))
}

#[test]
fn the_gait_metrics_and_the_stride_map_on_a_walking_oracle() {
    use biped_host_sim::gait::{stride_map_with, GaitMeter, PeriodInput};

    let (mut world, mut step, _) = oracle_world(0.8).expect("oracle");
    let params = world.plant().config().params;
    let mut meter = GaitMeter::new(&params, 0.0, 3);
    let mut rows = Vec::new();
    for _ in 0..8000 {
        step(&mut world);
        let rec = *world.record();
        let kin = world.plant().model().kinematics(&rec.state).unwrap();
        let input = PeriodInput {
            record: &rec,
            kinematics: &kin,
            period: 1e-3,
            command: Some(0.8),
            up: rec.state.q[biped_model::idx::ALPHA].abs() < 0.7,
        };
        if let Some(r) = meter.add(&input) {
            rows.push(r);
        }
    }
    let g = meter.summary(false, 0.8);
    println!("oracle 0.8 m/s, 8 s: {}", g.text());
    for r in rows.iter().take(4) {
        println!("  {}", r.csv());
    }
    assert!(g.steps >= 12, "{} steps", g.steps);
    let v = g.mean_speed.unwrap();
    assert!((0.5..1.1).contains(&v), "mean speed {v}");
    assert!(g.mean_step_length.unwrap() > 0.2);
    let cot = g.cost_of_transport.unwrap();
    assert!(cot > 0.0 && cot < 1.0, "CoT {cot}");
    assert!(g.min_midswing_clearance.unwrap() > 0.0);
    // The figures of a real gait are well-formed too (written to $WALK_ORACLE_OUT if set,
    // to look at).
    use biped_host_sim::gait::plots;
    let strip: Vec<_> = meter.strip.iter().copied().collect();
    let figures = [
        (
            "gait-strip.svg",
            plots::strip_svg(&strip, "oracle: the last steps"),
        ),
        (
            "gait-phase.svg",
            plots::phase_svg(meter.phase.items(), "oracle: phase portrait"),
        ),
        (
            "gait-steps.svg",
            plots::steps_svg(meter.rows.items(), "oracle: per step"),
        ),
        (
            "gait-torques.svg",
            plots::torques_svg(meter.rows.items(), 80.0, "oracle: torques"),
        ),
    ];
    for (name, svg) in &figures {
        well_formed(svg).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    if let Some(dir) = std::env::var_os("WALK_ORACLE_OUT") {
        let dir = PathBuf::from(dir);
        fs::create_dir_all(&dir).unwrap();
        for (name, svg) in &figures {
            fs::write(dir.join(name), svg).unwrap();
        }
        let html = plots::walk_html(meter.frames.items(), "oracle", &g.text());
        fs::write(dir.join("walk.html"), html).unwrap();
    }
    // The stride map of a gait that keeps walking: a finite dominant eigenvalue below 1.
    let m = stride_map_with(&|| oracle_world(0.8), 6).expect("stride map");
    println!(
        "oracle stride map at crossing 6 (t {:.3} s): |lambda|max {:.3} (by scale {:?}, spread {:.2}), eigenvalues {:?}",
        m.section_time,
        m.max_abs_eigenvalue,
        m.max_abs_by_scale,
        m.spread,
        m.eigenvalues
            .iter()
            .map(|e| format!("{:.3}{:+.3}i", e[0], e[1]))
            .collect::<Vec<_>>()
    );
    assert!(
        m.max_abs_eigenvalue.is_finite() && m.max_abs_eigenvalue < 1.0,
        "{m:?}"
    );
}
