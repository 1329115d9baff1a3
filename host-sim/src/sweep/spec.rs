//! What a sweep runs: the swept parameters (grid axes and randomly sampled ones), the
//! seeds, and how a run's index maps to its parameter values, its seed and its shard.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::devices::ImuConfig;
use crate::scenario::{Scenario, ScenarioParams};
use crate::world::WorldConfig;

/// The most runs one sweep may describe (all shards together).
pub const MAX_RUNS: u64 = 100_000_000;
/// The most points of one grid axis.
pub const MAX_POINTS: u64 = 100_000;
/// The most seeds per parameter point.
pub const MAX_SEEDS: u64 = 1_000_000;
/// The most random samples.
pub const MAX_SAMPLES: u64 = 10_000_000;
/// The most shards.
pub const MAX_SHARDS: u64 = 1_000_000;

/// A sweep specification refused: which flag, which value, and what it must be.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecError {
    /// The flag, e.g. `--grid`.
    pub flag: String,
    /// The value given.
    pub value: String,
    /// What it must be.
    pub reason: String,
}

impl SpecError {
    fn new(flag: &str, value: impl fmt::Display, reason: impl Into<String>) -> Self {
        SpecError {
            flag: flag.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid value '{}' for '{}': {}",
            self.value, self.flag, self.reason
        )
    }
}

impl std::error::Error for SpecError {}

/// A scenario parameter a sweep can vary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Param {
    /// Push impulse at the torso (N s, negative backward), scenario `push`.
    PushNs,
    /// Push time (s), scenario `push`.
    PushTime,
    /// When the faults start (s), scenarios `sensor-fault` and `servo-fault`.
    FaultTime,
    /// Scale of the IMU noise and bias (1 = the default IMU).
    ImuNoise,
    /// Probability of losing each frame on the bus.
    BusLoss,
    /// Servo torque lag time constant (ms).
    ServoTauMs,
    /// Relative error of the plant's torso mass against the firmware's model (0.1 = the
    /// real torso is 10 % heavier than the firmware believes).
    TorsoMassError,
}

impl Param {
    /// Every parameter.
    pub const ALL: [Param; 7] = [
        Param::PushNs,
        Param::PushTime,
        Param::FaultTime,
        Param::ImuNoise,
        Param::BusLoss,
        Param::ServoTauMs,
        Param::TorsoMassError,
    ];

    /// Its name in a spec and in the table's header.
    pub fn name(self) -> &'static str {
        match self {
            Param::PushNs => "push-ns",
            Param::PushTime => "push-time",
            Param::FaultTime => "fault-time",
            Param::ImuNoise => "imu-noise",
            Param::BusLoss => "bus-loss",
            Param::ServoTauMs => "servo-tau-ms",
            Param::TorsoMassError => "torso-mass-error",
        }
    }

    /// Its unit, for the map's axes ("" for a plain number).
    pub fn unit(self) -> &'static str {
        match self {
            Param::PushNs => "N s",
            Param::PushTime | Param::FaultTime => "s",
            Param::ServoTauMs => "ms",
            Param::ImuNoise | Param::BusLoss | Param::TorsoMassError => "",
        }
    }

    /// The parameter called `name`.
    pub fn from_name(name: &str) -> Option<Param> {
        Param::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The values it accepts (inclusive; times are further bounded by the duration).
    pub fn range(self) -> (f64, f64) {
        match self {
            Param::PushNs => (-50.0, 50.0),
            Param::PushTime | Param::FaultTime => (0.0, crate::run::MAX_DURATION_S),
            Param::ImuNoise => (0.0, 100.0),
            Param::BusLoss => (0.0, 1.0),
            Param::ServoTauMs => (0.0, 1000.0),
            Param::TorsoMassError => (-0.5, 1.0),
        }
    }

    /// Which scenarios it means something in.
    fn applies_to(self, scenario: Scenario) -> bool {
        match self {
            Param::PushNs | Param::PushTime => scenario == Scenario::Push,
            Param::FaultTime => {
                matches!(
                    scenario,
                    Scenario::SensorFault | Scenario::ServoFault | Scenario::BusBurst
                )
            }
            _ => true,
        }
    }
}

fn names() -> String {
    Param::ALL.map(Param::name).join(", ")
}

/// One grid axis: `points` evenly spaced values from `lo` to `hi`, both included.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridAxis {
    /// The parameter.
    pub param: Param,
    /// First value.
    pub lo: f64,
    /// Last value.
    pub hi: f64,
    /// How many values.
    pub points: u64,
}

