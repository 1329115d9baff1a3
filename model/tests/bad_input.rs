//! Non-finite and extreme inputs: every entry point returns the right error, and never
//! `Ok` with a NaN or an infinity in it.

mod common;

use biped_model::{
    FootForces, GroundContact, InputKind, Integrator, InverseDynamics, JointTorques, Kinematics,
    Model, ModelError, ParamName, Params, Point, State, Step, Vec2,
};

const BAD: [f32; 3] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];

fn model() -> Model {
    Model::new(Params::RABBIT).unwrap()
}

/// A valid, ordinary state: standing-ish, moving.
fn base_state() -> State {
    State {
        q: [0.1, 0.95, 0.1, 0.3, -0.2, 0.4, -0.1],
        qd: [0.3, -0.2, 0.5, 1.0, -1.0, 2.0, -0.5],
    }
}

fn base_torques() -> JointTorques {
    JointTorques::from_array([10.0, -5.0, 3.0, -2.0])
}

fn base_forces() -> FootForces {
    FootForces {
        left: Vec2::new(20.0, 150.0),
        right: Vec2::new(-10.0, 120.0),
    }
}

fn err(kind: InputKind) -> ModelError {
    ModelError::NonFiniteInput(kind)
}

// --- Finiteness of every output type -----------------------------------------------------

fn fin(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}
fn point_fin(p: &Point) -> bool {
    fin(&[p.pos.x, p.pos.y, p.vel.x, p.vel.y])
}
fn state_fin(s: &State) -> bool {
    fin(&s.q) && fin(&s.qd)
}
fn forces_fin(f: &FootForces) -> bool {
    fin(&[f.left.x, f.left.y, f.right.x, f.right.y])
}
fn kin_fin(k: &Kinematics) -> bool {
    [k.torso, k.hip, k.com]
        .iter()
        .chain(
            [k.left, k.right]
                .iter()
                .flat_map(|l| [l.thigh, l.knee, l.shank, l.foot])
                .collect::<Vec<_>>()
                .iter(),
        )
        .all(point_fin)
}
fn id_fin(r: &InverseDynamics) -> bool {
    fin(&r.torques.to_array()) && fin(&r.base_residual)
}
fn step_fin(s: &Step) -> bool {
    state_fin(&s.state) && forces_fin(&s.foot_forces)
}

/// Every state with one field replaced by `v`, with the kind of error that field's
/// non-finiteness should give.
fn states_with(v: f32) -> Vec<(State, InputKind)> {
    let mut out = vec![];
    for i in 0..7 {
        let mut s = base_state();
        s.q[i] = v;
        out.push((s, InputKind::Position));
        let mut s = base_state();
        s.qd[i] = v;
        out.push((s, InputKind::Velocity));
    }
    out
}

fn torques_with(v: f32) -> Vec<JointTorques> {
    (0..4)
        .map(|i| {
            let mut a = base_torques().to_array();
            a[i] = v;
            JointTorques::from_array(a)
        })
        .collect()
}

fn forces_with(v: f32) -> Vec<FootForces> {
    (0..4)
        .map(|i| {
            let mut f = base_forces();
            match i {
                0 => f.left.x = v,
                1 => f.left.y = v,
                2 => f.right.x = v,
                _ => f.right.y = v,
            }
            f
        })
        .collect()
}

fn grounds_with(v: f32) -> Vec<GroundContact> {
    (0..5)
        .map(|i| {
            let mut g = GroundContact::DEFAULT;
            match i {
                0 => g.stiffness = v,
                1 => g.damping = v,
                2 => g.friction = v,
                3 => g.slip_velocity = v,
                _ => g.ground_height = v,
            }
            g
        })
        .collect()
}

const INTEGRATORS: [Integrator; 3] = [
    Integrator::SemiImplicitEuler,
    Integrator::Rk4,
    Integrator::Rk4ImplicitFriction,
];

