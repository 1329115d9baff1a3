//! Validation on the compliant plant: the model integrated by
//! `Integrator::Rk4ImplicitFriction` on `GroundContact::DEFAULT`, under the controller
//! the firmware would run (f32): input-output linearisation of the virtual constraints
//! with the stance foot assumed pinned (the inverse-dynamics feed-forward of the wanted
//! output accelerations) plus PD on the outputs, torques saturated at 80 N m;
//! touchdown detected from the swing foot's height, then the legs swap.

use biped_model::{
    idx, GroundContact, Integrator, JointTorques, Model, ModelError, Params, State, DOF,
};

use crate::chain::{swap_legs, Chain, Leg};
use crate::hzd::{phase_variable, VirtualConstraints, OUTPUTS, PHASE_ROW};
use crate::real::solve;

/// The walking controller (f32).
#[derive(Debug, Clone, Copy)]
pub struct Controller {
    chain: Chain<f32>,
    vc: VirtualConstraints<f32>,
    /// Output stiffness (1/s^2).
    pub kp: f32,
    /// Output damping (1/s).
    pub kd: f32,
    /// Torque bound (N m).
    pub torque_limit: f32,
}

/// One control tick's result.
#[derive(Debug, Clone, Copy)]
pub struct Command {
    /// The moments to apply, saturated (N m).
    pub torques: JointTorques,
    /// The normalised phase `s` (clamped).
    pub s: f32,
    /// The phase rate (rad/s).
    pub theta_rate: f32,
    /// Output errors `y = q_a - h_d` (rad), design order.
    pub outputs: [f32; OUTPUTS],
    /// Whether any moment hit the bound.
    pub saturated: bool,
}

impl Controller {
    /// A controller for the virtual constraints `vc` with output poles at `-omega`
    /// (critically damped, rad/s).
    pub fn new(params: &Params, vc: &VirtualConstraints<f64>, omega: f32) -> Self {
        Controller {
            chain: Chain::new(params),
            vc: vc.cast(),
            kp: omega * omega,
            kd: 2.0 * omega,
            torque_limit: 80.0,
        }
    }

    /// The moments for a state with the given stance leg. `None` if the pinned-foot system
    /// is singular (straight legs) or the state not finite.
    pub fn command(&self, stance: Leg, s: &State) -> Option<Command> {
        let (q, qd) = match stance {
            Leg::Left => (s.q, s.qd),
            Leg::Right => (swap_legs(&s.q), swap_legs(&s.qd)),
        };
        let theta = phase_variable(&q);
        let rate = phase_variable(&qd);
        let d = self.vc.desired(theta);
        let (a, b) = self.chain.dynamics(&q, &qd);
        let foot = self.chain.foot(Leg::Left, &q, &qd);
        // Unknowns [q'' (7), F (2), M (4)].
        const N: usize = DOF + 2 + OUTPUTS;
        let mut k = [[0.0f32; N]; N];
        let mut rhs = [0.0f32; N];
        for i in 0..DOF {
            k[i][..DOF].copy_from_slice(&a[i]);
            k[i][DOF] = -foot.jac[0][i];
            k[i][DOF + 1] = -foot.jac[1][i];
            k[DOF][i] = foot.jac[0][i];
            k[DOF + 1][i] = foot.jac[1][i];
            rhs[i] = b[i];
        }
        for j in 0..OUTPUTS {
            k[3 + j][DOF + 2 + j] = -1.0;
        }
        rhs[DOF] = -foot.jdot_qd[0];
        rhs[DOF + 1] = -foot.jdot_qd[1];
        let mut outputs = [0.0; OUTPUTS];
        for j in 0..OUTPUTS {
            // y'' = q_a'' - h' theta'' - h'' theta'^2 = -kp y - kd y'.
            let y = q[3 + j] - d.h[j];
            let yd = qd[3 + j] - d.dh[j] * rate;
            outputs[j] = y;
            let row = DOF + 2 + j;
            k[row][3 + j] = 1.0;
            for (i, c) in PHASE_ROW.iter().enumerate() {
                k[row][i] -= d.dh[j] * *c as f32;
            }
            rhs[row] = d.ddh[j] * rate * rate - self.kp * y - self.kd * yd;
        }
        let x = solve(k, rhs)?;
        let lim = self.torque_limit;
        let mut m = [0.0f32; OUTPUTS];
        let mut saturated = false;
        for j in 0..OUTPUTS {
            let v = x[DOF + 2 + j];
            saturated |= v.abs() > lim;
            m[j] = v.clamp(-lim, lim);
        }
        // Design order [hip_st, hip_sw, knee_st, knee_sw] to the model's
        // [hip_left, hip_right, knee_left, knee_right].
        let torques = match stance {
            Leg::Left => JointTorques::from_array(m),
            Leg::Right => JointTorques::from_array([m[1], m[0], m[3], m[2]]),
        };
        Some(Command {
            torques,
            s: d.s,
            theta_rate: rate,
            outputs,
            saturated,
        })
    }
}