impl GridAxis {
    /// The `i`-th value.
    pub fn value(&self, i: u64) -> f64 {
        if self.points <= 1 {
            self.lo
        } else if i + 1 == self.points {
            self.hi
        } else {
            self.lo + (self.hi - self.lo) * (i as f64 / (self.points - 1) as f64)
        }
    }
}

/// One randomly sampled parameter: uniform over `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampledAxis {
    /// The parameter.
    pub param: Param,
    /// Lowest value.
    pub lo: f64,
    /// Highest value.
    pub hi: f64,
}

fn parse_real(flag: &str, whole: &str, what: &str, s: &str) -> Result<f64, SpecError> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| SpecError::new(flag, whole, format!("{what} '{s}' is not a number")))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(SpecError::new(
            flag,
            whole,
            format!("{what} must be finite"),
        ))
    }
}

fn parse_param(flag: &str, whole: &str, name: &str) -> Result<Param, SpecError> {
    Param::from_name(name.trim()).ok_or_else(|| {
        SpecError::new(
            flag,
            whole,
            format!("unknown parameter '{}' (known: {})", name.trim(), names()),
        )
    })
}

fn check_in_range(flag: &str, whole: &str, p: Param, v: f64) -> Result<(), SpecError> {
    let (lo, hi) = p.range();
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(SpecError::new(
            flag,
            whole,
            format!("{} must be between {lo} and {hi} {}", p.name(), p.unit())
                .trim_end()
                .to_string(),
        ))
    }
}

impl GridAxis {
    /// Parses `NAME=LO:HI:POINTS` (`--grid`).
    pub fn parse(s: &str) -> Result<GridAxis, SpecError> {
        const F: &str = "--grid";
        let (name, rest) = s
            .split_once('=')
            .ok_or_else(|| SpecError::new(F, s, "must be NAME=LO:HI:POINTS"))?;
        let param = parse_param(F, s, name)?;
        let parts: Vec<&str> = rest.split(':').collect();
        let [lo, hi, n] = parts[..] else {
            return Err(SpecError::new(F, s, "must be NAME=LO:HI:POINTS"));
        };
        let lo = parse_real(F, s, "LO", lo)?;
        let hi = parse_real(F, s, "HI", hi)?;
        let points: u64 = n
            .trim()
            .parse()
            .map_err(|_| SpecError::new(F, s, format!("POINTS '{n}' must be a whole number")))?;
        if !(1..=MAX_POINTS).contains(&points) {
            return Err(SpecError::new(
                F,
                s,
                format!("POINTS must be between 1 and {MAX_POINTS}"),
            ));
        }
        if hi < lo {
            return Err(SpecError::new(F, s, "HI must not be below LO"));
        }
        if points == 1 && hi != lo {
            return Err(SpecError::new(F, s, "one point needs LO = HI"));
        }
        if points > 1 && hi == lo {
            return Err(SpecError::new(F, s, "several points need HI above LO"));
        }
        check_in_range(F, s, param, lo)?;
        check_in_range(F, s, param, hi)?;
        Ok(GridAxis {
            param,
            lo,
            hi,
            points,
        })
    }
}

impl SampledAxis {
    /// Parses `NAME=LO:HI` (`--sample`).
    pub fn parse(s: &str) -> Result<SampledAxis, SpecError> {
        const F: &str = "--sample";
        let (name, rest) = s
            .split_once('=')
            .ok_or_else(|| SpecError::new(F, s, "must be NAME=LO:HI"))?;
        let param = parse_param(F, s, name)?;
        let Some((lo, hi)) = rest.split_once(':') else {
            return Err(SpecError::new(F, s, "must be NAME=LO:HI"));
        };
        let lo = parse_real(F, s, "LO", lo)?;
        let hi = parse_real(F, s, "HI", hi)?;
        if hi <= lo {
            return Err(SpecError::new(F, s, "HI must be above LO"));
        }
        check_in_range(F, s, param, lo)?;
        check_in_range(F, s, param, hi)?;
        Ok(SampledAxis { param, lo, hi })
    }
}

