//! The walking run's figures: hand-written SVGs (stick-figure strip, phase portrait,
//! per-step gait and torques) and `walk.html`, one self-contained page (no network)
//! animating the run's stick figure on a canvas from an embedded, subsampled trajectory.

use std::fmt::Write as _;

use super::{Pose, StepRow};
use crate::plot::{axes, escape, legend, polyline, range, Panel, COLORS};

const W: f64 = 1100.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 150.0;
const PANEL_H: f64 = 200.0;

fn open(svg: &mut String, w: f64, h: f64, title: &str) {
    let _ = write!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif"><rect width="100%" height="100%" fill="white"/><text x="{LEFT}" y="24" font-size="16">{}</text>"#,
        escape(title)
    );
}

fn empty_note(svg: &mut String, p: &Panel, what: &str) {
    let _ = write!(
        svg,
        r##"<text x="{:.1}" y="{:.1}" font-size="13" fill="#888" text-anchor="middle">{}</text>"##,
        p.x0 + p.w / 2.0,
        p.y0 + p.h / 2.0,
        escape(what)
    );
}

/// The stick-figure strip: the last poses of the walk, drawn where they were (the robot
/// moves right), older ones lighter.
pub fn strip_svg(strip: &[(f32, Pose)], title: &str) -> String {
    let mut s = String::new();
    let h = 420.0;
    open(&mut s, W, h, title);
    let xs = strip
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| f64::from(q[0])));
    let (mut x0, mut x1) = range(xs);
    if strip.is_empty() {
        (x0, x1) = (-0.5, 0.5);
    }
    let (y0, y1) = (-0.05f64, 1.45f64);
    // One scale for both axes: the figures keep their proportions.
    let pw = W - LEFT - 40.0;
    let ph = h - 80.0;
    let scale = (pw / (x1 - x0).max(1e-3)).min(ph / (y1 - y0));
    let px = |x: f64| LEFT + (x - x0) * scale;
    let py = |y: f64| 50.0 + ph - (y - y0) * scale;
    let _ = write!(
        s,
        r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#654" stroke-width="2"/>"##,
        LEFT,
        py(0.0),
        W - 40.0,
        py(0.0)
    );
    if strip.is_empty() {
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{:.1}" font-size="13" fill="#888">no walking recorded</text>"##,
            LEFT + 20.0,
            py(0.7)
        );
    }
    let n = strip.len().max(1) as f64;
    for (i, (t, p)) in strip.iter().enumerate() {
        let a = 0.15 + 0.85 * (i as f64 + 1.0) / n;
        let pt = |k: usize| (px(f64::from(p[k][0])), py(f64::from(p[k][1])));
        let seg = |s: &mut String, a_: usize, b: usize, c: &str| {
            let (xa, ya) = pt(a_);
            let (xb, yb) = pt(b);
            let _ = write!(
                s,
                r#"<line x1="{xa:.1}" y1="{ya:.1}" x2="{xb:.1}" y2="{yb:.1}" stroke="{c}" stroke-width="2" stroke-opacity="{a:.2}"/>"#
            );
        };
        seg(&mut s, 0, 1, "#333");
        seg(&mut s, 1, 2, COLORS[0]);
        seg(&mut s, 2, 3, COLORS[0]);
        seg(&mut s, 1, 4, COLORS[1]);
        seg(&mut s, 4, 5, COLORS[1]);
        if i + 1 == strip.len() {
            let (x, y) = pt(0);
            let _ = write!(
                s,
                r#"<text x="{:.1}" y="{:.1}" font-size="11">t = {t:.2} s</text>"#,
                x + 4.0,
                y - 6.0
            );
        }
    }
    let _ = write!(
        s,
        r##"<text x="{LEFT}" y="{:.1}" font-size="11" fill="#555">left leg blue, right leg red; one figure every 40 ms, later darker; axes to scale (m)</text></svg>"##,
        h - 10.0
    );
    s
}

