#!/usr/bin/env python3
"""One timing table across MCUs, from the QEMU images (run by mcu-table.sh).

    python3 mcu_table.py TARGET_DIR

Runs `model_bench` and `firmware_stand` on three QEMU boards under `-icount shift=0`
(SysTick counts instructions): mps2-an386 (Cortex-M4F) and mps2-an500 (Cortex-M7) with the
thumbv7em-none-eabihf images, mps2-an505 (Cortex-M33) with the thumbv8m.main-none-eabihf
ones. Prints instructions per trig terms, forward dynamics, RK4 step and firmware tick
(median and max), flash and static RAM of the shipped `firmware_size` image, and a cycle
estimate per core.

The cycle estimate: QEMU counts instructions, not cycles. Each hot function
(forward_dynamics_minimax, rk4_step_minimax, Robot::tick) is disassembled with
llvm-objdump and its instructions classed by kind; the weights below (issue cycles per
kind, from each core's Technical Reference Manual) give the function's mean cycles per
instruction, and estimated cycles = measured instructions x that mean. It leaves out:
flash wait states (an STM32F4 at 168 MHz has 5; its ART accelerator hides most for
straight-line code), caches and TCM (M7), bus contention and DMA, FPU result latencies
(a dependent VADD waits for its operand; the weights count issue cycles only), dual issue
(M7, so an upper bound there), branch prediction (every branch is charged its refill), and
interrupts. The static mix of a function stands for its dynamic mix: exact for the
straight-line forward dynamics, an approximation for the tick.
Exits non-zero if an image fails or the M4F tick estimate at 168 MHz exceeds 5% of 1 ms.
"""

import re
import subprocess
import sys
from pathlib import Path

BOARDS = [
    # name, QEMU machine, cpu, target triple, clock for the "us" column (MHz, a typical part)
    ("Cortex-M4F", "mps2-an386", "cortex-m4", "thumbv7em-none-eabihf", 168),
    ("Cortex-M7", "mps2-an500", "cortex-m7", "thumbv7em-none-eabihf", 480),
    ("Cortex-M33", "mps2-an505", "cortex-m33", "thumbv8m.main-none-eabihf", 160),
]

# Issue cycles per instruction kind.
# M4 (Cortex-M4 TRM r0p1 table 3-1, FPU table 7-1): ALU and MUL 1, SDIV/UDIV 2-12 (7),
# LDR 2, STR 1 (store buffer), LDM/STM/PUSH/POP 1+N, branch 1 + refill 1-3 (3 taken),
# VADD/VSUB/VMUL/VABS/VNEG/VCMP/VMOV/VCVT 1, VLDR/VSTR 2, VLDM/VSTM/VPUSH/VPOP 1+N,
# VMLA/VFMA 3, VDIV/VSQRT 14.
# M7 (Cortex-M7 TRM r1p2 ch. 18 and the FPU chapter): single-issue counted (no dual-issue
# credit), loads 1 from TCM/cache, LDM 1+N/2 (64-bit bus), predicted branches 1,
# VFMA 1 (pipelined), VDIV.F32/VSQRT.F32 16.
# M33 (Cortex-M33 TRM r0p4 and the FPU section): ALU 1, LDR 2, STR 1, LDM 1+N, branch 2
# (1 + refill of the 3-stage pipeline), VMLA/VFMA 3, VDIV/VSQRT 14 (as the M4's FPv4).
WEIGHTS = {
    "Cortex-M4F": dict(alu=1, mul=1, div=7, load=2, store=1, multi=1.0, branch=3, fp=1,
                       fpmem=2, fpmulti=1.0, fma=3, fdiv=14),
    "Cortex-M7": dict(alu=1, mul=1, div=6, load=1, store=1, multi=0.5, branch=1, fp=1,
                      fpmem=1, fpmulti=0.5, fma=1, fdiv=16),
    "Cortex-M33": dict(alu=1, mul=1, div=7, load=2, store=1, multi=1.0, branch=2, fp=1,
                       fpmem=2, fpmulti=1.0, fma=3, fdiv=14),
}

