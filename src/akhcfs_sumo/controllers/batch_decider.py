"""Batched decisions: the commands of every AV of every platoon of a batch of runs, one call per step.

A :class:`BatchDecider` fills the commands ``s.u[b, i]`` of a :class:`~akhcfs_sumo.vehicles.platoon.BatchArrays`
for every active slot b and AV i (``sim/batch.py`` steps many runs in one SUMO simulation). A controller gives its
decider through :meth:`~akhcfs_sumo.controllers.base.Controller.batch_decider`: by default a :class:`PerAVDecider`,
which calls the controller's single-AV ``act`` for each AV from a :class:`~akhcfs_sumo.vehicles.platoon.
PlatoonState` of the slot (right for any controller, at single-AV speed); a controller with a compiled batched
form returns its own decider, defined in its module beside its ``act`` and calling the same formulas.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from akhcfs_sumo.vehicles.platoon import BatchArrays, PlatoonState


class RunController(Protocol):
    """What a decider asks of a run's controller (:class:`~akhcfs_sumo.controllers.base.Controller` has it all)."""

    def reset(self, scenario: str, cfg: Any, seed: int = 0) -> None:
        """Prepare for a new run."""

    def bind_event(self, head_v_next: list[float]) -> None:
        """Told the recorded head speeds of the run."""

    def act(self, state: PlatoonState, ego: int) -> float:
        """Commanded acceleration of ``ego`` [m/s^2]."""


class BatchDecider:
    """Fills the commands of a batch; one run's controller per slot.

    Slots are filled one run at a time (:meth:`start`); the decider keeps the run's controller (its per-run memory,
    its decision trace) until the slot's next run starts.
    """

    def __init__(self, slots: int, n_vehicles: int) -> None:
        self.controllers: list[RunController | None] = [None] * slots
        self.n_vehicles = n_vehicles

    def start(self, b: int, controller: RunController, scenario: str, cfg: Any, seed: int,
              head_v_next: list[float]) -> None:
        """Slot b starts a run driven by ``controller`` (reset and told the event, as ``run_event`` does)."""
        controller.reset(scenario, cfg, seed)
        controller.bind_event(head_v_next)
        self.controllers[b] = controller

    def decide(self, s: BatchArrays) -> None:
        """Write every active slot's AV commands into ``s.u``."""
        raise NotImplementedError

    def extras(self, b: int) -> dict[str, Any]:
        """What the run of slot b adds to its result's extras (e.g. a decision trace)."""
        return {}


class PerAVDecider(BatchDecider):
    """Any controller: its single-AV ``act`` for every AV, from a :class:`PlatoonState` of the slot."""

    def __init__(self, slots: int, n_vehicles: int, length: float, dt: float) -> None:
        super().__init__(slots, n_vehicles)
        self.length, self.dt = length, dt
        self.states: list[PlatoonState | None] = [None] * slots

    def start(self, b: int, controller: RunController, scenario: str, cfg: Any, seed: int,
              head_v_next: list[float]) -> None:
        """Reset the controller and give the slot its state object (updated in place every step)."""
        super().start(b, controller, scenario, cfg, seed, head_v_next)
        self.states[b] = PlatoonState(0, [], [], [], (False, *(c == "A" for c in scenario)), self.length, self.dt)

    def decide(self, s: BatchArrays) -> None:
        """Call each slot's controller for each of its AVs."""
        for b in np.flatnonzero(s.active).tolist():
            st, ctl = self.states[b], self.controllers[b]
            assert st is not None and ctl is not None
            n = int(s.n_veh[b])
            st.k = int(s.k[b])
            st.x, st.v, st.a = s.x[b, :n].tolist(), s.v[b, :n].tolist(), s.a[b, :n].tolist()
            act = ctl.act
            for i in range(1, n):
                if st.is_av[i]:
                    s.u[b, i] = float(act(st, i))

    def extras(self, b: int) -> dict[str, Any]:
        """The controller's decision trace, if it keeps one."""
        decisions = getattr(self.controllers[b], "decisions", None)
        return {"decisions": list(decisions)} if decisions else {}


__all__ = ["BatchDecider", "PerAVDecider", "RunController"]
