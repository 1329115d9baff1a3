//! `run` as a library: a plant error is an error with its reason, never a summary that
//! reads as a result, and it leaves the output folder's previous run as it was.

use std::fs;
use std::path::{Path, PathBuf};

use biped_host_sim::firmware::FirmwareController;
use biped_host_sim::run::{run, RunOptions};
use biped_host_sim::scenario::{Scenario, ScenarioParams};
use biped_host_sim::world::WorldConfig;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("biped-run-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    d
}

fn options(out: &Path, duration: f64, push_ns: f32) -> RunOptions {
    RunOptions {
        duration,
        out: out.to_path_buf(),
        trace_every: 1,
        progress: false,
        stop_after_fall: Some(1.0),
        scenario: Scenario::Push,
        params: ScenarioParams {
            push_ns,
            push_time: 0.2,
            ..ScenarioParams::default()
        },
    }
}

/// The run's text, or its error's.
fn run_with_push(out: &Path, impulse: f32, duration: f64) -> Result<String, String> {
    let opts = options(out, duration, impulse);
    let mut cfg = WorldConfig::default();
    opts.scenario.apply(&opts.params, &mut cfg);
    let fw = FirmwareController::new(&cfg).expect("firmware");
    run(cfg, &opts, Box::new(fw))
        .map(|s| s.text())
        .map_err(|e| e.to_string())
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = fs::read_dir(dir)
        .expect("list")
        .map(|e| e.expect("entry"))
        .map(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            (n, fs::read(e.path()).expect("read"))
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_plant_error_fails_the_run_and_keeps_the_previous_files() {
    let dir = scratch("plant-error");
    let first = run_with_push(&dir, 1.0, 0.5).expect("a gentle run");
    assert!(first.contains("STOOD"), "{first}");
    let before = files(&dir);
    // 1e9 N s (what `--push-ns 1e9` passed on before it was refused) and NaN: the plant
    // state stops being finite at the push.
    for impulse in [1e9, f32::NAN] {
        let msg = run_with_push(&dir, impulse, 1.0).expect_err("a plant error is no result");
        println!("push {impulse} N s: {msg}");
        assert!(msg.starts_with("plant error at t = 0.2"), "{msg}");
        assert!(!msg.contains("NaN s"), "{msg}");
        assert_eq!(files(&dir), before, "the previous run's files changed");
    }
    let _ = fs::remove_dir_all(dir);
}
