//! Host-side gait generator for the planar biped: periodic walking gaits as hybrid-zero-
//! dynamics virtual constraints (degree-5 Bezier polynomials in the stance-foot-to-hip
//! angle), found by a penalty Levenberg-Marquardt on the pinned-foot zero dynamics with
//! the rigid impact map, validated on the compliant plant under the controller the
//! firmware would run, and written as a `no_std` table.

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