/// A slice of a sweep: the runs whose index is `index` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, `0 ..count`.
    pub index: u64,
    /// How many shards.
    pub count: u64,
}

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `K/N` (`--shard`), `0 <= K < N`.
    pub fn parse(s: &str) -> Result<Shard, SpecError> {
        const F: &str = "--shard";
        let why = format!("must be K/N with N between 1 and {MAX_SHARDS} and 0 <= K < N (K counts from 0, like a Slurm array or Kubernetes completion index)");
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| SpecError::new(F, s, why.clone()))?;
        let (Ok(index), Ok(count)) = (k.trim().parse::<u64>(), n.trim().parse::<u64>()) else {
            return Err(SpecError::new(F, s, why));
        };
        if count == 0 || count > MAX_SHARDS || index >= count {
            return Err(SpecError::new(F, s, why));
        }
        Ok(Shard { index, count })
    }

    /// Whether run `i` is in this shard. Round robin rather than blocks: neighbouring
    /// runs (similar pushes, so similar run times) spread over every shard.
    pub fn contains(&self, i: u64) -> bool {
        i % self.count == self.index
    }

    /// The runs of this shard, in order, out of `total`.
    pub fn runs(&self, total: u64) -> impl Iterator<Item = u64> {
        (self.index..total).step_by(self.count.max(1) as usize)
    }

    /// How many runs of `total` are in this shard.
    pub fn len(&self, total: u64) -> u64 {
        if self.index >= total {
            0
        } else {
            (total - self.index).div_ceil(self.count)
        }
    }

    /// Whether this shard has no runs out of `total`.
    pub fn is_empty(&self, total: u64) -> bool {
        self.len(total) == 0
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What identifies a sweep's results: what varies, how often, and a fingerprint of all
/// that stays fixed. Written into every `summary.json`; `sweep merge` only combines
/// shards whose designs are equal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Design {
    /// The scenario.
    pub scenario: String,
    /// Simulated time per run (s).
    pub duration: f64,
    /// A run stops this long after a fall (s).
    pub after_fall: f64,
    /// Grid axes, the first varying slowest.
    pub grid: Vec<GridAxis>,
    /// Randomly sampled parameters.
    pub sample: Vec<SampledAxis>,
    /// Random samples (1 without sampled parameters).
    pub samples: u64,
    /// Seed of the sampling.
    pub sample_seed: u64,
    /// First seed of the runs.
    pub seed: u64,
    /// Seeds per parameter point: the runs use `seed .. seed + seeds`.
    pub seeds: u64,
    /// Runs in the whole sweep.
    pub runs: u64,
    /// FNV-1a (64 bit, hex) of the fixed world configuration and scenario parameters.
    pub config_fingerprint: String,
}

/// A parameter point and seed of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPoint {
    /// The run's index in the sweep.
    pub run: u64,
    /// Its seed.
    pub seed: u64,
    /// The swept parameters' values, grid axes then sampled ones ([`Design::params`]).
    pub values: Vec<f64>,
}

/// SplitMix64: the sample draws depend on nothing but the sample seed and indices.
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Design {
    /// Checks a design read back from a file (`sweep merge`): the bounds a spec's flags
    /// are held to, and `runs` the product of the axes, samples and seeds. What is wrong.
    pub fn validate(&self) -> Result<(), String> {
        for a in &self.grid {
            let (lo, hi) = a.param.range();
            let ok = (1..=MAX_POINTS).contains(&a.points)
                && a.lo.is_finite()
                && a.hi.is_finite()
                && lo <= a.lo
                && a.lo <= a.hi
                && a.hi <= hi
                && (a.points == 1) == (a.lo == a.hi);
            if !ok {
                return Err(format!("grid axis {} is out of range", a.param.name()));
            }
        }
        for a in &self.sample {
            let (lo, hi) = a.param.range();
            if !(a.lo.is_finite() && a.hi.is_finite() && lo <= a.lo && a.lo < a.hi && a.hi <= hi) {
                return Err(format!("sampled axis {} is out of range", a.param.name()));
            }
        }
        let params = self.params();
        if params
            .iter()
            .enumerate()
            .any(|(i, p)| params[..i].contains(p))
        {
            return Err("a parameter is swept twice".into());
        }
        if !(1..=MAX_SAMPLES).contains(&self.samples) || !(1..=MAX_SEEDS).contains(&self.seeds) {
            return Err("samples or seeds out of range".into());
        }
        let runs = self
            .grid
            .iter()
            .map(|a| a.points)
            .chain([self.samples, self.seeds])
            .try_fold(1u64, |acc, n| acc.checked_mul(n).filter(|&r| r <= MAX_RUNS));
        if runs != Some(self.runs) {
            return Err(format!(
                "runs {} is not grid points x samples x seeds",
                self.runs
            ));
        }
        Ok(())
    }

    /// The swept parameters in table order: grid axes, then sampled ones.
    pub fn params(&self) -> Vec<Param> {
        self.grid
            .iter()
            .map(|a| a.param)
            .chain(self.sample.iter().map(|a| a.param))
            .collect()
    }

    /// Run `i`'s point. The seed varies fastest, then the sample, then the grid axes
    /// (the last fastest): every parameter point sees the same seeds.
    pub fn point(&self, i: u64) -> RunPoint {
        let seeds = self.seeds.max(1);
        let s = i % seeds;
        let mut rest = i / seeds;
        let samples = self.samples.max(1);
        let j = rest % samples;
        rest /= samples;
        let mut grid = vec![0.0; self.grid.len()];
        for (k, a) in self.grid.iter().enumerate().rev() {
            let n = a.points.max(1);
            grid[k] = a.value(rest % n);
            rest /= n;
        }
        let sampled = self.sample.iter().enumerate().map(|(k, a)| {
            let h = splitmix(self.sample_seed ^ splitmix(j ^ splitmix(k as u64)));
            // 53 random bits: a uniform double in [0, 1].
            let u = (h >> 11) as f64 / ((1u64 << 53) - 1) as f64;
            a.lo + (a.hi - a.lo) * u
        });
        grid.extend(sampled);
        RunPoint {
            run: i,
            seed: self.seed.wrapping_add(s),
            values: grid,
        }
    }
}

