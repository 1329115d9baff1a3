//! The walking controller: hybrid-zero-dynamics virtual constraints from the gait
//! library ([`table::GAITS`], made by `biped-gait`), tracked by input-output
//! linearisation on the model with the stance foot assumed pinned, plus PD on the
//! outputs.
//!
//! Each tick, in stance-leg coordinates (`q_a = [beta_st, beta_sw, gamma_st, gamma_sw]`):
//! 1. Phase `theta = alpha - beta_st + gamma_st / 2` (rad) and its rate from the
//!    estimate; `s = (theta - theta+) / (theta- - theta+)` clamped to `[0, 1]`.
//! 2. Wanted output accelerations `q_a'' = h' theta'' + h'' theta'^2 - kp y - kd y'`,
//!    `y = q_a - h(theta)`; with `alpha = theta + beta_st - gamma_st / 2` every `q''` is
//!    then affine in `(x0'', y0'', theta'')`.
//! 3. Those three and the stance foot's force `F` (5 unknowns) from the base rows of
//!    `A q'' = b + J^T F` and the pinned foot `J q'' = -J' q'` (a 5x5 solve, not the 13x13
//!    of the whole system); the joint moments then from the model's inverse dynamics
//!    ([`Model::inverse_dynamics`]) with that `q''` and `F`: the feed-forward and the PD
//!    in one.
//! 4. Touchdown from the estimate: past `s = 0.7`, the swing foot at or below the stance
//!    foot in the estimated kinematics (joint angles and tilt only, no odometry). Then the
//!    legs swap, the step's length (foot to foot) and time give the step's speed, and the
//!    gait for the next step is interpolated from the library at a speed corrected by
//!    the error: an integral per step, so the measured speed follows the command.
//!
//! Stopping: a stop request is honoured at the next touchdown, in double support, where
//! the standing controller takes over.
//!
//! # Status (measured, `tests/walk_true_state.rs`, `tests/walk_closed_loop.rs`)
//!
//! Given the plant's TRUE state at 1 kHz without a torque delay it walks every gait of the
//! library (20 steps at 0.3, 0.5, 0.8, 1.0, 1.2 m/s; mean speed within 0.03 m/s). It is
//! not yet robust to what the real loop adds, each found alone on the true state: a
//! one-period torque delay (falls at 0.5 m/s), a 2-5 ms lag on the joint velocities
//! (0.3 m/s drifts or falls), a tilt-estimate error of +0.01 rad (0.3 and 0.8 m/s stall
//! after a step). In closed loop on the simulation HAL (estimator, servo velocity filter,
//! quantisation, delay) it falls within the first step, launched mid-stride or from a
//! stand (where the first step also lacks a starting motion: the phase rate is zero).

pub mod bezier;
pub mod table;

use biped_model::{idx, FootForces, JointTorques, Model, ModelError, State, Trig, Vec2, DOF};

use crate::config::ControllerConfig;
use crate::estimator::Estimate;
use crate::math::{clamp, clamp_abs};
pub use table::{Gait, GAITS};

/// A leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Leg {
    /// The left leg.
    Left,
    /// The right leg.
    Right,
}

impl Leg {
    /// The other leg.
    pub fn other(self) -> Leg {
        match self {
            Leg::Left => Leg::Right,
            Leg::Right => Leg::Left,
        }
    }

    /// Model indices of `[beta_st, beta_sw, gamma_st, gamma_sw]` with this leg in stance.
    const fn joints(self) -> [usize; 4] {
        match self {
            Leg::Left => [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R],
            Leg::Right => [idx::BETA_R, idx::BETA_L, idx::GAMMA_R, idx::GAMMA_L],
        }
    }
}

/// Walking controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct WalkConfig {
    /// Output stiffness (1/s^2): `y'' = -kp y - kd y'`.
    pub output_kp_s2: f32,
    /// Output damping (1/s).
    pub output_kd_s: f32,
    /// Touchdown is looked for only past this phase `s`.
    pub touchdown_phase: f32,
    /// Touchdown: the swing foot at most this high above the stance foot (m).
    pub touchdown_height_m: f32,
    /// Touchdown also: the swing foot within this height of the stance foot (m) ...
    pub touchdown_band_m: f32,
    /// ... and descending slower than this relative to it (m/s): it has stopped.
    pub touchdown_speed_m_s: f32,
    /// Per-step speed correction: the gait's speed moves by this times the step's speed
    /// error (m/s per m/s).
    pub speed_gain: f32,
    /// The correction stays within this of the command (m/s).
    pub max_correction_mps: f32,
    /// Steps after a start before the speed correction begins.
    pub settle_steps: u32,
}

