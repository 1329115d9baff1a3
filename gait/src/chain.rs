//! The model's point-mass dynamics rebuilt generically (f64 for design, f32 for control),
//! with what the model does not expose: foot Jacobians `J = dp/dq` and the
//! velocity-product accelerations `J' q'`, and the holonomic (pinned-foot) dynamics.
//!
//! Every point is `(x0, y0) - sum_k c_k u(theta_k)` with `u = (sin, cos)` and
//! `theta_k` one of the five absolute segment angles (linear in `q`, see the model's
//! crate docs), so `J = [I, -sum c_k u'(theta_k) w_k^T]` and
//! `J' q' = sum c_k u(theta_k) omega_k^2`. Then `A = sum m J^T J` and
//! `b = sum m J^T (g - J' q') + (0, 0, 0, M) + sum_feet J^T F`, which the tests check
//! against the model's own `A` and `b`.

use biped_model::{idx, Params, DOF};

use crate::real::{solve, Real};

/// Which leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leg {
    /// The left leg (`betaL`, `gammaL`).
    Left,
    /// The right leg (`betaR`, `gammaR`).
    Right,
}

impl Leg {
    /// The other leg.
    pub fn other(self) -> Leg {
        match self {
            Leg::Left => Leg::Right,
            Leg::Right => Leg::Left,
        }
    }
}

/// Absolute segment angles, as indices into [`Frame`].
const TORSO: usize = 0;
const THIGH_L: usize = 1;
const SHANK_L: usize = 2;
const THIGH_R: usize = 3;
const SHANK_R: usize = 4;

/// `d theta_k / dq` of the five absolute angles (clockwise from vertical).
const ANGLE_ROWS: [[f64; DOF]; 5] = [
    [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, -1.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0],
];

/// A point's position, velocity, Jacobian rows and `J' q'` (SI units).
#[derive(Debug, Clone, Copy)]
pub struct PointTerms<R> {
    /// Position `(x, y)` (m).
    pub pos: [R; 2],
    /// Velocity (m/s).
    pub vel: [R; 2],
    /// `d pos / dq`, rows x and y.
    pub jac: [[R; DOF]; 2],
    /// `J' q'` (m/s^2): the point's acceleration when `q'' = 0`.
    pub jdot_qd: [R; 2],
}

/// The chain's parameters in `R`.
#[derive(Debug, Clone, Copy)]
pub struct Chain<R> {
    m: [R; 3],
    r0: R,
    r1: R,
    r2: R,
    l1: R,
    l2: R,
    g: R,
}

/// A point mass: its mass (kg), the chain of `(angle index, length m)` from the torso
/// mass to it, and how many of those three entries are used.
type MassPoint<R> = (R, [(usize, R); 3], usize);

/// Sines, cosines and rates of the five absolute angles at one state.
struct Frame<R> {
    sin: [R; 5],
    cos: [R; 5],
    rate: [R; 5],
}

impl<R: Real> Chain<R> {
    /// The chain of a model's parameters.
    pub fn new(p: &Params) -> Self {
        let c = |x: f32| R::of(x as f64);
        Chain {
            m: [c(p.m0), c(p.m1), c(p.m2)],
            r0: c(p.r0),
            r1: c(p.r1),
            r2: c(p.r2),
            l1: c(p.l1),
            l2: c(p.l2),
            g: c(p.g),
        }
    }

