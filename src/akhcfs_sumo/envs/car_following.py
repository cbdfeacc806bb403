"""The paper's car-following MDP as gymnasium environments (``akhcfs/CarFollowing-v0``).

An episode is one event of the chosen split in one mixed scenario (3 followers by default, as the paper trains).
An AV commands a 1-D acceleration in [-a_bound, a_bound] (Eq. 7), observes its Eq. (6) state divided by
:data:`akhcfs_sumo.mdp.OBS_SCALE` and receives the reward of Eq. (15); humans follow SUMO's IDM (the exact platoon
model by default, or the real SUMO through libsumo with ``backend="sumo"``). :class:`CarFollowingPlatoonEnv` is the
one place an episode is stepped: every AV of one platoon acts, and a collision ends the transitions the terminal rule
names (``terminal``, :func:`terminal_flags`). :class:`CarFollowingVecEnv` runs one such platoon per scenario as a
Stable-Baselines3-style vector env, :class:`CarFollowingEnv` is the single-ego gymnasium task on top of it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.cacc import CACCController
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import Catalogue, load_catalogue
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.mdp import normalised_observation, observation, reward_params, step_reward
from akhcfs_sumo.paths import DEFAULT_CATALOGUE
from akhcfs_sumo.scenarios import mixed_scenarios, parse_scenario
from akhcfs_sumo.sim.backend import Backend, make_backend
from akhcfs_sumo.sim.run import PlatoonRun
from akhcfs_sumo.vehicles.platoon import PlatoonState, scenario_is_av

CoPlayer = Callable[[PlatoonState, int], float]
"""A policy for the non-ego AVs: (state, vehicle index) -> commanded acceleration."""

TERMINAL_RULES = ("colliding", "all")
"""the values of the environments' ``terminal`` option (:func:`terminal_flags`; docs/paper_readings.md R26)"""


def terminal_flags(avs: Sequence[int], hit: bool, collider: int | None, rule: str) -> list[bool]:
    """Per AV (platoon indices ``avs``), whether its transition of this step is terminal (R26).

    Without a collision none is. With one, rule ``colliding`` ends only the transition of the vehicle that ran into
    its predecessor (``collider``, the rear vehicle of the contact; a human's collision ends no AV's), the others
    being truncated (the run stops, their values are bootstrapped); if the backend did not name the rear vehicle,
    every AV's ends. Rule ``all`` (the paper's literal reading) ends every AV's transition.
    """
    if not hit:
        return [False] * len(avs)
    if rule == "all" or collider is None:
        return [True] * len(avs)
    return [i == collider for i in avs]


def _default_events(events: Sequence[Event] | Catalogue | None, who: str) -> list[Event]:
    """The events to sample: ``events``, or the train split of the shipped catalogue; ConfigError if empty."""
    out = list(load_catalogue(DEFAULT_CATALOGUE).subset("train") if events is None else events)
    if not out:
        raise ConfigError(f"{who}: no events")
    return out


def _check_options(who: str, terminal: str, backend: str) -> None:
    """ConfigError naming ``who`` for a terminal rule or backend it does not know."""
    if terminal not in TERMINAL_RULES:
        raise ConfigError(f"{who}: terminal must be one of {', '.join(map(repr, TERMINAL_RULES))}, got {terminal!r}")
    if backend not in ("model", "sumo"):
        raise ConfigError(f"{who}: backend must be 'model' or 'sumo', got {backend!r}")