HOT = [
    # column, image, symbol substring (demangled)
    ("fwd dyn", "model_bench", "model_bench::forward_dynamics_minimax"),
    ("RK4", "model_bench", "model_bench::rk4_step_minimax"),
    # `Robot::tick` itself, or its body `Robot::run` where the compiler inlined `tick`
    # into its caller (the plain tick's `run` has no probe: `()`).
    ("tick", "firmware_stand", ("biped_firmware::robot::Robot<16>>::tick",
                                "biped_firmware::robot::Robot<16>>::run::<biped_firmware::sim::SimHal, ()>")),
]


def kind(mnemonic, operands):
    """The class of one Thumb-2 instruction and its register count for LDM/STM-like ones."""
    m = mnemonic.lower().split(".")[0]
    if m in ("vdiv", "vsqrt"):
        return "fdiv", 1
    if m in ("vfma", "vfms", "vfnma", "vfnms", "vmla", "vmls", "vnmla", "vnmls"):
        return "fma", 1
    if m in ("vldr", "vstr"):
        return "fpmem", 1
    if m in ("vldmia", "vldmdb", "vstmia", "vstmdb", "vldm", "vstm", "vpush", "vpop"):
        regs = re.search(r"\{([^}]*)\}", operands)
        return "fpmulti", regs_count(regs.group(1)) if regs else 1
    if m.startswith("v"):
        return "fp", 1
    if m in ("ldm", "ldmia", "ldmdb", "stm", "stmia", "stmdb", "push", "pop"):
        regs = re.search(r"\{([^}]*)\}", operands)
        n = regs_count(regs.group(1)) if regs else 1
        # POP {.., pc} is a branch too.
        return ("multi_branch" if "pc" in operands else "multi"), n
    if m.startswith("ldr") or m.startswith("ldrex") or m == "tbb" or m == "tbh":
        return ("branch" if m in ("tbb", "tbh") else "load"), 1
    if m.startswith("str"):
        return "store", 1
    if m in ("sdiv", "udiv"):
        return "div", 1
    if m in ("mul", "mla", "mls", "umull", "smull", "umlal", "smlal", "muls"):
        return "mul", 1
    if re.fullmatch(r"(b|bl|blx|bx|cbz|cbnz)(eq|ne|cs|hs|cc|lo|mi|pl|vs|vc|hi|ls|ge|lt|gt|le)?(\.w|\.n)?", m) or m in ("b", "bl", "bx", "blx"):
        return "branch", 1
    return "alu", 1


def regs_count(text):
    n = 0
    for part in text.split(","):
        part = part.strip()
        r = re.fullmatch(r"([rds])(\d+)-[rds](\d+)", part)
        n += int(r.group(3)) - int(r.group(2)) + 1 if r else 1
    return n


# Callees left out of a mix: the out-of-line cold paths (the checked slow path that only
# runs after a failed test, Payne-Hanek reduction for |x| >= 2^13, error formatting).
COLD = ("slow", "reduce_large", "redo_", "fmt", "panic", "Debug", "Display")


def symbols(elf):
    """Demangled function name -> (start, end) address, from llvm-nm -S."""
    nm = subprocess.run(["llvm-nm-22", "-S", "-C", "--defined-only", elf], capture_output=True,
                        text=True, check=True).stdout.split("\n")
    out = {}
    for line in nm:
        f = line.split(" ", 3)
        if len(f) == 4 and f[2] in "tT":
            start = int(f[0], 16) & ~1
            out.setdefault(f[3], (start, start + int(f[1], 16)))
    return out