#[test]
fn non_finite_inputs_are_errors() {
    let m = model();
    let g = GroundContact::DEFAULT;
    let (s0, t0, f0) = (base_state(), base_torques(), base_forces());
    let qdd0 = m.forward_dynamics(&s0, &t0, &f0).unwrap();
    // The base inputs are fine everywhere.
    assert!(m.inverse_dynamics(&s0, &qdd0, &f0).is_ok());
    assert!(m.kinematics(&s0).is_ok() && m.energy(&s0).is_ok());
    assert!(m.torso_impulse(&s0, Vec2::new(1.0, 2.0)).is_ok());
    for integ in INTEGRATORS {
        assert!(integ.step(&m, Some(&g), &s0, &t0, 1e-3).is_ok());
        assert!(integ.step(&m, None, &s0, &t0, 1e-3).is_ok());
    }

    for v in BAD {
        for (s, kind) in states_with(v) {
            let e = Some(err(kind));
            assert_eq!(m.forward_dynamics(&s, &t0, &f0).err(), e, "{v} {kind:?}");
            assert_eq!(m.inverse_dynamics(&s, &qdd0, &f0).err(), e);
            assert_eq!(m.kinematics(&s).err(), e);
            assert_eq!(m.energy(&s).err(), e);
            assert_eq!(m.torso_impulse(&s, Vec2::new(1.0, 0.0)).err(), e);
            for integ in INTEGRATORS {
                assert_eq!(integ.step(&m, Some(&g), &s, &t0, 1e-3).err(), e);
                assert_eq!(integ.step(&m, None, &s, &t0, 1e-3).err(), e);
            }
        }
        for t in torques_with(v) {
            let e = Some(err(InputKind::JointTorque));
            assert_eq!(m.forward_dynamics(&s0, &t, &f0).err(), e, "{t:?}");
            for integ in INTEGRATORS {
                assert_eq!(integ.step(&m, Some(&g), &s0, &t, 1e-3).err(), e);
                assert_eq!(integ.step(&m, None, &s0, &t, 1e-3).err(), e);
            }
        }
        for f in forces_with(v) {
            let e = Some(err(InputKind::FootForce));
            assert_eq!(m.forward_dynamics(&s0, &t0, &f).err(), e, "{f:?}");
            assert_eq!(m.inverse_dynamics(&s0, &qdd0, &f).err(), e);
        }
        for i in 0..7 {
            let mut qdd = qdd0;
            qdd[i] = v;
            assert_eq!(
                m.inverse_dynamics(&s0, &qdd, &f0).err(),
                Some(err(InputKind::Acceleration))
            );
        }
        for integ in INTEGRATORS {
            // dt non-finite...
            assert_eq!(
                integ.step(&m, Some(&g), &s0, &t0, v).err(),
                Some(err(InputKind::Step))
            );
            // ...and contact parameters non-finite.
            for bad in grounds_with(v) {
                assert_eq!(
                    integ.step(&m, Some(&bad), &s0, &t0, 1e-3).err(),
                    Some(err(InputKind::Step)),
                    "{bad:?}"
                );
            }
        }
        // The impulse of torso_impulse is a force-like input: FootForce is its kind.
        for imp in [Vec2::new(v, 0.0), Vec2::new(0.0, v)] {
            assert_eq!(
                m.torso_impulse(&s0, imp).err(),
                Some(err(InputKind::FootForce))
            );
        }
    }
    // dt zero or negative, and contact parameters out of range, are errors too.
    for integ in INTEGRATORS {
        for dt in [0.0, -0.0, -1e-3] {
            assert_eq!(
                integ.step(&m, Some(&g), &s0, &t0, dt).err(),
                Some(err(InputKind::Step))
            );
        }
        for bad in [
            GroundContact {
                stiffness: 0.0,
                ..g
            },
            GroundContact {
                stiffness: -1.0,
                ..g
            },
            GroundContact { damping: -1.0, ..g },
            GroundContact {
                friction: -0.1,
                ..g
            },
            GroundContact {
                slip_velocity: 0.0,
                ..g
            },
            GroundContact {
                slip_velocity: -0.01,
                ..g
            },
        ] {
            assert_eq!(
                integ.step(&m, Some(&bad), &s0, &t0, 1e-3).err(),
                Some(err(InputKind::Step)),
                "{bad:?}"
            );
        }
    }
}

