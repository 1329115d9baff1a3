//! Instruction counts of the biped-model hot paths under QEMU (mps2-an386 Cortex-M4F,
//! mps2-an500 Cortex-M7, mps2-an505 Cortex-M33):
//! `sin_cos` of each trig backend, forward dynamics and an RK4 step with ground contact.
//! Exits 0 only if every computed value is finite.

#![no_std]
#![no_main]

use core::hint::black_box;
use core::sync::atomic::{AtomicBool, Ordering};

use biped_model::trig::{Libm, Micromath, Minimax, Trig};
use biped_model::{
    FootForces, GroundContact, Integrator, JointTorques, Model, Params, State, Vec2,
};
use biped_qemu::{hprintln, per_iteration, sample, stack_used_by};
use cortex_m_rt::entry;

/// Angles spread over [-pi, pi] (joint angles of a walking robot stay in there).
const ANGLES: [f32; 16] = [
    -3.1, -2.7, -2.2, -1.9, -1.3, -0.9, -0.45, -0.1, 0.05, 0.3, 0.7, 1.1, 1.6, 2.0, 2.5, 3.0,
];

/// Large arguments, for the Minimax slow path (Payne-Hanek) and libm's.
const LARGE: [f32; 8] = [
    1.0e4,
    -3.3e4,
    1.6367173e7,
    2.5e9,
    -7.7e12,
    1.0e20,
    3.0e30,
    -1.7e38,
];

/// Representative states `[x0, y0, alpha, betaL, betaR, gammaL, gammaR]` and rates.
const STATES: [(&str, State); 4] = [
    (
        "standing",
        State {
            q: [0.0, 0.78, 0.05, 0.2, -0.1, 0.3, 0.1],
            qd: [0.0; 7],
        },
    ),
    (
        "mid-stride",
        State {
            q: [0.3, 0.75, 0.1, 0.5, -0.3, 0.6, 0.2],
            qd: [1.0, -0.1, 0.2, 1.5, -1.0, 2.0, -0.5],
        },
    ),
    (
        "swing, fast",
        State {
            q: [1.0, 0.85, -0.2, 1.2, -0.8, 1.5, 0.4],
            qd: [1.8, 0.4, -1.5, 4.0, -3.0, 6.0, -4.0],
        },
    ),
    (
        "fallen, |angles| > pi",
        State {
            q: [2.0, 0.2, 1.5, -2.8, 3.6, 2.2, -3.3],
            qd: [0.1, -0.5, 0.3, -0.2, 0.4, 0.1, 0.0],
        },
    ),
];

const TORQUES: JointTorques = JointTorques {
    hip_left: 10.0,
    hip_right: -5.0,
    knee_left: 3.0,
    knee_right: -8.0,
};

const FORCES: FootForces = FootForces {
    left: Vec2 { x: 20.0, y: 300.0 },
    right: Vec2 { x: 0.0, y: 0.0 },
};

/// RK4 step (s): 0.5 ms, the limit the contact model's docs give.
const DT: f32 = 5.0e-4;

/// Everything is finite so far.
static ALL_FINITE: AtomicBool = AtomicBool::new(true);

fn check(ok: bool, what: &str) {
    if !ok {
        hprintln!("NON-FINITE result: {}", what);
        ALL_FINITE.store(false, Ordering::Relaxed);
    }
}

/// `full_range`: the backend claims finite results for every finite input, so a
/// non-finite one for the large arguments fails the run (micromath does not claim that).
fn bench_trig<T: Trig>(name: &str, full_range: bool) {
    let n = 20_000;
    let inl = per_iteration(
        n,
        |i| {
            let x = ANGLES[(i & 15) as usize];
            black_box(T::sin_cos(black_box(x)));
        },
        |i| {
            let x = ANGLES[(i & 15) as usize];
            black_box((black_box(x), x));
        },
    );
    let large = per_iteration(
        n,
        |i| {
            let x = LARGE[(i & 7) as usize];
            black_box(T::sin_cos(black_box(x)));
        },
        |i| {
            let x = LARGE[(i & 7) as usize];
            black_box((black_box(x), x));
        },
    );
    for x in ANGLES.iter() {
        let (s, c) = T::sin_cos(*x);
        check(s.is_finite() && c.is_finite(), name);
    }
    for x in LARGE.iter() {
        let (s, c) = T::sin_cos(*x);
        if full_range {
            check(s.is_finite() && c.is_finite(), name);
        } else if !(s.is_finite() && c.is_finite()) {
            hprintln!(
                "  (note: {} sin_cos({:e}) = ({}, {}), outside its range)",
                name,
                x,
                s,
                c
            );
        }
    }
    hprintln!(
        "sin_cos {:<10} {:>7} instr/call |x| <= pi, {:>7} instr/call large |x| (1e4..1.7e38)",
        name,
        inl,
        large
    );
}

