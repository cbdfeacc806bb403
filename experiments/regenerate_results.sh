#!/usr/bin/env bash
# Regenerate every committed result that depends on the shipped TD3 policy (controllers/td3_policy.pt), in order,
# from the committed code version: run it after replacing the policy (or changing a default), then commit the
# folders. The study (experiments/results/study, `make study`) trains its own policies and is not rerun here.
#
#   FORCE=1 bash experiments/regenerate_results.sh    # everything, replacing the folders' runs (several hours on
#                                                     # 2 cores)
#   bash experiments/regenerate_results.sh            # after an interruption: reuses the runs already done
#   bash experiments/regenerate_results.sh --dry-run  # print each command's plan (what would run), run nothing
#
# Committed results must come from a clean tree (the commands refuse to write them from a dirty code version);
# this script stops before running anything if the tree is not clean.
set -euo pipefail
cd "$(dirname "$0")/.."
DRY=""
if [ "${1:-}" = "--dry-run" ]; then DRY="--dry-run"; fi
if [ -z "$DRY" ] && [ -n "$(git status --porcelain --untracked-files=no)" ]; then
  echo "regenerate_results: the working tree has uncommitted changes; commit them first" >&2
  exit 2
fi
PY=".venv/bin/python"
AK=("$PY" -m akhcfs_sumo.cli)
WORKERS="${WORKERS:-2}"
FORCE_ARG=()
if [ -n "${FORCE:-}" ]; then FORCE_ARG=(--force); fi
R=experiments/results
step() { echo; echo "== $*"; }

# 1. Each controller on every test event in all 15 four-follower and all 7 three-follower scenarios
#    (<controller>_all4, <controller>_all3), then the comparison table of the eight folders.
for c in td3 hcfs akhcfs cacc; do
  step "$c, 4 followers"
  "${AK[@]}" experiment --scenario all --controller "$c" --split test --name "${c}_all4" "${FORCE_ARG[@]}" --no-progress $DRY
  step "$c, 3 followers"
  "${AK[@]}" experiment --scenario all --followers 3 --controller "$c" --split test --name "${c}_all3" "${FORCE_ARG[@]}" \
    --no-progress $DRY
done
if [ -z "$DRY" ]; then
  step "controllers_comparison.md"
  "${AK[@]}" compare $R/{akhcfs,cacc,hcfs,td3}_all3 $R/{akhcfs,cacc,hcfs,td3}_all4 --out $R/controllers_comparison.md \
    --title "Controllers on the test split: every event in all 15 four-follower and all 7 three-follower scenarios"
fi

# 2. The paper-scale evaluation (I-80 test events + the stress set) and US-101, each with its report.
step "evaluation (I-80 + stress)"
"${AK[@]}" evaluate --controllers td3,hcfs,akhcfs,cacc --scenarios all --split test --stress --workers "$WORKERS" \
  --name evaluation "${FORCE_ARG[@]}" --no-progress $DRY
step "evaluation_us101"
"${AK[@]}" evaluate --controllers td3,hcfs,akhcfs,cacc --scenarios all --split test --data us101 --workers "$WORKERS" \
  --name evaluation_us101 "${FORCE_ARG[@]}" --no-progress $DRY

# 3. The stress set alone with the safety-filtered extension, and AK-HCFS against AK-HCFS+SF on 40 test events.
step "stress"
"${AK[@]}" evaluate --stress-only --controllers td3,hcfs,akhcfs,cacc,akhcfs_sf --scenarios all --workers "$WORKERS" \
  --name stress "${FORCE_ARG[@]}" --no-progress $DRY
step "akhcfs_sf_40ev"
"${AK[@]}" evaluate --controllers akhcfs,akhcfs_sf --scenarios all --split test --events 40 --workers "$WORKERS" \
  --name akhcfs_sf_40ev "${FORCE_ARG[@]}" --no-progress $DRY
if [ -z "$DRY" ]; then
  for n in evaluation evaluation_us101 stress akhcfs_sf_40ev; do "${AK[@]}" report --name "$n"; done
  "${AK[@]}" sites  # sites.md: I-80 and US-101 side by side
fi

# 4. AK-HCFS's readings chosen on held-back train events, the ablation, and the N / H histograms across the
#    study's spectrum and the shipped policy (experiments/*.py).
if [ -z "$DRY" ]; then
  step "akhcfs_selection, akhcfs_ablation, akhcfs_decisions"
  "$PY" experiments/akhcfs_selection.py --stress
  "$PY" experiments/akhcfs_ablation.py
  "$PY" experiments/akhcfs_decisions.py
fi
