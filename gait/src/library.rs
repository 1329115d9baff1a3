//! The gait library across speeds, and its `no_std` source table.

use std::fmt::Write;

use crate::bezier::COEFFS;
use crate::chain::Chain;
use crate::hzd::OUTPUTS;
use biped_model::Params;

use crate::hzd::{VirtualConstraints, PARAMS};
use crate::optimize::{design, design_with, initial_guess, Design};
use crate::plant::{walk, WalkReport};

/// The library's design speeds (m/s): 0.3 to 1.4 in steps of 0.1 (the firmware commands
/// 0.3 to 1.2; its speed regulation alone walks the two above).
pub const SPEEDS: [f64; 12] = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4];

/// Where the continuation starts (m/s): a speed the first guess reaches directly.
const SEED_SPEED: f64 = 0.8;
/// First-stage iterations for the seed gait from the first guess: a cap, the solver stops
/// when a step no longer gains (with the BFGS cost curvature it gets there in about a
/// second; plain Gauss-Newton on the square root of the cost crept along its valley, 0.8
/// m/s: CoT 0.26 after 80 iterations, 0.165 after 1500).
const SEED_ITERATIONS: usize = 1500;

/// A library gait: its design and its walk on the compliant plant.
#[derive(Debug, Clone)]
pub struct LibraryGait {
    /// The commanded speed: what the gait walks at on the compliant plant (m/s).
    pub commanded: f64,
    /// The zero-dynamics design (its own speed is [`Design::target_speed`]).
    pub design: Design,
    /// The calibration walk's report.
    pub walk: WalkReport,
}

/// Steps of a calibration walk; the speed is the mean after the first two.
const CALIBRATION_STEPS: usize = 12;
/// Design-speed corrections per gait.
const CALIBRATION_ROUNDS: usize = 6;

/// The table's rounding: what the firmware will run.
fn as_table(vc: &VirtualConstraints<f64>) -> VirtualConstraints<f64> {
    vc.cast::<f32>().cast::<f64>()
}

/// Walks a design as the table will hold it.
pub fn plant_walk(d: &Design, steps: usize) -> WalkReport {
    let vc = as_table(&d.step.vc);
    let rate = rate_plus(d) as f32 as f64;
    walk(
        &Params::RABBIT,
        &vc,
        rate,
        d.step.step_time as f32 as f64,
        steps,
        0,
    )
}

/// Designs the gait whose walk on the compliant plant goes at `speed` (m/s): the rigid
/// impact and the pinned foot lose less energy than the compliant ground and the
/// double-support transient, so the design speed is corrected from the plant's achieved
/// speed (a fixed-point iteration on the ratio), keeping the round that walked closest.
fn calibrated(
    chain: &Chain<f64>,
    speed: f64,
    start: &[f64; PARAMS],
) -> Result<LibraryGait, String> {
    let mut target = speed;
    let mut from = *start;
    let mut best: Option<LibraryGait> = None;
    let mut last_err = String::new();
    // The last design speed that designed (m/s): a correction that asks for a speed the
    // limits do not allow falls back halfway towards it.
    let mut last_ok: Option<f64> = None;
    for _ in 0..CALIBRATION_ROUNDS {
        let d = match design(chain, target, &from) {
            Ok(d) => d,
            Err(e) => match design(chain, target, &initial_guess(chain, target)) {
                Ok(d) => d,
                Err(_) => {
                    last_err = e;
                    match last_ok {
                        Some(ok) => {
                            target = 0.5 * (target + ok);
                            continue;
                        }
                        None => break,
                    }
                }
            },
        };
        last_ok = Some(target);
        let w = plant_walk(&d, CALIBRATION_STEPS);
        let walked = w.fall.is_none();
        // A fall or a stall: too little energy to carry on; ask for more speed.
        let achieved = if walked {
            f64::from(w.mean_speed)
        } else {
            0.7 * target
        };
        from = d.params;
        let err = (achieved - speed).abs();
        let better = match &best {
            None => true,
            Some(b) => match (walked, b.walk.fall.is_none()) {
                (true, false) => true,
                (false, true) => false,
                _ => err < (f64::from(b.walk.mean_speed) - speed).abs(),
            },
        };
        if better {
            best = Some(LibraryGait {
                commanded: speed,
                design: d,
                walk: w,
            });
        }
        if walked && err < 0.01 {
            break;
        }
        target = (target * (speed / achieved).clamp(0.75, 1.4)).clamp(0.2, 1.6);
    }
    best.ok_or(last_err)
}

/// Designs every gait of [`SPEEDS`]: the seed speed from [`initial_guess`], then outward by
/// continuation (each from its neighbour's optimum), each calibrated on the compliant
/// plant. Errors with every speed that has no design meeting the limits.
pub fn library(chain: &Chain<f64>) -> Result<Vec<LibraryGait>, String> {
    let seed_index = SPEEDS.iter().position(|&v| v == SEED_SPEED).unwrap_or(0);
    let mut out: Vec<Option<LibraryGait>> = vec![None; SPEEDS.len()];
    let mut errors = Vec::new();
    let order: Vec<(usize, Option<usize>)> = std::iter::once((seed_index, None))
        .chain((seed_index + 1..SPEEDS.len()).map(|i| (i, Some(i - 1))))
        .chain((0..seed_index).rev().map(|i| (i, Some(i + 1))))
        .collect();
    for (i, from) in order {
        let v = SPEEDS[i];
        let start = match from.and_then(|j| out[j].as_ref()) {
            Some(g) => g.design.params,
            // The seed: converge the first guess well first; its neighbours inherit it.
            None => design_with(chain, v, &initial_guess(chain, v), SEED_ITERATIONS)
                .map_or_else(|_| initial_guess(chain, v), |d| d.params),
        };
        match calibrated(chain, v, &start) {
            Ok(g) => out[i] = Some(g),
            Err(e) => errors.push(e),
        }
    }
    if errors.is_empty() {
        Ok(out.into_iter().flatten().collect())
    } else {
        Err(errors.join("; "))
    }
}