class CarFollowingPlatoonEnv:
    """Every AV of one platoon driven by the policy being trained, one platoon per episode (``make train``'s task).

    :meth:`reset` takes the event and the scenario from ``options`` or samples them, the event first, with the
    environment's seeded generator :attr:`rng`. With ``n`` the AVs of the episode's platoon (:attr:`avs`, in
    follower order), :meth:`step` takes ``(n, 1)`` (or ``(n,)``) accelerations and returns

    * observations ``(n, 5)`` float64: each AV's Eq. (6) state / ``OBS_SCALE`` (raw with ``normalise=False``);
    * rewards ``(n,)``: each AV's own Eq. (15) reward, plus ``terminal_reward`` where its transition is terminal
      (the trainer's ``train.collision_penalty``, R25; 0 by default);
    * terminated ``(n,)`` and truncated ``(n,)``: the AVs end together, at a collision or at the event's end; a
      collision makes terminal the transitions the ``terminal`` rule names (:func:`terminal_flags`), the others
      (and every AV at the event's end) are truncated;
    * info: ``k``, ``collision``, the Eq. (15) rewards without ``terminal_reward`` ``eq15_reward`` ``(n,)``, the
      Eq. (10) jerk magnitudes ``jerk`` ``(n,)`` of the step, and at a collision ``collision_pair`` and
      ``collider`` (the rear vehicle's index).

    The episode does not restart by itself: :meth:`reset` after it ended (:attr:`done`). :meth:`episode_state` /
    :meth:`restore_episode` keep an episode in progress across processes (the trainer's exact resume).
    """

    def __init__(self, events: Sequence[Event] | Catalogue | None = None, scenarios: Sequence[str] | None = None,
                 n_followers: int = 3, cfg: Config | None = None, terminal: str = "colliding",
                 terminal_reward: float = 0.0, backend: str = "model", normalise: bool = True,
                 seed: int | None = None) -> None:
        self.cfg = cfg or Config()
        self.events = _default_events(events, "CarFollowingPlatoonEnv")
        self.scenarios = [parse_scenario(s) for s in scenarios] if scenarios else mixed_scenarios(n_followers)
        _check_options("CarFollowingPlatoonEnv", terminal, backend)
        self.terminal, self.terminal_reward = terminal, float(terminal_reward)
        self.backend_name, self.normalise = backend, normalise
        ab = self.cfg.av.a_bound
        self.action_space = spaces.Box(-ab, ab, shape=(1,), dtype=np.float32)
        """one AV's action space"""
        self.observation_space = spaces.Box(-1e4, 1e4, shape=(5,), dtype=np.float32)
        """one AV's observation space"""
        self.rng = np.random.default_rng(seed)
        """the generator sampling each episode's event and scenario"""
        self.run: PlatoonRun | None = None
        """the episode's platoon (None before the first :meth:`reset`)"""
        self._backend: Backend | None = None
        self._reward = reward_params(self.cfg)

    @property
    def avs(self) -> list[int]:
        """The platoon indices of the episode's AVs, one per row of the arrays :meth:`step` takes and returns."""
        if self.run is None:
            raise RuntimeError("call reset() first")
        return self.run.av_idx

    @property
    def done(self) -> bool:
        """True before the first episode and after an episode ended."""
        return self.run is None or self.run.done

    def observations(self) -> np.ndarray:
        """The AVs' observations ``(n, 5)`` now."""
        run = self.run
        if run is None:
            raise RuntimeError("call reset() first")
        f = normalised_observation if self.normalise else observation
        return np.array([f(run.state, i) for i in run.av_idx])

    def _make_backend(self) -> Backend:
        if self._backend is None:
            self._backend = make_backend(self.backend_name, self.cfg)
        return self._backend

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (``options``: ``event``, ``scenario``; ``seed`` reseeds :attr:`rng`): observations, info."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        options = options or {}
        event = options.get("event") or self.events[int(self.rng.integers(len(self.events)))]
        scenario = options.get("scenario") or self.scenarios[int(self.rng.integers(len(self.scenarios)))]
        self.run = PlatoonRun(event, parse_scenario(scenario), self.cfg, self._make_backend())
        return self.observations(), {"event_id": event.event_id, "scenario": self.run.scenario,
                                     "avs": list(self.run.av_idx)}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Apply each AV's acceleration (humans by IDM): ``(obs, rewards, terminated, truncated, info)``."""
        run = self.run
        if run is None or run.done:
            raise RuntimeError("call reset() before step()" if run is None else "the episode has ended: reset()")
        st, avs = run.state, run.av_idx
        a = np.asarray(actions, dtype=np.float64).reshape(len(avs), -1)[:, 0]
        cmds = [0.0] * st.n_vehicles
        a_prev = [st.a[i] for i in avs]
        for j, i in enumerate(avs):
            cmds[i] = float(a[j])
        hit = run.step(cmds)
        eq15 = np.array([step_reward(st, i, a_prev[j], self._reward) for j, i in enumerate(avs)])  # Eq. (15)
        terminated = np.array(terminal_flags(avs, hit, run.collision_follower, self.terminal), dtype=bool)
        rewards = eq15
        if hit:
            rewards = eq15.copy()
            rewards[terminated] += self.terminal_reward
        truncated = ~terminated if run.done else np.zeros(len(avs), dtype=bool)
        info: dict[str, Any] = {"k": st.k, "collision": bool(hit), "eq15_reward": eq15,
                                "jerk": np.array([abs(st.a[i] - a_prev[j]) / st.dt for j, i in enumerate(avs)])}
        if hit:
            info["collision_pair"], info["collider"] = run.collision_pair, run.collision_follower
        return self.observations(), rewards, terminated, truncated, info

    def episode_state(self) -> dict[str, Any] | None:
        """The episode in progress as plain values (None if there is none): event, scenario, step, x, v, a."""
        if self.done:
            return None
        run = self.run
        assert run is not None
        st = run.state
        return {"event_id": run.event.event_id, "scenario": run.scenario, "k": st.k, "x": list(st.x),
                "v": list(st.v), "a": list(st.a), "n_nonfinite": run.n_nonfinite, "n_clipped": run.n_clipped}

    def restore_episode(self, state: dict[str, Any] | None) -> None:
        """Continue the episode of :meth:`episode_state` (None: no episode in progress).

        ValueError for an event that is not among :attr:`events`.
        """
        if state is None:
            self.run = None
            return
        by_id = {e.event_id: e for e in self.events}
        if state["event_id"] not in by_id:
            raise ValueError(f"event {state['event_id']} is not among the environment's events")
        run = PlatoonRun(by_id[state["event_id"]], state["scenario"], self.cfg, self._make_backend())
        st = run.state
        st.k, st.x, st.v, st.a = state["k"], list(state["x"]), list(state["v"]), list(state["a"])
        run.n_nonfinite, run.n_clipped = state["n_nonfinite"], state["n_clipped"]
        self.run = run

    def close(self) -> None:
        """Close SUMO if this environment started it."""
        if self._backend is not None:
            self._backend.close()
            self._backend = None