def mix(elf, symbol_part):
    """Counts of each kind in the function whose demangled name contains symbol_part and in
    every function it calls, transitively (each once), less the COLD ones. Each function is
    disassembled over its whole extent (`--disassemble-symbols` stops at a literal pool)."""
    syms = symbols(elf)
    parts = symbol_part if isinstance(symbol_part, tuple) else (symbol_part,)
    start = next(([d for d in syms if p in d] for p in parts if any(p in d for d in syms)), [])
    if not start:
        raise SystemExit(f"{elf}: no symbol containing any of {parts!r}")
    counts, total = {}, 0
    todo, seen = [start[0]], set()
    while todo:
        d = todo.pop()
        if d in seen or d not in syms:
            continue
        seen.add(d)
        lo, hi = syms[d]
        # The v8-M ELF attributes do not tell llvm-objdump about the FPU.
        fpu = ["--mattr=+fp-armv8d16sp,+dsp"] if "thumbv8m" in elf else []
        text = subprocess.run(["llvm-objdump-22", "-d", "--no-show-raw-insn", "-C", *fpu,
                               f"--start-address={lo:#x}", f"--stop-address={hi:#x}", elf],
                              capture_output=True, text=True, check=True).stdout
        for line in text.split("\n"):
            m = re.match(r"\s*[0-9a-f]+:\s+(\S+)\s*(.*)", line)
            if not m or m.group(1).startswith("<") or m.group(1).startswith("."):
                continue
            k, n = kind(m.group(1), m.group(2))
            counts[k] = counts.get(k, 0) + n
            counts[k + "#"] = counts.get(k + "#", 0) + 1
            total += 1
            call = re.match(r"blx?(\.w)?$", m.group(1))
            # "bl 0x9660 <name> @ imm = #0x22ec"; an offset "+0x.." means not a function start.
            target = re.search(r"<(.+)>", m.group(2).split(" @ ")[0])
            if call and target and "+0x" not in target.group(1) and not any(
                    c in target.group(1) for c in COLD):
                todo.append(target.group(1))
    return counts, total


def cpi(counts, total, w):
    """Mean issue cycles per instruction of a mix."""
    cycles = 0.0
    for k, v in counts.items():
        if k.endswith("#"):
            continue
        if k == "multi":
            cycles += counts["multi#"] + w["multi"] * v
        elif k == "multi_branch":
            cycles += counts["multi_branch#"] + w["multi"] * v + w["branch"]
        elif k == "fpmulti":
            cycles += counts["fpmulti#"] + w["fpmulti"] * v
        else:
            cycles += w[k] * v
    return cycles / max(total, 1)


def run(machine, cpu, elf):
    p = subprocess.run(["timeout", "600", "qemu-system-arm", "-M", machine, "-cpu", cpu,
                        "-nographic", "-semihosting-config", "enable=on,target=native",
                        "-icount", "shift=0", "-kernel", elf],
                       stdin=subprocess.DEVNULL, capture_output=True, text=True)
    if p.returncode != 0:
        sys.stdout.write(p.stdout + p.stderr)
        raise SystemExit(f"{elf} on {machine}: exit status {p.returncode}")
    return p.stdout


def sizes(elf):
    out = subprocess.run(["llvm-size-22", "-A", elf], capture_output=True, text=True,
                         check=True).stdout
    s = {}
    for line in out.split("\n"):
        f = line.split()
        if len(f) >= 2 and f[1].isdigit():
            s[f[0]] = int(f[1])
    flash = sum(s.get(k, 0) for k in (".vector_table", ".text", ".rodata", ".data"))
    ram = sum(s.get(k, 0) for k in (".data", ".bss", ".uninit"))
    return flash, ram


