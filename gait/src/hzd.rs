//! Hybrid zero dynamics of one step: virtual constraints, the pinned-foot zero dynamics,
//! the rigid impact with relabelling, and the whole step's figures and constraints.
//!
//! Design coordinates call the stance leg the left one: after every touchdown the legs
//! are relabelled ([`swap_legs`]). The outputs are `y = q_a - h_d(theta)` with
//! `q_a = [beta_st, beta_sw, gamma_st, gamma_sw]` (`q[3..7]`, the model's order) and the
//! phase variable `theta = alpha - beta_st + gamma_st / 2`: the absolute angle of the line
//! from the stance foot to the hip, clockwise from vertical, exactly so when `l1 = l2`
//! (RABBIT's; else the angle of the thigh-shank bisector). It is linear in `q`, so the
//! constraints `q_a = h_d(theta)` define `alpha` explicitly.

use biped_model::{idx, DOF};

use crate::bezier::{self, COEFFS, DEGREE};
use crate::chain::{swap_legs, Chain, Leg};
use crate::real::{solve, Real};

/// Number of virtual constraints (actuated joints).
pub const OUTPUTS: usize = 4;

/// `d theta / dq` in design coordinates (stance = left).
pub const PHASE_ROW: [f64; DOF] = [0.0, 0.0, 1.0, -1.0, 0.0, 0.5, 0.0];

/// The phase variable `theta = alpha - beta_st + gamma_st / 2` (rad) of design-frame
/// coordinates (or its rate, of rates).
pub fn phase_variable<R: Real>(q: &[R; DOF]) -> R {
    q[idx::ALPHA] - q[idx::BETA_L] + R::of(0.5) * q[idx::GAMMA_L]
}

/// A gait's virtual constraints: `h_d(theta) = B(s)`, `s = (theta - theta+) / (theta- -
/// theta+)`, a degree-5 Bezier polynomial per output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualConstraints<R> {
    /// The phase variable just after touchdown, where `s = 0` (rad).
    pub theta_plus: R,
    /// The phase variable at touchdown, where `s = 1` (rad).
    pub theta_minus: R,
    /// Bezier coefficients per output `[beta_st, beta_sw, gamma_st, gamma_sw]` (rad).
    pub coeffs: [[R; COEFFS]; OUTPUTS],
}

/// The wanted outputs at one phase: `h_d`, `dh_d/dtheta`, `d^2 h_d/dtheta^2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Desired<R> {
    /// The normalised phase `s`, clamped to `[0, 1]`.
    pub s: R,
    /// `h_d(theta)` (rad).
    pub h: [R; OUTPUTS],
    /// `dh_d/dtheta`.
    pub dh: [R; OUTPUTS],
    /// `d^2 h_d/dtheta^2` (1/rad).
    pub ddh: [R; OUTPUTS],
}

impl<R: Real> VirtualConstraints<R> {
    /// The normalised phase `s` of `theta`, not clamped.
    pub fn phase(&self, theta: R) -> R {
        (theta - self.theta_plus) / (self.theta_minus - self.theta_plus)
    }

    /// `h_d` and its derivatives at `theta` (`s` clamped to `[0, 1]`: beyond the ends the
    /// polynomial is not extrapolated).
    pub fn desired(&self, theta: R) -> Desired<R> {
        let mut s = self.phase(theta);
        if s < R::ZERO {
            s = R::ZERO;
        }
        if s > R::ONE {
            s = R::ONE;
        }
        let inv = R::ONE / (self.theta_minus - self.theta_plus);
        let mut d = Desired {
            s,
            h: [R::ZERO; OUTPUTS],
            dh: [R::ZERO; OUTPUTS],
            ddh: [R::ZERO; OUTPUTS],
        };
        for i in 0..OUTPUTS {
            let [v, d1, d2] = bezier::eval(&self.coeffs[i], s);
            d.h[i] = v;
            d.dh[i] = d1 * inv;
            d.ddh[i] = d2 * inv * inv;
        }
        d
    }

