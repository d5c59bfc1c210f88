#!/usr/bin/env bash
# Reproduces docs/results.md (needs the `ray` extra for `coop-push sweep`):
#   1. per task (circle, figure8, hold) one `coop-push sweep`: 6 learned methods x presets
#      {pressure, paper, hard} x 10 training seeds, then per preset the comparison report with the
#      analytic policies and the held-out friction split (`--split both`);
#   2. the Pareto front (`coop-push pareto`): force weights 0, 0.2, 0.5, 1, 2 x 4 methods x
#      presets {pressure, paper} x 5 seeds.
# Cost on 2 CPU cores, two trainings at a time, from the per-run times of the Pareto runs of
# 2026-12-15 (about 16 s of machine time per 500k-step run): about 5 h for the 540 sweep runs and
# 2 h for the 200 Pareto runs at 1M steps, plus the evaluations; not yet run in full.
# Environment: OUT (default runs/results), TIMESTEPS (default 1000000), SEEDS (default 0..9),
# PARETO_SEEDS (default 0..4), TASKS and PRESETS (of the sweeps; default as above, smaller for a
# smoke run), ADDRESS (a Ray cluster to run on; default an embedded local Ray), RESUME=1 (continue
# a stopped run of this script: finished trials and Pareto runs are not run again).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/results}
TIMESTEPS=${TIMESTEPS:-1000000}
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
mkdir -p "$OUT"
date -u +%FT%TZ > "$OUT/started_at"
for task in "${TASKS[@]}"; do
  sweep "$OUT/$task" --methods "${METHODS[@]}" --presets "${PRESETS[@]}" --seeds "${SEEDS[@]}" \
      --env-args "--task $task" --analytic pd-lp qp oracle --episodes 32 --split both
done
date -u +%FT%TZ > "$OUT/sweeps_done_at"
coop-push pareto --presets pressure paper \
    --methods centralized shared centralized-wrench centralized-wrench-residual \
    --weights 0 0.2 0.5 1 2 --seeds "${PARETO_SEEDS[@]}" --timesteps "$TIMESTEPS" --jobs 2 --out "$OUT/pareto"
date -u +%FT%TZ > "$OUT/finished_at"
mkdir -p docs/results
for task in "${TASKS[@]}"; do
  for preset in "${PRESETS[@]}"; do
    for f in learning_curves tracking forces metrics; do  # learning curves: runs with evaluations
      src="$OUT/$task/report-$preset/$f.png"
      if [ -f "$src" ]; then cp "$src" "docs/results/$task-$preset-$f.png"; fi
    done
  done
done
cp "$OUT/pareto/pareto.png" docs/results/pareto.png
