"""Every figure README.md and docs/*.md quote from a committed result equals the committed file it comes from.

:data:`QUOTES` is the declarative table: per quotation the document, the quoted text (whitespace-normalised, it
must appear in the document as it is), the committed file the figures come from, and per figure its text in the
quotation and how to read it from that file. A figure is compared at the precision it is printed with (``0.5285``
to four decimals, ``14`` minutes to the unit, ``300k`` as thousands); a figure marked ``below`` is an upper bound.
So a stale quotation fails (its text is gone from the document, or its figure no longer matches the file), and so
does a regenerated result that changes a quoted figure. docs/architecture.md quotes no result.
"""

from __future__ import annotations

import json
import re
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------------------------------------------
# How a figure is read from its source


@cache
def _text(path: str) -> str:
    return (ROOT / path).read_text()


def _norm(s: str) -> str:
    return re.sub(r"\s+", " ", s).strip()


_AGG: dict[str, Callable[[list[Any]], Any]] = {"len": len, "sum": sum, "min": min, "max": max,
                                               "median": statistics.median}


@dataclass(frozen=True)
class Json:
    """A value of a JSON file at a dotted path: ``a.b``, ``a[0]``, ``a[name=s0]`` (the first element whose field
    is that), ``a[*]`` (every element; the rest of the path applies to each), then ``agg`` over a list."""

    path: str
    agg: str | None = None
    where: tuple[tuple[str, Any], ...] = ()
    """only the list elements with these fields (before ``agg``)"""
    of: str = ""
    """then each element's field of this name"""
    scale: float = 1.0

    def read(self, source: str) -> Any:
        v = _at(json.loads(_text(source)), self.path.split("."))
        if self.where:
            v = [x for x in v if all(x.get(k) == want for k, want in self.where)]
        if self.of:
            v = [x[self.of] for x in v]
        if self.agg:
            v = _AGG[self.agg](v)
        return v * self.scale if isinstance(v, int | float) and self.scale != 1.0 else v


def _at(v: Any, segs: Sequence[str]) -> Any:
    if not segs:
        return v
    m = re.fullmatch(r"([^\[\]]*)(?:\[([^\]]*)\])?", segs[0])
    assert m, segs[0]
    key, sel = m.groups()
    if key:
        v = v[key]
    if sel is None:
        return _at(v, segs[1:])
    if sel == "*":
        return [_at(x, segs[1:]) for x in v]
    if "=" in sel:
        k, want = sel.split("=", 1)
        return _at(next(x for x in v if str(x.get(k)) == want), segs[1:])
    return _at(v[int(sel)], segs[1:])


@dataclass(frozen=True)
class Cell:
    """A cell of a Markdown table: the first row labelled ``row`` after the line starting with ``after``, in the
    column headed ``col``; ``pick``: which number of the cell (``425 of 1280``: 0 is 425, 1 is 1280), None: the
    cell's text."""

    row: str
    col: str
    after: str = ""
    pick: int | None = 0

    def read(self, source: str) -> Any:
        lines = _text(source).splitlines()
        start = next(i for i, s in enumerate(lines) if s.startswith(self.after)) if self.after else 0
        i = next(j for j in range(start, len(lines)) if _cells(lines[j])[:1] == [self.row])
        top = i
        while top > 0 and lines[top - 1].startswith("|"):
            top -= 1
        header, cells = _cells(lines[top]), _cells(lines[i])
        cell = cells[header.index(self.col)]
        return cell if self.pick is None else float(_numbers(cell)[self.pick].replace(",", ""))


def _cells(line: str) -> list[str]:
    return [c.strip().strip("*").strip() for c in line.strip().strip("|").split("|")] if line.startswith("|") else []


def _numbers(s: str) -> list[str]:
    return re.findall(r"-?\d[\d,]*(?:\.\d+)?", s)


@dataclass(frozen=True)
class Count:
    """The number of lines of a text file that match a regular expression."""

    pattern: str

    def read(self, source: str) -> int:
        return sum(1 for line in _text(source).splitlines() if re.search(self.pattern, line))


