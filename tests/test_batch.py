"""Many platoons in one SUMO simulation (sim/batch.py): every run's result is the same bits batched and alone."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.batch_decider import PerAVDecider
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.errors import ConfigError, RoadTooShortError
from akhcfs_sumo.paths import DEFAULT_CATALOGUE
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.batch import Job, run_batch
from akhcfs_sumo.sim.run import RunResult, run_event
from akhcfs_sumo.stress import stress_events
from conftest import make_event

FIELDS = ("steps", "n_steps_event", "collision", "collision_step", "collision_pair", "collision_source",
          "n_nonfinite_commands", "n_clipped_commands", "collision_follower", "event_id", "scenario", "seed",
          "controller")


def same_result(a: RunResult, b: RunResult) -> list[str]:
    """The fields in which two results differ (traces compared bit for bit, NaN equal to NaN)."""
    diff = [f for f in FIELDS if getattr(a, f) != getattr(b, f)]
    for f in ("x", "v", "a", "u"):
        ta, tb = getattr(a.trace, f), getattr(b.trace, f)
        if ta.shape != tb.shape or not np.array_equal(ta, tb, equal_nan=True):
            diff.append(f"trace.{f}")
    if nan_safe(a.extras) != nan_safe(b.extras):
        diff.append("extras")
    return diff


def nan_safe(obj: Any) -> Any:
    """``obj`` with every NaN float replaced by a marker (NaN != NaN would make equal records differ)."""
    if isinstance(obj, float) and obj != obj:
        return "NaN"
    if isinstance(obj, dict):
        return {k: nan_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [nan_safe(v) for v in obj]
    return obj


def alone_and_batched(jobs: list[Job], make: Any, cfg: Config, slots: int) -> list[tuple[Job, list[str]]]:
    """Each job run alone (the single-road SUMO, emissions on) and batched; the differing fields per job."""
    backend = make_backend("sumo", cfg, emissions=True)
    alone = {id(j): run_event(j.event, j.scenario, make(j), cfg, backend=backend, seed=j.seed,
                              max_steps=j.max_steps) for j in jobs}
    backend.close()
    got = list(run_batch(jobs, make, cfg, slots=slots, emissions=True))
    assert sorted(id(j) for j, _ in got) == sorted(alone)
    return [(j, same_result(alone[id(j)], r)) for j, r in got]


def test_events(n: int) -> list[Any]:
    """The first n test events of the shipped catalogue."""
    return list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:n]


test_events.__test__ = False  # type: ignore[attr-defined]  # a helper, not a test


@pytest.mark.slow
@pytest.mark.parametrize(("controller", "overrides", "n_events"), [
    ("cacc", [], 20), ("td3", [], 20), ("hcfs", [], 20),
    ("akhcfs", ["akhcfs.mcts_depth=N"], 20),  # the search's code is the same at both depths (max_depth differs)
    ("akhcfs", [], 4),  # the default depth M: ~6x the cost per decision, so fewer events
])
def test_batched_runs_equal_alone_runs_bit_for_bit(controller: str, overrides: list[str], n_events: int):
    """n test events x 15 scenarios and the collision-prone stress events, refilled through 16 roads."""
    cfg = build_config(controller, None, overrides)
    events = test_events(n_events)
    jobs = [Job(e, sc, seed, None) for e in events for seed, sc in enumerate(mixed_scenarios(4))]
    stress = [e for e in stress_events() if e.event_id in ("stress:brake_a6_v20", "stress:wave_a6_p10")]
    jobs += [Job(e, sc, 0, None) for e in stress for sc in ("HAAA", "AHAA", "AAAA", "HHHA")]
    out = alone_and_batched(jobs, lambda j: make_controller(controller, cfg), cfg, slots=16)
    bad = [(j.event.event_id, j.scenario, d) for j, d in out if d]
    assert not bad, bad[:5]
    assert len(out) >= 15 * n_events  # jobs whose platoon does not fit the road are left out


def test_batched_runs_equal_alone_runs_quick(cfg: Config):
    """A quick version: 3 events x 15 scenarios of CACC and AK-HCFS (trace on), more runs than roads."""
    events = test_events(3)
    for name, opts in (("cacc", {}), ("akhcfs", {"trace_decisions": True})):
        c = build_config(name, None, [])
        jobs = [Job(e, sc, 7, 120) for e in events for sc in mixed_scenarios(4)]
        out = alone_and_batched(jobs, lambda j, n=name, o=opts, c=c: make_controller(n, c, **o), c, slots=8)
        assert all(not d for _, d in out), [(j.event.event_id, j.scenario, d) for j, d in out if d][:3]


class Creep(Controller):
    """A user's controller through the single-AV interface: a gap-proportional command with memory."""

    name = "creep"

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:
        self.memory: dict[int, float] = {}
        self.seed = seed

    def act(self, state: Any, ego: int) -> float:
        g = state.gap(ego) - 2.0 - 1.2 * state.v[ego]
        prev = self.memory.get(ego, g)
        self.memory[ego] = g
        return 0.3 * g + 0.8 * (g - prev) / state.dt + 0.001 * self.seed


