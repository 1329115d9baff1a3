//! Physical parameters and the validated [`Model`] that carries them.

use core::marker::PhantomData;

use crate::error::{ModelError, ParamName};
use crate::trig::{DefaultTrig, Trig};

/// The physical parameters of the biped (SI units). Point masses: the torso's at
/// `(x0, y0)`, each thigh's `r1` below its hip along the thigh, each shank's `r2` below its
/// knee along the shank. See the crate README for the figure.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Params {
    /// Torso mass (kg).
    pub m0: f32,
    /// Mass of one thigh (kg).
    pub m1: f32,
    /// Mass of one shank (kg).
    pub m2: f32,
    /// Hip to torso centre of mass (m).
    pub r0: f32,
    /// Hip to thigh centre of mass (m), at most `l1`.
    pub r1: f32,
    /// Knee to shank centre of mass (m), at most `l2`.
    pub r2: f32,
    /// Thigh length, hip to knee (m).
    pub l1: f32,
    /// Shank length, knee to foot (m).
    pub l2: f32,
    /// Gravitational acceleration (m/s^2).
    pub g: f32,
}

impl Params {
    /// A RABBIT-scale robot: torso 12 kg, thighs 6.8 kg, shanks 3.2 kg, l1 = l2 = 0.4 m,
    /// r0 = 0.2 m, r1 = 0.163 m, r2 = 0.128 m, g = 9.81 m/s^2.
    pub const RABBIT: Params = Params {
        m0: 12.0,
        m1: 6.8,
        m2: 3.2,
        r0: 0.2,
        r1: 0.163,
        r2: 0.128,
        l1: 0.4,
        l2: 0.4,
        g: 9.81,
    };

    /// The largest value any parameter may take, in its SI unit (kg, m, m/s^2): far beyond
    /// any robot, and small enough that no product of parameters in the mass matrix or
    /// the right-hand side can overflow f32 (the largest, `l1^2 m2`, stays below 1e18).
    pub const MAX_VALUE: f32 = 1.0e6;

    /// Checks every value: positive and at most [`Params::MAX_VALUE`] (so finite), and
    /// `r1 <= l1`, `r2 <= l2`.
    pub fn validate(&self) -> Result<(), ModelError> {
        let fields = [
            (self.m0, ParamName::M0),
            (self.m1, ParamName::M1),
            (self.m2, ParamName::M2),
            (self.r0, ParamName::R0),
            (self.r1, ParamName::R1),
            (self.r2, ParamName::R2),
            (self.l1, ParamName::L1),
            (self.l2, ParamName::L2),
            (self.g, ParamName::G),
        ];
        for (v, name) in fields {
            // Written so that NaN fails.
            if !(v > 0.0 && v <= Self::MAX_VALUE) {
                return Err(ModelError::InvalidParameter(name));
            }
        }
        if self.r1 > self.l1 {
            return Err(ModelError::InvalidParameter(ParamName::R1));
        }
        if self.r2 > self.l2 {
            return Err(ModelError::InvalidParameter(ParamName::R2));
        }
        Ok(())
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f32 {
        self.m0 + 2.0 * self.m1 + 2.0 * self.m2
    }

    /// These parameters with a mass error: the point masses `m0`, `m1`, `m2` scaled by
    /// `segment_scale`, then `torso_payload_kg` (kg) added to the torso's. For a plant
    /// that differs from the model its controller was built with (`biped-sim run
    /// --segment-mass-scale`, `--torso-payload-kg`). Not validated here:
    /// [`Params::validate`] (and so [`Model::new`]) checks the result.
    pub fn with_mass_error(self, segment_scale: f32, torso_payload_kg: f32) -> Params {
        Params {
            m0: self.m0 * segment_scale + torso_payload_kg,
            m1: self.m1 * segment_scale,
            m2: self.m2 * segment_scale,
            ..self
        }
    }
}

impl Default for Params {
    fn default() -> Self {
        Params::RABBIT
    }
}

/// Products of parameters that recur in the mass matrix and right-hand side,
/// computed once at construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Derived {
    /// `m0 + 2 m1 + 2 m2`.
    pub total: f32,
    /// `2 (m1 + m2) r0`: first moment of both legs about the torso mass.
    pub legs_r0: f32,
    /// `l1 m2 + m1 r1`: first moment of one leg's thigh-dependent masses about the hip.
    pub k1: f32,
    /// `m2 r2`: first moment of one shank about the knee.
    pub k2: f32,
    /// `r0 k1`.
    pub r0k1: f32,
    /// `r0 k2`.
    pub r0k2: f32,
    /// `l1 m2 r2`.
    pub kc: f32,
    /// `m2 r2^2`: shank inertia about the knee.
    pub i2: f32,
    /// `l1^2 m2 + m1 r1^2 + m2 r2^2`: leg inertia about the hip, less its knee-angle term.
    pub i1: f32,
    /// `2 i1 + 2 (m1 + m2) r0^2`: constant part of `A[alpha][alpha]`.
    pub a_aa: f32,
}

