"""``akhcfs data build`` (the shipped catalogues from ../shared), ``data info`` and ``data events`` (list)."""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from akhcfs_sumo.cli.common import DEFAULT_DATA
from akhcfs_sumo.data.build import build_default_catalogue, load_data
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.data.openacc import build_openacc_catalogue
from akhcfs_sumo.data.us101 import build_us101_catalogue
from akhcfs_sumo.errors import DataError, UserError
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.paths import CATALOGUES

EVENT_LIST_COLUMNS = ("event_id", "source", "split", "duration_s", "n_samples", "travel_m", "v_mean", "v_min",
                      "v_max")
"""Columns of ``akhcfs data events``: the id, its source (the reconstruction of the NGSIM data it comes from, or the
user file's name), its split ('-' without one), duration [s], samples, the leader's travel [m] and its mean,
minimum and maximum speed [m/s]."""


def event_list(cat: Catalogue, split: str = "all", min_duration: float | None = None,
               sources: list[str] | None = None) -> pd.DataFrame:
    """The events of ``cat`` (:data:`EVENT_LIST_COLUMNS`) in catalogue order, filtered by split, duration, source.

    An unknown split or source is a :class:`UserError` naming the ones the catalogue has.
    """
    sub = cat.subset(split)
    known = sorted({e.source for e in cat})
    if sources is not None and (unknown := [s for s in sources if s not in known]):
        raise UserError(f"--source {','.join(unknown)}: no such source; this data has {', '.join(known)}")
    rows = [{"event_id": e.event_id, "source": e.source, "split": cat.split_of.get(e.event_id, "-"),
             "duration_s": round(e.duration, 3), "n_samples": e.n_samples, "travel_m": round(e.travel, 1),
             "v_mean": round(e.mean_speed, 2), "v_min": round(float(np.min(e.v)), 2),
             "v_max": round(float(np.max(e.v)), 2)}
            for e in sub
            if (min_duration is None or e.duration >= min_duration - 1e-9)
            and (sources is None or e.source in sources)]
    return pd.DataFrame(rows, columns=list(EVENT_LIST_COLUMNS))


def _list_events(args: argparse.Namespace) -> int:
    """``akhcfs data events``: print (and optionally write) the filtered event list."""
    if args.min_duration is not None and not (math.isfinite(args.min_duration) and args.min_duration >= 0):
        raise UserError(f"--min-duration {args.min_duration}: must be a number of seconds >= 0")
    csv = Path(args.csv) if args.csv else None
    if csv is not None and csv.suffix.lower() != ".csv":
        raise UserError(f"--csv {args.csv}: the list is written as CSV; name the file with the extension .csv")
    sources = [s.strip() for s in args.source.split(",") if s.strip()] if args.source else None
    cat = load_data(args.data)
    try:
        df = event_list(cat, args.split, args.min_duration, sources)
    except DataError as exc:  # a split the data does not have
        raise DataError(f"--split {args.split}: {exc}") from None
    if csv is not None:
        atomic_write_text(csv, df.to_csv(index=False))
    try:
        _print_events(df, args, len(cat), sources, csv)
    except BrokenPipeError:  # `akhcfs data events | head`: the reader has what it wanted
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return 0


def _text_table(df: pd.DataFrame) -> str:
    """The event list as an aligned text table: ids, sources and splits left-aligned, numbers right-aligned."""
    digits = {"duration_s": 1, "travel_m": 1, "v_mean": 2, "v_min": 2, "v_max": 2}
    cols: list[tuple[str, list[str], bool]] = []
    for c in df.columns:
        left = c in ("event_id", "source", "split")
        cells = [str(v) if left or c not in digits else f"{float(v):.{digits[c]}f}" for v in df[c]]
        cols.append((str(c), cells, left))
    widths = [max(len(name), *(len(v) for v in cells)) for name, cells, _ in cols]

    def line(values: list[str]) -> str:
        return "  ".join(v.ljust(w) if left else v.rjust(w)
                         for v, w, (_, _, left) in zip(values, widths, cols, strict=True)).rstrip()

    out = [line([name for name, _, _ in cols])]
    out += [line([cells[r] for _, cells, _ in cols]) for r in range(len(df))]
    return "\n".join(out)


def _print_events(df: pd.DataFrame, args: argparse.Namespace, n_all: int, sources: list[str] | None,
                  csv: Path | None) -> None:
    """Write the event list to stdout: a table with a count line, or CSV."""
    if args.format == "csv":
        sys.stdout.write(df.to_csv(index=False))
    else:
        if len(df):
            print(_text_table(df))
        filters = [f for f in (f"split {args.split}" if args.split != "all" else "",
                               f"duration >= {args.min_duration:g} s" if args.min_duration is not None else "",
                               f"source {','.join(sources)}" if sources else "") if f]
        print(f"{len(df)} of {n_all} events of {args.data or DEFAULT_DATA}"
              + (f" ({'; '.join(filters)})" if filters else "")
              + (f"; written to {csv}" if csv is not None else ""))
    sys.stdout.flush()


def run(args: argparse.Namespace) -> int:
    """Build the shipped catalogue from ../shared, describe a catalogue / data file, or list its events."""
    if args.data_cmd == "build":
        names = list(CATALOGUES) if args.catalogue == "all" else [args.catalogue]
        if args.out is not None and len(names) > 1:
            raise UserError("--out needs one --catalogue (i80, us101 or openacc): each catalogue has its own folder")
        builders: dict[str, Callable[..., Catalogue]] = {"i80": build_default_catalogue,
                                                         "us101": build_us101_catalogue,
                                                         "openacc": build_openacc_catalogue}
        for name in names:
            out = Path(args.out) if args.out is not None else CATALOGUES[name]
            cat = builders[name](Path(args.shared), out, seed=args.seed)
            counts = {s: sum(1 for v in cat.split_of.values() if v == s) for s in sorted(set(cat.split_of.values()))}
            print(f"{name} catalogue: {len(cat)} events {counts}, data version {cat.data_version}, written to {out}")
        return 0
    if args.data_cmd == "events":
        return _list_events(args)
    cat = load_data(args.data)
    durations = np.array([e.duration for e in cat])
    print(f"{len(cat)} events, data version {cat.data_version}")
    if cat.split_of:
        for s in sorted(set(cat.split_of.values())):
            print(f"  {s}: {sum(1 for v in cat.split_of.values() if v == s)}")
    sources: dict[str, int] = {}
    for e in cat:
        sources[e.source] = sources.get(e.source, 0) + 1
    print("  sources: " + ", ".join(f"{k} {v}" for k, v in sorted(sources.items())))
    print(f"  duration: {durations.min():.1f}-{durations.max():.1f} s (median {np.median(durations):.1f}); "
          f"longest travel {max(e.travel for e in cat):.0f} m")
    return 0
