//! Hand-unrolled LDL^T factorisation and solve of the 7x7 mass matrix.
//!
//! The coordinates are eliminated in the order gammaL, betaL, gammaR, betaR, alpha, y0, x0.
//! A leg's joints couple only to each other and to the floating base, so in this order the
//! factor has no fill-in beyond the dense base block: 15 multipliers instead of 21, no
//! pivoting (A is positive definite), and straight-line code with no runtime indices.

use crate::error::ModelError;
use crate::mass_matrix::MassMatrix;
use crate::types::{idx, Coords};

/// `L D L^T` of a [`MassMatrix`] in the elimination order above. `lij` is the unit lower
/// factor's entry (row i, column j) in that order; `dinv` holds `1 / D`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Ldl {
    l10: f32,
    l32: f32,
    l40: f32,
    l41: f32,
    l42: f32,
    l43: f32,
    l50: f32,
    l51: f32,
    l52: f32,
    l53: f32,
    l54: f32,
    l60: f32,
    l61: f32,
    l62: f32,
    l63: f32,
    l64: f32,
    l65: f32,
    dinv: [f32; 7],
}

/// Whether pivot `d` with inverse `inv = 1 / d` is usable: positive (NaN fails too) with
/// a normal inverse, so that the pivot is finite as well (an infinite one has the inverse
/// 0) and [`Ldl::pivots`] recovers it without overflow.
#[inline(always)]
fn pivot_ok(d: f32, inv: f32) -> bool {
    d > 0.0 && inv.is_normal()
}

impl MassMatrix {
    /// Factorises `A = L D L^T`; an error if a pivot is not positive and finite (a NaN
    /// or infinite entry of `A` reaches its row's pivot, so that is caught too).
    #[inline]
    pub fn factor(&self) -> Result<Ldl, ModelError> {
        let (ldl, d) = self.factor_raw();
        // The first bad pivot in elimination order; what comes after it was computed from
        // garbage but is discarded. (d2 is d0: A[gr][gr] == A[gl][gl].)
        for (k, (&d, &inv)) in d.iter().zip(&ldl.dinv).enumerate() {
            if !pivot_ok(d, inv) {
                return Err(ModelError::NotPositiveDefinite(k as u8));
            }
        }
        Ok(ldl)
    }

    /// The factor and the pivots `D` (elimination order), without any test: `dinv` is
    /// `1 / D` whatever `D` is. Always inlined: the forward dynamics build, factorise and
    /// solve in one straight-line body, so that neither the matrix nor the factor goes to
    /// memory, and test the pivots together with the result (see
    /// `Model::solve_dynamics`).
    #[inline(always)]
    pub(crate) fn factor_raw(&self) -> (Ldl, [f32; 7]) {
        let a = self;
        // Elimination order: 0 gl, 1 bl, 2 gr, 3 br, 4 alpha, 5 y, 6 x.
        // Rows 0..3: the two leg blocks, independent of each other.
        let d0 = a.gg;
        let i0 = 1.0 / d0;
        let l10 = a.bl_gl * i0;
        let d1 = a.bl_bl - l10 * a.bl_gl;
        let i1 = 1.0 / d1;
        let i2 = i0;
        let l32 = a.br_gr * i2;
        let d3 = a.br_br - l32 * a.br_gr;
        let i3 = 1.0 / d3;

        // Row 4: alpha. u4k = L4k * Dk.
        let u40 = a.a_gl;
        let l40 = u40 * i0;
        let u41 = a.a_bl - l40 * a.bl_gl;
        let l41 = u41 * i1;
        let u42 = a.a_gr;
        let l42 = u42 * i2;
        let u43 = a.a_br - l42 * a.br_gr;
        let l43 = u43 * i3;
        let d4 = a.a_a - (l40 * u40 + l41 * u41 + l42 * u42 + l43 * u43);
        let i4 = 1.0 / d4;

        // Row 5: y0.
        let u50 = a.y_gl;
        let l50 = u50 * i0;
        let u51 = a.y_bl - l50 * a.bl_gl;
        let l51 = u51 * i1;
        let u52 = a.y_gr;
        let l52 = u52 * i2;
        let u53 = a.y_br - l52 * a.br_gr;
        let l53 = u53 * i3;
        let u54 = a.y_a - (l50 * u40 + l51 * u41 + l52 * u42 + l53 * u43);
        let l54 = u54 * i4;
        let d5 = a.xx - (l50 * u50 + l51 * u51 + l52 * u52 + l53 * u53 + l54 * u54);
        let i5 = 1.0 / d5;

        // Row 6: x0. A[x][y] is zero; the fill comes from the eliminated coordinates.
        let u60 = a.x_gl;
        let l60 = u60 * i0;
        let u61 = a.x_bl - l60 * a.bl_gl;
        let l61 = u61 * i1;
        let u62 = a.x_gr;
        let l62 = u62 * i2;
        let u63 = a.x_br - l62 * a.br_gr;
        let l63 = u63 * i3;
        let u64 = a.x_a - (l60 * u40 + l61 * u41 + l62 * u42 + l63 * u43);
        let l64 = u64 * i4;
        let u65 = -(l60 * u50 + l61 * u51 + l62 * u52 + l63 * u53 + l64 * u54);
        let l65 = u65 * i5;
        let d6 = a.xx - (l60 * u60 + l61 * u61 + l62 * u62 + l63 * u63 + l64 * u64 + l65 * u65);
        let i6 = 1.0 / d6;

        let ldl = Ldl {
            l10,
            l32,
            l40,
            l41,
            l42,
            l43,
            l50,
            l51,
            l52,
            l53,
            l54,
            l60,
            l61,
            l62,
            l63,
            l64,
            l65,
            dinv: [i0, i1, i2, i3, i4, i5, i6],
        };
        (ldl, [d0, d1, d0, d3, d4, d5, d6])
    }
}

