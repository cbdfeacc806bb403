"""Near-duplicate detection of leader traces across and within sources, and one representative per group.

Three rules (trace, pair, identity) with the thresholds of :class:`DedupParams` find near-duplicate pairs; pairs are
joined by union-find and each group keeps one representative by :data:`SOURCE_PREFERENCE`, then the longer event,
then the smaller id. The rules, the thresholds and the measurements behind them: docs/data_format.md, section
"The rules, thresholds and grouping of `akhcfs_sumo.data.dedup`".
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import DataError

SOURCE_PREFERENCE: tuple[str, ...] = ("emd", "teryzh", "coifman", "zhu", "ngsim", "user", "zhu_tf")
"""Which source's event represents a group of near-duplicates (earlier wins; unknown sources come last)."""


@dataclass(frozen=True)
class DedupParams:
    """Thresholds of the near-duplicate rules (see the module docstring for their justification)."""

    rmse_threshold: float = 0.3
    """Trace rule: maximum RMS leader-speed difference [m/s] at the best alignment."""
    min_overlap_s: float = 15.0
    """Minimum overlap [s] of an alignment (both rules)."""
    min_speed_std: float = 0.5
    """Trace rule: minimum standard deviation [m/s] of the speed over the overlap (of either trace)."""
    pair_speed_threshold: float = 0.6
    """Pair rule: maximum RMS leader-speed difference [m/s] at the best joint alignment."""
    pair_gap_threshold: float = 0.8
    """Pair rule: maximum RMS follower-gap difference [m] at the best joint alignment."""
    gap_scale: float = 2.0
    """Pair rule: the joint alignment minimises ``mse_speed + mse_gap / gap_scale**2`` (m per m/s)."""
    id_rmse_threshold: float = 1.5
    """Identity rule: maximum RMS speed difference [m/s] at the clock alignment (guards against id collisions)."""
    id_lag_window_s: float = 1.5
    """Identity rule: clock offsets searched around the clock alignment [s]."""
    coarse_dt: float = 1.0
    """Block length [s] of the coarse all-pairs screen."""
    coarse_factor: float = 1.6
    """Pairs with coarse RMSE below ``coarse_factor * rmse_threshold`` are re-measured at full resolution."""

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain dict (for the manifest)."""
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class Match:
    """A measured alignment of events ``i`` and ``j``: ``v_i[t]`` is compared with ``v_j[t - lag]``.

    ``rule`` names the rules that matched, ``+``-joined (``"trace"``, ``"pair"``, ``"id"``); ``rmse`` is the
    leader-speed RMSE and ``gap_rmse`` the follower-gap RMSE (nan where not measured) of the reported alignment.
    """

    i: int
    j: int
    rmse: float
    lag_s: float
    overlap_s: float
    speed_std: float
    rule: str = "trace"
    gap_rmse: float = float("nan")


def _common_dt(events: Sequence[Event]) -> float:
    dts = {round(e.dt, 9) for e in events}
    if len(dts) > 1:
        raise DataError(f"de-duplication needs one sampling interval, got {sorted(dts)}")
    return float(next(iter(dts))) if dts else 0.1


def _blocks(v: np.ndarray, k: int) -> np.ndarray:
    n = v.shape[0] // k
    means: np.ndarray = v[: n * k].reshape(n, k).mean(axis=1)
    return means


def _overlaps(n: int, m: int, lags: range, min_n: int) -> Iterator[tuple[int, int, int, int]]:
    """(lag, lo, hi, overlap) of series a (length n) against b (length m) shifted by each lag, overlap >= min_n."""
    for lag in lags:
        lo, hi = max(0, lag), min(n, m + lag)
        if hi - lo >= min_n:
            yield lag, lo, hi, hi - lo


def _fine(va: np.ndarray, vb: np.ndarray, lags: range, min_n: int) -> tuple[float, int, int, float]:
    """Best (rmse, lag, overlap, std) of ``va[i]`` vs ``vb[i - lag]`` over ``lags`` with overlap >= min_n."""
    best_r, best_lag, best_c = np.inf, 0, 0
    n, m = va.shape[0], vb.shape[0]
    for lag, lo, hi, c in _overlaps(n, m, lags, min_n):
        d = va[lo:hi] - vb[lo - lag:hi - lag]
        r = float(np.sqrt(np.dot(d, d) / c))
        if r < best_r:
            best_r, best_lag, best_c = r, lag, c
    if not np.isfinite(best_r):
        return best_r, 0, 0, 0.0
    lo, hi = max(0, best_lag), min(n, m + best_lag)
    sd = float(max(va[lo:hi].std(), vb[lo - best_lag:hi - best_lag].std()))
    return best_r, best_lag, best_c, sd


def _fine_pair(va: np.ndarray, vb: np.ndarray, ga: np.ndarray, gb: np.ndarray, lags: range, min_n: int,
               scale2: float) -> tuple[float, float, int, int, float]:
    """Best joint (speed rmse, gap rmse, lag, overlap, std) minimising mse_v + mse_g / scale2."""
    best = (np.inf, np.inf, 0, 0, 0.0)
    best_j = np.inf
    n, m = va.shape[0], vb.shape[0]
    for lag, lo, hi, c in _overlaps(n, m, lags, min_n):
        dv = va[lo:hi] - vb[lo - lag:hi - lag]
        dg = ga[lo:hi] - gb[lo - lag:hi - lag]
        mv, mg = float(np.dot(dv, dv) / c), float(np.dot(dg, dg) / c)
        if mv + mg / scale2 < best_j:
            best_j = mv + mg / scale2
            sd = float(max(va[lo:hi].std(), vb[lo - lag:hi - lag].std()))
            best = (float(np.sqrt(mv)), float(np.sqrt(mg)), lag, c, sd)
    return best


class _Channel:
    """One padded channel of block means, its FFT and prefix sums of squares."""

    def __init__(self, blocks: Sequence[np.ndarray], L: int, nfft: int) -> None:
        n_ev = len(blocks)
        self.V = np.zeros((n_ev, L))
        for i, b in enumerate(blocks):
            self.V[i, : b.shape[0]] = b
        self.F = np.fft.rfft(self.V, nfft, axis=1)
        self.P = np.zeros((n_ev, L + 1))
        self.P[:, 1:] = np.cumsum(self.V ** 2, axis=1)


def _coarse_candidates(vblocks: Sequence[np.ndarray], gblocks: Sequence[np.ndarray | None], min_c: int,
                       thr_trace: float, thr_pv: float, thr_pg: float, scale2: float
                       ) -> tuple[list[tuple[int, int, int]], list[tuple[int, int, int]]]:
    """Candidate (i, j, lag) pairs i < j of the trace rule and of the pair rule, on block means.

    For series ``p`` (length n) and ``q`` (length m) and lag ``L``, ``p[t]`` is compared with ``q[t - L]`` over
    ``max(0, L) <= t < min(n, m + L)``. The cross term of the squared error comes from one FFT
    cross-correlation per pair and channel, the two sums of squares from prefix sums (which stay constant past a
    series' end, so the overlap limits need no per-pair clipping).
    """
    n_ev = len(vblocks)
    lens = np.array([b.shape[0] for b in vblocks], dtype=np.int64)
    L = int(lens.max())
    nfft = 1 << int(np.ceil(np.log2(max(2, 2 * L))))
    has_g = np.array([g is not None for g in gblocks])
    chans = [_Channel(vblocks, L, nfft)]
    if has_g.sum() >= 2:
        chans.append(_Channel([g if g is not None else np.zeros(0) for g in gblocks], L, nfft))
    lags = np.arange(-(L - 1), L)
    lo = np.maximum(0, lags)
    lo_b = np.maximum(-lags, 0)
    hi_a_idx = np.clip(lens[:, None] + lags[None, :], 0, L)  # n_q + L, an index into P_p
    hi_b_idx = np.clip(lens[:, None] - lags[None, :], 0, L)  # n_p - L, an index into P_q
    trace: list[tuple[int, int, int]] = []
    pair: list[tuple[int, int, int]] = []
    chunk = max(1, int(2e6 // (n_ev * lags.size)))
    for i0 in range(0, n_ev - 1, chunk):
        rows = np.arange(i0, min(n_ev - 1, i0 + chunk))
        cols = np.arange(i0 + 1, n_ev)
        cnt = (np.minimum(lens[rows][:, None, None], lens[cols][None, :, None] + lags[None, None, :])
               - lo[None, None, :])
        bad = (cnt < min_c) | (cols[None, :, None] <= rows[:, None, None])
        mse = []
        for ch in chans:
            corr = np.fft.irfft(ch.F[rows][:, None, :] * np.conj(ch.F[cols][None, :, :]), nfft, axis=2)
            C = corr[:, :, lags % nfft]  # C[r, j, L] = sum_t p[r, t] q[j, t - L]
            sa = ch.P[rows][:, hi_a_idx[cols]] - ch.P[rows][:, lo][:, None, :]
            sb = np.swapaxes(ch.P[cols][:, hi_b_idx[rows]], 0, 1) - ch.P[cols][:, lo_b][None, :, :]
            e = np.maximum(sa + sb - 2.0 * C, 0.0) / np.maximum(cnt, 1)
            e[bad] = np.inf
            mse.append(e)
        ev_ = mse[0]
        arg = ev_.argmin(axis=2)
        best = np.take_along_axis(ev_, arg[:, :, None], axis=2)[:, :, 0]
        for r_i, c_j in zip(*np.nonzero(best < thr_trace ** 2), strict=True):
            trace.append((int(rows[r_i]), int(cols[c_j]), int(lags[arg[r_i, c_j]])))
        if len(mse) > 1:
            both = has_g[rows][:, None] & has_g[cols][None, :]
            joint = np.where((ev_ < thr_pv ** 2) & (mse[1] < thr_pg ** 2) & both[:, :, None],
                             ev_ + mse[1] / scale2, np.inf)
            arg = joint.argmin(axis=2)
            best = np.take_along_axis(joint, arg[:, :, None], axis=2)[:, :, 0]
            for r_i, c_j in zip(*np.nonzero(np.isfinite(best)), strict=True):
                pair.append((int(rows[r_i]), int(cols[c_j]), int(lags[arg[r_i, c_j]])))
    return sorted(trace), sorted(pair)


def leader_distance(a: Event, b: Event, params: DedupParams | None = None) -> Match:
    """Full-resolution best-alignment RMSE of two events' leader speeds over every lag (trace rule metric).

    Slow (all lags at 0.1 s); meant for checks and tests. ``rmse`` is ``inf`` when the traces cannot overlap
    by ``min_overlap_s``.
    """
    p = params or DedupParams()
    dt = _common_dt([a, b])
    min_n = round(p.min_overlap_s / dt)
    r, lag, c, sd = _fine(a.v, b.v, range(-(b.n_samples - 1), a.n_samples), min_n)
    return Match(0, 1, r, lag * dt, c * dt, sd)


def is_duplicate(m: Match, params: DedupParams | None = None) -> bool:
    """Whether a measured best alignment meets the trace rule."""
    p = params or DedupParams()
    return bool(m.rmse < p.rmse_threshold and m.speed_std >= p.min_speed_std)


def _identity_key(e: Event) -> tuple[str, Any] | None:
    clock, lid, t0 = e.meta.get("clock"), e.meta.get("leader_id"), e.meta.get("t_start_s")
    if clock is None or lid is None or t0 is None:
        return None
    return (str(clock), lid)


def _identity_matches(events: Sequence[Event], p: DedupParams, dt: float) -> list[Match]:
    """Identity rule: same clock namespace and leader id, time windows overlapping, speeds consistent."""
    by_key: dict[tuple[str, Any], list[int]] = {}
    for i, e in enumerate(events):
        key = _identity_key(e)
        if key is not None:
            by_key.setdefault(key, []).append(i)
    min_n = round(p.min_overlap_s / dt)
    w = round(p.id_lag_window_s / dt)
    out = []
    for idx in by_key.values():
        for ii, i in enumerate(idx):
            for j in idx[ii + 1:]:
                a, b = events[i], events[j]
                ta, tb = float(a.meta["t_start_s"]), float(b.meta["t_start_s"])
                if min(ta + a.duration, tb + b.duration) - max(ta, tb) < p.min_overlap_s - 1e-9:
                    continue
                off = round((tb - ta) / dt)
                r, lag, c, sd = _fine(a.v, b.v, range(off - w, off + w + 1), min_n)
                if r < p.id_rmse_threshold:
                    out.append(Match(i, j, r, lag * dt, c * dt, sd, "id"))
    return out


def find_near_duplicates(events: Sequence[Event], params: DedupParams | None = None) -> list[Match]:
    """All near-duplicate pairs ``(i < j)`` among ``events`` (indices into the sequence), sorted by (i, j)."""
    p = params or DedupParams()
    n_ev = len(events)
    if n_ev < 2:
        return []
    dt = _common_dt(events)
    k = max(1, round(p.coarse_dt / dt))
    min_n = round(p.min_overlap_s / dt)
    min_c = max(1, int(np.floor(p.min_overlap_s / (k * dt))))
    vblocks = [_blocks(np.asarray(e.v, dtype=np.float64), k) for e in events]
    gblocks = [_blocks(np.asarray(e.follower_gap, dtype=np.float64), k) if e.follower_gap is not None else None
               for e in events]
    scale2 = p.gap_scale ** 2
    found: dict[tuple[int, int], list[Match]] = {}
    if max(b.shape[0] for b in vblocks) >= min_c:
        f = p.coarse_factor
        trace, pair = _coarse_candidates(vblocks, gblocks, min_c, f * p.rmse_threshold, f * p.pair_speed_threshold,
                                         f * p.pair_gap_threshold, scale2)
        for i, j, lag_c in trace:
            r, lag, c, sd = _fine(events[i].v, events[j].v, range(lag_c * k - 2 * k, lag_c * k + 2 * k + 1), min_n)
            m = Match(i, j, r, lag * dt, c * dt, sd, "trace")
            if is_duplicate(m, p):
                found.setdefault((i, j), []).append(m)
        for i, j, lag_c in pair:
            a, b = events[i], events[j]
            rv, rg, lag, c, sd = _fine_pair(a.v, b.v, a.follower_gap, b.follower_gap,  # type: ignore[arg-type]
                                            range(lag_c * k - 2 * k, lag_c * k + 2 * k + 1), min_n, scale2)
            if rv < p.pair_speed_threshold and rg < p.pair_gap_threshold:
                found.setdefault((i, j), []).append(Match(i, j, rv, lag * dt, c * dt, sd, "pair", rg))
    for m in _identity_matches(events, p, dt):
        key = (min(m.i, m.j), max(m.i, m.j))
        if m.i > m.j:
            m = Match(key[0], key[1], m.rmse, -m.lag_s, m.overlap_s, m.speed_std, "id")
        found.setdefault(key, []).append(m)
    out = []
    for key in sorted(found):
        ms = found[key]
        rule = "+".join(sorted({m.rule for m in ms}))
        first = ms[0]
        gap = next((m.gap_rmse for m in ms if not np.isnan(m.gap_rmse)), float("nan"))
        out.append(Match(first.i, first.j, first.rmse, first.lag_s, first.overlap_s, first.speed_std, rule, gap))
    return out


def _rank(e: Event, preference: Sequence[str]) -> tuple[int, float, str]:
    src = preference.index(e.source) if e.source in preference else len(preference)
    return (src, -e.duration, e.event_id)


def deduplicate(events: Sequence[Event], params: DedupParams | None = None,
                preference: Sequence[str] = SOURCE_PREFERENCE) -> tuple[list[Event], dict[str, Any]]:
    """Drop near-duplicate leader traces: keep one event per union-find group of near-duplicates.

    Returns:
        ``(kept, report)``: the kept events in input order, and a JSON-serialisable report with the parameters,
        counts, one entry per group of two or more (``kept``, ``removed``, and the matched pairs as
        ``[id_a, id_b, rule, speed rmse m/s, gap rmse m or null, lag s, overlap s]``), and ``removed``:
        ``{event_id: kept_id}``.
    """
    p = params or DedupParams()
    matches = find_near_duplicates(events, p)
    parent = list(range(len(events)))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for m in matches:
        ra, rb = find(m.i), find(m.j)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for i in range(len(events)):
        groups.setdefault(find(i), []).append(i)
    by_root: dict[int, list[Match]] = {}
    for m in matches:
        by_root.setdefault(find(m.i), []).append(m)
    keep: set[int] = set()
    report_groups: list[dict[str, Any]] = []
    removed: dict[str, str] = {}
    for root in sorted(groups):
        members = groups[root]
        best = min(members, key=lambda i: _rank(events[i], preference))
        keep.add(best)
        if len(members) == 1:
            continue
        kept_id = events[best].event_id
        gone = sorted(events[i].event_id for i in members if i != best)
        for gid in gone:
            removed[gid] = kept_id
        report_groups.append({
            "kept": kept_id, "removed": gone,
            "matches": [[events[m.i].event_id, events[m.j].event_id, m.rule, round(m.rmse, 3),
                         None if np.isnan(m.gap_rmse) else round(m.gap_rmse, 3), round(m.lag_s, 1),
                         round(m.overlap_s, 1)] for m in by_root.get(root, [])],
        })
    kept = [e for i, e in enumerate(events) if i in keep]
    pairs: dict[str, int] = {}
    rules: dict[str, int] = {}
    for m in matches:
        key = "~".join(sorted((events[m.i].source, events[m.j].source)))
        pairs[key] = pairs.get(key, 0) + 1
        rules[m.rule] = rules.get(m.rule, 0) + 1
    removed_by_source: dict[str, int] = {}
    for e in events:
        if e.event_id in removed:
            removed_by_source[e.source] = removed_by_source.get(e.source, 0) + 1
    report = {
        "trace_rule": "RMS leader-speed difference at the best time alignment (overlap >= min_overlap_s) "
                      "< rmse_threshold, speed std over the overlap >= min_speed_std",
        "pair_rule": "leader-speed RMSE < pair_speed_threshold and follower-gap RMSE < pair_gap_threshold at the "
                     "best joint alignment (overlap >= min_overlap_s)",
        "identity_rule": "same clock namespace and leader id, time overlap >= min_overlap_s, speed RMSE at the "
                         "clock alignment +- id_lag_window_s < id_rmse_threshold",
        "params": p.as_dict(), "preference": list(preference), "n_in": len(events), "n_out": len(kept),
        "n_pairs": len(matches), "pairs_by_rule": dict(sorted(rules.items())),
        "pairs_by_sources": dict(sorted(pairs.items())), "removed_by_source": dict(sorted(removed_by_source.items())),
        "n_groups": len(report_groups), "groups": report_groups, "removed": dict(sorted(removed.items())),
    }
    return kept, report