/// The phase portrait: stance-leg angle against its rate over the run; the first half
/// of the samples light, the second dark, so that convergence to the limit cycle shows.
pub fn phase_svg(phase: &[[f32; 2]], title: &str) -> String {
    let mut s = String::new();
    let (w, h) = (760.0, 640.0);
    open(&mut s, w, h, title);
    let p = Panel {
        x0: LEFT,
        y0: 50.0,
        w: w - LEFT - 40.0,
        h: h - 110.0,
        t: range(phase.iter().map(|a| f64::from(a[0]))),
        v: range(phase.iter().map(|a| f64::from(a[1]))),
    };
    axes(
        &mut s,
        &p,
        "stance-leg angle (rad, across) vs rate (rad/s, up)",
        "rad/s",
    );
    if phase.is_empty() {
        empty_note(&mut s, &p, "no single support recorded");
    }
    let half = phase.len() / 2;
    for (part, color) in [(&phase[..half], "#bbbbbb"), (&phase[half..], COLORS[0])] {
        if part.is_empty() {
            continue;
        }
        s.push_str(r#"<path fill="none" stroke-linecap="round" stroke-width="2.2" stroke=""#);
        s.push_str(color);
        s.push_str(r#"" d=""#);
        for a in part {
            let _ = write!(
                s,
                "M{:.1} {:.1}h0.01",
                p.px(f64::from(a[0])),
                p.py(f64::from(a[1]))
            );
        }
        s.push_str(r#""/>"#);
    }
    let _ = write!(
        s,
        r##"<text x="{LEFT}" y="{:.1}" font-size="11" fill="#555">angle: stance foot to hip from the vertical, hip ahead positive; grey: first half of the run, blue: second half</text></svg>"##,
        h - 12.0
    );
    s
}

fn step_series(rows: &[StepRow], f: impl Fn(&StepRow) -> f64) -> Vec<(f64, f64)> {
    rows.iter()
        .map(|r| (f64::from(r.index), f(r)))
        .filter(|(_, v)| v.is_finite())
        .collect()
}

fn panel_at(i: usize, rows: &[StepRow], values: &[&[(f64, f64)]]) -> Panel {
    let steps = range(rows.iter().map(|r| f64::from(r.index)));
    Panel {
        x0: LEFT,
        y0: 50.0 + i as f64 * (PANEL_H + 50.0),
        w: W - LEFT - RIGHT,
        h: PANEL_H,
        t: steps,
        v: range(values.iter().flat_map(|v| v.iter().map(|p| p.1))),
    }
}

/// One panel of [`steps_svg`]: title, unit, and its series (name, colour, dashed, points).
type Panel3<'a> = (&'a str, &'a str, Vec<Series<'a>>);
/// A named series: name, colour, dashed, points.
type Series<'a> = (&'a str, &'a str, bool, &'a [(f64, f64)]);

/// Speed (with the command), step length and step time per step.
pub fn steps_svg(rows: &[StepRow], title: &str) -> String {
    let mut s = String::new();
    let h = 50.0 + 3.0 * (PANEL_H + 50.0);
    open(&mut s, W, h, title);
    let speed = step_series(rows, |r| r.speed);
    let cmd = step_series(rows, |r| r.command);
    let len = step_series(rows, |r| r.length);
    let dur = step_series(rows, |r| r.duration);
    let panels: [Panel3<'_>; 3] = [
        (
            "speed per step (hip displacement / step time)",
            "m/s",
            vec![
                ("speed", COLORS[0], false, &speed),
                ("command", "#000", true, &cmd),
            ],
        ),
        ("step length", "m", vec![("length", COLORS[2], false, &len)]),
        ("step time", "s", vec![("time", COLORS[3], false, &dur)]),
    ];
    for (i, (name, unit, series)) in panels.iter().enumerate() {
        let vals: Vec<&[(f64, f64)]> = series.iter().map(|x| x.3).collect();
        let p = panel_at(i, rows, &vals);
        axes(&mut s, &p, name, unit);
        if rows.is_empty() {
            empty_note(&mut s, &p, "no steps");
        }
        for (_, color, dashed, pts) in series {
            polyline(&mut s, &p, pts, color, *dashed, 1.8);
        }
        let entries: Vec<(&str, &str, bool)> = series.iter().map(|x| (x.0, x.1, x.2)).collect();
        legend(&mut s, &p, &entries);
    }
    let _ = write!(
        s,
        r##"<text x="{LEFT}" y="{:.1}" font-size="11" fill="#555">step number across</text></svg>"##,
        h - 10.0
    );
    s
}

/// Each joint's peak |torque| per step against the limit.
pub fn torques_svg(rows: &[StepRow], limit: f64, title: &str) -> String {
    let mut s = String::new();
    let h = 50.0 + PANEL_H * 1.5 + 60.0;
    open(&mut s, W, h, title);
    let names = ["hip L", "hip R", "knee L", "knee R"];
    let series: Vec<Vec<(f64, f64)>> = (0..4)
        .map(|j| step_series(rows, |r| r.peak_torque[j]))
        .collect();
    let lim = [(0.0, limit), (1.0, limit)];
    let mut p = panel_at(0, rows, &[&lim]);
    p.h = PANEL_H * 1.5;
    let top = series
        .iter()
        .flat_map(|v| v.iter().map(|x| x.1))
        .fold(limit, f64::max);
    p.v = (0.0, top * 1.1);
    axes(&mut s, &p, "peak |torque| per step", "N m");
    if rows.is_empty() {
        empty_note(&mut s, &p, "no steps");
    }
    for (j, pts) in series.iter().enumerate() {
        polyline(&mut s, &p, pts, COLORS[j], false, 1.6);
    }
    let y = p.py(limit);
    let _ = write!(
        s,
        r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#000" stroke-dasharray="6,3"/><text x="{:.1}" y="{:.1}" font-size="11">limit {limit:.0} N m</text>"##,
        p.x0,
        p.x0 + p.w,
        p.x0 + 4.0,
        y - 4.0
    );
    let entries: Vec<(&str, &str, bool)> = names
        .iter()
        .zip(COLORS)
        .map(|(n, c)| (*n, c, false))
        .collect();
    legend(&mut s, &p, &entries);
    s.push_str("</svg>");
    s
}

/// `walk.html`: the run's stick figure animated on a canvas, from `frames` (time s,
/// pose) embedded as JSON; plays in real time, with pause and a time slider. No
/// external resources.
pub fn walk_html(frames: &[(f32, Pose)], title: &str, summary_text: &str) -> String {
    let mut data = String::from("[");
    for (i, (t, p)) in frames.iter().enumerate() {
        if i > 0 {
            data.push(',');
        }
        let _ = write!(data, "[{t:.3}");
        for q in p {
            let _ = write!(data, ",{:.3},{:.3}", q[0], q[1]);
        }
        data.push(']');
    }
    data.push(']');
    let title = escape(title);
    let summary = escape(summary_text);
    format!(
        r##"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:16px}}canvas{{border:1px solid #999;background:#fff}}pre{{font-size:12px;color:#333}}</style>
</head><body>
<h3>{title}</h3>
<canvas id="c" width="1000" height="420"></canvas><br>
<button id="play">pause</button> <input id="t" type="range" min="0" max="1000" value="0" style="width:700px"> <span id="lab"></span>
<pre>{summary}</pre>
<script>
"use strict";
// Each frame: t, then x,y of torso, hip, knee L, foot L, knee R, foot R (m).
const F = {data};
const c = document.getElementById("c"), g = c.getContext("2d");
const slider = document.getElementById("t"), lab = document.getElementById("lab");
const btn = document.getElementById("play");
let playing = true, i = 0, t0 = null, tStart = F.length ? F[0][0] : 0;
const S = 220; // pixels per metre
function draw(k) {{
  g.clearRect(0, 0, c.width, c.height);
  if (!F.length) {{ g.fillText("no frames", 20, 20); return; }}
  const f = F[k], cx = f[3];
  const X = x => c.width / 2 + (x - cx) * S, Y = y => c.height - 40 - y * S;
  g.strokeStyle = "#654"; g.lineWidth = 2; g.beginPath(); g.moveTo(0, Y(0)); g.lineTo(c.width, Y(0)); g.stroke();
  g.fillStyle = "#654";
  for (let m = Math.floor(cx - 3); m <= cx + 3; m += 0.5) {{ g.fillRect(X(m) - 1, Y(0), 2, 8); }}
  const seg = (a, b, col) => {{ g.strokeStyle = col; g.lineWidth = 5; g.beginPath();
    g.moveTo(X(f[1 + 2 * a]), Y(f[2 + 2 * a])); g.lineTo(X(f[1 + 2 * b]), Y(f[2 + 2 * b])); g.stroke(); }};
  seg(1, 4, "#d62728"); seg(4, 5, "#d62728"); seg(0, 1, "#333"); seg(1, 2, "#1f77b4"); seg(2, 3, "#1f77b4");
  g.fillStyle = "#333"; g.beginPath(); g.arc(X(f[1]), Y(f[2]), 9, 0, 2 * Math.PI); g.fill();
  lab.textContent = "t = " + f[0].toFixed(2) + " s, x = " + f[3].toFixed(2) + " m";
  slider.value = Math.round(1000 * k / Math.max(1, F.length - 1));
}}
function frame(now) {{
  if (playing && F.length) {{
    if (t0 === null) t0 = now - (F[i][0] - tStart) * 1000;
    const t = tStart + (now - t0) / 1000;
    while (i + 1 < F.length && F[i + 1][0] <= t) i++;
    if (i + 1 >= F.length) {{ i = 0; t0 = null; }}
    draw(i);
  }}
  requestAnimationFrame(frame);
}}
btn.onclick = () => {{ playing = !playing; t0 = null; btn.textContent = playing ? "pause" : "play"; }};
slider.oninput = () => {{ i = Math.round(slider.value / 1000 * Math.max(0, F.length - 1)); t0 = null; draw(i); }};
draw(0);
requestAnimationFrame(frame);
</script>
</body></html>
"##
    )
}
