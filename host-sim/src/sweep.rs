//! `sweep`: many closed-loop runs over a grid or a random sample of scenario parameters
//! and seeds, on every core, with one result row per run, a survival summary and a
//! robustness map; sliced into shards for many machines and merged back.
//!
//! Every run is deterministic in its seed and parameters, and its index alone decides
//! both ([`spec::Design::point`]). The runs go in chunks over a rayon pool; a chunk's
//! rows are collected in index order before they are written, so the table is the
//! same whatever the threads' timing and their number. The three files
//! (`runs.csv`, `summary.json`, `map.svg`) are written under temporary names and put in
//! place together at the end ([`crate::output`]). Shard `K/N` runs the indices
//! `i % N == K`; [`merge`] reads `N` shards' tables in the same round-robin order and
//! writes byte for byte what one machine running the whole sweep writes.

pub mod map;
pub mod spec;
pub mod table;

use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use crate::firmware::FirmwareController;
use crate::output::{OutputDir, PathError};
use crate::run::{simulate, thread_cpu_time, RunOptions};
use spec::{Design, Shard, SpecError, SweepSpec};
use table::{header, Outcome, RunRow, Statistics, Verdict};

/// Runs handed to the pool at a time: enough to keep every core busy past the uneven
/// run times (a fall ends a run early), few enough that memory stays flat.
const CHUNK: usize = 1024;

/// Why a sweep or a merge failed.
#[derive(Debug)]
pub enum SweepError {
    /// A flag out of range.
    Spec(SpecError),
    /// Reading or writing a file.
    Io(PathError),
    /// Shards that do not make one sweep, or a table that is not one of ours.
    Merge(String),
}

impl fmt::Display for SweepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SweepError::Spec(e) => write!(f, "{e}"),
            SweepError::Io(e) => write!(f, "{e}"),
            SweepError::Merge(e) => write!(f, "sweep merge: {e}"),
        }
    }
}

impl std::error::Error for SweepError {}

impl From<SpecError> for SweepError {
    fn from(e: SpecError) -> Self {
        SweepError::Spec(e)
    }
}

impl From<PathError> for SweepError {
    fn from(e: PathError) -> Self {
        SweepError::Io(e)
    }
}

/// How fast a sweep went (printed, never written into its files: those depend on
/// nothing but the spec).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Throughput {
    /// Runs done.
    pub runs: u64,
    /// Worker threads.
    pub jobs: usize,
    /// Wall time of the whole sweep (s).
    pub wall_time: f64,
    /// Simulated time of all runs (s).
    pub sim_time: f64,
    /// CPU time of all runs' loops, summed over threads (s).
    pub cpu_time: f64,
    /// CPU time of the one thread that writes the rows and the files, outside the pool
    /// (s): the serial part, which bounds the speed-up on more cores (Amdahl).
    pub serial_cpu_time: f64,
    /// The longest run of each chunk summed (CPU s): at worst, each chunk ends with that
    /// run alone on one core while the others wait for the next chunk.
    pub chunk_tail_cpu_time: f64,
}

impl Throughput {
    /// One line for the terminal.
    pub fn text(&self) -> String {
        let per = |a: f64, b: f64| if b > 0.0 { a / b } else { 0.0 };
        let serial = per(self.serial_cpu_time, self.cpu_time + self.serial_cpu_time);
        let amdahl = 1.0 / (serial + (1.0 - serial) / 2.0);
        // Greedy scheduling of a chunk on 2 cores ends at most half its longest run
        // after the ideal split.
        let one = self.cpu_time + self.serial_cpu_time;
        let worst = per(
            one,
            self.cpu_time / 2.0 + self.chunk_tail_cpu_time / 2.0 + self.serial_cpu_time,
        );
        format!(
            "{} runs on {} threads in {:.2} s wall: {:.1} runs/s, {:.0}x real time in all, {:.0}x real time per core (CPU of the run loops); serial part {:.2} % of the CPU time: 2 cores give {worst:.2}x to {amdahl:.2}x the throughput of 1 (from the measured CPU times, whatever the host's load)",
            self.runs,
            self.jobs,
            self.wall_time,
            per(self.runs as f64, self.wall_time),
            per(self.sim_time, self.wall_time),
            per(self.sim_time, self.cpu_time),
            100.0 * serial,
        )
    }
}

