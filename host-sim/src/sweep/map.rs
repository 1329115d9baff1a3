//! The robustness map: survival fraction per cell of two swept parameters (push time
//! across, push magnitude up when both are swept), a hand-written SVG heat map.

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

/// Renders the map of `stats` with `heading` above it.
pub fn render(stats: &Statistics, heading: &str) -> String {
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

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
