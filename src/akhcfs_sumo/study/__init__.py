"""The TD3-spectrum study: a spectrum of TD3 policies, and whether HCFS and AK-HCFS rescue them (``akhcfs study``).

It trains TD3 with several seeds (and once with the literal policy delay 500, R16), keeps three policies of each
training, runs TD3, HCFS and AK-HCFS with every one on all test events x 15 scenarios (plus CACC) and compares the
hybrids with TD3 run by run. docs/study.md describes the outputs and the selection rules; its section "The package
(`akhcfs_sumo.study`)" lists the modules in the order the study runs.
"""

from akhcfs_sumo.study.plan import StudySettings, TrainingSpec, training_specs
from akhcfs_sumo.study.runner import run_study
from akhcfs_sumo.study.stats import check_tables

__all__ = ["StudySettings", "TrainingSpec", "check_tables", "run_study", "training_specs"]