@dataclass(frozen=True)
class Csv:
    """``agg`` of a column of a CSV file over the rows that satisfy a pandas query (``count``: the rows)."""

    column: str
    agg: str
    query: str = ""
    scale: float = 1.0

    def read(self, source: str) -> float:
        df = pd.read_csv(ROOT / source)
        if self.query:
            df = df.query(self.query)
        v = len(df) if self.agg == "count" else float(getattr(df[self.column], self.agg)())
        return v * self.scale


@dataclass(frozen=True)
class PolicyMeta:
    """A value of a policy file's training record (its metadata), at a dotted path."""

    path: str

    def read(self, source: str) -> Any:
        from akhcfs_sumo.policy import Policy

        return _at(Policy(ROOT / source).meta, self.path.split("."))


Reader = Json | Cell | Count | Csv | PolicyMeta


@dataclass(frozen=True)
class Fig:
    """A figure as the quotation prints it, and how to read it from the source."""

    text: str
    reader: Reader
    below: bool = False
    """the figure is an upper bound ("under 1 ms")"""


@dataclass(frozen=True)
class Quote:
    """A quotation: the document, its text there, the committed file its figures come from, the figures."""

    doc: str
    text: str
    source: str
    figures: tuple[Fig, ...] = field(default_factory=tuple)


def F(text: str, reader: Reader, below: bool = False) -> Fig:  # noqa: N802 (a table entry, read as one)
    return Fig(text, reader, below)


def agrees(fig: Fig, value: Any) -> bool:
    """Whether ``value`` prints as ``fig.text`` at the figure's precision (or lies below it, for a bound)."""
    t = fig.text.replace(",", "")
    m = re.fullmatch(r"(-?\d+(?:\.(\d+))?)(k?)", t)
    if m is None or isinstance(value, str):
        return str(value) == fig.text
    quoted = float(m.group(1)) * (1000 if m.group(3) else 1)
    decimals = len(m.group(2) or "")
    x = float(value) / (1000 if m.group(3) else 1)
    if fig.below:
        return float(value) < quoted
    return f"{x:.{decimals}f}" == m.group(1) or (decimals == 0 and round(x) == round(quoted))


# ---------------------------------------------------------------------------------------------------------------
# The quotations

EVAL = "experiments/results/evaluation/sweep.json"
EVAL_MD = "experiments/results/evaluation/report.md"
STRESS = "experiments/results/stress/sweep.json"
STRESS_MD = "experiments/results/stress/report.md"
SF40 = "experiments/results/akhcfs_sf_40ev/report.md"
STUDY = "experiments/results/study/study.json"
STUDY_MD = "experiments/results/study/study.md"
SEL_MD = "experiments/results/akhcfs_selection/selection.md"
SEL = "experiments/results/akhcfs_selection/selection.json"
ABL = "experiments/results/akhcfs_ablation/ablation.md"
PAPER_READING = "paper reading (M=10, R 1e-4..1, full reward, depth N, constant-speed head)"
BENCH = "benchmarks/RESULTS.md"
PENDULUM = "benchmarks/td3_pendulum.json"
TRAIN = "controllers/td3_train.json"
TRAIN_LOG = "controllers/td3_train_log.csv"
I80 = "data/catalogue/MANIFEST.json"
US101 = "data/us101/MANIFEST.json"
RUNS_SPLIT = r"^\| stress:({kinds})\S* \| ({verdicts}) \|"
AFTER_GROUP = RUNS_SPLIT.format(kinds="stop|cutout|cutin", verdicts="yes|no")


def pendulum(section: str, row: str) -> Quote:
    """A row of docs/td3.md's calibration table: the three seeds' returns, their mean, the range of wall times."""
    cells = [c.strip() for c in row.strip("|").split("|")]
    seeds = [s.strip() for s in cells[0].split("/")]
    lo, hi = cells[2].rstrip(" s").split("-")
    at = f"{section}.final_eval_mean_per_seed"
    return Quote("docs/td3.md", f"| {row}", PENDULUM, (
        *(F(s, Json(f"{at}[{i}]")) for i, s in enumerate(seeds)), F(cells[1], Json(f"{section}.final_eval_mean_mean")),
        F(lo, Json(f"{section}.wall_time_s_per_seed", agg="min")),
        F(hi, Json(f"{section}.wall_time_s_per_seed", agg="max"))))