/// Plant integration step (s): the stable step of `Rk4ImplicitFriction`.
pub const PLANT_DT: f32 = 2.5e-4;
/// Plant steps per control tick: 1 kHz control, the firmware's rate.
pub const STEPS_PER_TICK: usize = 4;

/// Why a walk ended early.
#[derive(Debug, Clone, PartialEq)]
pub enum Fall {
    /// The model refused a step.
    Plant(ModelError),
    /// The controller's system was singular.
    Controller,
    /// Torso too low or tilted too far (what, time s).
    Fell(&'static str, f32),
    /// No touchdown within three design step times (time s).
    Stalled(f32),
}

/// A walk in progress on the compliant plant.
#[derive(Debug, Clone)]
pub struct Walker {
    model: Model,
    ground: GroundContact,
    controller: Controller,
    /// The plant's state.
    pub state: State,
    /// The stance leg.
    pub stance: Leg,
    /// Time (s).
    pub time: f32,
    step_start: f32,
    start_x: f32,
    max_step_time: f32,
    last_s: f32,
    /// Touchdowns: (time s, new stance foot x m, torso x m).
    pub touchdowns: Vec<(f32, f32, f32)>,
    /// Mid-swing crossings: (swing foot height m, zeta = theta'^2/2).
    pub mid_swings: Vec<(f32, f32)>,
    /// Peak applied |M| (N m).
    pub peak_torque: f32,
    /// Control ticks with a saturated moment.
    pub saturated_ticks: usize,
    /// Peak |Fx/Fy| of a foot carrying at least [`LOADED`] N.
    pub peak_friction_ratio: f32,
    /// Where the peak friction ratio occurred: (time since the step's touchdown s, phase
    /// `s`, whether on the stance foot).
    pub peak_friction_at: (f32, f32, bool),
    /// Peak |Fx/Fy| of the stance foot in single support (from [`SETTLE`] after
    /// touchdown on, while the other foot carries nothing): without the double-support
    /// transients.
    pub peak_stance_friction_ratio: f32,
    /// Where: (time since touchdown s, phase `s`, normal force N).
    pub peak_stance_friction_at: (f32, f32, f32),
    /// Positive joint work (J).
    pub positive_work: f32,
    /// Output error RMS accumulator (rad^2 sum, count).
    pub output_sq: (f32, usize),
}

/// Touchdown is declared when the swing foot is this far below the ground (m): by then it
/// carries a good part of the weight, so the old stance foot, which the controller starts
/// lifting at once, is no longer dragged while loaded.
pub const TOUCHDOWN_DEPTH: f32 = 1.0e-3;

/// How long after touchdown the landing transient is taken to last (s).
pub const SETTLE: f32 = 0.02;

/// A foot counts for the friction ratio when it carries at least this normal force (N):
/// at touchdown and lift-off a few newtons make the ratio meaningless.
pub const LOADED: f32 = 50.0;

/// xorshift32.
fn next(seed: &mut u32) -> f32 {
    *seed ^= *seed << 13;
    *seed ^= *seed >> 17;
    *seed ^= *seed << 5;
    *seed as f32 / u32::MAX as f32 - 0.5
}

impl Walker {
    /// Starts on the design's post-impact state (`theta+`, `theta'+`), stance foot at the
    /// origin sunk to its static depth, the rates perturbed by `seed` (up to +-5% on the
    /// phase rate, +-0.1 rad/s on the joints; seed 0: none).
    pub fn new(
        params: &Params,
        vc: &VirtualConstraints<f64>,
        rate_plus: f64,
        design_step_time: f64,
        seed: u32,
    ) -> Self {
        let chain = Chain::<f64>::new(params);
        let pose = crate::hzd::pose(&chain, vc, vc.theta_plus);
        let mut state = State::default();
        let mut rng = seed.max(1);
        let scale = if seed == 0 {
            1.0
        } else {
            1.0 + 0.1 * next(&mut rng)
        };
        for i in 0..DOF {
            state.q[i] = pose.q[i] as f32;
            state.qd[i] = (pose.sigma[i] * rate_plus) as f32 * scale;
        }
        if seed != 0 {
            for v in state.qd[3..].iter_mut() {
                *v += 0.2 * next(&mut rng);
            }
        }
        let ground = GroundContact::DEFAULT;
        state.q[idx::Y0] -= params.total_mass() * params.g / ground.stiffness;
        let model = Model::new(*params).unwrap_or_else(|_| unreachable!());
        Walker {
            model,
            ground,
            controller: Controller::new(params, vc, 20.0),
            state,
            stance: Leg::Left,
            time: 0.0,
            step_start: 0.0,
            start_x: state.q[idx::X0],
            max_step_time: 3.0 * design_step_time as f32,
            last_s: 0.0,
            touchdowns: Vec::new(),
            mid_swings: Vec::new(),
            peak_torque: 0.0,
            saturated_ticks: 0,
            peak_friction_ratio: 0.0,
            peak_friction_at: (0.0, 0.0, true),
            peak_stance_friction_ratio: 0.0,
            peak_stance_friction_at: (0.0, 0.0, 0.0),
            positive_work: 0.0,
            output_sq: (0.0, 0),
        }
    }

