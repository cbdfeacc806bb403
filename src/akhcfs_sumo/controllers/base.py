"""The controller interface: what an AV commands, given the platoon state (the registry is ``registry.py``)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

from akhcfs_sumo.config import Config
from akhcfs_sumo.vehicles.platoon import PlatoonState


class Controller(ABC):
    """An AV controller: observes the platoon state, returns the commanded acceleration of one AV.

    Subclasses implement :meth:`act`; :meth:`reset` is called once per run before the first step with the
    run's scenario, configuration and seed. A controller may keep per-AV memory between steps (reset clears
    it); a hybrid composes other controllers and asks them what they would do from a cloned state.
    """

    name: str = "controller"

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:  # noqa: B027 (optional hook)
        """Prepare for a new run (clear per-run memory)."""

    @abstractmethod
    def act(self, state: PlatoonState, ego: int) -> float:
        """Commanded acceleration of vehicle ``ego`` at step ``state.k`` [m/s^2] (clipped to +-a_bound later)."""

    def bind_event(self, head_v_next: list[float]) -> None:  # noqa: B027 (optional hook)
        """Told the recorded head speeds of the run (used only by lookahead with ``head_prediction: oracle``)."""

    def observe(self, state: PlatoonState, ego: int, applied: float) -> None:  # noqa: B027 (optional hook)
        """Told, after the step, which command was actually applied to ``ego`` (e.g. after a safety fallback)."""

    def steady_gap(self, v: float) -> float | None:
        """The bumper gap this controller keeps behind a leader at its own steady speed ``v`` [m], where it has one.

        Used by ``sim.initial_condition: equilibrium`` (R33); None (the default) stands for the MDP's optimum
        (:func:`akhcfs_sumo.vehicles.platoon.av_steady_gap`).
        """
        return None

    def describe(self) -> dict[str, Any]:
        """Parameters worth recording next to the results."""
        return {"name": self.name}
