//! Energy behaviour of the integrators: conservation in free flight, and no energy gain
//! on a damped ground.
//!
//! `cargo test -p biped-model --test energy -- --nocapture` prints the measured drifts.

mod common;

use biped_model::{idx, Energy, GroundContact, Integrator, JointTorques, Model, ModelError, State};

const FREE_DT: f32 = 1e-3;
const FREE_STEPS: usize = 2000; // 2 s

/// A tumbling, briskly moving robot in the air. The centre of mass is thrown upward at
/// `g * 1 s`, so it rises 4.9 m and is back at its start height at t = 2 s.
fn brisk_flight_state(model: &Model) -> State {
    let mut s = State {
        q: [0.0, 1.0, 0.2, 0.4, -0.3, 0.6, -0.5],
        qd: [0.5, 0.0, 2.0, 6.0, -5.0, 8.0, -7.0],
    };
    let com_vy = model.kinematics(&s).unwrap().com.vel.y;
    s.qd[idx::Y0] += model.params().g - com_vy; // d(com)/d(y0) = 1
    s
}

/// Kinetic energy of the motion relative to the centre of mass, which free flight in
/// uniform gravity conserves on its own.
fn internal_kinetic(model: &Model, s: &State) -> f32 {
    let v = model.kinematics(s).unwrap().com.vel;
    let e = model.energy(s).unwrap().kinetic;
    e - 0.5 * model.params().total_mass() * (v.x * v.x + v.y * v.y)
}

struct Drift {
    /// max |E(t) - E(0)| / KE(0).
    total: f32,
    /// max |E_int(t) - E_int(0)| / E_int(0).
    internal: f32,
    /// max |E(t) - E(0)| (J).
    total_abs: f32,
}

fn free_flight_drift(integrator: Integrator) -> Drift {
    let model = Model::new(biped_model::Params::RABBIT).unwrap();
    let mut s = brisk_flight_state(&model);
    let e0: Energy = model.energy(&s).unwrap();
    let ei0 = internal_kinetic(&model, &s);
    let (mut d_tot, mut d_int): (f32, f32) = (0.0, 0.0);
    for _ in 0..FREE_STEPS {
        s = integrator
            .step(&model, None, &s, &JointTorques::ZERO, FREE_DT)
            .unwrap()
            .state;
        d_tot = d_tot.max((model.energy(&s).unwrap().total() - e0.total()).abs());
        d_int = d_int.max((internal_kinetic(&model, &s) - ei0).abs());
    }
    // The centre of mass is back near its start height (a sanity check of the flight).
    let com_y = model.kinematics(&s).unwrap().com.pos.y;
    let com_y0 = model
        .kinematics(&brisk_flight_state(&model))
        .unwrap()
        .com
        .pos
        .y;
    assert!((com_y - com_y0).abs() < 0.05, "com {com_y} vs {com_y0}");
    println!(
        "free flight {integrator:?}, dt = 1 ms, 2 s: KE(0) = {:.1} J (internal {:.1} J); \
         total-energy drift {:.3e} J = {:.2e} of KE(0); internal-KE drift {:.2e} relative",
        e0.kinetic,
        ei0,
        d_tot,
        d_tot / e0.kinetic,
        d_int / ei0
    );
    Drift {
        total: d_tot / e0.kinetic,
        internal: d_int / ei0,
        total_abs: d_tot,
    }
}

/// RK4 conserves energy up to f32 rounding over 2 s of brisk free flight.
/// Measured (libm and minimax): total-energy drift up to 1.5e-6 of KE(0) (2.3e-3 J of
/// 1560 J), internal (centre-of-mass frame) kinetic energy drift up to 2.4e-5 relative (of
/// 20 J). Asserted with ~3x margin: 5e-6 and 7.5e-5.
#[test]
fn free_flight_rk4_conserves_energy() {
    let d = free_flight_drift(Integrator::Rk4);
    assert!(d.total <= 5e-6, "total drift {:e}", d.total);
    assert!(d.internal <= 7.5e-5, "internal drift {:e}", d.internal);
    assert!(d.total_abs.is_finite());
}

