#!/usr/bin/env bash
# Builds the QEMU images (thumbv7em-none-eabihf), runs each under QEMU mps2-an386
# (Cortex-M4F, -icount shift=0: SysTick counts instructions) and prints its figures, then
# the flash and static RAM of every ELF. Exits non-zero if a build or any image fails.
#
# Toolchain: Debian's rustc/cargo 1.96 with the library sources (build-std of `core`;
# rustup has no thumb targets here), lld-22 and qemu-system-arm. Missing apt packages are
# installed when run as root. Environment: QEMU_TIMEOUT (s, default 300), CARGO_TARGET_DIR.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"

target=thumbv7em-none-eabihf
timeout_s="${QEMU_TIMEOUT:-300}"

# ---- toolchain -----------------------------------------------------------------------
missing=()
have() { command -v "$1" >/dev/null 2>&1; }
have /usr/bin/rustc || missing+=(rustc-web)
have /usr/bin/cargo || missing+=(cargo-web)
[[ -f /usr/lib/rustlib/src/rust/library/core/Cargo.toml ]] || missing+=(rust-web-src)
have ld.lld-22 || missing+=(lld-22)
have qemu-system-arm || missing+=(qemu-system-arm)
size_tool=""
for t in llvm-size-22 llvm-size rust-size arm-none-eabi-size; do
    if have "$t"; then size_tool="$t"; break; fi
done
[[ -n "$size_tool" ]] || missing+=(binutils-arm-none-eabi)
if ((${#missing[@]})); then
    if [[ "$(id -u)" == 0 ]]; then
        echo "run.sh: installing ${missing[*]}" >&2
        export DEBIAN_FRONTEND=noninteractive
        apt-get install -y --no-install-recommends "${missing[@]}" ||
            { apt-get update && apt-get install -y --no-install-recommends "${missing[@]}"; }
        [[ -n "$size_tool" ]] || size_tool=arm-none-eabi-size
    else
        echo "run.sh: missing packages: ${missing[*]} (run as root or: sudo apt-get install ${missing[*]})" >&2
        exit 1
    fi
fi

# ---- build ---------------------------------------------------------------------------
# /usr/bin first so that Debian's rustc/cargo win over a rustup install; RUSTC_BOOTSTRAP
# unlocks -Zbuild-std on the stable toolchain.
export PATH="/usr/bin:$PATH" RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1
# Link-time panic audit: the shipped firmware (`firmware_size`: the whole tick over the
# CAN HAL) linked with a panic handler that calls an undefined symbol. It links only if
# the optimiser proved every panic unreachable; a reachable one fails the build here.
echo "=== link-time panic audit: firmware_size with an unlinkable panic handler"
/usr/bin/cargo build --release -Zbuild-std=core --target "$target" --bin firmware_size \
    --features link-time-no-panic
/usr/bin/cargo build --release -Zbuild-std=core --target "$target" --bin model_audit --features link-time-no-panic # every public entry point of the model
echo "=== link-time panic audit: passed (no reachable panic in the firmware image)"
# The images (src/bin) and the porting example (examples/robot_on_can.rs: Robot and
# CanHal ticked from a 1 kHz SysTick), which is thumb-only like everything here.
/usr/bin/cargo build --release -Zbuild-std=core --target "$target" --bins --examples

out="${CARGO_TARGET_DIR:-$here/target}/$target/release"
bins=()
elfs=()
for f in src/bin/*.rs; do
    bins+=("$(basename "$f" .rs)")
    elfs+=("$out/$(basename "$f" .rs)")
done
for f in examples/*.rs; do
    bins+=("$(basename "$f" .rs)")
    elfs+=("$out/examples/$(basename "$f" .rs)")
done

# ---- run -----------------------------------------------------------------------------
status=0
for i in "${!bins[@]}"; do
    b="${bins[$i]}"
    # firmware_pil needs the simulator on its UART: pil.sh runs it.
    [[ "$b" == firmware_pil ]] && continue
    echo "=== $b"
    rc=0
    timeout "$timeout_s" qemu-system-arm -M mps2-an386 -cpu cortex-m4 -nographic \
        -semihosting-config enable=on,target=native -icount shift=0 \
        -kernel "${elfs[$i]}" </dev/null || rc=$?
    if ((rc != 0)); then
        if ((rc == 124)); then
            echo "=== $b: TIMEOUT after ${timeout_s}s" >&2
        else
            echo "=== $b: FAILED, exit status $rc" >&2
        fi
        status=1
    fi
done

# ---- sizes ---------------------------------------------------------------------------
echo
echo "=== sizes ($size_tool -A; flash = .vector_table+.text+.rodata+.data, static RAM = .data+.bss+.uninit; stack not included)"
printf '%-22s %10s %10s %10s %10s %10s %12s\n' image .text .rodata .data .bss flash "static RAM"
for i in "${!bins[@]}"; do
    b="${bins[$i]}"
    "$size_tool" -A "${elfs[$i]}" | awk -v name="$b" '
        $1 == ".vector_table" { vt = $2 }
        $1 == ".text"         { text = $2 }
        $1 == ".rodata"       { ro = $2 }
        $1 == ".data"         { data = $2 }
        $1 == ".bss"          { bss = $2 }
        $1 == ".uninit"       { un = $2 }
        END { printf "%-22s %10d %10d %10d %10d %10d %12d\n", name, text, ro, data, bss,
                     vt + text + ro + data, data + bss + un }'
done
exit "$status"