impl WalkConfig {
    /// Defaults: output poles at -20 rad/s (as the gait library was validated with),
    /// touchdown past `s = 0.7`, a fifth of the step's speed error corrected per step
    /// from the fourth step on, within 0.1 m/s of the command: a larger gain or a switch
    /// of gait in the first steps upsets the walk (each gait switch breaks the impact
    /// invariance of the constraints a little).
    pub const DEFAULT: WalkConfig = WalkConfig {
        output_kp_s2: 400.0,
        output_kd_s: 40.0,
        touchdown_phase: 0.7,
        touchdown_height_m: 0.0,
        touchdown_band_m: 0.01,
        touchdown_speed_m_s: 0.05,
        speed_gain: 0.2,
        max_correction_mps: 0.1,
        settle_steps: 3,
    };
}

impl Default for WalkConfig {
    fn default() -> Self {
        WalkConfig::DEFAULT
    }
}

/// The slowest gait's commanded speed (m/s).
pub fn min_speed_mps() -> f32 {
    GAITS.first().map_or(0.0, |g| g.speed)
}

/// The fastest gait's commanded speed (m/s).
pub fn max_speed_mps() -> f32 {
    GAITS.last().map_or(0.0, |g| g.speed)
}

fn lerp(a: f32, b: f32, w: f32) -> f32 {
    a + (b - a) * w
}

/// The gait for `speed_mps`: linear interpolation of every field between the two
/// neighbouring gaits of the library by speed; clamped to the library's range (a NaN
/// gives the slowest gait).
pub fn gait_for_speed(speed_mps: f32) -> Gait {
    let first = GAITS.first().copied();
    let Some(slowest) = first else {
        // The table is not empty (a compile-time constant); kept total.
        return Gait {
            speed: 0.0,
            design_speed: 0.0,
            step_length: 0.0,
            step_time: 0.0,
            theta_plus: 0.0,
            theta_minus: 0.0,
            rate_plus: 0.0,
            coeffs: [[0.0; 6]; 4],
        };
    };
    let v = clamp(speed_mps, min_speed_mps(), max_speed_mps());
    let mut out = slowest;
    for pair in GAITS.windows(2) {
        if let [a, b] = pair {
            if v >= a.speed && v <= b.speed {
                let span = b.speed - a.speed;
                let w = if span > 0.0 {
                    (v - a.speed) / span
                } else {
                    0.0
                };
                // The table's own gaits exactly at their speeds.
                if w <= 0.0 {
                    out = *a;
                    break;
                }
                if w >= 1.0 {
                    out = *b;
                    break;
                }
                let mut coeffs = a.coeffs;
                for (row, brow) in coeffs.iter_mut().zip(&b.coeffs) {
                    for (c, bc) in row.iter_mut().zip(brow) {
                        *c = lerp(*c, *bc, w);
                    }
                }
                out = Gait {
                    speed: lerp(a.speed, b.speed, w),
                    design_speed: lerp(a.design_speed, b.design_speed, w),
                    step_length: lerp(a.step_length, b.step_length, w),
                    step_time: lerp(a.step_time, b.step_time, w),
                    theta_plus: lerp(a.theta_plus, b.theta_plus, w),
                    theta_minus: lerp(a.theta_minus, b.theta_minus, w),
                    rate_plus: lerp(a.rate_plus, b.rate_plus, w),
                    coeffs,
                };
                break;
            }
        }
    }
    out
}

/// The state just after a touchdown on the gait's periodic orbit (`s = 0`, the design
/// phase rate), left leg in stance with its foot at `x = 0`, `sink_m` below the ground (the
/// compliant ground's static depth): where a walk launched mid-stride starts (a test rig,
/// or a robot released from a gantry).
pub fn post_impact_state<T: Trig>(
    model: &Model<T>,
    gait: &Gait,
    sink_m: f32,
) -> Result<State, ModelError> {
    let d = gait.desired(gait.theta_plus);
    let rate = gait.rate_plus;
    let [h0, h1, h2, h3] = d.h;
    let [d0, d1, d2, d3] = d.dh;
    let mut s = State {
        q: [0.0, 0.0, gait.theta_plus + h0 - 0.5 * h2, h0, h1, h2, h3],
        qd: [
            0.0,
            0.0,
            (1.0 + d0 - 0.5 * d2) * rate,
            d0 * rate,
            d1 * rate,
            d2 * rate,
            d3 * rate,
        ],
    };
    let k = model.kinematics(&s)?;
    let foot = k.left.foot;
    let [x0, y0, ..] = &mut s.q;
    *x0 = -foot.pos.x;
    *y0 = -foot.pos.y - sink_m;
    let [vx, vy, ..] = &mut s.qd;
    *vx = -foot.vel.x;
    *vy = -foot.vel.y;
    Ok(s)
}