/// Semi-implicit Euler is first order: its energy error oscillates with amplitude O(dt)
/// rather than drifting. Measured: 3.4e-3 of KE(0) (5.3 J), internal 3.1e-2. Asserted
/// with ~3x margin: 1e-2 and 0.1.
#[test]
fn free_flight_semi_implicit_euler_energy_bounded() {
    let d = free_flight_drift(Integrator::SemiImplicitEuler);
    assert!(d.total <= 1e-2, "total drift {:e}", d.total);
    assert!(d.internal <= 0.1, "internal drift {:e}", d.internal);
}

// ---------------------------------------------------------------------------------------
// Contact.

const CONTACT_DT: f32 = 2.5e-4;
const CONTACT_STEPS: usize = 6000; // 1.5 s

/// Total mechanical energy including the contact springs.
fn energy_with_springs(model: &Model, ground: &GroundContact, s: &State) -> f32 {
    let feet = model.feet(&model.trig_terms(&s.q), s);
    model.energy(s).unwrap().total() + ground.spring_energy(&feet)
}

/// The robot tumbling onto the ground with free joints: rotating, moving forward, joints
/// swinging, feet 0.1 m to 0.3 m above the ground.
fn tumbling_state() -> State {
    State {
        q: [0.0, 1.05, 0.5, 0.8, -0.4, 0.9, 0.2],
        qd: [1.0, -0.5, 3.0, -2.0, 4.0, 1.0, -3.0],
    }
}

/// The energy scale of the contact test: the robot's weight times its standing height
/// (`m g (r0 + l1 + l2)`, 314 J for RABBIT). The per-step tolerance is 1e-5 of it
/// (3.1e-3 J): about 100 ulp of the energy, above the rounding of `energy()` (a few ulp of
/// each of its terms), and two orders of magnitude below the energy one damped step takes
/// out at impact (`c v^2 dt` = 0.4 J at 1 m/s), so any energy the contact injected would
/// show.
fn energy_tolerance(model: &Model) -> f32 {
    let p = model.params();
    1e-5 * p.total_mass() * p.g * (p.r0 + p.l1 + p.l2)
}

/// Runs `stepper` from the tumbling state; returns the largest step-to-step rise of the
/// energy including the springs, the total energy lost, and the number of steps with a
/// foot in contact.
fn max_energy_rise(
    model: &Model,
    ground: &GroundContact,
    steps: usize,
    mut stepper: impl FnMut(&State) -> Result<State, ModelError>,
) -> (f32, f32, usize) {
    let mut s = tumbling_state();
    let e_start = energy_with_springs(model, ground, &s);
    let mut e = e_start;
    let mut rise: f32 = f32::NEG_INFINITY;
    let mut contact_steps = 0;
    for i in 0..steps {
        s = match stepper(&s) {
            Ok(s) => s,
            // Only the anti-damped run may end this way, after its energy has exploded;
            // the others assert their energy loss and contact time, so a failed step
            // there fails them too.
            Err(e) => {
                println!("  stepping stopped at step {i}: {e}");
                break;
            }
        };
        let e1 = energy_with_springs(model, ground, &s);
        rise = rise.max(e1 - e);
        e = e1;
        let feet = model.feet(&model.trig_terms(&s.q), &s);
        if feet.iter().any(|f| ground.depth(f) > 0.0) {
            contact_steps += 1;
        }
    }
    (rise, e_start - e, contact_steps)
}

