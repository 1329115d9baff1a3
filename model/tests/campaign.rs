//! Seeded random campaign over every public entry point of the model with hostile
//! inputs: NaN, infinities, huge, subnormal, zero and negative values in any field,
//! random parameters, contact configurations and steps.
//!
//! Counted per entry point: calls, panics (each call runs under `catch_unwind`), escapes
//! (`Ok` holding a NaN or an infinity, or a trig backend leaving `[-1, 1]` for a finite
//! argument) and masked inputs (`Ok` although an input the function takes was not
//! finite, or a NaN height that came out of `depth` as a number). All three must be zero.
//!
//!     cargo test -p biped-model --test campaign -- --nocapture                 # fast
//!     cargo test -p biped-model --all-features --test campaign -- --ignored --nocapture   # long

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};

use biped_model::trig::{Minimax, Trig};
use biped_model::{
    idx, BodyPoint, Energy, FootForces, GroundContact, ImplicitFriction, Integrator,
    InverseDynamics, JointTorques, Kinematics, Ldl, LegAngles, MassMatrix, Model, ModelError,
    Params, Point, SinCos, Stance, State, Step, TrigTerms, Vec2,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

// ---- hostile values --------------------------------------------------------------------

/// Values no ordinary input takes.
const HOSTILE: [f32; 20] = [
    f32::NAN,
    -f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MAX,
    f32::MIN,
    3e38,
    -1e35,
    1e20,
    -1e20,
    1e10,
    -1e10,
    0.0,
    -0.0,
    1e-40,
    -1e-45,
    f32::MIN_POSITIVE,
    1e-30,
    -1.0,
    8192.0,
];

struct Gen {
    rng: StdRng,
    /// Probability that a field is replaced by a hostile value.
    p_hostile: f64,
}

impl Gen {
    fn new(seed: u64) -> Gen {
        Gen {
            rng: StdRng::seed_from_u64(seed),
            p_hostile: 0.0,
        }
    }

    /// A hostile value: from the table, or a random bit pattern (any sign, exponent,
    /// payload), or a random huge value.
    fn hostile(&mut self) -> f32 {
        match self.rng.random_range(0..4) {
            0 => f32::from_bits(self.rng.random()),
            1 => {
                let e = self.rng.random_range(5.0..38.5f32);
                let s = if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
                s * 10f32.powf(e)
            }
            _ => HOSTILE[self.rng.random_range(0..HOSTILE.len())],
        }
    }

    /// `v`, or with probability `p_hostile` a hostile value instead.
    fn maybe(&mut self, v: f32) -> f32 {
        if self.p_hostile > 0.0 && self.rng.random_bool(self.p_hostile) {
            self.hostile()
        } else {
            v
        }
    }

    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        self.rng.random_range(lo..hi)
    }

    /// An ordinary value in `[lo, hi)`, maybe made hostile.
    fn field(&mut self, lo: f32, hi: f32) -> f32 {
        let v = self.uniform(lo, hi);
        self.maybe(v)
    }

    fn params(&mut self) -> Params {
        let r = Params::RABBIT;
        // Mostly RABBIT +-50%, sometimes a scale far from it (valid but extreme).
        let scale = if self.rng.random_bool(0.1) {
            10f32.powf(self.uniform(-12.0, 12.0))
        } else {
            1.0
        };
        let mut f = |v: f32| {
            let x = v * scale * self.uniform(0.5, 1.5);
            self.maybe(x)
        };
        let (l1, l2) = (f(r.l1), f(r.l2));
        let mut p = Params {
            m0: f(r.m0),
            m1: f(r.m1),
            m2: f(r.m2),
            r0: f(r.r0),
            r1: 0.0,
            r2: 0.0,
            l1,
            l2,
            g: f(r.g),
        };
        let k1 = self.uniform(0.0, 1.05);
        let k2 = self.uniform(0.0, 1.05);
        p.r1 = self.maybe(l1 * k1);
        p.r2 = self.maybe(l2 * k2);
        p
    }

    fn ground(&mut self) -> GroundContact {
        let friction = if self.rng.random_bool(0.1) {
            0.0
        } else {
            self.uniform(0.0, 2.0)
        };
        let stiffness = 10f32.powf(self.uniform(3.0, 7.0));
        let damping = self.uniform(0.0, 5000.0);
        let slip_velocity = 10f32.powf(self.uniform(-4.0, 0.0));
        GroundContact {
            stiffness: self.maybe(stiffness),
            damping: self.maybe(damping),
            friction: self.maybe(friction),
            slip_velocity: self.maybe(slip_velocity),
            ground_height: self.field(-0.1, 0.1),
        }
    }

    /// A state with the feet near the ground of `model` (so contact paths run), random
    /// rates, hostile fields.
    fn state(&mut self, model: &Model) -> State {
        let mut s = State::default();
        for i in idx::ALPHA..=idx::GAMMA_R {
            s.q[i] = self.uniform(-1.2, 1.2);
        }
        if self.rng.random_bool(0.1) {
            // Angles far beyond the circle.
            s.q[self.rng.random_range(idx::ALPHA..=idx::GAMMA_R)] = self.uniform(-1e4, 1e4);
        }
        s.q[idx::X0] = self.uniform(-2.0, 2.0);
        let lowest = match model.kinematics(&s) {
            Ok(k) => k.left.foot.pos.y.min(k.right.foot.pos.y),
            Err(_) => -0.8,
        };
        s.q[idx::Y0] = -lowest + self.uniform(-0.05, 0.05);
        let speed = if self.rng.random_bool(0.2) { 50.0 } else { 2.0 };
        for v in s.qd.iter_mut() {
            *v = self.uniform(-speed, speed);
        }
        for v in s.q.iter_mut().chain(s.qd.iter_mut()) {
            *v = self.maybe(*v);
        }
        s
    }

    fn torques(&mut self) -> JointTorques {
        JointTorques::from_array([(); 4].map(|_| self.field(-100.0, 100.0)))
    }

    fn forces(&mut self) -> FootForces {
        FootForces {
            left: Vec2::new(self.field(-300.0, 300.0), self.field(0.0, 800.0)),
            right: Vec2::new(self.field(-300.0, 300.0), self.field(0.0, 800.0)),
        }
    }

    fn coords(&mut self, lo: f32, hi: f32) -> [f32; 7] {
        [(); 7].map(|_| self.field(lo, hi))
    }

    fn dt(&mut self) -> f32 {
        let dt = 10f32.powf(self.uniform(-5.5, -2.0));
        self.maybe(dt)
    }

    /// Trig terms of `q` with `model`'s backend, sometimes with a field made hostile.
    fn trig(&mut self, model: &Model, q: &[f32; 7]) -> TrigTerms {
        let mut t = model.trig_terms(q);
        if self.p_hostile > 0.0 && self.rng.random_bool(self.p_hostile) {
            let fields = t.each_mut();
            let k = self.rng.random_range(0..fields.len());
            let v = self.hostile();
            if self.rng.random_bool(0.5) {
                fields[k].sin = v;
            } else {
                fields[k].cos = v;
            }
        }
        t
    }
}

