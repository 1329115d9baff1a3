//! Simulated time: integer nanoseconds from the start of the world, as the firmware
//! counts integer microseconds. Every instant and interval on the timeline (periods,
//! phases, delays, fault windows, bus transmissions) is an exact count, so that two
//! events at the same instant compare equal without an epsilon. Floating seconds
//! appear only at the edges: the command line, the configuration in seconds, the CSV
//! trace and the JSON summary.

/// Nanoseconds per second.
pub const NS_PER_S: u64 = 1_000_000_000;
/// Nanoseconds per millisecond.
pub const NS_PER_MS: u64 = 1_000_000;
/// Nanoseconds per microsecond.
pub const NS_PER_US: u64 = 1_000;

/// Seconds (at an edge: a flag, a configuration value) as nanoseconds, rounded to the
/// nearest. Negative values and NaN give 0, values past `u64::MAX` ns (584 years) and
/// `+inf` give `u64::MAX`: "never" for the end of a window.
pub fn ns_from_secs(seconds: f64) -> u64 {
    // `as` saturates and maps NaN to 0.
    (seconds * NS_PER_S as f64).round() as u64
}

/// Nanoseconds as seconds, for output (the nearest `f64`).
pub fn secs_from_ns(ns: u64) -> f64 {
    ns as f64 / NS_PER_S as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_convert_exactly_at_the_edges() {
        assert_eq!(ns_from_secs(1e-3), NS_PER_MS);
        assert_eq!(ns_from_secs(0.6e-3), 600 * NS_PER_US);
        assert_eq!(ns_from_secs(2.002), 2_002 * NS_PER_MS);
        assert_eq!(ns_from_secs(-1.0), 0);
        assert_eq!(ns_from_secs(f64::NAN), 0);
        assert_eq!(ns_from_secs(f64::INFINITY), u64::MAX);
        assert_eq!(secs_from_ns(2_888 * NS_PER_US), 0.002888);
        assert_eq!(secs_from_ns(NS_PER_MS), 1e-3);
    }
}
