//! Reference data and timings for `bench/pinocchio/run.sh`.
//!
//! `cargo run --release -p biped-model --example pinocchio_reference -- STATES.txt`
//! writes 512 random states, joint moments, foot forces and this crate's `q''` to
//! `STATES.txt`, one state per line (`q[7] qd[7] M[4] F[4] qdd[7]`, SI units, the
//! coordinate order of `biped_model::idx`, shortest round-trip decimals), then times the
//! scalar and the batch forward dynamics at those states and prints
//! `ours_scalar_ns X`, `ours_batch_ns Y` (`forward_dynamics_batch`, whose vector path is
//! chosen at run time), `ours_batch_portable_ns Z` (the batch's path for the build's own
//! target features) and `ours_batch_path NAME` (per state, best of 200 interleaved rounds:
//! the minimum is the figure least disturbed by other load on the machine; the Pinocchio
//! program times its routes the same way).

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::Instant;

use biped_model::batch::{FootForceBatch, StateBatch, TorqueBatch, LANES};
use biped_model::SimdPath;
use biped_model::{FootForces, JointTorques, Model, Params, State, Vec2};

const NSTATES: usize = 512;

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: pinocchio_reference STATES.txt");
        std::process::exit(2);
    };
    let model = Model::new(Params::RABBIT).expect("RABBIT parameters are valid");
    // A small LCG: deterministic, no dependency.
    let mut x: u64 = 0x853c_49e6_748f_ea9b;
    let mut r = move |lo: f32, hi: f32| {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((x >> 40) as f32 / (1u64 << 24) as f32)
    };
    let mut cases = Vec::with_capacity(NSTATES);
    let mut text = String::new();
    for _ in 0..NSTATES {
        let mut s = State::default();
        s.q[0] = r(-1.0, 1.0);
        s.q[1] = r(0.7, 1.0);
        s.q[2] = r(-0.5, 0.5);
        for i in 3..7 {
            s.q[i] = r(-1.2, 1.2);
        }
        for i in 0..7 {
            s.qd[i] = r(-3.0, 3.0);
        }
        let m = JointTorques::from_array([
            r(-40.0, 40.0),
            r(-40.0, 40.0),
            r(-40.0, 40.0),
            r(-40.0, 40.0),
        ]);
        let f = FootForces {
            left: Vec2::new(r(-60.0, 60.0), r(0.0, 300.0)),
            right: Vec2::new(r(-60.0, 60.0), r(0.0, 300.0)),
        };
        let qdd = match model.forward_dynamics(&s, &m, &f) {
            Ok(qdd) => qdd,
            Err(e) => {
                eprintln!("forward_dynamics failed at {s:?}: {e}");
                std::process::exit(1);
            }
        };
        let torques = m.to_array();
        let forces = [f.left.x, f.left.y, f.right.x, f.right.y];
        let values = s.q.iter().chain(&s.qd).chain(&torques).chain(&forces);
        for v in values.chain(&qdd) {
            write!(text, "{v:?} ").expect("writing to a String");
        }
        text.push('\n');
        cases.push((s, m, f));
    }
    if let Err(e) = std::fs::write(&path, text) {
        eprintln!("{path}: {e}");
        std::process::exit(1);
    }

    let batches: Vec<_> = cases
        .chunks_exact(LANES)
        .map(|c| {
            let c: &[_; LANES] = c.try_into().expect("chunks of LANES");
            (
                StateBatch::from_states(&c.map(|l| l.0)),
                TorqueBatch::from_torques(&c.map(|l| l.1)),
                FootForceBatch::from_forces(&c.map(|l| l.2)),
            )
        })
        .collect();
    let (mut scalar, mut batch, mut portable) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for _ in 0..200 {
        let t = Instant::now();
        for (s, m, f) in &cases {
            let _ = black_box(model.forward_dynamics(black_box(s), m, f));
        }
        scalar = scalar.min(t.elapsed().as_nanos() as f64 / NSTATES as f64);
        let t = Instant::now();
        for (s, m, f) in &batches {
            black_box(model.forward_dynamics_batch(black_box(s), m, f));
        }
        batch = batch.min(t.elapsed().as_nanos() as f64 / NSTATES as f64);
        let t = Instant::now();
        for (s, m, f) in &batches {
            black_box(model.forward_dynamics_batch_on(SimdPath::PORTABLE, black_box(s), m, f));
        }
        portable = portable.min(t.elapsed().as_nanos() as f64 / NSTATES as f64);
    }
    println!("ours_scalar_ns {scalar:.1}");
    println!("ours_batch_ns {batch:.1}");
    println!("ours_batch_portable_ns {portable:.1}");
    println!("ours_batch_path {}", SimdPath::detected().name());
}