/// RK4 written out over `Model::accelerations`, so that the contact law can be given
/// parameters `GroundContact::validate` refuses (negative damping), which
/// `Integrator::step` would reject. Checked against `Integrator::Rk4` below.
fn rk4_unchecked(
    model: &Model,
    ground: &GroundContact,
    s: &State,
    dt: f32,
) -> Result<State, ModelError> {
    let m = JointTorques::ZERO;
    // From the building blocks rather than `Model::accelerations`, which refuses the
    // invalid contact laws this is also used with.
    let f = |s: &State| {
        let t = model.trig_terms(&s.q);
        let forces = ground.foot_forces(&model.feet(&t, s));
        model.forward_dynamics_unchecked(&t, &s.qd, &m, &forces)
    };
    let add = |x: &[f32; 7], h: f32, k: &[f32; 7]| -> [f32; 7] {
        core::array::from_fn(|i| x[i] + h * k[i])
    };
    let h2 = 0.5 * dt;
    let a1 = f(s)?;
    let s2 = State {
        q: add(&s.q, h2, &s.qd),
        qd: add(&s.qd, h2, &a1),
    };
    let a2 = f(&s2)?;
    let s3 = State {
        q: add(&s.q, h2, &s2.qd),
        qd: add(&s.qd, h2, &a2),
    };
    let a3 = f(&s3)?;
    let s4 = State {
        q: add(&s.q, dt, &s3.qd),
        qd: add(&s.qd, dt, &a3),
    };
    let a4 = f(&s4)?;
    let h6 = dt / 6.0;
    Ok(State {
        q: core::array::from_fn(|i| {
            s.q[i] + h6 * (s.qd[i] + 2.0 * (s2.qd[i] + s3.qd[i]) + s4.qd[i])
        }),
        qd: core::array::from_fn(|i| s.qd[i] + h6 * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i])),
    })
}

/// A damped, frictionless ground: the normal spring-damper with its no-pull clamp.
fn frictionless() -> GroundContact {
    GroundContact {
        friction: 0.0,
        ..GroundContact::DEFAULT
    }
}

/// On a damped ground with free joints the energy including the springs never rises from
/// one RK4 step (0.25 ms) to the next beyond the tolerance.
///
/// The ground is frictionless here: with `GroundContact::DEFAULT`'s friction, explicit RK4
/// at 0.25 ms does gain energy (measured: up to 0.15 J to 0.4 J in a step, 150 to 200
/// steps above the tolerance), because the regularised friction is a viscous damper of
/// `mu Fn / v_slip` (about 1e5 N s/m at impact) on a foot whose effective horizontal mass
/// with free joints is a fraction of a kilogram: `lambda dt` is far beyond RK4's stability
/// limit of 2.8, and the foot's tangential velocity chatters, bounded only by the clamp
/// at `mu Fn`. That is a property of the discretisation, not of the contact law, which
/// dissipates: the rise shrinks with `dt` (see the next test). Measured here, without
/// friction: largest rise 1.5e-4 J (f32 rounding) against a tolerance of 3.1e-3 J.
#[test]
fn contact_never_gains_energy() {
    let model = Model::new(biped_model::Params::RABBIT).unwrap();
    let ground = frictionless();
    let tol = energy_tolerance(&model);
    let (rise, lost, contact) = max_energy_rise(&model, &ground, CONTACT_STEPS, |s| {
        Integrator::Rk4
            .step(&model, Some(&ground), s, &JointTorques::ZERO, CONTACT_DT)
            .map(|st| st.state)
    });
    println!(
        "contact (frictionless), RK4, dt = 0.25 ms, 1.5 s: largest step-to-step energy rise \
         {rise:.2e} J (tolerance {tol:.2e} J); dissipated {lost:.1} J; {contact} steps in contact"
    );
    assert!(contact > 1000, "the feet must actually be on the ground");
    assert!(lost > 10.0, "the damper must take energy out");
    assert!(rise <= tol, "energy rose by {rise} J in one step");

    // Semi-implicit Euler: reported only (a first-order symplectic scheme's energy
    // oscillates by O(dt) per step, so a monotonic decrease is not its property).
    let (rise_e, lost_e, _) = max_energy_rise(&model, &ground, CONTACT_STEPS, |s| {
        Integrator::SemiImplicitEuler
            .step(&model, Some(&ground), s, &JointTorques::ZERO, CONTACT_DT)
            .map(|st| st.state)
    });
    println!(
        "contact (frictionless), semi-implicit Euler, dt = 0.25 ms: largest step-to-step \
         energy rise {rise_e:.2e} J; dissipated {lost_e:.1} J"
    );
}