def sb3(section: str, text: str, ours: str, theirs: str, ratio: str) -> Quote:
    """A row of docs/td3.md's throughput table against Stable-Baselines3."""
    at = f"sb3_comparison.{section}"
    return Quote("docs/td3.md", text, PENDULUM, (F(ours, Json(f"{at}.ours_median")),
                                                F(theirs, Json(f"{at}.sb3_median")),
                                                F(ratio, Json(f"{at}.ratio_vs_sb3"))))


def source_row(name: str, text: str, keys: Sequence[tuple[str, str]]) -> Quote:
    """A row of docs/data_format.md's table of counts per dev source (data/catalogue/MANIFEST.json)."""
    return Quote("docs/data_format.md", text, I80,
                 tuple(F(n, Json(f"counts.per_source.{name}.{k}")) for n, k in keys))


COUNT_KEYS = ("events_any_duration", "events_ge_min_duration", "after_lane_filter", "after_dedup", "train", "test")
PROJECT = (("agent", "td3"),)
PEER = (("agent", "sb3"),)
TEN_K_RUNS = F("10980", Json("n_tasks"))

QUOTES: tuple[Quote, ...] = (
    # README.md
    Quote("README.md", "the paper-scale evaluation on the 143 test events x 15 scenarios", EVAL,
          (F("143", Json("n_ngsim_events")), F("15", Json("scenarios", agg="len")))),
    Quote("README.md", "across 18 TD3 policies of 6 trainings", STUDY,
          (F("18", Json("policies", "len", PROJECT)), F("6", Json("trainings", "len", PROJECT)))),
    Quote("README.md", "(10980 runs, about 17 minutes here", EVAL,
          (TEN_K_RUNS, F("17", Json("summary.wall_s", scale=1 / 60)))),
    Quote("README.md", "`make train` (controllers/td3.yaml; about 3 minutes on one core", TRAIN,
          (F("3", Json("wall_s", scale=1 / 60)),)),
    Quote("README.md", "`data/us101/`: 56 events built from raw NGSIM US-101 rows", US101,
          (F("56", Json("n_events")),)),
    Quote("README.md", "stress` runs 40 synthetic manoeuvres (hard stops, stop-and-go waves, cut-outs, cut-ins) in all "
          "15 scenarios", STRESS, (F("40", Json("n_stress_events")), F("15", Json("scenarios", agg="len")))),
    # docs/sweep.md
    Quote("docs/sweep.md", "td3,hcfs,akhcfs,cacc x 15 scenarios x 143 test events (+ stress)", EVAL,
          (F("15", Json("scenarios", agg="len")), F("143", Json("n_ngsim_events")))),
    Quote("docs/sweep.md", "`evaluate: 10980 of 10980 runs finished", EVAL, (TEN_K_RUNS,)),
    Quote("docs/sweep.md", "experiments/results/evaluation holds 10980 runs of td3,hcfs,akhcfs,cacc on all 15 "
          "four-follower scenarios: all 143 events of split test + 40 stress events", EVAL,
          (TEN_K_RUNS, F("15", Json("scenarios", agg="len")), F("143", Json("n_ngsim_events")),
           F("40", Json("n_stress_events")))),
    Quote("docs/sweep.md", "**Stress events** (`akhcfs_sumo.stress`, 40)", STRESS, (F("40", Json("n_stress_events")),)),
    # docs/stress.md
    Quote("docs/stress.md", "Table 3: TD3 0, HCFS 2, AK-HCFS 1, CACC 0 of 2145 runs each", EVAL_MD,
          (F("0", Cell("collisions (here)", "TD3")), F("2", Cell("collisions (here)", "HCFS")),
           F("1", Cell("collisions (here)", "AK-HCFS")), F("0", Cell("collisions (here)", "CACC")),
           F("2145", Cell("runs (here)", "TD3")))),
    Quote("docs/stress.md", "(40 events x 15 four-follower scenarios x 5 controllers, seed 0", STRESS,
          (F("40", Json("n_stress_events")), F("15", Json("scenarios", agg="len")),
           F("5", Json("controllers", agg="len")))),
    Quote("docs/stress.md", "Strictly, 5 of the 21 are unavoidable", STRESS_MD,
          (F("5", Count(RUNS_SPLIT.format(kinds="stop|cutout|cutin", verdicts="no"))), F("21", Count(AFTER_GROUP)))),
    Quote("docs/stress.md", "gives 1 collision for AK-HCFS and 0 for AK-HCFS+SF (of 600 runs each)", SF40,
          (F("1", Cell("collisions (here)", "AK-HCFS")), F("0", Cell("collisions (here)", "AK-HCFS+SF")),
           F("600", Cell("runs (here)", "AK-HCFS")))),
    Quote("docs/stress.md", "the median AV's mean |jerk| 0.5055 (AK-HCFS) against 0.5033 m/s^3 (AK-HCFS+SF), mean "
          "speed 8.1423 against 8.1421 m/s, mean TTC in 0-2.7 s 2.1623 against 2.1306 s, with 425 and 392 of 1280 AVs "
          "ever in that range", SF40,
          (F("0.5055", Cell("median", "AK-HCFS (here)", "## Table 5")),
           F("0.5033", Cell("median", "AK-HCFS+SF (here)", "## Table 5")),
           F("8.1423", Cell("median", "AK-HCFS (here)", "## Table 6")),
           F("8.1421", Cell("median", "AK-HCFS+SF (here)", "## Table 6")),
           F("2.1623", Cell("median", "AK-HCFS (here)", "## Table 4")),
           F("2.1306", Cell("median", "AK-HCFS+SF (here)", "## Table 4")),
           F("425", Cell("vehicles", "AK-HCFS (here)", "## Table 4")),
           F("392", Cell("vehicles", "AK-HCFS+SF (here)", "## Table 4")),
           F("1280", Cell("vehicles", "AK-HCFS (here)", "## Table 4", pick=1)))),
    # docs/us101.md
    Quote("docs/us101.md", "(149 vehicles)", US101, (F("149", Json("counts.vehicles")),)),
    # docs/study.md
    Quote("docs/study.md", "with it TD3 has 0 collisions on the test events (HCFS 2 and AK-HCFS 1, of 2145 runs each",
          STUDY_MD, (F("0", Cell("s0_best", "TD3 collisions", "## Collisions")),
                     F("2", Cell("s0_best", "HCFS collisions", "## Collisions")),
                     F("1", Cell("s0_best", "AK-HCFS collisions", "## Collisions")),
                     F("2145", Cell("s0_best", "test runs", "## Collisions")))),
    Quote("docs/study.md", "the first policy sweep (s0_best: TD3, HCFS and AK-HCFS at depth M, 6435 runs)", STUDY,
          (F("6435", Json("sweeps.s0_best.n_tasks")),)),
    Quote("docs/study.md", "At that rate the 18 distinct policies", STUDY,
          (F("18", Json("policies", "len", (*PROJECT, ("same_as", "")))),)),
    Quote("docs/study.md", "3210 s and 3267 s of training for 300k transitions", STUDY,
          (F("3210", Json("trainings[name=sb3_s0].train_wall_s")),
           F("3267", Json("trainings[name=sb3_s1].train_wall_s")),
           F("300k", Json("trainings[name=sb3_s0].total_steps")))),
    Quote("docs/study.md", "that ran the last 23 sweeps in 3511 s", STUDY,
          (F("3511", Json("history[0].walls.total")),)),
    Quote("docs/study.md", "a last invocation from the clean ef23318 on 2026-12-18 (100 s)", STUDY,
          (F("100", Json("history[1].walls.total")),)),
    Quote("docs/study.md", "479-695 s for the six project trainings and 1291-3267 s for the five peer trainings "
          "(15,839 s in all", STUDY,
          (F("479", Json("trainings", "min", PROJECT, "train_wall_s")),
           F("695", Json("trainings", "max", PROJECT, "train_wall_s")),
           F("1291", Json("trainings", "min", PEER, "train_wall_s")),
           F("3267", Json("trainings", "max", PEER, "train_wall_s")),
           F("15,839", Json("trainings[*].train_wall_s", "sum")))),
    Quote("docs/study.md", "a trace per run of 2145 x 18 AK-HCFS runs", STUDY_MD,
          (F("2145", Cell("s0_best", "test runs", "## Collisions")),)),
    # docs/td3.md
    pendulum("pendulum_reference", "-111 / -221 / -154 | -162 | 73-80 s |"),
    pendulum("pendulum_paper", "-114 / -211 / -160 | -162 | 8.6-8.9 s |"),
    pendulum("pendulum_paper_critic32x16tanh", "-109 / -188 / -151 | -149 | 4.8-5.1 s |"),
    pendulum("pendulum_paper_delay50", "-1597 / -1485 / -1453 | -1512 | 5.2-5.6 s |"),
    pendulum("pendulum_paper_delay500", "-1670 / -1758 / -1743 | -1724 | 5.5-6.4 s |"),
    sb3("paper_sizes_update_every_50", "| 32-16 actor, 64-64 critics (tanh), batch 100, update_every 50 | 1876 steps/s "
        "| 445 | 4.2x |", "1876", "445", "4.2"),
    sb3("paper_sizes_update_every_1", "| same, update_every 1 | 1170 steps/s | 396 | 3.0x |", "1170", "396", "3.0"),
    sb3("reference_256x256", "| 256-256 ReLU, batch 256, update_every 1 | 242 steps/s | 168 | 1.4x |",
        "242", "168", "1.4"),
    Quote("docs/td3.md", "476, 400, 153 steps/s: ratios 3.9x, 2.9x, 1.6x", PENDULUM, tuple(
        F(t, Json(f"sb3_comparison.{s}.{k}")) for s, pair in (("paper_sizes_update_every_50", ("476", "3.9")),
                                                             ("paper_sizes_update_every_1", ("400", "2.9")),
                                                             ("reference_256x256", ("153", "1.6")))
        for t, k in zip(pair, ("sb3_default_denormals_median", "ratio_vs_sb3_default_denormals"), strict=True))),
    # docs/paper_readings.md
    Quote("docs/paper_readings.md", "so 56 events (39 train / 17 test)", US101,
          (F("56", Json("n_events")), F("39", Json("counts.train")), F("17", Json("counts.test")))),
    Quote("docs/paper_readings.md", "NGSIM I-80 4:00-4:15 pm from four reconstructions (475 events)", I80,
          (F("475", Json("n_events")),)),
    Quote("docs/paper_readings.md", "on Pendulum-v1 neither 50 (-1512) nor 500 (-1724) learns in 15k steps", PENDULUM,
          (F("-1512", Json("pendulum_paper_delay50.final_eval_mean_mean")),
           F("-1724", Json("pendulum_paper_delay500.final_eval_mean_mean")),
           F("15k", Json("pendulum_paper.steps")))),
    Quote("docs/paper_readings.md", "the literal loop changes nothing measurable (0 collisions, AV mean \\|jerk\\| "
          "0.587 vs 0.584, at depth N", ABL, (F("0", Cell("Kalman: literal loop", "collisions")),
                                      F("0.587", Cell(PAPER_READING, "mean_abs_jerk_av")),
                                      F("0.584", Cell("Kalman: literal loop", "mean_abs_jerk_av")))),
    Quote("docs/paper_readings.md", "(0 for every candidate; median AV mean \\|jerk\\| 0.5285 at depth M, 0.5339 at "
          "depth N); with a weak policy 8 of 495 runs with a collision at depth M against 41 at depth N", SEL_MD,
          (F("0.5285", Cell("c4", "median AV mean abs jerk [95 %]", "## Shipped")),
           F("0.5339", Cell("c0", "median AV mean abs jerk [95 %]", "## Shipped")),
           F("8", Cell("c4", "runs with a collision [95 %]", "## Weak")), F("495", Cell("c4", "runs", "## Weak")),
           F("41", Cell("c0", "runs with a collision [95 %]", "## Weak")))),
    Quote("docs/paper_readings.md", "(experiments/results/akhcfs_ablation/: 188 against 34 core-s)", ABL,
          (F("188", Cell("MCTS depth M", "wall_core_s")), F("34", Cell(PAPER_READING, "wall_core_s")))),
    Quote("docs/paper_readings.md", "(0 collisions, AV mean \\|jerk\\| 0.587 vs 0.586, median run min TTC 2.218 vs "
          "2.208, at depth N)", ABL,
          (F("0", Cell("MCTS reward: jerk only", "collisions")), F("0.587", Cell(PAPER_READING, "mean_abs_jerk_av")),
           F("0.586", Cell("MCTS reward: jerk only", "mean_abs_jerk_av")),
           F("2.218", Cell(PAPER_READING, "median_run_min_ttc_av")),
           F("2.208", Cell("MCTS reward: jerk only", "median_run_min_ttc_av")))),
    Quote("docs/paper_readings.md", "0-4 at 50k-90k transitions (0 at 60k-90k), then 0-56 with no trend to 250k, 134 "
          "at 260k and 155 at 300k", TRAIN_LOG,
          (F("4", Csv("eval_collisions", "max", "50000 <= env_steps <= 90001")),
           F("0", Csv("eval_collisions", "max", "60000 <= env_steps <= 90001")),
           F("56", Csv("eval_collisions", "max", "90001 < env_steps <= 250000")),
           F("134", Csv("eval_collisions", "max", "env_steps == 260000")),
           F("155", Csv("eval_collisions", "max", "env_steps == 300000")))),
    Quote("docs/paper_readings.md", "(90,001 transitions: 0 collisions, the highest return of those with 0)", TRAIN,
          (F("90,001", Json("best_eval.env_steps")), F("0", Json("best_eval.eval_collisions")))),
    Quote("docs/paper_readings.md", "the project's TD3 ended at 155, 210, 32, 210, 210 (seeds 0-4) and "
          "Stable-Baselines3's TD3 with the same settings at 206, 210, 210, 56, 25", STUDY, (
              *(F(t, Json(f"trainings[name=s{i}].last_eval.eval_collisions"))
                for i, t in enumerate(("155", "210", "32", "210", "210"))),
              *(F(t, Json(f"trainings[name=sb3_s{i}].last_eval.eval_collisions"))
                for i, t in enumerate(("206", "210", "210", "56", "25"))))),
    Quote("docs/paper_readings.md", "(depth N 52 vs 41, depth M with the constant-speed head 48 vs 8)", SEL_MD,
          tuple(F(t, Cell(c, "runs with a collision [95 %]", "## Weak"))
                for t, c in (("52", "c2"), ("41", "c0"), ("48", "c6"), ("8", "c4")))),
    Quote("docs/paper_readings.md", "(0 vs 8 [0, 24], inside the interval)", SEL_MD,
          (F("0", Cell("c5", "runs with a collision [95 %]", "## Weak")),
           *(F(t, Cell("c4", "runs with a collision [95 %]", "## Weak", pick=i))
             for i, t in enumerate(("8", "0", "24"))))),
    Quote("docs/paper_readings.md", "(0.6204 vs 0.5285, difference 0.0919 [0.0563, 0.1248])", SEL_MD,
          (F("0.6204", Cell("c5", "value [95 %]", "**3.")), F("0.5285", Cell("c4", "value [95 %]", "**3.")),
           *(F(t, Cell("c5", "minus c4 [95 %, paired]", "**3.", pick=i))
             for i, t in enumerate(("0.0919", "0.0563", "0.1248"))))),
    Quote("docs/paper_readings.md", "(the 19 brakings, waves and drops)", STRESS_MD,
          (F("19", Count(RUNS_SPLIT.format(kinds="brake|wave|drop", verdicts="yes|no"))),)),
    Quote("docs/paper_readings.md", "strictly, 5 of the 21 are unavoidable", STRESS_MD,
          (F("5", Count(RUNS_SPLIT.format(kinds="stop|cutout|cutin", verdicts="no"))), F("21", Count(AFTER_GROUP)))),
    Quote("docs/paper_readings.md", "`decided` p50 0.361 / p99 0.558 and 0.361 / 0.561 ms, `decided_fast_tanh` 0.286 / "
          "0.426 and 0.285 / 0.428 ms, all 4719 records", BENCH,  # the second of the two runs is the committed one
          (F("0.361", Cell("depth_M_default", "p50 [ms]")), F("0.561", Cell("depth_M_default", "p99 [ms]")),
           F("0.285", Cell("depth_M_decided_fast_tanh", "p50 [ms]")),
           F("0.428", Cell("depth_M_decided_fast_tanh", "p99 [ms]")),
           F("4719", Cell("depth_M_decided_fast_tanh", "same as default")))),
    Quote("docs/paper_readings.md", "makes 3,128 and 2,968 sim-steps/s per core and `decided` 1,999-2,534 (four rows "
          "of the two runs), against 296-401 for the reference alone", BENCH,  # 3,128 and 401: the other run's
          (F("2,968", Cell("akhcfs_fastest (alone: mcts_kernel=reference; batched: mcts_kernel=decided_fast_tanh)",
                           "batched")),
           F("1,999", Cell("akhcfs", "batched", "## Sweep throughput")),
           F("2,534", Cell("akhcfs_vs_reference (alone: mcts_kernel=reference; batched: defaults)", "batched")),
           F("296", Cell("akhcfs_fastest (alone: mcts_kernel=reference; batched: mcts_kernel=decided_fast_tanh)",
                         "sim-steps/s per core, unbatched")))),
    # docs/akhcfs_selection.md
    Quote("docs/akhcfs_selection.md", "sha256 `817b03b14e1e4f5b5bcd80d0299c508f8963c8bcd0a5e0d1844793dbe283df86`", SEL,
          (F("817b03b14e1e4f5b5bcd80d0299c508f8963c8bcd0a5e0d1844793dbe283df86", Json("policies.shipped.sha256")),)),
    Quote("docs/akhcfs_selection.md", "`e236840817aa828cd45c617c390b05b69840d939e90af17f2cc7d6ecd1ea3ac6`", SEL,
          (F("e236840817aa828cd45c617c390b05b69840d939e90af17f2cc7d6ecd1ea3ac6", Json("policies.weak.sha256")),)),
    Quote("docs/akhcfs_selection.md", "evaluation at this step had 155 collisions in 210 runs (30 events x 7 "
          "three-follower scenarios)", "experiments/results/akhcfs_selection/policies/td3_weak_step_300000.pt",
          (F("155", PolicyMeta("last_eval.eval_collisions")), F("210", PolicyMeta("last_eval.eval_runs")))),
    Quote("docs/akhcfs_selection.md", "The 33 train events that the shipped policy's training held back", SEL,
          (F("33", Json("events.heldback", agg="len")),)),
    Quote("docs/akhcfs_selection.md", "seed 0: 495 runs per candidate and policy", SEL_MD,
          (F("495", Cell("c0", "runs", "## Shipped")),)),
    Quote("docs/akhcfs_selection.md", "The rule selected c4", SEL, (F("c4", Json("selected")),)),
    # docs/walkthrough.md
    Quote("docs/walkthrough.md", "(drop `EVENTS=3` for all 143)", I80, (F("143", Json("counts.test")),)),
    Quote("docs/walkthrough.md", "the shipped one took 300k", TRAIN, (F("300k", Json("env_steps")),)),
    # docs/data_format.md
    source_row("emd", "| emd | 145 (142 pairs) | 143 | 143 | 141 | 99 | 42 |",
               list(zip(("145", "143", "143", "141", "99", "42"), COUNT_KEYS, strict=True))),
    source_row("teryzh", "| teryzh | 113 (123 files) | 113 | 107 | 94 | 65 | 29 |",
               [("123", "files"), *zip(("113", "113", "107", "94", "65", "29"), COUNT_KEYS, strict=True)]),
    source_row("coifman", "| coifman | 2411 (lanes 1–6) | 36 | 21 | 14 | 11 | 3 |",
               list(zip(("2411", "36", "21", "14", "11", "3"), COUNT_KEYS, strict=True))),
    source_row("zhu", "| zhu | 403 | 259 | 259 | 226 | 157 | 69 |",
               list(zip(("403", "259", "259", "226", "157", "69"), COUNT_KEYS, strict=True))),
    Quote("docs/data_format.md", "| **total** | | | **530** | **475** | **332** | **143** |", I80,
          (F("530", Json("counts.before_dedup")), F("475", Json("counts.after_dedup")), F("332", Json("counts.train")),
           F("143", Json("counts.test")))),
    Quote("docs/data_format.md", "the lane is unknown for Zhu and for 69 of the 107 TeRyZh events kept", I80,
          (F("69", Json("counts.per_source.teryzh.lane_unknown")),
           F("107", Json("counts.per_source.teryzh.after_lane_filter")))),
    Quote("docs/data_format.md", "475 events, 5.3 h, 20–94 s (median 35 s)", "data/catalogue/events.csv",
          (F("475", Csv("event_id", "count")), F("5.3", Csv("duration_s", "sum", scale=1 / 3600)),
           F("20", Csv("duration_s", "min")), F("94", Csv("duration_s", "max")), F("35", Csv("duration_s", "median")))),
    Quote("docs/data_format.md", "Found: 56 pairs (trace 13, pair 18, id 10, several rules 15) in 44 groups; removed "
          "55 events (emd 2, teryzh 13, coifman 7, zhu 33)", I80,
          (F("56", Json("dedup.n_pairs")), F("13", Json("dedup.pairs_by_rule.trace")),
           F("18", Json("dedup.pairs_by_rule.pair")), F("10", Json("dedup.pairs_by_rule.id")),
           F("44", Json("dedup.n_groups")), F("55", Json("dedup.removed", agg="len")),
           F("2", Json("dedup.removed_by_source.emd")), F("7", Json("dedup.removed_by_source.coifman")),
           F("33", Json("dedup.removed_by_source.zhu")))),
    Quote("docs/data_format.md", "475 → 143 test, 332 train", I80,
          (F("475", Json("n_events")), F("143", Json("counts.test")), F("332", Json("counts.train")))),
)
"""Every figure the documentation quotes from a committed result (and the data counts it quotes)."""


