//! Compliant ground contact at the feet.
//!
//! The ground is the line `y = ground_height`. A foot below it is pushed up by a linear
//! spring-damper on the penetration depth `d`, clamped so that it never pulls:
//! `Fn = max(0, k d - c vy)`. Tangentially, Coulomb friction regularised by a linear ramp:
//! `Ft = -mu Fn clamp(vx / v_slip, -1, 1)`, viscous below the slip velocity `v_slip` so the
//! force is continuous through `vx = 0`.
//!
//! Both are dissipative: with the spring's energy `1/2 k d^2` counted, the total energy of
//! the robot on the ground never increases (the damper takes `c vy^2`; where the clamp
//! holds `Fn` at zero the foot is rising, so the spring energy is released to no one).
//! The price of the regularisation is creep: a foot carrying a tangential force `rho mu Fn`
//! (`rho < 1`) slides at `rho v_slip`.

use crate::error::{all_finite, InputKind, ModelError};
use crate::kinematics::Point;
use crate::types::{FootForces, Vec2};

/// Parameters of the ground and the contact law (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct GroundContact {
    /// Normal stiffness `k` (N/m) per foot.
    pub stiffness: f32,
    /// Normal damping `c` (N s/m) per foot.
    pub damping: f32,
    /// Coulomb friction coefficient `mu`.
    pub friction: f32,
    /// Slip velocity `v_slip` (m/s) below which friction is viscous.
    pub slip_velocity: f32,
    /// Height of the ground (m).
    pub ground_height: f32,
}

impl GroundContact {
    /// A stiff, well-damped floor for the RABBIT-scale robot: `k = 1e5 N/m` (1.6 mm static
    /// sink per foot on two feet), `c = 1500 N s/m` (damping ratio about 0.6 against half the
    /// robot's mass), `mu = 0.8`, `v_slip = 0.01 m/s`, ground at `y = 0`.
    ///
    /// The step size is bounded by friction, not by the spring: below `v_slip` friction is
    /// a damper of `mu Fn / v_slip` on the foot, whose effective mass with point masses is
    /// only about 0.4 kg, so explicit integrators need
    /// `dt < 2.8 * 0.4 kg * v_slip / (mu Fn)` (RK4; 2 instead of 2.8 for semi-implicit
    /// Euler): `dt <= 50 us` with the robot's weight on one foot, or
    /// [`crate::Integrator::Rk4ImplicitFriction`], which integrates the friction
    /// implicitly and is stable at 0.25 ms. A larger `v_slip` allows
    /// a proportionally larger step but creeps more (a foot carrying a tangential load of
    /// `rho mu Fn` slides at `rho v_slip`).
    pub const DEFAULT: GroundContact = GroundContact {
        stiffness: 1.0e5,
        damping: 1500.0,
        friction: 0.8,
        slip_velocity: 0.01,
        ground_height: 0.0,
    };

    /// Checks the parameters: finite; stiffness, slip velocity positive; damping and
    /// friction not negative.
    pub fn validate(&self) -> Result<(), ModelError> {
        let ok = all_finite(&[
            self.stiffness,
            self.damping,
            self.friction,
            self.slip_velocity,
            self.ground_height,
        ]) && self.stiffness > 0.0
            && self.damping >= 0.0
            && self.friction >= 0.0
            && self.slip_velocity > 0.0;
        if ok {
            Ok(())
        } else {
            Err(ModelError::NonFiniteInput(InputKind::Step))
        }
    }

    /// Penetration depth of a point (m), zero above the ground. NaN if the point's height
    /// (or the ground's) is NaN: an unknown height is not "above the ground", and the
    /// NaN reaches the checked entry points that use the depth, which report it.
    #[inline]
    pub fn depth(&self, p: &Point) -> f32 {
        let d = self.ground_height - p.pos.y;
        // Written so that NaN fails the test and passes through.
        if d <= 0.0 {
            0.0
        } else {
            d
        }
    }

    /// The ground's force on a foot at `p` (N). Like [`GroundContact::depth`], it never
    /// turns a NaN into "no contact": a NaN height, or a NaN velocity of a foot in
    /// contact, gives a NaN force. The contact parameters are not checked here (see
    /// [`GroundContact::validate`]); the model's checked entry points check them.
    #[inline]
    pub fn force(&self, p: &Point) -> Vec2 {
        let d = self.depth(p);
        // NaN fails both tests and goes on into the force.
        if d <= 0.0 {
            return Vec2::ZERO;
        }
        let normal = self.stiffness * d - self.damping * p.vel.y;
        if normal <= 0.0 {
            // The damper would pull the rising foot down: contact lets go instead.
            return Vec2::ZERO;
        }
        // `clamp` keeps a NaN ratio NaN (its bounds are constants: it cannot panic).
        let ramp = (p.vel.x / self.slip_velocity).clamp(-1.0, 1.0);
        Vec2::new(-self.friction * normal * ramp, normal)
    }

    /// Forces on both feet `[left, right]`.
    #[inline]
    pub fn foot_forces(&self, feet: &[Point; 2]) -> FootForces {
        FootForces {
            left: self.force(&feet[0]),
            right: self.force(&feet[1]),
        }
    }

    /// Energy stored in the contact springs, `sum 1/2 k d^2` (J).
    pub fn spring_energy(&self, feet: &[Point; 2]) -> f32 {
        let e = |p: &Point| {
            let d = self.depth(p);
            0.5 * self.stiffness * d * d
        };
        e(&feet[0]) + e(&feet[1])
    }
}

impl Default for GroundContact {
    fn default() -> Self {
        GroundContact::DEFAULT
    }
}
