"""Benchmarks of the in-process package; prints figures, asserts nothing about time.

    python python/benches/bench.py

1. receive: frames/s into a python-can ``recv`` loop (the frames of 20,000 periods
   already queued, lockstep).
2. closed loop: a lockstep loop driven from Python (read the period's frames, decode
   the four feedbacks, a joint PD, encode and send the TorqueCommand): simulated
   seconds per wall second at 1 kHz periods; with cantools, and with the codec by hand.
3. Model.forward_dynamics on an (N, 7) batch of 100,000 states against the plain Rust
   loop over the same states (``_native.rust_forward_dynamics_seconds``).
"""

from __future__ import annotations

import pathlib
import sys
import time

import can
import cantools
import numpy as np

import biped_sim
from biped_sim import _native

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python" / "tests"))
from conftest import run_pd  # noqa: E402


def bench_receive(periods: int = 20_000) -> float:
    with can.Bus(interface="biped_sim", channel="robot") as bus:
        bus.advance(periods)
        n = 0
        recv = bus.recv
        t0 = time.perf_counter()
        while recv(timeout=0) is not None:
            n += 1
        dt = time.perf_counter() - t0
    rate = n / dt
    print(f"receive: {n} frames in {dt:.3f} s = {rate:,.0f} frames/s into bus.recv (target >= 200,000)")
    return rate


FEEDBACK = {0x121: 0, 0x122: 1, 0x123: 2, 0x124: 3}


def encode_torques(t, seq: int) -> bytes:
    """TorqueCommand by hand: four 12-bit signed moments (0.04 N m) from bit 0, seq at
    bit 48, enable at bit 52, little-endian (the DBC's layout, checked against
    cantools in :func:`bench_closed_loop`)."""
    v = 0
    for i, x in enumerate(t):
        v |= (round(x / 0.04) & 0xFFF) << (12 * i)
    v |= (seq & 0xF) << 48 | 1 << 52
    return v.to_bytes(7, "little")


def lean_pd_loop(bus, periods: int) -> None:
    """A joint PD as in the tests, decoding and encoding with int.from_bytes instead of
    cantools (whose decode costs about 20 us a frame here, 100 us a period)."""
    angle = [0.0] * 4
    velocity = [0.0] * 4
    seen = 0
    ref = None
    recv, send = bus.recv, bus.send
    for k in range(periods):
        while (m := recv(0)) is not None:
            j = FEEDBACK.get(m.arbitration_id)
            if j is not None and not m.is_error_frame:
                d = m.data
                angle[j] = int.from_bytes(d[0:2], "little", signed=True) * 1e-4
                velocity[j] = int.from_bytes(d[2:4], "little", signed=True) * 2e-3
                seen |= 1 << j
        if seen != 0xF:
            t = (0.0,) * 4
        else:
            if ref is None:
                ref = list(angle)
            t = [max(-80.0, min(80.0, 400.0 * (r - a) - 15.0 * w)) for r, a, w in zip(ref, angle, velocity)]
        send(can.Message(arbitration_id=0x100, data=encode_torques(t, k % 16), is_extended_id=False))


def bare_loop(bus, periods: int) -> None:
    """The interface's own cost: every frame received, one precomputed TorqueCommand
    (zero moments, enabled) sent per period, no controller."""
    recv, send = bus.recv, bus.send
    msgs = [can.Message(arbitration_id=0x100, data=encode_torques((0.0,) * 4, k), is_extended_id=False) for k in range(16)]
    for k in range(periods):
        while recv(0) is not None:
            pass
        send(msgs[k % 16])


def bench_closed_loop(periods: int = 5_000) -> float:
    dbc = cantools.database.load_file(str(ROOT / "firmware" / "biped.dbc"))
    sample = dict(hip_left=12.3, hip_right=-40.0, knee_left=0.04, knee_right=-0.08, seq=9, enable=1)
    assert encode_torques([12.3, -40.0, 0.04, -0.08], 9) == dbc.get_message_by_name("TorqueCommand").encode(sample)
    figures = []
    loops = (
        ("PD, cantools", lambda bus: run_pd(bus, dbc, periods)),
        ("PD, int.from_bytes", lambda bus: lean_pd_loop(bus, periods)),
        ("no controller", lambda bus: bare_loop(bus, periods)),
    )
    for name, loop in loops:
        with can.Bus(interface="biped_sim", channel="robot") as bus:
            t0 = time.perf_counter()
            loop(bus)
            dt = time.perf_counter() - t0
            frames = bus.stats()["bus"]["frames"]
            height = bus.truth()["hip_height"]
        factor = periods * 1e-3 / dt
        figures.append(factor)
        print(
            f"closed loop ({name}): {periods} periods ({frames / periods:.1f} frames each) in {dt:.3f} s "
            f"= {factor:.1f}x real time (target >= 20x); hip height at the end {height:.3f} m"
        )
    return figures[1]


def bench_forward_dynamics(n: int = 100_000, repeats: int = 5) -> float:
    rng = np.random.default_rng(1)
    q = np.zeros((n, 7), dtype=np.float32)
    q[:, 1] = rng.uniform(0.5, 1.0, n)
    q[:, 2] = rng.uniform(-0.5, 0.5, n)
    q[:, 3:5] = rng.uniform(-0.8, 0.8, (n, 2))
    q[:, 5:7] = rng.uniform(0.15, 1.5, (n, 2))
    qd = rng.uniform(-2, 2, (n, 7)).astype(np.float32)
    tq = np.zeros((n, 4), dtype=np.float32)
    f = np.zeros((n, 4), dtype=np.float32)
    m = biped_sim.Model()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        m.forward_dynamics(q, qd, tq, f)
        best = min(best, time.perf_counter() - t0)
    rust = _native.rust_forward_dynamics_seconds(q, qd, repeats)
    ratio = best / rust
    print(
        f"forward_dynamics: {n} states in {best * 1e3:.2f} ms = {best / n * 1e9:.0f} ns/state from Python; "
        f"plain Rust loop {rust / n * 1e9:.0f} ns/state; ratio {ratio:.2f} (target <= 2)"
    )
    return ratio


if __name__ == "__main__":
    bench_receive()
    bench_closed_loop()
    bench_forward_dynamics()
