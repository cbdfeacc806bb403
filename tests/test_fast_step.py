"""The C++ fast step of the batch driver (sim/fast_step.py, csrc/fast_step.cpp): the same bits as the SWIG path.

The pure-Python path of ``run_batch`` (``fast=False``) is the oracle: every run through the extension must give the
same RunResult (traces, counters, collisions, energy) bit for bit, for several events, scenarios and controllers,
with energy on and off, through collisions and through steps that read every vehicle. Where the extension is
unavailable the batch falls back with one line on stderr; a C++ exception reaches Python as a SumoError.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest

import akhcfs_sumo.sim.batch as batch_mod
import akhcfs_sumo.sim.fast_step as fast_step
from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.errors import SumoError
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.batch import Job, run_batch
from akhcfs_sumo.stress import stress_events
from conftest import make_event
from test_batch import same_result, test_events

UNAVAILABLE = fast_step.load_extension()
needs_extension = pytest.mark.skipif(isinstance(UNAVAILABLE, str), reason=f"{UNAVAILABLE}")


class CountingStepper:
    """The extension's stepper behind a proxy that counts its steps and the positions each step read."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.steps, self.reads = inner, 0, 0

    def step(self, energy: bool) -> tuple[bool, int, int]:
        out = self.inner.step(energy)
        self.steps += 1
        self.reads += out[1]
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


@pytest.fixture
def steppers(monkeypatch: pytest.MonkeyPatch) -> list[CountingStepper | None]:
    """Every stepper the batch driver opens (None where it fell back), counting its steps."""
    opened: list[CountingStepper | None] = []
    real = batch_mod.open_stepper

    def spy(ls: Any) -> CountingStepper | None:
        st = real(ls)
        opened.append(None if st is None else CountingStepper(st))
        return opened[-1]

    monkeypatch.setattr(batch_mod, "open_stepper", spy)
    monkeypatch.delenv(fast_step.ENV, raising=False)
    return opened


def python_and_fast(jobs: list[Job], make: Any, cfg: Config, slots: int, emissions: bool,
                    steppers: list[CountingStepper | None]) -> list[tuple[Job, list[str]]]:
    """Each job through the pure-Python path and through the extension; the differing fields per job."""
    python = {id(j): r for j, r in run_batch(jobs, make, cfg, slots=slots, emissions=emissions, fast=False)}
    assert not steppers  # fast=False opens no stepper
    fast = list(run_batch(jobs, make, cfg, slots=slots, emissions=emissions))
    assert len(steppers) == 1 and steppers[0] is not None and steppers[0].steps > 0, "the extension was not used"
    assert sorted(id(j) for j, _ in fast) == sorted(python)
    return [(j, same_result(python[id(j)], r)) for j, r in fast]


def jobs_of(n_events: int, max_steps: int | None, stress: bool = True) -> list[Job]:
    """n test events x 15 scenarios (seeded), and two collision-prone stress events x 4 scenarios."""
    jobs = [Job(e, sc, seed, max_steps) for e in test_events(n_events) for seed, sc in enumerate(mixed_scenarios(4))]
    if stress:
        picked = [e for e in stress_events() if e.event_id in ("stress:brake_a6_v20", "stress:wave_a6_p10")]
        jobs += [Job(e, sc, 0, None) for e in picked for sc in ("HAAA", "AHAA", "AAAA", "HHHA")]
    return jobs


@needs_extension
@pytest.mark.parametrize("emissions", [False, True])
@pytest.mark.parametrize(("controller", "overrides", "n_events", "max_steps"), [
    ("cacc", [], 3, None), ("td3", [], 3, None), ("hcfs", [], 2, 200),
])
def test_fast_runs_equal_python_runs_bit_for_bit(controller: str, overrides: list[str], n_events: int,
                                                 max_steps: int | None, emissions: bool,
                                                 steppers: list[CountingStepper | None]):
    cfg = build_config(controller, None, overrides)
    jobs = jobs_of(n_events, max_steps)
    out = python_and_fast(jobs, lambda j: make_controller(controller, cfg), cfg, 16, emissions, steppers)
    bad = [(j.event.event_id, j.scenario, d) for j, d in out if d]
    assert not bad, bad[:5]
    assert len(out) == len(jobs)