/// The contents of a sweep's `summary.json`.
#[derive(Debug, Serialize)]
struct SummaryFile<'a> {
    design: &'a Design,
    /// The slice this folder holds; `null` for the whole sweep (one machine or merged).
    shard: Option<Shard>,
    statistics: &'a Statistics,
}

/// A sweep's output folder being written: the table streamed to its temporary, the
/// statistics gathered from the same rows.
struct TableOut {
    out: OutputDir,
    csv: BufWriter<File>,
    csv_tmp: PathBuf,
    stats: Statistics,
    params: Vec<spec::Param>,
}

impl TableOut {
    fn open(dir: &Path, design: &Design) -> Result<TableOut, SweepError> {
        let mut out = OutputDir::open(dir)?;
        let (file, csv_tmp) = out.create("runs.csv")?;
        let mut t = TableOut {
            out,
            csv: BufWriter::new(file),
            csv_tmp,
            stats: Statistics::new(design),
            params: design.params(),
        };
        let h = header(design);
        t.line(&h)?;
        Ok(t)
    }

    fn io_err(&self, action: &'static str, e: io::Error) -> SweepError {
        SweepError::Io(PathError {
            for_file: Some(self.out.path("runs.csv")),
            ..PathError::new(action, &self.csv_tmp, e)
        })
    }

    fn line(&mut self, line: &str) -> Result<(), SweepError> {
        writeln!(self.csv, "{line}").map_err(|e| self.io_err("writing", e))
    }

    /// Writes a row and counts it as it reads back, so that one machine and a merge
    /// count the very same values.
    fn push(&mut self, row: &RunRow) -> Result<(), SweepError> {
        let line = row.to_line();
        let back = RunRow::parse(&line, &self.params).map_err(|e| {
            SweepError::Merge(format!("run {}: its row does not read back: {e}", row.run))
        })?;
        self.stats.add(&back);
        self.line(&line)
    }

    fn finish(mut self, design: &Design, shard: Option<Shard>) -> Result<Statistics, SweepError> {
        self.csv.flush().map_err(|e| self.io_err("writing", e))?;
        let (csv, tmp) = (self.csv, self.csv_tmp.clone());
        let file = csv
            .into_inner()
            .map_err(|e| SweepError::Io(PathError::new("writing", &tmp, e.into_error())))?;
        file.sync_all()
            .map_err(|e| SweepError::Io(PathError::new("syncing", &tmp, e)))?;
        let mut heading = format!(
            "biped-sim sweep: scenario {}, {} runs",
            design.scenario, self.stats.runs
        );
        if let Some(s) = shard {
            heading.push_str(&format!(" (shard {s})"));
        }
        if let Some(f) = self.stats.survival_fraction {
            heading.push_str(&format!(", {:.1} % stood", 100.0 * f));
        }
        self.out
            .write("map.svg", map::render(&self.stats, &heading).as_bytes())?;
        let summary = SummaryFile {
            design,
            shard,
            statistics: &self.stats,
        };
        let path = self.out.path("summary.json");
        let json = serde_json::to_string_pretty(&summary)
            .map_err(|e| SweepError::Io(PathError::new("encoding", &path, io::Error::other(e))))?;
        // The summary goes last: it marks a whole sweep (or shard) in the folder.
        self.out.write("summary.json", (json + "\n").as_bytes())?;
        self.out.commit()?;
        Ok(self.stats)
    }
}

