"""The paper's car-following MDP as a gymnasium environment (``akhcfs/CarFollowing-v0``).

One episode = one event of the chosen split in one mixed scenario (sampled per episode, 3 followers by
default as in the paper's training). The agent commands one ego AV (Eq. 7: a 1-D acceleration in
[-a_bound, a_bound]); it observes the ego's Eq. (6) state divided by :data:`akhcfs_sumo.mdp.OBS_SCALE` and
receives the reward of Eq. (15). Other AVs of the platoon are driven by a co-player: CACC by default, or any
callable (e.g. the learner's own greedy policy, for parameter sharing). Humans follow SUMO's IDM, exactly
(the platoon model is the default backend; ``backend="sumo"`` steps the real SUMO through libsumo).

The episode ends at the event's end (``truncated``: a time limit, not a terminal state) or at a collision
anywhere in the platoon (``terminated``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.cacc import CACCController
from akhcfs_sumo.data.events import Catalogue, Event, load_catalogue
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.mdp import normalised_observation, observation, reward_params, step_reward
from akhcfs_sumo.paths import DEFAULT_CATALOGUE
from akhcfs_sumo.scenarios import mixed_scenarios, parse_scenario
from akhcfs_sumo.sim.backend import Backend, make_backend
from akhcfs_sumo.sim.run import PlatoonRun
from akhcfs_sumo.vehicles.platoon import PlatoonState

CoPlayer = Callable[[PlatoonState, int], float]
"""A policy for the non-ego AVs: (state, vehicle index) -> commanded acceleration."""


class CarFollowingEnv(gymnasium.Env):
    """Single-ego car-following environment over NGSIM events and mixed scenarios.

    Args:
        events: the events to sample (default: the train split of the shipped catalogue).
        scenarios: scenario strings to sample (default: the mixed scenarios with ``n_followers``).
        n_followers: 3 (training, as the paper) or 4.
        cfg: co-simulation configuration.
        ego: which AV the agent drives: ``"random"`` (uniform over the scenario's AVs) or ``"first"``.
        co_player: ``"cacc"`` or a callable for the other AVs.
        backend: ``"model"`` (exact platoon model, fast) or ``"sumo"`` (libsumo).
        normalise: divide observations by OBS_SCALE (default) or return the raw Eq. (6) state.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium convention)

    def __init__(self, events: Sequence[Event] | Catalogue | None = None, scenarios: Sequence[str] | None = None,
                 n_followers: int = 3, cfg: Config | None = None, ego: str = "random",
                 co_player: str | CoPlayer = "cacc", backend: str = "model", normalise: bool = True) -> None:
        super().__init__()
        self.cfg = cfg or Config()
        if events is None:
            events = load_catalogue(DEFAULT_CATALOGUE).subset("train")
        self.events = list(events)
        if not self.events:
            raise ConfigError("CarFollowingEnv: no events")
        self.scenarios = [parse_scenario(s) for s in scenarios] if scenarios else mixed_scenarios(n_followers)
        if ego not in ("random", "first"):
            raise ConfigError(f"CarFollowingEnv: ego must be 'random' or 'first', got {ego!r}")
        if backend not in ("model", "sumo"):
            raise ConfigError(f"CarFollowingEnv: backend must be 'model' or 'sumo', got {backend!r}")
        self.ego_mode, self.backend_name, self.normalise = ego, backend, normalise
        self._cacc = CACCController(self.cfg)
        self.co_player: CoPlayer = self._cacc.act if co_player == "cacc" else co_player  # type: ignore[assignment]
        if not callable(self.co_player):
            raise ConfigError(f"CarFollowingEnv: co_player must be 'cacc' or a callable, got {co_player!r}")
        ab = self.cfg.av.a_bound
        self.action_space = spaces.Box(-ab, ab, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-1e4, 1e4, shape=(5,), dtype=np.float32)
        self._backend: Backend | None = None
        self._reward = reward_params(self.cfg)
        self.run: PlatoonRun | None = None
        self.ego = 1

    def _obs(self) -> np.ndarray:
        assert self.run is not None
        f = normalised_observation if self.normalise else observation
        return np.asarray(f(self.run.state, self.ego), dtype=np.float32)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: sample (or take from ``options``: event, scenario, ego) and build the platoon."""
        super().reset(seed=seed)
        options = options or {}
        rng = self.np_random
        event = options.get("event") or self.events[int(rng.integers(len(self.events)))]
        scenario = parse_scenario(options.get("scenario") or self.scenarios[int(rng.integers(len(self.scenarios)))])
        if self._backend is None:
            self._backend = make_backend(self.backend_name, self.cfg)
        self.run = PlatoonRun(event, scenario, self.cfg, self._backend)
        avs = self.run.av_idx
        self.ego = int(options.get("ego") or (avs[0] if self.ego_mode == "first" else avs[int(rng.integers(len(avs)))]))
        if self.ego not in avs:
            raise ConfigError(f"CarFollowingEnv: vehicle {self.ego} is not an AV of {scenario}")
        self._cacc.reset(scenario, self.cfg)
        return self._obs(), {"event_id": event.event_id, "scenario": scenario, "ego": self.ego}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the ego's acceleration; the other AVs act by the co-player; humans by IDM."""
        run = self.run
        if run is None:
            raise RuntimeError("call reset() before step()")
        st = run.state
        cmds = [0.0] * st.n_vehicles
        for i in run.av_idx:
            cmds[i] = float(np.asarray(action).reshape(-1)[0]) if i == self.ego else float(self.co_player(st, i))
        a_prev = st.a[self.ego]
        hit = run.step(cmds)
        r = step_reward(st, self.ego, a_prev, self._reward)  # Eq. (15)
        terminated = bool(hit)
        truncated = bool(not hit and st.k >= run.n_steps)
        info: dict[str, Any] = {"k": st.k}
        if hit:
            info["collision_pair"] = run.collision_pair
        return self._obs(), float(r), terminated, truncated, info

    def close(self) -> None:
        """Close SUMO if this environment started it."""
        if self._backend is not None:
            self._backend.close()
            self._backend = None
