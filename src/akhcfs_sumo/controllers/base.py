"""The controller interface: what an AV commands, given the platoon state (the registry is ``registry.py``)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.batch_decider import BatchDecider, PerAVDecider
from akhcfs_sumo.vehicles.platoon import PlatoonState


class Controller(ABC):
    """An AV controller: observes the platoon state, returns the commanded acceleration of one AV.

    Subclasses implement :meth:`act`; :meth:`reset` is called once per run before the first step with the
    run's scenario, configuration and seed. A controller may keep per-AV memory between steps (reset clears
    it); a hybrid composes other controllers and asks them what they would do from a cloned state. Many runs
    stepped together (``sim/batch.py``) are decided by :meth:`batch_decider`: :meth:`act` per AV unless the
    controller has a compiled batched form of its own.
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

    def batch_decider(self, slots: int, n_vehicles: int, length: float, dt: float) -> BatchDecider:
        """The decider of a batch of ``slots`` runs of this controller (platoons of up to ``n_vehicles``).

        The default calls :meth:`act` for each AV (:class:`~akhcfs_sumo.controllers.batch_decider.PerAVDecider`,
        with the vehicle length [m] and step [s] of its :class:`PlatoonState`): right for every controller. A
        controller with a compiled batched form overrides this method for its own class only (``type(self) is``
        the class, else ``super()``), so that a subclass overriding :meth:`act` is decided per AV.
        """
        return PerAVDecider(slots, n_vehicles, length, dt)

    def describe(self) -> dict[str, Any]:
        """Parameters worth recording next to the results."""
        return {"name": self.name}
