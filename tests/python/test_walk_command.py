"""A python-can host tool commanding the firmware to walk over the simulated bus
(`serve --with-firmware`): MotionCommand (0x200) encoded with cantools from
firmware/biped.dbc, Stand first, Walk after the firmware's settle time, every 20 ms,
as the protocol asks of a host tool; and the firmware's answer read off the bus the
same way: MotionStatus (0x201: the controller's mode, steps, speeds) and Status_Mcu
(0x30A: the node state). The simulator's `< stats >` is cross-checked against them."""

import time

from simtools import SimServer, bridged

SPEED = 1.0  # simulated time at wall-clock rate
PERIOD_SIM_S = 0.020  # MotionCommand period (simulated s)
SETTLE_SIM_S = 2.5  # the firmware stands Config::walk_settle_ticks (2 s) before it walks
WALK_SIM_S = 4.0
STATUS_MCU = 0x30A
MOTION_STATUS = 0x201


def motion_frame(dbc, mode: str, speed: float, seq: int):
    import can

    msg = dbc.get_message_by_name("MotionCommand")
    data = msg.encode({"mode": mode, "speed": speed, "seq": seq % 256})
    return can.Message(arbitration_id=msg.frame_id, data=data, is_extended_id=False)


def test_a_python_can_host_tool_makes_the_firmware_walk(dbc):
    modes = []
    statuses = []
    reports = []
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
                    elif m.arbitration_id == MOTION_STATUS:
                        sim_elapsed = (time.monotonic() - start) * SPEED
                        reports.append(
                            (sim_elapsed, dbc.decode_message(m.arbitration_id, m.data, decode_choices=False))
                        )
                    m = bus.recv(timeout=0)
        assert s.alive()
    seen = [fw for _, _, fw in modes]
    # Standing while it is asked to stand, walking once asked to walk.
    assert "Stand" in seen[: len(seen) // 3], seen
    assert "Walk" in seen, f"the firmware never reported Mode::Walk: {seen}"
    first_walk = next(i for i, fw in enumerate(seen) if fw == "Walk")
    assert modes[first_walk][1] == "Walk", modes[first_walk]
    assert modes[first_walk][0] >= SETTLE_SIM_S, modes[first_walk]
    # The firmware's own report on the bus: Stand, then Walk with steps counting up and
    # the commanded speed followed; never Safe.
    assert reports, "no MotionStatus frame"
    mode_codes = [r["mode"] for _, r in reports]
    assert 3 not in mode_codes, reports
    assert mode_codes[0] == 1, reports[0]
    walking = [(t, r) for t, r in reports if r["mode"] == 2]
    assert walking, f"MotionStatus never reported Walk: {mode_codes}"
    assert walking[0][0] >= SETTLE_SIM_S - 0.5, walking[0]
    assert abs(walking[-1][1]["speed_command"] - 0.8) < 0.006, walking[-1]
    assert walking[-1][1]["steps"] >= 3, walking[-1]
    assert walking[-1][1]["step_speed"] > 0.3, walking[-1]
    # The firmware's Status frames decode against the DBC; Operational while walking.
    assert statuses, "no Status_Mcu frame"
    assert all(st["state"] in ("Operational", "Safe") for st in statuses), statuses
    assert statuses[0]["state"] == "Operational", statuses[0]
