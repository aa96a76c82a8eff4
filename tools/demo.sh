#!/usr/bin/env bash
# make demo: the paper comparison over real ROS 2 topics, into a fresh directory under runs/.
set -euo pipefail
out="runs/$(date +%Y%m%d-%H%M%S)"
t0=$(date +%s%N)
ros2 run pneumatic_eval compare --out "$out" "$@"
ms=$(( ($(date +%s%N) - t0) / 1000000 ))
printf 'demo: results in %s (%d.%01d s)\n' "$out" $((ms / 1000)) $((ms % 1000 / 100))
