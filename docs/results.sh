#!/usr/bin/env bash
# Reproduces docs/results.md with two `coop-push sweep` calls (Ray Tune trials; needs the `ray`
# extra): 24 PPO runs (3 seeds x {shared, centralized, ctde, centralized-residual} x presets
# {pressure, paper}, 1M env steps each, one trial per CPU core) with the per-preset comparison
# reports, the force-weight follow-up (6 runs), and its comparison report.
# About 40 minutes on 2 CPU cores. Environment: OUT (default runs/results), TIMESTEPS (default
# 1000000), ADDRESS (a Ray cluster to run on; default an embedded local Ray), RESUME=1 (continue
# a stopped run of this script: finished trials are not run again).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/results}
TIMESTEPS=${TIMESTEPS:-1000000}
common=(--timesteps "$TIMESTEPS" --quiet ${ADDRESS:+--address "$ADDRESS"})
sweep() {  # sweep OUT_DIR ARGS...: start, or with RESUME=1 continue, the sweep in OUT_DIR
  local out=$1; shift
  if [ "${RESUME:-0}" = 1 ] && [ -f "$out/sweep.json" ]; then
    coop-push sweep --resume "$out" ${ADDRESS:+--address "$ADDRESS"} --quiet
  else
    coop-push sweep --out "$out" "${common[@]}" "$@"
  fi
}
mkdir -p "$OUT"
date -u +%FT%TZ > "$OUT/started_at"
sweep "$OUT" --methods centralized shared ctde centralized-residual --presets pressure paper \
    --seeds 0 1 2 --analytic pd-lp qp oracle --episodes 32
sweep "$OUT-force" --methods centralized centralized-residual --presets pressure --seeds 0 1 2 \
    --env-args "--force-weight 1.0" --no-report
date -u +%FT%TZ > "$OUT/trained_at"
coop-push compare "$OUT"/pressure/centralized-s* "$OUT"/pressure/centralized-residual-s* \
    "$OUT-force"/pressure/* --baseline baseline --episodes 32 --allow-reward-difference \
    --out "$OUT-force/report-pressure"
date -u +%FT%TZ > "$OUT/finished_at"
mkdir -p docs/results
for preset in pressure paper; do
  for f in learning_curves tracking forces metrics; do
    cp "$OUT/report-$preset/$f.png" "docs/results/$preset-$f.png"
  done
done
