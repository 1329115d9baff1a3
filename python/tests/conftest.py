"""Shared helpers of the in-process tests: the DBC, a lockstep joint PD loop."""

from __future__ import annotations

import pathlib
from typing import Dict, List, Optional, Tuple

import can
import cantools
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DBC_PATH = ROOT / "firmware" / "biped.dbc"

JOINTS = ("hip_left", "hip_right", "knee_left", "knee_right")
FEEDBACK_IDS = {0x121: "hip_left", 0x122: "hip_right", 0x123: "knee_left", 0x124: "knee_right"}
IMU_ID = 0x110


@pytest.fixture(scope="session")
def dbc() -> cantools.database.Database:
    return cantools.database.load_file(str(DBC_PATH))


class JointPd:
    """A joint PD around the first measured posture, written here, in Python."""

    def __init__(self, kp: float = 400.0, kd: float = 15.0) -> None:
        self.kp, self.kd = kp, kd
        self.ref: Optional[Dict[str, float]] = None

    def __call__(self, feedback: Dict[str, dict]) -> Tuple[float, ...]:
        if len(feedback) < 4:
            return (0.0,) * 4
        if self.ref is None:
            self.ref = {j: feedback[j]["angle"] for j in JOINTS}
        out = []
        for j in JOINTS:
            u = self.kp * (self.ref[j] - feedback[j]["angle"]) - self.kd * feedback[j]["velocity"]
            out.append(max(-80.0, min(80.0, u)))
        return tuple(out)


def run_pd(bus: can.BusABC, dbc, periods: int, log: Optional[List] = None) -> Dict[str, dict]:
    """Drives the lockstep bus with :class:`JointPd` for ``periods`` periods: read every
    frame of the period, decode the feedback with cantools, send one TorqueCommand."""
    cmd = dbc.get_message_by_name("TorqueCommand")
    pd = JointPd()
    feedback: Dict[str, dict] = {}
    for k in range(periods):
        while (m := bus.recv(timeout=0)) is not None:
            if log is not None:
                log.append((m.timestamp, m.arbitration_id, m.is_error_frame, m.dlc, bytes(m.data)))
            if not m.is_error_frame and m.arbitration_id in FEEDBACK_IDS:
                feedback[FEEDBACK_IDS[m.arbitration_id]] = dbc.decode_message(
                    m.arbitration_id, m.data, decode_choices=False
                )
        t = pd(feedback)
        data = cmd.encode(dict(zip(JOINTS, t), seq=k % 16, enable=1))
        bus.send(can.Message(arbitration_id=cmd.frame_id, data=data, is_extended_id=False))
    return feedback
