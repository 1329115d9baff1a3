//! The robustness map: survival fraction per cell of two swept parameters (push time
//! across, push magnitude up when both are swept), a hand-written SVG heat map; with one
//! swept parameter, a survival curve over it instead (e.g. survival against frame loss).

use std::fmt::Write as _;

use super::table::{MapAxis, Statistics};

const CELL_MAX: f64 = 60.0;
const PLOT_W: f64 = 720.0;
const PLOT_H: f64 = 480.0;
const LEFT: f64 = 90.0;
const TOP: f64 = 60.0;
const BOTTOM: f64 = 70.0;
const RIGHT: f64 = 120.0;

/// Red (0, every run fell) through yellow to green (1, every run stood).
fn color(f: f64) -> String {
    let f = f.clamp(0.0, 1.0);
    let (r, g) = if f < 0.5 {
        (215.0, 48.0 + (207.0 - 48.0) * f * 2.0)
    } else {
        (
            215.0 - (215.0 - 26.0) * (f - 0.5) * 2.0,
            207.0 - (207.0 - 152.0) * (f - 0.5) * 2.0,
        )
    };
    format!("#{:02x}{:02x}{:02x}", r as u8, g as u8, 60)
}

fn label(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

fn title(a: &MapAxis) -> String {
    if a.param.is_empty() {
        String::new()
    } else if a.unit.is_empty() {
        a.param.clone()
    } else {
        format!("{} ({})", a.param, a.unit)
    }
}

/// Renders the map of `stats` with `heading` above it: a heat map over two parameters,
/// a survival curve over one.
pub fn render(stats: &Statistics, heading: &str) -> String {
    if stats.map_y.param.is_empty() && !stats.map_x.param.is_empty() {
        return render_curve(stats, heading);
    }
    let (nx, ny) = (stats.map_x.cells().max(1), stats.map_y.cells().max(1));
    let cw = (PLOT_W / nx as f64).min(CELL_MAX);
    let ch = (PLOT_H / ny as f64).min(CELL_MAX);
    let (pw, ph) = (cw * nx as f64, ch * ny as f64);
    let w = LEFT + pw + RIGHT;
    let h = TOP + ph + BOTTOM;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{LEFT}" y="24" font-size="14">{}</text>"#,
        escape(heading)
    );
    let _ = writeln!(
        s,
        r##"<text x="{LEFT}" y="42" fill="#555">survival fraction per cell (runs that stood / finished runs); grey: no finished run</text>"##
    );
    for y in 0..ny {
        for x in 0..nx {
            let runs = stats
                .map_runs
                .get(y)
                .and_then(|r| r.get(x))
                .copied()
                .unwrap_or(0);
            let stood = stats
                .map_stood
                .get(y)
                .and_then(|r| r.get(x))
                .copied()
                .unwrap_or(0);
            // Row 0 at the bottom: the y axis grows upward.
            let (px, py) = (LEFT + x as f64 * cw, TOP + (ny - 1 - y) as f64 * ch);
            let (fill, text) = if runs == 0 {
                ("#dddddd".to_string(), String::new())
            } else {
                let f = stood as f64 / runs as f64;
                (color(f), format!("{:.0}", 100.0 * f))
            };
            let _ = writeln!(
                s,
                r#"<rect x="{px:.2}" y="{py:.2}" width="{cw:.2}" height="{ch:.2}" fill="{fill}" stroke="white" stroke-width="0.5"><title>{stood}/{runs}</title></rect>"#
            );
            if cw >= 24.0 && ch >= 14.0 && !text.is_empty() {
                let _ = writeln!(
                    s,
                    r#"<text x="{:.2}" y="{:.2}" text-anchor="middle" font-size="10">{text}</text>"#,
                    px + cw / 2.0,
                    py + ch / 2.0 + 4.0
                );
            }
        }
    }
    let step = |n: usize| n.div_ceil(16).max(1);
    let ax = &stats.map_x;
    let kx = step(ax.labels.len());
    for (i, v) in ax.labels.iter().enumerate().step_by(kx) {
        let px = if ax.binned {
            LEFT + i as f64 * cw
        } else {
            LEFT + (i as f64 + 0.5) * cw
        };
        let _ = writeln!(
            s,
            r#"<text x="{px:.2}" y="{:.2}" text-anchor="middle">{}</text>"#,
            TOP + ph + 16.0,
            label(*v)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{:.2}" y="{:.2}" text-anchor="middle" font-size="12">{}</text>"#,
        LEFT + pw / 2.0,
        TOP + ph + 40.0,
        escape(&title(ax))
    );
    let ay = &stats.map_y;
    let ky = step(ay.labels.len());
    for (i, v) in ay.labels.iter().enumerate().step_by(ky) {
        let py = if ay.binned {
            TOP + ph - i as f64 * ch
        } else {
            TOP + ph - (i as f64 + 0.5) * ch
        };
        let _ = writeln!(
            s,
            r#"<text x="{:.2}" y="{:.2}" text-anchor="end">{}</text>"#,
            LEFT - 6.0,
            py + 4.0,
            label(*v)
        );
    }
    let _ = writeln!(
        s,
        r#"<text transform="translate(20 {:.2}) rotate(-90)" text-anchor="middle" font-size="12">{}</text>"#,
        TOP + ph / 2.0,
        escape(&title(ay))
    );
    // The colour scale.
    let lx = LEFT + pw + 30.0;
    for i in 0..10 {
        let f = 1.0 - (i as f64 + 0.5) / 10.0;
        let _ = writeln!(
            s,
            r#"<rect x="{lx:.2}" y="{:.2}" width="16" height="{:.2}" fill="{}"/>"#,
            TOP + i as f64 * ph.min(200.0) / 10.0,
            ph.min(200.0) / 10.0,
            color(f)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{:.2}" y="{:.2}">100 % stood</text>"#,
        lx + 20.0,
        TOP + 8.0
    );
    let _ = writeln!(
        s,
        r#"<text x="{:.2}" y="{:.2}">0 %</text>"#,
        lx + 20.0,
        TOP + ph.min(200.0)
    );
    s.push_str("</svg>\n");
    s
}

/// The survival fraction of each cell of the x axis: `(x, stood, runs)`, `x` the value
/// or the bin centre.
fn curve_points(stats: &Statistics) -> Vec<(f64, u64, u64)> {
    let ax = &stats.map_x;
    let runs = stats.map_runs.first().cloned().unwrap_or_default();
    let stood = stats.map_stood.first().cloned().unwrap_or_default();
    (0..ax.cells())
        .map(|i| {
            let x = if ax.binned {
                0.5 * (ax.labels.get(i).copied().unwrap_or(0.0)
                    + ax.labels.get(i + 1).copied().unwrap_or(0.0))
            } else {
                ax.labels.get(i).copied().unwrap_or(0.0)
            };
            (
                x,
                stood.get(i).copied().unwrap_or(0),
                runs.get(i).copied().unwrap_or(0),
            )
        })
        .collect()
}

/// Survival fraction (0..1, up) against the one swept parameter (across): points joined
/// by a line, each labelled with its percentage; a cell without a finished run is left
/// out of the line.
fn render_curve(stats: &Statistics, heading: &str) -> String {
    let points = curve_points(stats);
    let ax = &stats.map_x;
    let (lo, hi) = points.iter().fold(
        (f64::INFINITY, f64::NEG_INFINITY),
        |(lo, hi), &(x, _, _)| (lo.min(x), hi.max(x)),
    );
    let span = if hi > lo { hi - lo } else { 1.0 };
    let (pw, ph) = (PLOT_W, PLOT_H * 0.75);
    let w = LEFT + pw + RIGHT;
    let h = TOP + ph + BOTTOM;
    let px = |x: f64| LEFT + (x - lo) / span * pw;
    let py = |f: f64| TOP + (1.0 - f) * ph;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{LEFT}" y="24" font-size="14">{}</text>"#,
        escape(heading)
    );
    let _ = writeln!(
        s,
        r##"<text x="{LEFT}" y="42" fill="#555">survival fraction (runs that stood / finished runs) per value</text>"##
    );
    // Grid and y labels every 20 %.
    for k in 0..=5 {
        let f = k as f64 / 5.0;
        let y = py(f);
        let _ = writeln!(
            s,
            r##"<line x1="{LEFT}" y1="{y:.2}" x2="{:.2}" y2="{y:.2}" stroke="#e4e4e4"/>"##,
            LEFT + pw
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.2}" y="{:.2}" text-anchor="end">{:.0} %</text>"#,
            LEFT - 6.0,
            y + 4.0,
            100.0 * f
        );
    }
    let _ = writeln!(
        s,
        r##"<rect x="{LEFT}" y="{TOP}" width="{pw:.2}" height="{ph:.2}" fill="none" stroke="#888"/>"##
    );
    let step = points.len().div_ceil(16).max(1);
    for &(x, _, _) in points.iter().step_by(step) {
        let _ = writeln!(
            s,
            r#"<text x="{:.2}" y="{:.2}" text-anchor="middle">{}</text>"#,
            px(x),
            TOP + ph + 16.0,
            label(x)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{:.2}" y="{:.2}" text-anchor="middle" font-size="12">{}</text>"#,
        LEFT + pw / 2.0,
        TOP + ph + 40.0,
        escape(&title(ax))
    );
    let _ = writeln!(
        s,
        r#"<text transform="translate(20 {:.2}) rotate(-90)" text-anchor="middle" font-size="12">stood</text>"#,
        TOP + ph / 2.0
    );
    let finished: Vec<(f64, f64, u64, u64)> = points
        .iter()
        .filter(|p| p.2 > 0)
        .map(|&(x, stood, runs)| (x, stood as f64 / runs as f64, stood, runs))
        .collect();
    let line: Vec<String> = finished
        .iter()
        .map(|&(x, f, _, _)| format!("{:.2},{:.2}", px(x), py(f)))
        .collect();
    if !line.is_empty() {
        let _ = writeln!(
            s,
            r##"<polyline points="{}" fill="none" stroke="#1a6ed8" stroke-width="2"/>"##,
            line.join(" ")
        );
    }
    for &(x, f, stood, runs) in &finished {
        let _ = writeln!(
            s,
            r##"<circle cx="{:.2}" cy="{:.2}" r="4" fill="{}" stroke="#333"><title>{stood}/{runs}</title></circle>"##,
            px(x),
            py(f),
            color(f)
        );
        let _ = writeln!(
            s,
            r#"<text x="{:.2}" y="{:.2}" text-anchor="middle" font-size="10">{:.0}</text>"#,
            px(x),
            py(f) - 8.0,
            100.0 * f
        );
    }
    s.push_str("</svg>\n");
    s
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
