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

/// A small deterministic generator for the states below (xorshift64*), uniform in
/// `[lo, hi)`.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32 / (1u64 << 24) as f32;
        lo + (hi - lo) * u
    }
}

/// States around the planted pose: feet from 5 mm above the ground (no normal force, the
/// early return) to 5 mm deep, every coordinate and rate perturbed.
fn random_states(n: usize) -> Vec<(Model, State)> {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    (0..n)
        .map(|_| {
            let (model, mut s) = planted(rng.uniform(-5e-3, 5e-3));
            for q in s.q.iter_mut().skip(2) {
                *q += rng.uniform(-0.05, 0.05);
            }
            for v in &mut s.qd {
                *v = rng.uniform(-1.0, 1.0);
            }
            (model, s)
        })
        .collect()
}

#[test]
fn the_carried_foot_forces_are_held_friction_forces_bit_for_bit() {
    let ground = GroundContact::DEFAULT;
    let m = JointTorques::from_array([10.0, -5.0, 20.0, -15.0]);
    let (mut touching, mut free) = (0, 0);
    for (model, s) in random_states(400) {
        let t = model.trig_terms(&s.q);
        let f = model
            .implicit_friction(&ground, &t, &s, &m, 0.25e-3)
            .unwrap();
        let held = model
            .held_friction_forces(&ground, &t, &s, f.tangential)
            .unwrap();
        for (a, b) in [
            (f.foot_forces.left, held.left),
            (f.foot_forces.right, held.right),
        ] {
            assert_eq!(a.x.to_bits(), b.x.to_bits(), "{s:?}");
            assert_eq!(a.y.to_bits(), b.y.to_bits(), "{s:?}");
        }
        if held.left.y > 0.0 || held.right.y > 0.0 {
            touching += 1;
        } else {
            free += 1;
        }
    }
    // Both branches were met.
    assert!(
        touching > 50 && free > 50,
        "{touching} touching, {free} free"
    );
}

#[test]
fn the_step_from_given_trig_terms_is_the_step() {
    let ground = GroundContact::DEFAULT;
    let m = JointTorques::from_array([10.0, -5.0, 20.0, -15.0]);
    for (model, s) in random_states(200) {
        let a = model.step_with_body_contact(&ground, &s, &m, 0.25e-3);
        let b =
            model.step_with_body_contact_trig(&ground, &model.trig_terms(&s.q), &s, &m, 0.25e-3);
        assert_eq!(a, b, "{s:?}");
        assert!(a.is_ok(), "{a:?}");
    }
}