@needs_extension
def test_fast_runs_equal_python_runs_with_akhcfs(steppers: list[CountingStepper | None]):
    """AK-HCFS (the search at depth N, decisions traced): one event x 15 scenarios, 60 steps, energy on."""
    cfg = build_config("akhcfs", None, ["akhcfs.mcts_depth=N"])
    jobs = jobs_of(1, 60, stress=False)
    out = python_and_fast(jobs, lambda j: make_controller("akhcfs", cfg, trace_decisions=True), cfg, 8, True,
                          steppers)
    assert all(not d for _, d in out), [(j.event.event_id, j.scenario, d) for j, d in out if d][:3]


@needs_extension
def test_collisions_and_refills_through_the_fast_step(steppers: list[CountingStepper | None]):
    """A crash (SUMO's report) ends its run; more runs than roads; the same results as the Python path."""
    v = np.concatenate([np.full(50, 20.0), np.maximum(20.0 - 9.0 * 0.1 * np.arange(1, 40), 0.0), np.zeros(100)])
    crash, steady = make_event(v, "syn:crash"), make_event(np.full(300, 15.0), "syn:steady")
    cfg = build_config("td3", None, [])
    jobs = [Job(crash, "AAAA"), Job(steady, "HAAA"), Job(crash, "HHHH"), Job(steady, "AAAA"), Job(crash, "AHAH")]
    out = python_and_fast(jobs, lambda j: make_controller("td3", cfg), cfg, 2, True, steppers)
    assert all(not d for _, d in out), [(j.event.event_id, j.scenario, d) for j, d in out if d]


@needs_extension
@pytest.mark.parametrize("read_all", [False, True])
def test_the_fast_step_reads_the_humans_only_unless_a_set_speed_leaves_the_range(
        read_all: bool, cfg: Config, steppers: list[CountingStepper | None], monkeypatch: pytest.MonkeyPatch):
    """Per step the extension reads the humans' positions, or everyone's when SUMO would change a set speed."""
    if read_all:
        init = batch_mod._Roads.__init__

        def no_speed_is_taken_as_set(self: Any, *args: Any, **kwargs: Any) -> None:
            init(self, *args, **kwargs)
            self.v_max = 0.0

        monkeypatch.setattr(batch_mod._Roads, "__init__", no_speed_is_taken_as_set)
    jobs = [Job(e, sc, 0, 60) for e in test_events(1) for sc in ("HAAA", "AHAH", "AAAA", "HHHA")]
    out = python_and_fast(jobs, lambda j: make_controller("cacc", cfg), cfg, 4, False, steppers)
    assert all(not d for _, d in out), [(j.scenario, d) for j, d in out if d]
    per_step = sum(1 + len(j.scenario) if read_all else j.scenario.count("H") for j in jobs)
    st = steppers[0]
    assert st is not None and (st.steps, st.reads) == (60, 60 * per_step)


def test_fallback_when_the_extension_is_not_built(cfg: Config, monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str],
                                                  steppers: list[CountingStepper | None]):
    """No extension: the batch runs on the Python path, the same results, and says why in one stderr line."""
    monkeypatch.setattr(fast_step, "MODULE", "akhcfs_sumo.sim._fast_step_not_built")
    monkeypatch.setattr(fast_step, "_noted", set())
    jobs = [Job(e, sc, 0, 40) for e in test_events(1) for sc in ("HAAA", "AAAA")]
    make = lambda j: make_controller("cacc", cfg)  # noqa: E731
    first = list(run_batch(jobs, make, cfg, slots=2, emissions=True))
    second = list(run_batch(jobs, make, cfg, slots=2))
    assert steppers == [None, None]
    err = capsys.readouterr().err.splitlines()
    assert err == ["akhcfs: batch steps through the Python path: the C++ fast step is not built (run `make setup`)"]
    python = list(run_batch(jobs, make, cfg, slots=2, emissions=True, fast=False))
    assert [same_result(a, b) for (_, a), (_, b) in zip(first, python, strict=True)] == [[], []]
    assert len(second) == 2


