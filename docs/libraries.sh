#!/usr/bin/env bash
# Reproduces docs/results.md, "One task, three libraries": circle/pressure at one budget of
# environment steps, the same training seeds for every learner, then one `coop-push compare` of
# all the runs with the planner (baseline) and the oracle on the same evaluation episodes:
#   SB3 PPO `shared` and `ctde` (coop-push train), RLlib PPO `shared` (coop-push rllib, batched env
#   runner), BenchMARL `coop_mappo` and `coop_ippo` (BenchMARL's own command line, the shipped recipe).
# Needs the ecosystem install of docs/ecosystem.md (BenchMARL, Ray/RLlib). One training at a time;
# each run's start and end: $OUT/times.log.
# Environment: OUT (default runs/libraries), BUDGET (env steps = BenchMARL frames; default 491520,
# the BenchMARL recipe's 120 batches of 4096), SEEDS (default 0 1 2), EPISODES (default 32),
# PYTHON (default python). A finished run is not trained again (its marker in $OUT/done/).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/libraries}
BUDGET=${BUDGET:-491520}
EPISODES=${EPISODES:-32}
PYTHON=${PYTHON:-python}
read -r -a SEEDS <<< "${SEEDS:-0 1 2}"
TASK=(--task circle --preset pressure)
ALGORITHMS=(coop_mappo coop_ippo)
mkdir -p "$OUT/done"
log() { echo "$(date -u +%FT%TZ) $*" >> "$OUT/times.log"; }
once() {  # once NAME CMD...: run CMD unless NAME finished before
  local name=$1; shift
  if [ -f "$OUT/done/$name" ]; then return; fi
  log "start $name"
  "$@"
  log "end $name"
  touch "$OUT/done/$name"
}
benchmarl() {  # benchmarl ALGORITHM SEED: BenchMARL's command line in the run's folder
  local d=$OUT/benchmarl-$1-s$2
  mkdir -p "$d"
  (cd "$d" && "$PYTHON" -m benchmarl.run "algorithm=$1" task=coop_push/circle experiment=coop_push \
      model=layers/coop_push_mlp model@critic_model=layers/coop_push_mlp "seed=$2" \
      "experiment.max_n_frames=$BUDGET" "experiment.save_folder=$PWD")
}
for s in "${SEEDS[@]}"; do
  for mode in shared ctde; do
    once "sb3-$mode-s$s" coop-push train --mode "$mode" "${TASK[@]}" --timesteps "$BUDGET" --seed "$s" \
        --out "$OUT/sb3-$mode-s$s" --quiet
  done
  once "rllib-shared-s$s" coop-push rllib --mode shared "${TASK[@]}" --timesteps "$BUDGET" --seed "$s" \
      --num-env-runners 1 --out "$OUT/rllib-shared-s$s" --quiet
  for alg in "${ALGORITHMS[@]}"; do
    once "benchmarl-$alg-s$s" benchmarl "$alg" "$s"
  done
done
log "start compare"
runs=()
for s in "${SEEDS[@]}"; do
  runs+=("$OUT/sb3-shared-s$s" "$OUT/sb3-ctde-s$s" "$OUT/rllib-shared-s$s")
  for alg in "${ALGORITHMS[@]}"; do runs+=("$OUT/benchmarl-$alg-s$s"); done
done
coop-push compare "${runs[@]}" --analytic oracle --episodes "$EPISODES" --out "$OUT/report"
log "end compare"
