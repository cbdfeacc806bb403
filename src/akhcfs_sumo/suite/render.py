"""The Markdown page of a score card (``card.md``), written from ``card.json``'s content only."""

from __future__ import annotations

from typing import Any

from akhcfs_sumo.suite.card import AV_MEANS, AV_PERCENTILES, AV_RATES, PAIRED_METRICS

ROWS: list[tuple[str, str]] = [("collision_rate", "collision rate"), ("collisions", "collisions"),
                               ("avoidable_collisions", "collisions on avoidable stress events"),
                               *[(k, lab) for k, (_, lab) in AV_PERCENTILES.items()],
                               *AV_MEANS.items(), *[(k, lab) for k, (_, lab) in AV_RATES.items()]]
"""the rows of a card's table per track: (key of the card's numbers, label)"""


def fmt(v: Any, digits: int = 3) -> str:
    """A number for the page (``-`` for a missing one)."""
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2e}"
    return str(v)


def cell(v: Any) -> str:
    """A value with its interval, ``0.12 [0.05, 0.2]``."""
    if isinstance(v, dict) and "value" in v:
        return f"{fmt(v['value'])} [{fmt(v['lo'])}, {fmt(v['hi'])}]" if v["value"] is not None else "-"
    return fmt(v)


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in rows)]


def card_markdown(card: dict[str, Any]) -> str:
    """``card.md``: the header, then per track a table (rows: metrics, columns: sites) and the paired table."""
    e = card["entry"]
    ref = e.get("reference")
    lines = [f"# Score card: {e['name']} on suite {card['suite']}", ""]
    if card["off_suite"]:
        lines += ["**OFF-SUITE**: this installation does not match the suite, so these numbers are not the suite's: "
                  + "; ".join(card["mismatches"]), ""]
    if card["partial"]:
        lines += ["**PARTIAL**: a subset of the suite ran (" + ", ".join(f"{k} {v}" for k, v in card["subset"].items())
                  + "); not comparable with a full card.", ""]
    if not card["complete"]:
        lines += ["**INCOMPLETE**: some runs failed (the sweep folders' failed.csv).", ""]
    lines += [f"- controller `{e['controller']}`" + (f", policy `{e['policy']}`" if e.get("policy") else "")
              + (f", plugins {', '.join(e['plugins'])}" if e.get("plugins") else "")
              + (f"; reference `{ref}`" if ref else ""),
              f"- suite file `{card['suite_file']}` (sha256 {card['suite_digest']}); code {card['code_version']}; "
              + ", ".join(f"{k} {v}" for k, v in card["versions"].items()),
              f"- machine: {card['machine'].get('cpu')}, {card['machine'].get('cores')} cores; wall time "
              f"{card['wall_s']:.1f} s ({card['started']} to {card['finished']}; {card['runs_reused']} of "
              f"{card['runs_total']} runs reused from an earlier invocation, their time not counted)",
              "- every interval: 95 % percentile bootstrap over the events of the site (2000 resamples); "
              "a metric over the AVs takes each AV's per-run value", ""]
    for track, sites in card["tracks"].items():
        names = list(sites)
        lines += [f"## Track {track}", ""]
        rows = [["runs", *(f"{sites[s]['entry']['runs']} ({sites[s]['events']} events)" for s in names)]]
        for key, label in ROWS:
            if any(key in sites[s]["entry"] for s in names):
                rows.append([label, *(cell(sites[s]["entry"].get(key)) for s in names)])
        if any("avoidable_runs" in sites[s]["entry"] for s in names):
            rows.append(["runs on avoidable stress events", *(fmt(sites[s]["entry"].get("avoidable_runs"))
                                                              for s in names)])
        lines += [*_table(["", *names], rows), ""]
        if ref and all("paired" in sites[s] for s in names):
            lines += [f"Paired with `{ref}` (same event, scenario, seed; entry - reference):", ""]
            prow = [["run pairs", *(fmt(sites[s]["paired"]["pairs"]) for s in names)],
                    [f"collisions {ref} / entry", *(f"{sites[s]['paired']['reference_collisions']} / "
                                                     f"{sites[s]['paired']['entry_collisions']}" for s in names)],
                    *([k, *(cell(sites[s]["paired"][k]) for s in names)] for k in ("rescued", "harmed", "net")),
                    *([f"diff {m}", *(cell(sites[s]["paired"][m]) for s in names)] for m in PAIRED_METRICS)]
            lines += [*_table(["", *names], prow), ""]
    return "\n".join(lines) + "\n"