#[test]
fn invalid_params_are_errors() {
    let names = [
        ParamName::M0,
        ParamName::M1,
        ParamName::M2,
        ParamName::R0,
        ParamName::R1,
        ParamName::R2,
        ParamName::L1,
        ParamName::L2,
        ParamName::G,
    ];
    let set = |p: &mut Params, i: usize, v: f32| match i {
        0 => p.m0 = v,
        1 => p.m1 = v,
        2 => p.m2 = v,
        3 => p.r0 = v,
        4 => p.r1 = v,
        5 => p.r2 = v,
        6 => p.l1 = v,
        7 => p.l2 = v,
        _ => p.g = v,
    };
    assert!(Params::RABBIT.validate().is_ok());
    for (i, name) in names.iter().enumerate() {
        for v in [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            -1.0,
            -1e-30,
        ] {
            let mut p = Params::RABBIT;
            set(&mut p, i, v);
            let e = Err(ModelError::InvalidParameter(*name));
            assert_eq!(p.validate(), e, "{name:?} = {v}");
            assert_eq!(Model::new(p).map(|_| ()), e);
            assert_eq!(
                Model::<biped_model::trig::Minimax>::with_trig(p).map(|_| ()),
                e
            );
        }
    }
    // Centres of mass beyond the segment's end.
    let p = Params {
        r1: Params::RABBIT.l1 * 1.001,
        ..Params::RABBIT
    };
    assert_eq!(
        Model::new(p).map(|_| ()),
        Err(ModelError::InvalidParameter(ParamName::R1))
    );
    let p = Params {
        r2: Params::RABBIT.l2 * 1.001,
        ..Params::RABBIT
    };
    assert_eq!(
        Model::new(p).map(|_| ()),
        Err(ModelError::InvalidParameter(ParamName::R2))
    );
    // Shrinking the segment below its centre of mass is the same error.
    let p = Params {
        l1: Params::RABBIT.r1 * 0.5,
        ..Params::RABBIT
    };
    assert_eq!(
        Model::new(p).map(|_| ()),
        Err(ModelError::InvalidParameter(ParamName::R1))
    );
    // The boundary r = l is valid.
    let p = Params {
        r1: Params::RABBIT.l1,
        r2: Params::RABBIT.l2,
        ..Params::RABBIT
    };
    assert!(Model::new(p).is_ok());
}

const HUGE: [f32; 8] = [1e10, -1e10, 1e20, -1e20, 1e30, -1e30, f32::MAX, f32::MIN];