    /// The same constraints in another float type.
    pub fn cast<S: Real>(&self) -> VirtualConstraints<S> {
        VirtualConstraints {
            theta_plus: S::of(self.theta_plus.to_f64()),
            theta_minus: S::of(self.theta_minus.to_f64()),
            coeffs: self.coeffs.map(|c| c.map(|v| S::of(v.to_f64()))),
        }
    }
}

/// A configuration on the constraint surface with the stance foot at the origin, and its
/// first two derivatives along the phase: `q(theta)`, `sigma = dq/dtheta`,
/// `sigma' = d^2q/dtheta^2`. So `q' = sigma theta'` and
/// `q'' = sigma theta'' + sigma' theta'^2`.
#[derive(Debug, Clone, Copy)]
pub struct Pose {
    /// Generalised coordinates (m, rad).
    pub q: [f64; DOF],
    /// `dq/dtheta`.
    pub sigma: [f64; DOF],
    /// `d^2q/dtheta^2`.
    pub sigma_d: [f64; DOF],
    /// The wanted outputs.
    pub desired: Desired<f64>,
}

/// The pose at phase `theta` on the constraint surface.
pub fn pose(chain: &Chain<f64>, vc: &VirtualConstraints<f64>, theta: f64) -> Pose {
    let d = vc.desired(theta);
    let (l1, l2) = chain.lengths();
    let r0 = chain_r0(chain);
    let alpha = theta + d.h[0] - 0.5 * d.h[2];
    let alpha_d = 1.0 + d.dh[0] - 0.5 * d.dh[2];
    let alpha_dd = d.ddh[0] - 0.5 * d.ddh[2];
    let mut q = [0.0; DOF];
    let mut sigma = [0.0; DOF];
    let mut sigma_d = [0.0; DOF];
    q[idx::ALPHA] = alpha;
    sigma[idx::ALPHA] = alpha_d;
    sigma_d[idx::ALPHA] = alpha_dd;
    q[3..].copy_from_slice(&d.h);
    sigma[3..].copy_from_slice(&d.dh);
    sigma_d[3..].copy_from_slice(&d.ddh);
    // The torso mass from the pinned stance foot: foot + l2 u(shank) + l1 u(thigh) +
    // r0 u(alpha), each angle with its first two phase derivatives.
    let thigh = (alpha - d.h[0], alpha_d - d.dh[0], alpha_dd - d.ddh[0]);
    let shank = (thigh.0 + d.h[2], thigh.1 + d.dh[2], thigh.2 + d.ddh[2]);
    for (c, (a, a1, a2)) in [(r0, (alpha, alpha_d, alpha_dd)), (l1, thigh), (l2, shank)] {
        let (s, co) = (a.sin(), a.cos());
        q[idx::X0] += c * s;
        q[idx::Y0] += c * co;
        sigma[idx::X0] += c * co * a1;
        sigma[idx::Y0] -= c * s * a1;
        sigma_d[idx::X0] += c * (co * a2 - s * a1 * a1);
        sigma_d[idx::Y0] += c * (-s * a2 - co * a1 * a1);
    }
    Pose {
        q,
        sigma,
        sigma_d,
        desired: d,
    }
}

fn chain_r0(chain: &Chain<f64>) -> f64 {
    // The hip sits r0 below the torso mass: read it back from the chain's kinematics.
    let mut q = [0.0; DOF];
    q[idx::Y0] = 1.0;
    1.0 - chain.hip(&q)[1]
}

/// The zero dynamics at one phase: the solution `X = [theta'', M (4), F (2)]` of
/// `A (sigma theta'' + sigma' theta'^2) = b(q, sigma theta') + (0, 0, 0, M) + J^T F`
/// is affine in `theta'^2`: `X = x0 + theta'^2 x1`.
#[derive(Debug, Clone, Copy)]
pub struct ZeroDynamicsPoint {
    /// The pose.
    pub pose: Pose,
    /// `X` at `theta' = 0`: `[theta'' (rad/s^2), M (N m), F (N)]`.
    pub x0: [f64; DOF],
    /// The coefficient of `theta'^2` in `X`.
    pub x1: [f64; DOF],
}