def main():
    target_dir = Path(sys.argv[1])
    rows = []
    status = 0
    for name, machine, cpu, triple, mhz in BOARDS:
        rel = target_dir / triple / "release"
        bench = run(machine, cpu, str(rel / "model_bench"))
        stand = run(machine, cpu, str(rel / "firmware_stand"))
        trig = float(re.search(r"Minimax\s+trig_terms .*?([\d.]+) instr/call", bench).group(1))
        fd = re.search(r"Minimax\s+forward_dynamics per call:\s+min (\d+) / median (\d+) / max (\d+)", bench)
        rk4 = re.search(r"Minimax\s+RK4 step with contact:\s+min (\d+) / median (\d+) / max (\d+)", bench)
        tick = re.search(r"firmware tick .*instructions min (\d+) median (\d+) max (\d+)", stand)
        tick_stack = re.search(r"firmware tick stack (\d+) bytes", stand)
        if not (fd and rk4 and tick and tick_stack) or "all results finite: OK" not in bench:
            sys.stdout.write(bench + stand)
            raise SystemExit(f"{name}: unexpected output")
        flash, ram = sizes(str(rel / "firmware_size"))
        w = WEIGHTS[name]
        est = {}
        for col, image, sym in HOT:
            counts, total = mix(str(rel / image), sym)
            est[col] = (cpi(counts, total, w), counts, total)
        rows.append(dict(name=name, machine=machine, mhz=mhz, trig=trig,
                         fd=(int(fd.group(2)), int(fd.group(3))),
                         rk4=(int(rk4.group(2)), int(rk4.group(3))),
                         tick=(int(tick.group(2)), int(tick.group(3))),
                         flash=flash, ram=ram, stack=int(tick_stack.group(1)), est=est))

    print("Instructions per call (QEMU -icount shift=0, median / max), firmware_size image sizes")
    print(f"{'core (QEMU board)':<26} {'trig terms':>10} {'fwd dyn':>13} {'RK4 step':>13} "
          f"{'tick':>13} {'flash B':>8} {'RAM B':>7} {'tick stack B':>12}")
    for r in rows:
        print(f"{r['name'] + ' (' + r['machine'] + ')':<26} {r['trig']:>10.1f} "
              f"{r['fd'][0]:>6} /{r['fd'][1]:>6} {r['rk4'][0]:>6} /{r['rk4'][1]:>6} "
              f"{r['tick'][0]:>6} /{r['tick'][1]:>6} {r['flash']:>8} {r['ram']:>7} {r['stack']:>12}")
    print()
    print("Cycle estimate = instructions x issue cycles per instruction of the function's mix "
          "(TRM weights; see mcu_table.py for what it leaves out)")
    print(f"{'core':<12} {'fwd dyn CPI':>11} {'cycles':>7} {'RK4 CPI':>8} {'cycles':>7} "
          f"{'tick CPI':>9} {'cycles':>7} {'max cycles':>10} {'clock':>8} {'tick us':>8} {'% of 1 ms':>9}")
    for r in rows:
        e = r["est"]
        fd_c = r["fd"][0] * e["fwd dyn"][0]
        rk_c = r["rk4"][0] * e["RK4"][0]
        tk_c = r["tick"][0] * e["tick"][0]
        tk_max = r["tick"][1] * e["tick"][0]
        us = tk_max / r["mhz"]
        pct = us / 1000 * 100
        print(f"{r['name']:<12} {e['fwd dyn'][0]:>11.2f} {fd_c:>7.0f} {e['RK4'][0]:>8.2f} {rk_c:>7.0f} "
              f"{e['tick'][0]:>9.2f} {tk_c:>7.0f} {tk_max:>10.0f} {str(r['mhz']) + ' MHz':>8} "
              f"{us:>8.1f} {pct:>8.2f}%")
        if r["name"] == "Cortex-M4F" and pct >= 5.0:
            print(f"FAILED: the M4F tick estimate is {pct:.2f}% of the 1 ms period (limit 5%)")
            status = 1
    print()
    print("Instruction mix of the hot functions (static, from llvm-objdump; count per kind)")
    for r in rows:
        for col, (c, counts, total) in r["est"].items():
            kinds = ", ".join(f"{k} {counts[k + '#']}" for k in sorted(k for k in counts if not k.endswith("#")))
            print(f"  {r['name']:<11} {col:<8} {total:>5} instr: {kinds}")
    return status


if __name__ == "__main__":
    sys.exit(main())
