#!/usr/bin/env bash
# Reproduces "Per-agent policies at a longer budget" of docs/results.md (plain `coop-push train`
# chains, one training at a time; no Ray needed):
#   1. residual: `shared-residual` (per-finger policy on top of the planner) in each variant of
#      RESIDUALS (default: the method's defaults; std2: --log-std-init -2.0, a third of the default
#      exploration noise) on TASKS, preset pressure, SEEDS training seeds x RESIDUAL_STEPS steps
#      each; then per variant and task the comparison report with the planner and the oracle,
#      held-out split included ($OUT/TASK-pressure/report, $OUT/TASK-pressure-std2/report);
#   2. probes: per-agent policies without the planner (PROBES: `shared` with force weight 0.5 and
#      the memory channels; the per-finger LSTM policy `shared-lstm` at force weight 0.5) on
#      PROBE_TASKS, preset pressure, PROBE_SEEDS x PROBE_STEPS steps; one report per probe and task
#      ($OUT/probes/NAME/TASK/report);
#   3. win: finger-action policies without the planner (WIN_METHODS: `centralized` with the memory
#      channels, force weight 0.2 (the default) and 0.3) on WIN_TASKS x WIN_PRESETS, WIN_SEEDS x WIN_STEPS steps; one report per cell
#      ($OUT/win/TASK-PRESET/report, learning curves against wall time included);
#   4. memory: MEMORY_METHODS (`centralized` and `shared` with and without the memory channels, and
#      `centralized-lstm`, the recurrent policy) on circle/pressure, MEMORY_SEEDS x MEMORY_STEPS
#      steps; one report ($OUT/memory/report);
#   5. plot: tracking against force of every report (docs/results/long-tradeoff.png).
# Environment: OUT (default runs/results-long), SEEDS (default 0..4), RESIDUAL_STEPS (default
# 300000), RESIDUALS (default "default std2"), TASKS (of part 1; default circle hold), PROBE_SEEDS
# (default 0..4), PROBE_STEPS (default 2000000), PROBES (names of part 2 from probe_args below;
# default "shared-f0.5-mem shared-lstm-f0.5"), PROBE_TASKS (default circle hold), WIN_TASKS
# (default circle figure8), WIN_PRESETS (default pressure paper), WIN_SEEDS (default 0..4),
# WIN_STEPS (default 3000000), WIN_METHODS (default "centralized-mem centralized-f0.3-mem"),
# MEMORY_SEEDS (default 0..4), MEMORY_STEPS (default 500000), MEMORY_METHODS (default
# "centralized centralized-mem centralized-lstm shared shared-mem"), PARTS (default
# "residual probes win memory plot"). A run whose directory already holds its steps is not trained
# again. Each part's start and end: $OUT/times.log.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/results-long}
RESIDUAL_STEPS=${RESIDUAL_STEPS:-300000}
PROBE_STEPS=${PROBE_STEPS:-2000000}
read -r -a SEEDS <<< "${SEEDS:-0 1 2 3 4}"
read -r -a PROBE_SEEDS <<< "${PROBE_SEEDS:-0 1 2 3 4}"
read -r -a PROBE_TASKS <<< "${PROBE_TASKS:-circle hold}"
WIN_STEPS=${WIN_STEPS:-3000000}
read -r -a WIN_SEEDS <<< "${WIN_SEEDS:-0 1 2 3 4}"
read -r -a WIN_TASKS <<< "${WIN_TASKS:-circle figure8}"
read -r -a WIN_PRESETS <<< "${WIN_PRESETS:-pressure paper}"
read -r -a WIN_METHODS <<< "${WIN_METHODS:-centralized-mem centralized-f0.3-mem}"
MEMORY_STEPS=${MEMORY_STEPS:-500000}
read -r -a MEMORY_SEEDS <<< "${MEMORY_SEEDS:-0 1 2 3 4}"
read -r -a MEMORY_METHODS <<< "${MEMORY_METHODS:-centralized centralized-mem centralized-lstm shared shared-mem}"
read -r -a TASKS <<< "${TASKS:-circle hold}"
read -r -a PARTS <<< "${PARTS:-residual probes win memory plot}"
read -r -a RESIDUALS <<< "${RESIDUALS:-default std2}"
residual_args() {  # residual_args NAME: the extra training flags of residual variant NAME (ARGS), its suffix (SUFFIX)
  case "$1" in
    default) ARGS=(); SUFFIX="" ;;
    std2) ARGS=(--log-std-init -2.0); SUFFIX="-std2" ;;
    *) echo "unknown residual variant $1 (known: default std2)" >&2; return 1 ;;
  esac
}
MEMORY='{"integral_tau": 0.5, "last_force": true}'
probe_args() {  # probe_args NAME: the training flags of probe NAME, in ARGS
  case "$1" in
    shared-f0.5) ARGS=(--mode shared --force-weight 0.5) ;;
    shared-f0.5-mem) ARGS=(--mode shared --force-weight 0.5 --memory "$MEMORY") ;;
    shared-f1-mem) ARGS=(--mode shared --force-weight 1.0 --memory "$MEMORY") ;;
    shared-mem) ARGS=(--mode shared --memory "$MEMORY") ;;
    shared) ARGS=(--mode shared) ;;
    centralized-mem) ARGS=(--mode centralized --memory "$MEMORY") ;;
    centralized-f0.3-mem) ARGS=(--mode centralized --force-weight 0.3 --memory "$MEMORY") ;;
    centralized) ARGS=(--mode centralized) ;;
    centralized-lstm) ARGS=(--method centralized-lstm) ;;
    centralized-lstm-lin) ARGS=(--method centralized-lstm-lin) ;;
    centralized-lstm-lin-f0.3) ARGS=(--method centralized-lstm-lin --force-weight 0.3) ;;
    centralized-lstm-lin-x1) ARGS=(--method centralized-lstm-lin --excess-weight 1) ;;
    centralized-lstm-lin-x3) ARGS=(--method centralized-lstm-lin --excess-weight 3) ;;
    centralized-lstm-lin-x1-smooth1) ARGS=(--method centralized-lstm-lin --excess-weight 1 --smooth-coef 1) ;;
    centralized-lstm-lin-f0.1-x1-smooth1) ARGS=(--method centralized-lstm-lin --excess-weight 1 --smooth-coef 1 --force-weight 0.1) ;;
    centralized-lstm-lin-f0.05-x1-smooth1) ARGS=(--method centralized-lstm-lin --excess-weight 1 --smooth-coef 1 --force-weight 0.05) ;;
    centralized-lstm-lin-x1-q5-smooth1) ARGS=(--method centralized-lstm-lin --excess-weight 1 --smooth-coef 1 --pos-sq-weight 5) ;;
    centralized-lstm-lin-x1-q20-smooth1) ARGS=(--method centralized-lstm-lin --excess-weight 1 --smooth-coef 1 --pos-sq-weight 20) ;;
    centralized-lstm-lin-x1-q40-smooth1) ARGS=(--method centralized-lstm-lin --excess-weight 1 --smooth-coef 1 --pos-sq-weight 40) ;;
    centralized-lstm-lin-smooth1) ARGS=(--method centralized-lstm-lin --smooth-coef 1) ;;
    centralized-lstm-lin-f0.2to0.4) ARGS=(--method centralized-lstm-lin --final-force-weight 0.4) ;;
    ctde-lstm-lin-f0.5) ARGS=(--method ctde-lstm-lin --force-weight 0.5) ;;
    ctde-lstm-lin-f0.5-q20) ARGS=(--method ctde-lstm-lin --force-weight 0.5 --pos-sq-weight 20) ;;
    ctde-lstm-lin-f0.5-x1-q20-smooth1) ARGS=(--method ctde-lstm-lin --force-weight 0.5 --excess-weight 1 --pos-sq-weight 20 --smooth-coef 1) ;;
    ctde-lstm-lin-f0.5-x1-q40-smooth1) ARGS=(--method ctde-lstm-lin --force-weight 0.5 --excess-weight 1 --pos-sq-weight 40 --smooth-coef 1) ;;
    ctde-lstm-lin-f0.5-theta1-x1-q20-smooth1) ARGS=(--method ctde-lstm-lin --force-weight 0.5 --reward-weights '{"theta": 1.0}' --excess-weight 1 --pos-sq-weight 20 --smooth-coef 1) ;;
    shared-lstm) ARGS=(--method shared-lstm) ;;
    shared-lstm-f0.5) ARGS=(--method shared-lstm --force-weight 0.5) ;;
    shared-lstm-lin-f0.5) ARGS=(--method shared-lstm-lin --force-weight 0.5) ;;
    *) echo "unknown probe $1 (known: $(declare -f probe_args | sed -n 's/^ *\([a-z0-9.-]*\))$/\1/p' | tr '\n' ' '))" >&2
       return 1 ;;
  esac
}
read -r -a PROBES <<< "${PROBES:-shared-f0.5-mem shared-lstm-f0.5}"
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
  for variant in "${RESIDUALS[@]}"; do
    residual_args "$variant"
    for task in "${TASKS[@]}"; do
      dir="$OUT/$task-pressure$SUFFIX"
      log "start residual $variant $task (seeds ${SEEDS[*]}, $RESIDUAL_STEPS steps)"
      for s in "${SEEDS[@]}"; do
        train "$dir/shared-residual-s$s" "$RESIDUAL_STEPS" --method shared-residual "${ARGS[@]}" \
            --task "$task" --preset pressure --seed "$s" --eval-freq $((RESIDUAL_STEPS / 2))
      done
      coop-push compare "$dir"/shared-residual-s* --analytic oracle --split both --episodes 32 \
          --out "$dir/report"
      log "end residual $variant $task"
    done
  done
