//! A sweep's result table: one CSV row per run, and the survival statistics and map
//! cells gathered from the rows in run order.
//!
//! Numbers are written with Rust's shortest round-trip formatting, so a row read back
//! holds exactly the values written: `sweep merge` rebuilds the statistics from the
//! shards' text and gets the same bits one machine does.

use serde::Serialize;

use super::spec::{Design, Param};

/// What became of one run.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The run finished.
    Done(Verdict),
    /// The run had no result (a plant error, a refused configuration): why.
    Error(String),
}

/// The verdict of a finished run.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// When it fell (s), if it did.
    pub fell_at: Option<f64>,
    /// Simulated time (s), shorter than the duration after a fall.
    pub sim_time: f64,
    /// Largest torso tilt (deg).
    pub max_tilt_deg: f64,
    /// Lowest hip height above the ground (m).
    pub min_hip_height: f64,
    /// Largest horizontal torso excursion (m).
    pub max_torso_excursion: f64,
    /// The controller's last mode.
    pub mode: String,
    /// Its latched fault, if any.
    pub fault: Option<String>,
    /// Frames lost on the bus.
    pub frames_lost: u64,
    /// Periods in which the plant held its state.
    pub plant_held_periods: u64,
}

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// The run's index in the sweep.
    pub run: u64,
    /// Its seed.
    pub seed: u64,
    /// The swept parameters' values ([`Design::params`] order).
    pub values: Vec<f64>,
    /// What became of it.
    pub outcome: Outcome,
}

/// The outcome columns after `run`, `seed` and the parameters.
const COLUMNS: [&str; 11] = [
    "status",
    "fell_at_s",
    "sim_time_s",
    "max_tilt_deg",
    "min_hip_height_m",
    "max_torso_excursion_m",
    "mode",
    "fault",
    "frames_lost",
    "plant_held_periods",
    "error",
];

/// The table's header line (no newline) for a design.
pub fn header(design: &Design) -> String {
    let mut h = vec!["run", "seed"];
    let params = design.params();
    h.extend(params.iter().map(|p| p.name()));
    h.extend(COLUMNS);
    h.join(",")
}