/// The zero dynamics at phase `theta`; `None` where the system is singular.
pub fn zero_dynamics(
    chain: &Chain<f64>,
    vc: &VirtualConstraints<f64>,
    theta: f64,
) -> Option<ZeroDynamicsPoint> {
    let pose = pose(chain, vc, theta);
    let (a, b_rest) = chain.dynamics(&pose.q, &[0.0; DOF]);
    let (_, b_moving) = chain.dynamics(&pose.q, &pose.sigma);
    let foot = chain.foot(Leg::Left, &pose.q, &[0.0; DOF]);
    let mut k = [[0.0; DOF]; DOF];
    for i in 0..DOF {
        k[i][0] = (0..DOF).map(|j| a[i][j] * pose.sigma[j]).sum();
        k[i][5] = -foot.jac[0][i];
        k[i][6] = -foot.jac[1][i];
    }
    for j in 0..OUTPUTS {
        k[3 + j][1 + j] = -1.0;
    }
    // theta' = 1 minus theta' = 0: the velocity terms alone.
    let rhs1: [f64; DOF] = core::array::from_fn(|i| {
        b_moving[i] - b_rest[i] - (0..DOF).map(|j| a[i][j] * pose.sigma_d[j]).sum::<f64>()
    });
    Some(ZeroDynamicsPoint {
        pose,
        x0: solve(k, b_rest)?,
        x1: solve(k, rhs1)?,
    })
}

/// The parameters the optimiser moves.
pub const PARAMS: usize = 17;

/// Indices into the design vector.
pub mod param {
    /// Step length: the feet's distance at touchdown (m).
    pub const STEP_LENGTH: usize = 0;
    /// Stance knee at touchdown (rad).
    pub const KNEE_STANCE: usize = 1;
    /// Swing knee at touchdown (rad).
    pub const KNEE_SWING: usize = 2;
    /// Torso angle at touchdown (rad).
    pub const TORSO: usize = 3;
    /// The next-to-last Bezier coefficients (4, rad): the touchdown velocity direction.
    pub const A4: usize = 4;
    /// The third coefficients (4, rad).
    pub const A2: usize = 8;
    /// The fourth coefficients (4, rad).
    pub const A3: usize = 12;
    /// The phase rate just before touchdown (rad/s).
    pub const RATE_MINUS: usize = 16;
}

/// The touchdown pose `[beta_st, beta_sw, gamma_st, gamma_sw]` with both feet on the
/// ground `step` apart, from the knees and the torso angle. `None` if the legs cannot
/// reach.
pub fn touchdown_pose(
    chain: &Chain<f64>,
    step: f64,
    knee_stance: f64,
    knee_swing: f64,
    torso: f64,
) -> Option<[f64; OUTPUTS]> {
    let (l1, l2) = chain.lengths();
    let len = |g: f64| (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * g.cos()).sqrt();
    let bisect = |g: f64| (l2 * g.sin()).atan2(l1 + l2 * g.cos());
    let (ls, lw) = (len(knee_stance), len(knee_swing));
    if !(step > 1e-3) {
        return None;
    }
    let hx = (step * step + ls * ls - lw * lw) / (2.0 * step);
    let hy2 = ls * ls - hx * hx;
    if !(hy2 > 1e-4) {
        return None;
    }
    let hy = hy2.sqrt();
    // Each leg's foot-to-hip direction less the knee's share gives its thigh angle.
    let thigh_st = hx.atan2(hy) - bisect(knee_stance);
    let thigh_sw = (hx - step).atan2(hy) - bisect(knee_swing);
    Some([torso - thigh_st, torso - thigh_sw, knee_stance, knee_swing])
}

/// The result of the rigid impact at the end of a step, per unit pre-impact phase rate.
#[derive(Debug, Clone, Copy)]
pub struct ImpactResult {
    /// `theta'+ / theta'-`.
    pub delta: f64,
    /// The relabelled post-impact rates (design frame of the next step).
    pub qd_plus: [f64; DOF],
    /// The ground's impulse on the touching-down foot (N s per rad/s).
    pub impulse: [f64; 2],
    /// The lifting foot's vertical velocity just after impact (m/s per rad/s).
    pub liftoff_vy: f64,
    /// Kinetic energy after / before.
    pub energy_ratio: f64,
}

