//! The batch forward dynamics against the scalar one, per state, in the same run.
//!
//! `cargo bench -p biped-model --bench batch`: the scalar routine, the batch as callers get
//! it (AVX2 by run-time detection where the machine has it) and its portable path (SSE2 on
//! the default x86-64 target), per state, and the batch's ratios to the scalar, from
//! interleaved rounds and from criterion's estimates; also the scalar's AVX2 instance
//! (`forward_dynamics_on`), which callers choose explicitly.
//! `RUSTFLAGS="-C target-cpu=native"` builds every path for this machine.

use std::hint::black_box;
use std::time::{Duration, Instant};

use biped_model::batch::{FootForceBatch, StateBatch, TorqueBatch, LANES};
use biped_model::trig::Minimax;
use biped_model::SimdPath;
use biped_model::{FootForces, JointTorques, Model, Params, State, Vec2};
use criterion::{Criterion, Throughput};

/// Batches of 8 states; 64 states in all, as in the `dynamics` bench.
const NBATCHES: usize = 8;

/// Deterministic, varied states (the `dynamics` bench's ranges).
fn states() -> Vec<State> {
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut r = move |lo: f32, hi: f32| {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((x >> 40) as f32 / (1u64 << 24) as f32)
    };
    (0..NBATCHES * LANES)
        .map(|_| {
            let mut s = State::default();
            s.q[0] = r(-1.0, 1.0);
            s.q[1] = r(0.85, 1.0);
            s.q[2] = r(-0.3, 0.3);
            for i in 3..7 {
                s.q[i] = r(-0.8, 0.8);
            }
            for i in 0..7 {
                s.qd[i] = r(-2.0, 2.0);
            }
            s
        })
        .collect()
}

fn main() {
    let model = Model::<Minimax>::with_trig(Params::RABBIT).unwrap();
    let states = states();
    let m = JointTorques::from_array([12.0, -8.0, 5.0, -3.0]);
    let f = FootForces {
        left: Vec2::new(15.0, 160.0),
        right: Vec2::new(-10.0, 140.0),
    };
    let batches: Vec<StateBatch> = states
        .chunks_exact(LANES)
        .map(|c| StateBatch::from_states(c.try_into().unwrap()))
        .collect();
    let (mb, fb) = (TorqueBatch::splat(&m), FootForceBatch::splat(&f));
    let detected = SimdPath::detected();
    // Every path gives the scalar bits (the tests check this at many more states).
    for path in [SimdPath::PORTABLE, detected] {
        for (b, chunk) in batches.iter().zip(states.chunks_exact(LANES)) {
            let out = model.forward_dynamics_batch_on(path, b, &mb, &fb);
            for (r, s) in out.results().iter().zip(chunk) {
                assert_eq!(*r, model.forward_dynamics(s, &m, &f));
            }
        }
    }
    println!("batch path detected on this machine: {}", detected.name());

    let mut c = Criterion::default()
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500))
        .configure_from_args();
    let mut g = c.benchmark_group("forward_dynamics_per_state");
    g.throughput(Throughput::Elements(LANES as u64));
    let mut i = 0usize;
    g.bench_function("scalar_x8", |b| {
        b.iter(|| {
            i = (i + 1) % NBATCHES;
            for s in &states[i * LANES..(i + 1) * LANES] {
                black_box(model.forward_dynamics(black_box(s), &m, &f).unwrap());
            }
        })
    });
    g.bench_function("batch_8_lanes", |b| {
        b.iter(|| {
            i = (i + 1) % NBATCHES;
            black_box(model.forward_dynamics_batch(black_box(&batches[i]), &mb, &fb))
        })
    });
    g.bench_function("batch_8_lanes_portable", |b| {
        b.iter(|| {
            i = (i + 1) % NBATCHES;
            black_box(model.forward_dynamics_batch_on(
                SimdPath::PORTABLE,
                black_box(&batches[i]),
                &mb,
                &fb,
            ))
        })
    });
    g.finish();
    c.final_summary();

    let per_state = |id: &str| -> Option<f64> {
        let dir = std::env::var_os("CARGO_TARGET_DIR")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target"));
        let path = dir.join(format!(
            "criterion/forward_dynamics_per_state/{id}/new/estimates.json"
        ));
        let text = std::fs::read_to_string(path).ok()?;
        // {"mean":{"confidence_interval":{...},"point_estimate":X,...
        let mean = text.split("\"mean\"").nth(1)?;
        let point = mean.split("\"point_estimate\":").nth(1)?;
        let end = point.find([',', '}'])?;
        Some(point[..end].parse::<f64>().ok()? / LANES as f64)
    };
    // On a loaded machine criterion's means wander; the minimum over short interleaved
    // rounds of the three is the steadier comparison.
    let mut best = [f64::INFINITY; 4];
    let per_round = (50 * states.len()) as f64;
    for _ in 0..200 {
        let t = Instant::now();
        for _ in 0..50 {
            for s in &states {
                black_box(model.forward_dynamics(black_box(s), &m, &f).unwrap());
            }
        }
        best[0] = best[0].min(t.elapsed().as_nanos() as f64 / per_round);
        let t = Instant::now();
        for _ in 0..50 {
            for b in &batches {
                black_box(model.forward_dynamics_batch(black_box(b), &mb, &fb));
            }
        }
        best[1] = best[1].min(t.elapsed().as_nanos() as f64 / per_round);
        let t = Instant::now();
        for _ in 0..50 {
            for b in &batches {
                black_box(model.forward_dynamics_batch_on(
                    SimdPath::PORTABLE,
                    black_box(b),
                    &mb,
                    &fb,
                ));
            }
        }
        best[2] = best[2].min(t.elapsed().as_nanos() as f64 / per_round);
        let t = Instant::now();
        for _ in 0..50 {
            for s in &states {
                black_box(
                    model
                        .forward_dynamics_on(detected, black_box(s), &m, &f)
                        .unwrap(),
                );
            }
        }
        best[3] = best[3].min(t.elapsed().as_nanos() as f64 / per_round);
    }
    let [scalar, batch, portable, scalar_on] = best;
    println!(
        "forward dynamics per state, best of 200 interleaved rounds: scalar {scalar:.1} ns \
         (forward_dynamics_on({}) {scalar_on:.1} ns); \
         forward_dynamics_batch ({}) {batch:.1} ns, batch/scalar {:.2} (target <= 0.25); \
         portable path {portable:.1} ns, {:.2}",
        detected.name(),
        detected.name(),
        batch / scalar,
        portable / scalar
    );
    match (
        per_state("scalar_x8"),
        per_state("batch_8_lanes"),
        per_state("batch_8_lanes_portable"),
    ) {
        (Some(scalar), Some(batch), Some(portable)) => println!(
            "forward dynamics per state, criterion means: scalar {scalar:.1} ns; \
             forward_dynamics_batch ({}) {batch:.1} ns, batch/scalar {:.2} (target <= 0.25); \
             portable path {portable:.1} ns, {:.2}",
            detected.name(),
            batch / scalar,
            portable / scalar
        ),
        _ => println!("forward dynamics per state: criterion estimates not found"),
    }
}
