"""The server survives what the bus can throw at it: a recorded bus log replayed into the
live closed loop (python-can's own can.player), a flood on the lowest-priority id, more
clients than the default limit; `< reset >` stands a fallen robot up again."""

import socket
import subprocess
import sys
import time

import can
import pytest

from simtools import RawClient, SimServer, sim_binary

REPLAYS = 20


def record(server: SimServer, path, seconds: float) -> int:
    """`seconds` of the live bus into a log file with can.Logger; returns the frame count."""
    bus = server.bus()
    logger = can.Logger(str(path))
    n = 0
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = bus.recv(timeout=0.5)
            if m is not None:
                logger(m)
                # can.player replays data frames (error frames only when asked to).
                n += not m.is_error_frame
    finally:
        logger.stop()
        bus.shutdown()
    return n


def replay(server: SimServer, path):
    """python-can's player, as a user would run it, into the server."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "can.player",
            # Before -i: --bus-kwargs takes every word up to the next option.
            "--bus-kwargs",
            f"host={server.host}",
            f"port={server.port}",
            "-i",
            "socketcand",
            "-c",
            "can0",
            str(path),
        ],
        check=True,
        timeout=60,
        capture_output=True,
    )


def wait_for(server: SimServer, pred, timeout: float):
    """Polls `< stats >` until `pred(stats)` holds; returns the last stats."""
    deadline = time.monotonic() + timeout
    while True:
        st = server.stats()
        if pred(st) or time.monotonic() > deadline:
            return st
        time.sleep(0.1)


def test_replaying_a_recorded_log_never_kills_the_server(tmp_path):
    log = tmp_path / "bus.asc"
    with SimServer("--with-firmware", "--scenario", "stand", "--speed", "1") as s:
        time.sleep(0.3)
        frames = record(s, log, 2.0)
        assert frames > 10_000, frames
        for i in range(REPLAYS):
            before = s.stats()
            replay(s, log)
            time.sleep(0.2)
            assert s.alive(), f"replay {i}: {''.join(s.stderr)}"
            after = s.stats()
            # It keeps simulating, with the frames taken in (python-can's player may
            # leave the last one or two in flight when it exits).
            assert after["time"] > before["time"] + 1.5, (i, before["time"], after["time"])
            assert after["frames_in"] >= before["frames_in"] + 0.99 * frames, i
            # Each try starts from a standing robot.
            with s.raw() as c:
                c.send("< reset >")
                assert c.expect("< ok") == "< ok >"
        st = s.stats()
        print(
            f"{REPLAYS} replays of {frames} frames: server alive; plant errors {st['plant_errors']:.0f} "
            f"(last {st['plant_last_error']}), held periods {st['plant_held_periods']:.0f}, "
            f"resets {st['plant_resets']:.0f}; impact speeds max (m/s): "
            + ", ".join(
                f"{p} {st[f'impact_{p}_max_speed']:.2f}"
                for p in ["torso", "hip", "knee_left", "knee_right", "foot_left", "foot_right"]
            )
        )
        assert st["plant_resets"] >= REPLAYS - 1
        assert s.alive()


def send_all(client: RawClient, lines: list[str]):
    client.send("".join(lines))


def test_a_flood_on_0x7ff_leaves_the_robot_standing():
    with SimServer("--with-firmware", "--scenario", "stand", "--speed", "1") as s:
        time.sleep(0.5)
        before = s.stats()
        assert before["controller_mode"] == "Stand"
        with RawClient(s.host, s.port) as c:
            c.handshake()
            # 10,000 frames on the lowest-priority id, as fast as the socket takes them.
            send_all(c, [f"< send 7FF 8 {i & 0xFF:x} {(i >> 8) & 0xFF:x} 0 0 0 0 0 0 >" for i in range(10_000)])
            time.sleep(1.5)
            after = c.stats()
        assert after["controller_mode"] == "Stand", after
        d = {k: after[k] - before[k] for k in before if isinstance(before[k], float) and k in after}
        flood_refused = sum(v for k, v in after.items() if k.startswith("bus_refused_client_"))
        print(
            f"flood: 10000 frames on 0x7FF; refused {after['bus_refused']:.0f} (all the flooding "
            f"client's: {flood_refused:.0f}), control frames refused {after['control_refused']:.0f}; "
            f"in {d['ticks']:.0f} periods {d['torque_commands']:.0f} commands, firmware lost "
            f"{d['firmware_link_seq_lost']:.0f} by sequence, servo timeouts {d['servo_timeout_periods']:.0f}; "
            f"mode {after['controller_mode']}, hip {after['hip_height']:.3f} m"
        )
        assert after["controller_mode"] == "Stand"
        assert after["hip_height"] > 0.7
        # Zero lost control frames: none refused, none missing by sequence number, a
        # command every period.
        assert after["control_refused"] == 0
        assert d["firmware_link_seq_lost"] == 0
        assert d["servo_timeout_periods"] == 0
        assert abs(d["torque_commands"] - d["ticks"]) <= 2, d
        # The flood used the idle bus time and the rest was refused, counted for its node.
        assert d["frames_in"] >= 10_000
        assert after["bus_refused"] > 0
        assert flood_refused == after["bus_refused"]


def test_a_hundred_clients_with_a_raised_limit_and_the_next_refused():
    with SimServer("--max-clients", "128", "--scenario", "stand", "--speed", "1") as s:
        clients = []
        try:
            for _ in range(128):
                c = RawClient(s.host, s.port, timeout=10)
                clients.append(c)
            for c in clients:
                c.handshake()
            # Every one of them is served: each gets IMU frames.
            for c in clients[:100]:
                assert c.expect("< frame 110 ").startswith("< frame 110 ")
            # The 129th is refused politely: told why, then closed.
            with socket.create_connection((s.host, s.port), timeout=5) as extra:
                got = b""
                while True:
                    chunk = extra.recv(256)
                    if not chunk:
                        break
                    got += chunk
                assert got == b"< error too many clients >", got
            assert s.alive()
        finally:
            for c in clients:
                c.close()
        # With them gone, a new client (the stats one) gets in again.
        time.sleep(0.3)
        st = s.stats()
        assert st["clients"] <= 1 and st["connections"] >= 129, st


def test_max_clients_must_be_at_least_one():
    r = subprocess.run(
        [sim_binary(), "serve", "--port", "0", "--max-clients", "0"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode != 0
    assert "invalid value '0' for '--max-clients" in r.stderr, r.stderr
    # One is a valid limit: one client served, the next refused.
    with SimServer("--max-clients", "1", "--scenario", "stand") as s:
        with RawClient(s.host, s.port) as c:
            c.handshake()
            with socket.create_connection((s.host, s.port), timeout=5) as extra:
                assert extra.recv(256) == b"< error too many clients >"
            c.send("< echo >")
            assert c.expect("< echo") == "< echo >"


def test_reset_stands_a_fallen_robot_up_again(dbc):
    with SimServer("--with-firmware", "--scenario", "stand", "--speed", "2") as s:
        time.sleep(0.3)
        with RawClient(s.host, s.port) as c:
            c.handshake()
            # A babbling client: full-torque TorqueCommands (the highest priority id),
            # enabled, fighting the firmware's: the robot is thrown over.
            cmd = dbc.get_message_by_name("TorqueCommand")
            babble = []
            for i in range(3000):
                sign = 1 if (i // 200) % 2 == 0 else -1
                data = cmd.encode(
                    {
                        "hip_left": 80 * sign,
                        "hip_right": -80 * sign,
                        "knee_left": 80 * sign,
                        "knee_right": -80 * sign,
                        "seq": i & 0xF,
                        "enable": 1,
                    }
                )
                babble.append("< send 100 7 " + " ".join(f"{b:x}" for b in data) + " >")
            send_all(c, babble)
            st = wait_for(s, lambda st: st["hip_height"] < 0.45, 10.0)
            assert st["hip_height"] < 0.45, st
            # Let the babble drain from the bus, then put the robot back.
            time.sleep(1.0)
            c.send("< reset >")
            assert c.expect("< ok") == "< ok >"
        st = wait_for(
            s,
            lambda st: st["plant_resets"] >= 1 and st["controller_mode"] == "Stand" and st["hip_height"] > 0.7,
            5.0,
        )
        print({k: v for k, v in st.items() if k.startswith(("plant", "impact"))})
        print(
            f"reset: resets {st['plant_resets']:.0f}, firmware {st['controller_mode']}, hip {st['hip_height']:.3f} m, "
            f"impacts torso {st['impact_torso_count']:.0f} (max {st['impact_torso_max_speed']:.2f} m/s), "
            f"knees {st['impact_knee_left_count']:.0f}/{st['impact_knee_right_count']:.0f}"
        )
        assert st["plant_resets"] == 1
        assert st["controller_mode"] == "Stand"
        assert st["hip_height"] > 0.7
        # And it keeps standing.
        time.sleep(1.0)
        st = s.stats()
        assert st["controller_mode"] == "Stand" and st["hip_height"] > 0.7, st
