"""The TD3-spectrum study: a spectrum of TD3 policies, and whether HCFS and AK-HCFS rescue them (``akhcfs study``).

Does a hybrid make TD3 safe whatever TD3's quality? The study trains TD3 with several seeds (and once with the
literal policy delay 500, R16), keeps the best held-back, a middle and the last policy of each training, runs TD3,
HCFS and AK-HCFS with every one of them on all test events x 15 scenarios (plus CACC, default and literal), and
compares the hybrids with TD3 run by run. docs/study.md describes the outputs and the selection rules.

Modules, in the order the study runs: :mod:`~akhcfs_sumo.study.plan` (settings, trainings, the policy
selection), :mod:`~akhcfs_sumo.study.training`, :mod:`~akhcfs_sumo.study.evaluation` (the sweeps),
:mod:`~akhcfs_sumo.study.stats` (the tables, from :mod:`akhcfs_sumo.stats`), :mod:`~akhcfs_sumo.study.render` (page and
figure) and :mod:`~akhcfs_sumo.study.runner` (:func:`run_study`, resumable).
"""

from akhcfs_sumo.study.plan import StudySettings, TrainingSpec, training_specs
from akhcfs_sumo.study.runner import run_study
from akhcfs_sumo.study.stats import check_tables

__all__ = ["StudySettings", "TrainingSpec", "check_tables", "run_study", "training_specs"]