/// Runs one run of a sweep; returns its row, its simulated time and its loop's CPU
/// time (s).
pub fn run_one(spec: &SweepSpec, i: u64) -> (RunRow, f64, f64) {
    let point = spec.design.point(i);
    let (mut cfg, params, mass_error) = spec.world(&point);
    let row = |outcome| RunRow {
        run: i,
        seed: point.seed,
        values: point.values.clone(),
        outcome,
    };
    // The firmware is built for the nominal robot; the plant gets the mass error.
    let controller = match FirmwareController::new(&cfg) {
        Ok(c) => c,
        Err(e) => return (row(Outcome::Error(format!("firmware: {e}"))), 0.0, 0.0),
    };
    cfg.firmware_params = Some(cfg.plant.params);
    cfg.plant.params.m0 *= (1.0 + mass_error) as f32;
    let opts = RunOptions {
        duration: spec.design.duration,
        out: PathBuf::new(),
        trace_every: 1,
        progress: false,
        stop_after_fall: Some(spec.design.after_fall),
        scenario: spec.scenario,
        params,
    };
    match simulate(cfg, &opts, Box::new(controller)) {
        Ok(s) => {
            let v = Verdict {
                fell_at: s.fell_at,
                sim_time: s.sim_time,
                max_tilt_deg: s.max_tilt_deg,
                min_hip_height: s.min_hip_height,
                max_torso_excursion: s.max_torso_excursion,
                mode: format!("{:?}", s.controller.mode),
                fault: s
                    .controller
                    .fault
                    .as_ref()
                    .map(|f| format!("{:?} at {} s", f.reason, f.time)),
                frames_lost: s.frames_lost,
                plant_held_periods: s.world.plant_held_periods,
            };
            (row(Outcome::Done(v)), s.sim_time, s.cpu_time)
        }
        Err(e) => (row(Outcome::Error(e.to_string())), 0.0, 0.0),
    }
}

/// Runs a sweep's shard on `jobs` threads and writes `runs.csv`, `summary.json` and
/// `map.svg` into `out`. A run without a result is a row with status `error`, not the
/// end of the sweep.
pub fn run_sweep(
    spec: &SweepSpec,
    shard: Shard,
    jobs: usize,
    out: &Path,
) -> Result<(Statistics, Throughput), SweepError> {
    let jobs = jobs.max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| {
            SweepError::Spec(SpecError {
                flag: "--jobs".into(),
                value: jobs.to_string(),
                reason: format!("cannot start that many threads: {e}"),
            })
        })?;
    let design = &spec.design;
    let mut table = TableOut::open(out, design)?;
    let start = Instant::now();
    let mut tp = Throughput {
        jobs,
        ..Throughput::default()
    };
    let mut runs = shard.runs(design.runs).peekable();
    while runs.peek().is_some() {
        let chunk: Vec<u64> = runs.by_ref().take(CHUNK).collect();
        // An indexed parallel collect keeps the index order, whatever the timing.
        let rows: Vec<(RunRow, f64, f64)> =
            pool.install(|| chunk.par_iter().map(|&i| run_one(spec, i)).collect());
        let serial_start = thread_cpu_time();
        tp.chunk_tail_cpu_time += rows.iter().map(|r| r.2).fold(0.0, f64::max);
        for (row, sim, cpu) in &rows {
            table.push(row)?;
            tp.runs += 1;
            tp.sim_time += sim;
            tp.cpu_time += cpu;
        }
        tp.serial_cpu_time += thread_cpu_time() - serial_start;
    }
    let serial_start = thread_cpu_time();
    let shard = (shard != Shard::ALL).then_some(shard);
    let stats = table.finish(design, shard)?;
    tp.serial_cpu_time += thread_cpu_time() - serial_start;
    tp.wall_time = start.elapsed().as_secs_f64();
    Ok((stats, tp))
}

/// One shard's folder opened for a merge.
struct ShardIn {
    dir: PathBuf,
    lines: io::Lines<BufReader<File>>,
    line_no: u64,
}

fn read_summary(dir: &Path) -> Result<(Design, Option<Shard>), SweepError> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|e| PathError::new("reading", &path, e))?;
    let bad = |why: String| SweepError::Merge(format!("{}: {why}", path.display()));
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let design: Design = serde_json::from_value(v.get("design").cloned().unwrap_or_default())
        .map_err(|e| bad(format!("no sweep design in it: {e}")))?;
    design
        .validate()
        .map_err(|e| bad(format!("its sweep design is not one a sweep writes: {e}")))?;
    let shard: Option<Shard> = serde_json::from_value(v.get("shard").cloned().unwrap_or_default())
        .map_err(|e| bad(format!("its shard is not K/N: {e}")))?;
    Ok((design, shard))
}

