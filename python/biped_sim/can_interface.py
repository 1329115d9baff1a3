"""The simulated robot bus as a python-can interface, in the calling process.

Registered in the ``can.interface`` entry-point group as ``biped_sim``::

    bus = can.Bus(interface="biped_sim", channel="robot", seed=3)

Each bus is its own world: the plant, the four mock servos and the IMU, and, with
``firmware=True``, the firmware, stepped exactly as ``biped-sim serve`` steps them, with
this bus as the one socketcand client.

Time. ``pace="lockstep"`` (the default): simulated time moves only when this bus sends a
valid ``TorqueCommand`` (the period ends and the next begins) or on :meth:`advance`; the
same seed and the same calls give the same frames, timestamps included, bit for bit.
``pace="free"``: simulated time follows the wall clock times ``speed``; the world catches
up on every call (a caller that pauses finds the frames of the pause waiting, as in a
socket's receive buffer).

Timestamps are simulated time (s): the end of each frame's transmission on the bus.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from typing import Any, Deque, Dict, List, Optional, Sequence, Tuple

import can
from can import CanOperationError, Message

from . import _native

CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF
CAN_SFF_MASK = 0x000007FF
CAN_ERR_MASK = 0x1FFFFFFF

CHANNEL = "robot"

#: python-can's own settings that any interface may be handed; everything else is ours.
_GENERIC_SETTINGS = frozenset(
    {"fd", "data_bitrate", "timing", "state", "interface", "context", "single_handle"}
)

#: Frames fetched from the simulation per call: amortises the call over many
#: ``recv``s without holding many ``Message`` objects.
_BATCH = 4096


def _bool(name: str, value: Any) -> bool:
    # python-can's command-line tools pass ``--firmware=true`` already cast to bool, but
    # a config file may give strings.
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
        return True
    if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
        return False
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise ValueError(f"{name}: expected a boolean, got {value!r}")


class BipedSimBus(can.BusABC):
    """The simulated robot bus (see the module documentation).

    :param channel: ``"robot"`` (the one bus of the robot).
    :param pace: ``"lockstep"`` or ``"free"``.
    :param speed: simulated seconds per wall second in free-running mode (> 0).
    :param firmware: run the firmware on the bus too (it asks to stand at boot).
    :param scenario: ``"stand"``, ``"push"``, ``"sensor-fault"``, ``"servo-fault"`` or
        ``"bus-burst"`` (10 ms of total loss every 500 ms from ``fault_time``), with
        ``push_ns``, ``push_time``, ``fault_time`` as ``biped-sim``'s flags.
    :param seed: seed of every random source (IMU noise, bus loss and corruption).
    :param imu_noise: scale of the IMU's noise and bias (0 = ideal), at most 100.
    :param bus_loss: probability that a frame is destroyed (an error frame instead).
    :param bus_corruption: probability of one undetected flipped data bit per frame.
    :param pushes: ``[(time_s, impulse_x_Ns, impulse_y_Ns), ...]`` at the torso.
    :param servo_silent: ``[(joint, from_s, to_s), ...]``: the servo sends nothing
        (joint 0..3: hip_left, hip_right, knee_left, knee_right).
    :param servo_fault: ``[(joint, from_s, to_s), ...]``: the servo faults, goes limp.
    :param imu_dropout: ``[(from_s, to_s), ...]``: no IMU samples.
    :param imu_fault: ``[(from_s, to_s), ...]``: IMU fault flags, frozen readings.
    :param bus_faults: ``[(from_s, to_s, loss, corruption), ...]``.
    :param receive_own_messages: deliver this bus's own frames back to it.
    :param rx_capacity: frames the receive buffer holds; beyond, the newest are dropped
        and counted (``stats()["python_rx_overruns"]``), as a socket's buffer does.
    """

    def __init__(
        self,
        channel: Any = CHANNEL,
        can_filters: Optional[can.typechecking.CanFilters] = None,
        *,
        pace: str = "lockstep",
        speed: float = 1.0,
        firmware: Any = False,
        scenario: str = "stand",
        seed: int = 1,
        imu_noise: float = 1.0,
        bus_loss: float = 0.0,
        bus_corruption: float = 0.0,
        bitrate: int = 1_000_000,
        substeps: int = 4,
        push_ns: float = 5.0,
        push_time: float = 2.0,
        fault_time: float = 2.0,
        pushes: Sequence[Tuple[float, float, float]] = (),
        servo_silent: Sequence[Tuple[int, float, float]] = (),
        servo_fault: Sequence[Tuple[int, float, float]] = (),
        imu_dropout: Sequence[Tuple[float, float]] = (),
        imu_fault: Sequence[Tuple[float, float]] = (),
        bus_faults: Sequence[Tuple[float, float, float, float]] = (),
        receive_own_messages: Any = False,
        rx_capacity: int = 1 << 20,
        **kwargs: Any,
    ) -> None:
        if channel is None:
            channel = CHANNEL
        if channel != CHANNEL:
            raise ValueError(f"channel: the simulated robot has one bus, {CHANNEL!r}; got {channel!r}")
        # python-can may pass its generic settings (from a config file too): a classical
        # CAN bus refuses what it cannot honour, and any other keyword (a typo) is an
        # error, not silently ignored.
        if kwargs.get("fd"):
            raise ValueError("fd: the robot bus is classical CAN")
        for key in ("data_bitrate", "timing"):
            if kwargs.get(key) is not None:
                raise ValueError(f"{key}: the robot bus has one bit rate, set by bitrate=")
        unknown = sorted(set(kwargs) - _GENERIC_SETTINGS)
        if unknown:
            raise TypeError(
                f"biped_sim: unknown argument(s) {', '.join(unknown)} (a python-can config "
                "file adds its keys too: can.Bus(..., ignore_config=True) leaves them out)"
            )
        self.channel = channel
        self.channel_info = f"biped_sim {channel} ({pace})"
        self._sim = _native.Sim(
            scenario=scenario,
            seed=int(seed),
            firmware=_bool("firmware", firmware),
            pace=pace,
            speed=float(speed),
            imu_noise=float(imu_noise),
            bus_loss=float(bus_loss),
            bus_corruption=float(bus_corruption),
            bitrate=int(bitrate),
            substeps=int(substeps),
            push_ns=float(push_ns),
            push_time=float(push_time),
            fault_time=float(fault_time),
            pushes=[tuple(p) for p in pushes],
            servo_silent=[tuple(p) for p in servo_silent],
            servo_fault=[tuple(p) for p in servo_fault],
            imu_dropout=[tuple(p) for p in imu_dropout],
            imu_fault=[tuple(p) for p in imu_fault],
            bus_faults=[tuple(p) for p in bus_faults],
            receive_own_messages=_bool("receive_own_messages", receive_own_messages),
            rx_capacity=int(rx_capacity),
        )
        self._pace = pace
        self._ready: Deque[Message] = deque()
        # Wakes a receiver blocked in lockstep when another thread moves time.
        self._moved = threading.Condition()
        self._waiting = 0  # receivers blocked on it
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    # --- python-can ----------------------------------------------------------------

    def recv(self, timeout: Optional[float] = None) -> Optional[Message]:
        """As :meth:`can.BusABC.recv`; a frame already received and no filters set is
        returned at once (the receive loop's common case, kept short)."""
        ready = self._ready
        if self._filters is None:
            if not ready:
                self._fetch()
            if ready:
                return ready.popleft()
            if timeout == 0:
                return None
        return super().recv(timeout)

    def _recv_internal(self, timeout: Optional[float]) -> Tuple[Optional[Message], bool]:
        # Filters are applied here, over every frame already received, so that a
        # non-matching frame never ends a short timeout while matching ones wait.
        ready = self._ready
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if not ready:
                self._fetch()
            while ready:
                msg = ready.popleft()
                if self._matches_filters(msg):
                    return msg, True
            left = None if deadline is None else deadline - time.monotonic()
            if (left is not None and left <= 0) or not self._wait(left):
                return None, True

    def _fetch(self) -> None:
        self._ready.extend(self._sim.take_messages(_BATCH, Message, self.channel))

    def _wait(self, timeout: Optional[float]) -> bool:
        """Waits for frames up to ``timeout``; whether some arrived (now in ``_ready``)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return False
            if self._pace == "free":
                pause = self._sim.seconds_to_next_period()
                if left is not None:
                    pause = min(pause, left)
                time.sleep(max(pause, 0.0))
            else:
                # Lockstep: only another thread's send or advance brings frames.
                # A sender notifies only when it sees a waiter: count this one first,
                # then look again, so that a period ended in between is not missed.
                with self._moved:
                    self._waiting += 1
                    try:
                        self._fetch()
                        if not self._ready:
                            self._moved.wait(left)
                    finally:
                        self._waiting -= 1
            self._fetch()
            if self._ready:
                return True

    def send(self, msg: Message, timeout: Optional[float] = None) -> None:
        """Puts ``msg`` on the bus; in lockstep a valid ``TorqueCommand`` ends the period.

        Raises :class:`can.CanOperationError` for what no classical CAN node can send
        (error frames, CAN FD, a too long payload, an identifier out of range)."""
        if msg.is_error_frame:
            raise CanOperationError("biped_sim: error frames cannot be sent")
        if msg.is_fd:
            raise CanOperationError("biped_sim: the robot bus is classical CAN, not CAN FD")
        can_id = msg.arbitration_id
        if msg.is_extended_id:
            can_id |= CAN_EFF_FLAG
        if msg.is_remote_frame:
            can_id |= CAN_RTR_FLAG
        try:
            moved = self._sim.send(can_id, bytes(msg.data), int(msg.dlc))
        except ValueError as e:
            raise CanOperationError(f"biped_sim: {e}") from e
        if moved and self._waiting:
            self._notify()

    def shutdown(self) -> None:
        super().shutdown()
        self._notify()

    @staticmethod
    def _detect_available_configs() -> List[can.typechecking.AutoDetectedConfig]:
        return [{"interface": "biped_sim", "channel": CHANNEL}]

    # --- the simulation ------------------------------------------------------------

    def advance(self, periods: int = 1) -> int:
        """Runs ``periods`` whole control periods; returns the periods completed."""
        if int(periods) < 0:
            raise ValueError(f"periods: {periods} must be >= 0")
        tick = self._sim.advance(int(periods))
        self._notify()
        return tick

    def _notify(self) -> None:
        with self._moved:
            self._moved.notify_all()

    @property
    def tick(self) -> int:
        """Control periods completed."""
        return self._sim.tick

    @property
    def time(self) -> float:
        """Start of the current period (s, simulated)."""
        return self._sim.time

    @property
    def period(self) -> float:
        """The control period (s)."""
        return self._sim.period

    def truth(self) -> Dict[str, Any]:
        """The plant's true state at the start of the current period: ``time`` (s),
        ``q`` and ``qd`` (numpy (7,)), ``foot_forces`` ([F_Lx, F_Ly, F_Rx, F_Ry], N),
        ``applied`` (joint moments, N m), ``hip_height`` (m)."""
        import numpy as np

        t = self._sim.truth()
        for k in ("q", "qd", "foot_forces", "applied"):
            t[k] = np.asarray(t[k], dtype=np.float32)
        return t

    def stats(self) -> Dict[str, Any]:
        """The world's counters (bus, servos, IMU, plant, torque commands, error frames),
        and ``python_tx_frames``, ``python_rx_overruns``."""
        return json.loads(self._sim.stats_json())

    def firmware(self) -> Optional[Dict[str, Any]]:
        """The firmware's ``mode``, ``fault``, ``ticks``, ``overruns``,
        ``missed_periods``, ``link`` counters, or ``None`` without the firmware."""
        return self._sim.firmware()

    def reset_robot(self) -> None:
        """Puts the robot back in its initial stance at rest; the firmware restarts."""
        self._sim.reset_robot()
