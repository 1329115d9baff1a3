//! The run's per-period data, streamed: the CSV trace written row by row, the plot's
//! bounded and decimated copy of the rows, and running statistics. Nothing here grows
//! with the length of a run, so an hour simulated takes the memory of ten seconds.

use std::collections::VecDeque;
use std::io::{self, Write};

use biped_firmware::Mode;
use biped_model::State;

use crate::world::PeriodRecord;

/// One period of a run: what the trace and the plot are made of.
#[derive(Debug, Clone, Copy)]
pub struct TraceRow {
    /// The period.
    pub record: PeriodRecord,
    /// The controller's estimate, if any.
    pub estimate: Option<State>,
    /// The controller's mode.
    pub mode: Mode,
}

/// The trace's `mode` column: 0 idle, 1 standing, 2 safe (faulted).
pub fn mode_code(mode: Mode) -> u8 {
    match mode {
        Mode::Idle => 0,
        Mode::Stand => 1,
        Mode::Safe => 2,
    }
}

/// Appends `v` with `decimals` (at most 9) digits after the point: the fast path of
/// `{:.N}` for the trace (rounding half away from zero).
pub(crate) fn push_fixed(out: &mut Vec<u8>, v: f64, decimals: u32) {
    const SCALE: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
    let decimals = decimals.min(9) as usize;
    let x = v * SCALE[decimals];
    if !x.is_finite() || x.abs() > 9.0e15 {
        let _ = write!(out, "{v:.decimals$}");
        return;
    }
    let neg = x < 0.0;
    let mut n = if neg {
        (0.5 - x) as u64
    } else {
        (x + 0.5) as u64
    };
    // Digits, least significant first, at least decimals + 1 of them.
    let mut buf = [0u8; 24];
    let mut k = 0;
    while n > 0 || k <= decimals {
        buf[k] = b'0' + (n % 10) as u8;
        n /= 10;
        k += 1;
    }
    if neg && buf[..k].iter().any(|&d| d != b'0') {
        out.push(b'-');
    }
    for i in (decimals..k).rev() {
        out.push(buf[i]);
    }
    if decimals > 0 {
        out.push(b'.');
        for i in (0..decimals).rev() {
            out.push(buf[i]);
        }
    }
}

fn put(line: &mut Vec<u8>, v: f64, decimals: u32) {
    line.push(b',');
    push_fixed(line, v, decimals);
}

/// The CSV trace, written a row at a time through a buffer of fixed size.
pub struct TraceWriter<W: Write> {
    out: io::BufWriter<W>,
    line: Vec<u8>,
    rows: u64,
}

impl<W: Write> TraceWriter<W> {
    /// A trace on `out`, its header written.
    pub fn new(out: W) -> io::Result<Self> {
        let mut w = TraceWriter {
            out: io::BufWriter::with_capacity(64 * 1024, out),
            line: Vec::with_capacity(512),
            rows: 0,
        };
        w.header()?;
        Ok(w)
    }

    fn header(&mut self) -> io::Result<()> {
        let w = &mut self.out;
        let names = [
            "x0", "y0", "alpha", "beta_l", "beta_r", "gamma_l", "gamma_r",
        ];
        write!(w, "t")?;
        for p in ["true", "est"] {
            for n in names {
                write!(w, ",{p}_{n}")?;
            }
            for n in names {
                write!(w, ",{p}_{n}_d")?;
            }
        }
        for p in ["cmd", "applied"] {
            for n in ["hip_l", "hip_r", "knee_l", "knee_r"] {
                write!(w, ",{p}_{n}")?;
            }
        }
        writeln!(
            w,
            ",cmd_enable,f_lx,f_ly,f_rx,f_ry,imu_gyro_z,imu_ax,imu_ay,mode"
        )
    }

    /// Appends one row.
    pub fn write_row(&mut self, r: &TraceRow) -> io::Result<()> {
        let line = &mut self.line;
        let rec = &r.record;
        line.clear();
        push_fixed(line, rec.time(), 4);
        for v in rec.state.q.iter().chain(rec.state.qd.iter()) {
            put(line, f64::from(*v), 6);
        }
        match &r.estimate {
            Some(e) => {
                for v in e.q.iter().chain(e.qd.iter()) {
                    put(line, f64::from(*v), 6);
                }
            }
            None => line.extend_from_slice(&[b','; 14]),
        }
        match rec.command {
            Some(c) => {
                for v in c.torques_nm() {
                    put(line, f64::from(v), 3);
                }
            }
            None => line.extend_from_slice(b",,,,"),
        }
        for v in rec.applied.to_array() {
            put(line, f64::from(v), 3);
        }
        line.push(b',');
        line.push(if rec.command.is_some_and(|c| c.enable()) {
            b'1'
        } else {
            b'0'
        });
        let f = &rec.foot_forces;
        for v in [f.left.x, f.left.y, f.right.x, f.right.y] {
            put(line, f64::from(v), 2);
        }
        put(line, rec.imu.gyro_z, 5);
        put(line, rec.imu.accel_x, 4);
        put(line, rec.imu.accel_y, 4);
        line.push(b',');
        line.push(b'0' + mode_code(r.mode));
        line.push(b'\n');
        self.out.write_all(line)?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes the buffer and hands back the writer.
    pub fn finish(self) -> io::Result<W> {
        self.out.into_inner().map_err(|e| e.into_error())
    }
}

/// Mean and standard deviation of a stream of values, without keeping them (Welford's
/// update, which stays accurate where the naive sum of squares cancels).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunningStats {
    n: u64,
    mean: f64,
    m2: f64,
}

