#!/usr/bin/env bash
# biped-model side by side with Pinocchio 4.1 (C++), on this machine, in one run.
#
#   bash bench/pinocchio/run.sh
#
# Not part of tests/run-all.sh: it downloads the `pin` 4.1.0 and `cmeel-eigen` 3.4.1 wheels
# from PyPI (Pinocchio's and Eigen's headers and libraries) into a venv, and takes minutes.
#  1. `cargo run --example pinocchio_reference` writes 512 random states, moments, foot
#     forces and our q'' and times our scalar and batch forward dynamics (best of 200
#     interleaved rounds, ns per state), twice: built for the default x86-64 target (what
#     `cargo build` gives; the batch picks AVX2 at run time) and with
#     `-C target-cpu=native`, the ISA Pinocchio is built for (like for like); the two
#     builds' q'' must be the same bits (checked);
#  2. g++ -O3 -march=native builds biped.cpp, the same biped in Pinocchio (point masses,
#     planar root, two 2-joint legs), which checks that its q'' agrees with ours at those
#     states (double and float) and times aba (LOCAL, WORLD) and crba + Cholesky + solve +
#     nonLinearEffects, float and double, the same way;
#  3. the criterion bench of the batch (`cargo bench --bench batch`, default target);
#  4. a table of every route and the ratios to Pinocchio's fastest float route, for both
#     builds of ours, each labelled.
# Environment: PIN_VENV (default target/pinocchio/venv). RUSTFLAGS is not used: the
# default build runs without it, the native one with "-C target-cpu=native" (in
# target/native, so the two builds do not evict each other).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cd "$root"
work="$root/target/pinocchio"
venv="${PIN_VENV:-$work/venv}"
mkdir -p "$work"

# ---- Pinocchio and Eigen from PyPI --------------------------------------------------------
if ! command -v g++ >/dev/null 2>&1; then
    if [[ "$(id -u)" == 0 ]]; then
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends g++ ||
            { apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends g++; }
    else
        echo "run.sh: g++ missing (sudo apt-get install g++)" >&2
        exit 1
    fi
fi
if [[ ! -x "$venv/bin/python" ]]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q pin==4.1.0 cmeel-eigen==3.4.1
prefix="$("$venv/bin/python" -c 'import cmeel, sys; print(cmeel.__path__[0] + ".prefix")' 2>/dev/null ||
    echo "$(echo "$venv"/lib/python*/site-packages)/cmeel.prefix")"
[[ -f "$prefix/include/pinocchio/algorithm/aba.hpp" && -f "$prefix/include/eigen3/Eigen/Core" ]] ||
    { echo "run.sh: Pinocchio or Eigen headers not found under $prefix" >&2; exit 1; }

# ---- our reference data and timings -------------------------------------------------------
echo "=== biped-model, default x86-64 target: reference states and timings"
env -u RUSTFLAGS cargo run --quiet --release -p biped-model --example pinocchio_reference -- \
    "$work/states.txt" | tee "$work/ours.txt"
echo "=== biped-model, -C target-cpu=native (Pinocchio's -march=native): timings"
RUSTFLAGS="-C target-cpu=native" CARGO_TARGET_DIR="$root/target/native" \
    cargo run --quiet --release -p biped-model --example pinocchio_reference -- \
    "$work/states-native.txt" | sed 's/^ours_/native_/' | tee "$work/ours-native.txt"
cmp -s "$work/states.txt" "$work/states-native.txt" ||
    { echo "run.sh: the native build's q'' differs from the default build's" >&2; exit 1; }
echo "the native build's q'' at the 512 states: the same bits as the default build's"

# ---- Pinocchio ----------------------------------------------------------------------------
echo "=== Pinocchio $("$venv/bin/python" -c 'import importlib.metadata as m; print(m.version("pin"))'): build"
# One translation unit of Pinocchio templates for two scalar types: minutes of g++, so it is
# rebuilt only when biped.cpp is newer than the program.
[[ "$work/biped" -nt bench/pinocchio/biped.cpp ]] ||
g++ -O3 -march=native -std=c++17 -DNDEBUG \
    -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
    -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
    -I"$prefix/include" -I"$prefix/include/eigen3" \
    bench/pinocchio/biped.cpp -o "$work/biped" \
    -L"$prefix/lib" -lpinocchio_default -Wl,-rpath,"$prefix/lib"
echo "=== Pinocchio: agreement and timings"
"$work/biped" "$work/states.txt" | tee "$work/pinocchio.txt"

# ---- criterion ----------------------------------------------------------------------------
echo "=== criterion: cargo bench -p biped-model --bench batch"
env -u RUSTFLAGS cargo bench --quiet -p biped-model --bench batch 2>&1 |
    grep -E "^forward|^batch path|time:|thrpt:"

# ---- table --------------------------------------------------------------------------------
echo
echo "=== forward dynamics, ns per state (best of 200 rounds; $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) cores)"
awk '
    { v[$1] = $2 }
    END {
        fastest = v["pinocchio_float_crba_world_ns"]
        split("aba_local aba_world crba_world crba_local", r, " ")
        for (i in r) {
            k = "pinocchio_float_" r[i] "_ns"
            if (v[k] < fastest) fastest = v[k]
        }
        printf "%-70s %8s %14s\n", "route", "ns", "vs Pinocchio"
        printf "%-70s %8.1f %13.1fx\n", "biped-model forward_dynamics (f32), default target", v["ours_scalar_ns"], fastest / v["ours_scalar_ns"]
        printf "%-70s %8.1f %13.1fx\n", "biped-model forward_dynamics (f32), target-cpu=native", v["native_scalar_ns"], fastest / v["native_scalar_ns"]
        printf "%-70s %8.1f %13.1fx\n", "biped-model forward_dynamics_batch (" v["ours_batch_path"] "), default target, per state", v["ours_batch_ns"], fastest / v["ours_batch_ns"]
        printf "%-70s %8.1f %13.1fx\n", "biped-model batch, portable path (SSE2), default target, per state", v["ours_batch_portable_ns"], fastest / v["ours_batch_portable_ns"]
        printf "%-70s %8.1f %13.1fx\n", "biped-model forward_dynamics_batch, target-cpu=native, per state", v["native_batch_ns"], fastest / v["native_batch_ns"]
        split("float double", s, " ")
        for (j = 1; j <= 2; j++) {
            printf "%-70s %8.1f\n", "Pinocchio aba LOCAL (" s[j] ")", v["pinocchio_" s[j] "_aba_local_ns"]
            printf "%-70s %8.1f\n", "Pinocchio aba WORLD (" s[j] ")", v["pinocchio_" s[j] "_aba_world_ns"]
            printf "%-70s %8.1f\n", "Pinocchio crba WORLD + Cholesky + nle (" s[j] ")", v["pinocchio_" s[j] "_crba_world_ns"]
            printf "%-70s %8.1f\n", "Pinocchio crba LOCAL + Cholesky + nle (" s[j] ")", v["pinocchio_" s[j] "_crba_local_ns"]
        }
        printf "speedup of our scalar over Pinocchio'"'"'s fastest float route (%.1f ns, -march=native): default target %.1fx, target-cpu=native %.1fx (target >= 10x)\n",
            fastest, fastest / v["ours_scalar_ns"], fastest / v["native_scalar_ns"]
        printf "batch per state: default target (%s) %.1fx, target-cpu=native %.1fx\n",
            v["ours_batch_path"], fastest / v["ours_batch_ns"], fastest / v["native_batch_ns"]
    }' "$work/ours.txt" "$work/ours-native.txt" "$work/pinocchio.txt"