fn bench_model<T: Trig>(name: &str) {
    let model = match Model::<T>::with_trig(Params::RABBIT) {
        Ok(m) => m,
        Err(e) => {
            hprintln!("{}: Model::with_trig failed: {:?}", name, e);
            biped_qemu::exit(1);
        }
    };
    let ground = GroundContact::DEFAULT;
    // The trig share of the dynamics: 5 sin_cos plus 6 angle sums, inlined together.
    let tt = per_iteration(
        2000,
        |i| {
            black_box(model.trig_terms(black_box(&STATES[(i & 3) as usize].1.q)));
        },
        |i| {
            black_box(black_box(&STATES[(i & 3) as usize].1.q));
        },
    );
    hprintln!(
        "  {:<10} trig_terms (5 sin_cos + 6 angle sums)  {:>7} instr/call",
        name,
        tt
    );
    for (label, s) in STATES.iter() {
        let fd = per_iteration(
            500,
            |_| {
                black_box(model.forward_dynamics(black_box(s), &TORQUES, &FORCES)).ok();
            },
            |_| {
                black_box(black_box(s));
            },
        );
        let qdd = model.forward_dynamics(s, &TORQUES, &FORCES);
        check(
            matches!(qdd, Ok(a) if a.iter().all(|v| v.is_finite())),
            "forward_dynamics",
        );
        hprintln!(
            "  {:<10} forward_dynamics {:<22} {:>7} instr/call",
            name,
            label,
            fd
        );
    }
    // Per-call spread over the states, and an RK4 step with ground contact.
    let fd = sample::<32>(|i| {
        let (_, s) = &STATES[i % STATES.len()];
        black_box(model.forward_dynamics(black_box(s), &TORQUES, &FORCES)).ok();
    });
    let rk4 = sample::<32>(|i| {
        let (_, s) = &STATES[i % STATES.len()];
        black_box(Integrator::Rk4.step(&model, Some(&ground), black_box(s), &TORQUES, DT)).ok();
    });
    for (label, s) in STATES.iter() {
        let r = Integrator::Rk4.step(&model, Some(&ground), s, &TORQUES, DT);
        let ok = match r {
            Ok(st) => {
                st.state
                    .q
                    .iter()
                    .chain(st.state.qd.iter())
                    .all(|v| v.is_finite())
                    && [st.foot_forces.left, st.foot_forces.right]
                        .iter()
                        .all(|f| f.x.is_finite() && f.y.is_finite())
            }
            Err(_) => false,
        };
        if !ok {
            hprintln!("  rk4 step failed at {}: {:?}", label, r);
        }
        check(ok, "rk4 step");
    }
    let st_fd = stack_used_by(16 * 1024, || {
        black_box(model.forward_dynamics(black_box(&STATES[1].1), &TORQUES, &FORCES)).ok();
    });
    let st_rk4 = stack_used_by(16 * 1024, || {
        black_box(Integrator::Rk4.step(
            &model,
            Some(&ground),
            black_box(&STATES[1].1),
            &TORQUES,
            DT,
        ))
        .ok();
    });
    hprintln!(
        "  {:<10} forward_dynamics per call:  {}  (stack {} B)",
        name,
        fd,
        st_fd
    );
    hprintln!(
        "  {:<10} RK4 step with contact:      {}  (stack {} B)",
        name,
        rk4,
        st_rk4
    );
}

/// Minimax forward dynamics out of line: a symbol of its own, whose instructions
/// `mcu_table.py` counts by kind for the cycle estimate.
#[inline(never)]
fn forward_dynamics_minimax(model: &Model<Minimax>, s: &State) -> bool {
    model.forward_dynamics(s, &TORQUES, &FORCES).is_ok()
}

/// An RK4 step with contact out of line, for the same purpose.
#[inline(never)]
fn rk4_step_minimax(model: &Model<Minimax>, s: &State) -> bool {
    let ground = GroundContact::DEFAULT;
    Integrator::Rk4
        .step(model, Some(&ground), s, &TORQUES, DT)
        .is_ok()
}

#[entry]
fn main() -> ! {
    biped_qemu::init();
    hprintln!("biped-model under QEMU (-icount shift=0): instruction counts");
    hprintln!(
        "(instructions, not cycles; a per-call figure has a {}-instruction resolution)",
        biped_qemu::INSTR_PER_TICK
    );
    bench_trig::<Minimax>("Minimax", true);
    bench_trig::<Libm>("Libm", true);
    bench_trig::<Micromath>("Micromath", false);
    bench_model::<Minimax>("Minimax");
    bench_model::<Libm>("Libm");
    bench_model::<Micromath>("Micromath");
    if let Ok(model) = Model::<Minimax>::with_trig(Params::RABBIT) {
        let s = black_box(&STATES[1].1);
        check(
            forward_dynamics_minimax(&model, s),
            "forward_dynamics_minimax",
        );
        check(rk4_step_minimax(&model, s), "rk4_step_minimax");
    }
    hprintln!("peak stack since reset: {} B", biped_qemu::peak_stack());
    if ALL_FINITE.load(Ordering::Relaxed) {
        hprintln!("all results finite: OK");
        biped_qemu::exit(0)
    } else {
        hprintln!("FAILED: non-finite results");
        biped_qemu::exit(1)
    }
}
