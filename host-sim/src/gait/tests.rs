#![allow(clippy::needless_range_loop)]

use biped_model::{FootForces, JointTorques, Kinematics, Params, State, Vec2};

use super::eigen::{eigenvalues, spectral_radius};
use super::*;
use crate::world::PeriodRecord;

fn sorted_moduli(m: &[Vec<f64>]) -> Vec<f64> {
    let mut v: Vec<f64> = eigenvalues(m)
        .unwrap()
        .iter()
        .map(|&(r, i)| r.hypot(i))
        .collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v
}

#[test]
fn eigenvalues_of_known_matrices() {
    // Triangular: the diagonal.
    let t = vec![
        vec![0.5, 3.0, -2.0],
        vec![0.0, -0.9, 7.0],
        vec![0.0, 0.0, 0.2],
    ];
    let m = sorted_moduli(&t);
    for (a, b) in m.iter().zip([0.2, 0.5, 0.9]) {
        assert!((a - b).abs() < 1e-10, "{m:?}");
    }
    // A scaled rotation: the pair 0.6 (cos 1 +- i sin 1).
    let (c, s) = (0.6 * 1f64.cos(), 0.6 * 1f64.sin());
    let r = vec![vec![c, -s], vec![s, c]];
    let e = eigenvalues(&r).unwrap();
    assert!(
        e.iter()
            .all(|&(re, im)| (re - c).abs() < 1e-12 && (im.abs() - s).abs() < 1e-12),
        "{e:?}"
    );
    // The companion matrix of (x - 0.3)(x + 0.7)(x^2 + 0.25) = x^4 + 0.4 x^3 + 0.04 x^2 + 0.1 x - 0.0525:
    // moduli 0.3, 0.5, 0.5, 0.7, in a similarity transform that hides the structure.
    let comp = [
        [-0.4, -0.04, -0.1, 0.0525],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let p = [
        [2.0, 1.0, 0.0, 0.5],
        [0.0, 1.0, 3.0, 0.0],
        [1.0, 0.0, 1.0, 1.0],
        [0.0, 2.0, 0.0, 1.0],
    ];
    // P A P^-1 by solving: build A' = P A, then right-multiply by P^-1 via Gauss-Jordan.
    let inv = invert(&p);
    let pa: Vec<Vec<f64>> = (0..4)
        .map(|i| {
            (0..4)
                .map(|j| (0..4).map(|k| p[i][k] * comp[k][j]).sum())
                .collect()
        })
        .collect();
    let sim: Vec<Vec<f64>> = (0..4)
        .map(|i| {
            (0..4)
                .map(|j| (0..4).map(|k| pa[i][k] * inv[k][j]).sum())
                .collect()
        })
        .collect();
    let m = sorted_moduli(&sim);
    for (a, b) in m.iter().zip([0.3, 0.5, 0.5, 0.7]) {
        assert!((a - b).abs() < 1e-9, "{m:?}");
    }
    assert!((spectral_radius(&sim).unwrap() - 0.7).abs() < 1e-9);
    // A 12x12 block-diagonal with rotations and a real dominant 0.95, permuted.
    let mut big = vec![vec![0.0; 12]; 12];
    let blocks = [(0.4, 0.3), (0.2, 0.7), (0.1, 0.1), (0.5, -0.2), (0.3, 0.0)];
    for (b, &(re, im)) in blocks.iter().enumerate() {
        let i = 2 * b;
        big[i][i] = re;
        big[i][i + 1] = -im;
        big[i + 1][i] = im;
        big[i + 1][i + 1] = re;
    }
    big[10][10] = 0.95;
    big[11][11] = -0.05;
    big[0][11] = 4.0;
    big[3][10] = -2.0;
    let r = spectral_radius(&big).unwrap();
    assert!((r - 0.95).abs() < 1e-9, "{r}");
    let pair = 0.2f64.hypot(0.7);
    let m = sorted_moduli(&big);
    assert!(
        (m[9] - pair).abs() < 1e-9 && (m[10] - pair).abs() < 1e-9,
        "{m:?}"
    );
    // Refused: not square, not finite.
    assert!(eigenvalues(&[vec![1.0, 2.0]]).is_none());
    assert!(eigenvalues(&[vec![f64::NAN]]).is_none());
}

fn invert(p: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut a = [[0.0; 8]; 4];
    for i in 0..4 {
        a[i][..4].copy_from_slice(&p[i]);
        a[i][4 + i] = 1.0;
    }
    for c in 0..4 {
        let piv = (c..4)
            .max_by(|&x, &y| a[x][c].abs().partial_cmp(&a[y][c].abs()).unwrap())
            .unwrap();
        a.swap(c, piv);
        let d = a[c][c];
        for v in a[c].iter_mut() {
            *v /= d;
        }
        for r in 0..4 {
            if r != c {
                let f = a[r][c];
                for k in 0..8 {
                    a[r][k] -= f * a[c][k];
                }
            }
        }
    }
    let mut out = [[0.0; 4]; 4];
    for i in 0..4 {
        out[i].copy_from_slice(&a[i][4..]);
    }
    out
}

/// A synthetic gait: the hip moves at a constant 0.8 m/s; steps of 0.4 m every 0.5 s,
/// feet alternating; the swing foot rises in a sine arch of 0.08 m; a constant 10 N m
/// on one hip turning at 1 rad/s (10 W positive), and -5 N m at 1 rad/s on a knee
/// (negative work, not counted).
struct Synthetic {
    meter: GaitMeter,
    rows: Vec<StepRow>,
}

const V: f64 = 0.8;
const STEP_T: f64 = 0.5;
const STEP_L: f64 = 0.4;
const ARCH: f64 = 0.08;

fn synthetic(seconds: f64, command: impl Fn(f64) -> f32) -> Synthetic {
    // A "push" at 3.2 s: the synthetic gait is always on speed, so it recovers with the
    // step under way; one at 9.8 s has no step after it; one at 20 s, after the end,
    // never happened.
    synthetic_with(
        seconds,
        command,
        &[(3.2, 10.0), (9.8, -10.0), (20.0, 10.0)],
        f64::INFINITY,
    )
}

/// The synthetic gait with `pushes` (time s, impulse N s), up (walking) until `up_until`
/// (s), fallen after.
fn synthetic_with(
    seconds: f64,
    command: impl Fn(f64) -> f32,
    pushes: &[(f64, f64)],
    up_until: f64,
) -> Synthetic {
    let params = Params::RABBIT;
    let mut meter = GaitMeter::new(&params, 0.0, 2).with_pushes(pushes.iter().copied());
    let mut rows = Vec::new();
    let dt = 1e-3;
    let n = (seconds / dt).round() as u64;
    for k in 0..n {
        let t = k as f64 * dt;
        let hip_x = V * t;
        // Step i spans [i T, (i + 1) T); the stance foot is fixed, the swing foot moves
        // from hip_x - L/2 to hip_x + L/2 over it.
        let i = (t / STEP_T).floor();
        let s = (t - i * STEP_T) / STEP_T;
        // STEP_L = V STEP_T: each touchdown lands where the next stance foot stands.
        let stance_x = V * i * STEP_T + STEP_L / 2.0;
        let swing_from = stance_x - STEP_L;
        let swing_x = swing_from + 2.0 * STEP_L * s;
        let swing_y = ARCH * (std::f64::consts::PI * s).sin();
        let left_stance = (i as i64) % 2 == 0;
        let (lx, ly, rx, ry) = if left_stance {
            (stance_x, 0.0, swing_x, swing_y)
        } else {
            (swing_x, swing_y, stance_x, 0.0)
        };
        let mut kin = Kinematics::default();
        kin.hip.pos = Vec2::new(hip_x as f32, 0.8);
        kin.hip.vel = Vec2::new(V as f32, 0.0);
        kin.torso.pos = Vec2::new(hip_x as f32, 1.0);
        kin.left.foot.pos = Vec2::new(lx as f32, ly as f32);
        kin.right.foot.pos = Vec2::new(rx as f32, ry as f32);
        let load = |y: f64| if y <= 0.0 { 300.0 } else { 0.0 };
        let mut state = State::default();
        state.qd[idx::BETA_L] = 1.0;
        state.qd[idx::GAMMA_R] = 1.0;
        let rec = PeriodRecord {
            time_ns: k * 1_000_000,
            state,
            applied: JointTorques::from_array([10.0, 0.0, 0.0, -5.0]),
            foot_forces: FootForces {
                left: Vec2::new(30.0, load(ly) as f32),
                right: Vec2::new(-60.0, load(ry) as f32),
            },
            ..PeriodRecord::default()
        };
        let input = PeriodInput {
            record: &rec,
            kinematics: &kin,
            period: dt,
            command: Some(command(t)),
            up: t < up_until,
        };
        if let Some(r) = meter.add(&input) {
            rows.push(r);
        }
    }
    Synthetic { meter, rows }
}

#[test]
fn a_known_gait_gives_its_steps_speed_clearance_and_cost_of_transport() {
    let g = synthetic(10.0, |_| 0.8);
    // A touchdown at every 0.5 s boundary after the first (the feet start loaded).
    assert_eq!(g.rows.len(), 19, "{:?}", g.rows.first());
    let s = g.meter.summary(false, 1.0);
    assert_eq!(s.steps, 19);
    assert_eq!(s.falls, 0);
    let close = |a: Option<f64>, b: f64, tol: f64| {
        let a = a.expect("measured");
        assert!((a - b).abs() < tol, "{a} vs {b}");
    };
    close(s.mean_speed, V, 1e-6);
    close(s.mean_step_time, STEP_T, 1e-9);
    close(s.mean_step_length, STEP_L, 1e-6);
    for r in &g.rows[1..] {
        assert!(
            (r.speed - V).abs() < 1e-6 && (r.length - STEP_L).abs() < 1e-6,
            "{r:?}"
        );
    }
    // Mid-swing: the swing foot passes the stance foot at s = 1/2, at the arch's top.
    close(s.min_midswing_clearance, ARCH, 1e-4);
    // 10 W of positive work over 9 s of steps, 0.8 m/s: CoT = 10 / (m g 0.8).
    let weight = f64::from(Params::RABBIT.total_mass()) * 9.81;
    close(s.cost_of_transport, 10.0 / (weight * V), 1e-6);
    close(Some(s.positive_work), 10.0 * 9.0, 1e-6);
    assert_eq!(s.peak_torque, [10.0, 0.0, 0.0, 5.0]);
    // |Fx / Fy| = 60 / 300 on the loaded right foot.
    assert!((s.peak_friction_ratio - 0.2).abs() < 1e-6);
    close(s.speed_error_mean, 0.0, 1e-6);
    assert!(s.speed_changes.is_empty());
    // No controller errors given: no tracking figure.
    assert_eq!(s.tracking_rms, None);
    assert_eq!(s.pushes.len(), 2);
    assert_eq!(s.pushes[0].steps_to_recover, Some(1));
    assert_eq!(s.pushes[1].steps_to_recover, None);
}

#[test]
fn a_speed_change_is_tracked_and_its_convergence_counted() {
    // The synthetic robot ignores its command: 0.8 m/s against 0.8 then 0.5. The
    // change to 0.5 never converges, and the error after it is 0.3.
    let g = synthetic(12.0, |t| if t < 5.9 { 0.8 } else { 0.5 });
    let s = g.meter.summary(false, 1.0);
    assert_eq!(s.speed_changes.len(), 1, "{:?}", s.speed_changes);
    let c = s.speed_changes[0];
    assert_eq!((c.from_mps, c.to_mps), (0.8f32 as f64, 0.5f32 as f64));
    assert_eq!(c.at_step, 12);
    assert_eq!(c.steps_to_converge, None);
    // Steps 2..=11 at 0.8 (the first 2 of them settling): 8 with error 0; after the
    // change at step 12, steps 14..=23 with error 0.3.
    let e = s.speed_error_mean.unwrap();
    let want = (8.0 * 0.0 + 10.0 * 0.3) / 18.0;
    assert!((e - want).abs() < 1e-6, "{e} vs {want}");
    // A change that is met: back to 0.8 converges at once.
    let g = synthetic(12.0, |t| if t < 3.9 { 0.5 } else { 0.8 });
    let s = g.meter.summary(false, 1.0);
    let c = s.speed_changes[0];
    assert_eq!(c.steps_to_converge, Some(0));
    // Off speed until 3.9 s (steps 2..=7 at 0.8 against 0.5): the push at 3.2 s is
    // recovered at the first step on speed, step 8 ending at 4.0 s, the 2nd after it.
    assert_eq!(s.pushes[0].steps_to_recover, Some(2));
}

#[test]
fn a_push_followed_by_a_fall_before_the_confirmation_is_not_recovered() {
    // Steps end every 0.5 s, all on speed. A push at 3.2 s is on speed at the step
    // ending at 3.5 s (its 1st); the recovery counts once 3 more steps are walked (4.0,
    // 4.5, 5.0 s).
    let recovered = |up_until: f64| {
        let g = synthetic_with(10.0, |_| 0.8, &[(3.2, 10.0)], up_until);
        let fell = up_until < 10.0;
        g.meter.summary(fell, 1.0).pushes[0].steps_to_recover
    };
    // A fall before the next touchdown: on speed once, then down.
    assert_eq!(recovered(3.9), None);
    // Two steps walked after the one on speed, then a fall: not confirmed.
    assert_eq!(recovered(4.9), None);
    // Three steps: recovered in 1 step; a fall later is no longer this push's.
    assert_eq!(recovered(5.1), Some(1));
    assert_eq!(recovered(f64::INFINITY), Some(1));
    // A run that ends before the confirmation (no fall seen) does not confirm it either.
    let g = synthetic_with(4.7, |_| 0.8, &[(3.2, 10.0)], f64::INFINITY);
    assert_eq!(g.meter.summary(false, 1.0).pushes[0].steps_to_recover, None);
}

#[test]
fn the_next_push_confirms_the_one_before_and_a_fall_is_the_later_push() {
    // Pushes at 3.2 and 3.7 s, a fall at 4.1 s. The first is on speed at 3.5 s; the
    // second comes before the next touchdown (4.0 s), which confirms the first. The
    // second is on speed at 4.0 s and falls before its confirmation.
    let g = synthetic_with(10.0, |_| 0.8, &[(3.2, 10.0), (3.7, -10.0)], 4.1);
    let s = g.meter.summary(true, 1.0);
    assert_eq!(s.pushes.len(), 2);
    assert_eq!(s.pushes[0].steps_to_recover, Some(1));
    assert_eq!(s.pushes[1].steps_to_recover, None);
    // A fall after the second push but before any touchdown after it (3.9 s): the
    // second push confirms the first all the same, and the fall is the second's.
    let g = synthetic_with(10.0, |_| 0.8, &[(3.2, 10.0), (3.7, -10.0)], 3.9);
    let s = g.meter.summary(true, 1.0);
    assert_eq!(s.pushes.len(), 2);
    assert_eq!(s.pushes[0].steps_to_recover, Some(1));
    assert_eq!(s.pushes[1].steps_to_recover, None);
    // Without the fall both count.
    let g = synthetic_with(10.0, |_| 0.8, &[(3.2, 10.0), (3.7, -10.0)], f64::INFINITY);
    let s = g.meter.summary(false, 1.0);
    assert_eq!(s.pushes[0].steps_to_recover, Some(1));
    assert_eq!(s.pushes[1].steps_to_recover, Some(1));
    // Off speed until 3.9 s (the command 0.5 against the gait's 0.8): the push at 3.2 s
    // is on speed at its 2nd step (4.0 s) and confirmed by 5.5 s; a fall at 5.2 s
    // leaves it unrecovered.
    let cmd = |t: f64| if t < 3.9 { 0.5 } else { 0.8 };
    let g = synthetic_with(10.0, cmd, &[(3.2, 10.0)], f64::INFINITY);
    assert_eq!(
        g.meter.summary(false, 1.0).pushes[0].steps_to_recover,
        Some(2)
    );
    let g = synthetic_with(10.0, cmd, &[(3.2, 10.0)], 5.2);
    assert_eq!(g.meter.summary(true, 1.0).pushes[0].steps_to_recover, None);
}

#[test]
fn the_bounded_series_spans_the_whole_input() {
    let mut t = Thinned::new(10);
    for i in 0..1000 {
        t.push(i);
    }
    let v = t.items();
    assert!(v.len() <= 10 && v.len() >= 5, "{v:?}");
    assert_eq!(v[0], 0);
    assert!(*v.last().unwrap() >= 800, "{v:?}");
    assert!(v.windows(2).all(|w| w[1] - w[0] == v[1] - v[0]));
}

#[test]
fn contact_hysteresis_and_bounces() {
    let mut c = ContactDetector::new([true, true]);
    let dt = 0.05;
    assert_eq!(c.update([300.0, 2.0], dt), None); // right lifts off
    assert_eq!(c.update([300.0, 20.0], dt), None); // between the thresholds
    assert_eq!(c.update([300.0, 20.0], dt), None);
    assert_eq!(c.update([300.0, 40.0], dt), Some(1));
    assert_eq!(c.update([2.0, 300.0], dt), None);
    // The left foot lands again after 50 ms in the air: a bounce, not a step.
    assert_eq!(c.update([40.0, 300.0], dt), None);
    assert_eq!(c.update([2.0, 300.0], dt), None);
    assert_eq!(c.update([2.0, 300.0], dt), None);
    assert_eq!(c.update([2.0, 300.0], dt), None);
    assert_eq!(c.update([40.0, 300.0], dt), Some(0));
    // The left foot bounces: lifts and lands again, not a step.
    assert_eq!(c.update([1.0, 300.0], dt), None);
    assert_eq!(c.update([1.0, 300.0], dt), None);
    assert_eq!(c.update([1.0, 300.0], dt), None);
    assert_eq!(c.update([60.0, 300.0], dt), None);
    assert_eq!(cost_of_transport(10.0, 300.0, 0.0), None);
    assert!((cost_of_transport(30.0, 300.0, 1.0).unwrap() - 0.1).abs() < 1e-12);
}

#[test]
fn stance_leg_angle_and_rate() {
    // Hip 1 m above and 0.1 m ahead of the foot, moving forward at 1 m/s.
    let [a, r] = stance_leg_angle(
        Vec2::new(0.1, 1.0),
        Vec2::new(1.0, 0.0),
        Vec2::ZERO,
        Vec2::ZERO,
    );
    assert!((a - 0.1f32.atan2(1.0)).abs() < 1e-6);
    assert!((r - 1.0 / 1.01).abs() < 1e-5, "{r}");
}

#[test]
fn mid_swing_crossings_with_a_refractory_time() {
    let mut m = MidSwing::default();
    assert_eq!(m.update(-0.1, 0.0), None);
    // Crossing between 0.001 s samples: -0.1 -> 0.3 crosses a quarter of the way.
    assert_eq!(m.update(0.3, 0.001), Some(0.25));
    // Back across 50 ms later: the feet hovering, no new swing.
    assert_eq!(m.update(-0.01, 0.05), None);
    assert_eq!(m.update(0.01, 0.06), None);
    // A real next swing.
    let l = m.update(-0.2, 0.4).expect("a crossing");
    assert!((l - 0.01 / 0.21).abs() < 1e-6, "{l}");
}

#[test]
fn tracking_rms_over_the_outputs() {
    let mut m = GaitMeter::new(&Params::RABBIT, 0.0, 0);
    m.add_tracking([0.1, 0.0, 0.0, 0.0]);
    m.add_tracking([0.1, 0.0, 0.2, 0.0]);
    m.add_tracking([f32::NAN, 0.0, 0.0, 0.0]); // refused
    let s = m.summary(false, 1.0);
    let o = s.tracking_rms_outputs.unwrap();
    assert!(
        (o[0] - 0.1).abs() < 1e-7 && (o[2] - 0.02f64.sqrt()).abs() < 1e-7,
        "{o:?}"
    );
    assert_eq!((o[1], o[3]), (0.0, 0.0));
    let want = ((0.01 + 0.01 + 0.04) / 8.0f64).sqrt();
    assert!((s.tracking_rms.unwrap() - want).abs() < 1e-7);
}
