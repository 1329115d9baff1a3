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

/// Whether a state is past an event.
type EventTest<'a> = dyn Fn(&Walker, &State) -> bool + 'a;

/// What a [`Walker::ideal_step`] ended on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdealEvent {
    /// A full plant step, no event.
    None,
    /// A foot met the ground.
    Contact,
    /// The swing foot touched down (the legs have swapped).
    Touchdown,
    /// The stance phase crossed [`SECTION_S`] forward.
    Section,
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
    /// Whether [`Walker::ideal_step`] looks for the swing foot's contact (not in the step
    /// right after one it found).
    contact_armed: bool,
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
            contact_armed: true,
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

    /// `zeta = theta'^2 / 2` of the stance leg's phase variable (rad^2/s^2), in f64.
    pub fn zeta(&self) -> f64 {
        let qd = match self.stance {
            Leg::Left => self.state.qd,
            Leg::Right => swap_legs(&self.state.qd),
        };
        let rate = f64::from(phase_variable(&qd));
        0.5 * rate * rate
    }

    /// The stance leg's normalised phase `s`, not clamped.
    fn phase_of(&self, state: &State) -> f32 {
        let q = match self.stance {
            Leg::Left => state.q,
            Leg::Right => swap_legs(&state.q),
        };
        self.controller.vc.phase(phase_variable(&q))
    }

    /// The swing foot's height in `state` (m).
    fn swing_height(&self, state: &State) -> f32 {
        match (self.model.kinematics(state), self.stance) {
            (Ok(k), Leg::Left) => k.right.foot.pos.y,
            (Ok(k), Leg::Right) => k.left.foot.pos.y,
            _ => f32::NAN,
        }
    }

    /// One plant step of `dt <= PLANT_DT` from `state` under the moments the controller
    /// gives there: `Rk4ImplicitFriction`'s scheme (tangential forces from backward Euler,
    /// held over the RK4 stages), with the backward-Euler friction always solved for the
    /// full [`PLANT_DT`]. For `dt = PLANT_DT` that is the model's step; for the shorter
    /// steps that end on an event it keeps the friction what the full step would hold,
    /// where solving it for the short step would weaken the stance foot's grip by the
    /// step's length and so make the state on the event jump with it.
    fn controlled_step(&self, state: &State, dt: f32) -> Result<State, Fall> {
        let cmd = self
            .controller
            .command(self.stance, state)
            .ok_or(Fall::Controller)?;
        let (model, ground, m) = (&self.model, &self.ground, &cmd.torques);
        let t = model.trig_terms(&state.q);
        let held = model
            .implicit_friction(ground, &t, state, m, PLANT_DT)
            .map_err(Fall::Plant)?;
        let accel = |st: &State| -> Result<[f32; DOF], Fall> {
            let t = model.trig_terms(&st.q);
            let f = model
                .held_friction_forces(ground, &t, st, held.tangential)
                .map_err(Fall::Plant)?;
            model.forward_dynamics(st, m, &f).map_err(Fall::Plant)
        };
        let axpy = |x: &[f32; DOF], h: f32, y: &[f32; DOF]| -> [f32; DOF] {
            core::array::from_fn(|i| x[i] + h * y[i])
        };
        let a1 = held.qdd;
        let h2 = 0.5 * dt;
        let s2 = State {
            q: axpy(&state.q, h2, &state.qd),
            qd: axpy(&state.qd, h2, &a1),
        };
        let a2 = accel(&s2)?;
        let s3 = State {
            q: axpy(&state.q, h2, &s2.qd),
            qd: axpy(&state.qd, h2, &a2),
        };
        let a3 = accel(&s3)?;
        let s4 = State {
            q: axpy(&state.q, dt, &s3.qd),
            qd: axpy(&state.qd, dt, &a3),
        };
        let a4 = accel(&s4)?;
        let h6 = dt / 6.0;
        let mut out = *state;
        for i in 0..DOF {
            out.q[i] += h6 * (state.qd[i] + 2.0 * (s2.qd[i] + s3.qd[i]) + s4.qd[i]);
            out.qd[i] += h6 * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i]);
        }
        if out.q.iter().chain(&out.qd).all(|v| v.is_finite()) {
            Ok(out)
        } else {
            Err(Fall::Plant(ModelError::NonFiniteResult))
        }
    }

    /// The ideal controller's step: the control law recomputed at every plant step
    /// ([`PLANT_DT`], no 1 kHz hold) and the events located inside the step by bisection
    /// on its length, the state left exactly on the event: a foot meeting the ground (the
    /// swing foot, or the stance foot after a bounce: the contact's damper switches its
    /// force on with a jump there, so a fixed step grid that straddles it makes the flow
    /// jump with the state), the swing foot
    /// reaching [`TOUCHDOWN_DEPTH`] at `s > 0.7` (then the legs swap), the stance phase
    /// crossing [`SECTION_S`].
    pub fn ideal_step(&mut self) -> Result<IdealEvent, Fall> {
        let before = self.state;
        let s0 = self.phase_of(&before);
        let after = self.controlled_step(&before, PLANT_DT)?;
        let touchdown =
            |w: &Self, st: &State| w.phase_of(st) > 0.7 && w.swing_height(st) <= -TOUCHDOWN_DEPTH;
        let section = |w: &Self, st: &State| s0 < SECTION_S && w.phase_of(st) >= SECTION_S;
        let ground = self.ground.ground_height;
        // Each foot's height less 3/4 of a step's descent: the contact event stops there,
        // so the next (full) step meets the ground between its half-step stages and its
        // last one, with a margin of a quarter step's descent either way. Stopping on
        // the ground itself would leave the stages a rounding error from it, each
        // feeling the damper's jump or not at random.
        let heights = |w: &Self, st: &State| match w.model.kinematics(st) {
            Ok(k) => [k.left.foot, k.right.foot]
                .map(|f| f.pos.y + CONTACT_LEAD * PLANT_DT * f.vel.y.min(0.0)),
            Err(_) => [f32::NAN; 2],
        };
        let above = heights(self, &before).map(|h| self.contact_armed && h > ground);
        self.contact_armed = true;
        let contact = |w: &Self, st: &State| {
            let h = heights(w, st);
            (above[0] && h[0] <= ground) || (above[1] && h[1] <= ground)
        };
        let (event, reached): (IdealEvent, &EventTest) = if contact(self, &after) {
            (IdealEvent::Contact, &contact)
        } else if touchdown(self, &after) {
            (IdealEvent::Touchdown, &touchdown)
        } else if section(self, &after) {
            (IdealEvent::Section, &section)
        } else {
            (IdealEvent::None, &touchdown)
        };
        let (dt, state) = if event == IdealEvent::None {
            (PLANT_DT, after)
        } else {
            // Bisection on the step length: the event holds at `hi`, not at `lo`.
            let (mut lo, mut hi, mut at_hi) = (0.0f32, PLANT_DT, after);
            for _ in 0..EVENT_BISECTIONS {
                let mid = 0.5 * (lo + hi);
                let st = self.controlled_step(&before, mid)?;
                if reached(self, &st) {
                    hi = mid;
                    at_hi = st;
                } else {
                    lo = mid;
                }
            }
            // The step after a contact event does not look for contact again (it starts
            // on the event's surface).
            if event == IdealEvent::Contact {
                self.contact_armed = false;
            }
            (hi, at_hi)
        };
        self.state = state;
        self.time += dt;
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
        if event == IdealEvent::Touchdown {
            let (_, x) = self.foot_height(self.stance.other());
            self.touchdowns.push((self.time, x, q[idx::X0]));
            self.stance = self.stance.other();
            self.step_start = self.time;
        }
        Ok(event)
    }

    /// Runs the ideal controller to the next forward crossing of the section.
    pub fn ideal_run_to_section(&mut self) -> Result<(), Fall> {
        while self.ideal_step()? != IdealEvent::Section {}
        Ok(())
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
    /// The stride map's dominant eigenvalue on the plant under the ideal controller, by
    /// central differences on the mid-swing Poincare section with the two perturbation
    /// sizes of [`EIGEN_EPS`] ([`measured_eigenvalue`]), if the walks got there.
    pub eigenvalue: Option<[f32; 2]>,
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

/// Relative rate perturbations of the eigenvalue's finite differences: two sizes, each a
/// central difference, both reported so that agreement to two digits can be read off.
/// The section map is smooth (see [`measured_eigenvalue`]) but carries f32 rounding of
/// ~2e-5 rad^2/s^2 in `zeta` after a stride, which at the slow gaits' `zeta ~ 0.09`
/// needs `eps >= 0.015` for +-0.005; the map is nearly affine in `zeta`, so 5% is still
/// linear (central differences cancel the curvature to second order). On the 2026-12
/// table the two agree within 0.003 at every speed; 0.2% and 0.5% scatter by 0.02.
pub const EIGEN_EPS: [f32; 2] = [0.02, 0.05];

/// Steps walked with the ideal controller before the eigenvalue is measured: the
/// start's transient (lambda ~ 0.5 per step) is down to ~1e-4 by then.
pub const EIGEN_SETTLE_STEPS: usize = 12;

/// The section of the stride map: the stance leg's normalised phase `s = 1/2`.
pub const SECTION_S: f32 = 0.5;

/// Where the ideal controller's contact event stops ahead of a foot's contact, in plant
/// steps of its descent.
const CONTACT_LEAD: f32 = 0.75;

/// Bisections that locate an event inside one plant step (the step of 0.25 ms to ~4 ns).
const EVENT_BISECTIONS: usize = 16;

/// The stride map's dominant eigenvalue on the compliant plant, measured with the ideal
/// controller ([`Walker::ideal_step`]: the control law recomputed at every plant step,
/// the events located inside the step by bisection), so the map from section to section
/// is a continuous, piecewise-smooth function of the state and a finite difference of it
/// is well-determined. The 1 kHz walk's map is not: whichever tick first sees the
/// touchdown or the section moves by a millisecond as the state moves, and whichever
/// plant step first has a foot below the ground takes the damper's jump in force or not,
/// which is what made the earlier mid-swing fit read 0.16 to 0.6 on like gaits.
///
/// The Poincare section is `s = 1/2` of the stance leg (mid-swing), crossed forward, after
/// [`EIGEN_SETTLE_STEPS`] steps. From the crossing the rates are scaled by `1 +- eps`
/// (on the periodic orbit that moves the state along the zero dynamics, `zeta =
/// theta'^2/2` by `(1 +- eps)^2`, and starts no output transient: the output modes, poles
/// at -20/s, are ~1e-5 a stride later anyway); one stride on, the central difference
/// `lambda = (zeta1(+) - zeta1(-)) / (zeta0(+) - zeta0(-))`. Returns `lambda` for each of
/// [`EIGEN_EPS`], or `None` if a walk fails first.
pub fn measured_eigenvalue(
    params: &Params,
    vc: &VirtualConstraints<f64>,
    rate_plus: f64,
    design_step_time: f64,
    seed: u32,
) -> Option<[f32; 2]> {
    let mut w = Walker::new(params, vc, rate_plus, design_step_time, seed);
    let mut steps = 0;
    while steps < EIGEN_SETTLE_STEPS {
        if w.ideal_step().ok()? == IdealEvent::Touchdown {
            steps += 1;
        }
    }
    w.ideal_run_to_section().ok()?;
    let start = w;
    let mut out = [0.0f32; 2];
    for (o, eps) in out.iter_mut().zip(EIGEN_EPS) {
        let mut z = [[0.0f64; 2]; 2];
        for (zk, sign) in z.iter_mut().zip([1.0f32, -1.0]) {
            let mut p = start.clone();
            for v in p.state.qd.iter_mut() {
                *v *= 1.0 + sign * eps;
            }
            zk[0] = p.zeta();
            p.ideal_run_to_section().ok()?;
            zk[1] = p.zeta();
        }
        let lambda = (z[0][1] - z[1][1]) / (z[0][0] - z[1][0]);
        if !lambda.is_finite() {
            return None;
        }
        *o = lambda as f32;
    }
    Some(out)
}