/// Huge but finite values in any field of any input give either an error or a finite
/// result: never `Ok` with a NaN or an infinity.
#[test]
fn huge_finite_inputs_never_give_non_finite_ok() {
    let m = model();
    let g = GroundContact::DEFAULT;
    let (s0, t0, f0) = (base_state(), base_torques(), base_forces());
    let qdd0 = m.forward_dynamics(&s0, &t0, &f0).unwrap();
    let mut failures = vec![];
    let mut check = |what: String, ok: Option<bool>| {
        if ok == Some(false) {
            failures.push(what);
        }
    };
    for v in HUGE {
        let mut states: Vec<State> = states_with(v).into_iter().map(|(s, _)| s).collect();
        states.push(State {
            q: [v; 7],
            qd: [v; 7],
        });
        for s in &states {
            check(
                format!("forward_dynamics {s:?}"),
                m.forward_dynamics(s, &t0, &f0).ok().map(|r| fin(&r)),
            );
            check(
                format!("inverse_dynamics {s:?}"),
                m.inverse_dynamics(s, &qdd0, &f0).ok().map(|r| id_fin(&r)),
            );
            check(
                format!("kinematics {s:?}"),
                m.kinematics(s).ok().map(|k| kin_fin(&k)),
            );
            check(
                format!("energy {s:?}"),
                m.energy(s)
                    .ok()
                    .map(|e| fin(&[e.kinetic, e.potential, e.total()])),
            );
            check(
                format!("torso_impulse {s:?}"),
                m.torso_impulse(s, Vec2::new(1.0, 1.0))
                    .ok()
                    .map(|r| state_fin(&r)),
            );
            for integ in INTEGRATORS {
                check(
                    format!("{integ:?} {s:?}"),
                    integ
                        .step(&m, Some(&g), s, &t0, 1e-3)
                        .ok()
                        .map(|r| step_fin(&r)),
                );
                check(
                    format!("{integ:?} no ground {s:?}"),
                    integ
                        .step(&m, None, s, &t0, 1e-3)
                        .ok()
                        .map(|r| step_fin(&r)),
                );
            }
        }
        let mut torques = torques_with(v);
        torques.push(JointTorques::from_array([v; 4]));
        for t in &torques {
            check(
                format!("forward_dynamics {t:?}"),
                m.forward_dynamics(&s0, t, &f0).ok().map(|r| fin(&r)),
            );
            for integ in INTEGRATORS {
                check(
                    format!("{integ:?} {t:?}"),
                    integ
                        .step(&m, Some(&g), &s0, t, 1e-3)
                        .ok()
                        .map(|r| step_fin(&r)),
                );
            }
        }
        let mut forces = forces_with(v);
        forces.push(FootForces {
            left: Vec2::new(v, v),
            right: Vec2::new(v, v),
        });
        for f in &forces {
            check(
                format!("forward_dynamics {f:?}"),
                m.forward_dynamics(&s0, &t0, f).ok().map(|r| fin(&r)),
            );
            check(
                format!("inverse_dynamics {f:?}"),
                m.inverse_dynamics(&s0, &qdd0, f).ok().map(|r| id_fin(&r)),
            );
        }
        check(
            format!("inverse_dynamics qdd {v}"),
            m.inverse_dynamics(&s0, &[v; 7], &f0)
                .ok()
                .map(|r| id_fin(&r)),
        );
        check(
            format!("torso_impulse {v}"),
            m.torso_impulse(&s0, Vec2::new(v, v))
                .ok()
                .map(|r| state_fin(&r)),
        );
        for integ in INTEGRATORS {
            if v > 0.0 {
                check(
                    format!("{integ:?} dt {v}"),
                    integ
                        .step(&m, Some(&g), &s0, &t0, v)
                        .ok()
                        .map(|r| step_fin(&r)),
                );
            }
            for bad in grounds_with(v) {
                check(
                    format!("{integ:?} {bad:?}"),
                    integ
                        .step(&m, Some(&bad), &s0, &t0, 1e-3)
                        .ok()
                        .map(|r| step_fin(&r)),
                );
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} cases returned Ok with non-finite values:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

// --- The holes of the hardening issue, one test each ---------------------------------------

/// A bent-knee pose at rest with the feet `depth` below the ground (m).
fn planted(depth: f32) -> State {
    let m = model();
    let mut s = State::default();
    s.q[biped_model::idx::BETA_L] = 0.4;
    s.q[biped_model::idx::BETA_R] = 0.4;
    s.q[biped_model::idx::GAMMA_L] = 0.8;
    s.q[biped_model::idx::GAMMA_R] = 0.8;
    let k = m.kinematics(&s).unwrap();
    s.q[biped_model::idx::Y0] = -k.left.foot.pos.y.min(k.right.foot.pos.y) - depth;
    s
}

/// Runs `f`, turning a panic into a test failure that names `what`.
fn no_panic<R>(what: &str, f: impl FnOnce() -> R) -> R {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(_) => panic!("{what} panicked"),
    }
}

/// `friction = 0` passes `validate()`; with the feet 1e35 m below the ground the normal
/// force overflows and the Coulomb limit `0 * inf` is NaN, which `f32::clamp` panicked on.
#[test]
fn implicit_friction_step_with_frictionless_ground_and_deep_feet_is_an_error() {
    let m = model();
    let ground = GroundContact {
        friction: 0.0,
        ..GroundContact::DEFAULT
    };
    assert!(ground.validate().is_ok());
    let s = planted(1e35);
    for dt in [0.25e-3, 1e-3] {
        let r = no_panic("Rk4ImplicitFriction.step", || {
            Integrator::Rk4ImplicitFriction.step(&m, Some(&ground), &s, &JointTorques::ZERO, dt)
        });
        assert_eq!(r.err(), Some(ModelError::NonFiniteResult));
    }
    let t = m.trig_terms(&s.q);
    let r = no_panic("implicit_friction", || {
        m.implicit_friction(&ground, &t, &s, &JointTorques::ZERO, 1e-3)
    });
    assert_eq!(r.err(), Some(ModelError::NonFiniteResult));
    let r = no_panic("held_friction_forces", || {
        m.held_friction_forces(&ground, &t, &s, [1.0, -1.0])
    });
    assert_eq!(r.err(), Some(ModelError::NonFiniteResult));
}

/// A negative or infinite friction coefficient made the Coulomb limits an empty or NaN
/// interval for `f32::clamp`: both friction functions validate the ground they are given.
#[test]
fn friction_functions_reject_invalid_friction_without_panicking() {
    let m = model();
    let s = planted(2e-3);
    let t = m.trig_terms(&s.q);
    for friction in [
        -0.5,
        -f32::MIN_POSITIVE,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
    ] {
        let ground = GroundContact {
            friction,
            ..GroundContact::DEFAULT
        };
        let e = Some(err(InputKind::Step));
        let r = no_panic("held_friction_forces", || {
            m.held_friction_forces(&ground, &t, &s, [5.0, -5.0])
        });
        assert_eq!(r.err(), e, "friction {friction}");
        let r = no_panic("implicit_friction", || {
            m.implicit_friction(&ground, &t, &s, &JointTorques::ZERO, 1e-3)
        });
        assert_eq!(r.err(), e, "friction {friction}");
    }
    // Valid ground, but the other inputs non-finite or out of range.
    let g = GroundContact::DEFAULT;
    assert!(m.held_friction_forces(&g, &t, &s, [5.0, -5.0]).is_ok());
    for v in BAD {
        assert_eq!(
            m.held_friction_forces(&g, &t, &s, [v, 0.0]).err(),
            Some(err(InputKind::FootForce))
        );
    }
    for h in [0.0, -1e-3, f32::NAN, f32::INFINITY] {
        assert_eq!(
            m.implicit_friction(&g, &t, &s, &JointTorques::ZERO, h)
                .err(),
            Some(err(InputKind::Step)),
            "h = {h}"
        );
    }
    for (bad, kind) in states_with(f32::NAN) {
        assert_eq!(
            m.implicit_friction(&g, &t, &bad, &JointTorques::ZERO, 1e-3)
                .err(),
            Some(err(kind))
        );
        assert_eq!(
            m.held_friction_forces(&g, &t, &bad, [0.0, 0.0]).err(),
            Some(err(kind))
        );
    }
}

/// Airborne with `alpha' = 1e20`: the centripetal terms overflow and `q''` is NaN, which
/// `implicit_friction` returned as `Ok` (no foot in contact, so no test was made).
#[test]
fn implicit_friction_airborne_with_huge_rate_is_an_error() {
    let m = model();
    let mut s = planted(-0.5);
    s.qd[biped_model::idx::ALPHA] = 1e20;
    let t = m.trig_terms(&s.q);
    let r = m.implicit_friction(&GroundContact::DEFAULT, &t, &s, &JointTorques::ZERO, 1e-3);
    assert_eq!(r.err(), Some(ModelError::NonFiniteResult), "{r:?}");
}

/// `accelerations` did not look at its state: a NaN x0 or y0 (which enter neither `A`
/// nor `b`) gave `Ok`, and a NaN foot height gave a NaN depth that compared as "no
/// contact".
#[test]
fn accelerations_reject_non_finite_states() {
    let m = model();
    let g = GroundContact::DEFAULT;
    for v in BAD {
        for (s, kind) in states_with(v) {
            for ground in [Some(&g), None] {
                assert_eq!(
                    m.accelerations(ground, &s, &base_torques()).err(),
                    Some(err(kind)),
                    "{s:?}"
                );
            }
        }
        for t in torques_with(v) {
            assert_eq!(
                m.accelerations(Some(&g), &base_state(), &t).err(),
                Some(err(InputKind::JointTorque))
            );
        }
        for bad in grounds_with(v) {
            assert_eq!(
                m.accelerations(Some(&bad), &base_state(), &base_torques())
                    .err(),
                Some(err(InputKind::Step)),
                "{bad:?}"
            );
        }
    }
}

/// A NaN height is not "above the ground": the depth and the force stay NaN, so that the
/// checked entry points see it.
#[test]
fn contact_of_a_nan_point_is_nan_not_no_contact() {
    let g = GroundContact::DEFAULT;
    let p = Point {
        pos: Vec2::new(0.0, f32::NAN),
        vel: Vec2::ZERO,
    };
    assert!(g.depth(&p).is_nan());
    let f = g.force(&p);
    assert!(f.y.is_nan(), "{f:?}");
    assert!(g.spring_energy(&[p, p]).is_nan());
    // In contact, a NaN velocity reaches the force too.
    let p = Point {
        pos: Vec2::new(0.0, -1e-3),
        vel: Vec2::new(f32::NAN, 0.0),
    };
    assert!(g.force(&p).x.is_nan());
    let p = Point {
        pos: Vec2::new(0.0, -1e-3),
        vel: Vec2::new(0.0, f32::NAN),
    };
    assert!(g.force(&p).y.is_nan());
}

// --- Holes found by the audit of every public function -------------------------------------

/// A parameter finite and positive but so large that the model's products of parameters
/// overflowed (m0 = 3e38 made `A[x][x]` 3.4e38 and its pivot's inverse subnormal) was
/// accepted.
#[test]
fn parameters_above_the_maximum_are_errors() {
    for v in [Params::MAX_VALUE * 1.01, 1e20, 3e38, f32::MAX] {
        let p = Params {
            m0: v,
            ..Params::RABBIT
        };
        assert_eq!(
            p.validate(),
            Err(ModelError::InvalidParameter(ParamName::M0))
        );
        let p = Params {
            l2: v,
            r2: v,
            ..Params::RABBIT
        };
        assert_eq!(
            Model::new(p).map(|_| ()),
            Err(ModelError::InvalidParameter(ParamName::R2))
        );
    }
    let p = Params {
        m0: Params::MAX_VALUE,
        l1: Params::MAX_VALUE,
        ..Params::RABBIT
    };
    assert!(Model::new(p).is_ok());
}

/// An infinite diagonal entry gave the pivot +inf with the inverse 0, which passed as
/// positive with a finite inverse: `Ok` with `pivots()` infinite.
#[test]
fn factor_of_a_matrix_with_an_infinite_entry_is_an_error() {
    let m = model();
    let a = m.mass_matrix(&m.trig_terms(&base_state().q));
    assert!(a.factor().is_ok());
    for v in [f32::INFINITY, f32::NAN, f32::MAX] {
        for k in 0..4 {
            let mut bad = a;
            match k {
                0 => bad.a_a = v,
                1 => bad.xx = v,
                2 => bad.gg = v,
                _ => bad.bl_bl = v,
            }
            let r = bad.factor();
            assert!(
                matches!(r, Err(ModelError::NotPositiveDefinite(_))),
                "{k} = {v}: {:?}",
                r.map(|l| l.pivots())
            );
        }
    }
}

/// `forward_dynamics_unchecked` ignored the inputs that do not reach `q''` (the torso
/// rates x0', y0' and the trig terms the dynamics do not use), so a NaN there gave `Ok`.
#[test]
fn forward_dynamics_unchecked_rejects_non_finite_inputs() {
    let m = model();
    let s = base_state();
    let t = m.trig_terms(&s.q);
    assert!(m
        .forward_dynamics_unchecked(&t, &s.qd, &base_torques(), &base_forces())
        .is_ok());
    for v in BAD {
        for i in [biped_model::idx::X0, biped_model::idx::Y0] {
            let mut qd = s.qd;
            qd[i] = v;
            assert_eq!(
                m.forward_dynamics_unchecked(&t, &qd, &base_torques(), &base_forces())
                    .err(),
                Some(err(InputKind::Velocity))
            );
        }
        let mut bad = t;
        bad.beta_l.sin = v;
        assert_eq!(
            m.forward_dynamics_unchecked(&bad, &s.qd, &base_torques(), &base_forces())
                .err(),
            Some(err(InputKind::Position))
        );
    }
}

/// micromath's reduction saturates: `sin_cos(1e12)` left [-1, 1] and huge arguments gave
/// infinities.
#[cfg(feature = "micromath")]
#[test]
fn micromath_backend_stays_in_range_for_huge_arguments() {
    use biped_model::trig::{Micromath, Minimax, Trig};
    for x in [
        8192.0f32,
        -1e5,
        3e9,
        1e12,
        -7.7e15,
        1e30,
        f32::MAX,
        f32::MIN,
    ] {
        let (s, c) = Micromath::sin_cos(x);
        let (es, ec) = Minimax::sin_cos(x);
        assert!(
            (s - es).abs() <= 2e-3 && (c - ec).abs() <= 2e-3,
            "sin_cos({x:e}) = ({s}, {c}), expected ({es}, {ec})"
        );
    }
    for x in BAD {
        let (s, c) = Micromath::sin_cos(x);
        assert!(s.is_nan() && c.is_nan());
    }
}
