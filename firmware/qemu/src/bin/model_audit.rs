//! Link-time panic audit of the model's public entry points, and a run of them on the
//! Cortex-M4F over ordinary and hostile inputs.
//!
//! Every public function and method of `biped-model` is called, for each trig backend,
//! with inputs read with `read_volatile` from RAM, so the optimiser knows nothing about
//! them: built with the harness's `link-time-no-panic` feature (as `run.sh` does), the
//! image links only if no panic is reachable in any of them. Run under QEMU (built
//! without the feature), it calls them on a table of cases (ordinary states in contact,
//! then NaN, infinities, huge, subnormal, zero and negative values in each input field,
//! and the cases of the hardening issue) and exits 0 only if no `Ok` result held a NaN or
//! an infinity and the ordinary case succeeded everywhere.

#![no_std]
#![no_main]

use core::hint::black_box;
use core::ptr::{addr_of, addr_of_mut, read_volatile, write_volatile};

use biped_model::trig::{Libm, Micromath, Minimax, Trig};
use biped_model::{
    BodyPoint, FootForces, GroundContact, Integrator, JointTorques, Model, ModelError, Params,
    Point, Stance, State, TrigTerms, Vec2,
};
use biped_qemu::exit;
use cortex_m_rt::entry;

/// Everything the entry points take, as one block of f32 (SI units).
#[derive(Clone, Copy)]
#[repr(C)]
struct Inputs {
    /// m0, m1, m2, r0, r1, r2, l1, l2, g.
    params: [f32; 9],
    /// stiffness, damping, friction, slip velocity, ground height.
    ground: [f32; 5],
    q: [f32; 7],
    qd: [f32; 7],
    torques: [f32; 4],
    /// Left x, y, right x, y.
    forces: [f32; 4],
    qdd: [f32; 7],
    dt: f32,
    tangential: [f32; 2],
    impulse: [f32; 2],
    angle: f32,
    /// Leg inverse kinematics target from the hip (m): x, y.
    foot: [f32; 2],
    /// Standing posture: hip height (m), half stance (m), torso angle (rad).
    stance: [f32; 3],
}

/// Number of f32 fields of [`Inputs`].
const FIELDS: usize = 9 + 5 + 7 + 7 + 4 + 4 + 7 + 1 + 2 + 2 + 1 + 2 + 3;

impl Inputs {
    fn fields_mut(&mut self) -> [&mut f32; FIELDS] {
        let Inputs {
            params,
            ground,
            q,
            qd,
            torques,
            forces,
            qdd,
            dt,
            tangential,
            impulse,
            angle,
            foot,
            stance,
        } = self;
        let mut it = params
            .iter_mut()
            .chain(ground.iter_mut())
            .chain(q.iter_mut())
            .chain(qd.iter_mut())
            .chain(torques.iter_mut())
            .chain(forces.iter_mut())
            .chain(qdd.iter_mut())
            .chain(core::iter::once(dt))
            .chain(tangential.iter_mut())
            .chain(impulse.iter_mut())
            .chain(core::iter::once(angle))
            .chain(foot.iter_mut())
            .chain(stance.iter_mut());
        core::array::from_fn(|_| match it.next() {
            Some(v) => v,
            // The chain has exactly FIELDS items; this arm is never taken.
            None => exit(4),
        })
    }
}

/// A standing robot with its feet 1.6 mm in the ground, moving a little: every entry
/// point gives `Ok` here.
const ORDINARY: Inputs = Inputs {
    params: [12.0, 6.8, 3.2, 0.2, 0.163, 0.128, 0.4, 0.4, 9.81],
    ground: [1.0e5, 1500.0, 0.8, 0.01, 0.0],
    q: [0.0, 0.7615, 0.05, 0.59, 0.34, 0.62, 0.75],
    qd: [0.01, -0.02, 0.1, 0.2, -0.1, 0.3, 0.1],
    torques: [10.0, -5.0, 3.0, -8.0],
    forces: [20.0, 300.0, -5.0, 250.0],
    qdd: [0.1, -0.2, 0.5, 1.0, -1.0, 2.0, -0.5],
    dt: 2.5e-4,
    tangential: [10.0, -10.0],
    impulse: [2.0, 0.5],
    angle: 0.7,
    foot: [0.1, -0.7],
    stance: [0.74, 0.12, 0.05],
};

/// The values each field is replaced by in turn.
const HOSTILE: [f32; 12] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MAX,
    -3.0e38,
    1.0e35,
    -1.0e20,
    1.0e10,
    0.0,
    -0.0,
    1.0e-40,
    -1.0,
];

/// The inputs of the current case: written before, read back volatile by the calls.
static mut CASE: Inputs = ORDINARY;

fn read_case() -> Inputs {
    // SAFETY: single-threaded image; CASE is only written between calls.
    unsafe { read_volatile(addr_of!(CASE)) }
}

/// Calls, errors and escapes (`Ok` holding a NaN or an infinity).
#[derive(Default, Clone, Copy)]
struct Tally {
    calls: u32,
    errors: u32,
    escapes: u32,
}

