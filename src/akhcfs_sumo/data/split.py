"""Seeded random train/test split in the paper's proportion (1064 train / 456 test of 1520 events = 30 % test).

The split is a pure function of the set of event ids and the seed (the ids are sorted before shuffling, so the
input order does not matter). The number of test events is ``round(n * 456 / 1520)`` with halves rounded up.
Near-duplicates are removed before splitting (:mod:`akhcfs_sumo.data.dedup`), so no test event is a near-copy of
a train event.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from akhcfs_sumo.errors import DataError, one_line

PAPER_TRAIN = 1064
PAPER_TEST = 456
PAPER_TOTAL = PAPER_TRAIN + PAPER_TEST
TEST_FRACTION = PAPER_TEST / PAPER_TOTAL
"""0.3: the paper's test share."""


def n_test_events(n: int) -> int:
    """Number of test events for ``n`` events: ``round(n * 456 / 1520)``, halves up, in exact integer arithmetic."""
    if n < 0:
        raise DataError(f"number of events must be non-negative, got {n}")
    return (n * PAPER_TEST * 2 + PAPER_TOTAL) // (2 * PAPER_TOTAL)


def make_split(event_ids: Iterable[str], seed: int = 0) -> dict[str, str]:
    """Assign each id to ``train`` or ``test`` at random (numpy PCG64 seeded with ``seed``), 30 % test.

    Returns:
        ``{event_id: "train" | "test"}`` in sorted id order.
    """
    ids = sorted(event_ids)
    if len(set(ids)) != len(ids):
        raise DataError("cannot split: duplicate event ids")
    n_test = n_test_events(len(ids))
    perm = np.random.default_rng(seed).permutation(len(ids))
    test = {ids[i] for i in perm[:n_test]}
    return {i: ("test" if i in test else "train") for i in ids}


def make_group_split(groups: Mapping[str, str], seed: int = 0, test_first: Sequence[str] = ()) -> dict[str, str]:
    """Split whole groups of events (e.g. all pieces of one recorded vehicle's trajectory) into train / test.

    Args:
        groups: ``{event_id: group}``; events of one group always land in the same split, so no test event is
            another piece of a train event's recording.
        seed: numpy PCG64 seed of the shuffle of the (sorted) group names.
        test_first: groups that go to the test split before the seeded draw (e.g. the one human-driven run of
            the OpenACC data); a DataError if one is unknown or they alone exceed the test share.

    Groups are taken in a seeded random order and go to the test split while the number of test events stays at
    most ``round(n * 456 / 1520)`` (:func:`n_test_events`); a group that would overshoot is skipped and the next
    one tried, so the test share is as close to the paper's 30 % as whole groups allow (never above it). The
    groups of ``test_first`` are not drawn, so without them the draw is the same as before.

    Returns:
        ``{event_id: "train" | "test"}`` in sorted id order.
    """
    ids = sorted(groups)
    members: dict[str, list[str]] = {}
    for i in ids:
        members.setdefault(str(groups[i]), []).append(i)
    target = n_test_events(len(ids))
    test: set[str] = set()
    for g in test_first:
        if g not in members:
            raise DataError(f"cannot split: group {g!r} to put in test has no events")
        test.update(members[g])
    if len(test) > target:
        raise DataError(f"cannot split: the groups {', '.join(test_first)} alone have {len(test)} events, more than "
                        f"the test share of {target}")
    names = sorted(set(members) - set(test_first))
    for k in np.random.default_rng(seed).permutation(len(names)):
        group = members[names[int(k)]]
        if len(test) + len(group) <= target:
            test.update(group)
    return {i: ("test" if i in test else "train") for i in ids}


def write_split_csv(split: Mapping[str, str], path: str | Path, order: Iterable[str] | None = None) -> None:
    """Write ``split.csv`` (columns ``event_id``, ``split``), rows in ``order`` (default: sorted ids)."""
    ids = list(order) if order is not None else sorted(split)
    pd.DataFrame({"event_id": ids, "split": [split[i] for i in ids]}).to_csv(path, index=False)


def read_split_csv(path: str | Path) -> dict[str, str]:
    """Read a ``split.csv`` written by :func:`write_split_csv`; :class:`DataError` if malformed."""
    path = Path(path)
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False)
    except Exception as exc:
        raise DataError(f"{path}: unreadable split file ({one_line(exc)})") from None
    if not {"event_id", "split"} <= set(df.columns):
        raise DataError(f"{path}: a split file needs the columns event_id, split")
    if df["event_id"].duplicated().any():
        raise DataError(f"{path}: event id {df['event_id'][df['event_id'].duplicated()].iloc[0]!r} appears twice")
    return dict(zip(df["event_id"], df["split"], strict=True))
