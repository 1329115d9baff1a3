"""The SLCAN endpoint (`biped-sim serve --slcan tcp:127.0.0.1:PORT`) with python-can's own
`slcan` interface as the client (pyserial's socket:// URL), an independent check that the
dialect is the real Lawicel one: the client sees the robot's frames (decoded with
cantools and firmware/biped.dbc), its torque commands reach the bus, and a socketcand
client sniffs the same bus meanwhile."""

from __future__ import annotations

import re
import subprocess
import time

import can
import pytest

from simtools import OutputReader, RawClient, sim_binary

PERIOD_MARK = 0x1F1D0000
SENSOR_MESSAGES = {
    "ImuSample",
    "JointFeedback_HipLeft",
    "JointFeedback_HipRight",
    "JointFeedback_KneeLeft",
    "JointFeedback_KneeRight",
}


class SlcanServer:
    """`biped-sim serve --port 0 --slcan tcp:127.0.0.1:0 ARGS`: both ports from stdout."""

    def __init__(self, *args: str, timeout: float = 20.0):
        self.proc = subprocess.Popen(
            [sim_binary(), "serve", "--port", "0", "--slcan", "tcp:127.0.0.1:0", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        self.output = OutputReader(self.proc)
        self.lines = self.output.stdout
        # The slcan endpoint is bound (and printed) before the socketcand server.
        slcan = self.output.wait_for(r"slcan listening on 127\.0\.0\.1:(\d+)", timeout)
        socketcand = slcan and self.output.wait_for(r"listening on [0-9.]+:(\d+)", timeout)
        if not socketcand:
            self.stop()
            self.output.wait_closed(5)
            raise RuntimeError(
                f"biped-sim did not start within {timeout} s: "
                f"stdout {self.output.stdout!r}, stderr {self.output.stderr_text()!r}"
            )
        self.slcan_port, self.socketcand_port = int(slcan.group(1)), int(socketcand.group(1))

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


@pytest.fixture(scope="module")
def session(dbc):
    """Two seconds of python-can slcan traffic against `serve --slcan`, answering every
    ImuSample with a limp TorqueCommand, and a socketcand sniffer on the same bus."""
    # Each period waits 20 ms for the client's command, then goes on without one.
    with SlcanServer("--scenario", "stand", "--speed", "0", "--slcan-timeout-ms", "20") as s:
        bus = can.Bus(
            interface="slcan",
            channel=f"socket://127.0.0.1:{s.slcan_port}",
            sleep_after_open=0,
        )
        sniffer = can.Bus(
            interface="socketcand", host="127.0.0.1", port=s.socketcand_port, channel="can0"
        )
        torque = dbc.get_message_by_name("TorqueCommand")
        received, sniffed, sent = [], [], 0
        try:
            end = time.monotonic() + 2.0
            while time.monotonic() < end:
                m = bus.recv(timeout=0.5)
                if m is None:
                    continue
                received.append(m)
                if m.arbitration_id == dbc.get_message_by_name("ImuSample").frame_id:
                    data = torque.encode(
                        {
                            "hip_left": 0.0,
                            "hip_right": 0.0,
                            "knee_left": 0.0,
                            "knee_right": 0.0,
                            "seq": sent % 16,
                            "enable": 0,
                        }
                    )
                    bus.send(can.Message(arbitration_id=torque.frame_id, data=data, is_extended_id=False))
                    sent += 1
                while (x := sniffer.recv(timeout=0)) is not None:
                    sniffed.append(x)
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                x = sniffer.recv(timeout=0.1)
                if x is not None:
                    sniffed.append(x)
            with RawClient("127.0.0.1", s.socketcand_port) as c:
                c.handshake()
                stats = c.stats()
        finally:
            bus.shutdown()
            sniffer.shutdown()
    return received, sniffed, sent, stats


def test_slcan_client_sees_the_robot(session, dbc):
    received, _, _, _ = session
    names = set()
    marks = []
    for m in received:
        if m.is_extended_id:
            # The lockstep's period mark (`T1F1D0000...`, the PIL link's own 29-bit id):
            # python-can parses the extended form too, with the period index in it.
            assert m.arbitration_id == PERIOD_MARK, m
            marks.append(int.from_bytes(m.data, "little"))
            continue
        msg = dbc.get_message_by_frame_id(m.arbitration_id)
        msg.decode(m.data)  # raises on a frame that does not match the DBC
        names.add(msg.name)
    assert SENSOR_MESSAGES <= names, names
    assert len(marks) > 50 and marks == list(range(marks[0], marks[0] + len(marks))), marks[:20]
    imu = [m for m in received if m.arbitration_id == dbc.get_message_by_name("ImuSample").frame_id]
    assert len(imu) > 50
    # The world advanced between samples: the IMU's sequence counter runs.
    seqs = {dbc.decode_message("ImuSample", m.data)["seq"] for m in imu}
    assert len(seqs) == 16, seqs


def test_slcan_commands_reach_the_bus(session):
    _, _, sent, stats = session
    assert sent > 50
    # Every command the client sent went onto the bus (the last few may still be in flight).
    assert int(stats["torque_commands"]) >= sent - 2, (sent, stats["torque_commands"])


def test_socketcand_sniffs_the_same_bus(session, dbc):
    _, sniffed, _, _ = session
    ids = {m.arbitration_id for m in sniffed}
    assert dbc.get_message_by_name("ImuSample").frame_id in ids
    # The SLCAN client's commands, seen by the socketcand client.
    assert dbc.get_message_by_name("TorqueCommand").frame_id in ids
