#!/usr/bin/env bash
# The two flow-reading rules against the paper's, on the quick blocks (block-iso, block-aniso)
# of both rocks, ensemble seeds 1-3 (two specimens each): every committed quick-seeds
# scenario rerun as it is ("default"), with [flow] block_porosity = "clipped_to_flow_domain"
# ("clipped"), and with [flow] sanding_onset = "produced_grains" ("produced"). The three
# rules share each specimen (--specimen-cache), so only the flow differs.
# Finished runs are skipped. Summarise with `python3 summarise.py WORK`.
#   usage: docs/reproduction/bias-rules/run.sh [path/to/sanding] [WORK, default runs/bias-rules]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="${1:-$here/../../../target/release/sanding}"
work="${2:-runs/bias-rules}"
mkdir -p "$work"
for s in 1 2 3; do
  for rock in quick-seeds quick-seeds-castlegate; do
    for c in block-iso block-aniso; do
      for rule in default clipped produced; do
        d="$work/$rock/$c/s$s/$rule"
        [ -s "$d/done" ] && continue
        case $rule in
          default) line='' ;;
          clipped) line='block_porosity = "clipped_to_flow_domain"' ;;
          produced) line='sanding_onset = "produced_grains"' ;;
        esac
        f="$work/$rock-$c-s$s-$rule.toml"
        if [ -n "$line" ]; then
          sed "/^\[flow\]/a $line" "$here/../$rock/seed=$s/$c/scenario.toml" > "$f"
        else
          cp "$here/../$rock/seed=$s/$c/scenario.toml" "$f"
        fi
        rm -rf "$d"
        mkdir -p "$(dirname "$d")"
        echo "== $rock $c seed $s $rule ($(date -u +%H:%M:%S))"
        "$bin" run "$f" --out "$d" --specimen-cache "$work/cache-$rock" --quiet
        echo ok > "$d/done"
      done
    done
  done
done
