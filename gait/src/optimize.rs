//! The gait optimiser: a penalty Levenberg-Marquardt over the design vector.
//!
//! Why our own: the problem is ~17 unknowns and ~500 residuals, each evaluation one
//! zero-dynamics step (tens of microseconds), so a dense Gauss-Newton with
//! finite-difference Jacobians converges in about a second per gait. The merit is the
//! scalar cost (a smooth mechanical cost of transport plus a small torque regulariser)
//! plus the squared residuals; the constraints enter as hinge residuals `w max(0, g)`
//! whose weight rises in stages (an exterior penalty), with design margins inside the
//! true limits so that what the penalty leaves of a violation still meets them; [`check`]
//! then re-evaluates every limit. The scalar cost gets its curvature from a damped BFGS
//! matrix ([`levenberg_marquardt`]). `argmin` has no constrained least-squares solver and
//! `optimization_engine` (PANOC) would need the same residuals and its own tuning for no
//! gain at this size, and neither is in the workspace's lock file; this keeps the crate
//! dependency-free and bit-reproducible.

use crate::chain::Chain;
use crate::hzd::{evaluate, param, StepEvaluation, INTERVALS, OUTPUTS, PARAMS};
use crate::real::solve;

/// The limits a gait must meet (the issue's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Joint moment bound (N m).
    pub torque: f64,
    /// Design bound on the stance foot's `|Fx / Fy|` (the ground's mu is 0.8).
    pub friction_ratio: f64,
    /// Least knee angle (rad): `A` is singular with straight legs.
    pub knee: f64,
    /// Least swing-foot height at mid-swing (m).
    pub clearance: f64,
    /// Largest `|lambda|` of the stride map.
    pub eigenvalue: f64,
    /// Largest `|speed - target|` (m/s).
    pub speed_tolerance: f64,
}

impl Limits {
    /// 80 N m, `|Fx/Fy| <= 0.6`, knees >= 0.05 rad, 5 cm clearance, `|lambda| <= 0.6`,
    /// speed within 0.01 m/s.
    pub const ISSUE: Limits = Limits {
        torque: 80.0,
        friction_ratio: 0.6,
        knee: 0.05,
        clearance: 0.05,
        eigenvalue: 0.6,
        speed_tolerance: 0.01,
    };
}

/// The design targets, inside [`Limits::ISSUE`] by a margin.
///
/// 70 N m leaves the plant's controller 10 N m for the double-support transient and the
/// output errors: at 76 the minimum-CoT gaits ran into the 80 N m clamp on ~10% of the
/// plant's ticks (0.8 m/s), at 70 on ~1%, for 0.001 more cost of transport.
const DESIGN_TORQUE: f64 = 70.0;
const DESIGN_FRICTION: f64 = 0.5;
const DESIGN_KNEE: f64 = 0.1;
const DESIGN_CLEARANCE: f64 = 0.06;
/// The stride map's eigenvalue is held at or below 0.5, 0.1 inside the issue's 0.6: the
/// compliant plant's comes out ~0.02 higher. It is the binding constraint on the cost of
/// transport (at 0.8 m/s the optimum's CoT against this bound: 0.45: 0.130, 0.50: 0.113,
/// 0.53: 0.106, 0.55: 0.100, 0.58: 0.093), and the torque bound the other.
const DESIGN_EIGENVALUE: f64 = 0.50;
/// Highest swing-foot lift (m).
const DESIGN_MAX_LIFT: f64 = 0.12;
/// Least stance normal force (N): well above zero, so the foot stays loaded.
const DESIGN_NORMAL: f64 = 60.0;
/// Least phase rate (rad/s): the hip must pass over the foot with margin.
const DESIGN_RATE: f64 = 0.35;
/// Largest torso lean either way (rad).
const DESIGN_TORSO: f64 = 0.45;

/// Joint range kept by every design (rad): hips within +-1.5, knees below 1.5.
const JOINT_RANGE: f64 = 1.5;

