"""A picture of one run (``akhcfs plot``): speed, gap, acceleration and jerk of every vehicle over time.

:func:`plot_run` draws a :class:`~akhcfs_sumo.sim.run.RunResult` to a PNG (a fifth panel for the hybrids' blend
weight H); :func:`trajectory_frame`, :func:`write_trajectory` / :func:`read_trajectory` and :func:`plot_frame` /
:func:`plot_csv` do the same from a saved trajectory; :func:`plot_tasks` draws every run of an experiment. The
panels and files: docs/gui.md, section "The plotting module (`akhcfs_sumo.plot`)".
"""

from __future__ import annotations

import importlib.util
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from tqdm import tqdm

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.akhcfs.decision import DECISION_FIELDS
from akhcfs_sumo.controllers.hcfs import HCFSController
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import DataError, UserError, one_line
from akhcfs_sumo.io import atomic_write_bytes
from akhcfs_sumo.mdp import jerk
from akhcfs_sumo.sim.backend import Backend, make_backend
from akhcfs_sumo.sim.cosim import vehicle_ids
from akhcfs_sumo.sim.run import RunResult, run_event
from akhcfs_sumo.sweep.tasks import Task
from akhcfs_sumo.sweep.worker import seed_globals, seed_torch, task_rng_seed
from akhcfs_sumo.vehicles.platoon import PlatoonState

TRAJECTORY_COLUMNS = ("k", "t", "vehicle", "x", "v", "a", "gap", "jerk", "u", "H", "collision", "event_id",
                      "scenario", "controller", "seed")
"""The per-step table of a run, one row per step k and vehicle (SUMO id): time t [s], front-bumper position x [m],
speed v [m/s], performed acceleration a [m/s^2], bumper gap to the predecessor [m] (empty for the head), jerk
[m/s^3] (Eq. 10; empty at k = 0), the AV's command u [m/s^2] at step k (empty for the head, humans and the last
row), the blend weight H (hybrids only), whether this vehicle collided at this step, and the run's identity."""

REQUIRED_COLUMNS = ("k", "t", "vehicle", "v", "a", "gap", "jerk")
"""The columns :func:`read_trajectory` needs to draw a saved trajectory (the others are optional)."""

TRAJECTORY_FORMATS = (".csv", ".parquet")
"""File types of a saved trajectory (parquet needs pyarrow)."""

PANELS = (("v", "speed [m/s]"), ("gap", "gap to predecessor [m]"), ("a", "acceleration [m/s²]"),
          ("jerk", "jerk [m/s³]"))
"""The panels every plot has: the trajectory column drawn and the y-axis label."""

H_PANEL = ("H", "blend weight H [-]")
"""The hybrids' extra panel (0: TD3 alone, 1: CACC alone)."""

TIME_LABEL = "time [s]"

HEAD = "head"
"""SUMO id of the platoon head (the recorded leader)."""

H_INDEX = 2 + DECISION_FIELDS[1:].index("H")
"""Position of H in an AK-HCFS decision record ``(k, ego, N, P_N, R, H, a_TD3, a_CACC, command)``."""


class PlotSummary(NamedTuple):
    """What :func:`plot_frame` drew: the file, the panels' y-axis labels, the x-axis label, the legend's names."""

    path: Path
    panels: list[str]
    xlabel: str
    vehicles: list[str]


def _check_png(path: Path) -> None:
    if path.suffix.lower() != ".png":
        raise UserError(f"{path}: the plot is a PNG image; name the file with the extension .png")


