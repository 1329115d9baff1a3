"""The python-can interface ``biped_sim``: the simulated robot bus in this process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import can
import numpy as np
import pytest

from conftest import FEEDBACK_IDS, IMU_ID, run_pd

import biped_sim


def open_bus(**kw) -> can.BusABC:
    return can.Bus(interface="biped_sim", channel="robot", **kw)


def drain(bus):
    out = []
    while (m := bus.recv(timeout=0)) is not None:
        out.append(m)
    return out


def test_the_entry_point_opens_the_in_process_bus():
    with open_bus() as bus:
        assert isinstance(bus, biped_sim.BipedSimBus)
        first = drain(bus)
        ids = {m.arbitration_id for m in first}
        # Period 0: the four servos' feedback and the IMU sample, at simulated times.
        assert set(FEEDBACK_IDS) | {IMU_ID} <= ids
        assert all(0.0 < m.timestamp < 1e-3 for m in first)
        assert all(m.channel == "robot" and m.is_rx for m in first)
        assert bus.tick == 0
        assert bus.advance(3) == 3
        assert len(drain(bus)) >= 15


def test_determinism_two_runs_give_identical_frame_logs(dbc):
    def run(seed):
        log = []
        with open_bus(seed=seed, bus_loss=0.01, imu_noise=1.0) as bus:
            run_pd(bus, dbc, 600, log)
            bus.advance(5)
            log.extend((m.timestamp, m.arbitration_id, m.is_error_frame, m.dlc, bytes(m.data)) for m in drain(bus))
        return log

    a, b = run(7), run(7)
    assert len(a) > 600 * 5
    assert a == b
    # The seed matters: the noise and the losses differ with another one.
    assert run(8) != a


def test_determinism_with_the_firmware_in_the_loop():
    def run():
        with open_bus(firmware=True, seed=5, bus_loss=0.005) as bus:
            log = []
            for _ in range(300):
                bus.advance(1)
                log.extend((m.timestamp, m.arbitration_id, m.is_error_frame, bytes(m.data)) for m in drain(bus))
            return log, bus.firmware()["link"]

    a, b = run(), run()
    assert len(a[0]) > 300 * 6 and any(e for _, _, e, _ in a[0])
    assert a == b


def test_python_joint_pd_holds_the_robot_standing_through_lockstep(dbc):
    with open_bus() as bus:
        h0 = bus.truth()["hip_height"]
        joints0 = bus.truth()["q"][3:]
        feedback = run_pd(bus, dbc, 3000)
        truth = bus.truth()
        assert bus.tick == 3000 and abs(bus.time - 3.0) < 1e-9
        assert abs(truth["hip_height"] - h0) < 0.02, (h0, truth["hip_height"])
        # The PD holds the joints near where they started (a PD sags under the load, it
        # has no integral); the torso leans a little on the
        # feet (nothing here controls it) but stays up.
        assert np.max(np.abs(truth["q"][3:] - joints0)) < 0.1, (joints0, truth["q"])
        assert abs(truth["q"][2]) < 0.1
        assert bus.stats()["torque_commands"] == 3000
        for fb in feedback.values():
            assert fb["disabled"] == 0 and fb["cmd_timeout"] == 0 and fb["fault"] == 0
    # Without the controller the same robot falls: the PD is what holds it.
    with open_bus() as bus:
        bus.advance(3000)
        assert bus.truth()["hip_height"] < h0 - 0.1


def test_lost_frames_are_error_frames_as_python_can_shows_them():
    with open_bus(bus_loss=0.2, seed=3) as bus:
        bus.advance(200)
        frames = drain(bus)
        errors = [m for m in frames if m.is_error_frame]
        assert errors
        for m in errors:
            assert m.arbitration_id == 0x8  # CAN_ERR_PROT
            assert m.dlc == 8 and m.data[2] == 0x02  # CAN_ERR_PROT_FORM
        assert len(errors) == bus.stats()["bus"]["lost"] == bus.stats()["error_frames"]


def test_send_refuses_what_no_classical_node_sends():
    with open_bus() as bus:
        with pytest.raises(can.CanOperationError, match="error frames"):
            bus.send(can.Message(arbitration_id=1, is_error_frame=True, data=bytes(8)))
        with pytest.raises(can.CanOperationError, match="CAN FD"):
            bus.send(can.Message(arbitration_id=1, is_fd=True, data=bytes(12)))
        # A malformed command is not a command: time stays; the devices count it.
        bus.send(can.Message(arbitration_id=0x100, data=bytes(3), is_extended_id=False))
        assert bus.tick == 0
        bus.send(can.Message(arbitration_id=0x1ABCDEF, data=b"\x01", is_extended_id=True))
        bus.send(can.Message(arbitration_id=0x321, is_remote_frame=True, dlc=4, is_extended_id=False))
        assert bus.tick == 0
        bus.advance(1)
        s = bus.stats()
        assert s["invalid_frames"]["wrong_length"] == 1, s["invalid_frames"]
        assert s["torque_commands"] == 0 and s["python_tx_frames"] == 3


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"bus_loss": 2.0}, "bus_loss"),
        ({"bus_loss": float("nan")}, "bus_loss"),
        ({"scenario": "dance"}, "scenario"),
        ({"pace": "warp"}, "pace"),
        ({"pace": "free", "speed": float("inf")}, "speed"),
        ({"imu_dropout": [(2.0, 1.0)]}, "imu_dropout"),
        ({"servo_fault": [(4, 0.0, 1.0)]}, "servo_fault"),
        ({"pushes": [(float("nan"), 1.0, 0.0)]}, "pushes"),
        ({"channel": "can0"}, "channel"),
    ],
)
def test_bad_constructor_arguments_are_named(kw, needle):
    kw = dict(kw)
    channel = kw.pop("channel", "robot")
    with pytest.raises(ValueError, match=needle):
        can.Bus(interface="biped_sim", channel=channel, **kw)


def test_an_unknown_argument_is_an_error_not_ignored():
    with pytest.raises(TypeError, match="speeed"):
        can.Bus(interface="biped_sim", channel="robot", speeed=2.0)
    with pytest.raises(ValueError, match="fd"):
        can.Bus(interface="biped_sim", channel="robot", fd=True)


def test_notifier_buffered_reader_and_logs_asc_blf(tmp_path, dbc):
    paths = [tmp_path / "run.asc", tmp_path / "run.blf"]
    with open_bus() as bus:
        q0 = bus.truth()["q"]
        reader = can.BufferedReader()
        loggers = [can.Logger(str(p)) for p in paths]
        notifier = can.Notifier(bus, [reader, *loggers], timeout=0.05)
        try:
            for _ in range(50):
                bus.advance(1)  # wakes the notifier's thread in lockstep
            deadline = time.monotonic() + 5
            got = []
            while len(got) < 250 and time.monotonic() < deadline:
                m = reader.get_message(timeout=0.1)
                if m is not None:
                    got.append(m)
        finally:
            notifier.stop()  # stops the listeners too: the logs are closed
    assert len(got) >= 250
    # cantools decodes period 0's feedback into the true joint angles (to the encoder's
    # 14 bits per turn).
    for m in got[:5]:
        if m.arbitration_id in FEEDBACK_IDS:
            j = list(FEEDBACK_IDS).index(m.arbitration_id)
            angle = dbc.decode_message(m.arbitration_id, m.data)["angle"]
            assert abs(angle - q0[3 + j]) < 2 * 3.1416 / 2**14, (j, angle, q0)
    assert any(m.arbitration_id == IMU_ID for m in got[:5])
    for p in paths:
        back = [m for m in can.LogReader(str(p)) if not m.is_error_frame]
        assert len(back) >= 250, p
        assert [bytes(m.data) for m in back[:50]] == [bytes(m.data) for m in got[:50]], p


def test_free_running_follows_the_wall_clock_at_the_speed_factor():
    with open_bus(pace="free", speed=5.0) as bus:
        t0 = time.monotonic()
        n = 0
        while time.monotonic() - t0 < 0.4:
            if bus.recv(timeout=0.05) is not None:
                n += 1
        wall = time.monotonic() - t0
        sim = bus.time
    # 5x for 0.4 s is 2 s of robot time; allow for a loaded machine, not for a stall
    # nor for lockstep (which would not move at all).
    assert 0.5 < sim <= 5.0 * wall + 0.01, (sim, wall)
    assert n >= 5 * int(sim / 1e-3) * 0.9


def test_firmware_in_the_loop_stands_and_is_readable():
    with open_bus(firmware=True, seed=2) as bus:
        bus.advance(2000)
        fw = bus.firmware()
        assert fw["mode"] == "Stand", fw
        assert fw["fault"] is None
        assert fw["ticks"] >= 1999
        assert fw["link"]["rx_frames"] > 5 * 1900
        assert bus.truth()["hip_height"] > 0.65
        ids = {m.arbitration_id for m in drain(bus)}
        assert 0x100 in ids  # the firmware's TorqueCommand, sniffed
    with open_bus() as bus:
        assert bus.firmware() is None


def test_scenarios_and_faults_reach_the_bus(dbc):
    with open_bus(servo_silent=[(0, 0.0, 0.1)], imu_dropout=[(0.0, 0.05)]) as bus:
        bus.advance(100)
        ids = [m.arbitration_id for m in drain(bus)]
        s = bus.stats()
        assert s["imu"]["dropped"] >= 49
        assert ids.count(0x121) < ids.count(0x122)
    with open_bus(pushes=[(0.01, 20.0, 0.0)]) as bus:
        bus.advance(20)
        assert bus.truth()["qd"][0] > 0.3  # the torso moves forward after the push
    with open_bus(scenario="servo-fault", fault_time=0.01) as bus:
        # The right knee faults at fault_time + 2 s and says so in its feedback.
        bus.advance(2000)
        knee = [m for m in drain(bus) if m.arbitration_id == 0x124]
        assert dbc.decode_message(0x124, knee[-1].data)["fault"] == 0
        bus.advance(20)
        knee = [m for m in drain(bus) if m.arbitration_id == 0x124]
        assert dbc.decode_message(0x124, knee[-1].data)["fault"] == 1
    with open_bus() as bus:
        bus.advance(500)
        bus.reset_robot()
        assert bus.stats()["plant"]["resets"] == 1


def test_python_can_logger_cli_accepts_the_interface(tmp_path):
    out = tmp_path / "cli.asc"
    p = subprocess.Popen(
        [sys.executable, "-m", "can.logger", "-i", "biped_sim", "-c", "robot",
         "-f", str(out), "--bus-kwargs", "pace=free", "speed=2.0", "seed=4"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    time.sleep(2.0)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=20)
    assert p.returncode == 0, stderr.decode()
    frames = list(can.LogReader(str(out)))
    assert len(frames) > 100, (stdout.decode(), stderr.decode())
    assert {m.arbitration_id for m in frames} >= set(FEEDBACK_IDS) | {IMU_ID}


def test_a_receiver_thread_wakes_when_another_thread_ends_the_period(dbc):
    import threading

    cmd = dbc.get_message_by_name("TorqueCommand")
    data = cmd.encode(dict(hip_left=0, hip_right=0, knee_left=0, knee_right=0, seq=0, enable=1))
    with open_bus(receive_own_messages=True) as bus:
        drain(bus)
        got = []
        t = threading.Thread(target=lambda: got.append(bus.recv(timeout=10.0)))
        t.start()
        time.sleep(0.1)
        t0 = time.monotonic()
        bus.send(can.Message(arbitration_id=cmd.frame_id, data=data, is_extended_id=False))
        t.join(timeout=10.0)
        assert got and got[0] is not None
        assert time.monotonic() - t0 < 5.0  # woken by the send, not by its timeout
        assert bus.tick == 1
        # receive_own_messages: the command comes back too.
        frames = got + drain(bus)
        assert any(m.arbitration_id == cmd.frame_id for m in frames)


def test_can_filters_pass_only_the_matching_frames():
    with open_bus(can_filters=[{"can_id": IMU_ID, "can_mask": 0x7FF, "extended": False}]) as bus:
        bus.advance(20)
        frames = drain(bus)
        assert len(frames) == 21  # one IMU sample a period, periods 0..20
        assert {m.arbitration_id for m in frames} == {IMU_ID}


def test_a_full_receive_buffer_drops_and_counts_the_newest_frames():
    with open_bus(rx_capacity=10) as bus:
        bus.advance(10)
        frames = drain(bus)
        assert len(frames) == 10
        assert frames[0].timestamp < 1e-3  # the oldest kept
        s = bus.stats()
        assert s["python_rx_overruns"] == s["bus"]["frames"] - 10 > 0
    with pytest.raises(ValueError, match="rx_capacity"):
        open_bus(rx_capacity=0)
