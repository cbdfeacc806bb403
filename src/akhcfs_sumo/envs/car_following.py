"""The paper's car-following MDP as a gymnasium environment (``akhcfs/CarFollowing-v0``).

One episode = one event of the chosen split in one mixed scenario (sampled per episode, 3 followers by
default as in the paper's training). The agent commands one ego AV (Eq. 7: a 1-D acceleration in
[-a_bound, a_bound]); it observes the ego's Eq. (6) state divided by :data:`akhcfs_sumo.mdp.OBS_SCALE` and
receives the reward of Eq. (15). Other AVs of the platoon are driven by a co-player: CACC by default, or any
callable (e.g. the learner's own greedy policy, for parameter sharing). Humans follow SUMO's IDM, exactly
(the platoon model is the default backend; ``backend="sumo"`` steps the real SUMO through libsumo).

The episode ends at the event's end (``truncated``: a time limit, not a terminal state) or at a collision
anywhere in the platoon (``terminated``).

:class:`CarFollowingVecEnv` is the mode in which one policy drives every AV, as the evaluation does: a vector
environment with one slot per AV (layout in its docstring; Stable-Baselines3 takes it through
:mod:`akhcfs_sumo.envs.sb3`).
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
from akhcfs_sumo.vehicles.platoon import PlatoonState, scenario_is_av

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
            hint = (": one policy for every AV is the vector env akhcfs_sumo.envs.car_following.CarFollowingVecEnv "
                    "(akhcfs_sumo.envs.sb3.CarFollowingSB3VecEnv for Stable-Baselines3)") if ego == "all" else ""
            raise ConfigError(f"CarFollowingEnv: ego must be 'random' or 'first', got {ego!r}{hint}")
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


def _default_events(events: Sequence[Event] | Catalogue | None, who: str) -> list[Event]:
    """The events to sample: ``events``, or the train split of the shipped catalogue; ConfigError if empty."""
    out = list(load_catalogue(DEFAULT_CATALOGUE).subset("train") if events is None else events)
    if not out:
        raise ConfigError(f"{who}: no events")
    return out


class CarFollowingVecEnv:
    """Every AV of every platoon driven by the one policy being trained, as a vector environment.

    Layout: the environment runs ``copies`` platoons of each scenario of ``scenarios`` at once (default: the 7
    three-follower mixed scenarios, one platoon each), and every AV of every platoon is one slot, so
    ``num_envs`` is fixed (12 for the default: 1 + 1 + 2 + 1 + 2 + 2 + 3 AVs), with slots ordered by copy,
    scenario, then follower position (:attr:`slots`). One :meth:`step` moves every platoon one step:

    * observation ``(num_envs, 5)`` float32: slot j's Eq. (6) state divided by ``OBS_SCALE`` (raw with
      ``normalise=False``), as in :class:`CarFollowingEnv` (``observation_space`` / ``action_space`` are the
      single-slot spaces, as in Stable-Baselines3);
    * action ``(num_envs, 1)`` (or ``(num_envs,)``): each AV's commanded acceleration in [-a_bound, a_bound];
    * reward ``(num_envs,)`` float64: each AV's own Eq. (15) reward of the transition (the trainer's parameter sharing,
      ``make train``);
    * done ``(num_envs,)``: a platoon's slots end together, at a collision anywhere in it (terminated) or at the
      end of its event (truncated: ``info["TimeLimit.truncated"]`` is True). The platoon restarts at once on a
      new event of the same scenario (Stable-Baselines3's autoreset: the returned observation is the new
      episode's, the last one is ``info["terminal_observation"]``).

    Every episode samples its event from ``events`` with the environment's seeded generator (:meth:`seed`,
    ``reset(seed=)``). Platoons step on the exact platoon model (libsumo holds one simulation per process).
    The class follows Stable-Baselines3's ``VecEnv`` protocol without importing it; ``akhcfs_sumo.envs.sb3``
    makes it an SB3 ``VecEnv`` (``TD3("MlpPolicy", CarFollowingSB3VecEnv())``).
    """

    render_mode = None

    def __init__(self, events: Sequence[Event] | Catalogue | None = None, scenarios: Sequence[str] | None = None,
                 n_followers: int = 3, cfg: Config | None = None, copies: int = 1, normalise: bool = True,
                 seed: int | None = None) -> None:
        self.cfg = cfg or Config()
        self.events = _default_events(events, "CarFollowingVecEnv")
        self.scenarios = [parse_scenario(s) for s in scenarios] if scenarios else mixed_scenarios(n_followers)
        if copies < 1:
            raise ConfigError(f"CarFollowingVecEnv: copies must be >= 1, got {copies}")
        self.normalise = normalise
        groups = [(c, sc) for c in range(copies) for sc in self.scenarios]
        self.slots: list[tuple[int, str, int]] = []
        """per slot: (platoon, scenario, vehicle index of its AV)"""
        self._group_slots: list[list[int]] = []
        for g, (_, sc) in enumerate(groups):
            avs = [i for i, av in enumerate(scenario_is_av(sc)) if av]
            self._group_slots.append(list(range(len(self.slots), len(self.slots) + len(avs))))
            self.slots.extend((g, sc, i) for i in avs)
        self._groups = [sc for _, sc in groups]
        self.num_envs = len(self.slots)
        ab = self.cfg.av.a_bound
        self.action_space = spaces.Box(-ab, ab, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(-1e4, 1e4, shape=(5,), dtype=np.float32)
        self._backends: list[Backend] = [make_backend("model", self.cfg) for _ in groups]
        self._reward = reward_params(self.cfg)
        self.runs: list[PlatoonRun | None] = [None] * len(groups)
        self._rng = np.random.default_rng(seed)
        self._actions: np.ndarray | None = None
        self.episode_returns = np.zeros(self.num_envs)
        self.episode_lengths = np.zeros(self.num_envs, dtype=np.int64)

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Reseed the event sampling (takes effect at the next episode of each platoon)."""
        self._rng = np.random.default_rng(seed)
        return [seed] * self.num_envs

    def _start(self, g: int) -> PlatoonRun:
        event = self.events[int(self._rng.integers(len(self.events)))]
        run = PlatoonRun(event, self._groups[g], self.cfg, self._backends[g])
        self.runs[g] = run
        return run

    def _slot_obs(self, run: PlatoonRun, slot: int) -> np.ndarray:
        f = normalised_observation if self.normalise else observation
        return np.asarray(f(run.state, self.slots[slot][2]), dtype=np.float32)

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start every platoon on a sampled event; the observations ``(num_envs, 5)``."""
        if seed is not None:
            self.seed(seed)
        obs = np.zeros((self.num_envs, 5), dtype=np.float32)
        for g, slots in enumerate(self._group_slots):
            run = self._start(g)
            for j in slots:
                obs[j] = self._slot_obs(run, j)
        self.episode_returns[:] = 0.0
        self.episode_lengths[:] = 0
        return obs

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Move every platoon one step with one action per slot: ``(obs, rewards, dones, infos)``."""
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)[:, 0]
        obs = np.zeros((self.num_envs, 5), dtype=np.float32)
        rewards = np.zeros(self.num_envs)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for g, slots in enumerate(self._group_slots):
            run = self.runs[g]
            if run is None:
                raise RuntimeError("call reset() before step()")
            st = run.state
            cmds = [0.0] * st.n_vehicles
            for j in slots:
                cmds[self.slots[j][2]] = float(a[j])
            a_prev = [st.a[self.slots[j][2]] for j in slots]
            hit = run.step(cmds)
            for j, ap in zip(slots, a_prev, strict=True):
                rewards[j] = step_reward(st, self.slots[j][2], ap, self._reward)  # Eq. (15)
                obs[j] = self._slot_obs(run, j)
            self.episode_returns[slots] += rewards[slots]
            self.episode_lengths[slots] += 1
            if run.done:
                truncated = not hit
                new = self._start(g)
                for j in slots:
                    infos[j] = {"terminal_observation": obs[j].copy(), "TimeLimit.truncated": truncated,
                                "event_id": run.event.event_id, "scenario": run.scenario, "collision": bool(hit),
                                "episode": {"r": float(self.episode_returns[j]), "l": int(self.episode_lengths[j])}}
                    if hit:
                        infos[j]["collision_pair"] = run.collision_pair
                    obs[j] = self._slot_obs(new, j)
                    dones[j] = True
                self.episode_returns[slots] = 0.0
                self.episode_lengths[slots] = 0
        return obs, rewards, dones, infos

    def step_async(self, actions: Any) -> None:
        """Stable-Baselines3's two-part step: remember the actions."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Stable-Baselines3's two-part step: step with the remembered actions."""
        if self._actions is None:
            raise RuntimeError("step_async() first")
        actions, self._actions = self._actions, None
        return self.step(actions)

    def close(self) -> None:
        """Release the platoon backends."""
        for b in self._backends:
            b.close()

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [int(indices)] if isinstance(indices, int | np.integer) else [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """An attribute of the environment, once per slot asked for (the slots share one environment)."""
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute of the environment (the slots share one environment)."""
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        """Call a method of the environment once per slot asked for."""
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        """No slot is wrapped (it is not a gymnasium.Env)."""
        return [False for _ in self._indices(indices)]
