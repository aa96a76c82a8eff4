#!/usr/bin/env bash
# make demo: the paper comparison over real ROS 2 topics, into a fresh directory under runs/.
set -euo pipefail
out="runs/$(date +%Y%m%d-%H%M%S)"
t0=$(date +%s%N)
rc=0
ros2 run pneumatic_eval compare --out "$out" "$@" || rc=$?
ms=$(( ($(date +%s%N) - t0) / 1000000 ))
if [ "$rc" -eq 0 ]; then
  printf 'demo: results in %s (%d.%01d s)\n' "$out" $((ms / 1000)) $((ms % 1000 / 100))
elif [ "$rc" -eq 3 ]; then   # compare: a trial has no I(e,u); the rest is written
  printf 'demo: INCOMPLETE results in %s (see the warnings above)\n' "$out" >&2
fi
exit "$rc"
