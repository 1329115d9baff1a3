//! The run's plot as a hand-written SVG (no fonts or libraries needed to make it): joint
//! angles (true and estimated), applied torques, torso tilt and hip height over time,
//! and stick-figure snapshots of the robot. Drawn from the bounded rows a
//! [`PlotBuffer`](crate::trace::PlotBuffer) keeps, not from every period.

use std::fmt::Write as _;

use biped_model::trig::Minimax;
use biped_model::{idx, Model, State};

use crate::trace::TraceRow;

const W: f64 = 1200.0;
const PANEL_H: f64 = 210.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 150.0;
pub(crate) const COLORS: [&str; 4] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e"];
const JOINTS: [&str; 4] = ["hip L", "hip R", "knee L", "knee R"];
const MAX_POINTS: usize = 1500;

pub(crate) struct Panel {
    pub(crate) x0: f64,
    pub(crate) y0: f64,
    pub(crate) w: f64,
    pub(crate) h: f64,
    pub(crate) t: (f64, f64),
    pub(crate) v: (f64, f64),
}

impl Panel {
    pub(crate) fn px(&self, t: f64) -> f64 {
        self.x0 + (t - self.t.0) / (self.t.1 - self.t.0).max(1e-9) * self.w
    }

    pub(crate) fn py(&self, v: f64) -> f64 {
        self.y0 + self.h - (v - self.v.0) / (self.v.1 - self.v.0).max(1e-9) * self.h
    }
}

fn nice_step(span: f64, n: f64) -> f64 {
    let raw = span / n;
    let mag = 10f64.powf(raw.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * mag >= raw {
            return m * mag;
        }
    }
    10.0 * mag
}

pub(crate) fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    if hi - lo < 1e-6 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

pub(crate) fn axes(svg: &mut String, p: &Panel, title: &str, unit: &str) {
    let _ = write!(
        svg,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#fff" stroke="#888"/>"##,
        p.x0, p.y0, p.w, p.h
    );
    let _ = write!(
        svg,
        r##"<text x="{:.1}" y="{:.1}" font-size="14" font-weight="bold">{title}</text>"##,
        p.x0,
        p.y0 - 6.0
    );
    let vs = nice_step(p.v.1 - p.v.0, 5.0);
    let mut v = (p.v.0 / vs).ceil() * vs;
    while v <= p.v.1 {
        let y = p.py(v);
        let _ = write!(
            svg,
            r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#eee"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"##,
            p.x0,
            p.x0 + p.w,
            p.x0 - 4.0,
            y + 4.0,
            fmt_num(v, vs)
        );
        v += vs;
    }
    let ts = nice_step(p.t.1 - p.t.0, 10.0);
    let mut t = (p.t.0 / ts).ceil() * ts;
    while t <= p.t.1 + 1e-9 {
        let x = p.px(t);
        let _ = write!(
            svg,
            r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#eee"/><text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"##,
            p.y0,
            p.y0 + p.h,
            p.y0 + p.h + 14.0,
            fmt_num(t, ts)
        );
        t += ts;
    }
    let _ = write!(
        svg,
        r##"<text x="{:.1}" y="{:.1}" font-size="11" transform="rotate(-90 {:.1} {:.1})" text-anchor="middle">{unit}</text>"##,
        p.x0 - 48.0,
        p.y0 + p.h / 2.0,
        p.x0 - 48.0,
        p.y0 + p.h / 2.0
    );
}

fn fmt_num(v: f64, step: f64) -> String {
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10()).ceil() as usize
    };
    format!("{v:.decimals$}")
}

