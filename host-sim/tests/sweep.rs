//! `biped-sim sweep`: the same spec gives the same files (twice, on one thread or two);
//! four shards merged give byte for byte the files of one machine; every run is in
//! exactly one shard; hostile spec values and shards that do not make one sweep are
//! refused with a message naming the flag or the folder.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use biped_host_sim::sweep::spec::{Design, GridAxis, Param, SampledAxis, Shard};
use biped_host_sim::sweep::table::{Outcome, RunRow, Verdict};

const BIN: &str = env!("CARGO_BIN_EXE_biped-sim");
const FILES: [&str; 3] = ["runs.csv", "summary.json", "map.svg"];

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("biped-sweep-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    d
}

fn sim(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .output()
        .expect("start biped-sim")
}

fn ok(args: &[&str]) -> String {
    let o = sim(args);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "biped-sim {args:?} failed: {}\n{text}",
        String::from_utf8_lossy(&o.stderr)
    );
    text
}

/// A small sweep: push magnitude on a grid (both directions, some falls), the IMU's
/// noise sampled at random, two seeds: 5 x 2 x 2 = 20 runs of 1.6 s.
const SPEC: &[&str] = &[
    "--grid",
    "push-ns=-11:11:5",
    "--sample",
    "imu-noise=0:3",
    "--samples",
    "2",
    "--seeds",
    "2",
    "--push-time",
    "1.0",
    "--duration",
    "1.6",
    "--after-fall",
    "0.05",
];

fn sweep(out: &Path, extra: &[&str]) -> String {
    let mut args = vec!["sweep", "--out", out.to_str().expect("utf-8")];
    args.extend_from_slice(SPEC);
    args.extend_from_slice(extra);
    ok(&args)
}

