//! The `biped-sim` command line against hostile input, failing runs and kills: every
//! flag out of range is refused with a message naming it and a non-zero exit (never a
//! panic); an output folder only ever holds one run's three files; a long run's memory
//! stays flat.

use std::fs;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_biped-sim");
const RESULTS: [&str; 3] = ["plot.svg", "summary.json", "trace.csv"];

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("biped-cli-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    d
}

/// Runs `biped-sim ARGS`, killing it (and failing) if it outlives `limit`: a flag that
/// is not refused could otherwise start a server that runs forever.
fn sim(args: &[&str], limit: Duration) -> Output {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start biped-sim");
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "biped-sim {args:?} still running after {limit:?}: not refused\nstdout: {}",
                String::from_utf8_lossy(&out.stdout)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn every_hostile_flag_value_is_refused_by_name() {
    let out = scratch("refused");
    let out_s = out.to_str().expect("utf-8 temp dir");
    // (arguments after the subcommand, the flag the message must name)
    let run_cases: &[(&[&str], &str)] = &[
        (&["--duration", "inf"], "--duration"),
        (&["--duration", "1e300"], "--duration"),
        (&["--duration", "1e6"], "--duration"),
        (&["--duration", "0"], "--duration"),
        (&["--duration", "nan"], "--duration"),
        (&["--duration=-1"], "--duration"),
        (&["--duration", "ten"], "--duration"),
        (&["--servo-torque-limit", "nan"], "--servo-torque-limit"),
        (&["--servo-torque-limit=-5"], "--servo-torque-limit"),
        (&["--servo-torque-limit", "0"], "--servo-torque-limit"),
        (&["--push-ns", "nan"], "--push-ns"),
        (&["--push-ns", "1e9"], "--push-ns"),
        (&["--push-ns", "-1e9"], "--push-ns"),
        (&["--push-time", "nan"], "--push-time"),
        (&["--push-time=-1"], "--push-time"),
        (&["--push-time", "20"], "--push-time"),
        (
            &["--scenario", "servo-fault", "--fault-time", "nan"],
            "--fault-time",
        ),
        (
            &["--scenario", "sensor-fault", "--fault-time", "10"],
            "--fault-time",
        ),
        (&["--bitrate", "0"], "--bitrate"),
        (&["--bitrate", "9999"], "--bitrate"),
        (&["--bitrate", "1000001"], "--bitrate"),
        (&["--substeps", "0"], "--substeps"),
        (&["--substeps", "100000"], "--substeps"),
        (&["--servo-tau-ms", "nan"], "--servo-tau-ms"),
        (&["--servo-tau-ms=-1"], "--servo-tau-ms"),
        (&["--servo-latency", "4000000000"], "--servo-latency"),
        (&["--servo-timeout-ms", "0"], "--servo-timeout-ms"),
        (&["--servo-timeout-ms", "inf"], "--servo-timeout-ms"),
        (&["--imu-noise", "nan"], "--imu-noise"),
        (&["--imu-noise=-1"], "--imu-noise"),
        (&["--bus-loss", "nan"], "--bus-loss"),
        (&["--bus-loss", "2"], "--bus-loss"),
        (&["--bus-corruption=-0.5"], "--bus-corruption"),
        (&["--trace-every", "0"], "--trace-every"),
        (&["--after-fall", "nan"], "--after-fall"),
        (&["--after-fall=-1"], "--after-fall"),
        (&["--seed=-1"], "--seed"),
        (&["--torso-payload-kg", "nan"], "--torso-payload-kg"),
        (&["--torso-payload-kg=-1"], "--torso-payload-kg"),
        (&["--torso-payload-kg", "51"], "--torso-payload-kg"),
        (&["--segment-mass-scale", "inf"], "--segment-mass-scale"),
        (&["--segment-mass-scale", "0.4"], "--segment-mass-scale"),
        (&["--segment-mass-scale", "2.5"], "--segment-mass-scale"),
    ];
    for (args, flag) in run_cases {
        let mut a = vec!["run", "--quiet", "--out", out_s];
        a.extend_from_slice(args);
        let o = sim(&a, Duration::from_secs(60));
        let err = stderr(&o);
        assert!(
            !o.status.success(),
            "{a:?} accepted:\n{}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(!err.contains("panicked"), "{a:?} panicked:\n{err}");
        assert!(
            err.contains(flag),
            "{a:?}: message does not name {flag}:\n{err}"
        );
        assert_eq!(o.status.code(), Some(2), "{a:?}: a usage error");
        assert!(!out.exists(), "{a:?} wrote output although refused");
    }
    let serve_cases: &[(&[&str], &str)] = &[
        (&["--speed", "1e-30"], "--speed"),
        (&["--speed", "nan"], "--speed"),
        (&["--speed=-2"], "--speed"),
        (&["--speed", "1e9"], "--speed"),
        (&["--duration", "nan"], "--duration"),
        (&["--duration", "0"], "--duration"),
        (&["--stats-every", "0"], "--stats-every"),
        (&["--stats-every", "nan"], "--stats-every"),
        (&["--queue", "0"], "--queue"),
        (&["--queue", "18446744073709551615"], "--queue"),
        (&["--flood", "0"], "--flood"),
        (&["--push-ns", "inf"], "--push-ns"),
        (&["--bitrate", "0"], "--bitrate"),
    ];
    for (args, flag) in serve_cases {
        let mut a = vec!["serve", "--port", "0"];
        a.extend_from_slice(args);
        let o = sim(&a, Duration::from_secs(10));
        let err = stderr(&o);
        assert!(!o.status.success(), "{a:?} accepted");
        assert!(!err.contains("panicked"), "{a:?} panicked:\n{err}");
        assert!(
            err.contains(flag),
            "{a:?}: message does not name {flag}:\n{err}"
        );
    }
    // The message says what the value must be.
    let o = sim(
        &["run", "--quiet", "--out", out_s, "--duration", "nan"],
        Duration::from_secs(10),
    );
    let err = stderr(&o);
    assert!(err.contains("invalid value 'nan' for '--duration"), "{err}");
    assert!(err.contains("must be finite"), "{err}");
}

/// The visible files of a folder and their contents.
fn results(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = fs::read_dir(dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .map(|n| {
            let b = fs::read(dir.join(&n)).expect("read");
            (n, b)
        })
        .collect();
    v.sort();
    v
}

/// Files that could pass for results: anything visible beyond the three, or a visible
/// temporary.
fn strays(dir: &Path) -> Vec<String> {
    fs::read_dir(dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.') && !RESULTS.contains(&n.as_str()))
        .collect()
}

/// Asserts the three files are there and come from one run with `seed`.
fn assert_one_run(dir: &Path, seed: u64) {
    let r = results(dir);
    let names: Vec<_> = r.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, RESULTS, "{}", dir.display());
    let summary: serde_json::Value =
        serde_json::from_slice(&fs::read(dir.join("summary.json")).expect("summary"))
            .expect("summary is JSON");
    assert_eq!(summary["seed"], seed);
    let trace = fs::read_to_string(dir.join("trace.csv")).expect("trace");
    assert!(trace.ends_with('\n'), "a half row");
    let rows = trace.lines().count() as u64 - 1;
    assert_eq!(
        Some(rows),
        summary["trace_rows"].as_u64(),
        "trace and summary of one run"
    );
    let plot = fs::read_to_string(dir.join("plot.svg")).expect("plot");
    assert!(
        plot.contains(&format!("seed {seed})")),
        "plot of another run"
    );
    assert!(plot.ends_with("</svg>\n"));
}

fn run_ok(dir: &Path, seed: u64, duration: &str) {
    let o = sim(
        &[
            "run",
            "--quiet",
            "--scenario",
            "stand",
            "--out",
            dir.to_str().expect("utf-8"),
            "--seed",
            &seed.to_string(),
            "--duration",
            duration,
        ],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_run_failing_midway_keeps_the_previous_runs_files() {
    let dir = scratch("fails-midway");
    run_ok(&dir, 7, "0.5");
    let before = results(&dir);
    // The next run cannot write more than 1 MB to a file (RLIMIT_FSIZE, SIGXFSZ ignored
    // so that the write fails with EFBIG): its trace fails about a quarter in.
    let mut cmd = Command::new(BIN);
    cmd.args([
        "run",
        "--quiet",
        "--scenario",
        "stand",
        "--seed",
        "8",
        "--duration",
        "10",
    ])
    .arg("--out")
    .arg(&dir);
    // SAFETY: between fork and exec only async-signal-safe calls (setrlimit, signal).
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: 1 << 20,
                rlim_max: 1 << 20,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    let o = cmd.output().expect("run");
    let err = stderr(&o);
    assert!(!o.status.success(), "the run should have failed");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("writing ") && err.contains("trace.csv"),
        "{err}"
    );
    assert!(err.contains("File too large"), "{err}");
    assert!(o.stdout.is_empty(), "no summary for a failed run");
    assert_eq!(results(&dir), before, "the previous run's files changed");
    let left: Vec<_> = fs::read_dir(&dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".partial"))
        .collect();
    assert!(left.is_empty(), "temporaries left: {left:?}");
    assert_one_run(&dir, 7);
    let _ = fs::remove_dir_all(dir);
}

#[test]
fn a_killed_run_leaves_the_previous_runs_files_whole() {
    let dir = scratch("killed");
    run_ok(&dir, 7, "0.5");
    let before = results(&dir);
    let mut child = Command::new(BIN)
        .args([
            "run",
            "--quiet",
            "--scenario",
            "stand",
            "--seed",
            "8",
            "--duration",
            "600",
        ])
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start");
    // Kill it once it has written a good part of a trace (wherever it writes it).
    let start = Instant::now();
    let written = |d: &Path| -> u64 {
        fs::read_dir(d)
            .map(|it| {
                it.flatten()
                    .filter(|e| e.file_name().to_string_lossy().contains("trace.csv"))
                    .filter_map(|e| e.metadata().ok())
                    .map(|m| m.len())
                    .max()
                    .unwrap_or(0)
            })
            .unwrap_or(0)
    };
    let old_trace = before
        .iter()
        .find(|(n, _)| n == "trace.csv")
        .expect("trace")
        .1
        .len() as u64;
    while written(&dir) <= 4 * old_trace {
        assert!(child.try_wait().expect("wait").is_none(), "run ended early");
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "run wrote no trace"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().expect("SIGKILL");
    child.wait().expect("reap");
    assert_eq!(
        results(&dir),
        before,
        "a killed run changed the previous run's files"
    );
    assert!(strays(&dir).is_empty(), "{:?}", strays(&dir));
    // The next run clears what the killed one left and puts in a whole set of its own.
    run_ok(&dir, 9, "0.3");
    assert_one_run(&dir, 9);
    let left: Vec<_> = fs::read_dir(&dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".partial"))
        .collect();
    assert!(left.is_empty(), "stale temporaries: {left:?}");
    let _ = fs::remove_dir_all(dir);
}

#[test]
fn io_errors_name_the_path_and_the_action() {
    let dir = scratch("io-error");
    fs::create_dir_all(&dir).expect("mkdir");
    let blocker = dir.join("a-file");
    fs::write(&blocker, b"not a folder").expect("write");
    let out = blocker.join("out");
    let o = sim(
        &[
            "run",
            "--quiet",
            "--duration",
            "0.1",
            "--scenario",
            "stand",
            "--out",
            out.to_str().expect("utf-8"),
        ],
        Duration::from_secs(30),
    );
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains(&format!("creating the output folder {}", out.display())),
        "{err}"
    );
    let _ = fs::remove_dir_all(dir);
}

/// Peak resident memory (bytes) of `biped-sim ARGS`, from the kernel's accounting of the
/// child (`wait4`'s `ru_maxrss`).
// wait4 reaps the child; std's `wait` cannot report its resource usage.
#[allow(clippy::zombie_processes)]
fn peak_rss(args: &[&str]) -> u64 {
    let child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start");
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: an all-zero rusage is valid; wait4 writes it and the status.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid, "wait4");
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "{args:?}"
    );
    usage.ru_maxrss as u64 * 1024
}

#[test]
fn memory_does_not_grow_with_the_duration() {
    let dir = scratch("memory");
    let out = dir.to_str().expect("utf-8");
    let common = [
        "run",
        "--quiet",
        "--scenario",
        "stand",
        "--trace-every",
        "1000",
        "--out",
        out,
    ];
    let short = peak_rss(&[&common[..], &["--duration", "20"]].concat());
    let long = peak_rss(&[&common[..], &["--duration", "300"]].concat());
    println!(
        "peak resident: {:.1} MB for 20 s simulated, {:.1} MB for 300 s",
        short as f64 / 1e6,
        long as f64 / 1e6
    );
    // Keeping every period (as before) costs ~0.2 MB per simulated second: 60 MB here.
    assert!(long < short + 8_000_000, "grows: {short} -> {long} bytes");
    assert!(long < 50_000_000, "{long} bytes");
    let _ = fs::remove_dir_all(dir);
}
