//! The plant: the biped model on compliant ground, integrated at a fine fixed step.
//!
//! The ground truth (state, foot forces, torso acceleration) is kept here, for the mock
//! devices to measure and for the trace to compare the estimator against.
//!
//! Every body point touches the ground, not only the feet (the model's
//! [`biped_model::body_contact`]): a fallen robot lies on the floor. The plant never
//! ends a simulation: a step the model refuses (a non-finite input or result, a singular
//! mass matrix) leaves the state as it was, and is counted in [`PlantStats`].

use biped_model::trig::{Minimax, TrigTerms};
use biped_model::{
    idx, BodyPoint, Coords, FootForces, GroundContact, InputKind, Integrator, JointTorques,
    Kinematics, Model, ModelError, Params, State, Vec2, BODY_POINTS,
};
use serde::Serialize;

/// Largest change of any generalised velocity over one integration step (m/s, rad/s)
/// taken without splitting it ([`Plant::substep`]). Standing, pushed or landing, the
/// robot's velocities change by well under 1 per 0.25 ms sub-step.
pub const CALM_VELOCITY_CHANGE: f32 = 5.0;

/// Most halvings of a sub-step ([`Plant::substep`]): 0.25 ms down to 15.6 µs.
pub const MAX_SPLITS: u32 = 4;

/// Number of points whose touchdowns are recorded: both feet and the [`BodyPoint`]s.
pub const CONTACT_POINTS: usize = 2 + BODY_POINTS;

/// Names of the contact points, in the order of [`PlantStats::impacts`].
pub const CONTACT_POINT_NAMES: [&str; CONTACT_POINTS] = [
    "foot_left",
    "foot_right",
    "torso",
    "hip",
    "knee_left",
    "knee_right",
];

/// Touchdowns of one contact point.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Impacts {
    /// Times the point went from above the ground to below it.
    pub touchdowns: u64,
    /// Its speed at the last touchdown (m/s): the magnitude of its velocity at the first
    /// sub-step found in contact.
    pub last_speed: f32,
    /// The largest touchdown speed (m/s).
    pub max_speed: f32,
}

/// Counters of the plant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PlantStats {
    /// Steps (or pushes, or refreshes) the model refused; the state was held each time.
    pub errors: u64,
    /// The last such error, named as [`error_name`] names it.
    pub last_error: Option<&'static str>,
    /// When it happened (s, plant time).
    pub last_error_time: f64,
    /// Times the plant was put back in its initial state.
    pub resets: u64,
    /// Touchdowns of every contact point, [`CONTACT_POINT_NAMES`] order.
    pub impacts: [Impacts; CONTACT_POINTS],
}

/// A short name of a model error, without spaces (for counters and `key=value` text).
pub fn error_name(e: &ModelError) -> &'static str {
    match e {
        ModelError::InvalidParameter(_) => "InvalidParameter",
        ModelError::NonFiniteInput(InputKind::Position) => "NonFiniteInput(Position)",
        ModelError::NonFiniteInput(InputKind::Velocity) => "NonFiniteInput(Velocity)",
        ModelError::NonFiniteInput(InputKind::Acceleration) => "NonFiniteInput(Acceleration)",
        ModelError::NonFiniteInput(InputKind::JointTorque) => "NonFiniteInput(JointTorque)",
        ModelError::NonFiniteInput(InputKind::FootForce) => "NonFiniteInput(FootForce)",
        ModelError::NonFiniteInput(InputKind::Step) => "NonFiniteInput(Step)",
        ModelError::NonFiniteInput(InputKind::GeneralizedForce) => {
            "NonFiniteInput(GeneralizedForce)"
        }
        ModelError::NotPositiveDefinite(_) => "NotPositiveDefinite",
        ModelError::NonFiniteResult => "NonFiniteResult",
        ModelError::OutOfReach => "OutOfReach",
    }
}

/// Parameters of the plant and its integration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantConfig {
    /// The robot.
    pub params: Params,
    /// The floor.
    pub ground: GroundContact,
    /// Integration sub-step (s). With [`GroundContact::DEFAULT`] an explicit friction
    /// integration wants at most 50 µs (the model's limit); the implicit friction
    /// ([`PlantIntegrator::Implicit`]) is stable at the default 0.25 ms.
    pub substep: f64,
    /// The integration scheme, and with it how the friction at the feet is integrated.
    pub integrator: PlantIntegrator,
    /// Mechanical joint stops.
    pub stops: JointStops,
}