fn assert_same_files(a: &Path, b: &Path) {
    for f in FILES {
        let x = fs::read(a.join(f)).expect("read");
        let y = fs::read(b.join(f)).expect("read");
        assert!(
            x == y,
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn four_shards_merged_are_byte_for_byte_one_machine() {
    let root = scratch("merge");
    let whole = root.join("whole");
    println!("{}", sweep(&whole, &[]));
    let csv = fs::read_to_string(whole.join("runs.csv")).expect("runs.csv");
    // Header and 20 rows; both verdicts present, so the map has something to show.
    assert_eq!(csv.lines().count(), 21, "{csv}");
    assert!(csv.contains(",stood,") && csv.contains(",fell,"), "{csv}");

    let mut shards = Vec::new();
    for k in 0..4 {
        let d = root.join(format!("shard{k}"));
        sweep(&d, &["--shard", &format!("{k}/4"), "--jobs", "1"]);
        let rows = fs::read_to_string(d.join("runs.csv")).expect("shard rows");
        assert_eq!(rows.lines().count(), 1 + 5, "shard {k}: {rows}");
        // A shard's own files say which slice they are: not the whole sweep's.
        assert_ne!(
            fs::read(d.join("summary.json")).expect("summary"),
            fs::read(whole.join("summary.json")).expect("summary")
        );
        shards.push(d);
    }
    // Given in any order.
    shards.swap(0, 3);
    let merged = root.join("merged");
    let mut args = vec!["sweep", "merge", "--out", merged.to_str().expect("utf-8")];
    args.extend(shards.iter().map(|d| d.to_str().expect("utf-8")));
    println!("{}", ok(&args));
    assert_same_files(&whole, &merged);
    let _ = fs::remove_dir_all(&root);
}

#[test]
fn the_same_spec_gives_the_same_files_on_one_thread_or_two() {
    let root = scratch("determinism");
    let (a, b, c) = (root.join("a"), root.join("b"), root.join("c"));
    println!("jobs 2: {}", sweep(&a, &["--jobs", "2"]));
    println!("jobs 2 again: {}", sweep(&b, &["--jobs", "2"]));
    println!("jobs 1: {}", sweep(&c, &["--jobs", "1"]));
    assert_same_files(&a, &b);
    assert_same_files(&a, &c);
    // Another seed is another sweep.
    let d = root.join("d");
    sweep(&d, &["--seed", "7"]);
    assert_ne!(
        fs::read(a.join("runs.csv")).expect("a"),
        fs::read(d.join("runs.csv")).expect("d")
    );
    let _ = fs::remove_dir_all(&root);
}

#[test]
fn hostile_spec_values_are_refused_by_name() {
    let root = scratch("hostile");
    let out = root.join("out");
    let o = out.to_str().expect("utf-8");
    let cases: &[(&[&str], &str)] = &[
        (&["--grid", "push-ns=nan:1:3"], "--grid"),
        (&["--grid", "push-ns=-inf:1:3"], "--grid"),
        (&["--grid", "push-ns=-100:0:3"], "--grid"),
        (&["--grid", "push-ns=0:1:0"], "--grid"),
        (&["--grid", "push-ns=0:1:-1"], "--grid"),
        (&["--grid", "push-ns=0:1:1e9"], "--grid"),
        (&["--grid", "push-ns=0:1:18446744073709551616"], "--grid"),
        (&["--grid", "push-ns=1:0:3"], "--grid"),
        (&["--grid", "push-ns=0:1:1"], "--grid"),
        (&["--grid", "push-ns=0:0:3"], "--grid"),
        (&["--grid", "push-ns"], "--grid"),
        (&["--grid", "push-ns=0:1"], "--grid"),
        (&["--grid", "bogus=0:1:3"], "--grid"),
        (&["--grid", "push-time=1:5:3"], "--grid"),
        (&["--grid", "fault-time=0.5:1:3"], "--grid"),
        (&["--grid", "bus-loss=0:1.5:3"], "--grid"),
        (&["--grid", "torso-mass-error=-1:0:3"], "--grid"),
        (
            &["--grid", "push-ns=0:1:2", "--grid", "push-ns=0:1:2"],
            "--grid",
        ),
        (
            &[
                "--grid",
                "push-ns=0:1:100000",
                "--grid",
                "push-time=0:1:100000",
            ],
            "--grid",
        ),
        (&["--sample", "imu-noise=3:0"], "--sample"),
        (&["--sample", "imu-noise=0:nan"], "--sample"),
        (&["--sample", "imu-noise=0:1e300"], "--sample"),
        (
            &["--sample", "push-ns=0:1", "--grid", "push-ns=0:1:2"],
            "--sample",
        ),
        (
            &["--sample", "imu-noise=0:1", "--samples", "0"],
            "--samples",
        ),
        (&["--samples", "5"], "--samples"),
        (&["--seeds", "0"], "--seeds"),
        (&["--seeds=-1"], "--seeds"),
        (
            &["--seed", "18446744073709551615", "--seeds", "2"],
            "--seed",
        ),
        (&["--shard", "4/4"], "--shard"),
        (&["--shard", "1/0"], "--shard"),
        (&["--shard", "-1/4"], "--shard"),
        (&["--shard", "x"], "--shard"),
        (&["--jobs", "0"], "--jobs"),
        (&["--duration", "nan"], "--duration"),
        (&["--duration", "0"], "--duration"),
        (&["--after-fall", "inf"], "--after-fall"),
        (&["--push-time", "9", "--duration", "2"], "--push-time"),
    ];
    for (extra, flag) in cases {
        let mut args = vec!["sweep", "--out", o];
        args.extend_from_slice(extra);
        let r = sim(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(&format!("'{flag}")),
            "{args:?} must name {flag}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!out.join("runs.csv").exists(), "{args:?} left a table");
    }
    let _ = fs::remove_dir_all(&root);
}

#[test]
fn merge_refuses_shards_that_are_not_one_sweep() {
    let root = scratch("merge-refusals");
    let shard = |name: &str, k: u64, extra: &[&str]| {
        let d = root.join(name);
        let mut e = vec!["--shard".to_string(), format!("{k}/3")];
        e.extend(extra.iter().map(|s| s.to_string()));
        let e: Vec<&str> = e.iter().map(String::as_str).collect();
        sweep(&d, &e);
        d
    };
    let s0 = shard("s0", 0, &[]);
    let s1 = shard("s1", 1, &[]);
    let s2 = shard("s2", 2, &[]);
    let other = shard("other", 2, &["--seed", "9"]);
    let merged = root.join("merged");
    let m = merged.to_str().expect("utf-8");
    let p = |d: &PathBuf| d.to_str().expect("utf-8").to_string();
    let refuse = |dirs: &[&PathBuf], what: &str| {
        let mut args = vec![
            "sweep".to_string(),
            "merge".into(),
            "--out".into(),
            m.into(),
        ];
        args.extend(dirs.iter().map(|d| p(d)));
        let r = Command::new(BIN).args(&args).output().expect("run");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{args:?} merged");
        assert!(err.contains(what), "{args:?}: wanted '{what}' in: {err}");
        assert!(!merged.join("runs.csv").exists(), "{args:?} left a table");
    };
    refuse(&[&s0, &s1], "shards 2 of 3 are missing");
    refuse(&[&s0, &s1, &s1], "shard 1/3 given twice");
    refuse(&[&s0, &s1, &other], "a different sweep");
    // Rows out of place, cut short or with extra lines: not the shard's runs.
    let csv = fs::read_to_string(s2.join("runs.csv")).expect("rows");
    let mut lines: Vec<&str> = csv.lines().collect();
    lines.swap(1, 2);
    fs::write(s2.join("runs.csv"), lines.join("\n") + "\n").expect("write");
    refuse(&[&s0, &s1, &s2], "expected run 2");
    fs::write(
        s2.join("runs.csv"),
        csv.lines().take(2).collect::<Vec<_>>().join("\n") + "\n",
    )
    .expect("write");
    refuse(&[&s0, &s1, &s2], "ends before run");
    fs::write(s2.join("runs.csv"), csv.clone() + "garbage\n").expect("write");
    refuse(&[&s0, &s1, &s2], "rows beyond");
    let summary = fs::read_to_string(s2.join("summary.json")).expect("summary");
    // A design no sweep writes (it would ask for a map of 10^12 cells).
    let huge = summary.replacen("\"points\": 5", "\"points\": 1000000000000", 1);
    assert_ne!(huge, summary);
    fs::write(s2.join("summary.json"), huge).expect("write");
    refuse(&[&s2, &s0, &s1], "not one a sweep writes");
    fs::write(s2.join("summary.json"), "{ not json").expect("write");
    refuse(&[&s0, &s1, &s2], "not JSON");
    let _ = fs::remove_dir_all(&root);
}

fn design(runs: u64) -> Design {
    Design {
        scenario: "push".into(),
        duration: 4.0,
        after_fall: 0.0,
        grid: vec![GridAxis {
            param: Param::PushNs,
            lo: -10.0,
            hi: 10.0,
            points: 21,
        }],
        sample: vec![SampledAxis {
            param: Param::ImuNoise,
            lo: 0.5,
            hi: 2.0,
        }],
        samples: 3,
        sample_seed: 5,
        seed: 100,
        seeds: 4,
        runs,
        config_fingerprint: "0".into(),
    }
}

#[test]
fn every_run_is_in_exactly_one_shard() {
    for total in [0u64, 1, 2, 3, 7, 20, 63, 64, 65, 1000] {
        for count in [1u64, 2, 3, 4, 5, 7, 16, 64, 1001] {
            let mut seen = vec![0u32; total as usize];
            let mut sum = 0;
            for index in 0..count {
                let s = Shard { index, count };
                let runs: Vec<u64> = s.runs(total).collect();
                assert_eq!(runs.len() as u64, s.len(total), "{s} of {total}");
                assert_eq!(s.is_empty(total), runs.is_empty());
                assert!(runs.windows(2).all(|w| w[0] < w[1]), "{s}: not in order");
                for &i in &runs {
                    assert!(s.contains(i));
                    seen[i as usize] += 1;
                }
                sum += runs.len() as u64;
            }
            assert_eq!(sum, total);
            assert!(
                seen.iter().all(|&n| n == 1),
                "{total} runs over {count} shards"
            );
        }
    }
    // Parsing: K counts from 0 and stays below N.
    assert_eq!(Shard::parse("3/4"), Ok(Shard { index: 3, count: 4 }));
    for bad in [
        "4/4",
        "0/0",
        "1",
        "a/b",
        "-1/2",
        "1/-2",
        "",
        "/",
        "1/2/3",
        "0/2000000",
    ] {
        assert!(Shard::parse(bad).is_err(), "{bad}");
    }
}

#[test]
fn run_points_cover_the_grid_with_every_seed_and_stay_in_range() {
    let d = design(21 * 3 * 4);
    d.validate().expect("a valid design");
    assert!(
        design(21 * 3 * 4 + 1).validate().is_err(),
        "runs must be the product"
    );
    let mut points = std::collections::BTreeSet::new();
    for i in 0..d.runs {
        let p = d.point(i);
        assert_eq!(p.run, i);
        assert_eq!(p.seed, 100 + i % 4);
        assert!((-10.0..=10.0).contains(&p.values[0]));
        assert!((0.5..=2.0).contains(&p.values[1]), "{:?}", p.values);
        // The same point and sample at every seed (common random numbers).
        assert_eq!(p.values, d.point(i - i % 4).values);
        points.insert((p.values[0].to_bits(), p.values[1].to_bits(), p.seed));
    }
    assert_eq!(
        points.len() as u64,
        d.runs,
        "every run is its own point and seed"
    );
    assert_eq!(d.point(0).values[0], -10.0);
    assert_eq!(d.point(d.runs - 1).values[0], 10.0);
}

#[test]
fn a_row_reads_back_exactly() {
    let params = design(1).params();
    let rows = [
        RunRow {
            run: 7,
            seed: 3,
            values: vec![-0.1 + 0.2, 1.0 / 3.0],
            outcome: Outcome::Done(Verdict {
                fell_at: Some(1.2345),
                sim_time: 1.3,
                max_tilt_deg: 34.385_726_772_593_77,
                min_hip_height: 0.733_536_362_648_010_3,
                max_torso_excursion: 1e-300,
                mode: "Safe".into(),
                fault: Some("Joint, \"odd\"\nname at 1 s".into()),
                frames_lost: u64::MAX,
                plant_held_periods: 0,
            }),
        },
        RunRow {
            run: 8,
            seed: 4,
            values: vec![5.0, 0.5],
            outcome: Outcome::Error("plant error at t = 1.000 s: \"x\", y".into()),
        },
    ];
    for r in rows {
        let line = r.to_line();
        let back = RunRow::parse(&line, &params).expect("reads back");
        assert_eq!(back.to_line(), line);
        assert_eq!(back.values, r.values);
        assert_eq!(back.run, r.run);
    }
    for bad in [
        "",
        "1,2",
        "x,1,0,0,stood,,1,1,1,1,Stand,,0,0,",
        "1,1,0,0,maybe,,1,1,1,1,Stand,,0,0,",
    ] {
        assert!(RunRow::parse(bad, &params).is_err(), "{bad}");
    }
}

#[test]
fn a_sweep_run_is_the_run_command_without_its_files() {
    use biped_host_sim::firmware::FirmwareController;
    use biped_host_sim::run::{run, RunOptions};
    use biped_host_sim::scenario::{Scenario, ScenarioParams};
    use biped_host_sim::sweep::run_one;
    use biped_host_sim::sweep::spec::{SweepFlags, SweepSpec};
    use biped_host_sim::world::WorldConfig;

    let spec = SweepSpec::new(SweepFlags {
        scenario: Scenario::Push,
        base: WorldConfig::default(),
        params: ScenarioParams::default(),
        duration: 2.0,
        after_fall: 0.0,
        grid: vec!["push-ns=-9:9:3".into(), "push-time=0.5:1:2".into()],
        sample: vec![],
        samples: 1,
        sample_seed: 1,
        seeds: 1,
    })
    .expect("a valid spec");
    let root = scratch("same-as-run");
    let mut verdicts = Vec::new();
    for i in 0..spec.design.runs {
        let (row, _, _) = run_one(&spec, i);
        let point = spec.design.point(i);
        let (cfg, params, _) = spec.world(&point);
        let opts = RunOptions {
            duration: 2.0,
            out: root.join(i.to_string()),
            trace_every: 1,
            progress: false,
            stop_after_fall: Some(0.0),
            scenario: Scenario::Push,
            params,
        };
        let fw = FirmwareController::new(&cfg).expect("firmware");
        let s = run(cfg, &opts, Box::new(fw)).expect("run");
        let Outcome::Done(v) = row.outcome else {
            panic!("run {i}: {:?}", row.outcome);
        };
        assert_eq!(v.fell_at, s.fell_at, "run {i}");
        assert_eq!(v.sim_time, s.sim_time, "run {i}");
        assert_eq!(v.max_tilt_deg, s.max_tilt_deg, "run {i}");
        assert_eq!(v.min_hip_height, s.min_hip_height, "run {i}");
        assert_eq!(v.max_torso_excursion, s.max_torso_excursion, "run {i}");
        assert_eq!(v.mode, format!("{:?}", s.controller.mode), "run {i}");
        verdicts.push(v.fell_at.is_some());
    }
    // +-9 N s falls, 0 stands: both verdicts are compared.
    assert!(
        verdicts.contains(&true) && verdicts.contains(&false),
        "{verdicts:?}"
    );
    let _ = fs::remove_dir_all(&root);
}

/// One swept parameter draws a survival curve (issue 13: survival against frame loss),
/// not a one-row heat map: one point per value, joined by a line, at the fraction that
/// stood (here 5 values of push magnitude: the big pushes fall, the small ones stand).
#[test]
fn one_swept_parameter_draws_a_survival_curve() {
    let out = scratch("curve");
    ok(&[
        "sweep",
        "--out",
        out.to_str().expect("utf-8"),
        "--grid",
        "push-ns=-11:11:5",
        "--push-time",
        "1.0",
        "--duration",
        "1.6",
        "--after-fall",
        "0.05",
    ]);
    let svg = fs::read_to_string(out.join("map.svg")).expect("map.svg");
    assert!(svg.contains("<polyline"), "{svg}");
    assert_eq!(svg.matches("<circle").count(), 5, "{svg}");
    assert!(svg.contains("push-ns (N s)"), "{svg}");
    // Both ends of the survival axis are drawn, and the big pushes are at 0 %.
    assert!(svg.contains(">100 %<") && svg.contains(">0 %<"), "{svg}");
    assert!(svg.contains("<title>0/1</title>"), "{svg}");
    assert!(svg.contains("<title>1/1</title>"), "{svg}");
    let _ = fs::remove_dir_all(out);
}
