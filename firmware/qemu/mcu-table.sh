#!/usr/bin/env bash
# The timing table across MCUs: builds model_bench, firmware_stand and firmware_size for
# thumbv7em-none-eabihf (Cortex-M4F, Cortex-M7) and thumbv8m.main-none-eabihf
# (Cortex-M33), runs them under QEMU mps2-an386, mps2-an500 and mps2-an505 and prints one
# table with a cycle estimate per core (mcu_table.py says how it is made and what it
# leaves out). Toolchain as run.sh (Debian rustc/cargo 1.96 with rust-web-src for
# -Zbuild-std=core, lld-22, llvm-22 tools, qemu-system-arm). Environment: CARGO_TARGET_DIR.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"
export PATH="/usr/bin:$PATH" RUSTC=/usr/bin/rustc RUSTC_BOOTSTRAP=1
for t in qemu-system-arm ld.lld-22 llvm-objdump-22 llvm-nm-22 llvm-cxxfilt-22 llvm-size-22 python3; do
    command -v "$t" >/dev/null 2>&1 ||
        { echo "mcu-table.sh: $t missing (apt-get install qemu-system-arm lld-22 llvm-22)" >&2; exit 1; }
done
for target in thumbv7em-none-eabihf thumbv8m.main-none-eabihf; do
    /usr/bin/cargo build --quiet --release -Zbuild-std=core --target "$target" \
        --bin model_bench --bin firmware_stand --bin firmware_size
done
exec python3 mcu_table.py "${CARGO_TARGET_DIR:-$here/target}"
