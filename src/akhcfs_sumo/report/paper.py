"""The paper's numbers the report sets beside ours, and how the report names and colours the controllers.

Tables 3-6 of the paper (456 test events x 15 scenarios), its step count, Fig. 13's colours, and the quantities of
Tables 4-6 with their titles and units.
"""

from __future__ import annotations

PAPER_COLLISIONS = {"td3": 58, "hcfs": 1, "akhcfs": 0}
"""Table 3 of the paper (456 test events x 15 scenarios)."""

PAPER_STATS: dict[str, dict[str, list[float]]] = {
    "mean_ttc": {"td3": [0.0, 0.0, 0.9148, 2.2981, 2.6999], "hcfs": [1.0250, 1.9145, 2.2639, 2.5075, 2.6999],
                 "akhcfs": [0.8921, 1.8500, 2.2122, 2.4889, 2.6999]},
    "mean_abs_jerk": {"td3": [0.1294, 0.3027, 0.3947, 0.5405, 0.8972], "hcfs": [0.1295, 0.3052, 0.3947, 0.5363, 0.8827],
                      "akhcfs": [0.1296, 0.3079, 0.4134, 0.5928, 1.0201]},
    "mean_speed": {"td3": [4.8851, 8.5053, 10.6468, 12.2359, 15.8922],
                   "hcfs": [4.8851, 8.5085, 10.6503, 12.2324, 15.8922],
                   "akhcfs": [4.8855, 8.5273, 10.6676, 12.2495, 15.8922]},
}
"""Tables 4 (mean TTC in 0-2.7 s), 5 (mean |jerk|) and 6 (mean speed): min, Q1, median, Q3, max."""

STAT_NAMES = ["minimum", "Q1", "median", "Q3", "maximum"]
"""Row names of Tables 4-6."""

DISPLAY = {"td3": "TD3", "hcfs": "HCFS", "akhcfs": "AK-HCFS", "cacc": "CACC", "akhcfs_sf": "AK-HCFS+SF"}
"""How controllers are named in the report: the paper's names (its text, abstract and figures say AK-HCFS, Adaptive
Kalman Hybrid Car Following Strategy; the headers of its Tables 3-6 misspell it "K-HCFS"; the report says AK-HCFS
throughout). AK-HCFS+SF is not the paper's: AK-HCFS with this project's safety filter (controllers/safety.py)."""

COLORS = {"leader": "#e6b800", "td3": "tab:blue", "hcfs": "tab:green", "akhcfs": "tab:red", "cacc": "tab:purple"}
"""Fig. 13's colours: leader yellow, TD3 blue, HCFS green, AK-HCFS red (others: matplotlib's cycle)."""

TTC_MAX = 2.7
"""Upper end of the TTC range of Table 4 [s]."""

JERK_COMFORT = 2.0
"""Comfort limit on |jerk| quoted by the paper [m/s^3]."""

METRICS = {"mean_ttc": ("mean TTC within 0-2.7 s", "s", 4), "mean_abs_jerk": ("mean |jerk|", "m/s^3", 5),
           "mean_speed": ("mean speed", "m/s", 6)}
"""Per-vehicle quantity -> (title, unit, paper table number)."""

PAPER_STEPS_PER_CONTROLLER = 4_157_745
"""Simulation steps of the paper's evaluation per controller (Section 4.3)."""

PAPER_EVENTS = 1520
"""Events of the paper's data after its filters (Section 4.1)."""

PAPER_TRAIN_EVENTS = 1064
"""The paper's training events (Section 4.1)."""

PAPER_TEST_EVENTS = 456
"""The paper's test events (Section 4.1; Table 3 is over these x :data:`PAPER_SCENARIOS`)."""

PAPER_SCENARIOS = 15
"""The paper's mixed-traffic scenarios (four followers, at least one AV)."""


def name_of(controller: str) -> str:
    """Display name of a controller."""
    return DISPLAY.get(controller, controller)