/// With `GroundContact::DEFAULT` (friction on), the same check holds once `dt` resolves
/// the friction's viscous zone: RK4 at 10 us over 0.6 s (the impacts and the sliding).
/// Measured: largest rise 6e-4 J (up to 1.1e-3 J from other tumbling starts) against the
/// 3.1e-3 J tolerance. The figure at 0.25 ms is printed for the record.
#[test]
fn contact_with_friction_never_gains_energy_at_small_dt() {
    let model = Model::new(biped_model::Params::RABBIT).unwrap();
    let ground = GroundContact::DEFAULT;
    let tol = energy_tolerance(&model);
    let stepper = |dt: f32| {
        move |s: &State| {
            Integrator::Rk4
                .step(&model, Some(&ground), s, &JointTorques::ZERO, dt)
                .map(|st| st.state)
        }
    };
    let (rise_big, _, _) = max_energy_rise(&model, &ground, CONTACT_STEPS, stepper(CONTACT_DT));
    let (rise, lost, contact) = max_energy_rise(&model, &ground, 60_000, stepper(1e-5));
    println!(
        "contact (DEFAULT, friction 0.8), RK4: largest step-to-step energy rise {rise_big:.2e} J \
         at dt = 0.25 ms (numerical, see above); {rise:.2e} J at dt = 10 us (tolerance \
         {tol:.2e} J; dissipated {lost:.1} J in 0.6 s)"
    );
    assert!(contact > 10_000, "the feet must actually be on the ground");
    assert!(rise <= tol, "energy rose by {rise} J in one step");
}

/// The check above can fail: with a small negative damping (-100 N s/m, an
/// energy-injecting contact law 1/15 the size of the real damper) the same measurement
/// sees the energy rise by more than the tolerance.
#[test]
fn contact_energy_check_detects_negative_damping() {
    let model = Model::new(biped_model::Params::RABBIT).unwrap();
    let tol = energy_tolerance(&model);
    // The hand-written RK4 is the library's RK4.
    let ground = frictionless();
    let mut s = tumbling_state();
    for _ in 0..3000 {
        let lib = Integrator::Rk4
            .step(&model, Some(&ground), &s, &JointTorques::ZERO, CONTACT_DT)
            .unwrap()
            .state;
        let ours = rk4_unchecked(&model, &ground, &s, CONTACT_DT).unwrap();
        for (a, b) in lib
            .q
            .iter()
            .chain(&lib.qd)
            .zip(ours.q.iter().chain(&ours.qd))
        {
            assert!((a - b).abs() <= 1e-6 * (1.0 + a.abs()), "{a} vs {b}");
        }
        s = lib;
    }
    // Negative damping is refused by the library...
    let bad = GroundContact {
        damping: -100.0,
        ..frictionless()
    };
    assert!(bad.validate().is_err());
    assert!(Integrator::Rk4
        .step(&model, Some(&bad), &s, &JointTorques::ZERO, CONTACT_DT)
        .is_err());
    // ...and the energy check catches it (before the anti-damped bounce blows up).
    let (rise, _, _) = max_energy_rise(&model, &bad, CONTACT_STEPS, |s| {
        rk4_unchecked(&model, &bad, s, CONTACT_DT)
    });
    println!(
        "negative damping: largest step-to-step energy rise {rise:.2e} J (tolerance {tol:.2e} J)"
    );
    assert!(rise > 10.0 * tol, "negative damping went unnoticed: {rise}");
}
