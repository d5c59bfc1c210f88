#!/usr/bin/env bash
# Reproduces docs/results.md (needs the `ray` extra for `coop-push sweep`):
#   1. per task (circle, figure8, hold) and preset (pressure, paper, hard) one `coop-push sweep`:
#      6 learned methods x 10 training seeds, then the comparison report with the analytic
#      policies and the held-out friction split (`--split both`) in $OUT/TASK-PRESET/report-PRESET;
#   2. the Pareto front (`coop-push pareto`): force weights 0, 0.2, 0.5, 1, 2 x 4 methods x
#      presets {pressure, paper} x 5 seeds, and the held-out split of its force-weight-0.2 runs.
# Cost on 2 CPU cores, two trainings at a time: see docs/results.md (the wall time of each part).
# 500k steps per run: the fast recipe reaches the planner's tracking in about 420k on circle.
# Environment: OUT (default runs/results), TIMESTEPS (default 500000), SEEDS (default 0..9),
# PARETO_SEEDS (default 0..4), TASKS and PRESETS (of the sweeps; default as above, smaller for a
# smoke run), PARETO (default 1; 0: skip the Pareto front), ADDRESS (a Ray cluster to run on;
# default an embedded local Ray), RESUME=1 (continue a stopped run of this script: finished
# trials and Pareto runs are not run again). Each part's start and end: $OUT/times.log.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/results}
TIMESTEPS=${TIMESTEPS:-500000}
read -r -a SEEDS <<< "${SEEDS:-0 1 2 3 4 5 6 7 8 9}"
read -r -a PARETO_SEEDS <<< "${PARETO_SEEDS:-0 1 2 3 4}"
read -r -a TASKS <<< "${TASKS:-circle figure8 hold}"
read -r -a PRESETS <<< "${PRESETS:-pressure paper hard}"
METHODS=(centralized shared ctde centralized-residual centralized-wrench centralized-wrench-residual)
sweep() {  # sweep OUT_DIR ARGS...: start, or with RESUME=1 continue, the sweep in OUT_DIR
  local out=$1; shift
  if [ "${RESUME:-0}" = 1 ] && [ -f "$out/sweep.json" ]; then
    coop-push sweep --resume "$out" ${ADDRESS:+--address "$ADDRESS"} --quiet
  else
    coop-push sweep --out "$out" --timesteps "$TIMESTEPS" --quiet ${ADDRESS:+--address "$ADDRESS"} "$@"
  fi
}
mkdir -p "$OUT" docs/results
log() { echo "$(date -u +%FT%TZ) $*" >> "$OUT/times.log"; }  # the wall time of each part
for task in "${TASKS[@]}"; do
  for preset in "${PRESETS[@]}"; do  # one sweep per (task, preset): its report when it ends
    log "start sweep $task $preset (seeds ${SEEDS[*]}, $TIMESTEPS steps)"
    sweep "$OUT/$task-$preset" --methods "${METHODS[@]}" --presets "$preset" --seeds "${SEEDS[@]}" \
        --env-args "--task $task" --analytic pd-lp qp oracle --episodes 32 --split both
    log "end sweep $task $preset"
    for f in learning_curves tracking forces metrics; do  # learning curves: runs with evaluations
      src="$OUT/$task-$preset/report-$preset/$f.png"
      if [ -f "$src" ]; then cp "$src" "docs/results/$task-$preset-$f.png"; fi
    done
  done
done
if [ "${PARETO:-1}" = 1 ]; then
  log "start pareto (seeds ${PARETO_SEEDS[*]}, $TIMESTEPS steps)"
  coop-push pareto --presets pressure paper \
      --methods centralized-wrench-residual centralized-wrench centralized shared \
      --weights 0 0.2 0.5 1 2 --seeds "${PARETO_SEEDS[@]}" --timesteps "$TIMESTEPS" --jobs 2 \
      --train-args "--eval-freq 250000" --out "$OUT/pareto"
  for p in pressure paper; do  # the held-out friction split at the default force weight
    coop-push compare "$OUT/pareto/$p/"*-f0.2-s[0-9] --analytic qp oracle --split both \
        --episodes 32 --out "$OUT/pareto-ood/$p"
  done
  log "end pareto"
  cp "$OUT/pareto/pareto.png" docs/results/pareto.png
fi
