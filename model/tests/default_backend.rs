//! `Model::new` is the same function in every build: the `libm` and `micromath` features
//! only add backend types, and the default backend stays `Minimax` whichever of them some
//! crate in the build turns on (`cargo test --workspace` and `cargo test -p biped-model
//! --all-features` both run this).

use biped_model::trig::{DefaultTrig, Minimax, Trig};
use biped_model::{idx, Model, Params, State};

#[test]
fn model_new_is_minimax_whatever_the_features() {
    // The annotation is the check at compile time; the comparison below at run time.
    let default: Model<Minimax> = Model::new(Params::RABBIT).expect("valid params");
    let explicit = Model::<Minimax>::with_trig(Params::RABBIT).expect("valid params");
    let mut s = State::default();
    s.q[idx::Y0] = 0.75;
    s.q[idx::ALPHA] = 0.3;
    s.q[idx::GAMMA_L] = 0.4;
    s.q[idx::GAMMA_R] = 0.2;
    s.q[idx::BETA_L] = -0.7;
    let a = default.trig_terms(&s.q);
    let b = explicit.trig_terms(&s.q);
    assert_eq!(a, b);
    for x in [0.1f32, 1.0, -2.5, 1e4, 3.0e7] {
        let (s0, c0) = DefaultTrig::sin_cos(x);
        let (s1, c1) = Minimax::sin_cos(x);
        assert_eq!(
            (s0.to_bits(), c0.to_bits()),
            (s1.to_bits(), c1.to_bits()),
            "x = {x}"
        );
    }
}