class CarFollowingEnv(gymnasium.Env):
    """Single-ego car-following environment over NGSIM events and mixed scenarios.

    The agent commands one ego AV; the platoon's other AVs are driven by a co-player (CACC by default, or any
    callable, e.g. the learner's own greedy policy). The episode ends at the event's end (``truncated``) or at a
    collision, which ``terminated`` marks where the ``terminal`` rule ends the ego's transition (``"colliding"``:
    the ego ran into its predecessor; ``"all"``: any collision); ``info["collision"]`` says whether one happened.
    Stepped by :class:`CarFollowingPlatoonEnv`.

    Args:
        events: the events to sample (default: the train split of the shipped catalogue).
        scenarios: scenario strings to sample (default: the mixed scenarios with ``n_followers``).
        n_followers: 3 (training, as the paper) or 4.
        cfg: co-simulation configuration.
        ego: which AV the agent drives: ``"random"`` (uniform over the scenario's AVs) or ``"first"``.
        co_player: ``"cacc"`` or a callable for the other AVs.
        backend: ``"model"`` (exact platoon model, fast) or ``"sumo"`` (libsumo).
        normalise: divide observations by OBS_SCALE (default) or return the raw Eq. (6) state.
        terminal: the terminal rule, ``"colliding"`` (default) or ``"all"`` (:func:`terminal_flags`).
    """

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium convention)

    def __init__(self, events: Sequence[Event] | Catalogue | None = None, scenarios: Sequence[str] | None = None,
                 n_followers: int = 3, cfg: Config | None = None, ego: str = "random",
                 co_player: str | CoPlayer = "cacc", backend: str = "model", normalise: bool = True,
                 terminal: str = "colliding") -> None:
        super().__init__()
        self.cfg = cfg or Config()
        if ego not in ("random", "first"):
            hint = (": one policy for every AV is the vector env akhcfs_sumo.envs.car_following.CarFollowingVecEnv "
                    "(akhcfs_sumo.envs.sb3.CarFollowingSB3VecEnv for Stable-Baselines3)") if ego == "all" else ""
            raise ConfigError(f"CarFollowingEnv: ego must be 'random' or 'first', got {ego!r}{hint}")
        _check_options("CarFollowingEnv", terminal, backend)
        self.platoon = CarFollowingPlatoonEnv(_default_events(events, "CarFollowingEnv"), scenarios, n_followers,
                                              self.cfg, terminal, backend=backend, normalise=normalise)
        """the platoon stepped underneath"""
        self.events, self.scenarios = self.platoon.events, self.platoon.scenarios
        self.ego_mode, self.backend_name, self.normalise = ego, backend, normalise
        self._cacc = CACCController(self.cfg)
        self.co_player: CoPlayer = self._cacc.act if co_player == "cacc" else co_player  # type: ignore[assignment]
        if not callable(self.co_player):
            raise ConfigError(f"CarFollowingEnv: co_player must be 'cacc' or a callable, got {co_player!r}")
        self.action_space = self.platoon.action_space
        self.observation_space = self.platoon.observation_space
        self.ego = 1
        self._slot = 0

    @property
    def run(self) -> PlatoonRun | None:
        """The episode's platoon run."""
        return self.platoon.run

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: sample (or take from ``options``: event, scenario, ego) and build the platoon."""
        super().reset(seed=seed)
        options = options or {}
        rng = self.np_random
        event = options.get("event") or self.events[int(rng.integers(len(self.events)))]
        scenario = parse_scenario(options.get("scenario") or self.scenarios[int(rng.integers(len(self.scenarios)))])
        obs, _ = self.platoon.reset(options={"event": event, "scenario": scenario})
        avs = self.platoon.avs
        self.ego = int(options.get("ego") or (avs[0] if self.ego_mode == "first" else avs[int(rng.integers(len(avs)))]))
        if self.ego not in avs:
            raise ConfigError(f"CarFollowingEnv: vehicle {self.ego} is not an AV of {scenario}")
        self._slot = avs.index(self.ego)
        self._cacc.reset(scenario, self.cfg)
        return obs[self._slot].astype(np.float32), {"event_id": event.event_id, "scenario": scenario, "ego": self.ego}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the ego's acceleration; the other AVs act by the co-player; humans by IDM."""
        if self.run is None:
            raise RuntimeError("call reset() before step()")
        st, ego = self.run.state, self.ego
        a_ego = float(np.asarray(action).reshape(-1)[0])
        acts = [a_ego if i == ego else float(self.co_player(st, i)) for i in self.platoon.avs]
        obs, rewards, terminated, truncated, info = self.platoon.step(acts)
        j = self._slot
        out: dict[str, Any] = {"k": info["k"], "collision": info["collision"]}
        if info["collision"]:
            out["collision_pair"] = info["collision_pair"]
        return obs[j].astype(np.float32), float(rewards[j]), bool(terminated[j]), bool(truncated[j]), out

    def close(self) -> None:
        """Close SUMO if this environment started it."""
        self.platoon.close()