/// How the plant integrates, above all the tangential (friction) force at the feet.
///
/// The contact law's friction is viscous below the slip velocity: `-mu Fn vx / v_slip`,
/// about 12 000 N s/m per foot standing with [`GroundContact::DEFAULT`]. Against the
/// small effective mass of a foot (a few hundred grams: the shank swings about the knee)
/// that is a time constant of some 20 µs, far below a 0.25 ms step: an explicit
/// integrator chatters there (a bounded limit cycle at the step rate that corrupts the
/// foot forces and the torso acceleration an IMU would see).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantIntegrator {
    /// The model's [`Integrator::Rk4ImplicitFriction`] with contact at every body point
    /// ([`Model::step_with_body_contact`]): at the start of each sub-step the
    /// two feet's friction forces solve the backward-Euler condition `Ft = -b vx(t + h)`
    /// (a 2x2 linear system through the inverse mass matrix), clamped to the Coulomb limit
    /// `mu Fn`, and are held over the sub-step (limited to `mu Fn` of each stage). Stable
    /// at any step. The normal force stays the explicit spring-damper at every stage.
    Implicit,
    /// The model's integrator `.0` with the contact law evaluated at every stage
    /// ([`Integrator::step`]): faithful, but needs sub-steps of ~30 µs while standing.
    /// Contact at the feet only: for comparisons with the model, not for falls.
    Explicit(Integrator),
}

/// Mechanical end stops of the joints: a stiff one-sided spring-damper beyond each range,
/// acting as an extra joint moment. They keep a limp, collapsing robot in physical poses
/// (a knee does not bend backwards or fold through its thigh).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointStops {
    /// Hip range `beta` (rad).
    pub hip: (f32, f32),
    /// Knee range `gamma` (rad).
    pub knee: (f32, f32),
    /// Stiffness (N m/rad).
    pub stiffness: f32,
    /// Damping (N m s/rad).
    pub damping: f32,
}

impl Default for JointStops {
    fn default() -> Self {
        JointStops {
            hip: (-2.0, 2.0),
            // Never quite straight: the straight knee is a singular pose of the model.
            knee: (0.15, 2.8),
            stiffness: 2000.0,
            damping: 20.0,
        }
    }
}

impl JointStops {
    /// The stops' moments at a state, `[hip_left, hip_right, knee_left, knee_right]`.
    pub fn moments(&self, s: &State) -> [f32; 4] {
        let one = |q: f32, qd: f32, (lo, hi): (f32, f32)| {
            let (pen, v) = if q < lo {
                (lo - q, -qd)
            } else if q > hi {
                (hi - q, qd)
            } else {
                return 0.0;
            };
            // Push back out; the damper only resists going further in.
            if pen > 0.0 {
                (self.stiffness * pen + self.damping * v.max(0.0)).max(0.0)
            } else {
                (self.stiffness * pen - self.damping * v.max(0.0)).min(0.0)
            }
        };
        [
            one(s.q[idx::BETA_L], s.qd[idx::BETA_L], self.hip),
            one(s.q[idx::BETA_R], s.qd[idx::BETA_R], self.hip),
            one(s.q[idx::GAMMA_L], s.qd[idx::GAMMA_L], self.knee),
            one(s.q[idx::GAMMA_R], s.qd[idx::GAMMA_R], self.knee),
        ]
    }
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            params: Params::RABBIT,
            ground: GroundContact::DEFAULT,
            substep: 0.25e-3,
            integrator: PlantIntegrator::Implicit,
            stops: JointStops::default(),
        }
    }
}

/// The simulated robot.
#[derive(Debug, Clone)]
pub struct Plant {
    model: Model<Minimax>,
    cfg: PlantConfig,
    state: State,
    /// The trig terms of `state.q`, kept with it: the touchdown test after a sub-step,
    /// the next sub-step, the refresh and the kinematics all want them.
    trig: TrigTerms,
    time: f64,
    foot_forces: FootForces,
    qdd: Coords,
    torques: JointTorques,
    /// `qdd` and `foot_forces` belong to the current state.
    fresh: bool,
    /// The state [`reset`](Plant::reset) returns to.
    initial: State,
    /// Which contact points were below the ground after the last sub-step.
    touching: [bool; CONTACT_POINTS],
    stats: PlantStats,
}

