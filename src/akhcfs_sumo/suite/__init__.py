"""The versioned car-following benchmark: suite files, ``akhcfs benchmark`` and the score card of a controller.

Its modules: :mod:`~akhcfs_sumo.suite.definition` (the suite file, its generator and registry),
:mod:`~akhcfs_sumo.suite.runner` (a suite's runs through the sweep), :mod:`~akhcfs_sumo.suite.card` (the score
card) and :mod:`~akhcfs_sumo.suite.render` (its Markdown page). docs/benchmark.md describes the suite, the command
and the card (section "The package (`akhcfs_sumo.suite`)": what each module holds).
"""

from akhcfs_sumo.suite.definition import (
    DEFAULT_SUITE,
    TRACKS,
    Run,
    SuiteError,
    available_suites,
    build_suite,
    load_suite,
    suite_mismatches,
    suite_text,
    write_suite,
)

__all__ = ["DEFAULT_SUITE", "TRACKS", "Run", "SuiteError", "available_suites", "build_suite", "load_suite",
           "suite_mismatches", "suite_text", "write_suite"]
