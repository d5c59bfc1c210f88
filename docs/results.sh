#!/usr/bin/env bash
# Reproduces docs/results.md: 24 PPO runs (3 seeds x {shared, centralized, ctde, centralized
# --residual} x presets {pressure, paper}, 1M env steps each, two at a time), the force-weight
# follow-up (6 runs), and the comparison reports. About 40 minutes on 2 CPU cores.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/results}
mkdir -p "$OUT/logs"
date -u +%FT%TZ > "$OUT/logs/started_at"
for seed in 0 1 2; do for preset in pressure paper; do
  for m in centralized shared ctde centralized-residual; do
    if [ $m = centralized-residual ]; then a="--mode centralized --residual"; else a="--mode $m"; fi
    echo "$a --preset $preset --seed $seed --out $OUT/$preset/$m-s$seed"
  done
done; done > "$OUT/logs/jobs.txt"
for seed in 0 1 2; do
  echo "--mode centralized --preset pressure --force-weight 1.0 --seed $seed --out $OUT-force/pressure/centralized-force1-s$seed"
  echo "--mode centralized --residual --preset pressure --force-weight 1.0 --seed $seed --out $OUT-force/pressure/centralized-residual-force1-s$seed"
done >> "$OUT/logs/jobs.txt"
xargs -P 2 -L 1 sh -c 'coop-push train --timesteps 1000000 --no-progress --quiet "$@" > "'"$OUT"'/logs/$(echo "$@" | tr " /" "_-").log" 2>&1' _ < "$OUT/logs/jobs.txt"
date -u +%FT%TZ > "$OUT/logs/trained_at"
for preset in pressure paper; do
  coop-push compare "$OUT/$preset"/* --baseline baseline --analytic pd-lp qp oracle \
      --episodes 32 --out "$OUT/report-$preset"
done
coop-push compare "$OUT"/pressure/centralized-s* "$OUT"/pressure/centralized-residual-s* \
    "$OUT-force"/pressure/* --baseline baseline --episodes 32 --allow-reward-difference \
    --out "$OUT-force/report-pressure"
date -u +%FT%TZ > "$OUT/logs/finished_at"
mkdir -p docs/results
for preset in pressure paper; do
  for f in learning_curves tracking forces metrics; do
    cp "$OUT/report-$preset/$f.png" "docs/results/$preset-$f.png"
  done
done