    fn foot_height(&self, leg: Leg) -> (f32, f32) {
        let k = self.model.kinematics(&self.state);
        match (k, leg) {
            (Ok(k), Leg::Left) => (k.left.foot.pos.y, k.left.foot.pos.x),
            (Ok(k), Leg::Right) => (k.right.foot.pos.y, k.right.foot.pos.x),
            _ => (f32::NAN, f32::NAN),
        }
    }

    /// One control tick (1 ms). Returns `Ok(true)` at a touchdown.
    pub fn tick(&mut self) -> Result<bool, Fall> {
        let cmd = self
            .controller
            .command(self.stance, &self.state)
            .ok_or(Fall::Controller)?;
        let m = cmd.torques;
        for t in m.to_array() {
            self.peak_torque = self.peak_torque.max(t.abs());
        }
        self.saturated_ticks += usize::from(cmd.saturated);
        for y in cmd.outputs {
            self.output_sq.0 += y * y;
        }
        self.output_sq.1 += OUTPUTS;
        for _ in 0..STEPS_PER_TICK {
            let step = Integrator::Rk4ImplicitFriction
                .step(&self.model, Some(&self.ground), &self.state, &m, PLANT_DT)
                .map_err(Fall::Plant)?;
            for (tq, v) in m.to_array().iter().zip(&self.state.qd[3..]) {
                self.positive_work += (tq * v).max(0.0) * PLANT_DT;
            }
            let feet = [
                (step.foot_forces.left, self.stance == Leg::Left),
                (step.foot_forces.right, self.stance == Leg::Right),
            ];
            let other_loaded = feet.iter().any(|(f, on_stance)| !on_stance && f.y > 0.0);
            for (f, on_stance) in feet {
                let ratio = (f.x / f.y).abs();
                // Single support: the touchdown transient over, the other foot unloaded.
                let settled = self.time - self.step_start >= SETTLE && !other_loaded;
                if f.y >= LOADED && on_stance && settled && ratio > self.peak_stance_friction_ratio
                {
                    self.peak_stance_friction_ratio = ratio;
                    self.peak_stance_friction_at = (self.time - self.step_start, cmd.s, f.y);
                }
                if f.y >= LOADED && ratio > self.peak_friction_ratio {
                    self.peak_friction_ratio = ratio;
                    self.peak_friction_at = (self.time - self.step_start, cmd.s, on_stance);
                }
            }
            self.state = step.state;
            self.time += PLANT_DT;
        }
        let q = &self.state.q;
        let hip_y = q[idx::Y0] - self.model.params().r0 * q[idx::ALPHA].cos();
        if hip_y < 0.45 {
            return Err(Fall::Fell("hip below 0.45 m", self.time));
        }
        if q[idx::ALPHA].abs() > 1.2 {
            return Err(Fall::Fell("torso tilted past 1.2 rad", self.time));
        }
        if self.time - self.step_start > self.max_step_time {
            return Err(Fall::Stalled(self.time));
        }
        let swing = self.stance.other();
        let (h, x) = self.foot_height(swing);
        if self.last_s < 0.5 && cmd.s >= 0.5 {
            self.mid_swings
                .push((h, 0.5 * cmd.theta_rate * cmd.theta_rate));
        }
        self.last_s = cmd.s;
        if h <= -TOUCHDOWN_DEPTH && cmd.s > 0.7 {
            self.touchdowns.push((self.time, x, q[idx::X0]));
            self.stance = swing;
            self.step_start = self.time;
            self.last_s = 0.0;
            return Ok(true);
        }
        Ok(false)
    }

