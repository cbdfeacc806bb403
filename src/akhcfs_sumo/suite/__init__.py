"""The versioned car-following benchmark: suite files, ``akhcfs benchmark`` and the score card of a controller.

* :mod:`~akhcfs_sumo.suite.definition`: a suite as a file (``cf-v1.json`` beside this module: every run by stable
  id, the data versions, SUMO release and configuration digest it needs), its generator, the registry of versions
  and the check against the installation;
* :mod:`~akhcfs_sumo.suite.runner`: a suite's runs of a controller and its reference through the sweep
  (:func:`akhcfs_sumo.sweep.run_sweep`), one resumable sweep folder per track and site;
* :mod:`~akhcfs_sumo.suite.card`: the score card computed from those sweep folders (intervals from the study's
  event bootstrap, :class:`akhcfs_sumo.study.stats.EventBootstrap`), and :mod:`~akhcfs_sumo.suite.render` its
  Markdown page.

docs/benchmark.md describes the suite, the command and the card.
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