/// The wanted outputs at a phase.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Desired {
    /// The normalised phase, clamped to `[0, 1]`.
    pub s: f32,
    /// `h(theta)` (rad).
    pub h: [f32; 4],
    /// `dh/dtheta`.
    pub dh: [f32; 4],
    /// `d^2h/dtheta^2` (1/rad).
    pub ddh: [f32; 4],
}

impl Gait {
    /// The virtual constraints and their derivatives in `theta` at phase `theta` (rad).
    pub fn desired(&self, theta: f32) -> Desired {
        let span = self.theta_minus - self.theta_plus;
        let inv = if span.abs() > 1e-6 { 1.0 / span } else { 0.0 };
        let s = clamp((theta - self.theta_plus) * inv, 0.0, 1.0);
        let mut d = Desired {
            s,
            ..Desired::default()
        };
        for (((h, dh), ddh), c) in
            d.h.iter_mut()
                .zip(d.dh.iter_mut())
                .zip(d.ddh.iter_mut())
                .zip(&self.coeffs)
        {
            let [v, d1, d2] = bezier::eval(c, s);
            *h = v;
            *dh = d1 * inv;
            *ddh = d2 * inv * inv;
        }
        d
    }
}

/// The phase variable `alpha - beta_st + gamma_st / 2` of positions (rad) or of rates.
pub fn phase_variable(q: &[f32; DOF], stance: Leg) -> f32 {
    let [beta_st, _, gamma_st, _] = stance.joints();
    let get = |i: usize| q.get(i).copied().unwrap_or(0.0);
    get(idx::ALPHA) - get(beta_st) + 0.5 * get(gamma_st)
}

/// One walking tick's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct WalkOutput {
    /// Saturated joint moments (N m).
    pub torques: JointTorques,
    /// Joints whose moment was clipped, as bits `1 << Joint::index()`.
    pub saturated: u8,
    /// Joints whose moment was not finite before saturation (do not send if non-zero).
    pub non_finite: u8,
    /// The phase `s`.
    pub phase: f32,
    /// A touchdown was detected this tick (the legs have swapped).
    pub touchdown: bool,
    /// A stop was requested and this touchdown completes it: stand now.
    pub stopped: bool,
}

/// A finished step, measured from the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StepReport {
    /// Foot to foot at touchdown (m).
    pub length_m: f32,
    /// Touchdown to touchdown (s).
    pub time_s: f32,
    /// `length / time` (m/s).
    pub speed_mps: f32,
}

/// The walking controller's state across ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walker {
    cfg: WalkConfig,
    stance: Leg,
    gait: Gait,
    command_mps: f32,
    gait_speed_mps: f32,
    ticks_in_step: u32,
    stop_requested: bool,
    steps: u32,
    last_step: Option<StepReport>,
}