/// A text field, quoted when it holds a comma or a quote; line breaks become spaces.
fn text_field(s: &str) -> String {
    let s = s.replace(['\n', '\r'], " ");
    if s.contains([',', '"']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

/// Splits a CSV line into fields (quotes as [`text_field`] writes them).
fn split_fields(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut cur = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    let mut at_start = true;
    while let Some(c) = chars.next() {
        if quoted {
            if c == '"' {
                if chars.peek() == Some(&'"') {
                    chars.next();
                    cur.push('"');
                } else {
                    quoted = false;
                }
            } else {
                cur.push(c);
            }
        } else if c == ',' {
            fields.push(std::mem::take(&mut cur));
            at_start = true;
            continue;
        } else if c == '"' && at_start {
            quoted = true;
        } else if c == '"' {
            return Err("a quote inside an unquoted field".into());
        } else {
            cur.push(c);
        }
        at_start = false;
    }
    if quoted {
        return Err("an unterminated quote".into());
    }
    fields.push(cur);
    Ok(fields)
}

impl RunRow {
    /// The row as a CSV line (no newline).
    pub fn to_line(&self) -> String {
        let mut f: Vec<String> = vec![self.run.to_string(), self.seed.to_string()];
        f.extend(self.values.iter().map(|v| v.to_string()));
        match &self.outcome {
            Outcome::Done(v) => {
                f.push(if v.fell_at.is_some() { "fell" } else { "stood" }.into());
                f.push(v.fell_at.map(|t| t.to_string()).unwrap_or_default());
                f.push(v.sim_time.to_string());
                f.push(v.max_tilt_deg.to_string());
                f.push(v.min_hip_height.to_string());
                f.push(v.max_torso_excursion.to_string());
                f.push(text_field(&v.mode));
                f.push(text_field(v.fault.as_deref().unwrap_or("")));
                f.push(v.frames_lost.to_string());
                f.push(v.plant_held_periods.to_string());
                f.push(String::new());
            }
            Outcome::Error(e) => {
                f.push("error".into());
                f.extend(std::iter::repeat_n(String::new(), 9));
                f.push(text_field(e));
            }
        }
        f.join(",")
    }

    /// Reads a line [`RunRow::to_line`] wrote for a sweep of `params`.
    pub fn parse(line: &str, params: &[Param]) -> Result<RunRow, String> {
        let f = split_fields(line)?;
        let want = 2 + params.len() + COLUMNS.len();
        if f.len() != want {
            return Err(format!("{} fields, expected {want}", f.len()));
        }
        let int = |i: usize, what: &str| -> Result<u64, String> {
            f[i].parse()
                .map_err(|_| format!("{what} '{}' is not a whole number", f[i]))
        };
        let real = |i: usize, what: &str| -> Result<f64, String> {
            f[i].parse()
                .map_err(|_| format!("{what} '{}' is not a number", f[i]))
        };
        let run = int(0, "run")?;
        let seed = int(1, "seed")?;
        let values = params
            .iter()
            .enumerate()
            .map(|(k, p)| real(2 + k, p.name()))
            .collect::<Result<Vec<_>, _>>()?;
        let c = 2 + params.len();
        let outcome = match f[c].as_str() {
            "error" => Outcome::Error(f[c + 10].clone()),
            status @ ("stood" | "fell") => {
                let fell_at = if status == "fell" {
                    Some(real(c + 1, "fell_at_s")?)
                } else if f[c + 1].is_empty() {
                    None
                } else {
                    return Err("a fall time on a run that stood".into());
                };
                Outcome::Done(Verdict {
                    fell_at,
                    sim_time: real(c + 2, "sim_time_s")?,
                    max_tilt_deg: real(c + 3, "max_tilt_deg")?,
                    min_hip_height: real(c + 4, "min_hip_height_m")?,
                    max_torso_excursion: real(c + 5, "max_torso_excursion_m")?,
                    mode: f[c + 6].clone(),
                    fault: Some(f[c + 7].clone()).filter(|s| !s.is_empty()),
                    frames_lost: int(c + 8, "frames_lost")?,
                    plant_held_periods: int(c + 9, "plant_held_periods")?,
                })
            }
            other => return Err(format!("status '{other}' is not stood, fell or error")),
        };
        Ok(RunRow {
            run,
            seed,
            values,
            outcome,
        })
    }
}

/// One axis of the robustness map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapAxis {
    /// The parameter ("" for the axis of a sweep with fewer parameters).
    pub param: String,
    /// Its unit.
    pub unit: String,
    /// Cell edges or centres as labels: a grid axis's values, a sampled axis's bin edges.
    pub labels: Vec<f64>,
    /// Whether `labels` are bin edges (one more than the cells) rather than values.
    pub binned: bool,
    #[serde(skip)]
    column: Option<usize>,
    #[serde(skip)]
    lo: f64,
    #[serde(skip)]
    hi: f64,
}

/// Bins of a sampled parameter on the map.
const BINS: usize = 20;

impl MapAxis {
    fn none() -> MapAxis {
        MapAxis {
            param: String::new(),
            unit: String::new(),
            labels: vec![0.0],
            binned: false,
            column: None,
            lo: 0.0,
            hi: 0.0,
        }
    }

    /// The axis of parameter `k` of a design.
    fn of(design: &Design, k: usize) -> MapAxis {
        let g = design.grid.len();
        if k < g {
            let a = &design.grid[k];
            MapAxis {
                param: a.param.name().into(),
                unit: a.param.unit().into(),
                labels: (0..a.points).map(|i| a.value(i)).collect(),
                binned: false,
                column: Some(k),
                lo: a.lo,
                hi: a.hi,
            }
        } else {
            let a = &design.sample[k - g];
            MapAxis {
                param: a.param.name().into(),
                unit: a.param.unit().into(),
                labels: (0..=BINS)
                    .map(|i| a.lo + (a.hi - a.lo) * (i as f64 / BINS as f64))
                    .collect(),
                binned: true,
                column: Some(k),
                lo: a.lo,
                hi: a.hi,
            }
        }
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        if self.binned {
            self.labels.len() - 1
        } else {
            self.labels.len()
        }
    }

    fn cell(&self, values: &[f64]) -> usize {
        let Some(v) = self.column.and_then(|c| values.get(c)) else {
            return 0;
        };
        let n = self.cells();
        if n <= 1 || self.hi <= self.lo {
            return 0;
        }
        let x = (v - self.lo) / (self.hi - self.lo);
        let i = if self.binned {
            (x * n as f64).floor()
        } else {
            (x * (n - 1) as f64).round()
        };
        (i.max(0.0) as usize).min(n - 1)
    }
}

/// Survival statistics of a sweep, gathered row by row in run order.
#[derive(Debug, Clone, Serialize)]
pub struct Statistics {
    /// Runs counted.
    pub runs: u64,
    /// Runs that stood for the whole duration.
    pub stood: u64,
    /// Runs that fell.
    pub fell: u64,
    /// Runs without a result.
    pub errors: u64,
    /// `stood / (stood + fell)`; `null` without a finished run.
    pub survival_fraction: Option<f64>,
    /// Mean fall time of the runs that fell (s).
    pub mean_fall_time_s: Option<f64>,
    /// Largest torso tilt of all finished runs (deg).
    pub max_tilt_deg: Option<f64>,
    /// Runs whose controller latched a fault.
    pub controller_faults: u64,
    /// The robustness map: x axis.
    pub map_x: MapAxis,
    /// y axis.
    pub map_y: MapAxis,
    /// Finished runs per cell, `[y][x]`.
    pub map_runs: Vec<Vec<u64>>,
    /// Runs that stood per cell, `[y][x]`.
    pub map_stood: Vec<Vec<u64>>,
    #[serde(skip)]
    fall_time_sum: f64,
}

impl Statistics {
    /// Empty statistics with the map's axes chosen for a design: push time across and
    /// push magnitude up when both are swept, else the first two swept parameters.
    pub fn new(design: &Design) -> Statistics {
        let params = design.params();
        let find = |p| params.iter().position(|&q| q == p);
        let (x, y) = match (find(Param::PushTime), find(Param::PushNs)) {
            (Some(x), Some(y)) => (Some(x), Some(y)),
            _ => {
                let mut it = 0..params.len();
                (it.next(), it.next())
            }
        };
        let axis = |k: Option<usize>| k.map_or_else(MapAxis::none, |k| MapAxis::of(design, k));
        let (map_x, map_y) = (axis(x), axis(y));
        let zeros = vec![vec![0; map_x.cells()]; map_y.cells()];
        Statistics {
            runs: 0,
            stood: 0,
            fell: 0,
            errors: 0,
            survival_fraction: None,
            mean_fall_time_s: None,
            max_tilt_deg: None,
            controller_faults: 0,
            map_x,
            map_y,
            map_runs: zeros.clone(),
            map_stood: zeros,
            fall_time_sum: 0.0,
        }
    }

    /// Counts a row.
    pub fn add(&mut self, row: &RunRow) {
        self.runs += 1;
        let Outcome::Done(v) = &row.outcome else {
            self.errors += 1;
            return;
        };
        let (cx, cy) = (self.map_x.cell(&row.values), self.map_y.cell(&row.values));
        self.map_runs[cy][cx] += 1;
        match v.fell_at {
            Some(t) => {
                self.fell += 1;
                self.fall_time_sum += t;
            }
            None => {
                self.stood += 1;
                self.map_stood[cy][cx] += 1;
            }
        }
        if v.fault.is_some() {
            self.controller_faults += 1;
        }
        self.max_tilt_deg = Some(
            self.max_tilt_deg
                .map_or(v.max_tilt_deg, |m| m.max(v.max_tilt_deg)),
        );
        let done = self.stood + self.fell;
        self.survival_fraction = Some(self.stood as f64 / done as f64);
        self.mean_fall_time_s = (self.fell > 0).then(|| self.fall_time_sum / self.fell as f64);
    }
}
