"""Controllers: what an autonomous vehicle commands, given the platoon state.

One interface (:class:`~akhcfs_sumo.controllers.base.Controller`): ``act(state, ego) -> commanded
acceleration [m/s^2]``. Controllers never touch SUMO; they see a :class:`~akhcfs_sumo.vehicles.platoon.
PlatoonState`, so the same object runs in the co-simulation, in the gymnasium environment, in a lookahead
rollout and in a unit test. A controller may own a compiled batched form too (``batch_decider``; by default its
``act`` per AV: ``controllers/batch_decider.py``). Register new ones with :func:`register` or an entry in
``controllers/registry.py`` (docs/adding_a_controller.md).
"""

from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.registry import available, make_controller, register

__all__ = ["Controller", "available", "make_controller", "register"]