def test_a_users_controller_gives_the_same_runs_batched_and_alone(cfg: Config):
    """A controller the batch has no compiled form for runs per AV, with the same results."""
    assert isinstance(Creep().batch_decider(4, 5, 5.0, 0.1), PerAVDecider)
    jobs = [Job(e, sc, i, None) for i, (e, sc) in enumerate(
        (e, sc) for e in test_events(2) for sc in ("HAAA", "AHAH", "AAAA", "HHAA", "AAHA"))]
    jobs.append(Job(stress_events()[0], "AAAA", 3, None))
    out = alone_and_batched(jobs, lambda j: Creep(), cfg, slots=4)
    assert all(not d for _, d in out), [(j.event.event_id, j.scenario, d) for j, d in out if d]


def test_collisions_end_their_run_and_free_the_road(cfg: Config):
    """A crash on one road ends that run only; the road takes the next run; the others go on unchanged."""
    v = np.concatenate([np.full(50, 20.0), np.maximum(20.0 - 9.0 * 0.1 * np.arange(1, 40), 0.0), np.zeros(100)])
    crash = make_event(v, "syn:crash")
    steady = make_event(np.full(300, 15.0), "syn:steady")
    ctl = "td3"
    c = build_config(ctl, None, [])
    jobs = [Job(crash, "AAAA", 0, None), Job(steady, "HAAA", 0, None), Job(crash, "HHHH", 0, None),
            Job(steady, "AAAA", 0, None)]
    out = alone_and_batched(jobs, lambda j: make_controller(ctl, c), c, slots=2)
    assert all(not d for _, d in out), [(j.event.event_id, j.scenario, d) for j, d in out if d]
    got = {(j.event.event_id, j.scenario): r for j, r in run_batch(jobs, lambda j: make_controller(ctl, c), c,
                                                                   slots=2)}
    assert got[("syn:steady", "HAAA")].steps == 299 and not got[("syn:steady", "HAAA")].collision


def test_a_job_that_cannot_start_is_reported_and_the_batch_goes_on(cfg: Config):
    long = make_event(np.full(3000, 30.0), "syn:too_long")
    ok = make_event(np.full(100, 10.0), "syn:ok")
    errors: list[tuple[str, str]] = []
    jobs = [Job(long, "HAAA"), Job(ok, "HAAA"), Job(ok, "AAAA")]
    got = list(run_batch(jobs, lambda j: make_controller("cacc", cfg), cfg, slots=2,
                         on_error=lambda j, e: errors.append((j.event.event_id, type(e).__name__))))
    assert [(j.event.event_id, j.scenario) for j, _ in got] == [("syn:ok", "HAAA"), ("syn:ok", "AAAA")]
    assert errors == [("syn:too_long", RoadTooShortError.__name__)]
    with pytest.raises(RoadTooShortError):
        list(run_batch(jobs, lambda j: make_controller("cacc", cfg), cfg, slots=2))
    with pytest.raises(ConfigError, match="batch slots"):
        list(run_batch(jobs, lambda j: make_controller("cacc", cfg), cfg, slots=65))


