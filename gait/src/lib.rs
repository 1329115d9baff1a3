//! Host-side gait generator for the planar biped: periodic walking gaits as hybrid-zero-
//! dynamics virtual constraints (degree-5 Bezier polynomials in the stance-foot-to-hip
//! angle), found by a penalty Levenberg-Marquardt on the pinned-foot zero dynamics with
//! the rigid impact map, validated on the compliant plant under the controller the
//! firmware would run, and written as a `no_std` table.

// The numeric kernels index several small arrays in lockstep (rows of A, J and b):
// index loops say that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]
// `!(x > y)` is deliberate throughout: it is also true when x is NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod bezier;
pub mod chain;
pub mod hzd;
pub mod library;
pub mod optimize;
pub mod plant;
pub mod real;

/// The committed gait table (`gait/generated/gait_table.rs`), as the firmware will
/// `include!` it.
pub mod table {
    include!("../generated/gait_table.rs");
}
