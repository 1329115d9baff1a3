//! The batch forward dynamics against the scalar one: every lane bit for bit the same
//! result, or the same error, whatever the other lanes hold, on every instruction-set path
//! this machine runs (the portable one and, on x86-64 with AVX2, the AVX2 one), each
//! called explicitly, and through the run-time dispatch; the scalar routine's own paths
//! against each other the same way.

use biped_model::batch::{FootForceBatch, LaneTrig, StateBatch, TorqueBatch, LANES};
use biped_model::trig::Minimax;
use biped_model::SimdPath;
use biped_model::{
    idx, Coords, FootForces, InputKind, JointTorques, Model, ModelError, Params, State, Vec2,
};

/// Values for the fields: ordinary, huge, zero, tiny, beyond the trig fast path, non-finite.
const SPECIAL: [f32; 14] = [
    0.3,
    -1.7,
    0.0,
    -0.0,
    1e20,
    -3e38,
    f32::MAX,
    1e-40,
    8192.0,
    -2.5e9,
    1.6367173e7,
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
];

/// xorshift32: deterministic, no dependency.
fn next(seed: &mut u32) -> u32 {
    *seed ^= *seed << 13;
    *seed ^= *seed >> 17;
    *seed ^= *seed << 5;
    *seed
}

fn uniform(seed: &mut u32, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * (next(seed) as f32 / u32::MAX as f32)
}

/// One lane's inputs: 22 values, a few of them (`specials` many) from [`SPECIAL`].
fn inputs(seed: &mut u32, specials: usize) -> (State, JointTorques, FootForces) {
    let mut v = [0.0f32; 22];
    for x in v.iter_mut() {
        *x = uniform(seed, -4.0, 4.0);
    }
    for _ in 0..specials {
        let i = next(seed) as usize % v.len();
        v[i] = SPECIAL[next(seed) as usize % SPECIAL.len()];
    }
    let s = State {
        q: v[0..7].try_into().unwrap(),
        qd: v[7..14].try_into().unwrap(),
    };
    let m = JointTorques::from_array(v[14..18].try_into().unwrap());
    let f = FootForces {
        left: Vec2::new(v[18], v[19]),
        right: Vec2::new(v[20], v[21]),
    };
    (s, m, f)
}

/// The paths to check: the portable one, and every other one this machine runs.
fn paths() -> Vec<SimdPath> {
    let mut paths = vec![SimdPath::PORTABLE];
    paths.extend(SimdPath::avx2());
    paths
}

fn same(a: &Result<Coords, ModelError>, b: &Result<Coords, ModelError>) -> bool {
    match (a, b) {
        (Ok(a), Ok(b)) => a.iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits()),
        (a, b) => a == b,
    }
}

/// Runs one batch on every path (and through the dispatch) and checks every lane against
/// the scalar routine; returns how many lanes were errors.
fn check_batch<T: LaneTrig>(
    model: &Model<T>,
    lanes: &[(State, JointTorques, FootForces); LANES],
) -> usize {
    let (s, m, f) = (
        StateBatch::from_states(&lanes.map(|l| l.0)),
        TorqueBatch::from_torques(&lanes.map(|l| l.1)),
        FootForceBatch::from_forces(&lanes.map(|l| l.2)),
    );
    let dispatched = model.forward_dynamics_batch(&s, &m, &f);
    let mut errors = 0;
    for path in paths() {
        let out = model.forward_dynamics_batch_on(path, &s, &m, &f);
        // Every path, and the dispatch, the same bits (also the zeros of error lanes).
        assert_eq!(
            out.qdd.map(|c| c.map(f32::to_bits)),
            dispatched.qdd.map(|c| c.map(f32::to_bits)),
            "{}",
            path.name()
        );
        assert_eq!(out.status, dispatched.status, "{}", path.name());
        let results = out.results();
        errors = 0;
        for (i, ((s, m, f), batch)) in lanes.iter().zip(&results).enumerate() {
            // The scalar routine's portable instance is the reference; its other
            // instances and its dispatch give the same.
            let scalar = model.forward_dynamics_on(SimdPath::PORTABLE, s, m, f);
            assert!(same(&model.forward_dynamics(s, m, f), &scalar), "{s:?}");
            assert!(
                same(&model.forward_dynamics_on(path, s, m, f), &scalar),
                "scalar on {}: {s:?} {m:?} {f:?}",
                path.name()
            );
            assert!(
                same(batch, &scalar),
                "{} lane {i}: {s:?} {m:?} {f:?}: batch {batch:?}, scalar {scalar:?}",
                path.name()
            );
            assert!(same(&out.lane(i).unwrap(), &scalar));
            // Never a NaN in the output, also in the error lanes.
            assert!(
                out.qdd.iter().all(|c| c[i].is_finite()),
                "{} lane {i}: {out:?}",
                path.name()
            );
            errors += usize::from(batch.is_err());
        }
        assert!(out.lane(LANES).is_none());
    }
    errors
}