def test_only_the_humans_are_read_back_and_a_speed_sumo_would_change_reads_all(cfg: Config, monkeypatch):
    """Scripted vehicles (head, AVs) are computed as SUMO moves them; a set speed above v_max reads everyone.

    Counts the position reads of the SWIG path (``fast=False``; the C++ fast step's reads are counted in
    ``tests/test_fast_step.py``): at a platoon's insertion every vehicle, then per step the humans only. With
    ``v_max`` forced to 0 every step has a set speed SUMO would not take as it is, so every vehicle is read, and
    the runs are still the alone runs bit for bit.
    """
    import akhcfs_sumo.sim.batch as batch_mod

    jobs = [Job(e, sc, 0, 60) for e in test_events(1) for sc in ("HAAA", "AHAH", "AAAA", "HHHA")]
    make = lambda j: make_controller("cacc", cfg)  # noqa: E731
    counts: dict[str, int] = {}
    init = batch_mod._Roads.__init__

    def counting_init(self: Any, *args: Any, **kwargs: Any) -> None:
        init(self, *args, **kwargs)
        pos = self.pos

        def counted(vid: str) -> float:
            counts["pos"] = counts.get("pos", 0) + 1
            return float(pos(vid))

        self.pos = counted
        if counts.get("force_read_all"):
            self.v_max = 0.0

    monkeypatch.setattr(batch_mod._Roads, "__init__", counting_init)
    for force in (False, True):
        counts.clear()
        counts["force_read_all"] = int(force)
        got = list(run_batch(jobs, make, cfg, slots=4, fast=False))
        steps = {j.scenario: r.steps for j, r in got}
        humans = sum(steps[sc] * sc.count("H") for sc in steps)
        everyone = sum(steps[sc] * (1 + len(sc)) for sc in steps)
        inserted = sum(1 + len(sc) for sc in steps)
        assert counts["pos"] == inserted + (everyone if force else humans), (force, counts, steps)
        backend = make_backend("sumo", cfg)
        for j, r in got:
            assert not same_result(run_event(j.event, j.scenario, make(j), cfg, backend=backend, seed=j.seed,
                                             max_steps=j.max_steps), r), (force, j.scenario)
        backend.close()


@pytest.mark.parametrize(("controller", "overrides", "counter"), [
    ("akhcfs", ["akhcfs.mcts_depth=N"], "searched"), ("hcfs", [], "computed")])
def test_decisions_with_the_same_inputs_are_made_once(controller: str, overrides: list[str], counter: str,
                                                      monkeypatch):
    """Scenarios that differ only behind an AV give it the same decision inputs: one decision, copied, same runs.

    Vehicles behind never act on those in front (SUMO's car following looks ahead only, and so do the AK-HCFS and
    HCFS lookaheads), so on one event with one seed the 32 AVs of the 15 four-follower scenarios have 15 distinct
    platoons in front of them (1 + 2 + 4 + 8 prefixes ending in A) at every step.
    """
    cfg = build_config(controller, None, overrides)
    cls = type(make_controller(controller, cfg))
    own = cls.batch_decider
    got: dict[bool, Any] = {}
    results: dict[bool, dict[str, RunResult]] = {}
    for share in (True, False):
        def spy(self: Controller, *args: Any, share: bool = share, **kw: Any) -> Any:
            d = own(self, *args, **kw)
            d.share = share
            got[share] = d
            return d

        monkeypatch.setattr(cls, "batch_decider", spy)
        jobs = [Job(test_events(1)[0], sc, 0, 30) for sc in mixed_scenarios(4)]
        results[share] = {j.scenario: r for j, r in run_batch(jobs, lambda j: make_controller(controller, cfg), cfg,
                                                                slots=16)}
    assert all(r.steps == 30 and not r.collision for r in results[True].values())
    n_av = sum(sc.count("A") for sc in mixed_scenarios(4))
    assert (n_av, got[True].decisions, getattr(got[True], counter)) == (32, 30 * 32, 30 * 15)
    assert got[False].decisions == getattr(got[False], counter) == 30 * 32
    bad = {sc: same_result(results[True][sc], results[False][sc]) for sc in results[True]}
    assert not any(bad.values()), bad