/// Gauss-Jordan elimination with partial pivoting on an augmented 5x6 system, by
/// iterators and `get` only. `None` if singular or not finite.
fn solve5(mut m: [[f32; 6]; 5]) -> Option<[f32; 5]> {
    let mut pivot_row = [0usize; 5];
    let mut used = [false; 5];
    for (col, pr) in pivot_row.iter_mut().enumerate() {
        let mut best: Option<(usize, f32)> = None;
        for (i, (row, u)) in m.iter().zip(&used).enumerate() {
            let v = row.get(col).copied().unwrap_or(0.0).abs();
            if !*u && best.is_none_or(|(_, b)| v > b) {
                best = Some((i, v));
            }
        }
        let (p, mag) = best?;
        if !(mag > 1e-9) {
            return None;
        }
        *used.get_mut(p)? = true;
        *pr = p;
        let piv = *m.get(p)?;
        let pv = *piv.get(col)?;
        for (i, row) in m.iter_mut().enumerate() {
            if i != p {
                let f = row.get(col).copied().unwrap_or(0.0) / pv;
                for (x, y) in row.iter_mut().zip(&piv) {
                    *x -= f * y;
                }
            }
        }
    }
    let mut x = [0.0f32; 5];
    for (col, (xi, &p)) in x.iter_mut().zip(&pivot_row).enumerate() {
        let row = m.get(p)?;
        *xi = row.get(5)? / row.get(col)?;
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The stance foot's Jacobian rows `(dx/dq, dy/dq)` and `J' q'` (m/s^2).
fn foot_jacobian<T: Trig>(
    model: &Model<T>,
    s: &State,
    stance: Leg,
) -> ([f32; DOF], [f32; DOF], Vec2) {
    let p = model.params();
    let t = model.trig_terms(&s.q);
    let [beta, _, gamma, _] = stance.joints();
    let (thigh, shank) = match stance {
        Leg::Left => (t.thigh_l, t.shank_l),
        Leg::Right => (t.thigh_r, t.shank_r),
    };
    let get = |v: &[f32; DOF], i: usize| v.get(i).copied().unwrap_or(0.0);
    let ad = get(&s.qd, idx::ALPHA);
    let w1 = ad - get(&s.qd, beta);
    let w2 = w1 + get(&s.qd, gamma);
    let (sa, ca) = (t.alpha.sin, t.alpha.cos);
    let mut jx = [0.0f32; DOF];
    let mut jy = [0.0f32; DOF];
    let set = |v: &mut [f32; DOF], i: usize, x: f32| {
        if let Some(e) = v.get_mut(i) {
            *e = x;
        }
    };
    set(&mut jx, idx::X0, 1.0);
    set(&mut jy, idx::Y0, 1.0);
    let cx = p.l1 * thigh.cos + p.l2 * shank.cos;
    let sy = p.l1 * thigh.sin + p.l2 * shank.sin;
    set(&mut jx, idx::ALPHA, -p.r0 * ca - cx);
    set(&mut jy, idx::ALPHA, p.r0 * sa + sy);
    set(&mut jx, beta, cx);
    set(&mut jy, beta, -sy);
    set(&mut jx, gamma, -p.l2 * shank.cos);
    set(&mut jy, gamma, p.l2 * shank.sin);
    let jdqd = Vec2::new(
        p.r0 * sa * ad * ad + p.l1 * thigh.sin * w1 * w1 + p.l2 * shank.sin * w2 * w2,
        p.r0 * ca * ad * ad + p.l1 * thigh.cos * w1 * w1 + p.l2 * shank.cos * w2 * w2,
    );
    (jx, jy, jdqd)
}

fn dot(a: &[f32; DOF], b: &[f32; DOF]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Walker {
    /// A walker for `command_mps` (clamped to the library), `stance` on the ground: the
    /// swing leg takes the first step.
    pub fn new(cfg: WalkConfig, stance: Leg, command_mps: f32) -> Self {
        let v = clamp(command_mps, min_speed_mps(), max_speed_mps());
        Walker {
            cfg,
            stance,
            gait: gait_for_speed(v),
            command_mps: v,
            gait_speed_mps: v,
            ticks_in_step: 0,
            stop_requested: false,
            steps: 0,
            last_step: None,
        }
    }

    /// A walker starting from a double-support stand: the front foot (larger `x`) is the
    /// stance foot, the rear leg swings first.
    pub fn from_stand(cfg: WalkConfig, est: &Estimate, command_mps: f32) -> Self {
        let k = &est.kinematics;
        let stance = if k.left.foot.pos.x >= k.right.foot.pos.x {
            Leg::Left
        } else {
            Leg::Right
        };
        Walker::new(cfg, stance, command_mps)
    }

    /// Sets the speed command (clamped to the library's range; NaN is ignored: the
    /// caller validates commands before they get here).
    pub fn set_command(&mut self, command_mps: f32) {
        if command_mps.is_finite() {
            self.command_mps = clamp(command_mps, min_speed_mps(), max_speed_mps());
        }
    }

    /// Asks to stop at the next touchdown.
    pub fn request_stop(&mut self) {
        self.stop_requested = true;
    }

    /// The stance leg.
    pub fn stance(&self) -> Leg {
        self.stance
    }

    /// The current step's gait.
    pub fn gait(&self) -> &Gait {
        &self.gait
    }

    /// Steps completed.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The last finished step.
    pub fn last_step(&self) -> Option<StepReport> {
        self.last_step
    }

    /// The speed the gait is interpolated at (the command plus the per-step correction,
    /// m/s).
    pub fn gait_speed_mps(&self) -> f32 {
        self.gait_speed_mps
    }

    /// One tick: moments for the estimate, then touchdown detection and the leg swap.
    pub fn tick<T: Trig>(
        &mut self,
        model: &Model<T>,
        ctrl: &ControllerConfig,
        est: &Estimate,
        period_s: f32,
    ) -> Result<WalkOutput, ModelError> {
        let s = &est.state;
        let joints = self.stance.joints();
        let theta = phase_variable(&s.q, self.stance);
        let rate = phase_variable(&s.qd, self.stance);
        let d = self.gait.desired(theta);
        let get = |v: &[f32; DOF], i: usize| v.get(i).copied().unwrap_or(0.0);

        // 2. q'' affine in the base accelerations: q'' = p + E [x0'', y0'', theta''].
        let kp = self.cfg.output_kp_s2;
        let kd = self.cfg.output_kd_s;
        let mut c = [0.0f32; 4];
        for ((((cj, &j), h), dh), ddh) in c.iter_mut().zip(&joints).zip(&d.h).zip(&d.dh).zip(&d.ddh)
        {
            let y = get(&s.q, j) - h;
            let yd = get(&s.qd, j) - dh * rate;
            *cj = ddh * rate * rate - kp * y - kd * yd;
        }
        let [c0, _, c2, _] = c;
        let [dh0, _, dh2, _] = d.dh;
        // alpha = theta + beta_st - gamma_st / 2, so
        // alpha'' = (c0 - c2 / 2) + (1 + dh0 - dh2 / 2) theta''.
        let mut p = [0.0f32; DOF];
        let mut e_alpha = [0.0f32; DOF];
        if let (Some(pa), Some(ea)) = (p.get_mut(idx::ALPHA), e_alpha.get_mut(idx::ALPHA)) {
            *pa = c0 - 0.5 * c2;
            *ea = 1.0 + dh0 - 0.5 * dh2;
        }
        for ((&j, cj), dh) in joints.iter().zip(&c).zip(&d.dh) {
            if let Some(v) = p.get_mut(j) {
                *v = *cj;
            }
            if let Some(v) = e_alpha.get_mut(j) {
                *v = *dh;
            }
        }
        let mut e_x = [0.0f32; DOF];
        let mut e_y = [0.0f32; DOF];
        if let (Some(x), Some(y)) = (e_x.get_mut(idx::X0), e_y.get_mut(idx::Y0)) {
            *x = 1.0;
            *y = 1.0;
        }

        // 3. Base rows of A q'' - J^T F = b0 and J q'' = -J'q'.
        let t = model.trig_terms(&s.q);
        let a = model.mass_matrix(&t);
        let b0 = model.rhs(&t, &s.qd, &JointTorques::ZERO, &FootForces::default());
        let (jx, jy, jdqd) = foot_jacobian(model, s, self.stance);
        let ap = a.mul_vec(&p);
        let ae = [a.mul_vec(&e_x), a.mul_vec(&e_y), a.mul_vec(&e_alpha)];
        let cols = [&e_x, &e_y, &e_alpha];
        let mut m = [[0.0f32; 6]; 5];
        for (r, row) in m.iter_mut().take(3).enumerate() {
            let [m0, m1, m2, m3, m4, m5] = row;
            let [ax, ay, aa] = &ae;
            *m0 = get(ax, r);
            *m1 = get(ay, r);
            *m2 = get(aa, r);
            *m3 = -get(&jx, r);
            *m4 = -get(&jy, r);
            *m5 = get(&b0, r) - get(&ap, r);
        }
        let [_, _, _, r3, r4] = &mut m;
        let [ex, ey, ea] = cols;
        *r3 = [
            dot(&jx, ex),
            dot(&jx, ey),
            dot(&jx, ea),
            0.0,
            0.0,
            -jdqd.x - dot(&jx, &p),
        ];
        *r4 = [
            dot(&jy, ex),
            dot(&jy, ey),
            dot(&jy, ea),
            0.0,
            0.0,
            -jdqd.y - dot(&jy, &p),
        ];
        let [ux, uy, ua, fx, fy] = solve5(m).ok_or(ModelError::NonFiniteResult)?;
        let mut qdd = p;
        for ((q, x), (y, al)) in qdd.iter_mut().zip(&e_x).zip(e_y.iter().zip(&e_alpha)) {
            *q += ux * x + uy * y + ua * al;
        }
        let force = Vec2::new(fx, fy);
        let forces = match self.stance {
            Leg::Left => FootForces {
                left: force,
                right: Vec2::ZERO,
            },
            Leg::Right => FootForces {
                left: Vec2::ZERO,
                right: force,
            },
        };
        let id = model.inverse_dynamics(s, &qdd, &forces)?;

        let mut torques = id.torques.to_array();
        let (mut saturated, mut non_finite) = (0u8, 0u8);
        let limits = [
            ctrl.hip_torque_limit_nm,
            ctrl.hip_torque_limit_nm,
            ctrl.knee_torque_limit_nm,
            ctrl.knee_torque_limit_nm,
        ];
        for (i, (tq, lim)) in torques.iter_mut().zip(limits).enumerate() {
            if !tq.is_finite() {
                non_finite |= 1 << i;
            }
            if !(tq.abs() <= lim) {
                saturated |= 1 << i;
            }
            *tq = clamp_abs(*tq, lim);
        }

        // 4. Touchdown from the estimated kinematics.
        self.ticks_in_step = self.ticks_in_step.saturating_add(1);
        let k = &est.kinematics;
        let (st, sw) = match self.stance {
            Leg::Left => (k.left.foot, k.right.foot),
            Leg::Right => (k.right.foot, k.left.foot),
        };
        let mut out = WalkOutput {
            torques: JointTorques::from_array(torques),
            saturated,
            non_finite,
            phase: d.s,
            touchdown: false,
            stopped: false,
        };
        // Below the stance foot, or near it and stopped (the impact): the second rule
        // still fires when a tilt-estimate error makes the landed foot look a few mm high
        // (0.01 rad over a 0.45 m step is 4.5 mm).
        let height = sw.pos.y - st.pos.y;
        let sinking = sw.vel.y - st.vel.y;
        let landed = height <= self.cfg.touchdown_height_m
            || (height <= self.cfg.touchdown_band_m && sinking >= -self.cfg.touchdown_speed_m_s);
        if d.s > self.cfg.touchdown_phase && landed {
            let time_s = self.ticks_in_step as f32 * period_s;
            let length_m = sw.pos.x - st.pos.x;
            let speed_mps = if time_s > 0.0 { length_m / time_s } else { 0.0 };
            self.last_step = Some(StepReport {
                length_m,
                time_s,
                speed_mps,
            });
            // The per-step speed regulation: an integral of the step speed error.
            // The first steps from a start are a transient, not the gait's speed.
            let error = if self.steps >= self.cfg.settle_steps {
                self.command_mps - speed_mps
            } else {
                0.0
            };
            let corrected = self.gait_speed_mps + self.cfg.speed_gain * error;
            let room = self.cfg.max_correction_mps;
            let corrected = clamp(corrected, self.command_mps - room, self.command_mps + room);
            self.gait_speed_mps = clamp(corrected, min_speed_mps(), max_speed_mps());
            self.gait = gait_for_speed(self.gait_speed_mps);
            self.stance = self.stance.other();
            self.ticks_in_step = 0;
            self.steps = self.steps.saturating_add(1);
            out.touchdown = true;
            out.stopped = self.stop_requested;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_hits_the_table_and_lies_between_neighbours() {
        for g in &GAITS {
            let i = gait_for_speed(g.speed);
            assert!((i.theta_plus - g.theta_plus).abs() < 1e-6);
            assert_eq!(i.coeffs, g.coeffs);
        }
        let (a, b) = (GAITS[3], GAITS[4]);
        let mid = gait_for_speed(0.5 * (a.speed + b.speed));
        assert!((mid.step_length - 0.5 * (a.step_length + b.step_length)).abs() < 1e-5);
        // Out of range and NaN clamp to the ends.
        assert_eq!(gait_for_speed(5.0), GAITS[9]);
        assert_eq!(gait_for_speed(f32::NAN), GAITS[0]);
    }

    #[test]
    fn solve5_solves_and_refuses_singular() {
        let m = [
            [2.0, 1.0, 0.0, 0.0, 0.0, 3.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 1.0],
            [0.0, 3.0, 0.0, 0.0, 1.0, 4.0],
            [1.0, 0.0, 0.0, 1.0, 0.0, 2.0],
            [0.0, 0.0, 0.0, 0.0, 2.0, 2.0],
        ];
        let x = solve5(m).unwrap();
        for row in &m {
            let lhs: f32 = row[..5].iter().zip(&x).map(|(a, b)| a * b).sum();
            assert!((lhs - row[5]).abs() < 1e-5, "{x:?}");
        }
        assert!(solve5([[0.0; 6]; 5]).is_none());
    }
}
