"""A python-can host tool commanding the firmware to walk over the simulated bus
(`serve --with-firmware`): MotionCommand (0x200) encoded with cantools from
firmware/biped.dbc, Stand first, Walk after the firmware's settle time, every 20 ms
of simulated time, as the protocol asks of a host tool.

The firmware's own Status frame (Status_Mcu, 0x30A) reports only its node state
(Operational for Idle, Stand and Walk alike, Safe after a fault), not the mode: that
the firmware entered Walk is read from the simulator's `< stats >` (controller_mode,
the in-process firmware's own mode), while the Status frames are decoded and checked
for what they do say."""

import time

from simtools import SimServer, bridged

# Simulated time runs at this fraction of wall time, so that the short walk the current
# controller manages before it falls (about 0.2 s simulated) lasts long enough in wall
# time for `< stats >` polls to see it.
SPEED = 0.25
PERIOD_SIM_S = 0.020  # MotionCommand period (simulated s)
SETTLE_SIM_S = 1.0  # the firmware needs 0.5 s in Stand before it walks
WALK_SIM_S = 1.5
STATUS_MCU = 0x30A


def motion_frame(dbc, mode: str, speed: float, seq: int):
    import can

    msg = dbc.get_message_by_name("MotionCommand")
    data = msg.encode({"mode": mode, "speed": speed, "seq": seq % 256})
    return can.Message(arbitration_id=msg.frame_id, data=data, is_extended_id=False)


def test_a_python_can_host_tool_makes_the_firmware_walk(dbc):
    modes = []
    statuses = []
    with SimServer("--with-firmware", "--scenario", "stand", "--speed", str(SPEED)) as s:
        with bridged(s) as bus, s.raw() as stats_client:
            seq = 0
            start = time.monotonic()
            period_wall = PERIOD_SIM_S / SPEED
            next_send = start
            end = start + (SETTLE_SIM_S + WALK_SIM_S) / SPEED
            while time.monotonic() < end:
                now = time.monotonic()
                if now >= next_send:
                    sim_elapsed = (now - start) * SPEED
                    mode = "Stand" if sim_elapsed < SETTLE_SIM_S else "Walk"
                    bus.send(motion_frame(dbc, mode, 0.8 if mode == "Walk" else 0.0, seq))
                    seq += 1
                    next_send += period_wall
                    st = stats_client.stats()
                    modes.append((sim_elapsed, mode, st.get("controller_mode")))
                m = bus.recv(timeout=0.005)
                while m is not None:
                    if m.arbitration_id == STATUS_MCU:
                        statuses.append(dbc.decode_message(m.arbitration_id, m.data))
                    m = bus.recv(timeout=0)
        assert s.alive()
    seen = [fw for _, _, fw in modes]
    # Standing while it is asked to stand, walking once asked to walk.
    assert "Stand" in seen[: len(seen) // 3], seen
    assert "Walk" in seen, f"the firmware never reported Mode::Walk: {seen}"
    first_walk = next(i for i, fw in enumerate(seen) if fw == "Walk")
    assert modes[first_walk][1] == "Walk", modes[first_walk]
    assert modes[first_walk][0] >= SETTLE_SIM_S, modes[first_walk]
    # The firmware's Status frames decode against the DBC; Operational while walking.
    assert statuses, "no Status_Mcu frame"
    assert all(st["state"] in ("Operational", "Safe") for st in statuses), statuses
    assert statuses[0]["state"] == "Operational", statuses[0]