/// The CPU test without `std` agrees with `std`'s, and the dispatch takes the widest path
/// the machine has.
#[test]
fn detection_matches_std() {
    #[cfg(target_arch = "x86_64")]
    {
        let std_avx2 = std::is_x86_feature_detected!("avx2");
        assert_eq!(SimdPath::avx2().is_some(), std_avx2);
        println!("AVX2 on this machine: {std_avx2}");
    }
    #[cfg(not(target_arch = "x86_64"))]
    assert_eq!(SimdPath::avx2(), None);
    assert_eq!(
        SimdPath::detected(),
        SimdPath::avx2().unwrap_or(SimdPath::PORTABLE)
    );
    // Asked twice (the second time from the cache): the same answer.
    assert_eq!(SimdPath::detected(), SimdPath::detected());
    println!(
        "paths checked by these tests: {:?}",
        paths().iter().map(|p| p.name()).collect::<Vec<_>>()
    );
}

/// Ordinary states (angles within +-4 rad, rates within +-4): every lane bit-identical to
/// `forward_dynamics`.
#[test]
fn lanes_match_scalar_bit_for_bit() {
    let model = Model::<Minimax>::with_trig(Params::RABBIT).unwrap();
    let mut seed = 0x9e37_79b9;
    let mut errors = 0;
    for _ in 0..20_000 {
        let lanes = core::array::from_fn(|_| inputs(&mut seed, 0));
        errors += check_batch(&model, &lanes);
    }
    // At random states the mass matrix is positive definite: no error at all.
    assert_eq!(errors, 0);
}

/// Lanes with huge, zero, tiny, large-angle and non-finite fields mixed with ordinary
/// ones, with ordinary and nearly singular parameters: each lane gives the scalar
/// result or the scalar error, and the ordinary lanes next to a bad one are untouched.
#[test]
fn lane_errors_stay_in_their_lane() {
    let tiny = Params {
        m2: 1e-30,
        r2: 1e-20,
        ..Params::RABBIT
    };
    let models = [Params::RABBIT, tiny].map(|p| Model::<Minimax>::with_trig(p).unwrap());
    let mut seed = 0x1234_5678;
    let (mut errors, mut lanes_total) = (0, 0);
    for n in 0..40_000usize {
        let lanes = core::array::from_fn(|i| inputs(&mut seed, (n + i) % 4));
        errors += check_batch(&models[n % 2], &lanes);
        lanes_total += LANES;
    }
    // Both outcomes were exercised, in mixed batches.
    assert!(
        errors > lanes_total / 20 && errors < lanes_total * 3 / 4,
        "{errors} of {lanes_total}"
    );
}

/// A NaN or infinity in one lane's input of each kind: that lane gets the scalar error
/// (the input's kind), the other seven their exact scalar results.
#[test]
fn one_nan_lane_each_input_kind() {
    let model = Model::new(Params::RABBIT).unwrap();
    let mut seed = 0xdead_beef;
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        for field in 0..22 {
            for lane in 0..LANES {
                let mut lanes: [(State, JointTorques, FootForces); LANES] =
                    core::array::from_fn(|_| inputs(&mut seed, 0));
                let (s, m, f) = &mut lanes[lane];
                let kind = match field {
                    0..7 => {
                        s.q[field] = bad;
                        InputKind::Position
                    }
                    7..14 => {
                        s.qd[field - 7] = bad;
                        InputKind::Velocity
                    }
                    14..18 => {
                        let mut a = m.to_array();
                        a[field - 14] = bad;
                        *m = JointTorques::from_array(a);
                        InputKind::JointTorque
                    }
                    _ => {
                        let v = [&mut f.left.x, &mut f.left.y, &mut f.right.x, &mut f.right.y];
                        *v.into_iter().nth(field - 18).unwrap() = bad;
                        InputKind::FootForce
                    }
                };
                assert_eq!(check_batch(&model, &lanes), 1, "field {field} lane {lane}");
                let out = model.forward_dynamics_batch(
                    &StateBatch::from_states(&lanes.map(|l| l.0)),
                    &TorqueBatch::from_torques(&lanes.map(|l| l.1)),
                    &FootForceBatch::from_forces(&lanes.map(|l| l.2)),
                );
                assert_eq!(out.status[lane], Err(ModelError::NonFiniteInput(kind)));
                assert_eq!(out.qdd.map(|c| c[lane]), [0.0; 7]);
            }
        }
    }
}

