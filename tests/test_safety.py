"""The safety filter beyond the paper (``akhcfs_sf``): its braking margin by hand, the command it keeps, and that it
removes AK-HCFS's collisions on an avoidable cut-out without ever commanding more than AK-HCFS."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.safety import (
    BISECTION_TOL,
    SafetyFiltered,
    braking_margin,
    safe_command,
    safety_params,
)
from akhcfs_sumo.jit import compiled
from akhcfs_sumo.sim.model import ModelBackend
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.stress import cut_out_event, first_follower_avoidability


def margin_by_hand(x: float, v: float, a: float, u: float, x_p: float, v_p: float, b_p: float, cfg: Config) -> float:
    """The recursion written out: Euler lag a += dt/tau (cmd - a), v = max(0, v + dt a), x += dt v; predecessor
    v_p = max(0, v_p - b_p dt), x_p += dt v_p; the smallest x_p - L - x until the AV stands."""
    dt, tau, ab, L = cfg.sim.dt, cfg.av.lag_tau, cfg.av.a_bound, cfg.vehicle.length
    low, cmd = math.inf, u
    for _ in range(10_000):
        a = a + dt / tau * (cmd - a)
        v = v + dt * a
        if v < 0.0:
            v = 0.0
        x += dt * v
        v_p = max(0.0, v_p - b_p * dt)
        x_p += dt * v_p
        low = min(low, x_p - L - x)
        if v <= 0.0:
            return low
        cmd = -ab
    raise AssertionError("did not stop")


def test_braking_margin_by_hand_and_monotone(cfg):
    s = safety_params(cfg)
    assert s.need == cfg.sim.collision_gap + 2.0 and s.pred_decel == cfg.av.a_bound
    for x_p, v_p, b_p in [(30.0, 10.0, 3.0), (60.0, 5.0, 3.0), (25.0, 15.0, 9.0)]:
        for u in (-3.0, -1.0, 0.0, 1.5, 3.0):
            got = braking_margin(0.0, 15.0, 0.5, u, x_p, v_p, b_p, s)
            assert got == pytest.approx(margin_by_hand(0.0, 15.0, 0.5, u, x_p, v_p, b_p, cfg), abs=1e-9)
        m = [braking_margin(0.0, 15.0, 0.5, u, x_p, v_p, b_p, s) for u in np.linspace(-3, 3, 13)]
        assert all(a >= b for a, b in itertools.pairwise(m))  # the lower the command, the larger the margin
    twin = compiled(braking_margin)
    assert twin(0.0, 15.0, 0.5, 1.0, 40.0, 8.0, 3.0, s) == braking_margin(0.0, 15.0, 0.5, 1.0, 40.0, 8.0, 3.0, s)


def test_safe_command_keeps_safe_commands_and_lowers_others_to_the_limit(cfg):
    s = safety_params(cfg)
    # far behind a fast predecessor: any command is safe
    assert safe_command(2.5, 0.0, 15.0, 0.0, 200.0, 20.0, 0.0, s) == 2.5
    assert safe_command(9.0, 0.0, 15.0, 0.0, 200.0, 20.0, 0.0, s) == cfg.av.a_bound  # clipped (Eq. 7)
    # approaching a slow vehicle: the command is cut to the largest one with the margin
    u = safe_command(3.0, 0.0, 15.0, 1.0, 48.0, 5.0, 0.0, s)
    b = cfg.av.a_bound
    assert -b < u < 3.0
    assert braking_margin(0.0, 15.0, 1.0, u, 48.0, 5.0, b, s) >= s.need
    assert braking_margin(0.0, 15.0, 1.0, u + 2 * BISECTION_TOL, 48.0, 5.0, b, s) < s.need
    # nothing is safe: full braking
    assert safe_command(1.0, 0.0, 20.0, 0.0, 8.0, 0.0, 0.0, s) == -b
    # a predecessor braking harder than pred_decel is assumed to keep braking that hard
    soft = safe_command(3.0, 0.0, 15.0, 0.0, 25.0, 15.0, -1.0, s)
    hard = safe_command(3.0, 0.0, 15.0, 0.0, 25.0, 15.0, -8.0, s)
    assert hard < soft == 3.0


def test_filtered_akhcfs_avoids_the_cut_out_akhcfs_collides_on(cfg):
    ev = cut_out_event(25.0, 80.0, 5.0)  # with the shipped policy AK-HCFS collides on it in AAAA and AAHA
    assert first_follower_avoidability(ev, 4, cfg).avoidable
    hits = {}
    for name in ("akhcfs", "akhcfs_sf"):
        c = make_controller(name, cfg)
        runs = [run_event(ev, sc, c, cfg, backend=ModelBackend(cfg)) for sc in ("AAAA", "AAHA", "HAAA")]
        hits[name] = [r.collision for r in runs]
        if name == "akhcfs_sf":
            assert isinstance(c, SafetyFiltered) and c.name == "akhcfs_sf"
            assert c.describe()["inner"]["name"] == "akhcfs" and c.describe()["safety_filter"]["margin"] == 2.0
            inner = make_controller("akhcfs", cfg)
            r = runs[0]
            for k in range(0, r.steps, 7):  # never more than AK-HCFS would command in the same state
                from akhcfs_sumo.vehicles.platoon import PlatoonState
                tr = r.trace
                st = PlatoonState(k, list(tr.x[k]), list(tr.v[k]), list(tr.a[k]), tr.is_av, tr.length, tr.dt)
                inner.reset("AAAA", cfg, 0)
                for i in (j for j, f in enumerate(tr.is_av) if f):
                    assert tr.u[k, i] <= max(min(inner.act(st, i), cfg.av.a_bound), -cfg.av.a_bound) + 1e-12
    assert any(hits["akhcfs"]) and not any(hits["akhcfs_sf"]), hits
