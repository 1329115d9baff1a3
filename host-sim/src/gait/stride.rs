//! The stride-to-stride (Poincare) map's dominant eigenvalue by finite differences.
//!
//! The section is the mid-swing crossing (the swing foot passing the stance foot, a
//! smooth event of single support, unlike a touchdown, which is an impact). The whole
//! world is re-simulated from time 0 once per coordinate: the run is deterministic (the
//! firmware, the bus and every random stream are seeded), so each re-run reaches the
//! section's period in exactly the state and RNG state of the others. There the plant's
//! state is perturbed along one coordinate; the run goes on for one stride (two
//! mid-swing crossings) and the state at that crossing, interpolated linearly between
//! the two periods around it, is one column of the Jacobian.
//!
//! Coordinates: `alpha`, the four joint angles and all seven velocities (12). Left out:
//! `x0` (walking is invariant to it) and `y0`, which the stance foot's contact fixes
//! (a position perturbation moves `y0` so that the stance foot keeps its height). The
//! direction across the section is kept; a perturbation along it does not survive to
//! the next crossing, so it adds a near-zero eigenvalue and does not change the largest.

use biped_model::{idx, State};
use serde::Serialize;

use super::eigen;
use super::MidSwing;
use crate::controller::Controller;
use crate::firmware::FirmwareController;
use crate::run::{FALL_HIP_HEIGHT_M, FALL_TILT_RAD};
use crate::world::{World, WorldConfig};

/// The coordinates of the map: `(in q, index)`.
pub const COORDINATES: [(bool, usize, &str); 12] = [
    (true, idx::ALPHA, "alpha"),
    (true, idx::BETA_L, "beta_l"),
    (true, idx::BETA_R, "beta_r"),
    (true, idx::GAMMA_L, "gamma_l"),
    (true, idx::GAMMA_R, "gamma_r"),
    (false, idx::X0, "x0_rate"),
    (false, idx::Y0, "y0_rate"),
    (false, idx::ALPHA, "alpha_rate"),
    (false, idx::BETA_L, "beta_l_rate"),
    (false, idx::BETA_R, "beta_r_rate"),
    (false, idx::GAMMA_L, "gamma_l_rate"),
    (false, idx::GAMMA_R, "gamma_r_rate"),
];

/// Perturbation of an angle (rad).
pub const EPS_POSITION: f64 = 2e-3;
/// Perturbation of a rate (rad/s, m/s).
pub const EPS_VELOCITY: f64 = 2e-2;
/// Most periods a stride may take before a re-run is given up (3 s at 1 kHz).
pub const MAX_STRIDE_TICKS: u64 = 3000;

/// The measured stride map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StrideMap {
    /// The mid-swing crossing (counted from the start of walking, from 1) of the
    /// section.
    pub section_step: u32,
    /// Its time in the run (s).
    pub section_time: f64,
    /// Jacobian size.
    pub dim: usize,
    /// Perturbation of the angles (rad) and of the rates (rad/s, m/s).
    pub epsilon: [f64; 2],
    /// The largest |eigenvalue|.
    pub max_abs_eigenvalue: f64,
    /// Every eigenvalue (re, im).
    pub eigenvalues: Vec<[f64; 2]>,
    /// The Jacobian, row-major.
    pub jacobian: Vec<Vec<f64>>,
}

/// The output of one re-run.
struct Stride {
    at: State,
    section_time: f64,
}

fn restrict(s: &State) -> Vec<f64> {
    COORDINATES
        .iter()
        .map(|&(pos, i, _)| f64::from(if pos { s.q[i] } else { s.qd[i] }))
        .collect()
}

fn lerp(a: &State, b: &State, l: f32) -> State {
    let mut s = *a;
    for i in 0..7 {
        s.q[i] = a.q[i] + l * (b.q[i] - a.q[i]);
        s.qd[i] = a.qd[i] + l * (b.qd[i] - a.qd[i]);
    }
    s
}

/// A world ready to run from time 0, what advances it one period (sensors, controller,
/// plant), and when walking starts (ns): mid-swing crossings count from then on.
pub type Rerun = (World, Box<dyn FnMut(&mut World)>, u64);

