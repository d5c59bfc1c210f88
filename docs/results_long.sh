#!/usr/bin/env bash
# Reproduces "Per-agent policies at a longer budget" of docs/results.md (plain `coop-push train`
# chains, one training at a time; no Ray needed):
#   1. residual: `shared-residual` (per-finger policy on top of the planner) on circle and hold,
#      preset pressure, SEEDS training seeds x RESIDUAL_STEPS steps each; then per task the
#      comparison report with the planner and the oracle, held-out split included
#      ($OUT/TASK-pressure/report);
#   2. probes: per-agent policies without the planner (`shared`, force weight and memory channels
#      of PROBES) on circle/pressure, PROBE_SEEDS x PROBE_STEPS steps; one report per probe
#      ($OUT/probes/NAME/report);
#   3. plot: tracking against force of every report (docs/results/long-tradeoff.png).
# Environment: OUT (default runs/results-long), SEEDS (default 0..4), RESIDUAL_STEPS (default
# 300000), TASKS (of part 1; default circle hold), PROBE_SEEDS (default 0), PROBE_STEPS (default
# 2000000), PROBES (names of part 2 from probe_args below; default shared-f0.5-mem), PARTS (default
# "residual probes plot"). A run whose directory already holds its steps is not trained again.
# Each part's start and end: $OUT/times.log.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/results-long}
RESIDUAL_STEPS=${RESIDUAL_STEPS:-300000}
PROBE_STEPS=${PROBE_STEPS:-2000000}
read -r -a SEEDS <<< "${SEEDS:-0 1 2 3 4}"
read -r -a PROBE_SEEDS <<< "${PROBE_SEEDS:-0}"
read -r -a TASKS <<< "${TASKS:-circle hold}"
read -r -a PARTS <<< "${PARTS:-residual probes plot}"
MEMORY='{"integral_tau": 0.5, "last_force": true}'
probe_args() {  # probe_args NAME: the training flags of probe NAME, in ARGS
  case "$1" in
    shared-f0.5) ARGS=(--mode shared --force-weight 0.5) ;;
    shared-f0.5-mem) ARGS=(--mode shared --force-weight 0.5 --memory "$MEMORY") ;;
    shared-f1-mem) ARGS=(--mode shared --force-weight 1.0 --memory "$MEMORY") ;;
    *) echo "unknown probe $1 (known: shared-f0.5 shared-f0.5-mem shared-f1-mem)" >&2; return 1 ;;
  esac
}
read -r -a PROBES <<< "${PROBES:-shared-f0.5-mem}"
mkdir -p "$OUT" docs/results
log() { echo "$(date -u +%FT%TZ) $*" >> "$OUT/times.log"; }
has() { [[ " ${PARTS[*]} " == *" $1 "* ]]; }
train() {  # train DIR STEPS FLAGS...: train unless DIR already holds STEPS steps
  local dir=$1 steps=$2; shift 2
  if python -c "import json,sys; sys.exit(json.load(open('$dir/config.json'))['timesteps_done'] < $steps)" \
      2>/dev/null; then return; fi
  coop-push train "$@" --timesteps "$steps" --out "$dir" --quiet
}
if has residual; then
  for task in "${TASKS[@]}"; do
    log "start residual $task (seeds ${SEEDS[*]}, $RESIDUAL_STEPS steps)"
    for s in "${SEEDS[@]}"; do
      train "$OUT/$task-pressure/shared-residual-s$s" "$RESIDUAL_STEPS" --method shared-residual \
          --task "$task" --preset pressure --seed "$s" --eval-freq $((RESIDUAL_STEPS / 2))
    done
    coop-push compare "$OUT/$task-pressure"/shared-residual-s* --analytic oracle --split both \
        --episodes 32 --out "$OUT/$task-pressure/report"
    log "end residual $task"
  done
fi
if has probes; then
  for name in "${PROBES[@]}"; do
    probe_args "$name"
    log "start probe $name (seeds ${PROBE_SEEDS[*]}, $PROBE_STEPS steps)"
    for s in "${PROBE_SEEDS[@]}"; do
      train "$OUT/probes/$name/s$s" "$PROBE_STEPS" "${ARGS[@]}" --task circle --preset pressure \
          --seed "$s" --eval-freq 250000
    done
    coop-push compare "$OUT/probes/$name"/s* --analytic oracle --split both --episodes 32 \
        --allow-reward-difference --out "$OUT/probes/$name/report"
    log "end probe $name"
  done
fi
if has plot; then
  reports=()
  for task in "${TASKS[@]}"; do reports+=("$OUT/$task-pressure/report"); done
  for name in "${PROBES[@]}"; do reports+=("$OUT/probes/$name/report"); done
  python docs/results_long_plot.py --out docs/results/long-tradeoff.png "${reports[@]}"
fi