/// Every lane NaN: every lane an error, no NaN anywhere in the output.
#[test]
fn all_nan_lanes() {
    let model = Model::new(Params::RABBIT).unwrap();
    let nan = [[f32::NAN; LANES]; 7];
    for path in paths() {
        let out = model.forward_dynamics_batch_on(
            path,
            &StateBatch { q: nan, qd: nan },
            &TorqueBatch::splat(&JointTorques::ZERO),
            &FootForceBatch::splat(&FootForces::ZERO),
        );
        for r in out.results() {
            assert_eq!(r, Err(ModelError::NonFiniteInput(InputKind::Position)));
        }
        assert!(out.qdd.as_flattened().iter().all(|&x| x == 0.0));
    }
}

/// The singular straight pose (all point masses on one line) in lane 5 only: that lane's
/// scalar error, the others' results.
#[test]
fn singular_lane() {
    let model = Model::new(Params::RABBIT).unwrap();
    let mut seed = 7;
    let mut lanes: [(State, JointTorques, FootForces); LANES] =
        core::array::from_fn(|_| inputs(&mut seed, 0));
    lanes[5].0.q = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let scalar = model.forward_dynamics(&lanes[5].0, &lanes[5].1, &lanes[5].2);
    assert!(
        matches!(scalar, Err(ModelError::NotPositiveDefinite(_))),
        "{scalar:?}"
    );
    assert_eq!(check_batch(&model, &lanes), 1);
}

/// The other lane counts and backends: 1, 3 and 16 lanes, and the per-lane default of
/// [`LaneTrig`] for the libm and micromath backends.
#[test]
fn other_widths_and_backends() {
    fn run<T: LaneTrig, const N: usize>(seed: &mut u32) {
        let model = Model::<T>::with_trig(Params::RABBIT).unwrap();
        for n in 0..2_000usize {
            let lanes: [(State, JointTorques, FootForces); N] =
                core::array::from_fn(|i| inputs(seed, (n + i) % 3));
            for path in paths() {
                let out = model.forward_dynamics_batch_on(
                    path,
                    &StateBatch::from_states(&lanes.map(|l| l.0)),
                    &TorqueBatch::from_torques(&lanes.map(|l| l.1)),
                    &FootForceBatch::from_forces(&lanes.map(|l| l.2)),
                );
                for ((s, m, f), batch) in lanes.iter().zip(out.results()) {
                    assert!(
                        same(&batch, &model.forward_dynamics(s, m, f)),
                        "{}",
                        path.name()
                    );
                }
            }
        }
    }
    let mut seed = 99;
    run::<Minimax, 1>(&mut seed);
    run::<Minimax, 3>(&mut seed);
    run::<Minimax, 16>(&mut seed);
    #[cfg(feature = "libm")]
    run::<biped_model::trig::Libm, 8>(&mut seed);
    #[cfg(feature = "micromath")]
    run::<biped_model::trig::Micromath, 8>(&mut seed);
}

/// Free fall in every lane, as in the crate docs: `y0'' = -g`.
#[test]
fn free_fall_every_lane() {
    let model = Model::new(Params::RABBIT).unwrap();
    let mut s = State::default();
    s.q[idx::Y0] = 1.0;
    s.q[idx::GAMMA_L] = 0.2;
    s.q[idx::GAMMA_R] = 0.2;
    let out = model.forward_dynamics_batch(
        &StateBatch::from_states(&[s; LANES]),
        &TorqueBatch::splat(&JointTorques::ZERO),
        &FootForceBatch::splat(&FootForces::ZERO),
    );
    for r in out.results() {
        assert!((r.unwrap()[idx::Y0] + 9.81).abs() < 1e-4);
    }
}