pub(crate) fn polyline(
    svg: &mut String,
    p: &Panel,
    pts: &[(f64, f64)],
    color: &str,
    dashed: bool,
    width: f64,
) {
    if pts.is_empty() {
        return;
    }
    let stride = pts.len().div_ceil(MAX_POINTS).max(1);
    svg.push_str("<polyline fill=\"none\" points=\"");
    for (i, (t, v)) in pts.iter().enumerate() {
        if (i % stride == 0 || i + 1 == pts.len()) && v.is_finite() {
            let _ = write!(svg, "{:.1},{:.1} ", p.px(*t), p.py(v.clamp(p.v.0, p.v.1)));
        }
    }
    let dash = if dashed {
        " stroke-dasharray=\"5,3\""
    } else {
        ""
    };
    let _ = write!(
        svg,
        "\" stroke=\"{color}\" stroke-width=\"{width}\"{dash}/>"
    );
}

pub(crate) fn legend(svg: &mut String, p: &Panel, entries: &[(&str, &str, bool)]) {
    for (i, (name, color, dashed)) in entries.iter().enumerate() {
        let x = p.x0 + p.w + 12.0;
        let y = p.y0 + 14.0 + 16.0 * i as f64;
        let dash = if *dashed {
            " stroke-dasharray=\"5,3\""
        } else {
            ""
        };
        let _ = write!(
            svg,
            r##"<line x1="{x:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="2"{dash}/><text x="{:.1}" y="{:.1}" font-size="11">{name}</text>"##,
            y - 4.0,
            x + 22.0,
            y - 4.0,
            x + 27.0,
            y
        );
    }
}

fn marker(svg: &mut String, p: &Panel, t: f64, label: &str) {
    let x = p.px(t);
    let _ = write!(
        svg,
        r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#000" stroke-dasharray="2,2"/><text x="{:.1}" y="{:.1}" font-size="10">{label}</text>"##,
        p.y0,
        p.y0 + p.h,
        x + 3.0,
        p.y0 + 11.0
    );
}