/// The rigid impact at pose `q` with rates `qd` (right foot touching down), then the
/// relabelling.
pub fn impact_map(chain: &Chain<f64>, q: &[f64; DOF], qd: &[f64; DOF]) -> Option<ImpactResult> {
    let (post, impulse) = chain.impact(Leg::Right, q, qd)?;
    let before = chain.kinetic_energy(q, qd);
    let after = chain.kinetic_energy(q, &post);
    let liftoff_vy = chain.foot(Leg::Left, q, &post).vel[1];
    let qd_plus = swap_legs(&post);
    let theta_rate_minus = phase_variable(qd);
    Some(ImpactResult {
        delta: phase_variable(&qd_plus) / theta_rate_minus,
        qd_plus,
        impulse,
        liftoff_vy,
        energy_ratio: after / before,
    })
}

/// The virtual constraints of a design vector, and the impact at its touchdown. The
/// first coefficients are the relabelled touchdown pose (periodic outputs) and the second
/// make the post-impact rates tangent to the constraint surface (impact invariance), so
/// the step map stays on the zero dynamics.
pub fn constraints_of(
    chain: &Chain<f64>,
    p: &[f64; PARAMS],
) -> Option<(VirtualConstraints<f64>, ImpactResult)> {
    use param::*;
    let end = touchdown_pose(
        chain,
        p[STEP_LENGTH],
        p[KNEE_STANCE],
        p[KNEE_SWING],
        p[TORSO],
    )?;
    let start = [end[1], end[0], end[3], end[2]];
    let theta_minus = p[TORSO] - end[0] + 0.5 * end[2];
    let theta_plus = p[TORSO] - start[0] + 0.5 * start[2];
    if !(theta_minus - theta_plus > 0.05) {
        return None;
    }
    let mut vc = VirtualConstraints {
        theta_plus,
        theta_minus,
        coeffs: [[0.0; COEFFS]; OUTPUTS],
    };
    for i in 0..OUTPUTS {
        vc.coeffs[i][0] = start[i];
        vc.coeffs[i][2] = p[A2 + i];
        vc.coeffs[i][3] = p[A3 + i];
        vc.coeffs[i][4] = p[A4 + i];
        vc.coeffs[i][5] = end[i];
    }
    // The pre-impact state does not depend on coefficient 1.
    let pre = pose(chain, &vc, theta_minus);
    let imp = impact_map(chain, &pre.q, &pre.sigma)?;
    if !(imp.delta.abs() > 1e-3) {
        return None;
    }
    let span = (theta_minus - theta_plus) / DEGREE as f64;
    for i in 0..OUTPUTS {
        vc.coeffs[i][1] = start[i] + span * imp.qd_plus[3 + i] / imp.delta;
    }
    Some((vc, imp))
}

/// The smoothing of the positive part of joint power per unit phase, `M_j sigma_j`
/// (N m/rad): small beside the peaks (tens), so the smooth cost is within a few per cent
/// of the true one.
pub const SMOOTH_POWER: f64 = 0.5;

/// Phase grid intervals per step (even, for Simpson's rule).
pub const INTERVALS: usize = 40;

/// The step's figures at one node of the phase grid.
#[derive(Debug, Clone, Copy)]
pub struct Node {
    /// Normalised phase.
    pub s: f64,
    /// `theta'^2 / 2` (rad^2/s^2).
    pub zeta: f64,
    /// Joint moments `[hip_st, hip_sw, knee_st, knee_sw]` (N m).
    pub torques: [f64; OUTPUTS],
    /// The ground's force on the stance foot (N).
    pub force: [f64; 2],
    /// Knees `[stance, swing]` (rad).
    pub knees: [f64; 2],
    /// Hips `[stance, swing]` (rad).
    pub hips: [f64; 2],
    /// Swing foot height (m).
    pub swing_height: f64,
    /// Torso angle (rad).
    pub torso: f64,
}

