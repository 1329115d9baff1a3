//! `Integrator::Rk4ImplicitFriction` and `Model::implicit_friction`.

use biped_model::{idx, GroundContact, Integrator, JointTorques, Model, Params, State};

/// A bent-knee pose, both legs alike (so both feet are on the same spot), the feet
/// `depth` below the ground.
fn planted(depth: f32) -> (Model, State) {
    let model = Model::new(Params::RABBIT).unwrap();
    let mut s = State::default();
    s.q[idx::BETA_L] = 0.4;
    s.q[idx::BETA_R] = 0.4;
    s.q[idx::GAMMA_L] = 0.8;
    s.q[idx::GAMMA_R] = 0.8;
    let k = model.kinematics(&s).unwrap();
    s.q[idx::Y0] = -k.left.foot.pos.y.min(k.right.foot.pos.y) - depth;
    (model, s)
}

#[test]
fn without_ground_it_is_rk4() {
    let (model, mut s) = planted(0.0);
    s.qd = [0.2, -0.1, 0.5, -1.0, 0.7, 1.5, -0.4];
    let m = JointTorques::from_array([3.0, -2.0, 1.0, 4.0]);
    let a = Integrator::Rk4.step(&model, None, &s, &m, 1e-3).unwrap();
    let b = Integrator::Rk4ImplicitFriction
        .step(&model, None, &s, &m, 1e-3)
        .unwrap();
    assert_eq!(a, b);
}

#[test]
fn a_fast_sliding_foot_gets_the_coulomb_force_against_its_motion() {
    let (model, mut s) = planted(2e-3);
    let ground = GroundContact::DEFAULT;
    // The whole robot sliding forward at 0.5 m/s: far above the slip velocity, so the
    // backward-Euler force saturates at mu Fn, backward.
    s.qd[idx::X0] = 0.5;
    let t = model.trig_terms(&s.q);
    let f = model
        .implicit_friction(&ground, &t, &s, &JointTorques::ZERO, 0.25e-3)
        .unwrap();
    let held = model
        .held_friction_forces(&ground, &t, &s, f.tangential)
        .unwrap();
    for foot in [held.left, held.right] {
        assert!(foot.y > 0.0);
        assert!(
            (foot.x + ground.friction * foot.y).abs() <= 1e-3 * foot.y,
            "{foot:?}"
        );
    }
    // q'' with those forces is what forward dynamics gives with them.
    let direct = model
        .forward_dynamics(&s, &JointTorques::ZERO, &held)
        .unwrap();
    for (a, b) in f.qdd.iter().zip(direct) {
        assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{a} vs {b}");
    }
}

#[test]
fn a_planted_foot_is_held_still_in_one_step() {
    // A foot slipping slowly (below the slip velocity, where the ramp is a stiff damper)
    // is stopped within one 0.25 ms step by the implicit force, where the explicit
    // damper, at the same step, overshoots and reverses the foot's velocity.
    let (model, mut s) = planted(2e-3);
    let ground = GroundContact::DEFAULT;
    s.qd[idx::X0] = 0.004;
    let dt = 0.25e-3;
    let foot_vx = |st: &State| {
        let k = model.kinematics(st).unwrap();
        [k.left.foot.vel.x, k.right.foot.vel.x]
    };
    let implicit = Integrator::Rk4ImplicitFriction
        .step(&model, Some(&ground), &s, &JointTorques::ZERO, dt)
        .unwrap()
        .state;
    let explicit = Integrator::Rk4
        .step(&model, Some(&ground), &s, &JointTorques::ZERO, dt)
        .unwrap()
        .state;
    let (vi, ve) = (foot_vx(&implicit), foot_vx(&explicit));
    println!("foot vx after one step from 4 mm/s: implicit {vi:?}, explicit {ve:?}");
    for v in vi {
        assert!(v.abs() < 1e-3, "implicit {vi:?}");
    }
    assert!(ve.iter().any(|v| v.abs() > 4e-3), "explicit {ve:?}");
}