/// The SVG document. `rows` (in time order, evenly spaced but for the last) are the
/// time series; the stick figures come from the rows of `snapshots` (in time order)
/// nearest to their times. `events` (time, label), e.g. pushes and a fall, are marked on
/// the time plots and get snapshots around them.
pub fn render(
    rows: &[TraceRow],
    snapshots: &[TraceRow],
    model: &Model<Minimax>,
    title: &str,
    events: &[(f64, String)],
) -> String {
    let mut svg = String::new();
    let snap_h = 300.0;
    let height = 60.0 + 3.0 * (PANEL_H + 50.0) + snap_h + 40.0;
    let _ = write!(
        svg,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{height}" viewBox="0 0 {W} {height}" font-family="sans-serif"><rect width="100%" height="100%" fill="#fafafa"/><text x="{LEFT}" y="28" font-size="18" font-weight="bold">{}</text>"##,
        escape(title)
    );
    if rows.is_empty() {
        svg.push_str("</svg>\n");
        return svg;
    }
    let t = (
        rows[0].record.time(),
        rows[rows.len() - 1]
            .record
            .time()
            .max(rows[0].record.time() + 1e-3),
    );
    let pw = W - LEFT - RIGHT;
    let joint_idx = [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R];

    // 1. Joint angles.
    let mut y = 60.0;
    let v = range(rows.iter().flat_map(|r| {
        joint_idx
            .iter()
            .map(move |&i| f64::from(r.record.state.q[i]))
    }));
    let p = Panel {
        x0: LEFT,
        y0: y,
        w: pw,
        h: PANEL_H,
        t,
        v,
    };
    axes(
        &mut svg,
        &p,
        "Joint angles (solid: true, dashed: estimated)",
        "rad",
    );
    for (j, &qi) in joint_idx.iter().enumerate() {
        let truth: Vec<_> = rows
            .iter()
            .map(|r| (r.record.time(), f64::from(r.record.state.q[qi])))
            .collect();
        polyline(&mut svg, &p, &truth, COLORS[j], false, 1.6);
        let est: Vec<_> = rows
            .iter()
            .filter_map(|r| r.estimate.map(|e| (r.record.time(), f64::from(e.q[qi]))))
            .collect();
        polyline(&mut svg, &p, &est, COLORS[j], true, 1.0);
    }
    let entries: Vec<_> = JOINTS
        .iter()
        .zip(COLORS)
        .map(|(n, c)| (*n, c, false))
        .collect();
    legend(&mut svg, &p, &entries);
    for (t, label) in events {
        marker(&mut svg, &p, *t, label);
    }

    // 2. Torques.
    y += PANEL_H + 50.0;
    let v = range(
        rows.iter()
            .flat_map(|r| r.record.applied.to_array().map(f64::from)),
    );
    let p = Panel {
        x0: LEFT,
        y0: y,
        w: pw,
        h: PANEL_H,
        t,
        v,
    };
    axes(&mut svg, &p, "Applied joint torques", "N m");
    for (j, color) in COLORS.iter().enumerate() {
        let pts: Vec<_> = rows
            .iter()
            .map(|r| (r.record.time(), f64::from(r.record.applied.to_array()[j])))
            .collect();
        polyline(&mut svg, &p, &pts, color, false, 1.3);
    }
    legend(&mut svg, &p, &entries);
    for (t, label) in events {
        marker(&mut svg, &p, *t, label);
    }

    // 3. Tilt and hip height (two scales: tilt in deg, height in cm).
    y += PANEL_H + 50.0;
    let tilt: Vec<_> = rows
        .iter()
        .map(|r| {
            (
                r.record.time(),
                f64::from(r.record.state.q[idx::ALPHA]).to_degrees(),
            )
        })
        .collect();
    let est_tilt: Vec<_> = rows
        .iter()
        .filter_map(|r| {
            r.estimate
                .map(|e| (r.record.time(), f64::from(e.q[idx::ALPHA]).to_degrees()))
        })
        .collect();
    let hip: Vec<_> = rows
        .iter()
        .map(|r| {
            let s = &r.record.state;
            let h = s.q[idx::Y0] - model.params().r0 * s.q[idx::ALPHA].cos();
            (r.record.time(), f64::from(h) * 100.0 - 74.0)
        })
        .collect();
    let v = range(tilt.iter().chain(hip.iter()).map(|p| p.1));
    let p = Panel {
        x0: LEFT,
        y0: y,
        w: pw,
        h: PANEL_H,
        t,
        v,
    };
    axes(
        &mut svg,
        &p,
        "Torso tilt (deg, clockwise) and hip height (cm above 0.74 m)",
        "deg / cm",
    );
    polyline(&mut svg, &p, &tilt, "#9467bd", false, 1.6);
    polyline(&mut svg, &p, &est_tilt, "#9467bd", true, 1.0);
    polyline(&mut svg, &p, &hip, "#8c564b", false, 1.6);
    legend(
        &mut svg,
        &p,
        &[
            ("tilt", "#9467bd", false),
            ("tilt est.", "#9467bd", true),
            ("hip height", "#8c564b", false),
        ],
    );
    for (t, label) in events {
        marker(&mut svg, &p, *t, label);
    }

    // 4. Stick figures.
    y += PANEL_H + 50.0;
    let _ = write!(
        svg,
        r##"<text x="{LEFT}" y="{:.1}" font-size="14" font-weight="bold">Snapshots (left leg blue, right leg red; ground at y = 0)</text>"##,
        y - 6.0
    );
    let times = snapshot_times(t, events, 10);
    stick_figures(
        &mut svg,
        if snapshots.is_empty() {
            rows
        } else {
            snapshots
        },
        model,
        &times,
        LEFT,
        y,
        W - LEFT - 30.0,
        snap_h,
    );
    svg.push_str("</svg>\n");
    svg
}