class CarFollowingVecEnv:
    """Every AV of every platoon driven by the one policy being trained, as a vector environment.

    Layout: the environment runs ``copies`` platoons of each scenario of ``scenarios`` at once (default: the 7
    three-follower mixed scenarios, one platoon each), and every AV of every platoon is one slot, so
    ``num_envs`` is fixed (12 for the default: 1 + 1 + 2 + 1 + 2 + 2 + 3 AVs), with slots ordered by copy,
    scenario, then follower position (:attr:`slots`). One :meth:`step` moves every platoon one step
    (:class:`CarFollowingPlatoonEnv`, one per platoon):

    * observation ``(num_envs, 5)`` float32: slot j's Eq. (6) state divided by ``OBS_SCALE`` (raw with
      ``normalise=False``) (``observation_space`` / ``action_space`` are the single-slot spaces, as in
      Stable-Baselines3);
    * action ``(num_envs, 1)`` (or ``(num_envs,)``): each AV's commanded acceleration in [-a_bound, a_bound];
    * reward ``(num_envs,)`` float64: each AV's own Eq. (15) reward of the transition;
    * done ``(num_envs,)``: a platoon's slots end together, at a collision in it or at the end of its event. A slot
      whose transition is not terminal by the ``terminal`` rule (:func:`terminal_flags`: at a collision, with
      ``"colliding"``, the AVs that did not run into their predecessor; every slot at the event's end) has
      ``info["TimeLimit.truncated"]`` True, so Stable-Baselines3 bootstraps its value. The platoon restarts at once
      on a new event of the same scenario (Stable-Baselines3's autoreset: the returned observation is the new
      episode's, the last one is ``info["terminal_observation"]``).

    Every episode samples its event from ``events`` with the environment's seeded generator (:meth:`seed`,
    ``reset(seed=)``). Platoons step on the exact platoon model (libsumo holds one simulation per process).
    The class follows Stable-Baselines3's ``VecEnv`` protocol without importing it; ``akhcfs_sumo.envs.sb3``
    makes it an SB3 ``VecEnv`` (``TD3("MlpPolicy", CarFollowingSB3VecEnv())``).
    """

    render_mode = None

    def __init__(self, events: Sequence[Event] | Catalogue | None = None, scenarios: Sequence[str] | None = None,
                 n_followers: int = 3, cfg: Config | None = None, copies: int = 1, normalise: bool = True,
                 seed: int | None = None, terminal: str = "colliding") -> None:
        self.cfg = cfg or Config()
        self.events = _default_events(events, "CarFollowingVecEnv")
        self.scenarios = [parse_scenario(s) for s in scenarios] if scenarios else mixed_scenarios(n_followers)
        if copies < 1:
            raise ConfigError(f"CarFollowingVecEnv: copies must be >= 1, got {copies}")
        _check_options("CarFollowingVecEnv", terminal, "model")
        self.normalise, self.terminal = normalise, terminal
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
        self.platoons = [CarFollowingPlatoonEnv(self.events, [sc], cfg=self.cfg, terminal=terminal,
                                                normalise=normalise) for sc in self._groups]
        """one platoon environment per platoon"""
        self.action_space = self.platoons[0].action_space
        self.observation_space = self.platoons[0].observation_space
        self._rng = np.random.default_rng(seed)
        self._actions: np.ndarray | None = None
        self.episode_returns = np.zeros(self.num_envs)
        self.episode_lengths = np.zeros(self.num_envs, dtype=np.int64)

    @property
    def runs(self) -> list[PlatoonRun | None]:
        """Each platoon's run (None before :meth:`reset`)."""
        return [p.run for p in self.platoons]

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Reseed the event sampling (takes effect at the next episode of each platoon)."""
        self._rng = np.random.default_rng(seed)
        return [seed] * self.num_envs

    def _start(self, g: int) -> np.ndarray:
        """A new episode of platoon ``g`` on a sampled event: its observations."""
        event = self.events[int(self._rng.integers(len(self.events)))]
        obs, _ = self.platoons[g].reset(options={"event": event, "scenario": self._groups[g]})
        return obs

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start every platoon on a sampled event; the observations ``(num_envs, 5)``."""
        if seed is not None:
            self.seed(seed)
        obs = np.zeros((self.num_envs, 5), dtype=np.float32)
        for g, slots in enumerate(self._group_slots):
            obs[slots] = self._start(g)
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
            platoon = self.platoons[g]
            run = platoon.run
            if run is None:
                raise RuntimeError("call reset() before step()")
            obs[slots], rewards[slots], _, truncated, info = platoon.step(a[slots])
            self.episode_returns[slots] += rewards[slots]
            self.episode_lengths[slots] += 1
            if platoon.done:
                new = self._start(g)
                for k, j in enumerate(slots):
                    infos[j] = {"terminal_observation": obs[j].copy(), "TimeLimit.truncated": bool(truncated[k]),
                                "event_id": run.event.event_id, "scenario": run.scenario,
                                "collision": info["collision"],
                                "episode": {"r": float(self.episode_returns[j]), "l": int(self.episode_lengths[j])}}
                    if info["collision"]:
                        infos[j]["collision_pair"] = info["collision_pair"]
                    obs[j] = new[k]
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
        for p in self.platoons:
            p.close()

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
