//! The stride-to-stride (Poincare) map's dominant eigenvalue by finite differences.
//!
//! The section is the mid-swing crossing (the swing foot passing the stance foot, a
//! smooth event of single support, unlike a touchdown, which is an impact). The whole
//! world is re-simulated from time 0 once per coordinate: the run is deterministic (the
//! firmware, the bus and every random stream are seeded), so each re-run reaches the
//! section's period in exactly the state and RNG state of the others. There the plant's
//! state is perturbed along one coordinate; the run goes on for one stride (two
//! mid-swing crossings) and the state at that crossing, interpolated linearly between
//! the two periods around it, gives one column of the Jacobian by central differences,
//! at three perturbation sizes ([`SCALES`]); their spread says how well the eigenvalue
//! is determined (a map made rough by impacts timed to the 1 ms period, saturated
//! torques or slipping feet gives a different one at each size).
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

/// Perturbation of an angle (rad). Not smaller: a perturbation that moves the touchdown
/// by less than the 1 ms control period makes the map rough (on the 0.8 m/s walk at 1 and
/// 2 mrad the dominant |eigenvalue| read 2.56 and 0.87; from 4 mrad on it reads 0.38-0.43
/// at every size up to 16 mrad), and it is still small against the gait (joints swing
/// about 1 rad).
pub const EPS_POSITION: f64 = 8e-3;
/// Perturbation of a rate (rad/s, m/s), in the same proportion to the gait's rates
/// (several rad/s) as [`EPS_POSITION`] to its angles.
pub const EPS_VELOCITY: f64 = 8e-2;
/// The perturbations are these multiples of [`EPS_POSITION`] and [`EPS_VELOCITY`]: a
/// map that is smooth at the perturbations' scale gives the same eigenvalue at each; a
/// rough one (impacts timed to the 1 ms period, saturated torques, slipping feet) does
/// not, and the spread says so.
pub const SCALES: [f64; 3] = [0.5, 1.0, 2.0];
/// Largest relative spread of the dominant |eigenvalue| over [`SCALES`] for which it is
/// called well determined.
pub const MAX_SPREAD: f64 = 0.25;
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
    /// Base perturbation of the angles (rad) and of the rates (rad/s, m/s).
    pub epsilon: [f64; 2],
    /// The multiples of `epsilon` the map was measured at (central differences).
    pub scales: Vec<f64>,
    /// The dominant |eigenvalue| at each scale.
    pub max_abs_by_scale: Vec<f64>,
    /// The dominant |eigenvalue|: the median over the scales.
    pub max_abs_eigenvalue: f64,
    /// (largest - smallest) / median of `max_abs_by_scale`.
    pub spread: f64,
    /// `spread` within [`MAX_SPREAD`]: the finite differences agree.
    pub well_determined: bool,
    /// Every eigenvalue (re, im) at the middle scale.
    pub eigenvalues: Vec<[f64; 2]>,
    /// The Jacobian at the middle scale, row-major, in units of the perturbations.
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
        // A perturbation at the section may move the feet across each other again: the
        // detector's refractory time keeps that from counting as the next crossing.
        let crossed = ms.update(k.right.foot.pos.x - k.left.foot.pos.x, world.time());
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
    let n = COORDINATES.len();
    let base = |i: usize| {
        if COORDINATES[i].0 {
            EPS_POSITION
        } else {
            EPS_VELOCITY
        }
    };
    let mut per_scale = Vec::new();
    for &k in &SCALES {
        // Central differences, in units of the perturbation on both sides (a diagonal
        // similarity of the map's Jacobian: the same eigenvalues).
        let mut jac = vec![vec![0.0f64; n]; n];
        for (j, &(_, _, name)) in COORDINATES.iter().enumerate() {
            let eps = k * base(j);
            let plus = rerun(make, section, Some((j, eps)))
                .map_err(|e| format!("perturbing {name} by +{eps}: {e}"))?;
            let minus = rerun(make, section, Some((j, -eps)))
                .map_err(|e| format!("perturbing {name} by -{eps}: {e}"))?;
            let (yp, ym) = (restrict(&plus.at), restrict(&minus.at));
            for i in 0..n {
                jac[i][j] = (yp[i] - ym[i]) / (2.0 * k * base(i));
            }
        }
        let eig = eigen::eigenvalues(&jac).ok_or("the eigenvalue iteration did not converge")?;
        let max_abs = eig.iter().map(|&(r, i)| r.hypot(i)).fold(0.0, f64::max);
        per_scale.push((max_abs, eig, jac));
    }
    let by_scale: Vec<f64> = per_scale.iter().map(|p| p.0).collect();
    let mut sorted = by_scale.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let spread = (sorted[sorted.len() - 1] - sorted[0]) / median.max(1e-12);
    // The eigenvalues and Jacobian reported are those of the middle perturbation.
    let (_, eig, jac) = per_scale.swap_remove(SCALES.len() / 2);
    Ok(StrideMap {
        section_step: section,
        section_time: nominal.section_time,
        dim: n,
        epsilon: [EPS_POSITION, EPS_VELOCITY],
        scales: SCALES.to_vec(),
        max_abs_by_scale: by_scale,
        max_abs_eigenvalue: median,
        spread,
        well_determined: spread <= MAX_SPREAD,
        eigenvalues: eig.iter().map(|&(r, i)| [r, i]).collect(),
        jacobian: jac,
    })
}
