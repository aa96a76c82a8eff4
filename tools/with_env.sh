#!/usr/bin/env bash
# Runs a command in the workspace environment (env.sh) with DDS kept on this machine and a
# ROS domain of its own unless the caller chose one.
set -eo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck disable=SC1091
source "$root/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
cd "$root"
if [ -n "${ROS_DOMAIN_ID:-}" ]; then
  exec "$@"
fi
exec "$root/.venv/bin/python" "$root/tools/free_domain.py" --exec -- "$@"