    /// Thigh and shank lengths `(l1, l2)` (m).
    pub fn lengths(&self) -> (R, R) {
        (self.l1, self.l2)
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> R {
        self.m[0] + R::of(2.0) * (self.m[1] + self.m[2])
    }

    /// Gravity (m/s^2).
    pub fn gravity(&self) -> R {
        self.g
    }

    fn frame(q: &[R; DOF], qd: &[R; DOF]) -> Frame<R> {
        let mut f = Frame {
            sin: [R::ZERO; 5],
            cos: [R::ZERO; 5],
            rate: [R::ZERO; 5],
        };
        for (k, row) in ANGLE_ROWS.iter().enumerate() {
            let mut th = R::ZERO;
            let mut w = R::ZERO;
            for i in 0..DOF {
                if row[i] != 0.0 {
                    th += R::of(row[i]) * q[i];
                    w += R::of(row[i]) * qd[i];
                }
            }
            f.sin[k] = th.sin();
            f.cos[k] = th.cos();
            f.rate[k] = w;
        }
        f
    }

    fn point(f: &Frame<R>, q: &[R; DOF], qd: &[R; DOF], segs: &[(usize, R)]) -> PointTerms<R> {
        let mut t = PointTerms {
            pos: [q[idx::X0], q[idx::Y0]],
            vel: [qd[idx::X0], qd[idx::Y0]],
            jac: [[R::ZERO; DOF]; 2],
            jdot_qd: [R::ZERO; 2],
        };
        t.jac[0][idx::X0] = R::ONE;
        t.jac[1][idx::Y0] = R::ONE;
        for &(k, c) in segs {
            let (s, co, w) = (f.sin[k], f.cos[k], f.rate[k]);
            t.pos[0] -= c * s;
            t.pos[1] -= c * co;
            t.vel[0] -= c * co * w;
            t.vel[1] += c * s * w;
            for i in 0..DOF {
                if ANGLE_ROWS[k][i] != 0.0 {
                    let wk = R::of(ANGLE_ROWS[k][i]);
                    t.jac[0][i] -= c * co * wk;
                    t.jac[1][i] += c * s * wk;
                }
            }
            t.jdot_qd[0] += c * s * w * w;
            t.jdot_qd[1] += c * co * w * w;
        }
        t
    }

    /// The mass points `(mass, segments, number of segments used)`: torso, thighs, shanks.
    fn masses(&self) -> [MassPoint<R>; 5] {
        let z = (TORSO, R::ZERO);
        [
            (self.m[0], [z, z, z], 0),
            (self.m[1], [(TORSO, self.r0), (THIGH_L, self.r1), z], 2),
            (self.m[1], [(TORSO, self.r0), (THIGH_R, self.r1), z], 2),
            (
                self.m[2],
                [(TORSO, self.r0), (THIGH_L, self.l1), (SHANK_L, self.r2)],
                3,
            ),
            (
                self.m[2],
                [(TORSO, self.r0), (THIGH_R, self.l1), (SHANK_R, self.r2)],
                3,
            ),
        ]
    }

    /// A foot's position, velocity, Jacobian and `J' q'`.
    pub fn foot(&self, leg: Leg, q: &[R; DOF], qd: &[R; DOF]) -> PointTerms<R> {
        let f = Self::frame(q, qd);
        Self::point(&f, q, qd, &self.foot_segments(leg))
    }

    fn foot_segments(&self, leg: Leg) -> [(usize, R); 3] {
        match leg {
            Leg::Left => [(TORSO, self.r0), (THIGH_L, self.l1), (SHANK_L, self.l2)],
            Leg::Right => [(TORSO, self.r0), (THIGH_R, self.l1), (SHANK_R, self.l2)],
        }
    }

    /// The hip's position (m).
    pub fn hip(&self, q: &[R; DOF]) -> [R; 2] {
        let f = Self::frame(q, &[R::ZERO; DOF]);
        Self::point(&f, q, &[R::ZERO; DOF], &[(TORSO, self.r0)]).pos
    }

    /// The mass matrix `A(q)` and the right-hand side without moments or foot forces,
    /// `b(q, q', 0, 0)`: gravity less the velocity-product terms.
    pub fn dynamics(&self, q: &[R; DOF], qd: &[R; DOF]) -> ([[R; DOF]; DOF], [R; DOF]) {
        let f = Self::frame(q, qd);
        let mut a = [[R::ZERO; DOF]; DOF];
        let mut b = [R::ZERO; DOF];
        for (m, segs, n) in self.masses() {
            let t = Self::point(&f, q, qd, &segs[..n]);
            let force = [-m * t.jdot_qd[0], -m * (self.g + t.jdot_qd[1])];
            for i in 0..DOF {
                b[i] += t.jac[0][i] * force[0] + t.jac[1][i] * force[1];
                for j in 0..DOF {
                    a[i][j] += m * (t.jac[0][i] * t.jac[0][j] + t.jac[1][i] * t.jac[1][j]);
                }
            }
        }
        (a, b)
    }

    /// Kinetic energy `1/2 q'^T A q'` (J).
    pub fn kinetic_energy(&self, q: &[R; DOF], qd: &[R; DOF]) -> R {
        let (a, _) = self.dynamics(q, qd);
        let mut e = R::ZERO;
        for i in 0..DOF {
            for j in 0..DOF {
                e += qd[i] * a[i][j] * qd[j];
            }
        }
        R::of(0.5) * e
    }

    /// Dynamics with the `stance` foot pinned (a holonomic constraint): solves
    /// `[A -J^T; J 0] [q''; F] = [b; -J' q']` for `q''` and the ground's force `F` on the
    /// stance foot (N), under joint moments `[hipL, hipR, kneeL, kneeR]` (N m).
    /// `None` if the system is singular (straight legs).
    pub fn pinned_dynamics(
        &self,
        stance: Leg,
        q: &[R; DOF],
        qd: &[R; DOF],
        moments: &[R; 4],
    ) -> Option<([R; DOF], [R; 2])> {
        let (a, mut b) = self.dynamics(q, qd);
        for (bi, m) in b[3..].iter_mut().zip(moments) {
            *bi += *m;
        }
        let foot = self.foot(stance, q, qd);
        let mut k = [[R::ZERO; DOF + 2]; DOF + 2];
        let mut rhs = [R::ZERO; DOF + 2];
        for i in 0..DOF {
            k[i][..DOF].copy_from_slice(&a[i]);
            k[i][DOF] = -foot.jac[0][i];
            k[i][DOF + 1] = -foot.jac[1][i];
            k[DOF][i] = foot.jac[0][i];
            k[DOF + 1][i] = foot.jac[1][i];
            rhs[i] = b[i];
        }
        rhs[DOF] = -foot.jdot_qd[0];
        rhs[DOF + 1] = -foot.jdot_qd[1];
        let x = solve(k, rhs)?;
        let mut qdd = [R::ZERO; DOF];
        qdd.copy_from_slice(&x[..DOF]);
        Some((qdd, [x[DOF], x[DOF + 1]]))
    }

    /// The rigid impact of the `leg` foot with the ground: solves
    /// `A (q'+ - q'-) = J^T Lambda`, `J q'+ = 0` for the velocities just after the impact
    /// and the ground's impulse `Lambda` on that foot (N s). No relabelling.
    pub fn impact(&self, leg: Leg, q: &[R; DOF], qd: &[R; DOF]) -> Option<([R; DOF], [R; 2])> {
        let (a, _) = self.dynamics(q, qd);
        let foot = self.foot(leg, q, qd);
        let mut k = [[R::ZERO; DOF + 2]; DOF + 2];
        let mut rhs = [R::ZERO; DOF + 2];
        for i in 0..DOF {
            k[i][..DOF].copy_from_slice(&a[i]);
            k[i][DOF] = -foot.jac[0][i];
            k[i][DOF + 1] = -foot.jac[1][i];
            k[DOF][i] = foot.jac[0][i];
            k[DOF + 1][i] = foot.jac[1][i];
            for j in 0..DOF {
                rhs[i] += a[i][j] * qd[j];
            }
        }
        let x = solve(k, rhs)?;
        let mut post = [R::ZERO; DOF];
        post.copy_from_slice(&x[..DOF]);
        Some((post, [x[DOF], x[DOF + 1]]))
    }
}

/// Swaps the legs' coordinates (`betaL <-> betaR`, `gammaL <-> gammaR`): the relabelling
/// after a touchdown, so that the stance leg is always called the left one in design.
pub fn swap_legs<R: Copy>(q: &[R; DOF]) -> [R; DOF] {
    let mut s = *q;
    s.swap(idx::BETA_L, idx::BETA_R);
    s.swap(idx::GAMMA_L, idx::GAMMA_R);
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use biped_model::{FootForces, JointTorques, Model, State, Vec2};

    fn state(seed: u32) -> State {
        let mut x = seed.wrapping_mul(2654435761).max(1);
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x as f32 / u32::MAX as f32) - 0.5
        };
        let mut s = State::default();
        for v in s.q.iter_mut() {
            *v = next();
        }
        for v in s.qd.iter_mut() {
            *v = 4.0 * next();
        }
        s.q[idx::Y0] += 1.0;
        s.q[idx::GAMMA_L] = 0.3 + next().abs();
        s.q[idx::GAMMA_R] = 0.3 + next().abs();
        s
    }

    /// The chain's `A` and `b` (with moments and foot forces added through `J^T`) are the
    /// model's, at random states.
    #[test]
    fn chain_matches_the_model() {
        let model = Model::new(Params::RABBIT).unwrap();
        let chain = Chain::<f64>::new(&Params::RABBIT);
        for seed in 1..200 {
            let s = state(seed);
            let q = s.q.map(|v| v as f64);
            let qd = s.qd.map(|v| v as f64);
            let m = JointTorques::from_array([3.0, -5.0, 7.0, 11.0]);
            let f = FootForces {
                left: Vec2::new(40.0, 150.0),
                right: Vec2::new(-20.0, 90.0),
            };
            let t = model.trig_terms(&s.q);
            let a_model = model.mass_matrix(&t).to_dense();
            let b_model = model.rhs(&t, &s.qd, &m, &f);
            let (a, mut b) = chain.dynamics(&q, &qd);
            for (bi, mi) in b[3..].iter_mut().zip(m.to_array()) {
                *bi += mi as f64;
            }
            for (leg, force) in [(Leg::Left, f.left), (Leg::Right, f.right)] {
                let foot = chain.foot(leg, &q, &qd);
                for (i, bi) in b.iter_mut().enumerate() {
                    *bi += foot.jac[0][i] * force.x as f64 + foot.jac[1][i] * force.y as f64;
                }
            }
            for i in 0..DOF {
                for j in 0..DOF {
                    let d = (a[i][j] - a_model[i][j] as f64).abs();
                    assert!(d < 1e-4 * (1.0 + a[i][j].abs()), "A[{i}][{j}] {seed}");
                }
                let d = (b[i] - b_model[i] as f64).abs();
                assert!(
                    d < 2e-3 * (1.0 + b[i].abs()),
                    "b[{i}] {} {} {seed}",
                    b[i],
                    b_model[i]
                );
            }
        }
    }

    /// The foot Jacobian and `J' q'` agree with finite differences of the model's own
    /// kinematics (positions, then velocities along the motion).
    #[test]
    fn foot_jacobian_matches_model_kinematics() {
        let model = Model::new(Params::RABBIT).unwrap();
        let chain = Chain::<f64>::new(&Params::RABBIT);
        for seed in 1..50 {
            let s = state(seed);
            let q = s.q.map(|v| v as f64);
            let qd = s.qd.map(|v| v as f64);
            let k = model.kinematics(&s).unwrap();
            for (leg, mk) in [(Leg::Left, k.left.foot), (Leg::Right, k.right.foot)] {
                let t = chain.foot(leg, &q, &qd);
                assert!((t.pos[0] - mk.pos.x as f64).abs() < 1e-5);
                assert!((t.pos[1] - mk.pos.y as f64).abs() < 1e-5);
                assert!((t.vel[0] - mk.vel.x as f64).abs() < 1e-4);
                assert!((t.vel[1] - mk.vel.y as f64).abs() < 1e-4);
                // J' q' = d/dt (J q') at q'' = 0: difference the velocity along q'.
                let h = 1e-6;
                let q2: [f64; DOF] = core::array::from_fn(|i| q[i] + h * qd[i]);
                let t2 = chain.foot(leg, &q2, &qd);
                for r in 0..2 {
                    let fd = (t2.vel[r] - t.vel[r]) / h;
                    assert!((fd - t.jdot_qd[r]).abs() < 1e-3 * (1.0 + fd.abs()), "{fd}");
                }
                for i in 0..DOF {
                    let mut qp = q;
                    qp[i] += h;
                    let tp = chain.foot(leg, &qp, &qd);
                    for r in 0..2 {
                        let fd = (tp.pos[r] - t.pos[r]) / h;
                        assert!((fd - t.jac[r][i]).abs() < 1e-5);
                    }
                }
            }
        }
    }

    /// With the stance foot pinned, its acceleration `J q'' + J' q'` is ~0, and the
    /// result solves the model's own `A q'' = b` with the returned force.
    #[test]
    fn pinned_dynamics_keeps_the_stance_foot_still() {
        let model = Model::new(Params::RABBIT).unwrap();
        let chain = Chain::<f64>::new(&Params::RABBIT);
        for seed in 1..100 {
            let s = state(seed);
            let q = s.q.map(|v| v as f64);
            let qd = s.qd.map(|v| v as f64);
            let m = [10.0, -20.0, 15.0, 5.0];
            for leg in [Leg::Left, Leg::Right] {
                let (qdd, f) = chain.pinned_dynamics(leg, &q, &qd, &m).unwrap();
                let t = chain.foot(leg, &q, &qd);
                for r in 0..2 {
                    let acc: f64 =
                        (0..DOF).map(|i| t.jac[r][i] * qdd[i]).sum::<f64>() + t.jdot_qd[r];
                    assert!(acc.abs() < 1e-8, "foot acceleration {acc}");
                }
                // The model's forward dynamics with that force gives the same q''.
                let force = Vec2::new(f[0] as f32, f[1] as f32);
                let ff = match leg {
                    Leg::Left => FootForces {
                        left: force,
                        right: Vec2::ZERO,
                    },
                    Leg::Right => FootForces {
                        left: Vec2::ZERO,
                        right: force,
                    },
                };
                let mt = JointTorques::from_array(m.map(|v| v as f32));
                let qdd_model = model.forward_dynamics(&s, &mt, &ff).unwrap();
                for i in 0..DOF {
                    let d = (qdd[i] - qdd_model[i] as f64).abs();
                    assert!(
                        d < 2e-2 * (1.0 + qdd[i].abs()),
                        "{i}: {} {}",
                        qdd[i],
                        qdd_model[i]
                    );
                }
            }
        }
    }

    /// The rigid impact stops the foot and never adds kinetic energy (impact map:
    /// post-impact kinetic energy <= pre-impact).
    #[test]
    fn impact_stops_the_foot_and_dissipates() {
        let chain = Chain::<f64>::new(&Params::RABBIT);
        for seed in 1..200 {
            let s = state(seed);
            let q = s.q.map(|v| v as f64);
            let qd = s.qd.map(|v| v as f64);
            let (post, _) = chain.impact(Leg::Right, &q, &qd).unwrap();
            let foot = chain.foot(Leg::Right, &q, &post);
            assert!(foot.vel[0].abs() < 1e-9 && foot.vel[1].abs() < 1e-9);
            let before = chain.kinetic_energy(&q, &qd);
            let after = chain.kinetic_energy(&q, &post);
            assert!(after <= before * (1.0 + 1e-12), "{after} > {before}");
        }
    }
}