@pytest.mark.parametrize("q", QUOTES, ids=[f"{q.doc}: {q.text[:50]}" for q in QUOTES])
def test_quoted_figure_equals_its_source(q: Quote) -> None:
    assert _norm(q.text) in _norm(_text(q.doc)), f"{q.doc} no longer quotes: {q.text}"
    assert (ROOT / q.source).is_file(), q.source
    for fig in q.figures:
        assert fig.text in q.text, (fig.text, q.text)
        value = fig.reader.read(q.source)
        assert agrees(fig, value), f"{q.doc} quotes {fig.text} ({q.text[:80]}); {q.source} has {value}"


def test_a_stale_quotation_fails() -> None:
    """The comparison on its own: a figure that differs at its printed precision, or a bound that is exceeded."""
    assert agrees(Fig("0.5285", Json("x")), 0.52851) and not agrees(Fig("0.5285", Json("x")), 0.5292)
    assert agrees(Fig("15,839", Json("x")), 15838.9) and not agrees(Fig("15,838", Json("x")), 15838.9)
    assert agrees(Fig("300k", Json("x")), 300000) and not agrees(Fig("300k", Json("x")), 200000)
    assert agrees(Fig("1", Json("x"), below=True), 0.56) and not agrees(Fig("1", Json("x"), below=True), 1.2)
    assert agrees(Fig("c4", Json("x")), "c4") and not agrees(Fig("c4", Json("x")), "c5")
    old = Quote("docs/stress.md", "gives 0 collisions for both", SF40)  # the quotation this table replaced
    assert _norm(old.text) not in _norm(_text(old.doc))
    assert not agrees(Fig("0", Cell("collisions (here)", "AK-HCFS")), Cell("collisions (here)", "AK-HCFS").read(SF40))
