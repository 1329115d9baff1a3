#!/usr/bin/env bash
# Processor-in-the-loop: builds the firmware_pil image (the firmware over SLCAN on the
# board's UART0) and biped-sim, starts `biped-sim run --slcan tcp:127.0.0.1:0` (the
# simulated robot, its bus on an SLCAN endpoint, in lockstep) and QEMU mps2-an386 with
# UART0 on that port, runs the scenario, and prints the run's summary, the MCU's
# instructions per tick and the SLCAN line counters. Then the same scenario in SIL
# (`biped-sim run`, the firmware compiled for the host) for comparison.
#
# Exits 0 only if the robot stood in PIL, the MCU exited cleanly, the verdict equals
# SIL's, every estimator RMS is within 2x of SIL's, and the line had no error (or, with
# PIL_GARBAGE > 0, the MCU counted errors).
#
# Environment: PIL_DURATION (s, default 10), PIL_SCENARIO (default push), PIL_PUSH_NS
# (default 5), PIL_SEED (default 1), PIL_GARBAGE (share of garbled lines, default 0),
# PIL_TIMEOUT (s, default 1800), CARGO_TARGET_DIR.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
duration="${PIL_DURATION:-10}"
scenario="${PIL_SCENARIO:-push}"
push="${PIL_PUSH_NS:-5}"
seed="${PIL_SEED:-1}"
garbage="${PIL_GARBAGE:-0}"
timeout_s="${PIL_TIMEOUT:-1800}"
target=thumbv7em-none-eabihf

echo "=== building firmware_pil (thumbv7em-none-eabihf) and biped-sim"
(
    cd "$here"
    PATH="/usr/bin:$PATH" RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1 \
        /usr/bin/cargo build --release --quiet -Zbuild-std=core --target "$target" --bin firmware_pil
)
image="${CARGO_TARGET_DIR:-$here/target}/$target/release/firmware_pil"
(cd "$root" && cargo build --release --quiet -p biped-host-sim --bin biped-sim)
sim_target="$(cd "$root" && cargo metadata --format-version 1 --no-deps |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')"
sim="$sim_target/release/biped-sim"

work="$(mktemp -d)"
sim_pid=""
qemu_pid=""
cleanup() {
    # Only the processes this script started, by their ids.
    [[ -n "$qemu_pid" ]] && kill "$qemu_pid" 2>/dev/null || true
    [[ -n "$sim_pid" ]] && kill "$sim_pid" 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT

args=(--scenario "$scenario" --push-ns "$push" --seed "$seed" --duration "$duration" --quiet)
echo "=== PIL: biped-sim run ${args[*]} --slcan tcp:127.0.0.1:0 --slcan-garbage $garbage"
"$sim" run "${args[@]}" --out "$work/pil" --slcan tcp:127.0.0.1:0 \
    --slcan-garbage "$garbage" >"$work/sim.out" 2>"$work/sim.err" &
sim_pid=$!
port=""
for _ in $(seq 1 600); do
    port="$(sed -n 's/^slcan listening on 127\.0\.0\.1:\([0-9]*\)$/\1/p' "$work/sim.out")"
    [[ -n "$port" ]] && break
    kill -0 "$sim_pid" 2>/dev/null || break
    sleep 0.1
done
if [[ -z "$port" ]]; then
    echo "pil.sh: biped-sim did not start its SLCAN endpoint" >&2
    cat "$work/sim.out" "$work/sim.err" >&2
    exit 1
fi
# -icount shift=0: 1 instruction = 1 ns, SysTick counts instructions (the MCU's figures);
# nodelay: the UART sends a byte at a time, which Nagle's algorithm would hold back.
timeout "$timeout_s" qemu-system-arm -M mps2-an386 -cpu cortex-m4 -display none \
    -monitor none -semihosting-config enable=on,target=native -icount shift=0 \
    -serial "tcp:127.0.0.1:$port,nodelay=on" -kernel "$image" \
    </dev/null >"$work/qemu.out" 2>&1 &
qemu_pid=$!
sim_rc=0
wait "$sim_pid" || sim_rc=$?
sim_pid=""
qemu_rc=0
wait "$qemu_pid" || qemu_rc=$?
qemu_pid=""
cat "$work/sim.out"
sed 's/^/  /' "$work/qemu.out"
if ((sim_rc != 0)); then
    echo "pil.sh: biped-sim failed (status $sim_rc)" >&2
    cat "$work/sim.err" >&2
    exit 1
fi

echo "=== SIL: biped-sim run ${args[*]}"
"$sim" run "${args[@]}" --out "$work/sil" >"$work/sil.out"
cat "$work/sil.out"

echo "=== PIL against SIL"
python3 - "$work/pil/summary.json" "$work/sil/summary.json" "$garbage" "$qemu_rc" <<'EOF'
import json, sys
pil, sil = (json.load(open(p)) for p in sys.argv[1:3])
garbage, qemu_rc = float(sys.argv[3]), int(sys.argv[4])
ok = True
def check(cond, text):
    global ok
    print(("  ok    " if cond else "  FAIL  ") + text)
    ok &= cond
check(pil["stood"], f"PIL stood: {pil['stood']} (fell at {pil['fell_at']})")
check(pil["stood"] == sil["stood"], f"same verdict as SIL ({sil['stood']})")
check(qemu_rc == 0, f"the MCU exited with status {qemu_rc} (0: standing at the end)")
for k in ["alpha", "alpha_rate", "joint_angle", "joint_velocity", "y0", "torso_velocity"]:
    p, s = pil["estimator_rms"][k], sil["estimator_rms"][k]
    check(p <= 2 * s and s <= 2 * p, f"estimator RMS {k}: PIL {p:.3e} vs SIL {s:.3e} (within 2x)")
c = pil["controller_counters"]
mcu = c["mcu_line_counters"]
host = c["endpoint"]
errors = sum(mcu[:3])
if garbage > 0:
    check(errors > 0, f"MCU counted {errors} line errors ({mcu[0]} framing, {mcu[1]} overruns, {mcu[2]} garbage) for {host['garbled_lines']} garbled lines")
else:
    check(errors == 0, f"zero line errors at the MCU ({mcu})")
host_errors = host["rx_framing_errors"] + host["rx_overruns"] + host["rx_garbage"]
check(host_errors == 0, f"zero line errors at the host ({host_errors})")
check(host["reply_timeouts"] == 0, f"lockstep held: {host['reply_timeouts']} reply timeouts")
n = len(c["instructions"])
print(f"  PIL speed: {pil['sim_time']:.1f} s simulated in {pil['wall_time']:.1f} s wall = {pil['speed_x_realtime']:.3f}x real time; SIL {sil['speed_x_realtime']:.0f}x")
sys.exit(0 if ok else 1)
EOF