impl Tally {
    /// Counts a checked result whose values `values` yields.
    fn checked<R, const N: usize>(
        &mut self,
        r: Result<R, ModelError>,
        values: impl FnOnce(&R) -> [f32; N],
    ) -> Option<R> {
        self.calls += 1;
        match r {
            Ok(v) => {
                if !values(&v).iter().all(|x| x.is_finite()) {
                    self.escapes += 1;
                }
                Some(black_box(v))
            }
            Err(e) => {
                black_box(e);
                self.errors += 1;
                None
            }
        }
    }

    /// Counts a call returning a plain value (kept alive, not judged).
    fn plain<R>(&mut self, r: R) {
        self.calls += 1;
        black_box(r);
    }
}

fn v2(v: &Vec2) -> [f32; 2] {
    [v.x, v.y]
}

fn forces4(f: &FootForces) -> [f32; 4] {
    [f.left.x, f.left.y, f.right.x, f.right.y]
}

fn state14(s: &State) -> [f32; 14] {
    core::array::from_fn(|i| if i < 7 { s.q[i] } else { s.qd[i - 7] })
}

fn point4(p: &Point) -> [f32; 4] {
    [p.pos.x, p.pos.y, p.vel.x, p.vel.y]
}

/// Every public entry point of the model with backend `T` on the current case.
#[inline(never)]
fn audit<T: Trig>(tally: &mut Tally) {
    let c = read_case();
    let [m0, m1, m2, r0, r1, r2, l1, l2, g] = c.params;
    let params = Params {
        m0,
        m1,
        m2,
        r0,
        r1,
        r2,
        l1,
        l2,
        g,
    };
    let [stiffness, damping, friction, slip_velocity, ground_height] = c.ground;
    let ground = GroundContact {
        stiffness,
        damping,
        friction,
        slip_velocity,
        ground_height,
    };
    let s = State { q: c.q, qd: c.qd };
    let m = JointTorques::from_array(c.torques);
    let f = FootForces {
        left: Vec2::new(c.forces[0], c.forces[1]),
        right: Vec2::new(c.forces[2], c.forces[3]),
    };
    let impulse = Vec2::new(c.impulse[0], c.impulse[1]);

    tally.checked(params.validate(), |_| [0.0]);
    tally.plain(params.total_mass());
    tally.checked(ground.validate(), |_| [0.0]);
    let model = match Model::<T>::with_trig(params) {
        Ok(model) => model,
        Err(e) => {
            tally.checked::<(), 1>(Err(e), |_| [0.0]);
            // The ordinary parameters, as unknown to the optimiser as the rest.
            match Model::<T>::with_trig(Params {
                m0: read_case().params[0].abs().max(12.0).min(12.0),
                ..Params::RABBIT
            }) {
                Ok(model) => model,
                Err(_) => return,
            }
        }
    };
    tally.plain(*model.params());

    // Trigonometry.
    tally.plain(T::sin_cos(c.angle));
    let t = model.trig_terms(&s.q);
    tally.plain(TrigTerms::new::<T>(&s.q));
    tally.plain((t.alpha.plus(t.beta_l), t.alpha.minus(t.gamma_l)));

    // Dynamics.
    tally.checked(model.forward_dynamics(&s, &m, &f), |q| *q);
    tally.checked(model.forward_dynamics_unchecked(&t, &s.qd, &m, &f), |q| *q);
    tally.checked(model.inverse_dynamics(&s, &c.qdd, &f), |r| {
        let [a, b, cc, d] = r.torques.to_array();
        [
            a,
            b,
            cc,
            d,
            r.base_residual[0],
            r.base_residual[1],
            r.base_residual[2],
        ]
    });
    tally.plain(model.rhs(&t, &s.qd, &m, &f));
    let a = model.mass_matrix(&t);
    tally.plain(a.to_dense());
    tally.plain(a.mul_vec(&c.qdd));
    if let Some(ldl) = tally.checked(a.factor(), |l| l.pivots()) {
        tally.plain(ldl.solve(&c.qdd));
    }

    // Kinematics and energy.
    tally.checked(model.kinematics(&s), |k| {
        let pts = [
            k.torso,
            k.hip,
            k.com,
            k.left.thigh,
            k.left.knee,
            k.left.shank,
            k.left.foot,
            k.right.thigh,
            k.right.knee,
            k.right.shank,
            k.right.foot,
        ];
        let mut out = [0.0; 44];
        for (o, p) in out.chunks_exact_mut(4).zip(&pts) {
            o.copy_from_slice(&point4(p));
        }
        out
    });
    tally.plain(model.kinematics_with(&t, &s));
    let feet = model.feet(&t, &s);
    if let Some(e) = tally.checked(model.energy(&s), |e| [e.kinetic, e.potential, e.total()]) {
        tally.plain(e.total());
    }

    // Leg inverse kinematics and standing postures.
    let target = Vec2::new(c.foot[0], c.foot[1]);
    tally.checked(model.leg_ik(target, c.angle), |a| [a.beta, a.gamma]);
    tally.plain(model.leg_ik_nearest(target, c.angle));
    let [hip_height, half_stance, alpha] = c.stance;
    let stance = Stance {
        hip_height,
        half_stance,
        alpha,
    };
    tally.checked(model.standing_state(&stance, &ground), state14);

    // Contact.
    tally.plain(ground.depth(&feet[0]));
    tally.plain(ground.force(&feet[1]));
    tally.plain(ground.foot_forces(&feet));
    tally.plain(ground.spring_energy(&feet));
    for g in [Some(&ground), None] {
        tally.checked(model.accelerations(g, &s, &m), |(q, f)| {
            let f = forces4(f);
            core::array::from_fn::<f32, 11, _>(|i| if i < 7 { q[i] } else { f[i - 7] })
        });
    }
    tally.checked(model.torso_impulse(&s, impulse), state14);
    tally.checked(
        model.held_friction_forces(&ground, &t, &s, c.tangential),
        forces4,
    );
    tally.checked(model.implicit_friction(&ground, &t, &s, &m, c.dt), |r| {
        core::array::from_fn::<f32, 9, _>(|i| if i < 7 { r.qdd[i] } else { r.tangential[i - 7] })
    });

    // Integrators.
    for integ in [
        Integrator::SemiImplicitEuler,
        Integrator::Rk4,
        Integrator::Rk4ImplicitFriction,
    ] {
        for g in [Some(&ground), None] {
            tally.checked(integ.step(&model, g, &s, &m, c.dt), |r| {
                let s = state14(&r.state);
                let f = forces4(&r.foot_forces);
                core::array::from_fn::<f32, 18, _>(|i| if i < 14 { s[i] } else { f[i - 14] })
            });
        }
    }

    // Whole-body contact.
    for point in BodyPoint::ALL {
        let j = model.body_point_jacobian(&t, point);
        let mut q = s.qd;
        j.add_generalized_force(impulse, &mut q);
        tally.plain((j.velocity(&s.qd), q));
        tally.plain(model.body_point(&t, &s, point));
    }
    let body = model.body_contact(&ground, &t, &s);
    tally.plain(body);
    tally.checked(
        model.forward_dynamics_generalized(&t, &s.qd, &m, &f, &body.generalized),
        |q| *q,
    );
    tally.checked(model.step_with_body_contact(&ground, &s, &m, c.dt), |r| {
        let s = state14(&r.state);
        let f = forces4(&r.foot_forces);
        core::array::from_fn::<f32, 18, _>(|i| if i < 14 { s[i] } else { f[i - 14] })
    });

    // Plain data.
    tally.plain(JointTorques::from_array(m.to_array()));
    tally.plain(v2(&(impulse + impulse * 2.0 - impulse)));
}