fi
if has probes; then
  for name in "${PROBES[@]}"; do
    probe_args "$name"
    for task in "${PROBE_TASKS[@]}"; do
      log "start probe $name $task (seeds ${PROBE_SEEDS[*]}, $PROBE_STEPS steps)"
      for s in "${PROBE_SEEDS[@]}"; do
        train "$OUT/probes/$name/$task/s$s" "$PROBE_STEPS" "${ARGS[@]}" --task "$task" --preset pressure \
            --seed "$s" --eval-freq 250000
      done
      coop-push compare "$OUT/probes/$name/$task"/s* --analytic oracle --split both --episodes 32 \
          --allow-reward-difference --out "$OUT/probes/$name/$task/report"
      log "end probe $name $task"
    done
  done
fi
if has win; then
  for task in "${WIN_TASKS[@]}"; do
    for preset in "${WIN_PRESETS[@]}"; do
      log "start win $task $preset (${WIN_METHODS[*]}, seeds ${WIN_SEEDS[*]}, $WIN_STEPS steps)"
      for name in "${WIN_METHODS[@]}"; do
        probe_args "$name"
        for s in "${WIN_SEEDS[@]}"; do
          train "$OUT/win/$task-$preset/$name-s$s" "$WIN_STEPS" "${ARGS[@]}" --task "$task" \
              --preset "$preset" --seed "$s" --eval-freq 250000
        done
      done
      coop-push compare "$OUT/win/$task-$preset"/*-s* --analytic oracle --split both --episodes 32 \
          --allow-reward-difference --out "$OUT/win/$task-$preset/report"
      log "end win $task $preset"
    done
  done
fi
if has memory; then
  log "start memory (seeds ${MEMORY_SEEDS[*]}, $MEMORY_STEPS steps)"
  for name in "${MEMORY_METHODS[@]}"; do
    probe_args "$name"
    for s in "${MEMORY_SEEDS[@]}"; do
      train "$OUT/memory/$name-s$s" "$MEMORY_STEPS" "${ARGS[@]}" --task circle --preset pressure \
          --seed "$s" --eval-freq $((MEMORY_STEPS / 2))
    done
  done
  coop-push compare "$OUT/memory"/*-s* --analytic oracle --split both --episodes 32 \
      --out "$OUT/memory/report"
  log "end memory"
fi
if has plot; then
  reports=()
  for variant in "${RESIDUALS[@]}"; do
    residual_args "$variant"
    for task in "${TASKS[@]}"; do reports+=("$OUT/$task-pressure$SUFFIX/report"); done
  done
  for name in "${PROBES[@]}"; do
    for task in "${PROBE_TASKS[@]}"; do reports+=("probes=$OUT/probes/$name/$task/report"); done
  done
  for task in "${WIN_TASKS[@]}"; do
    for preset in "${WIN_PRESETS[@]}"; do
      reports+=("$OUT/win/$task-$preset/report")
      for r in "$OUT/win/$task-$preset"/report-*; do [ -d "$r" ] && reports+=("$r"); done  # one method's own reports
    done
  done
  reports+=("$OUT/memory/report")
  existing=()
  for r in "${reports[@]}"; do [ -f "${r#*=}/results.json" ] && existing+=("$r"); done
  if [ ${#existing[@]} -eq 0 ]; then echo "plot: no report under $OUT yet" >&2; exit 1; fi
  python docs/results_long_plot.py --out docs/results/long-tradeoff.png "${existing[@]}"
fi