@needs_extension
def test_fallback_when_built_against_another_libsumo(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(fast_step, "installed_libsumo_version", lambda: "0.0.1")
    why = fast_step.load_extension()
    assert isinstance(why, str) and "built against libsumo" in why and "0.0.1" in why and "make setup" in why


@needs_extension
def test_fallback_when_the_extension_sees_another_simulation(cfg: Config, monkeypatch: pytest.MonkeyPatch,
                                                             capsys: pytest.CaptureFixture[str]):
    """The probe against a libsumo that reports another time (a second simulation in the process): no stepper."""
    roads = batch_mod._Roads(cfg, False)  # the simulation is running
    monkeypatch.setattr(fast_step, "_noted", set())

    class Elsewhere:
        def __init__(self, ls: Any) -> None:
            self.ls = ls
            self.simulation = type("Sim", (), {"getTime": staticmethod(lambda: 123.0)})
            self.lane = ls.lane

        def getVersion(self) -> Any:  # noqa: N802  # libsumo's name
            return self.ls.getVersion()

    assert fast_step.open_stepper(Elsewhere(roads.ls)) is None
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "another simulation" in err[0] and "two libsumo" in err[0], err
    assert fast_step.open_stepper(roads.ls) is not None


@needs_extension
def test_a_libsumo_step_listener_keeps_the_python_path(cfg: Config, monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str],
                                                       steppers: list[CountingStepper | None]):
    """libsumo's step listeners run in its Python simulationStep only: with one registered, no fast step."""
    import traci

    ls = batch_mod.libsumo_module()
    monkeypatch.setattr(fast_step, "_noted", set())
    calls: list[float] = []

    class Listener(traci.StepListener):  # type: ignore[misc]
        def step(self, t: float = 0) -> bool:
            calls.append(t)
            return True

    lid = ls.addStepListener(Listener())
    try:
        jobs = [Job(e, "HAAA", 0, 20) for e in test_events(1)]
        assert len(list(run_batch(jobs, lambda j: make_controller("cacc", cfg), cfg, slots=1))) == 1
    finally:
        ls.removeStepListener(lid)
    assert steppers == [None] and len(calls) == 20
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "step listeners" in err[0], err


def test_the_environment_forces_the_python_path(cfg: Config, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str],
                                                steppers: list[CountingStepper | None]):
    monkeypatch.setenv(fast_step.ENV, "0")
    jobs = [Job(e, "HAAA", 0, 20) for e in test_events(1)]
    assert len(list(run_batch(jobs, lambda j: make_controller("cacc", cfg), cfg, slots=1))) == 1
    assert steppers == [None] and capsys.readouterr().err == ""


@needs_extension
def test_a_cpp_exception_is_a_sumo_error_with_a_clear_message(cfg: Config,
                                                               steppers: list[CountingStepper | None]):
    """A vehicle gone behind the driver's back: SUMO's exception in the C++ step reaches Python as a SumoError."""
    jobs = [Job(test_events(1)[0], "HAAA", 0, 5), Job(test_events(1)[0], "AAAA", 0, 50)]
    batch = run_batch(jobs, lambda j: make_controller("cacc", cfg), cfg, slots=2)
    job, _ = next(batch)  # the 5-step run has ended; the other one is running
    assert job is jobs[0]
    st = steppers[0]
    assert st is not None
    ls = batch_mod.libsumo_module()
    running = next(vid for vid in ls.vehicle.getIDList() if vid.startswith("r1.") and vid.endswith("f2_A"))
    ls.vehicle.remove(running)
    with pytest.raises(SumoError, match=r"SUMO failed in a batch step \(C\+\+ fast step\): .*" + running):
        next(batch)

    with pytest.raises(SumoError, match=r"SUMO refused a read \(C\+\+ fast step\): Vehicle 'no_such' is not known"):
        st.read(["no_such"])
    fresh = fast_step.load_extension().Stepper(SumoError)  # type: ignore[union-attr]
    with pytest.raises(SumoError, match=r"\(C\+\+ fast step\): bind\(\) and layout\(\) before step\(\)"):
        fresh.step(False)  # a C++ exception of the extension's own (std::logic_error)


def test_make_setup_builds_the_extension():
    """Where the project's own set-up ran (CI: ``make setup``), the extension is there and loads."""
    if not os.environ.get("CI"):
        pytest.skip("outside CI the extension may be absent (the batch falls back)")
    assert not isinstance(UNAVAILABLE, str), UNAVAILABLE
