"""Markdown tables: the one writer of the package's tables (reports, study, realism page, sweep summaries)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any


def cell(v: Any, nd: int = 4) -> str:
    """A value as a table cell: ``-`` for missing or NaN, ``yes`` / ``no``, integers as they are, else ``nd`` decimals.

    A whole number with ``nd`` = 0 is written without decimals; what is no number, as ``str`` writes it.
    """
    if v is None:
        return "-"
    if isinstance(v, (bool,)):
        return "yes" if v else "no"
    if isinstance(v, (int,)) and not isinstance(v, bool):
        return str(v)
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(x):
        return "-"
    if float(x).is_integer() and abs(x) < 1e12 and nd == 0:
        return str(int(x))
    return f"{x:.{nd}f}"


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]], nd: int = 4) -> str:
    """A Markdown table: a string cell as it is, any other through :func:`cell` with ``nd`` decimals."""
    out = ["| " + " | ".join(str(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(v if isinstance(v, str) else cell(v, nd) for v in r) + " |")
    return "\n".join(out)