/// Re-runs a world made by `make` from time 0 to mid-swing crossing `section`,
/// perturbs coordinate `perturb` (index into [`COORDINATES`], by `eps`) there, and
/// returns the state at crossing `section + 2`.
fn rerun(
    make: &dyn Fn() -> Result<Rerun, String>,
    section: u32,
    perturb: Option<(usize, f64)>,
) -> Result<Stride, String> {
    let (mut world, mut step, walk_from_ns) = make()?;
    let mut ms = MidSwing::default();
    let mut crossings = 0u32;
    let mut prev = *world.plant().state();
    let mut section_at: Option<(u64, f64)> = None;
    let limit_ticks = 86_400_000u64;
    for _ in 0..limit_ticks {
        step(&mut world);
        let state = *world.plant().state();
        let k = world.plant().kinematics();
        let g = world.plant().config().ground.ground_height;
        if state.q[idx::ALPHA].abs() > FALL_TILT_RAD || k.hip.pos.y - g < FALL_HIP_HEIGHT_M {
            return Err(format!(
                "the robot fell at {:.3} s{}",
                world.time(),
                if perturb.is_some() {
                    " (perturbed re-run)"
                } else {
                    ""
                }
            ));
        }
        let walking = world.time_ns() > walk_from_ns;
        let crossed = ms.update(k.right.foot.pos.x - k.left.foot.pos.x);
        if let (true, Some(lambda)) = (walking, crossed) {
            crossings += 1;
            if crossings == section {
                section_at = Some((world.tick(), world.time()));
                if let Some((j, eps)) = perturb {
                    let mut s = state;
                    let (pos, i, _) = COORDINATES[j];
                    if pos {
                        let before = k;
                        s.q[i] += eps as f32;
                        let after = world
                            .plant()
                            .model()
                            .kinematics(&s)
                            .map_err(|e| format!("kinematics: {e}"))?;
                        // Keep the stance (lower) foot where it was.
                        let (b, a) = if before.left.foot.pos.y < before.right.foot.pos.y {
                            (before.left.foot.pos.y, after.left.foot.pos.y)
                        } else {
                            (before.right.foot.pos.y, after.right.foot.pos.y)
                        };
                        s.q[idx::Y0] += b - a;
                    } else {
                        s.qd[i] += eps as f32;
                    }
                    world
                        .set_plant_state(s)
                        .map_err(|e| format!("perturbation refused: {e}"))?;
                    // The crossing detector keeps the unperturbed sample: a position
                    // perturbation of 2 mrad does not move the feet across each other.
                }
            }
            if crossings == section + 2 {
                let (_, t) = section_at.ok_or("no section")?;
                return Ok(Stride {
                    at: lerp(&prev, &state, lambda),
                    section_time: t,
                });
            }
        }
        if let Some((t0, _)) = section_at {
            if world.tick() - t0 > MAX_STRIDE_TICKS {
                return Err(format!(
                    "no stride within {} s after the section",
                    MAX_STRIDE_TICKS as f64 * 1e-3
                ));
            }
        }
        prev = *world.plant().state();
    }
    Err("the section was never reached".into())
}

/// Measures the stride map at mid-swing crossing `section` (from 1) of a walking run of
/// `cfg` with the in-process firmware configured `fw`.
pub fn stride_map(
    cfg: &WorldConfig,
    fw: biped_firmware::Config,
    section: u32,
) -> Result<StrideMap, String> {
    let walk_from = cfg
        .host
        .as_ref()
        .and_then(|p| p.walk_start_ns())
        .ok_or("no host tool asking to walk: not a walking run")?;
    let make = || -> Result<Rerun, String> {
        let mut world = World::new(cfg.clone()).map_err(|e| format!("world: {e}"))?;
        let mut c =
            FirmwareController::with_config(cfg, fw).map_err(|e| format!("firmware: {e}"))?;
        c.attach(&mut world);
        let step = move |w: &mut World| {
            // A refused step holds the plant's state; the stride is judged by its outcome.
            let _ = w.begin_period();
            c.tick(w.controller_time_us());
            let _ = w.end_period();
        };
        Ok((world, Box::new(step), walk_from))
    };
    stride_map_with(&make, section)
}

/// [`stride_map`] of any world and controller: `make` builds the world at time 0 with
/// what advances it one period. It must be deterministic.
pub fn stride_map_with(
    make: &dyn Fn() -> Result<Rerun, String>,
    section: u32,
) -> Result<StrideMap, String> {
    let section = section.max(1);
    let nominal = rerun(make, section, None)?;
    let y0 = restrict(&nominal.at);
    let n = COORDINATES.len();
    let mut jac = vec![vec![0.0f64; n]; n];
    for (j, &(pos, _, name)) in COORDINATES.iter().enumerate() {
        let eps = if pos { EPS_POSITION } else { EPS_VELOCITY };
        let out =
            rerun(make, section, Some((j, eps))).map_err(|e| format!("perturbing {name}: {e}"))?;
        let y = restrict(&out.at);
        for i in 0..n {
            // Scaled to the inputs' units on both sides: the eigenvalues are those of
            // the unscaled map (a diagonal similarity).
            let scale_i = if COORDINATES[i].0 {
                EPS_POSITION
            } else {
                EPS_VELOCITY
            };
            jac[i][j] = (y[i] - y0[i]) / scale_i;
        }
    }
    let eig = eigen::eigenvalues(&jac).ok_or("the eigenvalue iteration did not converge")?;
    let max_abs = eig.iter().map(|&(r, i)| r.hypot(i)).fold(0.0, f64::max);
    Ok(StrideMap {
        section_step: section,
        section_time: nominal.section_time,
        dim: n,
        epsilon: [EPS_POSITION, EPS_VELOCITY],
        max_abs_eigenvalue: max_abs,
        eigenvalues: eig.iter().map(|&(r, i)| [r, i]).collect(),
        jacobian: jac,
    })
}