impl Plant {
    /// A plant at `state`, time 0.
    pub fn new(cfg: PlantConfig, state: State) -> Result<Self, ModelError> {
        let model = Model::<Minimax>::with_trig(cfg.params)?;
        cfg.ground.validate()?;
        let mut plant = Plant {
            trig: model.trig_terms(&state.q),
            model,
            cfg,
            state,
            time: 0.0,
            foot_forces: FootForces::ZERO,
            qdd: [0.0; 7],
            torques: JointTorques::ZERO,
            fresh: false,
            initial: state,
            touching: [false; CONTACT_POINTS],
            stats: PlantStats::default(),
        };
        plant.touching = plant
            .contact_points()
            .map(|(_, p)| p.pos.y < cfg.ground.ground_height);
        plant.refresh()?;
        Ok(plant)
    }

    /// Counters: errors, resets, touchdowns.
    pub fn stats(&self) -> &PlantStats {
        &self.stats
    }

    /// Puts the robot back in the state it was created in (at rest), keeping the time
    /// and the counters.
    pub fn reset(&mut self) -> Result<(), ModelError> {
        self.state = self.initial;
        self.trig = self.model.trig_terms(&self.state.q);
        self.torques = JointTorques::ZERO;
        self.fresh = false;
        let ground = self.cfg.ground.ground_height;
        self.touching = self.contact_points().map(|(_, p)| p.pos.y < ground);
        self.stats.resets += 1;
        self.refresh()
    }