    /// Runs until the `n`-th touchdown from now.
    pub fn run_steps(&mut self, n: usize) -> Result<(), Fall> {
        let mut done = 0;
        while done < n {
            if self.tick()? {
                done += 1;
            }
        }
        Ok(())
    }

    /// Runs until the next mid-swing crossing.
    pub fn run_to_mid_swing(&mut self) -> Result<(), Fall> {
        let n = self.mid_swings.len();
        while self.mid_swings.len() == n {
            self.tick()?;
        }
        Ok(())
    }
}

/// A gait's walk on the compliant plant, summarised.
#[derive(Debug, Clone)]
pub struct WalkReport {
    /// Touchdowns reached.
    pub steps: usize,
    /// Why it stopped early, if it did.
    pub fall: Option<Fall>,
    /// Mean speed over the steps after the first two (m/s).
    pub mean_speed: f32,
    /// Mean step length (m).
    pub step_length: f32,
    /// Mean step time (s).
    pub step_time: f32,
    /// Peak applied |M| (N m).
    pub peak_torque: f32,
    /// Fraction of control ticks with a saturated moment.
    pub saturated_fraction: f32,
    /// Peak |Fx/Fy| of a loaded foot, touchdown transients included.
    pub peak_friction_ratio: f32,
    /// Peak |Fx/Fy| of the stance foot in single support (see
    /// [`Walker::peak_stance_friction_ratio`]).
    pub peak_stance_friction_ratio: f32,
    /// Least mid-swing clearance (m).
    pub min_clearance: f32,
    /// Positive joint work / (m g distance).
    pub cost_of_transport: f32,
    /// RMS output error (rad).
    pub output_rms: f32,
    /// The stride map's eigenvalue by finite differences of the step-to-step map of
    /// `zeta` at mid-swing (rate perturbations at step 10, [`measured_eigenvalue`]),
    /// if the walk got there.
    pub eigenvalue: Option<f32>,
}

/// Walks `steps` steps of a gait on the compliant plant and measures it.
pub fn walk(
    params: &Params,
    vc: &VirtualConstraints<f64>,
    rate_plus: f64,
    design_step_time: f64,
    steps: usize,
    seed: u32,
) -> WalkReport {
    let mut w = Walker::new(params, vc, rate_plus, design_step_time, seed);
    let fall = w.run_steps(steps).err();
    let td = &w.touchdowns;
    let skip = 2.min(td.len());
    let (mean_speed, step_length, step_time) = if td.len() >= skip + 2 {
        let (a, b) = (td[skip], td[td.len() - 1]);
        let n = (td.len() - 1 - skip) as f32;
        let lengths: f32 = td.windows(2).skip(skip).map(|p| p[1].1 - p[0].1).sum();
        ((b.2 - a.2) / (b.0 - a.0), lengths / n, (b.0 - a.0) / n)
    } else {
        (0.0, 0.0, 0.0)
    };
    let distance = td.last().map_or(0.0, |t| t.2) - w.start_x;
    let weight = params.total_mass() * params.g;
    let eigenvalue = if fall.is_none() {
        measured_eigenvalue(params, vc, rate_plus, design_step_time, seed)
    } else {
        None
    };
    WalkReport {
        steps: td.len(),
        fall,
        mean_speed,
        step_length,
        step_time,
        peak_torque: w.peak_torque,
        saturated_fraction: w.saturated_ticks as f32
            / (w.time / (PLANT_DT * STEPS_PER_TICK as f32)),
        peak_friction_ratio: w.peak_friction_ratio,
        peak_stance_friction_ratio: w.peak_stance_friction_ratio,
        min_clearance: w.mid_swings.iter().map(|m| m.0).fold(f32::MAX, f32::min),
        cost_of_transport: w.positive_work / (weight * distance.max(1e-6)),
        output_rms: (w.output_sq.0 / w.output_sq.1.max(1) as f32).sqrt(),
        eigenvalue,
    }
}

/// The stride map's dominant eigenvalue on the plant: from step 10's mid-swing, copies
/// with every rate scaled by `1 + eps`, `eps` in +-2, 4, 6, 8% (on the periodic orbit
/// that moves the state along the zero dynamics, so no output transient is started);
/// one stride on, the deviations of `zeta` at mid-swing from the unperturbed walk's,
/// `d1`, against the initial ones, `d0`: `lambda` is the least-squares slope
/// `sum d0 d1 / sum d0^2`. The fit over eight sizes averages out the step map's
/// roughness on the plant (touchdown found at the 1 kHz tick, saturation, the
/// double-support slip), which makes a single difference unreliable on some gaits.
pub fn measured_eigenvalue(
    params: &Params,
    vc: &VirtualConstraints<f64>,
    rate_plus: f64,
    design_step_time: f64,
    seed: u32,
) -> Option<f32> {
    let mut w = Walker::new(params, vc, rate_plus, design_step_time, seed);
    w.run_steps(10).ok()?;
    w.run_to_mid_swing().ok()?;
    let z0 = w.mid_swings.last()?.1;
    let start = w.clone();
    w.run_to_mid_swing().ok()?;
    let z1 = w.mid_swings.last()?.1;
    let (mut sxy, mut sxx) = (0.0f32, 0.0f32);
    for eps in [-0.08f32, -0.06, -0.04, -0.02, 0.02, 0.04, 0.06, 0.08] {
        let mut p = start.clone();
        for v in p.state.qd.iter_mut() {
            *v *= 1.0 + eps;
        }
        p.run_to_mid_swing().ok()?;
        let d0 = z0 * ((1.0 + eps) * (1.0 + eps) - 1.0);
        let d1 = p.mid_swings.last()?.1 - z1;
        sxy += d0 * d1;
        sxx += d0 * d0;
    }
    let slope = sxy / sxx;
    slope.is_finite().then_some(slope)
}