/// Weight of the coefficients' second differences (1/rad). Lower lets the cost of
/// transport fall a little further (0.3: 0.121 at 0.8 m/s, 0.1: 0.113, 0.03: 0.110) but
/// below 0.1 the optimum starts to depend on the first guess (0: 0.126 from the usual one).
const SMOOTHING: f64 = 0.1;

/// `max(0, x)`.
fn hinge(x: f64) -> f64 {
    x.max(0.0)
}

/// Weight of the cost of transport in the merit (the constraints' hinge residuals are of
/// order one per unit of violation).
const COT_WEIGHT: f64 = 10.0;
/// Weight of `integral |u|^2 dt / step length`, per (80 N m)^2: a small regulariser that
/// keeps the torques smooth where the cost of transport is flat.
const EFFORT_WEIGHT: f64 = 0.01;

/// A design's merit for a target speed (m/s): the scalar cost (smooth cost of transport
/// plus the torque regulariser) and the least-squares residuals (smoothness and the
/// constraints' hinges with weight `w`); the merit is `cost + sum r^2`.
pub fn residuals(chain: &Chain<f64>, speed: f64, w: f64, p: &[f64; PARAMS]) -> Option<Merit> {
    let e = evaluate(chain, p)?;
    let mg = chain.total_mass() * chain.gravity();
    let mut r = Vec::with_capacity(12 * (INTERVALS + 1) + 16);
    let cost = COT_WEIGHT * e.smooth_cost_of_transport + EFFORT_WEIGHT * e.effort / (80.0 * 80.0);
    // Smooth outputs: a light penalty on the coefficients' second differences keeps the
    // optimiser away from wiggling shapes the plant's controller cannot follow.
    for c in &e.vc.coeffs {
        for k in 1..c.len() - 1 {
            r.push(SMOOTHING * (c[k + 1] - 2.0 * c[k] + c[k - 1]));
        }
    }
    r.push(w * (e.speed - speed) / 0.01);
    r.push(w * (e.zeta_end - e.zeta_minus) / e.zeta_minus.max(1e-3));
    for n in &e.nodes {
        for t in n.torques {
            r.push(w * hinge(t.abs() / DESIGN_TORQUE - 1.0));
        }
        r.push(w * hinge((DESIGN_NORMAL - n.force[1]) / DESIGN_NORMAL));
        r.push(w * hinge((n.force[0].abs() - DESIGN_FRICTION * n.force[1]) / (0.1 * mg)));
        for k in n.knees {
            r.push(w * hinge((DESIGN_KNEE - k) / 0.05));
            r.push(w * hinge((k - JOINT_RANGE) / 0.05));
        }
        for b in n.hips {
            r.push(w * hinge((b.abs() - JOINT_RANGE) / 0.05));
        }
        // Swing foot above a parabola through 0 at both ends and the clearance at s = 1/2.
        let floor = DESIGN_CLEARANCE * 4.0 * n.s * (1.0 - n.s);
        if n.s > 0.0 && n.s < 1.0 {
            r.push(w * hinge((floor - n.swing_height) / 0.01));
        }
        // ...and not lifted absurdly high: such steps are far off the plant's behaviour.
        r.push(w * hinge((n.swing_height - DESIGN_MAX_LIFT) / 0.01));
        let zmin = 0.5 * DESIGN_RATE * DESIGN_RATE;
        r.push(w * hinge((zmin - n.zeta) / zmin));
        r.push(w * hinge((n.torso.abs() - DESIGN_TORSO) / 0.1));
    }
    let imp = &e.impact;
    let norm = (imp.impulse[0].powi(2) + imp.impulse[1].powi(2))
        .sqrt()
        .max(1e-9);
    r.push(w * hinge(-imp.impulse[1] / norm + 0.2));
    r.push(w * hinge((imp.impulse[0].abs() - DESIGN_FRICTION * imp.impulse[1]) / norm));
    r.push(w * hinge(0.05 - imp.liftoff_vy) * 10.0);
    r.push(w * hinge((e.eigenvalue.abs() - DESIGN_EIGENVALUE) / 0.05));
    r.push(w * hinge(0.3 - imp.delta));
    r.push(w * hinge(0.15 - p[param::STEP_LENGTH]) * 10.0);
    r.push(w * hinge(p[param::STEP_LENGTH] - 0.75) * 10.0);
    Some((cost, r))
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// A design's merit terms: the scalar cost and the least-squares residuals.
pub type Merit = (f64, Vec<f64>);

/// A merit's value: `cost + sum r^2`.
fn merit(m: &Merit) -> f64 {
    m.0 + sum_sq(&m.1)
}

/// Minimises `cost(p) + sum r(p)^2` by a structured quasi-Newton Levenberg-Marquardt: the
/// residuals' curvature is Gauss-Newton's `2 J^T J` (forward-difference `J`), the scalar
/// cost's a damped BFGS matrix built from its finite-difference gradients. Gauss-Newton on
/// `sqrt(cost)` alone, as before, has rank-one curvature in the cost and crawls along its
/// valleys; the BFGS term gives it the missing directions. An evaluation that fails
/// (`None`) rejects the step. Returns the best point and its merit.
pub fn levenberg_marquardt(
    f: &dyn Fn(&[f64; PARAMS]) -> Option<Merit>,
    p0: &[f64; PARAMS],
    iterations: usize,
) -> Option<([f64; PARAMS], f64)> {
    let mut p = *p0;
    let mut m = f(&p)?;
    let mut value = merit(&m);
    let mut mu = 1e-3;
    let mut bfgs = [[0.0; PARAMS]; PARAMS];
    let mut previous: Option<([f64; PARAMS], [f64; PARAMS])> = None;
    for _ in 0..iterations {
        let (cost, r) = (&m.0, &m.1);
        let mut jac = vec![[0.0; PARAMS]; r.len()];
        let mut grad_cost = [0.0; PARAMS];
        for k in 0..PARAMS {
            let h = 1e-6 * p[k].abs().max(1.0);
            let mut pk = p;
            pk[k] += h;
            let (ck, rk) = f(&pk)?;
            if rk.len() != r.len() {
                return None;
            }
            grad_cost[k] = (ck - cost) / h;
            for (row, (a, b)) in jac.iter_mut().zip(rk.iter().zip(r)) {
                row[k] = (a - b) / h;
            }
        }
        // Damped BFGS (Powell): keeps the matrix positive definite when the cost's
        // curvature along the step is negative or noisy.
        if let Some((p_old, g_old)) = previous {
            let sv: [f64; PARAMS] = core::array::from_fn(|i| p[i] - p_old[i]);
            let yv: [f64; PARAMS] = core::array::from_fn(|i| grad_cost[i] - g_old[i]);
            let bs: [f64; PARAMS] =
                core::array::from_fn(|i| (0..PARAMS).map(|j| bfgs[i][j] * sv[j]).sum());
            let sbs: f64 = (0..PARAMS).map(|i| sv[i] * bs[i]).sum();
            let sy: f64 = (0..PARAMS).map(|i| sv[i] * yv[i]).sum();
            if sbs <= 0.0 {
                // First step (or a null matrix): Shanno-Phua scaling of the identity.
                let yy: f64 = yv.iter().map(|v| v * v).sum();
                if sy > 1e-12 * yy.sqrt() * sv.iter().map(|v| v * v).sum::<f64>().sqrt() {
                    for i in 0..PARAMS {
                        bfgs[i][i] = yy / sy;
                    }
                }
            } else {
                let theta = if sy >= 0.2 * sbs {
                    1.0
                } else {
                    0.8 * sbs / (sbs - sy)
                };
                let rv: [f64; PARAMS] =
                    core::array::from_fn(|i| theta * yv[i] + (1.0 - theta) * bs[i]);
                let sr: f64 = (0..PARAMS).map(|i| sv[i] * rv[i]).sum();
                if sr > 0.0 {
                    for i in 0..PARAMS {
                        for j in 0..PARAMS {
                            bfgs[i][j] += rv[i] * rv[j] / sr - bs[i] * bs[j] / sbs;
                        }
                    }
                }
            }
        }
        previous = Some((p, grad_cost));
        let mut hess = bfgs;
        let mut grad = grad_cost;
        for (row, ri) in jac.iter().zip(r) {
            for i in 0..PARAMS {
                if row[i] == 0.0 {
                    continue;
                }
                grad[i] += 2.0 * row[i] * ri;
                for j in 0..PARAMS {
                    hess[i][j] += 2.0 * row[i] * row[j];
                }
            }
        }
        let floor = 1e-6 * (0..PARAMS).fold(0.0f64, |a, i| a.max(hess[i][i]));
        let mut improved = false;
        for _ in 0..12 {
            let mut a = hess;
            for (i, row) in a.iter_mut().enumerate() {
                row[i] += mu * (hess[i][i] + floor + 1e-9);
            }
            let Some(dp) = solve(a, grad.map(|v| -v)) else {
                mu *= 10.0;
                continue;
            };
            let trial: [f64; PARAMS] = core::array::from_fn(|i| p[i] + dp[i]);
            match f(&trial) {
                Some(mt) if mt.1.len() == r.len() && merit(&mt) < value => {
                    let v = merit(&mt);
                    let gain = value - v;
                    p = trial;
                    m = mt;
                    value = v;
                    mu = (mu / 3.0).max(1e-9);
                    improved = gain > 1e-12 * value.abs().max(1e-12);
                    break;
                }
                _ => mu *= 4.0,
            }
        }
        if !improved {
            break;
        }
    }
    Some((p, value))
}

/// A first guess for a speed (m/s): a step that grows with speed, both knees bent at
/// touchdown, a little forward lean, outputs interpolated between the end poses with the
/// swing knee folded at mid-swing.
pub fn initial_guess(chain: &Chain<f64>, speed: f64) -> [f64; PARAMS] {
    use param::*;
    let mut p = [0.0; PARAMS];
    p[STEP_LENGTH] = 0.28 + 0.15 * speed;
    p[KNEE_STANCE] = 0.25;
    p[KNEE_SWING] = 0.25;
    p[TORSO] = 0.1;
    let end = crate::hzd::touchdown_pose(chain, p[0], p[1], p[2], p[3]).unwrap_or([0.0; 4]);
    let start = [end[1], end[0], end[3], end[2]];
    for i in 0..OUTPUTS {
        let lerp = |k: f64| start[i] + k / 5.0 * (end[i] - start[i]);
        p[A2 + i] = lerp(2.0);
        p[A3 + i] = lerp(3.0);
        p[A4 + i] = lerp(4.0);
    }
    // Swing knee folded in mid-swing for clearance.
    p[A2 + 3] += 0.8;
    p[A3 + 3] += 0.8;
    p[RATE_MINUS] = speed / 0.7;
    p
}

/// Every limit of [`Limits`] (and periodicity, loaded stance foot, forward phase rate,
/// impact pushing up) re-evaluated on a design: the violations, empty if none.
pub fn check(e: &StepEvaluation, speed: f64, limits: &Limits) -> Vec<String> {
    let mut bad = Vec::new();
    let mut need = |ok: bool, what: String| {
        if !ok {
            bad.push(what);
        }
    };
    need(
        (e.speed - speed).abs() <= limits.speed_tolerance,
        format!("speed {:.4} m/s for {speed}", e.speed),
    );
    need(
        (e.zeta_end - e.zeta_minus).abs() <= 1e-3 * e.zeta_minus,
        format!("not periodic: zeta {} -> {}", e.zeta_minus, e.zeta_end),
    );
    need(
        e.peak_torque() <= limits.torque,
        format!("peak torque {:.1} N m", e.peak_torque()),
    );
    need(
        e.min_normal_force() > 0.0,
        format!("stance normal force {:.1} N", e.min_normal_force()),
    );
    need(
        e.peak_friction_ratio() <= limits.friction_ratio,
        format!("friction ratio {:.3}", e.peak_friction_ratio()),
    );
    need(
        e.min_knee() >= limits.knee,
        format!("knee {:.3} rad", e.min_knee()),
    );
    need(
        e.mid_swing_clearance() >= limits.clearance,
        format!("mid-swing clearance {:.3} m", e.mid_swing_clearance()),
    );
    need(
        e.eigenvalue.abs() <= limits.eigenvalue,
        format!("stride-map eigenvalue {:.3}", e.eigenvalue),
    );
    need(e.min_rate() > 0.0, "phase rate reaches zero".to_string());
    let interior_clear = e
        .nodes
        .iter()
        .filter(|n| n.s > 0.0 && n.s < 1.0)
        .all(|n| n.swing_height > 0.0);
    need(
        interior_clear,
        "swing foot touches the ground early".to_string(),
    );
    let imp = &e.impact;
    need(
        imp.impulse[1] > 0.0 && imp.impulse[0].abs() <= limits.friction_ratio * imp.impulse[1],
        format!("impact impulse {:?}", imp.impulse),
    );
    need(
        imp.liftoff_vy > 0.0,
        format!("lifting foot pulled down ({:.3})", imp.liftoff_vy),
    );
    bad
}

/// A designed gait.
#[derive(Debug, Clone)]
pub struct Design {
    /// The target speed (m/s).
    pub target_speed: f64,
    /// The design vector.
    pub params: [f64; PARAMS],
    /// Its evaluation.
    pub step: StepEvaluation,
}

/// Designs the gait for `speed` (m/s) from `start`: penalty stages of rising weight.
/// Errors with the violated limits if the optimum still breaks one.
pub fn design(chain: &Chain<f64>, speed: f64, start: &[f64; PARAMS]) -> Result<Design, String> {
    design_with(chain, speed, start, 200)
}

/// [`design`] with `iterations` Levenberg-Marquardt iterations in the first stage: many
/// from a rough first guess, fewer from a neighbouring optimum.
pub fn design_with(
    chain: &Chain<f64>,
    speed: f64,
    start: &[f64; PARAMS],
    iterations: usize,
) -> Result<Design, String> {
    let mut p = *start;
    // The first, light-penalty stage is where the cost is optimised and LM needs many
    // (cheap) iterations there; the later stages only tighten the constraints.
    for (w, iterations) in [(3.0, iterations), (30.0, 200), (300.0, 200), (3000.0, 200)] {
        let f = |x: &[f64; PARAMS]| residuals(chain, speed, w, x);
        p = levenberg_marquardt(&f, &p, iterations)
            .ok_or_else(|| format!("{speed} m/s: the start point cannot be evaluated"))?
            .0;
    }
    // The penalty leaves a small periodicity error: move the touchdown rate onto the
    // exact fixed point of the (affine) stride map, zeta* = K / (1 - lambda).
    let step = evaluate(chain, &p).ok_or_else(|| format!("{speed} m/s: no evaluation"))?;
    let offset = step.zeta_end - step.eigenvalue * step.zeta_minus;
    let fixed = offset / (1.0 - step.eigenvalue);
    if step.eigenvalue < 1.0 && fixed > 0.0 {
        p[param::RATE_MINUS] = (2.0 * fixed).sqrt();
    }
    let step = evaluate(chain, &p).ok_or_else(|| format!("{speed} m/s: no evaluation"))?;
    let bad = check(&step, speed, &Limits::ISSUE);
    if bad.is_empty() {
        Ok(Design {
            target_speed: speed,
            params: p,
            step,
        })
    } else {
        Err(format!("{speed} m/s: {}", bad.join(", ")))
    }
}