// ---- finiteness ------------------------------------------------------------------------

fn fin(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The f32 values an input or an output carries.
trait Values {
    fn values(&self, out: &mut Vec<f32>);
    fn finite(&self) -> bool {
        let mut v = vec![];
        self.values(&mut v);
        fin(&v)
    }
}

impl Values for f32 {
    fn values(&self, out: &mut Vec<f32>) {
        out.push(*self);
    }
}
impl<const N: usize> Values for [f32; N] {
    fn values(&self, out: &mut Vec<f32>) {
        out.extend_from_slice(self);
    }
}
impl Values for Vec2 {
    fn values(&self, out: &mut Vec<f32>) {
        out.extend([self.x, self.y]);
    }
}
impl Values for Point {
    fn values(&self, out: &mut Vec<f32>) {
        self.pos.values(out);
        self.vel.values(out);
    }
}
impl Values for [Point; 2] {
    fn values(&self, out: &mut Vec<f32>) {
        self[0].values(out);
        self[1].values(out);
    }
}
impl Values for State {
    fn values(&self, out: &mut Vec<f32>) {
        self.q.values(out);
        self.qd.values(out);
    }
}
impl Values for LegAngles {
    fn values(&self, out: &mut Vec<f32>) {
        out.extend([self.beta, self.gamma]);
    }
}
impl Values for Stance {
    fn values(&self, out: &mut Vec<f32>) {
        out.extend([self.hip_height, self.half_stance, self.alpha]);
    }
}
impl Values for JointTorques {
    fn values(&self, out: &mut Vec<f32>) {
        self.to_array().values(out);
    }
}
impl Values for FootForces {
    fn values(&self, out: &mut Vec<f32>) {
        self.left.values(out);
        self.right.values(out);
    }
}
impl Values for GroundContact {
    fn values(&self, out: &mut Vec<f32>) {
        out.extend([
            self.stiffness,
            self.damping,
            self.friction,
            self.slip_velocity,
            self.ground_height,
        ]);
    }
}
impl Values for Params {
    fn values(&self, out: &mut Vec<f32>) {
        let p = self;
        out.extend([p.m0, p.m1, p.m2, p.r0, p.r1, p.r2, p.l1, p.l2, p.g]);
    }
}
impl Values for SinCos {
    fn values(&self, out: &mut Vec<f32>) {
        out.extend([self.sin, self.cos]);
    }
}
impl Values for TrigTerms {
    fn values(&self, out: &mut Vec<f32>) {
        let t = self;
        for sc in t.to_array() {
            sc.values(out);
        }
    }
}
impl Values for MassMatrix {
    fn values(&self, out: &mut Vec<f32>) {
        for row in self.to_dense() {
            out.extend(row);
        }
    }
}
impl Values for Ldl {
    fn values(&self, out: &mut Vec<f32>) {
        let d = self.pivots();
        out.extend(d);
        // A usable factor has positive pivots: a non-positive one counts as non-finite.
        if d.iter().any(|&d| d <= 0.0) {
            out.push(f32::NAN);
        }
    }
}
impl Values for Kinematics {
    fn values(&self, out: &mut Vec<f32>) {
        for p in [self.torso, self.hip, self.com] {
            p.values(out);
        }
        for l in [self.left, self.right] {
            for p in [l.thigh, l.knee, l.shank, l.foot] {
                p.values(out);
            }
        }
    }
}
impl Values for Energy {
    fn values(&self, out: &mut Vec<f32>) {
        out.extend([self.kinetic, self.potential, self.total()]);
    }
}
impl Values for InverseDynamics {
    fn values(&self, out: &mut Vec<f32>) {
        self.torques.values(out);
        self.base_residual.values(out);
    }
}
impl Values for ImplicitFriction {
    fn values(&self, out: &mut Vec<f32>) {
        self.tangential.values(out);
        self.qdd.values(out);
        self.foot_forces.values(out);
    }
}
impl Values for Step {
    fn values(&self, out: &mut Vec<f32>) {
        self.state.values(out);
        self.foot_forces.values(out);
    }
}
impl<A: Values, B: Values> Values for (A, B) {
    fn values(&self, out: &mut Vec<f32>) {
        self.0.values(out);
        self.1.values(out);
    }
}
impl Values for () {
    fn values(&self, _: &mut Vec<f32>) {}
}

/// All the inputs of one call are finite.
macro_rules! inputs_finite {
    ($($x:expr),* $(,)?) => {{
        let mut v: Vec<f32> = vec![];
        $( Values::values($x, &mut v); )*
        fin(&v)
    }};
}

// ---- tally -----------------------------------------------------------------------------

#[derive(Default, Clone)]
struct Count {
    calls: u64,
    errors: u64,
    panics: u64,
    escapes: u64,
    masked: u64,
    first_problem: Option<String>,
}

thread_local! {
    static LAST_PANIC: RefCell<String> = const { RefCell::new(String::new()) };
}

#[derive(Default)]
struct Tally {
    inputs: u64,
    by_entry: BTreeMap<&'static str, Count>,
}

impl Tally {
    fn entry(&mut self, name: &'static str) -> &mut Count {
        self.by_entry.entry(name).or_default()
    }

    /// A function returning a plain value: only a panic is a problem.
    fn plain<R>(&mut self, name: &'static str, what: impl Fn() -> String, f: impl FnOnce() -> R) {
        let r = catch_unwind(AssertUnwindSafe(f));
        let c = self.entry(name);
        c.calls += 1;
        if r.is_err() {
            c.panics += 1;
            c.first_problem
                .get_or_insert_with(|| format!("panic {}: {}", LAST_PANIC.take(), what()));
        }
    }

    /// A checked function: `Ok` must be finite, and only for finite inputs.
    fn checked<R: Values>(
        &mut self,
        name: &'static str,
        inputs_finite: bool,
        what: impl Fn() -> String,
        f: impl FnOnce() -> Result<R, ModelError>,
    ) -> Option<R> {
        let r = catch_unwind(AssertUnwindSafe(f));
        let c = self.entry(name);
        c.calls += 1;
        match r {
            Err(_) => {
                c.panics += 1;
                c.first_problem
                    .get_or_insert_with(|| format!("panic {}: {}", LAST_PANIC.take(), what()));
                None
            }
            Ok(Err(_)) => {
                c.errors += 1;
                None
            }
            Ok(Ok(v)) => {
                if !v.finite() {
                    c.escapes += 1;
                    c.first_problem
                        .get_or_insert_with(|| format!("non-finite Ok: {}", what()));
                } else if !inputs_finite {
                    c.masked += 1;
                    c.first_problem
                        .get_or_insert_with(|| format!("Ok for non-finite input: {}", what()));
                }
                Some(v)
            }
        }
    }

    /// A problem found by a test of its own (a bound, a propagation rule).
    fn flag(&mut self, name: &'static str, escape: bool, what: String) {
        let c = self.entry(name);
        if escape {
            c.escapes += 1;
        } else {
            c.masked += 1;
        }
        c.first_problem.get_or_insert(what);
    }

    fn totals(&self) -> Count {
        let mut t = Count::default();
        for c in self.by_entry.values() {
            t.calls += c.calls;
            t.errors += c.errors;
            t.panics += c.panics;
            t.escapes += c.escapes;
            t.masked += c.masked;
        }
        t
    }

    fn report_and_check(&self, label: &str) {
        println!("{label}: per entry point (calls, errors, panics, escapes, masked):");
        for (name, c) in &self.by_entry {
            println!(
                "  {name:<34} {:>9} {:>9} {:>4} {:>4} {:>4}",
                c.calls, c.errors, c.panics, c.escapes, c.masked
            );
        }
        let t = self.totals();
        println!(
            "{label}: {} inputs, {} calls over {} entry points, {} errors: {} panics, {} escapes, {} masked",
            self.inputs,
            t.calls,
            self.by_entry.len(),
            t.errors,
            t.panics,
            t.escapes,
            t.masked
        );
        let problems: Vec<String> = self
            .by_entry
            .iter()
            .filter_map(|(n, c)| c.first_problem.as_ref().map(|p| format!("{n}: {p}")))
            .collect();
        assert!(
            t.panics == 0 && t.escapes == 0 && t.masked == 0,
            "{} entry points misbehaved; first case of each:\n{}",
            problems.len(),
            problems.join("\n")
        );
    }
}

// ---- the campaign ----------------------------------------------------------------------

/// Each trig backend on `x`: never a panic; a finite `x` gives values in `[-1, 1]` (with
/// the approximations' slack), a non-finite one gives NaN.
fn trig_backend<T: Trig>(tally: &mut Tally, name: &'static str, x: f32) {
    let r = catch_unwind(AssertUnwindSafe(|| T::sin_cos(x)));
    let c = tally.entry(name);
    c.calls += 1;
    match r {
        Err(_) => {
            c.panics += 1;
            c.first_problem.get_or_insert(format!("panic at {x:e}"));
        }
        Ok((s, co)) => {
            if x.is_finite() && !(s.abs() <= 1.01 && co.abs() <= 1.01) {
                tally.flag(name, true, format!("sin_cos({x:e}) = ({s}, {co})"));
            } else if !x.is_finite() && (s.is_finite() || co.is_finite()) {
                tally.flag(name, false, format!("sin_cos({x:e}) = ({s}, {co})"));
            }
        }
    }
}

fn one_input(g: &mut Gen, tally: &mut Tally, rabbit: &Model) {
    tally.inputs += 1;
    // Hostility of this input: none, a field now and then, or many fields.
    g.p_hostile = [0.0, 0.0, 0.02, 0.08, 0.3][g.rng.random_range(0..5)];

    // Parameters and the model.
    let params = g.params();
    tally.checked(
        "Params::validate",
        inputs_finite!(&params),
        || format!("{params:?}"),
        || params.validate(),
    );
    tally.plain(
        "Params::total_mass",
        || format!("{params:?}"),
        || params.total_mass(),
    );
    let built = tally.checked(
        "Model::new",
        inputs_finite!(&params),
        || format!("{params:?}"),
        || Model::new(params).map(|_| ()),
    );
    tally.checked(
        "Model::<Minimax>::with_trig",
        inputs_finite!(&params),
        || format!("{params:?}"),
        || Model::<Minimax>::with_trig(params).map(|_| ()),
    );
    let model = match built {
        Some(()) => Model::new(params).unwrap_or(*rabbit),
        None => *rabbit,
    };
    tally.plain("Model::params", String::new, || *model.params());

    // Trig backends on a hostile or ordinary angle.
    let x = g.field(-10.0, 10.0);
    trig_backend::<Minimax>(tally, "Minimax::sin_cos", x);
    #[cfg(feature = "libm")]
    trig_backend::<biped_model::trig::Libm>(tally, "Libm::sin_cos", x);
    #[cfg(feature = "micromath")]
    trig_backend::<biped_model::trig::Micromath>(tally, "Micromath::sin_cos", x);

    let ground = g.ground();
    let s = g.state(&model);
    let m = g.torques();
    let f = g.forces();
    let qdd = g.coords(-50.0, 50.0);
    let dt = g.dt();
    let t = g.trig(&model, &s.q);
    let tangential = [g.field(-500.0, 500.0), g.field(-500.0, 500.0)];
    let impulse = Vec2::new(g.field(-20.0, 20.0), g.field(-20.0, 20.0));
    let sf = || format!("{s:?}");

    tally.checked(
        "GroundContact::validate",
        inputs_finite!(&ground),
        || format!("{ground:?}"),
        || ground.validate(),
    );
    tally.plain("Model::trig_terms", sf, || model.trig_terms(&s.q));
    tally.plain("TrigTerms::new", sf, || TrigTerms::new::<Minimax>(&s.q));
    tally.plain("SinCos::plus/minus", sf, || {
        (t.alpha.plus(t.beta_l), t.alpha.minus(t.gamma_r))
    });

    // Dynamics.
    let all = || format!("{s:?} {m:?} {f:?}");
    tally.checked(
        "Model::forward_dynamics",
        inputs_finite!(&s, &m, &f),
        all,
        || model.forward_dynamics(&s, &m, &f),
    );
    tally.checked(
        "Model::forward_dynamics_unchecked",
        inputs_finite!(&t, &s.qd, &m, &f),
        || format!("{t:?} {s:?} {m:?} {f:?}"),
        || model.forward_dynamics_unchecked(&t, &s.qd, &m, &f),
    );
    tally.checked(
        "Model::inverse_dynamics",
        inputs_finite!(&s, &qdd, &f),
        || format!("{s:?} {qdd:?} {f:?}"),
        || model.inverse_dynamics(&s, &qdd, &f),
    );
    tally.plain("Model::rhs", all, || model.rhs(&t, &s.qd, &m, &f));
    let a = model.mass_matrix(&t);
    tally.plain("Model::mass_matrix", sf, || model.mass_matrix(&t));
    tally.plain("MassMatrix::to_dense", sf, || a.to_dense());
    tally.plain("MassMatrix::mul_vec", sf, || a.mul_vec(&qdd));
    // The factor of the model's matrix, and of a matrix with hostile entries.
    let mut hostile_a = a;
    for v in [
        &mut hostile_a.xx,
        &mut hostile_a.a_a,
        &mut hostile_a.gg,
        &mut hostile_a.x_bl,
    ] {
        *v = g.maybe(*v);
    }
    for (name, a) in [
        ("MassMatrix::factor", a),
        ("MassMatrix::factor (hostile A)", hostile_a),
    ] {
        let ldl = tally.checked(name, inputs_finite!(&a), || format!("{a:?}"), || a.factor());
        if let Some(ldl) = ldl {
            tally.plain("Ldl::solve", || format!("{a:?}"), || ldl.solve(&qdd));
            tally.plain("Ldl::pivots", || format!("{a:?}"), || ldl.pivots());
        }
    }

    // Kinematics and energy.
    tally.checked("Model::kinematics", inputs_finite!(&s), sf, || {
        model.kinematics(&s)
    });
    tally.plain("Model::kinematics_with", sf, || {
        model.kinematics_with(&t, &s)
    });
    let feet = model.feet(&t, &s);
    tally.plain("Model::feet", sf, || model.feet(&t, &s));
    if let Some(e) = tally.checked("Model::energy", inputs_finite!(&s), sf, || model.energy(&s)) {
        tally.plain("Energy::total", sf, || e.total());
    }

    // Leg inverse kinematics and standing postures, scaled to the leg: targets in and
    // out of reach.
    let reach = model.params().l1 + model.params().l2;
    let target = Vec2::new(reach * g.field(-0.8, 0.8), reach * g.field(-1.1, 0.0));
    let alpha = g.field(-1.0, 1.0);
    let tf = || format!("{:?} {target:?} alpha {alpha}", model.params());
    tally.checked("Model::leg_ik", inputs_finite!(&target, &alpha), tf, || {
        model.leg_ik(target, alpha)
    });
    tally.plain("Model::leg_ik_nearest", tf, || {
        model.leg_ik_nearest(target, alpha)
    });
    let stance = Stance {
        hip_height: reach * g.field(0.3, 1.05),
        half_stance: reach * g.field(0.0, 0.3),
        alpha: g.field(-0.5, 0.5),
    };
    tally.checked(
        "Model::standing_state",
        inputs_finite!(&stance, &ground),
        || format!("{:?} {stance:?} {ground:?}", model.params()),
        || model.standing_state(&stance, &ground),
    );

    // Contact: the law on its own (never a panic; a NaN height is never "no contact").
    let gf = || format!("{ground:?} {feet:?}");
    tally.plain("GroundContact::depth", gf, || ground.depth(&feet[0]));
    tally.plain("GroundContact::force", gf, || ground.force(&feet[0]));
    tally.plain("GroundContact::foot_forces", gf, || {
        ground.foot_forces(&feet)
    });
    tally.plain("GroundContact::spring_energy", gf, || {
        ground.spring_energy(&feet)
    });
    let nan_foot = Point {
        pos: Vec2::new(feet[1].pos.x, f32::NAN),
        vel: feet[1].vel,
    };
    if let Ok(d) = catch_unwind(|| ground.depth(&nan_foot)) {
        if !d.is_nan() {
            tally.flag(
                "GroundContact::depth",
                false,
                format!("depth of a NaN height = {d}"),
            );
        }
    }

    // Contact through the model.
    let ground_opt = if g.rng.random_bool(0.8) {
        Some(&ground)
    } else {
        None
    };
    let gin = |inputs: bool| match ground_opt {
        Some(gr) => inputs && inputs_finite!(gr),
        None => inputs,
    };
    tally.checked(
        "Model::accelerations",
        gin(inputs_finite!(&s, &m)),
        || format!("{ground_opt:?} {s:?} {m:?}"),
        || model.accelerations(ground_opt, &s, &m),
    );
    tally.checked(
        "Model::torso_impulse",
        inputs_finite!(&s, &impulse),
        || format!("{s:?} {impulse:?}"),
        || model.torso_impulse(&s, impulse),
    );
    tally.checked(
        "Model::held_friction_forces",
        inputs_finite!(&ground, &t, &s, &tangential),
        || format!("{ground:?} {t:?} {s:?} {tangential:?}"),
        || model.held_friction_forces(&ground, &t, &s, tangential),
    );
    tally.checked(
        "Model::implicit_friction",
        inputs_finite!(&ground, &t, &s, &m, &dt),
        || format!("{ground:?} {t:?} {s:?} {m:?} dt {dt:e}"),
        || model.implicit_friction(&ground, &t, &s, &m, dt),
    );
    // A valid step's range reaches beyond the random one: zero, negative, huge.
    let dt_step = if g.rng.random_bool(0.1) {
        g.hostile()
    } else {
        dt
    };
    for (name, integ) in [
        (
            "Integrator::SemiImplicitEuler.step",
            Integrator::SemiImplicitEuler,
        ),
        ("Integrator::Rk4.step", Integrator::Rk4),
        (
            "Integrator::Rk4ImplicitFriction.step",
            Integrator::Rk4ImplicitFriction,
        ),
    ] {
        tally.checked(
            name,
            gin(inputs_finite!(&s, &m, &dt_step)),
            || format!("{ground_opt:?} {s:?} {m:?} dt {dt_step:e}"),
            || integ.step(&model, ground_opt, &s, &m, dt_step),
        );
    }

    // Whole-body contact: plain building blocks (only a panic is a problem) and the
    // checked dynamics and step.
    let extra = g.coords(-1e4, 1e4);
    let force = Vec2::new(g.field(-1e4, 1e4), g.field(-1e4, 1e4));
    for point in BodyPoint::ALL {
        tally.plain(
            "Model::body_point_jacobian",
            || format!("{t:?} {point:?}"),
            || {
                let j = model.body_point_jacobian(&t, point);
                let mut q = [0.0; 7];
                j.add_generalized_force(force, &mut q);
                (j.velocity(&s.qd), q)
            },
        );
        tally.plain(
            "Model::body_point",
            || format!("{t:?} {s:?} {point:?}"),
            || model.body_point(&t, &s, point),
        );
    }
    tally.plain(
        "Model::body_contact",
        || format!("{ground:?} {t:?} {s:?}"),
        || model.body_contact(&ground, &t, &s),
    );
    tally.checked(
        "Model::forward_dynamics_generalized",
        inputs_finite!(&t, &s.qd, &m, &f, &extra),
        || format!("{t:?} {s:?} {m:?} {f:?} {extra:?}"),
        || model.forward_dynamics_generalized(&t, &s.qd, &m, &f, &extra),
    );
    tally.checked(
        "Model::step_with_body_contact",
        inputs_finite!(&ground, &s, &m, &dt_step),
        || format!("{ground:?} {s:?} {m:?} dt {dt_step:e}"),
        || model.step_with_body_contact(&ground, &s, &m, dt_step),
    );
    // The campaign's terms `t` need not be those of `s.q` (hostile terms): finite ones
    // give a checked result, never a panic or a non-finite `Ok`.
    tally.checked(
        "Model::step_with_body_contact_trig",
        inputs_finite!(&ground, &t, &s, &m, &dt_step),
        || format!("{ground:?} {t:?} {s:?} {m:?} dt {dt_step:e}"),
        || model.step_with_body_contact_trig(&ground, &t, &s, &m, dt_step),
    );
}

/// The campaign for `n` inputs from `seed`; panics are caught, their messages kept.
fn campaign(label: &str, seed: u64, n: u64) {
    std::panic::set_hook(Box::new(|info| {
        LAST_PANIC.set(info.to_string());
    }));
    let rabbit = Model::new(Params::RABBIT).unwrap();
    let mut g = Gen::new(seed);
    let mut tally = Tally::default();
    for _ in 0..n {
        one_input(&mut g, &mut tally, &rabbit);
    }
    let _ = std::panic::take_hook();
    tally.report_and_check(label);
    // Both outcomes were exercised, or the campaign tested nothing.
    let t = tally.totals();
    assert!(
        t.errors > t.calls / 50 && t.errors < t.calls / 2,
        "{} errors",
        t.errors
    );
}

#[test]
fn seeded_campaign_fast() {
    campaign("campaign (seed 1)", 1, 20_000);
}

/// About a minute: `cargo test -p biped-model --all-features --test campaign --
/// --ignored --nocapture` (the test profile is optimised).
#[test]
#[ignore]
fn seeded_campaign_long() {
    for seed in 100..104 {
        campaign(&format!("campaign (seed {seed})"), seed, 1_000_000);
    }
}