impl Ldl {
    /// Solves `A x = b`.
    #[inline]
    pub fn solve(&self, b: &Coords) -> Coords {
        self.solve_inline(b)
    }

    /// [`Ldl::solve`], always inlined (see [`MassMatrix::factor_raw`]).
    #[inline(always)]
    pub(crate) fn solve_inline(&self, b: &Coords) -> Coords {
        let s = self;
        let [i0, i1, i2, i3, i4, i5, i6] = s.dinv;
        // Forward substitution, L z = P b.
        let z0 = b[idx::GAMMA_L];
        let z1 = b[idx::BETA_L] - s.l10 * z0;
        let z2 = b[idx::GAMMA_R];
        let z3 = b[idx::BETA_R] - s.l32 * z2;
        let z4 = b[idx::ALPHA] - (s.l40 * z0 + s.l41 * z1 + s.l42 * z2 + s.l43 * z3);
        let z5 = b[idx::Y0] - (s.l50 * z0 + s.l51 * z1 + s.l52 * z2 + s.l53 * z3 + s.l54 * z4);
        let z6 = b[idx::X0]
            - (s.l60 * z0 + s.l61 * z1 + s.l62 * z2 + s.l63 * z3 + s.l64 * z4 + s.l65 * z5);
        // Diagonal, then back substitution, L^T x = D^-1 z.
        let x6 = z6 * i6;
        let x5 = z5 * i5 - s.l65 * x6;
        let x4 = z4 * i4 - (s.l54 * x5 + s.l64 * x6);
        let x3 = z3 * i3 - (s.l43 * x4 + s.l53 * x5 + s.l63 * x6);
        let x2 = z2 * i2 - (s.l32 * x3 + s.l42 * x4 + s.l52 * x5 + s.l62 * x6);
        let x1 = z1 * i1 - (s.l41 * x4 + s.l51 * x5 + s.l61 * x6);
        let x0 = z0 * i0 - (s.l10 * x1 + s.l40 * x4 + s.l50 * x5 + s.l60 * x6);
        let mut x = [0.0; 7];
        x[idx::GAMMA_L] = x0;
        x[idx::BETA_L] = x1;
        x[idx::GAMMA_R] = x2;
        x[idx::BETA_R] = x3;
        x[idx::ALPHA] = x4;
        x[idx::Y0] = x5;
        x[idx::X0] = x6;
        x
    }

    /// The pivots `D` in elimination order (gammaL, betaL, gammaR, betaR, alpha, y0, x0).
    pub fn pivots(&self) -> [f32; 7] {
        let mut d = [0.0; 7];
        for (d, i) in d.iter_mut().zip(self.dinv) {
            *d = 1.0 / i;
        }
        d
    }
}
