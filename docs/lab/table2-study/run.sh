#!/usr/bin/env bash
# The Table 2 study: full-size plugs (Ø 25 × 50 mm) made as the reproduction makes them,
# tested at σ3 = 0, 2.5, 5, 10 MPa to a real peak (a 10 % strain cap that the strong readings
# need), for each reading of Table 2 and three seeds.
# One JSON per (reading, seed) in this folder; finished ones are skipped, so the script
# continues where it stopped. Summarise with `python3 summarise.py`.
#   usage: docs/lab/table2-study/run.sh [path/to/sanding] [seeds, default "1 2 3"]
# Two calls with different seeds can run at once, one core each (RAYON_NUM_THREADS=1).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="${1:-$here/../../../target/release/sanding}"
# name | lab options
readings=(
  "as-read|--bond-fraction 0.3 --bond-radius-multiplier 0.001,1"
  "lambda1|--bond-fraction 0.3 --bond-radius-multiplier 1"
  "all-bonded-lambda1|--bond-fraction 1 --bond-radius-multiplier 1"
  "all-bonded|--bond-fraction 1 --bond-radius-multiplier 0.001,1"
  "bonded-0.6|--bond-fraction 0.6 --bond-radius-multiplier 0.001,1"
  "seat10-lambda1|--bond-fraction 0.3 --bond-radius-multiplier 1 --seat-stress-mpa 10"
  "seat10|--bond-fraction 0.3 --bond-radius-multiplier 0.001,1 --seat-stress-mpa 10"
)
for seed in ${2:-1 2 3}; do
  for r in "${readings[@]}"; do
    name="${r%%|*}"; opts="${r#*|}"
    out="$here/$name-seed$seed.json"
    [ -s "$out" ] && continue
    echo "== $name seed $seed ($(date -u +%H:%M:%S))"
    # shellcheck disable=SC2086
    "$bin" lab envelope --confining 0,2.5,5,10 --strain-cap-pct 10 --seed "$seed" $opts --json \
      > "$out.tmp"
    mv "$out.tmp" "$out"
  done
done