/// Combines the folders of every shard of one sweep (in any order) into `out`: the same
/// `runs.csv`, `summary.json` and `map.svg` one machine running the whole sweep writes.
/// Refuses shards of different sweeps, a missing or repeated shard, and a table whose
/// rows are not exactly its shard's runs.
pub fn merge(shards: &[PathBuf], out: &Path) -> Result<Statistics, SweepError> {
    let Some(first) = shards.first() else {
        return Err(SweepError::Merge("no shard folders given".into()));
    };
    let (design, _) = read_summary(first)?;
    let mut slots: Vec<Option<ShardIn>> = Vec::new();
    let mut count = None;
    for dir in shards {
        let (d, shard) = read_summary(dir)?;
        if d != design {
            return Err(SweepError::Merge(format!(
                "{} holds a different sweep than {} (its design in summary.json differs)",
                dir.display(),
                first.display()
            )));
        }
        let shard = shard.unwrap_or(Shard::ALL);
        if shard.count == 0 || shard.index >= shard.count {
            return Err(SweepError::Merge(format!(
                "{}: shard {shard} is not K/N with K < N",
                dir.display()
            )));
        }
        match count {
            None => {
                count = Some(shard.count);
                slots = (0..shard.count).map(|_| None).collect();
            }
            Some(n) if n != shard.count => {
                return Err(SweepError::Merge(format!(
                    "{} is shard {shard}, but {} is one of {n}",
                    dir.display(),
                    first.display()
                )))
            }
            Some(_) => {}
        }
        let Some(slot) = slots.get_mut(shard.index as usize) else {
            return Err(SweepError::Merge(format!(
                "{}: shard {shard}",
                dir.display()
            )));
        };
        if let Some(other) = slot {
            return Err(SweepError::Merge(format!(
                "shard {shard} given twice: {} and {}",
                other.dir.display(),
                dir.display()
            )));
        }
        let path = dir.join("runs.csv");
        let file = File::open(&path).map_err(|e| PathError::new("reading", &path, e))?;
        let mut s = ShardIn {
            dir: dir.clone(),
            lines: BufReader::new(file).lines(),
            line_no: 0,
        };
        let h = next_line(&mut s)?;
        if h.as_deref() != Some(header(&design).as_str()) {
            return Err(SweepError::Merge(format!(
                "{}: its header is not this sweep's",
                path.display()
            )));
        }
        *slot = Some(s);
    }
    let missing: Vec<String> = slots
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(k, _)| k.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(SweepError::Merge(format!(
            "shards {} of {} are missing",
            missing.join(", "),
            slots.len()
        )));
    }
    let mut ins: Vec<ShardIn> = slots.into_iter().flatten().collect();
    let n = ins.len() as u64;
    let params = design.params();
    let mut table = TableOut::open(out, &design)?;
    for i in 0..design.runs {
        let Some(s) = ins.get_mut((i % n) as usize) else {
            return Err(SweepError::Merge("no shards".into()));
        };
        let at = |s: &ShardIn| format!("{}/runs.csv line {}", s.dir.display(), s.line_no);
        let Some(line) = next_line(s)? else {
            return Err(SweepError::Merge(format!("{}: ends before run {i}", at(s))));
        };
        let row = RunRow::parse(&line, &params)
            .map_err(|e| SweepError::Merge(format!("{}: {e}", at(s))))?;
        let p = design.point(i);
        let same_values = row.values.len() == p.values.len()
            && row
                .values
                .iter()
                .zip(&p.values)
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if row.run != i || row.seed != p.seed || !same_values {
            return Err(SweepError::Merge(format!(
                "{}: expected run {i} (seed {}), found run {} (seed {}) or other parameters",
                at(s),
                p.seed,
                row.run,
                row.seed
            )));
        }
        table.push(&row)?;
    }
    for s in &mut ins {
        if next_line(s)?.is_some() {
            return Err(SweepError::Merge(format!(
                "{}/runs.csv line {}: rows beyond the sweep's {} runs",
                s.dir.display(),
                s.line_no,
                design.runs
            )));
        }
    }
    table.finish(&design, None)
}

fn next_line(s: &mut ShardIn) -> Result<Option<String>, SweepError> {
    match s.lines.next() {
        None => Ok(None),
        Some(Ok(l)) => {
            s.line_no += 1;
            Ok(Some(l))
        }
        Some(Err(e)) => Err(SweepError::Io(PathError::new(
            "reading",
            &s.dir.join("runs.csv"),
            e,
        ))),
    }
}