impl RunningStats {
    /// Adds a value.
    pub fn add(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Their mean (0 before any).
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// Their population standard deviation (0 before any).
    pub fn std_dev(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.m2 / self.n as f64).sqrt()
        }
    }
}

/// How many rows the plot keeps at most: a 10 s run (10,000 periods) fits whole, so its
/// plot is drawn from every period; longer runs are thinned by halving.
pub const PLOT_ROWS: usize = 16_384;

/// When around an event the plot takes its stick-figure snapshots (s, from the event).
pub const SNAPSHOT_OFFSETS: [f64; 5] = [-0.02, 0.1, 0.25, 0.5, 1.0];

/// Rows kept from before the present for snapshots ahead of an event seen late: more
/// than `-SNAPSHOT_OFFSETS[0]` at 1 kHz.
const RECENT_ROWS: usize = 32;

/// Events whose snapshots are kept exactly; later ones are drawn from the thinned rows.
const MAX_EVENTS: usize = 16;

/// The plot's copy of a run: every `stride`-th period (the stride doubling whenever
/// [`PLOT_ROWS`] would be exceeded, so the rows stay evenly spaced), the last period,
/// and the periods nearest to the snapshot times around marked events, however thin
/// the rest has become. Its memory is bounded whatever the run's length.
#[derive(Debug, Clone)]
pub struct PlotBuffer {
    rows: Vec<TraceRow>,
    capacity: usize,
    stride: u64,
    seen: u64,
    last: Option<TraceRow>,
    recent: VecDeque<TraceRow>,
    /// Snapshot target times and the row nearest to each so far.
    targets: Vec<(f64, Option<TraceRow>)>,
    events: usize,
}

impl Default for PlotBuffer {
    fn default() -> Self {
        PlotBuffer::with_capacity(PLOT_ROWS)
    }
}

impl PlotBuffer {
    /// A buffer thinning beyond `capacity` rows (at least 2).
    pub fn with_capacity(capacity: usize) -> Self {
        PlotBuffer {
            rows: Vec::new(),
            capacity: capacity.max(2),
            stride: 1,
            seen: 0,
            last: None,
            recent: VecDeque::with_capacity(RECENT_ROWS),
            targets: Vec::new(),
            events: 0,
        }
    }

    /// Takes the next period (periods come in time order).
    pub fn push(&mut self, row: TraceRow) {
        if self.seen % self.stride == 0 {
            if self.rows.len() == self.capacity {
                // Keep the even positions: every (2 stride)-th period from the first.
                let mut i = 0;
                self.rows.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
            }
            if self.seen % self.stride == 0 {
                self.rows.push(row);
            }
        }
        self.seen += 1;
        let t = row.record.time();
        for (target, best) in &mut self.targets {
            if best.is_none_or(|b| (t - *target).abs() < (b.record.time() - *target).abs()) {
                *best = Some(row);
            }
        }
        if self.recent.len() == RECENT_ROWS {
            self.recent.pop_front();
        }
        self.recent.push_back(row);
        self.last = Some(row);
    }

    /// Marks an event at `time` (s): the periods nearest to its snapshot times
    /// ([`SNAPSHOT_OFFSETS`]) are kept, from the recent past on.
    pub fn mark_event(&mut self, time: f64) {
        if self.events >= MAX_EVENTS {
            return;
        }
        self.events += 1;
        for dt in SNAPSHOT_OFFSETS {
            let target = time + dt;
            let best = self
                .recent
                .iter()
                .min_by(|a, b| {
                    (a.record.time() - target)
                        .abs()
                        .total_cmp(&(b.record.time() - target).abs())
                })
                .copied();
            self.targets.push((target, best));
        }
    }

    /// Periods taken in.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    /// Rows held (thinned rows, snapshot rows and the last one): never more than
    /// `capacity + 1 + 5 * 16`.
    pub fn held(&self) -> usize {
        self.rows.len() + self.targets.len() + usize::from(self.last.is_some())
    }