/// FNV-1a, 64 bit.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// A whole sweep: the design and the fixed world every run starts from.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    /// What varies.
    pub design: Design,
    /// The scenario.
    pub scenario: Scenario,
    /// The world before the scenario's events (pushes, faults), at the first seed.
    pub base: WorldConfig,
    /// The scenario parameters the swept ones override.
    pub params: ScenarioParams,
}

/// The flags a sweep is made of, before validation.
#[derive(Debug, Clone)]
pub struct SweepFlags {
    /// The scenario.
    pub scenario: Scenario,
    /// The world before the scenario's events.
    pub base: WorldConfig,
    /// Scenario parameters.
    pub params: ScenarioParams,
    /// `--duration` (s).
    pub duration: f64,
    /// `--after-fall` (s).
    pub after_fall: f64,
    /// `--grid`, each `NAME=LO:HI:POINTS`.
    pub grid: Vec<String>,
    /// `--sample`, each `NAME=LO:HI`.
    pub sample: Vec<String>,
    /// `--samples`.
    pub samples: u64,
    /// `--sample-seed`.
    pub sample_seed: u64,
    /// `--seeds`.
    pub seeds: u64,
}

impl SweepSpec {
    /// Validates the flags: every value is checked and a refusal names its flag.
    pub fn new(f: SweepFlags) -> Result<SweepSpec, SpecError> {
        let period = crate::time::secs_from_ns(f.base.period_ns);
        let d = f.duration;
        let max_d = crate::run::MAX_DURATION_S;
        if !(d.is_finite() && d >= period && d <= max_d) {
            return Err(SpecError::new(
                "--duration",
                d,
                format!("must be finite, at least one period ({period} s) and at most {max_d} s"),
            ));
        }
        if !(f.after_fall.is_finite() && f.after_fall >= 0.0) {
            return Err(SpecError::new(
                "--after-fall",
                f.after_fall,
                "must be finite and >= 0 s",
            ));
        }
        let grid = f
            .grid
            .iter()
            .map(|s| GridAxis::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        let sample = f
            .sample
            .iter()
            .map(|s| SampledAxis::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        let mut seen: Vec<Param> = Vec::new();
        let axes = grid
            .iter()
            .map(|a| ("--grid", a.param, a.lo, a.hi))
            .chain(sample.iter().map(|a| ("--sample", a.param, a.lo, a.hi)));
        for ((flag, p, lo, hi), text) in axes.zip(f.grid.iter().chain(f.sample.iter())) {
            if seen.contains(&p) {
                return Err(SpecError::new(
                    flag,
                    text,
                    format!("{} is swept twice", p.name()),
                ));
            }
            seen.push(p);
            if !p.applies_to(f.scenario) {
                return Err(SpecError::new(
                    flag,
                    text,
                    format!(
                        "scenario {} has no use for {} (--scenario push for push-ns and push-time, sensor-fault or servo-fault for fault-time)",
                        f.scenario.name(),
                        p.name()
                    ),
                ));
            }
            if matches!(p, Param::PushTime | Param::FaultTime) && !(hi < d && lo >= 0.0) {
                return Err(SpecError::new(
                    flag,
                    text,
                    format!("{} must be before the end of the run (--duration {d} s), or the event would never happen", p.name()),
                ));
            }
        }
        // A fixed push or fault time must also fall inside the run.
        let fixed_time = match f.scenario {
            Scenario::Push => Some(("--push-time", Param::PushTime, f.params.push_time)),
            Scenario::SensorFault | Scenario::ServoFault | Scenario::BusBurst => {
                Some(("--fault-time", Param::FaultTime, f.params.fault_time))
            }
            Scenario::Stand | Scenario::Walk | Scenario::WalkSpeeds | Scenario::WalkPush => None,
        };
        if let Some((flag, p, t)) = fixed_time {
            let inside = t.is_finite() && t >= 0.0 && t < d;
            if !seen.contains(&p) && !inside {
                return Err(SpecError::new(
                    flag,
                    t,
                    format!("must be before the end of the run (--duration {d} s), or the event would never happen"),
                ));
            }
        }
        if sample.is_empty() && f.samples != 1 {
            return Err(SpecError::new(
                "--samples",
                f.samples,
                "needs at least one --sample NAME=LO:HI to draw",
            ));
        }
        if !(1..=MAX_SAMPLES).contains(&f.samples) {
            return Err(SpecError::new(
                "--samples",
                f.samples,
                format!("must be between 1 and {MAX_SAMPLES}"),
            ));
        }
        if !(1..=MAX_SEEDS).contains(&f.seeds) {
            return Err(SpecError::new(
                "--seeds",
                f.seeds,
                format!("must be between 1 and {MAX_SEEDS}"),
            ));
        }
        if f.base.seed.checked_add(f.seeds - 1).is_none() {
            return Err(SpecError::new(
                "--seed",
                f.base.seed,
                format!("seed + seeds - 1 must fit in 64 bits (--seeds {})", f.seeds),
            ));
        }
        let runs = grid
            .iter()
            .map(|a| a.points)
            .chain([f.samples, f.seeds])
            .try_fold(1u64, |acc, n| acc.checked_mul(n).filter(|&r| r <= MAX_RUNS))
            .ok_or_else(|| {
                SpecError::new(
                    "--grid",
                    f.grid.join(" "),
                    format!(
                        "the sweep would exceed {MAX_RUNS} runs (grid points x samples x seeds)"
                    ),
                )
            })?;
        let fingerprint = format!(
            "{:016x}",
            fnv1a(format!("{:?}|{:?}|{:?}", f.base, f.scenario, f.params).as_bytes())
        );
        Ok(SweepSpec {
            design: Design {
                scenario: f.scenario.name().to_string(),
                duration: d,
                after_fall: f.after_fall,
                grid,
                sample,
                samples: f.samples,
                sample_seed: f.sample_seed,
                seed: f.base.seed,
                seeds: f.seeds,
                runs,
                config_fingerprint: fingerprint,
            },
            scenario: f.scenario,
            base: f.base,
            params: f.params,
        })
    }

    /// The world and scenario parameters of run `point`: the swept values applied, the
    /// scenario's events added, seeded; and the relative torso-mass error the firmware is
    /// not told about.
    pub fn world(&self, point: &RunPoint) -> (WorldConfig, ScenarioParams, f64) {
        let mut cfg = self.base.clone();
        cfg.seed = point.seed;
        cfg.bus.seed = point.seed;
        let mut params = self.params;
        let mut mass_error = 0.0;
        for (p, &v) in self.design.params().iter().zip(&point.values) {
            match p {
                Param::PushNs => params.push_ns = v as f32,
                Param::PushTime => params.push_time = v,
                Param::FaultTime => params.fault_time = v,
                Param::ImuNoise => {
                    let d = ImuConfig::default();
                    cfg.imu = ImuConfig {
                        gyro_noise: d.gyro_noise * v,
                        gyro_bias: d.gyro_bias * v,
                        accel_noise: d.accel_noise * v,
                        accel_bias: [d.accel_bias[0] * v, d.accel_bias[1] * v],
                        ..cfg.imu
                    };
                }
                Param::BusLoss => cfg.bus.loss = v,
                Param::ServoTauMs => cfg.servo.time_constant = v * 1e-3,
                Param::TorsoMassError => mass_error = v,
            }
        }
        self.scenario.apply(&params, &mut cfg);
        (cfg, params, mass_error)
    }
}