/// `n` snapshot times over `span`: some evenly spread, the rest just after each event.
fn snapshot_times(span: (f64, f64), events: &[(f64, String)], n: usize) -> Vec<f64> {
    let mut times = vec![span.0];
    for (t, _) in events {
        for dt in crate::trace::SNAPSHOT_OFFSETS {
            let x = t + dt;
            if x > span.0 && x <= span.1 {
                times.push(x);
            }
        }
    }
    times.truncate(n.saturating_sub(1).max(1));
    let rest = n.saturating_sub(times.len());
    for i in 1..=rest {
        times.push(span.0 + (span.1 - span.0) * i as f64 / rest as f64);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    times.dedup_by(|a, b| (*a - *b).abs() < 1e-3);
    times
}

#[allow(clippy::too_many_arguments)]
fn stick_figures(
    svg: &mut String,
    rows: &[TraceRow],
    model: &Model<Minimax>,
    times: &[f64],
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
) {
    let n = times.len().max(1);
    let cell = w / n as f64;
    let scale = (h - 30.0) / 1.25; // px per metre: 1.25 m tall view
    let ground_y = y0 + h - 22.0;
    let _ = write!(
        svg,
        r##"<line x1="{x0:.1}" y1="{ground_y:.1}" x2="{:.1}" y2="{ground_y:.1}" stroke="#555" stroke-width="2"/>"##,
        x0 + w
    );
    for (i, &ts) in times.iter().enumerate() {
        let r = nearest(rows, ts);
        let s: &State = &r.record.state;
        let Ok(k) = model.kinematics(s) else {
            continue;
        };
        let cx = x0 + cell * (i as f64 + 0.5);
        let xo = f64::from(s.q[idx::X0]);
        let pt = |p: biped_model::Vec2| {
            (
                cx + (f64::from(p.x) - xo) * scale,
                ground_y - f64::from(p.y) * scale,
            )
        };
        let line = |svg: &mut String,
                    a: biped_model::Vec2,
                    b: biped_model::Vec2,
                    c: &str,
                    wd: f64| {
            let (ax, ay) = pt(a);
            let (bx, by) = pt(b);
            let _ = write!(
                svg,
                r##"<line x1="{ax:.1}" y1="{ay:.1}" x2="{bx:.1}" y2="{by:.1}" stroke="{c}" stroke-width="{wd}" stroke-linecap="round"/>"##
            );
        };
        // Torso drawn from the hip up past the mass point.
        let top = biped_model::Vec2::new(
            k.hip.pos.x + (k.torso.pos.x - k.hip.pos.x) * 1.6,
            k.hip.pos.y + (k.torso.pos.y - k.hip.pos.y) * 1.6,
        );
        line(svg, k.hip.pos, top, "#333", 5.0);
        for (leg, c) in [(&k.left, COLORS[0]), (&k.right, COLORS[1])] {
            line(svg, k.hip.pos, leg.knee.pos, c, 3.5);
            line(svg, leg.knee.pos, leg.foot.pos, c, 3.0);
        }
        let (tx, ty) = pt(k.torso.pos);
        let _ = write!(
            svg,
            r##"<circle cx="{tx:.1}" cy="{ty:.1}" r="5" fill="#333"/>"##
        );
        let (mx, my) = pt(k.com.pos);
        let _ = write!(
            svg,
            r##"<circle cx="{mx:.1}" cy="{my:.1}" r="3" fill="none" stroke="#000"/><text x="{cx:.1}" y="{:.1}" font-size="11" text-anchor="middle">t = {:.2} s</text>"##,
            ground_y + 16.0,
            r.record.time()
        );
    }
}

/// The row of `rows` (in time order, not empty) nearest to `t`; the later on a tie (as
/// rounding the time to a period would pick).
fn nearest(rows: &[TraceRow], t: f64) -> &TraceRow {
    let after = rows.partition_point(|r| r.record.time() < t);
    match (
        after.checked_sub(1).and_then(|i| rows.get(i)),
        rows.get(after),
    ) {
        (Some(a), Some(b)) if (b.record.time() - t) <= (t - a.record.time()) => b,
        (Some(a), _) => a,
        (None, Some(b)) => b,
        (None, None) => &rows[0],
    }
}

pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
