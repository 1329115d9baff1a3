"""The model (``biped_model::Model``) on numpy arrays.

Coordinates ``q = [x0, y0, alpha, betaL, betaR, gammaL, gammaR]`` (m, m, rad x5) and their
rates; joint moments ``[hip_left, hip_right, knee_left, knee_right]`` (N m); foot forces
``[F_Lx, F_Ly, F_Rx, F_Ry]`` (N, the ground on each foot, y up). Every function takes one
state, arrays of shape (7,), or a batch, (N, 7) (with (N, 4) moments and forces), and
returns arrays of the same kind, float32 as the model computes. The batch runs in Rust
with the GIL released; an input already float32 and C-contiguous is not copied.
A row the model refuses raises :class:`ModelError` naming the argument and the row.
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Tuple

import numpy as np

from . import _native

_RABBIT = _native.rabbit_params()

#: Points of :meth:`Model.kinematics`, in order.
KINEMATIC_POINTS = (
    "torso", "hip",
    "left_thigh", "left_knee", "left_shank", "left_foot",
    "right_thigh", "right_knee", "right_shank", "right_foot",
    "com",
)


@dataclasses.dataclass(frozen=True)
class Params:
    """Physical parameters (SI units); the defaults are RABBIT's (``Params.RABBIT``)."""

    m0: float = _RABBIT["m0"]  #: torso mass (kg)
    m1: float = _RABBIT["m1"]  #: one thigh's mass (kg)
    m2: float = _RABBIT["m2"]  #: one shank's mass (kg)
    r0: float = _RABBIT["r0"]  #: hip to torso centre of mass (m)
    r1: float = _RABBIT["r1"]  #: hip to thigh centre of mass (m)
    r2: float = _RABBIT["r2"]  #: knee to shank centre of mass (m)
    l1: float = _RABBIT["l1"]  #: thigh length (m)
    l2: float = _RABBIT["l2"]  #: shank length (m)
    g: float = _RABBIT["g"]  #: gravity (m/s^2)

    RABBIT = None  # set below: a class attribute, not a field


Params.RABBIT = Params()  # type: ignore[misc]


def _batch(name: str, a, width: int) -> Tuple[np.ndarray, bool]:
    """``a`` as a C-contiguous float32 (N, width) array, and whether it was one row."""
    x = np.asarray(a, dtype=np.float32)
    if x.ndim == 1:
        if x.shape[0] != width:
            raise ValueError(f"{name}: expected shape ({width},) or (N, {width}), got {x.shape}")
        return np.ascontiguousarray(x.reshape(1, width)), True
    if x.ndim != 2 or x.shape[1] != width:
        raise ValueError(f"{name}: expected shape ({width},) or (N, {width}), got {x.shape}")
    return np.ascontiguousarray(x), False


def _like(name: str, a, width: int, n: int, single: bool) -> np.ndarray:
    """A second argument: zeros if ``None``, one row broadcast to ``n`` rows for a batch."""
    if a is None:
        return np.zeros((n, width), dtype=np.float32)
    x, one = _batch(name, a, width)
    if one and not single and n != 1:
        x = np.ascontiguousarray(np.broadcast_to(x, (n, width)))
    elif one != single and not (one and n == 1):
        raise ValueError(f"{name}: shape {np.shape(a)} does not match q's")
    return x


class Model:
    """``biped_model::Model`` with validated parameters (default RABBIT)."""

    def __init__(self, params: Optional[Params] = None) -> None:
        self.params = Params.RABBIT if params is None else params
        p = self.params
        try:
            self._m = _native.Model(p.m0, p.m1, p.m2, p.r0, p.r1, p.r2, p.l1, p.l2, p.g)
        except _native.ModelError:
            raise
        except (TypeError, OverflowError) as e:
            raise _native.ModelError(f"Params: {e}") from e

    def forward_dynamics(self, q, qd, torques=None, forces=None) -> np.ndarray:
        """``q''`` from the state, the joint moments and the foot forces."""
        q2, single = _batch("q", q, 7)
        n = q2.shape[0]
        out = self._m.forward_dynamics(
            q2,
            _like("qd", qd, 7, n, single),
            _like("torques", torques, 4, n, single),
            _like("forces", forces, 4, n, single),
        )
        return out[0] if single else out

    def inverse_dynamics(self, q, qd, qdd, forces=None) -> Tuple[np.ndarray, np.ndarray]:
        """``(torques, base_residual)``: the joint moments that give ``qdd`` at the joints,
        and what the base rows (x0, y0, alpha) of ``A q'' = b`` miss."""
        q2, single = _batch("q", q, 7)
        n = q2.shape[0]
        m, r = self._m.inverse_dynamics(
            q2,
            _like("qd", qd, 7, n, single),
            _like("qdd", qdd, 7, n, single),
            _like("forces", forces, 4, n, single),
        )
        return (m[0], r[0]) if single else (m, r)

    def mass_matrix(self, q) -> np.ndarray:
        """The mass matrix ``A(q)``, (7, 7) or (N, 7, 7)."""
        q2, single = _batch("q", q, 7)
        out = self._m.mass_matrix(q2)
        return out[0] if single else out

    def rhs(self, q, qd, torques=None, forces=None) -> np.ndarray:
        """The right-hand side ``b(q, q', M, F)`` of ``A q'' = b``."""
        q2, single = _batch("q", q, 7)
        n = q2.shape[0]
        out = self._m.rhs(
            q2,
            _like("qd", qd, 7, n, single),
            _like("torques", torques, 4, n, single),
            _like("forces", forces, 4, n, single),
        )
        return out[0] if single else out

    def kinematics(self, q, qd=None) -> np.ndarray:
        """``[x, y, vx, vy]`` (m, m/s) of every point in :data:`KINEMATIC_POINTS` order:
        (11, 4) or (N, 11, 4)."""
        q2, single = _batch("q", q, 7)
        out = self._m.kinematics(q2, _like("qd", qd, 7, q2.shape[0], single))
        return out[0] if single else out

    def energy(self, q, qd) -> np.ndarray:
        """``[kinetic, potential]`` (J), potential relative to y = 0: (2,) or (N, 2)."""
        q2, single = _batch("q", q, 7)
        out = self._m.energy(q2, _like("qd", qd, 7, q2.shape[0], single))
        return out[0] if single else out