/// The post-impact phase rate of a design (rad/s): where a walk starts.
pub fn rate_plus(d: &Design) -> f64 {
    d.step.impact.delta * (2.0 * d.step.zeta_minus).sqrt()
}

/// The library as a self-contained `no_std` Rust source for `include!`: a `Gait` type and
/// a `GAITS` table of f32 values, by rising speed.
pub fn table_source(gaits: &[LibraryGait]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// @generated by `cargo run --release -p biped-gait -- generate --out gait/generated/gait_table.rs`.\n\
         // Do not edit: change the generator (gait/src) and regenerate; a snapshot test\n\
         // (gait/tests/snapshot.rs) checks that this file is what the command writes.\n\
         // no_std, no dependencies: for `include!` in the firmware."
    );
    s.push_str(
        r#"
/// One walking gait: hybrid-zero-dynamics virtual constraints for the planar biped.
///
/// In stance-leg coordinates (legs relabelled at every touchdown) the controller drives
/// the outputs `q_a - h_d(theta)` to zero, `q_a = [beta_st, beta_sw, gamma_st, gamma_sw]`
/// (rad), with `theta = alpha - beta_st + gamma_st / 2` (rad, the stance-foot-to-hip angle,
/// clockwise from vertical) and `h_d(theta) = sum_k C(5, k) s^k (1 - s)^(5 - k) c_k`,
/// `s = (theta - theta_plus) / (theta_minus - theta_plus)` clamped to `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Commanded speed: the mean speed this gait walked at on the compliant plant when
    /// the table was made (m/s).
    pub speed: f32,
    /// The zero-dynamics design's speed (rigid impact, pinned foot) (m/s).
    pub design_speed: f32,
    /// Design step length, foot to foot at touchdown (m).
    pub step_length: f32,
    /// Design step time (s).
    pub step_time: f32,
    /// Phase variable just after touchdown, `s = 0` (rad).
    pub theta_plus: f32,
    /// Phase variable at touchdown, `s = 1` (rad).
    pub theta_minus: f32,
    /// Design phase rate just after touchdown (rad/s): where a walk of this gait starts.
    pub rate_plus: f32,
    /// Bezier coefficients per output `[beta_st, beta_sw, gamma_st, gamma_sw]` (rad).
    pub coeffs: [[f32; 6]; 4],
}

"#,
    );
    let _ = writeln!(
        s,
        "/// The gait library by rising speed, {}..={} m/s.\n\
         ///\n\
         /// Each gait's design speed was corrected until its walk on the compliant plant\n\
         /// (Rk4ImplicitFriction, GroundContact::DEFAULT, the IO-linearising controller, 1 kHz)\n\
         /// went at the commanded speed, or as near as it got in six rounds.\n\
         ///\n\
         /// Made by `biped-gait generate`: for each speed a penalty Levenberg-Marquardt over the\n\
         /// touchdown pose, the free Bezier coefficients and the touchdown phase rate, on the\n\
         /// model's point-mass dynamics with the stance foot pinned and the rigid impact map\n\
         /// (first coefficients = relabelled touchdown pose; second = impact invariance).\n\
         /// Minimises the mechanical cost of transport (smoothed; and a little integral of |u|^2),\n\
         /// subject to |u| <= 80 N m, |Fx/Fy| <= 0.6, Fy > 0, knees >= 0.05 rad, swing foot >= 5 cm\n\
         /// at mid-swing, |lambda| <= 0.5 for the stride map's eigenvalue, the speed within 0.01 m/s.",
        SPEEDS[0],
        SPEEDS[SPEEDS.len() - 1]
    );
    let _ = writeln!(s, "pub const GAITS: [Gait; {}] = [", gaits.len());
    for g in gaits {
        let d = &g.design;
        let e = &d.step;
        let _ = writeln!(
            s,
            "    // {:.2} m/s on the plant ({:.3} m/s designed): eigenvalue {:.3}, cost of \
             transport {:.3}, peak torque {:.1} N m.",
            g.walk.mean_speed,
            d.target_speed,
            e.eigenvalue,
            e.cost_of_transport,
            e.peak_torque()
        );
        let _ = writeln!(s, "    Gait {{");
        let f = |x: f64| format!("{:?}", x as f32);
        let _ = writeln!(s, "        speed: {},", f(g.commanded));
        let _ = writeln!(s, "        design_speed: {},", f(d.target_speed));
        let _ = writeln!(s, "        step_length: {},", f(e.step_length));
        let _ = writeln!(s, "        step_time: {},", f(e.step_time));
        let _ = writeln!(s, "        theta_plus: {},", f(e.vc.theta_plus));
        let _ = writeln!(s, "        theta_minus: {},", f(e.vc.theta_minus));
        let _ = writeln!(s, "        rate_plus: {},", f(rate_plus(d)));
        let _ = writeln!(s, "        coeffs: [");
        for row in e.vc.coeffs.iter().take(OUTPUTS) {
            let cells: Vec<String> = row.iter().take(COEFFS).map(|&c| f(c)).collect();
            let _ = writeln!(s, "            [{}],", cells.join(", "));
        }
        let _ = writeln!(s, "        ],");
        let _ = writeln!(s, "    }},");
    }
    s.push_str("];\n");
    s
}