def check_trajectory_path(path: str | Path, *, reading: bool = False) -> Path:
    """``path`` if it names a trajectory file this machine can write (read): ``.csv``, or ``.parquet`` with pyarrow."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in TRAJECTORY_FORMATS:
        raise UserError(f"{p}: a trajectory is a {' or '.join(TRAJECTORY_FORMATS)} file; name it with one of these "
                        "extensions")
    if ext == ".parquet" and importlib.util.find_spec("pyarrow") is None:
        verb = "read" if reading else "write"
        raise UserError(f"{p}: parquet files need pyarrow, which is not installed (pip install pyarrow); "
                        f"{verb} a .csv instead")
    return p


def run_for_plot(event: Event, scenario: str, controller: str, cfg: Config, *, backend: Backend, seed: int = 0,
                 max_steps: int | None = None, options: dict[str, Any] | None = None,
                 rng_seed: int | None = None) -> RunResult:
    """Run one event with the blend weight recorded: AK-HCFS traces its decisions, HCFS's choice is read each step.

    HCFS's H per step and AV goes to ``result.extras["blend"]`` as ``(k, ego, H)`` records; AK-HCFS's decisions
    are in ``result.extras["decisions"]`` (see :func:`blend_weights`). ``options``: the controller's keyword
    options (``--controller-set``); ``rng_seed``: seed the global generators with it around the controller's
    construction, as a sweep worker does (:func:`~akhcfs_sumo.sweep.worker.task_rng_seed`), so that the run is
    the recorded one.
    """
    name = controller.strip().lower()
    opts = dict(options or {})
    if name == "akhcfs":
        opts["trace_decisions"] = True
    if rng_seed is not None:
        seed_globals(rng_seed)
    ctl = make_controller(name, cfg, **opts)
    if rng_seed is not None:
        seed_torch(rng_seed)  # the controller may have loaded torch just now (reading its policy file)
    blend: list[tuple[int, int, float]] = []

    def on_step(state: PlatoonState) -> None:
        if isinstance(ctl, HCFSController):  # last[ego] = (a_rl, a_cacc, r_rl, r_cacc) of this step's decision
            h_blend = 1.0 - ctl.beta
            for ego, (_, _, r_rl, r_cacc) in ctl.last.items():
                blend.append((state.k - 1, ego, 0.0 if r_rl > r_cacc else h_blend))

    res = run_event(event, scenario, ctl, cfg, backend=backend, seed=seed, max_steps=max_steps, on_step=on_step)
    if blend:
        res.extras["blend"] = blend
    return res


def blend_weights(result: RunResult) -> np.ndarray | None:
    """H per trace row and vehicle, shape (T, n), NaN where there is no decision; None for a non-hybrid run.

    Read from AK-HCFS's decision records (``extras["decisions"]``) or HCFS's (``extras["blend"]``, written by
    :func:`run_for_plot`); row k holds the decision taken at step k.
    """
    records: list[tuple[int, int, float]] = []
    if result.extras.get("decisions") and result.controller == "akhcfs":
        records = [(int(d[0]), int(d[1]), float(d[H_INDEX])) for d in result.extras["decisions"]]
    elif result.extras.get("blend"):
        records = [(int(k), int(ego), float(h)) for k, ego, h in result.extras["blend"]]
    if not records:
        return None
    T, n = result.trace.x.shape
    out = np.full((T, n), math.nan)
    for k, ego, h in records:
        if 0 <= k < T and 0 <= ego < n:
            out[k, ego] = h
    return out


def trajectory_frame(result: RunResult) -> pd.DataFrame:
    """The tidy per-step table of a run (:data:`TRAJECTORY_COLUMNS`), ordered by step then vehicle."""
    tr = result.trace
    T, n = tr.x.shape
    nan = math.nan
    gap = np.full((T, n), nan)
    gap[:, 1:] = tr.gaps
    jk = np.full((T, n), nan)
    if T > 1:
        jk[1:] = jerk(tr.a[1:], tr.a[:-1], tr.dt)
    u = np.full((T, n), nan)
    u[: tr.u.shape[0]] = tr.u
    h = blend_weights(result)
    if h is None:
        h = np.full((T, n), nan)
    hit = np.zeros((T, n), dtype=bool)
    if result.collision and result.collision_follower:
        hit[T - 1, result.collision_follower] = True
    ids = vehicle_ids(result.scenario)[:n]
    k = np.repeat(np.arange(T), n)
    return pd.DataFrame({
        "k": k, "t": np.round(k * tr.dt, 9), "vehicle": np.tile(np.array(ids, dtype=object), T),
        "x": tr.x.ravel(), "v": tr.v.ravel(), "a": tr.a.ravel(), "gap": gap.ravel(), "jerk": jk.ravel(),
        "u": u.ravel(), "H": h.ravel(), "collision": hit.ravel(), "event_id": result.event_id,
        "scenario": result.scenario, "controller": result.controller, "seed": result.seed,
    }, columns=list(TRAJECTORY_COLUMNS))


def write_trajectory(frame: pd.DataFrame, path: str | Path) -> Path:
    """Write a trajectory table to ``path`` (``.csv``, or ``.parquet`` with pyarrow), atomically."""
    p = check_trajectory_path(path)
    if p.suffix.lower() == ".parquet":
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        atomic_write_bytes(p, buf.getvalue())
    else:
        atomic_write_bytes(p, frame.to_csv(index=False, float_format="%.8g").encode())
    return p


def read_trajectory(path: str | Path) -> pd.DataFrame:
    """A trajectory table written by :func:`write_trajectory`; :class:`DataError` naming the file otherwise."""
    p = check_trajectory_path(path, reading=True)
    if not p.is_file():
        raise DataError(f"{p}: no such file (write one with `akhcfs plot ... --csv {p.name}`)")
    try:
        df = pd.read_parquet(p) if p.suffix.lower() == ".parquet" else pd.read_csv(p, low_memory=False)
    except Exception as exc:  # pandas and pyarrow raise many types
        raise DataError(f"{p}: unreadable as a trajectory ({one_line(exc)})") from None
    if missing := [c for c in REQUIRED_COLUMNS if c not in df.columns]:
        what = "" if len(missing) == len(REQUIRED_COLUMNS) else f"missing {', '.join(missing)}; "
        raise DataError(f"{p}: not a trajectory written by `akhcfs plot --csv` ({what}it needs the columns "
                        f"{', '.join(REQUIRED_COLUMNS)})")
    if df.empty:
        raise DataError(f"{p}: the trajectory has no rows")
    df["vehicle"] = df["vehicle"].astype(str)
    for c in ("k", "t", "v", "a", "gap", "jerk", *(c for c in ("x", "u", "H") if c in df.columns)):
        try:
            df[c] = pd.to_numeric(df[c])
        except (TypeError, ValueError):
            raise DataError(f"{p}: column {c!r} is not numeric") from None
    return df


def _title(frame: pd.DataFrame) -> str:
    """``<controller> in <scenario>, event <id>`` from the table's identity columns (where present)."""
    def first(col: str) -> str | None:
        return str(frame[col].iloc[0]) if col in frame.columns and len(frame) else None

    parts = [p for p in (first("controller"), first("scenario") and f"in {first('scenario')}",
                         first("event_id") and f"event {first('event_id')}") if p]
    steps = int(frame["k"].max()) if len(frame) else 0
    return " ".join(parts[:2]) + (", " + parts[2] if len(parts) > 2 else "") + f" ({steps} steps)"


