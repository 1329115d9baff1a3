"""The biped simulator in-process.

- :class:`BipedSimBus`, the python-can interface ``biped_sim``:
  ``can.Bus(interface="biped_sim", channel="robot")`` opens the simulated robot bus.
- :class:`Model` and :class:`Params`: the model's dynamics on numpy arrays.
"""

from ._native import ModelError
from .can_interface import BipedSimBus
from .model import KINEMATIC_POINTS, Model, Params

__all__ = ["BipedSimBus", "KINEMATIC_POINTS", "Model", "ModelError", "Params"]