    /// The time series to draw: the thinned rows and the last period.
    pub fn series(&self) -> Vec<TraceRow> {
        let mut out = self.rows.clone();
        if let Some(last) = self.last {
            if out
                .last()
                .is_none_or(|r| r.record.time() < last.record.time())
            {
                out.push(last);
            }
        }
        out
    }

    /// Candidates for snapshots: the series and the rows kept around events, in time
    /// order, without duplicates.
    pub fn snapshot_rows(&self) -> Vec<TraceRow> {
        let mut out = self.series();
        out.extend(self.targets.iter().filter_map(|(_, r)| *r));
        out.sort_by(|a, b| a.record.time().total_cmp(&b.record.time()));
        out.dedup_by(|a, b| a.record.time() == b.record.time());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_formatting_matches_std() {
        for (v, d) in [
            (0.0, 3),
            (1.5, 0),
            (-0.0004, 3),
            (-1.23456, 4),
            (123456.789, 2),
            (0.938430374, 6),
            (-65.534, 4),
            (9.999999, 3),
            (1e-9, 6),
        ] {
            let mut b = Vec::new();
            push_fixed(&mut b, v, d);
            let want = format!("{v:.prec$}", prec = d as usize);
            let want = if want.starts_with('-') && want[1..].bytes().all(|c| c == b'0' || c == b'.')
            {
                want[1..].to_string()
            } else {
                want
            };
            assert_eq!(String::from_utf8(b).unwrap(), want, "{v} {d}");
        }
    }

    fn row(k: u64) -> TraceRow {
        TraceRow {
            record: PeriodRecord {
                time_ns: k * crate::time::NS_PER_MS,
                ..PeriodRecord::default()
            },
            estimate: None,
            mode: Mode::Stand,
        }
    }

    #[test]
    fn running_stats_match_two_passes() {
        let xs: Vec<f64> = (0..1000).map(|i| 1e3 + (i as f64 * 0.37).sin()).collect();
        let mut s = RunningStats::default();
        for &x in &xs {
            s.add(x);
        }
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert_eq!(s.count(), 1000);
        assert!((s.mean() - mean).abs() < 1e-9, "{} {mean}", s.mean());
        assert!((s.std_dev() - sd).abs() < 1e-9 * sd, "{} {sd}", s.std_dev());
    }

    #[test]
    fn a_short_run_is_kept_whole() {
        let mut p = PlotBuffer::default();
        for k in 0..10_000 {
            p.push(row(k));
        }
        let s = p.series();
        assert_eq!(s.len(), 10_000);
        assert!(s
            .iter()
            .enumerate()
            .all(|(k, r)| r.record.time_ns == k as u64 * crate::time::NS_PER_MS));
    }

    #[test]
    fn the_plot_buffer_is_bounded_and_evenly_thinned() {
        let mut p = PlotBuffer::with_capacity(1000);
        p.mark_event(2.0);
        let mut most = 0;
        // An hour at 1 kHz.
        for k in 0..3_600_000 {
            p.push(row(k));
            most = most.max(p.held());
        }
        println!(
            "plot buffer: {} periods in, at most {most} rows held (capacity 1000)",
            p.seen()
        );
        assert!(most <= 1000 + 1 + 5, "{most}");
        let s = p.series();
        assert!(s.len() > 500 && s.len() <= 1001, "{}", s.len());
        // Evenly spaced from t = 0, and the last period is there.
        let dt = s[1].record.time() - s[0].record.time();
        assert_eq!(s[0].record.time(), 0.0);
        for w in s[..s.len() - 1].windows(2) {
            assert!((w[1].record.time() - w[0].record.time() - dt).abs() < 1e-6);
        }
        assert_eq!(
            s[s.len() - 1].record.time_ns,
            3_599_999 * crate::time::NS_PER_MS
        );
        // The snapshots around the event are exact, however thin the series.
        let snaps = p.snapshot_rows();
        for dt in SNAPSHOT_OFFSETS {
            let t = 2.0 + dt;
            assert!(
                snaps.iter().any(|r| (r.record.time() - t).abs() < 1e-6),
                "no row at {t}"
            );
        }
    }

    #[test]
    fn an_event_seen_late_gets_its_earlier_snapshot() {
        let mut p = PlotBuffer::with_capacity(4);
        for k in 0..3000 {
            p.push(row(k));
            if k == 2000 {
                p.mark_event(2.0);
            }
        }
        let snaps = p.snapshot_rows();
        assert!(snaps.iter().any(|r| (r.record.time() - 1.98).abs() < 1e-6));
        assert!(snaps.iter().any(|r| (r.record.time() - 2.5).abs() < 1e-6));
    }
}