def _vehicle_order(frame: pd.DataFrame) -> list[str]:
    """Vehicle ids in platoon order: the head first, then f1, f2, ... (first appearance for other names)."""
    names = list(dict.fromkeys(frame["vehicle"].tolist()))

    def key(name: str) -> tuple[int, int, str]:
        if name == HEAD:
            return (0, 0, name)
        if name.startswith("f") and name[1:].split("_")[0].isdigit():
            return (1, int(name[1:].split("_")[0]), name)
        return (2, names.index(name), name)

    return sorted(names, key=key)


def _style(name: str, i: int, col: str) -> dict[str, Any]:
    """Line style of a vehicle: the head black (thick for speed), AVs solid, humans dashed, colours by position.

    The head's acceleration and jerk are difference quotients of the recorded positions, whose rounding makes
    them chatter: they are drawn thin and light so that the followers' stay readable.
    """
    if name == HEAD:
        if col in ("a", "jerk"):
            return {"color": "black", "lw": 0.8, "ls": "-", "alpha": 0.35, "label": "head (recorded)", "zorder": 1}
        return {"color": "black", "lw": 2.0, "ls": "-", "label": "head (recorded)", "zorder": 3}
    human = name.endswith("_H")
    return {"color": f"C{(i - 1) % 10}", "lw": 1.2, "ls": "--" if human else "-", "label": name}


