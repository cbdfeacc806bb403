"""``akhcfs report``: the paper's Section 4.3 from an evaluation sweep, as Markdown + PNG figures.

Reads a sweep folder (``akhcfs evaluate``: ``results.csv``, ``runs.csv``, ``sweep.json``, the run records) and
writes ``report.md`` and ``figures/*.png`` (by default into the same ``experiments/results/<name>/``):

* Table 3 (collisions per controller, by follower position and by scenario), Tables 4-6 (minimum, Q1, median,
  Q3, maximum of the per-vehicle mean TTC within 0-2.7 s, mean |jerk| and mean speed over the AVs, and over every
  follower), each beside the paper's numbers, and the count of vehicles with |jerk| above 2 m/s^3;
* Figures 3-11 as the paper's captions describe them, Figure 12 (a collision of HCFS beside AK-HCFS at the same
  steps), Figure 13 (the last follower's speed in every scenario for the Case-2 event);
* beyond the paper: string stability, energy (SUMO's fuel and CO2 per vehicle-km), the stress events
  (collisions on avoidable and on unavoidable events apart);
* a "differences from the paper" section generated from the numbers, ending with where they may come from, each
  reason written from the sweep's own records (:mod:`~akhcfs_sumo.report.facts`, :mod:`~akhcfs_sumo.report.reasons`;
  the few hand-written sentences labelled and dated), and the provenance;
* the whole text checked against those records before it is written (:mod:`~akhcfs_sumo.report.claims`: a report
  never names another site's data, a held-back result its policy's training does not hold, or a count of events
  no record has);
* for a sweep of stress events only, none of the paper's (empty) tables and figures: a summary of the stress
  events, what ran, the stress section and the provenance;
* at the top, a generated summary (:mod:`~akhcfs_sumo.report.summary`): the best controller per metric here
  (collisions, TTC, jerk, speed, time-headway error) with the numbers, and where the paper's best differs.

Only recorded (NGSIM) events enter the paper's tables and figures; stress events are reported apart. Quartiles
are numpy's default (linear interpolation between order statistics).

Modules: :mod:`~akhcfs_sumo.report.paper` (the paper's numbers, names, colours), :mod:`~akhcfs_sumo.report.tables`
(the tables), :mod:`~akhcfs_sumo.report.figures` (the figures), :mod:`~akhcfs_sumo.report.differences` (the
comparison with the paper), :mod:`~akhcfs_sumo.report.facts` (the sweep's records),
:mod:`~akhcfs_sumo.report.reasons` (where the differences may come from), :mod:`~akhcfs_sumo.report.claims` (the
text checked against the records), :mod:`~akhcfs_sumo.report.summary` (the opening summary),
:mod:`~akhcfs_sumo.report.render` (the Markdown, one function per section) and
:mod:`~akhcfs_sumo.report.build` (:func:`build_report`).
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