/// One case for every backend.
fn all_backends(tally: &mut Tally) {
    audit::<Minimax>(tally);
    audit::<Libm>(tally);
    audit::<Micromath>(tally);
    // `Model::new`: the crate's default backend.
    tally.calls += 1;
    match Model::new(Params::RABBIT) {
        Ok(model) => {
            black_box(model);
        }
        Err(_) => tally.errors += 1,
    }
}

fn set_case(case: Inputs) {
    // SAFETY: single-threaded image; nothing reads CASE meanwhile.
    unsafe { write_volatile(addr_of_mut!(CASE), case) };
}

#[entry]
fn main() -> ! {
    // No `biped_qemu::init()`: nothing is timed here, and its calibration check prints,
    // which (semihosting's `RefCell`) is a panic path of its own.
    // The ordinary case: every checked entry point succeeds.
    set_case(ORDINARY);
    let mut ordinary = Tally::default();
    all_backends(&mut ordinary);

    // Each field in turn replaced by each hostile value.
    let mut hostile = Tally::default();
    let mut cases = 0u32;
    for k in 0..FIELDS {
        for v in HOSTILE {
            let mut case = ORDINARY;
            if let Some(field) = case.fields_mut().into_iter().nth(k) {
                *field = v;
            }
            set_case(case);
            all_backends(&mut hostile);
            cases += 1;
        }
    }
    // The cases: frictionless ground with the feet 1e35 m below it; airborne
    // with alpha' = 1e20.
    let mut deep = ORDINARY;
    deep.ground[2] = 0.0;
    deep.q[1] = -1.0e35;
    let mut airborne = ORDINARY;
    airborne.q[1] = 5.0;
    airborne.qd[2] = 1.0e20;
    for case in [deep, airborne] {
        set_case(case);
        all_backends(&mut hostile);
        cases += 1;
    }

    #[cfg(not(feature = "link-time-no-panic"))]
    {
        biped_qemu::hprintln!(
            "model_audit: ordinary case: {} calls, {} errors, {} escapes",
            ordinary.calls,
            ordinary.errors,
            ordinary.escapes
        );
        biped_qemu::hprintln!(
            "model_audit: {} hostile cases x 3 backends: {} calls, {} errors, {} escapes (Ok with NaN or inf), 0 panics",
            cases,
            hostile.calls,
            hostile.errors,
            hostile.escapes
        );
    }
    let _ = cases;
    let ok = ordinary.errors == 0 && ordinary.escapes == 0 && hostile.escapes == 0;
    exit(if ok { 0 } else { 1 })
}
