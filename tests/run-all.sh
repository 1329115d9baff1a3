#!/usr/bin/env bash
# Runs every test of the workspace: formatting and lints, the Rust test suites, the
# cross-builds for the Cortex-M4F, the QEMU images (model instruction counts and the
# firmware standing in closed loop on the emulated MCU), the Python tests against
# the socketcand server and the in-process Python package's tests. Installs what it needs (apt packages, a Python venv) itself;
# idempotent and quick when everything is already there.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

step() { printf '\n==> %s\n' "$*"; }

# --- toolchains --------------------------------------------------------------------
APT_PKGS=(rustc-web cargo-web rust-web-src lld-22 qemu-system-arm)
missing=()
for p in "${APT_PKGS[@]}"; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    step "installing ${missing[*]}"
    if [ "$(id -u)" -ne 0 ]; then
        echo "need root to apt-get install ${missing[*]}" >&2
        exit 1
    fi
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# Debian's rustc has the thumbv7em library sources; rustup's host toolchain does the rest.
thumb_cargo() {
    PATH=/usr/bin:$PATH RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 \
        CARGO_TARGET_DIR="$ROOT/target/thumb" \
        /usr/bin/cargo "$@" -Zbuild-std=core --target thumbv7em-none-eabihf
}

# --- host: format, lints, tests ----------------------------------------------------
step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy"
cargo clippy --workspace --all-targets -- -D warnings
# The Python package's crate is its own workspace (a PyO3 extension module links only
# into Python): formatted and linted here on its own.
cargo fmt --manifest-path python/Cargo.toml -- --check
cargo clippy --manifest-path python/Cargo.toml --all-targets -- -D warnings
cargo clippy -p biped-model --all-targets --all-features -- -D warnings
cargo clippy -p biped-firmware --all-targets --features sim -- -D warnings
cargo clippy -p biped-host-sim -p biped-tests --all-targets \
    --features biped-host-sim/socketcan,biped-tests/socketcan -- -D warnings

step "cargo doc (every feature, so that feature-gated items resolve; warnings are errors)"
# A broken intra-doc link or stray HTML in a doc comment fails here, so docs cannot drift.
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --workspace --all-features

step "cargo test (workspace, default features)"
cargo test --workspace

step "cargo test (biped-model, every trig backend)"
cargo test -p biped-model --all-features

step "model random campaign, long (every public entry point, hostile inputs; about 1 minute)"
cargo test -p biped-model --all-features --test campaign -- --ignored --nocapture

step "Minimax sin/cos against f64 over all 2^32 f32 inputs (about 3 minutes)"
cargo test -p biped-model --lib trig::minimax -- --ignored exhaustive --nocapture

step "cargo test (biped-firmware with its simulation plant: faults, closed loop)"
cargo test -p biped-firmware --features sim

step "firmware random campaigns, long (protocol decoders, CanLink, Robot on hostile HALs; about 1 minute)"
cargo test -p biped-firmware --test campaign -- --ignored --nocapture --test-threads 1

step "fault tolerance in closed loop, 20 seeds x 60 s (10 % and 20 % frame loss, bursts; about 30 s)"
cargo test -p biped-tests --test host_sim_fault_tolerance -- --ignored --nocapture

step "walking, 20 seeds x 1000 steps at 0.8 m/s with noise: the firmware on its SimHal (about 1 minute), then through biped-sim's bus (about 2 minutes)"
cargo test --release -p biped-firmware --features sim --test walk_closed_loop report_1000_steps_20_seeds -- --ignored --nocapture
cargo test --release -p biped-tests --test host_sim_walking walks_1000_steps_at_0_8_mps_for_20_seeds -- --ignored --nocapture

step "SocketCAN backend on vcan0 (where the kernel has vcan)"
cargo build -p biped-tests --features socketcan --tests
if [ ! -e /sys/class/net/vcan0 ] && [ "$(id -u)" -eq 0 ]; then
    { modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0; } 2>/dev/null || true
fi
if [ -e /sys/class/net/vcan0 ]; then
    cargo test -p biped-tests --features socketcan --test host_sim_socketcan -- --ignored
else
    echo "NOT RUN: the SocketCAN bridge test (host_sim_socketcan): this kernel has no vcan0"
fi

# --- Cortex-M4F cross-builds ---------------------------------------------------------
step "cross-build biped-model for thumbv7em-none-eabihf, every backend"
thumb_cargo build --release -p biped-model
for f in libm micromath; do
    thumb_cargo build --release -p biped-model --features "$f"
done
step "cross-build biped-firmware for thumbv7em-none-eabihf, with and without defmt"
thumb_cargo build --release -p biped-firmware
thumb_cargo build --release -p biped-firmware --features defmt

# --- QEMU images ---------------------------------------------------------------------
step "QEMU mps2-an386 images"
bash firmware/qemu/run.sh

step "processor-in-the-loop: firmware_pil on QEMU, SLCAN over its UART to biped-sim, 10 s with a 5 N s push, against SIL"
bash firmware/qemu/pil.sh

step "processor-in-the-loop with 1 % of the lines to the MCU garbled (counted, still standing)"
PIL_GARBAGE=0.01 bash firmware/qemu/pil.sh

# --- Python tests against the socketcand server ---------------------------------------
step "Python tests (pytest + python-can)"
bash tests/python/run.sh

step "Python package biped_sim: build into .venv, in-process python-can interface and numpy model tests"
bash python/run-tests.sh

step "all tests passed"