impl Derived {
    fn new(p: &Params) -> Self {
        let k1 = p.l1 * p.m2 + p.m1 * p.r1;
        let k2 = p.m2 * p.r2;
        let i1 = p.l1 * p.l1 * p.m2 + p.m1 * p.r1 * p.r1 + p.m2 * p.r2 * p.r2;
        Derived {
            total: p.total_mass(),
            legs_r0: 2.0 * (p.m1 + p.m2) * p.r0,
            k1,
            k2,
            r0k1: p.r0 * k1,
            r0k2: p.r0 * k2,
            kc: p.l1 * p.m2 * p.r2,
            i2: p.m2 * p.r2 * p.r2,
            i1,
            a_aa: 2.0 * i1 + 2.0 * (p.m1 + p.m2) * p.r0 * p.r0,
        }
    }
}

/// The biped model: validated parameters and the trigonometric backend `T`.
///
/// Every computation is a method of this type; it holds no mutable state, so one `Model`
/// can serve any number of states, threads or interrupt priorities.
#[derive(Debug, Clone, Copy)]
pub struct Model<T: Trig = DefaultTrig> {
    pub(crate) p: Params,
    pub(crate) d: Derived,
    _trig: PhantomData<fn() -> T>,
}

impl Model<DefaultTrig> {
    /// A model with the trig backend the crate features select (see [`crate::trig`]).
    pub fn new(params: Params) -> Result<Self, ModelError> {
        Self::with_trig(params)
    }
}

impl<T: Trig> Model<T> {
    /// A model with an explicit trig backend, e.g. `Model::<trig::Minimax>::with_trig(p)`.
    pub fn with_trig(params: Params) -> Result<Self, ModelError> {
        params.validate()?;
        Ok(Model {
            p: params,
            d: Derived::new(&params),
            _trig: PhantomData,
        })
    }

    /// The parameters this model was built with.
    pub fn params(&self) -> &Params {
        &self.p
    }

    /// Sets the torso mass to `m0` (kg), recomputing only the terms that depend on it:
    /// the same model, bit for bit, as [`Model::with_trig`] of these parameters with that
    /// `m0`, for a fraction of its cost (a controller that follows an estimated payload
    /// changes it every tick). Errors as [`Params::validate`] does for `m0` (positive, at
    /// most [`Params::MAX_VALUE`]), and then leaves the model as it was.
    pub fn set_torso_mass(&mut self, m0: f32) -> Result<(), ModelError> {
        // Written so that NaN fails, as in `Params::validate`.
        if !(m0 > 0.0 && m0 <= Params::MAX_VALUE) {
            return Err(ModelError::InvalidParameter(ParamName::M0));
        }
        self.p.m0 = m0;
        // `total` is the only derived term with the torso mass in it (see `Derived::new`).
        self.d.total = self.p.total_mass();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_torso_mass_is_with_trig_of_the_changed_params() {
        let base = Params::RABBIT.with_mass_error(1.2, 0.0);
        for m0 in [
            1e-6,
            0.5,
            12.0,
            17.3,
            22.0 + 1.0 / 3.0,
            44.0,
            Params::MAX_VALUE,
        ] {
            let mut m = Model::new(base).unwrap();
            m.set_torso_mass(m0).unwrap();
            let want = Model::new(Params { m0, ..base }).unwrap();
            assert_eq!(m.p, want.p, "m0 {m0}");
            assert_eq!(m.d, want.d, "m0 {m0}");
            // Every derived term: one with m0 left out of the recomputation would differ.
            assert_eq!(m.d, Derived::new(&m.p), "m0 {m0}");
        }
        for bad in [0.0, -1.0, f32::NAN, f32::INFINITY, 2.0 * Params::MAX_VALUE] {
            let mut m = Model::new(base).unwrap();
            assert_eq!(
                m.set_torso_mass(bad),
                Err(ModelError::InvalidParameter(ParamName::M0)),
                "m0 {bad}"
            );
            assert_eq!(m.p, base, "m0 {bad}: unchanged");
            assert_eq!(m.d, Derived::new(&base), "m0 {bad}: unchanged");
        }
    }
}