/// One step of a design evaluated on the zero dynamics.
#[derive(Debug, Clone)]
pub struct StepEvaluation {
    /// The virtual constraints.
    pub vc: VirtualConstraints<f64>,
    /// The impact.
    pub impact: ImpactResult,
    /// Mean forward speed, step length / step time (m/s).
    pub speed: f64,
    /// Step length (m).
    pub step_length: f64,
    /// Step time (s).
    pub step_time: f64,
    /// The restricted Poincare map's eigenvalue (its slope in `zeta-`): `Phi delta^2`.
    pub eigenvalue: f64,
    /// `zeta` at touchdown, the design's (rad^2/s^2).
    pub zeta_minus: f64,
    /// `zeta` reached at touchdown from `delta^2 zeta-`: equals `zeta_minus` on a
    /// periodic gait.
    pub zeta_end: f64,
    /// `integral |u|^2 dt / step length` (N^2 m s).
    pub effort: f64,
    /// Mechanical cost of transport: positive joint work / (m g step length).
    pub cost_of_transport: f64,
    /// The same with `max(0, P)` replaced by the smooth `(P + sqrt(P^2 + eps^2)) / 2`
    /// ([`SMOOTH_POWER`]): what the optimiser minimises, since its finite-difference
    /// Jacobians and quasi-Newton curvature need a differentiable cost.
    pub smooth_cost_of_transport: f64,
    /// The grid.
    pub nodes: Vec<Node>,
}

impl StepEvaluation {
    /// Peak `|M|` over the step (N m).
    pub fn peak_torque(&self) -> f64 {
        self.nodes
            .iter()
            .flat_map(|n| n.torques)
            .fold(0.0, |a, t| a.max(t.abs()))
    }
    /// Peak `|Fx / Fy|` of the stance foot.
    pub fn peak_friction_ratio(&self) -> f64 {
        self.nodes
            .iter()
            .fold(0.0, |a, n| a.max((n.force[0] / n.force[1]).abs()))
    }
    /// Least stance normal force (N).
    pub fn min_normal_force(&self) -> f64 {
        self.nodes.iter().fold(f64::MAX, |a, n| a.min(n.force[1]))
    }
    /// Least knee angle of either leg (rad).
    pub fn min_knee(&self) -> f64 {
        self.nodes
            .iter()
            .flat_map(|n| n.knees)
            .fold(f64::MAX, f64::min)
    }
    /// Swing foot height at mid-swing (`s = 0.5`) (m).
    pub fn mid_swing_clearance(&self) -> f64 {
        self.nodes[self.nodes.len() / 2].swing_height
    }
    /// Least phase rate over the step (rad/s).
    pub fn min_rate(&self) -> f64 {
        self.nodes
            .iter()
            .fold(f64::MAX, |a, n| a.min((2.0 * n.zeta.max(0.0)).sqrt()))
    }
}

/// Evaluates a design: virtual constraints, impact, zero dynamics integrated by RK4 in
/// `theta` (the zero dynamics is linear in `zeta = theta'^2 / 2`), the step's figures.
pub fn evaluate(chain: &Chain<f64>, p: &[f64; PARAMS]) -> Option<StepEvaluation> {
    let (vc, impact) = constraints_of(chain, p)?;
    let rate_minus = p[param::RATE_MINUS];
    evaluate_step(
        chain,
        &vc,
        &impact,
        0.5 * rate_minus * rate_minus,
        INTERVALS,
    )
}

/// Re-evaluates given virtual constraints (e.g. a table's, rounded to f32) from the
/// post-impact phase rate `rate_plus` (rad/s), on a grid of `intervals` (even): the impact
/// is recomputed from the constraints' own touchdown pose.
pub fn reevaluate(
    chain: &Chain<f64>,
    vc: &VirtualConstraints<f64>,
    rate_plus: f64,
    intervals: usize,
) -> Option<StepEvaluation> {
    let pre = pose(chain, vc, vc.theta_minus);
    let impact = impact_map(chain, &pre.q, &pre.sigma)?;
    let rate_minus = rate_plus / impact.delta;
    evaluate_step(chain, vc, &impact, 0.5 * rate_minus * rate_minus, intervals)
}

