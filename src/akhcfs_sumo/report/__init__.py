"""``akhcfs report``: the paper's Section 4.3 from an evaluation sweep, as Markdown + PNG figures.

It reads a sweep folder (``akhcfs evaluate``) and writes ``report.md`` and ``figures/*.png``: the paper's Tables 3-6
and Figures 3-13 beside the paper's numbers, what goes beyond the paper (string stability, energy, stress events),
the differences from the paper with their reasons from the sweep's own records, a generated summary and the
provenance, the whole text checked against those records. The sections and the package's modules: docs/sweep.md,
section "What the report holds, and its modules (`akhcfs_sumo.report`)".
"""

from akhcfs_sumo.report.build import build_report
from akhcfs_sumo.report.claims import check_claims
from akhcfs_sumo.report.differences import differences
from akhcfs_sumo.report.facts import ReportFacts, gather_facts
from akhcfs_sumo.report.paper import (
    DISPLAY,
    METRICS,
    PAPER_COLLISIONS,
    PAPER_STATS,
    PAPER_STEPS_PER_CONTROLLER,
    STAT_NAMES,
    name_of,
)
from akhcfs_sumo.report.reasons import HAND_NOTES, reasons
from akhcfs_sumo.report.render import ReportData, render
from akhcfs_sumo.report.summary import CRITERIA, ranked, summary_lines
from akhcfs_sumo.report.tables import choose_case1, five_numbers

__all__ = [
    "CRITERIA", "DISPLAY", "HAND_NOTES", "METRICS", "PAPER_COLLISIONS", "PAPER_STATS", "PAPER_STEPS_PER_CONTROLLER",
    "STAT_NAMES", "ReportData", "ReportFacts", "build_report", "check_claims", "choose_case1", "differences",
    "five_numbers", "gather_facts", "name_of", "ranked", "reasons", "render", "summary_lines",
]