    /// Every contact point at the current state, [`CONTACT_POINT_NAMES`] order.
    pub fn contact_points(&self) -> [(&'static str, biped_model::Point); CONTACT_POINTS] {
        let t = &self.trig;
        let [left, right] = self.model.feet(t, &self.state);
        let body = BodyPoint::ALL.map(|b| self.model.body_point(t, &self.state, b));
        let [torso, hip, knee_l, knee_r] = body;
        let p = [left, right, torso, hip, knee_l, knee_r];
        let mut out = [("", biped_model::Point::default()); CONTACT_POINTS];
        for ((o, n), pt) in out.iter_mut().zip(CONTACT_POINT_NAMES).zip(p) {
            *o = (n, pt);
        }
        out
    }

    /// Counts an error (the state stays as it was) and hands it back.
    fn fail(&mut self, e: ModelError) -> ModelError {
        self.stats.errors += 1;
        self.stats.last_error = Some(error_name(&e));
        self.stats.last_error_time = self.time;
        e
    }

    /// Records the touchdowns of the sub-step just taken, whose trig terms are `t`.
    /// Heights first (every sub-step); a point's velocity only when it touches down.
    fn record_touchdowns(&mut self, t: &TrigTerms) {
        let ground = self.cfg.ground.ground_height;
        let [left, right] = self.model.feet(t, &self.state);
        let p = &self.cfg.params;
        let y0 = self.state.q[idx::Y0];
        let hip = y0 - p.r0 * t.alpha.cos;
        let heights = [
            left.pos.y,
            right.pos.y,
            y0,
            hip,
            hip - p.l1 * t.thigh_l.cos,
            hip - p.l1 * t.thigh_r.cos,
        ];
        for (i, y) in heights.into_iter().enumerate() {
            let now = y < ground;
            let was = self.touching.get(i).copied().unwrap_or(now);
            if now && !was {
                let vel = match i {
                    0 => left.vel,
                    1 => right.vel,
                    _ => {
                        let b = BodyPoint::ALL
                            .get(i - 2)
                            .copied()
                            .unwrap_or(BodyPoint::Torso);
                        self.model.body_point(t, &self.state, b).vel
                    }
                };
                let speed = (vel.x * vel.x + vel.y * vel.y).sqrt();
                if let Some(imp) = self.stats.impacts.get_mut(i) {
                    imp.touchdowns += 1;
                    imp.last_speed = speed;
                    imp.max_speed = imp.max_speed.max(speed);
                }
            }
            if let Some(w) = self.touching.get_mut(i) {
                *w = now;
            }
        }
    }

    /// The model.
    pub fn model(&self) -> &Model<Minimax> {
        &self.model
    }

    /// The configuration.
    pub fn config(&self) -> &PlantConfig {
        &self.cfg
    }

    /// The true state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The ground's forces on the feet at the current state (N).
    pub fn foot_forces(&self) -> FootForces {
        self.foot_forces
    }

    /// `q''` at the current state under the torques last applied.
    pub fn accelerations(&self) -> &Coords {
        &self.qdd
    }

    /// The joint moments applied over the last sub-step, joint stops included (N m).
    pub fn applied_torques(&self) -> JointTorques {
        self.torques
    }

    /// Every point of the robot.
    pub fn kinematics(&self) -> Kinematics {
        self.model.kinematics_with(&self.trig, &self.state)
    }

    /// Acceleration of the torso mass, world frame (m/s^2).
    pub fn torso_acceleration(&self) -> Vec2 {
        Vec2::new(self.qdd[idx::X0], self.qdd[idx::Y0])
    }

    /// Integrates one sub-step of [`PlantConfig::substep`] under the actuators' `torques`
    /// (held), plus the joint stops' moments (evaluated at the start of the sub-step).
    /// If the model refuses the step (non-finite torques, a result that would not be
    /// finite, a singular mass matrix), the state is held as it was, the error counted
    /// ([`stats`](Self::stats)) and returned; time goes on either way, and the next
    /// sub-step starts from the held state.
    pub fn substep(&mut self, torques: &JointTorques) -> Result<(), ModelError> {
        let dt = self.cfg.substep as f32;
        let step = self.integrate(&self.state, &self.trig, torques, dt, MAX_SPLITS);
        self.time += self.cfg.substep;
        self.fresh = false;
        match step {
            Ok((state, total)) => {
                self.state = state;
                self.torques = total;
                let t = self.model.trig_terms(&state.q);
                self.record_touchdowns(&t);
                self.trig = t;
                Ok(())
            }
            Err(e) => Err(self.fail(e)),
        }
    }

    /// One step of `dt` from `s` (trig terms `t`) under the actuators' `torques` plus the
    /// joint stops' moments at `s`, held; the state after it and the moments applied. A step whose
    /// velocities change by more than [`CALM_VELOCITY_CHANGE`] (or that the model
    /// refuses) is taken again as two halves, each with the stops at its own start, down
    /// to `splits` halvings: the joint stops are explicit springs, and near the model's
    /// singular pose (legs straight in line with the torso) the inertia they act on
    /// vanishes, so at the full step they would throw a flailing robot apart. A standing
    /// or walking robot never comes near the limit, so its steps are exactly the plain
    /// ones.
    fn integrate(
        &self,
        s: &State,
        t: &TrigTerms,
        torques: &JointTorques,
        dt: f32,
        splits: u32,
    ) -> Result<(State, JointTorques), ModelError> {
        let stops = self.cfg.stops.moments(s);
        let mut m = torques.to_array();
        for (a, b) in m.iter_mut().zip(stops) {
            *a += b;
        }
        let total = JointTorques::from_array(m);
        let step = match self.cfg.integrator {
            PlantIntegrator::Explicit(integrator) => {
                integrator.step(&self.model, Some(&self.cfg.ground), s, &total, dt)
            }
            PlantIntegrator::Implicit => {
                self.model
                    .step_with_body_contact_trig(&self.cfg.ground, t, s, &total, dt)
            }
        };
        let calm = |next: &State| {
            next.qd
                .iter()
                .zip(&s.qd)
                .all(|(a, b)| (a - b).abs() <= CALM_VELOCITY_CHANGE)
        };
        match step {
            Ok(step) if splits == 0 || calm(&step.state) => Ok((step.state, total)),
            Err(e) if splits == 0 => Err(e),
            _ => {
                let (mid, _) = self.integrate(s, t, torques, 0.5 * dt, splits - 1)?;
                let tm = self.model.trig_terms(&mid.q);
                self.integrate(&mid, &tm, torques, 0.5 * dt, splits - 1)
            }
        }
    }

    /// Replaces the state (e.g. a perturbation for a finite-difference stride map). A
    /// non-finite state is refused (counted) and the state stays as it was.
    pub fn set_state(&mut self, state: State) -> Result<(), ModelError> {
        if !state.q.iter().all(|v| v.is_finite()) {
            return Err(self.fail(ModelError::NonFiniteInput(InputKind::Position)));
        }
        if !state.qd.iter().all(|v| v.is_finite()) {
            return Err(self.fail(ModelError::NonFiniteInput(InputKind::Velocity)));
        }
        self.state = state;
        self.trig = self.model.trig_terms(&state.q);
        self.fresh = false;
        self.refresh()
    }

    /// An impulse at the torso mass (N s), e.g. a push. A refused one (non-finite) is
    /// counted and leaves the state as it was.
    pub fn push(&mut self, impulse: Vec2) -> Result<(), ModelError> {
        match self.model.torso_impulse(&self.state, impulse) {
            // Only the rates change: `trig` stays that of `q`.
            Ok(s) => self.state = s,
            Err(e) => return Err(self.fail(e)),
        }
        self.fresh = false;
        self.refresh()
    }

    /// Recomputes foot forces and accelerations at the current state (with the friction
    /// the next sub-step would apply, under the torques last applied). Sub-steps leave
    /// them stale (they are only needed where something samples the plant): call this
    /// before reading [`foot_forces`](Self::foot_forces),
    /// [`accelerations`](Self::accelerations) or
    /// [`torso_acceleration`](Self::torso_acceleration).
    pub fn refresh(&mut self) -> Result<(), ModelError> {
        if self.fresh {
            return Ok(());
        }
        match self.evaluate() {
            Ok(()) => {
                self.fresh = true;
                Ok(())
            }
            // The previous forces and accelerations stay.
            Err(e) => Err(self.fail(e)),
        }
    }

    fn evaluate(&mut self) -> Result<(), ModelError> {
        match self.cfg.integrator {
            PlantIntegrator::Explicit(_) => {
                let (qdd, f) =
                    self.model
                        .accelerations(Some(&self.cfg.ground), &self.state, &self.torques)?;
                self.qdd = qdd;
                self.foot_forces = f;
            }
            PlantIntegrator::Implicit => {
                let t = &self.trig;
                let h = self.cfg.substep as f32;
                let held = self.model.implicit_friction(
                    &self.cfg.ground,
                    t,
                    &self.state,
                    &self.torques,
                    h,
                )?;
                let mut qdd = held.qdd;
                let body = self.model.body_contact(&self.cfg.ground, t, &self.state);
                if body.touching {
                    // q'' is linear in the right-hand side: add A^-1 Q.
                    let dq = self.model.mass_matrix(t).factor()?.solve(&body.generalized);
                    for (a, d) in qdd.iter_mut().zip(dq) {
                        *a += d;
                    }
                    if !qdd.iter().all(|a| a.is_finite()) {
                        return Err(ModelError::NonFiniteResult);
                    }
                }
                // Both or neither (a failure above keeps the previous pair). The forces
                // are what `held_friction_forces` gives for `held.tangential`, without
                // the feet again (its tests are `implicit_friction`'s, passed).
                self.qdd = qdd;
                self.foot_forces = held.foot_forces;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::DEFAULT_STANCE;

    /// The default stance of `cfg`'s robot on its ground, at rest.
    fn standing(cfg: &PlantConfig) -> State {
        Model::<Minimax>::with_trig(cfg.params)
            .and_then(|m| m.standing_state(&DEFAULT_STANCE, &cfg.ground))
            .unwrap()
    }

    #[test]
    fn stance_puts_feet_on_the_ground() {
        let cfg = PlantConfig::default();
        let s = standing(&cfg);
        let plant = Plant::new(cfg, s).unwrap();
        let k = plant.kinematics();
        let sink = 0.5 * cfg.params.total_mass() * cfg.params.g / cfg.ground.stiffness;
        for foot in [k.left.foot, k.right.foot] {
            assert!((foot.pos.y + sink).abs() < 1e-4, "{foot:?}");
        }
        assert!((k.left.foot.pos.x - 0.10).abs() < 1e-3);
        assert!((k.right.foot.pos.x + 0.10).abs() < 1e-3);
        assert!(k.com.pos.x.abs() < 1e-3);
        // Knees forward.
        assert!(s.q[idx::GAMMA_L] > 0.0 && s.q[idx::GAMMA_R] > 0.0);
        // Static equilibrium: the feet carry the weight.
        let f = plant.foot_forces();
        let w = cfg.params.total_mass() * cfg.params.g;
        assert!((f.left.y + f.right.y - w).abs() < 0.02 * w);
    }

    #[test]
    fn foot_jacobian_matches_the_model_rhs() {
        // The generalised force of a unit horizontal foot force is J_x^T: compare the
        // implicit-friction Jacobian with the model's own rhs difference.
        let cfg = PlantConfig::default();
        let s = standing(&cfg);
        let plant = Plant::new(cfg, s).unwrap();
        let m = plant.model();
        let t = m.trig_terms(&s.q);
        let z = FootForces::ZERO;
        let b0 = m.rhs(&t, &s.qd, &JointTorques::ZERO, &z);
        let unit = FootForces {
            left: Vec2::new(1.0, 0.0),
            ..z
        };
        let b1 = m.rhs(&t, &s.qd, &JointTorques::ZERO, &unit);
        let p = cfg.params;
        let c1 = p.l1 * t.thigh_l.cos;
        let c2 = p.l2 * t.shank_l.cos;
        let mut j = [0.0f32; 7];
        j[idx::X0] = 1.0;
        j[idx::ALPHA] = -p.r0 * t.alpha.cos - c1 - c2;
        j[idx::BETA_L] = c1 + c2;
        j[idx::GAMMA_L] = -c2;
        for i in 0..7 {
            assert!(
                (b1[i] - b0[i] - j[i]).abs() < 1e-4,
                "{i}: {} vs {}",
                b1[i] - b0[i],
                j[i]
            );
        }
    }

    /// Largest torso acceleration and largest sub-step-to-sub-step change of it over
    /// 0.4 s at rest under the static joint torques.
    fn chatter(integrator: PlantIntegrator) -> (f32, f32) {
        let cfg = PlantConfig {
            integrator,
            ..PlantConfig::default()
        };
        let s = standing(&cfg);
        let mut plant = Plant::new(cfg, s).unwrap();
        let f = FootForces {
            left: Vec2::new(0.0, 156.96),
            right: Vec2::new(0.0, 156.96),
        };
        let hold = plant
            .model()
            .inverse_dynamics(&s, &[0.0; 7], &f)
            .unwrap()
            .torques;
        let (mut max_a, mut max_da) = (0.0f32, 0.0f32);
        let mut prev = plant.torso_acceleration();
        for k in 0..1600 {
            plant.substep(&hold).unwrap();
            plant.refresh().unwrap();
            let a = plant.torso_acceleration();
            if k > 200 {
                max_a = max_a.max(a.x.abs()).max(a.y.abs());
                max_da = max_da.max((a.x - prev.x).abs()).max((a.y - prev.y).abs());
            }
            prev = a;
        }
        (max_a, max_da)
    }

    #[test]
    fn standing_still_reads_clean_accelerations() {
        // Held by its static joint torques, the robot at rest has a torso acceleration
        // near zero, sub-step after sub-step: no friction chatter.
        let (a, da) = chatter(PlantIntegrator::Implicit);
        assert!(a < 0.3 && da < 0.05, "implicit: {a} {da}");
        // The explicit scheme at the same 0.25 ms step chatters (this is why the
        // implicit one is the default).
        let (a, da) = chatter(PlantIntegrator::Explicit(Integrator::Rk4));
        assert!(a > 2.0 || da > 1.0, "explicit: {a} {da}");
    }

    #[test]
    fn a_refused_substep_holds_the_state_and_is_counted() {
        let cfg = PlantConfig::default();
        let s = standing(&cfg);
        let mut plant = Plant::new(cfg, s).unwrap();
        let nan = JointTorques {
            knee_left: f32::NAN,
            ..JointTorques::ZERO
        };
        assert_eq!(
            plant.substep(&nan),
            Err(ModelError::NonFiniteInput(InputKind::JointTorque))
        );
        assert_eq!(*plant.state(), s);
        assert_eq!(plant.stats().errors, 1);
        assert_eq!(
            plant.stats().last_error,
            Some("NonFiniteInput(JointTorque)")
        );
        // Time went on and the next good step starts from the held state.
        assert!((plant.time() - cfg.substep).abs() < 1e-12);
        plant.substep(&JointTorques::ZERO).unwrap();
        assert_ne!(*plant.state(), s);
        plant.reset().unwrap();
        assert_eq!(*plant.state(), s);
        assert_eq!(plant.stats().resets, 1);
    }

    #[test]
    fn zero_torque_collapses() {
        let cfg = PlantConfig::default();
        let s = standing(&cfg);
        let mut plant = Plant::new(cfg, s).unwrap();
        let y0 = plant.state().q[idx::Y0];
        for _ in 0..2000 {
            plant.substep(&JointTorques::ZERO).unwrap();
        }
        assert!(plant.state().q[idx::Y0] < y0 - 0.1);
        assert!((plant.time() - 0.5).abs() < 1e-9);
    }
}
