//! The main job's result, pinned: the default `biped-sim run` (scenario push, seed 1,
//! 10 s) writes the same `trace.csv`, byte for byte, as when this digest was taken.
//! Refactors of the model, the plant, the bus, the protocol or the firmware's standing
//! path must keep every bit of it. A change that means to move the results (new physics,
//! new control) updates [`DEFAULT_RUN_TRACE_FNV1A64`] with the digest this test prints,
//! and says so in its commit.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_biped-sim");

/// FNV-1a (64-bit) of the default run's `trace.csv`.
const DEFAULT_RUN_TRACE_FNV1A64: u64 = 0xfdc7_5fa7_1105_252d;

fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[test]
fn fnv1a64_is_the_published_function() {
    // The FNV-1a reference values for "" and "a".
    assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
    assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
}

#[test]
fn the_default_run_writes_the_pinned_trace() {
    let out = std::env::temp_dir().join(format!("biped-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let status = Command::new(BIN)
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .status()
        .expect("start biped-sim");
    assert!(status.success(), "biped-sim run: {status}");
    let trace = std::fs::read(out.join("trace.csv")).expect("trace.csv");
    let _ = std::fs::remove_dir_all(&out);
    // 10 s at every period: a header and 10,000 rows.
    assert_eq!(trace.iter().filter(|&&b| b == b'\n').count(), 10_001);
    let digest = fnv1a64(&trace);
    assert_eq!(
        digest, DEFAULT_RUN_TRACE_FNV1A64,
        "the default run's trace.csv changed (FNV-1a 0x{digest:016x}): if this change means \
         to move the results, pin the new digest and say so in the commit"
    );
}