def plot_frame(frame: pd.DataFrame, path: str | Path, *, title: str | None = None, dpi: int = 90) -> PlotSummary:
    """Draw a trajectory table (:func:`trajectory_frame` / :func:`read_trajectory`) to a PNG at ``path``.

    Four panels sharing the time axis (speed, gap, acceleration, jerk), a fifth with H where the table has
    blend weights; a collision is marked by a red vertical line. Returns what was drawn (:class:`PlotSummary`).
    """
    out = Path(path)
    _check_png(out)
    if frame.empty:
        raise DataError("the trajectory has no rows: nothing to plot")
    has_h = "H" in frame.columns and bool(np.isfinite(frame["H"].to_numpy(dtype=float)).any())
    panels = [*PANELS, H_PANEL] if has_h else list(PANELS)
    vehicles = _vehicle_order(frame)
    fig = Figure(figsize=(9.0, 1.9 * len(panels) + 1.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    by_vehicle = {name: g.sort_values("t") for name, g in frame.groupby("vehicle", sort=False)}
    hits = frame[frame["collision"].astype(str).str.lower().isin(("true", "1"))] \
        if "collision" in frame.columns else frame.iloc[:0]
    collided = list(zip(hits["vehicle"].astype(str), hits["t"].to_numpy(dtype=float), strict=True))
    for ax, (col, label) in zip(axes, panels, strict=True):
        for i, name in enumerate(vehicles):
            g = by_vehicle[name]
            y = g[col].to_numpy(dtype=float)
            if not np.isfinite(y).any():
                continue
            style = _style(name, i, col)
            if col == "H":
                ax.step(g["t"].to_numpy(dtype=float), y, where="post", alpha=0.8, **style)
            else:
                ax.plot(g["t"].to_numpy(dtype=float), y, **style)
        for _, t_hit in collided:
            ax.axvline(t_hit, color="red", lw=1.0, ls=":")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    if has_h:
        axes[-1].set_ylim(-0.05, 1.05)
        axes[-1].set_yticks([0.0, 0.5, 1.0])
        axes[-1].text(0.005, 0.97, "0: TD3 alone, 1: CACC alone", transform=axes[-1].transAxes, fontsize=8,
                      va="top")
    axes[-1].set_xlabel(TIME_LABEL)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 6), fontsize=9, frameon=False)
    text = title if title is not None else _title(frame)
    if collided:
        text += "; collision: " + ", ".join(f"{name} at {t_hit:.1f} s" for name, t_hit in collided)
    fig.suptitle(text, fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(out, buf.getvalue())
    return PlotSummary(out, [ax.get_ylabel() for ax in axes], axes[-1].get_xlabel(), labels)


def plot_run(result: RunResult, path: str | Path, *, title: str | None = None, dpi: int = 90) -> PlotSummary:
    """Draw one run to a PNG at ``path`` (see :func:`plot_frame`); H for the hybrids where it was recorded."""
    return plot_frame(trajectory_frame(result), path, title=title, dpi=dpi)


def plot_csv(trajectory: str | Path, path: str | Path, *, title: str | None = None, dpi: int = 90) -> PlotSummary:
    """Draw a trajectory saved by :func:`write_trajectory` (``akhcfs plot --csv``) to a PNG at ``path``."""
    return plot_frame(read_trajectory(trajectory), path, title=title, dpi=dpi)



def plot_name(scenario: str, event_id: str) -> str:
    """File name of a run's picture in an experiment's ``plots/``: ``<scenario>_<event>.png``.

    Characters other than letters, digits, ``-`` and ``.`` in the event id become ``_`` (``emd:101-92:0`` ->
    ``HAAA_emd_101-92_0.png``), so the name is valid on every file system.
    """
    safe = "".join(c if c.isalnum() or c in "-." else "_" for c in event_id)
    return f"{scenario}_{safe}.png"


class TaskPlot(NamedTuple):
    """One picture :func:`plot_tasks` drew: the file, the run, and whether it repeats the recorded run."""

    path: Path
    result: RunResult
    matches: bool | None
    """steps and collision equal the results table's (None: the table has no row of this run)"""


def _recorded(table: pd.DataFrame | None, task: Task) -> tuple[int, bool] | None:
    """(steps, collision) of ``task``'s run in an experiment's results table, or None."""
    if table is None or not len(table):
        return None
    row = table[(table["scenario"] == task.scenario) & (table["event_id"].astype(str) == task.event.event_id)]
    if not len(row):
        return None
    return int(row["steps"].iloc[0]), str(row["run_collision"].iloc[0]).lower() in ("true", "1")


def plot_tasks(tasks: Sequence[Task], plots_dir: str | Path, *, table: pd.DataFrame | None = None,
               progress: bool = True, dpi: int = 90) -> list[TaskPlot]:
    """Run every task again and draw it to ``plots_dir/<scenario>_<event>.png`` (``akhcfs experiment --plots``).

    The records of an experiment keep metrics, not traces; a run is deterministic (same controller, options,
    configuration, seed and global-generator seed: :func:`run_for_plot` with the task's
    :func:`~akhcfs_sumo.sweep.worker.task_rng_seed`), so running it again alone on headless SUMO gives the
    recorded trace. ``table``: the experiment's results table, to check each run against (steps and collision;
    :attr:`TaskPlot.matches`). A tqdm bar counts the pictures unless ``progress`` is False.
    """
    out = Path(plots_dir)
    out.mkdir(parents=True, exist_ok=True)
    drawn: list[TaskPlot] = []
    backend: Backend | None = None
    backend_cfg: Config | None = None
    try:
        for task in tqdm(tasks, desc="plots", unit="run", disable=not progress):
            if backend is None or backend_cfg != task.cfg:
                if backend is not None:
                    backend.close()
                backend, backend_cfg = make_backend("sumo", task.cfg), task.cfg
            res = run_for_plot(task.event, task.scenario, task.controller, task.cfg, backend=backend,
                               seed=task.seed, max_steps=task.max_steps, options=dict(task.controller_options),
                               rng_seed=task_rng_seed(task))
            summary = plot_run(res, out / plot_name(task.scenario, task.event.event_id), dpi=dpi)
            rec = _recorded(table, task)
            drawn.append(TaskPlot(summary.path, res, None if rec is None else rec == (res.steps, res.collision)))
    finally:
        if backend is not None:
            backend.close()
    return drawn