fn evaluate_step(
    chain: &Chain<f64>,
    vc: &VirtualConstraints<f64>,
    impact: &ImpactResult,
    zeta_minus: f64,
    intervals: usize,
) -> Option<StepEvaluation> {
    let (vc, impact) = (*vc, *impact);
    let span = vc.theta_minus - vc.theta_plus;
    let h = span / intervals as f64;
    let points: Vec<ZeroDynamicsPoint> = (0..=2 * intervals)
        .map(|j| zero_dynamics(chain, &vc, vc.theta_plus + 0.5 * h * j as f64))
        .collect::<Option<_>>()?;
    // d zeta / d theta = theta'' = x0 + 2 zeta x1.
    let slope = |j: usize, z: f64| points[j].x0[0] + 2.0 * z * points[j].x1[0];
    let homog = |j: usize, z: f64| 2.0 * z * points[j].x1[0];
    let rk4 = |f: &dyn Fn(usize, f64) -> f64, z0: f64| {
        let mut z = vec![z0];
        for i in 0..intervals {
            let (a, m, b) = (2 * i, 2 * i + 1, 2 * i + 2);
            let zi = z[i];
            let k1 = f(a, zi);
            let k2 = f(m, zi + 0.5 * h * k1);
            let k3 = f(m, zi + 0.5 * h * k2);
            let k4 = f(b, zi + h * k3);
            z.push(zi + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4));
        }
        z
    };
    let delta2 = impact.delta * impact.delta;
    let zeta = rk4(&slope, delta2 * zeta_minus);
    let phi = rk4(&homog, 1.0)[intervals];
    let total_mass = chain.total_mass();
    let g = chain.gravity();
    let mut nodes = Vec::with_capacity(intervals + 1);
    let (mut time, mut effort, mut work, mut smooth_work) = (0.0, 0.0, 0.0, 0.0);
    for (i, &z) in zeta.iter().enumerate() {
        let pt = &points[2 * i];
        let th2 = 2.0 * z;
        let x: [f64; DOF] = core::array::from_fn(|k| pt.x0[k] + th2 * pt.x1[k]);
        let torques = [x[1], x[2], x[3], x[4]];
        let q = &pt.pose.q;
        let swing = chain.foot(Leg::Right, q, &[0.0; DOF]);
        nodes.push(Node {
            s: i as f64 / intervals as f64,
            zeta: z,
            torques,
            force: [x[5], x[6]],
            knees: [q[idx::GAMMA_L], q[idx::GAMMA_R]],
            hips: [q[idx::BETA_L], q[idx::BETA_R]],
            swing_height: swing.pos[1],
            torso: q[idx::ALPHA],
        });
        // Simpson weights 1 4 2 4 ... 4 1.
        let w = if i == 0 || i == intervals {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        } * h
            / 3.0;
        let rate = th2.max(1e-4).sqrt();
        time += w / rate;
        effort += w * torques.iter().map(|t| t * t).sum::<f64>() / rate;
        // Power M_j q_j' = M_j sigma_j theta', so work is M_j sigma_j dtheta.
        work += w
            * (0..OUTPUTS)
                .map(|j| (torques[j] * pt.pose.sigma[3 + j]).max(0.0))
                .sum::<f64>();
        smooth_work += w
            * (0..OUTPUTS)
                .map(|j| {
                    let p = torques[j] * pt.pose.sigma[3 + j];
                    0.5 * (p + (p * p + SMOOTH_POWER * SMOOTH_POWER).sqrt())
                })
                .sum::<f64>();
    }
    // The feet's distance at touchdown.
    let pre = pose(chain, &vc, vc.theta_minus);
    let step_length = chain.foot(Leg::Right, &pre.q, &[0.0; DOF]).pos[0];
    Some(StepEvaluation {
        vc,
        impact,
        speed: step_length / time,
        step_length,
        step_time: time,
        eigenvalue: phi * delta2,
        zeta_minus,
        zeta_end: zeta[intervals],
        effort: effort / step_length,
        cost_of_transport: work / (total_mass * g * step_length),
        smooth_cost_of_transport: smooth_work / (total_mass * g * step_length),
        nodes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::initial_guess;
    use biped_model::Params;

    fn guess() -> (Chain<f64>, [f64; PARAMS]) {
        let chain = Chain::new(&Params::RABBIT);
        let p = initial_guess(&chain, 0.8);
        (chain, p)
    }

    /// Along the zero dynamics the pose keeps the stance foot at the origin, and the
    /// torques and force it returns, fed to the pinned-foot dynamics, give back
    /// `q'' = sigma theta'' + sigma' theta'^2` (so the stance foot does not accelerate).
    #[test]
    fn zero_dynamics_is_the_pinned_dynamics_on_the_constraints() {
        let (chain, p) = guess();
        let (vc, _) = constraints_of(&chain, &p).unwrap();
        for i in 0..=10 {
            let theta = vc.theta_plus + (vc.theta_minus - vc.theta_plus) * i as f64 / 10.0;
            let zd = zero_dynamics(&chain, &vc, theta).unwrap();
            let foot = chain.foot(Leg::Left, &zd.pose.q, &zd.pose.sigma);
            assert!(foot.pos[0].abs() < 1e-12 && foot.pos[1].abs() < 1e-12);
            // sigma keeps the foot still: J sigma = 0.
            assert!(foot.vel[0].abs() < 1e-12 && foot.vel[1].abs() < 1e-12);
            let rate = 1.3;
            let x: [f64; DOF] = core::array::from_fn(|k| zd.x0[k] + rate * rate * zd.x1[k]);
            let qd = zd.pose.sigma.map(|v| v * rate);
            let (qdd, force) = chain
                .pinned_dynamics(Leg::Left, &zd.pose.q, &qd, &[x[1], x[2], x[3], x[4]])
                .unwrap();
            for k in 0..DOF {
                let want = zd.pose.sigma[k] * x[0] + zd.pose.sigma_d[k] * rate * rate;
                assert!((qdd[k] - want).abs() < 1e-8 * (1.0 + want.abs()), "{k}");
            }
            assert!((force[0] - x[5]).abs() < 1e-7 && (force[1] - x[6]).abs() < 1e-7);
        }
    }

    /// `sigma` and `sigma'` are the phase derivatives of the pose (finite differences).
    #[test]
    fn pose_derivatives_match_finite_differences() {
        let (chain, p) = guess();
        let (vc, _) = constraints_of(&chain, &p).unwrap();
        let theta = 0.3 * vc.theta_plus + 0.7 * vc.theta_minus;
        let h = 1e-5;
        let (a, b, c) = (
            pose(&chain, &vc, theta - h),
            pose(&chain, &vc, theta),
            pose(&chain, &vc, theta + h),
        );
        for k in 0..DOF {
            assert!(((c.q[k] - a.q[k]) / (2.0 * h) - b.sigma[k]).abs() < 1e-7);
            assert!(((c.sigma[k] - a.sigma[k]) / (2.0 * h) - b.sigma_d[k]).abs() < 1e-5);
        }
    }

    /// The relabelled post-impact state lies on the constraint surface: pose
    /// `q_a+ = h_d(theta+)` and rates `q_a'+ = h_d'(theta+) theta'+` (impact invariance);
    /// the touchdown foot stops and kinetic energy does not rise.
    #[test]
    fn impact_lands_on_the_zero_dynamics() {
        let (chain, p) = guess();
        let (vc, imp) = constraints_of(&chain, &p).unwrap();
        let pre = pose(&chain, &vc, vc.theta_minus);
        let swing = chain.foot(Leg::Right, &pre.q, &pre.sigma);
        assert!(swing.pos[1].abs() < 1e-12, "touchdown foot on the ground");
        let q_plus = swap_legs(&pre.q);
        assert!((phase_variable(&q_plus) - vc.theta_plus).abs() < 1e-12);
        let d = vc.desired(vc.theta_plus);
        for j in 0..OUTPUTS {
            assert!((q_plus[3 + j] - d.h[j]).abs() < 1e-12);
            assert!((imp.qd_plus[3 + j] - d.dh[j] * imp.delta).abs() < 1e-9);
        }
        assert!(imp.energy_ratio <= 1.0 && imp.energy_ratio > 0.0);
    }
}
